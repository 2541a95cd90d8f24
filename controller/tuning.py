"""Gain design by loop shaping on the linearised hover model, with python-control.

Each loop of the cascade is designed on the plant that the loop below it leaves, innermost first:

======== =================================================== ============== ============
loop     plant (linearised about hover)                      controller     crossover
======== =================================================== ============== ============
rate     e^{−sT} / (s (τ_m s + 1))   (α command → body rate)  PID            ω_rate
attitude T_rate(s) / s                                        P              ω_rate / 2.5
velocity T_att(s) / s   (a command → velocity, via tilt)      PI             ω_att / 2.5
position T_vel(s) / s                                         P              ω_vel / 3
======== =================================================== ============== ============

T_x is the closed loop of the level below; T is the sample-and-hold and computation delay of the inner loop.
The vertical axis has no attitude stage: its velocity plant is the motor lag e^{−sT}/(s (τ_m s + 1)).
The roll/pitch rate PID is K (1 + ω_i/s + T_d s/(1 + s/ω_f)) with T_d = τ_m, whose zero cancels the motor lag (the
derivative acts on the measured rate, low-passed at ω_f = 5/τ_m); the other PI zeros sit at ω_c/4 (ω_c/5 in the
rate loops). A gain is the one that puts |C P(jω_c)| = 1 at the loop's chosen crossover; the margins and step
metrics reported are python-control's on the resulting loop (`control.margin`, `control.step_info`).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import control
import numpy as np

from landsim.airframes.airframe import load_airframe
from landsim.controller.flight_control import Gains

#: Derivative filter of the rate loop: ω_f = N / τ_m.
RATE_D_FILTER_N = 5.0


@dataclass(frozen=True, slots=True)
class LoopReport:
    """One loop's design: gains (kd in s, 0 without a derivative), margins (dB, deg), crossover (rad/s) and
    closed-loop step metrics."""

    name: str
    kp: float
    ki: float
    kd: float
    crossover: float
    gain_margin_db: float
    phase_margin_deg: float
    rise_time_s: float
    overshoot_pct: float
    settling_time_s: float


@dataclass(frozen=True, slots=True)
class Design:
    """The gains and the report of every loop."""

    gains: Gains
    loops: tuple[LoopReport, ...]


def _shape(wi: float, td: float = 0.0, wf: float = 0.0) -> control.TransferFunction:
    """Controller shape 1 + ω_i/s + T_d s/(1 + s/ω_f) (terms dropped when zero)."""
    c = control.tf([1.0, wi], [1.0, 0.0]) if wi > 0 else control.tf([1.0], [1.0])
    if td > 0:
        c = c + control.tf([td, 0.0], [1.0 / wf, 1.0])
    return c


def _gain(plant: control.TransferFunction, shape: control.TransferFunction, wc: float) -> float:
    """Gain K that makes |K · shape · P(jω_c)| = 1."""
    return 1.0 / abs(control.evalfr(shape * plant, 1j * wc))


def _report(name: str, loop: control.TransferFunction, kp: float, ki: float, wc: float, kd: float = 0.0
            ) -> tuple[LoopReport, control.TransferFunction]:
    gm, pm, _, _ = control.margin(loop)
    closed = control.minreal(control.feedback(loop, 1), verbose=False)
    info = control.step_info(closed)
    gm_db = float(20 * np.log10(gm)) if np.isfinite(gm) and gm > 0 else float("inf")
    return (
        LoopReport(name, float(kp), float(ki), float(kd), wc, gm_db, float(pm), float(info["RiseTime"]), float(info["Overshoot"]), float(info["SettlingTime"])),
        closed,
    )


@lru_cache(maxsize=None)
def design_gains(
    airframe: str,
    inner_rate_hz: float = 200.0,
    w_rate: float = 24.0,
    w_yaw: float = 5.0,
    att_ratio: float = 2.5,
    vel_zero: float = 4.0,
    pos_ratio: float = 3.0,
) -> Design:
    """Design every loop for ``airframe`` at the given inner-loop rate (Hz).

    Args:
        airframe: airframe name.
        inner_rate_hz: attitude/rate loop rate; its sample-and-hold plus one-sample computation delay is 1.5/rate.
        w_rate: roll/pitch rate-loop crossover (rad/s); the outer crossovers follow from it (see module docstring).
        w_yaw: yaw rate-loop crossover (rad/s).
        att_ratio: rate-loop crossover over attitude-loop crossover (the cascade's separation).
        vel_zero: velocity-loop crossover over its PI zero (lower: more integral action against wind).
        pos_ratio: velocity-loop crossover over position-loop crossover.
    """
    af = load_airframe(airframe)
    delay = 1.5 / inner_rate_hz
    num, den = control.pade(delay, 2)
    d = control.tf(num, den)
    motor = control.tf([1.0], [af.motor_tau, 1.0])
    integ = control.tf([1.0], [1.0, 0.0])
    loops = []

    def loop(name: str, plant: control.TransferFunction, wc: float, pi: bool, zero: float = 4.0, td: float = 0.0,
             wf: float = 0.0) -> tuple[float, float, control.TransferFunction]:
        wi = wc / zero if pi else 0.0
        shape = _shape(wi, td, wf)
        k = _gain(plant, shape, wc)
        rep, closed = _report(name, k * shape * plant, k, k * wi, wc, k * td)
        loops.append(rep)
        return k, k * wi, closed

    rate_plant = d * motor * integ
    # The rate loops have the least phase to spare (motor lag and delay): their PI zeros sit lower, and the
    # roll/pitch derivative's zero cancels the motor lag.
    td, wf = af.motor_tau, RATE_D_FILTER_N / af.motor_tau
    kr, kri, t_rate = loop("roll/pitch rate", rate_plant, w_rate, True, zero=5.0, td=td, wf=wf)
    kry, kryi, _ = loop("yaw rate", rate_plant, w_yaw, True, zero=5.0)
    w_att = w_rate / att_ratio
    ka, _, t_att = loop("roll/pitch attitude", t_rate * integ, w_att, False)
    # Yaw attitude: the yaw-rate loop's closed loop is close to first order at w_yaw.
    kay, _, _ = loop("yaw attitude", control.tf([w_yaw], [1.0, w_yaw]) * integ, w_yaw / 4.0, False)
    w_vel = w_att / 2.5
    kv, kvi, t_vel = loop("horizontal velocity", t_att * integ, w_vel, True, zero=vel_zero)
    kp, _, _ = loop("horizontal position", t_vel * integ, w_vel / pos_ratio, False)
    vz_plant = d * motor * integ
    w_vz = 3.0
    kvz, kvzi, t_vz = loop("vertical velocity", vz_plant, w_vz, True)
    kpz, _, _ = loop("vertical position", t_vz * integ, w_vz / 3.0, False)
    gains = Gains(**{
        name: float(v) for name, v in dict(
            pos_xy=kp, pos_z=kpz, vel_xy=kv, vel_xy_i=kvi, vel_z=kvz, vel_z_i=kvzi,
            att_rp=ka, att_yaw=kay, rate_rp=kr, rate_rp_i=kri, rate_rp_d=kr * td, rate_d_filter=wf, rate_yaw=kry,
            rate_yaw_i=kryi,
        ).items()
    })
    return Design(gains, tuple(loops))
