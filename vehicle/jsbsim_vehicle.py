"""The JSBSim vehicle adapter: the only place that knows JSBSim's feet, pounds, geodetic frames and property names.

State comes out in SI (NED position about a home point, velocity, attitude quaternion, body rates, specific force);
normalised rotor commands go in. Wind and turbulence are JSBSim's own atmosphere (steady wind plus seeded
Milspec/Tustin Dryden turbulence).
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Literal

import jsbsim
import numpy as np

from landsim.airframes.airframe import JSBSIM_ROOT, Airframe, hover_command, load_airframe
from landsim.core.config import param
from landsim.core.frames import normal_gravity
from landsim.core.rotations import euler_to_quat_tuple, wrap_pi
from landsim.vehicle.state import VehicleState

FT = 0.3048  # m per ft
LBF = 4.4482216152605  # N per lbf
SLUG = 14.5939029372  # kg per slug

# WGS84, for the local-tangent-plane conversion about the home point.
_WGS84_A = 6378137.0
_WGS84_E2 = 6.69437999014e-3


#: Above this height of the reference point no contact point can touch (ft; contacts lie within 0.3 m of it).
_CONTACT_CHECK_FT = 2.0 / FT
#: A start higher than this (m) is in flight: its rotors at hover, trimmed into the wind (`JsbsimVehicle`).
AIRBORNE_START_M = 0.05
#: Body drag (m/s²) below which an airborne start needs no trim (rounding; a 0.1 m/s relative wind makes 2·10⁻⁴ m/s²).
_TRIM_MIN_DRAG = 1e-9

TURBULENCE_TYPES = {"none": 0, "milspec": 3, "tustin": 4}


@dataclass(frozen=True, slots=True)
class WindConfig:
    """Steady wind and turbulence, from JSBSim's own atmosphere.

    Attributes:
        velocity_ned_mps: steady wind the air moves with, NED (m/s).
        turbulence: "none", "milspec" or "tustin" (JSBSim's Dryden-spectrum models, MIL-F-8785C).
        severity: MIL-F-8785C probability-of-exceedance index 0–7 (3 ≈ moderate).
        windspeed_20ft_mps: wind speed at 20 ft AGL that scales low-altitude turbulence (m/s); 0 means |steady wind|.
    """

    velocity_ned_mps: tuple[float, float, float] = param((0.0, 0.0, 0.0), lo=-30.0, hi=30.0, unit="m/s", doc="steady wind, NED")
    turbulence: Literal["none", "milspec", "tustin"] = param("none", doc="JSBSim turbulence model")
    severity: int = param(0, lo=0, hi=7, doc="MIL-F-8785C severity index (3 moderate, 5 severe)")
    windspeed_20ft_mps: float = param(0.0, lo=0.0, hi=40.0, unit="m/s", doc="turbulence scale wind at 20 ft; 0: |steady wind|")


@dataclass(frozen=True, slots=True)
class InitialState:
    """Start of a flight: NED position (m), NED velocity (m/s), yaw (rad)."""

    p_w: tuple[float, float, float]
    v_w: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw: float = 0.0


class JsbsimVehicle:
    """A JSBSim multirotor behind landsim's vehicle interface.

    Args:
        airframe: airframe name (a model in `airframes/aircraft/`).
        dt: physics step (s).
        init: start state; the rotors start spun up to hover when airborne.
        wind: atmosphere settings.
        seed: JSBSim's turbulence seed (`atmosphere/randomseed`).
        home_lat_deg, home_lon_deg: geodetic home point, the origin of the NED world frame.
    """

    def __init__(
        self,
        airframe: str,
        dt: float,
        init: InitialState,
        wind: WindConfig = WindConfig(),
        seed: int = 0,
        home_lat_deg: float = 47.3977,
        home_lon_deg: float = 8.5456,
    ) -> None:
        self.airframe: Airframe = load_airframe(airframe)
        self.dt = float(dt)
        fdm = _quiet_load(airframe, self.dt)
        self._fdm = fdm
        pm = fdm.get_property_manager()
        node = pm.get_node
        n = self.airframe.n_rotors
        self._cmd = [node(f"fcs/rotor{i}-cmd", True) for i in range(n)]
        self._cmd_set = [c.set_double_value for c in self._cmd]
        self._omega_norm = [node(f"landsim/rotor{i}/omega-norm") for i in range(n)]
        self._thrust_scale = [node(f"landsim/rotor{i}/thrust-scale") for i in range(n)]
        self._fb = [node(f"forces/fb{a}-total-lbs") for a in "xyz"]
        self._pqr = [node(f"velocities/{a}-rad_sec") for a in "pqr"]
        self._euler = [node(f"attitude/{a}-rad") for a in ("phi", "theta", "psi")]
        self._vned = [node(f"velocities/v-{a}-fps") for a in ("north", "east", "down")]
        self._lat, self._lon = node("position/lat-geod-rad"), node("position/long-gc-rad")
        # Height above ground: the terrain is JSBSim's default ground, the WGS84 ellipsoid at the elevation set below
        # (0), where h-agl is by definition the geodetic altitude minus 0, bit for bit. Reading h-agl re-runs the
        # ground callback (~0.39 µs a read against ~0.11 µs): the geodetic altitude is read instead.
        self._hagl = node("position/geod-alt-ft")
        self._hagl_get = self._hagl.get_double_value
        self._wind = [node(f"atmosphere/total-wind-{a}-fps") for a in ("north", "east", "down")]
        self._wow = [node(f"contact/unit[{i}]/WOW") for i in range(_count_contacts(fdm))]
        self._mass_kg = fdm["inertia/mass-slugs"] * SLUG
        self._lbf_per_kg = LBF / self._mass_kg
        # Bound getters of the nodes read every step or log row: a node's lookup costs more than its read.
        self._fb_get = tuple(n.get_double_value for n in self._fb)
        self._pqr_get = tuple(n.get_double_value for n in self._pqr)
        truth_nodes = (self._lat, self._lon, self._hagl, *self._vned, *self._euler)
        self._truth_get = tuple(n.get_double_value for n in truth_nodes)
        self._wind_get = tuple(n.get_double_value for n in self._wind)
        # What `advance` calls: JSBSim's step, the three body force getters, the three body rate getters; lbf → m/s²;
        # the height getter.
        self._advance_calls = (fdm.run, *self._fb_get, *self._pqr_get, self._lbf_per_kg, self._hagl_get)
        self._psi_get = self._euler[2].get_double_value

        lat0 = math.radians(home_lat_deg)
        s2 = math.sin(lat0) ** 2
        self._lat0, self._lon0 = lat0, math.radians(home_lon_deg)
        self._r_north = _WGS84_A * (1 - _WGS84_E2) / (1 - _WGS84_E2 * s2) ** 1.5  # meridian radius R_M
        self._r_east = _WGS84_A / math.sqrt(1 - _WGS84_E2 * s2) * math.cos(lat0)  # R_N cos φ

        n0, e0, d0 = init.p_w
        fdm["ic/lat-geod-rad"] = lat0 + n0 / self._r_north
        fdm["ic/long-gc-rad"] = self._lon0 + e0 / self._r_east
        fdm["ic/terrain-elevation-ft"] = 0.0  # the height above ground read as the geodetic altitude relies on it
        fdm["ic/h-agl-ft"] = max(-d0, 0.0) / FT
        fdm["ic/psi-true-rad"] = init.yaw
        fdm["ic/vn-fps"], fdm["ic/ve-fps"], fdm["ic/vd-fps"] = (v / FT for v in init.v_w)
        self.set_rotor_commands([0.0] * n)
        if not fdm.run_ic():
            raise RuntimeError("JSBSim run_ic failed")
        self._set_atmosphere(wind, seed)  # run_ic resets the wind, so the atmosphere is set after it
        # The gravity the vehicle feels at rest in the local frame. JSBSim's `accelerations/gravity-ft_sec2` is the
        # WGS84 gravitation alone (9.824 m/s² at the default home); its equations of motion add the centrifugal pull of
        # the Earth's rotation, which WGS84 normal gravity includes (to 10⁻⁴ m/s², tests/test_jsbsim_vehicle.py).
        self.gravity = normal_gravity(math.degrees(lat0 + n0 / self._r_north), max(-d0, 0.0))
        self.hover_command = hover_command(self.airframe, self.gravity)
        airborne = -d0 > AIRBORNE_START_M
        self._spin_up(self.hover_command if airborne else 0.0, wind)
        if airborne:
            self._trim_into_wind(init, wind, seed)
        self._t0 = fdm.get_sim_time()

    def _spin_up(self, command: float, wind: WindConfig) -> None:
        """Set every rotor to ``command`` and spin the motor lags up with the integration suspended (commands set after
        run_ic would act one frame late): the vehicle does not move meanwhile."""
        fdm = self._fdm
        self.set_rotor_commands([command] * self.airframe.n_rotors)
        fdm.suspend_integration()
        for _ in range(int(round(20 * self.airframe.motor_tau / self.dt))):
            fdm.run()
        fdm.resume_integration()
        if wind.turbulence == "tustin":
            fdm["atmosphere/turb-type"] = TURBULENCE_TYPES["tustin"]  # held off during the spin-up: see _set_atmosphere

    def _trim_into_wind(self, init: InitialState, wind: WindConfig, seed: int) -> None:
        """Start an airborne flight in trim, as if it had been flying so before the trial: tilted so that the thrust
        holds the start velocity against the body drag of the relative wind, at the collective that holds height.

        Level, a start in a 10 m/s wind was blown at 2.4 m/s², and the AHRS, levelled from that specific force as
        from one at rest, started 14° off. The drag is measured at the hover spin-up (specific force less the
        thrust, world axes); it acts along the relative wind whatever the attitude (isotropic body drag), so one
        step gives the trim: specific thrust t = −g_w − d, the body z axis along −t, collective |t| (tests/
        test_jsbsim_vehicle.py: in trim the specific force is −g_w)."""
        fdm = self._fdm
        c, s_ = math.cos(init.yaw), math.sin(init.yaw)
        f0, f1, f2 = self.specific_force()  # level, yaw ψ: world = rot_z(ψ) body
        thrust = sum(fdm[f"landsim/rotor{i}/thrust-lbs"] for i in range(self.airframe.n_rotors)) * self._lbf_per_kg
        d = (c * f0 - s_ * f1, s_ * f0 + c * f1, f2 + thrust)  # drag = f_w − thrust_w, thrust_w = (0, 0, −T/m)
        if math.hypot(*d) < _TRIM_MIN_DRAG:
            return  # no relative wind: the level hover is the trim (and the start stays the calm one, bit for bit)
        g = self.gravity
        t = (-d[0], -d[1], -g - d[2])  # t = −g_w − d
        n = math.sqrt(t[0] ** 2 + t[1] ** 2 + t[2] ** 2)
        # Body z along −t/|t|; in yaw-free axes u = rot_z(ψ)ᵀ z_b = (cos φ sin θ, −sin φ, cos φ cos θ).
        u0, u1, u2 = (-(c * t[0] + s_ * t[1]) / n, -(-s_ * t[0] + c * t[1]) / n, -t[2] / n)
        fdm["ic/phi-rad"] = -math.asin(max(-1.0, min(1.0, u1)))
        fdm["ic/theta-rad"] = math.atan2(u0, u2)
        if not fdm.run_ic():
            raise RuntimeError("JSBSim run_ic failed")
        self._set_atmosphere(wind, seed)
        # The collective for |t|, scaled by how far the hover command's thrust came out from m g (a few 10⁻⁷): ω ∝ √T.
        self._spin_up(hover_command(self.airframe, n) * math.sqrt(g / thrust), wind)

    # -- configuration -------------------------------------------------------------------------------------------
    def _set_atmosphere(self, wind: WindConfig, seed: int) -> None:
        fdm = self._fdm
        vn, ve, vd = wind.velocity_ned_mps
        self._wind_base = (vn, ve, vd)
        fdm["atmosphere/wind-north-fps"], fdm["atmosphere/wind-east-fps"], fdm["atmosphere/wind-down-fps"] = (
            vn / FT,
            ve / FT,
            vd / FT,
        )
        fdm["atmosphere/randomseed"] = int(seed) % (2**31 - 1)
        # JSBSim's Tustin recursion divides by the step (tan(T_V/2/tau), sqrt(2*tau/T_V)): run with the integration
        # suspended (dT = 0) in a nonzero airspeed, it turns the turbulence state into NaN for good. It is switched on
        # after the suspended spin-up; Milspec has no such division (its state stays zero while dT = 0).
        fdm["atmosphere/turb-type"] = TURBULENCE_TYPES["none" if wind.turbulence == "tustin" else wind.turbulence]
        if wind.turbulence != "none":
            w20 = wind.windspeed_20ft_mps or math.hypot(vn, ve)
            fdm["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"] = w20 / FT
            fdm["atmosphere/turbulence/milspec/severity"] = wind.severity

    # -- the vehicle interface -------------------------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Simulation time since the start (s)."""
        return self._fdm.get_sim_time() - self._t0

    def set_rotor_commands(self, u: list[float] | np.ndarray) -> None:
        """Normalised rotor commands in [0, 1], one per rotor (JSBSim's motor lag clips to that range)."""
        # An index loop over the bound setters (this runs at the IMU rate): measured ~0.6 µs for four rotors, against
        # ~1.0 µs for zip() pairs or deque(map(operator.call, …), 0).
        i = 0
        for set_cmd in self._cmd_set:
            set_cmd(u[i])
            i += 1

    def set_rotor_scale(self, i: int, scale: float) -> None:
        """Scale rotor ``i``'s thrust and reaction torque in the physics (a weak motor or a chipped propeller; the
        airframe XML multiplies both by ``landsim/rotor{i}/thrust-scale``). Truth: the controller is not told."""
        self._thrust_scale[i].set_double_value(float(scale))

    def set_wind_offset(self, ned_mps: tuple[float, float, float]) -> None:
        """Add a wind step (m/s, NED) to the scenario's steady wind in JSBSim's atmosphere (a gust fault)."""
        fdm = self._fdm
        (bn, be, bd), (gn, ge, gd) = self._wind_base, ned_mps
        fdm["atmosphere/wind-north-fps"] = (bn + gn) / FT
        fdm["atmosphere/wind-east-fps"] = (be + ge) / FT
        fdm["atmosphere/wind-down-fps"] = (bd + gd) / FT

    def step(self) -> None:
        """Advance the physics by one step."""
        self._fdm.run()

    def advance(self, n: int) -> tuple[tuple[float, float, float], tuple[float, float, float], bool]:
        """Advance the physics by ``n`` steps and return what an IMU sees over them: the mean true specific force
        (m/s², body FRD), as an integrating accelerometer measures it, and the true body rates p, q, r at the end
        (rad/s); and, for scoring, `near_ground()` at the end. One call per IMU interval, because the per-step Python
        calls around JSBSim's step are what the loop's speed is made of."""
        # One tuple unpack for everything the steps call, and a countdown instead of `for _ in range(n)`: the Python
        # around JSBSim's step runs with cold caches, where each of these was measured to cost ~0.4–0.6 µs a call.
        run, fx, fy, fz, p, q, r, k, h = self._advance_calls
        sx = sy = sz = 0.0
        i = n
        while i:
            run()
            sx += fx() * k
            sy += fy() * k
            sz += fz() * k
            i -= 1
        return (sx / n, sy / n, sz / n), (p(), q(), r()), h() <= _CONTACT_CHECK_FT

    def specific_force(self) -> tuple[float, float, float]:
        """True specific force (m/s², body FRD) now: all non-gravitational forces (rotors, drag, gear) over mass."""
        k = self._lbf_per_kg
        fx, fy, fz = self._fb_get
        return fx() * k, fy() * k, fz() * k

    def body_rates(self) -> tuple[float, float, float]:
        """True body rates p, q, r (rad/s) now."""
        p, q, r = self._pqr_get
        return p(), q(), r()

    def true_yaw(self) -> float:
        """True heading (rad); the fast path for the compass model."""
        return wrap_pi(self._psi_get())

    def near_ground(self) -> bool:
        """Whether the reference point is low enough for a foot to touch (truth; the scorer's cheap pre-check)."""
        return self._hagl_get() <= _CONTACT_CHECK_FT

    def v_down(self) -> float:
        """True vertical speed, down positive (m/s; for scoring)."""
        return self._vned[2].get_double_value() * FT

    def on_ground(self) -> bool:
        """Weight on wheels at any contact point (truth; for scoring)."""
        if not self.near_ground():
            return False
        return any(n.get_double_value() > 0.5 for n in self._wow)

    def truth_row(self) -> list[float]:
        """True position (m), velocity (m/s) NED and attitude quaternion as 10 floats: the fast path for logging."""
        lat, lon, hagl, vn, ve, vd, phi, theta, psi = self._truth_get
        return [
            (lat() - self._lat0) * self._r_north,
            (lon() - self._lon0) * self._r_east,
            -hagl() * FT,
            vn() * FT,
            ve() * FT,
            vd() * FT,
            *euler_to_quat_tuple(phi(), theta(), wrap_pi(psi())),
        ]

    def state(self) -> VehicleState:
        """The full true state in SI units."""
        row = np.array([*self.truth_row(), *self.body_rates(), *self.specific_force()])  # one array, five views
        return VehicleState(self.t, row[0:3], row[3:6], row[6:10], row[10:13], row[13:16], self.on_ground())

    def wind_row(self) -> list[float]:
        """Total wind (steady plus turbulence), NED (m/s), as floats; truth, for logging."""
        wn, we, wd = self._wind_get
        return [wn() * FT, we() * FT, wd() * FT]

    def wind_w(self) -> np.ndarray:
        """Total wind (steady plus turbulence), NED (m/s); truth, for logging."""
        return np.array(self.wind_row())

    def rotor_speeds_norm(self) -> np.ndarray:
        """Rotor speeds ω/ω_max after the motor lag (truth, for logging)."""
        return np.array([n.get_double_value() for n in self._omega_norm])

    def property(self, name: str) -> float:
        """Raw JSBSim property (JSBSim units): for tests and cross-checks only."""
        return self._fdm[name]


def _count_contacts(fdm: jsbsim.FGFDMExec) -> int:
    return int(fdm.get_ground_reactions().get_num_gear_units())


def _quiet_load(model: str, dt: float) -> jsbsim.FGFDMExec:
    """A JSBSim executive with ``model`` loaded at step ``dt`` (s), its start-up banner silenced (JSBSim writes it to
    the C stdout). The step is set before loading: filters compute their coefficients from it at load time."""
    fd = os.dup(1)
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)
        os.close(devnull)
        fdm = jsbsim.FGFDMExec(str(JSBSIM_ROOT))
        fdm.set_debug_level(0)
        fdm.set_dt(dt)
        ok = fdm.load_model(model)
    finally:
        os.dup2(fd, 1)
        os.close(fd)
    if not ok:
        raise RuntimeError(f"JSBSim could not load the airframe '{model}'")
    return fdm
