"""The monitor's and the candump reader's batch fast paths against the plain ones.

- Monitor.process leaves plain 8-byte frames with 29-bit ids for a bulk count
  (busload.extended8_bits); every sum it keeps (load windows, bus and id totals) must
  equal frame by frame busload.frame_bits, whatever the batch sizes and mix.
- IdStats keeps counts of short intervals so the median checks need no sort; the
  counts must follow the ring, and median_side must agree with the median.
- CandumpLogReader parses a block of plain lines with numpy timestamps
  (_plain_block); it must give exactly the frames of the line loop.
"""

from __future__ import annotations

import random
import statistics
from collections import defaultdict
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from canwatch.candump import format_line
from canwatch.frame import Frame
from canwatch.monitor import busload
from canwatch.monitor.busload import BusLoadMeter, frame_bits
from canwatch.monitor.monitor import Monitor, MonitorSettings
from canwatch.monitor.state import median_side
from canwatch.pipeline import Pipeline
from canwatch.sources import readers
from canwatch.spec import load_spec


def mixed_frames(seed: int, count: int) -> list[Frame]:
    """Two buses; kept ids with repeating and new payloads, ids over a small cap,
    other lengths, standard ids, FD and remote frames, error frames; 2 s of time."""
    rng = random.Random(seed)
    pool = [rng.getrandbits(29) for _ in range(40)] + [0x01011840, 0x0205B8C1]
    out = []
    t = 1_700_000_000.0
    for _ in range(count):
        t += rng.choice((0.0001, 0.0004, 0.002))
        bus = rng.choice(("can0", "can1"))
        r = rng.random()
        if r < 0.55:
            arb = rng.choice(pool)
            data = rng.choice((bytes(8), b"\x55" * 8, rng.randbytes(8)))
            out.append(Frame(round(t, 6), bus, arb, data))
        elif r < 0.75:
            out.append(Frame(round(t, 6), bus, rng.getrandbits(29), rng.randbytes(8)))
        elif r < 0.85:
            n = rng.randrange(9)
            out.append(Frame(round(t, 6), bus, rng.choice(pool), rng.randbytes(n)))
        elif r < 0.9:
            out.append(Frame(round(t, 6), bus, rng.getrandbits(11), rng.randbytes(8), False))
        elif r < 0.94:
            out.append(Frame(round(t, 6), bus, rng.choice(pool), rng.randbytes(12), is_fd=True))
        elif r < 0.97:
            out.append(Frame(round(t, 6), bus, rng.choice(pool), b"", is_remote=True, dlc=8))
        elif r < 0.98:
            out.append(Frame(round(t, 6), bus, 0x80, bytes(8), is_error=True))
        else:  # 8 bytes under a DLC of 9..15 (len8_dlc)
            out.append(Frame(round(t, 6), bus, rng.choice(pool), rng.randbytes(8), dlc=12))
    return out


def expected_sums(
    frames: list[Frame], kept: dict[str, set[tuple[bool, int]]]
) -> tuple[dict[str, BusLoadMeter], dict[tuple[str, bool, int], int], dict[str, int]]:
    meters: dict[str, BusLoadMeter] = {}
    per_id: dict[tuple[str, bool, int], int] = defaultdict(int)
    per_bus: dict[str, int] = defaultdict(int)
    for f in frames:
        meter = meters.setdefault(f.bus, BusLoadMeter())
        meter.add_frame(f)
        if not f.is_error and (f.is_extended, f.arbitration_id) in kept[f.bus]:
            nominal, data = frame_bits(f)
            per_id[(f.bus, f.is_extended, f.arbitration_id)] += nominal + data
            per_bus[f.bus] += nominal + data
    return meters, per_id, per_bus


@pytest.mark.parametrize("batch", [1, 7, 64, 1024, 5000])
def test_bulk_bit_counts_equal_frame_by_frame(batch: int) -> None:
    frames = mixed_frames(5, 6000)
    busload.clear_memo()
    monitor = Monitor(load_spec(), MonitorSettings(max_ids_per_bus=60))
    pipeline = Pipeline(monitor)
    for start in range(0, len(frames), batch):
        pipeline.feed(frames[start : start + batch])
    kept = {
        name: {(s.is_extended, s.arbitration_id) for s in (*b.ids.values(), *b.std_ids.values())}
        for name, b in monitor.buses.items()
    }
    assert all(b.ids_dropped for b in monitor.buses.values())  # the cap was reached
    meters, per_id, per_bus = expected_sums(frames, kept)
    for name, bus in monitor.buses.items():
        assert not (bus.bulk_stats or bus.bulk_data or bus.drop_ids or bus.drop_data)
        meter = meters[name]
        assert list(bus.load.history) == list(meter.history)
        assert (bus.load.nominal_bits, bus.load.data_bits, bus.load.frames) == (
            meter.nominal_bits,
            meter.data_bits,
            meter.frames,
        )
        assert bus.total_bits == per_bus[name]
        for stats in (*bus.ids.values(), *bus.std_ids.values()):
            assert stats.total_bits == per_id[(name, stats.is_extended, stats.arbitration_id)]
            if stats.bits_dlc >= 0:  # the cache holds a true count
                f = Frame(0.0, name, stats.arbitration_id, stats.bits_data, stats.is_extended)
                f.dlc = stats.bits_dlc
                assert stats.bits == frame_bits(f)[0]


