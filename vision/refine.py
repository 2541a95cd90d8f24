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
from landsim.vision.four_point import modified_four_point, modified_four_point_all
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
