"""The adapter's unit and frame conversions against JSBSim's own properties, and the physics it exposes."""
import math

import numpy as np
import pytest

from landsim.core.frames import normal_gravity
from landsim.core.rotations import euler_to_quat, quat_to_dcm
from landsim.vehicle.jsbsim_vehicle import FT, SLUG, InitialState, JsbsimVehicle, WindConfig

DT = 1.0 / 400


def fly(v, seconds, u=None):
    if u is not None:
        v.set_rotor_commands(u)
    for _ in range(int(round(seconds / DT))):
        v.step()


def test_state_matches_jsbsim_properties():
    v = JsbsimVehicle("quad_x", DT, InitialState((3.0, -4.0, -12.0), (1.0, 0.5, 0.0), yaw=0.4))
    af = v.airframe
    u = [v.hover_command] * 4
    u[0] += 0.02  # a small roll/pitch/yaw disturbance so every state is non-trivial
    fly(v, 1.5, u)
    s = v.state()
    # Height: JSBSim's own height above ground.
    assert -s.p_w[2] == pytest.approx(v.property("position/h-agl-ft") * FT, abs=1e-9)
    # Horizontal position: JSBSim's own distance travelled since the start, along north and east.
    dn = v.property("position/distance-from-start-lat-mt")
    de = v.property("position/distance-from-start-lon-mt")
    assert abs(s.p_w[0] - 3.0) == pytest.approx(abs(dn), abs=2e-3)
    assert abs(s.p_w[1] + 4.0) == pytest.approx(abs(de), abs=2e-3)
    # Velocity NED in m/s.
    np.testing.assert_allclose(
        s.v_w, [v.property(f"velocities/v-{a}-fps") * FT for a in ("north", "east", "down")], atol=1e-12
    )
    # Attitude: the quaternion of JSBSim's Euler angles, and the body→local DCM applied to the body velocity.
    phi, theta, psi = (v.property(f"attitude/{a}-rad") for a in ("phi", "theta", "psi"))
    q = euler_to_quat(phi, theta, psi)
    assert abs(abs(float(q @ s.q_wb)) - 1.0) < 1e-12
    uvw = np.array([v.property(f"velocities/{a}-fps") for a in ("u", "v", "w")]) * FT
    np.testing.assert_allclose(quat_to_dcm(s.q_wb) @ uvw, s.v_w, atol=1e-6)
    # Body rates and specific force (non-gravitational force over mass).
    np.testing.assert_allclose(s.omega_b, [v.property(f"velocities/{a}-rad_sec") for a in "pqr"], atol=1e-12)
    m = v.property("inertia/mass-slugs") * 14.5939029372
    assert m == pytest.approx(af.mass, rel=1e-6)
    np.testing.assert_allclose(s.f_b * m, [v.property(f"forces/fb{a}-total-lbs") * 4.4482216152605 for a in "xyz"], rtol=1e-9)


def test_hover_specific_force_is_minus_local_gravity():
    v = JsbsimVehicle("quad_x", DT, InitialState((0.0, 0.0, -10.0)))
    fly(v, 0.5, [v.hover_command] * 4)
    s = v.state()
    # Rotors spun up before the start: the thrust balances JSBSim's WGS84 gravity within 0.5 %.
    assert s.f_b[2] == pytest.approx(-v.gravity, rel=5e-3)
    assert abs(s.v_w[2]) < 0.05
    assert 9.78 < v.gravity < 9.84


