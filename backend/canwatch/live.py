"""The live server's engine: sources -> pipeline -> monitor, and one delta per tick.

Hot path: every source's ``run(sink)`` is an asyncio task; the sink only processes
(monitor, raw-frame ring, recorder). No message is built per frame. A ticker at
``delta_hz`` then builds ONE delta from the monitor's dirty flags, serializes it once
and offers the same text to every WebSocket client; each client has its own bounded
queue and sender (``canwatch.api.ws``), so a slow client costs the ticker one failed
``put_nowait``, never a wait.

Clocks: the monitor judges silences on log time only. A replayed log or the demo
carries its own time in the frames (``monitor.advance(bus)``). A live bus must also
notice silence while nothing arrives, so its clock is the last frame's timestamp plus
the monotonic time since that frame arrived: a robot that loses power still raises
``device_offline`` and ``heartbeat_lost`` on time, in the adapter's time base.

Bandwidth: a device whose only change is its counters (frames, last_seen, rates) is
sent at most once a second; a status change goes out on the next tick. Buses, the
match and sources follow the same rule, so ~40 devices at 3,000 frames/s cost a
client a few KB/s instead of the raw frame rate. A device already broadcast goes out
as a patch (only the fields that changed since its previous broadcast, see
:func:`device_patch`), and its counters-only sends fall in one fixed tick of each
second (a hash of its key), so a 320-device robot is not one huge delta per second.
A snapshot carries each device as last broadcast, so every client's state is the
broadcast state and a patch applies to all of them (docs/protocol.md).

Bus health: on Linux the kernel keeps each SocketCAN controller's state (error-active,
warning, passive, bus-off) and error counters, which frames alone never show. The
runtime polls them once a second for every ``socketcan:`` bus (plus the buses listed
in ``bus_health_extra``) through :class:`~canwatch.sources.netlink.BusHealthPoller`,
puts them on each bus as ``health`` and turns changes into ``bus_health_*`` events and
alarms. A bus that is polled but has sent no frame yet (a bus-off bus, a robot that is
off) is listed anyway, with zero frames, so its health can be seen.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
import zlib
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

from canwatch import __version__
from canwatch.api import schemas
from canwatch.config import Settings
from canwatch.frame import Frame
from canwatch.monitor.events import Alarm, Severity
from canwatch.monitor.monitor import Monitor
from canwatch.monitor.state import BusState, DeviceState, IdStats
from canwatch.pipeline import Pipeline
from canwatch.record import Recorder, RecordingStore
from canwatch.report import device_dict, missing_devices
from canwatch.sources.base import FrameSink, FrameSource, SourceStatus
from canwatch.sources.netlink import BusHealth as OsBusHealth
from canwatch.sources.netlink import BusHealthChange, BusHealthPoller, CanState
from canwatch.sources.supervisor import SourceSupervisor

logger = logging.getLogger(__name__)

COUNTER_INTERVAL = 1.0  # counters-only updates of one object: at most once per second
FRAMES_INTERVAL = 0.1  # frames messages (cansniffer view): at most 10 per second per client
SNAPSHOT_EVENTS = 200  # newest events in a snapshot
MAX_DELTA_EVENTS = 1000  # an event storm in one tick: the rest are in the history (REST)
NON_LIVE_KINDS = frozenset({"replay", "demo"})  # sources that carry their own clock
#: Repeats of one counter event (TX full every second on a sick bus) fold into one
#: event within this many seconds, with ``count`` and the summed ``delta``.
HEALTH_FOLD_S = 10.0

#: Kernel state -> wire state. SLEEPING (a low-power mode) takes no part in the bus.
HEALTH_STATES: dict[CanState, str] = {
    CanState.ERROR_ACTIVE: "error-active",
    CanState.ERROR_WARNING: "error-warning",
    CanState.ERROR_PASSIVE: "error-passive",
    CanState.BUS_OFF: "bus-off",
    CanState.STOPPED: "stopped",
    CanState.SLEEPING: "stopped",
    CanState.UNKNOWN: "unknown",
}
#: netlink change kind -> event kind (state changes split into state / recovered).
_HEALTH_EVENT_KINDS: dict[str, str] = {
    "bus_off": "bus_health_bus_off",
    "error_passive": "bus_health_error_passive",
    "rx_overrun": "bus_health_rx_overrun",
    "rx_dropped": "bus_health_rx_dropped",
    "tx_full": "bus_health_tx_full",
}


# ---------------------------------------------------------------- plain-data views
def health_dict(
    interface: str, reading: OsBusHealth | None, error: str | None, polled_at: float
) -> dict[str, Any]:
    """The wire ``BusHealth`` of one bus: the last good reading, and whether the latest
    poll failed (then ``state`` is unknown and the counters are the last known)."""
    r = reading
    return {
        "interface": interface,
        "status": "ok" if error is None else "error",
        "error": error,
        "polled_at": polled_at,
        "state": HEALTH_STATES[r.state] if r is not None and error is None else "unknown",
        "driver_station": (
            {
                "bus_off": r.bus_off,
                "tx_full": r.tx_full,
                "receive": r.receive_errors,
                "transmit": r.transmit_errors,
            }
            if r is not None
            else None
        ),
        "tec": r.tx_error_counter if r else None,
        "rec": r.rx_error_counter if r else None,
        "restarts": r.restarts if r else None,
        "rx_dropped": r.rx_dropped if r else None,
        "rx_overruns": r.rx_overruns if r else None,
        "bus_errors": r.bus_errors if r else None,
        "error_warning": r.error_warning_count if r else None,
        "error_passive": r.error_passive_count if r else None,
        "up": r.up if r else None,
        "bitrate": r.bitrate if r else None,
        "restart_ms": r.restart_ms if r else None,
    }


def bus_dict(
    bus: BusState, state: str | None = None, health: dict[str, Any] | None = None
) -> dict[str, Any]:
    load = bus.load
    return {
        "name": bus.name,
        "frames": bus.frames,
        "error_frames": bus.error_frames,
        "frames_per_s": float(load.frames_per_s),
        "utilization": round(load.utilization, 4),
        "utilization_peak": round(load.peak, 4),
        "bitrate": load.nominal_bitrate,
        "errors": dict(bus.errors),
        "state": state or bus.state,
        "health": health,
    }


def frame_row(bus: str, stats: IdStats) -> dict[str, Any]:
    period = stats.median_period()
    return {
        "bus": bus,
        "id": stats.arbitration_id,
        "extended": stats.is_extended,
        "dlc": len(stats.last_data),
        "data": stats.last_data.hex(),
        "changed": stats.changed_bytes(),
        "period_ms": round(period * 1000.0, 3) if period else None,
        "count": stats.frames,
        "last_t": stats.last_t,
        "error": stats.is_error,
        "fd": stats.is_fd,
    }


class Unpatchable(Exception):
    """A change a patch cannot say (an api gone): the device goes out in full."""


#: Api fields merged name by name in a patch (null: the name is gone).
_API_MAPS = ("signals", "units")


def _same(a: object, b: object) -> bool:
    # type too: 1 == 1.0 == True in Python, but not on the wire
    return type(a) is type(b) and a == b


def map_patch(previous: dict[str, Any], current: dict[str, Any]) -> dict[str, Any]:
    """Names whose value changed or is new, with the value; names gone, with None."""
    out = {k: v for k, v in current.items() if k not in previous or not _same(previous[k], v)}
    for gone in previous.keys() - current.keys():
        out[gone] = None
    return out


def api_patch(previous: dict[str, Any], current: dict[str, Any]) -> dict[str, Any] | None:
    """``{api_id, ...changed fields}``; ``signals``/``units`` only the changed names."""
    out: dict[str, Any] = {"api_id": current["api_id"]}
    for name, value in current.items():
        if name in _API_MAPS:
            changed = map_patch(previous.get(name) or {}, value)
            if changed:
                out[name] = changed
        elif name not in previous or not _same(previous[name], value):
            out[name] = value
    return out if len(out) > 1 else None


def device_patch(previous: dict[str, Any], current: dict[str, Any]) -> dict[str, Any] | None:
    """The fields of the wire ``Device`` ``current`` that differ from ``previous`` (the
    device as last broadcast), with their current values; None when nothing differs.

    ``apis`` lists the changed apis only, each as :func:`api_patch`, a new api in full.
    Raises :class:`Unpatchable` when an api disappeared (the monitor never drops one;
    the full entry would say it anyway).
    """
    out: dict[str, Any] = {"key": current["key"]}
    for name, value in current.items():
        if name == "apis":
            before = {a["api_id"]: a for a in previous.get("apis", ())}
            if before.keys() - {a["api_id"] for a in value}:
                raise Unpatchable(current["key"])
            apis = []
            for api in value:
                old = before.get(api["api_id"])
                if old is None:
                    apis.append(api)  # new: every field
                elif (changed := api_patch(old, api)) is not None:
                    apis.append(changed)
            if apis:
                out["apis"] = apis
        elif name not in previous or not _same(previous[name], value):
            out[name] = value
    return out if len(out) > 1 else None


@dataclass(slots=True)
class _SentDevice:
    """A device as last broadcast: the patch base, and what the next snapshot shows."""

    status: str
    tick: int  # the tick of that broadcast
    slot: int  # the tick of each second its counters-only updates go out in
    wire: dict[str, Any]


#: What names a cansniffer row (frontend frameKey): always in a row patch.
FRAME_ROW_KEY = ("bus", "id", "extended")


def frame_row_patch(previous: dict[str, Any], current: dict[str, Any]) -> dict[str, Any] | None:
    """``current`` as a patch over ``previous`` (the row as last sent to this client):
    the row's key plus the fields that differ; None when nothing differs."""
    out = {k: current[k] for k in FRAME_ROW_KEY}
    for name, value in current.items():
        if name not in out and (name not in previous or not _same(previous[name], value)):
            out[name] = value
    return out if len(out) > len(FRAME_ROW_KEY) else None


