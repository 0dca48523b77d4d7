"""Bus load: exact frame bit counts (by hand and against a slow reference) and 1 s windows."""

from __future__ import annotations

import math
import os
import random
from dataclasses import dataclass

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from canwatch.frame import Frame
from canwatch.monitor import busload
from canwatch.monitor.busload import BusLoadMeter, LoadWindow, frame_bits

# ============================================================================
# Reference: the frame written out bit by bit, the slow obvious way.
# Independent of busload.py: its own field layout, bitwise CRC loops, a stuffing
# loop over a list. ISO 11898-1:2015; Classical CAN as can-utils canframelen.c -e.
# ============================================================================


@dataclass
class WireBit:
    value: int
    field: str
    stuff: bool = False  # a stuff bit (dynamic or fixed), not a frame bit
    fast: bool = False  # sent at the data rate (CAN FD with BRS)


def bits_of(value: int, width: int) -> list[int]:
    return [(value >> i) & 1 for i in reversed(range(width))]


def crc(bits: list[int], poly: int, width: int, init: int = 0) -> int:
    """Shift-register CRC: poly without its x^width term."""
    reg = init
    for b in bits:
        top = ((reg >> (width - 1)) ^ b) & 1
        reg = (reg << 1) & ((1 << width) - 1)
        if top:
            reg ^= poly
    return reg


def crc15(bits: list[int]) -> int:
    return crc(bits, 0x4599, 15)  # x^15+x^14+x^10+x^8+x^7+x^4+x^3+1


FD_SIZES = [0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64]


def reference_wire(frame: Frame) -> list[WireBit]:
    """Every bit of the frame as sent, stuff bits included, SOF to the end of IFS."""
    fd = frame.is_fd and not frame.is_remote  # CAN FD has no remote frames
    brs = fd and frame.bitrate_switch
    ext = frame.is_extended
    arb = frame.arbitration_id & (0x1FFFFFFF if ext else 0x7FF)

    if frame.is_remote:
        payload, dlc = b"", min(frame.dlc, 15)
    elif fd:
        n = min(len(frame.data), 64)
        size = min(s for s in FD_SIZES if s >= n)
        payload, dlc = frame.data[:n] + bytes(size - n), FD_SIZES.index(size)
    else:
        payload = frame.data[:8]
        dlc = frame.dlc if len(payload) == 8 and 9 <= frame.dlc <= 15 else len(payload)

    # (field, bits) from SOF to the end of the data field
    fields: list[tuple[str, list[int]]] = [("SOF", [0])]
    if ext:
        fields += [("ID28-18", bits_of(arb >> 18, 11)), ("SRR", [1]), ("IDE", [1])]
        fields += [("ID17-0", bits_of(arb & 0x3FFFF, 18))]
    else:
        fields += [("ID10-0", bits_of(arb, 11))]
    if fd:
        fields += [("RRS", [0])]
        if not ext:
            fields += [("IDE", [0])]
        fields += [("FDF", [1]), ("res", [0]), ("BRS", [int(brs)]), ("ESI", [0])]
    elif ext:
        fields += [("RTR", [int(frame.is_remote)]), ("r1", [0]), ("r0", [0])]
    else:
        fields += [("RTR", [int(frame.is_remote)]), ("IDE", [0]), ("r0", [0])]
    fields += [("DLC", bits_of(dlc, 4))]
    fields += [("data", [b for byte in payload for b in bits_of(byte, 8)])]

    if not fd:
        plain = [b for _, bits in fields for b in bits]
        fields += [("CRC", bits_of(crc15(plain), 15))]

    # dynamic stuffing over SOF .. CRC (Classical) or SOF .. data (FD)
    seq = [(b, name) for name, bits in fields for b in bits]
    wire: list[WireBit] = []
    fast = False  # the rate switches after BRS
    last, run = -1, 0
    for i, (b, name) in enumerate(seq):
        wire.append(WireBit(b, name, fast=fast and name != "BRS"))
        if name == "BRS" and brs:
            fast = True
        run = run + 1 if b == last else 1
        last = b
        if run == 5:
            if fd and i == len(seq) - 1:
                break  # FD: the fixed stuff bit takes the place of this one
            wire.append(WireBit(1 - b, name, stuff=True, fast=fast))
            last, run = 1 - b, 1

    if fd:
        # stuff count: dynamic stuff bits mod 8, 3-bit Gray code, even parity bit
        count = sum(w.stuff for w in wire) % 8
        gray = count ^ (count >> 1)
        sbc = [*bits_of(gray, 3), bin(gray).count("1") & 1]
        # CRC-17 (up to 16 bytes) / CRC-21, register starting at 1 << (width - 1), over
        # the stuffed bits SOF .. data (dynamic stuff bits included) and the stuff count
        crc_in = [w.value for w in wire] + sbc
        if len(payload) <= 16:
            crc_seq = bits_of(crc(crc_in, 0x1685B, 17, 1 << 16), 17)
        else:
            crc_seq = bits_of(crc(crc_in, 0x102899, 21, 1 << 20), 21)
        field = [("SBC", b) for b in sbc] + [("CRC", b) for b in crc_seq]
        assert len(field) % 4 != 0  # no fixed stuff bit would fall on CD
        # fixed stuff bits: one before the stuff count, then one after every 4th bit
        wire.append(WireBit(1 - wire[-1].value, "SBC", stuff=True, fast=brs))
        for k, (name, b) in enumerate(field, start=1):
            wire.append(WireBit(b, name, fast=brs))
            if k % 4 == 0:
                wire.append(WireBit(1 - b, name, stuff=True, fast=brs))

    # CRC delimiter: the rate switches back at its sample point, so it is counted
    # in the data phase (BRS, switched at its sample point, is in the nominal one)
    wire.append(WireBit(1, "CD", fast=brs))
    wire += [WireBit(0, "ACK"), WireBit(1, "AD")]
    wire += [WireBit(1, "EOF") for _ in range(7)] + [WireBit(1, "IFS") for _ in range(3)]
    return wire


