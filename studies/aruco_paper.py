"""`landsim reproduce aruco-paper`: the ArUco paper's experiments, closed loop, against its numbers.

What it runs (docs/aruco_landing.md says why each is set up so):

- **Detection range per marker** — the daylight camera renders the pad from 2 to 44 m straight down (random offsets
  and a few degrees of tilt, `RANGE_FRAMES` frames per height) and ``cv2.aruco.ArucoDetector`` looks for each marker;
  the range is the largest height at which a marker is found in at least half the frames.
- **GPS only** (`gps-landing` on the ArUco pad), **Algorithm 1** (`aruco-landing-static`) and **Algorithm 2**
  (`aruco-landing`): ``seeds`` seeded trials each, in worker processes (`sim.campaign.run_campaign`). Landing time
  counts from the first detection of a marker (the large one, which is always seen first) to touchdown; for GPS only
  from the start of the descent, as the paper's 27–30 s do.
- **Wind sweep for Algorithm 1**: the paper's 3 failures in 10 were drift in wind it did not measure, so the
  reproduction sweeps the mean wind (``wind_speeds``, from the west-south-west as in the built-ins' light wind) with
  moderate turbulence and reports the fraction landed on the marker at each speed.
- One traced trial of each algorithm for the figures: trajectories, detections over time (the paper's Fig. 9: the
  run of consecutive frames without the followed marker), β against α (Fig. 11).

"On the marker" is the scorer's ``landed`` outcome (touchdown over the square that holds both markers, 1.5 m) reached
by the protocol itself: a trial whose protocol aborted (no marker for 30 s, then the GPS landing) is not on the
marker even when that GPS landing, begun just above the pad, touches down on the square.
"""
from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from landsim.core.rotations import euler_to_quat
from landsim.pads.pad import PlacedPad
from landsim.scenarios.loader import BUILTIN_DIR, camera_model, load_pads, load_scenario
from landsim.sensors.daylight import DaylightCamera
from landsim.sim.campaign import run_campaign
from landsim.sim.loop import Trial, component_rng
from landsim.vehicle.state import VehicleState
from landsim.vision.aruco import ArucoVision

#: The paper's results (§6, Table 3): GPS only, Algorithm 1 (10 flights), Algorithm 2.
PAPER = {
    "gps_only": {"error_mean_m": 0.85, "error_min_m": 0.51, "error_max_m": 1.44, "landing_time_mean_s": 28.5,
                 "landing_time_range_s": [27.0, 30.0], "on_marker_fraction": None},
    "algorithm_1": {"error_mean_m": 0.11, "error_min_m": 0.03, "error_max_m": 0.18, "landing_time_mean_s": 162.0,
                    "on_marker_fraction": 0.7, "note": "3 of 10 drifted off the marker in wind and stopped after 30 s"},
    "algorithm_2": {"error_mean_m": 0.11, "error_max_m": None, "landing_time_mean_s": 55.0, "on_marker_fraction": 1.0,
                    "note": "same accuracy as Algorithm 1; on the marker every time"},
    "detection_range_m": {"3": 30.0, "7": 12.0},
}
RANGE_HEIGHTS = np.arange(2.0, 46.0, 2.0)
RANGE_FRAMES = 12
SCENARIOS = {"gps_only": "gps-landing", "algorithm_1": "aruco-landing-static", "algorithm_2": "aruco-landing"}

Progress = Callable[[str, float], None]


