"""`landsim campaign`: many seeded trials of several scenarios on a dask.distributed cluster, with the landing
statistics.

A trial is a pure function of its scenario and seed (`run_job`), so the statistics do not depend on the number of
workers, nor on whether they run on this machine or on others. The client loads and validates every scenario before
anything starts and sends the validated `Scenario` to the workers: a worker needs landsim installed, not the TOML file
(pad files other than the built-ins must be at the same path on every machine).

By default the trials run on a `distributed.LocalCluster` of worker processes with one thread each; ``scheduler``
(`tcp://HOST:PORT`) runs them on a cluster that already exists (`dask scheduler`, `dask worker`). Each finished
trial is appended at once to ``DIR/trials.jsonl`` (one strict-JSON row per trial, flushed as it is written), so a
campaign stopped for any reason keeps every trial it finished, and ``resume`` runs only the trials missing from it.
A worker lost mid-trial (killed, out of memory, machine gone) costs nothing but time: the scheduler runs its trial
again on another worker (up to `distributed.scheduler.allowed-failures` times, then the trial is a `fault` row).
"""
from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import logging
import math
import os
import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import chi2

from landsim.core.errors import ConfigError
from landsim.scenarios.loader import load_scenario
from landsim.scenarios.model import Scenario

def max_local_workers() -> int:
    """The most worker processes a local cluster gets: one per core this process may run on. A trial is CPU-bound
    and single-threaded, so more processes than cores only share the cores (and cost memory and start-up time)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


#: Digits kept of each NEES sample in a row (the band test needs far fewer).
NEES_DIGITS = 6

#: How long a local cluster's shutdown may take (s) before the campaign goes on without waiting for it.
CLOSE_TIMEOUT_S = 30.0

#: The files of a campaign's output directory.
ROWS_FILE, CSV_FILE, STATS_FILE = "trials.jsonl", "trials.csv", "stats.json"


@dataclass(frozen=True)
class Job:
    """One trial to run: the validated scenario (its own seed is replaced by ``seed``), the label its statistics
    are grouped under (``key``), and for a sweep the grid point's values (``point``, dotted key → value)."""

    key: str
    scenario: Scenario
    seed: int
    point: tuple[tuple[str, Any], ...] = ()

    @property
    def fingerprint(self) -> str:
        """Hash of everything the trial depends on but the seed (the file it came from is not part of it)."""
        return fingerprint(self.scenario)


def fingerprint(sc: Scenario) -> str:
    """16 hex digits of the SHA-256 of the scenario's settings, seed and source left out."""
    bare = dataclasses.replace(sc, scenario=dataclasses.replace(sc.scenario, seed=0), source="")
    return hashlib.sha256(repr(bare).encode()).hexdigest()[:16]


@dataclass(frozen=True)
class TrialRecord:
    """What the campaign keeps of one trial: its summary and the estimator's position NEES series (NaN outside
    vision mode; ``nees_t`` its times, s)."""

    scenario: str
    seed: int
    summary: dict
    nees_t: np.ndarray
    nees: np.ndarray


@dataclass(frozen=True)
class CampaignStats:
    """Statistics of one scenario over its trials (SI units; errors over landed trials, None when none landed)."""

    scenario: str
    trials: int
    landed_on_target: int
    wrong_pad: int
    outcomes: dict[str, int]
    error_mean_m: float | None
    error_p95_m: float | None
    error_max_m: float | None
    landing_time_mean_s: float | None
    landing_time_max_s: float | None
    landing_time_from_detection_mean_s: float | None
    landing_time_from_detection_max_s: float | None
    nav_rms_m: dict[str, float | None] = field(default_factory=dict)
    nees_fraction_in_band: float | None = None

    @property
    def success_rate(self) -> float:
        """Fraction of trials that landed on the target pad."""
        return self.landed_on_target / self.trials if self.trials else 0.0


