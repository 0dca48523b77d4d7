"""The frame-spec encoder against the decoder: every spec'd signal comes back.

Every signal of every built-in frame spec (``shared/frc/frames``) and of the demo
robot's invented CTRE stand-ins (``sources/demo/standins``) is encoded and decoded at its minimum, its maximum and values in between, as written and mirrored
into the other byte order: integers exactly, scaled values within half a step, floats
to their precision, bools, enum names. Then the encoder's own rules: overflow (raise,
saturate, wrap), only a signal's own bits set, unknown names, payloads too short.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from canwatch.decode.encode import PayloadOverflowError
from canwatch.decode.signals import (
    DeviceSpec,
    FrameSpec,
    SignalSpec,
    Value,
    builtin_frames_dir,
    load_device_spec,
    parse_device_spec,
)
from canwatch.sources.demo.payloads import STANDINS_DIR

FLT_MAX = struct.unpack("<f", b"\xff\xff\x7f\x7f")[0]


def spec_files() -> list[Path]:
    return sorted(builtin_frames_dir().glob("*.json")) + sorted(STANDINS_DIR.glob("*.json"))


# schema=True: the stand-ins are checked against the frame-spec schema here, the one
# place that does (the demo loads them without the check, as the built-ins are loaded).
DEVICES: list[DeviceSpec] = [load_device_spec(p, schema=True) for p in spec_files()]
FRAMES = [(d, f) for d in DEVICES for f in d.frames if f.signals]
SIGNALS = [(d, f, s) for d, f in FRAMES for s in f.signals]


def label(item: tuple[DeviceSpec, FrameSpec, SignalSpec]) -> str:
    d, f, s = item
    return f"{Path(d.path).stem}:{f.name}.{s.name}"


def test_every_spec_file_has_signals_to_check() -> None:
    # The parametrized tests below cover these; a file with none would pass vacuously.
    # (SPARK firmware 24's frames have no public layouts, so that file specs no signal.)
    covered = {Path(d.path).stem for d, _, _ in SIGNALS}
    assert covered == {p.stem for p in spec_files()} - {"rev_spark_fw24"}
    assert {"ctre_talonfx", "ctre_pigeon2", "ctre_cancoder"} <= covered
    assert len(SIGNALS) > 150


# ------------------------------------------------------------------------- helpers


def raw_range(s: SignalSpec) -> tuple[int, int]:
    if s.type == "int":
        return -(1 << (s.length - 1)), (1 << (s.length - 1)) - 1
    return 0, (1 << s.length) - 1


def physical(s: SignalSpec, raw: int) -> Value:
    """The value decode gives for ``raw`` (no enum), computed independently."""
    integral = isinstance(s.scale, int) and isinstance(s.offset, int)
    return raw * s.scale + s.offset if integral else raw * float(s.scale) + s.offset


def one_signal_frame(signal: dict[str, Any], size: int) -> FrameSpec:
    doc = {
        "source": "test",
        "revision": "1",
        "device_type": 10,
        "manufacturer": 8,
        "model": "Round trip",
        "frames": [
            {
                "name": "f",
                "api_class": 1,
                "api_index": 2,
                "length": size,
                "period_ms": None,
                "enabled_by_default": None,
                "periodic": False,
                "signals": [signal],
            }
        ],
    }
    return parse_device_spec(doc, "test", schema=False).frames[0]


def signal_doc(s: SignalSpec, **changes: Any) -> dict[str, Any]:
    doc: dict[str, Any] = {
        "name": s.name,
        "start": s.start,
        "length": s.length,
        "byte_order": s.byte_order,
        "type": s.type,
        "scale": s.scale,
        "offset": s.offset,
    }
    if s.enum:
        doc["enum"] = {str(k): v for k, v in s.enum.items()}
    return doc | changes


def mirrored(frame: FrameSpec, s: SignalSpec) -> FrameSpec:
    """``s`` alone in a frame of the same length, in the other byte order, at the start
    nearest its own where it fits."""
    size = frame.length or frame._min_length()
    order = "big_endian" if s.byte_order == "little_endian" else "little_endian"

    def fits(start: int) -> bool:
        probe = SignalSpec(s.name, start, s.length, order, s.type)
        return probe.last_byte < size and (order == "big_endian" or start + s.length <= 8 * size)

    start = min((c for c in range(8 * size) if fits(c)), key=lambda c: (abs(c - s.start), c))
    return one_signal_frame(signal_doc(s, byte_order=order, start=start), size)


def in_between(s: SignalSpec) -> list[int]:
    lo, hi = raw_range(s)
    out = {lo, hi, lo + (hi - lo) // 3, lo + (hi - lo) // 2, lo + 2 * (hi - lo) // 3}
    if lo < 0:
        out |= {-1, 0, 1}
    return sorted(out)


def assert_back(s: SignalSpec, sent: Value, got: Value) -> None:
    """``got`` (decoded) is ``sent`` (encoded) within what the signal can hold."""
    if isinstance(sent, str) or s.type == "bool":
        assert got == sent
        return
    if s.enum and s.type != "float":  # a raw with a name reads as the name
        raw = round((sent - s.offset) / s.scale) & ((1 << s.length) - 1)
        if raw in s.enum:
            assert got == s.enum[raw]
            return
    assert isinstance(got, int | float) and not isinstance(got, bool), got
    if s.type == "float":
        if s.length == 64:
            assert got == float(sent)
        else:
            assert got == struct.unpack("<f", struct.pack("<f", sent))[0]
        return
    if isinstance(s.scale, int) and isinstance(s.offset, int) and isinstance(sent, int):
        assert isinstance(got, int)
        if (sent - s.offset) % s.scale == 0:
            assert got == sent  # integers on the field's grid come back exactly
        else:
            assert abs(got - sent) * 2 <= abs(s.scale)
        return
    step = abs(float(s.scale))
    assert abs(got - sent) <= step / 2 + 1e-9 * max(1.0, abs(sent)), (sent, got, step)


# --------------------------------------------------------------- every spec'd signal


@pytest.mark.parametrize("item", SIGNALS, ids=label)
def test_signal_round_trips_at_min_max_and_between(
    item: tuple[DeviceSpec, FrameSpec, SignalSpec],
) -> None:
    _, frame, s = item
    if s.type == "float":
        values: list[Value] = [-FLT_MAX, -1.5, 0.0, 0.25, 1e-3, FLT_MAX]
        if s.length == 64:
            values += [-1e300, 1e300]
    elif s.type == "bool":
        values = [False, True]
    else:
        values = [physical(s, raw) for raw in in_between(s)]
    values += list(s.enum.values())  # names encode to their raw
    for f in (frame, mirrored(frame, s)):
        for v in values:
            got = f.decode(f.encode({s.name: v}))[s.name]
            assert_back(s, v, got)
            if s.type not in ("float", "bool") and not isinstance(v, str):
                # an exact raw comes back as the same raw, in either byte order
                assert (
                    f.decode_raw(f.encode({s.name: v}))[s.name]
                    == f.decode_raw(f.encode({s.name: got}))[s.name]
                )


@st.composite
def signal_and_value(draw: st.DrawFn) -> tuple[FrameSpec, SignalSpec, Value]:
    _, frame, s = draw(st.sampled_from(SIGNALS))
    frame = draw(st.sampled_from([frame, mirrored(frame, s)]))
    s = next(x for x in frame.signals if x.name == s.name)
    value: Value
    if s.type == "bool":
        value = draw(st.booleans())
    elif s.type == "float":
        top = FLT_MAX if s.length == 32 else 1e308
        value = draw(st.floats(-top, top, allow_nan=False))
    else:
        lo, hi = raw_range(s)
        a, b = sorted((float(physical(s, lo)), float(physical(s, hi))))
        if isinstance(s.scale, int) and isinstance(s.offset, int):
            value = draw(st.integers(int(a), int(b)))
        else:  # anywhere in range, on the grid or not
            value = draw(st.floats(a, b, allow_nan=False))
    return frame, s, value


@settings(max_examples=400, deadline=None)
@given(signal_and_value())
def test_any_value_in_range_round_trips(case: tuple[FrameSpec, SignalSpec, Value]) -> None:
    frame, s, value = case
    assert_back(s, value, frame.decode(frame.encode({s.name: value}))[s.name])


@settings(max_examples=200, deadline=None)
@given(st.data())
def test_whole_frames_round_trip(data: st.DataObject) -> None:
    # All signals at once: none clobbers another (mixed byte orders included: CTRE PCM).
    _, frame = data.draw(st.sampled_from(FRAMES))
    values: dict[str, Value] = {}
    for s in frame.signals:
        if s.type == "bool":
            values[s.name] = data.draw(st.booleans())
        elif s.type == "float":
            values[s.name] = data.draw(st.floats(-1e30, 1e30, allow_nan=False))
        else:
            lo, hi = raw_range(s)
            values[s.name] = physical(s, data.draw(st.integers(lo, hi)))
    out = frame.decode(frame.encode(values))
    assert set(out) == set(values)
    for s in frame.signals:
        assert_back(s, values[s.name], out[s.name])


@pytest.mark.parametrize("item", SIGNALS, ids=label)
def test_a_signal_sets_only_its_own_bits(item: tuple[DeviceSpec, FrameSpec, SignalSpec]) -> None:
    _, frame, s = item
    if s.type == "float":
        return  # every bit pattern of a float field is some float; the round trip covers it
    ones: Value = (
        True if s.type == "bool" else physical(s, -1 if s.type == "int" else raw_range(s)[1])
    )
    size = frame.length or frame._min_length()
    got = int.from_bytes(frame.encode({s.name: ones}), "little")
    assert got == sum(1 << b for b in s.wire_bits())
    assert frame.encode({}) == bytes(size)


# --------------------------------------------------------------------- encoder rules


def field(kind: str = "uint", length: int = 8, start: int = 0, **extra: Any) -> FrameSpec:
    doc = {"name": "x", "start": start, "length": length, "byte_order": "little_endian"}
    return one_signal_frame({**doc, "type": kind, **extra}, 8)


def x(frame: FrameSpec, payload: bytes) -> Value:
    return frame.decode(payload)["x"]


def test_overflow_raise_saturate_wrap() -> None:
    u8, i8 = field(), field("int")
    with pytest.raises(ValueError, match="does not fit"):
        u8.encode({"x": 256})
    with pytest.raises(ValueError, match="does not fit"):
        i8.encode({"x": -129.0})
    assert x(u8, u8.encode({"x": 300}, overflow="saturate")) == 255
    assert x(u8, u8.encode({"x": -4.0}, overflow="saturate")) == 0
    assert x(i8, i8.encode({"x": 1e9}, overflow="saturate")) == 127
    assert x(i8, i8.encode({"x": -math.inf}, overflow="saturate")) == -128
    assert x(u8, u8.encoder(overflow="wrap")({"x": 257})) == 1
    assert x(i8, i8.encoder(overflow="wrap")({"x": 128.0})) == -128
    # a named counter wraps whatever the frame's overflow says
    assert x(u8, u8.encoder(overflow="raise", wrap=("x",))({"x": 511})) == 255
    with pytest.raises(ValueError, match="not an integer signal"):
        field("float", 32).encoder(wrap=("x",))


def test_scaled_values_saturate_at_the_field_ends() -> None:
    volts = field("uint", 12, scale=0.0078125)
    enc = volts.encoder(overflow="saturate")
    assert x(volts, enc({"x": 40.0})) == 4095 * 0.0078125
    assert x(volts, enc({"x": 12.3})) == pytest.approx(12.3, abs=0.0078125 / 2)


def test_nan_and_non_finite() -> None:
    with pytest.raises(ValueError, match="no raw value"):
        field().encode({"x": math.nan}, overflow="saturate")
    f32 = field("float", 32)
    for v in ("nan", "inf", "-inf"):
        assert x(f32, f32.encode({"x": v})) == v
    with pytest.raises(ValueError, match="does not fit"):
        f32.encode({"x": 1e39})
    assert x(f32, f32.encode({"x": 1e39}, overflow="saturate")) == FLT_MAX
    assert x(f32, f32.encode({"x": -1e39}, overflow="saturate")) == -FLT_MAX


def test_wide_integers_are_exact() -> None:
    u64 = field("uint", 64)
    for v in (2**64 - 1, 2**53 + 1, 0):
        assert x(u64, u64.encode({"x": v})) == v
    i64 = field("int", 64)
    assert x(i64, i64.encode({"x": -(2**63)})) == -(2**63)
    stepped = field("uint", 64, scale=2)  # integer scale: exact arithmetic, half to even
    assert x(stepped, stepped.encode({"x": 2**60 + 2})) == 2**60 + 2
    assert x(stepped, stepped.encode({"x": 5})) == 4


def test_enum_names_encode_to_their_raw() -> None:
    mode = field("int", 8, enum={"-1": "fault", "0": "off", "3": "on"})
    for name in ("fault", "off", "on"):
        assert x(mode, mode.encode({"x": name})) == name
    assert mode.encode({"x": "fault"}) == b"\xff" + bytes(7)
    assert x(mode, mode.encode({"x": 2})) == 2  # a number without a name stays a number
    with pytest.raises(ValueError, match="enum"):
        mode.encode({"x": "sideways"})
    flag = field("bool", 1, enum={"1": "armed"})
    assert x(flag, flag.encode({"x": "armed"})) == "armed"
    with pytest.raises(ValueError, match="enum"):
        field("bool", 1).encode({"x": "yes"})


def test_unknown_names_and_short_payloads() -> None:
    f = field(start=16)
    with pytest.raises(ValueError, match="no signal 'y'"):
        f.encode({"x": 1, "y": 2})
    with pytest.raises(PayloadOverflowError, match="does not fit in 2 bytes"):
        f.encode({"x": 1}, 2)
    assert f.encode({}, 2) == bytes(2)  # signals past the end are fine when not given


def test_overlapping_signals_the_later_one_wins() -> None:
    doc = [
        {"name": "a", "start": 0, "length": 8, "byte_order": "little_endian", "type": "uint"},
        {"name": "b", "start": 4, "length": 8, "byte_order": "little_endian", "type": "uint"},
        {"name": "c", "start": 7, "length": 8, "byte_order": "big_endian", "type": "uint"},
    ]
    frame = parse_device_spec(
        {
            "source": "t",
            "revision": "1",
            "device_type": 10,
            "manufacturer": 8,
            "model": "Overlap",
            "frames": [
                {
                    "name": "f",
                    "api_class": 1,
                    "api_index": 2,
                    "length": 2,
                    "period_ms": None,
                    "enabled_by_default": None,
                    "periodic": False,
                    "signals": doc,
                }
            ],
        },
        "t",
        schema=False,
    ).frames[0]
    assert frame.encode({"a": 0xFF, "b": 0}) == b"\x0f\x00"
    assert frame.encode({"b": 0, "a": 0xFF}) == b"\xff\x00"
    # across byte orders too: c (big endian, d[0]) overwrites a
    assert frame.encode({"a": 0x0F, "c": 0xF0}) == b"\xf0\x00"
    assert frame.encode({"c": 0xF0, "a": 0x0F}) == b"\x0f\x00"