def raw_frame_dict(frame: Frame) -> dict[str, Any]:
    return {
        "t": frame.timestamp,
        "bus": frame.bus,
        "id": frame.arbitration_id,
        "extended": frame.is_extended,
        "dlc": frame.dlc,
        "data": frame.data.hex(),
        "error": frame.is_error,
        "remote": frame.is_remote,
        "fd": frame.is_fd,
        "brs": frame.bitrate_switch,
    }


def is_live_source(source: FrameSource) -> bool:
    """A live bus has no clock of its own between frames; replay and demo do."""
    return source.kind not in NON_LIVE_KINDS


def health_targets(settings: Settings, sources: Iterable[FrameSource]) -> dict[str, str]:
    """Bus name -> Linux interface to poll: every ``socketcan:`` bus (its channel is
    the interface), then ``bus_health_extra``. Empty when ``bus_health`` is off."""
    if not settings.bus_health:
        return {}
    out: dict[str, str] = {}
    for source in sources:
        spec = getattr(source, "spec", None)  # canwatch.sources.bus.BusSpec
        if getattr(spec, "interface", None) == "socketcan":
            name, channel = getattr(spec, "name", ""), getattr(spec, "channel", "")
            if isinstance(name, str) and isinstance(channel, str) and name and channel:
                out[name] = channel
    out.update(settings.bus_health_extra_map())
    return out


