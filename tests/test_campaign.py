"""`landsim campaign`: the NEES band against scipy, the statistics of a tiny real campaign, determinism across
worker counts and machines (a local cluster against a real TCP cluster), rows streamed to disk and resumed, a
worker killed mid-trial, strict JSON and the worker cap."""
from __future__ import annotations

import json
import math
import os
import signal

import numpy as np
import pytest
from conftest import HOVER, SHORT_LED_LANDING
from scipy.stats import chi2

from landsim.core.errors import ConfigError
from landsim.sim.campaign import (ROWS_FILE, RowLog, TrialRecord, aligned_nees, dask_client, jobs_for, local_workers,
                                  max_local_workers, nees_band, nees_fraction, run_campaign, run_jobs, stats, strict, to_json,
                                  trial_rows, write_nees_plots)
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
    # Hand-overs at different times (a search, a retry), with no instant common to all: aligned at the hand-over.
    def shifted(scale: float) -> list[TrialRecord]:
        out = []
        for k in range(20):
            r = _rec(rng, scale, n=400 + 20 * k)
            r.nees[: 50 + 20 * k] = np.nan  # hand-over 0.8 s later per trial; 350 samples in vision mode each
            out.append(r)
        return out
    assert abs(nees_fraction(shifted(1.0)) - 0.95) < 4 * math.sqrt(0.95 * 0.05 / 350)
    assert nees_fraction(shifted(2.0)) < 0.05
    assert nees_fraction([TrialRecord("s", 0, {}, np.arange(5.0), np.full(5, np.nan))]) is None


def test_aligned_nees_is_the_hand_over_aligned_mean_and_its_plot_is_written(tmp_path):
    rng = np.random.default_rng(4)
    recs = [_rec(rng, 1.0, n=400 + 20 * k) for k in range(5)]
    for k, r in enumerate(recs):
        r.nees[: 50 + 20 * k] = np.nan  # hand-overs 0.8 s apart
    recs[2].nees[200] = np.nan  # one trial out of vision mode 110 samples after its hand-over: no average there
    a = aligned_nees(recs)
    assert a.n_trials == 5 and (a.lo, a.hi) == nees_band(5)
    assert len(a.t_s) == 350 and a.t_s[1] == pytest.approx(0.04)
    assert np.isnan(a.avg[110]) and np.isfinite(a.avg).sum() == 349
    want = np.mean([r.nees[50 + 20 * k + 7] for k, r in enumerate(recs)])
    assert a.avg[7] == pytest.approx(want)
    assert a.fraction_in_band == nees_fraction(recs)
    gps_only = [TrialRecord("s", 0, {}, np.arange(5.0), np.full(5, np.nan))]
    paths = write_nees_plots(tmp_path, {"dir/led-landing.toml": recs, "gps-landing": gps_only})
    assert paths == [tmp_path / "nees_led-landing.png"]  # none for a scenario without a vision-mode NEES
    from matplotlib.image import imread

    img = imread(paths[0])
    assert img.shape[0] > 300 and img.shape[1] > 600 and img[..., :3].std() > 0.05  # a drawn figure, not blank


def test_tiny_campaign_stats_match_the_trial_summaries(serial):
    recs, calls = serial
    (name, records), = recs.items()
    assert [r.seed for r in records] == [SEED0, SEED0 + 1]
    assert calls == [(0, 2), (1, 2), (2, 2)]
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
    # The NEES fraction: recomputed here from the records with scipy's band, each trial from its hand-over, over the
    # instants both trials are in vision mode.
    vis = [r.nees[np.flatnonzero(np.isfinite(r.nees))[0]:] for r in records]
    n = min(len(v) for v in vis)
    both = np.isfinite(vis[0][:n]) & np.isfinite(vis[1][:n])
    assert both.sum() > 100  # several seconds of vision-mode estimates at the 25 Hz log rate
    lo, hi = chi2.ppf([0.025, 0.975], 2 * 3) / 2
    avg = (vis[0][:n][both] + vis[1][:n][both]) / 2
    assert st.nees_fraction_in_band == pytest.approx(np.mean((avg >= lo) & (avg <= hi)))
    assert to_json(st)["success_rate"] == 1.0
    rows = trial_rows({"s": records})
    assert [r["bearing_updates"] for r in rows] == [x["bearing_updates"] for x in s]  # the JSON keeps the vision counts
    assert all(r["vision_poses"] > 0 for r in rows)


def test_same_seeds_give_identical_summaries_on_one_local_worker_or_two_remote_ones(serial, short_path, dask_scheduler):
    recs1, _ = serial  # a LocalCluster of one worker process
    recs2 = run_campaign([short_path], 2, seed0=SEED0, scheduler=dask_scheduler)  # two workers over TCP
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


def _deterministic(row):
    return {**row, "cpu_s": None, "summary": {k: v for k, v in row["summary"].items() if k not in TIMING_FIELDS}}


@pytest.fixture(scope="module")
def hover_path(tmp_path_factory):
    p = tmp_path_factory.mktemp("hover") / "hover-short.toml"
    p.write_text(HOVER.format(duration=2.0), encoding="utf-8")
    return str(p)


