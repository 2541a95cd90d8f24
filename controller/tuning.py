"""Gain design by loop shaping on the linearised hover model, with python-control.

Each loop of the cascade is designed on the plant that the loop below it leaves, innermost first:

======== =================================================== ============== ============
loop     plant (linearised about hover)                      controller     crossover
======== =================================================== ============== ============
rate     e^{−sT} / (s (τ_m s + 1))   (α command → body rate)  PID            ω_rate (24)
attitude T_rate(s) / s                                        P              ω_rate / att_ratio (2.5)
velocity T_att(s) / s   (a command → velocity, via tilt)      PI             ω_att / vel_ratio (2.0)
position T_vel(s) / s                                         P              ω_vel / pos_ratio (3)
======== =================================================== ============== ============

The knobs (crossovers, ratios, the margins aimed for, explicit gains) come from the scenario's ``[control]``
(`design_for`; controller/config.py); the defaults are in parentheses.

T_x is the closed loop of the level below; T is the sample-and-hold and computation delay of the inner loop.
The vertical axis has no attitude stage: its velocity plant is the motor lag e^{−sT}/(s (τ_m s + 1)).
The roll/pitch rate PID is K (1 + ω_i/s + T_d s/(1 + s/ω_f)) with T_d = τ_m, whose zero cancels the motor lag (the
derivative acts on the measured rate, low-passed at ω_f = 5/τ_m); the other PI zeros sit at ω_c/4 (ω_c/vel_pi_ratio in the
horizontal velocity loop, ω_c/5 in the rate loops). A gain is the one that puts |C P(jω_c)| = 1 at the loop's chosen crossover; the margins and step
metrics reported are python-control's on the resulting loop (`control.margin`, `control.step_info`).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import lru_cache

import control
import numpy as np

from landsim.airframes.airframe import load_airframe
from landsim.controller.config import ControlConfig
from landsim.controller.flight_control import Gains

#: Derivative filter of the rate loop: ω_f = N / τ_m.
RATE_D_FILTER_N = 5.0


@dataclass(frozen=True, slots=True)
class LoopReport:
    """One loop's design: gains (kd in s, 0 without a derivative), margins (dB, deg), crossover (rad/s: the one
    designed, or with explicit gains the one they give), the crossover asked for (rad/s), whether explicit gains
    replaced the design, and closed-loop step metrics (NaN until `with_step_metrics` computes them: a trial needs
    only the gains, and the step responses cost more than the rest of the design)."""

    name: str
    kp: float
    ki: float
    kd: float
    crossover: float
    gain_margin_db: float
    phase_margin_deg: float
    crossover_asked: float = math.nan
    explicit: bool = False
    rise_time_s: float = math.nan
    overshoot_pct: float = math.nan
    settling_time_s: float = math.nan


@dataclass(frozen=True)
class Design:
    """The gains and the report of every loop; ``open_loops`` and ``closed_loops`` are each loop's L = C P and
    L / (1 + L) (python-control transfer functions, in the order of ``loops``), for Bode and step plots."""

    gains: Gains
    loops: tuple[LoopReport, ...]
    open_loops: tuple[control.TransferFunction, ...] = ()
    closed_loops: tuple[control.TransferFunction, ...] = ()
    targets: tuple[float, float] = (6.0, 45.0)


#: The gains of each loop, (P, I, D) names in `Gains` (None: the loop has no such term).
LOOP_GAINS = {
    "roll/pitch rate": ("rate_rp", "rate_rp_i", "rate_rp_d"),
    "yaw rate": ("rate_yaw", "rate_yaw_i", None),
    "roll/pitch attitude": ("att_rp", None, None),
    "yaw attitude": ("att_yaw", None, None),
    "horizontal velocity": ("vel_xy", "vel_xy_i", None),
    "horizontal position": ("pos_xy", None, None),
    "vertical velocity": ("vel_z", "vel_z_i", None),
    "vertical position": ("pos_z", None, None),
}

#: The design lowers a loop's crossover in steps of this factor, to at most `MIN_CROSSOVER_SHARE` of the one asked
#: for, until the loop meets the margin targets.
CROSSOVER_STEP, MIN_CROSSOVER_SHARE = 0.97, 0.2


def _pid(kp: float, ki: float, kd: float, wf: float) -> control.TransferFunction:
    """C = kp + ki/s + kd s/(1 + s/ω_f) (terms dropped when zero)."""
    c = control.tf([kp, ki], [1.0, 0.0]) if ki else control.tf([kp], [1.0])
    if kd:
        c = c + control.tf([kd, 0.0], [1.0 / wf, 1.0])
    return c


def _shape(wi: float, td: float = 0.0, wf: float = 0.0) -> control.TransferFunction:
    """Controller shape 1 + ω_i/s + T_d s/(1 + s/ω_f) (terms dropped when zero)."""
    return _pid(1.0, wi, td, wf)


def _gain(plant: control.TransferFunction, shape: control.TransferFunction, wc: float) -> float:
    """Gain K that makes |K · shape · P(jω_c)| = 1."""
    return 1.0 / abs(control.evalfr(shape * plant, 1j * wc))


def _margins(loop: control.TransferFunction) -> tuple[float, float, float]:
    """Gain margin (dB, inf when the phase never crosses −180°), phase margin (deg) and gain-crossover (rad/s)."""
    gm, pm, _, wcp = control.margin(loop)
    gm_db = float(20 * np.log10(gm)) if np.isfinite(gm) and gm > 0 else float("inf")
    return gm_db, float(pm), float(wcp)


def _report(name: str, loop: control.TransferFunction, kp: float, ki: float, wc: float, kd: float = 0.0,
            asked: float = math.nan, explicit: bool = False) -> tuple[LoopReport, control.TransferFunction]:
    gm_db, pm, wcp = _margins(loop)
    closed = control.minreal(control.feedback(loop, 1), verbose=False)
    return LoopReport(name, float(kp), float(ki), float(kd), wcp if explicit else wc, gm_db, pm, asked, explicit), closed


def with_step_metrics(d: Design) -> Design:
    """``d`` with every loop's closed-loop step metrics (`control.step_info`: rise time, overshoot, settling time)."""
    loops = []
    for rep, closed in zip(d.loops, d.closed_loops):
        info = control.step_info(closed)
        loops.append(dataclasses.replace(rep, rise_time_s=float(info["RiseTime"]), overshoot_pct=float(info["Overshoot"]),
                                         settling_time_s=float(info["SettlingTime"])))
    return dataclasses.replace(d, loops=tuple(loops))


