"""Offboard guidance: an external program flies the vehicle (`[guidance] mode = "offboard"`).

The program's setpoints and commands arrive as core messages (`OffboardSetpoint`, `OffboardCommand`); this module
never sees how they travelled (the MAVLink link is wired by the loop). Phases:

    HOLD ──mode offboard──▶ OFFBOARD ──setpoints stop / link lost──▶ FAILSAFE ──offboard_hold_s──▶ DESCEND
      │                        │                                                                      │
      └──no program for offboard_start_s, or land──────────────────────────────────────────────────▶ DESCEND
    DESCEND ──land detector──▶ TOUCHDOWN ──▶ DISARMED;   TAKEOFF climbs to the commanded height, then HOLD.

The failsafe: once the setpoints are older than ``offboard_timeout_s`` (or the peer disconnects) the vehicle holds
where it is for ``offboard_hold_s``, then lands there. Offboard is entered again only by a new mode command, with
setpoints streaming (as PX4 requires), so a program that comes back does not jerk the vehicle unasked.
"""
from __future__ import annotations

import math

from landsim.core.messages import CommandReply, OffboardCommand, OffboardSetpoint, Setpoint
from landsim.guidance.config import GuidanceConfig
from landsim.guidance.state_machine import GuidanceInput, LandDetector, Phase, StateMachine

#: Gain (1/s) that turns a position axis into a velocity when the setpoint mixes position and velocity axes: the
#: controller flies either all positions (with velocity feed-forward) or all velocities.
MIXED_POSITION_GAIN = 1.0
#: A takeoff has arrived within this distance of its height (m).
TAKEOFF_TOLERANCE_M = 0.3
#: Modes a mode command may ask for.
COMMANDABLE = (Phase.OFFBOARD, Phase.HOLD, Phase.DESCEND)


