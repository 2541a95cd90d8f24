"""The daylight camera: rendered ArUco markers that the real cv2.aruco detector finds where the truth says, the
auto-exposure, and a night too dark to see them."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from landsim.core.camera import CameraModel
from landsim.pads.pad import PlacedPad, default_pad_path, load_pad
from landsim.sensors.daylight import BLACK_ALBEDO, WHITE_ALBEDO, DaylightCamera
from landsim.vehicle.state import VehicleState
from landsim.vision.aruco import corner_sigma_px

PAD = PlacedPad("pad", load_pad(default_pad_path().parent / "aruco_default.toml"), np.array([1.0, -2.0, 0.0]), 0.2)
MODEL = CameraModel.from_fov(1024, 768, 62.2, dist=np.array([0.1, -0.2, 0.0, 0.0, 0.0]), rate_hz=10.0)


def state(p, v=(0.0, 0.0, 0.0), q=(1.0, 0.0, 0.0, 0.0)) -> VehicleState:
    return VehicleState(0.0, np.array(p, float), np.array(v, float), np.array(q, float), np.zeros(3), np.zeros(3), False)


def detect(img):
    p = cv2.aruco.DetectorParameters()
    p.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_6X6_250), p)
    corners, ids, _ = det.detectMarkers(img)
    return {} if ids is None else {int(i): c.reshape(4, 2) for c, i in zip(corners, ids.ravel())}


def test_detector_finds_both_markers_at_their_true_corners():
    cam = DaylightCamera(MODEL, np.random.default_rng(4))
    errs = []
    for k in range(3):  # 5 m up, the pad somewhere in the view
        f = cam.capture(state([1.0 + 0.3 * np.sin(k), -2.0 + 0.4 * np.cos(k), -5.0]), [PAD], k)
        found = detect(f.image)
        assert set(found) == {3, 7}
        for mid, c in found.items():
            row = list(f.truth.marker_id).index(mid)
            errs.append((np.abs(c - f.truth.corners_px[row]) / corner_sigma_px(f.truth.side_px[row])).ravel())
    # Each corner coordinate within 4 σ of the corner-noise model the vision stage assumes, and its scatter near 1 σ.
    e = np.concatenate(errs)
    assert e.max() < 4.0 and 0.5 < np.sqrt(np.mean(e**2)) < 1.5


def test_small_marker_lost_before_the_big_one_with_height():
    cam = DaylightCamera(MODEL, np.random.default_rng(5))
    f = cam.capture(state([1.0, -2.3, -16.0]), [PAD], 0)
    # 16 m: the 56 cm marker spans 30 px and is found; the 18 cm one spans 10 px of 1.2 px cells and is not.
    assert f.truth.side_px.round().tolist() == [30.0, 10.0]
    assert set(detect(f.image)) == {3}


def test_auto_exposure_puts_white_paper_near_its_target():
    cam = DaylightCamera(MODEL, np.random.default_rng(6), illuminance_lux=10000.0)
    assert cam.exposure_s == pytest.approx(240.0 * 4500.0 / 255.0 / (420.0 * 1e4)) and cam.gain == 1.0
    f = cam.capture(state([1.0, -2.47, -2.0]), [PAD], 0)
    c = f.truth.corners_px[0].mean(axis=0)  # centre of the big marker: its cells are black or white
    patch = f.image[int(c[1]) - 40:int(c[1]) + 40, int(c[0]) - 40:int(c[0]) + 40].astype(float)
    white, black = np.percentile(patch, 95), np.percentile(patch, 5)
    assert white == pytest.approx(WHITE_ALBEDO * 240.0 + 16.0, abs=12.0)
    assert black == pytest.approx(BLACK_ALBEDO * 240.0 + 16.0, abs=10.0)


def test_night_is_too_dark_to_find_a_marker():
    cam = DaylightCamera(MODEL, np.random.default_rng(7), illuminance_lux=0.02)
    assert cam.exposure_s == 0.05 and cam.gain == 8.0  # both at their limits
    f = cam.capture(state([1.0, -2.3, -3.0]), [PAD], 0)
    assert detect(f.image) == {}
    assert abs(float(f.image.mean()) - 16.0) < 2.0  # the black level and read noise, nothing else


def test_motion_blur_smears_the_frame_along_the_motion():
    sharp = DaylightCamera(MODEL, np.random.default_rng(8), illuminance_lux=300.0, motion_blur=False)
    blurred = DaylightCamera(MODEL, np.random.default_rng(8), illuminance_lux=300.0, motion_blur=True)
    st = state([1.0, -2.3, -3.0], v=(0.0, 3.0, 0.0))  # 3 m/s east over a 33 ms exposure: 28 px along image x
    fa, fb = sharp.capture(st, [PAD], 0), blurred.capture(st, [PAD], 0)
    (u0, v0), (u1, v1) = fa.truth.corners_px[0].min(axis=0).astype(int), fa.truth.corners_px[0].max(axis=0).astype(int)
    # The big marker's cell edges, the pixel noise averaged down (5×5 box) so that the edges dominate the gradients.
    a, b = (cv2.blur(f.image, (5, 5))[v0:v1, u0:u1].astype(float) for f in (fa, fb))
    gx = lambda im: np.abs(np.diff(im, axis=1)).mean()  # noqa: E731
    gy = lambda im: np.abs(np.diff(im, axis=0)).mean()  # noqa: E731
    assert gx(b) < 0.75 * gx(a)  # smeared along x (the 28 px smear leaves the edges across it sharp)
    assert gx(b) / gy(b) < 0.8 * gx(a) / gy(a)  # more along x than along y


def test_lens_map_interpolation_errs_by_hundredths_of_a_pixel():
    # The marker texels of a box, from lens samples every LENS_STEP px, against every pixel undistorted exactly.
    cam = DaylightCamera(MODEL, np.random.default_rng(0))
    K = MODEL.K
    # a marker 1.5 m below, tilted: pinhole corners of a 300 px quadrilateral, texture of 40 texels
    uv = np.array([[300.0, 200.0], [610.0, 215.0], [590.0, 520.0], [310.0, 500.0]], np.float32)
    n = 40
    src = np.array([[0, 0], [n, 0], [n, n], [0, n]], np.float32) - 0.5
    Hm = cv2.getPerspectiveTransform(uv, src)
    # the middle of the frame, and the whole frame (its corners bend the most): measured 0.006 and 0.031 px
    for (a0, a1, b0, b1), bound in (((280, 640, 180, 540), 0.01), ((0, 1024, 0, 768), 0.035)):
        got = cam._texel_map(Hm, a0, a1, b0, b1)
        assert got.shape == (b1 - b0, a1 - a0, 2)
        u, v = np.meshgrid(np.arange(a0, a1, dtype=float), np.arange(b0, b1, dtype=float))
        pin = cv2.undistortPoints(np.stack([u, v], -1).reshape(-1, 1, 2), K, MODEL.dist, P=K).reshape(got.shape)
        # each interpolated texel back to the pinhole image, against each pixel undistorted exactly (px)
        back = cv2.perspectiveTransform(got.reshape(-1, 1, 2).astype(float), np.linalg.inv(Hm)).reshape(got.shape)
        assert np.max(np.hypot(*(back - pin).transpose(2, 0, 1))) < bound  # σ_c ≥ 0.15 px


def test_ground_repeats_with_its_tile_wherever_the_camera_is():
    # The tile is 512 texels of 4 cm: a frame one tile (20.48 m) further north, or far from the origin where the
    # texture coordinates are shifted back by whole tiles, shows the same ground.
    from landsim.sensors.daylight import GROUND_TEXEL_M, GROUND_TILE

    tile = GROUND_TEXEL_M * GROUND_TILE
    q = np.array([0.999, 0.03, -0.02, 0.01])
    # a camera of the same seed for each frame: the same noise draws, so only the ground can differ
    imgs = [DaylightCamera(MODEL, np.random.default_rng(0), motion_blur=False).capture(
                state([n0, e0, -12.0], q=q / np.linalg.norm(q)), [], 0).image.astype(int)
            for n0, e0 in ((3.0, 1.0), (3.0 + tile, 1.0), (3.0 - 7 * tile, 1.0 + 5 * tile))]
    for im in imgs[1:]:
        assert np.abs(im - imgs[0]).max() <= 1  # equal to the rounding of the warp's fixed-point weights
