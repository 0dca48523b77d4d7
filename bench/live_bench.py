"""Live server: five saturated buses through the real server, 20 dashboards; and CANviz.

Part 1, canwatch (issue 7, item 3). In this process: one :class:`InjectingSource` per
bus (a real FrameSource making FRC frames at a fixed rate, stamped on log time and
paced on the wall clock, see ``live_common``), the real ``LiveRuntime`` and uvicorn on
127.0.0.1 (a free port). In a second process: the WebSocket clients (16 dashboards
that never subscribe to frames, 4 on the Frames tab subscribed to one bus; all offer
permessage-deflate, as browsers do). Two loads, each for ``--duration`` s:

- stress: 5 buses x 8,000 frames/s (40,000 frames/s, 320 devices + the heartbeat);
- realistic robot: 2 buses x 1,500 frames/s (3,000 frames/s, 40 devices + heartbeat).

Figures, over the steady window (after ``warm-up`` s until the sources end):

- frames lost: frames the sources made minus frames the monitor processed (after the
  sources end and a last tick); must be 0.
- server CPU: this process's user + system CPU (``getrusage``, every thread) over the
  window, in % of one core; the injecting sources' own share (their frame making,
  timed with ``thread_time``) is shown too, and the target is judged on the total.
- per-client bytes/s and messages/s: message payload bytes (as the server wrote them,
  before compression; the conservative figure, judged against the target) and wire
  bytes (what arrived on the socket, deflate included), counted in the window.
- latency, frame timestamp to client receipt: every source of a run paces against
  one :class:`~live_common.LogClock`, so log time ``t`` was due on the wall clock at
  ``origin + (t - T0)`` (CLOCK_MONOTONIC, which another process on this machine reads
  alike). A frame is "on the bus" at its due time; the source hands it over at most
  ``TICK_S`` later (or later still when it falls behind, which then counts as latency,
  as it should). For each delta a client receives, the newest frame it tells about is
  its largest ``last_seen``; latency = receipt time - due time of that ``last_seen``.
  A delta that carries no device (counters of a device go out at most once a second)
  gives no sample. p50 / p99 over every sample of every client. This is the server's
  push delay (build, serialize, fan out, send, on a busy event loop); by design a
  frame that arrives just after a tick waits up to one more tick (100 ms at 10 Hz),
  and a counters-only change up to a second (a status change goes out next tick).
  Also printed: each tick's own time and how late the event loop wakes a 10 ms sleep
  (a stalled loop delays every source), to tell where the latency comes from.
- RSS: sampled every second; at the window's start and end and the least-squares
  growth over the window.

Part 2, the comparison with CANviz 0.3.1 (PyPI ``canviz``, the nearest python-can +
FastAPI + WebSocket peer). It has one bus per server, its live path reads python-can
buses only (no injecting source), so the overlap is one python-can ``virtual`` bus:
``vbus_server.py`` runs either server in its own process with an injector thread
sending stamped FRC frames onto the virtual bus (the same code, the same process
arrangement for both). CANviz is installed by this script into its own venv under
``bench/.cache/`` (never the project's). Stepped rates 1,000 / 2,000 / 4,000 / 8,000
frames/s, 10 s each, one reading client, each step a fresh server; then one reader
plus one client that stops reading, at 2,000 frames/s for 20 s. CANviz sends one JSON message per frame, so its
client gets exact per-frame latency from the send time stamped in the data bytes and
counts what it lost ("undelivered": not at the client 15 s after the step, dropped by
its queue or still queued); canwatch's client reads ``last_seen`` (the virtual bus
stamps ``time.time()`` at send). A step "kept up" with 0 undelivered and p99 <= 1 s.
Then what CANviz cannot do, each claim tried on a fresh CANviz: candump ``.log``
replay, python-can ASC with 29-bit ids (and 11-bit ones, the control), a second bus.
If CANviz cannot be installed, this part says so and the rest still runs.

    .venv/bin/python bench/live_bench.py              # 60 s per load + CANviz (~6 min)
    .venv/bin/python bench/live_bench.py --quick      # CI: seconds, canwatch only
    .venv/bin/python bench/live_bench.py --no-canviz  # canwatch only

Exit code 0 when it ran (targets missed are reported, not failed: a shared machine);
``--strict`` makes a missed target exit 1. ``--json FILE`` writes every figure.

Why one long module (~1,100 lines): both parts drive the same client process, latency
clock and result shapes, and print one comparison; it is one command of ``make bench``.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import math
import multiprocessing
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from live_common import (
    T0,
    InjectingSource,
    LogClock,
    bench_settings,
    cpu_s,
    load_average,
    percentile,
    rss_mb,
    slope_per_minute,
    stalled_client,
    start_server,
)

BENCH = Path(__file__).resolve().parent
CACHE = Path(os.environ.get("CANWATCH_BENCH_CACHE", BENCH / ".cache"))
CANVIZ_VERSION = "0.3.1"

# targets (issue 7)
TARGET_CPU_PCT = 60.0  # server, % of one core, at 40,000 frames/s
TARGET_P99_MS = 150.0  # at a 10 Hz push
TARGET_STRESS_KBS = 256.0  # kB/s per client at 40,000 frames/s
TARGET_REALISTIC_KBS = 64.0  # kB/s per client, ~40 devices at 3,000 frames/s
TARGET_RSS_MB = 5.0  # flat within, over the run
KB = 1000.0  # kB = 1,000 bytes

LAST_SEEN = re.compile(rb'"last_seen":([0-9.eE+-]+)')
HEAD = re.compile(rb'\{"type":"(\w+)"(?:,"seq":(\d+))?')


# ---------------------------------------------------------------- clients (other process)
@dataclass
class ClientSpec:
    kind: str  # "dashboard" | "frames" (canwatch /ws) | "canviz" (/ws/frames) | "stalled"
    port: int
    stop_at: float  # monotonic
    window: tuple[float, float]  # monotonic: count bytes/messages in here
    # latency: a timestamp t was due at origin + (t - t0) on `clock` ("monotonic"/"time")
    clock: str = "monotonic"
    origin: float = 0.0
    t0: float = 0.0
    step: int = 0  # canviz: the step number stamped in the frames
    server: str = "canwatch"  # for a stalled client: whose endpoint
    idle_stop_s: float | None = None  # canviz: stop when no frame came for this long


@dataclass
class ClientResult:
    kind: str
    messages: int = 0  # in the window
    payload_bytes: int = 0  # in the window, as the server wrote them
    wire_bytes: int = 0  # in the window, as they arrived (deflate included)
    window_s: float = 0.0
    latencies: list[float] = field(default_factory=list)  # seconds
    latency_at: list[float] = field(default_factory=list)  # receipt, s after window start
    deltas: int = 0
    snapshots: int = 0
    seq_gaps: int = 0
    frames: int = 0  # canviz: frames of the step received
    first_frame_at: float | None = None
    last_frame_at: float | None = None
    closed_by_server: bool = False
    errors: list[str] = field(default_factory=list)
    process_cpu_pct: float = 0.0  # the whole client process, % of one core


async def _reader(spec: ClientSpec, connected: asyncio.Event, go: asyncio.Event) -> ClientResult:
    import websockets
    from websockets.asyncio.client import ClientConnection

    result = ClientResult(spec.kind)
    wire = [0]

    class CountingConnection(ClientConnection):
        """Counts the bytes as they come off the socket (before inflate)."""

        def data_received(self, data: bytes) -> None:
            now = time.monotonic()
            if window[0] <= now <= window[1]:
                wire[0] += len(data)
            super().data_received(data)

    path = "/ws/frames" if spec.kind == "canviz" else "/ws"
    now_fn = time.monotonic if spec.clock == "monotonic" else time.time
    window = [math.inf, -math.inf]  # set at go: the run's window (monotonic)
    try:
        async with websockets.connect(
            f"ws://127.0.0.1:{spec.port}{path}",
            max_size=None,
            open_timeout=20,
            create_connection=CountingConnection,
        ) as ws:
            if spec.kind == "frames":
                await ws.send(json.dumps({"type": "subscribe", "bus": "can_s0"}))
            connected.set()
            # hello and snapshot wait in the socket; the run starts when all are here
            await go.wait()
            w0, w1 = window[0], window[1] = spec.window
            seq: int | None = None
            while True:
                left = spec.stop_at - time.monotonic()
                if spec.idle_stop_s is not None and result.last_frame_at is not None:
                    left = min(left, result.last_frame_at + spec.idle_stop_s - time.monotonic())
                if left <= 0:
                    break
                try:
                    raw = await asyncio.wait_for(ws.recv(decode=False), left)
                except TimeoutError:
                    break
                received = time.monotonic()
                data = raw if isinstance(raw, bytes) else raw.encode()
                in_window = w0 <= received <= w1
                if in_window:
                    result.messages += 1
                    result.payload_bytes += len(data)
                if spec.kind == "canviz":
                    _canviz_message(spec, result, data, received)
                    continue
                # canwatch: type and seq lead every message; parse only what is needed
                head = HEAD.match(data)
                if head is None:
                    result.errors.append(f"unexpected message {data[:60]!r}")
                    continue
                kind = head.group(1)
                msg_seq = int(head.group(2)) if head.group(2) else None
                if kind == b"snapshot":
                    result.snapshots += 1
                    seq = msg_seq
                elif kind == b"delta":
                    if seq is not None and msg_seq != seq + 1:
                        result.seq_gaps += 1
                    seq = msg_seq
                    result.deltas += 1
                    seen = LAST_SEEN.findall(data)
                    if seen and in_window:
                        newest = max(float(s) for s in seen)
                        due = spec.origin + (newest - spec.t0)
                        result.latencies.append(now_fn() - due)
                        result.latency_at.append(received - w0)
                elif kind == b"error":
                    result.errors.append(json.loads(data)["message"])
    except Exception as exc:  # a client that fails is a finding, not a crash of the bench
        result.errors.append(f"{type(exc).__name__}: {exc}")
    finally:
        connected.set()
    result.wire_bytes = wire[0]
    result.window_s = max(0.0, spec.window[1] - spec.window[0])
    result.snapshots = max(0, result.snapshots - 1)  # the first one is the normal start
    return result


def _canviz_message(spec: ClientSpec, result: ClientResult, data: bytes, received: float) -> None:
    from vbus_server import unstamp

    msg = json.loads(data)
    if msg.get("type") != "frame":
        return  # its once-a-second stats message
    step, _, latency = unstamp(bytes(msg["data"]))
    if step != spec.step:
        return
    result.frames += 1
    if result.first_frame_at is None:
        result.first_frame_at = received
    result.last_frame_at = received
    result.latencies.append(latency)
    result.latency_at.append(received - spec.window[0])


def _stalled(spec: ClientSpec, path: str, first: bytes | None) -> ClientResult:
    result = ClientResult("stalled")
    # spec.stop_at is set at go, after it connected: read it late
    result.closed_by_server, error = stalled_client(spec.port, lambda: spec.stop_at, path, first)
    if error is not None:
        result.errors.append(error)
    return result


async def _all_clients(specs: list[ClientSpec], conn: Any) -> list[ClientResult]:
    events = [asyncio.Event() for _ in specs]
    go = asyncio.Event()
    tasks: list[Any] = []
    for spec, event in zip(specs, events, strict=True):
        if spec.kind == "stalled":
            path = "/ws/frames" if spec.server == "canviz" else "/ws"
            first = None if spec.server == "canviz" else b'{"type":"subscribe","bus":"can_s0"}'
            tasks.append(asyncio.to_thread(_stalled, spec, path, first))
            event.set()
        else:
            tasks.append(asyncio.create_task(_reader(spec, event, go)))
    gathered = asyncio.gather(*tasks)
    await asyncio.gather(*(e.wait() for e in events))
    conn.send("connected")
    # the parent starts the run now and says when it is (origin, window, stop time)
    updates: dict[str, Any] = await asyncio.to_thread(conn.recv)
    for spec in specs:
        for key, value in updates.items():
            if key != "origin" or spec.clock == "monotonic":
                setattr(spec, key, value)
    go.set()
    wall0, cpu0 = time.monotonic(), cpu_s()
    results = list(await gathered)
    # this process's own load: a client process near 100 % would bound what it measures
    cpu_pct = (cpu_s() - cpu0) / max(time.monotonic() - wall0, 1e-9) * 100.0
    for r in results:
        r.process_cpu_pct = round(cpu_pct, 1)
    return results


def clients_process(specs: list[ClientSpec], conn: Any) -> None:
    results = asyncio.run(_all_clients(specs, conn))
    conn.send([asdict(r) for r in results])
    conn.close()


class Clients:
    """The client process: started, connected, told when the run is, then its results.

    The stalled clients start their wait at once (their stop time is set up front).
    """

    def __init__(self, specs: list[ClientSpec]) -> None:
        ctx = multiprocessing.get_context("spawn")
        self.parent, child = ctx.Pipe(duplex=True)
        self.proc = ctx.Process(target=clients_process, args=(specs, child), daemon=True)
        self.proc.start()
        child.close()

    def wait_connected(self, timeout: float = 60.0) -> None:
        if not self.parent.poll(timeout) or self.parent.recv() != "connected":
            self.proc.kill()
            raise RuntimeError("the clients did not connect")

    def go(self, **updates: Any) -> None:
        """The run's times: window=(start, end), stop_at, origin (monotonic)."""
        self.parent.send(updates)

    def results(self, timeout: float) -> list[ClientResult]:
        if not self.parent.poll(timeout):
            self.proc.kill()
            raise RuntimeError("the client process did not report")
        raw: Any = self.parent.recv()
        self.proc.join(10.0)
        return [ClientResult(**r) for r in raw]


