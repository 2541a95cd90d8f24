"""The ArUco paper's landing strategies, as its text states them: Algorithm 1 (static) and Algorithm 2 (adaptive).

docs/aruco_landing.md gives each step with the choices the text leaves open. In short:

- Before the protocol: fly on GPS at the cruise height to the surveyed pad position (the paper's coarse approach).
  On arrival the protocol starts with its 30 s timer (line 1).
- Each camera frame (line 3): the markers the vision stage found, each with its position P(x, y, z) in the camera
  frame (the ArUco library's tvec) levelled with the AHRS tilt: the paper's frame for a hovering vehicle. Taken
  literally in the tilted body-fixed camera, a manoeuvre's tilt (up to 17° here) moves the marker farther across the
  image than α = 10°, so each move sustains itself and the vehicle swings across the marker (±1 m at 10 m, measured). No marker: Algorithm 1 loiters (holds where it is), Algorithm 2 recovers (climbs
  ``recovery_climb_m`` from where it lost the marker and holds); either aborts once ``marker_timeout_s`` has passed
  without a marker. A marker: reset the timer and choose the marker — Algorithm 1 the highest id seen; Algorithm 2 the
  highest id among those seen whose activation level (the altitude when it was first seen) is more than twice the
  current altitude, or the id it already follows; before any marker qualifies it follows the lowest id in view (the
  largest marker, the most reliably detected).
- α = 20° while the marker's z > z2, else 10°; β = |atan(x/z)|, |atan(y/z)|. Outside the border (β > α on an axis)
  move horizontally, one axis at a time (roll, then pitch: §3's ``channelOverride``), at the stick speed; inside it
  descend. Algorithm 1: 5 % roll/pitch, 10 % throttle down (§5). Algorithm 2: v1 = 15 % farther than 1 m from the
  marker, v2 = 5 % within it; descent min(60 %, 2 %/m · altitude) above 6 m, v3 = 10 % below (Eq. 1).
- Stick to speed, ArduCopter LOITER: ``full_stick_h_mps`` (12.5 m/s, LOIT_SPEED) and ``full_stick_mps`` (2.5 m/s,
  PILOT_SPEED_UP) at full deflection, linear in between.
- Below z1 the flight controller lands (``land_speed_mps``, holding its position) and disarms on touchdown; a
  touchdown felt earlier (the land detector) ends the landing the same way.

Altitude: the paper's is the flight controller's (barometric) altitude. landsim's navigation height is GPS-aided and
drifts by about a metre, so while a marker is in view the altitude is its z (the camera's distance along the optical
axis, the height over the marker for a level camera), and the navigation height otherwise.

Guidance reads only onboard signals (`ArucoGuidanceInput`): the navigation estimate, the AHRS heading and the vision
stage's marker positions. The flight controller flies on the GPS/INS navigation solution, as the paper's ArduCopter
did.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from landsim.core.messages import Setpoint
from landsim.guidance.config import GuidanceConfig
from landsim.guidance.state_machine import GuidanceInput, PadLanding, Phase


@dataclass(frozen=True, slots=True)
class MarkerSighting:
    """One marker in one frame, as the guidance sees it: its id and its centre in the camera frame (m, x right,
    y down, z along the optical axis)."""

    id: int
    p_cam: tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class ArucoGuidanceInput:
    """What the ArUco landing sees each guidance step (onboard signals only).

    Attributes:
        t: time (s).
        p_w, v_w: the navigation solution NED (m, m/s).
        thrust_ratio: commanded collective over hover thrust.
        yaw: AHRS heading (rad).
        frame: index of the latest camera frame that has reached guidance (−1 before any).
        markers: that frame's markers.
    """

    t: float
    p_w: tuple[float, float, float]
    v_w: tuple[float, float, float]
    thrust_ratio: float
    yaw: float
    frame: int
    markers: tuple[MarkerSighting, ...]


#: The land detector runs in the descent only below this altitude (m): a descent that starts from a hover would
#: otherwise look like a touchdown (slow vertical speed, collective below hover).
LAND_DETECT_BELOW_M = 1.0


class ArucoLandingGuidance(PadLanding):
    """Algorithm 1 (``adaptive=False``) or Algorithm 2 (``adaptive=True``) of the ArUco paper.

    Phases: APPROACH → SEARCH (no marker: loiter or recover) ⇄ ALIGN (move) ⇄ DESCEND → FINAL (the flight controller's
    land below z1) → TOUCHDOWN → DISARMED, and ABORT after ``marker_timeout_s`` without a marker.

    Args:
        cfg: thresholds.
        pad_p_w: surveyed pad centre NED (m).
        yaw: heading to hold (rad).
        p0_w: estimated start position (m).
        R_bc: camera → body rotation (the camera mount), to turn a camera-frame offset into a stick direction.
        adaptive: Algorithm 2.
    """

    def __init__(self, cfg: GuidanceConfig, pad_p_w: tuple[float, float, float], yaw: float,
                 p0_w: tuple[float, float, float], R_bc: np.ndarray, adaptive: bool) -> None:
        super().__init__(cfg, pad_p_w, yaw, p0_w)
        self.adaptive = adaptive
        self.R_bc = np.asarray(R_bc, float)
        self._timer = 0.0  # time of the last sighting (or of the protocol's start)
        self._frame = -1
        self._hold = (p0_w[0], p0_w[1], self._z_cruise)
        self.activation: dict[int, float] = {}  # Alg. 2: altitude at each marker's first sighting (m)
        self.followed: int | None = None
        self._sp = Setpoint("position", self._hold, yaw=yaw)
        self._abort_action = cfg.abort_action
        self._alt_last = math.inf  # the last altitude the protocol acted on (m)
        self._followed_seen_t: float | None = None
        #: (t, id) each time the followed marker changes.
        self.switches: list[tuple[float, int]] = []
        #: (t, id followed, β_x, β_y, α) per processed frame with a marker: the paper's Fig. 11.
        self.beta_log: list[tuple[float, int, float, float, float]] = []

    # -- the paper's quantities -------------------------------------------------------------------------------------
    def stick_speed_h(self, pct: float) -> float:
        """Horizontal speed (m/s) of ``pct`` % roll or pitch stick (LOITER: linear to ``full_stick_h_mps``)."""
        return pct / 100.0 * self.cfg.full_stick_h_mps

    def stick_speed_v(self, pct: float) -> float:
        """Climb or descent speed (m/s) of ``pct`` % throttle (LOITER: linear to ``full_stick_mps``)."""
        return pct / 100.0 * self.cfg.full_stick_mps

    def descent_speed(self, altitude: float) -> float:
        """Descend() speed (m/s): Alg. 1 ``static_descent_pct``; Alg. 2 Eq. 1, min(60 %, 2 %/m · altitude) above
        6 m, v3 below."""
        c = self.cfg
        if not self.adaptive:
            return self.stick_speed_v(c.static_descent_pct)
        pct = c.v3_pct if altitude <= c.slow_below_m else min(c.descent_max_pct, c.descent_pct_per_m * altitude)
        return self.stick_speed_v(pct)

    def choose(self, seen: dict[int, tuple[float, float, float]], altitude: float) -> int:
        """The marker to follow among those seen this frame (lines 11–18 of Alg. 2, line 11 of Alg. 1)."""
        if not self.adaptive:
            return max(seen)
        for i in seen:
            self.activation.setdefault(i, altitude)  # line 13: first sighting
        ready = [i for i in sorted(seen) if altitude < self.activation[i] / 2.0]  # line 15
        if ready:
            return ready[-1]  # the loop leaves the highest qualifying id
        if self.followed is not None and self.followed in seen:
            return self.followed
        return min(seen)  # none qualifies yet: the largest marker in view

    def _altitude(self, inp: ArucoGuidanceInput, p_cam: tuple[float, float, float] | None) -> float:
        return p_cam[2] if p_cam is not None else -(inp.p_w[2] - self.pad[2])

    # -- the state machine -------------------------------------------------------------------------------------------
    def step(self, inp: ArucoGuidanceInput) -> Setpoint:  # noqa: C901 (one branch per phase)
        """Advance one guidance step and return the setpoint."""
        c = self.cfg
        dt = 0.0 if self._t_last is None else inp.t - self._t_last
        self._t_last = inp.t
        t = inp.t
        ph = self.phase
        if ph == Phase.APPROACH:
            vff = self._carrot.advance(dt)
            if math.hypot(self.pad[0] - inp.p_w[0], self.pad[1] - inp.p_w[1]) < c.arrive_radius_m:
                self._timer = t  # line 1: start the timer
                self._hold = inp.p_w
                self._go(t, Phase.SEARCH, "over the surveyed pad position: landing protocol started")
                self._sp = Setpoint("position", self._hold, yaw=self.yaw)
                return self._protocol(inp, force=True)
            return Setpoint("position", (*self._carrot.xy, self._z_cruise), (vff[0], vff[1], 0.0), self.yaw)
        if ph in (Phase.SEARCH, Phase.ALIGN, Phase.DESCEND):
            # A touchdown felt before z1 (the altitude read high) ends the landing as the flight controller would.
            # The land detector listens only near the ground: a descent starting from a hover looks like a landing.
            near = self._alt_last < LAND_DETECT_BELOW_M
            if not near:
                self._detector.update(GuidanceInput(t, inp.p_w, (0.0, 0.0, 9.9), 1.0))  # reset it
            if ph == Phase.DESCEND and near and self._detector.update(GuidanceInput(t, inp.p_w, inp.v_w, inp.thrust_ratio)):
                self._go(t, Phase.TOUCHDOWN, self._detector.reason())
                return Setpoint("disarm", yaw=self.yaw)
            return self._protocol(inp)
        if ph == Phase.FINAL or (ph == Phase.ABORT and self._abort_action == "gps-land"):
            if self._detector.update(GuidanceInput(t, inp.p_w, inp.v_w, inp.thrust_ratio)):
                self._go(t, Phase.TOUCHDOWN, self._detector.reason())
                return Setpoint("disarm", yaw=self.yaw)
            return self._sp
        if ph == Phase.ABORT:
            return self._sp
        if ph == Phase.TOUCHDOWN:
            self._go(t, Phase.DISARMED, "rotors stopped")
        return Setpoint("disarm", yaw=self.yaw)

    def _protocol(self, inp: ArucoGuidanceInput, force: bool = False) -> Setpoint:
        """One pass of the while loop on a new frame; between frames the last command stands."""
        c = self.cfg
        t = inp.t
        if inp.frame == self._frame and not force:
            if not inp.markers and t - self._timer > c.marker_timeout_s:
                return self._abort(inp)
            return self._sp
        self._frame = inp.frame
        seen = {m.id: m.p_cam for m in inp.markers}
        if not seen:  # lines 4–8
            if t - self._timer > c.marker_timeout_s:
                return self._abort(inp)
            if self.phase != Phase.SEARCH:
                if self.adaptive:  # Recover: one metre up from where the marker was lost
                    self._hold = (inp.p_w[0], inp.p_w[1], inp.p_w[2] - c.recovery_climb_m)
                    why = f"no marker in view: recovering, climbing {c.recovery_climb_m:.1f} m"
                else:  # Loiter
                    self._hold = inp.p_w
                    why = "no marker in view: loitering"
                self._go(t, Phase.SEARCH, why)
                self._sp = Setpoint("position", self._hold, yaw=self.yaw)
            return self._sp
        self._timer = t  # line 10
        # The altitude the choice is made at: the lowest marker range seen (module docstring).
        altitude = min(p[2] for p in seen.values())
        mid = self.choose(seen, altitude)
        if self.adaptive and self.followed is not None and self.followed not in seen and mid < self.followed:
            # Line 16 keeps the id chosen before; its P(x, y, z) is not in this frame. Hold (as without a marker,
            # the timer reset) for up to lost_timeout_s, then follow what is in view.
            if self._followed_seen_t is not None and t - self._followed_seen_t <= c.lost_timeout_s:
                if self.phase != Phase.SEARCH:
                    self._hold = inp.p_w
                    self._go(t, Phase.SEARCH, f"marker {self.followed} not in this frame: holding")
                    self._sp = Setpoint("position", self._hold, yaw=self.yaw)
                return self._sp
        if mid != self.followed:
            self.switches.append((t, mid))
        self.followed = mid
        self._followed_seen_t = t
        x, y, z = seen[mid]
        altitude = self._altitude(inp, (x, y, z))
        self._alt_last = altitude
        if altitude <= c.z1_m:  # the while loop ends: the flight controller lands
            self._hold = inp.p_w
            self._go(t, Phase.FINAL, f"altitude {altitude:.2f} m ≤ z1 = {c.z1_m:.2f} m: the flight controller lands")
            self._sp = Setpoint("land", (inp.p_w[0], inp.p_w[1], self.pad[2]), (0.0, 0.0, c.land_speed_mps), self.yaw)
            return self._sp
        alpha = math.radians(c.alpha_high_deg if z > c.z2_m else c.alpha_low_deg)  # lines 13–17
        bx, by = abs(math.atan2(x, z)), abs(math.atan2(y, z))  # lines 18–19
        self.beta_log.append((t, mid, math.degrees(bx), math.degrees(by), math.degrees(alpha)))
        if bx > alpha or by > alpha:  # Move(x, y): roll first, then pitch, at the stick speed
            if self.adaptive:
                speed = self.stick_speed_h(c.v1_pct if math.hypot(x, y) > 1.0 else c.v2_pct)
            else:
                speed = self.stick_speed_h(c.static_move_pct)
            d_cam = np.array([math.copysign(1.0, x), 0.0, 0.0]) if bx > alpha else np.array([0.0, math.copysign(1.0, y), 0.0])
            d_b = self.R_bc @ d_cam
            cy, sy = math.cos(inp.yaw), math.sin(inp.yaw)
            v = (speed * (cy * d_b[0] - sy * d_b[1]), speed * (sy * d_b[0] + cy * d_b[1]))
            if self.phase != Phase.ALIGN:
                self._go(t, Phase.ALIGN, f"marker {mid} outside the virtual border (β {math.degrees(bx):.1f}°, "
                                         f"{math.degrees(by):.1f}° > α {math.degrees(alpha):.0f}°): moving")
            self._hold = inp.p_w
            # LOITER with the stick: the horizontal speed, the altitude held.
            self._sp = Setpoint("velocity", v_w=(v[0], v[1], 0.0), yaw=self.yaw)
            return self._sp
        if self.phase != Phase.DESCEND:
            self._go(t, Phase.DESCEND, f"marker {mid} inside the virtual border: descending")
            self._hold = inp.p_w
        # LOITER with the throttle lowered: hold the horizontal position, descend at the stick speed.
        self._sp = Setpoint("land", (self._hold[0], self._hold[1], self.pad[2]), (0.0, 0.0, self.descent_speed(altitude)), self.yaw)
        return self._sp

    def _abort(self, inp: ArucoGuidanceInput) -> Setpoint:
        """AbortLanding(): land on GPS at the surveyed pad (the paper), or climb and hold (``abort_action``)."""
        c = self.cfg
        why = f"no marker for {c.marker_timeout_s:.0f} s"
        if self._abort_action == "gps-land":
            self._go(inp.t, Phase.ABORT, f"{why}; landing on GPS")
            self._sp = Setpoint("land", (self.pad[0], self.pad[1], self.pad[2]), (0.0, 0.0, c.descent_rate_mps), self.yaw)
        else:
            self._hold = (inp.p_w[0], inp.p_w[1], inp.p_w[2] - c.abort_climb_m)
            self._go(inp.t, Phase.ABORT, f"{why}; climbing to hold")
            self._sp = Setpoint("position", self._hold, yaw=self.yaw)
        return self._sp
