"""The chunked SocketCAN reader (``sources/socketcan.py``) on the socketcan code path.

This kernel has no AF_CAN, so the frames travel over an AF_UNIX datagram socket with the
kernel's ``SO_TIMESTAMPNS`` stamp, exactly as a CAN socket delivers them: 16-byte
``struct can_frame`` / 72-byte ``struct canfd_frame`` datagrams. python-can's own
``capture_message`` reads the same bytes as the reference: every field must agree. The
whole path (python-can's ``SocketcanBus`` opened by ``LiveBusSource``, our reader, the
batches) runs with python-can's two socket helpers pointed at such a socket.
"""

from __future__ import annotations

import asyncio
import socket
import struct
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import can.interfaces.socketcan.socketcan as pycan_socketcan
import pytest

from canwatch.config import Settings
from canwatch.frame import Frame
from canwatch.live.runtime import LiveRuntime, merge_in_time
from canwatch.sources.base import SourceStatus
from canwatch.sources.bus import LiveBusSource, parse_bus_spec
from canwatch.sources.readers import frame_from_message
from canwatch.sources.socketcan import (
    COALESCE_MIN_S,
    FRAME_CHARGE_BYTES,
    QUEUE_FILL,
    SO_RXQ_OVFL,
    SocketcanReader,
    _walk_control,
    parse_frame,
    queue_room,
)
from tests.scenario import HEARTBEAT, heartbeat_payload

EFF, RTR, ERR = 0x80000000, 0x40000000, 0x20000000
SO_TIMESTAMPNS = 35


def can_frame(can_id: int, data: bytes, len8_dlc: int = 0, length: int | None = None) -> bytes:
    n = len(data) if length is None else length
    return struct.pack("=IBBBB8s", can_id, n, 0, 0, len8_dlc, data.ljust(8, b"\0"))


def canfd_frame(can_id: int, data: bytes, flags: int = 0, length: int | None = None) -> bytes:
    n = len(data) if length is None else length
    return struct.pack("=IBBBB64s", can_id, n, flags, 0, 0, data.ljust(64, b"\0"))


RAW = [
    can_frame(0x01011840 | EFF, bytes([0x39, 0xC7, 0x0E, 0x7D, 0x13, 0, 0, 0xFF])),  # heartbeat
    can_frame(0x123, b"\xde\xad"),  # 11-bit
    can_frame(0x02051B80 | EFF, b""),  # empty
    can_frame(0x02051B80 | EFF | RTR, b"", length=4),  # remote, DLC 4
    can_frame(0x04 | ERR, bytes([0, 0x04, 0, 0, 0, 0, 0x60, 0x10])),  # controller error
    can_frame(0x40 | ERR, bytes(8)),  # bus-off
    can_frame(0x0A080000 | EFF, bytes(range(8)), len8_dlc=12),  # classic 8 bytes, raw DLC 12
    canfd_frame(0x0A080001 | EFF, bytes(range(12)), flags=0x01),  # FD, BRS
    canfd_frame(0x0A080002 | EFF, bytes(range(64)), flags=0x02),  # FD, ESI only
    canfd_frame(0x0A080003 | EFF, bytes(range(13)), length=13),  # a length FD rounds up
]


@pytest.fixture
def pair() -> Iterator[tuple[socket.socket, socket.socket]]:
    sender, receiver = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
    receiver.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    yield sender, receiver
    sender.close()
    receiver.close()


def fields(frame: Frame) -> tuple[Any, ...]:
    return (
        frame.bus, frame.arbitration_id, frame.data, frame.is_extended, frame.is_error,
        frame.is_remote, frame.is_fd, frame.bitrate_switch, frame.dlc,
    )  # fmt: skip


