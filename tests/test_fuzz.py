"""Fuzzing the inputs as a new user would (hypothesis): malformed scenarios, pad files and command lines.

Every case must end in one of two ways: accepted (and then every number it holds is finite), or refused with a
`ConfigError` whose message is one printable line starting with the file it names (and the field, once the file
parses), which `landsim` prints as ``landsim: error: …`` with exit status 2. Never a traceback, never another
exception. The cases are derandomised, so the suite is the same on every run; each test counts its cases and the
four together hold more than 1,000. Everything runs in-process (loader, pad loader, `landsim.cli.main`) except a
handful of subprocess checks of the installed `landsim` command at the end.
"""
from __future__ import annotations

import contextlib
import dataclasses
import io
import math
import os
import subprocess
import sys
import tomllib
import typing
from pathlib import Path
from typing import Any, get_args, get_origin, get_type_hints

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from landsim.cli import main
from landsim.core.errors import ConfigError
from landsim.pads.pad import PadModel, default_pad_path, load_pad
from landsim.scenarios.loader import load_scenario
from landsim.scenarios.model import Scenario

#: Cases per test (the sum is the suite's size, asserted by each test on the cases it really ran).
N_SCENARIOS, N_RAW, N_PADS, N_CLI = 420, 100, 250, 250

FUZZ = settings(deadline=None, derandomize=True, database=None, print_blob=False,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much])


