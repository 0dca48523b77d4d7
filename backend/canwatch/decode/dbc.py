"""``--dbc FILE|DIR`` decoding through cantools: one decoder for every DBC the user gives.

Vendors ship one DBC per device (REV: SPARK, encoder, servo hub; Redux: canandmag,
canandgyro, ...), so ``--dbc`` may be given many times and may name a folder (every
``*.dbc`` in it, sorted). All files form ONE decoder; a frame id that two messages
define (in two files, or twice in one) is an error naming both places.

A DBC message matches a frame in this order:

1. by full arbitration id and frame format (``BO_ 2214925440 ...`` = 0x84041480 |
   the extended flag; a message without the flag matches 11-bit frames only);
2. by id with the device number masked out (``id & ~0x3F``), from messages written
   for device number 0: the FRC convention (REV's DBCs) for "every device of this
   type + manufacturer + api";
3. when the file is bound to a device type + manufacturer (``load_dbc(path,
   device_type=2, manufacturer=5)``), by api id: a message whose id is at most 0x3FF
   IS an api id; a larger id contributes its api id field (``id >> 6 & 0x3FF``).

Known dialects are read with a one-line warning in :attr:`DbcDecoder.warnings`:
Redux Robotics' DBCs write message comments as ``CM_ BO_ <id> <name> "...";`` (the
standard has no name there), which cantools refuses; the name is dropped. A DBC that
cannot be read is a :class:`DbcError` naming the file, line and column
(``robot.dbc:7:49: invalid syntax ...``); cantools' semantic errors (overlapping
signals) name the line of the message they are about.

DBC bit numbering and byte orders (``@1`` little endian, ``@0`` big endian with the
start bit = MSB) are the ones :mod:`canwatch.decode.signals` uses.
"""

from __future__ import annotations

import importlib
import importlib.util
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final, Literal

from canwatch.decode.can_id import decode_id
from canwatch.decode.signals import Value
from canwatch.inputs import InputFileError, read_input_file
from canwatch.text import printable

DEVICE_MASK = 0x1FFFFFC0  # everything but the 6-bit device number
CAN_EFF_MASK = 0x1FFFFFFF
CAN_EFF_FLAG = 0x80000000

#: Redux's message comment: CM_ BO_ <id> <name> "<text>";
_REDUX_COMMENT: Final = re.compile(
    rb"^([ \t]*CM_\s+BO_\s+\d+)\s+[A-Za-z_][A-Za-z0-9_]*(\s+\")", re.M
)
_BO_LINE: Final = re.compile(rb"^[ \t]*BO_\s+(\d+)\s+([A-Za-z_][A-Za-z0-9_]*)\s*:", re.M)
_MESSAGE_IN_ERROR: Final = re.compile(r"in message '?([A-Za-z_][A-Za-z0-9_]*)'?")
#: DBC files one decoder takes (a folder of a robot's vendor DBCs is a dozen).
MAX_DBC_FILES: Final = 256


class DbcError(ValueError):
    """The DBC files cannot be used; the message is one line naming the file."""


def cantools_available() -> bool:
    return importlib.util.find_spec("cantools") is not None


def _cantools() -> Any:
    try:
        return importlib.import_module("cantools")
    except ImportError as e:  # pragma: no cover - cantools is a required dependency
        raise DbcError("--dbc needs cantools: pip install cantools") from e


def _plain(value: Any) -> Value:
    if isinstance(value, bool | int | float | str):
        return value
    name = getattr(value, "name", None)  # cantools NamedSignalValue (a choice)
    if isinstance(name, str):
        return name
    return str(value)


@dataclass(frozen=True, slots=True)
class DbcMessage:
    """A cantools message and where it was defined (for errors and the report)."""

    message: Any
    path: str
    line: int

    @property
    def where(self) -> str:
        return f"{self.path}:{self.line}"


