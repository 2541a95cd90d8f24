"""Synthetic data for the relative-navigation filter tests (truth side: reads and writes simulator truth).

A smooth trajectory in the pad frame (sinusoids, so position, velocity, acceleration and specific force agree exactly)
drives the project's real IMU and GPS models (`vehicle.sensors.Imu`, `Gps`). The AHRS and the pose solver are
stand-ins with known error statistics, so that the filter's consistency can be checked against exact truth:

- AHRS: R_w_b(AHRS) = exp(−[ε]×) R_w_b(true), ε a first-order Gauss–Markov vector in world NED (tilt σ/τ on x, y;
  heading σ/τ on z), reported σ equal to the steady-state σ; or (``mahony=True``) the project's `estimator.ahrs.Ahrs`
  on the simulated IMU and `vehicle.sensors.Compass`, whose error then is whatever it is.
- Vision: the true camera pose perturbed by δ = [δθ, δp] ~ N(0, C(h)) with the `PoseSolution` convention
  (R_true = exp([δθ]×) R_est, p_true = p_est + δp), C(h) growing with the camera height h as a pose solver's does
  (tilt and depth worst, lateral position coupled to tilt), delivered ``latency_s`` after capture, only while the pad
  centre is inside the camera's view cone. With ``tilt_prior_sigma`` set the fixes are those of a gravity-aided solve
  instead: the vision-only solution above is combined with the AHRS tilt as a prior of that σ, exactly as
  `vision.pose.gravity_aided`'s normal equations do to first order, so the fix's error then carries the AHRS error
  (``PoseSolution.tilt_info`` goes with it).
- Marker pixels: with ``bearing_markers`` set, every camera frame that brings no fix (a dropout) brings instead the
  true undistorted pixels of those pad points that project inside a 1024×768, 90° pinhole image, plus white noise of
  σ ``pixel_sigma`` (`estimator.relative_nav.MarkerPixels`), with the same latency.

Each component draws from its own seeded generator, spawned from one seed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import chi2

from landsim.core.camera import CameraModel, project
from landsim.core.frames import G0, R_BC_DOWN
from landsim.core.messages import AttitudeEstimate, GpsSample, ImuSample, MarkerPixels, NavEstimate, VisionFix
from landsim.core.rotations import quat_mul, quat_to_dcm, rot_z, skew, so3_exp, so3_log
from landsim.estimator.ahrs import Ahrs, AhrsConfig, ImuNoise
from landsim.estimator.relative_nav import MarkerView, RelativeNavFilter, RelNavConfig
from landsim.sensors.navigation import Compass, CompassConfig, Gps, GpsConfig, Imu, ImuConfig
from landsim.vehicle.state import VehicleState

#: The synthetic marker camera: 1024×768 px, 90° horizontal field of view, no distortion.
CAMERA = CameraModel.from_fov()


@dataclass(frozen=True)
class SynthConfig:
    """Scenario of one synthetic run (SI units; angles in rad).

    Trajectory in the pad frame: x = amp_x sin(ω_x t), y = amp_y sin(ω_y t + 1), height = h0 − vz_down·t.
    """

    duration_s: float = 20.0
    imu_rate_hz: float = 200.0
    cam_rate_hz: float = 10.0
    latency_s: float = 0.05
    pad_p_w: tuple[float, float, float] = (40.0, -25.0, 0.0)
    pad_yaw: float = math.radians(30.0)
    lever_b: tuple[float, float, float] = (0.10, 0.0, 0.05)
    amp_xy: tuple[float, float] = (4.0, 3.0)
    omega_xy: tuple[float, float] = (0.3, 0.2)
    h0: float = 15.0
    vz_down: float = 0.3
    tilt_sigma: float = math.radians(0.3)
    tilt_tau_s: float = 20.0
    yaw_sigma: float = math.radians(2.0)
    yaw_tau_s: float = 120.0
    vision_start_s: float = 3.0
    view_half_angle: float = math.radians(35.0)
    dropouts: tuple[tuple[float, float], ...] = ()
    outliers: tuple[tuple[float, tuple[float, float, float]], ...] = ()  # (capture time, position offset m)
    gps_drift0: tuple[float, float, float] | None = None  # force the initial GPS drift (m), else steady-state draw
    mahony: bool = False  # use the project's Mahony AHRS on the simulated IMU and compass instead of the GM model
    tilt_prior_sigma: float | None = None  # emulate a gravity-aided solver with an AHRS tilt prior of this σ (rad)
    send_tilt_info: bool = True  # with tilt_prior_sigma: hand the prior's information to the filter with each fix
    bearing_markers: tuple[tuple[float, float, float], ...] = ()  # pad points (m) seen as pixels in dropout frames
    pixel_sigma: float = 0.5  # pixel noise σ of those (px)
    imu: ImuConfig = field(default_factory=ImuConfig)
    gps: GpsConfig = field(default_factory=GpsConfig)


def vision_cov(h: float) -> np.ndarray:
    """(6, 6) covariance of [δθ, δp] of a down-looking pose solve at camera height h (m).

    Shapes follow a perspective solve of a 6 m pad at 512 px focal length and 0.5 px noise: tilt σ and lateral σ
    grow linearly with h, depth σ with h², and a tilt error shifts the lateral position by ≈ h/2 per rad.
    """
    s_tilt = 0.002 + 0.0005 * h
    s_yaw = 0.001 + 0.0001 * h
    s_lat = 0.005 + 0.001 * h
    s_z = 0.01 + 0.0005 * h * h
    A = np.zeros((6, 6))
    A[0:3, 0:3] = np.diag([s_tilt, s_tilt, s_yaw])
    A[3:6, 3:6] = np.diag([s_lat, s_lat, s_z])
    A[3:6, 0:3] = 0.5 * h * skew(np.array([0.0, 0.0, 1.0])) @ np.diag([s_tilt, s_tilt, s_yaw])
    return A @ A.T


@dataclass(frozen=True)
class Step:
    """One IMU step of a synthetic run: sensor outputs (what the filter sees) and truth (for scoring only).

    ``fixes`` are the vision fixes that arrive at this step (captured ``latency_s`` earlier), ``pixels`` the marker
    pixels of frames without a fix that arrive at this step.

    ``x_true`` is the true filter state (15,) in the layout of `estimator.relative_nav`.
    """

    t: float
    imu: ImuSample
    att: AttitudeEstimate
    gps: GpsSample | None
    fixes: tuple[VisionFix, ...]
    x_true: np.ndarray
    pixels: tuple[MarkerPixels, ...] = ()


def _quat_to_dcm(q: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotation matrices of (n, 4) unit quaternions."""
    w, x, y, z = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=1),
        ],
        axis=1,
    )


