"""`landsim`: the command line.

Exit status: 0 when the command ran (whatever a trial's outcome), 2 for bad input (a clear message, never a
traceback), 1 for an internal fault (the traceback goes to stderr and, for `run`, to DIR/error.log), 130 on Ctrl-C.
"""
from __future__ import annotations

import argparse
import functools
import json
import os
import signal
import sys
import traceback
from pathlib import Path

from landsim.core.errors import ConfigError, one_line, show
from landsim.core.jsonout import write_json

EXIT_OK, EXIT_FAULT, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


class _Parser(argparse.ArgumentParser):
    """argparse with the house message format; it already exits 2 on bad arguments."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.print_usage(sys.stderr)
        # one_line: the message quotes the user's arguments, which may hold control characters
        self.exit(EXIT_BAD_INPUT, f"landsim: error: {one_line(message)}. See `{self.prog} --help`.\n")


@functools.lru_cache(maxsize=1)  # built once per process: argparse's set-up is most of a refused command's time
def _parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="landsim",
        description="Closed-loop simulator for precision landing of multirotors on marked landing pads.",
        epilog="Run `landsim COMMAND --help` for a command's options. Docs: README.md and docs/.",
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=_Parser)

    r = sub.add_parser("run", help="fly one trial and write DIR/summary.json (and DIR/trial.rrd)",
                       description="Fly one trial of a scenario and write its summary, recording and plots.")
    r.add_argument("scenario", metavar="SCENARIO", help="a scenario TOML path or a built-in name (see `landsim scenarios`)")
    r.add_argument("--seed", type=_seed, help="override the scenario's seed (0 to 2⁶³−1)")
    r.add_argument("--out", type=_path, metavar="DIR", help="output directory, new or empty (default: "
                   "runs/<scenario>-seed<N>)")
    r.add_argument("--overwrite", action="store_true", help="replace the earlier run's files in DIR (only files "
                   "landsim writes; they are removed before the trial starts)")
    r.add_argument("--no-rrd", action="store_true", help="do not write DIR/trial.rrd")
    r.add_argument("--viewer", action="store_true", help="stream the trial live to a spawned Rerun viewer")
    r.add_argument("--plots", action="store_true", help="write PNG plots to DIR")
    r.add_argument("--quiet", action="store_true", help="no progress bar and no summary table")
    _mavlink_args(r)

    sub.add_parser("scenarios", help="list the built-in scenarios, one line each",
                   description="List the built-in scenarios.")

    t = sub.add_parser("tune", help="design and print each control loop's gains, margins and step metrics",
                       description="Design the cascaded controller's gains on the linearised hover model (python-control) "
                       "from the [control] design knobs (crossovers, their ratios, the margins aimed for, explicit "
                       "gains) and print each loop's gains, gain and phase margins and closed-loop step metrics.")
    t.add_argument("airframe", metavar="AIRFRAME", help="airframe name (quad_x, hexa_x)")
    t.add_argument("--scenario", metavar="FILE", help="take [control] and the IMU rate from this scenario (a TOML path "
                   "or a built-in name; default: the [control] defaults)")
    t.add_argument("--rate", type=float, help="inner-loop (IMU) rate in Hz (default: the scenario's, or 200)")
    t.add_argument("--plots", type=Path, metavar="DIR", help="write a Bode and a step-response PNG per loop to DIR")

    b = sub.add_parser("bench", help="speed and accuracy benchmarks, measured side by side",
                       description="Run the benchmarks: bare JSBSim against the whole gps-landing trial, and the "
                       "sections of the other subsystems. Prints each figure with its target.")
    b.add_argument("--json", type=_path, metavar="PATH", help="also write the rows as JSON to PATH")
    b.add_argument("--quick", action="store_true", help="fewer repeats (a smoke run; figures are noisier)")
    b.add_argument("--profile", action="store_true", help="print a cProfile breakdown of one gps-landing trial")

    c = sub.add_parser("campaign", help="many seeded trials of several scenarios on a dask cluster, with landing statistics",
                       description="Run N seeded trials of each scenario on dask.distributed (a local cluster of worker "
                       "processes, or --scheduler) and print success rate, touchdown error (mean, p95, max), landing "
                       "time, wrong-pad landings and estimator accuracy. Each trial's row is appended to "
                       "DIR/trials.jsonl as it finishes; --resume runs only the trials missing there.")
    c.add_argument("scenarios", nargs="*", metavar="SCENARIO", default=["led-landing-wind", "gps-landing"],
                   help="scenario names or TOML paths (default: led-landing-wind gps-landing)")
    c.add_argument("--trials", type=_count, default=100, help=f"trials per scenario (default 100, at most {MAX_COUNT})")
    c.add_argument("--seed0", type=_seed, default=1000, help="first seed (default 1000)")
    _cluster_args(c)
    c.add_argument("--json", type=_path, metavar="PATH", help="also write the statistics and the trials as JSON to PATH")

    sw = sub.add_parser("sweep", help="a grid of scenario settings, the same seeds at every point, with statistics",
                        description="Run N seeded trials at every point of a grid over scenario keys (the same seeds at "
                        "every point: common random numbers) and print per point the success rate, touchdown error "
                        "mean and p95, landing time and NEES in band; writes DIR/sweep.json, DIR/sweep.csv and PNG "
                        "plots (each metric against the parameter; heat maps for two parameters).")
    sw.add_argument("scenario", metavar="SCENARIO", help="a scenario TOML path or a built-in name")
    sw.add_argument("--set", dest="sets", action="append", required=True, metavar="KEY=V1,V2,…",
                    help="a dotted scenario key and its values, as in the TOML file (guidance.v3_pct=40,60; "
                    "camera.latency_s=0.02,0.05,0.1; control.w_rate=16,24,32); repeat for a grid")
    sw.add_argument("--trials", type=_count, default=20, help=f"trials per grid point (default 20, at most {MAX_COUNT})")
    sw.add_argument("--seed0", type=_seed, default=1000, help="first seed (default 1000)")
    _cluster_args(sw)
    sw.add_argument("--json", type=_path, metavar="PATH", help="also write the per-point statistics as JSON to PATH")

    rp = sub.add_parser("reproduce", help="reproduce a paper's study (led-paper, aruco-paper)",
                        description="Reproduce a paper's study and write a report: led-paper (the LED paper's "
                        "simulation study in kinematic mode) or aruco-paper (the ArUco paper's flights closed loop: "
                        "detection range, GPS only, Algorithms 1 and 2, Algorithm 1 in a wind sweep).")
    rp.add_argument("study", choices=["led-paper", "aruco-paper"], help="the study")
    rp.add_argument("--out", type=_path, metavar="DIR", help="output directory, new or empty (default: runs/<study>)")
    rp.add_argument("--overwrite", action="store_true", help="replace the earlier report's files in DIR")
    rp.add_argument("--seeds", type=_count, default=10, help="aruco-paper: seeded trials per algorithm (default 10)")
    rp.add_argument("--seed0", type=_seed, default=1000, help="aruco-paper: first seed (default 1000)")
    rp.add_argument("--seed", type=_seed, default=0, help="seed of the noise (default 0)")
    rp.add_argument("--frames", type=_count, default=2000,
                    help=f"noisy frames per slant range (default 2000, at most {MAX_COUNT})")
    rp.add_argument("--workers", type=_workers, help=f"worker processes (default: one per core; at most {MAX_WORKERS})")

    rv = sub.add_parser("replay", help="open a recording (.rrd) in the Rerun viewer",
                        description="Open a trial recording in the Rerun viewer.")
    rv.add_argument("file", type=_path, metavar="FILE", help="an .rrd file written by `landsim run`")
    return p


def _cluster_args(p: argparse.ArgumentParser) -> None:
    """The options shared by `campaign` and `sweep`: where the trials run and where their rows go."""
    p.add_argument("--workers", type=_workers, help="local worker processes (default: one per core; at most one per "
                   "core and one per trial)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="run on this existing dask cluster (`dask scheduler`, "
                   "`dask worker`) instead of a local one")
    p.add_argument("--out", type=Path, metavar="DIR", help="output directory: trials.jsonl (one row per trial, appended "
                   "as each finishes), trials.csv, the statistics and plots (default runs/<command>-<scenario>)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--resume", action="store_true", help="keep the trials already in DIR/trials.jsonl, run the rest")
    g.add_argument("--overwrite", action="store_true", help="replace the trials already in DIR")


def _mavlink_args(r: argparse.ArgumentParser) -> None:
    """`landsim run`'s MAVLink options (docs/mavlink.md)."""
    g = r.add_argument_group("MAVLink", "telemetry to a ground station, offboard control from a companion program")
    g.add_argument("--mavlink", metavar="URL", help="speak MAVLink 2 on udpout:HOST:PORT, udpin:HOST:PORT, tcpin:HOST:PORT "
                   "or tcp:HOST:PORT (HOST defaults to 127.0.0.1; binding another address prints a warning)")
    g.add_argument("--mavlink-key", type=Path, metavar="FILE", help="sign with the key in FILE (64 hex digits or a "
                   "passphrase) and refuse unsigned or wrongly signed commands")
    g.add_argument("--realtime", type=float, default=1.0, metavar="FACTOR",
                   help="with a peer attached, pace the trial at FACTOR × wall time (default 1; no peer: as fast as it can)")
    lk = g.add_mutually_exclusive_group()
    lk.add_argument("--lockstep", dest="lockstep", action="store_true", default=None,
                    help="wait for the peer's reply at every guidance tick (deterministic offboard trials)")
    lk.add_argument("--no-lockstep", dest="lockstep", action="store_false", help="never wait for the peer's reply")
    g.add_argument("--landing-target", choices=["position", "angle"],
                   help="LANDING_TARGET in PX4's position form or ArduPilot's angle form (default: the scenario's [mavlink])")
    g.add_argument("--mavlink-wait", type=float, default=30.0, metavar="S",
                   help="offboard or lockstep: wait up to S seconds for the peer before the clock starts (default 30)")
    g.add_argument("--no-tlog", action="store_true", help="do not write DIR/trial.tlog")


