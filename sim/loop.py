"""The multi-rate closed loop: the one place where the stages are wired together.

A fixed-step scheduler with an explicit integer clock: IMU tick j is time j/imu_rate; the physics runs a whole number
of steps per IMU tick and every other component runs every `imu_rate / rate` ticks. Data flows one way each tick:

    scenario → vehicle (truth) → sensors → estimators → guidance → control → vehicle

THE TRUTH BOUNDARY. The vehicle's true state goes only to the sensors (IMU, GPS, compass, camera: they add their
errors), to scoring and to logging. The estimators, the vision stage, guidance and control see only `ImuSample`,
`GpsSample`, `HeadingSample`, `SensorFrame` (a camera frame without its truth) and the estimates built from them.
"""
from __future__ import annotations

import bisect
import dataclasses
import math
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from landsim.airframes.airframe import load_airframe
from landsim.controller.config import limits_for
from landsim.controller.flight_control import FlightController
from landsim.controller.tuning import design_for
from landsim.core.frames import normal_gravity
from landsim.core.messages import AttitudeEstimate, ImuSample, MarkerPixels, NavEstimate, VisionFix
from landsim.core.rotations import quat_to_euler
from landsim.estimator.ahrs import Ahrs, ImuNoise
from landsim.estimator.gps_nav import GpsNav, GpsNavConfig
from landsim.estimator.relative_nav import MarkerView, RelativeNavFilter, RelNavConfig
from landsim.faults.calibration import Beliefs, draw_beliefs, relnav_noise
from landsim.faults.injector import FaultInjector
from landsim.guidance.aruco_landing import ArucoGuidanceInput, ArucoLandingGuidance, MarkerSighting
from landsim.guidance.state_machine import (
    GpsLandingGuidance,
    GuidanceInput,
    HoldGuidance,
    Phase,
    StateMachine,
    VisionGuidanceInput,
    VisionLandingGuidance,
)
from landsim.guidance.offboard import OffboardGuidance
from landsim.guidance.validity import ValidityFlags, validity
from landsim.mavlink.telemetry import BEACON, FIDUCIAL, OnboardState, TargetEstimate
from landsim.pads.fiducial import FiducialPad
from landsim.pads.pad import PlacedPad
from landsim.scenarios.loader import camera_model, load_pads
from landsim.scenarios.model import Scenario
from landsim.sensors.camera import ExtraLight, GeometricCamera, RasterCamera
from landsim.sensors.daylight import DaylightCamera
from landsim.sensors.navigation import Compass, Gps, Imu
from landsim.sim.scoring import Scorer, Summary
from landsim.vehicle.jsbsim_vehicle import AIRBORNE_START_M, InitialState, JsbsimVehicle
from landsim.vehicle.kinematic import KinematicVehicle, Waypoint
from landsim.vision.aruco import ArucoOutput, ArucoVision
from landsim.vision.marker_health import FrameMonitor, MarkerHealth
from landsim.vision.pipeline import VisionOutput, VisionPipeline


def component_rng(seed: int, name: str) -> np.random.Generator:
    """The generator of one component: seeded from the scenario seed and the component's name, so adding a
    component never changes another's stream."""
    return np.random.default_rng(np.random.SeedSequence([seed, zlib.crc32(name.encode())]))


#: The trace columns whose every value must be finite whenever they are logged (truth, navigation solution,
#: attitude estimate, rotor commands, wind); the first non-finite one ends the trial as a fault.
FINITE_COLUMNS = ("p_true", "v_true", "q_true", "p_est", "v_est", "q_est", "rotor_cmd", "wind")


class NonFiniteState(RuntimeError):
    """A truth or estimate quantity became NaN or infinite: an internal fault, never a landing outcome.

    Attributes:
        quantity: the trace column (e.g. ``"p_true[2]"``).
        t: simulated time of the first non-finite row (s).
    """

    def __init__(self, quantity: str, t: float) -> None:
        super().__init__(f"non-finite {quantity} at t = {t:.3f} s (simulated)")
        self.quantity, self.t = quantity, t


