"""Exports bounded by their response (issue 14, item 4), on a real server on 127.0.0.1.

Found: three export requests whose responses were never read left three
``.canwatch-export-*`` folders (109 MB) in the recordings folder for as long as the
connections stayed open; the slot freed when the conversion ended, not when the
response did; a client that hung up after 1 s left the conversion running to its end
while other exports got 503. Now the converted file lives off the recordings disk,
the slot is held until the response ends, an unread response is aborted after the
write stall timeout (its file removed, the slot freed), and a client that hangs up
stops the conversion at its next batch of frames.
"""

from __future__ import annotations

import asyncio
import socket
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from canwatch.api.app import create_app
from canwatch.api.routes import recordings as routes
from canwatch.config import Settings
from canwatch.sources.demo import DemoSource
from tests.test_api import wait_until
from tests.test_recordings_export import Gate, leftovers
from tests.test_ws import live_server

TIMEOUT_S = 10.0
NAME = "2026-03-14_Q42_r1.log"
LINE = b"(1700000000.%06d) can_s0 0205B80C#0001020304050607\n"


@pytest.fixture
def gate(monkeypatch: pytest.MonkeyPatch) -> Iterator[Gate]:
    g = Gate(monkeypatch)
    try:
        yield g
    finally:
        g.open.set()  # never leave a worker thread waiting


def settings_for(tmp_path: Path, **extra: Any) -> Settings:
    rec = tmp_path / "rec"
    rec.mkdir(exist_ok=True)
    (rec / NAME).write_bytes(b"".join(LINE % n for n in range(20_000)))  # 1 MB
    (tmp_path / "export-tmp").mkdir(exist_ok=True)
    return Settings(
        demo=True,
        record_dir=rec,
        export_temp_dir=tmp_path / "export-tmp",
        frontend_dist=tmp_path / "none",
        **extra,
    )


async def raw_request(port: int, path: str) -> socket.socket:
    """Send a GET and never read the answer (a tiny receive buffer: it stalls at once)."""
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    sock.setblocking(False)
    loop = asyncio.get_running_loop()
    await loop.sock_connect(sock, ("127.0.0.1", port))
    await loop.sock_sendall(sock, f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n".encode())
    return sock


async def status_of(port: int, path: str) -> int:
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    writer.write(f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n".encode())
    await writer.drain()
    line = await asyncio.wait_for(reader.readline(), TIMEOUT_S)
    while await asyncio.wait_for(reader.read(65536), TIMEOUT_S):
        pass
    writer.close()
    return int(line.split()[1])


async def test_unread_exports_do_not_pile_up_and_are_cleaned_up(tmp_path: Path) -> None:
    settings = settings_for(tmp_path, write_stall_timeout=1.0)
    app = create_app(settings, sources=[DemoSource(speed=1.0)])
    url = f"/api/recordings/{NAME}/export?to=log"
    async with live_server(app, settings) as port:
        slots = routes.export_slots_of(app)
        unread = [await raw_request(port, url)]
        # converted, and its response stuck in a socket nobody reads: the slot stays
        temp = tmp_path / "export-tmp"  # settings.export_temp_dir
        await wait_until(lambda: leftovers(temp) + leftovers(settings.record_dir) != [], 10.0)
        assert leftovers(settings.record_dir) == []  # never on the recordings disk
        for _ in range(2):
            unread.append(await raw_request(port, url))
        assert await status_of(port, url) == 503
        assert slots.busy == 1
        assert len(leftovers(temp)) == 1  # one file, not three
        # the write stall timeout aborts the stuck response: file gone, slot free
        await wait_until(lambda: app.state.connection_guard.stalled >= 1, TIMEOUT_S)
        await wait_until(lambda: slots.busy == 0, TIMEOUT_S)
        assert leftovers(temp) == []
        for sock in unread:
            sock.close()
        assert await status_of(port, url) == 200
        await wait_until(lambda: leftovers(temp) == [], TIMEOUT_S)


async def test_a_client_that_hangs_up_stops_the_conversion(tmp_path: Path, gate: Gate) -> None:
    settings = settings_for(tmp_path)
    app = create_app(settings, sources=[DemoSource(speed=1.0)])
    url = f"/api/recordings/{NAME}/export?to=wpilog"
    async with live_server(app, settings) as port:
        slots = routes.export_slots_of(app)
        sock = await raw_request(port, url)
        await gate.wait_entered()
        sock.close()  # the phone left the pit Wi-Fi
        # the server notices and cancels; the gate lets the thread run into its first
        # batch of frames only then, where it sees the cancel and stops
        await wait_until(lambda: gate.cancel is not None and gate.cancel.is_set(), TIMEOUT_S)
        assert slots.busy == 1  # held until the thread has really stopped
        gate.open.set()
        await wait_until(lambda: gate.outcomes != [], TIMEOUT_S)
        assert gate.outcomes == ["cancelled"], "the conversion ran on for nobody"
        await wait_until(lambda: slots.busy == 0, TIMEOUT_S)
        assert leftovers(settings.export_temp_dir) == []
        assert await status_of(port, url) == 200  # the next export is not refused
