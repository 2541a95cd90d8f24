"""The one validation system: typed TOML → frozen-dataclass conversion with strict checks.

Every config section is a frozen dataclass owned by its component, whose fields carry their range and unit
(`param`). `build` turns a TOML table into that dataclass and raises `ConfigError` naming the file, the dotted field,
the problem and the fix for: unknown keys, missing required keys, wrong types, wrong array lengths, values out of
range and unknown choices. A section with rules across its fields defines ``cross_check(self)``, which raises
`ConfigError` with the field; `build` runs it after the ranges and adds the file and the section.
"""
from __future__ import annotations

import dataclasses
import difflib
import functools
import inspect
import math
import re
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, Literal, get_args, get_origin, get_type_hints

from landsim.core.errors import ConfigError, show


#: A name that also serves as a file or directory name (`landsim run` writes ``runs/<name>-seed<N>``): it starts
#: with a letter, digit or '_' (any script) and goes on with those and '.', '+', '-': no path separator, no leading
#: dot (so neither ``..`` nor a hidden file), no space or control character.
NAME_RE = re.compile(r"\w[\w.+-]*")


#: Largest scenario or pad file read (bytes): a real one is a few kB; this refuses a wrong file before parsing it.
MAX_FILE_BYTES = 1 << 20


def read_toml(path: Path, what: str) -> dict:
    """Parse a small TOML file (``what`` names it in messages: "scenario", "pad"); every failure is a `ConfigError`
    naming the file: unreadable, not a regular file, larger than `MAX_FILE_BYTES`, not UTF-8, not TOML, or nested so
    deep that the parser runs out of stack."""
    src = str(path)
    try:
        if not path.is_file():
            raise ConfigError(f"is not a regular {what} file. Give the path of a TOML file.", path=src)
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise ConfigError(f"is {size} bytes; a {what} file is at most {MAX_FILE_BYTES} bytes (a few kB is usual). "
                              "Check that this is the right file.", path=src)
        text = path.read_bytes().decode("utf-8")
    except (OSError, ValueError) as e:  # ValueError: not UTF-8, or a path the OS cannot take
        if isinstance(e, ConfigError):
            raise
        raise ConfigError(f"cannot be read: {e}. Check the path and that it is a UTF-8 text file.", path=src) from None
    return parse_toml(text, src)