def test_frames_read_exactly_as_python_can_reads_them(
    pair: tuple[socket.socket, socket.socket],
) -> None:
    sender, receiver = pair
    reader = SocketcanReader(receiver, "can_s0")
    for raw in RAW:
        sender.send(raw)
        receiver.setblocking(True)
        reference = frame_from_message(pycan_socketcan.capture_message(receiver), "can_s0")
        sender.send(raw)
        receiver.setblocking(False)
        (ours,) = reader.drain()
        assert fields(ours) == fields(reference), raw.hex()
        assert abs(ours.timestamp - time.time()) < 5  # the kernel's stamp, wall clock
        assert abs(ours.timestamp - reference.timestamp) < 1


def test_drain_takes_everything_queued_in_one_batch(
    pair: tuple[socket.socket, socket.socket],
) -> None:
    sender, receiver = pair
    reader = SocketcanReader(receiver, "can_s1")
    assert reader.drain() == []
    for n in range(8):  # the AF_UNIX queue holds 10 datagrams by default
        sender.send(can_frame(0x02051800 | EFF | n, bytes([n] * 8)))
    batch = reader.drain()
    assert [f.arbitration_id & 0x3F for f in batch] == list(range(8))
    stamps = [f.timestamp for f in batch]
    assert stamps == sorted(stamps)
    assert reader.drain(limit=3) == []


def test_drop_count_from_the_kernel_is_kept() -> None:
    ts = struct.pack("@ll", 1_773_502_200, 250_000_000)
    frame, dropped = parse_frame(
        can_frame(0x123, b"\x01"),
        [(socket.SOL_SOCKET, SO_TIMESTAMPNS, ts), (socket.SOL_SOCKET, SO_RXQ_OVFL, struct.pack("@I", 7))],
        "can_s0",
    )  # fmt: skip
    assert frame.timestamp == pytest.approx(1_773_502_200.25) and dropped == 7

    class Queued:
        def __init__(self, counts: list[int]) -> None:
            self.items = [
                (can_frame(0x123, b"\x01"), [(socket.SOL_SOCKET, SO_RXQ_OVFL, struct.pack("@I", c))], 0, None)
                for c in counts
            ]  # fmt: skip

        def setblocking(self, _flag: bool) -> None: ...

        def setsockopt(self, *_args: object) -> None: ...

        def recvmsg(self, *_args: object) -> Any:
            if not self.items:
                raise BlockingIOError
            return self.items.pop(0)

    fake = Queued([0, 0, 3, 3, 5])
    reader = SocketcanReader(fake, "can_s0")  # type: ignore[arg-type]
    assert len(reader.drain()) == 5 and reader.dropped == 5
    fake.items = Queued([5, 9]).items
    reader.drain()
    assert reader.dropped == 9


def test_a_wrong_sized_datagram_is_a_failure_not_a_frame(
    pair: tuple[socket.socket, socket.socket],
) -> None:
    sender, receiver = pair
    reader = SocketcanReader(receiver, "can_s0")
    sender.send(b"\x00" * 5)
    with pytest.raises(ConnectionError, match="5 bytes"):
        reader.drain()


@pytest.fixture
def socketcan_on_unix(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """python-can's SocketCAN bus, its socket an AF_UNIX one at tmp/<channel>.sock."""

    def create_socket() -> socket.socket:
        return socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)

    def bind_socket(sock: socket.socket, channel: str = "can0") -> None:
        sock.bind(str(tmp_path / f"{channel}.sock"))

    monkeypatch.setattr(pycan_socketcan, "create_socket", create_socket)
    monkeypatch.setattr(pycan_socketcan, "bind_socket", bind_socket)
    return tmp_path


