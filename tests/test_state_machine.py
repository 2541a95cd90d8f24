"""Guidance transitions with scripted inputs (no simulator)."""
import dataclasses
import math

import numpy as np
import pytest

from landsim.guidance.config import GuidanceConfig
from landsim.guidance.state_machine import (
    BORDER_HYSTERESIS,
    GpsLandingGuidance,
    GuidanceInput,
    HoldGuidance,
    LandDetector,
    Phase,
    VisionGuidanceInput,
    VisionLandingGuidance,
)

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


# ---------------------------------------------------------------------------------------------------------------
# Vision-guided landing: every transition of VisionLandingGuidance with scripted onboard inputs.

PAD = (0.0, 0.0, 0.0)
# Round numbers so the expected setpoints can be written down; the ArUco Tables 1–2 values are the defaults.
VCFG = GuidanceConfig(mode="vision-landing", cruise_height_m=20.0, cruise_speed_mps=4.0, arrive_radius_m=0.5,
                      descent_rate_mps=1.0, land_detect_s=1.0, search_hold_s=2.0, search_climb_m=1.5, max_retries=2,
                      identify_timeout_s=10.0, lost_timeout_s=3.0, final_height_m=4.5, final_timeout_s=15.0,
                      abort_climb_m=5.0)


def _vi(t, p=(0.0, 0.0, -20.0), v=(0.0, 0.0, 0.0), thrust=1.0, p_l="pad", cand=None, tgt=None, ident=False,
        valid=True):
    """A scripted guidance input; p_l defaults to the pad-relative position equal to p_w (pad at the origin, yaw 0)."""
    return VisionGuidanceInput(t, p, v, thrust, p if p_l == "pad" else p_l, cand, tgt, ident, valid)


def _vision(p0=(0.0, 0.0, -20.0), cfg=VCFG):
    return VisionLandingGuidance(cfg, PAD, 0.0, p0)


def _aligned(t=0.0, p=(0.0, 0.0, -20.0), cfg=VCFG):
    """A machine in ALIGN over the pad (identified during the approach)."""
    g = _vision(p, cfg)
    g.step(_vi(t, p, tgt=t, ident=True, valid=False))
    assert g.phase == Phase.ALIGN
    return g


def _last(g):
    return g.transitions[-1]


def test_vision_approach_flies_the_carrot_at_cruise_height_toward_the_surveyed_pad():
    g = _vision((-20.0, 0.0, -20.0))
    g.step(_vi(0.0, (-20.0, 0.0, -20.0), p_l=None))
    sp = g.step(_vi(1.0, (-20.0, 0.0, -20.0), p_l=None))
    assert g.phase == Phase.APPROACH
    assert sp.mode == "position" and sp.p_w == (-16.0, 0.0, -20.0)  # 4 m/s × 1 s along the path, at cruise height
    assert sp.v_w == (4.0, 0.0, 0.0)


def test_approach_to_identify_on_a_candidate_then_align_on_identification():
    g = _vision((-20.0, 0.0, -20.0))
    g.step(_vi(0.0, (-20.0, 0.0, -20.0), p_l=None))
    sp = g.step(_vi(1.0, (-16.0, 0.0, -20.0), p_l=None, cand=1.0))
    assert g.phase == Phase.IDENTIFY
    tr = _last(g)
    assert (tr.src, tr.dst, tr.t) == (Phase.APPROACH, Phase.IDENTIFY, 1.0) and "candidate detected" in tr.reason
    assert sp.mode == "position" and sp.p_w == (-16.0, 0.0, -20.0)  # holds where it saw the candidate
    # While identifying it creeps on toward the surveyed pad at v1 = 15 % of the 10 m/s full stick, same height.
    sp = g.step(_vi(2.0, (-16.0, 0.0, -20.0), p_l=None, cand=2.0))
    assert g.phase == Phase.IDENTIFY
    assert sp.p_w == (0.0, 0.0, -20.0) and sp.max_speed_xy == pytest.approx(1.5)
    g.step(_vi(3.0, (-15.0, 0.0, -20.0), p_l=None, cand=3.0, tgt=3.0, ident=True))
    tr = _last(g)
    assert g.phase == Phase.ALIGN and tr.src == Phase.IDENTIFY and "blink codes match" in tr.reason


