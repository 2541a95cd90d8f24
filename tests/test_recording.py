"""Tests of sim/recording.py (the writer): a trial is logged with the batch API, as ``landsim.sim.loop.Trial._send``
does, read back with ``landsim.sim.rrd_read`` and checked for entity paths, rows per timeline and values, after a
normal end, an exception and Ctrl-C. Tests of the reader itself are in tests/test_rrd_read.py."""
from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader
from scipy.spatial.transform import Rotation

from landsim.core.camera import CameraModel
from landsim.core.errors import ConfigError
from landsim.core.rotations import attitude_error, euler_to_quat, quat_to_dcm, quat_to_euler
from landsim.sim.recording import (
    STANDARD_GROUPS,
    PadScene,
    TrialRecorder,
    ViewerUnavailableError,
    attitude_error_deg,
    covariance_ellipsoids,
    quat_to_euler_deg,
    recorder_for_run,
)
from landsim.sim.rrd_read import blueprint_views, is_finalised, read_back, read_column, read_scalars

RATE_HZ = 200.0
CAM_HZ = 10.0
#: Rows per batch call in the synthetic trial (the loop sends every RECORD_CHUNK_ROWS = 1000; 700 puts the chunk
#: boundaries off the camera-frame and trail-step grid).
CHUNK_ROWS = 700
REPO = Path(__file__).resolve().parents[1]
Q_LEVEL = np.array([1.0, 0.0, 0.0, 0.0])

# docs/pad_format.md default pad, units of a = 1.5 m, pad frame = world (yaw 0, centre at the origin).
A_M = 1.5
NAMES = ("D", "A", "E", "C", "G", "B", "F", "X", "Y", "Z")
ROLES = ("finder",) * 7 + ("active",) * 3
XY_A = np.array([[0, 0], [2, -2], [2, 2], [-2, 2], [-2, -2], [-1, 1], [-1, -1], [0, -2], [0, 2], [-1, 0]], float)
MARKERS_W = np.column_stack([A_M * XY_A, np.zeros(10)])


def _pad(lit_fn=None) -> PadScene:
    """The default LED pad as a PadScene."""
    return PadScene("led", True, np.zeros(3), 0.0, 4 * A_M, NAMES, ROLES, MARKERS_W, lit_fn=lit_fn)


def _camera() -> CameraModel:
    """the LED paper's §6 camera: 1024×768, HFOV 90° (fx = fy = 512 px), centred principal point, mounted looking down."""
    return CameraModel.from_fov(1024, 768, 90.0)


def _synthetic(seconds: float, est_from_s: float, seed: int = 0):
    """Synthetic trial at 200 Hz: approach and descent, pitch 2°, estimate with noise from est_from_s on.

    Returns t (n,), p (n, 3), q (n, 4), p_est and q_est with NaN rows before est_from_s (as the loop's trace
    holds them), P (n, 3, 3) and has_est (n,) bool."""
    rng = np.random.default_rng(seed)
    n = int(round(seconds * RATE_HZ))
    t = np.arange(n) / RATE_HZ
    p = np.column_stack([50 - 5 * np.minimum(t, 10), 0.1 * t, -30 + 2 * np.clip(t - 10, 0, 15)])
    q = np.tile(euler_to_quat(0.0, np.radians(2.0), 0.0), (n, 1))
    p_est = p + rng.normal(0.0, 0.3, (n, 3))
    # Estimated attitude: truth rotated by a small random rotation (≤ ~1°).
    q_est = np.array([euler_to_quat(*(np.radians([0.0, 2.0, 0.0]) + rng.normal(0, 0.01, 3))) for _ in range(n)])
    P = np.tile(np.diag([0.04, 0.09, 0.16]), (n, 1, 1))  # σ = 0.2, 0.3, 0.4 m
    has_est = t >= est_from_s
    p_est[~has_est] = np.nan
    q_est[~has_est] = np.nan
    return t, p, q, p_est, q_est, P, has_est


