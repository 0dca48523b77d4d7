"""``create_app(settings)``: the FastAPI application of ``canwatch serve``.

The app owns one :class:`~canwatch.live.LiveRuntime`, started and stopped by the
lifespan (so uvicorn's shutdown closes sources and flushes the recording). Layers,
outermost first: security headers, the Host check (loopback binds), request body
limit, CORS for the allowed origins only; then the routers (one per resource), ``/ws``, ``/docs``, and the dashboard.
"""

from __future__ import annotations

import json
from collections.abc import AsyncIterator, Sequence
from contextlib import asynccontextmanager
from urllib.parse import urlsplit

from fastapi import FastAPI, Request, status
from fastapi.exceptions import RequestValidationError
from fastapi.middleware.cors import CORSMiddleware
from fastapi.responses import JSONResponse
from starlette.routing import Match
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from canwatch import __version__, protocol
from canwatch.api import ws
from canwatch.api.deps import effective_token
from canwatch.api.routes import (
    alarms,
    buses,
    devices,
    docs,
    events,
    frames,
    frontend,
    health,
    match,
    matches,
    recordings,
)
from canwatch.config import Settings, is_loopback_host
from canwatch.live import LiveRuntime
from canwatch.resources import frontend_dist
from canwatch.sources.base import FrameSource
from canwatch.sources.factory import build_sources

SECURITY_HEADERS: list[tuple[bytes, bytes]] = [
    (b"x-frame-options", b"DENY"),
    (b"content-security-policy", b"frame-ancestors 'none'"),
    (b"x-content-type-options", b"nosniff"),
    (b"referrer-policy", b"no-referrer"),
]


class SecurityHeadersMiddleware:
    """No framing of the dashboard (clickjacking the record button) on every response."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                message["headers"] = [*message.get("headers", []), *SECURITY_HEADERS]
            await send(message)

        await self.app(scope, receive, send_with_headers)


class LoopbackHostMiddleware:
    """On a loopback bind, answer only requests addressed to this machine by name.

    DNS rebinding: a page from the event Wi-Fi, open on the pit laptop, makes its own
    name resolve to 127.0.0.1; to the browser the dashboard is then same-origin with
    that page (Origin and Host agree), so the origin check alone would let it read the
    API and start or stop recordings. A Host header that is not a loopback name or
    address (or the host of an allowed origin) is refused, HTTP and WebSocket alike.
    Non-loopback binds are reached under any name; there the token guards changes.
    """

    def __init__(self, app: ASGIApp, extra_hosts: frozenset[str]) -> None:
        self.app = app
        self.extra_hosts = extra_hosts

    def allowed(self, host: str) -> bool:
        try:
            name = urlsplit(f"//{host}").hostname or ""
        except ValueError:  # "[::1", not even a host
            return False
        return name in self.extra_hosts or name.endswith(".localhost") or is_loopback_host(name)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        host = next((v.decode("latin-1") for k, v in scope["headers"] if k == b"host"), None)
        if host is None or self.allowed(host):  # no Host: HTTP/1.0, not a browser
            await self.app(scope, receive, send)
            return
        if scope["type"] == "websocket":
            # before accept: the client gets HTTP 403 and no connection
            await send({"type": "websocket.close", "code": 1008, "reason": "host not allowed"})
            return
        body = json.dumps({"detail": f"host {host!r} is not this server"}).encode()
        await send(
            {
                "type": "http.response.start",
                "status": status.HTTP_403_FORBIDDEN,
                "headers": [(b"content-type", b"application/json")],
            }
        )
        await send({"type": "http.response.body", "body": body})


class _BodyTooLarge(Exception):
    pass


class BodyLimitMiddleware:
    """413 for request bodies over ``max_bytes``, declared or streamed (chunked).

    A declared length is judged from the header. A streamed (chunked) body is read
    here, up to ``max_bytes`` + 1, before the app runs, and handed to it from memory:
    judged mid-response instead (a ``GET /`` that never reads its body, while the
    file response listens for a disconnect), an oversize body could only cut the
    response short, a 200 with half a body and "ASGI callable returned without
    completing response" in the log (issue 14, item 11).
    """

    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        streamed = False
        for name, value in scope.get("headers", []):
            if name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    declared = self.max_bytes + 1
                if declared > self.max_bytes:
                    await self._reject(send)
                    return
            elif name == b"transfer-encoding":
                streamed = True
        if streamed:
            body = await self._read_streamed(receive)
            if body is None:
                await self._reject(send)
                return
            receive = _replay(body, receive)
        received = 0
        started = False

        async def limited_receive() -> Message:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.max_bytes:
                    raise _BodyTooLarge
            return message

        async def tracking_send(message: Message) -> None:
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, limited_receive, tracking_send)
        except _BodyTooLarge:
            if not started:
                await self._reject(send)

    async def _read_streamed(self, receive: Receive) -> bytes | None:
        """The whole streamed body, or None once it passes ``max_bytes`` (or the client
        went away)."""
        parts: list[bytes] = []
        size = 0
        while True:
            message = await receive()
            if message["type"] != "http.request":
                return None
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_bytes:
                return None
            parts.append(chunk)
            if not message.get("more_body", False):
                return b"".join(parts)

    async def _reject(self, send: Send) -> None:
        body = json.dumps({"detail": f"request body too large (max {self.max_bytes} bytes)"})
        await send(
            {
                "type": "http.response.start",
                "status": status.HTTP_413_CONTENT_TOO_LARGE,
                # the rest of the body is never read: this connection cannot go on
                "headers": [(b"content-type", b"application/json"), (b"connection", b"close")],
            }
        )
        await send({"type": "http.response.body", "body": body.encode()})


def _replay(body: bytes, receive: Receive) -> Receive:
    """A receive that gives ``body`` once, then whatever the connection says next."""
    sent = False

    async def replayed() -> Message:
        nonlocal sent
        if not sent:
            sent = True
            return {"type": "http.request", "body": body, "more_body": False}
        return await receive()

    return replayed


def _validation_message(exc: RequestValidationError) -> str:
    """One readable line from FastAPI's list of errors: ``limit: must be <= 10000``."""
    parts = []
    for err in exc.errors():
        loc = [str(p) for p in err.get("loc", ()) if p not in ("query", "path", "body", "header")]
        parts.append(f"{'.'.join(loc) or 'request'}: {err.get('msg', 'invalid')}")
    return "; ".join(parts) or "invalid request"


