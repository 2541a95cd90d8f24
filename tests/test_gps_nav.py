"""The GPS/IMU navigation filter (estimator/gps_nav.py): tracking, consistency, covariance algebra, kinematics."""
import math

import numpy as np
from scipy.linalg import solve_discrete_are
from scipy.stats import chi2

from landsim.core.messages import GpsSample
from landsim.core.rotations import euler_to_quat, quat_to_dcm
from landsim.estimator.gps_nav import GpsNav, GpsNavConfig
from landsim.sensors.navigation import Gps, GpsConfig, Imu, ImuConfig
from landsim.vehicle.state import VehicleState


def test_tracks_an_accelerating_vehicle_with_white_gps_noise():
    rng = np.random.default_rng(0)
    cfg = GpsNavConfig(gps_pos_sigma=0.3, gps_alt_sigma=0.3, gps_vel_sigma=0.05)
    g = 9.81
    nav = GpsNav(cfg, g, (0, 0, -10), (0, 0, 0))
    dt = 0.02
    errs, sig = [], []
    for k in range(1, 3000):
        t = k * dt
        a = np.array([0.5 * math.sin(0.3 * t), 0.3 * math.cos(0.2 * t), 0.0])
        p = np.array([-0.5 / 0.09 * math.sin(0.3 * t) + 0.5 / 0.3 * t, 0.3 / 0.04 * (1 - math.cos(0.2 * t)), -10.0])
        v = np.array([-0.5 / 0.3 * math.cos(0.3 * t) + 0.5 / 0.3, 0.3 / 0.2 * math.sin(0.2 * t), 0.0])
        f_b = a - np.array([0, 0, g]) + rng.normal(0, 0.05, 3)  # level vehicle: body = world axes
        nav.predict(t, f_b, (1.0, 0.0, 0.0, 0.0), dt)
        if k % 10 == 0:
            nav.update_gps(GpsSample(t, p + rng.normal(0, 0.3, 3), v + rng.normal(0, 0.05, 3), 0.3, 0.05))
        if k > 500:
            errs.append(nav.state().p_w - p)
            sig.append(nav.state().sigma_p)
    errs, sig = np.array(errs), np.array(sig)
    # The filter beats the raw fixes and its σ is honest (normalised errors of order one).
    assert np.sqrt((errs[:, :2] ** 2).mean()) < 0.2
    z = errs / sig
    assert 0.5 < np.sqrt((z**2).mean()) < 1.5


G = 9.81


def _stationary_nees(seed, cfg, seconds=6.0):
    """Stationary vehicle, real IMU and GPS whose noise is the filter's model; the NEES of the final position."""
    # The filter's model, made true: white accelerometer noise of the filter's density (no bias: the filter has no
    # bias state), GPS white noise of the filter's σ and no drift (the filter leaves the slow drift unmodelled by
    # design, see GpsNavConfig). One IMU sample per predict, at the 50 Hz outer rate; a fix every 10 predicts (5 Hz).
    rng = np.random.default_rng(seed)
    imu = Imu(ImuConfig(rate_hz=50.0, accel_noise=cfg.accel_noise, accel_bias=0.0, gyro_bias=0.0, accel_bias_walk=0.0,
                        gyro_bias_walk=0.0), rng)
    gps = Gps(GpsConfig(noise_h=cfg.gps_pos_sigma, noise_v=cfg.gps_alt_sigma, drift_h=0.0, drift_v=0.0,
                        vel_noise=cfg.gps_vel_sigma), rng)
    p_true = np.array([3.0, -2.0, -10.0])
    truth = VehicleState(0.0, p_true, np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3), np.array([0, 0, -G]), False)
    fix = gps.sample(truth)
    nav = GpsNav(cfg, G, fix.p_w, fix.v_w)  # initial P = the fix's covariance: consistent from the start
    dt = 0.02
    for k in range(1, round(seconds / dt) + 1):
        nav.predict(k * dt, imu.sample(k * dt, (0.0, 0.0, -G), (0.0, 0.0, 0.0)).f_b, (1.0, 0.0, 0.0, 0.0), dt)
        if k % 10 == 0:
            nav.update_gps(gps.sample(truth))
    e = np.array(nav.p) - p_true
    return sum(e[i] ** 2 / nav.P[i][0] for i in range(3))


