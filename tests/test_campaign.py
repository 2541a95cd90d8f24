"""`landsim campaign`: the NEES band against scipy, the statistics of a tiny real campaign, and determinism across
worker counts."""
from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import SHORT_LED_LANDING
from scipy.stats import chi2

from landsim.core.errors import ConfigError
from landsim.sim.campaign import TrialRecord, nees_band, nees_fraction, run_campaign, stats, to_json, trial_rows
from landsim.sim.scoring import TIMING_FIELDS

SEED0 = 500


@pytest.fixture(scope="module")
def short_path(tmp_path_factory):
    p = tmp_path_factory.mktemp("campaign") / "campaign-short.toml"
    p.write_text(SHORT_LED_LANDING.format(compensate="true"), encoding="utf-8")
    return str(p)


@pytest.fixture(scope="module")
def serial(short_path):
    calls = []
    recs = run_campaign([short_path], 2, seed0=SEED0, workers=1, progress=lambda d, n: calls.append((d, n)))
    return recs, calls


@pytest.mark.parametrize("n", [1, 2, 10, 50, 100])
@pytest.mark.parametrize("dof,prob", [(3, 0.95), (6, 0.99)])
def test_nees_band_is_the_chi2_quantile_of_n_dof_over_n(n, dof, prob):
    lo, hi = nees_band(n, dof, prob)
    assert lo == pytest.approx(chi2.ppf((1 - prob) / 2, n * dof) / n, rel=1e-12)
    assert hi == pytest.approx(chi2.ppf((1 + prob) / 2, n * dof) / n, rel=1e-12)
    assert lo < dof < hi  # the mean NEES of a consistent filter is the dof


def test_nees_band_values_and_coverage():
    lo, hi = nees_band(1)
    assert (lo, hi) == (pytest.approx(0.2158, abs=1e-4), pytest.approx(9.3484, abs=1e-4))  # χ²₃ 2.5 %, 97.5 % tables
    # Coverage: the mean of 50 χ²₃ draws falls inside the 95 % band 95 % of the time; over 20 000 seeded repetitions
    # the fraction is within 4 binomial σ = 4·√(0.95·0.05/20000) = 0.0062 of 0.95.
    rng = np.random.default_rng(7)
    avg = rng.chisquare(3, (20000, 50)).mean(axis=1)
    lo, hi = nees_band(50)
    frac = np.mean((avg >= lo) & (avg <= hi))
    assert abs(frac - 0.95) < 4 * math.sqrt(0.95 * 0.05 / 20000)


def _rec(rng, scale, n=400):
    """A record whose NEES series is `scale`·χ²₃: scale 1 is a consistent filter, > 1 an over-confident one."""
    t = np.arange(n) * 0.04
    v = scale * rng.chisquare(3, n)
    v[:50] = np.nan  # before the vision hand-over
    return TrialRecord("synthetic", 0, {}, t, v)


def test_nees_fraction_separates_a_consistent_filter_from_an_overconfident_one():
    rng = np.random.default_rng(3)
    good = [_rec(rng, 1.0) for _ in range(20)]
    # 350 common instants, each in band with probability 0.95: within 4 binomial σ (0.047) of it.
    assert abs(nees_fraction(good) - 0.95) < 4 * math.sqrt(0.95 * 0.05 / 350)
    # NEES doubled (covariance half the true one): the 20-trial mean sits near 6, far above the band's top (4.3).
    bad = [_rec(rng, 2.0) for _ in range(20)]
    assert nees_fraction(bad) < 0.05
    assert nees_fraction([]) is None
    assert nees_fraction([TrialRecord("s", 0, {}, np.arange(5.0), np.full(5, np.nan))]) is None


def test_tiny_campaign_stats_match_the_trial_summaries(serial):
    recs, calls = serial
    (name, records), = recs.items()
    assert [r.seed for r in records] == [SEED0, SEED0 + 1]
    assert calls == [(1, 2), (2, 2)]
    st = stats(name, records)
    s = [r.summary for r in records]
    landed = [x for x in s if x["outcome"] == "landed"]
    assert st.trials == 2 and sum(st.outcomes.values()) == 2
    assert st.landed_on_target == len(landed) == 2  # still air, 20 m out: both land on the pad
    assert st.wrong_pad == 0 and st.success_rate == 1.0
    err = np.array([x["touchdown_error_m"] for x in landed])
    assert st.error_mean_m == pytest.approx(err.mean()) and st.error_max_m == pytest.approx(err.max())
    assert st.error_p95_m == pytest.approx(np.percentile(err, 95))
    assert err.min() <= st.error_p95_m <= st.error_max_m
    assert st.error_max_m < 0.1  # target: a still-air vision landing within 10 cm
    lt = [x["landing_time_s"] for x in landed]
    assert st.landing_time_mean_s == pytest.approx(np.mean(lt)) and st.landing_time_max_s == pytest.approx(max(lt))
    ltd = [x["landing_time_from_detection_s"] for x in landed]
    assert st.landing_time_from_detection_mean_s == pytest.approx(np.mean(ltd))
    for band in (">20 m", "10-20 m", "<10 m"):
        per_trial = [x["nav_error_rms_m"][band] for x in s if x["nav_error_rms_m"][band] is not None]
        if not per_trial:  # flown at 20 m: the band above it may stay empty (true height ≤ 20 m in vision mode)
            assert band == ">20 m" and st.nav_rms_m[band] is None
        else:
            assert len(per_trial) == 2 or band == ">20 m"
            assert st.nav_rms_m[band] == pytest.approx(math.sqrt(np.mean(np.square(per_trial))))  # RMS of the RMSs
    # The NEES fraction: recomputed here from the records with scipy's band, over instants both trials share.
    n = min(len(r.nees) for r in records)
    stack = np.vstack([r.nees[:n] for r in records])
    both = np.all(np.isfinite(stack), axis=0)
    assert both.sum() > 100  # several seconds of vision-mode estimates at the 25 Hz log rate
    lo, hi = chi2.ppf([0.025, 0.975], 2 * 3) / 2
    avg = stack[:, both].mean(axis=0)
    assert st.nees_fraction_in_band == pytest.approx(np.mean((avg >= lo) & (avg <= hi)))
    assert to_json(st)["success_rate"] == 1.0
    rows = trial_rows({"s": records})
    assert [r["bearing_updates"] for r in rows] == [x["bearing_updates"] for x in s]  # the JSON keeps the vision counts
    assert all(r["vision_poses"] > 0 for r in rows)


def test_same_seeds_give_identical_summaries_with_one_or_two_workers(serial, short_path):
    recs1, _ = serial
    recs2 = run_campaign([short_path], 2, seed0=SEED0, workers=2)
    a, b = recs1[short_path], recs2[short_path]
    assert [r.seed for r in b] == [r.seed for r in a]
    for ra, rb in zip(a, b):
        da = {k: v for k, v in ra.summary.items() if k not in TIMING_FIELDS}
        db = {k: v for k, v in rb.summary.items() if k not in TIMING_FIELDS}
        assert da == db
        np.testing.assert_array_equal(ra.nees_t, rb.nees_t)
        np.testing.assert_array_equal(ra.nees, rb.nees)  # NaNs in the same places, every value bit-identical
    # Different seeds are different trials (the comparison above can fail).
    assert a[0].summary["touchdown_position_m"] != a[1].summary["touchdown_position_m"]


def test_unknown_scenario_fails_before_any_trial_runs():
    with pytest.raises(ConfigError, match="no-such-scenario"):
        run_campaign(["no-such-scenario"], 1, workers=1)
