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
  frames that repeat a payload (FRC devices resend unchanged values for seconds);
- the monitor's hot path skips frame_bits for *plain* frames (Classical data frames
  with DLC = length, see "plain frames, fast" below): each id keeps its last payload's
  count and a function of the payload with its header folded in (unrolled for 8
  bytes, ~1.5 us), and a never-seen id is stuffed from one integer, no bit loop;
- and the most common of those, 8 bytes under a 29-bit id, it counts a list at a
  time with numpy ("plain frames in bulk" below): ~0.25 us a frame instead of 3-5 us.

Measured on the dev container (a Xeon where ``x + 1`` takes 22 ns, about 2.5x a
desktop, shared with other jobs): 0.2-0.4 us/frame for repeated payloads, 4-6 us for
random 8-byte Classical payloads, 8-13 us for random 64-byte FD ones (the tests'
bit-list reference: 160 us and 900 us). The tables build at import in ~30 ms.

Why one long module: the exact bit count, its per-id compiled form and the bulk numpy
form must agree bit for bit; they share the stuffing and CRC tables, and the tests
hold all three against the bit-by-bit reference here.
"""

from __future__ import annotations

import math
import struct
from array import array
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any, NamedTuple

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


def _crc15_word_table() -> list[int]:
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
    return out


# 16-bit entries in 128 KiB (a tuple of ints is 2.5 MB in scattered objects: two cache
# misses a lookup on a core the robot program shares, where the per-frame count runs)
_CRC15_WORD = array("H", _crc15_word_table())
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
    if len(payload) == 8 and 8 < dlc <= 15:
        return _classic(_header(extended, False, False, False, arb_id, dlc), payload), 0
    return plain_bits(arb_id, extended, payload), 0  # the DLC field says len(payload)


# ---------------------------------------------------------------- plain frames, fast
# A *plain* frame is a Classical CAN data frame (not FD, not remote, not an error
# frame) whose DLC is its payload length, 0..8: every frame of an FRC robot but the
# rare odd one. The monitor's hot path counts those through the functions below
# instead of :func:`frame_bits` (which stays the exact reference for every frame):
#
# - the header is built as one integer and stuffed 16 bits per step like the payload
#   (no bit loop, no memo), so a frame of a never-seen id costs a few table lookups;
# - :func:`plain_bits_function` builds, once per (id, payload length), a function of
#   the payload alone with the header's stuffing state and CRC already folded in; for
#   8 bytes it is unrolled (four 16-bit steps) on a table whose entries are
#   pre-shifted (stuff count << 24 | state << 16), so each step is one lookup, one
#   mask and one add.
#
# CRC-15 starts from 0, so leading zero bits leave it at 0: a chunk narrower than 16
# bits goes through the 16-bit CRC table as is.

# stuff tables for the first chunk of a plain frame: its bit count mod 16 is 3 or 11
# (base id, 19 + 8n bits) or 7 or 15 (extended id, 39 + 8n bits)
_STUFF3 = _stuff_table(3)
_STUFF11 = _widen(_STUFF3, 3, _STUFF8, 8)
_FIRST_CHUNK = {3: _STUFF3, 7: _STUFF7, 11: _STUFF11, 15: _STUFF15}
_UNPACK_8 = struct.Struct(">HHHH").unpack
_EXTENDED_HEADER_BITS = 39  # SOF, id 11, SRR, IDE, id 18, RTR, r1, r0, DLC 4
_BASE_HEADER_BITS = 19  # SOF, id 11, RTR, IDE, r0, DLC 4


def _plain_header(arb_id: int, extended: bool, dlc: int) -> tuple[int, int]:
    """SOF .. DLC of a plain frame as (value, bit count); SOF (0) is the top bit."""
    if extended:
        value = (arb_id >> 18 & 0x7FF) << 27 | 0b11 << 25 | (arb_id & 0x3FFFF) << 7 | dlc
        return value, _EXTENDED_HEADER_BITS  # SRR=1 IDE=1, then RTR=0 r1=0 r0=0
    return (arb_id & CAN_SFF_MASK) << 7 | dlc, _BASE_HEADER_BITS  # RTR=0 IDE=0 r0=0


def _stuff_crc(value: int, width: int) -> tuple[int, int, int]:
    """Stuff and CRC ``width`` bits (MSB first, width % 16 in 3/7/11/15) from SOF.

    Returns (stuffing state, stuff bits, CRC-15 register) after the last bit.
    """
    first = width & 15
    shift = width - first
    chunk = value >> shift
    e = _FIRST_CHUNK[first][_START << first | chunk]
    state, stuff, crc = e & 7, e >> 3, _CRC15_WORD[chunk]
    stuff16, crc16 = _STUFF16, _CRC15_WORD
    while shift:
        shift -= 16
        word = value >> shift & 0xFFFF
        e = stuff16[state << 16 | word]
        state = e & 7
        stuff += e >> 3
        crc = crc16[crc << 1 ^ word]
    return state, stuff, crc


def plain_bits(arb_id: int, extended: bool, data: bytes) -> int:
    """Bits on the wire of a plain frame (see above); no memo, for ids seen once."""
    n = len(data)
    if n == 8 and extended:
        return _plain_extended8(arb_id, data)
    value, width = _plain_header(arb_id, extended, n)
    state, stuff, crc = _stuff_crc(value << 8 * n | int.from_bytes(data), width + 8 * n)
    # the CRC's own 15 bits are stuffed too, a stuff bit after the last one included
    stuff += _STUFF15[state << 15 | crc] >> 3
    return width + 8 * n + 15 + stuff + _CLASSIC_TRAILER


#: Where an 8-byte payload's count starts from after its id's header: the stuffing
#: state, the CRC register, and every bit but the payload's and the CRC's stuff bits.
Header8 = tuple[int, int, int]


def payload8_bits(heads: Sequence[Header8], payloads: Sequence[bytes]) -> list[int]:
    """Bits on the wire of each 8-byte payload after its header (``heads[i]``).

    Four unrolled 16-bit steps a payload on the compact tables (bytes and a 16-bit
    array, 640 KiB together): on a cold core, as beside a robot program, a table of
    Python objects costs more in cache misses than its lookups save (BENCHMARKS.md,
    footprint). The loop is here, not a call a payload: the call cost a third of the
    count (1.43 against 0.92 us a frame, warm).
    """
    out: list[int] = []
    append = out.append
    table, c, stuff15, unpack = _STUFF16, _CRC15_WORD, _STUFF15, _UNPACK_8
    w0: int
    w1: int
    w2: int
    w3: int
    for (state, crc, fixed), data in zip(heads, payloads, strict=True):
        w0, w1, w2, w3 = unpack(data)
        e = table[state << 16 | w0]
        stuff = e >> 3
        e = table[(e & 7) << 16 | w1]
        stuff += e >> 3
        e = table[(e & 7) << 16 | w2]
        stuff += e >> 3
        e = table[(e & 7) << 16 | w3]
        stuff += e >> 3
        crc = c[c[c[c[crc << 1 ^ w0] << 1 ^ w1] << 1 ^ w2] << 1 ^ w3]
        append(fixed + stuff + (stuff15[(e & 7) << 15 | crc] >> 3))
    return out


def _plain8(state: int, crc: int, fixed: int, data: bytes) -> int:
    """One 8-byte payload after a header that left stuffing ``state`` and CRC ``crc``
    (``fixed`` as in :data:`Header8`)."""
    return payload8_bits(((state, crc, fixed),), (data,))[0]


# every bit of an extended 8-byte frame but the stuff bits: header, data, CRC, trailer
_EXTENDED8_FIXED = _EXTENDED_HEADER_BITS + 64 + 15 + _CLASSIC_TRAILER


def extended8_header(arb_id: int) -> Header8:
    """Where an 8-byte payload of the 29-bit id ``arb_id`` starts from, unrolled.

    The 103 bits SOF .. data are 7 + 6 x 16: the header's top 7 bits, two header
    words (see _plain_header), then the four payload words of payload8_bits.
    """
    header = (arb_id >> 18 & 0x7FF) << 27 | 0b11 << 25 | (arb_id & 0x3FFFF) << 7 | 8
    h0 = header >> 32
    h1 = header >> 16 & 0xFFFF
    h2 = header & 0xFFFF
    table = _STUFF16
    e = _STUFF7[_START << 7 | h0]
    stuff = e >> 3
    e = table[(e & 7) << 16 | h1]
    stuff += e >> 3
    e = table[(e & 7) << 16 | h2]
    stuff += e >> 3
    c = _CRC15_WORD
    return e & 7, c[c[c[h0] << 1 ^ h1] << 1 ^ h2], _EXTENDED8_FIXED + stuff


def _plain_extended8(arb_id: int, data: bytes) -> int:
    """:func:`plain_bits` of an extended id with 8 bytes."""
    return payload8_bits((extended8_header(arb_id),), (data,))[0]


def _plain_short(state: int, crc: int, fixed: int, data: bytes) -> int:
    """A payload of 0..7 bytes after the header (``fixed`` as in :data:`Header8`)."""
    stuff = 0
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
    return fixed + stuff + (_STUFF15[state << 15 | crc] >> 3)


def plain_bits_function(arb_id: int, extended: bool, length: int) -> Callable[[bytes], int]:
    """``f(data)`` = bits on the wire of the plain frame (arb_id, data), len(data) == length.

    Built once per id and payload length (the monitor keeps it in the id's IdStats);
    the call does only the payload's work. ``length`` must be 0..8.
    """
    value, width = _plain_header(arb_id, extended, length)
    state, stuff, crc = _stuff_crc(value, width)
    fixed = width + 8 * length + 15 + stuff + _CLASSIC_TRAILER
    if length == 8:
        return partial(_plain8, state, crc, fixed)
    return partial(_plain_short, state, crc, fixed)


# ---------------------------------------------------------------- plain frames in bulk
# The monitor's hot path hands every plain frame with a 29-bit id and 8 data bytes
# that its per-id cache does not answer (97 % of a robot's frames, and every frame of a
# bus of random ids) to these functions a list at a time (see Monitor.process). Over
# BULK_MIN frames they count the list with numpy, ~0.25 us a frame instead of 3-5 us;
# below it they count in one payload8_bits loop (numpy's fixed cost, ~70 us a call,
# would dominate). Both give the exact plain_bits() (the tests check them against the
# bit-list reference).
#
# The 103 unstuffed bits SOF .. data, MSB first, as 7 chunks (row k of a 7 x n array):
#
#     row 0  (7 bits)  SOF=0 | ID 28..23
#     row 1 (16 bits)  ID 22..18 | SRR=1 IDE=1 | ID 17..9
#     row 2 (16 bits)  ID 8..0 | RTR=0 r1=0 r0=0 | DLC=8 (1000)
#     rows 3-6         data bytes 0-1, 2-3, 4-5, 6-7
#
# - Stuffing is sequential: rows 1-6 go through a 16-bit step table one after another
#   (``_next16``: the next state, pre-shifted << 16 so ``state | chunk`` is the next
#   index; ``_count16``: the stuff bits of the step), row 0 through the 7-bit table from
#   the idle state; the indices are kept and their counts gathered in one go.
# - CRC-15 is linear and starts from 0, so it needs no chain: the register after all
#   103 bits is the xor over the rows of (chunk followed by 16 x (6 - k) zero bits),
#   one lookup per row in a 7 x 65536 position table (``_crc_at``).
# - Then the CRC's own 15 bits are stuffed from the last state, as in plain_bits.

BULK_MIN = 48  # frames; below this the per-frame Python path is faster
#: whether large batches may use numpy at all (`canwatch serve --lean` turns it off: the
#: same exact counts frame by frame, without numpy's ~15 MB in the server process)
_bulk_allowed = True


def allow_bulk_counting(allowed: bool) -> None:
    """Process-wide: may extended8_bits / extended8_total use numpy for large batches?"""
    global _bulk_allowed
    _bulk_allowed = allowed


class _BulkTables:
    """numpy views of the tables above, built on first use (numpy loads in ~0.2 s)."""

    def __init__(self) -> None:
        import numpy as np

        stuff16 = np.frombuffer(_STUFF16, np.uint8)
        self.next16 = (stuff16 & 7).astype(np.int32) << 16
        self.count16 = stuff16 >> 3
        start = np.frombuffer(_STUFF7, np.uint8)[_START << 7 : (_START + 1) << 7]
        self.next7 = (start & 7).astype(np.int32) << 16
        self.count7 = (start >> 3).astype(np.int32)
        self.count15 = np.frombuffer(_STUFF15, np.uint8) >> 3
        # row k: CRC of a 16-bit chunk followed by 16 x (6 - k) zero bits (row 6 is
        # _CRC15_WORD itself; each row before it feeds one more zero word)
        word = np.array(_CRC15_WORD, np.int32)
        rows = [word]
        for _ in range(6):
            rows.append(word[rows[-1] << 1])
        self.crc_at = np.concatenate(rows[::-1])
        self.row_offset = (np.arange(7, dtype=np.int32) << 16)[:, None]
        self.np = np


_bulk_tables: _BulkTables | None = None


def _bulk_extended8(ids: Sequence[int], payloads: Sequence[bytes]) -> Any:
    """numpy array of plain_bits(i, True, d) (see above); every payload is 8 bytes."""
    global _bulk_tables
    tb = _bulk_tables
    if tb is None:
        tb = _bulk_tables = _BulkTables()
    np = tb.np
    take = np.take
    n = len(ids)
    arb = np.array(ids, np.int32)
    rows = np.empty((7, n), np.int32)
    rows[0] = arb >> 23
    rows[1] = (arb >> 7 & 0xF800) | 0b11 << 9 | (arb >> 9 & 0x1FF)
    rows[2] = (arb & 0x1FF) << 7 | 8
    rows[3:] = np.frombuffer(b"".join(payloads), ">u2").reshape(n, 4).T
    crc = np.bitwise_xor.reduce(take(tb.crc_at, rows + tb.row_offset), axis=0)
    state = take(tb.next7, rows[0])
    stuff = take(tb.count7, rows[0])
    steps = rows[1:]  # becomes the 16-bit step indices, state | chunk, in place
    for k in range(6):
        index = steps[k]
        np.bitwise_or(index, state, out=index)
        state = take(tb.next16, index)
    stuff += take(tb.count16, steps).sum(axis=0, dtype=np.int32)
    stuff += take(tb.count15, state >> 1 | crc)
    return stuff + _EXTENDED8_FIXED


def uses_bulk(frames: int) -> bool:
    """Would :func:`extended8_bits` count this many frames with numpy?"""
    return _bulk_allowed and frames >= BULK_MIN


def extended8_bits(ids: Sequence[int], payloads: Sequence[bytes]) -> list[int]:
    """``[plain_bits(i, True, d) for i, d in zip(ids, payloads)]``, all d 8 bytes long."""
    if not uses_bulk(len(ids)):
        return payload8_bits(list(map(extended8_header, ids)), payloads)
    bits: list[int] = _bulk_extended8(ids, payloads).tolist()
    return bits


def extended8_total(ids: Sequence[int], payloads: Sequence[bytes]) -> int:
    """``sum(extended8_bits(ids, payloads))``."""
    if not uses_bulk(len(ids)):
        return sum(payload8_bits(list(map(extended8_header, ids)), payloads))
    return int(_bulk_extended8(ids, payloads).sum())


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


_ERR_BUSOFF = 0x040  # the bus-off class bit of a SocketCAN error frame (decode/errors.py)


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
    error_frames: int = 0  # error frames reported in the window (no bits on the wire)
    bus_off: bool = False  # one of them said bus-off


class BusLoadMeter:
    """Bus load of one bus over 1 s windows aligned on log time: window k is [k, k+1) s.

    Feed it frames in log order with :meth:`add`; call :meth:`advance` with the log
    time when no frame comes, so a silent bus still closes its windows (at 0 %). Both
    return the windows that just closed. Timestamps that go backwards (or are not
    finite) are counted into the current window: they cannot reopen a closed one.

    Fast path for callers that count many frames (the monitor): ``add(t, n, d)`` is
    exactly ``if not t < meter.window_end: meter.advance(t)`` followed by adding ``n``
    and ``d`` to the public sums ``nominal_bits`` / ``data_bits`` of the open window
    and 1 to ``frames`` (when n or d is not 0). ``window_end`` is the end of the open
    window (-inf before any time), so a frame inside it needs no call at all.
    """

    __slots__ = (
        "_data_rate",
        "_history",
        "_last",
        "_nominal_rate",
        "_window",
        "bus_off",
        "closed",
        "data_bits",
        "error_frames",
        "frames",
        "nominal_bits",
        "window_end",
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
        self.window_end = -math.inf  # k + 1 as a float: t < window_end is in the window
        # the open window's integer bit sums, so N frames of b bits give exactly N*b/bitrate
        self.nominal_bits = 0
        self.data_bits = 0
        self.frames = 0
        # the open window's error frames and whether one said bus-off (the monitor
        # counts them: error frames have no bits on the wire), for the load chart
        self.error_frames = 0
        self.bus_off = False
        self.closed = 0  # windows closed so far: those not in history were dropped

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
            self.nominal_bits += nominal_bits
            self.data_bits += data_bits
            self.frames += 1
        return closed

    def add_frame(self, frame: Frame) -> list[LoadWindow]:
        """:meth:`add` with the frame's own timestamp and :func:`frame_bits`; an error
        frame is marked in its window (the monitor does the same in its hot path)."""
        nominal, data = frame_bits(frame)
        closed = self.add(frame.timestamp, nominal, data)
        if frame.is_error:
            self.error_frames += 1
            if frame.arbitration_id & _ERR_BUSOFF:
                self.bus_off = True
        return closed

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
            self.window_end = float(k + 1)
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
        # float(k + 1) may round for |k| >= 2**53; either way no float t is misjudged
        # (rounded down: such t take the slow path, whose answer is always right)
        self.window_end = float(k + 1)
        return closed

    def _close(self, k: int) -> LoadWindow:
        raw = self.nominal_bits / self._nominal_rate + self.data_bits / self._data_rate
        window = LoadWindow(
            float(k), min(raw, 1.0), self.frames, raw > 1.0, self.error_frames, self.bus_off
        )
        self.nominal_bits = self.data_bits = self.frames = self.error_frames = 0
        self.bus_off = False
        self.closed += 1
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
    def last_window(self) -> LoadWindow | None:
        """The window closed last (None before the first closes)."""
        return self._last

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
