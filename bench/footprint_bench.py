"""Footprint of ``canwatch serve`` beside a robot program: CPU time and memory (issue 19).

The server is the real ``canwatch serve`` in its own process, reading its buses the way
it does on a SystemCore: ``--bus socketcan:can_sN`` through python-can's SocketCAN bus
(``bench/socketcan_shim.py`` puts those sockets on AF_UNIX datagram sockets, since this
kernel has no AF_CAN). This process plays the rest of the robot:

- one sender thread per bus writes 16-byte ``struct can_frame`` datagrams, paced on the
  wall clock every millisecond as a real bus delivers them: FRC-shaped ids of 40 devices
  per bus round robin, plus the universal heartbeat (50 Hz) on every bus;
- the robot program's NetworkTables server (pyntcore, 127.0.0.1), so the server
  publishes ``/canwatch/`` as the SystemCore package does (``CANWATCH_NT=127.0.0.1``);
- one dashboard: a WebSocket client reading every message.

Bus health runs as configured by default (the real ``ip`` is called once a second per
bus; here it answers "no such device"), so its fork and exec count too.

Figures per run, over the window (after the warm-up): the server's CPU time (user +
system, its threads and its children, reaped or living, i.e. ``ip``, from
``/proc/<pid>/stat``) divided by the window's wall time, in % of one core: CPU time,
not wall time, so other jobs on a shared machine do not inflate it (they can still
slow it a little through caches); RSS at the end and its peak (``VmHWM``); frames sent
and frames the server counted (``/api/health``), which must agree. Each load and profile
is run ``--repeat`` times; the median is the figure, min and max show the spread. The
load average is printed at the start and end.

Loads: ``realistic`` (2 buses x 1,500 frames/s + heartbeat), ``five-buses`` (5 x 1,500 +
heartbeat), ``saturated`` (5 x 7,000 + heartbeat, the 5-bus limit at 1 Mbit/s).
Profiles: the defaults, and ``--lean`` (what the SystemCore package runs).

    .venv/bin/python bench/footprint_bench.py                 # 3 x 60 s per load and profile
    .venv/bin/python bench/footprint_bench.py --quick         # CI: seconds
    .venv/bin/python bench/footprint_bench.py --loads realistic --profiles lean --repeat 5
    .venv/bin/python bench/footprint_bench.py --server-python /tmp/dvenv/bin/python

The server runs on this interpreter unless ``--server-python`` names another (a venv's
python with canwatch installed): its build matters, since pyenv's default one (no PGO, no
LTO) is about 8 % slower than the optimized builds users run (BENCHMARKS.md, footprint).

Exit code 0 when it ran; ``--strict``: 1 when a target is missed. ``--json FILE``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import select
import signal
import socket
import statistics
import struct
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
from websockets.sync.client import connect

import socketcan_shim as shim
from canwatch.frame import Frame
from canwatch.sources.demo import DemoRobot
from canwatch.sources.socketcan import RCVBUF_BYTES

BENCH = Path(__file__).resolve().parent
SHIM = BENCH / "socketcan_shim.py"
HEARTBEAT_ID = 0x01011840
HEARTBEAT_PERIOD = 0.020
CAN_EFF_FLAG = 0x80000000
SO_TIMESTAMPNS = 35  # socket(7)
CAN_ERR_FLAG = 0x20000000
FRAME = struct.Struct("=IB3x8s")  # struct can_frame: id, dlc, pad, data
TARGET_CPU_REALISTIC = 5.0  # % of one core
TARGET_RSS_MB = 100.0
CLK_TCK = os.sysconf("SC_CLK_TCK")


@dataclass(frozen=True)
class Load:
    name: str
    buses: int
    demo: bool  # the demo robot's traffic, else synthetic
    rate: float = 0.0  # synthetic: device frames per second per bus (heartbeat on top)
    devices: int = 40  # synthetic: per bus

    def describe(self) -> str:
        if self.demo:
            return (
                f"{self.buses} buses of the demo robot's traffic (can_s0 about 1,414 frames/s, "
                "can_s1 about 1,916, each with its heartbeat; 34 devices, scheduled faults)"
            )
        total = self.buses * (self.rate + 1 / HEARTBEAT_PERIOD)
        return (
            f"{self.buses} buses x {self.rate:,.0f} frames/s + heartbeat "
            f"({total:,.0f} frames/s), {self.devices} devices per bus"
        )


LOADS = {
    "realistic": Load("realistic", 2, demo=True),
    "five-buses": Load("five-buses", 5, demo=True),
    "saturated": Load("saturated", 5, demo=False, rate=7000.0),
    # the floor: 2 buses with the heartbeat and next to no device traffic
    "idle": Load("idle", 2, demo=False, rate=1.0, devices=1),
}


def heartbeat_payload(n: int) -> bytes:
    """Enabled, teleop, watchdog; the big-endian layout of the facts table."""
    d4 = 1 | 1 << 1 | 1 << 4 | 2 << 5  # red, enabled, watchdog, qualification
    return bytes([0x7B, 0xC0, 0x3A, 0xBE, d4, 0x04, 0x2A, max(0, 135 - n // 50)])


def pack(frame: Frame) -> bytes:
    """A frame as the kernel hands it to a CAN socket: ``struct can_frame``."""
    if frame.is_error:
        can_id = frame.arbitration_id | CAN_ERR_FLAG
    elif frame.is_extended:
        can_id = frame.arbitration_id | CAN_EFF_FLAG
    else:
        can_id = frame.arbitration_id
    return FRAME.pack(can_id, len(frame.data), bytes(frame.data).ljust(8, b"\0"))


def demo_traffic(load: Load, seconds: float) -> list[list[tuple[float, bytes]]]:
    """The demo robot's two buses (its devices, periods, payloads and scheduled faults),
    as (offset s, can_frame) per bus; more buses repeat them (can_s2 = can_s0, ...)."""
    robot = DemoRobot(seed=1)
    per_bus: dict[str, list[tuple[float, bytes]]] = {}
    start: float | None = None
    for frame in robot.frames(seconds):
        if start is None:
            start = frame.timestamp
        per_bus.setdefault(frame.bus, []).append((frame.timestamp - start, pack(frame)))
    names = sorted(per_bus)
    return [per_bus[names[i % len(names)]] for i in range(load.buses)]


def synthetic_traffic(load: Load, seconds: float) -> list[list[tuple[float, bytes]]]:
    """Round robin of ``load.devices`` Team Use devices at ``load.rate`` plus the heartbeat."""
    ids = [8 << 16 | 10 << 24 | (0x040 + n % 4) << 6 | (1 + n // 4) for n in range(load.devices)]
    out = []
    for _ in range(load.buses):
        frames = [
            (n / load.rate, FRAME.pack(ids[n % len(ids)] | CAN_EFF_FLAG, 8, bytes([n & 0xFF] * 8)))
            for n in range(int(seconds * load.rate))
        ]
        frames += [
            (k * HEARTBEAT_PERIOD, FRAME.pack(HEARTBEAT_ID | CAN_EFF_FLAG, 8, heartbeat_payload(k)))
            for k in range(int(seconds / HEARTBEAT_PERIOD))
        ]
        frames.sort(key=lambda item: item[0])
        out.append(frames)
    return out


class BusSender(threading.Thread):
    """Sends one bus's frames on time, checking every millisecond. A frame the server's
    queue has no room for is dropped and counted, as the kernel drops it on a CAN socket."""

    def __init__(
        self, sock: socket.socket, frames: list[tuple[float, bytes]], stop: threading.Event
    ) -> None:
        super().__init__(daemon=True)
        self.sock, self.frames, self.stop = sock, frames, stop
        self.sent = 0
        self.dropped = 0
        self.behind_s = 0.0  # the longest wait between two of its wake-ups (burst size)

    def run(self) -> None:
        sock, frames = self.sock, self.frames
        sock.setblocking(False)
        send = sock.send
        start = time.monotonic()
        i, count = 0, len(frames)
        previous = 0.0
        while not self.stop.is_set() and i < count:
            elapsed = time.monotonic() - start
            self.behind_s = max(self.behind_s, elapsed - previous)
            previous = elapsed
            while i < count and frames[i][0] <= elapsed:
                try:
                    send(frames[i][1])
                    self.sent += 1
                except BlockingIOError:
                    self.dropped += 1
                i += 1
            time.sleep(0.001)


class Dashboard(threading.Thread):
    """One dashboard: a WebSocket client reading every message the server sends."""

    def __init__(self, port: int, stop: threading.Event) -> None:
        super().__init__(daemon=True)
        self.port, self.stop = port, stop
        self.messages = 0
        self.bytes = 0
        self.error: str | None = None

    def run(self) -> None:
        try:
            with connect(f"ws://127.0.0.1:{self.port}/ws", max_size=None) as ws:
                while not self.stop.is_set():
                    with contextlib.suppress(TimeoutError):
                        msg = ws.recv(timeout=0.5)
                        self.messages += 1
                        self.bytes += len(msg)
        except Exception as exc:
            if not self.stop.is_set():
                self.error = f"{type(exc).__name__}: {exc}"


def proc_cpu_s(pid: int) -> float:
    """utime + stime + cutime + cstime of ``pid`` (its threads and reaped children),
    plus the same of its living children: a long-running child (bus health's ``ip
    -batch``) is reaped only at the end, and its CPU is the server's too."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    total = sum(int(fields[i]) for i in (11, 12, 13, 14)) / CLK_TCK
    for entry in Path("/proc").iterdir():  # children by parent pid: no /proc/*/children here
        if entry.name.isdigit():
            with contextlib.suppress(OSError):  # exited meanwhile: in cutime next time
                stat = (entry / "stat").read_text().rsplit(")", 1)[1].split()
                if int(stat[1]) == pid:
                    total += proc_cpu_s(int(entry.name))
    return total


