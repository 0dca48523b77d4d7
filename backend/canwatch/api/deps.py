"""Typed FastAPI dependencies: the runtime, the settings, and who may change things.

Safety model (a pit laptop on the robot's or the venue's network):
- Reading (REST GETs, the WebSocket) is open: pit crews watch from their phones.
- Mutating endpoints (start/stop a recording) need ``Authorization: Bearer <token>``
  whenever a token is in force: always when the server binds a non-loopback address
  (``--token`` or one generated and printed at start), or when one was given.
- A browser request from another origin may not mutate even on loopback: a web page
  open on the same laptop could otherwise POST to 127.0.0.1:8080 (CSRF). Requests
  without ``Origin`` (curl, scripts) are not browsers and pass this check.
"""

from __future__ import annotations

import secrets
from typing import Annotated
from urllib.parse import urlsplit

from fastapi import Depends, Header, HTTPException, Request, status

from canwatch.config import Settings
from canwatch.live import LiveRuntime


def get_runtime(request: Request) -> LiveRuntime:
    runtime: LiveRuntime = request.app.state.runtime
    return runtime


def get_settings(request: Request) -> Settings:
    settings: Settings = request.app.state.settings
    return settings


RuntimeDep = Annotated[LiveRuntime, Depends(get_runtime)]
SettingsDep = Annotated[Settings, Depends(get_settings)]


def effective_token(settings: Settings) -> tuple[str | None, bool]:
    """(token in force, generated?) for these settings.

    A non-loopback bind never runs open: without ``--token`` one is generated here and
    the CLI prints it.
    """
    if settings.token:
        return settings.token, False
    if not settings.loopback:
        return secrets.token_urlsafe(18), True
    return None, False


_DEFAULT_PORTS = {"http": 80, "https": 443, "ws": 80, "wss": 443}


def _host_port(netloc: str, scheme: str) -> tuple[str, int | None]:
    parts = urlsplit(f"//{netloc}")
    try:
        port = parts.port
    except ValueError:
        port = None
    return (parts.hostname or "").lower(), port or _DEFAULT_PORTS.get(scheme)


def origin_allowed(origin: str | None, host: str | None, allowed: list[str], scheme: str) -> bool:
    """Browser origin check for the WebSocket and for mutating requests.

    Allowed: no ``Origin`` (not a browser), the page's own host:port, or an origin in
    ``allowed_origins`` (e.g. the Vite dev server).
    """
    if origin is None:
        return True
    origin = origin.strip().rstrip("/").lower()
    if origin in allowed:
        return True
    if origin == "null" or "://" not in origin:
        return False  # sandboxed iframes, file:// pages
    origin_scheme, _, netloc = origin.partition("://")
    if host is None:
        return False
    o_host, o_port = _host_port(netloc, origin_scheme)
    # the Host header carries no scheme: judge its default port by the request's own
    h_host, h_port = _host_port(host, "https" if scheme in ("https", "wss") else "http")
    return bool(o_host) and o_host == h_host and o_port == h_port


def check_bearer(expected: str | None, authorization: str | None) -> str | None:
    """None when authorized, else why not (for the 401 message)."""
    if expected is None:
        return None
    if not authorization:
        return "this server needs a token to change things: send Authorization: Bearer <token>"
    scheme, _, value = authorization.partition(" ")
    if scheme.lower() != "bearer" or not value.strip():
        return "Authorization must be: Bearer <token>"
    if not secrets.compare_digest(value.strip().encode(), expected.encode()):
        return "wrong token"
    return None


def require_control(
    request: Request,
    settings: SettingsDep,
    authorization: Annotated[str | None, Header(include_in_schema=False)] = None,
) -> None:
    """Guard of every mutating endpoint: same-origin browsers only, token when in force."""
    if not origin_allowed(
        request.headers.get("origin"),
        request.headers.get("host"),
        settings.allowed_origins,
        request.url.scheme,
    ):
        raise HTTPException(status.HTTP_403_FORBIDDEN, "cross-origin request not allowed")
    problem = check_bearer(request.app.state.token, authorization)
    if problem is not None:
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED, problem, headers={"WWW-Authenticate": "Bearer"}
        )


ControlDep = Depends(require_control)