@lru_cache(maxsize=None)
def design_gains(
    airframe: str,
    inner_rate_hz: float = 200.0,
    w_rate: float = ControlConfig.rate_crossover_radps,  # the defaults are [control]'s (one place)
    w_yaw: float = ControlConfig.yaw_rate_crossover_radps,
    att_ratio: float = ControlConfig.att_ratio,
    vel_zero: float = ControlConfig.vel_pi_ratio,
    pos_ratio: float = ControlConfig.pos_ratio,
    vel_ratio: float = ControlConfig.vel_ratio,
    w_vz: float = ControlConfig.vz_crossover_radps,
    z_pos_ratio: float = ControlConfig.z_pos_ratio,
    gm_min_db: float = ControlConfig.gain_margin_min_db,
    pm_min_deg: float = ControlConfig.phase_margin_min_deg,
    explicit: tuple[tuple[str, float], ...] = (),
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
        vel_ratio: attitude-loop crossover over velocity-loop crossover.
        w_vz: vertical velocity-loop crossover (rad/s); z_pos_ratio: it over the vertical position-loop crossover.
        gm_min_db, pm_min_deg: margins every designed loop aims for: where the crossover asked for misses them, the
            loop is designed at the highest crossover down to 0.2 of it (in steps of 3 %) that meets them.
        explicit: (name, value) gains of `Gains` that replace the design's; the loop is then analysed with them,
            and the loops outside it are designed on it.
    """
    af = load_airframe(airframe)
    given = dict(explicit)
    delay = 1.5 / inner_rate_hz
    num, den = control.pade(delay, 2)
    d = control.tf(num, den)
    motor = control.tf([1.0], [af.motor_tau, 1.0])
    integ = control.tf([1.0], [1.0, 0.0])
    loops: list[LoopReport] = []
    opens: list[control.TransferFunction] = []
    closeds: list[control.TransferFunction] = []
    values: dict[str, float] = {}

    def loop(name: str, plant: control.TransferFunction, wc: float, pi: bool, zero: float = 4.0, td: float = 0.0,
             wf: float = 0.0) -> tuple[float, control.TransferFunction]:
        """Design (or, with explicit gains, analyse) one loop; its achieved crossover and closed loop."""
        names = LOOP_GAINS[name]
        asked = wc
        mine = [n for n in names if n is not None and n in given]
        if mine:
            # Explicit gains: the designed ones at the asked crossover, replaced where given.
            k = _gain(plant, _shape(wc / zero if pi else 0.0, td, wf), wc)
            kp, ki, kd = k, (k * wc / zero if pi else 0.0), k * td
            kp, ki, kd = (given.get(n, v) if n is not None else v for n, v in zip(names, (kp, ki, kd)))
        else:
            while True:
                wi = wc / zero if pi else 0.0
                shape = _shape(wi, td, wf)
                k = _gain(plant, shape, wc)
                gm_db, pm, _ = _margins(k * shape * plant)
                if (gm_db >= gm_min_db and pm >= pm_min_deg) or wc * CROSSOVER_STEP < MIN_CROSSOVER_SHARE * asked:
                    break
                wc *= CROSSOVER_STEP
            kp, ki, kd = k, k * wi, k * td
        open_loop = _pid(kp, ki, kd, wf) * plant
        rep, closed = _report(name, open_loop, kp, ki, wc, kd, asked, bool(mine))
        loops.append(rep)
        opens.append(open_loop)
        closeds.append(closed)
        for n, v in zip(names, (kp, ki, kd)):
            if n is not None:
                values[n] = float(v)
        return (rep.crossover if math.isfinite(rep.crossover) else asked), closed

    rate_plant = d * motor * integ
    # The rate loops have the least phase to spare (motor lag and delay): their PI zeros sit lower, and the
    # roll/pitch derivative's zero cancels the motor lag.
    td, wf = af.motor_tau, RATE_D_FILTER_N / af.motor_tau
    w_r, t_rate = loop("roll/pitch rate", rate_plant, w_rate, True, zero=5.0, td=td, wf=wf)
    w_y, _ = loop("yaw rate", rate_plant, w_yaw, True, zero=5.0)
    w_att, t_att = loop("roll/pitch attitude", t_rate * integ, w_r / att_ratio, False)
    # Yaw attitude: the yaw-rate loop's closed loop is close to first order at its crossover.
    loop("yaw attitude", control.tf([w_y], [1.0, w_y]) * integ, w_y / 4.0, False)
    w_vel, t_vel = loop("horizontal velocity", t_att * integ, w_att / vel_ratio, True, zero=vel_zero)
    loop("horizontal position", t_vel * integ, w_vel / pos_ratio, False)
    vz_plant = d * motor * integ
    w_z, t_vz = loop("vertical velocity", vz_plant, w_vz, True)
    loop("vertical position", t_vz * integ, w_z / z_pos_ratio, False)
    gains = Gains(rate_d_filter=float(wf), **values)
    return Design(gains, tuple(loops), tuple(opens), tuple(closeds), (gm_min_db, pm_min_deg))


def design_for(cfg: ControlConfig, airframe: str, inner_rate_hz: float) -> Design:
    """The design of ``[control]``'s knobs and explicit gains for ``airframe`` at ``inner_rate_hz`` (Hz)."""
    return design_gains(
        airframe, inner_rate_hz, w_rate=cfg.rate_crossover_radps, w_yaw=cfg.yaw_rate_crossover_radps,
        att_ratio=cfg.att_ratio, vel_zero=cfg.vel_pi_ratio, pos_ratio=cfg.pos_ratio, vel_ratio=cfg.vel_ratio,
        w_vz=cfg.vz_crossover_radps, z_pos_ratio=cfg.z_pos_ratio, gm_min_db=cfg.gain_margin_min_db,
        pm_min_deg=cfg.phase_margin_min_deg, explicit=cfg.gains.given(),
    )
