"""Bad input, fuzzed: readers, decoders and the monitor must take anything calmly.

Properties, checked with hypothesis on inputs this file writes itself:

- candump ``.log`` (plain and gzipped): any mix of good lines, junk (wrong DLCs, odd
  hex, binary, NULs, overlong lines), comments, CRLF endings and timestamps that go
  backwards or jump hours yields exactly the good frames, in order, and counts every
  other line as bad with its line number; a file cut at any byte keeps every frame
  before the cut and counts the cut line as bad. A 50 MB line costs one bad line and
  a bounded amount of memory.
- ``.asc``, ``.trc``, ``.csv``, ``.blf`` written by python-can's writers, then cut or
  with bits flipped: every frame before the damage comes back exactly as written,
  damage is recorded, nothing escapes.
- Decoders (ids, heartbeat, error frames, the signal registry) never raise on any
  payload and stay in their ranges; the monitor on random streams keeps its per-bus
  id cap and counts what it drops.
"""

from __future__ import annotations

import gc
import gzip
import math
import re
import tempfile
import tracemalloc
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import can
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from canwatch.candump import format_line
from canwatch.decode.can_id import decode_id, encode_id
from canwatch.decode.errors import decode_error_frame
from canwatch.decode.heartbeat import HeartbeatError, decode_heartbeat, encode_heartbeat
from canwatch.decode.signals import DeviceSpec, FrameSpec, load_frame_specs
from canwatch.frame import CAN_EFF_MASK, CAN_SFF_MASK, Frame
from canwatch.monitor.monitor import Monitor, MonitorSettings
from canwatch.sources.readers import (
    CUT_LINE_REASON,
    MAX_BAD_LINE_SAMPLES,
    MAX_BUSES_PER_LOG,
    MAX_LINE_BYTES,
    LogReadStats,
    open_log,
    parse_candump_line,
)
from canwatch.spec import load_spec
from tests.test_readers import FORMATS, write_python_can

FUZZ = settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)
BUSES = ("can0", "can_s1", "canivore")


def read(path: Path, default_bus: str = "can0") -> tuple[list[Frame], LogReadStats]:
    reader = open_log(path, default_bus)
    return list(reader), reader.stats


# ---------------------------------------------------------------- candump: strategies
@st.composite
def frames(draw: st.DrawFn) -> Frame:
    """A frame that candump can carry; its timestamp is set by the stream."""
    kind = draw(st.sampled_from(("classic", "classic", "classic", "std", "fd", "remote", "err")))
    bus = draw(st.sampled_from(BUSES))
    if kind == "std":
        arb = draw(st.integers(0, CAN_SFF_MASK))
        return Frame(0.0, bus, arb, draw(st.binary(max_size=8)), is_extended=False)
    arb = draw(st.integers(0, CAN_EFF_MASK))
    if kind == "fd":
        data = bytes(draw(st.sampled_from(FD_LENGTHS)))
        return Frame(0.0, bus, arb, data, is_fd=True, bitrate_switch=draw(st.booleans()))
    if kind == "remote":
        return Frame(0.0, bus, arb, b"", is_remote=True)
    if kind == "err":
        return Frame(0.0, bus, arb, draw(st.binary(min_size=8, max_size=8)), is_error=True)
    return Frame(0.0, bus, arb, draw(st.binary(max_size=8)))


def _hex(n: int) -> st.SearchStrategy[bytes]:
    return st.binary(min_size=n, max_size=n).map(lambda b: b.hex().encode())