def reference_bits(frame: Frame) -> tuple[int, int]:
    if frame.is_error:
        return (0, 0)
    wire = reference_wire(frame)
    fast = sum(w.fast for w in wire)
    return len(wire) - fast, fast


def frame(arb: int, data: bytes = b"", **kw: object) -> Frame:
    return Frame(timestamp=0.0, bus="can0", arbitration_id=arb, data=data, **kw)  # type: ignore[arg-type]


def render(wire: list[WireBit]) -> str:
    """SOF .. last CRC bit as a string, stuff bits in brackets, fields split by spaces."""
    out, prev = [], None
    for w in wire:
        if w.field in ("CD", "ACK", "AD", "EOF", "IFS"):
            break
        if prev is not None and w.field != prev and not w.stuff:
            out.append(" ")
        out.append(f"[{w.value}]" if w.stuff else str(w.value))
        prev = w.field
    return "".join(out)


def count(stream: str) -> int:
    """Bits in a hand-written stream: digits, a bracketed stuff bit counts once."""
    return sum(c in "01" for c in stream)


# ============================================================================
# Known frames, worked out by hand. Streams run SOF .. last CRC bit, one group
# per field, stuff bits in [brackets]; the trailer CD+ACK+AD+EOF(7)+IFS(3) = 13
# bits is added after. The reference must render exactly the hand-written stream,
# and frame_bits must give the hand count.
# ============================================================================

TRAILER = 1 + 1 + 1 + 7 + 3


def test_standard_id_0_dlc_0() -> None:
    # SOF 0, id 0x000 = 11 zeros, RTR 0, IDE 0, r0 0, DLC 0000: 19 zeros.
    # CRC-15 of an all-zero message from register 0 is 0: 15 more zeros.
    # 34 zeros in a row: a stuff 1 after every 5th zero; after a stuff bit the
    # zeros start a new run, so stuff bits after zeros 5, 10, ..., 30: 6 of them.
    # 34 + 6 + 13 = 53.
    hand = "0 0000[1]00000[1]00 0 0 0[1] 0000 0[1]00000[1]00000[1]0000"
    f = frame(0x000, b"", is_extended=False)
    assert render(reference_wire(f)) == hand
    assert count(hand) == 34 + 6
    assert frame_bits(f) == (53, 0) == (count(hand) + TRAILER, 0)