# -- one trial, on a worker ---------------------------------------------------------------------------------------------
def strict(v: Any) -> Any:
    """``v`` with every non-finite float replaced by None (strict JSON has no NaN or infinity)."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: strict(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [strict(x) for x in v]
    if isinstance(v, np.generic):
        return strict(v.item())
    return v


def run_job(job: Job) -> dict:
    """Fly one trial and return its row (strict-JSON-ready). A pure function of the job: the same job gives the
    same row on any worker, except the wall-clock fields. An exception in the trial is a `fault` row, not a lost
    campaign."""
    import time

    from landsim.sim.loop import run_trial

    sc = dataclasses.replace(job.scenario, scenario=dataclasses.replace(job.scenario.scenario, seed=job.seed))
    nees: list[float | None] = []
    cpu0 = time.process_time()
    try:
        res = run_trial(sc)
        summary = strict(res.summary.to_dict())
        nees = [float(f"{v:.{NEES_DIGITS}g}") if math.isfinite(v) else None for v in res.trace.nees_pos.tolist()]
    except Exception as e:  # noqa: BLE001 — an internal fault of one trial is reported in its row
        summary = _fault_summary(job, f"internal error: {type(e).__name__}: {e}")
    return _row(job, summary, nees, time.process_time() - cpu0)


def _row(job: Job, summary: dict, nees: list, cpu_s: float | None = None) -> dict:
    """A trial's row; ``cpu_s`` is the CPU time the worker spent on it (s: a machine figure, like the summary's
    wall_time_s, and unlike them not affected by other processes sharing the cores)."""
    return {"key": job.key, "seed": job.seed, "fingerprint": job.fingerprint, "point": dict(job.point),
            "log_hz": job.scenario.rates.log_hz, "cpu_s": cpu_s, "summary": summary, "nees": nees}


def _fault_summary(job: Job, why: str) -> dict:
    return {"scenario": job.scenario.scenario.name, "seed": job.seed, "outcome": "fault", "fault": why,
            "transitions": []}


def record(row: dict) -> TrialRecord:
    """The record of a row (fresh or read back from trials.jsonl: the same numbers either way)."""
    nees = np.array([np.nan if v is None else v for v in row["nees"]], float)
    return TrialRecord(row["key"], row["seed"], row["summary"], np.arange(len(nees)) / row["log_hz"], nees)


# -- the rows on disk ---------------------------------------------------------------------------------------------------
class RowLog:
    """``DIR/trials.jsonl``: one strict-JSON line per finished trial, each flushed to the file as it arrives.

    ``resume`` keeps the rows already there (a line torn by a kill is dropped) and reports them by (key, seed);
    without it an existing file is an error unless ``overwrite``, so rows of two campaigns never mix.
    """

    def __init__(self, out: Path, resume: bool = False, overwrite: bool = False) -> None:
        self.path = out / ROWS_FILE
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise ConfigError(f"cannot create the output directory: {e.strerror}. Pass a writable --out DIR.",
                              path=str(out)) from None
        self.rows: dict[tuple[str, int], dict] = {}
        if self.path.exists() and self.path.stat().st_size and not (resume or overwrite):
            raise ConfigError(f"already holds the trials of a campaign ({ROWS_FILE}). Pass --resume to run only the "
                              "trials it lacks, --overwrite to start again, or another --out DIR.", path=str(out))
        if resume and self.path.exists():
            good = self._read()
            with open(self.path, "r+b") as f:  # drop a torn last line, so the next row starts on its own line
                f.truncate(good)
        try:
            self._f = open(self.path, "a" if resume else "w", encoding="utf-8")
        except OSError as e:
            raise ConfigError(f"cannot write {ROWS_FILE}: {e.strerror}. Pass a writable --out DIR.", path=str(out)) from None

    def _read(self) -> int:
        """Read the rows; return the length of the file's whole lines."""
        good = 0
        with open(self.path, "rb") as f:
            for line in f:
                try:
                    row = json.loads(line)
                    key = (row["key"], int(row["seed"]))
                except (ValueError, KeyError, TypeError):
                    break  # a torn line: only the last can be, since each row is written whole and flushed
                self.rows[key] = row
                good += len(line)
        return good

    def write(self, row: dict) -> None:
        """Append one row and flush it to the file."""
        self._f.write(json.dumps(row, allow_nan=False, separators=(",", ":")) + "\n")
        self._f.flush()
        self.rows[(row["key"], row["seed"])] = row

    def close(self) -> None:
        self._f.close()