async def test_live_socketcan_bus_reads_in_batches(socketcan_on_unix: Path) -> None:
    source = LiveBusSource(parse_bus_spec("socketcan:can_s0"))
    batches: list[list[Frame]] = []
    task = asyncio.create_task(source.run(lambda batch: batches.append(list(batch))))
    path = socketcan_on_unix / "can_s0.sock"
    deadline = time.monotonic() + 10
    while source.status is not SourceStatus.ACTIVE:
        assert time.monotonic() < deadline and not task.done()
        await asyncio.sleep(0.01)
    assert source._socketcan is not None  # our reader, not python-can's Notifier
    sender = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sender.setblocking(False)  # this loop is the reader's too: never block it
    sent = 0
    # 2,000 frames/s for 1 s, a few at a time as a bus delivers them
    started = time.monotonic()
    while sent < 2000:
        due = int((time.monotonic() - started) * 2000)
        while sent < min(due, 2000):
            raw = can_frame(0x02051800 | EFF | (sent % 40), bytes([sent & 0xFF] * 8))
            try:
                sender.sendto(raw, str(path))
            except BlockingIOError:  # the receiving queue is full: the reader's turn
                break
            sent += 1
        await asyncio.sleep(0.002)
    deadline = time.monotonic() + 10
    while sum(map(len, batches)) < sent:
        assert time.monotonic() < deadline, f"{sum(map(len, batches))} of {sent}"
        await asyncio.sleep(0.02)
    task.cancel()
    await asyncio.gather(task, return_exceptions=True)
    sender.close()
    frames = [f for batch in batches for f in batch]
    assert [f.data[0] for f in frames] == [n & 0xFF for n in range(sent)]  # all, in order
    assert all(f.bus == "can_s0" for f in frames)
    # coalesced: far fewer batches than frames, none over the queue's room
    assert len(batches) < sent / 10, len(batches)
    assert source._socketcan is None or max(map(len, batches)) <= source._socketcan.queue_frames
    assert source.status is SourceStatus.STOPPED


async def test_the_live_tick_takes_every_queued_frame_before_it_judges(
    socketcan_on_unix: Path, tmp_path: Path
) -> None:
    """The tick reads the socket itself (so it judges on every frame up to its time) and
    puts the reader's own wake-up off: on a quiet bus the reader never has to wake."""
    source = LiveBusSource(parse_bus_spec("socketcan:can_s0"))
    runtime = LiveRuntime(Settings(bus_health=False, record_dir=tmp_path / "rec"), [source])
    sender = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    path = str(socketcan_on_unix / "can_s0.sock")
    try:
        await runtime.start()
        deadline = time.monotonic() + 10
        while source.status is not SourceStatus.ACTIVE:
            assert time.monotonic() < deadline
            await asyncio.sleep(0.01)
        reader = source._socketcan
        assert reader is not None
        sender.sendto(can_frame(0x02051800 | EFF, bytes(8)), path)
        while source.stats.frames < 1:  # the reader's batch; it sleeps now
            assert time.monotonic() < deadline
            await asyncio.sleep(0.01)
        for n in range(1, 6):
            for _ in range(3):
                sender.sendto(can_frame(0x02051800 | EFF, bytes([n] * 8)), path)
            loop = asyncio.get_running_loop()
            # no await between sending and the tick: only the tick can have read them
            before_tick = loop.time()  # the tick puts the wake-up off from its own time
            runtime.tick()
            assert source.stats.frames == 1 + 3 * n
            assert runtime.monitor.buses["can_s0"].frames == 1 + 3 * n
            timer = reader._timer
            if timer is not None:  # the reader's wake-up is a whole sleep from now
                assert timer.when() >= before_tick + reader._delay - 0.001
            await asyncio.sleep(0.01)
        ring = [f.data[0] for f in runtime.ring]
        assert ring == [0] + [n for n in range(1, 6) for _ in range(3)]  # all, in order
    finally:
        sender.close()
        await runtime.stop()


async def test_live_socketcan_bus_that_fails_is_an_error(socketcan_on_unix: Path) -> None:
    source = LiveBusSource(parse_bus_spec("socketcan:can_s2"))
    task = asyncio.create_task(source.run(lambda batch: None))
    deadline = time.monotonic() + 10
    while source.status is not SourceStatus.ACTIVE:
        assert time.monotonic() < deadline
        await asyncio.sleep(0.01)
    sender = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sender.sendto(b"\x01\x02\x03", str(socketcan_on_unix / "can_s2.sock"))  # not a CAN frame
    with pytest.raises(ConnectionError):
        await asyncio.wait_for(task, 10)
    sender.close()
    assert source.status is SourceStatus.ERROR and "3 bytes" in str(source.stats.last_error)


