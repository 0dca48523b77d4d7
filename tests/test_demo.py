"""The demo robot: determinism, schedule, payload layouts and the documented faults.

One full match cycle (plus the start of the next) is generated once per module and
summarised; the individual tests look at the summary.
"""

from __future__ import annotations

import asyncio
import datetime as dt
import re
import statistics
import time
from collections import defaultdict
from dataclasses import dataclass, field
from itertools import groupby, pairwise
from pathlib import Path

import pytest

from canwatch.decode.can_id import decode_id
from canwatch.decode.errors import decode_error_frame
from canwatch.decode.heartbeat import Heartbeat, decode_heartbeat, heartbeat_utc
from canwatch.decode.signals import FrameSpec, parse_device_spec
from canwatch.frame import Frame
from canwatch.sources.base import SourceStatus
from canwatch.sources.demo import (
    CYCLE_S,
    DEFAULT_START_TIME,
    DEMO_DEVICES,
    DEMO_FAULTS,
    MATCH_PHASES,
    DemoFault,
    DemoRobot,
    DemoSource,
    write_demo_log,
)
from canwatch.sources.demo import robot as demo_robot
from canwatch.spec import load_spec

T0 = DEFAULT_START_TIME
LAYOUT = load_spec().heartbeat_layouts[0]
HB = 0x01011840
PDH_STATUS4 = 0x08051901  # REV PDH 1, api 0x064
SPARK_STATUS0 = 0x0205B800  # + device number
SPARK_STATUS1 = 0x0205B840
SLACK = 0.0015  # timestamps may lag their grid by CAN arbitration (about 1 ms at most)

# Frames with public layouts, written out literally (not derived from DEMO_DEVICES) so a
# change to the robot's device list shows up here: (bus, id) -> period s.
EXPECTED_CAN_S0 = {
    HB: 0.020,
    0x01011880: 1.0,  # NI 0x062
    0x08051801: 0.020,
    0x08051841: 0.020,
    0x08051881: 0.020,
    0x080518C1: 0.020,
    PDH_STATUS4: 0.020,
    0x09051801: 0.020,
    0x09051841: 0.050,  # Pneumatic Hub 1
    0x070E07C5: 0.020,
    0x070E0785: 0.020,
    0x070E0185: 0.100,  # Canandmag 5
}
for _n in (1, 2, 3, 4, 11, 12):
    EXPECTED_CAN_S0 |= {
        0x0205B800 + _n: 0.010,
        0x0205B840 + _n: 0.250,
        0x0205B880 + _n: 0.020,
        0x02051800 + _n: 1.0,
        0x0205BC00 + _n: 2.0,
    }


# can_s1: the CTRE devices' stand-in frames (api ids invented, see the demo's standins/),
# also written out literally: (id) -> period s.
EXPECTED_CAN_S1 = {HB: 0.020}
for _n in (21, 22, 23, 24):  # Talon FX, api 0x160-0x164
    EXPECTED_CAN_S1 |= {
        0x02045800 + _n: 0.010,
        0x02045840 + _n: 0.010,
        0x02045880 + _n: 0.020,
        0x020458C0 + _n: 0.050,
        0x02045900 + _n: 0.250,
    }
EXPECTED_CAN_S1 |= {  # Pigeon 2 30, api 0x1A0-0x1A4
    0x0404681E: 0.010,
    0x0404685E: 0.010,
    0x0404689E: 0.050,
    0x040468DE: 0.100,
    0x0404691E: 0.250,
}
for _n in (31, 32, 33, 34):  # CANcoder, api 0x1C0-0x1C3
    EXPECTED_CAN_S1 |= {
        0x07047000 + _n: 0.010,
        0x07047040 + _n: 0.050,
        0x07047080 + _n: 0.100,
        0x070470C0 + _n: 0.250,
    }

EXPECTED_DEVICES = {
    "can_s0": {
        (1, 1, 0),
        (8, 5, 1),
        (9, 5, 1),
        (7, 14, 5),
        *((2, 5, n) for n in (1, 2, 3, 4, 11, 12)),
    },
    "can_s1": {
        (1, 1, 0),
        (4, 4, 30),
        *((2, 4, n) for n in (21, 22, 23, 24)),
        *((7, 4, n) for n in (31, 32, 33, 34)),
    },
}


def fault(name: str) -> DemoFault:
    return next(f for f in DEMO_FAULTS if f.name == name)


