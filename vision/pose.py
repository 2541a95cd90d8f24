"""Camera pose relative to the LED pad from identified marker projections (LED paper §5, docs/frames.md, docs/metrics.md).

Every solver has the signature ``solver(pts_px, pts_l, K, sigma_px, *, names=None, tilt=None, with_cov=True)``:

- ``pts_px`` (N, 2): undistorted pixel coordinates of the identified markers (px).
- ``pts_l`` (N, 3): the same markers in the pad frame ``l`` (m), all with z = 0 (pad surface).
- ``K`` (3, 3): camera intrinsic matrix (px).
- ``sigma_px``: 1-σ pixel noise of the blob centres (px), used for the covariance.
- ``names``: marker names, one per row (only `modified_four_point` needs them, to pick A, C, E, G).
- ``tilt``: a `TiltPrior` (only `gravity_aided` needs it).
- ``with_cov``: compute the covariance (True) or leave it NaN (a shared read-only array; for the bare solve).

and returns a `PoseSolution` or ``None`` when the solve fails on valid input (e.g. the points are behind the
camera). Malformed input (wrong shapes, too few points, missing names) raises `PoseInputError`.

Pose convention (docs/frames.md): ``R_pad_cam`` turns camera vectors into pad vectors, ``p_pad_cam`` is the camera origin
in the pad frame; a pad point X projects to ``π(K R_pad_camᵀ (X − p_pad_cam))``. Covariances are 6×6 over
``[δθ (rad), δp (m)]`` with ``R_true = exp([δθ]×) R_est`` (perturbation in the pad frame) and ``p_true = p_est + δp``.

Covariance of each solver: the first-order propagation of white pixel noise through *that* solver at its solution,
``C = σ² G Gᵀ`` with ``G = ∂(δθ, δp)/∂(pixels)``. For the least-squares solvers (`refine_lm`, `gravity_aided`)
``G`` is analytic and ``C`` is ``σ² (JᵀJ)⁻¹`` (plus the prior's information); for the closed-form and OpenCV
solvers ``G`` is taken by central differences of the solver itself (batched for the four-point solvers), so a
suboptimal solver reports its own larger covariance, not the Cramér–Rao bound.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Protocol, Sequence

import numpy as np

from landsim.core.camera import projection_jacobian
from landsim.core.frames import R_BC_DOWN
from landsim.core.rotations import so3_log

#: Plane normal of the pad surface in the pad frame (and in the auxiliary frame l'): z down (paper Eq. 2).
_N = np.array([0.0, 0.0, 1.0])
#: The four corner markers the paper's four-point algorithm uses (§5.1): no three are collinear.
FOUR_POINT_NAMES = ("A", "C", "E", "G")
#: Central-difference step on the pixels (px) for numerical covariance propagation: truncation error O(h²) and
#: round-off ~1e-16/h are both far below the 1e-3 relative accuracy a covariance needs.
_FD_STEP_PX = 1e-3




def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (..., 3) arrays (``np.cross`` costs ~50 µs of overhead per call)."""
    return np.stack(
        [a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1], a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
         a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]],
        axis=-1,
    )


def _k_inv(K: np.ndarray) -> np.ndarray:
    """Closed-form inverse of an upper-triangular intrinsic matrix (avoids ``np.linalg.inv``'s overhead)."""
    fx, s, cx, fy, cy = K[0, 0], K[0, 1], K[0, 2], K[1, 1], K[1, 2]
    return np.array(
        [[1.0 / fx, -s / (fx * fy), (s * cy - cx * fy) / (fx * fy)], [0.0, 1.0 / fy, -cy / fy], [0.0, 0.0, 1.0]]
    )


class PoseInputError(ValueError):
    """Malformed input to a pose solver (shapes, too few points, missing marker names or prior)."""


@dataclass(frozen=True)
class PoseSolution:
    """A camera pose relative to the pad.

    Attributes:
        R_pad_cam: (3, 3) rotation camera → pad.
        p_pad_cam: (3,) camera origin in the pad frame (m).
        cov: (6, 6) covariance of ``[δθ (rad), δp (m)]``, ``R_true = exp([δθ]×) R_est`` in the pad frame,
            ``p_true = p_est + δp``. NaN (read-only) when the solver was called with ``with_cov=False``.
        reproj_rms_px: RMS reprojection error over the points the solver was given (px).
        solver: name of the solver (a key of `SOLVERS`).
        tilt_info: (2, 2) information ``C_g⁻¹`` (rad⁻²) of the tilt prior the solve used, over the prior's error
            angles ``(ε_x, ε_y)`` of `TiltPrior` (pad x and y axes); None for a solve without a prior. With it a
            consumer can split ``cov`` into the part due to the pixels and the part due to the prior's error
            (``∂[δθ, δp]/∂ε = −cov[:, :2] C_g⁻¹``, see `gravity_aided`), which is correlated in time with the AHRS.
    """

    R_pad_cam: np.ndarray
    p_pad_cam: np.ndarray
    cov: np.ndarray
    reproj_rms_px: float
    solver: str
    tilt_info: np.ndarray | None = None


