"""The monitored exports (``csv``, ``wpilog``): a log replayed through the monitor, sampled on log time.

What both write, so the two say the same thing (:mod:`canwatch.export` picks one):

- **heartbeat samples**: every field of the analyze report's samples
  (:func:`canwatch.monitor.match.sample_dict`: mode, flags, match, the date and time,
  ``time_utc``, and whatever a sample gains), at each change;
- **decoded signals**: every signal of every frame the one decoder set knows
  (:attr:`Monitor.decoders`: DBC messages, ``--spec-dir`` and built-in frame specs),
  with its unit, at each change;
- **periodic values** (per device: Frames, FramesPerSecond; per bus: Utilization,
  FramesPerSecond, ErrorFrames), sampled on LOG time every :data:`SAMPLE_PERIOD_S` and
  written when they change: the log is fed to the monitor in pieces cut at each sample
  time, so a sample is the state at that time, whatever the batch size or frame rate
  (a 1 frame/s log has its first sample at 0.1 s, not at the end of its first batch);
- **events** with their device and match context, once their repeats can no longer
  fold into them (the monitor folds repeats for :data:`FOLD_WINDOW_S` of log time), so
  the count written is the one the analyze report shows.

Devices are keyed by what never changes, ``bus/device_type/manufacturer/device_number``
(wpilog: ``/CAN/<bus>/Devices/<type>/<manufacturer>/<number>/...``; csv: the ``device``
column), never by their model or label, which may improve while the log goes on (a
SPARK's status frames tell its firmware): a device's series never split in two. The
label at each moment is written beside it (wpilog ``.../Label`` and ``.../Model`` on
change; csv ``label``). A DBC message of no FRC device (an 11-bit id) is keyed by its id.

Why one long module (~700 lines): both sinks and the walk that feeds them share the
device names, the signal decoder, the periodic values and the event queue above; kept
together, the csv and the wpilog cannot drift apart (``tests/test_export_faithful.py``).
"""

from __future__ import annotations

import csv
import importlib
import json
import math
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final, Literal, Protocol, TextIO

from canwatch import __version__
from canwatch.decode.can_id import decode_id
from canwatch.decode.decoders import FrameDecoder
from canwatch.decode.heartbeat import HEARTBEAT_ID, Heartbeat
from canwatch.frame import Frame
from canwatch.match_report import match_name_at
from canwatch.monitor.events import DeviceRef, Event
from canwatch.monitor.match import sample_dict
from canwatch.monitor.monitor import Monitor
from canwatch.monitor.state import DeviceState
from canwatch.pipeline import BATCH, Pipeline

TimeBase = Literal["relative", "absolute"]
SignalKind = Literal["boolean", "double", "string"]

#: Periodic values are sampled this often, in log time.
SAMPLE_PERIOD_S: Final = 0.100
#: The monitor folds an event's repeats into it for this long (EventLog.emit).
FOLD_WINDOW_S: Final = 1.0
#: a brownout or a dropout waits this long at most for its end / its cause (log time)
SETTLE_MAX_S: Final = 10.0
#: Flush the wpilog after about this many bytes of records (its buffer holds 1 MiB).
_FLUSH_BYTES: Final = 256 * 1024

#: Columns of the heartbeat CSV, in order (the ``analyze`` report's sample fields); a
#: field a sample gains later is added after these.
HEARTBEAT_COLUMNS: Final = (
    "t",
    "bus",
    "mode",
    "enabled",
    "autonomous",
    "test",
    "watchdog",
    "red_alliance",
    "match_time",
    "match_number",
    "replay_number",
    "tournament_type",
    "year",
    "month",
    "day",
    "hour",
    "minute",
    "second",
    "time_utc",
    "clock_synced",  # False: time_utc is the controller's default date, not the match's
)
SIGNAL_COLUMNS: Final = ("t", "bus", "device", "label", "frame", "signal", "value", "unit")
EVENT_COLUMNS: Final = (
    "t",
    "bus",
    "kind",
    "severity",
    "device",
    "label",
    "message",
    "mode",
    "match_number",
    "match_time",
    "tournament_type",
    "details",
)
PERIODIC_COLUMNS: Final = ("t", "bus", "device", "label", "name", "value", "unit")

