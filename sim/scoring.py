"""Scoring from the truth (docs/metrics.md): touchdown error and speed, outcome, and the trial summary.

Scoring reads the simulator's truth; nothing here feeds back into the loop.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from landsim.airframes.airframe import Airframe
from landsim.core.rotations import quat_to_dcm
from landsim.guidance.state_machine import StateMachine
from landsim.pads.pad import PlacedPad
from landsim.scenarios.loader import load_pads
from landsim.scenarios.model import Scenario

#: Summary fields that measure the machine, not the trial; determinism compares everything else.
TIMING_FIELDS = ("wall_time_s", "realtime_factor")

#: True-height bands (name, lower, upper in m) of the estimator's error report.
HEIGHT_BANDS = ((">20 m", 20.0, math.inf), ("10-20 m", 10.0, 20.0), ("<10 m", -math.inf, 10.0))

#: A touchdown with more tilt than this is a tip-over, scored as a crash.
TIP_OVER_DEG = 45.0

#: A touchdown counts only after the vehicle has flown: off the ground with its reference point at least this high
#: (m; the feet reach at most 0.3 m below it, so resting on the gear is well below). A trial that starts on the
#: ground is not "landed" at t = 0.
LIFTOFF_HEIGHT_M = 0.5


@dataclass(frozen=True)
class Touchdown:
    """First ground contact (JSBSim weight on wheels at any contact point)."""

    t: float
    p_w: np.ndarray
    speed_mps: float
    tilt_deg: float


@dataclass(frozen=True)
class Summary:
    """The trial summary written to summary.json (SI units; see docs/metrics.md for the definitions)."""

    scenario: str
    seed: int
    airframe: str
    outcome: str
    touchdown_error_m: float | None
    touchdown_speed_mps: float | None
    touchdown_position_m: list[float] | None
    landed_pad: str | None
    target_pad: str | None
    landing_time_s: float | None
    sim_time_s: float
    wall_time_s: float
    realtime_factor: float
    hold_error_max_m: float | None
    first_detection_s: float | None = None
    identified_s: float | None = None
    identification_latency_frames: int | None = None
    landing_time_from_detection_s: float | None = None
    nav_error_rms_m: dict[str, float | None] | None = None
    time_valid_s: float | None = None
    vision_poses: int | None = None
    bearing_updates: int | None = None
    abort_reason: str | None = None
    timeout_reason: str | None = None
    fault: str | None = None
    transitions: list[dict[str, Any]] = field(default_factory=list)
    injected_faults: list[dict[str, Any]] = field(default_factory=list)
    calibration_errors: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict."""
        return asdict(self)

    def deterministic(self) -> dict[str, Any]:
        """Every field but the wall-clock ones: identical for the same scenario and seed."""
        return {k: v for k, v in self.to_dict().items() if k not in TIMING_FIELDS}


