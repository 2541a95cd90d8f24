"""Sensor error statistics against their configured models (tolerances from the sampling distribution)."""
import math

import numpy as np
import pytest

from landsim.sensors.navigation import Compass, CompassConfig, Gps, GpsConfig, Imu, ImuConfig
from landsim.vehicle.state import VehicleState


def _rest_state(t=0.0):
    return VehicleState(t, np.zeros(3), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3), np.array([0, 0, -9.81]), False)


def test_imu_white_noise_matches_the_density():
    cfg = ImuConfig(accel_bias=0.0, gyro_bias=0.0, accel_bias_walk=0.0, gyro_bias_walk=0.0)
    imu = Imu(cfg, np.random.default_rng(1))
    n = 20000
    f = np.array([imu.sample(i / cfg.rate_hz, (0.0, 0.0, -9.81), (0.0, 0.0, 0.0)).f_b for i in range(n)])
    sigma = cfg.accel_noise * math.sqrt(cfg.rate_hz)  # discrete σ = N √(rate)
    # The sample std of n normals is within ±4 σ/√(2n) of σ (4-sigma bound).
    np.testing.assert_allclose(f.std(axis=0), sigma, atol=4 * sigma / math.sqrt(2 * n))
    np.testing.assert_allclose(f.mean(axis=0), [0, 0, -9.81], atol=4 * sigma / math.sqrt(n))


def test_imu_bias_is_drawn_per_trial_and_random_walks():
    cfg = ImuConfig()
    a, b = Imu(cfg, np.random.default_rng(1)), Imu(cfg, np.random.default_rng(2))
    assert not np.allclose(a.gyro_bias, b.gyro_bias)
    # Bias random walk: after T seconds the spread over many IMUs is σ_b √T around the initial value.
    T, m = 10.0, 300
    drift = []
    for seed in range(m):
        imu = Imu(ImuConfig(accel_bias=0.0, gyro_bias=0.0), np.random.default_rng(100 + seed))
        for i in range(int(T * cfg.rate_hz)):
            imu.sample(0.0, (0, 0, 0), (0, 0, 0))
        drift.append(imu.gyro_bias)
    expected = cfg.gyro_bias_walk * math.sqrt(T)
    assert np.std(drift) == pytest.approx(expected, rel=4 / math.sqrt(2 * 3 * m))


def test_gps_drift_is_stationary_gauss_markov():
    cfg = GpsConfig()
    errs = []
    for seed in range(200):
        gps = Gps(cfg, np.random.default_rng(seed))
        for k in range(50):
            fix = gps.sample(_rest_state(k / cfg.rate_hz))
        errs.append(fix.p_w[:2])
    errs = np.array(errs)
    sigma = math.hypot(cfg.drift_h, cfg.noise_h)
    # 400 horizontal samples: std within 4/√(2·400) relative.
    assert errs.std() == pytest.approx(sigma, rel=4 / math.sqrt(800))
    # Consecutive fixes are correlated through the drift (a real GPS wanders slowly, it does not jump).
    gps = Gps(cfg, np.random.default_rng(5))
    seq = np.array([gps.sample(_rest_state()).p_w[0] for _ in range(2000)])
    r1 = np.corrcoef(seq[:-1], seq[1:])[0, 1]
    assert r1 > 0.8


def test_gps_only_landing_error_band_matches_the_aruco_baseline():
    # Horizontal error magnitude of the default GPS: Rayleigh with σ = √(drift² + noise²) per axis, mean σ √(π/2).
    cfg = GpsConfig()
    sigma = math.hypot(cfg.drift_h, cfg.noise_h)
    assert 0.5 < sigma * math.sqrt(math.pi / 2) < 1.5  # the ArUco paper's 0.51–1.44 m, mean 0.85 m


def test_compass_offset_and_noise():
    cfg = CompassConfig()
    c = Compass(cfg, np.random.default_rng(3))
    y = np.array([c.sample(0.0, 0.5).yaw for _ in range(5000)])
    assert y.mean() - 0.5 == pytest.approx(c.bias, abs=4 * cfg.noise / math.sqrt(5000))
    assert y.std() == pytest.approx(cfg.noise, rel=4 / math.sqrt(10000))
