"""Packet captures of a SocketCAN interface: ``.pcap`` and ``.pcapng`` (tcpdump, Wireshark).

Format facts: tcpdump.org's link-layer header type pages and the pcap / pcapng file
format drafts; libpcap issue #1247 and pull requests #1270 / #1272 for byte order.

pcap: a 24-byte header (magic 0xA1B2C3D4 for microseconds or 0xA1B23C4D for
nanoseconds, in the writer's byte order; link type in the low 16 bits of the last
field), then records of ts seconds u32, ts fraction u32, captured length u32, original
length u32, packet. pcapng: blocks of type u32, total length u32, body, total length
u32; a Section Header (0x0A0D0D0A, byte-order magic 0x1A2B3C4D) sets the byte order,
an Interface Description (1: link type u16, -, snap length u32, options: 2 if_name,
9 if_tsresol, 14 if_tsoffset) describes each interface, Enhanced Packets (6:
interface u32, time high u32, time low u32, captured u32, original u32, packet) and
obsolete Packets (2: interface u16, drops u16, ...) carry the packets; Simple Packets
(3) have no time and are bad records.

Link types read:

- 227 ``LINKTYPE_CAN_SOCKETCAN`` (``tcpdump -i can0``): the packet is a SocketCAN
  ``can_frame`` / ``canfd_frame`` whose id field is BIG-endian: CAN id and flags u32
  (0x80000000 extended, 0x40000000 remote, 0x20000000 error), payload length u8, FD
  flags u8 (1 BRS, 2 ESI, 4 FDF), 2 reserved, data. FD when FDF is set, when the
  packet is 72 bytes (a canfd_frame) or when the length is above 8. CAN XL (0x80
  of the fifth byte) is skipped, counted.
- 113 ``LINKTYPE_LINUX_SLL`` (16-byte cooked header: packet type u16, ARPHRD u16,
  address length u16, address 8, protocol u16) and 276 ``LINKTYPE_LINUX_SLL2``
  (20 bytes: protocol u16, -, interface index u32, ARPHRD u16, packet type u8,
  address length u8, address 8), big-endian headers; protocol 0x000C is a CAN frame,
  0x000D a CAN FD frame, 0x000E CAN XL (skipped). In cooked captures the SocketCAN id
  field is in the capturing host's byte order, little-endian in every capture seen
  (libpcap #1247: ``2301 0000`` for id 0x123); it is read as little-endian.

Bus names: a pcapng interface's ``if_name`` when it names one (not ``any``); an SLL2
packet's interface index as ``ifindex<N>`` (``tcpdump -i any`` captures several
buses); otherwise ``default_bus``. Packets of other protocols or link types are
counted in ``other_records``; damaged records are bad records with their byte offset.
"""

from __future__ import annotations

import io
import struct
from collections.abc import Generator
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from canwatch.frame import CAN_EFF_MASK, CAN_SFF_MASK, Frame
from canwatch.sources import readers

LINKTYPE_LINUX_SLL: Final = 113
LINKTYPE_CAN_SOCKETCAN: Final = 227
LINKTYPE_LINUX_SLL2: Final = 276
ETH_P_CAN: Final = 0x000C
ETH_P_CANFD: Final = 0x000D
ETH_P_CANXL: Final = 0x000E

CAN_EFF_FLAG: Final = 0x80000000
CAN_RTR_FLAG: Final = 0x40000000
CAN_ERR_FLAG: Final = 0x20000000
CANFD_BRS: Final = 0x01
CANFD_FDF: Final = 0x04
CANXL_XLF: Final = 0x80
_FD_LENGTHS: Final = frozenset((0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64))

PCAP_MAGICS: Final = {
    b"\xd4\xc3\xb2\xa1": ("<", 1e-6),
    b"\xa1\xb2\xc3\xd4": (">", 1e-6),
    b"\x4d\x3c\xb2\xa1": ("<", 1e-9),
    b"\xa1\xb2\x3c\x4d": (">", 1e-9),
}
PCAPNG_SHB: Final = 0x0A0D0D0A
_MAX_RECORD_BYTES: Final = 1 << 20  # a CAN packet is under 100 bytes
_READ_BYTES: Final = 1 << 20

