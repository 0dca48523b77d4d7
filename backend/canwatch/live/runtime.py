"""The live server's engine: sources -> pipeline -> monitor, clocks, and one delta per tick.

Hot path: every source's ``run(sink)`` is an asyncio task; the sink only processes
(monitor, raw-frame ring, recorder). No message is built per frame. A ticker at
``delta_hz`` then has :class:`~canwatch.live.delta.DeltaBuilder` build ONE delta from
the monitor's dirty flags, serialized once, and offers the same text to every
WebSocket client; each client has its own bounded queue and sender
(``canwatch.api.ws``), so a slow client costs the ticker one failed ``put_nowait``,
never a wait.

Clocks: the monitor judges silences on log time only. A replayed log or the demo
carries its own time in the frames (``monitor.advance(bus)``). A live bus must also
notice silence while nothing arrives, so its clock is the last frame's timestamp plus
the monotonic time since that frame arrived: a robot that loses power still raises
``device_offline`` and ``heartbeat_lost`` on time, in the adapter's time base.

The runtime also answers the REST routes and the WebSocket snapshot from the same
state (``*_dicts``, :meth:`LiveRuntime.snapshot`); bus health from the OS is
:mod:`canwatch.live.bus_health`, recordings :class:`canwatch.record.RecordingControl`.

Why one long module: the hot path (sinks, the batches waiting for the tick), the live
clocks and the tick share one order of events (frames in, clocks moved, judged, sent);
the REST and snapshot answers read that same state between two ticks.
"""

from __future__ import annotations

import asyncio
import heapq
import logging
import math
import operator
import secrets
import time
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from canwatch import __version__, protocol
from canwatch.config import Settings
from canwatch.frame import Frame
from canwatch.live.bus_health import BusHealthWatch
from canwatch.live.delta import DeltaBuilder, FramesTick, FrameView, LiveClient, SerializedDelta
from canwatch.live.networktables import NtPublisher
from canwatch.monitor.busload import allow_bulk_counting
from canwatch.monitor.events import Alarm
from canwatch.monitor.factory import build_monitor, monitor_warnings
from canwatch.monitor.monitor import Monitor
from canwatch.monitor.state import BusState, DeviceState, IdStats
from canwatch.pipeline import Pipeline
from canwatch.record import RecordingControl
from canwatch.report import bus_dict, device_dict, frame_row, load_history, missing_devices
from canwatch.sources.base import FrameSink, FrameSource, SourceStatus
from canwatch.sources.supervisor import SourceSupervisor
from canwatch.text import printable

logger = logging.getLogger(__name__)

#: live frames waiting for the tick past which a batch is processed at once (a tick
#: late by seconds, or a ticker that fails): the wait stays bounded
PENDING_FRAMES = 20_000
FRAMES_INTERVAL = 0.1  # frames messages (cansniffer view): at most 10 per second per client
SNAPSHOT_EVENTS = 200  # newest events in a snapshot
_SNAPSHOT_HEAD = '{"type":"snapshot","seq":'
NON_LIVE_KINDS = frozenset({"replay", "demo"})  # sources that carry their own clock


_TIMESTAMP = operator.attrgetter("timestamp")


def merge_in_time(batches: Sequence[Sequence[Frame]]) -> list[Frame]:
    """The frames of several live batches (one per bus and reading) as one list in
    timestamp order, each batch's own order kept.

    The monitor reads frames in time order across buses: one bus's frames of the last
    100 ms put ahead of another's make that other bus look silent at the first one's
    time (a false ``bus_heartbeat_lost`` and its restore, five a second on a two-bus
    robot). A stable sort is that merge when every batch's stamps run forward (the
    kernel stamps a socket's frames in arrival order); a batch that steps back (the
    wall clock set back) is merged as it is instead, never reordered within itself.
    """
    merged = [f for batch in batches for f in batch]
    stamps = [list(map(_TIMESTAMP, batch)) for batch in batches]
    if all(s == sorted(s) for s in stamps):
        merged.sort(key=_TIMESTAMP)
        return merged
    return list(heapq.merge(*batches, key=_TIMESTAMP))


