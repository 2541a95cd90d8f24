"""Fiducial (ArUco) landing pads (docs/pad_format.md, "Fiducial pads"; the ArUco paper §3).

A fiducial pad file names an ArUco dictionary and lists each marker's id, side, centre and yaw in the pad frame.
Loading checks it and raises :class:`landsim.core.errors.ConfigError` naming the file, the field and the fix, as for
LED pads (`landsim.pads.pad.load_pad` reads both kinds and dispatches on ``kind = "fiducial"``).

Conventions. Pad frame ``l``: x north, y east, z down, origin on the pad surface at the *landing point*, which is the
centre of the marker with the highest id (the smallest marker: the ArUco paper's algorithms land on it). A marker of
yaw 0 seen from above with north up reads upright: its top edge faces north, its right edge east. Its corners are
listed in OpenCV's ArUco order, top-left, top-right, bottom-right, bottom-left (clockwise seen from above). The
marker frame ``m`` of ``cv2.solvePnP(..., SOLVEPNP_IPPE_SQUARE)`` has x toward the marker's right edge, y toward its
top edge and z up out of the marker, origin at its centre; `FiducialPad.R_pad_marker` maps it into the pad frame.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from landsim.core.errors import ConfigError
from landsim.core.rotations import rot_z
from landsim.pads.pad import _num  # the pad format's number reader: finite, ranged where the format ranges the key

KIND = "fiducial"
ROLE_FIDUCIAL = "fiducial"

#: The predefined ArUco dictionaries a pad may name: (bits per side, number of ids). The names and sizes are
#: OpenCV's (`cv2.aruco.DICT_*`), so the camera and the vision stage can build the same dictionary from the name.
DICTIONARIES: dict[str, tuple[int, int]] = {
    f"DICT_{b}X{b}_{n}": (b, n) for b in (4, 5, 6, 7) for n in (50, 100, 250, 1000)
}

#: Marker frame (x right, y top, z up) → pad frame (x north, y east, z down) for a marker of yaw 0: the columns are
#: the marker axes in pad coordinates (east, north, up).
R_PAD_MARKER0 = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])

#: Corner offsets of a unit marker in its own frame, ArUco order (TL, TR, BR, BL): the object points of
#: ``SOLVEPNP_IPPE_SQUARE`` divided by the side.
CORNERS_M_UNIT = np.array([[-0.5, 0.5, 0.0], [0.5, 0.5, 0.0], [0.5, -0.5, 0.0], [-0.5, -0.5, 0.0]])


@dataclass(frozen=True, slots=True)
class FiducialMarker:
    """One square marker of a fiducial pad.

    Attributes:
        id: marker id in the pad's dictionary.
        side_m: side of the black square including its black border (m); the white quiet zone around it is extra.
        center_l: centre (north, east) in the pad frame (m), shape (2,).
        yaw: rotation of the marker about the pad's down axis (rad, clockwise seen from above).
    """

    id: int
    side_m: float
    center_l: tuple[float, float]
    yaw: float = 0.0


@dataclass(frozen=True, eq=False)
class FiducialPad:
    """A validated fiducial pad. It answers the questions the LED pad model answers for scoring, plots and the
    recording (names, centres, extent, `contains`), and the fiducial ones (corners, marker frames).

    Attributes:
        name: pad name.
        dictionary: ArUco dictionary name (`DICTIONARIES`).
        markers: the markers in file order.
        source: the file it was loaded from, or "".
    """

    name: str
    dictionary: str
    markers: tuple[FiducialMarker, ...]
    source: str = ""

    kind = KIND

    def __post_init__(self) -> None:
        pts = np.array([[m.center_l[0], m.center_l[1], 0.0] for m in self.markers], float)
        pts.setflags(write=False)
        object.__setattr__(self, "_pts_l", pts)

    def __repr__(self) -> str:
        ids = ",".join(str(m.id) for m in self.markers)
        return f"FiducialPad({self.name!r}, {self.dictionary}, ids={ids}, source={self.source!r})"

    # --- what every pad model answers -----------------------------------------------------------------------------
    @property
    def names(self) -> tuple[str, ...]:
        """Marker names ``"id<N>"``, file order."""
        return tuple(f"id{m.id}" for m in self.markers)

    @property
    def roles(self) -> tuple[str, ...]:
        """``"fiducial"`` per marker."""
        return (ROLE_FIDUCIAL,) * len(self.markers)

    @property
    def n_markers(self) -> int:
        """Number of markers."""
        return len(self.markers)

    @property
    def pts_l(self) -> np.ndarray:
        """Marker centres in the pad frame (m), shape (N, 3), z = 0 (read-only)."""
        return self._pts_l  # type: ignore[attr-defined]

    @property
    def active(self) -> tuple[int, ...]:
        """Printed markers have no active (blinking) markers."""
        return ()

    @property
    def blink(self) -> tuple[None, ...]:
        """Printed markers do not blink."""
        return (None,) * len(self.markers)

    def on_fraction(self, t0: float, t1: float) -> np.ndarray:
        """Printed markers are always 'on', shape (N,)."""
        return np.ones(len(self.markers))

    def index(self, name: str) -> int:
        """Index of the marker called ``name`` (``"id<N>"``)."""
        return self.names.index(name)

    @property
    def half_extent_m(self) -> float:
        """The largest |x| or |y| of any marker corner (m): half the side of the origin-centred square that holds
        every marker."""
        return float(np.max(np.abs(self.all_corners_l()[:, :, :2])))

    @property
    def side_m(self) -> float:
        """Side of that square (m)."""
        return 2.0 * self.half_extent_m

    def contains(self, p_l: np.ndarray) -> bool:
        """Whether a pad-frame point (m) lies over the square that holds every marker."""
        h = self.half_extent_m
        return abs(float(p_l[0])) <= h and abs(float(p_l[1])) <= h

    # --- fiducial geometry -----------------------------------------------------------------------------------------
    @property
    def ids(self) -> tuple[int, ...]:
        """Marker ids, file order."""
        return tuple(m.id for m in self.markers)

    def by_id(self, marker_id: int) -> int | None:
        """Index of the marker with ``marker_id``, or None if the pad has none."""
        for i, m in enumerate(self.markers):
            if m.id == marker_id:
                return i
        return None

    @property
    def landing_marker(self) -> int:
        """Index of the marker the landing aims at: the highest id (the smallest marker), at the pad origin."""
        return int(np.argmax(self.ids))

    def R_pad_marker(self, i: int) -> np.ndarray:
        """Marker frame → pad frame rotation (3×3) of marker ``i``: ``rot_z(yaw) R_PAD_MARKER0``."""
        return rot_z(self.markers[i].yaw) @ R_PAD_MARKER0

    def corners_l(self, i: int) -> np.ndarray:
        """Corners of marker ``i`` in the pad frame (m), shape (4, 3), ArUco order TL, TR, BR, BL."""
        m = self.markers[i]
        c = np.array([m.center_l[0], m.center_l[1], 0.0])
        return c + (m.side_m * CORNERS_M_UNIT) @ self.R_pad_marker(i).T

    def all_corners_l(self) -> np.ndarray:
        """Every marker's corners, shape (N, 4, 3)."""
        return np.stack([self.corners_l(i) for i in range(len(self.markers))])

    def object_points_m(self, i: int) -> np.ndarray:
        """The ``SOLVEPNP_IPPE_SQUARE`` object points of marker ``i`` in its own frame (m), shape (4, 3)."""
        return self.markers[i].side_m * CORNERS_M_UNIT


