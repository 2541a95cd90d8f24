import numpy as np
import pytest

from landsim.airframes.airframe import load_airframe
from landsim.guidance.state_machine import HoldGuidance, Phase
from landsim.scenarios.loader import load_scenario
from landsim.sim.scoring import Scorer, Touchdown


class _Trace:
    n = 0


@pytest.mark.parametrize(
    "p,speed,tilt,outcome,pad",
    [
        ((0.3, -0.4, 0.0), 0.8, 2.0, "landed", "pad"),
        ((2.9, 2.9, 0.0), 0.8, 2.0, "landed", "pad"),  # inside the 6 m square
        ((3.2, 0.0, 0.0), 0.8, 2.0, "landed_off_pad", None),
        ((0.0, 0.0, 0.0), 3.5, 2.0, "crashed", "pad"),  # faster than the airframe's 3 m/s limit
        ((0.0, 0.0, 0.0), 0.5, 60.0, "crashed", "pad"),  # tipped over
    ],
)
def test_outcome_from_touchdown(p, speed, tilt, outcome, pad):
    sc = load_scenario("gps-landing")
    s = Scorer(sc, load_airframe("quad_x"))
    s.touchdown = Touchdown(10.0, np.array(p), speed, tilt)
    out = s.summary(HoldGuidance((0, 0, -1), 0.0), 12.0, 0.1, _Trace())
    assert out.outcome == outcome and out.landed_pad == pad
    assert out.touchdown_error_m == pytest.approx(np.hypot(p[0], p[1]))
    assert out.realtime_factor == pytest.approx(120.0)


def test_no_touchdown_is_timeout_or_aborted():
    sc = load_scenario("gps-landing")
    s = Scorer(sc, load_airframe("quad_x"))
    g = HoldGuidance((0, 0, -1), 0.0)
    assert s.summary(g, 90.0, 1.0, _Trace()).outcome == "timeout"
    g._go(5.0, Phase.ABORT, "test")
    assert s.summary(g, 90.0, 1.0, _Trace()).outcome == "aborted"


def test_a_trial_that_starts_on_the_ground_is_scored_on_its_landing_not_at_t_0(tmp_path):
    # The default start (0, 0, 0) is on the ground: resting there is no touchdown. The kinematic vehicle climbs to
    # 3 m, moves 0.5 m north and comes down at t = 6 s: that is the landing.
    from landsim.sim.loop import run_trial

    p = tmp_path / "ground.toml"
    p.write_text('[scenario]\nname = "ground-start"\nduration_s = 8.0\nvehicle = "kinematic"\n'
                 '[[pads]]\nname = "pad"\ntarget = true\n[guidance]\nmode = "hold"\n[kinematic]\nwaypoints = ['
                 '{t_s = 0.0, position_m = [0.0, 0.0, 0.0]}, {t_s = 2.0, position_m = [0.0, 0.0, -3.0]}, '
                 '{t_s = 4.0, position_m = [0.5, 0.0, -3.0]}, {t_s = 6.0, position_m = [0.5, 0.0, 0.0]}]\n')
    sc = load_scenario(str(p))
    assert sc.start.position_m == (0.0, 0.0, 0.0)  # the default start
    s = run_trial(sc).summary
    assert s.outcome == "landed"
    assert s.landing_time_s == pytest.approx(6.0, abs=0.05)  # was 0.0, scored before it flew
    assert s.touchdown_position_m[0] == pytest.approx(0.5, abs=1e-6)


def test_a_start_in_the_air_has_flown_and_one_on_the_ground_has_not():
    sc = load_scenario("gps-landing")
    assert Scorer(sc, load_airframe("quad_x")).airborne
    import dataclasses

    ground = dataclasses.replace(sc, start=dataclasses.replace(sc.start, position_m=(-15.0, 0.0, 0.0)))
    assert not Scorer(ground, load_airframe("quad_x")).airborne