def is_live_source(source: FrameSource) -> bool:
    """A live bus has no clock of its own between frames; replay and demo do."""
    return source.kind not in NON_LIVE_KINDS


class LiveRuntime:
    """Owns the monitor, the pipeline, the sources, the recorder and the live clients."""

    def __init__(
        self, settings: Settings, sources: Sequence[FrameSource], monitor: Monitor | None = None
    ) -> None:
        """Raises :class:`~canwatch.monitor.factory.MonitorConfigError` (via
        :func:`build_monitor`) when no monitor is given and an input file is bad."""
        self.settings = settings
        if settings.lean:
            # exact bit counts frame by frame: numpy is never imported (BENCHMARKS.md)
            allow_bulk_counting(False)
        self.monitor = (
            monitor if monitor is not None else build_monitor(settings, settings.event_history)
        )
        # live, only the latest heartbeat of each bus is shown (exports of recordings
        # build their own monitor): keep no sample history
        self.monitor.heartbeats.keep_samples = False
        for warning in monitor_warnings(self.monitor):
            logger.warning("%s", printable(warning))
        self.spec = self.monitor.spec
        self.pipeline = Pipeline(self.monitor)
        self.sources = list(sources)
        self.ring: deque[Frame] = deque(maxlen=settings.frame_ring)
        self.ring_total = 0  # frames that went through the ring (held + let go)
        self.recording = RecordingControl(settings.record_dir, self.monitor, self.log_now)
        self.recordings = self.recording.store
        self.clients: set[LiveClient] = set()
        self.tick_count = 0
        self.started_wall = time.time()
        self.started_mono = time.monotonic()
        self.version = __version__
        # random per start: a dashboard that reconnects can tell a restarted server
        self.instance = secrets.token_hex(8)
        # called on the first failure of a source (live ones are then reconnected)
        self.on_source_failed: Callable[[FrameSource, BaseException], None] | None = None
        self._live_clock: dict[str, tuple[float, float]] = {}  # bus -> (last t, arrival mono)
        self._bus_source: dict[str, FrameSource] = {}  # who delivers each bus
        self._tasks: dict[FrameSource, asyncio.Task[None]] = {}
        # live buses whose queued frames the tick takes before it judges (SocketCAN)
        self._takers: list[tuple[Callable[[], Sequence[Frame]], FrameSink]] = []
        # live batches waiting for the tick (source, frames, monotonic arrival)
        self._pending: list[tuple[FrameSource, Sequence[Frame], float]] = []
        self._pending_frames = 0
        self._ticker: asyncio.Task[None] | None = None
        self._frames_every = max(1, math.ceil(settings.delta_hz * FRAMES_INTERVAL - 1e-9))
        self._running = False
        self._snapshot_cache: tuple[int, str] | None = None  # (tick, JSON after the seq)
        self.snapshot_builds = 0
        self.health = BusHealthWatch(settings, self.sources, self.monitor)
        self.delta = DeltaBuilder(self, self.health, settings.delta_hz)
        target = settings.nt_target()
        self.nt: NtPublisher | None = (
            NtPublisher(
                target,
                self.monitor,
                bus_state=self.bus_state,
                log_now=self.log_now,
                events=settings.nt_events,
            )
            if target is not None
            else None
        )

    # ------------------------------------------------------------ lifecycle
    async def start(self) -> None:
        if self._running:
            return
        self._running = True
        self.started_wall = time.time()
        self.started_mono = time.monotonic()
        if self.settings.record:
            # `serve --record DIR`: a failure to open is a failed recording, not a
            # failed server (the alarm tells the pit crew)
            try:
                self.recording.start()
            except Exception as exc:
                self.recording.failed(None, str(exc))
        for source in self.sources:
            self._tasks[source] = asyncio.create_task(
                self._run_source(source), name=f"source:{source.name}"
            )
        self._ticker = asyncio.create_task(self._tick_loop(), name="live-ticker")
        self.health.start()
        if self.nt is not None:
            self.nt.start()

    async def stop(self) -> None:
        """Close sources, flush the recording. Safe to call twice."""
        self._running = False
        tasks = [t for t in [self._ticker, *self._tasks.values()] if t is not None]
        for task in tasks:
            task.cancel()
        if tasks:
            await asyncio.gather(*tasks, return_exceptions=True)
        await self.health.stop()
        if self.nt is not None:
            self.nt.stop()
        self._ticker = None
        self._tasks.clear()
        for source in self.sources:
            source.close()
            if source.status in (
                SourceStatus.ACTIVE,
                SourceStatus.CONNECTING,
                SourceStatus.WAITING,
            ):
                source.set_status(SourceStatus.STOPPED)
        self._flush_pending()  # nothing received is lost: into the monitor and the recording
        self.recordings.stop()

    @property
    def sources_done(self) -> bool:
        """Every source ended (replay finished, or failed)."""
        return all(t.done() for t in self._tasks.values())

    # ------------------------------------------------------------ hot path
    def _sink_for(self, source: FrameSource) -> FrameSink:
        """The sink a source's batches go to.

        A replay or the demo is processed batch by batch as it comes. A live source's
        batches wait for the next tick, which takes every bus's queued frames too and
        processes all of them as ONE batch before it judges (:meth:`_flush_pending`):
        nothing is judged later in log time (timing runs on frame timestamps, and the
        tick is when anything is judged or sent), but the monitor's per-batch cost, a
        few hundred microseconds on a cold core beside a robot program, is paid 10 times
        a second instead of once per reader wake-up and bus (BENCHMARKS.md, footprint).
        Without a running ticker (a test driving the runtime), or once PENDING_FRAMES
        wait, a live batch is processed at once."""
        if not is_live_source(source):
            process = self._process

            def sink(batch: Sequence[Frame]) -> None:
                process(batch)
                for bus in {f.bus for f in batch}:
                    self._bus_source.setdefault(bus, source)

            return sink
        pending = self._pending
        monotonic = time.monotonic

        def live_sink(batch: Sequence[Frame]) -> None:
            if not batch:
                return
            pending.append((source, batch, monotonic()))
            self._pending_frames += len(batch)
            if self._ticker is None or self._pending_frames >= PENDING_FRAMES:
                self._flush_pending()

        return live_sink

    def _process(self, batch: Sequence[Frame]) -> None:
        """One batch through the pipeline, the raw-frame ring and the recorder."""
        self.pipeline.feed(batch)
        self.ring.extend(batch)
        self.ring_total += len(batch)
        if self.recordings.active is not None:
            self.recordings.write(batch)

    def _flush_pending(self) -> None:
        """Process every live batch waiting, as one batch in time order (see
        :func:`merge_in_time`), then move the live clocks."""
        pending = self._pending
        if not pending:
            return
        waiting = pending[:]
        pending.clear()
        self._pending_frames = 0
        self._process(
            waiting[0][1] if len(waiting) == 1 else merge_in_time([b for _, b, _ in waiting])
        )
        clock = self._live_clock
        bus_source = self._bus_source
        for source, batch, arrived in waiting:
            for bus, t in {f.bus: f.timestamp for f in batch}.items():
                clock[bus] = (t, arrived)
                if bus not in bus_source:
                    bus_source[bus] = source

    async def _run_source(self, source: FrameSource) -> None:
        if is_live_source(source):
            # a live bus that fails (adapter unplugged, server gone) is reconnected with
            # backoff; see canwatch.sources.supervisor
            sink = self._sink_for(source)
            take = getattr(source, "take_queued", None)
            if take is not None:
                self._takers.append((take, sink))
            supervisor = SourceSupervisor(source, sink, self._source_lost, self._source_restored)
            await supervisor.run()
            return
        try:
            await source.run(self._sink_for(source))
        except asyncio.CancelledError:
            raise
        except Exception as exc:
            # FrameSource.run already set status=error with last_error. A replay or the
            # demo is not rerun (it would repeat the same frames); the others go on.
            logger.warning("source %s failed: %s", source.name, source.stats.last_error)
            self._source_failed(source, exc)

    def _source_bus(self, source: FrameSource) -> str:
        """The bus an event about ``source`` is filed under."""
        buses = sorted(b for b, s in self._bus_source.items() if s is source)
        if buses:
            return buses[0]
        spec = getattr(source, "spec", None)  # a live bus knows its bus name before frames
        name = getattr(spec, "name", None)
        return name if isinstance(name, str) and name else source.name

    def _source_lost(self, source: FrameSource, exc: BaseException) -> None:
        """A live source failed (first failure, not every retry): alarm until it is back."""
        self._flush_pending()  # the frames before it first
        t = self.log_now() or 0.0
        bus = self._source_bus(source)
        message = (
            f"Source {source.name} ({source.kind}) lost: {source.stats.last_error or exc}; "
            "reconnecting"
        )
        self.monitor.events.emit(t, bus, "source_lost", "critical", message, source=source.name)
        key = f"source_lost:{source.name}"
        self.monitor.alarms.raise_alarm(
            Alarm(key, "source_lost", "critical", t, bus, message, None, None)
        )
        if self.on_source_failed is not None:
            self.on_source_failed(source, exc)

    def _source_restored(self, source: FrameSource, down_s: float) -> None:
        self._flush_pending()  # the frames before it first
        self.monitor.alarms.clear(f"source_lost:{source.name}")
        self.monitor.events.emit(
            self.log_now() or 0.0,
            self._source_bus(source),
            "source_restored",
            "info",
            f"Source {source.name} ({source.kind}) back after {down_s:.1f} s",
            source=source.name,
            down_s=round(down_s, 3),
        )

    def _source_failed(self, source: FrameSource, exc: BaseException) -> None:
        self._flush_pending()  # the frames before it first
        bus = self._source_bus(source)
        self.monitor.events.emit(
            self.log_now() or 0.0,
            bus,
            "source_failed",
            "critical",
            f"Source {source.name} ({source.kind}) failed: {source.stats.last_error or exc}",
            source=source.name,
        )
        if self.on_source_failed is not None:
            self.on_source_failed(source, exc)

    # ------------------------------------------------------------ clocks
    def bus_now(self, name: str) -> float:
        """Log time now on one bus (see the module docstring for live buses)."""
        clock = self._live_clock.get(name)
        if clock is not None:
            last_t, arrived = clock
            return last_t + (time.monotonic() - arrived)
        bus = self.monitor.buses.get(name)
        return bus.now if bus is not None and bus.first_t is not None else 0.0

    def wall_clock(self, name: str) -> float | None:
        """The host's clock for a live bus (the calendar to check the controller's date
        against); None for a replay or the demo, which carry their own."""
        return time.time() if name in self._live_clock else None

    def log_now(self) -> float | None:
        names = [b.name for b in self.monitor.buses.values() if b.first_t is not None]
        return max(self.bus_now(n) for n in names) if names else None

    def _advance_clocks(self) -> None:
        monitor = self.monitor
        for name in list(monitor.buses):
            if name in self._live_clock:
                monitor.advance(name, self.bus_now(name))
            else:
                monitor.advance(name)

    # ------------------------------------------------------------ ticker
    async def _tick_loop(self) -> None:
        interval = 1.0 / self.settings.delta_hz
        next_at = time.monotonic()
        while True:
            next_at += interval
            delay = next_at - time.monotonic()
            if delay < 0:  # fell behind (a long snapshot, a slow disk): no burst of ticks
                next_at = time.monotonic()
                delay = 0.0
            await asyncio.sleep(delay)
            try:
                self.tick()
            except Exception:
                logger.exception("live tick failed")

    def tick(self) -> SerializedDelta:
        """One tick: advance clocks, flush the recorder, build and fan out one delta."""
        for take, sink in self._takers:
            # every frame up to now, judged now; the readers then wake only when the bus
            # is busy (sources/socketcan.py)
            batch = take()
            if batch:
                sink(batch)
        self._flush_pending()
        now = time.monotonic()
        self._advance_clocks()
        self.recordings.tick()
        self.tick_count += 1
        delta = self.delta.build(now)
        frames: FramesTick | None = None
        # every k-th tick, k = ceil(delta_hz / 10): the ticker's schedule is drift-free,
        # so this is at most 10 frames messages per second without jitter skipping ticks
        if self.tick_count % self._frames_every == 0:
            frames = self.delta.collect_frames(any(c.view is not None for c in self.clients))
        for client in list(self.clients):
            client.on_tick(delta, frames)
        if self.nt is not None:
            try:
                self.nt.tick()
            except Exception:  # the driver dashboard's feed never stops the live view
                logger.exception("NetworkTables publishing failed")
        return delta

    # ------------------------------------------------------------ views (REST + snapshot)
    def bus_state(self, bus: BusState) -> str:
        source = self._bus_source.get(bus.name)
        if source is not None and source.status in (SourceStatus.ERROR, SourceStatus.CONNECTING):
            # the adapter is gone (or being reconnected): the last state is no longer known
            return "unknown"
        return bus.state

    def bus_wire(self, bus: BusState) -> dict[str, Any]:
        """The wire ``Bus``: the controller as the OS reports it where it does."""
        name = bus.name
        return bus_dict(
            bus,
            self.bus_state(bus),
            self.health.get(name),
            self.monitor.settings.bus_load_threshold,
            self.health.controller(name),
        )

    def bus_history(self, name: str | None = None) -> list[dict[str, Any]]:
        """``GET /api/buses/history``: the kept load windows of each bus (or one)."""
        return [
            load_history(b)
            for n, b in sorted(self.monitor.buses.items())
            if name is None or n == name
        ]

    def clocks(self) -> dict[str, float]:
        """Log time now of each bus that has had a frame, to the microsecond."""
        return {
            n: round(self.bus_now(n), 6)
            for n, b in self.monitor.buses.items()
            if b.first_t is not None
        }

    def source_dicts(self) -> list[dict[str, Any]]:
        return [s.describe() for s in self.sources]

    def bus_dicts(self) -> list[dict[str, Any]]:
        buses = self.monitor.buses
        health = self.health
        out = [self.bus_wire(b) for b in buses.values()]
        out.extend(health.unheard_bus(n) for n in health.targets if n not in buses)
        return sorted(out, key=lambda b: str(b["name"]))

    def device_dicts(self) -> list[dict[str, Any]]:
        heard = sorted(
            self.monitor.devices.values(),
            key=lambda d: (d.bus, d.device_type, d.manufacturer, d.device_number),
        )
        out = [device_dict(self.monitor, d, live=True) for d in heard]
        out.extend(missing_devices(self.monitor))
        return out

    def device_by_key(self, key: str) -> dict[str, Any] | None:
        device: DeviceState | None = self.monitor.devices.get(key)
        if device is not None:
            return device_dict(self.monitor, device, live=True)
        for missing in missing_devices(self.monitor):
            if missing["key"] == key:
                return missing
        return None

    def match_dicts(self) -> list[dict[str, Any]]:
        out = []
        for name in sorted(self.monitor.matches):
            live = self.monitor.matches[name].to_live_dict(
                self.spec, self.bus_now(name), self.wall_clock(name)
            )
            if live is not None:
                live["match_min_voltage"] = self.monitor.match_log.current_min_voltage
                out.append(live)
        return out

    def match_reports(self) -> list[dict[str, Any]]:
        """Every match since start-up (the current one live), oldest first."""
        from canwatch.match_report import match_reports

        return match_reports(self.monitor)

    def device_health(self) -> list[dict[str, Any]]:
        """Firmware, resets and fault chips of every device with something to say."""
        from canwatch.report import device_health

        return device_health(self.monitor)

    def alarm_dicts(self) -> list[dict[str, Any]]:
        return [a.to_dict() for a in self.monitor.alarms.ordered()]

    def snapshot(self, seq: int) -> protocol.Snapshot:
        history = self.monitor.events
        held = history.events
        events = [held[i] for i in range(max(0, len(held) - SNAPSHOT_EVENTS), len(held))]
        return protocol.Snapshot.model_validate(
            {
                "seq": seq,
                "t": self.log_now(),
                "sources": self.source_dicts(),
                "buses": self.bus_dicts(),
                "devices": self.delta.broadcast_devices(),
                "match": self.match_dicts(),
                "alarms": self.alarm_dicts(),
                "events": [e.to_dict() for e in events],
                "clocks": self.clocks(),
                "events_held": len(held),
                "events_dropped": history.dropped,
            }
        )

    def snapshot_text(self, seq: int) -> str:
        """The snapshot as JSON, built (and validated) at most once per tick for all
        clients: every client that asks in one tick gets the same text with its own
        ``seq`` spliced in, so a resync costs bytes, not a rebuild (issue 14: 40 clients
        asking 45 times a second took the server from 10 % to 89 % of a core)."""
        cached = self._snapshot_cache
        if cached is None or cached[0] != self.tick_count:
            text = self.snapshot(0).model_dump_json()
            assert text.startswith(_SNAPSHOT_HEAD + "0,"), text[:40]
            cached = self._snapshot_cache = (self.tick_count, text[len(_SNAPSHOT_HEAD) + 1 :])
            self.snapshot_builds += 1
        return f"{_SNAPSHOT_HEAD}{seq}{cached[1]}"

    def history_bounds(self) -> tuple[protocol.HistoryBound, protocol.HistoryBound]:
        """(events, frame ring): what each holds, its limit, what it let go."""
        history = self.monitor.events
        events = protocol.HistoryBound(
            held=len(history.events),
            limit=history.maxlen if history.maxlen is not None else len(history.events),
            dropped=history.dropped,
        )
        ring = protocol.HistoryBound(
            held=len(self.ring),
            limit=self.ring.maxlen or len(self.ring),
            dropped=max(0, self.ring_total - len(self.ring)),
        )
        return events, ring

    def hello(self) -> protocol.Hello:
        return protocol.Hello(
            version=self.version,
            spec_revision=self.spec.revision,
            delta_hz=self.settings.delta_hz,
            instance=self.instance,
        )

    def frame_rows(self, view: FrameView, changed: FramesTick | None) -> list[dict[str, Any]]:
        """Rows of ``view``: all of them (``changed`` None) or those changed this tick."""
        if changed is None:
            return [frame_row(bus, s) for bus, s in self._view_ids(view)]
        if view.device_key is not None:
            return [
                frame_row(bus, s)
                for bus, s in changed.changed
                if s.target is not None and s.target.key == view.device_key
            ]
        return [frame_row(bus, s) for bus, s in changed.changed if bus == view.bus]

    def _view_ids(self, view: FrameView) -> Iterable[tuple[str, IdStats]]:
        if view.device_key is not None:
            device = self.monitor.devices.get(view.device_key)
            if device is not None:
                for _, stats in sorted(device.apis.items()):
                    yield device.bus, stats
            return
        bus = self.monitor.buses.get(view.bus or "")
        if bus is not None:
            for ids in (bus.std_ids, bus.ids):
                for _, stats in sorted(ids.items()):
                    yield bus.name, stats

    def recent_frames(self, bus: str | None, arb_id: int | None, limit: int) -> list[Frame]:
        """Newest ``limit`` frames of the ring matching the filters, oldest first."""
        out: list[Frame] = []
        for frame in reversed(self.ring):
            if bus is not None and frame.bus != bus:
                continue
            if arb_id is not None and frame.arbitration_id != arb_id:
                continue
            out.append(frame)
            if len(out) >= limit:
                break
        out.reverse()
        return out
