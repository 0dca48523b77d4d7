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
- after a batch the reader sleeps until its socket's queue would be about half full
  (``QUEUE_FILL`` of :func:`queue_room`, 5 to 250 ms), so frames gather in the kernel's
  receive queue meanwhile and every per-batch cost of the pipeline is paid once per
  hundred frames or more. Nothing is late in log time: the kernel stamps each frame
  when it arrives (``SO_TIMESTAMPNS``, the stamp python-can reads too), and the
  dashboard's tick is 100 ms anyway. The queue's room is read from the socket: the
  receive budget the kernel set (``SO_RCVBUF``, asked at 1 MiB, capped at
  ``net.core.rmem_max`` and doubled, socket(7): 416 KiB on a default kernel) over what
  it charges a frame (``FRAME_CHARGE_BYTES``), about 400 frames. The queue fills on
  while the loop is busy (a long tick at the 5-bus limit), so the sleep is shortened
  by how late the reader's timer fired lately;
- the live ticker takes every queued frame itself before it judges (:meth:`take`, so it
  sees every frame up to its time) and puts the reader's wake-up off by a whole sleep:
  the reader then wakes on its own only when the ticker is late or the bus is busier
  than half a queue per tick (about 2,000 frames/s on a default kernel); on a quiet
  bus never. A wake-up costs a cold core beside a robot program, so at the realistic
  load the tick does all the reading (BENCHMARKS.md, footprint);
- a reader that wakes on its timer empties the other buses' sockets too
  (:meth:`SocketcanReader.prefetch`: their frames wait for their next batch or the
  ticker's take, their own wake-ups are put off), so the buses share one wake-up
  between two ticks: each wake-up costs a cold core beside a robot program;
- frames are read exactly as python-can's ``dissect_can_frame`` reads them (a test holds
  the two equal), so DLC, CAN FD lengths and flags mean what they meant through
  ``can.Message``;
- the kernel's count of frames it dropped because this socket's queue was full
  (``SO_RXQ_OVFL``) is read with every frame: :attr:`SocketcanReader.dropped`, never a
  silent loss;
- on Linux a batch is read with ``recvmmsg`` (:class:`_BulkReceiver`: up to
  ``BULK_FRAMES`` frames per system call, through ctypes, into buffers allocated once)
  and the frames, stamps and drop counts are unpacked from those buffers in bulk: one
  ``recvmsg`` per frame (its tuple, list and bytes objects, the ancillary walk) was
  half the reader's CPU time at the realistic load (BENCHMARKS.md, footprint). Without
  ``recvmmsg`` in the C library (or for a socket-like object) the reader falls back to
  one ``recvmsg`` per frame; a test holds both readings equal.

