"""Frame sources: log replay pacing and looping, live python-can buses, bus specs.

Live buses are real python-can buses: the in-process ``virtual`` interface, and
``slcan`` talking to the test over a pseudo-terminal. Every wait is bounded.
"""

from __future__ import annotations

import asyncio
import itertools
import os
import time
import uuid
from collections.abc import Callable, Sequence
from pathlib import Path

import can
import pytest

from canwatch.candump import format_line
from canwatch.frame import Frame
from canwatch.sources.base import FrameSource, SourceStatus
from canwatch.sources.bus import BusSpec, LiveBusSource, convert_option, parse_bus_spec
from canwatch.sources.readers import LogOpenError
from canwatch.sources.replay import FAST_BATCH_FRAMES, ReplaySource

T0 = 1_700_000_000.0
HEARTBEAT_ID = 0x01011840
HEARTBEAT = bytes.fromhex("B84E0EBC000000FF")
TIMEOUT_S = 10.0


class Recorder:
    """A sink plus a status log for one source."""

    def __init__(self, source: FrameSource) -> None:
        self.batches: list[list[Frame]] = []
        self.statuses: list[SourceStatus] = []
        source.on_status(lambda _source, status: self.statuses.append(status))

    def __call__(self, batch: Sequence[Frame]) -> None:
        self.batches.append(list(batch))

    @property
    def frames(self) -> list[Frame]:
        return [frame for batch in self.batches for frame in batch]


async def wait_until(condition: Callable[[], bool], timeout: float = TIMEOUT_S) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError("timed out waiting")
        await asyncio.sleep(0.005)


async def cancel(task: asyncio.Task[None]) -> None:
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await asyncio.wait_for(task, TIMEOUT_S)


def heartbeat_log(path: Path, count: int, period: float, bus: str = "can0") -> list[Frame]:
    frames = [
        Frame(round(T0 + i * period, 6), bus, HEARTBEAT_ID, HEARTBEAT[:7] + bytes([i % 256]))
        for i in range(count)
    ]
    path.write_text("".join(format_line(frame) for frame in frames))
    return frames


# ----------------------------------------------------------------------------- replay


async def test_replay_at_speed_zero_delivers_everything_in_order(tmp_path: Path) -> None:
    path = tmp_path / "robot.log"
    frames = heartbeat_log(path, 3500, 0.02)
    with path.open("a") as log:  # two bad lines, at lines 3501 and 3502
        log.write("garbage\n(1.0) can0 123#1\n")
    source = ReplaySource(path, speed=0)
    assert source.name == "replay:robot.log" and source.kind == "replay"
    recorder = Recorder(source)
    await asyncio.wait_for(source.run(recorder), TIMEOUT_S)
    assert recorder.frames == frames
    assert all(len(batch) <= FAST_BATCH_FRAMES for batch in recorder.batches)
    assert len(recorder.batches) >= 4
    assert recorder.statuses == [SourceStatus.CONNECTING, SourceStatus.ACTIVE, SourceStatus.STOPPED]
    assert source.stats.frames == len(frames)
    assert source.stats.bad_lines == 2
    assert source.read_stats is not None
    assert [n for n, _ in source.read_stats.bad_line_samples] == [3501, 3502]
    assert source.stats.last_error is None


async def test_speed_zero_lets_other_tasks_run(tmp_path: Path) -> None:
    path = tmp_path / "robot.log"
    heartbeat_log(path, 5000, 0.001)
    source = ReplaySource(path, speed=0)
    ticks = 0

    async def ticker() -> None:
        nonlocal ticks
        while True:
            ticks += 1
            await asyncio.sleep(0)

    other = asyncio.create_task(ticker())
    await asyncio.wait_for(source.run(lambda batch: None), TIMEOUT_S)
    other.cancel()
    assert ticks >= 4  # at least once per batch


async def test_replay_at_speed_ten_is_paced(tmp_path: Path) -> None:
    path = tmp_path / "robot.log"
    frames = heartbeat_log(path, 51, 0.01)  # 0.5 s of log
    source = ReplaySource(path, speed=10)
    recorder = Recorder(source)
    started = time.monotonic()
    await asyncio.wait_for(source.run(recorder), TIMEOUT_S)
    elapsed = time.monotonic() - started
    assert recorder.frames == frames
    # 0.05 s at 10x: paced (not instant, delivered over several wake-ups). A lower
    # bound only: a loaded machine is slower, never faster; how close to 0.05 s it
    # stays is the replay benchmark's business, not a unit test's.
    assert elapsed >= 0.035
    assert len(recorder.batches) >= 3