# -- the cluster --------------------------------------------------------------------------------------------------------
def local_workers(requested: int | None, n_jobs: int) -> int:
    """Worker processes of a local cluster: ``requested`` (default: one per core), at most one per trial and at
    most `max_local_workers`."""
    return max(1, min(requested or max_local_workers(), n_jobs, max_local_workers()))


def check_cluster_args(scheduler: Any, workers: int | None) -> None:
    """`ConfigError` for --workers with --scheduler (the cluster's workers are its own)."""
    if scheduler is not None and workers is not None:
        raise ConfigError("--workers sizes a local cluster; a cluster at --scheduler has the workers started on it "
                          "(`dask worker ADDRESS`). Leave one of them out.", field="--workers")


@contextmanager
def dask_client(scheduler: Any = None, workers: int | None = None, n_jobs: int = 1) -> Iterator[Any]:
    """A `distributed.Client`: on the cluster at ``scheduler`` (tcp://HOST:PORT; or a caller's `Client`, used as
    it is), or on a LocalCluster of `local_workers` processes with one thread each; closed on exit when made here."""
    import dask
    from distributed import Client, LocalCluster

    if isinstance(scheduler, Client):  # a caller's own client: used, not closed
        yield scheduler
        return
    check_cluster_args(scheduler, workers)
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as e:
            raise ConfigError(f"cannot reach a dask scheduler there ({e}). Start one with `dask scheduler` and its "
                              "workers with `dask worker ADDRESS`, or leave --scheduler out to run on this machine.",
                              field="--scheduler") from None
        try:
            try:
                client.wait_for_workers(1, timeout=60)
            except TimeoutError:
                raise ConfigError("the scheduler has no workers after 60 s. Start some with `dask worker "
                                  f"{scheduler}`.", field="--scheduler") from None
            yield client
        finally:
            client.close()
        return
    # No dashboard; the scheduler's small HTTP server (health, metrics) takes any free port, not 8787, which another
    # cluster on the machine may hold.
    # A worker samples its own stacks every 10 ms for the dashboard's profile page, which nobody reads here: off, 40
    # led-landing-wind trials on 2 workers took 0.88-0.90 of the time (three rounds side by side).
    with dask.config.set({"distributed.worker.profile.enabled": False}):
        cluster = LocalCluster(n_workers=local_workers(workers, n_jobs), threads_per_worker=1, processes=True,
                               dashboard_address=None, scheduler_kwargs={"dashboard_address": ":0"},
                               silence_logs=logging.CRITICAL)
    try:
        with Client(cluster) as client:
            yield client
    finally:
        try:
            cluster.close(timeout=CLOSE_TIMEOUT_S)
        except (TimeoutError, OSError) as e:
            # On a loaded machine the workers may not stop in time; the trials are already on disk, so the campaign
            # goes on to its statistics (the worker processes end with this one).
            print(f"landsim: the local dask cluster did not shut down cleanly ({type(e).__name__}); every trial "
                  "finished was written", file=sys.stderr)