#: Heartbeat field -> wpilog entry name (FRC naming, as the Driver Station shows them);
#: any other field gets its name in CamelCase.
_HEARTBEAT_ENTRIES: Final = {
    "mode": "Mode",
    "enabled": "Enabled",
    "autonomous": "Autonomous",
    "test": "Test",
    "watchdog": "SystemWatchdog",
    "red_alliance": "RedAlliance",
    "match_time": "MatchTime",
    "match_number": "MatchNumber",
    "replay_number": "ReplayNumber",
    "tournament_type": "TournamentType",
    "time_utc": "TimeUTC",
    "clock_synced": "ClockSynced",
}
#: WPILib's DataLogManager names for the robot mode, so AdvantageScope colours its
#: timeline by enabled / autonomous as it does for a robot's own log.
_DS_ENTRIES: Final = {"enabled": "DS:enabled", "autonomous": "DS:autonomous", "test": "DS:test"}
_MISSING: Final = object()


def heartbeat_entry(field: str) -> str:
    return _HEARTBEAT_ENTRIES.get(field) or "".join(p.capitalize() for p in field.split("_"))


class ExportWriteError(Exception):
    """A sink cannot write its file; the message is one line."""


# ------------------------------------------------------------------ shared pieces


class DeviceNames:
    """A device's key, entry path and label (the label as the monitor has it now)."""

    def __init__(self, monitor: Monitor) -> None:
        self.monitor = monitor

    def label(self, device: DeviceState | DeviceRef) -> str:
        return self.monitor.device_label(device)

    @staticmethod
    def path(device: DeviceState | DeviceRef) -> str:
        """The wpilog path of a device: by its key, never by its label."""
        return (
            f"/CAN/{device.bus}/Devices/{device.device_type}/{device.manufacturer}/"
            f"{device.device_number}"
        )


@dataclass(frozen=True, slots=True)
class SignalValue:
    t: float
    bus: str
    device: str  # the device's key: bus/device_type/manufacturer/device_number
    label: str  # its name at that time ("SPARK MAX/Flex #12", a roster name first)
    path: str  # its wpilog path (/CAN/<bus>/Devices/<type>/<manufacturer>/<number>)
    frame: str  # the frame's name in its spec or DBC ("status_1", "ball_state")
    signal: str
    value: float | int | bool | str
    unit: str
    kind: SignalKind  # the wpilog entry type: named values are strings


class SignalDecoder:
    """Decodes frames with the monitor's one decoder set; reports each signal when
    its value changes. Model guesses follow the apis a device has sent so far (a
    SPARK's firmware shows in which status frames it sends)."""

    def __init__(self, monitor: Monitor, names: DeviceNames) -> None:
        self.monitor = monitor
        self.names = names
        self.decoders = monitor.decoders
        # (bus, id, extended) -> (decoder or None, device, device's api count then)
        self._resolved: dict[
            tuple[str, int, bool], tuple[FrameDecoder | None, DeviceState | None, int]
        ] = {}
        self._last: dict[tuple[str, int, bool, str], object] = {}

    def _resolve(
        self, bus: str, arb: int, extended: bool
    ) -> tuple[FrameDecoder | None, DeviceState | None, int]:
        device: DeviceState | None = None
        apis = 0
        if extended:
            f = decode_id(arb)
            device = self.monitor.devices.get(
                f"{bus}/{f.device_type}/{f.manufacturer}/{f.device_number}"
            )
        # the frame layout its frames show (a SPARK's firmware), else its model
        layout = self.monitor.device_layout(device) if device is not None else None
        if device is not None:
            apis = len(device.apis)
        return self.decoders.lookup(arb, extended, layout), device, apis

    def changes(self, batch: Iterable[Frame]) -> Iterator[SignalValue]:
        resolved = self._resolved
        last = self._last
        for frame in batch:
            if frame.is_error or frame.is_remote:
                continue
            arb = frame.arbitration_id
            extended = frame.is_extended
            if extended and arb == HEARTBEAT_ID:
                continue  # exported as heartbeat fields already
            where = (frame.bus, arb, extended)
            entry = resolved.get(where)
            if entry is None or (entry[1] is not None and len(entry[1].apis) != entry[2]):
                entry = resolved[where] = self._resolve(frame.bus, arb, extended)
            decoder, device, _ = entry
            if decoder is None:
                continue
            values = decoder.decode(frame.data)
            if not values:
                continue
            if device is not None:
                key, label, path = device.key, self.names.label(device), self.names.path(device)
            else:  # a DBC message of no FRC device (an 11-bit id, a broadcast)
                key = label = f"0x{arb:0{8 if extended else 3}X}"
                path = f"/CAN/{frame.bus}/Ids/{key}"
            units, kinds = decoder.units, decoder.kinds
            for name, value in values.items():
                vkey = (frame.bus, arb, extended, name)
                if last.get(vkey, _MISSING) == value:
                    continue
                last[vkey] = value
                yield SignalValue(
                    frame.timestamp,
                    frame.bus,
                    key,
                    label,
                    path,
                    decoder.name,
                    name,
                    value,
                    units.get(name, ""),
                    kinds.get(name, "double"),
                )