async def test_replay_loop_keeps_time_moving_forward(tmp_path: Path) -> None:
    path = tmp_path / "robot.log"
    frames = heartbeat_log(path, 200, 0.02)
    span = frames[-1].timestamp - frames[0].timestamp
    source = ReplaySource(path, speed=0, loop=True)
    recorder = Recorder(source)
    task = asyncio.create_task(source.run(recorder))
    await wait_until(lambda: len(recorder.frames) >= 3 * len(frames) + 10)
    await cancel(task)
    stamps = [frame.timestamp for frame in recorder.frames]
    assert all(later > earlier for earlier, later in itertools.pairwise(stamps))
    # Each pass is the log again, moved by its span plus one median gap (20 ms).
    second_pass = recorder.frames[len(frames)]
    assert second_pass.timestamp == pytest.approx(frames[0].timestamp + span + 0.02)
    assert second_pass.data == frames[0].data
    assert source.passes >= 3
    assert recorder.statuses[-1] is SourceStatus.STOPPED


async def test_replay_details_say_which_pass_where_and_how_long(tmp_path: Path) -> None:
    """What the dashboard's REPLAY badge reads (issue 14: ``details`` of a replay)."""
    path = tmp_path / "robot.log"
    frames = heartbeat_log(path, 200, 0.02)
    span = frames[-1].timestamp - frames[0].timestamp
    source = ReplaySource(path, speed=0, loop=True)
    before = source.details()
    assert before == {
        "type": "replay",
        "file": "robot.log",
        "speed": 0.0,
        "loop": True,
        "loop_number": 1,
        "position_s": None,
        "length_s": None,
    }
    recorder = Recorder(source)
    task = asyncio.create_task(source.run(recorder))
    # a candump log's span is known from its first and last lines, before a pass ends
    await wait_until(lambda: source.details()["length_s"] is not None)
    assert source.details()["length_s"] == pytest.approx(span, abs=1e-3)
    await wait_until(lambda: source.passes >= 2)
    details = source.details()
    await cancel(task)
    assert details["loop_number"] >= 2  # the pass being played, or the one just done
    position = details["position_s"]
    assert position is None or 0.0 <= position <= span + 1e-3  # within the pass, not summed


async def test_a_replay_of_another_format_knows_its_length_after_the_first_pass(
    tmp_path: Path,
) -> None:
    path = tmp_path / "robot.blf"
    msgs = [can.Message(timestamp=T0 + i * 0.01, arbitration_id=HEARTBEAT_ID, data=HEARTBEAT)
            for i in range(50)]  # fmt: skip
    with can.Logger(str(path)) as writer:
        for msg in msgs:
            writer.on_message_received(msg)
    source = ReplaySource(path, speed=0)
    await asyncio.wait_for(source.run(Recorder(source)), TIMEOUT_S)
    details = source.details()
    assert details["length_s"] == pytest.approx(0.49, abs=1e-3)
    assert details["position_s"] == pytest.approx(0.49, abs=1e-3)
    assert details["loop_number"] == 1


async def test_replay_of_a_missing_log_fails_with_log_open_error(tmp_path: Path) -> None:
    source = ReplaySource(tmp_path / "gone.log", speed=0)
    with pytest.raises(LogOpenError):
        await asyncio.wait_for(source.run(lambda batch: None), TIMEOUT_S)
    assert source.status is SourceStatus.ERROR
    assert source.stats.last_error is not None and "no such file" in source.stats.last_error