@dataclass(frozen=True)
class TiltPrior:
    """AHRS tilt: the direction of gravity (the pad's +z, world down) seen in the camera frame.

    Attributes:
        down_cam: (3,) unit vector of the pad +z axis expressed in the camera frame.
        cov: (2, 2) covariance (rad²) of the horizontal tilt-error angles (ε_x, ε_y) about the pad x and y
            axes, where the measured ``down_cam = R_pad_camᵀ exp(−[ε]×) e_z``; or (3, 3) covariance of
            ``down_cam`` itself (rank 2, tangent to the sphere), converted at the solution.
    """

    down_cam: np.ndarray
    cov: np.ndarray

    @staticmethod
    def from_ahrs(R_w_b: np.ndarray, tilt_sigma_rad: float, R_b_c: np.ndarray = R_BC_DOWN) -> TiltPrior:
        """Prior from an AHRS attitude estimate ``R_w_b`` (body→world) and its 1-σ roll/pitch error (rad).

        The pad frame's z is world down (docs/frames.md), so ``down_cam = R_bcᵀ R_wbᵀ e_z`` does not depend on the pad yaw;
        the AHRS tilt error is isotropic, so its covariance is ``σ² I₂`` in any horizontal basis.
        """
        d = R_b_c.T @ (R_w_b.T @ _N)
        return TiltPrior(down_cam=d / np.linalg.norm(d), cov=tilt_sigma_rad**2 * np.eye(2))


class PoseSolver(Protocol):
    def __call__(
        self,
        pts_px: np.ndarray,
        pts_l: np.ndarray,
        K: np.ndarray,
        sigma_px: float,
        *,
        names: Sequence[str] | None = None,
        tilt: TiltPrior | None = None,
        with_cov: bool = True,
    ) -> PoseSolution | None: ...


# ----------------------------------------------------------------------------------------------------------------
# Pose errors and bounds
# ----------------------------------------------------------------------------------------------------------------


def pose_error(R_true: np.ndarray, p_true: np.ndarray, R_est: np.ndarray, p_est: np.ndarray) -> np.ndarray:
    """Error (6,) in the covariance convention: ``δθ = log(R_true R_estᵀ)`` (rad), ``δp = p_true − p_est`` (m)."""
    return np.concatenate([so3_log(R_true @ R_est.T), p_true - p_est])


def nees(sol: PoseSolution, R_true: np.ndarray, p_true: np.ndarray) -> float:
    """Normalised estimation error squared ``eᵀ C⁻¹ e`` against the truth (χ² with 6 dof when consistent)."""
    e = pose_error(R_true, p_true, sol.R_pad_cam, sol.p_pad_cam)
    return float(e @ np.linalg.solve(sol.cov, e))


def crlb(R_pad_cam: np.ndarray, p_pad_cam: np.ndarray, pts_l: np.ndarray, K: np.ndarray, sigma_px: float) -> np.ndarray:
    """Cramér–Rao bound (6, 6) on ``[δθ, δp]`` of a pose seen through markers ``pts_l`` (docs/metrics.md).

    ``σ² (JᵀJ)⁻¹`` with J the Jacobian of all given marker projections at the pose. Raises `PoseInputError` if the
    pose is unobservable from these points (J rank-deficient, e.g. fewer than 3 points).
    """
    pts_l = np.asarray(pts_l, dtype=float)
    if pts_l.ndim != 2 or pts_l.shape[1] != 3 or len(pts_l) < 3:
        raise PoseInputError(f"crlb needs pts_l of shape (N≥3, 3); got {pts_l.shape}")
    _, J = projection_jacobian(R_pad_cam, p_pad_cam, pts_l, K)
    info = J.T @ J  # Fisher information / σ²
    if np.linalg.cond(info) > 1e14:
        raise PoseInputError("crlb: the pose is not observable from these points (JᵀJ is singular)")
    return sigma_px**2 * np.linalg.inv(info)  # CRLB = σ² (JᵀJ)⁻¹


def _rms(R: np.ndarray, p: np.ndarray, pts_px: np.ndarray, pts_l: np.ndarray, K: np.ndarray) -> float:
    """RMS reprojection error (px) over the points."""
    return _rms_lists(R.tolist(), p.tolist(), pts_px.tolist(), pts_l.tolist(), K.tolist())