class Trace:
    """Columns sampled at the log rate (SI units), stored as one preallocated row-major array so that a log row is a
    single numpy assignment. Column views: t, p_true, v_true, q_true, p_est, v_est, q_est (the navigation solution
    control flies on), rotor_cmd, wind, p_var (variances of that position, world axes), and for vision landings
    p_l_est (pad-relative estimate), sigma_pos, nis, height_ok, cov_ok,
    vision_mode, nees_pos (the position NEES against the truth, in vision mode only) and bearing_updates (accepted
    marker-bearing updates so far); faults_active (injected faults acting, `landsim.faults`); NaN where unused."""

    def __init__(self, rows: int, n_rotors: int) -> None:
        widths = {"t": 1, "p_true": 3, "v_true": 3, "q_true": 4, "p_est": 3, "v_est": 3, "q_est": 4, "rotor_cmd": n_rotors,
                  "wind": 3, "p_var": 3, "p_l_est": 3, "sigma_pos": 1, "nis": 1, "height_ok": 1, "cov_ok": 1, "vision_mode": 1,
                  "nees_pos": 1, "bearing_updates": 1, "faults_active": 1}
        self._slices: dict[str, slice | int] = {}
        c = 0
        for name, w in widths.items():
            self._slices[name] = c if w == 1 else slice(c, c + w)
            c += w
        self.data = np.full((rows, c), np.nan)
        #: Columns up to the end of the last of `FINITE_COLUMNS` (they lead the row), for the per-row finite check.
        self.n_finite = max(s.stop if isinstance(s, slice) else s + 1 for k, s in self._slices.items() if k in FINITE_COLUMNS)
        self.phase: list[str] = []
        #: (t, text) of every injected fault's start and end (`landsim.faults.injector`).
        self.events: list[tuple[float, str]] = []
        self.n = 0

    def append(self, row: list[float], phase: str) -> None:
        """Add one row (in column order) unless the buffer is full."""
        if self.n < len(self.data):
            self.data[self.n] = row
            self.phase.append(phase)
            self.n += 1

    def first_non_finite(self) -> str | None:
        """The first of `FINITE_COLUMNS` (with its index) that is not finite in the last row, or None."""
        row = self.data[self.n - 1]
        for name in FINITE_COLUMNS:
            sl = self._slices[name]
            vals = row[sl] if isinstance(sl, slice) else row[sl:sl + 1]
            bad = np.flatnonzero(~np.isfinite(vals))
            if len(bad):
                return f"{name}[{bad[0]}]" if isinstance(sl, slice) else name
        return None

    def __getattr__(self, name: str) -> np.ndarray:
        sl = self.__dict__["_slices"].get(name)
        if sl is None:
            raise AttributeError(name)
        return self.__dict__["data"][: self.__dict__["n"], sl]


@dataclass(frozen=True)
class TrialResult:
    """What a trial returns: the summary, the trace and the guidance transitions."""

    summary: Summary
    trace: Trace
    guidance: StateMachine


ProgressFn = Callable[[float, float], None]

_NO_REL = [math.nan] * 10


class VisionStats:
    """Onboard vision events over a trial: first detection, identification, last sighting of the target."""

    def __init__(self) -> None:
        self.first_detection_s: float | None = None
        self.identified_s: float | None = None
        self.latency_frames: int | None = None
        self.candidate_seen_t: float | None = None
        self.target_seen_t: float | None = None
        self.identified = False
        self.frames = 0
        self.poses = 0
        self.bearing_updates = 0  # frames without a pose whose marker pixels the filter fused (accepted updates)
        self.first_seen_by_id: dict[int, float] = {}  # fiducial pads: first detection of each marker id (s)
        self.aruco_frames: list[tuple[float, tuple[int, ...]]] = []  # fiducial pads: (capture time, ids) per frame

    def update(self, out: VisionOutput) -> None:
        """Take one frame's output."""
        t = out.t_capture
        self.frames += 1
        tr = out.tracking
        if tr.any_detected and self.first_detection_s is None:
            self.first_detection_s = t
        if any(s.det is not None and not s.rejected for s in tr.tracks):
            self.candidate_seen_t = t
        # `identified` is the current state (a live track carries the target's codes); `identified_s` the first time.
        self.identified = tr.target_identified
        if tr.target_identified and self.identified_s is None:
            self.identified_s, self.latency_frames = t, tr.latency_frames
        if out.pose is not None:  # the identified target, seen whole or tracked in a partial view
            self.target_seen_t = t
            self.poses += 1

    def update_aruco(self, out: ArucoOutput) -> None:
        """Take one ArUco frame's output: a marker of the target pad is its identification (the dictionary's codes)."""
        t = out.t_capture
        self.frames += 1
        self.identified = bool(out.markers)
        if out.markers:
            if self.first_detection_s is None:
                self.first_detection_s = t
            if self.identified_s is None:
                self.identified_s, self.latency_frames = t, 0
            self.candidate_seen_t = self.target_seen_t = t
            self.poses += len(out.markers)
            for m in out.markers:
                self.first_seen_by_id.setdefault(m.id, t)
        self.aruco_frames.append((t, out.ids))

#: Trace rows handed to the recorder at once: 40 s of simulated time at the default 25 Hz log rate, which a live
#: viewer sees arrive every 0.4–3 s of wall time. Each hand-over costs ~5 ms of Rerun calls whatever its size.
RECORD_CHUNK_ROWS = 1000

#: Simulated time between writes of the trace's core columns through to the file (the recorder's flight recorder,
#: s): a run killed outright (SIGKILL, no handler runs) keeps its trace up to this long before the kill, plus the
#: milliseconds of wall time the file write takes. One entity per write keeps it cheap (tests/test_loop.py).
RECORD_EVERY_S = 1.0

#: Guidance phases as numbers for the recorded phase plot.
PHASE_INDEX = {p: float(i) for i, p in enumerate(Phase)}