def detection_range(frames: int = RANGE_FRAMES, seed: int = 0) -> dict:
    """Detection rate of each marker of the built-in ArUco pad against height, from rendered frames and the real
    detector (the whole frame searched each time), with the `aruco-landing` camera."""
    sc = load_scenario("aruco-landing")
    model = camera_model(sc)
    pad = next(p for p, t in load_pads(sc) if t)
    cam = DaylightCamera(model, component_rng(seed, "range-camera"), illuminance_lux=sc.camera.illuminance_lux,
                         motion_blur=False)
    rng = np.random.default_rng(seed)
    ids = [m.id for m in pad.model.markers]
    rate = {i: [] for i in ids}
    side = {i: [] for i in ids}
    for h in RANGE_HEIGHTS:
        vis = ArucoVision(model, pad.model, roi=False, solver=None)
        n = {i: 0 for i in ids}
        for k in range(frames):
            off = rng.uniform(-0.25, 0.25, 2) * h * 0.6  # the pad anywhere in the middle half of the view
            q = euler_to_quat(*np.radians(rng.normal(0.0, 3.0, 2)), 0.0)
            st = VehicleState(0.0, np.array([off[0], off[1] - 0.24, -h]), np.zeros(3), q, np.zeros(3), np.zeros(3),
                              False)
            f = cam.capture(st, [pad], k)
            found, _ = vis.detect(f.image, k)
            for i, _c in found:
                n[i] += 1
        for j, i in enumerate(ids):
            rate[i].append(n[i] / frames)
            side[i].append(float(model.fx * pad.model.markers[j].side_m / h))
    rng_m = {}
    for i in ids:
        ok = [h for h, r in zip(RANGE_HEIGHTS, rate[i]) if r >= 0.5]
        rng_m[str(i)] = float(max(ok)) if ok else None
    return {"heights_m": RANGE_HEIGHTS.tolist(), "rate": {str(i): rate[i] for i in ids},
            "side_px": {str(i): side[i] for i in ids}, "range_m": rng_m, "frames_per_height": frames,
            "camera": f"{model.width}×{model.height}, fx {model.fx:.0f} px"}


def _gps_descent_time(summary: dict) -> float | None:
    t0 = next((tr["t"] for tr in summary["transitions"] if tr["to"] == "descend"), None)
    td = summary.get("landing_time_s")
    return None if t0 is None or td is None else td - t0


def _stats(records, key: str) -> dict:
    rows = [r.summary for r in records]
    errs = [s["touchdown_error_m"] for s in rows if s["outcome"] == "landed" and s["touchdown_error_m"] is not None]
    if key == "gps_only":
        times = [_gps_descent_time(s) for s in rows]
        errs = [s["touchdown_error_m"] for s in rows if s["touchdown_error_m"] is not None]
    else:
        times = [s.get("landing_time_from_detection_s") for s in rows if s["outcome"] == "landed"]
    times = [t for t in times if t is not None]
    f = lambda v: None if not v else float(np.mean(v))  # noqa: E731
    outcomes: dict[str, int] = {}
    for s in rows:
        outcomes[s["outcome"]] = outcomes.get(s["outcome"], 0) + 1
    return {
        "trials": len(rows), "seeds": [s["seed"] for s in rows], "outcomes": outcomes,
        "error_mean_m": f(errs), "error_min_m": float(min(errs)) if errs else None,
        "error_max_m": float(max(errs)) if errs else None,
        "landing_time_mean_s": f(times), "landing_time_max_s": float(max(times)) if times else None,
        # on the marker: landed on the pad by the protocol itself, not by the GPS landing its abort falls back to
        # (begun just above the pad, that landing touches down on the pad square too)
        "on_marker_fraction": sum(s["outcome"] == "landed" and not _aborted(s) for s in rows) / len(rows) if rows else None,
        "protocol_aborts": sum(_aborted(s) for s in rows),
        "abort_reasons": [s.get("abort_reason") for s in rows if s["outcome"] == "aborted"],
        "trials_aborted_by_the_protocol": [s["seed"] for s in rows if _aborted(s)],
        # how often the protocol lost every marker (a SEARCH entered for "no marker in view"), per trial
        "marker_losses_mean": float(np.mean([_losses(s) for s in rows])) if rows else None,
        "marker_losses_max": max((_losses(s) for s in rows), default=None),
    }


def _aborted(summary: dict) -> bool:
    """The protocol gave up (AbortLanding(): no marker for the timeout), whatever the touchdown after it."""
    return any(tr["to"] == "abort" for tr in summary["transitions"])


def _losses(summary: dict) -> int:
    """Times a trial's protocol saw no marker and went to SEARCH (loiter or recovery climb)."""
    return sum(tr["to"] == "search" and "no marker" in tr.get("reason", "") for tr in summary["transitions"])


def _wind_variant(out: Path, speed: float) -> Path:
    """`aruco-landing-static` with a mean wind of ``speed`` m/s (direction of the built-ins' light wind) and
    moderate turbulence, written to ``out/scenarios``."""
    text = (BUILTIN_DIR / "aruco-landing-static.toml").read_text()
    d = np.array([1.0, 1.5]) / math.hypot(1.0, 1.5) * speed
    text = text.replace("velocity_ned_mps = [1.0, 1.5, 0.0]", f"velocity_ned_mps = [{d[0]:.3f}, {d[1]:.3f}, 0.0]")
    text = text.replace("severity = 1", "severity = 3").replace('name = "aruco-landing-static"',
                                                                 f'name = "aruco-landing-static-wind{speed:g}"')
    p = out / "scenarios" / f"aruco-landing-static-wind{speed:g}.toml"
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text)
    return p