async def test_replay_of_a_cut_blf_stops_with_the_damage_recorded(tmp_path: Path) -> None:
    msgs = [
        can.Message(
            timestamp=T0 + i * 0.001,
            arbitration_id=0x02052000 + i % 64,
            data=i.to_bytes(8, "big"),
            channel=0,
        )
        for i in range(2000)
    ]
    whole = tmp_path / "whole.blf"
    writer = can.BLFWriter(str(whole), max_container_size=4096)
    for msg in msgs:
        writer.on_message_received(msg)
    writer.stop()
    cut = tmp_path / "cut.blf"
    cut.write_bytes(whole.read_bytes()[: whole.stat().st_size // 2])
    source = ReplaySource(cut, speed=0)
    recorder = Recorder(source)
    await asyncio.wait_for(source.run(recorder), TIMEOUT_S)
    assert 0 < len(recorder.frames) < len(msgs)
    assert [f.data for f in recorder.frames] == [
        bytes(m.data) for m in msgs[: len(recorder.frames)]
    ]
    assert source.status is SourceStatus.STOPPED
    assert source.stats.errors == 1
    assert source.stats.last_error is not None and "cut.blf" in source.stats.last_error


def test_replay_speed_must_be_sane(tmp_path: Path) -> None:
    for speed in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="speed"):
            ReplaySource(tmp_path / "robot.log", speed=speed)


# --------------------------------------------------------------------- live: virtual


async def test_live_virtual_bus_delivers_frames_and_statuses() -> None:
    channel = f"canwatch-{uuid.uuid4().hex}"
    source = LiveBusSource(parse_bus_spec(f"virtual:{channel},name=demo_bus"))
    assert source.kind == "virtual"
    recorder = Recorder(source)
    task = asyncio.create_task(source.run(recorder))
    await wait_until(lambda: source.status is SourceStatus.ACTIVE)
    sent = [
        can.Message(arbitration_id=HEARTBEAT_ID, data=HEARTBEAT),
        can.Message(arbitration_id=0x123, is_extended_id=False, data=b"\x01\x02"),
        can.Message(arbitration_id=0x0205B801, is_fd=True, bitrate_switch=True, data=bytes(16)),
        can.Message(arbitration_id=0x40, is_error_frame=True, data=bytes(8)),  # bus-off
        can.Message(arbitration_id=0x20000004, data=bytes(8)),  # raw SocketCAN error id
    ]
    with can.Bus(interface="virtual", channel=channel) as robot:
        for msg in sent:
            robot.send(msg)
        await wait_until(lambda: len(recorder.frames) >= len(sent))
    await cancel(task)

    got = recorder.frames
    assert all(frame.bus == "demo_bus" for frame in got)
    assert [(f.arbitration_id, f.is_extended, f.data) for f in got[:3]] == [
        (HEARTBEAT_ID, True, HEARTBEAT),
        (0x123, False, b"\x01\x02"),
        (0x0205B801, True, bytes(16)),
    ]
    assert got[2].is_fd and got[2].bitrate_switch
    assert [(f.is_error, f.arbitration_id) for f in got[3:]] == [(True, 0x40), (True, 0x04)]
    assert not any(f.is_error for f in got[:3])
    assert all(abs(f.timestamp - time.time()) < 60 for f in got)
    assert recorder.statuses == [SourceStatus.CONNECTING, SourceStatus.ACTIVE, SourceStatus.STOPPED]
    source.close()  # idempotent
    assert source.status is SourceStatus.STOPPED


async def test_a_bus_that_cannot_open_is_an_error(tmp_path: Path) -> None:
    source = LiveBusSource(f"slcan:{tmp_path / 'no-such-tty'},sleep_after_open=0")
    with pytest.raises(can.CanError):
        await asyncio.wait_for(source.run(lambda batch: None), TIMEOUT_S)
    assert source.status is SourceStatus.ERROR
    assert source.stats.last_error


# ----------------------------------------------------------------------- live: slcan


async def test_slcan_over_a_pty_delivers_frames_then_fails_when_unplugged() -> None:
    master, slave = os.openpty()
    try:
        tty = os.ttyname(slave)
        source = LiveBusSource(f"slcan:{tty},sleep_after_open=0,name=canable")
        assert source.kind == "slcan"
        recorder = Recorder(source)
        task = asyncio.create_task(source.run(recorder))
        await wait_until(lambda: source.status in (SourceStatus.ACTIVE, SourceStatus.ERROR))
        assert source.status is SourceStatus.ACTIVE

        # What a CANable sends: T = extended (8 hex id), t = standard (3 hex id),
        # then the DLC digit and the data in hex, each frame ended by CR.
        os.write(master, b"T010118408B84E0EBC000000FF\r")
        os.write(master, b"t1232AABB\rT0205B80100\r")
        await wait_until(lambda: len(recorder.frames) >= 3)
        got = recorder.frames
        assert [(f.arbitration_id, f.is_extended, f.data) for f in got] == [
            (HEARTBEAT_ID, True, HEARTBEAT),
            (0x123, False, b"\xaa\xbb"),
            (0x0205B801, True, b""),
        ]
        assert all(frame.bus == "canable" for frame in got)

        # Unplugging the adapter: the master side goes away, reads fail.
        os.close(master)
        master = -1
        with pytest.raises(can.CanError):
            await asyncio.wait_for(task, TIMEOUT_S)
        assert "CanOperationError" in (source.stats.last_error or "")
        assert recorder.statuses == [
            SourceStatus.CONNECTING,
            SourceStatus.ACTIVE,
            SourceStatus.ERROR,
        ]
    finally:
        if master >= 0:
            os.close(master)
        os.close(slave)


async def test_slcan_cancel_stops_cleanly() -> None:
    master, slave = os.openpty()
    try:
        source = LiveBusSource(f"slcan:{os.ttyname(slave)},sleep_after_open=0")
        recorder = Recorder(source)
        task = asyncio.create_task(source.run(recorder))
        await wait_until(lambda: source.status is SourceStatus.ACTIVE)
        await cancel(task)
        assert recorder.statuses[-1] is SourceStatus.STOPPED
        assert os.read(master, 100).startswith(b"O\r")  # slcan "open channel" command
    finally:
        os.close(master)
        os.close(slave)


# ----------------------------------------------------------------------- bus specs


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("socketcan:can0", BusSpec("socketcan", "can0", None, "can0", {})),
        ("socketcan:can_s1", BusSpec("socketcan", "can_s1", None, "can_s1", {})),
        ("slcan:/dev/ttyACM0@1000000", BusSpec("slcan", "/dev/ttyACM0", 1_000_000, "ttyACM0", {})),
        ("virtual:test,name=demo_bus", BusSpec("virtual", "test", None, "demo_bus", {})),
        (
            "socketcand:can0,host=127.0.0.1,port=29536",
            BusSpec("socketcand", "can0", None, "can0", {"host": "127.0.0.1", "port": "29536"}),
        ),
        (
            "pcan:PCAN_USBBUS1@500k, fd=true",
            BusSpec("pcan", "PCAN_USBBUS1", 500_000, "PCAN_USBBUS1", {"fd": "true"}),
        ),
        ("SocketCAN:can0@1M", BusSpec("socketcan", "can0", 1_000_000, "can0", {})),
        (
            "udp_multicast:239.74.163.2:43113",
            BusSpec("udp_multicast", "239.74.163.2:43113", None, "239.74.163.2:43113", {}),
        ),
    ],
)
def test_parse_bus_spec(text: str, expected: BusSpec) -> None:
    assert parse_bus_spec(text) == expected