def thread_cpu_s(pid: int) -> dict[str, float]:
    """CPU seconds of each thread of ``pid``, keyed ``tid name``."""
    out: dict[str, float] = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        with contextlib.suppress(OSError):
            fields = (task / "stat").read_text().rsplit(")", 1)[1].split()
            name = (task / "comm").read_text().strip()
            out[f"{task.name} {name}"] = (int(fields[11]) + int(fields[12])) / CLK_TCK
    return out


def print_slices(path: Path, elapsed: float) -> None:
    """The main thread's time in the shim's timed calls over the window (see the shim)."""
    lines = path.read_text().splitlines()
    first, last = json.loads(lines[-2]), json.loads(lines[-1])
    for key in sorted(last, key=lambda k: first[k][0] - last[k][0]):
        spent = last[key][0] - first[key][0]
        calls = last[key][1] - first[key][1]
        per = f", {spent / calls * 1e6:7.1f} us per call" if calls else ""
        print(
            f"    {key:<36} {spent / elapsed * 100:5.2f} % of one core, {calls / elapsed:7.1f} calls/s{per}"
        )


def proc_mem_mb(pid: int) -> tuple[float, float]:
    rss = hwm = 0.0
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            rss = int(line.split()[1]) / 1024
        elif line.startswith("VmHWM:"):
            hwm = int(line.split()[1]) / 1024
    return rss, hwm


