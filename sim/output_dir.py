"""Where a command's outputs go, checked before any work starts (light: no plotting or recording imports, so a bad
path is reported at once).

An output directory never holds the files of two runs: `claim_out_dir` refuses a directory that already holds
files unless ``--overwrite`` is given, and then removes the earlier run's files (and only files landsim writes)
before the new run starts. A run that fails late therefore leaves its own files only (``error.log`` says why), and
two good runs never replace each other's files silently. A single output file (``--json``) is probed writable
before the work and written atomically after it (`landsim.core.jsonout`).
"""
from __future__ import annotations

import fnmatch
import os
import tempfile
from pathlib import Path

from landsim.core.errors import ConfigError


#: The files landsim writes into an output directory (`landsim run`, `landsim reproduce`): the only ones
#: ``--overwrite`` removes.
RUN_FILES = ("summary.json", "trial.rrd", "trial.tlog", "mavlink.json", "error.log", "report.md", "report.json", "*.png")


def _writable_dir(d: Path, what: str, flag: str) -> None:
    """Create directory ``d`` if needed and prove it writable by creating and removing a file in it."""
    try:
        d.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=d, prefix=".landsim-probe-")
        os.close(fd)
        os.unlink(probe)
    except (OSError, ValueError) as e:  # ValueError: a path the OS cannot take
        why = e.strerror if isinstance(e, OSError) and e.strerror else str(e)
        raise ConfigError(f"cannot write {what} there: {why}. Pass a writable {flag}.", path=str(d),
                          field=flag) from None


def claim_out_dir(out: Path, *, overwrite: bool, flag: str = "--out") -> None:
    """Make ``out`` a writable directory that holds no other run's files, before any work starts.

    An empty or new directory is used as is. One that holds files is refused unless ``overwrite``; with it, the
    earlier run's files (`RUN_FILES`) are removed first, and a directory holding anything else is refused, so
    ``--overwrite`` never deletes a file landsim did not write.

    Raises:
        ConfigError: ``out`` is a file, holds files (without ``overwrite``) or foreign files, or is not writable.
    """
    out = Path(out)
    try:
        is_file = out.exists() and not out.is_dir()
        entries = sorted(out.iterdir()) if out.is_dir() else []
    except OSError as e:
        raise ConfigError(f"cannot read the output directory: {e.strerror}. Pass another {flag} DIR.", path=str(out),
                          field=flag) from None
    if is_file:
        raise ConfigError(f"is a file, not a directory. Pass a directory as {flag} (a new or empty one).",
                          path=str(out), field=flag)
    if entries:
        names = ", ".join(p.name for p in entries[:5]) + (", …" if len(entries) > 5 else "")
        if not overwrite:
            raise ConfigError(f"already holds files ({names}), perhaps of an earlier run. Pass --overwrite to replace "
                              f"that run, or a new {flag} DIR; two runs' files never share a directory.",
                              path=str(out), field=flag)
        foreign = [p.name for p in entries if not (p.is_file() and any(fnmatch.fnmatch(p.name, g) for g in RUN_FILES))]
        if foreign:
            raise ConfigError(f"holds files landsim did not write ({', '.join(foreign[:5])}); --overwrite replaces "
                              f"only a run's own files ({', '.join(RUN_FILES)}). Pass another {flag} DIR.",
                              path=str(out), field=flag)
        for p in entries:
            try:
                p.unlink()
            except OSError as e:
                raise ConfigError(f"cannot remove the earlier run's {p.name}: {e.strerror}. Remove it or pass another "
                                  f"{flag} DIR.", path=str(out), field=flag) from None
    _writable_dir(out, "the run's files", flag)


def check_out_file(path: Path, flag: str) -> None:
    """Check, before any work starts, that the file ``path`` can be written at the end (its directory is created);
    an existing file is replaced whole at the end (`landsim.core.jsonout.write_json`).

    Raises:
        ConfigError: ``path`` is a directory, or its directory cannot be created or written.
    """
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"is a directory. Pass a file path as {flag}, e.g. {path / 'out.json'}.", path=str(path),
                          field=flag)
    if path.exists() and not path.is_file():
        raise ConfigError(f"is not a regular file. Pass a file path as {flag}.", path=str(path), field=flag)
    _writable_dir(path.parent, "the file", flag)
