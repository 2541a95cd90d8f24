"""Landing pad identification with the active markers (LED paper §4.2, the four steps), robust to missed blobs.

Per frame (:func:`identify_active_markers`):

1. *Identify active markers by their geometry:* every point that is not a finder marker gets the identity code of
   Eq. 16 from D and the corners (A, E, C, G) — the found ones, or where the detection's homography predicts a
   missing one; it is a candidate for the active marker with that code.
2. *Self-check with collinearity:* a candidate must lie on the segment between its two finder markers
   (X on A–G, ...), within ``k_sigma`` noise σ (the same gate as detection).

   The status of each active marker in the frame is *visible* (one candidate), *invisible* (none), *invalid*, or
   *unknown*: no detection, or the homography puts the marker outside the frame, so that the frame says nothing
   about the LED. Paper mode (``strict=True``): several code matches, or one that fails the collinearity check,
   make the marker invalid. Default: candidates failing the collinearity check are discarded first (a spurious blob
   that only shares the sector of a marker does not spoil it), and only several collinear candidates are invalid.

Over frames (:class:`PadIdentifier`):

3. *Frequency and duty cycle.* The paper reads them from the edges of the visible/invisible signal and restarts on
   every invalid frame. A blob detector that misses markers breaks both: a missed blob reads as an "off" sample, so
   at 20 % dropout a 15-frame on-interval is cut by three false edges on average, and a 2 s period rarely
   completes between two frames without the whole pattern. Here the signal is decoded by its likelihood instead.
   A lit LED shows as a blob with probability 1 − p (p the dropout rate), an unlit one with probability ε (a stray
   blob on its line); unknown and invalid samples carry nothing, so neither they nor gaps restart anything. An
   "off" sample is therefore weak evidence (a factor p between "lit" and "unlit") and an "on" sample strong. p is
   unknown onboard but the finder markers are always lit: the fraction of the finders the homography puts in the
   frame that found no blob estimates it.

   Every square wave the camera can sample is a hypothesis: period P = 2 … 2⌈P_code⌉ + 2 frames (up to twice the
   code's period, so that its sub-harmonics compete), on-time 1 … P − 1 frames, phase 0 … P − 1. Prior: even
   odds that the marker shows the pad's code, uniform over the periods and on-times within one frame of it (the
   sampling resolution of an edge; the paper's tolerance), and uniform over every other (period, on-time);
   phases uniform. The decoder keeps the posterior odds that the marker's wave is within tolerance; the most probable
   wave is reported as the measured frequency and duty cycle.
4. *Identify the pad:* a marker's code matches once the odds reach :data:`MATCH_ODDS` and is rejected once the odds
   against reach :data:`REJECT_ODDS`; either decision is final. The pad is identified when every active marker
   matched.

With no dropout an "off" sample is nearly decisive and the code is decided once its on- and off-intervals have
both been seen whole, as with the paper's edges (one complete period); at 20 % dropout it takes about half a period
more.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from landsim.core.camera import CameraModel
from landsim.pads.pad import PadModel, identity_code
from landsim.vision.detection import K_SIGMA, Detected, Invalid

VISIBLE = 1
INVISIBLE = 0
INVALID = -1
UNKNOWN = -2

#: Posterior odds at which a marker's code is taken to match the pad's: the evidence of about one on-sample where
#: every rival wave is off, or of three "off" samples at 20 % dropout.
MATCH_ODDS = 100.0
#: Posterior odds against at which a marker's code is rejected. Rejecting a track is final, so the bar is far higher
#: than for a match: a decoy's codes, a period or more away from the target's, reach it within a few periods.
REJECT_ODDS = 1e6
#: Probability that an unlit active marker shows anyway: a stray blob on its segment in its sector (a spurious blob
#: falls in that ~1000 px² strip of a 786 432 px frame about once in a thousand).
STRAY_PROB = 1e-3


@dataclass(frozen=True, eq=False)
class ActiveObservation:
    """One frame's status of every active marker (paper §4.2 steps 1–2).

    Attributes:
        status: per active marker (pad.active order): 1 visible, 0 invisible, −1 invalid, −2 unknown, shape
            (n_active,).
        point_idx: index into the detection's ``points_px`` of the visible marker, −1 otherwise, shape (n_active,).
        px: pixel of the visible marker, NaN otherwise, shape (n_active, 2).
        n_code_matches: points whose identity code matched, per marker (n_active,).
        n_rejected: code matches rejected by the collinearity self-check, per marker (n_active,).
        reason: why the frame or a marker is invalid or unknown ("" when nothing is).
    """

    status: np.ndarray
    point_idx: np.ndarray
    px: np.ndarray
    n_code_matches: np.ndarray
    n_rejected: np.ndarray
    reason: str = ""


def markers_in_view(det: Detected, camera: CameraModel) -> np.ndarray:
    """Per marker, whether its whole image disc lies inside the frame where the detection's homography puts it
    (N_m,) bool, with a margin of the prediction's and the blob's noise (K_SIGMA σ).

    The prediction is in undistorted pixels; it is distorted back through the camera model before the frame bounds
    are applied. The disc radius comes from the pad's image scale (px per m along its diagonal).
    """
    pad, pred = det.pad, det.pred_px
    a, c = pad.corners[0], pad.corners[2]
    scale = float(np.hypot(*(pred[a] - pred[c]))) / float(np.hypot(*(pad.pts_2d[a] - pad.pts_2d[c])))
    r = 0.5 * pad.led_diameter_m * scale + K_SIGMA * det.sigma_px
    if not camera.has_distortion:  # the pinhole projection of the rays K⁻¹ p̄ is p̄ itself
        return camera.disc_inside(pred, r)
    K = camera.K
    rays = np.column_stack([(pred[:, 0] - K[0, 2]) / K[0, 0], (pred[:, 1] - K[1, 2]) / K[1, 1], np.ones(len(pred))])
    return camera.disc_inside(camera.project(rays), r)


def identify_active_markers(det: Detected | Invalid, pad: PadModel, k_sigma: float = K_SIGMA,
                            strict: bool = False, in_view: np.ndarray | None = None) -> ActiveObservation:
    """Per-frame identification of the active markers (paper §4.2 steps 1–2).

    Args:
        det: this frame's detection; :class:`Invalid` makes every marker unknown.
        pad: the pad model whose codes are expected (the detection may have been made with a decoy's identical
            finder layout; only ``pad``'s identity codes and lines are used).
        k_sigma: collinearity tolerance in noise σ.
        strict: the paper's order of checks (see module docstring).
        in_view: per active marker (n_active,), whether the frame shows its position; a marker out of view is
            unknown. None: every marker is in view.
    """
    na = len(pad.active)
    if isinstance(det, Invalid):
        return ActiveObservation(np.full(na, UNKNOWN), np.full(na, -1), np.full((na, 2), np.nan),
                                 np.zeros(na, int), np.zeros(na, int), "no detection: " + det.reason)
    P = det.marker_px
    cand = det.points_px[det.others]
    status = np.full(na, INVISIBLE)
    idx = np.full(na, -1)
    px = np.full((na, 2), np.nan)
    n_match = np.zeros(na, int)
    n_rej = np.zeros(na, int)
    reasons: list[str] = []
    if len(cand):
        codes = identity_code(cand, P[pad.center], P[list(pad.corners)])  # (M, 4), Eq. 16
        eq = np.all(codes[:, None, :] == pad.id_codes[None, :, :], axis=2).T  # (n_active, M)
        # Collinearity self-check for every (active marker, candidate) at once: the candidate must lie between the
        # marker's two finders, off their line by at most k·σ·sqrt(1 + (1 − t)² + t²) (σ of a point at parameter
        # t between two noisy endpoints).
        lines = np.array(pad.active_lines)
        p0, p1 = P[lines[:, 0]], P[lines[:, 1]]  # (n_active, 2)
        u = p1 - p0
        L2 = (u * u).sum(axis=1)[:, None]
        qx = cand[None, :, 0] - p0[:, 0:1]
        qy = cand[None, :, 1] - p0[:, 1:2]
        t = (qx * u[:, 0:1] + qy * u[:, 1:2]) / L2
        c = u[:, 0:1] * qy - u[:, 1:2] * qx
        on = (c * c <= (k_sigma * det.sigma_px) ** 2 * (1 + (1 - t) ** 2 + t * t) * L2) & (t > 0) & (t < 1)
        n_match = eq.sum(axis=1)
        n_rej = (eq & ~on).sum(axis=1)
        good = eq & on
        n_good = good.sum(axis=1)
        first = np.argmax(good, axis=1)
        for a in range(na):
            if not n_match[a]:
                continue
            name = pad.names[pad.active[a]]
            if strict:
                if n_match[a] > 1:
                    status[a] = INVALID
                    reasons.append(f"{name}: {n_match[a]} candidates")
                elif n_rej[a]:
                    status[a] = INVALID
                    reasons.append(f"{name}: candidate off its line")
                else:
                    status[a], idx[a] = VISIBLE, det.others[first[a]]
            elif n_good[a] > 1:
                status[a] = INVALID
                reasons.append(f"{name}: {n_good[a]} collinear candidates")
            elif n_good[a] == 1:
                status[a], idx[a] = VISIBLE, det.others[first[a]]
        vis = status == VISIBLE
        px[vis] = det.points_px[idx[vis]]
    if strict and reasons:
        # The paper returns "invalid identification" for the whole frame.
        status[:] = INVALID
        idx[:] = -1
        px[:] = np.nan
    if in_view is not None:
        out = ~np.asarray(in_view, bool) & (status == INVISIBLE)  # no blob where the frame does not reach
        status[out] = UNKNOWN
        if np.any(out):
            reasons.append(",".join(pad.names[pad.active[a]] for a in np.flatnonzero(out)) + ": out of view")
    return ActiveObservation(status, idx, px, n_match, n_rej, "; ".join(reasons))


@lru_cache(maxsize=16)
def _waves(p_max: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every square wave of period 2 … p_max frames: (period, on-time, phase) in frames, each shape (W,)."""
    per, on, ph = [], [], []
    for p in range(2, p_max + 1):
        o, f = np.meshgrid(np.arange(1, p), np.arange(p), indexing="ij")
        per.append(np.full(o.size, p))
        on.append(o.ravel())
        ph.append(f.ravel())
    out = tuple(np.concatenate(x) for x in (per, on, ph))
    for x in out:
        x.setflags(write=False)
    return out  # type: ignore[return-value]


def _logsumexp(x: np.ndarray) -> float:
    """log Σ exp(x) of a non-empty 1-D array, shifted by its maximum so that nothing overflows (scipy's
    ``logsumexp`` computes the same, at ~20× the cost for these few hundred waves: its array-API dispatch)."""
    m = float(x.max())
    if not math.isfinite(m):
        return m
    return m + math.log(float(np.exp(x - m).sum()))


@dataclass(frozen=True)
class BlinkMeasurement:
    """What the samples of one marker say about its blink code.

    Attributes:
        frequency_hz: frequency of the most probable square wave, fs / period.
        duty: its duty cycle, on-time / period.
        log_odds: natural log of the posterior odds that the wave is within tolerance of the pad's code.
        n_samples: known samples (visible or invisible) the decoder has seen.
    """

    frequency_hz: float
    duty: float
    log_odds: float
    n_samples: int


class BlinkDecoder:
    """Posterior over the square waves one active marker may show, from its visible/invisible samples.

    Args:
        period_frames: the pad's code period in frames, fs / f.
        on_frames: its on-time in frames, duty · period.
        frame_rate_hz: the sampling rate (Hz), for the reported frequency.
    """

    def __init__(self, period_frames: float, on_frames: float, frame_rate_hz: float) -> None:
        self.fs = frame_rate_hz
        self.P, self.on, self.phase = _waves(2 * math.ceil(period_frames) + 2)
        self.inside = (np.abs(self.P - period_frames) <= 1.0 + 1e-9) & (np.abs(self.on - on_frames) <= 1.0 + 1e-9)
        # Log prior: even odds inside and outside the tolerance, uniform over (period, on-time) pairs in each, and
        # over the P phases of each.
        self.log_prior = -np.log(self.P.astype(float)) - math.log(2.0)
        for region in (self.inside, ~self.inside):
            self.log_prior[region] -= math.log(np.sum(1.0 / self.P[region]))
        self.n_lit_on = np.zeros(len(self.P), np.int32)  # per wave: "on" samples where it is lit
        self.n_lit_off = np.zeros(len(self.P), np.int32)  # per wave: "off" samples where it is lit
        self.n_on = self.n_off = 0
        self._k0: int | None = None

    def add(self, index: int, seen: bool) -> None:
        """One known sample: frame ``index``, whether the marker's blob was there."""
        if self._k0 is None:
            self._k0 = index
        lit = ((index - self._k0 + self.phase) % self.P) < self.on
        if seen:
            self.n_lit_on += lit
            self.n_on += 1
        else:
            self.n_lit_off += lit
            self.n_off += 1

    def log_posterior(self, p_drop: float) -> np.ndarray:
        """Unnormalised log posterior of every wave (W,) for the dropout rate ``p_drop``."""
        e = STRAY_PROB
        return (self.log_prior + self.n_lit_on * math.log(1.0 - p_drop) + self.n_lit_off * math.log(p_drop)
                + (self.n_on - self.n_lit_on) * math.log(e) + (self.n_off - self.n_lit_off) * math.log(1.0 - e))

    def measure(self, p_drop: float) -> BlinkMeasurement:
        """The most probable wave and the log posterior odds of the tolerance region."""
        lp = self.log_posterior(p_drop)
        odds = _logsumexp(lp[self.inside]) - _logsumexp(lp[~self.inside])
        best = int(np.argmax(lp))
        P = float(self.P[best])
        return BlinkMeasurement(self.fs / P, float(self.on[best]) / P, odds, self.n_on + self.n_off)


@dataclass(frozen=True)
class ActiveMarkerStatus:
    """Identification state of one active marker.

    Attributes:
        name: marker name.
        status: this frame's status (1 visible, 0 invisible, −1 invalid, −2 unknown).
        n_samples: known samples (visible or invisible) so far.
        measurement: the decoder's latest reading, or None before any known sample.
        matched: None while undecided, then whether its code matched the pad's (final).
    """

    name: str
    status: int
    n_samples: int
    measurement: BlinkMeasurement | None
    matched: bool | None


@dataclass(frozen=True)
class IdentificationStatus:
    """What :meth:`PadIdentifier.update` reports each frame.

    Attributes:
        index: frame index.
        markers: per active marker.
        identified: every active marker's code matched the pad's.
        latency_frames: frames from the first detection to the first identification, both counted (the paper's
            "tracked over 11 images"); None until identified.
        frames_tracked: frames since the first detection, counted inclusively.
        observation: this frame's per-frame observation.
        dropout: the dropout rate estimated from the finder markers so far.
        in_view: per pad marker, whether the detection puts it inside the frame (`markers_in_view`; all True without
            a camera), shape (N,); None when the candidate was not detected in this frame. Marker health reads it
            rather than predicting the same markers again.
    """

    index: int
    markers: tuple[ActiveMarkerStatus, ...]
    identified: bool
    latency_frames: int | None
    frames_tracked: int
    observation: ActiveObservation
    dropout: float
    in_view: np.ndarray | None = None


class PadIdentifier:
    """Stateful identification of one candidate pad model (paper §4.2), updated once per camera frame.

    With several pads of the same finder layout (a decoy), run one identifier per candidate model on the same
    detections; only the model whose blink codes are really on the ground gets identified.

    Args:
        pad: the pad model whose blink codes are expected.
        frame_rate_hz: camera frame rate (Hz), the sampling rate of the marker signals.
        k_sigma: collinearity tolerance in σ.
        strict: the paper's per-frame rules (see :func:`identify_active_markers`).
        camera: the camera, whose frame bounds tell which predicted markers the frame can show; None: every marker
            the detection's homography puts in front of the camera counts as in view.
    """

    def __init__(self, pad: PadModel, frame_rate_hz: float, k_sigma: float = K_SIGMA, strict: bool = False,
                 camera: CameraModel | None = None) -> None:
        self.pad = pad
        self.fs = float(frame_rate_hz)
        self.k_sigma = k_sigma
        self.strict = strict
        self.camera = camera
        self.reset()

    def reset(self) -> None:
        """Forget everything (a new approach)."""
        codes = [self.pad.blink[i] for i in self.pad.active]
        self._decoders = [BlinkDecoder(self.fs / c.frequency_hz, c.duty * self.fs / c.frequency_hz, self.fs)
                          for c in codes]
        self._meas: list[BlinkMeasurement | None] = [None] * len(codes)
        self._matched: list[bool | None] = [None] * len(codes)
        self._finders_expected = self._finders_missed = 0
        self._first_detect: int | None = None
        self._latency: int | None = None

    @property
    def dropout(self) -> float:
        """Dropout rate estimated from the finder markers (always lit): missed / expected over the frames the pad was
        detected in, with a Jeffreys prior (half a miss in one marker) so that it is never exactly 0 or 1.

        A detection needs five of the seven finders (four for a tracked pad, `landsim.vision.tracker`), so the
        misses it counts are a binomial truncated at two or three: the estimate reads low at high dropout (0.15 at
        p = 0.2 truncated at two, about 0.18 at three), which makes an "off" sample weigh a little more than
        ln(1/p). The decoder's margins absorb that (tests/test_identification.py decodes at the true p and through
        the tracker at the estimate)."""
        return (self._finders_missed + 0.5) / (self._finders_expected + 1.0)

    def update(self, det: Detected | Invalid, index: int) -> IdentificationStatus:
        """Feed frame ``index``'s detection of this candidate, or :class:`Invalid` when it was not detected."""
        pad = self.pad
        in_view = None
        if isinstance(det, Detected):
            if self._first_detect is None:
                self._first_detect = index
            in_view = np.ones(pad.n_markers, bool) if self.camera is None else markers_in_view(det, self.camera)
            fin = list(pad.finders)
            expected = in_view[fin] | det.found[fin]
            self._finders_expected += int(expected.sum())
            self._finders_missed += int((expected & ~det.found[fin]).sum())
        obs = identify_active_markers(det, pad, self.k_sigma, self.strict,
                                      None if in_view is None else in_view[list(pad.active)])
        p = self.dropout
        out = []
        for a, st in enumerate(obs.status.tolist()):
            dec = self._decoders[a]
            if st in (VISIBLE, INVISIBLE) and self._matched[a] is None:  # a decided code needs no more samples
                dec.add(index, st == VISIBLE)
                m = dec.measure(p)
                self._meas[a] = m
                if m.log_odds >= math.log(MATCH_ODDS):
                    self._matched[a] = True
                elif -m.log_odds >= math.log(REJECT_ODDS):
                    self._matched[a] = False
            out.append(ActiveMarkerStatus(pad.names[pad.active[a]], st, dec.n_on + dec.n_off, self._meas[a],
                                          self._matched[a]))
        identified = self.identified
        if identified and self._latency is None and self._first_detect is not None:
            self._latency = index - self._first_detect + 1
        tracked = 0 if self._first_detect is None else index - self._first_detect + 1
        return IdentificationStatus(index, tuple(out), identified, self._latency, tracked, obs, p, in_view)

    @property
    def identified(self) -> bool:
        """Every active marker's code matched."""
        return len(self._matched) > 0 and all(m is True for m in self._matched)

    @property
    def latency_frames(self) -> int | None:
        """Frames from the first detection to identification (inclusive), None until identified."""
        return self._latency


def identify_pad(identifier: PadIdentifier, det: Detected | Invalid, index: int) -> IdentificationStatus:
    """Functional spelling of :meth:`PadIdentifier.update` (paper §4.2): one frame of pad identification."""
    return identifier.update(det, index)