def test_frc_heartbeat() -> None:
    # id 0x01011840: ID28-18 = 0x01011840 >> 18 = 0x040 = 00001000000,
    #                ID17-0 = 0x01011840 & 0x3FFFF = 0x11840 = 010001100001000000
    # SOF+ID28-18 = 0 0000 1 000000: 5 zeros -> [1]; the stuff 1 and the id's 1 make
    #   a run of 2; then 6 zeros -> [1] after the 5th; 2 stuff bits.
    # SRR 1, IDE 1, ID17-0: runs 0,1,000,11,0000,1,00000 -> [1] after the last 5; 1 bit.
    # RTR 0 r1 0 r0 0 DLC 1000: 1 zero (after the stuff) + 3 = 4, then 1, 000: none.
    # data b8 4e 0e bc 00 00 00 ff = 10111000 01001110 00001110 10111100 0*24 11111111
    #   DLC's 000 then 1 0 111 000|0 1 00 111 0|0000 -> 5 zeros, [1]; stuff 1 + 111 = 4,
    #   0, then bc 1 0 1111 00, then 24 zeros: 2 + 24 = 26 zeros -> [1] after zeros
    #   5, 10, 15, 20, 25 (5 bits), 1 zero left; ff: 5 ones -> [0], 3 ones: 7 bits.
    # CRC-15 over SOF .. data = 0x30BB = 011000010111011 (the bitwise loop below;
    #   busload's table version is checked against it). After the 3 ones of ff:
    #   0 11 0000 1 0 111 0 11: no run of 5.
    # Stuff: 2 + 1 + 7 = 10; unstuffed 67 + 64 = 131 bits; 131 + 10 = 141.
    data = bytes.fromhex("b84e0ebc000000ff")
    hand = (
        "0 0000[1]100000[1]0 1 1 01000110000100000[1]0 0 0 0 1000 "
        "10111000010011100000[1]111010111100000[1]00000[1]00000[1]00000[1]00000[1]"
        "011111[0]111 011000010111011"
    )
    f = frame(0x01011840, data)
    assert render(reference_wire(f)) == hand
    plain = [0, *bits_of(0x040, 11), 1, 1, *bits_of(0x11840, 18), 0, 0, 0, *bits_of(8, 4)]
    plain += [b for byte in data for b in bits_of(byte, 8)]
    assert crc15(plain) == 0x30BB
    assert count(hand) == 118 + 10  # SOF .. CRC; + 13 trailer bits = 141
    assert frame_bits(f) == (141, 0)


def test_extended_all_zeros() -> None:
    # id 0, 8 bytes of 0x00: the most zeros a Classical frame can have.
    # SOF + ID28-18 = 12 zeros -> [1] after 5 and 10, 2 zeros left; SRR 1, IDE 1.
    # ID17-0 (18 zeros) RTR r1 r0 (3 zeros) = 21 zeros -> 4 stuff bits, 1 left.
    # DLC 1000: 1, then 000 + 64 data zeros = 67 zeros -> 13 stuff bits, 2 left.
    # CRC-15 = 0x3DAF = 011110110101111: 2 + 1 zeros, 1111, ...: no run of 5.
    # Stuff 2 + 4 + 13 = 19; 118 + 19 + 13 = 150 bits. (Not the worst case a frame
    # can reach: 5-then-4 alternating runs give 29 stuff bits, 160 in all.)
    hand = (
        "0 0000[1]00000[1]00 1 1 00000[1]00000[1]00000[1]000 0 0[1] 0 1000 "
        "00[1]" + "00000[1]" * 12 + "00 011110110101111"
    )
    f = frame(0x00000000, bytes(8))
    assert render(reference_wire(f)) == hand
    assert count(hand) == 118 + 19
    assert frame_bits(f) == (150, 0)


def test_all_0x55_has_no_data_stuffing() -> None:
    # Same id as the heartbeat: its 3 header stuff bits. 0x55 = 01010101: the data
    # never repeats a bit. The data ends in 1 and CRC-15 = 0x00CF = 000000011001111
    # starts with 5 zeros -> [1], then the run is over: 1 more. 131 + 4 = 135.
    hand = (
        "0 0000[1]100000[1]0 1 1 01000110000100000[1]0 0 0 0 1000 "
        + "01010101" * 8
        + " 00000[1]0011001111"
    )
    f = frame(0x01011840, b"\x55" * 8)
    assert render(reference_wire(f)) == hand
    assert count(hand) == 118 + 4
    assert frame_bits(f) == (135, 0)


