"""`landsim sweep`: parsing --set, the grid, the schema's errors for swept keys, common random numbers across grid
points, and the outputs (table, JSON, CSV, line plots and heat maps) of a small real sweep on a TCP dask cluster."""
from __future__ import annotations

import csv
import json

import pytest

from landsim.cli import main
from landsim.core.errors import ConfigError
from landsim.sim.scoring import TIMING_FIELDS
from landsim.sim.sweep import Axis, grid, label, parse_set, sweep_jobs

#: A GPS landing from 4 m up and 4 m out in still air: about 10 s simulated, the cheapest landing.
GPS_SHORT = """
[scenario]
name = "gps-short"
duration_s = 40.0
seed = 1
[start]
position_m = [-4.0, 0.0, -4.0]
[[pads]]
name = "pad"
file = "led_default"
position_m = [0.0, 0.0]
target = true
[guidance]
mode = "gps-landing"
cruise_height_m = 4.0
cruise_speed_mps = 2.0
settle_s = 0.5
"""


@pytest.fixture(scope="module")
def gps_short(tmp_path_factory):
    p = tmp_path_factory.mktemp("sweep") / "gps-short.toml"
    p.write_text(GPS_SHORT, encoding="utf-8")
    return str(p)


def test_parse_set_reads_toml_values():
    assert parse_set("guidance.v3_pct=40,60") == Axis("guidance.v3_pct", (40, 60))
    assert parse_set("camera.latency_s = 0.02, 0.1") == Axis("camera.latency_s", (0.02, 0.1))
    assert parse_set("camera.mode=geometric,raster").values == ("geometric", "raster")  # bare words are strings
    assert parse_set("start.position_m=[-4, 0, -4],[0, 0, -6]").values == ([-4, 0, -4], [0, 0, -6])
    assert parse_set("camera.enabled=true,false").values == (True, False)
    assert parse_set("a.b=1").numeric and not parse_set("a.b=x,y").numeric and not parse_set("a.b=true").numeric
    for bad in ("guidance.v3_pct", "=1,2", "guidance.v3_pct=", "guidance.v3_pct=1,,2", "guidance v3=1"):
        with pytest.raises(ConfigError, match="--set"):
            parse_set(bad)


def test_grid_is_every_combination_first_axis_slowest():
    pts = grid([Axis("a.x", (1, 2)), Axis("b.y", ("u", "v", "w"))])
    assert pts == [{"a.x": 1, "b.y": "u"}, {"a.x": 1, "b.y": "v"}, {"a.x": 1, "b.y": "w"},
                   {"a.x": 2, "b.y": "u"}, {"a.x": 2, "b.y": "v"}, {"a.x": 2, "b.y": "w"}]
    assert label(pts[0]) == "a.x=1 b.y=u"
    with pytest.raises(ConfigError, match="swept twice"):
        grid([Axis("a.x", (1,)), Axis("a.x", (2,))])


def test_every_point_is_validated_by_the_schema_before_anything_runs(gps_short):
    jobs = sweep_jobs(gps_short, [{"guidance.descent_rate_mps": 0.5}, {"guidance.descent_rate_mps": 1.5}], 3, 7)
    assert [(j.key, j.seed) for j in jobs][:4] == [("guidance.descent_rate_mps=0.5", 7), ("guidance.descent_rate_mps=0.5", 8),
                                                  ("guidance.descent_rate_mps=0.5", 9), ("guidance.descent_rate_mps=1.5", 7)]
    assert [j.scenario.guidance.descent_rate_mps for j in jobs] == [0.5] * 3 + [1.5] * 3
    with pytest.raises(ConfigError, match=r"with --set: field 'guidance.descent_rate_mps': is out of range: 9.0 m/s"):
        sweep_jobs(gps_short, [{"guidance.descent_rate_mps": 9.0}], 1, 0)


