"""One live server (canwatch or CANviz) fed by python-can's virtual bus, driven over stdio.

Run by ``live_bench.py`` in a child process, with the Python of the server under test
(the project's venv for canwatch, CANviz's own venv for CANviz), so both servers see
exactly the same input path: an injector thread in the server's process sends FRC
frames onto python-can's in-process ``virtual`` bus (the only bus both can open
without hardware), and the server reads them the way it reads any python-can bus.
Imports only the standard library, python-can and the server under test.

Every injected frame carries its own identity and send time in its 8 data bytes:
``<II`` = (step | sequence << 8, CLOCK_MONOTONIC microseconds mod 2**32) at the moment
of ``bus.send``. A client that sees the raw frame (CANviz sends one JSON message per
frame) gets its exact latency and can count losses per step; canwatch's deltas carry
``last_seen``, the virtual bus's ``time.time()`` stamp of the newest frame.

Protocol (one JSON object per stdout line, commands on stdin):
    -> {"ready": true, "port": P, "pid": N}
    <- step K RATE SECONDS      inject RATE frames/s for SECONDS, step number K
    -> {"sent", "inject_cpu_s", "process_cpu_s", "wall_s", "rss_mb_start", "rss_mb_end",
        "processed"}            process CPU over the injection window, injector's own
    <- status                   -> {"processed", "rss_mb", "cpu_s"}
    <- quit
"""

from __future__ import annotations

import argparse
import asyncio
import io
import json
import os
import resource
import struct
import sys
import tempfile
import threading
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can

CHANNEL = "vcan0"  # CANviz opens python-can's virtual bus on this channel, always
STAMP = struct.Struct("<II")
SEND_TICK_S = 0.002  # the injector wakes this often and sends what is due


