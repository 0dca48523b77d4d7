"""Events (history) and active alarms (conditions holding now), on log time.

Every event carries the device it is about and the match context of its bus (from
the latest heartbeat), so "SPARK 12 offline" can be read as "... in Q42 teleop, T-45 s".
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any, Literal

from canwatch.timefmt import hex_id, iso_utc

Severity = Literal["critical", "warning", "info"]
SEVERITY_RANK: dict[str, int] = {"critical": 0, "warning": 1, "info": 2}
#: Kind-specific event fields that are log times: each also goes out as ``<name>_utc``.
_TIME_FIELDS = ("last_seen", "last_heartbeat", "first_seen")


@dataclass(frozen=True, slots=True)
class DeviceRef:
    bus: str
    device_type: int
    manufacturer: int
    device_number: int
    name: str | None = None
    #: how people name it at the time of the event ("SPARK MAX/Flex #12"); the key is
    #: what stays the same
    label: str = ""

    @property
    def key(self) -> str:
        return f"{self.bus}/{self.device_type}/{self.manufacturer}/{self.device_number}"

    def to_dict(self) -> dict[str, Any]:
        return {
            "key": self.key,
            "bus": self.bus,
            "device_type": self.device_type,
            "manufacturer": self.manufacturer,
            "device_number": self.device_number,
            "name": self.name,
            "label": self.label or f"{self.key}",
        }


@dataclass(frozen=True, slots=True)
class MatchContext:
    mode: str
    match_number: int
    match_time: int
    tournament_type: int
    tournament_short: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {
            "mode": self.mode,
            "match_number": self.match_number,
            "match_time": self.match_time,
            "tournament_type": self.tournament_type,
        }

    def describe(self) -> str:
        """E.g. ``Q42 teleop, T-45 s``; no match number outside an FMS match."""
        parts = []
        if self.match_number:
            parts.append(f"{self.tournament_short or 'M'}{self.match_number}")
        parts.append(self.mode)
        text = " ".join(parts)
        if self.match_time != 255:
            text += f", T-{self.match_time} s"
        return text


@dataclass(slots=True)
class Event:
    seq: int
    t: float
    bus: str
    kind: str
    severity: Severity
    message: str
    device: DeviceRef | None
    match: MatchContext | None
    fields: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "seq": self.seq,
            "t": self.t,
            "t_utc": iso_utc(self.t),
            "bus": self.bus,
            "kind": self.kind,
            "severity": self.severity,
            "message": self.message,
            "device": self.device.to_dict() if self.device else None,
            "match": self.match.to_dict() if self.match else None,
        }
        out.update(self.fields)
        # kind-specific times and ids in script-friendly forms too (docs/protocol.md)
        for name in _TIME_FIELDS:
            value = self.fields.get(name)
            if isinstance(value, float | int) and not isinstance(value, bool):
                out[f"{name}_utc"] = iso_utc(float(value))
        arb = self.fields.get("arbitration_id")
        if isinstance(arb, int) and not isinstance(arb, bool):
            out["arbitration_id_hex"] = hex_id(arb, arb > 0x7FF)
        return out


@dataclass(slots=True)
class Alarm:
    key: str
    kind: str
    severity: Severity
    since: float
    bus: str
    message: str
    device: DeviceRef | None
    match: MatchContext | None

    def to_dict(self) -> dict[str, Any]:
        return {
            "key": self.key,
            "kind": self.kind,
            "severity": self.severity,
            "since": self.since,
            "since_utc": iso_utc(self.since),
            "bus": self.bus,
            "message": self.message,
            "device": self.device.to_dict() if self.device else None,
            "match": self.match.to_dict() if self.match else None,
        }


class EventLog:
    """The event history, with increasing ``seq`` and 1 s folding of repeats.

    Folding (same ``fold_key`` within ``fold_window`` s of the first) bumps ``count`` on
    the existing event instead of adding one, so an error-frame storm cannot flood the
    history; the folded event is reported again as changed (same ``seq``).

    ``maxlen`` None (``canwatch analyze`` and ``export``) keeps every event: a report
    lists them all, and a device's ``outages`` always agree with its events. The live
    server passes a bound (``Settings.event_history``); the oldest events then go first
    and :attr:`dropped` counts them, so every answer can say what it no longer holds.
    """

    def __init__(self, maxlen: int | None = None) -> None:
        self.events: deque[Event] = deque(maxlen=maxlen)
        self.maxlen = maxlen
        self.total = 0
        self._seq = 0
        self._folds: dict[str, Event] = {}
        # new or re-counted since the last drain, by seq: an event counted again and
        # again (a storm folding into one) is in here once. A consumer that never
        # drains (analyze: the report lists the history) turns it off.
        self.changed: dict[int, Event] = {}
        self.track_changes = True

    @property
    def dropped(self) -> int:
        """Events the bounded history had to let go (oldest first) since the start."""
        return self.total - len(self.events)

    def emit(
        self,
        t: float,
        bus: str,
        kind: str,
        severity: Severity,
        message: str,
        device: DeviceRef | None = None,
        match: MatchContext | None = None,
        fold_key: str | None = None,
        fold_window: float = 1.0,
        **fields: Any,
    ) -> Event:
        if fold_key is not None:
            prev = self._folds.get(fold_key)
            if prev is not None and 0.0 <= t - prev.t <= fold_window:
                prev.fields["count"] = int(prev.fields.get("count", 1)) + 1
                if self.track_changes:
                    self.changed[prev.seq] = prev
                return prev
        self._seq += 1
        self.total += 1
        if fold_key is not None:
            fields.setdefault("count", 1)
        event = Event(self._seq, t, bus, kind, severity, message, device, match, fields)
        if fold_key is not None:
            self._folds[fold_key] = event
            if len(self._folds) > 1024:  # folding is best effort; bound the index
                self._folds.clear()
                self._folds[fold_key] = event
        self.events.append(event)
        if self.track_changes:
            self.changed[event.seq] = event
        return event

    def drain_changed(self) -> list[Event]:
        changed, self.changed = self.changed, {}
        return sorted(changed.values(), key=lambda e: e.seq)

    def sorted_by_time(self) -> list[Event]:
        return sorted(self.events, key=lambda e: (e.t, e.seq))


class ActiveAlarms:
    """Conditions that hold now, keyed by a stable string; ``version`` bumps on change."""

    def __init__(self) -> None:
        self.alarms: dict[str, Alarm] = {}
        self.version = 0

    def raise_alarm(self, alarm: Alarm) -> None:
        self.alarms[alarm.key] = alarm
        self.version += 1

    def clear(self, key: str) -> Alarm | None:
        alarm = self.alarms.pop(key, None)
        if alarm is not None:
            self.version += 1
        return alarm

    def __contains__(self, key: str) -> bool:
        return key in self.alarms

    def ordered(self) -> list[Alarm]:
        return sorted(self.alarms.values(), key=lambda a: (SEVERITY_RANK[a.severity], a.since))

    def keys(self) -> Iterable[str]:
        return self.alarms.keys()
