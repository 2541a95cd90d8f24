"""The vision stage on frames from the real cameras: identification, pose accuracy against its own covariance, and
partial-view tracking near the ground.

Pose consistency: with white pixel noise of the σ the pipeline assumes, the pose error e (6,) over [δθ, δp] has
NEES eᵀ C⁻¹ e ~ χ²₆ when the returned covariance C is right. Over n poses every NEES must lie below the χ²₆ quantile
at 1 − 0.001/n (a 0.1 % family-wise false-alarm rate, Bonferroni), and the mean NEES inside the two-sided 99.9 %
band of χ²_{6n}/n (frames are independent: fresh pixel noise and a fresh AHRS tilt error each frame).
"""
from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from scipy.stats import chi2

from landsim.core.camera import CameraModel
from landsim.core.messages import AttitudeEstimate
from landsim.core.rotations import dcm_to_quat, euler_to_quat, so3_exp
from landsim.pads.pad import PlacedPad, default_pad_path, load_default_pad, load_pad
from landsim.sensors.camera import GeometricCamera, RasterCamera
from landsim.vehicle.state import VehicleState
from landsim.vision.blobs import detect_blobs
from landsim.vision.pipeline import (POSE_COST_P, TRACK_INFO_CHANGE_MAX, TRACK_MIN_MARKERS, VisionPipeline,
                                     information_change, weighted_pose)
from landsim.vision.pose import TiltPrior
from landsim.vision.refine import gravity_aided
from landsim.vision.pose import nees

SIGMA_PX = 0.5  # the LED paper's §6 blob-centre noise σ of the geometric camera, also what the pipeline assumes
TILT_SIGMA = 0.01  # AHRS 1-σ roll/pitch error (rad) reported with the attitude, and drawn into it
IDENT_FRAMES = 60  # the slowest code (Z, 0.5 Hz) identifies in ≤ 45 frames at 10 fps (test_tracker): margin


def _state(t, p, rpy=(0.0, 0.0, 0.0)):
    return VehicleState(t, np.asarray(p, float), np.zeros(3), euler_to_quat(*rpy), np.zeros(3),
                        np.array([0.0, 0.0, -9.81]), False)


def _ahrs(s: VehicleState, rng: np.random.Generator) -> AttitudeEstimate:
    """An AHRS estimate of the true attitude with a tilt error drawn from the σ it reports (rad)."""
    eps = np.array([rng.normal(0.0, TILT_SIGMA), rng.normal(0.0, TILT_SIGMA), 0.0])  # about world north, east
    R = so3_exp(eps) @ s.R_wb
    return AttitudeEstimate(s.t, np.asarray(dcm_to_quat(R)), np.zeros(3), TILT_SIGMA, 0.05)


def _truth_pose(cm: CameraModel, s: VehicleState, pad: PlacedPad) -> tuple[np.ndarray, np.ndarray]:
    """True camera pose in the pad frame (for scoring): R_pad_cam = R_l_w R_w_c, p = R_l_w (p_w_c − p_pad)."""
    R_w_c, p_w_c = cm.camera_pose(s.R_wb, s.p_w)
    R_l_w = pad.R_w_l.T
    return R_l_w @ R_w_c, R_l_w @ (p_w_c - pad.p_w)


def _nees_bounds(n: int) -> tuple[float, float, float]:
    """Per-pose NEES ceiling (Bonferroni over n at 0.1 %) and the 99.9 % band of the mean of n χ²₆."""
    lo, hi = chi2.ppf([0.0005, 0.9995], 6 * n) / n
    return float(chi2.ppf(1.0 - 0.001 / n, 6)), float(lo), float(hi)


@pytest.fixture(scope="module")
def pad_model():
    return load_default_pad(10.0)