def test_position_error_is_consistent_with_the_covariance():
    cfg = GpsNavConfig()
    n = 200
    nees = np.array([_stationary_nees(seed, cfg) for seed in range(n)])
    # One final instant per seed: n independent NEES of 3 dof (the axes are independent filters with independent
    # noise), so the mean over seeds is χ²_{3n}/n. The model is exact up to the IMU's piecewise-constant noise
    # (Q_pp dt³/4 against the filter's dt³/3), which a covariance recursion puts at 0.9997 of the expected NEES.
    lo, hi = chi2.ppf([0.0005, 0.9995], 3 * n) / n  # 99.9 % band: 2.46 … 3.60
    assert lo < nees.mean() < hi, nees.mean()


def test_tracks_a_constant_acceleration():
    # A tilted vehicle accelerating at a constant rate (1 m/s² in total), the filter started with zero velocity
    # against a true 2.3 m/s: the filter must carry the acceleration, or its velocity lags (by ≈ 0.12 m/s in x if
    # the acceleration is left out of the specific force).
    a = np.array([0.8, -0.5, 0.2])
    v0, p0 = np.array([2.0, -1.0, 0.5]), np.array([0.0, 0.0, -20.0])
    q = euler_to_quat(0.1, -0.15, 0.6)
    f_b = quat_to_dcm(q).T @ (a - np.array([0.0, 0.0, G]))  # f = Rᵀ(a − g)
    cfg = GpsNavConfig()
    dt, seconds, m = 0.02, 15.0, 30
    final, sig = [], []
    for seed in range(m):
        rng = np.random.default_rng(100 + seed)
        imu = Imu(ImuConfig(rate_hz=50.0, accel_bias=0.0, accel_bias_walk=0.0), rng)
        gps = Gps(GpsConfig(), rng)  # the default receiver, drift included

        def truth(t):
            return VehicleState(t, p0 + v0 * t + 0.5 * a * t * t, v0 + a * t, q, np.zeros(3), f_b, False)

        fix = gps.sample(truth(0.0))
        nav = GpsNav(cfg, G, fix.p_w, (0.0, 0.0, 0.0))
        for k in range(1, round(seconds / dt) + 1):
            t = k * dt
            nav.predict(t, imu.sample(t, tuple(f_b), (0.0, 0.0, 0.0)).f_b, tuple(q), dt)
            if k % 10 == 0:
                nav.update_gps(gps.sample(truth(t)))
        final.append(np.array(nav.v) - (v0 + a * seconds))
        sig.append([math.sqrt(P[2]) for P in nav.P])
    final, sig = np.array(final), np.array(sig)
    # Converged: every seed's velocity error is inside 4 σ of the filter (whose σ, 0.076 m/s, is larger than the
    # true spread: its accelerometer and GPS-velocity noise exceed the simulated sensors').
    assert np.all(np.abs(final) < 4 * sig), np.abs(final).max()
    # And unbiased: the mean over the independent seeds is within 4 standard errors, 4·σ/√m, of zero.
    assert np.all(np.abs(final.mean(axis=0)) < 4 * sig[0] / math.sqrt(m)), final.mean(axis=0)


def _matrices(nav):
    return [np.array([[P00, P01], [P01, P11]]) for P00, P01, P11 in nav.P]


