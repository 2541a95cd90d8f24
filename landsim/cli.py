"""`landsim`: the command line.

Exit status: 0 when the command ran (whatever a trial's outcome), 2 for bad input (a clear message, never a
traceback), 1 for an internal fault (the traceback goes to stderr and, for `run`, to DIR/error.log), 130 on Ctrl-C.
"""
from __future__ import annotations

import argparse
import functools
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

    sub.add_parser("scenarios", help="list the built-in scenarios, one line each",
                   description="List the built-in scenarios.")

    t = sub.add_parser("tune", help="design and print each control loop's gains, margins and step metrics",
                       description="Design the cascaded controller's gains on the linearised hover model (python-control) "
                       "and print each loop's gains, gain and phase margins and closed-loop step metrics.")
    t.add_argument("airframe", metavar="AIRFRAME", help="airframe name (quad_x, hexa_x)")
    t.add_argument("--rate", type=float, default=200.0, help="inner-loop (IMU) rate in Hz (default 200)")

    b = sub.add_parser("bench", help="speed and accuracy benchmarks, measured side by side",
                       description="Run the benchmarks: bare JSBSim against the whole gps-landing trial, and the "
                       "sections of the other subsystems. Prints each figure with its target.")
    b.add_argument("--json", type=_path, metavar="PATH", help="also write the rows as JSON to PATH")
    b.add_argument("--quick", action="store_true", help="fewer repeats (a smoke run; figures are noisier)")
    b.add_argument("--profile", action="store_true", help="print a cProfile breakdown of one gps-landing trial")

    c = sub.add_parser("campaign", help="many seeded trials of several scenarios, with landing statistics",
                       description="Run N seeded trials of each scenario in worker processes and print success rate, "
                       "touchdown error (mean, p95, max), landing time, wrong-pad landings and estimator accuracy.")
    c.add_argument("scenarios", nargs="*", metavar="SCENARIO", default=["led-landing-wind", "gps-landing"],
                   help="scenario names or TOML paths (default: led-landing-wind gps-landing)")
    c.add_argument("--trials", type=_count, default=100, help=f"trials per scenario (default 100, at most {MAX_COUNT})")
    c.add_argument("--seed0", type=_seed, default=1000, help="first seed (default 1000)")
    c.add_argument("--workers", type=_workers, help=f"worker processes (default: one per core; at most {MAX_WORKERS})")
    c.add_argument("--json", type=_path, metavar="PATH", help="also write the statistics as JSON to PATH")

    rp = sub.add_parser("reproduce", help="reproduce a paper's study (led-paper)",
                        description="Reproduce the LED paper's simulation study in kinematic mode and write a report.")
    rp.add_argument("study", choices=["led-paper"], help="the study")
    rp.add_argument("--out", type=_path, default=Path("runs/led-paper"), metavar="DIR",
                    help="output directory, new or empty (default runs/led-paper)")
    rp.add_argument("--overwrite", action="store_true", help="replace the earlier report's files in DIR")
    rp.add_argument("--seed", type=_seed, default=0, help="seed of the noise (default 0)")
    rp.add_argument("--frames", type=_count, default=500,
                    help=f"noisy frames per slant range (default 500, at most {MAX_COUNT})")

    rv = sub.add_parser("replay", help="open a recording (.rrd) in the Rerun viewer",
                        description="Open a trial recording in the Rerun viewer.")
    rv.add_argument("file", type=_path, metavar="FILE", help="an .rrd file written by `landsim run`")
    return p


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

    with open_recorder(sc, out, rrd=not args.no_rrd, viewer=args.viewer) as rec:
        trial = Trial(sc, rec)
        if not show:
            return trial.run()
        with Progress(TextColumn(f"[bold]{sc.scenario.name}[/] seed {sc.scenario.seed}"), BarColumn(),
                      TextColumn("{task.completed:.1f}/{task.total:.0f} s sim"), TimeElapsedColumn(),
                      console=console, transient=True) as prog:
            task = prog.add_task("fly", total=sc.scenario.duration_s)
            return trial.run(lambda t, _total: prog.update(task, completed=t))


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
    from landsim.controller.tuning import design_gains

    load_airframe(args.airframe)  # ConfigError for an unknown name
    if not 50.0 <= args.rate <= 2000.0:
        raise ConfigError(f"--rate must be from 50 to 2000 Hz, got {args.rate}.", field="--rate")
    d = design_gains(args.airframe, args.rate)
    t = Table(title=f"{args.airframe}: loop-shaping design at {args.rate:g} Hz (targets GM ≥ 6 dB, PM ≥ 45°)")
    for col in ("loop", "Kp", "Ki", "Kd", "ω_c rad/s", "GM dB", "PM °", "rise s", "overshoot %", "settle s"):
        t.add_column(col, justify="right" if col != "loop" else "left")
    for lp in d.loops:
        ok = lp.gain_margin_db >= 6 and lp.phase_margin_deg >= 45
        t.add_row(lp.name, f"{lp.kp:.3f}", f"{lp.ki:.3f}", f"{lp.kd:.3f}", f"{lp.crossover:.2f}", f"{lp.gain_margin_db:.1f}",
                  f"{'' if ok else '[red]'}{lp.phase_margin_deg:.1f}", f"{lp.rise_time_s:.2f}", f"{lp.overshoot_pct:.1f}",
                  f"{lp.settling_time_s:.2f}")
    Console(width=max(140, Console().width)).print(t)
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


def _cmd_campaign(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.progress import Progress
    from rich.table import Table

    from landsim.sim.campaign import NEES_TRIALS, run_campaign, stats, to_json, trial_rows
    from landsim.sim.output_dir import check_out_file

    if args.seed0 + args.trials - 1 > MAX_SEED:
        raise ConfigError(f"the last seed, --seed0 + --trials − 1 = {args.seed0 + args.trials - 1}, is above 2⁶³−1; "
                          "lower --seed0.", field="--seed0")
    if args.json:
        check_out_file(args.json, "--json")  # before the trials, not after them
    console = Console(stderr=True)
    with Progress(console=console, transient=True, disable=not console.is_terminal) as prog:
        task = prog.add_task("trials", total=len(args.scenarios) * args.trials)
        recs = run_campaign(args.scenarios, args.trials, args.seed0, args.workers,
                            progress=lambda done, total: prog.update(task, completed=done))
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
    if len(st) >= 2 and st[0].error_mean_m > 0:
        print(f"mean touchdown error ratio {st[-1].scenario} / {st[0].scenario}: {st[-1].error_mean_m / st[0].error_mean_m:.1f}×")
    if args.json:
        write_json(args.json, {"stats": [to_json(s) for s in st], "trials": trial_rows(recs)})
    return EXIT_OK


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from landsim.sim.output_dir import claim_out_dir
    from landsim.studies.led_paper import run_led_paper

    claim_out_dir(args.out, overwrite=args.overwrite)
    report = run_led_paper(args.out, seed=args.seed, frames_per_range=args.frames,
                           progress=lambda msg, frac: print(f"[{frac:4.0%}] {msg}", file=sys.stderr))
    print(f"wrote {args.out / 'report.md'} and {args.out / 'report.json'}")
    return EXIT_OK if report is not None else EXIT_FAULT


def _cmd_replay(args: argparse.Namespace) -> int:
    from landsim.sim.rrd_read import replay

    return replay(args.file)


if __name__ == "__main__":
    sys.exit(main())