def _truth(cfg: SynthConfig, t: np.ndarray) -> tuple[np.ndarray, ...]:
    """Truth at times t (n,): p_l, v_l, a_l (n, 3) in the pad frame, q_wb (n, 4), omega_b (n, 3).

    Attitude: small roll/pitch oscillation, heading slowly swinging relative to the pad; the body rates follow from
    the ZYX Euler rates: ω_b = [φ̇ − ψ̇ sθ, θ̇ cφ + ψ̇ sφ cθ, −θ̇ sφ + ψ̇ cφ cθ].
    """
    (ax, ay), (wx, wy) = cfg.amp_xy, cfg.omega_xy
    z = np.zeros_like(t)
    p = np.stack([ax * np.sin(wx * t), ay * np.sin(wy * t + 1.0), -(cfg.h0 - cfg.vz_down * t)], axis=1)
    v = np.stack([ax * wx * np.cos(wx * t), ay * wy * np.cos(wy * t + 1.0), z + cfg.vz_down], axis=1)
    a = np.stack([-ax * wx * wx * np.sin(wx * t), -ay * wy * wy * np.sin(wy * t + 1.0), z], axis=1)
    r0, p0 = math.radians(3.0), math.radians(4.0)
    roll, droll = r0 * np.sin(0.4 * t), 0.4 * r0 * np.cos(0.4 * t)
    pitch, dpitch = p0 * np.sin(0.3 * t + 0.5), 0.3 * p0 * np.cos(0.3 * t + 0.5)
    yaw, dyaw = cfg.pad_yaw + 0.5 + 0.3 * np.sin(0.1 * t), 0.03 * np.cos(0.1 * t)
    cr, sr, cp, sp, cy, sy = (np.cos(roll / 2), np.sin(roll / 2), np.cos(pitch / 2), np.sin(pitch / 2),
                              np.cos(yaw / 2), np.sin(yaw / 2))
    q = np.stack([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                  cr * cp * sy - sr * sp * cy], axis=1)
    om = np.stack([droll - dyaw * np.sin(pitch),
                   dpitch * np.cos(roll) + dyaw * np.sin(roll) * np.cos(pitch),
                   -dpitch * np.sin(roll) + dyaw * np.cos(roll) * np.cos(pitch)], axis=1)
    return p, v, a, q, om


