"""The onboard ArUco vision stage: a daylight frame in, each detected marker's id, corners and camera pose out.

frame → ``cv2.aruco.ArucoDetector`` (the pad's dictionary, sub-pixel corner refinement) in a region around where the
markers were last seen, or the whole frame when none was seen lately and every `FULL_FRAME_EVERY` frames (so a
marker entering the view is found) → undistorted corners → per marker ``cv2.solvePnPGeneric(...,
SOLVEPNP_IPPE_SQUARE)``; of its two solutions the one whose gravity direction agrees with the AHRS → the pose of the
camera in the pad frame through the marker's place on the pad, with a covariance sampled from the corner noise
(`ArucoVision.sampled_cov`: the linear σ_c² (JᵀJ)⁻¹ is far too small for a single marker, docs/daylight_camera.md),
computed when first read.

Corner noise σ_c: `corner_sigma_px`, measured on rendered frames (docs/daylight_camera.md): sub-pixel-refined corners
scatter by 0.17–0.2 px on markers of 80 px and by 0.33–0.37 px on markers of 19–24 px, fitted by 0.15 + 4/side px.

It reads the frame's pixels and the AHRS estimate only (the truth boundary).
"""
from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from landsim.core.camera import CameraModel
from landsim.core.messages import AttitudeEstimate, SensorFrame, VisionFix
from landsim.core.rotations import quat_to_dcm
from landsim.pads.fiducial import FiducialPad
from landsim.vision.pose import PoseSolution, TiltPrior
from landsim.vision.refine import gravity_aided

#: Between full-frame searches while markers are tracked in a region (frames): 1 s at 10 fps.
FULL_FRAME_EVERY = 10
#: A region is searched while a marker was seen within this many frames.
ROI_MAX_GAP = 2
#: The region: the last corners' box widened by this many marker sides, and at least `ROI_MIN_MARGIN_PX` (the image
#: moves by a few px per frame at 10 fps in a descent, and the AHRS rotation carries the region with the attitude).
ROI_MARGIN_SIDES = 0.5
ROI_MIN_MARGIN_PX = 40
#: Corner-noise model σ_c = a + b / side (px), fitted on rendered frames (module docstring).
CORNER_SIGMA_A_PX = 0.15
CORNER_SIGMA_B_PX2 = 4.0
#: OpenCV's default smallest marker perimeter, as a fraction of the frame's larger side; kept in absolute pixels
#: when the detector runs on a region, so a region finds exactly the markers the whole frame would.
MIN_PERIMETER_RATE = 0.03


