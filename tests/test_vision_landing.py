"""Closed-loop vision landings: JSBSim flies, the geometric camera sees the LEDs, the vision stage, the
pad-relative filter and the landing state machine close the loop. Each trial takes a few seconds."""
from __future__ import annotations

import pytest
from conftest import (  # the function behind the make_scenario fixture (module-scoped use)
    SHORT_LED_LANDING,
    scenario_from_toml,
)

from landsim.guidance.state_machine import Phase
from landsim.scenarios.loader import load_scenario
from landsim.sim.loop import Trial, TrialResult, run_trial

# led-landing shortened: 20 m from the pad at 20 m instead of 50 m at 30 m; everything else is the built-in's
# (still air, geometric camera 1024×768, 90°, 10 fps, σ 0.5 px, 50 ms vision latency, gravity-aided solver).


@pytest.fixture(scope="module")
def short_landing() -> TrialResult:
    return run_trial(scenario_from_toml(SHORT_LED_LANDING.format(compensate="true")))


def test_short_led_landing_lands_within_10_cm_of_the_pad_centre(short_landing):
    s = short_landing.summary
    assert s.outcome == "landed" and s.landed_pad == s.target_pad == "pad"
    assert s.touchdown_error_m < 0.1  # the vision landing's target: within 10 cm
    phases = [tr["to"] for tr in s.transitions]
    # The whole vision path, in order, with no search, no abort.
    assert phases == ["approach", "identify", "align", "descend", "final", "touchdown", "disarmed"]
    assert all(tr["reason"] for tr in s.transitions)
    assert s.first_detection_s is not None and s.identified_s is not None
    assert s.first_detection_s <= s.identified_s < s.landing_time_s
    assert s.landing_time_from_detection_s <= 30.0  # the landing-time target
    assert s.time_valid_s > 0.0
    # Below the last pose (the pad overflows the frame) the filter keeps fusing the markers still in view.
    assert s.vision_poses > 0 and s.bearing_updates > 0
    assert short_landing.trace.bearing_updates[-1] == s.bearing_updates  # the trace counts them as they are fused
    assert short_landing.guidance.phase == Phase.DISARMED


def test_a_pad_twice_the_default_size_lands_within_10_cm():
    # The 12 m pad (led_large): it overflows the frame below h_fit = 8 m, twice the default pad's 4 m, so partial-view
    # tracking, the marker bearings and the final phase start twice as high (12, 12 and 9 m); with the default
    # pad's fixed heights the pose was lost between 8 and 6 m and the landing searched until it aborted.
    text = SHORT_LED_LANDING.format(compensate="true").replace('file = "led_default"', 'file = "led_large"')
    s = run_trial(scenario_from_toml(text)).summary
    assert s.outcome == "landed" and s.landed_pad == s.target_pad == "pad"
    assert s.touchdown_error_m < 0.1
    assert [tr["to"] for tr in s.transitions] == ["approach", "identify", "align", "descend", "final", "touchdown",
                                                   "disarmed"]
    assert "below 9.0 m" in next(tr["reason"] for tr in s.transitions if tr["to"] == "final")
    assert s.bearing_updates > 0


def test_latency_compensation_matters_in_closed_loop(short_landing):
    # Fused at arrival instead of capture, a 50 ms-old fix is off by v·latency: 0.72–1.2 m/s of descent below 10 m
    # (Algorithm 2: 2 %/m·h of 6 m/s, then v3 = 1.2 m/s) is a 3.6–6 cm lag, well above the ~2 cm the pose noise
    # leaves below 10 m. The same seed flies both trials.
    late = run_trial(scenario_from_toml(SHORT_LED_LANDING.format(compensate="false"))).summary
    on_time = short_landing.summary
    rms_ok, rms_late = on_time.nav_error_rms_m["<10 m"], late.nav_error_rms_m["<10 m"]
    assert rms_ok <= 0.05  # the estimator's target below 10 m
    assert rms_late >= 0.5 * 1.2 * 0.05  # at least half the v3 lag
    assert rms_late >= 2.0 * rms_ok


