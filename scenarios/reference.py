"""The scenario-format reference in docs/scenarios.md, generated from the schema so it cannot drift.

Regenerate with `python -m landsim.scenarios.reference > docs/scenarios.md`; a test checks the file is current.
"""
from __future__ import annotations

import dataclasses
import typing

from landsim.core.config import describe
from landsim.faults.config import FaultsConfig
from landsim.scenarios.model import KinematicConfig, Scenario, WaypointConfig

_INTRO = """# Scenario files

A scenario is a TOML file; every table is optional except `[scenario]`. Run one with `landsim run FILE.toml`,
or a built-in by name (`landsim scenarios` lists them; their files are in `scenarios/builtin/`). Pad files are
described in `docs/pad_format.md`.

Bad input stops the run before anything is written, with exit status 2 and one paragraph naming the file, the
field and the problem: unknown keys (with the closest known key), missing required keys, wrong types, arrays of
the wrong length, values out of range, unknown choices, rates that do not divide the rate below them, a missing
pad file, and a landing without exactly one target pad.

Frames: world NED (x north, y east, z down) with the origin at home on the ground, so a height of 20 m is
`z = -20`. Units are SI, except where a key names another unit (`_deg`).

This reference is generated from `scenarios/model.py` (`python -m landsim.scenarios.reference`).
"""


def render() -> str:
    """The whole reference as Markdown."""
    out = [_INTRO]
    hints = typing.get_type_hints(Scenario)
    for f in dataclasses.fields(Scenario):
        if f.name == "source":
            continue
        cls = hints[f.name]
        if typing.get_origin(cls) is list:
            cls, title = typing.get_args(cls)[0], f"[[{f.name}]]"
        else:
            title = f"[{f.name}]"
        out.append(_table(title, cls, f.name))
        for sub in dataclasses.fields(cls):  # a table inside the section, such as [control.gains]
            sub_cls = typing.get_type_hints(cls)[sub.name]
            if dataclasses.is_dataclass(sub_cls):
                out.append(_table(f"[{f.name}.{sub.name}]", sub_cls, f"{f.name}.{sub.name}"))
        if cls is KinematicConfig:
            out.append(_table("[[kinematic.waypoints]]", WaypointConfig, "kinematic.waypoints"))
        if cls is FaultsConfig:  # one array of tables per fault kind
            for kind, tp in typing.get_type_hints(FaultsConfig).items():
                out.append(_table(f"[[faults.{kind}]]", typing.get_args(tp)[0], f"faults.{kind}"))
    return "\n".join(out)


def _table(title: str, cls: type, prefix: str) -> str:
    doc = " ".join((cls.__doc__ or "").strip().split("\n\n")[0].split())  # the first paragraph
    lines = [f"## `{title}`", "", doc, "", "| key | type | default | meaning |", "|---|---|---|---|"]
    hints = typing.get_type_hints(cls)
    for key, tp, default, meaning in describe(cls, ""):
        if (cls is KinematicConfig and key == "waypoints") or dataclasses.is_dataclass(hints[key]):
            continue  # a table of its own
        lines.append(f"| `{key}` | {tp.replace('|', '∣')} | `{default}` | {meaning} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(render(), end="")