def load_average() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Run:
    load: str
    profile: str
    window_s: float
    cpu_pct: float
    rss_mb: float
    hwm_mb: float
    sent: int
    counted: int
    queue_full: int  # frames the server's socket had no room for (the kernel would drop)
    queue_full_window: int  # ... of them in the window
    rate: int  # frames per second the server counted over the window
    sender_behind_ms: float
    dashboard_msgs: float
    dashboard_kb_s: float
    nt_topics: int
    load_avg: str
    errors: list[str] = field(default_factory=list)


def start_nt_server(folder: Path) -> tuple[Any, int]:
    import ntcore

    port = free_port()
    inst = ntcore.NetworkTableInstance.create()
    inst.startServer(
        persist_filename=str(folder / "nt.json"), listen_address="127.0.0.1", port3=0, port4=port
    )
    return inst, port


def one_run(
    load: Load,
    traffic: list[list[tuple[float, bytes]]],
    profile: str,
    warmup: float,
    window: float,
    workdir: Path,
    extra_env: dict[str, str] | None = None,
    nt_on: bool = True,
    dashboards: int = 1,
    py_spy: tuple[str, Path] | None = None,
    per_thread: bool = False,
    server_python: str | None = None,
) -> Run:
    nt, nt_port = start_nt_server(workdir)
    buses = [f"can_s{i}" for i in range(load.buses)]
    pairs = [socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM) for _ in buses]
    for sender_end, server_end in pairs:
        server_end.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        # the queue's byte budget is the sender's: the one the server's CAN socket would
        # have (its SO_RCVBUF, capped at a default rmem_max, doubled; socketcan_shim.py)
        sender_end.setsockopt(
            socket.SOL_SOCKET, socket.SO_SNDBUF, min(RCVBUF_BYTES, shim.ROBOT_RMEM_MAX)
        )
    python = server_python or sys.executable
    argv = [python, str(SHIM), "serve", "--host", "127.0.0.1", "--port", "0"]
    for bus in buses:
        argv += ["--bus", f"socketcan:{bus}"]
    if nt_on:
        argv += ["--nt", f"127.0.0.1:{nt_port}"]
    argv += ["--record-dir", str(workdir / "rec")]
    if profile == "lean":
        argv.append("--lean")
    env = {k: v for k, v in os.environ.items() if not k.startswith("CANWATCH_")}
    env["CANWATCH_BENCH_SOCKET_FDS"] = ",".join(
        f"{bus}={server_end.fileno()}" for bus, (_, server_end) in zip(buses, pairs, strict=True)
    )
    env.update(extra_env or {})
    proc = subprocess.Popen(
        argv,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        cwd=workdir,
        pass_fds=[server_end.fileno() for _, server_end in pairs],
    )
    for _, server_end in pairs:
        server_end.close()  # the server has it now
    assert proc.stderr is not None
    errors: list[str] = []
    stop = threading.Event()
    senders: list[BusSender] = []
    boards: list[Dashboard] = []
    try:
        port = None
        deadline = time.monotonic() + 60
        seen = ""
        while port is None:
            if time.monotonic() > deadline or proc.poll() is not None:
                raise RuntimeError(f"server did not start: {seen}")
            if select.select([proc.stderr], [], [], 0.2)[0]:
                line = proc.stderr.readline()
                seen += line
                match = re.search(r"serving http://127\.0\.0\.1:(\d+)/", line)
                port = int(match.group(1)) if match else None
        boards = [Dashboard(port, stop) for _ in range(dashboards)]
        for board in boards:
            board.start()
        senders = [
            BusSender(sender_end, frames, stop)
            for (sender_end, _), frames in zip(pairs, traffic, strict=True)
        ]
        for sender in senders:
            sender.start()
        time.sleep(warmup)
        frames0 = int(httpx.get(f"http://127.0.0.1:{port}/api/health", timeout=10).json()["frames"])
        dropped0 = sum(s.dropped for s in senders)
        started, cpu0 = time.monotonic(), proc_cpu_s(proc.pid)
        msgs0 = sum(b.messages for b in boards)
        bytes0 = sum(b.bytes for b in boards)
        threads0 = thread_cpu_s(proc.pid) if per_thread else {}
        slices = env.get("CANWATCH_BENCH_SLICES")
        if slices:
            os.kill(proc.pid, signal.SIGUSR1)  # the shim writes its sums at the start

        spy = None
        if py_spy is not None:
            # a sampling profiler from outside: it barely slows the server, unlike cProfile
            exe, out = py_spy
            spy = subprocess.Popen(
                [exe, "record", "--pid", str(proc.pid), "--duration", str(int(window)),
                 "--rate", "250", "--format", "raw", *os.environ.get("PY_SPY_EXTRA", "").split(), "--threads", "--output", str(out)],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            )  # fmt: skip
        time.sleep(window)
        if spy is not None:
            spy.wait(30)
        elapsed, cpu1 = time.monotonic() - started, proc_cpu_s(proc.pid)
        if slices:
            os.kill(proc.pid, signal.SIGUSR1)  # and at the end of the window
            time.sleep(0.5)
            print_slices(Path(slices), elapsed)
        if per_thread:
            for key, spent in sorted(thread_cpu_s(proc.pid).items()):
                share = (spent - threads0.get(key, 0.0)) / elapsed * 100.0
                if share >= 0.05:
                    print(f"    thread {key}: {share:.2f} % of one core")
        frames1 = int(httpx.get(f"http://127.0.0.1:{port}/api/health", timeout=10).json()["frames"])
        dropped_window = sum(s.dropped for s in senders) - dropped0
        msgs = (sum(b.messages for b in boards) - msgs0) / max(1, dashboards)
        nbytes = (sum(b.bytes for b in boards) - bytes0) / max(1, dashboards)
        rss, hwm = proc_mem_mb(proc.pid)
        if "CANWATCH_BENCH_PROFILE" in env:
            os.kill(proc.pid, signal.SIGUSR1)  # the shim writes its profile
            time.sleep(3)
        stop.set()
        for sender in senders:
            sender.join(10)
        time.sleep(1.0)  # the last frames through the server
        health = httpx.get(f"http://127.0.0.1:{port}/api/health", timeout=10).json()
        counted = int(health["frames"])
        nt_status = health.get("networktables") or {}
        if nt_on and nt_status.get("status") != "connected":
            errors.append(f"NetworkTables: {nt_status}")
        errors.extend(f"dashboard: {b.error}" for b in boards if b.error)
        return Run(
            load.name,
            profile,
            round(elapsed, 2),
            round((cpu1 - cpu0) / elapsed * 100.0, 2),
            round(rss, 1),
            round(hwm, 1),
            sum(s.sent for s in senders),
            counted,
            sum(s.dropped for s in senders),
            dropped_window,
            round((frames1 - frames0) / elapsed),
            round(max(s.behind_s for s in senders) * 1000, 1),
            round(msgs / elapsed, 1),
            round(nbytes / elapsed / 1000.0, 1),
            int(nt_status.get("topics", 0)),
            load_average(),
            errors,
        )
    finally:
        stop.set()
        for sender in senders:
            sender.join(10)
        for sender_end, _ in pairs:
            sender_end.close()
        proc.terminate()
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
        import ntcore

        nt.stopServer()
        ntcore.NetworkTableInstance.destroy(nt)


