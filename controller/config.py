"""[control]: the flight controller's limits and its design knobs, as a user sets them; `limits_for` turns the limits
and the airframe into the saturations the controller flies with, and `controller.tuning.design_for` turns the
knobs (and any explicit gains in [control.gains]) into the gains.

The airframe bounds what may be asked: the tilt can never exceed the angle at which the usable thrust still holds
the vehicle's weight, and the wind-holding authority (the velocity integrator) is the share of that tilt's
horizontal acceleration not kept back for gusts and manoeuvres.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from landsim.airframes.airframe import Airframe
from landsim.controller.flight_control import Limits
from landsim.core.config import param
from landsim.core.errors import ConfigError


def _gain(doc: str, unit: str) -> float | None:
    # A P gain must act (above 0); an integral or derivative gain of 0 drops the term.
    return param(None, lo=0.0 if " P " not in doc else 1e-3, hi=1e4, unit=unit, doc=f"{doc}; unset: designed")


@dataclass(frozen=True)
class GainOverrides:
    """[control.gains]: explicit gains that replace the design's; a gain left unset keeps the designed one.

    `landsim tune` reports the margins of a loop with its given gains, and designs the loops outside it on it.
    """

    pos_xy: float | None = _gain("horizontal position P gain", "1/s")
    pos_z: float | None = _gain("vertical position P gain", "1/s")
    vel_xy: float | None = _gain("horizontal velocity P gain", "1/s")
    vel_xy_i: float | None = _gain("horizontal velocity I gain", "1/s²")
    vel_z: float | None = _gain("vertical velocity P gain", "1/s")
    vel_z_i: float | None = _gain("vertical velocity I gain", "1/s²")
    att_rp: float | None = _gain("roll/pitch attitude P gain", "1/s")
    att_yaw: float | None = _gain("yaw attitude P gain", "1/s")
    rate_rp: float | None = _gain("roll/pitch rate P gain", "1/s")
    rate_rp_i: float | None = _gain("roll/pitch rate I gain", "1/s²")
    rate_rp_d: float | None = _gain("roll/pitch rate D gain", "s")
    rate_yaw: float | None = _gain("yaw rate P gain", "1/s")
    rate_yaw_i: float | None = _gain("yaw rate I gain", "1/s²")

    def given(self) -> tuple[tuple[str, float], ...]:
        """The gains set, as (name, value) pairs."""
        return tuple((k, v) for k, v in ((f, getattr(self, f)) for f in self.__dataclass_fields__) if v is not None)


@dataclass(frozen=True)
class ControlConfig:
    """[control]: the cascade's limits and the design knobs of its gains (`landsim tune`; controller/tuning.py).

    Each loop is designed on the closed loop below it, innermost first: the roll/pitch rate loop crosses over at
    rate_crossover_radps, the attitude loop that over att_ratio, the horizontal velocity loop that over vel_ratio, the
    position loop that over pos_ratio; a loop that misses the margin targets at its crossover is designed at the
    highest lower crossover that meets them.
    """

    tilt_max_deg: float = param(45.0, lo=5.0, hi=70.0, unit="deg", doc="largest tilt; capped by the airframe's thrust (see thrust_margin)")
    accel_xy_mps2: float = param(3.0, lo=0.5, hi=20.0, unit="m/s²", doc="largest horizontal acceleration (PX4's MPC_ACC_HOR); where holding the wind takes more than half of it, the wind's share plus as much again (at most this much more), within the tilt")
    speed_xy_mps: float = param(5.0, lo=0.5, hi=30.0, unit="m/s", doc="largest horizontal speed")
    speed_up_mps: float = param(3.0, lo=0.2, hi=15.0, unit="m/s", doc="largest climb rate")
    speed_down_mps: float = param(2.5, lo=0.2, hi=15.0, unit="m/s", doc="largest descent rate")
    thrust_margin: float = param(0.7, lo=0.2, hi=1.0, doc="share of the rotors' total thrust a tilted hover may use; the tilt cap is acos(W / (margin · T_max))")
    gust_reserve: float = param(0.4, lo=0.0, hi=0.9, doc="share of the tilt's horizontal acceleration kept back from the wind-holding integrator, for gusts")
    rate_crossover_radps: float = param(24.0, lo=2.0, hi=200.0, unit="rad/s", doc="roll/pitch rate-loop crossover: the bandwidth every horizontal loop follows from")
    yaw_rate_crossover_radps: float = param(5.0, lo=0.5, hi=50.0, unit="rad/s", doc="yaw rate-loop crossover (the yaw attitude loop crosses at a quarter of it)")
    att_ratio: float = param(2.5, lo=1.2, hi=20.0, doc="rate-loop crossover over roll/pitch attitude-loop crossover")
    vel_ratio: float = param(2.0, lo=1.2, hi=20.0, doc="attitude-loop crossover over horizontal velocity-loop crossover")
    pos_ratio: float = param(3.0, lo=1.2, hi=20.0, doc="velocity-loop crossover over horizontal position-loop crossover")
    vel_pi_ratio: float = param(4.0, lo=1.5, hi=50.0, doc="horizontal velocity-loop crossover over its PI zero (lower: more integral action against the wind)")
    vz_crossover_radps: float = param(3.0, lo=0.3, hi=50.0, unit="rad/s", doc="vertical velocity-loop crossover")
    z_pos_ratio: float = param(3.0, lo=1.2, hi=20.0, doc="vertical velocity-loop crossover over vertical position-loop crossover")
    gain_margin_min_db: float = param(6.0, lo=0.0, hi=30.0, unit="dB", doc="gain margin the design aims for in every loop")
    phase_margin_min_deg: float = param(45.0, lo=0.0, hi=85.0, unit="deg", doc="phase margin the design aims for in every loop")
    gains: GainOverrides = field(default_factory=GainOverrides, metadata={"doc": "explicit gains replacing the design's: the [control.gains] table"})

    def cross_check(self) -> None:
        """Checks across fields (run by `landsim.core.config.build`)."""
        if self.speed_down_mps > 3.0 * self.speed_up_mps:
            raise ConfigError(f"speed_down_mps = {self.speed_down_mps} m/s is more than three times speed_up_mps = "
                              f"{self.speed_up_mps} m/s: a descent that fast cannot be stopped by the climb authority; "
                              "lower it or raise speed_up_mps.", field="speed_down_mps")


def airframe_tilt_cap(af: Airframe, gravity: float, thrust_margin: float) -> float:
    """The largest tilt (rad) at which ``thrust_margin`` of the rotors' total thrust still holds the weight:
    acos(m g / (margin · T_max)); 0 when it cannot even hover."""
    ratio = af.mass * gravity / (thrust_margin * af.n_rotors * af.thrust_max)
    return math.acos(ratio) if ratio < 1.0 else 0.0


def limits_for(cfg: ControlConfig, af: Airframe, gravity: float) -> Limits:
    """The controller's saturations from ``[control]`` and the airframe (m/s, rad, m/s²)."""
    tilt = min(math.radians(cfg.tilt_max_deg), airframe_tilt_cap(af, gravity, cfg.thrust_margin))
    return Limits(v_xy=cfg.speed_xy_mps, v_up=cfg.speed_up_mps, v_down=cfg.speed_down_mps, tilt=tilt,
                  a_xy=cfg.accel_xy_mps2, integ_a=(1.0 - cfg.gust_reserve) * gravity * math.tan(tilt))