def test_the_bulk_reading_equals_one_recvmsg_per_frame(
    pair: tuple[socket.socket, socket.socket],
) -> None:
    """recvmmsg and the buffers' bulk unpacking (Linux) read every field, stamp and
    drop count as the fallback's one recvmsg per frame does."""
    sender, receiver = pair
    bulk = SocketcanReader(receiver, "can_s0")
    if bulk._bulk is None:
        pytest.skip("no recvmmsg in this C library")
    one_by_one = SocketcanReader(receiver, "can_s0")
    one_by_one._bulk = None
    for reader in (bulk, one_by_one, bulk):
        for raw in RAW[:8]:  # the AF_UNIX queue holds 10 datagrams by default
            sender.send(raw)
        batch = reader.drain()
        assert [fields(f) for f in batch] == [
            fields(parse_frame(raw, [], "can_s0")[0]) for raw in RAW[:8]
        ]
        assert all(abs(f.timestamp - time.time()) < 5 for f in batch)
    for raw in RAW[8:]:
        sender.send(raw)
    assert [fields(f) for f in bulk.drain()] == [
        fields(parse_frame(raw, [], "can_s0")[0]) for raw in RAW[8:]
    ]
    # a datagram that is no CAN frame fails the bulk reading too
    sender.send(b"\x00" * 5)
    with pytest.raises(ConnectionError, match="5 bytes"):
        bulk.drain()


def test_a_can_sockets_control_data_is_read_from_the_bulk_slots() -> None:
    """The slots as a CAN socket's recvmmsg fills them (AF_UNIX sends no drop count, so
    the usual pair of cmsgs is written here by hand, as the kernel lays it out: the
    SO_TIMESTAMPNS cmsg, then SO_RXQ_OVFL's, each padded to CMSG_SPACE): every frame
    reads as parse_frame reads it from Python's ancillary list."""
    import ctypes

    from canwatch.sources import socketcan

    a, b = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
    try:
        bulk = socketcan._BulkReceiver(b.fileno())
    finally:
        a.close()
        b.close()
    if bulk.pair_size < 0:
        pytest.skip("not a 64-bit Linux layout")
    head = struct.Struct("@Nii")
    ts = struct.pack("@ll", 1_773_502_200, 250_000_000)
    stamp = head.pack(head.size + len(ts), socket.SOL_SOCKET, SO_TIMESTAMPNS) + ts
    drops = (head.pack(head.size + 4, socket.SOL_SOCKET, SO_RXQ_OVFL) + struct.pack("@I", 7)).ljust(
        socket.CMSG_SPACE(4), b"\0"
    )
    ancillary = [
        (socket.SOL_SOCKET, SO_TIMESTAMPNS, ts),
        (socket.SOL_SOCKET, SO_RXQ_OVFL, struct.pack("@I", 7)),
    ]
    cases = [  # (frame, control data, the ancillary list Python's recvmsg would give)
        (can_frame(0x02051800 | EFF, bytes(range(8))), stamp + drops, ancillary),
        (can_frame(0x123, b"\x01\x02"), stamp, ancillary[:1]),  # no drop count
        (canfd_frame(0x0A080001 | EFF, bytes(range(12)), flags=0x01), stamp + drops, ancillary),
        (can_frame(0x0A080000 | EFF, bytes(range(8)), len8_dlc=12), drops + stamp, ancillary[::-1]),
    ]  # fmt: skip
    base = ctypes.addressof(bulk.slots)
    for i, (raw, control, _) in enumerate(cases):
        ctypes.memmove(base + i * socketcan._SLOT, control, len(control))
        ctypes.memmove(base + i * socketcan._SLOT + socketcan._ANCILLARY, raw, len(raw))
        bulk.headers[i].msg_len = len(raw)
        bulk.headers[i].msg_hdr.msg_controllen = len(control)
    batch: list[Frame] = []
    assert bulk.frames(len(cases), "can_s0", batch.append) == 7
    for ours, (raw, _, anc) in zip(batch, cases, strict=True):
        reference, _ = parse_frame(raw, anc, "can_s0")
        assert fields(ours) == fields(reference) and ours.timestamp == reference.timestamp


