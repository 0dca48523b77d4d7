"""Id, heartbeat and error-frame decoding against values worked out independently."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from canwatch.decode.can_id import (
    IdKind,
    decode_id,
    describe_id,
    encode_id,
    id_kind,
    is_nonconforming,
)
from canwatch.decode.errors import decode_error_frame
from canwatch.decode.heartbeat import (
    Heartbeat,
    HeartbeatError,
    calendar_year,
    decode_heartbeat,
    derive_mode,
    encode_heartbeat,
    heartbeat_utc,
)
from canwatch.spec import load_spec

LAYOUT = load_spec().heartbeat_layouts[0]


def test_heartbeat_id_fields() -> None:
    f = decode_id(0x01011840)
    assert (f.device_type, f.manufacturer, f.api_id, f.api_class, f.api_index, f.device_number) == (
        1,
        1,
        0x061,
        6,
        1,
        0,
    )


def test_pdp_status_id_fields() -> None:
    # 0x08041480: type 8 (PDM), CTRE (4), api 0x052 -> class 5 index 2, device 0
    f = decode_id(0x08041480)
    assert (f.device_type, f.manufacturer, f.api_id, f.api_class, f.api_index, f.device_number) == (
        8,
        4,
        0x052,
        5,
        2,
        0,
    )


@given(st.integers(min_value=0, max_value=0x1FFFFFFF))
def test_fields_reassemble_the_id(arb: int) -> None:
    f = decode_id(arb)
    assert 0 <= f.device_type < 32 and 0 <= f.manufacturer < 256 and 0 <= f.device_number < 64
    assert f.api_id == f.api_class << 4 | f.api_index
    # reassembled by plain shifts written out here, not by encode_id
    assert (f.device_type << 24) | (f.manufacturer << 16) | (f.api_id << 6) | f.device_number == arb
    assert (
        encode_id(f.device_type, f.manufacturer, f.api_class, f.api_index, f.device_number) == arb
    )


@given(st.integers(min_value=0, max_value=0x1FFFFFFF))
def test_every_id_describes_without_crashing(arb: int) -> None:
    d = describe_id(arb, True, load_spec())
    assert isinstance(d["device_type_name"], str) and isinstance(d["manufacturer_name"], str)


def test_encode_id_rejects_out_of_range() -> None:
    with pytest.raises(ValueError, match="device_number"):
        encode_id(2, 5, 46, 0, 64)


def test_id_kinds() -> None:
    assert id_kind(0x123, False) is IdKind.STANDARD
    assert id_kind(0x00000000, True) is IdKind.BROADCAST  # Disable
    assert id_kind(0x000E0000, True) is IdKind.VENDOR_BROADCAST  # Redux
    assert id_kind(0x0004FFFF, True) is IdKind.VENDOR_BROADCAST  # CTRE, device 63
    assert id_kind(0x02052C0C, True) is IdKind.DEVICE
    d = describe_id(0x00000041, True, load_spec())  # class 0 index 1
    assert d["broadcast_name"] == "System Halt"
    assert describe_id(0x7FF, False, load_spec()) == {"kind": "standard", "arbitration_id": 0x7FF}


def test_reserved_names_and_nonconforming() -> None:
    spec = load_spec()
    reserved_type = decode_id((20 << 24) | (5 << 16))
    reserved_mfr = decode_id((2 << 24) | (77 << 16))
    assert is_nonconforming(reserved_type, spec) and is_nonconforming(reserved_mfr, spec)
    assert not is_nonconforming(decode_id(0x02052C0C), spec)
    d = describe_id((20 << 24) | (77 << 16), True, spec)
    assert d["device_type_name"] == "Reserved (20)" and d["manufacturer_name"] == "Reserved (77)"


# The four real frames from the facts file, with the expected values typed in by hand.
VECTORS = [
    (
        "b84e0ebc000000ff",
        dict(
            match_time=255,
            red_alliance=False,
            enabled=False,
            watchdog=False,
            year=60,
            month=10,
            day=3,
            hour=23,
            minute=2,
            second=28,
        ),
        "disabled",
    ),
    (
        "39c70e7d130000ff",
        dict(
            match_time=255,
            red_alliance=True,
            enabled=True,
            watchdog=True,
            autonomous=False,
            test=False,
            year=61,
            month=9,
            day=3,
            hour=7,
            minute=14,
            second=14,
        ),
        "teleop",
    ),
    ("39d70e7d020000ff", dict(enabled=True, watchdog=False, red_alliance=False), "teleop"),
    (
        "85abb07a000000ff",
        dict(year=58, month=1, day=12, hour=16, minute=45, second=23, enabled=False),
        "disabled",
    ),
]


@pytest.mark.parametrize(("payload", "expected", "mode"), VECTORS)
def test_real_heartbeat_vectors(payload: str, expected: dict[str, object], mode: str) -> None:
    hb = decode_heartbeat(bytes.fromhex(payload), LAYOUT)
    for name, value in expected.items():
        assert getattr(hb, name) == value, name
    assert hb.mode == mode
    assert encode_heartbeat(hb, LAYOUT) == bytes.fromhex(payload)


def test_real_vectors_give_sane_dates() -> None:
    nov_2024 = heartbeat_utc(decode_heartbeat(bytes.fromhex("b84e0ebc000000ff"), LAYOUT), 2026)
    assert nov_2024 is not None and nov_2024.isoformat() == "2024-11-03T23:02:28+00:00"
    feb_2022 = heartbeat_utc(decode_heartbeat(bytes.fromhex("85abb07a000000ff"), LAYOUT), 2022)
    assert feb_2022 is not None and feb_2022.isoformat() == "2022-02-12T16:45:23+00:00"


def test_little_endian_reading_would_be_wrong() -> None:
    # The official page's struct read little-endian puts the year in d[4] (0 here),
    # not the 58 (2022) that the big-endian reading and the capture's date agree on.
    v = int.from_bytes(bytes.fromhex("85abb07a000000ff"), "little")
    assert (v >> 32) & 0x3F == 0
    assert decode_heartbeat(bytes.fromhex("85abb07a000000ff"), LAYOUT).year == 58


def test_match_fields_by_hand() -> None:
    # match 300 = 0b01_0010_1100: low 8 bits in d[6], high 2 bits in d[5] bits 0-1;
    # replay 3 in d[5] bits 2-7; d[4] = enabled|autonomous|watchdog|tournament 2 << 5
    d4 = 0b010_1_0_1_1_0
    d5 = (3 << 2) | (300 >> 8)
    payload = bytes([0, 0, 0, 0, d4, d5, 300 & 0xFF, 15])
    hb = decode_heartbeat(payload, LAYOUT)
    assert (hb.match_number, hb.replay_number, hb.match_time, hb.tournament_type) == (300, 3, 15, 2)
    assert hb.enabled and hb.autonomous and hb.watchdog and not hb.test and not hb.red_alliance
    assert hb.mode == "autonomous"


def test_mode_derivation() -> None:
    assert derive_mode(False, True, True) == "disabled"
    assert derive_mode(True, True, True) == "autonomous"
    assert derive_mode(True, False, True) == "test"
    assert derive_mode(True, False, False) == "teleop"


def test_year_window() -> None:
    assert calendar_year(58, 2022) == 2022
    assert calendar_year(63, 2027) == 2027
    assert calendar_year(0, 2028) == 2028  # wraps
    assert calendar_year(63, 2028) == 2027  # nearest to the reference
    assert calendar_year(1, 2026) == 2029


def test_bad_heartbeat_length_and_bad_dates() -> None:
    with pytest.raises(HeartbeatError):
        decode_heartbeat(b"\x00" * 7, LAYOUT)
    junk = Heartbeat(0, 0, 0, False, False, False, False, False, 0, 60, 15, 0, 31, 63, 63)
    assert heartbeat_utc(junk, 2026) is None  # month 15, hour 31: an unsynced clock


@given(st.binary(min_size=8, max_size=8))
def test_any_8_bytes_decode_and_round_trip(payload: bytes) -> None:
    assert encode_heartbeat(decode_heartbeat(payload, LAYOUT), LAYOUT) == payload


def test_error_frame_classes() -> None:
    bus_off = decode_error_frame(0x40, bytes(8))
    assert bus_off.is_bus_off and bus_off.classes == ("bus_off",)
    ctrl = decode_error_frame(0x04 | 0x200, bytes([0, 0x08, 0, 0, 0, 0, 97, 3]))
    assert ctrl.classes == ("controller",)
    assert ctrl.controller == ("tx_warning",)
    assert (ctrl.tx_errors, ctrl.rx_errors) == (97, 3)
    assert "tx_warning" in ctrl.describe()
    both = decode_error_frame(0x80 | 0x100, b"")
    assert both.classes == ("bus_error", "restarted") and not both.is_bus_off
