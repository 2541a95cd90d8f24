"""Onboard attitude estimator (AHRS) running on the simulated IMU."""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from landsim.core.config import param
from landsim.core.messages import AttitudeEstimate
from landsim.core.rotations import euler_to_quat, wrap_pi


@dataclass(frozen=True, slots=True)
class ImuNoise:
    """What the AHRS believes of its IMU (the datasheet figures it was configured with), for its reported σ.

    Attributes:
        accel_noise: accelerometer white noise density (m/s²/√Hz).
        gyro_noise: gyro white noise density (rad/s/√Hz).
        accel_bias: 1-σ accelerometer bias per axis (m/s²).
    """

    accel_noise: float
    gyro_noise: float
    accel_bias: float


@dataclass(frozen=True, slots=True)
class AhrsConfig:
    """Mahony complementary filter gains.

    Attributes:
        kp_acc: proportional gain of the gravity-direction correction (rad/s per rad of tilt error).
        ki_acc: integral gain that estimates the gyro bias (rad/s² per rad).
        kp_heading: proportional gain of the compass heading correction (rad/s per rad).
        ki_heading: integral gain for the yaw-gyro bias (rad/s² per rad).
        accel_gate: the gravity correction is skipped while | |f| − g | exceeds this fraction of g (manoeuvres).
        tilt_floor: unmodelled tilt error added in quadrature to the reported tilt σ (rad).
        accel_lp_tau_s: time constant (s) of the manoeuvre compensation's low-pass. The acceleration the caller
            gives (`correct`'s ``a_w``, from the navigation filter's velocity: it steps at every GPS fix) is
            low-passed, and so is the specific force in world axes, by the same filter: their difference, the
            gravity the correction aligns with, then has no lag in a manoeuvre (ArduPilot's DCM compares the two
            over the same GPS interval for the same reason). Filtering the acceleration alone (τ = 0.15 s) leant the
            AHRS by τ ȧ/g toward every change of acceleration.
        lean_per_accel: reported manoeuvre lean of a compensated AHRS, as a fraction of a_h/g, added in quadrature
            to the reported σ: what the compensation misses (the navigation filter's velocity lags, and between GPS
            fixes it carries the AHRS's own tilt error). Measured in closed loop (per axis, all phases, 6 seeds of
            the 10 m/s gale and 3 each of 5 m/s wind and night), the tilt error is 0.29–0.38° at every a_h up to
            0.4 g (0.30–0.32° RMS), against 1.32° in the gale and 0.42° in wind and at night with the acceleration
            alone filtered and a level start in the wind; above the static part that is ≤ 0.015 a_h/g. 0.02 kept
            the pad-relative filter's position NEES in band in the gale (93 % of the time, 50 seeds; 79 % with
            0.06). Without a compensation (`correct` given no acceleration) the filter aligns with the specific
            force, and the lean is a_h/g itself. a_h is the horizontal part of the measured specific force, held at
            its peak and released with the correction's time constant 1/k_p, over which a lean decays after the
            manoeuvre.
    """

    kp_acc: float = param(0.5, lo=1e-3, hi=10.0, unit="rad/s per rad", doc="gravity-direction correction gain")
    ki_acc: float = param(0.06, lo=0.0, hi=10.0, unit="rad/s² per rad", doc="gyro-bias integral gain (k_p²/4: critically damped)")
    kp_heading: float = param(0.3, lo=1e-3, hi=10.0, unit="rad/s per rad", doc="compass heading correction gain")
    ki_heading: float = param(0.02, lo=0.0, hi=10.0, unit="rad/s² per rad", doc="yaw-gyro bias integral gain")
    accel_gate: float = param(0.05, lo=0.0, hi=1.0, doc="skip the gravity correction while | |f| − g | exceeds this fraction of g")
    tilt_floor: float = param(math.radians(0.2), lo=0.0, hi=0.2, unit="rad", doc="unmodelled tilt error in the reported σ")
    accel_lp_tau_s: float = param(0.3, lo=0.0, hi=5.0, unit="s", doc="low-pass of the manoeuvre compensation, on the acceleration and the world-frame specific force alike")
    lean_per_accel: float = param(0.02, lo=0.0, hi=2.0, doc="reported manoeuvre lean as a fraction of a_horizontal/g")


