"""The kinematic vehicle (vehicle/kinematic.py): the prescribed trajectory, its held attitude, its specific force and
its clock. Everything here is exact (no noise), so the tolerances are floating-point rounding."""
import math

import numpy as np
import pytest

from landsim.core.frames import G0
from landsim.core.rotations import euler_to_quat, quat_to_dcm, quat_to_euler
from landsim.vehicle.kinematic import KinematicVehicle, Waypoint

DT = 1.0 / 400.0  # the default physics rate (`[rates] physics_hz`), the step the loop gives this vehicle

# Two legs and a hover: north at 5 m/s, then east at 2 m/s while descending at 2 m/s, then hold the last point.
RPY0 = (0.0, math.radians(2.0), 0.0)
RPY1 = (math.radians(-3.0), math.radians(1.0), math.radians(40.0))
RPY2 = (math.radians(4.0), math.radians(-5.0), math.radians(-120.0))
WAYPOINTS = [
    Waypoint(0.0, (0.0, 0.0, -30.0), RPY0),
    Waypoint(2.0, (10.0, 0.0, -30.0), RPY1),
    Waypoint(5.0, (10.0, 6.0, -24.0), RPY2),
]


def test_position_is_linear_between_waypoints_and_holds_after_the_last():
    kv = KinematicVehicle(WAYPOINTS, DT)
    assert kv.t == 0.0 and kv.t_end == 5.0
    # Hand-interpolated: leg 0 is 10 m north in 2 s, leg 1 is 6 m east and 6 m up in 3 s.
    for t, p, v in [
        (0.0, (0.0, 0.0, -30.0), (5.0, 0.0, 0.0)),
        (1.0, (5.0, 0.0, -30.0), (5.0, 0.0, 0.0)),
        (1.75, (8.75, 0.0, -30.0), (5.0, 0.0, 0.0)),
        (3.5, (10.0, 3.0, -27.0), (0.0, 2.0, 2.0)),
        (5.0, (10.0, 6.0, -24.0), (0.0, 0.0, 0.0)),
        (9.0, (10.0, 6.0, -24.0), (0.0, 0.0, 0.0)),
    ]:
        s = kv.state_at(t)
        np.testing.assert_allclose(s.p_w, p, atol=1e-12, err_msg=f"t={t}")
        np.testing.assert_allclose(s.v_w, v, atol=1e-12, err_msg=f"t={t}")
        assert s.t == t
        assert s.height_m == pytest.approx(-p[2], abs=1e-12)
        assert s.on_ground is False
    # The position is continuous across a waypoint (no jump from one leg's formula to the next).
    np.testing.assert_allclose(kv.state_at(2.0 - 1e-9).p_w, kv.state_at(2.0 + 1e-9).p_w, atol=1e-8)
    with pytest.raises(ValueError):
        KinematicVehicle([], DT)
    with pytest.raises(ValueError):
        KinematicVehicle([Waypoint(0.0, (0, 0, -1)), Waypoint(0.0, (1, 0, -1))], DT)


def test_attitude_is_held_from_each_waypoint_to_the_next():
    kv = KinematicVehicle(WAYPOINTS, DT)
    for t, rpy in [(0.0, RPY0), (1.999, RPY0), (2.0, RPY1), (4.9, RPY1), (5.0, RPY2), (8.0, RPY2)]:
        s = kv.state_at(t)
        np.testing.assert_allclose(s.q_wb, euler_to_quat(*rpy), atol=1e-12, err_msg=f"t={t}")
        np.testing.assert_allclose(quat_to_euler(s.q_wb), rpy, atol=1e-12)
        np.testing.assert_allclose(s.omega_b, 0.0)  # piecewise-constant attitude: no rates
    kv.advance(round(3.0 / DT))  # mid leg 1: the current-time accessors read the same held attitude
    assert kv.true_yaw() == pytest.approx(RPY1[2], abs=1e-12)
    assert kv.body_rates() == (0.0, 0.0, 0.0)


def test_specific_force_is_gravity_seen_in_the_body_at_constant_velocity():
    kv = KinematicVehicle(WAYPOINTS, DT)
    g_w = np.array([0.0, 0.0, G0])
    for t, rpy in [(1.0, RPY0), (3.0, RPY1), (6.0, RPY2)]:
        s = kv.state_at(t)
        R = quat_to_dcm(euler_to_quat(*rpy))
        # Zero acceleration: the accelerometer reads f = Rᵀ(a − g) = −Rᵀ g, of norm g, "up" in the world.
        np.testing.assert_allclose(s.f_b, R.T @ -g_w, atol=1e-12)
        np.testing.assert_allclose(s.R_wb @ s.f_b, [0.0, 0.0, -G0], atol=1e-12)
        assert np.linalg.norm(s.f_b) == pytest.approx(G0, rel=1e-12)
    # Level flight (leg 0, pitch 2°): the body x axis sees +g sin θ, the body z axis −g cos θ.
    f = kv.state_at(1.0).f_b
    np.testing.assert_allclose(f, [G0 * math.sin(RPY0[1]), 0.0, -G0 * math.cos(RPY0[1])], atol=1e-12)
    # `advance` averages the specific force over its steps; inside one leg that is the leg's constant value.
    kv2 = KinematicVehicle(WAYPOINTS, DT)
    f_mean, rates, low = kv2.advance(40)
    np.testing.assert_allclose(f_mean, kv.state_at(0.05).f_b, atol=1e-12)
    assert rates == (0.0, 0.0, 0.0) and not low  # 30 m up: far from the ground
    assert kv2.wind_row() == [0.0, 0.0, 0.0]


def test_clock_advances_by_the_step_and_the_truth_row_follows_it():
    kv = KinematicVehicle(WAYPOINTS, DT)
    kv.set_rotor_commands([1.0, 1.0, 1.0, 1.0])  # ignored: the path is prescribed
    n = 300
    kv.advance(n)
    assert kv.t == pytest.approx(n * DT, abs=1e-12)
    row = kv.truth_row()
    assert len(row) == 10
    np.testing.assert_allclose(row[:3], [5.0 * n * DT, 0.0, -30.0], atol=1e-9)
    np.testing.assert_allclose(row[3:6], [5.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(row[6:], euler_to_quat(*RPY0), atol=1e-12)
    assert kv.v_down() == 0.0


def test_stepping_to_a_waypoint_time_reaches_that_waypoint():
    # The loop's clock is the tick count times the step (sim/loop.py: t = j·dt_imu). After the number of steps that
    # reaches a waypoint's time, the vehicle is at that waypoint and flies its attitude ("held from here on"); after
    # the last one it hovers. Exact: every quantity compared here is a waypoint constant.
    kv = KinematicVehicle(WAYPOINTS, DT)
    done = 0
    for wp, v_after in [(WAYPOINTS[1], (0.0, 2.0, 2.0)), (WAYPOINTS[2], (0.0, 0.0, 0.0))]:
        n = round(wp.t / DT) - done
        kv.advance(n)
        done += n
        s = kv.state()
        np.testing.assert_allclose(s.q_wb, euler_to_quat(*wp.rpy), atol=1e-12,
                                   err_msg=f"at the step of t = {wp.t} s (vehicle clock {kv.t!r})")
        np.testing.assert_allclose(s.v_w, v_after, atol=1e-12)
        np.testing.assert_allclose(s.p_w, wp.p_w, atol=1e-9)