async def async_results(clients: Clients, timeout: float) -> list[ClientResult]:
    return await asyncio.to_thread(clients.results, timeout)


# ---------------------------------------------------------------- part 1: canwatch loads
@dataclass
class Load:
    name: str
    buses: int
    rate: float  # frames/s per bus (device frames; the heartbeat adds 50/s on bus 0)
    numbers: int  # device numbers per bus: x4 devices, x5 ids
    duration: float
    warmup: float
    dashboards: int
    frame_viewers: int
    target_kbs: float


def client_summary(results: list[ClientResult]) -> dict[str, Any]:
    def per_kind(kind: str) -> dict[str, Any] | None:
        rs = [r for r in results if r.kind == kind and r.window_s > 0]
        if not rs:
            return None
        bps = [r.payload_bytes / r.window_s for r in rs if r.window_s > 0]
        wire = [r.wire_bytes / r.window_s for r in rs if r.window_s > 0]
        mps = [r.messages / r.window_s for r in rs if r.window_s > 0]
        return {
            "clients": len(rs),
            "payload_bytes_per_s": {
                "min": min(bps),
                "median": statistics.median(bps),
                "max": max(bps),
            },
            "wire_bytes_per_s": {
                "min": min(wire),
                "median": statistics.median(wire),
                "max": max(wire),
            },
            "messages_per_s": {"min": min(mps), "median": statistics.median(mps), "max": max(mps)},
        }

    lat = [x for r in results for x in r.latencies]
    return {
        "dashboard": per_kind("dashboard"),
        "frames": per_kind("frames"),
        "latency_samples": len(lat),
        "latency_p50_ms": _ms(percentile(lat, 50)),
        "latency_p99_ms": _ms(percentile(lat, 99)),
        "latency_max_ms": _ms(max(lat) if lat else None),
        "deltas_min": min((r.deltas for r in results), default=0),
        "seq_gaps": sum(r.seq_gaps for r in results),
        "resyncs": sum(r.snapshots for r in results),
        "errors": [e for r in results for e in r.errors][:5],
        "client_process_cpu_pct": max((r.process_cpu_pct for r in results), default=0.0),
    }