JUNK: st.SearchStrategy[bytes] = st.one_of(
    # classic data longer than 8 bytes (a DLC a classic frame cannot have)
    st.integers(9, 64).flatmap(lambda n: _hex(n).map(lambda h: b"(1.000000) can0 123#" + h)),
    # CAN FD lengths that do not exist
    st.sampled_from((9, 10, 11, 13, 17, 33, 65)).flatmap(
        lambda n: _hex(n).map(lambda h: b"(1.000000) can0 01011840##1" + h)
    ),
    # an odd number of hex digits, or not hex at all
    st.integers(0, 7).flatmap(lambda n: _hex(n).map(lambda h: b"(1.000000) can0 123#" + h + b"F")),
    st.just(b"(1.000000) can0 12G#11"),
    st.just(b"(1.000000) can0 01011840#ZZ"),
    st.just(b"(1.000000) can0 1234#11"),  # 4-digit id
    st.just(b"(1.000000) can0 FFFFFFFF#11"),  # flag bits in an extended id
    st.just(b"(1.000000) can0 123#R9"),  # remote DLC above 8
    st.just(b"(nan) can0 123#11"),
    st.just(b"(inf) can0 123#11"),
    st.just(b"1.000000 can0 123#11"),  # no parentheses
    st.just(b"(1.000000) can0 123"),  # no '#'
    st.just(b"(1.000000) can\x07 123#11"),  # control character in the bus name
    st.just(b"(1.000000) can\xff0 123#11"),  # not ASCII
    # binary junk, NULs included (newlines excluded: they would make it two lines)
    st.binary(min_size=1, max_size=300).map(lambda b: b.replace(b"\n", b"\x00")),
    # overlong lines
    st.integers(MAX_LINE_BYTES + 1, 3 * MAX_LINE_BYTES).map(lambda n: b"x" * n),
    # skipped silently: comments and blank lines
    st.sampled_from((b"# a comment", b"// candump -L can0", b"", b"   ", b"\t\r")),
)


@st.composite
def timestamps(draw: st.DrawFn, count: int) -> list[float]:
    """Mostly increasing, sometimes backwards, sometimes a jump of hours."""
    t = draw(st.floats(0.0, 2e9))
    out = []
    for _ in range(count):
        kind = draw(st.integers(0, 9))
        if kind == 0:
            step = draw(st.floats(-5.0, 0.0))  # backwards (clock fix, merged logs)
        elif kind == 1:
            step = draw(st.floats(3600.0, 5 * 3600.0))  # hours later
        else:
            step = draw(st.floats(0.0, 0.02))
        t = min(max(t + step, 0.0), 2e9)
        out.append(t)
    return out


@dataclass
class Line:
    raw: bytes  # without the newline
    expect: Frame | None  # the frame it must give, if any
    bad: bool  # must be counted as a bad line


def frame_line(frame: Frame, crlf: bool) -> Line:
    text = format_line(frame).encode()[:-1]
    parsed = parse_candump_line(text)
    # the frame as written, timestamp to the microsecond candump keeps
    assert math.isclose(parsed.timestamp, frame.timestamp, abs_tol=1e-6)
    assert (parsed.bus, parsed.arbitration_id, parsed.data, parsed.is_error, parsed.is_fd) == (
        frame.bus,
        frame.arbitration_id,
        frame.data,
        frame.is_error,
        frame.is_fd,
    )
    return Line(text + b"\r" if crlf else text, parsed, False)


def junk_line(raw: bytes) -> Line:
    """Whatever the full grammar says about it (junk may, rarely, be a valid frame)."""
    try:
        return Line(raw, parse_candump_line(raw), False)
    except ValueError as exc:
        return Line(raw, None, str(exc) not in ("blank line", "comment line"))


@st.composite
def candump_logs(draw: st.DrawFn) -> list[Line]:
    n = draw(st.integers(0, 80))
    stamps = draw(timestamps(n))
    lines = []
    for t in stamps:
        if draw(st.integers(0, 3)) == 0:
            lines.append(junk_line(draw(JUNK)))
        else:
            frame = draw(frames())
            frame.timestamp = t
            lines.append(frame_line(frame, crlf=draw(st.booleans())))
    return lines


def expected(lines: list[Line]) -> tuple[list[Frame], list[int]]:
    want = [line.expect for line in lines if line.expect is not None]
    bad = [n for n, line in enumerate(lines, 1) if line.bad]
    return want, bad


def write_log(path: Path, content: bytes, gz: bool) -> Path:
    if gz:
        path = path.with_name(path.name + ".gz")
        path.write_bytes(gzip.compress(content))
    else:
        path.write_bytes(content)
    return path


# ---------------------------------------------------------------- candump: properties
@FUZZ
@given(candump_logs(), st.booleans())
def test_candump_keeps_every_good_frame_and_counts_every_bad_line(
    lines: list[Line], gz: bool
) -> None:
    content = b"".join(line.raw + b"\n" for line in lines)
    with tempfile.TemporaryDirectory() as tmp:
        got, stats = read(write_log(Path(tmp) / "fuzz.log", content, gz))
    want, bad = expected(lines)
    assert got == want
    assert stats.bad_lines == len(bad)
    assert [n for n, _ in stats.bad_line_samples] == bad[:MAX_BAD_LINE_SAMPLES]
    assert not stats.truncated and stats.frames == len(want)


