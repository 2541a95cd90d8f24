"""[control]: the flight controller's limits, as a user sets them; `limits_for` turns them and the airframe into the
saturations the controller flies with.

The airframe bounds what may be asked: the tilt can never exceed the angle at which the usable thrust still holds
the vehicle's weight, and the wind-holding authority (the velocity integrator) is the share of that tilt's
horizontal acceleration not kept back for gusts and manoeuvres.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from landsim.airframes.airframe import Airframe
from landsim.controller.flight_control import Limits
from landsim.core.config import param
from landsim.core.errors import ConfigError


@dataclass(frozen=True)
class ControlConfig:
    """[control]: the cascade's limits (the gains come from the design, `landsim tune`)."""

    tilt_max_deg: float = param(45.0, lo=5.0, hi=70.0, unit="deg", doc="largest tilt; capped by the airframe's thrust (see thrust_margin)")
    accel_xy_mps2: float = param(3.0, lo=0.5, hi=20.0, unit="m/s²", doc="largest horizontal acceleration (PX4's MPC_ACC_HOR); where holding the wind takes more than half of it, the wind's share plus as much again (at most this much more), within the tilt")
    speed_xy_mps: float = param(5.0, lo=0.5, hi=30.0, unit="m/s", doc="largest horizontal speed")
    speed_up_mps: float = param(3.0, lo=0.2, hi=15.0, unit="m/s", doc="largest climb rate")
    speed_down_mps: float = param(2.5, lo=0.2, hi=15.0, unit="m/s", doc="largest descent rate")
    thrust_margin: float = param(0.7, lo=0.2, hi=1.0, doc="share of the rotors' total thrust a tilted hover may use; the tilt cap is acos(W / (margin · T_max))")
    gust_reserve: float = param(0.4, lo=0.0, hi=0.9, doc="share of the tilt's horizontal acceleration kept back from the wind-holding integrator, for gusts")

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
