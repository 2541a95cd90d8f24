import math

import numpy as np

from landsim.core.rotations import attitude_error, euler_to_quat, quat_to_dcm
from landsim.estimator.ahrs import Ahrs, AhrsConfig, ImuNoise
from landsim.sensors.navigation import Imu, ImuConfig


def _run(true_rpy, init_rpy, seconds, imu_cfg=ImuConfig(), seed=0, yaw_meas=None):
    g = 9.81
    R = quat_to_dcm(euler_to_quat(*true_rpy))
    f_true = tuple(R.T @ np.array([0.0, 0.0, -g]))
    imu = Imu(imu_cfg, np.random.default_rng(seed))
    ahrs = Ahrs(AhrsConfig(), believed_noise(imu_cfg), math.radians(1.0), q0=euler_to_quat(*init_rpy), gravity=g)
    dt = 1.0 / imu_cfg.rate_hz
    acc = np.zeros(3)
    for k in range(int(seconds / dt)):
        s = imu.sample(k * dt, f_true, (0.0, 0.0, 0.0))
        ahrs.update_imu(k * dt, s.omega_b, dt)
        acc += s.f_b
        if k % 4 == 3:
            ahrs.update_heading(true_rpy[2] if yaw_meas is None else yaw_meas)
            ahrs.correct(acc / 4, 4 * dt)
            acc[:] = 0
    return R, quat_to_dcm(np.array(ahrs.q_wb)), ahrs


def test_converges_from_a_wrong_start_and_learns_the_gyro_bias():
    R, R_est, ahrs = _run((0.05, -0.1, 0.7), (0.2, 0.1, 0.4), 60.0)
    ang, _ = attitude_error(R, R_est)
    assert math.degrees(ang) < 0.3
    # At rest the corrected rate is only noise: the bias estimate absorbed the IMU's bias.
    assert np.abs(ahrs.omega_b).max() < math.radians(0.2)


def test_initialise_levels_from_one_sample():
    g = 9.81
    R = quat_to_dcm(euler_to_quat(0.1, -0.2, 0.0))
    ahrs = Ahrs(AhrsConfig(), believed_noise(ImuConfig()), 0.02, gravity=g)
    ahrs.initialise(R.T @ np.array([0, 0, -g]), 0.0)
    ang, _ = attitude_error(R, quat_to_dcm(np.array(ahrs.q_wb)))
    assert ang < 1e-9