@pytest.mark.parametrize("solver", ["refine_lm", "gravity_aided"])
def test_geometric_pose_is_consistent_with_its_covariance(pad_model, solver):
    # A yawed pad off the origin, the vehicle hovering 15 m above it, off-centre and tilted: the frame conversions
    # and the pose are both exercised.
    pad = PlacedPad("target", pad_model, np.array([3.0, -2.0, 0.0]), yaw=math.radians(30.0))
    cm = CameraModel.from_fov(1024, 768, 90.0)
    cam = GeometricCamera(cm, np.random.default_rng(11), sigma_px=SIGMA_PX)
    vp = VisionPipeline(cm, pad_model, SIGMA_PX, solver)
    rng = np.random.default_rng(12)
    ne, first_pose = [], None
    for k in range(IDENT_FRAMES + 60):
        s = _state(cm.frame_time(k), (4.0, -2.5, -15.0), (0.03, -0.02, 0.4))
        out = vp.process(cam.capture(s, [pad], k).onboard(), _ahrs(s, rng))
        if out.pose is None:
            assert first_pose is None, "the pose must not drop once the hovering vehicle has identified the pad"
            continue
        first_pose = k if first_pose is None else first_pose
        assert out.tracking.target is not None and {"A", "C", "E", "G", "D"} <= set(out.pose_markers)
        assert out.t_capture == pytest.approx(s.t) and out.sigma_px == SIGMA_PX
        ne.append(nees(out.pose, *_truth_pose(cm, s, pad)))
    assert first_pose is not None and first_pose <= IDENT_FRAMES
    ne = np.array(ne)
    ceiling, lo, hi = _nees_bounds(len(ne))
    assert len(ne) >= 60
    assert ne.max() < ceiling
    assert lo < ne.mean() < hi


def test_raster_frames_through_opencv_blob_detection_give_a_consistent_pose(pad_model):
    # Rendered night frames; the blobs come from OpenCV thresholding and moments. The pipeline is configured with
    # the night scenario's 0.3 px (its detection tolerance) and gives the pose each blob's own centroid σ (its
    # shot- and read-noise propagation), so the two-sided NEES checks the detector's uncertainty model and the
    # weighted pose covariance together.
    pad = PlacedPad("target", pad_model, np.zeros(3))
    cm = CameraModel.from_fov(1024, 768, 90.0)
    cam = RasterCamera(cm, np.random.default_rng(21))
    s0 = _state(0.0, (1.0, -0.5, -20.0), (0.02, -0.03, 0.2))
    vp = VisionPipeline(cm, pad_model, 0.3, "gravity_aided")
    rng = np.random.default_rng(22)
    ne = []
    for k in range(IDENT_FRAMES + 20):
        s = _state(cm.frame_time(k), s0.p_w, (0.02, -0.03, 0.2))
        frame = cam.capture(s, [pad], k)
        assert frame.points_px is None  # only pixels: the pipeline must detect the blobs itself
        out = vp.process(frame.onboard(), _ahrs(s, rng))
        blobs = detect_blobs(frame.image)
        np.testing.assert_array_equal(out.points_sigma_px, blobs.sigma_px)  # each blob's own σ, nothing clipped
        assert out.sigma_px == blobs.sigma_px.max() and out.sigma_px < 0.05  # far below the configured 0.3 px
        if out.pose is not None:
            ne.append(nees(out.pose, *_truth_pose(cm, s, pad)))
            assert out.cost < chi2.isf(POSE_COST_P, 2 * len(out.pose_markers) - 4)
    assert len(ne) >= 20
    ceiling, lo, hi = _nees_bounds(len(ne))
    assert max(ne) < ceiling
    assert lo < np.mean(ne) < hi


