"""Tests of vision.pose: exactness at zero noise, covariance calibration (NEES ~ χ²₆), CRLB sanity, input errors.

Fixture: the docs/pad_format.md pad (a = 1.5 m) and the the LED paper's §6 camera (fx = fy = 512 px, principal point at the centre).
Statistical tolerances are derived from the sampling distributions, never tuned: with N trials the mean of N χ²₆
values has σ = √(12/N), so the 99 % band is 6 ± 2.576 √(12/N); the ratio RMS / σ of N Gaussian errors has a
relative σ of 1/√(2N).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from landsim.core.camera import project, projection_jacobian
from landsim.core.frames import R_BC_DOWN
from landsim.core.rotations import euler_to_dcm, so3_exp
from landsim.vision.four_point import _four_point_core, _four_point_one, modified_four_point, modified_four_point_all
from landsim.vision.pose import PoseInputError, TiltPrior, crlb, nees, pose_error
from landsim.vision.refine import SOLVERS, gravity_aided, refine_lm

A_M = 1.5
LAYOUT = {"D": (0, 0), "A": (2, -2), "E": (2, 2), "C": (-2, 2), "G": (-2, -2), "B": (-1, 1), "F": (-1, -1),
          "X": (0, -2), "Y": (0, 2), "Z": (-1, 0)}
NAMES = list(LAYOUT)
PTS = np.array([[A_M * x, A_M * y, 0.0] for x, y in LAYOUT.values()])
K = np.array([[512.0, 0.0, 511.5], [0.0, 512.0, 383.5], [0.0, 0.0, 1.0]])
SIGMA = 0.5


def cam_pose(h: float, x: float = 0.0, y: float = 0.0, roll: float = 0.0, pitch: float = 2.0, yaw: float = 0.0):
    """(R_pad_cam, p_pad_cam) of a vehicle at height h (m) with ZYX attitude in degrees, LED paper camera mount."""
    R_wb = euler_to_dcm(math.radians(roll), math.radians(pitch), math.radians(yaw))
    return R_wb @ R_BC_DOWN, np.array([x, y, -h])


def true_tilt(R: np.ndarray, sigma_rad: float) -> TiltPrior:
    return TiltPrior(R.T @ np.array([0.0, 0.0, 1.0]), sigma_rad**2 * np.eye(2))


POSES = [
    cam_pose(5.0, 0.5, -0.3, 0, 2, 0),
    cam_pose(10.0, 3.0, 1.0, 4, -6, 35),
    cam_pose(30.0, -20.0, 0.0, 0, 2, 0),
    cam_pose(50.0, 2.0, 5.0, -3, 8, -120),
]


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


def test_paper_four_point_uses_only_a_c_e_g() -> None:
    R, p = POSES[1]
    rng = np.random.default_rng(1)
    uv = project(R, p, PTS, K) + rng.normal(0, SIGMA, (10, 2))
    sel = [NAMES.index(c) for c in "ACEG"]
    full = modified_four_point(uv, PTS, K, SIGMA, names=NAMES)
    four = modified_four_point(uv[sel], PTS[sel], K, SIGMA)
    assert np.allclose(full.R_pad_cam, four.R_pad_cam, atol=1e-14) and np.allclose(full.p_pad_cam, four.p_pad_cam)
    # Moving a marker the algorithm does not use changes nothing.
    uv2 = uv.copy()
    uv2[NAMES.index("B")] += 30.0
    again = modified_four_point(uv2, PTS, K, SIGMA, names=NAMES)
    assert np.array_equal(again.p_pad_cam, full.p_pad_cam)
    assert not np.allclose(modified_four_point_all(uv2, PTS, K, SIGMA).p_pad_cam,
                           modified_four_point_all(uv, PTS, K, SIGMA).p_pad_cam)


def test_batched_and_per_frame_four_point_are_the_same_algorithm() -> None:
    rng = np.random.default_rng(2)
    R, p = POSES[2]
    frames = project(R, p, PTS, K)[None] + rng.normal(0, SIGMA, (20, 10, 2))
    Rb, pb, ok = _four_point_core(frames, PTS, K)
    assert ok.all()
    for i in range(len(frames)):
        Ri, pi = _four_point_one(frames[i], PTS, K)
        # Same steps, different SVD routines (LAPACK vs OpenCV's Jacobi): agreement to round-off.
        assert np.allclose(Ri, Rb[i], atol=1e-10) and np.allclose(pi, pb[i], atol=1e-8)


def test_four_marker_dlt_matches_the_papers_12_row_matrix() -> None:
    """With exactly A, C, E, G the per-frame path stacks only the 8 independent rows of Eq. 22; the batched core
    stacks the paper's 12. Same null vector, so the same pose to round-off, also with noise."""
    rng = np.random.default_rng(5)
    sel = [NAMES.index(c) for c in "ACEG"]
    for R, p in POSES:
        frames = project(R, p, PTS[sel], K)[None] + rng.normal(0, SIGMA, (10, 4, 2))
        Rb, pb, ok = _four_point_core(frames, PTS[sel], K)
        assert ok.all()
        for i in range(len(frames)):
            Ri, pi = _four_point_one(frames[i], PTS[sel], K)
            # Round-off of two SVD routines on a matrix of condition ~1e3–1e5 (the far poses): ~1e-12 relative.
            assert np.allclose(Ri, Rb[i], atol=1e-10) and np.allclose(pi, pb[i], rtol=1e-9, atol=1e-9)


