"""Camera pose relative to the LED pad from identified marker projections (LED paper §5, SPEC §1, §5).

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

Pose convention (SPEC §1): ``R_pad_cam`` turns camera vectors into pad vectors, ``p_pad_cam`` is the camera origin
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

import cv2
import numpy as np

from landsim.core.camera import projection_jacobian
from landsim.core.frames import R_BC_DOWN
from landsim.core.rotations import SKEW_MAP, so3_exp, so3_log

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

        The pad frame's z is world down (SPEC §1), so ``down_cam = R_bcᵀ R_wbᵀ e_z`` does not depend on the pad yaw;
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
    """Cramér–Rao bound (6, 6) on ``[δθ, δp]`` of a pose seen through markers ``pts_l`` (SPEC §5).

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


# ----------------------------------------------------------------------------------------------------------------
# The modified four-point algorithm (LED paper §5), batched over frames
# ----------------------------------------------------------------------------------------------------------------


def _four_point_core(pts_px: np.ndarray, pts_l: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The paper's §5 algorithm on a batch of frames of the same markers.

    Args:
        pts_px: (B, N, 2) pixels, N ≥ 4, no three pad points collinear.
        pts_l: (N, 3) pad-frame points (z = 0).
        K: (3, 3).

    Returns:
        R_pad_cam (B, 3, 3), p_pad_cam (B, 3), ok (B,) bool (positive depth of every point).
    """
    B, N, _ = pts_px.shape
    # Eq. 17: normalised homogeneous image coordinates r̄ᵐ = K⁻¹ p̄
    Kinv = _k_inv(K)
    m = pts_px @ Kinv[:2, :2].T + Kinv[:2, 2]  # (B,N,2), K⁻¹ is upper triangular so its last row is [0 0 1]
    m = np.concatenate([m, np.ones((B, N, 1))], axis=2)  # (B,N,3)
    # Eq. 3: markers in the auxiliary frame l' (1 m above the pad): r^l' = [x, y, 1]
    r = pts_l.copy()
    r[:, 2] = 1.0
    # Eq. 21: a_i = r_iᵀ ⊗ [m_i]× (3×9), acting on H̄ˢ (columns of H̄ stacked)
    S = np.zeros((B, N, 3, 3))
    S[..., 0, 1], S[..., 0, 2] = -m[..., 2], m[..., 1]
    S[..., 1, 0], S[..., 1, 2] = m[..., 2], -m[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -m[..., 1], m[..., 0]
    A = (r[None, :, None, :, None] * S[:, :, :, None, :]).reshape(B, 3 * N, 9)  # Kronecker product per point
    # Eq. 22–23: H̄_L = ninth right singular vector of A, unstacked column-wise
    _, _, Vt = np.linalg.svd(A, full_matrices=False)
    HL = Vt[:, 8, :].reshape(B, 3, 3).transpose(0, 2, 1)
    # Eq. 28–30: |λ| = second singular value of H̄_L (= √ of the 2nd eigenvalue of H̄_Lᵀ H̄_L); v₂ its right vector
    _, sv, Vh = np.linalg.svd(HL)
    H = HL / sv[:, 1, None, None]
    v2 = Vh[:, 1, :]
    # Eq. 32: sign by positive depth, r̄ᵐᵀ H̄ r' > 0 for the points
    depth = np.einsum("bni,bij,nj->bn", m, H, r)
    sign = np.where(depth.sum(axis=1) >= 0.0, 1.0, -1.0)
    H = H * sign[:, None, None]
    ok = np.all(depth * sign[:, None] > 0.0, axis=1)
    # Eq. 33: b₁ = n × v₂ × n (the part of v₂ in the pad plane), b₂ = n × v₂; both unit length
    b1 = v2 - np.outer(v2 @ _N, _N)
    b1 /= np.linalg.norm(b1, axis=1, keepdims=True)
    b2 = _cross(np.broadcast_to(_N, b1.shape), b1)
    # Eq. 35: H̄b₁ = R_cl' b₁, H̄b₂ = R_cl' b₂; with noisy pixels they are only nearly orthonormal, and Eq. 39
    # needs a rotation, so take the nearest orthonormal pair C (CᵀC)^(−1/2) (the same formula as `_four_point_lists`).
    c1 = np.einsum("bij,bj->bi", H, b1)
    c2 = np.einsum("bij,bj->bi", H, b2)
    a_, b_, d_ = (c1 * c1).sum(1), (c1 * c2).sum(1), (c2 * c2).sum(1)
    s_ = np.sqrt(a_ * d_ - b_ * b_)
    t_ = np.sqrt(a_ + d_ + 2.0 * s_)
    p_, q_, r_ = (a_ + s_) / t_, b_ / t_, (d_ + s_) / t_
    det_ = p_ * r_ - q_ * q_
    c1, c2 = (
        (c1 * r_[:, None] - c2 * q_[:, None]) / det_[:, None],
        (c2 * p_[:, None] - c1 * q_[:, None]) / det_[:, None],
    )
    # Eq. 36–38a: R_cl' U = W with U = [b₁ b₂ n], W = [H̄b₁, H̄b₂, H̄b₁ × H̄b₂]; U is orthonormal so U⁻¹ = Uᵀ
    W = np.stack([c1, c2, _cross(c1, c2)], axis=2)
    U = np.stack([b1, b2, np.broadcast_to(_N, b1.shape)], axis=2)
    R_cl = W @ U.transpose(0, 2, 1)
    # Eq. 38b: r^c_ol' = (H̄ − R_cl') n
    t = np.einsum("bij,j->bi", H - R_cl, _N)
    # Eq. 39: R_lc = R_cl'ᵀ, camera in l' = −R_lc r^c_ol'; l' origin is 1 m above the pad (z = −1 in l)
    R_lc = R_cl.transpose(0, 2, 1)
    p_lp = -np.einsum("bij,bj->bi", R_lc, t)
    p_l = p_lp - _N
    return R_lc, p_l, ok


def _dlt(pts_px: np.ndarray, pts_l: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Paper Eq. 17–23 for one frame: normalised image points m (N, 3), l' points r (N, 3), H̄_L (3, 3) up to scale."""
    n = len(pts_px)
    # Eq. 17: r̄ᵐ = K⁻¹ p̄ (OpenCV's undistortPoints without distortion is exactly K⁻¹)
    m = cv2.convertPointsToHomogeneous(cv2.undistortPoints(pts_px.reshape(n, 1, 2), K, None)).reshape(n, 3)
    r = pts_l.copy()
    r[:, 2] = 1.0  # Eq. 3
    S = (m @ SKEW_MAP).reshape(n, 3, 3)  # [m_i]×
    A = (S[:, :, None, :] * r[:, None, :, None]).reshape(3 * n, 9)  # Eq. 21–22: a_i = r_iᵀ ⊗ [m_i]×
    _, _, vt = cv2.SVDecomp(A)
    return m, r, vt[8].reshape(3, 3).T  # Eq. 23: ninth right singular vector, unstacked column-wise


def _four_point_scalar(
    uv: Sequence[Sequence[float]], xyz: Sequence[Sequence[float]], Kl: Sequence[Sequence[float]], who: str
) -> tuple[np.ndarray, np.ndarray, float] | None:
    """`_four_point_core` for one frame, step for step, on nested lists: pixels ``uv`` (N×2), pad points ``xyz``
    (N×3, z = 0), ``Kl`` = K as a 3×3 list.

    Why lists: on this machine numpy costs ~2 µs per call on small arrays and its LAPACK wrappers 20–40 µs, as much
    as IPPE's whole solve. So the only array work left is the two SVDs (OpenCV's, the fastest here: ~14 µs for
    the 8×9 DLT matrix against 40 µs for np.linalg.svd, ~4 µs for the 3×3) and one array build each way; the rest
    is plain float arithmetic. (A closed-form 3×3 eigen-solve was tried: through the characteristic polynomial
    σ₂ loses half its digits when σ₂ ≈ σ₃, i.e. with the camera over the pad centre, and it saved nothing.)

    Returns (R_pad_cam (3, 3), p_pad_cam (3,), reprojection RMS over the given points (px)), or None when the
    positive-depth test fails. Raises `PoseInputError` (naming ``who``) for a marker off the pad plane or a
    non-finite pixel. The value checks cost nothing on the good path: z is compared in the loop that reads it, and
    a NaN or infinite pixel propagates into the RMS (or fails the depth test), which is when `_check_values` runs.
    """
    (fx, sk, cx), (_, fy, cy), _ = Kl
    ms = []
    a: list[float] = []
    four = len(uv) == 4
    for (u, v), (x, y, z) in zip(uv, xyz):
        if not -1e-9 <= z <= 1e-9:
            _check_values(uv, xyz, who)  # raises: the algorithm takes every marker on the plane z = 0 (Eq. 3)
        # Eq. 17: r̄ᵐ = K⁻¹ p̄ = (m_x, m_y, 1) for an upper-triangular K
        my = (v - cy) / fy
        mx = (u - cx - sk * my) / fx
        ms.append((mx, my, x, y))
        # Eq. 21: a_i = r'ᵀ ⊗ [r̄ᵐ]× with r' = (x, y, 1) (Eq. 3), i.e. the 3×9 block [x S, y S, S] where
        # S = [r̄ᵐ]× has rows (0, −1, m_y), (1, 0, −m_x), (−m_y, m_x, 0); written out row by row.
        # With exactly four markers only a_i's first two rows go in: the third is −(m_x row₁ + m_y row₂) (a_i
        # has rank 2, as the paper notes), so the 8×9 and the paper's 12×9 A have the same row space and the
        # same exact null vector, H̄_L, to round-off (tested against `_four_point_core`, which stacks all 12);
        # the SVD of the 8 rows is the cheaper one. With more markers the least-squares null vector depends on
        # the rows, so all 3N are kept.
        if four:
            a += (0.0, -x, x * my, 0.0, -y, y * my, 0.0, -1.0, my,
                  x, 0.0, -x * mx, y, 0.0, -y * mx, 1.0, 0.0, -mx)  # fmt: skip
        else:
            a += (0.0, -x, x * my, 0.0, -y, y * my, 0.0, -1.0, my,
                  x, 0.0, -x * mx, y, 0.0, -y * mx, 1.0, 0.0, -mx,
                  -x * my, x * mx, 0.0, -y * my, y * mx, 0.0, -my, mx, 0.0)  # fmt: skip
    n = len(ms)
    # Eq. 22–23: H̄_L = ninth right singular vector of A (8×9 or 3N×9), unstacked column-wise, so the vector is
    # H̄_Lᵀ row by row (SVD_FULL_UV: for the 8×9 A the ninth right vector is the null vector)
    if four:
        _, _, vt = cv2.SVDecomp(np.fromiter(a, float, 72).reshape(8, 9), flags=cv2.SVD_FULL_UV)
    else:
        _, _, vt = cv2.SVDecomp(np.fromiter(a, float, 27 * n).reshape(3 * n, 9))
    HLt = vt[8].reshape(3, 3)  # H̄_Lᵀ
    (h00, h10, h20), (h01, h11, h21), (h02, h12, h22) = HLt.tolist()
    # Eq. 28–30: |λ| = σ₂(H̄_L), v₂ its right singular vector. The SVD of H̄_Lᵀ (contiguous, no copy) gives them
    # too: its left singular vectors are H̄_L's right ones.
    w, uu, _ = cv2.SVDecomp(HLt)
    (_, v2x, _), (_, v2y, _), _ = uu.tolist()
    # Eq. 32 (up to the positive factor 1/|λ|): r̄ᵐᵀ H̄ r' > 0 for every point, with one sign for all
    dmin, dmax, dsum = math.inf, -math.inf, 0.0
    for mx, my, x, y in ms:
        d = mx * (h00 * x + h01 * y + h02) + my * (h10 * x + h11 * y + h12) + (h20 * x + h21 * y + h22)
        dsum += d
        if d < dmin:
            dmin = d
        if d > dmax:
            dmax = d
    sg = 1.0 if dsum >= 0 else -1.0
    if dmin * sg <= 0 or dmax * sg <= 0:
        _check_values(uv, xyz, who)  # a NaN depth fails the test too: report bad input as such
        return None
    sg /= float(w[1, 0])  # Eq. 30–31: H̄ = ± H̄_L / σ₂(H̄_L)
    nb = math.hypot(v2x, v2y)
    bx, by = v2x / nb, v2y / nb  # Eq. 33 with n = e_z: b₁ = n × v₂ × n is v₂ without its z part; b₂ = (−b₁y, b₁x, 0)
    # Eq. 35: H̄b₁ and H̄b₂ are R_cl' b₁ and R_cl' b₂
    a0, a1, a2 = (h00 * bx + h01 * by) * sg, (h10 * bx + h11 * by) * sg, (h20 * bx + h21 * by) * sg
    c0, c1, c2 = (h01 * bx - h00 * by) * sg, (h11 * bx - h10 * by) * sg, (h21 * bx - h20 * by) * sg
    # With noisy pixels H̄b₁, H̄b₂ are only nearly orthonormal and Eq. 38a needs a rotation: take the nearest
    # orthonormal pair C (CᵀC)^(−1/2), with the closed-form square root of the 2×2 Gram matrix [[pa pb] [pb pd]]
    # (√M = (M + √det M I)/√(tr M + 2√det M)), the same formula as `_four_point_core`.
    pa, pb, pd = a0 * a0 + a1 * a1 + a2 * a2, a0 * c0 + a1 * c1 + a2 * c2, c0 * c0 + c1 * c1 + c2 * c2
    s = math.sqrt(pa * pd - pb * pb)
    t = math.sqrt(pa + pd + 2.0 * s)
    p, q, rr = (pa + s) / t, pb / t, (pd + s) / t
    det = p * rr - q * q
    i00, i01, i11 = rr / det, -q / det, p / det
    a0, a1, a2, c0, c1, c2 = (
        a0 * i00 + c0 * i01, a1 * i00 + c1 * i01, a2 * i00 + c2 * i01,
        a0 * i01 + c0 * i11, a1 * i01 + c1 * i11, a2 * i01 + c2 * i11,
    )  # fmt: skip
    # Eq. 36: third column of W is H̄b₁ × H̄b₂. Eq. 37–39a: R_cl' = W Uᵀ with W = [a c e], U = [b₁ b₂ n];
    # R_lc = R_cl'ᵀ, whose row k is column k of W Uᵀ.
    r00, r01, r02 = a0 * bx - c0 * by, a1 * bx - c1 * by, a2 * bx - c2 * by
    r10, r11, r12 = a0 * by + c0 * bx, a1 * by + c1 * bx, a2 * by + c2 * bx
    r20, r21, r22 = a1 * c2 - a2 * c1, a2 * c0 - a0 * c2, a0 * c1 - a1 * c0
    # Eq. 38b r^c_ol' = (H̄ − R_cl') n; Eq. 39b: camera in l' = −R_lc r^c_ol' = e_z − R_lc H̄ n, and l' is 1 m above
    # the pad, so the camera in l is −R_lc H̄ n.
    t0, t1, t2 = -h02 * sg, -h12 * sg, -h22 * sg
    # Reprojection RMS: x_c = R_lcᵀ (X − p) = x R_lc[0] + y R_lc[1] − (t₀, t₁, t₂) for X = (x, y, 0), because
    # R_lcᵀ p = −H̄ n; the same markers on the pad plane that the algorithm used.
    ss = 0.0
    for (u, v), (mx, my, x, y) in zip(uv, ms):
        iz = 1.0 / (x * r02 + y * r12 - t2)
        xn, yn = (x * r00 + y * r10 - t0) * iz, (x * r01 + y * r11 - t1) * iz
        eu, ev = fx * xn + sk * yn + cx - u, fy * yn + cy - v  # Eq. 8: p̄ = K x_c / z_c
        ss += eu * eu + ev * ev
    if not math.isfinite(ss):
        _check_values(uv, xyz, who)  # raises for a non-finite pixel (it reaches ss through eu, ev)
        return None
    out = np.fromiter(
        (r00, r01, r02, r10, r11, r12, r20, r21, r22,
         r00 * t0 + r01 * t1 + r02 * t2, r10 * t0 + r11 * t1 + r12 * t2, r20 * t0 + r21 * t1 + r22 * t2),
        float, 12,
    )  # fmt: skip
    return out[:9].reshape(3, 3), out[9:], math.sqrt(ss / n)  # R_pad_cam and p_pad_cam: two views of one array


def _four_point_lists(
    uv: Sequence[Sequence[float]], xyz: Sequence[Sequence[float]], Kl: Sequence[Sequence[float]], who: str
) -> tuple[np.ndarray, np.ndarray, float] | None:
    """`_four_point_scalar`, with a degenerate configuration (a zero division or the square root of a negative
    round-off in the float algebra) reported as a failed solve, or as bad input when the input is bad."""
    try:
        return _four_point_scalar(uv, xyz, Kl, who)
    except (ZeroDivisionError, ValueError):
        _check_values(uv, xyz, who)
        return None


def _four_point_one(pts_px: np.ndarray, pts_l: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """`_four_point_lists` on arrays (N ≥ 4 points): (R_pad_cam, p_pad_cam), or None when the depth test fails."""
    res = _four_point_lists(pts_px.tolist(), pts_l.tolist(), K.tolist(), "_four_point_one")
    return None if res is None else (res[0], res[1])


def _four_point_solution(
    pts_px: np.ndarray, pts_l: np.ndarray, K: np.ndarray, sigma_px: float, solver: str
) -> PoseSolution | None:
    """The four-point solution with its covariance by batched central differences (``with_cov=True``)."""
    # Nominal frame plus ±h on every pixel coordinate, in one batched call.
    n = pts_px.size
    steps = np.zeros((2 * n + 1, n))
    idx = np.arange(n)
    steps[1 + idx, idx] = _FD_STEP_PX
    steps[1 + n + idx, idx] = -_FD_STEP_PX
    batch = pts_px.ravel()[None, :] + steps
    R, p, ok = _four_point_core(batch.reshape(-1, *pts_px.shape), pts_l, K)
    if not ok[0]:
        return None
    # δθ = log(R_k R₀ᵀ) ≈ vee of the antisymmetric part (the steps are 1e-3 px, so angles are ~1e-8 rad)
    dR = R[1:] @ R[0].T
    dth = 0.5 * np.stack([dR[:, 2, 1] - dR[:, 1, 2], dR[:, 0, 2] - dR[:, 2, 0], dR[:, 1, 0] - dR[:, 0, 1]], axis=1)
    e = np.concatenate([dth, p[1:] - p[0]], axis=1)  # (2n, 6)
    G = (e[:n] - e[n:]).T / (2 * _FD_STEP_PX)  # (6, n) central differences
    cov = sigma_px**2 * (G @ G.T)  # C = σ² G Gᵀ
    R0, p0 = R[0], p[0]
    return PoseSolution(R0, p0, cov, _rms(R0, p0, pts_px, pts_l, K), solver)


def modified_four_point(
    pts_px: np.ndarray,
    pts_l: np.ndarray,
    K: np.ndarray,
    sigma_px: float,
    *,
    names: Sequence[str] | None = None,
    tilt: TiltPrior | None = None,
    with_cov: bool = True,
) -> PoseSolution | None:
    """The LED paper's modified four-point algorithm (§5) on markers A, C, E, G only.

    DLT by SVD (Eq. 21–23), |λ| from the second singular value (Eq. 30), sign by positive depth (Eq. 32), and the
    decomposition with the known pad normal n (Eq. 33–39), which needs no ambiguity resolution. ``names`` (one per
    row) selects A, C, E, G; without names the input must be exactly those four points. The only addition to the
    paper: with noisy pixels H̄b₁ and H̄b₂ are not exactly orthonormal, so they are replaced by the nearest
    orthonormal pair before Eq. 36–38 (W U⁻¹ is then a rotation); at zero noise this changes nothing.
    ``tilt`` is ignored. Returns None when the positive-depth test fails.
    """
    pts_px, pts_l = _check_shapes(pts_px, pts_l, K, 4, "modified_four_point")
    if names is None:
        if len(pts_px) != 4:
            raise PoseInputError(
                f"modified_four_point: got {len(pts_px)} markers without names; pass names=[...] so that A, C, E, G "
                "can be picked, or pass exactly those four"
            )
        sel = [0, 1, 2, 3]
    else:
        if not isinstance(names, (list, tuple)):
            names = list(names)
        if len(names) != len(pts_px):
            raise PoseInputError(f"modified_four_point: {len(names)} names for {len(pts_px)} markers")
        try:
            sel = [names.index(c) for c in FOUR_POINT_NAMES]
        except ValueError:
            missing = [c for c in FOUR_POINT_NAMES if c not in names]
            raise PoseInputError(
                f"modified_four_point: markers {missing} are not among the identified ones {list(names)}; the paper's "
                "algorithm needs all four corners A, C, E, G (use modified_four_point_all otherwise)"
            ) from None
    if with_cov:
        pts_px, pts_l = pts_px[sel], pts_l[sel]
        _check_values(pts_px.tolist(), pts_l.tolist(), "modified_four_point")
        return _four_point_solution(pts_px, pts_l, K, sigma_px, "modified_four_point")
    # Only the four markers the algorithm uses are read, and so checked (see `_four_point_lists`).
    uv, xyz = pts_px.tolist(), pts_l.tolist()
    ia, ic, ie, ig = sel
    res = _four_point_lists([uv[ia], uv[ic], uv[ie], uv[ig]], [xyz[ia], xyz[ic], xyz[ie], xyz[ig]], K.tolist(),
                            "modified_four_point")
    return None if res is None else PoseSolution(res[0], res[1], _NAN_COV, res[2], "modified_four_point")


def modified_four_point_all(
    pts_px: np.ndarray,
    pts_l: np.ndarray,
    K: np.ndarray,
    sigma_px: float,
    *,
    names: Sequence[str] | None = None,
    tilt: TiltPrior | None = None,
    with_cov: bool = True,
) -> PoseSolution | None:
    """The modified four-point algorithm (§5) with the DLT over every given marker (7–10 on the LED pad).

    Identical steps to `modified_four_point`; the homography is the least-squares null vector of the stacked 3N×9
    DLT matrix. ``names`` and ``tilt`` are ignored.
    """
    pts_px, pts_l = _check_shapes(pts_px, pts_l, K, 4, "modified_four_point_all")
    if with_cov:
        _check_values(pts_px.tolist(), pts_l.tolist(), "modified_four_point_all")
        return _four_point_solution(pts_px, pts_l, K, sigma_px, "modified_four_point_all")
    res = _four_point_lists(pts_px.tolist(), pts_l.tolist(), K.tolist(), "modified_four_point_all")
    return None if res is None else PoseSolution(res[0], res[1], _NAN_COV, res[2], "modified_four_point_all")


# ----------------------------------------------------------------------------------------------------------------
# OpenCV solvers
# ----------------------------------------------------------------------------------------------------------------


#: A fixed rotation of the plane's reference frame for `homography_cv`: OpenCV's analytic (Malis–Vargas)
#: decomposition takes square roots of minors of HᵀH − I that are exactly zero when the normal is an axis (n = e_z),
#: so round-off makes it return NaN; expressed in this rotated frame the normal is generic.
_Q_HOMOG = so3_exp(np.array([0.5, -0.3, 0.2]))


def _homography_cv_pose(pts_px: np.ndarray, pts_l: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    # The Euclidean homography H̄ = R_cl' + t nᵀ (paper Eq. 18, n in l', d' = 1) by the normalised DLT of Eq. 17–23
    # over all points (cv2.findHomography stops at ~1e-8 relative accuracy, which the decomposition amplifies to
    # 1e-6 rad at zero noise). With r'' = Q r', G = H̄ Qᵀ = (R_cl' Qᵀ) + t (Q n)ᵀ, and decomposeHomographyMat(G, I)
    # decomposes G itself.
    m, r, HL = _dlt(pts_px, pts_l, K)
    if (m * (r @ HL.T)).sum() < 0:  # the sign by positive depth (Eq. 32), which the decomposition assumes
        HL = -HL
    _, Rs, ts, ns = cv2.decomposeHomographyMat(HL @ _Q_HOMOG.T, np.eye(3))
    qn = _Q_HOMOG @ _N
    best, best_dot = None, -np.inf
    for Rg, tc, nc in zip(Rs, ts, ns):
        Rc, tc = Rg @ _Q_HOMOG, tc.ravel()
        # Every marker in front of the camera (z of R_cl' r' + t > 0), then the normal closest to the pad's +z.
        dot = float(nc.ravel() @ qn)
        if np.all(np.isfinite(Rc)) and np.all((r @ Rc.T + tc)[:, 2] > 0) and dot > best_dot:
            best, best_dot = (Rc, tc), dot
    if best is None:
        return None
    Rc, tc = best
    # decomposeHomographyMat scales G by its 2nd singular value, so t is r^c_ol' for d' = 1 m (Eq. 39).
    R_lc = Rc.T
    return R_lc, -R_lc @ tc - _N


def _pnp_pose(pts_px: np.ndarray, pts_l: np.ndarray, K: np.ndarray, flag: int) -> tuple[np.ndarray, np.ndarray] | None:
    ok, rvec, tvec = cv2.solvePnP(pts_l, pts_px, K, None, flags=flag)
    if not ok:
        return None
    Rc, _ = cv2.Rodrigues(rvec)
    R_lc = Rc.T
    return R_lc, -R_lc @ tvec.ravel()


def _cv_solution(
    pose_fn: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray] | None],
    pts_px: np.ndarray,
    pts_l: np.ndarray,
    K: np.ndarray,
    sigma_px: float,
    with_cov: bool,
    solver: str,
) -> PoseSolution | None:
    res = pose_fn(pts_px)
    if res is None:
        return None
    R, p = res
    cov = _fd_cov(pose_fn, R, p, pts_px, sigma_px) if with_cov else _nan_cov()
    return PoseSolution(R, p, cov, _rms(R, p, pts_px, pts_l, K), solver)


def homography_cv(
    pts_px: np.ndarray,
    pts_l: np.ndarray,
    K: np.ndarray,
    sigma_px: float,
    *,
    names: Sequence[str] | None = None,
    tilt: TiltPrior | None = None,
    with_cov: bool = True,
) -> PoseSolution | None:
    """Normalised DLT homography (all points) + ``cv2.decomposeHomographyMat``, disambiguated by the known normal.

    Of the up-to-four decompositions, keeps those with every marker in front of the camera and, among them, the one
    whose plane normal is closest to the pad's +z. ``names`` and ``tilt`` are ignored.
    """
    pts_px, pts_l = _check(pts_px, pts_l, K, 4, "homography_cv")
    fn = lambda q: _homography_cv_pose(q, pts_l, K)  # noqa: E731
    return _cv_solution(fn, pts_px, pts_l, K, sigma_px, with_cov, "homography_cv")


def pnp_ippe(
    pts_px: np.ndarray,
    pts_l: np.ndarray,
    K: np.ndarray,
    sigma_px: float,
    *,
    names: Sequence[str] | None = None,
    tilt: TiltPrior | None = None,
    with_cov: bool = True,
) -> PoseSolution | None:
    """``cv2.solvePnP`` with ``SOLVEPNP_IPPE`` (planar, ≥ 4 points). ``names`` and ``tilt`` are ignored."""
    pts_px, pts_l = _check(pts_px, pts_l, K, 4, "pnp_ippe")
    fn = lambda q: _pnp_pose(q, pts_l, K, cv2.SOLVEPNP_IPPE)  # noqa: E731
    return _cv_solution(fn, pts_px, pts_l, K, sigma_px, with_cov, "pnp_ippe")


def pnp_sqpnp(
    pts_px: np.ndarray,
    pts_l: np.ndarray,
    K: np.ndarray,
    sigma_px: float,
    *,
    names: Sequence[str] | None = None,
    tilt: TiltPrior | None = None,
    with_cov: bool = True,
) -> PoseSolution | None:
    """``cv2.solvePnP`` with ``SOLVEPNP_SQPNP`` (global minimiser of the object-space error). Extras ignored."""
    pts_px, pts_l = _check(pts_px, pts_l, K, 4, "pnp_sqpnp")
    fn = lambda q: _pnp_pose(q, pts_l, K, cv2.SOLVEPNP_SQPNP)  # noqa: E731
    return _cv_solution(fn, pts_px, pts_l, K, sigma_px, with_cov, "pnp_sqpnp")


# ----------------------------------------------------------------------------------------------------------------
# Least-squares refinement and the gravity-aided solve
# ----------------------------------------------------------------------------------------------------------------


#: Two rotations closer than this (deg) lie in the same basin of the reprojection error (see `refine_lm`).
_BASIN_DEG = 3.0


def _gauss_newton(
    R: np.ndarray,
    p: np.ndarray,
    pts_px: np.ndarray,
    pts_l: np.ndarray,
    K: np.ndarray,
    sigma_px: float,
    prior: tuple[np.ndarray, np.ndarray] | None = None,
    max_iter: int = 20,
    basin: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Levenberg–Marquardt on ``Σ|z − π(x)|²/σ² (+ r_gᵀ C_g⁻¹ r_g)`` from (R, p).

    ``prior`` is ``(d_cam (3,), C_g⁻¹ (2,2))``: tilt residual ``r_g = (m_y, −m_x)`` of ``m = R d_cam`` (= ε to first
    order, see `TiltPrior`), with ``∂r_g/∂δθ = [[−1, 0, 0], [0, −1, 0]]``.

    ``basin`` is the rotation of an already converged solution: once an iterate comes within `_BASIN_DEG` of it,
    the descent is in that solution's basin and would end there, so it stops and reports an infinite cost.

    Returns R, p, the information matrix at the solution (6, 6) and the final cost.
    """
    basin_cos = 1.0 + 2.0 * math.cos(math.radians(_BASIN_DEG))  # trace(R₁ᵀR₂) > this ⇔ angle < _BASIN_DEG
    Jg = np.array([[-1.0, 0, 0, 0, 0, 0], [0, -1.0, 0, 0, 0, 0]])
    w = 1.0 / sigma_px**2

    KT = K.T

    def cost_at(R: np.ndarray, p: np.ndarray, front: bool = True) -> tuple[float, np.ndarray] | None:
        """Cost and pixel residuals r = z − h(x) (2N,); None when ``front`` and a marker is not in front of the
        camera (a trial step there is rejected)."""
        xc = (pts_l - p) @ R  # rows: R_padᵀ (X − p)
        if front and (xc[:, 2] <= 0).any():
            return None
        uvw = xc @ KT
        r = (pts_px - uvw[:, :2] / uvw[:, 2:3]).ravel()
        cost = w * float(r @ r)
        if prior is not None:
            mm = R @ prior[0]
            rg = np.array([mm[1], -mm[0]])
            cost += float(rg @ prior[1] @ rg)
        return cost, r

    if prior is not None:
        info_g, JgT_Ci = Jg.T @ prior[1] @ Jg, Jg.T @ prior[1]  # the prior's constant information J_gᵀ C_g⁻¹ J_g

    def linearise(R: np.ndarray, p: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gauss–Newton information and gradient at (R, p): only for accepted points (a rejected trial step
        needs the cost alone, which is a fifth of the price)."""
        _, J = projection_jacobian(R, p, pts_l, K)
        info = w * (J.T @ J)  # Gauss–Newton information JᵀWJ
        grad = w * (J.T @ r)
        if prior is not None:
            mm = R @ prior[0]
            info = info + info_g
            grad = grad - JgT_Ci @ np.array([mm[1], -mm[0]])  # residual r_g of the prior enters with −∂r_g/∂x
        return info, grad

    cost, r = cost_at(R, p, front=False)  # type: ignore[misc]  # never None with front=False
    info, grad = linearise(R, p, r)
    mu = 1e-4  # Marquardt damping, relative to diag(JᵀWJ)
    for _ in range(max_iter):
        # (JᵀWJ + μ diag) δ = JᵀW r, by LU with partial pivoting like np.linalg.solve (OpenCV's call costs a
        # quarter of numpy's on a 6×6)
        damped = info.copy()
        damped.flat[::7] *= 1.0 + mu
        ok, dx = cv2.solve(damped, grad.reshape(6, 1), flags=cv2.DECOMP_LU)
        if not ok:
            mu *= 10.0
            continue
        dx = dx.ravel()
        Rn, pn = cv2.Rodrigues(dx[:3])[0] @ R, p + dx[3:]  # exp([δθ]×) R (Rodrigues' formula)
        trial = cost_at(Rn, pn)
        if trial is None:
            mu *= 10.0
            continue
        cost_n, r_n = trial
        if abs(cost_n - cost) <= 1e-12 * cost + 1e-20:
            break  # converged: the step changes the cost by round-off only (keep the current point)
        if cost_n <= cost:
            converged = cost - cost_n <= 1e-12 * cost + 1e-20 or (
                float(dx[:3] @ dx[:3]) < 1e-20 and float(dx[3:] @ dx[3:]) < 1e-20 * (1.0 + float(pn @ pn)))
            R, p, cost = Rn, pn, cost_n
            info, grad = linearise(R, p, r_n)
            mu = max(mu / 10.0, 1e-12)
            if converged:
                break
            if basin is not None and float(np.vdot(basin, R)) > basin_cos:  # vdot(A, B) = trace(AᵀB)
                return R, p, info, math.inf
        else:
            mu *= 10.0
            if mu > 1e12:
                break
    return R, p, info, cost


def refine_lm(
    pts_px: np.ndarray,
    pts_l: np.ndarray,
    K: np.ndarray,
    sigma_px: float,
    *,
    names: Sequence[str] | None = None,
    tilt: TiltPrior | None = None,
    with_cov: bool = True,
    init: PoseSolution | None = None,
) -> PoseSolution | None:
    """Maximum-likelihood pose: Levenberg–Marquardt on the reprojection error over all given markers.

    Starts from ``init`` or, by default, from `modified_four_point_all` and from both IPPE solutions
    (``cv2.solvePnPGeneric``), and keeps the lowest cost: at long range the planar pose has two local minima. A
    later start that begins in, or walks into, the basin of an earlier solution (within 3°) is dropped.
    Covariance ``σ² (JᵀJ)⁻¹`` at the solution. ``names`` and ``tilt`` are ignored.
    """
    pts_px, pts_l = _check(pts_px, pts_l, K, 4, "refine_lm")
    starts: list[tuple[np.ndarray, np.ndarray]] = []
    if init is not None:
        starts.append((init.R_pad_cam, init.p_pad_cam))
    else:
        fp = modified_four_point_all(pts_px, pts_l, K, sigma_px, with_cov=False)
        if fp is not None:
            starts.append((fp.R_pad_cam, fp.p_pad_cam))
        n_sol, rvecs, tvecs, _ = cv2.solvePnPGeneric(pts_l, pts_px, K, None, flags=cv2.SOLVEPNP_IPPE)
        for rv, tv in zip(rvecs, tvecs):
            Rc, _ = cv2.Rodrigues(rv)
            starts.append((Rc.T, -Rc.T @ tv.ravel()))
    best = None
    for R0, p0 in starts:
        if (((pts_l - p0) @ R0)[:, 2] <= 0).any():
            continue
        # A start within 3° of a converged solution lies in its basin (the two planar-pose minima are twice the
        # viewing angle off the normal apart, and merge below that): skip the second descent into it, and stop a
        # descent that walks into it (at long range the flipped IPPE start often does, over ~15 slow iterations).
        basin = None if best is None else best[0]
        if basin is not None and np.trace(basin.T @ R0) > 1.0 + 2.0 * math.cos(math.radians(_BASIN_DEG)):
            continue
        R, p, info, cost = _gauss_newton(R0, p0, pts_px, pts_l, K, sigma_px, basin=basin)
        if best is None or cost < best[3] - 1e-12:
            best = (R, p, info, cost)
    if best is None:
        return None
    R, p, info, _ = best
    cov = np.linalg.inv(info) if with_cov else _nan_cov()  # C = σ² (JᵀJ)⁻¹
    return PoseSolution(R, p, cov, _rms(R, p, pts_px, pts_l, K), "refine_lm")


def _level_rotation(d: np.ndarray) -> np.ndarray:
    """A rotation ``R`` with ``R d = e_z`` (camera → a gravity-levelled frame with arbitrary yaw)."""
    dx, dy, dz = d.tolist()
    nd = math.sqrt(dx * dx + dy * dy + dz * dz)
    s, c = math.hypot(dx, dy) / nd, dz / nd  # |d × e_z| and d · e_z of the unit d
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    ang = math.atan2(s, c) / (s * nd)
    return cv2.Rodrigues(np.array([dy * ang, -dx * ang, 0.0]))[0]  # exp of the angle about d × e_z = (d_y, −d_x, 0)


def gravity_aided(
    pts_px: np.ndarray,
    pts_l: np.ndarray,
    K: np.ndarray,
    sigma_px: float,
    *,
    names: Sequence[str] | None = None,
    tilt: TiltPrior | None = None,
    with_cov: bool = True,
) -> PoseSolution | None:
    """Pose from the markers and the AHRS tilt: yaw and position in closed form, then a joint MAP refinement.

    With the tilt known, ``R_pad_cam = R_z(ψ) R_lev`` where ``R_lev down_cam = e_z``. A marker's levelled ray
    ``ρ = R_lev K⁻¹ p̄`` meets the pad at ``X_xy = p_xy + h R₂(ψ) (ρ_x, ρ_y)/ρ_z`` (h = height), which is linear in
    ``(h cos ψ, h sin ψ, p_x, p_y)``: a 2-D similarity solved by linear least squares from ≥ 2 markers. Then
    Levenberg–Marquardt on all six parameters minimises the reprojection error plus the tilt prior's term, so the
    camera can still correct the tilt where it sees it better than the AHRS. Covariance: the inverse of the
    posterior information ``JᵀJ/σ² + J_gᵀ C_g⁻¹ J_g`` (full 6×6).

    What the prior does to the solution, to first order about the truth (pixel noise n, prior error ε, solution
    perturbation dx with ``R = exp([dx_θ]×) R_true``, ``p = p_true + dx_p``; ``S = [I₂ 0]`` picks the tilt of dx)::

        (JᵀJ/σ² + Sᵀ C_g⁻¹ S) dx = Jᵀ n/σ² + Sᵀ C_g⁻¹ ε    (normal equations; r_g = ε − S dx)
        dx = u + B ε,   u = C Jᵀ n/σ²,   B = C Sᵀ C_g⁻¹,   C = cov
        Cov(u) = C (JᵀJ/σ²) C = C − B C_g Bᵀ                (the pixels' part of cov)

    so the error in the `PoseSolution` convention, ``[δθ, δp] = −dx``, carries ``−B ε``: the AHRS tilt error times
    the solution's tilt–position coupling (≈ the height per rad laterally, weighted by C_tilt / C_g). ``tilt_info``
    returns ``C_g⁻¹`` so that a filter holding the AHRS error as a state can model that term instead of treating it
    as white noise (`estimator.relative_nav`).

    ``tilt`` is required; ``names`` is ignored.
    """
    pts_px, pts_l = _check(pts_px, pts_l, K, 2, "gravity_aided")
    if tilt is None:
        raise PoseInputError("gravity_aided: needs tilt=TiltPrior(down_cam, cov) from the AHRS (TiltPrior.from_ahrs)")
    d = np.asarray(tilt.down_cam, dtype=float)
    C = np.asarray(tilt.cov, dtype=float)
    if d.shape != (3,) or C.shape not in ((2, 2), (3, 3)):
        raise PoseInputError("gravity_aided: TiltPrior.down_cam must be (3,) and cov (2,2) or (3,3)")
    d = d / np.linalg.norm(d)
    R_lev = _level_rotation(d)
    m = np.column_stack([pts_px, np.ones(len(pts_px))]) @ _k_inv(K).T
    rho = m @ R_lev.T
    if np.any(rho[:, 2] <= 0):
        return None  # a marker ray points above the horizon: it cannot hit the pad
    q = rho[:, :2] / rho[:, 2:3]
    n = len(q)
    # x_i = t_x + a q_ix − b q_iy ;  y_i = t_y + b q_ix + a q_iy
    A = np.zeros((2 * n, 4))
    A[0::2] = np.column_stack([q[:, 0], -q[:, 1], np.ones(n), np.zeros(n)])
    A[1::2] = np.column_stack([q[:, 1], q[:, 0], np.zeros(n), np.ones(n)])
    (a, b, tx, ty), *_ = np.linalg.lstsq(A, pts_l[:, :2].ravel(), rcond=None)
    h, psi = math.hypot(a, b), math.atan2(b, a)
    if h <= 0:
        return None
    c, s = math.cos(psi), math.sin(psi)
    R0 = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ R_lev
    p0 = np.array([tx, ty, -h])
    if C.shape == (3, 3):
        # r_g = P R₀ d: C_g = P R₀ C_d R₀ᵀ Pᵀ, with P = [[0,1,0],[−1,0,0]]
        P = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
        C = P @ R0 @ C @ R0.T @ P.T
    Ci = np.linalg.inv(C)
    R, p, info, _ = _gauss_newton(R0, p0, pts_px, pts_l, K, sigma_px, prior=(d, Ci))
    cov = np.linalg.inv(info) if with_cov else _nan_cov()  # posterior C = (JᵀJ/σ² + J_gᵀ C_g⁻¹ J_g)⁻¹
    return PoseSolution(R, p, cov, _rms(R, p, pts_px, pts_l, K), "gravity_aided", _read_only(Ci.copy()))


#: Every solver by name, for the reproduction and the benchmark to iterate over.
SOLVERS: dict[str, PoseSolver] = {
    "modified_four_point": modified_four_point,
    "modified_four_point_all": modified_four_point_all,
    "homography_cv": homography_cv,
    "pnp_ippe": pnp_ippe,
    "pnp_sqpnp": pnp_sqpnp,
    "refine_lm": refine_lm,
    "gravity_aided": gravity_aided,
}