Why one long module: the frame reading (``parse_frame``, the bulk receiver) and the
reader's schedule (batches, the ticker's take, the shared timed wake-up) are one
contract with the kernel's queue: split apart, a change to either could let the queue
overflow without the other noticing.
"""

from __future__ import annotations

import asyncio
import ctypes
import ctypes.util
import errno
import logging
import socket
import struct
import sys
import time
from collections.abc import AsyncIterator, Sequence
from typing import Any, Final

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

#: after a batch the reader sleeps until its queue would be QUEUE_FILL full, between
#: COALESCE_MIN_S and COALESCE_MAX_S: on a default kernel (room for ~400 frames) 108 ms
#: on a 1,900 frames/s bus, so the 100 ms tick reads it first; 26 ms on a saturated one
#: (7,800 frames/s); on a quiet bus (heartbeats only) longer than the live ticker's
#: 100 ms, which takes the frames itself before it judges
QUEUE_FILL: Final = 0.5
RATE_MIN_S: Final = 0.004  # the shortest time a take measures a rate over (< COALESCE_MIN_S)
COALESCE_MIN_S: Final = 0.005
COALESCE_MAX_S: Final = 0.250
MAX_BATCH: Final = 5000
#: asked for; the kernel caps it at net.core.rmem_max (208 KiB by default) and doubles
#: it (socket(7)): a receive budget of 416 KiB on a default kernel
RCVBUF_BYTES: Final = 1 << 20
#: the budget when the socket cannot say (net.core.rmem_default, not doubled)
DEFAULT_RCVBUF_BYTES: Final = 212_992
#: What the kernel charges the receive budget per queued frame: the frame's sk_buff
#: "truesize" (its data, ``skb_shared_info`` and ``struct sk_buff``), about 700-770
#: bytes on a 64-bit kernel for a Classical or an FD frame (a 16-byte AF_UNIX datagram
#: here: 766). Taken high, so the queue's room is under- rather than overestimated.
FRAME_CHARGE_BYTES: Final = 1024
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


#: frames per recvmmsg call (the reader calls again while a call fills every slot)
BULK_FRAMES: Final = 256
_SOL_SOCKET: Final = socket.SOL_SOCKET
_MSG_DONTWAIT: Final = socket.MSG_DONTWAIT
_CMSG_TS: Final = socket.CMSG_SPACE(16)  # a timespec's cmsg, padded
#: the usual control data of one frame on a 64-bit Linux, as the kernel writes it: the
#: SO_TIMESTAMPNS cmsg (len, level, type, tv_sec, tv_nsec), then SO_RXQ_OVFL's
#: (len, level, type, count, padding); anything else is walked cmsg by cmsg
_CONTROL_PAIR: Final = struct.Struct("@QiiqqQiiI4x")
_CMSG_HEAD: Final = struct.Struct("@Nii")  # cmsg_len, cmsg_level, cmsg_type
_DATA: Final = struct.Struct("=IBBBB64s")  # a canfd_frame-sized slot
#: one frame's slot in the receive buffer: its control data, then its frame (8-aligned)
_SLOT: Final = -(-(_ANCILLARY + _CANFD_MTU) // 8) * 8
#: a slot on a 64-bit Linux read at once, for a struct can_frame: the usual control data
#: (see _CONTROL_PAIR), then can_id, len, flags, res0, len8_dlc and 8 data bytes
_SLOT_PAIR: Final = struct.Struct("@QiiqqQiiI4xIBBBB8s56x")
_NEW_FRAME: Final = object.__new__


class _IoVec(ctypes.Structure):
    _fields_ = (("iov_base", ctypes.c_void_p), ("iov_len", ctypes.c_size_t))


class _MsgHdr(ctypes.Structure):
    _fields_ = (
        ("msg_name", ctypes.c_void_p),
        ("msg_namelen", ctypes.c_uint32),
        ("msg_iov", ctypes.POINTER(_IoVec)),
        ("msg_iovlen", ctypes.c_size_t),
        ("msg_control", ctypes.c_void_p),
        ("msg_controllen", ctypes.c_size_t),
        ("msg_flags", ctypes.c_int),
    )


class _MMsgHdr(ctypes.Structure):
    _fields_ = (("msg_hdr", _MsgHdr), ("msg_len", ctypes.c_uint))


def _load_recvmmsg() -> Any:
    """libc's recvmmsg, or None (not Linux, no such symbol, no ctypes)."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        fn = libc.recvmmsg
    except (OSError, AttributeError):
        return None
    fn.argtypes = (
        ctypes.c_int,
        ctypes.POINTER(_MMsgHdr),
        ctypes.c_uint,
        ctypes.c_int,
        ctypes.c_void_p,
    )
    fn.restype = ctypes.c_int
    return fn


_RECVMMSG: Final = _load_recvmmsg()


def _walk_control(control: bytes) -> tuple[float, int]:
    """(kernel timestamp or 0.0, drop count or -1) from one frame's control data, any
    shape: the same reading as :func:`parse_frame`'s walk of Python's ancillary list."""
    timestamp = 0.0
    dropped = -1
    offset = 0
    head = _CMSG_HEAD.size
    while offset + head <= len(control):
        length, level, kind = _CMSG_HEAD.unpack_from(control, offset)
        if length < head:
            break
        payload = control[offset + head : offset + length]
        if level == _SOL_SOCKET:
            if kind == _SO_TIMESTAMPNS and len(payload) >= _TIMESPEC.size:
                seconds, nanoseconds = _TIMESPEC.unpack_from(payload)
                timestamp = seconds + nanoseconds * 1e-9
            elif kind == SO_RXQ_OVFL and len(payload) >= _U32.size:
                dropped = _U32.unpack_from(payload)[0]
        offset += socket.CMSG_SPACE(length - head)
    return timestamp, dropped


