"""LED landing pad model (docs/pad_format.md, LED paper §3.3): layout, blink codes, derived invariants, placement in the world.

A pad file (TOML, see ``docs/pad_format.md``) lists each marker's name, role (``finder`` or ``active``), position in
the pad plane and, for an active marker, its blink code. Everything the recognition needs beyond that is *derived*
here from the layout, never typed in by hand:

- the two sets of four collinear finder markers and their shared marker D (paper §4.1 step 2);
- the order of the markers along each set, ``(lone, D, near, far)`` (``A, D, B, C`` and ``E, D, F, G`` in the default);
  set 1 is the one whose lone marker A turns *clockwise* (seen from above) into set 2's lone marker E (§4.1 step 3);
- the four corner markers ``(A, E, C, G)`` = (set 1 first, set 2 first, set 1 last, set 2 last) used by Eq. 16;
- the cross ratio of each set (§4.1 step 5);
- each active marker's identity code (Eq. 16) and the two finder markers it lies between (§4.2 step 2).

Loading checks every invariant and raises :class:`scenarios.errors.ConfigError` naming the invariant that fails.

Conventions: pad frame ``l`` is NED rotated by the pad yaw, origin at D on the pad surface, so every marker has
z = 0. "Clockwise seen from above" is a positive 2-D cross product ``v1.x*v2.y − v1.y*v2.x`` in (north, east)
coordinates; in pixel coordinates (y down) a clockwise rotation on screen has the same positive sign (docs/pad_format.md).
"""
from __future__ import annotations

import difflib
import functools
import itertools
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Sequence

import numpy as np

from landsim.core.config import MAX_FILE_BYTES, check_text, parse_toml
from landsim.core.errors import ConfigError, show
from landsim.core.rotations import rot_z

ROLE_FINDER = "finder"
ROLE_ACTIVE = "active"

#: Default LED diameter (m) when a pad file gives none: the paper does not say; 15 cm spotlights are plausible for a
#: 6 m pad and give 2.6 px discs at 30 m with the LED paper's camera.
DEFAULT_LED_DIAMETER_M = 0.15

#: The keys of a pad file at each level (docs/pad_format.md); any other key is refused, so a typo such as
#: ``unit = "a"`` cannot silently change the pad's scale.
PAD_KEYS = ("kind", "name", "units", "a_m", "led_diameter_m", "marker")
MARKER_KEYS = ("name", "role", "x", "y", "z", "led_diameter_m", "intensity", "blink")
BLINK_KEYS = ("frequency_hz", "duty", "phase")

#: Ranges of a pad file's numbers, (lo, hi, unit): wide enough for any pad a multirotor lands on, narrow enough that
#: a slip (1e9 m LEDs, a blink once in 1e300 s) is refused. ``x``/``y`` are in the file's units (m, or units of a);
#: every marker must also lie within `MAX_HALF_EXTENT_M` of D once scaled.
PAD_RANGES = {
    "a_m": (0.01, 100.0, "m"),
    "x": (-1000.0, 1000.0, ""),
    "y": (-1000.0, 1000.0, ""),
    "led_diameter_m": (0.001, 5.0, "m"),
    "intensity": (0.01, 100.0, ""),
    # The slowest blink must repeat within a trial's identification hold: 0.05 Hz is one period in 20 s.
    "frequency_hz": (0.05, 100.0, "Hz"),
}
MAX_HALF_EXTENT_M = 500.0

#: Longest pad or marker name (characters), and most markers on one pad (the layout checks grow as N³).
MAX_NAME_CHARS = 64
MAX_MARKERS = 64


@dataclass(frozen=True, slots=True)
class BlinkCode:
    """Blink schedule of an active marker: on while ``frac(f·t + phase) < duty``.

    Attributes:
        frequency_hz: blink frequency f (Hz), > 0.
        duty: fraction of each period the LED is on, in (0, 1).
        phase: offset in cycles, in [0, 1): the LED switches on at t = (k − phase)/f.
    """

    frequency_hz: float
    duty: float
    phase: float = 0.0

    @property
    def period_s(self) -> float:
        """Blink period 1/f (s)."""
        return 1.0 / self.frequency_hz


