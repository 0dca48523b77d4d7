"""A resync flood against the live server: its CPU and an observer's delta rate.

Issue 14, item 6: 40 clients sending ``{"type":"resync"}`` 45 times a second (under
the 50/s message limit) took the server from 10 % to 89 % of a core, and an observer's
deltas from 10/s to 6.4/s. This runs ``canwatch serve --demo`` in its own process,
one observer that reads everything, then the flooders (in this process, reading what
they are sent), and prints the server's CPU and the observer's deltas/s before and
during the flood. Timing is measured here, never asserted in a unit test
(``tests/test_ws_abuse.py`` checks the cost in snapshot builds and ticks).

    .venv/bin/python bench/ws_cost_bench.py                 # 40 flooders, 10 s
    .venv/bin/python bench/ws_cost_bench.py --flooders 20 --seconds 5
    .venv/bin/python bench/ws_cost_bench.py --quick       # CI: a few seconds

``PYTHONPATH=OTHER/backend`` runs another checkout's server (before/after figures).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import websockets

CLK_TCK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK  # utime + stime


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Observer:
    def __init__(self) -> None:
        self.deltas: list[float] = []
        self.snapshots = 0

    async def run(self, url: str, stop: asyncio.Event) -> None:
        async with websockets.connect(url, max_size=None) as ws:
            while not stop.is_set():
                try:
                    text = await asyncio.wait_for(ws.recv(), 1.0)
                except TimeoutError:
                    continue
                if isinstance(text, str) and text.startswith('{"type":"delta"'):
                    self.deltas.append(time.monotonic())
                elif isinstance(text, str) and text.startswith('{"type":"snapshot"'):
                    self.snapshots += 1

    def rate(self, start: float, end: float) -> float:
        return sum(1 for t in self.deltas if start <= t <= end) / (end - start)


async def flooder(url: str, stop: asyncio.Event, rate: float) -> int:
    snapshots = 0
    async with websockets.connect(url, max_size=None) as ws:

        async def read() -> None:
            nonlocal snapshots
            async for text in ws:
                if isinstance(text, str) and text.startswith('{"type":"snapshot"'):
                    snapshots += 1

        reading = asyncio.create_task(read())
        with contextlib.suppress(websockets.ConnectionClosed):
            while not stop.is_set():
                await ws.send('{"type":"resync"}')
                await asyncio.sleep(1.0 / rate)
        reading.cancel()
        with contextlib.suppress(asyncio.CancelledError, websockets.ConnectionClosed):
            await reading
    return snapshots


async def run(args: argparse.Namespace) -> dict[str, Any]:
    port = free_port()
    env = {
        **os.environ,
        "CANWATCH_MAX_CLIENTS_PER_ADDRESS": "128",
        "CANWATCH_MAX_CONNECTIONS_PER_ADDRESS": "128",
    }
    proc = subprocess.Popen(
        [sys.executable, "-m", "canwatch.cli", "serve", "--demo", "--port", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=env,
    )
    url = f"ws://127.0.0.1:{port}/ws"
    try:
        for _ in range(100):
            with contextlib.suppress(OSError):
                socket.create_connection(("127.0.0.1", port), 0.2).close()
                break
            await asyncio.sleep(0.1)
        await asyncio.sleep(2.0)  # warm up
        stop_all = asyncio.Event()
        observer = Observer()
        watching = asyncio.create_task(observer.run(url, stop_all))
        await asyncio.sleep(1.0)
        t0, c0 = time.monotonic(), cpu_seconds(proc.pid)
        await asyncio.sleep(args.seconds / 2)
        t1, c1 = time.monotonic(), cpu_seconds(proc.pid)
        stop_flood = asyncio.Event()
        floods = [
            asyncio.create_task(flooder(url, stop_flood, args.rate)) for _ in range(args.flooders)
        ]
        await asyncio.sleep(1.0)  # connected and flooding
        t2, c2 = time.monotonic(), cpu_seconds(proc.pid)
        await asyncio.sleep(args.seconds)
        t3, c3 = time.monotonic(), cpu_seconds(proc.pid)
        stop_flood.set()
        sent = await asyncio.gather(*floods, return_exceptions=True)
        stop_all.set()
        await watching
    finally:
        proc.terminate()
        proc.wait(10)
    snapshots = [s for s in sent if isinstance(s, int)]
    return {
        "flooders": args.flooders,
        "resyncs_per_s_each": args.rate,
        "server_cpu_before": round(100 * (c1 - c0) / (t1 - t0), 1),
        "server_cpu_flood": round(100 * (c3 - c2) / (t3 - t2), 1),
        "observer_deltas_per_s_before": round(observer.rate(t0, t1), 2),
        "observer_deltas_per_s_flood": round(observer.rate(t2, t3), 2),
        "observer_resnapshots": observer.snapshots - 1,
        "snapshots_per_flooder_per_s": round(max(snapshots, default=0) / (args.seconds + 1.0), 2),
        "flooder_errors": [repr(s) for s in sent if not isinstance(s, int)][:3],
        "load_average": os.getloadavg(),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--flooders", type=int, default=40)
    parser.add_argument("--rate", type=float, default=45.0, help="resyncs/s per flooder")
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--quick", action="store_true", help="CI: 4 flooders, 2 s")
    parser.add_argument("--json", type=Path, help="write the figures here too")
    args = parser.parse_args()
    if args.quick:
        args.flooders, args.seconds = 4, 2.0
    result = asyncio.run(run(args))
    print(
        f"resync flood: {result['flooders']} clients x {result['resyncs_per_s_each']:g} "
        f"resyncs/s; server CPU {result['server_cpu_before']} % -> "
        f"{result['server_cpu_flood']} % of a core; observer "
        f"{result['observer_deltas_per_s_before']} -> {result['observer_deltas_per_s_flood']} "
        f"deltas/s, resnapshots {result['observer_resnapshots']}; snapshots per flooder "
        f"{result['snapshots_per_flooder_per_s']}/s; load average "
        f"{' '.join(f'{x:.2f}' for x in result['load_average'])}"
    )
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    return 0 if not result["flooder_errors"] else 1


if __name__ == "__main__":
    sys.exit(main())
