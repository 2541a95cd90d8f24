"""Strict JSON for every file landsim writes: no ``NaN`` or ``Infinity`` (which most JSON readers refuse), ``null``
for an undefined number, and an atomic write so that a file is either the old one or the whole new one."""
from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np


def strict(obj: Any) -> Any:
    """``obj`` as plain JSON values: a non-finite number becomes None (``null``: the quantity is undefined, e.g.
    the mean error of a campaign where no trial landed), numpy scalars and arrays become numbers and lists, tuples
    become lists, mapping keys become strings."""
    if isinstance(obj, bool) or obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, (float, np.floating)):
        x = float(obj)
        return x if math.isfinite(x) else None
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.ndarray):
        return strict(obj.tolist())
    if isinstance(obj, Mapping):
        return {str(k): strict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict(v) for v in obj]
    raise TypeError(f"not JSON-serialisable: {type(obj).__name__}")  # a bug in landsim, not in the input


def dumps(obj: Any, indent: int | None = 2) -> str:
    """Strict JSON text of ``obj`` (`strict`, then ``allow_nan=False``), ending in a newline."""
    return json.dumps(strict(obj), indent=indent, allow_nan=False) + "\n"


def write_json(path: Path, obj: Any, indent: int | None = 2) -> None:
    """Write ``obj`` as strict JSON to ``path`` atomically: a temporary file in the same directory, renamed over
    ``path`` once complete, so a crash mid-write never leaves half a file (nor destroys the previous one)."""
    write_text(path, dumps(obj, indent))


def write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (a temporary file in the same directory, then ``os.replace``)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o644)  # mkstemp's 0600 would make results unreadable to others
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
