"""examples/companion_precland.py lands the built-in offboard trial from LANDING_TARGET alone: landsim runs in this
process (`landsim.cli.main`), the example (pymavlink only) in another, over a real TCP socket, in lockstep."""
from __future__ import annotations

import importlib.util
import json
import math
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from landsim.cli import main
from landsim.core.messages import NavEstimate
from landsim.core.rotations import euler_to_dcm, euler_to_quat
from landsim.mavlink.codec import Packer
from landsim.mavlink.codec import mavlink2 as M
from landsim.mavlink.telemetry import OnboardState, TargetEstimate, Telemetry

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "companion_precland.py"
#: "On the target": within 0.2 m of the pad's centre (the LED pad's half-side is 3 m).
MAX_ERROR_M = 0.2


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_the_companion_lands_on_the_target_from_landing_target_alone(tmp_path):
    port, out = free_tcp_port(), tmp_path / "run"
    # The example connects with retries (pymavlink's), so it may start before landsim listens.
    comp = subprocess.Popen([sys.executable, str(EXAMPLE), f"tcp:127.0.0.1:{port}"], stderr=subprocess.PIPE, text=True)
    try:
        assert main(["run", "offboard-landing", "--mavlink", f"tcpin:127.0.0.1:{port}", "--out", str(out), "--no-rrd",
                     "--quiet", "--mavlink-wait", "120"]) == 0  # a loaded machine may start the example slowly
        _, err = comp.communicate(timeout=60)
    finally:
        if comp.poll() is None:
            comp.kill()
    assert comp.returncode == 0 and "landed and disarmed" in err, err
    s = json.loads((out / "summary.json").read_text())
    assert s["outcome"] == "landed" and s["landed_pad"] == s["target_pad"] == "pad"
    assert s["touchdown_error_m"] <= MAX_ERROR_M
    assert [t["to"] for t in s["transitions"]][1:] == ["offboard", "touchdown", "disarmed"]  # flown all the way down
    stats = json.loads((out / "mavlink.json").read_text())
    assert stats["commander"] == {"sysid": 1, "compid": 191} and stats["lockstep_ticks"] > 50
    assert stats["inbound"].get("refused_by_guidance", 0) == 0


def load_example():  # noqa: ANN201
    spec = importlib.util.spec_from_file_location("companion_precland", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("rpy_deg", [(0.0, 0.0, 0.0), (4.0, -6.0, 120.0)])
def test_the_companion_reads_ardupilots_angle_form_back_into_the_target_offset(rpy_deg):
    # landsim's angle form and the example's reading of it (with ATTITUDE) agree on where the pad is, tilted or not.
    ex = load_example()
    rpy = [math.radians(a) for a in rpy_deg]
    R_wb = euler_to_dcm(*rpy)
    p_l = np.array([-1.5, 0.7, -6.0])  # the body in the pad frame (pad yaw 0: the world axes)
    z3, I3 = np.zeros(3), np.eye(3)
    est = NavEstimate(0.0, p_l, z3, I3, I3, 0.0, 0.0, R_wb, "vision", z3, z3, 0.0, True, 0.0, 0.0, 0, z3, 0.0)
    st = OnboardState(1.0, tuple(euler_to_quat(*rpy)), (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, "offboard", (),
                      TargetEstimate.from_nav(est, 3.0))
    rx = M.MAVLink(None, 255, 0)
    msgs = [rx.parse_char(p) for p in Telemetry(Packer(1, 1), 4, "angle").tick(st)]
    lt = next(m for m in msgs if m.get_type() == "LANDING_TARGET")
    att = next(m for m in msgs if m.get_type() == "ATTITUDE")
    assert ex.rel_from_angles(lt, att) == pytest.approx(-p_l, abs=1e-4)
    assert ex.descent_speed(6.0, 0.5) > 0.0 and ex.descent_speed(6.0, 1.0) == 0.0  # descends only when centred