def summarize(runs: list[Run]) -> dict[str, Any]:
    cpu = [r.cpu_pct for r in runs]
    return {
        "load": runs[0].load,
        "profile": runs[0].profile,
        "repeats": len(runs),
        "cpu_pct_median": round(statistics.median(cpu), 2),
        "cpu_pct_min": min(cpu),
        "cpu_pct_max": max(cpu),
        "rss_mb_median": round(statistics.median(r.rss_mb for r in runs), 1),
        "hwm_mb_max": max(r.hwm_mb for r in runs),
        "lost_max": max(r.sent - r.counted for r in runs),
        "queue_full_max": max(r.queue_full for r in runs),
        "queue_full_window_max": max(r.queue_full_window for r in runs),
        "rate_median": statistics.median(r.rate for r in runs),
        "sender_behind_ms_max": max(r.sender_behind_ms for r in runs),
        "dashboard_msgs_s": runs[0].dashboard_msgs,
        "dashboard_kb_s": statistics.median(r.dashboard_kb_s for r in runs),
        "nt_topics": runs[0].nt_topics,
        "errors": sorted({e for r in runs for e in r.errors}),
        "runs": [r.__dict__ for r in runs],
    }


def interpreter(python: str) -> dict[str, str]:
    """The interpreter that runs the server, as it reports itself: its speed differs by
    build (BENCHMARKS.md: pyenv's default build, no PGO or LTO, is ~8 % slower here)."""
    version = subprocess.run(
        [python, "-c", "import sys; print(sys.version.split()[0])"],
        capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL, check=True,
    ).stdout.strip()  # fmt: skip
    return {"path": python, "version": version}