def run_jobs(
    jobs: Sequence[Job],
    log: RowLog | None = None,
    scheduler: Any = None,
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    info: dict | None = None,
) -> list[dict]:
    """Run every job not already in ``log`` on the cluster; return the rows of all jobs, in the jobs' order.
    Each row reaches ``log`` as its trial finishes, and ``progress(done, total)`` is called after each. ``info``,
    when given, receives ``ran`` (trials run), ``workers`` (the cluster's, at the start), ``start_s`` (until the
    cluster was up, s) and ``elapsed_s`` (from the cluster's start to the last row, s)."""
    import time

    from distributed import as_completed

    rows: dict[tuple[str, int], dict] = {}
    if log is not None:
        for j in jobs:
            old = log.rows.get((j.key, j.seed))
            if old is None:
                continue
            if old.get("fingerprint") != j.fingerprint:
                raise ConfigError(f"holds a trial of '{j.key}' seed {j.seed} flown with other settings (the scenario "
                                  "changed since). Pass --overwrite to start again, or another --out DIR.",
                                  path=str(log.path))
            rows[(j.key, j.seed)] = old
    todo = [j for j in jobs if (j.key, j.seed) not in rows]
    total = len(jobs)
    if progress is not None:
        progress(len(rows), total)
    if todo:
        from distributed import KilledWorker

        t0 = time.perf_counter()
        with dask_client(scheduler, workers, len(todo)) as client:
            if info is not None:
                info["workers"] = len(client.scheduler_info(n_workers=-1)["workers"])
                info["start_s"] = time.perf_counter() - t0
            futures = client.map(run_job, todo, pure=False)
            pending = {fut.key: j for fut, j in zip(futures, todo)}
            finished = as_completed(futures)
            del futures  # each result is dropped once written
            for fut in finished:
                j = pending.pop(fut.key)
                try:
                    row = fut.result()
                except KilledWorker as e:  # the trial took down every worker it was given
                    row = _row(j, _fault_summary(j, f"lost its worker every time it ran ({e})"), [])
                del fut
                rows[(j.key, j.seed)] = row
                if log is not None:
                    log.write(row)
                if progress is not None:
                    progress(len(rows), total)
            if info is not None:
                info.update(ran=len(todo), elapsed_s=time.perf_counter() - t0)
    return [rows[(j.key, j.seed)] for j in jobs]


def jobs_for(scenarios: Sequence[str], trials: int, seed0: int, overrides: Mapping[str, Any] | None = None,
             key: str | None = None) -> list[Job]:
    """Jobs for seeds seed0 … seed0 + trials − 1 of each scenario (validated here, before anything runs)."""
    out = []
    for name in scenarios:
        sc = load_scenario(name, overrides=overrides)
        point = tuple((overrides or {}).items())
        out += [Job(key or name, sc, seed0 + i, point) for i in range(trials)]
    return out


def run_campaign(
    scenarios: Sequence[str],
    trials: int,
    seed0: int = 1000,
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    scheduler: Any = None,
    out: Path | None = None,
    resume: bool = False,
    overwrite: bool = False,
) -> dict[str, list[TrialRecord]]:
    """Run ``trials`` seeds (seed0, seed0+1, …) of each scenario; return the records by scenario.

    Args:
        scenarios: built-in names or TOML paths; every one is validated before any trial starts.
        workers: local worker processes (default one per core; capped at one per trial and per core).
        scheduler: tcp://HOST:PORT of an existing dask cluster (or a `distributed.Client`), instead of a local one.
        out: directory whose trials.jsonl receives each trial's row as it finishes (none: rows kept in memory).
        resume: keep the rows already in ``out`` and run only the missing trials.
        overwrite: replace the rows already in ``out``.
    """
    jobs = jobs_for(scenarios, trials, seed0)
    log = RowLog(Path(out), resume, overwrite) if out is not None else None
    try:
        rows = run_jobs(jobs, log, scheduler, workers, progress)
    finally:
        if log is not None:
            log.close()
    recs: dict[str, list[TrialRecord]] = {name: [] for name in scenarios}
    for r in rows:
        recs[r["key"]].append(record(r))
    return recs


# -- statistics ---------------------------------------------------------------------------------------------------------
def nees_band(n_trials: int, dof: int = 3, prob: float = 0.95) -> tuple[float, float]:
    """Two-sided band of the average NEES of n trials: χ²_{n·dof} quantiles over n."""
    lo, hi = chi2.ppf([(1 - prob) / 2, (1 + prob) / 2], n_trials * dof)
    return float(lo / n_trials), float(hi / n_trials)


