"""Pad detection (paper §4.1): correct naming in geometric and rendered frames, robustness, each failure mode."""
from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from landsim.core.camera import CameraModel
from landsim.core.rotations import euler_to_quat
from landsim.pads.pad import PlacedPad, cross2, decoy_pad_path, load_default_pad, load_pad, pad_from_dict
from landsim.sensors.camera import GeometricCamera, RasterCamera
from landsim.vehicle.state import VehicleState
from landsim.vision.blobs import detect_blobs
from landsim.vision.detection import (
    Detected,
    Invalid,
    apply_homography,
    collinear_sets,
    detect_near,
    detect_pad,
    detect_pads,
    homography_dlt,
)
from landsim.vision.identification import identify_active_markers


def state(p, rpy=(0.0, 0.0, 0.0), t=0.1) -> VehicleState:
    return VehicleState(t, np.array(p, float), np.zeros(3), euler_to_quat(*rpy), np.zeros(3), np.zeros(3), False)


@pytest.fixture(scope="module")
def model():
    return load_default_pad()


@pytest.fixture(scope="module")
def cam():
    return CameraModel.from_fov()


def assert_named_right(det: Detected, truth_marker: np.ndarray):
    """Every finder marker named by the detector is the one the camera drew at that point."""
    for i in det.pad.finders:
        if det.finder_idx[i] >= 0:
            assert truth_marker[det.finder_idx[i]] == i, det.pad.names[i]


def random_view(rng):
    """A view from 5–30 m, the pad anywhere in the central image, yaw any, tilt up to 15°."""
    h = rng.uniform(5.0, 30.0)
    rpy = (rng.uniform(-0.26, 0.26), rng.uniform(-0.26, 0.26), rng.uniform(-math.pi, math.pi))
    return h, rpy, rng.uniform(-0.15, 0.15, 2) * h


def test_detects_and_names_every_finder_over_random_views(model, cam):
    rng = np.random.default_rng(0)
    g = GeometricCamera(cam, np.random.default_rng(1), sigma_px=0.5)
    pad = PlacedPad("t", model, np.zeros(3), 0.0)
    n_det = n_full = 0
    for k in range(300):
        h, rpy, xy = random_view(rng)
        f = g.capture(state([xy[0], xy[1], -h], rpy, t=rng.uniform(0, 4)), [pad], k)
        full = set(model.finders) <= set(f.truth.marker.tolist())
        det = detect_pad(f.points_px, 0.5, model)
        if isinstance(det, Detected):
            n_det += 1
            assert_named_right(det, f.truth.marker)
        n_full += full
    # Each true marker passes each 4σ gate with probability 1 − 6e-5; with ~10 gates per frame a few misses in
    # 300 frames would be expected at most (binomial mean < 0.3, allow 3).
    assert n_full >= 250
    assert n_det >= n_full - 3


def test_robust_to_spurious_blobs(model, cam):
    rng = np.random.default_rng(2)
    g = GeometricCamera(cam, np.random.default_rng(3), sigma_px=0.5, spurious_rate=20.0)
    pad = PlacedPad("t", model, np.zeros(3), 0.0)
    n_det = n_full = 0
    for k in range(60):
        h, rpy, xy = random_view(rng)
        f = g.capture(state([xy[0], xy[1], -h], rpy, t=0.1), [pad], k)
        det = detect_pad(f.points_px, 0.5, model)
        n_full += set(model.finders) <= set(f.truth.marker.tolist())
        if isinstance(det, Detected):
            n_det += 1
            assert_named_right(det, f.truth.marker)  # never a wrong naming
    # A spurious point inside a finder marker's 4σ gate (area ≈ 20 px² of 786 432) is rare: ≥ 90 % detected.
    assert n_det >= 0.9 * n_full


def test_tolerance_follows_declared_noise(model, cam):
    # With a declared σ ten times smaller than the real noise, the gates reject almost every frame: they are
    # derived from σ, not loose constants.
    g = GeometricCamera(cam, np.random.default_rng(4), sigma_px=1.0)
    pad = PlacedPad("t", model, np.zeros(3), 0.5)
    res = [detect_pad(g.capture(state([0, 0, -20.0]), [pad], k).points_px, 0.1, model) for k in range(40)]
    assert sum(isinstance(r, Detected) for r in res) <= 4
    assert sum(isinstance(r, Detected) for r in
               [detect_pad(g.capture(state([0, 0, -20.0]), [pad], k).points_px, 1.0, model) for k in range(40)]) >= 38


