"""REV ``.revlog`` files: the SPARK / Servo Hub / encoder frames REVLib's StatusLogger writes.

Format facts from REV's own converter, REVrobotics/node-revlog-converter (BSD-3):
``src/lib/revlogParser.ts`` (versions 1 and 2) and the byte-by-byte builders of its tests
(``test/helpers.ts``); AdvantageScope opens ``.revlog`` files through that package
(``@rev-robotics/revlog-converter``). Everything is little-endian.

Records (both versions)::

    bitfield u8    bits 0-1: entry id length - 1; bits 2-3: payload size length - 1
    entry id       1-4 bytes
    payload size   1-4 bytes
    payload

The first record decides the version: a file that starts with record 3 (the header)
is version 2, anything else version 1.

Version 1 (REVLib 2025-2026), one bus:

- record 1, firmware: 10-byte entries, CAN id u32, 6 bytes of the firmware frame;
  no time. Delivered once per change, as a frame at the time of the next timed
  record (REV's converter writes them at time 0 / the latest time).
- record 2, periodic: 16-byte entries, time ms u32, CAN id u32, data 8 bytes.

Version 2 (REVLib 2027): record 3 header ("REVLOG", major u8, minor u8, start us
u64, ...); 4 bus table (bus u8, name length u8, name); 5 firmware (bus u8, id u32,
length u8, data); 6 frames (base time us u64, bus u8, then entries of time offset us
u16, id u32, length u8, data); 7 robot state, 8 match info, 9 logger event (time us
u64, code u8, detail); 10 diagnostics (time us u64, then bus u8, kind u8, count u32;
kind 1 = frames the logger dropped). Unknown record ids are skipped (counted).

CAN ids are 29-bit (REV devices send nothing else); an id with bits above 29 set is
a bad entry. Times are the robot's (seconds from its start), not wall clock.
Version 1 frames are on ``default_bus``; version 2 buses keep the bus table's names
(``CAN_S0``), ``CAN_<n>`` when the table has none (REV's converter does the same).

Never stopping: a record whose payload does not divide into whole entries keeps its
whole entries and counts the rest; a file cut short keeps every whole record and
counts the cut one as a bad record with its byte offset; frames the logger says it
dropped are notes in ``stats.notes`` and a per-bus total in :attr:`dropped_frames`.
"""

from __future__ import annotations

import io
import struct
from collections.abc import Generator
from pathlib import Path
from typing import Final

from canwatch.frame import CAN_EFF_MASK, Frame
from canwatch.sources import readers

PERSISTENT: Final = 1
PERIODIC: Final = 2
HEADER: Final = 3
BUS_TABLE: Final = 4
FIRMWARE: Final = 5
FRAMES: Final = 6
ROBOT_STATE: Final = 7
MATCH_INFO: Final = 8
LOGGER_EVENT: Final = 9
DIAGNOSTICS: Final = 10
SUPPORTED_MAJOR: Final = 2

#: REV's converter refuses payloads above 5 MB as corruption; so do we.
MAX_PAYLOAD_BYTES: Final = 5 * 1024 * 1024
_READ_BYTES: Final = 1 << 20
_V1_PERIODIC: Final = struct.Struct("<LL8s")
_V1_FIRMWARE: Final = struct.Struct("<L6s")
_U64: Final = struct.Struct("<Q")

BadRecords = list[tuple[int, int, str]]


