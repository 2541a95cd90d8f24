"""Synthetic camera (the LED paper's §6, LED paper §2.2, 6.1.2): pinhole model, geometric and raster capture.

Pixel convention (OpenCV): the centre of pixel (row j, column i) is at (u, v) = (i, j); the image spans
[−0.5, W − 0.5] × [−0.5, H − 0.5]. ``CameraModel.from_fov`` puts the principal point at the exact image centre
((W − 1)/2, (H − 1)/2) and sets fx = (W/2)/tan(HFOV/2) (1024 px, 90° ⇒ 512 px), square pixels.

Timing: frame ``index`` is exposed over [t − e/2, t + e/2] with t = ``index / rate_hz`` (mid-exposure time) and
e = ``exposure_s``. :meth:`GeometricCamera.capture` and :meth:`RasterCamera.capture` take the vehicle state at the
mid-exposure time t; motion blur extrapolates the pose over the exposure from the state's velocity and body rates
(or interpolates towards an explicit ``state_end``).

Truth boundary: :class:`CameraFrame.truth` says which pad/marker each point came from. It is for scoring and
logging only; the estimator must read ``points_px`` / ``image`` and nothing else.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
from scipy.special import erfc

from landsim.core.camera import CameraModel
from landsim.core.messages import SensorFrame
from landsim.core.rotations import skew
from landsim.pads.pad import BlinkCode, PlacedPad, blink_on_fraction
from landsim.vehicle.state import VehicleState


@dataclass(frozen=True, eq=False)
class FrameTruth:
    """Where each light in a frame came from. **For scoring and logging only** — never for the estimator.

    Attributes:
        pad: index into the ``pads`` passed to ``capture`` per row, −1 for a spurious point or an extra light.
        marker: marker index within that pad, or the extra-light index when ``pad == −1`` and ``extra``; −1 for a
            spurious point.
        px: true (noise-free, distorted) mid-exposure pixel position per row, shape (M, 2); NaN for spurious.
        lit_fraction: fraction of the exposure the light was on, shape (M,).
        visible: whole disc inside the frame, shape (M,).
        extra: row is an extra light (street lamp, reflection), shape (M,).
    """

    pad: np.ndarray
    marker: np.ndarray
    px: np.ndarray
    lit_fraction: np.ndarray
    visible: np.ndarray
    extra: np.ndarray


@dataclass(frozen=True, eq=False)
class CameraFrame:
    """One captured frame.

    Attributes:
        t: mid-exposure time (s).
        index: frame number.
        exposure_s: exposure time (s).
        points_px: geometric mode: the noisy marker centres (N, 2) in distorted pixels, shuffled; raster mode: None
            (run ``vision.blobs.detect_blobs`` on ``image``).
        image: raster mode: greyscale frame (H, W) uint8; geometric mode: None.
        truth: for scoring and logging only. Geometric mode: one row per row of ``points_px``. Raster mode: one row
            per light (every marker of every pad, then every extra light), whether or not it is in the frame or lit.
    """

    t: float
    index: int
    exposure_s: float
    points_px: np.ndarray | None
    image: np.ndarray | None
    truth: FrameTruth

    def onboard(self) -> SensorFrame:
        """The frame as the vehicle has it: pixels and time only (the truth boundary)."""
        return SensorFrame(self.t, self.index, self.points_px, self.image)


@dataclass(frozen=True, eq=False)
class ExtraLight:
    """A light that is not a pad marker (street lamp, reflection, another vehicle).

    Attributes:
        p_w: position in world NED (m), shape (3,).
        diameter_m: physical diameter (m).
        intensity: relative radiant intensity (1.0 = a nominal pad LED).
        blink: optional blink code (None = steady).
    """

    p_w: np.ndarray
    diameter_m: float = 0.3
    intensity: float = 1.0
    blink: BlinkCode | None = None


#: The pixel of a spurious point's truth (1, 2): none.
_NAN2 = np.full((1, 2), np.nan)
_NAN2.flags.writeable = False

#: A hook on the pads' LEDs (the fault injector's `landsim.faults.injector.FaultInjector.lights`): given the exposure
#: [t0, t1] (s), each light row's pad and marker index and its nominal lit fraction and relative intensity, it returns
#: the lit fraction and intensity the LEDs really have. The index and intensity arrays it is given are read-only
#: (the camera's, shared by its frames): it returns new ones.
LightHook = Callable[[float, float, np.ndarray, np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]

#: Geometric capture: the smallest relative flux I·(30 m / range)² at which a light is reported. A nominal LED
#: (I = 1) stays visible to 210 m, beyond any landing's range; a dimmed one (I = 0.01) to 21 m.
GEOMETRIC_MIN_FLUX = 0.02


def _exposure(model: CameraModel, state: VehicleState) -> tuple[float, float]:
    e = model.exposure_s
    return state.t - e / 2.0, state.t + e / 2.0


@dataclass(frozen=True, eq=False)
class _StaticLights:
    """What every frame needs of a sequence of pads that does not change from frame to frame (M markers in all,
    pad by pad): the markers' world points (M, 3) m, pad index (M,), marker index (M,), LED diameter (M,) m and
    relative intensity (M,); and the pads' placements it was built from (``key``), to notice a pad moved in place.
    Every array is read-only (shared by the frames)."""

    key: tuple
    pw: np.ndarray
    pi: np.ndarray
    mi: np.ndarray
    dia: np.ndarray
    inten: np.ndarray


def _placement(pads: Sequence[PlacedPad]) -> tuple:
    """The placements of ``pads``: per pad its model (compared by identity; its arrays are read-only), position bytes
    and yaw. Equal tuples give equal marker positions, diameters and intensities."""
    return tuple((p.model, np.asarray(p.p_w, float).tobytes(), float(p.yaw)) for p in pads)


def _static_lights(pads: Sequence[PlacedPad], last: _StaticLights | None) -> _StaticLights:
    """The static stack of every marker of ``pads`` (`_StaticLights`): ``last`` when it was built from the same
    placements, else stacked anew. A camera keeps its last one: the pads are the same frame after frame, and only
    their lit fractions change."""
    key = _placement(pads)
    if last is not None and last.key == key:
        return last
    if not pads:
        z = np.zeros(0)
        arrs = (np.zeros((0, 3)), z.astype(int), z.astype(int), z, z)
    else:
        arrs = (np.concatenate([pad.markers_w() for pad in pads]),
                np.concatenate([np.full(pad.model.n_markers, k) for k, pad in enumerate(pads)]),
                np.concatenate([np.arange(pad.model.n_markers) for pad in pads]),
                np.concatenate([pad.model.led_diameter_m for pad in pads]),
                np.concatenate([pad.model.intensity for pad in pads]))
    for a in arrs:
        a.flags.writeable = False
    return _StaticLights(key, *arrs)


def _lit_fractions(pads: Sequence[PlacedPad], static: _StaticLights, t0: float, t1: float,
                   hook: LightHook | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Lit fraction of every marker of ``pads`` over the exposure [t0, t1] (s) and its relative intensity, each
    (M,) in the order of ``static``; a ``hook`` (LED faults) rewrites both."""
    lit = pads[0].on_fraction(t0, t1) if len(pads) == 1 else np.concatenate(
        [pad.on_fraction(t0, t1) for pad in pads] or [np.zeros(0)])
    inten = static.inten
    if hook is not None and len(pads):
        lit, inten = hook(t0, t1, static.pi, static.mi, lit, inten)
    return lit, inten