def test_identify_back_to_approach_when_the_candidate_is_rejected_as_a_decoy():
    # A decoy's track is rejected by its blink codes: the loop stops reporting it as a candidate (candidate_seen_t
    # freezes at its last unrejected sighting) and it never becomes identified.
    g = _vision((-20.0, 0.0, -20.0))
    g.step(_vi(0.0, (-20.0, 0.0, -20.0), p_l=None, cand=0.0))
    assert g.phase == Phase.IDENTIFY
    for t in (1.0, 2.0, 2.9):  # within lost_timeout_s = 3 s of the last sighting: still identifying
        g.step(_vi(t, (-19.0, 0.0, -20.0), p_l=None, cand=0.0))
        assert g.phase == Phase.IDENTIFY
    g.step(_vi(3.1, (-18.0, 0.0, -20.0), p_l=None, cand=0.0))
    tr = _last(g)
    assert g.phase == Phase.APPROACH and tr.src == Phase.IDENTIFY
    assert "decoy" in tr.reason and "resuming the approach" in tr.reason
    # The approach resumes from where the vehicle is, not from the old carrot, and the stale candidate is ignored.
    sp = g.step(_vi(4.1, (-18.0, 0.0, -20.0), p_l=None, cand=0.0))
    assert g.phase == Phase.APPROACH and sp.p_w == (pytest.approx(-14.0), 0.0, -20.0)


def test_identify_times_out_into_search():
    g = _vision((-20.0, 0.0, -20.0))
    g.step(_vi(0.0, (-20.0, 0.0, -20.0), p_l=None, cand=0.0))
    for t in np.arange(1.0, 10.0, 1.0):  # the candidate stays in view but its codes never match
        g.step(_vi(float(t), (-19.0, 0.0, -20.0), p_l=None, cand=float(t)))
    assert g.phase == Phase.IDENTIFY
    sp = g.step(_vi(10.0, (-19.0, 0.0, -20.0), p_l=None, cand=10.0))
    assert g.phase == Phase.SEARCH and "not identified within 10 s" in _last(g).reason
    assert g.retries == 1 and sp.p_w == (-19.0, 0.0, -21.5)  # a bounded retry: climb search_climb_m where it is


def test_approach_to_search_over_the_surveyed_position_with_nothing_in_view():
    g = _vision((-3.0, 0.0, -20.0))
    g.step(_vi(0.0, (-3.0, 0.0, -20.0), p_l=None))
    g.step(_vi(0.5, (-0.6, 0.0, -20.0), p_l=None))  # 0.6 m out: outside arrive_radius_m = 0.5
    assert g.phase == Phase.APPROACH
    sp = g.step(_vi(1.0, (-0.4, 0.0, -20.0), p_l=None))
    tr = _last(g)
    assert g.phase == Phase.SEARCH and tr.src == Phase.APPROACH and "no pad in view" in tr.reason


def test_search_climbs_each_retry_then_aborts_when_the_retries_run_out():
    g = _vision((0.0, 0.0, -20.0))
    z = -20.0
    sp = g.step(_vi(0.0, (0.0, 0.0, z), p_l=None))
    assert g.phase == Phase.SEARCH
    t = 0.0
    for k in (1, 2):  # max_retries = 2
        sp = g.step(_vi(t + 1.0, (0.0, 0.0, z), p_l=None))  # hold within search_hold_s = 2 s
        assert g.phase == Phase.SEARCH and sp.p_w[2] == pytest.approx(z) and g.retries == k - 1
        t += 2.0
        sp = g.step(_vi(t, (0.0, 0.0, z), p_l=None))
        z -= 1.5  # search_climb_m per retry (NED: up is −z)
        tr = _last(g)
        assert g.retries == k and (tr.src, tr.dst) == (Phase.SEARCH, Phase.SEARCH)
        assert f"retry {k}/2" in tr.reason and "climbing 1.5 m" in tr.reason
        assert sp.mode == "position" and sp.p_w == (0.0, 0.0, pytest.approx(z))
    t += 2.0
    sp = g.step(_vi(t, (0.0, 0.0, z), p_l=None))  # the vehicle reached the last retry's height
    tr = _last(g)
    assert g.phase == Phase.ABORT and g.aborted and g.retries == 2
    assert "no pad found after 2 retries" in tr.reason and "climbing to hold" in tr.reason
    assert sp.mode == "position" and sp.p_w[2] == pytest.approx(z - 5.0)  # abort_climb_m above where it was
    sp = g.step(_vi(t + 10.0, (0.0, 0.0, z - 5.0), p_l=None))
    assert g.phase == Phase.ABORT and sp.mode == "position" and sp.p_w[2] == pytest.approx(z - 5.0)