def stamp(step: int, seq: int) -> bytes:
    return STAMP.pack(
        step & 0xFF | (seq & 0xFFFFFF) << 8, (time.monotonic_ns() // 1000) & 0xFFFFFFFF
    )


def unstamp(data: bytes) -> tuple[int, int, float]:
    """(step, sequence, latency in seconds from send until now) of a stamped frame."""
    head, sent_us = STAMP.unpack(data[:8])
    now_us = (time.monotonic_ns() // 1000) & 0xFFFFFFFF
    return head & 0xFF, head >> 8, ((now_us - sent_us) & 0xFFFFFFFF) / 1e6


def frc_ids(numbers: int) -> list[int]:
    """Same FRC-shaped ids as live_common.frc_ids (repeated: no canwatch import here)."""
    kinds = ((2, 5, 0x2E0), (2, 5, 0x2E1), (2, 4, 0x010), (8, 5, 0x064), (9, 4, 0x060))
    return [
        (dtype << 24) | (mfr << 16) | (api << 6) | number
        for number in range(1, numbers + 1)
        for dtype, mfr, api in kinds
    ]


# rss_mb / cpu_s repeat live_common's on purpose: this file also runs in CANviz's own
# venv, where canwatch (and so live_common, which imports it) is not installed.
def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return 0.0


def cpu_s() -> float:
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


class Injector:
    """Sends stamped frames onto the virtual bus at a rate, from its own thread."""

    def __init__(self, ids: list[int]) -> None:
        self.ids = ids
        self.bus: Any = can.Bus(interface="virtual", channel=CHANNEL)

    def run_step(self, step: int, rate: float, seconds: float) -> dict[str, float]:
        """Blocking: call in a worker thread. Frames are sent when due, in small bursts."""
        cpu0 = time.thread_time()
        total = int(rate * seconds)
        ids, count, send = self.ids, len(self.ids), self.bus.send
        start = time.monotonic()
        n = 0
        while n < total:
            due = min(total, int((time.monotonic() - start) * rate) + 1)
            while n < due:
                send(can.Message(arbitration_id=ids[n % count], data=stamp(step, n)))
                n += 1
            time.sleep(SEND_TICK_S)
        return {
            "sent": n,
            "wall_s": time.monotonic() - start,
            "inject_cpu_s": time.thread_time() - cpu0,
        }


# ---------------------------------------------------------------- the two servers
async def start_canviz() -> tuple[Any, int, Callable[[], int]]:
    import httpx
    import uvicorn
    from canviz.server import app  # type: ignore[import-not-found]
    from canviz.stats_store import stats  # type: ignore[import-not-found]

    config = uvicorn.Config(app, host="127.0.0.1", port=0, log_level="warning", access_log=False)
    server = uvicorn.Server(config)
    await _serve(server)
    port = int(server.servers[0].sockets[0].getsockname()[1])
    # the way its UI starts a session: POST /connect (opens the bus, starts streaming)
    async with httpx.AsyncClient(base_url=f"http://127.0.0.1:{port}") as http:
        r = await http.post("/connect", json={"interface": "virtual", "channel": CHANNEL})
        r.raise_for_status()

    def processed() -> int:
        return int(stats._frames_rx)  # not snapshot(): that resets its fps window

    return server, port, processed


async def start_canwatch(workdir: Path) -> tuple[Any, int, Callable[[], int]]:
    from canwatch.api.app import create_app
    from canwatch.api.server import make_server
    from canwatch.config import Settings

    settings = Settings(
        host="127.0.0.1",
        port=0,
        buses=[f"virtual:{CHANNEL},name=can_s0"],
        record_dir=workdir / "recordings",
        frontend_dist=workdir / "no-frontend",
    )
    app = create_app(settings)
    runtime = app.state.runtime
    server = make_server(app, settings, out=io.StringIO())
    await _serve(server)
    # the source opens the bus in a worker thread: wait until it listens
    for _ in range(200):
        if all(s.status.value == "active" for s in runtime.sources):
            break
        await asyncio.sleep(0.02)
    return server, server.bound[0][1], lambda: int(runtime.monitor.frames)


async def _serve(server: Any) -> None:
    server._bench_task = asyncio.create_task(server.serve())
    while not server.started:
        if server._bench_task.done():
            raise RuntimeError("the server did not start")
        await asyncio.sleep(0.02)


def emit(data: dict[str, Any]) -> None:
    sys.stdout.write(json.dumps(data) + "\n")
    sys.stdout.flush()


async def run(which: str, numbers: int) -> None:
    with tempfile.TemporaryDirectory(prefix="vbus-server-") as tmp:
        if which == "canviz":
            server, port, processed = await start_canviz()
        else:
            server, port, processed = await start_canwatch(Path(tmp))
        injector = Injector(frc_ids(numbers))
        emit({"ready": True, "port": port, "pid": os.getpid()})
        while True:
            line = (await asyncio.to_thread(sys.stdin.readline)).split()
            if not line or line[0] == "quit":
                break
            if line[0] == "step":
                step, rate, seconds = int(line[1]), float(line[2]), float(line[3])
                rss0, cpu0 = rss_mb(), cpu_s()
                result: dict[str, Any] = dict(
                    await asyncio.to_thread(injector.run_step, step, rate, seconds)
                )
                result.update(
                    process_cpu_s=cpu_s() - cpu0,
                    rss_mb_start=rss0,
                    rss_mb_end=rss_mb(),
                    processed=processed(),
                )
                emit(result)
            elif line[0] == "status":
                status: dict[str, Any] = {
                    "processed": processed(),
                    "rss_mb": rss_mb(),
                    "cpu_s": cpu_s(),
                    # canwatch's bus-load bulk path imports numpy on its first batch of
                    # >= 48 frames: a one-time RSS step of ~20 MB, not growth
                    "numpy_loaded": "numpy" in sys.modules,
                }
                if tracemalloc.is_tracing():  # VBUS_TRACEMALLOC=1: where the memory is
                    top = tracemalloc.take_snapshot().statistics("lineno")[:8]
                    status["top_allocations"] = [str(t) for t in top]
                emit(status)
        injector.bus.shutdown()
        server.should_exit = True
        try:
            await asyncio.wait_for(server._bench_task, 10.0)
        except (TimeoutError, Exception):
            server.force_exit = True


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("server", choices=("canwatch", "canviz"))
    p.add_argument("--numbers", type=int, default=8, help="device numbers (x4 devices, x5 ids)")
    args = p.parse_args()
    threading.current_thread().name = "vbus-server"
    if os.environ.get("VBUS_TRACEMALLOC"):
        tracemalloc.start()
    asyncio.run(run(args.server, args.numbers))
    return 0


if __name__ == "__main__":
    sys.exit(main())
