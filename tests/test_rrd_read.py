"""Tests of sim/rrd_read.py (the reader): read_back, read_column, read_scalars, read_static, is_finalised,
blueprint_views and replay, on small recordings written with the batch API of TrialRecorder or with plain Rerun.
Tests of the writer are in tests/test_recording.py."""
from __future__ import annotations

import subprocess
import sys
import textwrap
import uuid
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
import rerun.blueprint as rrb

import landsim.sim.rrd_read as rrd_read
from landsim.core.errors import ConfigError
from landsim.sim.recording import PadScene, TrialRecorder
from landsim.sim.rrd_read import (
    RecordingSummary,
    blueprint_views,
    is_finalised,
    read_back,
    read_column,
    read_scalars,
    read_static,
    replay,
)

RATE_HZ = 200.0
REPO = Path(__file__).resolve().parents[1]

# SPEC §2 default pad, units of a = 1.5 m, pad frame = world (yaw 0, centre at the origin).
A_M = 1.5
NAMES = ("D", "A", "E", "C", "G", "B", "F", "X", "Y", "Z")
ROLES = ("finder",) * 7 + ("active",) * 3
XY_A = np.array([[0, 0], [2, -2], [2, 2], [-2, 2], [-2, -2], [-1, 1], [-1, -1], [0, -2], [0, 2], [-1, 0]], float)
MARKERS_W = np.column_stack([A_M * XY_A, np.zeros(10)])

N_ROWS = 50
N_FRAMES = 3


@pytest.fixture(scope="module")
def small(tmp_path_factory) -> Path:
    """A finalised 0.25 s trial: the LED pad, 50 level poses in two batches, rotor commands, 3 camera frames."""
    path = tmp_path_factory.mktemp("rrd") / "small.rrd"
    t = np.arange(N_ROWS) / RATE_HZ
    p = np.column_stack([t, np.zeros(N_ROWS), np.full(N_ROWS, -5.0)])
    q = np.tile([1.0, 0.0, 0.0, 0.0], (N_ROWS, 1))
    with TrialRecorder(path, recording_name="small") as rec:
        rec.log_scene([PadScene("led", True, np.zeros(3), 0.0, 4 * A_M, NAMES, ROLES, MARKERS_W)], None)
        for a, b in ((0, 30), (30, N_ROWS)):
            rec.log_vehicle_batch(t[a:b], p[a:b], q[a:b])
            rec.log_rotors_batch(t[a:b], np.column_stack([t[a:b], 2 * t[a:b], np.zeros(b - a), np.ones(b - a)]))
        for k in range(N_FRAMES):
            rec.log_camera_frame(0.1 * k, k, points_px=np.array([[1.0, 2.0]]), labels=["D"])
        rec.log_event(t[-1], "end")
    return path


def _plain(path: Path, *, blueprint: rrb.Blueprint | None = None, footer: bool = True) -> Path:
    """A recording written with plain Rerun (application 'other'): scalars logged out of time order on sim_time,
    points on a sequence timeline, one static entity."""
    stream = rr.RecordingStream("other", recording_id=uuid.uuid4())
    stream.save(path, default_blueprint=blueprint, write_footer=footer)
    for t, v in ((0.3, 3.0), (0.1, 1.0), (0.2, 2.0)):
        stream.set_time("sim_time", duration=t)
        stream.log("plots/s", rr.Scalars([v, -v]))
    stream.reset_time()
    for frame, x in ((5, 50.0), (2, 20.0)):
        stream.set_time("camera_frame", sequence=frame)
        stream.log("cam/points", rr.Points2D([[x, 0.0]]))
    stream.log("fixed", rr.Points3D([[1.0, 2.0, 3.0]]), static=True)
    stream.disconnect()
    return path


def test_read_back_counts_rows_per_entity_and_timeline(small: Path) -> None:
    s = read_back(small)
    assert isinstance(s, RecordingSummary)
    assert s.application_id == "landsim" and s.has_blueprint
    assert not any(e.startswith(("/", "__")) for e in s.entity_paths)  # no leading '/', no __properties
    assert {"world/vehicle/true", "plots/rotors/cmd", "world/pads/led/markers", "events"} <= s.entity_paths
    r = s.rows
    assert r[("world/vehicle/true", "sim_time")] == N_ROWS  # summed over the two batches' chunks
    assert r[("plots/rotors/cmd", "sim_time")] == N_ROWS
    assert r[("plots/rotors/cmd", "static")] == 1
    assert r[("world/pads/led/markers", "static")] == 1
    assert r[("world/vehicle/true/camera/detections", "camera_frame")] == N_FRAMES
    assert r[("events", "sim_time")] == 1


