"""The fault injector on the truth side: windows and triggers, each sensor fault's effect, the LEDs seen by the real
cameras, the rotor and gust faults in JSBSim's physics, and one generator per fault."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from conftest import SHORT_LED_LANDING, scenario_from_toml

from landsim.core.camera import CameraModel
from landsim.core.messages import GpsSample, HeadingSample, ImuSample
from landsim.faults.injector import FaultInjector
from landsim.pads.pad import PlacedPad, load_default_pad
from landsim.sensors.camera import GeometricCamera, RasterCamera
from landsim.sim.loop import component_rng
from landsim.vehicle.jsbsim_vehicle import InitialState, JsbsimVehicle
from landsim.vehicle.state import VehicleState

BASE = SHORT_LED_LANDING.format(compensate="true")


def injector(text: str, vehicle=None, seed: int = 7) -> FaultInjector:  # noqa: ANN001
    sc = scenario_from_toml(BASE + text)
    pads = [PlacedPad("pad", load_default_pad(), np.zeros(3))]
    return FaultInjector(sc.faults, lambda name: component_rng(seed, name), pads, vehicle, 10.0)


def above_pad(t: float, h: float = 10.0) -> VehicleState:
    return VehicleState(t, np.array([0.0, 0.0, -h]), np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3),
                        np.array([0.0, 0.0, -9.8]), False)


def test_windows_start_after_their_trigger_and_end_after_their_duration():
    fi = injector('[[faults.gps_outage]]\nstart_s = 2.0\nduration_s = 1.5\nafter_phase = "descend"\n')
    assert fi.step(0.0, "approach") == [] and fi.step(5.0, "align") == []
    assert fi.step(10.0, "descend") == []  # the trigger: the fault starts 2 s later
    (t_on, text), = fi.step(12.0, "descend")
    assert t_on == 12.0 and text.startswith("fault start: gps_outage[0]")
    assert fi.active_count(12.0) == 1 and fi.active_count(13.49) == 1 and fi.active_count(13.5) == 0
    (t_off, text), = fi.step(13.5, "final")
    assert t_off == 13.5 and text == "fault end: gps_outage[0]"
    rep, = fi.report()
    assert rep["start_s"] == 12.0 and rep["end_s"] == 13.5 and rep["kind"] == "gps_outage"


def test_gps_glitch_steps_the_fixes_and_an_outage_drops_them():
    fi = injector('[[faults.gps_glitch]]\noffset_m = [0.0, 5.0, 0.0]\nstart_s = 3.0\nduration_s = 3.0\n'
                  '[[faults.gps_outage]]\nstart_s = 10.0\nduration_s = 1.0\n')
    fix = lambda t: GpsSample(t, np.array([1.0, 2.0, -3.0]), np.zeros(3), 0.6, 0.05)  # noqa: E731
    assert np.array_equal(fi.gps(fix(2.9)).p_w, [1.0, 2.0, -3.0])
    assert np.array_equal(fi.gps(fix(3.0)).p_w, [1.0, 7.0, -3.0])
    assert np.array_equal(fi.gps(fix(6.0)).p_w, [1.0, 2.0, -3.0])
    assert fi.gps(fix(10.5)) is None and fi.gps(fix(11.0)) is not None
    assert [r["effects"] for r in fi.report()] == [{"fixes_offset": 1}, {"fixes_lost": 1}]


def test_imu_bias_step_and_compass_offset_add_to_the_samples():
    fi = injector('[[faults.imu_bias_step]]\naccel_mps2 = [0.2, 0.0, 0.0]\ngyro_dps = [0.0, 0.0, 1.0]\nstart_s = 1.0\n'
                  '[[faults.compass_offset]]\noffset_deg = 170.0\nstart_s = 1.0\n')
    s = ImuSample(1.0, (0.0, 0.0, -9.8), (0.0, 0.0, 0.0))
    out = fi.imu(s)
    assert out.f_b == pytest.approx((0.2, 0.0, -9.8)) and out.omega_b == pytest.approx((0.0, 0.0, math.radians(1.0)))
    assert fi.imu(ImuSample(0.5, s.f_b, s.omega_b)) == ImuSample(0.5, s.f_b, s.omega_b)
    h = fi.heading(HeadingSample(1.0, math.radians(20.0)))
    assert h.yaw == pytest.approx(math.radians(190.0 - 360.0))  # wrapped to (−π, π]


def test_frame_drops_follow_their_rate_and_bursts_their_length():
    n = 4000
    fi = injector('[[faults.frame_drop]]\nprobability = 0.2\n')
    frame0 = GeometricCamera(CameraModel.from_fov(), np.random.default_rng(0)).capture(above_pad(0.0), fi.pads, 0)
    frames = [dataclasses.replace(frame0, t=k / 10.0, index=k) for k in range(n)]  # the drops ignore the pixels
    lost = sum(fi.frame(f) is None for f in frames)
    # Binomial(4000, 0.2): σ = 25 frames; 4σ either side.
    assert abs(lost - 0.2 * n) <= 4 * math.sqrt(n * 0.2 * 0.8)
    fi = injector('[[faults.frame_drop]]\nprobability = 0.0\nburst_frames = 10\nburst_rate_hz = 0.1\n')
    seq = [fi.frame(f) is None for f in frames]
    runs, k = [], 0
    while k < n:
        if seq[k]:
            j = k
            while j < n and seq[j]:
                j += 1
            runs.append(j - k)
            k = j
        else:
            k += 1
    # Poisson bursts at 0.1 Hz over 400 s: 40 expected (σ 6.3); each 10 frames, two overlapping only by chance.
    assert 40 - 4 * 6.4 <= len(runs) <= 40 + 4 * 6.4
    assert all(r % 10 == 0 for r in runs)


def test_a_frozen_camera_repeats_the_last_frame_with_new_times():
    fi = injector('[[faults.camera_freeze]]\nstart_s = 0.5\nduration_s = 0.3\n')
    cam = GeometricCamera(CameraModel.from_fov(), np.random.default_rng(0))
    frames = [fi.frame(cam.capture(above_pad(k / 10.0), fi.pads, k)) for k in range(10)]
    last_good = frames[4].points_px
    for k in (5, 6, 7):
        assert frames[k].t == k / 10.0 and frames[k].index == k
        assert np.array_equal(frames[k].points_px, last_good)
    assert not np.array_equal(frames[8].points_px, last_good)  # fresh noise again


def test_latency_jitter_is_bounded_and_varies():
    fi = injector('[[faults.latency_jitter]]\nmax_extra_s = 0.08\n')
    x = np.array([fi.latency_extra(k / 10.0) for k in range(2000)])
    assert x.min() >= 0.0 and x.max() <= 0.08
    assert x.mean() == pytest.approx(0.04, abs=4 * 0.08 / math.sqrt(12 * 2000))  # uniform: σ/√n


def test_led_faults_change_what_the_cameras_see():
    text = ('[[faults.dead_marker]]\npad = "pad"\nmarker = "B"\n[[faults.marker_blink]]\npad = "pad"\nmarker = "Z"\n'
            'mode = "stuck_on"\n[[faults.led_dim]]\npad = "pad"\nmarker = "A"\nfactor = 0.001\n')
    fi = injector(text)
    model = CameraModel.from_fov()
    pad = fi.pads[0]
    cam = GeometricCamera(model, np.random.default_rng(0), sigma_px=0.0)
    cam.light_hook = fi.lights
    B, Z, A = (pad.model.index(n) for n in "BZA")
    for k in range(20):  # Z (0.5 Hz, 75 % duty) is off in a quarter of its period, 5 frames: stuck on, never
        fr = cam.capture(above_pad(k / 10.0), fi.pads, k)
        seen = set(fr.truth.marker.tolist())
        assert B not in seen and Z in seen
        assert A not in seen  # 0.001 × (30/10)² = 0.009 < the geometric camera's 0.02
    # The rate fault: X (2 Hz) at half its rate is lit where a 1 Hz wave of the same duty is.
    fi = injector('[[faults.marker_blink]]\npad = "pad"\nmarker = "X"\nmode = "rate"\nrate_factor = 0.5\n')
    cam.light_hook = fi.lights
    X = pad.model.index("X")
    lit = [X in cam.capture(above_pad(k / 10.0), fi.pads, k).truth.marker for k in range(20)]
    assert lit == [(k / 10.0 * 1.0) % 1.0 < 0.6 for k in range(20)]
    # The raster camera renders a dead LED as nothing: dark at B, the other lit markers as bright as in a healthy frame.
    rm = CameraModel.from_fov(320, 240, 90.0)
    healthy = RasterCamera(rm, np.random.default_rng(1)).capture(above_pad(0.0, 12.0), fi.pads, 0).image
    fi = injector('[[faults.dead_marker]]\npad = "pad"\nmarker = "B"\n')
    sick = RasterCamera(rm, np.random.default_rng(1))
    sick.light_hook = fi.lights
    img = sick.capture(above_pad(0.0, 12.0), fi.pads, 0)
    px = np.rint(img.truth.px).astype(int)
    lit_now = img.truth.lit_fraction > 0.5
    for m in range(pad.model.n_markers):
        u, v = px[m]
        if m == B:
            assert healthy[v, u] > 100 and img.image[v, u] < 20
        elif lit_now[m]:
            assert healthy[v, u] > 100 and img.image[v, u] > 100


def test_rotor_and_gust_faults_act_in_the_jsbsim_physics():
    v = JsbsimVehicle("quad_x", 1 / 400, InitialState((0.0, 0.0, -10.0)))
    fi = injector('[[faults.rotor]]\nrotor = 1\nthrust_factor = 0.5\nstart_s = 0.1\n'
                  '[[faults.gust]]\nvelocity_ned_mps = [0.0, 4.0, 0.0]\nstart_s = 0.1\nduration_s = 0.1\n', vehicle=v)
    u = [v.hover_command] * 4
    for k in range(100):  # 0.25 s at 400 Hz, the schedule stepped every 20 ms like the loop's outer rate
        if k % 8 == 0:
            fi.step(k / 400, "approach")
        v.set_rotor_commands(u)
        v.step()
        if k == 39:
            full = v.property("landsim/rotor1/thrust-lbs")
            assert v.wind_row() == pytest.approx([0.0, 0.0, 0.0], abs=1e-9)
        if k == 60:
            assert v.wind_row()[1] == pytest.approx(4.0, abs=1e-6)
    assert v.property("landsim/rotor1/thrust-lbs") == pytest.approx(0.5 * full, rel=1e-9)
    assert v.wind_row() == pytest.approx([0.0, 0.0, 0.0], abs=1e-9)  # the gust has ended
    # Equal commands, one weak rotor: the vehicle rolls and pitches away (rotor 1 sits at the back left).
    assert np.linalg.norm(v.body_rates()[:2]) > 0.1


def test_each_fault_draws_from_its_own_generator():
    one = injector('[[faults.frame_drop]]\nprobability = 0.3\n')
    two = injector('[[faults.latency_jitter]]\nmax_extra_s = 0.1\n[[faults.frame_drop]]\nprobability = 0.3\n')
    frame0 = GeometricCamera(CameraModel.from_fov(), np.random.default_rng(0)).capture(above_pad(0.0), one.pads, 0)
    frames = [dataclasses.replace(frame0, t=k / 10.0, index=k) for k in range(200)]
    a = [one.frame(f) is None for f in frames]
    b = []
    for f in frames:
        two.latency_extra(f.t)
        b.append(two.frame(f) is None)
    assert a == b  # the jitter's draws never touch the drops'