def _nonneg_int(s: str) -> int:
    try:
        v = int(s) if len(s) <= 40 else None  # int() of a 5000-digit string raises, and needs no help to
    except ValueError:
        v = None
    if v is None:
        raise argparse.ArgumentTypeError(f"must be a whole number, got {show(s)}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be 0 or more, got {v}")
    return v


def _pos_int(s: str) -> int:
    v = _nonneg_int(s)
    if v == 0:
        raise argparse.ArgumentTypeError("must be at least 1")
    return v


#: Largest seed: seeds are documented as 0 to 2⁶³−1 (`[scenario] seed`).
MAX_SEED = 2**63 - 1
#: Most trials per scenario, or frames per range, one command runs.
MAX_COUNT = 100_000


def _seed(s: str) -> int:
    v = _nonneg_int(s)
    if v > MAX_SEED:
        raise argparse.ArgumentTypeError(f"must be at most 2⁶³−1 = {MAX_SEED}, got {v}")
    return v


def _count(s: str) -> int:
    v = _pos_int(s)
    if v > MAX_COUNT:
        raise argparse.ArgumentTypeError(f"must be at most {MAX_COUNT}, got {v}")
    return v


#: Most worker processes a campaign may ask for: each is a whole Python with JSBSim; more than a few per core only
#: thrash (and 1,000 once forked 1,000 processes for 2 trials).
MAX_WORKERS = 64


