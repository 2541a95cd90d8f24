"""Tests of sim/recording.py: the .rrd is read back with rerun.chunk.RrdReader (via read_back / read_column)
and checked for entity paths, rows per timeline and values, after a normal end, an exception, Ctrl-C."""
from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from landsim.core.camera import CameraModel
from landsim.core.errors import ConfigError
from landsim.core.rotations import attitude_error, euler_to_quat, quat_to_dcm
from landsim.sim.recording import (
    STANDARD_GROUPS,
    PadScene,
    TrialRecorder,
    ViewerUnavailableError,
    attitude_error_deg,
    covariance_ellipsoids,
    dcm_to_quat_xyzw_batch,
    recorder_for_run,
)
from landsim.sim.rrd_read import (
    blueprint_views,
    is_finalised,
    read_back,
    read_column,
    read_scalars,
    read_static,
    replay,
)

RATE_HZ = 200.0
CAM_HZ = 10.0
REPO = Path(__file__).resolve().parents[1]

# SPEC §2 default pad, units of a = 1.5 m, pad frame = world (yaw 0, centre at the origin).
A_M = 1.5
NAMES = ("D", "A", "E", "C", "G", "B", "F", "X", "Y", "Z")
ROLES = ("finder",) * 7 + ("active",) * 3
XY_A = np.array([[0, 0], [2, -2], [2, 2], [-2, 2], [-2, -2], [-1, 1], [-1, -1], [0, -2], [0, 2], [-1, 0]], float)
MARKERS_W = np.column_stack([A_M * XY_A, np.zeros(10)])


def _pad(lit_fn=None) -> PadScene:
    """The default LED pad as a PadScene."""
    return PadScene("led", True, np.zeros(3), 0.0, 4 * A_M, NAMES, ROLES, MARKERS_W, lit_fn=lit_fn)


def _camera() -> CameraModel:
    """SPEC §3 camera: 1024×768, HFOV 90° (fx = fy = 512 px), centred principal point, mounted looking down."""
    return CameraModel.from_fov(1024, 768, 90.0)


def _synthetic(seconds: float, est_from_s: float, seed: int = 0):
    """Synthetic trial at 200 Hz: approach and descent, pitch 2°, estimate with noise from est_from_s on."""
    rng = np.random.default_rng(seed)
    n = int(round(seconds * RATE_HZ))
    t = np.arange(n) / RATE_HZ
    p = np.column_stack([50 - 5 * np.minimum(t, 10), 0.1 * t, -30 + 2 * np.clip(t - 10, 0, 15)])
    q = np.tile(euler_to_quat(0.0, np.radians(2.0), 0.0), (n, 1))
    p_est = p + rng.normal(0.0, 0.3, (n, 3))
    # Estimated attitude: truth rotated by a small random rotation (≤ ~1°).
    q_est = np.array([euler_to_quat(*(np.radians([0.0, 2.0, 0.0]) + rng.normal(0, 0.01, 3))) for _ in range(n)])
    P = np.diag([0.04, 0.09, 0.16])  # σ = 0.2, 0.3, 0.4 m
    has_est = t >= est_from_s
    return t, p, q, p_est, q_est, P, has_est