@pytest.mark.parametrize("setting,words", [
    ("guidance.v3pct=1,2", "unknown key. Did you mean 'v3_pct'?"),
    ("guidance.v3_pct=1,500", "is out of range: 500.0 %"),
    ("camera.mode=geometric,laser", "must be one of 'geometric', 'raster'"),
    ("nosuch.key=1", "field 'nosuch': unknown key"),
    ("scenario.name.x=1", "is a value, not a table"),
])
def test_a_bad_swept_key_or_value_exits_2_with_the_scenario_files_message(setting, words, capsys, tmp_path):
    assert main(["sweep", "led-landing", "--set", setting, "--trials", "1", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert words in err and "--set" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()  # nothing started, nothing written


def test_sweep_uses_the_same_seeds_at_every_point_and_writes_table_json_csv_and_plots(gps_short, dask_scheduler,
                                                                                      tmp_path, capsys):
    out, js = tmp_path / "sw", tmp_path / "sweep.json"
    # Two axes: the descent rate, and the description, which changes nothing the trial does.
    assert main(["sweep", gps_short, "--set", "guidance.descent_rate_mps=0.5,1.5", "--set", "scenario.description=a,b",
                 "--trials", "2", "--seed0", "11", "--scheduler", dask_scheduler, "--out", str(out),
                 "--json", str(js)]) == 0
    printed = capsys.readouterr().out
    assert "sweep of" in printed and "seeds 11…12 at every point" in printed
    doc = json.loads(js.read_text(), parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))
    assert doc == json.loads((out / "sweep.json").read_text())
    pts = doc["points"]
    assert [p["point"] for p in pts] == grid([Axis("guidance.descent_rate_mps", (0.5, 1.5)),
                                             Axis("scenario.description", ("a", "b"))])
    assert all(p["trials"] == 2 and p["success_rate"] == 1.0 for p in pts)  # still air, 4 m out: every trial lands
    rows = [json.loads(x) for x in (out / "trials.jsonl").read_text().splitlines()]
    by = {}
    for r in rows:
        by.setdefault(r["key"], {})[r["seed"]] = {k: v for k, v in r["summary"].items() if k not in TIMING_FIELDS}
    assert all(sorted(v) == [11, 12] for v in by.values())  # the same seeds at every point
    slow, fast = "guidance.descent_rate_mps=0.5", "guidance.descent_rate_mps=1.5"
    for seed in (11, 12):
        # Common random numbers: a setting that changes nothing gives the very same trial...
        assert by[f"{slow} scenario.description=a"][seed] == by[f"{slow} scenario.description=b"][seed]
        # ...and the slower descent lands later, by most of the 4/0.5 − 4/1.5 = 5.3 s its setpoints differ (less
        # what the speed-up, the last decimetres above the feet and the land detector take; 4.2 s measured).
        a, b = by[f"{slow} scenario.description=a"][seed], by[f"{fast} scenario.description=a"][seed]
        assert a["landing_time_s"] - b["landing_time_s"] > 0.5 * (4.0 / 0.5 - 4.0 / 1.5)
    # Per-point statistics are those of its trials.
    p0 = pts[0]
    lt = [by[label(p0["point"])][s]["landing_time_s"] for s in (11, 12)]
    assert p0["landing_time_mean_s"] == pytest.approx(sum(lt) / 2)
    with open(out / "sweep.csv", newline="") as f:
        table = list(csv.DictReader(f))
    assert len(table) == 4 and float(table[0]["landing_time_mean_s"]) == pytest.approx(p0["landing_time_mean_s"])
    with open(out / "trials.csv", newline="") as f:
        trials = list(csv.DictReader(f))
    assert len(trials) == 8 and {t["guidance.descent_rate_mps"] for t in trials} == {"0.5", "1.5"}
    for stem in ("success_rate", "error_mean", "error_p95", "landing_time"):
        for kind in ("sweep", "heatmap"):
            png = (out / f"{kind}_{stem}.png").read_bytes()
            assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    assert not (out / "sweep_nees_in_band.png").exists()  # a GPS landing has no vision-mode NEES to plot
