"""Who sends an api: the device (status, response) or the robot controller (command,
request, broadcast), from ``shared/frc/traffic.json``.

The monitor asks once per new arbitration id (the answer is cached in its ``IdStats``),
never per frame. An api the table does not list is ``"unknown"``: its direction is not
public, and the monitor treats it conservatively (the file's ``unknown_rule``: its frames
count as the device's own only once periodic, and only when the robot controller sends
that address no known command).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, Final, Literal

from canwatch.decode.model import ApiRange, parse_api_range
from canwatch.spec import shared_dir

Direction = Literal["status", "response", "command", "request", "broadcast", "unknown"]
DIRECTIONS: Final[tuple[Direction, ...]] = (
    "status",
    "response",
    "command",
    "request",
    "broadcast",
    "unknown",
)
#: Frames the device itself sends: evidence that it is there.
OWN: Final = frozenset({"status", "response"})
#: Frames the robot controller (or a tool on the bus) sends to the address.
HOST: Final = frozenset({"command", "request", "broadcast"})


class TrafficError(ValueError):
    """traffic.json is inconsistent (an api in two entries)."""


@dataclass(frozen=True, slots=True)
class TrafficEntry:
    manufacturer: int
    device_types: frozenset[int] | None  # None: every device type of the manufacturer
    apis: tuple[ApiRange, ...]
    direction: Direction
    name: str
    source: str

    def covers(self, device_type: int, api_id: int) -> bool:
        if self.device_types is not None and device_type not in self.device_types:
            return False
        return any(lo <= api_id <= hi for lo, hi in self.apis)


class TrafficTable:
    """Directions by (device type, manufacturer, api id); unlisted apis are unknown."""

    def __init__(self, entries: tuple[TrafficEntry, ...], revision: str = "") -> None:
        self.entries = entries
        self.revision = revision
        self._by_mfr: dict[int, list[TrafficEntry]] = {}
        for e in entries:
            self._by_mfr.setdefault(e.manufacturer, []).append(e)
        self._memo: dict[tuple[int, int, int], TrafficEntry | None] = {}

    def entry(self, device_type: int, manufacturer: int, api_id: int) -> TrafficEntry | None:
        key = (device_type, manufacturer, api_id)
        try:
            return self._memo[key]
        except KeyError:
            pass
        found = None
        for e in self._by_mfr.get(manufacturer, ()):
            if e.covers(device_type, api_id):
                found = e
                break
        if len(self._memo) < 65_536:  # bounded: 32 x 256 x 1024 keys are possible
            self._memo[key] = found
        return found

    def direction(self, device_type: int, manufacturer: int, api_id: int) -> Direction:
        e = self.entry(device_type, manufacturer, api_id)
        return e.direction if e is not None else "unknown"

    def has_commands(self, device_type: int, manufacturer: int) -> bool:
        """Does the table know any command for this device type and manufacturer?"""
        return any(
            e.direction == "command" and (e.device_types is None or device_type in e.device_types)
            for e in self._by_mfr.get(manufacturer, ())
        )


def build_table(doc: dict[str, Any]) -> TrafficTable:
    entries = tuple(
        TrafficEntry(
            manufacturer=int(e["manufacturer"]),
            device_types=frozenset(int(t) for t in e["device_types"])
            if "device_types" in e
            else None,
            apis=tuple(parse_api_range(a) for a in e["apis"]),
            direction=e["direction"],
            name=str(e["name"]),
            source=str(e["source"]),
        )
        for e in doc["entries"]
    )
    _check_disjoint(entries)
    return TrafficTable(entries, str(doc.get("revision", "")))


def _check_disjoint(entries: tuple[TrafficEntry, ...]) -> None:
    """No (device type, manufacturer, api) in two entries: the table must not disagree
    with itself."""
    for i, a in enumerate(entries):
        for b in entries[i + 1 :]:
            if a.manufacturer != b.manufacturer:
                continue
            if (
                a.device_types is not None
                and b.device_types is not None
                and not a.device_types & b.device_types
            ):
                continue
            for lo, hi in a.apis:
                for lo2, hi2 in b.apis:
                    if lo <= hi2 and lo2 <= hi:
                        raise TrafficError(
                            f"traffic.json: api 0x{max(lo, lo2):03X} of manufacturer "
                            f"{a.manufacturer} is in two entries ({a.name!r}, {b.name!r})"
                        )


@lru_cache(maxsize=4)
def load_traffic(root: Path | None = None) -> TrafficTable:
    """``frc/traffic.json`` under ``root`` (default: the shared folder), loaded once."""
    path = (root or shared_dir()) / "frc" / "traffic.json"
    with path.open(encoding="utf-8") as f:
        doc = json.load(f)
    return build_table(doc)
