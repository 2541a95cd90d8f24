import math

import numpy as np

from estimator.ahrs import Ahrs, AhrsConfig
from vehicle.frames import attitude_error, euler_to_quat, quat_to_dcm
from vehicle.sensors import Imu, ImuConfig


def _run(true_rpy, init_rpy, seconds, imu_cfg=ImuConfig(), seed=0, yaw_meas=None):
    g = 9.81
    R = quat_to_dcm(euler_to_quat(*true_rpy))
    f_true = tuple(R.T @ np.array([0.0, 0.0, -g]))
    imu = Imu(imu_cfg, np.random.default_rng(seed))
    ahrs = Ahrs(AhrsConfig(), imu_cfg, math.radians(1.0), q0=euler_to_quat(*init_rpy), gravity=g)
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
    ahrs = Ahrs(AhrsConfig(), ImuConfig(), 0.02, gravity=g)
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
