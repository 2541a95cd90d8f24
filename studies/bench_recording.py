"""`landsim bench`, recording section: the cost of the Rerun recorder inside the real closed loop.

Runs of the built-in `gps-landing` trial (no camera) and `led-landing` trial (geometric camera mode: marker
centres, no rendered frames) with the recorder on and off are interleaved in one process, so that machine load
affects both alike, and the best of each is compared.
"Off" is `Trial(sc).run()`; "on" is `open_recorder(...)` (file sink, static scene), `Trial(sc, rec).run()` and the
recorder's `close()` (the final sends and the .rrd footer): everything a user pays for the recording. The trial
construction (JSBSim model load, gain design) is the same in both and left out.
"""
from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from landsim.scenarios.loader import load_scenario
from landsim.sim.loop import Trial
from landsim.sim.outputs import open_recorder
from landsim.sim.recording import TRIAL_RRD
from landsim.studies.bench import BenchRow

#: Scenarios whose trials are timed: the GPS landing (no camera) and the vision landing with the geometric camera.
BENCH_SCENARIO = "gps-landing"
CAMERA_SCENARIO = "led-landing"
#: Target: logging adds at most this fraction of the trial's wall time.
MAX_OVERHEAD = 0.15


@dataclass(frozen=True)
class RecordingTiming:
    """One timed trial.

    Attributes:
        wall_s: wall time (s): run() alone when off; open + run() + close when on.
        sim_s: simulated time of the trial (s).
        send_s: wall time inside the recorder's sends (s), 0 when off.
        rrd_bytes: size of the written .rrd (bytes), 0 when off.
    """

    wall_s: float
    sim_s: float
    send_s: float
    rrd_bytes: int


def time_trial(scenario: str, out_dir: Path | None) -> RecordingTiming:
    """Fly one trial of ``scenario``, recording to ``out_dir/trial.rrd`` unless ``out_dir`` is None."""
    sc = load_scenario(scenario)
    if out_dir is None:
        trial = Trial(sc)
        t0 = time.perf_counter()
        res = trial.run()
        return RecordingTiming(time.perf_counter() - t0, res.summary.sim_time_s, 0.0, 0)
    t0 = time.perf_counter()
    with open_recorder(sc, out_dir, rrd=True, viewer=False) as rec:
        t_open = time.perf_counter() - t0
        trial = Trial(sc, rec)  # construction is not timed (identical with the recorder off)
        t1 = time.perf_counter()
        res = trial.run()
        t2 = time.perf_counter()
    wall = t_open + (t2 - t1) + (time.perf_counter() - t2)
    return RecordingTiming(wall, res.summary.sim_time_s, rec.flush_seconds, (out_dir / TRIAL_RRD).stat().st_size)


def bench_scenario(scenario: str, pairs: int) -> list[BenchRow]:
    """Recorder off and on, alternating (off, on, off, on, ...) ``pairs`` times; best of each. Rows: best off and
    on wall times (s), the overhead ratio (on − off) / off with its target, the overhead of the first (cold) pair,
    the share of the on run spent in the recorder's sends, and the .rrd size per simulated minute (MB/min)."""
    off: list[RecordingTiming] = []
    on: list[RecordingTiming] = []
    with tempfile.TemporaryDirectory(prefix="landsim-bench-rrd-") as tmp:
        for i in range(pairs):
            off.append(time_trial(scenario, None))
            on.append(time_trial(scenario, Path(tmp) / f"run{i}"))
    best_off = min(off, key=lambda r: r.wall_s)
    best_on = min(on, key=lambda r: r.wall_s)
    ratio = best_on.wall_s / best_off.wall_s - 1.0
    # The first pair of the process pays one-off warm-ups (Rerun's archetype converters, first file sink): what a
    # single `landsim run` pays. Shown for information; the target is on the steady figure.
    cold = on[0].wall_s / off[0].wall_s - 1.0
    mb_per_min = best_on.rrd_bytes / 1e6 / (best_on.sim_s / 60.0)
    sec = "recording"
    n = f"best of {pairs}"
    return [
        BenchRow(sec, f"{scenario} trial, recorder off ({n})", best_off.wall_s, "s wall"),
        BenchRow(sec, f"{scenario} trial, recorder on: open + run + close ({n})", best_on.wall_s, "s wall"),
        BenchRow(sec, f"{scenario}: logging overhead (on − off) / off", ratio, "ratio", f"≤ {MAX_OVERHEAD:g}",
                 ratio <= MAX_OVERHEAD),
        BenchRow(sec, f"{scenario}: logging overhead of the first (cold) pair", cold, "ratio"),
        BenchRow(sec, f"{scenario}: share of the on run in the recorder's sends", best_on.send_s / best_on.wall_s,
                 "fraction"),
        BenchRow(sec, f"{scenario}: .rrd size per simulated minute ({best_on.sim_s:.1f} s trial)", mb_per_min,
                 "MB/min"),
    ]


def bench_recording(quick: bool = False) -> list[BenchRow]:
    """Logging overhead in the real loop (target ≤ 0.15 of the trial's wall time) and the .rrd size per minute, for
    `gps-landing` (no camera; 5 pairs, 2 with ``quick``) and `led-landing` (geometric camera: camera frames,
    detections and blink states recorded too; 3 pairs, 1 with ``quick``). See :func:`bench_scenario`."""
    return bench_scenario(BENCH_SCENARIO, 2 if quick else 5) + bench_scenario(CAMERA_SCENARIO, 1 if quick else 3)


__all__ = ["bench_recording", "bench_scenario", "time_trial", "RecordingTiming", "MAX_OVERHEAD", "BENCH_SCENARIO",
           "CAMERA_SCENARIO"]