@pytest.mark.parametrize("lat_deg", [0.0, 47.3977, 70.0])
def test_the_gravity_felt_in_the_ned_frame_is_wgs84_normal_gravity(lat_deg):
    # Hovering, the mean acceleration minus the mean specific force (both NED) over 1 s is the gravity the dynamics
    # apply: JSBSim's gravitation plus the Earth's centrifugal pull. WGS84 normal gravity gives it to 1e-4 m/s²
    # (measured 4e-5 at 47.4°, 20 m); JSBSim's gravitation property alone is off by up to 34 mm/s² (the equator).
    v = JsbsimVehicle("quad_x", DT, InitialState((0.0, 0.0, -20.0)), home_lat_deg=lat_deg)
    fly(v, 0.5, [v.hover_command] * 4)  # past the first frames, whose state is still the initial condition's
    s0, f_sum, n = v.state(), np.zeros(3), 400
    for _ in range(n):
        f, _, _ = v.advance(1)
        f_sum += v.state().R_wb @ np.array(f)
    s1 = v.state()
    g_ned = (s1.v_w - s0.v_w) / (s1.t - s0.t) - f_sum / n
    np.testing.assert_allclose(g_ned, [0.0, 0.0, normal_gravity(lat_deg, 20.0)], atol=1e-4)
    assert v.gravity == pytest.approx(normal_gravity(lat_deg, 20.0), abs=1e-12)
    centrifugal = 7.292115e-5**2 * 6.378137e6 * math.cos(math.radians(lat_deg)) ** 2  # its vertical part (m/s²)
    assert v.property("accelerations/gravity-ft_sec2") * FT - normal_gravity(lat_deg, 20.0) == pytest.approx(
        centrifugal, abs=2e-3)


def test_rotor_thrust_and_torque_follow_the_coefficients():
    v = JsbsimVehicle("quad_x", DT, InitialState((0.0, 0.0, -50.0)))
    af = v.airframe
    u = 0.7
    fly(v, 1.0, [u] * 4)  # 28 motor time constants: the lag has settled
    w = u * af.omega_max
    assert v.property("landsim/rotor0/thrust-lbs") * 4.4482216152605 == pytest.approx(af.kT * w * w, rel=1e-6)
    # More torque from the CCW rotors (0, 1) than the CW ones yaws the body positive (clockwise seen from above).
    v2 = JsbsimVehicle("quad_x", DT, InitialState((0.0, 0.0, -50.0)))
    h = v2.hover_command
    fly(v2, 0.5, [h + 0.05, h + 0.05, h - 0.05, h - 0.05])
    assert v2.state().omega_b[2] > 0.05
    # Front rotors (0 and 2) harder pitches the nose up (positive pitch rate).
    v3 = JsbsimVehicle("quad_x", DT, InitialState((0.0, 0.0, -50.0)))
    fly(v3, 0.2, [h + 0.03, h - 0.03, h + 0.03, h - 0.03])
    assert v3.state().omega_b[1] > 0.05


def test_motor_lag_is_first_order_with_the_airframe_time_constant():
    v = JsbsimVehicle("quad_x", DT, InitialState((0.0, 0.0, -50.0)))
    w0 = v.rotor_speeds_norm()[0]
    target = w0 + 0.2
    fly(v, v.airframe.motor_tau, [target] * 4)
    frac = (v.rotor_speeds_norm()[0] - w0) / 0.2
    assert frac == pytest.approx(1 - math.exp(-1), abs=0.02)  # 63 % after one time constant


def test_touchdown_is_a_real_contact():
    v = JsbsimVehicle("hexa_x", DT, InitialState((0.0, 0.0, -1.0)))
    assert not v.on_ground()
    fly(v, 2.0, [0.0] * 6)
    s = v.state()
    assert v.on_ground() and s.on_ground
    # Resting on its spring-damper feet: still, level, reference point a gear height above ground.
    assert abs(s.v_w[2]) < 1e-3
    assert 0.10 < -s.p_w[2] < 0.16
    assert s.f_b[2] == pytest.approx(-v.gravity, rel=1e-2)


@pytest.mark.parametrize("wind_ned, v0, yaw", [((0.0, 5.0, 0.0), (0.0, 0.0, 0.0), 0.0),
                                                ((3.0, -6.0, 0.0), (2.0, 1.0, 0.0), 0.7)])