def test_read_back_of_a_plain_rerun_file(tmp_path: Path) -> None:
    s = read_back(_plain(tmp_path / "plain.rrd"))
    assert s.application_id == "other" and not s.has_blueprint
    assert s.entity_paths == {"plots/s", "cam/points", "fixed"}
    assert s.rows[("plots/s", "sim_time")] == 3
    assert s.rows[("cam/points", "camera_frame")] == 2
    assert s.rows[("fixed", "static")] == 1
    assert ("fixed", "sim_time") not in s.rows


def test_read_column_sorts_by_time_and_reads_sequence_timelines(tmp_path: Path) -> None:
    path = _plain(tmp_path / "plain.rrd")
    t, v = read_scalars(path, "plots/s")
    np.testing.assert_allclose(t, [0.1, 0.2, 0.3], atol=1e-9)  # logged 0.3, 0.1, 0.2; durations come back in s
    np.testing.assert_array_equal(v, [[1.0, -1.0], [2.0, -2.0], [3.0, -3.0]])  # (n, k) with k = 2 lines
    frames, pos = read_column(path, "/cam/points", "Points2D:positions", "camera_frame")  # leading '/' is fine
    np.testing.assert_array_equal(frames, [2.0, 5.0])  # sequence values as they are, not scaled
    assert pos == [[[20.0, 0.0]], [[50.0, 0.0]]]
    # Another timeline, another component or an absent entity: nothing.
    for args in (("cam/points", "Points2D:positions", "sim_time"), ("plots/s", "Points2D:positions"),
                 ("nope", "Scalars:scalars")):
        t_none, v_none = read_column(path, *args)
        assert t_none.shape == (0,) and v_none == []


def test_read_column_of_a_trial_rotor_column(small: Path) -> None:
    t, cmd = read_scalars(small, "plots/rotors/cmd")
    t_ref = np.arange(N_ROWS) / RATE_HZ
    np.testing.assert_allclose(t, t_ref, atol=1e-9)
    np.testing.assert_allclose(cmd, np.column_stack([t_ref, 2 * t_ref, np.zeros(N_ROWS), np.ones(N_ROWS)]))


def test_read_static_returns_the_pad_markers(small: Path, tmp_path: Path) -> None:
    pos = read_static(small, "world/pads/led/markers", "Points3D:positions")[-1]
    np.testing.assert_allclose(pos, MARKERS_W, atol=1e-6)  # stored as float32; metre-scale values
    assert read_static(small, "world/pads/led/markers", "Points3D:labels")[-1] == list(NAMES)
    assert read_static(small, "world/vehicle/true", "Transform3D:translation") == []  # temporal only
    assert read_static(_plain(tmp_path / "plain.rrd"), "fixed", "Points3D:positions") == [[[1.0, 2.0, 3.0]]]


def test_closed_file_is_finalised_and_others_are_not(small: Path, tmp_path: Path) -> None:
    assert is_finalised(small)
    assert is_finalised(_plain(tmp_path / "with_footer.rrd"))
    no_footer = _plain(tmp_path / "no_footer.rrd", footer=False)
    assert not is_finalised(no_footer)
    assert read_back(no_footer).rows[("plots/s", "sim_time")] == 3  # still readable
    assert not is_finalised(tmp_path / "missing.rrd")
    bad = tmp_path / "bad.rrd"
    bad.write_bytes(b"not a recording")
    assert not is_finalised(bad)


