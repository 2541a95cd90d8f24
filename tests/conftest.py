"""Shared fixtures: scenarios built in memory from TOML text, so tests state every setting they depend on."""
from __future__ import annotations

import dataclasses
import tomllib

import pytest

from scenarios.loader import check
from scenarios.model import Scenario
from scenarios.schema import build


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
