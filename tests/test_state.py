"""The true vehicle state (vehicle/state.py): its attitude matrix and its height. Exact, so the tolerances are
floating-point rounding."""
import dataclasses
import math

import numpy as np
import pytest

from landsim.core.rotations import euler_to_quat, quat_to_dcm
from landsim.vehicle.state import VehicleState


def _state(q_wb, p_w=(0.0, 0.0, -10.0)):
    return VehicleState(1.5, np.array(p_w, float), np.zeros(3), np.asarray(q_wb, float), np.zeros(3),
                        np.array([0.0, 0.0, -9.81]), False)


def test_R_wb_is_the_rotation_of_the_quaternion():
    rng = np.random.default_rng(4)
    for _ in range(50):
        q = rng.standard_normal(4)
        q /= np.linalg.norm(q)
        R = _state(q).R_wb
        np.testing.assert_allclose(R, quat_to_dcm(q), atol=1e-15)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
        # The same rotation from −q: a quaternion and its negative are one attitude.
        np.testing.assert_allclose(_state(-q).R_wb, R, atol=1e-15)


def test_R_wb_turns_body_vectors_into_ned_world_vectors():
    # Yaw 90° (heading east): the nose (body x) points east (world y), the right wing (body y) south (−x).
    s = _state([math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)])
    np.testing.assert_allclose(s.R_wb @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(s.R_wb @ [0, 1, 0], [-1, 0, 0], atol=1e-15)
    # Pitch 10° nose up: the nose points north and up, i.e. a negative world z (NED, z down).
    th = math.radians(10.0)
    s = _state(euler_to_quat(0.0, th, 0.0))
    np.testing.assert_allclose(s.R_wb @ [1, 0, 0], [math.cos(th), 0.0, -math.sin(th)], atol=1e-15)
    # Roll 20° right wing down: the right wing points east and down (positive z).
    ph = math.radians(20.0)
    s = _state(euler_to_quat(ph, 0.0, 0.0))
    np.testing.assert_allclose(s.R_wb @ [0, 1, 0], [0.0, math.cos(ph), math.sin(ph)], atol=1e-15)


def test_height_is_minus_the_ned_z():
    assert _state([1, 0, 0, 0], (3.0, -4.0, -12.5)).height_m == 12.5  # 12.5 m above the ground plane
    assert _state([1, 0, 0, 0], (0.0, 0.0, 0.0)).height_m == 0.0
    assert _state([1, 0, 0, 0], (0.0, 0.0, 0.2)).height_m == pytest.approx(-0.2)  # below the ground: negative
    assert isinstance(_state([1, 0, 0, 0]).height_m, float)


def test_state_is_frozen():
    s = _state([1, 0, 0, 0])
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.t = 2.0  # type: ignore[misc]
    with pytest.raises((AttributeError, TypeError)):
        s.extra = 1  # slots: no new attributes  # type: ignore[attr-defined]