@dataclass
class Summary:
    duration: float
    count: int = 0
    ordered: bool = True
    per_bus: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    heartbeats: dict[str, list[tuple[float, bytes]]] = field(
        default_factory=lambda: defaultdict(list)
    )
    spark12: list[tuple[float, int, bytes]] = field(default_factory=list)
    spark11: list[float] = field(default_factory=list)
    errors: list[tuple[float, Frame]] = field(default_factory=list)
    pdh_volts: list[tuple[float, bytes]] = field(default_factory=list)
    spark1_status0: list[tuple[float, bytes]] = field(default_factory=list)


@pytest.fixture(scope="module")
def cycle() -> Summary:
    """One pass over a full cycle and 6 s of the next, keeping what the tests need."""
    summary = Summary(duration=CYCLE_S + 6.0)
    last = -1.0
    for f in DemoRobot().frames(summary.duration):
        summary.count += 1
        if f.timestamp < last:
            summary.ordered = False
        last = f.timestamp
        t = f.timestamp - T0
        summary.per_bus[f.bus] += 1
        aid = f.arbitration_id
        if f.is_error:
            summary.errors.append((t, f))
        elif aid == HB:
            summary.heartbeats[f.bus].append((t, f.data))
        elif aid == PDH_STATUS4:
            summary.pdh_volts.append((t, f.data))
        elif aid >> 16 == 0x0205 and aid & 0x3F == 12:
            summary.spark12.append((t, aid, f.data))
        elif aid >> 16 == 0x0205 and aid & 0x3F == 11:
            summary.spark11.append(t)
        elif aid == SPARK_STATUS0 + 1:
            summary.spark1_status0.append((t, f.data))
    return summary


def decoded(summary: Summary, bus: str) -> list[tuple[float, Heartbeat]]:
    return [(t, decode_heartbeat(d, LAYOUT)) for t, d in summary.heartbeats[bus]]


# ------------------------------------------------------------------ determinism, order


def test_same_seed_same_frames_and_prefix_stable() -> None:
    a = list(DemoRobot(seed=1).frames(3.0))
    robot = DemoRobot(seed=1)
    assert list(robot.frames(3.0)) == a
    assert list(robot.frames(3.0)) == a  # each call starts afresh
    shorter = list(DemoRobot(seed=1).frames(1.5))
    assert shorter == a[: len(shorter)]
    other = list(DemoRobot(seed=2).frames(3.0))
    assert [f.data for f in other] != [f.data for f in a]


def test_timestamps_non_decreasing_and_inside_duration(cycle: Summary) -> None:
    assert cycle.ordered
    assert cycle.count > 0
    start = list(DemoRobot().frames(0.5))
    assert start[0].timestamp >= T0
    assert all(T0 <= f.timestamp < T0 + 0.5 for f in start)


def test_short_and_empty_durations() -> None:
    assert list(DemoRobot().frames(0.0)) == []
    tiny = list(DemoRobot().frames(0.005))
    assert {f.arbitration_id for f in tiny} >= {HB}
    with pytest.raises(ValueError):
        DemoRobot().frames(-1.0)


def test_custom_start_time_shifts_timestamps_only() -> None:
    a = list(DemoRobot(start_time=1_000_000.0).frames(0.5))
    b = list(DemoRobot().frames(0.5))
    assert [f.timestamp - 1_000_000.0 for f in a] == pytest.approx(
        [f.timestamp - T0 for f in b], abs=1e-6
    )
    assert [f.arbitration_id for f in a] == [f.arbitration_id for f in b]


# ----------------------------------------------------------------- streams and periods


def test_expected_streams_with_expected_periods() -> None:
    times: dict[tuple[str, int], list[float]] = defaultdict(list)
    for f in DemoRobot().frames(12.5):
        assert not f.is_error
        times[(f.bus, f.arbitration_id)].append(f.timestamp)
    expected = {("can_s0", i): p for i, p in EXPECTED_CAN_S0.items()}
    expected |= {("can_s1", i): p for i, p in EXPECTED_CAN_S1.items()}
    assert set(times) == set(expected)
    for key, period in expected.items():
        ts = times[key]
        median = statistics.median(b - a for a, b in pairwise(ts))
        assert median == pytest.approx(period, abs=SLACK), f"{key[0]} {key[1]:08X}"