def _run_trial(path: Path, seconds: float = 10.0, est_from_s: float = 2.0, flush_every: int = 30):
    """Log a synthetic trial with every kind of content, the way the loop does: camera frames per frame, the
    trace in batches of CHUNK_ROWS rows and the remainder at the end. Return what was logged."""
    t, p, q, pe, qe, P, has_est = _synthetic(seconds, est_from_s)
    n = len(t)
    nis = (np.arange(n) % 7).astype(float)
    wind = np.full(n, 0.5)
    rotors = np.tile([0.5, 0.51, 0.52, 0.53], (n, 1))
    cam_every = int(RATE_HZ / CAM_HZ)
    n_frames = 0
    sent = 0

    def send(rec: TrialRecorder, a: int, b: int) -> None:
        rec.log_vehicle_batch(t[a:b], p[a:b], q[a:b], pe[a:b], qe[a:b], P[a:b])
        rec.log_scalars_batch(t[a:b], {"filter/nis": nis[a:b], "wind/north": wind[a:b]})
        rec.log_rotors_batch(t[a:b], rotors[a:b])

    with TrialRecorder(path, recording_name="test", flush_every=flush_every) as rec:
        rec.log_scene([_pad()], _camera())
        rec.log_event(0.0, "trial start")
        for i in range(n):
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
            if i + 1 - sent >= CHUNK_ROWS:
                send(rec, sent, i + 1)
                sent = i + 1
        send(rec, sent, n)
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
    assert n == 2000 and n_est == 1600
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
    assert r[("plots/rotors/cmd", "static")] == 1  # the SeriesLines styling, logged once for all chunks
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
    tn, nis = read_scalars(path, "plots/filter/nis")
    np.testing.assert_allclose(tn, t, atol=1e-9)
    np.testing.assert_array_equal(nis[:, 0], np.arange(len(t)) % 7)
    _, rot = read_scalars(path, "plots/rotors/cmd")
    np.testing.assert_array_equal(rot, np.tile([0.5, 0.51, 0.52, 0.53], (len(t), 1)))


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
    te, trans_e = read_column(path, "world/vehicle/est", "Transform3D:translation")
    np.testing.assert_allclose(te, t[has_est], atol=1e-9)  # the NaN rows are left out
    np.testing.assert_allclose(np.array([r[0] for r in trans_e]), pe[has_est], rtol=1e-6, atol=1e-5)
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