@dataclass(frozen=True, slots=True)
class PeriodicValue:
    bus: str
    device: DeviceState | None  # None: a bus value
    name: str
    kind: Literal["int64", "double", "string"]
    value: int | float | str
    unit: str


def periodic_values(monitor: Monitor, names: DeviceNames) -> list[PeriodicValue]:
    """The periodic values at this moment of the monitor (see the module docstring); a
    device's label and model are among them, so they are written when they change."""
    out: list[PeriodicValue] = []
    for device in monitor.devices.values():
        bus = device.bus
        out.append(PeriodicValue(bus, device, "Label", "string", names.label(device), ""))
        model = monitor.device_model(device)
        if model:
            out.append(PeriodicValue(bus, device, "Model", "string", model, ""))
        out.append(PeriodicValue(bus, device, "Frames", "int64", device.frames, ""))
        out.append(
            PeriodicValue(bus, device, "FramesPerSecond", "double", float(device.frames_per_s),
                          "frames/s")
        )  # fmt: skip
    for state in monitor.buses.values():
        bus = state.name
        out.append(PeriodicValue(bus, None, "Utilization", "double",
                                 round(state.load.utilization * 100.0, 2), "%"))  # fmt: skip
        out.append(PeriodicValue(bus, None, "FramesPerSecond", "double",
                                 float(state.load.frames_per_s), "frames/s"))  # fmt: skip
        out.append(PeriodicValue(bus, None, "ErrorFrames", "int64", state.error_frames, ""))
    return out


def _settled(event: Event, now: float) -> bool:
    """Is the event's story told? A brownout until it ends, a dropout until its device is
    back (its cause is told on return), each for at most SETTLE_MAX_S."""
    if now - event.t > SETTLE_MAX_S:
        return True
    if event.kind == "brownout":
        return event.fields.get("end") is not None
    if event.kind == "device_offline":
        return "outage_ms" in event.fields
    return True


class EventQueue:
    """Events in log-time order, each released once its repeats can no longer fold
    into it, so the count it carries is final, and once its story is told (a brownout's
    duration, a dropout's cause: :func:`_settled`); later events wait for it, so the
    order holds. An event is released once."""

    def __init__(self) -> None:
        self._pending: dict[int, Event] = {}
        self._released: set[int] = set()

    def take(self, monitor: Monitor) -> None:
        for event in monitor.events.drain_changed():
            if event.seq not in self._released:
                self._pending[event.seq] = event  # a folded repeat: the same event again

    def ready(self, now: float | None) -> list[Event]:
        """Events whose fold window closed before ``now`` (None: all), in order."""
        waiting = sorted(self._pending.values(), key=lambda e: (e.t, e.seq))
        if now is None:
            out = waiting
        else:
            out = []
            for e in waiting:
                if not (e.t + FOLD_WINDOW_S < now and _settled(e, now)):
                    break
                out.append(e)
        for e in out:
            del self._pending[e.seq]
            self._released.add(e.seq)
        return out