_KEYS = {"name", "kind", "dictionary", "marker"}
_MARKER_KEYS = {"id", "side_m", "x", "y", "yaw_deg"}


def fiducial_from_dict(doc: dict, source: str = "<dict>") -> FiducialPad:
    """Build and validate a :class:`FiducialPad` from a parsed pad document (docs/pad_format.md).

    Raises:
        ConfigError: naming the file, the field and the broken rule.
    """
    src = source
    unknown = sorted(set(doc) - _KEYS)
    if unknown:
        raise ConfigError(f"unknown key '{unknown[0]}' in a fiducial pad. Known keys: {', '.join(sorted(_KEYS))}.",
                          path=src, field=unknown[0])
    name = doc.get("name")
    if not isinstance(name, str) or not name:
        raise ConfigError("missing pad 'name' (a non-empty string). Add e.g. name = \"aruco_default\".", path=src,
                          field="name")
    dic = doc.get("dictionary")
    if dic not in DICTIONARIES:
        raise ConfigError(f"'dictionary' must name an ArUco dictionary, got {dic!r}. Use one of "
                          f"{', '.join(DICTIONARIES)} (the ArUco paper uses DICT_6X6_250).", path=src,
                          field="dictionary")
    n_ids = DICTIONARIES[dic][1]
    raw = doc.get("marker")
    if not isinstance(raw, list) or not raw:
        raise ConfigError("no [[marker]] tables. List every marker with id, side_m, x, y (and yaw_deg).", path=src,
                          field="marker")
    markers: list[FiducialMarker] = []
    for k, m in enumerate(raw):
        fld = f"marker[{k}]"
        if not isinstance(m, dict):
            raise ConfigError("each marker must be a table.", path=src, field=fld)
        bad = sorted(set(m) - _MARKER_KEYS)
        if bad:
            raise ConfigError(f"unknown key '{bad[0]}'. A fiducial marker has {', '.join(sorted(_MARKER_KEYS))}.",
                              path=src, field=f"{fld}.{bad[0]}")
        mid = m.get("id")
        if isinstance(mid, bool) or not isinstance(mid, int):
            raise ConfigError(f"'id' must be an integer, got {mid!r}.", path=src, field=f"{fld}.id")
        if not 0 <= mid < n_ids:
            raise ConfigError(f"id {mid} is not in {dic} (ids 0–{n_ids - 1}). Pick an id of the dictionary.",
                              path=src, field=f"{fld}.id")
        if any(q.id == mid for q in markers):
            raise ConfigError(f"duplicate marker id {mid}. Every marker needs its own id.", path=src, field=f"{fld}.id")
        side = _num(m, "side_m", src, f"{fld}.side_m")
        if not side > 0:
            raise ConfigError(f"side_m = {side} must be > 0 (metres, the black square with its border).", path=src,
                              field=f"{fld}.side_m")
        x, y = _num(m, "x", src, f"{fld}.x"), _num(m, "y", src, f"{fld}.y")
        yaw = math.radians(_num(m, "yaw_deg", src, f"{fld}.yaw_deg", 0.0))
        markers.append(FiducialMarker(mid, side, (x, y), yaw))
    pad = FiducialPad(name, dic, tuple(markers), src)
    _check_layout(pad, src)
    return pad


