"""Benchmark of the vision front-end (not a test): speed per frame and blob accuracy against the known truth.

Run ``python -m landsim.studies.bench_vision`` (add ``--quick`` for a short run). Targets: the whole vision step
≤ 0.5 ms per frame in geometric mode (`GEOMETRIC_STEP_MS`) and ≤ 10 ms in raster mode.
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from landsim.core.rotations import euler_to_quat
from landsim.vehicle.state import VehicleState

#: Target of the geometric vision step (capture + detect + identify), ms of CPU per frame.
GEOMETRIC_STEP_MS = 0.5


@dataclass(frozen=True)
class BenchRow:
    """One benchmark figure.

    Attributes:
        section: group (``"geometric"``, ``"raster"``, ``"blobs"``, ...).
        name: what was measured.
        value: the figure.
        unit: its unit.
        target: the target as text (e.g. ``"≤ 2"``), or None.
        ok: whether the target is met, or None without a target.
    """

    section: str
    name: str
    value: float
    unit: str
    target: str | None = None
    ok: bool | None = None


def _state(t: float, p, rpy) -> VehicleState:
    return VehicleState(t, np.array(p, float), np.zeros(3), euler_to_quat(*rpy), np.zeros(3), np.zeros(3), False)


def _ms_per_call(fn: Callable[[int], object], n: int) -> float:
    """CPU time (ms) per call of fn(k), k = 0..n−1: the best of 5 blocks of process CPU time.

    CPU time rather than wall time because the benchmark shares its machine with other work: it is what the step
    costs, undisturbed by waiting for a core (the whole process's CPU, so OpenCV's worker threads count too).
    """
    fn(0)  # warm caches
    per = []
    block = max(n // 5, 1)
    for b in range(5):
        t = time.process_time()
        for k in range(b * block, (b + 1) * block):
            fn(k)
        per.append((time.process_time() - t) / block * 1e3)
    return float(np.min(per))


def bench_frontend(quick: bool = False) -> list[BenchRow]:
    """Measure the vision front-end.

    Rows: detection + identification ms per frame with 10 and 30 blobs; the whole geometric vision step
    (capture + detect + identify); raster render, blob detection and the whole raster vision step per 1024×768
    frame; blob centroid RMS error (px per axis) and mean predicted σ by height; detection rate with 20 spurious
    blobs per frame.
    """
    from landsim.core.camera import CameraModel
    from landsim.pads.pad import PlacedPad, load_default_pad
    from landsim.sensors.camera import GeometricCamera, RasterCamera
    from landsim.vision.blobs import detect_blobs
    from landsim.vision.detection import Detected, detect_pad
    from landsim.vision.identification import PadIdentifier

    n = 50 if quick else 300
    rows: list[BenchRow] = []
    model = load_default_pad()
    cam = CameraModel.from_fov()
    pad = PlacedPad("target", model, np.zeros(3), 0.3)
    fs = cam.rate_hz
    hover = [_state(k / fs, (0.5, -0.3, -20.0), (0.02, 0.05, 0.1)) for k in range(n)]

    # Geometric: detection + identification on pre-captured frames.
    for n_spur, label in ((0, "10 blobs"), (20, "30 blobs")):
        g = GeometricCamera(cam, np.random.default_rng(1))
        rng = np.random.default_rng(2)
        frames = []
        for k in range(n):
            f = g.capture(_state(0.1, (0.5, -0.3, -20.0), (0.02, 0.05, 0.1)), [pad], k)  # t = 0.1 s: all 10 lit
            pts = np.vstack([f.points_px, rng.uniform([0, 0], [cam.width, cam.height], (n_spur, 2))])
            frames.append(pts)
        ident = PadIdentifier(model, fs)
        ms = _ms_per_call(lambda k: ident.update(detect_pad(frames[k], 0.5, model), k), n)
        rows.append(BenchRow("geometric", f"detect + identify, {label}", ms, "ms CPU/frame"))

    g = GeometricCamera(cam, np.random.default_rng(3))
    ident = PadIdentifier(model, fs)

    def geo_step(k: int) -> None:
        f = g.capture(hover[k], [pad], k)
        ident.update(detect_pad(f.points_px, g.sigma_px, model), k)

    ms = _ms_per_call(geo_step, n)
    rows.append(BenchRow("geometric", "vision step (capture + detect + identify), 10 markers", ms, "ms CPU/frame",
                         f"≤ {GEOMETRIC_STEP_MS}", ms <= GEOMETRIC_STEP_MS))
    g30 = GeometricCamera(cam, np.random.default_rng(4), spurious_rate=20.0)
    ident30 = PadIdentifier(model, fs)

    def geo_step30(k: int) -> None:
        f = g30.capture(hover[k], [pad], k)
        ident30.update(detect_pad(f.points_px, g30.sigma_px, model), k)

    ms = _ms_per_call(geo_step30, n)
    rows.append(BenchRow("geometric", "vision step, 10 markers + Poisson(20) spurious", ms, "ms CPU/frame",
                         f"≤ {GEOMETRIC_STEP_MS}", ms <= GEOMETRIC_STEP_MS))

    # Detection rate and wrong namings with 20 spurious blobs over random views.
    rng = np.random.default_rng(5)
    gs = GeometricCamera(cam, np.random.default_rng(6), spurious_rate=20.0)
    n_full = n_det = n_wrong = 0
    for k in range(n):
        h = rng.uniform(5, 30)
        s = _state(0.1, (*(rng.uniform(-0.15, 0.15, 2) * h), -h),
                   (rng.uniform(-0.26, 0.26), rng.uniform(-0.26, 0.26), rng.uniform(-np.pi, np.pi)))
        f = gs.capture(s, [pad], k)
        if not set(model.finders) <= set(f.truth.marker.tolist()):
            continue
        n_full += 1
        det = detect_pad(f.points_px, 0.5, model)
        if isinstance(det, Detected):
            n_det += 1
            n_wrong += any(f.truth.marker[det.finder_idx[i]] != i for i in model.finders)
    rows.append(BenchRow("geometric", "detection rate, 20 spurious blobs, pad fully in view", n_det / max(n_full, 1),
                         "fraction"))
    rows.append(BenchRow("geometric", "wrong namings, 20 spurious blobs", float(n_wrong), "frames", "0",
                         n_wrong == 0))

    # Raster: render, blobs, whole step.
    nr = 20 if quick else 100
    rc = RasterCamera(cam, np.random.default_rng(7))
    ms = _ms_per_call(lambda k: rc.capture(hover[k], [pad], k), nr)
    rows.append(BenchRow("raster", "render 1024×768 frame, 10 LEDs", ms, "ms CPU/frame", "≈ 1"))
    rcb = RasterCamera(cam, np.random.default_rng(8), motion_blur=True)
    moving = [VehicleState(s.t, s.p_w, np.array([5.0, 0.0, 2.0]), s.q_wb, np.array([0.2, 0.1, 0.0]), s.f_b, False)
              for s in hover]
    ms = _ms_per_call(lambda k: rcb.capture(moving[k], [pad], k), nr)
    rows.append(BenchRow("raster", "render with motion blur (5 m/s, 0.2 rad/s)", ms, "ms CPU/frame"))
    imgs = [rc.capture(hover[k], [pad], k).image for k in range(nr)]
    ms = _ms_per_call(lambda k: detect_blobs(imgs[k]), nr)
    rows.append(BenchRow("raster", "blob detection 1024×768", ms, "ms CPU/frame"))
    identr = PadIdentifier(model, fs)

    def raster_step(k: int) -> None:
        f = rc.capture(hover[k], [pad], k)
        b = detect_blobs(f.image)
        sig = float(np.max(b.sigma_px)) if len(b) else 0.5
        identr.update(detect_pad(b.centroids, sig, model), k)

    ms = _ms_per_call(raster_step, nr)
    rows.append(BenchRow("raster", "vision step (render + blobs + detect + identify)", ms, "ms CPU/frame", "≤ 10",
                         ms <= 10.0))

    # Blob centroid accuracy by height (range ≈ height for a downward camera).
    rng = np.random.default_rng(9)
    rcacc = RasterCamera(cam, np.random.default_rng(10))
    for h in (4.0, 10.0, 20.0, 30.0, 50.0, 80.0):
        errs, sig = [], []
        for k in range(10 if quick else 40):
            s = _state(0.1, (*rng.uniform(-1, 1, 2), -h), tuple(rng.uniform(-0.05, 0.05, 3)))
            f = rcacc.capture(s, [pad], k)
            b = detect_blobs(f.image)
            tp = f.truth.px[f.truth.visible & (f.truth.lit_fraction > 0)]
            if not len(b) or not len(tp):
                continue
            d = np.linalg.norm(b.centroids[None] - tp[:, None], axis=2)
            j = d.argmin(axis=1)
            ok = d[np.arange(len(tp)), j] < 3.0
            errs.append(b.centroids[j[ok]] - tp[ok])
            sig.append(b.sigma_px[j[ok]])
        e = np.concatenate(errs)
        rows.append(BenchRow("blobs", f"centroid RMS error per axis at {h:.0f} m", float(np.sqrt(np.mean(e**2))), "px"))
        rows.append(BenchRow("blobs", f"mean predicted σ at {h:.0f} m", float(np.mean(np.concatenate(sig))), "px"))
    return rows


def format_rows(rows: list[BenchRow]) -> str:
    """Plain-text table of benchmark rows."""
    out = []
    for r in rows:
        tgt = ""
        if r.target is not None:
            tgt = f"  target {r.target}" + ("" if r.ok is None else (": ok" if r.ok else ": MISSED"))
        out.append(f"{r.section:10s} {r.name:58s} {r.value:10.4f} {r.unit}{tgt}")
    return "\n".join(out)


if __name__ == "__main__":
    print(format_rows(bench_frontend(quick="--quick" in sys.argv)))
