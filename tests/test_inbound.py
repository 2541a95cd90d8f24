"""10⁵ malformed and random packets through the link's parser: nothing raises, each kind is counted and ignored,
and guidance only ever sees well-formed, finite commands from the commander."""
from __future__ import annotations

import math
import struct

import numpy as np

from landsim.core.messages import OffboardSetpoint
from landsim.guidance.config import GuidanceConfig
from landsim.guidance.offboard import OffboardGuidance
from landsim.guidance.state_machine import GuidanceInput, Phase
from landsim.mavlink.codec import Packer
from landsim.mavlink.codec import mavlink2 as M
from landsim.mavlink.link import LinkOptions, MavlinkLink
from landsim.mavlink.telemetry import OnboardState

N_PACKETS = 100_000
SP = M.MAVLink_set_position_target_local_ned_message
CL = M.MAVLink_command_long_message
POS_ONLY = 0b110111111000  # x, y, z used; velocity, acceleration, yaw and yaw rate ignored


def setpoint(pk: Packer, x: float, y: float, z: float, frame: int = M.MAV_FRAME_LOCAL_NED, mask: int = POS_ONLY,
             ms: int = 0) -> bytes:
    return pk.pack(SP, ms, 1, 1, frame, mask, x, y, z, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def command(pk: Packer, cmd: int, *params: float) -> bytes:
    p = list(params) + [0.0] * (7 - len(params))
    return pk.pack(CL, 1, 1, cmd, 0, *p)


class Recorder:
    """The real offboard guidance, with a record of every message it was handed."""

    def __init__(self) -> None:
        self.g = OffboardGuidance(GuidanceConfig(mode="offboard"), (0.0, 0.0, -10.0), 0.0)
        self.g.step(GuidanceInput(0.0, (0.0, 0.0, -10.0), (0.0, 0.0, 0.0), 1.0))
        self.seen: list = []

    def __call__(self, msg):  # noqa: ANN001, ANN204
        self.seen.append(msg)
        return self.g.handle(msg)


KINDS = ["bad_crc", "truncated", "unknown_id", "bad_length", "garbage", "out_of_range", "nan_setpoint", "nan_command",
         "foreign", "bad_frame"]
#: Distinct packets made of each kind; the storm draws its N_PACKETS from them (making each costs more than parsing).
POOL_PER_KIND = 300


def storm(rng: np.random.Generator, good: Packer, foreign: Packer) -> tuple[list[bytes], dict[str, int]]:
    """N_PACKETS packets, one kind each, in random order; returns them and how many of each kind were drawn."""
    pool = {kind: [bad_packet(kind, rng, good, foreign) for _ in range(POOL_PER_KIND)] for kind in KINDS}
    made = dict.fromkeys(KINDS, 0)
    out = []
    for k, i in zip(rng.integers(0, len(KINDS), N_PACKETS), rng.integers(0, POOL_PER_KIND, N_PACKETS)):
        made[KINDS[k]] += 1
        out.append(pool[KINDS[k]][i])
    return out, made


def bad_packet(kind: str, rng: np.random.Generator, good: Packer, foreign: Packer) -> bytes:
    """One packet of a kind."""
    x = float(rng.uniform(-5, 5))
    if kind == "bad_crc":
        b = bytearray(setpoint(good, x, 0.0, -5.0))
        b[-1] ^= 0x5A
    elif kind == "truncated":
        b = bytearray(command(good, M.MAV_CMD_NAV_LAND)[: int(rng.integers(1, 20))])
    elif kind == "unknown_id":
        b = bytearray(setpoint(good, x, 0.0, -5.0))
        b[7:10] = struct.pack("<I", int(rng.integers(50000, 2**24)))[:3]  # no such message id
    elif kind == "bad_length":
        b = bytearray(setpoint(good, x, 0.0, -5.0))
        b[1] = (b[1] + int(rng.integers(1, 40))) & 0xFF
    elif kind == "garbage":
        b = bytearray(rng.integers(0, 256, int(rng.integers(1, 30))).astype(np.uint8).tobytes())
    elif kind == "out_of_range":
        b = bytearray(setpoint(good, 1e7, 0.0, -5.0) if rng.random() < 0.5 else command(good, M.MAV_CMD_COMPONENT_ARM_DISARM, 7.0))
    elif kind == "nan_setpoint":
        b = bytearray(setpoint(good, math.nan, 0.0, -5.0))
    elif kind == "nan_command":
        b = bytearray(command(good, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, math.nan))
    elif kind == "foreign":
        b = bytearray(command(foreign, M.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 21196.0))
    else:
        b = bytearray(setpoint(good, x, 0.0, -5.0, frame=int(rng.choice([0, 3, 8, 12, 250]))))
    return bytes(b)


def test_a_storm_of_bad_packets_never_reaches_guidance_and_each_kind_is_counted():
    rng = np.random.default_rng(16)
    link = MavlinkLink(LinkOptions(), 4)  # no socket, no .tlog: the parser and the checks alone
    good, foreign = Packer(1, 191), Packer(7, 1)
    rec = Recorder()
    link._state = OnboardState(0.0, (1.0, 0.0, 0.0, 0.0), (0.0,) * 3, (0.0, 0.0, -10.0), (0.0,) * 3, "hold")
    replies: list[bytes] = []
    link.transport = None
    link._emit = lambda packets, tlog=True: replies.extend(packets)  # collect the replies
    # The commander speaks first (a good setpoint), then the storm, in datagram-sized batches.
    link.feed(setpoint(good, 0.0, 0.0, -10.0), rec)
    packets, made = storm(rng, good, foreign)
    for i in range(0, len(packets), 50):
        link.feed(b"".join(packets[i:i + 50]), rec)
    # Afterwards the link still works: a good setpoint and the mode command are taken.
    link.feed(setpoint(good, 1.0, 2.0, -8.0) + command(good, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_GUIDED_ENABLED), rec)
    c = link.inbound.counts
    assert rec.g.phase == Phase.OFFBOARD and link.inbound.commander == (1, 191)
    # Guidance saw finite setpoints only, within range, from the commander.
    sps = [m for m in rec.seen if isinstance(m, OffboardSetpoint)]
    assert sps and all(all(math.isfinite(v) and abs(v) <= 10.0 for v in m.p_w) for m in sps)
    assert not any(getattr(m, "kind", None) in ("disarm", "takeoff") for m in rec.seen)  # the foreign disarm, the NaN takeoff
    # Every kind was counted; a corrupted packet can swallow its neighbours, so the counts are lower bounds.
    for kind in ("bad_crc", "unknown_id", "bad_prefix", "out_of_range", "nan_setpoint", "nan_command",
                 "foreign_sender", "unsupported"):
        assert c[kind] > 0, kind
    assert c["foreign_sender"] >= 0.6 * made["foreign"] and c["nan_setpoint"] >= 0.6 * made["nan_setpoint"]
    assert c["unknown_id"] >= 0.6 * made["unknown_id"]
    # A wrong length byte makes the parser take the wrong bytes: MAVLink 2 can only tell by the CRC that fails.
    assert c["bad_crc"] >= 0.6 * (made["bad_crc"] + made["bad_length"])
    assert sum(c.values()) >= 0.9 * N_PACKETS
    # The NaN setpoint is refused aloud (STATUSTEXT, once a simulated second), a NaN command with COMMAND_ACK DENIED.
    rx = M.MAVLink(None, 255, 0)
    msgs = [rx.parse_char(p) for p in replies]
    texts = [m.text for m in msgs if m.get_type() == "STATUSTEXT"]
    assert any("NaN" in t for t in texts) and len(texts) < 20
    acks = [m for m in msgs if m.get_type() == "COMMAND_ACK"]
    assert any(a.command == M.MAV_CMD_NAV_TAKEOFF and a.result == M.MAV_RESULT_DENIED for a in acks)
    assert any(a.command == M.MAV_CMD_COMPONENT_ARM_DISARM and a.result == M.MAV_RESULT_DENIED and a.target_system == 7
               for a in acks)
