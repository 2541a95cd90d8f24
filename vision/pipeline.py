"""The onboard vision stage: one camera frame in, the target pad's identification and camera pose out.

frame → (raster: blob detection) → undistortion → pad tracking and identification (the tracker keeps a pad with up
to two finder markers missed or out of the frame) → pose solve on the target's visible markers; once identified, a
view with fewer finders (the pad overflowing the frame near the ground) is tracked marker by marker from the last
pose. It reads the frame's pixels and the AHRS estimate only; the frame's truth record is never touched.

Pixel noise per marker. A rendered frame's blobs differ: a faint 40 m spot has a centroid σ near 0.025 px, a
saturated disc at 3 m near 0.01 px (`landsim.vision.blobs`). The pose is therefore the weighted maximum-likelihood
solution ``min Σ |zᵢ − π(x)|² / σᵢ²`` (+ the tilt prior), the solver's result refined by Gauss–Newton with each
blob's own σ, and its covariance is ``(Jᵀ W J + J_gᵀ C_g⁻¹ J_g)⁻¹`` with ``W = diag(1/σᵢ²)``. A blob cut by the image
border is biased by up to its radius, which no σ describes: it has σ = ∞, so the pose leaves it out. A solution
whose weighted cost is far beyond its χ² distribution (``POSE_COST_P``) does not fit the quadratic model the
covariance assumes (a wrong association, a blob merged with another): it is refused rather than fused with a
covariance that would be wrong.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.stats import chi2

from landsim.core.camera import CameraModel, projection_jacobian
from landsim.core.messages import AttitudeEstimate, SensorFrame
from landsim.core.rotations import quat_to_dcm, so3_exp
from landsim.pads.pad import PadModel
from landsim.vision.blobs import detect_blobs
from landsim.vision.marker_health import MarkerHealth
from landsim.vision.pose import PoseSolution, TiltPrior, _rms
from landsim.vision.refine import _GA_DECREMENT_TOL, _gauss_newton, gravity_aided_cost, refine_lm
from landsim.vision.tracker import PadTracker, TrackerOutput

PoseSolverName = Literal["refine_lm", "gravity_aided"]

#: Partial-view tracking: largest frame gap since the last pose, association gate (px), fewest markers (with the
#: gravity-aided solver: three, so that the residual can expose a wrong association), and the largest reprojection
#: RMS accepted (in pixel σ).
TRACK_MAX_GAP_FRAMES = 3
TRACK_GATE_PX = 40.0
TRACK_MIN_MARKERS = 3
#: A partial-view pose is refused when its information along its least-known direction changes by more than this
#: fraction within one σ of the solution (`information_change`): its covariance, the local curvature of the cost,
#: then does not describe its error at the scale of that σ. Three or four markers near a line (D, B, F, Z) with
#: blobs of σ 0.005-0.015 px leave the rotation about that line to the tilt prior and to second-order perspective,
#: a near-cancellation of large terms: measured on led-landing-night at 2-3 m the change is 3-190, and the errors
#: were 2-6 of their pixel-only σ against the linear prediction (a Monte Carlo of such a view: mean 6-dof NEES
#: 16); five or more markers, or the geometric camera's 0.5 px, give 0.005-0.02 and the prediction exactly. The
#: frame's pixels then go to the filter's marker bearings, which linearise about its own state.
TRACK_INFO_CHANGE_MAX = 0.25
#: Partial views are tracked only below this camera height, in units of the pad's fit height h_fit (the lowest height
#: at which the whole pad fits the frame, `landsim.core.camera.fit_height_m`; 4 m for the default 6 m pad and camera,
#: so 6 m): above it the whole pad is in view, and a frame without a full detection is better skipped than solved
#: from a guess. The margin over h_fit covers the pad off the image centre and the vehicle's tilt.
TRACK_BELOW_FIT = 1.5
#: A pose is refused when its weighted cost Σ rᵢ²/σᵢ² (+ prior) exceeds the χ² quantile of this upper-tail
#: probability for its degrees of freedom (2N − 6, + 2 with the tilt prior): one good fix in 10⁴ is lost.
POSE_COST_P = 1e-4
#: Levenberg–Marquardt iterations at most of the per-blob-σ refinement from `refine_lm`'s (equal-weight) solution
#: (`weighted_pose`; the gravity-aided solve takes each point's σ itself): a full view reaches the weighted minimum in
#: two or three, a partial view's curved valley may take more.
REWEIGHT_STEPS = 20



@dataclass(frozen=True)
class VisionOutput:
    """The vision stage's result for one frame.

    Attributes:
        t_capture: mid-exposure time of the frame (s): the time the pose refers to.
        index: frame index.
        points_px: undistorted blob centres (N, 2) px, blobs cut by the image border left out (biased).
        sigma_px: the largest 1-σ noise of a coordinate of ``points_px`` in this frame (px): the one σ the marker
            bearings take.
        points_sigma_px: each point's own 1-σ noise per coordinate (N,) (px), the blob detector's on rendered frames.
        cost: the pose's weighted cost Σ rᵢ²/σᵢ² (+ the tilt prior's term), NaN without a pose.
        intrinsics_jac: (6, 3) sensitivity of the pose to an error of the intrinsics it was solved with
            (`intrinsics_sensitivity`), None without a pose.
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
    points_sigma_px: np.ndarray | None = None
    cost: float = float("nan")
    intrinsics_jac: np.ndarray | None = None