def test_clockwise_and_identity_codes_in_rendered_image(model, cam):
    """docs/pad_format.md, "Clockwise in an image", on a rendered raster frame: blobs → detection → identity codes."""
    rc = RasterCamera(cam, np.random.default_rng(5))
    for yaw, rpy in ((0.0, (0.0, 0.0, 0.0)), (2.2, (0.1, -0.2, 0.7)), (-1.0, (-0.15, 0.1, -2.5))):
        pad = PlacedPad("t", model, np.array([1.0, -1.0, 0.0]), yaw)
        f = rc.capture(state([0.0, 0.0, -14.0], rpy, t=0.1), [pad], 1)  # t = 0.1 s: X, Y, Z all lit
        b = detect_blobs(f.image)
        det = detect_pad(b.centroids, float(b.sigma_px.max()), model)
        assert isinstance(det, Detected)
        for i in model.finders:  # each named finder blob is at that marker's true projection
            assert np.hypot(*(det.px_by_marker[i] - f.truth.px[i])) < 0.5
        d, a, e = det.center_px, det.px("A"), det.px("E")
        assert cross2(a - d, e - d) > 0  # D→A to D→E: positive cross product in pixels (y down)
        obs = identify_active_markers(det, model)
        assert obs.status.tolist() == [1, 1, 1]
        for k, q in enumerate(model.active):
            assert np.hypot(*(obs.px[k] - f.truth.px[q])) < 0.5
    # Heading north, level: the image looks like a map (north up, east right), so D→A (up-left) turning to D→E
    # (up-right) is clockwise on screen, and C and G are the two markers at the bottom of the image.
    pad = PlacedPad("t", model, np.zeros(3), 0.0)
    f = rc.capture(state([0.0, 0.0, -14.0], t=0.1), [pad], 1)
    b = detect_blobs(f.image)
    det = detect_pad(b.centroids, float(b.sigma_px.max()), model)
    a, e, d = det.px("A"), det.px("E"), det.center_px
    assert a[1] < d[1] and e[1] < d[1] and a[0] < d[0] < e[0]
    bottom = np.argsort(-b.centroids[:, 1])[:2]
    assert {model.names[i] for i in range(model.n_markers)
            if model.roles[i] == "finder" and det.finder_idx[i] in bottom.tolist()} == {"C", "G"}


def test_failure_too_few_points(model):
    # The finders in file order (D, A, E, C, G, B, F) as pixels: six are a view with F missing, five are too few
    # (and six too few in the paper's strict mode).
    pts = model.pts_2d[list(model.finders)] * 20
    r = detect_pad(pts[:5], 0.5, model)
    assert isinstance(r, Invalid) and r.code == "too_few_points"
    r = detect_pad(pts[:6], 0.5, model, strict=True)
    assert isinstance(r, Invalid) and r.code == "too_few_points"


def test_failure_no_collinear_sets(model):
    pts = np.random.default_rng(6).uniform(0, 1000, (12, 2))
    r = detect_pad(pts, 0.5, model)
    assert isinstance(r, Invalid) and r.code == "no_collinear_sets"


def test_failure_sets_not_sharing_a_point(model):
    # Two sets of four with the pad's cross ratio 1.5 (positions 0, 1, 2, 4 along each line), on lines that meet
    # at none of the points.
    pts = np.array([[0, 0], [50, 0], [100, 0], [200, 0], [0, 100], [30, 130], [60, 160], [120, 220], [400, 30.0]])
    r = detect_pad(pts, 0.5, model)
    assert isinstance(r, Invalid) and r.code == "no_shared_marker"


def test_failure_shared_point_at_an_end(model):
    pts = np.array([[0, 0], [50, 0], [100, 0], [200, 0], [-60, -60], [-30, -30], [60, 60], [30, 200.0]])
    r = detect_pad(pts, 0.5, model)
    assert isinstance(r, Invalid) and r.code == "order"


def test_failure_rotation_undecidable(model):
    # Two exact lines of four through D, 3° apart (lone markers 100 px from D): still two distinct collinear sets
    # at σ = 0.5 px, but their cross product 100²·sin 3° = 523 px² is inside its 4σ gate 4·0.5·√2·200 = 566 px²,
    # so which set is A's cannot be told. At 6° it can.
    s = np.array([-100.0, 50.0, 100.0])
    for deg, expect in ((3.0, "rotation"), (6.0, None)):
        th = math.radians(deg)
        u1, u2 = np.array([1.0, 0.0]), np.array([math.cos(th), math.sin(th)])
        pts = np.vstack([[0.0, 0.0], s[:, None] * u1, s[:, None] * u2]) + [500.0, 400.0]
        r = detect_pad(pts, 0.5, model)
        if expect:
            assert isinstance(r, Invalid) and r.code == expect
        else:
            assert isinstance(r, Detected)


