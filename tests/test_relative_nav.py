"""Tests of the IMU–vision relative-navigation filter on synthetic data (tests/relnav_synthetic.py).

Default scenario: 20 s over a pad yawed 30°, height 15 → 9 m, lateral sinusoids, IMU 200 Hz and GPS 5 Hz from the
project's sensor models, AHRS with 0.3° tilt / 2° heading Gauss–Markov errors, vision 10 Hz from t = 3 s with a
height-dependent covariance and 50 ms latency. Tolerances are derived from that noise model in each test.
"""
from __future__ import annotations

import copy
import math
from dataclasses import replace

import numpy as np
import pytest
from relnav_synthetic import RunResult, Step, SynthConfig, generate, marker_view, nees_study, run_filter, vision_cov
from scipy.stats import chi2

from landsim.core.camera import CameraModel
from landsim.core.config import build
from landsim.core.errors import ConfigError
from landsim.core.frames import G0, R_BC_DOWN, normal_gravity
from landsim.core.messages import AttitudeEstimate, CalibrationSigma, GpsSample, ImuSample, MarkerPixels, VisionFix
from landsim.core.rotations import rot_z, so3_exp
from landsim.estimator.relative_nav import MarkerView, RelativeNavFilter, RelNavConfig, marker_pixel_model
from landsim.pads.pad import load_default_pad

SYN = SynthConfig()
SEED = 7
#: The filter's model matched to the synthetic AHRS (which reports its true σ and has τ = 20 s): for the consistency
#: check. The defaults instead add the errors the project's Mahony AHRS does not report (see test_project_ahrs).
#: The bearing height is the default pad's 6 m: the synthetic one-marker "pad" always fits the frame, so the height
#: derived from its size would be 0 (no bearings).
MATCHED = RelNavConfig(
    tilt_tau_s=SYN.tilt_tau_s, ahrs_tilt_extra_sigma=0.0, ahrs_yaw_extra_sigma=0.0, bearing_below_m=6.0
)


@pytest.fixture(scope="module")
def base() -> tuple[list[Step], RunResult]:
    steps = generate(SYN, SEED)
    return steps, run_filter(steps, SYN, every=10)


def _raw_fix_errors(steps: list[Step], t_min: float) -> np.ndarray:
    """Body-position error (m, (k, 3)) of each raw vision fix captured at or after t_min."""
    by_step = {round(s.t * SYN.imu_rate_hz): s for s in steps}
    out = []
    for s in steps:
        for fx in s.fixes:
            if fx.t_capture >= t_min:
                p_body = fx.p_pad_cam - fx.R_pad_cam @ R_BC_DOWN.T @ np.array(SYN.lever_b)
                out.append(p_body - by_step[round(fx.t_capture * SYN.imu_rate_hz)].x_true[:3])
    return np.array(out)


def test_converges_after_explicit_handover(base: tuple[list[Step], RunResult]) -> None:
    steps, r = base
    modes = {round(e.t, 3): e for e in r.est}
    # GPS navigation until the first fix (captured at 3.0 s) arrives at 3.05 s: that is the hand-over.
    assert all(e.mode == "gps" and e.handover_t is None for e in r.est if e.t < 3.049)
    assert all(e.mode == "vision" for e in r.est if e.t > 3.051)
    assert modes[3.1].handover_t == pytest.approx(3.05)

    late = r.t >= 5.0
    # Filtered horizontal RMS must beat the raw fixes by ≥ 2×: the filter averages ~10 fixes within the memory the
    # IMU allows (√10 ≈ 3.2), so 2× leaves margin while failing any filter that merely follows the fixes.
    raw = _raw_fix_errors(steps, 5.0)
    rms_raw = math.sqrt(np.mean(np.sum(raw[:, :2] ** 2, axis=1)))
    rms_filt = math.sqrt(np.mean(np.sum(r.err[late, :2] ** 2, axis=1)))
    assert rms_filt < 0.5 * rms_raw, (rms_filt, rms_raw)
    # Relative yaw: no worse than a single fix's yaw σ at the highest height of this phase (0.001 + 1e-4·14 rad),
    # and far below the AHRS's 2° heading error that it corrects.
    yaw_rms = math.sqrt(np.mean(r.err[late, 11] ** 2))
    assert yaw_rms < 0.001 + 1e-4 * 14.0, math.degrees(yaw_rms)
    # Every state component: standardised errors beyond 3σ in < 1 % of the samples (Gaussian: 0.27 %).
    z = np.abs(r.err[late]) / r.sig[late]
    assert np.mean(z > 3.0) < 0.01
    # World-position helper: p_w − p_w,true = R_w_l (p_l − p_l,true).
    R_wl = rot_z(SYN.pad_yaw)
    for e, err, t in zip(r.est, r.err, r.t):
        if t >= 5.0:
            s = steps[round(t * SYN.imu_rate_hz) - 1]
            p_w_true = np.array(SYN.pad_p_w) + R_wl @ s.x_true[:3]
            np.testing.assert_allclose(e.p_w - p_w_true, R_wl @ err[:3], atol=1e-9)


def test_yaw_only_vision_update_still_converges(base: tuple[list[Step], RunResult]) -> None:
    # With vision_tilt_update=False (for a pose solver that used the AHRS tilt as a prior) the fix's roll/pitch are
    # not fused; position and relative yaw must still converge as in test_converges_after_explicit_handover.
    steps, _ = base
    r = run_filter(steps, SYN, RelNavConfig(vision_tilt_update=False), every=10)
    late = r.t >= 5.0
    raw = _raw_fix_errors(steps, 5.0)
    rms_raw = math.sqrt(np.mean(np.sum(raw[:, :2] ** 2, axis=1)))
    assert math.sqrt(np.mean(np.sum(r.err[late, :2] ** 2, axis=1))) < 0.5 * rms_raw
    assert math.sqrt(np.mean(r.err[late, 11] ** 2)) < 0.001 + 1e-4 * 14.0
    assert all(a for _, a in r.accepted[5:])


@pytest.mark.parametrize("gps_pos_after_handover", [True, False])
def test_gps_drift_is_not_handed_into_the_vision_solution(gps_pos_after_handover: bool) -> None:
    # Force a 2σ GPS drift (1.2, −1.0, 0.8) m: before the pad is seen the filter cannot know it, so the horizontal
    # error is ≈ |d_h| = 1.56 m (minus ≤ 0.3 m of drift change in 3 s: 5 % decay plus a 0.19 m-σ GM increment);
    # after the hand-over the drift is a state observed by vision, so the error drops to the vision level (σ ≈ 2 cm):
    # 0.1 m is 5σ, and ten times smaller than the bias it would show if the GPS pulled the solution.
    # Either way of using GPS after the hand-over (position through the drift state, or velocity only) must hold.
    syn = replace(SYN, gps_drift0=(1.2, -1.0, 0.8))
    cfg = RelNavConfig(gps_position_in_vision_mode=gps_pos_after_handover)
    r = run_filter(generate(syn, SEED), syn, cfg, every=10)
    eh = np.linalg.norm(r.err[:, :2], axis=1)
    assert eh[r.t < 3.0].min() > 1.0
    assert eh[r.t >= 5.0].max() < 0.1
    if gps_pos_after_handover:  # the drift state is observed: vision − GPS
        est_drift = np.array([e.gps_drift_w[:2] for e in r.est])[r.t >= 10.0]
        assert np.linalg.norm(est_drift.mean(axis=0) - np.array([1.2, -1.0])) < 0.4


