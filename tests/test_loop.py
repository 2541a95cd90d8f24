"""Whole closed-loop trials: GPS landing and determinism."""
import math

import numpy as np
import pytest

from landsim.scenarios.loader import load_scenario
from landsim.sensors.navigation import GpsConfig
from landsim.sim.loop import Trial, component_rng, run_trial


@pytest.fixture(scope="module")
def gps_landings():
    """Four seeds of the built-in GPS landing."""
    return [run_trial(load_scenario("gps-landing", seed=s)) for s in (11, 12, 13, 14)]


def test_gps_landing_lands_with_an_error_bounded_by_the_gps_model(gps_landings):
    cfg = GpsConfig()
    # The touchdown error is the GPS error at the end plus a small control error; per axis the GPS error has
    # σ = √(drift² + noise²), so the horizontal error stays below 4σ (probability of exceeding: e^(−8) per trial).
    sigma = math.hypot(cfg.drift_h, cfg.noise_h)
    for r in gps_landings:
        s = r.summary
        assert s.outcome == "landed", s
        assert s.touchdown_error_m < 4 * sigma
        assert s.touchdown_speed_mps < 1.5  # descending at 1 m/s, far below the 3 m/s crash limit
        assert [t["to"] for t in s.transitions][-3:] == ["descend", "touchdown", "disarmed"]
    errs = [r.summary.touchdown_error_m for r in gps_landings]
    assert max(errs) > 0.1  # GPS-only is not precise: the drift shows


def test_the_controller_flew_on_estimates_not_truth(gps_landings):
    # At touchdown the estimate and the truth differ by the GPS drift: the loop landed where it believed the pad was.
    r = gps_landings[0]
    tr = r.trace
    est_err = np.hypot(*(tr.p_est[-1, :2] - tr.p_true[-1, :2]))
    assert est_err > 0.05
    # ... and the estimated touchdown point is much closer to the pad than the true one can be expected to be.
    assert np.hypot(*tr.p_est[-1, :2]) < 0.5


def test_same_seed_same_summary_and_different_seed_different_summary():
    a = run_trial(load_scenario("gps-landing", seed=5)).summary.deterministic()
    b = run_trial(load_scenario("gps-landing", seed=5)).summary.deterministic()
    c = run_trial(load_scenario("gps-landing", seed=6)).summary.deterministic()
    assert a == b
    assert a != c and a["touchdown_position_m"] != c["touchdown_position_m"]


def test_component_generators_are_independent_of_each_other():
    a1 = component_rng(1, "imu").standard_normal(3)
    assert np.array_equal(a1, component_rng(1, "imu").standard_normal(3))
    assert not np.array_equal(a1, component_rng(1, "gps").standard_normal(3))
    assert not np.array_equal(a1, component_rng(2, "imu").standard_normal(3))


KINEMATIC = """
[scenario]
name = "kin"
vehicle = "kinematic"
duration_s = 4.0
[start]
position_m = [0.0, 0.0, -30.0]
[guidance]
mode = "hold"
[[kinematic.waypoints]]
t_s = 0.0
position_m = [0.0, 0.0, -30.0]
rpy_deg = [0.0, 2.0, 0.0]
[[kinematic.waypoints]]
t_s = 4.0
position_m = [20.0, 0.0, -30.0]
rpy_deg = [0.0, 2.0, 0.0]
"""


def test_kinematic_vehicle_flies_its_trajectory_behind_the_same_interface(make_scenario):
    r = Trial(make_scenario(KINEMATIC)).run()
    tr = r.trace
    np.testing.assert_allclose(tr.p_true[:, 0], 5.0 * tr.t, atol=1e-9)  # 20 m in 4 s, whatever the controller does
    np.testing.assert_allclose(tr.q_true[0], [math.cos(math.radians(1)), 0, math.sin(math.radians(1)), 0], atol=1e-12)
    assert r.summary.outcome == "timeout"


def test_a_non_finite_state_ends_the_trial_as_a_fault_naming_the_quantity_and_time():
    # The test hook: the JSBSim adapter's truth row goes NaN in its down position from t = 1.0 s (as a diverging
    # atmosphere model would make it). The trial stops at the next log row (25 Hz) with outcome "fault", never
    # "timeout", and no landing figure is scored.
    trial = Trial(load_scenario("hover", seed=1))
    real = trial.vehicle.truth_row

    def poisoned():
        row = real()
        if trial.vehicle.t >= 1.0:
            row[2] = math.nan
        return row

    trial.vehicle.truth_row = poisoned
    s = trial.run().summary
    assert s.outcome == "fault"
    assert s.fault.startswith("non-finite p_true[2] at t = 1.0")
    assert 1.0 <= s.sim_time_s <= 1.0 + 1 / 25 + 1e-9
    assert s.touchdown_error_m is None and s.timeout_reason is None


@pytest.mark.parametrize("name,fit", [("led-landing", 4.0), ("led-landing-big-pad", 8.0)])
def test_the_heights_that_depend_on_the_pad_follow_its_size(name, fit):
    # The loop wires one fit height (pad half-extent / tan of half the smaller FOV: 3 m / 0.75 and 6 m / 0.75) into
    # guidance; the vision stage and the filter derive theirs from the same pad and camera: 1.125 and 1.5 times it,
    # today's 4.5 m and 6 m on the default pad.
    trial = Trial(load_scenario(name))
    assert trial.fit_height_m == pytest.approx(fit)
    assert trial.guidance.final_height_m == pytest.approx(1.125 * fit)
    assert trial.vision.track_below_m == pytest.approx(1.5 * fit)
    assert trial.relnav.bearing_below_m == pytest.approx(1.5 * fit)


def test_a_timeout_says_why():
    s = run_trial(load_scenario("hover", seed=1)).summary
    assert s.outcome == "timeout" and "duration ran out in phase" in s.timeout_reason


def test_the_controller_flies_the_gains_of_the_scenarios_control_section():
    from landsim.controller.tuning import design_for

    sc = load_scenario("hover", seed=1, overrides={"control.rate_crossover_radps": 30.0, "control.gains.pos_xy": 0.6})
    k = Trial(sc).controller.k
    assert k == design_for(sc.control, "quad_x", sc.imu.rate_hz).gains
    assert k.pos_xy == 0.6 and k.rate_rp != Trial(load_scenario("hover", seed=1)).controller.k.rate_rp