#: Trials the NEES consistency is judged over (the NEES target is stated over 50 seeded trials).
NEES_TRIALS = 50


@dataclass(frozen=True)
class AlignedNees:
    """The position NEES of a scenario's trials aligned at their hand-overs and averaged (`aligned_nees`).

    Attributes:
        t_s: time since the hand-over (s), shape (n,).
        avg: the NEES averaged over the trials, NaN where some trial was out of vision mode, shape (n,).
        lo, hi: its two-sided 95 % χ² band (`nees_band`).
        n_trials: trials averaged.
    """

    t_s: np.ndarray
    avg: np.ndarray
    lo: float
    hi: float
    n_trials: int

    @property
    def fraction_in_band(self) -> float:
        """Fraction of the instants with every trial in vision mode at which the average lies in the band."""
        a = self.avg[np.isfinite(self.avg)]
        return float(np.mean((a >= self.lo) & (a <= self.hi)))


def aligned_nees(records: list[TrialRecord], n_trials: int = NEES_TRIALS) -> AlignedNees | None:
    """The first ``n_trials`` trials' position NEES aligned at their first vision-mode estimate (the hand-over) and
    averaged; None when none handed over.

    Trials that search, retry or are blown off for different times (a gale, a decoy) hand over at different simulated
    times, and at equal simulated times they would mix phases or share no instant at all. The average is kept only
    at the instants at which every trial that handed over is in vision mode (so the band is that of all of them)."""
    aligned = []
    for r in records[:n_trials]:
        idx = np.flatnonzero(np.isfinite(r.nees))
        if len(idx):
            aligned.append(np.asarray(r.nees[idx[0]:], float))  # from the hand-over
    if not aligned:
        return None
    t = records[0].nees_t
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0  # every trial of a scenario logs at its rate
    n = min(len(v) for v in aligned)
    stack = np.vstack([v[:n] for v in aligned])
    every = np.all(np.isfinite(stack), axis=0)  # every trial in vision mode (none lost the pad there)
    lo, hi = nees_band(len(aligned))
    avg = np.full(n, np.nan)
    avg[every] = stack[:, every].mean(axis=0)
    return AlignedNees(np.arange(n) * dt, avg, lo, hi, len(aligned))


def nees_fraction(records: list[TrialRecord], n_trials: int = NEES_TRIALS) -> float | None:
    """Fraction of the common vision-mode time, counted from each trial's hand-over, during which the position NEES
    averaged over the trials lies in its 95 % χ² band (`aligned_nees`)."""
    a = aligned_nees(records, n_trials)
    return None if a is None else a.fraction_in_band


