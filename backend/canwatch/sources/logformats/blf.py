"""Vector BLF (binary logging format): zlib-compressed object containers, read forgivingly.

Vector publishes no specification. Format facts from python-can's ``can/io/blf.py``
(which cites Toby Lorenz' ``vector_blf`` library; its writer is what the round-trip
tests use), all little-endian::

    file header   "LOGG", header size u32, ..., file size u64 @16, uncompressed size
                  u64 @24, object count u32 @32, start SYSTEMTIME 8 x u16 @40 (UTC)
    object        "LOBJ", header size u16, header version u16, object size u32,
                  object type u32; then (version 1) flags u32, client u16, object
                  version u16, timestamp u64 or (version 2) flags u32, timestamp
                  status u8, -, object version u16, timestamp u64, original u64;
                  the object's data starts at its header size; objects are padded
                  (python-can's writer: object size % 4 bytes; others: to 4 bytes)
    timestamp     object header flags 1: units of 10 us, 2: of 1 ns; from the start
    10 container  compression u16 (0 none, 2 zlib), -, uncompressed size u32, -;
                  the (compressed) stream of objects follows; an object may continue
                  in the next container
    1, 86 CAN message (2)   channel u16, flags u8 (0x80 remote, 0x01 Tx), dlc u8, id u32
                            (0x80000000 = 29-bit), data 8
    2 CAN error             channel u16, length u16
    73 CAN error ext        channel u16, length u16, flags u32, ecc u8, position u8,
                            dlc u8, -, frame length u32, id u32, ext flags u16, -, data 8
    100 CAN FD message      channel u16, flags u8, dlc u8, id u32, frame length u32, bit
                            count u8, FD flags u8 (1 EDL, 2 BRS, 4 ESI), valid bytes u8,
                            -, data 64
    101 CAN FD message 64   channel u8, dlc u8, valid bytes u8, tx count u8, id u32,
                            frame length u32, flags u32 (0x10 remote, 0x1000 EDL,
                            0x2000 BRS, 0x4000 ESI), 5 x u32, bit count u16, dir u8,
                            ext data offset u8, crc u32; then the data
    104 CAN FD error 64     an error frame (its details are not kept)

Channels are numbered from 1: channel n is bus ``can{n-1}``. Any other object type
(markers, statistics, other buses) is counted in ``other_records``.

Never stopping: a damaged object (no signature, an impossible size, a short body), a
corrupt zlib stream (the part that decompresses is kept) or junk between objects is a
bad object, counted with the file offset of the container it sits in, and reading
resumes at the next object signature. A file cut short keeps every whole object,
including those in the part of a cut container that decompresses, and says it was cut.
"""

from __future__ import annotations

import datetime as dt
import io
import struct
import zlib
from collections.abc import Generator
from pathlib import Path
from typing import Final

from canwatch.frame import CAN_EFF_MASK, Frame
from canwatch.sources import readers

_FILE_HEADER: Final = struct.Struct("<4sL8BQQLL8H8H")
_OBJ_BASE: Final = struct.Struct("<4sHHLL")
_OBJ_V1: Final = struct.Struct("<LHHQ")
_OBJ_V2: Final = struct.Struct("<LBxHQ")
_CONTAINER: Final = struct.Struct("<H6xL4x")
_CAN_MSG: Final = struct.Struct("<HBBL8s")
_CAN_ERROR: Final = struct.Struct("<HH")
_CAN_ERROR_EXT: Final = struct.Struct("<HHLBBBxLLH2x8s")
_CAN_FD_MSG: Final = struct.Struct("<HBBLLBBB5x64s")
_CAN_FD_MSG_64: Final = struct.Struct("<BBBBLLLLLLLHBBL")

SIGNATURE: Final = b"LOBJ"
CAN_MESSAGE: Final = 1
CAN_ERROR: Final = 2
LOG_CONTAINER: Final = 10
CAN_ERROR_EXT: Final = 73
CAN_MESSAGE2: Final = 86
CAN_FD_MESSAGE: Final = 100
CAN_FD_MESSAGE_64: Final = 101
CAN_FD_ERROR_64: Final = 104

_EXTENDED: Final = 0x80000000
_DLC_TO_LENGTH: Final = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)
#: An object bigger than this is damage (a CAN FD object is under 200 bytes; python-can's
#: containers hold 128 KiB; Vector's at most a few MiB).
MAX_OBJECT_BYTES: Final = 64 * 1024 * 1024
_HEADER_ONLY_SIZE: Final = 144  # python-can writes this size until the log is closed
_READ_BYTES: Final = 1 << 20