def test_device_list_matches_the_brief() -> None:
    by_bus = defaultdict(set)
    for d in DEMO_DEVICES:
        by_bus[d.bus].add((d.device_type, d.manufacturer, d.device_number))
    assert by_bus["can_s0"] == EXPECTED_DEVICES["can_s0"]
    assert by_bus["can_s1"] == EXPECTED_DEVICES["can_s1"]
    # ... and the devices that actually talk are those, not only the table's entries.
    on_wire = defaultdict(set)
    for f in DemoRobot().frames(2.5):
        fields = decode_id(f.arbitration_id)
        on_wire[f.bus].add((fields.device_type, fields.manufacturer, fields.device_number))
    assert on_wire == EXPECTED_DEVICES


def test_bus_load_is_realistic(cycle: Summary) -> None:
    # Whole frames at 1 Mbit/s: 131 bits for 8 data bytes before stuffing, up to ~155.
    for bus, (lo, hi) in {"can_s0": (1200, 1700), "can_s1": (1700, 2200)}.items():
        fps = cycle.per_bus[bus] / cycle.duration
        assert lo < fps < hi, (bus, fps)
        assert fps * 155 / 1e6 < 0.6  # far from saturation even with worst-case stuffing


# --------------------------------------------------------------------------- heartbeat


@pytest.mark.parametrize("bus", ["can_s0", "can_s1"])
def test_heartbeat_follows_the_match_cycle(cycle: Summary, bus: str) -> None:
    hbs = decoded(cycle, bus)
    first_match = [(t, hb) for t, hb in hbs if t < CYCLE_S]
    modes = [mode for mode, _ in groupby(hb.mode for _, hb in first_match)]
    assert modes == ["disabled", "autonomous", "disabled", "teleop", "disabled"]
    for t, hb in hbs:
        assert (hb.tournament_type, hb.replay_number, hb.red_alliance) == (2, 1, True)
        assert hb.match_number == (42 if t < CYCLE_S else 43)
        assert not hb.test
    auto = [hb for _, hb in first_match if hb.mode == "autonomous"]
    teleop = [hb for _, hb in first_match if hb.mode == "teleop"]
    assert [k for k, _ in groupby(hb.match_time for hb in auto)] == list(range(15, -1, -1))
    assert [k for k, _ in groupby(hb.match_time for hb in teleop)] == list(range(135, -1, -1))
    assert {hb.match_time for t, hb in first_match if t < 8.0} == {255}
    # Phase boundaries fall on heartbeats: autonomous starts at 8 s, teleop at 25 s.
    first_auto = next(t for t, hb in hbs if hb.mode == "autonomous")
    first_teleop = next(t for t, hb in hbs if hb.mode == "teleop")
    assert first_auto == pytest.approx(8.0, abs=SLACK)
    assert first_teleop == pytest.approx(25.0, abs=SLACK)


@pytest.mark.parametrize("bus", ["can_s0", "can_s1"])
def test_watchdog_off_on_the_first_frame_of_each_enable(cycle: Summary, bus: str) -> None:
    hbs = [hb for _, hb in decoded(cycle, bus)]
    runs = [list(group) for enabled, group in groupby(hbs, key=lambda hb: hb.enabled) if enabled]
    assert len(runs) == 2  # autonomous, teleop
    for run in runs:
        assert not run[0].watchdog
        assert all(hb.watchdog for hb in run[1:])
    assert not any(hb.watchdog for hb in hbs if not hb.enabled)


def test_heartbeat_clock_follows_log_time(cycle: Summary) -> None:
    hbs = decoded(cycle, "can_s0")
    assert hbs[0][1].year == (2026 - 1900) % 64
    assert hbs[0][1].month == 2  # 0-based: March
    assert heartbeat_utc(hbs[0][1], 2026) == dt.datetime(2026, 3, 14, 15, 30, 0, tzinfo=dt.UTC)
    _t, hb = next((t, hb) for t, hb in hbs if t >= 100.5)
    assert heartbeat_utc(hb, 2026) == dt.datetime(2026, 3, 14, 15, 31, 40, tzinfo=dt.UTC)


# ------------------------------------------------------------------------------ faults


def test_faults_start_after_20s_and_sit_in_teleop() -> None:
    teleop = next(p for p in MATCH_PHASES if p.name == "teleop")
    assert {f.name for f in DEMO_FAULTS} == {
        "spark12_silent",
        "heartbeat_gap",
        "can_s1_bus_errors",
        "battery_brownout",
        "spark11_reboot",
    }
    for f in DEMO_FAULTS:
        assert 20.0 <= f.start_s < f.end_s <= CYCLE_S
        assert teleop.start_s <= f.start_s and f.end_s <= teleop.end_s
    windows = fault("spark12_silent").windows(400.0)
    assert windows == [(60.0, 61.5), (230.0, 231.5)]


