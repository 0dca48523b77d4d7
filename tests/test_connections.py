"""Connection hygiene on a real server (127.0.0.1, a free port): issue 14, items 2, 3, 5.

Each test is the reproduction of a finding, bounded in time and count:
- one huge header line froze the server (a 200 MB header: over two minutes with
  ``/api/health`` unanswered; a 32 MB one was answered 200): now 431 once the header
  passes 16 KiB, the connection cut off after a few megabytes at most;
- idle and half-sent connections were never closed: now 408 after the request timeout;
- 1,010 of them used up a 1,024-file limit: now connections are capped below what the
  open-file limit allows, the next one gets 503 at once, and the source keeps running;
- 64 WebSockets from one address locked out every dashboard: now 8 per address, and
  the last slots are kept for this machine;
- a response nobody reads held its socket (and an export's file) for as long as the
  client kept the connection: now aborted after the write stall timeout.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import resource
import socket
import subprocess
import sys
import time
from collections.abc import AsyncIterator
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest
import websockets

from canwatch.api.app import create_app
from canwatch.api.connections import (
    FD_RESERVE,
    ConnectionGuard,
    ConnectionLimits,
    connection_cap,
)
from canwatch.api.ws import admission_refusal
from canwatch.config import Settings
from canwatch.sources.demo import DemoSource
from tests.test_api import wait_until
from tests.test_ws import live_server, next_of
from tests.test_ws_abuse import closed_with

TIMEOUT_S = 10.0


@contextlib.asynccontextmanager
async def server(tmp_path: Path, **extra: Any) -> AsyncIterator[tuple[int, Any]]:
    settings = Settings(
        demo=True, record_dir=tmp_path / "rec", frontend_dist=tmp_path / "none", **extra
    )
    app = create_app(settings, sources=[DemoSource(speed=1.0)])
    async with live_server(app, settings) as port:
        yield port, app


async def http_get(port: int, path: str = "/api/health", header: bytes = b"") -> bytes:
    """One request on a fresh connection; the status line and headers of the answer."""
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    try:
        writer.write(b"GET %s HTTP/1.1\r\nHost: 127.0.0.1\r\n%s\r\n" % (path.encode(), header))
        await writer.drain()
        head = await asyncio.wait_for(reader.readuntil(b"\r\n\r\n"), TIMEOUT_S)
        return head
    finally:
        writer.close()


async def read_all(reader: asyncio.StreamReader) -> bytes:
    """Whatever the server sends until it closes (a reset ends it too)."""
    out = b""
    with contextlib.suppress(ConnectionError):
        while chunk := await asyncio.wait_for(reader.read(65536), TIMEOUT_S):
            out += chunk
    return out


# ---------------------------------------------------------------- header size
async def test_a_header_over_16_kib_is_431_and_one_under_it_is_answered(tmp_path: Path) -> None:
    async with server(tmp_path) as (port, app):
        ok = await http_get(port, header=b"X-Big: " + b"a" * 12_000 + b"\r\n")
        assert ok.startswith(b"HTTP/1.1 200")
        reader, writer = await asyncio.open_connection("127.0.0.1", port)
        writer.write(
            b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Big: " + b"a" * 20_000 + b"\r\n\r\n"
        )
        await writer.drain()
        answer = await read_all(reader)  # and the server ends the connection
        writer.close()
        assert answer.startswith(b"HTTP/1.1 431 Request Header Fields Too Large\r\n"), answer[:80]
        assert b"connection: close" in answer
        assert app.state.connection_guard.header_too_large == 1


async def test_a_huge_header_is_cut_off_and_the_server_keeps_answering(tmp_path: Path) -> None:
    """64 MiB of one header line: the server stops reading a few megabytes in (what the
    kernel buffers), never answers it 200, and answers everyone else meanwhile."""
    async with server(tmp_path) as (port, app):
        reader, writer = await asyncio.open_connection("127.0.0.1", port)
        writer.write(b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Big: ")
        chunk = b"a" * (1 << 20)
        sent = 0
        cut_off = False
        try:
            for _ in range(64):
                writer.write(chunk)
                await asyncio.wait_for(writer.drain(), TIMEOUT_S)
                sent += len(chunk)
                # another client is answered while the attack goes on
                assert (await http_get(port)).startswith(b"HTTP/1.1 200")
            writer.write(b"\r\n\r\n")
            await writer.drain()
        except ConnectionError:
            cut_off = True
        answer = b"" if cut_off else await read_all(reader)
        writer.close()
        assert cut_off or answer.startswith(b"HTTP/1.1 431"), answer[:60]
        assert sent < 32 * (1 << 20), f"the server read {sent} bytes of header"
        assert app.state.connection_guard.header_too_large == 1
        assert (await http_get(port)).startswith(b"HTTP/1.1 200")


# ---------------------------------------------------------------- timeouts
@pytest.mark.parametrize(
    "sent",
    [b"", b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\n"],
    ids=["nothing", "half a request"],
)
async def test_a_connection_without_a_whole_request_is_closed(tmp_path: Path, sent: bytes) -> None:
    async with server(tmp_path, request_timeout=0.5) as (port, app):
        reader, writer = await asyncio.open_connection("127.0.0.1", port)
        writer.write(sent)
        await writer.drain()
        answer = await read_all(reader)  # bounded: TIMEOUT_S per read
        writer.close()
        assert answer.startswith(b"HTTP/1.1 408 Request Timeout\r\n"), answer[:60]
        assert app.state.connection_guard.timed_out == 1


async def test_a_slow_dribbled_request_is_closed_too(tmp_path: Path) -> None:
    """A byte every 0.1 s keeps the connection busy but never makes a request."""
    async with server(tmp_path, request_timeout=0.5) as (port, app):
        reader, writer = await asyncio.open_connection("127.0.0.1", port)
        closed = False
        for byte in b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: " + b"a" * 200:
            try:
                writer.write(bytes([byte]))
                await writer.drain()
            except ConnectionError:
                closed = True
                break
            if reader.at_eof() or app.state.connection_guard.timed_out:
                closed = True
                break
            await asyncio.sleep(0.1)
        writer.close()
        assert closed and app.state.connection_guard.timed_out == 1


async def test_an_idle_keep_alive_connection_is_closed(tmp_path: Path) -> None:
    async with server(tmp_path, keep_alive_timeout=1) as (port, _):
        reader, writer = await asyncio.open_connection("127.0.0.1", port)
        writer.write(b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
        await writer.drain()
        await asyncio.wait_for(reader.readuntil(b"\r\n\r\n"), TIMEOUT_S)
        assert await read_all(reader)  # the body, then the server closes
        writer.close()


# ---------------------------------------------------------------- connection caps
async def test_past_the_connection_cap_a_new_connection_gets_503_at_once(tmp_path: Path) -> None:
    async with server(
        tmp_path, max_connections=16, max_connections_per_address=100, request_timeout=60
    ) as (port, app):
        guard: ConnectionGuard = app.state.connection_guard
        held = [await asyncio.open_connection("127.0.0.1", port) for _ in range(16)]
        await wait_until(lambda: guard.open == 16, TIMEOUT_S)
        reader, writer = await asyncio.open_connection("127.0.0.1", port)
        answer = await read_all(reader)
        writer.close()
        assert answer.startswith(b"HTTP/1.1 503 Service Unavailable\r\n"), answer[:60]
        assert b"retry-after: 5" in answer
        assert guard.refused == 1
        held.pop()[1].close()  # one goes away: room for the next
        await wait_until(lambda: guard.open == 15, TIMEOUT_S)
        assert (await http_get(port)).startswith(b"HTTP/1.1 200")
        for _, w in held:
            w.close()


async def test_one_address_cannot_take_every_connection(tmp_path: Path) -> None:
    async with server(tmp_path, max_connections_per_address=4, request_timeout=60) as (port, app):
        guard: ConnectionGuard = app.state.connection_guard
        held = [await asyncio.open_connection("127.0.0.1", port) for _ in range(4)]
        await wait_until(lambda: guard.open == 4, TIMEOUT_S)
        reader, writer = await asyncio.open_connection("127.0.0.1", port)
        assert (await read_all(reader)).startswith(b"HTTP/1.1 503")
        writer.close()
        assert guard.cap > 4  # the server as a whole had room: the address was refused
        for _, w in held:
            w.close()


def test_the_last_connections_are_kept_for_this_machine() -> None:
    limits = ConnectionLimits(
        max_connections=20, max_connections_per_address=100, loopback_reserved_connections=4
    )
    guard = ConnectionGuard(limits, cap=20)
    assert all(guard.admit(f"10.0.0.{n}") for n in range(16))
    assert not guard.admit("10.0.0.99")  # the network has its 16
    assert not guard.admit("2001:db8::1")
    assert all(guard.admit("127.0.0.1") for _ in range(4))  # the pit laptop gets in
    assert not guard.admit("::1")  # and now the server is full
    assert guard.refused == 3 and guard.open == 20
    guard.release("10.0.0.3")
    assert guard.admit("10.0.0.3") and guard.open == 20


def test_the_connection_cap_fits_the_open_file_limit() -> None:
    assert connection_cap(512, None) == 512
    assert connection_cap(512, 65536) == 512
    assert connection_cap(512, 1024) == (1024 - FD_RESERVE) // 2  # 480: systemd's default
    assert connection_cap(512, 80) == 16  # never below the minimum


# ---------------------------------------------------------------- the file limit
def _flood_server_at(limit: int, port: int) -> subprocess.Popen[bytes]:
    def lower_the_limit() -> None:
        resource.setrlimit(resource.RLIMIT_NOFILE, (limit, limit))

    env = {**os.environ, "CANWATCH_MAX_CONNECTIONS_PER_ADDRESS": "10000"}
    return subprocess.Popen(
        [sys.executable, "-m", "canwatch.cli", "serve", "--demo", "--port", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env=env,
        preexec_fn=lower_the_limit,
    )


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _health(port: int) -> bytes:
    with socket.create_connection(("127.0.0.1", port), timeout=TIMEOUT_S) as s:
        s.sendall(b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n")
        out = b""
        while chunk := s.recv(65536):
            out += chunk
        return out


def test_at_the_open_file_limit_the_server_refuses_connections_and_the_source_runs() -> None:
    """``ulimit -n 256``: 400 connections held open; the ones past the cap get 503 (not a
    reset, not a hang), the process never runs out of descriptors, and the demo robot
    goes on making frames."""
    import json

    limit = 256
    port = _free_port()
    proc = _flood_server_at(limit, port)
    flood: list[socket.socket] = []
    try:
        deadline = time.monotonic() + 20
        while True:
            try:
                first = json.loads(_health(port).split(b"\r\n\r\n", 1)[1])
                break
            except (OSError, IndexError, ValueError):
                assert time.monotonic() < deadline and proc.poll() is None, "no server"
                time.sleep(0.1)
        refused = 0
        for _ in range(400):
            s = socket.create_connection(("127.0.0.1", port), timeout=TIMEOUT_S)
            flood.append(s)
            s.setblocking(False)
            with contextlib.suppress(BlockingIOError):
                if s.recv(64).startswith(b"HTTP/1.1 503"):
                    refused += 1
        fds = len(os.listdir(f"/proc/{proc.pid}/fd"))
        assert fds <= limit - FD_RESERVE // 2, f"{fds} descriptors open"
        # the newest connection, at the cap, is refused with an answer, not a reset
        with socket.create_connection(("127.0.0.1", port), timeout=TIMEOUT_S) as s:
            s.settimeout(TIMEOUT_S)
            assert s.recv(64).startswith(b"HTTP/1.1 503")
        for s in flood:
            s.close()
        flood.clear()
        deadline = time.monotonic() + 20
        while True:  # the held connections are gone: answered again
            try:
                after = json.loads(_health(port).split(b"\r\n\r\n", 1)[1])
                break
            except (OSError, IndexError, ValueError):
                assert time.monotonic() < deadline, "not answering after the flood"
                time.sleep(0.1)
        (source,) = after["sources"]
        assert source["status"] == "active" and source["errors"] == 0
        assert source["frames"] > first["sources"][0]["frames"]
        assert after["connections"]["limit"] == (limit - FD_RESERVE) // 2
        assert after["connections"]["refused"] >= 400 - after["connections"]["limit"]
    finally:
        for s in flood:
            s.close()
        proc.terminate()
        _, err = proc.communicate(timeout=20)
    text = err.decode(errors="replace")
    assert "Too many open files" not in text and "Traceback" not in text, text[-2000:]
    assert f"allows {(limit - FD_RESERVE) // 2} connections" in text


# ---------------------------------------------------------------- stalled writes
async def test_a_response_nobody_reads_is_aborted(tmp_path: Path) -> None:
    rec = tmp_path / "rec"
    rec.mkdir()
    line = b"(1700000000.000000) can0 0205B80C#0001020304050607\n"
    (rec / "2026-03-14_Q1_r1.log").write_bytes(line * 200_000)  # 10 MB
    async with server(tmp_path, write_stall_timeout=0.5) as (port, app):
        guard: ConnectionGuard = app.state.connection_guard
        sock = socket.socket()
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        sock.setblocking(False)
        await asyncio.get_running_loop().sock_connect(sock, ("127.0.0.1", port))
        await asyncio.get_running_loop().sock_sendall(
            sock, b"GET /api/recordings/2026-03-14_Q1_r1.log HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n"
        )
        await wait_until(lambda: guard.stalled == 1, TIMEOUT_S)
        await wait_until(lambda: guard.open == 0, TIMEOUT_S)  # and its socket is gone
        sock.close()
        assert (await http_get(port)).startswith(b"HTTP/1.1 200")


# ---------------------------------------------------------------- WebSocket clients
async def test_one_address_gets_at_most_8_dashboards(tmp_path: Path) -> None:
    async with server(tmp_path) as (port, app):
        guard: ConnectionGuard = app.state.connection_guard
        async with contextlib.AsyncExitStack() as stack:
            url = f"ws://127.0.0.1:{port}/ws"
            phones = [
                await stack.enter_async_context(websockets.connect(url, max_size=None))
                for _ in range(8)
            ]
            for ws in phones:
                await next_of(ws, "snapshot")
            async with websockets.connect(url, max_size=None) as extra:
                code, reason = await closed_with(extra)
            assert (code, reason) == (1013, "too many clients from this address")
            assert len(app.state.runtime.clients) == 8  # of 64: room for everyone else
            assert guard.open == 8  # upgraded connections stay counted
        # and are given back when they end
        await wait_until(lambda: guard.open == 0, TIMEOUT_S)


def _clients(*addresses: str) -> list[Any]:
    return [SimpleNamespace(address=a) for a in addresses]


def test_the_last_dashboards_are_kept_for_this_machine() -> None:
    settings = Settings(max_clients=10, max_clients_per_address=3, loopback_reserved_clients=2)
    phones = _clients(*(f"10.0.0.{n}" for n in range(8)))
    assert admission_refusal(phones, "10.0.0.99", settings) == "too many clients"
    assert admission_refusal(phones, "127.0.0.1", settings) is None
    laptop = [*phones, *_clients("127.0.0.1", "127.0.0.1")]
    assert admission_refusal(laptop, "::1", settings) == "too many clients"
    three = _clients("10.0.0.1", "10.0.0.1", "10.0.0.1")
    assert admission_refusal(three, "10.0.0.1", settings) == "too many clients from this address"
    assert admission_refusal(three, "10.0.0.2", settings) is None