class Scorer:
    """Watches the truth for the first contact and scores the trial at its end."""

    def __init__(self, sc: Scenario, airframe: Airframe, pads: list[PlacedPad] | None = None) -> None:
        self.sc = sc
        self.af = airframe
        self.touchdown: Touchdown | None = None
        #: Whether the vehicle has flown (`LIFTOFF_HEIGHT_M`): a start in the air has, a start on the ground not yet.
        self.airborne = -float(sc.start.position_m[2]) >= LIFTOFF_HEIGHT_M
        self._v_down_prev: float | None = None
        self._pads = pads if pads is not None else [pad for pad, _ in load_pads(sc)]

    def check_contact(self, t: float, vehicle) -> None:  # noqa: ANN001
        """Record the first weight-on-wheels after the vehicle has flown (truth), with the vertical speed of the
        check before it: the gear's damper brakes the vehicle within one check, so the speed at the contact sample
        is already lower. Resting on the ground before the lift-off is no touchdown."""
        if self.touchdown is not None or not vehicle.near_ground():
            return
        if not self.airborne:
            self.airborne = not vehicle.on_ground() and -float(vehicle.state().p_w[2]) >= LIFTOFF_HEIGHT_M
            return
        if vehicle.on_ground():
            s = vehicle.state()
            tilt = math.degrees(math.acos(max(-1.0, min(1.0, quat_to_dcm(s.q_wb)[2, 2]))))
            speed = self._v_down_prev if self._v_down_prev is not None else float(s.v_w[2])
            self.touchdown = Touchdown(t, s.p_w.copy(), speed, tilt)
        else:
            self._v_down_prev = vehicle.v_down()

    def _pad_under(self, p_w: np.ndarray) -> str | None:
        """The pad whose square is under a world point (m), if any."""
        for pad in self._pads:
            if pad.model.contains(pad.R_w_l.T @ (p_w - pad.p_w)):
                return pad.name
        return None

    def nav_errors(self, trace) -> tuple[dict[str, float | None], float]:  # noqa: ANN001
        """Pad-relative estimator position error RMS (m) by true height band while in vision mode, and the time (s)
        the validity flag held."""
        target = next(p for p in self._pads if p.name == self.sc.target_pad.name)
        p_l_true = (trace.p_true - target.p_w) @ target.R_w_l  # R_l_w (p − p_pad), row-wise
        err = np.linalg.norm(trace.p_l_est - p_l_true, axis=1)
        h = -p_l_true[:, 2]
        vis = trace.vision_mode == 1.0
        out: dict[str, float | None] = {}
        for name, lo, hi in HEIGHT_BANDS:
            m = vis & (h > lo) & (h <= hi)
            out[name] = float(np.sqrt(np.mean(err[m] ** 2))) if m.any() else None
        dt = float(np.median(np.diff(trace.t))) if trace.n > 1 else 0.0
        valid = (trace.height_ok == 1.0) & (trace.cov_ok == 1.0)
        return out, float(valid.sum()) * dt

    def summary(self, guid: StateMachine, sim_time: float, wall: float, trace, vstats=None,  # noqa: ANN001
                fault: str | None = None) -> Summary:
        """Score the finished trial; ``vstats`` (`sim.loop.VisionStats`) adds the vision-landing fields. A ``fault``
        (a non-finite state, with its quantity and time) is the outcome whatever else happened: nothing non-finite
        is ever scored as a landing."""
        sc = self.sc
        target = sc.target_pad
        td = self.touchdown
        err = speed = landed = None
        pos = None
        landing_time = None
        hold_err = None
        if sc.guidance.mode == "hold" and trace.n:
            sp = np.array(sc.start.position_m)
            settle = trace.t >= min(5.0, 0.5 * sim_time)
            hold_err = float(np.max(np.linalg.norm(trace.p_true[settle] - sp, axis=1))) if settle.any() else None
        abort_reason = timeout_reason = None
        if fault is not None:
            td = None
        if td is not None:
            pos = td.p_w.tolist()
            speed = td.speed_mps
            landed = self._pad_under(td.p_w)
            if target is not None:
                err = float(math.hypot(td.p_w[0] - target.position_m[0], td.p_w[1] - target.position_m[1]))
            landing_time = td.t
            if td.speed_mps > self.af.crash_speed or td.tilt_deg > TIP_OVER_DEG:
                outcome = "crashed"
            elif landed is None:
                outcome = "landed_off_pad"
            elif target is not None and landed == target.name:
                outcome = "landed"
            else:
                outcome = "landed_wrong_pad"
        elif fault is not None:
            outcome = "fault"
        elif guid.aborted:
            outcome = "aborted"
            abort_reason = next(tr.reason for tr in reversed(guid.transitions) if str(tr.dst) == "abort")
        else:
            outcome = "timeout"
            last = guid.transitions[-1] if guid.transitions else None
            timeout_reason = (f"the {sc.scenario.duration_s:g} s duration ran out in phase {guid.phase}"
                              + (f" (entered at {last.t:.1f} s: {last.reason})" if last is not None else ""))
        vis: dict[str, Any] = {}
        if vstats is not None and target is not None:
            nav_rms, t_valid = self.nav_errors(trace)
            vis = dict(
                first_detection_s=vstats.first_detection_s, identified_s=vstats.identified_s,
                identification_latency_frames=vstats.latency_frames, nav_error_rms_m=nav_rms, time_valid_s=t_valid,
                vision_poses=vstats.poses, bearing_updates=vstats.bearing_updates,
                landing_time_from_detection_s=(td.t - vstats.first_detection_s)
                if td is not None and vstats.first_detection_s is not None else None,
            )
        return Summary(
            **vis,
            scenario=sc.scenario.name,
            seed=sc.scenario.seed,
            airframe=sc.scenario.airframe,
            outcome=outcome,
            touchdown_error_m=err,
            touchdown_speed_mps=speed,
            touchdown_position_m=pos,
            landed_pad=landed,
            target_pad=target.name if target else None,
            landing_time_s=landing_time,
            sim_time_s=sim_time,
            wall_time_s=wall,
            realtime_factor=sim_time / wall if wall > 0 else float("inf"),
            hold_error_max_m=hold_err,
            abort_reason=abort_reason,
            timeout_reason=timeout_reason,
            fault=fault,
            transitions=[{"t": tr.t, "from": str(tr.src), "to": str(tr.dst), "reason": tr.reason} for tr in guid.transitions],
        )