@FUZZ
@given(candump_logs(), st.data())
def test_candump_cut_anywhere_keeps_the_frames_before_the_cut(
    lines: list[Line], data: st.DataObject
) -> None:
    content = b"".join(line.raw + b"\n" for line in lines)
    cut = data.draw(st.integers(0, len(content)), label="cut")
    head = content[:cut]
    whole = head.count(b"\n")  # lines that kept their newline
    partial = head[head.rfind(b"\n") + 1 :]
    with tempfile.TemporaryDirectory() as tmp:
        got, stats = read(write_log(Path(tmp) / "cut.log", head, gz=False))
    want, bad = expected(lines[:whole])
    if partial.strip():
        # the cut line is skipped and counted, never half a frame (an overlong one
        # stays one bad line, cut or not)
        bad.append(whole + 1)
    assert got == want
    assert stats.bad_lines == len(bad)
    assert [n for n, _ in stats.bad_line_samples] == bad[:MAX_BAD_LINE_SAMPLES]
    if partial.strip() and len(partial) <= MAX_LINE_BYTES and len(bad) <= MAX_BAD_LINE_SAMPLES:
        assert stats.bad_line_samples[-1][1] == CUT_LINE_REASON


def test_a_cut_last_line_is_not_half_a_frame(tmp_path: Path) -> None:
    """Regression: a log cut mid-line (power loss, disk full) gave a frame with fewer
    data bytes than the robot sent; it is now a counted bad line."""
    path = tmp_path / "cut.log"
    path.write_bytes(
        b"(1700000000.000000) can0 01011840#B84E0EBC000000FF\n"
        b"(1700000000.020000) can0 01011840#B84E0E"
    )
    got, stats = read(path)
    assert [f.data for f in got] == [bytes.fromhex("B84E0EBC000000FF")]
    assert stats.bad_line_samples == [(2, CUT_LINE_REASON)]


