"""Keep a live source running: reconnect with exponential backoff and say what happened.

In a pit the USB adapter gets yanked, the serial port disappears with it, and the
socketcand bridge on the robot restarts with the robot program. None of that is a
reason for the dashboard to give up on that bus: the supervisor runs the source, and
when :meth:`~canwatch.sources.base.FrameSource.run` fails (the source is then in status
``error`` with ``last_error`` set) it waits and runs it again, forever, until it is
cancelled. Waits grow 0.5 s, 1 s, 2 s ... up to 10 s, each with +-20 % jitter so that
several buses lost together (one hub unplugged) do not retry in lock step. The wait
goes back to 0.5 s only after a connection stayed up for ``stable_s``: an adapter that
connects and dies at once backs off like one that cannot connect at all, so a flapping
adapter cannot flood the event history.

The supervisor only reports transitions, through two callbacks: ``on_lost`` the first
time the source fails (not again for each failed retry: the alarm already says it),
and ``on_restored`` when it is active again, with how long it was down. What to do
with them (an alarm, an event) is :class:`canwatch.live.LiveRuntime`'s business.

Only sources without a clock of their own are supervised. A replay that ends, or that
breaks mid-file, has said all it had to say: running it again would replay the same
frames, so the runtime does not hand replays or the demo to a supervisor.
"""

from __future__ import annotations

import asyncio
import logging
import random
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from typing import Final

from canwatch.sources.base import FrameSink, FrameSource, SourceStatus

logger = logging.getLogger(__name__)

BACKOFF_START_S: Final = 0.5
BACKOFF_MAX_S: Final = 10.0
BACKOFF_JITTER: Final = 0.2  # each wait is scaled by a factor in [0.8, 1.2]
#: A connection that stayed up this long resets the backoff to its start.
STABLE_S: Final = 10.0

LostCallback = Callable[[FrameSource, BaseException], None]
RestoredCallback = Callable[[FrameSource, float], None]
Sleep = Callable[[float], Awaitable[None]]


@dataclass
class Backoff:
    """Exponential backoff with jitter: ``start``, doubling, capped at ``maximum``."""

    start: float = BACKOFF_START_S
    maximum: float = BACKOFF_MAX_S
    jitter: float = BACKOFF_JITTER
    rng: random.Random = field(default_factory=random.Random)
    _next: float = field(init=False, default=0.0)

    def __post_init__(self) -> None:
        if not 0 < self.start <= self.maximum:
            raise ValueError(f"need 0 < start <= maximum, got {self.start}, {self.maximum}")
        if not 0 <= self.jitter < 1:
            raise ValueError(f"jitter must be in [0, 1), got {self.jitter}")
        self._next = self.start

    def next_delay(self) -> float:
        """The wait before the next attempt; the one after it doubles."""
        base = self._next
        self._next = min(self._next * 2.0, self.maximum)
        factor = self.rng.uniform(1.0 - self.jitter, 1.0 + self.jitter)
        # never above the cap, so "at most 10 s without a retry" holds with jitter too
        return min(base * factor, self.maximum)

    def reset(self) -> None:
        self._next = self.start


class SourceSupervisor:
    """Runs one live source until cancelled, rerunning it after every failure."""

    def __init__(
        self,
        source: FrameSource,
        sink: FrameSink,
        on_lost: LostCallback,
        on_restored: RestoredCallback,
        *,
        backoff: Backoff | None = None,
        stable_s: float = STABLE_S,
        sleep: Sleep = asyncio.sleep,
    ) -> None:
        self.source = source
        self.sink = sink
        self.on_lost = on_lost
        self.on_restored = on_restored
        self.backoff = backoff if backoff is not None else Backoff()
        self.stable_s = stable_s
        self.sleep = sleep
        #: Failed runs (the first loss and every failed retry).
        self.failures = 0
        #: Successful reconnects.
        self.restores = 0
        self.lost_since: float | None = None  # monotonic time of the loss; None while up
        self._active_since: float | None = None
        source.on_status(self._status_changed)

    @property
    def lost(self) -> bool:
        return self.lost_since is not None

    def _status_changed(self, source: FrameSource, status: SourceStatus) -> None:
        if status is not SourceStatus.ACTIVE:
            return
        self._active_since = time.monotonic()
        if self.lost_since is not None:
            down_s = self._active_since - self.lost_since
            self.lost_since = None
            self.restores += 1
            logger.info("source %s restored after %.1f s", source.name, down_s)
            self.on_restored(source, down_s)

    async def run(self) -> None:
        """Run the source; on failure report, wait, run again. Ends only by cancel, or
        when the source ends by itself without failing (nothing to reconnect)."""
        source = self.source
        while True:
            self._active_since = None
            try:
                await source.run(self.sink)
            except asyncio.CancelledError:
                raise
            except Exception as exc:  # every failure of a live bus is worth a retry
                failure: BaseException = exc
            else:
                return
            self.failures += 1
            if (
                self._active_since is not None
                and time.monotonic() - self._active_since >= self.stable_s
            ):
                self.backoff.reset()
            if self.lost_since is None:
                self.lost_since = time.monotonic()
                logger.warning("source %s lost: %s", source.name, source.stats.last_error)
                self.on_lost(source, failure)
            else:
                logger.debug("source %s: retry failed: %s", source.name, source.stats.last_error)
            await self.sleep(self.backoff.next_delay())
