"""Tests of sim/outputs.py with the real closed loop: the recording of a real `landsim run gps-landing` read back with
rerun.chunk.RrdReader (through landsim.sim.rrd_read.read_back / read_column / read_scalars / read_static) and checked
against the trial's summary.json; the .rrd after a normal end, an abort, a crash inside the loop and Ctrl-C;
`--viewer` and `landsim replay` on a machine without a display; and the PNG plots.

Faults are injected into one stage of the real loop (a test-only monkeypatch of a sensor, the scorer or guidance);
the recorder, the loop and the CLI are the real ones.
"""
from __future__ import annotations

import dataclasses
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from landsim.airframes.airframe import hover_command, load_airframe
from landsim.cli import main
from landsim.core.errors import ConfigError
from landsim.core.frames import R_BC_DOWN
from landsim.core.messages import Setpoint
from landsim.estimator.gps_nav import GpsNav
from landsim.guidance.state_machine import Phase
from landsim.scenarios.loader import camera_model, load_pads, load_scenario
from landsim.scenarios.model import Scenario
from landsim.sensors.navigation import Imu
from landsim.sim.loop import PHASE_INDEX, Trial
from landsim.sim.outputs import open_recorder, pad_scene
from landsim.sim.recording import CAMERA, CAMERA_FRAME, TRIAL_RRD
from landsim.sim.recording import CAMERA_DETECTIONS as DETECTIONS
from landsim.sim.rrd_read import RecordingSummary, is_finalised, read_back, read_column, read_scalars, read_static

REPO = Path(__file__).resolve().parents[1]
G = 9.80665

#: Entities the loop writes at the log rate: one row per trace row (the vehicle batch and its derived plots, the
#: scalar batch and the rotor batch of `Trial._send`).
LOG_RATE_ENTITIES = (
    "world/vehicle/true", "world/vehicle/est", "world/vehicle/est_cov",
    "plots/position/true", "plots/position/est", "plots/attitude/true", "plots/attitude/est",
    "plots/pos_error/error", "plots/pos_error/sigma", "plots/att_error/error", "plots/rotors/cmd",
    "plots/wind/north", "plots/wind/east", "plots/wind/down", "plots/guidance/phase", "recorder/trace",
)
#: Static entities of every recording of a scenario with one pad named "pad" (no camera in a GPS landing).
STATIC_ENTITIES = (
    "world", "world/pads/pad/outline", "world/pads/pad/markers",
    "world/vehicle/true/body", "world/vehicle/true/forward", "world/vehicle/est/body", "world/vehicle/est/forward",
)
TRAIL_ENTITIES = ("world/trajectory/true", "world/trajectory/est")


def log_times(sc: Scenario, t_end: float) -> np.ndarray:
    """Times (s) of the trace rows of a trial that ended at t_end: one every 1/log_hz from 0 while t < t_end, then
    the final row the loop's `finally` adds at t_end."""
    n = math.ceil(round(t_end * sc.rates.log_hz, 6))
    return np.append(np.arange(n) / sc.rates.log_hz, t_end)


def short(sc: Scenario, duration_s: float) -> Scenario:
    """The scenario with a shorter time limit."""
    return dataclasses.replace(sc, scenario=dataclasses.replace(sc.scenario, duration_s=duration_s))


def assert_rows_up_to(rrd: Path, sc: Scenario, t_end: float) -> None:
    """Every log-rate entity holds exactly the trace rows up to t_end, and the file is closed properly."""
    assert is_finalised(rrd), f"{rrd} has no footer: the recorder was not closed"
    expect = log_times(sc, t_end)
    s = read_back(rrd)
    for ep in LOG_RATE_ENTITIES:
        assert s.rows[(ep, "sim_time")] == len(expect), ep
    t, _ = read_scalars(rrd, "plots/position/true")
    # Times are stored as integer ns rounded from the float times: ≤ 0.5 ns off.
    np.testing.assert_allclose(t, expect, rtol=0, atol=1e-9)


@dataclass(frozen=True)
class Landing:
    """One real `landsim run gps-landing --plots` and what it wrote."""

    out: Path
    rrd: Path
    sc: Scenario
    summary: dict
    rec: RecordingSummary