def test_four_point_checks_the_markers_it_uses() -> None:
    """The fast path validates lazily; bad values in A, C, E, G still raise, with either covariance setting."""
    R, p = POSES[1]
    uv = project(R, p, PTS, K)
    for with_cov in (False, True):
        for bad_px in (np.nan, np.inf):
            px = uv.copy()
            px[NAMES.index("C"), 0] = bad_px
            with pytest.raises(PoseInputError, match="non-finite"):
                modified_four_point(px, PTS, K, SIGMA, names=NAMES, with_cov=with_cov)
        for bad_z in (0.05, np.nan):
            off = PTS.copy()
            off[NAMES.index("G"), 2] = bad_z
            with pytest.raises(PoseInputError, match="z = 0"):
                modified_four_point(uv, off, K, SIGMA, names=NAMES, with_cov=with_cov)
            with pytest.raises(PoseInputError, match="z = 0"):
                refine_lm(uv, off, K, SIGMA)
    # A marker the algorithm does not read cannot spoil the result.
    px = uv.copy()
    px[NAMES.index("B")] = np.nan
    sol = modified_four_point(px, PTS, K, SIGMA, names=NAMES, with_cov=False)
    assert np.max(np.abs(pose_error(R, p, sol.R_pad_cam, sol.p_pad_cam))) < 1e-9


@pytest.mark.parametrize("skew", [0.0, 2.5])
def test_projection_jacobian_matches_finite_differences(skew: float) -> None:
    R, p = POSES[1]
    Ks = K.copy()
    Ks[0, 1] = skew  # the skew term enters ∂u/∂x_c: cover it
    uv, J = projection_jacobian(R, p, PTS, Ks)
    h = 1e-6
    Jn = np.zeros_like(J)
    for k in range(6):
        d = np.zeros(6)
        d[k] = h
        up = project(so3_exp(d[:3]) @ R, p + d[3:], PTS, Ks).ravel()
        d[k] = -h
        um = project(so3_exp(d[:3]) @ R, p + d[3:], PTS, Ks).ravel()
        Jn[:, k] = (up - um) / (2 * h)
    assert np.allclose(uv, project(R, p, PTS, Ks))
    assert np.allclose(J, Jn, rtol=1e-6, atol=1e-4)


def _trials(solver, R, p, n: int, seed: int, tilt_sigma: float | None = None):
    rng = np.random.default_rng(seed)
    uv = project(R, p, PTS, K)
    errs, ne, covs = [], [], []
    for _ in range(n):
        tilt = None
        if tilt_sigma is not None:
            eps = rng.normal(0, tilt_sigma, 2)
            # measured down = R_trueᵀ exp(−[ε]×) e_z (the TiltPrior convention)
            tilt = TiltPrior(R.T @ so3_exp(-np.array([eps[0], eps[1], 0.0])) @ np.array([0.0, 0.0, 1.0]),
                             tilt_sigma**2 * np.eye(2))
        sol = solver(uv + rng.normal(0, SIGMA, uv.shape), PTS, K, SIGMA, names=NAMES, tilt=tilt)
        errs.append(pose_error(R, p, sol.R_pad_cam, sol.p_pad_cam))
        ne.append(nees(sol, R, p))
        covs.append(sol.cov)
    return np.array(errs), np.array(ne), np.array(covs)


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