def print_summary(s: dict[str, Any], load: Load) -> None:
    print(
        f"  {s['profile']:<8} CPU {s['cpu_pct_median']:5.2f} % of one core "
        f"(min {s['cpu_pct_min']:.2f}, max {s['cpu_pct_max']:.2f}, {s['repeats']} runs)  "
        f"RSS {s['rss_mb_median']:.1f} MB (peak {s['hwm_mb_max']:.1f})  "
        f"{s['rate_median']:,.0f} frames/s counted  frames lost {s['lost_max']} "
        f"(queue full {s['queue_full_max']}, {s['queue_full_window_max']} in the window; "
        f"senders' longest wait {s['sender_behind_ms_max']:.0f} ms)  dashboard {s['dashboard_msgs_s']:.0f} msg/s "
        f"{s['dashboard_kb_s']:.1f} kB/s  NT topics {s['nt_topics']}"
    )
    for error in s["errors"]:
        print(f"    error: {error}")


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="1 run of 4 s per load and profile")
    p.add_argument("--loads", default="realistic,five-buses,saturated")
    p.add_argument("--profiles", default="default,lean")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--window", type=float, default=60.0)
    p.add_argument("--warmup", type=float, default=10.0)
    p.add_argument("--json", type=Path)
    p.add_argument("--strict", action="store_true")
    p.add_argument("--no-nt", action="store_true", help="experiments: no NetworkTables")
    p.add_argument("--dashboards", type=int, default=1, help="dashboards open (default 1)")
    p.add_argument(
        "--profile", type=Path, metavar="FILE.prof",
        help="write a cProfile of the server (CPU time) over warm-up and window",
    )  # fmt: skip
    p.add_argument(
        "--slices", type=Path, metavar="FILE.jsonl",
        help="time the shim's named calls on the main thread's CPU clock over the window",
    )  # fmt: skip
    p.add_argument("--threads", action="store_true", help="print each thread's CPU share")
    p.add_argument(
        "--server-python", metavar="PYTHON",
        help="the interpreter that runs the server (a venv's python with canwatch installed; "
        "default: this one)",
    )  # fmt: skip
    p.add_argument(
        "--py-spy", nargs=2, metavar=("PY_SPY", "OUT.txt"),
        help="sample the server with this py-spy over the window (collapsed stacks of running "
        "threads; more py-spy options in $PY_SPY_EXTRA, e.g. --native)",
    )  # fmt: skip
    p.add_argument(
        "--env", action="append", default=[], metavar="KEY=VALUE",
        help="an environment variable for the server (experiments: CANWATCH_BUS_HEALTH=false)",
    )  # fmt: skip
    args = p.parse_args(argv)
    if args.quick:
        args.repeat, args.window, args.warmup = 1, 4.0, 3.0
    loads = [LOADS[name] for name in args.loads.split(",")]
    profiles = args.profiles.split(",")
    began = time.monotonic()
    print(f"footprint benchmark (load average {load_average()}, {os.cpu_count()} cores)")
    server_python = interpreter(args.server_python or sys.executable)
    print(f"server interpreter: {server_python['path']} (Python {server_python['version']})")
    out: list[dict[str, Any]] = []
    missed = 0
    with tempfile.TemporaryDirectory(prefix="canwatch-footprint-") as tmp:
        for load in loads:
            print(f"{load.name}: {load.describe()}, one dashboard, NetworkTables on")
            for profile in profiles:
                extra = dict(item.split("=", 1) for item in args.env)
                seconds = args.warmup + args.window + 5
                make = demo_traffic if load.demo else synthetic_traffic
                traffic = make(load, seconds)
                if args.slices is not None:
                    extra["CANWATCH_BENCH_SLICES"] = str(args.slices.resolve())
                if args.profile is not None:
                    extra["CANWATCH_BENCH_PROFILE"] = str(args.profile.resolve())
                runs = []
                for _ in range(args.repeat):
                    run = one_run(
                        load, traffic, profile, args.warmup, args.window, Path(tmp), extra,
                        nt_on=not args.no_nt, dashboards=args.dashboards,
                        py_spy=(args.py_spy[0], Path(args.py_spy[1])) if args.py_spy else None,
                        per_thread=args.threads, server_python=server_python["path"],
                    )  # fmt: skip
                    runs.append(run)
                s = summarize(runs)
                print_summary(s, load)
                out.append(s)
                if s["lost_max"] or s["queue_full_max"] or s["errors"]:
                    missed += 1
                if load.name == "realistic" and profile == "lean":
                    cpu_ok = s["cpu_pct_median"] < TARGET_CPU_REALISTIC
                    rss_ok = s["hwm_mb_max"] < TARGET_RSS_MB
                    print(
                        f"    targets: CPU < {TARGET_CPU_REALISTIC:g} % "
                        f"{'met' if cpu_ok else 'MISSED'}, RSS < {TARGET_RSS_MB:g} MB "
                        f"{'met' if rss_ok else 'MISSED'}"
                    )
                    missed += (not cpu_ok) + (not rss_ok)
    elapsed = time.monotonic() - began
    print(
        f"footprint benchmark: {missed} target(s) missed; {elapsed:.0f} s, "
        f"load average at end {load_average()}"
    )
    if args.json:
        args.json.write_text(json.dumps({"server_python": server_python, "results": out}, indent=1))
    return 1 if args.strict and missed else 0


if __name__ == "__main__":
    raise SystemExit(main())
