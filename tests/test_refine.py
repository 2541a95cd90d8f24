"""Tests of landsim.vision.refine: the closed-loop solvers, and every solver's exactness and covariance calibration (SOLVERS).

Statistical tolerances are derived from the sampling distributions, never tuned: with N trials the mean of N χ²₆
values has σ = √(12/N), so the 99 % band is 6 ± 2.576 √(12/N); the ratio RMS / σ of N Gaussian errors has a
relative σ of 1/√(2N).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from pose_fixtures import NAMES, POSES, PTS, SIGMA, K, _trials, cam_pose, true_tilt
from scipy import stats

from landsim.core.camera import project
from landsim.core.rotations import so3_exp
from landsim.vision.pose import TiltPrior, crlb, pose_error
from landsim.vision.refine import SOLVERS, gravity_aided, ml_mse, refine_lm, refine_lm_batch


@pytest.mark.parametrize("name", list(SOLVERS))
@pytest.mark.parametrize("k", range(len(POSES)))
def test_every_solver_is_exact_at_zero_noise(name: str, k: int) -> None:
    R, p = POSES[k]
    uv = project(R, p, PTS, K)
    sol = SOLVERS[name](uv, PTS, K, SIGMA, names=NAMES, tilt=true_tilt(R, 0.0035))
    assert sol is not None and sol.solver == name
    e = pose_error(R, p, sol.R_pad_cam, sol.p_pad_cam)
    # 1e-9 rad and m: floating-point round-off through an SVD of a 30×9 matrix is ~1e-12 relative at 50 m.
    assert np.max(np.abs(e)) < 1e-9
    assert sol.reproj_rms_px < 1e-8
    assert np.allclose(sol.R_pad_cam.T @ sol.R_pad_cam, np.eye(3), atol=1e-12)
    assert sol.cov.shape == (6, 6) and np.all(np.isfinite(sol.cov))
    assert np.allclose(sol.cov, sol.cov.T, rtol=1e-6, atol=1e-18)
    assert np.all(np.linalg.eigvalsh(0.5 * (sol.cov + sol.cov.T)) > 0)


@pytest.mark.parametrize("name", ["refine_lm", "modified_four_point", "modified_four_point_all", "pnp_sqpnp",
                                  "gravity_aided"])
def test_covariance_is_calibrated(name: str) -> None:
    """NEES of N noisy solves at 10 m follows χ² with 6 dof: mean in the 99 % band, KS test not rejected at 1 %."""
    n = 250
    R, p = cam_pose(10.0, 2.0, -1.0, 3, 2, 20)
    tilt_sigma = math.radians(0.2) if name == "gravity_aided" else None
    _, ne, _ = _trials(SOLVERS[name], R, p, n, seed=10, tilt_sigma=tilt_sigma)
    half_band = 2.576 * math.sqrt(12.0 / n)
    assert abs(ne.mean() - 6.0) < half_band, ne.mean()
    assert stats.kstest(ne, stats.chi2(6).cdf).pvalue > 0.01


def test_refined_solver_reaches_the_crlb() -> None:
    """At 10 m the LM solver's RMS error per component is √CRLB within sampling error, and its reported covariance
    is the bound."""
    n = 300
    R, p = cam_pose(10.0, 1.0, 0.5, 0, 2, 0)
    bound = crlb(R, p, PTS, K, SIGMA)
    errs, _, covs = _trials(refine_lm, R, p, n, seed=11)
    eff = np.sqrt(np.mean(errs**2, axis=0)) / np.sqrt(np.diag(bound))
    # Relative σ of an RMS over n Gaussian samples is 1/√(2n) = 4.1 %; 3.5 σ each side.
    tol = 3.5 / math.sqrt(2 * n)
    assert np.all(np.abs(eff - 1.0) < tol), eff
    # At 10 m the covariance at the estimate differs from the bound at the truth by O(error/range) only.
    assert np.allclose(np.mean(covs, axis=0), bound, rtol=0.05, atol=1e-12)


def test_gravity_aided_beats_vision_alone_at_30_m() -> None:
    n = 150
    # Over the pad centre, where vision alone is weakest (the tilt is seen only through second-order perspective).
    R, p = cam_pose(30.0, 0.0, 0.0, 0, 2, 0)
    sig_t = math.radians(0.2)
    eg, _, _ = _trials(gravity_aided, R, p, n, seed=13, tilt_sigma=sig_t)
    el, _, _ = _trials(refine_lm, R, p, n, seed=13)
    rms_g = np.sqrt(np.mean(np.sum(eg[:, 3:] ** 2, 1)))
    rms_l = np.sqrt(np.mean(np.sum(el[:, 3:] ** 2, 1)))
    # A tilt error ε moves the camera on the sphere around the pad by |p| ε; two axes of σ_t each, plus a little
    # from the pixel noise: rms ≈ |p| σ_t √2 ≈ 0.16 m. Allow +40 % (sampling and the yaw/pixel terms).
    assert rms_g < 1.4 * np.linalg.norm(p) * sig_t * math.sqrt(2)
    # Vision alone: √(2 σ_px² + σ_pz²) of the CRLB ≈ 1.7 m here (docs/metrics.md), so ≥ 5× is a loose floor.
    assert rms_l > 5 * rms_g


@pytest.mark.parametrize("h", [5.0, 12.0, 25.0])
def test_gravity_aided_prior_error_moves_the_solution_by_cov_times_tilt_info(h: float) -> None:
    # Noise-free pixels and a prior whose down vector is off by ε: to first order the solution error is −B ε with
    # B = cov[:, :2] · tilt_info (the normal equations in gravity_aided's docstring). The remainder is second order
    # in the angles: |ε|² h in position (≤ (0.01 rad)² · 25 m = 2.5 mm here) and |ε|² in angle, plus the change of B
    # across the solution shift (a few % of the first-order term); the bound is 3 % of it plus |ε|² max(h, 1).
    R, p = cam_pose(h, 1.0, -0.5, 3, -4, 30)
    uv = project(R, p, PTS, K)
    s = math.radians(3.0)
    for eps in (np.array([0.004, -0.007]), np.array([-0.01, 0.002])):
        d = R.T @ so3_exp(-np.array([eps[0], eps[1], 0.0])) @ np.array([0.0, 0.0, 1.0])
        sol = gravity_aided(uv, PTS, K, SIGMA, tilt=TiltPrior(d, s**2 * np.eye(2)))
        assert sol.tilt_info is not None and np.allclose(sol.tilt_info, np.eye(2) / s**2)
        e = pose_error(R, p, sol.R_pad_cam, sol.p_pad_cam)
        first_order = -sol.cov[:, :2] @ sol.tilt_info @ eps
        assert np.all(np.abs(e - first_order) <= 0.03 * np.abs(first_order) + float(eps @ eps) * max(h, 1.0)), (e, first_order)
    # Solvers without a prior report none.
    assert refine_lm(uv, PTS, K, SIGMA).tilt_info is None


def test_with_cov_false_gives_the_same_pose() -> None:
    R, p = POSES[2]
    rng = np.random.default_rng(4)
    uv = project(R, p, PTS, K) + rng.normal(0, SIGMA, (10, 2))
    for name, fn in SOLVERS.items():
        a = fn(uv, PTS, K, SIGMA, names=NAMES, tilt=true_tilt(R, 0.0035))
        b = fn(uv, PTS, K, SIGMA, names=NAMES, tilt=true_tilt(R, 0.0035), with_cov=False)
        assert np.allclose(a.R_pad_cam, b.R_pad_cam, atol=1e-9) and np.allclose(a.p_pad_cam, b.p_pad_cam, atol=1e-7)
        assert np.all(np.isnan(b.cov))


@pytest.mark.parametrize("h,x,y,roll,pitch,yaw", [(5.0, 0.5, -0.3, 0, 2, 0), (30.0, 0.0, 0.0, 0, 2, 0),
                                                  (50.0, 2.0, 5.0, -3, 8, -120)])
def test_refine_lm_batch_is_refine_lm(h: float, x: float, y: float, roll: float, pitch: float, yaw: float) -> None:
    """The vectorised solver returns refine_lm's solution and covariance frame by frame. Both stop when a step changes
    the cost by 1e-12 relative; along the flat tilt/position valley at 50 m that leaves the two within ~1e-4 m of
    each other (6e-5 m measured over 500 frames), far below the bound (metres there)."""
    R, p = cam_pose(h, x, y, roll, pitch, yaw)
    uv = project(R, p, PTS, K)
    Z = uv[None] + np.random.default_rng(21).normal(0, SIGMA, (12, *uv.shape))
    batch = refine_lm_batch(Z, PTS, K, SIGMA)
    for z, b in zip(Z, batch):
        a = refine_lm(z, PTS, K, SIGMA)
        d = pose_error(a.R_pad_cam, a.p_pad_cam, b.R_pad_cam, b.p_pad_cam)
        assert np.all(np.abs(d[:3]) < 1e-5) and np.all(np.abs(d[3:]) < 1e-3), d
        scale = np.sqrt(np.outer(np.diag(a.cov), np.diag(a.cov)))  # compare entries against σ_i σ_j
        assert np.all(np.abs(a.cov - b.cov) <= 1e-3 * scale)
        assert abs(a.reproj_rms_px - b.reproj_rms_px) < 1e-9
    assert [s.solver for s in batch] == ["refine_lm"] * len(Z)


def test_second_order_covariance_is_consistent_at_30_m() -> None:
    """Over the pad at 30 m the first-order covariance misses the curvature of the tilt/position valley (the camera
    swings on a sphere about the pad, height r cos|ε|): the height is biased by ≈ −0.07 m against σ_pz ≈ 0.09 m.
    The second-order MSE of `ml_mse` predicts that bias and the height RMS, and refine_lm's covariance (the same MSE
    at its solution) gives a mean NEES of 6. Tolerances: 3 standard errors of each sample statistic, taken from the
    sample itself (the errors are not Gaussian, so σ/√N of a Gaussian would not do)."""
    n = 200
    R, p = cam_pose(30.0, 0.0, 0.0, 0, 2, 0)
    uv = project(R, p, PTS, K)
    Z = uv[None] + np.random.default_rng(30).normal(0, SIGMA, (n, *uv.shape))
    sols = refine_lm_batch(Z, PTS, K, SIGMA)
    E = np.array([pose_error(R, p, s.R_pad_cam, s.p_pad_cam) for s in sols])
    M, bias = ml_mse(R, p, PTS, K, SIGMA)
    se = E[:, 5].std() / math.sqrt(n)
    assert abs(E[:, 5].mean() - bias[5]) < 3 * se and bias[5] < -0.05, (E[:, 5].mean(), bias[5])
    sq = E[:, 5] ** 2
    assert abs(sq.mean() - M[5, 5]) < 3 * sq.std() / math.sqrt(n), (sq.mean(), M[5, 5])
    ne = np.array([e @ np.linalg.solve(s.cov, e) for e, s in zip(E, sols)])
    assert abs(ne.mean() - 6.0) < 3 * ne.std() / math.sqrt(n), ne.mean()
    # The first-order covariance σ²(JᵀJ)⁻¹ at the solution is too small there: its NEES is above that band.
    lin = np.array([e @ np.linalg.solve(crlb(s.R_pad_cam, s.p_pad_cam, PTS, K, SIGMA), e) for e, s in zip(E, sols)])
    assert lin.mean() > 6.0 + 3 * ne.std() / math.sqrt(n), lin.mean()