def event_record(monitor: Monitor, names: DeviceNames, event: Event) -> dict[str, Any]:
    """An event as the export writes it: the report's event (no ``seq``: it numbers the
    monitor's events, not the file's) with the device's key and label."""
    out = event.to_dict()
    del out["seq"]
    # the match it happened in (monitor/matches.py), as the match reports name it
    found = monitor.match_log.at(event.t)
    out["match_id"] = found.id if found is not None else None
    out["match_name"] = match_name_at(monitor, found) if found is not None else None
    ref = event.device
    out["device_key"] = ref.key if ref is not None else None
    out["device_label"] = names.label(ref) if ref is not None else None
    return out


def heartbeat_sample(monitor: Monitor, bus: str, t: float, hb: Heartbeat) -> dict[str, Any]:
    """One heartbeat sample exactly as the analyze report has it (every field, with
    ``clock_synced``: False before the Driver Station set the controller's clock)."""
    match = monitor.matches.get(bus)
    return match.sample(t, hb) if match is not None else sample_dict(t, bus, hb)


# ------------------------------------------------------------------ the walk


class Sink(Protocol):
    def batch(self, monitor: Monitor, frames: list[Frame], signals: SignalDecoder | None) -> None:
        """Called after the monitor processed ``frames``."""

    def sample(self, monitor: Monitor, t: float) -> None:
        """The periodic values at log time ``t`` (the monitor is at ``t``)."""

    def finish(self, monitor: Monitor) -> None:
        """The log ended: write what is only known at the end."""

    def close(self) -> None:
        """Release files (also after a failure)."""


def walk(
    frames: Iterable[Frame], monitor: Monitor, sink: Sink, signals: SignalDecoder | None
) -> None:
    """Feed ``frames`` to the monitor in batches cut at every sample time (see the
    module docstring) and hand each batch and each sample to ``sink``."""
    pipeline = Pipeline(monitor)
    batch: list[Frame] = []
    next_sample: float | None = None
    for frame in frames:
        t = frame.timestamp
        if next_sample is None:
            next_sample = t + SAMPLE_PERIOD_S
        elif t >= next_sample:
            if batch:
                pipeline.feed(batch)
                sink.batch(monitor, batch, signals)
                batch = []
            sink.sample(monitor, next_sample)
            # the next sample time on the grid after t (a gap skips the empty ones:
            # nothing changes between frames)
            steps = math.floor((t - next_sample) / SAMPLE_PERIOD_S) + 1
            next_sample += steps * SAMPLE_PERIOD_S
        batch.append(frame)
        if len(batch) >= BATCH:
            pipeline.feed(batch)
            sink.batch(monitor, batch, signals)
            batch = []
    if batch:
        pipeline.feed(batch)
        sink.batch(monitor, batch, signals)
    sink.finish(monitor)


def _csv_value(value: object) -> object:
    if isinstance(value, bool):
        return int(value)  # 0/1: what spreadsheets and pandas read as numbers
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else str(value)
    return "" if value is None else value


# ------------------------------------------------------------------ csv


