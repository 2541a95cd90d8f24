"""Guidance: the landing state machine and the land detector.

Guidance reads onboard estimates only (`GuidanceInput`): the navigation estimate and the controller's commanded
collective. Every transition is recorded with its time and reason.

The GPS-only landing (the ArUco paper's baseline) uses APPROACH → DESCEND → TOUCHDOWN → DISARMED. The phases of
the vision-guided landing (SEARCH, IDENTIFY, ALIGN, FINAL, ABORT) share the same enum and transition record.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

from scenarios.model import GuidanceConfig
from vehicle.flight_control import Setpoint


class Phase(StrEnum):
    """Guidance phases."""

    HOLD = "hold"
    APPROACH = "approach"
    SEARCH = "search"
    IDENTIFY = "identify"
    ALIGN = "align"
    DESCEND = "descend"
    FINAL = "final"
    TOUCHDOWN = "touchdown"
    DISARMED = "disarmed"
    ABORT = "abort"


@dataclass(frozen=True, slots=True)
class Transition:
    """A phase change at time t (s), with the reason in words."""

    t: float
    src: Phase
    dst: Phase
    reason: str


@dataclass(frozen=True, slots=True)
class GuidanceInput:
    """What guidance sees each guidance step.

    Attributes:
        t: time (s).
        p_w: estimated position NED (m), length 3.
        v_w: estimated velocity NED (m/s), length 3.
        thrust_ratio: commanded collective thrust over hover thrust (controller output; 1 in hover).
    """

    t: float
    p_w: tuple[float, float, float]
    v_w: tuple[float, float, float]
    thrust_ratio: float


class LandDetector:
    """Declares ground contact when a commanded descent has stalled, like PX4's land detector.

    Contact means the estimated vertical speed stays below a fraction of the commanded descent rate while the
    commanded collective is below hover (the velocity integrator unloading against the ground) for ``hold_s``.
    """

    def __init__(self, descent_rate: float, hold_s: float, speed_fraction: float = 0.3, thrust_ratio_max: float = 0.85) -> None:
        self.v_max = speed_fraction * descent_rate
        self.thrust_max = thrust_ratio_max
        self.hold_s = hold_s
        self._since: float | None = None

    def update(self, inp: GuidanceInput) -> bool:
        """True once the contact condition has held for ``hold_s``."""
        if abs(inp.v_w[2]) < self.v_max and inp.thrust_ratio < self.thrust_max:
            if self._since is None:
                self._since = inp.t
            return inp.t - self._since >= self.hold_s
        self._since = None
        return False

    def reason(self) -> str:
        """Words for the transition log."""
        return f"land detector: |v_z| < {self.v_max:.2f} m/s and thrust < {self.thrust_max:.2f} of hover for {self.hold_s:.1f} s"


class StateMachine:
    """Base: the current phase, the transition log and the setpoint last sent."""

    def __init__(self, initial: Phase, t0: float = 0.0) -> None:
        self.phase = initial
        self.transitions: list[Transition] = [Transition(t0, initial, initial, "start")]

    def _go(self, t: float, dst: Phase, reason: str) -> None:
        self.transitions.append(Transition(t, self.phase, dst, reason))
        self.phase = dst

    @property
    def done(self) -> bool:
        """The mission has ended (disarmed on the ground)."""
        return self.phase == Phase.DISARMED

    @property
    def aborted(self) -> bool:
        """An abort was declared at some point."""
        return any(tr.dst == Phase.ABORT for tr in self.transitions)


class HoldGuidance(StateMachine):
    """Hold a position and heading for the whole trial."""

    def __init__(self, p_w: tuple[float, float, float], yaw: float) -> None:
        super().__init__(Phase.HOLD)
        self._sp = Setpoint("position", p_w, (0.0, 0.0, 0.0), yaw)

    def step(self, inp: GuidanceInput) -> Setpoint:
        """The hold setpoint."""
        return self._sp


class GpsLandingGuidance(StateMachine):
    """GPS-only landing: fly to the pad's surveyed position at cruise height, descend at a fixed rate, detect
    touchdown, disarm.

    Args:
        cfg: thresholds.
        pad_p_w: surveyed pad centre NED (m); its z is the ground.
        yaw: heading to hold (rad).
        p0_w: estimated start position (m), where the approach carrot starts.
    """

    def __init__(self, cfg: GuidanceConfig, pad_p_w: tuple[float, float, float], yaw: float, p0_w: tuple[float, float, float]) -> None:
        super().__init__(Phase.APPROACH)
        self.cfg = cfg
        self.pad = pad_p_w
        self.yaw = yaw
        self._carrot = [p0_w[0], p0_w[1]]
        self._cruise_z = pad_p_w[2] - cfg.cruise_height_m
        self._t_last: float | None = None
        self._over_since: float | None = None
        self._detector = LandDetector(cfg.descent_rate_mps, cfg.land_detect_s)

    def step(self, inp: GuidanceInput) -> Setpoint:
        """Advance the state machine one guidance step and return the setpoint."""
        cfg = self.cfg
        dt = 0.0 if self._t_last is None else inp.t - self._t_last
        self._t_last = inp.t
        if self.phase == Phase.APPROACH:
            # A carrot moves toward the pad at cruise speed; the controller tracks it with velocity feed-forward.
            dx, dy = self.pad[0] - self._carrot[0], self.pad[1] - self._carrot[1]
            dist = math.hypot(dx, dy)
            step = min(dist, cfg.cruise_speed_mps * dt)
            vff = (0.0, 0.0)
            if dist > 1e-9:
                self._carrot[0] += dx / dist * step
                self._carrot[1] += dy / dist * step
                if step < dist:
                    vff = (dx / dist * cfg.cruise_speed_mps, dy / dist * cfg.cruise_speed_mps)
            err = math.hypot(self.pad[0] - inp.p_w[0], self.pad[1] - inp.p_w[1])
            if err < cfg.arrive_radius_m and math.hypot(inp.v_w[0], inp.v_w[1]) < 0.3:
                self._over_since = inp.t if self._over_since is None else self._over_since
                if inp.t - self._over_since >= cfg.settle_s:
                    self._go(inp.t, Phase.DESCEND, f"over the surveyed pad position (GPS {err:.2f} m) for {cfg.settle_s:.1f} s")
            else:
                self._over_since = None
            return Setpoint("position", (self._carrot[0], self._carrot[1], self._cruise_z), (vff[0], vff[1], 0.0), self.yaw)
        if self.phase == Phase.DESCEND:
            if self._detector.update(inp):
                self._go(inp.t, Phase.TOUCHDOWN, self._detector.reason())
                return Setpoint("disarm", yaw=self.yaw)
            return Setpoint("land", (self.pad[0], self.pad[1], self.pad[2]), (0.0, 0.0, cfg.descent_rate_mps), self.yaw)
        if self.phase == Phase.TOUCHDOWN:
            self._go(inp.t, Phase.DISARMED, "rotors stopped")
        return Setpoint("disarm", yaw=self.yaw)
