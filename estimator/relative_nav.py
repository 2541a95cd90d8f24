"""IMU–vision relative navigation of the vehicle with respect to the target pad (error-state Kalman filter).

The filter estimates the body position and velocity in the pad frame ``l`` (docs/frames.md: NED rotated by the pad yaw,
origin at the pad centre on the pad surface), the accelerometer bias, a small attitude correction of the onboard
AHRS in the pad frame (its third component is the relative-yaw correction) and the GPS's slow Gauss–Markov drift.

State (15), nominal ``x`` and error ``δx`` share the layout::

    p_l (3)  body position in the pad frame (m)
    v_l (3)  body velocity in the pad frame (m/s)
    b_a (3)  accelerometer bias in the body frame (m/s²): f_meas = f_true + b_a + n
    θ   (3)  AHRS correction in the pad frame (rad): R_l_b = exp([θ]×) R_l_w R_w_b(AHRS); θ_z is the relative yaw error
    d_w (3)  GPS position drift in world NED (m): p_gps = p_w + d_w + n
    c  (12)  only with a calibration budget: the consider states (see "Calibration is budgeted" below)

Why this design:

- The AHRS supplies the attitude, so the filter is linear in the error state: an error-state filter whose nominal
  state is propagated nonlinearly and whose error state is injected into it after every update (so it is always zero
  between updates and is never propagated). It does its own algebra rather than filterpy's ``KalmanFilter``, which
  holds a full state: it would propagate a zero error state, and its update would factor S = H P Hᵀ + R again after
  the NIS gate has (``_kalman_update`` reuses the gate's solve for the gain).
- The filter steps at ``filter_rate_hz`` (50 Hz, the outer control rate), not at the IMU rate, as PX4's EKF2 does:
  between two steps the IMU samples are accumulated in the pad frame with the AHRS attitude of each sample (the
  delta-velocity ∑ R_lb f dt and delta-position ∑ (u dt + ½ R_lb f dt²), `predict_imu`), so the nominal state is
  integrated as finely as the IMU samples it; the covariance is propagated once per step with the transition of the
  whole interval (F over T with the interval's mean specific force, `_predict`). Steps fall on a grid of whole
  multiples of 1/filter_rate_hz, so camera captures and GPS fixes at multiples of the step are fused at their times
  exactly; a measurement between two steps is fused on the nearest step with its model evaluated at its own time
  (the position moved by v δt, the AHRS attitude of that IMU sample).
- The AHRS's tilt and yaw errors are modelled as first-order Gauss–Markov processes whose σ is what the AHRS
  reports (``tilt_sigma``, ``yaw_sigma``) plus, in quadrature, what it does not report (config): a tilt error of
  1° is a 0.17 m/s² horizontal acceleration error, far above the accelerometer noise. The reported tilt σ grows in
  manoeuvres (the Mahony AHRS leans toward the acceleration its compensation misses, `estimator.ahrs`), and the
  tilt state's variance follows it at once: Var θ_k = φ² σ_{k−1}² + Q_k = σ_k², i.e. Q_k = σ_k² − φ² σ_{k−1}²
  while σ rises, and the stationary Q = σ² (1 − φ²) while it falls. A constant σ large enough for the hard
  manoeuvres (3° was used) let the tilt wander ~2° a second in calm flight, where the AHRS error moves ~0.3°: the
  filter was then overconfident at long range and conservative near the ground.
- Vision measures the body position p_pad_cam − R_pad_b lever_b and, through R_pad_b = R_pad_cam R_bcᵀ, the attitude
  correction θ (its z component is the relative yaw); the solver's [δθ, δp] covariance is mapped onto both.
- A gravity-aided fix (`vision.pose.gravity_aided`) took the AHRS tilt as a prior, so its error carries the AHRS
  tilt error times the solution's tilt–position coupling (≈ h per rad laterally, weighted by the prior's share):
  an error correlated in time, and with the filter's own θ. The fix brings the prior's information
  (``VisionFix.tilt_prior_info``), and the filter models that share through θ (H gets its ∂z/∂θ block, R keeps
  only the pixels' part of the solver's covariance, `_vision_model`) instead of averaging it as white noise.
- GPS noise is not white: its drift (σ ≈ 0.6 m per horizontal axis, τ ≈ 60 s) is a state, so once the pad is seen the
  vision fixes observe the drift and the GPS no longer pulls the pad-relative solution toward its bias.
- Vision fixes arrive late (latency, default 50 ms in the simulator). Every measurement is fused at the time it was
  taken: the filter keeps a short history of (state, covariance, input) records, one per step and per measurement,
  rewinds to the capture time, fuses, and re-propagates through the stored steps (accumulated IMU intervals) and
  later measurements (``_fuse_at``): with 50 ms of latency that is two or three steps per fix.
- Near the pad the pose fixes stop (below ~2 m for the default pad too few markers are in view for a pose), but the
  markers still in view are information: with `update_bearings` the filter predicts each known marker's pixel from its
  own state (camera pose from p, the corrected attitude exp([θ]×) R_AHRS, the mount R_bc and the lever arm),
  associates it with the nearest blob inside a Mahalanobis gate on the predicted pixel covariance H P Hᵀ + σ² I
  (dropping ambiguous pairs), and fuses the associated pixels directly (a tightly coupled update, 2 rows per marker, H
  over [p, θ]; `_bearing_update_now`). It runs only in vision mode below ``bearing_below_m`` (by default 1.5 times the
  height at which the whole pad fits the frame), so the pose fixes start it and a lost pad stops it (no association
  passes the gate, the vision timeout runs out). A frame with one associated marker leaves the height and its rate
  alone (Schmidt: their gain rows are 0): one bearing sees the height only through the marker's offset from the
  axis, which near the axis is known no better than the position, and that update's height part is biased
  (E[H_z(x̂) y] ∝ f² σ_X²/Z³); two or more markers give it through their separation.
- Calibration is budgeted, not estimated. The onboard camera calibration (mount rotation, lever arm, focal length,
  principal point) and the pad survey (centre, heading) are off the truth by errors that persist for the whole
  flight: white noise added to R would be averaged down by every fix although the error does not average out. With
  ``calib`` (the onboard configuration's stated σ, `CalibrationSigma`; never the truth's drawn values) the filter
  carries them as 12 Schmidt–Kalman consider states ``c`` (belief minus truth: δφ (3, camera frame), δl (3, body),
  δf/f, δc (2, px), δp_pad (2, world N/E), δψ_pad), constant, with prior P_cc = diag(σ²). Every measurement model has
  their columns (a fix: `_vision_model`, through the solver's sensitivity ``VisionFix.intrinsics_jac`` for the
  intrinsics; a marker bearing: `marker_calib_jac`; GPS: the pad survey, `_gps_survey_jac`), so S and P carry their
  share and its correlation in time, but the gain's rows for ``c`` are zero: the states are never updated, their
  nominal stays 0 and P_cc its prior (the Joseph form keeps P exact for that gain). Why not estimate them: over a
  30 s landing a mount error and an AHRS tilt error, or a focal error and the height, are nearly indistinguishable;
  an estimate would rest on linearisation and on the AHRS model, and an over-confident calibration is exactly the
  failure being budgeted. The cost is accuracy the filter does not gain, never consistency it loses. The pad
  survey's heading error is also added in quadrature to the relative-yaw σ (θ_z is the yaw relative to the
  surveyed frame). Not budgeted: the IMU scale factors (0.2 % of the specific force, a slowly varying bias the
  accelerometer-bias state takes; the gyro's is the AHRS's unreported error). Without ``calib`` (or all σ = 0, the
  onboard calibration taken as exact) the filter has its 15 states and nothing changes.
- Outliers are rejected by NIS gating: NIS = yᵀ S⁻¹ y ~ χ²_m for a consistent filter, gated at ``nis_gate_prob``.
- Navigation starts on GPS (mode ``"gps"``). The first accepted vision fix is the explicit hand-over to mode
  ``"vision"`` (time logged in ``NavEstimate.handover_t``); after ``vision_timeout_s`` without an accepted fix the mode
  falls back to ``"gps"``, and the next accepted fix is a new hand-over. After ``reset_after_rejects`` consecutive
  gated-out fixes the filter resets position and attitude correction to the fix (counted in ``NavEstimate.resets``)
  rather than stay locked out by a model mismatch.

Approximation: θ is treated as additive (exp([θ+δθ]×) ≈ exp([δθ]×) exp([θ]×)); the error of that is second order in
|θ|, negligible for AHRS errors of a few degrees and still workable at the Mahony AHRS's 14° lean in hard manoeuvres
(tests/test_relative_nav.py::test_project_ahrs_with_unreported_errors_budgeted).
"""
from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import chi2

from landsim.core.camera import fit_height_m, projection_jacobian
from landsim.core.config import param
from landsim.core.errors import ConfigError
from landsim.core.frames import G0, R_BC_DOWN
from landsim.core.messages import AttitudeEstimate, CalibrationSigma, GpsSample, ImuSample, MarkerPixels, NavEstimate, NavMode, VisionFix
from landsim.core.rotations import quat_to_dcm, rot_z, skew, so3_exp, so3_exp_rows, so3_log


#: The default marker-bearing height in units of the pad's fit height (`landsim.core.camera.fit_height_m`): the vision
#: stage's partial-view tracking height (`landsim.vision.pipeline.TRACK_BELOW_FIT`), 6 m for the default pad.
BEARING_BELOW_FIT = 1.5