#: Samples of the IPPE-square covariance (`ArucoVision.sampled_cov`): 64 gave mean NEES 3–10 on rendered markers of
#: 15–160 px where 16 gave up to 60 (the inverse of a sample covariance of K draws in 6 dof is K/(K−7) too large).
COV_SAMPLES = 64
_half = np.random.default_rng(20190).standard_normal((COV_SAMPLES // 2, 4, 2))
#: The fixed draws (antithetic pairs, so the sample mean is zero): the same for every marker and run (deterministic).
_COV_DESIGN = np.concatenate([_half, -_half])
del _half
#: the next corner of each corner (sides of the quadrilateral)
_NEXT = [1, 2, 3, 0]


def corner_sigma_px(side_px: float) -> float:
    """1-σ noise of one refined corner coordinate (px) of a marker whose image side is ``side_px``."""
    return CORNER_SIGMA_A_PX + CORNER_SIGMA_B_PX2 / max(side_px, 1.0)


@dataclass(frozen=True, eq=False)
class MarkerObservation:
    """One detected marker.

    Attributes:
        id: marker id.
        index: the marker's index in the pad file.
        corners_px: detected corners, distorted pixels as in the frame (4, 2), ArUco order.
        side_px: mean side of the detected quadrilateral (px).
        sigma_px: corner noise σ assumed for the pose (px).
        R_pad_cam: camera → pad rotation (3, 3).
        p_pad_cam: camera origin in the pad frame (m), (3,).
        cov: (6, 6) covariance of [δθ, δp] (`core.messages.VisionFix` convention), sampled (`ArucoVision.sampled_cov`)
            when first read.
        p_cam_marker: the marker centre in the camera frame (m), (3,): the ArUco library's tvec.
        p_level_marker: the same vector in the camera frame levelled with the AHRS tilt (x right and y back in the
            horizontal plane at the vehicle's heading, z down), (3,): the ArUco paper's P(x, y, z) as a hovering
            vehicle's downward camera sees it (docs/aruco_landing.md).
        reproj_rms_px: RMS reprojection residual of the chosen solution (px).
        fused: the pose handed to the relative-navigation filter: the IPPE pose above (solver ``"refine_lm"``), or
            the same corners solved with the AHRS tilt prior (``"gravity_aided"``, `vision.refine.gravity_aided`):
            a single marker fixes its tilt poorly from far (several degrees at 15–25 m, hence metres of position
            through the range), and the AHRS knows it to a fraction of a degree.
    """

    id: int
    index: int
    corners_px: np.ndarray
    side_px: float
    sigma_px: float
    R_pad_cam: np.ndarray
    p_pad_cam: np.ndarray
    p_cam_marker: np.ndarray
    reproj_rms_px: float
    fused: PoseSolution | None = None
    p_level_marker: np.ndarray | None = None
    #: computes `cov` when it is first read (the paper's algorithms never read it)
    cov_source: Callable[[], np.ndarray] | None = dataclasses.field(default=None, repr=False)

    @functools.cached_property
    def cov(self) -> np.ndarray:
        """(6, 6) covariance of [δθ, δp] (`core.messages.VisionFix` convention): the sampled covariance of the
        IPPE-square pose (`ArucoVision.sampled_cov`), computed on first use."""
        if self.cov_source is None:
            return np.full((6, 6), np.nan)
        return self.cov_source()

    def fix(self, t_capture: float) -> VisionFix:
        """This marker's pose as a fix for the relative-navigation filter."""
        f = self.fused
        if f is None:
            return VisionFix(t_capture, self.R_pad_cam, self.p_pad_cam, self.cov, None)
        return VisionFix(t_capture, f.R_pad_cam, f.p_pad_cam, f.cov, f.tilt_info)


@dataclass(frozen=True, eq=False)
class ArucoOutput:
    """The ArUco stage's result for one frame.

    Attributes:
        t_capture: mid-exposure time (s).
        index: frame index.
        markers: the pad's markers detected with a pose, in id order.
        roi: the searched region (u0, v0, u1, v1) in pixels, or None for the whole frame.
    """

    t_capture: float
    index: int
    markers: tuple[MarkerObservation, ...]
    roi: tuple[int, int, int, int] | None

    @property
    def ids(self) -> tuple[int, ...]:
        """Detected ids."""
        return tuple(m.id for m in self.markers)

    def by_id(self, marker_id: int) -> MarkerObservation | None:
        """The observation of ``marker_id``, or None."""
        return next((m for m in self.markers if m.id == marker_id), None)


class ArucoVision:
    """Detection and per-marker pose of a fiducial pad, frame by frame.

    Args:
        camera: camera model (intrinsics, distortion, mount).
        pad: the target fiducial pad.
        roi: search a region around the last detections (``False``: always the whole frame).
        solver: the pose the filter gets (`MarkerObservation.fused`): ``"gravity_aided"``, ``"refine_lm"`` (the
            IPPE pose itself), or None when no filter listens (the ArUco paper's algorithms read the markers only).
        tilt_sigma_extra: tilt error the AHRS does not report, added in quadrature to its σ for the prior (rad).
    """

    def __init__(self, camera: CameraModel, pad: FiducialPad, roi: bool = True, solver: str | None = "gravity_aided",
                 tilt_sigma_extra: float = 0.0) -> None:
        self.camera, self.pad, self.use_roi = camera, pad, roi
        self.solver, self.tilt_extra = solver, tilt_sigma_extra
        self._dict = cv2.aruco.getPredefinedDictionary(int(getattr(cv2.aruco, pad.dictionary)))
        self._params = cv2.aruco.DetectorParameters()
        self._params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        self._detector = cv2.aruco.ArucoDetector(self._dict, self._params)
        self._min_perimeter_px = MIN_PERIMETER_RATE * max(camera.width, camera.height)
        #: frame, the last corners' bounding box as world-frame rays (4, 3), the largest marker side (px)
        self._last: tuple[int, np.ndarray, float] | None = None
        self._last_ids: set[int] = set()
        self._last_full = -10**9
        self._K = camera.K
        n = len(pad.markers)
        #: per marker: IPPE-square object points (4, 1, 3), marker → pad rotation, centre and corners in the pad frame
        self._obj = [np.ascontiguousarray(pad.object_points_m(i).reshape(4, 1, 3)) for i in range(n)]
        self._R_pm = [pad.R_pad_marker(i) for i in range(n)]
        self._c_l = [np.asarray(pad.pts_l[i], float) for i in range(n)]
        self._corners = [pad.corners_l(i) for i in range(n)]

    def _region(self, index: int, R_w_c: np.ndarray) -> tuple[int, int, int, int] | None:
        """The region to search: where the last seen corners' directions (kept in the world frame) fall with the
        current attitude, widened; None for the whole frame."""
        if not self.use_roi or self._last is None or index - self._last[0] > ROI_MAX_GAP:
            return None
        if index - self._last_full >= FULL_FRAME_EVERY:
            return None
        _, rays_w, side = self._last
        uvw = (rays_w @ R_w_c) @ self._K.T  # world ray → camera → pinhole pixel
        if np.any(uvw[:, 2] <= 1e-6):
            return None
        uv = uvw[:, :2] / uvw[:, 2:3]
        m = max(ROI_MIN_MARGIN_PX, ROI_MARGIN_SIDES * side)
        W, H = self.camera.width, self.camera.height
        u0, v0 = max(int(uv[:, 0].min() - m), 0), max(int(uv[:, 1].min() - m), 0)
        u1, v1 = min(int(uv[:, 0].max() + m) + 1, W), min(int(uv[:, 1].max() + m) + 1, H)
        if u1 - u0 < 16 or v1 - v0 < 16:
            return None
        if (u1 - u0) * (v1 - v0) > 0.6 * W * H:
            return None  # the region is most of the frame: search it all
        return u0, v0, u1, v1

    def _run(self, image: np.ndarray, roi: tuple[int, int, int, int] | None) -> list[tuple[int, np.ndarray]]:
        if roi is None:
            sub, off = image, np.zeros(2)
            self._params.minMarkerPerimeterRate = MIN_PERIMETER_RATE
        else:
            u0, v0, u1, v1 = roi
            sub, off = image[v0:v1, u0:u1], np.array([u0, v0], float)
            self._params.minMarkerPerimeterRate = min(self._min_perimeter_px / max(sub.shape), 4.0)
        self._detector.setDetectorParameters(self._params)
        corners, ids, _ = self._detector.detectMarkers(sub)
        out = []
        if ids is not None:
            for c, i in zip(corners, ids.ravel()):
                if self.pad.by_id(int(i)) is not None:
                    out.append((int(i), c.reshape(4, 2).astype(float) + off))
        return out

    def detect(self, image: np.ndarray, index: int, R_w_c: np.ndarray | None = None
               ) -> tuple[list[tuple[int, np.ndarray]], tuple[int, int, int, int] | None]:
        """The pad's markers in ``image``: [(id, corners (4, 2) distorted px)], and the region searched (None: the
        whole frame). ``R_w_c`` (camera → world, from the AHRS) carries the region with the vehicle's rotation; a
        region that finds none of the markers last seen is followed by a whole-frame search of the same image."""
        R_w_c = np.eye(3) if R_w_c is None else R_w_c
        roi = self._region(index, R_w_c)
        out = self._run(image, roi)
        if roi is not None and not {i for i, _ in out} & self._last_ids:
            roi = None
            out = self._run(image, None)
        if roi is None:
            self._last_full = index
        if out:
            allc = np.concatenate([c for _, c in out])
            side = max(float(np.mean(np.linalg.norm(c[_NEXT] - c, axis=1))) for _, c in out)
            box = np.array([[allc[:, 0].min(), allc[:, 1].min()], [allc[:, 0].max(), allc[:, 1].min()],
                            [allc[:, 0].max(), allc[:, 1].max()], [allc[:, 0].min(), allc[:, 1].max()]])
            rays_c = np.column_stack([box, np.ones(4)]) @ np.linalg.inv(self._K).T
            self._last = (index, rays_c @ R_w_c.T, side)
            self._last_ids = {i for i, _ in out}
        return out, roi

    def process(self, frame: SensorFrame, att: AttitudeEstimate) -> ArucoOutput:
        """Detect and solve one frame with the AHRS estimate at its capture time (pixels, time and index only)."""
        if not isinstance(frame, SensorFrame) or frame.image is None:
            raise TypeError("ArucoVision.process takes a SensorFrame with an image (the onboard part of a frame)")
        R_w_c = quat_to_dcm(att.q_wb) @ self.camera.R_bc
        found, roi = self.detect(frame.image, frame.index, R_w_c)
        return ArucoOutput(frame.t, frame.index, self.poses(found, att), roi)

    def poses(self, found: list[tuple[int, np.ndarray]], att: AttitudeEstimate) -> tuple[MarkerObservation, ...]:
        """Each detected marker's pose (`solve`), in id order, with its AHRS-levelled position."""
        R_wb = quat_to_dcm(att.q_wb)
        R_w_c = R_wb @ self.camera.R_bc
        g_cam = R_w_c[2]  # world down in the camera frame (the AHRS's gravity direction), (3,)
        prior = None
        if self.solver == "gravity_aided":
            prior = TiltPrior.from_ahrs(R_wb, float(np.hypot(att.tilt_sigma, self.tilt_extra)), self.camera.R_bc)
        # The levelled camera frame: the mount's x (right) and y (back) at the vehicle's heading, horizontal; z down.
        fwd = R_wb[:, 0].copy()
        fwd[2] = 0.0
        fwd /= max(float(np.linalg.norm(fwd)), 1e-9)
        R_lev_w = np.array([[-fwd[1], fwd[0], 0.0], [-fwd[0], -fwd[1], 0.0], [0.0, 0.0, 1.0]])
        R_lev_c = R_lev_w @ R_w_c
        obs = (self.solve(mid, c, g_cam, prior, R_lev_c) for mid, c in sorted(found, key=lambda f: f[0]))
        return tuple(o for o in obs if o is not None)

    def _ippe(self, i: int, und: np.ndarray, g_cam: np.ndarray | None
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float] | None:
        """IPPE-square pose of marker ``i`` from its undistorted corners (4, 2): (R_pad_cam, p_pad_cam, tvec, RMS
        residual px) of the solution whose down axis agrees best with ``g_cam`` (else the lower residual)."""
        obj, R_pm, c_l = self._obj[i], self._R_pm[i], self._c_l[i]
        n, rvecs, tvecs, errs = cv2.solvePnPGeneric(obj, und.reshape(-1, 1, 2), self._K, None,
                                                    flags=cv2.SOLVEPNP_IPPE_SQUARE)
        best = None
        for rv, tv, e in zip(rvecs[:n], tvecs[:n], np.ravel(errs)):
            R_cm = cv2.Rodrigues(rv)[0]
            R_pad_cam = R_pm @ R_cm.T  # camera → marker → pad
            # Agreement with the AHRS: the pad's down axis (the world's) seen in the camera frame.
            score = float(R_pad_cam[2] @ g_cam) if g_cam is not None else -float(e)
            if best is None or score > best[0]:
                t = tv.ravel()
                best = (score, R_pad_cam, c_l - R_pad_cam @ t, t, float(e))
        return None if best is None else best[1:]

    def sampled_cov(self, i: int, und: np.ndarray, sigma: float, g_cam: np.ndarray | None,
                    R_pad_cam: np.ndarray, p_pad_cam: np.ndarray) -> np.ndarray:
        """Covariance (6, 6) of an IPPE-square pose of marker ``i``, sampled: the corners ``und`` perturbed by σ ×
        each of the `COV_SAMPLES` fixed standard-normal draws (antithetic pairs), solved again the same way, and
        the second moment of the solutions about the pose.

        Why not σ² (JᵀJ)⁻¹: seen nearly face-on, a single marker's tilt shows only through perspective, so its
        error is far from Gaussian (the two IPPE solutions, the tilt–position valley bends), and the linear
        covariance's thinnest direction (its bearing, ~10⁻⁸ rad²) is crossed by the curvature of the valley: the
        6-dof NEES measured 5.5 on 160 px markers but 160 on 25 px and 1800 on 15 px ones. The sampled covariance
        follows the estimator itself (docs/daylight_camera.md gives the measurements)."""
        E = np.empty((COV_SAMPLES, 6))
        k = 0
        for z in _COV_DESIGN:
            sol = self._ippe(i, und + sigma * z, g_cam)
            if sol is None:
                continue
            R, p = sol[0], sol[1]
            E[k, :3] = cv2.Rodrigues(R @ R_pad_cam.T)[0].ravel()  # δθ = log(R R̂ᵀ)
            E[k, 3:] = p - p_pad_cam
            k += 1
        if k < 12:
            return np.full((6, 6), np.nan)
        C = E[:k].T @ E[:k] / k  # second moment: the spread about the estimate, its bias included
        return 0.5 * (C + C.T)

    def solve(self, marker_id: int, corners_px: np.ndarray, g_cam: np.ndarray | None = None,
              prior: TiltPrior | None = None, R_lev_c: np.ndarray | None = None) -> MarkerObservation | None:
        """IPPE-square pose of one marker from its distorted corners (4, 2); ``g_cam`` (world down in the camera
        frame, from the AHRS) picks between the two planar solutions, else the lower residual. With ``prior`` the
        corners are also solved with the AHRS tilt (`MarkerObservation.fused`); ``R_lev_c`` (camera → levelled
        frame) gives `MarkerObservation.p_level_marker`. The covariance is sampled when it is first read
        (`sampled_cov`)."""
        i = self.pad.by_id(marker_id)
        if i is None:
            return None
        und = self.camera.undistort_px(corners_px)
        d = und[_NEXT] - und
        side = float(np.mean(np.hypot(d[:, 0], d[:, 1])))
        sigma = corner_sigma_px(side)
        sol = self._ippe(i, und, g_cam)
        if sol is None:
            return None
        R_pad_cam, p_pad_cam, t_cm, rms = sol
        if not np.all(np.isfinite(p_pad_cam)) or p_pad_cam[2] >= 0:  # the camera must be above the pad
            return None
        fused = gravity_aided(und, self._corners[i], self._K, sigma, tilt=prior) if prior is not None else None
        cov = functools.partial(self.sampled_cov, i, und, sigma, g_cam, R_pad_cam, p_pad_cam)
        lev = None if R_lev_c is None else R_lev_c @ t_cm
        return MarkerObservation(marker_id, i, corners_px, side, sigma, R_pad_cam, p_pad_cam, t_cm, rms, fused, lev,
                                 cov_source=cov)