def test_remote_frame_has_no_data() -> None:
    # Standard id 0x123 = 00100100011, RTR 1, IDE 0, r0 0, DLC 1000 (asks for 8
    # bytes) but no data field. Header runs 000 1 00 1 000 111 00 1 000: no stuff.
    # CRC-15 = 0x6F9A = 110111110011010: 11 0 11111 -> [0], then 00 ...: 1 bit.
    # 34 + 1 + 13 = 48. (can-utils' cfl_exact would add 64 data bits here: it
    # copies can_dlc bytes for remote frames too; a remote frame has no data field.)
    hand = "0 00100100011 1 0 0 1000 11011111[0]0011010"
    f = frame(0x123, b"", is_extended=False, is_remote=True, dlc=8)
    assert render(reference_wire(f)) == hand
    assert frame_bits(f) == (48, 0) == (count(hand) + TRAILER, 0)


def test_fd_64_bytes_with_and_without_brs() -> None:
    # Standard id 0x123, 64 bytes of 0x00, CAN FD (DLC 15 = 64 bytes).
    # Header SOF 0, id 00100100011, RRS 0, IDE 0, FDF 1, res 0, BRS b, ESI 0, DLC 1111
    #   = 22 bits, runs 000 1 00 1 000 11 00 1 0 b 0 1111 (b = 0 or 1): no stuff.
    # Data 512 zeros after 1111: [1] after every 5th, 512 = 5 * 102 + 2: 102 bits,
    #   and the data does not end on a 5th equal bit (no stuff bit is replaced).
    # CRC field (64 > 16 bytes: CRC-21): stuff count 4 + CRC 21 + fixed stuff bits
    #   1 + 25 // 4 = 7 -> 32 bits; then CD 1, ACK 1, AD 1, EOF 7, IFS 3.
    # Total 22 + 512 + 102 + 32 + 1 + 12 = 681, whatever the CRC value.
    # With BRS: nominal = SOF .. BRS (1 + 11 + 5 = 17) + ACK AD EOF IFS (12) = 29;
    #   data rate = ESI + DLC (5) + 512 + 102 + 32 + CD (1) = 652.
    no_brs = frame(0x123, bytes(64), is_extended=False, is_fd=True)
    brs = frame(0x123, bytes(64), is_extended=False, is_fd=True, bitrate_switch=True)
    assert frame_bits(no_brs) == (681, 0) == reference_bits(no_brs)
    assert frame_bits(brs) == (29, 652) == reference_bits(brs)
    assert sum(frame_bits(brs)) == 681


def test_fd_fixed_stuff_bit_replaces_a_dynamic_one() -> None:
    # Standard id 0x123, 1 byte 0xE0, BRS: 0 00100100011 0 0 1 0 1 0 0001 11100000.
    # DLC's last 1 + 111 = 4 ones, then 00000 ends on the last data bit: a dynamic
    # stuff bit is due there, but the fixed stuff bit before the stuff count takes
    # its place (ISO 11898-1:2015 10.5: never two stuff bits in a row). So 0 dynamic
    # stuff bits; CRC-17 field 4 + 17 + 6 fixed = 27; 30 + 27 + 1 + 12 = 70 bits.
    # Nominal SOF .. BRS 17 + 12 = 29; data rate ESI + DLC 5 + 8 + 27 + CD 1 = 41.
    f = frame(0x123, b"\xe0", is_extended=False, is_fd=True, bitrate_switch=True)
    wire = reference_wire(f)
    assert not [w for w in wire if w.stuff and w.field == "data"]
    assert frame_bits(f) == (29, 41) == reference_bits(f)


