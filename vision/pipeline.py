"""The onboard vision stage: one camera frame in, the target pad's identification and camera pose out.

frame → (raster: blob detection) → undistortion → pad tracking and identification → pose solve on the target's
visible markers. It reads the frame's pixels and the AHRS estimate only; the frame's truth record is never touched.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from estimator.ahrs import AttitudeEstimate
from vehicle.frames import quat_to_dcm
from vision.blobs import detect_blobs
from vision.camera import CameraFrame, CameraModel
from vision.pad import PadModel
from vision.pose import PoseSolution, TiltPrior, gravity_aided, refine_lm
from vision.tracker import PadTracker, TrackerOutput

PoseSolverName = Literal["refine_lm", "gravity_aided"]


@dataclass(frozen=True)
class VisionOutput:
    """The vision stage's result for one frame.

    Attributes:
        t_capture: mid-exposure time of the frame (s): the time the pose refers to.
        index: frame index.
        points_px: undistorted blob centres (N, 2) px.
        tracking: pad tracking and identification.
        pose: camera pose relative to the target pad, when the identified target was detected; else None.
        pose_markers: names of the markers the pose used.
    """

    t_capture: float
    index: int
    points_px: np.ndarray
    tracking: TrackerOutput
    pose: PoseSolution | None
    pose_markers: tuple[str, ...]


class VisionPipeline:
    """Detection, identification and pose of the target pad, frame by frame.

    Args:
        camera: the camera model (intrinsics, distortion, mount).
        target: the target pad's model.
        sigma_px: blob-centre noise σ assumed by detection and pose (px).
        solver: "refine_lm" (all visible markers, maximum likelihood) or "gravity_aided" (adds the AHRS tilt).
        tilt_sigma_extra: tilt error the AHRS does not report, added in quadrature to its σ for the prior (rad).
    """

    def __init__(self, camera: CameraModel, target: PadModel, sigma_px: float, solver: PoseSolverName = "refine_lm",
                 tilt_sigma_extra: float = 0.0) -> None:
        self.camera, self.target, self.sigma = camera, target, sigma_px
        self.solver = solver
        self.tilt_extra = tilt_sigma_extra
        self.tracker = PadTracker(target, camera.rate_hz, sigma_px)

    def process(self, frame: CameraFrame, att: AttitudeEstimate) -> VisionOutput:
        """Run the stage on one frame with the AHRS estimate at its capture time."""
        if frame.image is not None:
            pts = detect_blobs(frame.image).centroids
        else:
            pts = frame.points_px if frame.points_px is not None else np.zeros((0, 2))
        pts = self.camera.undistort_px(pts) if len(pts) and self.camera.has_distortion else np.asarray(pts, float).reshape(-1, 2)
        tr = self.tracker.update(pts, frame.index)
        pose, names = None, ()
        if tr.target is not None:
            pose, names = self._solve(tr, att)
        return VisionOutput(frame.t, frame.index, pts, tr, pose, names)

    def _solve(self, tr: TrackerOutput, att: AttitudeEstimate) -> tuple[PoseSolution | None, tuple[str, ...]]:
        det = tr.target
        pad = self.target
        idx = list(pad.finders)
        px = [det.px_by_marker[i] for i in idx]
        state = next(s for s in tr.tracks if s.det is det)
        obs = state.status.observation
        for a, m in enumerate(pad.active):
            if obs.status[a] == 1:  # a lit active marker, found on its line: one more point for the pose
                idx.append(m)
                px.append(obs.px[a])
        pts_px = np.array(px)
        pts_l = pad.pts_l[idx]
        names = tuple(pad.names[i] for i in idx)
        K = self.camera.K
        if self.solver == "gravity_aided":
            sigma_t = float(np.hypot(att.tilt_sigma, self.tilt_extra))
            prior = TiltPrior.from_ahrs(quat_to_dcm(att.q_wb), sigma_t, self.camera.R_bc)
            return gravity_aided(pts_px, pts_l, K, self.sigma, tilt=prior), names
        return refine_lm(pts_px, pts_l, K, self.sigma), names