@dataclass(slots=True)
class DbcDecoder:
    """Every message of every DBC file given; see the module docstring for matching."""

    path: str  # the files, joined with ", " (for messages)
    device_type: int | None = None
    manufacturer: int | None = None
    files: tuple[str, ...] = ()
    warnings: list[str] = field(default_factory=list)
    _by_id: dict[tuple[int, bool], DbcMessage] = field(default_factory=dict, repr=False)
    _by_base: dict[int, DbcMessage] = field(default_factory=dict, repr=False)
    _by_api: dict[int, DbcMessage] = field(default_factory=dict, repr=False)

    def add(self, message: Any, path: str = "", line: int = 0) -> None:
        """Add one message; DbcError if its frame id is already defined."""
        raw = int(message.frame_id)
        extended = bool(getattr(message, "is_extended_frame", raw > 0x7FF))
        frame_id = raw & CAN_EFF_MASK
        entry = DbcMessage(message, path or self.path, line)
        key = (frame_id, extended)
        first = self._by_id.get(key)
        if first is not None:
            raise DbcError(
                f"message 0x{frame_id:0{8 if extended else 3}X} is defined twice: "
                f"{first.message.name} at {first.where} and {message.name} at {entry.where}"
            )
        self._by_id[key] = entry
        if extended and frame_id & 0x3F == 0:
            self._by_base.setdefault(frame_id & DEVICE_MASK, entry)
        api = frame_id if frame_id <= 0x3FF else (frame_id >> 6) & 0x3FF
        self._by_api.setdefault(api, entry)

    @property
    def message_names(self) -> tuple[str, ...]:
        return tuple(str(m.message.name) for m in self._by_id.values())

    def __len__(self) -> int:
        return len(self._by_id)

    def entry_for(self, arbitration_id: int, extended: bool = True) -> DbcMessage | None:
        arb = arbitration_id & CAN_EFF_MASK
        found = self._by_id.get((arb, extended))
        if found is not None or not extended:
            return found
        found = self._by_base.get(arb & DEVICE_MASK)
        if found is not None:
            return found
        if self.device_type is None or self.manufacturer is None:
            return None
        f = decode_id(arb)
        if (f.device_type, f.manufacturer) != (self.device_type, self.manufacturer):
            return None
        return self._by_api.get(f.api_id)

    def message_for(self, arbitration_id: int, extended: bool = True) -> Any | None:
        """The cantools ``Message`` for a frame, or ``None``."""
        entry = self.entry_for(arbitration_id, extended)
        return entry.message if entry is not None else None

    def decode(self, arbitration_id: int, data: bytes, extended: bool = True) -> dict[str, Value]:
        """Signals of a matching message; what fits of a short payload; never raises."""
        message = self.message_for(arbitration_id, extended)
        if message is None:
            return {}
        try:
            decoded = message.decode(bytes(data), decode_choices=True, allow_truncated=True)
        except Exception:  # cantools raises several types on odd payloads
            return {}
        if not isinstance(decoded, dict):
            return {}
        return {str(k): _plain(v) for k, v in decoded.items()}

    def units(self, arbitration_id: int, extended: bool = True) -> dict[str, str]:
        message = self.message_for(arbitration_id, extended)
        if message is None:
            return {}
        return {str(s.name): str(s.unit) for s in message.signals if s.unit}

    def signal_kinds(
        self, arbitration_id: int, extended: bool = True
    ) -> dict[str, Literal["boolean", "double", "string"]]:
        """Each signal's export type: "string" (named choices), "boolean" (1 bit,
        unscaled) or "double"."""
        message = self.message_for(arbitration_id, extended)
        if message is None:
            return {}
        out: dict[str, Literal["boolean", "double", "string"]] = {}
        for s in message.signals:
            if s.choices:
                out[str(s.name)] = "string"
            elif s.length == 1 and s.scale == 1 and s.offset == 0:
                out[str(s.name)] = "boolean"
            else:
                out[str(s.name)] = "double"
        return out

    def expected_period_ms(self, arbitration_id: int, extended: bool = True) -> float | None:
        """The message's cycle time (``GenMsgCycleTime``), if the DBC gives one."""
        message = self.message_for(arbitration_id, extended)
        cycle = getattr(message, "cycle_time", None) if message is not None else None
        return float(cycle) if cycle else None


