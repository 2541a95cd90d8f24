"""A run's outputs: where they go (checked before any work starts), the Rerun recording's scene (pads, camera) and
the PNG plots, built from the scenario.

An output directory never holds the files of two runs: `claim_out_dir` refuses a directory that already holds
files unless ``--overwrite`` is given, and then removes the earlier run's files (and only files landsim writes)
before the new run starts. A run that fails late leaves its own files only (``error.log`` says why).
"""
from __future__ import annotations

import fnmatch
import os
import tempfile
from pathlib import Path

import numpy as np

from landsim.core.errors import ConfigError
from landsim.pads.pad import PlacedPad
from landsim.scenarios.loader import camera_model, load_pads
from landsim.scenarios.model import Scenario
from landsim.sim.plots import TrialTrace, write_plots
from landsim.sim.recording import PadScene, TrialRecorder, ViewerUnavailableError, recorder_for_run


#: The files landsim writes into an output directory (`landsim run`, `landsim reproduce`): the only ones
#: ``--overwrite`` removes.
RUN_FILES = ("summary.json", "trial.rrd", "error.log", "report.md", "report.json", "*.png")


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


def pad_scene(pad: PlacedPad, is_target: bool) -> PadScene:
    """The recorder's view of a placed pad, with its blink schedule."""
    m = pad.model
    return PadScene(
        name=pad.name, is_target=is_target, p_w=np.asarray(pad.p_w, float), yaw_rad=pad.yaw, size_m=m.side_m,
        marker_names=tuple(m.names), roles=tuple(m.roles), markers_w=pad.markers_w(),
        lit_fn=lambda t, pad=pad: np.array([pad.is_lit(n, t) for n in pad.model.names]),
    )


def open_recorder(sc: Scenario, out: Path, *, rrd: bool, viewer: bool) -> TrialRecorder:
    """The run's recorder (disabled with neither a file nor a viewer), with the static scene already logged.

    Raises:
        ConfigError: ``viewer`` was asked for but no Rerun viewer can start here (no display, or no ``rerun``
            executable): the CLI prints the message and exits with status 2, as for any unusable option.
    """
    try:
        rec = recorder_for_run(out, rrd=rrd, viewer=viewer,
                               recording_name=f"{sc.scenario.name} seed {sc.scenario.seed}")
    except ViewerUnavailableError as e:
        raise ConfigError(str(e), field="--viewer") from None
    try:
        rec.log_scene([pad_scene(p, t) for p, t in load_pads(sc)], camera_model(sc) if sc.camera.enabled else None)
    except BaseException:
        rec.close()  # a half-written scene still leaves a finalised, readable file
        raise
    return rec


def write_trial_plots(out: Path, sc: Scenario, result) -> list[Path]:  # noqa: ANN001 (sim.loop.TrialResult)
    """PNG plots of a finished trial: trajectory top and side, error against time, touchdown on the target pad."""
    tr = result.trace
    trace = TrialTrace.from_poses(tr.t, tr.p_true, tr.q_true, tr.p_est, tr.q_est)
    pads = load_pads(sc)
    target = next((p for p, is_t in pads if is_t), pads[0][0] if pads else None)
    td = result.summary.touchdown_position_m
    if target is None:
        centre, size, yaw, markers = np.array(sc.start.position_m) * [1, 1, 0], 1.0, 0.0, None
    else:
        centre, size, yaw, markers = target.p_w, target.model.side_m, target.yaw, target.markers_w()
    return write_plots(out, trace, None if td is None else np.array(td), centre, size, pad_yaw_rad=yaw, markers_w=markers)