class GeometricCamera:
    """Geometric capture: visible marker centres plus Gaussian pixel noise (LED paper §6.3).

    A marker is reported when it is lit for at least ``lit_threshold`` of the exposure, in front of the camera, and
    its whole image disc (``led_diameter_m`` of the pad model, or the override here) lies inside the frame.

    Args:
        model: camera model.
        rng: this camera's own generator.
        sigma_px: blob-detector noise σ (px) per axis, default 0.5 (the LED paper's §6).
        dropout: probability that a visible marker is missed in a frame.
        spurious_rate: mean number (Poisson) of spurious points per frame, uniform over the image.
        led_diameter_m: overrides the pad's LED diameter (m) when given.
        lit_threshold: an active marker shows when lit for more than this fraction of the exposure.

    A light is reported only while its relative flux I·(30 m / range)² is at least `GEOMETRIC_MIN_FLUX` (a dimmed
    LED fades out with range). ``light_hook`` (None by default) lets the fault injector rewrite the LEDs.
    """

    light_hook: LightHook | None = None

    def __init__(self, model: CameraModel, rng: np.random.Generator, sigma_px: float = 0.5, dropout: float = 0.0,
                 spurious_rate: float = 0.0, led_diameter_m: float | None = None, lit_threshold: float = 0.5) -> None:
        self.model = model
        self.rng = rng
        self.sigma_px = float(sigma_px)
        self.dropout = float(dropout)
        self.spurious_rate = float(spurious_rate)
        self.led_diameter_m = led_diameter_m
        self.lit_threshold = float(lit_threshold)
        # The last frame's pads: their static stack, and its diameters (M,) m with the override applied and its
        # per-light rows extended by one "spurious point" row (pad and marker −1), as the frame's truth takes them.
        self._static: _StaticLights | None = None
        self._dia = self._pi_ext = self._mi_ext = np.zeros(0)

    def _lights(self, pads: Sequence[PlacedPad]) -> _StaticLights:
        """The static stack of ``pads`` (`_static_lights`), with this camera's per-pad arrays derived from it."""
        st = _static_lights(pads, self._static)
        if st is not self._static:
            self._static = st
            self._dia = st.dia if self.led_diameter_m is None else np.full_like(st.dia, self.led_diameter_m)
            self._pi_ext = np.append(st.pi, -1)
            self._mi_ext = np.append(st.mi, -1)
        return st

    def _shows(self, lit: np.ndarray, pads: Sequence[PlacedPad], pi: np.ndarray, mi: np.ndarray,
               t_mid: float) -> np.ndarray:
        """Lit for more than ``lit_threshold`` of the exposure; exactly at the threshold (an edge at mid-exposure,
        as with phase-0 codes and commensurate frame rates) the instantaneous state at mid-exposure decides, so
        that on-intervals are sampled half-open and the duty cycle is not biased by one frame."""
        show = lit > self.lit_threshold + 1e-9
        tie = np.flatnonzero(np.abs(lit - self.lit_threshold) <= 1e-9)
        if len(tie) and self.light_hook is not None:
            inst = _lit_fractions(pads, self._lights(pads), t_mid, t_mid, self.light_hook)[0]  # the faulty LEDs' state
            # at mid-exposure
            show[tie] = inst[tie] > 0.5
            return show
        for k in tie.tolist():
            show[k] = pads[pi[k]].is_lit(int(mi[k]), t_mid) > 0.5
        return show

    def capture(self, state: VehicleState, pads: Sequence[PlacedPad], index: int) -> CameraFrame:
        """Capture frame ``index`` with the vehicle at ``state`` (mid-exposure)."""
        m = self.model
        t0, t1 = _exposure(m, state)
        R_w_c, p_w_c = m.camera_pose(state.R_wb, state.p_w)
        st = self._lights(pads)
        lit, inten = _lit_fractions(pads, st, t0, t1, self.light_hook)
        p_c = m.world_to_camera(R_w_c, p_w_c, st.pw)
        px = m.project(p_c)
        with np.errstate(invalid="ignore", divide="ignore"):
            r = m.disc_radius_px(self._dia, p_c[:, 2])
        vis = (p_c[:, 2] > 0) & m.disc_inside(px, r)
        with np.errstate(divide="ignore"):
            # Range |p_c| = sqrt(Σ p_c²) (what np.linalg.norm computes along an axis, without its wrapper).
            vis &= inten * (30.0 / np.sqrt(np.add.reduce(p_c * p_c, axis=1))) ** 2 >= GEOMETRIC_MIN_FLUX
        keep = vis & self._shows(lit, pads, st.pi, st.mi, state.t)
        if self.dropout > 0:
            keep &= self.rng.random(len(keep)) >= self.dropout
        idx = np.flatnonzero(keep)
        pts = px[idx] + self.rng.normal(0.0, self.sigma_px, (len(idx), 2))
        n_sp = int(self.rng.poisson(self.spurious_rate)) if self.spurious_rate > 0 else 0
        if n_sp:
            sp = self.rng.uniform([-0.5, -0.5], [m.width - 0.5, m.height - 0.5], (n_sp, 2))
            pts = np.vstack([pts, sp])
        # Shuffle so that the order of the points carries no truth. Row k of the frame is light rows[k], a
        # spurious point being the extra last row M (pad and marker −1, no pixel, never lit).
        perm = self.rng.permutation(len(pts))
        M = len(lit)
        rows = np.concatenate([idx, np.full(n_sp, M)])[perm]
        truth = FrameTruth(self._pi_ext[rows], self._mi_ext[rows], np.vstack([px, _NAN2])[rows],
                           np.append(lit, 0.0)[rows], np.ones(len(pts), bool), np.zeros(len(pts), bool))
        return CameraFrame(state.t, index, m.exposure_s, pts[perm], None, truth)