class Ahrs:
    """Mahony attitude filter (Mahony, Hamel & Pflimlin 2008) on the simulated IMU and compass.

    The quaternion is integrated from bias-corrected gyro rates plus a correction that turns the estimated "up"
    direction toward the measured specific force (valid when the vehicle is not accelerating) and the estimated
    heading toward the compass. It runs in scalar Python floats: it is called at the IMU rate inside the loop.

    Args:
        cfg: gains.
        imu: the IMU's error model as configured onboard, used for the reported σ.
        compass_noise: compass white noise σ (rad), used for the reported yaw σ.
        q0: initial attitude guess ``[w, x, y, z]``.
        gravity: local gravity (m/s²).

    Attributes:
        q_wb: current attitude estimate body→world ``[w, x, y, z]``, floats.
        omega_b: current bias-corrected body rates (rad/s), floats.
    """

    def __init__(
        self,
        cfg: AhrsConfig,
        imu: ImuNoise,
        compass_noise: float,
        q0: np.ndarray | None = None,
        gravity: float = 9.80665,
    ) -> None:
        self.cfg = cfg
        self.g = gravity
        w, x, y, z = (1.0, 0.0, 0.0, 0.0) if q0 is None else (float(v) for v in q0)
        # The current estimate as plain attributes, not properties: the controller reads them on every IMU sample.
        self.q_wb = [w, x, y, z]
        self._b = [0.0, 0.0, 0.0]
        self.omega_b = [0.0, 0.0, 0.0]
        self._t = 0.0
        self._yaw_err = 0.0
        self._corr = (0.0, 0.0, 0.0)
        # The compensation's low-passed world-frame specific force and acceleration (m/s², NED), see accel_lp_tau_s.
        self._f_lp = (0.0, 0.0, -gravity)
        self._a_lp = (0.0, 0.0, 0.0)
        self._lp_dt, self._lp_k = 0.0, 1.0  # the low-pass factor dt/(τ + dt), for the last dt
        na, ng = imu.accel_noise, imu.gyro_noise
        # Steady-state σ of a first-order complementary filter with gain k: measurement noise passes as k N²/2,
        # gyro noise integrates as N_g²/(2k); an accelerometer bias b tilts the estimate by b/g, unobservably.
        var_tilt = cfg.kp_acc * (na / gravity) ** 2 / 2 + ng**2 / (2 * cfg.kp_acc) + (imu.accel_bias / gravity) ** 2
        self._var_tilt0 = var_tilt + cfg.tilt_floor**2
        self._tilt_sigma = math.sqrt(self._var_tilt0)
        self._a_env = 0.0  # peak-held horizontal manoeuvre acceleration (m/s²) for the reported σ
        self._decay_dt, self._decay = 0.0, 1.0  # its release factor exp(−k_p dt), for the last dt
        # Heading σ of the same complementary filter on the compass (k N²/2) and the gyro (N_g²/2k).
        self._yaw_sigma = math.sqrt(cfg.kp_heading * compass_noise**2 / 2 + ng**2 / (2 * cfg.kp_heading))

    def initialise(self, f_b: Sequence[float], yaw: float) -> None:
        """Level from one specific-force sample (m/s²) at rest and take the compass heading (rad), as autopilots do
        before take-off: f_b = −g (−sin θ, sin φ cos θ, cos φ cos θ)."""
        fx, fy, fz = f_b[0], f_b[1], f_b[2]
        roll = math.atan2(-fy, -fz)
        pitch = math.atan2(fx, math.sqrt(fy * fy + fz * fz))
        self.q_wb = [float(v) for v in euler_to_quat(roll, pitch, yaw)]
        self._yaw_err = 0.0

    def update_imu(self, t: float, omega_b: Sequence[float], dt: float) -> None:
        """Propagate over ``dt`` (s) with one gyro sample (rad/s): q̇ = ½ q ⊗ (0, ω − b + ω_corr)."""
        bx, by, bz = self._b
        gx, gy, gz = omega_b[0] - bx, omega_b[1] - by, omega_b[2] - bz
        kx, ky, kz = self._corr
        cx, cy, cz = gx + kx, gy + ky, gz + kz
        w, x, y, z = self.q_wb
        h = 0.5 * dt
        w, x, y, z = (
            w - h * (x * cx + y * cy + z * cz),
            x + h * (w * cx + y * cz - z * cy),
            y + h * (w * cy - x * cz + z * cx),
            z + h * (w * cz + x * cy - y * cx),
        )
        n = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
        self.q_wb = [w * n, x * n, y * n, z * n]
        self.omega_b = [gx, gy, gz]
        self._t = t

    def correct(self, f_b: Sequence[float], dt: float, a_w: Sequence[float] | None = None) -> None:
        """Mahony correction from the mean specific force (m/s², body) over the last ``dt`` (s) and the last compass
        error. The correction rate it sets is applied by the following gyro updates: the correction's bandwidth
        (k_p ≈ 0.5 rad/s) is far below this rate, so it need not run on every gyro sample.

        ``a_w`` is the vehicle's acceleration (m/s², NED) from the navigation filter: subtracting it leaves gravity
        alone in the measurement, f_w − a_w = −g_w, so manoeuvres do not pull the tilt toward the thrust. Both are
        low-passed alike first (``accel_lp_tau_s``): f̄_w ← f̄_w + k (R_wb f_b − f̄_w), ā ← ā + k (a_w − ā),
        k = dt/(τ + dt), and the correction aligns with R_bw (f̄_w − ā).
        None: no compensation (the tilt then leans toward the acceleration by a_h/g, and the reported σ says so).
        """
        cfg = self.cfg
        w, x, y, z = self.q_wb
        bx, by, bz = self._b
        # R_wb = R(q): its first two rows r0, r1 and, world down in body axes, d = R_wbᵀ (0, 0, 1), its third.
        r00, r01, r02 = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
        r10, r11, r12 = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
        dx, dy, dz = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
        f0, f1, f2 = f_b[0], f_b[1], f_b[2]
        fw0, fw1 = r00 * f0 + r01 * f1 + r02 * f2, r10 * f0 + r11 * f1 + r12 * f2  # R_wb f_b, horizontal
        if a_w is None:
            fx, fy, fz = f0, f1, f2
        else:
            if dt != self._lp_dt:
                self._lp_dt, self._lp_k = dt, dt / (cfg.accel_lp_tau_s + dt)
            k = self._lp_k
            (p0, p1, p2), (q0, q1, q2) = self._f_lp, self._a_lp
            # f̄_w ← f̄_w + k (R_wb f_b − f̄_w),  ā ← ā + k (a_w − ā)
            p0 += k * (fw0 - p0)
            p1 += k * (fw1 - p1)
            p2 += k * (dx * f0 + dy * f1 + dz * f2 - p2)
            q0 += k * (a_w[0] - q0)
            q1 += k * (a_w[1] - q1)
            q2 += k * (a_w[2] - q2)
            self._f_lp, self._a_lp = (p0, p1, p2), (q0, q1, q2)
            # R_bw (f̄_w − ā), with R_bw = R(q)ᵀ
            e0, e1, e2 = p0 - q0, p1 - q1, p2 - q2
            fx = r00 * e0 + r10 * e1 + dx * e2
            fy = r01 * e0 + r11 * e1 + dy * e2
            fz = r02 * e0 + r12 * e1 + dz * e2
        fn = math.sqrt(fx * fx + fy * fy + fz * fz)
        # Reported σ: the static part ⊕ the manoeuvre lean, from the horizontal part of R_wb f_b (the horizontal
        # acceleration, since gravity has none), peak-held and released with the correction's time constant 1/k_p.
        a_h = math.hypot(fw0, fw1)
        if dt != self._decay_dt:
            self._decay_dt, self._decay = dt, math.exp(-cfg.kp_acc * dt)
        env = self._a_env * self._decay
        self._a_env = env = a_h if a_h > env else env
        lean = (cfg.lean_per_accel if a_w is not None else 1.0) * env / self.g
        self._tilt_sigma = math.sqrt(self._var_tilt0 + lean * lean)
        ex = ey = ez = 0.0
        if fn > 1e-6 and abs(fn - self.g) < cfg.accel_gate * self.g:
            # Estimated "up" in body axes: u = R_wbᵀ (0, 0, −1) = −d; the compensated specific force points up.
            ux, uy, uz = -dx, -dy, -dz
            ax, ay, az = fx / fn, fy / fn, fz / fn
            # e = a × u: the rotation that brings the estimate toward the measurement.
            ex, ey, ez = ay * uz - az * uy, az * ux - ax * uz, ax * uy - ay * ux
            # ḃ = −k_i e
            bx -= cfg.ki_acc * ex * dt
            by -= cfg.ki_acc * ey * dt
            bz -= cfg.ki_acc * ez * dt
        # Heading correction about world down (d, in body axes).
        eh = self._yaw_err
        bi = cfg.ki_heading * eh * dt
        self._b = [bx - bi * dx, by - bi * dy, bz - bi * dz]
        kh = cfg.kp_heading * eh
        # ω_corr = k_p e + k_h e_ψ d
        self._corr = (cfg.kp_acc * ex + kh * dx, cfg.kp_acc * ey + kh * dy, cfg.kp_acc * ez + kh * dz)

    def update_heading(self, yaw_meas: float) -> None:
        """Take a compass heading (rad); its error enters the next `correct`."""
        w, x, y, z = self.q_wb
        yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        self._yaw_err = wrap_pi(yaw_meas - yaw)

    def estimate(self) -> AttitudeEstimate:
        """The current estimate as a typed record."""
        return AttitudeEstimate(self._t, np.array(self.q_wb), np.array(self.omega_b), self._tilt_sigma, self._yaw_sigma)
