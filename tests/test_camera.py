"""Synthetic camera: intrinsics, projection and distortion (against OpenCV), mount, geometric and raster capture."""
from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from scipy.special import erfc

from landsim.core.camera import CameraModel, fit_height_m, tan_half_fov
from landsim.core.frames import R_BC_DOWN
from landsim.core.rotations import euler_to_quat
from landsim.pads.pad import PlacedPad, load_default_pad
from landsim.sensors.camera import ExtraLight, GeometricCamera, RasterCamera
from landsim.vehicle.state import VehicleState


def state(p, rpy=(0.0, 0.0, 0.0), v=(0.0, 0.0, 0.0), t=0.0, omega=(0.0, 0.0, 0.0)) -> VehicleState:
    return VehicleState(t, np.array(p, float), np.array(v, float), euler_to_quat(*rpy), np.array(omega, float),
                        np.zeros(3), False)


@pytest.fixture(scope="module")
def pad() -> PlacedPad:
    return PlacedPad("target", load_default_pad(), np.zeros(3), 0.0)


@pytest.fixture(scope="module")
def cam() -> CameraModel:
    return CameraModel.from_fov(1024, 768, 90.0)


def test_intrinsics_from_fov(cam):
    assert cam.fx == pytest.approx(512.0) and cam.fy == pytest.approx(512.0)  # the LED paper's §6
    assert (cam.cx, cam.cy) == (511.5, 383.5)
    np.testing.assert_allclose(cam.K, [[512, 0, 511.5], [0, 512, 383.5], [0, 0, 1]])
    np.testing.assert_array_equal(cam.R_bc, R_BC_DOWN)
    assert cam.rate_hz == 10.0 and cam.frame_time(7) == pytest.approx(0.7)
    # A point at 45° to the right lands on the right border of the image: u = cx + fx = W − 0.5.
    np.testing.assert_allclose(cam.project(np.array([[1.0, 0.0, 1.0]])), [[1023.5, 383.5]])


def test_fit_height_is_where_the_square_touches_the_frame_edge(cam):
    # 1024×768 at 90°: tan of the half-FOVs 512/512 and 384/512; the smaller one decides.
    assert cam.tan_half_fov == pytest.approx(0.75)
    h = cam.fit_height_m(3.0)  # the default pad: half-extent 2a = 3 m
    assert h == pytest.approx(4.0)
    # At h_fit, a point 3 m off the optical axis along the image's short side lands on the frame's edge, one along
    # the long side inside it.
    uv = cam.project(np.array([[0.0, 3.0, h], [3.0, 0.0, h], [0.0, 3.0, 0.99 * h]]))
    assert uv[0, 1] == pytest.approx(cam.height - 0.5) and uv[1, 0] < cam.width - 0.5 and uv[2, 1] > cam.height - 0.5
    # Linear in the pad's size; a portrait frame or a narrower lens changes the deciding axis or the tangent.
    assert cam.fit_height_m(6.0) == pytest.approx(2 * h)
    assert CameraModel.from_fov(768, 1024, 90.0).fit_height_m(3.0) == pytest.approx(3.0)  # horizontal: tan 45° = 1
    narrow = CameraModel.from_fov(1024, 768, 60.0)
    assert narrow.fit_height_m(3.0) == pytest.approx(3.0 / (0.75 * math.tan(math.radians(30.0))))
    assert fit_height_m(3.0, cam.width, cam.height, cam.fx, cam.fy) == cam.fit_height_m(3.0)
    assert tan_half_fov(cam.width, cam.height, cam.fx, cam.fy) == cam.tan_half_fov


def test_projection_matches_opencv_with_distortion():
    dist = np.array([-0.12, 0.03, 0.001, -0.002, 0.004])
    cam = CameraModel(800, 600, 450.0, 455.0, 401.0, 298.0, dist=dist)
    rng = np.random.default_rng(1)
    p_c = np.column_stack([rng.uniform(-2, 2, 50), rng.uniform(-1.5, 1.5, 50), rng.uniform(3, 20, 50)])
    ref, _ = cv2.projectPoints(p_c, np.zeros(3), np.zeros(3), cam.K, dist)
    np.testing.assert_allclose(cam.project(p_c), ref.reshape(-1, 2), atol=1e-6)
    ideal = CameraModel(800, 600, 450.0, 455.0, 401.0, 298.0).project(p_c)
    np.testing.assert_allclose(cam.undistort_px(cam.project(p_c)), ideal, atol=1e-3)
    assert np.all(np.isnan(cam.project(np.array([[0.0, 0.0, -1.0]]))))


