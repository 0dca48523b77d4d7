"""PEAK-System TRC logs (PCAN-View, PCAN-Explorer), file versions 1.0 to 2.1.

Format facts from PEAK's "PEAK CAN TRC File Format" (the versions and columns below)
and the sample files in python-can's test data (``test/data/test_CanMessage_V*.trc``),
whose TRCWriter the round-trip tests use::

    ;$FILEVERSION=2.1                       header lines start with ';'
    ;$STARTTIME=44548.6028595139            days since 1899-12-30 (UTC, as python-can)
    ;$COLUMNS=N,O,T,B,I,d,R,L,D             2.x: the columns of each line, in order
          1     17535.400 DT 1  00000100 Tx -  8    00 00 00 00 00 00 00 00

=======  ====================================================  =======================
version  a frame line                                          other lines
=======  ====================================================  =======================
1.0      ``N) time id dlc data|RTR|ERROR``                     id FFFFFFFF: a warning
1.1      ``N) time Rx|Tx id dlc data|RTR``                     Warng, Error
1.2      ``N) time bus Rx|Tx id dlc data|RTR``                 same
1.3      ``N) time bus Rx|Tx id - dlc data|RTR``               same
2.0/2.1  by ``$COLUMNS``: N number, O time, T type, B bus,     T = ST, EC, EV: status;
         I id, d Rx/Tx, R reserved, l length, L DLC, D data    T = ER: an error frame
=======  ====================================================  =======================

Times are milliseconds from the start time (1.1 and later; 1.0 has none, so its
frames keep the offsets). An id of 4 hex digits is 11-bit, longer is 29-bit. 2.x
types: DT data, RR remote request, FD / FB / FE / BI CAN FD without BRS, with BRS,
with ESI, with both. Buses are numbered from 1: bus n is ``can{n-1}``; files without
a bus column are ``can0``. Error lines become error frames with id 0 (the format's
error codes are not SocketCAN classes). A line that should be a frame and is not is
a bad line with its number; reading goes on.
"""

from __future__ import annotations

import datetime as dt
import io
from collections.abc import Generator
from pathlib import Path
from typing import Final

from canwatch.frame import CAN_EFF_MASK, CAN_SFF_MASK, Frame
from canwatch.sources import readers
from canwatch.sources.logformats.text import hex_bytes, numbered_blocks, shown, special_line_reason

_EPOCH_1899: Final = dt.datetime(1899, 12, 30, tzinfo=dt.UTC)
_V2_DEFAULT_COLUMNS: Final = {
    "2.0": ("N", "O", "T", "I", "d", "l", "D"),
    "2.1": ("N", "O", "T", "B", "I", "d", "R", "L", "D"),
}
_V2_FRAME_TYPES: Final = {
    # type: (is_fd, bitrate_switch, is_remote)
    b"DT": (False, False, False),
    b"RR": (False, False, True),
    b"FD": (True, False, False),
    b"FB": (True, True, False),
    b"FE": (True, False, False),  # ESI set: not kept in a Frame
    b"BI": (True, True, False),  # BRS and ESI
}
_V2_OTHER_TYPES: Final = frozenset((b"ST", b"EC", b"EV"))
_DLC_TO_LENGTH: Final = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)
_DIRECTIONS: Final = frozenset((b"Rx", b"Tx"))
#: Length or DLC tokens of a classic frame, for the inlined DT path (0-8 bytes).
_CLASSIC_LENGTHS: Final = {str(n).encode(): n for n in range(9)}

BadLines = list[tuple[int, int, str]]


class _BadFrame(Exception):
    """A line that should be a frame and is not; the message is the reason."""


