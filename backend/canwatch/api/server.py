"""Run the app under uvicorn with canwatch's own signal handling (``canwatch serve``).

uvicorn's ``Server.serve`` re-raises the captured SIGINT/SIGTERM after its graceful
shutdown, so the process would die of the signal (exit -15 or a KeyboardInterrupt
traceback) even though everything was closed properly. Here the first SIGINT/SIGTERM
asks for the graceful shutdown (the lifespan closes sources and flushes the
recording), a second one forces it, and ``run_server`` returns 0.

uvicorn's main loop wakes ten times a second to notice a shutdown request (and
refreshes its ``Date`` header once a second). Beside a robot program every wake-up
costs a cold core (BENCHMARKS.md, footprint), so canwatch's wakes once a second and at
once when ``should_exit`` is set (by a signal, the lifespan or a test).

While it serves, the cyclic GC is tuned for a long-lived process (``serving_gc``): what
start-up built (modules, spec tables, the app) is frozen out of the collector's scans,
and its young generation is collected every YOUNG_GC_THRESHOLD allocations instead of
700, so the live frames (the reader's, the raw ring's: seconds old at most, freed by
reference counting) are no longer scanned a few times a second on their way out.
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import signal
import socket
import sys
import threading
from collections.abc import Generator
from types import FrameType
from typing import Any, TextIO

import uvicorn
from fastapi import FastAPI
from uvicorn.protocols.websockets.websockets_sansio_impl import WebSocketsSansIOProtocol

from canwatch.api.connections import (
    ConnectionGuard,
    ConnectionLimits,
    connection_cap,
    guarded_protocol,
    guarded_ws_protocol,
    open_file_limit,
)
from canwatch.api.ws import uvicorn_aborter
from canwatch.config import Settings

WS_MAX_MESSAGE = 1024 * 1024  # larger client messages close the socket (1009) unread
GRACEFUL_SHUTDOWN_S = 3.0
# uvicorn's WebSocket keepalive: a ping every 20 s, the connection closed when its pong
# has not come 20 s later (a phone that left the Wi-Fi without closing)
WS_PING_INTERVAL_S = 20.0
WS_PING_TIMEOUT_S = 20.0
# Kernel send buffer of each connection (Linux doubles it). Autotuning lets a socket
# to a slow phone hold megabytes of deltas, seconds old by the time they arrive; a
# small buffer makes a slow client's queue overflow early, so it gets a fresh snapshot
# instead (newest wins). 128 KiB still moves a recording download at LAN speed.
SEND_BUFFER_BYTES = 64 * 1024
#: how often the server's main loop wakes (uvicorn's own: 0.1 s); a shutdown request
#: wakes it at once
MAIN_LOOP_S = 1.0
#: uvicorn's on_tick(counter) refreshes the Date header when counter % 10 == 0
_UVICORN_TICKS_PER_S = 10
#: young-generation collections while serving: every 50,000 tracked allocations (about
#: 15 s at the realistic load) instead of CPython's 700 (four a second). Only cyclic
#: garbage waits for a collection; everything else is freed by reference counting.
YOUNG_GC_THRESHOLD = 50_000


@contextlib.contextmanager
def serving_gc() -> Generator[None, None, None]:
    """The GC of a long-lived server (see the module docstring), restored after."""
    thresholds = gc.get_threshold()
    gc.collect()  # start-up's garbage goes now, not into the frozen generation
    gc.freeze()
    gc.set_threshold(max(thresholds[0], YOUNG_GC_THRESHOLD), *thresholds[1:])
    try:
        yield
    finally:
        gc.set_threshold(*thresholds)
        gc.unfreeze()


class CanwatchServer(uvicorn.Server):
    """uvicorn.Server that exits cleanly on SIGTERM and reports where it listens."""

    def __init__(self, config: uvicorn.Config, out: TextIO = sys.stderr) -> None:
        self._should_exit = False
        self._exit_requested: tuple[asyncio.AbstractEventLoop, asyncio.Event] | None = None
        super().__init__(config)
        self.out = out
        self.bound: list[tuple[str, int]] = []

    @property
    def should_exit(self) -> bool:
        return self._should_exit

    @should_exit.setter
    def should_exit(self, value: bool) -> None:
        self._should_exit = value
        requested = self._exit_requested
        if value and requested is not None:
            loop, event = requested
            # from a signal handler, another thread or the loop itself alike
            with contextlib.suppress(RuntimeError):  # the loop is closed: nothing waits
                loop.call_soon_threadsafe(event.set)

    async def main_loop(self) -> None:
        """uvicorn's main loop at MAIN_LOOP_S instead of 0.1 s, woken by should_exit."""
        event = asyncio.Event()
        self._exit_requested = (asyncio.get_running_loop(), event)
        try:
            with serving_gc():
                counter = 0
                should_exit = await self.on_tick(counter)
                while not should_exit:
                    counter = (counter + _UVICORN_TICKS_PER_S) % 864_000  # uvicorn's wrap
                    with contextlib.suppress(TimeoutError):
                        await asyncio.wait_for(event.wait(), MAIN_LOOP_S)
                    should_exit = await self.on_tick(counter)
        finally:
            self._exit_requested = None

    async def serve(self, sockets: list[socket.socket] | None = None) -> None:
        if sockets is None:
            sock = self.config.bind_socket()
            # set on the listener: accepted connections inherit it
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SEND_BUFFER_BYTES)
            sockets = [sock]
        await super().serve(sockets=sockets)

    @contextlib.contextmanager
    def capture_signals(self) -> Generator[None, None, None]:
        if threading.current_thread() is not threading.main_thread():
            yield
            return
        handled = (signal.SIGINT, signal.SIGTERM)
        original = {sig: signal.signal(sig, self._on_signal) for sig in handled}
        try:
            yield
        finally:
            for sig, handler in original.items():
                signal.signal(sig, handler)
        # no re-raise: a requested shutdown that went well is a success (exit 0)

    def _on_signal(self, sig: int, frame: FrameType | None) -> None:
        if self.should_exit:
            self.force_exit = True  # second Ctrl-C: stop waiting for connections
        else:
            self.should_exit = True

    async def startup(self, sockets: Any = None) -> None:
        await super().startup(sockets=sockets)
        for server in getattr(self, "servers", []):
            for sock in server.sockets:
                name = sock.getsockname()
                self.bound.append((str(name[0]), int(name[1])))
        if self.started and self.bound:
            host, port = self.bound[0]
            shown = f"[{host}]" if ":" in host else host
            print(f"canwatch: serving http://{shown}:{port}/", file=self.out, flush=True)


