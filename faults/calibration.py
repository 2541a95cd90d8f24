"""[onboard]: what the vehicle believes, apart from what the world is (docs/faults.md, "Onboard beliefs").

The scenario's sensor sections ([imu], [gps], [compass], [camera]) and its [[pads]] are the truth: the sensors the
simulator models and where the pads really lie. The onboard side (the AHRS, the navigation filters, the vision stage,
guidance) is built from `Beliefs` instead: the nominal values a vehicle is configured with (the datasheet noise, the
camera's nominal calibration, the surveyed pad) plus, with ``calibration_errors = true``, per-trial calibration
errors drawn from the σ below with the trial's own generator (`landsim.sim.loop.component_rng` "calibration"):

- camera focal length (one relative error for fx and fy), principal point, mount rotation (a small rotation of the
  nominal mount about a random axis), lever arm;
- the pad survey: the target's believed centre and heading;
- the IMU scale factors: the true accelerometer and gyro read (1 + s) times the truth per axis, which the onboard side
  (assuming 1) does not know.

The noise the filters assume follows the sensor sections unless [onboard] sets it, so a changed [gps] retunes them.
[relnav] keeps its own noise fields: a value there that differs from `RelNavConfig`'s default overrides the sensor
section (a [relnav] value equal to the default is taken for unset).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from landsim.core.camera import CameraModel
from landsim.core.config import param
from landsim.core.rotations import so3_exp
from landsim.core.messages import CalibrationSigma
from landsim.pads.pad import PlacedPad


@dataclass(frozen=True)
class OnboardConfig:
    """[onboard]: the vehicle's beliefs: calibration errors and the sensor noise its filters assume."""

    calibration_errors: bool = param(False, doc="draw per-trial calibration errors with the σ below (false: the onboard side knows the truth's calibration)")
    focal_sigma: float = param(0.005, lo=0.0, hi=0.1, doc="1-σ relative error of the focal length (fx and fy together)")
    principal_point_sigma_px: float = param(2.0, lo=0.0, hi=50.0, unit="px", doc="1-σ error of the principal point per axis")
    mount_sigma_deg: float = param(0.5, lo=0.0, hi=10.0, unit="deg", doc="1-σ error of the camera mount rotation per axis")
    lever_arm_sigma_m: float = param(0.005, lo=0.0, hi=0.2, unit="m", doc="1-σ error of the camera lever arm per axis")
    pad_position_sigma_m: float = param(0.02, lo=0.0, hi=10.0, unit="m", doc="1-σ pad survey error per horizontal axis")
    pad_yaw_sigma_deg: float = param(0.5, lo=0.0, hi=10.0, unit="deg", doc="1-σ pad survey heading error")
    imu_scale_sigma: float = param(0.002, lo=0.0, hi=0.05, doc="1-σ scale-factor error per accelerometer and gyro axis")
    sigma_px: float | None = param(None, lo=0.0, hi=20.0, unit="px", doc="pixel σ the vision stage assumes; unset: [camera] sigma_px")
    gps_noise_h: float | None = param(None, lo=0.0, hi=20.0, unit="m", doc="GPS horizontal white noise the filters assume; unset: [gps] noise_h")
    gps_noise_v: float | None = param(None, lo=0.0, hi=20.0, unit="m", doc="GPS vertical white noise the filters assume; unset: [gps] noise_v")
    gps_vel_noise: float | None = param(None, lo=0.0, hi=5.0, unit="m/s", doc="GPS velocity noise the filters assume; unset: [gps] vel_noise")
    accel_noise: float | None = param(None, lo=0.0, hi=1.0, unit="m/s²/√Hz", doc="accelerometer noise density the filters assume; unset: [imu] accel_noise")
    gyro_noise: float | None = param(None, lo=0.0, hi=0.1, unit="rad/s/√Hz", doc="gyro noise density the AHRS assumes; unset: [imu] gyro_noise")
    compass_noise: float | None = param(None, lo=0.0, hi=0.5, unit="rad", doc="compass noise the AHRS assumes; unset: [compass] noise")


@dataclass(frozen=True, eq=False)
class Beliefs:
    """The onboard configuration of one trial.

    Attributes:
        camera: the camera model the vision stage and the filter use (None without a camera).
        sigma_px: pixel σ the vision stage assumes (px).
        pads: the surveyed pads (believed centre and heading), in the scenario's order.
        accel_noise, gyro_noise, accel_bias: IMU noise the AHRS and the filter assume (m/s²/√Hz, rad/s/√Hz, m/s²).
        compass_noise: compass noise the AHRS assumes (rad).
        gps_noise_h, gps_noise_v, gps_vel_noise: GPS noise the filters assume (m, m, m/s).
        errors: the calibration errors drawn (belief minus truth), for the summary; empty when off.
        calibration_sigma: the calibration's stated 1-σ uncertainty, which the filter budgets (`onboard_calibration_sigma`);
            None when the calibration is taken as exact (``calibration_errors = false``).
    """

    camera: CameraModel | None
    sigma_px: float
    pads: list[PlacedPad]
    accel_noise: float
    gyro_noise: float
    accel_bias: float
    compass_noise: float
    gps_noise_h: float
    gps_noise_v: float
    gps_vel_noise: float
    errors: dict
    calibration_sigma: CalibrationSigma | None = None


