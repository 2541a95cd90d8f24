"""[faults]: faults injected on a schedule into the simulated world (docs/faults.md).

Every fault acts on the truth side: a pad's LEDs, the camera, the GPS, the IMU, the compass, a rotor, the air. The
onboard side is never told; it sees only what the faulty sensors and the faulty vehicle give it. Each fault has a
window: it starts ``start_s`` seconds after its trigger (the trial's start, or the first entry of guidance into
``after_phase``: the experimenter watching the mission, not the vehicle) and ends ``duration_s`` later, or never
when the duration is unset. Each fault draws from its own seeded generator (`landsim.sim.loop.component_rng` with the
fault's kind and index), so adding one fault never changes another's draws.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from landsim.core.config import param
from landsim.core.errors import ConfigError

#: Guidance phases a fault may be triggered by (the values of `landsim.guidance.state_machine.Phase`); "" is the
#: trial's start.
TriggerPhase = Literal["", "hold", "approach", "search", "identify", "align", "descend", "final", "touchdown", "abort"]


# The three timing fields every fault has (a fresh `param` each, as dataclasses need).
def _start():  # noqa: ANN202
    return param(0.0, lo=0.0, hi=3600.0, unit="s", doc="seconds after the trigger at which the fault starts")


def _duration():  # noqa: ANN202
    return param(None, lo=0.0, hi=3600.0, unit="s", doc="how long it lasts; unset: to the end of the trial")


def _phase():  # noqa: ANN202
    return param("", doc="start counting at guidance's first entry into this phase (e.g. \"descend\"); \"\": the trial's start")


@dataclass(frozen=True)
class DeadMarkerFault:
    """[[faults.dead_marker]]: a pad marker's LED goes dark."""

    pad: str = param(lo=1, hi=64, name=True, doc="name of the pad (as in [[pads]])")
    marker: str = param(lo=1, hi=64, doc="marker name in the pad file (e.g. \"B\")")
    start_s: float = _start()
    duration_s: float | None = _duration()
    after_phase: TriggerPhase = _phase()


@dataclass(frozen=True)
class MarkerBlinkFault:
    """[[faults.marker_blink]]: an active marker stuck on (no blink) or blinking at the wrong rate."""

    pad: str = param(lo=1, hi=64, name=True, doc="name of the pad (as in [[pads]])")
    marker: str = param(lo=1, hi=64, doc="name of an active marker in the pad file (e.g. \"X\")")
    mode: Literal["stuck_on", "rate"] = param("stuck_on", doc="always lit, or its code's frequency times rate_factor")
    rate_factor: float = param(1.0, lo=0.05, hi=20.0, doc="rate mode: blink frequency over the code's (duty kept)")
    start_s: float = _start()
    duration_s: float | None = _duration()
    after_phase: TriggerPhase = _phase()


@dataclass(frozen=True)
class LedDimFault:
    """[[faults.led_dim]]: LEDs dimmed (a failing driver, dirt, a low battery on the pad)."""

    pad: str = param(lo=1, hi=64, name=True, doc="name of the pad (as in [[pads]])")
    marker: str = param("", lo=0, hi=64, doc="marker name; \"\": every marker of the pad")
    factor: float = param(0.1, lo=0.0, hi=1.0, doc="radiant intensity over the nominal one")
    start_s: float = _start()
    duration_s: float | None = _duration()
    after_phase: TriggerPhase = _phase()


@dataclass(frozen=True)
class FrameDropFault:
    """[[faults.frame_drop]]: camera frames lost on the way to the vision stage, one by one and in bursts."""

    probability: float = param(0.2, lo=0.0, hi=0.95, doc="probability that a single frame is lost (Bernoulli)")
    burst_frames: int = param(0, lo=0, hi=600, unit="frames", doc="length of a burst of lost frames; 0: no bursts")
    burst_rate_hz: float = param(0.1, lo=0.0, hi=10.0, unit="Hz", doc="mean bursts per second (Poisson)")
    start_s: float = _start()
    duration_s: float | None = _duration()
    after_phase: TriggerPhase = _phase()


@dataclass(frozen=True)
class CameraFreezeFault:
    """[[faults.camera_freeze]]: the camera keeps delivering its last frame's pixels (new time stamps)."""

    start_s: float = _start()
    duration_s: float | None = _duration()
    after_phase: TriggerPhase = _phase()


@dataclass(frozen=True)
class LatencyJitterFault:
    """[[faults.latency_jitter]]: extra capture-to-estimator latency per frame, uniform in [0, max_extra_s]."""

    max_extra_s: float = param(0.1, lo=0.0, hi=0.2, unit="s", doc="largest extra latency of a frame")
    start_s: float = _start()
    duration_s: float | None = _duration()
    after_phase: TriggerPhase = _phase()


@dataclass(frozen=True)
class GpsGlitchFault:
    """[[faults.gps_glitch]]: the GPS position steps by an offset (multipath, a bad satellite) for a while."""

    offset_m: tuple[float, float, float] = param((5.0, 0.0, 0.0), lo=-1000.0, hi=1000.0, unit="m", doc="NED step of the fixes")
    start_s: float = _start()
    duration_s: float | None = _duration()
    after_phase: TriggerPhase = _phase()


@dataclass(frozen=True)
class GpsOutageFault:
    """[[faults.gps_outage]]: no GPS fixes at all."""

    start_s: float = _start()
    duration_s: float | None = _duration()
    after_phase: TriggerPhase = _phase()


