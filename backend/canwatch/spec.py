"""Spec tables from the ``shared/`` folder, loaded once into frozen lookups.

The JSON files are the single source of truth (the frontend reads the same files);
this module only turns them into fast, read-only tables. Nothing is read at import
time: call :func:`load_spec` (cached) where the tables are needed.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from types import MappingProxyType
from typing import Any

# where the folder is (override, installed package, checkout): canwatch.resources
from canwatch.resources import SHARED_ENV as SHARED_ENV
from canwatch.resources import shared_dir as shared_dir


@dataclass(frozen=True, slots=True)
class HeartbeatField:
    name: str
    start: int  # bit position in the big-endian uint64, 0 = LSB of d[7]
    length: int
    is_bool: bool


@dataclass(frozen=True, slots=True)
class HeartbeatLayout:
    name: str
    arbitration_id: int
    length: int
    period_ms: float
    fields: tuple[HeartbeatField, ...]
    status: str = "current"  # or "proposed" (not yet in the official page)
    #: a bus is read with this layout once its heartbeat is CAN FD ("fd") or the named
    #: packet is heard on it; empty: the default layout
    selected_when: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class InfoPacket:
    """The controller's system information packet: match state, clock and bus number."""

    name: str
    arbitration_id: int  # with device number 0
    alternate_ids: tuple[int, ...]
    length: int
    period_ms: float
    fields: tuple[HeartbeatField, ...]
    status: str

    def matches(self, arbitration_id: int) -> bool:
        """Whether a 29-bit id is this packet (any device number: the bus number)."""
        base = arbitration_id & ~0x3F
        return base == self.arbitration_id or base in self.alternate_ids


@dataclass(frozen=True, slots=True)
class BusNumbering:
    """Interface names that say which bus number a controller gives them."""

    pattern: re.Pattern[str]

    def number(self, bus: str) -> int | None:
        match = self.pattern.match(bus)
        return int(match.group(1)) if match else None


@dataclass(frozen=True, slots=True)
class Broadcast:
    index: int
    name: str
    severity: str


@dataclass(frozen=True, slots=True)
class SpecTables:
    """Read-only lookups built from ``shared/frc``; names for every possible value."""

    revision: str
    device_type_names: tuple[str, ...]  # 32 entries, reserved ones "Reserved (N)"
    manufacturer_names: tuple[str, ...]  # 256 entries
    manufacturer_aliases: MappingProxyType[int, tuple[str, ...]]
    device_type_aliases: MappingProxyType[int, tuple[str, ...]]
    device_type_reserved: frozenset[int]
    manufacturer_reserved: frozenset[int]
    broadcasts: MappingProxyType[int, Broadcast]
    tournament_names: MappingProxyType[int, str]
    tournament_short: MappingProxyType[int, str]
    known_ids: MappingProxyType[int, str]
    heartbeat_layouts: tuple[HeartbeatLayout, ...]
    info_packets: tuple[InfoPacket, ...] = ()
    bus_numberings: tuple[BusNumbering, ...] = ()

    def bus_number(self, bus: str) -> int | None:
        """The number a controller gives the bus named ``bus`` (can_s3 -> 3), if any."""
        for numbering in self.bus_numberings:
            found = numbering.number(bus)
            if found is not None:
                return found
        return None

    def device_type_name(self, value: int) -> str:
        return self.device_type_names[value & 0x1F]

    def manufacturer_name(self, value: int) -> str:
        return self.manufacturer_names[value & 0xFF]

    def broadcast_name(self, index: int) -> str:
        known = self.broadcasts.get(index)
        return known.name if known else f"Reserved ({index})"

    def tournament_name(self, value: int) -> str:
        return self.tournament_names.get(value, f"Reserved ({value})")


def _reserved(ranges: list[list[int]]) -> frozenset[int]:
    return frozenset(v for lo, hi in ranges for v in range(lo, hi + 1))


def _names(entries: list[dict[str, Any]], size: int) -> tuple[str, ...]:
    by_value = {int(e["value"]): str(e["name"]) for e in entries}
    return tuple(by_value.get(v, f"Reserved ({v})") for v in range(size))


def _read_json(path: Path) -> dict[str, Any]:
    with path.open(encoding="utf-8") as f:
        data: dict[str, Any] = json.load(f)
    return data


def _fields(entries: list[dict[str, Any]]) -> tuple[HeartbeatField, ...]:
    return tuple(
        HeartbeatField(f["name"], int(f["start"]), int(f["length"]), f.get("type") == "bool")
        for f in entries
    )


def build_tables(ids: dict[str, Any], heartbeat: dict[str, Any]) -> SpecTables:
    layouts = tuple(
        HeartbeatLayout(
            name=lay["name"],
            arbitration_id=int(lay["arbitration_id"]),
            length=int(lay["length"]),
            period_ms=float(lay["period_ms"]),
            fields=_fields(lay["fields"]),
            status=str(lay.get("status", "current")),
            selected_when=tuple(lay.get("selected_when", ())),
        )
        for lay in heartbeat["layouts"]
    )
    packets = tuple(
        InfoPacket(
            name=p["name"],
            arbitration_id=int(p["arbitration_id"]),
            alternate_ids=tuple(int(i) for i in p.get("alternate_arbitration_ids", ())),
            length=int(p["length"]),
            period_ms=float(p["period_ms"]),
            fields=_fields(p["fields"]),
            status=str(p.get("status", "current")),
        )
        for p in heartbeat.get("packets", ())
    )
    numberings = tuple(
        BusNumbering(re.compile(entry["pattern"])) for entry in heartbeat.get("bus_numbers", ())
    )
    return SpecTables(
        revision=f"ids {ids['revision']}; heartbeat {heartbeat['revision']}",
        device_type_names=_names(ids["device_types"], 32),
        manufacturer_names=_names(ids["manufacturers"], 256),
        manufacturer_aliases=MappingProxyType(
            {int(m["value"]): tuple(m["aliases"]) for m in ids["manufacturers"] if m.get("aliases")}
        ),
        device_type_aliases=MappingProxyType(
            {int(d["value"]): tuple(d["aliases"]) for d in ids["device_types"] if d.get("aliases")}
        ),
        device_type_reserved=_reserved(ids["device_type_reserved"]),
        manufacturer_reserved=_reserved(ids["manufacturer_reserved"]),
        broadcasts=MappingProxyType(
            {
                int(b["value"]): Broadcast(int(b["value"]), b["name"], b["severity"])
                for b in ids["broadcasts"]
            }
        ),
        tournament_names=MappingProxyType(
            {int(t["value"]): t["name"] for t in ids["tournament_types"]}
        ),
        tournament_short=MappingProxyType(
            {int(t["value"]): t["short"] for t in ids["tournament_types"]}
        ),
        known_ids=MappingProxyType(
            {int(k["arbitration_id"]): k["name"] for k in ids.get("known_ids", [])}
        ),
        heartbeat_layouts=layouts,
        info_packets=packets,
        bus_numberings=numberings,
    )


@lru_cache(maxsize=4)
def load_spec(root: Path | None = None) -> SpecTables:
    """Load ``frc/ids.json`` and ``frc/heartbeat.json`` once (per folder)."""
    base = (root or shared_dir()) / "frc"
    return build_tables(_read_json(base / "ids.json"), _read_json(base / "heartbeat.json"))
