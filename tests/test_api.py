"""The library API (landsim/__init__.py): lazy names, and the three calls on a real (short) scenario file."""
from __future__ import annotations

import inspect
import json
import math
import subprocess
import sys

import pytest

import landsim
from landsim.core.errors import ConfigError
from landsim.sensors.navigation import GpsConfig

#: A 2 s hover at 10 m in still air: the cheapest full trial (JSBSim, sensors, estimators, controller).
HOVER_2S = """
[scenario]
name = "hover-2s"
duration_s = 2.0
seed = 4
[start]
position_m = [0.0, 0.0, -10.0]
[guidance]
mode = "hold"
"""


@pytest.fixture(scope="module")
def hover_path(tmp_path_factory):
    p = tmp_path_factory.mktemp("api") / "hover-2s.toml"
    p.write_text(HOVER_2S, encoding="utf-8")
    return str(p)


def _modules_after(*statements: str) -> list[set[str]]:
    """The modules loaded after each statement, run in order in one fresh interpreter."""
    code = "import json, sys\nsnaps = []\n" + "".join(f"{st}\nsnaps.append(sorted(sys.modules))\n" for st in statements)
    code += "print(json.dumps(snaps))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60)
    return [set(m) for m in json.loads(out.stdout)]


def test_importing_the_package_or_an_onboard_subpackage_loads_neither_jsbsim_nor_opencv():
    statements = ["import landsim", "import landsim.guidance", "import landsim.estimator.gps_nav",
                  "import landsim.vision.blobs"]
    snaps = _modules_after(*statements)
    for st, mods in zip(statements[:3], snaps[:3]):
        heavy = sorted(m for m in mods if m.split(".")[0] in ("jsbsim", "cv2") or m.startswith("landsim.sim"))
        assert heavy == [], st
    # The probe sees what is imported: each subpackage shows up once imported, and the API module names are not
    # loaded by `import landsim` (they load on first use, see the next test).
    assert "landsim" in snaps[0] and "landsim.guidance" not in snaps[0] and "landsim.scenarios.loader" not in snaps[0]
    assert "landsim.guidance" in snaps[1] and "landsim.estimator.gps_nav" in snaps[2]
    assert "cv2" in snaps[3]  # the vision stage does use OpenCV: the check can see it


def test_the_public_names_and_an_unknown_one():
    assert landsim.__all__ == ["load_scenario", "run_trial", "run_campaign"]
    assert dir(landsim) == sorted(landsim.__all__)
    from landsim.scenarios.loader import load_scenario
    from landsim.sim.campaign import run_campaign
    from landsim.sim.loop import run_trial

    assert (landsim.load_scenario, landsim.run_trial, landsim.run_campaign) == (load_scenario, run_trial, run_campaign)
    with pytest.raises(AttributeError, match="no attribute 'run_trail'"):
        landsim.run_trail  # noqa: B018
    assert not hasattr(landsim, "Trial")  # the loop's internals are not the API


def test_load_scenario_reads_the_file_and_overrides_the_seed(hover_path):
    sc = landsim.load_scenario(hover_path)
    assert (sc.scenario.name, sc.scenario.seed, sc.scenario.duration_s) == ("hover-2s", 4, 2.0)
    assert sc.start.position_m == (0.0, 0.0, -10.0) and sc.guidance.mode == "hold"
    assert sc.source == hover_path
    assert landsim.load_scenario(hover_path, seed=9).scenario.seed == 9
    assert landsim.load_scenario("hover").scenario.name == "hover"  # a built-in by name
    with pytest.raises(ConfigError):
        landsim.load_scenario("no-such-scenario")


def test_run_trial_flies_the_hover(hover_path):
    res = landsim.run_trial(landsim.load_scenario(hover_path))
    s = res.summary
    assert (s.scenario, s.seed, s.outcome, s.sim_time_s) == ("hover-2s", 4, "timeout", 2.0)  # a hold never lands
    assert s.touchdown_error_m is None
    # Logged at the default 25 Hz from t = 0 to 2 s.
    tr = res.trace
    assert tr.t[0] == 0.0 and tr.t[-1] == pytest.approx(2.0)
    assert len(tr.t) == 51
    # The vehicle holds where its GPS/IMU estimate says the start is: off by the first fix's error, per axis σ_h =
    # √(drift_h² + noise_h²) horizontally and σ_v = √(drift_v² + noise_v²) vertically. 4× the rms of the 3-D error
    # (5.5 m) bounds it with probability far above 1 − 10⁻³ for a Gaussian; 0.5 m more for the controller's error.
    g = GpsConfig()
    rms = math.sqrt(2 * (g.drift_h**2 + g.noise_h**2) + g.drift_v**2 + g.noise_v**2)
    assert s.hold_error_max_m is not None and s.hold_error_max_m < 4 * rms + 0.5
    assert abs(tr.p_true[-1, 2] + 10.0) < 4 * math.hypot(g.drift_v, g.noise_v) + 0.5  # still near 10 m up


def test_run_campaign_runs_seeded_trials_identical_to_run_trial(hover_path):
    params = inspect.signature(landsim.run_campaign).parameters
    assert list(params)[:2] == ["scenarios", "trials"]
    recs = landsim.run_campaign([hover_path], 2, seed0=77, workers=1)
    assert list(recs) == [hover_path]
    assert [r.seed for r in recs[hover_path]] == [77, 78]
    # Each record is the trial run_trial gives for that seed (deterministic in scenario and seed).
    from landsim.sim.scoring import TIMING_FIELDS

    one = landsim.run_trial(landsim.load_scenario(hover_path, seed=78)).summary.deterministic()
    rec = {k: v for k, v in recs[hover_path][1].summary.items() if k not in TIMING_FIELDS}
    assert rec == one
    assert recs[hover_path][0].summary["hold_error_max_m"] != rec["hold_error_max_m"]  # different seeds differ
    with pytest.raises(ConfigError):
        landsim.run_campaign(["no-such-scenario"], 1, workers=1)  # bad names fail before any trial
