"""Recording when things go wrong, and nothing lost when they do not.

- A recording folder that cannot exist (a path under a regular file) or a disk that
  fills up (a real 64 KiB tmpfs mounted for the test; /dev/full where mounting is not
  allowed): the recording stops with the ``recording_failed`` alarm, monitoring goes
  on, and what reached the disk is a valid candump log whose only possible damage is
  a cut last line, counted as a bad line.
- A live source that is unplugged and plugged back mid-recording: every frame
  received is in the file, once, in order.
- ``SIGKILL`` to a real ``canwatch serve --record``: the file holds every frame up to
  the last flush (at most about a second before the kill), every line parses.
"""

from __future__ import annotations

import contextlib
import re
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from canwatch.api.app import create_app
from canwatch.candump import format_line
from canwatch.config import Settings
from canwatch.live import LiveRuntime
from canwatch.record import FLUSH_INTERVAL, Recorder
from canwatch.sources.base import SourceStatus
from canwatch.sources.bus import LiveBusSource
from canwatch.sources.demo import write_demo_log
from canwatch.sources.readers import CUT_LINE_REASON, open_log
from canwatch.sources.replay import ReplaySource
from tests.test_api import replay_settings, serving, wait_until
from tests.test_faults import FakeSlcanAdapter, spark_frames
from tests.test_serve import start

TIMEOUT_S = 10.0


def read_recording(path: Path) -> tuple[list[str], int, list[tuple[int, str]]]:
    """Lines of frames the project's reader accepts, bad-line count and samples."""
    with open_log(path) as reader:
        frames = list(reader)
    return [format_line(f) for f in frames], reader.stats.bad_lines, reader.stats.bad_line_samples


@contextlib.contextmanager
def tiny_disk(path: Path, size: str = "64k") -> Iterator[bool]:
    """A real, tiny file system (tmpfs) at ``path``; False if mounting is not allowed."""
    path.mkdir()
    mounted = (
        subprocess.run(
            ["mount", "-t", "tmpfs", "-o", f"size={size},mode=0755", "tmpfs", str(path)],
            capture_output=True,
            timeout=10,
        ).returncode
        == 0
    )
    try:
        yield mounted
    finally:
        if mounted:
            subprocess.run(["umount", "-l", str(path)], capture_output=True, timeout=10)


# ---------------------------------------------------------------- unwritable folders
async def test_a_folder_under_a_regular_file_fails_the_recording_not_the_server(
    tmp_path: Path,
) -> None:
    log = tmp_path / "robot.log"
    total = write_demo_log(log, 3.0)
    blocker = tmp_path / "usb-stick"
    blocker.write_text("this is a file, not a folder\n")
    settings = replay_settings(tmp_path, log, record=True, record_dir=blocker / "recordings")
    app = create_app(settings)
    async with serving(app) as client:
        runtime: LiveRuntime = app.state.runtime
        await wait_until(lambda: runtime.sources_done, TIMEOUT_S)
        runtime.tick()
        alarms = (await client.get("/api/alarms")).json()
        health = (await client.get("/api/health")).json()
        again = await client.post("/api/recordings")
    assert "recording_failed" in {a["key"] for a in alarms}
    failed = next(a for a in alarms if a["key"] == "recording_failed")
    assert failed["severity"] == "critical" and "Not a directory" in failed["message"]
    assert health["frames"] == total  # every frame monitored all the same
    assert health["recording"] is None
    assert again.status_code == 503 and "cannot record" in again.json()["detail"]


async def test_a_full_disk_stops_the_recording_and_keeps_what_was_written(
    tmp_path: Path,
) -> None:
    log = tmp_path / "robot.log"
    total = write_demo_log(log, 5.0)
    source_lines = log.read_text().splitlines(keepends=True)
    with tiny_disk(tmp_path / "stick") as mounted:
        # `serve --record` onto the tiny disk; where mounting is not allowed, the same
        # failure through /dev/full, which answers every write with ENOSPC
        settings = Settings(record=mounted, record_dir=tmp_path / "stick")
        runtime = LiveRuntime(settings, [ReplaySource(log, speed=0)])
        if not mounted:
            full = open("/dev/full", "wb")  # noqa: SIM115 (the recorder closes it)
            runtime.recordings.active = Recorder(
                full, tmp_path / "stick" / "full.log", runtime.recording.failed
            )
        await runtime.start()
        try:
            recorder = runtime.recordings.active
            assert recorder is not None
            await wait_until(lambda: runtime.sources_done, TIMEOUT_S)
            await wait_until(lambda: not recorder.active, FLUSH_INTERVAL + 3.0)
            assert recorder.error is not None and "No space left" in recorder.error
            assert "recording_failed" in runtime.monitor.alarms
            assert runtime.monitor.frames == total  # monitoring went on
            ticks = runtime.tick_count
            await wait_until(lambda: runtime.tick_count > ticks + 2, TIMEOUT_S)
        finally:
            await runtime.stop()
        if mounted:
            (written,) = (tmp_path / "stick").iterdir()
            assert 0 < written.stat().st_size <= 64 * 1024
            lines, bad, samples = read_recording(written)
            # a prefix of what was received, whole lines only: the disk filled up in
            # the middle of a write, and the recorder cut the file back to the last
            # whole line (issue 14, item 10: it used to end "(1773502211.9330")
            assert lines == source_lines[: len(lines)]
            assert len(lines) > 100
            assert (bad, samples) == (0, [])
            assert written.read_bytes().endswith(b"\n")
            assert recorder.frames_written == len(lines)


