"""The link over real sockets with pymavlink peers: telemetry and answers out, who may command, signing, a peer that
disconnects (the failsafe, in a closed-loop lockstep trial that is deterministic), and the .tlog read back."""
from __future__ import annotations

import hashlib
import socket
import threading
import time

import pytest

from landsim.guidance.config import GuidanceConfig
from landsim.guidance.offboard import OffboardGuidance
from landsim.guidance.state_machine import GuidanceInput, Phase
from landsim.mavlink.codec import mavlink2 as M
from landsim.mavlink.link import LinkOptions, MavlinkLink
from landsim.mavlink.telemetry import OnboardState, phase_mode
from landsim.sim.loop import Trial
from pymavlink import mavutil  # after landsim.mavlink: MAVLINK20 is set

POS_ONLY = 0b110111111000


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def state(t: float = 0.0, phase: str = "hold") -> OnboardState:
    return OnboardState(t, (1.0, 0.0, 0.0, 0.0), (0.0,) * 3, (0.0, 0.0, -10.0), (0.0,) * 3, phase)


def guidance() -> OffboardGuidance:
    g = OffboardGuidance(GuidanceConfig(mode="offboard"), (0.0, 0.0, -10.0), 0.0)
    g.step(GuidanceInput(0.0, (0.0, 0.0, -10.0), (0.0,) * 3, 1.0))
    return g


def peer(port: int, sysid: int, compid: int = 1, key: bytes | None = None):  # noqa: ANN201
    c = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sysid, source_component=compid)
    if key is not None:
        c.setup_signing(key, sign_outgoing=True)
    return c


def pump(link: MavlinkLink, handler, until, timeout_s: float = 5.0) -> None:  # noqa: ANN001
    """Tick the link (0.1 s of simulated time a tick) until ``until()`` holds (or fail after the timeout)."""
    t_end = time.monotonic() + timeout_s
    t = link._t
    while not until():
        assert time.monotonic() < t_end, "timed out"
        t += 0.1
        link.tick(state(t), handler)
        time.sleep(0.005)


def wait_msg(c, kind: str, cond=lambda m: True, timeout_s: float = 5.0):  # noqa: ANN001, ANN201
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        m = c.recv_match(type=kind, blocking=True, timeout=0.2)
        if m is not None and cond(m):
            return m
    raise AssertionError(f"no {kind}")


@pytest.fixture
def link_on():
    links = []

    def make(**kw) -> tuple[MavlinkLink, int]:
        port = free_port()
        lk = MavlinkLink(LinkOptions(url=f"udpin:127.0.0.1:{port}", **kw), 4)
        links.append(lk)
        return lk, port

    yield make
    for lk in links:
        lk.close()


def test_a_ground_station_gets_telemetry_parameters_and_an_empty_mission(link_on):
    link, port = link_on(params={"LS_A": 1.0, "LS_B": 2.5})
    gcs = peer(port, 255, 190)
    gcs.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    gcs.mav.param_request_list_send(1, 1)
    gcs.mav.mission_request_list_send(1, 1, 0)
    pump(link, None, lambda: link.inbound.counts["taken"] >= 3)
    # (recv_match drops what it is not waiting for: read in the order the link sent)
    pv = wait_msg(gcs, "PARAM_VALUE", lambda m: m.param_id == "LS_B")
    assert pv.param_value == 2.5 and pv.param_count == 2
    mc = wait_msg(gcs, "MISSION_COUNT")
    assert mc.count == 0 and mc.target_system == 255
    link.tick(state(link._t + 1.0), None)  # the next once-a-second heartbeat reaches the peer now heard
    hb = wait_msg(gcs, "HEARTBEAT")
    assert hb.autopilot == M.MAV_AUTOPILOT_GENERIC and hb.type == M.MAV_TYPE_QUADROTOR


def test_commands_from_another_sender_are_counted_and_refused(link_on):
    link, port = link_on()
    g = guidance()
    a, b = peer(port, 1, 191), peer(port, 2, 1)
    a.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, POS_ONLY, 1.0, 0.0, -10.0, 0, 0, 0, 0, 0, 0, 0, 0)
    a.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, phase_mode("offboard"),
                            0, 0, 0, 0, 0)
    pump(link, g.handle, lambda: g.phase == Phase.OFFBOARD)
    assert wait_msg(a, "COMMAND_ACK").result == M.MAV_RESULT_ACCEPTED and link.inbound.commander == (1, 191)
    b.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196, 0, 0, 0, 0, 0)  # a forced disarm
    b.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, POS_ONLY, 9.0, 9.0, -2.0, 0, 0, 0, 0, 0, 0, 0, 0)
    pump(link, g.handle, lambda: link.inbound.counts["foreign_sender"] >= 2)
    ack = wait_msg(b, "COMMAND_ACK")
    assert ack.result == M.MAV_RESULT_DENIED and ack.command == M.MAV_CMD_COMPONENT_ARM_DISARM
    assert g.phase == Phase.OFFBOARD and g._sp.p_w == (1.0, 0.0, -10.0)  # neither the disarm nor the setpoint took