def test_decoy_is_rejected_in_closed_loop():
    trial = Trial(load_scenario("led-landing-decoy"))
    decoy_idx = next(i for i, p in enumerate(trial.pads) if p.name == "decoy")
    seen = []  # (frame, vision output): a spy on the real stages, for scoring against the frame's truth
    capture, process = trial.camera.capture, trial.vision.process

    def capture_spy(state, pads, index):
        frame = capture(state, pads, index)
        seen.append([frame, None])
        return frame

    def process_spy(frame, att):
        out = process(frame, att)
        seen[-1][1] = out
        return out

    trial.camera.capture, trial.vision.process = capture_spy, process_spy
    s = trial.run().summary
    assert s.outcome == "landed" and s.landed_pad == s.target_pad == "pad"
    # Which pad each tracked detection really is: its centre marker D's point, looked up in the frame's truth.
    decoy_tracks, decoy_rejected, decoy_identified = set(), False, False
    for frame, out in seen:
        for st in out.tracking.tracks:
            if st.det is None:
                continue
            row = int(st.det.finder_idx[st.det.pad.center])
            if int(frame.truth.pad[row]) == decoy_idx:
                decoy_tracks.add(st.track_id)
                decoy_rejected |= st.rejected
                decoy_identified |= st.identified
        if out.tracking.target is not None:
            row = int(out.tracking.target.finder_idx[out.tracking.target.pad.center])
            assert int(frame.truth.pad[row]) != decoy_idx  # the decoy never becomes the target
    assert decoy_tracks, "the decoy must have been in view for the test to mean anything"
    assert decoy_rejected and not decoy_identified
    # Guidance held for the decoy's codes, then resumed the approach when they did not match.
    tr = [(x["from"], x["to"], x["reason"]) for x in s.transitions]
    back = [i for i, (a, b, _) in enumerate(tr) if (a, b) == ("identify", "approach")]
    assert back and "decoy" in tr[back[0]][2]
    assert ("identify", "align") in [(a, b) for a, b, _ in tr[back[0]:]]


GALE_WEAK_AIRFRAME = """
[scenario]
name = "gale-weak-airframe"
duration_s = 40.0
seed = 5

[start]
position_m = [-20.0, 0.0, -20.0]

[[pads]]
name = "pad"
file = "led_default"
position_m = [0.0, 0.0]
target = true

[wind]
velocity_ned_mps = [0.0, 10.0, 0.0]
turbulence = "milspec"
severity = 5

[camera]
enabled = true

[guidance]
mode = "vision-landing"
cruise_height_m = 20.0
abort_action = "gps-land"

[control]
tilt_max_deg = 8.0
"""


def test_a_gale_the_airframe_cannot_hold_ends_in_an_abort_that_says_so():
    # 10 m/s of wind needs 2.45 m/s² against the quad's drag; at 8° of tilt the wind-holding authority is
    # 0.6 · g · tan 8° = 0.83 m/s². The landing must abort with that reason, hold (not land on GPS), never touch down.
    s = run_trial(scenario_from_toml(GALE_WEAK_AIRFRAME)).summary
    assert s.outcome == "aborted", s.outcome
    assert "more than the airframe can hold" in s.abort_reason and "climbing to hold" in s.abort_reason
    assert s.touchdown_error_m is None and s.landed_pad is None


def test_a_landing_with_a_fifth_of_the_markers_missed_lands_on_the_target():
    # Each visible marker is missed in 20 % of the frames: the pad is still detected (finders may be missing), its
    # blink codes still decoded (a miss is unknown, not off), and the landing ends on the target within 10 cm.
    text = SHORT_LED_LANDING.format(compensate="true").replace("latency_s = 0.05", "latency_s = 0.05\ndropout = 0.2")
    s = run_trial(scenario_from_toml(text)).summary
    assert s.outcome == "landed", (s.outcome, s.abort_reason)
    assert s.touchdown_error_m < 0.1
    assert s.identified_s is not None and s.identified_s - s.first_detection_s < 10.0