class _BulkReceiver:
    """recvmmsg into a buffer allocated once: BULK_FRAMES slots, each with room for the
    two cmsgs of a frame followed by a canfd_frame, so that one struct reads a whole
    usual frame (one tuple a frame instead of two, and no zip of three streams)."""

    def __init__(self, fd: int) -> None:
        self.fd = fd
        n = BULK_FRAMES
        self.slots = ctypes.create_string_buffer(n * _SLOT)
        self.iovecs = (_IoVec * n)()
        self.headers = (_MMsgHdr * n)()
        slots_at = ctypes.addressof(self.slots)
        for i in range(n):
            self.iovecs[i].iov_base = slots_at + i * _SLOT + _ANCILLARY
            self.iovecs[i].iov_len = _CANFD_MTU
            hdr = self.headers[i].msg_hdr
            hdr.msg_iov = ctypes.pointer(self.iovecs[i])
            hdr.msg_iovlen = 1
            hdr.msg_control = slots_at + i * _SLOT
            hdr.msg_controllen = _ANCILLARY
        # the kernel rewrites msg_controllen, msg_flags and msg_len of each header it
        # fills: those (the previous call's) are reset from this copy before a call
        self.template = ctypes.string_at(
            ctypes.addressof(self.headers), ctypes.sizeof(self.headers)
        )
        stride = self.stride = ctypes.sizeof(_MMsgHdr)
        self.filled = n  # headers the previous call may have rewritten
        controllen_at = _MMsgHdr.msg_hdr.offset + _MsgHdr.msg_controllen.offset
        len_at = _MMsgHdr.msg_len.offset
        size_format = {4: "I", 8: "Q"}[ctypes.sizeof(ctypes.c_size_t)]
        self.lengths = struct.Struct(
            f"@{controllen_at}x{size_format}{len_at - controllen_at - ctypes.sizeof(ctypes.c_size_t)}xI"
            f"{stride - len_at - 4}x"
        )
        # the fast reading of the usual control data needs a 64-bit layout
        self.pair_size = (
            _CONTROL_PAIR.size
            if _CONTROL_PAIR.size == _ANCILLARY
            and _CMSG_TS == 32
            and ctypes.sizeof(ctypes.c_size_t) == 8
            and _SLOT_PAIR.size == _SLOT
            else -1
        )

    def receive(self, most: int) -> int:
        """Frames received into the buffers, at most ``most`` (0: none queued); raises
        OSError."""
        ctypes.memmove(self.headers, self.template, self.filled * self.stride)
        got = int(_RECVMMSG(self.fd, self.headers, min(most, BULK_FRAMES), _MSG_DONTWAIT, None))
        self.filled = got if got > 0 else 1  # a failed call: its first header, to be safe
        if got < 0:
            code = ctypes.get_errno()
            if code in (errno.EAGAIN, errno.EWOULDBLOCK, errno.EINTR):
                return 0
            raise OSError(code, f"recvmmsg: {errno.errorcode.get(code, code)}")
        return got

    def frames(self, got: int, bus: str, append: Any) -> int:
        """Append the ``got`` received frames to a batch; returns the highest drop count
        (-1: none). Raises ConnectionError for a datagram that is no CAN frame."""
        dropped = -1
        headers = memoryview(self.headers).cast("B")[: got * self.stride]
        slots = memoryview(self.slots)
        pair_size = self.pair_size
        if pair_size > 0:
            rows: Any = _SLOT_PAIR.iter_unpack(slots[: got * _SLOT])
        else:  # another layout: every frame by the general reading below
            rows = ((0, -1, -1, 0, 0, 0, -1, -1, 0, 0, 0, 0, 0, 0, b"") for _ in range(got))
        sol, stamp_kind, drops_kind = _SOL_SOCKET, _SO_TIMESTAMPNS, SO_RXQ_OVFL
        fd_length, eff, err, rtr = _FD_LENGTH, CAN_EFF_FLAG, CAN_ERR_FLAG, CAN_RTR_FLAG
        eff_mask, sff_mask, brs_flag = CAN_EFF_MASK, CAN_SFF_MASK, _BRS
        new_frame = _NEW_FRAME
        for i, ((used, size), row) in enumerate(
            zip(self.lengths.iter_unpack(headers), rows, strict=True)
        ):
            (
                _l1, level1, kind1, seconds, nanoseconds, _l2, level2, kind2, count,
                can_id, length, flags, _res, len8, payload,
            ) = row  # fmt: skip
            if level1 == sol and kind1 == stamp_kind and seconds | nanoseconds:
                if used == pair_size and level2 == sol and kind2 == drops_kind:
                    if count > dropped:
                        dropped = count
                elif used != _CMSG_TS:
                    count = None  # another shape: walked below
            else:
                count = None
            if size == _CAN_MTU and length <= 8 and count is not None and not len8:
                # the usual frame (a struct can_frame, its stamp, no raw DLC): every
                # field set without the dataclass __init__, as the reading below would
                frame = new_frame(Frame)
                frame.timestamp = seconds + nanoseconds * 1e-9
                frame.bus = bus
                extended = frame.is_extended = can_id & eff != 0
                error = frame.is_error = can_id & err != 0
                frame.arbitration_id = can_id & (eff_mask if extended or error else sff_mask)
                if can_id & rtr:
                    frame.is_remote = True
                    frame.data = b""
                else:
                    frame.is_remote = False
                    frame.data = payload if length == 8 else payload[:length]
                frame.is_fd = frame.bitrate_switch = False
                frame.dlc = length
                append(frame)
                continue
            can_id, length, flags, _res, len8, payload = _DATA.unpack_from(
                slots, i * _SLOT + _ANCILLARY
            )
            if (
                level1 == sol
                and kind1 == stamp_kind
                and used == pair_size
                and (level2 == sol and kind2 == drops_kind)
            ):
                timestamp = seconds + nanoseconds * 1e-9
            elif level1 == sol and kind1 == stamp_kind and used == _CMSG_TS:
                timestamp = seconds + nanoseconds * 1e-9
                count = -1
            else:  # another shape: walked as parse_frame walks Python's ancillary list
                start = i * _SLOT
                timestamp, count = _walk_control(bytes(slots[start : start + used]))
            if not timestamp:  # no kernel stamp (never on a CAN socket): the time it was read
                timestamp = time.time()
            assert count is not None
            if count > dropped:
                dropped = count
            length = fd_length[length] if length <= 64 else 64
            if size == _CAN_MTU:
                # CAN 2.0: 8 data bytes may carry a raw DLC of 9..15 (len8_dlc)
                dlc = len8 if length == 8 and 8 < len8 <= 15 else length
                if length > 8:
                    length = 8  # what a can_frame holds
                is_fd = brs = False
            elif size == _CANFD_MTU:
                dlc = length
                is_fd = True
                brs = bool(flags & brs_flag)
            else:
                raise ConnectionError(f"{bus}: {size} bytes from the CAN socket")
            is_extended = bool(can_id & eff)
            is_error = bool(can_id & err)
            is_remote = bool(can_id & rtr)
            append(
                Frame(
                    timestamp,
                    bus,
                    can_id & (eff_mask if is_extended or is_error else sff_mask),
                    b"" if is_remote else payload[:length],
                    is_extended,
                    is_error,
                    is_remote,
                    is_fd,
                    brs,
                    dlc,
                )
            )
        return dropped


