"""The daylight raster camera: ArUco markers rendered in perspective on a ground texture (the ArUco paper's setting).

What a frame is made of, in order (docs/daylight_camera.md gives the numbers and why):

1. **Geometry.** The pinhole camera of `landsim.core.camera.CameraModel` at the vehicle's mid-exposure pose. The ground
   plane z = 0 maps to the image by the homography ``H = K [r₁ r₂ t]`` (``r`` the columns of the world→camera
   rotation, ``t`` the world origin in the camera frame).
2. **Ground.** A seeded, tileable albedo texture (soil and grass: smooth noise, albedo 0.08–0.35, 4 cm texels) drawn
   through that homography at a quarter of the resolution and scaled up: it is low-frequency by construction, so the
   quarter-resolution draw loses nothing a marker detector could use, and costs a sixteenth. The tile is stored
   repeated and each frame is drawn from its middle (`GROUND_REPEAT`).
3. **Markers.** Each marker of each fiducial pad is ``cv2.aruco.generateImageMarker`` (black border of one cell) on a
   white quiet zone of one cell, drawn through the lens (sampled every `LENS_STEP` px) and the homography of its four
   outer corners into its own bounding box only (``BORDER_TRANSPARENT`` composites it on the ground). The marker texture is taken from a pyramid at the level whose
   cells are 1–2 texels per image pixel, so a distant marker is averaged, not point-sampled. Printed albedo: white
   0.85, black 0.04. An optics blur (Gaussian, σ ``psf_sigma_px``) softens the marker's box.
4. **Motion blur.** The image motion of the frame centre over the exposure, from the vehicle's velocity and body
   rates (constant over the exposure), smears the marker boxes along a line when it exceeds half a pixel, and the
   ground at its quarter resolution when it exceeds two of those pixels.
5. **Exposure.** An auto-exposure puts a perfect white reflector at ``ae_target_dn``: exposure time first (up to
   ``max_exposure_s``), then analogue gain (up to ``max_gain``). Electrons per pixel ``q · E · t · albedo``.
6. **Noise.** Shot noise (Poisson, as a Gaussian of variance N_e), read noise ``read_noise_e``, a black level, 8-bit
   quantisation and clipping. The Gaussian field comes from a bank of pre-drawn frames taken at a random offset.
7. **Lens distortion.** The marker boxes are drawn in distorted pixels through the camera's Brown–Conrady
   coefficients (the lens map is computed once), so the vision stage sees distorted markers as from a real lens.

Truth boundary: `DaylightFrame.truth` (each marker's true corners in distorted pixels) is for scoring, tests and
logging only; the vision stage gets `DaylightFrame.onboard` (pixels and time).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Sequence

import cv2
import numpy as np

from landsim.core.camera import CameraModel
from landsim.core.messages import SensorFrame
from landsim.core.rotations import so3_exp
from landsim.pads.fiducial import FiducialPad
from landsim.pads.pad import PlacedPad
from landsim.vehicle.state import VehicleState

#: Albedo of the printed marker's white and black.
WHITE_ALBEDO = 0.85
BLACK_ALBEDO = 0.04
#: Quiet zone around the black border, in cells (ArUco markers need a light margin to be found).
QUIET_CELLS = 1
#: Ground texture: texel (m) and tile size (texels); the tile repeats.
GROUND_TEXEL_M = 0.04
GROUND_TILE = 512
#: The ground is drawn at 1/GROUND_DOWNSCALE of the frame's resolution, then scaled up.
GROUND_DOWNSCALE = 4
#: The tile is repeated GROUND_REPEAT × GROUND_REPEAT times in the drawn texture, and each frame's texture
#: coordinates are shifted by whole tiles to its middle: OpenCV's warp samples a source pixel ~9× faster inside the
#: image than through its wrap-around border (0.29 against 2.55 ms a frame), and with 4 tiles (82 m) the view's footprint
#: stays inside up to ~50 m above the ground with this camera.
GROUND_REPEAT = 4
#: the next corner of each corner (sides of a quadrilateral)
_NEXT = [1, 2, 3, 0]
#: Marker texture pyramid: cells of 1, 2, 4, … texels up to this.
MAX_CELL_TEXELS = 64
#: Ground (north, east, 1) → ground-texture (col, row, 1): col = east / texel, row = north / texel.
_TEXEL = np.array([[0.0, 1.0 / GROUND_TEXEL_M, 0.0], [1.0 / GROUND_TEXEL_M, 0.0, 0.0], [0.0, 0.0, 1.0]])


#: The ground is scenery, not noise: one texture (from this seed) for every trial and camera.
GROUND_SEED = 2019


@functools.lru_cache(maxsize=2)
def ground_texture(seed: int = GROUND_SEED, n: int = GROUND_TILE) -> np.ndarray:
    """A tileable albedo texture (n×n float32, 0.08–0.35, read-only): three octaves of wrapped, blurred noise."""
    rng = np.random.default_rng(seed)
    tex = np.zeros((n, n), np.float32)
    for sigma, weight in ((24.0, 0.6), (6.0, 0.3), (1.5, 0.1)):
        w = rng.standard_normal((n, n)).astype(np.float32)
        # Wrap-around blur keeps the tile seamless.
        k = int(4 * sigma) | 1
        big = np.pad(w, k, mode="wrap")
        big = cv2.GaussianBlur(big, (0, 0), sigma)
        layer = big[k:k + n, k:k + n]
        tex += weight * layer / max(float(layer.std()), 1e-6)
    tex = np.clip(0.2 + 0.05 * tex, 0.08, 0.35).astype(np.float32)
    tex.setflags(write=False)
    return tex


#: The lens map is sampled every `LENS_STEP` pixels and interpolated in between (bilinear): the map from distorted
#: pixels to marker texels is smooth (a homography after the distortion), and the interpolation errs by 0.006 px in
#: the middle of the frame and 0.03 px at its corners (tests/test_daylight.py; the corner noise σ_c is ≥ 0.15 px),
#: while mapping every pixel of a frame-sized marker box exactly cost 9 ms.
LENS_STEP = 8


@functools.lru_cache(maxsize=4)
def _pinhole_grid(model_key: tuple) -> np.ndarray:
    """Where distorted pixels lie in the pinhole image, sampled at ``LENS_STEP·j + (LENS_STEP − 1)/2`` for
    j = −1 … ⌈W/LENS_STEP⌉ (one sample beyond each edge, so that every pixel is interpolated, never extrapolated);
    (rows, cols, 2) float32, read-only."""
    W, H, fx, fy, cx, cy, dist = model_key
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    st, o = LENS_STEP, (LENS_STEP - 1) / 2.0
    u, v = np.meshgrid(st * np.arange(-1, W // st + 2) + o, st * np.arange(-1, H // st + 2) + o)
    px = np.stack([u, v], -1)
    if any(dist):
        px = cv2.undistortPoints(px.reshape(-1, 1, 2), K, np.array(dist), P=K).reshape(px.shape)
    out = px.astype(np.float32)
    out.setflags(write=False)
    return out


def marker_pyramid(dictionary: int, marker_id: int) -> list[np.ndarray]:
    """Albedo images (float32) of one marker with its quiet zone, cells of 1, 2, 4, … `MAX_CELL_TEXELS` texels.

    Each is ``(bits + 2 + 2·QUIET_CELLS)`` cells on a side; level k has cells of 2**k texels."""
    d = cv2.aruco.getPredefinedDictionary(dictionary)
    n_cells = d.markerSize + 2  # the black border is one cell
    out = []
    c = 1
    while c <= MAX_CELL_TEXELS:
        img = cv2.aruco.generateImageMarker(d, marker_id, n_cells * c, borderBits=1)
        img = np.pad(img, QUIET_CELLS * c, constant_values=255)
        alb = np.where(img > 127, WHITE_ALBEDO, BLACK_ALBEDO).astype(np.float32)
        out.append(alb)
        c *= 2
    return out


def aruco_dictionary(name: str) -> int:
    """The OpenCV constant of a dictionary name (``"DICT_6X6_250"`` → ``cv2.aruco.DICT_6X6_250``)."""
    return int(getattr(cv2.aruco, name))


@dataclass(frozen=True, eq=False)
class FiducialTruth:
    """Where each marker is in a frame. **For scoring, tests and logging only** — never for the vision stage.

    Attributes:
        pad: index into the ``pads`` passed to ``capture``, per marker row.
        marker_id: the marker's id, per row.
        corners_px: true mid-exposure corners in distorted pixels (M, 4, 2), ArUco order; NaN behind the camera.
        side_px: the marker's mean side in the image (px), per row.
        visible: all four corners inside the frame and in front of the camera, per row.
    """

    pad: np.ndarray
    marker_id: np.ndarray
    corners_px: np.ndarray
    side_px: np.ndarray
    visible: np.ndarray


@dataclass(frozen=True, eq=False)
class DaylightFrame:
    """One rendered daylight frame.

    Attributes:
        t: mid-exposure time (s).
        index: frame number.
        exposure_s: the auto-exposure's exposure time (s).
        gain: the auto-exposure's analogue gain.
        image: greyscale frame (H, W) uint8.
        truth: for scoring, tests and logging only.
    """

    t: float
    index: int
    exposure_s: float
    gain: float
    image: np.ndarray
    truth: FiducialTruth

    @property
    def points_px(self) -> None:
        """A rendered frame carries no point list (as `sensors.camera.CameraFrame` in raster mode)."""
        return None

    def onboard(self) -> SensorFrame:
        """The frame as the vehicle has it: pixels and time only (the truth boundary)."""
        return SensorFrame(self.t, self.index, None, self.image)


class DaylightCamera:
    """Renders daylight frames of fiducial pads (module docstring for the model).

    Args:
        model: camera geometry (the default scenario camera for ArUco pads is a Raspberry Pi camera v2 in its binned
            640×480 full-field mode: 62.2° × 48.8°, 10 fps).
        rng: this camera's own generator (noise bank, frame offsets, the markers' shot noise).
        illuminance_lux: scene illuminance (lx): ~10⁴ overcast day, 10⁵ sun, 0.1 full moon, 10⁻³ moonless night.
        motion_blur: smear the frame with the motion during the exposure.
        q_e_per_lux_s: electrons per pixel per lux-second per unit albedo (sensor sensitivity with the optics).
        full_well_e: electrons at full scale (255 DN) at unity gain.
        read_noise_e: read noise σ (e⁻).
        black_level_dn: the black level (DN).
        max_exposure_s: longest exposure the auto-exposure uses (s).
        max_gain: largest analogue gain.
        ae_target_dn: level (DN) the auto-exposure puts a perfect white reflector at.
        psf_sigma_px: optics blur σ on the markers (px).
        noise_bank: number of pre-drawn Gaussian frames.
    """

    _MARGIN = 32

    def __init__(self, model: CameraModel, rng: np.random.Generator, *, illuminance_lux: float = 10000.0,
                 motion_blur: bool = True, q_e_per_lux_s: float = 420.0, full_well_e: float = 4500.0,
                 read_noise_e: float = 2.5, black_level_dn: float = 16.0, max_exposure_s: float = 0.05,
                 max_gain: float = 8.0, ae_target_dn: float = 240.0, psf_sigma_px: float = 0.6,
                 noise_bank: int = 3) -> None:
        self.model = model
        self.rng = rng
        self.illuminance_lux = float(illuminance_lux)
        self.motion_blur = bool(motion_blur)
        self.read_noise_e = float(read_noise_e)
        self.black_level_dn = float(black_level_dn)
        self.psf_sigma_px = float(psf_sigma_px)
        e_per_dn0 = full_well_e / 255.0
        # Auto-exposure: q E t g / e_dn0 = target (a white reflector of albedo 1 at the target level).
        tg = ae_target_dn * e_per_dn0 / max(q_e_per_lux_s * self.illuminance_lux, 1e-12)
        self.exposure_s = min(tg, max_exposure_s)
        self.gain = float(np.clip(tg / self.exposure_s, 1.0, max_gain))
        #: electrons per pixel per unit albedo, and DN per electron
        self.e_per_albedo = q_e_per_lux_s * self.illuminance_lux * self.exposure_s
        self.dn_per_e = self.gain / e_per_dn0
        self._ground = ground_texture()
        H, W, M = model.height, model.width, self._MARGIN
        # The ground pre-exposed, in DN less the noise offset: DN = albedo · e/albedo · DN/e + black.
        self._noise_offset = int(min(16, self.black_level_dn))
        g_dn = self._ground * np.float32(self.e_per_albedo * self.dn_per_e) + np.float32(self.black_level_dn - self._noise_offset)
        self._ground_dn = np.tile(np.clip(g_dn + 0.5, 0, 255).astype(np.uint8), (GROUND_REPEAT, GROUND_REPEAT))
        # The bank's noise: shot and read noise at the ground's mean albedo, in whole DN (the frame is quantised to DN
        # anyway), offset so that it adds as uint8.
        n_g = float(self._ground.mean()) * self.e_per_albedo
        self.ground_sigma_dn = math.sqrt(n_g + self.read_noise_e ** 2) * self.dn_per_e
        # Stored flat: a frame's field is the contiguous run of H·W values from a random start (the noise is white,
        # so any run is a white field; a contiguous one adds to the frame ~7× faster than a strided window).
        bank = np.rint(rng.standard_normal((noise_bank, (H + M) * W)) * self.ground_sigma_dn) + self._noise_offset
        self._bank = np.clip(bank, 0, 255).astype(np.uint8)
        #: standard-normal frames for the marker boxes' signal-dependent noise
        self._zbank = rng.standard_normal((noise_bank, H + M, W + M), dtype=np.float32)
        self._markers: dict[tuple[str, int], list[np.ndarray]] = {}
        self._geometry: dict[int, _PadGeometry] = {}
        # Where each distorted pixel lies in the pinhole image (the lens), once: full resolution for the marker boxes,
        # and the centres of the 4×4 blocks the ground is drawn at.
        self._pin = _pinhole_grid((W, H, model.fx, model.fy, model.cx, model.cy, tuple(float(d) for d in model.dist)))  # (H, W, 2)
        gs = GROUND_DOWNSCALE
        # ground-draw pixel → full-resolution pixel (block centres line up after the upscale)
        self._small_to_full = np.array([[gs, 0.0, (gs - 1) / 2.0], [0.0, gs, (gs - 1) / 2.0], [0.0, 0.0, 1.0]])

    # -- geometry -----------------------------------------------------------------------------------------------------
    def _pose(self, state: VehicleState, s: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Camera pose (R_w_c, p_w_c) at fraction ``s`` of the exposure from its middle (constant v and ω)."""
        m = self.model
        e = self.exposure_s
        R_wb = state.R_wb @ so3_exp(np.asarray(state.omega_b, float) * e * s) if s else state.R_wb
        p = np.asarray(state.p_w, float) + np.asarray(state.v_w, float) * e * s
        return R_wb @ m.R_bc, p + R_wb @ m.lever_b

    def _ground_h(self, R_w_c: np.ndarray, p_w_c: np.ndarray) -> np.ndarray:
        """Homography ground (north, east, 1) → pinhole pixels: K [r₁ r₂ t] with R_cw = R_w_cᵀ, t = −R_cw p_w_c."""
        R_cw = R_w_c.T
        t = -R_cw @ p_w_c
        return self.model.K @ np.column_stack([R_cw[:, 0], R_cw[:, 1], t])

    def _marker_tex(self, dictionary: str, marker_id: int) -> list[np.ndarray]:
        key = (dictionary, marker_id)
        if key not in self._markers:
            self._markers[key] = marker_pyramid(aruco_dictionary(dictionary), marker_id)
        return self._markers[key]

    # -- rendering ----------------------------------------------------------------------------------------------------
    def capture(self, state: VehicleState, pads: Sequence[PlacedPad], index: int) -> DaylightFrame:
        """Render frame ``index`` with the vehicle at ``state`` (mid-exposure). Pads that are not fiducial pads are
        not drawn (printed markers only).

        Cost: the whole frame is drawn in 8-bit (ground at a quarter of the resolution, scaled up; exposure as one
        scale-and-offset; a pre-drawn noise field at the ground's mean level), and each marker's bounding box in
        float with its exact signal-dependent noise, so that a frame costs a few whole-frame 8-bit passes.
        """
        m = self.model
        H, W = m.height, m.width
        R_w_c, p_w_c = self._pose(state)
        Hg = self._ground_h(R_w_c, p_w_c)
        # Ground: pinhole pixel → ground (north, east) → texel (east, north)/texel, drawn at a quarter of the
        # resolution; the tile wraps. The ground skips the lens distortion: it is a random texture, so its bending is
        # invisible, while the markers below are drawn through the lens exactly.
        gs = GROUND_DOWNSCALE
        blur_k = self._blur_kernel(state, Hg) if self.motion_blur else None
        if abs(R_w_c[2, 2]) < 0.05 or p_w_c[2] >= -1e-3:  # horizon in view or camera at the ground: no ground model
            img = np.full((H, W), int(self._ground_dn.mean()), np.uint8)
        else:
            M = _TEXEL @ np.linalg.inv(Hg) @ self._small_to_full
            # Whole tiles off the texture coordinates so the frame centre falls in the middle of the repeated tiles.
            c = M @ np.array([W / (2.0 * gs), H / (2.0 * gs), 1.0])
            shift = np.round(c[:2] / c[2] / GROUND_TILE) * GROUND_TILE - GROUND_TILE * (GROUND_REPEAT // 2)
            M = np.array([[1.0, 0.0, -shift[0]], [0.0, 1.0, -shift[1]], [0.0, 0.0, 1.0]]) @ M
            small = cv2.warpPerspective(self._ground_dn, M, (W // gs, H // gs),
                                        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_WRAP)
            if blur_k is not None and blur_k.shape[0] >= 2 * gs:
                # The ground's motion blur at its own resolution: the path shrunk by the draw's scale (the ground
                # is smooth at that scale, so blurring before the upscale is the same image).
                small = cv2.filter2D(small, -1, _shrink_kernel(blur_k, gs), borderType=cv2.BORDER_REPLICATE)
            img = cv2.resize(small, (W, H), interpolation=cv2.INTER_LINEAR)
        rows_pad, rows_id, rows_c, rows_side = [], [], [], []
        # (quiet-zone outline in distorted px, its corners in pinhole px (4, 2), marker texture)
        quads: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        for k, pad in enumerate(pads):
            if not isinstance(pad.model, FiducialPad):
                continue
            geo = self._pad_geometry(pad)
            p_c = m.world_to_camera(R_w_c, p_w_c, geo.points_w).reshape(len(geo.ids), _PTS_PER_MARKER, 3)
            z = p_c[..., 2]
            front = np.all(z[:, :8] > 0.05, axis=1)  # corners and quiet-zone corners in front of the camera
            px = m.project(p_c.reshape(-1, 3)).reshape(p_c.shape[0], _PTS_PER_MARKER, 2)
            with np.errstate(divide="ignore", invalid="ignore"):
                uv = p_c[..., :2] / z[..., None] * (m.fx, m.fy) + (m.cx, m.cy)  # pinhole pixels
            # image sides of each marker (px of fx) and of its quiet zone's cells (px), all markers at once
            d4 = (uv[:, _NEXT] - uv[:, :4]) * (1.0, m.fx / m.fy)
            sides = np.hypot(d4[..., 0], d4[..., 1]).mean(axis=1)
            dq = uv[:, [5, 6, 7, 4]] - uv[:, 4:8]
            cells = np.hypot(dq[..., 0], dq[..., 1]).mean(axis=1) / geo.n_cells
            with np.errstate(divide="ignore", invalid="ignore"):
                levels = np.ceil(np.log2(np.maximum(cells, 1e-6)))
            for j, mid in enumerate(geo.ids):
                rows_pad.append(k)
                rows_id.append(mid)
                rows_c.append(px[j, :4])
                if not front[j]:
                    rows_side.append(math.nan)
                    continue
                rows_side.append(float(sides[j]))
                pyr = geo.pyramids[j]
                level = int(min(max(levels[j], 0), len(pyr) - 1))
                # The box is drawn in distorted pixels: its extent is that of the distorted quiet-zone outline (its
                # edges sampled, as distortion bends them).
                quads.append((px[j, 8:], uv[j, 4:8], pyr[level]))
        # The ground-level noise (its offset is taken off the pre-exposed ground).
        ground = img  # the noise-free ground (DN less the noise offset), for the marker boxes' margins
        img = cv2.add(img, self._noise_field(H, W))
        # DN (less the offset) → albedo, for the boxes: albedo = (DN − black + offset) / (e/albedo · DN/e)
        k_dn = self.e_per_albedo * self.dn_per_e
        # Marker boxes (overlapping ones merged): composite in float and expose with the exact shot noise.
        pad_px = 2 + (0 if blur_k is None else blur_k.shape[0] // 2)
        for (a0, a1, b0, b1), group in _boxes(quads, pad_px, W, H):
            # Ground around the markers: the frame's own (a quiet zone covers the ground inside the box's quads).
            roi = ground[b0:b1, a0:a1].astype(np.float32)
            roi -= np.float32(self.black_level_dn - self._noise_offset)
            roi *= np.float32(1.0 / max(k_dn, 1e-12))
            for outline, uv, tex in group:
                # Each marker is drawn into its own outline's box only (a merged box can be most of the frame).
                x0, y0 = (max(int(math.floor(v)) - 1, lo) for v, lo in zip(outline.min(axis=0), (a0, b0)))
                x1, y1 = (min(int(math.ceil(v)) + 2, hi) for v, hi in zip(outline.max(axis=0), (a1, b1)))
                if x1 <= x0 or y1 <= y0:
                    continue
                n = tex.shape[0]
                src = np.array([[0, 0], [n, 0], [n, n], [0, n]], np.float32) - 0.5  # texel edges, TL TR BR BL
                Hm = cv2.getPerspectiveTransform(uv.astype(np.float32), src)  # pinhole → texel
                sub = roi[y0 - b0:y1 - b0, x0 - a0:x1 - a0].copy()
                cv2.remap(tex, self._texel_map(Hm, x0, x1, y0, y1), None, cv2.INTER_LINEAR, dst=sub,
                          borderMode=cv2.BORDER_TRANSPARENT)
                roi[y0 - b0:y1 - b0, x0 - a0:x1 - a0] = sub
            if self.psf_sigma_px > 0:
                roi = cv2.GaussianBlur(roi, (0, 0), self.psf_sigma_px)
            if blur_k is not None:
                roi = cv2.filter2D(roi, -1, blur_k, borderType=cv2.BORDER_REPLICATE)
            img[b0:b1, a0:a1] = self._expose(roi)
        corners = np.array(rows_c, float).reshape(-1, 4, 2)
        with np.errstate(invalid="ignore"):
            vis = (np.all(np.isfinite(corners), axis=(1, 2)) & np.all(corners[..., 0] >= -0.5, axis=1)
                   & np.all(corners[..., 0] <= W - 0.5, axis=1) & np.all(corners[..., 1] >= -0.5, axis=1)
                   & np.all(corners[..., 1] <= H - 0.5, axis=1))
        truth = FiducialTruth(np.array(rows_pad, int), np.array(rows_id, int), corners, np.array(rows_side, float), vis)
        return DaylightFrame(state.t, index, self.exposure_s, self.gain, img, truth)

    def _texel_map(self, Hm: np.ndarray, a0: int, a1: int, b0: int, b1: int) -> np.ndarray:
        """Marker texel (x, y) of each distorted pixel of the box [a0, a1) × [b0, b1), (b1−b0, a1−a0, 2) float32:
        the lens samples around the box through the homography ``Hm`` (pinhole px → texel), interpolated."""
        st = LENS_STEP
        # sample j sits at pixel st·j + (st − 1)/2, array index j + 1
        j0, j1 = (a0 - st // 2) // st, (a1 - 1 - st // 2) // st + 1
        i0, i1 = (b0 - st // 2) // st, (b1 - 1 - st // 2) // st + 1
        txy = cv2.perspectiveTransform(self._pin[i0 + 1:i1 + 2, j0 + 1:j1 + 2], Hm)
        # resize puts sample s at pixel st·s + (st − 1)/2 of its output: the same spacing, from pixel st·j0
        txy = cv2.resize(txy, (st * (j1 - j0 + 1), st * (i1 - i0 + 1)), interpolation=cv2.INTER_LINEAR)
        return txy[b0 - st * i0:b1 - st * i0, a0 - st * j0:a1 - st * j0]

    def _pad_geometry(self, pad: PlacedPad) -> _PadGeometry:
        """The pad's drawing points in the world frame, and its markers' texture pyramids (once per placed pad)."""
        key = id(pad)
        geo = self._geometry.get(key)
        if geo is None or geo.pad is not pad:
            fp = pad.model
            bits = cv2.aruco.getPredefinedDictionary(aruco_dictionary(fp.dictionary)).markerSize
            n_cells = bits + 2 + 2 * QUIET_CELLS
            s_ = np.linspace(0.0, 1.0, 5)[:, None]
            pts = []
            for i, mk in enumerate(fp.markers):
                c_l = np.array([mk.center_l[0], mk.center_l[1], 0.0])
                corners = fp.corners_l(i)
                outer = c_l + (corners - c_l) * (n_cells / (bits + 2))
                edge = np.concatenate([outer[k] + s_ * (outer[(k + 1) % 4] - outer[k]) for k in range(4)])
                pts.append(np.concatenate([corners, outer, edge]))
            pts_w = np.asarray(pad.p_w, float) + np.concatenate(pts) @ pad.R_w_l.T
            geo = _PadGeometry(pad, tuple(mk.id for mk in fp.markers), pts_w, n_cells,
                               tuple(self._marker_tex(fp.dictionary, mk.id) for mk in fp.markers))
            self._geometry[key] = geo
        return geo

    def _blur_kernel(self, state: VehicleState, Hg: np.ndarray) -> np.ndarray | None:
        """Linear motion-blur kernel: the path of the ground point under the frame centre over the exposure, or None
        below half a pixel."""
        m = self.model
        # A bound first: over the exposure the image moves by at most e · fx · (|v| / height + 1.6 |ω|) (1.6 covers
        # the corners of a 62° × 49° view); most frames stay far below half a pixel.
        height = -float(state.p_w[2])
        v, w = np.asarray(state.v_w, float), np.asarray(state.omega_b, float)
        if height > 0.5 and self.exposure_s * m.fx * (math.sqrt(v @ v) / (0.9 * height) + 1.6 * math.sqrt(w @ w)) < 0.5:
            return None
        Ra, pa = self._pose(state, -0.5)
        Rb, pb = self._pose(state, 0.5)
        g = np.linalg.solve(Hg, np.array([m.cx, m.cy, 1.0]))  # ground point under the centre
        ua = self._ground_h(Ra, pa) @ g
        ub = self._ground_h(Rb, pb) @ g
        if ua[2] <= 0 or ub[2] <= 0:
            return None
        d = ub[:2] / ub[2] - ua[:2] / ua[2]
        L = float(np.hypot(*d))
        if not L > 0.5:
            return None
        n = int(min(math.ceil(L), 63)) | 1
        k = np.zeros((n, n), np.float32)
        half = (n - 1) / 2.0
        scale = min(1.0, (n - 1) / L)
        for s in np.linspace(-0.5, 0.5, max(int(math.ceil(L * 2)), 2)):
            k[int(round(half + s * d[1] * scale)), int(round(half + s * d[0] * scale))] += 1.0
        return k / k.sum()

    def _noise_field(self, H: int, W: int) -> np.ndarray:
        """The whole frame's noise (uint8 DN plus the offset): the shot and read noise at the ground's mean albedo,
        from the bank at a random offset."""
        k = int(self.rng.integers(len(self._bank)))
        o = int(self.rng.integers(0, self._bank.shape[1] - H * W + 1))
        return self._bank[k, o:o + H * W].reshape(H, W)

    def _expose(self, alb: np.ndarray) -> np.ndarray:
        """Albedo box (float32) → uint8 DN with the exact noise: N = e/albedo · albedo electrons,
        DN = g/e_dn0 · (N + √(N + σ_r²) z) + black, z from the standard-normal bank at a random offset."""
        h, w = alb.shape
        Mg = self._MARGIN
        k = int(self.rng.integers(len(self._zbank)))
        dy, dx = (int(v) for v in self.rng.integers(0, Mg, 2))
        z = self._zbank[k, dy:dy + h, dx:dx + w]
        n_e = cv2.multiply(alb, self.e_per_albedo)
        sig = cv2.sqrt(cv2.add(n_e, self.read_noise_e ** 2))
        dn = cv2.add(n_e, cv2.multiply(sig, z))
        return cv2.convertScaleAbs(dn, alpha=self.dn_per_e, beta=self.black_level_dn)

    def marker_side_px(self, side_m: float, height_m: float) -> float:
        """Image side (px) of a marker of ``side_m`` seen straight down from ``height_m`` (m): fx·s/h."""
        return self.model.fx * side_m / height_m


#: Drawing points per marker: its 4 corners, its quiet zone's 4 corners, and 5 points along each quiet-zone edge.
_PTS_PER_MARKER = 28


@dataclass(frozen=True, eq=False)
class _PadGeometry:
    """A placed fiducial pad's drawing points (world frame, (markers · `_PTS_PER_MARKER`, 3) m), ids and textures."""

    pad: PlacedPad
    ids: tuple[int, ...]
    points_w: np.ndarray
    n_cells: int
    pyramids: tuple[list[np.ndarray], ...]


def _shrink_kernel(k: np.ndarray, f: int) -> np.ndarray:
    """A blur kernel (n×n) for an image ``f`` times smaller: its taps summed over f×f blocks, odd-sized."""
    n = k.shape[0]
    m = ((n + f - 1) // f) | 1
    big = np.zeros((m * f, m * f), np.float32)
    o = (m * f - n) // 2
    big[o:o + n, o:o + n] = k
    out = big.reshape(m, f, m, f).sum(axis=(1, 3))
    return out / out.sum()


def _boxes(quads: list[tuple[np.ndarray, np.ndarray, np.ndarray]], pad_px: int, W: int, H: int
           ) -> list[tuple[tuple[int, int, int, int], list[tuple[np.ndarray, np.ndarray, np.ndarray]]]]:
    """Bounding boxes (u0, u1, v0, v1) of the marker quads, widened by ``pad_px`` and clipped to the frame, with
    overlapping boxes merged (so that one marker's box never paints ground over another marker)."""
    items = []
    for q in quads:
        outline = q[0]
        if not np.all(np.isfinite(outline)):
            continue
        u0, v0 = (int(math.floor(x)) - pad_px for x in outline.min(axis=0))
        u1, v1 = (int(math.ceil(x)) + 1 + pad_px for x in outline.max(axis=0))
        box = (max(u0, 0), min(u1, W), max(v0, 0), min(v1, H))
        if box[1] > box[0] and box[3] > box[2]:
            items.append([box, [q]])
    merged = True
    while merged:
        merged = False
        for i in range(len(items)):
            for j in range(i + 1, len(items)):
                (a0, a1, b0, b1), (c0, c1, d0, d1) = items[i][0], items[j][0]
                if a0 < c1 and c0 < a1 and b0 < d1 and d0 < b1:
                    items[i] = [(min(a0, c0), max(a1, c1), min(b0, d0), max(b1, d1)), items[i][1] + items[j][1]]
                    del items[j]
                    merged = True
                    break
            if merged:
                break
    return [(tuple(b), g) for b, g in items]
