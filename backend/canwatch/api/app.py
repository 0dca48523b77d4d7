"""``create_app(settings)``: the FastAPI application of ``canwatch serve``.

The app owns one :class:`~canwatch.live.LiveRuntime`, started and stopped by the
lifespan (so uvicorn's shutdown closes sources and flushes the recording). Layers,
outermost first: security headers, request body limit, CORS for the allowed origins
only; then the routers (one per resource), ``/ws``, ``/docs``, and the dashboard.
"""

from __future__ import annotations

import json
from collections.abc import AsyncIterator, Sequence
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import FastAPI, Request, status
from fastapi.exceptions import RequestValidationError
from fastapi.middleware.cors import CORSMiddleware
from fastapi.responses import JSONResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from canwatch import __version__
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
    recordings,
)
from canwatch.config import Settings
from canwatch.live import LiveRuntime, build_sources
from canwatch.sources.base import FrameSource

SECURITY_HEADERS: list[tuple[bytes, bytes]] = [
    (b"x-frame-options", b"DENY"),
    (b"content-security-policy", b"frame-ancestors 'none'"),
    (b"x-content-type-options", b"nosniff"),
    (b"referrer-policy", b"no-referrer"),
]


def default_frontend_dist() -> Path:
    return Path(__file__).resolve().parents[3] / "frontend" / "dist"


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


class _BodyTooLarge(Exception):
    pass


class BodyLimitMiddleware:
    """413 for request bodies over ``max_bytes``, declared or streamed (chunked)."""

    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        for name, value in scope.get("headers", []):
            if name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    declared = self.max_bytes + 1
                if declared > self.max_bytes:
                    await self._reject(send)
                    return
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

    async def _reject(self, send: Send) -> None:
        body = json.dumps({"detail": f"request body too large (max {self.max_bytes} bytes)"})
        await send(
            {
                "type": "http.response.start",
                "status": status.HTTP_413_CONTENT_TOO_LARGE,
                "headers": [(b"content-type", b"application/json")],
            }
        )
        await send({"type": "http.response.body", "body": body.encode()})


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
    raises :class:`canwatch.live.SourceConfigError` for a bad bus spec or missing file."""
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

    # Starlette runs the last added middleware first.
    app.add_middleware(
        CORSMiddleware,
        allow_origins=settings.allowed_origins,
        allow_methods=["GET", "POST", "DELETE"],
        allow_headers=["Authorization", "Content-Type"],
    )
    app.add_middleware(BodyLimitMiddleware, max_bytes=settings.max_body_bytes)
    app.add_middleware(SecurityHeadersMiddleware)

    for module in (health, devices, match, alarms, events, buses, frames, recordings, docs):
        app.include_router(module.router)
    app.include_router(ws.router)
    dist = settings.frontend_dist or default_frontend_dist()
    app.include_router(frontend.make_router(dist))
    return app
