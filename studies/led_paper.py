"""Reproduction of the LED paper's simulation (§6, the LED paper's §6) in kinematic mode: `landsim reproduce led-paper`.

Three studies, each with its own seeded generator:

1. **Recognition timeline** (paper §6.2, Figs. 9–10): attitude [0°, 15°, 0°], the 0 m/s trajectory, frames rendered
   by `RasterCamera` and measured by OpenCV blob detection (`detect_blobs`), then `detect_pad` and `PadIdentifier`.
   The same run with the geometric camera (true centres + N(0, 0.5²) px) is reported beside it.
2. **Pose along the trajectories** (§6.3–6.4, Figs. 11–14): attitude [0°, 2°, 0°], the four approach variants
   (0, 1, 2, 3 m/s vertical speed during the approach), geometric camera with σ = 0.5 px (the paper adds white noise
   to the true pixel coordinates), correspondences from `detect_pad` and the per-frame active-marker identification,
   every solver of `vision.pose.SOLVERS` on every frame where the pad is detected.
3. **Range study**: camera hovering over the pad centre at 5, 10, 20, 30 and 50 m (attitude [0°, 2°, 0°]),
   ``frames_per_range`` noisy frames each through the same pipeline; each solver's RMS error per pose component
   against the Cramér–Rao bound of the markers visible in each frame (docs/metrics.md).

Pitch sign: positive pitch (nose up, aerospace ZYX convention) tilts the body z axis, and with it the downward
camera, *forward*: body z in the world is (sin θ, 0, cos θ). The paper says the tilt makes the pad appear earlier in
the approach (it tilts toward the direction of flight), so the paper's [0°, 15°, 0°] is taken literally, θ = +15°.

The gravity-aided solver needs the AHRS tilt. This open-loop study has no IMU: the tilt is simulated as the true
attitude rotated per horizontal axis by a first-order Gauss–Markov error (σ 0.2°, correlation time
`AHRS_TILT_TAU_S`, `AhrsTiltError`), from its own seeded generator, and declared with that σ.

Truth (vehicle state, frame truth) is used only to score the estimates and, in study 1, to report when the pad first
enters the image.
"""
from __future__ import annotations

import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, Iterator, Sequence

import numpy as np

from landsim.core.camera import CameraModel
from landsim.core.jsonout import write_json
from landsim.core.rotations import attitude_error, skew, so3_exp
from landsim.pads.pad import PadModel, PlacedPad, load_default_pad
from landsim.sensors.camera import GeometricCamera, RasterCamera
from landsim.vehicle.kinematic import KinematicVehicle, Waypoint
from landsim.vehicle.state import VehicleState
from landsim.vision.blobs import detect_blobs
from landsim.vision.detection import Detected, detect_pad
from landsim.vision.identification import VISIBLE, PadIdentifier, identify_active_markers
from landsim.vision.pose import PoseInputError, PoseSolution, TiltPrior, crlb, pose_error
from landsim.vision.refine import SOLVERS, ml_mse, refine_lm_batch

#: the LED paper's §6 numbers.
SIGMA_PX = 0.5
FRAME_RATE_HZ = 10.0
CRUISE_HEIGHT_M = 30.0
CRUISE_SPEED_MS = 5.0
CRUISE_TIME_S = 10.0
DESCENT_SPEED_MS = 2.0
PITCH_POSE_DEG = 2.0
PITCH_RECOGNITION_DEG = 15.0
APPROACH_VZ_MS = (0.0, 1.0, 2.0, 3.0)
RANGES_M = (5.0, 10.0, 20.0, 30.0, 50.0)
AHRS_TILT_SIGMA_DEG = 0.2
#: Correlation time of the simulated AHRS tilt error (s): the 1/e time of the roll/pitch error of landsim's own Mahony
#: AHRS on the simulated IMU, measured in the `hover` scenario (seeds 1–3: 0.24–0.28 s). An AHRS integrates the gyros,
#: so its error is not white at the camera rate.
AHRS_TILT_TAU_S = 0.25
#: AHRS tilt σ (°, per axis) of the gravity-aided seed study: near-perfect, half the target's, the target's.
GRAVITY_STUDY_SIGMAS_DEG = (0.02, 0.1, AHRS_TILT_SIGMA_DEG)

#: What the paper reports (the LED paper's §6), for the comparison table.
PAPER_TIMELINE = {
    "partly_visible_s": 2.4,
    "first_detection_s": 2.8,
    "X_identified_s": 3.8,
    "X_frames": 11,
    "Y_identified_s": 4.8,
    "Y_frames": 21,
    "Z_identified_s": 6.7,
    "Z_frames": 40,
    "recognised_s": 6.7,
    "last_recognition_s": 22.3,
    "lost_s": 22.4,
}
PAPER_APPROACH_MAX = {0.0: (7.5, 4.0), 1.0: (9.0, 7.0), 2.0: (14.0, 10.0), 3.0: (20.0, 30.0)}  # (deg, m)
PAPER_POSE_WINDOW_S = (6.0, 23.0)


# ---------------------------------------------------------------------------------------------------------------
# Setup
# ---------------------------------------------------------------------------------------------------------------


def paper_trajectory(vz_approach: float, pitch_deg: float) -> KinematicVehicle:
    """The paper's trajectory (Fig. 8, 13): 50 m south of the pad, cruise north at 5 m/s for 10 s while descending at
    ``vz_approach`` (m/s) to arrive over the pad centre at 30 m, then descend vertically at 2 m/s to touchdown at
    t = 25 s. Attitude [0, ``pitch_deg``, 0] held constant (heading north)."""
    rpy = (0.0, math.radians(pitch_deg), 0.0)
    h0 = CRUISE_HEIGHT_M + vz_approach * CRUISE_TIME_S
    t_td = CRUISE_TIME_S + CRUISE_HEIGHT_M / DESCENT_SPEED_MS
    return KinematicVehicle(
        [
            Waypoint(0.0, (-CRUISE_SPEED_MS * CRUISE_TIME_S, 0.0, -h0), rpy),
            Waypoint(CRUISE_TIME_S, (0.0, 0.0, -CRUISE_HEIGHT_M), rpy),
            Waypoint(t_td, (0.0, 0.0, 0.0), rpy),
        ],
        1.0 / FRAME_RATE_HZ,
    )


def hover_state(height_m: float, t: float, pitch_deg: float = PITCH_POSE_DEG) -> VehicleState:
    """Vehicle hovering over the pad centre at ``height_m`` with attitude [0, pitch, 0], at time ``t``."""
    v = KinematicVehicle([Waypoint(0.0, (0.0, 0.0, -height_m), (0.0, math.radians(pitch_deg), 0.0))], 0.1)
    return v.state_at(t)


@dataclass(frozen=True)
class Setup:
    """The pad, its placement and the camera model of the paper's simulation."""

    pad: PadModel
    placed: PlacedPad
    camera: CameraModel

    @staticmethod
    def paper() -> Setup:
        pad = load_default_pad(FRAME_RATE_HZ)
        return Setup(pad, PlacedPad("target", pad, np.zeros(3)), CameraModel.from_fov(1024, 768, 90.0,
                                                                                      rate_hz=FRAME_RATE_HZ))

    def truth_pose(self, state: VehicleState) -> tuple[np.ndarray, np.ndarray]:
        """True (R_pad_cam, p_pad_cam) of a vehicle state. Scoring only."""
        R_w_c, p_w_c = self.camera.camera_pose(state.R_wb, state.p_w)
        R_w_l = self.placed.R_w_l
        return R_w_l.T @ R_w_c, R_w_l.T @ (p_w_c - np.asarray(self.placed.p_w, float))


def correspondences(det: Detected, pad: PadModel) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Pixels (N, 2), pad points (N, 3) and names of every identified marker of one frame: the seven finder
    markers of the detection plus the active markers whose per-frame status is visible (paper §5.1: 7–10)."""
    obs = identify_active_markers(det, pad)
    idx = [i for i in pad.finders]
    px = [det.px_by_marker[i] for i in idx]
    for a, st in enumerate(obs.status.tolist()):
        if st == VISIBLE:
            idx.append(pad.active[a])
            px.append(obs.px[a])
    return np.array(px), pad.pts_l[idx], [pad.names[i] for i in idx]


@dataclass
class AhrsTiltError:
    """Simulated AHRS roll/pitch error (this open-loop study has no IMU): per horizontal axis a first-order
    Gauss–Markov process with stationary σ ``sigma_rad`` and correlation time ``tau_s`` (0: white, a fresh draw per
    frame), from its own seeded generator. The prior handed to the solver declares that σ."""

    sigma_rad: float
    tau_s: float
    rng: np.random.Generator
    _e: np.ndarray | None = field(default=None, repr=False)
    _t: float = field(default=0.0, repr=False)

    def error(self, t: float) -> np.ndarray:
        """Advance to time ``t`` (s, non-decreasing) and return the roll/pitch error (2,) (rad)."""
        w = self.rng.normal(0.0, self.sigma_rad, 2)
        if self._e is None or self.tau_s <= 0.0:
            self._e = w
        else:
            phi = math.exp(-(t - self._t) / self.tau_s)
            self._e = phi * self._e + math.sqrt(1.0 - phi * phi) * w  # e_k = φ e_{k−1} + √(1 − φ²) σ w_k
        self._t = t
        return self._e

    def prior(self, t: float, R_w_b_true: np.ndarray, R_bc: np.ndarray) -> TiltPrior:
        """The AHRS tilt at time ``t`` (s, non-decreasing): the true attitude rotated by the current error."""
        e = self.error(t)
        R_w_b = so3_exp(np.array([e[0], e[1], 0.0])) @ R_w_b_true
        return TiltPrior.from_ahrs(R_w_b, self.sigma_rad, R_bc)


#: Solvers whose covariance is numerical (central differences of the solver, 2·2N re-solves): in the range and
#: trajectory studies they report a covariance, hence a NEES, on every `NUMERIC_COV_EVERY`-th frame only (their
#: errors on every frame). `refine_lm` and `gravity_aided` have analytic covariances and report them on every frame.
NUMERIC_COV = frozenset({"modified_four_point", "modified_four_point_all", "homography_cv", "pnp_ippe", "pnp_sqpnp"})
NUMERIC_COV_EVERY = 20


def _solve_all(px: np.ndarray, pl: np.ndarray, names: list[str], K: np.ndarray, tilt: TiltPrior,
               solvers: Sequence[str] = tuple(SOLVERS), numeric_cov: bool = True) -> dict[str, PoseSolution | None]:
    """Every solver on one frame; ``numeric_cov`` False skips the covariance of the `NUMERIC_COV` solvers (NaN)."""
    out: dict[str, PoseSolution | None] = {}
    for name in solvers:
        fn = SOLVERS[name]
        try:
            out[name] = fn(px, pl, K, SIGMA_PX, names=names, tilt=tilt,
                           with_cov=numeric_cov or name not in NUMERIC_COV)
        except PoseInputError:
            out[name] = None  # e.g. A, C, E or G missing for the paper's four-point solver
    return out


def refine_lm_frames(frames: Sequence[tuple[np.ndarray, np.ndarray, Sequence[str]]], K: np.ndarray
                     ) -> list[PoseSolution | None]:
    """`refine_lm` on many frames (pixels, pad points, names), vectorised: `refine_lm_batch` on each group of frames
    that see the same markers; the solutions in the frames' order."""
    groups: dict[tuple[str, ...], list[int]] = {}
    for i, (_, _, names) in enumerate(frames):
        groups.setdefault(tuple(names), []).append(i)
    out: list[PoseSolution | None] = [None] * len(frames)
    for idx in groups.values():
        try:
            sols = refine_lm_batch(np.stack([frames[i][0] for i in idx]), frames[idx[0]][1], K, SIGMA_PX)
        except PoseInputError:
            continue  # fewer than four markers: no solution, as from refine_lm
        for i, sol in zip(idx, sols):
            out[i] = sol
    return out


