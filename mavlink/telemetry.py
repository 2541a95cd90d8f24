"""Telemetry: what the autopilot knows at a guidance tick, as MAVLink 2 packets.

Everything here is an onboard estimate (the AHRS, the navigation solution, the pad-relative filter, the guidance
phase), never the simulator's truth: a ground station sees what a real autopilot would tell it. Frames and units
follow common.xml (docs/mavlink.md has the table):

- HEARTBEAT (1 Hz): MAV_TYPE_QUADROTOR or MAV_TYPE_HEXAROTOR, MAV_AUTOPILOT_GENERIC (landsim is neither PX4 nor
  ArduPilot), base_mode with SAFETY_ARMED while armed, custom_mode = the guidance phase (`phase_mode`).
- SYS_STATUS, EXTENDED_SYS_STATE (1 Hz): sensors present and healthy; the landed state from the guidance phase.
- The once-a-second group goes out at once when the armed state changes, and its clock restarts there: a trial
  ends one second after the disarm, so a disarm waiting for the next slot could fall after the end, and a peer
  waiting for it (examples/companion_precland.py) would never hear it.
- ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT (every tick): the AHRS attitude (rad, rad/s) and the navigation
  solution (m, m/s NED; degE7, mm, cm/s).
- LANDING_TARGET (every tick with the filter in vision mode): PX4's position form (position_valid = 1,
  MAV_FRAME_LOCAL_NED, x, y, z the target's position in the frame of LOCAL_POSITION_NED) or ArduPilot's angle form
  (MAV_FRAME_BODY_FRD, position_valid = 0, angle_x, angle_y, distance as a downward camera with the image top
  forward sees it: ArduPilot takes the line of sight as (−tan angle_y, tan angle_x, 1) in body axes).
- STATUSTEXT for every guidance transition, "src -> dst: reason", in 50-character chunks (id and chunk_seq).
"""
from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from landsim.core.messages import NavEstimate
from landsim.core.rotations import rot_z
from landsim.guidance.state_machine import Phase, Transition
from landsim.mavlink.codec import Packer
from landsim.mavlink.codec import mavlink2 as M

LandingTargetForm = Literal["position", "angle"]

#: WGS84 equatorial radius (m), for the flat-earth conversion of NED positions to latitude and longitude.
EARTH_RADIUS_M = 6378137.0
#: The guidance phases in order: custom_mode is the position in this list plus one (0 is an unknown phase).
PHASES = list(Phase)
#: Phases in which the external program (offboard) or landsim's own landing (auto) flies the vehicle.
GUIDED_PHASES = {Phase.OFFBOARD}
ON_GROUND = {Phase.TOUCHDOWN, Phase.DISARMED}
LANDING = {Phase.DESCEND, Phase.FINAL}
#: SYS_STATUS sensors: 3D gyro, 3D accel, 3D mag, GPS, vision position (MAV_SYS_STATUS_SENSOR bits).
SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL | M.MAV_SYS_STATUS_SENSOR_3D_MAG
           | M.MAV_SYS_STATUS_SENSOR_GPS)
VISION = M.MAV_SYS_STATUS_SENSOR_VISION_POSITION
#: LANDING_TARGET_TYPE of the LED pad (a light beacon) and of a marker pad (a fiducial).
BEACON, FIDUCIAL = M.LANDING_TARGET_TYPE_LIGHT_BEACON, M.LANDING_TARGET_TYPE_VISION_FIDUCIAL
#: Severity of a transition's STATUSTEXT: warnings for the setbacks, information for the rest.
WARNING_PHASES = {Phase.ABORT, Phase.FAILSAFE}
#: STATUSTEXT carries ASCII here: the reasons' symbols in words.
_ASCII = str.maketrans({"→": "->", "≥": ">=", "≤": "<=", "σ": "sigma", "°": " deg", "×": "x", "·": "*", "α": "alpha",
                        "—": "-", "–": "-", "−": "-", "ε": "eps", "χ": "chi", "²": "^2", "√": "sqrt"})


def phase_mode(phase: str) -> int:
    """HEARTBEAT custom_mode of a guidance phase: its position in `Phase` plus one; 0 for a phase not listed."""
    try:
        return PHASES.index(Phase(phase)) + 1
    except ValueError:
        return 0


def mode_phase(custom_mode: int) -> Phase | None:
    """The guidance phase of a custom_mode number, or None."""
    return PHASES[custom_mode - 1] if 1 <= custom_mode <= len(PHASES) else None


