"""Who may do what, checked: the threat model of docs/security.md, as tests.

- The server binds 127.0.0.1 unless told otherwise; on any other address every
  mutating endpoint needs the bearer token (tested on the settings and dependency
  logic and in-process through ASGI, never by binding another address).
- Browsers: CORS only for allowed origins, no cross-origin POST/DELETE, WebSocket
  Origin checked, and on a loopback bind a Host that is not this machine refused
  (DNS rebinding).
- No client-supplied path is ever joined to a file path: traversal, encoded, absolute
  and NUL-byte names on the recordings download route and the dashboard's files.
- Request bodies and WebSocket messages are bounded; every response forbids framing.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import socket
from collections.abc import AsyncIterator
from pathlib import Path

import httpx
import pytest
import websockets
from starlette.types import Receive, Scope, Send

from canwatch.api.app import BodyLimitMiddleware, create_app
from canwatch.api.deps import check_bearer, effective_token, origin_allowed
from canwatch.api.server import WS_MAX_MESSAGE
from canwatch.api.ws import MAX_CLIENT_MESSAGE
from canwatch.candump import format_line
from canwatch.cli import build_parser
from canwatch.config import Settings
from canwatch.live import LiveRuntime
from tests.test_api import replay_settings, robot_frames, serving, wait_until, write_robot_log
from tests.test_ws import live_server

SECRET = "TOP-SECRET-TEAM-CODE"
FRAMING = {"x-frame-options": "DENY", "content-security-policy": "frame-ancestors 'none'"}


def assert_no_framing(response: httpx.Response) -> None:
    for name, value in FRAMING.items():
        assert response.headers.get(name) == value, (response.request.url, name)
    assert response.headers.get("x-content-type-options") == "nosniff"


# ---------------------------------------------------------------- who can reach it
def test_binds_loopback_unless_told_otherwise() -> None:
    args = build_parser().parse_args(["serve"])
    assert args.host is None  # no flag: the Settings default applies
    settings = Settings()
    assert settings.host == "127.0.0.1" and settings.loopback
    assert effective_token(settings) == (None, False)


@pytest.mark.parametrize("host", ["0.0.0.0", "::", "10.0.100.5", "192.168.1.20", "robot.local"])
def test_a_network_bind_never_runs_without_a_token(host: str) -> None:
    settings = Settings(host=host)
    assert not settings.loopback
    first, generated = effective_token(settings)
    second, _ = effective_token(settings)
    assert generated and first and second
    assert len(first) >= 20 and first != second  # made up per start, unguessable
    assert effective_token(Settings(host=host, token="s3cret")) == ("s3cret", False)


@pytest.mark.parametrize("host", ["127.0.0.1", "127.8.9.10", "localhost", "::1", "[::1]"])
def test_loopback_names(host: str) -> None:
    assert Settings(host=host).loopback


def test_bearer_check() -> None:
    assert check_bearer(None, None) is None  # no token in force: open
    assert check_bearer("tok", "Bearer tok") is None
    assert check_bearer("tok", "bearer  tok ") is None
    for bad in (None, "", "tok", "Basic tok", "Bearer", "Bearer tok2", "Bearer to"):
        assert check_bearer("tok", bad) is not None, bad


@contextlib.asynccontextmanager
async def network_app(tmp_path: Path) -> AsyncIterator[tuple[httpx.AsyncClient, str]]:
    """The app as `serve --host 0.0.0.0` builds it, driven in-process (no socket), and
    the token it made up (what the CLI prints at start)."""
    tmp_path.mkdir(exist_ok=True)
    log = tmp_path / "robot.log"
    write_robot_log(log)
    app = create_app(replay_settings(tmp_path, log, host="0.0.0.0"))
    # a made-up name: ASGITransport never resolves or contacts it
    async with serving(app, base_url="http://pit-laptop.local:8080") as client:
        yield client, app.state.token


async def test_on_a_network_bind_changes_need_the_token(tmp_path: Path) -> None:
    async with network_app(tmp_path) as (client, token):
        for method in ("POST", "DELETE"):
            for auth in (None, "Bearer wrong", f"Basic {token}", "Bearer"):
                headers = {"Authorization": auth} if auth else {}
                r = await client.request(method, "/api/recordings", headers=headers)
                assert r.status_code == 401, (method, auth)
                assert r.headers["www-authenticate"] == "Bearer"
                assert token not in r.text
                assert_no_framing(r)
        good = {"Authorization": f"Bearer {token}"}
        assert (await client.post("/api/recordings", headers=good)).status_code == 201
        assert (await client.delete("/api/recordings", headers=good)).status_code == 200
        # reading stays open to every phone in the pit
        for path in ("/api/health", "/api/devices", "/api/alarms", "/api/recordings"):
            assert (await client.get(path)).status_code == 200, path


async def test_given_token_is_required_on_loopback_too(tmp_path: Path) -> None:
    log = tmp_path / "robot.log"
    write_robot_log(log)
    app = create_app(replay_settings(tmp_path, log, token="pit-crew-only"))
    async with serving(app) as client:
        assert (await client.post("/api/recordings")).status_code == 401
        ok = await client.post("/api/recordings", headers={"Authorization": "Bearer pit-crew-only"})
        assert ok.status_code == 201


# ---------------------------------------------------------------- browsers
async def test_cross_origin_browsers_cannot_change_or_read(tmp_path: Path) -> None:
    log = tmp_path / "robot.log"
    write_robot_log(log)
    dev = "http://localhost:5173"
    app = create_app(replay_settings(tmp_path, log, allowed_origins=[dev]))
    async with serving(app) as client:
        # a page from elsewhere, open on the pit laptop (CSRF): refused
        for origin in ("http://evil.example", "null", "http://127.0.0.1:9999", "file://"):
            r = await client.post("/api/recordings", headers={"Origin": origin})
            assert r.status_code == 403, origin
            assert_no_framing(r)
        # CORS: no grant for other origins, so their scripts cannot read the answers
        r = await client.get("/api/health", headers={"Origin": "http://evil.example"})
        assert "access-control-allow-origin" not in r.headers
        pre = await client.options(
            "/api/recordings",
            headers={"Origin": "http://evil.example", "Access-Control-Request-Method": "POST"},
        )
        assert pre.headers.get("access-control-allow-origin") is None
        pre = await client.options(
            "/api/recordings", headers={"Origin": dev, "Access-Control-Request-Method": "POST"}
        )
        assert pre.headers.get("access-control-allow-origin") == dev
        # the page's own origin, an allowed origin and non-browsers may
        assert (
            await client.post("/api/recordings", headers={"Origin": "http://127.0.0.1:8080"})
        ).status_code == 201
        assert (await client.delete("/api/recordings", headers={"Origin": dev})).status_code == 200
        assert (await client.post("/api/recordings")).status_code == 201


@pytest.mark.parametrize(
    ("origin", "host", "allowed"),
    [
        (None, "127.0.0.1:8080", True),  # curl, scripts: not a browser
        ("http://127.0.0.1:8080", "127.0.0.1:8080", True),
        ("http://127.0.0.1:8080/", "127.0.0.1:8080", True),
        ("http://localhost", "localhost:80", True),
        ("http://127.0.0.1:8081", "127.0.0.1:8080", False),  # another port, another origin
        ("http://127.0.0.1.evil.example:8080", "127.0.0.1:8080", False),
        ("http://evil.example", "127.0.0.1:8080", False),
        ("null", "127.0.0.1:8080", False),
        ("file://", "127.0.0.1:8080", False),
        ("http://localhost:5173", "127.0.0.1:8080", True),  # --allow-origin
        ("http://evil.example", None, False),
    ],
)
def test_origin_rules(origin: str | None, host: str | None, allowed: bool) -> None:
    assert origin_allowed(origin, host, ["http://localhost:5173"], "http") is allowed


async def test_dns_rebinding_is_refused_on_loopback(tmp_path: Path) -> None:
    """evil.example resolving to 127.0.0.1: Origin and Host agree, the Host is wrong."""
    log = tmp_path / "robot.log"
    write_robot_log(log)
    app = create_app(replay_settings(tmp_path, log))
    async with serving(app, base_url="http://evil.example:8080") as client:
        same_origin = {"Origin": "http://evil.example:8080"}
        for method, path in (("GET", "/api/health"), ("GET", "/"), ("POST", "/api/recordings")):
            r = await client.request(method, path, headers=same_origin)
            assert r.status_code == 403, (method, path)
            assert "not this server" in r.json()["detail"]
            assert_no_framing(r)
    for host in ("localhost:8080", "127.0.0.1", "[::1]:8080", "127.0.0.5:1", "app.localhost"):
        async with serving(app, base_url=f"http://{host}") as client:
            assert (await client.get("/api/health")).status_code == 200, host
    async with network_app(tmp_path / "net") as (client, _):  # a network bind: any name
        assert (await client.get("/api/health")).status_code == 200


async def test_websocket_origin_and_host_are_checked(tmp_path: Path) -> None:
    log = tmp_path / "robot.log"
    write_robot_log(log)
    settings = replay_settings(tmp_path, log)
    app = create_app(settings)
    async with live_server(app, settings) as port:
        url = f"ws://127.0.0.1:{port}/ws"
        for origin in ("http://evil.example", "null", f"http://127.0.0.1:{port + 1}"):
            with pytest.raises(websockets.InvalidStatus) as rejected:
                async with websockets.connect(url, origin=origin):  # type: ignore[arg-type]
                    pass
            assert rejected.value.response.status_code == 403, origin
        # rebinding: the browser sends its own name as Host and Origin
        with pytest.raises(websockets.InvalidStatus) as rejected:
            async with websockets.connect(
                url,
                origin=f"http://evil.example:{port}",  # type: ignore[arg-type]
                additional_headers={"Host": f"evil.example:{port}"},
            ):
                pass
        assert rejected.value.response.status_code == 403
        async with websockets.connect(url, origin=f"http://127.0.0.1:{port}") as ws:  # type: ignore[arg-type]
            assert '"hello"' in str(await asyncio.wait_for(ws.recv(), 5.0))


# ---------------------------------------------------------------- paths
def raw_get(port: int, target: str, method: str = "GET", extra: str = "") -> tuple[int, bytes]:
    """One request with the target exactly as given: no client-side normalisation."""
    with socket.create_connection(("127.0.0.1", port), timeout=5.0) as sock:
        head = f"{method} {target} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n"
        sock.sendall(f"{head}{extra}\r\n".encode("latin-1"))
        data = b""
        while chunk := sock.recv(65536):
            data += chunk
    status = int(data.split(b" ", 2)[1]) if data.startswith(b"HTTP/1.1 ") else 0
    return status, data


TRAVERSALS = [
    "../secret.txt",
    "..%2fsecret.txt",
    "..%2F..%2Fsecret.txt",
    "%2e%2e%2fsecret.txt",
    "%2E%2E/%2E%2E/secret.txt",
    "%252e%252e%252fsecret.txt",  # double-encoded
    "..%5csecret.txt",  # backslash
    "....//secret.txt",
    "%2fetc%2fpasswd",
    "/etc/passwd",
    "%00",
    "match.log%00.txt",
    "match.log%00",
    "%00../secret.txt",
    "link.log",  # a symlink in the folder, pointing outside it
    "x" * 300,
    "a/" * 3000,  # a path far longer than the OS allows
]


async def test_no_client_path_reaches_the_file_system(tmp_path: Path) -> None:
    (tmp_path / "secret.txt").write_text(SECRET)
    record = tmp_path / "recordings"
    record.mkdir()
    (record / "match.log").write_text("".join(format_line(f) for f in robot_frames()[:5]))
    os.symlink(tmp_path / "secret.txt", record / "link.log")
    dist = tmp_path / "dist"
    (dist / "assets").mkdir(parents=True)
    (dist / "index.html").write_text("<!doctype html><title>canwatch</title>")
    (dist / "assets" / "app.js").write_text("console.log(1)")
    os.symlink(tmp_path / "secret.txt", dist / "assets" / "leak.js")
    log = tmp_path / "robot.log"
    write_robot_log(log)
    settings = replay_settings(tmp_path, log, record_dir=record, frontend_dist=dist)
    app = create_app(settings)
    async with live_server(app, settings) as port:
        results = {}
        for name in TRAVERSALS:
            for target in (f"/api/recordings/{name}", f"/{name}", f"/assets/{name}"):
                results[target] = await asyncio.to_thread(raw_get, port, target)
        results["/assets/leak.js"] = await asyncio.to_thread(raw_get, port, "/assets/leak.js")
        good = await asyncio.to_thread(raw_get, port, "/api/recordings/match.log")
        asset = await asyncio.to_thread(raw_get, port, "/assets/app.js")
    for target, (status, body) in results.items():
        assert SECRET.encode() not in body, target
        assert b"root:" not in body, target  # /etc/passwd
        # refused as not found or bad request; served only as the SPA's index page
        assert status in (200, 400, 404, 422), (target, status)
        if status == 200:
            assert b"<title>canwatch</title>" in body, target
    assert good[0] == 200 and b"can_s0" in good[1]
    assert asset[0] == 200 and b"console.log(1)" in asset[1]


# ---------------------------------------------------------------- sizes
async def test_request_bodies_are_bounded(tmp_path: Path) -> None:
    log = tmp_path / "robot.log"
    write_robot_log(log)
    settings = replay_settings(tmp_path, log)
    app = create_app(settings)
    runtime: LiveRuntime = app.state.runtime
    async with (
        live_server(app, settings) as port,
        httpx.AsyncClient(base_url=f"http://127.0.0.1:{port}") as client,
    ):
        big = await client.post("/api/recordings", content=b"x" * (settings.max_body_bytes + 1))
        assert big.status_code == 413 and "too large" in big.json()["detail"]
        assert_no_framing(big)
        assert not runtime.recordings.recording  # refused before the endpoint ran
        for length in ("abc", "-1", "9" * 30):  # httpx will not send these: a raw socket
            status, _ = await asyncio.to_thread(
                raw_get, port, "/api/recordings", "POST", f"Content-Length: {length}\r\n"
            )
            assert status in (400, 413), length  # uvicorn or the limit: never read
            assert not runtime.recordings.recording
        assert (await client.get("/api/health")).status_code == 200
    # the WebSocket side: protocol messages are tiny, the transport refuses > 1 MiB
    # (tests/test_ws_abuse.py sends both)
    assert MAX_CLIENT_MESSAGE == 64 * 1024 and WS_MAX_MESSAGE == 1024 * 1024


async def _read_body_app(scope: Scope, receive: Receive, send: Send) -> None:
    """A minimal ASGI endpoint that reads its whole body (none of ours takes one)."""
    body = b""
    while True:
        message = await receive()
        body += message.get("body", b"")
        if not message.get("more_body"):
            break
    await send({"type": "http.response.start", "status": 200, "headers": []})
    await send({"type": "http.response.body", "body": str(len(body)).encode()})


async def test_a_streamed_body_is_cut_off_at_the_limit() -> None:
    """No Content-Length (chunked): the limit holds while the body is read."""
    limited = BodyLimitMiddleware(_read_body_app, max_bytes=64 * 1024)
    transport = httpx.ASGITransport(app=limited)
    async with httpx.AsyncClient(transport=transport, base_url="http://127.0.0.1") as client:

        async def stream(chunks: int) -> AsyncIterator[bytes]:
            for _ in range(chunks):
                yield b"y" * 4096

        assert (await client.post("/", content=stream(8))).text == str(8 * 4096)
        over = await client.post("/", content=stream(1000))
        assert over.status_code == 413 and "too large" in over.json()["detail"]


# ---------------------------------------------------------------- framing
async def test_every_response_forbids_framing(tmp_path: Path) -> None:
    dist = tmp_path / "dist"
    (dist / "assets").mkdir(parents=True)
    (dist / "index.html").write_text("<!doctype html><title>canwatch</title>")
    (dist / "assets" / "app.js").write_text("console.log(1)")
    log = tmp_path / "robot.log"
    write_robot_log(log)
    app = create_app(replay_settings(tmp_path, log, frontend_dist=dist))
    async with serving(app) as client:
        await wait_until(lambda: app.state.runtime.sources_done, 10.0)
        requests = [
            ("GET", "/"),
            ("GET", "/devices"),  # an SPA route: index.html
            ("GET", "/assets/app.js"),
            ("GET", "/docs"),
            ("GET", "/openapi.json"),
            ("GET", "/api/health"),
            ("GET", "/api/nope"),  # 404
            ("GET", "/api/events?limit=0"),  # 422
            ("DELETE", "/api/health"),  # 405
            ("DELETE", "/api/recordings"),  # 409
        ]
        for method, path in requests:
            r = await client.request(method, path)
            assert_no_framing(r)
        # a 405 names every method of the path (not just the first route's)
        assert (await client.request("DELETE", "/api/health")).headers["allow"] == "GET"
        allow = (await client.request("PUT", "/api/recordings")).headers["allow"]
        assert allow == "DELETE, GET, POST"
        r = await client.post("/api/recordings", headers={"Origin": "http://evil.example"})
        assert r.status_code == 403
        assert_no_framing(r)