def queue_room(sock: Any) -> int:
    """Frames ``sock``'s receive queue holds before the kernel drops one (an estimate,
    low rather than high): the receive budget the kernel set over FRAME_CHARGE_BYTES."""
    try:
        budget = int(sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF))
    except (OSError, AttributeError, TypeError, ValueError):
        budget = DEFAULT_RCVBUF_BYTES
    return max(16, budget // FRAME_CHARGE_BYTES)


class SocketcanReader:
    """Reads one SocketCAN socket in batches on the running event loop."""

    def __init__(self, sock: socket.socket, bus: str) -> None:
        self.sock = sock
        self.bus = bus
        #: frames the kernel dropped because this socket's queue was full (SO_RXQ_OVFL)
        self.dropped = 0
        self.batches_read = 0
        #: frames taken by either the reader or the ticker (the rate the sleep is set by)
        self.frames_read = 0
        self._delay = COALESCE_MAX_S
        # the reading rate the sleep is set by: frames_read since this monotonic time
        self._rate_since = time.monotonic()
        self._rate_counted = 0
        self._stall = 0.0  # how late the loop let the timer fire lately (_note_lateness)
        self._wake: asyncio.Future[bool] | None = None
        #: frames read when another bus's reader woke (prefetch), for the next batch
        self._carry: list[Frame] = []
        self._timer: asyncio.TimerHandle | None = None
        sock.setblocking(False)
        self._bulk: _BulkReceiver | None = (
            _BulkReceiver(sock.fileno())
            if _RECVMMSG is not None and isinstance(sock, socket.socket)
            else None
        )
        for option, value in ((SO_RXQ_OVFL, 1), (socket.SO_RCVBUF, RCVBUF_BYTES)):
            try:
                sock.setsockopt(socket.SOL_SOCKET, option, value)
            except OSError as exc:  # an old kernel: losses are then only in `ip -s link`
                logger.debug("%s: socket option %d not set: %s", bus, option, exc)
        #: the frames the queue holds (queue_room) and those it may hold when the
        #: reader's own wake-up comes (QUEUE_FILL of them)
        self.queue_frames = queue_room(sock)
        self.wake_frames = max(1, int(self.queue_frames * QUEUE_FILL))

    def drain(self, limit: int = MAX_BATCH) -> list[Frame]:
        """Every frame queued now (at most ``limit``); raises OSError when the socket fails."""
        bus = self.bus
        batch: list[Frame] = []
        append = batch.append
        dropped = -1
        bulk = self._bulk
        if bulk is not None:
            while len(batch) < limit:
                got = bulk.receive(limit - len(batch))
                if not got:
                    break
                count = bulk.frames(got, bus, append)
                if count > dropped:
                    dropped = count
                if got < BULK_FRAMES:
                    break  # the queue is empty
            self._note_dropped(dropped)
            self.frames_read += len(batch)
            return batch
        recvmsg = self.sock.recvmsg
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
        self._note_dropped(dropped)
        self.frames_read += len(batch)
        return batch

    def _note_dropped(self, dropped: int) -> None:
        bus = self.bus
        if dropped > self.dropped:
            logger.warning(
                "%s: the kernel dropped %d frames: this socket's queue was full",
                bus,
                dropped - self.dropped,
            )
            self.dropped = dropped

    def take(self) -> list[Frame]:
        """Every frame queued now, taken by the live ticker before it judges (so it sees
        every frame up to its time); the reader's own wake-up is then put off by a whole
        sleep, so it only wakes when the ticker is late or the bus is busy.

        The sleep is set again from the rate the ticker sees: a reader that slept
        through a quiet start is never woken by its timer while the ticker keeps
        putting it off, so a bus that turns busy would otherwise keep the quiet sleep
        and overflow its queue between two ticks."""
        batch = self._drain_with_carry()
        now = time.monotonic()
        if now - self._rate_since >= RATE_MIN_S:  # else too short to measure: kept
            self._retime(now)
        self._put_off()
        return batch

    def _retime(self, now: float) -> None:
        """Set the sleep so that the queue is about QUEUE_FILL full when it ends, from
        the frames read (by the reader and the ticker) since the last retiming, less
        the loop's recent lateness. Frames found at once after a quiet wait are taken
        to have come within a millisecond."""
        rate = (self.frames_read - self._rate_counted) / max(now - self._rate_since, 1e-3)
        self._restart_rate(now)
        self._delay = (
            min(COALESCE_MAX_S, max(COALESCE_MIN_S, self.wake_frames / rate - self._stall))
            if rate > 0
            else COALESCE_MAX_S
        )

    def _restart_rate(self, now: float) -> None:
        self._rate_since, self._rate_counted = now, self.frames_read

    def _note_lateness(self, late: float) -> None:
        """The timer fired ``late`` seconds after its time: the loop was busy (a long
        tick at a high rate). The queue keeps filling meanwhile, so the sleep is
        shortened by the longest recent lateness, which fades by a tenth a wake-up."""
        self._stall = min(COALESCE_MAX_S, max(late, self._stall * 0.9))

    def _drain_with_carry(self) -> list[Frame]:
        """The frames kept by :meth:`prefetch`, then every frame queued now; raises
        OSError before the kept frames are let go."""
        carry = self._carry
        batch = self.drain()
        if carry:
            self._carry = []
            batch = carry + batch
        return batch

    def _put_off(self) -> None:
        """The socket was just emptied: the reader's timer starts a whole sleep again."""
        timer = self._timer
        wake = self._wake
        if timer is not None and wake is not None and not wake.done():
            timer.cancel()
            self._timer = wake.get_loop().call_later(self._delay, _timed_out, wake)

    def prefetch(self) -> None:
        """Another bus's reader woke on its timer: empty this socket now too, keeping
        the frames for this reader's next batch or the ticker's take, and put this
        reader's own wake-up off. On a controller every wake-up costs a cold core
        (a few hundred microseconds beside a robot program; BENCHMARKS.md, footprint):
        the buses then share one wake-up between two ticks instead of one each. Only a
        reader asleep on its timer is emptied (one waiting for its socket has nothing)."""
        if self._timer is None or self._wake is None or self._wake.done():
            return
        try:
            batch = self.drain()
        except OSError:
            self.wake()  # the reader raises it itself
            return
        if batch:
            self._carry.extend(batch)
        self._put_off()

    def wake(self) -> None:
        """Wake the reader now (the ticker's drain failed: the reader raises it itself)."""
        if self._wake is not None:
            _ready(self._wake)

    async def batches(self) -> AsyncIterator[Sequence[Frame]]:
        """Batches until the socket fails (the error is raised, after any frames kept)."""
        loop = asyncio.get_running_loop()
        fd = self.sock.fileno()
        self._restart_rate(time.monotonic())
        group = _SLEEPERS.setdefault(loop, set())
        group.add(self)
        timed_out = False
        try:
            while True:
                try:
                    batch = self._drain_with_carry()
                except OSError:
                    carry, self._carry = self._carry, []
                    if carry:
                        yield carry  # frames read before the failure are kept
                    raise
                if timed_out:
                    # this wake-up is paid for: the other buses' sockets are read too
                    for other in group:
                        if other is not self:
                            other.prefetch()
                    timed_out = False
                if batch:
                    self.batches_read += 1
                    yield batch
                    if len(batch) >= MAX_BATCH:
                        self._restart_rate(time.monotonic())
                        continue  # more is waiting: take it now
                    # the rate counts the frames the ticker took meanwhile too
                    self._retime(time.monotonic())
                    wake = self._wake = loop.create_future()
                    self._timer = loop.call_later(self._delay, _timed_out, wake)
                    try:
                        timed_out = await wake
                        if timed_out:
                            self._note_lateness(loop.time() - self._timer.when())
                    finally:
                        self._timer.cancel()
                        self._timer = self._wake = None
                    continue
                readable = loop.create_future()
                loop.add_reader(fd, _ready, readable)
                try:
                    await readable
                finally:
                    loop.remove_reader(fd)
                self._restart_rate(time.monotonic())  # the quiet wait is no rate
        finally:
            group.discard(self)
            if not group:
                _SLEEPERS.pop(loop, None)


#: the SocketCAN readers reading on each event loop (the ones a timed wake-up empties too)
_SLEEPERS: dict[asyncio.AbstractEventLoop, set[SocketcanReader]] = {}


def _timed_out(future: asyncio.Future[bool]) -> None:
    """The reader's timer: it woke because its sleep ran out (True)."""
    if not future.done():
        future.set_result(True)


def _ready(future: asyncio.Future[Any]) -> None:
    """Woken before its time (a readable socket, the ticker's take, a failure): None."""
    if not future.done():
        future.set_result(None)