def test_control_data_of_any_shape_is_walked() -> None:
    ts = struct.pack("@ll", 1_773_502_200, 250_000_000)
    head = struct.Struct("@Nii")
    stamp = head.pack(head.size + len(ts), socket.SOL_SOCKET, SO_TIMESTAMPNS) + ts
    drops = head.pack(head.size + 4, socket.SOL_SOCKET, SO_RXQ_OVFL) + struct.pack("@I", 7)
    drops = drops.ljust(socket.CMSG_SPACE(4), b"\0")
    assert _walk_control(drops + stamp) == (pytest.approx(1_773_502_200.25), 7)
    assert _walk_control(b"") == (0.0, -1)


def test_the_queues_room_is_read_from_the_socket() -> None:
    """The reader's sleep is set by the room the kernel gave its socket: the receive
    budget it reads back (socket(7): asked, capped at rmem_max, doubled) over what a
    frame is charged; a socket that cannot say gets the kernel's default budget."""
    sender, receiver = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
    try:
        receiver.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 100_000)
        budget = receiver.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
        assert budget == 200_000  # doubled by the kernel
        assert queue_room(receiver) == budget // FRAME_CHARGE_BYTES
        reader = SocketcanReader(receiver, "can_s0")  # asks for 1 MiB itself
        got = receiver.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
        assert reader.queue_frames == got // FRAME_CHARGE_BYTES >= 400
        assert reader.wake_frames == int(reader.queue_frames * QUEUE_FILL)
        # what a frame really costs (a 16-byte datagram here, as a CAN frame there) is
        # less than the charge assumed: the room is never overestimated
        sender.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 100_000)
        sender.setblocking(False)
        held = 0
        with pytest.raises(BlockingIOError):
            while True:
                sender.send(bytes(16))
                held += 1
        assert held > 200_000 // FRAME_CHARGE_BYTES
    finally:
        sender.close()
        receiver.close()
    assert queue_room(object()) == 212_992 // FRAME_CHARGE_BYTES


