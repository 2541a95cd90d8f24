"""Benchmark of the pose solvers: µs per solve of each, beside ``cv2.solvePnP`` IPPE on the same frames.

The machine is shared and noisy, so every figure is the minimum over interleaved repeats and the ratios to IPPE,
measured in the same repeat, are what to read. Target (issue 3, item 9): the paper's modified four-point solver
takes ≤ 1.5× IPPE's time per solve.
"""
from __future__ import annotations

import math
import time

import cv2
import numpy as np

from vehicle.frames import R_BC_DOWN, euler_to_dcm
from vision.pad import load_default_pad
from vision.pose import SOLVERS, TiltPrior, _four_point_one, project

try:  # the benchmark row type of the vision benchmarks (vision/bench.py, another helper's file)
    from vision.bench import BenchRow
except ImportError:  # pragma: no cover - until vision/bench.py exists; same fields
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class BenchRow:  # type: ignore[no-redef]
        """One measured figure, with its target when it has one."""

        section: str
        name: str
        value: float
        unit: str
        target: str | None = None
        ok: bool | None = None


SECTION = "pose"


def _frames(n: int, rng: np.random.Generator) -> tuple[list[np.ndarray], np.ndarray, list[str], np.ndarray, list]:
    """``n`` noisy frames of the default pad (all 10 markers, σ = 0.5 px) from poses between 5 and 40 m."""
    pad = load_default_pad()
    K = np.array([[512.0, 0.0, 511.5], [0.0, 512.0, 383.5], [0.0, 0.0, 1.0]])
    frames, tilts = [], []
    for _ in range(n):
        h = rng.uniform(5.0, 40.0)
        R = euler_to_dcm(*np.radians(rng.normal(0.0, 3.0, 3) + [0.0, 2.0, 0.0])) @ R_BC_DOWN
        p = np.array([rng.uniform(-0.3, 0.3) * h, rng.uniform(-0.2, 0.2) * h, -h])
        frames.append(project(R, p, pad.pts_l, K) + rng.normal(0.0, 0.5, (pad.n_markers, 2)))
        tilts.append(TiltPrior(R.T @ np.array([0.0, 0.0, 1.0]), math.radians(0.2) ** 2 * np.eye(2)))
    return frames, pad.pts_l, list(pad.names), K, tilts


def _time_per_call(fn, frames: list) -> float:
    t0 = time.perf_counter()
    for f in frames:
        fn(f)
    return (time.perf_counter() - t0) / len(frames) * 1e6


def bench_pose(quick: bool = False) -> list[BenchRow]:
    """µs per solve of every solver in `SOLVERS` (bare solve and with covariance) beside raw IPPE, and the
    four-point/IPPE ratio against its target. ``quick`` uses fewer frames and repeats."""
    rng = np.random.default_rng(20260312)
    n, reps = (40, 3) if quick else (200, 7)
    frames, pts, names, K, tilts = _frames(n, rng)
    sel = [names.index(c) for c in "ACEG"]
    idx = list(range(n))

    def ippe(i: int) -> None:
        cv2.solvePnP(pts, frames[i], K, None, flags=cv2.SOLVEPNP_IPPE)

    timers = {"cv2.solvePnP IPPE (raw)": ippe,
              "modified_four_point core (_four_point_one)": lambda i: _four_point_one(frames[i][sel], pts[sel], K)}
    for s, fn in SOLVERS.items():
        timers[f"{s} (pose only)"] = (lambda fn: lambda i: fn(frames[i], pts, K, 0.5, names=names, tilt=tilts[i],
                                                              with_cov=False))(fn)
    cov_frames = idx[: max(10, n // 10)]
    cov_timers = {f"{s} (with covariance)": (lambda fn: lambda i: fn(frames[i], pts, K, 0.5, names=names,
                                                                         tilt=tilts[i]))(fn)
                  for s, fn in SOLVERS.items()}
    best = {k: math.inf for k in [*timers, *cov_timers]}
    same_rep: dict[str, list[float]] = {k: [] for k in timers}
    for _ in range(reps):
        t_ippe = _time_per_call(ippe, idx)
        best["cv2.solvePnP IPPE (raw)"] = min(best["cv2.solvePnP IPPE (raw)"], t_ippe)
        for k, fn in timers.items():
            if k.startswith("cv2"):
                continue
            t = _time_per_call(fn, idx)
            best[k] = min(best[k], t)
            same_rep[k].append(t / t_ippe)
        for k, fn in cov_timers.items():
            best[k] = min(best[k], _time_per_call(fn, cov_frames))
    rows = [BenchRow(SECTION, f"{k} µs/solve", round(v, 1), "µs") for k, v in best.items()]
    t_ref = best["cv2.solvePnP IPPE (raw)"]
    for k in timers:
        if k.startswith("cv2"):
            continue
        # Ratio of the best times (each the least-disturbed run), and the median of the same-repeat ratios.
        r = best[k] / t_ref
        target = ok = None
        if k.startswith("modified_four_point (pose only)"):
            target, ok = "≤ 1.5", bool(r <= 1.5)
        rows.append(BenchRow(SECTION, f"{k} / IPPE (best / best)", round(r, 2), "×", target, ok))
        rows.append(BenchRow(SECTION, f"{k} / IPPE (median same-repeat)", round(float(np.median(same_rep[k])), 2), "×"))
    return rows


if __name__ == "__main__":  # pragma: no cover
    for row in bench_pose(quick=False):
        print(f"{row.name:60s} {row.value:10.2f} {row.unit:4s} {row.target or ''} {'' if row.ok is None else row.ok}")