def test_search_ends_on_a_candidate_or_an_identified_target():
    g = _vision((0.0, 0.0, -20.0))
    g.step(_vi(0.0, p_l=None))
    g.step(_vi(1.0, p_l=None, cand=1.0))
    assert g.phase == Phase.IDENTIFY and _last(g).src == Phase.SEARCH and "candidate" in _last(g).reason
    g = _vision((0.0, 0.0, -20.0))
    g.step(_vi(0.0, p_l=None))
    g.step(_vi(1.0, tgt=1.0, ident=True))
    assert g.phase == Phase.ALIGN and _last(g).src == Phase.SEARCH and "identified" in _last(g).reason


def _border_half(h, cfg=VCFG):
    """the ArUco paper: the virtual border's side a = 2·tan(α)·h, α = 20° above z2 = 13 m and 10° below; half of it (m)."""
    alpha = math.radians(20.0 if h > cfg.z2_m else 10.0)
    return 0.5 * 2.0 * math.tan(alpha) * h


@pytest.mark.parametrize("h", [20.0, 10.0])
@pytest.mark.parametrize("axis", [0, 1])
def test_align_descends_only_inside_the_virtual_border_and_while_valid(h, axis):
    half = _border_half(h)  # 7.28 m at 20 m, 1.76 m at 10 m
    out = [0.0, 0.0, -h]
    out[axis] = 1.03 * half
    g = _aligned(0.0, tuple(out))
    sp = g.step(_vi(0.1, tuple(out), tgt=0.1, valid=True, ident=True))
    assert g.phase == Phase.ALIGN  # valid but outside the border: move horizontally, hold height
    assert sp.mode == "position" and sp.p_w == (0.0, 0.0, -h)
    inside = [0.0, 0.0, -h]
    inside[axis] = -0.97 * half
    sp = g.step(_vi(0.2, tuple(inside), tgt=0.2, valid=False, ident=True))
    assert g.phase == Phase.ALIGN  # inside but the validity flag is down
    sp = g.step(_vi(0.3, tuple(inside), tgt=0.3, valid=True, ident=True))
    tr = _last(g)
    assert g.phase == Phase.DESCEND and tr.src == Phase.ALIGN
    assert "inside the virtual border" in tr.reason and "validity flag holds" in tr.reason
    assert sp.mode == "land" and sp.v_w[2] == pytest.approx(g.descent_speed(h))


def test_descend_back_to_align_outside_the_border_or_when_the_flag_drops():
    # Leaving a descent has hysteresis: the border's half-angle widened by BORDER_HYSTERESIS (10° → 13° below z2).
    exit_half = 10.0 * math.tan(BORDER_HYSTERESIS * math.radians(10.0))  # 2.31 m at h = 10 m
    g = _aligned(0.0, (0.0, 0.0, -10.0))
    g.step(_vi(0.1, (0.5, 0.0, -10.0), tgt=0.1, ident=True))
    assert g.phase == Phase.DESCEND
    g.step(_vi(0.15, (1.03 * _border_half(10.0), 0.0, -10.0), tgt=0.15, ident=True))  # past the entry border only
    assert g.phase == Phase.DESCEND
    g.step(_vi(0.18, (0.0, 0.97 * exit_half, -10.0), tgt=0.18, ident=True))
    assert g.phase == Phase.DESCEND
    sp = g.step(_vi(0.2, (0.0, 1.03 * exit_half, -10.0), tgt=0.2, ident=True))  # drifted out
    tr = _last(g)
    assert g.phase == Phase.ALIGN and tr.src == Phase.DESCEND and "outside the virtual border" in tr.reason
    assert sp.mode == "position" and sp.p_w == (0.0, 0.0, -10.0)  # holds the height it had, steering to the pad
    g.step(_vi(0.3, (0.5, 0.0, -9.8), tgt=0.3, ident=True))
    assert g.phase == Phase.DESCEND
    sp = g.step(_vi(0.4, (0.5, 0.0, -9.7), tgt=0.4, ident=True, valid=False))  # e.g. the covariance flag dropped
    tr = _last(g)
    assert g.phase == Phase.ALIGN and "validity flag dropped" in tr.reason
    assert sp.mode == "position" and sp.p_w[2] == -9.7