@dataclass(frozen=True, slots=True)
class TargetEstimate:
    """The landing target as the pad-relative filter sees it (onboard).

    Attributes:
        r_w: vehicle → target centre, world NED (m), length 3.
        r_b: the same vector in body FRD axes (m), from the filter's body → pad rotation.
        pad_yaw: the target's heading in the world (rad).
        half_extent_m: the target's half size (m), for its angular size.
        kind: LANDING_TARGET_TYPE (0: light beacon, the LED pad; 2: fiducial, a marker pad).
    """

    r_w: tuple[float, float, float]
    r_b: tuple[float, float, float]
    pad_yaw: float
    half_extent_m: float
    kind: int = M.LANDING_TARGET_TYPE_LIGHT_BEACON

    @classmethod
    def from_nav(cls, est: NavEstimate, half_extent_m: float, kind: int = M.LANDING_TARGET_TYPE_LIGHT_BEACON) -> TargetEstimate:
        """From the filter's estimate: r_l = −p_l (the pad origin seen from the body, pad frame), r_w = R_w_l r_l,
        r_b = R_l_bᵀ r_l."""
        r_l = -np.asarray(est.p_l, float)
        r_w = rot_z(est.pad_yaw) @ r_l
        r_b = np.asarray(est.R_l_b).T @ r_l
        return cls(tuple(r_w.tolist()), tuple(r_b.tolist()), float(est.pad_yaw), half_extent_m, kind)


@dataclass(frozen=True, slots=True)
class OnboardState:
    """What the autopilot knows at one guidance tick: onboard estimates only.

    Attributes:
        t: simulated time (s).
        q_wb: AHRS attitude body → world, scalar first.
        omega_b: AHRS body rates (rad/s).
        p_w, v_w: the navigation solution NED (m, m/s).
        phase: the guidance phase.
        transitions: the guidance's transition log so far (the link sends the new ones).
        target: the landing target from the vision filter, or None when it is not in vision mode.
    """

    t: float
    q_wb: Sequence[float]
    omega_b: Sequence[float]
    p_w: Sequence[float]
    v_w: Sequence[float]
    phase: str
    transitions: Sequence[Transition] = ()
    target: TargetEstimate | None = None

    @property
    def armed(self) -> bool:
        return self.phase != Phase.DISARMED

    @property
    def euler(self) -> tuple[float, float, float]:
        """Roll, pitch, yaw (rad) of ``q_wb`` (ZYX)."""
        w, x, y, z = self.q_wb
        roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
        yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        return roll, pitch, yaw


def _i(v: float, lo: int, hi: int) -> int:
    """A float as an integer field, saturated to the field's range (a non-finite value becomes 0)."""
    if not math.isfinite(v):
        return 0
    return lo if v < lo else (hi if v > hi else int(round(v)))


def ascii_text(s: str) -> bytes:
    """A reason as STATUSTEXT bytes: the symbols in words, anything else not ASCII as '?'."""
    return s.translate(_ASCII).encode("ascii", "replace")