def dbc_files(paths: Iterable[Path | str]) -> list[Path]:
    """The DBC files named: files as given, folders as their ``*.dbc`` (sorted)."""
    out: list[Path] = []
    for raw in paths:
        path = Path(raw)
        if path.is_dir():
            found = sorted(p for p in path.iterdir() if p.suffix.lower() == ".dbc")
            if not found:
                raise DbcError(f"{printable(str(path), None)}: no .dbc files in this folder")
            out.extend(found)
        else:
            out.append(path)
    if len(out) > MAX_DBC_FILES:
        raise DbcError(f"{len(out)} DBC files: more than {MAX_DBC_FILES}")
    return out


def _read(path: Path, warnings: list[str]) -> tuple[str, bytes]:
    """The file's text for cantools (dialects rewritten), and its raw bytes."""
    label = printable(str(path), None)
    if not path.exists():
        raise DbcError(f"{label}: no such file")
    try:
        raw = read_input_file(path, "DBC file")
    except InputFileError as e:
        raise DbcError(str(e)) from None
    fixed, count = _REDUX_COMMENT.subn(rb"\1\2", raw)
    if count:
        warnings.append(
            f"{label}: read {count} 'CM_ BO_ <id> <name> \"...\"' comment lines "
            "(Redux Robotics' dialect) as standard message comments"
        )
    # cp1252 as cantools reads DBC files; its five unassigned bytes never fail
    return fixed.decode("cp1252", errors="replace"), raw


def _position(exc: Exception, raw: bytes) -> tuple[int, int, str]:
    """(line, column, reason) of a cantools error; line 0 when it has none."""
    inner = getattr(exc, "e_dbc", None) or exc
    line = getattr(inner, "line", None)
    column = getattr(inner, "column", None)
    text = str(inner)
    if isinstance(line, int) and isinstance(column, int):
        near = text.split(">>!<<", 1)[-1][:40] if ">>!<<" in text else ""
        near = near.rstrip('"').strip()
        return line, column, "invalid syntax" + (f" near {near!r}" if near else "")
    text = text.removeprefix("DBC: ").strip('"')
    named = _MESSAGE_IN_ERROR.search(text)
    if named:
        for match in _BO_LINE.finditer(raw):
            if match.group(2).decode() == named.group(1):
                return raw.count(b"\n", 0, match.start()) + 1, 1, text
    return 0, 0, text


def _message_lines(raw: bytes) -> dict[str, int]:
    return {m.group(2).decode(): raw.count(b"\n", 0, m.start()) + 1 for m in _BO_LINE.finditer(raw)}


def load_dbcs(
    paths: Sequence[Path | str], device_type: int | None = None, manufacturer: int | None = None
) -> DbcDecoder:
    """One decoder for every DBC file (or folder of them) in ``paths``.

    Raises :class:`DbcError` naming the file (and line, column) on any problem, and
    both places when two messages define one frame id."""
    cantools = _cantools()
    files = dbc_files(paths)
    labels = tuple(printable(str(p), None) for p in files)
    decoder = DbcDecoder(", ".join(labels), device_type, manufacturer, labels)
    for path, label in zip(files, labels, strict=True):
        text, raw = _read(path, decoder.warnings)
        try:
            db = cantools.database.load_string(text, database_format="dbc", strict=True)
        except RecursionError:
            raise DbcError(f"{label}: nested too deeply") from None
        except Exception as e:
            line, column, reason = _position(e, raw)
            where = f"{label}:{line}:{column}" if line else label
            # the parser quotes the file's bytes back: never echo control characters
            raise DbcError(f"{where}: {printable(reason)}") from None
        lines = _message_lines(raw)
        for message in db.messages:
            decoder.add(message, label, lines.get(str(message.name), 0))
    return decoder


def load_dbc(
    path: Path | str, device_type: int | None = None, manufacturer: int | None = None
) -> DbcDecoder:
    """One DBC file (or folder); see :func:`load_dbcs`."""
    return load_dbcs([path], device_type, manufacturer)
