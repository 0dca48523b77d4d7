"""The roster: the devices a team expects on its buses, from a TOML file.

::

    # robot.toml
    [[device]]
    bus = "can_s0"
    device_type = 2            # or a name: "Motor Controller"
    manufacturer = 5           # or a name: "REV Robotics" (aliases allowed)
    device_number = 12
    name = "Left drive leader"
    model = "SPARK MAX"        # optional
    pdh_channel = 9            # optional: the PDH / PDP channel that powers it
    can_order = 3              # optional: its place along the CAN wire (1 = next to
                               # the robot controller), for "everything after X went silent"

Names resolve through the spec tables (``shared/frc/ids.json``), case-insensitive.
Numbers are accepted in the full field ranges, reserved ones included, because the
manufacturer table grows every season and a roster must not wait for our spec file.

Errors name the file and the line. tomllib's own messages carry the position;
for everything found after parsing (tomllib keeps no positions) the N-th
``[[device]]`` table is mapped to the N-th ``[[device]]`` header in the text, and a
key to its ``key =`` line inside that table.
"""

from __future__ import annotations

import difflib
import os
import re
import tomllib
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from canwatch.inputs import InputFileError, read_input_file
from canwatch.spec import SpecTables, load_spec

DEVICE_TYPE_RANGE = (0, 31)  # the 5-bit field; 0 (Broadcast) is then refused: not a device
MANUFACTURER_RANGE = (0, 255)
DEVICE_NUMBER_RANGE = (0, 63)

_REQUIRED = ("bus", "device_type", "manufacturer", "device_number", "name")
_KEYS = (*_REQUIRED, "model", "pdh_channel", "can_order")
PDH_CHANNEL_RANGE = (0, 23)  # a PDH has 24 channels, a PDP 16 (0-15)
CAN_ORDER_RANGE = (1, 1000)

RosterKey = tuple[str, int, int, int]  # bus, device_type, manufacturer, device_number


class RosterError(ValueError):
    """A roster that cannot be used; ``str()`` is ``file:line: message``."""

    def __init__(self, source: str, line: int | None, message: str) -> None:
        self.source = source
        self.line = line
        self.message = message
        where = source if line is None else f"{source}:{line}"
        super().__init__(f"{where}: {message}")


@dataclass(frozen=True, slots=True)
class RosterEntry:
    bus: str
    device_type: int
    manufacturer: int
    device_number: int
    name: str
    model: str | None = None
    pdh_channel: int | None = None
    can_order: int | None = None

    @property
    def key(self) -> RosterKey:
        return (self.bus, self.device_type, self.manufacturer, self.device_number)


class Roster:
    """The expected devices, in file order, looked up by (bus, type, manufacturer, number)."""

    __slots__ = ("_buses", "_by_key", "entries")

    def __init__(self, entries: Iterable[RosterEntry] = ()) -> None:
        self.entries: tuple[RosterEntry, ...] = tuple(entries)
        self._by_key: dict[RosterKey, RosterEntry] = {}
        for e in self.entries:
            if e.key in self._by_key:
                raise ValueError(f"duplicate roster device {e.key}")
            self._by_key[e.key] = e
        self._buses = frozenset(e.bus for e in self.entries)

    def lookup(
        self, bus: str, device_type: int, manufacturer: int, device_number: int
    ) -> RosterEntry | None:
        return self._by_key.get((bus, device_type, manufacturer, device_number))

    def buses(self) -> frozenset[str]:
        """The buses the roster names devices on."""
        return self._buses

    def for_bus(self, bus: str) -> tuple[RosterEntry, ...]:
        return tuple(e for e in self.entries if e.bus == bus)

    def __len__(self) -> int:
        return len(self.entries)

    def __iter__(self) -> Iterator[RosterEntry]:
        return iter(self.entries)

    def __repr__(self) -> str:
        return f"Roster({len(self.entries)} devices on {sorted(self._buses)})"


# ---------------------------------------------------------------- loading
def load_roster(path: str | os.PathLike[str], spec: SpecTables | None = None) -> Roster:
    """Read and check a roster file; any problem is a :class:`RosterError`."""
    source = os.fspath(path)
    try:
        raw = read_input_file(Path(path), "roster file")
    except InputFileError as exc:
        # the message already names the file: keep the reason after it
        raise RosterError(source, None, str(exc).split(": ", 1)[-1]) from None
    try:
        # utf-8-sig: Windows Notepad saves a BOM, which tomllib would reject
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise RosterError(source, line, f"not UTF-8 text ({exc.reason})") from None
    return parse_roster(text, source, spec)


