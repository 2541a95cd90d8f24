import pytest

from landsim.core.errors import ConfigError
from landsim.scenarios.loader import builtin_descriptions, builtin_names, load_scenario


def test_builtins_load_and_describe_themselves():
    assert {"gps-landing", "hover"} <= set(builtin_names())
    assert all(desc for _, desc in builtin_descriptions())
    sc = load_scenario("gps-landing")
    assert sc.start.position_m == (-15.0, 0.0, -20.0)  # 20 m up and 15 m from the pad
    assert sc.target_pad is not None and sc.target_pad.position_m == (0.0, 0.0)
    assert sc.wind.turbulence != "none"  # light wind


def test_seed_override():
    assert load_scenario("hover", seed=42).scenario.seed == 42


def test_missing_file_and_unknown_name(tmp_path):
    with pytest.raises(ConfigError, match="no such scenario file"):
        load_scenario(str(tmp_path / "nope.toml"))
    with pytest.raises(ConfigError, match="neither a scenario file nor a built-in.*gps-landing"):
        load_scenario("gps-landin")


def test_toml_syntax_error_names_the_file(tmp_path):
    p = tmp_path / "broken.toml"
    p.write_text("[scenario\nname = 1\n")
    with pytest.raises(ConfigError) as e:
        load_scenario(str(p))
    assert str(p) in str(e.value) and "not valid TOML" in str(e.value)


def test_relative_pad_file_resolves_next_to_the_scenario(tmp_path):
    from landsim.pads.pad import default_pad_path

    (tmp_path / "mypad.toml").write_text(default_pad_path().read_text())
    p = tmp_path / "s.toml"
    p.write_text('[scenario]\nname = "s"\n[[pads]]\nname = "p"\nfile = "mypad.toml"\ntarget = true\n')
    assert load_scenario(str(p)).pads[0].file == "mypad.toml"


@pytest.mark.parametrize("extra, field", [
    ("motion_blur = true\n", "camera.motion_blur"),
    ("[[camera.street_lights]]\nposition_m = [5.0, 5.0, -6.0]\n", "camera.street_lights"),
])
def test_raster_only_options_are_refused_with_the_geometric_camera(tmp_path, extra, field):
    p = tmp_path / "s.toml"
    p.write_text('[scenario]\nname = "s"\n[[pads]]\nname = "p"\nfile = "led_default"\ntarget = true\n'
                 f'[camera]\nenabled = true\nmode = "geometric"\n{extra}')
    with pytest.raises(ConfigError) as e:
        load_scenario(str(p))
    assert e.value.field == field and 'mode = "raster"' in str(e.value) and str(p) in str(e.value)