def _overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two convex quadrilaterals (4, 2) overlap with positive area (separating-axis test)."""
    for poly in (a, b):
        for k in range(4):
            e = poly[(k + 1) % 4] - poly[k]
            n = np.array([-e[1], e[0]])
            pa, pb = a @ n, b @ n
            if pa.max() <= pb.min() + 1e-12 or pb.max() <= pa.min() + 1e-12:
                return False
    return True


def _check_layout(pad: FiducialPad, src: str) -> None:
    """The rules the algorithms rely on (docs/pad_format.md, "Fiducial pads")."""
    def fail(rule: str, msg: str) -> ConfigError:
        return ConfigError(f"rule '{rule}' broken: {msg}", path=src, field="marker")

    ms = pad.markers
    corners = pad.all_corners_l()[:, :, :2]
    for i, j in itertools.combinations(range(len(ms)), 2):
        if _overlap(corners[i], corners[j]):
            raise fail("markers do not overlap", f"markers {ms[i].id} and {ms[j].id} overlap. Move them apart.")
    order = sorted(ms, key=lambda m: m.id)
    for a, b in zip(order, order[1:]):
        if b.side_m >= a.side_m:
            raise fail("smaller marker, higher id",
                       f"marker {b.id} ({b.side_m} m) is not smaller than marker {a.id} ({a.side_m} m); the landing "
                       "algorithms take the highest id seen as the smallest marker. Give smaller markers higher ids.")
    land = ms[pad.landing_marker]
    if math.hypot(*land.center_l) > 1e-9:
        raise fail("landing marker at the origin",
                   f"the highest-id marker {land.id} is centred at {list(land.center_l)}, not at the pad origin; the "
                   "vehicle lands on it and touchdown errors are measured from the origin. Centre it at x = 0, y = 0 "
                   "and place the other markers around it.")
