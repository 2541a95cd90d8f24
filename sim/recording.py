"""Rerun recording of one trial: 3-D world, camera view, time series and a text log in one ``.rrd``.

The closed loop (``landsim.sim.loop.Trial``) hands its trace to a :class:`TrialRecorder` as columns
(``log_vehicle_batch``, ``log_scalars_batch``, ``log_rotors_batch``) every ``RECORD_CHUNK_ROWS`` rows and in its
``finally``, and every ``RECORD_EVERY_S`` of simulated time the rows since the last such call to the flight recorder
(``log_flight_recorder``: one entity, written through to the file at once), so that a run killed outright (SIGKILL)
keeps its trace up to about a second before the kill; its camera frames to ``log_camera_frame`` (buffered, sent as columns) and its guidance transitions to
``log_event``; ``landsim.sim.outputs.open_recorder`` opens it with the scene. Reading a recording back is
``landsim.sim.rrd_read``; the recording's cost in the loop is measured by ``landsim.studies.bench_recording``.

Every entity path, archetype, timeline and rate is listed in ``docs/rerun.md``. Timelines: ``sim_time``
(duration, s) on everything temporal, and ``camera_frame`` (sequence) on the camera view.
"""
from __future__ import annotations

import math
import os
import shutil
import sys
import time
import uuid
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb
from scipy.spatial.transform import Rotation

from landsim.core.camera import CameraModel
from landsim.core.errors import ConfigError

#: Timeline of simulation time (Rerun duration timeline, seconds).
SIM_TIME = "sim_time"
#: Timeline of the camera frame index (Rerun sequence timeline).
CAMERA_FRAME = "camera_frame"

#: Entity paths (documented in docs/rerun.md).
WORLD = "world"
VEHICLE_TRUE = "world/vehicle/true"
VEHICLE_EST = "world/vehicle/est"
COVARIANCE = "world/vehicle/est_cov"
CAMERA = "world/vehicle/true/camera"
CAMERA_IMAGE = "world/vehicle/true/camera/image"
CAMERA_DETECTIONS = "world/vehicle/true/camera/detections"
CAMERA_ARUCO = "world/vehicle/true/camera/aruco"
TRAJ_TRUE = "world/trajectory/true"
TRAJ_EST = "world/trajectory/est"
PADS = "world/pads"
PLOTS = "plots"
EVENTS = "events"
IDENT = "status/identification"

#: Time-series groups (first path component under ``plots/``) that the default blueprint shows, in order.
STANDARD_GROUPS = ("position", "attitude", "pos_error", "att_error", "filter", "flags", "guidance", "rotors", "wind")

_GREEN = (40, 200, 90)
_GREY = (150, 150, 150)
_BLUE = (60, 120, 255)
_ORANGE = (255, 150, 30)
_RED = (230, 50, 50)
_FINDER_ON = (235, 235, 235)
_ACTIVE_ON = (255, 220, 0)
_ACTIVE_OFF = (70, 60, 20)
_ROTOR_COLORS = ((230, 60, 60), (60, 180, 60), (60, 110, 230), (200, 120, 0), (150, 60, 200), (0, 160, 160))
_AXIS_COLORS = {"x": (230, 60, 60), "y": (60, 180, 60), "z": (60, 110, 230), "norm": (20, 20, 20)}



class ViewerUnavailableError(RuntimeError):
    """No Rerun viewer can be started (no display, or no ``rerun`` executable); the message says what to do."""


@dataclass(frozen=True)
class PadScene:
    """One landing pad as the recorder draws it (world frame, NED, metres).

    Attributes:
        name: pad name, used in the entity path ``world/pads/<name>``.
        is_target: the pad the vehicle is meant to land on (drawn green, others grey).
        p_w: pad centre (marker D) in world NED (m), shape (3,).
        yaw_rad: pad yaw about +z (rad): the pad frame ``l`` is NED rotated by this angle.
        size_m: side of the square pad (m), 4a = 6 m for the default LED pad.
        marker_names: marker names, length N (e.g. ``("A", ..., "Z")``).
        roles: ``"finder"``, ``"active"`` or ``"fiducial"`` (a printed marker, drawn as a finder) per marker, length N.
        markers_w: marker positions in world NED (m), shape (N, 3).
        lit_fn: optional blink model, t (s) → lit flags (N,) bool; evaluated at each camera frame when
            ``log_camera_frame`` gets no explicit ``marker_states`` for this pad.
    """

    name: str
    is_target: bool
    p_w: np.ndarray
    yaw_rad: float
    size_m: float
    marker_names: tuple[str, ...]
    roles: tuple[str, ...]
    markers_w: np.ndarray
    lit_fn: Callable[[float], np.ndarray] | None = None

    def __post_init__(self) -> None:
        """Check shapes and roles so a bad conversion fails here, not inside Rerun."""
        n = len(self.marker_names)
        m = np.asarray(self.markers_w, dtype=float)
        if m.shape != (n, 3):
            raise ConfigError(
                f"pad '{self.name}': markers_w has shape {m.shape} but {n} marker names were given; "
                "pass one world NED position (m) per marker as an (N, 3) array.",
                field="markers_w",
            )
        if len(self.roles) != n or any(r not in ("finder", "active", "fiducial") for r in self.roles):
            raise ConfigError(
                f"pad '{self.name}': roles must give 'finder', 'active' or 'fiducial' for each of the {n} markers, "
                f"got {self.roles!r}.",
                field="roles",
            )
        if not self.size_m > 0:
            raise ConfigError(f"pad '{self.name}': size_m must be > 0 m, got {self.size_m}.", field="size_m")


