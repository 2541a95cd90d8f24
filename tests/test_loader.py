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


def test_overrides_set_dotted_keys_before_validation():
    sc = load_scenario("led-landing", overrides={"guidance.v3_pct": 20, "camera.latency_s": 0.1,
                                                 "pads.0.position_m": [1.0, 2.0], "control.gains.pos_xy": 0.5})
    assert (sc.guidance.v3_pct, sc.camera.latency_s, sc.pads[0].position_m) == (20.0, 0.1, (1.0, 2.0))
    assert sc.control.gains.pos_xy == 0.5  # a table the file does not have is made on the way
    assert load_scenario("led-landing").guidance.v3_pct != 20.0  # the file itself is untouched
    with pytest.raises(ConfigError, match=r"with --set: field 'guidance.v3pct': unknown key. Did you mean 'v3_pct'\?"):
        load_scenario("led-landing", overrides={"guidance.v3pct": 20})
    with pytest.raises(ConfigError, match="'5' is not an index of this array"):
        load_scenario("led-landing", overrides={"pads.5.position_m": [0.0, 0.0]})
    with pytest.raises(ConfigError, match="'scenario.name' is a value, not a table"):
        load_scenario("led-landing", overrides={"scenario.name.x": 1})
    with pytest.raises(ConfigError, match=r"field 'guidance.v3_pct': must be a finite number, got \{'x': 1\}"):
        load_scenario("led-landing", overrides={"guidance.v3_pct.x": 1})  # a table where the schema wants a number


HOLD = '[scenario]\nname = "s"\n[guidance]\nmode = "hold"\n'


@pytest.mark.parametrize("text,words", [
    (HOLD + "[start]\nposition_m = " + "[" * 3000 + "]" * 3000 + "\n", "nests arrays or inline tables too deeply"),
    (HOLD + "x = " + "{a = " * 1000 + "1" + "}" * 1000 + "\n", "too deeply"),  # tomllib's RecursionError
    ("[scenario]\nseed = " + "9" * 5000 + "\n", "TOML cannot read"),           # Python's 4300-digit limit
    (b"\xff\xfe[scenario]", "UTF-8"),
])
def test_files_the_parser_cannot_take_are_refused_naming_the_file(tmp_path, text, words):
    p = tmp_path / "s.toml"
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(ConfigError) as e:
        load_scenario(str(p))
    assert str(e.value).startswith(f"{p}: ") and words in str(e.value), str(e.value)


def test_a_huge_or_special_file_is_refused_before_reading(tmp_path):
    big = tmp_path / "big.toml"
    big.write_text(HOLD + "# " + "x" * (1 << 20) + "\n")
    with pytest.raises(ConfigError, match="at most 1048576 bytes"):
        load_scenario(str(big))
    with pytest.raises(ConfigError, match="no such scenario file"):
        load_scenario(str(tmp_path))  # a directory
    for bad in ("", "a\x00b.toml", "hover\n"):
        with pytest.raises(ConfigError, match="without control characters"):
            load_scenario(bad)


@pytest.mark.parametrize("extra,field", [
    ("[start]\nposition_m = [0.0, 0.0, 0.5]\n", "start.position_m[2]"),
    ('[scenario]\nname = "k"\nvehicle = "kinematic"\n[guidance]\nmode = "hold"\n[kinematic]\nwaypoints = '
     '[{t_s = 0.0, position_m = [0.0, 0.0, -1.0]}, {t_s = 1.0, position_m = [0.0, 0.0, 2.0]}]\n',
     "kinematic.waypoints[1].position_m[2]"),
])
def test_starts_and_waypoints_below_ground_are_refused(tmp_path, extra, field):
    p = tmp_path / "g.toml"
    p.write_text(extra if extra.startswith("[scenario]") else HOLD + extra)
    with pytest.raises(ConfigError) as e:
        load_scenario(str(p))
    assert f"field '{field}'" in str(e.value) and "below the ground" in str(e.value)


def test_the_ground_itself_is_a_valid_start(tmp_path):
    p = tmp_path / "g.toml"
    p.write_text(HOLD + "[start]\nposition_m = [0.0, 0.0, 0.0]\n")
    assert load_scenario(str(p)).start.position_m == (0.0, 0.0, 0.0)


def test_a_seed_override_is_ranged_like_the_file_s_seed():
    assert load_scenario("hover", seed=2**63 - 1).scenario.seed == 2**63 - 1
    for bad in (2**63, -1):
        with pytest.raises(ConfigError, match="out of range") as e:
            load_scenario("hover", seed=bad)
        assert "seed (given on the command line)" in str(e.value)