def test_vision_dropout_falls_back_and_reacquires() -> None:
    syn = replace(SYN, dropouts=((8.0, 12.0),))
    r = run_filter(generate(syn, SEED), syn, every=10)
    at = {round(e.t, 3): (e, err) for e, err in zip(r.est, r.err)}
    # Last fix captured at 7.9 s: after vision_timeout_s = 2 s the mode falls back to GPS.
    assert at[9.85][0].mode == "vision" and at[9.95][0].mode == "gps"
    assert all(at[round(t, 3)][0].mode == "gps" for t in np.arange(10.0, 12.0, 0.05))
    # Coasting on the IMU and GPS: the uncertainty grows and the error stays inside 4σ per axis.
    assert at[11.95][0].sigma_pos_m > 1.5 * at[7.95][0].sigma_pos_m
    for t in np.arange(8.0, 12.0, 0.05):
        e, err = at[round(t, 3)]
        assert np.all(np.abs(err[:3]) < 4.0 * np.sqrt(np.diag(e.P_pos))), t
    # The first fix after the gap (captured 12.0 s, arrives 12.05 s) is a new hand-over; within 1 s the
    # uncertainty is back to its pre-dropout level (+20 %).
    assert at[12.05][0].mode == "vision" and at[12.05][0].handover_t == pytest.approx(12.05)
    assert at[13.05][0].sigma_pos_m < 1.2 * at[7.95][0].sigma_pos_m


def test_rejects_a_5m_outlier(base: tuple[list[Step], RunResult]) -> None:
    _, r0 = base
    syn = replace(SYN, outliers=((10.0, (5.0, 0.0, 0.0)),))  # same seed: only the 10.0 s fix differs
    r = run_filter(generate(syn, SEED), syn, every=10)
    acc = dict((round(t, 3), a) for t, a in r.accepted)
    assert acc[10.0] is False and acc[9.9] and acc[10.1]
    e = next(e for e in r.est if e.t > 10.049)
    assert not e.accepted_last and e.nis_last > chi2.ppf(0.999, 6)
    # Dropping one of the ~10 fixes the filter effectively averages moves the estimate by ~σ_fix/√10 ≈ 2 cm;
    # fusing a 5 m outlier would move it by K·5 m ≫ 0.5 m. Bound: 5 cm.
    dp = np.array([a.p_l - b.p_l for a, b in zip(r.est, r0.est)])
    assert np.abs(dp).max() < 0.05


def test_latency_compensation_beats_none_and_equals_on_time_fusion() -> None:
    # Faster trajectory: up to 4.8 m/s horizontally, so 50 ms of latency is up to 0.24 m of lag.
    syn = replace(SYN, amp_xy=(8.0, 6.0), omega_xy=(0.6, 0.5))
    steps = generate(syn, SEED)
    comp = run_filter(steps, syn, every=10)
    naive = run_filter(steps, syn, RelNavConfig(compensate_latency=False), every=10)
    on_time = run_filter(steps, syn, every=10, deliver_on_time=True)
    late = comp.t >= 5.0

    def rms(rr: RunResult) -> float:
        return math.sqrt(np.mean(np.sum(rr.err[late, :2] ** 2, axis=1)))

    assert rms(comp) < 0.5 * rms(naive), (rms(comp), rms(naive))
    # With a 0.999 gate the filter rejects ~0.2 of ~170 fixes (≤ 5 is certain). Its mean NIS stays at or below the
    # χ²₆ mean of 6 (+3σ of a mean over ~170 fixes: 3·√(12/170) ≈ 0.8); fusing late fixes as current biases the
    # innovations by the lag, which shows as a mean NIS above that.
    acc_c = [a for _, a in comp.accepted]
    assert len(acc_c) - sum(acc_c) <= 5

    def mean_nis(rr: RunResult) -> float:
        return float(np.nanmean([e.nis_last for e in rr.est if e.t >= 5.0]))

    assert mean_nis(comp) < 6.8 < mean_nis(naive), (mean_nis(comp), mean_nis(naive))
    # Cross-check of the rewind / re-propagation: delayed fusion gives exactly the state of a filter that had each
    # fix at its capture time (same events, same order).
    f_err, o_err = comp.err[-1], on_time.err[-1]
    np.testing.assert_allclose(f_err, o_err, atol=1e-9)
    assert abs(comp.nees[-1] - on_time.nees[-1]) < 1e-6


def test_nees_consistency_over_seeded_trials() -> None:
    # Average NEES of the full 15-state over N trials, each sample at 10 Hz: for a consistent filter N·NEES̄ is
    # χ² with 15·N dof, so the 95 % band of NEES̄ is χ²_{15N}(0.025, 0.975)/N. It must hold ≥ 90 % of the time
    # (the criterion, with 20 trials × 20 s instead of 50 to stay fast; measured 95.5 % with 50).
    frac, lo, hi, mean = nees_study(20, SYN, MATCHED)
    assert frac >= 0.90, (frac, lo, hi, mean)


def test_gravity_aided_fixes_are_consistent_when_the_prior_is_modelled() -> None:
    # Fixes of a gravity-aided solve whose tilt prior is the AHRS's (σ = the AHRS's 0.3°, so the prior weighs ~75 %
    # of the fix tilt at 15 m and moves the fix ≈ 0.75 · h/2 · θ ≈ 3 cm laterally, 1.5× the fix's own σ): the error
    # is correlated in time with the filter's own AHRS-tilt state. Modelled through θ (H gets G = −J B, R only the
    # pixels' part), the full-state NEES is consistent by the criterion of test_nees_consistency_over_seeded_trials
    # (measured 97 %). Treated as white noise (no tilt_info), it is not: measured 16 % in band, mean NEES 25 for 15.
    cfg = replace(MATCHED, vision_tilt_update=False)  # as the closed loop runs the gravity-aided solver
    syn = replace(SYN, tilt_prior_sigma=SYN.tilt_sigma)
    frac, lo, hi, mean = nees_study(20, syn, cfg)
    assert frac >= 0.90, (frac, lo, hi, mean)
    frac_w, _, _, mean_w = nees_study(20, replace(syn, send_tilt_info=False), cfg)
    assert frac_w < 0.5 and mean_w > hi, (frac_w, mean_w)


def test_gravity_aided_measurement_model_matches_the_solver() -> None:
    # The real solver, noise-free pixels, an AHRS off by θ (pad frame): the fix then differs from the truth only by
    # the prior's share, which the filter's model predicts as G θ_xy (z = [p_body; θ] + G θ_xy, _vision_model). The
    # remainder is second order in θ (|θ|² h ≈ (0.02 rad)² · 25 m = 1 cm at most): bound 3 % of G θ_xy + |θ|² h.
    from landsim.core.camera import project
    from landsim.core.rotations import euler_to_dcm, so3_exp, so3_log
    from landsim.vision.pose import TiltPrior
    from landsim.vision.refine import gravity_aided

    a = 1.5
    pts = np.array([[a * x, a * y, 0.0] for x, y in ((0, 0), (2, -2), (2, 2), (-2, 2), (-2, -2), (-1, 1), (-1, -1))])
    K = np.array([[512.0, 0.0, 511.5], [0.0, 512.0, 383.5], [0.0, 0.0, 1.0]])
    yaw_pad, lever = 0.3, np.array([0.1, 0.0, 0.05])
    f = RelativeNavFilter(RelNavConfig(), np.zeros(3), yaw_pad, R_BC_DOWN, lever)
    R_lb = euler_to_dcm(0.05, -0.07, 0.4)
    th = np.array([0.006, -0.009, 0.02])
    R_lb_ahrs = so3_exp(-th) @ R_lb  # R_true = exp([θ]×) R_AHRS
    for h in (25.0, 12.0, 5.0):
        p_body = np.array([1.0, -0.5, -h])
        R_pc, p_cam = R_lb @ R_BC_DOWN, p_body + R_lb @ lever
        prior = TiltPrior.from_ahrs(rot_z(yaw_pad) @ R_lb_ahrs, math.radians(3.0))
        sol = gravity_aided(project(R_pc, p_cam, pts, K), pts, K, 0.5, tilt=prior)
        z_p, G, R_m, R, _ = f._vision_model(VisionFix(0.0, sol.R_pad_cam, sol.p_pad_cam, sol.cov, sol.tilt_info))
        z_th = so3_log(sol.R_pad_cam @ R_BC_DOWN.T @ R_lb_ahrs.T)  # the fix's correction of the AHRS attitude
        dev = np.r_[z_p - p_body, z_th - th]
        pred = G @ th[:2]
        assert np.all(np.abs(dev - pred) <= 0.03 * np.abs(pred) + float(th @ th) * h), (h, dev, pred)
        # The conditional noise is the marginal minus the prior's share: never larger, per component.
        assert np.all(np.diag(R) <= np.diag(R_m) * (1 + 1e-9))
        assert np.all(np.linalg.eigvalsh(R) > -1e-12 * np.abs(R).max())