class VisionPipeline:
    """Detection, identification and pose of the target pad, frame by frame.

    Args:
        camera: the camera model (intrinsics, distortion, mount).
        target: the target pad's model.
        sigma_px: blob-centre noise σ (px) of the detection tolerances, and of the pose with point frames; rendered
            frames give the pose each blob's own σ.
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
        self._sig = np.zeros(0)  # this frame's per-point σ (px), ∞ for a clipped blob
        self._cost = float("nan")
        self._sens: np.ndarray | None = None  # the last pose's intrinsics sensitivity (6, 3)

    def process(self, frame: SensorFrame, att: AttitudeEstimate) -> VisionOutput:
        """Run the stage on one frame with the AHRS estimate at its capture time. It reads the pixels, the time and
        the index only; the loop hands it the camera frame's onboard part, which carries no truth."""
        if not isinstance(frame, SensorFrame):  # the truth boundary: a frame with its truth attached is refused
            raise TypeError(f"VisionPipeline.process takes a SensorFrame (the onboard part of a frame), not {type(frame).__name__}")
        if frame.image is not None:
            blobs = detect_blobs(frame.image)
            pts = blobs.centroids
            sig = np.where(blobs.clipped, np.inf, blobs.sigma_px)
        else:
            pts = frame.points_px if frame.points_px is not None else np.zeros((0, 2))
            sig = np.full(len(pts), self.sigma_floor)
        self._sig, self._cost = sig, float("nan")
        ok = np.isfinite(sig)
        self.sigma = float(np.max(sig[ok])) if ok.any() else self.sigma_floor
        pts = self.camera.undistort_px(pts) if len(pts) and self.camera.has_distortion else np.asarray(pts, float).reshape(-1, 2)
        R_w_c = quat_to_dcm(att.q_wb) @ self.camera.R_bc
        tr = self.tracker.update(pts, frame.index, R_w_c @ self.camera.K_inv)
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
        return VisionOutput(frame.t, frame.index, pts[ok], self.sigma, tr, pose, names, sig[ok],
                            self._cost if pose is not None else float("nan"), self._sens if pose is not None else None)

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
        ok = [m for m in ok if np.isfinite(self._sig[near_blob[m]])]  # a clipped blob is biased: left out
        if not self._enough(ok):
            return None, ()
        blob = [near_blob[m] for m in ok]
        sol = self._pose(pts[blob], pad.pts_l[ok], att, self._sig[blob])
        if sol is None or information_change(sol, pad.pts_l[ok], K, self._sig[blob]) > TRACK_INFO_CHANGE_MAX:
            return None, ()
        return sol, tuple(pad.names[m] for m in ok)

    def _solve(self, tr: TrackerOutput, att: AttitudeEstimate) -> tuple[PoseSolution | None, tuple[str, ...]]:
        det = tr.target
        pad = self.target
        idx = [i for i in pad.finders if det.finder_idx[i] >= 0]  # the finders found (up to two may be missing)
        src = [int(det.finder_idx[i]) for i in idx]  # their points
        state = next(s for s in tr.tracks if s.det is det)
        obs = state.status.observation
        for a, m in enumerate(pad.active):
            if obs.status[a] == 1:  # a lit active marker, found on its line: one more point for the pose
                idx.append(m)
                src.append(int(obs.point_idx[a]))
        keep = [k for k, j in enumerate(src) if np.isfinite(self._sig[j])]  # a clipped blob is biased: left out
        idx, src = [idx[k] for k in keep], [src[k] for k in keep]
        if not self._enough(idx):
            return None, ()
        sol = self._pose(det.points_px[src], pad.pts_l[idx], att, self._sig[src])
        return sol, (tuple(pad.names[i] for i in idx) if sol is not None else ())

    def _enough(self, idx: list[int]) -> bool:
        """Whether the markers ``idx`` fix a pose: with the AHRS tilt three over-determine yaw and position; without
        it the pose needs four, no three on a line."""
        if self.solver == "gravity_aided":
            return len(idx) >= TRACK_MIN_MARKERS
        return len(idx) > 4 or (len(idx) == 4 and not _three_collinear(self.target.pts_l[idx, :2]))

    def _pose(self, pts_px: np.ndarray, pts_l: np.ndarray, att: AttitudeEstimate,
              sig: np.ndarray | None = None) -> PoseSolution | None:
        """The configured solver on named marker pixels (N, 2) and their pad-frame positions (N, 3) with each point's
        σ ``sig`` (N,) px (the gravity-aided solve takes them itself; `refine_lm`'s equal-weight solution is refined
        with them by `weighted_pose`), and the χ² check of its cost; None when the solve fails or the cost refuses
        it."""
        K = self.camera.K
        sig = np.full(len(pts_px), self.sigma) if sig is None else np.asarray(sig, float)
        one_sigma = bool((sig == sig[0]).all())
        # The equal-weight solve's σ, √(Σσᵢ²/N) (its covariance is replaced below), as np.mean sums and divides
        s_eq = math.sqrt(float((sig * sig).sum()) / len(sig))
        prior = None
        if self.solver == "gravity_aided":
            sigma_t = float(np.hypot(att.tilt_sigma, self.tilt_extra))
            prior = TiltPrior.from_ahrs(quat_to_dcm(att.q_wb), sigma_t, self.camera.R_bc)
            # Its descent takes each point's σ and ends at the weighted minimum itself: its covariance
            # (Jᵀ W J + J_gᵀ C_g⁻¹ J_g)⁻¹ and cost there are the pose's, with no refinement to follow.
            try:
                out = gravity_aided_cost(pts_px, pts_l, K, s_eq if one_sigma else sig, tilt=prior)
            except np.linalg.LinAlgError:  # singular information
                return None
            if out is not None and _behind_camera(out[0], pts_l):
                return None  # the closed-form start, when no step was taken
        elif len(pts_px) < 4:
            return None
        else:
            sol = refine_lm(pts_px, pts_l, K, s_eq, with_cov=False)
            # With one σ for every point it is at the weighted minimum already: only its covariance and cost are
            # taken (no further steps).
            out = None if sol is None else weighted_pose(sol, pts_px, pts_l, K, sig, None,
                                                         0 if one_sigma else REWEIGHT_STEPS)
        if out is None:
            return None
        sol, cost = out
        dof = 2 * len(pts_px) - 6 + (2 if prior is not None else 0)
        self._cost = cost
        if dof > 0 and cost > _cost_gate(dof):
            return None
        self._sens = intrinsics_sensitivity(sol, pts_l, K, sig)
        return sol