# ---------------------------------------------------------------- what clients receive
@dataclass(frozen=True, slots=True)
class SerializedDelta:
    """One tick's delta, serialized once; each client splices in its own ``seq``."""

    tick: int
    head: str  # '{"type":"delta","seq":'
    body: str  # ',"t":...}'

    def text(self, seq: int) -> str:
        return f"{self.head}{seq}{self.body}"


@dataclass(frozen=True, slots=True)
class FrameView:
    """A client's cansniffer subscription: every id of a bus, or the ids of one device."""

    bus: str | None = None
    device_key: str | None = None

    def as_dict(self) -> dict[str, str]:
        out: dict[str, str] = {}
        if self.bus is not None:
            out["bus"] = self.bus
        if self.device_key is not None:
            out["device_key"] = self.device_key
        return out


@dataclass(slots=True)
class FramesTick:
    """The ids whose frames changed since the previous frames tick (all subscribers)."""

    changed: list[tuple[str, IdStats]] = field(default_factory=list)


class LiveClient(Protocol):
    """What the runtime needs from a connected client (implemented by the WS layer)."""

    view: FrameView | None

    def on_tick(self, delta: SerializedDelta, frames: FramesTick | None) -> None:
        """Queue this tick's messages; must never wait."""


_DELTA_HEAD = '{"type":"delta","seq":'