class CsvSink:
    """The heartbeat CSV at ``path``, and beside it (made when there is something to
    write) ``_signals.csv``, ``_events.csv`` and ``_periodic.csv``."""

    def __init__(
        self, path: Path, stage: Callable[[str], Path], stats: Any, names: DeviceNames
    ) -> None:
        self.path = path
        self.stats = stats
        self.names = names
        self._stage = stage
        self._files: dict[str, tuple[TextIO, Any]] = {}
        self._events = EventQueue()
        self._periodic: dict[tuple[str, str | None, str], object] = {}

    def _writer(self, suffix: str, columns: tuple[str, ...]) -> Any:
        found = self._files.get(suffix)
        if found is None:
            file = self._stage(suffix).open("w", encoding="utf-8", newline="")
            writer = csv.writer(file)
            writer.writerow(columns)
            found = self._files[suffix] = (file, writer)
        return found[1]

    def batch(self, monitor: Monitor, frames: list[Frame], signals: SignalDecoder | None) -> None:
        self._events.take(monitor)
        self._write_events(monitor, self._events.ready(frames[-1].timestamp))
        if signals is None:
            return
        rows = [
            (f"{v.t:.6f}", v.bus, v.device, v.label, v.frame, v.signal, _csv_value(v.value),
             v.unit)
            for v in signals.changes(frames)
        ]  # fmt: skip
        if rows:
            self._writer("_signals.csv", SIGNAL_COLUMNS).writerows(rows)
            self.stats.signal_values += len(rows)
            self.stats.written += len(rows)

    def sample(self, monitor: Monitor, t: float) -> None:
        rows = []
        last = self._periodic
        for p in periodic_values(monitor, self.names):
            key = (p.bus, p.device.key if p.device is not None else None, p.name)
            if last.get(key, _MISSING) == p.value:
                continue
            last[key] = p.value
            device = p.device
            rows.append((f"{t:.6f}", p.bus, device.key if device else "",
                         self.names.label(device) if device else "", p.name,
                         _csv_value(p.value), p.unit))  # fmt: skip
        if rows:
            self._writer("_periodic.csv", PERIODIC_COLUMNS).writerows(rows)
            self.stats.written += len(rows)

    def _write_events(self, monitor: Monitor, events: list[Event]) -> None:
        if not events:
            return
        rows = []
        for event in events:
            record = event_record(monitor, self.names, event)
            match = record.pop("match") or {}
            details = {
                k: v
                for k, v in record.items()
                if k not in EVENT_COLUMNS and k not in ("device", "device_key", "device_label")
            }
            rows.append(
                (f"{event.t:.6f}", event.bus, event.kind, event.severity,
                 record["device_key"] or "", record["device_label"] or "", event.message,
                 match.get("mode", ""), _csv_value(match.get("match_number")),
                 _csv_value(match.get("match_time")), _csv_value(match.get("tournament_type")),
                 json.dumps(details, sort_keys=True) if details else "")
            )  # fmt: skip
        self._writer("_events.csv", EVENT_COLUMNS).writerows(rows)
        self.stats.events += len(rows)
        self.stats.written += len(rows)

    def finish(self, monitor: Monitor) -> None:
        self._events.take(monitor)
        self._write_events(monitor, self._events.ready(None))
        end = max((b.now for b in monitor.buses.values()), default=None)
        if end is not None:
            self.sample(monitor, end)
        samples = [
            (t, bus, hb)
            for bus, match in monitor.matches.items()
            for t, hb in match.final_samples()
        ]
        samples.sort(key=lambda row: (row[0], row[1]))
        rows = [heartbeat_sample(monitor, bus, t, hb) for t, bus, hb in samples]
        extra = sorted({k for row in rows for k in row} - set(HEARTBEAT_COLUMNS))
        columns = (*HEARTBEAT_COLUMNS, *extra)
        with self.path.open("w", encoding="utf-8", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(columns)
            for row in rows:
                row["t"] = f"{row['t']:.6f}"
                writer.writerow([_csv_value(row.get(c)) for c in columns])
                self.stats.heartbeat_samples += 1
                self.stats.written += 1

    def close(self) -> None:
        files, self._files = self._files, {}
        for file, _ in files.values():
            file.close()


# ------------------------------------------------------------------ wpilog


class WpilogSink:
    """Writes entries through ``wpiutil.log`` (robotpy-wpiutil); names:

    ``/CAN/<bus>/Heartbeat/<Field>`` every heartbeat sample field (and ``DS:enabled``,
    ``DS:autonomous``, ``DS:test`` from the first bus with a heartbeat);
    ``/CAN/<bus>/Devices/<type>/<manufacturer>/<number>/<frame>/<signal>`` decoded
    signals (unit in the metadata), and beside them ``Online``, ``Label``, ``Model``,
    ``Frames``, ``FramesPerSecond``; DBC messages of no device under
    ``/CAN/<bus>/Ids/<id>/``;
    ``/CAN/<bus>/{Utilization,FramesPerSecond,ErrorFrames}``; ``/canwatch/Events``
    (one line of text each) and ``/canwatch/EventRecords`` (the same events as JSON,
    match context and device included); ``/canwatch/Source``, ``LogStartEpoch``.
    """

    def __init__(
        self, path: Path, stats: Any, time_base: TimeBase, src: Path, names: DeviceNames
    ) -> None:
        # Imported by name: mypy must pass on machines without robotpy-wpiutil.
        try:
            wpiutil = importlib.import_module("wpiutil")
            wpilog = importlib.import_module("wpiutil.log")
        except ImportError:
            raise ExportWriteError(
                "wpilog export needs robotpy-wpiutil (pip install robotpy-wpiutil)"
            ) from None
        self._log_module = wpilog
        self.stats = stats
        self.time_base = time_base
        self.names = names
        self._src = src
        self._path = path
        self._writer_class = wpiutil.DataLogWriter
        self._log: Any = None  # opened at the first frame: the header names the start
        self._entries: dict[str, Any] = {}
        self._last: dict[str, object] = {}
        self._t0: float | None = None
        self._events = EventQueue()
        self._monitor = names.monitor
        self._sampled: dict[str, int] = {}  # bus -> heartbeat samples already written
        self._known_devices: set[str] = set()  # heard: a frame of their own
        self._unanswered: set[str] = set()  # listed on commands only, Online false written
        self._ds_bus: str | None = None
        self._unflushed = 0  # approximate bytes appended since the last flush

    # --------------------------------------------------------------- plumbing
    def _open(self, t0: float | None) -> None:
        """Open the file; ``t0`` is the first frame's time (None: the log is empty)."""
        self._t0 = t0
        header = json.dumps(
            {"canwatch": __version__, "source": self._src.name, "log_start_epoch": t0}
        )
        try:
            self._log = self._writer_class(str(self._path), header)
        except RuntimeError as exc:  # wpiutil reports open failures this way
            raise ExportWriteError(f"{self.stats.out}: cannot write ({exc})") from None
        # Always one entry: a header-only file reads back with a bogus record.
        self._put("/canwatch/Source", "string", self._src.name, t0 or 0.0)
        if t0 is not None:
            self._put("/canwatch/LogStartEpoch", "double", t0, t0)

    def _us(self, t: float) -> int:
        base = 0.0 if self.time_base == "absolute" else (self._t0 or 0.0)
        return max(1, round((t - base) * 1_000_000))

    def _entry(self, name: str, kind: str, metadata: str = "") -> Any:
        entry = self._entries.get(name)
        if entry is None:
            classes = {
                "boolean": self._log_module.BooleanLogEntry,
                "int64": self._log_module.IntegerLogEntry,
                "double": self._log_module.DoubleLogEntry,
                "string": self._log_module.StringLogEntry,
            }
            entry = classes[kind](self._log, name, metadata, 1)
            self._entries[name] = entry
        return entry

    def _put(
        self, name: str, kind: str, value: Any, t: float, metadata: str = "", always: bool = False
    ) -> None:
        if not always and self._last.get(name, _MISSING) == value:
            return
        self._last[name] = value
        self._entry(name, kind, metadata).append(value, self._us(t))
        self.stats.written += 1
        # DataLogWriter keeps records in memory until flush() and stops taking more
        # (the append blocks) at 1 MiB: flush well before that.
        self._unflushed += len(value) + 16 if isinstance(value, str) else 24
        if self._unflushed >= _FLUSH_BYTES:
            self._log.flush()
            self._unflushed = 0

    # ---------------------------------------------------------------- content
    def batch(self, monitor: Monitor, frames: list[Frame], signals: SignalDecoder | None) -> None:
        self._monitor = monitor
        if self._log is None:
            self._open(frames[0].timestamp)
        self._devices_heard(monitor)
        self._events.take(monitor)
        for event in self._events.ready(frames[-1].timestamp):
            self._event(monitor, event)
        self._heartbeats(monitor)
        if signals is not None:
            for v in signals.changes(frames):
                self._signal(v)

    def sample(self, monitor: Monitor, t: float) -> None:
        for p in periodic_values(monitor, self.names):
            if p.device is None:
                name = f"/CAN/{p.bus}/{p.name}"
            else:
                name = f"{self.names.path(p.device)}/{p.name}"
            metadata = json.dumps({"unit": p.unit}) if p.unit and name not in self._entries else ""
            self._put(name, p.kind, p.value, t, metadata)

    def _devices_heard(self, monitor: Monitor) -> None:
        """``Online`` from a device's listing: false while it only receives the robot
        controller's commands (from the first one: status ``unanswered``), true from its
        first frame of its own."""
        if len(monitor.devices) == len(self._known_devices):
            return
        for key, device in monitor.devices.items():
            if key in self._known_devices:
                continue
            path = self.names.path(device) + "/Online"
            if device.first_seen is None:
                if key not in self._unanswered:
                    self._unanswered.add(key)
                    first = min((s.first_t for s in device.command_apis), default=None)
                    if first is not None:
                        self._put(path, "boolean", False, first)
                continue
            self._known_devices.add(key)
            self._put(path, "boolean", True, device.first_seen)

    def _event(self, monitor: Monitor, event: Event) -> None:
        self.stats.events += 1
        text = f"[{event.severity}] {event.kind} {event.bus}: {event.message}"
        self._put("/canwatch/Events", "string", text, event.t, always=True)
        record = event_record(monitor, self.names, event)
        self._put("/canwatch/EventRecords", "string", json.dumps(record, sort_keys=True), event.t,
                  '{"format":"json"}', always=True)  # fmt: skip
        ref = event.device
        if ref is not None and event.kind in ("device_offline", "device_online"):
            online = event.kind == "device_online"
            self._put(self.names.path(ref) + "/Online", "boolean", online, event.t)

    def _heartbeats(self, monitor: Monitor) -> None:
        for bus, match in monitor.matches.items():
            done = self._sampled.get(bus, 0)
            if done < len(match.samples):
                for t, hb in match.samples[done:]:
                    self._heartbeat(bus, t, hb)
                self._sampled[bus] = len(match.samples)

    def _heartbeat(self, bus: str, t: float, hb: Heartbeat) -> None:
        self.stats.heartbeat_samples += 1
        if self._ds_bus is None:
            self._ds_bus = bus
        prefix = f"/CAN/{bus}/Heartbeat/"
        for field, value in heartbeat_sample(self._monitor, bus, t, hb).items():
            if field in ("t", "bus"):
                continue
            if value is None:
                value, kind = "", "string"  # a time_utc the fields cannot make
            elif isinstance(value, str):
                kind = "string"
            elif isinstance(value, bool):
                kind = "boolean"
            elif isinstance(value, int):
                kind = "int64"
            else:
                value, kind = float(value), "double"
            self._put(prefix + heartbeat_entry(field), kind, value, t)
            if bus == self._ds_bus and field in _DS_ENTRIES:
                self._put(_DS_ENTRIES[field], "boolean", value, t)

    def _signal(self, v: SignalValue) -> None:
        name = f"{v.path}/{v.frame}/{v.signal}"
        # metadata only matters when the entry starts; json.dumps per value is costly
        metadata = json.dumps({"unit": v.unit}) if v.unit and name not in self._entries else ""
        value = v.value
        if v.kind == "boolean":
            self._put(name, "boolean", bool(value), v.t, metadata)
        elif v.kind == "double":
            # signals.py spells non-finite floats "nan"/"inf"/"-inf": float() reads them
            self._put(name, "double", float(value), v.t, metadata)
        else:
            self._put(name, "string", str(value), v.t, metadata)
        self.stats.signal_values += 1

    def finish(self, monitor: Monitor) -> None:
        if self._log is None:
            self._open(None)  # an empty log: a valid wpilog with no entries
            return
        self._events.take(monitor)
        for event in self._events.ready(None):
            self._event(monitor, event)
        self._heartbeats(monitor)
        for bus, match in monitor.matches.items():
            final = match.final_samples()
            if final and (not match.samples or final[-1][0] != match.samples[-1][0]):
                self._heartbeat(bus, *final[-1])
        end = max((b.now for b in monitor.buses.values()), default=self._t0 or 0.0)
        self.sample(monitor, end)

    def close(self) -> None:
        log, self._log = self._log, None
        if log is not None:
            log.flush()
            log.stop()