def test_first_20s_are_clean() -> None:
    hb: dict[str, list[float]] = defaultdict(list)
    spark12: list[float] = []
    for f in DemoRobot().frames(20.0):
        assert not f.is_error
        if f.arbitration_id == HB:
            hb[f.bus].append(f.timestamp)
        elif f.arbitration_id == SPARK_STATUS0 + 12:
            spark12.append(f.timestamp)
    for ts in (*hb.values(), spark12):
        assert max(b - a for a, b in pairwise(ts)) < 0.020 + SLACK


def test_spark12_goes_silent_for_the_documented_window(cycle: Summary) -> None:
    f = fault("spark12_silent")
    assert f.end_s - f.start_s == pytest.approx(1.5)
    times = [t for t, _, _ in cycle.spark12]
    inside = [t for t in times if f.start_s + SLACK < t < f.end_s]
    assert inside == []
    before = max(t for t in times if t <= f.start_s + SLACK)
    after = min(t for t in times if t >= f.end_s)
    assert f.start_s - before < 0.010 + SLACK  # status 0 runs right up to the window
    assert after - f.end_s < 0.010 + SLACK
    assert set(f.arbitration_ids) == {aid for _, aid, _ in cycle.spark12}
    # Only SPARK 12 is unplugged: SPARK 11 keeps talking through the window.
    assert sum(1 for t in cycle.spark11 if f.start_s < t < f.end_s) > 100
    # Its status 1 shows a sticky CAN fault (sticky faults byte 3, bit 3) afterwards only.
    status1 = [(t, d) for t, aid, d in cycle.spark12 if aid == SPARK_STATUS1 + 12]
    assert all(d[3] & 0x08 == 0 for t, d in status1 if t < f.start_s)
    assert all(d[3] & 0x08 for t, d in status1 if f.end_s < t < CYCLE_S)
    assert all(d[3] == 0 for t, d in status1 if t > CYCLE_S)  # cleared for the next match


def test_heartbeat_gap_on_can_s0_only(cycle: Summary) -> None:
    f = fault("heartbeat_gap")
    s0 = [t for t, _ in cycle.heartbeats["can_s0"]]
    gaps = [(b - a, a) for a, b in pairwise(s0)]
    longest, at = max(gaps)
    assert longest == pytest.approx(f.end_s - f.start_s, abs=SLACK)
    assert at == pytest.approx(f.start_s, abs=SLACK)
    assert not any(f.start_s + SLACK < t < f.end_s for t in s0)
    others = [g for g, a in gaps if abs(a - f.start_s) > SLACK]
    assert max(others) < 0.020 + SLACK
    # can_s1 keeps its heartbeat; only the error burst (bus busy with retransmissions)
    # delays one by up to its few milliseconds.
    errors = fault("can_s1_bus_errors")
    busy = errors.end_s - errors.start_s
    s1 = [t for t, _ in cycle.heartbeats["can_s1"]]
    for a, b in pairwise(s1):
        near_burst = errors.start_s - 0.020 <= a <= errors.end_s
        assert b - a < 0.020 + SLACK + (busy if near_burst else 0.0)


def test_error_frames_on_can_s1(cycle: Summary) -> None:
    f = fault("can_s1_bus_errors")
    first = [(t, e) for t, e in cycle.errors if t < CYCLE_S]
    assert len(first) == 4
    assert {e.bus for _, e in cycle.errors} == {"can_s1"}
    assert all(f.start_s <= t <= f.end_s for t, _ in first)
    # Class bits: 0x80 bus error three times, then 0x04 controller; 0x200 = TEC/REC valid.
    assert [e.arbitration_id & 0xFF for _, e in first] == [0x80, 0x80, 0x80, 0x04]
    assert all(e.arbitration_id & 0x200 for _, e in first)
    assert set(f.arbitration_ids) == {e.arbitration_id for _, e in first}
    assert all(len(e.data) == 8 and e.is_error for _, e in first)
    decoded_errors = [decode_error_frame(e.arbitration_id, e.data) for _, e in first]
    tec = [d.tx_errors for d in decoded_errors]
    assert tec == [32, 64, 96, 96]
    assert first[-1][1].data[1] in (0x04, 0x08)  # rx / tx warning
    assert decoded_errors[-1].controller == ("tx_warning",)
    assert len([e for t, e in cycle.errors if t >= CYCLE_S]) == 0  # next burst at 290 s