# ----------------------------------------------------------------------------------------------------- TOML writing
def toml_value(v: Any) -> str:
    """``v`` as a TOML value (inline tables and arrays; floats including nan and ±inf; integers of any size)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return toml_string(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{toml_string(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, Deep):
        return "[" * v.depth + "]" * v.depth
    raise TypeError(type(v))


#: TOML basic-string escapes: quotes, backslashes and control characters (surrogates cannot be written at all).
_ESCAPES = {**{c: f"\\u{c:04x}" for c in [*range(0x20), 0x7F]}, ord('"'): '\\"', ord("\\"): "\\\\",
            **{c: "?" for c in range(0xD800, 0xE000)}}


def toml_string(s: str) -> str:
    """A TOML basic string: every character TOML does not take literally is escaped."""
    return '"' + s.translate(_ESCAPES) + '"'


def toml_doc(doc: dict) -> str:
    """A document of top-level keys, [tables] and [[arrays of tables]] (one level, as the scenario and pad files)."""
    lines = [f"{toml_string(k)} = {toml_value(v)}" for k, v in doc.items()
             if not isinstance(v, dict) and not (isinstance(v, list) and v and all(isinstance(x, dict) for x in v))]
    for k, v in doc.items():
        if isinstance(v, dict):
            lines.append(f"[{toml_string(k)}]")
            lines += [f"{toml_string(kk)} = {toml_value(vv)}" for kk, vv in v.items()]
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for item in v:
                lines.append(f"[[{toml_string(k)}]]")
                lines += [f"{toml_string(kk)} = {toml_value(vv)}" for kk, vv in item.items()]
    return "\n".join(lines) + "\n"


@dataclasses.dataclass(frozen=True)
class Deep:
    """An array nested ``depth`` levels deep (tomllib recurses once per level)."""

    depth: int


# ---------------------------------------------------------------------------------------------------------- values
NASTY_TEXT = st.one_of(
    st.sampled_from(["", " ", "..", "../../etc", "a/b", "a\x00b", "a\nb", "\t", "\u202eevil", "x" * 5000, "CON",
                     ".hidden", "name with spaces", "Überflug", "led_default", "quad_x", "pad"]),
    st.text(max_size=30),
)
NASTY_NUMBER = st.one_of(
    st.sampled_from([0, -1, 1, 2**63 - 1, 2**63, 2**64, -(2**63) - 1, 10**400, -(10**400), 10**4200, 1e308, -1e308, 1e-300,
                     5e-324, -0.0, math.nan, math.inf, -math.inf, 0.5, 1e6, 1e9, 3600.0, 3600.0001]),
    st.integers(), st.floats(),
)
LEAF = st.one_of(NASTY_NUMBER, NASTY_TEXT, st.booleans())
NASTY = st.one_of(
    LEAF,
    st.lists(LEAF, max_size=6),
    st.lists(st.lists(LEAF, max_size=3), max_size=3),
    st.dictionaries(st.text(max_size=8), LEAF, max_size=3),
    st.builds(Deep, st.sampled_from([2, 50, 400, 1000, 5000])),
)


def schema_keys(cls: type, prefix: tuple[str, ...] = ()) -> list[tuple[tuple[str, ...], Any]]:
    """(path of keys, type) of every leaf field of a config class: sections, then keys (a list of tables by its
    first element)."""
    out = []
    for f in dataclasses.fields(cls):
        tp = get_type_hints(cls)[f.name]
        if get_origin(tp) in (typing.Union, getattr(__import__("types"), "UnionType")):
            tp = next(a for a in get_args(tp) if a is not type(None))
        if get_origin(tp) is list and dataclasses.is_dataclass(get_args(tp)[0]):
            out += schema_keys(get_args(tp)[0], prefix + (f.name, "0"))
        elif dataclasses.is_dataclass(tp):
            out += schema_keys(tp, prefix + (f.name,))
        else:
            out.append((prefix + (f.name,), tp))
    return out


SCENARIO_KEYS = [k for k, _ in schema_keys(Scenario) if k[0] != "source"]

BASE_SCENARIO = {
    "scenario": {"name": "fuzz", "duration_s": 20.0, "seed": 1},
    "start": {"position_m": [-10.0, 0.0, -10.0]},
    "pads": [{"name": "pad", "file": "led_default", "position_m": [0.0, 0.0], "target": True}],
    "camera": {"enabled": True},
    "guidance": {"mode": "vision-landing", "cruise_height_m": 10.0},
    "kinematic": {"waypoints": [{"t_s": 0.0, "position_m": [0.0, 0.0, -5.0]}]},
}


@st.composite
def scenario_docs(draw) -> dict:
    """The base scenario with 1–3 mutations: a known key set to a nasty value, an unknown key, a section that is not
    a table, a deleted key, or many pads."""
    doc = {k: ([dict(x) for x in v] if isinstance(v, list) else dict(v)) for k, v in BASE_SCENARIO.items()}
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["set", "set", "set", "unknown", "section", "delete", "pads"]))
        if kind == "set":
            path = draw(st.sampled_from(SCENARIO_KEYS))
            table = doc.setdefault(path[0], [{}] if len(path) == 3 else {})
            if len(path) == 3:  # a key of the first table of an array of tables ([[pads]], waypoints sit inline)
                table = table[0] if isinstance(table, list) and table and isinstance(table[0], dict) else {}
                if path[0] == "kinematic":
                    table = doc["kinematic"].setdefault("waypoints", [{}])[0] if isinstance(doc["kinematic"], dict) \
                        and isinstance(doc["kinematic"].get("waypoints"), list) and doc["kinematic"]["waypoints"] \
                        and isinstance(doc["kinematic"]["waypoints"][0], dict) else {}
            if isinstance(table, dict):
                table[path[-1]] = draw(NASTY)
        elif kind == "unknown":
            section = draw(st.sampled_from(sorted(doc)))
            if isinstance(doc[section], dict):
                doc[section][draw(st.sampled_from(["unit", "naem", "seed_", "speed", "x", ""]) | st.text(max_size=6))] = \
                    draw(LEAF)
        elif kind == "section":
            doc[draw(st.sampled_from(["scenario", "start", "camera", "relnav", "pads", "wind", "faults"]))] = draw(LEAF)
        elif kind == "delete":
            section = draw(st.sampled_from(sorted(doc)))
            if isinstance(doc[section], dict) and doc[section]:
                del doc[section][draw(st.sampled_from(sorted(doc[section])))]
        else:
            doc["pads"] = [{"name": draw(NASTY_TEXT), "target": draw(st.booleans()),
                            "file": draw(st.sampled_from(["led_default", "led_decoy", "nowhere.toml", "../x.toml",
                                                          "/dev/zero", "/etc"]))}
                           for _ in range(draw(st.integers(0, 4)))]
    return doc


def assert_refused_well(e: ConfigError, path: Path) -> None:
    """One printable line, naming the file first; once the file parses, the field too."""
    msg = str(e)
    assert msg.isprintable(), msg  # no newline, no control character
    assert msg.startswith(f"{path}: ") or msg.startswith(f"{path.name}"), msg
    assert len(msg) <= 2000


def assert_finite(obj: Any) -> None:
    """Every number of an accepted config is finite."""
    if dataclasses.is_dataclass(obj):
        for f in dataclasses.fields(obj):
            assert_finite(getattr(obj, f.name))
    elif isinstance(obj, (list, tuple)):
        for x in obj:
            assert_finite(x)
    elif isinstance(obj, float):
        assert math.isfinite(obj)
    elif isinstance(obj, int) and not isinstance(obj, bool):
        assert abs(obj) <= 2**63 - 1


def run_cli(argv: list[str]) -> tuple[int, str]:
    """``landsim ARGV`` in-process: (exit status, stderr); argparse's own exits are caught."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(argv)
        except SystemExit as e:
            code = e.code if isinstance(e.code, int) else 2
    return code, err.getvalue()


