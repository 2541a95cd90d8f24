"""Pad identification (paper §4.2): per-frame active-marker status, blink decoding with missed blobs, decoy
rejection."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import binom

from landsim.core.camera import CameraModel
from landsim.core.rotations import euler_to_quat
from landsim.pads.pad import BlinkCode, PlacedPad, blink_on_fraction, decoy_pad_path, load_default_pad, load_pad
from landsim.sensors.camera import GeometricCamera
from landsim.vehicle.state import VehicleState
from landsim.vision.detection import Detected, Invalid, detect_near, detect_pad, homography_dlt
from landsim.vision.identification import (
    INVALID,
    INVISIBLE,
    MATCH_ODDS,
    UNKNOWN,
    VISIBLE,
    BlinkDecoder,
    PadIdentifier,
    identify_active_markers,
    identify_pad,
)
from landsim.vision.tracker import PadTracker

FS = 10.0


def state(t, p=(0.0, 0.0, -15.0), rpy=(0.02, -0.03, 0.3)) -> VehicleState:
    return VehicleState(t, np.array(p, float), np.zeros(3), euler_to_quat(*rpy), np.zeros(3), np.zeros(3), False)


@pytest.fixture(scope="module")
def model():
    return load_default_pad()


@pytest.fixture(scope="module")
def decoy():
    return load_pad(decoy_pad_path(), FS)


@pytest.fixture(scope="module")
def cam():
    return CameraModel.from_fov()


def sampled(code: BlinkCode, n: int, t0: float = 0.0) -> np.ndarray:
    return np.array([blink_on_fraction(code, t0 + k / FS, t0 + k / FS) for k in range(n)], int)


def decide(code: BlinkCode, samples: np.ndarray, p_drop: float) -> tuple[int | None, BlinkDecoder]:
    """Feed samples to a decoder for ``code``: (the sample count at which the odds first reach MATCH_ODDS, or None;
    the decoder)."""
    dec = BlinkDecoder(FS / code.frequency_hz, code.duty * FS / code.frequency_hz, FS)
    for k, s in enumerate(samples.tolist()):
        dec.add(k, bool(s))
        if dec.measure(p_drop).log_odds >= math.log(MATCH_ODDS):
            return k + 1, dec
    return None, dec


def edge_method_frames(samples: np.ndarray) -> int:
    """Samples the paper's method needs: up to the second rising or the second trailing edge."""
    d = np.diff(samples)
    rise, fall = np.flatnonzero(d == 1) + 1, np.flatnonzero(d == -1) + 1
    return int(min(rise[1] if len(rise) > 1 else 10**9, fall[1] if len(fall) > 1 else 10**9)) + 1


@pytest.mark.parametrize("f, d", [(2.0, 0.6), (1.0, 0.7), (0.5, 0.75)])
def test_decoder_on_exact_samples_is_as_fast_as_the_papers_edges(f, d):
    # No dropout: with 7 finders per frame all seen, the finder estimate of p after k frames is 0.5 / (7k + 1)
    # (Jeffreys), so an "off" sample where a rival wave is lit weighs ln(1/p) ≈ 5 nats and an "on" sample where it
    # is unlit ln(1/ε) ≈ 7: one contradiction excludes a wave. The decoder then decides at every phase of the code
    # no later than the edges of one complete period (paper Fig. 6a), and reads the code exactly.
    code = BlinkCode(f, d)
    per = round(FS / f)
    for start in range(per):
        s = sampled(code, 4 * per, t0=start / FS)
        k, dec = decide(code, s, 0.5 / (7 * 2 * per + 1))
        assert k is not None and per <= k <= edge_method_frames(s), (start, k)
        m = dec.measure(0.5 / (7 * k + 1))
        assert m.frequency_hz == pytest.approx(f) and m.duty == pytest.approx(d)


@pytest.mark.parametrize("f, d, t0", [(1.3, 0.45, 0.0), (2.7, 0.3, 0.037), (0.8, 0.55, 0.21)])
def test_decoder_matches_incommensurate_codes(f, d, t0):
    # Periods that are not whole frames (7.7, 3.7, 12.5 frames): the sampled runs alternate between two lengths and
    # drift against every whole-frame wave, by less than the one frame of tolerance over a period or two.
    k, dec = decide(BlinkCode(f, d), sampled(BlinkCode(f, d), 80, t0), 1e-3)
    assert k is not None and k <= 3 * FS / f
    m = dec.measure(1e-3)
    assert abs(FS / m.frequency_hz - FS / f) <= 1.0 and abs(m.duty - d) * FS / f <= 1.0


