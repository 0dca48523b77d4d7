"""Soak: several busy buses through the live server for minutes, many dashboards.

What it runs, in this process: one injecting source per bus (a real
:class:`~canwatch.sources.base.FrameSource` that makes a robot's worth of frames at a
fixed rate, stamped on log time and paced on the wall clock, and counts every frame
it hands over), the real :class:`~canwatch.live.LiveRuntime` (monitor, frame ring,
recorder if asked), and the real uvicorn server on 127.0.0.1 (a free port). In a
second process: WebSocket clients, most of them dashboards that read everything and
check that deltas come once per tick and in sequence, some of them phones that
connect and never read a byte (the server must drop their queued deltas and, after
its send timeout, the connection, without slowing anyone down).

What it checks and prints:
- lost frames: frames made by the sources minus frames the monitor processed (and,
  with ``--record``, minus the lines in the recording); must be 0;
- the server process's RSS, sampled every second: its growth after warm-up (MB per
  minute, fitted) must stay small;
- each reading client's delta rate against ``--delta-hz``, its longest gap, gaps in
  ``seq`` (must be none) and snapshots it needed (0 for a client that keeps up).

    .venv/bin/python bench/soak.py            # 5 buses x 8,000 frames/s, 10 min, 20 clients
    .venv/bin/python bench/soak.py --quick    # CI: a few seconds, same checks

Exit code 0 when every check passed. ``--json FILE`` writes the summary as JSON.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import multiprocessing
import sys
import tempfile
import time
import tracemalloc
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from canwatch.config import Settings
from live_common import (
    HEAD,
    InjectingSource,
    rss_mb,
    slope_per_minute,
    stalled_client,
    start_server,
)

# the pieces live_bench.py shares moved to live_common; these names stay importable
__all__ = ["HEAD", "InjectingSource", "main", "rss_mb", "slope_per_minute", "soak"]


# ---------------------------------------------------------------- clients (other process)
@dataclass
class ClientReport:
    kind: str  # "reader" or "stalled"
    deltas: int = 0
    frames_messages: int = 0
    snapshots: int = 0
    seq_gaps: int = 0
    errors: list[str] = field(default_factory=list)
    first_delta: float | None = None
    last_delta: float | None = None
    longest_gap_s: float = 0.0
    closed_by_server: bool = False

    def rate(self) -> float:
        if self.first_delta is None or self.last_delta is None or self.deltas < 2:
            return 0.0
        return (self.deltas - 1) / max(self.last_delta - self.first_delta, 1e-9)


async def _reader(port: int, stop_at: float, subscribe: str | None) -> ClientReport:
    import websockets

    report = ClientReport("reader")
    try:
        async with websockets.connect(
            f"ws://127.0.0.1:{port}/ws", max_size=None, open_timeout=20
        ) as ws:
            if subscribe is not None:
                await ws.send(json.dumps({"type": "subscribe", "bus": subscribe}))
            seq: int | None = None
            while time.monotonic() < stop_at:
                try:
                    raw = await asyncio.wait_for(ws.recv(), max(0.05, stop_at - time.monotonic()))
                except TimeoutError:
                    break
                text = raw if isinstance(raw, str) else raw.decode()  # the server sends text
                # type and seq lead every message (the server splices seq in): read
                # them off the front instead of parsing a 200 KB delta 15 times a tick,
                # so this process measures the server rather than its own JSON parser
                head = HEAD.match(text)
                if head is None:
                    report.errors.append(f"unexpected message {text[:60]!r}")
                    continue
                kind = head.group(1)
                msg_seq = int(head.group(2)) if head.group(2) else None
                if kind == "snapshot":
                    report.snapshots += 1
                    seq = msg_seq
                elif kind == "delta":
                    now = time.monotonic()
                    if seq is not None and msg_seq != seq + 1:
                        report.seq_gaps += 1
                    seq = msg_seq
                    if report.last_delta is not None:
                        report.longest_gap_s = max(report.longest_gap_s, now - report.last_delta)
                    report.first_delta = report.first_delta or now
                    report.last_delta = now
                    report.deltas += 1
                elif kind == "frames":
                    report.frames_messages += 1
                elif kind == "error":
                    report.errors.append(json.loads(text)["message"])
    except Exception as exc:  # a reader that fails is a finding, not a crash of the soak
        report.errors.append(f"{type(exc).__name__}: {exc}")
    # the first snapshot is the normal start; more mean the client fell behind
    report.snapshots = max(0, report.snapshots - 1)
    return report


def _stalled(port: int, stop_at: float) -> ClientReport:
    """Handshake, subscribe to the biggest view, then never read (a phone in a pocket)."""
    report = ClientReport("stalled")
    report.closed_by_server, error = stalled_client(
        port, stop_at, "/ws", b'{"type":"subscribe","bus":"can_s0"}'
    )
    if error is not None:
        report.errors.append(error)
    return report


async def _all_clients(port: int, readers: int, stalled: int, seconds: float) -> list[ClientReport]:
    stop_at = time.monotonic() + seconds
    tasks = [
        asyncio.create_task(_reader(port, stop_at, "can_s0" if i % 4 == 0 else None))
        for i in range(readers)
    ]
    stalls = [asyncio.to_thread(_stalled, port, stop_at) for _ in range(stalled)]
    return list(await asyncio.gather(*tasks, *stalls))


def clients_process(port: int, readers: int, stalled: int, seconds: float, out: Any) -> None:
    reports = asyncio.run(_all_clients(port, readers, stalled, seconds))
    out.send([asdict(r) for r in reports])
    out.close()


# ---------------------------------------------------------------- the run
@dataclass
class Options:
    buses: int
    rate: float
    duration: float
    speed: float
    clients: int
    stalled: int
    delta_hz: float
    record: bool
    send_timeout: float
    trace: bool = False


async def soak(opts: Options, workdir: Path) -> dict[str, Any]:
    wall_s = opts.duration / opts.speed
    settings = Settings(
        port=0,
        delta_hz=opts.delta_hz,
        ws_send_timeout=opts.send_timeout,
        record=opts.record,
        record_dir=workdir / "recordings",
        frontend_dist=workdir / "no-frontend",
        max_clients=max(64, opts.clients + 8),
        # every client of the soak comes from 127.0.0.1 (the per-address limits are
        # tests/test_connections.py's)
        max_clients_per_address=max(64, opts.clients + 8),
        max_connections_per_address=65536,
    )
    sources = [
        InjectingSource(f"can_s{i}", opts.rate, opts.duration, opts.speed, heartbeat=i == 0)
        for i in range(opts.buses)
    ]
    running = await start_server(settings, sources)
    runtime, port = running.runtime, running.port

    # the clients connect first and watch the whole run, plus a second after it
    ctx = multiprocessing.get_context("spawn")
    parent, child = ctx.Pipe(duplex=False)
    readers = opts.clients - opts.stalled
    proc = ctx.Process(
        target=clients_process,
        args=(port, readers, opts.stalled, wall_s + 3.0, child),
        daemon=True,
    )
    proc.start()
    child.close()

    started = time.monotonic()
    rss: list[tuple[float, float]] = []
    blocks: list[tuple[float, int]] = []  # Python objects alive (pymalloc blocks)
    traced: list[Any] = []  # tracemalloc snapshots: after warm-up, at the end
    max_clients_seen = 0
    tick_gap = [0.0]  # the server's own longest pause between ticks, to tell a stalled
    # server from a stalled client process (both share this machine's two cores)

    async def watch_ticks() -> None:
        last_count, last_at = runtime.tick_count, time.monotonic()
        while True:
            await asyncio.sleep(0.02)
            now = time.monotonic()
            if runtime.tick_count != last_count:
                tick_gap[0] = max(tick_gap[0], now - last_at)
                last_count, last_at = runtime.tick_count, now

    watcher = asyncio.create_task(watch_ticks())
    while not all(s.status.value == "stopped" for s in sources):
        await asyncio.sleep(1.0)
        now_s = time.monotonic() - started
        rss.append((now_s, rss_mb()))
        blocks.append((now_s, sys.getallocatedblocks()))
        if opts.trace and not traced and now_s >= min(60.0, wall_s * 0.2):
            traced.append(tracemalloc.take_snapshot())
        max_clients_seen = max(max_clients_seen, len(runtime.clients))
        if time.monotonic() - started > wall_s * 3 + 30:
            break  # the sources could not keep up with the clock: reported below
    elapsed = time.monotonic() - started
    watcher.cancel()
    ticks_before = runtime.tick_count
    await asyncio.sleep(1.0)  # the last frames' deltas, and one more flush
    reports_raw = await asyncio.to_thread(_receive, parent, wall_s + 60.0)
    await asyncio.to_thread(proc.join, 10.0)
    ticks_after = runtime.tick_count

    if opts.trace and traced:
        traced.append(tracemalloc.take_snapshot())
    made = sum(s.made for s in sources)
    processed = runtime.monitor.frames
    monitor = runtime.monitor
    held = {
        "events_held": len(monitor.events.events),
        "events_total": monitor.events.total,
        "frame_ring": len(runtime.ring),
        "ids": sum(len(b.ids) + len(b.std_ids) for b in monitor.buses.values()),
        "devices": len(monitor.devices),
        "heartbeat_samples": sum(len(m.samples) for m in monitor.matches.values()),
        "python_blocks_start": blocks[0][1] if blocks else None,
        "python_blocks_end": blocks[-1][1] if blocks else None,
        "python_blocks_growth_per_min": round(
            slope_per_minute([(t, float(b)) for t, b in blocks if t >= 30.0]), 0
        ),
    }
    growth: list[str] = []
    if len(traced) == 2:
        for stat in traced[1].compare_to(traced[0], "lineno")[:12]:
            growth.append(str(stat))
    recorded = None
    recorder = runtime.recordings.active
    await running.stop()  # lifespan: sources closed, recording flushed
    if opts.record and recorder is not None:
        with recorder.path.open("rb") as f:
            recorded = sum(chunk.count(b"\n") for chunk in iter(lambda: f.read(1 << 20), b""))

    reports = [ClientReport(**r) for r in reports_raw]
    readers_r = [r for r in reports if r.kind == "reader"]
    stalled_r = [r for r in reports if r.kind == "stalled"]
    warm = [(t, v) for t, v in rss if t >= min(10.0, elapsed * 0.2)]
    summary: dict[str, Any] = {
        "options": asdict(opts),
        "wall_s": round(elapsed, 1),
        "frames_made": made,
        "frames_processed": processed,
        "frames_recorded": recorded,
        "lost": made - processed,
        "lost_in_recording": (made - recorded) if recorded is not None else None,
        "frames_per_s": round(made / elapsed, 1) if elapsed else 0.0,
        "log_seconds": round(opts.duration, 1),
        "ticks_per_s": round((ticks_after - ticks_before) / 1.0, 1),
        "rss_mb_start": round(rss[0][1], 1) if rss else None,
        "rss_mb_end": round(rss[-1][1], 1) if rss else None,
        "rss_mb_max": round(max(v for _, v in rss), 1) if rss else None,
        "rss_growth_mb_per_min": round(slope_per_minute(warm), 2),
        "rss_mb_every_30s": [round(v, 1) for t, v in rss[::30]],
        "server_longest_tick_gap_s": round(tick_gap[0], 3),
        "clients_max_connected": max_clients_seen,
        "readers": len(readers_r),
        "reader_rate_min": round(min((r.rate() for r in readers_r), default=0.0), 2),
        "reader_deltas_min": min((r.deltas for r in readers_r), default=0),
        "reader_longest_gap_s": round(max((r.longest_gap_s for r in readers_r), default=0.0), 3),
        "reader_seq_gaps": sum(r.seq_gaps for r in readers_r),
        "reader_resnapshots": sum(r.snapshots for r in readers_r),
        "reader_frames_messages_min": min(
            (r.frames_messages for i, r in enumerate(readers_r) if i % 4 == 0), default=0
        ),
        "reader_errors": [e for r in readers_r for e in r.errors][:5],
        "stalled": len(stalled_r),
        "stalled_disconnected": sum(r.closed_by_server for r in stalled_r),
        "held": held,
        "tracemalloc_growth": growth,
    }
    checks = {
        "no frame lost": summary["lost"] == 0,
        "recording complete": recorded is None or recorded == made,
        "every reader kept the delta rate": bool(readers_r)
        and summary["reader_rate_min"] >= 0.8 * opts.delta_hz
        and summary["reader_deltas_min"] >= 0.8 * opts.delta_hz * wall_s,
        "no seq gap, no resync for readers": summary["reader_seq_gaps"] == 0
        and summary["reader_resnapshots"] == 0
        and not summary["reader_errors"],
        "sources kept up with the clock": elapsed <= wall_s * 1.2 + 2.0,
        # ~20 MB/h allowed: bounded histories (events, windows, samples) still filling
        "RSS flat": elapsed < 60 or summary["rss_growth_mb_per_min"] < 0.35,
    }
    summary["checks"] = checks
    summary["ok"] = all(checks.values())
    return summary


def _receive(conn: Any, timeout: float) -> list[dict[str, Any]]:
    if not conn.poll(timeout):
        raise RuntimeError("the client process did not report")
    reports: list[dict[str, Any]] = conn.recv()
    return reports


def print_summary(s: dict[str, Any]) -> None:
    o = s["options"]
    print(
        f"soak: {o['buses']} buses x {o['rate']:,.0f} frames/s, {s['log_seconds']:,.0f} s of log "
        f"time at {o['speed']}x in {s['wall_s']:,.1f} s; {o['clients']} clients "
        f"({o['stalled']} never read)"
    )
    print(
        f"  frames: made {s['frames_made']:,}, processed {s['frames_processed']:,}, "
        f"lost {s['lost']:,}"
        + (
            f", recorded {s['frames_recorded']:,} (lost {s['lost_in_recording']:,})"
            if s["frames_recorded"] is not None
            else ""
        )
        + f"; {s['frames_per_s']:,.0f} frames/s"
    )
    print(
        f"  RSS: {s['rss_mb_start']} MB at 1 s, {s['rss_mb_end']} MB at the end, max "
        f"{s['rss_mb_max']} MB; growth after warm-up {s['rss_growth_mb_per_min']} MB/min"
        + (" (run too short to judge)" if s["wall_s"] < 60 else "")
    )
    if len(s["rss_mb_every_30s"]) > 2:
        print(f"  RSS every 30 s (MB): {' '.join(str(v) for v in s['rss_mb_every_30s'])}")
    print(f"  server: longest pause between two ticks {s['server_longest_tick_gap_s']} s")
    print(
        f"  readers ({s['readers']}): min rate {s['reader_rate_min']} deltas/s "
        f"(configured {o['delta_hz']}), min {s['reader_deltas_min']} deltas, longest gap "
        f"{s['reader_longest_gap_s']} s, seq gaps {s['reader_seq_gaps']}, resyncs "
        f"{s['reader_resnapshots']}, frames messages (subscribed) >= "
        f"{s['reader_frames_messages_min']}"
    )
    print(
        f"  stalled ({s['stalled']}): {s['stalled_disconnected']} disconnected by the server "
        f"(send timeout {o['send_timeout']} s); clients connected at most "
        f"{s['clients_max_connected']}"
    )
    h = s["held"]
    print(
        f"  held at the end: events {h['events_held']:,} of {h['events_total']:,}, frame ring "
        f"{h['frame_ring']:,}, ids {h['ids']:,}, devices {h['devices']:,}, heartbeat samples "
        f"{h['heartbeat_samples']:,}; Python blocks {h['python_blocks_start']:,} -> "
        f"{h['python_blocks_end']:,} ({h['python_blocks_growth_per_min']:+,.0f}/min after 30 s)"
    )
    for line in s["tracemalloc_growth"]:
        print(f"  grew: {line}")
    for name, ok in s["checks"].items():
        print(f"  [{'ok' if ok else 'FAIL'}] {name}")
    print(f"soak: {'passed' if s['ok'] else 'FAILED'}")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="CI: a few seconds")
    parser.add_argument("--buses", type=int, default=5)
    parser.add_argument("--rate", type=float, default=8000.0, help="frames/s per bus")
    parser.add_argument("--duration", type=float, default=600.0, help="seconds of log time")
    parser.add_argument("--speed", type=float, default=1.0, help="log time per wall second")
    parser.add_argument("--clients", type=int, default=20)
    parser.add_argument("--stalled", type=int, default=5, help="clients that never read")
    parser.add_argument("--delta-hz", type=float, default=10.0)
    parser.add_argument("--send-timeout", type=float, default=10.0)
    parser.add_argument("--record", action="store_true", help="also record, count the lines")
    parser.add_argument("--json", type=Path, help="write the summary here")
    parser.add_argument(
        "--trace",
        action="store_true",
        help="tracemalloc: what grew from the end of warm-up to the end (slow)",
    )
    args = parser.parse_args(argv)
    if args.quick:
        # every part of the full run, small: 2 buses, 4 s, 6 clients of which 2 stall
        opts = Options(2, 2000.0, 4.0, 1.0, 6, 2, args.delta_hz, True, 2.0)
    else:
        opts = Options(
            args.buses,
            args.rate,
            args.duration,
            args.speed,
            args.clients,
            args.stalled,
            args.delta_hz,
            args.record,
            args.send_timeout,
            args.trace,
        )
    if opts.stalled > opts.clients:
        parser.error("--stalled cannot exceed --clients")
    if opts.trace:
        tracemalloc.start(10)
    with tempfile.TemporaryDirectory(prefix="canwatch-soak-") as tmp:
        summary = asyncio.run(soak(opts, Path(tmp)))
    print_summary(summary)
    if args.json is not None:
        args.json.write_text(json.dumps(summary, indent=1) + "\n")
    return 0 if summary["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