@dataclass(frozen=True, slots=True)
class RelNavConfig:
    """Noise model and behaviour of the relative-navigation filter (the filter's beliefs, not the simulator's).

    Attributes:
        accel_noise: accelerometer white-noise density (m/s²/√Hz).
        accel_bias_sigma0: initial 1-σ accelerometer bias per axis (m/s²).
        accel_bias_walk: accelerometer bias random walk (m/s³/√Hz).
        tilt_tau_s: correlation time of the AHRS roll/pitch error (s). Its variance follows the AHRS's reported σ
            at once (see the module docstring), so this sets only how fast the error wanders in steady flight:
            measured on the closed-loop landings, the Mahony AHRS's tilt error changes by ≈ 0.3° in 1 s in calm
            descent and keeps about half its variance over 5 s.
        yaw_tau_s: correlation time of the AHRS heading error (s).
        ahrs_tilt_extra_sigma: roll/pitch error the AHRS does not report, added in quadrature to
            ``AttitudeEstimate.tilt_sigma`` (rad). The project's Mahony AHRS reports its manoeuvre lean
            (``AhrsConfig.lean_per_accel``); this covers the rest (in the vision phase of a turbulent landing its
            tilt error is ≈ 0.3–0.5° RMS, against a reported σ of ≈ 0.35° static plus the lean term).
        tilt_leak_tau_s: correlation time (s) of the AHRS tilt error's fast part, the manoeuvre lean that follows
            the horizontal acceleration and is released with the AHRS correction's time constant 1/k_p (2 s for the
            project's Mahony AHRS, `AhrsConfig.kp_acc` 0.5 rad/s). The θ state (τ ``tilt_tau_s``) cannot follow it,
            and through the horizontal acceleration it leaks into the dead-reckoned height (`_add_tilt_leak`); 0
            leaves the leak out.
        ahrs_yaw_extra_sigma: heading error the AHRS does not report (rad), added in quadrature to
            ``AttitudeEstimate.yaw_sigma``: the compass's constant offset (``CompassConfig.bias``, 2°).
        gps_noise_h: GPS horizontal white noise 1-σ (m).
        gps_noise_v: GPS vertical white noise 1-σ (m).
        gps_drift_h: GPS horizontal drift steady-state 1-σ per axis (m).
        gps_drift_v: GPS vertical drift steady-state 1-σ (m).
        gps_drift_tau_s: GPS drift correlation time (s).
        gps_position_in_vision_mode: keep fusing GPS position after the hand-over (it then mostly estimates the
            drift; False fuses only the GPS velocity once the pad is seen).
        init_vel_sigma: 1-σ initial velocity per axis when the filter starts from a vision fix (m/s).
        vision_cov_scale: factor on the pose solver's covariance (1.0 trusts it as is).
        vision_tilt_update: fuse the vision roll/pitch as well as the yaw. A solver that used the AHRS tilt as a
            prior repeats part of the AHRS error in its tilt: without ``VisionFix.tilt_prior_info`` that is not
            independent information (set False); with it the filter models the repeated part (`_vision_model`) and
            the rows are valid, so False only drops information.
        nis_gate_prob: χ² probability of the NIS gate (a measurement with NIS above the quantile is rejected).
        vision_latency_s: expected vision latency, capture to arrival (s); the loop sets it from the camera's.
            The history must hold at least twice it.
        history_s: length of the state history (s); must exceed the largest measurement latency.
        filter_rate_hz: rate of the filter's propagation step (Hz): the nominal state and the covariance are
            propagated once per 1/filter_rate_hz over the IMU samples accumulated since the last step (see the
            module docstring). The default is the outer control rate, so every estimate control, guidance and the
            log read is a step's; at or above the IMU rate it steps on every sample.
        compensate_latency: fuse vision at its capture time (True) or, as the classic bug does, at arrival (False).
        vision_timeout_s: time without an accepted vision fix after which the mode falls back to ``"gps"`` (s).
        reset_after_rejects: after this many consecutive rejected vision fixes the filter resets its position and
            attitude correction to the next fix (an explicit, counted re-hand-over) instead of staying locked out by
            a model mismatch; 0 disables it. A single outlier never triggers it.
        gps_reset_after_rejects: in GPS mode, after this many consecutive GPS fixes rejected by the NIS gate the
            filter restarts from the next fix (a counted reset): a manoeuvre the AHRS misreads must not lock the GPS
            out while the estimate runs away; 0 disables it.
        bearing_below_m: marker-bearing updates (`RelativeNavFilter.update_bearings`) are fused only while the
            filter is in vision mode and its height above the pad is below this (m); 0 disables them. Unset (the
            default), it follows the pad's size: 1.5 h_fit (6 m for the default 6 m pad and 1024×768, 90° camera),
            with h_fit = pad half-extent / tan(half the smaller field of view) the lowest height at which the whole
            pad fits the frame. That is the vision stage's partial-view tracking height: above it the whole pad is
            in view, and a frame without a pose there is better skipped than associated from a prediction. A number
            sets the height whatever the pad.
        bearing_gate_prob: χ² probability (2 dof) of the per-marker association gate on the predicted pixel: a
            marker takes a blob only when exactly one blob lies inside its gate and no other marker claims it.
        impact_accel: a step whose mean kinematic acceleration |a_f + g| exceeds this (m/s²) holds an impact (the
            touchdown): flight stays below it (≤ 6 m/s² measured in moderate turbulence; touchdown steps reach
            9–18 m/s²). 0 disables the impact budget.
        impact_dv_frac: 1-σ per axis of the delta-velocity error of an impact step, as a fraction of its impulse
            |a_f + g| T: the IMU's samples of a contact impulse and the attitude swing within it leave an error
            the white-noise model does not describe (measured at a 0.8 m/s touchdown: 0.05 m/s vertical, 0.1 m/s
            horizontal, `meas/nees/imu_resid.py` in the nees notes).
    """

    accel_noise: float = param(0.01, lo=1e-6, hi=1.0, unit="m/s²/√Hz")
    accel_bias_sigma0: float = param(0.05, lo=1e-6, hi=2.0, unit="m/s²")
    accel_bias_walk: float = param(1.0e-4, lo=1e-9, hi=0.1, unit="m/s³/√Hz")
    tilt_tau_s: float = param(20.0, lo=0.1, hi=3600.0, unit="s")
    yaw_tau_s: float = param(120.0, lo=0.1, hi=3600.0, unit="s")
    ahrs_tilt_extra_sigma: float = param(math.radians(0.5), lo=0.0, hi=0.2, unit="rad")
    tilt_leak_tau_s: float = param(2.0, lo=0.0, hi=60.0, unit="s")
    ahrs_yaw_extra_sigma: float = param(math.radians(2.5), lo=0.0, hi=0.5, unit="rad")
    gps_noise_h: float = param(0.15, lo=1e-3, hi=20.0, unit="m")
    gps_noise_v: float = param(0.3, lo=1e-3, hi=20.0, unit="m")
    gps_drift_h: float = param(0.6, lo=1e-3, hi=20.0, unit="m")
    gps_drift_v: float = param(1.0, lo=1e-3, hi=20.0, unit="m")
    gps_drift_tau_s: float = param(60.0, lo=1.0, hi=3600.0, unit="s")
    gps_position_in_vision_mode: bool = param(True)
    init_vel_sigma: float = param(2.0, lo=1e-3, hi=30.0, unit="m/s")
    vision_cov_scale: float = param(1.0, lo=0.01, hi=100.0)
    vision_tilt_update: bool = param(True)
    nis_gate_prob: float = param(0.999, lo=0.51, hi=0.999999)
    vision_latency_s: float = param(0.05, lo=0.0, hi=0.25, unit="s")
    history_s: float = param(0.5, lo=0.05, hi=10.0, unit="s")
    filter_rate_hz: float = param(50.0, lo=1.0, hi=2000.0, unit="Hz")
    compensate_latency: bool = param(True)
    vision_timeout_s: float = param(2.0, lo=0.1, hi=60.0, unit="s")
    reset_after_rejects: int = param(10, lo=0, hi=1000)
    gps_reset_after_rejects: int = param(10, lo=0, hi=1000)
    bearing_below_m: float | None = param(None, lo=0.0, hi=100.0, unit="m")
    bearing_gate_prob: float = param(0.999, lo=0.51, hi=0.999999)
    impact_accel: float = param(8.0, lo=0.0, hi=100.0, unit="m/s²")
    impact_dv_frac: float = param(0.15, lo=0.0, hi=1.0)

    def bearing_height_m(self, fit_height_m: float) -> float:
        """The height (m) below which marker bearings are fused, for a pad of fit height ``fit_height_m`` (m):
        ``bearing_below_m`` when set, else `BEARING_BELOW_FIT` · h_fit."""
        return BEARING_BELOW_FIT * fit_height_m if self.bearing_below_m is None else self.bearing_below_m

    def cross_check(self) -> None:
        """Checks across fields (`landsim.core.config.build` runs them after the ranges)."""
        if self.vision_latency_s > self.history_s / 2:
            raise ConfigError(
                f"vision latency {self.vision_latency_s} s must be at most half the state history "
                f"({self.history_s} s), or late fixes cannot be placed; raise history_s or lower the latency.",
                field="vision_latency_s",
            )


@dataclass(frozen=True, eq=False)
class MarkerView:
    """What the filter needs to predict where the target pad's markers appear in an image (marker-bearing updates).

    Attributes:
        pts_l: (M, 3) marker positions in the pad frame (m), the surface at z = 0.
        K: (3, 3) intrinsic matrix of the undistorted image `MarkerPixels.px` is given in (px).
        width, height: image size (px); a marker predicted outside [−0.5, W − 0.5] × [−0.5, H − 0.5] is not looked for.
    """

    pts_l: np.ndarray
    K: np.ndarray
    width: int
    height: int

    @property
    def fit_height_m(self) -> float:
        """The pad's fit height (m, `landsim.core.camera.fit_height_m`): the lowest height at which all its markers
        fit the image when seen straight down from over its centre."""
        half = float(np.max(np.abs(np.asarray(self.pts_l, dtype=float)[:, :2])))
        return fit_height_m(half, self.width, self.height, float(self.K[0, 0]), float(self.K[1, 1]))


@dataclass(frozen=True, slots=True)
class BearingResult:
    """Outcome of one marker-bearing update.

    Attributes:
        t_capture: capture time of the frame (s).
        predicted: markers predicted inside the image.
        associated: markers associated with a blob (unambiguously, inside the gate): the update has 2 rows each.
        nis: NIS of the stacked update (χ² with 2·associated dof when consistent); nan when nothing was fused.
        accepted: the update passed the NIS gate and was fused.
    """

    t_capture: float
    predicted: int
    associated: int
    nis: float
    accepted: bool


@dataclass(slots=True)
class _Record:
    """State after one event, kept for re-propagation: time (s), nominal x (15,), P (15, 15), AHRS input, event,
    and for a measurement the AHRS attitude at its own time and its offset from the record's time (s)."""

    t: float
    x: np.ndarray
    P: np.ndarray
    att: AttitudeEstimate | None
    kind: str
    payload: object = field(default=None)
    meas: tuple[AttitudeEstimate | None, float] = (None, 0.0)


