"""Reading a trial recording (.rrd) back: what it holds, its columns, whether it was finalised; and replay.

For tests, checks and users' own scripts; the writer is ``landsim.sim.recording``. Uses ``rerun.chunk.RrdReader``.
"""
from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from landsim.core.errors import ConfigError
from landsim.sim.recording import FLIGHT_RECORDER, SIM_TIME, ViewerUnavailableError, check_viewer_available


@dataclass(frozen=True)
class RecordingSummary:
    """What an .rrd holds, for tests and checks.

    Attributes:
        application_id: the recording's application id.
        entity_paths: every entity path with data (without the leading '/'; Rerun's ``__properties`` excluded).
        rows: (entity path, timeline) → number of rows; static rows count under the timeline ``"static"``.
        has_blueprint: the file also holds a blueprint store.
    """

    application_id: str
    entity_paths: frozenset[str]
    rows: Mapping[tuple[str, str], int]
    has_blueprint: bool


def _open_reader(path: Path):  # -> rerun.chunk.RrdReader
    """RrdReader on ``path``, or ConfigError naming the file if it is missing or not an .rrd."""
    from rerun.chunk import RrdReader

    p = Path(path)
    if not p.is_file():
        raise ConfigError("no such recording file; give the path of a trial.rrd written by 'landsim run'.", path=str(p))
    try:
        import warnings

        with warnings.catch_warnings():  # an .rrd cut off by a hard kill has no footer; stream() still reads it
            warnings.simplefilter("ignore")
            reader = RrdReader(p)
            if not reader.recordings():
                raise ValueError("no recording store in the file")
    except Exception as e:
        if isinstance(e, ConfigError):
            raise
        raise ConfigError(
            f"not a readable Rerun recording ({e}); give a .rrd written by 'landsim run' with rerun-sdk 0.41.",
            path=str(p),
        ) from e
    return reader


def read_back(path: Path) -> RecordingSummary:
    """Entity paths and rows per (entity, timeline) of an .rrd (works on files without a footer too)."""
    reader = _open_reader(path)
    rows: dict[tuple[str, str], int] = {}
    paths: set[str] = set()
    for ch in reader.stream().to_chunks():
        ep = ch.entity_path.lstrip("/")
        if ep.startswith("__"):
            continue
        paths.add(ep)
        for tl in ch.timeline_names if not ch.is_static else ["static"]:
            rows[(ep, tl)] = rows.get((ep, tl), 0) + ch.num_rows
    return RecordingSummary(
        application_id=reader.recordings()[0].application_id,
        entity_paths=frozenset(paths),
        rows=rows,
        has_blueprint=bool(reader.blueprints()),
    )


def read_column(path: Path, entity: str, component: str, timeline: str = SIM_TIME) -> tuple[np.ndarray, list]:
    """Times (s, or frame index for sequence timelines) and values of one component, sorted by time.

    ``component`` is Rerun's column name, e.g. ``"Scalars:scalars"`` or ``"Transform3D:translation"``;
    values come back as Python lists per row (one list per row, as Rerun stores batches).
    """
    reader = _open_reader(path)
    target = "/" + entity.lstrip("/")
    ts: list[np.ndarray] = []
    vals: list = []
    for ch in reader.stream().to_chunks():
        if ch.entity_path != target or ch.is_static:
            continue
        rb = ch.to_record_batch()
        if component not in rb.schema.names or timeline not in rb.schema.names:
            continue
        tcol = rb.column(timeline)
        tv = tcol.cast("int64").to_numpy(zero_copy_only=False)
        ts.append(tv * 1e-9 if str(tcol.type).startswith("duration") else tv.astype(float))
        vals.extend(rb.column(component).to_pylist())
    if not ts:
        return np.zeros(0), []
    t = np.concatenate(ts)
    order = np.argsort(t, kind="stable")
    return t[order], [vals[i] for i in order]


def read_scalars(path: Path, entity: str) -> tuple[np.ndarray, np.ndarray]:
    """Times (s), shape (n,), and values, shape (n, k), of a scalar entity such as ``plots/pos_error/error``;
    (0,) and (0, 0) for an entity the file does not hold."""
    t, v = read_column(path, entity, "Scalars:scalars")
    return t, np.array(v, dtype=float).reshape(len(t), -1 if len(t) else 0)


