"""The fault injector: the `[faults]` schedule applied to the truth side, one seeded generator per fault.

The loop (`landsim.sim.loop`) builds one `FaultInjector` per trial and calls it where each fault acts: `step` at the
outer-loop rate (starts and ends, the rotor and gust faults on the JSBSim vehicle), `imu`, `gps` and `heading` on each
sensor sample, `frame` on each camera frame, `latency_extra` on each vision fix, and the camera calls `lights` for
the pads' LEDs. Every start and end is an event (recorded in the Rerun text log), `active_count` goes into the
trace, and `report` lists each fault with its window and what it did for the summary. Nothing here is onboard: the
vehicle's software sees only the sensors' output.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from landsim.core.messages import GpsSample, HeadingSample, ImuSample
from landsim.core.rotations import wrap_pi
from landsim.faults.config import FaultsConfig
from landsim.pads.pad import BlinkCode, PlacedPad, blink_on_fraction

#: Kinds that act on the pads' LEDs (through the camera's light hook).
LIGHT_KINDS = ("dead_marker", "marker_blink", "led_dim")


@dataclass
class ActiveFault:
    """One scheduled fault and what became of it.

    Attributes:
        kind: the `[faults]` array it came from (``"gps_glitch"``, …).
        index: its index in that array.
        cfg: its config.
        rng: its own generator.
        t_on: absolute start time (s), once its trigger has happened; None before.
        t_off: absolute end time (s), or inf.
        started, ended: whether its start and end events have been reported.
        effects: counters of what it did (frames dropped, fixes lost, …).
    """

    kind: str
    index: int
    cfg: object
    rng: np.random.Generator
    t_on: float | None = None
    t_off: float = math.inf
    started: bool = False
    ended: bool = False
    effects: dict[str, int] = field(default_factory=dict)

    def active(self, t: float) -> bool:
        """Whether the fault acts at time ``t`` (s): t_on ≤ t < t_off."""
        return self.t_on is not None and self.t_on <= t < self.t_off

    def count(self, what: str, n: int = 1) -> None:
        self.effects[what] = self.effects.get(what, 0) + n

    def describe(self) -> str:
        """One line: kind, index and its settings (timing left out)."""
        skip = ("start_s", "duration_s", "after_phase")
        args = ", ".join(f"{k}={v}" for k, v in dataclasses.asdict(self.cfg).items() if k not in skip)  # type: ignore[arg-type]
        return f"{self.kind}[{self.index}]({args})"


class FaultInjector:
    """Applies a `FaultsConfig` to one trial.

    Args:
        cfg: the faults.
        rng_for: the generator of a named component (the loop's `component_rng` for this seed); each fault gets
            ``rng_for(f"fault/{kind}/{index}")``.
        pads: the placed pads, in the order the camera sees them.
        vehicle: the vehicle; rotor and gust faults call its ``set_rotor_scale`` and ``set_wind_offset``.
        camera_rate_hz: frame rate (Hz), for the burst rate per frame; None without a camera.
    """

    def __init__(self, cfg: FaultsConfig, rng_for: Callable[[str], np.random.Generator], pads: list[PlacedPad],
                 vehicle: object, camera_rate_hz: float | None) -> None:
        self.faults = [ActiveFault(kind, i, f, rng_for(f"fault/{kind}/{i}")) for kind, i, f in cfg.entries()]
        self.pads = pads
        self.vehicle = vehicle
        self.fs = camera_rate_hz
        self._phase_entered: dict[str, float] = {}
        self._by_kind: dict[str, list[ActiveFault]] = {}
        for f in self.faults:
            self._by_kind.setdefault(f.kind, []).append(f)
            if not f.cfg.after_phase:  # type: ignore[attr-defined]
                self._schedule(f, 0.0)
        self._pad_index = {p.name: k for k, p in enumerate(pads)}
        self._burst_left: dict[int, int] = {}
        self._last_frame = None  # the last frame delivered before a freeze
        self._frozen = None
        self._rotor_scales: dict[int, float] = {}
        self._gust = (0.0, 0.0, 0.0)
        #: Fast-path flags: the loop skips the hooks of sensors no fault touches.
        self.has_imu = "imu_bias_step" in self._by_kind
        self.has_gps = "gps_glitch" in self._by_kind or "gps_outage" in self._by_kind
        self.has_compass = "compass_offset" in self._by_kind
        self.has_lights = any(k in self._by_kind for k in LIGHT_KINDS)
        self.has_frames = "frame_drop" in self._by_kind or "camera_freeze" in self._by_kind
        self.has_latency = "latency_jitter" in self._by_kind

    def __bool__(self) -> bool:
        return bool(self.faults)

    def _of(self, kind: str) -> list[ActiveFault]:
        return self._by_kind.get(kind, [])

    @staticmethod
    def _schedule(f: ActiveFault, t_trigger: float) -> None:
        c = f.cfg
        f.t_on = t_trigger + c.start_s  # type: ignore[attr-defined]
        f.t_off = math.inf if c.duration_s is None else f.t_on + c.duration_s  # type: ignore[attr-defined]

    # -- schedule -------------------------------------------------------------------------------------------------
    def step(self, t: float, phase: str) -> list[tuple[float, str]]:
        """Advance the schedule to time ``t`` (s) with guidance in ``phase``: resolve phase triggers, apply the
        vehicle faults that start or end, and return the (time, text) events of the faults that started or ended."""
        if phase not in self._phase_entered:
            self._phase_entered[phase] = t
            for f in self.faults:
                if f.t_on is None and f.cfg.after_phase == phase:  # type: ignore[attr-defined]
                    self._schedule(f, t)
        events = []
        changed = False
        for f in self.faults:
            if not f.started and f.t_on is not None and t >= f.t_on:
                f.started = True
                changed = changed or f.kind in ("rotor", "gust")
                events.append((t, f"fault start: {f.describe()}"))
            if f.started and not f.ended and t >= f.t_off:
                f.ended = True
                changed = changed or f.kind in ("rotor", "gust")
                events.append((t, f"fault end: {f.kind}[{f.index}]"))
        if changed:
            self._apply_vehicle(t)
        return events

    def _apply_vehicle(self, t: float) -> None:
        """Rotor scales and the gust step of the faults active at ``t``, set in the physics."""
        n = len(getattr(self.vehicle, "airframe").rotor_spin)
        scales = [1.0] * n
        for f in self._of("rotor"):
            if f.active(t):
                scales[f.cfg.rotor] *= f.cfg.thrust_factor  # type: ignore[attr-defined]
        for i, k in enumerate(scales):
            if self._rotor_scales.get(i, 1.0) != k:
                self.vehicle.set_rotor_scale(i, k)  # type: ignore[attr-defined]
                self._rotor_scales[i] = k
        gust = np.zeros(3)
        for f in self._of("gust"):
            if f.active(t):
                gust += f.cfg.velocity_ned_mps  # type: ignore[attr-defined]
        g = tuple(gust.tolist())
        if g != self._gust:
            self.vehicle.set_wind_offset(g)  # type: ignore[attr-defined]
            self._gust = g

    def active_count(self, t: float) -> int:
        """Faults acting at ``t`` (s): the trace's ``faults_active`` column."""
        return sum(f.active(t) for f in self.faults)

    # -- sensors --------------------------------------------------------------------------------------------------
    def imu(self, s: ImuSample) -> ImuSample:
        """The IMU sample with the bias steps active at its time added."""
        fx, fy, fz = s.f_b
        p, q, r = s.omega_b
        hit = False
        for f in self._of("imu_bias_step"):
            if f.active(s.t):
                a, g = f.cfg.accel_mps2, f.cfg.gyro_dps  # type: ignore[attr-defined]
                fx, fy, fz = fx + a[0], fy + a[1], fz + a[2]
                p, q, r = p + math.radians(g[0]), q + math.radians(g[1]), r + math.radians(g[2])
                hit = True
        return ImuSample(s.t, (fx, fy, fz), (p, q, r)) if hit else s

    def gps(self, fix: GpsSample) -> GpsSample | None:
        """The fix with the glitches active at its time, or None in an outage."""
        for f in self._of("gps_outage"):
            if f.active(fix.t):
                f.count("fixes_lost")
                return None
        for f in self._of("gps_glitch"):
            if f.active(fix.t):
                f.count("fixes_offset")
                fix = dataclasses.replace(fix, p_w=fix.p_w + np.asarray(f.cfg.offset_m))  # type: ignore[attr-defined]
        return fix

    def heading(self, h: HeadingSample) -> HeadingSample:
        """The heading with the offset steps active at its time."""
        yaw = h.yaw
        for f in self._of("compass_offset"):
            if f.active(h.t):
                yaw += math.radians(f.cfg.offset_deg)  # type: ignore[attr-defined]
        return HeadingSample(h.t, wrap_pi(yaw)) if yaw != h.yaw else h

    # -- the camera and the pads ----------------------------------------------------------------------------------
    def lights(self, t0: float, t1: float, pi: np.ndarray, mi: np.ndarray, lit: np.ndarray,
               inten: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The camera's light hook: every pad marker's lit fraction over the exposure [t0, t1] (s) and relative
        intensity (rows ``pi`` pad index, ``mi`` marker index) with the LED faults active at mid-exposure."""
        tm = 0.5 * (t0 + t1)
        lit, inten = lit.copy(), inten.copy()
        for kind in LIGHT_KINDS:
            for f in self._of(kind):
                if not f.active(tm):
                    continue
                c = f.cfg
                k = self._pad_index[c.pad]  # type: ignore[attr-defined]
                pad = self.pads[k]
                if kind == "led_dim" and not c.marker:  # type: ignore[attr-defined]
                    inten[pi == k] *= c.factor  # type: ignore[attr-defined]
                    continue
                rows = np.flatnonzero((pi == k) & (mi == pad.model.index(c.marker)))  # type: ignore[attr-defined]
                if kind == "dead_marker":
                    lit[rows] = 0.0
                elif kind == "led_dim":
                    inten[rows] *= c.factor  # type: ignore[attr-defined]
                elif c.mode == "stuck_on":  # type: ignore[attr-defined]
                    lit[rows] = 1.0
                else:
                    code = pad.model.blink[pad.model.index(c.marker)]  # type: ignore[attr-defined]
                    wrong = BlinkCode(code.frequency_hz * c.rate_factor, code.duty, code.phase)  # type: ignore[union-attr, attr-defined]
                    off = pad.clock_offset_s
                    lit[rows] = blink_on_fraction(wrong, t0 + off, t1 + off)  # t1 == t0: the state at t0
        return lit, inten

    def frame(self, frame):  # noqa: ANN001, ANN201 (a landsim.sensors.camera.CameraFrame)
        """The frame the vision stage receives: None when lost, the last good frame's pixels (with this frame's time
        and index) while the camera is frozen, else the frame itself."""
        t = frame.t
        frozen = any(f.active(t) for f in self._of("camera_freeze"))
        if frozen:
            if self._frozen is None:
                self._frozen = self._last_frame if self._last_frame is not None else frame
            for f in self._of("camera_freeze"):
                if f.active(t):
                    f.count("frames_repeated")
            src = self._frozen
            frame = type(frame)(t, frame.index, frame.exposure_s, src.points_px, src.image, src.truth)
        else:
            self._frozen = None
        for f in self._of("frame_drop"):
            if not f.active(t):
                continue
            c = f.cfg
            left = self._burst_left.get(id(f), 0)
            if left == 0 and c.burst_frames > 0 and self.fs:  # type: ignore[attr-defined]
                # A burst starts in this frame's interval with the Poisson probability 1 − exp(−λ/fs).
                if f.rng.random() < -math.expm1(-c.burst_rate_hz / self.fs):  # type: ignore[attr-defined]
                    left = c.burst_frames  # type: ignore[attr-defined]
                    f.count("bursts")
            lost = left > 0
            self._burst_left[id(f)] = max(left - 1, 0)
            if f.rng.random() < c.probability:  # type: ignore[attr-defined]
                lost = True
            if lost:
                f.count("frames_dropped")
                return None
        if not frozen:
            self._last_frame = frame
        return frame

    def latency_extra(self, t: float) -> float:
        """Extra latency (s) of the vision fix of a frame captured at ``t`` (s)."""
        extra = 0.0
        for f in self._of("latency_jitter"):
            if f.active(t):
                extra += float(f.rng.uniform(0.0, f.cfg.max_extra_s))  # type: ignore[attr-defined]
        return extra

    # -- report ---------------------------------------------------------------------------------------------------
    def report(self) -> list[dict]:
        """Every fault for the summary: kind, index, settings, the window it acted in (absolute s; ``start_s`` None
        when its trigger never came, ``end_s`` None when it lasted to the end) and its effect counters."""
        out = []
        for f in self.faults:
            cfg = dataclasses.asdict(f.cfg)  # type: ignore[arg-type]
            out.append({"kind": f.kind, "index": f.index, "settings": cfg,
                        "start_s": f.t_on if f.started else None,
                        "end_s": f.t_off if f.ended else None, "effects": dict(f.effects)})
        return out