@pytest.mark.parametrize("solver,min_markers", [("gravity_aided", TRACK_MIN_MARKERS), ("refine_lm", 4)])
def test_partial_view_tracking_below_the_height_where_the_pad_fits(pad_model, solver, min_markers):
    # The 6 m pad fits the 768 px (73.7° vertical) frame down to h = 3 m / tan(36.9°) = 4 m; the vehicle identifies
    # it hovering at 8 m, then descends at 0.5 m/s to 0.5 m. Below ~4 m the finder pattern is cut by the frame edge;
    # the detection keeps it while at most two finders are out, and below that only marker-by-marker tracking from
    # the last pose gives a pose. Two markers and the AHRS tilt fix the pose for the gravity-aided solver;
    # refine_lm needs four.
    pad = PlacedPad("target", pad_model, np.zeros(3))
    cm = CameraModel.from_fov(1024, 768, 90.0)
    cam = GeometricCamera(cm, np.random.default_rng(31), sigma_px=SIGMA_PX)
    vp = VisionPipeline(cm, pad_model, SIGMA_PX, solver)
    rng = np.random.default_rng(32)
    rows = []  # partial-view frames: (h, markers in view, pose markers or None, NEES)
    for k in range(200):
        t = cm.frame_time(k)
        h = 8.0 if t < 6.0 else max(8.0 - 0.5 * (t - 6.0), 0.5)
        s = _state(t, (0.2, 0.1, -h))
        frame = cam.capture(s, [pad], k)
        out = vp.process(frame.onboard(), _ahrs(s, rng))
        n_vis = int(np.sum(frame.truth.pad == 0))  # truth, for scoring only: target markers in the frame
        if t >= 6.0 and out.tracking.target is None:
            e = nees(out.pose, *_truth_pose(cm, s, pad)) if out.pose is not None else math.nan
            rows.append((h, n_vis, out.pose_markers if out.pose is not None else None, e))
        elif t >= 6.0:
            assert out.pose is not None  # the full pattern in view always gives a pose
    # The detection keeps the pad with two finders out of view: C and G (3.2 m south of the camera) leave the
    # 36.87° half-height of the frame at h = 3.2 / tan 36.87° = 4.27 m, A and E (2.8 m north) at 3.73 m, and with
    # those four gone only marker-by-marker tracking gives a pose.
    assert 3.7 < rows[0][0] < 3.9
    posed = [r for r in rows if r[2] is not None]
    assert len(posed) >= 5 and min(r[0] for r in posed) < 3.5
    for h, n_vis, names, _ in posed:
        assert min_markers <= len(names) <= n_vis and len(names) < pad_model.n_markers
    ne = np.array([r[3] for r in posed])
    ceiling, lo, hi = _nees_bounds(len(ne))
    assert ne.max() < ceiling and lo < ne.mean() < hi
    # Tracking continues while enough markers stay in view (a missed frame is bridged), and stops for good
    # once fewer than the solver needs remain.
    h_stop = min(r[0] for r in posed)
    # (With one marker more than the solver's minimum in view: four can be D with the collinear B, Z, F, the
    # degenerate view of the next test.)
    before = [r for r in rows if r[0] >= h_stop and r[1] > min_markers]
    assert sum(r[2] is not None for r in before) >= 0.9 * len(before)
    assert all(r[2] is None for r in rows if r[1] < min_markers)
    assert all(r[2] is None for r in rows if r[0] < h_stop)
    after = [r for r in rows if r[0] < h_stop]
    assert after and after[0][1] < min_markers  # the frame after the last pose had too few markers
    if solver == "gravity_aided":
        assert h_stop < 2.6  # down to where fewer than 2 markers remain


@pytest.mark.parametrize("solver", [
    "refine_lm", "gravity_aided"])
def test_partial_view_of_three_collinear_markers_and_d_gives_no_pose_or_a_good_one(pad_model, solver):
    # At 3.6 m over (0.2, 0.1) only D and B, Z, F — three markers on the line x = −1.5 m — are in view: four points
    # with no homography (three collinear), which the homography-based starts (four-point, IPPE) cannot handle.
    # The pipeline may refuse the pose, but must not raise, and a pose it returns must be consistent. Thirty
    # copies of one tracking pipeline each get the frames of their own camera noise, so ~100 solves are tried.
    pad = PlacedPad("target", pad_model, np.zeros(3))
    cm = CameraModel.from_fov(1024, 768, 90.0)
    cam = GeometricCamera(cm, np.random.default_rng(41), sigma_px=SIGMA_PX)
    vp = VisionPipeline(cm, pad_model, SIGMA_PX, solver)
    rng = np.random.default_rng(42)
    k = 0
    for k in range(IDENT_FRAMES):  # identify hovering at 8 m
        s = _state(cm.frame_time(k), (0.2, 0.1, -8.0))
        vp.process(cam.capture(s, [pad], k).onboard(), _ahrs(s, rng))
    h = 8.0
    while h > 3.65:  # descend at 0.5 m/s, tracking the partial view below 4.3 m
        k, h = k + 1, h - 0.05
        s = _state(cm.frame_time(k), (0.2, 0.1, -h))
        out = vp.process(cam.capture(s, [pad], k).onboard(), _ahrs(s, rng))
    assert out.pose is not None
    ne, tried = [], 0
    for c in range(30):
        vc = copy.deepcopy(vp)
        cam_c = GeometricCamera(cm, np.random.default_rng(1000 + c), sigma_px=SIGMA_PX)
        for j in range(1, 5):
            s = _state(cm.frame_time(k + j), (0.2, 0.1, -3.6))
            frame = cam_c.capture(s, [pad], k + j)
            names = sorted(pad_model.names[m] for m in frame.truth.marker)
            if names != ["B", "D", "F", "Z"]:
                continue  # the blinking X, Y are lit: not the degenerate view
            tried += 1
            out = vc.process(frame.onboard(), _ahrs(s, rng))
            if out.pose is not None:
                ne.append(nees(out.pose, *_truth_pose(cm, s, pad)))
    assert tried >= 30
    if ne:
        ceiling, _, _ = _nees_bounds(len(ne))
        assert max(ne) < ceiling