def test_with_a_key_only_commands_signed_with_it_are_taken(link_on):
    key = hashlib.sha256(b"landsim test key").digest()
    link, port = link_on(key=key)
    g = guidance()
    unsigned, wrong, right = peer(port, 1, 191), peer(port, 1, 191, hashlib.sha256(b"wrong").digest()), peer(port, 1, 191, key)
    unsigned.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)  # reading needs no signature
    unsigned.mav.command_long_send(1, 1, M.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0)
    pump(link, g.handle, lambda: link.inbound.counts["unsigned"] >= 1)
    wrong.mav.command_long_send(1, 1, M.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0)
    pump(link, g.handle, lambda: link.inbound.counts["bad_signature"] >= 1)
    assert g.phase == Phase.HOLD and link.inbound.commander is None and link.inbound.counts["taken"] == 1
    right.mav.command_long_send(1, 1, M.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0)
    pump(link, g.handle, lambda: g.phase == Phase.DESCEND)
    ack = wait_msg(right, "COMMAND_ACK")  # the peer checks our signature: it takes signed packets only
    assert ack.result == M.MAV_RESULT_ACCEPTED and ack._signed


OFFBOARD_HOVER = """
[scenario]
name = "offboard-hover"
duration_s = 20.0
seed = 4
[start]
position_m = [0.0, 0.0, -3.0]
[[pads]]
name = "pad"
position_m = [0.0, 0.0]
target = true
[guidance]
mode = "offboard"
offboard_hold_s = 1.0
[mavlink]
lockstep = true
"""


def scripted_peer(port: int, quit_at_s: float) -> None:
    """Holds 3 m over the pad in lockstep, takes offboard control, and hangs up at ``quit_at_s`` (simulated)."""
    c = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=1, source_component=191)
    c.mav.heartbeat_send(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    n = 0
    while True:
        m = c.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=10)
        if m is None or m.time_boot_ms >= quit_at_s * 1e3:
            break
        if n == 2:
            c.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, M.MAV_MODE_FLAG_GUIDED_ENABLED, 0, 0, 0, 0, 0, 0)
        c.mav.set_position_target_local_ned_send(m.time_boot_ms, 1, 1, M.MAV_FRAME_LOCAL_NED, POS_ONLY, 0.0, 0.0, -3.0,
                                                 0, 0, 0, 0, 0, 0, 0, 0)
        n += 1
    c.close()


def fly_with_peer(make_scenario, quit_at_s: float):  # noqa: ANN001, ANN201
    sc = make_scenario(OFFBOARD_HOVER)
    port = free_port()
    with MavlinkLink(LinkOptions(url=f"tcpin:127.0.0.1:{port}", lockstep=True, peer_timeout_s=10.0), 4) as link:
        th = threading.Thread(target=scripted_peer, args=(port, quit_at_s), daemon=True)
        th.start()
        assert link.wait_for_peer()
        res = Trial(sc, link=link).run()
        th.join(5)
        return res, link.stats()


def test_a_peer_that_hangs_up_triggers_the_failsafe_and_lockstep_repeats_the_trial(make_scenario):
    res, stats = fly_with_peer(make_scenario, 2.0)
    tr = [(str(t.dst), t.reason) for t in res.guidance.transitions]
    phases = [p for p, _ in tr]
    assert phases[1:] == ["offboard", "failsafe", "descend", "touchdown", "disarmed"], tr
    assert "link is lost" in tr[2][1] and res.guidance.transitions[2].t == pytest.approx(2.0, abs=0.15)
    assert res.summary.outcome == "landed" and stats["inbound"]["link_lost"] == 1 and stats["lockstep_ticks"] >= 19
    again, _ = fly_with_peer(make_scenario, 2.0)
    assert again.summary.deterministic() == res.summary.deterministic()


def test_the_tlog_holds_the_packets_stamped_with_simulated_time(tmp_path):
    path = tmp_path / "trial.tlog"
    with MavlinkLink(LinkOptions(tlog=path), 6) as link:
        for k in range(25):
            link.tick(state(k * 0.1, "offboard"), None)
    log = mavutil.mavlink_connection(str(path))
    msgs = []
    while (m := log.recv_match()) is not None:
        msgs.append(m)
    kinds = {m.get_type() for m in msgs}
    assert {"HEARTBEAT", "SYS_STATUS", "EXTENDED_SYS_STATE", "ATTITUDE", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"} <= kinds
    lp = [m for m in msgs if m.get_type() == "LOCAL_POSITION_NED"]
    assert len(lp) == 25 and all(m._timestamp == pytest.approx(m.time_boot_ms * 1e-3, abs=1e-6) for m in lp)
    assert [m.type for m in msgs if m.get_type() == "HEARTBEAT"] == [M.MAV_TYPE_HEXAROTOR] * 3


def test_with_a_peer_the_trial_is_paced_to_the_wall_clock_and_without_one_it_is_not(link_on):
    fast, _ = link_on(realtime=10.0)
    t0 = time.perf_counter()
    for k in range(20):  # 2 s of simulated time, no peer: as fast as it can
        fast.tick(state(k * 0.1), None)
    assert time.perf_counter() - t0 < 0.15
    link, port = link_on(realtime=10.0)
    gcs = peer(port, 255, 190)
    gcs.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    pump(link, None, lambda: link._peer_active)
    t0, t_sim0 = time.perf_counter(), link._t
    for k in range(1, 21):  # 2 s of simulated time at 10× real time: about 0.2 s of wall time
        link.tick(state(t_sim0 + k * 0.1), None)
    now = time.perf_counter()
    assert now >= link._wall0 + link._t / 10.0 and now - t0 >= 0.15  # the clock started at the peer's first tick