def _pick(v: float | None, default: float) -> float:
    return default if v is None else v


def draw_beliefs(sc, camera: CameraModel | None, pads: list[PlacedPad],  # noqa: ANN001 (a Scenario)
                 rng: np.random.Generator) -> tuple[Beliefs, tuple[np.ndarray, np.ndarray]]:
    """The onboard beliefs of a trial, and the true IMU scale-factor errors (accelerometer (3,), gyro (3,)).

    Args:
        sc: the scenario.
        camera: the true camera model (None without a camera).
        pads: the true pad placements.
        rng: the calibration's own generator. The same 18 normals are drawn whether the errors are on or off, so
            switching them changes no other draw.
    """
    o = sc.onboard
    z = rng.standard_normal(18)
    on = 1.0 if o.calibration_errors else 0.0
    d_focal = on * o.focal_sigma * z[0]
    d_pp = on * o.principal_point_sigma_px * z[1:3]
    d_mount = on * math.radians(o.mount_sigma_deg) * z[3:6]
    d_lever = on * o.lever_arm_sigma_m * z[6:9]
    d_pad = on * o.pad_position_sigma_m * z[9:11]
    d_yaw = on * math.radians(o.pad_yaw_sigma_deg) * z[11]
    s_imu = on * o.imu_scale_sigma * z[12:18]
    cam_b = None
    if camera is not None:
        cam_b = dataclasses.replace(camera, fx=camera.fx * (1.0 + d_focal), fy=camera.fy * (1.0 + d_focal),
                                    cx=camera.cx + d_pp[0], cy=camera.cy + d_pp[1],
                                    R_bc=camera.R_bc @ so3_exp(d_mount), lever_b=camera.lever_b + d_lever)
    target = sc.target_pad.name if sc.target_pad is not None else None
    surveyed = [dataclasses.replace(p, p_w=p.p_w + np.array([d_pad[0], d_pad[1], 0.0]), yaw=p.yaw + d_yaw)
                if p.name == target else p for p in pads]
    errors = {}
    if o.calibration_errors:
        errors = {"focal_rel": d_focal, "principal_point_px": d_pp.tolist(), "mount_rotation_deg": np.degrees(d_mount).tolist(),
                  "lever_arm_m": d_lever.tolist(), "pad_position_m": d_pad.tolist(), "pad_yaw_deg": math.degrees(d_yaw),
                  "accel_scale": s_imu[:3].tolist(), "gyro_scale": s_imu[3:].tolist()}
    b = Beliefs(
        camera=cam_b, sigma_px=_pick(o.sigma_px, sc.camera.sigma_px), pads=surveyed,
        accel_noise=_pick(o.accel_noise, sc.imu.accel_noise), gyro_noise=_pick(o.gyro_noise, sc.imu.gyro_noise),
        accel_bias=sc.imu.accel_bias, compass_noise=_pick(o.compass_noise, sc.compass.noise),
        gps_noise_h=_pick(o.gps_noise_h, sc.gps.noise_h), gps_noise_v=_pick(o.gps_noise_v, sc.gps.noise_v),
        gps_vel_noise=_pick(o.gps_vel_noise, sc.gps.vel_noise), errors=errors,
        calibration_sigma=onboard_calibration_sigma(o),
    )
    return b, (s_imu[:3].copy(), s_imu[3:].copy())


def onboard_calibration_sigma(o: OnboardConfig) -> CalibrationSigma | None:
    """The calibration uncertainty the onboard side states, from [onboard] alone (never from the errors drawn): its σ
    when ``calibration_errors`` is on, else None (the calibration is the truth's, nothing to budget)."""
    if not o.calibration_errors:
        return None
    return CalibrationSigma(mount_rad=math.radians(o.mount_sigma_deg), lever_m=o.lever_arm_sigma_m,
                            focal_rel=o.focal_sigma, principal_point_px=o.principal_point_sigma_px,
                            pad_position_m=o.pad_position_sigma_m, pad_yaw_rad=math.radians(o.pad_yaw_sigma_deg))


def relnav_noise(sc, b: Beliefs, defaults) -> dict[str, float]:  # noqa: ANN001 (a Scenario, a RelNavConfig)
    """The relative-navigation filter's sensor-noise fields from the beliefs and [gps] / [imu]: each [relnav] value
    left at its default (``defaults``, a default `RelNavConfig`) follows them, any other is the file's override.
    Returns the fields to replace."""
    d, r = defaults, sc.relnav
    want = {"gps_noise_h": max(b.gps_noise_h, 1e-3), "gps_noise_v": max(b.gps_noise_v, 1e-3),
            "gps_drift_h": max(sc.gps.drift_h, 1e-3), "gps_drift_v": max(sc.gps.drift_v, 1e-3),
            "gps_drift_tau_s": sc.gps.drift_tau, "accel_noise": max(b.accel_noise, 1e-6),
            "accel_bias_sigma0": max(b.accel_bias, 1e-6), "accel_bias_walk": max(sc.imu.accel_bias_walk, 1e-9)}
    return {k: v for k, v in want.items() if getattr(r, k) == getattr(d, k)}