def _workers(s: str) -> int:
    v = _pos_int(s)
    if v > MAX_WORKERS:
        raise argparse.ArgumentTypeError(f"must be at most {MAX_WORKERS} (one per core is the default), got {v}")
    return v


def _path(s: str) -> Path:
    if not s or not s.isprintable():
        raise argparse.ArgumentTypeError(f"must be a path without control characters, got {show(s)}")
    return Path(s)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the `landsim` command."""
    args = _parser().parse_args(argv)
    try:
        return {
            "run": _cmd_run,
            "scenarios": _cmd_scenarios,
            "tune": _cmd_tune,
            "bench": _cmd_bench,
            "reproduce": _cmd_reproduce,
            "campaign": _cmd_campaign,
            "sweep": _cmd_sweep,
            "replay": _cmd_replay,
        }[args.command](args)
    except ConfigError as e:
        print(f"landsim: error: {e}", file=sys.stderr)  # ConfigError keeps its message to one printable line
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("landsim: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


# -- run ---------------------------------------------------------------------------------------------------------------
def _cmd_run(args: argparse.Namespace) -> int:
    from rich.console import Console

    from landsim.scenarios.loader import load_scenario

    from landsim.sim.output_dir import claim_out_dir

    sc = load_scenario(args.scenario, seed=args.seed)  # ConfigError → status 2, before anything is written
    # The name is checked to be a plain file name (`NAME_RE`), so the default stays inside runs/.
    out: Path = args.out or Path("runs") / f"{sc.scenario.name}-seed{sc.scenario.seed}"
    claim_out_dir(out, overwrite=args.overwrite)  # before any work: a new, empty or overwritten, writable DIR
    console = Console(stderr=True)
    show = not args.quiet and console.is_terminal
    # A batch runner stops a trial with SIGTERM: treat it as Ctrl-C, so the recording is closed complete.
    signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        result = _fly(sc, out, args, console, show)
    except KeyboardInterrupt:
        console.print(f"[yellow]interrupted[/]; the recording so far is in {out}")
        return EXIT_INTERRUPTED
    except ConfigError:
        raise
    except Exception:
        tb = traceback.format_exc()
        (out / "error.log").write_text(tb)
        print(tb, file=sys.stderr)
        print(f"landsim: internal fault while flying '{sc.scenario.name}'; traceback in {out / 'error.log'}", file=sys.stderr)
        return EXIT_FAULT
    summary = result.summary.to_dict()
    write_json(out / "summary.json", summary)
    if summary["outcome"] == "fault":  # a non-finite state: an internal fault, never a landing outcome
        (out / "error.log").write_text(f"internal fault: {summary['fault']}\n")
        print(f"landsim: internal fault while flying '{sc.scenario.name}': {summary['fault']}; see {out / 'error.log'}",
              file=sys.stderr)
        return EXIT_FAULT
    if args.plots:
        from landsim.sim.outputs import write_trial_plots

        write_trial_plots(out, sc, result)
    if not args.quiet:
        _print_summary(summary, out)
    return EXIT_OK


def _raise_interrupt(signum: int, frame) -> None:  # noqa: ANN001
    raise KeyboardInterrupt


def _fly(sc, out: Path, args: argparse.Namespace, console, show: bool):  # noqa: ANN001, ANN202
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from landsim.sim.loop import Trial
    from landsim.sim.outputs import open_recorder

    from landsim.mavlink.run import open_link

    with open_recorder(sc, out, rrd=not args.no_rrd, viewer=args.viewer) as rec, open_link(
            sc, out, url=args.mavlink, key_file=args.mavlink_key, realtime=args.realtime, lockstep=args.lockstep,
            landing_target=args.landing_target, wait_s=args.mavlink_wait, tlog=not args.no_tlog) as link:
        trial = Trial(sc, rec, link)
        if link is not None and link.transport is not None and (link.opts.lockstep or sc.guidance.mode == "offboard"):
            link.wait_for_peer(lambda msg: print(f"landsim: {msg}", file=sys.stderr, flush=True))
        if not show:
            result = trial.run()
        else:
            with Progress(TextColumn(f"[bold]{sc.scenario.name}[/] seed {sc.scenario.seed}"), BarColumn(),
                          TextColumn("{task.completed:.1f}/{task.total:.0f} s sim"), TimeElapsedColumn(),
                          console=console, transient=True) as prog:
                task = prog.add_task("fly", total=sc.scenario.duration_s)
                result = trial.run(lambda t, _total: prog.update(task, completed=t))
        if link is not None and link.transport is not None:
            (out / "mavlink.json").write_text(json.dumps(link.stats(), indent=2) + "\n")
        return result


def _print_summary(s: dict, out: Path) -> None:
    from rich.console import Console
    from rich.table import Table

    def f(v, unit="", nd=3):  # noqa: ANN001, ANN202
        return "—" if v is None else (f"{v:.{nd}f}{unit}" if isinstance(v, float) else str(v))

    t = Table(title=f"{s['scenario']} (seed {s['seed']}, {s['airframe']})", show_header=False)
    t.add_row("outcome", f"[bold]{s['outcome']}[/]")
    t.add_row("touchdown error", f(s["touchdown_error_m"], " m"))
    t.add_row("touchdown speed", f(s["touchdown_speed_mps"], " m/s"))
    t.add_row("landed pad / target", f"{f(s['landed_pad'])} / {f(s['target_pad'])}")
    t.add_row("landing time", f(s["landing_time_s"], " s", 1))
    if s.get("hold_error_max_m") is not None:
        t.add_row("hold error max", f(s["hold_error_max_m"], " m"))
    if s.get("first_detection_s") is not None or s.get("nav_error_rms_m"):
        t.add_row("first detection / identified", f"{f(s['first_detection_s'], ' s', 1)} / {f(s['identified_s'], ' s', 1)}"
                  f" ({f(s['identification_latency_frames'])} frames)")
        t.add_row("landing time from detection", f(s["landing_time_from_detection_s"], " s", 1))
        nav = s.get("nav_error_rms_m") or {}
        t.add_row("estimator RMS by height", ", ".join(f"{k}: {f(v, ' m')}" for k, v in nav.items()))
        t.add_row("validity flag held", f(s["time_valid_s"], " s", 1))
        t.add_row("vision poses / marker-bearing updates", f"{f(s.get('vision_poses'))} / {f(s.get('bearing_updates'))}")
    for fl in s.get("injected_faults") or []:  # docs/faults.md
        when = "never started" if fl["start_s"] is None else f"from {fl['start_s']:.1f} s" + (
            "" if fl["end_s"] is None else f" to {fl['end_s']:.1f} s")
        t.add_row(f"fault {fl['kind']}[{fl['index']}]", when + "".join(f", {k} {v}" for k, v in fl["effects"].items()))
    t.add_row("sim time", f(s["sim_time_s"], " s", 1))
    t.add_row("wall time", f(s["wall_time_s"], " s", 2))
    t.add_row("real-time factor", f(s["realtime_factor"], "×", 0))
    for tr in s["transitions"][1:]:
        t.add_row(f"t = {tr['t']:.1f} s", f"{tr['from']} → {tr['to']}: {tr['reason']}")
    t.add_row("written", str(out))
    Console(width=max(100, Console().width)).print(t)


# -- other commands ------------------------------------------------------------------------------------------------------
def _cmd_scenarios(args: argparse.Namespace) -> int:
    from landsim.scenarios.loader import builtin_descriptions

    rows = builtin_descriptions()
    w = max(len(n) for n, _ in rows)
    for name, desc in rows:
        print(f"{name:<{w}}  {desc}")
    return EXIT_OK


def _cmd_tune(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from landsim.airframes.airframe import load_airframe
    from landsim.controller.config import ControlConfig
    from landsim.controller.tuning import design_for, with_step_metrics

    load_airframe(args.airframe)  # ConfigError for an unknown name
    cfg, rate = ControlConfig(), 200.0
    if args.scenario is not None:
        from landsim.scenarios.loader import load_scenario

        sc = load_scenario(args.scenario)
        cfg, rate = sc.control, sc.imu.rate_hz
    rate = rate if args.rate is None else args.rate
    if not 50.0 <= rate <= 2000.0:
        raise ConfigError(f"--rate must be from 50 to 2000 Hz, got {rate}.", field="--rate")
    if args.plots is not None:
        try:
            args.plots.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise ConfigError(f"cannot create the directory: {e.strerror}. Pass a writable --plots DIR.",
                              path=str(args.plots)) from None
    d = with_step_metrics(design_for(cfg, args.airframe, rate))
    gm_min, pm_min = d.targets
    t = Table(title=f"{args.airframe}: loop-shaping design at {rate:g} Hz (targets GM ≥ {gm_min:g} dB, PM ≥ {pm_min:g}°)")
    for col in ("loop", "Kp", "Ki", "Kd", "ω_c rad/s", "asked", "GM dB", "PM °", "rise s", "overshoot %", "settle s"):
        t.add_column(col, justify="right" if col != "loop" else "left")
    for lp in d.loops:
        bad = lambda ok: "" if ok else "[red]"  # noqa: E731
        asked = "given gains" if lp.explicit else ("" if abs(lp.crossover - lp.crossover_asked) < 1e-9 * lp.crossover_asked
                                                   else f"{lp.crossover_asked:.2f}")
        t.add_row(lp.name, f"{lp.kp:.3f}", f"{lp.ki:.3f}", f"{lp.kd:.3f}", f"{lp.crossover:.2f}", asked,
                  f"{bad(lp.gain_margin_db >= gm_min)}{lp.gain_margin_db:.1f}",
                  f"{bad(lp.phase_margin_deg >= pm_min)}{lp.phase_margin_deg:.1f}", f"{lp.rise_time_s:.2f}",
                  f"{lp.overshoot_pct:.1f}", f"{lp.settling_time_s:.2f}")
    Console(width=max(140, Console().width)).print(t)
    if any(abs(lp.crossover - lp.crossover_asked) > 1e-9 * lp.crossover_asked and not lp.explicit for lp in d.loops):
        print("a loop with an 'asked' crossover missed the margin targets there; it is designed at the highest lower "
              "crossover that meets them")
    if args.plots is not None:
        from landsim.sim.tune_plots import write_tune_plots

        paths = write_tune_plots(args.plots, d, args.airframe)
        print(f"wrote {len(paths)} plots (Bode and step response per loop) to {args.plots}")
    return EXIT_OK


def _cmd_bench(args: argparse.Namespace) -> int:
    from landsim.sim.output_dir import check_out_file
    from landsim.studies.bench import print_rows, profile_core, rows_to_json, run_all

    if args.json:
        check_out_file(args.json, "--json")  # before the benchmarks, not after them
    rows = run_all(quick=args.quick)
    print_rows(rows)
    if args.json:
        write_json(args.json, rows_to_json(rows))
    if args.profile:
        print(profile_core())
    return EXIT_OK


def _run_rows(args: argparse.Namespace, jobs, out: Path):  # noqa: ANN001, ANN202
    """Run the jobs with a progress bar, each row appended to out/trials.jsonl as it finishes; the rows."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    from landsim.sim.campaign import RowLog, check_cluster_args, local_workers, run_jobs

    check_cluster_args(args.scheduler, args.workers)
    log = RowLog(out, args.resume, args.overwrite)
    console = Console(stderr=True)
    if args.scheduler is None and args.workers is not None and local_workers(args.workers, len(jobs)) < args.workers:
        console.print(f"--workers {args.workers}: running {local_workers(args.workers, len(jobs))} local workers (at "
                      "most one per core and one per trial)")
    info: dict = {}
    try:
        with Progress(TextColumn("[bold]trials"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                      TimeRemainingColumn(), console=console, transient=True, disable=not console.is_terminal) as prog:
            task = prog.add_task("trials", total=len(jobs))
            rows = run_jobs(jobs, log, args.scheduler, args.workers,
                            progress=lambda done, total: prog.update(task, completed=done), info=info)
        if info.get("ran"):
            print(f"{info['ran']} trials in {info['elapsed_s']:.1f} s on {info['workers']} workers, "
                  f"{info['start_s']:.1f} s of it starting the cluster", file=sys.stderr)
        return rows
    except KeyboardInterrupt:
        print(f"landsim: interrupted; {len(log.rows)} finished trials are in {log.path} (`--resume` runs the rest)",
              file=sys.stderr)
        raise SystemExit(EXIT_INTERRUPTED) from None
    finally:
        log.close()


def _default_out(command: str, scenarios: list[str]) -> Path:
    return Path("runs") / f"{command}-{'+'.join(Path(s).stem for s in scenarios)}"


def _cmd_campaign(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from landsim.sim.campaign import (CSV_FILE, NEES_TRIALS, STATS_FILE, jobs_for, record, stats, to_json, trial_rows,
                                      write_csv, write_json, write_nees_plots)
    from landsim.sim.output_dir import check_out_file

    if args.seed0 + args.trials - 1 > MAX_SEED:
        raise ConfigError(f"the last seed, --seed0 + --trials − 1 = {args.seed0 + args.trials - 1}, is above 2⁶³−1; "
                          "lower --seed0.", field="--seed0")
    jobs = jobs_for(args.scenarios, args.trials, args.seed0)  # every scenario validated before anything starts
    out: Path = args.out or _default_out("campaign", args.scenarios)
    if args.json:
        check_out_file(args.json, "--json")  # before the trials, not after them
    rows = _run_rows(args, jobs, out)
    recs: dict[str, list] = {name: [] for name in args.scenarios}
    for r in rows:
        recs[r["key"]].append(record(r))
    st = [stats(name, r) for name, r in recs.items()]
    t = Table(title=f"campaign: {args.trials} trials per scenario, seeds {args.seed0}…{args.seed0 + args.trials - 1}")
    for col in ("scenario", "landed on target", "wrong pad", "other outcomes", "error mean / p95 / max (m)", "landing time mean / max (s)",
                "from detection mean / max (s)", "nav RMS >20 / 10-20 / <10 m (m)", f"NEES in band ({NEES_TRIALS} trials)"):
        t.add_column(col)
    f = lambda v, nd=3: "—" if v is None else f"{v:.{nd}f}"  # noqa: E731
    for s in st:
        nav = s.nav_rms_m
        other = ", ".join(f"{k} {v}" for k, v in sorted(s.outcomes.items()) if k not in ("landed", "landed_wrong_pad"))
        t.add_row(s.scenario, f"{s.landed_on_target}/{s.trials} ({s.success_rate:.0%})", str(s.wrong_pad), other or "—",
                  f"{f(s.error_mean_m)} / {f(s.error_p95_m)} / {f(s.error_max_m)}",
                  f"{f(s.landing_time_mean_s, 1)} / {f(s.landing_time_max_s, 1)}",
                  f"{f(s.landing_time_from_detection_mean_s, 1)} / {f(s.landing_time_from_detection_max_s, 1)}",
                  " / ".join(f(nav.get(k)) for k in (">20 m", "10-20 m", "<10 m")) if nav else "—",
                  "—" if s.nees_fraction_in_band is None else f"{s.nees_fraction_in_band:.0%}")
    Console(width=max(160, Console().width)).print(t)
    # Every trial that did not land says why (its abort reason, timeout reason or fault).
    for name, rs in recs.items():
        for r in rs:
            s_ = r.summary
            why = s_.get("abort_reason") or s_.get("timeout_reason") or s_.get("fault")
            if s_["outcome"] != "landed":
                print(f"{name} seed {s_['seed']}: {s_['outcome']}" + (f": {why}" if why else ""))
    if len(st) >= 2 and st[0].error_mean_m and st[-1].error_mean_m is not None:
        print(f"mean touchdown error ratio {st[-1].scenario} / {st[0].scenario}: {st[-1].error_mean_m / st[0].error_mean_m:.1f}×")
    doc = {"stats": [to_json(s) for s in st], "trials": trial_rows(recs)}
    write_csv(out / CSV_FILE, doc["trials"])
    write_json(out / STATS_FILE, doc)
    if args.json:
        write_json(args.json, doc)
    plots = write_nees_plots(out, recs)
    print(f"wrote {out / STATS_FILE}, {out / CSV_FILE} and {out / 'trials.jsonl'}"
          + (f"; the NEES over time: {', '.join(p.name for p in plots)}" if plots else ""))
    return EXIT_OK


def _cmd_sweep(args: argparse.Namespace) -> int:
    from landsim.sim.sweep import grid, parse_set, print_table, sweep_jobs, sweep_stats, write_outputs

    axes = [parse_set(s) for s in args.sets]
    points = grid(axes)
    jobs = sweep_jobs(args.scenario, points, args.trials, args.seed0)  # every grid point validated first
    out: Path = args.out or _default_out("sweep", [args.scenario])
    if args.json:
        from landsim.sim.output_dir import check_out_file

        check_out_file(args.json, "--json")
    rows = _run_rows(args, jobs, out)
    st = sweep_stats(points, rows)
    print_table(args.scenario, axes, st, args.trials, args.seed0)
    written = write_outputs(out, axes, st, rows, args.json, args.scenario, args.trials, args.seed0)
    print("wrote " + ", ".join(str(p) for p in written))
    return EXIT_OK


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from landsim.sim.output_dir import claim_out_dir

    args.out = args.out or Path("runs") / args.study
    claim_out_dir(args.out, overwrite=args.overwrite)
    if args.study == "aruco-paper":
        from landsim.studies.aruco_paper import run_aruco_paper

        run_aruco_paper(args.out, seeds=args.seeds, seed0=args.seed0, workers=args.workers,
                        progress=lambda msg, frac: print(f"[{frac:4.0%}] {msg}", file=sys.stderr))
        print(f"wrote {args.out / 'report.md'} and {args.out / 'report.json'}")
        return EXIT_OK
    from landsim.studies.led_paper import run_led_paper

    report = run_led_paper(args.out, seed=args.seed, frames_per_range=args.frames, workers=args.workers,
                           progress=lambda msg, frac: print(f"[{frac:4.0%}] {msg}", file=sys.stderr))
    print(f"wrote {args.out / 'report.md'} and {args.out / 'report.json'}")
    return EXIT_OK if report is not None else EXIT_FAULT


def _cmd_replay(args: argparse.Namespace) -> int:
    from landsim.sim.rrd_read import replay

    return replay(args.file)


if __name__ == "__main__":
    sys.exit(main())
