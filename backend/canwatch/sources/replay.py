"""Replay a recorded CAN log as if it were a live bus.

Why a source and not just a reader: the dashboard, alarms and WebSocket stream only
know :class:`~canwatch.sources.base.FrameSource`, so a pit crew can rewind a match log
through exactly the code path a live robot uses. Timing judgments in canwatch are made
on frame timestamps, never on wall-clock arrival, so pacing here only decides *when*
frames are delivered: speed 0 delivers as fast as possible, 1 in real time, 10 ten
times faster.

Loop mode rereads the file and shifts every pass's timestamps past the previous pass
(by the log's span plus one median frame gap), so time keeps moving forward and the
decoders see one long session rather than time jumping back.

A log that ends in damage (robot lost power mid-write, corrupt BLF block) is a normal
event in FRC, and the frames before the damage are good. So such a replay ends
*stopped*, with the damage recorded in ``stats.last_error`` (and ``stats.errors``),
not with status error: error is kept for a source that could not deliver at all
(the file cannot be opened: :class:`~canwatch.sources.readers.LogOpenError` from
:meth:`run`).
"""

from __future__ import annotations

import asyncio
import math
import os
import statistics
import time
from collections.abc import AsyncIterator, Iterable, Iterator, Sequence
from dataclasses import dataclass
from itertools import islice
from pathlib import Path
from typing import Final

from canwatch.frame import Frame
from canwatch.sources.base import FrameSource, SourceStatus
from canwatch.sources.readers import LogReader, LogReadStats, open_log, parse_candump_line

#: Frames per batch at speed 0: large enough to amortise the per-batch pipeline cost,
#: small enough (a few ms of parsing) that the event loop stays responsive.
FAST_BATCH_FRAMES: Final = 1000
#: At speed > 0, wake at most this often and deliver everything due by then.
PACED_TICK_S: Final = 0.010
#: A paced batch never grows past this (a dense log replayed at high speed).
PACED_MAX_BATCH_FRAMES: Final = 5000
#: Frame gaps sampled from the start of the log to pick the loop offset.
_GAP_SAMPLE: Final = 10_000
#: Loop offset gap for a log without two distinct timestamps.
_FALLBACK_GAP_S: Final = 0.001
#: The head and the tail of a candump log read for its span (``length_s``).
_SPAN_PROBE_BYTES: Final = 64 * 1024


@dataclass
class _Pacer:
    """Maps log time to wall time; kept across loop passes so they join seamlessly."""

    speed: float
    log_start: float | None = None
    wall_start: float = 0.0

    def start(self, first_timestamp: float) -> None:
        if self.log_start is None:
            self.log_start = first_timestamp
            self.wall_start = time.monotonic()

    def horizon(self) -> float:
        """Latest log time that is due now."""
        assert self.log_start is not None
        return self.log_start + (time.monotonic() - self.wall_start) * self.speed

    def delay_until(self, timestamp: float) -> float:
        assert self.log_start is not None
        due = self.wall_start + (timestamp - self.log_start) / self.speed
        return due - time.monotonic()


@dataclass
class _PassTimes:
    """Timestamp extent of one pass, for placing the next loop pass after it."""

    first_raw: float | None = None
    min_raw: float = math.inf
    max_shifted: float = -math.inf
    last_raw: float | None = None


