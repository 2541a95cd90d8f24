"""A run's outputs besides the summary: the Rerun recording's scene (pads, camera) and the PNG plots, built from the
scenario. Where outputs may go is `landsim.sim.output_dir`."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from landsim.core.errors import ConfigError
from landsim.pads.pad import PlacedPad
from landsim.scenarios.loader import camera_model, load_pads
from landsim.scenarios.model import Scenario
from landsim.sim.plots import TrialTrace, write_plots
from landsim.sim.recording import PadScene, TrialRecorder, ViewerUnavailableError, recorder_for_run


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