async def test_a_bus_that_turns_busy_under_the_ticker_wakes_its_reader_in_time() -> None:
    """A reader that slept through a quiet start is never woken by its timer while the
    ticker's takes keep putting it off; each take sets its sleep from the rate the take
    saw, so when the bus turns busier than one queue per tick the reader wakes itself
    before its queue is full. Before, the quiet sleep stayed: the queue overflowed at
    every tick (the kernel drops those frames; here the sender cannot send them)."""
    sndbuf = 40_000  # a small queue, so that small rates overflow it between two ticks
    probe, probe_end = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
    probe.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, sndbuf)
    probe.setblocking(False)
    room = 0
    with pytest.raises(BlockingIOError):
        while True:
            probe.send(can_frame(0x02051800 | EFF, bytes(8)))
            room += 1
    probe.close()
    probe_end.close()
    sender, receiver = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
    receiver.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    sender.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, sndbuf)
    sender.setblocking(False)
    reader = SocketcanReader(receiver, "can_s0")
    # an AF_UNIX queue is bounded by the sender's budget, not the receiver's: tell the
    # reader its real room; it wakes at a quarter of it (margin for a loaded machine)
    reader.queue_frames, reader.wake_frames = room, room // 4
    got: list[int] = []
    sent = dropped = 0

    async def read() -> None:
        async for batch in reader.batches():
            got.extend(int.from_bytes(f.data[:4], "little") for f in batch)

    async def tick() -> None:  # the live ticker: takes every queued frame each 100 ms
        while True:
            await asyncio.sleep(0.1)
            got.extend(int.from_bytes(f.data[:4], "little") for f in reader.take())

    async def send(per_tick: float, seconds: float) -> None:
        nonlocal sent, dropped
        rate = per_tick * room / 0.1  # frames/s
        start = time.monotonic()
        due_before = 0
        while (elapsed := time.monotonic() - start) < seconds:
            due = int(elapsed * rate)
            # a late step sends at most three steps' worth: a stalled test machine
            # must not turn into a burst no bus delivers
            for _ in range(min(due - due_before, max(1, int(rate * 0.006)))):
                try:
                    sender.send(can_frame(0x02051800 | EFF, sent.to_bytes(4, "little") + bytes(4)))
                except BlockingIOError:
                    dropped += 1  # the queue is full: the kernel would drop it
                sent += 1
            due_before = due
            await asyncio.sleep(0.002)

    tasks = [asyncio.create_task(read()), asyncio.create_task(tick())]
    try:
        await send(0.1, 0.3)  # quiet: the reader sleeps long, the ticker reads
        assert reader._timer is not None and reader._delay > 0.1  # longer than a tick
        await send(0.5, 0.3)
        await send(0.8, 0.3)
        await send(1.2, 0.8)  # more than the queue holds between two ticks
        busy_delay = reader._delay
        deadline = time.monotonic() + 10
        while len(got) < sent - dropped:
            assert time.monotonic() < deadline, (len(got), sent, dropped)
            await asyncio.sleep(0.01)
    finally:
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        sender.close()
        receiver.close()
    assert dropped == 0, f"{dropped} of {sent} frames found the queue ({room}) full"
    assert got == list(range(sent))  # every frame once, in order
    assert busy_delay < 0.1  # busy: it wakes itself between two ticks


async def test_a_busy_loop_shortens_the_readers_sleep() -> None:
    """The queue fills on while the event loop is busy (a long tick at a high rate): a
    timer that fired late shortens the sleeps after it by that lateness."""
    sender, receiver = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
    receiver.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    reader = SocketcanReader(receiver, "can_s0")
    got: list[int] = []

    async def read() -> None:
        async for batch in reader.batches():
            got.extend(f.arbitration_id for f in batch)

    task = asyncio.create_task(read())
    try:
        for n in range(3):  # a steady trickle: the reader sleeps on its timer
            sender.send(can_frame(0x02051800 | EFF | n, bytes(8)))
            await asyncio.sleep(0.03)
        deadline = time.monotonic() + 10
        while reader._timer is None:
            assert time.monotonic() < deadline
            await asyncio.sleep(0.005)
        timer = reader._timer
        assert reader._stall == 0.0
        time.sleep(max(0.0, timer.when() - asyncio.get_running_loop().time()) + 0.08)
        sender.send(can_frame(0x02051800 | EFF | 3, bytes(8)))
        while len(got) < 4:  # the late wake-up reads it
            assert time.monotonic() < deadline
            await asyncio.sleep(0.001)
        stall = reader._stall
        assert stall >= 0.07
        # a rate whose plain sleep is 240 ms: the sleep is that, less the lateness
        now = time.monotonic()
        reader._rate_since, reader._rate_counted = now - 1.0, reader.frames_read - 0
        reader._rate_counted -= round(reader.wake_frames / 0.24)
        reader._retime(now)
        assert reader._delay == pytest.approx(max(COALESCE_MIN_S, 0.24 - stall), abs=0.005)
    finally:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
        sender.close()
        receiver.close()


