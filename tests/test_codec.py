"""The fast packer writes what pymavlink writes, byte for byte, signed or not."""
from __future__ import annotations

import hashlib

import pytest

from landsim.mavlink.codec import Packer, Signing, key_from_text
from landsim.mavlink.codec import mavlink2 as M

CASES = [
    ("heartbeat", (M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_GENERIC, 129, 7, M.MAV_STATE_ACTIVE, 3)),
    ("attitude", (1234, 0.1, -0.2, 3.0, 0.01, -0.02, 0.5)),
    ("global_position_int", (1234, 473977000, 85456000, 20000, 20000, 100, -50, 30, 35999)),
    ("local_position_ned", (1234, 1.5, -2.5, -20.0, 0.1, 0.2, 0.3)),
    ("landing_target", (1234000, 0, M.MAV_FRAME_LOCAL_NED, 0.1, -0.2, 9.5, 0.3, 0.3, 1.0, 2.0, 0.0, (1.0, 0.0, 0.0, 0.0), 0, 1)),
    ("statustext", (M.MAV_SEVERITY_INFO, b"approach -> descend: over the pad", 0, 0)),
    ("sys_status", (1, 2, 3, 0, 65535, -1, -1, 0, 0, 0, 0, 0, 0, 0, 0, 0)),
    ("param_value", (b"LS_GUIDANCE_HZ", 10.0, M.MAV_PARAM_TYPE_REAL32, 4, 0)),
    ("mission_count", (255, 190, 0, 0)),
    ("extended_sys_state", (0, M.MAV_LANDED_STATE_IN_AIR)),
    ("command_ack", (M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_RESULT_DENIED, 0, 0, 255, 190)),
]


@pytest.mark.parametrize("signed", [False, True])
@pytest.mark.parametrize("name,values", CASES, ids=[c[0] for c in CASES])
def test_the_packer_writes_pymavlinks_bytes(name, values, signed):
    key = hashlib.sha256(b"landsim").digest()
    mav = M.MAVLink(None, 1, 1)
    pk = Packer(1, 1, Signing(key, 3, 123456) if signed else None)
    if signed:
        mav.signing.secret_key, mav.signing.sign_outgoing, mav.signing.link_id, mav.signing.timestamp = key, True, 3, 123456
    for seq in range(3):  # the sequence number and the signature timestamp advance alike
        want = getattr(mav, f"{name}_encode")(*values).pack(mav)
        mav.seq = (mav.seq + 1) % 256
        assert pk.pack(getattr(M, f"MAVLink_{name}_message"), *values) == want, seq
    # and pymavlink reads it back
    rx = M.MAVLink(None, 2, 1)
    if signed:
        rx.signing.secret_key = key
    m = rx.parse_char(want)
    assert m is not None and m.get_type() == name.upper()


def test_a_key_file_holds_hex_or_a_passphrase():
    raw = bytes(range(32))
    assert key_from_text(raw.hex() + "\n") == raw
    assert key_from_text("correct horse\n") == hashlib.sha256(b"correct horse").digest()
    assert len(key_from_text("x" * 64)) == 32  # 64 characters that are not hex: a passphrase
