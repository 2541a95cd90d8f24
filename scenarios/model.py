"""The scenario: every setting of a trial, as typed frozen dataclasses (one per TOML section).

Units are in the key names where the file is written by people (`position_m`, `yaw_deg`); the loader converts to SI
radians where a component wants them. See docs/scenarios.md for the reference, generated from these classes.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from landsim.controller.config import ControlConfig
from landsim.core.config import param
from landsim.estimator.ahrs import AhrsConfig
from landsim.estimator.relative_nav import RelNavConfig
from landsim.faults.calibration import OnboardConfig
from landsim.faults.config import FaultsConfig
from landsim.guidance.config import GuidanceConfig
from landsim.sensors.navigation import CompassConfig, GpsConfig, ImuConfig
from landsim.vehicle.jsbsim_vehicle import WindConfig


@dataclass(frozen=True)
class ScenarioMeta:
    """[scenario]: what is flown, for how long, with which seed."""

    name: str = param(lo=1, hi=64, name=True, doc="scenario name; also names the default output directory")
    description: str = param("", lo=0, hi=300, doc="one line shown by `landsim scenarios`")
    duration_s: float = param(120.0, lo=0.1, hi=3600.0, unit="s", doc="simulated time limit; a landing not finished by then is a timeout")
    seed: int = param(0, lo=0, hi=2**63 - 1, doc="master seed; every component's generator derives from it")
    airframe: str = param("quad_x", lo=1, hi=64, name=True, doc="airframe in airframes/aircraft/ (`quad_x`, `hexa_x`)")
    vehicle: Literal["jsbsim", "kinematic"] = param("jsbsim", doc="JSBSim flight dynamics, or a prescribed trajectory")
    home_lat_deg: float = param(47.3977, lo=-85.0, hi=85.0, unit="deg", doc="geodetic latitude of the NED origin")
    home_lon_deg: float = param(8.5456, lo=-180.0, hi=180.0, unit="deg", doc="geodetic longitude of the NED origin")


@dataclass(frozen=True)
class StartConfig:
    """[start]: initial state (world NED, origin at home on the ground). A start in the air is in trim: tilted against
    the body drag of the relative wind at the collective that holds height, as if it had been flying so before."""

    position_m: tuple[float, float, float] = param((0.0, 0.0, 0.0), lo=-5000.0, hi=5000.0, unit="m", doc="NED position; z = −height")
    velocity_mps: tuple[float, float, float] = param((0.0, 0.0, 0.0), lo=-30.0, hi=30.0, unit="m/s", doc="NED velocity")
    yaw_deg: float = param(0.0, lo=-360.0, hi=360.0, unit="deg", doc="heading")


@dataclass(frozen=True)
class PadConfig:
    """[[pads]]: one landing pad placed in the world."""

    name: str = param(lo=1, hi=64, name=True, doc="unique pad name")
    file: str = param("led_default", lo=1, hi=1024, doc="built-in pad (`led_default`, `led_decoy`, `aruco_default`) or a pad TOML path relative to the scenario")
    position_m: tuple[float, float] = param((0.0, 0.0), lo=-5000.0, hi=5000.0, unit="m", doc="surveyed centre, north and east")
    yaw_deg: float = param(0.0, lo=-360.0, hi=360.0, unit="deg", doc="pad heading (its x axis from north)")
    target: bool = param(False, doc="the pad to land on; exactly one pad is the target")


@dataclass(frozen=True)
class RatesConfig:
    """[rates]: the fixed-step scheduler. The IMU rate divides the physics rate; every other rate divides the IMU rate."""

    physics_hz: float = param(400.0, lo=50.0, hi=2000.0, unit="Hz", doc="JSBSim integration rate")
    outer_hz: float = param(50.0, lo=5.0, hi=500.0, unit="Hz", doc="position and velocity loops and navigation")
    guidance_hz: float = param(10.0, lo=1.0, hi=200.0, unit="Hz", doc="guidance state machine")
    log_hz: float = param(25.0, lo=1.0, hi=500.0, unit="Hz", doc="truth and estimate traces (scoring, plots, recording)")


@dataclass(frozen=True)
class StreetLightConfig:
    """[[camera.street_lights]]: a light that is not a pad marker (raster camera only)."""

    position_m: tuple[float, float, float] = param(lo=-5000.0, hi=5000.0, unit="m", doc="NED position (z = −height of the lamp)")
    diameter_m: float = param(0.3, lo=0.01, hi=5.0, unit="m", doc="physical size of the light")
    intensity: float = param(3.0, lo=0.0, hi=1000.0, doc="radiant intensity relative to a pad LED")


@dataclass(frozen=True)
class CameraConfig:
    """[camera]: the synthetic camera and the onboard vision stage (LED paper §6 defaults)."""

    enabled: bool = param(False, doc="fly with the camera and the vision stage (needed by vision-landing)")
    mode: Literal["geometric", "raster", "daylight"] = param(
        "geometric", doc="marker centres plus noise, rendered night frames plus blob detection (LED pads), or rendered "
                         "daylight frames plus ArUco detection (fiducial pads; docs/daylight_camera.md)")
    width: int = param(1024, lo=16, hi=8192, unit="px", doc="image width")
    height: int = param(768, lo=16, hi=8192, unit="px", doc="image height")
    hfov_deg: float = param(90.0, lo=10.0, hi=170.0, unit="deg", doc="horizontal field of view")
    rate_hz: float = param(10.0, lo=1.0, hi=200.0, unit="Hz", doc="frame rate; divides the IMU rate")
    exposure_s: float = param(0.01, lo=1e-5, hi=0.1, unit="s", doc="exposure time")
    distortion: tuple[float, float, float, float, float] = param((0.0, 0.0, 0.0, 0.0, 0.0), lo=-1.0, hi=1.0, doc="k1, k2, p1, p2, k3")
    lever_arm_m: tuple[float, float, float] = param((0.0, 0.0, 0.05), lo=-2.0, hi=2.0, unit="m", doc="camera centre in the body frame")
    sigma_px: float = param(0.5, lo=0.0, hi=20.0, unit="px", doc="geometric: blob-centre noise σ, assumed by detection and pose; raster: σ of the detection tolerances (the pose takes each blob's own centroid σ)")
    dropout: float = param(0.0, lo=0.0, hi=0.9, doc="geometric: probability a visible marker is missed")
    spurious_rate: float = param(0.0, lo=0.0, hi=30.0, doc="geometric: mean spurious points per frame")
    motion_blur: bool = param(False, doc="raster: smear spots with the motion during the exposure")
    latency_s: float = param(0.05, lo=0.0, hi=0.25, unit="s", doc="capture-to-estimator latency of a vision fix")
    solver: Literal["refine_lm", "gravity_aided"] = param("gravity_aided", doc="pose solver of the vision stage")
    marker_bearings: bool = param(True, doc="frames without a pose hand their marker pixels to the filter, which fuses the markers it can associate (near the pad, in vision mode)")
    street_lights: list[StreetLightConfig] = param([], doc="extra lights (raster)")
    illuminance_lux: float = param(10000.0, lo=1e-4, hi=2e5, unit="lx", doc="daylight: scene illuminance (10⁴ overcast day, 10⁵ sun, 0.1 full moon)")


@dataclass(frozen=True)
class WaypointConfig:
    """[[kinematic.waypoints]]: a timed pose of the prescribed trajectory."""

    t_s: float = param(lo=0.0, hi=3600.0, unit="s", doc="time")
    position_m: tuple[float, float, float] = param(lo=-5000.0, hi=5000.0, unit="m", doc="NED position")
    rpy_deg: tuple[float, float, float] = param((0.0, 0.0, 0.0), lo=-360.0, hi=360.0, unit="deg", doc="roll, pitch, yaw held from here")


@dataclass(frozen=True)
class KinematicConfig:
    """[kinematic]: the prescribed trajectory of `vehicle = "kinematic"`."""

    waypoints: list[WaypointConfig] = param([], doc="timed waypoints, times increasing")


@dataclass(frozen=True)
class MavlinkConfig:
    """[mavlink]: how `landsim run --mavlink URL` talks to a peer (docs/mavlink.md); the command line overrides it."""

    landing_target: Literal["position", "angle"] = param(
        "position", doc="LANDING_TARGET in PX4's position form (position_valid = 1, MAV_FRAME_LOCAL_NED, x y z) or "
                        "ArduPilot's angle form (MAV_FRAME_BODY_FRD, angle_x, angle_y, distance)")
    lockstep: bool = param(False, doc="wait for the peer's reply at every guidance tick, on simulated time: a "
                                      "deterministic offboard trial (the handshake: docs/mavlink.md)")


@dataclass(frozen=True)
class Scenario:
    """A whole trial. `source` is the file it came from (for messages)."""

    scenario: ScenarioMeta
    start: StartConfig = field(default_factory=StartConfig)
    pads: list[PadConfig] = field(default_factory=list)
    rates: RatesConfig = field(default_factory=RatesConfig)
    imu: ImuConfig = field(default_factory=ImuConfig)
    gps: GpsConfig = field(default_factory=GpsConfig)
    compass: CompassConfig = field(default_factory=CompassConfig)
    ahrs: AhrsConfig = field(default_factory=AhrsConfig)
    wind: WindConfig = field(default_factory=WindConfig)
    guidance: GuidanceConfig = field(default_factory=GuidanceConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    kinematic: KinematicConfig = field(default_factory=KinematicConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    relnav: RelNavConfig = field(default_factory=RelNavConfig)
    onboard: OnboardConfig = field(default_factory=OnboardConfig)
    faults: FaultsConfig = field(default_factory=FaultsConfig)
    mavlink: MavlinkConfig = field(default_factory=MavlinkConfig)
    source: str = "<memory>"

    @property
    def target_pad(self) -> PadConfig | None:
        """The pad to land on, if any."""
        return next((p for p in self.pads if p.target), None)