def test_mount_and_lever_arm(cam):
    # Level, heading north, 20 m up: the camera looks straight down and image-up points north.
    s = state([0.0, 0.0, -20.0])
    R_w_c, p_w_c = cam.camera_pose(s.R_wb, s.p_w)
    np.testing.assert_allclose(R_w_c @ [0, 0, 1], [0, 0, 1], atol=1e-15)  # optical axis = down
    np.testing.assert_allclose(R_w_c @ [0, -1, 0], [1, 0, 0], atol=1e-15)  # image up = north
    np.testing.assert_allclose(R_w_c @ [1, 0, 0], [0, 1, 0], atol=1e-15)  # image right = east
    px = cam.project(cam.world_to_camera(R_w_c, p_w_c, np.array([[5.0, 0.0, 0.0], [0.0, 5.0, 0.0]])))
    np.testing.assert_allclose(px, [[511.5, 383.5 - 512 * 5 / 20], [511.5 + 512 * 5 / 20, 383.5]])
    # Lever arm 0.2 m forward with a 90° heading: the camera sits 0.2 m east of the body reference point.
    cam2 = CameraModel.from_fov(lever_b=np.array([0.2, 0.0, 0.0]))
    _, p = cam2.camera_pose(*_pose(state([0.0, 0.0, -20.0], rpy=(0.0, 0.0, math.pi / 2))))
    np.testing.assert_allclose(p, [0.0, 0.2, -20.0], atol=1e-12)


def test_geometric_noise_dropout_spurious(cam, pad):
    s = state([0.0, 0.0, -15.0], t=0.1)  # all three active markers lit at t = 0.1 s
    g = GeometricCamera(cam, np.random.default_rng(2), sigma_px=0.5)
    errs = []
    for k in range(200):
        f = g.capture(s, [pad], k)
        assert len(f.points_px) == 10 and f.image is None
        errs.append(f.points_px - f.truth.px)
    e = np.concatenate(errs)
    # 4000 samples per axis: the sample σ has a relative standard error 1/sqrt(2·4000) = 1.1 %; allow 4 of them.
    np.testing.assert_allclose(e.std(axis=0), 0.5, rtol=0.045)
    np.testing.assert_allclose(e.mean(axis=0), 0.0, atol=4 * 0.5 / math.sqrt(len(e)))
    g = GeometricCamera(cam, np.random.default_rng(3), dropout=0.2, spurious_rate=3.0)
    n_pad = n_sp = 0
    for k in range(300):
        f = g.capture(s, [pad], k)
        n_pad += int(np.sum(f.truth.marker >= 0))
        n_sp += int(np.sum(f.truth.pad == -1))
        assert np.all(np.isnan(f.truth.px[f.truth.pad == -1]))
    # Binomial(3000, 0.8) kept markers and Poisson(900) spurious points, each within 4 σ.
    assert abs(n_pad - 2400) <= 4 * math.sqrt(3000 * 0.8 * 0.2)
    assert abs(n_sp - 900) <= 4 * math.sqrt(900)


def test_geometric_blinking_and_disc_visibility(cam, pad):
    m = pad.model
    g = GeometricCamera(cam, np.random.default_rng(4))
    # t = 0.4 s: X (2 Hz, on for 0.3 s of 0.5 s) is off, Y (1 Hz, 70 %) and Z (0.5 Hz, 75 %) are on.
    f = g.capture(state([0.0, 0.0, -15.0], t=0.4), [pad], 4)
    seen = {m.names[i] for i in f.truth.marker}
    assert seen == set(m.names) - {"X"}
    # Put marker E's centre a quarter disc radius inside the right border: the disc sticks out, so it is lost.
    h = 10.0
    r = cam.disc_radius_px(m.led_diameter_m[0], h)
    e_east = m.pts_l[m.index("E"), 1]
    for inside, expect in ((0.25 * r, False), (1.5 * r, True)):
        u_target = cam.width - 0.5 - inside
        x_cam = (u_target - cam.cx) / cam.fx * h  # camera x = east offset of E from the camera
        s = state([0.0, e_east - x_cam, -h], t=0.1)
        f = g.capture(s, [pad], 1)
        assert (m.index("E") in f.truth.marker.tolist()) is expect


