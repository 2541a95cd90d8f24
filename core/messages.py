"""The typed messages that cross the truth boundary and the seams between the onboard stages.

Sensor models (the truth side) emit `ImuSample`, `GpsSample`, `HeadingSample` and `SensorFrame`; the onboard side
(vision, estimators, guidance, control) reads only these and the estimates it builds from them: `AttitudeEstimate`,
`NavEstimate`, `VisionFix`, `MarkerPixels` and the guidance `Setpoint`. Nothing here carries the simulator's truth.
Units are SI and frames those of docs/frames.md: world NED, body FRD, camera x right / y down / z forward.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np

from landsim.core.rotations import rot_z


class ImuSample(NamedTuple):
    """One IMU sample (an immutable typed record; a NamedTuple because one is made at the IMU rate).

    Attributes:
        t: sample time (s).
        f_b: measured specific force, body FRD (m/s²), length 3 (`np.asarray` it where an array is needed).
        omega_b: measured body rates (rad/s), length 3.
    """

    t: float
    f_b: tuple[float, float, float]
    omega_b: tuple[float, float, float]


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


class HeadingSample(NamedTuple):
    """One compass heading: time (s) and magnetic heading converted to true north (rad). A NamedTuple, like
    `ImuSample`: one is made at the compass rate, and a frozen dataclass's __init__ costs several times more."""

    t: float
    yaw: float


@dataclass(frozen=True, eq=False)
class SensorFrame:
    """What the onboard vision stage receives of a frame: the pixels and their time, no truth.

    Attributes:
        t: mid-exposure time (s).
        index: frame number.
        points_px: geometric mode: the noisy marker centres (N, 2), distorted pixels; raster mode: None.
        image: raster mode: greyscale frame (H, W) uint8; geometric mode: None.
    """

    t: float
    index: int
    points_px: np.ndarray | None
    image: np.ndarray | None


@dataclass(frozen=True, slots=True)
class AttitudeEstimate:
    """AHRS output.

    Attributes:
        t: time (s).
        q_wb: estimated attitude body→world, scalar first, shape (4,).
        omega_b: bias-corrected body rates (rad/s), shape (3,).
        tilt_sigma: 1-σ roll/pitch uncertainty (rad).
        yaw_sigma: 1-σ heading uncertainty (rad).
    """

    t: float
    q_wb: np.ndarray
    omega_b: np.ndarray
    tilt_sigma: float
    yaw_sigma: float


NavMode = Literal["gps", "vision"]


def sym3_max_eig(A: np.ndarray) -> float:
    """Largest eigenvalue of the symmetric 3×3 matrix ``A`` (upper triangle read), in closed form; nan when ``A`` is
    not finite.

    The trigonometric solution of the characteristic cubic (Smith 1961): with q = tr A / 3,
    p = √(‖A − q I‖²_F / 6) and B = (A − q I)/p, λ_max = q + 2 p cos(arccos(det B / 2) / 3). Its error is a few
    ulp of ‖A‖, as LAPACK's; in scalars, because numpy's eigvalsh costs ~10 µs of call overhead on a 3×3 and
    validity asks for it at the log and guidance rates.
    """
    (a00, a01, a02), (_, a11, a12), (_, _, a22) = A.tolist()
    p1 = a01 * a01 + a02 * a02 + a12 * a12
    q = (a00 + a11 + a22) / 3.0
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p2 = b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * p1
    if not math.isfinite(p2):
        return math.nan
    if p2 == 0.0:  # A = q I
        return q
    p = math.sqrt(p2 / 6.0)
    # det(A − q I) / p³ / 2, clamped to [−1, 1] against round-off
    r = (b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02) + a02 * (a01 * a12 - b11 * a02)) / (2.0 * p * p * p)
    r = -1.0 if r < -1.0 else (1.0 if r > 1.0 else r)
    return q + 2.0 * p * math.cos(math.acos(r) / 3.0)


