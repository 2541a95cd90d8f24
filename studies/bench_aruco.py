"""`landsim bench` rows of the ArUco pad: render, detection and pose per frame, each timed on its own.

A descent over the `aruco-landing` pad from 20 m to 1 m (the camera, pad and illuminance of the built-in, a few
degrees of tilt, a slow drift so motion blur is drawn) is rendered frame by frame, and the vision stage runs on each
frame: the detector in its region around the markers it saw (the whole frame every `vision.aruco.FULL_FRAME_EVERY`
frames, and on the first), then the IPPE-square pose of each marker, as the paper's algorithms use them. The same
frames go through a second stage that searches the whole frame every time, and a third that also solves the
gravity-aided fix for the relative-navigation filter (what `vision-landing` on the ArUco pad runs); the sampled IPPE
covariance (computed only when read, `vision.aruco.ArucoVision.sampled_cov`) is timed on the first markers.

Times are CPU time of this process (``time.process_time``; OpenCV on one thread, as a campaign worker): on the shared
machine wall time counts the other processes' turns too. The target is the paper's per-frame work, render + region
detection + IPPE-square poses, ≤ 5 ms (median over the descent).
"""
from __future__ import annotations

import time

import cv2
import numpy as np

from landsim.core.messages import AttitudeEstimate
from landsim.core.rotations import euler_to_quat, quat_to_dcm
from landsim.scenarios.loader import camera_model, load_pads, load_scenario
from landsim.sensors.daylight import DaylightCamera
from landsim.sim.loop import component_rng
from landsim.studies.bench_vision import BenchRow
from landsim.vehicle.state import VehicleState
from landsim.vision.aruco import ArucoVision

#: Sampled covariances timed (the first markers of the descent).
COV_TIMED = 10


def bench_aruco(quick: bool = False) -> list[BenchRow]:
    """Per-frame CPU time (ms; median over the descent, and its 90th percentile) of rendering, region detection and
    IPPE-square poses, and of the alternatives beside them."""
    cv2.setNumThreads(1)  # one core per trial, as a campaign worker has
    clock = time.process_time
    sc = load_scenario("aruco-landing")
    model = camera_model(sc)
    pad = next(p for p, t in load_pads(sc) if t)
    cam = DaylightCamera(model, component_rng(0, "bench-camera"), illuminance_lux=sc.camera.illuminance_lux)
    roi = ArucoVision(model, pad.model, solver=None)
    full = ArucoVision(model, pad.model, roi=False, solver=None)
    fused = ArucoVision(model, pad.model, solver="gravity_aided")
    n = 60 if quick else 200
    heights = np.linspace(20.0, 1.0, n)
    rng = np.random.default_rng(0)
    t_r, t_d, t_p, t_full, t_ga, t_cov, found = [], [], [], [], [], [], 0
    for k, h in enumerate(heights):
        q = euler_to_quat(*np.radians(rng.normal(0.0, 2.0, 2)), 0.0)
        st = VehicleState(0.1 * k, np.array([0.2, -0.1, -h]), np.array([0.4, 0.2, 0.5]), q, np.zeros(3), np.zeros(3),
                          False)
        att = AttitudeEstimate(st.t, q, np.zeros(3), np.radians(0.3), np.radians(1.0))
        R_w_c = quat_to_dcm(q) @ model.R_bc
        t0 = clock()
        f = cam.capture(st, [pad], k)
        t1 = clock()
        img = f.onboard().image
        dets, _ = roi.detect(img, k, R_w_c)
        t2 = clock()
        obs = roi.poses(dets, att)
        t3 = clock()
        full.process(f.onboard(), att)
        t4 = clock()
        fused.process(f.onboard(), att)
        t5 = clock()
        if len(t_cov) < COV_TIMED:
            for o in obs[:COV_TIMED - len(t_cov)]:
                c0 = clock()
                _ = o.cov
                t_cov.append(clock() - c0)
        t_r.append(t1 - t0)
        t_d.append(t2 - t1)
        t_p.append(t3 - t2)
        t_full.append(t4 - t3)
        t_ga.append(t5 - t4)
        found += bool(obs)
    ms = lambda v: 1e3 * float(np.median(v))  # noqa: E731
    total = np.add(np.add(t_r, t_d), t_p)
    med, p90 = ms(total), 1e3 * float(np.percentile(total, 90))
    return [
        BenchRow("aruco", "daylight render (1024×768) per frame", ms(t_r), "ms"),
        BenchRow("aruco", "region detection (cv2.aruco.ArucoDetector) per frame", ms(t_d), "ms"),
        BenchRow("aruco", "IPPE-square poses per frame (all markers found)", ms(t_p), "ms"),
        BenchRow("aruco", "render + region detection + IPPE-square poses per frame", med, "ms", "≤ 5", med <= 5.0),
        BenchRow("aruco", "  the same, 90th percentile over the descent", p90, "ms"),
        BenchRow("aruco", "whole-frame detection + IPPE-square poses per frame", ms(t_full), "ms"),
        BenchRow("aruco", "region detection + IPPE and gravity-aided poses per frame (the filter's fix)", ms(t_ga),
                 "ms"),
        BenchRow("aruco", "sampled IPPE-square covariance per marker (when read)", ms(t_cov), "ms"),
        BenchRow("aruco", "frames with a marker found (20 → 1 m descent)", found / n, "fraction", "≥ 0.95",
                 found / n >= 0.95),
    ]
