"""Onboard health: stale frames are refused; finder markers that stop showing are declared dead after
DEAD_AFTER_FRAMES frames in view, and two dead finders end a closed-loop landing in a clean abort with its reason; a
dead active marker leaves an identification from the other codes only when they are unique among the known pads."""
from __future__ import annotations

import tomllib

import numpy as np
from conftest import SHORT_LED_LANDING, scenario_from_toml

from landsim.core.camera import CameraModel
from landsim.core.messages import AttitudeEstimate, SensorFrame
from landsim.faults.injector import FaultInjector
from landsim.pads.pad import PlacedPad, decoy_pad_path, default_pad_path, load_default_pad, load_pad, pad_from_dict
from landsim.sensors.camera import GeometricCamera
from landsim.sim.loop import component_rng, run_trial
from landsim.vehicle.state import VehicleState
from landsim.vision.marker_health import DEAD_AFTER_FRAMES, FrameMonitor, MarkerHealth
from landsim.vision.pipeline import VisionPipeline


def test_a_repeated_frame_is_stale_and_a_new_one_fresh():
    mon = FrameMonitor()
    a = SensorFrame(0.0, 0, np.array([[10.0, 20.0], [30.0, 40.5]]), None)
    assert mon.fresh(a)
    assert not mon.fresh(SensorFrame(0.1, 1, a.points_px.copy(), None))  # same pixels, new time: frozen
    assert mon.fresh(SensorFrame(0.2, 2, a.points_px + 1e-6, None))  # any noise makes it new
    assert mon.fresh(SensorFrame(0.3, 3, np.zeros((0, 2)), None)) and mon.fresh(SensorFrame(0.4, 4, np.zeros((0, 2)), None))
    assert mon.stale == 1


def _health_after(dead: tuple[str, ...], frames: int, known=()):  # noqa: ANN001, ANN202
    """Frames of the default pad from 12 m straight above with ``dead`` LEDs, through the real vision stage (which
    knows the other pads ``known``): its health, and whether the pad is identified after the last frame."""
    text = SHORT_LED_LANDING.format(compensate="true") + "".join(
        f'[[faults.dead_marker]]\npad = "pad"\nmarker = "{m}"\n' for m in dead)
    sc = scenario_from_toml(text)
    pad = PlacedPad("pad", load_default_pad(), np.zeros(3))
    fi = FaultInjector(sc.faults, lambda n: component_rng(1, n), [pad], None, 10.0)
    fi.step(0.0, "approach")
    model = CameraModel.from_fov()
    cam = GeometricCamera(model, np.random.default_rng(3))
    cam.light_hook = fi.lights
    vision = VisionPipeline(model, pad.model, 0.5, "refine_lm", known_pads=tuple(known))
    health = vision.health
    q = np.array([1.0, 0.0, 0.0, 0.0])
    for k in range(frames):
        t = k / 10.0
        st = VehicleState(t, np.array([0.3, -0.2, -12.0]), np.zeros(3), q, np.zeros(3), np.array([0, 0, -9.8]), False)
        out = vision.process(cam.capture(st, [pad], k).onboard(), AttitudeEstimate(t, q, np.zeros(3), 0.005, 0.05))
    return health, out.tracking.target_identified


def test_a_finder_that_never_shows_is_declared_dead_after_its_frames():
    assert _health_after(("B",), DEAD_AFTER_FRAMES - 1)[0].dead == ()
    h, _ = _health_after(("B",), DEAD_AFTER_FRAMES)
    assert h.dead == ("B",) and h.unsafe_reason is None  # one dead finder: the pad is still checked and landed on
    assert _health_after((), 2 * DEAD_AFTER_FRAMES)[0].dead == ()


def test_a_dead_active_marker_identifies_from_the_remaining_codes_only_when_they_are_unique():
    # X dead: its code never matches, so the pad is not identified until X is declared dead (twice Z's 20-frame
    # period, 40 frames in view); then Y and Z identify it, since no known pad shows Y's and Z's codes.
    frames = MarkerHealth(load_default_pad(), CameraModel.from_fov()).dead_active_frames
    assert frames == 40
    h, identified = _health_after(("X",), frames - 1)
    assert h.dead_active == () and not identified
    decoy = load_pad(decoy_pad_path())
    h, identified = _health_after(("X",), frames + 5, known=[decoy])
    assert h.dead_active == (0,) and h.excused == {0} and h.unsafe_reason is None and identified
    # A known pad that differs from the target only in X's code makes Y and Z ambiguous: never identified, and
    # guidance is told why.
    doc = tomllib.loads(default_pad_path().read_text())
    doc["name"] = "twin"
    next(m for m in doc["marker"] if m["name"] == "X")["blink"] = {"frequency_hz": 1.25, "duty": 0.4, "phase": 0.0}
    twin = pad_from_dict(doc)
    h, identified = _health_after(("X",), frames + 20, known=[decoy, twin])
    assert h.dead_active == (0,) and h.excused == set() and not identified
    assert "not unique among the known pads (pad 'twin'" in h.unsafe_reason


def test_two_dead_finder_markers_end_the_landing_in_a_clean_abort():
    # The short landing with B and F dying as the descent starts: the tracker keeps the pad with two finders
    # missing, the health check declares them dead 2 s later, and guidance climbs and holds. It never lands.
    text = SHORT_LED_LANDING.format(compensate="true").replace("duration_s = 60.0", "duration_s = 12.0") + (
        '[[faults.dead_marker]]\npad = "pad"\nmarker = "B"\nafter_phase = "descend"\n'
        '[[faults.dead_marker]]\npad = "pad"\nmarker = "F"\nafter_phase = "descend"\n')
    r = run_trial(scenario_from_toml(text))
    s = r.summary
    assert s.outcome == "aborted" and s.touchdown_error_m is None and s.landed_pad is None
    assert s.abort_reason.startswith("finder markers B, F dead") and "climbing to hold" in s.abort_reason
    t_descend = next(tr["t"] for tr in s.transitions if tr["to"] == "descend")
    t_abort = next(tr["t"] for tr in s.transitions if tr["to"] == "abort")
    assert DEAD_AFTER_FRAMES / 10.0 <= t_abort - t_descend <= DEAD_AFTER_FRAMES / 10.0 + 1.0
    # Listed in the summary and the trace, with their start.
    assert [f["kind"] for f in s.injected_faults] == ["dead_marker", "dead_marker"]
    assert all(abs(f["start_s"] - t_descend) <= 0.05 for f in s.injected_faults)
    assert [text for _, text in r.trace.events] == ["fault start: dead_marker[0](pad=pad, marker=B)",
                                                    "fault start: dead_marker[1](pad=pad, marker=F)"]
    assert np.nanmax(r.trace.faults_active) == 2.0 and r.trace.faults_active[0] == 0.0