def generate(cfg: SynthConfig, seed: int) -> list[Step]:
    """All IMU steps of one run, from ``seed`` (sensor, AHRS and vision generators are spawned from it)."""
    ss = np.random.SeedSequence(seed)
    rng_imu, rng_gps, rng_ahrs, rng_vis = (np.random.default_rng(s) for s in ss.spawn(4))
    imu, gps = Imu(cfg.imu, rng_imu), Gps(cfg.gps, rng_gps)
    if cfg.gps_drift0 is not None:
        gps.drift = np.array(cfg.gps_drift0, dtype=float)
    dt = 1.0 / cfg.imu_rate_hz
    n = int(round(cfg.duration_s * cfg.imu_rate_hz))
    gps_every = int(round(cfg.imu_rate_hz / cfg.gps.rate_hz))
    cam_every = int(round(cfg.imu_rate_hz / cfg.cam_rate_hz))
    lat_steps = int(round(cfg.latency_s * cfg.imu_rate_hz))
    R_wl = rot_z(cfg.pad_yaw)
    R_lw = R_wl.T
    p_pad = np.array(cfg.pad_p_w)
    lever = np.array(cfg.lever_b)

    t = np.arange(1, n + 1) * dt
    p_l, v_l, a_l, q_wb, omega_b = _truth(cfg, t)
    R_wb = _quat_to_dcm(q_wb)
    f_b = np.einsum("nji,nj->ni", R_wb, a_l @ R_wl.T - np.array([0.0, 0.0, G0]))  # f = R_bw (a − g)

    # AHRS error ε (world NED): ε ← φ ε + σ √(1−φ²) w, started in steady state.
    sig = np.array([cfg.tilt_sigma, cfg.tilt_sigma, cfg.yaw_sigma])
    phi = np.exp(-dt / np.array([cfg.tilt_tau_s, cfg.tilt_tau_s, cfg.yaw_tau_s]))
    w = rng_ahrs.standard_normal((n + 1, 3)) * sig
    w[1:] *= np.sqrt(1.0 - phi**2)
    eps = np.empty((n, 3))
    e = w[0]
    for k in range(n):
        e = phi * e + w[k + 1]
        eps[k] = e
    # q_ahrs = q(exp(−[ε]×)) ⊗ q_true, so R_true = exp([ε]×) R_ahrs.
    ang = np.linalg.norm(eps, axis=1)
    axis = eps / np.maximum(ang, 1e-300)[:, None]
    q_err = np.concatenate([np.cos(ang / 2)[:, None], -np.sin(ang / 2)[:, None] * axis], axis=1)
    q_ahrs = quat_mul(q_err.T, q_wb.T).T
    theta_true = eps @ R_lw.T  # θ = R_lw ε (the correction in the pad frame)

    mahony = None
    if cfg.mahony:
        ccfg = CompassConfig()
        compass = Compass(ccfg, np.random.default_rng(ss.spawn(1)[0]))
        mahony = Ahrs(AhrsConfig(), believed_noise(cfg.imu), ccfg.noise, gravity=G0)
        yaws = np.arctan2(2 * (q_wb[:, 0] * q_wb[:, 3] + q_wb[:, 1] * q_wb[:, 2]),
                          1 - 2 * (q_wb[:, 2] ** 2 + q_wb[:, 3] ** 2))
        compass_every = int(round(cfg.imu_rate_hz / ccfg.rate_hz))
        correct_every = 4  # 50 Hz outer loop
        f_acc = None
        mahony.initialise(f_b[0] + imu.accel_bias, float(compass.sample(0.0, float(yaws[0])).yaw))

    rng_px = np.random.default_rng(ss.spawn(1)[0])  # spawned after the others: their streams stay as they were
    pending: dict[int, list[VisionFix]] = {}
    pending_px: dict[int, list[MarkerPixels]] = {}
    markers = np.array(cfg.bearing_markers, dtype=float).reshape(-1, 3)
    outliers = {int(round(tc * cfg.imu_rate_hz)): np.array(off) for tc, off in cfg.outliers}
    steps: list[Step] = []
    for i in range(n):
        k = i + 1
        b_true = imu.accel_bias.copy()  # the bias this sample carries (the walk advances after it)
        imu_s = imu.sample(float(t[i]), f_b[i], omega_b[i])
        if mahony is None:
            att = AttitudeEstimate(float(t[i]), q_ahrs[i], imu_s.omega_b, cfg.tilt_sigma, cfg.yaw_sigma)
            th_true = theta_true[i]
        else:
            if k % compass_every == 0:
                mahony.update_heading(compass.sample(float(t[i]), float(yaws[i])).yaw)
            mahony.update_imu(float(t[i]), imu_s.omega_b, dt)
            f_acc = np.asarray(imu_s.f_b) if f_acc is None else f_acc + np.asarray(imu_s.f_b)
            if k % correct_every == 0:  # as sim/loop.py: the correction from the mean specific force
                mahony.correct(f_acc / correct_every, correct_every * dt)
                f_acc = None
            att = mahony.estimate()
            th_true = R_lw @ so3_log(R_wb[i] @ quat_to_dcm(att.q_wb).T)  # R_true = exp([ε]×) R_ahrs
        gps_s = None
        if k % gps_every == 0:
            truth = VehicleState(float(t[i]), p_pad + R_wl @ p_l[i], R_wl @ v_l[i], q_wb[i], omega_b[i], f_b[i], False)
            gps_s = gps.sample(truth)
        dropout = any(a <= t[i] < b for a, b in cfg.dropouts)
        if k % cam_every == 0 and t[i] >= cfg.vision_start_s and dropout and len(markers):
            R_lb = R_lw @ R_wb[i]
            R_pad_cam, p_cam = R_lb @ R_BC_DOWN, p_l[i] + R_lb @ lever
            seen = markers[(markers - p_cam) @ R_pad_cam[:, 2] > 0.0]
            uv = project(R_pad_cam, p_cam, seen, CAMERA.K) + cfg.pixel_sigma * rng_px.standard_normal((len(seen), 2))
            uv = uv[(uv[:, 0] >= 0) & (uv[:, 0] < CAMERA.width) & (uv[:, 1] >= 0) & (uv[:, 1] < CAMERA.height)]
            pending_px.setdefault(k + lat_steps, []).append(MarkerPixels(float(t[i]), uv, cfg.pixel_sigma))
        if k % cam_every == 0 and t[i] >= cfg.vision_start_s and not dropout:
            R_lb = R_lw @ R_wb[i]
            R_pad_cam = R_lb @ R_BC_DOWN
            p_cam = p_l[i] + R_lb @ lever
            los = -p_cam / np.linalg.norm(p_cam)
            h = -p_cam[2]
            if h > 1.0 and math.acos(float(np.clip(R_pad_cam[:, 2] @ los, -1, 1))) < cfg.view_half_angle:
                C = vision_cov(h)
                d = np.linalg.cholesky(C) @ rng_vis.standard_normal(6)
                W = None
                if cfg.tilt_prior_sigma is not None:
                    # Gravity-aided solve, first order (vision.pose.gravity_aided): with the vision-only solution
                    # error dx_v = −d ~ N(0, C_v) and the prior error ε = −θ_xy (the AHRS's down vector),
                    # C = (C_v⁻¹ + Sᵀ W S)⁻¹ and dx = C (C_v⁻¹ dx_v + Sᵀ W ε); the fix error is δ = −dx.
                    W = np.eye(2) / cfg.tilt_prior_sigma**2
                    info = np.linalg.inv(C)
                    info[0:2, 0:2] += W
                    C_post = np.linalg.inv(info)
                    rhs = np.linalg.solve(C, -d)
                    rhs[0:2] += W @ (-th_true[0:2])
                    d, C = -(C_post @ rhs), C_post
                    W = W if cfg.send_tilt_info else None
                p_est = p_cam - d[3:] + outliers.get(k, np.zeros(3))
                fix = VisionFix(float(t[i]), so3_exp(-d[:3]) @ R_pad_cam, p_est, C, W)
                pending.setdefault(k + lat_steps, []).append(fix)
        x_true = np.concatenate([p_l[i], v_l[i], b_true, th_true, gps.drift])
        steps.append(Step(float(t[i]), imu_s, att, gps_s, tuple(pending.pop(k, [])), x_true,
                          tuple(pending_px.pop(k, []))))
    return steps


