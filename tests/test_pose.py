"""Tests of landsim.vision.pose: errors, the CRLB, the tilt prior and input checks.

Statistical tolerances are derived from the sampling distributions, never tuned: with N trials the mean of N χ²₆
values has σ = √(12/N), so the 99 % band is 6 ± 2.576 √(12/N); the ratio RMS / σ of N Gaussian errors has a
relative σ of 1/√(2N).
"""
from __future__ import annotations

import numpy as np
import pytest
from pose_fixtures import NAMES, POSES, PTS, SIGMA, K, cam_pose

from landsim.core.camera import project, projection_jacobian
from landsim.core.frames import R_BC_DOWN
from landsim.core.rotations import so3_exp
from landsim.vision.four_point import modified_four_point, modified_four_point_all
from landsim.vision.pose import PoseInputError, TiltPrior, crlb
from landsim.vision.refine import gravity_aided, refine_lm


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
