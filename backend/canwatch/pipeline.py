"""One loop shared by ``analyze`` and ``serve``: frames in batches -> monitor.

Decoding happens inside the monitor, once per new id (cached) and once per heartbeat,
so this layer only batches and keeps the monitor's clocks moving.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from canwatch.frame import Frame
from canwatch.monitor.monitor import Monitor

BATCH = 1024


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
            for bus in {f.bus for f in batch}:
                monitor.advance(bus)

    def feed_all(self, frames: Iterable[Frame]) -> None:
        """Offline use: consume an iterator of frames in batches."""
        batch: list[Frame] = []
        append = batch.append
        for frame in frames:
            append(frame)
            if len(batch) >= BATCH:
                self.feed(batch)
                batch = []
                append = batch.append
        self.feed(batch)