def _gps_on_aruco(out: Path) -> Path:
    """`gps-landing` with the ArUco pad as its target (written to ``out/scenarios``): the same baseline, scored
    against the pad the algorithms land on."""
    text = (BUILTIN_DIR / "gps-landing.toml").read_text().replace('file = "led_default"', 'file = "aruco_default"')
    p = out / "scenarios" / "gps-landing-aruco.toml"
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text)
    return p


def _traced(name: str, seed: int) -> dict:
    """One trial with its trace, marker sightings per frame and the β log (for the figures)."""
    sc = load_scenario(name, seed=seed)
    tr = Trial(sc)
    res = tr.run()
    g = tr.guidance
    return {"summary": res.summary.to_dict(), "t": res.trace.t.copy(), "p_true": res.trace.p_true.copy(),
            "frames": list(tr.vstats.aruco_frames), "beta": list(getattr(g, "beta_log", [])),
            "switches": list(getattr(g, "switches", [])), "first_seen": dict(tr.vstats.first_seen_by_id)}


def _dropped_runs(frames: list[tuple[float, tuple[int, ...]]], marker: int) -> tuple[np.ndarray, np.ndarray]:
    """(t, consecutive frames so far without ``marker``) per frame: the paper's Fig. 9."""
    t, run, k = [], [], 0
    for ti, ids in frames:
        k = 0 if marker in ids else k + 1
        t.append(ti)
        run.append(k)
    return np.array(t), np.array(run)


def _plots(out: Path, rng: dict, traced: dict[str, dict], pads: list[PlacedPad]) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    fig, ax = plt.subplots(figsize=(6, 4))
    for i, r in rng["rate"].items():
        side = [m.side_m for m in pads[0].model.markers if str(m.id) == i][0]
        ax.plot(rng["heights_m"], r, "o-", label=f"id {i} ({side * 100:.0f} cm)")
    ax.axvline(30.0, color="grey", ls=":", label="paper: large up to 30 m")
    ax.axvline(12.0, color="grey", ls="--", label="paper: small too small ~12 m")
    ax.set_xlabel("height (m)")
    ax.set_ylabel("detection rate")
    ax.set_title(f"detection range per marker ({rng['camera']})")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "detection_range.png", dpi=120)
    plt.close(fig)
    files.append("detection_range.png")

    fig, axs = plt.subplots(1, 2, figsize=(11, 4))
    for key, tr in traced.items():
        p = tr["p_true"]
        axs[0].plot(p[:, 1], p[:, 0], label=key)
        axs[1].plot(tr["t"], -p[:, 2], label=key)
    axs[0].set_xlabel("east (m)")
    axs[0].set_ylabel("north (m)")
    axs[0].set_aspect("equal", adjustable="datalim")
    axs[0].set_title("ground track")
    axs[1].set_xlabel("t (s)")
    axs[1].set_ylabel("height (m)")
    axs[1].set_title("height (the paper's Fig. 10)")
    for a in axs:
        a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "trajectories.png", dpi=120)
    plt.close(fig)
    files.append("trajectories.png")

    fig, axs = plt.subplots(len(traced), 1, figsize=(8, 3 * len(traced)), squeeze=False)
    for ax, (key, tr) in zip(axs[:, 0], traced.items()):
        t0 = min(tr["first_seen"].values()) if tr["first_seen"] else 0.0
        for mid in sorted({int(k) for k in tr["first_seen"]}):
            t, run = _dropped_runs(tr["frames"], mid)
            ax.plot(t - t0, run, label=f"id {mid}")
        ax.set_title(f"{key}: consecutive frames without each marker (the paper's Fig. 9)")
        ax.set_xlabel("t from the first detection (s)")
        ax.set_ylabel("frames")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "detections.png", dpi=120)
    plt.close(fig)
    files.append("detections.png")
    return files


