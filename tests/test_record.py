"""Recording: every frame written as candump lines, flushed within a second, safe names."""

from __future__ import annotations

import asyncio
import datetime as dt
import os
import re
import time
from pathlib import Path

from canwatch.candump import format_line
from canwatch.config import Settings
from canwatch.live import LiveRuntime
from canwatch.monitor.factory import build_monitor
from canwatch.pipeline import Pipeline
from canwatch.record import (
    FLUSH_INTERVAL,
    Recorder,
    RecordingStore,
    clock_recording_name,
    heartbeat_recording_name,
    unique_path,
)
from canwatch.sources.readers import open_log
from canwatch.sources.replay import ReplaySource
from tests.scenario import HEARTBEAT, heartbeat_payload, periodic
from tests.test_api import robot_frames, wait_until, write_robot_log


def test_recorder_writes_every_frame_as_candump(tmp_path: Path) -> None:
    frames = robot_frames()
    path = tmp_path / "r.log"
    recorder = Recorder.create(path)
    for i in range(0, len(frames), 37):
        recorder.write(frames[i : i + 37])
    recorder.stop()
    assert recorder.frames == len(frames)
    text = path.read_text()
    assert text == "".join(format_line(f) for f in frames)
    with open_log(path) as reader:
        back = list(reader)
    assert reader.stats.bad_lines == 0
    assert [(f.bus, f.arbitration_id, f.data, f.is_error, f.is_extended) for f in back] == [
        (f.bus, f.arbitration_id, f.data, f.is_error, f.is_extended) for f in frames
    ]
    assert all(abs(a.timestamp - b.timestamp) < 1e-6 for a, b in zip(back, frames, strict=True))


def test_recorder_flushes_whole_lines_within_a_second(tmp_path: Path) -> None:
    frames = robot_frames()[:25]
    path = tmp_path / "r.log"
    recorder = Recorder.create(path)
    recorder.write(frames)
    assert path.stat().st_size == 0  # buffered: one write per second, not per batch
    time.sleep(FLUSH_INTERVAL + 0.05)
    recorder.tick()
    # while still recording, the file is a valid log of every frame so far
    assert path.read_text() == "".join(format_line(f) for f in frames)
    assert recorder.active
    recorder.stop()
    recorder.stop()  # twice is fine
    assert len(path.read_text().splitlines()) == 25


def test_recorder_never_overwrites(tmp_path: Path) -> None:
    (tmp_path / "a.log").write_text("keep\n")
    assert unique_path(tmp_path, "a.log") == tmp_path / "a_2.log"
    (tmp_path / "a_2.log").write_text("keep\n")
    assert unique_path(tmp_path, "a.log") == tmp_path / "a_3.log"
    try:
        Recorder.create(tmp_path / "a.log")
    except FileExistsError:
        pass
    else:
        raise AssertionError("an existing file was opened for recording")
    assert (tmp_path / "a.log").read_text() == "keep\n"


def _monitor_with_heartbeat(**hb: object) -> LiveRuntime:
    runtime = LiveRuntime(Settings(), sources=[])
    data = heartbeat_payload(**hb)  # type: ignore[arg-type]
    Pipeline(runtime.monitor).feed(periodic(HEARTBEAT, 1000.0, 1000.1, 0.02, data, bus="can_s0"))
    return runtime


def test_name_from_the_heartbeat() -> None:
    # the controller's clock set (within a day of this host's): its date names the file
    today = dt.datetime.now(dt.UTC) - dt.timedelta(hours=3)
    day = today.strftime("%Y-%m-%d")
    runtime = _monitor_with_heartbeat(match_number=42, replay=1, tournament=2, when=today)
    assert heartbeat_recording_name(runtime.monitor) == f"{day}_Q42_r1.log"
    runtime = _monitor_with_heartbeat(match_number=7, replay=2, tournament=3, when=today)
    assert heartbeat_recording_name(runtime.monitor) == f"{day}_E7_r2.log"


def test_an_unset_controller_clock_never_names_a_recording() -> None:
    """Before the Driver Station sets it, the controller's date is a default (2021-07-01
    in real logs): the host's date names the file instead."""
    unset = dt.datetime(2021, 7, 1, 17, 35, tzinfo=dt.UTC)
    runtime = _monitor_with_heartbeat(match_number=42, replay=1, tournament=2, when=unset)
    name = heartbeat_recording_name(runtime.monitor)
    assert name == f"{dt.datetime.now(dt.UTC):%Y-%m-%d}_Q42_r1.log"


