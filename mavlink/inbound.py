"""What the peer sends: parsed by pymavlink, checked here, and turned into core messages for guidance.

Every packet ends in exactly one count of `Inbound.counts` (docs/mavlink.md lists the kinds): a malformed one (bad
prefix, CRC, length, flags, signature), an unknown message id, a command refused (another sender, not for this
system, a non-finite or out-of-range field, an unsupported frame or command), or one taken. Nothing a peer sends
raises: the parser runs with pymavlink's robust parsing and any other failure is counted as ``parser_error``.

Who may command: the first system and component whose command (SET_POSITION_TARGET_LOCAL_NED, COMMAND_LONG) is
well formed becomes the commander; commands from anyone else are counted (``foreign_sender``) and refused, with a
COMMAND_ACK DENIED to a COMMAND_LONG. With a signing key, commands must be signed with it: unsigned ones
(``unsigned``) and wrongly signed ones (``bad_signature``) are refused by the parser, before anything reads them.
Requests that only read (parameters, the mission list) are answered to anyone.
"""
from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable

import numpy as np

from landsim.core.messages import CommandReply, OffboardCommand, OffboardSetpoint
from landsim.core.rotations import quat_to_dcm
from landsim.guidance.state_machine import Phase
from landsim.mavlink.codec import Packer
from landsim.mavlink.codec import mavlink2 as M
from landsim.mavlink.telemetry import OnboardState, Telemetry, mode_phase

Handler = Callable[[OffboardSetpoint | OffboardCommand], CommandReply]

#: Messages that command the vehicle: only the commander's are taken, and with signing only signed ones.
COMMAND_IDS = {M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED, M.MAVLINK_MSG_ID_COMMAND_LONG,
               M.MAVLINK_MSG_ID_COMMAND_INT, M.MAVLINK_MSG_ID_SET_MODE, M.MAVLINK_MSG_ID_PARAM_SET,
               M.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT, M.MAVLINK_MSG_ID_MISSION_COUNT,
               M.MAVLINK_MSG_ID_MISSION_ITEM_INT, M.MAVLINK_MSG_ID_MISSION_CLEAR_ALL}
#: pymavlink's BAD_DATA reasons → count kinds.
_BAD = (("Bad prefix", "bad_prefix"), ("invalid MAVLink CRC", "bad_crc"), ("invalid MAVLink message length", "bad_length"),
        ("invalid incompat_flags", "bad_flags"), ("Invalid signature", "signature"))
#: Largest position (m) and speed (m/s) a setpoint may ask for.
MAX_POSITION_M = 10_000.0
MAX_SPEED_MPS = 30.0
#: type_mask bits (POSITION_TARGET_TYPEMASK).
_P_IGN, _V_IGN, _A_IGN = (1, 2, 4), (8, 16, 32), (64, 128, 256)
_FORCE, _YAW_IGN = 512, 1024
FRAMES = {M.MAV_FRAME_LOCAL_NED: "LOCAL_NED", M.MAV_FRAME_BODY_OFFSET_NED: "BODY_OFFSET_NED"}
#: MAV_CMD_COMPONENT_ARM_DISARM's param2 that forces a disarm in flight.
FORCE_DISARM = 21196.0
NOT_OFFBOARD = CommandReply(False, "guidance is not offboard ([guidance] mode = \"offboard\" hands it to a program)")