async def test_a_timed_wake_up_reads_every_bus_and_loses_nothing() -> None:
    """When one bus's reader wakes on its timer it empties the other buses' sockets too
    (one wake-up between two ticks instead of one per bus): those frames come out once,
    in order, in that bus's next batch or the ticker's take, and its own wake-up is put
    off by a whole sleep."""
    pairs = [socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM) for _ in range(2)]
    for sender, receiver in pairs:
        receiver.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        sender.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
    fast = SocketcanReader(pairs[0][1], "can_s0")
    slow = SocketcanReader(pairs[1][1], "can_s1")
    got: dict[str, list[int]] = {"can_s0": [], "can_s1": []}

    async def run(reader: SocketcanReader) -> None:
        async for batch in reader.batches():
            got[reader.bus].extend(f.arbitration_id & 0xFFFF for f in batch)

    def send(index: int, first: int, count: int) -> None:
        for n in range(first, first + count):
            pairs[index][0].send(can_frame(0x02050000 | EFF | n, bytes(8)))

    async def until(done: Any) -> None:
        deadline = time.monotonic() + 10
        while not done():
            assert time.monotonic() < deadline, got
            await asyncio.sleep(0.005)

    tasks = [asyncio.create_task(run(r)) for r in (fast, slow)]
    try:
        await asyncio.sleep(0.01)  # both wait for their sockets
        send(0, 0, 1)
        send(1, 0, 1)
        await until(lambda: len(got["can_s0"]) == len(got["can_s1"]) == 1)
        assert fast._timer is not None and slow._timer is not None  # asleep on timers
        slow._delay = 30.0  # the quiet bus: its own wake-up is far away
        slow._put_off()
        send(1, 1, 7)
        send(0, 1, 3)
        fast._delay = 0.02  # the busy bus wakes first
        fast._put_off()
        await until(lambda: len(got["can_s0"]) == 4)
        # the busy reader's timed wake-up read can_s1's socket too: kept, not yet sent
        assert got["can_s1"] == [0] and len(slow._carry) == 7
        assert slow._timer is not None  # put off, still asleep
        send(1, 8, 2)
        taken = [f.arbitration_id & 0xFFFF for f in slow.take()]  # the ticker's take
        assert taken == list(range(1, 10)) and slow._carry == []
        assert got["can_s1"] + taken == list(range(10))  # each frame once, in order
    finally:
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        for sender, receiver in pairs:
            sender.close()
            receiver.close()


async def test_two_live_buses_are_judged_in_time_order_without_false_silences(
    socketcan_on_unix: Path, tmp_path: Path
) -> None:
    """Each bus is its own live source, so a tick processes one batch per bus. Put one
    after the other, the first bus's heartbeats of the whole tick came before any of the
    second's: the second looked silent at the first's time (a false bus_heartbeat_lost
    and its restore, five a second on a two-bus robot). Merged in time order, a robot
    whose buses both carry the heartbeat raises nothing; one bus that stops still does."""
    sources = [LiveBusSource(parse_bus_spec(f"socketcan:can_s{n}")) for n in range(2)]
    runtime = LiveRuntime(Settings(bus_health=False, record_dir=tmp_path / "rec"), sources)
    sender = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    paths = [str(socketcan_on_unix / f"can_s{n}.sock") for n in range(2)]
    beat = can_frame(HEARTBEAT | EFF, heartbeat_payload(enabled=True, match_time=100))

    def kinds() -> list[str]:
        return [e.kind for e in runtime.monitor.events.events if "heartbeat" in e.kind]

    try:
        await runtime.start()
        ticker = runtime._ticker
        assert ticker is not None
        ticker.cancel()  # ticks by hand: one every 8 heartbeats (160 ms, a late tick)
        await asyncio.gather(ticker, return_exceptions=True)
        deadline = time.monotonic() + 10
        while any(s.status is not SourceStatus.ACTIVE for s in sources):
            assert time.monotonic() < deadline
            await asyncio.sleep(0.01)
        for n in range(64):  # both buses carry the heartbeat every 20 ms
            for path in paths if n % 2 else paths[::-1]:
                sender.sendto(beat, path)
            await asyncio.sleep(0.02)
            if n % 8 == 7:
                runtime.tick()
        matches = runtime.monitor.heartbeats.matches
        assert matches["can_s0"].judged and matches["can_s1"].judged  # silences are judged
        assert kinds() == []
        for n in range(16):  # can_s1 stops: a real bus silence, told once
            sender.sendto(beat, paths[0])
            await asyncio.sleep(0.02)
            if n % 8 == 7:
                runtime.tick()
        assert kinds() == ["bus_heartbeat_lost"]
        assert "bus_heartbeat_lost:can_s1" in runtime.monitor.alarms
    finally:
        sender.close()
        await runtime.stop()


