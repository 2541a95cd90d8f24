"""`landsim bench` rows of the ArUco pad: render, detection and pose per frame, side by side.

A descent over the `aruco-landing` pad from 20 m to 1 m (the camera, pad and AHRS-like attitude of the built-in) is
rendered frame by frame; the vision stage runs on each frame twice, once searching a region around the markers it
saw (the default) and once the whole frame, interleaved so that both see the same machine load. The target is the
whole frame's work, render + detection + pose, ≤ 5 ms with the region search.
"""
from __future__ import annotations

import time

import cv2
import numpy as np

from landsim.core.messages import AttitudeEstimate
from landsim.core.rotations import euler_to_quat
from landsim.scenarios.loader import camera_model, load_pads, load_scenario
from landsim.sensors.daylight import DaylightCamera
from landsim.sim.loop import component_rng
from landsim.studies.bench_vision import BenchRow
from landsim.vehicle.state import VehicleState
from landsim.vision.aruco import ArucoVision


def bench_aruco(quick: bool = False) -> list[BenchRow]:
    """Per-frame cost (ms, median over the descent) of rendering, region detection + pose and whole-frame
    detection + pose."""
    cv2.setNumThreads(1)  # one core per trial, as a campaign worker has
    sc = load_scenario("aruco-landing")
    model = camera_model(sc)
    pad = next(p for p, t in load_pads(sc) if t)
    cam = DaylightCamera(model, component_rng(0, "bench-camera"), illuminance_lux=sc.camera.illuminance_lux)
    roi, full = ArucoVision(model, pad.model), ArucoVision(model, pad.model, roi=False)
    n = 60 if quick else 200
    heights = np.linspace(20.0, 1.0, n)
    rng = np.random.default_rng(0)
    t_r, t_roi, t_full, found = [], [], [], 0
    for k, h in enumerate(heights):
        q = euler_to_quat(*np.radians(rng.normal(0.0, 2.0, 2)), 0.0)
        st = VehicleState(0.1 * k, np.array([0.2, -0.1, -h]), np.zeros(3), q, np.zeros(3), np.zeros(3), False)
        att = AttitudeEstimate(st.t, q, np.zeros(3), np.radians(0.3), np.radians(1.0))
        t0 = time.perf_counter()
        f = cam.capture(st, [pad], k)
        t1 = time.perf_counter()
        a = roi.process(f.onboard(), att)
        t2 = time.perf_counter()
        full.process(f.onboard(), att)
        t3 = time.perf_counter()
        t_r.append(t1 - t0)
        t_roi.append(t2 - t1)
        t_full.append(t3 - t2)
        found += bool(a.markers)
    ms = lambda v: 1e3 * float(np.median(v))  # noqa: E731
    r, d_roi, d_full = ms(t_r), ms(t_roi), ms(t_full)
    total = r + d_roi
    return [
        BenchRow("aruco", "daylight render (1024×768) per frame", r, "ms"),
        BenchRow("aruco", "region detection + IPPE and gravity-aided poses per frame", d_roi, "ms"),
        BenchRow("aruco", "whole-frame detection + poses per frame", d_full, "ms"),
        BenchRow("aruco", "render + region detection + poses per frame", total, "ms", "≤ 5", total <= 5.0),
        BenchRow("aruco", "whole-frame / region detection", d_full / d_roi, "ratio"),
        BenchRow("aruco", "frames with a marker found (20 → 1 m descent)", found / n, "fraction", "≥ 0.95", found / n >= 0.95),
    ]
