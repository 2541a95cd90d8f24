"""The [faults] section: every kind parses with its ranges, and a fault naming something the scenario lacks is
refused with the field and the fix."""
from __future__ import annotations

import pytest
from conftest import SHORT_LED_LANDING, scenario_from_toml

from landsim.core.errors import ConfigError
from landsim.faults.config import KINDS, FaultsConfig

BASE = SHORT_LED_LANDING.format(compensate="true")

EVERY_KIND = """
[[faults.dead_marker]]
pad = "pad"
marker = "B"
[[faults.marker_blink]]
pad = "pad"
marker = "X"
mode = "rate"
rate_factor = 2.0
start_s = 5.0
duration_s = 2.0
[[faults.led_dim]]
pad = "pad"
factor = 0.2
[[faults.frame_drop]]
probability = 0.2
burst_frames = 10
[[faults.camera_freeze]]
start_s = 3.0
duration_s = 1.0
[[faults.latency_jitter]]
max_extra_s = 0.05
[[faults.gps_glitch]]
offset_m = [0.0, 5.0, 0.0]
duration_s = 3.0
[[faults.gps_outage]]
start_s = 10.0
[[faults.imu_bias_step]]
accel_mps2 = [0.1, 0.0, 0.0]
gyro_dps = [0.0, 0.0, 0.5]
[[faults.compass_offset]]
offset_deg = 10.0
[[faults.rotor]]
rotor = 3
thrust_factor = 0.7
after_phase = "descend"
[[faults.gust]]
velocity_ned_mps = [0.0, 3.0, 0.0]
after_phase = "final"
"""


def test_every_kind_parses_in_order():
    sc = scenario_from_toml(BASE + EVERY_KIND)
    kinds = [k for k, _, _ in sc.faults.entries()]
    assert kinds == list(KINDS)  # one of each, listed in the summary's order
    assert sc.faults.rotor[0].after_phase == "descend" and sc.faults.rotor[0].duration_s is None
    assert sc.faults.gps_glitch[0].offset_m == (0.0, 5.0, 0.0)
    assert FaultsConfig().entries() == []  # none by default


@pytest.mark.parametrize("text, field, words", [
    ('[[faults.dead_marker]]\npad = "nope"\nmarker = "B"\n', "faults.dead_marker[0].pad", "no pad named 'nope'"),
    ('[[faults.dead_marker]]\npad = "pad"\nmarker = "Q"\n', "faults.dead_marker[0].marker", "no marker 'Q'"),
    ('[[faults.marker_blink]]\npad = "pad"\nmarker = "B"\n', "faults.marker_blink[0].marker", "no active marker 'B'"),
    ('[[faults.rotor]]\nrotor = 4\n', "faults.rotor[0].rotor", "4 rotors"),
    ('[[faults.gps_glitch]]\nduration_s = 0.0\n', "faults.gps_glitch[0].duration_s", "zero duration"),
    ('[[faults.frame_drop]]\nprobability = 1.5\n', "faults.frame_drop[0].probability", "out of range"),
    ('[[faults.gust]]\nafter_phase = "landing"\n', "faults.gust[0].after_phase", "must be one of"),
    ('[[faults.gust]]\nspeed = 3.0\n', "faults.gust[0].speed", "unknown key"),
])
def test_bad_faults_are_refused_with_the_field(text, field, words):
    with pytest.raises(ConfigError) as e:
        scenario_from_toml(BASE + text)
    assert e.value.field == field
    assert words in e.value.message


def test_a_camera_fault_needs_the_camera():
    text = BASE.replace("enabled = true", "enabled = false").replace('mode = "vision-landing"', 'mode = "gps-landing"')
    with pytest.raises(ConfigError) as e:
        scenario_from_toml(text + "[[faults.frame_drop]]\nprobability = 0.1\n")
    assert e.value.field == "faults.frame_drop[0]" and "needs the camera" in e.value.message
