"""Plain-data views of monitor state: the analyze report and the API's objects.

Every frame is accounted for: the frames of ``devices`` (both directions: what a device
sent and what the robot controller sent it), of ``other_traffic`` (broadcasts, standard
ids, host requests to addresses that never answered, ...) and ``error_frames`` add up
to ``frames``, but for the frames of ids over a bus's id cap (``buses[].ids_dropped``).
"""

from __future__ import annotations

import json
import statistics
from collections.abc import Sequence
from typing import Any, Final, TextIO, overload

from canwatch.decode.can_id import id_kind
from canwatch.decode.traffic import HOST
from canwatch.frame import Frame
from canwatch.match_report import match_reports
from canwatch.monitor.busload import LoadWindow
from canwatch.monitor.events import Event
from canwatch.monitor.identity import label, what
from canwatch.monitor.match import BusMatch, is_state_change
from canwatch.monitor.monitor import Monitor
from canwatch.monitor.state import BusState, DeviceState, IdStats
from canwatch.timefmt import hex_id, iso_utc

#: Heartbeat samples in an analyze report unless ``full`` (state changes first, then
#: clock ticks spread evenly); ``heartbeat.samples_total`` says how many there were.
REPORT_SAMPLES: Final = 10_000


def device_status(device: DeviceState) -> str:
    """online / offline on the device's own frames; unanswered when it only receives
    the robot controller's commands."""
    if device.first_seen is None:
        return "unanswered"
    return "online" if device.online else "offline"


def _ms(seconds: float | None) -> float | None:
    return None if seconds is None else round(seconds * 1000.0, 3)


def _share(monitor: Monitor, bus: str, bits: int) -> float:
    """Fraction of the bus's bits on the wire (the top talkers), 0..1."""
    state = monitor.buses.get(bus)
    total = state.total_bits if state is not None else 0
    return round(bits / total, 5) if total else 0.0


def api_dict(
    monitor: Monitor, device: DeviceState, stats: IdStats, model: str | None, live: bool
) -> dict[str, Any]:
    period = stats.median_period()
    f = stats.fields
    api_id = f.api_id if f else 0
    # decoded lazily from the latest payload (the hot path never decodes signals), by
    # the one decoder set: DBC messages, then --spec-dir and built-in frame specs
    decoded, units = monitor.decoders.decode(
        stats.arbitration_id, stats.last_data, stats.is_extended, model
    )
    signals = {
        name: round(value, 6) if isinstance(value, float) else value  # no float noise in JSON
        for name, value in decoded.items()
    }
    out: dict[str, Any] = {
        "api_id": api_id,
        "api_id_hex": f"0x{api_id:03X}",
        "api_class": f.api_class if f else 0,
        "api_index": f.api_index if f else 0,
        "direction": stats.direction,
        "evidence": stats.device is not None,
        "frames": stats.frames,
        "period_ms": _ms(period),
        "signals": signals,
        "units": units,
        "expected_period_ms": _ms(stats.expected_period),
        "load_share": _share(monitor, device.bus, stats.total_bits),
    }
    if live:
        # an offline device sends nothing: its frame list reads 0/s, not the old period
        out["rate_hz"] = (round(1.0 / period, 3) if period else None) if device.online else 0.0
        out["last_data"] = stats.last_data.hex()
        out["last_t"] = stats.last_t
        out["last_t_utc"] = iso_utc(stats.last_t)
        out["arbitration_id"] = stats.arbitration_id
        out["arbitration_id_hex"] = hex_id(stats.arbitration_id, stats.is_extended)
    return out