@pytest.mark.parametrize("start", [Phase.ALIGN, Phase.DESCEND])
def test_target_lost_in_align_or_descend_climbs_into_search(start):
    valid = start == Phase.DESCEND  # an invalid flag keeps the machine in ALIGN
    g = _aligned(0.0, (0.0, 0.0, -10.0))
    g.step(_vi(0.1, (0.2, 0.0, -10.0), tgt=0.1, ident=True, valid=valid))
    assert g.phase == start
    g.step(_vi(3.0, (0.2, 0.0, -9.0), tgt=0.1, ident=True, valid=valid))  # 2.9 s unseen < lost_timeout_s = 3 s
    assert g.phase == start
    sp = g.step(_vi(3.2, (0.2, 0.0, -9.0), tgt=0.1, ident=True, valid=valid))
    tr = _last(g)
    assert g.phase == Phase.SEARCH and tr.src == start and "target unseen for 3.0 s" in tr.reason
    assert sp.mode == "position" and sp.p_w == (0.2, 0.0, pytest.approx(-10.5))  # search_climb_m = 1.5 above


def test_descend_to_final_below_final_height_then_touchdown_and_disarm():
    g = _aligned(0.0, (0.0, 0.0, -6.0))
    g.step(_vi(0.1, (0.0, 0.0, -6.0), tgt=0.1, ident=True))
    assert g.phase == Phase.DESCEND
    g.step(_vi(1.0, (0.0, 0.0, -4.6), tgt=1.0, ident=True))
    assert g.phase == Phase.DESCEND
    sp = g.step(_vi(1.1, (0.0, 0.0, -4.4), tgt=1.1, ident=True))
    tr = _last(g)
    assert g.phase == Phase.FINAL and tr.src == Phase.DESCEND and "below 4.5 m" in tr.reason
    v3 = VCFG.v3_pct / 100.0 * VCFG.full_stick_mps  # v3 of the full-stick speed
    assert sp.mode == "land" and sp.v_w[2] == pytest.approx(v3)
    # The pad leaves the view: FINAL goes on with the filter's prediction and does not fall back to SEARCH.
    sp = g.step(_vi(6.0, (0.0, 0.0, -0.5), (0.0, 0.0, v3), tgt=1.1, ident=True, valid=False))
    assert g.phase == Phase.FINAL and sp.mode == "land"
    # Contact: the descent stalls and the collective unloads, for land_detect_s = 1 s.
    g.step(_vi(6.1, (0.0, 0.0, -0.1), (0.0, 0.0, 0.05), 0.6, tgt=1.1, ident=True))
    g.step(_vi(6.6, (0.0, 0.0, -0.1), (0.0, 0.0, 0.05), 0.6, tgt=1.1, ident=True))
    assert g.phase == Phase.FINAL
    sp = g.step(_vi(7.1, (0.0, 0.0, -0.1), (0.0, 0.0, 0.05), 0.6, tgt=1.1, ident=True))
    assert g.phase == Phase.TOUCHDOWN and sp.mode == "disarm" and "land detector" in _last(g).reason
    g.step(_vi(7.2, (0.0, 0.0, 0.0), thrust=0.0))
    assert g.done and not g.aborted
    assert [tr.dst for tr in g.transitions] == [Phase.APPROACH, Phase.ALIGN, Phase.DESCEND, Phase.FINAL,
                                                Phase.TOUCHDOWN, Phase.DISARMED]


def test_final_height_follows_the_pad_size_unless_set():
    # Unset, the final height is 1.125 h_fit: 4.5 m for the default pad's h_fit = 4 m, 9 m for a pad twice its size;
    # set, it is the height whatever the pad. Unset and without the pad's fit height there is none to take.
    derived = dataclasses.replace(VCFG, final_height_m=None)
    assert VisionLandingGuidance(derived, PAD, 0.0, (0.0, 0.0, -20.0), 4.0).final_height_m == pytest.approx(4.5)
    assert VisionLandingGuidance(derived, PAD, 0.0, (0.0, 0.0, -20.0), 8.0).final_height_m == pytest.approx(9.0)
    assert VisionLandingGuidance(VCFG, PAD, 0.0, (0.0, 0.0, -20.0), 8.0).final_height_m == 4.5
    assert GuidanceConfig().final_height_m is None
    with pytest.raises(ValueError, match="fit height"):
        VisionLandingGuidance(derived, PAD, 0.0, (0.0, 0.0, -20.0))