def create_app(
    settings: Settings,
    runtime: LiveRuntime | None = None,
    sources: Sequence[FrameSource] | None = None,
) -> FastAPI:
    """Build the app. ``sources`` default from the settings (demo when none is given);
    raises :class:`canwatch.config.ConfigError` for a bad bus spec, missing file or bad
    monitor input (roster, frame spec, DBC)."""
    if runtime is None:
        runtime = LiveRuntime(settings, build_sources(settings) if sources is None else sources)

    @asynccontextmanager
    async def lifespan(_app: FastAPI) -> AsyncIterator[None]:
        await runtime.start()
        try:
            yield
        finally:
            await runtime.stop()

    app = FastAPI(
        title="canwatch",
        version=__version__,
        summary="CAN bus monitor of an FRC robot: devices, match, alarms, recordings",
        docs_url=None,  # the CDN-loaded Swagger UI breaks offline; see routes/docs.py
        redoc_url=None,
        lifespan=lifespan,
        # every 422 is {"detail": str} (validation_error below), not FastAPI's list:
        # say so in the schema of every operation
        responses={422: {"model": protocol.ErrorResponse, "description": "bad parameters"}},
    )
    token, generated = effective_token(settings)
    app.state.settings = settings
    app.state.runtime = runtime
    app.state.token = token
    app.state.token_generated = generated
    app.state.abort_connection = None  # set by the server runner (canwatch.cli serve)

    @app.exception_handler(RequestValidationError)
    async def validation_error(_request: Request, exc: RequestValidationError) -> JSONResponse:
        return JSONResponse(
            {"detail": _validation_message(exc)}, status_code=status.HTTP_422_UNPROCESSABLE_CONTENT
        )

    @app.exception_handler(status.HTTP_405_METHOD_NOT_ALLOWED)
    async def method_not_allowed(request: Request, exc: Exception) -> JSONResponse:
        # Starlette's Allow names only the first route on the path; /api/recordings
        # has three (GET, POST, DELETE), and a 405 must list them all (RFC 9110)
        routes = request.app.router.routes
        allowed = [
            method
            for method in ("DELETE", "GET", "HEAD", "PATCH", "POST", "PUT")
            if any(r.matches({**request.scope, "method": method})[0] is Match.FULL for r in routes)
        ]
        return JSONResponse(
            {"detail": "method not allowed"},
            status_code=status.HTTP_405_METHOD_NOT_ALLOWED,
            headers={"Allow": ", ".join(allowed)},
        )

    # Starlette runs the last added middleware first.
    app.add_middleware(
        CORSMiddleware,
        allow_origins=settings.allowed_origins,
        allow_methods=["GET", "POST", "DELETE"],
        allow_headers=["Authorization", "Content-Type"],
    )
    app.add_middleware(BodyLimitMiddleware, max_bytes=settings.max_body_bytes)
    if settings.loopback:
        extra = {urlsplit(o).hostname or "" for o in settings.allowed_origins}
        app.add_middleware(LoopbackHostMiddleware, extra_hosts=frozenset(extra - {""}))
    app.add_middleware(SecurityHeadersMiddleware)

    for module in (
        health, devices, match, matches, alarms, events, buses, frames, recordings, docs,
    ):  # fmt: skip
        app.include_router(module.router)
    app.include_router(ws.router)
    app.include_router(frontend.make_router(frontend_dist(settings.frontend_dist)))
    return app