# ---------------------------------------------------------------- across a reconnect
async def test_every_frame_received_is_recorded_across_a_reconnect(tmp_path: Path) -> None:
    adapter = FakeSlcanAdapter(tmp_path / "canable")
    adapter.plug()
    slcan = LiveBusSource(f"slcan:{adapter.link},sleep_after_open=0,name=can_s1")
    record_dir = tmp_path / "rec"
    runtime = LiveRuntime(Settings(record=True, record_dir=record_dir), [slcan])
    sent = 0
    try:
        await runtime.start()
        await wait_until(lambda: slcan.status is SourceStatus.ACTIVE, TIMEOUT_S)
        for _ in range(5):  # several writes, so frames arrive in several batches
            adapter.send(spark_frames(40, start=sent))
            sent += 40
            await wait_until(lambda n=sent: slcan.stats.frames == n, TIMEOUT_S)
        adapter.unplug()
        await wait_until(lambda: slcan.status is SourceStatus.ERROR, TIMEOUT_S)
        adapter.plug()
        await wait_until(lambda: slcan.status is SourceStatus.ACTIVE, 15.0)
        for _ in range(5):
            adapter.send(spark_frames(40, start=sent))
            sent += 40
            await wait_until(lambda n=sent: slcan.stats.frames == n, TIMEOUT_S)
        recorder = runtime.recordings.active
        assert recorder is not None and recorder.active
    finally:
        await runtime.stop()
        adapter.unplug()
    assert recorder.frames == sent == runtime.monitor.frames
    (path,) = record_dir.iterdir()
    with open_log(path) as reader:
        frames = list(reader)
    assert reader.stats.bad_lines == 0
    assert [f.data[0] for f in frames] == [i % 256 for i in range(sent)]  # once, in order
    assert {f.bus for f in frames} == {"can_s1"}


# ---------------------------------------------------------------- SIGKILL
def test_sigkill_leaves_a_valid_log_up_to_the_last_flush(tmp_path: Path) -> None:
    log = tmp_path / "match.log"
    write_demo_log(log, 20.0)
    source_lines = log.read_text().splitlines(keepends=True)
    record = tmp_path / "rec"
    served = start("--replay", str(log), "--speed", "1", "--record", str(record))
    try:
        deadline = time.monotonic() + 15.0
        while True:  # a few seconds in, with at least two flushes on disk
            health = httpx.get(f"{served.url}/api/health", timeout=2.0).json()
            files = list(record.glob("*.log"))
            if files and health["t"] and files[0].stat().st_size > 0 and health["uptime_s"] > 2.5:
                break
            assert time.monotonic() < deadline, health
            time.sleep(0.05)
        log_now = health["t"]
        served.proc.send_signal(signal.SIGKILL)  # the laptop's battery, or `kill -9`
        assert served.proc.wait(10.0) == -signal.SIGKILL
    finally:
        if served.proc.poll() is None:
            served.proc.kill()
            served.proc.wait(10.0)
    (path,) = files
    raw = path.read_bytes()
    lines, bad, samples = read_recording(path)
    assert raw.endswith(b"\n") or bad == 1  # whole lines, or a cut last line, counted
    if bad:
        assert samples == [(len(lines) + 1, CUT_LINE_REASON)]
    assert len(lines) > 1000
    assert lines == source_lines[: len(lines)]  # exactly what was received, in order
    last_t = float(re.match(r"\((\S+)\)", lines[-1]).group(1))  # type: ignore[union-attr]
    lost_s = log_now - last_t
    # flushed at least every FLUSH_INTERVAL (checked every 0.1 s tick); slack for the
    # health request and the kill on a loaded machine
    assert lost_s <= FLUSH_INTERVAL + 0.5, f"{lost_s:.2f} s of frames lost"


@pytest.fixture(autouse=True)
def _no_stray_mounts(tmp_path: Path) -> Iterator[None]:
    yield
    # a failed test must not leave a tmpfs mounted under the test folder
    mounts = Path("/proc/mounts").read_text() if Path("/proc/mounts").exists() else ""
    for line in mounts.splitlines():
        target = line.split()[1]
        if target.startswith(str(tmp_path)):
            subprocess.run(["umount", "-l", target], capture_output=True, timeout=10)