def parse_roster(
    text: str, source_name: str = "<roster>", spec: SpecTables | None = None
) -> Roster:
    """Parse roster TOML ``text``; ``source_name`` is used in error messages."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise RosterError(
            source_name, _toml_error_line(str(exc), text), f"invalid TOML: {exc}"
        ) from None
    except RecursionError:  # tables or arrays nested thousands deep
        raise RosterError(source_name, None, "invalid TOML: nested too deeply") from None
    return _Parser(text, source_name, spec or load_spec()).roster(doc)


_TOML_POS = re.compile(r"\(at line (\d+), column \d+\)")


def _toml_error_line(message: str, text: str) -> int | None:
    m = _TOML_POS.search(message)
    if m:
        return int(m.group(1))
    if "end of document" in message:
        return max(1, len(text.splitlines()))
    return None


def _norm(name: str) -> str:
    """Name comparison key: case-insensitive, runs of spaces count as one."""
    return " ".join(name.split()).casefold()


def _names(spec: SpecTables) -> tuple[dict[str, int], dict[str, int]]:
    """Name -> value for device types and manufacturers ("Reserved (N)" left out)."""
    types = {
        _norm(n): v
        for v, n in enumerate(spec.device_type_names)
        if v not in spec.device_type_reserved and not n.startswith("Reserved")
    }
    makers = {
        _norm(n): v
        for v, n in enumerate(spec.manufacturer_names)
        if v not in spec.manufacturer_reserved and not n.startswith("Reserved")
    }
    for v, aliases in spec.manufacturer_aliases.items():
        for alias in aliases:
            makers.setdefault(_norm(alias), v)
    for v, aliases in spec.device_type_aliases.items():  # older docs' names
        for alias in aliases:
            types.setdefault(_norm(alias), v)
    return types, makers


def _quoted_key(key: str) -> str:
    k = re.escape(key)
    return rf"(?:{k}|\"{k}\"|'{k}')"


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)  # TOML true is not 1


class _Lines:
    """Where things are in the text: tomllib keeps no positions."""

    _HEADER = re.compile(r"^\s*\[")
    _DEVICE = re.compile(r"^\s*\[\[\s*" + _quoted_key("device") + r"\s*\]\]\s*(?:#.*)?$")

    def __init__(self, text: str) -> None:
        self.lines = text.splitlines()
        self.headers = [i for i, s in enumerate(self.lines, 1) if self._HEADER.match(s)]
        self.devices = [i for i, s in enumerate(self.lines, 1) if self._DEVICE.match(s)]

    def device(self, index: int, count: int) -> int | None:
        """Line of the index-th [[device]] header (when headers and tables agree)."""
        if len(self.devices) == count:
            return self.devices[index]
        return self.top_key("device")  # e.g. device = [{...}, ...]: the key's line

    def device_key(self, index: int, count: int, key: str) -> int | None:
        """Line of ``key`` inside the index-th device table, else the table's line."""
        start = self.device(index, count)
        if start is None or len(self.devices) != count:
            return start
        end = next((h for h in self.headers if h > start and not self._sub(h)), len(self.lines) + 1)
        pattern = re.compile(
            r"^\s*(?:" + _quoted_key(key) + r"\s*[=.]"  # key = / key.sub =
            r"|\[+\s*" + _quoted_key("device") + r"\s*\.\s*" + _quoted_key(key) + r")"
        )
        for n in range(start + 1, end):
            if pattern.match(self.lines[n - 1]):
                return n
        return start

    def _sub(self, line: int) -> bool:
        """A [device.x] header: still inside the device table above it."""
        return (
            re.match(r"^\s*\[+\s*" + _quoted_key("device") + r"\s*\.", self.lines[line - 1])
            is not None
        )

    def top_key(self, key: str) -> int | None:
        """Line of a top-level ``key = ...`` or ``[key]`` (before any table header)."""
        first_header = self.headers[0] if self.headers else len(self.lines) + 1
        assign = re.compile(r"^\s*" + _quoted_key(key) + r"\s*[=.]")
        for n, s in enumerate(self.lines, 1):
            if n < first_header and assign.match(s):
                return n
        table = re.compile(r"^\s*\[+\s*" + _quoted_key(key) + r"\s*[\].]")
        for n in self.headers:
            if table.match(self.lines[n - 1]):
                return n
        return None