def assert_cli_refused(code: int, err: str) -> None:
    assert code == 2, err
    assert "Traceback" not in err
    last = err.rstrip("\n").splitlines()[-1]
    # "landsim: error: …" (argparse and ConfigError) or "landsim replay: …" (the replay command's own message)
    assert last.startswith(("landsim: error: ", "landsim replay: ")) and last.isprintable(), err


# ----------------------------------------------------------------------------------------------------------- tests
def test_fuzzed_scenarios_are_loaded_or_refused_in_one_line(tmp_path: Path) -> None:
    cases = []
    path = tmp_path / "fuzz.toml"
    out = tmp_path / "never-written"

    @settings(FUZZ, max_examples=N_SCENARIOS)
    @given(scenario_docs())
    def check(doc: dict) -> None:
        cases.append(doc)
        path.write_text(toml_doc(doc), encoding="utf-8")
        try:
            sc = load_scenario(str(path))
        except ConfigError as e:
            assert_refused_well(e, path)
            # Only a file that does not parse is refused without naming a field.
            assert e.field or "TOML" in e.message or "nests" in e.message, str(e)
            if len(cases) % 4 == 0:  # the command says the same, with status 2, before anything is written
                code, err = run_cli(["run", str(path), "--out", str(out), "--quiet"])
                assert_cli_refused(code, err)
                assert err.strip().splitlines()[-1] == f"landsim: error: {e}"
                assert not out.exists()
        else:
            assert_finite(sc)
            assert sc.start.position_m[2] <= 0.0 and sc.scenario.name.isprintable()

    check()
    assert len(cases) >= N_SCENARIOS


def test_fuzzed_bytes_are_refused_as_scenarios(tmp_path: Path) -> None:
    cases = []
    path = tmp_path / "raw.toml"

    @settings(FUZZ, max_examples=N_RAW)
    @given(st.one_of(st.binary(max_size=200), st.text(max_size=200).map(lambda s: s.encode("utf-8", "surrogatepass")),
                     st.sampled_from([b"a = " + b"[" * 3000 + b"]" * 3000, b"x = {" * 900 + b"}" * 900,
                                      b"[scenario]\nname = 'a\x00b'\n", b"\xff\xfe[scenario]", b"[[scenario]]\n",
                                      b"[scenario]\nseed = " + b"9" * 5000 + b"\n"])))
    def check(data: bytes) -> None:
        cases.append(data)
        path.write_bytes(data)
        with pytest.raises(ConfigError) as info:  # none of these is a scenario: [scenario] name is never valid
            load_scenario(str(path))
        assert_refused_well(info.value, path)

    check()
    assert len(cases) >= N_RAW


PAD_DOC = tomllib.loads(default_pad_path().read_text())
PAD_TOP = ["name", "units", "a_m", "led_diameter_m", "marker"]
PAD_MARKER = ["name", "role", "x", "y", "z", "led_diameter_m", "intensity", "blink"]
PAD_BLINK = ["frequency_hz", "duty", "phase"]


@st.composite
def pad_docs(draw) -> dict:
    """The default pad with 1–3 mutations at any level: nasty values, typos of keys, markers removed, added or
    turned into finders."""
    doc = {k: ([{kk: (dict(vv) if isinstance(vv, dict) else vv) for kk, vv in m.items()} for m in v]
               if k == "marker" else v) for k, v in PAD_DOC.items()}
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["top", "marker", "marker", "blink", "typo", "remove", "finder", "many"]))
        markers = doc.get("marker") if isinstance(doc.get("marker"), list) else []
        m = draw(st.sampled_from(markers)) if markers and all(isinstance(x, dict) for x in markers) else None
        if kind == "top":
            doc[draw(st.sampled_from(PAD_TOP))] = draw(NASTY)
        elif kind == "marker" and m is not None:
            m[draw(st.sampled_from(PAD_MARKER))] = draw(NASTY)
        elif kind == "blink" and m is not None and isinstance(m.get("blink"), dict):
            m["blink"][draw(st.sampled_from(PAD_BLINK))] = draw(NASTY)
        elif kind == "typo":
            where = draw(st.sampled_from(["top", "marker", "blink"]))
            key = draw(st.sampled_from(["unit", "a", "led_diameter", "frequency", "colour", "Name"]))
            if where == "top":
                doc[key] = draw(LEAF)
            elif m is not None and where == "marker":
                m[key] = draw(LEAF)
            elif m is not None and isinstance(m.get("blink"), dict):
                m["blink"][key] = draw(LEAF)
        elif kind == "remove" and markers:
            markers.pop(draw(st.integers(0, len(markers) - 1)))
        elif kind == "finder" and markers:
            for x in markers:
                if isinstance(x, dict) and x.get("role") == "active":
                    x["role"] = "finder"
                    x.pop("blink", None)
        elif kind == "many":
            doc["marker"] = markers + [{"name": f"M{i}", "role": "finder", "x": i, "y": 0} for i in range(100)]
    return doc


