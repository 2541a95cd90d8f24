"""Pad model: default layout, derived invariants, refusal of broken layouts, placement and blink sampling."""
from __future__ import annotations

import copy
import math
import tomllib

import numpy as np
import pytest

from landsim.core.errors import ConfigError
from landsim.pads.pad import (
    PlacedPad,
    blink_on_fraction,
    decoy_pad_path,
    default_pad_path,
    load_default_pad,
    load_pad,
    pad_from_dict,
)


@pytest.fixture(scope="module")
def default_doc() -> dict:
    with open(default_pad_path(), "rb") as fh:
        return tomllib.load(fh)


def names(pad, idx):
    return tuple(pad.names[i] for i in idx)


def test_default_layout_is_spec_section_2():
    pad = load_default_pad()
    a = 1.5
    expect = {"D": (0, 0), "A": (2, -2), "E": (2, 2), "C": (-2, 2), "G": (-2, -2), "B": (-1, 1), "F": (-1, -1),
              "X": (0, -2), "Y": (0, 2), "Z": (-1, 0)}
    for nm, (x, y) in expect.items():
        np.testing.assert_allclose(pad.pts_l[pad.index(nm)], [a * x, a * y, 0.0])
    assert names(pad, pad.finder_sets[0]) == ("A", "D", "B", "C")
    assert names(pad, pad.finder_sets[1]) == ("E", "D", "F", "G")
    assert pad.names[pad.center] == "D"
    assert names(pad, pad.corners) == ("A", "E", "C", "G")
    np.testing.assert_allclose(pad.cross_ratios, [1.5, 1.5], atol=1e-12)
    codes = {pad.names[q]: pad.id_codes[k].tolist() for k, q in enumerate(pad.active)}
    assert codes == {"X": [1, 1, 0, 0], "Y": [0, 0, 1, 1], "Z": [1, 0, 0, 1]}  # Eq. 16 as printed in the paper
    lines = {pad.names[q]: set(names(pad, pad.active_lines[k])) for k, q in enumerate(pad.active)}
    assert lines == {"X": {"A", "G"}, "Y": {"C", "E"}, "Z": {"B", "F"}}
    blink = {pad.names[q]: (pad.blink[q].frequency_hz, pad.blink[q].duty) for q in pad.active}
    assert blink == {"X": (2.0, 0.6), "Y": (1.0, 0.7), "Z": (0.5, 0.75)}
    assert all(pad.blink[i] is None for i in pad.finders)


def test_half_extent_is_half_the_side_of_the_pad_square():
    # 2a: 3 m for the default pad (a = 1.5 m), 6 m for the large one (a = 3 m); what every pad-size height scales by.
    pad = load_default_pad()
    assert pad.half_extent_m == pytest.approx(3.0) == 0.5 * pad.side_m
    large = load_pad(default_pad_path().with_name("led_large.toml"))
    assert large.half_extent_m == pytest.approx(6.0)


def test_clockwise_from_above_in_pad_coordinates():
    # D→A (north-west) to D→E (north-east) is clockwise seen from above: positive (north, east) cross product.
    pad = load_default_pad()
    p = pad.pts_2d
    da, de = p[pad.index("A")] - p[pad.center], p[pad.index("E")] - p[pad.center]
    assert da[0] * de[1] - da[1] * de[0] > 0


def test_decoy_same_finders_other_codes():
    pad, decoy = load_default_pad(), load_pad(decoy_pad_path(), camera_rate_hz=10.0)
    np.testing.assert_array_equal(pad.pts_l, decoy.pts_l)
    assert pad.finder_sets == decoy.finder_sets and pad.names == decoy.names
    for q in pad.active:
        # Periods in frames at 10 fps differ by at least 2 frames: beyond the ±1-frame measurement bound.
        assert abs(10 / pad.blink[q].frequency_hz - 10 / decoy.blink[q].frequency_hz) >= 2
        assert decoy.blink[q].frequency_hz < 5.0


