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
