"""PNG plots of a controller design (`landsim tune --plots DIR`): per loop a Bode plot of the open loop L = C P with
its crossover and margins, and the closed loop's step response, both computed by python-control
(`control.frequency_response`, `control.step_response`) and drawn on matplotlib's Agg canvas.
"""
from __future__ import annotations

import re
from pathlib import Path

import control
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from landsim.controller.tuning import Design

_DPI = 110


def slug(name: str) -> str:
    """File-name part of a loop name: "roll/pitch rate" → "roll_pitch_rate"."""
    return re.sub(r"[^a-z0-9]+", "_", name.lower()).strip("_")


def write_tune_plots(out: Path, design: Design, title: str) -> list[Path]:
    """``bode_<loop>.png`` and ``step_<loop>.png`` for every loop of ``design`` (with its step metrics:
    `landsim.controller.tuning.with_step_metrics`) in ``out``; the paths written."""
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    gm_min, pm_min = design.targets
    for rep, L, T in zip(design.loops, design.open_loops, design.closed_loops):
        w = np.logspace(np.log10(rep.crossover) - 2.0, np.log10(rep.crossover) + 2.0, 600)
        resp = control.frequency_response(L, w)
        mag_db = 20 * np.log10(np.abs(resp.magnitude).ravel())
        phase = np.degrees(np.unwrap(np.asarray(resp.phase).ravel()))
        fig = Figure(figsize=(6.4, 5.6))
        a1, a2 = fig.subplots(2, 1, sharex=True)
        a1.semilogx(w, mag_db, color="#1f5fd6")
        a1.axhline(0.0, color="k", lw=0.7)
        a1.axvline(rep.crossover, color="#f08c00", ls="--", lw=1.0, label=f"ω_c {rep.crossover:.2f} rad/s")
        a1.set_ylabel("|L| (dB)")
        a1.legend(fontsize=8)
        a1.grid(True, which="both", alpha=0.3)
        a1.set_title(f"{title}: {rep.name} — GM {rep.gain_margin_db:.1f} dB (≥ {gm_min:g}), "
                     f"PM {rep.phase_margin_deg:.1f}° (≥ {pm_min:g})", fontsize=9)
        a2.semilogx(w, phase, color="#1f5fd6")
        a2.axhline(-180.0, color="k", lw=0.7)
        a2.axhline(-180.0 + rep.phase_margin_deg, color="#2a9d3c", ls=":", lw=1.0, label="phase at crossover")
        a2.axvline(rep.crossover, color="#f08c00", ls="--", lw=1.0)
        a2.set_xlabel("ω (rad/s)")
        a2.set_ylabel("∠L (deg)")
        a2.legend(fontsize=8)
        a2.grid(True, which="both", alpha=0.3)
        fig.tight_layout()
        paths.append(_save(fig, out / f"bode_{slug(rep.name)}.png"))

        t_end = max(5.0 * rep.settling_time_s, 10.0 / rep.crossover) if np.isfinite(rep.settling_time_s) else 20.0 / rep.crossover
        step = control.step_response(T, np.linspace(0.0, t_end, 800))
        fig = Figure(figsize=(6.4, 3.8))
        ax = fig.add_subplot()
        ax.plot(step.time, np.asarray(step.outputs).ravel(), color="#1f5fd6")
        ax.axhline(1.0, color="k", lw=0.7)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("output / command")
        ax.set_title(f"{title}: {rep.name} step — rise {rep.rise_time_s:.2f} s, overshoot {rep.overshoot_pct:.1f} %, "
                     f"settling {rep.settling_time_s:.2f} s", fontsize=9)
        ax.grid(True, alpha=0.3)
        fig.tight_layout()
        paths.append(_save(fig, out / f"step_{slug(rep.name)}.png"))
    return paths


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=_DPI)
    return path
