"""Every kind of source through every endpoint that carries sources, on a real server.

Issue 14, item 1: the slcan source added three fields to its description that the
``Source`` schema forbids, and ``/api/health`` answered 500 while ``/ws`` sent hello and
closed. No test had built a health answer or a snapshot with that source. Here each
kind of source ``canwatch serve`` can run is put behind a real uvicorn server on
127.0.0.1 and fed a heartbeat and a SPARK MAX: socketcan (python-can's own socketcan
code, its AF_CAN socket replaced by one end of an AF_UNIX socketpair, since this
kernel has no AF_CAN), python-can's slcan and our slcanfast (a fake adapter on a pty),
socketcand (a fake server on loopback), virtual, a replay of every log format
``open_log`` reads (parametrized over ``SUPPORTED_SUFFIXES``: a format added there
without a writer here fails), and the demo. Each must give a WebSocket hello,
snapshot and deltas, ``/api/health``, ``/api/buses`` and ``/api/devices`` that validate
against the exported JSON schema, with its kind-specific fields in a typed ``details``.
"""

from __future__ import annotations

import contextlib
import os
import socket
import struct
import tty
import uuid
from collections.abc import AsyncIterator, Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can
import can.interfaces.socketcan.socketcan as python_can_socketcan
import httpx
import jsonschema
import pytest
import websockets

from canwatch.api.app import create_app
from canwatch.candump import format_line
from canwatch.config import Settings
from canwatch.frame import Frame
from canwatch.live import LiveRuntime
from canwatch.protocol import protocol_json_schema
from canwatch.sources.base import FrameSource, SourceStatus
from canwatch.sources.bus import LiveBusSource
from canwatch.sources.demo import DemoSource
from canwatch.sources.readers import SUPPORTED_SUFFIXES
from canwatch.sources.replay import ReplaySource
from canwatch.sources.slcan import SlcanSource
from tests.scenario import HEARTBEAT, heartbeat_payload
from tests.test_api import SPARK12, wait_until
from tests.test_faults import FakeSocketcand
from tests.test_ws import live_server, next_of

TIMEOUT_S = 10.0
FRAMES = 20  # heartbeats and SPARK frames each, per live source
SPARK12_KEY = "/2/5/12"  # on whichever bus the source names (can0 for channel 0 of a BLF)

_SCHEMA = protocol_json_schema()


def check_rest(path: str, body: Any) -> None:
    jsonschema.Draft202012Validator({"$defs": _SCHEMA["$defs"], **_SCHEMA["rest"][path]}).validate(
        body
    )


def robot_traffic(count: int = FRAMES) -> list[tuple[int, bytes]]:
    out: list[tuple[int, bytes]] = []
    for n in range(count):
        out.append((HEARTBEAT, heartbeat_payload(enabled=True)))
        out.append((SPARK12, bytes([n % 256, 1, 2, 3, 4, 5, 6, 7])))
    return out


def robot_frames(count: int = FRAMES, bus: str = "can_s0") -> list[Frame]:
    return [
        Frame(round(1700000000.0 + i * 0.01, 6), bus, arb, data)
        for i, (arb, data) in enumerate(robot_traffic(count))
    ]


Feed = Callable[[Sequence[tuple[int, bytes]]], None]


@dataclass
class Case:
    """One source behind the server, how to feed it (None: it makes its own frames) and
    what its ``details`` must say."""

    source: FrameSource
    feed: Feed | None
    details_type: str
    kind: str


# ---------------------------------------------------------------- the sources
@contextlib.contextmanager
def socketcan_on_a_socketpair(monkeypatch: pytest.MonkeyPatch) -> Iterator[Case]:
    """python-can's SocketcanBus reading ``struct can_frame`` from an AF_UNIX datagram
    socket: everything after socket creation (options, recvmsg with kernel timestamps,
    the frame layout, the Notifier on the descriptor) is python-can's socketcan path."""
    ours, robot = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
    monkeypatch.setattr(python_can_socketcan, "create_socket", lambda: ours)
    monkeypatch.setattr(python_can_socketcan, "bind_socket", lambda sock, channel="": None)

    def feed(frames: Sequence[tuple[int, bytes]]) -> None:
        for arb, data in frames:  # struct can_frame: id | EFF flag, dlc, 3 pad, 8 data
            robot.send(struct.pack("=IB3x8s", arb | 0x80000000, len(data), data))

    try:
        yield Case(LiveBusSource("socketcan:can_s0"), feed, "bus", "socketcan")
    finally:
        robot.close()
        ours.close()


@contextlib.contextmanager
def pty_adapter() -> Iterator[tuple[str, Callable[[bytes], None]]]:
    master, slave = os.openpty()
    tty.setraw(slave)  # raw before the first byte: a cooked pty turns \r into \n

    def write(data: bytes) -> None:
        os.write(master, data)

    try:
        yield os.ttyname(slave), write
    finally:
        for fd in (master, slave):
            with contextlib.suppress(OSError):
                os.close(fd)


