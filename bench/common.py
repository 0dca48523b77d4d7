"""What the benchmarks share: inputs (frame mixes, log files), timing, the machine.

Timing: every figure is measured in the same run as its baseline and reported as the
median of several runs, with the CPU time of the process doing the work (for a child
process: its own user + system time). Wall time is reported too, but on a shared
machine (this one has 2 cores and other jobs) CPU time is the steadier measure of
"frames/s on one core": another job taking the core stretches the wall time of both
sides of a ratio by different amounts, not their CPU time.
"""

from __future__ import annotations

import datetime as dt
import gc
import json
import os
import platform
import random
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from itertools import islice
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
#: The canwatch to measure: this checkout's, or a reference tree's (see pipeline_bench).
BACKEND = os.environ.get("CANWATCH_BENCH_BACKEND", str(ROOT / "backend"))
sys.path.insert(0, BACKEND)

from canwatch.frame import Frame  # noqa: E402

#: The implementation before the performance work (the monitor, bus load, pipeline and
#: readers files are the same at this commit as at the one that introduced them); the
#: pipeline benchmark can run it from ``git archive`` as a frozen reference.
PRE_OPTIMISATION_REV = "a94f0d0"

#: Where generated logs are kept between runs (writing a million-frame BLF takes a while).
CACHE_DIR = Path(tempfile.gettempdir()) / "canwatch-bench"


# ------------------------------------------------------------------ the machine
def machine() -> dict[str, Any]:
    model = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        load = "unknown"
    return {
        "nproc": os.cpu_count(),
        "cpu": model,
        "python": platform.python_version(),
        "implementation": platform.python_implementation(),
        "platform": platform.platform(),
        "date": dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "load_average": load,
    }


# ------------------------------------------------------------------ timing
@dataclass
class Sample:
    wall: float
    cpu: float


@dataclass
class Figure:
    """One measured thing: ``count`` items per run, several runs."""

    name: str
    count: int
    samples: list[Sample] = field(default_factory=list)

    @property
    def cpu(self) -> float:
        return statistics.median(s.cpu for s in self.samples)

    @property
    def wall(self) -> float:
        return statistics.median(s.wall for s in self.samples)

    @property
    def rate(self) -> float:
        """Items per CPU second, median run."""
        return self.count / self.cpu if self.cpu > 0 else float("inf")

    @property
    def wall_rate(self) -> float:
        return self.count / self.wall if self.wall > 0 else float("inf")

    def spread(self) -> str:
        rates = sorted(self.count / s.cpu for s in self.samples if s.cpu > 0)
        return f"{rates[0]:,.0f}..{rates[-1]:,.0f}" if rates else "-"

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "count": self.count,
            "rate_cpu": self.rate,
            "rate_wall": self.wall_rate,
            "cpu_s": self.cpu,
            "wall_s": self.wall,
            "samples": [asdict(s) for s in self.samples],
        }


def time_call(fn: Callable[[], object]) -> Sample:
    """Run ``fn`` once in this process: wall and CPU time, the cyclic GC settled first."""
    gc.collect()
    wall0, cpu0 = time.perf_counter(), time.process_time()
    fn()
    return Sample(time.perf_counter() - wall0, time.process_time() - cpu0)


def time_child(argv: Sequence[str], stdout: Path | None = None) -> Sample:
    """Run a child process to completion: wall time and the child's own CPU time."""
    # the child imports the same canwatch as this process, installed or not
    path = os.pathsep.join(p for p in (BACKEND, os.environ.get("PYTHONPATH")) if p)
    env = dict(os.environ, PYTHONPATH=path)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    wall0 = time.perf_counter()
    out = stdout.open("wb") if stdout is not None else subprocess.DEVNULL
    try:
        proc = subprocess.run(argv, stdout=out, stderr=subprocess.PIPE, env=env, check=False)
    finally:
        if stdout is not None:
            out.close()  # type: ignore[union-attr]
    wall = time.perf_counter() - wall0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(
            f"{' '.join(argv)} exited {proc.returncode}: {proc.stderr.decode()[-2000:]}"
        )
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return Sample(wall, cpu)