@dataclass(frozen=True, slots=True)
class NavEstimate:
    """Relative-navigation output.

    Attributes:
        t: time of the estimate (s).
        p_l: body position in the pad frame (m), shape (3,); z is down, so the height above the pad is −p_l[2].
        v_l: body velocity in the pad frame (m/s), shape (3,).
        P_pos: position covariance (m²), (3, 3).
        P_vel: velocity covariance (m²/s²), (3, 3).
        yaw_rel: body heading relative to the pad frame (rad), (−π, π].
        yaw_sigma: 1-σ of the relative heading (rad).
        R_l_b: corrected body→pad rotation (3, 3).
        mode: ``"gps"`` before the hand-over (or after losing vision), ``"vision"`` after it.
        b_acc: accelerometer bias estimate, body frame (m/s²), shape (3,).
        gps_drift_w: GPS drift estimate, world NED (m), shape (3,).
        nis_last: NIS of the last vision fix (nan before any).
        accepted_last: whether the last vision fix passed the NIS gate.
        handover_t: time of the last GPS→vision hand-over (s), None before it.
        t_last_vision: capture time of the last accepted vision fix (s), None before it.
        resets: number of vision resets so far (see ``RelNavConfig.reset_after_rejects``).
        bearing_updates: number of accepted marker-bearing updates so far (`RelativeNavFilter.update_bearings`).
        p_w_pad: surveyed pad centre in world NED (m), shape (3,).
        pad_yaw: pad yaw (rad).
    """

    t: float
    p_l: np.ndarray
    v_l: np.ndarray
    P_pos: np.ndarray
    P_vel: np.ndarray
    yaw_rel: float
    yaw_sigma: float
    R_l_b: np.ndarray
    mode: NavMode
    b_acc: np.ndarray
    gps_drift_w: np.ndarray
    nis_last: float
    accepted_last: bool
    handover_t: float | None
    t_last_vision: float | None
    resets: int
    p_w_pad: np.ndarray
    pad_yaw: float
    bearing_updates: int = 0

    @property
    def height_m(self) -> float:
        """Estimated height above the pad surface (m, up positive)."""
        return -float(self.p_l[2])

    @property
    def sigma_pos_m(self) -> float:
        """1-σ position uncertainty along the worst direction, √λ_max(P_pos) (m); nan for a non-finite P_pos."""
        return math.sqrt(max(sym3_max_eig(self.P_pos), 0.0))

    @property
    def p_w(self) -> np.ndarray:
        """Body position in world NED (m): p_w = p_w_pad + R_w_l p_l."""
        return self.p_w_pad + rot_z(self.pad_yaw) @ self.p_l

    @property
    def v_w(self) -> np.ndarray:
        """Body velocity in world NED (m/s): v_w = R_w_l v_l."""
        return rot_z(self.pad_yaw) @ self.v_l


@dataclass(frozen=True, slots=True)
class VisionFix:
    """One pose-solver fix, converted by the caller from ``vision.pose.PoseSolution``.

    Attributes:
        t_capture: time the image was exposed (s); earlier than its arrival by the vision latency.
        R_pad_cam: camera→pad rotation (3, 3).
        p_pad_cam: camera origin in the pad frame (m), shape (3,).
        cov: (6, 6) covariance of [δθ (rad), δp (m)] with R_true = exp([δθ]×) R_est and p_true = p_est + δp,
            both in the pad frame.
        tilt_prior_info: (2, 2) information C_g⁻¹ (rad⁻²) of the AHRS tilt prior the solver used
            (``PoseSolution.tilt_info``), None when the solve had no prior. The prior's error is the filter's own
            AHRS-tilt state, so with it the filter models that part of the fix's error through θ instead of as
            white noise (see ``RelativeNavFilter._vision_model``).
        intrinsics_jac: (6, 3) sensitivity of the solution to an intrinsics error (the solver's K minus the true
            one): the change of [dθ, dp] (R = exp([dθ]×) R_true, p = p_true + dp) per unit [δf/f, δc_x px, δc_y px];
            None when not computed. The filter budgets the calibration's uncertainty with it.
    """

    t_capture: float
    R_pad_cam: np.ndarray
    p_pad_cam: np.ndarray
    cov: np.ndarray
    tilt_prior_info: np.ndarray | None = None
    intrinsics_jac: np.ndarray | None = None



@dataclass(frozen=True, slots=True)
class CalibrationSigma:
    """The stated 1-σ uncertainty of the onboard calibration the relative-navigation filter budgets as Schmidt consider
    states (`landsim.estimator.relative_nav`; all 0: the calibration is taken as exact, no consider states).

    Attributes:
        mount_rad: camera mount rotation per axis (rad), R_bc,believed = R_bc,true exp([δφ]×), δφ in the camera frame.
        lever_m: camera lever arm per body axis (m).
        focal_rel: focal length, one relative error for fx and fy.
        principal_point_px: principal point per axis (px).
        pad_position_m: pad survey per horizontal world axis (m).
        pad_yaw_rad: pad survey heading (rad).
    """

    mount_rad: float = 0.0
    lever_m: float = 0.0
    focal_rel: float = 0.0
    principal_point_px: float = 0.0
    pad_position_m: float = 0.0
    pad_yaw_rad: float = 0.0

    def variances(self) -> np.ndarray:
        """Prior variances (12,) of the consider states, in their order (`RelativeNavFilter`): δφ (3), δl (3), δf/f,
        δc (2), δp_pad (2), δψ_pad."""
        s = [self.mount_rad] * 3 + [self.lever_m] * 3 + [self.focal_rel] + [self.principal_point_px] * 2 \
            + [self.pad_position_m] * 2 + [self.pad_yaw_rad]
        return np.square(np.array(s, dtype=float))

    @property
    def any(self) -> bool:
        """Whether any calibration error is budgeted."""
        return bool(np.any(self.variances() > 0.0))