def test_reported_tilt_sigma_covers_the_stationary_error():
    # Over 20 seeded IMUs (each with its own biases) the stationary tilt error stays within 3 reported σ.
    errs = []
    for seed in range(20):
        R, R_est, ahrs = _run((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 20.0, seed=seed)
        _, phi = attitude_error(R, R_est)
        errs.append(phi[:2])
    est = ahrs.estimate()
    assert np.abs(errs).max() < 3 * est.tilt_sigma


def _accelerating(a_north: float, seconds: float, compensate: bool, seed: int = 0, gps_steps: bool = False,
                  cfg: AhrsConfig = AhrsConfig()) -> tuple[list[float], list[float]]:
    """An AHRS on a vehicle that pitches down over 0.5 s to accelerate north at ``a_north`` (m/s²), holds it for
    ``seconds`` (s), pitches back over 0.5 s and hovers 6 s. Returns the pitch error and the reported tilt σ (rad)
    at each correction (50 a second). The compensation is the exact acceleration, or with ``gps_steps`` the
    difference of a velocity that steps at 5 Hz (a navigation filter's velocity at each GPS fix): 0 on four
    corrections of five, five times the acceleration on the fifth."""
    g = 9.81
    imu_cfg = ImuConfig()
    imu = Imu(imu_cfg, np.random.default_rng(seed))
    ahrs = Ahrs(cfg, believed_noise(imu_cfg), math.radians(1.0), gravity=g)
    dt, acc, err, sig = 1.0 / imu_cfg.rate_hz, np.zeros(3), [], []
    v_held = v_prev = v = 0.0
    th_a = -math.atan2(a_north, g)  # nose down: thrust along −z_b gives f_w = (a, 0, −g)
    for k in range(int((seconds + 7.0) / dt)):
        t = (k + 1) * dt
        ramp = min(t / 0.5, 1.0) - min(max(t - 0.5 - seconds, 0.0) / 0.5, 1.0)  # 0 → 1 → 0
        rate = (th_a / 0.5) * ((t <= 0.5) - (0.5 + seconds < t <= 1.0 + seconds))  # pitch rate q (rad/s)
        pitch = th_a * ramp
        a = g * math.tan(-pitch)
        v += a * dt
        R = quat_to_dcm(euler_to_quat(0.0, pitch, 0.0))
        s = imu.sample(t, tuple(R.T @ np.array([a, 0.0, -g])), (0.0, rate, 0.0))
        ahrs.update_imu(t, s.omega_b, dt)
        acc += s.f_b
        if k % 40 == 39:
            v_held = v
        if k % 4 == 3:
            ahrs.update_heading(0.0)
            a_w = ((v_held - v_prev) / (4 * dt) if gps_steps else a, 0.0, 0.0)
            v_prev = v_held
            ahrs.correct(acc / 4, 4 * dt, a_w if compensate else None)
            acc[:] = 0
            err.append(abs(attitude_error(R, quat_to_dcm(np.array(ahrs.q_wb)))[1][1]))
            sig.append(ahrs.estimate().tilt_sigma)
    return err, sig


def test_reported_tilt_sigma_covers_the_lean_of_an_uncompensated_manoeuvre():
    # Without the manoeuvre compensation the filter aligns with the specific force: after 6 s (3/k_p) at 2 m/s² it
    # leans by atan(a/g) = 11.5° (its PI correction overshoots by ~10 %), and the reported σ says a_h/g = 11.7°
    # instead of the static 0.45°. The peak-hold takes the accelerometer noise's peaks too (σ 0.07 m/s² per
    # 20 ms sample): up to 3 of those, 0.2 m/s².
    err, sig = _accelerating(2.0, 6.0, compensate=False)
    static = sig[0]
    assert math.radians(10.5) < max(err) < 1.15 * max(sig)
    assert math.hypot(static, 2.0 / 9.81) < max(sig) < math.hypot(static, 2.2 / 9.81)
    # Level again, the lean decays with the correction's time constant 1/k_p = 2 s, and so does the reported σ (the
    # lean itself shows as a horizontal specific force in the filter's own axes, so σ follows what is left of it).
    k = int((7.0 + 4.0) * 50)  # 4 s into the hover
    assert err[k] < sig[k] < 0.25 * max(sig)


def test_compensated_manoeuvre_reports_a_fraction_of_the_lean():
    # With the exact acceleration subtracted the filter does not lean at all; it still reports lean_per_accel a_h/g
    # (0.02 · 11.7° = 0.23°, in quadrature with the static 0.36°), because in flight the compensation misses some of it.
    err, sig = _accelerating(2.0, 6.0, compensate=True)
    assert max(err) < math.radians(0.5)
    k = AhrsConfig().lean_per_accel
    assert math.hypot(sig[0], k * 2.0 / 9.81) < max(sig) < math.hypot(sig[0], k * 2.3 / 9.81)


def test_compensation_low_passes_a_stepping_velocity_and_the_specific_force_alike():
    # The navigation filter's velocity steps at each GPS fix, so its difference is 0 four times in five and 5 a the
    # fifth. Subtracted as it comes, the four zeros align the filter with the thrust (and the spike is gated out):
    # it leans as far as uncompensated, atan(a/g) = 11.5° and the PI's overshoot (12.8–13.0° over seeds 0–2).
    # Low-passed (τ = 0.3 s) it is the acceleration again, and the specific force low-passed alike keeps the
    # difference without lag: the lean stays within a degree (0.48–0.64°).
    err, _ = _accelerating(2.0, 6.0, compensate=True, gps_steps=True)
    assert max(err) < math.radians(1.0)
    raw, _ = _accelerating(2.0, 6.0, compensate=True, gps_steps=True, cfg=AhrsConfig(accel_lp_tau_s=0.0))
    assert max(raw) > math.radians(10.0)


def believed_noise(imu_cfg: ImuConfig) -> ImuNoise:
    """The AHRS's onboard belief of the IMU: here the true model's figures."""
    return ImuNoise(imu_cfg.accel_noise, imu_cfg.gyro_noise, imu_cfg.accel_bias)