def _ms(seconds: float | None) -> float | None:
    return None if seconds is None else round(seconds * 1000.0, 1)


async def run_load(load: Load, workdir: Path) -> dict[str, Any]:
    clock = LogClock()
    gate = asyncio.Event()
    sources = [
        InjectingSource(
            f"can_s{i}",
            load.rate,
            load.duration,
            1.0,
            i == 0,
            clock=clock,
            numbers=load.numbers,
            gate=gate,
        )
        for i in range(load.buses)
    ]
    clients_n = load.dashboards + load.frame_viewers
    settings = bench_settings(workdir, delta_hz=10.0, max_clients=max(64, clients_n + 8))
    running = await start_server(settings, sources)
    runtime = running.runtime
    # the clients connect first (their process takes a while to start on a busy
    # machine); the sources' first frame waits for them
    specs = [
        ClientSpec(kind, running.port, math.inf, (0.0, 0.0), t0=T0)
        for kind in ["dashboard"] * load.dashboards + ["frames"] * load.frame_viewers
    ]
    clients = Clients(specs)
    await asyncio.to_thread(clients.wait_connected)
    origin = clock.start()
    gate.set()
    w0, w1 = origin + load.warmup, origin + load.duration
    clients.go(origin=origin, window=(w0, w1), stop_at=w1 + 1.0)

    # where the time goes: each tick (delta built once, offered to every client) and
    # how late the event loop wakes a 10 ms sleep (a stalled loop delays every source)
    tick_s: list[float] = []
    loop_lag_s: list[float] = []
    untimed_tick = runtime.tick

    def timed_tick() -> Any:
        t = time.perf_counter()
        try:
            return untimed_tick()
        finally:
            if w0 <= time.monotonic() <= w1:
                tick_s.append(time.perf_counter() - t)

    runtime.tick = timed_tick  # type: ignore[method-assign]

    async def watch_loop() -> None:
        while True:
            t = time.monotonic()
            await asyncio.sleep(0.010)
            if w0 <= t <= w1:
                loop_lag_s.append(time.monotonic() - t - 0.010)

    watcher = asyncio.create_task(watch_loop())
    rss: list[tuple[float, float]] = []
    marks: dict[str, tuple[float, float, float]] = {}  # name -> (mono, cpu, sources' cpu)

    def mark(name: str) -> None:
        marks[name] = (time.monotonic(), cpu_s(), sum(s.cpu_s for s in sources))

    while time.monotonic() < w0:
        await asyncio.sleep(min(1.0, max(0.0, w0 - time.monotonic())))
        rss.append((time.monotonic() - origin, rss_mb()))
    mark("start")
    rss_start = rss_mb()
    rss.append((time.monotonic() - origin, rss_start))
    while not all(s.status.value == "stopped" for s in sources):
        await asyncio.sleep(0.5 if time.monotonic() < w1 - 0.5 else 0.05)
        if len(rss) == 0 or time.monotonic() - origin - rss[-1][0] >= 1.0:
            rss.append((time.monotonic() - origin, rss_mb()))
        if time.monotonic() > w1 + load.duration + 30:
            break  # the sources could not keep up with the clock: shows as lag below
    mark("end")
    rss_end = rss_mb()
    watcher.cancel()
    await asyncio.sleep(0.3)  # the last batch's tick
    results = await async_results(clients, load.duration + 60.0)
    made = sum(s.made for s in sources)
    processed = runtime.monitor.frames
    await running.stop()

    (m0, c0, s0), (m1, c1, s1) = marks["start"], marks["end"]
    wall = m1 - m0
    window_rss = [(t, v) for t, v in rss if t >= load.warmup]
    growth = slope_per_minute(window_rss) * wall / 60.0
    clients_out = client_summary(results)
    worst_bps = max(
        (
            k["payload_bytes_per_s"]["max"]
            for k in (clients_out["dashboard"], clients_out["frames"])
            if k is not None
        ),
        default=0.0,
    )
    out: dict[str, Any] = {
        "load": asdict(load),
        "frames_per_s_total": round(made / load.duration, 1),
        "frames_made": made,
        "frames_processed": processed,
        "lost": made - processed,
        "window_s": round(wall, 2),
        "server_cpu_pct": round((c1 - c0) / wall * 100.0, 1),
        "sources_cpu_pct": round((s1 - s0) / wall * 100.0, 1),
        "source_max_lag_ms": round(max(s.max_lag_s for s in sources) * 1000.0, 1),
        "tick_ms": {
            "p50": _ms(percentile(tick_s, 50)),
            "p99": _ms(percentile(tick_s, 99)),
            "max": _ms(max(tick_s, default=0.0)),
        },
        "loop_lag_ms": {
            "p50": _ms(percentile(loop_lag_s, 50)),
            "p99": _ms(percentile(loop_lag_s, 99)),
            "max": _ms(max(loop_lag_s, default=0.0)),
        },
        "rss_mb_start": round(rss_start, 1),
        "rss_mb_end": round(rss_end, 1),
        "rss_growth_mb": round(growth, 2),
        "rss_growth_mb_per_min": round(slope_per_minute(window_rss), 2),
        "clients": clients_out,
        "worst_client_bytes_per_s": round(worst_bps, 1),
        "load_average": load_average(),
    }
    p99 = clients_out["latency_p99_ms"]
    out["targets"] = {
        "frames lost": ("0", out["lost"] == 0),
        "server CPU": (
            f"< {TARGET_CPU_PCT:.0f} % of one core",
            out["server_cpu_pct"] < TARGET_CPU_PCT,
        ),
        "latency p99": (f"<= {TARGET_P99_MS:.0f} ms", p99 is not None and p99 <= TARGET_P99_MS),
        "bytes/s per client": (
            f"<= {load.target_kbs:.0f} kB/s",
            0 < worst_bps <= load.target_kbs * KB,
        ),
        "RSS flat": (
            f"within {TARGET_RSS_MB:.0f} MB",
            abs(rss_end - rss_start) <= TARGET_RSS_MB and abs(growth) <= TARGET_RSS_MB,
        ),
    }
    return out


