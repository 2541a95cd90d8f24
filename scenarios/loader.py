"""Load a scenario from a TOML path or a built-in name, with cross-field checks."""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from landsim.airframes.airframe import airframe_names
from landsim.core.config import build, check_value, read_toml
from landsim.core.errors import ConfigError, show
from landsim.scenarios.model import Scenario, ScenarioMeta

if TYPE_CHECKING:
    from landsim.core.camera import CameraModel
    from landsim.pads.pad import PlacedPad

BUILTIN_DIR = Path(__file__).resolve().parent / "builtin"


def builtin_names() -> list[str]:
    """Names of the built-in scenarios."""
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.toml"))


def builtin_descriptions() -> list[tuple[str, str]]:
    """(name, description) of each built-in scenario."""
    return [(n, load_scenario(n).scenario.description) for n in builtin_names()]


def resolve(name_or_path: str) -> Path:
    """The file of a built-in name or a path; `ConfigError` if neither exists."""
    if not name_or_path or not name_or_path.isprintable():
        raise ConfigError(f"{show(name_or_path)} is not a scenario: give a TOML path or a built-in name "
                          f"({', '.join(builtin_names())}), without control characters.")
    p = Path(name_or_path)
    try:
        exists = p.exists()
    except (OSError, ValueError):
        exists = False
    if p.suffix == ".toml" or exists:
        if not p.is_file():
            raise ConfigError(
                f"no such scenario file. Give a TOML path that exists, or one of the built-ins: {', '.join(builtin_names())}.",
                path=str(p),
            )
        return p
    builtin = BUILTIN_DIR / f"{name_or_path}.toml"
    if builtin.is_file():
        return builtin
    raise ConfigError(
        f"'{name_or_path}' is neither a scenario file nor a built-in scenario. Built-ins: {', '.join(builtin_names())} "
        "(list them with `landsim scenarios`)."
    )


def load_scenario(name_or_path: str, seed: int | None = None, overrides: Mapping[str, Any] | None = None) -> Scenario:
    """Parse, validate and return a scenario; ``seed`` overrides the file's seed. ``overrides`` maps dotted keys
    (``guidance.v3_pct``, ``pads.0.position_m``) to TOML values set in the file's document before it is validated,
    so they get exactly the checks and messages a value in the file gets."""
    path = resolve(name_or_path)
    src = str(path)
    doc = read_toml(path, "scenario")
    if overrides:
        src = f"{src} with --set"
        for key, value in overrides.items():
            set_dotted(doc, key, value, src)
    if "source" in doc:
        raise ConfigError("unknown key 'source' (it is set by landsim).", path=src, field="source")
    if "scenario" not in doc:
        raise ConfigError("is required but missing. Add a [scenario] table with at least `name = ...`.", path=src, field="scenario")
    sc: Scenario = build(Scenario, doc, src, "")
    if seed is not None:
        seed = check_value(ScenarioMeta, "seed", seed, None, "seed (given on the command line)")
        sc = dataclasses.replace(sc, scenario=dataclasses.replace(sc.scenario, seed=seed))
    sc = dataclasses.replace(sc, source=src)
    check(sc)
    return sc


def set_dotted(doc: dict, key: str, value: Any, src: str) -> None:
    """Set ``doc[a][b]… = value`` for the dotted ``key`` (a whole-number part indexes an array of tables), making
    the tables on the way; the schema then judges the key and the value."""
    parts = key.split(".")
    node: Any = doc
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise ConfigError(f"'{part}' is not an index of this array (it has {len(node)} entries, from 0).",
                                  path=src, field=".".join(parts[:i + 1]))
            part = int(part)  # type: ignore[assignment]
        elif not isinstance(node, dict) or not part:
            raise ConfigError(f"cannot set '{key}': '{'.'.join(parts[:i])}' is a value, not a table.", path=src, field=key)
        if last:
            node[part] = value
        else:
            if isinstance(node, dict) and part not in node:
                node[part] = {}
            node = node[part]


