"""Shared fixtures: scenarios built in memory from TOML text, so tests state every setting they depend on."""
from __future__ import annotations

import dataclasses
import tomllib

import pytest

from landsim.core.config import build
from landsim.scenarios.loader import check
from landsim.scenarios.model import Scenario

#: A short led-landing (20 m out at 20 m, still air, geometric camera; about 3 s per trial). ``{compensate}`` sets
#: the filter's latency compensation.
SHORT_LED_LANDING = """
[scenario]
name = "led-landing-short"
duration_s = 60.0
seed = 3
airframe = "quad_x"

[start]
position_m = [-20.0, 0.0, -20.0]

[[pads]]
name = "pad"
file = "led_default"
position_m = [0.0, 0.0]
target = true

[camera]
enabled = true
mode = "geometric"
latency_s = 0.05

[guidance]
mode = "vision-landing"
cruise_height_m = 20.0
cruise_speed_mps = 5.0

[relnav]
compensate_latency = {compensate}
"""


def scenario_from_toml(text: str, source: str = "<test>") -> Scenario:
    """A validated scenario from TOML text."""
    sc = build(Scenario, tomllib.loads(text), source, "")
    sc = dataclasses.replace(sc, source=source)
    check(sc)
    return sc


@pytest.fixture
def make_scenario():
    """Factory fixture: TOML text → Scenario."""
    return scenario_from_toml


#: A hover at 10 m in still air: the cheapest full trial (JSBSim, sensors, estimators, controller). ``{duration}``
#: sets its length in s.
HOVER = """
[scenario]
name = "hover-short"
duration_s = {duration}
seed = 4
[start]
position_m = [0.0, 0.0, -10.0]
[guidance]
mode = "hold"
"""


@pytest.fixture(scope="session")
def dask_scheduler(tmp_path_factory):
    """A real dask cluster over loopback TCP, as the README's multi-machine recipe starts one: a `dask scheduler`
    process and a `dask worker` process with two worker processes of one thread each (each under a nanny, which
    restarts a worker that dies). Yields the scheduler's tcp:// address; the processes are stopped at the end."""
    import json
    import subprocess
    import sys
    import time

    d = tmp_path_factory.mktemp("dask")
    sched_file = d / "scheduler.json"
    env_cli = [sys.executable, "-m"]
    procs = [subprocess.Popen(env_cli + ["distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0",
                                         "--no-dashboard", "--scheduler-file", str(sched_file)],
                              stdout=subprocess.DEVNULL, stderr=open(d / "scheduler.log", "w"))]
    try:
        deadline = time.monotonic() + 60
        while not (sched_file.exists() and sched_file.stat().st_size):
            assert time.monotonic() < deadline and procs[0].poll() is None, (d / "scheduler.log").read_text()
            time.sleep(0.05)
        time.sleep(0.05)  # the file is written whole, but give the writer its close
        address = json.loads(sched_file.read_text())["address"]
        procs.append(subprocess.Popen(env_cli + ["distributed.cli.dask_worker", address, "--nworkers", "2",
                                                 "--nthreads", "1", "--no-dashboard"],
                                      stdout=subprocess.DEVNULL, stderr=open(d / "worker.log", "w")))
        from distributed import Client

        with Client(address, timeout="30s") as c:
            c.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
