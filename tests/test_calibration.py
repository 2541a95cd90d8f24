"""Onboard beliefs apart from the truth: calibration errors drawn with their σ, none when off, the filters' noise
following the sensor sections unless overridden, and the trial wiring the believed camera and pad onboard while the
true ones stay with the sensors."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from conftest import SHORT_LED_LANDING, scenario_from_toml

from landsim.core.rotations import so3_log
from landsim.estimator.relative_nav import RelNavConfig
from landsim.faults.calibration import draw_beliefs, relnav_noise
from landsim.scenarios.loader import camera_model, load_pads
from landsim.sensors.navigation import Imu, ImuConfig
from landsim.sim.loop import Trial, component_rng

BASE = SHORT_LED_LANDING.format(compensate="true")
DECOY = '[[pads]]\nname = "decoy"\nfile = "led_decoy"\nposition_m = [10.0, 10.0]\n'


def _draws(sc, n: int):  # noqa: ANN001, ANN202
    cam = camera_model(sc)
    pads = [pp for pp, _ in load_pads(sc)]
    return cam, pads, [draw_beliefs(sc, cam, pads, component_rng(s, "calibration")) for s in range(n)]


def test_without_calibration_errors_the_beliefs_are_the_nominal_values():
    sc = scenario_from_toml(BASE + DECOY)
    cam, pads, ((b, (sa, sg)),) = _draws(sc, 1)
    c = b.camera
    assert (c.fx, c.fy, c.cx, c.cy) == (cam.fx, cam.fy, cam.cx, cam.cy)
    assert np.array_equal(c.R_bc, cam.R_bc) and np.array_equal(c.lever_b, cam.lever_b)
    assert all(np.array_equal(p.p_w, q.p_w) and p.yaw == q.yaw for p, q in zip(b.pads, pads))
    assert not sa.any() and not sg.any() and b.errors == {}
    assert (b.gps_noise_h, b.gps_noise_v, b.sigma_px) == (sc.gps.noise_h, sc.gps.noise_v, sc.camera.sigma_px)


def test_calibration_errors_have_their_stated_sigma():
    n = 400
    sc = scenario_from_toml(BASE + DECOY + "[onboard]\ncalibration_errors = true\n")
    cam, pads, draws = _draws(sc, n)
    o = sc.onboard
    focal = np.array([b.camera.fx / cam.fx - 1.0 for b, _ in draws])
    pp = np.array([[b.camera.cx - cam.cx, b.camera.cy - cam.cy] for b, _ in draws])
    mount = np.array([so3_log(cam.R_bc.T @ b.camera.R_bc) for b, _ in draws])
    lever = np.array([b.camera.lever_b - cam.lever_b for b, _ in draws])
    pad = np.array([b.pads[0].p_w[:2] - pads[0].p_w[:2] for b, _ in draws])
    yaw = np.array([b.pads[0].yaw - pads[0].yaw for b, _ in draws])
    scale = np.array([np.concatenate(s) for _, s in draws])
    # The sample σ of n normals is within 4·σ/√(2n) of σ (14 % at n = 400).
    tol = 4.0 / math.sqrt(2 * n)
    for x, sigma in ((focal, o.focal_sigma), (pp, o.principal_point_sigma_px), (mount, math.radians(o.mount_sigma_deg)),
                     (lever, o.lever_arm_sigma_m), (pad, o.pad_position_sigma_m), (yaw, math.radians(o.pad_yaw_sigma_deg)),
                     (scale, o.imu_scale_sigma)):
        assert np.std(x.reshape(n, -1), axis=0) == pytest.approx(sigma, rel=tol)
    assert all(b.camera.fy / cam.fy - 1.0 == pytest.approx(f) for (b, _), f in zip(draws, focal))  # one focal error
    assert all(np.array_equal(b.pads[1].p_w, pads[1].p_w) for b, _ in draws)  # only the target is surveyed
    assert set(draws[0][0].errors) == {"focal_rel", "principal_point_px", "mount_rotation_deg", "lever_arm_m",
                                       "pad_position_m", "pad_yaw_deg", "accel_scale", "gyro_scale"}


def test_a_changed_gps_retunes_the_filters_unless_relnav_overrides_it():
    sc = scenario_from_toml(BASE + "[gps]\nnoise_h = 0.5\ndrift_h = 1.5\n")
    b, _ = draw_beliefs(sc, camera_model(sc), [pp for pp, _ in load_pads(sc)], component_rng(0, "calibration"))
    got = relnav_noise(sc, b, RelNavConfig())
    assert got["gps_noise_h"] == 0.5 and got["gps_drift_h"] == 1.5 and got["gps_noise_v"] == sc.gps.noise_v
    sc = scenario_from_toml(BASE.replace("[relnav]\n", "[relnav]\ngps_noise_h = 0.9\n") + "[gps]\nnoise_h = 0.5\n")
    assert "gps_noise_h" not in relnav_noise(sc, b, RelNavConfig())  # the file's [relnav] value stands
    sc = scenario_from_toml(BASE + "[gps]\nnoise_h = 0.5\n[onboard]\ngps_noise_h = 0.3\n")
    b, _ = draw_beliefs(sc, camera_model(sc), [pp for pp, _ in load_pads(sc)], component_rng(0, "calibration"))
    assert relnav_noise(sc, b, RelNavConfig())["gps_noise_h"] == 0.3  # [onboard] sets the belief


def test_the_imu_scale_factor_error_multiplies_the_truth():
    cfg = ImuConfig(accel_noise=0.0, gyro_noise=0.0, accel_bias=0.0, gyro_bias=0.0, accel_bias_walk=0.0, gyro_bias_walk=0.0)
    imu = Imu(cfg, np.random.default_rng(0), (np.array([0.01, 0.0, -0.002]), np.array([0.0, 0.003, 0.0])))
    s = imu.sample(0.0, (1.0, 2.0, -9.8), (0.1, 0.2, 0.3))
    assert s.f_b == pytest.approx((1.01, 2.0, -9.8 * 0.998)) and s.omega_b == pytest.approx((0.1, 0.2 * 1.003, 0.3))


def test_the_trial_flies_the_believed_camera_and_pad_and_sees_with_the_true_ones():
    sc = scenario_from_toml(BASE + "[gps]\nnoise_h = 0.5\n[onboard]\ncalibration_errors = true\n")
    sc = dataclasses.replace(sc, scenario=dataclasses.replace(sc.scenario, seed=11))
    tr = Trial(sc)
    true_cam, b = camera_model(sc), tr.beliefs
    assert tr.camera.model.fx == true_cam.fx and np.array_equal(tr.camera.model.R_bc, true_cam.R_bc)  # the sensor
    assert tr.vision.camera is b.camera and b.camera.fx != true_cam.fx  # onboard: the belief
    assert np.array_equal(tr.relnav.R_bc, b.camera.R_bc) and np.array_equal(tr.relnav.lever_b, b.camera.lever_b)
    surveyed = b.pads[0].p_w
    assert np.array_equal(tr.relnav.pad_p_w, surveyed)
    assert not np.array_equal(surveyed, tr.target_pad.p_w)  # the truth stays the placement (scoring)
    assert tr.guidance.pad[:2] == pytest.approx(tuple(surveyed[:2]))
    assert tr.relnav.cfg.gps_noise_h == 0.5  # a changed [gps] retunes the filter
    # The filter budgets the calibration with the stated σ of [onboard] (consider states), not the errors drawn.
    o = sc.onboard
    assert tr.relnav.NC == 12 and tr.relnav.calib == b.calibration_sigma
    np.testing.assert_allclose(np.sqrt(np.diag(tr.relnav.state[1])[15:]) if tr.relnav.initialized else
                               np.sqrt(b.calibration_sigma.variances()),
                               [math.radians(o.mount_sigma_deg)] * 3 + [o.lever_arm_sigma_m] * 3 + [o.focal_sigma]
                               + [o.principal_point_sigma_px] * 2 + [o.pad_position_sigma_m] * 2
                               + [math.radians(o.pad_yaw_sigma_deg)])


def test_the_calibration_budget_is_the_stated_sigma_and_none_when_exact():
    sc = scenario_from_toml(BASE + "[onboard]\ncalibration_errors = true\nmount_sigma_deg = 1.0\n")
    _, _, draws = _draws(sc, 3)
    sig = [b.calibration_sigma for b, _ in draws]
    assert sig[0] == sig[1] == sig[2]  # the same for every trial: the configuration's, not the draw's
    assert sig[0].mount_rad == pytest.approx(math.radians(1.0)) and sig[0].focal_rel == sc.onboard.focal_sigma
    _, _, ((b0, _),) = _draws(scenario_from_toml(BASE), 1)
    assert b0.calibration_sigma is None  # calibration_errors = false: the onboard calibration is the truth's
    tr = Trial(scenario_from_toml(BASE))
    assert tr.relnav.NC == 0 and tr.relnav.N == 15