def test_descent_time_integrates_the_schedule():
    g = _vision()
    for h0 in (3.0, 6.0, 9.0, 13.5, 40.0):  # under v3, at the knee, on the 2 %/m slope, above the 60 % cap
        hs = np.linspace(0.0, h0, 200_001)
        mid = 0.5 * (hs[1:] + hs[:-1])
        t = float(np.sum(np.diff(hs) / np.array([g.descent_speed(h) for h in mid])))
        assert g.descent_time(h0) == pytest.approx(t, rel=1e-4)
    assert g.descent_time(4.5) == pytest.approx(4.5 / 0.8)  # v3 = 10 % of 8 m/s


def test_a_large_pad_final_phase_starts_higher_descends_on_the_schedule_and_gets_the_time_it_needs():
    cfg = dataclasses.replace(VCFG, final_height_m=None)
    g = VisionLandingGuidance(cfg, PAD, 0.0, (0.0, 0.0, -10.0), 8.0)  # the 12 m pad: final below 9 m
    g.step(_vi(0.0, (0.0, 0.0, -10.0), tgt=0.0, ident=True, valid=False))
    g.step(_vi(0.1, (0.0, 0.0, -10.0), tgt=0.1, ident=True))
    assert g.phase == Phase.DESCEND
    sp = g.step(_vi(0.2, (0.0, 0.0, -8.9), tgt=0.2, ident=True))
    assert g.phase == Phase.FINAL and "below 9.0 m" in _last(g).reason
    # Above slow_below_m (6 m) the schedule's 2 %/m · h, not v3; below it v3 as on the default pad.
    assert sp.mode == "land" and sp.v_w[2] == pytest.approx(0.02 * 8.9 * 8.0)
    sp = g.step(_vi(1.0, (0.0, 0.0, -7.0), (0.0, 0.0, 1.1), valid=False))
    assert g.phase == Phase.FINAL and sp.v_w[2] == pytest.approx(0.02 * 7.0 * 8.0)
    sp = g.step(_vi(2.0, (0.0, 0.0, -5.0), (0.0, 0.0, 0.8), valid=False))
    assert sp.v_w[2] == pytest.approx(0.8)
    # Twice the 10 s the schedule needs from 9 m, more than final_timeout_s = 15 s; the default pad keeps 15 s.
    assert g.final_timeout_s == pytest.approx(2.0 * g.descent_time(9.0)) and g.final_timeout_s > 20.0
    assert _vision().final_timeout_s == 15.0
    g.step(_vi(19.0, (0.0, 0.0, -2.0), (0.0, 0.0, 0.8)))
    assert g.phase == Phase.FINAL  # 18.8 s in the final phase: > 15 s, still within its time
    g.step(_vi(0.2 + g.final_timeout_s + 0.1, (0.0, 0.0, -2.0), (0.0, 0.0, 0.8)))
    assert g.phase == Phase.ABORT and f"no touchdown within {g.final_timeout_s:.0f} s" in _last(g).reason


def _final(cfg):
    g = _aligned(0.0, (0.0, 0.0, -5.0), cfg)
    g.step(_vi(0.1, (0.0, 0.0, -5.0), tgt=0.1, ident=True))
    g.step(_vi(0.2, (0.0, 0.0, -4.0), tgt=0.2, ident=True))
    assert g.phase == Phase.FINAL
    return g


def test_final_timeout_aborts_to_hold():
    g = _final(VCFG)
    for t in (5.0, 10.0, 15.2):  # still flying (descending at 1.2 m/s, full collective): no contact
        sp = g.step(_vi(t, (0.0, 0.0, -2.0), (0.0, 0.0, 1.2), 1.0))
        assert g.phase == Phase.FINAL and sp.mode == "land"
    sp = g.step(_vi(15.3, (0.0, 0.0, -2.0), (0.0, 0.0, 1.2), 1.0))  # 15.1 s > final_timeout_s = 15 s
    tr = _last(g)
    assert g.phase == Phase.ABORT and tr.src == Phase.FINAL
    assert "no touchdown within 15 s" in tr.reason and "climbing to hold" in tr.reason
    assert sp.mode == "position" and sp.p_w == (0.0, 0.0, -7.0)  # abort_climb_m = 5 m above


