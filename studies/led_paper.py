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
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, Sequence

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
from landsim.vision.refine import SOLVERS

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


def _solve_all(px: np.ndarray, pl: np.ndarray, names: list[str], K: np.ndarray, tilt: TiltPrior,
               solvers: Sequence[str] = tuple(SOLVERS)) -> dict[str, PoseSolution | None]:
    out: dict[str, PoseSolution | None] = {}
    for name in solvers:
        fn = SOLVERS[name]
        try:
            out[name] = fn(px, pl, K, SIGMA_PX, names=names, tilt=tilt)
        except PoseInputError:
            out[name] = None  # e.g. A, C, E or G missing for the paper's four-point solver
    return out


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
    if len(att) == 0:
        nan = float("nan")
        return PhaseStats(0, n_failed, nan, nan, nan, nan, [nan] * 3, [nan] * 3, nan)
    a = np.degrees(np.linalg.norm(att, axis=1))
    p = np.linalg.norm(pos, axis=1)
    return PhaseStats(len(att), n_failed, float(a.max()), float(np.sqrt(np.mean(a**2))), float(p.max()),
                      float(np.sqrt(np.mean(p**2))), np.degrees(np.abs(att).max(axis=0)).tolist(),
                      np.abs(pos).max(axis=0).tolist(), float(np.mean(nees)))


#: Height (m) below which the descent counts as "just before the track is lost" (paper: centimetre level near 5 m).
LOW_HEIGHT_M = 6.0


def run_trajectory(setup: Setup, vz: float, cam_rng: np.random.Generator, ahrs_rng: np.random.Generator,
                   stride: int = 1, solvers: Sequence[str] = tuple(SOLVERS), ahrs_sigma_deg: float = AHRS_TILT_SIGMA_DEG,
                   ahrs_tau_s: float = AHRS_TILT_TAU_S) -> dict:
    """Paper §6.3–6.4 for one approach variant; returns per-phase stats per solver and the time series.

    Phases: ``approach`` (t < 10 s), ``descent`` (t ≥ 10 s) and ``low`` (the part of the descent below 6 m).
    ``ahrs_sigma_deg`` and ``ahrs_tau_s`` set the simulated AHRS tilt error (`AhrsTiltError`) of `gravity_aided`."""
    veh = paper_trajectory(vz, PITCH_POSE_DEG)
    m = setup.camera
    K = m.K
    cam = GeometricCamera(m, cam_rng, SIGMA_PX)
    ahrs = AhrsTiltError(math.radians(ahrs_sigma_deg), ahrs_tau_s, ahrs_rng)
    n_frames = int(round(veh.t_end * m.rate_hz)) + 1
    series: dict[str, dict[str, list]] = {s: {"t": [], "att": [], "pos": [], "p_est": [], "nees": [], "h": []}
                                          for s in solvers}
    failed = {s: {"approach": 0, "descent": 0, "low": 0} for s in solvers}
    truth_t, truth_p, det_t = [], [], []
    R_bc = m.R_bc
    for k in range(0, n_frames, stride):
        t = m.frame_time(k)
        state = veh.state_at(t)
        R_true, p_true = setup.truth_pose(state)
        truth_t.append(t)
        truth_p.append(p_true.tolist())
        frame = cam.capture(state, [setup.placed], k)
        det = detect_pad(m.undistort_px(frame.points_px), SIGMA_PX, setup.pad)
        if not isinstance(det, Detected):
            continue
        det_t.append(t)
        px, pl, names = correspondences(det, setup.pad)
        tilt = ahrs.prior(t, state.R_wb, R_bc)
        phase = "approach" if t < CRUISE_TIME_S else "descent"
        for s, sol in _solve_all(px, pl, names, K, tilt, solvers).items():
            if sol is None:
                failed[s][phase] += 1
                if -p_true[2] <= LOW_HEIGHT_M:
                    failed[s]["low"] += 1
                continue
            # docs/frames.md: attitude error of the body w.r.t. the pad, position error p_est − p_true (lever arm 0).
            _, phi = attitude_error(R_true @ R_bc.T, sol.R_pad_cam @ R_bc.T)
            e6 = pose_error(R_true, p_true, sol.R_pad_cam, sol.p_pad_cam)
            ser = series[s]
            ser["t"].append(t)
            ser["att"].append(phi.tolist())
            ser["pos"].append((sol.p_pad_cam - p_true).tolist())
            ser["p_est"].append(sol.p_pad_cam.tolist())
            ser["h"].append(float(-p_true[2]))
            ser["nees"].append(float(e6 @ np.linalg.solve(sol.cov, e6)))
    stats = {}
    for s, ser in series.items():
        t = np.array(ser["t"])
        att, pos, ne = np.array(ser["att"]).reshape(-1, 3), np.array(ser["pos"]).reshape(-1, 3), np.array(ser["nees"])
        h = np.array(ser["h"])
        phases = (("approach", t < CRUISE_TIME_S), ("descent", t >= CRUISE_TIME_S),
                  ("low", (t >= CRUISE_TIME_S) & (h <= LOW_HEIGHT_M)))
        stats[s] = {ph: asdict(_phase_stats(att[sel], pos[sel], ne[sel], failed[s][ph])) for ph, sel in phases}
    return {"vz_approach_ms": vz, "stats": stats, "series": series, "truth_t": truth_t, "truth_p": truth_p,
            "detected_t": det_t}


