"""Our chunked SocketCAN reader: every frame the kernel has queued, in one wake-up.

python-can's Notifier on the event loop reads one frame per wake-up (a ``select``, a
``recvmsg``, a ``can.Message``, a queue hand-off, a task switch, then canwatch's whole
per-batch path for a batch of one): at the 3,000 frames/s of a two-bus robot that cost
over a third of a core here, on a controller whose CPU belongs to the robot program
(BENCHMARKS.md, footprint). The bus itself stays python-can's ``SocketcanBus`` (socket
options, error frames, CAN FD, filters, clean errors when the interface goes away);
only the reading is ours:

- the event loop wakes when the socket is readable, then :func:`drain` takes every
  queued frame with non-blocking ``recvmsg`` calls (at most ``MAX_BATCH``) as one batch;
- after a batch the reader sleeps long enough for about ``TARGET_BATCH`` frames to
  arrive (5 to 50 ms), so frames gather in the kernel's receive queue meanwhile and
  every per-batch cost of the pipeline is paid once per hundred frames. Nothing is late
  in log time: the kernel stamps each frame when it arrives (``SO_TIMESTAMPNS``, the
  stamp python-can reads too), the dashboard's tick is 100 ms anyway, and 100 frames
  are well inside the kernel's queue (about 270 in the default 208 KiB receive buffer);
- frames are read exactly as python-can's ``dissect_can_frame`` reads them (a test holds
  the two equal), so DLC, CAN FD lengths and flags mean what they meant through
  ``can.Message``;
- the kernel's count of frames it dropped because this socket's queue was full
  (``SO_RXQ_OVFL``) is read with every frame: :attr:`SocketcanReader.dropped`, never a
  silent loss.
"""

from __future__ import annotations

import asyncio
import logging
import socket
import struct
import time
from collections.abc import AsyncIterator, Sequence
from typing import Final

from can.interfaces.socketcan import constants

from canwatch.frame import (
    CAN_EFF_FLAG,
    CAN_EFF_MASK,
    CAN_ERR_FLAG,
    CAN_RTR_FLAG,
    CAN_SFF_MASK,
    Frame,
)

logger = logging.getLogger(__name__)

#: after a batch the reader sleeps long enough for about TARGET_BATCH frames to arrive,
#: between COALESCE_MIN_S and COALESCE_MAX_S: 50 ms on a 2,000 frames/s bus, 13 ms on a
#: saturated one (7,800 frames/s; about 100 frames, well inside the kernel's queue)
TARGET_BATCH: Final = 100
COALESCE_MIN_S: Final = 0.005
COALESCE_MAX_S: Final = 0.050
MAX_BATCH: Final = 5000
#: asked for; the kernel caps it at net.core.rmem_max (the default, 208 KiB, holds ~270)
RCVBUF_BYTES: Final = 1 << 20
SO_RXQ_OVFL: Final = 40  # socket(7): a uint32 drop count with every message
_SO_TIMESTAMPNS: Final = constants.SO_TIMESTAMPNS
_ANCILLARY: Final = socket.CMSG_SPACE(16) + socket.CMSG_SPACE(4)  # timespec + drop count
_HEAD: Final = struct.Struct("=IBBBB")  # can_id, len, flags (FD), res0, len8_dlc
_TIMESPEC: Final = struct.Struct("@ll")
_U32: Final = struct.Struct("@I")
_CANFD_MTU: Final = constants.CANFD_MTU
_CAN_MTU: Final = 16  # sizeof(struct can_frame)
_BRS: Final = constants.CANFD_BRS
#: a length as python-can's dissect_can_frame reads it: rounded up to a CAN FD length
_FD_LENGTH: Final = tuple(
    min(v for v in (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64) if v >= n)
    for n in range(65)
)