# ------------------------------------------------------------------------------ payloads


def test_pdh_bus_voltage_is_plausible_and_sags_when_enabled(cycle: Summary) -> None:
    # PDH status 4: bus volts, 12 bits at bit 0 of the LE bitstream, x 0.0078125 V.
    volts = [(t, ((d[1] & 0x0F) << 8 | d[0]) * 0.0078125) for t, d in cycle.pdh_volts]
    assert len(volts) > 8000
    dip = fault("battery_brownout")
    outside = [v for t, v in volts if not dip.start_s <= t < dip.end_s]
    assert all(11.0 <= v <= 13.0 for v in outside), min(outside)
    inside = [v for t, v in volts if dip.start_s <= t < dip.end_s]
    assert inside and all(6.0 <= v <= 6.2 for v in inside)  # the scheduled brownout
    prematch = statistics.mean(v for t, v in volts if t < 8.0)
    teleop = [v for t, v in volts if 25.0 <= t < 160.0]
    assert 12.2 < prematch < 12.8
    assert statistics.mean(teleop) < prematch - 0.1
    assert min(teleop) < prematch - 0.5


def test_spark_status0_fields_are_plausible(cycle: Summary) -> None:
    for t, d in cycle.spark1_status0:
        v = int.from_bytes(d, "little")
        duty = ((v & 0xFFFF) ^ 0x8000) - 0x8000  # int16 at bit 0
        volts = (v >> 16 & 0xFFF) * 0.0073260
        amps = (v >> 28 & 0xFFF) * 0.0366300
        temp = v >> 40 & 0xFF
        assert -1.0 <= duty * 3.0824e-5 <= 1.0
        dip = fault("battery_brownout")
        if dip.start_s - 0.02 <= t < dip.end_s + 0.02:  # the scheduled brownout
            assert 5.9 < volts < 6.3 or 10.5 < volts < 13.2
        else:
            assert 10.5 < volts < 13.2
        assert 0.0 <= amps < 60.0
        assert 15 <= temp <= 90
        if t < 8.0:
            assert duty == 0  # disabled: no output


def le_field(start: int, length: int, kind: str = "uint", size: int = 8) -> FrameSpec:
    """A frame spec with one little-endian field ``x``: what the demo's old ``pack_le``
    packed by hand, now laid out as data and packed by the spec encoder."""
    frame = {
        "name": "f",
        "api_class": 0,
        "api_index": 1,
        "length": size,
        "period_ms": None,
        "enabled_by_default": None,
        "periodic": False,
        "signals": [
            {
                "name": "x",
                "start": start,
                "length": length,
                "byte_order": "little_endian",
                "type": kind,
            }
        ],
    }
    doc = {"source": "test", "revision": "1", "device_type": 10, "manufacturer": 8}
    return parse_device_spec({**doc, "model": "LE field", "frames": [frame]}, "test").frames[0]


def test_le_layout_through_the_spec_encoder() -> None:
    assert le_field(0, 10).encode({"x": 0x3FF}, 2) == b"\xff\x03"
    # A field straddling bytes: 10 bits at bit 10 -> d[1] bits 2-7, d[2] bits 0-3.
    assert le_field(10, 10).encode({"x": 0x3FF}, 3) == bytes((0x00, 0xFC, 0x0F))
    assert le_field(0, 16, "int").encode({"x": -1}, 2) == b"\xff\xff"
    with pytest.raises(ValueError):
        le_field(0, 4).encode({"x": 16}, 2)
    with pytest.raises(OverflowError):  # the field runs past the payload's one byte
        le_field(4, 8).encode({"x": 0xFF}, 1)


# ---------------------------------------------------------------------- log and source

LINE = re.compile(r"^\((\d+\.\d{6})\) (\S+) ([0-9A-F]{8}|[0-9A-F]{3})#([0-9A-F]*)$")


def test_write_demo_log_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "demo.log"
    count = write_demo_log(path, 3.0, seed=1)
    frames = list(DemoRobot(seed=1).frames(3.0))
    lines = path.read_text(encoding="ascii").splitlines()
    assert count == len(lines) == len(frames)
    for line, f in zip(lines, frames, strict=True):
        m = LINE.match(line)
        assert m is not None, line
        ts, bus, ident, data = m.groups()
        assert float(ts) == pytest.approx(f.timestamp, abs=1e-6)
        assert (bus, int(ident, 16), bytes.fromhex(data)) == (f.bus, f.arbitration_id, f.data)