def connection_guard(settings: Settings) -> ConnectionGuard:
    """The connection limits of ``settings``, the cap lowered to the open-file limit."""
    limits = ConnectionLimits(
        max_header_bytes=settings.max_header_bytes,
        request_timeout=settings.request_timeout,
        write_stall_timeout=settings.write_stall_timeout,
        max_connections=settings.max_connections,
        max_connections_per_address=settings.max_connections_per_address,
        loopback_reserved_connections=settings.loopback_reserved_connections,
    )
    return ConnectionGuard(limits, connection_cap(settings.max_connections, open_file_limit()))


def make_server(app: FastAPI, settings: Settings, out: TextIO = sys.stderr) -> CanwatchServer:
    guard = connection_guard(settings)
    config = uvicorn.Config(
        app,
        host=settings.host,
        port=settings.port,
        log_level="warning",
        access_log=False,
        lifespan="on",
        # httptools, with canwatch's header, timeout and connection limits
        http=guarded_protocol(guard),
        ws=guarded_ws_protocol(WebSocketsSansIOProtocol),
        ws_max_size=WS_MAX_MESSAGE,
        ws_ping_interval=WS_PING_INTERVAL_S,
        ws_ping_timeout=WS_PING_TIMEOUT_S,
        timeout_keep_alive=settings.keep_alive_timeout,
        timeout_graceful_shutdown=int(GRACEFUL_SHUTDOWN_S),
        server_header=False,
        # no colour codes: stderr escapes control characters (canwatch.text)
        use_colors=False,
    )
    server = CanwatchServer(config, out)
    app.state.abort_connection = uvicorn_aborter(server)
    app.state.connection_guard = guard
    if guard.cap < settings.max_connections:
        print(
            f"canwatch: the open-file limit ({open_file_limit()}) allows {guard.cap} "
            f"connections, not {settings.max_connections} (raise LimitNOFILE / ulimit -n)",
            file=out,
            flush=True,
        )
    return server


def run_server(app: FastAPI, settings: Settings, out: TextIO = sys.stderr) -> int:
    """Serve until SIGINT/SIGTERM; 0 after a clean shutdown, 1 if it could not start."""
    if app.state.token_generated:
        print(
            f"canwatch: {settings.host} is reachable from the network; to start or stop "
            f"recordings send 'Authorization: Bearer {app.state.token}'",
            file=out,
            flush=True,
        )
    server = make_server(app, settings, out)
    try:
        server.run()
    except SystemExit as exc:  # uvicorn exits 1 when it cannot bind or the lifespan fails
        return int(exc.code) if isinstance(exc.code, int) else 1
    return 0 if server.started else 1
