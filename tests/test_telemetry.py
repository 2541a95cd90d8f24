"""Telemetry packets, decoded by pymavlink: frames, units and fields as common.xml defines them."""
from __future__ import annotations

import math

import numpy as np
import pytest

from landsim.core.messages import NavEstimate
from landsim.core.rotations import euler_to_quat, rot_z
from landsim.guidance.state_machine import Phase, Transition
from landsim.mavlink.codec import Packer
from landsim.mavlink.codec import mavlink2 as M
from landsim.mavlink.telemetry import EARTH_RADIUS_M, OnboardState, TargetEstimate, Telemetry, mode_phase, phase_mode


def decode(packets: list[bytes]) -> list:
    rx = M.MAVLink(None, 255, 0)
    out = []
    for p in packets:
        m = rx.parse_char(p)
        assert m is not None and m.get_type() != "BAD_DATA", m
        out.append(m)
    return out


def nav_estimate(p_l, pad_yaw: float, R_l_b: np.ndarray) -> NavEstimate:
    z3, I3 = np.zeros(3), np.eye(3)
    return NavEstimate(1.0, np.array(p_l, float), z3, I3 * 1e-4, I3 * 1e-4, 0.0, 0.01, R_l_b, "vision", z3, z3, 1.0,
                       True, 0.5, 0.9, 0, np.array([3.0, 4.0, 0.0]), pad_yaw)


def state(phase: str = "offboard", target: TargetEstimate | None = None, t: float = 0.0, transitions=()) -> OnboardState:
    return OnboardState(t, tuple(euler_to_quat(0.05, -0.1, math.radians(90.0))), (0.01, 0.02, 0.03), (111.0, -50.0, -20.0),
                        (1.0, -0.5, 0.25), phase, transitions, target)


def by_type(msgs: list, name: str) -> list:
    return [m for m in msgs if m.get_type() == name]


@pytest.mark.parametrize("n_rotors,mav_type", [(4, M.MAV_TYPE_QUADROTOR), (6, M.MAV_TYPE_HEXAROTOR)])
def test_the_heartbeat_is_a_generic_autopilot_with_the_armed_bit(n_rotors, mav_type):
    tm = Telemetry(Packer(1, 1), n_rotors)
    hb = by_type(decode(tm.tick(state("offboard"))), "HEARTBEAT")[0]
    assert hb.type == mav_type and hb.autopilot == M.MAV_AUTOPILOT_GENERIC  # never PX4 (12) nor ArduPilot (3)
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED and hb.base_mode & M.MAV_MODE_FLAG_GUIDED_ENABLED
    assert mode_phase(hb.custom_mode) == Phase.OFFBOARD and phase_mode("offboard") == hb.custom_mode
    tm2 = Telemetry(Packer(1, 1), n_rotors)
    hb2 = by_type(decode(tm2.tick(state("disarmed"))), "HEARTBEAT")[0]
    assert not hb2.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED and hb2.system_status == M.MAV_STATE_STANDBY


def test_the_once_a_second_messages_come_once_a_second_and_the_tick_ends_with_local_position():
    tm = Telemetry(Packer(1, 1), 4)
    counts = []
    for k in range(21):  # 2 s at 10 Hz
        msgs = decode(tm.tick(state(t=k * 0.1)))
        assert msgs[-1].get_type() == "LOCAL_POSITION_NED"
        counts.append(len(by_type(msgs, "HEARTBEAT")))
    assert sum(counts) == 3 and counts[0] == counts[10] == counts[20] == 1


def test_a_disarm_is_announced_at_once_not_at_the_next_once_a_second_slot():
    # A trial ends 1 s after the disarm; a heartbeat just sent (armed) at the disarm's tick would otherwise leave the
    # next one, the first disarmed, at the end: a peer waiting for the disarm (examples/companion_precland.py) never
    # hears it.
    tm = Telemetry(Packer(1, 1), 4)
    hbs = []
    for k, phase in enumerate(["touchdown", "disarmed", "disarmed", "disarmed"]):  # 10 Hz, the slot was at t = 0
        hbs.append(by_type(decode(tm.tick(state(phase, t=k * 0.1))), "HEARTBEAT"))
    assert [len(h) for h in hbs] == [1, 1, 0, 0]
    assert hbs[0][0].base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED and not hbs[1][0].base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert hbs[1][0].system_status == M.MAV_STATE_STANDBY
    later = [len(by_type(decode(tm.tick(state("disarmed", t=t))), "HEARTBEAT")) for t in (1.0, 1.1)]
    assert later == [0, 1]  # the once-a-second clock restarted at the disarm (0.1 s)


