"""The scenario model (scenarios/model.py): how the sections compose, their defaults, the target pad, and the
schema rules every section obeys (frozen, and every number has a range)."""
from __future__ import annotations

import dataclasses
import types
import typing
from typing import Literal, get_args, get_origin, get_type_hints

import pytest

from landsim.core.config import param
from landsim.estimator.ahrs import AhrsConfig
from landsim.estimator.relative_nav import RelNavConfig
from landsim.guidance.config import GuidanceConfig
from landsim.scenarios.model import (
    CameraConfig,
    KinematicConfig,
    PadConfig,
    RatesConfig,
    Scenario,
    ScenarioMeta,
    StartConfig,
)
from landsim.sensors.navigation import CompassConfig, GpsConfig, ImuConfig
from landsim.vehicle.jsbsim_vehicle import WindConfig

#: The smallest valid file: a name, and `hold` guidance (the default gps-landing would need a target pad).
MINIMAL = """
[scenario]
name = "minimal"
[guidance]
mode = "hold"
"""


def _config_classes(cls: type = Scenario, seen: dict | None = None) -> dict[type, str]:
    """Every dataclass reachable from ``cls`` through its field types (nested sections, lists of tables)."""
    seen = {} if seen is None else seen
    hints = get_type_hints(cls)

    def visit(tp, where):
        if dataclasses.is_dataclass(tp) and tp not in seen:
            seen[tp] = where
            _config_classes(tp, seen)
        for a in get_args(tp):
            visit(a, where)

    for f in dataclasses.fields(cls):
        visit(hints[f.name], f"{seen.get(cls, '')}.{f.name}".lstrip("."))
    return seen


def _leaf_problems(tp, f: dataclasses.Field) -> list[str]:
    """Why a field of type ``tp`` breaks "every key has a range" (empty if it does not)."""
    origin = get_origin(tp)
    if tp in (bool, str) or origin is Literal or dataclasses.is_dataclass(tp):
        return []
    if origin in (tuple, list, typing.Union, types.UnionType):
        return [p for a in get_args(tp) if a is not type(None) and a is not Ellipsis for p in _leaf_problems(a, f)]
    if tp in (int, float):
        missing = [k for k in ("lo", "hi") if f.metadata.get(k) is None]
        return [f"no {'/'.join(missing)}"] if missing else []
    return [f"unsupported type {tp!r}"]


def test_a_minimal_scenario_takes_every_section_default(make_scenario):
    sc = make_scenario(MINIMAL)
    direct = Scenario(ScenarioMeta(name="minimal"), guidance=GuidanceConfig(mode="hold"))
    assert dataclasses.replace(sc, source="<memory>") == direct  # the loader adds nothing but the source
    assert sc.source == "<test>"
    assert (sc.start, sc.rates, sc.imu, sc.gps, sc.compass, sc.ahrs, sc.wind, sc.guidance, sc.kinematic, sc.camera,
            sc.relnav) == (StartConfig(), RatesConfig(), ImuConfig(), GpsConfig(), CompassConfig(), AhrsConfig(),
                           WindConfig(), GuidanceConfig(mode="hold"), KinematicConfig(), CameraConfig(), RelNavConfig())
    assert sc.pads == [] and sc.target_pad is None
    # The documented defaults (docs/scenarios.md): 120 s, seed 0, quad on JSBSim, 400/50/10/25 Hz, camera off.
    m = sc.scenario
    assert (m.duration_s, m.seed, m.airframe, m.vehicle, m.description) == (120.0, 0, "quad_x", "jsbsim", "")
    assert (sc.rates.physics_hz, sc.rates.outer_hz, sc.rates.guidance_hz, sc.rates.log_hz) == (400.0, 50.0, 10.0, 25.0)
    assert sc.camera.enabled is False and sc.start.position_m == (0.0, 0.0, 0.0)
    assert Scenario(ScenarioMeta(name="x")).guidance.mode == "gps-landing"
    # Mutable defaults are per instance: two scenarios never share a list.
    assert Scenario(ScenarioMeta(name="a")).pads is not Scenario(ScenarioMeta(name="b")).pads
    with pytest.raises(TypeError):
        ScenarioMeta()  # the name is required  # type: ignore[call-arg]


