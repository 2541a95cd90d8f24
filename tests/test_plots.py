"""Tests of sim/plots.py: PNGs are written, are real images, and depend on the data drawn."""
from __future__ import annotations

from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest

from landsim.core.errors import ConfigError
from landsim.sim.plots import TrialTrace, write_plots
from landsim.vehicle.kinematic import KinematicVehicle, Waypoint

PAD_SIZE_M = 6.0  # docs/pad_format.md: 4a, a = 1.5 m
GPS_SIGMA_M = 0.5  # synthetic estimate noise per axis (m)


def _led_paper_trace(seed: int = 1) -> tuple[TrialTrace, np.ndarray]:
    """LED paper Fig. 8 trajectory (the LED paper's §6): 50 m north at 30 m, cruise 5 m/s for 10 s, descend 2 m/s to t = 25 s."""
    kv = KinematicVehicle(
        [Waypoint(0.0, (50.0, 0.0, -30.0)), Waypoint(10.0, (0.0, 0.0, -30.0)), Waypoint(25.0, (0.3, -0.2, 0.0))],
        dt=0.05,
    )
    t = np.arange(0.0, 25.0 + 1e-9, 0.05)
    p_true = np.array([kv.state_at(float(ti)).p_w for ti in t])
    rng = np.random.default_rng(seed)
    p_est = p_true + rng.normal(0.0, GPS_SIGMA_M, p_true.shape)
    att = np.abs(rng.normal(0.0, 1.0, len(t)))
    return TrialTrace(t=t, p_w_true=p_true, p_w_est=p_est, att_err_deg=att), p_true[-1]


def test_write_plots_files_are_pngs_of_the_expected_size(tmp_path: Path) -> None:
    trace, td = _led_paper_trace()
    markers = np.array([[0, 0, 0], [3, -3, 0], [3, 3, 0], [-3, 3, 0], [-3, -3, 0]], dtype=float)
    paths = write_plots(tmp_path / "plots", trace, td, np.zeros(3), PAD_SIZE_M, markers_w=markers)
    assert [p.name for p in paths] == ["trajectory_top.png", "trajectory_side.png", "error.png", "touchdown.png"]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        img = mpimg.imread(p)
        assert img.ndim == 3 and img.shape[0] >= 500 and img.shape[1] >= 500
        # A real plot, not a blank canvas: a good share of pixels differ from the white background.
        assert np.mean(np.any(img[..., :3] < 0.9, axis=2)) > 0.01


def test_without_estimate_or_touchdown_no_error_or_touchdown_plot(tmp_path: Path) -> None:
    trace, _ = _led_paper_trace()
    bare = TrialTrace(t=trace.t, p_w_true=trace.p_w_true)
    paths = write_plots(tmp_path, bare, None, np.zeros(3), PAD_SIZE_M, kinds=("error", "touchdown"))
    assert paths == []  # no estimate → no error plot; no touchdown → no touchdown plot
    assert bare.pos_err_m is None
    with pytest.raises(ConfigError, match="unknown plot kinds"):
        write_plots(tmp_path, bare, None, np.zeros(3), PAD_SIZE_M, kinds=("3d",))


def test_touchdown_plot_changes_with_the_touchdown_point(tmp_path: Path) -> None:
    trace, td = _led_paper_trace()
    (a,) = write_plots(tmp_path / "a", trace, td, np.zeros(3), PAD_SIZE_M, kinds=("touchdown",))
    (b,) = write_plots(tmp_path / "b", trace, td + np.array([2.0, 1.0, 0.0]), np.zeros(3), PAD_SIZE_M,
                       kinds=("touchdown",))
    ia, ib = mpimg.imread(a), mpimg.imread(b)
    assert ia.shape == ib.shape
    assert np.mean(np.any(np.abs(ia - ib) > 0.1, axis=2)) > 0.001


def test_pos_err_is_estimate_minus_truth() -> None:
    trace, _ = _led_paper_trace(seed=3)
    err = trace.pos_err_m
    assert err is not None
    np.testing.assert_array_equal(err, trace.p_w_est - trace.p_w_true)
    # The synthetic noise is N(0, 0.5 m) per axis: the sample std of 501×3 draws is within ±10 % of σ
    # (standard error of a std estimate is σ/√(2n) ≈ 1.8 % here, so 10 % is > 5 standard errors).
    assert abs(err.std() - GPS_SIGMA_M) < 0.1 * GPS_SIGMA_M


def test_trace_shape_mismatch_is_a_clear_error() -> None:
    t = np.arange(10.0)
    with pytest.raises(ConfigError, match="p_w_est has shape"):
        TrialTrace(t=t, p_w_true=np.zeros((10, 3)), p_w_est=np.zeros((9, 3)))


def test_from_poses_computes_the_attitude_error() -> None:
    from landsim.core.rotations import euler_to_quat

    t = np.arange(4.0)
    p = np.zeros((4, 3))
    q_true = np.tile(euler_to_quat(0.0, 0.0, 0.0), (4, 1))
    q_est = np.array([euler_to_quat(0.0, 0.0, np.radians(d)) for d in (0.0, 1.0, 5.0, 0.0)])
    q_est[3] = np.nan  # no estimate yet
    tr = TrialTrace.from_poses(t, p, q_true, p, q_est)
    assert tr.att_err_deg is not None
    np.testing.assert_allclose(tr.att_err_deg[:3], [0.0, 1.0, 5.0], atol=1e-9)
    assert np.isnan(tr.att_err_deg[3])