def parse_toml(text: str, src: str) -> dict:
    """``tomllib.loads`` with its failures as `ConfigError`s naming ``src``."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"is not valid TOML: {e}. Fix the syntax at that line.", path=src) from None
    except ValueError as e:  # an integer literal of more than 4300 digits (Python's conversion limit)
        raise ConfigError(f"holds a number TOML cannot read ({e}). No setting needs more than a few digits.",
                          path=src) from None
    except RecursionError:  # tomllib recurses once per level of nested arrays and inline tables
        raise ConfigError("nests arrays or inline tables too deeply for the TOML parser (hundreds of levels). No "
                          "landsim setting nests more than two levels: flatten it.", path=src) from None


def param(default: Any = dataclasses.MISSING, *, lo: float | None = None, hi: float | None = None, unit: str = "",
          doc: str = "", name: bool = False) -> Any:
    """A dataclass field with a validated range [lo, hi], a unit and a one-line description.

    For a string, ``lo`` and ``hi`` bound its length in characters (every string also refuses control and other
    non-printable characters), and ``name=True`` restricts it to `NAME_RE`, a name that is safe as a file name.
    Every number and every string of a config has both bounds (tests/test_config.py walks the whole scenario).
    """
    meta = {"lo": lo, "hi": hi, "unit": unit, "doc": doc, "name": name}
    if isinstance(default, (list, dict)):
        return dataclasses.field(default_factory=lambda: default, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def build(cls: type, table: Any, path: str, prefix: str) -> Any:
    """Instantiate dataclass ``cls`` from TOML ``table``; ``prefix`` is the dotted name of the table in the file."""
    if not isinstance(table, dict):
        raise ConfigError(f"must be a table ([{prefix}]), got {_tname(table)}.", path=path, field=prefix)
    hints = _hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in table:
        if key not in fields:
            close = difflib.get_close_matches(key, fields, n=1)
            hint = f" Did you mean '{close[0]}'?" if close else ""
            raise ConfigError(
                f"unknown key.{hint} Known keys here: {', '.join(fields)}.", path=path, field=_join(prefix, key)
            )
    kwargs = {}
    for name, f in fields.items():
        dotted = _join(prefix, name)
        if name not in table:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:  # type: ignore[misc]
                raise ConfigError(f"is required but missing. Add `{name} = ...` to [{prefix}].", path=path, field=dotted)
            continue
        kwargs[name] = _convert(hints[name], table[name], path, dotted, f.metadata)
    obj = cls(**kwargs)
    check = getattr(obj, "cross_check", None)
    if check is not None:
        try:
            check()
        except ConfigError as e:
            raise ConfigError(e.message, path=path, field=_join(prefix, e.field or "")) from None
    return obj


def check_value(cls: type, name: str, value: Any, path: str | None, dotted: str) -> Any:
    """Convert and check one value for field ``name`` of config class ``cls`` as `build` would (type, range, text
    rules): for a value that does not come from the file, such as a seed given on the command line."""
    f = next(f for f in dataclasses.fields(cls) if f.name == name)
    return _convert(_hints(cls)[name], value, path or "", dotted, f.metadata)


def describe(cls: type, prefix: str) -> list[tuple[str, str, str, str]]:
    """(dotted key, type, default, doc with unit and range) for each field: the reference in docs/scenarios.md."""
    rows = []
    hints = _hints(cls)
    for f in dataclasses.fields(cls):
        default = "required" if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING else (
            repr(f.default) if f.default is not dataclasses.MISSING else repr(f.default_factory())  # type: ignore[misc]
        )
        if f.default is None:
            default = "unset"  # TOML has no null: the key is left out, and its doc says what that means
        m = f.metadata
        rng = ""
        if _base_type(hints[f.name]) is str:
            if m.get("hi") is not None:
                lo = m.get("lo") or 0
                rng = f" [{lo} … {m['hi']} characters{', a name: letters, digits, _ . + -' if m.get('name') else ''}]"
        elif m.get("lo") is not None or m.get("hi") is not None:
            rng = f" [{m.get('lo', '')} … {m.get('hi', '')}]"
        unit = f" ({m['unit']})" if m.get("unit") else ""
        doc = m.get("doc") or attribute_docs(cls).get(f.name, "")
        rows.append((_join(prefix, f.name), _type_text(hints[f.name]), default, f"{doc}{unit}{rng}"))
    return rows


def attribute_docs(cls: type) -> dict[str, str]:
    """``name → text`` of the ``Attributes:`` section of a class docstring (Google style, continuation lines
    indented further): the meaning of the fields of a config class that is not declared with `param`."""
    lines = inspect.cleandoc(cls.__doc__ or "").splitlines()
    out: dict[str, str] = {}
    key = None
    inside = False
    for line in lines:
        if line.strip() == "Attributes:":
            inside = True
            continue
        m = re.match(r"^    (\w+): (.*)$", line)
        if inside and m:
            key = m.group(1)
            out[key] = m.group(2).strip()
        elif inside and key and line.startswith("        "):
            out[key] += " " + line.strip()
        elif inside and line.strip():
            break  # the next section
    return out


def _convert(tp: Any, value: Any, path: str, dotted: str, meta: Any) -> Any:
    origin = get_origin(tp)
    if origin is Literal:
        choices = get_args(tp)
        if not isinstance(value, (str, int, float)) or value not in choices:
            raise ConfigError(
                f"must be one of {', '.join(repr(c) for c in choices)}, got {show(value)}.", path=path, field=dotted
            )
        return value
    if origin in (typing.Union, types.UnionType):
        args = [a for a in get_args(tp) if a is not type(None)]
        return _convert(args[0], value, path, dotted, meta)
    if origin is tuple:
        args = get_args(tp)
        n = len(args)
        if not isinstance(value, list) or len(value) != n:
            raise ConfigError(f"must be an array of {n} numbers, got {show(value)}.", path=path, field=dotted)
        return tuple(_convert(args[i], v, path, f"{dotted}[{i}]", meta) for i, v in enumerate(value))
    if origin is list:
        (item,) = get_args(tp)
        if not isinstance(value, list):
            raise ConfigError(f"must be an array, got {_tname(value)}.", path=path, field=dotted)
        return [_convert(item, v, path, f"{dotted}[{i}]", meta) for i, v in enumerate(value)]
    if dataclasses.is_dataclass(tp):
        return build(tp, value, path, dotted)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"must be true or false, got {show(value)}.", path=path, field=dotted)
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"must be an integer, got {show(value)}.", path=path, field=dotted)
        _check_range(value, path, dotted, meta)
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"must be a finite number, got {show(value)}.", path=path, field=dotted)
        try:
            x = float(value)
        except OverflowError:  # an integer beyond ±1.8e308 has no float
            x = math.inf
        if not math.isfinite(x):
            raise ConfigError(f"must be a finite number, got {show(value)}.", path=path, field=dotted)
        _check_range(x, path, dotted, meta)
        return x
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"must be a string, got {show(value)}.", path=path, field=dotted)
        check_text(value, path, dotted, meta)
        return value
    raise TypeError(f"schema has an unsupported type {tp!r} at {dotted}")  # a bug in landsim, not in the input


def check_text(value: str, path: str | None, dotted: str, meta: Any) -> None:
    """The checks of a string field (`param`): printable, a length within [lo, hi] characters and, for a name,
    `NAME_RE`. Raises `ConfigError` naming the field and the fix."""
    lo, hi = meta.get("lo"), meta.get("hi")
    if not value.isprintable():
        bad = next(c for c in value if not c.isprintable())
        raise ConfigError(f"holds the control character {bad!r} ({show(value)}). Write it on one line with printable "
                          "characters only.", path=path, field=dotted)
    if lo is not None and len(value) < lo:
        raise ConfigError("must not be empty. Give it a value, or remove the key to keep the default." if lo == 1 else
                          f"is {len(value)} characters long; it needs at least {lo}.", path=path, field=dotted)
    if hi is not None and len(value) > hi:
        raise ConfigError(f"is {len(value)} characters long ({show(value)}); it must be at most {hi}. Shorten it.",
                          path=path, field=dotted)
    if meta.get("name") and not NAME_RE.fullmatch(value):
        raise ConfigError(f"{show(value)} is not a usable name: it also names files and directories, so it must start "
                          "with a letter, digit or '_' and hold only those and '.', '+', '-' (no '/', no spaces). "
                          "For example \"my-landing_2\".", path=path, field=dotted)


def _check_range(value: float, path: str, dotted: str, meta: Any) -> None:
    lo, hi, unit = meta.get("lo"), meta.get("hi"), meta.get("unit", "")
    u = f" {unit}" if unit else ""
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        bounds = f"from {lo} to {hi}" if lo is not None and hi is not None else (f"at least {lo}" if lo is not None else f"at most {hi}")
        raise ConfigError(f"is out of range: {show(value)}{u}; it must be {bounds}{u}.", path=path, field=dotted)


@functools.lru_cache(maxsize=None)
def _hints(cls: type) -> dict[str, Any]:
    """``get_type_hints(cls)``, once per class: it evaluates every annotation string and dominated loading time."""
    return get_type_hints(cls)


def _base_type(tp: Any) -> Any:
    """``tp`` without ``| None``."""
    if get_origin(tp) in (typing.Union, types.UnionType):
        return next(a for a in get_args(tp) if a is not type(None))
    return tp


def _join(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix else key


def _tname(v: Any) -> str:
    return {dict: "a table", list: "an array", str: "a string", bool: "a boolean", int: "an integer", float: "a number"}.get(
        type(v), type(v).__name__
    )


def _type_text(tp: Any) -> str:
    origin = get_origin(tp)
    if origin is Literal:
        return " | ".join(repr(a) for a in get_args(tp))
    if origin is tuple:
        return f"[{', '.join(_type_text(a) for a in get_args(tp))}]"
    if origin is list:
        return f"array of {_type_text(get_args(tp)[0])}"
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_text(a) for a in get_args(tp) if a is not type(None))
    return getattr(tp, "__name__", str(tp))
