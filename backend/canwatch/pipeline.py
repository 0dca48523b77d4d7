"""One loop shared by ``analyze`` and ``serve``: frames in batches -> monitor.

Decoding happens inside the monitor, once per new id (cached) and once per heartbeat,
so this layer only batches and keeps the monitor's clocks moving.
"""

from __future__ import annotations

import gc
import operator
from collections.abc import Iterable, Iterator, Sequence
from typing import Protocol, runtime_checkable

from canwatch.frame import Frame
from canwatch.monitor.monitor import Monitor

BATCH = 1024
_BUS = operator.attrgetter("bus")


@runtime_checkable
class BatchedFrames(Protocol):
    """A frame source that can also hand over lists of frames (a LogReader does)."""

    def batches(self) -> Iterator[list[Frame]]: ...


class Pipeline:
    def __init__(self, monitor: Monitor) -> None:
        self.monitor = monitor

    def feed(self, batch: Sequence[Frame]) -> None:
        """Process one batch, then judge silences on the buses it touched."""
        if not batch:
            return
        monitor = self.monitor
        monitor.process(batch)
        if len(monitor.buses) == 1:
            monitor.advance(batch[-1].bus)
        else:
            # in order of first appearance: a set's order would change with the
            # process's string hash seed, and with it the order of the events
            for bus in dict.fromkeys(map(_BUS, batch)):
                monitor.advance(bus)

    def feed_all(self, frames: Iterable[Frame]) -> None:
        """Offline use: consume an iterator of frames in batches of BATCH frames.

        A source with ``batches()`` (a LogReader) is taken a list at a time, cut into
        the same BATCH-frame batches as frame by frame, so the results are the same.
        """
        if isinstance(frames, BatchedFrames):
            # Frames live only from parsing to their batch's end, so the cyclic GC's
            # young-generation scans find nothing to collect: run them 100x less often
            # while reading a log (about 5 % of `canwatch analyze`); restored after.
            thresholds = gc.get_threshold()
            gc.set_threshold(max(thresholds[0], 70_000), *thresholds[1:])
            try:
                rest: list[Frame] = []
                for block in frames.batches():
                    if rest:
                        block = rest + block
                    whole = len(block) - len(block) % BATCH
                    for start in range(0, whole, BATCH):
                        self.feed(block[start : start + BATCH])
                    rest = block[whole:]
                self.feed(rest)
            finally:
                gc.set_threshold(*thresholds)
            return
        batch: list[Frame] = []
        append = batch.append
        for frame in frames:
            append(frame)
            if len(batch) >= BATCH:
                self.feed(batch)
                batch = []
                append = batch.append
        self.feed(batch)