def test_name_without_a_match_uses_the_clock() -> None:
    assert heartbeat_recording_name(build_monitor(Settings())) is None
    runtime = _monitor_with_heartbeat(match_number=0, tournament=0)
    assert heartbeat_recording_name(runtime.monitor) is None
    name = clock_recording_name(1_773_502_200.0)
    assert re.fullmatch(r"canwatch_\d{8}_\d{6}\.log", name)


def test_store_lists_only_its_own_files(tmp_path: Path) -> None:
    store = RecordingStore(tmp_path)
    (tmp_path / "match.log").write_text(format_line(robot_frames()[0]) * 3)
    (tmp_path / "notes.txt").write_text("x")
    (tmp_path / "dir.log").mkdir()
    os.symlink("/etc/hostname", tmp_path / "link.log")
    listed = store.list()
    assert [(i.name, i.frames, i.active) for i in listed] == [("match.log", 3, False)]
    assert store.find("link.log") is None
    assert store.find("../match.log") is None
    found = store.find("match.log")
    assert found is not None and found.path == tmp_path / "match.log"


async def test_write_error_stops_the_recording_and_monitoring_goes_on(tmp_path: Path) -> None:
    """Disk full mid-recording (/dev/full answers every write with ENOSPC)."""
    log = tmp_path / "robot.log"
    frames = write_robot_log(log)
    runtime = LiveRuntime(Settings(record_dir=tmp_path), [ReplaySource(log, speed=0)])
    full = open("/dev/full", "wb")  # noqa: SIM115 (the recorder owns and closes it)
    recorder = Recorder(full, tmp_path / "full.log", runtime.recording.failed)
    runtime.recordings.active = recorder
    await runtime.start()
    try:
        await wait_until(lambda: runtime.sources_done, 5.0)
        await wait_until(lambda: not recorder.active, FLUSH_INTERVAL + 2.0)
        assert recorder.error is not None and "No space left" in recorder.error
        assert runtime.recordings.active is None
        kinds = [e.kind for e in runtime.monitor.events.events]
        assert "recording_failed" in kinds
        assert "recording_failed" in runtime.monitor.alarms
        assert runtime.monitor.frames == len(frames)  # every frame still monitored
        await asyncio.sleep(0.25)  # the ticker keeps running
        assert runtime.tick_count > 0 and runtime._ticker is not None
        assert not runtime._ticker.done()
        # a new recording that works clears the alarm
        runtime.recording.start()
        assert "recording_failed" not in runtime.monitor.alarms
    finally:
        await runtime.stop()


_FSIZE_CHILD = """
import json, sys
from pathlib import Path
from canwatch.frame import Frame
from canwatch.record import Recorder

failures = []
rec = Recorder.create(Path(sys.argv[1]), lambda r, why: failures.append(why))
n = 0
while rec.active and n < 200_000:
    rec.write([Frame(1773502211.0 + (n + i) * 0.001, "can_s0", 0x0205B80C, bytes(8))
               for i in range(37)])
    rec.flush()  # a block of 37 lines at a time: the limit falls inside one
    n += 37
rec.stop()
written = getattr(rec, "frames_written", None)
print(json.dumps({"failures": failures, "frames": rec.frames, "written": written}))
"""


def test_a_write_cut_short_by_the_file_size_limit_leaves_whole_lines(tmp_path: Path) -> None:
    """Issue 14, item 10, without a tmpfs: the kernel's file size limit (RLIMIT_FSIZE,
    SIGXFSZ ignored so the write fails with EFBIG) stops a write in the middle of a
    block, as a full disk does. The file must end on a whole line."""
    import json
    import resource
    import signal
    import subprocess
    import sys

    limit = 40_000  # not a multiple of a line: the last one is cut by the kernel

    def limited() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    path = tmp_path / "limited.log"
    proc = subprocess.run(
        [sys.executable, "-c", _FSIZE_CHILD, str(path)],
        capture_output=True,
        text=True,
        timeout=60,
        preexec_fn=limited,
    )
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert len(result["failures"]) == 1 and "File too large" in result["failures"][0]
    data = path.read_bytes()
    assert 0 < len(data) <= limit
    assert data.endswith(b"\n"), data[-40:]  # the old recorder left "(1773502211.93..."
    with open_log(path) as reader:
        back = list(reader)
    assert reader.stats.bad_lines == 0
    assert len(back) == result["written"] == data.count(b"\n")
    assert result["frames"] > result["written"]  # the lost ones are counted, not hidden
