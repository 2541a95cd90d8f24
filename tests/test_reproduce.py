"""Smoke test of the LED paper reproduction (landsim.studies.led_paper) on a reduced setting, plus its trajectory set-up.

The full run (4 trajectories, 5 ranges × 500 frames) belongs to `landsim reproduce led-paper`; here one trajectory
at every second frame and 8 frames per range. Expected times come from the closed-form view geometry of the LED paper's
camera (±36.87° along track) on the paper's trajectory, not from a previous run.
"""
from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

from landsim.core.camera import project
from landsim.core.rotations import so3_exp
from landsim.studies.led_paper import (
    CRUISE_HEIGHT_M,
    PITCH_POSE_DEG,
    PITCH_RECOGNITION_DEG,
    AhrsTiltError,
    Setup,
    hover_state,
    paper_trajectory,
    refine_lm_frames,
    run_led_paper,
    run_range,
    t_cam_cov,
)
from landsim.vision.pose import crlb

HALF_V = math.atan(384.0 / 512.0)  # half the along-track field of view (rad)


def test_paper_trajectory_and_pitch_sign() -> None:
    v = paper_trajectory(2.0, 15.0)
    assert np.allclose(v.state_at(0.0).p_w, [-50.0, 0.0, -50.0])
    assert np.allclose(v.state_at(10.0).p_w, [0.0, 0.0, -30.0])
    assert np.allclose(v.state_at(17.5).p_w, [0.0, 0.0, -15.0])
    assert np.allclose(v.state_at(25.0).p_w, [0.0, 0.0, 0.0])
    assert np.allclose(v.state_at(5.0).v_w, [5.0, 0.0, 2.0])
    # +pitch tilts the camera's optical axis toward the direction of flight (north).
    R_w_c, _ = Setup.paper().camera.camera_pose(*_pose(v.state_at(3.0)))
    axis = R_w_c[:, 2]
    assert axis[0] > 0 and math.isclose(math.degrees(math.atan2(axis[0], axis[2])), 15.0, abs_tol=1e-9)
    s = hover_state(20.0, 1.0)
    assert np.allclose(s.p_w, [0, 0, -20.0]) and np.allclose(s.v_w, 0.0)


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, object]:
    out = tmp_path_factory.mktemp("led_paper")
    stages: list[str] = []
    rep = run_led_paper(out, seed=3, frames_per_range=8, trajectory_stride=2, approach_vz=(0.0,), ranges_m=(10.0,),
                        gravity_seeds=2, progress=lambda s, f: stages.append(s), workers=2)
    # One task per range chunk, trajectory, seed and recognition mode, reported as each completes.
    assert sorted(stages) == sorted(["range 10 m", "trajectory 0 m/s", "seed study", "seed study",
                                     "recognition (raster)", "recognition (geometric)"])
    return rep, out


def test_worker_processes_do_not_change_the_result(quick_report) -> None:
    """The range study's chunk seeds come from the master seed, not from the worker: the same range run in this
    process gives the report's numbers exactly."""
    rep, _ = quick_report
    ss = np.random.SeedSequence(3).spawn(4 + 2 * 1 + 2 * 1)
    again = run_range(Setup.paper(), 10.0, 8, ss[4 + 2 * 1])
    assert json.dumps(again, default=float) == json.dumps(rep["ranges"][0], default=float)


def test_reproduction_writes_its_report(quick_report) -> None:
    rep, out = quick_report
    for name in ["report.json", "report.md", *rep["plots"]]:
        assert (out / name).is_file() and (out / name).stat().st_size > 200
    on_disk = json.loads((out / "report.json").read_text())
    assert set(on_disk) >= {"recognition", "trajectories", "ranges", "targets", "geometry"}
    md = (out / "report.md").read_text()
    assert "| event | paper |" in md and "Where and why" in md


