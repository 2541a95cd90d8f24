"""`landsim sweep`: a grid over scenario keys, the same seeds at every grid point, with per-point statistics.

Each ``--set KEY=V1,V2,…`` is one axis: a dotted scenario key (``guidance.v3_pct``, ``camera.latency_s``,
``control.w_rate``) and its values written as in the TOML file. Every grid point is the scenario with those values
set in its document before validation (`landsim.scenarios.loader.load_scenario`), so a point gets exactly the checks
and messages of a scenario file, and every point is validated before any trial starts. Every point flies the same
seeds (common random numbers): the trials of two points differ only by the swept settings, so the differences
between points carry less noise than the points themselves.

The trials run as one campaign (`landsim.sim.campaign.run_jobs`): on the same cluster, streamed to the same
trials.jsonl, resumable the same way.
"""
from __future__ import annotations

import itertools
import math
import re
import tomllib
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from landsim.core.errors import ConfigError
from landsim.sim.campaign import (CSV_FILE, Job, jobs_for, record, stats, strict, trial_rows, write_csv,
                                  write_json)

#: The per-point metrics: (field of `PointStats`, label with unit, file stem of its plot).
METRICS = (
    ("success_rate", "landed on target (fraction)", "success_rate"),
    ("error_mean_m", "touchdown error mean (m)", "error_mean"),
    ("error_p95_m", "touchdown error p95 (m)", "error_p95"),
    ("landing_time_mean_s", "landing time mean (s)", "landing_time"),
    ("nees_fraction_in_band", "position NEES in its 95 % band (fraction)", "nees_in_band"),
)

SWEEP_JSON, SWEEP_CSV = "sweep.json", "sweep.csv"

_KEY = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z0-9_]+)*$")


@dataclass(frozen=True)
class Axis:
    """One swept key and its values (as TOML values: numbers, booleans, strings, arrays)."""

    key: str
    values: tuple[Any, ...]

    @property
    def numeric(self) -> bool:
        """Every value is a number (plotted on a numeric axis; otherwise one tick per value)."""
        return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in self.values)


@dataclass(frozen=True)
class PointStats:
    """The statistics of one grid point over its trials (SI units; None where no trial landed or no NEES)."""

    point: dict[str, Any]
    trials: int
    success_rate: float
    error_mean_m: float | None
    error_p95_m: float | None
    landing_time_mean_s: float | None
    nees_fraction_in_band: float | None
    outcomes: dict[str, int]


def _split_top(text: str) -> list[str]:
    """Split at the commas outside brackets and quotes (so an array value such as [1, 2] stays whole)."""
    out, depth, quote, cur = [], 0, "", ""
    for ch in text:
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append(cur)
            cur = ""
            continue
        cur += ch
    out.append(cur)
    return [s.strip() for s in out]


def _value(text: str) -> Any:
    """A TOML value (40, 0.05, true, [1, 2], "raster"); a bare word is a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_set(text: str) -> Axis:
    """``KEY=V1,V2,…`` → an `Axis`; `ConfigError` naming --set when it is malformed."""
    key, eq, vals = text.partition("=")
    key = key.strip()
    if not eq or not _KEY.match(key):
        raise ConfigError(f"'{text}' is not KEY=V1,V2,…: give a dotted scenario key and its values, such as "
                          "guidance.v3_pct=40,60.", field="--set")
    values = _split_top(vals)
    if not vals.strip() or any(not v for v in values):
        raise ConfigError(f"'{text}' has an empty value: list the values separated by commas, such as {key}=1,2.",
                          field="--set")
    return Axis(key, tuple(_value(v) for v in values))


def grid(axes: Sequence[Axis]) -> list[dict[str, Any]]:
    """Every combination of the axes' values (the first axis varies slowest)."""
    keys = [a.key for a in axes]
    if len(set(keys)) != len(keys):
        dup = next(k for k in keys if keys.count(k) > 1)
        raise ConfigError(f"'{dup}' is swept twice: give each key one --set with all its values.", field="--set")
    return [dict(zip(keys, combo)) for combo in itertools.product(*(a.values for a in axes))]


def label(point: dict[str, Any]) -> str:
    """``key=value key=value``: the grid point's name in rows and tables."""
    return " ".join(f"{k}={_fmt(v)}" for k, v in point.items())


def _fmt(v: Any) -> str:
    return "true" if v is True else "false" if v is False else str(v)


def sweep_jobs(scenario: str, points: Sequence[dict[str, Any]], trials: int, seed0: int) -> list[Job]:
    """The jobs of every grid point, seeds seed0 … seed0 + trials − 1 at each (every point validated here)."""
    jobs: list[Job] = []
    for p in points:
        jobs += jobs_for([scenario], trials, seed0, overrides=p, key=label(p))
    return jobs


def sweep_stats(points: Sequence[dict[str, Any]], rows: Sequence[dict]) -> list[PointStats]:
    """Per-point statistics from the rows (grouped by the point's label)."""
    by: dict[str, list] = {label(p): [] for p in points}
    for r in rows:
        by[r["key"]].append(record(r))
    out = []
    for p in points:
        st = stats(label(p), by[label(p)])
        out.append(PointStats(p, st.trials, st.success_rate, st.error_mean_m, st.error_p95_m, st.landing_time_mean_s,
                              st.nees_fraction_in_band, st.outcomes))
    return out