class Telemetry:
    """The packets of each tick.

    Args:
        packer: the link's packer (shared sequence numbers).
        n_rotors: 4 (MAV_TYPE_QUADROTOR) or 6 (MAV_TYPE_HEXAROTOR).
        form: LANDING_TARGET in PX4's position form or ArduPilot's angle form.
        home_lat_deg, home_lon_deg: the NED origin (deg), for GLOBAL_POSITION_INT.
        home_alt_m: the NED origin's altitude above mean sea level (m).
    """

    def __init__(self, packer: Packer, n_rotors: int, form: LandingTargetForm = "position", home_lat_deg: float = 0.0,
                 home_lon_deg: float = 0.0, home_alt_m: float = 0.0) -> None:
        self.pk = packer
        self.mav_type = M.MAV_TYPE_HEXAROTOR if n_rotors == 6 else M.MAV_TYPE_QUADROTOR
        self.form = form
        self.lat0, self.lon0, self.alt0 = home_lat_deg, home_lon_deg, home_alt_m
        self._coslat = math.cos(math.radians(home_lat_deg))
        self._next_1hz = 0.0
        self._armed_sent: bool | None = None  # the armed bit of the last HEARTBEAT sent
        self._n_trans = 1  # the first transition is the start record, not a change
        self._text_id = 0

    def heartbeat(self, st: OnboardState) -> bytes:
        ph = st.phase
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if st.armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
            base |= M.MAV_MODE_FLAG_GUIDED_ENABLED if ph in GUIDED_PHASES else M.MAV_MODE_FLAG_AUTO_ENABLED
        status = M.MAV_STATE_ACTIVE if st.armed else M.MAV_STATE_STANDBY
        return self.pk.pack(M.MAVLink_heartbeat_message, self.mav_type, M.MAV_AUTOPILOT_GENERIC, base, phase_mode(ph),
                            status, 3)

    def tick(self, st: OnboardState) -> list[bytes]:
        """The packets of one tick, LOCAL_POSITION_NED last (the lockstep handshake's cue, docs/mavlink.md)."""
        pk, t = self.pk, st.t
        ms = int(t * 1e3 + 0.5) if 0.0 <= t < 4e6 else _i(t * 1e3, 0, 2**32 - 1)
        out = []
        if t >= self._next_1hz - 1e-9 or st.armed != self._armed_sent:  # due, or armed / disarmed since: now
            self._next_1hz = t + 1.0
            out.append(self.heartbeat(st))
            self._armed_sent = st.armed
            vis = VISION if st.target is not None else 0
            out.append(pk.pack(M.MAVLink_sys_status_message, SENSORS | VISION, SENSORS | VISION, SENSORS | vis, 0,
                               65535, -1, -1, 0, 0, 0, 0, 0, 0, 0, 0, 0))
            ph = st.phase
            landed = (M.MAV_LANDED_STATE_ON_GROUND if ph in ON_GROUND else M.MAV_LANDED_STATE_LANDING if ph in LANDING
                      else M.MAV_LANDED_STATE_TAKEOFF if ph == Phase.TAKEOFF else M.MAV_LANDED_STATE_IN_AIR)
            out.append(pk.pack(M.MAVLink_extended_sys_state_message, M.MAV_VTOL_STATE_UNDEFINED, landed))
        out.extend(self.statustexts(st))
        roll, pitch, yaw = st.euler
        p, v, w = st.p_w, st.v_w, st.omega_b
        out.append(pk.pack(M.MAVLink_attitude_message, ms, roll, pitch, yaw, w[0], w[1], w[2]))
        lat = self.lat0 + math.degrees(p[0] / EARTH_RADIUS_M)
        lon = self.lon0 + math.degrees(p[1] / (EARTH_RADIUS_M * self._coslat))
        hdg = math.degrees(yaw) % 360.0
        alt_mm, vz = -p[2] * 1e3, v[2] * 100
        try:  # the usual case, in plain int() (this runs every tick); out of range or non-finite: saturated below
            gp = pk.pack(M.MAVLink_global_position_int_message, ms, int(lat * 1e7), int(lon * 1e7),
                         int(self.alt0 * 1e3 + alt_mm), int(alt_mm), int(v[0] * 100), int(v[1] * 100), int(vz), int(hdg * 100))
        except (ValueError, OverflowError, struct.error):
            gp = pk.pack(M.MAVLink_global_position_int_message, ms, _i(lat * 1e7, -900000000, 900000000),
                         _i(lon * 1e7, -1800000000, 1800000000), _i(self.alt0 * 1e3 + alt_mm, -2**31, 2**31 - 1),
                         _i(alt_mm, -2**31, 2**31 - 1), _i(v[0] * 100, -32768, 32767), _i(v[1] * 100, -32768, 32767),
                         _i(vz, -32768, 32767), _i(hdg * 100, 0, 35999))
        out.append(gp)
        if st.target is not None:
            out.append(self.landing_target(st, st.target))
        out.append(pk.pack(M.MAVLink_local_position_ned_message, ms, p[0], p[1], p[2], v[0], v[1], v[2]))
        return out

    def landing_target(self, st: OnboardState, tg: TargetEstimate) -> bytes:
        """LANDING_TARGET in the chosen form (see the module docstring)."""
        bx, by, bz = tg.r_b
        dist = math.sqrt(bx * bx + by * by + bz * bz)
        size = 2.0 * math.atan2(tg.half_extent_m, max(dist, 1e-3))
        # As a downward camera with the image top forward sees it: image x is body right, image y body backward.
        ax, ay = math.atan2(by, bz), math.atan2(-bx, bz)
        us = _i(st.t * 1e6, 0, 2**63 - 1)
        if self.form == "position":
            p = st.p_w
            x, y, z = p[0] + tg.r_w[0], p[1] + tg.r_w[1], p[2] + tg.r_w[2]
            h = 0.5 * tg.pad_yaw
            return self.pk.pack(M.MAVLink_landing_target_message, us, 0, M.MAV_FRAME_LOCAL_NED, ax, ay, dist, size, size,
                                x, y, z, (math.cos(h), 0.0, 0.0, math.sin(h)), tg.kind, 1)
        return self.pk.pack(M.MAVLink_landing_target_message, us, 0, M.MAV_FRAME_BODY_FRD, ax, ay, dist, size, size,
                            0.0, 0.0, 0.0, (1.0, 0.0, 0.0, 0.0), tg.kind, 0)

    def statustexts(self, st: OnboardState) -> list[bytes]:
        """STATUSTEXT for each transition not sent yet."""
        out = []
        trs = st.transitions
        while self._n_trans < len(trs):
            tr = trs[self._n_trans]
            self._n_trans += 1
            sev = M.MAV_SEVERITY_WARNING if tr.dst in WARNING_PHASES else M.MAV_SEVERITY_INFO
            out.extend(self.text(f"{tr.src} -> {tr.dst}: {tr.reason}", sev))
        return out

    def text(self, s: str, severity: int = M.MAV_SEVERITY_INFO) -> list[bytes]:
        """One logical STATUSTEXT: one packet (id 0) up to 50 characters, else 50-character chunks sharing an id, the
        last one shorter than 50 (an empty one when the text fills the last chunk: a NUL marks the end)."""
        b = ascii_text(s)
        if len(b) <= 50:
            return [self.pk.pack(M.MAVLink_statustext_message, severity, b, 0, 0)]
        self._text_id = self._text_id % 65535 + 1
        chunks = [b[i:i + 50] for i in range(0, len(b), 50)]
        if len(chunks[-1]) == 50:
            chunks.append(b"")
        return [self.pk.pack(M.MAVLink_statustext_message, severity, c, self._text_id, k) for k, c in enumerate(chunks)]


__all__ = ["Telemetry", "OnboardState", "TargetEstimate", "LandingTargetForm", "phase_mode", "mode_phase", "ascii_text"]
