"""`landsim bench` scaling rows: a campaign's throughput on 1 and on 2 local dask workers, beside the machine's own
ceiling for two processes.

A campaign's scaling efficiency from 1 to 2 workers is the 2-worker throughput over twice the 1-worker one. Both
configurations fly the same trials (the 2-worker run flies each of them twice, so every worker has the same work as
the single one) through the campaign's own path (`landsim.sim.campaign.run_jobs`), on clusters whose workers have
already imported landsim (a worker pays that once, not per trial: ~2.7 s, mostly python-control).

Two processes on a 2-core machine rarely run at twice the speed of one, whatever they run: cores share caches,
memory bandwidth and, on a virtual machine, the host's clock boost. The same pure-Python kernel in 1 and in 2
concurrent processes measures that ceiling, so the campaign's figure can be read against it.
"""
from __future__ import annotations

import math
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

from landsim.studies.bench_vision import BenchRow

#: Target of the 1 → 2 worker scaling efficiency (issue 14, part 2).
SCALING_TARGET = 0.9


def _kernel(n: int = 3_000_000) -> float:
    """CPU seconds of a fixed pure-Python loop (integer arithmetic, no allocation beyond small ints)."""
    t0 = time.process_time()
    s = 0
    for i in range(n):
        s += i * i % 7
    return time.process_time() - t0


def machine_ceiling(repeats: int = 3) -> float:
    """Per-process speed of the kernel with two processes at once over one alone (best of ``repeats`` each)."""
    ctx = get_context("spawn")
    with ProcessPoolExecutor(2, mp_context=ctx) as pool:
        list(pool.map(_kernel, [10_000] * 2))  # both processes started
        one = min(pool.submit(_kernel).result() for _ in range(repeats))
        two = min(max(pool.map(_kernel, [3_000_000] * 2)) for _ in range(repeats))
    return one / two


def _warm() -> None:
    import landsim.sim.loop  # noqa: F401 — what every trial imports


def campaign_wall(n_workers: int, trials: int, copies: int) -> float:
    """Wall seconds of `run_jobs` for ``copies`` × ``trials`` led-landing-wind trials on a warmed local cluster."""
    from landsim.sim.campaign import dask_client, jobs_for, run_jobs

    jobs = jobs_for(["led-landing-wind"], trials, 1000) * copies
    with dask_client(workers=n_workers, n_jobs=n_workers) as client:
        client.run(_warm)
        t0 = time.perf_counter()
        run_jobs(jobs, scheduler=client)
        return time.perf_counter() - t0


def bench_scaling(quick: bool = False) -> list[BenchRow]:
    """The scaling rows: the machine's ceiling for two processes and the campaign's 1 → 2 worker efficiency."""
    trials = 3 if quick else 8
    ceiling = machine_ceiling(1 if quick else 3)
    w1 = campaign_wall(1, trials, 1)
    w2 = campaign_wall(2, trials, 2)
    eff = w1 / w2  # (2 n / w2) / (2 · n / w1)
    return [
        BenchRow("scaling", "pure-Python kernel: per-process speed with 2 processes / with 1 (the machine's ceiling)",
                 ceiling, "ratio"),
        BenchRow("scaling", f"led-landing-wind campaign, 1 → 2 local workers ({trials} trials each, warmed workers)",
                 eff, "efficiency", f"≥ {SCALING_TARGET}", eff >= SCALING_TARGET),
        BenchRow("scaling", "  the same, over the machine's ceiling", eff / ceiling if ceiling > 0 else math.nan,
                 "ratio"),
    ]
