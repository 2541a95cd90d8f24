"""The one error type for bad user input (scenario files, pad files, CLI arguments)."""
from __future__ import annotations


class ConfigError(ValueError):
    """Bad input, with a one-paragraph message naming the file, the field, the problem and the fix.

    The CLI prints the message and exits with status 2; it never shows a traceback for this error.
    """

    def __init__(self, message: str, *, path: str | None = None, field: str | None = None) -> None:
        where = ""
        if path:
            where = f"{path}: "
        if field:
            where += f"field '{field}': "
        super().__init__(where + message)
        self.message = message
        self.path = path
        self.field = field