BadRecords = list[tuple[int, int, str]]


@dataclass(slots=True)
class _Interface:
    link_type: int
    bus: str | None  # None: from default_bus (or the SLL2 interface index)
    ticks_per_second: float
    offset_s: float


class _Skip(Exception):
    """A packet that is valid but no CAN frame canwatch reads (other protocol, XL)."""


class _Bad(Exception):
    """A damaged packet; the message is the reason."""


def socketcan_frame(t: float, bus: str, packet: bytes, order: str, fd_hint: bool) -> Frame:
    """A ``can_frame`` / ``canfd_frame`` whose id field is in byte order ``order``."""
    if len(packet) < 8:
        raise _Bad(f"SocketCAN frame of {len(packet)} bytes")
    raw = int.from_bytes(packet[:4], "big" if order == ">" else "little")
    length, fd_flags = packet[4], packet[5]
    if length & CANXL_XLF:
        raise _Skip  # CAN XL header (the 0x80 bit of the fifth byte)
    is_fd = bool(fd_flags & CANFD_FDF) or fd_hint or len(packet) == 72 or length > 8
    data = packet[8 : 8 + length]
    if len(data) < length:
        raise _Bad(f"payload length {length} but {len(data)} bytes captured")
    extended = bool(raw & CAN_EFF_FLAG)
    if raw & CAN_ERR_FLAG:
        return Frame(t, bus, raw & CAN_EFF_MASK, data, True, True)
    arbitration_id = raw & (CAN_EFF_MASK if extended else CAN_SFF_MASK)
    if raw & CAN_RTR_FLAG and not is_fd:
        dlc = length if length <= 8 else 8
        return Frame(t, bus, arbitration_id, b"", extended, False, True, dlc=dlc)
    if is_fd:
        if length not in _FD_LENGTHS:
            raise _Bad(f"CAN FD length {length}")
        return Frame(
            t, bus, arbitration_id, data, extended, False, False, True, bool(fd_flags & CANFD_BRS)
        )
    return Frame(t, bus, arbitration_id, data, extended)