def test_an_airborne_start_is_trimmed_against_the_body_drag_of_the_relative_wind(wind_ned, v0, yaw):
    v = JsbsimVehicle("quad_x", DT, InitialState((0.0, 0.0, -30.0), v0, yaw), WindConfig(velocity_ned_mps=wind_ned))
    s = v.state()
    R = quat_to_dcm(s.q_wb)
    # In trim the specific force is gravity's reaction alone: the vehicle does not accelerate.
    np.testing.assert_allclose(R @ np.array(v.specific_force()), [0.0, 0.0, -v.gravity], atol=1e-6)
    # Its tilt is the drag's, D = ½ ρ |v − w|² S C_D (S = 0.06 m², C_D = 1 in quad_x.xml), leaning into the relative
    # wind, with the start yaw kept.
    rel = np.subtract(v0, wind_ned)
    rho = v.property("atmosphere/rho-slugs_ft3") * SLUG / FT**3
    d = 0.5 * rho * rel @ rel * 0.06 * 1.0 / v.airframe.mass
    assert math.acos(R[2, 2]) == pytest.approx(math.atan2(d, v.gravity), rel=1e-3)
    # The drag acts along −(v − w), so the thrust (along −z_b) leans along v − w: body z against it.
    z_h = R[0:2, 2]
    assert z_h @ rel[0:2] / (np.linalg.norm(z_h) * np.linalg.norm(rel[0:2])) == pytest.approx(-1.0, abs=1e-6)
    assert math.atan2(R[1, 0], R[0, 0]) == pytest.approx(yaw, abs=1e-9)
    # At the spun-up collective it holds its velocity.
    fly(v, 1.0)
    np.testing.assert_allclose(v.state().v_w, v0, atol=0.01)
    np.testing.assert_allclose(v.wind_w(), wind_ned, atol=1e-9)


def test_turbulence_is_seeded():
    def gusts(seed):
        v = JsbsimVehicle("quad_x", DT, InitialState((0.0, 0.0, -30.0)),
                          WindConfig(velocity_ned_mps=(3.0, 0.0, 0.0), turbulence="milspec", severity=3), seed=seed)
        out = []
        for _ in range(200):
            fly(v, 0.01, [v.hover_command] * 4)
            out.append(v.wind_w())
        return np.array(out)

    a, b, c = gusts(7), gusts(7), gusts(8)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 0.05
    assert a[:, :2].std(axis=0).max() > 0.05  # there is turbulence at all


@pytest.mark.parametrize("airframe", ["quad_x", "hexa_x"])
def test_tustin_turbulence_in_steady_wind_stays_finite(airframe):
    # JSBSim's Tustin recursion divides by the step: run during the suspended (dT = 0) spin-up in a nonzero airspeed,
    # it made the whole state NaN from the first step.
    v = JsbsimVehicle(airframe, DT, InitialState((0.0, 0.0, -30.0)),
                      WindConfig(velocity_ned_mps=(8.0, 0.0, 0.0), turbulence="tustin", severity=3), seed=1)
    gusts = []
    for _ in range(200):
        fly(v, 0.01, [v.hover_command] * v.airframe.n_rotors)
        gusts.append(v.wind_w())
    gusts = np.array(gusts)
    assert np.isfinite(gusts).all() and np.isfinite(v.truth_row()).all()
    assert gusts.std(axis=0).max() > 0.05  # there is turbulence at all


def test_advance_returns_the_mean_specific_force_over_its_steps_and_the_final_rates():
    # Two vehicles flown alike: one advanced three steps at a time, one stepped singly and averaged by hand.
    a, b = (JsbsimVehicle("quad_x", DT, InitialState((0.0, 0.0, -10.0))) for _ in range(2))
    u = [a.hover_command] * 4
    u[1] += 0.05  # a manoeuvre, so the specific force changes from step to step
    a.set_rotor_commands(u)
    b.set_rotor_commands(u)
    for _ in range(20):
        f_mean, omega, low = a.advance(3)
        f = []
        for _ in range(3):
            b.step()
            f.append(b.specific_force())
        assert f_mean == pytest.approx(tuple(np.mean(f, axis=0)), rel=1e-12, abs=1e-12)
        assert omega == b.body_rates()
        assert low == b.near_ground()
    assert a.t == pytest.approx(b.t, abs=1e-12)
    assert a.state().omega_b.tolist() == b.state().omega_b.tolist()


def test_height_read_as_geodetic_altitude_is_jsbsims_height_above_ground_bit_for_bit():
    # The vehicle reads the geodetic altitude for h-agl (cheaper): over flat default terrain they are the same float,
    # in the air, through a drop onto the ground and at rest on it.
    v = JsbsimVehicle("quad_x", DT, InitialState((5.0, -2.0, -3.0), (1.0, 0.0, 0.5), yaw=0.3))
    v.set_rotor_commands([0.8 * v.hover_command] * 4)
    for _ in range(int(2.0 / DT)):
        v.step()
        assert v._hagl_get() == v.property("position/h-agl-ft")
    assert v.on_ground()