def test_failure_cross_ratio_of_another_layout(model, cam):
    # A pad with B and F moved halfway to D (cross ratios 2.5): same collinearity, wrong cross ratio.
    import copy
    import tomllib

    from landsim.pads.pad import default_pad_path
    with open(default_pad_path(), "rb") as fh:
        doc = tomllib.load(fh)
    doc = copy.deepcopy(doc)
    for m in doc["marker"]:
        if m["name"] in ("B", "F", "Z"):
            m["x"] = -0.5
            m["y"] = {"B": 0.5, "F": -0.5, "Z": 0.0}[m["name"]]
    other = pad_from_dict(doc)
    f = GeometricCamera(cam, np.random.default_rng(7)).capture(state([0, 0, -15.0], t=0.4),
                                                               [PlacedPad("o", other, np.zeros(3))], 0)
    r = detect_pad(f.points_px, 0.5, model)
    assert isinstance(r, Invalid) and r.code == "cross_ratio" and "expected [1.5, 1.5]" in r.reason
    assert isinstance(detect_pad(f.points_px, 0.5, other), Detected)


def test_strict_mode_needs_exactly_two_sets(model, cam):
    pad = PlacedPad("t", model, np.zeros(3), 0.0)
    f = GeometricCamera(cam, np.random.default_rng(8)).capture(state([0, 0, -15.0], t=0.4), [pad], 0)
    line = np.array([[100.0, 700.0], [200.0, 705.0], [300.0, 710.0], [400.0, 715.0]])  # a row of street lamps
    pts = np.vstack([f.points_px, line])
    truth = np.concatenate([f.truth.marker, [-1] * 4])
    r = detect_pad(pts, 0.5, model, strict=True)
    assert isinstance(r, Invalid) and r.code == "not_two_sets"
    det = detect_pad(pts, 0.5, model)
    assert isinstance(det, Detected)
    assert_named_right(det, truth)


def test_two_pads_in_view(model, cam):
    decoy = load_pad(decoy_pad_path(), 10.0)
    pads = [PlacedPad("t", model, np.array([-5.0, 0.0, 0.0])), PlacedPad("d", decoy, np.array([5.0, 0.0, 0.0]), 0.4)]
    f = GeometricCamera(cam, np.random.default_rng(9)).capture(state([0, 0, -25.0], t=0.4), pads, 0)
    r = detect_pad(f.points_px, 0.5, model)
    assert isinstance(r, Invalid) and r.code == "ambiguous"
    dets = detect_pads(f.points_px, 0.5, model)
    assert len(dets) == 2
    for det in dets:
        pads_seen = {int(f.truth.pad[det.finder_idx[i]]) for i in model.finders}
        assert len(pads_seen) == 1  # each candidate is made of one pad's markers
        assert_named_right(det, f.truth.marker)
    # near_px picks the candidate whose D is nearest: the target's D is north of the image centre.
    d_t = f.truth.px[(f.truth.pad == 0) & (f.truth.marker == model.center)][0]
    pick = detect_pad(f.points_px, 0.5, model, near_px=d_t + 3.0)
    assert isinstance(pick, Detected) and np.allclose(pick.center_px, f.points_px[
        np.flatnonzero((f.truth.pad == 0) & (f.truth.marker == model.center))[0]])


def test_collinear_sets_vectorised_finds_true_sets_among_30(model, cam):
    g = GeometricCamera(cam, np.random.default_rng(10), spurious_rate=0.0)
    pad = PlacedPad("t", model, np.zeros(3), 0.3)
    f = g.capture(state([0, 0, -20.0], t=0.1), [pad], 0)
    pts = np.vstack([f.points_px, np.random.default_rng(11).uniform(0, 768, (20, 2))])
    sets, _ = collinear_sets(pts, 0.5)
    idx = {int(np.flatnonzero(f.truth.marker == i)[0]) for i in model.finder_sets[0]}
    jdx = {int(np.flatnonzero(f.truth.marker == i)[0]) for i in model.finder_sets[1]}
    found = [set(s.tolist()) for s in sets]
    assert idx in found and jdx in found


