"""`landsim bench`, MAVLink section: what the telemetry costs a trial that runs as fast as it can.

Trials with the link off and on are interleaved in one process (off, on, off, on, ...), so that machine load affects
both alike, and the best of each is compared. "On" is what `landsim run --mavlink udpout:127.0.0.1:PORT` pays with
no peer listening (so no pacing): every tick's telemetry packed, sent on a real UDP socket and written to the
.tlog, the socket polled. The trial's construction is the same in both and left out.
"""
from __future__ import annotations

import socket
import tempfile
import time
from pathlib import Path

from landsim.mavlink.link import TLOG, LinkOptions, MavlinkLink
from landsim.scenarios.loader import load_scenario
from landsim.sim.loop import Trial
from landsim.studies.bench_vision import BenchRow

#: Trials timed: the GPS landing (no camera: the cheapest trial, the worst case for a fixed cost per tick) and the
#: vision landing (LANDING_TARGET streamed too).
SCENARIOS = ("gps-landing", "led-landing")
#: Target: telemetry adds at most this fraction of the trial's wall time.
MAX_OVERHEAD = 0.10


def _unused_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def time_trial(scenario: str, out_dir: Path | None) -> tuple[float, float, int]:
    """(wall time, CPU time of run() in s, packets sent) of one trial, with the link (and ``out_dir/trial.tlog``)
    unless ``out_dir`` is None. The CPU time (user + system, this process) is the wall time of an idle core without
    the waits for a shared machine's cores."""
    sc = load_scenario(scenario)
    if out_dir is None:
        trial = Trial(sc)
        t0, c0 = time.perf_counter(), time.process_time()
        trial.run()
        return time.perf_counter() - t0, time.process_time() - c0, 0
    out_dir.mkdir(parents=True, exist_ok=True)
    opts = LinkOptions(url=f"udpout:127.0.0.1:{_unused_udp_port()}", tlog=out_dir / TLOG)
    with MavlinkLink(opts, 4, sc.scenario.home_lat_deg, sc.scenario.home_lon_deg) as link:
        trial = Trial(sc, link=link)
        t0, c0 = time.perf_counter(), time.process_time()
        trial.run()
        link.close()  # the .tlog's last bytes reach the disk: part of the cost
        return time.perf_counter() - t0, time.process_time() - c0, link.packets_out


def bench_scenario(scenario: str, pairs: int) -> list[BenchRow]:
    """Link off and on, alternating ``pairs`` times; best of each; the overhead (on − off) / off with its target."""
    off, on = [], []
    with tempfile.TemporaryDirectory(prefix="landsim-bench-mavlink-") as tmp:
        for i in range(pairs):
            off.append(time_trial(scenario, None))
            on.append(time_trial(scenario, Path(tmp) / f"run{i}"))
    wall_off, wall_on = min(r[0] for r in off), min(r[0] for r in on)
    cpu_off, cpu_on = min(r[1] for r in off), min(r[1] for r in on)
    packets = on[0][2]
    ratio = cpu_on / cpu_off - 1.0
    sec, n = "mavlink", f"best of {pairs}"
    return [
        BenchRow(sec, f"{scenario} trial, no link ({n})", wall_off, "s wall"),
        BenchRow(sec, f"{scenario} trial, telemetry to udpout and .tlog ({n}, {packets} packets)", wall_on, "s wall"),
        BenchRow(sec, f"{scenario}: telemetry overhead in wall time (on − off) / off", wall_on / wall_off - 1.0, "ratio"),
        BenchRow(sec, f"{scenario}: telemetry overhead in CPU time (on − off) / off", ratio, "ratio", f"≤ {MAX_OVERHEAD:g}",
                 ratio <= MAX_OVERHEAD),
    ]


def bench_tick(ticks: int) -> list[BenchRow]:
    """The link's cost per guidance tick (building the onboard state, packing, the .tlog, the socket), timed over
    ``ticks`` ticks of the gps-landing start state, against a whole gps-landing trial's wall time per guidance tick:
    the overhead without the trial-to-trial noise of the comparison above."""
    sc = load_scenario(SCENARIOS[0])
    trial = Trial(sc)
    with tempfile.TemporaryDirectory(prefix="landsim-bench-mavlink-") as tmp:
        opts = LinkOptions(url=f"udpout:127.0.0.1:{_unused_udp_port()}", tlog=Path(tmp) / TLOG)
        with MavlinkLink(opts, 4) as link:
            t0 = time.perf_counter()
            for k in range(ticks):
                link.tick(trial._onboard_state(k / sc.rates.guidance_hz), None)
            per_tick = (time.perf_counter() - t0) / ticks
    t0 = time.perf_counter()
    res = Trial(sc).run()
    trial_per_tick = (time.perf_counter() - t0) / (res.summary.sim_time_s * sc.rates.guidance_hz)
    return [BenchRow("mavlink", "link cost per guidance tick (state, packing, .tlog, socket)", per_tick * 1e6, "µs"),
            BenchRow("mavlink", "link cost / gps-landing trial time per guidance tick", per_tick / trial_per_tick, "ratio",
                     f"≤ {MAX_OVERHEAD:g}", per_tick / trial_per_tick <= MAX_OVERHEAD)]


def bench_mavlink(quick: bool = False) -> list[BenchRow]:
    """Telemetry overhead for `gps-landing` (5 pairs, 2 with ``quick``) and `led-landing` (3 pairs, 1 with ``quick``),
    and the link's cost per tick (`bench_tick`)."""
    return (bench_scenario(SCENARIOS[0], 2 if quick else 5) + bench_scenario(SCENARIOS[1], 1 if quick else 3)
            + bench_tick(1000 if quick else 5000))


__all__ = ["bench_mavlink", "bench_scenario", "time_trial", "MAX_OVERHEAD"]