BadObjects = list[tuple[int, int, str]]


class _Stream:
    """A file read forward with a little push-back (for resynchronising on damage)."""

    def __init__(self, file: io.BufferedIOBase) -> None:
        self._file = file
        self._back = b""

    def read(self, size: int) -> bytes:
        if self._back:
            out, self._back = self._back[:size], self._back[size:]
            if len(out) < size:
                out += self._file.read(size - len(out))
            return out
        return self._file.read(size)

    def unread(self, data: bytes) -> None:
        self._back = data + self._back


def systemtime_to_epoch(fields: tuple[int, ...]) -> float:
    """A Windows SYSTEMTIME (year, month, weekday, day, h, m, s, ms) as UTC epoch
    seconds; 0 when unset or invalid (times are then offsets from the start)."""
    year, month, _, day, hour, minute, second, millis = fields
    try:
        return dt.datetime(
            year, month, day, hour, minute, second, millis * 1000, tzinfo=dt.UTC
        ).timestamp()
    except ValueError:
        return 0.0


class BlfLogReader(readers.BlockLogReader):
    """Vector BLF logs; see the module docstring for the layout and the rules."""

    def __init__(self, path: Path, default_bus: str, *, gzipped: bool = False) -> None:
        super().__init__(path, default_bus)
        self.stats.position = "offset"
        self.gzipped = gzipped
        file = readers._open_binary(path, gzipped)
        try:
            head = file.read(_FILE_HEADER.size)
            if head[:4] != b"LOGG":
                raise readers.LogOpenError(f"{path}: not a BLF file")
            if len(head) < _FILE_HEADER.size:
                raise readers.LogOpenError(f"{path}: bad BLF header (file too short)")
            fields = _FILE_HEADER.unpack(head)
            header_size = int(fields[1])
            if not _FILE_HEADER.size <= header_size <= 1 << 20:
                raise readers.LogOpenError(f"{path}: bad BLF header (size {header_size})")
            file.read(header_size - _FILE_HEADER.size)
        except BaseException:
            file.close()
            raise
        self.header_size = header_size
        self.file_size_claimed = int(fields[10])
        self.start_timestamp = systemtime_to_epoch(tuple(fields[14:22]))
        self._file: io.BufferedIOBase | None = file
        self._buses: dict[int, str] = {}

    def close(self) -> None:
        file, self._file = self._file, None
        if file is not None:
            file.close()

    def _bus(self, channel: int) -> str:
        bus = self._buses.get(channel)
        if bus is None:
            if len(self._buses) >= readers.MAX_BUSES_PER_LOG:
                raise ValueError(f"more than {readers.MAX_BUSES_PER_LOG} channels")
            bus = readers.bus_name_for_channel(max(channel - 1, 0), self.default_bus)
            self._buses[channel] = bus
        return bus

    # ------------------------------------------------------------------ objects
    def _parse(
        self, data: bytes, where: int, frames: list[Frame], bad: BadObjects, final: bool
    ) -> int:
        """Parse the objects in ``data`` (a container's stream); returns how many bytes
        were used: the rest is the start of an object continued in the next container.
        ``final``: no more data follows, so a partial object at the end is damage."""
        stats = self.stats
        start_ts = self.start_timestamp
        size = len(data)
        pos = 0
        unpack_base = _OBJ_BASE.unpack_from
        unpack_msg = _CAN_MSG.unpack_from
        append = frames.append
        find = data.find
        while pos < size:
            if data[pos : pos + 4] != SIGNATURE:
                found = find(SIGNATURE, pos)
                if found < 0:
                    # padding, or the first bytes of a signature the next container ends
                    keep = size if final else max(pos, size - 3)
                    if data[pos:keep].strip(b"\x00") or keep - pos > 3:
                        bad.append((len(frames), where, f"{keep - pos} bytes of junk at +{pos}"))
                    return size if final else keep
                if found - pos > 3 or data[pos:found].strip(b"\x00"):
                    bad.append((len(frames), where, f"{found - pos} bytes of junk at +{pos}"))
                pos = found
            if size - pos < _OBJ_BASE.size:
                if final:
                    bad.append((len(frames), where, f"object header cut short at +{pos}"))
                    return size
                return pos
            _, header_size, header_version, obj_size, obj_type = unpack_base(data, pos)
            if obj_size < _OBJ_BASE.size or obj_size > MAX_OBJECT_BYTES or header_size > obj_size:
                bad.append((len(frames), where, f"impossible object size {obj_size} at +{pos}"))
                pos += 4
                continue
            end = pos + obj_size
            if end > size:
                if final:
                    bad.append((len(frames), where, f"object cut short at +{pos}"))
                    return size
                return pos
            if header_version == 1:
                flags, _, _, ts = _OBJ_V1.unpack_from(data, pos + 16)
            elif header_version == 2:
                flags, _, _, ts = _OBJ_V2.unpack_from(data, pos + 16)
            else:
                bad.append((len(frames), where, f"unknown object header version {header_version}"))
                pos = end
                continue
            body = pos + header_size
            t = (ts / 100_000 if flags == 1 else ts / 1_000_000_000) + start_ts
            try:
                if obj_type in (CAN_MESSAGE, CAN_MESSAGE2):
                    channel, mflags, dlc, can_id, payload = unpack_msg(data, body)
                    bus = self._buses.get(channel) or self._bus(channel)
                    if mflags & 0x80:
                        append(
                            Frame(
                                t,
                                bus,
                                can_id & CAN_EFF_MASK,
                                b"",
                                bool(can_id & _EXTENDED),
                                False,
                                True,
                                dlc=dlc,
                            )
                        )
                    else:
                        append(
                            Frame(
                                t,
                                bus,
                                can_id & CAN_EFF_MASK,
                                payload[:dlc],
                                bool(can_id & _EXTENDED),
                            )
                        )
                elif obj_type == CAN_FD_MESSAGE:
                    channel, mflags, dlc, can_id, _, _, fd_flags, valid, payload = (
                        _CAN_FD_MSG.unpack_from(data, body)
                    )
                    bus = self._bus(channel)
                    remote = bool(mflags & 0x80)
                    append(
                        Frame(
                            t,
                            bus,
                            can_id & CAN_EFF_MASK,
                            b"" if remote else payload[:valid],
                            bool(can_id & _EXTENDED),
                            False,
                            remote,
                            bool(fd_flags & 1),
                            bool(fd_flags & 2),
                            _DLC_TO_LENGTH[dlc & 15] if remote or fd_flags & 1 else -1,
                        )
                    )
                elif obj_type == CAN_FD_MESSAGE_64:
                    fields = _CAN_FD_MSG_64.unpack_from(data, body)
                    channel, dlc, valid, can_id, fd_flags = (
                        fields[0],
                        fields[1],
                        fields[2],
                        fields[4],
                        fields[6],
                    )
                    ext_offset = fields[13]
                    start = body + _CAN_FD_MSG_64.size
                    stop = pos + ext_offset if ext_offset else end
                    payload = data[start : min(start + valid, stop)].ljust(valid, b"\x00")
                    remote = bool(fd_flags & 0x10)
                    append(
                        Frame(
                            t,
                            self._bus(channel),
                            can_id & CAN_EFF_MASK,
                            b"" if remote else payload,
                            bool(can_id & _EXTENDED),
                            False,
                            remote,
                            bool(fd_flags & 0x1000),
                            bool(fd_flags & 0x2000),
                            _DLC_TO_LENGTH[dlc & 15] if remote else -1,
                        )
                    )
                elif obj_type == CAN_ERROR_EXT:
                    fields = _CAN_ERROR_EXT.unpack_from(data, body)
                    channel, dlc, can_id, payload = fields[0], fields[5], fields[7], fields[9]
                    append(
                        Frame(
                            t,
                            self._bus(channel),
                            can_id & CAN_EFF_MASK,
                            payload[: min(dlc, 8)],
                            bool(can_id & _EXTENDED),
                            True,
                        )
                    )
                elif obj_type == CAN_ERROR:
                    (channel, _) = _CAN_ERROR.unpack_from(data, body)
                    append(Frame(t, self._bus(channel), 0, b"", True, True))
                elif obj_type == CAN_FD_ERROR_64:
                    append(Frame(t, self._bus(data[body]), 0, b"", True, True))
                elif obj_type == LOG_CONTAINER:
                    bad.append((len(frames), where, f"container inside a container at +{pos}"))
                else:
                    stats.other_records += 1
            except (struct.error, IndexError):
                bad.append((len(frames), where, f"object type {obj_type} too short at +{pos}"))
            except ValueError as exc:  # too many channels
                bad.append((len(frames), where, str(exc)))
            pos = end
        return size

    def _blocks(self) -> Generator[tuple[list[Frame], BadObjects], None, None]:
        file = self._file
        if file is None:
            return
        stats = self.stats
        stream = _Stream(file)
        offset = self.header_size  # file offset of the next top-level object
        pending = b""  # the start of an object continued in the next container
        pending_at = offset
        try:
            while True:
                frames: list[Frame] = []
                bad: BadObjects = []
                head = stream.read(_OBJ_BASE.size)
                if not head.strip(b"\x00") and len(head) < _OBJ_BASE.size:
                    break  # the end (perhaps after the last object's padding)
                if head[:4] != SIGNATURE:
                    skipped, head = self._resync(stream, head)
                    junk = skipped if head else skipped + 0
                    if junk > 3:
                        bad.append((0, offset, f"{junk} bytes of junk between objects"))
                    offset += skipped
                    if not head:
                        yield frames, bad
                        break
                if len(head) < _OBJ_BASE.size:
                    stats.mark_truncated(f"file cut short in an object header at byte {offset}")
                    yield frames, bad
                    break
                _, _, _, obj_size, obj_type = _OBJ_BASE.unpack(head)
                if obj_size < _OBJ_BASE.size or obj_size > MAX_OBJECT_BYTES:
                    bad.append((0, offset, f"impossible object size {obj_size}"))
                    stream.unread(head[4:])
                    offset += 4
                    yield frames, bad
                    continue
                body = stream.read(obj_size - _OBJ_BASE.size)
                cut = len(body) < obj_size - _OBJ_BASE.size
                here = offset
                offset += obj_size
                if obj_type == LOG_CONTAINER:
                    objects, problem = self._container(body, cut)
                    if problem:
                        bad.append((0, here, problem))
                    where = pending_at if pending else here
                    objects = pending + objects if pending else objects
                    used = self._parse(objects, where, frames, bad, final=cut)
                    pending = objects[used:]
                    pending_at = here
                else:
                    self._parse(head + body, here, frames, bad, final=True)
                if cut:
                    stats.mark_truncated(f"file cut short in an object at byte {here}")
                    yield frames, bad
                    break
                yield frames, bad
            if pending.strip(b"\x00"):
                stats.add_bad_line(pending_at, "object cut short at the end of the last container")
            if not stats.truncated:
                self._check_complete()
        except OSError as exc:
            stats.mark_truncated(f"at byte {offset}: {readers._describe_exception(exc)}")
        except (EOFError, zlib.error) as exc:  # a damaged .gz around the BLF
            stats.mark_truncated(f"at byte {offset}: {readers._describe_exception(exc)}")
        finally:
            self.close()

    @staticmethod
    def _container(body: bytes, cut: bool) -> tuple[bytes, str | None]:
        """The object stream of a container body, and what was wrong with it."""
        if len(body) < _CONTAINER.size:
            return b"", "container header cut short"
        method, _ = _CONTAINER.unpack_from(body)
        payload = body[_CONTAINER.size :]
        if method == 0:
            return payload, None
        if method != 2:
            return b"", f"unknown compression method {method}"
        inflater = zlib.decompressobj()
        try:
            return inflater.decompress(payload), None if cut or inflater.eof else (
                "compressed data ends early"
            )
        except zlib.error:
            pass
        # corrupt: keep what decompresses before the damage
        inflater = zlib.decompressobj()
        out: list[bytes] = []
        for start in range(0, len(payload), 256):
            try:
                out.append(inflater.decompress(payload[start : start + 256]))
            except zlib.error:
                break
        return b"".join(out), "corrupt compressed data (the part before the damage is kept)"

    @staticmethod
    def _resync(stream: _Stream, head: bytes) -> tuple[int, bytes]:
        """Skip to the next object signature: (bytes skipped, the next 16 bytes)."""
        buffer = head
        skipped = 0
        while True:
            found = buffer.find(SIGNATURE)
            if found >= 0:
                skipped += found
                stream.unread(buffer[found:])
                return skipped, stream.read(_OBJ_BASE.size)
            more = stream.read(_READ_BYTES)
            if not more:
                return skipped + len(buffer), b""
            keep = buffer[-3:]
            skipped += len(buffer) - len(keep)
            buffer = keep + more

    def _check_complete(self) -> None:
        """A cut BLF can end on an object boundary: compare with the size the header
        claims (python-can writes it when it closes the file)."""
        if self.gzipped:
            return
        claimed = self.file_size_claimed
        actual = self.path.stat().st_size
        if claimed > actual:
            self.stats.mark_truncated(
                f"file is {actual} bytes but its header says {claimed}: cut short"
            )
        elif claimed <= _HEADER_ONLY_SIZE < actual:
            self.stats.mark_truncated(
                "BLF header was never finalized (writer did not close the file); "
                "frames buffered at the end may be missing"
            )
