import control
import numpy as np
import pytest

from landsim.controller.tuning import design_gains, with_step_metrics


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
    # The step metrics cost more than the design and a trial needs none: computed only when asked for.
    assert np.isnan([lp.settling_time_s for lp in d.loops]).all()
    s = with_step_metrics(d)
    assert np.isfinite([lp.settling_time_s for lp in s.loops]).all() and s.gains == d.gains
    info = control.step_info(control.feedback(d.open_loops[0], 1))
    assert s.loops[0].rise_time_s == pytest.approx(info["RiseTime"], rel=1e-3)
    assert s.loops[0].overshoot_pct == pytest.approx(info["Overshoot"], rel=1e-3, abs=1e-6)


def _cfg(**kw):
    from landsim.controller.config import ControlConfig

    return ControlConfig(**kw)


def test_the_control_knobs_set_each_loops_crossover():
    from landsim.controller.tuning import design_for

    d = design_for(_cfg(rate_crossover_radps=30.0, att_ratio=3.0, vel_ratio=2.0, pos_ratio=4.0, vz_crossover_radps=2.0,
                        z_pos_ratio=2.0), "quad_x", 200.0)
    wc = {lp.name: lp.crossover for lp in d.loops}
    assert wc["roll/pitch rate"] == 30.0 and wc["roll/pitch attitude"] == pytest.approx(10.0)
    assert wc["horizontal velocity"] == pytest.approx(5.0) and wc["horizontal position"] == pytest.approx(1.25)
    assert wc["vertical velocity"] == 2.0 and wc["vertical position"] == pytest.approx(1.0)
    # Each crossover is where |L(jω)| = 1, checked on the loops python-control built.
    for lp, L in zip(d.loops, d.open_loops):
        assert abs(control.evalfr(L, 1j * lp.crossover)) == pytest.approx(1.0, rel=1e-9), lp.name
    # The default knobs are the design the controller has always flown.
    assert design_for(_cfg(), "quad_x", 200.0).gains == design_gains("quad_x", 200.0).gains


def test_a_crossover_that_misses_the_margin_targets_is_lowered_until_they_hold():
    from landsim.controller.tuning import CROSSOVER_STEP, design_for

    # 90 rad/s with a 1.5-sample delay at 200 Hz leaves too little phase for 45°.
    d = design_for(_cfg(rate_crossover_radps=90.0), "quad_x", 200.0)
    rate = d.loops[0]
    assert rate.crossover_asked == 90.0 and rate.crossover < 90.0
    assert rate.phase_margin_deg >= 45.0 and rate.gain_margin_db >= 6.0
    # One step higher misses a target: the design took the highest crossover on its grid that meets them.
    up = design_gains("quad_x", 200.0, w_rate=rate.crossover / CROSSOVER_STEP, pm_min_deg=0.0, gm_min_db=0.0).loops[0]
    assert up.phase_margin_deg < 45.0 or up.gain_margin_db < 6.0
    # The attitude loop follows the crossover achieved, not the one asked for.
    assert d.loops[2].crossover == pytest.approx(rate.crossover / 2.5)
    # Stricter targets lower a loop that met the defaults.
    strict = design_for(_cfg(phase_margin_min_deg=75.0), "quad_x", 200.0)
    assert strict.loops[0].crossover < 24.0 and strict.loops[0].phase_margin_deg >= 75.0


def test_explicit_gains_replace_the_design_and_are_analysed():
    from landsim.controller.config import GainOverrides
    from landsim.controller.tuning import design_for

    base = design_for(_cfg(), "quad_x", 200.0)
    d = design_for(_cfg(gains=GainOverrides(vel_xy=2.0, vel_xy_i=0.5)), "quad_x", 200.0)
    assert (d.gains.vel_xy, d.gains.vel_xy_i) == (2.0, 0.5)
    assert d.gains.rate_rp == base.gains.rate_rp and d.gains.att_rp == base.gains.att_rp  # the loops inside it stay
    vel = next(lp for lp in d.loops if lp.name == "horizontal velocity")
    assert vel.explicit and (vel.kp, vel.ki) == (2.0, 0.5)
    # Its margins are python-control's on L = (Kp + Ki/s) T_att/s, rebuilt here from the attitude loop.
    i_att = [lp.name for lp in d.loops].index("roll/pitch attitude")
    plant = d.closed_loops[i_att] * control.tf([1.0], [1.0, 0.0])
    gm, pm, _, wcp = control.margin(control.tf([2.0, 0.5], [1.0, 0.0]) * plant)
    assert vel.phase_margin_deg == pytest.approx(pm, rel=1e-6) and vel.crossover == pytest.approx(wcp, rel=1e-6)
    # The position loop outside it is designed on it: at the velocity loop's crossover over pos_ratio.
    pos = next(lp for lp in d.loops if lp.name == "horizontal position")
    assert not pos.explicit and pos.crossover == pytest.approx(wcp / 3.0, rel=1e-6)