def run_aruco_paper(out: Path, seeds: int = 10, seed0: int = 1000, workers: int | None = None,
                    wind_speeds: tuple[float, ...] = (0.0, 4.0, 8.0, 12.0), wind_seeds: int = 3,
                    progress: Progress | None = None) -> dict:
    """Run the study and write ``out/report.json``, ``out/report.md`` and the PNGs; returns the report."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    say = progress or (lambda msg, frac: None)
    say("detection range sweep", 0.0)
    rng = detection_range()
    say(f"{seeds} trials each: GPS only, Algorithm 1, Algorithm 2", 0.1)
    names = {**SCENARIOS, "gps_only": str(_gps_on_aruco(out))}
    recs = run_campaign(list(names.values()), seeds, seed0, workers)
    report: dict = {key: {**_stats(recs[name], key), "scenario": SCENARIOS[key], "paper": PAPER[key]}
                    for key, name in names.items()}
    say(f"wind sweep of Algorithm 1 ({len(wind_speeds)} speeds × {wind_seeds} seeds)", 0.5)
    paths = [_wind_variant(out, v) for v in wind_speeds]
    wrec = run_campaign([str(p) for p in paths], wind_seeds, seed0, workers)
    report["wind_sweep_algorithm_1"] = [
        {"wind_mps": v, **{k: s[k] for k in ("on_marker_fraction", "protocol_aborts", "error_mean_m",
                                            "landing_time_mean_s", "outcomes", "abort_reasons", "marker_losses_mean",
                                            "marker_losses_max")}}
        for v, p in zip(wind_speeds, paths) for s in [_stats(wrec[str(p)], "algorithm_1")]]
    report["detection_range"] = {**rng, "paper_m": PAPER["detection_range_m"]}
    say("traced trials for the figures", 0.8)
    traced = {"algorithm_1": _traced("aruco-landing-static", seed0), "algorithm_2": _traced("aruco-landing", seed0)}
    report["traced"] = {k: {"seed": seed0, "outcome": v["summary"]["outcome"], "switches": v["switches"][:50],
                            "marker_switches": len(v["switches"])} for k, v in traced.items()}
    sc = load_scenario("aruco-landing")
    report["figures"] = _plots(out, rng, traced, [p for p, _ in load_pads(sc)])
    report["command"] = (f"landsim reproduce aruco-paper --out {out} --seeds {seeds} --seed0 {seed0}")
    (out / "report.json").write_text(json.dumps(report, indent=2, default=float) + "\n")
    (out / "report.md").write_text(report_md(report))
    say("done", 1.0)
    return report


def _f(v, nd: int = 2, unit: str = "") -> str:  # noqa: ANN001
    return "—" if v is None else f"{v:.{nd}f}{unit}"


def report_md(r: dict) -> str:
    """The Markdown report: landsim beside the paper, and why they differ."""
    L = ["# The ArUco paper reproduced (landsim)", "", f"Command: `{r['command']}`", ""]
    L += ["| what | landsim error mean / max (m) | paper | landing time mean (s) | paper | on the marker | paper |",
          "|---|---|---|---|---|---|---|"]
    names = {"gps_only": "GPS only", "algorithm_1": "Algorithm 1 (static)", "algorithm_2": "Algorithm 2 (adaptive)"}
    for k, nm in names.items():
        s, p = r[k], r[k]["paper"]
        L.append(f"| {nm} ({s['trials']} seeds) | {_f(s['error_mean_m'])} / {_f(s['error_max_m'])} | "
                 f"{_f(p['error_mean_m'])} / {_f(p.get('error_max_m'))} | {_f(s['landing_time_mean_s'], 1)} | "
                 f"{_f(p['landing_time_mean_s'], 1)} | {_f(s['on_marker_fraction'], 2)} | {_f(p['on_marker_fraction'], 2)} |")
    L += ["", "Outcomes: " + "; ".join(f"{names[k]} {r[k]['outcomes']}" for k in names), "",
          "Protocol aborts (no marker for 30 s, then the GPS landing; not on the marker even when that landing "
          "touches the pad square): " + "; ".join(f"{names[k]} {r[k].get('protocol_aborts', 0)}" for k in names
                                                  if k != "gps_only"), ""]
    d = r["detection_range"]
    L += ["## Detection range per marker", "",
          f"Rendered frames ({d['camera']}), the whole frame searched by `cv2.aruco.ArucoDetector`, "
          f"{d['frames_per_height']} frames per height; range = the largest height found in at least half of them.", "",
          "| marker | landsim range (m) | paper (m) |", "|---|---|---|"]
    for i, v in d["range_m"].items():
        L.append(f"| id {i} | {_f(v, 0)} | {d['paper_m'].get(i)} |")
    L += ["", "![detection range](detection_range.png)", "", "## Algorithm 1 in wind", "",
          "| mean wind (m/s) | on the marker | error mean (m) | landing time mean (s) | markers lost (mean / max per trial) | outcomes |",
          "|---|---|---|---|---|---|"]
    for w in r["wind_sweep_algorithm_1"]:
        L.append(f"| {w['wind_mps']:g} | {_f(w['on_marker_fraction'])} | {_f(w['error_mean_m'])} | "
                 f"{_f(w['landing_time_mean_s'], 1)} | {_f(w.get('marker_losses_mean'), 1)} / {w.get('marker_losses_max')} | "
                 f"{w['outcomes']}, protocol aborts {w.get('protocol_aborts', 0)} |")
    L += ["", "![trajectories](trajectories.png)", "", "![detections over time](detections.png)", "",
          "## Why the figures differ", "", WHY, ""]
    return "\n".join(L)


WHY = """\
- **Flights.** The paper's are ten real flights of a hexacopter on a Pixhawk, with the wind of the day; landsim's are
  seeded JSBSim trials of the quad_x airframe with a modelled GPS (white noise and a 0.6 m Gauss–Markov drift), light
  wind (1.8 m/s) and light turbulence. The GPS-only errors come from that drift model, which was set to the paper's
  0.5–1.5 m spread; its landing time is the descent from 20 m at the GPS landing's 1 m/s (the paper's 27–30 s
  include ArduCopter's slower final metres).