class Inbound:
    """Parses, checks and answers the peer's packets.

    Args:
        packer, telemetry: the link's (replies share its sequence numbers; refusals go out as STATUSTEXT).
        key: MAVLink 2 signing secret, or None for no signing.
        params: the read-only parameters PARAM_REQUEST_LIST lists (name ≤ 16 characters → value).
    """

    def __init__(self, packer: Packer, telemetry: Telemetry, key: bytes | None = None,
                 params: dict[str, float] | None = None) -> None:
        self.pk, self.tm = packer, telemetry
        self.sysid, self.compid = packer.sysid, packer.compid
        self.parser = M.MAVLink(None, self.sysid, self.compid)
        self.parser.robust_parsing = True
        if key is not None:
            self.parser.signing.secret_key = key
            # Only what reads may come unsigned; pymavlink asks this for unsigned and wrongly signed packets alike.
            self.parser.signing.allow_unsigned_callback = lambda _mav, msgid: msgid not in COMMAND_IDS
        self.params = dict(params or {})
        self.counts: Counter[str] = Counter()
        self.commander: tuple[int, int] | None = None
        self._text_t: dict[str, float] = {}

    # -- parsing ---------------------------------------------------------------------------------------------------------
    def parse(self, data: bytes) -> list:
        """The well-formed messages in ``data`` (a stream: a packet may straddle two calls); the rest is counted."""
        try:
            msgs = self.parser.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 (a parser fault must never reach the loop)
            self.counts["parser_error"] += 1
            self.parser.buf, self.parser.buf_index = bytearray(), 0
            self.parser.expected_length = M.HEADER_LEN_V1 + 2
            return []
        good = []
        for m in msgs:
            t = m.get_type()
            if t == "BAD_DATA":
                self.counts[self._bad_kind(m)] += 1
            elif t.startswith("UNKNOWN_"):
                self.counts["unknown_id"] += 1
            else:
                good.append(m)
        return good

    @staticmethod
    def _bad_kind(m) -> str:  # noqa: ANN001
        reason = str(getattr(m, "reason", ""))
        for prefix, kind in _BAD:
            if reason.startswith(prefix):
                if kind == "signature":
                    d = m.data
                    signed = len(d) > 2 and d[0] == M.PROTOCOL_MARKER_V2 and d[2] & M.MAVLINK_IFLAG_SIGNED
                    return "bad_signature" if signed else "unsigned"
                return kind
        return "malformed"

    # -- answering -------------------------------------------------------------------------------------------------------
    def handle(self, m, st: OnboardState, handler: Handler | None) -> list[bytes]:  # noqa: ANN001, C901
        """Answer one well-formed message at the onboard state ``st``; returns the reply packets."""
        mid = m.get_msgId()
        src = (m.get_srcSystem(), m.get_srcComponent())
        if mid == M.MAVLINK_MSG_ID_HEARTBEAT or mid == M.MAVLINK_MSG_ID_SYSTEM_TIME:
            self.counts["taken"] += 1
            return []
        if mid == M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST:
            self.counts["taken"] += 1
            return [self._param(i) for i in range(len(self.params))]
        if mid == M.MAVLINK_MSG_ID_PARAM_REQUEST_READ:
            self.counts["taken"] += 1
            names = list(self.params)
            pid = m.param_id.decode("ascii", "replace") if isinstance(m.param_id, bytes) else str(m.param_id)
            i = m.param_index if 0 <= m.param_index < len(names) else (names.index(pid) if pid in names else -1)
            return [self._param(i)] if i >= 0 else []
        if mid == M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST:
            self.counts["taken"] += 1
            mt = m.mission_type if 0 <= m.mission_type <= 255 else 0
            return [self.pk.pack(M.MAVLink_mission_count_message, src[0], src[1], 0, mt)]
        if mid not in COMMAND_IDS:
            self.counts["ignored"] += 1
            return []
        # A command: for this system, from the commander.
        tgt_sys = getattr(m, "target_system", 0)
        tgt_comp = getattr(m, "target_component", 0)
        if tgt_sys not in (0, self.sysid) or tgt_comp not in (0, self.compid):
            self.counts["not_for_us"] += 1
            return []
        if self.commander is not None and src != self.commander:
            self.counts["foreign_sender"] += 1
            if mid == M.MAVLINK_MSG_ID_COMMAND_LONG:
                return [self._ack(m, src, M.MAV_RESULT_DENIED)]
            return []
        if mid == M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED:
            return self._setpoint(m, src, st, handler)
        if mid == M.MAVLINK_MSG_ID_COMMAND_LONG:
            return self._command_long(m, src, st, handler)
        self.counts["unsupported"] += 1
        if mid == M.MAVLINK_MSG_ID_COMMAND_INT:
            return [self._ack(m, src, M.MAV_RESULT_UNSUPPORTED)]
        return self._refuse("unsupported", f"{m.get_type()} is not supported (docs/mavlink.md)", st.t)

    def _lock(self, src: tuple[int, int], st: OnboardState) -> list[bytes]:
        if self.commander is not None:
            return []
        self.commander = src
        return self.tm.text(f"commands accepted from system {src[0]} component {src[1]} only", M.MAV_SEVERITY_NOTICE)

    def _refuse(self, kind: str, reason: str, t: float) -> list[bytes]:
        """A STATUSTEXT for a refusal, at most one per kind and simulated second (a flood of bad packets must not
        become a flood of replies)."""
        last = self._text_t.get(kind)
        if last is not None and t - last < 1.0:
            return []
        self._text_t[kind] = t
        return self.tm.text(reason, M.MAV_SEVERITY_WARNING)

    def _param(self, i: int) -> bytes:
        name, value = list(self.params.items())[i]
        return self.pk.pack(M.MAVLink_param_value_message, name.encode()[:16], float(value), M.MAV_PARAM_TYPE_REAL32,
                            len(self.params), i)

    def _ack(self, m, src: tuple[int, int], result: int) -> bytes:  # noqa: ANN001
        return self.pk.pack(M.MAVLink_command_ack_message, m.command, result, 0, 0, src[0], src[1])

    def _setpoint(self, m, src: tuple[int, int], st: OnboardState, handler: Handler | None) -> list[bytes]:  # noqa: ANN001
        t = st.t
        mask = m.type_mask
        if m.coordinate_frame not in FRAMES:
            self.counts["unsupported"] += 1
            return self._refuse("frame", f"setpoint refused: frame {m.coordinate_frame} is not LOCAL_NED (1) or "
                                         "BODY_OFFSET_NED (9)", t)
        use_p = tuple(not mask & b for b in _P_IGN)
        use_v = tuple(not mask & b for b in _V_IGN)
        use_a = any(not mask & b for b in _A_IGN)
        use_yaw = not mask & _YAW_IGN
        p, v, a = (m.x, m.y, m.z), (m.vx, m.vy, m.vz), (m.afx, m.afy, m.afz)
        used = [x for x, u in zip(p, use_p) if u] + [x for x, u in zip(v, use_v) if u] + ([m.yaw] if use_yaw else [])
        if use_a:
            used += list(a)
        if not all(math.isfinite(x) for x in used):
            self.counts["nan_setpoint"] += 1
            return self._refuse("nan", "setpoint refused: a field it uses is NaN or infinite", t)
        if mask & _FORCE or (use_a and any(a)):
            self.counts["unsupported"] += 1
            return self._refuse("accel", "setpoint refused: acceleration and force setpoints are not supported", t)
        if (any(abs(x) > MAX_POSITION_M for x, u in zip(p, use_p) if u)
                or any(abs(x) > MAX_SPEED_MPS for x, u in zip(v, use_v) if u)):
            self.counts["out_of_range"] += 1
            return self._refuse("range", f"setpoint refused: beyond {MAX_POSITION_M:g} m or {MAX_SPEED_MPS:g} m/s", t)
        yaw = float(m.yaw) if use_yaw else None
        if m.coordinate_frame == M.MAV_FRAME_BODY_OFFSET_NED:
            # common.xml: BODY_OFFSET_NED is BODY_FRD: axes along the vehicle's attitude, origin at the vehicle.
            if len(set(use_p)) > 1 or len(set(use_v)) > 1:
                self.counts["unsupported"] += 1
                return self._refuse("body_axes", "setpoint refused: in BODY_OFFSET_NED give all three position axes "
                                                 "or none, and the same for velocity", t)
            R = quat_to_dcm(np.asarray(st.q_wb, float))
            pw = np.asarray(st.p_w, float) + R @ np.asarray(p, float)
            vw = R @ np.asarray(v, float)
            p, v = tuple(pw.tolist()), tuple(vw.tolist())
            if yaw is not None:
                yaw += st.euler[2]
        out = self._lock(src, st)
        self.counts["setpoint"] += 1
        r = NOT_OFFBOARD if handler is None else handler(OffboardSetpoint(t, p, v, use_p, use_v, yaw))
        if not r.accepted:
            self.counts["refused_by_guidance"] += 1
            out += self._refuse("guidance", r.reason, t)
        return out

    def _command_long(self, m, src: tuple[int, int], st: OnboardState, handler: Handler | None) -> list[bytes]:  # noqa: ANN001, C901
        t, cmd = st.t, m.command
        p = (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7)
        msg: OffboardCommand | None = None
        if cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] not in (0.0, 1.0):
                return self._bad_command(m, src, "out_of_range" if math.isfinite(p[0]) else "nan_command")
            msg = OffboardCommand(t, "arm" if p[0] == 1.0 else "disarm", force=p[1] == FORCE_DISARM)
        elif cmd == M.MAV_CMD_NAV_TAKEOFF:
            if not math.isfinite(p[6]):
                return self._bad_command(m, src, "nan_command")
            if not 0.0 < p[6] <= 500.0:
                return self._bad_command(m, src, "out_of_range")
            msg = OffboardCommand(t, "takeoff", float(p[6]))
        elif cmd == M.MAV_CMD_NAV_LAND:
            msg = OffboardCommand(t, "land")  # lands where the vehicle is: the position params are not used
        elif cmd == M.MAV_CMD_DO_SET_MODE:
            if not (math.isfinite(p[0]) and math.isfinite(p[1])):
                return self._bad_command(m, src, "nan_command")
            # custom_mode is the guidance phase (`telemetry.phase_mode`); without the custom flag, GUIDED is offboard.
            base, custom = int(p[0]), p[1]
            if base & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                phase = mode_phase(int(custom)) if custom == int(custom) else None
            else:
                phase = Phase.OFFBOARD if base & M.MAV_MODE_FLAG_GUIDED_ENABLED else None
            if phase is None:
                return self._bad_command(m, src, "out_of_range")
            msg = OffboardCommand(t, "mode", str(phase))
        if msg is None:
            self.counts["unsupported"] += 1
            return [self._ack(m, src, M.MAV_RESULT_UNSUPPORTED)]
        out = self._lock(src, st)
        self.counts["command"] += 1
        r = NOT_OFFBOARD if handler is None else handler(msg)
        if not r.accepted:
            self.counts["refused_by_guidance"] += 1
            out += self.tm.text(r.reason, M.MAV_SEVERITY_WARNING)
        return out + [self._ack(m, src, M.MAV_RESULT_ACCEPTED if r.accepted else M.MAV_RESULT_DENIED)]

    def _bad_command(self, m, src: tuple[int, int], kind: str) -> list[bytes]:  # noqa: ANN001
        self.counts[kind] += 1
        return [self._ack(m, src, M.MAV_RESULT_DENIED)]


def is_lockstep_reply(m, ms: int, commander: tuple[int, int] | None) -> bool:  # noqa: ANN001
    """Whether ``m`` ends the peer's turn at the tick of ``ms`` (time_boot_ms): a SET_POSITION_TARGET_LOCAL_NED or a
    SYSTEM_TIME stamped with that tick's time or later, from the commander (anyone before there is one)."""
    mid = m.get_msgId()
    if mid not in (M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED, M.MAVLINK_MSG_ID_SYSTEM_TIME):
        return False
    if commander is not None and (m.get_srcSystem(), m.get_srcComponent()) != commander:
        return False
    return m.time_boot_ms >= ms


__all__ = ["Inbound", "Handler", "COMMAND_IDS", "is_lockstep_reply", "Phase"]
