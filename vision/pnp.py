"""OpenCV's pose solvers as baselines: homography decomposition, IPPE and SQPnP (signatures of `landsim.vision.pose`)."""
from __future__ import annotations

from collections.abc import Callable, Sequence

import cv2
import numpy as np

from landsim.core.rotations import so3_exp
from landsim.vision.four_point import _dlt
from landsim.vision.pose import (
    _N,
    PoseSolution,
    TiltPrior,
    _check,
    _fd_cov,
    _nan_cov,
    _rms,
)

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
