"""`landsim bench`: speed and accuracy targets, measured side by side in one process.

Every figure that is compared with another is measured in the same run, interleaved where it matters, because the
machine is shared and noisy: the ratios are what to read.
"""
from __future__ import annotations

import cProfile
import math
import pstats
import time
from dataclasses import asdict

from landsim.airframes.airframe import hover_command
from landsim.scenarios.loader import load_scenario
from landsim.sim.loop import Trial
from landsim.studies.bench_vision import BenchRow
from landsim.vehicle.jsbsim_vehicle import InitialState, JsbsimVehicle


def bare_jsbsim_rtf(airframe: str, physics_hz: float, sim_seconds: float, wind=None) -> float:  # noqa: ANN001
    """Real-time factor (simulated s per CPU s) of JSBSim alone stepping the airframe at the physics rate with hover
    commands."""
    kw = {"wind": wind} if wind is not None else {}
    v = JsbsimVehicle(airframe, 1.0 / physics_hz, InitialState((0.0, 0.0, -20.0)), **kw)
    v.set_rotor_commands([hover_command(v.airframe, v.gravity)] * v.airframe.n_rotors)
    n = int(sim_seconds * physics_hz)
    step = v.step
    t0 = time.process_time()
    for _ in range(n):
        step()
    return sim_seconds / (time.process_time() - t0)


def trial_rtf(scenario: str) -> tuple[float, float]:
    """(real-time factor, simulated seconds) of a whole trial, construction excluded.

    The factor is simulated seconds per CPU second of the process (OpenCV's threads count too): what the trial
    costs, undisturbed by waiting for a core on a shared machine (as `landsim.studies.bench_vision` measures)."""
    tr = Trial(load_scenario(scenario))
    t0 = time.process_time()
    res = tr.run()
    cpu = time.process_time() - t0
    return res.summary.sim_time_s / cpu, res.summary.sim_time_s


#: Campaign throughput target (issue 14, part 2): 1,000 led-landing-wind trials in this many minutes of wall time on
#: a 2-core machine, one worker per core; with perfect scaling that is a CPU budget per trial of 2 · 60 · min / 1000 s.
CAMPAIGN_TARGET_MIN, CAMPAIGN_TRIALS, CAMPAIGN_WORKERS = 5.0, 1000, 2

#: Trial real-time-factor targets as fractions: (numerator, denominator, target).
TRIAL_TARGETS = (
    ("gps-landing", "bare JSBSim", 0.45),
    ("led-landing", "gps-landing", 0.5),
    ("led-landing-night", "gps-landing", 0.25),
)


def bench_core(repeats: int = 3) -> list[BenchRow]:
    """Bare JSBSim, the whole `gps-landing` trial and the vision trials `led-landing` (geometric camera) and
    `led-landing-night` (raster camera), interleaved `repeats` times; best of each, and their ratios with targets."""
    sc = load_scenario("gps-landing")
    names = ("gps-landing", "led-landing", "led-landing-night")
    best = {k: 0.0 for k in ("bare JSBSim", *names)}
    for _ in range(repeats):
        best["bare JSBSim"] = max(best["bare JSBSim"],
                                  bare_jsbsim_rtf(sc.scenario.airframe, sc.rates.physics_hz, 20.0, sc.wind))
        for n in names:
            best[n] = max(best[n], trial_rtf(n)[0])
    rows = [BenchRow("core", "bare JSBSim stepping (gps-landing airframe and wind)", best["bare JSBSim"],
                     "× real time (CPU)")]
    rows += [BenchRow("core", f"whole {n} trial", best[n], "× real time (CPU)") for n in names]
    for num, den, target in TRIAL_TARGETS:
        r = best[num] / best[den]
        rows.append(BenchRow("core", f"{num} trial / {den}", r, "ratio", f"≥ {target}", r >= target))
    rows += campaign_throughput(repeats)
    return rows


def campaign_throughput(repeats: int = 3) -> list[BenchRow]:
    """CPU seconds of one led-landing-wind trial (best of ``repeats``, construction included: a campaign pays it per
    trial) and the wall time of `CAMPAIGN_TRIALS` of them projected onto `CAMPAIGN_WORKERS` workers with perfect
    scaling (the measured 1 → 2 worker efficiency is `bench_scaling`'s row; it needs an idle machine)."""
    cpu = math.inf
    for _ in range(repeats):
        t0 = time.process_time()
        Trial(load_scenario("led-landing-wind")).run()
        cpu = min(cpu, time.process_time() - t0)
    budget = CAMPAIGN_WORKERS * 60.0 * CAMPAIGN_TARGET_MIN / CAMPAIGN_TRIALS
    minutes = CAMPAIGN_TRIALS * cpu / CAMPAIGN_WORKERS / 60.0
    return [BenchRow("campaign", "led-landing-wind trial", cpu, "s CPU/trial", f"≤ {budget:.2g}", cpu <= budget),
            BenchRow("campaign", f"{CAMPAIGN_TRIALS} led-landing-wind trials on {CAMPAIGN_WORKERS} workers (projected)",
                     minutes, "min wall", f"≤ {CAMPAIGN_TARGET_MIN:g}", minutes <= CAMPAIGN_TARGET_MIN)]


def profile_core(top: int = 12) -> str:
    """A cProfile breakdown of one gps-landing trial (for the closing note), as text."""
    tr = Trial(load_scenario("gps-landing"))
    prof = cProfile.Profile()
    prof.runcall(tr.run)
    import io

    out = io.StringIO()
    pstats.Stats(prof, stream=out).sort_stats("tottime").print_stats(top)
    return out.getvalue()


def rows_to_json(rows: list[BenchRow]) -> list[dict]:
    """JSON-ready rows."""
    return [asdict(r) for r in rows]


def run_all(quick: bool = False) -> list[BenchRow]:
    """Every benchmark section, in one process."""
    rows = bench_core(repeats=1 if quick else 3)
    from landsim.studies.bench_pose import bench_pose
    from landsim.studies.bench_recording import bench_recording
    from landsim.studies.bench_vision import bench_frontend

    rows += bench_frontend(quick=quick)
    rows += bench_pose(quick=quick)
    rows += bench_recording(quick=quick)
    from landsim.studies.bench_mavlink import bench_mavlink

    rows += bench_mavlink(quick=quick)

    from landsim.studies.bench_aruco import bench_aruco

    rows += bench_aruco(quick=quick)
    from landsim.studies.bench_scaling import bench_scaling

    rows += bench_scaling(quick=quick)
    return rows


def print_rows(rows: list[BenchRow]) -> None:
    """A table of the rows, grouped by section."""
    from rich.console import Console
    from rich.table import Table

    t = Table(title="landsim bench (figures measured side by side in this run)")
    for col in ("section", "figure", "value", "unit", "target", "ok"):
        t.add_column(col, justify="right" if col == "value" else "left")
    for r in rows:
        ok = "" if r.ok is None else ("[green]yes[/]" if r.ok else "[red]no[/]")
        t.add_row(r.section, r.name, f"{r.value:.4g}", r.unit, r.target or "", ok)
    Console().print(t)
