"""Browser: the built dashboard in Chromium while 300 devices and 600 ids update.

What it runs:

1. A candump log (written here, cached in the temp dir): a robot of 300 FRC devices
   of the usual makes (REV, CTRE, Redux, Grapple, Playing With Fusion, Kauai Labs,
   team-built boards; valid 29-bit FRC ids built with ``encode_id``) sending 600
   distinct ids at 10 Hz each with payloads that change every frame, plus the robot
   controller's heartbeat 0x01011840 (big-endian, teleop in Qual 42) at 50 Hz. By
   default all on one bus: the harshest case for the Frames view (one subscription
   carries all 600 rows) and the Devices view (one 300-row table). The api ids are
   ones whose spec period (``shared/frc/frames``) allows 10 Hz, so the monitor raises
   no ``frame_gaps``/``frame_too_fast`` warnings: the load is updates, not alarms.
2. The real server: ``canwatch serve --replay LOG --loop --speed 1`` on 127.0.0.1 at a
   free port, serving ``frontend/dist``.
3. ``frontend/bench/browser-bench.mjs`` (Playwright + Debian's ``/usr/bin/chromium``,
   headless, 1280x800): opens ``#devices`` and, per phase, records a Chrome trace
   (devtools.timeline categories) and ``Performance.getMetrics`` through a CDP session.
   Phases: ``devices`` (the default view, most of the run), ``devices-scroll`` (mouse
   wheel down and up the device list), ``frames`` (the cansniffer view of the bus),
   ``buses``; ``startup`` (navigation to the first snapshot drawn) is reported apart.

What it reports per phase (the node script's JSON; see its docstring for details):
long tasks (top-level ``RunTask`` on the page's renderer main thread over 50 ms:
count and longest), main-thread busy share (the union of top-level task time over
the phase's wall time; ``TaskDuration`` from ``Performance.getMetrics`` as a
cross-check), frame rate (requestAnimationFrame callbacks per second; and the frames
the compositor drew, from the trace: only frames with something new on screen, so
about the rate of visible updates), the in-page ``PerformanceObserver`` 'longtask'
figures, and the WebSocket messages the page received. Targets (issue 7): no long
task over 50 ms, main thread busy under 25 %, each judged twice: on wall time (what
a user waits for) and on the tasks' thread time (the trace's ``tdur``), because on
this shared 2-core machine a descheduled main thread stretches wall time (the same
reason bench/common.py prefers CPU time). ``--profile PHASE`` adds a V8 CPU profile
of that phase (top functions; functions of its longest tasks), ``--trace-dir DIR``
keeps the traces for DevTools, ``--dist DIR`` measures another build (an unminified
``vite build --minify false`` names the functions).

Headless note: Chromium headless draws to no screen; its frames are paced by an
internal 60 Hz begin-frame clock with software compositing (``--disable-gpu``), so fps
shows whether the main thread keeps up with a 60 Hz clock, not what a monitor would
show. Load average and server CPU are printed: the machine is shared.

    .venv/bin/python bench/browser_bench.py           # 30 s run, table + targets
    .venv/bin/python bench/browser_bench.py --quick   # CI: a few seconds, same figures
    .venv/bin/python bench/browser_bench.py --json out.json --buses 5

Exit code 0 when it measured (targets met or not); 1 when the dashboard did not show
the load (devices or frame ids missing, no updates): then the figures mean nothing.
Without Chromium or ``frontend/dist`` it prints why and exits 0 (CI runs pytest
before the frontend is built; ``--require`` makes that an error instead).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "backend"))

from canwatch.decode.can_id import encode_id  # noqa: E402
from canwatch.decode.heartbeat import Heartbeat, encode_heartbeat  # noqa: E402
from canwatch.spec import HeartbeatLayout, load_spec  # noqa: E402

FRONTEND = ROOT / "frontend"
NODE_SCRIPT = FRONTEND / "bench" / "browser-bench.mjs"
CHROMIUM = os.environ.get("CANWATCH_CHROMIUM", "/usr/bin/chromium")
CANWATCH = os.environ.get("CANWATCH_BIN", str(ROOT / ".venv" / "bin" / "canwatch"))
CACHE_DIR = Path(tempfile.gettempdir()) / "canwatch-bench"

HEARTBEAT_ID = 0x01011840
LOG_START = 1_773_502_200.0  # 2026-03-14 15:30:00 UTC, the demo robot's epoch
PERIOD_S = 0.1  # every device id: 10 Hz
HEARTBEAT_PERIOD_S = 0.02
TARGET_LONG_TASK_MS = 50.0
TARGET_BUSY = 0.25

#: phase name -> share of the run (the Devices view, the default, gets most of it)
PHASES = (("devices", 0.5), ("devices-scroll", 0.2), ("frames", 0.2), ("buses", 0.1))


# ---------------------------------------------------------------- the robot
@dataclass(frozen=True, slots=True)
class Kind:
    """One kind of device: its FRC type and maker, numbers used, the apis it sends."""

    label: str
    device_type: int
    manufacturer: int
    numbers: range
    apis: tuple[tuple[int, int], ...]  # (api id = class << 4 | index, dlc)


# Apis picked so 10 Hz fits their spec period, if they have one (frame_gaps fires past
# 5 spec periods of silence, frame_too_fast under 0.6 of it): REV SPARK firmware 24's
# status 2/3 and the Pneumatic Hub have none, CTRE Phoenix 6 publishes no layouts
# (stand-in ids as in the demo robot), Redux status frames are 100 ms in the spec.
KINDS: tuple[Kind, ...] = (
    Kind("REV SPARK MAX/Flex", 2, 5, range(1, 61), ((0x062, 8), (0x063, 8))),
    Kind("CTRE Talon FX", 2, 4, range(1, 51), ((0x160, 8), (0x161, 8), (0x162, 6))),
    Kind("CTRE Talon SRX", 2, 4, range(51, 61), ((0x050, 8), (0x051, 8))),
    Kind("CTRE CANcoder", 7, 4, range(1, 41), ((0x1C0, 6), (0x1C1, 4))),
    Kind("CTRE Pigeon 2", 4, 4, range(1, 3), ((0x1A0, 8), (0x1A1, 8))),
    Kind("CTRE CANrange", 6, 4, range(1, 21), ((0x1E0, 6),)),
    Kind("CTRE PDP", 8, 4, range(0, 1), ((0x050, 8), (0x051, 8), (0x052, 8))),
    Kind("REV Pneumatic Hub", 9, 5, range(1, 3), ((0x060, 8), (0x061, 8))),
    Kind("Redux Canandmag", 7, 14, range(1, 41), ((0x006, 8),)),
    Kind("Redux Canandgyro", 4, 14, range(1, 3), ((0x01C, 8),)),
    Kind("Redux Canandcolor", 13, 14, range(1, 11), ((0x006, 8), (0x010, 6))),
    Kind("Grapple LaserCAN", 6, 6, range(1, 21), ((0x000, 8),)),
    Kind("Playing With Fusion TOF", 6, 11, range(1, 11), ((0x002, 8), (0x003, 4))),
    Kind("Kauai Labs navX2", 4, 9, range(1, 2), ((0x040, 8),)),
    Kind("Team-built board", 10, 8, range(1, 33), ((0x000, 6), (0x001, 4), (0x002, 2))),
)


@dataclass(frozen=True, slots=True)
class Stream:
    bus: str
    arbitration_id: int
    dlc: int
    phase_s: float


def robot(buses: int) -> tuple[list[Stream], int]:
    """Every device id of the robot (devices dealt round robin to ``buses`` buses)."""
    streams: list[Stream] = []
    devices = 0
    for kind in KINDS:
        for number in kind.numbers:
            bus = f"can_s{devices % buses}"
            devices += 1
            for api, dlc in kind.apis:
                arb = encode_id(kind.device_type, kind.manufacturer, api >> 4, api & 0xF, number)
                # spread the ids over the 100 ms period, as independent devices are
                phase = (len(streams) * 0.0613) % PERIOD_S
                streams.append(Stream(bus, arb, dlc, round(phase, 6)))
    return streams, devices


def payload(index: int, k: int, dlc: int) -> str:
    """Changing payload: a 16-bit counter (every frame), a slow byte, then fixed bytes."""
    b = [k & 0xFF, (k >> 8) & 0xFF, (index + k // 5) & 0xFF, index & 0xFF]
    b += [(index * 37 + j) & 0xFF for j in range(4)]
    return bytes(b[:dlc]).hex().upper()


def heartbeat(offset_s: float, layout: HeartbeatLayout) -> str:
    """Qual 42 replay 1, red, teleop with the watchdog on, 135 s counting down."""
    utc = time.gmtime(LOG_START + offset_s)
    hb = Heartbeat(
        match_time=max(0, 135 - int(offset_s) % 136),
        match_number=42,
        replay_number=1,
        red_alliance=True,
        enabled=True,
        autonomous=False,
        test=False,
        watchdog=True,
        tournament_type=2,
        year=(utc.tm_year - 1900) % 64,
        month=utc.tm_mon - 1,  # 0-based on the wire
        day=utc.tm_mday,
        hour=utc.tm_hour,
        minute=utc.tm_min,
        second=utc.tm_sec,
    )
    return encode_heartbeat(hb, layout).hex().upper()


def write_log(path: Path, duration_s: float, buses: int) -> dict[str, Any]:
    """The robot as a candump -L log of ``duration_s`` (the server loops it)."""
    streams, devices = robot(buses)
    layout = load_spec().heartbeat_layouts[0]
    lines: list[tuple[float, str]] = []
    n = round(duration_s / PERIOD_S)
    for i, s in enumerate(streams):
        for k in range(n):
            t = LOG_START + s.phase_s + k * PERIOD_S
            lines.append((t, f"{s.bus} {s.arbitration_id:08X}#{payload(i, k, s.dlc)}"))
    hb_cache: dict[int, str] = {}
    for b in range(buses):
        for k in range(round(duration_s / HEARTBEAT_PERIOD_S)):
            off = k * HEARTBEAT_PERIOD_S
            data = hb_cache.get(int(off))
            if data is None:
                data = hb_cache[int(off)] = heartbeat(off, layout)
            lines.append((LOG_START + off, f"can_s{b} {HEARTBEAT_ID:08X}#{data}"))
    lines.sort(key=lambda x: x[0])
    tmp = path.with_name(path.name + ".part")
    with tmp.open("w", encoding="ascii", newline="\n") as f:
        f.writelines(f"({t:.6f}) {rest}\n" for t, rest in lines)
    tmp.replace(path)
    return {
        "devices": devices,
        "ids": len(streams),
        "buses": buses,
        "frames": len(lines),
        "frames_per_s": len(lines) / duration_s,
        "duration_s": duration_s,
    }


def robot_log(duration_s: float, buses: int) -> tuple[Path, dict[str, Any]]:
    CACHE_DIR.mkdir(parents=True, exist_ok=True)
    path = CACHE_DIR / f"browser-robot-{buses}bus-{duration_s:g}s.log"
    meta_path = path.with_suffix(".json")
    if path.exists() and meta_path.exists():
        return path, json.loads(meta_path.read_text())
    meta = write_log(path, duration_s, buses)
    meta_path.write_text(json.dumps(meta))
    return path, meta


# ---------------------------------------------------------------- the server
def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_health(url: str, proc: subprocess.Popen[bytes], timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"canwatch serve exited with {proc.returncode} before /api/health")
        try:
            with urllib.request.urlopen(f"{url}/api/health", timeout=1) as r:
                if r.status == 200:
                    return
        except OSError:
            pass
        time.sleep(0.2)
    raise RuntimeError(f"{url}/api/health did not answer within {timeout_s:.0f} s")


def cpu_seconds(pid: int) -> float:
    """utime + stime of a process (Linux /proc), 0 when unreadable."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return 0.0


