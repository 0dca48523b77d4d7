"""Live sources that fail and come back, against fake devices and servers.

The devices are real enough for python-can: a CANable on a pseudo-terminal reached
through a stable symlink (as ``/dev/serial/by-id/...`` is on a laptop), and a small
socketcand server on 127.0.0.1 speaking socketcand's text protocol. The test unplugs
them (closes the pty master, drops the TCP connection and stops listening), waits,
and plugs them back; the runtime must raise and clear ``source_lost``, show the
statuses, keep the other bus running, and reconnect on its own.
"""

from __future__ import annotations

import asyncio
import contextlib
import gzip
import os
import random
import time
import uuid
from collections.abc import AsyncIterator, Sequence
from pathlib import Path

import can
import pytest

from canwatch.candump import format_line
from canwatch.config import Settings
from canwatch.frame import Frame
from canwatch.live import LiveRuntime
from canwatch.sources.base import FrameSource, SourceStatus
from canwatch.sources.bus import LiveBusSource
from canwatch.sources.replay import ReplaySource
from canwatch.sources.supervisor import BACKOFF_MAX_S, BACKOFF_START_S, Backoff
from tests.scenario import HEARTBEAT, frc_id, heartbeat_payload
from tests.test_api import wait_until

SPARK3 = frc_id(2, 5, 0x2E0, 3)
TIMEOUT_S = 10.0


# ---------------------------------------------------------------- fake devices
class FakeSlcanAdapter:
    """A CANable on a pty. ``link`` stays the same across replugs, the pty does not."""

    def __init__(self, link: Path) -> None:
        self.link = link
        self.master = -1
        self.slave = -1
        self.plugs = 0

    def plug(self) -> None:
        self.master, self.slave = os.openpty()
        tmp = self.link.with_name(self.link.name + ".new")
        tmp.unlink(missing_ok=True)
        os.symlink(os.ttyname(self.slave), tmp)
        os.replace(tmp, self.link)  # atomic re-point, as udev does
        self.plugs += 1

    def unplug(self) -> None:
        # udev removes the by-id link with the device; a dangling link could meet a
        # reused /dev/pts number that belongs to someone else
        self.link.unlink(missing_ok=True)
        for fd in (self.master, self.slave):
            if fd >= 0:
                os.close(fd)
        self.master = self.slave = -1

    def send(self, frames: Sequence[tuple[int, bytes]]) -> None:
        """What the adapter writes for received frames: T<id8><dlc><hex>\\r."""
        lines = b"".join(
            b"T%08X%d%s\r" % (arb, len(data), data.hex().upper().encode()) for arb, data in frames
        )
        os.write(self.master, lines)


