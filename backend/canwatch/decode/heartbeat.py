"""The roboRIO / SystemCore universal heartbeat (id 0x01011840, 8 bytes, every 20 ms).

The official page's C struct misleads: load the payload as a BIG-endian uint64 ``v``
(d[0] most significant) and take the fields from the least significant bit up::

    bit  63    59 58    53 52    47 46  42 41  38 37  32 31 29 28 27 26 25 24 23  18 17    8 7      0
        +-------+--------+--------+------+------+------+-----+--+--+--+--+--+------+--------+--------+
        | hour  | minute | second | day  |month | year |tourn|wd|ts|au|en|rd|replay| match# | m.time |
        +-------+--------+--------+------+------+------+-----+--+--+--+--+--+------+--------+--------+
          d[0]      d[0..1]  d[1..2]  d[2]  d[2..3]  d[3]        d[4]         d[5]    d[5..6]   d[7]

Field positions come from ``shared/frc/heartbeat.json``. Observed semantics (not
documented upstream): year = (calendar year - 1900) mod 64, month is 0-based, time
of day is UTC, match time 255 outside an FMS match.

The 2027 proposal (wpilib-docs PR 3341) keeps only the flags in the heartbeat and sends
the match state and the clock in a separate, slower system information packet whose
device number is the bus number: :func:`decode_fields` reads either from its layout,
:func:`compose` makes the one :class:`Heartbeat` the rest of canwatch reads from the
two, and :class:`SystemInfo` is the packet.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass
from typing import Literal

from canwatch.spec import HeartbeatField, HeartbeatLayout

HEARTBEAT_ID = 0x01011840

Mode = Literal["disabled", "autonomous", "teleop", "test"]


@dataclass(frozen=True, slots=True)
class Heartbeat:
    """Decoded heartbeat fields; ``year`` .. ``second`` are the raw field values."""

    match_time: int
    match_number: int
    replay_number: int
    red_alliance: bool
    enabled: bool
    autonomous: bool
    test: bool
    watchdog: bool
    tournament_type: int
    year: int
    month: int
    day: int
    hour: int
    minute: int
    second: int

    @property
    def mode(self) -> Mode:
        return derive_mode(self.enabled, self.autonomous, self.test)


def derive_mode(enabled: bool, autonomous: bool, test: bool) -> Mode:
    if not enabled:
        return "disabled"
    if autonomous:
        return "autonomous"
    if test:
        return "test"
    return "teleop"


class HeartbeatError(ValueError):
    pass


def decode_heartbeat(data: bytes, layout: HeartbeatLayout) -> Heartbeat:
    """Decode one heartbeat payload; raises :class:`HeartbeatError` on a wrong length."""
    if len(data) != layout.length:
        raise HeartbeatError(f"heartbeat has {len(data)} bytes, expected {layout.length}")
    v = int.from_bytes(data, "big")
    values: dict[str, int | bool] = {}
    for f in layout.fields:
        raw = (v >> f.start) & ((1 << f.length) - 1)
        values[f.name] = bool(raw) if f.is_bool else raw
    return Heartbeat(**values)  # type: ignore[arg-type]


def decode_fields(data: bytes, fields: tuple[HeartbeatField, ...]) -> dict[str, int | bool]:
    """The named fields of a big-endian uint64 payload (no length check)."""
    v = int.from_bytes(data, "big")
    return {
        f.name: bool(raw) if f.is_bool else raw
        for f in fields
        for raw in ((v >> f.start) & ((1 << f.length) - 1),)
    }


#: what a heartbeat of the 2027 layout says before any information packet: no match
#: (match time 255), no date (day 0 is none: the clock reads as not set), tournament 0
_UNKNOWN: dict[str, int | bool] = {
    "match_time": 255, "match_number": 0, "replay_number": 0, "tournament_type": 0,
    "year": 0, "month": 0, "day": 0, "hour": 0, "minute": 0, "second": 0,
}  # fmt: skip


@dataclass(frozen=True, slots=True)
class SystemInfo:
    """The controller's system information packet (2027 proposal): the bus it was sent
    on, the match state and the clock; fields the proposal leaves open are absent."""

    bus_number: int
    values: tuple[tuple[str, int | bool], ...]

    def get(self, name: str) -> int | bool | None:
        return dict(self.values).get(name)


def decode_system_info(
    arbitration_id: int, data: bytes, fields: tuple[HeartbeatField, ...]
) -> SystemInfo:
    return SystemInfo(arbitration_id & 0x3F, tuple(decode_fields(data, fields).items()))


def compose(flags: dict[str, int | bool], info: SystemInfo | None) -> Heartbeat:
    """A 2027-layout heartbeat's flags with its bus's latest information packet."""
    values = dict(_UNKNOWN)
    if info is not None:
        values.update(info.values)
    values.update(
        (name, bool(flags.get(name, False)))
        for name in ("red_alliance", "enabled", "autonomous", "test", "watchdog")
    )
    return Heartbeat(**values)  # type: ignore[arg-type]


def encode_heartbeat(hb: Heartbeat, layout: HeartbeatLayout) -> bytes:
    """Inverse of :func:`decode_heartbeat` (for the demo robot and round trips)."""
    v = 0
    for f in layout.fields:
        raw = int(getattr(hb, f.name))
        if not 0 <= raw < (1 << f.length):
            raise HeartbeatError(f"{f.name}={raw} does not fit in {f.length} bits")
        v |= raw << f.start
    return v.to_bytes(layout.length, "big")


def calendar_year(raw_year: int, reference_year: int) -> int:
    """The calendar year nearest ``reference_year`` whose (year - 1900) % 64 == raw."""
    base = 1900 + raw_year
    k = round((reference_year - base) / 64)
    return base + 64 * k


def heartbeat_utc(hb: Heartbeat, reference_year: int) -> dt.datetime | None:
    """Time of day as a UTC datetime, or None when the fields are not a real date
    (the controller's clock before the Driver Station syncs it may be anything)."""
    try:
        return dt.datetime(
            calendar_year(hb.year, reference_year),
            hb.month + 1,
            hb.day,
            hb.hour,
            hb.minute,
            hb.second,
            tzinfo=dt.UTC,
        )
    except ValueError:
        return None