@dataclass(frozen=True)
class RunResult:
    """Filter output of one run, sampled at every ``every``-th IMU step.

    Attributes:
        t: times (s), (m,). err: x̂ − x_true (m, 15). sig: √diag P (m, 15). nees: (m,). est: the NavEstimates.
        accepted: per delivered vision fix, whether it was accepted, with its capture time: (t_capture, bool).
        bearings: the result of every delivered marker-pixel frame (`estimator.relative_nav.BearingResult`).
    """

    t: np.ndarray
    err: np.ndarray
    sig: np.ndarray
    nees: np.ndarray
    est: list[NavEstimate]
    accepted: list[tuple[float, bool]]
    bearings: list = field(default_factory=list)


def marker_view(syn: SynthConfig) -> MarkerView | None:
    """The filter's view of the synthetic markers (None without ``bearing_markers``)."""
    if not syn.bearing_markers:
        return None
    return MarkerView(np.array(syn.bearing_markers, dtype=float), CAMERA.K, CAMERA.width, CAMERA.height)


def run_filter(
    steps: list[Step],
    syn: SynthConfig,
    cfg: RelNavConfig | None = None,
    every: int = 20,
    deliver_on_time: bool = False,
) -> RunResult:
    """Run the filter over ``steps`` in the order a closed loop would: IMU predict, GPS, then arriving vision fixes.

    ``deliver_on_time`` hands each fix to the filter at its capture step instead of its arrival step (the reference
    of the latency cross-check). Marker pixels go to `RelativeNavFilter.update_bearings` at their arrival.
    """
    f = RelativeNavFilter(cfg or RelNavConfig(), np.array(syn.pad_p_w), syn.pad_yaw, R_BC_DOWN, np.array(syn.lever_b),
                          marker_view(syn))
    lat = int(round(syn.latency_s * syn.imu_rate_hz))
    ts, errs, sigs, nees, ests, acc, brs = [], [], [], [], [], [], []
    for i, s in enumerate(steps):
        f.predict_imu(s.imu, s.att)
        if s.gps is not None:
            f.update_gps(s.gps)
        if deliver_on_time:
            fixes = steps[i + lat].fixes if i + lat < len(steps) else ()
        else:
            fixes = s.fixes
        for fx in fixes:
            acc.append((fx.t_capture, f.update_vision(fx)))
        for px in s.pixels:
            brs.append(f.update_bearings(px))
        if (i + 1) % every == 0 and f.initialized:
            x, P = f.state
            e = x - s.x_true
            ts.append(s.t)
            errs.append(e)
            sigs.append(np.sqrt(np.diag(P)))
            nees.append(float(e @ np.linalg.solve(P, e)))  # NEES = eᵀ P⁻¹ e
            ests.append(f.estimate())
    return RunResult(np.array(ts), np.array(errs), np.array(sigs), np.array(nees), ests, acc, brs)