def intrinsics_sensitivity(sol: PoseSolution, pts_l: np.ndarray, K: np.ndarray, sig: np.ndarray) -> np.ndarray:
    """How the weighted solution moves with an error of the intrinsics it was solved with: S_K (6, 3) over
    [δf/f (fx and fy together), δc_x px, δc_y px] (the solver's K minus the true one), in the solution's perturbation
    [dθ, dp] (R = exp([dθ]×) R_true, p = p_true + dp).

    The solver minimises Σ wᵢ |zᵢ − π(K̂, x)|² (+ the tilt prior, which does not involve K) with π(K̂, x) ≈ π(K, x) +
    J_K δk, J_K = [[u − c_x, 1, 0], [v − c_y, 0, 1]] per point, so its solution moves by
    dx = −(Jᵀ W J + J_gᵀ C_g⁻¹ J_g)⁻¹ Jᵀ W J_K δk = −C Jᵀ W J_K δk, with C the solution's covariance ``sol.cov``.
    """
    uv, J = projection_jacobian(sol.R_pad_cam, sol.p_pad_cam, pts_l, K)
    n = len(pts_l)
    JK = np.zeros((2 * n, 3))
    JK[0::2, 0], JK[1::2, 0] = uv[:, 0] - K[0, 2], uv[:, 1] - K[1, 2]  # ∂u/∂(δf/f) = f x/z = u − c_x
    JK[0::2, 1] = JK[1::2, 2] = 1.0  # ∂u/∂c_x, ∂v/∂c_y
    w = np.repeat(1.0 / np.asarray(sig, float) ** 2, 2)  # W = diag(1/σᵢ²)
    return -np.asarray(sol.cov) @ ((J.T * w) @ JK)  # S_K = −C Jᵀ W J_K


