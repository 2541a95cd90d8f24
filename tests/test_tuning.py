import control
import numpy as np
import pytest

from landsim.controller.tuning import design_gains


@pytest.mark.parametrize("airframe", ["quad_x", "hexa_x"])
def test_every_loop_meets_the_margin_targets(airframe):
    d = design_gains(airframe)
    assert len(d.loops) == 8
    for lp in d.loops:
        assert lp.gain_margin_db >= 6.0, lp
        assert lp.phase_margin_deg >= 45.0, lp


def test_rate_gain_puts_the_crossover_where_designed():
    # Cross-check the design by rebuilding the rate loop independently: |C P(jω_c)| = 1 at ω_c.
    d = design_gains("quad_x", 200.0)
    from landsim.airframes.airframe import load_airframe

    af = load_airframe("quad_x")
    rate = d.loops[0]
    num, den = control.pade(1.5 / 200.0, 2)
    P = control.tf(num, den) * control.tf([1], [af.motor_tau, 1]) * control.tf([1], [1, 0])
    # PID with the derivative low-passed at ω_f: C = kp + ki/s + kd s / (1 + s/ω_f)
    wf = d.gains.rate_d_filter
    C = control.tf([rate.kp, rate.ki], [1, 0]) + control.tf([rate.kd, 0], [1 / wf, 1])
    assert abs(control.evalfr(C * P, 1j * rate.crossover)) == pytest.approx(1.0, rel=1e-9)
    gm, pm, _, wcp = control.margin(C * P)
    assert pm == pytest.approx(rate.phase_margin_deg, rel=1e-6)
    assert wcp == pytest.approx(rate.crossover, rel=1e-3)


def test_gains_are_positive_and_cascade_slows_outward():
    d = design_gains("quad_x")
    g = d.gains
    assert all(v > 0 for v in (g.pos_xy, g.vel_xy, g.att_rp, g.rate_rp))
    wc = [lp.crossover for lp in d.loops if "roll/pitch" in lp.name or "horizontal" in lp.name]
    assert wc == sorted(wc, reverse=True)
    assert np.isfinite([lp.settling_time_s for lp in d.loops]).all()
