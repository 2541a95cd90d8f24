"""Fiducial pad files: the built-in ArUco pad, its geometry conventions, and refusal of bad files."""
from __future__ import annotations

import copy
import tomllib

import numpy as np
import pytest

from landsim.core.errors import ConfigError
from landsim.pads.fiducial import FiducialPad, fiducial_from_dict
from landsim.pads.pad import PlacedPad, default_pad_path, load_pad

ARUCO = default_pad_path().parent / "aruco_default.toml"


@pytest.fixture(scope="module")
def doc() -> dict:
    with open(ARUCO, "rb") as fh:
        return tomllib.load(fh)


def test_builtin_is_the_papers_pad():
    pad = load_pad(ARUCO)
    assert isinstance(pad, FiducialPad) and pad.dictionary == "DICT_6X6_250"
    sides = {m.id: m.side_m for m in pad.markers}
    assert sorted(sides.values()) == [0.18, 0.56]
    assert max(sides, key=sides.get) < min(sides, key=sides.get)  # the smaller one has the higher id
    small = pad.markers[pad.landing_marker]
    assert small.side_m == 0.18 and small.center_l == (0.0, 0.0)
    # Both markers inside the pad square; the scorer's "on the pad" is that square.
    assert pad.contains(np.array([0.0, -0.7, 0.0])) and not pad.contains(np.array([0.0, 0.8, 0.0]))


def test_corners_are_aruco_order_seen_from_above():
    pad = load_pad(ARUCO)
    c = pad.corners_l(pad.landing_marker)[:, :2]  # TL, TR, BR, BL in (north, east)
    np.testing.assert_allclose(c, [[0.09, -0.09], [0.09, 0.09], [-0.09, 0.09], [-0.09, -0.09]])
    # The marker frame (x right = east, y top = north, z up) maps the IPPE object points onto the corners.
    i = pad.landing_marker
    np.testing.assert_allclose(pad.object_points_m(i) @ pad.R_pad_marker(i).T + pad.pts_l[i], pad.corners_l(i), atol=1e-12)
    placed = PlacedPad("p", pad, np.array([5.0, 2.0, 0.0]), np.radians(90.0))
    # Yawed 90° (x toward east), the marker's top edge faces east.
    top_mid = placed.p_w + placed.R_w_l @ pad.corners_l(i)[:2].mean(axis=0)
    np.testing.assert_allclose(top_mid, [5.0, 2.09, 0.0], atol=1e-12)


@pytest.mark.parametrize("edit, field, words", [
    (lambda d: d.update(dictionary="DICT_6X6_300"), "dictionary", "DICT_6X6_250"),
    (lambda d: d["marker"][0].update(id=250), "marker[0].id", "not in DICT_6X6_250"),
    (lambda d: d["marker"][1].update(id=3), "marker[1].id", "duplicate marker id 3"),
    (lambda d: d["marker"][0].update(side_m=-0.5), "marker[0].side_m", "must be > 0"),
    (lambda d: d["marker"][0].update(x="north"), "marker[0].x", "finite number"),
    (lambda d: d["marker"][0].update(colour="red"), "marker[0].colour", "unknown key"),
    (lambda d: d["marker"][0].update(y=-0.2), "marker", "markers do not overlap"),
    (lambda d: d["marker"][0].update(side_m=0.1), "marker", "smaller marker, higher id"),
    (lambda d: d["marker"][1].update(x=0.5), "marker", "landing marker at the origin"),
    (lambda d: d.pop("marker"), "marker", "no [[marker]]"),
])
def test_bad_files_name_the_file_field_and_fix(tmp_path, doc, edit, field, words):
    d = copy.deepcopy(doc)
    edit(d)
    with pytest.raises(ConfigError) as e:
        fiducial_from_dict(d, source="my_pad.toml")
    msg = str(e.value)
    assert msg.startswith("my_pad.toml: ") and f"field '{field}'" in msg and words in msg


def test_pad_files_dispatch_on_kind(tmp_path):
    p = tmp_path / "odd.toml"
    p.write_text('name = "odd"\nkind = "qr"\n')
    with pytest.raises(ConfigError, match="field 'kind'.*\"fiducial\""):
        load_pad(p)
    p.write_text(ARUCO.read_text().replace("yaw_deg = 0.0", "yaw_deg = 10.0", 1))
    pad = load_pad(p)
    assert isinstance(pad, FiducialPad) and np.isclose(pad.markers[0].yaw, np.radians(10.0))