def test_fd_brs_splits_stuff_bits_by_phase() -> None:
    # Extended id 0, 8 bytes of 0x00, CAN FD with BRS (DLC 8).
    # Nominal phase, SOF .. BRS (1 + 11 + 1 + 1 + 18 + 1 + 1 + 1 + 1 = 36 bits):
    #   SOF + ID28-18 = 12 zeros -> [1] after 5 and 10, 2 left; SRR 1, IDE 1;
    #   ID17-0 + RRS = 19 zeros -> [1] after 5, 10, 15, 4 left; FDF 1, res 0, BRS 1.
    #   5 stuff bits at the nominal rate. (BRS itself can never be a 5th equal bit:
    #   res = 0 comes just before BRS = 1.)
    # Data phase: ESI 0, DLC 1000, then 000 + 64 data zeros = 67 zeros -> 13 stuff
    #   bits, 2 left (no stuff bit due after the last one); CRC-17 field
    #   4 + 17 + 6 fixed = 27; CD 1.  5 + 64 + 13 + 27 + 1 = 110.
    # Nominal: 36 + 5 + ACK AD EOF IFS 12 = 53.
    f = frame(0x00000000, bytes(8), is_fd=True, bitrate_switch=True)
    wire = reference_wire(f)
    assert [w.field for w in wire if w.stuff and not w.fast] == ["ID28-18"] * 2 + ["ID17-0"] * 3
    assert frame_bits(f) == (53, 110) == reference_bits(f)
    # without BRS the same 163 bits are all at the nominal rate
    f = frame(0x00000000, bytes(8), is_fd=True)
    assert frame_bits(f) == (163, 0) == reference_bits(f)


def test_error_frames_take_no_wire_bits() -> None:
    err = Frame(0.0, "can0", 0x04, bytes(8), is_error=True)
    assert frame_bits(err) == (0, 0)


def test_len8_dlc_and_fd_padding() -> None:
    # DLC 15 on a Classical 8-byte frame (len8_dlc) is sent as 1111, not 1000.
    # Extended id 0, 8 zero bytes as in test_extended_all_zeros up to r0, then
    # DLC 1111 and 64 zeros: [1] after every 5th, 12 bits, 4 zeros left; the
    # CRC-15 (now 0x28AC = 010100010101100) starts with 0: a 5th zero -> [1].
    # Stuff 2 + 4 + 12 + 1 = 19 again: 150 bits, a different stream.
    hand = (
        "0 0000[1]00000[1]00 1 1 00000[1]00000[1]00000[1]000 0 0[1] 0 1111 "
        + "00000[1]" * 12
        + "0000 0[1]10100010101100"
    )
    dlc15 = frame(0x00000000, bytes(8), dlc=15)
    assert render(reference_wire(dlc15)) == hand
    assert count(hand) == 118 + 19
    assert frame_bits(dlc15) == (150, 0)
    # 10 bytes on FD are sent as 12 (padding 0x00), DLC 9
    ten = frame(0x123, b"\x55" * 10, is_extended=False, is_fd=True)
    twelve = frame(0x123, b"\x55" * 10 + bytes(2), is_extended=False, is_fd=True)
    assert frame_bits(ten) == frame_bits(twelve) == reference_bits(twelve)


def test_memo_gives_the_same_answer_and_stays_bounded() -> None:
    busload.clear_memo()
    f = frame(0x01011840, bytes.fromhex("b84e0ebc000000ff"))
    assert frame_bits(f) == frame_bits(f) == (141, 0)
    # unhashable payloads are copied, not rejected
    assert frame_bits(frame(0x01011840, bytearray.fromhex("b84e0ebc000000ff"))) == (141, 0)  # type: ignore[arg-type]
    rng = random.Random(7)
    for _ in range(2 * busload.MEMO_SIZE + 100):
        frame_bits(frame(rng.getrandbits(29), rng.randbytes(8)))
    assert len(busload._recent) + len(busload._older) <= 2 * busload.MEMO_SIZE
    assert len(busload._headers) <= busload.MEMO_SIZE
    assert frame_bits(f) == (141, 0)


# ============================================================================
# Fast vs reference on generated frames
# ============================================================================

# payload bytes biased toward long runs, where stuffing (and its edge cases) live
payload_byte = st.one_of(
    st.sampled_from([0x00, 0xFF, 0x55, 0xAA, 0x0F, 0xF0, 0xE0, 0x07, 0x1F, 0xF8, 0x83, 0x7C]),
    st.integers(0, 255),
)


