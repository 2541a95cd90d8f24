"""The ArUco paper's study: its statistics over trial summaries, the wind variants it flies, and the report."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from landsim.scenarios.loader import load_scenario
from landsim.studies.aruco_paper import PAPER, _stats, _wind_variant, report_md


def summary(seed, outcome, err, t_det, losses):
    tr = [{"t": 0.0, "from": "approach", "to": "approach", "reason": "start"}]
    for k in range(losses):
        tr += [{"t": 10.0 + k, "from": "descend", "to": "search", "reason": "no marker in view: loitering"},
               {"t": 10.5 + k, "from": "search", "to": "descend", "reason": "marker 3 inside the virtual border"}]
    tr.append({"t": 9.0, "from": "align", "to": "search", "reason": "marker 7 not in this frame: holding"})
    return SimpleNamespace(summary={"seed": seed, "outcome": outcome, "touchdown_error_m": err,
                                    "landing_time_from_detection_s": t_det, "transitions": tr,
                                    "abort_reason": "no marker for 30 s; landing on GPS" if outcome == "aborted" else None})


def test_stats_count_landings_on_the_marker_and_marker_losses():
    recs = [summary(1000, "landed", 0.05, 90.0, 2), summary(1001, "landed", 0.09, 110.0, 0),
            summary(1002, "aborted", 1.4, None, 5)]
    s = _stats(recs, "algorithm_1")
    assert s["on_marker_fraction"] == pytest.approx(2 / 3)
    assert s["error_mean_m"] == pytest.approx(0.07) and s["error_max_m"] == pytest.approx(0.09)  # landed only
    assert s["landing_time_mean_s"] == pytest.approx(100.0)
    # a loss is a SEARCH for "no marker in view", not a hold for a marker missing from one frame
    assert s["marker_losses_mean"] == pytest.approx(7 / 3) and s["marker_losses_max"] == 5
    assert s["abort_reasons"] == ["no marker for 30 s; landing on GPS"]


def test_wind_variant_is_algorithm_1_in_that_wind(tmp_path):
    p = _wind_variant(tmp_path, 12.0)
    sc = load_scenario(str(p))
    assert sc.guidance.mode == "aruco-static"
    assert math.hypot(*sc.wind.velocity_ned_mps[:2]) == pytest.approx(12.0, abs=1e-3)
    assert sc.wind.severity == 3


def test_report_puts_landsim_beside_the_paper():
    s = _stats([summary(1000, "landed", 0.05, 90.0, 1)], "algorithm_1")
    r = {k: {**s, "scenario": k, "paper": PAPER[k]} for k in ("gps_only", "algorithm_1", "algorithm_2")}
    r["detection_range"] = {"camera": "1024×768", "frames_per_height": 12, "range_m": {"3": 30.0, "7": 12.0},
                            "paper_m": PAPER["detection_range_m"]}
    r["wind_sweep_algorithm_1"] = [{"wind_mps": 12.0, **{k: s[k] for k in (
        "on_marker_fraction", "error_mean_m", "landing_time_mean_s", "outcomes", "abort_reasons",
        "marker_losses_mean", "marker_losses_max")}}]
    r["command"] = "landsim reproduce aruco-paper"
    md = report_md(r)
    assert "| Algorithm 1 (static) (1 seeds) | 0.05 / 0.05 | 0.11 / 0.18 |" in md
    assert "| 12 | 1.00 | 0.05 | 90.0 | 1.0 / 1 |" in md
    assert np.isfinite(s["marker_losses_mean"])


def test_a_protocol_abort_is_not_on_the_marker_even_when_its_gps_landing_touches_the_pad():
    ok, gave_up = summary(1000, "landed", 0.03, 90.0, 1), summary(1001, "landed", 0.15, 130.0, 1)
    gave_up.summary["transitions"] += [{"t": 129.8, "from": "search", "to": "abort",
                                        "reason": "no marker for 30 s; landing on GPS"}]
    s = _stats([ok, gave_up], "algorithm_1")
    assert s["outcomes"] == {"landed": 2}  # the scorer: both touched down on the pad square
    assert s["on_marker_fraction"] == 0.5 and s["protocol_aborts"] == 1
    assert s["trials_aborted_by_the_protocol"] == [1001]
