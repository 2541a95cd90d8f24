"""Offboard guidance: the program's setpoints flown, its commands answered, and the failsafe when they stop."""
from __future__ import annotations

import math

import pytest

from landsim.core.messages import OffboardCommand, OffboardSetpoint
from landsim.guidance.config import GuidanceConfig
from landsim.guidance.offboard import MIXED_POSITION_GAIN, OffboardGuidance
from landsim.guidance.state_machine import GuidanceInput, Phase

CFG = GuidanceConfig(mode="offboard", offboard_timeout_s=1.0, offboard_hold_s=3.0, offboard_start_s=20.0)
P0 = (0.0, 0.0, -10.0)


def inp(t: float, p=P0, v=(0.0, 0.0, 0.0), thrust: float = 1.0) -> GuidanceInput:
    return GuidanceInput(t, p, v, thrust)


def sp(t: float, p=(1.0, 2.0, -10.0), v=(0.0, 0.0, 0.0), use_p=(True, True, True), use_v=(False, False, False), yaw=None):
    return OffboardSetpoint(t, p, v, use_p, use_v, yaw)


def offboard(t: float = 0.0) -> OffboardGuidance:
    g = OffboardGuidance(CFG, P0, 0.0)
    g.step(inp(t))
    assert g.handle(sp(t)).accepted
    assert g.handle(OffboardCommand(t, "mode", "offboard")).accepted and g.phase == Phase.OFFBOARD
    return g


def test_offboard_needs_setpoints_streaming_first():
    g = OffboardGuidance(CFG, P0, 0.0)
    r = g.handle(OffboardCommand(0.0, "mode", "offboard"))
    assert not r.accepted and "stream setpoints first" in r.reason and g.phase == Phase.HOLD
    assert g.step(inp(0.1)).p_w == P0  # holding where it started


def test_position_setpoints_are_flown_and_mixed_axes_become_velocities():
    g = offboard()
    s = g.step(inp(0.1))
    assert s.mode == "position" and s.p_w == (1.0, 2.0, -10.0)
    g.handle(sp(0.2, p=(1.0, 2.0, 0.0), v=(0.0, 0.0, 0.5), use_p=(True, True, False), use_v=(False, False, True), yaw=1.0))
    s = g.step(inp(0.3, p=(0.0, 0.0, -10.0)))
    assert s.mode == "velocity" and s.yaw == 1.0
    assert s.v_w == pytest.approx((MIXED_POSITION_GAIN * 1.0, MIXED_POSITION_GAIN * 2.0, 0.5))


def test_a_non_finite_setpoint_is_refused_and_the_last_good_one_stays():
    g = offboard()
    r = g.handle(sp(0.1, p=(math.nan, 0.0, -5.0)))
    assert not r.accepted and "not finite" in r.reason and g.refused == 1
    assert g.step(inp(0.2)).p_w == (1.0, 2.0, -10.0)


def test_setpoints_that_stop_hold_then_land_where_the_vehicle_is():
    g = offboard()
    g.step(inp(0.5))
    g.step(inp(1.1, p=(1.0, 2.0, -10.0)))  # 1.1 s after the last setpoint
    assert g.phase == Phase.FAILSAFE and "no offboard setpoint for 1 s" in g.transitions[-1].reason
    assert g.step(inp(2.0, p=(1.1, 2.0, -10.0))).p_w == (1.0, 2.0, -10.0)  # holds where the failsafe began
    g.step(inp(4.0))
    assert g.phase == Phase.FAILSAFE
    s = g.step(inp(4.2))
    assert g.phase == Phase.DESCEND and s.mode == "land" and s.v_w[2] == CFG.descent_rate_mps
    t = 4.2
    while g.phase != Phase.DISARMED and t < 20.0:  # on the ground: no descent, collective unloaded
        t += 0.1
        g.step(inp(t, thrust=0.4))
    assert g.phase == Phase.DISARMED and g.done


def test_a_lost_link_is_the_failsafe_at_once():
    g = offboard()
    g.handle(OffboardCommand(0.3, "link_lost"))
    assert g.phase == Phase.FAILSAFE and "link is lost" in g.transitions[-1].reason


def test_commands_answer_as_an_autopilot_would():
    g = offboard()
    assert not g.handle(OffboardCommand(0.1, "disarm")).accepted  # in flight
    assert g.handle(OffboardCommand(0.1, "arm")).reason == "already armed"
    assert not g.handle(OffboardCommand(0.1, "takeoff", math.nan)).accepted
    assert not g.handle(OffboardCommand(0.1, "mode", "final")).accepted
    assert g.handle(OffboardCommand(0.2, "takeoff", 15.0)).accepted and g.phase == Phase.TAKEOFF
    assert g.step(inp(0.3)).p_w[2] == -15.0
    g.step(inp(0.4, p=(0.0, 0.0, -14.9)))
    assert g.phase == Phase.HOLD
    assert g.handle(OffboardCommand(0.5, "land")).accepted and g.phase == Phase.DESCEND
    assert g.handle(OffboardCommand(0.6, "disarm", force=True)).accepted and g.phase == Phase.DISARMED
    assert not g.handle(OffboardCommand(0.7, "land")).accepted  # disarmed: arm first


def test_no_program_at_all_lands_in_bounded_time():
    g = OffboardGuidance(CFG, P0, 0.0)
    for k in range(201):
        g.step(inp(k * 0.1))
    assert g.phase == Phase.DESCEND and "no offboard program took control within 20 s" in g.transitions[-1].reason
