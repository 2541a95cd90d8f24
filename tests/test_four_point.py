"""Tests of landsim.vision.four_point: the LED paper's modified four-point algorithm.

Statistical tolerances are derived from the sampling distributions, never tuned: with N trials the mean of N χ²₆
values has σ = √(12/N), so the 99 % band is 6 ± 2.576 √(12/N); the ratio RMS / σ of N Gaussian errors has a
relative σ of 1/√(2N).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from pose_fixtures import NAMES, POSES, PTS, SIGMA, K, _trials, cam_pose

from landsim.core.camera import project
from landsim.vision.four_point import _four_point_core, _four_point_one, modified_four_point, modified_four_point_all
from landsim.vision.pose import PoseInputError, crlb, pose_error
from landsim.vision.refine import refine_lm


def test_paper_four_point_uses_only_a_c_e_g() -> None:
    R, p = POSES[1]
    rng = np.random.default_rng(1)
    uv = project(R, p, PTS, K) + rng.normal(0, SIGMA, (10, 2))
    sel = [NAMES.index(c) for c in "ACEG"]
    full = modified_four_point(uv, PTS, K, SIGMA, names=NAMES)
    four = modified_four_point(uv[sel], PTS[sel], K, SIGMA)
    assert np.allclose(full.R_pad_cam, four.R_pad_cam, atol=1e-14) and np.allclose(full.p_pad_cam, four.p_pad_cam)
    # Moving a marker the algorithm does not use changes nothing.
    uv2 = uv.copy()
    uv2[NAMES.index("B")] += 30.0
    again = modified_four_point(uv2, PTS, K, SIGMA, names=NAMES)
    assert np.array_equal(again.p_pad_cam, full.p_pad_cam)
    assert not np.allclose(modified_four_point_all(uv2, PTS, K, SIGMA).p_pad_cam,
                           modified_four_point_all(uv, PTS, K, SIGMA).p_pad_cam)


def test_batched_and_per_frame_four_point_are_the_same_algorithm() -> None:
    rng = np.random.default_rng(2)
    R, p = POSES[2]
    frames = project(R, p, PTS, K)[None] + rng.normal(0, SIGMA, (20, 10, 2))
    Rb, pb, ok = _four_point_core(frames, PTS, K)
    assert ok.all()
    for i in range(len(frames)):
        Ri, pi = _four_point_one(frames[i], PTS, K)
        # Same steps, different SVD routines (LAPACK vs OpenCV's Jacobi): agreement to round-off.
        assert np.allclose(Ri, Rb[i], atol=1e-10) and np.allclose(pi, pb[i], atol=1e-8)


def test_four_marker_dlt_matches_the_papers_12_row_matrix() -> None:
    """With exactly A, C, E, G the per-frame path stacks only the 8 independent rows of Eq. 22; the batched core
    stacks the paper's 12. Same null vector, so the same pose to round-off, also with noise."""
    rng = np.random.default_rng(5)
    sel = [NAMES.index(c) for c in "ACEG"]
    for R, p in POSES:
        frames = project(R, p, PTS[sel], K)[None] + rng.normal(0, SIGMA, (10, 4, 2))
        Rb, pb, ok = _four_point_core(frames, PTS[sel], K)
        assert ok.all()
        for i in range(len(frames)):
            Ri, pi = _four_point_one(frames[i], PTS[sel], K)
            # Round-off of two SVD routines on a matrix of condition ~1e3–1e5 (the far poses): ~1e-12 relative.
            assert np.allclose(Ri, Rb[i], atol=1e-10) and np.allclose(pi, pb[i], rtol=1e-9, atol=1e-9)


def test_four_point_checks_the_markers_it_uses() -> None:
    """The fast path validates lazily; bad values in A, C, E, G still raise, with either covariance setting."""
    R, p = POSES[1]
    uv = project(R, p, PTS, K)
    for with_cov in (False, True):
        for bad_px in (np.nan, np.inf):
            px = uv.copy()
            px[NAMES.index("C"), 0] = bad_px
            with pytest.raises(PoseInputError, match="non-finite"):
                modified_four_point(px, PTS, K, SIGMA, names=NAMES, with_cov=with_cov)
        for bad_z in (0.05, np.nan):
            off = PTS.copy()
            off[NAMES.index("G"), 2] = bad_z
            with pytest.raises(PoseInputError, match="z = 0"):
                modified_four_point(uv, off, K, SIGMA, names=NAMES, with_cov=with_cov)
            with pytest.raises(PoseInputError, match="z = 0"):
                refine_lm(uv, off, K, SIGMA)
    # A marker the algorithm does not read cannot spoil the result.
    px = uv.copy()
    px[NAMES.index("B")] = np.nan
    sol = modified_four_point(px, PTS, K, SIGMA, names=NAMES, with_cov=False)
    assert np.max(np.abs(pose_error(R, p, sol.R_pad_cam, sol.p_pad_cam))) < 1e-9


def test_four_point_on_four_markers_is_less_efficient_than_on_all() -> None:
    n = 200
    R, p = cam_pose(20.0, 0.0, 0.0, 0, 2, 0)
    bound = np.sqrt(np.diag(crlb(R, p, PTS, K, SIGMA)))
    e4, _, _ = _trials(modified_four_point, R, p, n, seed=12)
    ea, _, _ = _trials(modified_four_point_all, R, p, n, seed=12)
    rms4, rmsa = np.sqrt(np.mean(e4**2, 0)), np.sqrt(np.mean(ea**2, 0))
    # Bound: no unbiased solver beats the CRLB (allow 3.5 σ of sampling error), and 4 points give less than 10.
    assert np.all(rmsa / bound > 1 - 3.5 / math.sqrt(2 * n))
    assert np.sum(rms4) > np.sum(rmsa)