def print_table(scenario: str, axes: Sequence[Axis], st: Sequence[PointStats], trials: int, seed0: int) -> None:
    """The per-point table on the terminal."""
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"sweep of {scenario}: {trials} trials per point, seeds {seed0}…{seed0 + trials - 1} at every point")
    for a in axes:
        t.add_column(a.key, justify="right")
    for col in ("landed on target", "error mean (m)", "error p95 (m)", "landing time (s)", "NEES in band", "other outcomes"):
        t.add_column(col, justify="right")
    f = lambda v, nd=3: "—" if v is None else f"{v:.{nd}f}"  # noqa: E731
    for s in st:
        other = ", ".join(f"{k} {v}" for k, v in sorted(s.outcomes.items()) if k != "landed")
        t.add_row(*(_fmt(s.point[a.key]) for a in axes), f"{s.success_rate:.0%}", f(s.error_mean_m), f(s.error_p95_m),
                  f(s.landing_time_mean_s, 1), "—" if s.nees_fraction_in_band is None else f"{s.nees_fraction_in_band:.0%}",
                  other or "—")
    Console(width=max(120, Console().width)).print(t)


def to_json(scenario: str, axes: Sequence[Axis], st: Sequence[PointStats], trials: int, seed0: int) -> dict:
    """The sweep's JSON document (strict: None where there is no number)."""
    return strict({"scenario": scenario, "trials": trials, "seeds": [seed0, seed0 + trials - 1],
                   "axes": [{"key": a.key, "values": list(a.values)} for a in axes],
                   "points": [asdict(s) for s in st]})


def write_outputs(out: Path, axes: Sequence[Axis], st: Sequence[PointStats], rows: Sequence[dict],
                  json_path: Path | None = None, scenario: str = "", trials: int = 0, seed0: int = 0) -> list[Path]:
    """sweep.json, sweep.csv (one line per point), trials.csv (one per trial, with the point's values) and the
    PNGs in ``out``; the JSON also to ``json_path``. Returns the paths written."""
    import csv

    doc = to_json(scenario, axes, st, trials, seed0)
    write_json(out / SWEEP_JSON, doc)
    with open(out / SWEEP_CSV, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow([a.key for a in axes] + [m for m, _, _ in METRICS] + ["trials"])
        for s in st:
            vals = [getattr(s, m) for m, _, _ in METRICS]
            w.writerow([_fmt(s.point[a.key]) for a in axes] + ["" if v is None else v for v in vals] + [s.trials])
    per_trial = []
    for r in rows:
        (t,) = trial_rows({"": [record(r)]})
        per_trial.append({**{k: _fmt(v) for k, v in r["point"].items()}, **t})
    write_csv(out / CSV_FILE, per_trial, extra=[a.key for a in axes])
    written = [out / SWEEP_JSON, out / SWEEP_CSV, out / CSV_FILE]
    if json_path is not None:
        write_json(json_path, doc)
        written.append(json_path)
    return written + write_plots(out, axes, st)


# -- plots --------------------------------------------------------------------------------------------------------------
def _num(v: float | None) -> float:
    return math.nan if v is None else float(v)


def write_plots(out: Path, axes: Sequence[Axis], st: Sequence[PointStats]) -> list[Path]:
    """Each metric against the first parameter (one line per value of the others) as ``sweep_<metric>.png``; with
    exactly two parameters also a heat map per metric, ``heatmap_<metric>.png``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    first, rest = axes[0], list(axes[1:])
    xs = np.array(first.values, float) if first.numeric else np.arange(len(first.values), dtype=float)
    others = list(itertools.product(*(a.values for a in rest)))
    paths = []
    for metric, ylabel, stem in METRICS:
        if all(getattr(s, metric) is None for s in st):
            continue  # nothing to plot (no trial landed, or no vision-mode NEES)
        fig = Figure(figsize=(6.4, 4.2))
        ax = fig.add_subplot()
        for combo in others:
            want = dict(zip((a.key for a in rest), combo))
            ys = [_num(getattr(s, metric)) for s in st if all(s.point[k] == v for k, v in want.items())]
            ax.plot(xs, ys, "o-", label=label(want) if want else None)
        ax.set_xlabel(first.key)
        if not first.numeric:
            ax.set_xticks(xs, [_fmt(v) for v in first.values])
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        if rest:
            ax.legend(fontsize=8)
        fig.tight_layout()
        paths.append(_save(fig, out / f"sweep_{stem}.png", FigureCanvasAgg))
        if len(axes) == 2:
            a, b = axes
            z = np.array([[_num(getattr(s, metric)) for s in st if s.point[a.key] == va] for va in a.values])
            fig = Figure(figsize=(6.4, 4.8))
            ax = fig.add_subplot()
            im = ax.imshow(z, origin="lower", aspect="auto", cmap="viridis")
            ax.set_xticks(range(len(b.values)), [_fmt(v) for v in b.values])
            ax.set_yticks(range(len(a.values)), [_fmt(v) for v in a.values])
            ax.set_xlabel(b.key)
            ax.set_ylabel(a.key)
            for i in range(z.shape[0]):
                for j in range(z.shape[1]):
                    ax.text(j, i, "—" if math.isnan(z[i, j]) else f"{z[i, j]:.3g}", ha="center", va="center",
                            color="w", fontsize=8)
            fig.colorbar(im, ax=ax, label=ylabel)
            ax.set_title(ylabel)
            fig.tight_layout()
            paths.append(_save(fig, out / f"heatmap_{stem}.png", FigureCanvasAgg))
    return paths


def _save(fig: Any, path: Path, canvas: Any) -> Path:
    canvas(fig)
    fig.savefig(path, dpi=110)
    return path