class OffboardGuidance(StateMachine):
    """Guidance handed to an external program; see the module docstring for the phases and the failsafe.

    Args:
        cfg: ``[guidance]``: the descent rate of a landing, the land detector and the offboard timeouts.
        p0_w: estimated start position NED (m): the first hold.
        yaw: heading to hold until a setpoint sets one (rad).
        ground_z: NED z of the ground (m), for the takeoff height.
    """

    def __init__(self, cfg: GuidanceConfig, p0_w: tuple[float, float, float], yaw: float, ground_z: float = 0.0) -> None:
        super().__init__(Phase.HOLD)
        self.transitions[0] = type(self.transitions[0])(0.0, Phase.HOLD, Phase.HOLD, "start: holding, waiting for the offboard program")
        self.cfg = cfg
        self.yaw = yaw
        self.ground_z = ground_z
        self._hold = tuple(p0_w)
        self._sp: OffboardSetpoint | None = None
        self._t_phase = 0.0
        self._t_now = 0.0
        self._p = tuple(p0_w)
        self._takeoff_z = p0_w[2]
        self._detector = LandDetector(cfg.descent_rate_mps, cfg.land_detect_s)
        self.refused = 0  # setpoints and commands refused so far

    def _go(self, t: float, dst: Phase, reason: str) -> None:
        super()._go(t, dst, reason)
        self._t_phase = t

    def _hold_here(self) -> None:
        self._hold = self._p

    # -- the external program's messages -------------------------------------------------------------------------------
    def handle(self, msg: OffboardSetpoint | OffboardCommand) -> CommandReply:
        """Take one setpoint or command (at its time ``msg.t``); returns whether it was accepted, and why."""
        r = self._setpoint(msg) if isinstance(msg, OffboardSetpoint) else self._command(msg)
        if not r.accepted:
            self.refused += 1
        return r

    def _setpoint(self, sp: OffboardSetpoint) -> CommandReply:
        vals = [p for p, u in zip(sp.p_w, sp.use_p) if u] + [v for v, u in zip(sp.v_w, sp.use_v) if u]
        if not all(math.isfinite(x) for x in vals) or (sp.yaw is not None and not math.isfinite(sp.yaw)):
            return CommandReply(False, "setpoint refused: a field is not finite")
        if not all(p or v for p, v in zip(sp.use_p, sp.use_v)):
            return CommandReply(False, "setpoint refused: every axis needs a position or a velocity")
        self._sp = sp
        return CommandReply(True, "setpoint taken" if self.phase == Phase.OFFBOARD else f"setpoint stored (phase {self.phase})")

    def _fresh(self, t: float) -> bool:
        return self._sp is not None and t - self._sp.t <= self.cfg.offboard_timeout_s

    def _command(self, c: OffboardCommand) -> CommandReply:  # noqa: C901 (one branch per command, flat on purpose)
        ph, t = self.phase, c.t
        on_ground = ph in (Phase.TOUCHDOWN, Phase.DISARMED)
        if c.kind == "link_lost":
            if ph == Phase.OFFBOARD:
                self._hold_here()
                self._go(t, Phase.FAILSAFE, f"failsafe: the offboard link is lost; holding {self.cfg.offboard_hold_s:g} s, then landing")
            return CommandReply(True, "link lost")
        if c.kind == "arm":
            if ph == Phase.DISARMED:
                self._hold_here()
                self._go(t, Phase.HOLD, "armed by the offboard program")
                return CommandReply(True, "armed")
            return CommandReply(True, "already armed")
        if c.kind == "disarm":
            if on_ground or c.force:
                if ph != Phase.DISARMED:
                    self._go(t, Phase.DISARMED, "disarmed by the offboard program" + ("" if on_ground else " (forced, in flight)"))
                return CommandReply(True, "disarmed")
            return CommandReply(False, "disarm refused: in flight (land first, or force it)")
        if ph == Phase.DISARMED:
            return CommandReply(False, f"{c.kind} refused: disarmed (arm first)")
        if c.kind == "takeoff":
            h = c.value
            if not isinstance(h, float) or not math.isfinite(h) or h <= 0.0:
                return CommandReply(False, "takeoff refused: the height must be a positive number of metres")
            self._hold_here()
            self._takeoff_z = self.ground_z - h
            self._go(t, Phase.TAKEOFF, f"takeoff to {h:.1f} m commanded by the offboard program")
            return CommandReply(True, "taking off")
        if c.kind == "land":
            return self._land(t, "land commanded by the offboard program")
        if c.kind == "mode":
            want = c.value
            if want == Phase.OFFBOARD:
                if not self._fresh(t):
                    return CommandReply(False, f"offboard refused: no setpoint in the last {self.cfg.offboard_timeout_s:g} s "
                                               "(stream setpoints first)")
                if ph != Phase.OFFBOARD:
                    self._go(t, Phase.OFFBOARD, "offboard: the external program has control")
                return CommandReply(True, "offboard")
            if want == Phase.HOLD:
                self._hold_here()
                if ph != Phase.HOLD:
                    self._go(t, Phase.HOLD, "hold commanded by the offboard program")
                return CommandReply(True, "holding")
            if want == Phase.DESCEND:
                return self._land(t, "land commanded by the offboard program")
            return CommandReply(False, f"mode refused: {want!r} is not one of {', '.join(map(str, COMMANDABLE))}")
        return CommandReply(False, f"unknown command {c.kind!r}")

    def _land(self, t: float, reason: str) -> CommandReply:
        if self.phase in (Phase.DESCEND, Phase.TOUCHDOWN):
            return CommandReply(True, "already landing")
        self._hold_here()
        self._go(t, Phase.DESCEND, reason)
        return CommandReply(True, "landing")

    # -- the guidance step -----------------------------------------------------------------------------------------------
    def step(self, inp: GuidanceInput) -> Setpoint:  # noqa: C901 (one branch per phase)
        """Advance one guidance step and return the setpoint."""
        t, c = inp.t, self.cfg
        self._p, self._t_now = inp.p_w, t
        ph = self.phase
        if ph == Phase.OFFBOARD:
            if not self._fresh(t):
                self._hold_here()
                self._go(t, Phase.FAILSAFE, f"failsafe: no offboard setpoint for {c.offboard_timeout_s:g} s; holding "
                                            f"{c.offboard_hold_s:g} s, then landing")
            else:
                sp = self._flown(inp)
                if sp.v_w[2] > 0.0 and self._detector.update(inp):
                    self._go(t, Phase.TOUCHDOWN, self._detector.reason())
                    return Setpoint("disarm", yaw=self.yaw)
                return sp
        if self.phase == Phase.FAILSAFE and t - self._t_phase >= c.offboard_hold_s:
            self._go(t, Phase.DESCEND, f"failsafe: held {c.offboard_hold_s:g} s without offboard setpoints; landing here")
        if self.phase == Phase.HOLD and t >= c.offboard_start_s and not any(tr.dst == Phase.OFFBOARD for tr in self.transitions):
            self._hold_here()
            self._go(t, Phase.DESCEND, f"no offboard program took control within {c.offboard_start_s:g} s; landing here")
        if self.phase == Phase.TAKEOFF:
            if abs(inp.p_w[2] - self._takeoff_z) < TAKEOFF_TOLERANCE_M:
                self._hold = (self._hold[0], self._hold[1], self._takeoff_z)
                self._go(t, Phase.HOLD, f"takeoff height {self.ground_z - self._takeoff_z:.1f} m reached")
            else:
                return Setpoint("position", (self._hold[0], self._hold[1], self._takeoff_z), (0.0, 0.0, 0.0), self.yaw)
        if self.phase in (Phase.HOLD, Phase.FAILSAFE):
            return Setpoint("position", self._hold, (0.0, 0.0, 0.0), self.yaw)
        if self.phase == Phase.DESCEND:
            if self._detector.update(inp):
                self._go(t, Phase.TOUCHDOWN, self._detector.reason())
                return Setpoint("disarm", yaw=self.yaw)
            return Setpoint("land", (self._hold[0], self._hold[1], self.ground_z), (0.0, 0.0, c.descent_rate_mps), self.yaw)
        if self.phase == Phase.TOUCHDOWN:
            self._go(t, Phase.DISARMED, "rotors stopped")
        return Setpoint("disarm", yaw=self.yaw)

    def _flown(self, inp: GuidanceInput) -> Setpoint:
        """The controller's setpoint for the program's last setpoint: all positions (velocities as feed-forward), or
        velocities, a position axis then v = v_ff + k (p_sp − p) with k = `MIXED_POSITION_GAIN`."""
        sp = self._sp
        assert sp is not None
        if sp.yaw is not None:
            self.yaw = sp.yaw
        v = tuple(sp.v_w[i] if sp.use_v[i] else 0.0 for i in range(3))
        if all(sp.use_p):
            return Setpoint("position", sp.p_w, v, self.yaw)
        v = tuple(v[i] + (MIXED_POSITION_GAIN * (sp.p_w[i] - inp.p_w[i]) if sp.use_p[i] else 0.0) for i in range(3))
        return Setpoint("velocity", (0.0, 0.0, 0.0), v, self.yaw)
