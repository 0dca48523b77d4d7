"""Bus load: the exact number of bits each frame takes on the wire, and 1 s load windows.

Counting payload bytes alone under-reports load badly (61 % read as 25 % on a
SystemCore bus), so every frame is counted whole, stuff bits included, the way
can-utils ``canbusload -e`` ("exact") does for Classical CAN. canbusload has no CAN FD
exact mode; FD follows ISO 11898-1:2015 below.

Classical CAN (stuff bits, not drawn, follow every 5th equal bit in the span marked)::

    base (11-bit id), 47 + 8n bits before stuffing
    +---+-------------+---+---+--+-----+---------+--------+--+---+--+-------+-----+
    |SOF|   ID 10..0  |RTR|IDE|r0| DLC |data 8n  | CRC 15 |CD|ACK|AD| EOF 7 |IFS 3|
    | 1 |     11      | 1 | 0 | 0|  4  |         |        | 1| 1 | 1|       |     |
    +---+-------------+---+---+--+-----+---------+--------+--+---+--+-------+-----+
    |<---------------- stuffed: SOF .. last CRC bit ------>|

    extended (29-bit id), 67 + 8n bits before stuffing
    +---+----------+---+---+-----------+---+--+--+-----+--------+--------+-- ... --+
    |SOF| ID 28..18|SRR|IDE| ID 17..0  |RTR|r1|r0| DLC | data   | CRC 15 | as above|
    | 1 |    11    | 1 | 1 |    18     | 1 | 0| 0|  4  |  8n    |        |  13     |
    +---+----------+---+---+-----------+---+--+--+-----+--------+--------+---------+

CRC-15 (polynomial 0x4599, init 0) runs over the unstuffed bits SOF .. data; it is
computed for real because its 15 bits are stuffed too. A stuff bit due after the last
CRC bit is sent (can-utils counts it as well). Remote frames (RTR=1) carry a DLC but no
data field. n is at most 8; DLC 9-15 (``len8_dlc``) is kept in the DLC field.

CAN FD (ISO 11898-1:2015)::

    +---+--------+----+---+---+---+---+---+-----+------+----+-----+-----+---+--+-- .. --+
    |SOF|  ID    |RRS |IDE|FDF|res|BRS|ESI| DLC | data |FSB | SBC | CRC |FSB|CD|ACK AD   |
    | 1 |11 / 31*| 0  | x | 1 | 0 | b | 0 |  4  |  8n  | 1  | 3+1 |17/21| + | 1|EOF IFS  |
    +---+--------+----+---+---+---+---+---+-----+------+----+-----+-----+---+--+-- .. --+
    |<------ dynamic stuffing: SOF .. last data bit ------>|<- fixed stuffing ->|
    |<-- nominal rate: SOF .. BRS -->|<--- data rate when BRS=1: ESI .. CD --->|nominal|
    * extended: ID 28..18, SRR=1, IDE=1, ID 17..0 (11 + 2 + 18)

- Dynamic stuffing covers SOF .. data only. The CRC field (stuff count SBC = dynamic
  stuff bits mod 8, Gray coded, plus parity; then CRC-17 for n <= 16 or CRC-21) has
  *fixed* stuff bits: one before the SBC, then one after every 4th bit:
  1 + (4 + 17) // 4 = 6 or 1 + (4 + 21) // 4 = 7. If the data ends on a 5th equal bit,
  the fixed stuff bit replaces the dynamic one (the standard forbids two in a row).
- So the CRC *value* never changes an FD frame's length, and it is not computed here;
  the test suite's reference builds the real CRC-17/21 bitstream and agrees.
- Data phase: the bit rate switches at the sample point of BRS and back at the
  sample point of CD. Counting BRS at the nominal rate and CD at the data rate gives
  the exact total time when both phases use the same sample point (the part of BRS
  sent after the switch and the part of CD sent before switching back cancel out).
  A stuff bit sent after BRS is in the data phase.
- ESI is taken as 0 (error active); FD has no remote frames (a frame flagged both FD
  and remote is counted as a Classical remote frame); a length between FD sizes is
  padded (with 0x00) to the next size, as the controller would send it.

Error frames (``Frame.is_error``) count as (0, 0): a SocketCAN error frame is a report
the controller or driver makes (error counters, state changes, a bus error seen), not
a frame sent on the wire. One report can stand for zero bus events (a state change)
or for an error flag that cut a frame of unknown length short, so there is no honest
bit count to give.

Speed: frame_bits runs for every frame (up to 40,000 frames/s over all buses), and a
bit by bit loop costs 20-40 us per frame in Python. Here:

- the header (SOF .. DLC) is built and stuffed bit by bit once per (format, id, DLC)
  and memoised: FRC buses use a few hundred ids;
- the payload goes 16 bits per step through precomputed tables: the stuffing state
  machine (8 states x 65536 words, a 512 KiB bytes object) and CRC-15 (65536 words);
  the CRC's own 15 bits take one more lookup;
- a bounded two-generation memo keyed on (id, data, DLC, flags) answers the status
  frames that repeat a payload (FRC devices resend unchanged values for seconds).

Measured on the dev container (a Xeon where ``x + 1`` takes 22 ns, about 2.5x a
desktop, shared with other jobs): 0.2-0.4 us/frame for repeated payloads, 4-6 us for
random 8-byte Classical payloads, 8-13 us for random 64-byte FD ones (the tests'
bit-list reference: 160 us and 900 us). The tables build at import in ~30 ms.
"""

