"""WebSocket abuse on a real server (127.0.0.1, a free port), next to a good client.

Somebody on the event Wi-Fi pokes at ``/ws``: junk, unknown message types, binary
frames, oversize messages, invalid UTF-8, a frame header announcing a terabyte,
floods of subscribes. Each abuser gets a clear ``{"type":"error"}`` answer or a
close with a code and a reason, and meanwhile a well-behaved dashboard connected to
the same server keeps receiving one delta per tick, in sequence, at the configured
rate. Every wait and every loop here is bounded.
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import itertools
import json
import os
import socket
import struct
import time
from collections.abc import AsyncIterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import websockets
from websockets.asyncio.client import ClientConnection

from canwatch.api.app import create_app
from canwatch.api.server import WS_MAX_MESSAGE
from canwatch.api.ws import (
    MAX_CLIENT_MESSAGE,
    MAX_ERRORS,
    MAX_MESSAGES_PER_WINDOW,
    RESYNC_BURST,
    RESYNC_PER_S,
)
from canwatch.config import Settings
from canwatch.live import LiveRuntime
from canwatch.sources.demo import DemoSource
from tests.test_api import wait_until
from tests.test_ws import check_message, live_server, next_of, receive

DELTA_HZ = 10.0
CLOSE_POLICY = 1008
CLOSE_TOO_BIG = 1009
CLOSE_BAD_DATA = 1007


@contextlib.asynccontextmanager
async def demo_server(tmp_path: Path, **extra: Any) -> AsyncIterator[tuple[int, LiveRuntime]]:
    """The demo robot at 1x (about 3,300 frames/s) behind a real uvicorn server."""
    settings = Settings(
        demo=True,
        delta_hz=DELTA_HZ,
        record_dir=tmp_path,
        frontend_dist=tmp_path / "none",
        # every test client comes from 127.0.0.1; the per-address limit is tested apart
        max_clients_per_address=64,
        **extra,
    )
    demo = DemoSource(speed=1.0)
    app = create_app(settings, sources=[demo])
    runtime: LiveRuntime = app.state.runtime
    async with live_server(app, settings) as port:
        await wait_until(lambda: demo.stats.frames > 0, 5.0)
        yield port, runtime


@dataclass
class GoodClient:
    """A dashboard that reads everything and checks the delta sequence."""

    port: int
    deltas: list[float] = field(default_factory=list)  # monotonic arrival times
    problems: list[str] = field(default_factory=list)
    ready: asyncio.Event = field(default_factory=asyncio.Event)
    stop: asyncio.Event = field(default_factory=asyncio.Event)

    async def run(self) -> None:
        async with websockets.connect(f"ws://127.0.0.1:{self.port}/ws", max_size=None) as ws:
            await next_of(ws, "hello")
            seq = (await next_of(ws, "snapshot"))["seq"]
            self.ready.set()
            while not self.stop.is_set():
                msg = await receive(ws, 2.0)
                if msg["type"] == "delta":
                    if msg["seq"] != seq + 1:
                        self.problems.append(f"seq {seq} -> {msg['seq']}")
                    seq = msg["seq"]
                    self.deltas.append(time.monotonic())
                elif msg["type"] == "snapshot":  # only sent when a client falls behind
                    self.problems.append("resynced by snapshot: it fell behind")
                    seq = msg["seq"]

    def rate_between(self, start: float, end: float) -> tuple[int, float]:
        inside = [t for t in self.deltas if start <= t <= end]
        gaps = [b - a for a, b in itertools.pairwise(inside)]
        return len(inside), max(gaps, default=0.0)


async def closed_with(ws: ClientConnection, timeout: float = 10.0) -> tuple[int, str]:
    """Read (and check) whatever comes until the server closes; its code and reason."""
    deadline = time.monotonic() + timeout
    with pytest.raises(websockets.ConnectionClosed) as closed:
        while time.monotonic() < deadline:
            text = await asyncio.wait_for(ws.recv(), max(0.05, deadline - time.monotonic()))
            assert isinstance(text, str)
            check_message(text)
        raise AssertionError("the server did not close the connection")
    rcvd = closed.value.rcvd
    assert rcvd is not None, "closed without a close frame"
    return rcvd.code, rcvd.reason


# ---------------------------------------------------------------- raw WebSocket frames
def raw_connect(port: int) -> socket.socket:
    sock = socket.create_connection(("127.0.0.1", port), timeout=5.0)
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall(
        (
            f"GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
            f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
            "Sec-WebSocket-Version: 13\r\n\r\n"
        ).encode()
    )
    head = b""
    while b"\r\n\r\n" not in head:
        chunk = sock.recv(1)
        assert chunk, "closed during the handshake"
        head += chunk
    assert head.startswith(b"HTTP/1.1 101"), head
    return sock


def frame_header(opcode: int, length: int) -> bytes:
    """A client frame header (FIN, masked) announcing ``length`` payload bytes."""
    first = 0x80 | opcode
    if length < 126:
        return struct.pack("!BB", first, 0x80 | length)
    if length < 1 << 16:
        return struct.pack("!BBH", first, 0x80 | 126, length)
    return struct.pack("!BBQ", first, 0x80 | 127, length)


def masked_frame(opcode: int, payload: bytes) -> bytes:
    mask = os.urandom(4)
    body = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
    return frame_header(opcode, len(payload)) + mask + body


def _exact(sock: socket.socket, n: int) -> bytes:
    out = b""
    while len(out) < n:
        chunk = sock.recv(n - len(out))
        if not chunk:
            raise ConnectionError("closed mid-frame")
        out += chunk
    return out


def raw_close_code(sock: socket.socket, timeout: float = 10.0) -> tuple[int, str]:
    """Skip server frames until the close frame; its code and reason."""
    sock.settimeout(timeout)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        first, second = _exact(sock, 2)
        length = second & 0x7F
        if length == 126:
            (length,) = struct.unpack("!H", _exact(sock, 2))
        elif length == 127:
            (length,) = struct.unpack("!Q", _exact(sock, 8))
        payload = _exact(sock, length)
        if first & 0x0F == 0x8:
            code = struct.unpack("!H", payload[:2])[0] if len(payload) >= 2 else 1005
            return code, payload[2:].decode(errors="replace")
    raise AssertionError("no close frame")


# ---------------------------------------------------------------- the abusers
async def junk_but_polite(port: int) -> None:
    """One of each bad message, at most MAX_ERRORS of them: each gets an error that
    says what was wrong, and the connection stays usable."""
    bad: list[tuple[str | bytes, str]] = [
        ("{not json", "not JSON"),
        ('"a string"', "JSON object"),
        ("[1, 2]", "JSON object"),
        ("null", "JSON object"),
        ('{"type": 42}', "unknown message type"),
        ('{"type": "reboot_robot"}', "unknown message type"),
        ('{"type": "subscribe"}', "exactly one"),
        ('{"type": "subscribe", "bus": "can_s0", "device_key": "can_s0/2/5/1"}', "exactly one"),
        ('{"type": "subscribe", "bus": ""}', "bad subscribe"),
        ('{"type": "subscribe", "bus": "' + "b" * 65 + '"}', "bad subscribe"),
        ('{"type": "subscribe", "device_key": "../../../etc/passwd"}', "device_key"),
        ('{"type": "ping", "admin": true}', "bad ping"),
        (json.dumps({"type": "ping", "pad": "x" * (MAX_CLIENT_MESSAGE + 1)}), "too large"),
        (b"\x00\xff binary", "binary"),
        ("\x00" * 10, "not JSON"),
    ]
    assert len(bad) <= MAX_ERRORS
    async with websockets.connect(f"ws://127.0.0.1:{port}/ws", max_size=None) as ws:
        await next_of(ws, "snapshot")
        for message, why in bad:
            await ws.send(message)
            error = await next_of(ws, "error")
            assert why.lower() in error["message"].lower(), (message, error)
            await asyncio.sleep(0.03)  # well under the flood rate
        await ws.send('{"type": "ping"}')
        await next_of(ws, "pong")
        await ws.send('{"type": "subscribe", "bus": "can_s0"}')
        assert (await next_of(ws, "frames"))["rows"]  # still a working connection


async def keeps_sending_junk(port: int) -> tuple[int, str]:
    """More than MAX_ERRORS bad messages, slowly: closed for junk, not for flooding."""
    async with websockets.connect(f"ws://127.0.0.1:{port}/ws", max_size=None) as ws:
        await next_of(ws, "snapshot")
        for _ in range(MAX_ERRORS + 1):
            await ws.send('{"type": "nope"}')
            await asyncio.sleep(0.03)
        return await closed_with(ws)


async def subscribe_flood(port: int) -> tuple[int, str]:
    """Valid messages, far too many: a client changing its subscription in a loop."""
    async with websockets.connect(f"ws://127.0.0.1:{port}/ws", max_size=None) as ws:
        await next_of(ws, "snapshot")
        with contextlib.suppress(websockets.ConnectionClosed):
            for i in range(4 * MAX_MESSAGES_PER_WINDOW):
                await ws.send(json.dumps({"type": "subscribe", "bus": f"can_s{i % 5}"}))
        return await closed_with(ws)


async def oversize(port: int) -> tuple[int, str]:
    async with websockets.connect(f"ws://127.0.0.1:{port}/ws", max_size=None) as ws:
        await next_of(ws, "snapshot")
        with contextlib.suppress(websockets.ConnectionClosed):
            await ws.send("x" * (2 * WS_MAX_MESSAGE))
        return await closed_with(ws)


def announces_a_terabyte(port: int) -> tuple[int, str]:
    """A header claiming 2**40 bytes, then nothing: refused from the header alone."""
    with contextlib.closing(raw_connect(port)) as sock:
        sock.sendall(frame_header(0x1, 1 << 40) + os.urandom(4) + b"{")
        return raw_close_code(sock)


def invalid_utf8_text(port: int) -> tuple[int, str]:
    with contextlib.closing(raw_connect(port)) as sock:
        sock.sendall(masked_frame(0x1, b'{"type": "ping", "x": "\xff\xfe"}'))
        return raw_close_code(sock)


# ---------------------------------------------------------------- the test
async def test_abusers_get_answers_or_closes_and_a_good_client_keeps_its_rate(
    tmp_path: Path,
) -> None:
    async with demo_server(tmp_path) as (port, runtime):
        good = GoodClient(port)
        watching = asyncio.create_task(good.run())
        await asyncio.wait_for(good.ready.wait(), 10.0)
        started = time.monotonic()
        ticks_before = runtime.tick_count
        results = await asyncio.wait_for(
            asyncio.gather(
                junk_but_polite(port),
                keeps_sending_junk(port),
                subscribe_flood(port),
                subscribe_flood(port),
                oversize(port),
                asyncio.to_thread(announces_a_terabyte, port),
                asyncio.to_thread(invalid_utf8_text, port),
            ),
            30.0,
        )
        # keep watching for at least 30 ticks (3 s at 10 Hz) of abuse, then a little after
        await wait_until(lambda: runtime.tick_count >= ticks_before + 30, 30.0)
        ended = time.monotonic()
        ticks = runtime.tick_count - ticks_before
        await asyncio.sleep(0.3)
        good.stop.set()
        await asyncio.wait_for(watching, 5.0)

        _, junk, flood_a, flood_b, big, terabyte, utf8 = results
        assert junk == (CLOSE_POLICY, "too many bad messages")
        assert flood_a == flood_b == (CLOSE_POLICY, "too many messages")
        assert big[0] == CLOSE_TOO_BIG
        assert terabyte[0] == CLOSE_TOO_BIG
        assert utf8[0] == CLOSE_BAD_DATA
        # every abuser is gone from the runtime; the good client is still there
        await wait_until(lambda: len(runtime.clients) == 0, 5.0)

        count, _ = good.rate_between(started, ended)
        assert good.problems == []  # in sequence, never resynced
        # a delta for every tick of the server while the abuse went on (its rate
        # against the wall clock is bench/ws_cost_bench.py's and bench/live_bench.py's)
        assert count >= ticks - 2, (count, ticks)


async def test_ten_phones_at_once_and_one_too_many(tmp_path: Path) -> None:
    """Ten dashboards connect at the same moment; past max_clients the server says so."""
    settings = Settings(
        demo=True,
        delta_hz=DELTA_HZ,
        max_clients=10,
        max_clients_per_address=16,  # all ten come from 127.0.0.1; the global cap is tested
        record_dir=tmp_path,
        frontend_dist=tmp_path / "none",
    )
    app = create_app(settings, sources=[DemoSource(speed=1.0)])
    async with live_server(app, settings) as port, contextlib.AsyncExitStack() as stack:
        url = f"ws://127.0.0.1:{port}/ws"
        phones = await asyncio.gather(
            *(stack.enter_async_context(websockets.connect(url, max_size=None)) for _ in range(10))
        )
        for ws in phones:
            await next_of(ws, "snapshot")
        async with websockets.connect(url, max_size=None) as extra:
            code, reason = await closed_with(extra)
        assert (code, reason) == (1013, "too many clients")
        # every phone still gets its deltas
        for ws in phones:
            first = (await next_of(ws, "delta"))["seq"]
            assert (await next_of(ws, "delta"))["seq"] == first + 1


# ---------------------------------------------------------------- rate by cost
async def resync_flood(port: int, stop: asyncio.Event) -> int:
    """``{"type":"resync"}`` 45 times a second (under the 50/s message limit) until
    ``stop``; how many snapshots it was sent."""
    snapshots = 0
    async with websockets.connect(f"ws://127.0.0.1:{port}/ws", max_size=None) as ws:
        await next_of(ws, "snapshot")

        async def count() -> None:
            nonlocal snapshots
            async for text in ws:  # no JSON parsing: this process is the server's too
                if isinstance(text, str) and text.startswith('{"type":"snapshot"'):
                    snapshots += 1

        reading = asyncio.create_task(count())
        while not stop.is_set():
            await ws.send('{"type":"resync"}')
            await asyncio.sleep(1 / 45)
        reading.cancel()
        with contextlib.suppress(asyncio.CancelledError, websockets.ConnectionClosed):
            await reading
    return snapshots


async def test_a_resync_flood_costs_the_flooders_not_the_observer(tmp_path: Path) -> None:
    """Issue 14, item 6: 40 clients asking for a snapshot 45 times a second took the
    server from 10 % to 89 % of a core and an observer from 10 to 6.4 deltas/s. Now a
    snapshot is built once per tick at most, whoever asks, and each client gets at
    most two a second; the observer gets every tick's delta."""
    async with demo_server(tmp_path) as (port, runtime):
        good = GoodClient(port)
        watching = asyncio.create_task(good.run())
        await asyncio.wait_for(good.ready.wait(), 10.0)
        builds = runtime.snapshot_builds
        ticks = runtime.tick_count
        first_delta = len(good.deltas)
        stop = asyncio.Event()
        flooders = [asyncio.create_task(resync_flood(port, stop)) for _ in range(20)]
        await wait_until(lambda: runtime.tick_count >= ticks + 20, 20.0)  # 2 s at 10 Hz
        window_s = (runtime.tick_count - ticks) / DELTA_HZ
        stop.set()
        sent = await asyncio.wait_for(asyncio.gather(*flooders), 20.0)
        ticks_in_window = runtime.tick_count - ticks
        built = runtime.snapshot_builds - builds
        await asyncio.sleep(0.3)
        good.stop.set()
        await asyncio.wait_for(watching, 5.0)
    # the cost: one build per tick at most (plus the flooders' own first snapshots)
    assert built <= ticks_in_window + 2, (built, ticks_in_window)
    # each flooder: its burst, then two a second (time measured in ticks, not wall time)
    most = RESYNC_BURST + RESYNC_PER_S * (window_s + 1.0) + 1
    assert max(sent) <= most, (sent, most)
    # the observer: every delta of every tick, in sequence, never resynced
    assert good.problems == []
    assert len(good.deltas) - first_delta >= ticks_in_window - 2
