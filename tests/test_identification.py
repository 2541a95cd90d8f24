"""Pad identification (paper §4.2): per-frame active-marker status, blink measurement, restarts, decoy rejection."""
from __future__ import annotations

import numpy as np
import pytest

from landsim.core.camera import CameraModel
from landsim.core.rotations import euler_to_quat
from landsim.pads.pad import BlinkCode, PlacedPad, blink_on_fraction, decoy_pad_path, load_default_pad, load_pad
from landsim.sensors.camera import GeometricCamera
from landsim.vehicle.state import VehicleState
from landsim.vision.detection import Detected, Invalid, detect_pad
from landsim.vision.identification import (
    INVALID,
    INVISIBLE,
    VISIBLE,
    PadIdentifier,
    identify_active_markers,
    identify_pad,
    measure_blink,
)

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


def test_measure_blink_exact_codes():
    for f, d in ((2.0, 0.6), (1.0, 0.7), (0.5, 0.75)):
        m = measure_blink(sampled(BlinkCode(f, d), 60), FS)
        assert m.frequency_hz == pytest.approx(f) and m.duty == pytest.approx(d)
    assert measure_blink(np.ones(30, int), FS) is None  # a steady light has no period
    assert measure_blink(np.array([0, 1, 1, 1, 0]), FS) is None  # one rise and one fall: no complete period


@pytest.mark.parametrize("f, d, t0", [(1.3, 0.45, 0.0), (2.7, 0.3, 0.037), (0.8, 0.55, 0.21)])
def test_measure_blink_incommensurate_within_sampling_bound(f, d, t0):
    m = measure_blink(sampled(BlinkCode(f, d), 80, t0), FS)
    # Edges are located to one frame: the span of n periods is within 1 frame of n·fs/f, the duty within n/span.
    assert abs(m.span_frames - m.n_periods * FS / f) <= 1.0
    assert abs(m.duty - d) <= m.n_periods / m.span_frames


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
    assert obs.status.tolist() == [INVALID] * 3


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


def test_restart_on_invalid(model, cam):
    pad = PlacedPad("t", model, np.zeros(3))
    clean = run(PadIdentifier(model, FS), cam, [pad], 80)
    # An invalid frame every 15 frames: Z's 20-frame period never completes, so the pad is never identified,
    # while X (5 frames) and Y (10 frames) are still measured between the restarts.
    res = run(PadIdentifier(model, FS), cam, [pad], 80, invalid_every=15)
    last = res[-1]
    by = {m.name: m for m in last.markers}
    assert not any(r.identified for r in res)
    assert by["X"].matched and by["Y"].matched and by["Z"].measurement is None
    assert by["X"].restarts == 80 // 15
    assert clean[-1].identified
    # A single invalid frame after X's first measurement restarts its analysis and delays identification.
    ident = PadIdentifier(model, FS)
    lat = None
    for k in range(80):
        f = frame(cam, [pad], k / FS, k)
        det = Invalid("injected", "x") if k == 25 else detect_pad(f.points_px, 0.5, model)
        s = ident.update(det, k)
        if k == 25:
            assert all(m.n_samples == 0 and m.status == INVALID for m in s.markers)
        lat = s.latency_frames
    assert lat is not None and lat > clean[-1].latency_frames


def test_frame_gap_restarts(model, cam):
    pad = PlacedPad("t", model, np.zeros(3))
    ident = PadIdentifier(model, FS)
    for k in list(range(12)) + list(range(20, 25)):
        f = frame(cam, [pad], k / FS, k)
        s = ident.update(detect_pad(f.points_px, 0.5, model), k)
    assert all(m.restarts == 1 and m.n_samples == 5 for m in s.markers)


def test_identification_lost_when_codes_change(model, decoy, cam):
    # Identified on the target, then the blinking turns into the decoy's: new periods contradict the code.
    ident = PadIdentifier(model, FS)
    run(ident, cam, [PlacedPad("t", model, np.zeros(3))], 50)
    assert ident.identified
    for k in range(50, 90):
        f = frame(cam, [PlacedPad("d", decoy, np.zeros(3))], k / FS, k)
        ident.update(detect_pad(f.points_px, 0.5, model), k)
    assert not ident.identified
    assert ident.latency_frames is not None  # the first identification's latency is kept for the report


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