def test_hard_kill_leaves_a_readable_file_without_footer(tmp_path: Path) -> None:
    path = tmp_path / "killed.rrd"
    script = textwrap.dedent(
        f"""
        import time, numpy as np
        from pathlib import Path
        from landsim.sim.recording import TrialRecorder
        rec = TrialRecorder(Path({str(path)!r}), recording_name="killed", flush_every=1000)
        t = np.arange(1500) / 200.0
        p = np.column_stack([np.arange(1500.0), np.zeros(1500), np.full(1500, -10.0)])
        q = np.tile([1.0, 0, 0, 0], (1500, 1))
        for a in (0, 1000):
            rec.log_vehicle_batch(t[a:a + 1000], p[a:a + 1000], q[a:a + 1000])
        rec.flush()
        rec.rec.flush(timeout_sec=10.0)  # wait until the rows are in the file
        print("ready", flush=True)
        while True:
            time.sleep(0.05)
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", script], cwd=REPO, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        proc.kill()  # SIGKILL: no close(), no footer
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert not is_finalised(path)
    assert read_back(path).rows[("world/vehicle/true", "sim_time")] == 1500
    t, trans = read_column(path, "world/vehicle/true", "Transform3D:translation")
    assert len(t) == 1500 and trans[-1] == [[1499.0, 0.0, -10.0]]


def test_missing_or_broken_file_is_a_config_error(tmp_path: Path) -> None:
    missing, bad = tmp_path / "nope.rrd", tmp_path / "bad.rrd"
    bad.write_bytes(b"not a recording")
    readers = (read_back, lambda p: read_column(p, "a", "b"), lambda p: read_static(p, "a", "b"), blueprint_views)
    for read in readers:
        with pytest.raises(ConfigError, match="no such recording file") as e:
            read(missing)
        assert e.value.path == str(missing)
        with pytest.raises(ConfigError, match="not a readable Rerun recording") as e:
            read(bad)
        assert e.value.path == str(bad)


def test_blueprint_views_lists_class_and_origin(small: Path, tmp_path: Path) -> None:
    bp = rrb.Blueprint(rrb.Horizontal(rrb.Spatial3DView(origin="fixed", name="3d"),
                                      rrb.TimeSeriesView(origin="plots/s", name="ts")))
    views = blueprint_views(_plain(tmp_path / "bp.rrd", blueprint=bp))
    assert sorted(views) == [("3D", "fixed"), ("TimeSeries", "plots/s")]
    assert blueprint_views(_plain(tmp_path / "no_bp.rrd")) == []
    assert ("2D", "world/vehicle/true/camera") in blueprint_views(small)  # the recorder's default layout


def test_replay_missing_or_broken_file_exits_2(tmp_path: Path, capsys) -> None:
    assert replay(tmp_path / "nope.rrd") == 2
    assert "no such recording file" in capsys.readouterr().err
    bad = tmp_path / "bad.rrd"
    bad.write_bytes(b"not a recording")
    assert replay(bad) == 2
    assert "not a readable Rerun recording" in capsys.readouterr().err


def test_replay_without_display_exits_2(small: Path, monkeypatch, capsys) -> None:
    if not sys.platform.startswith("linux"):
        pytest.skip("the display check is Linux-only")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert replay(small) == 2
    assert "no display" in capsys.readouterr().err


class _FakeViewer:
    """Stands in for subprocess.Popen of the viewer: records the call; wait() times out or returns ``rc``."""

    calls: list[tuple[list[str], dict]] = []
    rc: int | None = None

    def __init__(self, args, env=None) -> None:
        _FakeViewer.calls.append((list(args), dict(env or {})))

    def wait(self, timeout: float) -> int:
        if _FakeViewer.rc is None:
            raise subprocess.TimeoutExpired("rerun", timeout)
        return _FakeViewer.rc


def test_replay_starts_the_viewer_and_reports_its_failure(small: Path, monkeypatch, capsys) -> None:
    monkeypatch.setattr(rrd_read, "check_viewer_available", lambda: "/opt/rerun")
    monkeypatch.setattr(rrd_read.subprocess, "Popen", _FakeViewer)
    _FakeViewer.calls = []
    _FakeViewer.rc = None  # still running after 3 s: the viewer is up
    assert replay(small) == 0
    (args, env), = _FakeViewer.calls
    assert args == ["/opt/rerun", str(small)] and env["RERUN_APP_ONLY"] == "true"
    _FakeViewer.rc = 1  # the viewer died at once (no window)
    assert replay(small) == 2
    assert "exited with status 1" in capsys.readouterr().err

    def no_exe(*args, **kwargs):
        raise OSError("exec format error")

    monkeypatch.setattr(rrd_read.subprocess, "Popen", no_exe)
    assert replay(small) == 2
    assert "cannot start the Rerun viewer '/opt/rerun': exec format error" in capsys.readouterr().err
