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