def print_load(r: dict[str, Any]) -> None:
    load, c = r["load"], r["clients"]
    print(
        f"{load['name']}: {load['buses']} buses x {load['rate']:,.0f} frames/s "
        f"({r['frames_per_s_total']:,.0f} frames/s with the heartbeat), "
        f"{load['buses'] * load['numbers'] * 4} devices, {load['duration']:.0f} s; "
        f"{load['dashboards']} dashboards + {load['frame_viewers']} on the Frames tab; "
        f"window {r['window_s']} s after {load['warmup']:.0f} s warm-up; "
        f"load average {r['load_average']}"
    )
    t = r["targets"]

    def row(name: str, value: str) -> None:
        target, ok = t[name]
        print(f"  {name:<20} {value:<62} target {target:<24} {'met' if ok else 'MISSED'}")

    row(
        "frames lost",
        f"{r['lost']:,} (made {r['frames_made']:,}, processed {r['frames_processed']:,})",
    )
    row(
        "server CPU",
        f"{r['server_cpu_pct']} % of one core (injecting sources {r['sources_cpu_pct']} %)",
    )
    row(
        "latency p99",
        f"p50 {c['latency_p50_ms']} ms, p99 {c['latency_p99_ms']} ms, max {c['latency_max_ms']}"
        f" ms ({c['latency_samples']} samples)",
    )
    parts = []
    for kind, label in (("dashboard", "dashboards"), ("frames", "Frames tab")):
        k = c[kind]
        if k is not None:
            parts.append(
                f"{label} {k['payload_bytes_per_s']['max'] / KB:.1f} kB/s"
                f" (wire {k['wire_bytes_per_s']['max'] / KB:.1f}),"
                f" {k['messages_per_s']['median']:.1f} msg/s"
            )
    row("bytes/s per client", "; ".join(parts) + " (worst client)")
    row(
        "RSS flat",
        f"{r['rss_mb_start']} MB at start, {r['rss_mb_end']} MB at end, fitted "
        f"{r['rss_growth_mb']:+.2f} MB over the window",
    )
    print(
        f"  clients: seq gaps {c['seq_gaps']}, resyncs {c['resyncs']}, min deltas "
        f"{c['deltas_min']}, errors {c['errors'] or 'none'}; source max lag "
        f"{r['source_max_lag_ms']} ms; client process CPU {c['client_process_cpu_pct']} %"
    )
    tk, lag = r["tick_ms"], r["loop_lag_ms"]
    print(
        f"  server: tick (build + offer one delta) p50 {tk['p50']} / p99 {tk['p99']} / max "
        f"{tk['max']} ms; event loop late by p50 {lag['p50']} / p99 {lag['p99']} / max "
        f"{lag['max']} ms"
    )