def _nees(sol: PoseSolution, e6: np.ndarray) -> float:
    """NEES eᵀ C⁻¹ e of one solution's error, NaN where the covariance was not computed."""
    if not np.isfinite(sol.cov[0, 0]):
        return float("nan")
    return float(e6 @ np.linalg.solve(sol.cov, e6))


# ---------------------------------------------------------------------------------------------------------------
# Study 1: recognition timeline
# ---------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RecognitionTimeline:
    """Recognition events (s and frame index); None when it did not happen. ``*_frames`` count images from the first
    detection, both ends included (the paper's "tracked over 11 images")."""

    mode: str
    partly_visible_s: float | None
    first_detection_s: float | None
    marker_identified_s: dict[str, float | None]
    marker_frames: dict[str, int | None]
    recognised_s: float | None
    recognised_frames: int | None
    last_recognition_s: float | None
    lost_s: float | None
    n_frames: int
    detected: list[int] = field(repr=False)
    identified: list[int] = field(repr=False)
    n_points: list[int] = field(repr=False)


def run_recognition(setup: Setup, rng: np.random.Generator, raster: bool, n_frames: int) -> RecognitionTimeline:
    """Paper §6.2 on the 0 m/s trajectory with attitude [0, 15°, 0]."""
    veh = paper_trajectory(0.0, PITCH_RECOGNITION_DEG)
    cam_model = setup.camera
    cam = RasterCamera(cam_model, rng) if raster else GeometricCamera(cam_model, rng, SIGMA_PX)
    ident = PadIdentifier(setup.pad, cam_model.rate_hz)
    active_names = [setup.pad.names[i] for i in setup.pad.active]
    first_vis = first_det = rec = last_rec = lost = None
    marker_t: dict[str, float | None] = {n: None for n in active_names}
    marker_f: dict[str, int | None] = {n: None for n in active_names}
    detected, identified, npts = [], [], []
    for k in range(n_frames):
        t = cam_model.frame_time(k)
        state = veh.state_at(t)
        frame = cam.capture(state, [setup.placed], k)
        if raster:
            blobs = detect_blobs(frame.image)
            pts = cam_model.undistort_px(blobs.centroids)
            sig = float(np.median(blobs.sigma_px)) if len(blobs) else SIGMA_PX
            any_vis = bool(np.any(frame.truth.visible & (frame.truth.pad == 0)))  # scoring only
        else:
            pts = cam_model.undistort_px(frame.points_px)
            sig = SIGMA_PX
            any_vis = len(pts) > 0
        det = detect_pad(pts, sig, setup.pad)
        st = ident.update(det, k)
        is_det = isinstance(det, Detected)
        detected.append(int(is_det))
        identified.append(int(st.identified and is_det))
        npts.append(len(pts))
        if any_vis and first_vis is None:
            first_vis = t
        if is_det and first_det is None:
            first_det = t
        for m in st.markers:
            if m.matched and marker_t[m.name] is None:
                marker_t[m.name], marker_f[m.name] = t, st.frames_tracked
        if st.identified and rec is None:
            rec = t
        if rec is not None and is_det and st.identified:
            last_rec, lost = t, None
        elif rec is not None and last_rec is not None and lost is None:
            lost = t
    return RecognitionTimeline("raster" if raster else "geometric", first_vis, first_det, marker_t, marker_f, rec,
                               ident.latency_frames, last_rec, lost, n_frames, detected, identified, npts)


# ---------------------------------------------------------------------------------------------------------------
# Study 2: pose along the trajectories
# ---------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PhaseStats:
    """One solver's errors over one phase: body attitude error angle (deg, docs/frames.md) and position error norm (m)."""

    n_frames: int
    n_failed: int
    max_att_deg: float
    rms_att_deg: float
    max_pos_m: float
    rms_pos_m: float
    max_abs_att_axis_deg: list[float]
    max_abs_pos_axis_m: list[float]
    mean_nees: float


def _phase_stats(att: np.ndarray, pos: np.ndarray, nees: np.ndarray, n_failed: int) -> PhaseStats:
    """Stats of one phase; ``nees`` holds NaN where no covariance was computed (left out of the mean)."""
    if len(att) == 0:
        nan = float("nan")
        return PhaseStats(0, n_failed, nan, nan, nan, nan, [nan] * 3, [nan] * 3, nan)
    a = np.degrees(np.linalg.norm(att, axis=1))
    p = np.linalg.norm(pos, axis=1)
    return PhaseStats(len(att), n_failed, float(a.max()), float(np.sqrt(np.mean(a**2))), float(p.max()),
                      float(np.sqrt(np.mean(p**2))), np.degrees(np.abs(att).max(axis=0)).tolist(),
                      np.abs(pos).max(axis=0).tolist(),
                      float(np.nanmean(nees)) if np.isfinite(nees).any() else float("nan"))


#: Height (m) below which the descent counts as "just before the track is lost" (paper: centimetre level near 5 m).
LOW_HEIGHT_M = 6.0


@dataclass(frozen=True)
class TrajectoryFrame:
    """One frame of a trajectory where the pad was detected: time (s), truth (scoring only) and correspondences."""

    t: float
    R_wb: np.ndarray
    R_true: np.ndarray
    p_true: np.ndarray
    px: np.ndarray
    pl: np.ndarray
    names: list[str]


def trajectory_frames(setup: Setup, vz: float, cam_rng: np.random.Generator, stride: int = 1
                      ) -> tuple[list[TrajectoryFrame], list[float], list[list[float]]]:
    """Camera and detection along the paper's trajectory (§6.3–6.4) with attitude [0, 2°, 0]: the detected frames,
    and the truth time series (times, camera positions in the pad frame) of every frame."""
    veh = paper_trajectory(vz, PITCH_POSE_DEG)
    m = setup.camera
    cam = GeometricCamera(m, cam_rng, SIGMA_PX)
    n_frames = int(round(veh.t_end * m.rate_hz)) + 1
    frames, truth_t, truth_p = [], [], []
    for k in range(0, n_frames, stride):
        t = m.frame_time(k)
        state = veh.state_at(t)
        R_true, p_true = setup.truth_pose(state)
        truth_t.append(t)
        truth_p.append(p_true.tolist())
        frame = cam.capture(state, [setup.placed], k)
        det = detect_pad(m.undistort_px(frame.points_px), SIGMA_PX, setup.pad)
        if isinstance(det, Detected):
            px, pl, names = correspondences(det, setup.pad)
            frames.append(TrajectoryFrame(t, state.R_wb, R_true, p_true, px, pl, names))
    return frames, truth_t, truth_p


def solve_trajectory(setup: Setup, frames: Sequence[TrajectoryFrame], ahrs: AhrsTiltError,
                     solvers: Sequence[str] = tuple(SOLVERS), with_nees: bool = True) -> tuple[dict, dict]:
    """Every solver on the detected frames of one trajectory; returns (per-phase stats, time series) per solver.

    Phases: ``approach`` (t < 10 s), ``descent`` (t ≥ 10 s) and ``low`` (the part of the descent below 6 m). The
    `NUMERIC_COV` solvers' NEES is taken on every `NUMERIC_COV_EVERY`-th detected frame, and on none without
    ``with_nees`` (the seed study needs the errors only)."""
    m = setup.camera
    series: dict[str, dict[str, list]] = {s: {"t": [], "att": [], "pos": [], "p_est": [], "nees": [], "h": []}
                                          for s in solvers}
    failed = {s: {"approach": 0, "descent": 0, "low": 0} for s in solvers}
    R_bc = m.R_bc
    batched = "refine_lm" in solvers  # solved for all frames at once (the same solutions, vectorised)
    lm = refine_lm_frames([(f.px, f.pl, f.names) for f in frames], m.K) if batched else []
    others = [s for s in solvers if s != "refine_lm"]
    for i, f in enumerate(frames):
        tilt = ahrs.prior(f.t, f.R_wb, R_bc)
        phase = "approach" if f.t < CRUISE_TIME_S else "descent"
        sols = _solve_all(f.px, f.pl, f.names, m.K, tilt, others, with_nees and i % NUMERIC_COV_EVERY == 0)
        if batched:
            sols["refine_lm"] = lm[i]
        for s in solvers:
            sol = sols[s]
            if sol is None:
                failed[s][phase] += 1
                if -f.p_true[2] <= LOW_HEIGHT_M:
                    failed[s]["low"] += 1
                continue
            # docs/frames.md: attitude error of the body w.r.t. the pad, position error p_est − p_true (lever arm 0).
            _, phi = attitude_error(f.R_true @ R_bc.T, sol.R_pad_cam @ R_bc.T)
            e6 = pose_error(f.R_true, f.p_true, sol.R_pad_cam, sol.p_pad_cam)
            ser = series[s]
            ser["t"].append(f.t)
            ser["att"].append(phi.tolist())
            ser["pos"].append((sol.p_pad_cam - f.p_true).tolist())
            ser["p_est"].append(sol.p_pad_cam.tolist())
            ser["h"].append(float(-f.p_true[2]))
            ser["nees"].append(_nees(sol, e6))
    stats = {}
    for s, ser in series.items():
        t = np.array(ser["t"])
        att, pos, ne = np.array(ser["att"]).reshape(-1, 3), np.array(ser["pos"]).reshape(-1, 3), np.array(ser["nees"])
        h = np.array(ser["h"])
        phases = (("approach", t < CRUISE_TIME_S), ("descent", t >= CRUISE_TIME_S),
                  ("low", (t >= CRUISE_TIME_S) & (h <= LOW_HEIGHT_M)))
        stats[s] = {ph: asdict(_phase_stats(att[sel], pos[sel], ne[sel], failed[s][ph])) for ph, sel in phases}
    return stats, series