#: Depth at which the camera's image plane is drawn in the 3-D view (m); display only.
FRUSTUM_M = 3.0


#: Arrow field metadata of a Scalars column, as rr.send_columns writes it.
_SCALARS_META = {
    b"rerun:kind": b"data",
    b"rerun:archetype": b"rerun.archetypes.Scalars",
    b"rerun:component": b"Scalars:scalars",
    b"rerun:component_type": b"rerun.components.Scalar",
}


def _nanos(t_s: np.ndarray) -> np.ndarray:
    """Times in s → int64 ns, rounded like ``rr.set_time`` (``rr.TimeColumn`` truncates: 0.015 s → 14999999 ns)."""
    return np.round(np.asarray(t_s, dtype=float) * 1e9).astype(np.int64)


def _time_col(t_s: np.ndarray) -> rr.TimeColumn:
    """The ``sim_time`` column of times t_s (s)."""
    return rr.TimeColumn(SIM_TIME, duration=_nanos(t_s).astype("timedelta64[ns]"))


def _xyzw(q_wxyz: np.ndarray) -> np.ndarray:
    """Rerun quaternions are [x, y, z, w]; ours are scalar first. Shape (..., 4)."""
    return q_wxyz[..., [1, 2, 3, 0]]


def quat_to_euler_deg(q_wxyz: np.ndarray) -> np.ndarray:
    """ZYX Euler angles (roll, pitch, yaw) in degrees of quaternions (N, 4) [w, x, y, z] → (N, 3).

    Plain numpy (scipy's Rotation costs ~1 ms per call whatever N, and the recorder calls it every second of
    simulated time)."""
    q = np.asarray(q_wxyz, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))  # φ = atan2(2(wx + yz), 1 − 2(x² + y²))
    pitch = np.arcsin(np.clip(2.0 * (w * y - x * z), -1.0, 1.0))          # θ = asin(2(wy − xz))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))   # ψ = atan2(2(wz + xy), 1 − 2(y² + z²))
    return np.degrees(np.stack([roll, pitch, yaw], axis=-1))


def attitude_error_deg(q_true: np.ndarray, q_est: np.ndarray) -> np.ndarray:
    """The attitude error of docs/frames.md, vectorised: rotation vector of R_trueᵀ R_est in degrees,
    (N, 4) ×2 → (N, 3) (plain numpy, as `quat_to_euler_deg`)."""
    qt = np.asarray(q_true, dtype=float)
    qe = np.asarray(q_est, dtype=float)
    qt = qt / np.linalg.norm(qt, axis=-1, keepdims=True)
    qe = qe / np.linalg.norm(qe, axis=-1, keepdims=True)
    wt, vt = qt[..., :1], qt[..., 1:]
    we, ve = qe[..., :1], qe[..., 1:]
    # δq = q_true* ⊗ q_est: w = wt we + vt·ve, v = wt ve − we vt − vt × ve
    w = wt * we + np.sum(vt * ve, axis=-1, keepdims=True)
    v = wt * ve - we * vt - np.cross(vt, ve)
    v = np.where(w < 0.0, -v, v)  # the shorter of the two equal rotations (angle ≤ π)
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, np.abs(w))  # φ = 2 atan2(|v|, |w|)
    scale = np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 1.0), 2.0)  # small angle: φ ≈ 2 v
    return np.degrees(v * scale)