class RevlogReader(readers.BlockLogReader):
    """REVLOG files; see the module docstring for the layout and the rules."""

    def __init__(self, path: Path, default_bus: str, *, gzipped: bool = False) -> None:
        super().__init__(path, default_bus)
        self.stats.position = "offset"
        self._file: io.BufferedIOBase | None = readers._open_binary(path, gzipped)
        self.version = 0
        self.bus_names: dict[int, str] = {}
        self.dropped_frames: dict[str, int] = {}
        self._last_t: float | None = None
        self._firmware_seen: dict[tuple[str, int], bytes] = {}
        self._firmware_pending: list[tuple[str, int, bytes]] = []

    def close(self) -> None:
        file, self._file = self._file, None
        if file is not None:
            file.close()

    def _bus(self, number: int) -> str:
        if self.version < 2:
            return self.default_bus
        name = self.bus_names.get(number)
        return name if name is not None else f"CAN_{number}"

    def _frame(self, t: float, bus: str, can_id: int, data: bytes) -> Frame:
        return Frame(t, bus, can_id, data, True, False, False, len(data) > 8)

    def _at(self, t: float, frames: list[Frame]) -> None:
        """Time moves to ``t``: firmware frames waiting for a time go out first."""
        if self._firmware_pending:
            for bus, can_id, data in self._firmware_pending:
                frames.append(self._frame(t, bus, can_id, data))
            self._firmware_pending.clear()
        self._last_t = t

    def _firmware(self, bus: str, can_id: int, data: bytes, frames: list[Frame]) -> None:
        key = (bus, can_id)
        if self._firmware_seen.get(key) == data:
            return  # REVLib repeats the firmware table every loop
        self._firmware_seen[key] = data
        if self._last_t is None:
            self._firmware_pending.append((bus, can_id, data))
        else:
            frames.append(self._frame(self._last_t, bus, can_id, data))

    # ------------------------------------------------------------------ records
    def _record(
        self, entry: int, payload: bytes, at: int, frames: list[Frame], bad: BadRecords
    ) -> None:
        stats = self.stats
        if self.version == 0:
            self.version = 2 if entry == HEADER else 1
        if self.version == 1:
            if entry == PERIODIC:
                whole = len(payload) - len(payload) % 16
                for ms, can_id, data in _V1_PERIODIC.iter_unpack(payload[:whole]):
                    if can_id > CAN_EFF_MASK:
                        bad.append((len(frames), at, f"CAN id 0x{can_id:08X} above 29 bits"))
                        continue
                    t = ms / 1000.0
                    self._at(t, frames)
                    frames.append(Frame(t, self.default_bus, can_id, data))
                if whole != len(payload):
                    bad.append(
                        (
                            len(frames),
                            at,
                            f"periodic record of {len(payload)} bytes: "
                            f"{len(payload) - whole} left over",
                        )
                    )
            elif entry == PERSISTENT:
                whole = len(payload) - len(payload) % 10
                for can_id, data in _V1_FIRMWARE.iter_unpack(payload[:whole]):
                    if can_id <= CAN_EFF_MASK:
                        self._firmware(self.default_bus, can_id, data, frames)
                if whole != len(payload):
                    bad.append(
                        (
                            len(frames),
                            at,
                            f"firmware record of {len(payload)} bytes: "
                            f"{len(payload) - whole} left over",
                        )
                    )
            else:
                stats.other_records += 1
            return
        if entry == FRAMES:
            self._frames_v2(payload, at, frames, bad)
        elif entry == FIRMWARE:
            pos = 0
            while pos + 6 <= len(payload):
                bus_number, can_id, n = payload[pos], *struct.unpack_from("<LB", payload, pos + 1)
                if pos + 6 + n > len(payload):
                    break
                if can_id <= CAN_EFF_MASK:
                    self._firmware(
                        self._bus(bus_number), can_id, payload[pos + 6 : pos + 6 + n], frames
                    )
                pos += 6 + n
            if pos != len(payload):
                bad.append((len(frames), at, "firmware record with a partial entry"))
        elif entry == HEADER:
            if payload[:6] != b"REVLOG" or len(payload) < 8:
                bad.append((len(frames), at, "header record without 'REVLOG'"))
                return
            major, minor = payload[6], payload[7]
            if major > SUPPORTED_MAJOR:
                stats.add_note(
                    f"REVLOG format {major}.{minor} is newer than this reader "
                    f"({SUPPORTED_MAJOR}.x): records it does not know are skipped"
                )
        elif entry == BUS_TABLE:
            pos = 0
            while pos + 2 <= len(payload):
                number, n = payload[pos], payload[pos + 1]
                name = payload[pos + 2 : pos + 2 + n].decode("utf-8", "replace")
                pos += 2 + n
                if name.isprintable() and name and len(self.bus_names) < readers.MAX_BUSES_PER_LOG:
                    self.bus_names[number] = name
        elif entry == DIAGNOSTICS:
            for pos in range(8, len(payload) - 5, 6):
                bus_number, kind = payload[pos], payload[pos + 1]
                count = int.from_bytes(payload[pos + 2 : pos + 6], "little")
                if kind == 1 and count:
                    bus = self._bus(bus_number)
                    self.dropped_frames[bus] = self.dropped_frames.get(bus, 0) + count
            stats.other_records += 1
        else:  # robot state, match info, logger events, records of newer versions
            stats.other_records += 1

    def _frames_v2(self, payload: bytes, at: int, frames: list[Frame], bad: BadRecords) -> None:
        if len(payload) < 9:
            bad.append((len(frames), at, "frames record shorter than its header"))
            return
        base = _U64.unpack_from(payload)[0]
        bus = self._bus(payload[8])
        pos = 9
        size = len(payload)
        while pos + 7 <= size:
            offset_us, can_id, n = struct.unpack_from("<HLB", payload, pos)
            end = pos + 7 + n
            if end > size:
                break
            if can_id > CAN_EFF_MASK:
                bad.append((len(frames), at, f"CAN id 0x{can_id:08X} above 29 bits"))
            elif n > 64:
                bad.append((len(frames), at, f"frame of {n} bytes"))
            else:
                t = (base + offset_us) / 1_000_000
                self._at(t, frames)
                frames.append(self._frame(t, bus, can_id, payload[pos + 7 : end]))
            pos = end
        if pos != size:
            bad.append(
                (len(frames), at, f"frames record ends in a partial entry ({size - pos} bytes)")
            )

    # ------------------------------------------------------------------ the file
    def _blocks(self) -> Generator[tuple[list[Frame], BadRecords], None, None]:
        file = self._file
        if file is None:
            return
        buffer = b""
        offset = 0  # file offset of buffer[0]
        eof = False
        try:
            while True:
                frames: list[Frame] = []
                bad: BadRecords = []
                if not eof and len(buffer) < _READ_BYTES:
                    more = file.read(_READ_BYTES)
                    eof = not more
                    buffer += more
                pos = 0
                size = len(buffer)
                while pos < size:
                    bits = buffer[pos]
                    id_len = (bits & 3) + 1
                    size_len = (bits >> 2 & 3) + 1
                    head_end = pos + 1 + id_len + size_len
                    if head_end > size:
                        break
                    entry = int.from_bytes(buffer[pos + 1 : pos + 1 + id_len], "little")
                    length = int.from_bytes(buffer[pos + 1 + id_len : head_end], "little")
                    if bits >> 4 or length > MAX_PAYLOAD_BYTES:
                        # not a record header: damage; look for the next plausible one
                        bad.append((len(frames), offset + pos, "not a record header"))
                        pos = self._resync(buffer, pos + 1)
                        continue
                    if head_end + length > size:
                        break
                    self._record(
                        entry, buffer[head_end : head_end + length], offset + pos, frames, bad
                    )
                    pos = head_end + length
                buffer = buffer[pos:]
                offset += pos
                if eof:
                    if buffer:
                        bad.append(
                            (
                                len(frames),
                                offset,
                                f"record cut short: {len(buffer)} bytes at the end",
                            )
                        )
                        self.stats.mark_truncated(f"file cut short in a record at byte {offset}")
                    if self._firmware_pending and self._last_t is not None:
                        self._at(self._last_t, frames)
                    yield frames, bad
                    break
                yield frames, bad
            for bus, count in sorted(self.dropped_frames.items()):
                self.stats.add_note(f"the REVLOG logger says it dropped {count} frames on {bus}")
        except (OSError, EOFError, ValueError) as exc:
            self.stats.mark_truncated(f"at byte {offset}: {readers._describe_exception(exc)}")
        finally:
            self.close()

    @staticmethod
    def _resync(buffer: bytes, pos: int) -> int:
        """The next position whose bitfield byte has its top four bits clear (every
        record's does): where the next record may begin."""
        size = len(buffer)
        while pos < size and buffer[pos] >> 4:
            pos += 1
        return pos