def cross2(v1: np.ndarray, v2: np.ndarray) -> np.ndarray:
    """2-D cross product ``v1.x*v2.y − v1.y*v2.x`` over the last axis (shapes (..., 2) → (...)).

    Positive means the rotation from v1 to v2 is clockwise seen from above in pad (north, east) coordinates and
    clockwise on screen in pixel (x right, y down) coordinates.
    """
    return v1[..., 0] * v2[..., 1] - v1[..., 1] * v2[..., 0]


def cross_ratio(p: np.ndarray) -> float:
    """Cross ratio ``(|p1p3|·|p2p4|)/(|p2p3|·|p1p4|)`` of four collinear points in order, shape (4, 2) (docs/pad_format.md)."""
    d = lambda i, j: float(np.hypot(*(p[i] - p[j])))  # noqa: E731
    return d(0, 2) * d(1, 3) / (d(1, 2) * d(0, 3))


def identity_code(q: np.ndarray, d: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Identity code of Eq. 16: ``isClockwise(DQ, D→corner)`` for the 4 corners (A, E, C, G).

    Args:
        q: candidate active-marker points, shape (M, 2) (pad or pixel coordinates).
        d: the shared finder marker D, shape (2,).
        corners: the corner markers A, E, C, G, shape (4, 2), same coordinates as ``q``.
    Returns:
        (M, 4) uint8 array of 0/1.
    """
    dq = np.atleast_2d(q) - d
    dc = corners - d
    return (cross2(dq[:, None, :], dc[None, :, :]) > 0).astype(np.uint8)


@dataclass(frozen=True, eq=False)
class PadModel:
    """A validated LED pad layout with everything the recognition derives from it.

    Attributes:
        name: pad name (from the file).
        names: marker names, length N.
        roles: ``"finder"`` or ``"active"`` per marker, length N.
        pts_l: marker positions in the pad frame (m), shape (N, 3), z = 0.
        blink: per marker, its :class:`BlinkCode` (active) or None (finder, always on).
        led_diameter_m: physical LED diameter per marker (m), shape (N,).
        intensity: relative radiant intensity per marker (1.0 = nominal), shape (N,).
        finder_sets: the two collinear finder sets as marker indices ordered ``(lone, D, near, far)``; set 1 first
            (its lone marker A turns clockwise into set 2's lone marker E).
        center: index of the shared marker D.
        corners: indices of the corners (A, E, C, G) in Eq. 16 order.
        cross_ratios: cross ratio of each finder set in that order, shape (2,).
        active: indices of the active markers, in file order.
        id_codes: identity code of each active marker (Eq. 16), shape (n_active, 4), 0/1.
        active_lines: for each active marker, the two finder indices it lies between (§4.2 step 2).
        source: file the model was loaded from (for error messages), or "".
    """

    name: str
    names: tuple[str, ...]
    roles: tuple[str, ...]
    pts_l: np.ndarray
    blink: tuple[BlinkCode | None, ...]
    led_diameter_m: np.ndarray
    intensity: np.ndarray
    finder_sets: tuple[tuple[int, int, int, int], tuple[int, int, int, int]]
    center: int
    corners: tuple[int, int, int, int]
    cross_ratios: np.ndarray
    active: tuple[int, ...]
    id_codes: np.ndarray
    active_lines: tuple[tuple[int, int], ...]
    source: str = ""

    def __post_init__(self) -> None:
        # Read-only arrays: one loaded model is shared by every user of the file (see `load_pad`).
        for a in (self.pts_l, self.led_diameter_m, self.intensity, self.cross_ratios, self.id_codes):
            a.setflags(write=False)

    @property
    def side_m(self) -> float:
        """Side of the square the outermost markers span (m): 4a for the LED pad."""
        return 2.0 * float(np.max(np.abs(self.pts_l[:, :2])))

    @property
    def half_extent_m(self) -> float:
        """Half the side of that square (m): the largest |x| or |y| of a marker, 2a for the LED pad (3 m by default)."""
        return float(np.max(np.abs(self.pts_l[:, :2])))

    def contains(self, p_l: np.ndarray) -> bool:
        """Whether a pad-frame point (m) lies over the pad square."""
        h = 0.5 * self.side_m
        return abs(float(p_l[0])) <= h and abs(float(p_l[1])) <= h

    def __repr__(self) -> str:
        return f"PadModel({self.name!r}, markers={','.join(self.names)}, source={self.source!r})"

    @property
    def n_markers(self) -> int:
        """Number of markers N."""
        return len(self.names)

    @functools.cached_property
    def finders(self) -> tuple[int, ...]:
        """Indices of the finder markers (a function of ``roles`` alone: derived once; detection and identification
        ask it several times a frame)."""
        return tuple(i for i, r in enumerate(self.roles) if r == ROLE_FINDER)

    @property
    def pts_2d(self) -> np.ndarray:
        """Marker positions (north, east) in the pad frame (m), shape (N, 2)."""
        return self.pts_l[:, :2]

    @property
    def size_m(self) -> float:
        """Largest distance between two markers (m)."""
        p = self.pts_2d
        return float(np.max(np.linalg.norm(p[:, None] - p[None], axis=-1)))

    def index(self, name: str) -> int:
        """Index of the marker called ``name``."""
        return self.names.index(name)

    def on_fraction(self, t0: float, t1: float) -> np.ndarray:
        """Fraction of the interval [t0, t1] (s) each marker is lit, shape (N,); finder markers give 1.

        With t1 == t0 it is the instantaneous state (0 or 1).
        """
        out = np.ones(self.n_markers)
        for i in self.active:
            out[i] = blink_on_fraction(self.blink[i], t0, t1)
        return out


def blink_on_fraction(code: BlinkCode, t0: float, t1: float) -> float:
    """Fraction of [t0, t1] (s) during which a square wave with ``code`` is on (exact integral)."""
    f, d = code.frequency_hz, code.duty

    def on_cycles(t: float) -> float:
        # Integral of the on-state in cycles: whole cycles contribute d each, the last partial min(frac, d).
        u = t * f + code.phase
        k = math.floor(u)
        return k * d + min(u - k, d)

    if t1 <= t0:
        # At an edge the state just after it counts (half-open on-interval); 1e-9 cycles absorbs the rounding of
        # t = k/fs, which would otherwise put samples on either side of an edge at random.
        u = t0 * f + code.phase + 1e-9
        return 1.0 if (u - math.floor(u)) < d else 0.0
    return (on_cycles(t1) - on_cycles(t0)) / ((t1 - t0) * f)


@dataclass(frozen=True, eq=False)
class PlacedPad:
    """A pad placed in the world.

    Attributes:
        name: instance name (e.g. ``"target"``, ``"decoy"``).
        model: its layout and blink codes.
        p_w: position of the pad origin (marker D) in world NED (m), shape (3,); z = 0 on the ground.
        yaw: pad yaw (rad): the pad's x axis points this far clockwise from north.
        clock_offset_s: the pad's blink clock runs at t + clock_offset_s (s), so two pads need not blink in phase.
    """

    name: str
    model: PadModel
    p_w: np.ndarray
    yaw: float = 0.0
    clock_offset_s: float = 0.0

    @property
    def R_w_l(self) -> np.ndarray:
        """Rotation pad → world (3×3): rotation about +z (down) by the yaw."""
        return rot_z(self.yaw)

    def markers_w(self) -> np.ndarray:
        """Marker positions in world NED (m), shape (N, 3): ``p_w + R_w_l p_l``."""
        return np.asarray(self.p_w, float) + self.model.pts_l @ self.R_w_l.T

    def is_lit(self, marker: int | str, t0: float, t1: float | None = None) -> float:
        """Fraction of the exposure [t0, t1] (s, simulation time) the marker is lit, in [0, 1].

        With t1 omitted or equal to t0, the instantaneous state (0.0 or 1.0).
        """
        i = self.model.index(marker) if isinstance(marker, str) else int(marker)
        code = self.model.blink[i]
        if code is None:
            return 1.0
        t1 = t0 if t1 is None else t1
        return blink_on_fraction(code, t0 + self.clock_offset_s, t1 + self.clock_offset_s)

    def on_fraction(self, t0: float, t1: float) -> np.ndarray:
        """Lit fraction of every marker over [t0, t1] (s, simulation time), shape (N,)."""
        return self.model.on_fraction(t0 + self.clock_offset_s, t1 + self.clock_offset_s)


# ---------------------------------------------------------------------------------------------------------------
# Loading and invariant checks


def default_pad_path() -> Path:
    """Path of the default pad file (docs/pad_format.md, a = 1.5 m)."""
    return Path(str(resources.files("landsim.pads") / "builtin" / "led_default.toml"))


def decoy_pad_path() -> Path:
    """Path of the decoy pad file: the default finder layout with other blink codes."""
    return Path(str(resources.files("landsim.pads") / "builtin" / "led_decoy.toml"))


def load_default_pad(camera_rate_hz: float | None = 10.0) -> PadModel:
    """Load the default pad, checking Nyquist against ``camera_rate_hz`` (10 fps, the LED paper's §6)."""
    return load_pad(default_pad_path(), camera_rate_hz)


def load_pad(path: str | Path, camera_rate_hz: float | None = None) -> PadModel:
    """Load and validate a pad file.

    Args:
        path: TOML pad file (format in ``docs/pad_format.md``).
        camera_rate_hz: camera frame rate (Hz); when given, every blink frequency must be below half of it.
    Raises:
        ConfigError: unreadable file, missing or bad field, or a broken layout invariant (named in the message).
    """
    path = Path(path)
    try:
        if not path.is_file():
            raise ConfigError("cannot read the pad file: no such file, or not a regular file. Check the path.",
                              path=str(path))
        if path.stat().st_size > MAX_FILE_BYTES:
            raise ConfigError(f"is larger than {MAX_FILE_BYTES} bytes; a pad file is a few kB. Check that this is "
                              "the right file.", path=str(path))
        data = path.read_bytes()
    except (OSError, ValueError) as e:  # ValueError: a path the OS cannot take (an embedded NUL)
        if isinstance(e, ConfigError):
            raise
        raise ConfigError(f"cannot read the pad file ({e}). Check the path.", path=str(path)) from None
    return _pad_from_bytes(data, str(path), camera_rate_hz)


@functools.lru_cache(maxsize=32)
def _pad_from_bytes(data: bytes, source: str, camera_rate_hz: float | None) -> PadModel:
    """`load_pad` after the read, memoised on the file's bytes: a trial and its recorder load the same pads, and
    deriving the layout costs milliseconds. Errors are raised, never cached."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ConfigError(f"not valid TOML ({e}). Save it as UTF-8 text.", path=source) from None
    doc = parse_toml(text, source)
    kind = doc.get("kind", "led")
    if kind not in ("led", "fiducial"):
        raise ConfigError(f"'kind' must be \"led\" (the default) or \"fiducial\" (ArUco markers), got {show(kind)}.",
                          path=source, field="kind")
    if kind == "fiducial":  # an ArUco pad (docs/pad_format.md, "Fiducial pads")
        from landsim.pads.fiducial import fiducial_from_dict

        return fiducial_from_dict(doc, source=source)
    return pad_from_dict(doc, source=source, camera_rate_hz=camera_rate_hz)


def _num(d: dict, key: str, src: str, fld: str, default: float | None = None) -> float:
    """The number ``d[key]`` (or ``default`` when absent), finite and, for a key of `PAD_RANGES`, in its range."""
    if key not in d:
        if default is not None:
            return default
        raise ConfigError(f"missing number '{key}'. Add it.", path=src, field=fld)
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(f"'{key}' must be a finite number, got {show(v)}. Fix the value.", path=src, field=fld)
    try:
        x = float(v)
    except OverflowError:  # an integer beyond ±1.8e308
        x = math.inf
    if not math.isfinite(x):
        raise ConfigError(f"'{key}' must be a finite number, got {show(v)}. Fix the value.", path=src, field=fld)
    if key in PAD_RANGES:
        lo, hi, unit = PAD_RANGES[key]
        u = f" {unit}" if unit else ""
        if not lo <= x <= hi:
            raise ConfigError(f"'{key}' = {show(v)}{u} is out of range; it must be from {lo} to {hi}{u}.", path=src,
                              field=fld)
    return x


def _known_keys(d: dict, known: Sequence[str], src: str, fld: str) -> None:
    """Refuse a key of table ``d`` that is not in ``known``, suggesting the closest known key."""
    for key in d:
        if key not in known:
            close = difflib.get_close_matches(str(key), known, n=1)
            hint = f" Did you mean '{close[0]}'?" if close else ""
            raise ConfigError(f"unknown key '{key}'.{hint} Known keys here: {', '.join(known)}.", path=src,
                              field=f"{fld}.{key}" if fld else str(key))


def _name(v: object, src: str, fld: str, what: str, example: str) -> str:
    """A pad or marker name: a non-empty printable string of at most `MAX_NAME_CHARS` characters."""
    if not isinstance(v, str) or not v:
        raise ConfigError(f"missing {what} (a non-empty string). Add e.g. name = \"{example}\".", path=src, field=fld)
    check_text(v, src, fld, {"lo": 1, "hi": MAX_NAME_CHARS})
    return v


def pad_from_dict(doc: dict, source: str = "<dict>", camera_rate_hz: float | None = None) -> PadModel:
    """Build and validate a :class:`PadModel` from a parsed pad document (same schema as the TOML file).

    Raises:
        ConfigError: naming the file, the field and the broken invariant.
    """
    src = source
    if not isinstance(doc, dict):
        raise ConfigError("a pad file is a TOML document of keys and [[marker]] tables.", path=src)
    _known_keys(doc, PAD_KEYS, src, "")
    name = _name(doc.get("name"), src, "name", "pad 'name'", "led_default")
    units = doc.get("units", "m")
    if units == "a":
        scale = _num(doc, "a_m", src, "a_m")
    elif units == "m":
        if "a_m" in doc:
            raise ConfigError("'a_m' scales x and y only with units = \"a\". Add units = \"a\" or remove a_m.",
                              path=src, field="a_m")
        scale = 1.0
    else:
        raise ConfigError(f"'units' must be \"m\" or \"a\", got {show(units)}.", path=src, field="units")
    led_d = _num(doc, "led_diameter_m", src, "led_diameter_m", DEFAULT_LED_DIAMETER_M)
    markers = doc.get("marker")
    if not isinstance(markers, list) or not markers:
        raise ConfigError("no [[marker]] tables. List every marker with name, role, x, y.", path=src, field="marker")
    if len(markers) > MAX_MARKERS:
        raise ConfigError(f"{len(markers)} markers; a pad has at most {MAX_MARKERS} (the LED pad has 10).", path=src,
                          field="marker")

    names: list[str] = []
    roles: list[str] = []
    pts: list[tuple[float, float]] = []
    blinks: list[BlinkCode | None] = []
    diam: list[float] = []
    inten: list[float] = []
    for k, m in enumerate(markers):
        fld = f"marker[{k}]"
        if not isinstance(m, dict):
            raise ConfigError("each marker must be a table.", path=src, field=fld)
        _known_keys(m, MARKER_KEYS, src, fld)
        nm = _name(m.get("name"), src, fld + ".name", "marker 'name'", "D")
        fld = f"marker '{nm}'"
        if nm in names:
            raise ConfigError(f"duplicate marker name '{nm}'. Every marker needs a unique name.", path=src, field=fld)
        role = m.get("role")
        if role not in (ROLE_FINDER, ROLE_ACTIVE):
            raise ConfigError(f"role must be \"finder\" or \"active\", got {role!r}.", path=src, field=fld + ".role")
        x = _num(m, "x", src, fld + ".x") * scale
        y = _num(m, "y", src, fld + ".y") * scale
        z = _num(m, "z", src, fld + ".z", 0.0)
        if z != 0.0:
            raise ConfigError(f"z = {z}: every marker lies on the pad surface (z = 0). Remove z or set it to 0.",
                              path=src, field=fld + ".z")
        if max(abs(x), abs(y)) > MAX_HALF_EXTENT_M:
            raise ConfigError(f"the marker lies {max(abs(x), abs(y)):g} m from D; a pad is at most "
                              f"{2 * MAX_HALF_EXTENT_M:g} m across. Check x, y and a_m.", path=src, field=fld)
        d_i = _num(m, "led_diameter_m", src, fld + ".led_diameter_m", led_d)
        i_i = _num(m, "intensity", src, fld + ".intensity", 1.0)
        b = m.get("blink")
        if role == ROLE_FINDER:
            if b is not None:
                raise ConfigError("a finder marker is always on and has no blink code. Remove 'blink' or make it "
                                  "an active marker.", path=src, field=fld + ".blink")
            code = None
        else:
            if not isinstance(b, dict):
                raise ConfigError("an active marker needs blink = { frequency_hz = ..., duty = ..., phase = ... }.",
                                  path=src, field=fld + ".blink")
            _known_keys(b, BLINK_KEYS, src, fld + ".blink")
            f = _num(b, "frequency_hz", src, fld + ".blink.frequency_hz")
            duty = _num(b, "duty", src, fld + ".blink.duty")
            ph = _num(b, "phase", src, fld + ".blink.phase", 0.0)
            if not 0.0 < duty < 1.0:
                raise ConfigError(f"duty = {duty} must be strictly between 0 and 1 (a fraction, not percent).",
                                  path=src, field=fld + ".blink.duty")
            if not 0.0 <= ph < 1.0:
                raise ConfigError(f"phase = {ph} must be in [0, 1) cycles.", path=src, field=fld + ".blink.phase")
            if camera_rate_hz is not None and not f < camera_rate_hz / 2.0:
                raise ConfigError(
                    f"invariant 'Nyquist': blink frequency {f} Hz is not below half the camera rate "
                    f"({camera_rate_hz} Hz / 2 = {camera_rate_hz / 2} Hz), so the camera cannot measure it. "
                    f"Lower the frequency or raise the camera rate.", path=src, field=fld + ".blink.frequency_hz")
            code = BlinkCode(f, duty, ph)
        names.append(nm)
        roles.append(role)
        pts.append((x, y))
        blinks.append(code)
        diam.append(d_i)
        inten.append(i_i)

    p2 = np.array(pts, float)
    derived = derive_layout(p2, roles, names, src)
    if ROLE_ACTIVE not in roles:
        raise ConfigError("the pad has no active marker, so its blink codes cannot identify it (nor tell it from "
                          "a decoy). Add at least one [[marker]] with role = \"active\" and a blink code.", path=src,
                          field="marker")
    # Two LEDs wider than the gap between them would merge into one blob.
    gap = min(float(np.hypot(*(p2[i] - p2[j]))) for i, j in itertools.combinations(range(len(p2)), 2))
    for k, d_k in enumerate(diam):
        if d_k >= gap:
            raise ConfigError(f"led_diameter_m = {d_k:g} m is not smaller than the closest two markers' spacing "
                              f"({gap:g} m), so neighbouring LEDs would merge. Use smaller LEDs.", path=src,
                              field=f"marker '{names[k]}'.led_diameter_m")
    pts_l = np.column_stack([p2, np.zeros(len(p2))])
    return PadModel(
        name=name, names=tuple(names), roles=tuple(roles), pts_l=pts_l, blink=tuple(blinks),
        led_diameter_m=np.array(diam), intensity=np.array(inten), source=src, **derived,
    )


def _collinear_groups(p: np.ndarray, idx: Sequence[int], tol: float) -> list[tuple[int, ...]]:
    """Maximal collinear subsets (size ≥ 3) of the points ``p[idx]``, as sorted index tuples."""
    groups: set[tuple[int, ...]] = set()
    for i, j in itertools.combinations(idx, 2):
        u = p[j] - p[i]
        n = np.array([-u[1], u[0]]) / np.hypot(*u)
        on = tuple(k for k in idx if abs(float((p[k] - p[i]) @ n)) <= tol)
        if len(on) >= 3:
            groups.add(on)
    return sorted(groups)


def derive_layout(p: np.ndarray, roles: Sequence[str], names: Sequence[str], src: str = "<dict>") -> dict:
    """Check the docs/pad_format.md invariants of a layout and derive the recognition data.

    Args:
        p: marker positions (north, east) in m, shape (N, 2).
        roles: role per marker.
        names: marker names (for messages).
    Returns:
        dict with the derived :class:`PadModel` fields (finder_sets, center, corners, cross_ratios, active,
        id_codes, active_lines).
    Raises:
        ConfigError naming the broken invariant.
    """
    n = len(p)
    finders = [i for i in range(n) if roles[i] == ROLE_FINDER]
    active = [i for i in range(n) if roles[i] == ROLE_ACTIVE]
    size = float(np.max(np.linalg.norm(p[:, None] - p[None], axis=-1))) if n > 1 else 0.0
    # Positions are design data; 1e-6 of the pad size separates "on the line" from "off it" with no ambiguity.
    tol = 1e-6 * max(size, 1e-9)
    nm = lambda ids: ",".join(names[i] for i in ids)  # noqa: E731

    def fail(inv: str, msg: str) -> ConfigError:
        return ConfigError(f"invariant '{inv}' broken: {msg}", path=src, field="marker")

    dmin = min((float(np.hypot(*(p[i] - p[j]))) for i, j in itertools.combinations(range(n), 2)), default=1.0)
    if dmin <= tol:
        raise fail("distinct positions", "two markers share a position. Move one of them.")

    groups = _collinear_groups(p, finders, tol)
    big = [g for g in groups if len(g) > 4]
    if big:
        raise fail("two 4-collinear finder sets",
                   f"finder markers {nm(big[0])} are {len(big[0])} on one line; each set must hold exactly four. "
                   "Move a marker off the line.")
    fours = [g for g in groups if len(g) == 4]
    if len(fours) != 2:
        raise fail("two 4-collinear finder sets",
                   f"found {len(fours)} sets of four collinear finder markers "
                   f"({'; '.join(nm(g) for g in fours) or 'none'}), need exactly two. Move the finder markers so "
                   "that exactly two lines hold four of them.")
    shared = set(fours[0]) & set(fours[1])
    if len(shared) != 1:
        raise fail("sets share one marker",
                   f"the two collinear finder sets {nm(fours[0])} and {nm(fours[1])} share {len(shared)} markers, "
                   "need exactly one (D).")
    center = shared.pop()
    stray = [i for i in finders if i not in fours[0] and i not in fours[1]]
    if stray:
        raise fail("every finder on a set",
                   f"finder markers {nm(stray)} are on neither collinear set; detection could not name them. "
                   "Move them onto a set or make them active markers.")

    ordered = []
    for g in fours:
        u = p[g[1]] - p[g[0]]
        t = {i: float((p[i] - p[g[0]]) @ u) for i in g}
        seq = sorted(g, key=lambda i: t[i])
        k = seq.index(center)
        if k in (0, 3):
            raise fail("shared marker inside both sets",
                       f"the shared marker {names[center]} is at the end of the set {nm(seq)}; it must lie between "
                       "the other markers so that the corners of Eq. 16 are four distinct markers.")
        if k == 2:
            seq = seq[::-1]  # orient as (lone, D, near, far)
        ordered.append(tuple(seq))
    s1, s2 = ordered
    c = float(cross2(p[s1[0]] - p[center], p[s2[0]] - p[center]))
    if c < 0:
        s1, s2 = s2, s1  # set 1's lone marker (A) turns clockwise into set 2's (E)
    corners = (s1[0], s2[0], s1[3], s2[3])
    for tri in itertools.combinations(corners, 3):
        a, b, cc = p[list(tri)]
        area = abs(float(cross2(b - a, cc - a)))
        if area <= tol * size:
            raise fail("no three corners collinear",
                       f"corner markers {nm(tri)} are collinear; the pose needs four corners in general position.")
    crs = np.array([cross_ratio(p[list(s1)]), cross_ratio(p[list(s2)])])

    groups_all = _collinear_groups(p, list(range(n)), tol)
    extra = [g for g in groups_all if len(g) >= 4 and g not in fours]
    if extra:
        raise fail("lit active markers make no new 4-collinear set",
                   f"markers {nm(extra[0])} are {len(extra[0])} on one line; with the active markers lit, detection "
                   "would see a third collinear set. Move an active marker off that line.")

    cpts = p[list(corners)]
    codes = []
    lines = []
    for q in active:
        dq = p[q] - p[center]
        cr = cross2(dq[None], cpts - p[center])
        if np.any(np.abs(cr) <= tol * size):
            raise fail("distinct identity codes",
                       f"active marker {names[q]} is collinear with D and a corner, so its identity code (Eq. 16) "
                       "is undefined. Move it off that line.")
        codes.append((cr > 0).astype(np.uint8))
        best: tuple[int, int] | None = None
        best_len = math.inf
        for i, j in itertools.combinations(finders, 2):
            u = p[j] - p[i]
            L = float(np.hypot(*u))
            off = abs(float(cross2(u, p[q] - p[i]))) / L
            s = float((p[q] - p[i]) @ u) / L**2
            if off <= tol and 0.0 < s < 1.0 and L < best_len:
                best, best_len = (i, j), L
        if best is None:
            raise fail("active marker between two finders",
                       f"active marker {names[q]} lies between no two finder markers, so the collinearity "
                       "self-check (paper §4.2 step 2) has nothing to check. Move it onto a segment between two "
                       "finder markers.")
        lines.append(best)
    codes_arr = np.array(codes, np.uint8).reshape(len(active), 4)
    for a, b in itertools.combinations(range(len(active)), 2):
        if np.array_equal(codes_arr[a], codes_arr[b]):
            raise fail("distinct identity codes",
                       f"active markers {names[active[a]]} and {names[active[b]]} have the same identity code "
                       f"{codes_arr[a].tolist()}; they could not be told apart. Move one into another sector.")
    return dict(finder_sets=(s1, s2), center=center, corners=corners, cross_ratios=crs, active=tuple(active),
                id_codes=codes_arr, active_lines=tuple(lines))