def test_distorted_camera_detects_after_undistortion(model):
    # Strong barrel distortion bends the pad's lines near the image border; detection runs on undistorted pixels.
    cam = CameraModel.from_fov(dist=np.array([-0.25, 0.06, 0.0, 0.0, 0.0]))
    pad = PlacedPad("t", model, np.array([4.0, 5.0, 0.0]), 0.4)
    f = GeometricCamera(cam, np.random.default_rng(12)).capture(state([0, 0, -9.0], t=0.1), [pad], 0)
    assert set(model.finders) <= set(f.truth.marker.tolist())
    raw = detect_pad(f.points_px, 0.5, model)
    assert isinstance(raw, Invalid)  # the raw (distorted) points are not collinear within the noise
    det = detect_pad(cam.undistort_px(f.points_px), 0.5, model)
    assert isinstance(det, Detected)
    assert_named_right(det, f.truth.marker)


def true_homography(cam: CameraModel, s: VehicleState, pad: PlacedPad) -> np.ndarray:
    """The exact pad-plane → pixel homography of a view (for a prediction to perturb)."""
    R_w_c, p_w_c = cam.camera_pose(s.R_wb, s.p_w)
    return homography_dlt(pad.model.pts_2d, cam.project(cam.world_to_camera(R_w_c, p_w_c, pad.markers_w())))


def test_detects_with_one_finder_missing_from_scratch(model, cam):
    # One finder's blob removed (each of A…G but D in turn), random views and blink times. From scratch a
    # candidate missing a finder needs two lit active markers where its homography predicts them (the look-alikes
    # of the layout have one): with those, every such view is detected, and no naming is ever wrong.
    rng = np.random.default_rng(20)
    g = GeometricCamera(cam, np.random.default_rng(21), sigma_px=0.5)
    pad = PlacedPad("t", model, np.zeros(3), 0.0)
    n_views = n_det = 0
    for k in range(400):
        h, rpy, xy = random_view(rng)
        f = g.capture(state([xy[0], xy[1], -h], rpy, t=rng.uniform(0, 4)), [pad], k)
        seen = set(f.truth.marker.tolist())
        if not set(model.finders) <= seen:
            continue
        drop = model.finders[1 + k % 6]
        keep = f.truth.marker != drop
        det = detect_pad(f.points_px[keep], 0.5, model)
        if isinstance(det, Detected):
            assert det.missing == (model.names[drop],)
            assert_named_right(det, f.truth.marker[keep])
        if len(seen & set(model.active)) >= 2:
            n_views += 1
            n_det += isinstance(det, Detected)
    assert n_views >= 150 and n_det >= n_views - 3  # 4σ gates: a few true misses at most


def test_no_subset_of_the_markers_is_misnamed(model):
    # Every subset of the ten markers a frame can show (finders missed, active markers lit or not), in three
    # perspective views: each candidate from scratch names its finders right. The layout's look-alikes (the lit X
    # and Y standing in for finders of a pad turned by 45°, with one active marker supported) must all be refused.
    views = [np.array([[30.0, 4.0, 500.0], [-3.0, 28.0, 380.0], [0.004, -0.006, 1.0]]),
             np.array([[12.0, 25.0, 300.0], [-22.0, 9.0, 420.0], [-0.008, 0.002, 1.0]]),
             np.array([[40.0, -2.0, 600.0], [1.0, 38.0, 300.0], [0.0, 0.01, 1.0]])]
    n_cand = 0
    for H in views:
        px = apply_homography(H, model.pts_2d)[0]
        for mask in range(1 << model.n_markers):
            vis = [i for i in range(model.n_markers) if mask >> i & 1]
            if len(vis) < 6:
                continue
            res = detect_pads(px[vis], 0.5, model)
            for det in [] if isinstance(res, Invalid) else res:
                n_cand += 1
                assert_named_right(det, np.array(vis))
    assert n_cand >= 3 * 25  # the complete views (8 subsets each) and the supported partial ones