def test_partial_views_are_tracked_below_a_height_that_scales_with_the_pad(pad_model):
    # 1.5 h_fit: 6 m for the default 6 m pad (h_fit = 3 m / 0.75 = 4 m), 12 m for the 12 m pad; a narrower lens
    # raises it with 1/tan of the half-FOV.
    cm = CameraModel.from_fov(1024, 768, 90.0)
    large = load_pad(default_pad_path().with_name("led_large.toml"), 10.0)
    assert VisionPipeline(cm, pad_model, SIGMA_PX).track_below_m == pytest.approx(6.0)
    assert VisionPipeline(cm, large, SIGMA_PX).track_below_m == pytest.approx(12.0)
    narrow = CameraModel.from_fov(1024, 768, 60.0)
    tan_half = 0.75 * math.tan(math.radians(30.0))  # vertical: (384/512) of the horizontal tan 30°
    assert VisionPipeline(narrow, pad_model, SIGMA_PX).track_below_m == pytest.approx(1.5 * 3.0 / tan_half)
    # The 12 m pad seen from a descent: once it overflows the frame (below ~8 m at this offset, with two finders
    # out) the markers still in view keep giving a pose, well above the 6 m a fixed height would allow.
    pad = PlacedPad("target", large, np.zeros(3))
    cam = GeometricCamera(cm, np.random.default_rng(41), sigma_px=SIGMA_PX)
    vp = VisionPipeline(cm, large, SIGMA_PX, "gravity_aided")
    rng = np.random.default_rng(42)
    partial = []  # (h, pose or None) of the frames without a full detection, between 12 m and 6 m
    for k in range(140):
        t = cm.frame_time(k)
        h = 16.0 if t < 6.0 else 16.0 - 1.25 * (t - 6.0)
        s = _state(t, (0.4, 0.2, -h))
        out = vp.process(cam.capture(s, [pad], k).onboard(), _ahrs(s, rng))
        if t >= 6.0 and out.tracking.target is None and 6.0 <= h <= 12.0:
            partial.append((h, out.pose))
    assert partial and max(h for h, _ in partial) > 7.0
    assert sum(p is not None for _, p in partial) >= 0.9 * len(partial)


def test_a_frame_with_its_truth_attached_is_refused() -> None:
    # The truth boundary at the pipeline's door: CameraFrame (pixels plus where they came from) is not accepted.
    pad = load_default_pad(10.0)
    model = CameraModel.from_fov(1024, 768, 90.0)
    placed = PlacedPad("pad", pad, np.zeros(3), 0.0)
    cam = GeometricCamera(model, np.random.default_rng(0))
    s = _state(0.0, (0.0, 0.0, -15.0))
    frame = cam.capture(s, [placed], 0)
    vp = VisionPipeline(model, pad, 0.5, "gravity_aided")
    with pytest.raises(TypeError, match="SensorFrame"):
        vp.process(frame, _ahrs(s, np.random.default_rng(1)))
    assert vp.process(frame.onboard(), _ahrs(s, np.random.default_rng(1))).index == 0


@pytest.mark.parametrize("names,h,sigma_px", [(None, 5.0, 0.5), (None, 5.0, 0.01), (("D", "B", "Z", "F"), 2.5, 0.5)])
def test_information_change_leaves_well_conditioned_poses_alone(pad_model, names, h, sigma_px):
    # The partial-view refusal (`information_change`) measures how much the information along the pose's least-known
    # direction changes within one σ of it. For the whole pad, and for a four-marker partial view at the geometric
    # camera's σ, the cost is quadratic at that scale: the change is far below the refusal threshold.
    cm = CameraModel.from_fov(1024, 768, 90.0)
    s = _state(0.0, (0.2, 0.1, -h), (0.01, -0.02, 0.3))
    R_w_c, p_w_c = cm.camera_pose(s.R_wb, s.p_w)
    idx = list(range(pad_model.n_markers)) if names is None else [pad_model.names.index(n) for n in names]
    X = pad_model.pts_l[idx]
    uv = ((X - p_w_c) @ R_w_c) @ cm.K.T
    px = uv[:, :2] / uv[:, 2:] + np.random.default_rng(1).normal(0.0, sigma_px, (len(X), 2))
    prior = TiltPrior.from_ahrs(s.R_wb, math.radians(0.5), cm.R_bc)
    sol = gravity_aided(px, X, cm.K, sigma_px, tilt=prior, with_cov=False)
    sig = np.full(len(X), sigma_px)
    sol, _ = weighted_pose(sol, px, X, cm.K, sig, (prior.down_cam, np.linalg.inv(prior.cov)), 0)
    assert information_change(sol, X, cm.K, sig) < 0.2 * TRACK_INFO_CHANGE_MAX