def _run_trial(path: Path, seconds: float = 10.0, est_from_s: float = 2.0, flush_every: int = 700):
    """Log a synthetic trial with every kind of content and return what was logged."""
    t, p, q, pe, qe, P, has_est = _synthetic(seconds, est_from_s)
    cam_every = int(RATE_HZ / CAM_HZ)
    n_frames = 0
    with TrialRecorder(path, recording_name="test", flush_every=flush_every) as rec:
        rec.log_scene([_pad()], _camera())
        rec.log_event(0.0, "trial start")
        for i in range(len(t)):
            if has_est[i]:
                rec.log_vehicle(t[i], p[i], q[i], pe[i], qe[i], P)
            else:
                rec.log_vehicle(t[i], p[i], q[i])
            rec.log_scalars(t[i], {"filter/nis": float(i % 7), "wind/north": 0.5})
            rec.log_rotors(t[i], np.array([0.5, 0.51, 0.52, 0.53]))
            if i % cam_every == 0:
                k = i // cam_every
                # Frame k sees k % 4 points, the first one identified as D.
                pts = np.tile([[100.0 + k, 200.0]], (k % 4, 1))
                labels = ["D"] + [None] * (k % 4 - 1) if k % 4 else []
                lit = np.ones(10, bool)
                lit[7:] = k % 2 == 0
                rec.log_camera_frame(
                    t[i], k, points_px=pts, labels=labels, marker_states={"led": lit},
                    ident_text=f"X identified: {k >= 20}",
                )
                n_frames += 1
        rec.log_event(t[-1], "LANDED")
    return t, p, q, pe, qe, P, has_est, n_frames


@pytest.fixture(scope="module")
def trial(tmp_path_factory):
    """One 10 s synthetic trial shared by the read-back tests."""
    path = tmp_path_factory.mktemp("rrd") / "trial.rrd"
    return path, _run_trial(path)


def test_entity_paths_and_rows_per_timeline(trial) -> None:
    path, (t, p, q, pe, qe, P, has_est, n_frames) = trial
    s = read_back(path)
    n, n_est = len(t), int(has_est.sum())
    assert s.application_id == "landsim" and s.has_blueprint
    expected = {
        "world", "world/pads/led/outline", "world/pads/led/markers", "world/vehicle/true", "world/vehicle/est",
        "world/vehicle/est_cov", "world/vehicle/true/camera", "world/vehicle/true/camera/detections",
        "world/trajectory/true", "world/trajectory/est", "events", "status/identification",
        "plots/position/true", "plots/position/est", "plots/attitude/true", "plots/attitude/est",
        "plots/pos_error/error", "plots/pos_error/sigma", "plots/att_error/error", "plots/filter/nis",
        "plots/wind/north", "plots/rotors/cmd",
    }
    assert expected <= s.entity_paths
    r = s.rows
    assert r[("world/vehicle/true", "sim_time")] == n
    assert r[("world/vehicle/est", "sim_time")] == n_est
    assert r[("world/vehicle/est_cov", "sim_time")] == n_est
    assert r[("plots/position/true", "sim_time")] == n
    assert r[("plots/position/est", "sim_time")] == n_est
    assert r[("plots/pos_error/sigma", "sim_time")] == n_est
    assert r[("plots/filter/nis", "sim_time")] == n
    assert r[("plots/rotors/cmd", "sim_time")] == n
    assert r[("plots/rotors/cmd", "static")] == 1  # the SeriesLines styling
    # Camera data carry both timelines; vehicle data only sim_time.
    assert r[("world/vehicle/true/camera/detections", "camera_frame")] == n_frames == 100
    assert r[("world/vehicle/true/camera/detections", "sim_time")] == n_frames
    assert ("world/vehicle/true", "camera_frame") not in r
    # Marker colours: one row at t = 0 from log_scene plus one per frame.
    assert r[("world/pads/led/markers", "camera_frame")] == n_frames
    assert r[("world/pads/led/markers", "sim_time")] == n_frames + 1
    assert r[("world/pads/led/markers", "static")] == 1
    assert r[("events", "sim_time")] == 2
    # Identification text changes once (False → True at frame 20): two rows.
    assert r[("status/identification", "sim_time")] == 2
    # Trail rows at t = 1, 2, …, 9 s (t = 0 holds one point, not a line) plus the final row at 9.995 s.
    assert r[("world/trajectory/true", "sim_time")] == 10
    assert r[("world/trajectory/est", "sim_time")] == 8  # est from 2 s: rows at 3..9 s and the final one