class TrcLogReader(readers.BlockLogReader):
    """PEAK TRC logs; see the module docstring for each version's grammar."""

    def __init__(self, path: Path, default_bus: str, *, gzipped: bool = False) -> None:
        super().__init__(path, default_bus)
        self._file: io.BufferedIOBase | None = readers._open_binary(path, gzipped)
        self.version = "1.0"
        self._t0 = 0.0
        self._columns: dict[str, int] = {}
        self._v2_layout: tuple[int, int, int | None, int, int, bool, int, int] | None = None
        self._buses: dict[bytes, str] = {}
        self._ids: dict[bytes, tuple[int, bool]] = {}

    def close(self) -> None:
        file, self._file = self._file, None
        if file is not None:
            file.close()

    # ------------------------------------------------------------------ fields
    def _bus(self, token: bytes) -> str:
        bus = self._buses.get(token)
        if bus is None:
            if not token.isdigit() or int(token) < 1:
                raise _BadFrame(f"bad bus {shown(token)!r}")
            if len(self._buses) >= readers.MAX_BUSES_PER_LOG:
                raise _BadFrame(f"more than {readers.MAX_BUSES_PER_LOG} buses in one log")
            bus = readers.bus_name_for_channel(int(token) - 1, self.default_bus)
            self._buses[token] = bus
        return bus

    @staticmethod
    def _id(token: bytes) -> tuple[int, bool]:
        extended = len(token) > 4
        try:
            value = int(token, 16)
        except ValueError:
            raise _BadFrame(f"bad id {shown(token)!r}") from None
        if value < 0 or value > (CAN_EFF_MASK if extended else CAN_SFF_MASK):
            raise _BadFrame(f"id {shown(token)!r} out of range")
        return value, extended

    @staticmethod
    def _int(token: bytes, what: str, high: int) -> int:
        try:
            value = int(token)
        except ValueError:
            raise _BadFrame(f"bad {what} {shown(token)!r}") from None
        if not 0 <= value <= high:
            raise _BadFrame(f"{what} {value} out of range")
        return value

    def _time(self, token: bytes) -> float:
        try:
            ms = float(token)
        except ValueError:
            raise _BadFrame(f"bad time offset {shown(token)!r}") from None
        if not -1e15 < ms < 1e15:
            raise _BadFrame("bad time offset")
        return ms / 1000.0 + self._t0

    # ------------------------------------------------------------------ header
    def _header_line(self, number: int, line: bytes) -> None:
        text = line.strip()[1:].decode("ascii", "replace").strip()
        key, _, value = text.partition("=")
        key = key.strip().upper()
        value = value.strip()
        if key == "$FILEVERSION":
            if value not in ("1.1", "1.2", "1.3", "2.0", "2.1"):
                major = value.partition(".")[0]
                read_as = "2.1" if major.isdigit() and int(major) >= 2 else "1.1"
                self.stats.add_note(f"line {number}: TRC version {value!r}: read as {read_as}")
                value = read_as
            self.version = value
            if value in _V2_DEFAULT_COLUMNS and not self._columns:
                self._columns = {c: i for i, c in enumerate(_V2_DEFAULT_COLUMNS[value])}
                self._v2_layout = None
        elif key == "$STARTTIME":
            try:
                days = float(value)
                self._t0 = (_EPOCH_1899 + dt.timedelta(days=days)).timestamp()
            except (ValueError, OverflowError):
                self.stats.add_note(f"line {number}: unreadable $STARTTIME; times are offsets")
        elif key == "$COLUMNS":
            names = [c.strip() for c in value.split(",")]
            if "O" in names and "T" in names:
                self._columns = {c: i for i, c in enumerate(names)}
                self._v2_layout = None

    # ------------------------------------------------------------------ lines
    def _data(self, tokens: list[bytes], count: int) -> bytes:
        if len(tokens) < count:
            raise _BadFrame(f"{len(tokens)} data bytes where {count} were expected")
        data = hex_bytes(tokens[:count])
        if data is None:
            raise _BadFrame("data is not hex bytes")
        return data

    def _v1(self, parts: list[bytes]) -> Frame | None:
        version = self.version
        if not parts[0].endswith(b")"):
            raise _BadFrame("message number without ')'")
        t = self._time(parts[1])
        bus = self.default_bus_name
        if version == "1.0":
            kind, rest = b"Rx", parts[2:]
        elif version == "1.1":
            kind, rest = parts[2], parts[3:]
        else:  # 1.2 and 1.3 add the bus before the type
            bus = self._bus(parts[2])
            kind, rest = parts[3], parts[4:]
        if kind == b"Warng":
            return None
        if kind not in _DIRECTIONS and kind != b"Error":
            raise _BadFrame(f"unknown type {shown(kind)!r}")
        if len(rest) < 2:
            raise _BadFrame("line too short")
        id_token = rest[0]
        if version == "1.0" and id_token == b"FFFFFFFF":
            return None  # an error warning (BUSHEAVY, BUSLIGHT ...)
        if version == "1.3":
            rest = rest[1:]  # the reserved column
            if len(rest) < 2:
                raise _BadFrame("line too short")
        arbitration_id, extended = self._id(id_token)
        dlc = self._int(rest[1], "DLC", 15)
        data_tokens = rest[2:]
        if kind == b"Error" or (data_tokens[:1] == [b"ERROR"]):
            return Frame(t, bus, 0, b"", True, True)
        if data_tokens[:1] == [b"RTR"]:
            return Frame(t, bus, arbitration_id, b"", extended, False, True, dlc=dlc)
        return Frame(t, bus, arbitration_id, self._data(data_tokens, min(dlc, 8)), extended)

    def _layout(self) -> tuple[int, int, int | None, int, int, bool, int, int]:
        """Column positions of a 2.x line: time, type, bus, id, length, length is in
        bytes (``l``) not a DLC (``L``), data, and the columns a frame line needs."""
        layout = self._v2_layout
        if layout is None:
            c = self._columns
            if "I" not in c or ("l" not in c and "L" not in c):
                raise _BadFrame("the $COLUMNS header has no id or length column")
            length_at = c["l"] if "l" in c else c["L"]
            data_at = c.get("D", max(c.values()) + 1)
            need = max(v for k, v in c.items() if k != "D") + 1
            layout = (c["O"], c["T"], c.get("B"), c["I"], length_at, "l" in c, data_at, need)
            self._v2_layout = layout
        return layout

    def _v2(self, parts: list[bytes]) -> Frame | None:
        time_at, type_at, bus_at, id_at, length_at, in_bytes, data_at, need = self._layout()
        if len(parts) <= type_at:
            raise _BadFrame("line too short")
        kind = parts[type_at]
        flags = _V2_FRAME_TYPES.get(kind)
        if flags is None:
            if kind in _V2_OTHER_TYPES:
                return None
            if kind != b"ER":
                raise _BadFrame(f"unknown type {shown(kind)!r}")
            t = self._time(parts[time_at])
            bus = self._bus(parts[bus_at]) if bus_at is not None else self.default_bus_name
            return Frame(t, bus, 0, b"", True, True)
        if len(parts) < need:
            raise _BadFrame("line too short")
        is_fd, brs, remote = flags
        try:
            t = float(parts[time_at]) / 1000.0 + self._t0
        except ValueError:
            raise _BadFrame(f"bad time offset {shown(parts[time_at])!r}") from None
        if bus_at is None:
            bus = self.default_bus_name
        else:
            token = parts[bus_at]
            bus = self._buses.get(token) or self._bus(token)
        token = parts[id_at]
        ident = self._ids.get(token)
        if ident is None:
            ident = self._id(token)
            if len(self._ids) < 8192:
                self._ids[token] = ident
        arbitration_id, extended = ident
        if in_bytes:
            dlc = length = self._int(parts[length_at], "data length", 64)
        else:
            dlc = self._int(parts[length_at], "DLC", 15)
            length = _DLC_TO_LENGTH[dlc] if is_fd else (dlc if dlc < 8 else 8)
        if remote:
            return Frame(t, bus, arbitration_id, b"", extended, False, True, False, False, dlc)
        if not is_fd and length > 8:
            raise _BadFrame(f"classic frame of {length} bytes")
        data = hex_bytes(parts[data_at : data_at + length])
        if data is None or len(data) != length:
            raise _BadFrame("data is not hex bytes" if data is None else "data cut short")
        return Frame(t, bus, arbitration_id, data, extended, False, False, is_fd, brs, length)

    def _fast_layout(self) -> tuple[int, int, int, int, int, int, int] | None:
        """The columns the inlined DT path reads (bus -1: none), or None when the file's
        columns do not allow it (no layout yet, a data column before the others)."""
        try:
            time_at, type_at, bus_at, id_at, length_at, _, data_at, need = self._layout()
        except _BadFrame:
            return None
        if data_at < need:
            return None
        return (time_at, type_at, -1 if bus_at is None else bus_at, id_at, length_at, data_at,
                need)  # fmt: skip

    @property
    def default_bus_name(self) -> str:
        return readers.bus_name_for_channel(0, self.default_bus)

    def _blocks(self) -> Generator[tuple[list[Frame], BadLines], None, None]:
        file = self._file
        if file is None:
            return
        stats = self.stats
        number = 0
        buses, ids = self._buses, self._ids
        long_line, cut_line = readers._LONG_LINE, readers._CUT_LINE
        new_frame = Frame.__new__
        fromhex = bytes.fromhex
        try:
            for first, block in numbered_blocks(file):
                frames: list[Frame] = []
                bad: BadLines = []
                append = frames.append
                v2 = self.version.startswith("2")
                fast = self._fast_layout() if v2 else None
                for number, line in enumerate(block, start=first):
                    parts = line.split()
                    if not parts:
                        continue
                    if fast is not None and line is not long_line and line is not cut_line:
                        # The common line, inlined (a classic DT frame whose bus and id
                        # tokens the full parser below already checked once); any doubt
                        # falls through to it, which has the grammar and the reasons.
                        time_at, type_at, bus_at, id_at, length_at, data_at, need = fast
                        if len(parts) >= need and parts[type_at] == b"DT":
                            bus = buses.get(parts[bus_at]) if bus_at >= 0 else self.default_bus_name
                            ident = ids.get(parts[id_at])
                            n = _CLASSIC_LENGTHS.get(parts[length_at])
                            if bus is not None and ident is not None and n is not None:
                                try:
                                    t = float(parts[time_at]) / 1000.0 + self._t0
                                    data = fromhex(b" ".join(parts[data_at : data_at + n]).decode())
                                except (ValueError, UnicodeDecodeError):
                                    data = b"\x00" * 9  # not a frame: the full parser says why
                                if len(data) == n and -1e15 < t < 1e15:
                                    frame = new_frame(Frame)
                                    frame.timestamp = t
                                    frame.bus = bus
                                    frame.arbitration_id = ident[0]
                                    frame.data = data
                                    frame.is_extended = ident[1]
                                    frame.is_error = False
                                    frame.is_remote = False
                                    frame.is_fd = False
                                    frame.bitrate_switch = False
                                    frame.dlc = n
                                    append(frame)
                                    continue
                    special = special_line_reason(line)
                    if special is not None:
                        bad.append((len(frames), number, special))
                        continue
                    if parts[0][:1] == b";":
                        self._header_line(number, line)
                        v2 = self.version.startswith("2")
                        fast = self._fast_layout() if v2 else None
                        continue
                    try:
                        parsed = self._v2(parts) if v2 else self._v1(parts)
                    except _BadFrame as exc:
                        bad.append((len(frames), number, str(exc)))
                        continue
                    if parsed is None:
                        stats.other_records += 1
                    else:
                        append(parsed)
                yield frames, bad
        except (OSError, EOFError, ValueError) as exc:
            stats.mark_truncated(f"after line {number}: {readers._describe_exception(exc)}")
        finally:
            self.close()
