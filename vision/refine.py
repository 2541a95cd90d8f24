"""The closed-loop pose solvers: maximum-likelihood refinement (`refine_lm`) and the gravity-aided solve.

Both minimise the reprojection error by Gauss–Newton with the analytic Jacobian (``landsim.core.camera``); the
gravity-aided solve adds the AHRS tilt as a prior. `SOLVERS` names every solver, baselines included, for the LED
paper's study and the benchmark. Signatures and conventions are those of `landsim.vision.pose`.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np

from landsim.core.camera import projection_jacobian
from landsim.core.rotations import SKEW_MAP
from landsim.vision.four_point import _four_point_core, modified_four_point, modified_four_point_all
from landsim.vision.pnp import homography_cv, pnp_ippe, pnp_sqpnp
from landsim.vision.pose import (
    PoseInputError,
    PoseSolution,
    PoseSolver,
    TiltPrior,
    _check,
    _k_inv,
    _nan_cov,
    _read_only,
    _rms,
)

#: Two rotations closer than this (deg) lie in the same basin of the reprojection error (see `refine_lm`).
_BASIN_DEG = 3.0
#: Levenberg–Marquardt iterations at most. Over the pad at 50 m the tilt/position valley is so flat that 20 left the
#: height up to 0.06 m short of the minimum in 2 % of frames; 60 reach it (pose change < 1e-4 m beyond), and frames
#: nearer than 30 m converge in well under 20.
_MAX_ITER = 60


#: ∂r_g/∂[δθ, δp] (2, 6) of the tilt prior's residual (`_gauss_newton`).
_JG = _read_only(np.array([[-1.0, 0, 0, 0, 0, 0], [0, -1.0, 0, 0, 0, 0]]))


def _gauss_newton(
    R: np.ndarray,
    p: np.ndarray,
    pts_px: np.ndarray,
    pts_l: np.ndarray,
    K: np.ndarray,
    sigma_px: float | np.ndarray,
    prior: tuple[np.ndarray, np.ndarray] | None = None,
    max_iter: int = _MAX_ITER,
    basin: np.ndarray | None = None,
    decrement_tol: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Levenberg–Marquardt on ``Σ|z − π(x)|²/σ² (+ r_gᵀ C_g⁻¹ r_g)`` from (R, p).

    ``prior`` is ``(d_cam (3,), C_g⁻¹ (2,2))``: tilt residual ``r_g = (m_y, −m_x)`` of ``m = R d_cam`` (= ε to first
    order, see `TiltPrior`), with ``∂r_g/∂δθ = [[−1, 0, 0], [0, −1, 0]]``.

    ``basin`` is the rotation of an already converged solution: once an iterate comes within `_BASIN_DEG` of it,
    the descent is in that solution's basin and would end there, so it stops and reports an infinite cost.

    ``decrement_tol`` (χ², 0 = off) stops the descent before a step once the Gauss–Newton step's predicted decrease
    of the cost, ½ gᵀ(JᵀWJ)⁻¹g, is below it: the current point is then within √(2·tol) standard deviations of the
    local model's minimum along every direction, and the step that would confirm it is not evaluated.

    ``sigma_px`` is one σ for every point, or each point's own (N,) (px): W = diag(1/σᵢ²).

    Returns R, p, the information matrix at the solution (6, 6) and the final cost.
    """
    basin_cos = 1.0 + 2.0 * math.cos(math.radians(_BASIN_DEG))  # trace(R₁ᵀR₂) > this ⇔ angle < _BASIN_DEG
    Jg = _JG
    per_point = np.ndim(sigma_px) > 0
    w = np.repeat(1.0 / np.asarray(sigma_px, float) ** 2, 2) if per_point else 1.0 / sigma_px**2  # W (2N,) or scalar

    KT = K.T

    def cost_at(R: np.ndarray, p: np.ndarray, front: bool = True) -> tuple[float, np.ndarray] | None:
        """Cost and pixel residuals r = z − h(x) (2N,); None when ``front`` and a marker is not in front of the
        camera (a trial step there is rejected)."""
        xc = (pts_l - p) @ R  # rows: R_padᵀ (X − p)
        if front and (xc[:, 2] <= 0).any():
            return None
        uvw = xc @ KT
        r = (pts_px - uvw[:, :2] / uvw[:, 2:3]).ravel()
        cost = float(r @ (w * r)) if per_point else w * float(r @ r)  # rᵀ W r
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
        if per_point:
            JtW = J.T * w
            info, grad = JtW @ J, JtW @ r  # Gauss–Newton information JᵀWJ and gradient JᵀW r
        else:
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
        if decrement_tol > 0.0:
            # The Gauss–Newton decrement ½ gᵀ(JᵀWJ)⁻¹g, undamped: along a flat valley the damped step is short
            # however far the minimum is.
            ok_gn, dx_gn = cv2.solve(info, grad.reshape(6, 1), flags=cv2.DECOMP_LU)
            if ok_gn and 0.5 * float(grad @ dx_gn.ravel()) <= decrement_tol:
                break  # what is left of the cost to gain is below the tolerance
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