def check(sc: Scenario) -> None:
    """Cross-field checks the per-field schema cannot make."""
    src = sc.source
    if sc.scenario.airframe not in airframe_names():
        raise ConfigError(
            f"unknown airframe '{sc.scenario.airframe}'. Known airframes: {', '.join(airframe_names())}.",
            path=src,
            field="scenario.airframe",
        )
    phys, imu = sc.rates.physics_hz, sc.imu.rate_hz
    for fld, rate, base, base_name in (
        ("imu.rate_hz", imu, phys, "rates.physics_hz"),
        ("gps.rate_hz", sc.gps.rate_hz, imu, "imu.rate_hz"),
        ("compass.rate_hz", sc.compass.rate_hz, imu, "imu.rate_hz"),
        ("rates.outer_hz", sc.rates.outer_hz, imu, "imu.rate_hz"),
        ("rates.guidance_hz", sc.rates.guidance_hz, sc.rates.outer_hz, "rates.outer_hz"),
        ("rates.log_hz", sc.rates.log_hz, imu, "imu.rate_hz"),
    ):
        ratio = base / rate
        if rate > base or abs(ratio - round(ratio)) > 1e-9:
            raise ConfigError(
                f"{rate} Hz does not divide {base_name} = {base} Hz. The fixed-step scheduler runs every component on "
                f"a whole number of ticks of the rate below it: pick a rate such that {base}/rate is an integer.",
                path=src,
                field=fld,
            )
    if sc.camera.enabled:
        ratio = imu / sc.camera.rate_hz
        if abs(ratio - round(ratio)) > 1e-9:
            raise ConfigError(
                f"{sc.camera.rate_hz} Hz does not divide imu.rate_hz = {imu} Hz; pick a camera rate such that "
                f"{imu}/rate is an integer.", path=src, field="camera.rate_hz")
    if sc.camera.mode == "daylight" and sc.camera.street_lights:
        raise ConfigError("street lights are drawn by the night raster camera, not the daylight one: remove them or "
                          "set `mode = \"raster\"`.", path=src, field="camera.street_lights")
    if sc.camera.mode == "geometric":
        for fld, used in (("camera.street_lights", bool(sc.camera.street_lights)),
                          ("camera.motion_blur", sc.camera.motion_blur)):
            if used:
                raise ConfigError(f"`{fld.split('.')[1]}` needs rendered frames, and the geometric camera renders none: "
                                  "set `mode = \"raster\"` in [camera] or remove it.", path=src, field=fld)
    if sc.guidance.mode in ("aruco-static", "aruco-adaptive") and not (sc.camera.enabled and sc.camera.mode == "daylight"):
        raise ConfigError(f"mode \"{sc.guidance.mode}\" flies on ArUco markers: add `[camera]` with `enabled = true` and "
                          "`mode = \"daylight\"`, and a fiducial target pad (e.g. file = \"aruco_default\").",
                          path=src, field="guidance.mode")
    if sc.guidance.mode == "vision-landing" and not sc.camera.enabled:
        raise ConfigError("a vision-landing needs the camera: add `[camera]` with `enabled = true`.", path=src,
                          field="camera.enabled")
    names = [p.name for p in sc.pads]
    if len(set(names)) != len(names):
        raise ConfigError("pad names must be unique.", path=src, field="pads.name")
    targets = [p for p in sc.pads if p.target]
    if (sc.guidance.mode != "hold" or sc.camera.enabled) and len(targets) != 1:
        raise ConfigError(
            f"a landing, and the camera's vision stage, need exactly one pad with `target = true`; found {len(targets)}.",
            path=src, field="pads.target"
        )
    # NED: z is down and the ground is z = 0 at home, so a start (or a waypoint) with z > 0 is underground.
    if sc.start.position_m[2] > 0.0:
        raise ConfigError(f"z = {sc.start.position_m[2]} m is below the ground (z is down: a height of h m is "
                          "z = −h, and 0 starts on the ground). Give z ≤ 0.", path=src, field="start.position_m[2]")
    for k, w in enumerate(sc.kinematic.waypoints):
        if w.position_m[2] > 0.0:
            raise ConfigError(f"z = {w.position_m[2]} m is below the ground (z is down: a height of h m is z = −h). "
                              "Give z ≤ 0.", path=src, field=f"kinematic.waypoints[{k}].position_m[2]")
    if sc.scenario.vehicle == "kinematic":
        wps = sc.kinematic.waypoints
        if not wps:
            raise ConfigError("a kinematic vehicle needs at least one waypoint.", path=src, field="kinematic.waypoints")
        ts = [w.t_s for w in wps]
        if any(b <= a for a, b in zip(ts, ts[1:])):
            raise ConfigError("waypoint times must increase strictly.", path=src, field="kinematic.waypoints.t_s")
    # Every pad file loads and passes its invariants (and Nyquist against the camera, when there is one).
    placed = load_pads(sc, sc.camera.rate_hz if sc.camera.enabled else None)
    if sc.camera.enabled:
        target = next(pp for pp, is_t in placed if is_t)
        fiducial = getattr(target.model, "kind", "led") == "fiducial"
        if fiducial != (sc.camera.mode == "daylight"):
            i = next(k for k, p in enumerate(sc.pads) if p.target)
            raise ConfigError(
                f"the target pad '{target.name}' is {'a fiducial (ArUco)' if fiducial else 'an LED'} pad and the camera "
                f"mode is \"{sc.camera.mode}\": " + ("fiducial pads are seen by the daylight camera, set `mode = "
                "\"daylight\"` in [camera]" if fiducial else "LED pads are seen by the geometric or raster camera, set "
                "`mode = \"geometric\"` or \"raster\" in [camera], or use a fiducial pad file") + ".",
                path=src, field=f"pads[{i}].file")
    _check_faults(sc, placed)