@dataclass(frozen=True, eq=False)
class MarkerPixels:
    """The unlabelled blob centres of one camera frame, for a marker-bearing update (`RelativeNavFilter.update_bearings`).

    Handed over when the vision stage has no pose for the frame (``vision.pipeline.VisionOutput.points_px``); the
    filter itself says which blob is which marker.

    Attributes:
        t_capture: mid-exposure time of the frame (s); earlier than its arrival by the vision latency.
        px: (N, 2) undistorted (pinhole, intrinsics ``MarkerView.K``) pixel coordinates (px), any order; N may be 0.
        sigma_px: 1-σ noise of each pixel coordinate (px), white and independent between blobs: the largest of the
            frame's when ``points_sigma_px`` is given.
        points_sigma_px: each point's own 1-σ noise per coordinate (N,) (px), or None (all ``sigma_px``).
    """

    t_capture: float
    px: np.ndarray
    sigma_px: float
    points_sigma_px: np.ndarray | None = None


SetpointMode = Literal["position", "velocity", "land", "disarm"]


@dataclass(frozen=True, slots=True)
class Setpoint:
    """What guidance asks of the flight controller.

    Attributes:
        mode: "position" (track p_w with v_w as feed-forward), "velocity" (track v_w; hold is a zero velocity or a
            position setpoint), "land" (hold the horizontal position p_w, descend at v_w[2] m/s), "disarm" (rotors off).
        p_w: position setpoint NED (m).
        v_w: velocity setpoint or feed-forward NED (m/s).
        yaw: heading setpoint (rad).
        max_speed_xy: horizontal speed cap of this setpoint (m/s), below the controller's own limit; None: no cap.
    """

    mode: SetpointMode
    p_w: tuple[float, float, float] = (0.0, 0.0, 0.0)
    v_w: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw: float = 0.0
    max_speed_xy: float | None = None

    def __post_init__(self) -> None:
        # Python floats, as declared, whatever the guidance computed them with: numpy scalars here would turn every
        # operation of the controller's loops (and, through its integrators and thrust, its state) into numpy-scalar
        # arithmetic, several times slower at the IMU rate for the same IEEE results.
        (a, b, c), (d, e, f) = self.p_w, self.v_w
        object.__setattr__(self, "p_w", (float(a), float(b), float(c)))
        object.__setattr__(self, "v_w", (float(d), float(e), float(f)))
        object.__setattr__(self, "yaw", float(self.yaw))


@dataclass(frozen=True, slots=True)
class OffboardSetpoint:
    """A setpoint from an external program (offboard control), already in world NED (the frame of the navigation
    solution). Each axis is either a position, a velocity, or both (the velocity then a feed-forward).

    Attributes:
        t: time it was received (s, simulated).
        p_w: position NED (m); only the axes in ``use_p`` are meaningful.
        v_w: velocity NED (m/s); only the axes in ``use_v`` are meaningful.
        use_p: which position axes (x, y, z) are set.
        use_v: which velocity axes are set.
        yaw: heading (rad), None to keep the current one.
    """

    t: float
    p_w: tuple[float, float, float]
    v_w: tuple[float, float, float]
    use_p: tuple[bool, bool, bool]
    use_v: tuple[bool, bool, bool]
    yaw: float | None = None


OffboardCommandKind = Literal["arm", "disarm", "takeoff", "land", "mode", "link_lost"]


@dataclass(frozen=True, slots=True)
class OffboardCommand:
    """A command from an external program, or the news that it is gone.

    Attributes:
        t: time it was received (s, simulated).
        kind: "arm", "disarm", "takeoff" (``value``: height above home, m), "land" (here), "mode" (``value``: the
            guidance phase to enter, "offboard", "hold" or "descend"), or "link_lost" (the peer disconnected).
        value: the command's argument, as above; None otherwise.
        force: a disarm in flight (MAVLink's 21196 magic number), which stops the rotors wherever the vehicle is.
    """

    t: float
    kind: OffboardCommandKind
    value: float | str | None = None
    force: bool = False


@dataclass(frozen=True, slots=True)
class CommandReply:
    """Guidance's answer to an `OffboardSetpoint` or `OffboardCommand`: accepted or not, and why in words."""

    accepted: bool
    reason: str = ""