def read_flight_recorder(path: Path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The flight recorder of a trial (``recorder/trace``, `landsim.sim.recording.FLIGHT_RECORDER`): times (s),
    shape (n,), and its columns by name, each (n,) or (n, k) (``p_true`` (n, 3) m, ``q_true`` (n, 4), ``p_est``,
    ``q_est``, ``phase``). It holds the trace up to about a second before even a killed run's end."""
    t, v = read_scalars(path, FLIGHT_RECORDER)
    names = read_static(path, FLIGHT_RECORDER, "SeriesLines:names")
    names = names[-1] if names else []
    cols: dict[str, list[int]] = {}
    for i, nm in enumerate(names):
        cols.setdefault(nm.split("[", 1)[0], []).append(i)
    return t, {nm: (v[:, idx[0]] if len(idx) == 1 else v[:, idx]) if len(t) else np.zeros((0, len(idx)))
               for nm, idx in cols.items()}


def read_static(path: Path, entity: str, component: str) -> list:
    """Values of one static component (one list per row; the last static row is what the viewer shows), e.g.
    ``read_static(f, "world/pads/pad/markers", "Points3D:positions")[-1]``; [] if the entity has none."""
    reader = _open_reader(path)
    target = "/" + entity.lstrip("/")
    vals: list = []
    for ch in reader.stream().to_chunks():
        if ch.entity_path != target or not ch.is_static:
            continue
        rb = ch.to_record_batch()
        if component in rb.schema.names:
            vals.extend(rb.column(component).to_pylist())
    return vals


def is_finalised(path: Path) -> bool:
    """True if the .rrd was closed properly: it has its footer (manifest), so ``RrdReader(path).store()`` works.

    A file cut off by a hard kill has no footer; ``read_back`` still reads what it holds."""
    import warnings

    from rerun.chunk import RrdReader

    try:
        with warnings.catch_warnings():
            # rerun warns "RRD file has no footer/manifest" and falls back to a scan: that is the unfinished file.
            warnings.filterwarnings("error", message=".*no footer")
            reader = RrdReader(Path(path))
            return bool(reader.recordings()) and reader.store() is not None
    except Exception:
        return False


def blueprint_views(path: Path) -> list[tuple[str, str]]:
    """(view class, origin) of every view in the .rrd's blueprint stores, e.g. ``("3D", "world")``."""
    reader = _open_reader(path)
    views: list[tuple[str, str]] = []
    for store in reader.blueprints():
        for ch in reader.stream(store=store).to_chunks():
            rb = ch.to_record_batch()
            names = rb.schema.names
            if "ViewBlueprint:class_identifier" not in names or "ViewBlueprint:space_origin" not in names:
                continue
            for cls, origin in zip(rb.column("ViewBlueprint:class_identifier").to_pylist(),
                                   rb.column("ViewBlueprint:space_origin").to_pylist()):
                views.append((cls[0], origin[0]))
    return views


def replay(path: Path) -> int:
    """Open a recording in the Rerun viewer; exit code 0, or 2 with a clear message on stderr."""
    try:
        _open_reader(Path(path))
        exe = check_viewer_available()
    except (ConfigError, ViewerUnavailableError) as e:
        print(f"landsim replay: {e}", file=sys.stderr)
        return 2
    try:
        proc = subprocess.Popen([exe, str(path)], env={**os.environ, "RERUN_APP_ONLY": "true"})
    except OSError as e:
        print(f"landsim replay: cannot start the Rerun viewer '{exe}': {e}", file=sys.stderr)
        return 2
    try:  # a viewer that cannot open a window dies at once: report it instead of returning 0
        rc = proc.wait(timeout=3.0)
    except subprocess.TimeoutExpired:
        return 0
    if rc != 0:
        print(f"landsim replay: the Rerun viewer exited with status {rc}; open {path} with 'rerun {path}' "
              "on a machine with a display.", file=sys.stderr)
        return 2
    return 0


# ---------------------------------------------------------------------- benchmark