from __future__ import annotations

import math
import struct
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

from canwatch.frame import CAN_EFF_MASK, CAN_SFF_MASK, Frame

# ---------------------------------------------------------------- fixed field sizes
CRC15_POLY = 0x4599
# CRC delimiter + ACK slot + ACK delimiter + EOF 7 + intermission 3
_CLASSIC_TRAILER = 1 + 1 + 1 + 7 + 3
# after the FD CRC delimiter: ACK slot + ACK delimiter + EOF 7 + intermission 3
_FD_TAIL = 1 + 1 + 7 + 3
# stuff count (3-bit Gray + parity) + CRC + fixed stuff bits, for CRC-17 and CRC-21
_FD_CRC_FIELD_17 = 4 + 17 + (1 + (4 + 17) // 4)
_FD_CRC_FIELD_21 = 4 + 21 + (1 + (4 + 21) // 4)
# bits after BRS in the control field: ESI + DLC 4, sent in the data phase
_FD_AFTER_BRS = 1 + 4

# valid CAN FD payload lengths, and for any length 0..64 the padded length and its DLC
_FD_SIZES = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)
_FD_PAD = tuple(next(s for s in _FD_SIZES if s >= n) for n in range(65))
_FD_DLC = tuple(_FD_SIZES.index(p) for p in _FD_PAD)

MEMO_SIZE = 4096  # frames (and headers) memoised per generation, see frame_bits


# ---------------------------------------------------------------- stuffing machine
# State after some bits of a stuffed stream: (last bit value, run length 1..4),
# encoded as last << 2 | (run - 1). A run never persists at 5: the stuff bit (the
# complement) is inserted at once and becomes a run of 1 of the other value, so the
# stuff bit counts toward the next run ("stuffed bits count toward the run").
_START = 0b100  # "last bit 1, run 1": idle bus before SOF; SOF (0) starts a new run


def _stuff_bit(state: int, bit: int) -> tuple[int, int]:
    """One bit through the stuffer: (new state, stuff bits inserted after it: 0 or 1)."""
    last, run = state >> 2, (state & 3) + 1
    if bit != last:
        return bit << 2, 0
    if run == 4:  # this bit is the 5th equal one: insert the complement
        return (bit ^ 1) << 2, 1
    return state + 1, 0


def _stuff_table(width: int) -> bytes:
    """Index state << width | chunk (MSB first): new state | stuff bits << 3."""
    out = bytearray(8 << width)
    for state in range(8):
        for chunk in range(1 << width):
            s, n = state, 0
            for i in range(width - 1, -1, -1):
                s, k = _stuff_bit(s, chunk >> i & 1)
                n += k
            out[state << width | chunk] = s | n << 3
    return bytes(out)


def _widen(first: bytes, first_width: int, second: bytes, second_width: int) -> bytes:
    """Compose two stuff tables into one for first_width + second_width bits.

    Row (state, hi) of the result is the ``second`` row for the state ``hi`` leaves,
    with hi's stuff count added to every entry (bytes.translate does the adding in C,
    so the 512 KiB table builds in a few ms).
    """
    add = [bytes((x + (c << 3)) & 0xFF for x in range(256)) for c in range(8)]
    rows = []
    for state in range(8):
        for hi in range(1 << first_width):
            e = first[state << first_width | hi]
            row = (e & 7) << second_width
            rows.append(second[row : row + (1 << second_width)].translate(add[e >> 3]))
    return b"".join(rows)


# A 16-bit chunk can trigger at most 4 stuff bits (after bits 1, 5, 9, 13), so an
# entry fits in a byte: the tables are bytes objects, 8 states x 2**width entries.
_STUFF8 = _stuff_table(8)
_STUFF7 = _stuff_table(7)
_STUFF16 = _widen(_STUFF8, 8, _STUFF8, 8)  # payload, two bytes per step
_STUFF15 = _widen(_STUFF7, 7, _STUFF8, 8)  # the CRC-15 itself, in one step


def _crc15_bit(crc: int, bit: int) -> int:
    top = (crc >> 14 ^ bit) & 1
    crc = crc << 1 & 0x7FFF
    return crc ^ CRC15_POLY if top else crc


def _crc15_table() -> tuple[int, ...]:
    out = []
    for byte in range(256):
        crc = 0
        for i in range(7, -1, -1):
            crc = _crc15_bit(crc, byte >> i & 1)
        out.append(crc)
    return tuple(out)


_CRC15 = _crc15_table()  # register after one byte, from 0


def _crc15_word_table() -> tuple[int, ...]:
    """Register after 16 bits w from 0, i.e. (w * x^15) mod G.

    Feeding a 16-bit word w into register r gives table[r << 1 ^ w] (r has 15 bits,
    so r * x^16 + w * x^15 = (r << 1 ^ w) * x^15). CRC is linear, so the entry for
    hi << 8 | lo is the entry for hi << 8 xor the one for lo (= _CRC15[lo]).
    """
    out: list[int] = []
    for hi in range(256):
        c = _CRC15[hi]
        base = (_CRC15[c >> 7 & 0xFF] ^ c << 8) & 0x7FFF
        out.extend(base ^ lo for lo in _CRC15)
    return tuple(out)


_CRC15_WORD = _crc15_word_table()
# big-endian 16-bit words of a payload of n bytes (a trailing odd byte is left over)
_WORDS = tuple(struct.Struct(">" + "H" * (n // 2)) for n in range(65))


# ---------------------------------------------------------------- header (memoised)
class _Header(NamedTuple):
    state: int  # stuffing state after the last header bit
    stuff: int  # stuff bits inserted after header bits
    stuff_nominal: int  # of those, the ones sent before the FD bit-rate switch
    crc: int  # CRC-15 register after the header (Classical only)
    bits: int  # header bits, SOF .. DLC, unstuffed
    nominal_bits: int  # of those, SOF .. BRS for an FD frame with BRS; else all


_HeaderKey = tuple[bool, bool, bool, bool, int, int]
_headers: dict[_HeaderKey, _Header] = {}


def _bits_of(value: int, width: int) -> list[int]:
    return [value >> i & 1 for i in range(width - 1, -1, -1)]


def _header(extended: bool, remote: bool, fd: bool, brs: bool, arb_id: int, dlc: int) -> _Header:
    """SOF .. DLC, built and stuffed bit by bit once per (format, id, DLC), then memoised.

    Slow (~40 bits in a Python loop) but FRC buses use a few hundred ids at most.
    """
    key = (extended, remote, fd, brs, arb_id, dlc)
    known = _headers.get(key)
    if known is not None:
        return known
    if extended:
        arbitration = [*_bits_of(arb_id >> 18, 11), 1, 1, *_bits_of(arb_id & 0x3FFFF, 18)]
    else:
        arbitration = _bits_of(arb_id, 11)
    if fd:  # RRS=0, (IDE in arbitration when extended), FDF=1, res=0, BRS, ESI=0
        control = [0, 1, 0, int(brs), 0] if extended else [0, 0, 1, 0, int(brs), 0]
    else:  # RTR, then IDE=0 r0=0 (base) or r1=0 r0=0 (extended)
        control = [int(remote), 0, 0]
    bits = [0, *arbitration, *control, *_bits_of(dlc, 4)]
    brs_at = len(bits) - _FD_AFTER_BRS - 1 if fd and brs else len(bits) - 1
    state, stuff, stuff_nominal, crc = _START, 0, 0, 0
    for i, bit in enumerate(bits):
        state, k = _stuff_bit(state, bit)
        stuff += k
        if i < brs_at:  # a stuff bit after BRS itself is sent at the data rate
            stuff_nominal += k
        crc = _crc15_bit(crc, bit)
    if not (fd and brs):
        stuff_nominal = stuff
    header = _Header(state, stuff, stuff_nominal, crc, len(bits), brs_at + 1)
    if len(_headers) >= MEMO_SIZE:  # bounded; only a bus full of random ids gets here
        _headers.clear()
    _headers[key] = header
    return header


# ---------------------------------------------------------------- whole frames
def _classic(h: _Header, data: bytes) -> int:
    state, stuff, crc = h.state, h.stuff, h.crc
    stuff16, crc16 = _STUFF16, _CRC15_WORD
    n = len(data)
    for word in _WORDS[n].unpack_from(data):
        e = stuff16[state << 16 | word]
        state = e & 7
        stuff += e >> 3
        crc = crc16[crc << 1 ^ word]
    if n & 1:
        byte = data[-1]
        e = _STUFF8[state << 8 | byte]
        state = e & 7
        stuff += e >> 3
        crc = (_CRC15[(crc >> 7 ^ byte) & 0xFF] ^ crc << 8) & 0x7FFF
    # the CRC's own 15 bits are stuffed too, a stuff bit after the last one included
    stuff += _STUFF15[state << 15 | crc] >> 3
    return h.bits + 8 * n + 15 + stuff + _CLASSIC_TRAILER


def _fd(h: _Header, brs: bool, dlc: int, data: bytes) -> tuple[int, int]:
    state, stuff = h.state, h.stuff
    stuff16 = _STUFF16
    n = len(data)
    for word in _WORDS[n].unpack_from(data):
        e = stuff16[state << 16 | word]
        state = e & 7
        stuff += e >> 3
    if n & 1:
        e = _STUFF8[state << 8 | data[-1]]
        state = e & 7
        stuff += e >> 3
    # A stuff bit due after the last dynamic bit is replaced by the first fixed stuff
    # bit (never two in a row). It was just inserted iff the state's bit value is not
    # the value of that last bit (otherwise the state continues the last bit's run).
    last_bit = data[-1] & 1 if n else dlc & 1
    if state >> 2 != last_bit:
        stuff -= 1
    crc_field = _FD_CRC_FIELD_17 if n <= 16 else _FD_CRC_FIELD_21
    total = h.bits + 8 * n + stuff + crc_field + 1 + _FD_TAIL
    if not brs:
        return total, 0
    nominal = h.nominal_bits + h.stuff_nominal + _FD_TAIL
    return nominal, total - nominal


def _compute(
    arb_id: int, data: bytes, dlc: int, extended: bool, remote: bool, fd: bool, brs: bool
) -> tuple[int, int]:
    arb_id &= CAN_EFF_MASK if extended else CAN_SFF_MASK
    if remote:  # no data field; the DLC says what is asked for
        code = min(dlc, 15)
        return _classic(_header(extended, True, False, False, arb_id, code), b""), 0
    if fd:
        n = min(len(data), 64)
        payload = data[:n] + bytes(_FD_PAD[n] - n)
        code = _FD_DLC[n]
        brs = bool(brs)
        return _fd(_header(extended, False, True, brs, arb_id, code), brs, code, payload)
    payload = data[:8]
    # DLC 9..15 with 8 bytes (len8_dlc) is a legal Classical frame: keep the code
    code = dlc if len(payload) == 8 and 8 < dlc <= 15 else len(payload)
    return _classic(_header(extended, False, False, False, arb_id, code), payload), 0


# Memo of whole frames, two generations: hits come from `_recent`, or from `_older`
# and are moved back into `_recent`; when `_recent` holds MEMO_SIZE entries it becomes
# `_older` (the previous `_older` is dropped). That keeps what repeats (FRC status
# frames resend the same payload for seconds) at the cost of a dict, with at most
# 2 * MEMO_SIZE entries (~2 MB) whatever the traffic. A plain dict beats lru_cache
# here: its miss path alone cost more than the table walk of an 8-byte frame.
_MemoKey = tuple[int, bytes, int, bool, bool, bool, bool]
_recent: dict[_MemoKey, tuple[int, int]] = {}
_older: dict[_MemoKey, tuple[int, int]] = {}
_NO_BITS = (0, 0)


def frame_bits(frame: Frame) -> tuple[int, int]:
    """Bits ``frame`` takes on the wire: (bits at the nominal rate, bits at the data rate).

    The data-rate count is 0 except for CAN FD frames with BRS set. Stuff bits are
    counted exactly from the frame's bits; EOF and the 3-bit intermission are included.
    Error frames give (0, 0) (see the module docstring).
    """
    global _recent, _older
    if frame.is_error:
        return _NO_BITS
    data = frame.data
    if type(data) is not bytes:  # bytearray/memoryview: not hashable for the memo
        data = bytes(data)
    key = (
        frame.arbitration_id,
        data,
        frame.dlc,
        frame.is_extended,
        frame.is_remote,
        frame.is_fd,
        frame.bitrate_switch,
    )
    bits = _recent.get(key)
    if bits is not None:
        return bits
    bits = _older.get(key)
    if bits is None:
        bits = _compute(*key)
    if len(_recent) >= MEMO_SIZE:
        _older, _recent = _recent, {}
    _recent[key] = bits
    return bits


def clear_memo() -> None:
    """Forget memoised frames and headers (for tests and benchmarks)."""
    _recent.clear()
    _older.clear()
    _headers.clear()


# ---------------------------------------------------------------- load windows
@dataclass(frozen=True, slots=True)
class LoadWindow:
    """One closed 1 s window ``[start, start + 1)`` of log time on one bus.

    ``utilization`` is wire time / 1 s, clamped to 1.0: a bus cannot be busier than
    100 %. More than 100 % of counted wire time means the input is impossible (the
    configured bitrate is lower than the real one, or an adapter delivered a burst of
    frames with bunched timestamps); ``overloaded`` says so instead of a number over
    100 % that every gauge and alarm would have to special-case.
    """

    start: float
    utilization: float
    frames: int
    overloaded: bool = False


class BusLoadMeter:
    """Bus load of one bus over 1 s windows aligned on log time: window k is [k, k+1) s.

    Feed it frames in log order with :meth:`add`; call :meth:`advance` with the log
    time when no frame comes, so a silent bus still closes its windows (at 0 %). Both
    return the windows that just closed. Timestamps that go backwards (or are not
    finite) are counted into the current window: they cannot reopen a closed one.
    """

    __slots__ = (
        "_data_bits",
        "_data_rate",
        "_frames",
        "_history",
        "_last",
        "_nominal_bits",
        "_nominal_rate",
        "_window",
    )

    def __init__(
        self, nominal_bitrate: int = 1_000_000, data_bitrate: int | None = None, history: int = 600
    ) -> None:
        if nominal_bitrate <= 0:
            raise ValueError(f"nominal bitrate must be > 0, got {nominal_bitrate}")
        if data_bitrate is not None and data_bitrate <= 0:
            raise ValueError(f"data bitrate must be > 0, got {data_bitrate}")
        if history < 1:
            raise ValueError(f"history must hold at least 1 window, got {history}")
        self._nominal_rate = nominal_bitrate
        self._data_rate = data_bitrate or nominal_bitrate
        self._history: deque[LoadWindow] = deque(maxlen=history)
        self._last: LoadWindow | None = None
        self._window: int | None = None  # k of the open window; None before any time
        # integer bit sums, so N frames of b bits give exactly N*b/bitrate
        self._nominal_bits = 0
        self._data_bits = 0
        self._frames = 0

    @property
    def nominal_bitrate(self) -> int:
        return self._nominal_rate

    @property
    def data_bitrate(self) -> int:
        return self._data_rate

    def add(self, timestamp: float, nominal_bits: int, data_bits: int = 0) -> list[LoadWindow]:
        """Count one frame of the given bits at ``timestamp``; return windows just closed.

        A call with no bits at all (an error frame's (0, 0)) moves time on like a frame
        but is not counted as one: nothing was on the wire.
        """
        closed = self._roll(timestamp)
        if nominal_bits or data_bits:
            self._nominal_bits += nominal_bits
            self._data_bits += data_bits
            self._frames += 1
        return closed

    def add_frame(self, frame: Frame) -> list[LoadWindow]:
        """:meth:`add` with the frame's own timestamp and :func:`frame_bits`."""
        nominal, data = frame_bits(frame)
        return self.add(frame.timestamp, nominal, data)

    def advance(self, now: float) -> list[LoadWindow]:
        """Close the windows that ended at or before log time ``now``.

        Before any frame the meter starts its first window here, so a bus that stays
        silent reports 0 % windows rather than nothing.
        """
        return self._roll(now)

    def _roll(self, t: float) -> list[LoadWindow]:
        if not math.isfinite(t):
            return []
        k = math.floor(t)
        open_k = self._window
        if open_k is None:
            self._window = k
            return []
        if k <= open_k:  # same window, or time went backwards
            return []
        closed = [self._close(open_k)]
        # Empty windows in between are idle seconds (0 %). After a jump of hours only
        # the last `history` of them can still be in the history, so emit no more:
        # bounded work and memory whatever the jump.
        gap = min(k - open_k - 1, self._history.maxlen or 1)
        for j in range(k - gap, k):
            closed.append(self._close(j))
        self._window = k
        return closed

    def _close(self, k: int) -> LoadWindow:
        raw = self._nominal_bits / self._nominal_rate + self._data_bits / self._data_rate
        window = LoadWindow(float(k), min(raw, 1.0), self._frames, raw > 1.0)
        self._nominal_bits = self._data_bits = self._frames = 0
        self._history.append(window)
        self._last = window
        return window

    @property
    def utilization(self) -> float:
        """Utilization of the last closed window, 0..1 (0.0 before the first closes)."""
        return self._last.utilization if self._last else 0.0

    @property
    def frames_per_s(self) -> int:
        """Frames in the last closed window (a 1 s window: frames per second)."""
        return self._last.frames if self._last else 0

    @property
    def peak(self) -> float:
        """Highest utilization among the windows still in :attr:`history`."""
        return max((w.utilization for w in self._history), default=0.0)

    @property
    def history(self) -> deque[LoadWindow]:
        """Closed windows, oldest first, at most ``history`` of them (read only)."""
        return self._history

    @property
    def open_window(self) -> float | None:
        """Start of the window being filled, or None before any timestamp."""
        return None if self._window is None else float(self._window)
