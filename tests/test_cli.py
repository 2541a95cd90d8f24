"""The `landsim` command: outputs, exit statuses and messages (in-process, through `landsim.cli.main`)."""
import json

import pytest

from landsim.cli import main


def test_run_writes_summary_recording_and_plots(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "gps-landing", "--seed", "3", "--out", str(out), "--plots", "--quiet"]) == 0
    s = json.loads((out / "summary.json").read_text())
    for key in ("scenario", "seed", "outcome", "touchdown_error_m", "touchdown_speed_mps", "landing_time_s", "sim_time_s",
                "wall_time_s", "realtime_factor"):
        assert key in s
    assert s["scenario"] == "gps-landing" and s["seed"] == 3 and s["outcome"] == "landed"
    assert (out / "trial.rrd").stat().st_size > 10_000
    assert {p.name for p in out.glob("*.png")} >= {"trajectory_top.png", "trajectory_side.png", "error.png", "touchdown.png"}


def test_run_no_rrd(tmp_path):
    out = tmp_path / "r"
    assert main(["run", "hover", "--out", str(out), "--no-rrd", "--quiet"]) == 0
    assert (out / "summary.json").exists() and not (out / "trial.rrd").exists()


def test_scenarios_lists_one_line_each(capsys):
    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert any(line.startswith("gps-landing ") for line in lines)
    assert any(line.startswith("hover ") for line in lines)


def test_tune_prints_every_loop(capsys):
    assert main(["tune", "hexa_x"]) == 0
    out = capsys.readouterr().out
    for loop in ("rate", "attitude", "velocity", "position"):
        assert loop in out


def _status(argv):
    """Exit status of `landsim ARGV`, whether main returns it or argparse exits with it."""
    try:
        return main(argv)
    except SystemExit as e:
        return e.code