#: Step (rad, m) of the second differences of the projections in `_second_order_mse`: truncation O(h²) and round-off
#: ~1e-16·|uv|/h² (≈ 5e-8 px per unit² for 500 px) are both far below the Hessian's smallest useful entries.
_HESS_STEP = 1e-3


def _second_difference_stencil(n: int = 6, h: float = _HESS_STEP) -> tuple[np.ndarray, np.ndarray]:
    """Central second differences in n dimensions: offsets (1 + 2n + 4·n(n−1)/2, n) — 0, ±h e_j, then
    (±h e_j ± h e_k) for j < k — and the weights (n·n, offsets) with ``∂²f/∂x_j∂x_k ≈ Σ_o w[n j + k, o] f(x + o)``."""
    E = h * np.eye(n)
    rows = [np.zeros(n)]
    for j in range(n):
        rows += [E[j], -E[j]]
    pairs = [(j, k) for j in range(n) for k in range(j + 1, n)]
    for j, k in pairs:
        rows += [E[j] + E[k], E[j] - E[k], -E[j] + E[k], -E[j] - E[k]]
    w = np.zeros((n * n, len(rows)))
    for j in range(n):
        w[n * j + j, [0, 1 + 2 * j, 2 + 2 * j]] = np.array([-2.0, 1.0, 1.0]) / h**2  # (f₊ − 2f₀ + f₋)/h²
    for q, (j, k) in enumerate(pairs):
        o = 1 + 2 * n + 4 * q
        w[n * j + k, o:o + 4] = w[n * k + j, o:o + 4] = np.array([1.0, -1.0, -1.0, 1.0]) / (4 * h**2)
    return np.array(rows), w


_OFFSETS, _HESS_W = _second_difference_stencil()


