"""The two protocol glitches of issue 14, item 11, on a real server on 127.0.0.1.

- 64 KB of nested ``[`` over the WebSocket closed the connection with 1000 (the JSON
  parser's RecursionError ended the receive task) instead of an error reply.
- A chunked body over 64 KiB sent to ``GET /`` got a 200 with half a body, and the log
  said "ASGI callable returned without completing response": the body limit fired
  inside the file response's disconnect listener, after the response had started.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import AsyncIterator
from pathlib import Path

import pytest
import websockets

from canwatch.api.app import create_app
from canwatch.api.ws import MAX_CLIENT_MESSAGE
from canwatch.config import Settings
from canwatch.sources.demo import DemoSource
from tests.test_ws import live_server, next_of

TIMEOUT_S = 10.0


@contextlib.asynccontextmanager
async def server(tmp_path: Path) -> AsyncIterator[int]:
    dist = tmp_path / "dist"
    dist.mkdir()
    (dist / "index.html").write_text("<!doctype html><title>canwatch</title>" + "x" * 5000)
    settings = Settings(demo=True, record_dir=tmp_path / "rec", frontend_dist=dist)
    app = create_app(settings, sources=[DemoSource(speed=1.0)])
    async with live_server(app, settings) as port:
        yield port


async def test_deeply_nested_json_gets_an_error_reply_not_a_close(tmp_path: Path) -> None:
    async with (
        server(tmp_path) as port,
        websockets.connect(f"ws://127.0.0.1:{port}/ws", max_size=None) as ws,
    ):
        await next_of(ws, "snapshot")
        nested = "[" * (MAX_CLIENT_MESSAGE - 100)
        await ws.send(nested)
        error = await next_of(ws, "error")
        assert "nested too deeply" in error["message"]
        await ws.send('{"type": "ping"}')
        await next_of(ws, "pong")  # the connection is still good


def chunked(body: bytes, piece: int = 8192) -> bytes:
    out = b""
    for i in range(0, len(body), piece):
        part = body[i : i + piece]
        out += b"%x\r\n%s\r\n" % (len(part), part)
    return out + b"0\r\n\r\n"


async def exchange(port: int, request: bytes) -> bytes:
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    writer.write(request)
    await writer.drain()
    out = b""
    with contextlib.suppress(ConnectionError):
        while chunk := await asyncio.wait_for(reader.read(65536), TIMEOUT_S):
            out += chunk
    writer.close()
    return out


@pytest.mark.parametrize("path", ["/", "/api/health"])
async def test_a_chunked_body_over_64_kib_is_413_whatever_the_path(
    tmp_path: Path, path: str, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.ERROR)
    async with server(tmp_path) as port:
        answer = await exchange(
            port,
            b"GET %s HTTP/1.1\r\nHost: 127.0.0.1\r\nTransfer-Encoding: chunked\r\n\r\n"
            % path.encode()
            + chunked(b"a" * (96 * 1024)),
        )
    assert answer.startswith(b"HTTP/1.1 413"), answer[:80]
    assert b"request body too large" in answer
    assert "without completing response" not in caplog.text


async def test_a_small_chunked_body_is_read_and_the_answer_is_whole(tmp_path: Path) -> None:
    async with server(tmp_path) as port:
        answer = await exchange(
            port,
            b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nTransfer-Encoding: chunked\r\n"
            b"Connection: close\r\n\r\n" + chunked(b"a" * 1000),
        )
    head, _, body = answer.partition(b"\r\n\r\n")
    assert head.startswith(b"HTTP/1.1 200")
    length = int(next(h for h in head.split(b"\r\n") if h.lower().startswith(b"content-length"))
                 .split(b":")[1])  # fmt: skip
    assert len(body) == length and body.startswith(b"<!doctype html>")