- **Stick to speed.** The paper gives percentages of stick; landsim reads them as ArduCopter LOITER does (12.5 m/s
  and 2.5 m/s at full stick). Algorithm 1's 10 % descent is then 0.25 m/s (the paper: 0.1 m/s in Table 3, 0.3 m/s
  "without the malfunction cases"), and its 5 % moves 0.6 m/s.
- **Algorithm 1's landing time** in the paper (162 s) is dominated by its malfunction: the small marker was
  detected only intermittently between seconds 22 and 35 of Fig. 9, and the highest-id rule switched back and forth.
  landsim's renderer and detector reproduce the flicker near the small marker's range limit (the `detections.png`
  runs), but not the paper's camera's exact behaviour, so the time differs.
- **Algorithm 1's failures are reproduced, but not as a wind effect.** The paper says 3 of 10 Algorithm 1 flights
  "drifted off the marker" and stopped after 30 s without it. landsim's Algorithm 1 does exactly that in some
  trials: in the last decimetres above the small marker (β just over α = 10°, so a 5 % move starts), the marker
  leaves the view, which there is a few tens of centimetres wide; the loiter holds the GPS/INS position where it was
  lost, nothing brings the marker back, and after 30 s the abort lands on GPS from there (touchdown 1–2 s later,
  13–17 cm from the marker: on the pad square, so the scorer says "landed"; this report counts it as a protocol abort, not on the
  marker). It happened in the built-in's light air (`aruco-landing-static`: 1.8 m/s, light turbulence) and at 0 m/s
  mean wind with moderate turbulence (the sweep), so the mean wind is not the cause; the sweep's table gives the aborts at each speed. Losses of every marker for a
  frame or two are frequent anyway (16–21 per Algorithm 1 trial, 20–30 per Algorithm 2 trial, median 0.2 s) and end
  at once; only the one near the ground lasts, because there the loiter holds the vehicle exactly where the marker
  left the view. Algorithm 2 climbs 1 m on a loss, sees the marker again, and never aborted.
- **At 12 m/s** the protocol never starts: the GPS approach does not settle within the arrival radius of the
  surveyed pad in that wind, and the trial times out in the approach phase. That is the approach's limit (the
  flight controller's, in that wind), not Algorithm 1's.
- **Algorithm 2** follows the marker by the text; its recovery climb and descent schedule are the paper's. Its time
  counts from the first detection of the large marker (seen first in every trial), as the paper's.
- **Altitude.** landsim has no barometer: the navigation height is GPS-aided and drifts by ~1 m, so the algorithms
  take the followed marker's range as the altitude while a marker is in view (docs/aruco_landing.md).
"""
