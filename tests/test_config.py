"""Each kind of bad input gives its own clear message naming the field."""
import pytest
from conftest import scenario_from_toml

from landsim.core.errors import ConfigError

BASE = """
[scenario]
name = "t"
"""


@pytest.mark.parametrize(
    "extra,field,words",
    [
        ("[wind]\nspeed = 3.0\n", "wind.speed", "unknown key"),
        ("[wind]\nvelocty_ned_mps = [1.0, 0.0, 0.0]\n", "wind.velocty_ned_mps", "Did you mean 'velocity_ned_mps'"),
        ("[wind]\nseverity = 2.5\n", "wind.severity", "must be an integer"),
        ("[wind]\nseverity = 9\n", "wind.severity", "out of range"),
        ("[wind]\nturbulence = \"dryden\"\n", "wind.turbulence", "must be one of"),
        ("[start]\nposition_m = [1.0, 2.0]\n", "start.position_m", "array of 3 numbers"),
        ("[start]\nyaw_deg = \"north\"\n", "start.yaw_deg", "finite number"),
        ("[gps]\nrate_hz = 0.0\n", "gps.rate_hz", "out of range"),
        ("[[pads]]\nfile = \"led_default\"\n", "pads[0].name", "required but missing"),
        ("[guidance]\nmode = \"hold\"\n[imu]\nrate_hz = 300.0\n", "imu.rate_hz", "does not divide"),
        ("[guidance]\nmode = \"hold\"\n[rates]\nlog_hz = 30.0\n", "rates.log_hz", "does not divide"),
        ("[[pads]]\nname = \"p\"\nfile = \"nowhere.toml\"\ntarget = true\n", "pads[0].file", "not found"),
        ("[guidance]\nmode = \"gps-landing\"\n", "pads.target", "exactly one pad"),
        ("[scenario.extra]\n", "scenario.extra", "unknown key"),
    ],
)
def test_bad_field_names_file_field_and_problem(extra, field, words):
    text = BASE + extra if not extra.startswith("[scenario.") else BASE + extra
    with pytest.raises(ConfigError) as e:
        scenario_from_toml(text, source="bad.toml")
    msg = str(e.value)
    assert msg.startswith("bad.toml: field '" + field + "'"), msg
    assert words in msg


def test_unknown_airframe():
    with pytest.raises(ConfigError, match="unknown airframe 'octo'.*quad_x"):
        scenario_from_toml(BASE.replace('name = "t"', 'name = "t"\nairframe = "octo"') + "[guidance]\nmode = \"hold\"\n")


def test_good_scenario_converts_units_and_types():
    sc = scenario_from_toml(BASE + "[guidance]\nmode = \"hold\"\n[wind]\nseverity = 3\nturbulence = \"tustin\"\n")
    assert sc.wind.severity == 3 and isinstance(sc.rates.physics_hz, float)


def test_docs_reference_is_current():
    from pathlib import Path

    from landsim.scenarios.reference import render

    doc = Path(__file__).resolve().parents[1] / "docs" / "scenarios.md"
    assert doc.read_text() == render(), "regenerate with: python -m landsim.scenarios.reference > docs/scenarios.md"


def test_an_optional_number_is_described_as_unset_and_left_out_of_the_file() -> None:
    # TOML has no null: an optional key (its value derived when left out) is documented as a float, default unset.
    import dataclasses

    from landsim.core.config import build, describe, param

    @dataclasses.dataclass(frozen=True)
    class Cfg:
        h_m: float | None = param(None, lo=0.0, hi=10.0, unit="m", doc="a height; unset: derived")

    assert describe(Cfg, "x") == [("x.h_m", "float", "unset", "a height; unset: derived (m) [0.0 … 10.0]")]
    assert build(Cfg, {}, "<t>", "x").h_m is None and build(Cfg, {"h_m": 2}, "<t>", "x").h_m == 2.0
    with pytest.raises(ConfigError, match="out of range"):
        build(Cfg, {"h_m": 11.0}, "<t>", "x")


def test_attribute_docs_read_the_attributes_section() -> None:
    from landsim.core.config import attribute_docs

    class Cfg:
        """A config.

        Attributes:
            a: first line
                and its continuation.
            b: second.

        Raises:
            nothing: not an attribute.
        """

    assert attribute_docs(Cfg) == {"a": "first line and its continuation.", "b": "second."}