def test_detect_near_with_two_finders_missing(model, cam):
    # A tracked pad's prediction (the true homography, off by a 10 px shift and a 1° turn, as a frame's motion or
    # an attitude error leaves it) names the blobs with any two finders missing, D included. When both come from
    # one set, the five left are a line and a point; the lit active markers then join the fit, and without them
    # the homography is underdetermined: refused, never guessed.
    rng = np.random.default_rng(22)
    g = GeometricCamera(cam, np.random.default_rng(23), sigma_px=0.5)
    pad = PlacedPad("t", model, np.zeros(3), 0.4)
    c, s_ = math.cos(0.017), math.sin(0.017)
    turn = np.array([[c, -s_, 10.0 + 512 * (1 - c)], [s_, c, 10.0 - 512 * s_], [0.0, 0.0, 1.0]])
    n_tried = 0
    for k, (i, j) in enumerate(itertools.combinations(model.finders, 2)):
        for t, lit in ((0.1, True), (0.45, False)):  # t = 0.1 s: X, Y, Z lit; 0.45 s: X off
            st = state([rng.uniform(-2, 2), rng.uniform(-2, 2), -rng.uniform(10.0, 25.0)], (0.05, -0.04, 0.3), t=t)
            f = g.capture(st, [pad], k)
            keep = ~np.isin(f.truth.marker, [i, j])
            det = detect_near(f.points_px[keep], 0.5, model, turn @ true_homography(cam, st, pad))
            one_set = {i, j} <= set(model.finder_sets[0][:1] + model.finder_sets[0][2:]) or \
                {i, j} <= set(model.finder_sets[1][:1] + model.finder_sets[1][2:])
            n_lit = len(set(f.truth.marker.tolist()) & set(model.active))
            if one_set and n_lit == 0:
                assert isinstance(det, Invalid) and det.code == "homography"
                continue
            n_tried += 1
            assert isinstance(det, Detected), (model.names[i], model.names[j], t, det)
            assert set(det.missing) == {model.names[i], model.names[j]}
            assert_named_right(det, f.truth.marker[keep])
            assert np.max(np.abs(det.pred_px[[i, j]] - f.truth.px[np.isin(f.truth.marker, [i, j])][np.argsort(
                f.truth.marker[np.isin(f.truth.marker, [i, j])])])) < 5.0  # the missing ones predicted (σ-level)
    assert n_tried >= 36


def test_detect_near_with_three_finders_missing_names_right_or_refuses(model, cam):
    # A tracked pad (the tracker's max_missing=3) with any three finders missing: the four left and the lit active
    # markers must name five points that fix the homography and leave its residual two degrees of freedom; then
    # every named blob is the right marker, otherwise the frame is refused. The default (two) refuses them all.
    rng = np.random.default_rng(24)
    g = GeometricCamera(cam, np.random.default_rng(25), sigma_px=0.5)
    pad = PlacedPad("t", model, np.zeros(3), 0.4)
    c, s_ = math.cos(0.017), math.sin(0.017)
    turn = np.array([[c, -s_, 10.0 + 512 * (1 - c)], [s_, c, 10.0 - 512 * s_], [0.0, 0.0, 1.0]])
    n_ok = n_refused = 0
    for k, gone in enumerate(itertools.combinations(model.finders, 3)):
        for t in (0.1, 0.45, 0.95):  # X, Y, Z lit; X off; X and Y off
            st = state([rng.uniform(-2, 2), rng.uniform(-2, 2), -rng.uniform(10.0, 25.0)], (0.05, -0.04, 0.3), t=t)
            f = g.capture(st, [pad], k)
            keep = ~np.isin(f.truth.marker, gone)
            H = turn @ true_homography(cam, st, pad)
            assert isinstance(detect_near(f.points_px[keep], 0.5, model, H), Invalid)
            det = detect_near(f.points_px[keep], 0.5, model, H, max_missing=3)
            if isinstance(det, Invalid):
                n_refused += 1
                continue
            n_ok += 1
            assert set(det.missing) == {model.names[i] for i in gone}
            assert_named_right(det, f.truth.marker[keep])
    assert n_ok >= 40 and n_refused >= 1


def test_more_blobs_than_a_bitmask_holds(model, cam):
    # A night frame with street lights: the pad and 140 other blobs (the detector once packed a frame's points
    # into an int64, 62 at most). The pad is found and named right.
    pad = PlacedPad("t", model, np.zeros(3), 0.3)
    f = GeometricCamera(cam, np.random.default_rng(24)).capture(state([0.5, -0.3, -20.0], t=0.1), [pad], 0)
    pts = np.vstack([f.points_px, np.random.default_rng(25).uniform([0, 0], [cam.width, cam.height], (140, 2))])
    det = detect_pad(pts, 0.5, model)
    assert isinstance(det, Detected) and not det.missing
    assert_named_right(det, np.concatenate([f.truth.marker, np.full(140, -1)]))