class LiveRuntime:
    """Owns the monitor, the pipeline, the sources, the recorder and the live clients."""

    def __init__(
        self, settings: Settings, sources: Sequence[FrameSource], monitor: Monitor | None = None
    ) -> None:
        self.settings = settings
        self.monitor = monitor if monitor is not None else build_monitor(settings)
        self.spec = self.monitor.spec
        self.pipeline = Pipeline(self.monitor)
        self.sources = list(sources)
        self.ring: deque[Frame] = deque(maxlen=settings.frame_ring)
        self.recordings = RecordingStore(settings.record_dir, on_failure=self.recording_failed)
        self.clients: set[LiveClient] = set()
        self.tick_count = 0
        self.started_wall = time.time()
        self.started_mono = time.monotonic()
        self.version = __version__
        # called on the first failure of a source (live ones are then reconnected)
        self.on_source_failed: Callable[[FrameSource, BaseException], None] | None = None
        self._live_clock: dict[str, tuple[float, float]] = {}  # bus -> (last t, arrival mono)
        self._bus_source: dict[str, FrameSource] = {}  # who delivers each bus
        self._tasks: dict[FrameSource, asyncio.Task[None]] = {}
        self._ticker: asyncio.Task[None] | None = None
        self._sent_devices: dict[str, _SentDevice] = {}
        # counters-only device sends: each device in its own slot of the ticks of one
        # COUNTER_INTERVAL, counted in ticks (the ticker's schedule is drift-free; a
        # late tick must not push a device's send to the next second)
        self._counter_slots = max(1, math.ceil(settings.delta_hz * COUNTER_INTERVAL - 1e-9))
        # (state, health state) sent, mono time sent, frames sent
        self._sent_buses: dict[str, tuple[tuple[str, Any], float, int]] = {}
        self._sent_match: dict[str, tuple[Any, float]] = {}
        self._sent_sources: tuple[Any, ...] | None = None
        self._sources_sent_at = -math.inf
        self._alarms_version = self.monitor.alarms.version
        self._frames_every = max(1, math.ceil(settings.delta_hz * FRAMES_INTERVAL - 1e-9))
        self._running = False
        # bus health from the OS (see the module docstring): bus -> interface polled
        self.health_targets = health_targets(settings, self.sources)
        self._iface_bus: dict[str, str] = {}
        for bus_name, iface in self.health_targets.items():
            self._iface_bus.setdefault(iface, bus_name)
        self.health_poller: BusHealthPoller | None = None
        if self.health_targets:
            self.health_poller = BusHealthPoller(
                list(self.health_targets.values()),
                interval=settings.bus_health_interval,
                timeout=settings.bus_health_timeout,
                ip=settings.bus_health_ip,
            )
        self._health: dict[str, dict[str, Any]] = {}  # bus -> wire BusHealth
        self._health_dirty: set[str] = set()  # buses whose health changed since sent
        self._health_seen: dict[str, OsBusHealth] = {}  # last good reading handled
        self._health_task: asyncio.Task[None] | None = None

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
                self.start_recording()
            except Exception as exc:
                self.recording_failed(None, str(exc))
        for source in self.sources:
            self._tasks[source] = asyncio.create_task(
                self._run_source(source), name=f"source:{source.name}"
            )
        self._ticker = asyncio.create_task(self._tick_loop(), name="live-ticker")
        if self.health_poller is not None:
            self._health_task = asyncio.create_task(
                self._run_health(self.health_poller), name="bus-health"
            )

    async def stop(self) -> None:
        """Close sources, flush the recording. Safe to call twice."""
        self._running = False
        tasks = [
            t for t in [self._ticker, self._health_task, *self._tasks.values()] if t is not None
        ]
        for task in tasks:
            task.cancel()
        if tasks:
            await asyncio.gather(*tasks, return_exceptions=True)
        self._ticker = None
        self._health_task = None
        self._tasks.clear()
        for source in self.sources:
            source.close()
            if source.status in (
                SourceStatus.ACTIVE,
                SourceStatus.CONNECTING,
                SourceStatus.WAITING,
            ):
                source.set_status(SourceStatus.STOPPED)
        self.recordings.stop()

    @property
    def sources_done(self) -> bool:
        """Every source ended (replay finished, or failed)."""
        return all(t.done() for t in self._tasks.values())

    # ------------------------------------------------------------ hot path
    def _sink_for(self, source: FrameSource) -> FrameSink:
        pipeline_feed = self.pipeline.feed
        ring_extend = self.ring.extend
        recordings = self.recordings
        bus_source = self._bus_source
        live = is_live_source(source)
        clock = self._live_clock
        monotonic = time.monotonic

        def sink(batch: Sequence[Frame]) -> None:
            pipeline_feed(batch)
            ring_extend(batch)
            if recordings.active is not None:
                recordings.write(batch)
            if live:
                arrived = monotonic()
                for bus, t in {f.bus: f.timestamp for f in batch}.items():
                    clock[bus] = (t, arrived)
                    if bus not in bus_source:
                        bus_source[bus] = source
            else:
                for bus in {f.bus for f in batch}:
                    bus_source.setdefault(bus, source)

        return sink

    async def _run_source(self, source: FrameSource) -> None:
        if is_live_source(source):
            # a live bus that fails (adapter unplugged, server gone) is reconnected with
            # backoff; see canwatch.sources.supervisor
            supervisor = SourceSupervisor(
                source, self._sink_for(source), self._source_lost, self._source_restored
            )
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

    # ------------------------------------------------------------ bus health (OS)
    async def _run_health(self, poller: BusHealthPoller) -> None:
        """Poll until cancelled. ``ip`` failures are per-bus statuses inside the poller;
        anything else (a bug) is logged and polling starts again: never a dead server."""
        while True:
            try:
                await poller.run(self.health_changed, self.health_polled)
            except asyncio.CancelledError:
                raise
            except Exception:
                logger.exception("bus health poller failed; restarting it")
                await asyncio.sleep(poller.interval)

    def _health_label(self, bus: str, iface: str) -> str:
        return bus if bus == iface else f"{bus} ({iface})"

    def _health_event(
        self,
        t: float,
        bus: str,
        iface: str,
        kind: str,
        severity: Severity,
        message: str,
        *,
        fold: bool = False,
        alarm_key: str | None = None,
        **fields: Any,
    ) -> None:
        # The netlink messages start with the interface name; say the bus name too.
        if message.startswith(iface):
            message = self._health_label(bus, iface) + message[len(iface) :]
        match = self.monitor.match_context(bus, t)
        text = f"{message}, {match.describe()}" if match else message
        event = self.monitor.events.emit(
            t,
            bus,
            kind,
            severity,
            text,
            None,
            match,
            fold_key=f"{kind}:{bus}" if fold else None,
            fold_window=HEALTH_FOLD_S,
            interface=iface,
            **fields,
        )
        if fold and int(event.fields.get("count", 1)) > 1:
            # folded into an earlier event: keep its delta the total of the repeats
            event.fields["delta"] = int(event.fields.get("delta", 0)) + int(fields.get("delta", 0))
        if alarm_key is not None:
            self.monitor.alarms.raise_alarm(
                Alarm(alarm_key, kind, severity, t, bus, text, None, match)
            )

    def health_changed(self, changes: list[BusHealthChange]) -> None:
        """One poll's changes -> events and alarms (called by the poller).

        Times are the poll's wall clock (``time.time()``): the kernel's counters carry
        no timestamps, and SocketCAN stamps frames with the same wall clock, so these
        events sort among the bus's other events. Only live buses are polled.
        """
        try:
            self._health_changed(changes)
        except Exception:
            logger.exception("bus health events failed")

    def _health_changed(self, changes: list[BusHealthChange]) -> None:
        # a state change to BUS-OFF (ERROR-PASSIVE) already says what the bus-off
        # (error-passive) count's rise in the same poll would say again
        entered = {
            (c.bus, c.current.state)
            for c in changes
            if c.kind == "state_changed" and not c.clears and c.current is not None
        }
        alarms = self.monitor.alarms
        for c in changes:
            bus = self._iface_bus.get(c.bus, c.bus)
            state = c.current.state.value if c.current is not None else None
            if c.kind == "state_changed":
                key = f"bus_health_state:{bus}"
                if c.clears:
                    if alarms.clear(key) is not None:  # only a bad state is recovered from
                        self._health_event(
                            c.t, bus, c.bus, "bus_health_recovered", "info", c.message, state=state
                        )
                else:
                    self._health_event(
                        c.t,
                        bus,
                        c.bus,
                        "bus_health_state",
                        c.severity,
                        c.message,
                        alarm_key=key,
                        state=state,
                        tec=c.current.tx_error_counter if c.current else None,
                        rec=c.current.rx_error_counter if c.current else None,
                    )
            elif c.kind == "unavailable":
                self._health_event(
                    c.t,
                    bus,
                    c.bus,
                    "bus_health_unavailable",
                    "warning",
                    c.message,
                    alarm_key=f"bus_health:{bus}",
                )
            elif c.kind == "available":
                if alarms.clear(f"bus_health:{bus}") is not None:
                    self._health_event(
                        c.t, bus, c.bus, "bus_health_available", "info", c.message, state=state
                    )
            elif c.kind in _HEALTH_EVENT_KINDS:
                if (c.kind == "bus_off" and (c.bus, CanState.BUS_OFF) in entered) or (
                    c.kind == "error_passive" and (c.bus, CanState.ERROR_PASSIVE) in entered
                ):
                    continue
                self._health_event(
                    c.t,
                    bus,
                    c.bus,
                    _HEALTH_EVENT_KINDS[c.kind],
                    c.severity,
                    c.message,
                    fold=True,
                    delta=c.delta,
                    state=state,
                )

    def health_polled(self, t: float) -> None:
        """After every poll: refresh each bus's ``health``, mark what changed."""
        poller = self.health_poller
        if poller is None:
            return
        for bus, iface in self.health_targets.items():
            reading = poller.latest.get(iface)
            error = poller.errors.get(iface)
            if reading is None and error is None:
                continue  # not polled yet
            content = health_dict(iface, reading, error, 0.0)
            previous = self._health.get(bus)
            if previous is None or {**previous, "polled_at": 0.0} != content:
                # polled_at moves only with the content: a delta carries health only
                # when it changed, and REST equals the state rebuilt from deltas
                content["polled_at"] = t
                self._health[bus] = content
                self._health_dirty.add(bus)
            if reading is not None and error is None:
                self._health_restarts(t, bus, iface, reading)

    def _health_restarts(self, t: float, bus: str, iface: str, reading: OsBusHealth) -> None:
        seen = self._health_seen.get(bus)
        self._health_seen[bus] = reading
        delta = reading.restarts - seen.restarts if seen is not None else 0
        if delta > 0:  # a decrease: the interface was recreated, a new baseline
            times = "once" if delta == 1 else f"{delta} times"
            self._health_event(
                t,
                bus,
                iface,
                "bus_health_restart",
                "info",
                f"{iface} controller restarted after bus-off ({times})",
                fold=True,
                delta=delta,
                state=reading.state.value,
            )

    def bus_health(self, name: str) -> dict[str, Any] | None:
        """The wire ``health`` of a bus; None when the OS has nothing for it."""
        return self._health.get(name)

    # ------------------------------------------------------------ clocks
    def bus_now(self, name: str) -> float:
        """Log time now on one bus (see the module docstring for live buses)."""
        clock = self._live_clock.get(name)
        if clock is not None:
            last_t, arrived = clock
            return last_t + (time.monotonic() - arrived)
        bus = self.monitor.buses.get(name)
        return bus.now if bus is not None and bus.first_t is not None else 0.0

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
        now = time.monotonic()
        self._advance_clocks()
        self.recordings.tick()
        self.tick_count += 1
        delta = self.build_delta(now)
        frames: FramesTick | None = None
        # every k-th tick, k = ceil(delta_hz / 10): the ticker's schedule is drift-free,
        # so this is at most 10 frames messages per second without jitter skipping ticks
        if self.tick_count % self._frames_every == 0:
            frames = self._collect_frames()
        for client in list(self.clients):
            client.on_tick(delta, frames)
        return delta

    def build_delta(self, now: float) -> SerializedDelta:
        monitor = self.monitor
        devices, device_patches = self._changed_devices()
        buses = self._changed_buses(now)
        match = self._changed_match(now)
        alarms: list[dict[str, Any]] | None = None
        if monitor.alarms.version != self._alarms_version:
            self._alarms_version = monitor.alarms.version
            alarms = [a.to_dict() for a in monitor.alarms.ordered()]
        events = [e.to_dict() for e in monitor.events.drain_changed()[-MAX_DELTA_EVENTS:]]
        sources = self._changed_sources(now)
        message = schemas.Delta.model_validate(
            {
                "seq": 0,
                "t": self.log_now(),
                "sources": sources,
                "buses": buses,
                "devices": devices,
                "device_patches": device_patches,
                "match": match,
                "alarms": alarms,
                "events": events,
            }
        )
        text = message.model_dump_json()
        # field order is the model's: type, seq, then the rest; splice seq per client
        assert text.startswith(_DELTA_HEAD + "0,"), text[:40]
        return SerializedDelta(self.tick_count, _DELTA_HEAD, text[len(_DELTA_HEAD) + 1 :])

    def _changed_devices(self) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
        """(devices in full, device patches) for this tick's delta.

        A device never broadcast goes in full. Then a status change goes out at once; a
        counters-only change in the device's own slot of the second, at most once per
        COUNTER_INTERVAL, so the second's sends spread over its ticks.
        """
        full: list[dict[str, Any]] = []
        patches: list[dict[str, Any]] = []
        monitor = self.monitor
        sent = self._sent_devices
        slots = self._counter_slots
        tick = self.tick_count
        slot_now = tick % slots
        for key, device in monitor.devices.items():
            last = sent.get(key)
            if last is None:
                wire = device_dict(monitor, device, live=True)
                full.append(wire)
                slot = zlib.crc32(key.encode()) % slots  # stable: not Python's salted hash
                sent[key] = _SentDevice(wire["status"], tick, slot, wire)
                device.dirty = False
                continue
            if not device.dirty:
                continue
            status = "online" if device.online else "offline"
            if status == last.status and (last.slot != slot_now or tick - last.tick < slots):
                continue
            wire = device_dict(monitor, device, live=True)
            device.dirty = False
            try:
                patch = device_patch(last.wire, wire)
            except Unpatchable:
                full.append(wire)
            else:
                if patch is not None:
                    patches.append(patch)
            last.status, last.tick, last.wire = status, tick, wire
        return full, patches

    def _changed_buses(self, now: float) -> list[dict[str, Any]]:
        out = []
        health_dirty = self._health_dirty
        buses = self.monitor.buses
        for name, bus in buses.items():
            state = self.bus_state(bus)
            if self._bus_due(name, state, bus.frames, bus.dirty, now):
                out.append(bus_dict(bus, state, self._health.get(name)))
                bus.dirty = False
        for name in self.health_targets:
            if name not in buses and self._bus_due(name, "unknown", 0, False, now):
                out.append(self._unheard_bus(name))
        for entry in out:
            health_dirty.discard(entry["name"])
        return out

    def _bus_due(self, name: str, state: str, frames: int, dirty: bool, now: float) -> bool:
        """Send this bus now? A state change (the monitor's, or the controller's state or
        poll status) goes out at once; counters at most once a second."""
        health = self._health.get(name)
        signature = (state, (health["state"], health["status"]) if health else None)
        last = self._sent_buses.get(name)
        state_changed = last is None or last[0] != signature
        # frame counters move without the dirty flag (only load windows and error
        # frames set it), so compare them too: a replay's last partial second counts
        counters_moved = dirty or name in self._health_dirty or last is None or last[2] != frames
        due = counters_moved and (last is None or now - last[1] >= COUNTER_INTERVAL)
        if state_changed or due:
            self._sent_buses[name] = (signature, now, frames)
            return True
        return False

    def _unheard_bus(self, name: str) -> dict[str, Any]:
        """A polled bus no frame has come from yet: zero counters, its OS health."""
        settings = self.monitor.settings
        nominal = settings.bitrates.get(name, (settings.nominal_bitrate, None))[0]
        return {
            "name": name,
            "frames": 0,
            "error_frames": 0,
            "frames_per_s": 0.0,
            "utilization": 0.0,
            "utilization_peak": 0.0,
            "bitrate": nominal,
            "errors": {"bus_error": 0, "bus_off": 0, "controller": 0, "other": 0},
            "state": "unknown",
            "health": self._health.get(name),
        }

    def _changed_match(self, now: float) -> list[dict[str, Any]]:
        out = []
        sent = self._sent_match
        for name, match in self.monitor.matches.items():
            if match.latest is None:
                continue
            live = match.to_live_dict(self.spec, self.bus_now(name))
            if live is None:
                continue
            # what a pit crew must see at once: the heartbeat's content, and ok <-> lost
            signature = (match.latest, live["heartbeat_ok"])
            last = sent.get(name)
            changed = last is None or last[0] != signature
            due = match.dirty and (last is None or now - last[1] >= COUNTER_INTERVAL)
            if changed or due:
                out.append(live)
                match.dirty = False
                sent[name] = (signature, now)
        return out

    def _changed_sources(self, now: float) -> list[dict[str, Any]] | None:
        described = self.source_dicts()
        signature = tuple(
            (s["name"], s["status"], s["errors"], s["bad_lines"], s["last_error"])
            for s in described
        )
        counters = tuple(s["frames"] for s in described)
        if self._sent_sources is not None:
            sent_sig, sent_counters = self._sent_sources
            if sent_sig == signature and (
                sent_counters == counters or now - self._sources_sent_at < COUNTER_INTERVAL
            ):
                return None
        self._sent_sources = (signature, counters)
        self._sources_sent_at = now
        return described

    def _collect_frames(self) -> FramesTick | None:
        """Changed ids of every bus, flags cleared, when any client watches frames.

        ``IdStats.changed`` is one flag shared by all clients, so it is read and cleared
        here once for everyone; each client filters its own view.
        """
        if not any(c.view is not None for c in self.clients):
            return None
        out = FramesTick()
        for name, bus in self.monitor.buses.items():
            for ids in (bus.ids, bus.std_ids):
                for stats in ids.values():
                    if stats.changed:
                        stats.changed = False
                        out.changed.append((name, stats))
        return out

    # ------------------------------------------------------------ views (REST + snapshot)
    def bus_state(self, bus: BusState) -> str:
        source = self._bus_source.get(bus.name)
        if source is not None and source.status in (SourceStatus.ERROR, SourceStatus.CONNECTING):
            # the adapter is gone (or being reconnected): the last state is no longer known
            return "unknown"
        return bus.state

    def source_dicts(self) -> list[dict[str, Any]]:
        return [s.describe() for s in self.sources]

    def bus_dicts(self) -> list[dict[str, Any]]:
        buses = self.monitor.buses
        out = [bus_dict(b, self.bus_state(b), self._health.get(n)) for n, b in buses.items()]
        out.extend(self._unheard_bus(n) for n in self.health_targets if n not in buses)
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
            live = self.monitor.matches[name].to_live_dict(self.spec, self.bus_now(name))
            if live is not None:
                out.append(live)
        return out

    def alarm_dicts(self) -> list[dict[str, Any]]:
        return [a.to_dict() for a in self.monitor.alarms.ordered()]

    def broadcast_device_dicts(self) -> list[dict[str, Any]]:
        """Devices as last broadcast (what every client holds after the latest delta);
        one never broadcast yet as it is now (the next delta brings it in full anyway).

        Not the live state: a field that changed and changed back between two
        broadcasts (a toggling signal) is in no patch, so a snapshot with the
        in-between value would keep it forever.
        """
        heard = sorted(
            self.monitor.devices.values(),
            key=lambda d: (d.bus, d.device_type, d.manufacturer, d.device_number),
        )
        sent = self._sent_devices
        out = []
        for device in heard:
            last = sent.get(device.key)
            out.append(last.wire if last is not None else device_dict(self.monitor, device, True))
        out.extend(missing_devices(self.monitor))
        return out

    def snapshot(self, seq: int) -> schemas.Snapshot:
        events = list(self.monitor.events.events)[-SNAPSHOT_EVENTS:]
        return schemas.Snapshot.model_validate(
            {
                "seq": seq,
                "t": self.log_now(),
                "sources": self.source_dicts(),
                "buses": self.bus_dicts(),
                "devices": self.broadcast_device_dicts(),
                "match": self.match_dicts(),
                "alarms": self.alarm_dicts(),
                "events": [e.to_dict() for e in events],
            }
        )

    def hello(self) -> schemas.Hello:
        return schemas.Hello(
            version=self.version, spec_revision=self.spec.revision, delta_hz=self.settings.delta_hz
        )

    def frame_rows(self, view: FrameView, changed: FramesTick | None) -> list[dict[str, Any]]:
        """Rows of ``view``: all of them (``changed`` None) or those changed this tick."""
        if changed is None:
            return [frame_row(bus, s) for bus, s in self._view_ids(view)]
        if view.device_key is not None:
            return [
                frame_row(bus, s)
                for bus, s in changed.changed
                if s.device is not None and s.device.key == view.device_key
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

    # ------------------------------------------------------------ recording
    def start_recording(self) -> Recorder:
        """Raises :class:`canwatch.record.RecordingError` (already recording / cannot open)."""
        recorder = self.recordings.start(self.monitor)
        self.monitor.alarms.clear("recording_failed")
        return recorder

    def stop_recording(self) -> Recorder | None:
        return self.recordings.stop()

    def recording_failed(self, recorder: Recorder | None, reason: str) -> None:
        t = self.log_now() or 0.0
        buses = sorted(self.monitor.buses)
        bus = buses[0] if buses else ""
        message = f"Recording stopped: {reason}" if recorder else f"Recording failed: {reason}"
        self.monitor.events.emit(
            t,
            bus,
            "recording_failed",
            "critical",
            message,
            recording=recorder.name if recorder else None,
            frames=recorder.frames if recorder else 0,
        )
        # an alarm, not only an event: the crew believes it is recording until told
        self.monitor.alarms.raise_alarm(
            Alarm("recording_failed", "recording_failed", "critical", t, bus, message, None, None)
        )


# ---------------------------------------------------------------- building from settings
class SourceConfigError(Exception):
    """A source cannot be built from the settings (bad bus spec, missing log)."""


def build_monitor(settings: Settings) -> Monitor:
    """The monitor as ``canwatch analyze`` builds it, from the server settings."""
    from canwatch.pipeline import MonitorConfigError
    from canwatch.pipeline import build_monitor as build

    try:
        return build(
            roster=settings.roster,
            offline_after=settings.offline_after,
            bitrate=settings.bitrate,
            data_bitrate=settings.data_bitrate,
            load_threshold=settings.load_threshold,
            spec_dirs=settings.spec_dirs,
            dbc=settings.dbc,
        )
    except MonitorConfigError as exc:
        raise SourceConfigError(str(exc)) from None


def build_sources(settings: Settings) -> list[FrameSource]:
    """Sources from the settings; the demo robot when none is given."""
    sources: list[FrameSource] = []
    if settings.buses:
        from canwatch.sources.bus import LiveBusSource, parse_bus_spec
        from canwatch.sources.slcan import SlcanSource, is_slcanfast_spec, parse_slcanfast_spec

        for text in settings.buses:
            try:
                if is_slcanfast_spec(text):  # our chunked serial reader, not python-can's
                    sources.append(SlcanSource(parse_slcanfast_spec(text)))
                    continue
                spec = parse_bus_spec(text)
            except ValueError as exc:
                raise SourceConfigError(f"bad --bus {text!r}: {exc}") from None
            sources.append(LiveBusSource(spec))
    if settings.replay is not None:
        from canwatch.sources.readers import LogOpenError, open_log
        from canwatch.sources.replay import ReplaySource

        try:  # open once now, so a missing or unreadable log is a usage error at start
            open_log(settings.replay, settings.default_bus).close()
        except LogOpenError as exc:
            raise SourceConfigError(str(exc)) from None
        sources.append(
            ReplaySource(
                settings.replay,
                speed=settings.speed,
                loop=settings.loop,
                default_bus=settings.default_bus,
            )
        )
    if settings.demo or not sources:
        from canwatch.sources.demo import DemoSource

        # the demo has no "as fast as possible": speed 0 (replay only) means real time
        demo_speed = settings.speed if settings.demo and settings.speed > 0 else 1.0
        sources.append(DemoSource(speed=demo_speed))
    return sources