#: Largest spacing (px) of the motion-blur sub-samples along a spot's path. Sampling a path at spacing Δ leaves an
#: alias of the smear at the spatial frequency 1/Δ, attenuated by the Gaussian PSF's transfer function
#: exp(−2π²σ²/Δ²): 6·10⁻⁵ of the spot at Δ = 1 px and σ = 0.7 px, below the DN rounding for any unsaturated spot.
BLUR_STEP_PX = 1.0


class RasterCamera:
    """Raster capture: a greyscale night frame with LED spots (uint8, H×W).

    Photometry: a light of relative intensity I lit for a fraction φ of the exposure at range ρ collects
    ``flux_dn_at_30m · I · φ · (e / 10 ms) · (30 m / ρ)²`` DN in total (point-source inverse-square law; the
    default gives a peak near 200 DN at 30 m, and saturated discs at a few metres). The spot is the LED's image disc
    (radius fx·d/2/z) with a soft edge from a Gaussian PSF of ``psf_sigma_px``. Noise: dark level plus Gaussian
    read noise everywhere, and shot noise (``gain_e_per_dn`` electrons per DN) in the spots; values clip at 255.

    Only the spot patches are rendered: the background comes from a bank of pre-drawn noise frames, taken at a
    random offset each frame, so that a 1024×768 frame costs about a millisecond.

    Args:
        model: camera model.
        rng: this camera's own generator.
        flux_dn_at_30m: total DN of a nominal lit LED at 30 m range with a 10 ms exposure.
        psf_sigma_px: optics blur σ (px).
        dark_dn: mean dark level (DN).
        read_noise_dn: read-noise σ (DN).
        gain_e_per_dn: electrons per DN, for shot noise.
        motion_blur: smear each spot along its image path during the exposure.
        extra_lights: lights that are not pad markers (street lamps, reflections).
        noise_bank: number of pre-drawn background frames.
    """

    _MARGIN = 32
    #: LED faults' hook on the pads' lights (`LightHook`), None by default.
    light_hook: LightHook | None = None

    def __init__(self, model: CameraModel, rng: np.random.Generator, *, flux_dn_at_30m: float = 1500.0,
                 psf_sigma_px: float = 0.7, dark_dn: float = 6.0, read_noise_dn: float = 1.5,
                 gain_e_per_dn: float = 4.0, motion_blur: bool = False,
                 extra_lights: Sequence[ExtraLight] = (), noise_bank: int = 4) -> None:
        self.model = model
        self.rng = rng
        self.flux_dn_at_30m = float(flux_dn_at_30m)
        self.psf_sigma_px = float(psf_sigma_px)
        self.dark_dn = float(dark_dn)
        self.read_noise_dn = float(read_noise_dn)
        self.gain_e_per_dn = float(gain_e_per_dn)
        self.motion_blur = bool(motion_blur)
        self.extra_lights = tuple(extra_lights)
        self._static: _StaticLights | None = None  # the last frame's pads' static stack (`_static_lights`)
        H, W, M = model.height, model.width, self._MARGIN
        bank = rng.normal(self.dark_dn, self.read_noise_dn, (noise_bank, H + M, W + M))
        self._bank = np.clip(np.rint(bank), 0, 255).astype(np.uint8)
        # erfc(d/(√2 s)) tabulated over d = −6√2 s … 6√2 s at `_PROFILE_STEP_PX` (`_edge_profile`).
        reach = 6.0 * math.sqrt(2.0) * self.psf_sigma_px
        d = np.arange(-reach, reach + 2 * _PROFILE_STEP_PX, _PROFILE_STEP_PX)
        self._erfc_table = (erfc(d * (1.0 / (math.sqrt(2.0) * self.psf_sigma_px))), -reach, 1.0 / _PROFILE_STEP_PX)

    @property
    def noise_threshold_dn(self) -> float:
        """A detection threshold 6 read-noise σ above the dark level (DN): about one false pixel per 10⁹."""
        return self.dark_dn + 6.0 * self.read_noise_dn

    def _background(self) -> np.ndarray:
        M = self._MARGIN
        k = int(self.rng.integers(len(self._bank)))
        dy, dx = (int(v) for v in self.rng.integers(0, M, 2))
        return self._bank[k, dy:dy + self.model.height, dx:dx + self.model.width].copy()

    def _centres(self, state: VehicleState, state_end: VehicleState | None, pw: np.ndarray,
                 s: np.ndarray) -> np.ndarray:
        """Pixel positions (n, N, 2) of the world points ``pw`` (N, 3) at the n instants ``s`` (fractions of the
        exposure from mid-exposure, −½ … ½), all in one batched projection.

        The attitude turns at the constant body rate ω over the exposure, R(s) = R_wb exp([ω] e s); the position
        moves at constant velocity (p + v e s) or, with ``state_end``, towards the end state (and mirrored before
        the middle). The rotation vectors ω e s share one axis, so exp([ω e s]×) = I + A(s) Φ + B(s) Φ² with
        Φ = [ω e]×, θ = |ω e|, A = sin(sθ)/θ, B = (1 − cos sθ)/θ² (Rodrigues' formula)."""
        m = self.model
        e = m.exposure_s
        n = len(s)
        phi = np.asarray(state.omega_b, float) * e
        th = math.sqrt(float(phi @ phi))
        Phi = skew(phi)
        if th < 1e-9:
            A, B = s, 0.5 * s * s
        else:
            A, B = np.sin(s * th) / th, (1.0 - np.cos(s * th)) / (th * th)
        E = np.eye(3) + A[:, None, None] * Phi + B[:, None, None] * (Phi @ Phi)  # exp([ω e s]×), (n, 3, 3)
        R = state.R_wb @ E  # R(s) (n, 3, 3)
        p = np.asarray(state.p_w, float)
        dp = (np.outer(2.0 * s, np.asarray(state_end.p_w, float) - p) if state_end is not None
              else np.outer(s * e, np.asarray(state.v_w, float)))
        R_w_c = R @ m.R_bc
        p_w_c = p + dp + R @ m.lever_b  # (n, 3)
        p_c = (pw[None, :, :] - p_w_c[:, None, :]) @ R_w_c  # rows R_w_cᵀ (p_w − p_w_c), per instant
        return m.project(p_c.reshape(-1, 3)).reshape(n, len(pw), 2)

    def capture(self, state: VehicleState, pads: Sequence[PlacedPad], index: int,
                state_end: VehicleState | None = None) -> CameraFrame:
        """Render frame ``index`` with the vehicle at ``state`` (mid-exposure).

        ``state_end`` (optional, end of exposure) refines the motion blur; otherwise the blur extrapolates the pose
        from ``state.v_w`` and ``state.omega_b``.
        """
        m = self.model
        t0, t1 = _exposure(m, state)
        R_w_c, p_w_c = m.camera_pose(state.R_wb, state.p_w)
        self._static = st = _static_lights(pads, self._static)
        lit, inten = _lit_fractions(pads, st, t0, t1, self.light_hook)
        pw, pi, mi, dia = st.pw, st.pi.copy(), st.mi.copy(), st.dia  # the truth's rows are the frame's own
        extra = np.zeros(len(pw), bool)
        if self.extra_lights:
            ex = self.extra_lights
            pw = np.vstack([pw, np.array([e.p_w for e in ex], float)])
            pi = np.concatenate([pi, np.full(len(ex), -1)])
            mi = np.concatenate([mi, np.arange(len(ex))])
            lit = np.concatenate([lit, [1.0 if e.blink is None else blink_on_fraction(e.blink, t0, t1) for e in ex]])
            dia = np.concatenate([dia, [e.diameter_m for e in ex]])
            inten = np.concatenate([inten, [e.intensity for e in ex]])
            extra = np.concatenate([extra, np.ones(len(ex), bool)])
        p_c = m.world_to_camera(R_w_c, p_w_c, pw)
        px = m.project(p_c)
        front = p_c[:, 2] > 1e-3
        with np.errstate(invalid="ignore", divide="ignore"):
            r = np.where(front, m.disc_radius_px(dia, p_c[:, 2]), 0.0)
        vis = front & m.disc_inside(px, r)
        rng_m = np.linalg.norm(p_c, axis=1)
        flux = np.where(front, self.flux_dn_at_30m * inten * lit * (m.exposure_s / 0.01)
                        * (30.0 / np.maximum(rng_m, 1e-3)) ** 2, 0.0)

        img = self._background()
        draw = np.flatnonzero(front & (flux > 0))
        if len(draw):
            n_sub = 1
            if self.motion_blur:
                # Sub-sample the exposure at the midpoints of n equal parts, finely enough that successive spot
                # positions are < `BLUR_STEP_PX` apart: the smear is then a box of the path's length to within the
                # PSF's aliasing.
                ends = self._centres(state, state_end, pw[draw], np.array([-0.5, 0.5]))
                blur = float(np.nanmax(np.linalg.norm(ends[1] - ends[0], axis=1)))
                n_sub = int(np.clip(math.floor(blur / BLUR_STEP_PX) + 1, 1, 32))
            centres = (px[draw][None] if n_sub == 1
                       else self._centres(state, state_end, pw[draw], (np.arange(n_sub) + 0.5) / n_sub - 0.5))
            self._draw_spots(img, centres, r[draw], flux[draw])
        truth = FrameTruth(pi, mi, px, lit, vis, extra)
        return CameraFrame(state.t, index, m.exposure_s, None, img, truth)

    def _draw_spots(self, img: np.ndarray, centres: np.ndarray, r_px: np.ndarray, flux_dn: np.ndarray) -> None:
        """Add the spots of S lights to ``img`` in place: centres (n_sub, S, 2) along their exposure paths (NaN where
        a sub-sample is behind the camera), disc radii ``r_px`` (S,) px and total fluxes ``flux_dn`` (S,) DN.

        Each spot covers a window of its disc plus the PSF's reach (4 σ) around its path. Spots whose windows have
        the same size class (the same power of two) are evaluated together on a window of their largest size, the
        pixels outside each spot's own window masked out: a frame's few similar spots then cost one pass of whole-array
        operations instead of one each. Within a window only the band around the path's disc edges is evaluated
        per sub-sample; the rest is the plateau or nothing."""
        H, W = img.shape
        s = self.psf_sigma_px
        ok = np.isfinite(centres).all(axis=2)  # (n_sub, S)
        seen = ok.any(axis=0)
        if not seen.any():
            return
        cu = np.where(ok, centres[..., 0], np.nan)
        cv = np.where(ok, centres[..., 1], np.nan)
        half = r_px + 4.0 * s + 1.0
        lo_u, hi_u = np.nanmin(cu[:, seen], axis=0), np.nanmax(cu[:, seen], axis=0)
        lo_v, hi_v = np.nanmin(cv[:, seen], axis=0), np.nanmax(cv[:, seen], axis=0)
        idx = np.flatnonzero(seen)
        u0 = np.floor(lo_u - half[idx]).astype(int)
        u1 = np.ceil(hi_u + half[idx]).astype(int) + 1
        v0 = np.floor(lo_v - half[idx]).astype(int)
        v1 = np.ceil(hi_v + half[idx]).astype(int) + 1
        w, h = u1 - u0, v1 - v0
        # On the frame, and not a light too close to render sensibly (window over 512² px).
        draw = (u1 > 0) & (v1 > 0) & (u0 < W) & (v0 < H) & (w * h <= 512 * 512)
        size_class = np.ceil(np.log2(np.maximum(w, h))).astype(int)
        # A sub-sample behind the camera is moved far off its window, where its profile is 0.
        cu, cv = np.where(ok, cu, 1e7), np.where(ok, cv, 1e7)
        n_sub = len(centres)
        n_ok = ok.sum(axis=0)
        first, last = np.argmax(ok, axis=0), n_sub - 1 - np.argmax(ok[::-1], axis=0)  # the path's valid ends
        reach = 6.0 * math.sqrt(2.0) * s  # the profile's reach from the edge (erfc(±6) is 2 or 0 to 10⁻¹⁷)
        g_inv = 1.0 / self.gain_e_per_dn
        for c in np.unique(size_class[draw]).tolist():
            grp = np.flatnonzero(draw & (size_class == c))  # into idx
            sp = idx[grp]  # into the S lights
            gw, gh = int(w[grp].max()), int(h[grp].max())
            # Pixel coordinates of the windows, (G, 1, gw) and (G, gh, 1).
            X = (u0[grp][:, None, None] + np.arange(gw)[None, None, :]).astype(float)
            Y = (v0[grp][:, None, None] + np.arange(gh)[None, :, None]).astype(float)
            # Only the band where some sub-sample's disc edge lies needs the profile: a pixel farther than the
            # profile's reach inside every disc of the path has the plateau, one outside them all nothing. The path
            # over an exposure is a straight segment to well under a pixel (1 px of slack): the largest distance to
            # it is at an end, the smallest is the distance to the segment.
            (ua, va), (ub, vb) = (cu[first[sp], sp], cv[first[sp], sp]), (cu[last[sp], sp], cv[last[sp], sp])
            ua, va, ub, vb = (x[:, None, None] for x in (ua, va, ub, vb))
            eu, ev = ub - ua, vb - va
            t = np.clip(((X - ua) * eu + (Y - va) * ev) / np.maximum(eu * eu + ev * ev, 1e-12), 0.0, 1.0)
            d_seg = np.hypot(X - ua - t * eu, Y - va - t * ev)
            d_max = np.maximum(np.hypot(X - ua, Y - va), np.hypot(X - ub, Y - vb))
            rr = r_px[sp][:, None, None]
            inner = d_max < rr - (reach + 1.0)
            band = ~inner & (d_seg <= rr + reach + 1.0)
            table = self._erfc_table[0]
            prof = np.where(inner, table[0] * n_ok[sp][:, None, None] + table[-1] * (n_sub - n_ok[sp][:, None, None]),
                            table[-1] * n_sub)  # (G, gh, gw)
            gb, yb, xb = np.nonzero(band)
            d = np.sqrt((Y[gb, yb, 0][None, :] - cv[:, sp[gb]]) ** 2 + (X[gb, 0, xb][None, :] - cu[:, sp[gb]]) ** 2)
            d -= r_px[sp[gb]][None, :]  # (n_sub, band pixels): ρ − r
            prof[gb, yb, xb] = self._edge_profile(d).sum(axis=0)
            prof *= ((np.arange(gh)[None, :, None] < h[grp][:, None, None])
                     & (np.arange(gw)[None, None, :] < w[grp][:, None, None]))  # each spot's own window
            prof *= (flux_dn[sp] / prof.sum(axis=(1, 2)))[:, None, None]
            for q, k in enumerate(grp.tolist()):
                a0, a1 = max(int(u0[k]), 0), min(int(u1[k]), W)
                b0, b1 = max(int(v0[k]), 0), min(int(v1[k]), H)
                sig = prof[q, b0 - v0[k]:b1 - v0[k], a0 - u0[k]:a1 - u0[k]]
                # Shot noise: Poisson electrons, Gaussian approximation σ_DN = sqrt(S / g).
                sig += np.sqrt(sig * g_inv) * self.rng.standard_normal(sig.shape)
                sig += img[b0:b1, a0:a1]
                np.rint(sig, out=sig)
                np.clip(sig, 0, 255, out=sig)
                img[b0:b1, a0:a1] = sig

    def _edge_profile(self, d: np.ndarray) -> np.ndarray:
        """erfc(d/(√2 s)) at the distances ``d`` = ρ − r (px) from a disc's edge, any shape: from a table over
        |d| ≤ 6 √2 s (beyond it erfc is 0 or 2 to 10⁻¹⁷), interpolated linearly (`_PROFILE_STEP_PX`). erfc itself
        costs ~15× an arithmetic pass, and this runs on every pixel of every sub-sample. ``d`` is overwritten."""
        table, x0, inv_h = self._erfc_table
        d -= x0
        d *= inv_h
        np.clip(d, 0.0, len(table) - 2.0, out=d)
        i = d.astype(np.intp)
        d -= i  # the fraction of the step
        out = table[i]
        out += d * (table[1:] - table[:-1])[i]
        return out


#: Step (px) of the tabulated spot profile (`RasterCamera._edge_profile`). Linear interpolation is off by at most
#: h²/8 · max|∂²/∂ρ² erfc((ρ − r)/(√2 s))| ≈ h²/(8 s²) ≈ 6·10⁻⁵ of the disc's plateau (2) at s = 0.7 px: below
#: 0.01 DN for a 200 DN spot, two orders under the read noise.
_PROFILE_STEP_PX = 1.0 / 64.0
