"""PNG plots of one trial (``landsim run --plots``): trajectory from the top and the side, error against time,
and the touchdown point on the pad.

Figures are built with matplotlib's object API on the non-interactive Agg canvas (``Figure`` +
``FigureCanvasAgg``), so no pyplot global state or GUI backend is involved and plotting is safe in tests and
worker processes. World frame is NED (docs/frames.md): the top view shows East to the right and North up, the side
views show height (−z) up.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from landsim.core.errors import ConfigError

_TRUE = "#1f5fd6"
_EST = "#f08c00"
_PAD = "#2a9d3c"
#: Plot kinds of write_plots, in the order they are written.
PLOT_KINDS = ("top", "side", "error", "touchdown")
_DPI = 120


@dataclass(frozen=True)
class TrialTrace:
    """Time histories of one trial, as numpy columns (N samples, SI units).

    Attributes:
        t: simulation time (s), shape (N,), non-decreasing.
        p_w_true: true position in world NED (m), shape (N, 3).
        p_w_est: estimated position in world NED (m), shape (N, 3), NaN rows where no estimate exists; or None.
        att_err_deg: attitude error angle of R_trueᵀ R_est (docs/frames.md) in degrees, shape (N,), NaN where no
            estimate exists; or None.
    """

    t: np.ndarray
    p_w_true: np.ndarray
    p_w_est: np.ndarray | None = None
    att_err_deg: np.ndarray | None = None

    def __post_init__(self) -> None:
        """Check that every column has N rows so a bad conversion fails with a clear message."""
        n = len(self.t)
        if n < 1 or np.shape(self.t) != (n,):
            raise ConfigError(f"TrialTrace.t must be a non-empty (N,) array of seconds, got shape {np.shape(self.t)}.",
                              field="t")
        for name, shape in (("p_w_true", (n, 3)), ("p_w_est", (n, 3)), ("att_err_deg", (n,))):
            v = getattr(self, name)
            if v is not None and np.shape(v) != shape:
                raise ConfigError(
                    f"TrialTrace.{name} has shape {np.shape(v)} but t has {n} samples; expected {shape}.", field=name
                )

    @classmethod
    def from_poses(
        cls,
        t: np.ndarray,
        p_w_true: np.ndarray,
        q_wb_true: np.ndarray,
        p_w_est: np.ndarray | None = None,
        q_wb_est: np.ndarray | None = None,
    ) -> TrialTrace:
        """Trace from pose columns (quaternions (N, 4) [w,x,y,z]); the attitude error is computed here."""
        att = None
        if q_wb_est is not None:
            from landsim.sim.recording import attitude_error_deg  # vectorised docs/frames.md attitude error

            q_t, q_e = np.asarray(q_wb_true, float), np.asarray(q_wb_est, float)
            att = np.full(len(t), np.nan)
            ok = ~np.isnan(q_e).any(axis=1)
            att[ok] = np.linalg.norm(attitude_error_deg(q_t[ok], q_e[ok]), axis=1)
        return cls(np.asarray(t, float), np.asarray(p_w_true, float),
                   None if p_w_est is None else np.asarray(p_w_est, float), att)

    @property
    def pos_err_m(self) -> np.ndarray | None:
        """Position error p_est − p_true (m), shape (N, 3), or None without an estimate (docs/frames.md)."""
        return None if self.p_w_est is None else self.p_w_est - self.p_w_true


def _pad_outline_en(pad_p_w: np.ndarray, pad_size_m: float, pad_yaw_rad: float) -> np.ndarray:
    """Pad square corners as (East, North) in m, closed (5, 2)."""
    h = 0.5 * pad_size_m
    corners_l = np.array([[h, -h], [h, h], [-h, h], [-h, -h], [h, -h]])  # (north, east) in the pad frame
    c, s = math.cos(pad_yaw_rad), math.sin(pad_yaw_rad)
    ne = corners_l @ np.array([[c, -s], [s, c]]).T + np.asarray(pad_p_w, float)[:2]
    return ne[:, ::-1]


def _save(fig: Figure, path: Path) -> Path:
    """Render a figure to PNG on the Agg canvas."""
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=_DPI)
    return path


def _plot_top(path: Path, tr: TrialTrace, td: np.ndarray | None, outline: np.ndarray, pad_p_w: np.ndarray,
              markers_w: np.ndarray | None) -> Path:
    """Top view: East right, North up, equal axes, pad outline, true and estimated paths."""
    fig = Figure(figsize=(7, 7), layout="constrained")
    ax = fig.add_subplot()
    ax.fill(outline[:, 0], outline[:, 1], color=_PAD, alpha=0.15, lw=0)
    ax.plot(outline[:, 0], outline[:, 1], color=_PAD, lw=2, label="pad outline")
    if markers_w is not None:
        ax.plot(markers_w[:, 1], markers_w[:, 0], "o", ms=3, color="k", label="markers")
    ax.plot(tr.p_w_true[:, 1], tr.p_w_true[:, 0], color=_TRUE, lw=1.6, label="true")
    if tr.p_w_est is not None:
        ax.plot(tr.p_w_est[:, 1], tr.p_w_est[:, 0], color=_EST, lw=1.0, ls="--", label="estimated")
    ax.plot(tr.p_w_true[0, 1], tr.p_w_true[0, 0], "^", color=_TRUE, ms=9, label=f"start (t = {tr.t[0]:.1f} s)")
    if td is not None:
        ax.plot(td[1], td[0], "x", color="r", ms=10, mew=2, label="touchdown")
    ax.plot(pad_p_w[1], pad_p_w[0], "+", color=_PAD, ms=12, mew=2)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("East (m)")
    ax.set_ylabel("North (m)")
    ax.set_title("Trajectory, top view")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=9)
    return _save(fig, path)


def _plot_side(path: Path, tr: TrialTrace, td: np.ndarray | None, outline: np.ndarray) -> Path:
    """Side views: height against North and against East, equal axes, pad drawn on the ground."""
    fig = Figure(figsize=(11, 5), layout="constrained")
    axes = fig.subplots(1, 2)
    h_true = -tr.p_w_true[:, 2]
    for ax, i, j, name in ((axes[0], 0, 1, "North"), (axes[1], 1, 0, "East")):
        lo, hi = outline[:, j].min(), outline[:, j].max()  # outline columns are (East, North)
        ax.plot([lo, hi], [0.0, 0.0], color=_PAD, lw=5, solid_capstyle="butt", label="pad")
        ax.axhline(0.0, color="0.4", lw=0.8)
        ax.plot(tr.p_w_true[:, i], h_true, color=_TRUE, lw=1.6, label="true")
        if tr.p_w_est is not None:
            ax.plot(tr.p_w_est[:, i], -tr.p_w_est[:, 2], color=_EST, lw=1.0, ls="--", label="estimated")
        if td is not None:
            ax.plot(td[i], -td[2], "x", color="r", ms=10, mew=2, label="touchdown")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel(f"{name} (m)")
        ax.set_ylabel("height above ground (m)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=9)
    fig.suptitle("Trajectory, side views")
    return _save(fig, path)


def _plot_error(path: Path, tr: TrialTrace) -> Path:
    """Position error per axis and its norm against time, and the attitude error angle if known."""
    err = tr.pos_err_m
    assert err is not None
    n_rows = 2 if tr.att_err_deg is not None else 1
    fig = Figure(figsize=(10, 3.6 * n_rows + 0.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(n_rows, 1, sharex=True))
    ax = axes[0]
    for i, (name, c) in enumerate((("x (north)", "#d62728"), ("y (east)", "#2ca02c"), ("z (down)", "#1f77b4"))):
        ax.plot(tr.t, err[:, i], color=c, lw=1.0, label=name)
    ax.plot(tr.t, np.linalg.norm(err, axis=1), color="k", lw=1.4, label="norm")
    ax.axhline(0.0, color="0.5", lw=0.6)
    ax.set_ylabel("position error p_est − p_true (m)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=9, ncols=4)
    ax.set_title("Estimation error")
    if tr.att_err_deg is not None:
        axes[1].plot(tr.t, tr.att_err_deg, color="k", lw=1.2)
        axes[1].set_ylabel("attitude error angle (°)")
        axes[1].grid(True, alpha=0.3)
    axes[-1].set_xlabel("simulation time (s)")
    return _save(fig, path)


def _plot_touchdown(path: Path, tr: TrialTrace, td: np.ndarray, outline: np.ndarray, pad_p_w: np.ndarray,
                    pad_size_m: float, markers_w: np.ndarray | None) -> Path:
    """The pad from above with the touchdown point, its error distance (docs/metrics.md) and the last metres of path."""
    fig = Figure(figsize=(6.5, 7.2), layout="constrained")
    ax = fig.add_subplot()
    ax.fill(outline[:, 0], outline[:, 1], color=_PAD, alpha=0.15, lw=0)
    ax.plot(outline[:, 0], outline[:, 1], color=_PAD, lw=2, label="pad outline")
    if markers_w is not None:
        ax.plot(markers_w[:, 1], markers_w[:, 0], "o", ms=6, mfc="w", mec="k", label="markers")
    centre = np.asarray(pad_p_w, float)
    for r in (0.25, 0.5, 1.0):
        a = np.linspace(0, 2 * math.pi, 200)
        ax.plot(centre[1] + r * np.sin(a), centre[0] + r * np.cos(a), color="0.6", lw=0.7, ls=":")
        ax.text(centre[1] + r * math.sin(math.radians(45)), centre[0] + r * math.cos(math.radians(45)),
                f"{r:g} m", fontsize=7, color="0.4")
    near = np.linalg.norm(tr.p_w_true[:, :2] - centre[:2], axis=1) < pad_size_m
    ax.plot(tr.p_w_true[near, 1], tr.p_w_true[near, 0], color=_TRUE, lw=1.0, alpha=0.8, label="true path")
    ax.plot(centre[1], centre[0], "+", color=_PAD, ms=14, mew=2, label="pad centre")
    err = float(np.hypot(*(td[:2] - centre[:2])))
    ax.plot(td[1], td[0], "x", color="r", ms=12, mew=2.5, label=f"touchdown, error {err:.2f} m")
    ax.plot([centre[1], td[1]], [centre[0], td[0]], color="r", lw=0.8)
    half = 0.5 * pad_size_m * math.sqrt(2) + 0.5
    lim = max(half, err + 0.5)
    ax.set_xlim(centre[1] - lim, centre[1] + lim)
    ax.set_ylim(centre[0] - lim, centre[0] + lim)
    ax.set_aspect("equal")
    ax.set_xlabel("East (m)")
    ax.set_ylabel("North (m)")
    ax.set_title(f"Touchdown on the pad: horizontal error {err:.2f} m")
    ax.grid(True, alpha=0.3)
    fig.legend(loc="outside lower center", ncols=3, fontsize=9)
    return _save(fig, path)


def write_plots(
    out_dir: Path,
    trace: TrialTrace,
    touchdown_w: np.ndarray | None,
    pad_p_w: np.ndarray,
    pad_size_m: float,
    *,
    pad_yaw_rad: float = 0.0,
    markers_w: np.ndarray | None = None,
    kinds: Sequence[str] = PLOT_KINDS,
) -> list[Path]:
    """Write the trial's PNG plots into out_dir and return their paths.

    Args:
        out_dir: directory (created if missing).
        trace: the trial's time histories.
        touchdown_w: touchdown point in world NED (m), shape (3,), or None if the vehicle never touched down.
        pad_p_w: target pad centre in world NED (m), shape (3,).
        pad_size_m: side of the square pad (m).
        pad_yaw_rad: pad yaw about +z (rad).
        markers_w: optional marker positions (N, 3) in world NED (m), drawn on the pad.
        kinds: which plots to write, a subset of ``PLOT_KINDS`` (top, side, error, touchdown).

    Returns:
        ``trajectory_top.png``, ``trajectory_side.png``, then ``error.png`` if the trace has an estimate and
        ``touchdown.png`` if there was a touchdown.
    """
    unknown = set(kinds) - set(PLOT_KINDS)
    if unknown:
        raise ConfigError(f"unknown plot kinds {sorted(unknown)}; choose from {list(PLOT_KINDS)}.", field="kinds")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pad_p_w = np.asarray(pad_p_w, dtype=float)
    td = None if touchdown_w is None else np.asarray(touchdown_w, dtype=float)
    mk = None if markers_w is None else np.asarray(markers_w, dtype=float).reshape(-1, 3)
    outline = _pad_outline_en(pad_p_w, pad_size_m, pad_yaw_rad)
    paths = []
    if "top" in kinds:
        paths.append(_plot_top(out / "trajectory_top.png", trace, td, outline, pad_p_w, mk))
    if "side" in kinds:
        paths.append(_plot_side(out / "trajectory_side.png", trace, td, outline))
    if "error" in kinds and trace.p_w_est is not None:
        paths.append(_plot_error(out / "error.png", trace))
    if "touchdown" in kinds and td is not None:
        paths.append(_plot_touchdown(out / "touchdown.png", trace, td, outline, pad_p_w, pad_size_m, mk))
    return paths