def test_abort_gps_land_lands_on_the_surveyed_position_and_disarms():
    cfg = dataclasses.replace(VCFG, abort_action="gps-land")
    g = _final(cfg)
    sp = g.step(_vi(15.3, (0.3, 0.0, -2.0), (0.0, 0.0, 1.2), 1.0))
    assert g.phase == Phase.ABORT and "landing on GPS" in _last(g).reason
    # GPS landing: hold the surveyed pad position, descend at descent_rate_mps, no vision speed cap.
    assert sp.mode == "land" and sp.p_w == PAD and sp.v_w[2] == 1.0 and sp.max_speed_xy is None
    sp = g.step(_vi(16.0, (0.3, 0.0, -1.0), (0.0, 0.0, 1.0), 1.0))
    assert g.phase == Phase.ABORT and sp.mode == "land" and sp.v_w[2] == 1.0
    for t in (17.0, 17.5):
        g.step(_vi(t, (0.3, 0.0, 0.0), (0.0, 0.0, 0.05), 0.6))
    g.step(_vi(18.0, (0.3, 0.0, 0.0), (0.0, 0.0, 0.05), 0.6))
    assert g.phase == Phase.TOUCHDOWN
    g.step(_vi(18.1, (0.3, 0.0, 0.0), thrust=0.0))
    assert g.done and g.aborted


@pytest.mark.parametrize("v3_pct", [10.0, 20.0])
def test_descent_speed_follows_aruco_algorithm_2(v3_pct):
    # ArUco Algorithm 2 (the ArUco paper): min(60 %, 2 %/m · h) of full stick above 6 m, else v3.
    cfg = dataclasses.replace(VCFG, v3_pct=v3_pct)
    g = _vision(cfg=cfg)
    for h, pct in ((40.0, 60.0), (30.0, 60.0), (25.0, 50.0), (10.0, 20.0), (6.5, 13.0), (6.0, v3_pct), (1.0, v3_pct)):
        assert g.descent_speed(h) == pytest.approx(pct / 100.0 * cfg.full_stick_mps, abs=1e-12), h


def test_horizontal_speed_is_v1_beyond_1_m_and_v2_within():
    # ArUco Algorithm 2: v1 = 15 %, v2 = 5 % of the 10 m/s horizontal full stick.
    g = _vision()
    assert g.horizontal_speed(_vi(0.0, (0.8, 0.7, -5.0))) == pytest.approx(1.5)  # 1.06 m away
    assert g.horizontal_speed(_vi(0.0, (0.7, 0.7, -5.0))) == pytest.approx(0.5)  # 0.99 m away
    assert g.horizontal_speed(_vi(0.0, p_l=None)) == pytest.approx(1.5)  # no pad-relative fix yet: v1
    # The cap reaches the controller in ALIGN and DESCEND.
    g = _aligned(0.0, (3.0, 0.0, -20.0))
    sp = g.step(_vi(0.1, (3.0, 0.0, -20.0), tgt=0.1, ident=True))
    assert g.phase == Phase.DESCEND and sp.max_speed_xy == pytest.approx(1.5)
    sp = g.step(_vi(0.2, (0.3, 0.0, -19.0), tgt=0.2, ident=True))
    assert sp.max_speed_xy == pytest.approx(0.5)


def test_every_vision_transition_is_logged_with_time_and_reason():
    g = _vision((-3.0, 0.0, -20.0))
    g.step(_vi(0.0, (-3.0, 0.0, -20.0), p_l=None, cand=0.0))
    g.step(_vi(0.5, (-3.0, 0.0, -20.0), cand=0.5, tgt=0.5, ident=True))
    g.step(_vi(0.6, (-0.5, 0.0, -20.0), tgt=0.6, ident=True))
    for a, b in zip(g.transitions, g.transitions[1:]):
        assert b.src == a.dst and b.t >= a.t and len(b.reason) > 10
    assert [tr.dst for tr in g.transitions] == [Phase.APPROACH, Phase.IDENTIFY, Phase.ALIGN, Phase.DESCEND]


