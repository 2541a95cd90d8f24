"""Cascaded multirotor flight controller, like a real autopilot's: position → velocity → attitude → rate → mixer.

The outer loops (position, velocity, thrust vector) run at the outer rate on the navigation estimate; the inner loops
(attitude, body rate, mixer) run at the IMU rate on the AHRS estimate, in scalar floats because they sit in the
per-step path. Gains come from `vehicle.tuning.design_gains` (python-control, on the linearised hover model).
Saturation everywhere it exists on a real vehicle (speeds, tilt, rates, rotor thrust), integrators with anti-windup
(no integration while the output they feed is saturated, except the horizontal velocity integrator under the softer
acceleration cap: there it follows the acceleration the wind takes, so that a wind the cap cannot hold still raises
it, up to the tilt limit), and yaw control.

Inputs are onboard signals only: the navigation estimate, the AHRS estimate and the guidance setpoint.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from landsim.airframes.airframe import Airframe
from landsim.core.messages import Setpoint
from landsim.core.rotations import quat_from_axes

_sqrt = math.sqrt



@dataclass(frozen=True, slots=True)
class Gains:
    """Controller gains (SI: 1/s for P gains on rates of change, 1/s² for integrators, s for the rate derivative;
    ``rate_d_filter`` is the derivative's low-pass corner in rad/s)."""

    pos_xy: float
    pos_z: float
    vel_xy: float
    vel_xy_i: float
    vel_z: float
    vel_z_i: float
    att_rp: float
    att_yaw: float
    rate_rp: float
    rate_rp_i: float
    rate_rp_d: float
    rate_d_filter: float
    rate_yaw: float
    rate_yaw_i: float


@dataclass(frozen=True, slots=True)
class Limits:
    """Saturations.

    Attributes:
        v_xy: horizontal speed (m/s); v_up, v_down: vertical speeds (m/s); tilt: maximum tilt (rad);
        rate_rp, rate_yaw: body-rate limits (rad/s); a_z: vertical acceleration magnitude limit (m/s²);
        a_xy: horizontal acceleration limit (m/s², PX4's MPC_ACC_HOR: smooth manoeuvres keep a pad in view); where
            the velocity integrator needs more than half of it to hold the wind, the limit is what the integrator
            holds plus as much again for gusts (at most a_xy more), within the tilt limit;
        integ_a: velocity-integrator authority per axis (m/s²); integ_alpha: rate-integrator authority (rad/s²).
        `landsim.controller.config.limits_for` derives them from ``[control]`` and the airframe.
    """

    v_xy: float = 5.0
    v_up: float = 3.0
    v_down: float = 2.5
    tilt: float = math.radians(35.0)
    rate_rp: float = math.radians(220.0)
    rate_yaw: float = math.radians(90.0)
    a_z: float = 6.0
    a_xy: float = 3.0
    integ_a: float = 3.0
    integ_alpha: float = 20.0


#: Time constant (s) of the low pass on the wind's share of the acceleration (thrust less the measured Δv/Δt): long
#: against the outer rate's velocity noise, short against the integrator's ~1 s PI zero.
HOLD_TAU_S = 0.3


class FlightController:
    """The cascaded controller. Call `update_outer` at the outer rate and `update_inner` at the inner rate.

    Args:
        airframe: rotor geometry, mass, inertia and rotor limits (mixer and feed-forwards).
        gains: loop gains.
        limits: saturations.
        gravity: local gravity (m/s²) for the hover feed-forward; the integrators take up what is left.
    """

    def __init__(self, airframe: Airframe, gains: Gains, limits: Limits, gravity: float) -> None:
        self.af, self.k, self.lim, self.g = airframe, gains, limits, gravity
        B = airframe.allocation
        self._mix = [tuple(row) for row in np.linalg.pinv(B).tolist()]  # n×4: rotor thrusts = B⁺ [T, τx, τy, τz]
        self._off = [0.0] * airframe.n_rotors
        jx, jy, jz = (float(v) for v in airframe.inertia)
        self._tan_tilt = math.tan(limits.tilt)
        self._tmax = airframe.thrust_max
        self._u_of_t = 1.0 / (math.sqrt(airframe.kT) * airframe.omega_max)  # u = √(t/kT)/ω_max
        g, lim = gains, limits
        # The inner loops' constants in one tuple (one unpack per IMU sample instead of some thirty attribute reads);
        # the attitude gains doubled as the loop uses them (2 K e: the same products as 2.0 * K * e).
        self._inner_c = (2.0 * g.att_rp, 2.0 * g.att_yaw, lim.rate_rp, lim.rate_yaw, g.rate_rp_i, g.rate_yaw_i,
                         lim.integ_alpha, g.rate_rp, g.rate_rp_d, g.rate_yaw, jx, jy, jz)
        self._d_dt, self._d_b = math.nan, 0.0  # the derivative filter's factor for the last dt
        self.reset()

    def reset(self) -> None:
        """Clear integrators and the held setpoints."""
        self._vi = [0.0, 0.0, 0.0]  # velocity-loop integrators (m/s²)
        self._ri = (0.0, 0.0, 0.0)  # rate-loop integrators (rad/s²)
        self._rd = (0.0, 0.0)  # filtered roll/pitch angular accelerations (rad/s²), for the derivative
        self._w_prev: tuple[float, float] | None = None
        self._q_sp = [1.0, 0.0, 0.0, 0.0]
        self._thrust = self.af.mass * self.g
        self._armed = True
        self._saturated = False
        self.thrust_ratio = 1.0  # commanded collective over hover thrust: an onboard signal the land detector reads
        self.wind_saturated = False  # the velocity integrator at its authority: more wind than the airframe holds
        self._v_prev: tuple[float, float] | None = None  # last horizontal velocity estimate (m/s)
        self._a_hold = (0.0, 0.0)  # low-passed a_applied − a_measured: the horizontal acceleration the wind takes (m/s²)

    def trim(self, q_wb: Sequence[float]) -> None:
        """Start in flight, holding the attitude ``q_wb`` (the AHRS's, [w, x, y, z]) at the collective that holds height:
        the velocity integrators take the horizontal acceleration that attitude's thrust gives (the wind's share), as
        they would after holding position in that wind. Without it the first outer step levels a vehicle that was
        holding against the wind, and the wind blows it off until the integrators wind up again."""
        w, x, y, z = q_wb
        zx, zy, zz = 2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)  # body z in world axes
        f = self.g / zz  # specific thrust that holds height: f zz = g
        a_h = (-f * zx, -f * zy)  # thrust along −z_b: its horizontal acceleration
        self._vi = [a_h[0], a_h[1], 0.0]
        self._a_hold = a_h
        self._thrust = self.af.mass * f
        self.thrust_ratio = f / self.g
        self._q_sp = [float(v) for v in q_wb]

    # -- outer loops ---------------------------------------------------------------------------------------------------
    def update_outer(self, p_w: Sequence[float], v_w: Sequence[float], q_wb: Sequence[float], sp: Setpoint, dt: float) -> None:
        """Position and velocity loops and the thrust vector, from the navigation estimate (m, m/s)."""
        if sp.mode == "disarm":
            self._armed = False
            return
        self._armed = True
        k, lim, g, m = self.k, self.lim, self.g, self.af.mass
        # Velocity setpoint: v = Kp (p_sp − p) + v_ff
        vx, vy, vz = sp.v_w
        if sp.mode == "position":
            vx += k.pos_xy * (sp.p_w[0] - p_w[0])
            vy += k.pos_xy * (sp.p_w[1] - p_w[1])
            vz += k.pos_z * (sp.p_w[2] - p_w[2])
        elif sp.mode == "land":
            vx = k.pos_xy * (sp.p_w[0] - p_w[0])
            vy = k.pos_xy * (sp.p_w[1] - p_w[1])
        vh = math.hypot(vx, vy)
        v_cap = lim.v_xy if sp.max_speed_xy is None else min(lim.v_xy, sp.max_speed_xy)
        if vh > v_cap:
            vx, vy = vx * v_cap / vh, vy * v_cap / vh
        # Saturations as conditional expressions, not min/max calls: this runs at the outer rate in the loop.
        vz = lim.v_down if vz > lim.v_down else (-lim.v_up if vz < -lim.v_up else vz)
        # Acceleration setpoint: a = Kv (v_sp − v) + ∫ Ki (v_sp − v); per axis in scalars.
        evx, evy, evz = vx - v_w[0], vy - v_w[1], vz - v_w[2]
        ix, iy, iz = self._vi
        ax, ay, az = k.vel_xy * evx + ix, k.vel_xy * evy + iy, k.vel_z * evz + iz
        az = lim.a_z if az > lim.a_z else (-lim.a_z if az < -lim.a_z else az)
        # Tilt limit |a_xy| ≤ (g − a_z) tan(tilt_max), and the acceleration limit: a_xy, or where holding the wind
        # takes more than half of it, what the integrator holds plus as much again for gusts (at most a_xy more).
        ah_max = (g - az) * self._tan_tilt
        a_wind = math.hypot(ix, iy)
        a_hold = max(lim.a_xy, a_wind + min(a_wind, lim.a_xy))
        tilt_bound = ah_max <= a_hold
        ah_max = a_hold if not tilt_bound else ah_max
        ah = math.hypot(ax, ay)
        sat_h = ah > ah_max
        if sat_h:
            ax, ay = ax * ah_max / ah, ay * ah_max / ah
        # What the wind takes: the horizontal acceleration the thrust gives (collective along the attitude now) less
        # what the vehicle makes (Δv/Δt), low-passed over HOLD_TAU_S: d = LP(a_thrust − v̇).
        w, x, y, z = q_wb
        zx, zy, zz = 2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)
        hx, hy = self._a_hold
        vp = self._v_prev
        if vp is not None:
            f = self._thrust / m
            b = dt / (HOLD_TAU_S + dt)
            hx += b * (-f * zx - (v_w[0] - vp[0]) / dt - hx)
            hy += b * (-f * zy - (v_w[1] - vp[1]) / dt - hy)
            self._a_hold = (hx, hy)
        self._v_prev = (v_w[0], v_w[1])
        # Anti-windup. Unsaturated, the integrator integrates the velocity error as designed. Where the tilt limit cuts
        # the command the airframe holds no more: it stops. Where the softer acceleration cap cuts it, the velocity
        # error is the manoeuvre's (a setpoint step), not the wind's: the integrator instead follows what the wind
        # takes, d, at the PI zero's pace (İ = Ki/Kv (d − I)): in a manoeuvre with the wind held it stays where it
        # is, and a wind the cap cannot hold raises it, and the cap with it, up to the tilt limit.
        if not sat_h:
            ix += k.vel_xy_i * evx * dt
            iy += k.vel_xy_i * evy * dt
        elif not tilt_bound:
            c = k.vel_xy_i / k.vel_xy * dt
            ix += c * (hx - ix)
            iy += c * (hy - iy)
        ix = lim.integ_a if ix > lim.integ_a else (-lim.integ_a if ix < -lim.integ_a else ix)
        iy = lim.integ_a if iy > lim.integ_a else (-lim.integ_a if iy < -lim.integ_a else iy)
        if not abs(az) >= lim.a_z:
            iz += k.vel_z_i * evz * dt
            iz = lim.integ_a if iz > lim.integ_a else (-lim.integ_a if iz < -lim.integ_a else iz)
        self._vi = [ix, iy, iz]
        # The wind-holding authority is spent (the integrator at its limit, or the tilt limit cutting the command):
        # guidance gives up a landing it cannot hold (an onboard signal).
        self.wind_saturated = (sat_h and tilt_bound) or max(abs(ix), abs(iy)) >= 0.95 * lim.integ_a
        # Thrust vector: f = m (a − g_w); body z points along −f.
        fx, fy, fz = m * ax, m * ay, m * (az - g)
        self._q_sp = _attitude_from_thrust(fx, fy, fz, sp.yaw)
        # Collective along the current body z (what the rotors can actually produce there).
        thrust = -(fx * zx + fy * zy + fz * zz)
        self._thrust = thrust if thrust > 0.0 else 0.0
        self.thrust_ratio = self._thrust / (m * g)

    # -- inner loops ---------------------------------------------------------------------------------------------------
    def update_inner(self, q_wb: Sequence[float], omega_b: Sequence[float], dt: float) -> list[float]:
        """Attitude, body-rate loops and mixer, from the AHRS estimate; returns normalised rotor commands.

        Written out in scalar floats per axis: this runs on every IMU sample.
        """
        if not self._armed:
            return self._off
        k2_rp, k2_yaw, r_rp, r_yaw, ki_rp, ki_yaw, i_lim, kr_rp, kd_rp, kr_yaw, jx, jy, jz = self._inner_c
        # Attitude error: q_e = q⁻¹ ⊗ q_sp, e = 2 sgn(w_e) v_e (body axes, small-angle rotation vector).
        w, x, y, z = q_wb
        sw, sx, sy, sz = self._q_sp
        if w * sw + x * sx + y * sy + z * sz < 0:
            sw, sx, sy, sz = -sw, -sx, -sy, -sz
        # ω_sp = K_att e, saturated
        px = k2_rp * (w * sx - x * sw - y * sz + z * sy)
        py = k2_rp * (w * sy + x * sz - y * sw - z * sx)
        pz = k2_yaw * (w * sz - x * sy + y * sx - z * sw)
        px = r_rp if px > r_rp else (-r_rp if px < -r_rp else px)
        py = r_rp if py > r_rp else (-r_rp if py < -r_rp else py)
        pz = r_yaw if pz > r_yaw else (-r_yaw if pz < -r_yaw else pz)
        # α = K_r (ω_sp − ω) + ∫ K_ri (ω_sp − ω) − K_d ω̇_filtered;  τ = J α
        wp, wq, wr = omega_b
        ex, ey, ez = px - wp, py - wq, pz - wr
        ix, iy, iz = self._ri
        if not self._saturated:
            ix += ki_rp * ex * dt
            iy += ki_rp * ey * dt
            iz += ki_yaw * ez * dt
            ix = i_lim if ix > i_lim else (-i_lim if ix < -i_lim else ix)
            iy = i_lim if iy > i_lim else (-i_lim if iy < -i_lim else iy)
            iz = i_lim if iz > i_lim else (-i_lim if iz < -i_lim else iz)
            self._ri = (ix, iy, iz)
        # Derivative on the measured roll/pitch rates, low-passed: ḋ = ω_f (ω̇ − d)
        dp, dq = self._rd
        w_prev = self._w_prev
        if w_prev is not None:
            if dt != self._d_dt:
                self._d_dt, self._d_b = dt, dt * self.k.rate_d_filter / (1.0 + dt * self.k.rate_d_filter)
            b = self._d_b
            dp += b * ((wp - w_prev[0]) / dt - dp)
            dq += b * ((wq - w_prev[1]) / dt - dq)
            self._rd = (dp, dq)
        self._w_prev = (wp, wq)
        thrust = self._thrust
        tx, ty, tz = jx * (kr_rp * ex + ix - kd_rp * dp), jy * (kr_rp * ey + iy - kd_rp * dq), jz * (kr_yaw * ez + iz)
        # The mixer's unsaturated case written in here, in one pass over the rotors (a call and a second loop per
        # sample cost as much as the rotors' arithmetic): t = B⁺ [T, τ], u = √(t/kT)/ω_max. A thrust outside
        # [0, t_max] hands the whole allocation to `_mixer`, which computes the same thrusts before it saturates.
        tmax, u_of_t = self._tmax, self._u_of_t
        cmd = []
        for a, b, c, d in self._mix:
            ti = a * thrust + b * tx + c * ty + d * tz
            if ti < 0.0 or ti > tmax:
                return self._mixer(thrust, tx, ty, tz)
            cmd.append(_sqrt(ti) * u_of_t)
        self._saturated = False
        return cmd

    def _mixer(self, thrust: float, tx: float, ty: float, tz: float) -> list[float]:
        """Rotor thrusts t = B⁺ [T, τ]; on saturation yaw is given up first, then the collective is shifted, then
        thrusts are clipped. Returns u = √(t/kT)/ω_max per rotor."""
        tmax = self._tmax
        # Explicit loops, not comprehensions, on this per-sample path: Python 3.11 builds and calls a function for
        # each comprehension, which costs more than the four rotors' arithmetic.
        t = []
        for a, b, c, d in self._mix:
            t.append(a * thrust + b * tx + c * ty + d * tz)
        lo = min(t)
        hi = max(t)
        sat = lo < 0.0 or hi > tmax
        if sat:
            t = [a * thrust + b * tx + c * ty for a, b, c, _ in self._mix]
            lo, hi = min(t), max(t)
            if hi - lo <= tmax:
                shift = -lo if lo < 0 else (tmax - hi if hi > tmax else 0.0)
                t = [ti + shift for ti in t]
            t = [0.0 if ti < 0.0 else (tmax if ti > tmax else ti) for ti in t]
        self._saturated = sat
        u = self._u_of_t
        sqrt = math.sqrt
        cmd = []
        for ti in t:
            cmd.append(sqrt(ti) * u)
        return cmd


def _attitude_from_thrust(fx: float, fy: float, fz: float, yaw: float) -> list[float]:
    """Quaternion ``[w, x, y, z]`` whose body z axis is along −f (N, NED) and whose heading is ``yaw`` (rad).

    z_b = −f/|f|; y_b = z_b × x_c / |·| with x_c the heading direction; x_b = y_b × z_b; then R → q.
    """
    n = math.sqrt(fx * fx + fy * fy + fz * fz)
    zx, zy, zz = -fx / n, -fy / n, -fz / n
    cx, cy = math.cos(yaw), math.sin(yaw)
    # y = z × (cx, cy, 0)
    yx, yy, yz = -zz * cy, zz * cx, zx * cy - zy * cx
    m = math.sqrt(yx * yx + yy * yy + yz * yz)
    yx, yy, yz = yx / m, yy / m, yz / m
    # x = y × z
    xx, xy, xz = yy * zz - yz * zy, yz * zx - yx * zz, yx * zy - yy * zx
    return quat_from_axes(xx, xy, xz, yx, yy, yz, zx, zy, zz)
