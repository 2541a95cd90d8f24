"""Benchmark of the pose solvers (not a test): µs per full solver call, against a bare ``cv2.solvePnP`` IPPE call.

Run ``python -m landsim.studies.bench_pose`` (``--quick`` for a short run). Target: the paper's modified four-point
solver takes ≤ 1.5× IPPE's time per solve. The fair comparison is each solver's *full public call* (input checks,
marker selection, the solve, the reprojection RMS, the `PoseSolution`), with ``with_cov=False``, against the bare
``cv2.solvePnP(pts_l, pts_px, K, None, flags=cv2.SOLVEPNP_IPPE)`` on the same frames (all 10 markers).

The machine is shared and noisy, so every solver block of frames is timed right after an IPPE block on the same
frames, the pairs are repeated, and the ratio rows give both the ratio of the best (least disturbed) times and the
median of the paired ratios; the target is judged on the median of the paired ratios.
"""
from __future__ import annotations

import math
import sys
import time
from typing import Callable

import cv2
import numpy as np

from landsim.core.camera import project
from landsim.core.frames import R_BC_DOWN
from landsim.core.rotations import euler_to_dcm
from landsim.pads.pad import load_default_pad
from landsim.studies.bench_vision import BenchRow
from landsim.vision.four_point import _four_point_one
from landsim.vision.pose import TiltPrior
from landsim.vision.refine import SOLVERS

SECTION = "pose"
#: Target: the modified four-point solver's full call takes at most this many times a bare IPPE call.
FOUR_POINT_TARGET = 1.5
IPPE = "bare cv2.solvePnP IPPE call (10 markers)"
#: Solvers that take milliseconds per call (Levenberg–Marquardt): timed on a tenth of the frames.
_SLOW = frozenset({"refine_lm", "gravity_aided"})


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


def _time_per_call(fn: Callable[[int], object], idx: list[int]) -> float:
    """Mean µs per call of ``fn(i)`` over the frame indices."""
    t0 = time.perf_counter()
    for i in idx:
        fn(i)
    return (time.perf_counter() - t0) / len(idx) * 1e6


def bench_pose(quick: bool = False) -> list[BenchRow]:
    """µs per call of every solver in `SOLVERS` (full call without and with covariance), of the bare IPPE call and
    of the four-point algorithm alone, and each full call's ratio to the bare IPPE call, with the four-point target.
    ``quick`` uses fewer frames and repeats."""
    rng = np.random.default_rng(20260312)
    n, reps = (60, 5) if quick else (200, 9)
    frames, pts, names, K, tilts = _frames(n, rng)
    sel = [names.index(c) for c in "ACEG"]
    frames4, pts4 = [f[sel] for f in frames], pts[sel]
    idx = list(range(n))
    slow_idx = idx[: max(10, n // 10)]  # the LM solvers and the covariance calls cost milliseconds: fewer frames

    def ippe(i: int) -> None:
        cv2.solvePnP(pts, frames[i], K, None, flags=cv2.SOLVEPNP_IPPE)

    def full(fn: Callable, with_cov: bool) -> Callable[[int], object]:
        return lambda i: fn(frames[i], pts, K, 0.5, names=names, tilt=tilts[i], with_cov=with_cov)

    paired: dict[str, tuple[Callable[[int], object], list[int]]] = {
        "modified_four_point algorithm alone (_four_point_one on the A, C, E, G arrays)":
            (lambda i: _four_point_one(frames4[i], pts4, K), idx),
    }
    for s, fn in SOLVERS.items():
        paired[f"{s} full call, with_cov=False"] = (full(fn, False), slow_idx if s in _SLOW else idx)
    with_cov = {f"{s} full call, with_cov=True": (full(fn, True), slow_idx) for s, fn in SOLVERS.items()}

    best = {k: math.inf for k in [IPPE, *paired, *with_cov]}
    ratios: dict[str, list[float]] = {k: [] for k in paired}
    best_ippe_on: dict[str, float] = {k: math.inf for k in paired}
    for _ in range(reps):
        for k, (fn, fr) in paired.items():
            t_ref = _time_per_call(ippe, fr)  # the bare IPPE call on the same frames, just before
            t = _time_per_call(fn, fr)
            if fr is idx:
                best[IPPE] = min(best[IPPE], t_ref)
            best_ippe_on[k] = min(best_ippe_on[k], t_ref)
            best[k] = min(best[k], t)
            ratios[k].append(t / t_ref)
        for k, (fn, fr) in with_cov.items():
            best[k] = min(best[k], _time_per_call(fn, fr))

    rows = [BenchRow(SECTION, f"{k}: µs per call (best of {reps})", round(v, 1), "µs") for k, v in best.items()]
    for k in paired:
        med = float(np.median(ratios[k]))
        target = ok = None
        if k.startswith("modified_four_point full call"):
            target, ok = f"≤ {FOUR_POINT_TARGET}", bool(med <= FOUR_POINT_TARGET)
        rows.append(BenchRow(SECTION, f"{k} / {IPPE}, same frames: median of {reps} paired ratios", round(med, 3),
                             "×", target, ok))
        rows.append(BenchRow(SECTION, f"{k} / {IPPE}, same frames: best / best", round(best[k] / best_ippe_on[k], 3),
                             "×"))
    return rows


if __name__ == "__main__":  # pragma: no cover
    for row in bench_pose(quick="--quick" in sys.argv):
        ok = "" if row.ok is None else ("ok" if row.ok else "MISSED")
        print(f"{row.name:130s} {row.value:10.3f} {row.unit:2s} {row.target or ''} {ok}")
