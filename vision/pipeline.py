"""The onboard vision stage: one camera frame in, the target pad's identification and camera pose out.

frame → (raster: blob detection) → undistortion → pad tracking and identification (the tracker keeps a pad with up
to two finder markers missed or out of the frame) → pose solve on the target's visible markers; once identified, a
view with fewer finders (the pad overflowing the frame near the ground) is tracked marker by marker from the last
pose. It reads the frame's pixels and the AHRS estimate only; the frame's truth record is never touched.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from landsim.core.camera import CameraModel
from landsim.core.messages import AttitudeEstimate, SensorFrame
from landsim.core.rotations import quat_to_dcm
from landsim.pads.pad import PadModel
from landsim.vision.blobs import detect_blobs
from landsim.vision.marker_health import MarkerHealth
from landsim.vision.pose import PoseSolution, TiltPrior
from landsim.vision.refine import gravity_aided, refine_lm
from landsim.vision.tracker import PadTracker, TrackerOutput

PoseSolverName = Literal["refine_lm", "gravity_aided"]

#: Partial-view tracking: largest frame gap since the last pose, association gate (px), fewest markers (with the
#: gravity-aided solver: three, so that the residual can expose a wrong association), and the largest reprojection
#: RMS accepted (in pixel σ).
TRACK_MAX_GAP_FRAMES = 3
TRACK_GATE_PX = 40.0
TRACK_MIN_MARKERS = 3
#: Partial views are tracked only below this camera height, in units of the pad's fit height h_fit (the lowest height
#: at which the whole pad fits the frame, `landsim.core.camera.fit_height_m`; 4 m for the default 6 m pad and camera,
#: so 6 m): above it the whole pad is in view, and a frame without a full detection is better skipped than solved
#: from a guess. The margin over h_fit covers the pad off the image centre and the vehicle's tilt.
TRACK_BELOW_FIT = 1.5
TRACK_MAX_RMS_SIGMA = 3.0



@dataclass(frozen=True)
class VisionOutput:
    """The vision stage's result for one frame.

    Attributes:
        t_capture: mid-exposure time of the frame (s): the time the pose refers to.
        index: frame index.
        points_px: undistorted blob centres (N, 2) px.
        sigma_px: 1-σ noise of each coordinate of ``points_px`` that detection and pose assumed for this frame (px).
        tracking: pad tracking and identification.
        pose: camera pose relative to the target pad, when the identified target was detected; else None.
        pose_markers: names of the markers the pose used.
    """

    t_capture: float
    index: int
    points_px: np.ndarray
    sigma_px: float
    tracking: TrackerOutput
    pose: PoseSolution | None
    pose_markers: tuple[str, ...]


class VisionPipeline:
    """Detection, identification and pose of the target pad, frame by frame.

    Args:
        camera: the camera model (intrinsics, distortion, mount).
        target: the target pad's model.
        sigma_px: blob-centre noise σ assumed by detection and pose (px); with rendered frames, the floor under the
            blob detector's own per-frame σ.
        solver: "refine_lm" (all visible markers, maximum likelihood) or "gravity_aided" (adds the AHRS tilt).
        tilt_sigma_extra: tilt error the AHRS does not report, added in quadrature to its σ for the prior (rad).
        known_pads: the other pad models the vehicle knows (its pad database without the target), against which the
            codes a dead active marker leaves must be unique (`landsim.vision.marker_health`).
    """

    def __init__(self, camera: CameraModel, target: PadModel, sigma_px: float, solver: PoseSolverName = "refine_lm",
                 tilt_sigma_extra: float = 0.0, known_pads: tuple[PadModel, ...] = ()) -> None:
        self.camera, self.target, self.sigma = camera, target, sigma_px
        self.sigma_floor = sigma_px
        self.solver = solver
        self.tilt_extra = tilt_sigma_extra
        self.tracker = PadTracker(target, camera.rate_hz, sigma_px, camera=camera)
        #: Dead markers and what they leave of the identification (onboard health, `landsim.vision.marker_health`).
        self.health = MarkerHealth(target, camera, known_pads)
        self._last: tuple[int, PoseSolution, np.ndarray] | None = None  # frame, pose and AHRS R_w_c of the last solve
        #: Camera height (m) below which partial views are tracked: `TRACK_BELOW_FIT` times the target's fit height.
        self.track_below_m = TRACK_BELOW_FIT * camera.fit_height_m(target.half_extent_m)

    def process(self, frame: SensorFrame, att: AttitudeEstimate) -> VisionOutput:
        """Run the stage on one frame with the AHRS estimate at its capture time. It reads the pixels, the time and
        the index only; the loop hands it the camera frame's onboard part, which carries no truth."""
        if not isinstance(frame, SensorFrame):  # the truth boundary: a frame with its truth attached is refused
            raise TypeError(f"VisionPipeline.process takes a SensorFrame (the onboard part of a frame), not {type(frame).__name__}")
        sigma = self.sigma_floor
        if frame.image is not None:
            blobs = detect_blobs(frame.image)
            pts = blobs.centroids
            if len(pts):
                # Rendered frames: the blob detector's own centroid σ (its largest in the frame: one σ serves all
                # points of the solve), not a nominal one.
                sigma = max(float(np.max(blobs.sigma_px)), self.sigma_floor)
        else:
            pts = frame.points_px if frame.points_px is not None else np.zeros((0, 2))
        self.sigma = sigma
        pts = self.camera.undistort_px(pts) if len(pts) and self.camera.has_distortion else np.asarray(pts, float).reshape(-1, 2)
        R_w_c = quat_to_dcm(att.q_wb) @ self.camera.R_bc
        tr = self.tracker.update(pts, frame.index, R_w_c @ np.linalg.inv(self.camera.K))
        self.health.update(tr)
        self.tracker.excused = self.health.excused  # from the next frame on
        pose, names = None, ()
        if tr.target is not None:
            pose, names = self._solve(tr, att)
        elif (self._last is not None and frame.index - self._last[0] <= TRACK_MAX_GAP_FRAMES
              and -self._last[1].p_pad_cam[2] < self.track_below_m):
            pose, names = self._track_markers(pts, att, R_w_c)
        if pose is not None:
            self._last = (frame.index, pose, R_w_c)
        return VisionOutput(frame.t, frame.index, pts, self.sigma, tr, pose, names)

    def _track_markers(self, pts: np.ndarray, att: AttitudeEstimate, R_w_c: np.ndarray) -> tuple[PoseSolution | None, tuple[str, ...]]:
        """Pose from a partial view of the identified pad: when the full finder pattern is no longer in the frame
        (below the fit height, 4 m for the 6 m pad, the pad overflows the field of view), the markers still in view
        are associated with the blobs nearest to where the last pose projects them, and the pose is solved from those
        alone. The prediction takes the rotation since the last pose from the AHRS:
        R_pad_cam ≈ R_pad_cam,last R_w_c,lastᵀ R_w_c."""
        if len(pts) < TRACK_MIN_MARKERS:
            return None, ()
        _, last, R_w_c_last = self._last
        pad, K, cam = self.target, self.camera.K, self.camera
        R_pred = last.R_pad_cam @ R_w_c_last.T @ R_w_c
        pc = (pad.pts_l - last.p_pad_cam) @ R_pred  # markers in the camera frame: R_pad_camᵀ (X − p)
        front = pc[:, 2] > 0
        proj = np.full((len(pc), 2), np.inf)
        proj[front] = (pc[front, :2] / pc[front, 2:3]) * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
        inside = front & (proj[:, 0] >= 0) & (proj[:, 0] < cam.width) & (proj[:, 1] >= 0) & (proj[:, 1] < cam.height)
        d = np.linalg.norm(proj[:, None, :] - pts[None, :, :], axis=2)  # (markers, blobs)
        near_blob = np.argmin(d, axis=1)
        near_marker = np.argmin(d, axis=0)
        # A marker takes its nearest blob when that blob's nearest marker is this one (mutual), within the gate.
        ok = [m for m in range(len(pc)) if inside[m] and d[m, near_blob[m]] <= TRACK_GATE_PX and near_marker[near_blob[m]] == m]
        # With the AHRS tilt three markers over-determine yaw and position; without it the pose needs four, no three
        # on a line.
        if self.solver != "gravity_aided":
            if len(ok) < 4 or (len(ok) == 4 and _three_collinear(pad.pts_l[ok, :2])):
                return None, ()
        elif len(ok) < TRACK_MIN_MARKERS:
            return None, ()
        sol = self._pose(pts[[near_blob[m] for m in ok]], pad.pts_l[ok], att)
        if sol is None or sol.reproj_rms_px > TRACK_MAX_RMS_SIGMA * self.sigma:
            return None, ()
        return sol, tuple(pad.names[m] for m in ok)

    def _solve(self, tr: TrackerOutput, att: AttitudeEstimate) -> tuple[PoseSolution | None, tuple[str, ...]]:
        det = tr.target
        pad = self.target
        idx = [i for i in pad.finders if det.finder_idx[i] >= 0]  # the finders found (up to two may be missing)
        px = [det.px_by_marker[i] for i in idx]
        state = next(s for s in tr.tracks if s.det is det)
        obs = state.status.observation
        for a, m in enumerate(pad.active):
            if obs.status[a] == 1:  # a lit active marker, found on its line: one more point for the pose
                idx.append(m)
                px.append(obs.px[a])
        return self._pose(np.array(px), pad.pts_l[idx], att), tuple(pad.names[i] for i in idx)

    def _pose(self, pts_px: np.ndarray, pts_l: np.ndarray, att: AttitudeEstimate) -> PoseSolution | None:
        """The configured solver on named marker pixels (N, 2) and their pad-frame positions (N, 3)."""
        K = self.camera.K
        if self.solver == "gravity_aided":
            sigma_t = float(np.hypot(att.tilt_sigma, self.tilt_extra))
            prior = TiltPrior.from_ahrs(quat_to_dcm(att.q_wb), sigma_t, self.camera.R_bc)
            return gravity_aided(pts_px, pts_l, K, self.sigma, tilt=prior)
        if len(pts_px) < 4:
            return None
        return refine_lm(pts_px, pts_l, K, self.sigma)


def _three_collinear(xy: np.ndarray, tol_m2: float = 1e-3) -> bool:
    """Whether three of four planar points (m) are collinear: four such points do not fix a planar pose."""
    for i, j, k in ((0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)):
        a, b = xy[j] - xy[i], xy[k] - xy[i]
        if abs(a[0] * b[1] - a[1] * b[0]) < tol_m2:
            return True
    return False