def write_nees_plots(out: Path, recs: Mapping[str, list[TrialRecord]], n_trials: int = NEES_TRIALS) -> list[Path]:
    """Per scenario with a vision-mode NEES, ``nees_<scenario>.png``: the NEES averaged over its trials against the
    time since the hand-over, with the 95 % band, the 3-dof mean it should hover around and the fraction in band.
    It shows where in the landing the filter is over-confident (above) or conservative (below)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    paths = []
    for name, rs in recs.items():
        a = aligned_nees(rs, n_trials)
        if a is None:
            continue
        fig = Figure(figsize=(7.2, 3.8))
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        ax.axhspan(a.lo, a.hi, color="tab:green", alpha=0.15, label=f"95 % band of the mean of {a.n_trials}")
        ax.axhline(3.0, color="tab:green", lw=0.8)
        ax.plot(a.t_s, a.avg, lw=1.0, color="k", label="mean position NEES (3 dof)")
        ax.set_xlabel("time since the hand-over to vision (s)")
        ax.set_ylabel("NEES")
        ax.set_title(f"{Path(name).stem}: {a.fraction_in_band:.0%} of the common vision time in band")
        top = 2.0 * a.hi
        if np.isfinite(a.avg).any():
            top = max(top, 1.05 * float(np.nanmax(a.avg)))
        ax.set_ylim(0.0, top)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
        fig.tight_layout()
        path = out / f"nees_{Path(name).stem}.png"
        fig.savefig(path, dpi=110)
        paths.append(path)
    return paths


def _opt(f: Callable[[np.ndarray], Any], x: Sequence[float]) -> float | None:
    return float(f(np.asarray(x, float))) if len(x) else None


def stats(name: str, records: list[TrialRecord]) -> CampaignStats:
    """Aggregate one scenario's records."""
    s = [r.summary for r in records]
    outcomes: dict[str, int] = {}
    for x in s:
        outcomes[x["outcome"]] = outcomes.get(x["outcome"], 0) + 1
    landed = [x for x in s if x["outcome"] == "landed"]
    err = [x["touchdown_error_m"] for x in landed]
    lt = [x["landing_time_s"] for x in landed]
    ltd = [v for v in (x.get("landing_time_from_detection_s") for x in landed) if v is not None]
    bands: dict[str, list[float]] = {}
    for x in s:
        for k, v in (x.get("nav_error_rms_m") or {}).items():
            bands.setdefault(k, [])
            if v is not None:
                bands[k].append(v)
    nav = {k: (float(np.sqrt(np.mean(np.square(v)))) if v else None) for k, v in bands.items()}
    return CampaignStats(
        scenario=name,
        trials=len(s),
        landed_on_target=len(landed),
        wrong_pad=outcomes.get("landed_wrong_pad", 0),
        outcomes=outcomes,
        error_mean_m=_opt(np.mean, err),
        error_p95_m=_opt(lambda a: np.percentile(a, 95), err),
        error_max_m=_opt(np.max, err),
        landing_time_mean_s=_opt(np.mean, lt),
        landing_time_max_s=_opt(np.max, lt),
        landing_time_from_detection_mean_s=_opt(np.mean, ltd),
        landing_time_from_detection_max_s=_opt(np.max, ltd),
        nav_rms_m=nav,
        nees_fraction_in_band=nees_fraction(records) if nav else None,
    )


def to_json(st: CampaignStats) -> dict:
    """JSON-ready stats (strict: None where there is no number)."""
    d = asdict(st)
    d["success_rate"] = st.success_rate
    return strict(d)


#: The summary fields a campaign row keeps in the JSON and CSV outputs.
ROW_FIELDS = ("scenario", "seed", "outcome", "touchdown_error_m", "touchdown_speed_mps", "landed_pad", "landing_time_s",
              "landing_time_from_detection_s", "first_detection_s", "identified_s", "nav_error_rms_m", "vision_poses",
              "bearing_updates", "abort_reason", "timeout_reason", "fault", "transitions")


def trial_rows(records: dict[str, list[TrialRecord]]) -> list[dict]:
    """One JSON-ready row per trial: the summary fields that matter for a campaign, and the transitions."""
    return [{k: r.summary.get(k) for k in ROW_FIELDS} for recs in records.values() for r in recs]


def write_csv(path: Path, rows: list[dict], extra: Sequence[str] = ()) -> None:
    """One line per trial: ``extra`` columns (a sweep's parameters), then the scalar row fields and the estimator
    RMS per height band; transitions are in the JSON."""
    bands = sorted({b for r in rows for b in (r.get("nav_error_rms_m") or {})})
    cols = [*extra, *(k for k in ROW_FIELDS if k not in ("nav_error_rms_m", "transitions")),
            *(f"nav_rms {b}" for b in bands)]
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for r in rows:
            nav = r.get("nav_error_rms_m") or {}
            vals = [r.get(c) for c in cols if not c.startswith("nav_rms ")] + [nav.get(b) for b in bands]
            w.writerow(["" if v is None else v for v in vals])


def write_json(path: Path, doc: Any) -> None:
    """Strict JSON (NaN is refused: the callers pass None where there is no number)."""
    path.write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n", encoding="utf-8")
