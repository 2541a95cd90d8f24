import math

import numpy as np
import pytest

from landsim.core.rotations import (
    attitude_error,
    dcm_to_quat,
    euler_to_dcm,
    euler_to_quat,
    quat_mul,
    quat_to_dcm,
    quat_to_euler,
    rot_z,
    skew,
    so3_exp,
    so3_exp_rows,
    so3_log,
)


@pytest.mark.parametrize("rpy", [(0.1, -0.2, 0.3), (0.0, 0.0, 3.0), (-1.0, 0.5, -2.5), (0.3, 1.4, 0.2)])
def test_euler_quaternion_dcm_round_trip(rpy):
    q = euler_to_quat(*rpy)
    assert np.linalg.norm(q) == pytest.approx(1.0)
    np.testing.assert_allclose(quat_to_euler(q), rpy, atol=1e-12)
    R = quat_to_dcm(q)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(quat_to_dcm(dcm_to_quat(R)), R, atol=1e-12)


def test_zyx_convention_matches_the_product_of_elementary_rotations():
    r, p, y = 0.2, -0.4, 1.1
    Rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    Ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    np.testing.assert_allclose(euler_to_dcm(r, p, y), rot_z(y) @ Ry @ Rx, atol=1e-12)


def test_quaternion_product_composes_rotations():
    a, b = euler_to_quat(0.1, 0.2, 0.3), euler_to_quat(-0.5, 0.1, 2.0)
    np.testing.assert_allclose(quat_to_dcm(quat_mul(a, b)), quat_to_dcm(a) @ quat_to_dcm(b), atol=1e-12)


@pytest.mark.parametrize("phi", [np.array([1e-9, 0, 0]), np.array([0.3, -0.2, 0.1]), np.array([0.0, 3.1, 0.0])])
def test_so3_exp_log_inverse(phi):
    np.testing.assert_allclose(so3_log(so3_exp(phi)), phi, atol=1e-7)


@pytest.mark.parametrize("phi", [np.zeros(3), np.array([1e-9, 0, 0]), np.array([0.3, -0.2, 0.1]), np.array([0.0, 3.1, 0.0])])
def test_so3_exp_is_the_matrix_exponential_and_its_rows_form_the_same(phi):
    # Rodrigues' formula in scalars against the series exp(A) = Σ Aᵏ/k! (converged to round-off at |φ| ≤ π)
    A = skew(phi)
    E, term = np.eye(3), np.eye(3)
    for k in range(1, 40):
        term = term @ A / k
        E = E + term
    np.testing.assert_allclose(so3_exp(phi), E, atol=1e-13)
    assert np.array_equal(np.array(so3_exp_rows(*phi.tolist())).reshape(3, 3), so3_exp(phi))


def test_attitude_error_small_angle_vector():
    R = euler_to_dcm(0.1, 0.2, 0.3)
    d = np.array([0.01, -0.02, 0.005])
    ang, vec = attitude_error(R, R @ so3_exp(d))
    np.testing.assert_allclose(vec, d, atol=1e-12)
    assert ang == pytest.approx(np.linalg.norm(d))
