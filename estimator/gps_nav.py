"""GPS/IMU navigation in the world frame: position and velocity, one 2-state Kalman filter per NED axis.

Predict with the accelerometer turned into the world frame by the AHRS attitude; update with GPS position and
velocity. The axes decouple once the acceleration is an input, so each axis is a tiny filter whose algebra is written
out in scalar floats: it runs at the control rate inside the loop, where numpy's per-call overhead would dominate.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from landsim.core.messages import GpsSample


@dataclass(frozen=True, slots=True)
class GpsNavConfig:
    """Process and measurement noise of the GPS/IMU filter.

    Attributes:
        accel_noise: world-acceleration input noise density (m/s²/√Hz): accelerometer noise, bias and attitude error.
        gps_pos_sigma: GPS position measurement σ horizontal (m): the receiver's white noise only; the slow drift is
            not observable without another position source, so it passes into the estimate, as on a real vehicle.
        gps_alt_sigma: GPS vertical σ (m).
        gps_vel_sigma: GPS velocity σ (m/s).
    """

    accel_noise: float = 0.2
    gps_pos_sigma: float = 0.3
    gps_alt_sigma: float = 0.5
    gps_vel_sigma: float = 0.1


@dataclass(frozen=True, slots=True)
class NavState:
    """World-frame navigation estimate: position (m), velocity (m/s) NED, shape (3,) each, and position σ (m)."""

    t: float
    p_w: np.ndarray
    v_w: np.ndarray
    sigma_p: np.ndarray


class GpsNav:
    """Three independent [p, v] Kalman filters driven by the world-frame specific force plus gravity.

    Args:
        cfg: noise settings.
        gravity: local gravity (m/s²).
        p0, v0: initial estimate (m, m/s), e.g. the first GPS fix.
    """

    def __init__(self, cfg: GpsNavConfig, gravity: float, p0: Sequence[float], v0: Sequence[float]) -> None:
        self.cfg = cfg
        self.g = gravity
        self.p = [float(v) for v in p0]
        self.v = [float(v) for v in v0]
        sp = [cfg.gps_pos_sigma, cfg.gps_pos_sigma, cfg.gps_alt_sigma]
        # Per axis covariance [[P00, P01], [P01, P11]] stored as three floats.
        self.P = [[s * s, 0.0, cfg.gps_vel_sigma**2] for s in sp]
        self._r_pos = [s * s for s in sp]
        self._r_vel = cfg.gps_vel_sigma**2
        self._q_dt = math.nan  # the step that the process noise `_q` (per axis Q00, Q01, Q11) was computed for
        self._q = (0.0, 0.0, 0.0)
        self.t = 0.0

    def predict(self, t: float, f_b: Sequence[float], q_wb: Sequence[float], dt: float) -> None:
        """Propagate by ``dt`` (s) with the mean specific force (body, m/s²) and the AHRS attitude ``[w, x, y, z]``.

        The three axes written out, not looped: this runs at the outer rate, where a loop's indexing costs as much as
        the arithmetic.
        """
        w, x, y, z = q_wb
        fx, fy, fz = f_b
        # a_w = R_wb f_b + g_w
        ax = (1 - 2 * (y * y + z * z)) * fx + 2 * (x * y - w * z) * fy + 2 * (x * z + w * y) * fz
        ay = 2 * (x * y + w * z) * fx + (1 - 2 * (x * x + z * z)) * fy + 2 * (y * z - w * x) * fz
        az = 2 * (x * z - w * y) * fx + 2 * (y * z + w * x) * fy + (1 - 2 * (x * x + y * y)) * fz + self.g
        if dt != self._q_dt:  # Q depends on dt alone, which the loop keeps fixed: computed once
            q = self.cfg.accel_noise**2  # continuous white-acceleration density (m²/s³)
            self._q, self._q_dt = (q * dt**3 / 3, q * dt**2 / 2, q * dt), dt
        q00, q01, q11 = self._q
        # x = F x + B a, with F = [[1, dt], [0, 1]], B = [dt²/2, dt]; P = F P Fᵀ + Q (per axis)
        (px, py, pz), (vx, vy, vz) = self.p, self.v
        self.p = [px + (vx * dt + 0.5 * ax * dt * dt), py + (vy * dt + 0.5 * ay * dt * dt), pz + (vz * dt + 0.5 * az * dt * dt)]
        self.v = [vx + ax * dt, vy + ay * dt, vz + az * dt]
        (P00, P01, P11), (Q00, Q01, Q11), (R00, R01, R11) = self.P
        self.P = [[P00 + 2 * dt * P01 + dt * dt * P11 + q00, P01 + dt * P11 + q01, P11 + q11],
                  [Q00 + 2 * dt * Q01 + dt * dt * Q11 + q00, Q01 + dt * Q11 + q01, Q11 + q11],
                  [R00 + 2 * dt * R01 + dt * dt * R11 + q00, R01 + dt * R11 + q01, R11 + q11]]
        self.t = t

    def update_gps(self, fix: GpsSample) -> None:
        """Sequential scalar updates with the fix's position, then velocity, per axis."""
        pw, vw = fix.p_w.tolist(), fix.v_w.tolist()  # floats: indexing the arrays per axis costs more than the update
        for i in range(3):
            P00, P01, P11 = self.P[i]
            # Position: H = [1, 0]; S = P00 + R; K = P Hᵀ / S
            r = self._r_pos[i]
            s = P00 + r
            k0, k1 = P00 / s, P01 / s
            y = pw[i] - self.p[i]
            self.p[i] += k0 * y
            self.v[i] += k1 * y
            # P = (I − K H) P
            P00, P01, P11 = (1 - k0) * P00, (1 - k0) * P01, P11 - k1 * P01
            # Velocity: H = [0, 1]
            s = P11 + self._r_vel
            k0, k1 = P01 / s, P11 / s
            y = vw[i] - self.v[i]
            self.p[i] += k0 * y
            self.v[i] += k1 * y
            self.P[i] = [P00 - k0 * P01, (1 - k1) * P01, (1 - k1) * P11]

    def state(self) -> NavState:
        """The current estimate as a typed record."""
        return NavState(self.t, np.array(self.p), np.array(self.v), np.array([math.sqrt(P[0]) for P in self.P]))
