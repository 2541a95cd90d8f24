"""The LED paper's modified four-point algorithm (its §5), batched over frames: a baseline and refine_lm's start.

DLT by SVD (Eq. 21–23), |λ| from the second singular value (Eq. 30), sign by positive depth (Eq. 32), and the
decomposition with the known pad normal n (Eq. 33–39). Signatures and conventions are those of `landsim.vision.pose`.
"""
from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from landsim.core.rotations import SKEW_MAP
from landsim.vision.pose import (
    _FD_STEP_PX,
    _N,
    _NAN_COV,
    FOUR_POINT_NAMES,
    PoseInputError,
    PoseSolution,
    TiltPrior,
    _check_shapes,
    _check_values,
    _cross,
    _k_inv,
    _rms,
)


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
    # needs a rotation, so take the nearest orthonormal pair C (CᵀC)^(−1/2) .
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


def _four_point_one(pts_px: np.ndarray, pts_l: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """`_four_point_core` on one frame (N ≥ 4 points): (R_pad_cam, p_pad_cam), or None when the depth test fails."""
    R, p, ok = _four_point_core(pts_px[None], pts_l, K)
    return (R[0], p[0]) if ok[0] else None


def _four_point_solution(
    pts_px: np.ndarray, pts_l: np.ndarray, K: np.ndarray, sigma_px: float, solver: str, with_cov: bool
) -> PoseSolution | None:
    """The four-point solution, with its covariance by batched central differences when ``with_cov``."""
    if not with_cov:
        sol = _four_point_one(pts_px, pts_l, K)
        return None if sol is None else PoseSolution(*sol, _NAN_COV, _rms(*sol, pts_px, pts_l, K), solver)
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
    # Only the four markers the algorithm uses are read, and so checked.
    pts_px, pts_l = pts_px[sel], pts_l[sel]
    _check_values(pts_px.tolist(), pts_l.tolist(), "modified_four_point")
    return _four_point_solution(pts_px, pts_l, K, sigma_px, "modified_four_point", with_cov)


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
    _check_values(pts_px.tolist(), pts_l.tolist(), "modified_four_point_all")
    return _four_point_solution(pts_px, pts_l, K, sigma_px, "modified_four_point_all", with_cov)
