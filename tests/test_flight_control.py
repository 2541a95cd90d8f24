"""Closed-loop behaviour of the cascaded controller on the real JSBSim airframe."""
import math

import numpy as np
import pytest

from landsim.airframes.airframe import load_airframe
from landsim.controller.config import ControlConfig, limits_for
from landsim.controller.flight_control import FlightController, Limits, _attitude_from_thrust
from landsim.controller.tuning import design_gains
from landsim.core.messages import Setpoint
from landsim.core.rotations import euler_to_quat, quat_to_dcm
from landsim.guidance.state_machine import HoldGuidance
from landsim.sensors.navigation import ImuConfig
from landsim.sim.loop import Trial

STILL_AIR_HOVER = """
[scenario]
name = "test-hover"
duration_s = 25.0
seed = 3
[start]
position_m = [0.0, 0.0, -10.0]
[guidance]
mode = "hold"
# An RTK-grade fix (2 cm white, no drift): what is left of the hold error is the controller's.
[gps]
noise_h = 0.02
noise_v = 0.02
drift_h = 0.0
drift_v = 0.0
vel_noise = 0.02
"""


def test_hover_holds_height_and_position_within_10_cm(make_scenario):
    res = Trial(make_scenario(STILL_AIR_HOVER)).run()
    tr = res.trace
    window = (tr.t >= 10.0) & (tr.t <= 20.0)
    err = tr.p_true[window] - np.array([0.0, 0.0, -10.0])
    assert np.abs(err[:, :2]).max() < 0.1
    assert np.abs(err[:, 2]).max() < 0.1


def test_2m_position_step_overshoots_less_than_10_percent(make_scenario):
    sc = make_scenario(STILL_AIR_HOVER)
    trial = Trial(sc)
    trial.guidance = HoldGuidance((2.0, 0.0, -10.0), 0.0)  # a step of the position setpoint at t = 0
    tr = trial.run().trace
    x = tr.p_true[:, 0]
    assert (x.max() - 2.0) / 2.0 < 0.10
    assert abs(x[-1] - 2.0) < 0.1  # settled at the target
    assert np.abs(tr.p_true[:, 2] + 10.0).max() < 0.3  # height held through the manoeuvre


def test_thrust_vector_attitude():
    q = np.array(_attitude_from_thrust(2.0, -1.0, -14.0, 0.7))
    R = quat_to_dcm(q)
    f = np.array([2.0, -1.0, -14.0])
    np.testing.assert_allclose(R[:, 2], -f / np.linalg.norm(f), atol=1e-12)
    assert math.atan2(R[1, 0], R[0, 0]) == pytest.approx(0.7, abs=0.02)


def _controller(limits: Limits | None = None):
    af = load_airframe("quad_x")
    return FlightController(af, design_gains("quad_x").gains, limits or Limits(), 9.81), af


def _airframe_limits() -> Limits:
    """The [control] defaults on the quad: 45° of tilt, 5.9 m/s² of wind-holding authority, a 3 m/s² cap."""
    return limits_for(ControlConfig(), load_airframe("quad_x"), 9.81)


