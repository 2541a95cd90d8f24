"""The layout's rules, read from the source with `ast` (docs/architecture.md).

Layers, bottom to top: core; pads and airframes; the truth side (vehicle, sensors, faults) and the onboard side (vision,
estimator, guidance, control); scenarios; sim; studies; the API and the CLI (landsim/). Every import points down.
The truth boundary is the rule that no onboard package imports the truth side, nor anything above it: the
estimators, the vision stage, guidance and control can only see the typed messages of `landsim.core.messages`.
"""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

#: Subpackage → layer; a module may import its own subpackage and any subpackage of a lower layer.
LAYER = {"core": 0, "pads": 1, "airframes": 1, "vehicle": 2, "sensors": 2, "faults": 2, "vision": 2, "estimator": 2,
         "guidance": 2, "controller": 2, "scenarios": 3, "sim": 4, "studies": 5, "landsim": 6}
TRUTH = {"vehicle", "sensors", "faults"}
ONBOARD = {"vision", "estimator", "guidance", "controller"}
SHARED = {"core", "pads", "airframes"}


def package_of(path: Path) -> str:
    return path.relative_to(REPO).parts[0]


def imports(path: Path) -> list[tuple[int, str]]:
    """(line, imported landsim subpackage) of every import in a file, wherever it sits (function bodies and
    TYPE_CHECKING blocks included)."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module]
        for n in names:
            parts = n.split(".")
            if parts[0] == "landsim":
                out.append((node.lineno, parts[1] if len(parts) > 1 else "landsim"))
            elif parts[0] in LAYER and parts[0] != "landsim":
                out.append((node.lineno, f"<bare {parts[0]}>"))  # the old top-level names must be gone
    return out


SOURCES = sorted(p for pkg in LAYER for p in (REPO / pkg).rglob("*.py"))


def test_every_source_file_is_in_a_known_package() -> None:
    assert SOURCES and all(package_of(p) in LAYER for p in SOURCES)
    assert {package_of(p) for p in SOURCES} == set(LAYER)


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(REPO)))
def test_imports_point_down_and_never_cross_the_truth_boundary(path: Path) -> None:
    pkg = package_of(path)
    bad = []
    for line, dep in imports(path):
        if dep.startswith("<bare"):
            bad.append(f"line {line}: imports {dep[6:-1]} outside the landsim namespace")
        elif dep == pkg:
            continue
        elif pkg in ONBOARD and dep not in SHARED:
            bad.append(f"line {line}: the onboard package {pkg} imports {dep} (onboard code sees core messages only)")
        elif pkg in TRUTH and dep not in SHARED | TRUTH:
            bad.append(f"line {line}: the truth-side package {pkg} imports {dep}")
        elif LAYER[dep] > LAYER[pkg] or (LAYER[dep] == LAYER[pkg] and pkg not in TRUTH):
            bad.append(f"line {line}: {pkg} (layer {LAYER[pkg]}) imports {dep} (layer {LAYER[dep]}), which is not below it")
    assert not bad, f"{path.relative_to(REPO)}:\n" + "\n".join(bad)


def test_the_checker_catches_an_onboard_module_reading_the_truth(tmp_path: Path, monkeypatch) -> None:
    # The rule above must be able to fail: a guidance module that imports the JSBSim vehicle is refused.
    fake = REPO / "guidance" / "_probe_truth_read.py"
    fake.write_text("from landsim.vehicle.state import VehicleState\n", encoding="utf-8")
    try:
        with pytest.raises(AssertionError, match="onboard package guidance imports vehicle"):
            test_imports_point_down_and_never_cross_the_truth_boundary(fake)
    finally:
        fake.unlink()


def test_the_onboard_side_imports_without_the_simulator() -> None:
    # Importing the whole onboard side in a fresh interpreter loads neither JSBSim nor the truth-side modules.
    code = ("import sys; import landsim.vision.pipeline, landsim.estimator.relative_nav, landsim.guidance.state_machine, "
            "landsim.controller.flight_control; "
            "bad = [m for m in sys.modules if m == 'jsbsim' or m.startswith(('landsim.vehicle', 'landsim.sensors', "
            "'landsim.sim', 'landsim.scenarios'))]; print(','.join(bad))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd="/")
    assert out.stdout.strip() == ""