def loadavg() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "unknown"


# ---------------------------------------------------------------- the run
def missing_prerequisite(dist: Path) -> str | None:
    if not Path(CHROMIUM).exists():
        return f"no browser at {CHROMIUM} (apt-get install chromium, or set CANWATCH_CHROMIUM)"
    if not (dist / "index.html").exists():
        return f"{dist} is not built (cd frontend && npm run build)"
    if not (FRONTEND / "node_modules" / "@playwright" / "test").exists():
        return "frontend/node_modules has no @playwright/test (cd frontend && npm ci)"
    if shutil.which("node") is None:
        return "node is not on PATH"
    if not Path(CANWATCH).exists():
        return f"no canwatch at {CANWATCH} (make setup)"
    return None


def run(args: argparse.Namespace) -> dict[str, Any]:
    duration = args.duration if args.duration is not None else (6.0 if args.quick else 30.0)
    log, robot_meta = robot_log(10.0 if args.quick else 20.0, args.buses)
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    argv = [CANWATCH, "serve", "--replay", str(log), "--loop", "--speed", "1"]
    argv += ["--host", "127.0.0.1", "--port", str(port)]
    env = dict(os.environ, CANWATCH_FRONTEND_DIST=str(args.dist))
    load_start = loadavg()
    with tempfile.TemporaryDirectory() as tmp:
        server_log = Path(tmp) / "server.log"
        out_json = Path(tmp) / "browser.json"
        with server_log.open("wb") as slog:
            server = subprocess.Popen(argv, stdout=slog, stderr=subprocess.STDOUT, env=env)
        try:
            wait_health(url, server, 30)
            # a few deltas first, so the page opens on a robot already in full swing
            time.sleep(1.0)
            cpu0, wall0 = cpu_seconds(server.pid), time.monotonic()
            node = ["node", str(NODE_SCRIPT), "--url", url, "--duration", str(duration)]
            node += ["--out", str(out_json), "--phases", ",".join(f"{n}:{s}" for n, s in PHASES)]
            # every device (the controller's heartbeat is its own traffic, no device)
            node += ["--expect-devices", str(robot_meta["devices"])]
            if args.no_raf:
                node += ["--raf", "0"]
            if args.profile:
                node += ["--profile", str(args.profile)]
            if args.trace_dir:
                node += ["--trace-dir", str(args.trace_dir.resolve())]
            proc = subprocess.run(
                node,
                cwd=FRONTEND,
                capture_output=True,
                text=True,
                timeout=duration + 120,
                env=dict(os.environ, CANWATCH_CHROMIUM=CHROMIUM),
                check=False,
            )
            server_cpu = (cpu_seconds(server.pid) - cpu0) / max(time.monotonic() - wall0, 1e-9)
            if proc.returncode != 0:
                sys.stderr.write(proc.stderr[-4000:])
                raise RuntimeError(f"browser-bench.mjs exited with {proc.returncode}")
            result: dict[str, Any] = json.loads(out_json.read_text())
        except BaseException:
            sys.stderr.write(server_log.read_text(errors="replace")[-3000:])
            raise
        finally:
            server.terminate()
            try:
                server.wait(10)
            except subprocess.TimeoutExpired:
                server.kill()
                server.wait()
    result.update(
        robot=robot_meta,
        duration_s=duration,
        quick=args.quick,
        load_average_start=load_start,
        load_average_end=loadavg(),
        nproc=os.cpu_count(),
        server_cpu_share=server_cpu,
    )
    return result