def test_batches_merge_in_time_each_in_its_own_order() -> None:
    def frames(bus: str, stamps: list[float]) -> list[Frame]:
        return [Frame(t, bus, n, b"") for n, t in enumerate(stamps)]

    a = frames("can_s0", [1.0, 1.1, 1.3])
    b = frames("can_s1", [1.05, 1.2, 1.25])
    assert [f.timestamp for f in merge_in_time([a, b])] == [1.0, 1.05, 1.1, 1.2, 1.25, 1.3]
    # the wall clock set back inside one bus's batch: that batch is never reordered
    stepped = frames("can_s1", [1.05, 0.5, 0.6])
    merged = merge_in_time([a, stepped])
    assert [f for f in merged if f.bus == "can_s1"] == stepped
    assert [f for f in merged if f.bus == "can_s0"] == a
    assert len(merged) == 6


async def test_live_batches_wait_for_the_tick_and_none_is_lost(
    socketcan_on_unix: Path, tmp_path: Path
) -> None:
    """A live source's batches are processed at the next tick, all of them as one batch
    with the frames the tick takes itself, in the order they came; at stop every frame
    still waiting goes into the monitor and the recording."""
    source = LiveBusSource(parse_bus_spec("socketcan:can_s0"))
    runtime = LiveRuntime(Settings(bus_health=False, record_dir=tmp_path / "rec"), [source])
    sender = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    path = str(socketcan_on_unix / "can_s0.sock")
    feeds: list[int] = []
    feed = runtime.pipeline.feed

    def counted(batch: Any) -> None:
        feeds.append(len(batch))
        feed(batch)

    runtime.pipeline.feed = counted  # type: ignore[method-assign]
    monitor = runtime.monitor

    async def until_read(n: int) -> None:
        deadline = time.monotonic() + 10
        while source.stats.frames < n:
            assert time.monotonic() < deadline
            await asyncio.sleep(0.005)

    try:
        await runtime.start()
        ticker = runtime._ticker
        assert ticker is not None
        ticker.cancel()  # every tick by hand from here (the runtime still has a ticker)
        await asyncio.gather(ticker, return_exceptions=True)
        deadline = time.monotonic() + 10
        while source.status is not SourceStatus.ACTIVE:
            assert time.monotonic() < deadline
            await asyncio.sleep(0.01)
        runtime.recording.start()
        for n in range(4):
            sender.sendto(can_frame(0x02051800 | EFF, bytes([n] * 8)), path)
        await until_read(4)  # the reader's batch: waiting for the tick
        assert monitor.frames == 0 and feeds == []
        sender.sendto(can_frame(0x02051800 | EFF, bytes([4] * 8)), path)
        runtime.tick()
        assert feeds == [5] and monitor.frames == 5  # one batch: waiting + taken
        for n in range(5, 9):
            sender.sendto(can_frame(0x02051800 | EFF, bytes([n] * 8)), path)
        await until_read(9)
        assert monitor.frames == 5  # waiting again
    finally:
        sender.close()
        await runtime.stop()  # the frames still waiting: processed and recorded
    assert monitor.frames == 9 and sum(feeds) == 9
    assert [f.data[0] for f in runtime.ring] == list(range(9))
    recorded = [p for p in (tmp_path / "rec").rglob("*") if p.is_file()]
    assert len(recorded) == 1 and len(recorded[0].read_text().splitlines()) == 9