def test_scalar_values_round_trip(trial) -> None:
    path, (t, p, q, pe, qe, P, has_est, _) = trial
    tt, pos = read_scalars(path, "plots/position/true")
    np.testing.assert_allclose(tt, t, atol=1e-9)  # stored as integer nanoseconds
    np.testing.assert_allclose(pos, p)
    te, err = read_scalars(path, "plots/pos_error/error")
    np.testing.assert_allclose(te, t[has_est], atol=1e-9)
    np.testing.assert_allclose(err[:, :3], pe[has_est] - p[has_est], atol=1e-12)
    np.testing.assert_allclose(err[:, 3], np.linalg.norm(pe[has_est] - p[has_est], axis=1), rtol=1e-12)
    _, sig = read_scalars(path, "plots/pos_error/sigma")
    np.testing.assert_allclose(sig, np.tile(3.0 * np.array([0.2, 0.3, 0.4, -0.2, -0.3, -0.4]), (len(te), 1)))
    _, nis = read_scalars(path, "plots/filter/nis")
    np.testing.assert_array_equal(nis[:, 0], np.arange(len(t)) % 7)
    _, rot = read_scalars(path, "plots/rotors/cmd")
    np.testing.assert_allclose(rot, np.tile([0.5, 0.51, 0.52, 0.53], (len(t), 1)))


def test_attitude_error_matches_frames(trial) -> None:
    path, (t, p, q, pe, qe, P, has_est, _) = trial
    te, att = read_scalars(path, "plots/att_error/error")
    for i in np.flatnonzero(has_est)[[0, 500, -1]]:
        ref_angle, ref_phi = attitude_error(quat_to_dcm(q[i]), quat_to_dcm(qe[i]))
        j = int(np.argmin(np.abs(te - t[i])))
        np.testing.assert_allclose(att[j, :3], np.degrees(ref_phi), atol=1e-9)
        assert att[j, 3] == pytest.approx(np.degrees(ref_angle), abs=1e-9)
    _, eul = read_scalars(path, "plots/attitude/true")
    np.testing.assert_allclose(eul, np.tile([0.0, 2.0, 0.0], (len(t), 1)), atol=1e-9)


def test_transforms_and_ellipsoids(trial) -> None:
    path, (t, p, q, pe, qe, P, has_est, _) = trial
    _, trans = read_column(path, "world/vehicle/true", "Transform3D:translation")
    _, quat = read_column(path, "world/vehicle/true", "Transform3D:quaternion")
    np.testing.assert_allclose(np.array([r[0] for r in trans]), p, rtol=1e-6, atol=1e-5)  # float32 storage
    np.testing.assert_allclose(np.array([r[0] for r in quat]), q[:, [1, 2, 3, 0]], atol=1e-6)  # Rerun is xyzw
    _, half = read_column(path, "world/vehicle/est_cov", "Ellipsoids3D:half_sizes")
    np.testing.assert_allclose(np.array(half[0][0]), 3.0 * np.array([0.2, 0.3, 0.4]), rtol=1e-6)


def test_covariance_ellipsoid_axes_reconstruct_P() -> None:
    rng = np.random.default_rng(4)
    A = rng.normal(size=(5, 3, 3))
    P = A @ np.swapaxes(A, 1, 2) + 0.01 * np.eye(3)
    half, quat_xyzw = covariance_ellipsoids(P, 1.0)
    R = np.array([quat_to_dcm(qq[[3, 0, 1, 2]]) for qq in quat_xyzw])
    # P = R diag(σ²) Rᵀ with σ the 1-σ half sizes.
    np.testing.assert_allclose(R @ (half[:, :, None] ** 2 * np.swapaxes(R, 1, 2)), P, atol=1e-10)