def _fix(t: float, p_cam: np.ndarray, h: float) -> VisionFix:
    return VisionFix(t, R_BC_DOWN.copy(), p_cam, vision_cov(h))


def test_starts_from_vision_and_refuses_stale_fixes(base: tuple[list[Step], RunResult]) -> None:
    steps, _ = base
    f = RelativeNavFilter(RelNavConfig(), np.zeros(3), 0.0, R_BC_DOWN, np.zeros(3))
    s0 = steps[0]
    f.predict_imu(s0.imu, s0.att)
    assert not f.initialized
    assert f.update_vision(_fix(s0.t, np.array([1.0, 2.0, -10.0]), 10.0))
    e = f.estimate()
    assert e.mode == "vision" and e.handover_t == pytest.approx(s0.t)
    np.testing.assert_allclose(e.p_l, [1.0, 2.0, -10.0])
    for s in steps[1:200]:  # 1 s of IMU
        f.predict_imu(s.imu, s.att)
    x_before, _ = f.state
    stale = _fix(steps[199].t - 2.0 * f.cfg.history_s, np.array([1.0, 2.0, -10.0]), 10.0)
    assert f.update_vision(stale) is False
    assert f.estimate().accepted_last is False
    np.testing.assert_array_equal(f.state[0], x_before)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"accel_noise": -1.0}, "accel_noise"),
        ({"history_s": 0.0}, "history_s"),
        ({"nis_gate_prob": 1.5}, "nis_gate_prob"),
        ({"vision_latency_s": 0.4}, "vision_latency_s"),
        ({"vision_latency_s": 0.2, "history_s": 0.3}, "vision_latency_s"),  # a cross-field rule
        ({"reset_after_rejects": -1}, "reset_after_rejects"),
        ({"bearing_below_m": -1.0}, "bearing_below_m"),
        ({"bearing_gate_prob": 0.2}, "bearing_gate_prob"),
    ],
)
def test_bad_config_is_refused_with_the_field_named(kwargs: dict, field: str) -> None:
    with pytest.raises(ConfigError, match=f"<test>: field 'relnav.{field}'"):
        build(RelNavConfig, kwargs, "<test>", "relnav")


def test_project_ahrs_with_unreported_errors_budgeted() -> None:
    # The project's Mahony AHRS on the simulated IMU and compass, on the fast trajectory (up to 2.9 m/s²), without
    # its manoeuvre compensation: it leans toward the acceleration (≈ a/g, up to ~14°), and reports that lean, and
    # keeps the compass offset (σ 2°) while reporting a 0.4° heading σ.
    syn = replace(SYN, mahony=True, amp_xy=(8.0, 6.0), omega_xy=(0.6, 0.5))
    steps = generate(syn, SEED)
    th = np.array([s.x_true[9:11] for s in steps])
    assert np.abs(th).max() > math.radians(5.0)  # the AHRS really is that wrong here
    good = run_filter(steps, syn, every=10)  # defaults: 0.5° tilt, 2.5° heading unreported error
    acc = [a for _, a in good.accepted]
    assert len(acc) - sum(acc) <= 3 and good.est[-1].resets == 0
    late = good.t >= 5.0
    raw = _raw_fix_errors(steps, 5.0)
    rms_raw = math.sqrt(np.mean(np.sum(raw[:, :2] ** 2, axis=1)))
    rms_good = math.sqrt(np.mean(np.sum(good.err[late, :2] ** 2, axis=1)))
    assert rms_good < 0.5 * rms_raw, (rms_good, rms_raw)  # as in the convergence test
    # Trusting the reported σ alone (nothing unreported: the compass offset then looks certain) gets the fixes
    # gated out: only the reset after a rejection streak gets the filter back.
    trusting = run_filter(steps, syn, RelNavConfig(ahrs_tilt_extra_sigma=0.0, ahrs_yaw_extra_sigma=0.0), every=10)
    assert trusting.est[-1].resets >= 1


def test_persistent_disagreement_triggers_one_reset() -> None:
    # From 10 s on every fix is shifted 3 m north (as a pad whose survey is 3 m off would be): the first
    # reset_after_rejects − 1 = 9 fixes are gated out, the 10th (captured 10.9 s, arriving 10.95 s) resets the
    # position to the fixes, which are then accepted again: the estimate follows the fixes, 3 m north of the truth.
    offsets = tuple((10.0 + 0.1 * i, (3.0, 0.0, 0.0)) for i in range(100))
    syn = replace(SYN, outliers=offsets)
    r = run_filter(generate(syn, SEED), syn, every=10)
    acc = dict((round(t, 3), a) for t, a in r.accepted)
    assert not any(acc[round(10.0 + 0.1 * i, 3)] for i in range(9))
    assert acc[10.9] and all(acc[round(11.0 + 0.1 * i, 3)] for i in range(50))
    e = r.est[-1]
    assert e.resets == 1 and e.handover_t == pytest.approx(10.95) and e.mode == "vision"
    assert abs(r.err[-1, 0] - 3.0) < 0.1  # 0.1 m = 5σ of the converged position


# ---------------------------------------------------------------------------------------------- marker bearings

#: Low over the pad (3.5 → 1.5 m, ±0.3 m laterally), pose fixes until 8 s, then only the pixels of the centre
#: marker D, as below ~2 m in a landing where the 6 m pad overflows the frame.
LOW = replace(SYN, h0=3.5, vz_down=0.1, amp_xy=(0.3, 0.2), dropouts=((8.0, 20.1),), bearing_markers=((0.0, 0.0, 0.0),))


def test_marker_pixel_jacobian_matches_central_differences() -> None:
    rng = np.random.default_rng(3)
    pts = np.array([[0.0, 0.0, 0.0], [1.5, -1.5, 0.0], [-3.0, 3.0, 0.0], [-1.5, 0.0, 0.0]])
    K = np.array([[512.0, 0.0, 511.5], [0.0, 512.0, 383.5], [0.0, 0.0, 1.0]])
    lever = np.array([0.10, -0.05, 0.05])
    for _ in range(5):
        p = np.array([*rng.uniform(-0.5, 0.5, 2), -rng.uniform(2.0, 6.0)])
        R_lb = so3_exp(rng.normal(0.0, 0.1, 3)) @ rot_z(rng.uniform(-np.pi, np.pi))
        uv, H_p, H_th = marker_pixel_model(p, R_lb, R_BC_DOWN, lever, pts, K)
        h, fd_p, fd_th = 1e-6, np.zeros_like(H_p), np.zeros_like(H_th)
        for k in range(3):
            e = np.eye(3)[k] * h
            up = marker_pixel_model(p + e, R_lb, R_BC_DOWN, lever, pts, K)[0]
            um = marker_pixel_model(p - e, R_lb, R_BC_DOWN, lever, pts, K)[0]
            fd_p[:, k] = (up - um).ravel() / (2 * h)
            # The filter's attitude error: R_true = exp([δθ]×) R_lb (the lever arm turns with it).
            up = marker_pixel_model(p, so3_exp(e) @ R_lb, R_BC_DOWN, lever, pts, K)[0]
            um = marker_pixel_model(p, so3_exp(-e) @ R_lb, R_BC_DOWN, lever, pts, K)[0]
            fd_th[:, k] = (up - um).ravel() / (2 * h)
        # Central differences: truncation ~h² × third derivative (≲ 1e-9 of the entries here), round-off
        # ~1e-16 · |u| / h ≈ 1e-7 px per unit; 1e-6 relative to the largest entry covers both.
        np.testing.assert_allclose(H_p, fd_p, atol=1e-6 * np.abs(H_p).max())
        np.testing.assert_allclose(H_th, fd_th, atol=1e-6 * np.abs(H_th).max())