def _rms_lists(
    R: Sequence[Sequence[float]],
    p: Sequence[float],
    uv: Sequence[Sequence[float]],
    xyz: Sequence[Sequence[float]],
    Kl: Sequence[Sequence[float]],
) -> float:
    """`_rms` on nested lists (R 3×3, p 3, uv N×2 px, xyz N×3 m, K 3×3): a scalar loop, because for ≤ 10 points
    numpy's per-call overhead (~2 µs a call on this machine) costs more than the arithmetic."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R
    px, py, pz = p
    (fx, sk, cx), (_, fy, cy), _ = Kl
    ss = 0.0
    for (u, v), (x, y, z) in zip(uv, xyz):
        dx, dy, dz = x - px, y - py, z - pz
        # x_c = R_pad_camᵀ (X − p): column k of R dotted with the pad-frame offset
        iz = 1.0 / (r02 * dx + r12 * dy + r22 * dz)
        xn, yn = (r00 * dx + r10 * dy + r20 * dz) * iz, (r01 * dx + r11 * dy + r21 * dz) * iz
        eu, ev = fx * xn + sk * yn + cx - u, fy * yn + cy - v  # Eq. 8: p̄ = K x_c / z_c
        ss += eu * eu + ev * ev
    return math.sqrt(ss / len(uv))


def _read_only(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


#: The covariance of every ``with_cov=False`` solution: one shared read-only NaN array, because a fresh one per
#: solve costs ~3 µs here (as much as a tenth of the four-point solve) and `PoseSolution` is immutable anyway.
_NAN_COV = _read_only(np.full((6, 6), np.nan))


def _nan_cov() -> np.ndarray:
    return _NAN_COV


def _check_shapes(
    pts_px: np.ndarray, pts_l: np.ndarray, K: np.ndarray, n_min: int, who: str
) -> tuple[np.ndarray, np.ndarray]:
    """Validate the shapes of solver input (cheap attribute checks) and return the arrays as float arrays."""
    if type(pts_px) is not np.ndarray or pts_px.dtype != np.float64:  # np.asarray's call costs more than the test
        pts_px = np.asarray(pts_px, dtype=float)
    if type(pts_l) is not np.ndarray or pts_l.dtype != np.float64:
        pts_l = np.asarray(pts_l, dtype=float)
    n = len(pts_px)
    if pts_px.shape == (n, 2) and pts_l.shape == (n, 3) and n >= n_min and K.shape == (3, 3):
        return pts_px, pts_l  # the good path: one comparison per condition below
    if pts_px.ndim != 2 or pts_px.shape[1] != 2:
        raise PoseInputError(f"{who}: pts_px must have shape (N, 2) (undistorted pixels); got {pts_px.shape}")
    if pts_l.shape != (len(pts_px), 3):
        raise PoseInputError(
            f"{who}: pts_l must have shape (N, 3) with one pad-frame point per pixel row; got {pts_l.shape} "
            f"for {len(pts_px)} pixels"
        )
    if len(pts_px) < n_min:
        raise PoseInputError(f"{who}: needs at least {n_min} markers, got {len(pts_px)}")
    if K.shape != (3, 3):
        raise PoseInputError(f"{who}: K must be a 3×3 intrinsic matrix; got shape {K.shape}")
    return pts_px, pts_l


def _check_values(uv: Sequence[Sequence[float]], xyz: Sequence[Sequence[float]], who: str) -> None:
    """Validate the values of solver input given as nested lists (pixels N×2, pad points N×3); raises
    `PoseInputError`, returns None when they are fine."""
    off = [q[2] for q in xyz if not -1e-9 <= q[2] <= 1e-9]  # the comparison also catches NaN
    if off:
        raise PoseInputError(
            f"{who}: pad markers must lie on the pad surface (z = 0 in the pad frame); got z = {off} m "
            "(fix the pad-frame marker positions)"
        )
    if not all(math.isfinite(u) and math.isfinite(v) for u, v in uv):
        raise PoseInputError(f"{who}: non-finite pixel coordinates in the input")


def _check(pts_px: np.ndarray, pts_l: np.ndarray, K: np.ndarray, n_min: int, who: str) -> tuple[np.ndarray, np.ndarray]:
    """Validate solver input (shapes, then values); returns the arrays as float arrays."""
    pts_px, pts_l = _check_shapes(pts_px, pts_l, K, n_min, who)
    _check_values(pts_px.tolist(), pts_l.tolist(), who)
    return pts_px, pts_l


def _fd_cov(
    solve: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray] | None],
    R0: np.ndarray,
    p0: np.ndarray,
    pts_px: np.ndarray,
    sigma_px: float,
) -> np.ndarray:
    """``σ² G Gᵀ`` with G = ∂(δθ, δp)/∂pixels of a scalar solver by central differences (2·2N solves)."""
    n = pts_px.size
    G = np.empty((6, n))
    flat = pts_px.ravel()
    for k in range(n):
        out = []
        for h in (_FD_STEP_PX, -_FD_STEP_PX):
            q = flat.copy()
            q[k] += h
            res = solve(q.reshape(pts_px.shape))
            if res is None:
                return _nan_cov()
            out.append(pose_error(res[0], res[1], R0, p0))
        G[:, k] = (out[0] - out[1]) / (2 * _FD_STEP_PX)
    return sigma_px**2 * (G @ G.T)  # C = σ² G Gᵀ