# ---------------------------------------------------------------- part 2: CANviz
def canviz_python(install: bool) -> tuple[Path | None, str]:
    """CANviz's own venv under the cache dir, made on first use; (python, how)."""
    venv = CACHE / f"canviz-{CANVIZ_VERSION}"
    python = venv / "bin" / "python"
    marker = venv / ".installed"
    if marker.exists() and python.exists():
        return python, f"reused {venv}"
    if not install:
        return None, "not installed (--no-install)"
    try:
        CACHE.mkdir(parents=True, exist_ok=True)
        if not python.exists():
            subprocess.run(
                [sys.executable, "-m", "venv", "--clear", str(venv)],
                check=True,
                capture_output=True,
                timeout=300,
            )
        proc = subprocess.run(
            [
                str(python),
                "-m",
                "pip",
                "install",
                "-q",
                "--disable-pip-version-check",
                f"canviz=={CANVIZ_VERSION}",
            ],
            capture_output=True,
            text=True,
            timeout=900,
        )
        if proc.returncode != 0:
            return (
                None,
                f"pip install canviz=={CANVIZ_VERSION} failed: {proc.stderr.strip()[-400:]}",
            )
        marker.write_text(f"canviz=={CANVIZ_VERSION}\n")
    except (OSError, subprocess.SubprocessError) as exc:
        return None, f"could not make CANviz's venv: {type(exc).__name__}: {exc}"
    return python, f"installed into {venv}"


class VbusServer:
    """``vbus_server.py`` in a child process, with the Python of the server under test."""

    def __init__(self, python: str, which: str) -> None:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        # to a file, not a pipe: CANviz logs a warning per dropped frame, and a full
        # pipe nobody reads would block the server under test
        self.stderr = tempfile.TemporaryFile("w+")  # noqa: SIM115 - closed in close()
        self.proc = subprocess.Popen(
            [python, str(BENCH / "vbus_server.py"), which],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self.stderr,
            text=True,
            env=env,
            cwd=tempfile.gettempdir(),  # CANviz writes ./logs when recording
        )
        ready = self._line(60.0)
        self.port = int(ready["port"])

    def _line(self, timeout: float) -> dict[str, Any]:
        assert self.proc.stdout is not None
        import selectors

        sel = selectors.DefaultSelector()
        sel.register(self.proc.stdout, selectors.EVENT_READ)
        if not sel.select(timeout):
            raise RuntimeError(f"vbus_server did not answer: {self._stderr()}")
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"vbus_server ended: {self._stderr()}")
        data: dict[str, Any] = json.loads(line)
        return data

    def _stderr(self) -> str:
        self.stderr.seek(0)
        return self.stderr.read()[-1500:]

    def stderr_lines(self, needle: str) -> int:
        """Lines of its stderr containing ``needle`` (e.g. CANviz's dropped-frame warning)."""
        self.stderr.seek(0)
        return sum(needle in line for line in self.stderr)

    def command(self, text: str, timeout: float) -> dict[str, Any]:
        assert self.proc.stdin is not None
        self.proc.stdin.write(text + "\n")
        self.proc.stdin.flush()
        return self._line(timeout)

    def close(self) -> None:
        with contextlib.suppress(Exception):
            assert self.proc.stdin is not None
            self.proc.stdin.write("quit\n")
            self.proc.stdin.flush()
        try:
            self.proc.wait(15.0)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5.0)

    def dispose(self) -> None:
        self.stderr.close()


