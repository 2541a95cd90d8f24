"""The ArUco vision stage on rendered frames: per-marker IPPE poses inside their covariance, the filter's fix, the
search region, and the truth boundary."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from landsim.core.camera import CameraModel, projection_jacobian
from landsim.core.messages import AttitudeEstimate
from landsim.core.rotations import euler_to_quat, rot_z
from landsim.pads.pad import PlacedPad, default_pad_path, load_pad
from landsim.sensors.daylight import DaylightCamera
from landsim.vehicle.state import VehicleState
from landsim.vision.aruco import ArucoVision
from landsim.vision.pose import pose_error

FP = load_pad(default_pad_path().parent / "aruco_default.toml")
PAD = PlacedPad("pad", FP, np.array([2.0, 1.0, 0.0]), 0.3)
MODEL = CameraModel.from_fov(1024, 768, 62.2, dist=np.array([0.1, -0.2, 0.0, 0.0, 0.0]), rate_hz=10.0)
Q = euler_to_quat(0.03, -0.02, 0.4)


def frames(h: float, n: int, seed: int = 1):
    cam = DaylightCamera(MODEL, np.random.default_rng(seed))
    for k in range(n):
        p = np.array([2.0 + 0.3 * np.sin(k), 1.0 + 0.3 * np.cos(k), -h])
        st = VehicleState(k * 0.1, p, np.zeros(3), Q, np.zeros(3), np.zeros(3), False)
        f = cam.capture(st, [PAD], k)
        R_w_c, p_w_c = MODEL.camera_pose(st.R_wb, st.p_w)
        R_l_w = rot_z(PAD.yaw).T
        yield f, AttitudeEstimate(f.t, Q, np.zeros(3), np.radians(0.3), np.radians(1.0)), R_l_w @ R_w_c, R_l_w @ (p_w_c - PAD.p_w)


def descent_frames(heights, n: int, seed: int = 1):
    """Rendered frames at each height with a random heading, a few degrees of tilt and the pad anywhere in the
    middle of the view: (frame, AHRS estimate, true R_pad_cam, true p_pad_cam)."""
    rng = np.random.default_rng(seed)
    cam = DaylightCamera(MODEL, np.random.default_rng(seed + 1))
    R_l_w = rot_z(PAD.yaw).T
    for h in heights:
        for k in range(n):
            q = euler_to_quat(*np.radians(rng.normal(0.0, 2.0, 2)), rng.uniform(-np.pi, np.pi))
            p = np.array([2.0 + rng.uniform(-0.15, 0.15) * h, 1.0 + rng.uniform(-0.1, 0.1) * h, -h])
            st = VehicleState(k * 0.1, p, np.zeros(3), q, np.zeros(3), np.zeros(3), False)
            f = cam.capture(st, [PAD], k)
            R_w_c, p_w_c = MODEL.camera_pose(st.R_wb, st.p_w)
            yield f, AttitudeEstimate(f.t, q, np.zeros(3), np.radians(0.3), np.radians(1.0)), R_l_w @ R_w_c, R_l_w @ (p_w_c - PAD.p_w)


def test_marker_poses_lie_inside_their_covariance():
    # 6-dof NEES of each marker's IPPE-square pose against the truth, on markers of 15–160 px: χ²₆ has mean 6. The
    # linear σ²(JᵀJ)⁻¹ at the solution is far too small for small markers (its thinnest direction, the bearing, is
    # crossed by the curved tilt–position valley); the sampled covariance follows the estimator.
    vis = ArucoVision(MODEL, FP, roi=False)
    n6, n3, lin, fused = [], [], [], []
    for f, att, R_true, p_true in descent_frames((3.0, 6.0, 10.0), 12):
        for o in vis.process(f.onboard(), att).markers:
            e = pose_error(R_true, p_true, o.R_pad_cam, o.p_pad_cam)
            n6.append(float(e @ np.linalg.solve(o.cov, e)))
            n3.append(float(e[3:] @ np.linalg.solve(o.cov[3:, 3:], e[3:])))
            _, J = projection_jacobian(o.R_pad_cam, o.p_pad_cam, FP.corners_l(o.index), MODEL.K)
            lin.append(float(e @ (J.T @ J) @ e) / o.sigma_px**2)  # eᵀ (σ²(JᵀJ)⁻¹)⁻¹ e
            fx = o.fix(f.t)
            ef = pose_error(R_true, p_true, fx.R_pad_cam, fx.p_pad_cam)
            fused.append(float(ef @ np.linalg.solve(fx.cov, ef)))
            assert fx.tilt_prior_info is not None
    assert len(n6) >= 60
    # measured: 4.3 (6 dof), 2.0 (position, χ²₃ mean 3), linear 200, gravity-aided fix 5.4 (68 markers)
    assert 3.0 < np.mean(n6) < 10.0 and 1.5 < np.mean(n3) < 5.0
    assert np.mean(lin) > 30.0
    assert np.mean(fused) < 10.0


def test_region_search_finds_what_the_whole_frame_finds():
    roi, full = ArucoVision(MODEL, FP, roi=True), ArucoVision(MODEL, FP, roi=False)
    regions = []
    for f, att, _, _ in frames(8.0, 4, seed=2):
        a, b = roi.process(f.onboard(), att), full.process(f.onboard(), att)
        assert a.ids == b.ids == (3, 7)
        for m, n in zip(a.markers, b.markers):
            np.testing.assert_allclose(m.corners_px, n.corners_px, atol=0.05)
        regions.append(a.roi)
    assert regions[0] is None and all(r is not None for r in regions[1:])  # the first frame searches everything
    u0, v0, u1, v1 = regions[-1]
    assert (u1 - u0) * (v1 - v0) < 0.2 * MODEL.width * MODEL.height


def test_refuses_a_frame_with_its_truth():
    f, att, _, _ = next(frames(5.0, 1))
    with pytest.raises(TypeError, match="SensorFrame"):
        ArucoVision(MODEL, FP).process(f, att)
