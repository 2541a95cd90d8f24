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

from landsim.core.messages import Setpoint
from landsim.guidance.config import GuidanceConfig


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

    Contact means, for ``hold_s``, either the estimated vertical speed below a fraction of the commanded descent
    rate with the commanded collective below hover (the velocity loop unloading against the ground), or the
    collective far below hover with no fast descent estimated: no vehicle keeps descending steadily on half its
    weight, so the ground is carrying it even if the velocity estimate has not caught up.
    """

    def __init__(self, descent_rate: float, hold_s: float, speed_fraction: float = 0.3, thrust_ratio_max: float = 0.85,
                 thrust_ratio_unloaded: float = 0.5) -> None:
        self.v_max = speed_fraction * descent_rate
        self.v_unloaded = 1.5 * descent_rate
        self.thrust_max = thrust_ratio_max
        self.thrust_unloaded = thrust_ratio_unloaded
        self.hold_s = hold_s
        self._since: float | None = None

    def update(self, inp: GuidanceInput) -> bool:
        """True once the contact condition has held for ``hold_s``."""
        vz, thr = abs(inp.v_w[2]), inp.thrust_ratio
        if (vz < self.v_max and thr < self.thrust_max) or (thr < self.thrust_unloaded and vz < self.v_unloaded):
            if self._since is None:
                self._since = inp.t
            return inp.t - self._since >= self.hold_s
        self._since = None
        return False

    def reason(self) -> str:
        """Words for the transition log."""
        return (f"land detector: |v_z| < {self.v_max:.2f} m/s and thrust < {self.thrust_max:.2f} of hover, or thrust < "
                f"{self.thrust_unloaded:.2f} of hover, for {self.hold_s:.1f} s")


class Carrot:
    """A point that moves toward a goal at a fixed speed: the approach setpoint, tracked with velocity feed-forward."""

    def __init__(self, start_xy: tuple[float, float], goal_xy: tuple[float, float], speed: float) -> None:
        self.xy = [float(start_xy[0]), float(start_xy[1])]
        self.goal = goal_xy
        self.speed = speed

    def advance(self, dt: float) -> tuple[float, float]:
        """Move by speed·dt (s) toward the goal; returns the feed-forward velocity (m/s), zero once arrived."""
        dx, dy = self.goal[0] - self.xy[0], self.goal[1] - self.xy[1]
        dist = math.hypot(dx, dy)
        if dist <= 1e-9:
            return 0.0, 0.0
        step = min(dist, self.speed * dt)
        self.xy[0] += dx / dist * step
        self.xy[1] += dy / dist * step
        return (dx / dist * self.speed, dy / dist * self.speed) if step < dist else (0.0, 0.0)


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


class PadLanding(StateMachine):
    """What every landing shares: the pad it flies to, the heading, the approach carrot at cruise height, the land
    detector and the guidance clock."""

    def __init__(self, cfg: GuidanceConfig, pad_p_w: tuple[float, float, float], yaw: float, p0_w: tuple[float, float, float]) -> None:
        super().__init__(Phase.APPROACH)
        self.cfg = cfg
        self.pad = pad_p_w
        self.yaw = yaw
        self._carrot = Carrot((p0_w[0], p0_w[1]), (pad_p_w[0], pad_p_w[1]), cfg.cruise_speed_mps)
        self._z_cruise = pad_p_w[2] - cfg.cruise_height_m
        self._t_last: float | None = None
        self._detector = LandDetector(cfg.descent_rate_mps, cfg.land_detect_s)


class GpsLandingGuidance(PadLanding):
    """GPS-only landing: fly to the pad's surveyed position at cruise height, descend at a fixed rate, detect
    touchdown, disarm.

    Args:
        cfg: thresholds.
        pad_p_w: surveyed pad centre NED (m); its z is the ground.
        yaw: heading to hold (rad).
        p0_w: estimated start position (m), where the approach carrot starts.
    """

    def __init__(self, cfg: GuidanceConfig, pad_p_w: tuple[float, float, float], yaw: float, p0_w: tuple[float, float, float]) -> None:
        super().__init__(cfg, pad_p_w, yaw, p0_w)
        self._over_since: float | None = None

    def step(self, inp: GuidanceInput) -> Setpoint:
        """Advance the state machine one guidance step and return the setpoint."""
        cfg = self.cfg
        dt = 0.0 if self._t_last is None else inp.t - self._t_last
        self._t_last = inp.t
        if self.phase == Phase.APPROACH:
            # A carrot moves toward the pad at cruise speed; the controller tracks it with velocity feed-forward.
            vff = self._carrot.advance(dt)
            err = math.hypot(self.pad[0] - inp.p_w[0], self.pad[1] - inp.p_w[1])
            if err < cfg.arrive_radius_m and math.hypot(inp.v_w[0], inp.v_w[1]) < 0.3:
                self._over_since = inp.t if self._over_since is None else self._over_since
                if inp.t - self._over_since >= cfg.settle_s:
                    self._go(inp.t, Phase.DESCEND, f"over the surveyed pad position (GPS {err:.2f} m) for {cfg.settle_s:.1f} s")
            else:
                self._over_since = None
            return Setpoint("position", (*self._carrot.xy, self._z_cruise), (vff[0], vff[1], 0.0), self.yaw)
        if self.phase == Phase.DESCEND:
            if self._detector.update(inp):
                self._go(inp.t, Phase.TOUCHDOWN, self._detector.reason())
                return Setpoint("disarm", yaw=self.yaw)
            return Setpoint("land", (self.pad[0], self.pad[1], self.pad[2]), (0.0, 0.0, cfg.descent_rate_mps), self.yaw)
        if self.phase == Phase.TOUCHDOWN:
            self._go(inp.t, Phase.DISARMED, "rotors stopped")
        return Setpoint("disarm", yaw=self.yaw)


@dataclass(frozen=True, slots=True)
class VisionGuidanceInput:
    """What the vision-guided landing sees each guidance step (onboard signals only).

    Attributes:
        t: time (s).
        p_w, v_w: the navigation solution the controller flies on, NED (m, m/s): the pad-relative filter placed at the
            surveyed pad (GPS-aided before the hand-over, vision-aided after it).
        thrust_ratio: commanded collective over hover thrust.
        p_l: pad-relative position estimate (m, pad frame), None before the vision hand-over.
        candidate_seen_t: last time a pad candidate not yet rejected as a decoy was detected (s), or None.
        target_seen_t: last time the identified target pad was detected (s), or None.
        identified: a track carries the target's blink codes.
        valid: the validity flag (Eq. 41 height and covariance) holds.
        wind_saturated: the controller's wind-holding authority is spent (its velocity integrator at the limit).
        unsafe_target: why the vision stage no longer takes the target for a safe one (dead finder markers,
            `landsim.vision.marker_health`), or None.
    """

    t: float
    p_w: tuple[float, float, float]
    v_w: tuple[float, float, float]
    thrust_ratio: float
    p_l: tuple[float, float, float] | None
    candidate_seen_t: float | None
    target_seen_t: float | None
    identified: bool
    valid: bool
    wind_saturated: bool = False
    unsafe_target: str | None = None

    def seen_within(self, t_seen: float | None, window: float) -> bool:
        """Whether an event time lies within ``window`` seconds before now."""
        return t_seen is not None and self.t - t_seen <= window


#: A descent continues until the vehicle is outside the virtual border widened by this factor.
BORDER_HYSTERESIS = 1.3


class VisionLandingGuidance(PadLanding):
    """Vision-guided landing: APPROACH → (SEARCH) → IDENTIFY → ALIGN ⇄ DESCEND → FINAL → TOUCHDOWN → DISARMED, with
    ABORT when the retries run out.

    The virtual border and the speed schedule are the ArUco paper's Algorithm 2 (the ArUco paper): descend only while the
    vehicle is inside the border a = 2 tan(α) h around the pad and the validity flag holds, at
    min(60 %, 2 %/m · h) of full stick above 6 m and v3 below.

    Args:
        cfg: thresholds.
        pad_p_w: surveyed target pad centre NED (m).
        yaw: heading to hold (rad).
        p0_w: estimated start position (m).
        fit_height_m: the target pad's fit height (m, `landsim.core.camera.fit_height_m`: the lowest height at which
            the whole pad fits the frame), from which the final height follows unless ``cfg.final_height_m`` is set.
    """

    def __init__(self, cfg: GuidanceConfig, pad_p_w: tuple[float, float, float], yaw: float,
                 p0_w: tuple[float, float, float], fit_height_m: float | None = None) -> None:
        super().__init__(cfg, pad_p_w, yaw, p0_w)
        #: Height (m) below which the landing goes on in the final phase (`GuidanceConfig.final_height`).
        self.final_height_m = cfg.final_height(fit_height_m)
        #: Longest final phase (s): ``final_timeout_s``, or twice the time the descent schedule needs from the final
        #: height if that is longer (a large pad's final phase starts high).
        self.final_timeout_s = max(cfg.final_timeout_s, 2.0 * self.descent_time(self.final_height_m))
        self._hold = (p0_w[0], p0_w[1], self._z_cruise)
        self._t_enter = 0.0
        self.retries = 0
        self._saturated_since: float | None = None
        #: Lowest NED z (highest point) a hold may take in the alignment: 1 m under the validity height, so that a
        #: cruise above it (or a climbing retry) comes down to where the validity flag can hold.
        self._z_valid = pad_p_w[2] - (cfg.h_th_m - 1.0)

    def _go(self, t: float, dst: Phase, reason: str) -> None:
        super()._go(t, dst, reason)
        self._t_enter = t

    def _hold_here(self, inp: VisionGuidanceInput, z: float | None = None) -> None:
        self._hold = (inp.p_w[0], inp.p_w[1], inp.p_w[2] if z is None else z)

    def _height(self, inp: VisionGuidanceInput) -> float:
        return -(inp.p_l[2] if inp.p_l is not None else inp.p_w[2] - self.pad[2])

    def descent_speed(self, h: float) -> float:
        """ArUco Algorithm 2 schedule (m/s): min(max %, %/m · h) of full stick above `slow_below_m`, else v3."""
        c = self.cfg
        pct = c.v3_pct if h <= c.slow_below_m else min(c.descent_max_pct, c.descent_pct_per_m * h)
        return pct / 100.0 * c.full_stick_mps

    def descent_time(self, h: float) -> float:
        """Time (s) the `descent_speed` schedule takes from height ``h`` (m) to the ground: v3 under `slow_below_m`,
        then exponential (speed ∝ h) up to the cap, constant above it."""
        c = self.cfg
        hs = c.slow_below_m
        t = min(h, hs) / self.descent_speed(0.0)
        if h > hs:
            k = c.descent_pct_per_m / 100.0 * c.full_stick_mps  # speed per metre of height (1/s)
            h_cap = max(c.descent_max_pct / c.descent_pct_per_m, hs)
            t += math.log(min(h, h_cap) / hs) / k + max(h - h_cap, 0.0) / self.descent_speed(math.inf)
        return t

    def inside_border(self, inp: VisionGuidanceInput, scale: float = 1.0) -> bool:
        """|atan(x/h)| ≤ α and |atan(y/h)| ≤ α with the pad-relative position: inside the virtual border (its
        half-angle α scaled by ``scale``: the hysteresis of leaving a descent)."""
        if inp.p_l is None:
            return False
        h = max(self._height(inp), 1e-3)
        alpha = scale * math.radians(self.cfg.alpha_high_deg if h > self.cfg.z2_m else self.cfg.alpha_low_deg)
        return abs(math.atan2(inp.p_l[0], h)) <= alpha and abs(math.atan2(inp.p_l[1], h)) <= alpha

    def _hold_sp(self) -> Setpoint:
        return Setpoint("position", self._hold, (0.0, 0.0, 0.0), self.yaw)

    def step(self, inp: VisionGuidanceInput) -> Setpoint:  # noqa: C901 (one branch per phase, flat on purpose)
        """Advance one guidance step and return the setpoint."""
        c = self.cfg
        dt = 0.0 if self._t_last is None else inp.t - self._t_last
        self._t_last = inp.t
        t = inp.t
        ph = self.phase
        candidate = inp.seen_within(inp.candidate_seen_t, 0.5)
        target_lost = not inp.seen_within(inp.target_seen_t, c.lost_timeout_s)
        # More wind than the airframe can hold: give up before the vehicle is blown onto something that is not the pad.
        if not inp.wind_saturated:
            self._saturated_since = None
        elif self._saturated_since is None:
            self._saturated_since = t
        if (self._saturated_since is not None and t - self._saturated_since >= c.wind_abort_s
                and ph not in (Phase.FINAL, Phase.TOUCHDOWN, Phase.DISARMED, Phase.ABORT)):
            return self._abort(inp, f"the wind is more than the airframe can hold (wind-holding authority saturated for "
                                    f"{c.wind_abort_s:.0f} s)", action="hold")
        # A target that can no longer be verified is never landed on (docs/faults.md): climb and hold.
        if inp.unsafe_target is not None and ph not in (Phase.TOUCHDOWN, Phase.DISARMED, Phase.ABORT):
            return self._abort(inp, inp.unsafe_target, action="hold")
        if ph == Phase.APPROACH:
            if inp.identified and not target_lost:
                self._hold_here(inp)
                self._go(t, Phase.ALIGN, "target pad identified during the approach")
                return self._hold_sp()
            if candidate:
                self._hold_here(inp)
                self._go(t, Phase.IDENTIFY, "pad candidate detected: holding height for its blink codes")
                return self._hold_sp()
            vff = self._carrot.advance(dt)
            if math.hypot(self.pad[0] - inp.p_w[0], self.pad[1] - inp.p_w[1]) < c.arrive_radius_m:
                self._hold_here(inp)
                self._go(t, Phase.SEARCH, "over the surveyed pad position and no pad in view")
            return Setpoint("position", (*self._carrot.xy, self._z_cruise), (vff[0], vff[1], 0.0), self.yaw)
        if ph == Phase.SEARCH:
            if inp.identified and not target_lost:
                self._go(t, Phase.ALIGN, "target pad identified and in view")
            elif candidate:
                self._go(t, Phase.IDENTIFY, "pad candidate detected")
            elif t - self._t_enter >= c.search_hold_s:
                return self._retry(inp, "no pad found")
            return self._hold_sp()
        if ph == Phase.IDENTIFY:
            # Hold the approach height and creep on toward the surveyed pad at v1: it keeps the candidate in view
            # (it comes toward the image centre) without committing to it.
            if inp.identified and not target_lost:
                self._go(t, Phase.ALIGN, "blink codes match the target pad")
            elif not inp.seen_within(inp.candidate_seen_t, c.lost_timeout_s):
                why = "candidate lost or rejected as a decoy"
                if self.retries >= c.max_retries:
                    return self._abort(inp, f"{why} after {self.retries} retries")
                self.retries += 1
                self._carrot.xy = [inp.p_w[0], inp.p_w[1]]
                self._go(t, Phase.APPROACH, f"{why}: retry {self.retries}/{c.max_retries}, resuming the approach")
            elif t - self._t_enter >= c.identify_timeout_s:
                self._hold_here(inp)
                return self._retry(inp, f"not identified within {c.identify_timeout_s:.0f} s")
            if self.phase == Phase.IDENTIFY:
                return Setpoint("position", (self.pad[0], self.pad[1], self._hold[2]), (0.0, 0.0, 0.0), self.yaw,
                                c.v1_pct / 100.0 * c.full_stick_h_mps)
            return self._hold_sp()
        if ph in (Phase.ALIGN, Phase.DESCEND):
            h = self._height(inp)
            if target_lost:
                self._hold_here(inp)
                return self._retry(inp, f"target unseen for {c.lost_timeout_s:.1f} s")
            if h <= self.final_height_m and ph == Phase.DESCEND:
                self._go(t, Phase.FINAL, f"below {self.final_height_m:.1f} m: the pad leaves the view, landing on the "
                                         "filter's prediction")
                return self._land_sp(self.descent_speed(h), inp)
            # A descent stops only once the vehicle is clearly outside the border (hysteresis), not at every gust.
            ok = self.inside_border(inp, 1.0 if ph == Phase.ALIGN else BORDER_HYSTERESIS) and inp.valid
            if ph == Phase.ALIGN and ok:
                self._go(t, Phase.DESCEND, "inside the virtual border and the validity flag holds")
            elif ph == Phase.ALIGN and t - self._t_enter >= c.align_timeout_s:
                self._hold_here(inp)
                return self._retry(inp, f"not inside the border with a valid estimate within {c.align_timeout_s:.0f} s")
            elif ph == Phase.DESCEND and not ok:
                self._hold_here(inp)
                why = "outside the virtual border" if inp.valid else "validity flag dropped"
                self._go(t, Phase.ALIGN, f"{why}: holding height")
            if self.phase == Phase.DESCEND:
                return self._land_sp(self.descent_speed(h), inp)
            return Setpoint("position", (self.pad[0], self.pad[1], max(self._hold[2], self._z_valid)), (0.0, 0.0, 0.0),
                            self.yaw, self.horizontal_speed(inp))
        if ph == Phase.FINAL:
            if self._detector.update(GuidanceInput(t, inp.p_w, inp.v_w, inp.thrust_ratio)):
                self._go(t, Phase.TOUCHDOWN, self._detector.reason())
                return Setpoint("disarm", yaw=self.yaw)
            if t - self._t_enter > self.final_timeout_s:
                return self._abort(inp, f"no touchdown within {self.final_timeout_s:.0f} s of the final phase")
            # The descent schedule goes on: from a large pad's final height it is faster than v3 down to `slow_below_m`.
            return self._land_sp(self.descent_speed(self._height(inp)), inp)
        if ph == Phase.ABORT:
            if self._abort_action == "gps-land":
                if self._detector.update(GuidanceInput(t, inp.p_w, inp.v_w, inp.thrust_ratio)):
                    self._go(t, Phase.TOUCHDOWN, self._detector.reason())
                    return Setpoint("disarm", yaw=self.yaw)
                return self._land_sp(c.descent_rate_mps)
            return self._hold_sp()
        if ph == Phase.TOUCHDOWN:
            self._go(t, Phase.DISARMED, "rotors stopped")
        return Setpoint("disarm", yaw=self.yaw)

    def horizontal_speed(self, inp: VisionGuidanceInput) -> float:
        """ArUco Algorithm 2: v1 farther than 1 m from the pad, v2 within it (m/s, from percent of full stick)."""
        c = self.cfg
        d = math.hypot(inp.p_l[0], inp.p_l[1]) if inp.p_l is not None else math.inf
        return (c.v1_pct if d > 1.0 else c.v2_pct) / 100.0 * c.full_stick_h_mps

    def _retry(self, inp: VisionGuidanceInput, why: str) -> Setpoint:
        """One retry from the landing's one budget (``max_retries``: every search, identification, alignment and
        lost-target setback draws on it), climbing to widen the view as the ArUco paper's recovery does but never above
        the validity height; or the abort once the budget is spent."""
        c = self.cfg
        if self.retries >= c.max_retries:
            return self._abort(inp, f"{why} after {self.retries} retries")
        self.retries += 1
        z = max(self._hold[2] - c.search_climb_m, self._z_valid)
        climb = self._hold[2] - z
        self._hold = (self._hold[0], self._hold[1], z)
        how = f"climbing {climb:.1f} m to widen the view" if climb > 0 else f"at {self.pad[2] - z:.1f} m, below the validity height"
        self._go(inp.t, Phase.SEARCH, f"{why}: retry {self.retries}/{c.max_retries}, {how}")
        return self._hold_sp()

    def _land_sp(self, speed: float, inp: VisionGuidanceInput | None = None) -> Setpoint:
        cap = None if inp is None else self.horizontal_speed(inp)
        return Setpoint("land", self.pad, (0.0, 0.0, speed), self.yaw, cap)

    def _abort(self, inp: VisionGuidanceInput, reason: str, action: str | None = None) -> Setpoint:
        """Abort with ``reason``: climb and hold, or land on GPS (``[guidance] abort_action``, or ``action``)."""
        c = self.cfg
        self._abort_action = action or c.abort_action
        self._hold_here(inp, inp.p_w[2] - c.abort_climb_m)
        self._go(inp.t, Phase.ABORT, f"{reason}; {'landing on GPS' if self._abort_action == 'gps-land' else 'climbing to hold'}")
        return self._hold_sp() if self._abort_action == "hold" else self._land_sp(c.descent_rate_mps)