def vbus_step(
    python: str, which: str, step: int, rate: float, seconds: float, stalled: bool
) -> dict[str, Any]:
    """One rate on a fresh server: inject, let it drain, count, time, measure."""
    server = VbusServer(python, which)
    try:
        drain = 15.0
        # times are set at go, once connected
        if which == "canviz":
            reader = ClientSpec("canviz", server.port, math.inf, (0, 0), step=step, idle_stop_s=3.0)
        else:
            reader = ClientSpec("dashboard", server.port, math.inf, (0, 0), clock="time")
        specs = [reader]
        if stalled:
            specs.append(ClientSpec("stalled", server.port, math.inf, (0, 0), server=which))
        clients = Clients(specs)
        clients.wait_connected()
        start = time.monotonic() + 0.2
        w0, w1 = start + min(1.0, seconds / 4), start + seconds
        stop_at = w1 + drain if which == "canviz" else w1 + 2.0
        window = (start, w1) if which == "canviz" else (w0, w1)
        clients.go(window=window, stop_at=stop_at)
        time.sleep(max(0.0, start - time.monotonic()))
        injected = server.command(f"step {step} {rate} {seconds}", seconds + 60.0)
        results = clients.results(seconds + drain + 60.0)
        status = server.command("status", 10.0)
    finally:
        server.close()
    queue_drops = server.stderr_lines("WS queue full")
    server.dispose()
    r = results[0]
    sent = int(injected["sent"])
    wall = float(injected["wall_s"])
    out: dict[str, Any] = {
        "server": which,
        "rate": rate,
        "seconds": seconds,
        "stalled_client": stalled,
        "sent": sent,
        "processed": int(status["processed"]),
        "server_lost": sent - int(status["processed"]),
        "server_cpu_pct": round(
            (injected["process_cpu_s"] - injected["inject_cpu_s"]) / wall * 100.0, 1
        ),
        "injector_cpu_pct": round(injected["inject_cpu_s"] / wall * 100.0, 1),
        "rss_mb_start": round(injected["rss_mb_start"], 1),
        "rss_mb_end": round(injected["rss_mb_end"], 1),
        "latency_p50_ms": _ms(percentile(r.latencies, 50)),
        "latency_p99_ms": _ms(percentile(r.latencies, 99)),
        "latency_max_ms": _ms(max(r.latencies) if r.latencies else None),
        "latency_growth_ms_per_s": _growth(r),
        "bytes_per_s": round(r.payload_bytes / r.window_s, 1) if r.window_s else 0.0,
        "wire_bytes_per_s": round(r.wire_bytes / r.window_s, 1) if r.window_s else 0.0,
        "messages_per_s": round(r.messages / r.window_s, 1) if r.window_s else 0.0,
        "client_errors": r.errors[:3],
        "client_process_cpu_pct": r.process_cpu_pct,
        "stalled_closed_by_server": results[1].closed_by_server if stalled else None,
        "load_average": load_average(),
    }
    out["numpy_loaded"] = status.get("numpy_loaded")
    if which == "canviz":
        out["client_received"] = r.frames
        out["client_lost"] = sent - r.frames
        out["broadcast_queue_drops"] = queue_drops  # its "WS queue full - frame dropped"
        out["drained_after_s"] = (
            round(r.last_frame_at - (start + wall), 2) if r.last_frame_at is not None else None
        )
    else:
        out["deltas"] = r.deltas
        out["resyncs"] = r.snapshots
    lost = out["client_lost"] if which == "canviz" else out["server_lost"]
    p99 = out["latency_p99_ms"]
    out["kept_up"] = lost == 0 and p99 is not None and p99 <= 1000.0
    return out


def _growth(r: ClientResult) -> float | None:
    """Latency slope over the step (ms per s): ~0 keeps up, > 0 a queue that grows."""
    pts = list(zip(r.latency_at, r.latencies, strict=True))
    if len(pts) < 3:
        return None
    return round(slope_per_minute([(t, v * 1000.0) for t, v in pts]) / 60.0, 1)


async def _replay_trial(port: int, path: Path, seconds: float) -> dict[str, Any]:
    """Upload a log to CANviz's replay, start it at 10x, count what a client receives."""
    import httpx
    import websockets

    received = 0
    async with (
        websockets.connect(f"ws://127.0.0.1:{port}/ws/frames", open_timeout=20) as ws,
        httpx.AsyncClient(base_url=f"http://127.0.0.1:{port}", timeout=20) as http,
    ):
        up = await http.post(
            "/replay/upload", files={"file": (path.name, path.read_bytes(), "text/plain")}
        )
        out: dict[str, Any] = {"upload_status": up.status_code, "upload": up.text[:200]}
        if up.status_code != 200:
            return out | {"frames_received": 0}
        start = await http.post("/replay/start", json={"filename": path.name, "speed": 10})
        out |= {"start_status": start.status_code}
        stop_at = time.monotonic() + seconds
        while (left := stop_at - time.monotonic()) > 0:
            try:
                msg = json.loads(await asyncio.wait_for(ws.recv(), left))
            except TimeoutError:
                break
            if "id" in msg and msg.get("type") != "stats":
                received += 1
        # can the next replay start? (the status of the session after this one)
        status = (await http.get("/replay/status")).json()
        again = await http.post("/replay/start", json={"filename": path.name, "speed": 10})
        out |= {"active_after": status.get("active"), "restart_status": again.status_code}
    return out | {"frames_received": received}


def make_trial_logs(workdir: Path, count: int) -> dict[str, Path]:
    """The same FRC frames as python-can ASC (29-bit ids), as ASC with 11-bit ids (the
    control: what its reader does take), and as candump .log (canwatch's writer)."""
    import can

    from canwatch.candump import format_line
    from canwatch.frame import Frame
    from live_common import frc_ids

    ids = frc_ids(4)
    frames = [
        Frame(T0 + i * 0.001, "can0", ids[i % len(ids)], bytes([i & 0xFF] * 8))
        for i in range(count)
    ]
    paths = {
        "asc_29bit": workdir / "frc_29bit.asc",
        "asc_11bit": workdir / "frc_11bit.asc",
        "candump": workdir / "frc.log",
    }
    for key, extended in (("asc_29bit", True), ("asc_11bit", False)):
        writer = can.ASCWriter(str(paths[key]))
        for f in frames:
            writer.on_message_received(
                can.Message(
                    timestamp=f.timestamp,
                    arbitration_id=f.arbitration_id if extended else f.arbitration_id & 0x7FF,
                    is_extended_id=extended,
                    data=f.data,
                    channel=0,
                )
            )
        writer.stop()
    with paths["candump"].open("w", encoding="ascii", newline="\n") as fh:
        fh.writelines(format_line(f) for f in frames)
    return paths


def canviz_cannot(python: str, workdir: Path) -> dict[str, Any]:
    """Try what the issue says CANviz cannot do, each on a fresh CANviz (a replay of a
    log it parsed nothing from leaves its replay session stuck "active": 409 after)."""
    count = 200
    logs = make_trial_logs(workdir, count)
    out: dict[str, Any] = {"frames_in_each_log": count}
    for key in ("asc_11bit", "asc_29bit", "candump"):
        server = VbusServer(python, "canviz")
        try:
            out[key] = asyncio.run(_replay_trial(server.port, logs[key], 4.0))
        finally:
            server.close()
    server = VbusServer(python, "canviz")
    try:  # more than one bus: a second /connect (any interface) replaces the first
        out["second_bus"] = asyncio.run(_second_bus_trial(server.port))
    finally:
        server.close()
    return out