class _Parser:
    def __init__(self, text: str, source: str, spec: SpecTables) -> None:
        self.source = source
        self.spec = spec
        self.lines = _Lines(text)
        self.type_names, self.maker_names = _names(spec)
        # normalised -> as spelled in the spec, for "did you mean" hints
        self.spelled = {_norm(n): n for n in (*spec.device_type_names, *spec.manufacturer_names)}
        for table in (spec.manufacturer_aliases, spec.device_type_aliases):
            for aliases in table.values():
                self.spelled.update({_norm(a): a for a in aliases})

    def error(self, line: int | None, message: str) -> RosterError:
        return RosterError(self.source, line, message)

    def roster(self, doc: dict[str, Any]) -> Roster:
        for key in doc:
            if key != "device":
                raise self.error(
                    self.lines.top_key(key),
                    f"unknown top-level key {key!r}: a roster holds only [[device]] tables",
                )
        devices = doc.get("device", [])
        if isinstance(devices, dict):
            raise self.error(
                self.lines.top_key("device"), "write [[device]] (two brackets) for each device"
            )
        if not isinstance(devices, list) or not all(isinstance(d, dict) for d in devices):
            raise self.error(self.lines.top_key("device"), "'device' must be [[device]] tables")
        entries: list[RosterEntry] = []
        seen: dict[RosterKey, int] = {}
        for i, table in enumerate(devices):
            entry = self.entry(i, len(devices), table)
            first = seen.get(entry.key)
            if first is not None:
                at = self.lines.device(first, len(devices))
                where = f" (line {at})" if at is not None else ""
                raise self.error(
                    self.lines.device(i, len(devices)),
                    f"device #{i + 1} ({entry.name!r}): same bus, device_type, manufacturer and "
                    f"device_number as device #{first + 1} ({entries[first].name!r}){where}",
                )
            seen[entry.key] = i
            entries.append(entry)
        return Roster(entries)

    def entry(self, i: int, count: int, table: dict[str, Any]) -> RosterEntry:
        name = table.get("name")
        label = f"device #{i + 1}" + (
            f" ({name.strip()!r})" if isinstance(name, str) and name.strip() else ""
        )

        def fail(key: str | None, problem: str) -> RosterError:
            line = (
                self.lines.device(i, count) if key is None else self.lines.device_key(i, count, key)
            )
            return self.error(line, f"{label}: {problem}")

        for key in table:
            if key not in _KEYS:
                close = difflib.get_close_matches(key, _KEYS, n=1)
                hint = f"; did you mean {close[0]!r}?" if close else f" (keys: {', '.join(_KEYS)})"
                raise fail(key, f"unknown key {key!r}{hint}")
        for key in _REQUIRED:
            if key not in table:
                raise fail(None, f"missing {key!r}")

        bus = table["bus"]
        if not isinstance(bus, str) or not bus:
            raise fail("bus", 'bus must be a bus name such as "can_s0"')
        if bus != "".join(bus.split()):
            raise fail("bus", f"bus {bus!r} contains spaces: it would never match a frame's bus")

        device_type = self.number_or_name(
            table["device_type"],
            self.type_names,
            DEVICE_TYPE_RANGE,
            "device_type",
            lambda problem: fail("device_type", problem),
        )
        if device_type == 0:  # by number or by name ("Broadcast Messages")
            raise fail("device_type", "device_type 0 is Broadcast, not a device")
        manufacturer = self.number_or_name(
            table["manufacturer"],
            self.maker_names,
            MANUFACTURER_RANGE,
            "manufacturer",
            lambda problem: fail("manufacturer", problem),
        )

        number = table["device_number"]
        lo, hi = DEVICE_NUMBER_RANGE
        if not _is_int(number):
            raise fail(
                "device_number", f"device_number must be a whole number {lo}-{hi}, not {number!r}"
            )
        if not lo <= number <= hi:
            raise fail("device_number", f"device_number {number} out of range {lo}-{hi}")

        name = table["name"]
        if not isinstance(name, str):
            raise fail("name", f"name must be text, not {name!r}")
        if not name.strip():
            raise fail("name", "name is empty")

        model = table.get("model")
        if model is not None and not isinstance(model, str):
            raise fail("model", f"model must be text, not {model!r}")
        if model is not None and not model.strip():
            raise fail("model", "model is empty (leave it out instead)")

        extra: dict[str, int | None] = {}
        for key, (lo, hi), what in (
            ("pdh_channel", PDH_CHANNEL_RANGE, "the PDH/PDP channel that powers it"),
            ("can_order", CAN_ORDER_RANGE, "its place along the CAN wire"),
        ):
            value = table.get(key)
            if value is not None and (not _is_int(value) or not lo <= value <= hi):
                raise fail(key, f"{key} ({what}) must be a whole number {lo}-{hi}, not {value!r}")
            extra[key] = value
        return RosterEntry(
            bus,
            device_type,
            manufacturer,
            number,
            name.strip(),
            model.strip() if model else None,
            extra["pdh_channel"],
            extra["can_order"],
        )

    def number_or_name(
        self,
        value: Any,
        names: dict[str, int],
        bounds: tuple[int, int],
        what: str,
        fail: Callable[[str], RosterError],
    ) -> int:
        lo, hi = bounds
        if _is_int(value):
            if not lo <= value <= hi:
                raise fail(f"{what} {value} out of range {lo}-{hi}")
            return int(value)
        if isinstance(value, str):
            found = names.get(_norm(value))
            if found is not None:
                return found
            if value.strip().isdigit():
                raise fail(f"{what} {value!r} is quoted: write the number without quotes")
            close = difflib.get_close_matches(_norm(value), list(names), n=1, cutoff=0.6)
            hint = f"; did you mean {self.spelled.get(close[0], close[0])!r}?" if close else ""
            raise fail(f"unknown {what} name {value!r}{hint}")
        raise fail(f"{what} must be a number {lo}-{hi} or a name, not {value!r}")