# ---------------------------------------------------------------------------------------------- every key has a range
def _leaf_fields(cls, prefix=""):
    import dataclasses
    import types
    import typing
    from typing import get_args, get_origin, get_type_hints

    for f in dataclasses.fields(cls):
        tp = get_type_hints(cls)[f.name]
        if get_origin(tp) in (typing.Union, types.UnionType):
            tp = next(a for a in get_args(tp) if a is not type(None))
        if get_origin(tp) is list:
            tp = get_args(tp)[0]
        if get_origin(tp) is tuple:
            tp = get_args(tp)[0]
        if dataclasses.is_dataclass(tp):
            yield from _leaf_fields(tp, f"{prefix}{f.name}.")
        else:
            yield f"{prefix}{f.name}", tp, f.metadata


def test_every_number_and_string_of_every_section_has_both_bounds() -> None:
    from landsim.scenarios.model import Scenario

    fields = [(k, tp, m) for k, tp, m in _leaf_fields(Scenario) if k != "source"]
    assert any(k.startswith("relnav.") for k, _, _ in fields)  # [relnav] is walked too
    unbounded = [k for k, tp, m in fields if tp in (int, float, str) and (m.get("lo") is None or m.get("hi") is None)]
    assert unbounded == []


@pytest.mark.parametrize("extra,field,words", [
    ("[relnav]\nhistory_s = " + "9" * 400 + "\n", "relnav.history_s", "finite number"),  # was OverflowError
    ("[relnav]\ntilt_tau_s = 1e308\n", "relnav.tilt_tau_s", "out of range"),
    ("[relnav]\nreset_after_rejects = " + "9" * 30 + "\n", "relnav.reset_after_rejects", "out of range"),
    ("[scenario.x]\n", "scenario.x", "unknown key"),
    ("[wind]\nseverity = nan\n", "wind.severity", "must be an integer"),
    ("[start]\nyaw_deg = -inf\n", "start.yaw_deg", "finite number"),
])
def test_huge_and_non_finite_values_are_refused(extra, field, words) -> None:
    with pytest.raises(ConfigError) as e:
        scenario_from_toml(BASE + "[guidance]\nmode = \"hold\"\n" + extra, source="bad.toml")
    assert str(e.value).startswith(f"bad.toml: field '{field}'") and words in str(e.value), str(e.value)


@pytest.mark.parametrize("name,words", [
    ("", "must not be empty"),
    ("a\\u0000b", "control character"),
    ("a\\nb", "control character"),
    ("../../outside", "not a usable name"),
    ("runs/x", "not a usable name"),
    (".hidden", "not a usable name"),
    ("with space", "not a usable name"),
    ("x" * 65, "at most 64"),
])
def test_names_are_refused_unless_safe_as_file_names(name, words) -> None:
    with pytest.raises(ConfigError) as e:
        scenario_from_toml(f'[scenario]\nname = "{name}"\n[guidance]\nmode = "hold"\n', source="n.toml")
    msg = str(e.value)
    assert msg.startswith("n.toml: field 'scenario.name'") and words in msg and msg.isprintable(), msg


def test_good_names_pass_in_any_script() -> None:
    for name in ("led-landing_2", "Überflug.v1", "a+b", "x"):
        assert scenario_from_toml(f'[scenario]\nname = "{name}"\n[guidance]\nmode = "hold"\n').scenario.name == name


def test_a_description_takes_printable_text_only() -> None:
    ok = scenario_from_toml('[scenario]\nname = "d"\ndescription = "GPS / vision, 5 m/s"\n[guidance]\nmode = "hold"\n')
    assert ok.scenario.description == "GPS / vision, 5 m/s"
    with pytest.raises(ConfigError, match="control character"):
        scenario_from_toml('[scenario]\nname = "d"\ndescription = "a\\tb"\n[guidance]\nmode = "hold"\n')


def test_messages_show_a_short_value() -> None:
    with pytest.raises(ConfigError) as e:
        scenario_from_toml(BASE + "[guidance]\nmode = \"hold\"\n[start]\nyaw_deg = \"" + "x" * 5000 + "\"\n")
    assert len(str(e.value)) < 300