async def _second_bus_trial(port: int) -> dict[str, Any]:
    import httpx

    async with httpx.AsyncClient(base_url=f"http://127.0.0.1:{port}", timeout=20) as http:
        before = (await http.get("/status")).json()
        second = await http.post("/connect", json={"interface": "socketcan", "channel": "can_s1"})
        after = (await http.get("/status")).json()
    return {
        "status_before": before,
        "second_connect_status": second.status_code,
        "second_connect": second.text[:200],
        "status_after": after,
    }


def run_comparison(
    python: Path, rates: Sequence[float], seconds: float, stall_rate: float, workdir: Path
) -> dict[str, Any]:
    own = sys.executable
    steps: list[dict[str, Any]] = []
    for i, rate in enumerate(rates, start=1):
        for which, py in (("canwatch", own), ("canviz", str(python))):
            r = vbus_step(py, which, i, rate, seconds, stalled=False)
            steps.append(r)
            print_step(r)
    stall = []
    for which, py in (("canwatch", own), ("canviz", str(python))):
        r = vbus_step(py, which, 99, stall_rate, seconds * 2, stalled=True)
        stall.append(r)
        print_step(r)
    return {
        "steps": steps,
        "stalled": stall,
        "cannot": canviz_cannot(str(python), workdir),
    }


def print_step(r: dict[str, Any]) -> None:
    if r["server"] == "canviz":
        # undelivered: not at the client 15 s after the step (dropped by its queue, or
        # still waiting in the bus queue behind its one-frame-at-a-time reader)
        lost = r["client_lost"]
        drained = r["drained_after_s"]
        when = (
            "no frame"
            if drained is None
            else f"last frame {drained} s after the step"
            if drained >= -0.5
            else f"last frame {-drained} s BEFORE the step ended"
        )
        extra = (
            f" received {r['client_received']:,}/{r['sent']:,}, {when}, its queue dropped "
            f"{r['broadcast_queue_drops']:,}"
        )
    else:
        lost = r["server_lost"]
        extra = f" deltas {r['deltas']}, resyncs {r['resyncs']}"
    if r["stalled_client"]:
        extra += f"; stalled client disconnected by the server: {r['stalled_closed_by_server']}"
    if r["server"] == "canwatch" and r.get("numpy_loaded"):
        extra += "; numpy loaded (the bus-load bulk path, first batch >= 48 frames)"
    print(
        f"  {r['rate']:>7,.0f}/s {'+stalled' if r['stalled_client'] else '':8} {r['server']:<8} "
        f"undelivered {lost:>7,}  CPU {r['server_cpu_pct']:>5} %  p50 {r['latency_p50_ms']} ms  p99 "
        f"{r['latency_p99_ms']} ms  growth {r['latency_growth_ms_per_s']} ms/s  "
        f"{r['bytes_per_s'] / KB:,.1f} kB/s (wire {r['wire_bytes_per_s'] / KB:,.1f})  "
        f"{r['messages_per_s']:,.1f} msg/s  RSS {r['rss_mb_start']}->{r['rss_mb_end']} MB;"
        f" client process CPU {r['client_process_cpu_pct']} %;"
        f"{extra}; {'kept up' if r['kept_up'] else 'FELL BEHIND'}",
        flush=True,
    )


def ratios(comp: dict[str, Any]) -> dict[str, Any]:
    """canwatch / CANviz at each rate both ran, and the highest rate each kept up with."""
    by: dict[tuple[float, str], dict[str, Any]] = {
        (s["rate"], s["server"]): s for s in comp["steps"]
    }
    out: dict[str, Any] = {"per_rate": []}
    for rate in sorted({s["rate"] for s in comp["steps"]}):
        a, b = by.get((rate, "canwatch")), by.get((rate, "canviz"))
        if a is None or b is None:
            continue

        def ratio(key: str, a: dict[str, Any] = a, b: dict[str, Any] = b) -> float | None:
            x, y = a.get(key), b.get(key)
            return round(x / y, 4) if x is not None and y else None

        out["per_rate"].append(
            {
                "rate": rate,
                "both_kept_up": bool(a["kept_up"] and b["kept_up"]),
                "bytes_per_s": ratio("bytes_per_s"),
                "wire_bytes_per_s": ratio("wire_bytes_per_s"),
                "messages_per_s": ratio("messages_per_s"),
                "server_cpu": ratio("server_cpu_pct"),
                "p99": ratio("latency_p99_ms"),
            }
        )
    for which in ("canwatch", "canviz"):
        kept = [s["rate"] for s in comp["steps"] if s["server"] == which and s["kept_up"]]
        out[f"{which}_max_rate_kept_up"] = max(kept) if kept else None
    a, b = out["canwatch_max_rate_kept_up"], out["canviz_max_rate_kept_up"]
    # a lower bound when canwatch kept up with every rate tried
    out["max_rate_kept_up"] = round(a / b, 2) if a and b else None
    return out