@pytest.mark.parametrize(
    "argv,words",
    [
        (["run", "no-such-scenario"], "neither a scenario file nor a built-in"),
        (["run", "missing.toml"], "no such scenario file"),
        (["tune", "octo_x"], "unknown airframe"),
        (["run", "hover", "--seed", "-3"], "must be 0 or more"),
        (["fly"], "invalid choice"),
    ],
)
def test_bad_input_exits_2_with_a_message_and_no_traceback(argv, words, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert _status(argv) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err


def test_bad_scenario_file_names_file_and_field(tmp_path, capsys):
    p = tmp_path / "bad.toml"
    p.write_text('[scenario]\nname = "b"\n[wind]\nseverity = 12\n')
    assert main(["run", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert str(p) in err and "wind.severity" in err and "out of range" in err
    assert not (tmp_path / "o").exists()  # nothing written for bad input


def test_campaign_streams_rows_writes_strict_json_and_refuses_to_mix_runs(tmp_path, capsys, dask_scheduler):
    from conftest import HOVER

    sc = tmp_path / "hover.toml"
    sc.write_text(HOVER.format(duration=1.0), encoding="utf-8")
    out, js = tmp_path / "c", tmp_path / "c.json"
    argv = ["campaign", str(sc), "--trials", "2", "--seed0", "5", "--scheduler", dask_scheduler, "--out", str(out)]
    assert main(argv + ["--json", str(js)]) == 0
    strict = lambda p: json.loads(p.read_text(), parse_constant=lambda c: pytest.fail(f"non-strict JSON {c}"))  # noqa: E731
    doc = strict(js)
    assert doc == strict(out / "stats.json")
    (st,) = doc["stats"]
    assert st["trials"] == 2 and st["landed_on_target"] == 0 and st["error_mean_m"] is None  # nothing lands: null
    assert [t["seed"] for t in doc["trials"]] == [5, 6]
    assert len((out / "trials.jsonl").read_text().splitlines()) == 2
    assert (out / "trials.csv").read_text().splitlines()[0].startswith("scenario,seed,outcome")
    assert not list(out.glob("nees_*.png"))  # no vision mode, no NEES to draw (tests/test_campaign.py draws one)
    capsys.readouterr()
    assert main(argv) == 2 and "--resume" in capsys.readouterr().err  # two runs' rows never mix
    assert main(argv + ["--resume"]) == 0 and "trials in" not in capsys.readouterr().err  # nothing left to run
    assert main(argv + ["--workers", "2"]) == 2 and "--workers" in capsys.readouterr().err
    assert _status(argv + ["--resume", "--overwrite"]) == 2  # argparse: one or the other


# ------------------------------------------------------------------------ outputs never mix, and are checked first
def _strict(text: str):
    def refuse(name):
        raise AssertionError(f"non-strict JSON constant {name}")
    return json.loads(text, parse_constant=refuse)


def test_two_good_runs_never_share_a_directory(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "hover", "--out", str(out), "--plots", "--quiet"]) == 0
    first = (out / "summary.json").read_text()
    assert _strict(first)["outcome"] == "timeout" and list(out.glob("*.png"))
    # The same command again is refused before it flies, and the first run is untouched.
    capsys.readouterr()
    assert main(["run", "hover", "--seed", "5", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "already holds files" in err and "--overwrite" in err and len(err.strip().splitlines()) == 1
    assert (out / "summary.json").read_text() == first
    # With --overwrite the earlier run goes first: no stale plot or recording is left beside the new summary.
    assert main(["run", "hover", "--seed", "5", "--out", str(out), "--no-rrd", "--quiet", "--overwrite"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["summary.json", "trial.tlog"]  # the .tlog of every run
    assert _strict((out / "summary.json").read_text())["seed"] == 5


def test_a_run_that_fails_late_leaves_only_its_own_files(tmp_path, monkeypatch, capsys):
    import landsim.sim.loop as loop

    out = tmp_path / "run"
    assert main(["run", "hover", "--out", str(out), "--quiet"]) == 0
    assert {"summary.json", "trial.rrd"} <= {p.name for p in out.iterdir()}

    def internal_fault(self, progress=None):  # an internal fault once the trial has started
        raise RuntimeError("injected internal fault")

    monkeypatch.setattr(loop.Trial, "run", internal_fault)
    assert main(["run", "hover", "--out", str(out), "--quiet", "--overwrite"]) == 1
    names = {p.name for p in out.iterdir()}
    assert "summary.json" not in names  # the earlier run's summary is not left beside this run's recording
    assert "injected internal fault" in (out / "error.log").read_text()
    monkeypatch.undo()
    if not (__import__("os").environ.get("DISPLAY") or __import__("os").environ.get("WAYLAND_DISPLAY")):
        # An exit 2 found after the start (no display for --viewer): nothing of an earlier run is mixed in either.
        assert main(["run", "hover", "--out", str(out), "--quiet", "--overwrite", "--viewer"]) == 2
        assert "error.log" not in {p.name for p in out.iterdir()}
        assert "summary.json" not in {p.name for p in out.iterdir()}


def test_summary_json_is_strict(tmp_path):
    out = tmp_path / "r"
    assert main(["run", "hover", "--out", str(out), "--no-rrd", "--quiet"]) == 0
    s = _strict((out / "summary.json").read_text())
    assert s["touchdown_error_m"] is None and s["outcome"] == "timeout"


def test_outputs_are_checked_before_any_work(tmp_path, monkeypatch, capsys):
    import landsim.sim.campaign as campaign
    import landsim.studies.bench as bench
    import landsim.studies.led_paper as led_paper

    def work(*_a, **_k):
        raise AssertionError("the work started before its outputs were checked")

    for mod, name in ((bench, "run_all"), (campaign, "run_campaign"), (led_paper, "run_led_paper")):
        monkeypatch.setattr(mod, name, work)
    a_file = tmp_path / "a-file"
    a_file.write_text("x")
    for argv, words in [
        (["bench", "--json", str(a_file / "bench.json")], "--json"),  # `bench` ran 28 s, then failed
        (["bench", "--json", str(tmp_path)], "is a directory"),
        (["campaign", "hover", "--json", str(a_file / "c.json")], "--json"),
        (["reproduce", "led-paper", "--out", str(a_file)], "is a file, not a directory"),  # was a traceback
        (["campaign", "hover", "--workers", "1000"], "at most 64"),  # forked 1,000 processes for 2 trials
        (["campaign", "hover", "--seed0", str(2**63 - 1), "--trials", "2"], "above 2⁶³−1"),
        (["run", "hover", "--seed", str(2**63)], "at most 2⁶³−1"),
    ]:
        capsys.readouterr()
        code = _exit_code(argv)
        assert code == 2, (argv, code)
        err = capsys.readouterr().err
        assert words in err and "Traceback" not in err, (argv, err)


def _exit_code(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as e:  # argparse's own refusals
        return int(e.code)
