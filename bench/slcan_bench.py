"""slcan receive throughput: canwatch's ``slcanfast`` source vs python-can's ``slcan``.

A fake adapter in a child process writes slcan lines into a pseudo-terminal; each
reader opens the other end as its serial port, exactly as it would a CANable's
``/dev/ttyACM0``. Every frame carries its sequence number, so loss and reordering are
counted, not guessed. Two runs per reader, in the same process run:

``max``   the adapter writes as fast as the pty takes it. A pty pushes back (the
          writer blocks when the reader is behind), so nothing is lost and the figure
          is the reader's ceiling in frames/s.
``paced`` frames come off the "bus" at a fixed rate (default 7,800 frames/s: a
          saturated 1 Mbit/s bus of 8-byte extended frames) into a 64-frame adapter
          FIFO that drains into the pty as fast as the reader takes it; when the FIFO
          is full new frames are dropped, as a real adapter drops them when the host
          does not read in time. Lost frames are what a team would miss on a busy
          robot.

    .venv/bin/python bench/slcan_bench.py             # 200,000 frames, ~1.5 min
    .venv/bin/python bench/slcan_bench.py --quick     # CI: 5,000 frames, seconds

Run on an idle machine; the figures are CPU-bound and vary with the host.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import multiprocessing
import multiprocessing.connection
import os
import select
import sys
import time
import tty
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "backend"))

import can

from canwatch.frame import Frame
from canwatch.sources.base import SourceStatus
from canwatch.sources.slcan import SlcanSource

#: Frames an adapter buffers before it drops (a CANable's is of this order); the host's
#: pty buffer (~20 kB, ~650 frames here) comes on top.
ADAPTER_FIFO_FRAMES = 64
IDLE_S = 2.0  # a reader that got nothing for this long after the adapter finished is done
FRC_ID = 0x02051801  # SPARK MAX 1, status frame: the bulk of an FRC bus


def slcan_lines(count: int) -> list[bytes]:
    """``count`` extended 8-byte frames; bytes 0-3 are the sequence number; Z1 stamps."""
    return [b"T%08X8%08X00000000%04X\r" % (FRC_ID, seq, (seq // 8) % 60000) for seq in range(count)]


def sequence_of(data: bytes | bytearray) -> int:
    return int.from_bytes(data[:4], "big")


# ------------------------------------------------------------------- fake adapter


def adapter_process(
    master: int, count: int, rate: float, go: multiprocessing.connection.Connection
) -> None:
    """Child process: wait for "go", write ``count`` frames, report (start, end, dropped)."""
    lines = slcan_lines(count)
    go.recv()
    start = time.time()
    dropped = 0
    if rate <= 0:
        block = b"".join(lines)
        view = memoryview(block)
        while view:  # blocking writes: the pty makes us wait for the reader
            view = view[os.write(master, view[:65536]) :]
    else:
        # An adapter: frames come off the bus at `rate` into a small FIFO, which the
        # USB side drains as fast as the host takes them; a full FIFO drops new frames.
        os.set_blocking(master, False)
        fifo: deque[bytes] = deque()
        offset = 0  # bytes of fifo[0] already written (a line is never interleaved)
        sent = 0
        t0 = time.monotonic()
        while sent < count or fifo:
            due = min(count, int((time.monotonic() - t0) * rate) + 1)
            fifo.extend(lines[sent:due])
            sent = max(sent, due)
            while fifo:
                try:
                    offset += os.write(master, fifo[0][offset:])
                except BlockingIOError:
                    break
                if offset < len(fifo[0]):
                    break  # the pty is full
                fifo.popleft()
                offset = 0
            # Drop only what neither the pty nor the FIFO holds. Dropping on arrival
            # instead would blame the reader for this process being scheduled late
            # (the frames that came due meanwhile would have drained concurrently).
            while len(fifo) > ADAPTER_FIFO_FRAMES:
                fifo.pop()
                dropped += 1
            if sent >= count and fifo:
                select.select([], [master], [], 0.01)
            else:
                time.sleep(0.0005)
    go.send((start, time.time(), dropped))


@dataclass
class Result:
    reader: str
    mode: str
    sent: int
    received: int
    dropped_by_adapter: int
    out_of_order: int
    seconds: float
    send_seconds: float  # how long the adapter took to send (its own pace, or the pty's)

    @property
    def rate(self) -> float:
        return self.received / self.seconds if self.seconds > 0 else 0.0

    @property
    def lost(self) -> int:
        return self.sent - self.received

    def line(self) -> str:
        return (
            f"{self.reader:<22} {self.mode:<6} {self.rate:>10,.0f} frames/s  "
            f"received {self.received:>7,}/{self.sent:<7,} lost {self.lost:>6,} "
            f"(adapter overflowed {self.dropped_by_adapter:,})  out of order {self.out_of_order}  "
            f"[adapter sent at {self.sent / self.send_seconds if self.send_seconds > 0 else 0:,.0f}/s]"
        )


class Tally:
    def __init__(self) -> None:
        self.received = 0
        self.out_of_order = 0
        self.last_seq = -1
        self.last_arrival = 0.0

    def add(self, seqs: Sequence[int]) -> None:
        for seq in seqs:
            if seq <= self.last_seq:
                self.out_of_order += 1
            self.last_seq = seq
        self.received += len(seqs)
        self.last_arrival = time.time()


def with_adapter(
    count: int, rate: float, run_reader: Callable[[str, Callable[[], None], Tally], None]
) -> tuple[Tally, float, float, int]:
    master, slave = os.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    parent, child = multiprocessing.get_context("fork").Pipe()
    proc = multiprocessing.get_context("fork").Process(
        target=adapter_process, args=(master, count, rate, child), daemon=True
    )
    proc.start()
    tally = Tally()
    try:
        run_reader(path, lambda: parent.send("go"), tally)
        start, end, dropped = parent.recv() if parent.poll(60) else (0.0, 0.0, -1)
    finally:
        proc.join(timeout=5)
        if proc.is_alive():
            proc.kill()
        os.close(master)
        os.close(slave)
    return tally, start, end, dropped


def finished(tally: Tally, expected: int, started: float) -> bool:
    if tally.received >= expected:
        return True
    quiet_since = tally.last_arrival or started
    return time.time() - quiet_since > IDLE_S


def bench_canwatch(count: int, rate: float, mode: str) -> Result:
    def run(path: str, go: Callable[[], None], tally: Tally) -> None:
        async def main() -> None:
            source = SlcanSource(f"slcanfast:{path}@1000000")

            def sink(batch: Sequence[Frame]) -> None:
                tally.add([sequence_of(f.data) for f in batch])

            task = asyncio.create_task(source.run(sink))
            while source.status is not SourceStatus.ACTIVE:
                await asyncio.sleep(0.001)
            go()
            started = time.time()
            while not finished(tally, count, started):
                await asyncio.sleep(0.01)
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task
            assert source.parser.stats.bad_lines == 0, source.parser.stats.bad_line_samples

        asyncio.run(main())

    tally, start, end, dropped = with_adapter(count, rate, run)
    return Result(
        "canwatch slcanfast",
        mode,
        count,
        tally.received,
        dropped,
        tally.out_of_order,
        tally.last_arrival - start,
        end - start,
    )


def bench_python_can(count: int, rate: float, mode: str) -> Result:
    def run(path: str, go: Callable[[], None], tally: Tally) -> None:
        bus = can.Bus(interface="slcan", channel=path, sleep_after_open=0, bitrate=1_000_000)
        try:
            go()
            started = time.time()
            while not finished(tally, count, started):
                msg = bus.recv(timeout=0.1)
                if msg is not None:
                    tally.add([sequence_of(msg.data)])
        finally:
            bus.shutdown()

    tally, start, end, dropped = with_adapter(count, rate, run)
    return Result(
        "python-can slcan",
        mode,
        count,
        tally.received,
        dropped,
        tally.out_of_order,
        tally.last_arrival - start,
        end - start,
    )


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--frames", type=int, default=200_000, help="frames in the max run")
    p.add_argument("--rate", type=float, default=7_800.0, help="frames/s in the paced run")
    p.add_argument("--paced-seconds", type=float, default=5.0, help="length of the paced run")
    p.add_argument("--quick", action="store_true", help="small counts for CI")
    args = p.parse_args(argv)
    frames = 5_000 if args.quick else args.frames
    paced = int(args.rate * (1.0 if args.quick else args.paced_seconds))

    print(f"slcan receive benchmark: {frames:,} frames as fast as possible, then "
          f"{paced:,} at {args.rate:,.0f} frames/s (python {sys.version.split()[0]}, "
          f"python-can {can.__version__})", flush=True)  # fmt: skip
    results = []
    for bench in (bench_canwatch, bench_python_can):
        for mode, count, rate in (("max", frames, 0.0), ("paced", paced, args.rate)):
            result = bench(count, rate, mode)
            print(result.line(), flush=True)
            results.append(result)
    ours_max, ours_paced, theirs_max, theirs_paced = results
    ratio = ours_max.rate / theirs_max.rate if theirs_max.rate else float("inf")
    print(f"ratio (max, canwatch / python-can): {ratio:.1f}x")
    print(
        f"paced at {args.rate:,.0f} frames/s: canwatch lost {ours_paced.lost:,}, "
        f"python-can lost {theirs_paced.lost:,}"
    )
    ok = ours_max.lost == 0 and ours_max.out_of_order == 0 and ours_max.rate >= 10_000
    if not ok:
        print("FAIL: canwatch slcanfast below 10,000 frames/s or lost frames", file=sys.stderr)
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
