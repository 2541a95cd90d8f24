"""`landsim campaign`: many seeded trials of several scenarios, side by side, with the landing statistics.

Trials run in worker processes (one per core by default); each trial is deterministic in its scenario and seed,
so the statistics do not depend on the number of workers.
"""
from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.stats import chi2

from landsim.scenarios.loader import load_scenario


@dataclass(frozen=True)
class TrialRecord:
    """What the campaign keeps of one trial: its summary and the estimator's position NEES series."""

    scenario: str
    seed: int
    summary: dict
    nees_t: np.ndarray
    nees: np.ndarray


@dataclass(frozen=True)
class CampaignStats:
    """Statistics of one scenario over its trials (SI units; errors over landed trials)."""

    scenario: str
    trials: int
    landed_on_target: int
    wrong_pad: int
    outcomes: dict[str, int]
    error_mean_m: float
    error_p95_m: float
    error_max_m: float
    landing_time_mean_s: float
    landing_time_max_s: float
    landing_time_from_detection_mean_s: float | None
    landing_time_from_detection_max_s: float | None
    nav_rms_m: dict[str, float | None] = field(default_factory=dict)
    nees_fraction_in_band: float | None = None

    @property
    def success_rate(self) -> float:
        """Fraction of trials that landed on the target pad."""
        return self.landed_on_target / self.trials if self.trials else 0.0


def _run_one(args: tuple[str, int]) -> TrialRecord:
    from landsim.sim.loop import run_trial

    name, seed = args
    res = run_trial(load_scenario(name, seed=seed))
    tr = res.trace
    return TrialRecord(name, seed, res.summary.to_dict(), tr.t.copy(), tr.nees_pos.copy())


def run_campaign(
    scenarios: Sequence[str],
    trials: int,
    seed0: int = 1000,
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, list[TrialRecord]]:
    """Run ``trials`` seeds (seed0, seed0+1, …) of each scenario; returns the records by scenario."""
    jobs = [(name, seed0 + i) for name in scenarios for i in range(trials)]
    for name in scenarios:
        load_scenario(name)  # bad names fail here, before any worker starts
    workers = workers or min(len(jobs), os.cpu_count() or 1)
    out: dict[str, list[TrialRecord]] = {name: [] for name in scenarios}
    done = 0
    if workers <= 1:
        results = map(_run_one, jobs)
    else:
        pool = ProcessPoolExecutor(max_workers=workers)
        results = pool.map(_run_one, jobs, chunksize=1)
    try:
        for rec in results:
            out[rec.scenario].append(rec)
            done += 1
            if progress is not None:
                progress(done, len(jobs))
    finally:
        if workers > 1:
            pool.shutdown(cancel_futures=True)
    return out


def nees_band(n_trials: int, dof: int = 3, prob: float = 0.95) -> tuple[float, float]:
    """Two-sided band of the average NEES of n trials: χ²_{n·dof} quantiles over n."""
    lo, hi = chi2.ppf([(1 - prob) / 2, (1 + prob) / 2], n_trials * dof)
    return float(lo / n_trials), float(hi / n_trials)


#: Trials the NEES consistency is judged over (the NEES target is stated over 50 seeded trials).
NEES_TRIALS = 50


def nees_fraction(records: list[TrialRecord], n_trials: int = NEES_TRIALS) -> float | None:
    """Fraction of the common vision-mode time during which the position NEES averaged over the first ``n_trials``
    trials lies in its 95 % χ² band."""
    series = [(r.nees_t, r.nees) for r in records[:n_trials]]
    if not series:
        return None
    n = min(len(t) for t, _ in series)
    stack = np.vstack([v[:n] for _, v in series])
    both = np.all(np.isfinite(stack), axis=0)  # instants where every trial has a vision-mode estimate
    if not both.any():
        return None
    lo, hi = nees_band(len(series))
    avg = stack[:, both].mean(axis=0)
    return float(np.mean((avg >= lo) & (avg <= hi)))


def stats(name: str, records: list[TrialRecord]) -> CampaignStats:
    """Aggregate one scenario's records."""
    s = [r.summary for r in records]
    outcomes: dict[str, int] = {}
    for x in s:
        outcomes[x["outcome"]] = outcomes.get(x["outcome"], 0) + 1
    landed = [x for x in s if x["outcome"] == "landed"]
    err = np.array([x["touchdown_error_m"] for x in landed]) if landed else np.array([math.nan])
    lt = np.array([x["landing_time_s"] for x in landed]) if landed else np.array([math.nan])
    ltd = [x.get("landing_time_from_detection_s") for x in landed]
    ltd = np.array([v for v in ltd if v is not None])
    bands: dict[str, float | None] = {}
    for x in s:
        for k, v in (x.get("nav_error_rms_m") or {}).items():
            bands.setdefault(k, [])
            if v is not None:
                bands[k].append(v)  # type: ignore[union-attr]
    nav = {k: (float(np.sqrt(np.mean(np.square(v)))) if v else None) for k, v in bands.items()}
    return CampaignStats(
        scenario=name,
        trials=len(s),
        landed_on_target=len(landed),
        wrong_pad=outcomes.get("landed_wrong_pad", 0),
        outcomes=outcomes,
        error_mean_m=float(np.mean(err)),
        error_p95_m=float(np.percentile(err, 95)),
        error_max_m=float(np.max(err)),
        landing_time_mean_s=float(np.mean(lt)),
        landing_time_max_s=float(np.max(lt)),
        landing_time_from_detection_mean_s=float(np.mean(ltd)) if len(ltd) else None,
        landing_time_from_detection_max_s=float(np.max(ltd)) if len(ltd) else None,
        nav_rms_m=nav,
        nees_fraction_in_band=nees_fraction(records) if nav else None,
    )


def to_json(st: CampaignStats) -> dict:
    """JSON-ready stats."""
    d = asdict(st)
    d["success_rate"] = st.success_rate
    return d


def trial_rows(records: dict[str, list[TrialRecord]]) -> list[dict]:
    """One JSON-ready row per trial: the summary fields that matter for a campaign, and the transitions."""
    keep = ("scenario", "seed", "outcome", "touchdown_error_m", "touchdown_speed_mps", "landed_pad", "landing_time_s",
            "landing_time_from_detection_s", "first_detection_s", "identified_s", "nav_error_rms_m", "vision_poses",
            "bearing_updates", "abort_reason", "timeout_reason", "fault", "transitions")
    return [{k: r.summary.get(k) for k in keep} for recs in records.values() for r in recs]
