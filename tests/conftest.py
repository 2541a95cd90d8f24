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