def slcan_lines(frames: Sequence[tuple[int, bytes]]) -> bytes:
    """What a CANable writes for received frames: ``T<id8><dlc><hex>\\r``."""
    return b"".join(b"T%08X%d%s\r" % (a, len(d), d.hex().upper().encode()) for a, d in frames)


@contextlib.asynccontextmanager
async def case_for(
    kind: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> AsyncIterator[Case]:
    if kind == "socketcan":
        with socketcan_on_a_socketpair(monkeypatch) as case:
            yield case
    elif kind in ("slcan", "slcanfast"):
        with pty_adapter() as (tty_path, write):
            if kind == "slcan":
                source: FrameSource = LiveBusSource(
                    f"slcan:{tty_path},sleep_after_open=0,name=can_s0"
                )
                yield Case(source, lambda f: write(slcan_lines(f)), "bus", "slcan")
            else:
                source = SlcanSource(f"slcanfast:{tty_path},name=can_s0")
                yield Case(source, lambda f: write(slcan_lines(f)), "slcanfast", "slcanfast")
    elif kind == "socketcand":
        server = FakeSocketcand()
        await server.start()
        try:
            source = LiveBusSource(
                f"socketcand:can0,host=127.0.0.1,port={server.port},name=can_s0,tcp_tune=false"
            )

            def send(frames: Sequence[tuple[int, bytes]]) -> None:
                server.send(frames)

            case = Case(source, send, "bus", "socketcand")
            case.feed = _after(lambda: bool(server.clients), send)
            yield case
        finally:
            await server.stop()
    elif kind == "virtual":
        channel = f"canwatch-contract-{uuid.uuid4().hex}"
        with can.Bus(interface="virtual", channel=channel) as robot:

            def send_virtual(frames: Sequence[tuple[int, bytes]]) -> None:
                for arb, data in frames:
                    robot.send(can.Message(arbitration_id=arb, data=data))

            yield Case(
                LiveBusSource(f"virtual:{channel},name=can_s0"), send_virtual, "bus", "virtual"
            )
    elif kind == "demo":
        yield Case(DemoSource(speed=1.0), None, "demo", "demo")
    else:
        raise AssertionError(kind)


def _after(ready: Callable[[], bool], feed: Feed) -> Feed:
    """A feed that is only called once ``ready()`` (the fake server has its client)."""

    def guarded(frames: Sequence[tuple[int, bytes]]) -> None:
        assert ready(), "the socketcand client never completed its handshake"
        feed(frames)

    guarded.ready = ready  # type: ignore[attr-defined]
    return guarded


# ---------------------------------------------------------------- logs of every format
def write_log(path: Path, frames: Sequence[Frame]) -> None:
    """``frames`` in the format ``path``'s suffix names: candump by our own formatter,
    REVLOG and packet captures by the byte layouts tests/test_log_formats.py builds,
    every other format by python-can's writer for that suffix (``can.Logger``)."""
    from tests.test_log_formats import (
        pcap_file,
        pcapng_block,
        pcapng_option,
        revlog_record,
        socketcan_bytes,
    )

    name = path.name.lower()
    if name.endswith(".log"):
        path.write_text("".join(format_line(f) for f in frames))
        return
    if name.endswith(".revlog"):  # v1: one record of (ms, id, data) entries
        t0 = frames[0].timestamp
        entries = b"".join(
            struct.pack("<LL8s", round((f.timestamp - t0) * 1000), f.arbitration_id, f.data)
            for f in frames
        )
        path.write_bytes(revlog_record(2, entries))
        return
    if name.endswith(".pcap"):  # tcpdump -i can0: LINKTYPE_CAN_SOCKETCAN
        path.write_bytes(pcap_file(227, [(f.timestamp, socketcan_bytes(f, ">")) for f in frames]))
        return
    if name.endswith(".pcapng"):
        shb = pcapng_block(0x0A0D0D0A, struct.pack("<LHHq", 0x1A2B3C4D, 1, 0, -1))
        idb = pcapng_block(1, struct.pack("<HHL", 227, 0, 262144) + pcapng_option(2, b"can_s0"))
        blocks = shb + idb
        for f in frames:
            ticks = round(f.timestamp * 1e6)
            packet = socketcan_bytes(f, ">")
            blocks += pcapng_block(
                6,
                struct.pack("<LLLLL", 0, ticks >> 32, ticks & 0xFFFFFFFF, len(packet), len(packet))
                + packet,
            )
        path.write_bytes(blocks)
        return
    if name.endswith(".mf4"):
        # asammdf is canwatch's optional mf4 extra (not in the lock): an optional
        # dependency may skip, a required one never does
        pytest.importorskip("asammdf", reason="the optional mf4 extra (asammdf) is not installed")
    try:
        writer = can.Logger(str(path))
    except ValueError as exc:
        pytest.fail(
            f"no way to write a {path.suffix} log for the contract test ({exc}): add a "
            "writer to tests/test_source_contract.py::write_log"
        )
    with writer:
        for f in frames:
            writer.on_message_received(
                can.Message(
                    timestamp=f.timestamp,
                    arbitration_id=f.arbitration_id,
                    is_extended_id=f.is_extended,
                    data=f.data,
                    channel=0,
                )
            )


# ---------------------------------------------------------------- the contract
async def check_contract(
    tmp_path: Path, case: Case, expected_frames: int, expect_device: bool = True
) -> dict[str, Any]:
    """Server up with ``case.source``; feed it; check WS + REST; the source's dict."""
    settings = Settings(
        record_dir=tmp_path / "recordings", frontend_dist=tmp_path / "none", delta_hz=10.0
    )
    app = create_app(settings, sources=[case.source])
    runtime: LiveRuntime = app.state.runtime
    async with live_server(app, settings) as port:
        await wait_until(
            lambda: case.source.status in (SourceStatus.ACTIVE, SourceStatus.STOPPED), TIMEOUT_S
        )
        async with websockets.connect(f"ws://127.0.0.1:{port}/ws", max_size=None) as ws:
            hello = await next_of(ws, "hello")  # next_of validates every message it reads
            assert hello["protocol"] == 2
            await next_of(ws, "snapshot")
            if case.feed is not None:
                ready = getattr(case.feed, "ready", None)
                if ready is not None:
                    await wait_until(ready, TIMEOUT_S)
                case.feed(robot_traffic())
            await wait_until(lambda: runtime.monitor.frames >= expected_frames, TIMEOUT_S)
            for _ in range(3):
                await next_of(ws, "delta")
            await ws.send('{"type":"resync"}')
            snapshot = await next_of(ws, "snapshot")
            for _ in range(2):
                await next_of(ws, "delta")
        async with httpx.AsyncClient(base_url=f"http://127.0.0.1:{port}", timeout=5.0) as http:
            bodies = {}
            for path in ("/api/health", "/api/buses", "/api/devices"):
                response = await http.get(path)
                assert response.status_code == 200, (path, response.text)
                check_rest(path, response.json())
                bodies[path] = response.json()
    (source,) = snapshot["sources"]
    assert bodies["/api/health"]["sources"][0]["name"] == source["name"]
    assert bodies["/api/health"]["sources"][0]["details"]["type"] == case.details_type
    assert source["kind"] == case.kind
    assert source["details"]["type"] == case.details_type
    assert [b["name"] for b in bodies["/api/buses"]] != []
    if expect_device:
        assert any(d["key"].endswith(SPARK12_KEY) for d in bodies["/api/devices"])
        assert any(d["key"].endswith(SPARK12_KEY) for d in snapshot["devices"])
    return dict(source)


LIVE_KINDS = ["socketcan", "slcan", "slcanfast", "socketcand", "virtual"]


@pytest.mark.parametrize("kind", LIVE_KINDS)
async def test_every_live_source_kind_through_every_endpoint(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, kind: str
) -> None:
    async with case_for(kind, tmp_path, monkeypatch) as case:
        source = await check_contract(tmp_path, case, expected_frames=2 * FRAMES)
    details = source["details"]
    if kind == "slcanfast":
        assert details["timestamped"] == 0  # the fake adapter sends no Z1 stamps
        assert details["dropped_frames"] == 0 and details["adapter_errors"] == 0
        assert details["bitrate"] == 1_000_000
    else:
        assert details["interface"] == kind
        assert isinstance(details["channel"], str) and details["channel"]


async def test_the_demo_through_every_endpoint(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    async with case_for("demo", tmp_path, monkeypatch) as case:
        source = await check_contract(tmp_path, case, expected_frames=100, expect_device=False)
    assert source["details"] == {"type": "demo", "speed": 1.0}


REPLAY_SUFFIXES = [*SUPPORTED_SUFFIXES, ".log.gz"]
# formats whose reader needs a real file cannot be gzipped; the others can (one tested)


@pytest.mark.parametrize("suffix", REPLAY_SUFFIXES)
async def test_a_replay_of_every_log_format_through_every_endpoint(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, suffix: str
) -> None:
    frames = robot_frames()
    log = tmp_path / f"robot{suffix}"
    if suffix == ".log.gz":
        import gzip

        plain = tmp_path / "plain.log"
        write_log(plain, frames)
        log.write_bytes(gzip.compress(plain.read_bytes()))
    else:
        write_log(log, frames)
    case = Case(ReplaySource(log, speed=0, default_bus="can_s0"), None, "replay", "replay")
    source = await check_contract(tmp_path, case, expected_frames=len(frames))
    details = source["details"]
    span = frames[-1].timestamp - frames[0].timestamp
    assert details["file"] == log.name
    assert details["speed"] == 0 and details["loop"] is False and details["loop_number"] == 1
    assert details["length_s"] == pytest.approx(span, abs=1e-3)
    assert details["position_s"] == pytest.approx(span, abs=1e-3)