def test_raster_spots_where_projected(cam, pad):
    rc = RasterCamera(cam, np.random.default_rng(5))
    f = rc.capture(state([1.0, -0.5, -12.0], rpy=(0.05, -0.03, 0.4), t=0.1), [pad], 1)
    img = f.image
    assert img.shape == (768, 1024) and img.dtype == np.uint8 and f.points_px is None
    # Background: the dark level with read noise (a far corner holds no light).
    corner = img[:100, :100].astype(float)
    assert corner.mean() == pytest.approx(rc.dark_dn, abs=0.2)
    assert corner.std() == pytest.approx(rc.read_noise_dn, rel=0.15)
    for k in np.flatnonzero(f.truth.visible):
        u, v = f.truth.px[k]
        patch = img[int(v) - 12:int(v) + 13, int(u) - 12:int(u) + 13].astype(float)
        jj, ii = np.unravel_index(np.argmax(patch), patch.shape)
        # The brightest pixel is within the spot's disc (radius ≤ 4 px here) of the projected centre.
        assert math.hypot(ii - 12 + int(u) - u, jj - 12 + int(v) - v) <= 4.0
        assert patch.max() > rc.noise_threshold_dn


def test_raster_photometry_and_saturation(cam, pad):
    rc = RasterCamera(cam, np.random.default_rng(6), flux_dn_at_30m=300.0)
    d = pad.model.center

    def flux(h):
        f = rc.capture(state([0.0, 0.0, -h], t=0.1), [pad], 0)
        u, v = f.truth.px[d]
        patch = img_patch(f.image, u, v, 15)
        return patch.sum() - rc.dark_dn * patch.size, f

    f20, _ = flux(20.0)
    f40, _ = flux(40.0)
    # Inverse-square law: 300·(30/20)² = 675 DN at 20 m and 168.75 DN at 40 m. The sum over a 31×31 patch has
    # read-noise σ = 1.5·31 ≈ 47 DN and shot noise ≤ sqrt(675/4) ≈ 13 DN; allow 4 σ.
    assert f20 == pytest.approx(675.0, abs=4 * 49)
    assert f40 == pytest.approx(168.75, abs=4 * 49)
    bright = RasterCamera(cam, np.random.default_rng(6))
    f = bright.capture(state([0.0, 0.0, -4.0], t=0.1), [pad], 0)
    u, v = f.truth.px[d]
    assert img_patch(f.image, u, v, 2).min() == 255  # a lit LED at 4 m saturates its disc


def img_patch(img, u, v, half):
    iu, iv = int(round(u)), int(round(v))
    return img[iv - half:iv + half + 1, iu - half:iu + half + 1].astype(float)