@st.composite
def frames(draw: st.DrawFn) -> Frame:
    ext = draw(st.booleans())
    arb = draw(
        st.one_of(
            st.integers(0, 0x1FFFFFFF if ext else 0x7FF),
            st.sampled_from([0, 0x7FF, 0x1FFFFFFF, 0x01011840, 0x0205B8C1, 0x123]),
        )
    )
    kind = draw(st.sampled_from(["classic", "classic", "remote", "fd", "fd_brs"]))
    if kind == "remote":
        return frame(arb, b"", is_extended=ext, is_remote=True, dlc=draw(st.integers(0, 15)))
    n = draw(st.integers(0, 64 if kind.startswith("fd") else 8))
    data = bytes(draw(st.lists(payload_byte, min_size=n, max_size=n)))
    if kind == "classic":
        dlc = draw(st.integers(8, 15)) if n == 8 else n
        return frame(arb, data, is_extended=ext, dlc=dlc)
    return frame(arb, data, is_extended=ext, is_fd=True, bitrate_switch=kind == "fd_brs")


@settings(max_examples=800, deadline=None)
@given(frames())
def test_fast_matches_reference(f: Frame) -> None:
    expected = reference_bits(f)
    assert frame_bits(f) == expected
    assert frame_bits(f) == expected  # memo hit


def test_fast_matches_reference_on_random_payloads() -> None:
    rng = random.Random(2024)
    for _ in range(3000):
        ext = rng.random() < 0.8
        n = rng.randrange(9)
        f = frame(rng.getrandbits(29 if ext else 11), rng.randbytes(n), is_extended=ext)
        assert frame_bits(f) == reference_bits(f)


# The monitor's plain-frame paths (busload "plain frames, fast" and "in bulk"): per
# frame (plain_bits, plain_bits_function) and a list at a time (extended8_bits, numpy
# over BULK_MIN frames, the per-frame function below it), all against the reference.
ext_id = st.one_of(st.integers(0, 0x1FFFFFFF), st.sampled_from([0, 0x1FFFFFFF, 0x01011840]))
payload8 = st.lists(payload_byte, min_size=8, max_size=8).map(bytes)


@settings(max_examples=300, deadline=None)
@given(
    st.booleans(),
    st.integers(0, 0x1FFFFFFF),
    st.integers(0, 8).flatmap(lambda n: st.lists(payload_byte, min_size=n, max_size=n)),
)
def test_plain_paths_match_reference(ext: bool, arb: int, payload: list[int]) -> None:
    arb &= 0x1FFFFFFF if ext else 0x7FF
    data = bytes(payload)
    expected = reference_bits(frame(arb, data, is_extended=ext))[0]
    assert busload.plain_bits(arb, ext, data) == expected
    assert busload.plain_bits_function(arb, ext, len(data))(data) == expected


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.tuples(ext_id, payload8), min_size=0, max_size=3 * busload.BULK_MIN),
)
def test_bulk_extended8_matches_reference(pairs: list[tuple[int, bytes]]) -> None:
    ids = [arb for arb, _ in pairs]
    payloads = [data for _, data in pairs]
    expected = [reference_bits(frame(arb, data))[0] for arb, data in pairs]
    assert busload.extended8_bits(ids, payloads) == expected
    assert busload.extended8_total(ids, payloads) == sum(expected)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(ext_id, payload8), min_size=0, max_size=40))
def test_payloads_after_their_ids_headers_match_reference(
    pairs: list[tuple[int, bytes]],
) -> None:
    """The monitor's lean path: each id's header8 once, its payloads in one loop."""
    heads = [busload.extended8_header(arb) for arb, _ in pairs]
    expected = [reference_bits(frame(arb, data))[0] for arb, data in pairs]
    assert busload.payload8_bits(heads, [data for _, data in pairs]) == expected


def test_bulk_extended8_numpy_path_on_random_frames() -> None:
    rng = random.Random(77)
    ids = [rng.getrandbits(29) for _ in range(2000)] + [0, 0x1FFFFFFF] * 10
    payloads = [rng.randbytes(8) for _ in range(2000)] + [bytes(8), b"\xff" * 8] * 10
    expected = [
        reference_bits(frame(arb, data))[0] for arb, data in zip(ids, payloads, strict=True)
    ]
    assert busload.extended8_bits(ids, payloads) == expected  # numpy (2020 >= BULK_MIN)
    few = busload.BULK_MIN - 1
    assert busload.extended8_bits(ids[:few], payloads[:few]) == expected[:few]  # Python


# ============================================================================
# Against the facts (frc-can-facts.md section 3)
# ============================================================================


