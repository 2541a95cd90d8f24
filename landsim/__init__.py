"""landsim: a closed-loop simulator for precision landing of multirotors on marked pads.

The library API in three calls::

    import landsim
    sc = landsim.load_scenario("led-landing-wind", seed=7)   # a built-in name or a TOML path
    result = landsim.run_trial(sc)                           # one closed-loop trial
    print(result.summary.outcome, result.summary.touchdown_error_m)
    stats = landsim.run_campaign(["led-landing-wind"], trials=10)

The subpackages are one folder per concern (docs/architecture.md). The names here are loaded on first use, so that
importing one subpackage (say `landsim.guidance`) does not import the simulator, JSBSim or OpenCV.
"""
from __future__ import annotations

import importlib
from typing import Any

__all__ = ["load_scenario", "run_trial", "run_campaign"]

_API = {
    "load_scenario": "landsim.scenarios.loader",
    "run_trial": "landsim.sim.loop",
    "run_campaign": "landsim.sim.campaign",
}


def __getattr__(name: str) -> Any:
    if name in _API:
        return getattr(importlib.import_module(_API[name]), name)
    raise AttributeError(f"module 'landsim' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