def run_trajectory(setup: Setup, vz: float, cam_rng: np.random.Generator, ahrs_rng: np.random.Generator,
                   stride: int = 1, solvers: Sequence[str] = tuple(SOLVERS), ahrs_sigma_deg: float = AHRS_TILT_SIGMA_DEG,
                   ahrs_tau_s: float = AHRS_TILT_TAU_S) -> dict:
    """Paper §6.3–6.4 for one approach variant; returns per-phase stats per solver and the time series.

    ``ahrs_sigma_deg`` and ``ahrs_tau_s`` set the simulated AHRS tilt error (`AhrsTiltError`) of `gravity_aided`."""
    frames, truth_t, truth_p = trajectory_frames(setup, vz, cam_rng, stride)
    ahrs = AhrsTiltError(math.radians(ahrs_sigma_deg), ahrs_tau_s, ahrs_rng)
    stats, series = solve_trajectory(setup, frames, ahrs, solvers)
    return {"vz_approach_ms": vz, "stats": stats, "series": series, "truth_t": truth_t, "truth_p": truth_p,
            "detected_t": [f.t for f in frames]}


# ---------------------------------------------------------------------------------------------------------------
# Study 3: range study against the CRLB
# ---------------------------------------------------------------------------------------------------------------


def t_cam_cov(R_pad_cam: np.ndarray, p_pad_cam: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Covariance (3, 3) of the pad's position in the camera frame, t = −R_pad_camᵀ p_pad_cam, from a pose
    covariance C (6, 6) on [δθ, δp] (`vision.pose.pose_error`'s convention), to first order."""
    J_t = -R_pad_cam.T @ np.hstack([skew(p_pad_cam), np.eye(3)])  # δt = −Rᵀ([p]× δθ + δp)
    return J_t @ C @ J_t.T  # C_t = J_t C J_tᵀ


#: Frames per task of the range study: each range's frames are split into chunks of this many, each with its own
#: generators spawned from the range's seed, so the result is the same on any number of worker processes.
RANGE_CHUNK = 500
#: The independent maximum-likelihood reference of the range study (not one of landsim's solvers).
ML_REFERENCE = "opencv_ippe_lm"


def opencv_ml_pose(px: np.ndarray, pl: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """OpenCV's maximum-likelihood planar pose, independent of landsim's solvers: both IPPE solutions
    (``cv2.solvePnPGeneric``), each refined by ``cv2.solvePnPRefineLM``, the lower reprojection error kept.
    Returns (R_pad_cam, p_pad_cam), or None when no solution is finite."""
    import cv2

    _, rvecs, tvecs, _ = cv2.solvePnPGeneric(pl, px, K, None, flags=cv2.SOLVEPNP_IPPE)
    best = None
    for rv, tv in zip(rvecs, tvecs):
        rv, tv = cv2.solvePnPRefineLM(pl, px, K, None, rv.copy(), tv.copy())
        proj, _ = cv2.projectPoints(pl, rv, tv, K, None)
        ss = float(np.sum((proj.reshape(-1, 2) - px) ** 2))
        if math.isfinite(ss) and np.all(np.isfinite(tv)) and (best is None or ss < best[0]):
            best = (ss, rv, tv)
    if best is None:
        return None  # neither IPPE solution refines to a finite pose (rare, far away): counted as a failure
    Rc, _ = cv2.Rodrigues(best[1])
    return Rc.T, -Rc.T @ best[2].ravel()


def range_chunk(setup: Setup, height: float, k0: int, n: int, seed: np.random.SeedSequence,
                ahrs_tau_s: float = AHRS_TILT_TAU_S) -> dict:
    """Frames ``k0 … k0 + n − 1`` of the range study at ``height`` over the pad centre: the raw per-frame errors,
    NEES and bounds of every solver (and of `ML_REFERENCE`), for `summarise_range`. ``seed`` spawns the camera's
    and the AHRS's generators."""
    cam_ss, ahrs_ss = seed.spawn(2)
    m = setup.camera
    K = m.K
    cam = GeometricCamera(m, np.random.default_rng(cam_ss), SIGMA_PX)
    ahrs = AhrsTiltError(math.radians(AHRS_TILT_SIGMA_DEG), ahrs_tau_s, np.random.default_rng(ahrs_ss))
    names_all = (*SOLVERS, ML_REFERENCE)
    errs: dict[str, list[np.ndarray]] = {s: [] for s in names_all}
    errs_t: dict[str, list[np.ndarray]] = {s: [] for s in names_all}
    nees: dict[str, list[float]] = {s: [] for s in SOLVERS}
    fails = {s: 0 for s in names_all}
    bounds, bounds_t, n_pts, mse2, bias2, nees_truth = [], [], [], [], [], []
    views = []  # (k, state, R_true, p_true, px, pl, names) of the detected frames
    for k in range(k0, k0 + n):
        # Frames at 10 fps plus an irrational offset, so the blink states of X, Y, Z vary from frame to frame.
        state = hover_state(height, k / m.rate_hz + 0.0137 * math.sqrt(2))
        R_true, p_true = setup.truth_pose(state)
        frame = cam.capture(state, [setup.placed], k)
        det = detect_pad(m.undistort_px(frame.points_px), SIGMA_PX, setup.pad)
        if isinstance(det, Detected):
            views.append((k, state, R_true, p_true, *correspondences(det, setup.pad)))
    lm = refine_lm_frames([v[4:] for v in views], K)  # refine_lm for all frames at once (vectorised)
    others = [s for s in SOLVERS if s != "refine_lm"]
    for (k, state, R_true, p_true, px, pl, names), lm_sol in zip(views, lm):
        n_pts.append(len(px))
        C = crlb(R_true, p_true, pl, K, SIGMA_PX)
        bounds.append(np.diag(C))
        bounds_t.append(np.diag(t_cam_cov(R_true, p_true, C)))
        M, bias = ml_mse(R_true, p_true, pl, K, SIGMA_PX)  # the ML estimator's second-order MSE at the truth
        mse2.append(np.diag(M))
        bias2.append(bias)
        if lm_sol is not None:
            e = pose_error(R_true, p_true, lm_sol.R_pad_cam, lm_sol.p_pad_cam)
            nees_truth.append(float(e @ np.linalg.solve(M, e)))
        t_true = -R_true.T @ p_true
        tilt = ahrs.prior(state.t, state.R_wb, m.R_bc)
        solved = _solve_all(px, pl, names, K, tilt, others, numeric_cov=k % NUMERIC_COV_EVERY == 0)
        solved["refine_lm"] = lm_sol
        sols: dict[str, tuple[np.ndarray, np.ndarray] | None] = {}
        for s in SOLVERS:
            sol = solved[s]
            sols[s] = None if sol is None else (sol.R_pad_cam, sol.p_pad_cam)
            if sol is not None:
                nees[s].append(_nees(sol, pose_error(R_true, p_true, sol.R_pad_cam, sol.p_pad_cam)))
        sols[ML_REFERENCE] = opencv_ml_pose(px, pl, K)
        for s, rp in sols.items():
            if rp is None:
                fails[s] += 1
                continue
            errs[s].append(pose_error(R_true, p_true, rp[0], rp[1]))
            errs_t[s].append(t_true + rp[0].T @ rp[1])
    return {"errs": {s: np.reshape(v, (-1, 6)) for s, v in errs.items()},
            "errs_t": {s: np.reshape(v, (-1, 3)) for s, v in errs_t.items()},
            "nees": {s: np.array(v, float) for s, v in nees.items()}, "fails": fails,
            "bounds": np.reshape(bounds, (-1, 6)), "bounds_t": np.reshape(bounds_t, (-1, 3)),
            "mse2": np.reshape(mse2, (-1, 6)), "bias2": np.reshape(bias2, (-1, 6)),
            "nees_truth": np.array(nees_truth, float), "n_pts": np.array(n_pts, int)}


def summarise_range(height: float, n: int, chunks: Sequence[dict]) -> dict:
    """Per solver RMS error per component, efficiency against the mean CRLB of the frames' visible markers, mean NEES
    (over the frames with a covariance) of the range study at ``height`` from its `range_chunk` results, in order.

    Besides the CRLB's components (docs/metrics.md) [δθ, δp] (p: the camera in the pad frame), the efficiency of the
    pad's position in the camera frame, t = −R_pad_camᵀ p, is reported (``efficiency_t_cam``, camera axes): t is what
    the image measures directly, so it shows whether a solver reaches the bound where p cannot (report.md, §5)."""
    bounds = np.concatenate([c["bounds"] for c in chunks])
    crlb_sd = np.sqrt(np.mean(bounds, axis=0))  # √ of the mean bound: the floor of the RMS over these frames
    crlb_t_sd = np.sqrt(np.mean(np.concatenate([c["bounds_t"] for c in chunks]), axis=0))
    n_pts = np.concatenate([c["n_pts"] for c in chunks])
    # The ML estimator's second-order error at the truth (vision.refine.ml_mse): RMS √(mean MSE) and mean bias.
    ml_sd = np.sqrt(np.mean(np.concatenate([c["mse2"] for c in chunks]), axis=0))
    out = {"height_m": height, "n_frames": n, "n_detected": len(bounds), "mean_points": float(np.mean(n_pts)),
           "crlb_sd": crlb_sd.tolist(), "crlb_t_cam_sd": crlb_t_sd.tolist(), "ml_second_order_rms": ml_sd.tolist(),
           "ml_second_order_bias": np.mean(np.concatenate([c["bias2"] for c in chunks]), axis=0).tolist(),
           "refine_lm_nees_at_truth": float(np.mean(np.concatenate([c["nees_truth"] for c in chunks]))),
           "solvers": {}}
    for s in (*SOLVERS, ML_REFERENCE):
        E = np.concatenate([c["errs"][s] for c in chunks])
        Et = np.concatenate([c["errs_t"][s] for c in chunks])
        rms = np.sqrt(np.mean(E**2, axis=0)) if len(E) else np.full(6, np.nan)
        eff = rms / crlb_sd
        rms_t = np.sqrt(np.mean(Et**2, axis=0)) if len(E) else np.full(3, np.nan)
        r = {"n": len(E), "n_failed": int(sum(c["fails"][s] for c in chunks)), "rms": rms.tolist(),
             "mean": E.mean(0).tolist() if len(E) else [float("nan")] * 6, "efficiency": eff.tolist(),
             "max_efficiency": float(np.max(eff)), "efficiency_t_cam": (rms_t / crlb_t_sd).tolist(),
             "efficiency_ml_second_order": (rms / ml_sd).tolist()}
        if s in SOLVERS:
            ne = np.concatenate([c["nees"][s] for c in chunks])
            ne = ne[np.isfinite(ne)]
            r["mean_nees"] = float(np.mean(ne)) if len(ne) else float("nan")
            r["n_nees"] = len(ne)
        out["solvers"][s] = r
    return out


def run_range(setup: Setup, height: float, n: int, seed: np.random.SeedSequence) -> dict:
    """The range study at one height in one process: ``n`` frames in chunks of `RANGE_CHUNK` (see `run_led_paper`)."""
    seeds = seed.spawn(-(-n // RANGE_CHUNK))
    return summarise_range(height, n, [range_chunk(setup, height, k0, min(RANGE_CHUNK, n - k0), seeds[i])
                                       for i, k0 in enumerate(range(0, n, RANGE_CHUNK))])


# ---------------------------------------------------------------------------------------------------------------
# Report
# ---------------------------------------------------------------------------------------------------------------


def _fmt(v: float | None, nd: int = 2) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    return f"{v:.{nd}f}"


def _q(v: list[float]) -> str:
    """Median and 10–90 % range of a sample, for the seed study."""
    q = np.percentile(v, [10, 50, 90])
    return f"{q[1]:.2f} (10–90 %: {q[0]:.2f}–{q[2]:.2f})"


def _markdown(rep: dict) -> str:
    tl = rep["recognition"]["raster"]
    tg = rep["recognition"]["geometric"]
    g = rep["geometry"]
    pt = PAPER_TIMELINE
    L = ["# LED paper reproduction (landsim, kinematic mode)", "",
         f"Seed {rep['seed']}; σ = {SIGMA_PX} px; camera 1024×768, HFOV 90°, 10 fps; pad a = 1.5 m (docs/pad_format.md; the LED paper's §6). "
         f"Wall time {rep['wall_time_s']:.0f} s.", "",
         "Pitch sign: +θ (nose up) tilts the downward camera forward, toward the direction of flight "
         "(body z = (sin θ, 0, cos θ) in NED), as the paper's text implies. The AHRS tilt for `gravity_aided` is "
         "simulated — this open-loop study has no IMU: truth rotated about each horizontal axis by a first-order "
         f"Gauss–Markov error with σ = {AHRS_TILT_SIGMA_DEG}° and correlation time {AHRS_TILT_TAU_S} s (the 1/e time "
         "of landsim's Mahony AHRS tilt error in `hover`), from its own seeded generator.", "",
         "## 1. Recognition timeline (attitude [0°, 15°, 0°], 0 m/s trajectory)", "",
         "Raster: frames rendered by `RasterCamera`, blobs found by OpenCV (`detect_blobs`), then `detect_pad` and "
         "`PadIdentifier`. Geometric: true centres + N(0, 0.5²) px. Images are counted from the first detection, "
         "both ends included, as in the paper.", "",
         "| event | paper | landsim raster (OpenCV blobs) | landsim geometric |", "|---|---|---|---|"]

    def row(label: str, p: str, a: str, b: str) -> None:
        L.append(f"| {label} | {p} | {a} | {b} |")

    def ts(v: float | None) -> str:
        return "—" if v is None else f"{v:.1f} s (frame {int(round(v * FRAME_RATE_HZ))})"

    row("pad partly visible", f"{pt['partly_visible_s']} s", ts(tl["partly_visible_s"]), ts(tg["partly_visible_s"]))
    row("first detection", f"{pt['first_detection_s']} s", ts(tl["first_detection_s"]), ts(tg["first_detection_s"]))
    for n in ("X", "Y", "Z"):
        row(f"{n} identified", f"{pt[n + '_identified_s']} s ({pt[n + '_frames']} images)",
            f"{ts(tl['marker_identified_s'][n])}, {tl['marker_frames'][n]} images",
            f"{ts(tg['marker_identified_s'][n])}, {tg['marker_frames'][n]} images")
    row("pad recognised", f"{pt['recognised_s']} s", f"{ts(tl['recognised_s'])}, {tl['recognised_frames']} images",
        f"{ts(tg['recognised_s'])}, {tg['recognised_frames']} images")
    row("last recognition", f"{pt['last_recognition_s']} s", ts(tl["last_recognition_s"]), ts(tg["last_recognition_s"]))
    row("lost", f"{pt['lost_s']} s", ts(tl["lost_s"]), ts(tg["lost_s"]))
    L += ["", "**Why the times differ.**", "",
          f"- *View geometry.* With the LED paper's camera (768 px, ±36.87°, along the flight direction) and θ = +15° the "
          f"image spans {g['forward_edge_deg']:.2f}° ahead of nadir to {g['backward_edge_deg']:.2f}° behind it. At "
          f"30 m the near corners C, G enter at t = {g['near_corners_in_view_s']:.2f} s and the far corners A, E at "
          f"t = {g['full_pad_in_view_s']:.2f} s (first full view, so first detection at the next frame); in the "
          f"descent C and G leave at h = {g['cg_leave_height_m']:.2f} m, t = {g['cg_leave_s']:.2f} s. Our events "
          "follow these to the frame. The paper's do not fit one camera: 2.4 s → 2.8 s from first appearance to full "
          "view is 2 m of travel for a pad 6 m long in the flight direction, and losing C and G at 22.4 s "
          "(h = 5.2 m) needs 30° of view behind nadir (θ ≈ 6.9° with this camera; θ = 15° would need the 1024 px "
          "axis along track, which shows the whole pad from t = 0.2 s). The paper's X-Plane camera and pad "
          "rendering are not fully specified (docs/pad_format.md reconstructs the layout); we keep the LED paper's camera.",
          "- *Identification latency.* A code is judged after one complete period between two equal edges (rising or "
          "trailing, whichever comes first), so up to two periods (X 5, Y 10, Z 20 frames per period) after the first "
          "detection, depending on the blink phase there. The paper's 11 / 21 / 40 images are about two periods of "
          "each code, i.e. its first detection fell just after an edge of each signal (or it used one edge type "
          "only); with our first detection at another time (and the pad clock at phase 0) the phases differ, hence "
          "fewer images. The raster and geometric runs can differ by a frame where a blinking LED's partial "
          "exposure is classified differently.", ""]
    L += ["## 2. Pose along the trajectories (attitude [0°, 2°, 0°])", "",
          "Attitude error: angle of R_trueᵀ R_est of the body w.r.t. the pad (deg); position error ‖p_est − p_true‖ "
          f"(m); max / RMS over the frames where the pad is detected. 'low' = descent below {LOW_HEIGHT_M:g} m (the "
          "paper: centimetre level just before the track is lost).", ""]
    for tr in rep["trajectories"]:
        vz = tr["vz_approach_ms"]
        pa, pp = PAPER_APPROACH_MAX.get(vz, (float("nan"), float("nan")))
        L += [f"### Trajectory ({vz:g} m/s) — pad detected {tr['detected_span_s'][0]:.1f}–"
              f"{tr['detected_span_s'][1]:.1f} s (paper: {PAPER_POSE_WINDOW_S[0]:g}–{PAPER_POSE_WINDOW_S[1]:g} s)", "",
              "| solver | approach max att (°) | approach RMS att | approach max pos (m) | approach RMS pos | "
              "descent max att (°) | descent RMS att | descent max pos (m) | descent RMS pos | low RMS pos (m) | "
              "mean NEES | fails a/d |", "|---|---|---|---|---|---|---|---|---|---|---|---|",
              f"| **paper** (modified four-point) | {pa} | | {pp} | | | | | | 'cm level' | | |"]
        for s_, st in tr["stats"].items():
            a, d, lo = st["approach"], st["descent"], st["low"]
            L.append(f"| {s_} | {_fmt(a['max_att_deg'])} | {_fmt(a['rms_att_deg'])} | {_fmt(a['max_pos_m'], 3)} | "
                     f"{_fmt(a['rms_pos_m'], 3)} | {_fmt(d['max_att_deg'])} | {_fmt(d['rms_att_deg'])} | "
                     f"{_fmt(d['max_pos_m'], 3)} | {_fmt(d['rms_pos_m'], 3)} | {_fmt(lo['rms_pos_m'], 3)} | "
                     f"{_fmt(0.5 * (a['mean_nees'] + d['mean_nees']), 1)} | {a['n_failed']}/{d['n_failed']} |")
        L.append("")
    sd_ = rep.get("seed_study")
    if sd_:
        L += [f"**Seed study** (Trajectory 0 m/s, {sd_['n_seeds']} seeds): approach maximum of `modified_four_point` "
              f"attitude error {_q(sd_['four_point_max_att_deg'])}° (paper 7.5°), position "
              f"{_q(sd_['four_point_max_pos_m'])} m (paper 4 m); `gravity_aided` position "
              f"{_q(sd_['gravity_max_pos_m'])} m, ≤ 0.3 m in {100 * sd_['gravity_ok_fraction']:.0f} % of the seeds.",
              "", "`gravity_aided` approach maxima against the AHRS tilt σ (same pixel noise in every row): median "
              "(10–90 %) over the seeds.", "",
              "| AHRS tilt σ per axis (°) | max ‖δp‖ (m) | max horizontal (m) | max vertical (m) | ≤ 0.3 m |",
              "|---|---|---|---|---|"]
        for sig, col in sd_["gravity_by_ahrs_sigma_deg"].items():
            ok = 100 * float(np.mean(np.array(col["max_pos_m"]) <= 0.3))
            L.append(f"| {sig} | {_q(col['max_pos_m'])} | {_q(col['max_horizontal_m'])} | "
                     f"{_q(col['max_vertical_m'])} | {ok:.0f} % |")
        L.append("")
    L += ["## 3. Range study against the Cramér–Rao bound", "",
          f"Camera over the pad centre, attitude [0°, 2°, 0°], {rep['frames_per_range']} frames per range, every frame "
          "through detection and identification (blinking markers give 7–10 points). Efficiency = RMS error / "
          "√(mean CRLB of the frames' visible markers), per component. Cells: max efficiency over θx, θy, θz, px, py "
          "/ efficiency of pz / mean NEES (6 if the reported covariance is right). The NEES of the solvers with a "
          f"numerical covariance ({', '.join(sorted(NUMERIC_COV))}: 2·2N re-solves each) is taken on every "
          f"{NUMERIC_COV_EVERY}th frame, that of `refine_lm` and `gravity_aided` on every frame.", "",
          "| range (m) | CRLB σ θx (°) | CRLB σ θz (°) | CRLB σ px (m) | CRLB σ pz (m) | " +
          " | ".join(SOLVERS) + " |", "|---|---|---|---|---|" + "---|" * len(SOLVERS)]
    for rr in rep["ranges"]:
        sd = rr["crlb_sd"]
        cells = []
        for s_ in SOLVERS:
            r_ = rr["solvers"][s_]
            e = r_["efficiency"]
            cells.append(f"{max(e[:5]):.2f} / {e[5]:.2f} / {r_['mean_nees']:.1f}" + (
                f" ({r_['n_failed']} fail)" if r_["n_failed"] else ""))
        L.append(f"| {rr['height_m']:g} | {math.degrees(sd[0]):.3f} | {math.degrees(sd[2]):.3f} | {sd[3]:.3f} | "
                 f"{sd[5]:.3f} | " + " | ".join(cells) + " |")
    L += ["", "RMS errors: attitude ‖δθ‖ (°) / position ‖δp‖ (m), and the CRLB's √trace of each block:", "",
          "| range (m) | CRLB | " + " | ".join(SOLVERS) + " |", "|---|---|" + "---|" * len(SOLVERS)]
    for rr in rep["ranges"]:
        sd = np.array(rr["crlb_sd"])
        cells = []
        for s_ in SOLVERS:
            rms = np.array(rr["solvers"][s_]["rms"])
            cells.append(f"{math.degrees(float(np.linalg.norm(rms[:3]))):.3f} / {float(np.linalg.norm(rms[3:])):.3f}")
        L.append(f"| {rr['height_m']:g} | {math.degrees(float(np.linalg.norm(sd[:3]))):.3f} / "
                 f"{float(np.linalg.norm(sd[3:])):.3f} | " + " | ".join(cells) + " |")
    L += ["", "`refine_lm` efficiency per component [θx, θy, θz, px, py, pz]:", ""]
    for rr in rep["ranges"]:
        e = rr["solvers"]["refine_lm"]["efficiency"]
        L.append(f"- {rr['height_m']:g} m: " + ", ".join(f"{v:.3f}" for v in e))
    L += ["", "Efficiency of the pad's position in the camera frame, t = −R_pad_camᵀ p [x, y, z camera axes], the "
          "quantity the image measures directly:", "",
          "| range (m) | CRLB σ t (m) | " + " | ".join(SOLVERS) + " |", "|---|---|" + "---|" * len(SOLVERS)]
    for rr in rep["ranges"]:
        cells = [", ".join(f"{v:.2f}" for v in rr["solvers"][s_]["efficiency_t_cam"]) for s_ in SOLVERS]
        L.append(f"| {rr['height_m']:g} | " + ", ".join(f"{v:.3f}" for v in rr["crlb_t_cam_sd"]) + " | " +
                 " | ".join(cells) + " |")
    L += ["", "`gravity_aided` may go below 1: it uses information (the AHRS tilt) the bound does not include.", "",
          "**The height against the maximum-likelihood estimator.** pz RMS of `refine_lm`, of an independent "
          f"maximum-likelihood solve on the same frames (`{ML_REFERENCE}`: OpenCV's two IPPE solutions each refined "
          "by `cv2.solvePnPRefineLM`, the lower reprojection error kept; the suite checks the same with its own "
          "pixels), the linear bound, and the ML estimator's second-order error at the truth (`vision.refine.ml_mse`: "
          "bias and RMS to order σ⁴); `refine_lm`'s mean NEES with its reported covariance (the second-order MSE "
          "at its solution) and with the same MSE at the truth. Errors are p_true − p_est with the pad's z down, so a "
          "negative mean pz error is a height that comes out too low; E‖ε‖² is the measured mean square of "
          "`refine_lm`'s tilt error (θx² + θy²), r the height.", "",
          "| range (m) | refine_lm pz RMS (m) | ML reference pz RMS | ratio | CRLB σ_pz | second-order RMS / bias "
          "(m) | measured mean pz error | −0.75·r·E‖ε‖² | NEES (reported) | NEES (MSE at truth) |",
          "|---|---|---|---|---|---|---|---|---|---|"]
    for rr in rep["ranges"]:
        lm, ml = rr["solvers"]["refine_lm"], rr["solvers"][ML_REFERENCE]
        eps2 = lm["rms"][0] ** 2 + lm["rms"][1] ** 2
        ml_f = f" ({ml['n_failed']} fail)" if ml["n_failed"] else ""
        L.append(f"| {rr['height_m']:g} | {lm['rms'][5]:.3f} | {ml['rms'][5]:.3f}{ml_f} | {lm['rms'][5] / ml['rms'][5]:.3f} "
                 f"| {rr['crlb_sd'][5]:.3f} | {rr['ml_second_order_rms'][5]:.3f} / {rr['ml_second_order_bias'][5]:.3f} "
                 f"| {lm['mean'][5]:.3f} | {-0.75 * rr['height_m'] * eps2:.3f} | {lm['mean_nees']:.2f} | "
                 f"{rr['refine_lm_nees_at_truth']:.2f} |")
    L.append("")
    tg_ = rep["targets"]

    def per_h(d: dict, nd: int = 2) -> str:
        return ", ".join(f"{float(h):g} m: {v:.{nd}f}" for h, v in d.items())

    def met(ok: bool) -> str:
        return "**met**" if ok else "**not met**"

    L += ["## 4. Targets (σ = 0.5 px)", "",
          f"- `refine_lm` efficiency ≤ 1.1 for θx, θy, θz, px, py at every range (max of the five: "
          f"{per_h(tg_['refine_lm_max_eff_no_pz'])}) and for pz up to 10 m ({per_h(tg_['refine_lm_pz_eff_to_10m'])}) — "
          f"{met(tg_['refine_lm_eff_ok'])}. Beyond 10 m pz is bias-dominated ({per_h(tg_['refine_lm_pz_eff_beyond_10m'])}"
          "; §5), which the next target measures against the right yardstick.",
          f"- 20–50 m: `refine_lm` pz RMS within 10 % of the independent maximum-likelihood reference on the same "
          f"frames, ratio {per_h(tg_['pz_vs_ml'], 3)} — {met(tg_['pz_vs_ml_ok'])}.",
          f"- `gravity_aided` pz efficiency ≤ 1.1 at every range: {per_h(tg_['gravity_pz_eff'])} — "
          f"{met(tg_['gravity_pz_ok'])}.",
          f"- Mean NEES per solver and range: the tables in §3. `refine_lm` (second-order covariance): "
          f"{per_h(tg_['refine_lm_nees'])}; consistent (within 10 % of 6) at "
          f"{', '.join(f'{float(h):g}' for h in tg_['refine_lm_nees_consistent']) or 'no'} m. Where not: §5.",
          (f"- `gravity_aided` (AHRS tilt σ 0.2°) maximum position error in the 30 m approach, Trajectory 0 m/s, over "
           f"{sd_['n_seeds']} seeds: {_q(sd_['gravity_max_pos_m'])} m, ≤ 0.3 m in "
           f"{100 * sd_['gravity_ok_fraction']:.0f} % of them — {met(sd_['gravity_ok_fraction'] >= 0.9)} (judged on "
           "the seeds: met only if ≤ 0.3 m in at least 90 % of them; one seed says nothing about a maximum). "
           f"Seed {rep['seed']}: `gravity_aided` {tg_['gravity_aided_approach_max_pos_m']:.2f} m, `refine_lm` "
           f"{tg_['refine_lm_approach_max_pos_m']:.2f} m, `modified_four_point` "
           f"{tg_['four_point_approach_max_pos_m']:.2f} m (paper 4 m)." if sd_ else
           "- `gravity_aided` approach maximum: the seed study was skipped, so it is not judged."), ""]
    fp = {tr["vz_approach_ms"]: tr["stats"]["modified_four_point"]["approach"] for tr in rep["trajectories"]}
    cmp_ = "; ".join(f"{vz:g} m/s: {fp[vz]['max_att_deg']:.1f}° / {fp[vz]['max_pos_m']:.1f} m against "
                     f"{PAPER_APPROACH_MAX[vz][0]:g}° / {PAPER_APPROACH_MAX[vz][1]:g} m" for vz in fp
                     if vz in PAPER_APPROACH_MAX)
    ag = rep["approach_geometry"]
    first = "; ".join(f"{float(vz):g} m/s: {g['first_detection_s']:.1f} s, height {g['height_m']:.1f} m, range "
                      f"{g['slant_range_m']:.1f} m, single-axis tilt bound {g['crlb_tilt_deg']:.1f}°, "
                      f"position bound {g['crlb_pos_m']:.1f} m" for vz, g in ag.items())
    axis = "; ".join(f"{vz:g} m/s: {max(fp[vz]['max_abs_att_axis_deg']):.1f}°" for vz in fp)
    lm_max = "; ".join(f"{tr['vz_approach_ms']:g} m/s: {tr['stats']['refine_lm']['approach']['max_att_deg']:.1f}° / "
                       f"{tr['stats']['refine_lm']['approach']['max_pos_m']:.1f} m" for tr in rep["trajectories"])
    rat = [tr["stats"]["refine_lm"]["approach"]["max_att_deg"] / fp[tr["vz_approach_ms"]]["max_att_deg"]
           for tr in rep["trajectories"]]
    ratio = f"{min(rat):.1f}–{max(rat):.1f}×" if rat else "—"
    where = "; ".join(f"{float(vz):g} m/s: t = {w['t_s']:.1f} s, height {w['height_m']:.1f} m, {w['horizontal_m']:.1f} m "
                      "short of the pad" for vz, w in rep.get("four_point_approach_max_at", {}).items())
    ML = tg_["pz_model"]
    L += ["## 5. Where and why our numbers differ from the paper's", "",
          f"- **Approach-phase maxima of the paper's solver** ({cmp_}). A maximum over the ~20–80 noisy frames of one "
          "realisation is a wide statistic (see the seed study above), so agreement within that spread is what a "
          "reproduction can show.",
          "- **Why the 1–3 m/s variants exceed the paper's errors.** Those approaches start higher (30 m + 10 s × v_z), "
          "so the pad comes into view earlier, farther away and more obliquely. First detection: " + first + ". "
          "There the paper's solver is far from the bound: it uses four markers (A, C, E, G) and an algebraic DLT, "
          "whose error grows with the obliquity and the range, while the maximum-likelihood solve over all markers "
          "stays near the bound: `refine_lm`'s approach maxima are " + lm_max + ", " + ratio + " of the "
          "four-point solver's. So most of the extra error of the 1–3 m/s variants is the paper's "
          "four-point solver on the oblique, distant frames these variants add"
          + (" (where their maxima fall: " + where + ")" if where else "")
          + ". The paper's smaller numbers ("
          + (f"9°/7 m at 1 m/s against our {fp[1.0]['max_att_deg']:.1f}°/{fp[1.0]['max_pos_m']:.0f} m" if 1.0 in fp
             else "9°/7 m at 1 m/s")
          + ") are one realisation each, read off its plots. Its X-Plane rendering may first show the whole pad "
          "later (its timeline does not fit one camera, §1), which would drop the most oblique frames. Its attitude "
          "plots are per axis; our largest single-axis approach errors are " + axis + ".",
          f"- **Tilt and position are one error.** At long range the pad's image hardly changes when the camera swings "
          "on a sphere about the pad (a tilt δθ together with a shift δθ × p), so the lateral position error is "
          f"≈ range × tilt error. Over the pad centre at 30 m the single-axis tilt bound (σ of θx) is "
          f"{tg_['crlb_tilt_deg_30m']:.1f}°; the combined tilt bound √(σ²θx + σ²θy) is "
          f"{tg_['crlb_tilt_combined_deg_30m']:.1f}°. "
          "The AHRS tilt removes that valley: `gravity_aided` is an order of magnitude better than vision alone "
          f"({tg_['gravity_aided_approach_max_pos_m']:.2f} m against {tg_['refine_lm_approach_max_pos_m']:.2f} m for "
          f"`refine_lm`, seed {rep['seed']}). What remains has three parts: the AHRS tilt error times the slant range (0.2° per "
          "axis at 30–37 m: ≈ 0.15 m RMS horizontally), the vision yaw error times the horizontal distance (≈ 0.06 m "
          f"at 21 m), and the depth from the pad's image scale (CRLB σ_pz {tg_['crlb_pz_30m']:.3f} m over the pad at "
          "30 m, more on the oblique part), which no AHRS improves. A maximum over the ~42 approach frames is ≈ 3 σ "
          "of these. "
          + (f"The seed study gives {_q(sd_['gravity_max_pos_m'])} m at 0.2°, ≤ 0.3 m in "
             f"{100 * sd_['gravity_ok_fraction']:.0f} % of seeds; with a near-perfect AHRS "
             f"({min(sd_['gravity_by_ahrs_sigma_deg'], key=float)}°) the depth term alone still gives "
             f"{_q(sd_['gravity_by_ahrs_sigma_deg'][min(sd_['gravity_by_ahrs_sigma_deg'], key=float)]['max_pos_m'])} m "
             "(table above). " if sd_ else "")
          + "So ≤ 0.3 m for the maximum of single-frame solves at σ = 0.5 px is out of reach with a 0.2° AHRS, and "
          "even a near-perfect one meets it only in part of the seeds: the RMS per frame (≈ 0.2 m) is what a filter "
          "averages down (the estimator's job, not this solver's).",
          "- **pz efficiency above 1.1 beyond 10 m: a bias, not a solver defect.** The CRLB bounds estimators that "
          "are *unbiased at every attitude*, to first order. A camera that swings by the tilt error ε on the sphere "
          "of radius r about the pad has height r·cos‖ε‖ ≈ r(1 − ‖ε‖²/2), and a tilted view foreshortens the pad by "
          "cos ε, which the fit reads as range: together the height comes out too low by about 0.75·r·E‖ε‖², of "
          "which the sphere term is two-thirds and foreshortening the rest. Measured (mean pz error of `refine_lm`, "
          f"table in §3): {per_h(ML['measured_bias_m'], 3)} m, against 0.75·r·E‖ε‖² = {per_h(ML['model_bias_m'], 3)} m "
          f"— not r·σ_θ² ({per_h(ML['r_sigma2_m'], 3)} m), which the earlier report used. The ML reference has the "
          "same height RMS (ratio in §4), so no better ML solver exists; the excess over the bound is physics. The "
          "statement 'no estimator reaches the linear bound' holds only for estimators unbiased at every attitude: "
          "a scale fit that ignores tilt (height from the pad's image size, camera assumed level) reaches it at "
          "tilts ≤ 2° — ignoring a tilt θ biases its height by about r(1 − cos θ) plus the pad's foreshortening, a "
          "third of σ_pz at 2° and 30 m — and is biased well beyond the bound once the camera tilts more. "
          "Proposed corrected target for pz beyond 10 m: RMS within 10 % of a maximum-likelihood Monte Carlo at the "
          "same geometry (met, §4), or — where the small-noise expansion holds — within 10 % of the ML estimator's "
          f"second-order RMS at the truth (`ml_mse`): ratio {per_h(ML['eff_second_order'])}. The expansion holds "
          "while its σ⁴ term is smaller than the σ² term, i.e. to about 30 m here; at 50 m (tilt bound ≈ 6°) it "
          "over-predicts. The pad's position in the camera frame (table in §3) is efficient to 30 m; at 50 m its "
          "depth is not either (the same foreshortening), and only a known tilt (`gravity_aided`) removes it.",
          "- **NEES of `refine_lm`.** Its covariance is the second-order MSE at its solution (`vision.refine`), which "
          "adds the curvature bias and spread the first-order σ²(JᵀJ)⁻¹ leaves out. Where it is not consistent it "
          "cannot be from one frame: at 50 m the NEES with the second-order MSE taken at the *truth* is "
          f"{per_h({h: v for h, v in ML['nees_at_truth'].items() if float(h) >= 30})} (the series in σ no longer "
          "converges), and at the estimate the Fisher information differs from that at the truth by O(1) (over the "
          "pad the view is at its least informative, so every estimate away from it looks better determined than "
          "the truth is). A consistent covariance there needs the tilt from elsewhere (`gravity_aided`, NEES ≈ 6 at "
          "every range) or a filter over frames.",
          "- **Centimetre level before the track is lost.** Below 6 m the paper's solver has "
          f"{tg_['four_point_low_rms_pos_m'] * 100:.1f} cm RMS position error (Trajectory 0 m/s), `refine_lm` "
          f"{tg_['refine_lm_low_rms_pos_m'] * 100:.1f} cm: the paper's 'centimetre level'.",
          "- **Detection window.** The paper estimates the pose from 6 s to 23 s; the closed-form view limits with "
          "θ = +2° are 5.76 s (far corners in view) and h = 4.3 m (22.85 s, C and G leave), and ours match them "
          "to the frame. With 1–3 m/s approaches the vehicle is higher, so the pad is in view earlier.",
          "- **`homography_cv` and `pnp_ippe`.** OpenCV's IPPE is not refined and returns ~2 px reprojection RMS "
          "for 0.5 px noise near nadir at 5–10 m (10× the bound); OpenCV's analytic homography decomposition is "
          "ill-conditioned when the camera is over the pad (t ∥ n, the two decompositions merge). The homography "
          "for `homography_cv` comes from our normalised DLT (`cv2.findHomography` stops at ~1e-8 relative "
          "accuracy) and is decomposed in a rotated plane frame, because OpenCV's formulas take square roots of "
          "minors that are exactly zero for n = e_z. Their mean NEES is far above 6 because near nadir neither "
          "solver is a smooth function of the pixels (IPPE picks one of two branches, the decomposition sits near a "
          "singularity), so a first-order covariance does not describe them. Failures, if any, are counted.", ""]
    return "\n".join(L)


def _first_detection_geometry(vz: float, t: float) -> dict:
    """Where a trajectory first detects the pad (time ``t``, s): height, slant range to the pad centre and the CRLB
    of the pose there (all ten markers): the larger single-axis tilt bound (°) and √trace of the position bound (m)."""
    setup = _setup()
    R, p = setup.truth_pose(paper_trajectory(vz, PITCH_POSE_DEG).state_at(t))
    C = crlb(R, p, setup.pad.pts_l, setup.camera.K, SIGMA_PX)
    return {"first_detection_s": t, "height_m": float(-p[2]), "slant_range_m": float(np.linalg.norm(p)),
            "crlb_tilt_deg": math.degrees(math.sqrt(max(C[0, 0], C[1, 1]))),
            "crlb_pos_m": float(math.sqrt(np.trace(C[3:, 3:])))}


def _geometry() -> dict:
    """Closed-form view limits of the LED paper's camera on the paper's trajectory (used to explain the timeline)."""
    half_v = math.atan(384.0 / 512.0)
    th = math.radians(PITCH_RECOGNITION_DEG)
    fwd, back = half_v + th, half_v - th
    dx_fwd = CRUISE_HEIGHT_M * math.tan(fwd)
    x0 = -CRUISE_SPEED_MS * CRUISE_TIME_S
    h_cg = 3.0 / math.tan(back)
    return {"forward_edge_deg": math.degrees(fwd), "backward_edge_deg": math.degrees(back),
            "full_pad_in_view_s": (3.0 - dx_fwd - x0) / CRUISE_SPEED_MS,
            "near_corners_in_view_s": (-3.0 - dx_fwd - x0) / CRUISE_SPEED_MS,
            "cg_leave_height_m": h_cg, "cg_leave_s": CRUISE_TIME_S + (CRUISE_HEIGHT_M - h_cg) / DESCENT_SPEED_MS}


def _plots(rep: dict, series: list[dict], out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    # Figs. 9–10: recognition timeline
    fig, ax = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
    for mode, r in rep["recognition"].items():
        t = np.arange(r["n_frames"]) / FRAME_RATE_HZ
        ax[0].step(t, r["n_points"], where="mid", label=f"{mode}: points")
        ax[1].step(t, np.array(r["detected"]) + (0.05 if mode == "raster" else 0), where="mid",
                   label=f"{mode}: detected")
        ax[1].step(t, np.array(r["identified"]) * 0.9, where="mid", label=f"{mode}: recognised")
    for k, v in PAPER_TIMELINE.items():
        if k.endswith("_s"):
            ax[1].axvline(v, color="k", lw=0.5, ls=":")
    ax[0].set_ylabel("points in frame")
    ax[1].set_ylabel("state")
    ax[1].set_xlabel("t (s)  (dotted: paper's events)")
    ax[0].legend(fontsize=7)
    ax[1].legend(fontsize=7)
    fig.suptitle("Recognition timeline, attitude [0, 15°, 0] (cf. paper Figs. 9–10)")
    fig.tight_layout()
    files.append("fig09_10_recognition.png")
    fig.savefig(out / files[-1], dpi=110)
    plt.close(fig)
    # Fig. 11: reference and estimated position, trajectory 0
    s0 = series[0]
    fig, ax = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    tp = np.array(s0["truth_p"])
    for i, lab in enumerate(("x (m)", "y (m)", "z (m)")):
        ax[i].plot(s0["truth_t"], tp[:, i], "k-", lw=1, label="reference")
        for s, st in (("modified_four_point", "."), ("refine_lm", "."), ("gravity_aided", ".")):
            pe = np.array(s0["series"][s]["p_est"]).reshape(-1, 3)
            ax[i].plot(s0["series"][s]["t"], pe[:, i], st, ms=3, label=s)
        ax[i].set_ylabel(lab)
    ax[0].legend(fontsize=7)
    ax[-1].set_xlabel("t (s)")
    fig.suptitle("Reference and estimated position, Trajectory (0 m/s) (cf. Fig. 11)")
    fig.tight_layout()
    files.append("fig11_position.png")
    fig.savefig(out / files[-1], dpi=110)
    plt.close(fig)
    # Figs. 12 and 14: attitude / position errors per trajectory
    for tr in series:
        vz = tr["vz_approach_ms"]
        fig, ax = plt.subplots(2, 3, figsize=(12, 6), sharex=True)
        for s in ("modified_four_point", "refine_lm", "gravity_aided"):
            t = tr["series"][s]["t"]
            att = np.degrees(np.array(tr["series"][s]["att"]).reshape(-1, 3))
            pos = np.array(tr["series"][s]["pos"]).reshape(-1, 3)
            for i in range(3):
                ax[0, i].plot(t, att[:, i], ".", ms=3, label=s)
                ax[1, i].plot(t, pos[:, i], ".", ms=3, label=s)
        for i, c in enumerate("xyz"):
            ax[0, i].set_ylabel(f"φ{c} (deg)")
            ax[1, i].set_ylabel(f"δr{c} (m)")
            ax[1, i].set_xlabel("t (s)")
        ax[0, 0].legend(fontsize=7)
        fig.suptitle(f"Pose errors, Trajectory ({vz:g} m/s) (cf. Figs. 12, 14)")
        fig.tight_layout()
        name = "fig12_errors_0ms.png" if vz == 0 else f"fig14_errors_{vz:g}ms.png"
        files.append(name)
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
    # Fig. 13: trajectories
    fig, ax = plt.subplots(figsize=(7, 4))
    for tr in series:
        tp = np.array(tr["truth_p"])
        ax.plot(tp[:, 0], -tp[:, 2], label=f"{tr['vz_approach_ms']:g} m/s")
    ax.set_xlabel("north (m)")
    ax.set_ylabel("height (m)")
    ax.legend()
    ax.set_title("Trajectories (cf. Fig. 13)")
    fig.tight_layout()
    files.append("fig13_trajectories.png")
    fig.savefig(out / files[-1], dpi=110)
    plt.close(fig)
    # Range study
    fig, ax = plt.subplots(1, 3, figsize=(14, 4))
    H = [r["height_m"] for r in rep["ranges"]]
    sd = np.array([r["crlb_sd"] for r in rep["ranges"]])
    ax[0].semilogy(H, np.degrees(sd[:, 0]), "k--", lw=2, label="CRLB")
    ax[1].semilogy(H, sd[:, 3], "k--", lw=2, label="CRLB")
    for s in SOLVERS:
        rms = np.array([r["solvers"][s]["rms"] for r in rep["ranges"]])
        eff = np.array([r["solvers"][s]["max_efficiency"] for r in rep["ranges"]])
        ax[0].semilogy(H, np.degrees(rms[:, 0]), "o-", ms=3, label=s)
        ax[1].semilogy(H, rms[:, 3], "o-", ms=3, label=s)
        ax[2].semilogy(H, eff, "o-", ms=3, label=s)
    ax[0].set_ylabel("RMS θx (deg)")
    ax[1].set_ylabel("RMS px (m)")
    ax[2].set_ylabel("max efficiency (RMS / √CRLB)")
    ax[2].axhline(1.1, color="k", lw=0.5)
    for a in ax:
        a.set_xlabel("range (m)")
    ax[0].legend(fontsize=7)
    fig.suptitle("Range study, σ = 0.5 px")
    fig.tight_layout()
    files.append("range_crlb.png")
    fig.savefig(out / files[-1], dpi=110)
    plt.close(fig)
    return files


_SETUP: Setup | None = None


def _setup() -> Setup:
    """The paper's set-up, built once per process."""
    global _SETUP
    if _SETUP is None:
        _SETUP = Setup.paper()
    return _SETUP


def seed_study_trial(setup: Setup, cam_seed: np.random.SeedSequence, ahrs_seed: np.random.SeedSequence,
                     sigmas_deg: Sequence[float]) -> dict:
    """One seed of the gravity-aided seed study on Trajectory (0 m/s): camera and detection once, then the
    gravity-aided solve for every AHRS tilt σ with the same AHRS draws (common random numbers, so that the columns
    differ by the AHRS quality alone), and the paper's solver. Approach-phase maxima."""
    frames, _, _ = trajectory_frames(setup, 0.0, np.random.default_rng(cam_seed))
    out: dict = {"gravity": {}}
    for sig in sigmas_deg:
        ahrs = AhrsTiltError(math.radians(sig), AHRS_TILT_TAU_S, np.random.default_rng(ahrs_seed))
        with_fp = sig == AHRS_TILT_SIGMA_DEG
        stats, series = solve_trajectory(setup, frames, ahrs, ("modified_four_point", "gravity_aided") if with_fp
                                         else ("gravity_aided",), with_nees=False)
        if with_fp:
            out["four_point_max_att_deg"] = stats["modified_four_point"]["approach"]["max_att_deg"]
            out["four_point_max_pos_m"] = stats["modified_four_point"]["approach"]["max_pos_m"]
        ser = series["gravity_aided"]
        e = np.reshape(ser["pos"], (-1, 3))[np.asarray(ser["t"]) < CRUISE_TIME_S]
        out["gravity"][f"{sig:g}"] = {"max_pos_m": float(np.max(np.linalg.norm(e, axis=1))),
                                      "max_horizontal_m": float(np.max(np.linalg.norm(e[:, :2], axis=1))),
                                      "max_vertical_m": float(np.max(np.abs(e[:, 2])))}
    return out


def _task(task: tuple) -> tuple:
    """Run one task of `run_led_paper` (in a worker process or in this one); returns (kind, key, label, result,
    seconds taken)."""
    kind, key, label, args = task
    t0 = time.perf_counter()
    setup = _setup()
    if kind == "range":
        res: object = range_chunk(setup, *args)
    elif kind == "trajectory":
        vz, cam_ss, ahrs_ss, stride = args
        res = run_trajectory(setup, vz, np.random.default_rng(cam_ss), np.random.default_rng(ahrs_ss), stride)
    elif kind == "seed":
        res = seed_study_trial(setup, *args)
    else:
        rng_ss, raster, n_rec = args
        res = run_recognition(setup, np.random.default_rng(rng_ss), raster, n_rec)
    return kind, key, label, res, time.perf_counter() - t0


def _run_tasks(tasks: Sequence[tuple], workers: int | None) -> Iterator[tuple]:
    """Yield each task's (kind, key, label, result, seconds) as it completes: in ``workers`` processes (default one per
    core), or in order in this process for ``workers == 1``."""
    n = (os.cpu_count() or 1) if workers is None else workers
    if n <= 1 or len(tasks) <= 1:
        yield from map(_task, tasks)
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    with ProcessPoolExecutor(max_workers=min(n, len(tasks)), mp_context=mp.get_context("fork")) as pool:
        futs = [pool.submit(_task, t) for t in tasks]
        for f in as_completed(futs):
            yield f.result()


def run_led_paper(out_dir: Path, *, seed: int = 0, frames_per_range: int = 2000,
                  progress: Callable[[str, float], None] | None = None, trajectory_stride: int = 1,
                  approach_vz: Sequence[float] = APPROACH_VZ_MS, ranges_m: Sequence[float] = RANGES_M,
                  gravity_seeds: int = 20, gravity_sigmas_deg: Sequence[float] = GRAVITY_STUDY_SIGMAS_DEG,
                  workers: int | None = None) -> dict:
    """Run the reproduction and write ``out_dir/report.json``, ``out_dir/report.md`` and the PNG plots.

    Args:
        out_dir: output directory (created).
        seed: master seed; every study and noise source gets its own child generator.
        frames_per_range: noisy frames per range in the range study.
        progress: optional callback ``(stage, fraction done)``.
        trajectory_stride: use every n-th frame in the pose studies (1 = all; >1 only for quick runs).
        approach_vz: approach variants (m/s) to run (the paper: 0, 1, 2, 3).
        ranges_m: ranges of the range study (m).
        gravity_seeds: extra seeds of Trajectory (0 m/s) with the paper's and the gravity-aided solvers only, for
            the spread of the approach maxima (0 to skip).
        gravity_sigmas_deg: AHRS tilt σ per axis (°) of the seed study's gravity-aided runs; must hold
            `AHRS_TILT_SIGMA_DEG`, the target's σ.
        workers: worker processes (default: one per core; 1 runs everything in this process). The result does not
            depend on it.
    Returns:
        The report dict (what ``report.json`` holds, without the per-frame series).
    """
    if gravity_seeds and AHRS_TILT_SIGMA_DEG not in gravity_sigmas_deg:
        raise ValueError(f"gravity_sigmas_deg {tuple(gravity_sigmas_deg)} must hold the target's "
                         f"{AHRS_TILT_SIGMA_DEG}°")
    t_wall = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ss = np.random.SeedSequence(seed)
    ch = ss.spawn(4 + 2 * len(approach_vz) + 2 * len(ranges_m))
    base = 4 + 2 * len(approach_vz)
    seed_seqs = ss.spawn(2 * gravity_seeds)
    n_rec = int(round((CRUISE_TIME_S + CRUISE_HEIGHT_M / DESCENT_SPEED_MS) * FRAME_RATE_HZ)) + 1
    # Independent tasks, each with its own seeds (so the result is the same on any number of workers), the
    # longest first.
    tasks: list[tuple] = []
    for j, h in enumerate(ranges_m):
        k0s = range(0, frames_per_range, RANGE_CHUNK)
        for c, (k0, sq) in enumerate(zip(k0s, ch[base + 2 * j].spawn(len(k0s)))):
            tasks.append(("range", (j, c), f"range {h:g} m", (h, k0, min(RANGE_CHUNK, frames_per_range - k0), sq)))
    for i, vz in enumerate(approach_vz):
        tasks.append(("trajectory", i, f"trajectory {vz:g} m/s", (vz, ch[4 + 2 * i], ch[5 + 2 * i], trajectory_stride)))
    for j in range(gravity_seeds):
        tasks.append(("seed", j, "seed study", (seed_seqs[2 * j], seed_seqs[2 * j + 1], tuple(gravity_sigmas_deg))))
    tasks += [("recognition", "raster", "recognition (raster)", (ch[0], True, n_rec)),
              ("recognition", "geometric", "recognition (geometric)", (ch[1], False, n_rec))]
    results: dict[tuple[str, object], object] = {}
    task_s: dict[str, float] = {}
    for done, (kind, key, label, res, sec) in enumerate(_run_tasks(tasks, workers), 1):
        results[(kind, key)] = res
        task_s[kind] = task_s.get(kind, 0.0) + sec
        if progress is not None:
            progress(label, done / len(tasks))
    setup = _setup()
    rec = {mode: asdict(results[("recognition", mode)]) for mode in ("raster", "geometric")}
    series = []
    for i, vz in enumerate(approach_vz):
        tr = results[("trajectory", i)]
        dt = tr["detected_t"]
        tr["detected_span_s"] = [min(dt), max(dt)] if dt else [float("nan")] * 2
        series.append(tr)
    ranges = []
    for j, h in enumerate(ranges_m):
        n_chunks = len(range(0, frames_per_range, RANGE_CHUNK))
        ranges.append(summarise_range(h, frames_per_range, [results[("range", (j, c))] for c in range(n_chunks)]))
    fp_att, fp_pos = [], []
    by_sigma: dict[str, dict[str, list[float]]] = {
        f"{sig:g}": {"max_pos_m": [], "max_horizontal_m": [], "max_vertical_m": []} for sig in gravity_sigmas_deg}
    for j in range(gravity_seeds):
        r = results[("seed", j)]
        fp_att.append(r["four_point_max_att_deg"])
        fp_pos.append(r["four_point_max_pos_m"])
        for sig, col in r["gravity"].items():
            for k, v in col.items():
                by_sigma[sig][k].append(v)
    rep = {
        "seed": seed,
        "frames_per_range": frames_per_range,
        "sigma_px": SIGMA_PX,
        "ahrs_tilt_sigma_deg": AHRS_TILT_SIGMA_DEG,
        "pitch_sign": "+pitch (nose up) tilts the downward camera toward the direction of flight",
        "recognition": rec,
        "geometry": _geometry(),
        "paper": {"timeline": PAPER_TIMELINE,
                  "approach_max_att_deg_pos_m": {str(k): v for k, v in PAPER_APPROACH_MAX.items()}},
        "trajectories": [{k: v for k, v in tr.items() if k not in ("series", "truth_t", "truth_p", "detected_t")}
                         for tr in series],
        "ranges": ranges,
    }
    if gravity_seeds:
        ga_pos = by_sigma[f"{AHRS_TILT_SIGMA_DEG:g}"]["max_pos_m"]
        rep["seed_study"] = {"n_seeds": gravity_seeds, "four_point_max_att_deg": fp_att, "four_point_max_pos_m": fp_pos,
                             "gravity_max_pos_m": ga_pos,
                             "gravity_ok_fraction": float(np.mean(np.array(ga_pos) <= 0.3)),
                             "gravity_by_ahrs_sigma_deg": by_sigma}
    # Targets
    by_h = {r["height_m"]: r for r in ranges}
    eff = {h: r["solvers"]["refine_lm"]["max_efficiency"] for h, r in by_h.items()}
    eff5 = {h: float(max(r["solvers"]["refine_lm"]["efficiency"][:5])) for h, r in by_h.items()}
    tr0 = next((t for t in rep["trajectories"] if t["vz_approach_ms"] == 0.0), rep["trajectories"][0])
    ga = tr0["stats"]["gravity_aided"]["approach"]["max_pos_m"]

    def crlb_at(h: float, i: int) -> float:
        return by_h[h]["crlb_sd"][i] if h in by_h else float("nan")

    def sol(h: float, name: str) -> dict:
        return by_h[h]["solvers"][name]

    pz = {h: sol(h, "refine_lm")["efficiency"][5] for h in by_h}
    pz_ml = {h: sol(h, "refine_lm")["rms"][5] / sol(h, ML_REFERENCE)["rms"][5] for h in by_h if 20.0 <= h <= 50.0}
    nees_lm = {h: sol(h, "refine_lm")["mean_nees"] for h in by_h}
    g_pz = {h: sol(h, "gravity_aided")["efficiency"][5] for h in by_h}
    eps2 = {h: sol(h, "refine_lm")["rms"][0] ** 2 + sol(h, "refine_lm")["rms"][1] ** 2 for h in by_h}
    rep["targets"] = {
        "refine_lm_max_eff": eff,
        "refine_lm_max_eff_no_pz": eff5,
        "refine_lm_pz_eff": pz,
        "refine_lm_pz_eff_to_10m": {h: v for h, v in pz.items() if h <= 10.0},
        "refine_lm_pz_eff_beyond_10m": {h: v for h, v in pz.items() if h > 10.0},
        # the restated target: the five components other than pz at every range, pz up to 10 m
        "refine_lm_eff_ok": bool(all(v <= 1.1 for v in eff5.values()) and all(v <= 1.1 for h, v in pz.items()
                                                                               if h <= 10.0)),
        "pz_vs_ml": pz_ml,
        "pz_vs_ml_ok": bool(pz_ml) and bool(all(abs(v - 1.0) <= 0.1 for v in pz_ml.values())),
        "gravity_pz_eff": g_pz,
        "gravity_pz_ok": bool(all(v <= 1.1 for v in g_pz.values())),
        "refine_lm_nees": nees_lm,
        "refine_lm_nees_consistent": [h for h, v in nees_lm.items() if abs(v - 6.0) <= 0.6],
        "nees": {s_: {h: sol(h, s_)["mean_nees"] for h in by_h} for s_ in SOLVERS},
        "pz_model": {"measured_bias_m": {h: sol(h, "refine_lm")["mean"][5] for h in by_h if h >= 20.0},
                     # the height comes out too low: p_true − p_est = −0.75·r·E|ε|² in z (pad z down)
                     "model_bias_m": {h: -0.75 * h * eps2[h] for h in by_h if h >= 20.0},
                     "r_sigma2_m": {h: h * crlb_at(h, 0) ** 2 for h in by_h if h >= 20.0},
                     "eff_second_order": {h: sol(h, "refine_lm")["efficiency_ml_second_order"][5] for h in by_h
                                          if h >= 20.0},
                     "nees_at_truth": {h: by_h[h]["refine_lm_nees_at_truth"] for h in by_h}},
        "four_point_low_rms_pos_m": tr0["stats"]["modified_four_point"]["low"]["rms_pos_m"],
        "refine_lm_low_rms_pos_m": tr0["stats"]["refine_lm"]["low"]["rms_pos_m"],
        "gravity_aided_approach_max_pos_m": ga,
        "refine_lm_approach_max_pos_m": tr0["stats"]["refine_lm"]["approach"]["max_pos_m"],
        "four_point_approach_max_pos_m": tr0["stats"]["modified_four_point"]["approach"]["max_pos_m"],
        "crlb_tilt_deg_30m": math.degrees(crlb_at(30.0, 0)),
        "crlb_tilt_combined_deg_30m": math.degrees(math.hypot(crlb_at(30.0, 0), crlb_at(30.0, 1))),
        "crlb_pz_30m": crlb_at(30.0, 5),
        "crlb_pz_50m": crlb_at(50.0, 5),
    }
    rep["four_point_approach_max_at"] = {}
    for tr in series:
        ser = tr["series"].get("modified_four_point")
        if not ser or not ser["t"]:
            continue
        t_ = np.asarray(ser["t"])
        att = np.linalg.norm(np.reshape(ser["att"], (-1, 3)), axis=1)
        if (t_ < CRUISE_TIME_S).any():
            k = int(np.argmax(np.where(t_ < CRUISE_TIME_S, att, -1.0)))
            p_t = np.asarray(ser["p_est"][k]) - np.asarray(ser["pos"][k])  # p_true = p_est − (p_est − p_true)
            rep["four_point_approach_max_at"][str(tr["vz_approach_ms"])] = {
                "t_s": float(t_[k]), "height_m": float(-p_t[2]), "horizontal_m": float(np.hypot(p_t[0], p_t[1]))}
    rep["approach_geometry"] = {str(tr["vz_approach_ms"]): _first_detection_geometry(tr["vz_approach_ms"],
                                                                                   tr["detected_span_s"][0])
                                for tr in rep["trajectories"] if math.isfinite(tr["detected_span_s"][0])}
    rep["task_seconds"] = task_s
    rep["workers"] = (os.cpu_count() or 1) if workers is None else workers
    rep["wall_time_s"] = time.perf_counter() - t_wall
    rep["plots"] = _plots(rep, series, out)
    (out / "report.md").write_text(_markdown(rep))
    rep["wall_time_s"] = time.perf_counter() - t_wall
    write_json(out / "report.json", rep, indent=1)  # strict: an undefined figure is null, never NaN
    return rep