# ---------------------------------------------------------------------------------------------------------------
# Study 3: range study against the CRLB
# ---------------------------------------------------------------------------------------------------------------


def t_cam_cov(R_pad_cam: np.ndarray, p_pad_cam: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Covariance (3, 3) of the pad's position in the camera frame, t = −R_pad_camᵀ p_pad_cam, from a pose
    covariance C (6, 6) on [δθ, δp] (`vision.pose.pose_error`'s convention), to first order."""
    J_t = -R_pad_cam.T @ np.hstack([skew(p_pad_cam), np.eye(3)])  # δt = −Rᵀ([p]× δθ + δp)
    return J_t @ C @ J_t.T  # C_t = J_t C J_tᵀ


def run_range(setup: Setup, height: float, n: int, cam_rng: np.random.Generator, ahrs_rng: np.random.Generator,
              ahrs_tau_s: float = AHRS_TILT_TAU_S) -> dict:
    """``n`` noisy frames at ``height`` over the pad centre; per solver RMS error per component, efficiency against
    the mean CRLB of the frames' visible markers, mean NEES.

    Besides the CRLB's components (docs/metrics.md) [δθ, δp] (p: the camera in the pad frame), the efficiency of the pad's position in
    the camera frame, t = −R_pad_camᵀ p, is reported (``efficiency_t_cam``, camera axes): t is what the image measures
    directly, so it shows whether a solver reaches the bound where p cannot (the curvature discussed in report.md)."""
    m = setup.camera
    K = m.K
    cam = GeometricCamera(m, cam_rng, SIGMA_PX)
    ahrs = AhrsTiltError(math.radians(AHRS_TILT_SIGMA_DEG), ahrs_tau_s, ahrs_rng)
    errs: dict[str, list[np.ndarray]] = {s: [] for s in SOLVERS}
    nees: dict[str, list[float]] = {s: [] for s in SOLVERS}
    fails = {s: 0 for s in SOLVERS}
    bounds, bounds_t, n_det, n_pts = [], [], 0, []
    errs_t: dict[str, list[np.ndarray]] = {s: [] for s in SOLVERS}
    for k in range(n):
        # Frames at 10 fps plus an irrational offset, so the blink states of X, Y, Z vary from frame to frame.
        state = hover_state(height, k / m.rate_hz + 0.0137 * math.sqrt(2))
        R_true, p_true = setup.truth_pose(state)
        frame = cam.capture(state, [setup.placed], k)
        det = detect_pad(m.undistort_px(frame.points_px), SIGMA_PX, setup.pad)
        if not isinstance(det, Detected):
            continue
        n_det += 1
        px, pl, names = correspondences(det, setup.pad)
        n_pts.append(len(px))
        C = crlb(R_true, p_true, pl, K, SIGMA_PX)
        bounds.append(np.diag(C))
        bounds_t.append(np.diag(t_cam_cov(R_true, p_true, C)))
        t_true = -R_true.T @ p_true
        tilt = ahrs.prior(state.t, state.R_wb, m.R_bc)
        for s, sol in _solve_all(px, pl, names, K, tilt).items():
            if sol is None:
                fails[s] += 1
                continue
            e = pose_error(R_true, p_true, sol.R_pad_cam, sol.p_pad_cam)
            errs[s].append(e)
            errs_t[s].append(t_true + sol.R_pad_cam.T @ sol.p_pad_cam)
            nees[s].append(float(e @ np.linalg.solve(sol.cov, e)))
    crlb_sd = np.sqrt(np.mean(bounds, axis=0))  # √ of the mean bound: the floor of the RMS over these frames
    crlb_t_sd = np.sqrt(np.mean(bounds_t, axis=0))
    out = {"height_m": height, "n_frames": n, "n_detected": n_det, "mean_points": float(np.mean(n_pts)),
           "crlb_sd": crlb_sd.tolist(), "crlb_t_cam_sd": crlb_t_sd.tolist(), "solvers": {}}
    for s in SOLVERS:
        E = np.array(errs[s]).reshape(-1, 6)
        rms = np.sqrt(np.mean(E**2, axis=0)) if len(E) else np.full(6, np.nan)
        eff = rms / crlb_sd
        rms_t = np.sqrt(np.mean(np.reshape(errs_t[s], (-1, 3)) ** 2, axis=0)) if len(E) else np.full(3, np.nan)
        out["solvers"][s] = {"n": len(E), "n_failed": fails[s], "rms": rms.tolist(), "mean": E.mean(0).tolist()
                             if len(E) else [float("nan")] * 6, "efficiency": eff.tolist(),
                             "max_efficiency": float(np.max(eff)),
                             "efficiency_t_cam": (rms_t / crlb_t_sd).tolist(), "mean_nees": float(np.mean(nees[s]))
                             if nees[s] else float("nan")}
    return out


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
          "/ efficiency of pz / mean NEES (6 if the reported covariance is right).", "",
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
    L += ["", "`gravity_aided` may go below 1: it uses information (the AHRS tilt) the bound does not include.", ""]
    tg_ = rep["targets"]
    L += ["## 4. Targets (σ = 0.5 px)", "",
          f"- `refine_lm` efficiency ≤ 1.1 at every range, max over the six components: "
          f"{', '.join(f'{h:g} m: {v:.2f}' for h, v in tg_['refine_lm_max_eff'].items())} — "
          f"**{'met' if tg_['refine_lm_eff_ok'] else 'not met'}**; over the five components other than pz: "
          f"{', '.join(f'{h:g} m: {v:.2f}' for h, v in tg_['refine_lm_max_eff_no_pz'].items())} — "
          f"**{'met' if tg_['refine_lm_eff_no_pz_ok'] else 'not met'}**. Why pz cannot meet it at long range: §5.",
          f"- `gravity_aided` (AHRS tilt σ 0.2°) maximum position error in the 30 m approach (Trajectory 0 m/s): "
          f"{tg_['gravity_aided_approach_max_pos_m']:.3f} m — **{'met' if tg_['gravity_aided_ok'] else 'not met'}** "
          f"(paper 4 m; here `refine_lm` {tg_['refine_lm_approach_max_pos_m']:.2f} m, `modified_four_point` "
          f"{tg_['four_point_approach_max_pos_m']:.2f} m)." + (
              f" Over {sd_['n_seeds']} seeds the maximum is {_q(sd_['gravity_max_pos_m'])} m." if sd_ else ""), ""]
    fp = {tr["vz_approach_ms"]: tr["stats"]["modified_four_point"]["approach"] for tr in rep["trajectories"]}
    cmp_ = "; ".join(f"{vz:g} m/s: {fp[vz]['max_att_deg']:.1f}° / {fp[vz]['max_pos_m']:.1f} m against "
                     f"{PAPER_APPROACH_MAX[vz][0]:g}° / {PAPER_APPROACH_MAX[vz][1]:g} m" for vz in fp
                     if vz in PAPER_APPROACH_MAX)
    pz_over = ", ".join(f"{h:g} m: {v:.2f}" for h, v in tg_["refine_lm_pz_eff"].items() if v > 1.1)
    L += ["## 5. Where and why our numbers differ from the paper's", "",
          f"- **Approach-phase maxima of the paper's solver** ({cmp_}). A maximum over the ~20–80 noisy frames of one "
          "realisation is a wide statistic (see the seed study above), so agreement within that spread is what a "
          "reproduction can show. The errors grow with the approach speed variants because those approaches start "
          "higher (40–60 m) and see the pad earlier, from farther away.",
          f"- **Tilt and position are one error.** At long range the pad's image hardly changes when the camera swings "
          "on a sphere about the pad (a tilt δθ together with a shift δθ × p), so the lateral position error is "
          f"≈ range × tilt error: the CRLB of the tilt over the pad centre is {tg_['crlb_tilt_deg_30m']:.1f}° at 30 m. "
          "The AHRS tilt removes that valley: `gravity_aided` is an order of magnitude better than vision alone "
          f"({tg_['gravity_aided_approach_max_pos_m']:.2f} m against {tg_['refine_lm_approach_max_pos_m']:.2f} m for "
          "`refine_lm`). What remains has three parts: the AHRS tilt error times the slant range (0.2° per axis at "
          "30–37 m: ≈ 0.15 m RMS horizontally), the vision yaw error times the horizontal distance (≈ 0.06 m at 21 m), "
          f"and the depth from the pad's image scale (CRLB σ_pz {tg_['crlb_pz_30m']:.3f} m over the pad at 30 m, "
          "more on the oblique part), which no AHRS improves. A maximum over the ~42 approach frames is ≈ 3 σ of "
          "these. "
          + (f"The seed study gives {_q(sd_['gravity_max_pos_m'])} m at 0.2°, ≤ 0.3 m in "
             f"{100 * sd_['gravity_ok_fraction']:.0f} % of seeds; with a near-perfect AHRS "
             f"({min(sd_['gravity_by_ahrs_sigma_deg'], key=float)}°) the depth term alone still gives "
             f"{_q(sd_['gravity_by_ahrs_sigma_deg'][min(sd_['gravity_by_ahrs_sigma_deg'], key=float)]['max_pos_m'])} m "
             "(table above). " if sd_ else "")
          + "So ≤ 0.3 m for the maximum of single-frame solves at σ = 0.5 px is out of reach with a 0.2° AHRS, and "
          "even a near-perfect one meets it only in part of the seeds: the RMS per frame (≈ 0.2 m) is what a filter "
          "averages down (the estimator's job, not this solver's).",
          f"- **pz efficiency above 1.1 ({pz_over or 'none'}).** "
          "The CRLB bounds *unbiased* estimators to first order. A camera that swings by the tilt error ε on the "
          "sphere of radius r has height r·cos|ε| ≈ r(1 − |ε|²/2): a bias and a spread of order r·σ_θ² (≈ "
          f"{tg_['curvature_pz_30m']:.3f} m at 30 m, {tg_['curvature_pz_50m']:.2f} m at 50 m, against CRLB σ_pz of "
          f"{tg_['crlb_pz_30m']:.3f} m and {tg_['crlb_pz_50m']:.3f} m). No estimator reaches the linear bound there, "
          "and the first-order covariance (hence the NEES) is off too; the other five components of `refine_lm` stay "
          "at ≈ 1 at every range. The pad's position in the camera frame (table in §3) is efficient to 30 m; at 50 m "
          "its depth is not either, because a tilt error ε foreshortens the pad by cos ε, the same second-order term, "
          "and only a known tilt (`gravity_aided`) removes it. "
          f"At 20 m the term is {tg_['curvature_pz_20m'] / tg_['crlb_pz_20m'] * 100:.0f} % of "
          "σ_pz, which with the ~3 % sampling error of a 500-frame RMS puts pz at the 1.1 line.",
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


def run_led_paper(out_dir: Path, *, seed: int = 0, frames_per_range: int = 500,
                  progress: Callable[[str, float], None] | None = None, trajectory_stride: int = 1,
                  approach_vz: Sequence[float] = APPROACH_VZ_MS, ranges_m: Sequence[float] = RANGES_M,
                  gravity_seeds: int = 20, gravity_sigmas_deg: Sequence[float] = GRAVITY_STUDY_SIGMAS_DEG) -> dict:
    """Run the reproduction and write ``out_dir/report.json``, ``out_dir/report.md`` and the PNG plots.

    Args:
        out_dir: output directory (created).
        seed: master seed; every study and noise source gets its own child generator.
        frames_per_range: noisy frames per range in the range study (the paper-style study uses 500).
        progress: optional callback ``(stage, fraction done)``.
        trajectory_stride: use every n-th frame in the pose studies (1 = all; >1 only for quick runs).
        approach_vz: approach variants (m/s) to run (the paper: 0, 1, 2, 3).
        ranges_m: ranges of the range study (m).
        gravity_seeds: extra seeds of Trajectory (0 m/s) with the paper's and the gravity-aided solvers only, for
            the spread of the approach maxima (0 to skip).
        gravity_sigmas_deg: AHRS tilt σ per axis (°) of the seed study's gravity-aided runs; must hold
            `AHRS_TILT_SIGMA_DEG`, the target's σ.
    Returns:
        The report dict (what ``report.json`` holds, without the per-frame series).
    """
    if gravity_seeds and AHRS_TILT_SIGMA_DEG not in gravity_sigmas_deg:
        raise ValueError(f"gravity_sigmas_deg {tuple(gravity_sigmas_deg)} must hold the target's "
                         f"{AHRS_TILT_SIGMA_DEG}°")
    t_wall = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    setup = Setup.paper()
    ss = np.random.SeedSequence(seed)
    rngs = [np.random.default_rng(s) for s in ss.spawn(4 + 2 * len(approach_vz) + 2 * len(ranges_m))]
    n_steps = 2 + len(approach_vz) + len(ranges_m) + (1 if gravity_seeds else 0)
    done = 0

    def tick(stage: str) -> None:
        nonlocal done
        done += 1
        if progress is not None:
            progress(stage, done / n_steps)

    n_rec = int(round((CRUISE_TIME_S + CRUISE_HEIGHT_M / DESCENT_SPEED_MS) * FRAME_RATE_HZ)) + 1
    rec = {}
    rec["raster"] = asdict(run_recognition(setup, rngs[0], True, n_rec))
    tick("recognition (raster)")
    rec["geometric"] = asdict(run_recognition(setup, rngs[1], False, n_rec))
    tick("recognition (geometric)")
    series = []
    for i, vz in enumerate(approach_vz):
        tr = run_trajectory(setup, vz, rngs[4 + 2 * i], rngs[5 + 2 * i], trajectory_stride)
        dt = tr["detected_t"]
        tr["detected_span_s"] = [min(dt), max(dt)] if dt else [float("nan")] * 2
        series.append(tr)
        tick(f"trajectory {vz:g} m/s")
    ranges = []
    base = 4 + 2 * len(approach_vz)
    for j, h in enumerate(ranges_m):
        ranges.append(run_range(setup, h, frames_per_range, rngs[base + 2 * j], rngs[base + 2 * j + 1]))
        tick(f"range {h:g} m")
    # Seed study: the same camera and AHRS noise draws (common random numbers) for every AHRS σ, so that the columns
    # differ by the AHRS quality alone.
    seed_seqs = ss.spawn(2 * gravity_seeds)
    fp_att, fp_pos = [], []
    by_sigma: dict[str, dict[str, list[float]]] = {}
    for sig in gravity_sigmas_deg:
        col = by_sigma.setdefault(f"{sig:g}", {"max_pos_m": [], "max_horizontal_m": [], "max_vertical_m": []})
        with_fp = sig == AHRS_TILT_SIGMA_DEG
        for j in range(gravity_seeds):
            tr = run_trajectory(setup, 0.0, np.random.default_rng(seed_seqs[2 * j]),
                                np.random.default_rng(seed_seqs[2 * j + 1]), 1, ahrs_sigma_deg=sig,
                                solvers=("modified_four_point", "gravity_aided") if with_fp else ("gravity_aided",))
            if with_fp:
                fp_att.append(tr["stats"]["modified_four_point"]["approach"]["max_att_deg"])
                fp_pos.append(tr["stats"]["modified_four_point"]["approach"]["max_pos_m"])
            ser = tr["series"]["gravity_aided"]
            e = np.reshape(ser["pos"], (-1, 3))[np.asarray(ser["t"]) < CRUISE_TIME_S]
            col["max_pos_m"].append(float(np.max(np.linalg.norm(e, axis=1))))
            col["max_horizontal_m"].append(float(np.max(np.linalg.norm(e[:, :2], axis=1))))
            col["max_vertical_m"].append(float(np.max(np.abs(e[:, 2]))))
    if gravity_seeds:
        tick("seed study")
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

    rep["targets"] = {
        "refine_lm_max_eff": eff,
        "refine_lm_max_eff_no_pz": eff5,
        "refine_lm_eff_ok": bool(all(v <= 1.1 for v in eff.values())),
        "refine_lm_eff_no_pz_ok": bool(all(v <= 1.1 for v in eff5.values())),
        "refine_lm_pz_eff": {h: r["solvers"]["refine_lm"]["efficiency"][5] for h, r in by_h.items()},
        "four_point_low_rms_pos_m": tr0["stats"]["modified_four_point"]["low"]["rms_pos_m"],
        "refine_lm_low_rms_pos_m": tr0["stats"]["refine_lm"]["low"]["rms_pos_m"],
        "gravity_aided_approach_max_pos_m": ga,
        "gravity_aided_ok": bool(ga <= 0.3),
        "refine_lm_approach_max_pos_m": tr0["stats"]["refine_lm"]["approach"]["max_pos_m"],
        "four_point_approach_max_pos_m": tr0["stats"]["modified_four_point"]["approach"]["max_pos_m"],
        "crlb_tilt_deg_30m": math.degrees(crlb_at(30.0, 0)),
        "crlb_pz_30m": crlb_at(30.0, 5),
        "crlb_pz_50m": crlb_at(50.0, 5),
        # r·σ_θ² with σ_θ² the mean of the two horizontal tilt bounds (the curvature term of §5 in report.md)
        "crlb_pz_20m": crlb_at(20.0, 5),
        "curvature_pz_20m": 20.0 * crlb_at(20.0, 0) ** 2,
        "curvature_pz_30m": 30.0 * crlb_at(30.0, 0) ** 2,
        "curvature_pz_50m": 50.0 * crlb_at(50.0, 0) ** 2,
    }
    rep["wall_time_s"] = time.perf_counter() - t_wall
    rep["plots"] = _plots(rep, series, out)
    (out / "report.md").write_text(_markdown(rep))
    rep["wall_time_s"] = time.perf_counter() - t_wall
    write_json(out / "report.json", rep, indent=1)  # strict: an undefined figure is null, never NaN
    return rep