def test_decoder_at_20_percent_dropout():
    # Each lit sample is missed with p = 0.2, the decoder told p. An "off" sample now weighs ln(1/p) = 1.6 nats,
    # and a short off-interval missed in full reads as the code's half-frequency sub-harmonic (X's 2 frames: p² = 4 %
    # per period), so the codes take more periods than without dropout, the fast ones more of their own: over 40
    # sequences each code matches within 1.5 periods of Z (30 frames) in the median and 3 (60 frames) at most. The
    # decoy's codes (other frequencies and duties) are never taken for the pad's.
    rng = np.random.default_rng(3)
    target = [BlinkCode(2.0, 0.6), BlinkCode(1.0, 0.7), BlinkCode(0.5, 0.75)]
    decoys = [BlinkCode(1.25, 0.4), BlinkCode(2.5, 0.5), BlinkCode(1.0, 0.3)]
    for code, other in zip(target, decoys):
        ks = []
        for trial in range(40):
            t0 = rng.uniform(0, 4)
            seen = sampled(code, 120, t0) & (rng.random(120) >= 0.2)
            ks.append(decide(code, seen, 0.2)[0])
            seen = sampled(other, 120, t0) & (rng.random(120) >= 0.2)
            assert decide(code, seen, 0.2)[0] is None
        assert all(k is not None for k in ks) and np.median(ks) <= 30 and max(ks) <= 60, (code, ks)


def frame(cam, pads, t, k, rng_seed=0, **kw):
    return GeometricCamera(cam, np.random.default_rng(rng_seed + k), **kw).capture(state(t), pads, k)


def test_per_frame_status_and_collinearity_check(model, cam):
    pad = PlacedPad("t", model, np.zeros(3))
    f = frame(cam, [pad], 0.1, 1)  # all lit
    det = detect_pad(f.points_px, 0.5, model)
    obs = identify_active_markers(det, model)
    assert obs.status.tolist() == [VISIBLE] * 3
    for a, q in enumerate(model.active):
        assert f.truth.marker[obs.point_idx[a]] == q
    f = frame(cam, [pad], 0.4, 2)  # X off (2 Hz, on 0–0.3 s)
    obs = identify_active_markers(detect_pad(f.points_px, 0.5, model), model)
    assert obs.status.tolist() == [INVISIBLE, VISIBLE, VISIBLE]
    # A spurious point in X's sector (code [1,1,0,0]) but 20 px off the A–G line.
    det = detect_pad(f.points_px, 0.5, model)
    a_px, g_px = det.px("A"), det.px("G")
    mid = 0.5 * (a_px + g_px)
    nrm = np.array([-(g_px - a_px)[1], (g_px - a_px)[0]]) / np.linalg.norm(g_px - a_px)
    d_px = det.center_px
    off = mid + 20 * nrm * np.sign(nrm @ (d_px - mid))  # towards D, still in X's sector
    det2 = detect_pad(np.vstack([f.points_px, off]), 0.5, model)
    obs = identify_active_markers(det2, model)
    assert obs.status[0] == INVISIBLE and obs.n_code_matches[0] == 1 and obs.n_rejected[0] == 1
    strict = identify_active_markers(det2, model, strict=True)  # the paper: "invalid identification"
    assert strict.status.tolist() == [INVALID] * 3 and "off its line" in strict.reason
    # Two collinear candidates for X (X lit plus a spurious point on A–G): X is invalid.
    f = frame(cam, [pad], 0.1, 3)
    det = detect_pad(f.points_px, 0.5, model)
    extra = det.px("A") + 0.2 * (det.px("G") - det.px("A"))
    obs = identify_active_markers(detect_pad(np.vstack([f.points_px, extra]), 0.5, model), model)
    assert obs.status.tolist() == [INVALID, VISIBLE, VISIBLE]
    obs = identify_active_markers(Invalid("x", "too_few_points"), model)
    assert obs.status.tolist() == [UNKNOWN] * 3  # no detection says nothing about the LEDs