def test_hover_mix_is_equal_rotors_at_hover_command():
    c, af = _controller()
    c.update_outer((0, 0, -10), (0, 0, 0), (1, 0, 0, 0), Setpoint("position", (0, 0, -10)), 0.02)
    u = c.update_inner((1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.005)
    from landsim.airframes.airframe import hover_command

    np.testing.assert_allclose(u, hover_command(af, 9.81), rtol=1e-9)


def test_saturation_and_anti_windup():
    c, af = _controller()
    # A huge position error: speed and tilt limits hold, and the velocity integrators stop at their authority.
    for _ in range(500):
        c.update_outer((0, 0, -10), (0, 0, 0), (1, 0, 0, 0), Setpoint("position", (500, 0, -10)), 0.02)
    R = quat_to_dcm(np.array(c._q_sp))
    tilt = math.acos(R[2, 2])
    assert tilt <= Limits().tilt + 1e-9
    assert max(abs(v) for v in c._vi) <= Limits().integ_a + 1e-12
    # A demand beyond what the rotors can give: yaw is given up before roll, commands stay in [0, 1], and the
    # rate integrators freeze while saturated.
    u = np.array(c._mixer(25.0, 0.8, 0.0, 0.3))
    assert c._saturated and ((0.0 <= u) & (u <= 1.0)).all()
    t = af.kT * (u * af.omega_max) ** 2
    wrench = af.allocation @ t
    assert wrench[1] == pytest.approx(0.8, rel=1e-6)  # roll torque kept
    assert abs(wrench[3]) < 1e-9  # yaw torque dropped
    ri = c._ri
    c.update_inner((1.0, 0.0, 0.0, 0.0), (0.5, 0.0, 0.0), 0.005)
    assert c._ri == ri


def test_disarm_stops_the_rotors():
    c, _ = _controller()
    c.update_outer((0, 0, 0), (0, 0, 0), (1, 0, 0, 0), Setpoint("disarm"), 0.02)
    assert c.update_inner((1, 0, 0, 0), (0, 0, 0), 0.005) == [0.0] * 4


def _fly_point_mass(c, sp, d_w, seconds, p=(0.0, 0.0), v=(0.0, 0.0), dt=0.02, each=None):
    """Fly the outer loop on a point mass whose attitude follows the command at once: v̇ = a_thrust + d (m/s²), the
    height held. Returns the final position and velocity; ``each(c, p, v)`` is called every step."""
    p, v, q = list(p), list(v), [1.0, 0.0, 0.0, 0.0]
    for _ in range(round(seconds / dt)):
        c.update_outer((p[0], p[1], -10.0), (v[0], v[1], 0.0), q, sp, dt)
        q = c._q_sp
        R = quat_to_dcm(np.array(q))
        a = -c._thrust / c.af.mass * R[:2, 2] + np.asarray(d_w)  # a = −(T/m) z_b + d
        v = [v[0] + a[0] * dt, v[1] + a[1] * dt]
        p = [p[0] + v[0] * dt, p[1] + v[1] * dt]
        if each is not None:
            each(c, p, v)
    return p, v


def test_a_wind_beyond_the_acceleration_cap_but_within_the_tilt_is_held():
    # 4.5 m/s² of wind: more than the 3 m/s² acceleration cap, within the 5.9 m/s² wind-holding authority of 45° of
    # tilt. The integrator must take it up (and raise the cap with it) and the vehicle come back to its hold point,
    # not drift downwind with a clipped command and a frozen integrator.
    lim = _airframe_limits()
    c, _ = _controller(lim)
    assert lim.a_xy < 4.5 < lim.integ_a
    p, v = _fly_point_mass(c, Setpoint("position", (0.0, 0.0, -10.0)), (0.0, 4.5), 30.0)
    assert math.hypot(*p) < 0.05 and math.hypot(*v) < 0.05
    assert c._vi[1] == pytest.approx(-4.5, abs=0.05) and not c.wind_saturated


def test_a_manoeuvre_the_acceleration_cap_clips_does_not_wind_the_integrator_up():
    # A held 1.5 m/s² wind, then a 20 m step: the command is clipped at the 3 m/s² cap while the vehicle speeds up
    # to 5 m/s. The integrator is what holds the wind; the velocity error there (up to 5 m/s) is the manoeuvre's, so
    # through the clipped climb to speed the integrator stays at the wind, and the vehicle stops at the new point.
    lim = _airframe_limits()
    c, _ = _controller(lim)
    hold = Setpoint("position", (0.0, 0.0, -10.0))
    p, v = _fly_point_mass(c, hold, (-1.5, 0.0), 15.0)
    assert c._vi[0] == pytest.approx(1.5, abs=0.05)
    at_speed, x_max = [], [p[0]]

    def watch(c, p, v):
        x_max[0] = max(x_max[0], p[0])
        if v[0] > 0.9 * lim.v_xy and not at_speed:
            at_speed.append(c._vi[0])

    p, v = _fly_point_mass(c, Setpoint("position", (20.0, 0.0, -10.0)), (-1.5, 0.0), 20.0, p, v, each=watch)
    assert at_speed and at_speed[0] == pytest.approx(1.5, abs=0.1)
    assert x_max[0] - 20.0 < 0.2 and abs(p[0] - 20.0) < 0.05


def test_trim_holds_the_attitude_it_starts_with():
    # Started in flight with a 14° roll (the wind's), the first outer step with no velocity error keeps that attitude
    # and the collective that holds height, instead of levelling the vehicle.
    c, af = _controller()
    q = euler_to_quat(math.radians(-14.0), 0.0, 0.3)
    c.trim(q)
    c.update_outer((0, 0, -10), (0, 0, 0), q, Setpoint("position", (0, 0, -10), yaw=0.3), 0.02)
    R_sp, R = quat_to_dcm(np.array(c._q_sp)), quat_to_dcm(q)
    np.testing.assert_allclose(R_sp[:, 2], R[:, 2], atol=1e-9)
    assert c.thrust_ratio == pytest.approx(1.0 / math.cos(math.radians(14.0)), rel=1e-9)
    assert math.hypot(*c._vi[:2]) == pytest.approx(9.81 * math.tan(math.radians(14.0)), rel=1e-9)


def test_an_airborne_start_in_a_gale_holds_its_position_and_its_ahrs_starts_aligned(make_scenario):
    # Started level in a 10 m/s wind the vehicle was blown at 2.4 m/s² and its AHRS, levelled from that specific force,
    # started 14° off. Trimmed (vehicle, AHRS and integrators), it holds the point from the first step.
    tr = Trial(make_scenario(STILL_AIR_HOVER + "[wind]\nvelocity_ned_mps = [0.0, 10.0, 0.0]\n")).run().trace
    first = tr.t <= 5.0
    assert np.abs(tr.p_true[first, :2]).max() < 0.05
    tilt_err = [math.acos(min(1.0, (quat_to_dcm(a)[:, 2] @ quat_to_dcm(b)[:, 2])))
                for a, b in zip(tr.q_est[first], tr.q_true[first])]
    # The AHRS levels from one sample: per axis σ = √(σ_n²/Δt + σ_b²)/g (0.88° with the [imu] defaults); the tilt's
    # magnitude over two axes stays below 3 σ with 99 % probability.
    imu = ImuConfig()
    sigma = math.sqrt(imu.accel_noise**2 * imu.rate_hz + imu.accel_bias**2) / 9.81
    assert max(tilt_err) < 3.0 * sigma