def test_bus_kwargs_convert_option_values() -> None:
    spec = parse_bus_spec("socketcand:can0@500000,host=127.0.0.1,port=29536,fd=on,timeout=0.5")
    assert spec.bus_kwargs() == {
        "interface": "socketcand",
        "channel": "can0",
        "bitrate": 500_000,
        "host": "127.0.0.1",
        "port": 29536,
        "fd": True,
        "timeout": 0.5,
    }
    assert str(spec) == "socketcand:can0@500000,host=127.0.0.1,port=29536,fd=on,timeout=0.5"
    assert [convert_option(v) for v in ("False", "NO", "-3", "1e3", "0x10", "ttyUSB0")] == [
        False,
        False,
        -3,
        1000.0,
        "0x10",
        "ttyUSB0",
    ]


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("", "empty"),
        ("can0", "expected IFACE:CHANNEL"),
        (":can0", "expected IFACE:CHANNEL"),
        ("nosuchbus:can0", "unknown CAN interface 'nosuchbus'"),
        ("socketcan:", "missing channel"),
        ("socketcan:@500000", "missing channel"),
        ("socketcan:can0@fast", "not a number"),
        ("socketcan:can0@0", "positive"),
        ("socketcan:can0@1.5", "positive integer"),
        ("socketcan:can 0", "spaces"),
        ("socketcan:can0,fd", "not key=value"),
        ("socketcan:can0,=1", "not key=value"),
        ("socketcan:can0,fd=1,fd=0", "given twice"),
        ("socketcan:can0,bitrate=500000", "IFACE:CHANNEL@BITRATE"),
        ("socketcan:can0,name=", "name"),
        ("socketcan:can0,name=a b", "name"),
    ],
)
def test_parse_bus_spec_rejects(text: str, reason: str) -> None:
    with pytest.raises(ValueError) as info:
        parse_bus_spec(text)
    message = str(info.value)
    assert reason in message
    assert "\n" not in message