def test_four_point_on_four_markers_is_less_efficient_than_on_all() -> None:
    n = 200
    R, p = cam_pose(20.0, 0.0, 0.0, 0, 2, 0)
    bound = np.sqrt(np.diag(crlb(R, p, PTS, K, SIGMA)))
    e4, _, _ = _trials(modified_four_point, R, p, n, seed=12)
    ea, _, _ = _trials(modified_four_point_all, R, p, n, seed=12)
    rms4, rmsa = np.sqrt(np.mean(e4**2, 0)), np.sqrt(np.mean(ea**2, 0))
    # Bound: no unbiased solver beats the CRLB (allow 3.5 σ of sampling error), and 4 points give less than 10.
    assert np.all(rmsa / bound > 1 - 3.5 / math.sqrt(2 * n))
    assert np.sum(rms4) > np.sum(rmsa)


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


def test_tilt_prior_forms_agree() -> None:
    R, p = POSES[1]
    rng = np.random.default_rng(3)
    uv = project(R, p, PTS, K) + rng.normal(0, SIGMA, (10, 2))
    d = R.T @ so3_exp(np.array([0.002, -0.001, 0.0])) @ np.array([0.0, 0.0, 1.0])
    s = 0.003
    a = gravity_aided(uv, PTS, K, SIGMA, tilt=TiltPrior(d, s**2 * np.eye(2)))
    # The same isotropic prior as a 3×3 covariance of down_cam: σ² (I − d dᵀ) (tangent to the sphere).
    b = gravity_aided(uv, PTS, K, SIGMA, tilt=TiltPrior(d, s**2 * (np.eye(3) - np.outer(d, d))))
    assert np.allclose(a.p_pad_cam, b.p_pad_cam, atol=1e-6) and np.allclose(a.cov, b.cov, rtol=1e-3)
    # from_ahrs: the same down vector from a body attitude.
    R_wb = R @ R_BC_DOWN.T
    pr = TiltPrior.from_ahrs(R_wb, s)
    assert np.allclose(pr.down_cam, R.T @ np.array([0.0, 0.0, 1.0])) and np.allclose(pr.cov, s**2 * np.eye(2))


def test_crlb_scales_with_sigma_and_grows_with_range() -> None:
    R, p = cam_pose(10.0)
    c1 = crlb(R, p, PTS, K, 0.5)
    assert np.allclose(crlb(R, p, PTS, K, 1.0), 4 * c1)
    sd = [np.sqrt(np.diag(crlb(*cam_pose(h), PTS, K, 0.5))) for h in (5, 10, 20, 40)]
    assert all(np.all(b > a) for a, b in zip(sd, sd[1:]))


def test_bad_input_raises_clear_errors() -> None:
    R, p = POSES[0]
    uv = project(R, p, PTS, K)
    with pytest.raises(PoseInputError, match="at least 4"):
        refine_lm(uv[:3], PTS[:3], K, SIGMA)
    with pytest.raises(PoseInputError, match="shape"):
        refine_lm(uv, PTS[:5], K, SIGMA)
    bad = PTS.copy()
    bad[0, 2] = 0.1
    with pytest.raises(PoseInputError, match="z = 0"):
        modified_four_point_all(uv, bad, K, SIGMA)
    nan = uv.copy()
    nan[2, 1] = np.nan
    with pytest.raises(PoseInputError, match="non-finite"):
        modified_four_point_all(nan, PTS, K, SIGMA)
    with pytest.raises(PoseInputError, match="A, C, E, G"):
        modified_four_point(uv[1:], PTS[1:], K, SIGMA, names=[n for n in NAMES if n != "A"])
    with pytest.raises(PoseInputError, match="names"):
        modified_four_point(uv, PTS, K, SIGMA)
    with pytest.raises(PoseInputError, match="tilt"):
        gravity_aided(uv, PTS, K, SIGMA)
    with pytest.raises(PoseInputError, match="not observable"):
        crlb(R, p, np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]]), K, SIGMA)


def test_with_cov_false_gives_the_same_pose() -> None:
    R, p = POSES[2]
    rng = np.random.default_rng(4)
    uv = project(R, p, PTS, K) + rng.normal(0, SIGMA, (10, 2))
    for name, fn in SOLVERS.items():
        a = fn(uv, PTS, K, SIGMA, names=NAMES, tilt=true_tilt(R, 0.0035))
        b = fn(uv, PTS, K, SIGMA, names=NAMES, tilt=true_tilt(R, 0.0035), with_cov=False)
        assert np.allclose(a.R_pad_cam, b.R_pad_cam, atol=1e-9) and np.allclose(a.p_pad_cam, b.p_pad_cam, atol=1e-7)
        assert np.all(np.isnan(b.cov))