def test_positions_attitude_and_landed_state_in_common_xml_units():
    tm = Telemetry(Packer(1, 1), 4, home_lat_deg=47.0, home_lon_deg=8.0)
    msgs = decode(tm.tick(state("descend", t=12.345)))
    att, = by_type(msgs, "ATTITUDE")
    assert att.time_boot_ms == 12345 and att.roll == pytest.approx(0.05, abs=1e-6)
    assert att.pitch == pytest.approx(-0.1, abs=1e-6) and att.yaw == pytest.approx(math.pi / 2, abs=1e-6)
    lp, = by_type(msgs, "LOCAL_POSITION_NED")
    assert (lp.x, lp.y, lp.z, lp.vx) == pytest.approx((111.0, -50.0, -20.0, 1.0))
    gp, = by_type(msgs, "GLOBAL_POSITION_INT")
    assert gp.lat == int((47.0 + math.degrees(111.0 / EARTH_RADIUS_M)) * 1e7)  # degE7
    assert gp.lon < 8.0e7 and gp.relative_alt == 20000 and gp.alt == 20000  # mm
    assert (gp.vx, gp.vy, gp.vz, gp.hdg) == (100, -50, 25, 9000)  # cm/s, cdeg
    ess, = by_type(msgs, "EXTENDED_SYS_STATE")
    assert ess.landed_state == M.MAV_LANDED_STATE_LANDING


def test_landing_target_in_px4s_position_form_is_the_targets_position_in_the_local_frame():
    # 2 m south of a pad yawed 30°, 8 m up; the body heading 90° from the pad's x axis.
    est = nav_estimate((-2.0, 0.0, -8.0), math.radians(30.0), rot_z(math.radians(90.0)))
    tg = TargetEstimate.from_nav(est, 3.0)
    assert np.allclose(tg.r_w, rot_z(math.radians(30.0)) @ [2.0, 0.0, 8.0])
    st = state(target=tg)
    lt, = by_type(decode(Telemetry(Packer(1, 1), 4, "position").tick(st)), "LANDING_TARGET")
    assert lt.position_valid == 1 and lt.frame == M.MAV_FRAME_LOCAL_NED == 1
    assert (lt.x, lt.y, lt.z) == pytest.approx(np.add(st.p_w, tg.r_w), abs=1e-4)
    assert lt.distance == pytest.approx(math.sqrt(68.0), rel=1e-6)
    assert lt.size_x == pytest.approx(2 * math.atan(3.0 / math.sqrt(68.0)), rel=1e-5)
    assert lt.q == pytest.approx([math.cos(math.radians(15)), 0, 0, math.sin(math.radians(15))], abs=1e-6)


@pytest.mark.parametrize("heading_deg,los_body", [(0.0, (2.0, 0.0, 8.0)), (90.0, (0.0, -2.0, 8.0))])
def test_landing_target_in_ardupilots_angle_form_gives_its_line_of_sight(heading_deg, los_body):
    # The pad 2 m north: ahead when heading north, on the left when heading east.
    est = nav_estimate((-2.0, 0.0, -8.0), 0.0, rot_z(math.radians(heading_deg)))
    lt, = by_type(decode(Telemetry(Packer(1, 1), 4, "angle").tick(state(target=TargetEstimate.from_nav(est, 3.0)))),
                  "LANDING_TARGET")
    assert lt.frame == M.MAV_FRAME_BODY_FRD and lt.position_valid == 0
    los = np.array([-math.tan(lt.angle_y), math.tan(lt.angle_x), 1.0])  # AC_PrecLand_Companion's reading
    assert los / np.linalg.norm(los) * lt.distance == pytest.approx(los_body, abs=1e-4)


def test_no_landing_target_without_the_filter_in_vision_mode():
    assert not by_type(decode(Telemetry(Packer(1, 1), 4).tick(state())), "LANDING_TARGET")


def test_every_transition_goes_out_once_as_statustext_chunks_that_reassemble_to_its_reason():
    reason = "land detector: |v_z| < 0.30 m/s and thrust < 0.85 of hover, or thrust < 0.50 of hover, for 1.0 s"
    trs = [Transition(0.0, Phase.HOLD, Phase.HOLD, "start"), Transition(1.0, Phase.OFFBOARD, Phase.TOUCHDOWN, reason),
           Transition(1.1, Phase.OFFBOARD, Phase.FAILSAFE, "σ ≥ 1 s")]
    tm = Telemetry(Packer(1, 1), 4)
    texts = by_type(decode(tm.tick(state(t=1.1, transitions=trs))), "STATUSTEXT")
    assert not by_type(decode(tm.tick(state(t=1.2, transitions=trs))), "STATUSTEXT")  # once
    long = [m for m in texts if m.id != 0]
    assert [m.chunk_seq for m in long] == list(range(len(long))) and len(long) >= 3
    assert "".join(m.text for m in long) == f"offboard -> touchdown: {reason}"
    short, = [m for m in texts if m.id == 0]
    assert short.text == "offboard -> failsafe: sigma >= 1 s"
    assert short.severity == M.MAV_SEVERITY_WARNING and long[0].severity == M.MAV_SEVERITY_INFO