def _edit(doc, **moves):
    d = copy.deepcopy(doc)
    for nm, xy in moves.items():
        for m in d["marker"]:
            if m["name"] == nm:
                m["x"], m["y"] = xy
    return d


def _add(doc, name, role, x, y, blink=None):
    d = copy.deepcopy(doc)
    m = {"name": name, "role": role, "x": x, "y": y}
    if blink:
        m["blink"] = blink
    d["marker"].append(m)
    return d


BL = {"frequency_hz": 1.5, "duty": 0.5}


@pytest.mark.parametrize("make, invariant", [
    (lambda d: _edit(d, B=(-1, 1.2)), "two 4-collinear finder sets"),              # B off the diagonal
    (lambda d: _add(d, "H", "finder", 1, -1), "two 4-collinear finder sets"),      # five finders on A–C
    (lambda d: _add(d, "H", "finder", 1, 0), "every finder on a set"),
    (lambda d: _edit(d, X=(0, -1.8)), "active marker between two finder"),        # X off A–G
    (lambda d: _add(d, "W", "active", 1, -1, BL), "lit active markers make no new 4-collinear set"),
    (lambda d: _add(d, "W", "active", 1, -5 / 3, BL), "distinct identity codes"),  # on A–F, same code as X
])
def test_broken_layouts_are_refused(default_doc, make, invariant):
    with pytest.raises(ConfigError, match=invariant) as e:
        pad_from_dict(make(default_doc), source="broken.toml")
    assert "broken.toml" in str(e.value)


def test_sets_must_share_one_marker():
    rows = [(0, 0), (1, 0), (3, 0), (4, 0), (0, 2), (1, 2), (3, 2), (4, 2)]
    doc = {"name": "p", "marker": [{"name": f"M{k}", "role": "finder", "x": x, "y": y}
                                   for k, (x, y) in enumerate(rows)]}
    with pytest.raises(ConfigError, match="sets share one marker"):
        pad_from_dict(doc)


def test_shared_marker_must_be_inside_both_sets():
    rows = {"D": (0, 0), "P": (1, 1), "Q": (2, 2), "R": (4, 4), "S": (1, -1), "T": (2, -2), "U": (-2, 2)}
    doc = {"name": "p", "marker": [{"name": k, "role": "finder", "x": x, "y": y} for k, (x, y) in rows.items()]}
    with pytest.raises(ConfigError, match="shared marker inside both sets"):
        pad_from_dict(doc)


def test_nyquist_against_camera_rate():
    load_pad(default_pad_path(), camera_rate_hz=10.0)  # 2 Hz < 5 Hz
    with pytest.raises(ConfigError, match="Nyquist") as e:
        load_pad(default_pad_path(), camera_rate_hz=4.0)  # X at 2 Hz is not below 4/2 Hz
    assert "marker 'X'" in str(e.value)


@pytest.mark.parametrize("edit, field", [
    (lambda m: m.update(duty=60), "duty"),
    (lambda m: m.update(frequency_hz=0), "frequency_hz"),
    (lambda m: m.pop("frequency_hz"), "frequency_hz"),
    (lambda m: m.update(phase=1.5), "phase"),
])
def test_bad_blink_fields(default_doc, edit, field):
    d = copy.deepcopy(default_doc)
    edit(next(m for m in d["marker"] if m["name"] == "Y")["blink"])
    with pytest.raises(ConfigError, match=field):
        pad_from_dict(d, source="bad.toml")