def device_dict(monitor: Monitor, device: DeviceState, live: bool = False) -> dict[str, Any]:
    spec = monitor.spec
    ref = monitor.device_ref(device)  # brings the identity up to date (identity.py):
    model = device.model  # so these are monitor.device_model / device_layout, without
    layout = device.layout or model  # recomputing it twice more

    host_frames = sum(
        s.frames if s.direction in HOST else s.remote_frames for s in device.apis.values()
    )
    out: dict[str, Any] = {
        "key": device.key,
        "bus": device.bus,
        "device_type": device.device_type,
        "device_type_name": spec.device_type_name(device.device_type),
        "manufacturer": device.manufacturer,
        "manufacturer_name": spec.manufacturer_name(device.manufacturer),
        "device_number": device.device_number,
        "name": ref.name,
        "pdh_channel": monitor.pdh_channel(device),
        "model": model,
        "label": ref.label,
        "status": device_status(device),
        "frames": sum(s.frames for s in device.apis.values()),
        "host_frames": host_frames,
        "first_seen": device.first_seen,
        "first_seen_utc": iso_utc(device.first_seen),
        "last_seen": device.last_seen,
        "last_seen_utc": iso_utc(device.last_seen),
        "outages": device.outages,
        "longest_outage_ms": _ms(device.longest_outage) if device.outages else None,
        "apis": [
            api_dict(monitor, device, s, layout, live) for _, s in sorted(device.apis.items())
        ],
        "load_share": _share(monitor, device.bus, sum(s.total_bits for s in device.apis.values())),
    }
    if live:
        out["frames_per_s"] = steady_rate(device.frames_per_s) if device.online else 0.0
        out["offline_after_ms"] = _ms(device.threshold) if device.judged else None
    return out


def steady_rate(rate: float) -> float:
    """Frames/s as shown: whole frames from 10/s up, tenths below, so the mean of a
    steady device's last windows (monitor.state.RATE_WINDOWS) reads the same each second."""
    return float(round(rate)) if rate >= 10 else round(rate, 1)


def window_dict(window: LoadWindow) -> dict[str, Any]:
    """A closed 1 s load window as on the wire (``LoadWindow``)."""
    return {
        "t": window.start,
        "t_utc": iso_utc(window.start),
        "utilization": round(window.utilization, 4),
        "frames": window.frames,
        "error_frames": window.error_frames,
        "bus_off": window.bus_off,
    }


