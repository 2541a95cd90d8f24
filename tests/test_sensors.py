"""Sensor error statistics against their configured models (tolerances from the sampling distribution)."""
import math

import numpy as np
import pytest
from scipy.stats import kstest, rayleigh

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
    # The ArUco paper's GPS-only landings missed by 0.51–1.44 m (mean 0.85 m). A GPS-only landing puts the vehicle
    # where the fix says the pad is, so its miss is the fix's horizontal error. Per axis that error is the drift,
    # N(0, drift_h²) in steady state, plus white noise N(0, noise_h²), so its norm is Rayleigh with
    # σ = √(drift_h² + noise_h²) and mean σ √(π/2) (0.775 m for the defaults), standard deviation σ √((4 − π)/2).
    cfg = GpsConfig()
    # Independent seeds (a Gps starts with its drift in steady state), one fix every 1/rate_hz = 0.2 s for 2 s, the
    # last one kept per seed. (One long run would need fixes ≳ 3·drift_tau apart to be independent: slower.)
    n_seeds, n_fixes = 400, 10
    truth = VehicleState(0.0, np.array([12.0, -7.0, -20.0]), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3),
                         np.array([0, 0, -9.81]), False)
    err = np.empty(n_seeds)
    for seed in range(n_seeds):
        gps = Gps(cfg, np.random.default_rng(10_000 + seed))
        for _ in range(n_fixes):
            fix = gps.sample(truth)
        err[seed] = math.hypot(*(fix.p_w[:2] - truth.p_w[:2]))
    sigma = math.hypot(cfg.drift_h, cfg.noise_h)
    mean = sigma * math.sqrt(math.pi / 2)
    sd = sigma * math.sqrt((4 - math.pi) / 2)
    # The seeds are independent, so the sample mean is within 4 standard errors, 4·sd/√n = 0.081 m, of the model's.
    assert err.mean() == pytest.approx(mean, abs=4 * sd / math.sqrt(n_seeds))
    # The whole distribution is that Rayleigh (KS test; a correct model fails it with probability 10⁻³) ...
    assert kstest(err, rayleigh(scale=sigma).cdf).pvalue > 1e-3
    # ... and its mean lies in the paper's band; the model's mean is within 0.1 m of the paper's 0.85 m.
    assert 0.51 <= err.mean() <= 1.44
    assert abs(mean - 0.85) < 0.1
    # The fix reports that σ as its horizontal accuracy.
    assert fix.sigma_p == pytest.approx(sigma, rel=1e-12)


def test_compass_offset_and_noise():
    cfg = CompassConfig()
    c = Compass(cfg, np.random.default_rng(3))
    y = np.array([c.sample(0.0, 0.5).yaw for _ in range(5000)])
    assert y.mean() - 0.5 == pytest.approx(c.bias, abs=4 * cfg.noise / math.sqrt(5000))
    assert y.std() == pytest.approx(cfg.noise, rel=4 / math.sqrt(10000))