def test_a_candidate_that_never_identifies_still_ends_in_abort_after_the_bounded_retries():
    # A candidate always in view whose codes never match nor mismatch (e.g. an active marker hidden). Each identify
    # timeout (10 s) counts as a search retry with its climb; after max_retries = 2 the machine aborts: within
    # (max_retries + 1) × identify_timeout_s = 30 s (plus one guidance step per re-entry), far less than 200 s.
    g = _vision((0.0, 0.0, -20.0))
    for k in range(2000):
        t = 0.1 * k
        g.step(_vi(t, (0.0, 0.0, -20.0), p_l=None, cand=t))
        if g.aborted:
            break
    assert g.aborted and g.retries == 2 and t <= 30.5
    timeouts = [tr for tr in g.transitions if "not identified within 10 s" in tr.reason]
    assert len(timeouts) == 3 and "retry 1/2" in timeouts[0].reason and "after 2 retries" in timeouts[2].reason


def test_a_decoy_seen_over_and_over_draws_on_the_one_retry_budget():
    # A candidate that appears, is rejected as a decoy (it vanishes from the candidates), and reappears: the loop
    # approach → identify → approach used to cycle until the timeout. Each rejection now draws one retry, so with
    # max_retries = 2 the third rejection aborts, with the reason in the abort transition.
    g = _vision((-30.0, 0.0, -20.0))
    t, k = 0.0, 0
    while not g.aborted and t < 200.0:
        seen = (k // 40) % 2 == 0  # 4 s in view, 4 s rejected
        g.step(_vi(t, (-30.0, 0.0, -20.0), p_l=None, cand=t if seen else None))
        k, t = k + 1, t + 0.1
    assert g.aborted and g.retries == 2 and t < 30.0
    rejections = [tr for tr in g.transitions if "rejected as a decoy" in tr.reason]
    assert len(rejections) == 3 and "retry 1/2" in rejections[0].reason and "after 2 retries" in rejections[2].reason


def test_a_target_lost_again_and_again_ends_in_a_bounded_abort():
    g = _aligned()
    t = 0.0
    while not g.aborted and t < 200.0:
        t += 0.1
        seen = (int(t * 10) // 50) % 2 == 1  # in view 5 s, lost 5 s
        g.step(_vi(t, tgt=t if seen else None, ident=True, valid=False))
    # The loss drew the first retry; the searches after it drew the rest: the abort comes within seconds.
    assert g.aborted and g.retries == 2 and t < 60.0
    assert any("target unseen for 3.0 s: retry 1/2" in tr.reason for tr in g.transitions)


def test_a_cruise_above_the_validity_height_comes_down_to_where_the_flag_can_hold():
    # Cruise at 50 m with h_th = 35 m: aligned over the pad, the hold height is capped 1 m under h_th; a retry's
    # climb never goes above it either.
    cfg = dataclasses.replace(VCFG, cruise_height_m=50.0, h_th_m=35.0)
    g = _aligned(p=(0.0, 0.0, -50.0), cfg=cfg)
    sp = g.step(_vi(0.5, (0.0, 0.0, -50.0), tgt=0.5, ident=True, valid=False))
    assert g.phase == Phase.ALIGN and sp.p_w[2] == pytest.approx(-34.0)


def test_a_wind_the_airframe_cannot_hold_aborts_to_a_hold_never_a_gps_landing():
    # The controller reports its wind-holding authority spent; after wind_abort_s (5 s) the landing aborts and holds,
    # even where abort_action would land on GPS (that could put the vehicle down off the pad).
    cfg = dataclasses.replace(VCFG, abort_action="gps-land", wind_abort_s=5.0)
    g = _aligned(cfg=cfg)
    t = 0.0
    while t < 4.9:
        t += 0.1
        g.step(dataclasses.replace(_vi(t, tgt=t, ident=True, valid=False), wind_saturated=True))
    assert not g.aborted
    g.step(dataclasses.replace(_vi(5.1, tgt=5.1, ident=True, valid=False), wind_saturated=True))
    assert g.aborted and "more than the airframe can hold" in _last(g).reason and "climbing to hold" in _last(g).reason
    sp = g.step(_vi(5.2, tgt=5.2, ident=True))
    assert sp.mode == "position"  # holding, not landing