def test_bad_marker_fields(default_doc, tmp_path):
    d = copy.deepcopy(default_doc)
    d["marker"][0]["blink"] = {"frequency_hz": 1.0, "duty": 0.5}  # D is a finder
    with pytest.raises(ConfigError, match="always on"):
        pad_from_dict(d)
    d = copy.deepcopy(default_doc)
    d["marker"][1]["name"] = "D"
    with pytest.raises(ConfigError, match="duplicate"):
        pad_from_dict(d)
    d = copy.deepcopy(default_doc)
    d["marker"][1]["z"] = 0.1
    with pytest.raises(ConfigError, match="z = 0"):
        pad_from_dict(d)
    d = copy.deepcopy(default_doc)
    d["marker"][1]["role"] = "beacon"
    with pytest.raises(ConfigError, match="role"):
        pad_from_dict(d)
    bad = tmp_path / "bad.toml"
    bad.write_text("name = [unclosed")
    with pytest.raises(ConfigError, match="TOML") as e:
        load_pad(bad)
    assert str(bad) in str(e.value)
    with pytest.raises(ConfigError, match="cannot read"):
        load_pad(tmp_path / "missing.toml")


def test_layout_in_metres_and_moved_markers_rederive(default_doc):
    # The same layout written in metres, and stretched north-south: everything is re-derived from positions.
    d = copy.deepcopy(default_doc)
    d["units"] = "m"
    del d["a_m"]  # a scale with units = "m" is refused (tests/test_pad.py::test_strict_pad_files)
    for m in d["marker"]:
        m["x"], m["y"] = m["x"] * 2.0, m["y"] * 1.5
    pad = pad_from_dict(d)
    assert names(pad, pad.corners) == ("A", "E", "C", "G")
    np.testing.assert_allclose(pad.cross_ratios, [1.5, 1.5], atol=1e-12)  # cross ratio is affine invariant
    assert pad.half_extent_m == pytest.approx(4.0)  # the largest |x| or |y|: 2 × 2 north-south
    # Move B and F halfway towards D: the cross ratio of A, D, B, C becomes (|AB|·|DC|)/(|DB|·|AC|) = (2.5·2)/(0.5·4).
    pad2 = pad_from_dict(_edit(default_doc, B=(-0.5, 0.5), F=(-0.5, -0.5), Z=(-0.5, 0.0)))
    np.testing.assert_allclose(pad2.cross_ratios, [2.5, 2.5], atol=1e-12)