def interleave(figures: Sequence[tuple[Figure, Callable[[], Sample]]], repeat: int) -> None:
    """Measure each figure ``repeat`` times, round robin, so drift hits all alike."""
    for _ in range(repeat):
        for figure, run in figures:
            figure.samples.append(run())


# ------------------------------------------------------------------ inputs
def demo_frames(count: int, seed: int = 1) -> list[Frame]:
    """The first ``count`` frames of the demo robot (two buses, ~3,300 frames/s)."""
    from canwatch.sources.demo import DemoRobot

    return list(islice(DemoRobot(seed).frames(float("inf")), count))


def random_frames(count: int, seed: int = 7, pool: int | None = None) -> list[Frame]:
    """Extended 8-byte frames with random payloads on one bus, 10,000 frames/s.

    ``pool``: ids drawn from that many random ids (each id's payload always new);
    None: every frame a fresh random 29-bit id, the worst case (past the monitor's id
    cap every frame is a dropped id, still counted on the wire).
    """
    rng = random.Random(seed)
    ids = [rng.getrandbits(29) for _ in range(pool)] if pool else None
    t = 1_700_000_000.0
    out = []
    for _ in range(count):
        t += 0.0001
        arb = rng.choice(ids) if ids else rng.getrandbits(29)
        out.append(Frame(round(t, 6), "can0", arb, rng.randbytes(8)))
    return out


def batches(frames: list[Frame], size: int) -> list[list[Frame]]:
    return [frames[i : i + size] for i in range(0, len(frames), size)]


# ------------------------------------------------------------------ log files
def _channel(bus: str) -> int:
    digits = "".join(c for c in bus if c.isdigit())
    return int(digits) if digits else 0


def _messages(frames: Iterator[Frame]) -> Iterator[Any]:
    import can

    for f in frames:
        yield can.Message(
            timestamp=f.timestamp,
            arbitration_id=f.arbitration_id,
            is_extended_id=f.is_extended,
            is_error_frame=f.is_error,
            is_remote_frame=f.is_remote,
            is_fd=f.is_fd,
            bitrate_switch=f.bitrate_switch,
            dlc=f.dlc,
            data=f.data,
            channel=_channel(f.bus),
        )


def demo_log(count: int, suffix: str) -> Path:
    """The first ``count`` demo frames as a log of that format, cached in CACHE_DIR.

    ``.log`` is written by canwatch (the candump format of ``canwatch demo``); ``.blf``
    and ``.asc`` by python-can's own writers, bus can_sN as channel N.
    """
    CACHE_DIR.mkdir(parents=True, exist_ok=True)
    path = CACHE_DIR / f"demo-{count}{suffix}"
    if path.exists():
        return path
    from canwatch.candump import format_line
    from canwatch.sources.demo import DemoRobot

    frames = islice(DemoRobot(1).frames(float("inf")), count)
    tmp = path.with_name(path.name + ".part")
    if suffix == ".log":
        with tmp.open("w", encoding="ascii", newline="\n") as f:
            f.writelines(format_line(frame) for frame in frames)
    else:
        import can

        writer: Any = can.BLFWriter(str(tmp)) if suffix == ".blf" else can.ASCWriter(str(tmp))
        try:
            for msg in _messages(frames):
                writer.on_message_received(msg)
        finally:
            writer.stop()
    tmp.replace(path)
    return path


def clear_cache() -> None:
    shutil.rmtree(CACHE_DIR, ignore_errors=True)


# ------------------------------------------------------------------ output
def write_json(path: Path | None, data: dict[str, Any]) -> None:
    if path is not None:
        path.write_text(json.dumps(data, indent=1) + "\n")


def fmt_rate(rate: float) -> str:
    return f"{rate:,.0f}"
