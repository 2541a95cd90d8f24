"""Guidance transitions with scripted inputs (no simulator)."""
from guidance.state_machine import GpsLandingGuidance, GuidanceInput, HoldGuidance, LandDetector, Phase
from scenarios.model import GuidanceConfig

CFG = GuidanceConfig(cruise_height_m=20.0, cruise_speed_mps=4.0, arrive_radius_m=0.5, settle_s=2.0, descent_rate_mps=1.0,
                     land_detect_s=1.0)


def _gi(t, p=(0.0, 0.0, -20.0), v=(0.0, 0.0, 0.0), thrust=1.0):
    return GuidanceInput(t, p, v, thrust)


def test_approach_carrot_moves_at_cruise_speed_toward_the_pad():
    g = GpsLandingGuidance(CFG, (0.0, 0.0, 0.0), 0.0, (-15.0, 0.0, -20.0))
    g.step(_gi(0.0, (-15.0, 0.0, -20.0)))
    sp = g.step(_gi(1.0, (-15.0, 0.0, -20.0)))
    assert sp.mode == "position"
    assert sp.p_w[0] == -11.0 and sp.p_w[2] == -20.0  # 4 m/s × 1 s, at cruise height
    assert sp.v_w[0] == 4.0  # velocity feed-forward along the path
    assert g.phase == Phase.APPROACH


def test_descends_only_after_settling_over_the_pad():
    g = GpsLandingGuidance(CFG, (0.0, 0.0, 0.0), 0.0, (0.0, 0.0, -20.0))
    for t in (0.0, 1.0, 1.9):
        g.step(_gi(t, (0.2, 0.0, -20.0)))
    assert g.phase == Phase.APPROACH
    g.step(_gi(2.5, (2.0, 0.0, -20.0)))  # drifted out: the settle timer restarts
    g.step(_gi(3.0, (0.1, 0.0, -20.0)))
    g.step(_gi(4.9, (0.1, 0.0, -20.0)))
    assert g.phase == Phase.APPROACH
    sp = g.step(_gi(5.0, (0.1, 0.0, -20.0)))
    assert g.phase == Phase.DESCEND
    assert "over the surveyed pad position" in g.transitions[-1].reason
    sp = g.step(_gi(5.1, (0.1, 0.0, -19.0), (0.0, 0.0, 1.0)))
    assert sp.mode == "land" and sp.v_w[2] == 1.0 and sp.p_w[:2] == (0.0, 0.0)


def test_touchdown_then_disarm_when_the_descent_stalls():
    g = GpsLandingGuidance(CFG, (0.0, 0.0, 0.0), 0.0, (0.0, 0.0, -20.0))
    g.phase = Phase.DESCEND
    g.step(_gi(10.0, (0, 0, -0.1), (0, 0, 1.0), 1.0))  # still descending
    g.step(_gi(10.1, (0, 0, -0.1), (0, 0, 0.05), 0.6))  # stalled against the ground, collective unloading
    g.step(_gi(10.6, (0, 0, -0.1), (0, 0, 0.05), 0.6))
    assert g.phase == Phase.DESCEND
    sp = g.step(_gi(11.1, (0, 0, -0.1), (0, 0, 0.05), 0.6))
    assert g.phase == Phase.TOUCHDOWN and sp.mode == "disarm"
    g.step(_gi(11.2))
    assert g.done and [tr.dst for tr in g.transitions][-2:] == [Phase.TOUCHDOWN, Phase.DISARMED]


def test_land_detector_needs_both_conditions_continuously():
    d = LandDetector(1.0, 1.0)
    assert not d.update(_gi(0.0, v=(0, 0, 0.1), thrust=0.5))
    assert not d.update(_gi(0.6, v=(0, 0, 0.1), thrust=0.95))  # thrust back up: reset
    assert not d.update(_gi(0.7, v=(0, 0, 0.1), thrust=0.5))
    assert not d.update(_gi(1.5, v=(0, 0, 0.1), thrust=0.5))
    assert d.update(_gi(1.7, v=(0, 0, 0.1), thrust=0.5))


def test_hold_keeps_its_setpoint():
    g = HoldGuidance((1.0, 2.0, -10.0), 0.3)
    sp = g.step(_gi(5.0))
    assert sp.mode == "position" and sp.p_w == (1.0, 2.0, -10.0) and sp.yaw == 0.3
    assert not g.done and not g.aborted