def test_placed_pad_world_positions():
    pad = load_default_pad()
    placed = PlacedPad("t", pad, np.array([10.0, -4.0, 0.0]), yaw=math.pi / 2)
    pw = placed.markers_w()
    # A is north-west of D (3, −3) m; a yaw of +90° turns north to east, so A goes to the north-east (3, 3).
    np.testing.assert_allclose(pw[pad.index("A")], [13.0, -1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(pw[pad.center], [10.0, -4.0, 0.0])
    np.testing.assert_allclose(placed.R_w_l @ placed.R_w_l.T, np.eye(3), atol=1e-15)


def test_blink_sampling_over_exposure():
    pad = load_default_pad()
    placed = PlacedPad("t", pad, np.zeros(3), clock_offset_s=0.05)
    x = pad.index("X")  # 2 Hz, 60 %: on during [0, 0.3) s of each 0.5 s period
    code = pad.blink[x]
    assert blink_on_fraction(code, 0.1, 0.1) == 1.0
    assert blink_on_fraction(code, 0.4, 0.4) == 0.0
    assert blink_on_fraction(code, 0.3, 0.3) == 0.0  # an edge belongs to the state after it
    assert blink_on_fraction(code, 0.0, 0.0) == 1.0
    assert blink_on_fraction(code, 0.2, 0.4) == pytest.approx(0.5)
    assert blink_on_fraction(code, 0.13, 2.13) == pytest.approx(0.6)  # whole periods give the duty
    # Against a fine numerical integral over an arbitrary window.
    ts = np.linspace(0.27, 0.71, 200001)
    num = np.mean((np.mod(ts * 2.0, 1.0) < 0.6).astype(float))
    assert blink_on_fraction(code, 0.27, 0.71) == pytest.approx(num, abs=1e-4)
    # The pad clock offset shifts the schedule; finders are always lit.
    assert placed.is_lit("X", 0.27, 0.27) == 0.0 and placed.is_lit("X", 0.24, 0.24) == 1.0
    assert placed.is_lit("A", 0.4, 0.5) == 1.0
    np.testing.assert_allclose(placed.on_fraction(0.0, 0.5)[list(pad.active)], [0.6, 1.0, 1.0])


# ------------------------------------------------------------------------------------- strict pad files
def _write(tmp_path, doc_text: str):
    p = tmp_path / "p.toml"
    p.write_text(doc_text)
    return p


def test_unknown_keys_are_refused_at_every_level(default_doc, tmp_path):
    # The typo `unit = "a"` used to be ignored: x, y were read in metres and the 6 m pad came out 4 m wide.
    text = default_pad_path().read_text().replace('units = "a"', 'unit = "a"')
    with pytest.raises(ConfigError) as e:
        load_pad(_write(tmp_path, text))
    assert "field 'unit'" in str(e.value) and "Did you mean 'units'?" in str(e.value)
    d = copy.deepcopy(default_doc)
    d["marker"][0]["colour"] = "red"
    with pytest.raises(ConfigError, match=r"field 'marker\[0\].colour': unknown key"):
        pad_from_dict(d)
    d = copy.deepcopy(default_doc)
    next(m for m in d["marker"] if m["name"] == "X")["blink"]["frequency"] = 2.0
    with pytest.raises(ConfigError, match="Did you mean 'frequency_hz'"):
        pad_from_dict(d)
    d = copy.deepcopy(default_doc)
    d["units"] = "m"
    with pytest.raises(ConfigError, match="'a_m' scales x and y only with units"):
        pad_from_dict(d)  # a scale that would be silently ignored


@pytest.mark.parametrize("where,key,value,words", [
    ("top", "led_diameter_m", 1e9, "out of range"),
    ("top", "led_diameter_m", 2.5, "closest two markers"),  # the LEDs 2.1 m apart would merge
    ("top", "a_m", 1e9, "out of range"),
    ("top", "a_m", 10**400, "finite number"),
    ("X", "intensity", 1e308, "out of range"),
    ("X", "intensity", 0.0, "out of range"),
    ("X", "x", 1e6, "out of range"),
    ("blink", "frequency_hz", 1e-300, "out of range"),
    ("blink", "frequency_hz", 1e9, "out of range"),
])
def test_led_sizes_intensities_positions_and_blink_rates_are_ranged(default_doc, where, key, value, words):
    d = copy.deepcopy(default_doc)
    x = next(m for m in d["marker"] if m["name"] == "X")
    {"top": d, "X": x, "blink": x.get("blink")}[where][key] = value
    with pytest.raises(ConfigError, match=words):
        pad_from_dict(d, source="r.toml")


def test_a_pad_without_active_markers_is_refused(default_doc):
    d = copy.deepcopy(default_doc)
    d["marker"] = [m for m in d["marker"] if m["role"] == "finder"]
    with pytest.raises(ConfigError, match="no active marker"):
        pad_from_dict(d)


@pytest.mark.parametrize("name", ["", "D\x00", "a\nb", "x" * 65])
def test_marker_and_pad_names_are_printable_and_short(default_doc, name):
    for where in ("pad", "marker"):
        d = copy.deepcopy(default_doc)
        (d if where == "pad" else d["marker"][0])["name"] = name
        with pytest.raises(ConfigError) as e:
            pad_from_dict(d)
        assert str(e.value).isprintable()


def test_pad_files_the_parser_cannot_take_are_refused(tmp_path):
    for text in ("name = " + "[" * 3000 + "]" * 3000, "a_m = " + "9" * 5000):
        with pytest.raises(ConfigError) as e:
            load_pad(_write(tmp_path, text))
        assert str(e.value).startswith(str(tmp_path / "p.toml"))
    with pytest.raises(ConfigError, match="cannot read"):
        load_pad(tmp_path)  # a directory
