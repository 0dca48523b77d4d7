"""What changed since the last tick, as one delta serialized once for every client.

Bandwidth: a device whose only change is its counters (frames, last_seen, rates) is
sent at most once a second; a status change goes out on the next tick. Buses, the
match and sources follow the same rule, so ~40 devices at 3,000 frames/s cost a
client a few KB/s instead of the raw frame rate. A device already broadcast goes out
as a patch (only the fields that changed since its previous broadcast, see
:func:`device_patch`), and its counters-only sends fall in one fixed tick of each
second (a hash of its key), so a 320-device robot is not one huge delta per second.
A snapshot carries each device as last broadcast (:meth:`DeltaBuilder.broadcast_devices`),
so every client's state is the broadcast state and a patch applies to all of them
(docs/protocol.md).

The builder keeps what was last sent; the state itself comes from the runtime
through :class:`LiveState`. Each client gets the same :class:`SerializedDelta` text
with its own ``seq`` spliced in, and filters the tick's changed frame ids
(:class:`FramesTick`) through its own :class:`FrameView`.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, field
from typing import Any, Protocol

from canwatch import protocol
from canwatch.live.bus_health import BusHealthWatch
from canwatch.monitor.monitor import Monitor
from canwatch.monitor.state import BusState, IdStats
from canwatch.report import device_dict, device_status, missing_devices

COUNTER_INTERVAL = 1.0  # counters-only updates of one object: at most once per second
MAX_DELTA_EVENTS = 1000  # an event storm in one tick: the rest are in the history (REST)


#: Source details that move with the traffic (sent at most once a second, like frame
#: counts); every other detail (a replay's next pass, a new length) goes out at once.
_DETAIL_COUNTERS = frozenset({"position_s", "adapter_errors", "dropped_frames", "timestamped"})


def _detail_items(details: Any, counters: bool) -> tuple[tuple[str, Any], ...]:
    if not isinstance(details, dict):
        return ()
    return tuple(
        (key, value)
        for key, value in sorted(details.items())
        if (key in _DETAIL_COUNTERS) is counters
    )


# ---------------------------------------------------------------- patches
class Unpatchable(Exception):
    """A change a patch cannot say (an api gone): the device goes out in full."""


#: Api fields merged name by name in a patch (null: the name is gone).
_API_MAPS = ("signals", "units")


def _same(a: object, b: object) -> bool:
    # type too: 1 == 1.0 == True in Python, but not on the wire
    return type(a) is type(b) and a == b


def map_patch(previous: dict[str, Any], current: dict[str, Any]) -> dict[str, Any]:
    """Names whose value changed or is new, with the value; names gone, with None."""
    # _same inline: one call fewer per name (a few hundred names a tick)
    out = {
        k: v
        for k, v in current.items()
        if k not in previous or type(old := previous[k]) is not type(v) or old != v
    }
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
        elif name not in previous or type(old := previous[name]) is not type(value) or old != value:
            out[name] = value  # (_same inline)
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
        elif name not in previous or type(old := previous[name]) is not type(value) or old != value:
            out[name] = value
    return out if len(out) > 1 else None


@dataclass(slots=True)
class _SentDevice:
    """A device as last broadcast: the patch base, and what the next snapshot shows."""

    status: str
    tick: int  # the tick of that broadcast
    slot: int  # the tick of each second its counters-only updates go out in
    wire: dict[str, Any]
    bus_bits: int  # its bus's bits on the wire then (its load share's denominator)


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
    address: str | None  # the client's IP address (per-address limits)

    def on_tick(self, delta: SerializedDelta, frames: FramesTick | None) -> None:
        """Queue this tick's messages; must never wait."""


_DELTA_HEAD = '{"type":"delta","seq":'


class LiveState(Protocol):
    """What the delta builder reads from the runtime."""

    monitor: Monitor
    tick_count: int

    def bus_state(self, bus: BusState) -> str: ...

    def bus_wire(self, bus: BusState) -> dict[str, Any]: ...

    def clocks(self) -> dict[str, float]: ...

    def bus_now(self, name: str) -> float: ...

    def wall_clock(self, name: str) -> float | None: ...

    def log_now(self) -> float | None: ...

    def source_dicts(self) -> list[dict[str, Any]]: ...