class Trial:
    """One closed-loop trial of a scenario, built from its settings.

    Args:
        sc: the validated scenario.
        recorder: optional `landsim.sim.recording.TrialRecorder`-like sink, fed at the log rate.
        link: optional `landsim.mavlink.link.MavlinkLink`, ticked before every guidance step with the onboard state.
    """

    def __init__(self, sc: Scenario, recorder=None, link=None) -> None:  # noqa: ANN001 (recorder, link duck-typed)
        self.sc = sc
        self.recorder = recorder
        self.link = link
        seed = sc.scenario.seed
        r = sc.rates
        self.dt = 1.0 / r.physics_hz
        start = sc.start
        yaw0 = math.radians(start.yaw_deg)
        if sc.scenario.vehicle == "kinematic":
            wps = [Waypoint(w.t_s, w.position_m, tuple(math.radians(a) for a in w.rpy_deg)) for w in sc.kinematic.waypoints]
            # Its world's gravity, as JSBSim's at the home point (truth side: the onboard model below is its own).
            self.vehicle = KinematicVehicle(wps, self.dt, normal_gravity(sc.scenario.home_lat_deg))
        else:
            self.vehicle = JsbsimVehicle(
                sc.scenario.airframe, self.dt, InitialState(start.position_m, start.velocity_mps, yaw0), sc.wind,
                seed=int(component_rng(seed, "turbulence").integers(1, 2**31 - 1)),
                home_lat_deg=sc.scenario.home_lat_deg, home_lon_deg=sc.scenario.home_lon_deg,
            )
        # The onboard gravity model: WGS84 normal gravity at the surveyed home point (configuration, not the simulator).
        g = self.gravity = normal_gravity(sc.scenario.home_lat_deg)
        placed = load_pads(sc, sc.camera.rate_hz if sc.camera.enabled else None)
        self.pads = [pp for pp, _ in placed]
        # What the vehicle believes (nominal values plus the trial's calibration errors), apart from the truth.
        self.beliefs, imu_scale = draw_beliefs(sc, camera_model(sc) if sc.camera.enabled else None, self.pads,
                                               component_rng(seed, "calibration"))
        b = self.beliefs
        # Sensors: the truth boundary. Each has its own generator.
        self.imu = Imu(sc.imu, component_rng(seed, "imu"), imu_scale)
        self.gps = Gps(sc.gps, component_rng(seed, "gps"))
        self.compass = Compass(sc.compass, component_rng(seed, "compass"))
        # Onboard estimators, initialised from the first sensor samples as an autopilot does before take-off.
        truth0 = self.vehicle.state()
        imu0 = self.imu.sample(0.0, self.vehicle.specific_force(), self.vehicle.body_rates())
        fix0 = self.gps.sample(truth0)
        head0 = self.compass.sample(0.0, quat_to_euler(truth0.q_wb)[2])
        self.ahrs = Ahrs(sc.ahrs, ImuNoise(b.accel_noise, b.gyro_noise, b.accel_bias), b.compass_noise, gravity=g)
        self.ahrs.initialise(imu0.f_b, head0.yaw)
        # The filter's GPS noise is the receiver's white noise plus 0.1 m for the part of the drift that varies within
        # its correlation window (the slow drift itself is not observable: it passes into the estimate); the velocity
        # σ has a floor so that an ideal receiver does not make the filter singular.
        self.nav = GpsNav(GpsNavConfig(gps_pos_sigma=math.hypot(b.gps_noise_h, 0.1), gps_alt_sigma=max(b.gps_noise_v, 0.02),
                                       gps_vel_sigma=max(b.gps_vel_noise, 0.02)), g, fix0.p_w, fix0.v_w)
        # Control and guidance.
        af = load_airframe(sc.scenario.airframe)
        design = design_for(sc.control, sc.scenario.airframe, sc.imu.rate_hz)
        self.controller = FlightController(af, design.gains, limits_for(sc.control, af, g), g)
        if -start.position_m[2] > AIRBORNE_START_M:  # in flight at the start: holding the attitude the AHRS aligned to
            self.controller.trim(self.ahrs.q_wb)
        pad = sc.target_pad
        p_est0 = tuple(fix0.p_w.tolist())
        self.camera = self.vision = self.relnav = self.cam_model = None
        self.marker_health: MarkerHealth | None = None
        self.fit_height_m: float | None = None  # the target pad's fit height with this camera (m), when it has one
        # The surveyed target (the onboard side's belief of where it lies), and its true placement (scoring, logging).
        surveyed = next((bp for bp, (_, is_t) in zip(b.pads, placed) if is_t), None)
        if sc.camera.enabled:
            self._build_vision(sc, next(pp for pp, is_t in placed if is_t), surveyed, b)
        # The fault injector (truth side): its own generator per fault; the camera's LEDs through its light hook.
        self.faults = FaultInjector(sc.faults, lambda name: component_rng(seed, name), self.pads, self.vehicle,
                                    sc.camera.rate_hz if sc.camera.enabled else None)
        if self.camera is not None and self.faults.has_lights:
            self.camera.light_hook = self.faults.lights
        #: The ArUco paper's algorithms fly on the GPS/INS solution, as its ArduCopter did.
        self.fly_on_gps = sc.guidance.mode in ("aruco-static", "aruco-adaptive")
        #: The last few ArUco frames with their arrival times (capture + latency), oldest first.
        self._aruco_out: list[tuple[float, ArucoOutput]] = []
        if sc.guidance.mode == "hold":
            self.guidance: StateMachine = HoldGuidance(tuple(start.position_m), yaw0)
        elif sc.guidance.mode == "offboard":  # an external program flies it, through `link` (landsim.mavlink)
            self.guidance = OffboardGuidance(sc.guidance, p_est0, yaw0)
        elif self.fly_on_gps:
            assert surveyed is not None and self.cam_model is not None
            self.guidance = ArucoLandingGuidance(sc.guidance, (surveyed.p_w[0], surveyed.p_w[1], 0.0), yaw0, p_est0,
                                                 self.cam_model.R_bc, adaptive=sc.guidance.mode == "aruco-adaptive")
        elif sc.guidance.mode == "vision-landing":
            assert pad is not None
            self.guidance = VisionLandingGuidance(sc.guidance, (surveyed.p_w[0], surveyed.p_w[1], 0.0), yaw0,
                                                  p_est0, self.fit_height_m)
        else:
            assert pad is not None and surveyed is not None
            self.guidance = GpsLandingGuidance(sc.guidance, (surveyed.p_w[0], surveyed.p_w[1], 0.0), yaw0, p_est0)
        self.scorer = Scorer(sc, af, self.pads)
        self.n_rotors = af.n_rotors
        self._world: tuple[NavEstimate, list[float], list[float]] | None = None  # `_relnav_world`'s last conversion
        self._valid: tuple[NavEstimate, ValidityFlags] | None = None  # `_relnav_validity`'s last flags

    def _build_vision(self, sc: Scenario, target: PlacedPad, surveyed: PlacedPad, b: Beliefs) -> None:
        """The camera (a sensor: it sees the truth, with the true calibration), and the vision stage and the
        pad-relative filter (onboard: the believed camera ``b.camera`` and the surveyed pad)."""
        c = sc.camera
        true_model = camera_model(sc)
        model = b.camera
        rng = component_rng(sc.scenario.seed, "camera")
        tilt_extra = sc.relnav.ahrs_tilt_extra_sigma
        self.frame_monitor = FrameMonitor()
        if isinstance(target.model, FiducialPad):
            # The fiducial pad: daylight frames (the true camera), ArUco detection (the believed one), one pose per marker.
            self.camera = DaylightCamera(true_model, rng, illuminance_lux=c.illuminance_lux, motion_blur=c.motion_blur)
            # The paper's algorithms read the markers, not the filter: no filter fixes to solve for, no filter.
            paper = sc.guidance.mode in ("aruco-static", "aruco-adaptive")
            self.vision = ArucoVision(model, target.model, solver=None if paper else c.solver, tilt_sigma_extra=tilt_extra)
            if paper:
                self.target_pad, self.cam_model = target, model
                self.fit_height_m = model.fit_height_m(target.model.half_extent_m)
                return
        elif c.mode == "raster":
            lights = [ExtraLight(np.array(s.position_m), s.diameter_m, s.intensity) for s in c.street_lights]
            self.camera = RasterCamera(true_model, rng, motion_blur=c.motion_blur, extra_lights=lights)
        else:
            self.camera = GeometricCamera(true_model, rng, sigma_px=c.sigma_px, dropout=c.dropout, spurious_rate=c.spurious_rate)
        if not isinstance(target.model, FiducialPad):
            # σ has a floor: a noise-free camera would make the pose covariances singular.
            # The vehicle's pad database: the other pads of the scenario.
            self.vision = VisionPipeline(model, target.model, max(b.sigma_px, 0.05), c.solver, tilt_extra,
                                         tuple(p.model for p in self.pads if p.name != target.name))
            self.marker_health = self.vision.health
        # A gravity-aided pose repeats the AHRS tilt, so its tilt is not independent information for the filter. The
        # sensor noise follows the beliefs ([gps], [imu] unless [onboard] or [relnav] overrides it).
        rn = dataclasses.replace(sc.relnav, vision_latency_s=c.latency_s,
                                 vision_tilt_update=sc.relnav.vision_tilt_update and c.solver != "gravity_aided",
                                 **relnav_noise(sc, b, RelNavConfig()))
        markers = (MarkerView(target.model.pts_l, model.K, model.width, model.height)
                   if c.marker_bearings and not isinstance(target.model, FiducialPad) else None)
        self.relnav = RelativeNavFilter(rn, surveyed.p_w, surveyed.yaw, model.R_bc, model.lever_b, markers,
                                        b.calibration_sigma, gravity=self.gravity)
        self.target_pad = target
        self.cam_model = model
        # The lowest height at which the whole target pad fits the frame: guidance's final height follows from it (the
        # vision stage and the filter derive their heights from the same pad and camera).
        self.fit_height_m = model.fit_height_m(target.model.half_extent_m)

    def run(self, progress: ProgressFn | None = None) -> TrialResult:
        """Fly until guidance is done (plus one second) or the duration runs out.

        The clock is the IMU tick j (time j/imu_rate): every other rate divides the IMU rate, and the physics runs
        `physics_hz / imu_rate` steps per IMU tick.
        """
        sc, r = self.sc, self.sc.rates
        imu_hz = sc.imu.rate_hz
        n_sub = round(r.physics_hz / imu_hz)
        m_gps = round(imu_hz / sc.gps.rate_hz)
        m_compass = round(imu_hz / sc.compass.rate_hz)
        m_outer = round(imu_hz / r.outer_hz)
        m_guid = round(imu_hz / r.guidance_hz)
        m_log = round(imu_hz / r.log_hz)
        record_rows = max(1, round(RECORD_EVERY_S * r.log_hz))  # trace rows per hand-over to the recorder
        j_end = round(sc.scenario.duration_s * imu_hz)
        dt_imu, dt_outer = 1.0 / imu_hz, m_outer / imu_hz
        trace = self._trace = Trace(j_end // m_log + 2, self.n_rotors)
        cam, relnav = self.camera, self.relnav
        m_cam = round(imu_hz / sc.camera.rate_hz) if cam is not None else 0
        # (arrival time, pose fix or a frame's marker pixels), in arrival order
        fixes: list[tuple[float, VisionFix | MarkerPixels]] = []
        self.vstats = VisionStats()
        vehicle, imu, gps, compass, ahrs, nav = self.vehicle, self.imu, self.gps, self.compass, self.ahrs, self.nav
        faults = self.faults
        f_imu, f_gps, f_compass, f_frames = faults.has_imu, faults.has_gps, faults.has_compass, faults.has_frames
        ctrl, guid, scorer, rec = self.controller, self.guidance, self.scorer, self.recorder
        link = self.link
        handler = guid.handle if isinstance(guid, OffboardGuidance) else None
        self._sent = 0
        self._fr_sent = 0  # trace rows already in the flight recorder
        advance, set_rotors = vehicle.advance, vehicle.set_rotor_commands
        # Mean true specific force over the last IMU interval and the body rates at its end (at t = 0: now).
        f_true, w_true = vehicle.specific_force(), vehicle.body_rates()
        low = vehicle.near_ground()  # the scorer's cheap contact pre-check, as `advance` returns it
        fx = fy = fz = 0.0
        v_prev = tuple(nav.v)
        p_nav, v_nav = self._nav_solution()
        sp = guid.step(self._guidance_input(0.0, 1.0))
        rotor = [0.0] * self.n_rotors
        n_trans = len(guid.transitions)
        wall0 = time.perf_counter()
        # Every period is a whole number of IMU ticks, so on a tick that is not a multiple of their greatest common
        # divisor none of the slower components is due: one test then skips all their checks.
        m_event = math.gcd(m_compass, m_gps, m_outer, m_log, m_cam)
        j = 0
        fault: NonFiniteState | None = None
        try:
            try:
                while j < j_end:
                    t = j * dt_imu
                    event = j % m_event == 0
                    # --- truth → sensors: the boundary ---
                    # An IMU integrates: its accelerometer sample is the mean specific force over the interval (the
                    # delta-velocity), so short contact impulses are not aliased away.
                    s = imu.sample(t, f_true, w_true)
                    if f_imu:
                        s = faults.imu(s)
                    if event and j % m_compass == 0:
                        head = compass.sample(t, vehicle.true_yaw())
                        ahrs.update_heading((faults.heading(head) if f_compass else head).yaw)
                    # --- estimators: onboard signals only from here on ---
                    fb = s.f_b
                    ahrs.update_imu(t, s.omega_b, dt_imu)
                    fx, fy, fz = fx + fb[0], fy + fb[1], fz + fb[2]
                    if relnav is not None:
                        att = self._relnav_imu(t, s, fixes)
                    if event:
                        if j % m_gps == 0 and j > 0:
                            fix = gps.sample(vehicle.state())
                            if f_gps:
                                fix = faults.gps(fix)
                            if fix is not None:
                                nav.update_gps(fix)
                                if relnav is not None:
                                    relnav.update_gps(fix)
                        if cam is not None and j % m_cam == 0:
                            # --- camera (truth → sensor) → vision stage (onboard) ---
                            frame = cam.capture(vehicle.state(), self.pads, j // m_cam)
                            if f_frames:
                                frame = faults.frame(frame)  # lost (None) or frozen frames
                            onboard = frame.onboard() if frame is not None else None
                            if onboard is not None and self.frame_monitor.fresh(onboard):
                                out = self.vision.process(onboard, att if relnav is not None else ahrs.estimate())
                                if isinstance(out, ArucoOutput):  # fiducial pad: one fix per marker
                                    self.vstats.update_aruco(out)
                                    arrive = out.t_capture + sc.camera.latency_s
                                    if relnav is not None:
                                        fixes.extend((arrive, mo.fix(out.t_capture)) for mo in out.markers)
                                    self._aruco_out = [*self._aruco_out[-3:], (arrive, out)]
                                else:
                                    self.vstats.update(out)
                                    self._queue_fix(out, fixes)
                                if rec is not None:
                                    self._record_frame(frame, out)
                        if j % m_outer == 0:
                            f_mean = (fx / m_outer, fy / m_outer, fz / m_outer)
                            fx = fy = fz = 0.0
                            # The acceleration from the navigation filter's velocity: the AHRS's manoeuvre
                            # compensation (it low-passes it and the specific force alike).
                            vn = nav.v
                            a_nav = ((vn[0] - v_prev[0]) / dt_outer, (vn[1] - v_prev[1]) / dt_outer,
                                     (vn[2] - v_prev[2]) / dt_outer)
                            v_prev = tuple(vn)
                            ahrs.correct(f_mean, dt_outer, a_nav)
                            nav.predict(t, f_mean, ahrs.q_wb, dt_outer)
                            p_nav, v_nav = self._nav_solution()
                            # --- faults: starts and ends on their schedule (the rotor and gust ones in the physics) ---
                            if faults:
                                for ev in faults.step(t, guid.phase):
                                    self._log_event(*ev)
                            # --- guidance ---
                            if j % m_guid == 0:
                                if link is not None:  # MAVLink: the onboard state out, the peer's commands in
                                    link.tick(self._onboard_state(t), handler)
                                sp = guid.step(self._guidance_input(t, ctrl.thrust_ratio))
                                if len(guid.transitions) > n_trans:
                                    self._log_transitions(guid, n_trans)
                                    n_trans = len(guid.transitions)
                                    if guid.done:
                                        j_end = min(j_end, j + round(imu_hz))
                            # --- control: outer loops ---
                            ctrl.update_outer(p_nav, v_nav, ahrs.q_wb, sp, dt_outer)
                    # --- control: inner loops → vehicle ---
                    rotor = ctrl.update_inner(ahrs.q_wb, ahrs.omega_b, dt_imu)
                    set_rotors(rotor)
                    # --- scoring and logging: truth ---
                    if low:  # the scorer's cheap pre-check, here to spare a call per tick in flight
                        scorer.check_contact(t, vehicle)
                    if event and j % m_log == 0:
                        self._log(trace, t, rotor)
                        if progress is not None:
                            progress(t, sc.scenario.duration_s)
                        if rec is not None and trace.n - self._fr_sent >= record_rows:
                            self._flight_recorder(trace)
                            if trace.n - self._sent >= RECORD_CHUNK_ROWS:
                                self._send(trace)
                    f_true, w_true, low = advance(n_sub)
                    j += 1
            except NonFiniteState as e:  # an internal fault: the trial ends here, and is scored as nothing else
                fault = e
        finally:
            wall = time.perf_counter() - wall0
            try:
                if fault is None and (trace.n == 0 or trace.t[-1] < (j - 0.5) * dt_imu):  # not when this tick's row is logged
                    self._log(trace, j * dt_imu, rotor)
            except NonFiniteState as e:
                fault = e
            finally:
                if rec is not None:
                    self._flight_recorder(trace)
                    self._send(trace)  # whatever ended the loop (done, crash, Ctrl-C), the rows so far reach the file
        summary = scorer.summary(guid, j * dt_imu, wall, trace, self.vstats if cam is not None else None,
                                 fault=None if fault is None else str(fault))
        summary = dataclasses.replace(summary, injected_faults=faults.report(),
                                      calibration_errors=self.beliefs.errors or None)
        return TrialResult(summary, trace, guid)

    def _queue_fix(self, out: VisionOutput, fixes: list[tuple[float, VisionFix | MarkerPixels]]) -> None:
        """The frame's pose fix, or without one its marker pixels (marker bearings), into the arrival queue: after
        the camera's latency, plus any injected jitter (so the queue is kept in arrival order)."""
        lat = self.sc.camera.latency_s
        if self.faults.has_latency:
            lat += self.faults.latency_extra(out.t_capture)
        if out.pose is not None:
            p = out.pose
            msg: VisionFix | MarkerPixels = VisionFix(out.t_capture, p.R_pad_cam, p.p_pad_cam, p.cov, p.tilt_info,
                                                      out.intrinsics_jac)
        elif len(out.points_px):  # no pose: the filter may still use the pixels (marker bearings), each with its σ
            msg = MarkerPixels(out.t_capture, out.points_px, out.sigma_px, out.points_sigma_px)
        else:
            return
        bisect.insort(fixes, (out.t_capture + lat, msg), key=lambda f: f[0])

    def _relnav_imu(self, t: float, s: ImuSample, fixes: list[tuple[float, VisionFix | MarkerPixels]]) -> AttitudeEstimate:
        """The pad-relative filter's IMU-rate work at tick time ``t`` (s): predict with the IMU sample ``s`` and the
        AHRS attitude, then fuse the vision fixes and marker pixels that have arrived by ``t``. Returns the attitude
        estimate it used (the vision stage takes the same one)."""
        relnav = self.relnav
        att = self.ahrs.estimate()
        relnav.predict_imu(s, att)
        while fixes and fixes[0][0] <= t + 1e-9:
            m = fixes.pop(0)[1]
            if isinstance(m, VisionFix):
                relnav.update_vision(m)
            else:
                self.vstats.bearing_updates += relnav.update_bearings(m).accepted
        return att

    def _log(self, trace: Trace, t: float, rotor: list[float]) -> None:
        """One row of truth and estimates (truth for scoring and logging only)."""
        v = self.vehicle
        truth = v.truth_row()
        relnav = self.relnav
        if relnav is not None and relnav.initialized:
            est, p_nav, v_nav = self._relnav_world()
            # diag(R P Rᵀ) of the position covariance, R = rot_z(ψ_pad) (in scalars: this runs at the log rate)
            c, s = math.cos(est.pad_yaw), math.sin(est.pad_yaw)
            (P00, P01, _), (P10, P11, _), (_, _, P22) = est.P_pos.tolist()
            p_var = [c * c * P00 - c * s * P01 - s * c * P10 + s * s * P11,
                     s * s * P00 + s * c * P01 + c * s * P10 + c * c * P11, P22]
            f = self._relnav_validity(est)
            vis = est.mode == "vision"
            nees = math.nan
            if vis:
                # Truth for scoring only: the pad-relative position error and its NEES εᵀ P⁻¹ ε (3 dof).
                tp = self.target_pad
                cp, sp = math.cos(tp.yaw), math.sin(tp.yaw)
                d0, d1, d2 = (truth[0] - tp.p_w[0], truth[1] - tp.p_w[1], truth[2] - tp.p_w[2])
                e = est.p_l - (cp * d0 + sp * d1, cp * d1 - sp * d0, d2)  # ε = p̂_l − R_w_lᵀ (p_w − p_pad)
                nees = float(e @ np.linalg.solve(est.P_pos, e))
            rel = [*est.p_l, f.sigma_pos_m, est.nis_last, float(f.height_ok), float(f.covariance_ok), float(vis), nees,
                   float(est.bearing_updates)]
        else:
            p_nav, v_nav = self.nav.p, self.nav.v
            Px, Py, Pz = self.nav.P
            p_var = (Px[0], Py[0], Pz[0])
            rel = _NO_REL
        row = [t, *truth, *p_nav, *v_nav, *self.ahrs.q_wb, *rotor, *v.wind_row(), *p_var, *rel,
               float(self.faults.active_count(t)) if self.faults else 0.0]
        trace.append(row, self.guidance.phase)
        if not math.isfinite(sum(row[: trace.n_finite])):  # one sum: NaN and ±inf propagate
            bad = trace.first_non_finite()
            if bad is not None:
                raise NonFiniteState(bad, t)

    def _nav_solution(self) -> tuple[list[float], list[float]]:
        """Position (m) and velocity (m/s) NED that control and guidance fly on.

        The GPS/INS filter, or in a vision landing the pad-relative filter placed at the surveyed pad: near the pad
        it is the better solution (after the hand-over it carries the vision fixes and its own GPS-drift estimate).
        """
        relnav = self.relnav
        if relnav is not None and relnav.initialized and not self.fly_on_gps:
            return self._relnav_world()[1:]
        return self.nav.p, self.nav.v

    def _relnav_world(self) -> tuple[NavEstimate, list[float], list[float]]:
        """The pad-relative filter's estimate with its world position (m) and velocity (m/s) NED, converted once
        per estimate: control, guidance and logging all read them between two changes of the filter."""
        est = self.relnav.estimate()
        if self._world is None or self._world[0] is not est:
            self._world = (est, est.p_w.tolist(), est.v_w.tolist())
        return self._world

    def _relnav_validity(self, est: NavEstimate) -> ValidityFlags:
        """`validity` of the estimate ``est``, evaluated once per estimate (guidance and logging both ask)."""
        if self._valid is None or self._valid[0] is not est:
            self._valid = (est, validity(est, self.sc.guidance))
        return self._valid[1]

    def _onboard_state(self, t: float) -> OnboardState:
        """What the autopilot knows at ``t`` (s), for the MAVLink link: the AHRS, the navigation solution, the guidance
        phase and, with the pad-relative filter in vision mode, the landing target. Onboard estimates only."""
        p, v = self._nav_solution()
        relnav, tgt = self.relnav, None
        if relnav is not None and relnav.initialized:
            est = relnav.estimate()
            if est.mode == "vision":
                pad = self.target_pad.model
                tgt = TargetEstimate.from_nav(est, pad.half_extent_m, FIDUCIAL if isinstance(pad, FiducialPad) else BEACON)
        g = self.guidance
        return OnboardState(t, self.ahrs.q_wb, self.ahrs.omega_b, p, v, g.phase, g.transitions, tgt)

    def _guidance_input(self, t: float, thrust_ratio: float) -> GuidanceInput | VisionGuidanceInput:
        """The guidance step's input, from onboard estimates only."""
        p_nav, v_nav = self._nav_solution()
        p, v = tuple(p_nav), tuple(v_nav)
        if isinstance(self.guidance, ArucoLandingGuidance):
            # The latest ArUco frame that has reached guidance (after the vision latency).
            arrived = [o for arrive, o in self._aruco_out if arrive <= t + 1e-9]
            frame, marks = -1, ()
            if arrived:
                frame = arrived[-1].index
                marks = tuple(MarkerSighting(m.id, tuple(m.p_level_marker.tolist())) for m in arrived[-1].markers)
            yaw = quat_to_euler(self.ahrs.q_wb)[2]
            return ArucoGuidanceInput(t, p, v, thrust_ratio, yaw, frame, marks)
        if not isinstance(self.guidance, VisionLandingGuidance):
            return GuidanceInput(t, p, v, thrust_ratio)
        relnav, st = self.relnav, self.vstats
        p_l = None
        valid = False
        if relnav is not None and relnav.initialized:
            est = relnav.estimate()
            valid = self._relnav_validity(est).valid
            if est.mode == "vision":
                p_l = tuple(est.p_l.tolist())
        return VisionGuidanceInput(t, p, v, thrust_ratio, p_l, st.candidate_seen_t, st.target_seen_t, st.identified, valid,
                                   self.controller.wind_saturated,
                                   self.marker_health.unsafe_reason if self.marker_health is not None else None)

    def _record_frame(self, frame, out: VisionOutput | ArucoOutput) -> None:  # noqa: ANN001
        """The camera view and what the vision stage made of it."""
        if isinstance(out, ArucoOutput):
            self.recorder.log_aruco_frame(frame.t, out.index, frame.image, out)
            return
        labels = ["?"] * len(out.points_px)
        tgt = out.tracking.target
        if tgt is not None:
            for k, i in enumerate(tgt.finder_idx):
                if i >= 0:
                    labels[int(i)] = tgt.pad.names[k]
        st = self.vstats
        text = (f"{'target identified' if st.identified else 'not identified'}; {len(out.tracking.tracks)} track(s); "
                f"pose: {'yes' if out.pose is not None else 'no'}")
        self.recorder.log_camera_frame(frame.t, out.index, image=frame.image,
                                       points_px=out.points_px if frame.image is None else None,
                                       labels=labels if frame.image is None else None, ident_text=text)

    def _flight_recorder(self, trace: Trace) -> None:
        """Write the trace's core rows not yet there through to the file (`TrialRecorder.log_flight_recorder`)."""
        a, b = self._fr_sent, trace.n
        self.recorder.log_flight_recorder(trace.t[a:b], {
            "p_true": trace.p_true[a:b], "q_true": trace.q_true[a:b], "p_est": trace.p_est[a:b],
            "q_est": trace.q_est[a:b], "phase": np.array([PHASE_INDEX[p] for p in trace.phase[a:b]], float)})
        self._fr_sent = b

    def _send(self, trace: Trace) -> None:
        """Hand the trace rows not yet recorded to the recorder as columns (one call per signal group)."""
        a, b = self._sent, trace.n
        if b <= a:
            return
        rec = self.recorder
        t = trace.t[a:b]
        P = np.zeros((b - a, 3, 3))
        P[:, [0, 1, 2], [0, 1, 2]] = trace.p_var[a:b]  # the recorder draws the ellipsoid and the σ bands
        rec.log_vehicle_batch(t, trace.p_true[a:b], trace.q_true[a:b], trace.p_est[a:b], trace.q_est[a:b], P)
        w = trace.wind[a:b]
        rec.log_scalars_batch(t, {"wind/north": w[:, 0], "wind/east": w[:, 1], "wind/down": w[:, 2],
                                  "guidance/phase": np.array([PHASE_INDEX[p] for p in trace.phase[a:b]], float)})
        rec.log_rotors_batch(t, trace.rotor_cmd[a:b])
        if self.faults:
            rec.log_scalars_batch(t, {"faults/active": trace.faults_active[a:b]})
        if self.relnav is not None:
            rec.log_scalars_batch(t, {"filter/nis": trace.nis[a:b], "filter/nees": trace.nees_pos[a:b],
                                      "filter/sigma_pos": trace.sigma_pos[a:b], "flags/height_ok": trace.height_ok[a:b],
                                      "flags/covariance_ok": trace.cov_ok[a:b], "flags/vision_mode": trace.vision_mode[a:b],
                                      "filter/bearing_updates": trace.bearing_updates[a:b]})
        self._sent = b

    def _log_event(self, t: float, text: str) -> None:
        """A fault's start or end in the recording's text log (WARN), and in the trace's event list."""
        self._trace.events.append((t, text))
        if self.recorder is not None:
            self.recorder.log_event(t, text, level="WARN")

    def _log_transitions(self, guid: StateMachine, start: int) -> None:
        if self.recorder is None:
            return
        for tr in guid.transitions[start:]:
            self.recorder.log_event(tr.t, f"{tr.src} → {tr.dst}: {tr.reason}")


def run_trial(sc: Scenario, progress: ProgressFn | None = None, recorder=None, link=None) -> TrialResult:  # noqa: ANN001
    """Build and fly one trial (with an optional recorder and MAVLink link)."""
    return Trial(sc, recorder, link).run(progress)


__all__ = ["Trial", "TrialResult", "Trace", "run_trial", "component_rng", "Phase"]