def parse_frame(cf: bytes, ancillary: list[tuple[int, int, bytes]], bus: str) -> tuple[Frame, int]:
    """One ``struct can_frame`` / ``canfd_frame`` -> (Frame, the socket's drop count or -1).

    The same reading as python-can's ``capture_message`` + canwatch's
    ``frame_from_message`` (a test holds them equal), without the ``can.Message``."""
    can_id, length, flags, _res, len8 = _HEAD.unpack_from(cf)
    timestamp = 0.0
    dropped = -1
    for level, kind, payload in ancillary:
        if level == socket.SOL_SOCKET:
            if kind == _SO_TIMESTAMPNS:
                seconds, nanoseconds = _TIMESPEC.unpack_from(payload)
                timestamp = seconds + nanoseconds * 1e-9
            elif kind == SO_RXQ_OVFL:
                dropped = _U32.unpack_from(payload)[0]
    if not timestamp:  # no kernel stamp (never on a CAN socket): the time it was read
        timestamp = time.time()
    length = _FD_LENGTH[length] if length <= 64 else 64
    is_fd = len(cf) == _CANFD_MTU
    if is_fd:
        dlc = length
        brs = bool(flags & _BRS)
    else:
        # CAN 2.0: 8 data bytes may carry a raw DLC of 9..15 (len8_dlc)
        dlc = len8 if length == 8 and 8 < len8 <= 15 else length
        brs = False
    is_extended = bool(can_id & CAN_EFF_FLAG)
    is_error = bool(can_id & CAN_ERR_FLAG)
    is_remote = bool(can_id & CAN_RTR_FLAG)
    frame = Frame(
        timestamp,
        bus,
        can_id & (CAN_EFF_MASK if is_extended or is_error else CAN_SFF_MASK),
        b"" if is_remote else cf[8 : 8 + length],
        is_extended,
        is_error,
        is_remote,
        is_fd,
        brs,
        dlc,
    )
    return frame, dropped


class SocketcanReader:
    """Reads one SocketCAN socket in batches on the running event loop."""

    def __init__(self, sock: socket.socket, bus: str) -> None:
        self.sock = sock
        self.bus = bus
        #: frames the kernel dropped because this socket's queue was full (SO_RXQ_OVFL)
        self.dropped = 0
        self.batches_read = 0
        sock.setblocking(False)
        for option, value in ((SO_RXQ_OVFL, 1), (socket.SO_RCVBUF, RCVBUF_BYTES)):
            try:
                sock.setsockopt(socket.SOL_SOCKET, option, value)
            except OSError as exc:  # an old kernel: losses are then only in `ip -s link`
                logger.debug("%s: socket option %d not set: %s", bus, option, exc)

    def drain(self, limit: int = MAX_BATCH) -> list[Frame]:
        """Every frame queued now (at most ``limit``); raises OSError when the socket fails."""
        recvmsg = self.sock.recvmsg
        bus = self.bus
        batch: list[Frame] = []
        append = batch.append
        dropped = -1
        for _ in range(limit):
            try:
                cf, ancillary, _flags, _addr = recvmsg(_CANFD_MTU, _ANCILLARY)
            except (BlockingIOError, InterruptedError):
                break
            if len(cf) not in (_CAN_MTU, _CANFD_MTU):
                raise ConnectionError(f"{bus}: {len(cf)} bytes from the CAN socket")
            frame, count = parse_frame(cf, ancillary, bus)
            append(frame)
            if count > dropped:
                dropped = count
        if dropped > self.dropped:
            logger.warning(
                "%s: the kernel dropped %d frames: this socket's queue was full",
                bus,
                dropped - self.dropped,
            )
            self.dropped = dropped
        return batch

    async def batches(self) -> AsyncIterator[Sequence[Frame]]:
        """Batches until the socket fails (the error is raised)."""
        loop = asyncio.get_running_loop()
        fd = self.sock.fileno()
        last = loop.time()
        while True:
            batch = self.drain()
            now = loop.time()
            if batch:
                self.batches_read += 1
                yield batch
                if len(batch) >= MAX_BATCH:
                    last = now
                    continue  # more is waiting: take it now
                rate = len(batch) / max(now - last, 1e-3)
                last = now
                await asyncio.sleep(min(COALESCE_MAX_S, max(COALESCE_MIN_S, TARGET_BATCH / rate)))
                continue
            readable = loop.create_future()
            loop.add_reader(fd, _ready, readable)
            try:
                await readable
            finally:
                loop.remove_reader(fd)
            last = loop.time()


def _ready(future: asyncio.Future[None]) -> None:
    if not future.done():
        future.set_result(None)
