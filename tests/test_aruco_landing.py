"""The ArUco paper's Algorithms 1 and 2 (guidance/aruco_landing.py): marker choice, border, speeds, loiter and
recovery, abort, the hand-over below z1, and a short closed-loop landing on rendered frames."""
from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import scenario_from_toml
from landsim.core.frames import R_BC_DOWN
from landsim.guidance.aruco_landing import ArucoGuidanceInput, ArucoLandingGuidance, MarkerSighting
from landsim.guidance.config import GuidanceConfig
from landsim.guidance.state_machine import Phase
from landsim.sim.loop import run_trial

CFG = GuidanceConfig(mode="aruco-adaptive", full_stick_mps=2.5, full_stick_h_mps=12.5, arrive_radius_m=1.0)


def guidance(adaptive: bool) -> ArucoLandingGuidance:
    g = ArucoLandingGuidance(CFG, (0.0, 0.0, 0.0), 0.0, (0.0, 0.0, -20.0), R_BC_DOWN, adaptive)
    g.step(inp(0.0, -20.0, -1, ()))  # over the pad already: the protocol starts
    assert g.phase == Phase.SEARCH
    return g


def inp(t, z, frame, marks, p=(0.0, 0.0)):
    return ArucoGuidanceInput(t, (p[0], p[1], z), (0.0, 0.0, 0.0), 1.0, 0.0, frame,
                              tuple(MarkerSighting(i, xyz) for i, xyz in marks))


def test_algorithm_1_takes_the_highest_id_and_algorithm_2_waits_for_half_the_activation_altitude():
    a1, a2 = guidance(False), guidance(True)
    seq = [(20.0, {3}), (12.0, {3, 7}), (9.0, {3, 7}), (5.5, {3, 7}), (5.9, {3})]
    chosen = {1: [], 2: []}
    for k, (h, ids) in enumerate(seq):
        marks = [(i, (0.0, 0.0, h)) for i in sorted(ids)]
        for g, n in ((a1, 1), (a2, 2)):
            g.step(inp(0.1 * (k + 1), -h, k, marks))
            chosen[n].append(g.followed)
    assert chosen[1] == [3, 7, 7, 7, 3]  # Alg. 1 flips back as soon as the small marker is missed
    # Alg. 2: 3 is first seen at 20 m (adopted below 10 m), 7 at 12 m (adopted below 6 m); before any qualifies the
    # largest in view; a frame without the chosen marker holds instead of switching.
    assert chosen[2] == [3, 3, 3, 7, 7] and a2.phase == Phase.SEARCH
    assert a2.activation == {3: 20.0, 7: 12.0}


def test_border_speeds_and_directions():
    g = guidance(True)
    # Marker 3 m right of the camera at 10 m: β_x = 16.7° > α = 10°: move right (east, heading north) at v1 = 15 %.
    sp = g.step(inp(0.1, -10.0, 0, [(3, (3.0, 0.0, 10.0))]))
    assert g.phase == Phase.ALIGN and sp.mode == "velocity"
    np.testing.assert_allclose(sp.v_w, (0.0, 0.15 * 12.5, 0.0), atol=1e-12)
    # 0.8 m behind the camera (image down) at 3 m: β_y = 14.9°, within 1 m: v2 = 5 % backwards (south).
    sp = g.step(inp(0.2, -3.0, 1, [(3, (0.0, 0.8, 3.0))]))
    np.testing.assert_allclose(sp.v_w, (-0.05 * 12.5, 0.0, 0.0), atol=1e-12)
    # Inside: descend at Eq. 1, min(60 %, 2 %/m · h) of 2.5 m/s above 6 m, v3 = 10 % below.
    sp = g.step(inp(0.3, -20.0, 2, [(3, (1.0, 1.0, 20.0))]))
    assert g.phase == Phase.DESCEND and sp.mode == "land" and sp.v_w[2] == pytest.approx(0.40 * 2.5)
    sp = g.step(inp(0.4, -4.0, 3, [(3, (0.1, 0.1, 4.0))]))
    assert sp.v_w[2] == pytest.approx(0.10 * 2.5)
    # Alg. 1: 5 % moves, 10 % descent whatever the height.
    g1 = guidance(False)
    sp = g1.step(inp(0.1, -10.0, 0, [(3, (3.0, 0.0, 10.0))]))
    assert math.hypot(*sp.v_w[:2]) == pytest.approx(0.05 * 12.5)
    sp = g1.step(inp(0.2, -20.0, 1, [(3, (0.0, 0.0, 20.0))]))
    assert sp.v_w[2] == pytest.approx(0.10 * 2.5)


def test_loiter_recover_abort_and_handover():
    g1, g2 = guidance(False), guidance(True)
    for g in (g1, g2):
        g.step(inp(0.1, -8.0, 0, [(3, (0.0, 0.0, 8.0))]))
        sp = g.step(inp(0.2, -8.0, 1, []))
        assert g.phase == Phase.SEARCH
    assert g1._sp.p_w[2] == -8.0 and g2._sp.p_w[2] == -9.0  # loiter where it is; recover one metre up
    sp = g2.step(inp(30.1, -9.0, 2, []))
    assert g2.phase == Phase.SEARCH
    sp = g2.step(inp(30.3, -9.0, 3, []))  # 30 s since the last marker
    assert g2.phase == Phase.ABORT and "no marker for 30 s" in g2.transitions[-1].reason
    assert sp.mode == "position" and sp.p_w[2] == -14.0  # abort_action "hold": climb and hold
    # Below z1 the flight controller lands.
    g = guidance(True)
    sp = g.step(inp(0.1, -0.5, 0, [(7, (0.0, 0.0, 0.28))]))
    assert g.phase == Phase.FINAL and sp.mode == "land" and sp.v_w[2] == CFG.land_speed_mps


SHORT_ARUCO = """
[scenario]
name = "aruco-short"
duration_s = 40.0
seed = 2
airframe = "quad_x"

[start]
position_m = [-0.6, 0.4, -4.0]

[[pads]]
name = "pad"
file = "aruco_default"
position_m = [0.0, 0.0]
target = true

[camera]
enabled = true
mode = "daylight"
width = 640
height = 480
hfov_deg = 62.2
distortion = [0.1, -0.2, 0.0, 0.0, 0.0]

[guidance]
mode = "aruco-adaptive"
cruise_height_m = 4.0
arrive_radius_m = 2.0
full_stick_mps = 2.5
full_stick_h_mps = 12.5
v3_pct = 40.0
"""


def test_short_closed_loop_landing_on_the_small_marker():
    # 4 m up, 0.7 m off, a 640×480 camera and v3 = 40 % (1 m/s) keep it short. The camera renders, cv2.aruco
    # detects, Algorithm 2 lands.
    res = run_trial(scenario_from_toml(SHORT_ARUCO))
    s = res.summary
    assert s.outcome == "landed", s.transitions[-3:]
    # On the 18 cm marker: the border at z1 is ±5 cm; the hand-over and touchdown add the land's drift.
    assert s.touchdown_error_m < 0.25
    assert any("following marker" not in t["reason"] and t["to"] == "final" for t in s.transitions)
    assert res.guidance.followed == 7