@pytest.fixture(scope="module")
def low_steps() -> list[Step]:
    return generate(LOW, SEED)


def test_one_marker_bearings_bound_the_error_where_coasting_drifts(low_steps: list[Step]) -> None:
    with_b = run_filter(low_steps, LOW, MATCHED, every=10)
    coast = run_filter(low_steps, replace(LOW, bearing_markers=()), MATCHED, every=10)  # same data, pixels unused
    dark = with_b.t >= 8.0
    # One marker, two rows per frame; every frame is associated, and all but a gate's share (0.1 %) accepted.
    assert len(with_b.bearings) == 120 and all(b.associated == 1 for b in with_b.bearings)
    acc = [b for b in with_b.bearings if b.accepted]
    assert len(acc) >= 118 and with_b.est[-1].bearing_updates == len(acc)
    # NIS ~ χ²₂: mean 2, σ of a 118-sample mean 2/√118 ≈ 0.18; 4σ either side.
    assert abs(np.mean([b.nis for b in acc]) - 2.0) < 4 * 2.0 / math.sqrt(len(acc))
    # The accepted bearings keep the filter in vision mode (they measure the pad); without them it times out.
    assert all(e.mode == "vision" for e, t in zip(with_b.est, with_b.t) if t >= 8.0)
    assert coast.est[-1].mode == "gps"
    # One marker cannot tell a lateral offset from a tilt: the bound is h σ_tilt per axis (σ_tilt the AHRS's 0.3°,
    # h ≤ 3.5 m; the pixel term h σ_px / f = 3 mm is below it): √2 h σ_tilt horizontally ≈ 2.6 cm.
    bound = math.sqrt(2.0) * LOW.h0 * LOW.tilt_sigma
    eh = np.linalg.norm(with_b.err[dark, :2], axis=1)
    assert math.sqrt(np.mean(eh**2)) < bound
    sig_h = np.hypot(with_b.sig[dark, 0], with_b.sig[dark, 1])
    assert sig_h.max() < bound  # the filter knows it: its σ stays bounded too
    assert np.all(np.abs(with_b.err[dark, :3]) < 4.0 * with_b.sig[dark, :3])
    # Coasting on the IMU (and the GPS once the mode times out): σ grows and the error goes past the bound.
    coast_sig = np.hypot(coast.sig[dark, 0], coast.sig[dark, 1])
    assert coast_sig[-1] > 5.0 * sig_h[-1]
    assert np.linalg.norm(coast.err[dark, :2], axis=1).max() > 2.0 * bound


def _low_filter(steps: list[Step], t_end: float, cfg: RelNavConfig = MATCHED) -> tuple[RelativeNavFilter, MarkerPixels]:
    """The filter run on LOW until t_end (bearings fused), and the next arriving frame's pixels (not yet fused)."""
    f = RelativeNavFilter(cfg, np.array(LOW.pad_p_w), LOW.pad_yaw, R_BC_DOWN, np.array(LOW.lever_b),
                          marker_view(LOW))
    for s in steps:
        f.predict_imu(s.imu, s.att)
        if s.gps is not None:
            f.update_gps(s.gps)
        for fx in s.fixes:
            f.update_vision(fx)
        if s.t >= t_end and s.pixels:
            return f, s.pixels[0]
        for px in s.pixels:
            f.update_bearings(px)
    raise AssertionError("no pixels after t_end")


def test_association_ignores_a_blob_outside_the_gate_and_drops_an_ambiguous_pair(low_steps: list[Step]) -> None:
    f0, pix = _low_filter(low_steps, 10.0)
    assert len(pix.px) == 1 and f0.mode == "vision"
    # The predicted pixel's covariance S = H P Hᵀ + σ² I at the current state (latency 0.05 s: close enough to
    # place a blob well outside or well inside the gate).
    x, P = f0.state
    R_lb = f0.estimate().R_l_b
    _, H_p, H_th = marker_pixel_model(x[:3], R_lb, R_BC_DOWN, np.array(LOW.lever_b), np.zeros((1, 3)), marker_view(LOW).K)
    H = np.concatenate([H_p, H_th], axis=1)
    idx = np.r_[0:3, 9:12]
    S = H @ P[np.ix_(idx, idx)] @ H.T + pix.sigma_px**2 * np.eye(2)
    gate = chi2.ppf(f0.cfg.bearing_gate_prob, 2)
    far = 2.0 * math.sqrt(gate / np.linalg.inv(S)[0, 0])  # Mahalanobis² = 4 × the gate along u
    near = 0.3 * math.sqrt(1.0 / np.linalg.inv(S)[0, 0])  # 0.3σ: inside the gate, next to the true blob

    f_ref = copy.deepcopy(f0)
    ref = f_ref.update_bearings(pix)
    assert ref.associated == 1 and ref.accepted

    # A spurious blob outside the gate changes nothing: the same marker, the same blob, the same state.
    f = copy.deepcopy(f0)
    r = f.update_bearings(replace(pix, px=np.vstack([pix.px, pix.px + [far, 0.0]])))
    assert r.associated == 1 and r.accepted and r.nis == pytest.approx(ref.nis)
    np.testing.assert_allclose(f.state[0], f_ref.state[0], atol=1e-12)
    # The spurious blob alone (the marker missed): nothing associated, nothing fused.
    f = copy.deepcopy(f0)
    r = f.update_bearings(replace(pix, px=pix.px + [far, 0.0]))
    assert r.predicted == 1 and r.associated == 0 and not r.accepted
    np.testing.assert_array_equal(f.state[0], f0.state[0])
    # A second blob inside the gate: which one is the marker is ambiguous, so neither is used.
    f = copy.deepcopy(f0)
    r = f.update_bearings(replace(pix, px=np.vstack([pix.px, pix.px + [near, 0.0]])))
    assert r.associated == 0 and not r.accepted
    np.testing.assert_array_equal(f.state[0], f0.state[0])