def test_recognition_timeline_follows_the_view_geometry(quick_report) -> None:
    rep, _ = quick_report
    th = math.radians(PITCH_RECOGNITION_DEG)
    # Far corners (3 m past the centre) enter the image when 30 m · tan(half_v + θ) ahead: first full view.
    t_full = (3.0 - CRUISE_HEIGHT_M * math.tan(HALF_V + th) + 50.0) / 5.0
    # C and G (3 m behind) leave in the descent at h = 3 / tan(half_v − θ).
    t_cg = 10.0 + (CRUISE_HEIGHT_M - 3.0 / math.tan(HALF_V - th)) / 2.0
    for mode in ("raster", "geometric"):
        r = rep["recognition"][mode]
        # Frames are 0.1 s apart; the LED disc (0.15 m) must be inside too, hence up to one more frame.
        assert t_full <= r["first_detection_s"] <= t_full + 0.2, (mode, r["first_detection_s"])
        assert t_cg - 0.2 <= r["last_recognition_s"] <= t_cg, (mode, r["last_recognition_s"])
        # One complete period of each code after the first detection, at most two (edge phase): X 5, Y 10, Z 20
        # frames per period at 10 fps.
        for name, per in (("X", 5), ("Y", 10), ("Z", 20)):
            assert per <= r["marker_frames"][name] <= 2 * per + 1, (mode, name, r["marker_frames"])
        assert r["recognised_frames"] == max(r["marker_frames"].values())


def test_pose_study_geometry_and_gravity_aid(quick_report) -> None:
    rep, _ = quick_report
    tr = rep["trajectories"][0]
    th = math.radians(PITCH_POSE_DEG)
    t_first = (3.0 - CRUISE_HEIGHT_M * math.tan(HALF_V + th) + 50.0) / 5.0  # 5.76 s: all of the pad in view
    assert t_first <= tr["detected_span_s"][0] <= t_first + 0.25
    st = tr["stats"]
    for s, ph in st.items():
        assert ph["approach"]["n_frames"] + ph["approach"]["n_failed"] > 0, s
    # The AHRS tilt (0.2°) removes the tilt/position valley: a third of the paper solver's error at most.
    assert st["gravity_aided"]["approach"]["max_pos_m"] < st["modified_four_point"]["approach"]["max_pos_m"] / 3
    rr = rep["ranges"][0]
    assert rr["n_detected"] == 8 and 7 <= rr["mean_points"] <= 10
    assert all(np.isfinite(rr["solvers"]["refine_lm"]["efficiency"]))
    ss = rep["seed_study"]
    assert ss["n_seeds"] == 2 and len(ss["gravity_max_pos_m"]) == 2
    cols = ss["gravity_by_ahrs_sigma_deg"]
    assert cols["0.2"]["max_pos_m"] == ss["gravity_max_pos_m"] and all(len(c["max_pos_m"]) == 2 for c in cols.values())
    assert all(np.isfinite(rr["solvers"]["refine_lm"]["efficiency_t_cam"]))
    assert max(ss["gravity_max_pos_m"]) < min(ss["four_point_max_pos_m"])


def test_ahrs_tilt_error_is_gauss_markov() -> None:
    """Stationary σ and lag-one correlation φ = exp(−Δt/τ); τ = 0 is white. N = 20 000 steps: the sample σ has a
    relative standard error ≈ √((1 + φ²) / (2N(1 − φ²))) ≈ 0.8 %, the lag-one correlation ≈ √((1 − φ²)/N) ≈ 0.005;
    the tolerances are about 4 standard errors."""
    sigma, tau, dt, n = math.radians(0.2), 0.25, 0.1, 20_000
    for tau_s, phi in ((tau, math.exp(-dt / tau)), (0.0, 0.0)):
        m = AhrsTiltError(sigma, tau_s, np.random.default_rng(5))
        e = np.array([m.error(k * dt) for k in range(n)])
        assert np.allclose(e.std(axis=0), sigma, rtol=0.035)
        for ax in range(2):
            assert abs(np.corrcoef(e[:-1, ax], e[1:, ax])[0, 1] - phi) < 0.025


def test_t_cam_cov_matches_the_bound_in_camera_coordinates() -> None:
    """The transformed CRLB equals σ²(JᵀJ)⁻¹ computed directly with t = −Rᵀp as the position parameter."""
    setup = Setup.paper()
    R, p = setup.truth_pose(hover_state(20.0, 0.3))
    pad = setup.pad
    pts, K, s = pad.pts_l, setup.camera.K, 0.5

    def pixels(x: np.ndarray) -> np.ndarray:  # x = [δθ (pad frame, left), t]; p = −R' t
        R_ = so3_exp(x[:3]) @ R
        return project(R_, -R_ @ x[3:], pts, K).ravel()

    x0 = np.concatenate([np.zeros(3), -R.T @ p])
    h = 1e-6
    J = np.column_stack([(pixels(x0 + h * d) - pixels(x0 - h * d)) / (2 * h) for d in np.eye(6)])
    direct = s**2 * np.linalg.inv(J.T @ J)[3:, 3:]
    assert np.allclose(t_cam_cov(R, p, crlb(R, p, pts, K, s)), direct, rtol=1e-5, atol=1e-12)