def test_attitude_error_deg_matches_so3_log() -> None:
    rng = np.random.default_rng(5)
    q0 = np.array([euler_to_quat(*a) for a in rng.uniform(-3, 3, (50, 3))])
    q1 = np.array([euler_to_quat(*a) for a in rng.uniform(-3, 3, (50, 3))])
    q1[0] = q0[0]  # zero error: the small-angle branch
    phi = attitude_error_deg(q0, q1)
    for i in range(50):
        _, ref = attitude_error(quat_to_dcm(q0[i]), quat_to_dcm(q1[i]))
        np.testing.assert_allclose(phi[i], np.degrees(ref), atol=1e-7)


def test_dcm_to_quat_batch_round_trips() -> None:
    rng = np.random.default_rng(6)
    q = rng.normal(size=(200, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    R = np.array([quat_to_dcm(qq) for qq in q])
    back = dcm_to_quat_xyzw_batch(R)[:, [3, 0, 1, 2]]
    np.testing.assert_allclose(np.abs(np.sum(back * q, axis=1)), 1.0, atol=1e-12)  # q and −q are one rotation


def test_camera_detection_labels_and_blink_colours(trial) -> None:
    path, _ = trial
    frames, labels = read_column(path, "world/vehicle/true/camera/detections", "Points2D:labels", "camera_frame")
    np.testing.assert_array_equal(frames, np.arange(100))
    assert labels[0] == [] and labels[1] == ["D"] and labels[3] == ["D", "?", "?"]
    _, pos = read_column(path, "world/vehicle/true/camera/detections", "Points2D:positions", "camera_frame")
    assert pos[5] == [[105.0, 200.0]]
    f, cols = read_column(path, "world/pads/led/markers", "Points3D:colors", "camera_frame")
    # Rerun packs RGBA into a u32 (0xRRGGBBAA): active markers X, Y, Z lit on even frames only.
    lit_y, off_y = 0xFFDC00FF, 0x46_3C_14_FF
    assert cols[0][7:] == [lit_y] * 3 and cols[1][7:] == [off_y] * 3
    assert cols[1][:7] == [0xEBEBEBFF] * 7


def test_lit_fn_is_evaluated_per_frame(tmp_path: Path) -> None:
    def blink(t: float) -> np.ndarray:
        """X at 2 Hz 60 % duty (SPEC §2), others always on."""
        lit = np.ones(10, bool)
        lit[7] = (t * 2.0) % 1.0 < 0.6
        return lit

    path = tmp_path / "b.rrd"
    with TrialRecorder(path, recording_name="blink") as rec:
        rec.log_scene([_pad(lit_fn=blink)], None)
        for k in range(10):
            rec.log_camera_frame(k * 0.1, k)
    _, cols = read_column(path, "world/pads/led/markers", "Points3D:colors", "camera_frame")
    x_on = [c[7] == 0xFFDC00FF for c in cols]
    assert x_on == [blink(k * 0.1)[7] for k in range(10)]
    assert x_on.count(False) == 4  # 0.3 s and 0.4 s of each 0.5 s period are off


def test_exception_inside_loop_keeps_every_row(tmp_path: Path) -> None:
    path = tmp_path / "crash.rrd"
    with pytest.raises(RuntimeError, match="boom"):
        with TrialRecorder(path, recording_name="crash", flush_every=1000) as rec:
            for i in range(1500):  # 1000 flushed, 500 still buffered when the exception comes
                rec.log_vehicle(i / RATE_HZ, np.array([i, 0.0, -10.0]), np.array([1.0, 0, 0, 0]))
            raise RuntimeError("boom")
    assert read_back(path).rows[("world/vehicle/true", "sim_time")] == 1500
    RrdReader(path).store()  # the footer was written: the fast, indexed reader works


def test_keyboard_interrupt_inside_loop_keeps_every_row(tmp_path: Path) -> None:
    path = tmp_path / "ctrlc.rrd"
    with pytest.raises(KeyboardInterrupt):
        with TrialRecorder(path, recording_name="ctrlc", flush_every=1000) as rec:
            for i in range(1200):
                rec.log_scalars(i / RATE_HZ, {"filter/nis": 1.0})
                rec.log_rotors(i / RATE_HZ, np.full(4, 0.5))
            raise KeyboardInterrupt
    rows = read_back(path).rows
    assert rows[("plots/filter/nis", "sim_time")] == rows[("plots/rotors/cmd", "sim_time")] == 1200


def test_real_sigint_to_a_running_trial(tmp_path: Path) -> None:
    path = tmp_path / "sigint.rrd"
    script = textwrap.dedent(
        f"""
        import signal, sys, time, numpy as np
        from pathlib import Path
        from landsim.sim.recording import TrialRecorder
        # A job started in the background (CI, nohup) inherits SIGINT as ignored; Ctrl-C means KeyboardInterrupt.
        signal.signal(signal.SIGINT, signal.default_int_handler)
        with TrialRecorder(Path({str(path)!r}), recording_name="sigint", flush_every=1000) as rec:
            for i in range(1500):
                rec.log_vehicle(i / 200.0, np.array([i, 0.0, -10.0]), np.array([1.0, 0, 0, 0]))
            print("ready", flush=True)
            while True:
                time.sleep(0.05)
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", script], cwd=REPO, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode != 0  # KeyboardInterrupt propagated after close()
    assert read_back(path).rows[("world/vehicle/true", "sim_time")] == 1500


def test_hard_kill_leaves_a_readable_file_without_footer(tmp_path: Path) -> None:
    path = tmp_path / "killed.rrd"
    script = textwrap.dedent(
        f"""
        import time, numpy as np
        from pathlib import Path
        from landsim.sim.recording import TrialRecorder
        rec = TrialRecorder(Path({str(path)!r}), recording_name="killed", flush_every=1000)
        for i in range(1500):
            rec.log_vehicle(i / 200.0, np.array([i, 0.0, -10.0]), np.array([1.0, 0, 0, 0]))
        rec.flush()
        rec.rec.flush(timeout_sec=10.0)  # wait until the rows are in the file
        print("ready", flush=True)
        while True:
            time.sleep(0.05)
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", script], cwd=REPO, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        proc.kill()  # SIGKILL: no close(), no footer
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert not is_finalised(path)
    assert read_back(path).rows[("world/vehicle/true", "sim_time")] == 1500


def test_closed_file_is_finalised(trial) -> None:
    assert is_finalised(trial[0])


def test_read_static_returns_the_pad_markers(trial) -> None:
    pos = read_static(trial[0], "world/pads/led/markers", "Points3D:positions")[-1]
    np.testing.assert_allclose(pos, MARKERS_W, atol=1e-6)  # stored as float32; metre-scale values
    assert read_static(trial[0], "world/vehicle/true", "Transform3D:translation") == []  # temporal only


def test_periodic_flush_reaches_the_file_before_close(tmp_path: Path) -> None:
    path = tmp_path / "open.rrd"
    rec = TrialRecorder(path, recording_name="open", flush_every=1000)
    for i in range(2500):
        rec.log_vehicle(i / RATE_HZ, np.zeros(3), np.array([1.0, 0, 0, 0]))
    rec.rec.flush(timeout_sec=10.0)  # wait for the batcher thread: only full flushes (2 × 1000 rows) were sent
    assert read_back(path).rows[("world/vehicle/true", "sim_time")] == 2000
    rec.close()
    rec.close()  # idempotent
    assert read_back(path).rows[("world/vehicle/true", "sim_time")] == 2500


def test_disabled_recorder_writes_nothing(tmp_path: Path) -> None:
    rec = TrialRecorder(None, recording_name="off")
    assert not rec.enabled
    rec.log_scene([_pad()], _camera())
    rec.log_vehicle(0.0, np.zeros(3), np.array([1.0, 0, 0, 0]))
    rec.log_scalars(0.0, {"a/b": 1.0})
    rec.log_camera_frame(0.0, 0, points_px=np.zeros((1, 2)))
    rec.log_event(0.0, "x")
    rec.close()
    assert list(tmp_path.iterdir()) == []


def test_bad_pad_scene_is_a_clear_error() -> None:
    with pytest.raises(ConfigError, match="markers_w has shape"):
        PadScene("p", True, np.zeros(3), 0.0, 6.0, NAMES, ROLES, MARKERS_W[:9])
    with pytest.raises(ConfigError, match="roles"):
        PadScene("p", True, np.zeros(3), 0.0, 6.0, NAMES, ("finder",) * 9 + ("blinker",), MARKERS_W)


def test_mismatched_labels_are_refused(tmp_path: Path) -> None:
    with TrialRecorder(tmp_path / "l.rrd", recording_name="l") as rec:
        with pytest.raises(ValueError, match="2 points but 1 labels"):
            rec.log_camera_frame(0.0, 0, points_px=np.zeros((2, 2)), labels=["A"])


def test_replay_missing_or_broken_file_exits_2(tmp_path: Path, capsys) -> None:
    assert replay(tmp_path / "nope.rrd") == 2
    assert "no such recording file" in capsys.readouterr().err
    bad = tmp_path / "bad.rrd"
    bad.write_bytes(b"not a recording")
    assert replay(bad) == 2
    assert "not a readable Rerun recording" in capsys.readouterr().err


def test_viewer_without_display_fails_clearly(tmp_path: Path, monkeypatch, capsys, trial) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if not sys.platform.startswith("linux"):
        pytest.skip("the display check is Linux-only")
    assert replay(trial[0]) == 2
    assert "no display" in capsys.readouterr().err
    with pytest.raises(ViewerUnavailableError, match="no display"):
        TrialRecorder(tmp_path / "v.rrd", recording_name="v", spawn_viewer=True)
    assert not (tmp_path / "v.rrd").exists()


def test_batch_calls_equal_buffered_calls(tmp_path: Path) -> None:
    t, p, q, pe, qe, P, has_est = _synthetic(3.0, 1.0)
    pe_nan = np.where(has_est[:, None], pe, np.nan)
    qe_nan = np.where(has_est[:, None], qe, np.nan)
    P_all = np.tile(P, (len(t), 1, 1))
    a, b = tmp_path / "a.rrd", tmp_path / "b.rrd"
    with TrialRecorder(a, recording_name="a", flush_every=250) as rec:
        for i in range(len(t)):
            if has_est[i]:
                rec.log_vehicle(t[i], p[i], q[i], pe[i], qe[i], P)
            else:
                rec.log_vehicle(t[i], p[i], q[i])
            rec.log_scalars(t[i], {"filter/nis": float(i)})
            rec.log_rotors(t[i], np.array([0.5, 0.6, 0.7, float(i)]))
    with TrialRecorder(b, recording_name="b") as rec:
        rec.log_vehicle_batch(t[:300], p[:300], q[:300], pe_nan[:300], qe_nan[:300], P_all[:300])
        rec.log_vehicle_batch(t[300:], p[300:], q[300:], pe_nan[300:], qe_nan[300:], P_all[300:])
        rec.log_scalars_batch(t, {"filter/nis": np.arange(len(t), dtype=float)})
        rec.log_rotors_batch(t, np.column_stack([np.tile([0.5, 0.6, 0.7], (len(t), 1)), np.arange(len(t))]))
    sa, sb = read_back(a), read_back(b)
    assert sa.rows == sb.rows
    for entity in ("plots/pos_error/error", "plots/att_error/error", "plots/filter/nis", "plots/rotors/cmd"):
        ta, va = read_scalars(a, entity)
        tb, vb = read_scalars(b, entity)
        np.testing.assert_array_equal(ta, tb)
        np.testing.assert_array_equal(va, vb)


def test_raster_frame_is_stored_as_jpeg(tmp_path: Path) -> None:
    import cv2

    img = np.zeros((768, 1024), np.uint8)
    cv2.circle(img, (300, 200), 8, 255, -1)
    path = tmp_path / "img.rrd"
    with TrialRecorder(path, recording_name="img") as rec:
        rec.log_scene([], _camera())
        rec.log_camera_frame(0.1, 1, image=img)
    frames, blobs = read_column(path, "world/vehicle/true/camera/image", "EncodedImage:blob", "camera_frame")
    _, media = read_column(path, "world/vehicle/true/camera/image", "EncodedImage:media_type", "camera_frame")
    assert list(frames) == [1] and media[0] == ["image/jpeg"]
    back = cv2.imdecode(np.asarray(blobs[0][0], np.uint8), cv2.IMREAD_GRAYSCALE)
    assert back.shape == (768, 1024)
    # JPEG at quality 80 keeps the blob: its intensity centroid stays within 0.2 px of the drawn centre
    # (the disc is symmetric; JPEG ringing is symmetric to first order, so the bias is far below a pixel).
    ys, xs = np.nonzero(back > 128)
    w = back[ys, xs].astype(float)
    assert abs(np.sum(w * xs) / w.sum() - 300) < 0.2 and abs(np.sum(w * ys) / w.sum() - 200) < 0.2


def test_default_blueprint_lays_out_world_camera_and_plots(trial, tmp_path: Path) -> None:
    views = blueprint_views(trial[0])
    assert ("3D", "world") in views
    assert ("2D", "world/vehicle/true/camera") in views
    assert ("TextLog", "events") in views and ("TextDocument", "status/identification") in views
    series = {o for c, o in views if c == "TimeSeries"}
    assert series == {f"plots/{g}" for g in STANDARD_GROUPS}
    # A group the default layout does not know gets its own plot in the layout resent by close().
    path = tmp_path / "extra.rrd"
    with TrialRecorder(path, recording_name="extra") as rec:
        rec.log_scalars(0.0, {"vision/n_blobs": 7.0})
    assert ("TimeSeries", "plots/vision") in blueprint_views(path)


def test_recorder_for_run_writes_dir_trial_rrd_unless_no_rrd(tmp_path: Path) -> None:
    with recorder_for_run(tmp_path / "run1", recording_name="r") as rec:
        rec.log_event(0.0, "start")
    assert read_back(tmp_path / "run1" / "trial.rrd").rows[("events", "sim_time")] == 1
    with recorder_for_run(tmp_path / "run2", rrd=False) as rec:
        assert not rec.enabled
    assert not (tmp_path / "run2").exists()


def test_scalar_batches_match_what_send_columns_writes(tmp_path: Path) -> None:
    """The record-batch fast path must produce the same column type and metadata as rr.send_columns."""
    import uuid

    import rerun as rr

    ref = tmp_path / "ref.rrd"
    stream = rr.RecordingStream("landsim", recording_id=uuid.uuid4())
    stream.save(ref)
    stream.send_columns("plots/a", indexes=[rr.TimeColumn("sim_time", duration=[0.0, 0.5])],
                        columns=rr.Scalars.columns(scalars=[1.0, 2.0]))
    stream.disconnect()
    ours = tmp_path / "ours.rrd"
    with TrialRecorder(ours, recording_name="m") as rec:
        rec.log_scalars_batch(np.array([0.0, 0.5]), {"a": np.array([1.0, 2.0])})

    def scalar_field(path: Path):
        for ch in RrdReader(path).stream().to_chunks():
            if ch.entity_path == "/plots/a" and not ch.is_static:
                rb = ch.to_record_batch()
                return rb.schema.field("Scalars:scalars"), rb.schema.field("sim_time").type
        raise AssertionError("no /plots/a chunk")

    (f_ref, t_ref), (f_ours, t_ours) = scalar_field(ref), scalar_field(ours)
    assert f_ours.type == f_ref.type and t_ours == t_ref
    assert f_ours.metadata == f_ref.metadata
