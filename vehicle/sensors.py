"""Onboard sensors: IMU and GPS, computed from the true state with seeded noise.

These classes sit exactly on the truth boundary: they read `VehicleState` and emit `ImuSample` / `GpsSample`.
Everything downstream (estimator, guidance, control) sees only those samples.

Noise is drawn in blocks from each sensor's own `numpy.random.Generator`, so that one draw serves many steps
(a per-sample `standard_normal(3)` call costs more than the rest of the sensor model).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vehicle.state import VehicleState


@dataclass(frozen=True, slots=True)
class ImuSample:
    """One IMU sample.

    Attributes:
        t: sample time (s).
        f_b: measured specific force, body FRD (m/s²), shape (3,).
        omega_b: measured body rates (rad/s), shape (3,).
    """

    t: float
    f_b: np.ndarray
    omega_b: np.ndarray


@dataclass(frozen=True, slots=True)
class GpsSample:
    """One GPS fix in the local NED frame.

    Attributes:
        t: fix time (s).
        p_w: position (m), shape (3,).
        v_w: velocity (m/s), shape (3,).
        sigma_p: reported 1-σ horizontal position accuracy (m).
        sigma_v: reported 1-σ velocity accuracy (m/s).
    """

    t: float
    p_w: np.ndarray
    v_w: np.ndarray
    sigma_p: float
    sigma_v: float


@dataclass(frozen=True, slots=True)
class ImuConfig:
    """IMU error model (continuous-time densities, as in datasheets and Kalibr).

    Attributes:
        rate_hz: sample rate (Hz).
        accel_noise: accelerometer white noise density (m/s²/√Hz).
        gyro_noise: gyro white noise density (rad/s/√Hz).
        accel_bias: 1-σ initial accelerometer bias per axis (m/s²).
        gyro_bias: 1-σ initial gyro bias per axis (rad/s).
        accel_bias_walk: accelerometer bias random walk (m/s³/√Hz).
        gyro_bias_walk: gyro bias random walk (rad/s²/√Hz).
    """

    rate_hz: float = 200.0
    accel_noise: float = 0.01  # MPU-6000 datasheet 0.004 (400 µg/√Hz); ×2.5 for frame vibration
    gyro_noise: float = math.radians(0.01)  # ICM-20689 datasheet 0.004 °/s/√Hz; ×2.5 for vibration
    accel_bias: float = 0.05
    gyro_bias: float = math.radians(0.2)
    accel_bias_walk: float = 1.0e-4
    gyro_bias_walk: float = math.radians(0.002)


@dataclass(frozen=True, slots=True)
class GpsConfig:
    """GPS error model: white noise plus a first-order Gauss–Markov drift per axis.

    The drift is what makes GPS-only landings miss: with σ_drift 0.6 m per horizontal axis the horizontal error is
    Rayleigh with mean 0.75 m, matching the ArUco paper's 0.51–1.44 m (mean 0.85 m).

    Attributes:
        rate_hz: fix rate (Hz).
        noise_h: horizontal white noise 1-σ (m).
        noise_v: vertical white noise 1-σ (m).
        drift_h: horizontal drift steady-state 1-σ per axis (m).
        drift_v: vertical drift steady-state 1-σ (m).
        drift_tau: drift correlation time (s).
        vel_noise: velocity white noise 1-σ (m/s).
    """

    rate_hz: float = 5.0
    noise_h: float = 0.15
    noise_v: float = 0.3
    drift_h: float = 0.6
    drift_v: float = 1.0
    drift_tau: float = 60.0
    vel_noise: float = 0.05


_BLOCK = 4096


class _NormalBlock:
    """Standard-normal draws of a fixed width, served from a pre-drawn block."""

    def __init__(self, rng: np.random.Generator, width: int) -> None:
        self._rng, self._width = rng, width
        self._buf = np.empty((0, width))
        self._i = 0

    def next(self) -> np.ndarray:
        if self._i >= len(self._buf):
            self._buf = self._rng.standard_normal((_BLOCK, self._width))
            self._i = 0
        row = self._buf[self._i]
        self._i += 1
        return row


class Imu:
    """Accelerometer and gyro from the true specific force and body rates.

    Discrete model at rate 1/Δt: ``y = x + b + n``, ``n ~ N(0, σ_n²/Δt)``, ``b ← b + σ_b √Δt w``.
    """

    def __init__(self, cfg: ImuConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        dt = 1.0 / cfg.rate_hz
        self._draw = _NormalBlock(rng, 12)
        # Each scale maps one unit normal to the discrete-time standard deviation of its term.
        self._scale = np.concatenate(
            [
                np.full(3, cfg.accel_noise / math.sqrt(dt)),
                np.full(3, cfg.gyro_noise / math.sqrt(dt)),
                np.full(3, cfg.accel_bias_walk * math.sqrt(dt)),
                np.full(3, cfg.gyro_bias_walk * math.sqrt(dt)),
            ]
        )
        b0 = rng.standard_normal(6)
        self.accel_bias = b0[:3] * cfg.accel_bias
        self.gyro_bias = b0[3:] * cfg.gyro_bias

    def sample(self, truth: VehicleState) -> ImuSample:
        """Measure the true state; advances the bias random walk by one sample."""
        w = self._draw.next() * self._scale
        f = truth.f_b + self.accel_bias + w[0:3]
        g = truth.omega_b + self.gyro_bias + w[3:6]
        self.accel_bias = self.accel_bias + w[6:9]
        self.gyro_bias = self.gyro_bias + w[9:12]
        return ImuSample(truth.t, f, g)


class Gps:
    """GPS fixes with white noise and first-order Gauss–Markov drift (exact discretisation)."""

    def __init__(self, cfg: GpsConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        dt = 1.0 / cfg.rate_hz
        self._phi = math.exp(-dt / cfg.drift_tau)
        sd = np.array([cfg.drift_h, cfg.drift_h, cfg.drift_v])
        # d ← φ d + σ_d √(1−φ²) w keeps the drift's variance at σ_d² in steady state.
        self._drift_scale = sd * math.sqrt(1.0 - self._phi**2)
        self._noise_scale = np.array([cfg.noise_h, cfg.noise_h, cfg.noise_v])
        self._draw = _NormalBlock(rng, 9)
        self.drift = rng.standard_normal(3) * sd  # start in steady state

    def sample(self, truth: VehicleState) -> GpsSample:
        """One fix of the true state."""
        w = self._draw.next()
        self.drift = self._phi * self.drift + self._drift_scale * w[0:3]
        p = truth.p_w + self.drift + self._noise_scale * w[3:6]
        v = truth.v_w + self.cfg.vel_noise * w[6:9]
        sigma_p = math.hypot(self.cfg.noise_h, self.cfg.drift_h)
        return GpsSample(truth.t, p, v, sigma_p, self.cfg.vel_noise)
