"""What the live-server benchmarks share (``soak.py``, ``live_bench.py``).

- :class:`InjectingSource`: a real :class:`~canwatch.sources.base.FrameSource` that
  makes a robot's worth of FRC frames at a fixed rate, stamped on log time and paced
  on the wall clock, and counts every frame it hands over.
- :class:`LogClock`: the one monotonic instant at which log time ``T0`` was due, shared
  by every injecting source of a run, so a frame's timestamp maps to the wall clock
  through one known offset (``mono_at``) in any process of this machine
  (CLOCK_MONOTONIC is system-wide on Linux).
- :func:`start_server`: the real app + uvicorn on 127.0.0.1, a free port.
- process figures from ``/proc`` and ``resource`` (no psutil): RSS, CPU seconds.
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import io
import os
import re
import resource
import socket
import time
from collections.abc import AsyncIterator, Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from canwatch.api.app import create_app
from canwatch.api.server import CanwatchServer, make_server
from canwatch.config import Settings
from canwatch.frame import Frame
from canwatch.live import LiveRuntime
from canwatch.sources.base import FrameSource

HEARTBEAT_ID = 0x01011840
HEARTBEAT_PERIOD = 0.020
TICK_S = 0.010  # a source wakes this often (wall time) and delivers what is due
MAX_BATCH = 5000  # frames per delivery at most
T0 = 1_773_502_200.0  # log time of the first frame (2026-03-14 15:30 UTC)
#: type and seq lead every server message (the server splices seq in)
HEAD = re.compile(r'\{"type":"(\w+)"(?:,"seq":(\d+))?')

#: (device type, manufacturer, api) of each device kind on a bench bus: a REV motor
#: controller (two status apis), a CTRE motor controller, a REV power distribution
#: hub, a CTRE pneumatics module; FRC-shaped 29-bit ids
DEVICE_KINDS = ((2, 5, 0x2E0), (2, 5, 0x2E1), (2, 4, 0x010), (8, 5, 0x064), (9, 4, 0x060))


def frc_ids(numbers: int) -> list[int]:
    """Arbitration ids of ``numbers`` device numbers x DEVICE_KINDS (4 devices and 5
    ids per number: the two REV kinds are two apis of one motor controller)."""
    return [
        (dtype << 24) | (mfr << 16) | (api << 6) | number
        for number in range(1, numbers + 1)
        for dtype, mfr, api in DEVICE_KINDS
    ]


def heartbeat(n: int) -> bytes:
    """An enabled teleop heartbeat in Q42 whose match time counts down (big-endian)."""
    match_time = max(0, 135 - int(n * HEARTBEAT_PERIOD))
    d4 = 1 | 1 << 1 | 1 << 4 | 2 << 5  # red, enabled, watchdog, qualification
    return bytes([0x7A, 0xC0, 0x38, 0xBE, d4, 0x04, 42, match_time])


# ---------------------------------------------------------------- the injecting source
class LogClock:
    """Where log time is on the wall clock: ``T0`` is due at ``origin`` (monotonic).

    The first source to start sets the origin; every other source of the run paces
    against the same one, so one offset maps every bus's timestamps to wall time.
    """

    def __init__(self, speed: float = 1.0) -> None:
        self.speed = speed
        self.origin: float | None = None

    def start(self) -> float:
        if self.origin is None:
            self.origin = time.monotonic()
        return self.origin

    def mono_at(self, t: float) -> float:
        """The monotonic instant at which log time ``t`` was due."""
        return self.start() + (t - T0) / self.speed


class InjectingSource(FrameSource):
    """A busy robot bus: ``numbers`` x 4 devices (5 ids per number) round robin at
    ``rate`` frames/s of log time, plus the heartbeat on the first bus, delivered every
    TICK_S of wall time."""

    kind = "soak"  # not replay/demo: the runtime treats it as a live bus

    def __init__(
        self,
        bus: str,
        rate: float,
        duration: float,
        speed: float,
        heartbeat: bool,
        clock: LogClock | None = None,
        numbers: int = 16,
        gate: asyncio.Event | None = None,
    ) -> None:
        super().__init__(f"soak:{bus}")
        self.bus = bus
        self.rate = rate
        self.duration = duration
        self.speed = speed
        self.heartbeat = heartbeat
        self.clock = clock if clock is not None else LogClock(speed)
        self.gate = gate  # set: the first frame waits for it (clients connect first)
        self.made = 0  # frames handed to the runtime
        self.cpu_s = 0.0  # this source's own CPU (making frames), to tell it from the server's
        self.max_lag_s = 0.0  # longest delay from a frame's due time to its delivery
        # 16 numbers: 64 devices, 80 ids; period = 80 / rate (10 ms at 8,000/s)
        self.ids = frc_ids(numbers)
        self.payloads = [bytes([i, i ^ 0x5A, 0, 0, i, 0, 0x10, i]) for i in range(256)]

    async def _stream(self) -> AsyncIterator[Sequence[Frame]]:
        yield []  # active before the first frame, like an opened adapter
        if self.gate is not None:
            await self.gate.wait()
        started = self.clock.start()
        n = 0  # frames of the device round robin
        hb = 0
        ids, payloads, bus = self.ids, self.payloads, self.bus
        count = len(ids)
        step = 1.0 / self.rate
        end = T0 + self.duration
        speed = self.speed
        monotonic, thread_time = time.monotonic, time.thread_time
        while True:
            cpu0 = thread_time()
            now = monotonic()
            due = min(T0 + (now - started) * speed, end)
            batch: list[Frame] = []
            # at most MAX_BATCH per wake-up, as a replay does: a consumer that falls
            # behind shows up as a source behind the clock, not as a giant batch
            while T0 + n * step < due and len(batch) < MAX_BATCH:
                t = T0 + n * step
                if self.heartbeat and T0 + hb * HEARTBEAT_PERIOD <= t:
                    batch.append(
                        Frame(T0 + hb * HEARTBEAT_PERIOD, bus, HEARTBEAT_ID, heartbeat(hb))
                    )
                    hb += 1
                batch.append(Frame(t, bus, ids[n % count], payloads[(n // count) & 0xFF]))
                n += 1
            if batch:
                self.made += len(batch)
                lag = now - (started + (batch[0].timestamp - T0) / speed)
                self.max_lag_s = max(self.max_lag_s, lag)
            self.cpu_s += thread_time() - cpu0
            if batch:
                yield batch
            if due >= end and T0 + n * step >= end:
                return
            await asyncio.sleep(0 if len(batch) >= MAX_BATCH else TICK_S)


# ---------------------------------------------------------------- the server
@dataclass
class RunningServer:
    server: CanwatchServer
    serving: asyncio.Task[None]
    runtime: LiveRuntime
    port: int

    async def stop(self) -> None:
        self.server.should_exit = True
        await asyncio.wait_for(self.serving, 30.0)  # lifespan: sources closed, flushed


async def start_server(settings: Settings, sources: Sequence[FrameSource]) -> RunningServer:
    """The real app and uvicorn in this process; returns once it listens."""
    app = create_app(settings, sources=sources)
    runtime: LiveRuntime = app.state.runtime
    server = make_server(app, settings, out=io.StringIO())
    serving = asyncio.create_task(server.serve())
    while not server.started:
        if serving.done():
            raise RuntimeError("the server did not start")
        await asyncio.sleep(0.02)
    return RunningServer(server, serving, runtime, server.bound[0][1])


def bench_settings(workdir: Path, **overrides: Any) -> Settings:
    """Server settings for a bench: 127.0.0.1, a free port, no frontend build."""
    values: dict[str, Any] = {
        # every bench client comes from 127.0.0.1: the per-address limits (8 dashboards,
        # 32 connections) would take them all for one phone
        "max_clients_per_address": 4096,
        "max_connections_per_address": 65536,
        **overrides,
    }
    return Settings(
        host="127.0.0.1",
        port=0,
        record_dir=workdir / "recordings",
        frontend_dist=workdir / "no-frontend",
        **values,
    )


# ---------------------------------------------------------------- a client that never reads
def stalled_client(
    port: int, stop_at: float | Callable[[], float], path: str, first_message: bytes | None
) -> tuple[bool, str | None]:
    """Handshake, send ``first_message`` (a subscription), then never read a byte until
    ``stop_at`` (monotonic; or a function giving it, read as it goes, for a stop time
    set after the connection; a phone in a pocket). Blocking: run it in a thread.

    Returns (closed by the server meanwhile, error). The receive buffer is made small
    so the server's sends back up within seconds, as they do to a phone off Wi-Fi.
    """
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 2048)
    sock.settimeout(20)
    closed = False
    error: str | None = None
    try:
        sock.connect(("127.0.0.1", port))
        key = base64.b64encode(os.urandom(16)).decode()
        sock.sendall(
            (
                f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
                f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                "Sec-WebSocket-Version: 13\r\n\r\n"
            ).encode()
        )
        head = b""
        while b"\r\n\r\n" not in head:
            chunk = sock.recv(1)
            if not chunk:
                raise ConnectionError("closed during the handshake")
            head += chunk
        if first_message is not None:
            mask = os.urandom(4)
            sock.sendall(
                bytes([0x81, 0x80 | len(first_message)])
                + mask
                + bytes(b ^ mask[i % 4] for i, b in enumerate(first_message))
            )
        until = stop_at if callable(stop_at) else lambda: stop_at
        while (left := until() - time.monotonic()) > 0:
            time.sleep(min(left, 0.1))
        # was it disconnected meanwhile? (reading now drains what the kernel kept)
        sock.settimeout(0.5)
        with contextlib.suppress(TimeoutError):
            while True:
                if not sock.recv(65536):
                    closed = True
                    break
    except (ConnectionResetError, BrokenPipeError):
        closed = True
    except OSError as exc:
        error = f"{type(exc).__name__}: {exc}"
    finally:
        sock.close()
    return closed, error


# ---------------------------------------------------------------- process figures
def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return 0.0


def cpu_s() -> float:
    """CPU seconds (user + system) of this process, all its threads."""
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


def slope_per_minute(samples: list[tuple[float, float]]) -> float:
    """Least-squares slope of (seconds, MB) in MB per minute."""
    if len(samples) < 3:
        return 0.0
    n = len(samples)
    mean_t = sum(t for t, _ in samples) / n
    mean_v = sum(v for _, v in samples) / n
    var = sum((t - mean_t) ** 2 for t, _ in samples)
    if var == 0:
        return 0.0
    cov = sum((t - mean_t) * (v - mean_v) for t, v in samples)
    return cov / var * 60.0


def percentile(values: Sequence[float], q: float) -> float | None:
    """Nearest-rank percentile (q in 0..100); None for no values."""
    if not values:
        return None
    ordered = sorted(values)
    rank = max(0, min(len(ordered) - 1, round(q / 100.0 * len(ordered) + 0.5) - 1))
    return ordered[rank]


def load_average() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "unknown"