def test_classic_extended_8_byte_sizes() -> None:
    # 8-byte extended frame: 67 + 64 = 131 bits before stuffing (128 without the
    # 3-bit intermission, the facts' figure); the stuff bits add at most
    # (54 + 64 - 1) // 4 = 29 (160 bits).
    rng = random.Random(1)
    sizes = [frame_bits(frame(0x01011840, rng.randbytes(8)))[0] for _ in range(2000)]
    assert min(sizes) >= 131 and max(sizes) <= 160


def test_saturated_1mbit_bus_carries_6500_to_7800_frames_per_s() -> None:
    # Back to back 8-byte extended frames, each stamped when it ends (as SocketCAN
    # does): one second of a saturated bus.
    rng = random.Random(3)
    meter = BusLoadMeter(1_000_000)
    t, n = 0.0, 0
    payloads = [bytes(8), b"\xff" * 8, b"\x55" * 8, bytes.fromhex("b84e0ebc000000ff")]
    while t < 1.0:
        data = rng.choice(payloads) if rng.random() < 0.3 else rng.randbytes(8)
        f = frame(0x02050000 | rng.getrandbits(16), data)
        bits, _ = frame_bits(f)
        t += bits / 1_000_000
        if t < 1.0:
            meter.add(t, bits, 0)
            n += 1
    closed = meter.advance(1.0)
    assert [w.frames for w in closed] == [n]
    assert 6500 <= n <= 7800
    assert 1.0 - 160 / 1_000_000 <= closed[0].utilization <= 1.0
    # The extremes: 131 bits (no stuff bit) is 7,633 frames/s; the theoretical 160
    # is 6,250/s, below the facts' "about 6,500" (their "up to ~155" bits); real
    # payloads stay far from 160 (the all-zero frame, 150 bits, is 6,666/s).
    assert 1_000_000 // 131 == 7633 and 1_000_000 // frame_bits(frame(0, bytes(8)))[0] == 6666


# ============================================================================
# BusLoadMeter
# ============================================================================


def test_n_frames_in_a_window_give_exactly_n_bits_over_bitrate() -> None:
    meter = BusLoadMeter(1_000_000)
    for i in range(1000):
        assert meter.add(10.0 + i * 0.0009, 141, 0) == []
    closed = meter.add(11.0, 141, 0)
    assert closed == [LoadWindow(10.0, 1000 * 141 / 1_000_000, 1000)]
    assert meter.utilization == 1000 * 141 / 1_000_000
    assert meter.frames_per_s == 1000
    assert meter.peak == meter.utilization


def test_fd_wire_time_uses_both_rates() -> None:
    meter = BusLoadMeter(1_000_000, 8_000_000)
    for i in range(500):
        meter.add(3.0 + i / 1000, 29, 652)
    (w,) = meter.advance(4.0)
    assert w.utilization == 500 * 29 / 1_000_000 + 500 * 652 / 8_000_000
    assert w.frames == 500


def test_data_rate_defaults_to_nominal() -> None:
    meter = BusLoadMeter(500_000)
    meter.add(0.5, 100, 100)
    (w,) = meter.advance(1.0)
    assert w.utilization == 100 / 500_000 + 100 / 500_000


def test_empty_windows_between_frames_are_zero() -> None:
    meter = BusLoadMeter()
    meter.add(10.2, 1000, 0)
    closed = meter.add(13.5, 1000, 0)
    assert [(w.start, w.utilization, w.frames) for w in closed] == [
        (10.0, 0.001, 1),
        (11.0, 0.0, 0),
        (12.0, 0.0, 0),
    ]
    assert meter.open_window == 13.0


def test_advance_closes_windows_on_log_time() -> None:
    meter = BusLoadMeter()
    assert meter.advance(5.0) == []  # first time seen: window 5 opens
    meter.add(5.5, 2000, 0)
    assert meter.advance(5.99) == []
    (w,) = meter.advance(6.0)  # window [5, 6) ends at 6.0
    assert (w.start, w.utilization, w.frames) == (5.0, 0.002, 1)
    closed = meter.advance(8.3)
    assert [(w.start, w.frames) for w in closed] == [(6.0, 0), (7.0, 0)]
    assert meter.utilization == 0.0 and meter.frames_per_s == 0
    assert meter.peak == 0.002
    assert meter.advance(7.0) == []  # going back closes nothing