class DeltaBuilder:
    """The per-tick delta: what changed since each object's previous broadcast."""

    def __init__(self, state: LiveState, health: BusHealthWatch, delta_hz: float) -> None:
        self.state = state
        self.health = health
        self.sent_devices: dict[str, _SentDevice] = {}
        # counters-only device sends: each device in its own slot of the ticks of one
        # COUNTER_INTERVAL, counted in ticks (the ticker's schedule is drift-free; a
        # late tick must not push a device's send to the next second)
        self.counter_slots = max(1, math.ceil(delta_hz * COUNTER_INTERVAL - 1e-9))
        # (state, health state) sent, mono time sent, frames sent
        self._sent_buses: dict[str, tuple[Any, float, int]] = {}
        # (signature, mono time sent, the bus's log clock then)
        self._sent_match: dict[str, tuple[Any, float, float]] = {}
        self._sent_sources: tuple[Any, ...] | None = None
        self._sources_sent_at = -math.inf
        self._alarms_version = state.monitor.alarms.version

    def build(self, now: float) -> SerializedDelta:
        """This tick's delta (``now``: monotonic time, for the once-a-second rules)."""
        monitor = self.state.monitor
        devices, device_patches = self._changed_devices()
        buses = self._changed_buses(now)
        match = self._changed_match(now)
        alarms: list[dict[str, Any]] | None = None
        if monitor.alarms.version != self._alarms_version:
            self._alarms_version = monitor.alarms.version
            alarms = [a.to_dict() for a in monitor.alarms.ordered()]
        changed_events = monitor.events.drain_changed()
        not_sent = max(0, len(changed_events) - MAX_DELTA_EVENTS)
        events = [e.to_dict() for e in changed_events[not_sent:]]
        sources = self._changed_sources(now)
        message = protocol.Delta.model_validate(
            {
                "seq": 0,
                "t": self.state.log_now(),
                "sources": sources,
                "buses": buses,
                "devices": devices,
                "device_patches": device_patches,
                "match": match,
                "alarms": alarms,
                "events": events,
                "clocks": self.state.clocks(),
                "events_not_sent": not_sent,
            }
        )
        text = message.model_dump_json()
        # field order is the model's: type, seq, then the rest; splice seq per client
        assert text.startswith(_DELTA_HEAD + "0,"), text[:40]
        return SerializedDelta(self.state.tick_count, _DELTA_HEAD, text[len(_DELTA_HEAD) + 1 :])

    def _changed_devices(self) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
        """(devices in full, device patches) for this tick's delta.

        A device never broadcast goes in full. Then a status change goes out at once; a
        counters-only change in the device's own slot of the second, at most once per
        COUNTER_INTERVAL, so the second's sends spread over its ticks. A device with no
        change of its own is looked at in its slot too when its bus's bits moved since
        its broadcast: its load share is its bits over the bus's, and moves while only
        the other devices send (an offline device, the end of a replay).
        """
        full: list[dict[str, Any]] = []
        patches: list[dict[str, Any]] = []
        monitor = self.state.monitor
        sent = self.sent_devices
        slots = self.counter_slots
        tick = self.state.tick_count
        slot_now = tick % slots
        buses = monitor.buses
        for key, device in monitor.devices.items():
            last = sent.get(key)
            bus = buses.get(device.bus)
            bus_bits = bus.total_bits if bus is not None else 0
            if last is None:
                wire = device_dict(monitor, device, live=True)
                full.append(wire)
                slot = zlib.crc32(key.encode()) % slots  # stable: not Python's salted hash
                sent[key] = _SentDevice(wire["status"], tick, slot, wire, bus_bits)
                device.dirty = False
                continue
            if device.dirty:
                status = device_status(device)
                if status == last.status and (last.slot != slot_now or tick - last.tick < slots):
                    continue
            elif bus_bits == last.bus_bits or last.slot != slot_now or tick - last.tick < slots:
                continue  # nothing of its own changed, nor its share of the bus
            else:
                status = device_status(device)
            wire = device_dict(monitor, device, live=True)
            device.dirty = False
            try:
                patch = device_patch(last.wire, wire)
            except Unpatchable:
                full.append(wire)
            else:
                if patch is not None:
                    patches.append(patch)
            last.status, last.tick, last.wire, last.bus_bits = status, tick, wire, bus_bits
        return full, patches

    def _changed_buses(self, now: float) -> list[dict[str, Any]]:
        out = []
        health = self.health
        buses = self.state.monitor.buses
        for name, bus in buses.items():
            state = self.state.bus_state(bus)
            if self._bus_due(name, (state, bus.controller.state), bus.frames, bus.dirty, now):
                out.append(self.state.bus_wire(bus))
                bus.dirty = False
        for name in health.targets:
            if name not in buses and self._bus_due(name, ("unknown", None), 0, False, now):
                out.append(health.unheard_bus(name))
        for entry in out:
            health.dirty.discard(entry["name"])
        return out

    def _bus_due(
        self, name: str, state: tuple[str, str | None], frames: int, dirty: bool, now: float
    ) -> bool:
        """Send this bus now? A state change (the monitor's, or the controller's state or
        poll status, or the error frames' controller state) goes out at once; counters at
        most once a second."""
        health = self.health.get(name)
        signature = (state, (health["state"], health["status"]) if health else None)
        last = self._sent_buses.get(name)
        state_changed = last is None or last[0] != signature
        # frame counters move without the dirty flag (only load windows and error
        # frames set it), so compare them too: a replay's last partial second counts
        counters_moved = dirty or name in self.health.dirty or last is None or last[2] != frames
        due = counters_moved and (last is None or now - last[1] >= COUNTER_INTERVAL)
        if state_changed or due:
            self._sent_buses[name] = (signature, now, frames)
            return True
        return False

    def _changed_match(self, now: float) -> list[dict[str, Any]]:
        out = []
        sent = self._sent_match
        monitor = self.state.monitor
        for name, match in monitor.matches.items():
            if match.latest is None:
                continue
            now_log, wall = self.state.bus_now(name), self.state.wall_clock(name)
            heartbeat_ok, clock_synced = match.live_state(now_log, wall)
            min_voltage = monitor.match_log.current_min_voltage
            # what a pit crew must see at once: the heartbeat's content, ok <-> lost, and
            # a new battery low this match (the dict is built only when it goes out)
            signature = (match.latest, heartbeat_ok, clock_synced, min_voltage)
            last = sent.get(name)
            changed = last is None or last[0] != signature
            # the heartbeat's age moves with the bus's clock alone (a heartbeat that
            # stopped while the bus goes on, the end of a replay): a counter, once a second
            moved = match.dirty or last is None or last[2] != now_log
            due = moved and (last is None or now - last[1] >= COUNTER_INTERVAL)
            if changed or due:
                live = match.to_live_dict(monitor.spec, now_log, wall)
                if live is None:
                    continue
                live["match_min_voltage"] = min_voltage
                out.append(live)
                match.dirty = False
                sent[name] = (signature, now, now_log)
        return out

    def _changed_sources(self, now: float) -> list[dict[str, Any]] | None:
        described = self.state.source_dicts()
        signature = tuple(
            (
                s["name"],
                s["status"],
                s["errors"],
                s["bad_lines"],
                s["last_error"],
                _detail_items(s.get("details"), counters=False),
            )
            for s in described
        )
        counters = tuple(
            (s["frames"], _detail_items(s.get("details"), counters=True)) for s in described
        )
        if self._sent_sources is not None:
            sent_sig, sent_counters = self._sent_sources
            if sent_sig == signature and (
                sent_counters == counters or now - self._sources_sent_at < COUNTER_INTERVAL
            ):
                return None
        self._sent_sources = (signature, counters)
        self._sources_sent_at = now
        return described

    def collect_frames(self, watched: bool) -> FramesTick | None:
        """Changed ids of every bus, flags cleared, when any client watches frames.

        ``watched``: some client has a frame view. ``IdStats.changed`` is one flag
        shared by all clients, so it is read and cleared here once for everyone; each
        client filters its own view.
        """
        if not watched:
            return None
        out = FramesTick()
        for name, bus in self.state.monitor.buses.items():
            for ids in (bus.ids, bus.std_ids):
                for stats in ids.values():
                    if stats.changed:
                        stats.changed = False
                        out.changed.append((name, stats))
        return out

    def broadcast_devices(self) -> list[dict[str, Any]]:
        """Devices as last broadcast (what every client holds after the latest delta);
        one never broadcast yet as it is now (the next delta brings it in full anyway).

        Not the live state: a field that changed and changed back between two
        broadcasts (a toggling signal) is in no patch, so a snapshot with the
        in-between value would keep it forever.
        """
        monitor = self.state.monitor
        heard = sorted(
            monitor.devices.values(),
            key=lambda d: (d.bus, d.device_type, d.manufacturer, d.device_number),
        )
        sent = self.sent_devices
        out = []
        for device in heard:
            last = sent.get(device.key)
            out.append(last.wire if last is not None else device_dict(monitor, device, True))
        out.extend(missing_devices(monitor))
        return out