def test_target_pad_is_the_pad_marked_target(make_scenario):
    sc = make_scenario(MINIMAL.replace('"hold"', '"gps-landing"') + """
[[pads]]
name = "decoy"
position_m = [5.0, 0.0]
[[pads]]
name = "home"
position_m = [-3.0, 2.0]
yaw_deg = 30.0
target = true
""")
    assert [p.name for p in sc.pads] == ["decoy", "home"]
    assert sc.target_pad is sc.pads[1]
    assert sc.target_pad == PadConfig(name="home", position_m=(-3.0, 2.0), yaw_deg=30.0, target=True)
    assert sc.pads[0].file == "led_default" and sc.pads[0].target is False
    # Without a target the property says so instead of guessing.
    no_target = dataclasses.replace(sc, pads=[sc.pads[0]])
    assert no_target.target_pad is None


def test_every_config_section_is_a_frozen_dataclass():
    classes = _config_classes()
    # The sections of scenarios/model.py and the component-owned ones it composes, and the list-of-table rows.
    expected = {"ScenarioMeta", "StartConfig", "PadConfig", "RatesConfig", "ImuConfig", "GpsConfig", "CompassConfig",
                "AhrsConfig", "WindConfig", "GuidanceConfig", "KinematicConfig", "WaypointConfig", "CameraConfig",
                "StreetLightConfig", "RelNavConfig"}
    assert expected <= {c.__name__ for c in classes}
    not_frozen = [c.__qualname__ for c in [Scenario, *classes] if not c.__dataclass_params__.frozen]
    assert not_frozen == []
    sc = Scenario(ScenarioMeta(name="x"))
    with pytest.raises(dataclasses.FrozenInstanceError):
        sc.gps = GpsConfig(noise_h=1.0)  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        sc.gps.noise_h = 1.0  # type: ignore[misc]


def test_every_key_has_a_range():
    # "Every key has a range": each number (float or int, alone or in an array) carries `lo` and `hi` in its field
    # metadata (`landsim.core.config.param`); the other keys are booleans, strings, choices (Literal) or tables.
    problems = []
    for cls, where in _config_classes().items():
        hints = get_type_hints(cls)
        for f in dataclasses.fields(cls):
            for p in _leaf_problems(hints[f.name], f):
                problems.append(f"{cls.__name__}.{f.name} ([{where}] {f.name}): {p}")
    assert problems == []
    # The check itself sees a bare number, a number in an array, one bound missing and a type the loader cannot read.
    probe = dataclasses.make_dataclass("Probe", [
        ("bare", float, dataclasses.field(default=1.0)),
        ("arr", tuple[float, float], param((0.0, 0.0), lo=0.0)),
        ("ok", int, param(3, lo=0, hi=9)),
        ("odd", dict, dataclasses.field(default_factory=dict)),
    ], frozen=True)
    hints = get_type_hints(probe)
    found = {f.name: _leaf_problems(hints[f.name], f) for f in dataclasses.fields(probe)}
    assert found == {"bare": ["no lo/hi"], "arr": ["no hi", "no hi"], "ok": [], "odd": [f"unsupported type {dict!r}"]}


def test_every_default_lies_in_its_range():
    # A default the loader would reject if written out is a contradiction in the schema.
    problems = []
    for cls in _config_classes():
        for f in dataclasses.fields(cls):
            lo, hi = f.metadata.get("lo"), f.metadata.get("hi")
            if f.default is dataclasses.MISSING or (lo is None and hi is None):
                continue
            values = f.default if isinstance(f.default, tuple) else (f.default,)
            for v in values:
                number = isinstance(v, (int, float)) and not isinstance(v, bool)
                if number and ((lo is not None and v < lo) or (hi is not None and v > hi)):
                    problems.append(f"{cls.__name__}.{f.name} = {f.default!r} outside [{lo}, {hi}]")
            if lo is not None and hi is not None and not lo < hi:
                problems.append(f"{cls.__name__}.{f.name}: empty range [{lo}, {hi}]")
    assert problems == []