def test_each_blob_is_fused_with_its_own_sigma(low_steps: list[Step]) -> None:
    # A blob's own σ enters R = diag(σ_j²) and its gate S_ij = H_i P H_iᵀ + σ_j² I, whatever the frame's other blobs:
    # per-blob σ equal to the frame's changes nothing; the marker's blob with σ_j beside a far blob with 4 σ_j is
    # fused exactly as that blob alone with the frame's σ = σ_j (the frame's largest σ would be 4 σ_j).
    f0, pix = _low_filter(low_steps, 10.0)
    same, ref = copy.deepcopy(f0), copy.deepcopy(f0)
    r_same = same.update_bearings(replace(pix, points_sigma_px=np.full(len(pix.px), pix.sigma_px)))
    r_ref = ref.update_bearings(pix)
    assert r_same.accepted and r_same.nis == r_ref.nis
    np.testing.assert_array_equal(same.state[0], ref.state[0])
    sig = 3.0 * pix.sigma_px
    alone, mixed = copy.deepcopy(f0), copy.deepcopy(f0)
    r_alone = alone.update_bearings(replace(pix, sigma_px=sig))
    r_mixed = mixed.update_bearings(MarkerPixels(pix.t_capture, np.vstack([pix.px, pix.px + [500.0, 0.0]]),
                                                 4.0 * sig, np.array([sig, 4.0 * sig])))
    assert r_alone.associated == r_mixed.associated == 1 and r_mixed.accepted
    assert r_mixed.nis == pytest.approx(r_alone.nis, rel=1e-12) and r_alone.nis < r_ref.nis  # σ 3×: NIS smaller
    np.testing.assert_allclose(mixed.state[0], alone.state[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(mixed.state[1], alone.state[1], rtol=0, atol=1e-15)


def test_bearings_are_not_used_above_their_height_or_outside_vision_mode(low_steps: list[Step]) -> None:
    high, pix = _low_filter(low_steps, 10.0, replace(MATCHED, bearing_below_m=1.0))  # the filter is at ≈ 2.8 m
    x0 = high.state[0]
    r = high.update_bearings(pix)
    assert r.predicted == 0 and not r.accepted and high.estimate().bearing_updates == 0
    np.testing.assert_array_equal(high.state[0], x0)
    gps_only = RelativeNavFilter(MATCHED, np.array(LOW.pad_p_w), LOW.pad_yaw, R_BC_DOWN, np.array(LOW.lever_b),
                                 marker_view(LOW))
    for s in low_steps[:100]:  # GPS only (vision starts at 3 s): no hand-over, no bearings
        gps_only.predict_imu(s.imu, s.att)
        if s.gps is not None:
            gps_only.update_gps(s.gps)
    assert gps_only.mode == "gps" and not gps_only.update_bearings(replace(pix, t_capture=low_steps[99].t)).accepted


def test_bearing_height_follows_the_pad_size_unless_set() -> None:
    # 1.5 h_fit with h_fit = half-extent / tan(half the smaller FOV): 6 m for the default pad (3 m / 0.75), 12 m for
    # twice its size; a number in the config is the height whatever the pad; no marker view, no bearings.
    cam = CameraModel.from_fov(1024, 768, 90.0)
    pad = load_default_pad()
    view = MarkerView(pad.pts_l, cam.K, cam.width, cam.height)
    big = MarkerView(2.0 * pad.pts_l, cam.K, cam.width, cam.height)
    assert view.fit_height_m == pytest.approx(4.0) and big.fit_height_m == pytest.approx(8.0)
    assert RelNavConfig().bearing_below_m is None
    assert RelNavConfig().bearing_height_m(4.0) == pytest.approx(6.0)
    assert RelativeNavFilter(RelNavConfig(), np.zeros(3), 0.0, markers=view).bearing_below_m == pytest.approx(6.0)
    assert RelativeNavFilter(RelNavConfig(), np.zeros(3), 0.0, markers=big).bearing_below_m == pytest.approx(12.0)
    fixed = RelNavConfig(bearing_below_m=2.5)
    assert RelativeNavFilter(fixed, np.zeros(3), 0.0, markers=big).bearing_below_m == 2.5
    assert RelativeNavFilter(RelNavConfig(), np.zeros(3), 0.0).bearing_below_m == 0.0
    # The TOML key: left out it stays unset; a number is taken as is.
    assert build(RelNavConfig, {}, "<test>", "relnav").bearing_below_m is None
    assert build(RelNavConfig, {"bearing_below_m": 7}, "<test>", "relnav").bearing_below_m == 7.0


def _tilt_variance_after(sigmas: list[float], dt: float = 0.005) -> list[float]:
    """The tilt state's variance (rad²) after each IMU step of a GPS-started filter fed AHRS tilt σ ``sigmas``."""
    cfg = RelNavConfig()
    f = RelativeNavFilter(cfg, np.zeros(3), 0.0)
    q = np.array([1.0, 0.0, 0.0, 0.0])
    f.predict_imu(ImuSample(0.0, (0.0, 0.0, -9.80665), (0.0, 0.0, 0.0)), AttitudeEstimate(0.0, q, np.zeros(3), sigmas[0], 0.01))
    f.update_gps(GpsSample(0.0, np.array([0.0, 0.0, -10.0]), np.zeros(3), 0.6, 0.05))
    out = []
    for k, s in enumerate(sigmas, start=1):
        att = AttitudeEstimate(k * dt, q, np.zeros(3), s, 0.01)
        f.predict_imu(ImuSample(k * dt, (0.0, 0.0, -9.80665), (0.0, 0.0, 0.0)), att)
        out.append(float(f.state[1][9, 9]))
    return out


def test_tilt_variance_follows_a_rising_ahrs_sigma_at_once_and_a_falling_one_slowly():
    # Var θ_k = φ² Var θ_{k−1} + Q_k: while σ rises Q_k = σ_k² − φ² σ_{k−1}², so an unobserved tilt state's variance
    # equals the AHRS's σ² (⊕ the unreported part) on the step it rises; when σ falls, P relaxes over τ_tilt.
    extra = RelNavConfig().ahrs_tilt_extra_sigma
    tau = RelNavConfig().tilt_tau_s
    lo, hi = math.radians(0.45), math.radians(3.0)
    var = _tilt_variance_after([lo] * 200 + [hi] * 200 + [lo] * 2000)
    assert var[199] == pytest.approx(lo**2 + extra**2, rel=1e-6)
    assert var[200] == pytest.approx(hi**2 + extra**2, rel=1e-6)  # at once
    # 10 s after σ fell back, P has covered 1 − e^(−2·10/τ) of the way down (stationary Q = σ²(1 − φ²))
    frac = math.exp(-2 * 2000 * 0.005 / tau)
    assert var[-1] == pytest.approx(lo**2 + extra**2 + frac * (hi**2 - lo**2), rel=1e-3)


def _leak_filters(a_b: tuple[float, float, float], sigma: float, taus: tuple[float, ...]) -> list[RelativeNavFilter]:
    """GPS-started filters (pad yaw 0.3, level AHRS reporting tilt σ ``sigma``) that differ only in tilt_leak_tau_s,
    all stepped once (50 Hz, 4 samples) with the body specific force ``a_b``."""
    q = np.array([1.0, 0.0, 0.0, 0.0])
    out = []
    for tau in taus:
        f = RelativeNavFilter(RelNavConfig(tilt_leak_tau_s=tau), np.zeros(3), 0.3)
        f.predict_imu(ImuSample(0.0, a_b, (0.0, 0.0, 0.0)), AttitudeEstimate(0.0, q, np.zeros(3), sigma, 0.02))
        f.update_gps(GpsSample(0.0, np.array([1.0, -2.0, -10.0]), np.array([0.5, 0.2, 0.0]), 0.6, 0.05))
        for k in range(1, 5):
            f.predict_imu(ImuSample(k * 0.005, a_b, (0.0, 0.0, 0.0)), AttitudeEstimate(k * 0.005, q, np.zeros(3), sigma, 0.02))
        out.append(f)
    return out


def test_tilt_leak_adds_the_written_out_vertical_process_noise():
    # One step with a horizontal specific force of 2.5 m/s² (1.5, −2.0) and a reported tilt σ of 1°: P differs from
    # the same filter's without the leak (τ_c = 0) by Q_vv = q T, Q_pv = q T²/2, Q_pp = q T³/3 on the vertical
    # axis only, q = 2 τ_c σ_θ² |a_h|², σ_θ the reported σ ⊕ the unreported 0.5°; none at all in hover.
    cfg = RelNavConfig()
    sig = math.hypot(math.radians(1.0), cfg.ahrs_tilt_extra_sigma)
    on, off = _leak_filters((1.5, -2.0, -9.5), math.radians(1.0), (cfg.tilt_leak_tau_s, 0.0))
    q, T = 2.0 * cfg.tilt_leak_tau_s * sig**2 * 2.5**2, 0.02
    dQ = np.zeros((15, 15))
    dQ[5, 5], dQ[2, 5], dQ[5, 2], dQ[2, 2] = q * T, q * T**2 / 2, q * T**2 / 2, q * T**3 / 3
    np.testing.assert_allclose(on.state[1] - off.state[1], dQ, rtol=1e-9, atol=1e-15)
    np.testing.assert_array_equal(on.state[0], off.state[0])  # the estimate is not touched
    hover_on, hover_off = _leak_filters((0.0, 0.0, -9.80665), math.radians(1.0), (cfg.tilt_leak_tau_s, 0.0))
    np.testing.assert_array_equal(hover_on.state[1], hover_off.state[1])


def test_tilt_leak_covers_the_dead_reckoned_height_the_tilt_state_misses():
    # Dead reckoning (no measurement) for 3 s at a steady 2 m/s² horizontal acceleration, right after vision has
    # estimated the tilt (θ̂ = the true AHRS error, P_θθ ≈ 0), with an AHRS tilt error that moves as a manoeuvre lean
    # does: Gauss–Markov, σ 1° per axis (reported), τ_c 2 s, the leak's correlation time. The θ state (τ 20 s) holds
    # θ̂ nearly fixed, so the height error a ∫∫(ε − θ̂) runs past its σ. Its exact variance over the trials follows
    # from the Gauss–Markov covariance (Var = a² T⁴ Σᵢⱼ cᵢ cⱼ Cov(dᵢ, dⱼ), d_k = ε_k − θ̂_{k−1}, c_k = n − k + ½):
    # the mean z² of 40 trials must lie in the χ²₄₀ 99.9 % band around Var / P_zz, for both filters. Without the
    # leak that ratio is 4.8 (overconfident); with it 0.24: the white-noise form over-covers an error correlated
    # over τ_c, here by ≈ 4× at t = 1.5 τ_c (q t³/3 against the Gauss–Markov's double integral), on the safe side.
    from landsim.core.rotations import dcm_to_quat

    a, sig, tau_c, T, n, trials = 2.0, math.radians(1.0), 2.0, 0.02, 150, 40
    cfg_on = RelNavConfig(tilt_leak_tau_s=tau_c, ahrs_tilt_extra_sigma=0.0)
    cfgs = (cfg_on, replace(cfg_on, tilt_leak_tau_s=0.0))
    phi_c, phi_f = math.exp(-T / tau_c), math.exp(-T / cfg_on.tilt_tau_s)
    rng = np.random.default_rng(11)
    f_b = (a, 0.0, -9.80665)
    q0 = np.array([1.0, 0.0, 0.0, 0.0])
    z2 = np.zeros((2, trials))
    Pzz = [0.0, 0.0]
    for r in range(trials):
        eps = rng.standard_normal(2) * sig
        filters = []
        for cfg in cfgs:
            f = RelativeNavFilter(cfg, np.zeros(3), 0.0)
            f.predict_imu(ImuSample(0.0, f_b, (0.0, 0.0, 0.0)), AttitudeEstimate(0.0, q0, np.zeros(3), sig, 0.01))
            f.update_gps(GpsSample(0.0, np.array([0.0, 0.0, -5.0]), np.zeros(3), 0.6, 0.05))
            x = np.zeros(15)
            x[2], x[9:11] = -5.0, eps
            f._x, f._P = x, np.diag(np.full(15, 1e-12))  # the state known, θ̂ = ε(0) (just observed)
            filters.append(f)
        p = np.array([0.0, 0.0, -5.0])
        v = np.zeros(3)
        for k in range(1, n + 1):
            eps = phi_c * eps + math.sqrt(1.0 - phi_c**2) * sig * rng.standard_normal(2)
            p, v = p + v * T + 0.5 * np.array([a, 0.0, 0.0]) * T * T, v + np.array([a, 0.0, 0.0]) * T
            att = AttitudeEstimate(k * T, dcm_to_quat(so3_exp(-np.array([eps[0], eps[1], 0.0]))), np.zeros(3), sig, 0.01)
            for f in filters:  # R_true = exp([ε]×) R_AHRS, the true attitude level
                f.predict_imu(ImuSample(k * T, f_b, (0.0, 0.0, 0.0)), att)
        for i, f in enumerate(filters):
            x, P = f.state
            z2[i, r], Pzz[i] = (x[2] - p[2]) ** 2 / P[2, 2], P[2, 2]
    k = np.arange(1, n + 1)
    A = phi_c**k - phi_f ** (k - 1)
    C = sig**2 * (np.outer(A, A) + phi_c ** np.abs(k[:, None] - k[None, :]) - phi_c ** (k[:, None] + k[None, :]))
    c = n - k + 0.5
    var = a**2 * T**4 * float(c @ C @ c)
    lo, hi = chi2.ppf([0.0005, 0.9995], trials) / trials
    for i, ratio in enumerate(var / np.array(Pzz)):
        assert lo * ratio < z2[i].mean() < hi * ratio, (i, z2[i].mean(), ratio)
    on, off = var / Pzz[0], var / Pzz[1]
    assert off > 4.0 and z2[1].mean() > chi2.ppf(0.975, trials) / trials  # without: overconfident
    assert 0.2 < on < 1.0 and z2[0].mean() < chi2.ppf(0.975, trials) / trials  # with: covered


def _gps_started(yaw: float = 0.3) -> tuple[RelativeNavFilter, np.ndarray]:
    f = RelativeNavFilter(RelNavConfig(), np.zeros(3), yaw)
    q = np.array([1.0, 0.0, 0.0, 0.0])
    f.predict_imu(ImuSample(0.0, (0.0, 0.0, -9.80665), (0.0, 0.0, 0.0)), AttitudeEstimate(0.0, q, np.zeros(3), 0.01, 0.02))
    f.update_gps(GpsSample(0.0, np.array([1.0, -2.0, -10.0]), np.array([0.5, 0.2, 0.0]), 0.6, 0.05))
    return f, q


def test_step_over_accumulated_samples_matches_the_per_sample_filter():
    # One 50 Hz step over 4 IMU samples of a turning (0.5 rad/s), accelerating vehicle against the plain per-sample
    # error-state filter: x ← x + per-sample kinematics, P = F_k P F_kᵀ + Q_k with F_k of each sample's attitude.
    # The nominal state is integrated from the same samples (equal to rounding); the covariance differs by the turn
    # of R_lb and a_f within the step in its δb, δθ columns (≈ ω T / 2 = 0.5 % of those terms), so 1e-3 relative
    # on P with the tiny off-diagonal terms measured against the diagonal scale.
    from landsim.core.rotations import euler_to_quat, quat_to_dcm, skew, so3_exp

    f, _ = _gps_started()
    x0, P0 = f.state
    dt, omega = 0.005, 0.5
    cfg = f.cfg
    x, P = x0.copy(), P0.copy()
    R_lw = rot_z(0.3).T
    for k in range(1, 5):
        t = k * dt
        q = euler_to_quat(0.05, -0.03, omega * t)
        fb = (0.8, -0.4, -9.6)
        att = AttitudeEstimate(t, q, np.zeros(3), 0.01, 0.02)
        f.predict_imu(ImuSample(t, fb, (0.0, 0.0, omega)), att)
        # the reference: one sample of the per-sample filter
        R_lb = so3_exp(x[9:12]) @ R_lw @ quat_to_dcm(q)
        a_f = R_lb @ (np.array(fb) - x[6:9])
        a = a_f + R_lw @ np.array([0.0, 0.0, 9.80665])
        x[0:3] += x[3:6] * dt + 0.5 * a * dt * dt
        x[3:6] += a * dt
        phi = np.exp(-dt / np.array([cfg.tilt_tau_s] * 2 + [cfg.yaw_tau_s] + [cfg.gps_drift_tau_s] * 3))
        x[9:15] *= phi
        F = np.eye(15)
        F[0:3, 3:6] = np.eye(3) * dt
        F[9:15, 9:15] = np.diag(phi)
        M = np.concatenate((R_lb, skew(a_f)), axis=1)
        F[0:3, 6:12] = -0.5 * dt * dt * M
        F[3:6, 6:12] = -dt * M
        Q = np.zeros((15, 15))
        qa = cfg.accel_noise**2
        Q[0:3, 0:3] = np.eye(3) * qa * dt**3 / 3
        Q[0:3, 3:6] = Q[3:6, 0:3] = np.eye(3) * qa * dt**2 / 2
        Q[3:6, 3:6] = np.eye(3) * qa * dt
        Q[6:9, 6:9] = np.eye(3) * cfg.accel_bias_walk**2 * dt
        ts = math.hypot(0.01, cfg.ahrs_tilt_extra_sigma)
        ys = math.hypot(0.02, cfg.ahrs_yaw_extra_sigma)
        Q[9, 9] = Q[10, 10] = ts**2 * (1 - phi[0] ** 2)
        Q[11, 11] = ys**2 * (1 - phi[2] ** 2)
        Q[12, 12] = Q[13, 13] = cfg.gps_drift_h**2 * (1 - phi[3] ** 2)
        Q[14, 14] = cfg.gps_drift_v**2 * (1 - phi[5] ** 2)
        qz = 2 * cfg.tilt_leak_tau_s * ts**2 * (a_f[0] ** 2 + a_f[1] ** 2)  # the tilt leak into the height
        Q[5, 5] += qz * dt
        Q[2, 5] += qz * dt**2 / 2
        Q[5, 2] += qz * dt**2 / 2
        Q[2, 2] += qz * dt**3 / 3
        P = F @ P @ F.T + Q  # P = F P Fᵀ + Q, per sample
    x_f, P_f = f.state
    assert f.estimate().t == pytest.approx(0.02)
    np.testing.assert_allclose(x_f, x, rtol=1e-12, atol=1e-12)
    scale = np.sqrt(np.outer(np.diag(P), np.diag(P)))
    assert np.max(np.abs(P_f - P) / scale) < 1e-3
    assert np.max(np.abs(P_f - P0) / scale) > 1e-2  # and the step did move P


def test_kalman_update_equals_the_textbook_form():
    # The update reuses the gate's solve, S⁻¹ [y | H P], for the gain; against K = P Hᵀ inv(S), δx = K y and the
    # Joseph form P = (I − KH) P (I − KH)ᵀ + K R Kᵀ written out.
    f, _ = _gps_started()
    rng = np.random.default_rng(7)
    x0, P0 = f.state
    H = rng.normal(size=(4, 15))
    R = np.diag([0.2, 0.3, 0.1, 0.4])
    y = rng.normal(size=4) * 0.1
    nis, ok = f._kalman_update(y, R, H, 1e9)
    S = H @ P0 @ H.T + R
    K = P0 @ H.T @ np.linalg.inv(S)
    IKH = np.eye(15) - K @ H
    assert ok and nis == pytest.approx(float(y @ np.linalg.inv(S) @ y), rel=1e-9)
    x1, P1 = f.state
    np.testing.assert_allclose(x1, x0 + K @ y, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(P1, IKH @ P0 @ IKH.T + K @ R @ K.T, rtol=1e-9, atol=1e-12)
    # gated out: nothing changes
    nis2, ok2 = f._kalman_update(y * 1e4, R, H, 10.0)
    assert not ok2 and nis2 > 10.0
    np.testing.assert_array_equal(f.state[0], x1)


# ---------------------------------------------------------------------------------------------- calibration budget

CAL = CalibrationSigma(mount_rad=math.radians(0.5), lever_m=0.005, focal_rel=0.005, principal_point_px=2.0,
                       pad_position_m=0.02, pad_yaw_rad=math.radians(0.5))


def _miscalibrated(c: np.ndarray, K: np.ndarray, lever: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The believed K, mount and lever arm for calibration errors c (12,) (belief minus truth) of a true camera."""
    Kb = K.copy()
    Kb[0, 0] *= 1 + c[6]
    Kb[1, 1] *= 1 + c[6]
    Kb[0:2, 2] += c[7:9]
    return Kb, R_BC_DOWN @ so3_exp(c[0:3]), lever + c[3:6]


def test_fix_calibration_model_matches_the_solver() -> None:
    # Pixels from the true camera, the gravity-aided solve with the believed intrinsics and the believed mount in its
    # tilt prior, the fix read with the believed mount and lever arm: the fix then differs from the truth by
    # G θ_xy + H_c c (_vision_model), to second order (bound: 5 % of the prediction + |c|² h, c the angles' size).
    from landsim.core.camera import project
    from landsim.core.rotations import euler_to_dcm, so3_log
    from landsim.vision.pipeline import intrinsics_sensitivity
    from landsim.vision.pose import TiltPrior
    from landsim.vision.refine import gravity_aided

    a = 1.5
    pts = np.array([[a * x, a * y, 0.0] for x, y in ((0, 0), (2, -2), (2, 2), (-2, 2), (-2, -2), (-1, 1), (-1, -1))])
    K = np.array([[512.0, 0.0, 511.5], [0.0, 512.0, 383.5], [0.0, 0.0, 1.0]])
    yaw_pad, lever = 0.3, np.array([0.1, 0.0, 0.05])
    c = np.zeros(12)
    c[0:3] = np.radians([0.5, -0.4, 0.3])
    c[3:6] = [0.005, -0.004, 0.006]
    c[6:9] = [0.005, 2.0, -1.5]
    Kb, R_bc_b, lever_b = _miscalibrated(c, K, lever)
    f = RelativeNavFilter(RelNavConfig(), np.zeros(3), yaw_pad, R_bc_b, lever_b, calib=CAL)
    assert f.N == 27 and f.NC == 12
    R_lb = euler_to_dcm(0.05, -0.07, 0.4)
    th = np.array([0.006, -0.009, 0.02])
    R_lb_ahrs = so3_exp(-th) @ R_lb
    for h in (25.0, 12.0, 5.0):
        p_body = np.array([1.0, -0.5, -h])
        R_pc, p_cam = R_lb @ R_BC_DOWN, p_body + R_lb @ lever  # the true camera
        prior = TiltPrior.from_ahrs(rot_z(yaw_pad) @ R_lb_ahrs, math.radians(3.0), R_bc_b)
        sol = gravity_aided(project(R_pc, p_cam, pts, K), pts, Kb, 0.5, tilt=prior)
        S_K = intrinsics_sensitivity(sol, pts, Kb, np.full(len(pts), 0.5))
        fix = VisionFix(0.0, sol.R_pad_cam, sol.p_pad_cam, sol.cov, sol.tilt_info, S_K)
        z_p, G, _, _, Hc = f._vision_model(fix)
        z_th = so3_log(sol.R_pad_cam @ R_bc_b.T @ R_lb_ahrs.T)
        dev = np.r_[z_p - p_body, z_th - th]
        pred = G @ th[:2] + Hc @ c
        ang = float(np.abs(np.r_[th, c[0:3], c[6], c[7:9] / 512]).max())
        assert np.all(np.abs(dev - pred) <= 0.05 * np.abs(pred) + 4 * ang**2 * h), (h, dev, pred)
        # Without the calibration terms the deviation is not explained (the test can fail).
        assert np.abs(dev - G @ th[:2]).max() > 10 * np.abs(dev - pred).max()


def test_marker_calibration_jacobian_matches_the_true_camera() -> None:
    # Markers predicted with the believed calibration minus the true camera's pixels = −∂u/∂c c to second order.
    from landsim.core.camera import project
    from landsim.core.rotations import euler_to_dcm
    from landsim.estimator.relative_nav import marker_calib_jac

    K = np.array([[512.0, 0.0, 511.5], [0.0, 512.0, 383.5], [0.0, 0.0, 1.0]])
    lever = np.array([0.1, 0.0, 0.05])
    pts = np.array([[0.5, 0.3, 0.0], [-0.8, 0.6, 0.0], [0.2, -0.9, 0.0], [1.2, 1.0, 0.0]])
    p, R_lb = np.array([0.3, -0.2, -2.0]), euler_to_dcm(0.04, -0.03, 0.7)
    c = np.zeros(12)
    c[0:3] = np.radians([0.5, -0.4, 0.3])
    c[3:6] = [0.005, -0.004, 0.006]
    c[6:9] = [0.005, 2.0, -1.5]
    u_true = project(R_lb @ R_BC_DOWN, p + R_lb @ lever, pts, K)
    res = []
    for s in (1.0, 0.5):  # the remainder is second order: a quarter at half the errors
        Kb, R_bc_b, lever_b = _miscalibrated(s * c, K, lever)
        uv, H_p, _ = marker_pixel_model(p, R_lb, R_bc_b, lever_b, pts, Kb)
        Hc = marker_calib_jac(p, R_lb, R_bc_b, lever_b, pts, Kb, uv, H_p)
        dev, pred = (u_true - uv).ravel(), Hc @ (s * c)
        res.append(np.abs(dev - pred).max())
        assert np.abs(pred).max() > 3.0 * s and res[-1] < 0.02 * np.abs(pred).max(), (s, dev, pred)
    assert res[1] < 0.3 * res[0], res


def test_schmidt_update_equals_the_consider_form():
    # With consider states c the gain's c rows are 0 and the Joseph form keeps P exact for that gain; written out
    # (Schmidt–Kalman): K_x = (P_xx H_xᵀ + P_xc H_cᵀ) S⁻¹ and the covariances of e_x⁺ = (I − K_x H_x) e_x − K_x H_c c
    # − K_x v, with P_cc⁺ = P_cc and x_c⁺ = x_c.
    f = RelativeNavFilter(RelNavConfig(), np.zeros(3), 0.3, calib=CAL)
    q = np.array([1.0, 0.0, 0.0, 0.0])
    f.predict_imu(ImuSample(0.0, (0.0, 0.0, -9.80665), (0.0, 0.0, 0.0)), AttitudeEstimate(0.0, q, np.zeros(3), 0.01, 0.02))
    f.update_gps(GpsSample(0.0, np.array([1.0, -2.0, -10.0]), np.array([0.5, 0.2, 0.0]), 0.6, 0.05))
    rng = np.random.default_rng(8)
    x0, P0 = f.state
    A = rng.normal(size=(27, 27)) * 0.05
    f._P = P0 = P0 + A @ A.T  # correlated, positive definite
    H = rng.normal(size=(4, 27))
    R = np.diag([0.2, 0.3, 0.1, 0.4])
    y = rng.normal(size=4) * 0.1
    nis, ok = f._kalman_update(y, R, H, 1e9)
    S = H @ P0 @ H.T + R
    x_, c_ = slice(0, 15), slice(15, 27)
    Kx = (P0[x_, x_] @ H[:, x_].T + P0[x_, c_] @ H[:, c_].T) @ np.linalg.inv(S)
    Hx, Hc = H[:, x_], H[:, c_]
    # The consider covariance written out from e⁺ = (I − K_x H_x) e_x − K_x H_c c − K_x v:
    Ax = np.eye(15) - Kx @ Hx
    Pxx = (Ax @ P0[x_, x_] @ Ax.T - Ax @ P0[x_, c_] @ Hc.T @ Kx.T - Kx @ Hc @ P0[c_, x_] @ Ax.T
           + Kx @ Hc @ P0[c_, c_] @ Hc.T @ Kx.T + Kx @ R @ Kx.T)
    Pxc = Ax @ P0[x_, c_] - Kx @ Hc @ P0[c_, c_]
    x1, P1 = f.state
    assert ok and nis == pytest.approx(float(y @ np.linalg.solve(S, y)), rel=1e-9)
    np.testing.assert_allclose(x1[x_], x0[x_] + Kx @ y, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(x1[c_], x0[c_])
    np.testing.assert_allclose(P1[x_, x_], Pxx, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(P1[x_, c_], Pxc, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(P1[c_, c_], P0[c_, c_], rtol=1e-12, atol=1e-15)


def test_an_impact_step_budgets_its_delta_velocity_error():
    # A touchdown-sized step (|a_f + g| = 20 m/s² > impact_accel) adds Q_vv = σ² I, Q_pv = ½ T σ², Q_pp = ¼ T² σ²
    # with σ = k |a_f + g| T, against the same filter with the budget off; a flight-sized step (4 m/s²) adds nothing.
    q = np.array([1.0, 0.0, 0.0, 0.0])
    att = AttitudeEstimate(0.0, q, np.zeros(3), 0.01, 0.02)

    def stepped(cfg: RelNavConfig, fz: float) -> np.ndarray:
        f = RelativeNavFilter(cfg, np.zeros(3), 0.0)
        f.predict_imu(ImuSample(0.0, (0.0, 0.0, -9.80665), (0.0, 0.0, 0.0)), att)
        f.update_gps(GpsSample(0.0, np.array([1.0, -2.0, -10.0]), np.array([0.5, 0.2, 0.0]), 0.6, 0.05))
        for k in range(1, 5):  # 200 Hz samples: one 50 Hz step
            f.predict_imu(ImuSample(k * 0.005, (0.0, 0.0, fz), (0.0, 0.0, 0.0)), att)
        return f._P.copy()

    on, off = RelNavConfig(), RelNavConfig(impact_accel=0.0)
    T, a = 0.02, 20.0
    dP = stepped(on, -9.80665 - a) - stepped(off, -9.80665 - a)
    s2 = (on.impact_dv_frac * a * T) ** 2
    for i in range(3):
        np.testing.assert_allclose(dP[np.ix_([i, 3 + i], [i, 3 + i])], s2 * np.array([[T * T / 4, T / 2], [T / 2, 1.0]]),
                                   rtol=1e-6, atol=1e-15)
    dP[0:6, 0:6] -= np.kron(np.array([[T * T / 4, T / 2], [T / 2, 1.0]]) * s2, np.eye(3))
    np.testing.assert_allclose(dP, 0.0, atol=1e-15)
    np.testing.assert_array_equal(stepped(on, -9.80665 - 4.0), stepped(off, -9.80665 - 4.0))


def test_a_lone_markers_bearing_leaves_the_height_alone(low_steps: list[Step]) -> None:
    # One marker near the camera's axis says nothing of the height but through its offset u = f X/Z, which is no
    # better known than the position: its update holds p_z and v_z (Schmidt: their gain rows are 0). They move only
    # through the replay from the frame's capture time to now (the corrected tilt and bias turn the accumulated
    # specific force), by a thousandth of the horizontal correction.
    f0, pix = _low_filter(low_steps, 10.0)
    f = copy.deepcopy(f0)
    r = f.update_bearings(pix)
    assert r.associated == 1 and r.accepted
    (x0, P0), (x1, P1) = f0.state, f.state
    d_xy = np.linalg.norm(x1[0:2] - x0[0:2])
    assert d_xy > 1e-3 * math.sqrt(P0[0, 0])  # the horizontal correction, a fraction of its σ
    assert abs(x1[2] - x0[2]) < 1e-3 * d_xy and abs(x1[5] - x0[5]) < 1e-3 * d_xy
    assert abs(P1[2, 2] / P0[2, 2] - 1.0) < 1e-3 and P1[0, 0] < P0[0, 0]
    np.testing.assert_allclose(P1, P1.T, atol=1e-15)
    assert np.linalg.eigvalsh(P1).min() > 0.0


def test_the_filter_adds_the_gravity_it_is_given():
    # At rest at 47.4°, where the accelerometer reads −γ = −9.8083 m/s², coasting 6 s without updates: a filter told
    # γ holds the height; one told standard gravity climbs ½ (γ − g₀) t² = 31 mm (what it did before landing).
    gamma = normal_gravity(47.3977)
    q = np.array([1.0, 0.0, 0.0, 0.0])

    def coast(gravity: float) -> float:
        f = RelativeNavFilter(RelNavConfig(), np.zeros(3), 0.0, gravity=gravity)
        att = AttitudeEstimate(0.0, q, np.zeros(3), 0.01, 0.02)
        f.predict_imu(ImuSample(0.0, (0.0, 0.0, -gamma), (0.0, 0.0, 0.0)), att)
        f.update_gps(GpsSample(0.0, np.array([0.0, 0.0, -10.0]), np.zeros(3), 0.6, 0.05))
        for k in range(1, 1201):  # 200 Hz
            f.predict_imu(ImuSample(k * 0.005, (0.0, 0.0, -gamma), (0.0, 0.0, 0.0)), replace(att, t=k * 0.005))
        return float(f.state[0][2]) + 10.0

    assert abs(coast(gamma)) < 1e-9
    assert coast(G0) == pytest.approx(-0.5 * (gamma - G0) * 6.0**2, rel=1e-3)