@dataclass(frozen=True, slots=True)
class _Interval:
    """The IMU samples of one filter step, accumulated in the pad frame with the AHRS attitude (not yet corrected by
    θ nor the bias): end time t (s), length T (s), delta-velocity dv = ∑ R̂_lb f dt (m/s, (3,)), delta-position
    dp = ∑ (u dt + ½ R̂_lb f dt²) with u the delta-velocity so far (m, (3,)), and the AHRS estimate at the end."""

    t: float
    T: float
    dv: Sequence[float]
    dp: Sequence[float]
    att: AttitudeEstimate


def marker_pixel_model(
    p_l: np.ndarray, R_lb: np.ndarray, R_bc: np.ndarray, lever_b: np.ndarray, pts_l: np.ndarray, K: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Predicted pixels of pad points and their Jacobians over the filter's position and attitude-error states.

    h_i(x) = π(K R_cl (X_i − p − R_lb l_b)) with R_cl = R_bcᵀ R_lbᵀ, for a body at ``p_l`` (m, (3,)) with attitude
    ``R_lb`` (body → pad, (3, 3)), camera mount ``R_bc`` (camera → body) and lever arm ``lever_b`` (m, (3,)), pad
    points ``pts_l`` (M, 3) in front of the camera and intrinsics ``K`` (3, 3). The perturbations are the filter's
    error state: p_true = p + δp, R_lb,true = exp([δθ]×) R_lb.

    Returns uv (M, 2) px, H_p (2M, 3) px/m and H_θ (2M, 3) px/rad, rows ordered u₀, v₀, u₁, v₁, ….
    """
    lever_l = R_lb @ lever_b
    # The camera pose is R_lc = R_lb R_bc, p_c = p + R_lb l_b; `projection_jacobian` gives ∂u over [δθ_c, δp_c]:
    # ∂u/∂θ_c = J_π R_cl [X_i − p_c]×, ∂u/∂p_c = −J_π R_cl (J_π = ∂π/∂x_c at x_c = R_cl (X_i − p_c)).
    uv, J = projection_jacobian(R_lb @ R_bc, p_l + lever_l, pts_l, K)
    H_p = J[:, 3:6]  # H_p = ∂u/∂p_c ∂p_c/∂p = −J_π R_cl
    # δθ turns the lever arm too: δp_c = δp − [R_lb l_b]× δθ, and δθ_c = δθ, so
    # H_θ = J_π R_cl [X_i − p_c]× − H_p [R_lb l_b]× = J_π R_cl [X_i − p]×
    H_th = J[:, 0:3] - H_p @ skew(lever_l)
    return uv, H_p, H_th


def marker_calib_jac(p_l: np.ndarray, R_lb: np.ndarray, R_bc: np.ndarray, lever_b: np.ndarray, pts_l: np.ndarray,
                     K: np.ndarray, uv: np.ndarray, H_p: np.ndarray) -> np.ndarray:
    """∂u/∂c (2M, 12) of the predicted marker pixels over the consider states (calibration errors, belief minus truth).

    The prediction uses the believed calibration: R_bc exp([δφ]×), l_b + δl, K with (1 + δf/f) f and c + δc. A measured
    pixel is the true camera's, u = h_believed − Δh with, in the camera frame x_c = R_cl (X_i − p − R_lb l_b),
    Δx_c = [x_c]× δφ − R_bcᵀ δl and Δh = J_π Δx_c + J_K [δf/f, δc], J_K = [[u − c_x, 1, 0], [v − c_y, 0, 1]], so
    ∂u/∂c = −[J_π [x_c]× | −J_π R_bcᵀ | J_K | 0 (pad survey)], with J_π = −H_p R_lb R_bc (H_p = −J_π R_cl).
    ``uv`` (M, 2) and ``H_p`` (2M, 3) are `marker_pixel_model`'s for the same points.
    """
    M = len(pts_l)
    R_cl = (R_lb @ R_bc).T
    xc = (pts_l - p_l - R_lb @ lever_b) @ R_cl.T  # (M, 3)
    Jpi = (-H_p @ R_cl.T).reshape(M, 2, 3)  # J_π per point
    Hc = np.zeros((M, 2, 12))
    xs = np.zeros((M, 3, 3))  # [x_c]×
    xs[:, 0, 1], xs[:, 0, 2], xs[:, 1, 2] = -xc[:, 2], xc[:, 1], -xc[:, 0]
    xs[:, 1, 0], xs[:, 2, 0], xs[:, 2, 1] = xc[:, 2], -xc[:, 1], xc[:, 0]
    Hc[:, :, 0:3] = -np.einsum("mab,mbc->mac", Jpi, xs)  # −J_π [x_c]×
    Hc[:, :, 3:6] = Jpi @ R_bc.T  # J_π R_bcᵀ
    Hc[:, 0, 6], Hc[:, 1, 6] = -(uv[:, 0] - K[0, 2]), -(uv[:, 1] - K[1, 2])  # −J_K
    Hc[:, 0, 7] = Hc[:, 1, 8] = -1.0
    return Hc.reshape(2 * M, 12)


class RelativeNavFilter:
    """Error-state Kalman filter of the vehicle's pose relative to the target pad (see the module docstring).

    Args:
        cfg: noise model and behaviour.
        pad_p_w: surveyed pad centre in world NED (m), shape (3,).
        pad_yaw: pad yaw (rad): R_w_l = rot_z(pad_yaw).
        R_bc: camera→body rotation (3, 3), default the LED paper's down-looking mount.
        lever_b: camera optical centre in the body frame (m), shape (3,).
        markers: the target pad's markers and the camera intrinsics, for marker-bearing updates; None disables them.
        calib: the stated uncertainty of the onboard calibration (camera mount, lever arm, intrinsics, pad survey),
            budgeted as Schmidt consider states (see "Calibration" in the module docstring); None or all zero: none.
        gravity: the onboard gravity model's magnitude (m/s², `landsim.core.frames.normal_gravity` at home). The
            accelerometer-bias state would absorb a wrong one only as fast as the height is measured, and a
            dead-reckoned landing integrates what is left.
    """

    # State layout (slices into the 15-vector).
    P_ = slice(0, 3)
    V_ = slice(3, 6)
    B_ = slice(6, 9)
    TH_ = slice(9, 12)
    TILT_ = slice(9, 11)  # roll/pitch of θ
    D_ = slice(12, 15)
    N = 15
    #: The consider states (with ``calib``): camera mount δφ (3), lever arm δl (3), focal δf/f, principal point δc (2),
    #: pad survey δp_pad (2, world north/east) and δψ_pad; never updated (their nominal stays 0).
    C_ = slice(15, 27)
    NC = 12

    def __init__(
        self,
        cfg: RelNavConfig,
        pad_p_w: np.ndarray,
        pad_yaw: float,
        R_bc: np.ndarray = R_BC_DOWN,
        lever_b: np.ndarray | None = None,
        markers: MarkerView | None = None,
        calib: CalibrationSigma | None = None,
        gravity: float = G0,
    ) -> None:
        self.cfg = cfg
        self.calib = calib if calib is not None and calib.any else None
        if self.calib is None:
            self.N, self.C_, self.NC = 15, slice(15, 15), 0  # no consider states: the 15-state filter exactly
        else:
            self.N = 15 + self.NC
        self.pad_p_w = np.asarray(pad_p_w, dtype=float).reshape(3)
        self._pad_p_w_out = self.pad_p_w.copy()  # the estimates' copy (read-only)
        self._pad_p_w_out.flags.writeable = False
        self.pad_yaw = float(pad_yaw)
        self.R_bc = np.asarray(R_bc, dtype=float).reshape(3, 3)
        self.lever_b = np.zeros(3) if lever_b is None else np.asarray(lever_b, dtype=float).reshape(3)
        self.markers = markers
        if markers is not None and (np.shape(markers.pts_l)[1:] != (3,) or np.shape(markers.K) != (3, 3)):
            raise ValueError(f"MarkerView needs pts_l (M, 3) and K (3, 3), got {np.shape(markers.pts_l)} and "
                             f"{np.shape(markers.K)}")
        #: Height above the pad (m) below which marker bearings are fused (`RelNavConfig.bearing_height_m`).
        self.bearing_below_m = 0.0 if markers is None else cfg.bearing_height_m(markers.fit_height_m)
        self._R_lw = rot_z(self.pad_yaw).T
        self._cos_yaw, self._sin_yaw = math.cos(self.pad_yaw), math.sin(self.pad_yaw)
        self._g_l = self._R_lw @ np.array([0.0, 0.0, float(gravity)])
        self._g_l_f = tuple(self._g_l.tolist())
        self._x = np.zeros(self.N)
        self._P = np.zeros((self.N, self.N))
        self._I = np.eye(self.N)
        self._inv_tau = 1.0 / np.array([cfg.tilt_tau_s, cfg.tilt_tau_s, cfg.yaw_tau_s, *[cfg.gps_drift_tau_s] * 3])
        self._decay: dict[float, np.ndarray] = {}  # e^(−T/τ) of θ and d by interval length T
        # The step grid and the IMU accumulation since the last step (see `predict_imu`).
        self._T = 1.0 / cfg.filter_rate_hz
        self._t_next = math.inf
        self._t_acc: float | None = None  # time of the last accumulated sample
        self._acc = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # u (3), dp (3)
        self._att_acc: AttitudeEstimate | None = None
        # The AHRS estimate of every IMU sample over the history, for measurement models at their own times.
        self._att_t: list[float] = []
        self._att_h: list[AttitudeEstimate] = []
        self._meas_att: AttitudeEstimate | None = None  # the measurement being applied: its AHRS attitude and
        self._meas_dt = 0.0  # its time minus the record's (s)
        self._meas: tuple[AttitudeEstimate | None, float] = (None, 0.0)  # the new measurement's (`_fuse_at`)
        self._est: NavEstimate | None = None  # the estimate of the current state, built on demand
        self._t: float | None = None
        self._att: AttitudeEstimate | None = None
        self._hist: list[_Record] = []
        self._hist_t: list[float] = []
        self._gate6 = float(chi2.ppf(cfg.nis_gate_prob, 6))
        self._gate3 = float(chi2.ppf(cfg.nis_gate_prob, 3))
        self._gate4 = float(chi2.ppf(cfg.nis_gate_prob, 4))
        self._mode: NavMode = "gps"
        self._gps_reject_streak = 0
        self.gps_resets = 0  # restarts on GPS after a locked-out run of rejected fixes
        self._initialized = False
        self._nis_last = math.nan
        self._accepted_last = False
        self._t_last_vision: float | None = None
        self._handover_t: float | None = None
        self._replaying = False
        self._reject_streak = 0
        self._resets = 0
        self._last_vision_result = (math.nan, False)
        self._bearing_gate_m = float(chi2.ppf(cfg.bearing_gate_prob, 2))  # per-marker association gate, 2 dof
        self._bearing_gates: dict[int, float] = {}  # NIS gate of a stacked update by its dimension
        self._bearing_last: BearingResult | None = None
        self._bearing_count = 0
        self._trans_key: float | None = None
        self._trans = (np.eye(self.N), np.zeros((self.N, self.N)), 1.0, 1.0)  # F0, Q0, φ_tilt, φ_yaw
        self._q_key: tuple[tuple[float, float], float, float | None] | None = None
        self._Q = self._trans[1]

    # ------------------------------------------------------------------ public API

    @property
    def initialized(self) -> bool:
        """True once a GPS or vision measurement has started the filter."""
        return self._initialized

    @property
    def mode(self) -> NavMode:
        """Current navigation mode (see the module docstring)."""
        return self._mode

    def predict_imu(self, imu: ImuSample, att: AttitudeEstimate) -> None:
        """Take one IMU sample: specific force ``imu.f_b`` held over (t_prev, imu.t], attitude ``att`` from the AHRS.

        The sample is accumulated; when ``imu.t`` reaches the next step of the filter's grid (``filter_rate_hz``)
        the filter propagates over the accumulated interval (`_predict`). The estimate is the last step's.
        """
        t = float(imu.t)
        ah, at = self._att_h, self._att_t
        ah.append(att)
        at.append(t)
        if at[0] < t - 1.25 * self.cfg.history_s:  # trim in chunks, not every sample
            k = bisect.bisect_left(at, t - self.cfg.history_s)
            del ah[:k]
            del at[:k]
        self._est = None
        if not self._initialized:
            self._att, self._t, self._t_acc = att, t, t
            return
        dt = t - self._t_acc
        if dt <= 0.0:
            return
        # a = R̂_lb f = R_lw R_wb(q) f, written out: this runs at the IMU rate.
        q = att.q_wb
        w, x, y, z = q.tolist() if isinstance(q, np.ndarray) else q
        f0, f1, f2 = imu.f_b
        ax = (1 - 2 * (y * y + z * z)) * f0 + 2 * (x * y - w * z) * f1 + 2 * (x * z + w * y) * f2
        ay = 2 * (x * y + w * z) * f0 + (1 - 2 * (x * x + z * z)) * f1 + 2 * (y * z - w * x) * f2
        az = 2 * (x * z - w * y) * f0 + 2 * (y * z + w * x) * f1 + (1 - 2 * (x * x + y * y)) * f2
        c, sn = self._cos_yaw, self._sin_yaw
        ax, ay = c * ax + sn * ay, c * ay - sn * ax  # R_lw = rot_z(ψ_pad)ᵀ
        ux, uy, uz, px, py, pz = self._acc
        h = 0.5 * dt * dt
        # dp ← dp + u dt + ½ a dt², u ← u + a dt (u, dp: delta-velocity and delta-position since the last step)
        self._acc = (ux + ax * dt, uy + ay * dt, uz + az * dt,
                     px + ux * dt + ax * h, py + uy * dt + ay * h, pz + uz * dt + az * h)
        self._t_acc, self._att_acc = t, att
        if t >= self._t_next - 1e-9:
            self._step()

    def _step(self) -> None:
        """Propagate over the accumulated interval, record it and start the next one."""
        a = self._acc
        iv = _Interval(self._t_acc, self._t_acc - self._t, a[0:3], a[3:6], self._att_acc)
        self._restart_interval(iv.t)
        self._est = None
        self._predict(iv)
        self._record("imu", iv)
        self._check_timeout()

    def _restart_interval(self, t: float) -> None:
        """An empty accumulation from ``t`` (s), to the next whole multiple of the step."""
        self._acc = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self._t_acc = t
        self._t_next = (math.floor(t / self._T + 1e-6) + 1) * self._T

    def update_gps(self, gps: GpsSample) -> bool:
        """Fuse one GPS fix at its time ``gps.t``; returns whether it passed the NIS gate.

        The first fix starts the filter. ``gps.sigma_p`` is not used: it lumps the white noise and the drift, which the
        filter models separately (``gps_noise_*`` white, ``gps_drift_*`` as a state); ``gps.sigma_v`` is used.
        """
        self._est = None
        if not self._initialized:
            self._init_from_gps(gps)
            return True
        ok = self._fuse_at(float(gps.t), "gps", gps)
        n = self.cfg.gps_reset_after_rejects
        self._gps_reject_streak = 0 if ok or self._mode != "gps" else self._gps_reject_streak + 1
        if n and self._gps_reject_streak >= n:
            self._init_from_gps(gps)
            self._gps_reject_streak = 0
            self.gps_resets += 1
            return True
        return ok

    def update_vision(self, fix: VisionFix) -> bool:
        """Fuse one vision fix at ``fix.t_capture`` (earlier than now by the latency); returns whether it was accepted.

        A fix older than the history (``cfg.history_s``) cannot be placed and is rejected.
        """
        self._est = None
        cov = np.asarray(fix.cov, dtype=float)
        if cov.shape != (6, 6) or not np.all(np.isfinite(cov)):
            raise ValueError(f"VisionFix.cov must be a finite (6, 6) matrix, got shape {cov.shape}")
        if not self._initialized:
            self._init_from_vision(fix)
            self._resets = 0
            self._nis_last, self._accepted_last = 0.0, True
            self._set_vision_accepted(float(fix.t_capture))
            return True
        if self._att is None:
            raise RuntimeError("RelativeNavFilter.update_vision() after a GPS start needs predict_imu() first")
        t_meas = float(fix.t_capture) if self.cfg.compensate_latency else float(self._t)
        self._last_vision_result = (math.nan, False)
        ok = self._fuse_at(t_meas, "vision", fix)
        nis, _ = self._last_vision_result
        self._nis_last, self._accepted_last = nis, ok
        if ok:
            self._reject_streak = 0
            self._set_vision_accepted(t_meas)
        elif math.isfinite(nis):  # gated out (a stale fix has no NIS and does not count)
            self._reject_streak += 1
        return ok

    def update_bearings(self, pix: MarkerPixels) -> BearingResult:
        """Fuse one frame's unlabelled marker pixels at ``pix.t_capture`` (tightly coupled, see `_bearing_update_now`).

        Used only with a `MarkerView`, in vision mode, below ``bearing_below_m``; otherwise (and for a frame older
        than the history) nothing is fused and the result says so. An accepted update counts as vision for the
        mode's timeout (it is a measurement of the pad), never as a hand-over, and a rejected one never triggers a
        reset (that needs a whole pose).
        """
        self._est = None
        px = np.asarray(pix.px, dtype=float)
        if (px.ndim != 2 or px.shape[1] != 2) and px.size or not (math.isfinite(pix.sigma_px) and pix.sigma_px > 0):
            raise ValueError(f"MarkerPixels needs px (N, 2) and sigma_px > 0, got {px.shape} and {pix.sigma_px!r}")
        t = float(pix.t_capture)
        self._bearing_last = BearingResult(t, 0, 0, math.nan, False)
        if (self.markers is None or not self._initialized or self._att is None or self._mode != "vision"
                or not -self._x[2] < self.bearing_below_m or px.size == 0):
            return self._bearing_last
        t_meas = t if self.cfg.compensate_latency else float(self._t)
        ok = self._fuse_at(t_meas, "bearing", pix)
        res = self._bearing_last
        if ok:
            self._bearing_count += 1
            self._set_vision_accepted(t_meas)
        return res

    def estimate(self) -> NavEstimate:
        """Current estimate (after :meth:`predict_imu` and the updates of this step); built once per change of the
        state, since guidance, control and logging all ask for it between two IMU samples."""
        if self._est is not None:
            return self._est
        if not self._initialized or self._att is None:
            raise RuntimeError(
                "RelativeNavFilter.estimate() needs one AHRS sample (predict_imu) and one GPS or vision fix first"
            )
        x, P, t, att = self._x, self._P, self._t, self._att
        if self._t_acc > t:
            # Output predictor: the nominal state carried from the last step over the samples accumulated since
            # (the covariance is the step's, at most one step old).
            a = self._acc
            iv = _Interval(self._t_acc, self._t_acc - t, a[0:3], a[3:6], self._att_acc)
            x = x.copy()
            self._nominal(x, iv)
            t, att = iv.t, iv.att
        else:
            x = x.copy()  # one copy; the estimate's vectors are views of it
        Ppv = P[0:6, 0:6].copy()
        R = self._R_l_b_rows(x[9:12].tolist(), att.q_wb)[1]
        R_l_b = np.array([R[0:3], R[3:6], R[6:9]])
        self._est = NavEstimate(
            t=float(t),
            p_l=x[self.P_],
            v_l=x[self.V_],
            P_pos=Ppv[0:3, 0:3],
            P_vel=Ppv[3:6, 3:6],
            yaw_rel=math.atan2(R[3], R[0]),
            yaw_sigma=math.sqrt(P[11, 11]),
            R_l_b=R_l_b,
            mode=self._mode,
            b_acc=x[self.B_],
            gps_drift_w=x[self.D_],
            nis_last=self._nis_last,
            accepted_last=self._accepted_last,
            handover_t=self._handover_t,
            t_last_vision=self._t_last_vision,
            resets=self._resets,
            p_w_pad=self._pad_p_w_out,
            pad_yaw=self.pad_yaw,
            bearing_updates=self._bearing_count,
        )
        return self._est

    @property
    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of the full nominal state (15,) and covariance (15, 15) at the last IMU sample, layout as in the
        module docstring: the last step's, carried over the samples accumulated since by a step that is not kept."""
        if not self._initialized or self._t_acc <= self._t:
            return self._x.copy(), self._P.copy()
        kept = self._x, self._P, self._att, self._t
        a = self._acc
        self._x = self._x.copy()
        self._predict(_Interval(self._t_acc, self._t_acc - self._t, np.array(a[0:3]), np.array(a[3:6]), self._att_acc))
        out = self._x, self._P.copy()
        self._x, self._P, self._att, self._t = kept
        return out

    # ------------------------------------------------------------------ initialisation

    def _start(self, x: np.ndarray, P: np.ndarray, t: float) -> None:
        self._x = x
        self._P = P
        self._t = t
        self._initialized = True
        self._restart_interval(t)
        self._record("init", None)

    def _prior_common(self, P: np.ndarray) -> None:
        """Bias, AHRS-correction and drift priors shared by both start-ups."""
        c = self.cfg
        P[self.B_, self.B_] = np.eye(3) * c.accel_bias_sigma0**2
        ts, ys = self._ahrs_sigmas(self._att)
        P[self.TH_, self.TH_] = np.diag([ts**2, ts**2, ys**2])
        P[self.D_, self.D_] = np.diag([c.gps_drift_h**2, c.gps_drift_h**2, c.gps_drift_v**2])
        if self.NC:
            P[self.C_, self.C_] = np.diag(self.calib.variances())  # consider states: the stated calibration σ²

    def _init_from_gps(self, gps: GpsSample) -> None:
        c = self.cfg
        x = np.zeros(self.N)
        # p̂ = R_lw (p_gps − p_pad), d̂ = 0: then δp = R_lw(d + n), δd = −d, so P_pd = −R_lw Σ_d.
        x[self.P_] = self._R_lw @ (np.asarray(gps.p_w) - self.pad_p_w)
        x[self.V_] = self._R_lw @ np.asarray(gps.v_w)
        P = np.zeros((self.N, self.N))
        self._prior_common(P)
        Sd = P[self.D_, self.D_]
        Rn = np.diag([c.gps_noise_h**2, c.gps_noise_h**2, c.gps_noise_v**2])
        P[self.P_, self.P_] = self._R_lw @ Sd @ self._R_lw.T + Rn  # P_pp = R Σ_d Rᵀ + Σ_n
        P[self.P_, self.D_] = -self._R_lw @ Sd  # P_pd = −R_lw Σ_d
        P[self.D_, self.P_] = P[self.P_, self.D_].T
        P[self.V_, self.V_] = np.eye(3) * gps.sigma_v**2
        t = float(gps.t) if self._t is None else max(float(gps.t), self._t)
        self._start(x, P, t)

    def _init_from_vision(self, fix: VisionFix) -> None:
        """Start on a vision fix (no GPS yet): position, and with an AHRS sample the attitude correction, from it."""
        P = np.zeros((self.N, self.N))
        self._prior_common(P)
        self._x, self._P = np.zeros(self.N), P
        if self._att is not None:
            self._meas_att, self._meas_dt = self._att_at(float(fix.t_capture)), 0.0
            self._vision_reset(fix)
        else:
            z, _, Rz, _, _ = self._vision_model(fix)
            self._x[self.P_] = z
            P[self.P_, self.P_] = Rz[:3, :3]
            P[self.V_, self.V_] = np.eye(3) * self.cfg.init_vel_sigma**2
        t = float(fix.t_capture) if self._t is None else self._t
        self._start(self._x, self._P, t)

    # ------------------------------------------------------------------ propagation

    def _ahrs_sigmas(self, att: AttitudeEstimate | None) -> tuple[float, float]:
        """Tilt and heading σ of the AHRS error (rad): reported ⊕ unreported (quadrature)."""
        c = self.cfg
        ts, ys = (att.tilt_sigma, att.yaw_sigma) if att is not None else (0.0, 0.0)
        # The pad survey's heading error is part of the relative yaw θ_z too (the filter's frame is the surveyed one).
        yaw_pad = self.calib.pad_yaw_rad if self.calib is not None else 0.0
        return math.hypot(ts, c.ahrs_tilt_extra_sigma), math.hypot(ys, c.ahrs_yaw_extra_sigma, yaw_pad)

    def _R_l_b(self, att: AttitudeEstimate) -> np.ndarray:
        """Corrected attitude R_l_b = exp([θ]×) R_l_w R_w_b(AHRS)."""
        r = self._R_hat_rows(att.q_wb)
        return so3_exp(self._x[9:12]) @ np.array([r[0:3], r[3:6], r[6:9]])

    def _R_hat_rows(self, q: np.ndarray) -> tuple[float, ...]:
        """The AHRS attitude in the pad frame, R̂_lb = R_lw R_wb(q), for q = [w, x, y, z], as its nine entries,
        row-major (in scalars: this runs on every step and estimate)."""
        w, x, y, z = q.tolist() if isinstance(q, np.ndarray) else q
        r00, r01, r02 = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
        r10, r11, r12 = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
        c, s = self._cos_yaw, self._sin_yaw  # R_lw = rot_z(ψ_pad)ᵀ: rows (c, s, 0), (−s, c, 0), (0, 0, 1)
        return (c * r00 + s * r10, c * r01 + s * r11, c * r02 + s * r12,
                c * r10 - s * r00, c * r11 - s * r01, c * r12 - s * r02,
                2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y))

    def _R_l_b_rows(self, theta: Sequence[float], q: np.ndarray) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """(E, R_lb) as nine entries each, row-major: E = exp([θ]×) and R_lb = E R̂_lb(q), the corrected attitude."""
        E = e00, e01, e02, e10, e11, e12, e20, e21, e22 = so3_exp_rows(*theta)
        h00, h01, h02, h10, h11, h12, h20, h21, h22 = self._R_hat_rows(q)
        return E, (e00 * h00 + e01 * h10 + e02 * h20, e00 * h01 + e01 * h11 + e02 * h21, e00 * h02 + e01 * h12 + e02 * h22,
                   e10 * h00 + e11 * h10 + e12 * h20, e10 * h01 + e11 * h11 + e12 * h21, e10 * h02 + e11 * h12 + e12 * h22,
                   e20 * h00 + e21 * h10 + e22 * h20, e20 * h01 + e21 * h11 + e22 * h21, e20 * h02 + e21 * h12 + e22 * h22)

    def _transition(self, dt: float) -> tuple[np.ndarray, np.ndarray, float, float]:
        """Constant part of F (15, 15), the process noise Q (15, 15) without the AHRS terms, and the AHRS error's
        Gauss–Markov factors φ_tilt, φ_yaw of one step; cached, dt rarely changes."""
        key = round(dt, 9)  # sample times jitter in the last bits
        if self._trans_key == key:
            return self._trans
        c = self.cfg
        phi_t, phi_y = math.exp(-dt / c.tilt_tau_s), math.exp(-dt / c.yaw_tau_s)
        phi_d = math.exp(-dt / c.gps_drift_tau_s)
        F = np.eye(self.N)
        F[self.P_, self.V_] = np.eye(3) * dt
        F[9, 9] = F[10, 10] = phi_t
        F[11, 11] = phi_y
        F[12, 12] = F[13, 13] = F[14, 14] = phi_d
        Q = np.zeros((self.N, self.N))
        qa = c.accel_noise**2  # white specific-force noise: Q_vv = σ_a² dt, Q_pv = σ_a² dt²/2, Q_pp = σ_a² dt³/3
        Q[self.P_, self.P_] = np.eye(3) * qa * dt**3 / 3.0
        Q[self.P_, self.V_] = Q[self.V_, self.P_] = np.eye(3) * qa * dt**2 / 2.0
        Q[self.V_, self.V_] = np.eye(3) * qa * dt
        Q[self.B_, self.B_] = np.eye(3) * c.accel_bias_walk**2 * dt  # Q_bb = σ_bw² dt
        # Gauss–Markov drift with steady-state σ: Q = σ² (1 − φ²)
        Q[12, 12] = Q[13, 13] = c.gps_drift_h**2 * (1.0 - phi_d**2)
        Q[14, 14] = c.gps_drift_v**2 * (1.0 - phi_d**2)
        self._trans_key, self._trans = key, (F, Q, phi_t, phi_y)
        return self._trans

    def _nominal(self, x: np.ndarray, iv: _Interval) -> tuple[np.ndarray, np.ndarray]:
        """Propagate the nominal state ``x`` (15,) in place over the interval ``iv``; returns R_lb at the interval's end and the interval's mean specific force a_f (m/s², pad frame)."""
        T = iv.T
        # In Python floats: numpy's per-call overhead on 3-vectors and 3×3s was most of this per-step cost.
        p0, p1, p2, v0, v1, v2, ba0, ba1, ba2, t0, t1, t2 = x[0:12].tolist()
        # R_lb = exp([θ]×) R_lw R_wb(AHRS), at the interval's end
        (e00, e01, e02, e10, e11, e12, e20, e21, e22), R = self._R_l_b_rows((t0, t1, t2), iv.att.q_wb)
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
        b0 = r00 * ba0 + r01 * ba1 + r02 * ba2  # b_l = R_lb b_a
        b1 = r10 * ba0 + r11 * ba1 + r12 * ba2
        b2 = r20 * ba0 + r21 * ba1 + r22 * ba2
        # Corrected delta-velocity and delta-position: ∫ a_f dt = exp([θ]×) ∑ R̂_lb f dt − R_lb b_a T (θ and b_a are
        # constant over the interval; the bias term takes the end attitude, its turn within 20 ms is negligible).
        u0, u1, u2 = iv.dv
        q0, q1, q2 = iv.dp
        h = 0.5 * T * T
        dv0 = e00 * u0 + e01 * u1 + e02 * u2 - b0 * T
        dv1 = e10 * u0 + e11 * u1 + e12 * u2 - b1 * T
        dv2 = e20 * u0 + e21 * u1 + e22 * u2 - b2 * T
        dp0 = e00 * q0 + e01 * q1 + e02 * q2 - b0 * h
        dp1 = e10 * q0 + e11 * q1 + e12 * q2 - b1 * h
        dp2 = e20 * q0 + e21 * q1 + e22 * q2 - b2 * h
        g0, g1, g2 = self._g_l_f
        # p ← p + v T + ∬ a_f + ½ g T²,  v ← v + ∫ a_f + g T
        x[0:6] = (p0 + (v0 * T + dp0 + h * g0), p1 + (v1 * T + dp1 + h * g1), p2 + (v2 * T + dp2 + h * g2),
                  v0 + (dv0 + T * g0), v1 + (dv1 + T * g1), v2 + (dv2 + T * g2))
        R_lb = np.array([R[0:3], R[3:6], R[6:9]])
        dv = np.array((dv0, dv1, dv2))
        phi = self._decay.get(T)
        if phi is None:  # T is the step but for the first and the output predictor's partial ones
            if len(self._decay) > 32:
                self._decay.clear()
            phi = self._decay[T] = np.exp(-T * self._inv_tau)
        x[9:15] *= phi  # θ ← φ θ, d ← φ_d d (Gauss–Markov mean decay, φ = e^(−T/τ))
        return R_lb, dv / T

    def _predict(self, iv: _Interval) -> None:
        """One filter step over the accumulated interval ``iv``: nominal state and error covariance."""
        T = iv.T
        att_prev, self._att = self._att, iv.att
        self._t = iv.t
        if T <= 0.0:
            return
        dt = T
        att = iv.att
        F0, Q0, phi_t, phi_y = self._transition(dt)
        R_lb, a_f = self._nominal(self._x, iv)
        sig = self._ahrs_sigmas(att)
        ts0 = self._ahrs_sigmas(att_prev)[0]
        key = (sig, ts0, self._trans_key)
        if self._q_key != key:  # dt is fixed and the AHRS σ changes at its correction rate: reuse Q in between
            ts, ys = sig
            Q = Q0.copy()
            # Gauss–Markov whose variance follows the AHRS's σ: Var θ_k = φ² σ_{k−1}² + Q = σ_k², so a manoeuvre's
            # larger σ is taken at once; a falling σ decays at the stationary rate Q = σ² (1 − φ²).
            Q[9, 9] = Q[10, 10] = max(ts * ts - phi_t * phi_t * ts0 * ts0, ts * ts * (1.0 - phi_t * phi_t))
            Q[11, 11] = ys * ys * (1.0 - phi_y * phi_y)
            self._q_key, self._Q = key, Q
        Q = self._Q

        # Error dynamics: δv' = −R_lb δb − [a_f]× δθ, δp' = δv, over the interval with its mean a_f (the interval's
        # transition to first order in T: the product of the per-sample transitions, tests/test_relative_nav.py).
        F = F0.copy()
        M = np.concatenate((R_lb, skew(a_f)), axis=1)  # [R_lb | [a_f]×], the columns of δb and δθ
        F[0:3, 6:12] = (-0.5 * dt * dt) * M
        F[3:6, 6:12] = -dt * M
        self._P = F @ self._P @ F.T + Q  # P = F P Fᵀ + Q (the error state is zero between updates)
        self._add_tilt_leak(a_f, sig[0], dt)
        self._impact_noise(a_f, dt)

    def _add_tilt_leak(self, a_f: np.ndarray, sigma_tilt: float, T: float) -> None:
        """Process noise of the AHRS tilt error's fast part leaking the horizontal acceleration into the height.

        The specific force is rotated with the AHRS attitude, so a tilt error δθ makes the world acceleration wrong
        by δa = −[a_f]× δθ. Its horizontal part, g δθ, is the θ state's own (F's δθ columns; vision observes θ
        through it). Its vertical part, δa_z = a_y δθ_x − a_x δθ_y, has σ = |a_h| σ_θ, and the lean that makes most
        of δθ in a manoeuvre follows the acceleration with the AHRS's correction time constant τ_c
        (``tilt_leak_tau_s``), faster than the θ state (τ ``tilt_tau_s``) can: over the step it is a vertical
        acceleration noise of density q = 2 τ_c σ_θ² |a_h|² (a Gauss–Markov of variance |a_h|² σ_θ² and time
        constant τ_c, integrated over times beyond τ_c). ``a_f`` is the step's mean specific force in the pad frame
        (m/s², (3,)), ``sigma_tilt`` the AHRS tilt σ (reported ⊕ unreported, rad), ``T`` the step (s).
        """
        tau = self.cfg.tilt_leak_tau_s
        if tau <= 0.0:
            return
        q = 2.0 * tau * sigma_tilt * sigma_tilt * (a_f[0] * a_f[0] + a_f[1] * a_f[1])  # q = 2 τ_c σ_θ² |a_h|²
        P = self._P
        P[5, 5] += q * T  # Q_vv += q T (vertical)
        P[2, 5] += 0.5 * q * T * T  # Q_pv += q T²/2
        P[5, 2] += 0.5 * q * T * T
        P[2, 2] += q * T**3 / 3.0  # Q_pp += q T³/3

    def _impact_noise(self, a_f: np.ndarray, T: float) -> None:
        """The impact budget (the touchdown): a step whose mean kinematic acceleration |a_f + g| (m/s², ``a_f`` the
        step's mean specific force in the pad frame) exceeds ``impact_accel`` knows its delta-velocity to
        ``impact_dv_frac`` of the impulse only, a kick in mid-step of the step T (s): P_vv += σ² I, P_pv += ½ T σ² I,
        P_pp += ¼ T² σ² I with σ = k |a_f + g| T."""
        c = self.cfg
        if c.impact_accel <= 0.0:
            return
        a_kin = math.hypot(*(a_f + self._g_l))  # |a_f + g|: the step's kinematic acceleration
        if a_kin <= c.impact_accel:
            return
        s2 = (c.impact_dv_frac * a_kin * T) ** 2
        Qi = np.array([[0.25 * T * T, 0.5 * T], [0.5 * T, 1.0]]) * s2  # Q = σ² [[¼T², ½T], [½T, 1]] per axis
        for i in range(3):
            self._P[np.ix_([i, 3 + i], [i, 3 + i])] += Qi

    # ------------------------------------------------------------------ measurement updates

    def _kalman_update(self, y: np.ndarray, R: np.ndarray, H: np.ndarray, gate: float,
                       hold: tuple[int, ...] = ()) -> tuple[float, bool]:
        """Gate by NIS, then the Joseph-form update of the error state and its injection into the nominal state.

        One solve gives both the NIS and the gain: S⁻¹ [y, H P] (S and P symmetric, so K = P Hᵀ S⁻¹ = (S⁻¹ H P)ᵀ).
        The states ``hold`` (indices) are not updated by this measurement: their rows of K are 0, as the consider
        states' always are (Schmidt–Kalman; the Joseph form keeps P exact for that gain).
        """
        P = self._P
        PHt = P @ H.T  # P Hᵀ (15, m)
        S = H @ PHt + R  # S = H P Hᵀ + R
        sol = np.linalg.solve(S, np.concatenate((y[:, None], PHt.T), axis=1))  # [S⁻¹ y | S⁻¹ H P]
        nis = float(y @ sol[:, 0])  # NIS = yᵀ S⁻¹ y ~ χ²_m
        if not math.isfinite(nis) or nis > gate:
            return nis, False
        K = sol[:, 1:].T  # K = P Hᵀ S⁻¹
        if self.NC or hold:
            K[self.C_] = 0.0  # Schmidt–Kalman: K_c = 0, the consider states are never updated (Joseph holds for any K)
            K[list(hold)] = 0.0
            self._x += K @ y  # inject: δx = K y, K = [K_x; 0]
        else:
            self._x += PHt @ sol[:, 0]  # inject: x ← x ⊕ δx, δx = K y = P Hᵀ S⁻¹ y (θ additive, see module docstring)
        IKH = self._I - K @ H
        self._P = IKH @ P @ IKH.T + K @ R @ K.T  # P = (I − K H) P (I − K H)ᵀ + K R Kᵀ (Joseph form)
        return nis, True

    def _gps_update_now(self, gps: GpsSample) -> bool:
        c, x = self.cfg, self._x
        z_p = self._R_lw @ (np.asarray(gps.p_w) - self.pad_p_w)  # z_p = R_lw (p_gps − p_pad) = p_l + R_lw d_w + n
        z_v = self._R_lw @ np.asarray(gps.v_w)  # z_v = R_lw v_gps = v_l + n
        use_pos = self._mode == "gps" or c.gps_position_in_vision_mode
        Rn = np.diag([c.gps_noise_h**2, c.gps_noise_h**2, c.gps_noise_v**2])  # rotation about z keeps it diagonal
        dt = self._meas_dt  # the fix's time minus the record's: p(t_fix) = p + v δt
        if use_pos:
            H = np.zeros((6, self.N))
            H[0:3, self.P_] = np.eye(3)
            H[0:3, self.V_] = dt * np.eye(3)
            H[0:3, self.D_] = self._R_lw
            H[3:6, self.V_] = np.eye(3)
            y = np.concatenate([z_p - (x[self.P_] + dt * x[self.V_] + self._R_lw @ x[self.D_]), z_v - x[self.V_]])
            R = np.zeros((6, 6))
            R[0:3, 0:3] = Rn
            R[3:6, 3:6] = np.eye(3) * gps.sigma_v**2
            if self.NC:
                H[:, self.C_] = self._gps_survey_jac(x)
            _, ok = self._kalman_update(y, R, H, self._gate6)
        else:
            H = np.zeros((3, self.N))
            H[:, self.V_] = np.eye(3)
            if self.NC:
                H[:, self.C_] = self._gps_survey_jac(x)[3:6]
            _, ok = self._kalman_update(z_v - x[self.V_], np.eye(3) * gps.sigma_v**2, H, self._gate3)
        return ok

    def _gps_survey_jac(self, x: np.ndarray) -> np.ndarray:
        """∂[z_p; z_v]/∂c (6, 12) of a GPS fix over the consider states: the pad survey's.

        The surveyed pad lies at p_pad + δp_pad with heading ψ + δψ (belief minus truth), and R̂_lw = rot_z(ψ + δψ)ᵀ
        ≈ (I − δψ [e_z]×) R_lw, so z_p = R̂_lw (p_gps − p̂_pad) ≈ p_l + R_lw (d + n) − R_lw δp_pad − δψ e_z × p_l and
        z_v ≈ v_l + n − δψ e_z × v_l (the filter's frame is the pad's as the camera sees it)."""
        Hc = np.zeros((6, self.NC))
        Hc[0:3, 9:11] = -self._R_lw[:, 0:2]  # ∂z_p/∂δp_pad = −R_lw (north, east columns)
        p, v = x[self.P_], x[self.V_]
        Hc[0:3, 11] = [p[1], -p[0], 0.0]  # ∂z_p/∂δψ = −e_z × p_l
        Hc[3:6, 11] = [v[1], -v[0], 0.0]  # ∂z_v/∂δψ = −e_z × v_l
        return Hc

    def _vision_model(self, fix: VisionFix) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Measurement model of a fix: z_p (3,), G (6, 2), the marginal noise R_m (6, 6), the noise R (6, 6) and
        H_c (6, NC), the fix's sensitivity to the consider states (calibration; (6, 0) without them).

        The measurement is [p_body, θ] with p_body = p_pad_cam − R_pad_b lever_b (R_pad_b = R_pad_cam R_bcᵀ) and the
        attitude residual log(R_pad_b R̂_lbᵀ) ≈ θ − θ̂ (see `_vision_update_now`). The solver's solution is
        perturbed by dx (R = exp([dx_θ]×) R_true, p = p_true + dx_p; dx = −[δθ, δp] of the cov convention), and

            z = [p_body_true; θ_true] + J dx,   J = [[[R_pad_b lever_b]×, I], [I, 0]]

        Without a tilt prior, dx is white with covariance C = fix.cov: G = 0 and R = R_m = J C Jᵀ. With the
        gravity-aided solver's prior (information W = C_g⁻¹ over the prior's error ε, `vision.pose.gravity_aided`),
        dx = u + B ε with u the pixels' part, B = C Sᵀ W and Cov(u) = C − B C_g Bᵀ. The prior's down vector is the
        AHRS's, so ε = −θ_xy (R_true = exp([θ]×) R_AHRS), and

            z = [p_body; θ] + G θ_xy + J u,   G = −J B,   R = J (C − B C_g Bᵀ) Jᵀ

        i.e. the fix also measures the filter's AHRS-tilt state, and R keeps only the pixels' part of the solver's
        covariance (the solution's covariance conditional on the tilt). R_m = J C Jᵀ is the marginal (tilt error
        unknown), for resets. ``vision_cov_scale`` multiplies both.

        Calibration (consider states c, belief minus truth). The solver used the believed intrinsics, so its solution
        moves by dx_K = S_K [δf/f, δc] (``fix.intrinsics_jac``, the weighted solution's sensitivity); the believed mount
        R_bc exp([δφ]×) turns the body attitude by a = R_lb R_bc δφ and the prior's down vector with it (ε = a_xy − θ_xy);
        the believed lever arm moves the body by −R_lb δl:

            z = [p; θ] + G θ_xy + J u + H_c c,
            H_c = [J B S_xy M − [[R_lb l]× M; M] (mount, M = R_lb R_bc) | [−R_lb; 0] (lever) | J S_K (intrinsics) | 0 (pad)]
        """
        R_lb = np.asarray(fix.R_pad_cam) @ self.R_bc.T
        lever_l = R_lb @ self.lever_b
        z_p = np.asarray(fix.p_pad_cam, dtype=float) - lever_l
        J = np.zeros((6, 6))
        J[0:3, 0:3] = skew(lever_l)
        J[0:3, 3:6] = np.eye(3)
        J[3:6, 0:3] = np.eye(3)
        C = np.asarray(fix.cov, dtype=float)
        scale = self.cfg.vision_cov_scale
        R_m = scale * (J @ C @ J.T)  # R_m = J C Jᵀ
        if fix.tilt_prior_info is None:
            Hc = self._vision_calib_jac(fix, R_lb, lever_l, J, None)
            return z_p, np.zeros((6, 2)), 0.5 * (R_m + R_m.T), 0.5 * (R_m + R_m.T), Hc
        W = np.asarray(fix.tilt_prior_info, dtype=float)
        B = C[:, 0:2] @ W  # B = C Sᵀ W (6, 2): solution shift per unit prior error
        Cu = C - B @ C[0:2, :]  # Cov(u) = C − B C_g Bᵀ = C − C Sᵀ W S C  (S C = C[0:2, :])
        G = -J @ B  # G = −J B: z = [p; θ] + G θ_xy + J u
        R = scale * (J @ Cu @ J.T)  # R = J Cov(u) Jᵀ
        return z_p, G, 0.5 * (R_m + R_m.T), 0.5 * (R + R.T), self._vision_calib_jac(fix, R_lb, lever_l, J, B)

    def _vision_calib_jac(self, fix: VisionFix, R_lb: np.ndarray, lever_l: np.ndarray, J: np.ndarray,
                          B: np.ndarray | None) -> np.ndarray:
        """H_c (6, NC) of a fix (see `_vision_model`); (6, 0) without consider states."""
        Hc = np.zeros((6, self.NC))
        if not self.NC:
            return Hc
        M = R_lb @ self.R_bc  # a = M δφ: the body attitude's turn by the mount error, pad frame
        Hc[0:3, 0:3] = -skew(lever_l) @ M  # z_p: −[R_lb l]× a
        Hc[3:6, 0:3] = -M  # z_θ: −a
        if B is not None:
            Hc[:, 0:3] += J @ B @ M[0:2, :]  # the prior's error ε = a_xy − θ_xy moves the solution by B ε
        Hc[0:3, 3:6] = -R_lb  # z_p: −R_lb δl
        if fix.intrinsics_jac is not None:
            Hc[:, 6:9] = J @ np.asarray(fix.intrinsics_jac, dtype=float)  # J S_K
        return Hc

    def _vision_update_now(self, fix: VisionFix) -> bool:
        x = self._x
        z_p, G, _, R, Hc = self._vision_model(fix)
        R_lb_vis = np.asarray(fix.R_pad_cam) @ self.R_bc.T
        # Residual y = z − h(x̂), h(x) = [p; θ] + G θ_xy: the attitude part log(R_vis R̂_lbᵀ) ≈ θ_true − θ̂ already
        # subtracts θ̂ (multiplicative, in the pad frame); the prior's term subtracts G θ̂_xy.
        # The model at the capture time: p(t_c) = p + v δt, the AHRS attitude of the capture's IMU sample.
        dt = self._meas_dt
        y = (np.concatenate([z_p - x[self.P_] - dt * x[self.V_], so3_log(R_lb_vis @ self._R_l_b(self._meas_att).T)])
             - G @ x[self.TILT_])
        H = np.zeros((6, self.N))
        H[0:3, self.P_] = np.eye(3)
        H[0:3, self.V_] = dt * np.eye(3)
        H[3:6, self.TH_] = np.eye(3)
        H[:, self.TILT_] += G  # H = [[I, 0, 0, G_p, 0], [0, 0, 0, I + [G_θ 0], 0]] over [p, v, b, θ, d]
        H[:, self.C_] = Hc  # and H_c over the consider states
        if self.cfg.vision_tilt_update:
            nis, ok = self._kalman_update(y, R, H, self._gate6)
        else:  # keep p and the yaw row only: R of the kept components is the sub-block of R
            keep = [0, 1, 2, 5]
            nis, ok = self._kalman_update(y[keep], R[np.ix_(keep, keep)], H[keep], self._gate4)
        if not self._replaying:
            self._last_vision_result = (nis, ok)
        return ok

    def _bearing_update_now(self, pix: MarkerPixels) -> bool:
        """Predict every marker's pixel from the state, associate, fuse the associated pixels (one stacked update).

        Measurement of marker i (pad-frame position X_i) in an image with the camera at p_c = p + R_lb l_b:

            u_i = h_i(x) + n,   h_i(x) = π(K R_cl (X_i − p − R_lb l_b)),   R_cl = R_bcᵀ R_lbᵀ,   n ~ N(0, σ_j² I₂)

        with R_lb = exp([θ]×) R_lw R_wb(AHRS); h and H = [H_p, H_θ] over [δp, δθ] from `marker_pixel_model`. Each
        marker predicted inside the image is associated with the only blob inside its gate (S_ij = H_i P H_iᵀ + σ_j² I₂
        with blob j's own σ, ``bearing_gate_prob``), the pairs are stacked (2 rows each, R = diag(σ_j²)) and the whole
        update is gated by NIS like a pose fix. With consider states the prediction's calibration error enters too
        (`marker_calib_jac`).
        """
        mv, x, P = self.markers, self._x, self._P
        # The model at the capture time: p(t_c) = p + v δt, the AHRS attitude of the capture's IMU sample.
        dt = self._meas_dt
        R_lb = self._R_l_b(self._meas_att)
        p_c = x[self.P_] + dt * x[self.V_]
        X = np.asarray(mv.pts_l, dtype=float)
        front = (X - p_c - R_lb @ self.lever_b) @ (R_lb @ self.R_bc[:, 2]) > 1e-3  # depth z_c > 0
        if not front.any():
            return self._bearing_done(pix, 0, 0, math.nan, False)
        uv, H_p, H_th = marker_pixel_model(p_c, R_lb, self.R_bc, self.lever_b, X[front], mv.K)
        inside = (uv[:, 0] >= -0.5) & (uv[:, 0] <= mv.width - 0.5) & (uv[:, 1] >= -0.5) & (uv[:, 1] <= mv.height - 0.5)
        H = np.zeros((len(H_p), self.N))
        H[:, self.P_] = H_p
        if dt:
            H[:, self.V_] = dt * H_p
        H[:, self.TH_] = H_th
        m = np.flatnonzero(inside)
        if self.NC:
            H[:, self.C_] = marker_calib_jac(p_c, R_lb, self.R_bc, self.lever_b, X[front], mv.K, uv, H_p)
        blobs = np.asarray(pix.px, dtype=float)
        s2 = (np.full(len(blobs), float(pix.sigma_px) ** 2) if pix.points_sigma_px is None
              else np.square(np.asarray(pix.points_sigma_px, dtype=float)))  # σ_j² per blob
        # Predicted pixel covariance per marker: A_i = H_i P H_iᵀ (2×2 blocks of the rows 2i, 2i+1); with blob j
        # S_ij = A_i + σ_j² I₂, inverted in closed form: S⁻¹ = [[c, −b], [−b, a]] / (a c − b²).
        Hm = H.reshape(-1, 2, self.N)[m]  # (k, 2, N)
        A = np.einsum("kar,rs,kbs->kab", Hm, P, Hm)
        a, b, c = A[:, 0, 0][:, None] + s2, A[:, 0, 1][:, None], A[:, 1, 1][:, None] + s2  # (k, n)
        dv = blobs[None, :, :] - uv[m][:, None, :]  # (k, n, 2): blob − prediction
        du, dw = dv[..., 0], dv[..., 1]
        d2 = (c * du * du - 2.0 * b * du * dw + a * dw * dw) / (a * c - b * b)  # Mahalanobis d² = dvᵀ S_ij⁻¹ dv
        in_gate = d2 <= self._bearing_gate_m
        # Unambiguous pairs only: a marker with exactly one blob in its gate, a blob in exactly one marker's gate
        # (a spurious blob near a marker, or two markers sharing a blob, drop the pair rather than risk a wrong one).
        one = in_gate.sum(axis=1) == 1
        blob_of = np.argmax(in_gate, axis=1)
        claimed = in_gate.sum(axis=0)
        keep = one & (claimed[blob_of] == 1)
        mk, bj = m[keep], blob_of[keep]
        if len(mk) == 0:
            return self._bearing_done(pix, len(m), 0, math.nan, False)
        rows = (2 * mk[:, None] + np.arange(2)).ravel()
        y = (blobs[bj] - uv[mk]).ravel()  # y = u − h(x̂)
        dim = len(y)
        gate = self._bearing_gates.get(dim)
        if gate is None:
            gate = self._bearing_gates[dim] = float(chi2.ppf(self.cfg.nis_gate_prob, dim))
        # One marker's bearing says nothing of the height but through its offset from the camera's axis, u = f X/Z:
        # near the axis X is known no better than the position, the linearisation at the estimate then biases
        # the height update (E[H_z(x̂) y] ∝ f² σ_X²/Z³ > 0: measured over a 12 m pad's last metre, it moved the height
        # 1.5 σ down in 11 of 12 trials), so a lone marker leaves the height and its rate alone.
        hold = (2, 5) if len(mk) == 1 else ()
        nis, ok = self._kalman_update(y, np.diag(np.repeat(s2[bj], 2)), H[rows], gate, hold)  # R = diag(σ_j²), 2 rows each
        return self._bearing_done(pix, len(m), len(mk), nis, ok)

    def _bearing_done(self, pix: MarkerPixels, predicted: int, associated: int, nis: float, ok: bool) -> bool:
        """Keep the result of a new bearing update (not of its replays) and return whether it was fused."""
        if not self._replaying:
            self._bearing_last = BearingResult(float(pix.t_capture), predicted, associated, nis, ok)
        return ok

    # ------------------------------------------------------------------ history and delayed fusion

    def _record(self, kind: str, payload: object, meas: tuple[AttitudeEstimate | None, float] = (None, 0.0)) -> None:
        self._hist.append(_Record(self._t, self._x.copy(), self._P.copy(), self._att, kind, payload, meas))
        self._hist_t.append(self._t)
        horizon = self._t - self.cfg.history_s
        if self._hist_t[0] < horizon - 0.25 * self.cfg.history_s:  # trim in chunks, not every step
            k = bisect.bisect_left(self._hist_t, horizon)
            del self._hist[:k]
            del self._hist_t[:k]

    def _att_at(self, t: float) -> AttitudeEstimate | None:
        """The AHRS estimate of the IMU sample nearest ``t`` (s) in the history (the current one when there is none)."""
        at = self._att_t
        j = bisect.bisect_left(at, t)
        if j == len(at):
            return self._att if not at else self._att_h[-1]
        if j > 0 and t - at[j - 1] <= at[j] - t:
            j -= 1
        return self._att_h[j]

    def _apply(self, kind: str, payload: object, meas: tuple[AttitudeEstimate | None, float] = (None, 0.0)) -> bool:
        """Apply a measurement to the current record; ``meas``: its AHRS attitude and time offset (`_Record.meas`)."""
        self._meas_att = self._att if meas[0] is None else meas[0]
        self._meas_dt = meas[1]
        if kind == "gps":
            return self._gps_update_now(payload)  # type: ignore[arg-type]
        if kind == "vision":
            return self._vision_update_now(payload)  # type: ignore[arg-type]
        if kind == "bearing":
            return self._bearing_update_now(payload)  # type: ignore[arg-type]
        if kind == "vision_reset":
            self._vision_reset(payload)  # type: ignore[arg-type]
            return True
        raise AssertionError(kind)

    def _apply_new(self, kind: str, payload: object) -> tuple[bool, str]:
        """Apply a new measurement; a vision fix that would extend a long rejection streak resets the filter.

        Returns whether it was used and the event kind to record (a reset replays as a reset).
        """
        ok = self._apply(kind, payload, self._meas)
        n = self.cfg.reset_after_rejects
        if kind == "vision" and not ok and n > 0 and self._reject_streak + 1 >= n:
            self._vision_reset(payload)  # type: ignore[arg-type]
            self._resets += 1
            self._reject_streak = 0
            self._mode = "gps"  # the accepted reset is a new hand-over (set by _set_vision_accepted)
            return True, "vision_reset"
        return ok, kind

    def _vision_reset(self, fix: VisionFix) -> None:
        """Take position and attitude correction from the fix, with its covariance, decorrelated from the rest;
        the velocity keeps its value but gets the start-up uncertainty (it may be as wrong as the position was).

        The marginal covariance J C Jᵀ is used (see `_vision_model`): a reset forgets what the filter knew, so the
        prior's share of the fix error is taken as unknown rather than through θ; a reset is rare and counted."""
        z_p, _, R, _, Hc = self._vision_model(fix)
        R_lb_vis = np.asarray(fix.R_pad_cam) @ self.R_bc.T
        x, P = self._x, self._P.copy()
        theta = so3_log(R_lb_vis @ (self._R_lw @ quat_to_dcm(self._meas_att.q_wb)).T)  # exp([θ]×) R̂ = R_vis
        # Without the vision tilt (see vision_tilt_update) only the yaw of θ comes from the fix.
        meas = [0, 1, 2, 3, 4, 5] if self.cfg.vision_tilt_update else [0, 1, 2, 5]
        states = np.array([0, 1, 2, 9, 10, 11])[meas]
        x[self.P_] = z_p - self._meas_dt * x[self.V_]  # the fix's position moved to the record's time
        x[states[3:]] = theta[np.array(meas[3:]) - 3]
        reset = np.r_[states, 3:6]
        P[reset, :] = 0.0
        P[:, reset] = 0.0
        P[np.ix_(states, states)] = R[np.ix_(meas, meas)]  # R is ordered [p, θ] like the measurement
        if self.NC:
            # The reset state's error is −(the fix's error): its calibration part −H_c c is correlated with c.
            Pcc = P[self.C_, self.C_]
            Hs = Hc[meas]
            P[np.ix_(states, states)] += Hs @ Pcc @ Hs.T  # P_ss = R + H_c P_cc H_cᵀ
            P[states, self.C_] = -Hs @ Pcc  # P_sc = −H_c P_cc
            P[self.C_, states] = P[states, self.C_].T
        P[self.V_, self.V_] = np.eye(3) * self.cfg.init_vel_sigma**2
        self._P = P

    def _fuse_at(self, t_meas: float, kind: str, payload: object) -> bool:
        """Fuse a measurement taken at ``t_meas``: rewind, update, re-propagate.

        The measurement is applied to the record nearest in time (the last one among equal times), with its model
        evaluated at ``t_meas`` (`_Record.meas`: the offset from the record, at most half a step, and the AHRS
        attitude of that IMU sample). Later records are then recomputed by replaying their events (filter steps,
        GPS and vision updates) on top of the corrected state, so the result equals that of a filter that had the
        measurement on time.
        """
        ts = self._hist_t
        if t_meas >= ts[-1]:
            k = len(ts) - 1
        else:
            j = bisect.bisect_right(ts, t_meas)  # ts[j−1] ≤ t_meas < ts[j]
            if j == 0:
                if kind == "vision":
                    self._last_vision_result = (math.nan, False)
                return False  # older than the history: cannot be placed
            k = j - 1 if (t_meas - ts[j - 1]) <= (ts[j] - t_meas) else bisect.bisect_right(ts, ts[j]) - 1
        self._meas = (self._att_at(t_meas), t_meas - ts[k])
        if k == len(ts) - 1:
            ok, kind = self._apply_new(kind, payload)
            self._record(kind, payload, self._meas)
            return ok
        # Rewind to record k.
        rec = self._hist[k]
        t_now = self._t
        self._x, self._P, self._att, self._t = rec.x.copy(), rec.P.copy(), rec.att, rec.t
        ok, kind = self._apply_new(kind, payload)
        later = self._hist[k + 1 :]
        del self._hist[k + 1 :]
        del self._hist_t[k + 1 :]
        self._hist.append(_Record(self._t, self._x.copy(), self._P.copy(), self._att, kind, payload, self._meas))
        self._hist_t.append(self._t)
        # Re-propagate: replay every later event on the corrected state.
        self._replaying = True
        try:
            for r in later:
                if r.kind == "imu":
                    self._predict(r.payload)  # type: ignore[arg-type]
                else:
                    self._apply(r.kind, r.payload, r.meas)
                self._hist.append(_Record(self._t, self._x.copy(), self._P.copy(), self._att, r.kind, r.payload, r.meas))
                self._hist_t.append(self._t)
        finally:
            self._replaying = False
        assert abs(self._t - t_now) < 1e-12
        return ok

    # ------------------------------------------------------------------ mode bookkeeping

    def _set_vision_accepted(self, t: float) -> None:
        if self._mode != "vision":
            self._mode = "vision"
            self._handover_t = float(max(self._t, self._t_acc))  # now: the last IMU sample, not the last step
        self._t_last_vision = t if self._t_last_vision is None else max(self._t_last_vision, t)

    def _check_timeout(self) -> None:
        if (
            self._mode == "vision"
            and self._t_last_vision is not None
            and self._t - self._t_last_vision > self.cfg.vision_timeout_s
        ):
            self._mode = "gps"
