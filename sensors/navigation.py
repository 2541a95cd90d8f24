"""Onboard sensors: IMU and GPS, computed from the true state with seeded noise.

These classes sit exactly on the truth boundary: they read `VehicleState` and emit `ImuSample` / `GpsSample`.
Everything downstream (estimator, guidance, control) sees only those samples.

Noise is drawn in blocks from each sensor's own `numpy.random.Generator`, so that one draw serves many steps
(a per-sample `standard_normal(3)` call costs more than the rest of the sensor model).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from landsim.core.config import param
from landsim.core.messages import GpsSample, HeadingSample, ImuSample
from landsim.core.rotations import wrap_pi
from landsim.vehicle.state import VehicleState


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

    rate_hz: float = param(200.0, lo=50.0, hi=2000.0, unit="Hz", doc="sample rate; the attitude and rate loops run on each sample")
    # MPU-6000 datasheet 0.004 (400 µg/√Hz); ×2.5 for frame vibration
    accel_noise: float = param(0.01, lo=0.0, hi=1.0, unit="m/s²/√Hz", doc="accelerometer white noise density")
    # ICM-20689 datasheet 0.004 °/s/√Hz; ×2.5 for vibration
    gyro_noise: float = param(math.radians(0.01), lo=0.0, hi=0.1, unit="rad/s/√Hz", doc="gyro white noise density")
    accel_bias: float = param(0.05, lo=0.0, hi=2.0, unit="m/s²", doc="1-σ initial accelerometer bias per axis")
    # Residual after the pre-flight gyro calibration every autopilot runs at rest (turn-on bias is ~0.5 °/s).
    gyro_bias: float = param(math.radians(0.05), lo=0.0, hi=0.5, unit="rad/s", doc="1-σ initial gyro bias per axis")
    accel_bias_walk: float = param(1.0e-4, lo=0.0, hi=0.1, unit="m/s³/√Hz", doc="accelerometer bias random walk")
    gyro_bias_walk: float = param(math.radians(0.002), lo=0.0, hi=0.01, unit="rad/s²/√Hz", doc="gyro bias random walk")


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

    rate_hz: float = param(5.0, lo=1.0, hi=50.0, unit="Hz", doc="fix rate")
    noise_h: float = param(0.15, lo=0.0, hi=20.0, unit="m", doc="horizontal white noise 1-σ")
    noise_v: float = param(0.3, lo=0.0, hi=20.0, unit="m", doc="vertical white noise 1-σ")
    drift_h: float = param(0.6, lo=0.0, hi=20.0, unit="m", doc="horizontal drift steady-state 1-σ per axis")
    drift_v: float = param(1.0, lo=0.0, hi=20.0, unit="m", doc="vertical drift steady-state 1-σ")
    drift_tau: float = param(60.0, lo=1.0, hi=3600.0, unit="s", doc="drift correlation time")
    vel_noise: float = param(0.05, lo=0.0, hi=5.0, unit="m/s", doc="velocity white noise 1-σ")


_BLOCK = 4096




class _NormalBlock:
    """Standard-normal draws of a fixed width, served row by row (as Python floats) from a pre-drawn block."""

    def __init__(self, rng: np.random.Generator, width: int, scale: np.ndarray | None = None) -> None:
        self._rng, self._width = rng, width
        self._scale = np.ones(width) if scale is None else scale
        self._buf: list[list[float]] = []
        self._i = 0

    def next(self) -> list[float]:
        if self._i >= len(self._buf):
            self._buf = (self._rng.standard_normal((_BLOCK, self._width)) * self._scale).tolist()
            self._i = 0
        row = self._buf[self._i]
        self._i += 1
        return row


class Imu:
    """Accelerometer and gyro from the true specific force and body rates.

    Discrete model at rate 1/Δt: ``y = x + b + n``, ``n ~ N(0, σ_n²/Δt)``, ``b ← b + σ_b √Δt w``; with scale-factor
    errors ``s`` (per axis, `landsim.faults.calibration`) ``y = (1 + s) x + b + n``.

    The noise is drawn a block of samples at a time, and the bias random walk is integrated over the block at once
    (`np.cumsum` adds in sequence, exactly as the per-sample update would), so a sample only adds two terms.
    """

    def __init__(self, cfg: ImuConfig, rng: np.random.Generator,
                 scale_factor: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        self.cfg = cfg
        #: 1 + s per accelerometer and gyro axis, or None for ideal scale factors (the fast path).
        self._k = None
        if scale_factor is not None and (np.any(scale_factor[0]) or np.any(scale_factor[1])):
            self._k = tuple((1.0 + np.concatenate([scale_factor[0], scale_factor[1]])).tolist())
        dt = 1.0 / cfg.rate_hz
        # Each scale maps one unit normal to the discrete-time standard deviation of its term.
        self._scale = np.concatenate(
            [
                np.full(3, cfg.accel_noise / math.sqrt(dt)),
                np.full(3, cfg.gyro_noise / math.sqrt(dt)),
                np.full(3, cfg.accel_bias_walk * math.sqrt(dt)),
                np.full(3, cfg.gyro_bias_walk * math.sqrt(dt)),
            ]
        )
        self._rng = rng
        b0 = rng.standard_normal(6)
        self._b_next = np.concatenate([b0[:3] * cfg.accel_bias, b0[3:] * cfg.gyro_bias])  # bias after the block
        # One row per sample: accelerometer and gyro noise, then the accelerometer and gyro bias it sees.
        self._rows: list[list[float]] = []
        self._i = 0

    def _draw_block(self) -> None:
        w = self._rng.standard_normal((_BLOCK, 12)) * self._scale
        b = np.cumsum(np.vstack([self._b_next, w[:, 6:]]), axis=0)  # b_k = b_0 + Σ_{i<k} σ_b √Δt w_i
        self._b_next = b[-1]
        self._rows = np.hstack([w[:, :6], b[:-1]]).tolist()
        self._i = 0

    def _bias(self) -> np.ndarray:
        """Bias (accelerometer, gyro) the next sample sees: truth."""
        return np.array(self._rows[self._i][6:]) if self._i < len(self._rows) else self._b_next.copy()

    @property
    def accel_bias(self) -> np.ndarray:
        """Current accelerometer bias (m/s²), truth."""
        return self._bias()[:3]

    @property
    def gyro_bias(self) -> np.ndarray:
        """Current gyro bias (rad/s), truth."""
        return self._bias()[3:]

    def sample(self, t: float, f_b: Sequence[float], omega_b: Sequence[float]) -> ImuSample:
        """Measure the true specific force (m/s²) and body rates (rad/s) at time ``t`` (s): ``y = x + b + n``.

        Scalar floats: this runs at the IMU rate.
        """
        if self._i >= len(self._rows):
            self._draw_block()
        na0, na1, na2, ng0, ng1, ng2, ba0, ba1, ba2, bg0, bg1, bg2 = self._rows[self._i]
        self._i += 1
        fx, fy, fz = f_b
        p, q, r = omega_b
        k = self._k
        if k is not None:
            fx, fy, fz, p, q, r = fx * k[0], fy * k[1], fz * k[2], p * k[3], q * k[4], r * k[5]
        return ImuSample(t, (fx + ba0 + na0, fy + ba1 + na1, fz + ba2 + na2), (p + bg0 + ng0, q + bg1 + ng1, r + bg2 + ng2))


class Gps:
    """GPS fixes with white noise and first-order Gauss–Markov drift (exact discretisation)."""

    def __init__(self, cfg: GpsConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        dt = 1.0 / cfg.rate_hz
        self._phi = math.exp(-dt / cfg.drift_tau)
        sd = np.array([cfg.drift_h, cfg.drift_h, cfg.drift_v])
        # d ← φ d + σ_d √(1−φ²) w keeps the drift's variance at σ_d² in steady state.
        self._drift_scale = tuple((sd * math.sqrt(1.0 - self._phi**2)).tolist())
        self._noise_scale = (cfg.noise_h, cfg.noise_h, cfg.noise_v)
        self._sigma_p = math.hypot(cfg.noise_h, cfg.drift_h)  # the reported horizontal accuracy (m)
        self._draw = _NormalBlock(rng, 9)
        self.drift = rng.standard_normal(3) * sd  # start in steady state

    def sample(self, truth: VehicleState) -> GpsSample:
        """One fix of the true state.

        In scalar floats, per axis: numpy's per-call overhead on 3-vectors cost more than the model (the operations
        and their order are those of the vector form, so the fix is the same to the bit).
        """
        w0, w1, w2, w3, w4, w5, w6, w7, w8 = self._draw.next()
        phi = self._phi
        (s0, s1, s2), (n0, n1, n2) = self._drift_scale, self._noise_scale
        d0, d1, d2 = self.drift.tolist()
        d0, d1, d2 = phi * d0 + s0 * w0, phi * d1 + s1 * w1, phi * d2 + s2 * w2
        self.drift = np.array((d0, d1, d2))
        (p0, p1, p2), (v0, v1, v2) = truth.p_w.tolist(), truth.v_w.tolist()
        vn = self.cfg.vel_noise
        p = np.array((p0 + d0 + n0 * w3, p1 + d1 + n1 * w4, p2 + d2 + n2 * w5))
        v = np.array((v0 + vn * w6, v1 + vn * w7, v2 + vn * w8))
        return GpsSample(truth.t, p, v, self._sigma_p, vn)


@dataclass(frozen=True, slots=True)
class CompassConfig:
    """Compass (magnetometer heading) error model.

    Attributes:
        rate_hz: sample rate (Hz).
        noise: white heading noise 1-σ (rad).
        bias: 1-σ of the constant heading offset (declination error, hard-iron residue) drawn per trial (rad).
    """

    rate_hz: float = param(50.0, lo=1.0, hi=200.0, unit="Hz", doc="heading rate")
    noise: float = param(math.radians(1.0), lo=0.0, hi=0.5, unit="rad", doc="white heading noise 1-σ")
    bias: float = param(math.radians(2.0), lo=0.0, hi=0.5, unit="rad", doc="1-σ constant heading offset drawn per trial")


class Compass:
    """Heading from the true attitude plus a constant offset and white noise.

    The offset is why the pad-relative yaw is an estimator state: the AHRS heading is not the pad's.
    """

    def __init__(self, cfg: CompassConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.bias = float(rng.standard_normal()) * cfg.bias
        self._draw = _NormalBlock(rng, 1)

    def sample(self, t: float, true_yaw: float) -> HeadingSample:
        """Heading at time ``t`` (s) for the true yaw (rad)."""
        yaw = true_yaw + self.bias + self.cfg.noise * self._draw.next()[0]
        return HeadingSample(t, wrap_pi(yaw))