async def test_demo_source_yields_live_frames_and_cancels() -> None:
    source = DemoSource(speed=1.0)
    assert (source.kind, source.name) == ("demo", "demo")
    got: list[Frame] = []
    started = time.time()
    task = asyncio.create_task(source.run(got.extend))
    await asyncio.sleep(0.4)
    assert source.status is SourceStatus.ACTIVE
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await asyncio.wait_for(task, timeout=2.0)
    assert len(got) > 300  # ~3,300 frames/s of log time
    assert {f.bus for f in got} == {"can_s0", "can_s1"}
    assert abs(got[0].timestamp - started) < 1.0  # real clock, not the fixed epoch
    assert got[-1].timestamp <= time.time() + 0.05  # never ahead of the wall clock
    assert all(a.timestamp <= b.timestamp for a, b in pairwise(got))
    hb = decode_heartbeat(next(f.data for f in got if f.arbitration_id == HB), LAYOUT)
    assert heartbeat_utc(hb, dt.datetime.now(dt.UTC).year) is not None


class _SteppedClock:
    """The demo source's clock, 20 ms further at each reading: its pacing without the
    machine's load (side by side on the real clock, a starved 2-core machine let the
    5x source fall behind, 2.6x instead of 5x)."""

    def __init__(self) -> None:
        self.readings = 0

    def monotonic(self) -> float:
        self.readings += 1
        return 1000.0 + 0.02 * self.readings

    def time(self) -> float:
        return 1_739_380_000.0


async def _log_span(monkeypatch: pytest.MonkeyPatch, speed: float, readings: int) -> float:
    """Log seconds a demo source at ``speed`` delivers over ``readings`` clock steps."""
    clock = _SteppedClock()
    monkeypatch.setattr(demo_robot, "time", clock)
    got: list[Frame] = []
    task = asyncio.create_task(DemoSource(speed=speed, tick_s=0.001).run(got.extend))
    while clock.readings < readings and not task.done():
        await asyncio.sleep(0.001)
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await task
    return got[-1].timestamp - got[0].timestamp


async def test_demo_source_speed_scales_log_time(monkeypatch: pytest.MonkeyPatch) -> None:
    """Speed 5 against speed 1 over the same 40 steps of its clock (0.8 s at speed 1):
    five times the log time (no wall-clock bound, no race with the machine's load)."""
    span_real = await _log_span(monkeypatch, 1.0, 40)
    span_fast = await _log_span(monkeypatch, 5.0, 40)
    assert span_real > 0.5
    assert 4.5 * span_real < span_fast < 5.5 * span_real  # 5x


def test_demo_source_rejects_bad_speed() -> None:
    with pytest.raises(ValueError):
        DemoSource(speed=0.0)


def test_health_faults_tell_their_story() -> None:
    """One demo match through the monitor: the brownout, SPARK 11's reboot while enabled
    (lost power, rebooted) and SPARK 12's CAN dropout (kept power), each once, and the
    match report's verdict counts them."""
    from canwatch.match_report import match_reports
    from canwatch.monitor.monitor import Monitor
    from canwatch.pipeline import Pipeline
    from canwatch.spec import load_spec

    monitor = Monitor(load_spec())
    Pipeline(monitor).feed_all(DemoRobot().frames(CYCLE_S - 5.0))
    events = monitor.events.sorted_by_time()
    t0 = min(b.first_t for b in monitor.buses.values() if b.first_t is not None)
    [brownout] = [e for e in events if e.kind == "brownout"]
    assert brownout.severity == "critical"
    assert brownout.fields["min_voltage"] == pytest.approx(6.1, abs=0.05)
    assert brownout.t - t0 == pytest.approx(fault("battery_brownout").start_s, abs=0.03)
    [reset] = [e for e in events if e.kind == "device_reset"]
    assert reset.severity == "critical" and reset.device is not None
    assert reset.device.device_number == 11
    offline = {e.device.device_number: e for e in events if e.kind == "device_offline" and e.device}
    assert offline[11].fields["cause"] == "lost_power"
    assert offline[12].fields["cause"] == "lost_can"
    [sticky] = [e for e in events if e.kind == "sticky_fault"]
    assert sticky.fields["faults"] == ["CAN fault"]
    [q42] = match_reports(monitor)
    assert q42["name"] == "Q42 replay 1"
    kinds = [p["kinds"] for p in q42["problems"]]
    assert ["device_offline", "device_reset"] in kinds and ["brownout"] in kinds
    assert q42["min_voltage"] == pytest.approx(6.1, abs=0.05)
