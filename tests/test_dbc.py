"""``--dbc`` decoding through cantools, and the spec engine cross-checked against it."""

from __future__ import annotations

from pathlib import Path

import cantools  # a required dependency: a broken install fails here, it never skips
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from canwatch.decode.dbc import DbcError, load_dbc
from canwatch.decode.signals import parse_device_spec

PDP_STATUS3 = 0x08041480  # type 8, CTRE, api 0x052, device 0
EXT = 0x80000000  # DBC marks an extended id with bit 31

DBC = f"""VERSION ""

NS_ :

BS_:

BU_: PDP SPARK

BO_ {PDP_STATUS3 | EXT} PDP_Status3: 8 PDP
 SG_ Voltage : 55|8@0+ (0.05,4) [4|16.75] "V" Vector__XXX
 SG_ Temperature : 63|8@0+ (1.0325,-67.856) [-67.856|195.43] "C" Vector__XXX
 SG_ Ch12 : 7|10@0+ (0.125,0) [0|127.875] "A" Vector__XXX

BO_ {0x02052E00 | EXT} SPARK_Status0: 8 SPARK
 SG_ AppliedOutput : 0|16@1- (3.0824e-05,0) [-1|1] "" Vector__XXX
 SG_ Mode : 52|1@1+ (1,0) [0|1] "" Vector__XXX

BO_ {0x061} Arm_Status: 2 SPARK
 SG_ Angle : 0|16@1- (0.01,0) [-327.68|327.67] "deg" Vector__XXX

BA_DEF_ BO_ "GenMsgCycleTime" INT 0 65535;
BA_DEF_DEF_ "GenMsgCycleTime" 0;
BA_ "GenMsgCycleTime" BO_ {PDP_STATUS3 | EXT} 25;
VAL_ {0x02052E00 | EXT} Mode 0 "normal" 1 "inverted" ;
"""


@pytest.fixture
def dbc_file(tmp_path: Path) -> Path:
    path = tmp_path / "robot.dbc"
    path.write_text(DBC)
    return path


def test_real_pdp_frame_through_dbc(dbc_file: Path) -> None:
    dec = load_dbc(dbc_file)
    out = dec.decode(PDP_STATUS3, bytes.fromhex("00 00 00 00 00 ff b0 56"))
    assert round(float(out["Voltage"]), 1) == 12.8
    assert round(float(out["Temperature"]), 1) == 20.9
    assert out["Ch12"] == 0
    assert dec.units(PDP_STATUS3)["Voltage"] == "V"
    assert dec.expected_period_ms(PDP_STATUS3) == 25
    assert dec.expected_period_ms(0x02052E00) is None


def test_match_by_id_with_any_device_number(dbc_file: Path) -> None:
    dec = load_dbc(dbc_file)
    spark_12 = 0x02052E00 | 12
    # applied output -0.5: raw -16221 = 0xC0A3 (LE a3 c0); bit 52 = d6 bit 4 -> inverted
    out = dec.decode(spark_12, bytes([0xA3, 0xC0, 0, 0, 0, 0, 0x10, 0]))
    assert out["AppliedOutput"] == pytest.approx(-16221 * 3.0824e-5)
    assert out["Mode"] == "inverted"
    assert dec.decode(0x02052E40, bytes(8)) == {}  # api 0x2E1: no message


def test_match_by_api_id_for_a_bound_device(dbc_file: Path) -> None:
    unbound = load_dbc(dbc_file)
    arm = (10 << 24) | (8 << 16) | (0x061 << 6) | 3  # team-use misc device 3, api 0x061
    assert unbound.decode(arm, bytes([0x2E, 0xFB])) == {}
    bound = load_dbc(dbc_file, device_type=10, manufacturer=8)
    assert bound.decode(arm, bytes([0x2E, 0xFB]))["Angle"] == pytest.approx(-12.34)
    other = (10 << 24) | (9 << 16) | (0x061 << 6) | 3  # another manufacturer
    assert bound.decode(other, bytes([0x2E, 0xFB])) == {}
    assert "Arm_Status" in bound.message_names


def test_short_payloads_never_raise(dbc_file: Path) -> None:
    dec = load_dbc(dbc_file)
    for n in range(10):
        dec.decode(PDP_STATUS3, bytes(n))  # no exception
    assert "Ch12" in dec.decode(PDP_STATUS3, bytes(2))


def test_bad_dbc_names_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.dbc"
    bad.write_text("BO_ x")
    with pytest.raises(DbcError, match=r"bad\.dbc:1:5: invalid syntax near .x."):
        load_dbc(bad)
    bad.write_text('BO_ 1 X: 8 Y\n SG_ a : 70|8@1+ (1,0) [0|0] "" Y\n')
    with pytest.raises(DbcError, match=r"bad\.dbc:1:1: The signal a does not fit in message X"):
        load_dbc(bad)
    with pytest.raises(DbcError, match=r"missing\.dbc: no such file"):
        load_dbc(tmp_path / "missing.dbc")


@st.composite
def layout(draw: st.DrawFn) -> tuple[int, int, bool, bool]:
    big = draw(st.booleans())
    signed = draw(st.booleans())
    if big:
        start = draw(st.integers(0, 63))
        room = (7 - start // 8) * 8 + start % 8 + 1
        length = draw(st.integers(1, room))
    else:
        length = draw(st.integers(1, 64))
        start = draw(st.integers(0, 64 - length))
    return start, length, big, signed


@settings(max_examples=150, deadline=None)
@given(layout(), st.binary(min_size=8, max_size=8))
def test_engine_agrees_with_cantools(lay: tuple[int, int, bool, bool], data: bytes) -> None:
    start, length, big, signed = lay
    sign = "-" if signed and length > 1 else "+"
    db = cantools.database.load_string(
        f'BO_ {0x10 | EXT} M: 8 N\n SG_ x : {start}|{length}@{0 if big else 1}{sign} (1,0) [0|0] "" N\n',
        database_format="dbc",
        strict=False,
    )
    expected = db.messages[0].decode(data, decode_choices=False)["x"]
    doc = {
        "source": "test",
        "revision": "1",
        "device_type": 10,
        "manufacturer": 8,
        "model": "T",
        "frames": [
            {
                "name": "m",
                "api_class": 0,
                "api_index": 1,
                "length": 8,
                "period_ms": None,
                "enabled_by_default": None,
                "periodic": False,
                "signals": [
                    {
                        "name": "x",
                        "start": start,
                        "length": length,
                        "byte_order": "big_endian" if big else "little_endian",
                        "type": "int" if sign == "-" else "uint",
                    }
                ],
            }
        ],
    }
    assert parse_device_spec(doc, "t.json").frames[0].decode(data)["x"] == expected