def information_change(sol: PoseSolution, pts_l: np.ndarray, K: np.ndarray, sig: np.ndarray) -> float:
    """How far the pose's covariance is from describing its error: the relative change of the information along
    the pose's least-known direction v (the largest eigenvector of C = ``sol.cov``, σ_v² its eigenvalue) when the
    pose moves by ±σ_v along it, max |vᵀ I(x ± σ_v v) v · σ_v² − 1|, with I = Jᵀ W J + J_gᵀ C_g⁻¹ J_g the information
    at a pose (W = diag(1/σᵢ²), ``sig`` (N,) px; the tilt prior's ``sol.tilt_info`` if any). 0 for a cost that is
    quadratic over the σ scale; of order 1 or more when the information is a near-cancellation that the pose's own
    error changes (a line of markers)."""
    C = np.asarray(sol.cov)
    lam, V = np.linalg.eigh(C)
    v, s = V[:, -1], math.sqrt(lam[-1])
    w = np.repeat(1.0 / np.asarray(sig, float) ** 2, 2)
    prior = 0.0 if sol.tilt_info is None else float(v[0:2] @ np.asarray(sol.tilt_info) @ v[0:2])  # vᵀ J_gᵀ C_g⁻¹ J_g v
    change = 0.0
    for dx in (s * v, -s * v):
        R, p = so3_exp(dx[0:3]) @ sol.R_pad_cam, sol.p_pad_cam + dx[3:6]  # R = exp([δθ]×) R₀, p = p₀ + δp
        if (((pts_l - p) @ R)[:, 2] <= 0).any():
            return math.inf
        _, J = projection_jacobian(R, p, pts_l, K)
        Jv = J @ v
        change = max(change, abs((float(Jv @ (w * Jv)) + prior) * lam[-1] - 1.0))  # vᵀ I v σ_v² − 1
    return change


@functools.lru_cache(maxsize=None)
def _cost_gate(dof: int) -> float:
    """The χ² quantile a pose's weighted cost must not exceed (POSE_COST_P upper tail, ``dof`` degrees)."""
    return float(chi2.isf(POSE_COST_P, dof))


def _behind_camera(sol: PoseSolution, pts_l: np.ndarray) -> bool:
    """Whether a pad point (N, 3) lies on or behind the image plane of the pose ``sol``: no solution a pose can be."""
    return bool(((pts_l - sol.p_pad_cam) @ sol.R_pad_cam)[:, 2].min() <= 0)


def weighted_pose(sol: PoseSolution, pts_px: np.ndarray, pts_l: np.ndarray, K: np.ndarray, sig: np.ndarray,
                  prior: tuple[np.ndarray, np.ndarray] | None = None,
                  steps: int = REWEIGHT_STEPS) -> tuple[PoseSolution, float] | None:
    """Refine a pose to the weighted least-squares minimum ``Σ |zᵢ − π(x)|²/σᵢ² + r_gᵀ C_g⁻¹ r_g`` by
    Levenberg–Marquardt from ``sol`` (the solvers' own, `landsim.vision.refine._gauss_newton`, with each point's
    weight: ``R = exp([δθ]×) R₀``, ``p = p₀ + δp``; the prior ``(down_cam (3,), C_g⁻¹ (2, 2))`` has the residual
    ``r_g = (m_y, −m_x)``, ``m = R down_cam``), to its Gauss–Newton decrement tolerance.

    Why not plain Gauss–Newton steps: with three or four markers on a line (a partial view near the ground) the
    pixels hardly see the rotation about that line, and the cost is a long curved valley that only the tilt prior
    closes. A full Gauss–Newton step overshoots across it, and stopping at the first step that does not lower the cost
    left the pose several of its pixel-only σ from the minimum (0.5–6 mm at 2–3 m, against σ 2–3 mm, in
    led-landing-night): the covariance below describes the minimum, so the filter, which separates the pixels' part
    from the prior's, took that miss for information.

    Args: the pose, pixels (N, 2), pad points (N, 3), intrinsics (3, 3), per-point σ (N,) px, the tilt prior, and
    the most iterations (0: only the covariance and cost at ``sol``).
    Returns the refined `PoseSolution` with covariance ``(Jᵀ W J + J_gᵀ C_g⁻¹ J_g)⁻¹`` and its weighted cost, or
    None when the information is singular.
    """
    if _behind_camera(sol, pts_l):
        return None
    R, p = sol.R_pad_cam, sol.p_pad_cam
    R, p, info, cost = _gauss_newton(R, p, pts_px, pts_l, K, np.asarray(sig, float), prior=prior, max_iter=steps,
                                     decrement_tol=_GA_DECREMENT_TOL)
    try:
        cov = np.linalg.inv(info)  # C = (Jᵀ W J + J_gᵀ C_g⁻¹ J_g)⁻¹
    except np.linalg.LinAlgError:
        return None
    tilt_info = None if prior is None else prior[1].copy()
    return PoseSolution(R, p, cov, _rms(R, p, pts_px, pts_l, K), sol.solver, tilt_info), cost


def _three_collinear(xy: np.ndarray, tol_m2: float = 1e-3) -> bool:
    """Whether three of four planar points (m) are collinear: four such points do not fix a planar pose."""
    for i, j, k in ((0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)):
        a, b = xy[j] - xy[i], xy[k] - xy[i]
        if abs(a[0] * b[1] - a[1] * b[0]) < tol_m2:
            return True
    return False
