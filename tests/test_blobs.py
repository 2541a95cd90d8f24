"""Blob detection on rendered frames: centroids against the known truth, uncertainty, rejection of noise."""
from __future__ import annotations

import math

import numpy as np
import pytest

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


@pytest.mark.parametrize("height", [5.0, 15.0, 40.0])
def test_centroids_match_truth_within_their_sigma(setup, height):
    cam, pad = setup
    rc = RasterCamera(cam, np.random.default_rng(int(height)))
    rng = np.random.default_rng(100 + int(height))
    z = []
    for k in range(10):
        s = state([*rng.uniform(-1, 1, 2), -height], rpy=tuple(rng.uniform(-0.05, 0.05, 3)))
        f = rc.capture(s, [pad], k)
        b = detect_blobs(f.image)
        lit = f.truth.lit_fraction > 0
        tp = f.truth.px[f.truth.visible & lit]
        # Nothing but lights: every blob is a lit marker (those cut by the border give a blob too, off-centre).
        d_all = np.linalg.norm(f.truth.px[lit][None] - b.centroids[:, None], axis=2).min(axis=1)
        assert np.all(d_all <= 12.0)
        j, ok = match(b, tp)
        assert ok.all() and len(set(j.tolist())) == len(tp)
        z.append((b.centroids[j] - tp) / b.sigma_px[j, None])
    z = np.concatenate(z)
    # Normalised errors: the predicted σ must not be optimistic (RMS of z ≤ 1.2 over ≥ 200 samples) nor useless
    # (RMS ≥ 0.1, i.e. within a factor 10), and no error beyond 4.5 σ.
    rms = math.sqrt(float(np.mean(z**2)))
    assert 0.1 <= rms <= 1.2
    assert np.max(np.abs(z)) <= 4.5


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