def test_raster_motion_blur_and_extra_lights(cam, pad):
    # 20 m/s east at 10 m height with a 20 ms exposure: the pad slides 512·20·0.02/10 = 20.5 px along u (image
    # right is east) during the exposure, and not at all along v.
    model = CameraModel.from_fov(exposure_s=0.02)
    s = state([0.0, 0.0, -10.0], v=(0.0, 20.0, 0.0), t=0.11)
    sharp = RasterCamera(model, np.random.default_rng(7)).capture(s, [pad], 1)
    blur = RasterCamera(model, np.random.default_rng(7), motion_blur=True).capture(s, [pad], 1)
    u, v = sharp.truth.px[pad.model.center]

    def spread(img):
        p = img_patch(img, u, v, 20) - 6.0
        p[p < 10] = 0
        ys, xs = np.mgrid[-20:21, -20:21]
        w = p / p.sum()
        return math.sqrt((w * xs**2).sum() - (w * xs).sum() ** 2), math.sqrt((w * ys**2).sum() - (w * ys).sum() ** 2)

    sx0, sy0 = spread(sharp.image)
    sx1, sy1 = spread(blur.image)
    # A uniform smear of length L adds L²/12 to the variance along it: sqrt(20.5²/12) ≈ 5.9 px.
    assert sx1**2 - sx0**2 == pytest.approx(20.5**2 / 12, rel=0.25)
    assert sy1 == pytest.approx(sy0, abs=0.5)
    # The same smear from an explicit end-of-exposure state (0.2 m east of the mid-exposure position).
    end = state([0.0, 0.2, -10.0], v=(0.0, 20.0, 0.0), t=0.12)
    blur_end = RasterCamera(model, np.random.default_rng(7), motion_blur=True).capture(s, [pad], 1, state_end=end)
    sx2, _ = spread(blur_end.image)
    assert sx2 == pytest.approx(sx1, rel=0.05)
    lamp = ExtraLight(np.array([6.0, 6.0, -4.0]), diameter_m=0.4, intensity=3.0)
    f = RasterCamera(cam, np.random.default_rng(8), extra_lights=[lamp]).capture(state([0, 0, -20.0]), [pad], 0)
    k = np.flatnonzero(f.truth.extra)[0]
    assert f.truth.pad[k] == -1
    lu, lv = f.truth.px[k]
    assert img_patch(f.image, lu, lv, 1).mean() > 100


@pytest.mark.parametrize("r_px, blur_px", [(1.4, 0.0), (3.7, 6.0), (40.0, 12.0)])
def test_raster_spot_is_the_psf_blurred_disc_swept_along_its_path(cam, r_px, blur_px):
    # The renderer evaluates erfc((ρ − r)/(√2 s)) from a table and only in the band around the path's disc edges;
    # without shot noise its spot must equal the profile summed over the sub-samples everywhere in the window,
    # normalised to the flux, to the DN rounding.
    rc = RasterCamera(cam, np.random.default_rng(3), gain_e_per_dn=1e15)
    s = rc.psf_sigma_px
    n_sub = max(1, int(blur_px) + 1)
    frac = (np.arange(n_sub) + 0.5) / n_sub - 0.5
    centres = np.stack([300.3 + blur_px * frac, 200.6 + 0.4 * blur_px * frac], axis=1)[:, None, :]  # (n_sub, 1, 2)
    flux = 60.0 * (math.pi * (r_px + 1.0) ** 2 + 2.0 * (r_px + 1.0) * blur_px)  # a plateau of 60–200 DN: unsaturated
    img = np.zeros((cam.height, cam.width), np.uint8)
    rc._draw_spots(img, centres, np.array([r_px]), np.array([flux]))
    half = r_px + 4.0 * s + 1.0
    cu, cv = centres[:, 0, 0], centres[:, 0, 1]
    u0, u1 = math.floor(cu.min() - half), math.ceil(cu.max() + half) + 1
    v0, v1 = math.floor(cv.min() - half), math.ceil(cv.max() + half) + 1
    uu, vv = np.meshgrid(np.arange(u0, u1), np.arange(v0, v1))
    rho = np.hypot(uu[None] - cu[:, None, None], vv[None] - cv[:, None, None])
    ref = erfc((rho - r_px) / (math.sqrt(2.0) * s)).sum(axis=0)
    ref *= flux / ref.sum()
    assert ref.max() < 250.0
    got = img[v0:v1, u0:u1].astype(float)
    assert np.abs(got - np.rint(ref)).max() <= 1.0
    assert np.count_nonzero(got != np.rint(ref)) <= 0.002 * got.size + 1  # only values at a rounding edge differ
    assert img.sum() == got.sum()  # nothing outside the window


def test_raster_deterministic(cam, pad):
    s = state([0.0, 0.0, -10.0], t=0.1)
    a = RasterCamera(cam, np.random.default_rng(9)).capture(s, [pad], 0).image
    b = RasterCamera(cam, np.random.default_rng(9)).capture(s, [pad], 0).image
    c = RasterCamera(cam, np.random.default_rng(10)).capture(s, [pad], 0).image
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def _pose(s):  # noqa: ANN001, ANN202
    """(R_wb, p_w) of a vehicle state."""
    return s.R_wb, s.p_w
