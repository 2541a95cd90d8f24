"""`landsim run`'s MAVLink options: a .tlog of every run that pymavlink reads back, the bind warning, bad options."""
from __future__ import annotations

import json
import socket

import pytest

from landsim.cli import main
from landsim.mavlink.codec import mavlink2 as M
from landsim.mavlink.telemetry import ascii_text
from pymavlink import mavutil  # after landsim.mavlink: MAVLINK20 is set

#: A GPS landing from 3 m up, 1 m off the pad: every phase in about 8 s of simulated time.
SHORT_GPS_LANDING = """
[scenario]
name = "short-gps-landing"
duration_s = 30.0
seed = 2
[start]
position_m = [-1.0, 0.0, -3.0]
[[pads]]
name = "pad"
position_m = [0.0, 0.0]
target = true
[guidance]
mode = "gps-landing"
cruise_height_m = 3.0
settle_s = 0.5
"""


@pytest.fixture
def short(tmp_path):
    p = tmp_path / "short.toml"
    p.write_text(SHORT_GPS_LANDING)
    return p


def read_tlog(path) -> list:  # noqa: ANN001
    log = mavutil.mavlink_connection(str(path))
    out = []
    while (m := log.recv_match()) is not None:
        out.append(m)
    return out


def test_every_run_writes_a_tlog_with_each_transition_and_its_reason(short, tmp_path):
    out = tmp_path / "run"
    assert main(["run", str(short), "--out", str(out), "--no-rrd", "--quiet"]) == 0
    s = json.loads((out / "summary.json").read_text())
    msgs = read_tlog(out / "trial.tlog")
    hb = [m for m in msgs if m.get_type() == "HEARTBEAT"]
    assert len(hb) == pytest.approx(s["sim_time_s"], abs=1.5)  # 1 Hz of simulated time
    assert hb[0].base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED and not hb[-1].base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert max(m._timestamp for m in msgs) == pytest.approx(s["sim_time_s"], abs=0.2)  # stamped with simulated time
    texts, chunks = [], {}
    for m in msgs:
        if m.get_type() == "STATUSTEXT":
            if m.id == 0:
                texts.append(m.text)
            else:
                chunks.setdefault(m.id, []).append(m.text)
    texts += ["".join(c) for c in chunks.values()]
    want = [ascii_text(f"{t['from']} -> {t['to']}: {t['reason']}").decode() for t in s["transitions"][1:]]
    assert len(want) >= 3 and sorted(texts) == sorted(want)
    assert any("land detector" in t for t in texts)
    assert not (out / "mavlink.json").exists()  # no link, no link statistics


def test_no_tlog_writes_none(short, tmp_path):
    out = tmp_path / "run"
    assert main(["run", str(short), "--out", str(out), "--no-rrd", "--quiet", "--no-tlog"]) == 0
    assert (out / "summary.json").exists() and not (out / "trial.tlog").exists()


def test_a_link_that_binds_beyond_loopback_warns(short, tmp_path, capsys):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = tmp_path / "run"
    assert main(["run", str(short), "--out", str(out), "--no-rrd", "--quiet", "--mavlink", f"udpin:0.0.0.0:{port}"]) == 0
    err = capsys.readouterr().err
    assert "not on loopback" in err and "0.0.0.0" in err
    stats = json.loads((out / "mavlink.json").read_text())
    assert stats["packets_out"] > 0 and stats["commander"] is None


def _status(argv):  # noqa: ANN001, ANN202
    try:
        return main(argv)
    except SystemExit as e:
        return e.code


@pytest.mark.parametrize("extra,words", [
    (["--mavlink", "serial:/dev/ttyS0"], "--mavlink"),
    (["--mavlink-key", "key.txt"], "needs a link"),
    (["--mavlink", "udpout:127.0.0.1:14550", "--mavlink-key", "missing.key"], "cannot read the MAVLink signing key"),
    (["--mavlink", "udpout:127.0.0.1:14550", "--realtime", "0"], "--realtime"),
    (["--landing-target", "sideways"], "invalid choice"),
])
def test_bad_mavlink_options_exit_2_with_a_message(short, tmp_path, monkeypatch, capsys, extra, words):
    monkeypatch.chdir(tmp_path)
    assert _status(["run", str(short), "--out", str(tmp_path / "r"), "--quiet", "--no-rrd", *extra]) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err
