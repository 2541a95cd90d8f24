"""Blob detection on rendered frames: centroids against the known truth, uncertainty, rejection of noise."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import chi2

from landsim.core.camera import CameraModel
from landsim.core.rotations import euler_to_quat
from landsim.pads.pad import PlacedPad, load_default_pad
from landsim.sensors.camera import RasterCamera
from landsim.vehicle.state import VehicleState
from landsim.vision.blobs import detect_blobs, estimate_background


def state(p, rpy=(0.0, 0.0, 0.0), t=0.1) -> VehicleState:
    return VehicleState(t, np.array(p, float), np.zeros(3), euler_to_quat(*rpy), np.zeros(3), np.zeros(3), False)


@pytest.fixture(scope="module")
def setup():
    return CameraModel.from_fov(), PlacedPad("target", load_default_pad(), np.zeros(3), 0.3)


def match(blobs, truth_px, gate=3.0):
    d = np.linalg.norm(blobs.centroids[None] - truth_px[:, None], axis=2)
    j = d.argmin(axis=1)
    return j, d[np.arange(len(truth_px)), j] <= gate


@pytest.mark.parametrize("height,blur", [(3.0, False), (8.0, True), (15.0, False), (40.0, True)])
def test_centroid_sigma_passes_a_chi2_test_against_the_renderer(setup, height, blur):
    # From saturated discs (3 m, 8 m, 15 m: most spots clip at 255) to faint 40 m spots, with and without motion
    # blur: the normalised centroid errors against the renderer's truth are χ² distributed with one degree of
    # freedom per axis. Two-sided 99.9 % band of the mean of n χ²₁, so an optimistic σ fails as surely as a
    # conservative one (the old 0.03 px floor gave a mean of 0.1).
    cam, pad = setup
    rc = RasterCamera(cam, np.random.default_rng(int(height)), motion_blur=blur)
    rng = np.random.default_rng(100 + int(height))
    z = []
    for k in range(60):  # ≥ 500 samples: the band is then about 1 ± 0.2
        v, w = (np.array([2.0, 1.0, 0.5]), np.array([0.3, -0.2, 0.1])) if blur else (np.zeros(3), np.zeros(3))
        s = VehicleState(0.1, np.array([*rng.uniform(-1, 1, 2), -height]), v, euler_to_quat(*rng.uniform(-0.05, 0.05, 3)),
                         w, np.zeros(3), False)
        f = rc.capture(s, [pad], k)
        b = detect_blobs(f.image)
        lit = f.truth.lit_fraction > 0
        tp = f.truth.px[f.truth.visible & lit]
        # Nothing but lights: every blob is a lit marker (those cut by the border give a blob too, off-centre).
        d_all = np.linalg.norm(f.truth.px[lit][None] - b.centroids[:, None], axis=2).min(axis=1)
        assert np.all(d_all <= 12.0)
        j, ok = match(b, tp)
        assert ok.all() and len(set(j.tolist())) == len(tp)
        keep = ~b.clipped[j]
        z.append((b.centroids[j[keep]] - tp[keep]) / b.sigma_px[j[keep], None])
    z2 = np.concatenate(z).ravel() ** 2
    lo, hi = chi2.ppf([0.0005, 0.9995], len(z2)) / len(z2)
    assert len(z2) >= 500
    assert lo <= z2.mean() <= hi
    assert z2.max() <= chi2.isf(0.001 / len(z2), 1)  # no outlier beyond a Bonferroni 0.1 % gate


def test_blobs_cut_by_the_border_are_flagged_clipped(setup):
    # At 2.5 m the 6 m pad overflows the frame: the corner markers' discs are cut by the border. Those blobs are
    # biased inward (by up to their radius) and flagged; the markers whose disc lies well inside are not.
    cam, pad = setup
    rc = RasterCamera(cam, np.random.default_rng(5))
    f = rc.capture(state([0.4, 0.3, -2.5]), [pad], 0)
    b = detect_blobs(f.image)
    lit = f.truth.lit_fraction > 0
    d = np.linalg.norm(b.centroids[:, None] - f.truth.px[None, lit], axis=2)
    near = d.argmin(axis=1)
    cut = ~f.truth.visible[lit][near]  # truth: the blob's disc is not wholly in the frame
    assert cut.any() and (~cut).any()
    assert np.all(b.clipped[cut])
    err = d[np.arange(len(b)), near]
    assert np.all(err[~b.clipped] <= 6 * b.sigma_px[~b.clipped])  # what is kept is unbiased
    assert np.max(err[b.clipped]) > 0.3  # what is flagged is off by far more than any σ


def test_background_only_gives_no_blobs(setup):
    cam, _ = setup
    rc = RasterCamera(cam, np.random.default_rng(1))
    f = rc.capture(state([0.0, 0.0, -20.0]), [], 0)
    bg, noise = estimate_background(f.image)
    assert bg == pytest.approx(rc.dark_dn, abs=1.0)
    assert noise == pytest.approx(rc.read_noise_dn, rel=0.35)  # integer DN values make the MAD coarse
    assert len(detect_blobs(f.image)) == 0


def test_hot_pixel_rejected_and_spots_sorted():
    img = np.full((100, 120), 6, np.uint8)
    img[10, 10] = 200  # single hot pixel: below min_area
    yy, xx = np.mgrid[0:100, 0:120]
    for (u, v, a) in ((40.3, 50.6, 120.0), (90.0, 20.25, 60.0)):
        img = np.clip(img + a * np.exp(-((xx - u) ** 2 + (yy - v) ** 2) / (2 * 1.5**2)), 0, 255).astype(np.uint8)
    b = detect_blobs(img, background=(6.0, 1.0))
    assert len(b) == 2
    assert b.intensity[0] > b.intensity[1]
    # Noise-free Gaussian spots: only the 8-bit rounding disturbs the centroid (≪ 0.05 px).
    np.testing.assert_allclose(b.centroids, [[40.3, 50.6], [90.0, 20.25]], atol=0.05)


def test_saturated_disc_centroid_unbiased():
    img = np.full((80, 80), 6, np.uint8)
    yy, xx = np.mgrid[0:80, 0:80]
    u, v = 37.37, 41.81
    disc = np.hypot(xx - u, yy - v) <= 9.0
    img[disc] = 255
    b = detect_blobs(img, background=(6.0, 1.0))
    assert len(b) == 1 and b.peak[0] == 255
    # A hard-edged disc of radius 9 px on the pixel grid: the centroid of its pixels is within ~0.05 px.
    np.testing.assert_allclose(b.centroids[0], [u, v], atol=0.06)
