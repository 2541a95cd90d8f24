"""The ArUco vision stage on rendered frames: per-marker IPPE poses inside their covariance, the filter's fix, the
search region, and the truth boundary."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from landsim.core.camera import CameraModel
from landsim.core.messages import AttitudeEstimate
from landsim.core.rotations import euler_to_quat, rot_z
from landsim.pads.pad import PlacedPad, default_pad_path, load_pad
from landsim.sensors.daylight import DaylightCamera
from landsim.vehicle.state import VehicleState
from landsim.vision.aruco import ArucoVision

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


def test_marker_poses_lie_inside_their_covariance():
    vis = ArucoVision(MODEL, FP)
    nees_ippe, nees_fused = [], []
    for f, att, R_true, p_true in frames(3.0, 4):
        out = vis.process(f.onboard(), att)
        assert out.ids == (3, 7)
        for o in out.markers:
            th = cv2.Rodrigues(R_true @ o.R_pad_cam.T)[0].ravel()  # R_true = exp([δθ]×) R_est
            e = np.r_[th, p_true - o.p_pad_cam]
            nees_ippe.append(float(e @ np.linalg.solve(o.cov, e)))
            fx = o.fix(f.t)
            th = cv2.Rodrigues(R_true @ fx.R_pad_cam.T)[0].ravel()
            e = np.r_[th, p_true - fx.p_pad_cam]
            nees_fused.append(float(e @ np.linalg.solve(fx.cov, e)))
            assert fx.tilt_prior_info is not None
            # The paper's P(x, y, z): the marker 3 m below the camera, within the view.
            assert o.p_cam_marker[2] == pytest.approx(3.0, abs=0.2)
    # 6-dof NEES: χ²₆ has mean 6. The corners' errors are correlated within a marker (the rendering's blur), so the
    # IPPE poses run higher; the gravity-aided fix, whose tilt is the AHRS's, stays near 6.
    assert np.mean(nees_fused) < 10.0 and np.mean(nees_ippe) < 30.0  # measured: 6.8 and 20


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
