"""The one error type for bad input (core/errors.py): its message names the file and the field, and keeps them."""
import pytest

from landsim.core.config import build
from landsim.core.errors import ConfigError
from landsim.sensors.navigation import GpsConfig


def test_message_names_the_file_then_the_field():
    e = ConfigError("must be a finite number, got 'x'.", path="runs/a.toml", field="gps.noise_h")
    assert str(e) == "runs/a.toml: field 'gps.noise_h': must be a finite number, got 'x'."
    assert (e.message, e.path, e.field) == ("must be a finite number, got 'x'.", "runs/a.toml", "gps.noise_h")


def test_path_and_field_are_each_optional():
    assert str(ConfigError("no such file.", path="b.toml")) == "b.toml: no such file."
    assert str(ConfigError("is required.", field="scenario.name")) == "field 'scenario.name': is required."
    bare = ConfigError("bad seed.")
    assert str(bare) == "bad seed." and (bare.path, bare.field) == (None, None)
    # Empty strings name nothing, as None does.
    assert str(ConfigError("x.", path="", field="")) == "x."
    # `.message` is the problem alone, so a caller can re-raise it with its own path (as `build` does).
    e = ConfigError("x.", path="p.toml", field="f")
    assert str(ConfigError(e.message, path="q.toml", field="gps.f")) == "q.toml: field 'gps.f': x."


def test_is_a_value_error_and_the_loader_raises_it_with_the_dotted_field():
    assert issubclass(ConfigError, ValueError)
    with pytest.raises(ValueError):
        raise ConfigError("x.")
    with pytest.raises(ConfigError) as info:
        build(GpsConfig, {"rate_hz": 100.0}, "s.toml", "gps")
    e = info.value
    assert (e.path, e.field) == ("s.toml", "gps.rate_hz")
    assert str(e) == "s.toml: field 'gps.rate_hz': " + e.message
    assert "out of range" in e.message and "1.0 to 50.0" in e.message


def test_the_message_is_one_printable_line_whatever_the_input_holds():
    e = ConfigError("unknown key.", path="a\nb.toml", field="x\x00\u202ey")
    assert str(e) == "a\\nb.toml: field 'x\\x00\\u202ey': unknown key."
    assert str(e).isprintable()
    assert len(str(ConfigError("x" * 10_000))) == 2000


def test_show_cuts_long_and_deep_values():
    from landsim.core.errors import show

    deep: list = []
    for _ in range(5000):
        deep = [deep]
    assert show(deep) == "[[[...]]]"
    assert len(show("y" * 10_000)) < 80 and len(show(10**4000)) < 60 and show(10**5000).endswith("5001 digits")
    assert "huge integer" in show([10**5000])
    assert show("a\x00") == "'a\\x00'"