def _projection_hessian(R: np.ndarray, p: np.ndarray, pts_l: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Second derivatives (B, 2N, 6, 6) of the pixel projections of B poses (R (B,3,3), p (B,3)) in the chart
    ``R = exp([δθ]×) R₀, p = p₀ + δp`` at 0, by central second differences of one batched projection."""
    B, n_off = len(R), len(_OFFSETS)
    Rs = (_rodrigues_batch(_OFFSETS[:, :3])[None] @ R[:, None]).reshape(-1, 3, 3)  # exp([δθ]×) R₀
    ps = (p[:, None, :] + _OFFSETS[None, :, 3:]).reshape(-1, 3)
    uv, _ = _project_batch(Rs, ps, pts_l, K)
    f = uv.reshape(B, n_off, -1)  # (B, offsets, 2N)
    return np.einsum("qo,bor->brq", _HESS_W, f).reshape(B, -1, 6, 6)


def _second_order_mse(R: np.ndarray, p: np.ndarray, pts_l: np.ndarray, K: np.ndarray, sigma_px: float,
                      J: np.ndarray, with_bias: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Mean squared error (B, 6, 6) of the maximum-likelihood pose to second order in the pixel noise, at B solutions
    (R (B,3,3), p (B,3)) with projection Jacobians J (B, 2N, 6).

    With pixel noise δ ~ N(0, σ² I) about the projections h(x̂), the solution of the normal equations
    ``J(x)ᵀ (z − h(x)) = 0`` is ``x̂ + a + b`` with ``a = G δ`` (G = (JᵀJ)⁻¹Jᵀ) and the quadratic term
    ``b = (JᵀJ)⁻¹ [Σᵢ r₁ᵢ ∇²hᵢ a − ½ Jᵀ (aᵀ ∇²hᵢ a)ᵢ]``, r₁ = (I − J G) δ the first-order residual. Each
    component of b is a quadratic form ``δᵀ B_m δ``, so (odd moments of δ vanish)::

        E[e eᵀ] = σ² (JᵀJ)⁻¹ + σ⁴ (t tᵀ + 2 S),   t_m = tr B_m,  S_mn = tr(B_m B_n),   bias = −σ² t

    ``with_bias`` also returns t (B, 6). The σ⁴ part is the curvature of the tilt/position valley (the height bias ≈ 0.75·r·E|ε|² at long range,
    docs/metrics.md), which the first-order covariance leaves out; at 10 m it is below 1 % of the linear term.
    """
    W = np.linalg.inv(J.transpose(0, 2, 1) @ J)
    G = W @ J.transpose(0, 2, 1)  # (B, 6, 2N): ∂x/∂z at zero residual
    P = np.eye(J.shape[1]) - J @ G  # residual projector: r₁ = P δ
    HG = _projection_hessian(R, p, pts_l, K) @ G[:, None]  # (B, 2N, 6, 2N): ∇²hᵢ G
    # B1_m = Pᵀ · (row i: (W ∇²hᵢ G)[m, :]),  B2_m = −½ Gᵀ (Σᵢ G_mi ∇²hᵢ) G
    M1 = np.einsum("bis,bmit->bmst", P, np.einsum("bmj,bijt->bmit", W, HG))
    M2 = -0.5 * np.einsum("bjs,bmjt->bmst", G, np.einsum("bmi,bijt->bmjt", G, HG))
    Bq = M1 + M2
    Bq = 0.5 * (Bq + Bq.transpose(0, 1, 3, 2))
    t = np.einsum("bmss->bm", Bq)
    S = np.einsum("bmst,bnts->bmn", Bq, Bq)
    s2 = sigma_px**2
    mse = s2 * W + s2 * s2 * (t[:, :, None] * t[:, None, :] + 2.0 * S)  # E[e eᵀ] = σ²(JᵀJ)⁻¹ + σ⁴(t tᵀ + 2S)
    return (mse, t) if with_bias else mse


def ml_mse(R_pad_cam: np.ndarray, p_pad_cam: np.ndarray, pts_l: np.ndarray, K: np.ndarray, sigma_px: float
           ) -> tuple[np.ndarray, np.ndarray]:
    """Second-order mean squared error (6, 6) and bias (6,) of the maximum-likelihood pose (`refine_lm`) at a pose seen
    through markers ``pts_l`` with pixel noise σ (the biased-estimator counterpart of `vision.pose.crlb`; error
    convention of `vision.pose.pose_error`). Evaluated at the true pose it is what the ML estimator's errors should
    show; `refine_lm` reports it at its solution as its covariance."""
    R, p = np.asarray(R_pad_cam, float)[None], np.asarray(p_pad_cam, float)[None]
    _, xc = _project_batch(R, p, pts_l, K)
    J = _jacobian_batch(R, p, pts_l, K, xc)
    mse, t = _second_order_mse(R, p, pts_l, K, sigma_px, J, with_bias=True)
    return mse[0], -sigma_px**2 * t[0]  # e = −(a + b): mean −σ² t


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
    if with_cov:
        _, J = projection_jacobian(R, p, pts_l, K)
        cov = _second_order_mse(R[None], p[None], pts_l, K, sigma_px, J[None])[0]  # σ²(JᵀJ)⁻¹ + σ⁴(t tᵀ + 2S)
    else:
        cov = _nan_cov()
    return PoseSolution(R, p, cov, _rms(R, p, pts_px, pts_l, K), "refine_lm")


def _rodrigues_batch(th: np.ndarray) -> np.ndarray:
    """exp([θ]×) (B, 3, 3) of rotation vectors θ (B, 3) (rad), by Rodrigues' formula."""
    ang = np.sqrt(np.einsum("bi,bi->b", th, th))[:, None, None]
    S = (th @ SKEW_MAP).reshape(-1, 3, 3)  # [θ]×
    small = ang < 1e-6
    safe = np.where(small, 1.0, ang)
    a = np.where(small, 1.0 - ang**2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - ang**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    return np.eye(3) + a * S + b * (S @ S)


def _project_batch(R: np.ndarray, p: np.ndarray, pts_l: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (B, N, 2) and camera-frame points (B, N, 3) of pad points (N, 3) for poses R (B, 3, 3), p (B, 3)."""
    xc = np.einsum("bnj,bji->bni", pts_l[None] - p[:, None, :], R)  # rows R_padᵀ (X − p)
    uvw = xc @ K.T
    return uvw[..., :2] / uvw[..., 2:3], xc


def _jacobian_batch(R: np.ndarray, p: np.ndarray, pts_l: np.ndarray, K: np.ndarray, xc: np.ndarray) -> np.ndarray:
    """`projection_jacobian` for a batch: (B, 2N, 6) with respect to ``[δθ, δp]``, ``R = exp([δθ]×) R₀``."""
    (fx, s, _), (_, fy, _), _ = K.tolist()
    iz = 1.0 / xc[..., 2:3]  # (B,N,1)
    w = (xc[..., :2] * iz) @ np.array([[fx, 0.0], [s, fy]])  # pixel offsets from the principal point (B,N,2)
    Rt = R.transpose(0, 2, 1)
    C = np.array([[fx, s, 0.0], [0.0, fy, 0.0]]) @ Rt  # (B,2,3)
    JpR = (C[:, None] - w[..., None] * Rt[:, None, 2:3, :]) * iz[..., None]  # ∂(u,v)/∂X in the pad frame (B,N,2,3)
    d = pts_l[None] - p[:, None, :]
    Sd = (d @ SKEW_MAP).reshape(*d.shape[:2], 3, 3)  # [d]×
    J = np.concatenate([JpR @ Sd, -JpR], axis=3)  # (B,N,2,6)
    return J.reshape(len(R), -1, 6)


def _lm_batch(R: np.ndarray, p: np.ndarray, pts_px: np.ndarray, pts_l: np.ndarray, K: np.ndarray,
              max_iter: int = _MAX_ITER) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`_gauss_newton` without prior on a batch: Levenberg–Marquardt from each (R (B,3,3), p (B,3)) on the frames'
    pixels (B, N, 2) of the same markers, with the same damping, step and stopping rules per element. Returns R, p
    and the final cost Σ|z − π(x)|² (px², B) (inf where a start is not in front of the camera)."""
    B = len(R)
    uv, xc = _project_batch(R, p, pts_l, K)
    r = pts_px - uv
    cost = np.einsum("bni,bni->b", r, r)
    cost = np.where((xc[..., 2] > 0).all(axis=1), cost, np.inf)
    active = np.isfinite(cost)
    mu = np.full(B, 1e-4)
    for _ in range(max_iter):
        if not active.any():
            break
        a = np.flatnonzero(active)
        Ra, pa = R[a], p[a]
        _, xca = _project_batch(Ra, pa, pts_l, K)
        J = _jacobian_batch(Ra, pa, pts_l, K, xca)
        info = J.transpose(0, 2, 1) @ J  # JᵀJ (the weight 1/σ² cancels in the step)
        grad = np.einsum("bki,bk->bi", J, r[a].reshape(len(a), -1))  # Jᵀ r
        damped = info.copy()
        damped[:, range(6), range(6)] *= (1.0 + mu[a])[:, None]
        try:
            dx = np.linalg.solve(damped, grad[..., None])[..., 0]
        except np.linalg.LinAlgError:  # a singular element: solve one by one, mark it rejected
            dx = np.full((len(a), 6), np.nan)
            for i in range(len(a)):
                try:
                    dx[i] = np.linalg.solve(damped[i], grad[i])
                except np.linalg.LinAlgError:
                    pass
        ok = np.isfinite(dx).all(axis=1)
        dx = np.where(ok[:, None], dx, 0.0)
        Rn = _rodrigues_batch(dx[:, :3]) @ Ra  # exp([δθ]×) R
        pn = pa + dx[:, 3:]
        uvn, xcn = _project_batch(Rn, pn, pts_l, K)
        rn = pts_px[a] - uvn
        cn = np.einsum("bni,bni->b", rn, rn)
        front = (xcn[..., 2] > 0).all(axis=1) & ok
        c0 = cost[a]
        same = front & (np.abs(cn - c0) <= 1e-12 * c0 + 1e-20)  # converged: the step changes the cost by round-off
        acc = front & ~same & (cn <= c0)
        tiny = (np.einsum("bi,bi->b", dx[:, :3], dx[:, :3]) < 1e-20) & (
            np.einsum("bi,bi->b", dx[:, 3:], dx[:, 3:]) < 1e-20 * (1.0 + np.einsum("bi,bi->b", pn, pn)))
        conv = acc & ((c0 - cn <= 1e-12 * c0 + 1e-20) | tiny)
        ia = a[acc]
        R[ia], p[ia], cost[ia], r[ia] = Rn[acc], pn[acc], cn[acc], rn[acc]
        mu[ia] = np.maximum(mu[ia] / 10.0, 1e-12)
        rej = a[~acc & ~same]
        mu[rej] *= 10.0
        active[a[same | conv]] = False
        active[rej[mu[rej] > 1e12]] = False
    return R, p, cost


def refine_lm_batch(pts_px: np.ndarray, pts_l: np.ndarray, K: np.ndarray, sigma_px: float, *,
                    with_cov: bool = True) -> list[PoseSolution | None]:
    """`refine_lm` on a batch of frames of the same markers, vectorised over the frames (the same estimator: the
    same starts, damping and stopping rules; the lowest-cost start wins, an earlier one on a tie).

    Args:
        pts_px: (F, N, 2) undistorted pixels of F frames (px), N ≥ 4.
        pts_l: (N, 3) the markers in the pad frame (m), z = 0.
        K, sigma_px: as in `refine_lm`.
    Returns:
        One `PoseSolution` (or None) per frame, as `refine_lm` returns it.
    """
    pts_px = np.asarray(pts_px, dtype=float)
    pts_l = np.asarray(pts_l, dtype=float)
    if pts_px.ndim != 3 or pts_px.shape[2] != 2:
        raise PoseInputError(f"refine_lm_batch: pts_px must have shape (F, N, 2); got {pts_px.shape}")
    for f in range(len(pts_px)):
        _check(pts_px[f], pts_l, K, 4, "refine_lm_batch")
    F = len(pts_px)
    if F == 0:
        return []
    # Starts, as in refine_lm: the four-point solution over all markers, then both IPPE solutions.
    Rs = np.tile(np.eye(3), (3, F, 1, 1))
    ps = np.zeros((3, F, 3))
    valid = np.zeros((3, F), bool)
    R4, p4, ok4 = _four_point_core(pts_px, pts_l, K)
    Rs[0], ps[0], valid[0] = R4, p4, ok4
    for f in range(F):
        _, rvecs, tvecs, _ = cv2.solvePnPGeneric(pts_l, pts_px[f], K, None, flags=cv2.SOLVEPNP_IPPE)
        for s, (rv, tv) in enumerate(zip(rvecs[:2], tvecs[:2]), 1):
            Rc, _ = cv2.Rodrigues(rv)
            Rs[s, f], ps[s, f], valid[s, f] = Rc.T, -Rc.T @ tv.ravel(), True
    ps[~valid] = (0.0, 0.0, -1.0)  # placeholders, dropped below
    R, p, cost = _lm_batch(Rs.reshape(-1, 3, 3).copy(), ps.reshape(-1, 3).copy(), np.tile(pts_px, (3, 1, 1)),
                           pts_l, K)
    cost = np.where(valid.ravel(), cost, np.inf).reshape(3, F)
    R, p = R.reshape(3, F, 3, 3), p.reshape(3, F, 3)
    best = np.zeros(F, int)
    for s in (1, 2):  # strictly lower cost than the best so far (an earlier start wins a tie)
        better = cost[s] < cost[best, range(F)] - 1e-12 * sigma_px**2  # refine_lm's 1e-12 on the weighted cost
        best = np.where(better, s, best)
    ok = np.isfinite(cost[best, range(F)])
    Rb, pb = R[best, range(F)], p[best, range(F)]
    covs = np.full((F, 6, 6), np.nan)
    if with_cov and ok.any():
        _, xc = _project_batch(Rb[ok], pb[ok], pts_l, K)
        J = _jacobian_batch(Rb[ok], pb[ok], pts_l, K, xc)
        covs[ok] = _second_order_mse(Rb[ok], pb[ok], pts_l, K, sigma_px, J)
    return [PoseSolution(Rb[f], pb[f], covs[f] if with_cov else _nan_cov(), _rms(Rb[f], pb[f], pts_px[f], pts_l, K),
                         "refine_lm") if ok[f] else None for f in range(F)]


#: The gravity-aided solve's `_gauss_newton` stops once a step would gain less than this (χ²): the pose is then within
#: 1.4·10⁻⁴ σ of the minimum (its closed-form start is within about 1 σ, and each step gains a factor 10²–10³).
_GA_DECREMENT_TOL = 1e-8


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
    sigma_px: float | np.ndarray,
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

    ``sigma_px`` is one σ for every point or each point's own (N,) px; ``tilt`` is required; ``names`` is ignored.
    """
    out = gravity_aided_cost(pts_px, pts_l, K, sigma_px, tilt=tilt, with_cov=with_cov)
    return None if out is None else out[0]


def gravity_aided_cost(
    pts_px: np.ndarray,
    pts_l: np.ndarray,
    K: np.ndarray,
    sigma_px: float | np.ndarray,
    *,
    tilt: TiltPrior | None = None,
    with_cov: bool = True,
) -> tuple[PoseSolution, float] | None:
    """`gravity_aided`, with the weighted cost ``Σ|zᵢ − π(x)|²/σᵢ² + r_gᵀ C_g⁻¹ r_g`` at its solution (χ²): its
    descent ends at the weighted minimum, so a caller that gates on the cost (`landsim.vision.pipeline`) takes it
    from here rather than evaluating it again."""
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
    # x_i = t_x + a q_ix − b q_iy ;  y_i = t_y + b q_ix + a q_iy: linear least squares in (a, b, t), in closed form.
    # About the centroids (q̄, X̄) the columns of a and b are orthogonal with equal norms Σ|q̃|², so
    # a = Σ q̃·X̃ / Σ|q̃|², b = Σ q̃ × X̃ / Σ|q̃|², t = X̄ − [[a, −b], [b, a]] q̄.
    qm, Xm = q.sum(axis=0) / len(q), pts_l[:, :2].sum(axis=0) / len(q)  # the means (np.mean sums and divides)
    qc, Xc = q - qm, pts_l[:, :2] - Xm
    sqq = float(np.vdot(qc, qc))
    (sxx, sxy), (syx, syy) = (qc.T @ Xc).tolist()  # s_jk = Σ q̃_j X̃_k
    if sqq <= 0.0:
        return None  # every marker on one ray
    a, b = (sxx + syy) / sqq, (sxy - syx) / sqq
    tx, ty = Xm[0] - (a * qm[0] - b * qm[1]), Xm[1] - (b * qm[0] + a * qm[1])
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
    R, p, info, cost = _gauss_newton(R0, p0, pts_px, pts_l, K, sigma_px, prior=(d, Ci),
                                     decrement_tol=_GA_DECREMENT_TOL)
    cov = np.linalg.inv(info) if with_cov else _nan_cov()  # posterior C = (JᵀJ/σ² + J_gᵀ C_g⁻¹ J_g)⁻¹
    return PoseSolution(R, p, cov, _rms(R, p, pts_px, pts_l, K), "gravity_aided", _read_only(Ci.copy())), cost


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