def bus_dict(
    bus: BusState,
    state: str | None = None,
    health: dict[str, Any] | None = None,
    load_threshold: float = 0.8,
    controller: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The wire ``Bus``; ``controller`` defaults to the state its error frames tell
    (the live server passes the OS's where it has one)."""
    load = bus.load
    last = load.last_window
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
        "controller": controller if controller is not None else bus.controller.to_dict(),
        "load_threshold": load_threshold,
        "window": window_dict(last) if last is not None else None,
    }


def load_history(bus: BusState) -> dict[str, Any]:
    """``GET /api/buses/history`` of one bus: its kept windows, and how many are gone."""
    load = bus.load
    windows = [window_dict(w) for w in load.history]
    return {
        "bus": bus.name,
        "interval_s": 1.0,
        "windows": windows,
        "dropped": max(0, load.closed - len(windows)),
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


def raw_frame_dict(frame: Frame) -> dict[str, Any]:
    return {
        "t": frame.timestamp,
        "t_utc": iso_utc(frame.timestamp),
        "bus": frame.bus,
        "id": frame.arbitration_id,
        "id_hex": hex_id(frame.arbitration_id, frame.is_extended),
        "extended": frame.is_extended,
        "dlc": frame.dlc,
        "data": frame.data.hex(),
        "error": frame.is_error,
        "remote": frame.is_remote,
        "fd": frame.is_fd,
        "brs": frame.bitrate_switch,
    }


def missing_devices(monitor: Monitor) -> list[dict[str, Any]]:
    """Roster devices never heard, in the same shape as heard ones."""
    if monitor.roster is None:
        return []
    spec = monitor.spec
    out = []
    for e in monitor.roster.entries:
        key = f"{e.bus}/{e.device_type}/{e.manufacturer}/{e.device_number}"
        if key in monitor.devices:
            continue
        out.append(
            {
                "key": key,
                "bus": e.bus,
                "device_type": e.device_type,
                "device_type_name": spec.device_type_name(e.device_type),
                "manufacturer": e.manufacturer,
                "manufacturer_name": spec.manufacturer_name(e.manufacturer),
                "device_number": e.device_number,
                "name": e.name,
                "pdh_channel": e.pdh_channel,
                "model": e.model,
                "label": label(
                    e.name, what(spec, e.model, e.device_type, e.manufacturer), e.device_number
                ),
                "status": "missing",
                "frames": 0,
                "host_frames": 0,
                "first_seen": None,
                "first_seen_utc": None,
                "last_seen": None,
                "last_seen_utc": None,
                "outages": 0,
                "longest_outage_ms": None,
                "apis": [],
                "load_share": 0.0,
                "frames_per_s": 0.0,
                "offline_after_ms": None,
            }
        )
    return out


def heartbeat_period(monitor: Monitor) -> float | None:
    intervals: list[float] = []
    for bus in monitor.buses.values():
        stats = bus.ids.get(0x01011840)
        if stats is not None:
            intervals.extend(stats.intervals)
    return statistics.median(intervals) if intervals else None


def _other_kind(monitor: Monitor, stats: IdStats) -> str:
    """What a frame that belongs to no listed device is."""
    if not stats.is_extended:
        return "standard"
    f = stats.fields
    if f is None:
        return "standard"
    if f.device_type == 0:
        return id_kind(stats.arbitration_id, True).value  # broadcast / vendor_broadcast
    if stats.direction == "broadcast":
        return "broadcast" if f.manufacturer == 1 and f.device_type == 1 else "vendor_broadcast"
    if f.device_type in monitor.spec.device_type_reserved or (
        f.manufacturer in monitor.spec.manufacturer_reserved
    ):
        return "reserved"
    if stats.direction in ("command", "request") or stats.remote_frames == stats.frames:
        return "host_request"
    return "unclassified"  # an api whose direction is not public, never periodic


def other_traffic(monitor: Monitor) -> list[dict[str, Any]]:
    """Every id whose frames are not a listed device's: one row per bus and id."""
    rows = []
    for bus in sorted(monitor.buses.values(), key=lambda b: b.name):
        for ids in (bus.ids, bus.std_ids):
            for arb, stats in ids.items():
                target = stats.target
                if target is not None and target.listed:
                    continue
                period = stats.median_period()
                rows.append(
                    {
                        "bus": bus.name,
                        "arbitration_id": arb,
                        "is_extended": stats.is_extended,
                        "kind": _other_kind(monitor, stats),
                        "frames": stats.frames,
                        "period_ms": _ms(period),
                    }
                )
    rows.sort(key=lambda r: (r["bus"], not r["is_extended"], r["arbitration_id"]))
    return rows


def heartbeat_samples(monitor: Monitor, full: bool = False) -> tuple[list[dict[str, Any]], int]:
    """(samples, how many change points they leave out): every change point the monitor
    kept, plus each bus's last heartbeat, with ``full``; else at most REPORT_SAMPLES
    change points: every state change first (mode, watchdog, match, ...), then clock
    ticks spread evenly over the rest of the budget."""
    rows: list[tuple[float, str, BusMatch, Any, bool]] = []  # (t, bus, match, hb, state)
    last: list[tuple[float, str, BusMatch, Any, bool]] = []
    for name in sorted(monitor.matches):
        match = monitor.matches[name]
        prev = None
        for t, hb in match.samples:
            rows.append((t, name, match, hb, prev is None or is_state_change(prev, hb)))
            prev = hb
        final = match.final_samples()
        if final:  # the bus's last heartbeat, always in (a change point or not)
            last.append((final[-1][0], name, match, final[-1][1], False))
    changes = len(rows) + monitor.heartbeat_samples_dropped
    if not full and len(rows) > REPORT_SAMPLES:
        states = [r for r in rows if r[4]][:REPORT_SAMPLES]
        ticks = [r for r in rows if not r[4]]
        room = REPORT_SAMPLES - len(states)
        if room > 0 and ticks:
            step = max(1, len(ticks) / room)  # evenly over the log, at most `room`
            states += [ticks[int(i * step)] for i in range(min(room, len(ticks)))]
        rows = states
    omitted = changes - len(rows)
    shown = {(r[0], r[1]) for r in rows}
    extra = [r for r in last if (r[0], r[1]) not in shown]
    omitted -= sum(1 for t, _, m, _, _ in extra if m.samples and t == m.samples[-1][0])
    rows = sorted(rows + extra, key=lambda r: (r[0], r[1]))
    return [match.sample(t, hb) for t, _, match, hb, _ in rows], omitted


class EventDicts(Sequence[dict[str, Any]]):
    """The event history as report dicts, made one at a time when read: a report of
    a log with 400,000 events must not hold 400,000 dicts on top of the events."""

    def __init__(self, events: list[Event]) -> None:
        self._events = events

    def __len__(self) -> int:
        return len(self._events)

    @overload
    def __getitem__(self, index: int) -> dict[str, Any]: ...
    @overload
    def __getitem__(self, index: slice) -> list[dict[str, Any]]: ...
    def __getitem__(self, index: int | slice) -> dict[str, Any] | list[dict[str, Any]]:
        if isinstance(index, slice):
            return [e.to_dict() for e in self._events[index]]
        return self._events[index].to_dict()


_EVENTS_MARKER: Final = "\u0000canwatch-events\u0000"


def write_report_json(report: dict[str, Any], out: TextIO) -> None:
    """The analyze report as JSON (indent 1), its event list streamed one event per
    line: the dicts are made and written one at a time, by the C encoder."""
    events = report.get("events", [])
    head = {k: (_EVENTS_MARKER if k == "events" else v) for k, v in report.items()}
    text = json.dumps(head, indent=1)
    before, marker, after = text.partition(json.dumps(_EVENTS_MARKER))
    out.write(before)
    if marker:
        out.write("[")
        for n, event in enumerate(events):
            out.write(",\n  " if n else "\n  ")
            out.write(json.dumps(event))
        out.write("\n ]" if len(events) else "]")
    out.write(after)
    out.write("\n")


def device_health(monitor: Monitor) -> list[dict[str, Any]]:
    """Per device with anything to say: its firmware and its fault chips now (active
    faults first, then sticky ones since its last power-up), in plain words."""
    out = []
    for key, h in sorted(monitor.health.devices.items()):
        chips = monitor.health.active_faults(key)
        if not chips and h.firmware is None and not h.resets:
            continue
        out.append(
            {
                "key": key,
                "label": monitor.device_label_of(key),
                "firmware": h.firmware,
                "resets": h.resets,
                "faults": chips,
            }
        )
    return out


def analyze_report(
    monitor: Monitor, bad_lines: int = 0, full: bool = False, lazy_events: bool = False
) -> dict[str, Any]:
    """The report ``canwatch analyze`` prints; ``full``: every heartbeat change point.
    ``lazy_events``: ``events`` is an :class:`EventDicts` (for :func:`write_report_json`
    and the text report), not a list of dicts."""
    devices = sorted(
        monitor.devices.values(),
        key=lambda d: (d.bus, d.device_type, d.manufacturer, d.device_number),
    )
    samples, omitted = heartbeat_samples(monitor, full)
    total = sum(len(m.samples) for m in monitor.matches.values())
    total += monitor.heartbeat_samples_dropped  # change points, kept or not
    starts = [b.first_t for b in monitor.buses.values() if b.first_t is not None]
    ends = [b.now for b in monitor.buses.values() if b.first_t is not None]
    return {
        "frames": monitor.frames,
        "error_frames": monitor.error_frames,
        "bad_lines": bad_lines,
        "start": min(starts) if starts else None,
        "end": max(ends) if ends else None,
        "buses": [
            {
                "name": b.name,
                "frames": b.frames,
                "error_frames": b.error_frames,
                "utilization_peak": round(b.load.peak, 4),
                "errors": dict(b.errors),
                "ids_dropped": b.ids_dropped,
            }
            for b in sorted(monitor.buses.values(), key=lambda b: b.name)
        ],
        "devices": [device_dict(monitor, d) for d in devices],
        "other_traffic": other_traffic(monitor),
        "heartbeat": {
            "frames": sum(m.frames for m in monitor.matches.values()),
            "period_ms": _ms(heartbeat_period(monitor)),
            "samples": samples,
            "samples_total": total,
            "samples_omitted": omitted,
        },
        "matches": match_reports(monitor),
        "device_health": device_health(monitor),
        "events": (
            EventDicts(monitor.events.sorted_by_time())
            if lazy_events
            else [e.to_dict() for e in monitor.events.sorted_by_time()]
        ),
        # 0 for analyze, which keeps every event; a bounded (live) history says its count
        "events_dropped": monitor.events.dropped,
        "devices_dropped": monitor.devices_dropped,  # past the monitor's 4,096 devices
        "alarms_active_at_end": [a.to_dict() for a in monitor.alarms.ordered()],
    }
