"""The dashboard itself: ``frontend/dist`` at ``/``, ``index.html`` for SPA routes.

Registered last (a catch-all). Without a built frontend ``/`` says how to get one.
Paths are resolved and must stay inside ``dist``; ``/api/...`` never falls back to
the SPA, so a wrong API path is a JSON 404 and not an HTML page.
"""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter, HTTPException, status
from fastapi.responses import FileResponse, HTMLResponse, Response

NO_FRONTEND_HTML = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>canwatch</title></head>
<body style="font:16px system-ui,sans-serif;max-width:40rem;margin:3rem auto">
<h1>canwatch is running</h1>
<p>The dashboard is not built. In a canwatch checkout run <code>make setup</code>
(or <code>bash scripts/setup-frontend.sh</code>), then reload this page. An installed
canwatch wheel carries the dashboard: reinstall it, or point
<code>CANWATCH_FRONTEND_DIST</code> at a built <code>frontend/dist</code>.</p>
<p>The server works without it: <a href="/api/health">/api/health</a>,
<a href="/api/devices">/api/devices</a>, <a href="/docs">/docs</a>.</p>
</body></html>
"""


def make_router(dist: Path) -> APIRouter:
    router = APIRouter(include_in_schema=False)
    root = dist.resolve()

    @router.get("/{path:path}")
    def frontend(path: str) -> Response:
        if path == "api" or path.startswith(("api/", "ws")):
            raise HTTPException(status.HTTP_404_NOT_FOUND, f"no such endpoint: /{path}")
        index = root / "index.html"
        if not index.is_file():
            return HTMLResponse(NO_FRONTEND_HTML)
        if path:
            try:
                candidate = (root / path).resolve()
                found = candidate.is_relative_to(root) and candidate.is_file()
            except (OSError, ValueError):  # a NUL byte, a name too long: no such file
                found = False
            if found:
                return FileResponse(candidate)
            if "." in path.rsplit("/", 1)[-1]:
                # a missing asset (old hashed bundle name): a real 404, not the SPA
                raise HTTPException(status.HTTP_404_NOT_FOUND, f"no such file: /{path}")
        # index.html must not be cached: it names the current hashed bundles
        return FileResponse(index, headers={"Cache-Control": "no-cache"})

    return router
