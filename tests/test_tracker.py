"""Tracking and identifying the target among look-alike pads, on frames from the real geometric camera."""
import numpy as np
import pytest

from landsim.core.camera import CameraModel
from landsim.core.rotations import euler_to_quat
from landsim.pads.pad import PlacedPad, decoy_pad_path, load_default_pad, load_pad
from landsim.sensors.camera import GeometricCamera
from landsim.vehicle.state import VehicleState
from landsim.vision.tracker import PadTracker


def _state(t, p):
    q = euler_to_quat(0.0, 0.0, 0.0)
    return VehicleState(t, np.asarray(p, float), np.zeros(3), q, np.zeros(3), np.array([0, 0, -9.81]), False)


@pytest.mark.parametrize("dropout, max_latency", [(0.0, 45), (0.2, 60)])
def test_target_identified_and_decoy_rejected_with_both_in_view(dropout, max_latency):
    # Latency bounds: without dropout Z's 2 periods at 10 fps + 1 frame (its on- and off-interval seen whole after
    # the first edge); with each marker missed 20 % of the time 3 periods (test_identification: the edges take
    # longer to pin down when an "off" sample is weak evidence).
    target, decoy = load_default_pad(10.0), load_pad(decoy_pad_path(), 10.0)
    pads = [PlacedPad("target", target, np.array([0.0, 0.0, 0.0])), PlacedPad("decoy", decoy, np.array([0.0, 12.0, 0.0]))]
    cam_model = CameraModel.from_fov(1024, 768, 90.0)
    cam = GeometricCamera(cam_model, np.random.default_rng(4), sigma_px=0.5, dropout=dropout)
    tracker = PadTracker(target, 10.0, 0.5, camera=cam_model)
    out = None
    for k in range(80):  # 8 s hovering 30 m above the point between the pads: both always in view
        frame = cam.capture(_state(cam_model.frame_time(k), (0.0, 6.0, -30.0)), pads, k)
        out = tracker.update(cam_model.undistort_px(frame.points_px), k)
        # The decoy is 6 m east of the camera: the right half of the image. No track there is ever the target.
        assert not any(s.identified for s in out.tracks if s.det is not None and s.det.center_px[0] > 512)
    assert len(out.tracks) == 2
    assert out.target_identified and out.target is not None
    # The identified track is the real target: its centre marker projects where the target's D does.
    R_w_c, p_w_c = cam_model.camera_pose(*_pose(_state(0.0, (0.0, 6.0, -30.0))))
    d_px = cam_model.project(cam_model.world_to_camera(R_w_c, p_w_c, np.zeros((1, 3))))[0]
    assert np.hypot(*(out.target.center_px - d_px)) < 3.0  # within 6 σ of the pixel noise
    decoy_track = next(s for s in out.tracks if not s.identified)
    assert decoy_track.rejected
    assert out.latency_frames is not None and out.latency_frames <= max_latency


@pytest.mark.parametrize("dropout", [0.0, 0.2])
def test_decoy_alone_never_becomes_the_target(dropout):
    target, decoy = load_default_pad(10.0), load_pad(decoy_pad_path(), 10.0)
    pads = [PlacedPad("decoy", decoy, np.array([0.0, 0.0, 0.0]))]
    cam_model = CameraModel.from_fov(1024, 768, 90.0)
    cam = GeometricCamera(cam_model, np.random.default_rng(5), sigma_px=0.5, dropout=dropout)
    tracker = PadTracker(target, 10.0, 0.5, camera=cam_model)
    for k in range(100):
        frame = cam.capture(_state(cam_model.frame_time(k), (0.0, 0.0, -25.0)), pads, k)
        out = tracker.update(cam_model.undistort_px(frame.points_px), k)
        assert not out.target_identified
    assert out.any_detected and out.tracks[0].rejected


def _pose(s):  # noqa: ANN001, ANN202
    """(R_wb, p_w) of a vehicle state."""
    return s.R_wb, s.p_w