def test_huge_time_jump_is_bounded() -> None:
    meter = BusLoadMeter(history=600)
    meter.add(0.5, 1000, 0)
    closed = meter.add(5 * 3600.0, 1000, 0)  # five hours later
    assert len(closed) == 1 + 600
    assert closed[0].start == 0.0 and closed[0].frames == 1
    assert closed[1].start == 5 * 3600.0 - 600 and closed[-1].start == 5 * 3600.0 - 1
    assert len(meter.history) == 600
    assert all(w.utilization == 0.0 for w in meter.history)
    # absurd jumps cost no more
    closed = meter.advance(1e15)
    assert len(closed) == 1 + 600
    assert len(meter.history) == 600


def test_backwards_time_counts_into_the_current_window() -> None:
    meter = BusLoadMeter()
    meter.add(10.5, 1000, 0)
    meter.add(10.7, 1000, 0)
    assert meter.add(9.2, 1000, 0) == []  # backwards: still window 10
    (w,) = meter.add(11.1, 1000, 0)
    assert (w.start, w.frames, w.utilization) == (10.0, 3, 0.003)
    assert meter.add(10.9, 1000, 0) == []  # window 10 is closed: counts into 11
    assert meter.add(math.nan, 1000, 0) == []
    assert meter.add(math.inf, 1000, 0) == []
    assert meter.add(-math.inf, 1000, 0) == []
    (w,) = meter.advance(12.0)
    assert (w.start, w.frames) == (11.0, 5)
    assert [x.start for x in meter.history] == [10.0, 11.0]


def test_zero_bit_adds_move_time_but_are_not_frames() -> None:
    # the monitor passes error frames' (0, 0) through add(); nothing was on the wire
    meter = BusLoadMeter()
    meter.add(1.5, 1000, 0)
    meter.add(1.6, 0, 0)
    (w,) = meter.add(2.0, 0, 0)
    assert (w.frames, w.utilization) == (1, 0.001)
    err = Frame(2.5, "can0", 0x04, bytes(8), is_error=True)
    meter.add_frame(err)
    hb = Frame(2.6, "can0", 0x01011840, bytes.fromhex("b84e0ebc000000ff"))
    meter.add_frame(hb)
    (w,) = meter.advance(3.0)
    assert (w.frames, w.utilization) == (1, 141 / 1_000_000)


def test_saturation_is_clamped_and_flagged() -> None:
    # 8000 frames of 135 bits in one second is 1.08 s of wire time in 1 s: input
    # that cannot happen on a real bus (wrong bitrate setting, bunched timestamps).
    # utilization is clamped to 1.0 and the window says it was overloaded.
    meter = BusLoadMeter(1_000_000)
    for i in range(8000):
        meter.add(i / 8000, 135, 0)
    (w,) = meter.advance(1.0)
    assert w.utilization == 1.0 and w.overloaded and w.frames == 8000
    meter.add(1.5, 135, 0)
    (w,) = meter.advance(2.0)
    assert not w.overloaded and w.utilization == 135 / 1_000_000
    assert meter.peak == 1.0


def test_history_is_bounded_and_peak_follows_it() -> None:
    meter = BusLoadMeter(history=3)
    meter.add(0.1, 500_000, 0)  # 50 % in window 0
    for k in range(1, 6):
        meter.add(k + 0.1, 1000, 0)
    meter.advance(6.0)
    assert [w.start for w in meter.history] == [3.0, 4.0, 5.0]
    assert meter.peak == 0.001  # window 0 has left the history


def test_constructor_rejects_nonsense() -> None:
    for args in ((0,), (1_000_000, 0), (1_000_000, None, 0)):
        with pytest.raises(ValueError):
            BusLoadMeter(*args)


def test_meter_over_real_frames() -> None:
    # 50 heartbeats (every 20 ms) and 100 random-payload status frames per second
    meter = BusLoadMeter()
    hb = bytes.fromhex("b84e0ebc000000ff")
    expected = 0
    for i in range(50):
        f = Frame(7.0 + i * 0.02, "can0", 0x01011840, hb)
        expected += frame_bits(f)[0]
        meter.add_frame(f)
    for i in range(100):
        f = Frame(7.0 + i * 0.01 + 0.001, "can0", 0x02051840 + (i % 4), os.urandom(8))
        expected += frame_bits(f)[0]
        meter.add_frame(f)
    (w,) = meter.advance(8.0)
    assert w.frames == 150
    assert w.utilization == expected / 1_000_000
