"""The one error type for bad user input (scenario files, pad files, CLI arguments), and the helpers that keep its
message to one readable line whatever the input holds."""
from __future__ import annotations

import reprlib
from typing import Any

#: Longest message the CLI prints (characters): a value pasted from a huge file is cut, never the sentence's end.
MAX_MESSAGE_CHARS = 2000

_SHOW = reprlib.Repr()
_SHOW.maxlevel = 2  # a value nested a thousand deep is shown as [[...]], never recursed into
_SHOW.maxlist = _SHOW.maxtuple = _SHOW.maxdict = 6
_SHOW.maxstring = _SHOW.maxother = 60
_SHOW.maxlong = 40


def show(value: Any) -> str:
    """A short, one-line ``repr`` of a user's value for a message: strings, arrays and tables cut to a few dozen
    characters, nesting to two levels, huge integers to their first and last digits."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 128:
        # repr() of an integer beyond 4300 digits raises; the size is what the message needs anyway
        return f"an integer of about {int(value.bit_length() * 0.30103) + 1} digits"
    try:
        return one_line(_SHOW.repr(value))
    except ValueError:  # a huge integer nested in an array or table
        return f"a {type(value).__name__} holding a huge integer"


def one_line(text: str) -> str:
    """``text`` with every control or other non-printable character escaped (``\\n``, ``\\x00``, ``\\u202e``), so a
    message naming a user's key or value stays one line on the terminal and cannot move the cursor."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


class ConfigError(ValueError):
    """Bad input, with a one-line message naming the file, the field, the problem and the fix.

    The CLI prints the message and exits with status 2; it never shows a traceback for this error. The file, the
    field and the message are escaped to one printable line (`one_line`).
    """

    def __init__(self, message: str, *, path: str | None = None, field: str | None = None) -> None:
        where = ""
        if path:
            where = f"{one_line(str(path))}: "
        if field:
            where += f"field '{one_line(field)}': "
        text = where + one_line(message)
        if len(text) > MAX_MESSAGE_CHARS:
            text = text[: MAX_MESSAGE_CHARS - 1] + "…"
        super().__init__(text)
        self.message = message
        self.path = path
        self.field = field