def test_fuzzed_pad_files_are_loaded_or_refused_in_one_line(tmp_path: Path) -> None:
    cases = []
    path = tmp_path / "pad.toml"

    @settings(FUZZ, max_examples=N_PADS)
    @given(pad_docs())
    def check(doc: dict) -> None:
        cases.append(doc)
        path.write_text(toml_doc(doc), encoding="utf-8")
        try:
            pad = load_pad(path, camera_rate_hz=10.0)
        except ConfigError as e:
            assert_refused_well(e, path)
        else:
            assert isinstance(pad, PadModel) and pad.active  # an accepted pad can be identified
            assert pad.name.isprintable() and all(n.isprintable() for n in pad.names)
            assert 0.0 < pad.side_m <= 1000.0
            gaps = [math.dist(a, b) for i, a in enumerate(pad.pts_2d) for b in pad.pts_2d[i + 1:]]
            assert max(pad.led_diameter_m) < min(gaps)

    check()
    assert len(cases) >= N_PADS


BAD_ARG = st.one_of(
    st.sampled_from(["", "-1", "x", "1.5", "nan", "inf", "1e999", "9" * 5000, str(2**63), str(2**64), "0x10",
                     "a\x00b", "\n", "--", "-", "\u202e", "١٢"]),
    st.text(max_size=12),
)


#: Values each option refuses (never a valid one: a valid command line would start the work).
BAD_CAMPAIGN = {"--trials": ["0", "-3", "x", "100001", ""], "--seed0": ["-3", "x", str(2**63), "1.0", ""],
                "--workers": ["0", "-3", "x", "1000", "100001", ""], "--json": [], "--trails": ["3"]}
BAD_REPRODUCE = {"--frames": ["0", "-1", "x", "100001", str(2**64)], "--seed": ["-1", "x", str(2**63), ""]}


@contextlib.contextmanager
def no_work_starts():
    """A tripwire: any of the commands' work entry points raises, so a fuzz case that is not refused before its
    work fails at once instead of flying trials (the functions are restored afterwards)."""
    import landsim.sim.campaign as campaign
    import landsim.sim.loop as loop
    import landsim.studies.bench as bench
    import landsim.studies.aruco_paper as aruco_paper
    import landsim.studies.led_paper as led_paper

    def tripped(*_a, **_k):
        raise AssertionError("a fuzzed command line started its work instead of being refused")

    saved = [(campaign, "run_campaign"), (loop.Trial, "run"), (bench, "run_all"), (led_paper, "run_led_paper"),
             (aruco_paper, "run_aruco_paper")]
    old = [getattr(o, n) for o, n in saved]
    for o, n in saved:
        setattr(o, n, tripped)
    try:
        yield
    finally:
        for (o, n), f in zip(saved, old):
            setattr(o, n, f)