def _pose(s):  # noqa: ANN001, ANN202
    """(R_wb, p_w) of a vehicle state."""
    return s.R_wb, s.p_w


def _opencv_ml(px: np.ndarray, pl: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Independent maximum-likelihood pose, OpenCV only: both IPPE solutions, each refined by solvePnPRefineLM, the
    lower reprojection error kept. Returns the camera position in the pad frame (m)."""
    _, rvecs, tvecs, _ = cv2.solvePnPGeneric(pl, px, K, None, flags=cv2.SOLVEPNP_IPPE)
    best = None
    for rv, tv in zip(rvecs, tvecs):
        rv, tv = cv2.solvePnPRefineLM(pl, px, K, None, rv.copy(), tv.copy())
        err = float(np.sum((cv2.projectPoints(pl, rv, tv, K, None)[0].reshape(-1, 2) - px) ** 2))
        if best is None or err < best[0]:
            best = (err, cv2.Rodrigues(rv)[0], tv.ravel())
    _, Rc, tc = best
    return -Rc.T @ tc


@pytest.mark.parametrize("height", [20.0, 30.0, 50.0])
def test_refine_lm_height_matches_an_independent_ml_monte_carlo(height: float) -> None:
    """From 20 to 50 m the height error is dominated by the curvature bias (≈ 0.75·r·E|ε|²), so the linear bound is
    no yardstick there; the maximum-likelihood estimator is. At the study's geometry (over the pad, attitude
    [0, 2°, 0]) and with its marker sets (7 finders plus the active markers lit in each frame, from the study's own
    detection), pixels are made here with cv2.projectPoints and this test's own noise, and solved by OpenCV's
    IPPE + LM and by landsim's refine_lm. Their pz RMS must agree within the target's 10 %; both solve the same
    pixels, so sampling noise cancels and only a solver that misses the ML optimum can fail this."""
    setup = Setup.paper()
    K = setup.camera.K
    n = 120
    rng = np.random.default_rng(int(height))
    frames, pz_cv = [], []
    for k in range(n):
        state = hover_state(height, k / 10.0 + 0.0137 * math.sqrt(2))
        R, p = setup.truth_pose(state)
        frames.append((R, p))
    # The marker sets the study sees at these times (its GeometricCamera + detection; names only).
    views = _study_marker_sets(setup, height, n)
    sets, truth_pz = [], []
    for (R, p), (names, pl) in zip(frames, views):
        Rc = R.T  # pad → camera
        px = cv2.projectPoints(pl, cv2.Rodrigues(Rc)[0], -Rc @ p, K, None)[0].reshape(-1, 2)
        px = px + rng.normal(0.0, 0.5, px.shape)
        sets.append((px, pl, names))
        pz_cv.append(_opencv_ml(px, pl, K)[2] - p[2])
        truth_pz.append(p[2])
    sols = refine_lm_frames(sets, K)
    pz_lm = np.array([s.p_pad_cam[2] for s in sols]) - np.array(truth_pz)
    rms_lm, rms_cv = np.sqrt(np.mean(pz_lm**2)), np.sqrt(np.mean(np.square(pz_cv)))
    assert abs(rms_lm / rms_cv - 1.0) <= 0.10, (rms_lm, rms_cv)
    assert 7 <= np.mean([len(s[2]) for s in sets]) <= 10


def _study_marker_sets(setup: Setup, height: float, n: int) -> list[tuple[list[str], np.ndarray]]:
    """(names, pad points) of the markers the range study identifies in its frames 0 … n − 1 at ``height``."""
    from landsim.sensors.camera import GeometricCamera
    from landsim.studies.led_paper import SIGMA_PX, correspondences
    from landsim.vision.detection import Detected, detect_pad

    m = setup.camera
    cam = GeometricCamera(m, np.random.default_rng(0), SIGMA_PX)
    out = []
    for k in range(n):
        state = hover_state(height, k / m.rate_hz + 0.0137 * math.sqrt(2))
        det = detect_pad(m.undistort_px(cam.capture(state, [setup.placed], k).points_px), SIGMA_PX, setup.pad)
        assert isinstance(det, Detected)
        _, pl, names = correspondences(det, setup.pad)
        out.append((names, pl))
    return out