class FakeSocketcand:
    """socketcand's rawmode protocol: ``< hi >``, ``< open can0 >``, ``< rawmode >``,
    then ``< frame ID SEC.USEC DATA >`` for every frame on the bus."""

    def __init__(self, channel: str = "can0") -> None:
        self.channel = channel
        self.port = 0  # the kernel picks one on the first start; kept for restarts
        self.server: asyncio.Server | None = None
        self.clients: list[asyncio.StreamWriter] = []
        self.sessions = 0  # connections that got through the handshake

    async def start(self) -> None:
        self.server = await asyncio.start_server(self._session, "127.0.0.1", self.port)
        self.port = self.server.sockets[0].getsockname()[1]

    async def stop(self) -> None:
        """The robot reboots: the listener and every connection go away."""
        server, self.server = self.server, None
        if server is not None:
            server.close()
        for writer in self.clients:
            writer.close()
        self.clients.clear()
        if server is not None:
            await server.wait_closed()

    async def _session(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            writer.write(b"< hi >")
            await writer.drain()
            if await self._command(reader) != f"< open {self.channel} >":
                return
            writer.write(b"< ok >")
            await writer.drain()
            if await self._command(reader) != "< rawmode >":
                return
            writer.write(b"< ok >")
            await writer.drain()
            self.sessions += 1
            self.clients.append(writer)
            while await reader.read(4096):  # the client only listens; wait for it to go
                pass
        except (ConnectionError, asyncio.IncompleteReadError):
            pass  # the client's probe connection, or a client that went away
        finally:
            if writer in self.clients:
                self.clients.remove(writer)
            writer.close()

    @staticmethod
    async def _command(reader: asyncio.StreamReader) -> str:
        return (await asyncio.wait_for(reader.readuntil(b">"), TIMEOUT_S)).decode().strip()

    def send(self, frames: Sequence[tuple[int, bytes]]) -> None:
        now = time.time()
        text = "".join(
            f"< frame {arb:08X} {now:.6f} {data.hex().upper()} >" for arb, data in frames
        )
        for writer in self.clients:
            writer.write(text.encode())


@contextlib.asynccontextmanager
async def virtual_robot(channel: str) -> AsyncIterator[can.BusABC]:
    """The other bus: a heartbeat every 10 ms on python-can's virtual bus, all along."""
    robot = can.Bus(interface="virtual", channel=channel)

    async def feed() -> None:
        while True:
            robot.send(can.Message(arbitration_id=HEARTBEAT, data=heartbeat_payload()))
            await asyncio.sleep(0.01)

    task = asyncio.create_task(feed())
    try:
        yield robot
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task
        robot.shutdown()


def status_log(source: FrameSource) -> list[SourceStatus]:
    log: list[SourceStatus] = []
    source.on_status(lambda _s, status: log.append(status))
    return log


def source_events(runtime: LiveRuntime, source: FrameSource) -> list[str]:
    return [e.kind for e in runtime.monitor.events.events if e.fields.get("source") == source.name]


def bus_frames(runtime: LiveRuntime, bus: str) -> int:
    state = runtime.monitor.buses.get(bus)
    return state.frames if state is not None else 0


def spark_frames(n: int, start: int = 0) -> list[tuple[int, bytes]]:
    return [(SPARK3, bytes([(start + i) % 256]) * 8) for i in range(n)]


async def other_bus_keeps_going(runtime: LiveRuntime, other: FrameSource, bus: str) -> None:
    before = bus_frames(runtime, bus)
    await wait_until(lambda: bus_frames(runtime, bus) >= before + 10, TIMEOUT_S)
    assert other.status is SourceStatus.ACTIVE
    ticks = runtime.tick_count
    await wait_until(lambda: runtime.tick_count > ticks, TIMEOUT_S)  # the UI ticker runs


def assert_reconnect_statuses(statuses: list[SourceStatus]) -> None:
    """The story in statuses: up, lost, at least one failed retry, then back up."""
    first_error = statuses.index(SourceStatus.ERROR)
    assert statuses[:first_error] == [SourceStatus.CONNECTING, SourceStatus.ACTIVE]
    after = statuses[first_error:]
    assert after[-3:] == [SourceStatus.ERROR, SourceStatus.CONNECTING, SourceStatus.ACTIVE]
    assert after.count(SourceStatus.CONNECTING) >= 2  # retried while it was gone
    assert set(after) == {SourceStatus.ERROR, SourceStatus.CONNECTING, SourceStatus.ACTIVE}


# ---------------------------------------------------------------- backoff
def test_backoff_doubles_from_half_a_second_to_ten_with_jitter() -> None:
    backoff = Backoff(rng=random.Random(7))
    delays = [backoff.next_delay() for _ in range(10)]
    bases = [0.5, 1.0, 2.0, 4.0, 8.0, 10.0, 10.0, 10.0, 10.0, 10.0]
    for delay, base in zip(delays, bases, strict=True):
        assert base * 0.8 <= delay <= min(base * 1.2, BACKOFF_MAX_S)
    assert len(set(delays)) == len(delays)  # jittered: no two buses retry in lock step
    backoff.reset()
    assert BACKOFF_START_S * 0.8 <= backoff.next_delay() <= BACKOFF_START_S * 1.2
    with pytest.raises(ValueError):
        Backoff(start=0)
    with pytest.raises(ValueError):
        Backoff(jitter=1.0)


# ---------------------------------------------------------------- slcan on a pty
async def test_slcan_adapter_unplugged_and_plugged_back(tmp_path: Path) -> None:
    adapter = FakeSlcanAdapter(tmp_path / "canable")
    adapter.plug()
    channel = f"canwatch-faults-{uuid.uuid4().hex}"
    slcan = LiveBusSource(f"slcan:{adapter.link},sleep_after_open=0,name=can_s1")
    other = LiveBusSource(f"virtual:{channel},name=can_s0")
    statuses = status_log(slcan)
    runtime = LiveRuntime(Settings(record_dir=tmp_path / "rec"), [slcan, other])
    alarm_key = f"source_lost:{slcan.name}"
    try:
        async with virtual_robot(channel):
            await runtime.start()
            await wait_until(lambda: slcan.status is SourceStatus.ACTIVE, TIMEOUT_S)
            await wait_until(lambda: other.status is SourceStatus.ACTIVE, TIMEOUT_S)
            adapter.send(spark_frames(10))
            await wait_until(lambda: bus_frames(runtime, "can_s1") == 10, TIMEOUT_S)

            adapter.unplug()  # yanked out of the laptop
            await wait_until(lambda: slcan.status is SourceStatus.ERROR, TIMEOUT_S)
            assert slcan.stats.last_error
            alarm = runtime.monitor.alarms.alarms[alarm_key]
            assert (alarm.kind, alarm.severity, alarm.bus) == ("source_lost", "critical", "can_s1")
            assert source_events(runtime, slcan) == ["source_lost"]
            runtime.tick()
            assert {b["name"]: b["state"] for b in runtime.bus_dicts()}["can_s1"] == "unknown"
            await other_bus_keeps_going(runtime, other, "can_s0")

            # retries fail while it is out (no such port), without more events
            errors = slcan.stats.errors
            await wait_until(lambda: slcan.stats.errors > errors, TIMEOUT_S)
            assert source_events(runtime, slcan) == ["source_lost"]
            adapter.plug()  # a new pty behind the same path

            await wait_until(lambda: slcan.status is SourceStatus.ACTIVE, 15.0)
            adapter.send(spark_frames(5, start=10))
            await wait_until(lambda: bus_frames(runtime, "can_s1") == 15, TIMEOUT_S)
            assert alarm_key not in runtime.monitor.alarms
            assert source_events(runtime, slcan) == ["source_lost", "source_restored"]
            restored = [e for e in runtime.monitor.events.events if e.kind == "source_restored"]
            assert restored[0].severity == "info" and restored[0].fields["down_s"] > 0
            assert_reconnect_statuses(statuses)
            assert other.status is SourceStatus.ACTIVE
            assert source_events(runtime, other) == []
    finally:
        await runtime.stop()
        adapter.unplug()


# ---------------------------------------------------------------- socketcand over TCP
async def test_socketcand_server_drops_and_comes_back(tmp_path: Path) -> None:
    server = FakeSocketcand()
    await server.start()
    channel = f"canwatch-faults-{uuid.uuid4().hex}"
    remote = LiveBusSource(
        f"socketcand:can0,host=127.0.0.1,port={server.port},name=can_s2,tcp_tune=false"
    )
    other = LiveBusSource(f"virtual:{channel},name=can_s0")
    statuses = status_log(remote)
    runtime = LiveRuntime(Settings(record_dir=tmp_path / "rec"), [remote, other])
    try:
        async with virtual_robot(channel):
            await runtime.start()
            await wait_until(lambda: remote.status is SourceStatus.ACTIVE, TIMEOUT_S)
            await wait_until(lambda: server.clients != [], TIMEOUT_S)
            server.send(spark_frames(8))
            await wait_until(lambda: bus_frames(runtime, "can_s2") == 8, TIMEOUT_S)

            await server.stop()  # the robot reboots: connection dropped, nobody listening
            await wait_until(lambda: remote.status is SourceStatus.ERROR, TIMEOUT_S)
            assert "closed the connection" in (remote.stats.last_error or "")
            assert f"source_lost:{remote.name}" in runtime.monitor.alarms
            await other_bus_keeps_going(runtime, other, "can_s0")
            errors = remote.stats.errors
            await wait_until(lambda: remote.stats.errors > errors, TIMEOUT_S)  # refused
            assert remote.status is not SourceStatus.ACTIVE

            await server.start()  # back on the same port
            await wait_until(lambda: remote.status is SourceStatus.ACTIVE, 15.0)
            await wait_until(lambda: server.clients != [], TIMEOUT_S)
            server.send(spark_frames(4, start=8))
            await wait_until(lambda: bus_frames(runtime, "can_s2") == 12, TIMEOUT_S)
            assert server.sessions == 2
            assert f"source_lost:{remote.name}" not in runtime.monitor.alarms
            assert source_events(runtime, remote) == ["source_lost", "source_restored"]
            assert_reconnect_statuses(statuses)
            assert source_events(runtime, other) == []
    finally:
        await runtime.stop()
        await server.stop()


async def test_a_bus_that_was_never_there_is_lost_from_the_start(tmp_path: Path) -> None:
    """Nothing at the port when the server starts: source_lost, retried, no crash."""
    missing = LiveBusSource(f"slcan:{tmp_path / 'no-adapter'},sleep_after_open=0,name=can_s3")
    runtime = LiveRuntime(Settings(record_dir=tmp_path / "rec"), [missing])
    await runtime.start()
    try:
        await wait_until(lambda: missing.stats.errors >= 2, TIMEOUT_S)
        assert f"source_lost:{missing.name}" in runtime.monitor.alarms
        assert source_events(runtime, missing) == ["source_lost"]  # once, not per retry
        lost = runtime.monitor.alarms.alarms[f"source_lost:{missing.name}"]
        assert lost.bus == "can_s3"
    finally:
        await runtime.stop()
    assert missing.status is not SourceStatus.ACTIVE


# ---------------------------------------------------------------- replays are not rerun
def write_cut_gz(path: Path, frames: list[Frame]) -> None:
    data = gzip.compress("".join(format_line(f) for f in frames).encode())
    path.write_bytes(data[: len(data) * 2 // 3])  # cut mid-stream, as a power loss does


async def test_a_replay_that_breaks_mid_file_ends_without_reconnecting(tmp_path: Path) -> None:
    frames = [
        Frame(round(1000.0 + i * 0.001, 6), "can0", SPARK3, bytes([i % 256]) * 8)
        for i in range(20_000)
    ]
    log = tmp_path / "cut.log.gz"
    write_cut_gz(log, frames)
    replay = ReplaySource(log, speed=0)
    channel = f"canwatch-faults-{uuid.uuid4().hex}"
    other = LiveBusSource(f"virtual:{channel},name=can_s0")
    runtime = LiveRuntime(Settings(record_dir=tmp_path / "rec"), [replay, other])
    try:
        async with virtual_robot(channel):
            await runtime.start()
            await wait_until(lambda: replay.status is SourceStatus.STOPPED, TIMEOUT_S)
            assert replay.stats.last_error and "cut.log.gz" in replay.stats.last_error
            delivered = replay.stats.frames
            assert 0 < delivered < len(frames)
            await other_bus_keeps_going(runtime, other, "can_s0")
            await asyncio.sleep(2 * BACKOFF_START_S)
            assert replay.status is SourceStatus.STOPPED  # not rerun
            assert replay.stats.frames == delivered == bus_frames(runtime, "can0")
            assert not any(k.startswith("source_lost") for k in runtime.monitor.alarms.alarms)
    finally:
        await runtime.stop()


async def test_a_replay_that_cannot_open_fails_once(tmp_path: Path) -> None:
    log = tmp_path / "gone.log"
    replay = ReplaySource(log, speed=0)  # the file vanished between start-up checks and run
    runtime = LiveRuntime(Settings(record_dir=tmp_path / "rec"), [replay])
    await runtime.start()
    try:
        await wait_until(lambda: runtime.sources_done, TIMEOUT_S)
        await asyncio.sleep(2 * BACKOFF_START_S)
        assert replay.status is SourceStatus.ERROR and replay.stats.errors == 1
        assert source_events(runtime, replay) == ["source_failed"]
        assert runtime._ticker is not None and not runtime._ticker.done()
    finally:
        await runtime.stop()