def print_comparison(comp: dict[str, Any]) -> None:
    rs = comp["ratios"]
    print("  ratio canwatch / CANviz (same rate, same input, 1 client):")
    for p in rs["per_rate"]:
        print(
            f"    {p['rate']:>7,.0f}/s  bytes/s per client {p['bytes_per_s']}x (wire "
            f"{p['wire_bytes_per_s']}x), messages/s {p['messages_per_s']}x, server CPU "
            f"{p['server_cpu']}x, p99 latency {p['p99']}x"
            + ("" if p["both_kept_up"] else "  (CANviz behind: its figures are of a backlog)")
        )
    tried_all = rs["canwatch_max_rate_kept_up"] == max(s["rate"] for s in comp["steps"])
    print(
        f"    highest rate kept up with (0 undelivered, p99 <= 1 s): canwatch "
        f"{rs['canwatch_max_rate_kept_up']:,.0f}, CANviz "
        + (
            f"{rs['canviz_max_rate_kept_up']:,.0f} frames/s: "
            f"{'>= ' if tried_all else ''}{rs['max_rate_kept_up']}x"
            if rs["canviz_max_rate_kept_up"]
            else "none of the rates tried"
        )
        + " (canwatch: 40,000 frames/s on 5 buses in part 1)"
    )
    c = comp["cannot"]
    n = c["frames_in_each_log"]
    print(f"  CANviz, tried (each log {n} FRC frames, replayed at 10x, frames a client got):")
    for key, label in (
        ("candump", "candump .log replay"),
        ("asc_29bit", "python-can ASC, 29-bit ids"),
        ("asc_11bit", "python-can ASC, 11-bit ids (control)"),
    ):
        t = c[key]
        verdict = "works" if t["frames_received"] == n else "CANNOT"
        detail = (
            f" ({t['upload'][:90]})"
            if t["upload_status"] != 200
            else f"; session active after it: {t.get('active_after')}, next /replay/start "
            f"HTTP {t.get('restart_status')}"
        )
        print(
            f"    {label:<38} upload HTTP {t['upload_status']}, {t['frames_received']}/{n} "
            f"frames: {verdict}{detail}"
        )
    sb = c["second_bus"]
    before, after = sb["status_before"], sb["status_after"]
    print(
        f"    second bus: while connected={before.get('connected')} ({before.get('interface')}), "
        f"/connect socketcan:can_s1 -> HTTP {sb['second_connect_status']}, then "
        f"connected={after.get('connected')}: one bus per server (a /connect first "
        "disconnects the current bus; a failed one leaves none)"
    )


# ---------------------------------------------------------------- main
def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter
    )
    p.add_argument("--quick", action="store_true", help="CI: a few seconds, canwatch only")
    p.add_argument("--duration", type=float, default=60.0, help="seconds per canwatch load")
    p.add_argument("--clients", type=int, default=20, help="WebSocket clients (1/5 Frames tab)")
    p.add_argument("--no-canviz", action="store_true", help="skip the CANviz comparison")
    p.add_argument("--canviz", action="store_true", help="with --quick: run it anyway")
    p.add_argument("--no-install", action="store_true", help="use CANviz only if cached")
    p.add_argument("--only-canviz", action="store_true", help="skip the canwatch loads")
    p.add_argument(
        "--load", action="append", choices=("stress", "realistic"), help="only this load"
    )
    p.add_argument("--step-seconds", type=float, default=10.0, help="CANviz comparison steps")
    p.add_argument("--strict", action="store_true", help="exit 1 when a target is missed")
    p.add_argument("--json", type=Path, help="write every figure here")
    args = p.parse_args(argv)

    started = time.monotonic()
    summary: dict[str, Any] = {"load_average_start": load_average(), "loads": {}}
    print(
        f"live server benchmark (load average {summary['load_average_start']}, {os.cpu_count()} cores)"
    )
    if args.quick:
        duration, warm, clients = 4.0, 1.5, 3
        loads = [
            Load("stress", 2, 2000.0, 16, duration, warm, clients - 1, 1, TARGET_STRESS_KBS),
            Load("realistic robot", 2, 1500.0, 5, 3.0, 1.0, 2, 0, TARGET_REALISTIC_KBS),
        ]
    else:
        duration, warm, clients = args.duration, min(5.0, args.duration / 4), args.clients
        viewers = clients // 5
        loads = [
            Load(
                "stress",
                5,
                8000.0,
                16,
                duration,
                warm,
                clients - viewers,
                viewers,
                TARGET_STRESS_KBS,
            ),
            Load(
                "realistic robot",
                2,
                1500.0,
                5,
                duration,
                warm,
                clients - viewers,
                viewers,
                TARGET_REALISTIC_KBS,
            ),
        ]
    missed: list[str] = []
    with tempfile.TemporaryDirectory(prefix="canwatch-live-bench-") as tmp:
        if args.load:
            loads = [ld for ld in loads if ld.name.split()[0] in args.load]
        if not args.only_canviz:
            for load in loads:
                r = asyncio.run(run_load(load, Path(tmp)))
                summary["loads"][load.name] = r
                print_load(r)
                missed += [f"{load.name}: {k}" for k, (_, ok) in r["targets"].items() if not ok]
        if args.no_canviz or (args.quick and not args.canviz):
            summary["canviz"] = {"skipped": "--quick" if args.quick else "--no-canviz"}
            print("CANviz comparison: skipped (" + summary["canviz"]["skipped"] + ")")
        else:
            python, how = canviz_python(install=not args.no_install)
            summary["canviz"] = {"install": how}
            if python is None:
                print(f"CANviz comparison: NOT RUN, CANviz {CANVIZ_VERSION}: {how}")
            else:
                print(
                    f"CANviz {CANVIZ_VERSION} ({how}) vs canwatch, one python-can virtual bus, "
                    f"32 devices (40 ids), {args.step_seconds:.0f} s per rate, 1 client, a fresh "
                    f"server per step; load average {load_average()}"
                )
                rates = [1000.0, 2000.0] if args.quick else [1000.0, 2000.0, 4000.0, 8000.0]
                comp = run_comparison(python, rates, args.step_seconds, 2000.0, Path(tmp))
                comp["ratios"] = ratios(comp)
                summary["canviz"] |= comp
                print_comparison(comp)
    summary["missed"] = missed
    summary["elapsed_s"] = round(time.monotonic() - started, 1)
    summary["load_average_end"] = load_average()
    print(
        f"live server benchmark: {len(missed)} target(s) missed"
        + (f" ({'; '.join(missed)})" if missed else "")
        + f"; {summary['elapsed_s']:.0f} s, load average at end {summary['load_average_end']}"
    )
    if args.json is not None:
        args.json.write_text(json.dumps(summary, indent=1, default=str) + "\n")
    return 1 if args.strict and missed else 0


if __name__ == "__main__":
    sys.exit(main())