def test_short_interval_counts_follow_the_ring() -> None:
    # ids with spec periods (the demo robot) and 3,000 frames each: the ring turns
    from canwatch.sources.demo import DemoRobot

    frames = []
    for f in DemoRobot(3).frames(float("inf")):
        frames.append(f)
        if len(frames) >= 60_000:
            break
    monitor = Monitor(load_spec(), MonitorSettings(offline_after=0.05))
    Pipeline(monitor).feed_all(frames)
    checked = 0
    for bus in monitor.buses.values():
        for stats in bus.ids.values():
            iv = list(stats.intervals)
            assert stats.short_intervals == sum(3.0 * v <= 0.05 for v in iv)
            assert stats.fast_intervals == sum(v < stats.fast_limit for v in iv)
            checked += stats.expected_period is not None and len(iv) == len(stats.intervals)
    assert checked > 10


@settings(max_examples=500, deadline=None)
@given(
    st.lists(
        st.one_of(
            st.floats(0.0, 2.0, allow_nan=False),
            st.sampled_from([0.0, 0.1, 1 / 6, 0.16666666666666666, 0.5 / 3.0, 0.2, 0.3]),
        ),
        max_size=40,
    ),
    st.sampled_from([0.5, 0.3, 0.05, 1.0]),
)
def test_median_side_agrees_with_the_median(values: list[float], limit: float) -> None:
    median = statistics.median(values) if values else None
    # the monitor's two predicates: 3 x median <= offline_after, median < 0.6 x period
    short = median_side(len(values), sum(3.0 * v <= limit for v in values))
    if short is not None:
        assert median is not None and short == (3.0 * median <= limit)
    fast = median_side(len(values), sum(v < limit for v in values))
    if fast is not None:
        assert median is not None and fast == (median < limit)
    if len(values) % 2:
        assert short is not None and fast is not None  # odd: always decided


# ------------------------------------------------------------------ candump blocks
def _read(path: Path, fast: bool, monkeypatch: pytest.MonkeyPatch) -> list[Frame]:
    with monkeypatch.context() as m:
        if not fast:
            m.setattr(readers, "_plain_block", lambda *_: None)
        reader = readers.open_log(path)
        out = [f for batch in reader.batches() for f in batch]
        assert reader.stats.frames == len(out)
        return out


def _same(a: list[Frame], b: list[Frame]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert x == y and repr(x.timestamp) == repr(y.timestamp)


def test_plain_blocks_parse_as_the_line_loop(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    rng = random.Random(9)
    ids = [rng.getrandbits(29) for _ in range(30)]
    frames = []
    for i in range(6000):
        # timestamps whose 6 decimals round awkwardly, near the 2**53 us edge too
        t = rng.choice((1_773_502_200.0, 9_007_199_254.0, 1.0)) if i < 3000 else 1.7e9
        t += rng.randrange(10**6) / 1e6
        frames.append(
            Frame(round(t, 6), f"can{i % 3}", rng.choice(ids), rng.randbytes(rng.randrange(9)))
        )
    path = tmp_path / "plain.log"
    path.write_text("".join(format_line(f) for f in frames))
    taken = []
    plain_block = readers._plain_block

    def spy(*args: object) -> object:
        result = plain_block(*args)  # type: ignore[arg-type]
        taken.append(result is not None)
        return result

    monkeypatch.setattr(readers, "_plain_block", spy)
    fast = _read(path, True, monkeypatch)
    assert sum(taken) >= 2  # blocks after the first (new tokens there), at 1.7e9 s
    _same(fast, _read(path, False, monkeypatch))
    stamps = [format_line(f).split(")")[0][1:] for f in frames]
    assert [f.timestamp for f in fast] == [float(s) for s in stamps]


def test_odd_lines_fall_back_to_the_line_loop(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    lines = [f"(1700000000.{i:06d}) can0 01011840#{i % 256:02X}00\n" for i in range(3000)]
    lines[1500] = "(1700000000.5) can0 01011840#00\n"  # a short timestamp
    lines[2100] = "(1700000001.000000) can0 01011840##1AABB\n"  # FD
    lines[2500] = "(17000000x1.000000) can0 01011840#00\n"  # bad timestamp: a bad line
    lines[2900] = "(1700000001.000000) can0 01011840#R\n"  # remote
    path = tmp_path / "odd.log"
    path.write_text("".join(lines))
    _same(_read(path, True, monkeypatch), _read(path, False, monkeypatch))
    reader = readers.open_log(path)
    assert sum(len(b) for b in reader.batches()) == 2999
    assert reader.stats.bad_lines == 1 and reader.stats.bad_line_samples[0][0] == 2501