def test_covariance_ellipsoids_scalar_last_rotation_reproduces_P() -> None:
    """Random SPD P at 3 σ: R(q) diag(half²/9) R(q)ᵀ = P with q read as [x, y, z, w] (Rerun's order)."""
    rng = np.random.default_rng(6)
    A = rng.normal(size=(200, 3, 3))
    P = A @ np.swapaxes(A, 1, 2) + 0.01 * np.eye(3)
    P[0] = np.diag([0.04, 0.09, 0.16])  # axis-aligned: the half sizes are 3σ, ascending
    # eigh's eigenvectors come out as reflections for some of these P: the det(V) = −1 fix must be exercised.
    dets = np.sign(np.linalg.det(np.linalg.eigh(P)[1]))
    assert (dets > 0).any() and (dets < 0).any()
    n_sigma = 3.0
    half, quat = covariance_ellipsoids(P, n_sigma)
    assert half.shape == (200, 3) and quat.shape == (200, 4)
    np.testing.assert_allclose(np.linalg.norm(quat, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(half[0], [0.6, 0.9, 1.2], rtol=1e-12)
    R = Rotation.from_quat(quat, scalar_first=False).as_matrix()
    D = np.zeros((200, 3, 3))
    D[:, [0, 1, 2], [0, 1, 2]] = half**2 / n_sigma**2
    np.testing.assert_allclose(R @ D @ np.swapaxes(R, 1, 2), P, atol=1e-10)
    # A rank-deficient P (round-off gives a tiny negative eigenvalue) gives a zero half size, not NaN.
    v = np.array([[1.0, 2.0, 3.0]])
    half_s, quat_s = covariance_ellipsoids((v.T @ v)[None], n_sigma)
    assert np.all(np.isfinite(half_s)) and np.all(np.isfinite(quat_s))
    np.testing.assert_allclose(half_s[0], [0.0, 0.0, n_sigma * np.linalg.norm(v)], atol=1e-7)


def test_attitude_error_deg_matches_so3_log() -> None:
    rng = np.random.default_rng(5)
    q0 = np.array([euler_to_quat(*a) for a in rng.uniform(-3, 3, (50, 3))])
    q1 = np.array([euler_to_quat(*a) for a in rng.uniform(-3, 3, (50, 3))])
    q1[0] = q0[0]  # zero error: the small-angle branch
    phi = attitude_error_deg(q0, q1)
    for i in range(50):
        _, ref = attitude_error(quat_to_dcm(q0[i]), quat_to_dcm(q1[i]))
        np.testing.assert_allclose(phi[i], np.degrees(ref), atol=1e-7)


def test_quat_to_euler_deg_matches_core_rotations() -> None:
    rng = np.random.default_rng(7)
    q = rng.normal(size=(300, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)  # both signs of w: q and −q are one attitude
    sin_pitch = 2 * (q[:, 0] * q[:, 2] - q[:, 3] * q[:, 1])
    q = q[np.abs(sin_pitch) < 0.99]  # away from gimbal lock, where roll and yaw are ill-conditioned
    q = np.vstack([q, euler_to_quat(0.3, -0.2, 2.5), Q_LEVEL])
    eul = quat_to_euler_deg(q)
    assert eul.shape == (len(q), 3)
    ref = np.degrees([quat_to_euler(qq) for qq in q])
    np.testing.assert_allclose(eul, ref, atol=1e-9)
    np.testing.assert_allclose(eul[-2], np.degrees([0.3, -0.2, 2.5]), atol=1e-9)  # roll, pitch, yaw order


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
        """X at 2 Hz 60 % duty (docs/pad_format.md), others always on."""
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


def _log_straight_line(rec: TrialRecorder, n: int, chunk: int = 1000) -> None:
    """n level poses at 200 Hz along +x, in batches of ``chunk`` rows."""
    t = np.arange(n) / RATE_HZ
    p = np.column_stack([np.arange(n, dtype=float), np.zeros(n), np.full(n, -10.0)])
    q = np.tile(Q_LEVEL, (n, 1))
    for a in range(0, n, chunk):
        rec.log_vehicle_batch(t[a:a + chunk], p[a:a + chunk], q[a:a + chunk])


def _log_frames(rec: TrialRecorder, n: int) -> None:
    """n camera frames at 10 Hz with one detection each."""
    for k in range(n):
        rec.log_camera_frame(k / CAM_HZ, k, points_px=np.array([[10.0 + k, 20.0]]), labels=["D"])


def test_exception_inside_loop_keeps_every_row(tmp_path: Path) -> None:
    path = tmp_path / "crash.rrd"
    with pytest.raises(RuntimeError, match="boom"):
        with TrialRecorder(path, recording_name="crash", flush_every=1000) as rec:
            _log_straight_line(rec, 1500)  # batches of 1000 and 500 rows
            _log_frames(rec, 25)  # fewer than flush_every: still buffered when the exception comes
            raise RuntimeError("boom")
    rows = read_back(path).rows
    assert rows[("world/vehicle/true", "sim_time")] == 1500
    assert rows[("world/vehicle/true/camera/detections", "camera_frame")] == 25
    # close() also wrote the trail: rows at t = 1..7 s and the final one at 7.495 s.
    assert rows[("world/trajectory/true", "sim_time")] == 8
    RrdReader(path).store()  # the footer was written: the fast, indexed reader works


def test_keyboard_interrupt_inside_loop_keeps_every_row(tmp_path: Path) -> None:
    path = tmp_path / "ctrlc.rrd"
    t = np.arange(1200) / RATE_HZ
    with pytest.raises(KeyboardInterrupt):
        with TrialRecorder(path, recording_name="ctrlc", flush_every=1000) as rec:
            for a, b in ((0, 1000), (1000, 1200)):
                rec.log_scalars_batch(t[a:b], {"filter/nis": np.ones(b - a)})
                rec.log_rotors_batch(t[a:b], np.full((b - a, 4), 0.5))
            _log_frames(rec, 12)
            raise KeyboardInterrupt
    rows = read_back(path).rows
    assert rows[("plots/filter/nis", "sim_time")] == rows[("plots/rotors/cmd", "sim_time")] == 1200
    assert rows[("world/vehicle/true/camera/detections", "camera_frame")] == 12


def test_real_sigint_to_a_running_trial(tmp_path: Path) -> None:
    path = tmp_path / "sigint.rrd"
    script = textwrap.dedent(
        f"""
        import signal, sys, time, numpy as np
        from pathlib import Path
        from landsim.sim.recording import TrialRecorder
        # A job started in the background (CI, nohup) inherits SIGINT as ignored; Ctrl-C means KeyboardInterrupt.
        signal.signal(signal.SIGINT, signal.default_int_handler)
        t = np.arange(1500) / 200.0
        p = np.column_stack([np.arange(1500.0), np.zeros(1500), np.full(1500, -10.0)])
        q = np.tile([1.0, 0, 0, 0], (1500, 1))
        with TrialRecorder(Path({str(path)!r}), recording_name="sigint", flush_every=1000) as rec:
            for a in (0, 1000):
                rec.log_vehicle_batch(t[a:a + 1000], p[a:a + 1000], q[a:a + 1000])
            for k in range(7):  # buffered camera frames
                rec.log_camera_frame(k / 10.0, k, points_px=np.zeros((1, 2)))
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
    rows = read_back(path).rows
    assert rows[("world/vehicle/true", "sim_time")] == 1500
    assert rows[("world/vehicle/true/camera/detections", "camera_frame")] == 7
    assert is_finalised(path)


def test_rows_reach_the_file_before_close(tmp_path: Path) -> None:
    """Batch rows are sent at once; camera frames every flush_every frames and at flush(); close() finalises."""
    path = tmp_path / "open.rrd"
    rec = TrialRecorder(path, recording_name="open", flush_every=10)
    _log_straight_line(rec, 2500)
    _log_frames(rec, 25)
    rec.rec.flush(timeout_sec=10.0)  # wait for the batcher thread
    rows = read_back(path).rows
    assert rows[("world/vehicle/true", "sim_time")] == 2500  # no buffering of batch rows
    assert rows[("world/vehicle/true/camera/detections", "camera_frame")] == 20  # 2 full flushes of 10 frames
    rec.flush()
    rec.rec.flush(timeout_sec=10.0)
    assert read_back(path).rows[("world/vehicle/true/camera/detections", "camera_frame")] == 25
    assert not is_finalised(path)
    rec.close()
    rec.close()  # idempotent
    rows = read_back(path).rows
    assert rows[("world/vehicle/true", "sim_time")] == 2500
    assert rows[("world/vehicle/true/camera/detections", "camera_frame")] == 25
    assert is_finalised(path)


def test_one_batch_equals_consecutive_chunks(tmp_path: Path) -> None:
    t, p, q, pe, qe, P, has_est = _synthetic(3.0, 1.0)
    n = len(t)
    nis = np.arange(n, dtype=float)
    cmd = np.column_stack([np.tile([0.5, 0.6, 0.7], (n, 1)), np.arange(n)])
    a, b = tmp_path / "a.rrd", tmp_path / "b.rrd"
    with TrialRecorder(a, recording_name="a") as rec:
        rec.log_vehicle_batch(t, p, q, pe, qe, P)
        rec.log_scalars_batch(t, {"filter/nis": nis})
        rec.log_rotors_batch(t, cmd)
    # Uneven chunks: one row without estimate, one across the start of the estimate (row 200), the rest.
    bounds = [0, 1, 250, 599, n]
    with TrialRecorder(b, recording_name="b") as rec:
        for i, j in zip(bounds[:-1], bounds[1:]):
            rec.log_vehicle_batch(t[i:j], p[i:j], q[i:j], pe[i:j], qe[i:j], P[i:j])
            rec.log_scalars_batch(t[i:j], {"filter/nis": nis[i:j]})
            rec.log_rotors_batch(t[i:j], cmd[i:j])
    sa, sb = read_back(a), read_back(b)
    assert sa.rows == sb.rows
    assert sa.rows[("plots/att_error/error", "sim_time")] == n - 200
    plots = sorted(e for e in sa.entity_paths if e.startswith("plots/"))
    assert {"plots/pos_error/error", "plots/att_error/error", "plots/filter/nis", "plots/rotors/cmd"} <= set(plots)
    for entity in plots:
        ta, va = read_scalars(a, entity)
        tb, vb = read_scalars(b, entity)
        assert len(ta) > 0
        np.testing.assert_array_equal(ta, tb)
        np.testing.assert_array_equal(va, vb)
    for entity, component in (
        ("world/vehicle/true", "Transform3D:translation"), ("world/vehicle/est", "Transform3D:quaternion"),
        ("world/vehicle/est_cov", "Ellipsoids3D:half_sizes"), ("world/trajectory/true", "LineStrips3D:strips"),
        ("world/trajectory/est", "LineStrips3D:strips"),
    ):
        ta, va = read_column(a, entity, component)
        tb, vb = read_column(b, entity, component)
        assert len(ta) > 0
        np.testing.assert_array_equal(ta, tb)
        assert va == vb


def test_disabled_recorder_writes_nothing(tmp_path: Path) -> None:
    rec = TrialRecorder(None, recording_name="off")
    assert not rec.enabled
    t = np.array([0.0, 0.005])
    rec.log_scene([_pad()], _camera())
    rec.log_vehicle_batch(t, np.zeros((2, 3)), np.tile(Q_LEVEL, (2, 1)), np.zeros((2, 3)), np.tile(Q_LEVEL, (2, 1)),
                          np.tile(np.eye(3), (2, 1, 1)))
    rec.log_scalars_batch(t, {"a/b": np.ones(2)})
    rec.log_rotors_batch(t, np.full((2, 4), 0.5))
    rec.log_camera_frame(0.0, 0, points_px=np.zeros((1, 2)))
    rec.log_event(0.0, "x")
    rec.flush()
    rec.close()
    assert not hasattr(rec, "rec")  # no Rerun stream was opened
    assert rec.flush_seconds == 0.0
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


def test_mismatched_scalar_batch_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "s.rrd"
    with TrialRecorder(path, recording_name="s") as rec:
        with pytest.raises(ValueError, match=r"'filter/nis' has shape \(3,\) but t has shape \(4,\)"):
            rec.log_scalars_batch(np.arange(4) / RATE_HZ, {"filter/nis": np.ones(3)})
    assert "plots/filter/nis" not in read_back(path).entity_paths


def test_viewer_without_display_fails_before_writing(tmp_path: Path, monkeypatch) -> None:
    if not sys.platform.startswith("linux"):
        pytest.skip("the display check is Linux-only")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(ViewerUnavailableError, match="no display"):
        TrialRecorder(tmp_path / "v.rrd", recording_name="v", spawn_viewer=True)
    with pytest.raises(ViewerUnavailableError, match="no display"):
        recorder_for_run(tmp_path / "run", viewer=True)
    assert list(tmp_path.iterdir()) == []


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
        rec.log_scalars_batch(np.array([0.0]), {"vision/n_blobs": np.array([7.0])})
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


def test_aruco_frames_carry_outlines_ids_and_poses(tmp_path: Path) -> None:
    """A daylight frame with its detected markers: image, outline (labelled with the id) and the pose scalars."""
    from landsim.pads.pad import PlacedPad, default_pad_path, load_pad
    from landsim.sensors.daylight import DaylightCamera
    from landsim.vehicle.state import VehicleState
    from landsim.vision.aruco import ArucoVision
    from landsim.core.messages import AttitudeEstimate

    fp = load_pad(default_pad_path().parent / "aruco_default.toml")
    model = CameraModel.from_fov(640, 480, 62.2, rate_hz=10.0)
    cam, vis = DaylightCamera(model, np.random.default_rng(0)), ArucoVision(model, fp, solver=None)
    pad = PlacedPad("pad", fp, np.zeros(3))
    path = tmp_path / "aruco.rrd"
    with TrialRecorder(path, recording_name="aruco") as rec:
        for k in range(3):
            st = VehicleState(0.1 * k, np.array([0.0, -0.2, -2.0]), np.zeros(3), Q_LEVEL, np.zeros(3), np.zeros(3), False)
            f = cam.capture(st, [pad], k)
            out = vis.process(f.onboard(), AttitudeEstimate(st.t, Q_LEVEL, np.zeros(3), 0.005, 0.02))
            assert out.ids == (3, 7)
            rec.log_aruco_frame(f.t, k, f.image, out)
    s = read_back(path)
    assert {"world/vehicle/true/camera/image", "world/vehicle/true/camera/aruco", "plots/aruco/id7/z"} <= s.entity_paths
    _, labels = read_column(path, "world/vehicle/true/camera/aruco", "LineStrips2D:labels", "camera_frame")
    assert [list(x) for x in labels] == [["id 3", "id 7"]] * 3
    t, z = read_scalars(path, "plots/aruco/id7/z")
    assert np.allclose(z, -2.0, atol=0.1)  # the camera 2 m above the pad


# ---------------------------------------------------------------------- a killed run keeps its flight
#: The child flies `hover` (10 m) with the recorder on and stops dead at STOP_S of simulated time, reporting it: the
#: parent kills it there with SIGKILL, so no handler, no finally and no close() runs.
_KILLED_CHILD = r"""
import sys, time
from pathlib import Path
from landsim.scenarios.loader import load_scenario
from landsim.sim.loop import Trial
from landsim.sim.outputs import open_recorder

stop = float(sys.argv[2])
def progress(t, total):
    if t >= stop:
        print(f"{t:.6f}", flush=True)
        time.sleep(600)

sc = load_scenario("hover")
with open_recorder(sc, Path(sys.argv[1]), rrd=True, viewer=False) as rec:
    Trial(sc, rec).run(progress)
"""


def test_a_sigkilled_run_keeps_its_trace_to_within_2_simulated_seconds(tmp_path):
    import signal
    import subprocess
    import sys

    from landsim.sim.rrd_read import read_flight_recorder

    p = subprocess.Popen([sys.executable, "-c", _KILLED_CHILD, str(tmp_path), "12.3"], stdout=subprocess.PIPE,
                         text=True)
    try:
        t_kill = float(p.stdout.readline())  # the child is at this simulated time, and stays there
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=60)
    assert p.returncode == -signal.SIGKILL
    rrd = tmp_path / "trial.rrd"
    assert not is_finalised(rrd)  # cut off: no footer
    t, cols = read_flight_recorder(rrd)
    # Before: the trace reached the file every 1,000 rows (40 s), so this file held the static scene only.
    assert t_kill - 2.0 <= t[-1] <= t_kill
    np.testing.assert_allclose(np.diff(t), 0.04, atol=1e-9)  # every row, none lost or doubled
    assert cols["p_true"].shape == (len(t), 3) and cols["q_true"].shape == (len(t), 4)
    # What was flown: the same trial in this process (deterministic) has the same rows.
    from landsim.scenarios.loader import load_scenario
    from landsim.sim.loop import Trial

    trace = Trial(load_scenario("hover")).run().trace
    np.testing.assert_array_equal(cols["p_true"], trace.p_true[: len(t)])
    np.testing.assert_array_equal(cols["q_est"], trace.q_est[: len(t)])