def _check_faults(sc: Scenario, placed: list) -> None:
    """Every [faults] entry names a pad, marker and rotor the scenario has, and acts on something it flies."""
    from landsim.airframes.airframe import load_airframe

    pads = {pp.name: pp.model.names for pp, _ in placed}
    active = {pp.name: tuple(pp.model.names[i] for i in pp.model.active) for pp, _ in placed}
    bad = sc.faults.check_against(pads, active, load_airframe(sc.scenario.airframe).n_rotors, sc.camera.enabled,
                                  sc.scenario.vehicle == "jsbsim")
    if bad is not None:
        raise ConfigError(bad[1], path=sc.source, field=bad[0])


def pad_file(sc: Scenario, i: int) -> Path:
    """The pad TOML of pad ``i``: a built-in name or a path relative to the scenario file."""
    from landsim.pads.pad import default_pad_path

    pad = sc.pads[i]
    builtin = default_pad_path().parent / f"{pad.file}.toml"
    if builtin.is_file():
        return builtin
    p = Path(pad.file)
    if not p.is_absolute():
        p = Path(sc.source).parent / p
    if not p.is_file():
        raise ConfigError(
            f"pad file '{pad.file}' not found (looked for the built-in pads and {p}). Give a built-in pad name "
            f"(led_default, led_decoy, aruco_default) or a path relative to the scenario.",
            path=sc.source,
            field=f"pads[{i}].file",
        )
    return p


def camera_model(sc: Scenario) -> CameraModel:
    """The camera of ``[camera]``: intrinsics from the resolution and HFOV, distortion, the downward mount
    ``R_BC_DOWN``, the lever arm, rate and exposure."""
    from landsim.core.camera import CameraModel

    c = sc.camera
    return CameraModel.from_fov(c.width, c.height, c.hfov_deg, dist=np.array(c.distortion, float),
                                lever_b=np.array(c.lever_arm_m, float), rate_hz=c.rate_hz, exposure_s=c.exposure_s)


def load_pads(sc: Scenario, camera_rate_hz: float | None = None) -> list[tuple[PlacedPad, bool]]:
    """Every pad of the scenario loaded and placed in the world, with its target flag. ``camera_rate_hz`` adds the
    pad files' Nyquist check against the camera."""
    from landsim.pads.pad import PlacedPad, load_pad

    out = []
    for i, p in enumerate(sc.pads):
        model = load_pad(pad_file(sc, i), camera_rate_hz)
        p_w = np.array([p.position_m[0], p.position_m[1], 0.0])
        out.append((PlacedPad(p.name, model, p_w, math.radians(p.yaw_deg)), p.target))
    return out