def nees_study(
    n_trials: int, syn: SynthConfig, cfg: RelNavConfig, first_seed: int = 1000
) -> tuple[float, float, float, float]:
    """Average full-state NEES over ``n_trials`` seeded runs, sampled at 10 Hz.

    Returns (fraction of samples whose trial-average NEES lies in the 95 % band, band low, band high, mean NEES).
    For a consistent filter N·NEES̄ ~ χ² with 15·N dof, so the band is χ²_{15N}(0.025, 0.975)/N.
    """
    nees = np.array([run_filter(generate(syn, first_seed + s), syn, cfg, every=20).nees for s in range(n_trials)])
    lo, hi = chi2.ppf([0.025, 0.975], RelativeNavFilter.N * n_trials) / n_trials
    avg = nees.mean(axis=0)
    return float(np.mean((avg >= lo) & (avg <= hi))), float(lo), float(hi), float(avg.mean())


def benchmark_filter_step(syn: SynthConfig | None = None, seed: int = 1) -> float:
    """Wall time per IMU step of the filter (µs), replays included, on one synthetic run (speed target, not a test)."""
    import time

    syn = syn or SynthConfig()
    steps = generate(syn, seed)
    t0 = time.perf_counter()
    run_filter(steps, syn, every=10**9)
    return (time.perf_counter() - t0) / len(steps) * 1e6


