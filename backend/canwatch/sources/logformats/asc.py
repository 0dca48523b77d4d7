"""Vector ASC (ASCII) logs, as CANalyzer, CANoe, SavvyCAN and PCAN tools write them.

Format facts, from Vector's ASC examples as python-can reads and writes them
(``can/io/asc.py``, whose writer the round-trip tests use) and Toby Lorenz'
``vector_asc`` test data it cites::

    date Sat Sep 30 15:06:13.191 2017          header (any order, all optional)
    base hex  timestamps absolute              ids and data in hex (or dec)
    internal events logged
    // version 9.0.0                           comment
    Begin Triggerblock Sat Sep 30 15:06:13.191 2017
       0.000000 Start of measurement           an event: not a frame
       0.015991 CAN 1 Status:chip status error active
       1.015991 1  100x            Rx   d 8 01 02 03 04 05 06 07 08  Length = ...
       1.015992 2  7FF             Tx   r 4                       remote, DLC 4
       2.501000 1  ErrorFrame                                     error frame
       3.000000 CANFD   1 Rx 1A0x  name  1 0 d 12 01 02 ... 0 0 1000 0 0 0 0 0
    End TriggerBlock

- A frame line is ``time channel id[x] Rx|Tx d|r dlc data...``; ``x`` marks a 29-bit
  id. A classic frame carries ``min(dlc, 8)`` data bytes; tokens after them (Length,
  BitCount, ID = ...) are ignored.
- A CAN FD line is ``time CANFD channel Rx|Tx id[x] [name] brs esi dlc length data...``;
  ``length`` (decimal) bytes of data follow. A length of 0 with a DLC above 0 is how
  python-can's writer stores a remote frame; the flags field after the data (hex,
  bit 12 = EDL) says when a CANFD line holds a classic frame.
- Times are seconds from the trigger block's start. The block's date is local time
  (python-can's writer writes ``datetime.fromtimestamp``): frames get
  date + offset, so they line up with logs of other formats. A date this reader
  cannot read leaves the times relative to the block, with a note saying so.
- Channels are numbered from 1: channel n is bus ``can{n-1}`` (the rule in
  :mod:`canwatch.sources.readers`). Error frames keep no class bits (ASC has none):
  they arrive with id 0, like python-can's.

Never stopping: a line that should be a frame and is not (bad hex, wrong byte count,
junk) is a bad line with its number; a line with a time stamp that is some other
event (status, statistics, J1939, system variables) counts as an ``other_records``
line; anything else that is not header or comment is a bad line.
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

_HEADER_WORDS: Final = frozenset((b"date", b"base", b"internal", b"no", b"end", b"begin"))
_DIRECTIONS: Final = frozenset((b"Rx", b"Tx", b"rx", b"tx", b"RX", b"TX"))
_FD_LENGTHS: Final = frozenset((0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64))
_DLC_TO_LENGTH: Final = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)
_MONTHS: Final = {
    name: number
    for number, names in enumerate(
        (
            ("jan",),
            ("feb",),
            ("mar", "mär", "mrz"),
            ("apr",),
            ("may", "mai"),
            ("jun",),
            ("jul",),
            ("aug",),
            ("sep",),
            ("oct", "okt"),
            ("nov",),
            ("dec", "dez"),
        ),
        start=1,
    )
    for name in names
}

BadLines = list[tuple[int, int, str]]


class _BadFrame(Exception):
    """A line that should be a frame and is not; the message is the reason."""


def parse_asc_date(text: str) -> float | None:
    """Epoch seconds of an ASC date (``Sat Sep 30 15:06:13.191 2017``, local time,
    English or German month names, 12 or 24 hour clock); None if unreadable."""
    parts = text.split()
    if len(parts) < 4:
        return None
    if parts[0].rstrip(".").isalpha() and len(parts) >= 5:
        parts = parts[1:]  # the weekday
    month = _MONTHS.get(parts[0].rstrip(".").casefold()[:3])
    try:
        day = int(parts[1])
        clock = parts[2]
        rest = parts[3:]
        pm = None
        if rest and rest[0].upper() in ("AM", "PM"):
            pm = rest[0].upper() == "PM"
            rest = rest[1:]
        year = int(rest[0])
        hms, _, fraction = clock.partition(".")
        hour, minute, second = (int(x) for x in hms.split(":"))
        micros = int((fraction + "000000")[:6]) if fraction else 0
        if pm is not None:
            hour = hour % 12 + (12 if pm else 0)
        if month is None:
            return None
        return dt.datetime(year, month, day, hour, minute, second, micros).timestamp()
    except (ValueError, IndexError, OverflowError):
        return None


class AscLogReader(readers.BlockLogReader):
    """Vector ASC logs; see the module docstring for the grammar and the rules."""

    def __init__(self, path: Path, default_bus: str, *, gzipped: bool = False) -> None:
        super().__init__(path, default_bus)
        self._file: io.BufferedIOBase | None = readers._open_binary(path, gzipped)
        self._base = 16
        self._t0 = 0.0
        self._buses: dict[bytes, str] = {}

    def close(self) -> None:
        file, self._file = self._file, None
        if file is not None:
            file.close()

    def _bus(self, token: bytes) -> str:
        bus = self._buses.get(token)
        if bus is None:
            if not token.isdigit():
                raise _BadFrame(f"bad channel {shown(token)!r}")
            number = int(token)
            if number < 1 or len(self._buses) >= readers.MAX_BUSES_PER_LOG:
                raise _BadFrame(f"bad channel {number}")
            bus = self._buses[token] = readers.bus_name_for_channel(number - 1, self.default_bus)
        return bus

    def _id(self, token: bytes) -> tuple[int, bool]:
        extended = token[-1:] in (b"x", b"X")
        text = token[:-1] if extended else token
        try:
            value = int(text, self._base)
        except ValueError:
            raise _BadFrame(f"bad id {shown(token)!r}") from None
        if value < 0 or value > (CAN_EFF_MASK if extended else CAN_SFF_MASK):
            raise _BadFrame(f"id {shown(token)!r} out of range")
        return value, extended

    def _data(self, tokens: list[bytes], count: int) -> bytes:
        if len(tokens) < count:
            raise _BadFrame(f"{len(tokens)} data bytes where {count} were expected")
        taken = tokens[:count]
        if self._base == 16:
            data = hex_bytes(taken)
            if data is None:
                raise _BadFrame("data is not hex bytes")
            return data
        try:
            return bytes(int(t) for t in taken)
        except ValueError:
            raise _BadFrame("data is not decimal bytes") from None

    def _classic(self, t: float, parts: list[bytes]) -> Frame | None:
        """``time channel id dir d|r dlc data...``, or ``time channel ErrorFrame``."""
        bus = self._bus(parts[1])
        if parts[2].lower() == b"errorframe":
            return Frame(t, bus, 0, b"", True, True)
        if len(parts) < 5 or parts[3] not in _DIRECTIONS:
            return None  # another event on this channel (Statistic:, J1939 ...)
        arbitration_id, extended = self._id(parts[2])
        kind = parts[4].lower()
        if kind == b"r":
            dlc = 0
            if len(parts) > 5:
                try:
                    dlc = int(parts[5], self._base)
                except ValueError:
                    dlc = 0  # python-can's writer before 8.5 wrote no DLC
            if not 0 <= dlc <= 15:
                raise _BadFrame(f"bad remote DLC {dlc}")
            return Frame(t, bus, arbitration_id, b"", extended, False, True, dlc=dlc)
        if kind != b"d" or len(parts) < 6:
            raise _BadFrame("expected 'd DLC data' or 'r DLC'")
        try:
            dlc = int(parts[5], self._base)
        except ValueError:
            raise _BadFrame(f"bad DLC {shown(parts[5])!r}") from None
        if not 0 <= dlc <= 15:
            raise _BadFrame(f"bad DLC {dlc}")
        data = self._data(parts[6:], min(dlc, 8))
        return Frame(t, bus, arbitration_id, data, extended)

    def _fd(self, t: float, parts: list[bytes]) -> Frame:
        """``time CANFD channel dir id [name] brs esi dlc length data... flags ...``."""
        if len(parts) < 5:
            raise _BadFrame("CANFD line too short")
        bus = self._bus(parts[2])
        if parts[3] not in _DIRECTIONS:
            raise _BadFrame("CANFD line without Rx/Tx")
        if parts[4].lower() == b"errorframe":
            return Frame(t, bus, 0, b"", True, True)
        arbitration_id, extended = self._id(parts[4])
        rest = parts[5:]
        if rest and not rest[0].isdigit():
            rest = rest[1:]  # the symbolic name of the message
        if len(rest) < 4:
            raise _BadFrame("CANFD line too short")
        brs, esi, dlc_text, length_text = rest[:4]
        if brs not in (b"0", b"1") or esi not in (b"0", b"1"):
            raise _BadFrame("CANFD BRS/ESI not 0 or 1")
        try:
            dlc = int(dlc_text, 16)
            length = int(length_text)
        except ValueError:
            raise _BadFrame("bad CANFD DLC or data length") from None
        if not 0 <= dlc <= 15 or length not in _FD_LENGTHS:
            raise _BadFrame(f"bad CANFD DLC {dlc} / data length {length}")
        if length == 0 and dlc:  # python-can's writer: a remote frame
            return Frame(t, bus, arbitration_id, b"", extended, False, True, True, dlc=dlc)
        data = self._data(rest[4:], length)
        is_fd = True
        flags_tokens = rest[4 + length + 2 : 4 + length + 3]  # after duration, bit count
        if flags_tokens:
            try:
                is_fd = bool(int(flags_tokens[0], 16) & 0x1000)  # EDL
            except ValueError:
                is_fd = True
            if not is_fd and length > 8:
                is_fd = True  # more than 8 bytes is FD whatever the flags say
        return Frame(t, bus, arbitration_id, data, extended, False, False, is_fd, brs == b"1")

    def _header(self, number: int, line: bytes, parts: list[bytes]) -> str | None:
        """Handle a line without a leading time stamp; the reason if it is bad."""
        word = parts[0].lower()
        if line.lstrip()[:2] == b"//":
            return None
        if word == b"base" and len(parts) >= 2:
            base = parts[1].lower()
            if base not in (b"hex", b"dec"):
                return f"unknown base {shown(parts[1])!r}"
            self._base = 16 if base == b"hex" else 10
            return None
        if word == b"begin" and len(parts) >= 2 and parts[1].lower() == b"triggerblock":
            text = b" ".join(parts[2:]).decode("utf-8", "replace")
            start = parse_asc_date(text)
            if start is None:
                self.stats.add_note(
                    f"line {number}: unreadable trigger block date; times are relative to it"
                )
                start = 0.0
            self._t0 = start
            return None
        if word in _HEADER_WORDS:
            return None  # date, internal events logged, End TriggerBlock
        return "not an ASC line"

    def _blocks(self) -> Generator[tuple[list[Frame], BadLines], None, None]:
        file = self._file
        if file is None:
            return
        stats = self.stats
        classic = self._classic
        number = 0
        try:
            for first, block in numbered_blocks(file):
                frames: list[Frame] = []
                bad: BadLines = []
                for number, line in enumerate(block, start=first):
                    parts = line.split()
                    if not parts:
                        continue
                    special = special_line_reason(line)
                    if special is not None:
                        bad.append((len(frames), number, special))
                        continue
                    try:
                        t = float(parts[0])
                    except ValueError:
                        reason = self._header(number, line, parts)
                        if reason is not None:
                            bad.append((len(frames), number, reason))
                        continue
                    if len(parts) < 3 or not -1e15 < t < 1e15:
                        if len(parts) < 2 or not -1e15 < t < 1e15:
                            bad.append((len(frames), number, "time stamp without an event"))
                        else:
                            stats.other_records += 1
                        continue
                    t += self._t0
                    second = parts[1]
                    try:
                        if second.isdigit():
                            frame = classic(t, parts)
                        elif second == b"CANFD":
                            frame = self._fd(t, parts)
                        else:
                            frame = None  # Start of measurement, CAN 1 Status:, SV: ...
                    except _BadFrame as exc:
                        bad.append((len(frames), number, str(exc)))
                        continue
                    if frame is None:
                        stats.other_records += 1
                    else:
                        frames.append(frame)
                yield frames, bad
        except (OSError, EOFError, ValueError) as exc:
            stats.mark_truncated(f"after line {number}: {readers._describe_exception(exc)}")
        finally:
            self.close()
