"""The one abstraction every frame source implements.

A source has a name, an explicit :class:`SourceStatus` (as AdvantageScope's data
sources do) and counters. Subclasses implement one hook, :meth:`FrameSource._stream`,
an async iterator of frame batches; :meth:`FrameSource.run` drives it, keeps the status
honest and hands every batch to a sink. Batches, not single frames, so the pipeline's
per-call overhead is paid once per wake-up rather than once per frame.
"""

from __future__ import annotations

import asyncio
import time
from abc import ABC, abstractmethod
from collections.abc import AsyncIterator, Callable, Sequence
from dataclasses import dataclass, field
from enum import StrEnum

from canwatch.frame import Frame

FrameSink = Callable[[Sequence[Frame]], None]


class SourceStatus(StrEnum):
    WAITING = "waiting"  # created, not started
    CONNECTING = "connecting"  # opening the bus / file
    ACTIVE = "active"  # delivering frames
    ERROR = "error"  # failed; last_error says why
    STOPPED = "stopped"  # ended (log finished, closed by us)


@dataclass(slots=True)
class SourceStats:
    frames: int = 0
    batches: int = 0
    bad_lines: int = 0  # unparseable input, counted and skipped
    errors: int = 0  # failures of the source itself (open/read errors)
    last_error: str | None = None
    status_since: float = field(default_factory=time.monotonic)


StatusListener = Callable[["FrameSource", SourceStatus], None]


class FrameSource(ABC):
    """Base of all sources; ``kind`` names the backend ("replay", "socketcan", "demo", ...)."""

    kind: str = "source"

    def __init__(self, name: str) -> None:
        self.name = name
        self.status = SourceStatus.WAITING
        self.stats = SourceStats()
        self._listeners: list[StatusListener] = []

    def on_status(self, listener: StatusListener) -> None:
        self._listeners.append(listener)

    def set_status(self, status: SourceStatus, error: str | None = None) -> None:
        if error is not None:
            self.stats.errors += 1
            self.stats.last_error = error
        if status is self.status:
            return
        self.status = status
        # Wall clock here is only for "how long in this state" on the health page;
        # no timing judgment about the bus uses it.
        self.stats.status_since = time.monotonic()
        for listener in self._listeners:
            listener(self, status)

    @abstractmethod
    def _stream(self) -> AsyncIterator[Sequence[Frame]]:
        """Yield batches of frames until the source ends; raise on failure."""

    async def run(self, sink: FrameSink) -> None:
        """Deliver every batch to ``sink`` until the stream ends, fails or is cancelled."""
        self.set_status(SourceStatus.CONNECTING)
        try:
            async for batch in self._stream():
                if self.status is not SourceStatus.ACTIVE:
                    self.set_status(SourceStatus.ACTIVE)
                if batch:
                    self.stats.frames += len(batch)
                    self.stats.batches += 1
                    sink(batch)
        except asyncio.CancelledError:  # shut down by us: stopped, not failed
            self.close()
            self.set_status(SourceStatus.STOPPED)
            raise
        except Exception as exc:  # a failing source must not take the process down
            self.set_status(SourceStatus.ERROR, f"{type(exc).__name__}: {exc}")
            self.close()
            raise
        self.close()
        if self.status is not SourceStatus.ERROR:
            self.set_status(SourceStatus.STOPPED)

    def close(self) -> None:  # noqa: B027 - optional hook: most sources hold nothing
        """Release the bus or file; safe to call twice."""

    def details(self) -> dict[str, object] | None:
        """What this kind of source adds to :meth:`describe`, one of the tagged models
        of ``canwatch.protocol.SourceDetails`` as a dict; None when there is nothing.

        Every field a kind of source wants to show goes here, never at the top level of
        :meth:`describe`, whose fields are the same for every source.
        """
        return None

    def describe(self) -> dict[str, object]:
        return {
            "name": self.name,
            "kind": self.kind,
            "status": self.status.value,
            "frames": self.stats.frames,
            "bad_lines": self.stats.bad_lines,
            "errors": self.stats.errors,
            "last_error": self.stats.last_error,
            "details": self.details(),
        }