class PcapLogReader(readers.BlockLogReader):
    """pcap and pcapng captures of SocketCAN traffic; see the module docstring."""

    def __init__(self, path: Path, default_bus: str, *, gzipped: bool = False) -> None:
        super().__init__(path, default_bus)
        self.stats.position = "offset"
        file = readers._open_binary(path, gzipped)
        magic = file.read(4)
        if magic not in PCAP_MAGICS and magic != PCAPNG_SHB.to_bytes(4, "little"):
            file.close()
            raise readers.LogOpenError(f"{path}: not a pcap or pcapng capture")
        self._magic = magic
        self._file: io.BufferedIOBase | None = file
        self._ifindex_buses: dict[int, str] = {}

    def close(self) -> None:
        file, self._file = self._file, None
        if file is not None:
            file.close()

    # ------------------------------------------------------------------ packets
    def _packet(self, t: float, iface: _Interface, packet: bytes) -> Frame:
        link = iface.link_type
        bus = iface.bus or self.default_bus
        if link == LINKTYPE_CAN_SOCKETCAN:
            return socketcan_frame(t, bus, packet, ">", False)
        if link == LINKTYPE_LINUX_SLL:
            if len(packet) < 16:
                raise _Bad("cooked header cut short")
            protocol = int.from_bytes(packet[14:16], "big")
            body = packet[16:]
        elif link == LINKTYPE_LINUX_SLL2:
            if len(packet) < 20:
                raise _Bad("cooked v2 header cut short")
            protocol = int.from_bytes(packet[0:2], "big")
            ifindex = int.from_bytes(packet[4:8], "big")
            if iface.bus is None:
                bus = self._ifindex_bus(ifindex)
            body = packet[20:]
        else:
            raise _Skip
        if protocol == ETH_P_CAN:
            return socketcan_frame(t, bus, body, "<", False)
        if protocol == ETH_P_CANFD:
            return socketcan_frame(t, bus, body, "<", True)
        raise _Skip  # CAN XL, IP, ... on `tcpdump -i any`

    def _ifindex_bus(self, ifindex: int) -> str:
        bus = self._ifindex_buses.get(ifindex)
        if bus is None:
            if len(self._ifindex_buses) >= readers.MAX_BUSES_PER_LOG:
                raise _Bad(f"more than {readers.MAX_BUSES_PER_LOG} interfaces")
            bus = self._ifindex_buses[ifindex] = f"ifindex{ifindex}"
        return bus

    def _deliver(
        self, t: float, iface: _Interface, packet: bytes, at: int, frames: list[Frame],
        bad: BadRecords,
    ) -> None:  # fmt: skip
        try:
            frames.append(self._packet(t, iface, packet))
        except _Skip:
            self.stats.other_records += 1
        except _Bad as exc:
            bad.append((len(frames), at, str(exc)))

    # ------------------------------------------------------------------ pcap
    def _pcap(
        self, file: io.BufferedIOBase
    ) -> Generator[tuple[list[Frame], BadRecords], None, None]:
        order, unit = PCAP_MAGICS[self._magic]
        head = file.read(20)
        if len(head) < 20:
            self.stats.mark_truncated("pcap header cut short")
            return
        link_type = struct.unpack(order + "HHlLLL", head)[5] & 0xFFFF
        iface = _Interface(link_type, None, 1.0 / unit, 0.0)
        record = struct.Struct(order + "LLLL")
        offset = 24
        while True:
            frames: list[Frame] = []
            bad: BadRecords = []
            for _ in range(readers.BATCH_FRAMES):
                head = file.read(16)
                if not head:
                    yield frames, bad
                    return
                if len(head) < 16:
                    self.stats.mark_truncated(f"file cut short in a record header at byte {offset}")
                    yield frames, bad
                    return
                seconds, fraction, captured, _ = record.unpack(head)
                if captured > _MAX_RECORD_BYTES:
                    bad.append((len(frames), offset, f"impossible record length {captured}"))
                    self.stats.mark_truncated(f"cannot find the next record after byte {offset}")
                    yield frames, bad
                    return
                packet = file.read(captured)
                if len(packet) < captured:
                    self.stats.mark_truncated(f"file cut short in a record at byte {offset}")
                    yield frames, bad
                    return
                self._deliver(seconds + fraction * unit, iface, packet, offset, frames, bad)
                offset += 16 + captured
            yield frames, bad

    # ------------------------------------------------------------------ pcapng
    def _pcapng(
        self, file: io.BufferedIOBase
    ) -> Generator[tuple[list[Frame], BadRecords], None, None]:
        order = "<"
        interfaces: list[_Interface] = []
        offset = 0
        pending = PCAPNG_SHB.to_bytes(4, "little")  # the block type already read
        while True:
            frames: list[Frame] = []
            bad: BadRecords = []
            for _ in range(readers.BATCH_FRAMES):
                head = pending + file.read(8 - len(pending))
                pending = b""
                if not head:
                    yield frames, bad
                    return
                if len(head) < 8:
                    self.stats.mark_truncated(f"file cut short in a block header at byte {offset}")
                    yield frames, bad
                    return
                block_type = int.from_bytes(head[:4], "little" if order == "<" else "big")
                if block_type == PCAPNG_SHB:
                    magic = file.read(4)
                    if magic == b"\x4d\x3c\x2b\x1a":
                        order = "<"
                    elif magic == b"\x1a\x2b\x3c\x4d":
                        order = ">"
                    else:
                        bad.append((len(frames), offset, "section header without byte-order magic"))
                        self.stats.mark_truncated(f"unreadable section header at byte {offset}")
                        yield frames, bad
                        return
                    total = struct.unpack(order + "L", head[4:8])[0]
                    if total < 28 or total % 4 or total > _MAX_RECORD_BYTES:
                        bad.append((len(frames), offset, f"impossible section length {total}"))
                        self.stats.mark_truncated(f"cannot read on after byte {offset}")
                        yield frames, bad
                        return
                    body = magic + file.read(total - 12)
                    interfaces = []  # interface numbers restart in each section
                else:
                    total = struct.unpack(order + "L", head[4:8])[0]
                    if total < 12 or total % 4 or total > _MAX_RECORD_BYTES:
                        bad.append((len(frames), offset, f"impossible block length {total}"))
                        self.stats.mark_truncated(f"cannot find the next block after byte {offset}")
                        yield frames, bad
                        return
                    body = file.read(total - 8)
                if len(body) < total - 8:
                    self.stats.mark_truncated(f"file cut short in a block at byte {offset}")
                    yield frames, bad
                    return
                content = body[:-4]
                try:
                    if block_type == 1:
                        interfaces.append(self._idb(content, order))
                    elif block_type == 6:
                        index, high, low, captured = struct.unpack_from(order + "LLLL", content)
                        self._ng_packet(
                            interfaces,
                            index,
                            high << 32 | low,
                            content[20 : 20 + captured],
                            captured,
                            offset,
                            frames,
                            bad,
                        )
                    elif block_type == 2:
                        index, _, high, low, captured = struct.unpack_from(order + "HHLLL", content)
                        self._ng_packet(
                            interfaces,
                            index,
                            high << 32 | low,
                            content[20 : 20 + captured],
                            captured,
                            offset,
                            frames,
                            bad,
                        )
                    elif block_type == 3:
                        bad.append((len(frames), offset, "simple packet block has no time stamp"))
                    elif block_type != PCAPNG_SHB:
                        self.stats.other_records += 1  # statistics, name resolution, ...
                except struct.error:
                    bad.append((len(frames), offset, f"block type {block_type} too short"))
                offset += total
            yield frames, bad

    def _ng_packet(
        self, interfaces: list[_Interface], index: int, ticks: int, packet: bytes, captured: int,
        at: int, frames: list[Frame], bad: BadRecords,
    ) -> None:  # fmt: skip
        if index >= len(interfaces):
            bad.append((len(frames), at, f"packet of undescribed interface {index}"))
            return
        if len(packet) < captured:
            bad.append((len(frames), at, "packet longer than its block"))
            return
        iface = interfaces[index]
        t = ticks / iface.ticks_per_second + iface.offset_s
        self._deliver(t, iface, packet, at, frames, bad)

    def _idb(self, content: bytes, order: str) -> _Interface:
        link_type = struct.unpack_from(order + "H", content)[0]
        bus: str | None = None
        ticks = 1e6
        offset_s = 0.0
        pos = 8
        while pos + 4 <= len(content):
            code, length = struct.unpack_from(order + "HH", content, pos)
            value = content[pos + 4 : pos + 4 + length]
            pos += 4 + (length + 3) // 4 * 4
            if code == 0:
                break
            if code == 2:
                name = value.rstrip(b"\x00").decode("utf-8", "replace")
                if name and name != "any" and name.isprintable() and len(name) <= 64:
                    bus = name
            elif code == 9 and value:
                resolution = value[0]
                ticks = float(2 ** (resolution & 0x7F)) if resolution & 0x80 else 10.0**resolution
            elif code == 14 and len(value) >= 8:
                offset_s = float(struct.unpack(order + "q", value[:8])[0])
        return _Interface(link_type, bus, ticks, offset_s)

    def _blocks(self) -> Generator[tuple[list[Frame], BadRecords], None, None]:
        file = self._file
        if file is None:
            return
        try:
            if self._magic in PCAP_MAGICS:
                yield from self._pcap(file)
            else:
                yield from self._pcapng(file)
        except (OSError, EOFError, ValueError) as exc:
            self.stats.mark_truncated(readers._describe_exception(exc))
        finally:
            self.close()