# ---------------------------------------------------------------- output
def verdict(p: dict[str, Any], cpu: bool = False) -> tuple[bool, bool]:
    """(no task over 50 ms, busy under 25 %) on wall time, or on the tasks' thread time."""
    if cpu:
        return p["longest_task_cpu_ms"] <= TARGET_LONG_TASK_MS, p["busy_cpu_share"] < TARGET_BUSY
    return p["longest_task_ms"] <= TARGET_LONG_TASK_MS, p["busy_share"] < TARGET_BUSY


def met(ok: bool) -> str:
    return "met" if ok else "MISSED"


def report(r: dict[str, Any]) -> str:
    rb = r["robot"]
    lines = [
        f"browser benchmark: {r['chromium']} headless {r['viewport']}, "
        f"{r['duration_s']:g} s of updates{' (quick)' if r['quick'] else ''}",
        f"robot: {rb['devices']} devices, {rb['ids']} ids at 10 Hz + "
        f"heartbeat on {rb['buses']} bus(es), {rb['frames_per_s']:,.0f} frames/s through "
        "`canwatch serve --replay --loop`",
        f"dashboard saw: {r['devices_seen']} devices, {r['frame_ids_seen']} ids in the "
        f"Frames view; load average {r['load_average_start']} -> {r['load_average_end']} "
        f"({r['nproc']} cores), server {r['server_cpu_share'] * 100:.0f} % of a core",
        "",
        f"{'phase':<15} {'s':>5} {'tasks':>6} {'long':>4} {'longest':>8} {'busy':>6} "
        f"{'metrics':>7} | {'long':>4} {'longest':>7} {'busy':>6} | {'fps rAF':>7} "
        f"{'drawn/s':>7} {'max gap':>7} {'observer':>8} {'ws msg/s':>8}  targets wall; cpu",
        f"{'':<15} {'':>5} {'':>6} {'wall time':^28} | {'thread (cpu) time':^19} |",
    ]
    for p in r["phases"]:
        if p["name"] == "startup":
            status = "info (page load)"
        else:
            (lw, bw), (lc, bc) = verdict(p), verdict(p, cpu=True)
            status = f"long {met(lw)}, busy {met(bw)}; long {met(lc)}, busy {met(bc)}"
        drawn = p["fps_drawn"]
        lines.append(
            f"{p['name']:<15} {p['duration_s']:>5.1f} {p['tasks']:>6} {p['long_tasks']:>4} "
            f"{p['longest_task_ms']:>8.1f} {p['busy_share'] * 100:>5.1f}% "
            f"{p['busy_share_metrics'] * 100:>6.1f}% | {p['long_tasks_by_cpu']:>4} "
            f"{p['longest_task_cpu_ms']:>7.1f} {p['busy_cpu_share'] * 100:>5.1f}% | "
            f"{p['fps_raf']:>7.1f} {'-' if drawn is None else f'{drawn:.1f}':>7} "
            f"{p['max_frame_gap_ms']:>7.0f} {p['observer_long_tasks']:>3}/"
            f"{p['observer_longest_ms']:<4.0f} {p['ws_messages_per_s']:>8.1f}  {status}"
        )
    t = r["total"]
    (lw, bw), (lc, bc) = verdict(t), verdict(t, cpu=True)
    lines += [
        "",
        f"all update phases, wall time: {t['long_tasks']} long tasks (longest "
        f"{t['longest_task_ms']:.1f} ms; target none over {TARGET_LONG_TASK_MS:.0f} ms: "
        f"{met(lw)}), main thread busy {t['busy_share'] * 100:.1f} % (target under "
        f"{TARGET_BUSY * 100:.0f} %: {met(bw)}), {t['fps_raf']:.1f} fps (rAF)",
        f"all update phases, thread time: {t['long_tasks_by_cpu']} tasks over "
        f"{TARGET_LONG_TASK_MS:.0f} ms (longest {t['longest_task_cpu_ms']:.1f} ms: {met(lc)}), "
        f"main thread busy {t['busy_cpu_share'] * 100:.1f} % ({met(bc)})",
        "wall time is what a user waits for, and on a loaded machine it includes the time the "
        "main thread was descheduled; thread time (the trace's tdur) is what the page cost. "
        "metrics = Performance.getMetrics TaskDuration (wall); drawn/s = compositor frames "
        "with new content; max gap = longest ms between two rAF callbacks; observer = "
        "PerformanceObserver longtask count/longest ms",
        "fps headless: paced by Chromium's internal 60 Hz begin-frame clock (no display, "
        "software compositing): it shows whether the page keeps up with 60 Hz, not what a "
        "monitor would show",
    ]
    if r.get("top_functions"):
        lines += ["", f"CPU profile of {r['profiled_phase']}, self time (top functions):"]
        lines += [
            f"  {f['self_ms']:>8.1f} ms  {f['function']}  {f['url']}:{f['line']}"
            for f in r["top_functions"]
        ]
    return "\n".join(lines)