@dataclass(frozen=True)
class ImuBiasStepFault:
    """[[faults.imu_bias_step]]: the IMU's bias steps (a knock, a temperature jump)."""

    accel_mps2: tuple[float, float, float] = param((0.0, 0.0, 0.0), lo=-20.0, hi=20.0, unit="m/s²", doc="accelerometer bias step, body FRD")
    gyro_dps: tuple[float, float, float] = param((0.0, 0.0, 0.0), lo=-100.0, hi=100.0, unit="deg/s", doc="gyro bias step, body FRD")
    start_s: float = _start()
    duration_s: float | None = _duration()
    after_phase: TriggerPhase = _phase()


@dataclass(frozen=True)
class CompassOffsetFault:
    """[[faults.compass_offset]]: the compass heading steps by an offset (a magnetic disturbance near the pad)."""

    offset_deg: float = param(10.0, lo=-180.0, hi=180.0, unit="deg", doc="heading step")
    start_s: float = _start()
    duration_s: float | None = _duration()
    after_phase: TriggerPhase = _phase()


@dataclass(frozen=True)
class RotorFault:
    """[[faults.rotor]]: one rotor's thrust and torque scaled in JSBSim's physics (a weak motor, a chipped prop)."""

    rotor: int = param(0, lo=0, hi=15, doc="rotor index in the airframe (0 … n − 1)")
    thrust_factor: float = param(0.75, lo=0.0, hi=1.5, doc="thrust and torque over the nominal ones")
    start_s: float = _start()
    duration_s: float | None = _duration()
    after_phase: TriggerPhase = _phase()


@dataclass(frozen=True)
class GustFault:
    """[[faults.gust]]: a step of wind added to the scenario's wind (JSBSim's atmosphere)."""

    velocity_ned_mps: tuple[float, float, float] = param((0.0, 3.0, 0.0), lo=-30.0, hi=30.0, unit="m/s", doc="wind step, NED")
    start_s: float = _start()
    duration_s: float | None = _duration()
    after_phase: TriggerPhase = _phase()


@dataclass(frozen=True)
class FaultsConfig:
    """[faults]: the faults of a trial, one array of tables per kind (docs/faults.md). None by default."""

    dead_marker: list[DeadMarkerFault] = param([], doc="dead LEDs")
    marker_blink: list[MarkerBlinkFault] = param([], doc="active markers stuck on or blinking at the wrong rate")
    led_dim: list[LedDimFault] = param([], doc="dimmed LEDs")
    frame_drop: list[FrameDropFault] = param([], doc="lost camera frames")
    camera_freeze: list[CameraFreezeFault] = param([], doc="a frozen camera")
    latency_jitter: list[LatencyJitterFault] = param([], doc="vision latency jitter")
    gps_glitch: list[GpsGlitchFault] = param([], doc="GPS position steps")
    gps_outage: list[GpsOutageFault] = param([], doc="GPS outages")
    imu_bias_step: list[ImuBiasStepFault] = param([], doc="IMU bias steps")
    compass_offset: list[CompassOffsetFault] = param([], doc="compass heading steps")
    rotor: list[RotorFault] = param([], doc="weak rotors")
    gust: list[GustFault] = param([], doc="wind steps")

    def entries(self) -> list[tuple[str, int, object]]:
        """Every fault as (kind, index within its kind, config), kinds in field order."""
        return [(kind, i, f) for kind in KINDS for i, f in enumerate(getattr(self, kind))]

    def cross_check(self) -> None:
        """A fault's window must be a window: with a trigger phase, the camera and pad faults are checked against
        the scenario by `check_against`."""
        for kind, i, f in self.entries():
            if getattr(f, "duration_s", None) == 0.0:
                raise ConfigError("a fault of zero duration never acts: remove it, or give a duration > 0 (unset: to the end).",
                                  field=f"{kind}[{i}].duration_s")

    def check_against(self, pads: dict[str, tuple[str, ...]], active: dict[str, tuple[str, ...]], n_rotors: int,
                      camera: bool, jsbsim: bool) -> tuple[str, str] | None:
        """The first fault that names something the scenario does not have, as (field, message), or None.

        Args:
            pads: pad name → its marker names.
            active: pad name → its active marker names.
            n_rotors: rotors of the airframe.
            camera: the scenario flies a camera.
            jsbsim: the vehicle is JSBSim's (rotor and gust faults act on its physics).
        """
        for kind, i, f in self.entries():
            fld = f"faults.{kind}[{i}]"
            pad = getattr(f, "pad", None)
            if pad is not None:
                if pad not in pads:
                    return f"{fld}.pad", f"no pad named '{pad}'. Pads: {', '.join(pads) or 'none'}."
                m = f.marker  # type: ignore[attr-defined]
                names = active[pad] if kind == "marker_blink" else pads[pad]
                if (m or kind != "led_dim") and m not in names:
                    what = "active marker" if kind == "marker_blink" else "marker"
                    return f"{fld}.marker", f"pad '{pad}' has no {what} '{m}'. Its {what}s: {', '.join(names)}."
            if kind in ("frame_drop", "camera_freeze", "latency_jitter", "dead_marker", "marker_blink", "led_dim") and not camera:
                return fld, "a camera or pad fault needs the camera: add [camera] with enabled = true, or remove the fault."
            if kind in ("rotor", "gust") and not jsbsim:
                return fld, "rotor and gust faults act on JSBSim's physics: use vehicle = \"jsbsim\", or remove the fault."
            if kind == "rotor" and f.rotor >= n_rotors:  # type: ignore[attr-defined]
                return f"{fld}.rotor", f"the airframe has {n_rotors} rotors (0 … {n_rotors - 1})."
        return None


#: The fault kinds, in the order the summary lists them.
KINDS = ("dead_marker", "marker_blink", "led_dim", "frame_drop", "camera_freeze", "latency_jitter", "gps_glitch",
         "gps_outage", "imu_bias_step", "compass_offset", "rotor", "gust")