@pytest.fixture(scope="module")
def landing(tmp_path_factory) -> Landing:
    out = tmp_path_factory.mktemp("outputs") / "gps"
    assert main(["run", "gps-landing", "--out", str(out), "--plots", "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outcome"] == "landed"  # the checks below need a touchdown
    return Landing(out, out / TRIAL_RRD, load_scenario("gps-landing"), summary, read_back(out / TRIAL_RRD))


# ---------------------------------------------------------------------------------------------- content of a real run
def test_entity_paths_of_a_real_trial(landing: Landing) -> None:
    expected = set(LOG_RATE_ENTITIES) | set(STATIC_ENTITIES) | set(TRAIL_ENTITIES) | {"events"}
    assert landing.rec.entity_paths == expected
    assert landing.rec.application_id == "landsim" and landing.rec.has_blueprint


@pytest.mark.parametrize("run", ["landing", "vision_landing"])
def test_every_recorded_entity_path_is_documented(run: str, request) -> None:
    # docs/rerun.md lists each path in back-quotes in the first column of its entity table; <x> stands for one level.
    doc = (REPO / "docs" / "rerun.md").read_text()
    documented = re.findall(r"^\| `([^`]+)`", doc, flags=re.M)
    patterns = [re.compile(re.sub(r"<[^>]+>", "[^/]+", re.escape(p))) for p in documented]
    paths = request.getfixturevalue(run).rec.entity_paths
    undocumented = [ep for ep in paths if not any(p.fullmatch(ep) for p in patterns)]
    assert not undocumented, f"entity paths missing from docs/rerun.md: {undocumented}"


def test_rows_per_timeline_follow_sim_time_and_log_rate(landing: Landing) -> None:
    sc, s = landing.sc, landing.summary
    t_end = s["sim_time_s"]
    n = len(log_times(sc, t_end))  # e.g. 31.7 s at 25 Hz: 793 rows + the final one
    for ep in LOG_RATE_ENTITIES:
        assert landing.rec.rows[(ep, "sim_time")] == n, ep
        assert landing.rec.rows.get((ep, "camera_frame"), 0) == 0, ep  # no camera in a GPS landing
    for ep in STATIC_ENTITIES:
        assert landing.rec.rows[(ep, "static")] == 1, ep
    for ep in LOG_RATE_ENTITIES[3:]:  # every plot carries its static line styles
        assert landing.rec.rows[(ep, "static")] == 1, ep
    # Trajectory trail: one growing row per whole second (the row at 0 s has one point only, so none), plus the
    # final row at the end when it is not a whole second.
    trail_rows = math.floor(t_end) + (t_end % 1.0 > 1e-9)
    for ep in TRAIL_ENTITIES:
        assert landing.rec.rows[(ep, "sim_time")] == trail_rows, ep
    # One text-log row per guidance transition after the initial "start".
    assert landing.rec.rows[("events", "sim_time")] == len(s["transitions"]) - 1
    assert_rows_up_to(landing.rrd, sc, t_end)


def test_true_position_at_touchdown_matches_summary(landing: Landing) -> None:
    s = landing.summary
    t, xyz = read_column(landing.rrd, "world/vehicle/true", "Transform3D:translation")
    p = np.array(xyz, float).reshape(len(t), 3)
    td, t_td, v_td = np.array(s["touchdown_position_m"]), s["landing_time_s"], s["touchdown_speed_mps"]
    # The last row at or before the touchdown is at most 1/log_hz earlier. In that gap the vehicle descends at the
    # touchdown speed, give or take what an acceleration of at most g changes: |Δz| ≤ v Δt + g Δt²/2. It drifts
    # sideways at less than 0.3 m/s, the approach's settle limit, which the descent holds (GPS position hold).
    k = np.searchsorted(t, t_td + 1e-9) - 1
    dt = t_td - t[k]
    assert 0.0 <= dt < 1.0 / landing.sc.rates.log_hz + 1e-9
    assert p[k, 2] < td[2]  # still above the touchdown point
    assert abs(p[k, 2] - td[2]) <= v_td * dt + 0.5 * G * dt**2 + 1e-6
    assert np.hypot(*(p[k, :2] - td[:2])) <= 0.3 * dt + 1e-6
    # The touchdown point is the pad (scored from the same truth): its horizontal error in summary.json.
    pad = landing.sc.target_pad.position_m
    assert math.isclose(math.hypot(td[0] - pad[0], td[1] - pad[1]), s["touchdown_error_m"], rel_tol=1e-12)
    # The final row is the end of the trial, after the touchdown.
    assert t[-1] == pytest.approx(s["sim_time_s"], abs=1e-9) and t[-1] > t_td


def test_estimate_error_plot_is_est_minus_true(landing: Landing) -> None:
    t, xyz = read_column(landing.rrd, "world/vehicle/true", "Transform3D:translation")
    te, xyz_e = read_column(landing.rrd, "world/vehicle/est", "Transform3D:translation")
    tp, err = read_scalars(landing.rrd, "plots/pos_error/error")
    np.testing.assert_array_equal(t, te)
    np.testing.assert_array_equal(t, tp)
    # Transforms are stored as float32 (Rerun's Translation3D); 20 m in float32 carries ~1e-6 m of rounding.
    d = np.array(xyz_e, float).reshape(-1, 3) - np.array(xyz, float).reshape(-1, 3)
    np.testing.assert_allclose(err[:, :3], d, atol=5e-6)
    np.testing.assert_allclose(err[:, 3], np.linalg.norm(err[:, :3], axis=1), atol=1e-12)
    # GPS-only navigation: the estimate differs from the truth by the GPS drift, decimetres but not metres.
    assert 0.01 < np.median(err[:, 3]) < 3.0


def test_transition_events_match_summary(landing: Landing) -> None:
    t, text = read_column(landing.rrd, "events", "TextLog:text")
    _, level = read_column(landing.rrd, "events", "TextLog:level")
    trs = landing.summary["transitions"][1:]
    np.testing.assert_allclose(t, [tr["t"] for tr in trs], rtol=0, atol=1e-9)
    assert [x[0] for x in text] == [f"{tr['from']} → {tr['to']}: {tr['reason']}" for tr in trs]
    assert [x[0] for x in level] == ["INFO"] * len(trs)
    assert [tr["to"] for tr in trs] == ["descend", "touchdown", "disarmed"]


def test_guidance_phase_series_follows_the_transitions(landing: Landing) -> None:
    t, phase = read_scalars(landing.rrd, "plots/guidance/phase")
    trs = landing.summary["transitions"]
    # A row at time t is logged after that tick's guidance step: it shows the phase of the last transition at or
    # before t.
    t_tr = np.array([tr["t"] for tr in trs])
    idx = np.searchsorted(t_tr, t + 1e-9) - 1
    expect = np.array([PHASE_INDEX[Phase(trs[i]["to"])] for i in idx])
    np.testing.assert_array_equal(phase[:, 0], expect)


def test_rotor_commands_are_normalised_and_off_once_disarming(landing: Landing) -> None:
    t, cmd = read_scalars(landing.rrd, "plots/rotors/cmd")
    n_rotors = 4  # gps-landing flies quad_x
    assert cmd.shape == (len(t), n_rotors)
    t_off = next(tr["t"] for tr in landing.summary["transitions"] if tr["to"] == "touchdown")  # disarm setpoint
    assert np.all((cmd >= 0.0) & (cmd <= 1.0))
    assert np.all(cmd[t >= t_off + 1e-9] == 0.0)
    # In flight the median command is the hover command: on average the thrust carries the weight, give or take
    # the mean vertical acceleration (≤ 1 m/s of descent speed gained over ≥ 20 s: 0.5 % of g) and the vertical
    # drag; thrust grows about as the command squared, so the command is off by about half that: well inside 5 %.
    hover = hover_command(load_airframe(landing.sc.scenario.airframe), G)
    flying = t < landing.summary["landing_time_s"]
    assert np.median(cmd[flying]) == pytest.approx(hover, rel=0.05)


def test_wind_series_are_the_three_ned_components(landing: Landing) -> None:
    t_ref, _ = read_scalars(landing.rrd, "plots/position/true")
    for axis in ("north", "east", "down"):
        t, v = read_scalars(landing.rrd, f"plots/wind/{axis}")
        np.testing.assert_array_equal(t, t_ref)
        assert v.shape == (len(t), 1) and np.all(np.isfinite(v))
    # The scenario's steady wind is 1.0 m/s north, 1.5 m/s east, none down, plus light (milspec 1) turbulence:
    # the sign and order of the components are what a swapped axis would break.
    _, n = read_scalars(landing.rrd, "plots/wind/north")
    _, e = read_scalars(landing.rrd, "plots/wind/east")
    _, d = read_scalars(landing.rrd, "plots/wind/down")
    assert 0 < n.mean() < e.mean() and abs(d.mean()) < 0.5 * n.mean()


def test_pad_scene_is_the_scenario_pad(landing: Landing) -> None:
    (pad, is_target), = load_pads(landing.sc)
    scene = pad_scene(pad, is_target)
    pos = read_static(landing.rrd, "world/pads/pad/markers", "Points3D:positions")[-1]
    labels = read_static(landing.rrd, "world/pads/pad/markers", "Points3D:labels")[-1]
    np.testing.assert_allclose(np.array(pos), pad.markers_w(), atol=1e-6)  # float32 positions of metre-scale points
    assert tuple(labels) == scene.marker_names == tuple(pad.model.names)
    outline = read_static(landing.rrd, "world/pads/pad/outline", "LineStrips3D:labels")[-1]
    assert outline == ["pad (target)"]
    # The blink model evaluates the real pad: the finder markers are always lit (docs/pad_format.md).
    lit = scene.lit_fn(0.37)
    assert lit.shape == (len(scene.roles),)
    assert all(lit[i] for i, r in enumerate(scene.roles) if r == "finder")


def test_plots_of_the_real_trial(landing: Landing) -> None:
    names = {"trajectory_top.png", "trajectory_side.png", "error.png", "touchdown.png"}
    for name in names:
        assert (landing.out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name


# ------------------------------------------------------------------------------ camera view of a real vision landing
@pytest.fixture(scope="module")
def vision_landing(tmp_path_factory) -> Landing:
    """One real `landsim run led-landing` (geometric camera at 10 fps)."""
    out = tmp_path_factory.mktemp("outputs") / "led"
    assert main(["run", "led-landing", "--out", str(out), "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    return Landing(out, out / TRIAL_RRD, load_scenario("led-landing"), summary, read_back(out / TRIAL_RRD))


def test_recorded_camera_is_the_scenario_camera(vision_landing: Landing) -> None:
    c = vision_landing.sc.camera
    cam = camera_model(vision_landing.sc)
    # fx = fy = (W/2) / tan(HFOV/2): 512 px for 1024 px and 90°; principal point at the image centre (W−1)/2, (H−1)/2.
    assert cam.fx == pytest.approx((c.width / 2) / math.tan(math.radians(c.hfov_deg) / 2), rel=1e-12)
    assert (cam.cx, cam.cy) == ((c.width - 1) / 2, (c.height - 1) / 2)
    np.testing.assert_array_equal(cam.R_bc, R_BC_DOWN)
    np.testing.assert_array_equal(cam.lever_b, c.lever_arm_m)
    rrd = vision_landing.rrd
    K = np.array(read_static(rrd, CAMERA, "Pinhole:image_from_camera")[-1][0]).reshape(3, 3).T  # stored column-major
    np.testing.assert_allclose(K, [[cam.fx, 0, cam.cx], [0, cam.fy, cam.cy], [0, 0, 1]], rtol=1e-6)  # float32
    assert read_static(rrd, CAMERA, "Pinhole:resolution")[-1] == [[float(c.width), float(c.height)]]
    mount = np.array(read_static(rrd, CAMERA, "Transform3D:mat3x3")[-1][0]).reshape(3, 3).T
    np.testing.assert_allclose(mount, R_BC_DOWN, atol=1e-7)
    np.testing.assert_allclose(read_static(rrd, CAMERA, "Transform3D:translation")[-1][0], c.lever_arm_m, atol=1e-7)


def test_detections_one_row_per_camera_frame(vision_landing: Landing) -> None:
    sc, s = vision_landing.sc, vision_landing.summary
    rate = sc.camera.rate_hz
    n_frames = math.ceil(round(s["sim_time_s"] * rate, 6))  # frames at k / rate while t < the end
    for ep in (DETECTIONS, "world/pads/pad/markers"):
        k, _ = read_column(vision_landing.rrd, ep, "Points2D:positions" if ep == DETECTIONS else "Points3D:colors",
                           CAMERA_FRAME)
        np.testing.assert_array_equal(k, np.arange(n_frames))
    t, _ = read_column(vision_landing.rrd, DETECTIONS, "Points2D:positions")
    np.testing.assert_allclose(t, np.arange(n_frames) / rate, rtol=0, atol=1e-9)


def test_detection_labels_name_markers_once_identified(vision_landing: Landing) -> None:
    s = vision_landing.summary
    assert s["identified_s"] is not None
    t, labels = read_column(vision_landing.rrd, DETECTIONS, "Points2D:labels")
    _, colors = read_column(vision_landing.rrd, DETECTIONS, "Points2D:colors")
    names = set(load_pads(vision_landing.sc)[0][0].model.names)
    before = [lab for ti, lab in zip(t, labels) if ti < s["identified_s"] - 1e-6]
    after = [lab for ti, lab in zip(t, labels) if ti >= s["identified_s"] - 1e-6]
    assert before and all(x == "?" for lab in before for x in lab)  # nothing named before identification
    named = [x for lab in after for x in lab if x != "?"]
    assert named and set(named) <= names
    # Named points are drawn green, unidentified ones orange (colours are packed RGBA).
    green, orange = 0x28C85AFF, 0xFF961EFF
    for lab, col in zip(labels, colors):
        assert [c == green for c in col] == [x != "?" for x in lab]
        assert all(c in (green, orange) for c in col)


# --------------------------------------------------------------------------------------------------- no lost data
def test_normal_end_leaves_a_finalised_file(landing: Landing) -> None:
    assert is_finalised(landing.rrd)


def test_abort_keeps_every_row_and_logs_the_abort(tmp_path: Path, monkeypatch) -> None:
    # gps-landing guidance has no abort path yet: declare one at 6 s (test fault) and hold the estimated position,
    # as an abort would; the trial then flies on to its (shortened) time limit.
    sc = short(load_scenario("gps-landing"), 9.0)
    t_abort = 6.0
    with open_recorder(sc, tmp_path, rrd=True, viewer=False) as rec:
        trial = Trial(sc, rec)
        guid = trial.guidance
        real_step = guid.step

        def step(inp):  # noqa: ANN001, ANN202
            if inp.t < t_abort - 1e-9:
                return real_step(inp)
            if guid.phase != Phase.ABORT:
                guid._go(inp.t, Phase.ABORT, "test: injected abort")
            return Setpoint("position", inp.p_w, (0.0, 0.0, 0.0), guid.yaw)

        monkeypatch.setattr(guid, "step", step)
        res = trial.run()
    assert res.summary.outcome == "aborted"
    rrd = tmp_path / TRIAL_RRD
    assert_rows_up_to(rrd, sc, 9.0)
    t, text = read_column(rrd, "events", "TextLog:text")
    assert text[-1] == ["approach → abort: test: injected abort"] and t[-1] == pytest.approx(t_abort, abs=1e-9)
    tp, phase = read_scalars(rrd, "plots/guidance/phase")
    np.testing.assert_array_equal(phase[tp >= t_abort - 1e-9, 0], PHASE_INDEX[Phase.ABORT])


def test_timeout_keeps_every_row(tmp_path: Path) -> None:
    sc = short(load_scenario("gps-landing"), 5.0)  # ends mid-approach
    with open_recorder(sc, tmp_path, rrd=True, viewer=False) as rec:
        res = Trial(sc, rec).run()
    assert res.summary.outcome == "timeout"
    assert_rows_up_to(tmp_path / TRIAL_RRD, sc, 5.0)


def test_crash_inside_the_loop_keeps_rows_up_to_the_crash(tmp_path: Path, monkeypatch, capsys) -> None:
    # Test fault: the GPS update of the navigation filter raises at the first fix at or after 12 s.
    sc = load_scenario("gps-landing")
    imu_hz = sc.imu.rate_hz
    crash: list[float] = []
    real = GpsNav.update_gps

    def update_gps(self, fix):  # noqa: ANN001, ANN202
        if fix.t >= 12.0 - 1e-9:
            crash.append(round(fix.t * imu_hz) / imu_hz)  # the fix time is JSBSim's clock: snap to the loop's tick
            raise RuntimeError("test fault: GPS update failed")
        return real(self, fix)

    monkeypatch.setattr(GpsNav, "update_gps", update_gps)
    out = tmp_path / "crash"
    assert main(["run", "gps-landing", "--out", str(out), "--quiet"]) == 1
    assert "test fault: GPS update failed" in (out / "error.log").read_text()
    assert "internal fault" in capsys.readouterr().err
    assert not (out / "summary.json").exists()
    # The loop's `finally` logs one last row at the crash tick and hands every row to the recorder.
    assert_rows_up_to(out / TRIAL_RRD, sc, crash[0])


def test_crash_in_the_truth_logging_keeps_the_rows_logged_before(tmp_path: Path, monkeypatch) -> None:
    # Test fault: the vehicle's wind read-out (used only for the log row) fails from 12 s on.
    sc = load_scenario("gps-landing")
    with pytest.raises(RuntimeError, match="test fault"):
        with open_recorder(sc, tmp_path, rrd=True, viewer=False) as rec:
            trial = Trial(sc, rec)
            vehicle, real = trial.vehicle, trial.vehicle.wind_row

            def wind_row():  # noqa: ANN202
                if vehicle.t >= 12.0 - 1e-9:
                    raise RuntimeError("test fault: wind read-out failed")
                return real()

            monkeypatch.setattr(vehicle, "wind_row", wind_row)
            trial.run()
    t, _ = read_scalars(tmp_path / TRIAL_RRD, "plots/position/true")
    # Every row logged before the fault: k / log_hz for t < 12 s (the row at 12 s itself could not be made).
    np.testing.assert_allclose(t, log_times(sc, 12.0)[:-1], rtol=0, atol=1e-9)


def test_ctrl_c_from_the_progress_callback_keeps_rows_up_to_then(tmp_path: Path) -> None:
    sc = load_scenario("gps-landing")
    t_stop = 8.0  # a log row time (8.0 × 25 Hz is whole): the progress callback runs after that row

    def progress(t: float, _total: float) -> None:
        if t >= t_stop - 1e-9:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        with open_recorder(sc, tmp_path, rrd=True, viewer=False) as rec:
            Trial(sc, rec).run(progress)
    rrd = tmp_path / TRIAL_RRD
    assert is_finalised(rrd)
    t, _ = read_scalars(rrd, "plots/position/true")
    # Every row up to and including the one at the interrupt. (The loop's `finally` then logs a second row at the
    # same tick, since the loop never advanced past it: a repeated time, no lost data.)
    np.testing.assert_allclose(np.unique(t), log_times(sc, t_stop), rtol=0, atol=1e-9)
    assert t[-1] == pytest.approx(t_stop, abs=1e-9)


def test_ctrl_c_through_the_cli_exits_130_with_the_recording(tmp_path: Path, monkeypatch, capsys) -> None:
    # Test fault: Ctrl-C arrives during the IMU sample of the tick at 7 s (before that tick's log row).
    real = Imu.sample

    def sample(self, t, f_b, omega_b):  # noqa: ANN001, ANN202
        if t >= 7.0 - 1e-9:
            raise KeyboardInterrupt
        return real(self, t, f_b, omega_b)

    monkeypatch.setattr(Imu, "sample", sample)
    out = tmp_path / "int"
    assert main(["run", "gps-landing", "--out", str(out), "--quiet"]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert_rows_up_to(out / TRIAL_RRD, load_scenario("gps-landing"), 7.0)


# ---------------------------------------------------------------------------------------- viewer and replay headless
@pytest.fixture
def headless(monkeypatch) -> None:
    """No display, as on this machine and any CI runner."""
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)


def test_viewer_without_display_exits_2_with_a_message(tmp_path: Path, headless, capsys) -> None:
    out = tmp_path / "v"
    assert main(["run", "gps-landing", "--viewer", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "--viewer" in err and "Rerun viewer" in err and "Traceback" not in err
    assert not (out / "error.log").exists() and not (out / TRIAL_RRD).exists()


def test_open_recorder_refuses_a_viewer_without_display(tmp_path: Path, headless) -> None:
    with pytest.raises(ConfigError, match="viewer"):
        open_recorder(load_scenario("gps-landing"), tmp_path, rrd=True, viewer=True)
    assert not (tmp_path / TRIAL_RRD).exists()


def test_replay_without_display_exits_2_with_a_message(landing: Landing, headless, capsys) -> None:
    assert main(["replay", str(landing.rrd)]) == 2
    err = capsys.readouterr().err
    assert "landsim replay: cannot start the Rerun viewer" in err and "Traceback" not in err


def test_replay_of_a_missing_file_exits_2_naming_it(tmp_path: Path, capsys) -> None:
    missing = tmp_path / "nope.rrd"
    assert main(["replay", str(missing)]) == 2
    err = capsys.readouterr().err
    assert str(missing) in err and "no such recording file" in err


def test_disabled_recorder_writes_nothing(tmp_path: Path) -> None:
    sc = short(load_scenario("gps-landing"), 1.0)
    with open_recorder(sc, tmp_path, rrd=False, viewer=False) as rec:
        assert not rec.enabled
        Trial(sc, rec).run()
    assert list(tmp_path.iterdir()) == []