def figures() -> None:
    """Print the headline figures of the filter on the synthetic scenarios (seed 7), as in the tests."""
    from dataclasses import replace

    def rms_h(r: RunResult) -> float:
        return math.sqrt(np.mean(np.sum(r.err[r.t >= 5, :2] ** 2, 1)))

    def acc(r: RunResult) -> float:
        return float(np.mean([a for _, a in r.accepted]))

    syn = SynthConfig()
    r = run_filter(generate(syn, 7), syn, every=10)
    late = r.t >= 5
    rms_v, rms_yaw = math.sqrt(np.mean(r.err[late, 2] ** 2)), math.sqrt(np.mean(r.err[late, 11] ** 2))
    print(f"default scenario: RMS error horizontal {rms_h(r):.3f} m, vertical {rms_v:.3f} m, "
          f"relative yaw {math.degrees(rms_yaw):.3f}°")
    syn = replace(SynthConfig(), amp_xy=(8.0, 6.0), omega_xy=(0.6, 0.5))
    st = generate(syn, 7)
    a, b = run_filter(st, syn, every=10), run_filter(st, syn, RelNavConfig(compensate_latency=False), every=10)
    print(f"50 ms latency, fast trajectory: compensated {rms_h(a):.3f} m, naive {rms_h(b):.3f} m RMS horizontal; "
          f"fixes accepted {acc(a):.2f} vs {acc(b):.2f}")
    syn = replace(syn, mahony=True)
    st = generate(syn, 7)
    th = np.array([s.x_true[9:11] for s in st])
    r = run_filter(st, syn, every=10)
    r2 = run_filter(st, syn, RelNavConfig(ahrs_tilt_extra_sigma=0.0, ahrs_yaw_extra_sigma=0.0), every=10)
    print(f"Mahony AHRS, fast trajectory: AHRS tilt error up to {math.degrees(np.abs(th).max()):.1f}° (reports "
          f"{math.degrees(st[-1].att.tilt_sigma):.2f}°); defaults: RMS {rms_h(r):.3f} m, accepted {acc(r):.2f}, resets "
          f"{r.est[-1].resets}; trusting the AHRS σ: RMS {rms_h(r2):.3f} m, accepted {acc(r2):.2f}, resets "
          f"{r2.est[-1].resets}")


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description="NEES consistency study and speed of the relative-navigation filter")
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--mahony", action="store_true", help="use the project's AHRS and the default filter config")
    ap.add_argument("--figures", action="store_true", help="print the headline figures instead")
    a = ap.parse_args()
    if a.figures:
        figures()
        raise SystemExit(0)
    syn = SynthConfig(duration_s=a.duration, mahony=a.mahony)
    cfg = RelNavConfig() if a.mahony else RelNavConfig(
        tilt_tau_s=syn.tilt_tau_s, ahrs_tilt_extra_sigma=0.0, ahrs_yaw_extra_sigma=0.0
    )
    frac, lo, hi, mean = nees_study(a.trials, syn, cfg)
    print(f"{a.trials} trials x {a.duration:g} s: average NEES inside [{lo:.2f}, {hi:.2f}] for {100 * frac:.1f} % of "
          f"the time (mean {mean:.2f}, 15 dof)")
    print(f"filter: {benchmark_filter_step(syn):.0f} µs per IMU step")


def believed_noise(imu_cfg: ImuConfig) -> ImuNoise:
    """The AHRS's onboard belief of the IMU: here the true model's figures."""
    return ImuNoise(imu_cfg.accel_noise, imu_cfg.gyro_noise, imu_cfg.accel_bias)