def test_a_50_mb_line_is_one_bad_line_in_bounded_memory(tmp_path: Path) -> None:
    good = b"(1700000000.000000) can0 01011840#B84E0EBC000000FF\n"
    path = tmp_path / "huge.log"
    with path.open("wb") as out:
        out.write(good * 3)
        chunk = b"A" * (1 << 20)
        for _ in range(50):  # 50 MB without a newline
            out.write(chunk)
        out.write(b"\n" + good * 2)
    gc.collect()
    tracemalloc.start()
    try:
        got, stats = read(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert len(got) == 5
    assert stats.bad_lines == 1
    assert stats.bad_line_samples[0][0] == 4 and "longer than" in stats.bad_line_samples[0][1]
    assert peak < 8 * (1 << 20), f"peak {peak / 2**20:.1f} MB"  # a few 1 MB chunks, not 50


def test_a_log_cannot_make_unbounded_buses(tmp_path: Path) -> None:
    """Every interface name becomes a bus with state in the monitor; a damaged log with
    thousands of them is capped, the rest counted as bad lines."""
    path = tmp_path / "names.log"
    path.write_text("".join(f"(1.000000) bus{i} 123#11\n" for i in range(1000)))
    got, stats = read(path)
    assert len({f.bus for f in got}) == len(got) == MAX_BUSES_PER_LOG
    assert stats.bad_lines == 1000 - MAX_BUSES_PER_LOG


# ---------------------------------------------------------------- python-can formats
@dataclass(frozen=True)
class Written:
    suffix: str
    content: bytes
    want: list[Frame]  # what the format keeps of the messages, in order
    tolerance: float
    frame_line_ends: list[int]  # text formats: offset just past each frame line's content
    body_start: int  # first byte after the header (where flips may go)


def damage_messages() -> list[can.Message]:
    msgs = []
    for i in range(400):
        ts = 1_700_000_000.0 + i * 0.001  # whole ms: TRC keeps milliseconds
        extended = i % 7 != 3
        arb = (0x02050000 + i * 37) & CAN_EFF_MASK if extended else 0x100 + i % 0x600
        data = bytes((i * 11 + k) % 256 for k in range(i % 9))
        msgs.append(
            can.Message(
                timestamp=ts, arbitration_id=arb, is_extended_id=extended, data=data, channel=i % 2
            )
        )
    return msgs


_FRAME_LINE: dict[str, Callable[[int, str], bool]] = {
    ".asc": lambda _n, line: re.match(r"\s*\d+\.\d+\s+\d+\s+[0-9A-Fa-f]+x?\s+Rx", line) is not None,
    ".trc": lambda _n, line: bool(line.strip()) and not line.startswith(";"),
    ".csv": lambda n, _line: n > 0,
}


@cache
def written(suffix: str) -> Written:
    msgs = damage_messages()
    expect, tolerance = FORMATS[suffix]
    want = [f for f in map(expect, msgs) if f is not None]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"good{suffix}"
        # small BLF containers, so damage to one leaves the ones before it readable
        write_python_can(path, msgs, **({"max_container_size": 1024} if suffix == ".blf" else {}))
        content = path.read_bytes()
        got, stats = read(path, "robot_bus")  # the bus test_readers.FORMATS expects
    assert len(got) == len(want) and stats.bad_lines == 0 and not stats.truncated
    ends: list[int] = []
    body = 0
    if suffix in _FRAME_LINE:
        offset = 0
        for n, line in enumerate(content.decode().splitlines(keepends=True)):
            if _FRAME_LINE[suffix](n, line):
                body = body or offset
                # complete once its first line-end byte is in: TRC ends lines with
                # CRLF, and a lone CR at the end of a text file still ends the line
                ends.append(offset + len(line.rstrip("\r\n").encode()) + 1)
            offset += len(line.encode())
        assert len(ends) == len(want)
    else:
        body = 144  # BLF file header
    return Written(suffix, content, want, tolerance, ends, body)


def assert_prefix(got: list[Frame], want: list[Frame], tolerance: float) -> None:
    assert len(got) == len(want)
    for g, w in zip(got, want, strict=True):
        assert math.isclose(g.timestamp, w.timestamp, abs_tol=tolerance)
        g.timestamp = w.timestamp
        assert g == w


def read_bytes_as(suffix: str, content: bytes) -> tuple[list[Frame], LogReadStats]:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"damaged{suffix}"
        path.write_bytes(content)
        return read(path, "robot_bus")


@pytest.mark.parametrize("suffix", [".asc", ".trc", ".csv"])
@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_cut_text_logs_keep_every_frame_before_the_cut(suffix: str, data: st.DataObject) -> None:
    w = written(suffix)
    cut = data.draw(st.integers(w.body_start, len(w.content)), label="cut")
    got, stats = read_bytes_as(suffix, w.content[:cut])
    complete = sum(1 for end in w.frame_line_ends if end <= cut)
    assert_prefix(got, w.want[:complete], w.tolerance)
    partial = re.split(rb"\r\n|\r|\n", w.content[:cut])[-1]  # after the last line end
    assert stats.bad_lines == (1 if partial.strip() else 0)
    if partial.strip():
        assert stats.bad_line_samples[0][1] == CUT_LINE_REASON


def blf_containers(content: bytes) -> list[int]:
    """Offsets of the top-level objects (log containers) after the 144-byte header."""
    starts = []
    pos = 144
    while pos + 16 <= len(content):
        assert content[pos : pos + 4] == b"LOBJ"
        starts.append(pos)
        size = int.from_bytes(content[pos + 8 : pos + 12], "little")
        pos += size + size % 4  # objects are padded to 4 bytes
    return starts


def test_blf_fixture_has_many_containers() -> None:
    assert len(blf_containers(written(".blf").content)) > 5


@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_cut_blf_keeps_a_prefix_and_says_it_was_cut(data: st.DataObject) -> None:
    w = written(".blf")
    cut = data.draw(st.integers(w.body_start, len(w.content) - 1), label="cut")
    got, stats = read_bytes_as(".blf", w.content[:cut])
    assert_prefix(got, w.want[: len(got)], w.tolerance)
    assert stats.truncated and stats.error


def flipped(content: bytes, flips: list[tuple[int, int]]) -> bytes:
    out = bytearray(content)
    for offset, bit in flips:
        out[offset] ^= 1 << bit
    return bytes(out)


def flips_after(start: int, size: int) -> st.SearchStrategy[list[tuple[int, int]]]:
    return st.lists(
        st.tuples(st.integers(start, size - 1), st.integers(0, 7)), min_size=1, max_size=6
    )


@pytest.mark.parametrize("suffix", [".asc", ".trc", ".csv"])
@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_flipped_text_logs_keep_every_frame_before_the_damage(
    suffix: str, data: st.DataObject
) -> None:
    w = written(suffix)
    flips = data.draw(flips_after(w.body_start, len(w.content)), label="flips")
    first = min(offset for offset, _ in flips)
    line_start = w.content.rfind(b"\n", 0, first) + 1
    intact = sum(1 for end in w.frame_line_ends if end <= line_start)
    got, _ = read_bytes_as(suffix, flipped(w.content, flips))
    assert_prefix(got[:intact], w.want[:intact], w.tolerance)
    assert len(got) <= len(w.want) + len(flips)  # a flipped newline can split a line


@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_flipped_blf_keeps_every_container_before_the_damage(data: st.DataObject) -> None:
    w = written(".blf")
    flips = data.draw(flips_after(w.body_start, len(w.content)), label="flips")
    first = min(offset for offset, _ in flips)
    damaged = max(s for s in blf_containers(w.content) if s <= first)
    before, _ = read_bytes_as(".blf", w.content[:damaged])  # the containers before it
    got, _ = read_bytes_as(".blf", flipped(w.content, flips))
    assert_prefix(got[: len(before)], w.want[: len(before)], w.tolerance)


# ---------------------------------------------------------------- decoders
@given(st.integers(-(1 << 40), 1 << 40))
def test_decode_id_of_any_integer_stays_in_field_ranges(value: int) -> None:
    f = decode_id(value)
    assert 0 <= f.device_type < 32 and 0 <= f.manufacturer < 256
    assert 0 <= f.api_class < 64 and 0 <= f.api_index < 16 and 0 <= f.device_number < 64
    assert f.api_id == f.api_class << 4 | f.api_index
    expected_id = encode_id(
        f.device_type, f.manufacturer, f.api_class, f.api_index, f.device_number
    )
    assert expected_id == value & CAN_EFF_MASK


LAYOUT = load_spec().heartbeat_layouts[0]


@given(st.binary(max_size=70))
def test_decode_heartbeat_of_any_payload(data: bytes) -> None:
    try:
        hb = decode_heartbeat(data, LAYOUT)
    except HeartbeatError:
        assert len(data) != LAYOUT.length
        return
    assert encode_heartbeat(hb, LAYOUT) == data
    assert hb.mode in ("disabled", "autonomous", "teleop", "test")
    for f in LAYOUT.fields:
        assert 0 <= int(getattr(hb, f.name)) < 1 << f.length


@given(st.integers(0, CAN_EFF_MASK), st.binary(max_size=64))
def test_decode_error_frame_of_anything(error_class: int, data: bytes) -> None:
    info = decode_error_frame(error_class, data)
    assert isinstance(info.describe(), str)
    assert info.is_bus_off == bool(error_class & 0x40)
    if info.tx_errors is not None:
        assert len(data) >= 8 and 0 <= info.tx_errors < 256


REGISTRY = load_frame_specs()
SPECS: list[tuple[DeviceSpec, FrameSpec]] = [(d, f) for d in REGISTRY.devices for f in d.frames]


@given(st.sampled_from(SPECS), st.binary(max_size=64))
def test_every_frame_spec_decodes_any_payload(
    spec: tuple[DeviceSpec, FrameSpec], data: bytes
) -> None:
    device, frame = spec
    values = frame.decode(data)
    for value in values.values():
        assert isinstance(value, bool | int | float | str)
        if isinstance(value, float):
            assert math.isfinite(value)  # non-finite floats become "nan"/"inf" strings
    assert set(frame.decode_raw(data)) == set(values)
    same = REGISTRY.decode(
        device.device_type, device.manufacturer, frame.api_id, data, device.model
    )
    assert same == values


@given(st.integers(0, 31), st.integers(0, 255), st.integers(0, 1023), st.binary(max_size=64))
def test_registry_decodes_any_id(dtype: int, mfr: int, api: int, data: bytes) -> None:
    assert isinstance(REGISTRY.decode(dtype, mfr, api, data), dict)


# ---------------------------------------------------------------- the monitor
@st.composite
def frame_streams(draw: st.DrawFn) -> list[Frame]:
    n = draw(st.integers(1, 300))
    stamps = draw(timestamps(n))
    pool = draw(st.lists(st.integers(0, CAN_EFF_MASK), min_size=1, max_size=200))
    out = []
    for t in stamps:
        frame = draw(frames())
        frame.timestamp = t
        if not frame.is_error and frame.is_extended and draw(st.booleans()):
            frame.arbitration_id = draw(st.sampled_from(pool))  # repeats, like a robot
        out.append(frame)
    return out


def admitted_and_dropped(stream: list[Frame], cap: int) -> tuple[dict[str, int], dict[str, int]]:
    """What the per-bus id cap lets in (first come) and how many frames it turns away."""
    seen: dict[str, set[tuple[bool, int]]] = {}
    dropped: dict[str, int] = {}
    for f in stream:
        ids = seen.setdefault(f.bus, set())
        dropped.setdefault(f.bus, 0)
        if f.is_error:
            continue
        key = (f.is_extended, f.arbitration_id)
        if key not in ids:
            if len(ids) < cap:
                ids.add(key)
            else:
                dropped[f.bus] += 1
    return {b: len(s) for b, s in seen.items()}, dropped


SPEC = load_spec()


@settings(max_examples=40, deadline=None)
@given(frame_streams(), st.integers(1, 40), st.integers(1, 50))
def test_monitor_on_random_streams_keeps_its_caps(
    stream: list[Frame], cap: int, batch: int
) -> None:
    monitor = Monitor(SPEC, MonitorSettings(max_ids_per_bus=cap, max_devices=100_000))
    for i in range(0, len(stream), batch):
        monitor.process(stream[i : i + batch])
        for bus in {f.bus for f in stream[i : i + batch]}:
            monitor.advance(bus)
    kept, dropped = admitted_and_dropped(stream, cap)
    assert monitor.frames == len(stream)
    for name, bus in monitor.buses.items():
        assert len(bus.ids) + len(bus.std_ids) == kept[name] <= cap
        assert bus.ids_dropped == dropped[name]
        assert bus.backwards == backwards(f.timestamp for f in stream if f.bus == name)
        assert bus.now == max(f.timestamp for f in stream if f.bus == name)
    assert sum(b.frames for b in monitor.buses.values()) == len(stream)


def backwards(stamps: Iterable[float]) -> int:
    """Frames older than the newest one before them: counted, never fatal."""
    newest = -math.inf
    count = 0
    for t in stamps:
        if t < newest:
            count += 1
        newest = max(newest, t)
    return count


def test_monitor_memory_is_bounded_by_its_caps() -> None:
    """Garbage ids, time going back and jumping hours: once the caps are reached the
    state stops growing (counted in live objects: tracemalloc would make this slow)."""
    monitor = Monitor(SPEC, MonitorSettings(max_ids_per_bus=512, max_devices=1024))

    def garbage(n: int, seed: int) -> Iterator[list[Frame]]:
        x = seed
        t = 1_700_000_000.0
        for start in range(0, n, 1000):
            batch = []
            for i in range(start, start + 1000):
                x = (x * 6364136223846793005 + 1442695040888963407) % (1 << 64)
                t += 0.0002 if i % 5000 else (-3.0 if i % 10000 else 7200.0)
                batch.append(Frame(t, BUSES[x % 3], (x >> 20) & CAN_EFF_MASK, bytes(8)))
            yield batch

    def feed(n: int, seed: int) -> None:
        for batch in garbage(n, seed):
            monitor.process(batch)
            for bus in BUSES:
                monitor.advance(bus)

    feed(150_000, 1)  # reach the caps
    gc.collect()
    base = len(gc.get_objects())
    feed(300_000, 2)
    gc.collect()
    grown = len(gc.get_objects()) - base
    for bus in monitor.buses.values():
        assert len(bus.ids) + len(bus.std_ids) <= 512
        assert bus.ids_dropped > 0
    assert len(monitor.devices) <= 1024
    assert monitor.frames == 450_000
    # bounded histories (events, load windows) may still fill up a little; 300,000
    # more frames kept would be far more objects than this
    assert grown < 20_000, f"{grown} more live objects"
