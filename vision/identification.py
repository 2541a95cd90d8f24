"""Landing pad identification with the active markers (LED paper §4.2, the four steps).

Per frame (:func:`identify_active_markers`):

1. *Identify active markers by their geometry:* every point that is not a finder marker gets the identity code of
   Eq. 16 from D and the corners (A, E, C, G) — the found ones, or where the detection's homography predicts a
   missing one; it is a candidate for the active marker with that code.
2. *Self-check with collinearity:* a candidate must lie on the segment between its two finder markers
   (X on A–G, ...), within ``k_sigma`` noise σ (the same gate as detection).

   The status of each active marker in the frame is *visible* (one candidate), *invisible* (none) or *invalid*.
   Paper mode (``strict=True``): several code matches, or one that fails the collinearity check, make the marker
   invalid. Default: candidates failing the collinearity check are discarded first (a spurious blob that only
   shares the sector of a marker does not spoil it), and only several collinear candidates are invalid.

Over frames (:class:`PadIdentifier`):

3. *Frequency and duty cycle* of each marker's visible/invisible signal, sampled at the frame rate, from the
   complete periods between consecutive rising edges (or trailing edges, whichever gives more periods); the
   analysis restarts on an invalid status or a skipped frame.
4. *Identify the pad* when every active marker's measured code matches the pad's.

Match tolerances come from the sampling: each edge is located to within one frame, so the span of n measured
periods is within ±1 frame of n·fs/f; each on-interval's sample count is within ±1 of duty·fs/f, so the duty
over n periods is within ±n frames of duty·span.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vision.detection import K_SIGMA, Detected, Invalid
from vision.pad import PadModel, identity_code

VISIBLE = 1
INVISIBLE = 0
INVALID = -1


@dataclass(frozen=True, eq=False)
class ActiveObservation:
    """One frame's status of every active marker (paper §4.2 steps 1–2).

    Attributes:
        status: per active marker (pad.active order): 1 visible, 0 invisible, −1 invalid, shape (n_active,).
        point_idx: index into the detection's ``points_px`` of the visible marker, −1 otherwise, shape (n_active,).
        px: pixel of the visible marker, NaN otherwise, shape (n_active, 2).
        n_code_matches: points whose identity code matched, per marker (n_active,).
        n_rejected: code matches rejected by the collinearity self-check, per marker (n_active,).
        reason: why the frame or a marker is invalid ("" when nothing is).
    """

    status: np.ndarray
    point_idx: np.ndarray
    px: np.ndarray
    n_code_matches: np.ndarray
    n_rejected: np.ndarray
    reason: str = ""


def identify_active_markers(det: Detected | Invalid, pad: PadModel, k_sigma: float = K_SIGMA,
                            strict: bool = False) -> ActiveObservation:
    """Per-frame identification of the active markers (paper §4.2 steps 1–2).

    Args:
        det: this frame's detection; :class:`Invalid` makes every marker invalid.
        pad: the pad model whose codes are expected (the detection may have been made with a decoy's identical
            finder layout; only ``pad``'s identity codes and lines are used).
        k_sigma: collinearity tolerance in noise σ.
        strict: the paper's order of checks (see module docstring).
    """
    na = len(pad.active)
    if isinstance(det, Invalid):
        return ActiveObservation(np.full(na, INVALID), np.full(na, -1), np.full((na, 2), np.nan),
                                 np.zeros(na, int), np.zeros(na, int), "detection invalid: " + det.reason)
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
        # marker's two finders, off their line by at most k·σ·sqrt(1 + (1 − t)² + t²) (σ of a point at parameter t
        # between two noisy endpoints).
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
    return ActiveObservation(status, idx, px, n_match, n_rej, "; ".join(reasons))


@dataclass(frozen=True)
class BlinkMeasurement:
    """Frequency and duty cycle measured from complete periods of a marker's signal.

    Attributes:
        frequency_hz: n·fs / span.
        duty: on-samples / span.
        n_periods: number of complete periods n.
        span_frames: frames from the first to the last edge used.
        edge: ``"rising"`` or ``"trailing"``.
    """

    frequency_hz: float
    duty: float
    n_periods: int
    span_frames: int
    edge: str


def measure_blink(samples: np.ndarray, frame_rate_hz: float) -> BlinkMeasurement | None:
    """Frequency and duty from a 0/1 signal sampled at the frame rate (paper §4.2 step 3, Fig. 6a).

    Uses every complete period between the first and the last rising edge (or trailing edge, whichever gives more
    periods; rising on a tie). None before one complete period exists.
    """
    s = np.asarray(samples, np.int8)
    if len(s) < 3:
        return None
    ds = np.diff(s)
    best = None
    for name, val in (("rising", 1), ("trailing", -1)):
        e = np.flatnonzero(ds == val) + 1  # index of the first sample after the edge
        if len(e) >= 2 and (best is None or len(e) - 1 > best[0]):
            best = (len(e) - 1, int(e[0]), int(e[-1]), name)
    if best is None:
        return None
    n, e0, e1, name = best
    span = e1 - e0
    ones = int(s[e0:e1].sum())
    return BlinkMeasurement(n * frame_rate_hz / span, ones / span, n, span, name)


@dataclass(frozen=True)
class ActiveMarkerStatus:
    """Identification state of one active marker.

    Attributes:
        name: marker name.
        status: this frame's status (1 visible, 0 invisible, −1 invalid).
        n_samples: samples in the current (since the last restart) signal.
        measurement: latest blink measurement, or None.
        matched: None before any measurement, then whether the latest measurement matches the pad's code.
        restarts: how many times the analysis restarted on an invalid status.
    """

    name: str
    status: int
    n_samples: int
    measurement: BlinkMeasurement | None
    matched: bool | None
    restarts: int


@dataclass(frozen=True)
class IdentificationStatus:
    """What :meth:`PadIdentifier.update` reports each frame.

    Attributes:
        index: frame index.
        markers: per active marker.
        identified: every active marker's latest measurement matches the pad's code.
        latency_frames: frames from the first detection to the first identification, both counted (the paper's
            "tracked over 11 images"); None until identified.
        frames_tracked: frames since the first detection, counted inclusively.
        observation: this frame's per-frame observation.
    """

    index: int
    markers: tuple[ActiveMarkerStatus, ...]
    identified: bool
    latency_frames: int | None
    frames_tracked: int
    observation: ActiveObservation


class PadIdentifier:
    """Stateful identification of one candidate pad model (paper §4.2), updated once per camera frame.

    With several pads of the same finder layout (a decoy), run one identifier per candidate model on the same
    detections; only the model whose blink codes are really on the ground gets identified.

    Args:
        pad: the pad model whose blink codes are expected.
        frame_rate_hz: camera frame rate (Hz), the sampling rate of the marker signals.
        k_sigma: collinearity tolerance in σ.
        strict: the paper's per-frame rules (see :func:`identify_active_markers`).
        min_periods: complete periods needed before a marker's code is judged (the paper: 1).
        duty_margin: extra duty tolerance (fraction) for exposure effects on top of the sampling bound.
    """

    def __init__(self, pad: PadModel, frame_rate_hz: float, k_sigma: float = K_SIGMA, strict: bool = False,
                 min_periods: int = 1, duty_margin: float = 0.02) -> None:
        self.pad = pad
        self.fs = float(frame_rate_hz)
        self.k_sigma = k_sigma
        self.strict = strict
        self.min_periods = int(min_periods)
        self.duty_margin = float(duty_margin)
        self.reset()

    def reset(self) -> None:
        """Forget everything (a new approach)."""
        na = len(self.pad.active)
        self._samples: list[list[int]] = [[] for _ in range(na)]
        self._meas: list[BlinkMeasurement | None] = [None] * na
        self._matched: list[bool | None] = [None] * na
        self._restarts = [0] * na
        self._last_index: int | None = None
        self._first_detect: int | None = None
        self._latency: int | None = None

    def matches(self, a: int, m: BlinkMeasurement) -> bool:
        """Does measurement ``m`` of active marker ``a`` match the pad's code, within the sampling bounds?"""
        code = self.pad.blink[self.pad.active[a]]
        per_frames = self.fs / code.frequency_hz
        # Edges are located to ±1 frame, so the span of n periods is within 1 frame of n·fs/f.
        f_ok = abs(m.span_frames - m.n_periods * per_frames) <= 1.0 + 1e-9
        # Each on-interval's sample count is within ±1 frame of duty·fs/f.
        d_ok = abs(m.duty - code.duty) <= m.n_periods / m.span_frames + self.duty_margin
        return f_ok and d_ok

    def update(self, det: Detected | Invalid, index: int) -> IdentificationStatus:
        """Feed frame ``index``'s detection (frames should be consecutive; a gap restarts the signals)."""
        obs = identify_active_markers(det, self.pad, self.k_sigma, self.strict)
        gap = self._last_index is not None and index != self._last_index + 1
        self._last_index = index
        if isinstance(det, Detected) and self._first_detect is None:
            self._first_detect = index
        out = []
        for a, st in enumerate(obs.status.tolist()):
            buf = self._samples[a]
            if st == INVALID or gap:
                if buf:
                    self._restarts[a] += 1
                buf.clear()  # paper Fig. 6b: restart the analysis on "invalid"
            if st != INVALID:
                buf.append(st)
                if len(buf) < 2 or buf[-1] == buf[-2]:
                    m = None  # the measurement only changes when an edge completes a period
                else:
                    m = measure_blink(np.array(buf), self.fs)
                if m is not None and m.n_periods >= self.min_periods and m != self._meas[a]:
                    self._meas[a] = m
                    self._matched[a] = self.matches(a, m)
            out.append(ActiveMarkerStatus(self.pad.names[self.pad.active[a]], st, len(buf), self._meas[a],
                                          self._matched[a], self._restarts[a]))
        identified = len(out) > 0 and all(m is True for m in self._matched)
        if identified and self._latency is None and self._first_detect is not None:
            self._latency = index - self._first_detect + 1
        tracked = 0 if self._first_detect is None else index - self._first_detect + 1
        return IdentificationStatus(index, tuple(out), identified, self._latency, tracked, obs)

    @property
    def identified(self) -> bool:
        """Every active marker's latest measurement matches."""
        return len(self._matched) > 0 and all(m is True for m in self._matched)

    @property
    def latency_frames(self) -> int | None:
        """Frames from the first detection to identification (inclusive), None until identified."""
        return self._latency


def identify_pad(identifier: PadIdentifier, det: Detected | Invalid, index: int) -> IdentificationStatus:
    """Functional spelling of :meth:`PadIdentifier.update` (paper §4.2): one frame of pad identification."""
    return identifier.update(det, index)