def test_status_with_a_missing_finder_and_out_of_view(model, cam):
    pad = PlacedPad("t", model, np.zeros(3))
    # A's blob missed: the corners of Eq. 16 and the lines of step 2 use A where the homography puts it.
    f = frame(cam, [pad], 0.1, 1)  # all lit
    keep = f.truth.marker != model.index("A")
    det = detect_pad(f.points_px[keep], 0.5, model)
    assert isinstance(det, Detected) and det.missing == ("A",)
    obs = identify_active_markers(det, model)
    assert obs.status.tolist() == [VISIBLE] * 3
    assert [f.truth.marker[keep][i] for i in obs.point_idx] == list(model.active)
    # The pad half out of the frame (the vehicle 4.5 m east of it at 10 m): C, Y and E are beyond the image's east
    # edge. A marker the frame cannot show is unknown, not off.
    s = state(0.1, p=(0.0, -9.0, -12.0), rpy=(0.0, 0.0, 0.0))
    f = GeometricCamera(cam, np.random.default_rng(2)).capture(s, [pad], 1)
    assert not {"C", "E", "Y"} & {model.names[m] for m in f.truth.marker}
    R_w_c, p_w_c = cam.camera_pose(s.R_wb, s.p_w)
    H = homography_dlt(model.pts_2d, cam.project(cam.world_to_camera(R_w_c, p_w_c, pad.markers_w())))
    det = detect_near(f.points_px, 0.5, model, H)
    assert isinstance(det, Detected) and set(det.missing) == {"C", "E"}
    ident = PadIdentifier(model, FS, camera=cam)
    st = ident.update(det, 1)
    by = {m.name: m.status for m in st.markers}
    assert by == {"X": VISIBLE, "Y": UNKNOWN, "Z": VISIBLE}
    assert ident.dropout == pytest.approx(0.5 / 6)  # the five finders in view all found, C and E not expected


def run(ident, cam, pads, n, t0=0.0, invalid_every=None, seed=0):
    out = []
    for k in range(n):
        f = frame(cam, pads, t0 + k / FS, k, seed)
        det = detect_pad(f.points_px, 0.5, ident.pad)
        if invalid_every and k % invalid_every == invalid_every - 1:
            det = Invalid("injected", "too_few_points")
        out.append(identify_pad(ident, det, k))
    return out


@pytest.mark.parametrize("clock", [0.0, 0.137, 0.61])
def test_identifies_target_with_bounded_latency(model, cam, clock):
    pad = PlacedPad("t", model, np.zeros(3), 0.2, clock_offset_s=clock)
    ident = PadIdentifier(model, FS)
    res = run(ident, cam, [pad], 60)
    assert res[-1].identified
    # The slowest marker Z has a 20-frame period: one complete period after a first edge takes ≤ 2·20 + 1 frames.
    assert res[-1].latency_frames <= 41
    first = next(r for r in res if r.identified)
    assert first.latency_frames == first.index + 1  # detected from frame 0 on
    for ms in res[-1].markers:
        code = model.blink[model.index(ms.name)]
        assert ms.matched is True
        assert ms.measurement.frequency_hz == pytest.approx(code.frequency_hz, rel=0.1)


def test_decoy_rejected(model, decoy, cam):
    on_ground = PlacedPad("d", decoy, np.zeros(3), 0.2)
    target_ident = PadIdentifier(model, FS)
    decoy_ident = PadIdentifier(decoy, FS)
    for k in range(120):
        f = frame(cam, [on_ground], k / FS, k)
        det = detect_pad(f.points_px, 0.5, model)  # same finder layout: detected either way
        assert isinstance(det, Detected)
        t = target_ident.update(det, k)
        d = decoy_ident.update(det, k)
    assert not t.identified and all(m.matched is False for m in t.markers)
    assert d.identified


def test_dropout_estimate_from_the_finders(model, cam):
    # Dropout 0.1 and every marker in view: the identifier counts the finders missed among those its detection's
    # homography puts in the frame. Detections need five of the seven, so the count is a binomial truncated at two
    # misses: its mean fraction is E[M | M ≤ 2] / 7 = 0.0888 (0.1 untruncated). Over 300 frames (2100 finders) the
    # estimate's σ is 0.0063.
    pad = PlacedPad("t", model, np.zeros(3), 0.2)
    ident = PadIdentifier(model, FS, camera=cam)
    g = GeometricCamera(cam, np.random.default_rng(5), dropout=0.1)
    s0 = state(0.0)
    R_w_c, p_w_c = cam.camera_pose(s0.R_wb, s0.p_w)
    H = homography_dlt(model.pts_2d, cam.project(cam.world_to_camera(R_w_c, p_w_c, pad.markers_w())))
    n_det = 0
    for k in range(300):
        det = detect_near(g.capture(state(k / FS), [pad], k).points_px, 0.5, model, H)
        n_det += isinstance(det, Detected)
        ident.update(det, k)
    m = np.arange(3)
    pmf = binom.pmf(m, 7, 0.1)
    assert n_det >= 0.95 * 300 * pmf.sum()
    assert ident.dropout == pytest.approx(float(m @ pmf / pmf.sum()) / 7, abs=4 * 0.0063)