def test_rows_stream_to_disk_and_resume_runs_only_the_missing_trials(hover_path, dask_scheduler, tmp_path):
    full = run_jobs(jobs_for([hover_path], 3, 40), RowLog(tmp_path / "full"), dask_scheduler)
    lines = (tmp_path / "full" / ROWS_FILE).read_text().splitlines()
    assert len(lines) == 3  # one strict-JSON line per trial
    assert sorted(json.loads(x)["seed"] for x in lines) == [40, 41, 42]
    # A campaign killed after one trial, in the middle of writing the second row.
    out = tmp_path / "cut"
    out.mkdir()
    (out / ROWS_FILE).write_text(lines[0] + "\n" + lines[1][: len(lines[1]) // 2])
    with pytest.raises(ConfigError, match="--resume"):
        RowLog(out)  # rows of two campaigns never mix
    calls = []
    log = RowLog(out, resume=True)
    rows = run_jobs(jobs_for([hover_path], 3, 40), log, dask_scheduler, progress=lambda d, n: calls.append((d, n)))
    log.close()
    assert calls[0] == (1, 3) and calls[-1] == (3, 3) and len(calls) == 3  # two trials run, the kept one skipped
    assert [_deterministic(r) for r in rows] == [_deterministic(r) for r in full]
    kept = [json.loads(x) for x in (out / ROWS_FILE).read_text().splitlines()]  # the torn line is gone
    assert sorted(r["seed"] for r in kept) == [40, 41, 42]
    assert rows[[r["seed"] for r in rows].index(json.loads(lines[0])["seed"])]["summary"]["wall_time_s"] == \
        json.loads(lines[0])["summary"]["wall_time_s"]  # the kept trial was read back, not flown again
    # Resuming with other settings is refused: the rows were flown with the old ones.
    changed = tmp_path / "hover-changed.toml"
    changed.write_text(HOVER.format(duration=2.5), encoding="utf-8")
    jobs = [j.__class__(hover_path, j.scenario, j.seed) for j in jobs_for([str(changed)], 3, 40)]
    with pytest.raises(ConfigError, match="other settings"):
        run_jobs(jobs, RowLog(out, resume=True), dask_scheduler)


def test_a_worker_killed_mid_trial_loses_nothing(tmp_path_factory, dask_scheduler):
    from distributed import Client

    path = tmp_path_factory.mktemp("kill") / "hover-long.toml"
    path.write_text(HOVER.format(duration=25.0), encoding="utf-8")  # long enough to be killed while flying
    jobs = jobs_for([str(path)], 4, 60)
    killed = {}
    with Client(dask_scheduler) as c:
        pids = c.run(os.getpid)  # worker address → its process id

        def kill_a_busy_worker(done, total):
            if done == 1 and not killed:
                busy = {w: ts for w, ts in c.processing().items() if ts}
                w = sorted(busy)[0]
                killed.update(worker=w, keys=busy[w])
                os.kill(pids[w], signal.SIGKILL)

        rows = run_jobs(jobs, None, c, progress=kill_a_busy_worker)
    assert killed and killed["keys"], "no worker was busy when the first trial finished"
    # Every trial came back once, the one on the killed worker included, with the rows the pure function gives.
    assert [r["seed"] for r in rows] == [60, 61, 62, 63]
    assert all(r["summary"]["outcome"] == "timeout" and r["summary"]["sim_time_s"] >= 25.0 for r in rows)
    from landsim.sim.campaign import run_job

    again = run_job(jobs[0])
    assert _deterministic(again) == _deterministic(rows[0])


def test_strict_json_when_nothing_lands(hover_path):
    rec = TrialRecord("h", 1, {"outcome": "timeout", "nav_error_rms_m": {}}, np.arange(3.0), np.full(3, np.nan))
    st = stats("h", [rec])
    assert st.error_mean_m is None and st.error_p95_m is None and st.landing_time_mean_s is None
    json.dumps(to_json(st), allow_nan=False)  # no NaN anywhere
    assert strict({"a": [math.nan, 1.0, math.inf], "b": np.float64("nan")}) == {"a": [None, 1.0, None], "b": None}


def test_worker_count_is_capped_by_trials_and_cores():
    cores = max_local_workers()
    assert local_workers(1000, 2) == min(2, cores)
    assert local_workers(1000, 10_000) == cores
    assert local_workers(None, 10_000) == cores and local_workers(None, 1) == 1
    with pytest.raises(ConfigError, match="--workers"):
        with dask_client("tcp://127.0.0.1:1", workers=2):
            pass


def test_unreachable_scheduler_is_bad_input():
    with pytest.raises(ConfigError, match="cannot reach a dask scheduler"):
        with dask_client("tcp://127.0.0.1:9"):
            pass


def test_a_local_cluster_that_will_not_shut_down_in_time_does_not_end_the_campaign(monkeypatch, capsys):
    # A real LocalCluster given a shutdown deadline no cluster meets: the rows are on disk by then, so the campaign
    # must go on to its statistics with a one-line warning, not a traceback.
    import landsim.sim.campaign as campaign

    monkeypatch.setattr(campaign, "CLOSE_TIMEOUT_S", 1e-4)
    with dask_client(workers=1) as client:
        assert client.submit(sum, [1, 2], pure=False).result() == 3
    assert "did not shut down cleanly (TimeoutError)" in capsys.readouterr().err


def _profiling_enabled(dask_worker) -> tuple[bool, bool]:  # noqa: ANN001 — `Client.run` passes the worker
    """On a worker: the setting, and whether the worker's stack-sampling callback is there."""
    import dask

    return bool(dask.config.get("distributed.worker.profile.enabled")), "profile" in dask_worker.periodic_callbacks


def test_local_workers_do_not_sample_their_stacks():
    # The dashboard's profile page is never shown for a local cluster; its 10 ms stack sampling cost a tenth of a
    # trial's time, so the local workers start without it (and a caller's own dask config is left as it was).
    import dask
    import distributed  # noqa: F401 — loads distributed's config defaults

    before = dask.config.get("distributed.worker.profile.enabled")
    with dask_client(workers=1) as client:
        assert set(client.run(_profiling_enabled).values()) == {(False, False)}
    assert dask.config.get("distributed.worker.profile.enabled") == before