class ReplaySource(FrameSource):
    """Frames from a log file, paced on their timestamps."""

    kind = "replay"

    def __init__(
        self,
        path: str | os.PathLike[str],
        speed: float = 1.0,
        loop: bool = False,
        default_bus: str = "can0",
    ) -> None:
        if not math.isfinite(speed) or speed < 0:
            raise ValueError(f"replay speed must be >= 0 (0 = as fast as possible), got {speed}")
        self.path = Path(path)
        super().__init__(f"replay:{self.path.name}")
        self.speed = float(speed)
        self.loop = loop
        self.default_bus = default_bus
        #: Stats of the pass being read (or the last one): bad line numbers, damage.
        self.read_stats: LogReadStats | None = None
        #: Completed passes over the file (only more than 1 in loop mode).
        self.passes = 0
        self._reader: LogReader | None = None
        self._gaps: list[float] = []
        # for details(): the pass being played, where in it, and the log's span
        self._pass_number = 0
        self._position_s: float | None = None
        self._length_s: float | None = None
        self._span_probed = False

    def details(self) -> dict[str, object]:
        return {
            "type": "replay",
            "file": self.path.name,
            "speed": self.speed,
            "loop": self.loop,
            "loop_number": max(1, self._pass_number),
            "position_s": None if self._position_s is None else round(self._position_s, 3),
            "length_s": None if self._length_s is None else round(self._length_s, 3),
        }

    async def _stream(self) -> AsyncIterator[Sequence[Frame]]:
        pacer = _Pacer(self.speed) if self.speed > 0 else None
        offset = 0.0
        while True:
            # Raises LogOpenError; run() turns that into status error.
            reader = open_log(self.path, self.default_bus)
            self._reader = reader
            self.read_stats = reader.stats
            first_pass = self.passes == 0
            if not self._span_probed:
                self._span_probed = True
                self._length_s = candump_span(self.path)
            self._pass_number = self.passes + 1
            self._position_s = None
            times = _PassTimes()
            frames = self._shifted(reader, offset, times, first_pass)
            if pacer is None:
                batches = self._fast_batches(frames, reader, first_pass)
            else:
                batches = self._paced_batches(frames, reader, first_pass, pacer)
            async for batch in batches:
                if times.first_raw is not None:
                    at = batch[-1].timestamp - offset - times.first_raw
                    if self._position_s is None or at > self._position_s:
                        self._position_s = at
                yield batch
            reader.close()
            self._reader = None
            self.passes += 1
            if first_pass:
                if times.first_raw is not None:  # now known exactly
                    self._length_s = max(0.0, times.max_shifted - times.first_raw)
                self._sync_bad_lines(reader, first_pass)
                if reader.stats.truncated:
                    # Recorded once: every later pass hits the same damage.
                    self.set_status(self.status, f"{self.path.name}: {reader.stats.error}")
            if not self.loop:
                return
            if times.first_raw is None:
                self.set_status(self.status, f"{self.path.name}: log has no frames to loop")
                return
            offset = times.max_shifted - times.min_raw + self._loop_gap()

    def _shifted(
        self, reader: LogReader, offset: float, times: _PassTimes, first_pass: bool
    ) -> Iterator[Frame]:
        """The reader's frames, moved ``offset`` seconds later, noting the pass extent."""
        track_gaps = first_pass and self.loop
        gaps = self._gaps
        for frame in reader:
            raw = frame.timestamp
            if times.first_raw is None:
                times.first_raw = raw
            elif track_gaps and len(gaps) < _GAP_SAMPLE and times.last_raw is not None:
                gap = raw - times.last_raw
                if gap > 0:
                    gaps.append(gap)
            times.last_raw = raw
            times.min_raw = min(times.min_raw, raw)
            if offset:
                frame.timestamp = raw + offset
            times.max_shifted = max(times.max_shifted, frame.timestamp)
            yield frame

    def _loop_gap(self) -> float:
        return statistics.median(self._gaps) if self._gaps else _FALLBACK_GAP_S

    def _sync_bad_lines(self, reader: LogReader, first_pass: bool) -> None:
        # Bad lines are counted for the first pass only: a loop rereads the same lines.
        if first_pass:
            self.stats.bad_lines = reader.stats.bad_lines

    async def _fast_batches(
        self, frames: Iterator[Frame], reader: LogReader, first_pass: bool
    ) -> AsyncIterator[list[Frame]]:
        while True:
            batch = list(islice(frames, FAST_BATCH_FRAMES))
            self._sync_bad_lines(reader, first_pass)
            if not batch:
                return
            yield batch
            # The consumer runs synchronously inside our iteration; without this the
            # event loop would not run again until the whole log was delivered.
            await asyncio.sleep(0)

    async def _paced_batches(
        self, frames: Iterator[Frame], reader: LogReader, first_pass: bool, pacer: _Pacer
    ) -> AsyncIterator[list[Frame]]:
        pending = next(frames, None)
        if pending is None:
            self._sync_bad_lines(reader, first_pass)
            return
        pacer.start(pending.timestamp)
        while pending is not None:
            horizon = pacer.horizon()
            batch: list[Frame] = []
            while (
                pending is not None
                and pending.timestamp <= horizon
                and len(batch) < PACED_MAX_BATCH_FRAMES
            ):
                batch.append(pending)
                pending = next(frames, None)
            self._sync_bad_lines(reader, first_pass)
            if batch:
                yield batch
            if pending is None:
                return
            if len(batch) >= PACED_MAX_BATCH_FRAMES:
                await asyncio.sleep(0)  # behind schedule: catch up, but let others run
                continue
            # Sleep until the next frame is due, but at least one tick, so frames due
            # close together go out as one batch instead of one wake-up each.
            await asyncio.sleep(max(pacer.delay_until(pending.timestamp), PACED_TICK_S))

    def close(self) -> None:
        reader, self._reader = self._reader, None
        if reader is not None:
            reader.close()
        # run() does not reach its "stopped" when the task is cancelled; a closed
        # replay that did not fail is stopped.
        if self.status not in (SourceStatus.ERROR, SourceStatus.STOPPED):
            self.set_status(SourceStatus.STOPPED)


def candump_span(path: Path) -> float | None:
    """Seconds from the first to the last frame of a plain candump ``.log``, from its
    first and last 64 KiB (candump writes in time order); None for any other format,
    a gzipped log or one whose head or tail holds no frame."""
    if path.suffix.lower() != ".log":
        return None
    try:
        with path.open("rb") as f:
            head = f.read(_SPAN_PROBE_BYTES)
            size = f.seek(0, os.SEEK_END)
            f.seek(max(0, size - _SPAN_PROBE_BYTES))
            tail = f.read(_SPAN_PROBE_BYTES)
    except OSError:
        return None
    head_lines = head.split(b"\n")
    if len(head) == _SPAN_PROBE_BYTES:
        head_lines.pop()  # cut by the probe
    tail_lines = tail.split(b"\n")
    if size > _SPAN_PROBE_BYTES:
        tail_lines.pop(0)  # cut by the probe
    first = _first_time(head_lines)
    last = _first_time(reversed(tail_lines))
    if first is None or last is None:
        return None
    return max(0.0, last - first)


def _first_time(lines: Iterable[bytes]) -> float | None:
    for line in lines:
        try:
            return parse_candump_line(line).timestamp
        except ValueError:
            continue
    return None