def test_covariance_grows_in_prediction_shrinks_at_fixes_and_settles_at_the_riccati_solution():
    cfg = GpsNavConfig()
    nav = GpsNav(cfg, G, (0.0, 0.0, -5.0), (0.0, 0.0, 0.0))
    dt, q = 0.02, cfg.accel_noise**2
    F = np.array([[1.0, dt], [0.0, 1.0]])
    Q = q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])  # white acceleration over dt
    r_pos = [cfg.gps_pos_sigma**2, cfg.gps_pos_sigma**2, cfg.gps_alt_sigma**2]
    fix = GpsSample(0.0, np.array([0.1, -0.2, -5.1]), np.array([0.01, 0.0, 0.02]), 0.3, 0.1)
    for k in range(1, 101):  # 2 s, 10 fixes: every step checked against the matrix forms
        before = _matrices(nav)
        nav.predict(k * dt, (0.0, 0.0, -G), (1.0, 0.0, 0.0, 0.0), dt)
        after = _matrices(nav)
        for i in range(3):
            np.testing.assert_allclose(after[i], F @ before[i] @ F.T + Q, rtol=1e-12)  # P ← F P Fᵀ + Q
            assert after[i][0, 0] > before[i][0, 0] and after[i][1, 1] > before[i][1, 1]
            assert np.linalg.det(after[i]) > np.linalg.det(before[i])
        if k % 10 == 0:
            nav.update_gps(fix)
            post = _matrices(nav)
            for i in range(3):
                # The sequential scalar updates equal the joint [p, v] update (H = I, R diagonal).
                R = np.diag([r_pos[i], cfg.gps_vel_sigma**2])
                P = after[i]
                np.testing.assert_allclose(post[i], P - P @ np.linalg.solve(P + R, P), rtol=1e-9, atol=1e-15)
                assert post[i][0, 0] < P[0, 0] and post[i][1, 1] < P[1, 1]
                assert np.linalg.det(post[i]) < np.linalg.det(P)
                assert np.all(np.linalg.eigvalsh(post[i]) > 0)
    for k in range(101, 2001):
        nav.predict(k * dt, (0.0, 0.0, -G), (1.0, 0.0, 0.0, 0.0), dt)
        if k % 10 == 0:
            prior = _matrices(nav)
            nav.update_gps(fix)
    priors = [prior]
    # After 40 s the prior at each fix is the fixed point of the 0.2 s cycle: the discrete algebraic Riccati
    # equation with the 10-step transition and its white-acceleration noise.
    T = 10 * dt
    F10 = np.array([[1.0, T], [0.0, 1.0]])
    Q10 = q * np.array([[T**3 / 3, T**2 / 2], [T**2 / 2, T]])
    for i in range(3):
        R = np.diag([r_pos[i], cfg.gps_vel_sigma**2])
        # rtol 1e-6: scipy's Schur-based solver is accurate to ~1e-7 relative here; a wrong Q or gain is off by %.
        np.testing.assert_allclose(priors[-1][i], solve_discrete_are(F10.T, np.eye(2), Q10, R), rtol=1e-6)


def test_predict_is_the_closed_form_kinematics():
    # No fixes, no noise: a constant specific force f and attitude R give the constant world acceleration
    # a = R f + g, and n steps of the filter are exactly p0 + v0 T + a T²/2, v0 + a T (the per-step update is exact
    # for constant a). Tolerance: rounding over 500 steps.
    g = 9.80665
    q = euler_to_quat(0.2, -0.3, 2.5)
    f_b = np.array([1.5, -0.7, -10.2])
    p0, v0 = np.array([4.0, -3.0, -12.0]), np.array([1.0, 2.0, -0.5])
    nav = GpsNav(GpsNavConfig(), g, p0, v0)
    dt, n = 0.02, 500
    for k in range(1, n + 1):
        nav.predict(k * dt, tuple(f_b), tuple(q), dt)
    a = quat_to_dcm(q) @ f_b + np.array([0.0, 0.0, g])
    T = n * dt
    np.testing.assert_allclose(nav.p, p0 + v0 * T + 0.5 * a * T * T, rtol=0, atol=1e-9)
    np.testing.assert_allclose(nav.v, v0 + a * T, rtol=0, atol=1e-11)
    assert nav.t == k * dt and nav.state().t == nav.t
    # A hand case: heading east (yaw 90°), level, the accelerometer reading 1 m/s² forward plus the 1 g of hover:
    # the world acceleration is 1 m/s² east and nothing else.
    nav = GpsNav(GpsNavConfig(), g, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    nav.predict(1.0, (1.0, 0.0, -g), (math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)), 1.0)
    np.testing.assert_allclose(nav.v, [0.0, 1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(nav.p, [0.0, 0.5, 0.0], atol=1e-12)