def test_invalid_frames_and_gaps_are_unknown_samples(model, cam):
    # The paper restarts the analysis on every invalid frame, so with one every 15 frames Z's 20-frame period never
    # completes. Here an invalid frame or a skipped one is an unknown sample: the pad is identified anyway, later only
    # by what the missing samples would have shown.
    pad = PlacedPad("t", model, np.zeros(3))
    clean = run(PadIdentifier(model, FS), cam, [pad], 80)
    res = run(PadIdentifier(model, FS), cam, [pad], 80, invalid_every=15)
    assert res[-1].identified and res[-1].latency_frames <= clean[-1].latency_frames + 3
    assert all(m.status == UNKNOWN for m in res[14].markers)
    # Frames 12–19 skipped: they hold Z's whole off-interval (on 0–14, off 15–19), so Z is decided one period
    # later.
    ident = PadIdentifier(model, FS)
    for k in list(range(12)) + list(range(20, 80)):
        f = frame(cam, [pad], k / FS, k)
        s = ident.update(detect_pad(f.points_px, 0.5, model), k)
    assert s.identified and s.latency_frames <= clean[-1].latency_frames + 20


def test_identification_at_20_percent_dropout_on_camera_frames(model, decoy, cam):
    # The geometric camera misses each visible marker with p = 0.2; the tracker detects the pad with up to two
    # finders missing (85 % of the frames) and decodes the blinking. Hovering at 20 m, 20 sequences of random pad
    # yaw and blink clock. Without dropout the code of Z (20-frame period) is decided once its on- and
    # off-interval are seen whole: ≤ 2 periods + 1 frame. At 20 % an "off" sample weighs only ln(1/p) = 1.6 nats, so
    # the edges take longer to pin down: half the sequences within two periods, all within three. The decoy on
    # the ground instead is rejected in every sequence and never identified.
    lat, rej = [], []
    for seed in range(20):
        rng = np.random.default_rng(seed)
        yaw, clock = rng.uniform(-3, 3), rng.uniform(0, 2)
        for on_ground, out_list in ((model, lat), (decoy, rej)):
            pad = PlacedPad("p", on_ground, np.zeros(3), yaw, clock_offset_s=clock)
            g = GeometricCamera(cam, np.random.default_rng(100 + seed), dropout=0.2)
            tracker = PadTracker(model, FS, 0.5, camera=cam)
            first = frames = None
            for k in range(100):
                out = tracker.update(g.capture(state(k / FS, p=(0.5, -0.3, -20.0)), [pad], k).points_px, k)
                first = k if first is None and out.any_detected else first
                if on_ground is decoy:
                    assert not out.target_identified
                    if any(s.rejected for s in out.tracks):
                        frames = k - first + 1
                        break
                elif out.target_identified:
                    frames = k - first + 1
                    break
            out_list.append(frames)
    assert all(n is not None for n in lat) and np.median(lat) <= 41 and max(lat) <= 60
    assert all(n is not None for n in rej) and max(rej) <= 60


def test_decisions_are_final(model, decoy, cam):
    # Identified on the target, then the blinking turns into the decoy's: the codes stay matched (the tracker
    # treats identity as final for a track, and a decoy is told apart as its own track).
    ident = PadIdentifier(model, FS)
    run(ident, cam, [PlacedPad("t", model, np.zeros(3))], 50)
    assert ident.identified
    lat = ident.latency_frames
    for k in range(50, 90):
        f = frame(cam, [PlacedPad("d", decoy, np.zeros(3))], k / FS, k)
        ident.update(detect_pad(f.points_px, 0.5, model), k)
    assert ident.identified and ident.latency_frames == lat


def test_raster_pipeline_identifies_target(model, cam):
    """Rendered frames → OpenCV blobs → detection → identification, hovering at 12 m."""
    from landsim.sensors.camera import RasterCamera
    from landsim.vision.blobs import detect_blobs

    rc = RasterCamera(cam, np.random.default_rng(20))
    pad = PlacedPad("t", model, np.zeros(3), -0.6, clock_offset_s=0.33)
    ident = PadIdentifier(model, FS)
    for k in range(45):
        f = rc.capture(state(k / FS, p=(0.5, 0.3, -12.0)), [pad], k)
        b = detect_blobs(f.image)
        s = ident.update(detect_pad(b.centroids, float(b.sigma_px.max()), model), k)
    assert s.identified and s.latency_frames <= 41