def showed_the_load(r: dict[str, Any]) -> list[str]:
    """Why the figures would mean nothing: the dashboard did not get the robot."""
    problems = []
    rb = r["robot"]
    expected_devices = rb["devices"]  # the controller's heartbeat is no device
    if r["devices_seen"] < expected_devices:
        problems.append(f"the Devices view counted {r['devices_seen']} of {expected_devices}")
    expected_ids = rb["ids"] // rb["buses"]  # the Frames view shows one bus
    if r["frame_ids_seen"] < expected_ids:
        problems.append(f"the Frames view showed {r['frame_ids_seen']} ids, not {expected_ids}+")
    for p in r["phases"]:
        if p["name"] != "startup" and p["ws_messages"] == 0:
            problems.append(f"no WebSocket messages during {p['name']}")
    return problems


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--quick", action="store_true", help="a few seconds (CI)")
    p.add_argument("--duration", type=float, help="seconds of updates (default 30, quick 6)")
    p.add_argument("--buses", type=int, default=1, help="spread the devices over N buses")
    p.add_argument("--dist", type=Path, default=FRONTEND / "dist", help="built frontend")
    p.add_argument("--json", type=Path, help="write the figures as JSON")
    p.add_argument("--profile", help="also record a CPU profile of this phase (e.g. frames)")
    p.add_argument("--trace-dir", type=Path, help="save each phase's Chrome trace here")
    p.add_argument("--no-raf", action="store_true", help="no rAF counter (its cost; no fps)")
    p.add_argument("--require", action="store_true", help="missing browser/dist is an error")
    args = p.parse_args(argv)
    if not 1 <= args.buses <= 5:
        p.error("--buses: 1 to 5 (SystemCore has five CAN buses)")
    missing = missing_prerequisite(args.dist)
    if missing:
        print(f"browser benchmark skipped: {missing}")
        if args.json:  # so bench/run_all.py can say why the section is empty
            args.json.write_text(json.dumps({"skipped": missing}) + "\n")
        return 2 if args.require else 0
    result = run(args)
    problems = showed_the_load(result)
    result["problems"] = problems
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    print(report(result))
    for problem in problems:
        print(f"PROBLEM: {problem}")
    return 1 if problems else 0


if __name__ == "__main__":
    raise SystemExit(main())