@st.composite
def bad_command_lines(draw, tmp: Path) -> list[str]:
    """A command line with at least one bad argument that `landsim` must refuse before doing any work."""
    a_file = str(tmp / "a-file")
    full_dir = str(tmp / "full")
    bad_out = draw(st.sampled_from([a_file, full_dir, a_file + "/sub", "", "a\x00b", "\n", "\u202e"]))
    bad_json = draw(st.sampled_from([full_dir, a_file + "/x.json", str(tmp), ""]))
    cmd = draw(st.sampled_from(["run", "run", "bench", "campaign", "reproduce", "tune", "replay", "scenarios",
                                "top"]))
    if cmd == "run":
        argv = ["run", draw(st.sampled_from(["hover", "gps-landing"]))]
        bad = draw(st.sampled_from(["scenario", "seed", "out", "unknown"]))
        if bad == "scenario":
            argv[1] = draw(st.sampled_from(["nowhere", "nowhere.toml", a_file, str(tmp), "/dev/null"]) | BAD_ARG)
            argv += ["--out", str(tmp / "never")]
        elif bad == "seed":
            argv += ["--seed", draw(st.sampled_from(["-1", str(2**63), "x", "1e3", ""]))]
        elif bad == "out":
            argv += ["--out", bad_out]
        else:
            argv += [draw(st.sampled_from(["--sed", "--overwrite=yes", "--no_rrd", "-x", "--quiet=1"]))]
        if draw(st.booleans()):
            argv.append("--quiet")
    elif cmd == "bench":
        argv = ["bench", draw(st.sampled_from(["--json", "--jsn", "--quick=1"]))]
        argv += [bad_json] if argv[1] == "--json" else []
    elif cmd == "campaign":
        argv = ["campaign", "hover"]
        opt = draw(st.sampled_from(sorted(BAD_CAMPAIGN)))
        argv += [opt, bad_json if opt == "--json" else draw(st.sampled_from(BAD_CAMPAIGN[opt]))]
    elif cmd == "reproduce":
        argv = ["reproduce", draw(st.sampled_from(["led-paper", "aruco-paper", ""]))]
        opt = draw(st.sampled_from(["--out", "--frames", "--seed"]))
        if argv[1]:  # a valid study: the bad option must be refused before it starts
            argv += [opt, bad_out if opt == "--out" else draw(st.sampled_from(BAD_REPRODUCE[opt]))]
    elif cmd == "tune":
        argv = ["tune", draw(st.sampled_from(["octo", "", "quad_x"]))]
        if argv[1] == "quad_x":
            argv += ["--rate", draw(st.sampled_from(["0", "-1", "nan", "inf", "1e9", "x", "49.9", "2000.1"]))]
    elif cmd == "replay":
        argv = ["replay", draw(st.sampled_from([a_file, str(tmp), str(tmp / "missing.rrd")]) | BAD_ARG)]
    elif cmd == "scenarios":
        argv = ["scenarios", draw(BAD_ARG.filter(lambda s: s != "--"))]
    else:
        argv = draw(st.sampled_from([[], ["fly"], ["--version"], ["-q"], ["run"], ["campaign", "--trials"]]))
    return argv


def test_fuzzed_command_lines_exit_2_with_a_message(tmp_path: Path) -> None:
    cases = []
    (tmp_path / "a-file").write_text("not an rrd, not a directory\n")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "notes.txt").write_text("someone's file\n")  # not landsim's: even --overwrite refuses
    cwd = os.getcwd()
    os.chdir(tmp_path)  # a default runs/ directory would land here, never in the repository
    try:
        @settings(FUZZ, max_examples=N_CLI)
        @given(bad_command_lines(tmp_path))
        def check(argv: list[str]) -> None:
            cases.append(argv)
            code, err = run_cli(argv)
            assert_cli_refused(code, err)

        with no_work_starts():
            check()
    finally:
        os.chdir(cwd)
    assert not (tmp_path / "never").exists() and not (tmp_path / "runs").exists()
    assert (tmp_path / "full" / "notes.txt").exists()
    assert len(cases) >= N_CLI


def test_the_fuzz_suite_holds_over_1000_cases() -> None:
    assert N_SCENARIOS + N_RAW + N_PADS + N_CLI >= 1000


@pytest.mark.parametrize("case", ["deep", "nul-name"])
def test_the_installed_command_refuses_without_a_traceback(tmp_path: Path, case: str) -> None:
    # A handful through the real `landsim` executable: the status and stderr a shell sees.
    f = tmp_path / "s.toml"
    argv = ["run", str(f), "--quiet"]
    base = '[scenario]\nname = "s"\n[guidance]\nmode = "hold"\n'
    if case == "deep":
        f.write_text(base + "[start]\nposition_m = " + "[" * 2000 + "]" * 2000 + "\n")
    else:
        f.write_text(base.replace('name = "s"', 'name = "s\\u0000x"'))  # and no --out: the default dir uses the name
    exe = Path(sys.executable).with_name("landsim")
    p = subprocess.run([str(exe), *argv], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert p.returncode == 2, p.stderr
    assert "Traceback" not in p.stderr and p.stderr.strip().splitlines()[-1].startswith("landsim: error: ")
    assert not (tmp_path / "runs").exists()