def covariance_ellipsoids(P: np.ndarray, n_sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Half sizes (N, 3) in m and orientations (N, 4) [x, y, z, w] of n-σ ellipsoids of covariances (N, 3, 3)."""
    P_sym = 0.5 * (P + np.swapaxes(P, 1, 2))
    eigval, eigvec = np.linalg.eigh(P_sym)  # P = V diag(λ) Vᵀ, columns of V are the principal axes
    # A reflection is not a rotation: flip the last axis where det(V) = -1 (the ellipsoid is symmetric).
    eigvec[:, :, 2] *= np.sign(np.linalg.det(eigvec))[:, None]
    half = n_sigma * np.sqrt(np.clip(eigval, 0.0, None))
    return half, Rotation.from_matrix(eigvec).as_quat()  # [x, y, z, w], Rerun's order


def pad_outline_w(p_w: np.ndarray, yaw_rad: float, size_m: float) -> np.ndarray:
    """Closed square outline (5, 3) of a pad in world NED (m): corners NW, NE, SE, SW, NW of the pad frame."""
    h = 0.5 * size_m
    corners_l = np.array([[h, -h], [h, h], [-h, h], [-h, -h], [h, -h]])
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    R_wl = np.array([[c, -s], [s, c]])
    xy = corners_l @ R_wl.T + np.asarray(p_w, dtype=float)[:2]
    return np.column_stack([xy, np.full(5, float(p_w[2]))])


def viewer_executable() -> str | None:
    """Path of the ``rerun`` viewer executable: next to this Python first (the venv), then on PATH."""
    local = Path(sys.executable).parent / "rerun"
    if local.exists():
        return str(local)
    return shutil.which("rerun")


def check_viewer_available() -> str:
    """Return the viewer executable, or raise :class:`ViewerUnavailableError` saying why none can start."""
    exe = viewer_executable()
    if exe is None:
        raise ViewerUnavailableError(
            "cannot start the Rerun viewer: no 'rerun' executable next to the Python interpreter or on PATH. "
            "Install rerun-sdk 0.41 in this environment (it ships the viewer), or copy the .rrd to a machine "
            "with a viewer and open it there with 'rerun FILE'."
        )
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise ViewerUnavailableError(
            "cannot start the Rerun viewer: this machine has no display (neither DISPLAY nor WAYLAND_DISPLAY "
            "is set). Run without --viewer (the trial is still written to DIR/trial.rrd), then open the file "
            "on a machine with a display with 'landsim replay FILE' or 'rerun FILE'."
        )
    return exe


def default_blueprint(extra_groups: Sequence[str] = ()) -> rrb.Blueprint:
    """The default layout: 3-D world and event log | camera view and identification | one plot per group."""
    groups = list(STANDARD_GROUPS) + [g for g in extra_groups if g not in STANDARD_GROUPS]
    plots = [rrb.TimeSeriesView(origin=f"{PLOTS}/{g}", name=g) for g in groups]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(origin=WORLD, name="World (NED)"),
                rrb.TextLogView(origin=EVENTS, name="Events"),
                row_shares=[4, 1],
            ),
            rrb.Vertical(
                rrb.Spatial2DView(origin=CAMERA, name="Camera"),
                rrb.TextDocumentView(origin=IDENT, name="Identification"),
                row_shares=[3, 1],
            ),
            rrb.Grid(*plots, name="Plots"),
            column_shares=[3, 2, 3],
        ),
        collapse_panels=False,  # the time panel is needed to scrub a replay
    )


#: Entity of the flight recorder (`TrialRecorder.log_flight_recorder`): the trace's core columns as one Scalars
#: entity, written through every second of simulated time so that a killed run keeps its flight. Not in the
#: default layout (the same data is in the plots); read it back with `landsim.sim.rrd_read.read_flight_recorder`.
FLIGHT_RECORDER = "recorder/trace"

#: File name of the recording in a run's output directory.
TRIAL_RRD = "trial.rrd"


def recorder_for_run(out_dir: Path, *, rrd: bool = True, viewer: bool = False, recording_name: str = "trial"
                     ) -> TrialRecorder:
    """The recorder of ``landsim run``: ``out_dir/trial.rrd`` unless ``rrd`` is False (``--no-rrd``), and a
    live viewer with ``viewer`` (``--viewer``; raises ViewerUnavailableError when none can start)."""
    return TrialRecorder(Path(out_dir) / TRIAL_RRD if rrd else None, spawn_viewer=viewer,
                         recording_name=recording_name)


class TrialRecorder:
    """Writes one trial to an .rrd file (and optionally a live viewer).

    ``TrialRecorder(None)`` without a viewer is disabled: every method returns at once, so the loop can
    call it unconditionally under ``--no-rrd``. Use it as a context manager (or call :meth:`close` in the
    loop's ``finally``) so buffered rows reach the file on a normal end, an abort, an exception and Ctrl-C.
    """

    def __init__(
        self,
        path: Path | None,
        *,
        application_id: str = "landsim",
        recording_name: str = "trial",
        spawn_viewer: bool = False,
        flush_every: int | None = None,
        n_sigma: float = 3.0,
        jpeg_quality: int | None = 80,
        trail_step_s: float = 0.2,
        trail_period_s: float = 1.0,
    ) -> None:
        """Open the sinks and log the static vehicle shapes and the default blueprint.

        Args:
            path: .rrd file to write (overwritten), or None for no file.
            application_id: Rerun application id (blueprints are per application).
            recording_name: shown in the viewer's recording list (e.g. the scenario name and seed).
            spawn_viewer: also stream live to a spawned viewer; raises ViewerUnavailableError if none can start.
            flush_every: camera frames buffered before they are sent as columns (≥ 1); default 2000 for a file,
                200 with a live viewer so that it lags by little.
            n_sigma: scale of the covariance ellipsoid and of the ±σ bands on the error plots.
            jpeg_quality: JPEG quality (1–100) of camera frames, or None to store raw pixels.
            trail_step_s: spacing in time of the trajectory trail points (s).
            trail_period_s: period of the growing trajectory rows (s); each row holds the whole trail so far.
        """
        if flush_every is None:
            flush_every = 200 if spawn_viewer else 2000
        if flush_every < 1:
            raise ConfigError(f"flush_every must be ≥ 1 row, got {flush_every}.", field="flush_every")
        # Before anything is opened: a run asked for a viewer that cannot start leaves no stream and no file behind.
        exe = check_viewer_available() if spawn_viewer else None
        self.path = Path(path) if path is not None else None
        self.enabled = self.path is not None or spawn_viewer
        self.flush_every = int(flush_every)
        self.n_sigma = float(n_sigma)
        self.jpeg_quality = jpeg_quality
        self.trail_step_s = float(trail_step_s)
        self.trail_period_s = float(trail_period_s)
        self._closed = not self.enabled
        #: Streaming to a live viewer: the growing trajectory rows are sent at every flush so the viewer shows them
        #: as the trial flies; a file alone gets them all in close() (they are derived from the poses, which are
        #: sent at every flush).
        self._live = bool(spawn_viewer)
        #: Wall time spent in flush() so far (s): the bulk of the logging cost, for the trial's timing report.
        self.flush_seconds = 0.0
        self._cam: list[tuple[float, int, np.ndarray, list[str]]] = []
        self._lit: dict[str, list[tuple[float, int, np.ndarray]]] = {}
        self._n_cam = 0
        self._ident_last: str | None = None
        # Scalar series queued during one flush, grouped by their time column (bytes of t → (t, [(path, v)])).
        self._pending: dict[bytes, tuple[np.ndarray, list[tuple[str, np.ndarray]]]] = {}
        self._styled: set[str] = set()
        self._groups: set[str] = set()
        self._pads: list[PadScene] = []
        # Trajectory trail state: decimated points so far and the time of the last trail row.
        self._trail: dict[str, list[np.ndarray]] = {TRAJ_TRUE: [], TRAJ_EST: []}
        self._trail_last_k: dict[str, float] = {TRAJ_TRUE: -math.inf, TRAJ_EST: -math.inf}
        self._trail_row_t = -math.inf
        self._t_last = -math.inf
        self._fr_names: list[str] = []
        if not self.enabled:
            return
        self.rec = rr.RecordingStream(application_id, recording_id=uuid.uuid4())
        self.rec.set_log_time_enabled(False)  # wall-clock log_time would make recordings non-deterministic
        self.rec.set_log_tick_enabled(False)
        bp = default_blueprint()
        sinks: list[object] = []
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            sinks.append(rr.FileSink(str(self.path)))
        if exe is not None:
            try:
                rr.spawn(connect=False, executable_path=exe, recording=self.rec)
            except Exception as e:  # the bindings raise RuntimeError subclasses we cannot name
                raise ViewerUnavailableError(
                    f"cannot start the Rerun viewer '{exe}': {e}. Run without --viewer and open the .rrd "
                    "later with 'landsim replay FILE'."
                ) from e
            sinks.append(rr.GrpcSink())
        self.rec.set_sinks(*sinks, default_blueprint=bp)
        self.rec.send_recording_name(recording_name)
        self._log_static_vehicle()

    # ------------------------------------------------------------------ static content
    def _log_static_vehicle(self) -> None:
        """World axes convention and the drawn bodies of the true and estimated vehicle (static)."""
        rec = self.rec
        rec.log(WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_DOWN, static=True)  # NED: z down, so "up" is −z
        for path, color, fill in ((VEHICLE_TRUE, _BLUE, "solid"), (VEHICLE_EST, _ORANGE, "majorwireframe")):
            rec.log(
                f"{path}/body",
                rr.Boxes3D(half_sizes=[[0.35, 0.35, 0.08]], colors=[color], fill_mode=fill),
                static=True,
            )
            rec.log(f"{path}/forward", rr.Arrows3D(vectors=[[0.8, 0.0, 0.0]], colors=[color]), static=True)

    def log_scene(self, pads: Sequence[PadScene], camera: CameraModel | None) -> None:
        """Static scene: pad outlines, markers by role (labelled), and the camera mount + pinhole frustum."""
        if self._closed:
            return
        rec = self.rec
        self._pads = list(pads)
        for pad in pads:
            base = f"{PADS}/{pad.name}"
            color = _GREEN if pad.is_target else _GREY
            rec.log(
                f"{base}/outline",
                rr.LineStrips3D(
                    [pad_outline_w(pad.p_w, pad.yaw_rad, pad.size_m)],
                    colors=[color],
                    radii=[0.04],
                    labels=[pad.name + (" (target)" if pad.is_target else "")],
                ),
                static=True,
            )
            rec.log(
                f"{base}/markers",
                rr.Points3D(np.asarray(pad.markers_w, dtype=float), labels=list(pad.marker_names), radii=[0.12]),
                static=True,
            )
            # Colours are temporal (blink state per camera frame); a static colour would hide them all.
            self._at(0.0)
            rec.log(
                f"{base}/markers",
                rr.Points3D.from_fields(colors=self._marker_colors(pad, np.ones(len(pad.roles), dtype=bool))),
            )
        if camera is not None:
            rec.log(
                CAMERA,
                rr.Transform3D(translation=np.asarray(camera.lever_b, float), mat3x3=np.asarray(camera.R_bc, float)),
                static=True,
            )
            rec.log(
                CAMERA,
                rr.Pinhole(
                    focal_length=[camera.fx, camera.fy],
                    principal_point=[camera.cx, camera.cy],
                    width=camera.width,
                    height=camera.height,
                    camera_xyz=rr.ViewCoordinates.RDF,  # camera x right, y down, z optical axis (docs/frames.md)
                    image_plane_distance=FRUSTUM_M,
                ),
                static=True,
            )

    @staticmethod
    def _marker_colors(pad: PadScene, lit: np.ndarray) -> np.ndarray:
        """Colours (N, 3) uint8: finder markers white, active markers yellow when lit, dark when off."""
        active = np.array([r == "active" for r in pad.roles])
        cols = np.empty((len(pad.roles), 3), dtype=np.uint8)
        cols[~active] = _FINDER_ON
        cols[active & lit] = _ACTIVE_ON
        cols[active & ~lit] = _ACTIVE_OFF
        return cols

    # ------------------------------------------------------------------ buffered, log rate
    def log_vehicle_batch(
        self,
        t: np.ndarray,
        p_w_true: np.ndarray,
        q_wb_true: np.ndarray,
        p_w_est: np.ndarray | None = None,
        q_wb_est: np.ndarray | None = None,
        P_pos: np.ndarray | None = None,
    ) -> None:
        """Send n pose samples at once (no buffering): t (n,) s, positions (n, 3) m, quaternions (n, 4)
        [w,x,y,z], P_pos (n, 3, 3) m²; NaN rows in the estimates mean "no estimate". For a loop that keeps
        its own trace arrays and hands slices over; rows must come after everything already logged."""
        if self._closed:
            return
        t0 = time.perf_counter()
        t = np.asarray(t, dtype=float)
        n = len(t)
        if n == 0:
            return
        nan = np.full((n, 3), np.nan)
        self._send_vehicle(t, np.asarray(p_w_true, float), np.asarray(q_wb_true, float),
                           nan if p_w_est is None else np.asarray(p_w_est, float),
                           np.full((n, 4), np.nan) if q_wb_est is None else np.asarray(q_wb_est, float),
                           np.full((n, 3, 3), np.nan) if P_pos is None else np.reshape(P_pos, (n, 3, 3)))
        self._send_pending()
        self.flush_seconds += time.perf_counter() - t0

    def log_scalars_batch(self, t: np.ndarray, values: Mapping[str, np.ndarray]) -> None:
        """Send whole series at once (no buffering): t (n,) s and, per key ``"group/name"``, values (n,)."""
        if self._closed:
            return
        t0 = time.perf_counter()
        t = np.asarray(t, dtype=float)
        for key, v in values.items():
            v = np.asarray(v, dtype=float)
            if v.shape != t.shape:
                raise ValueError(f"log_scalars_batch: '{key}' has shape {v.shape} but t has shape {t.shape}.")
            self._send_series(key, t, v)
        self._send_pending()
        self.flush_seconds += time.perf_counter() - t0

    def log_rotors_batch(self, t: np.ndarray, cmd: np.ndarray) -> None:
        """Send rotor commands at once (no buffering): t (n,) s, cmd (n, n_rotors) normalised 0–1."""
        if self._closed:
            return
        t0 = time.perf_counter()
        t = np.asarray(t, dtype=float)
        cmd = np.asarray(cmd, dtype=float).reshape(len(t), -1)
        self._send_rotors(t, cmd)
        self._send_pending()
        self.flush_seconds += time.perf_counter() - t0

    # ------------------------------------------------------------------ direct, camera rate and events
    def _at(self, t: float, frame: int | None = None) -> None:
        """Set the recording's time cursor: sim_time, and camera_frame only for camera data."""
        self.rec.reset_time()
        self.rec.set_time(SIM_TIME, duration=float(t))
        if frame is not None:
            self.rec.set_time(CAMERA_FRAME, sequence=int(frame))

    def log_camera_frame(
        self,
        t: float,
        index: int,
        *,
        image: np.ndarray | None = None,
        points_px: np.ndarray | None = None,
        labels: Sequence[str | None] | None = None,
        marker_states: Mapping[str, np.ndarray] | None = None,
        ident_text: str | None = None,
    ) -> None:
        """Log one camera frame at t (s), frame ``index``.

        Args:
            image: raster frame (H, W) or (H, W, 3) uint8; JPEG-compressed unless ``jpeg_quality`` is None.
            points_px: detected (or, in geometric mode, simulated) marker image points (M, 2) px.
            labels: marker name per point, or None / "" / "?" while it is not identified; length M.
            marker_states: pad name → lit flags (N,) bool of its markers at this frame; pads with a
                ``lit_fn`` and no entry here are evaluated with it.
            ident_text: identification state as Markdown (e.g. which active markers are identified).
        """
        if self._closed:
            return
        if image is not None or (ident_text is not None and ident_text != self._ident_last):
            self._at(t, index)
            if image is not None:  # big and 10 Hz at most: one log call is cheap next to the encoding
                self.rec.log(CAMERA_IMAGE, self._image(image))
            if ident_text is not None and ident_text != self._ident_last:  # only changes are logged
                self.rec.log(IDENT, rr.TextDocument(ident_text, media_type=rr.MediaType.MARKDOWN))
                self._ident_last = ident_text
        if points_px is not None:
            pts = np.array(points_px, dtype=float).reshape(-1, 2)
            # None, "" and "?" all mean "not identified" (the loop labels unidentified points "?").
            names = [("" if s in (None, "", "?") else s) for s in labels] if labels is not None else [""] * len(pts)
            if len(names) != len(pts):
                raise ValueError(f"log_camera_frame: {len(pts)} points but {len(names)} labels; give one per point.")
            self._cam.append((float(t), int(index), pts, names))
        states = marker_states or {}
        for pad in self._pads:
            lit = states.get(pad.name)
            if lit is None and pad.lit_fn is not None:
                lit = pad.lit_fn(float(t))
            if lit is not None:
                lit = np.array(lit, dtype=bool)
                if lit.shape != (len(pad.roles),):
                    raise ValueError(
                        f"log_camera_frame: lit states of pad '{pad.name}' have shape {lit.shape}; "
                        f"give one bool per marker, shape ({len(pad.roles)},)."
                    )
                self._lit.setdefault(pad.name, []).append((float(t), int(index), lit))
        self._n_cam += 1
        if self._n_cam >= self.flush_every:
            self.flush()

    def log_aruco_frame(self, t: float, index: int, image: np.ndarray, out) -> None:  # noqa: ANN001
        """One daylight frame with each detected marker's outline, id and pose (``out``: `vision.aruco.ArucoOutput`).

        The outlines (distorted pixels, as in the frame) go to ``camera/aruco`` labelled ``id N``; each marker's
        camera position in the pad frame to the scalars ``aruco/id<N>/{x,y,z}`` and, with its tvec, to the
        identification panel."""
        if self._closed:
            return
        self._at(t, index)
        self.rec.log(CAMERA_IMAGE, self._image(image))
        strips = [np.vstack([m.corners_px, m.corners_px[:1]]) for m in out.markers]
        self.rec.log(CAMERA_ARUCO, rr.LineStrips2D(strips, labels=[f"id {m.id}" for m in out.markers],
                                                   colors=[_GREEN] * len(strips)))
        lines = [f"**frame {index}**: {len(out.markers)} marker(s)" + ("" if out.roi is None else f", region {out.roi}")]
        for m in out.markers:
            p = m.fused.p_pad_cam if m.fused is not None else m.p_pad_cam
            lines.append(f"- id {m.id}: camera at ({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}) m in the pad frame; "
                         f"tvec ({m.p_cam_marker[0]:.2f}, {m.p_cam_marker[1]:.2f}, {m.p_cam_marker[2]:.2f}) m")
            for k, ax in enumerate("xyz"):
                self.rec.log(f"{PLOTS}/aruco/id{m.id}/{ax}", rr.Scalars(float(p[k])))
        self.rec.log(IDENT, rr.TextDocument("\n".join(lines), media_type=rr.MediaType.MARKDOWN))

    def _flush_camera(self) -> None:
        """Detections (one row per frame, M points each) and marker blink colours as partitioned columns."""
        rec = self.rec
        if self._cam:
            t = np.array([c[0] for c in self._cam])
            idx = np.array([c[1] for c in self._cam], dtype=np.int64)
            lengths = np.array([len(c[2]) for c in self._cam])
            pts = np.concatenate([c[2] for c in self._cam]) if lengths.sum() else np.zeros((0, 2))
            names = [n for c in self._cam for n in c[3]]
            cols = np.array([_GREEN if n else _ORANGE for n in names], dtype=np.uint8).reshape(-1, 3)
            rec.send_columns(
                CAMERA_DETECTIONS,
                indexes=[_time_col(t), rr.TimeColumn(CAMERA_FRAME, sequence=idx)],
                columns=rr.Points2D.columns(
                    positions=pts, labels=[n or "?" for n in names], colors=cols, radii=np.full(len(pts), 4.0)
                ).partition(lengths),
            )
            self._cam.clear()
        by_name = {pad.name: pad for pad in self._pads}
        for name, rows in self._lit.items():
            if not rows:
                continue
            pad = by_name[name]
            t = np.array([r[0] for r in rows])
            idx = np.array([r[1] for r in rows], dtype=np.int64)
            colors = np.concatenate([self._marker_colors(pad, r[2]) for r in rows])
            rec.send_columns(
                f"{PADS}/{name}/markers",
                indexes=[_time_col(t), rr.TimeColumn(CAMERA_FRAME, sequence=idx)],
                columns=rr.Points3D.columns(colors=colors).partition(np.full(len(rows), len(pad.roles))),
            )
            rows.clear()
        self._n_cam = 0

    def _image(self, image: np.ndarray) -> rr.Image | rr.EncodedImage:
        """Camera frame as a JPEG blob (cv2, fast) or raw pixels."""
        img = np.asarray(image)
        if self.jpeg_quality is None:
            return rr.Image(img)
        import cv2  # local: only raster mode needs OpenCV here

        bgr = img if img.ndim == 2 else img[..., ::-1]
        ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, int(self.jpeg_quality)])
        if not ok:
            raise ValueError(f"log_camera_frame: OpenCV could not JPEG-encode an image of shape {img.shape}.")
        return rr.EncodedImage(contents=buf.tobytes(), media_type="image/jpeg")

    def log_event(self, t: float, text: str, level: str = "INFO") -> None:
        """Log a state transition or other event at t (s) to the text log ``events`` (level INFO/WARN/ERROR…)."""
        if self._closed:
            return
        self._at(t)
        self.rec.log(EVENTS, rr.TextLog(text, level=level))

    # ------------------------------------------------------------------ the flight recorder
    def log_flight_recorder(self, t: np.ndarray, columns: Mapping[str, np.ndarray]) -> None:
        """Write trace rows through to the file at once, as one entity (`FLIGHT_RECORDER`): t (n,) s and, per
        column name, values (n,) or (n, k) (k lines named ``name[0]`` … ``name[k−1]``). Every column keeps its
        order and count from the first call on.

        The loop calls it every `landsim.sim.loop.RECORD_EVERY_S` of simulated time with the rows since the last
        call, so a run killed outright keeps its trace up to that long before the kill; the full entities follow in
        bigger, cheaper hand-overs. One entity and a non-blocking flush cost well under a millisecond, where
        flushing every entity each second costs several (each entity is its own chunk in the file).
        """
        if self._closed or len(t) == 0:
            return
        t0 = time.perf_counter()
        t = np.asarray(t, dtype=float)
        parts = [np.asarray(v, dtype=float).reshape(len(t), -1) for v in columns.values()]
        if not self._fr_names:
            self._fr_names = [n if p.shape[1] == 1 else f"{n}[{i}]" for n, p in zip(columns, parts)
                              for i in range(p.shape[1])]
            self.rec.log(FLIGHT_RECORDER, rr.SeriesLines(names=self._fr_names), static=True)
        v = np.column_stack(parts)
        n, k = v.shape
        col = pa.ListArray.from_arrays(pa.array(np.arange(0, n * k + 1, k, dtype=np.int32)),
                                       pa.array(v.ravel(), type=pa.float64()))
        ep = "/" + FLIGHT_RECORDER
        fields = [pa.field(SIM_TIME, pa.duration("ns"), nullable=False),
                  pa.field(f"{ep}:Scalars:scalars", col.type, metadata={**_SCALARS_META,
                                                                     b"rerun:entity_path": ep.encode()})]
        self.rec.send_record_batch(pa.RecordBatch.from_arrays([pa.array(_nanos(t), type=pa.duration("ns")), col],
                                                              schema=pa.schema(fields)), index=SIM_TIME)
        self.rec.flush(timeout_sec=0.0)  # non-blocking: the file sink writes it within milliseconds
        self.flush_seconds += time.perf_counter() - t0

    # ------------------------------------------------------------------ flushing
    def flush(self) -> None:
        """Send every buffer as columns (``send_columns`` per entity; scalar series in shared record
        batches) and start the file write without waiting for it."""
        if self._closed:
            return
        t0 = time.perf_counter()
        self._send_buffers()
        self.rec.flush(timeout_sec=0.0)  # non-blocking: the batcher thread writes in the background
        self.flush_seconds += time.perf_counter() - t0

    def _send_buffers(self) -> None:
        """Send the camera frames buffered by log_camera_frame (no-op when empty) and the queued series."""
        if self._n_cam:
            self._flush_camera()
        self._send_pending()

    def _send_rotors(self, t: np.ndarray, cmd: np.ndarray) -> None:
        """Queue rotor commands (n, m) as the m lines of ``plots/rotors/cmd``."""
        m = cmd.shape[1]
        self._send_series("rotors/cmd", t, cmd, names=[f"rotor {i}" for i in range(m)],
                          colors=[_ROTOR_COLORS[i % len(_ROTOR_COLORS)] for i in range(m)])

    def _send_series(
        self,
        key: str,
        t: np.ndarray,
        v: np.ndarray,
        *,
        names: Sequence[str] | None = None,
        colors: Sequence[tuple[int, int, int]] | None = None,
        widths: Sequence[float] | None = None,
    ) -> None:
        """Scalar series as one column at ``plots/<key>``: v is (n,) or (n, k) for k lines in one entity.

        Styling (a static SeriesLines with one name/colour/width per line) is logged on first use.
        """
        if len(t) == 0:
            return
        v = np.asarray(v, dtype=float)
        k = 1 if v.ndim == 1 else v.shape[1]
        path = f"{PLOTS}/{key}"
        if key not in self._styled:
            leaf = key.rsplit("/", 1)[-1]
            self.rec.log(
                path,
                rr.SeriesLines(
                    names=list(names) if names is not None else [leaf],
                    colors=list(colors) if colors is not None else [_AXIS_COLORS.get(leaf, (90, 90, 90))],
                    widths=list(widths) if widths is not None else [1.5] * k,
                ),
                static=True,
            )
            self._styled.add(key)
        self._groups.add(key.split("/", 1)[0])
        t = np.asarray(t, dtype=float)
        group = self._pending.setdefault(t.tobytes(), (t, []))
        group[1].append((path, v))

    def _send_pending(self) -> None:
        """Send the queued scalar series: one Arrow record batch per distinct time column.

        ``rr.Scalars.columns`` + ``send_columns`` cost ~0.4 ms per series in Python; one batch holding every
        series that shares a time column costs about as much as one series. The column metadata is the
        same that ``send_columns`` writes (checked in tests/test_recording.py), so the viewer sees Scalars.
        """
        for t, items in self._pending.values():
            n = len(t)
            fields = [pa.field(SIM_TIME, pa.duration("ns"), nullable=False)]
            arrays = [pa.array(_nanos(t), type=pa.duration("ns"))]
            for path, v in items:
                k = 1 if v.ndim == 1 else v.shape[1]
                offsets = pa.array(np.arange(0, n * k + 1, k, dtype=np.int32))
                col = pa.ListArray.from_arrays(offsets, pa.array(v.ravel(), type=pa.float64()))
                ep = "/" + path
                fields.append(pa.field(f"{ep}:Scalars:scalars", col.type, metadata={**_SCALARS_META,
                                                                                   b"rerun:entity_path": ep.encode()}))
                arrays.append(col)
            self.rec.send_record_batch(pa.RecordBatch.from_arrays(arrays, schema=pa.schema(fields)), index=SIM_TIME)
        self._pending.clear()

    def _send_vehicle(self, t: np.ndarray, p_t: np.ndarray, q_t: np.ndarray, p_e: np.ndarray, q_e: np.ndarray,
                      P: np.ndarray) -> None:
        """Poses, covariance ellipsoids, trails and the derived plots of n rows (shapes as `log_vehicle_batch`)."""
        rec = self.rec
        tc = [_time_col(t)]
        rec.send_columns(
            VEHICLE_TRUE, indexes=tc, columns=rr.Transform3D.columns(translation=p_t, quaternion=_xyzw(q_t))
        )
        has_pe = ~np.isnan(p_e[:, 0])
        has_qe = ~np.isnan(q_e[:, 0])
        has_pose = has_pe & has_qe
        if has_pose.any():
            rec.send_columns(
                VEHICLE_EST,
                indexes=[_time_col(t[has_pose])],
                columns=rr.Transform3D.columns(translation=p_e[has_pose], quaternion=_xyzw(q_e[has_pose])),
            )
        has_P = has_pe & ~np.isnan(P[:, 0, 0])
        if has_P.any():
            half, quat = covariance_ellipsoids(P[has_P], self.n_sigma)
            rec.send_columns(
                COVARIANCE,
                indexes=[_time_col(t[has_P])],
                columns=rr.Ellipsoids3D.columns(
                    centers=p_e[has_P],
                    half_sizes=half,
                    quaternions=quat,
                    colors=np.tile(_ORANGE, (int(has_P.sum()), 1)),
                ),
            )
        self._trail_points(TRAJ_TRUE, t, p_t)
        self._trail_points(TRAJ_EST, t[has_pe], p_e[has_pe])
        if self._live:  # a file gets its trail rows in close(): one send per path instead of one per flush
            self._trail_rows(t[-1])

        # Derived time series, computed once per flush, vectorised; one entity per vector, one line per axis.
        xyz = [_AXIS_COLORS[a] for a in "xyz"]
        rpy = ("roll", "pitch", "yaw")
        self._send_series("position/true", t, p_t, names=[f"{a} true (m)" for a in "xyz"], colors=xyz)
        self._send_series("attitude/true", t, quat_to_euler_deg(q_t), names=[f"{a} true (°)" for a in rpy], colors=xyz)
        if has_pe.any():
            err = p_e[has_pe] - p_t[has_pe]
            self._send_series("position/est", t[has_pe], p_e[has_pe], names=[f"{a} est (m)" for a in "xyz"],
                              colors=xyz, widths=[0.8] * 3)
            self._send_series(
                "pos_error/error", t[has_pe], np.column_stack([err, np.linalg.norm(err, axis=1)]),
                names=["x error (m)", "y error (m)", "z error (m)", "|error| (m)"], colors=[*xyz, (0, 0, 0)],
            )
        if has_qe.any():
            phi = attitude_error_deg(q_t[has_qe], q_e[has_qe])
            self._send_series("attitude/est", t[has_qe], quat_to_euler_deg(q_e[has_qe]),
                              names=[f"{a} est (°)" for a in rpy], colors=xyz, widths=[0.8] * 3)
            self._send_series(
                "att_error/error", t[has_qe], np.column_stack([phi, np.linalg.norm(phi, axis=1)]),
                names=["φx (°)", "φy (°)", "φz (°)", "angle (°)"], colors=[*xyz, (0, 0, 0)],
            )
        if has_P.any():
            k = self.n_sigma
            sig = k * np.sqrt(np.clip(np.diagonal(P[has_P], axis1=1, axis2=2), 0.0, None))
            self._send_series(
                "pos_error/sigma", t[has_P], np.column_stack([sig, -sig]),
                names=[f"+{k:g}σ{a} (m)" for a in "xyz"] + [f"−{k:g}σ{a} (m)" for a in "xyz"],
                colors=xyz * 2, widths=[0.7] * 6,
            )
        self._t_last = float(t[-1])

    def _trail_points(self, path: str, t: np.ndarray, p: np.ndarray) -> None:
        """Keep the first sample of every ``trail_step_s`` interval for the trajectory trail."""
        if len(t) == 0:
            return
        k = np.floor(t / self.trail_step_s)
        _, first = np.unique(k, return_index=True)
        first = first[k[first] > self._trail_last_k[path]]
        if len(first):
            self._trail[path].append(np.column_stack([t[first], p[first]]))
            self._trail_last_k[path] = float(k[first[-1]])

    def _trail_rows(self, t_end: float, *, final: bool = False) -> None:
        """Growing trajectory rows: at every ``trail_period_s`` up to t_end, the whole trail up to that time."""
        k0 = math.floor(self._trail_row_t / self.trail_period_s) + 1 if math.isfinite(self._trail_row_t) else 0
        k1 = math.floor(t_end / self.trail_period_s)
        row_times = [k * self.trail_period_s for k in range(k0, k1 + 1)]
        if final and (not row_times or row_times[-1] < t_end):
            row_times.append(t_end)
        if not row_times:
            return
        for path, color in ((TRAJ_TRUE, _BLUE), (TRAJ_EST, _ORANGE)):
            if not self._trail[path]:
                continue
            pts = np.concatenate(self._trail[path])
            self._trail[path] = [pts]
            strips, times = [], []
            for rt in row_times:
                sel = pts[pts[:, 0] <= rt + 1e-9, 1:]
                if len(sel) >= 2:
                    strips.append(sel)
                    times.append(rt)
            if strips:
                self.rec.send_columns(
                    path,
                    indexes=[_time_col(np.asarray(times))],
                    columns=rr.LineStrips3D.columns(
                        strips=strips, colors=np.tile(color, (len(strips), 1)), radii=np.full(len(strips), 0.05)
                    ),
                )
        self._trail_row_t = row_times[-1]

    def close(self) -> None:
        """Flush every buffer as columns, the final trail row and the layout, then finalise the file; idempotent."""
        if self._closed:
            return
        try:
            self.flush()
            if math.isfinite(self._t_last):
                self._trail_rows(self._t_last, final=True)
            extra = sorted(self._groups - set(STANDARD_GROUPS))
            if extra:  # a group the default layout does not know: resend the layout with a plot for it
                self.rec.send_blueprint(default_blueprint(extra), make_active=True, make_default=True)
            self.rec.flush(timeout_sec=30.0)
        finally:
            self._closed = True
            self.rec.disconnect()  # closes the file sink, which writes the footer

    def __enter__(self) -> TrialRecorder:
        """Use as ``with TrialRecorder(...) as rec:``."""
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        """Close on any exit, including exceptions and KeyboardInterrupt; never swallows them."""
        self.close()
