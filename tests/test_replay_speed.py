"""A log replayed through the live path at any speed yields the analyze events exactly."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from canwatch.candump import format_line
from canwatch.frame import Frame
from canwatch.monitor.monitor import Monitor
from canwatch.pipeline import Pipeline
from canwatch.sources.readers import open_log
from canwatch.sources.replay import ReplaySource
from canwatch.spec import load_spec
from tests.scenario import HEARTBEAT, frc_id, heartbeat_payload, merged, periodic


def fault_log(path: Path) -> None:
    spark = frc_id(2, 5, 0x2E0, 12)
    frames = merged(
        periodic(spark, 0.0, 1.0, 0.010) + periodic(spark, 1.8, 3.0, 0.010),
        periodic(HEARTBEAT, 0.0, 1.5, 0.020, heartbeat_payload(enabled=True, match_time=90))
        + periodic(HEARTBEAT, 1.75, 3.0, 0.020, heartbeat_payload(enabled=True, match_time=89)),
        periodic(frc_id(8, 5, 0x060, 1), 0.005, 3.0, 0.020, bytes(8), bus="can1"),
        [Frame(2.2, "can1", 0x80, bytes(8), is_error=True)],
        [Frame(2.4, "can0", 0x00000000, b"")],
    )
    with path.open("w") as f:
        for frame in frames:
            frame.timestamp += 1_700_000_000.0
            f.write(format_line(frame))


def events_of(monitor: Monitor) -> list[tuple[str, float, str]]:
    return [(e.kind, round(e.t, 6), e.message) for e in monitor.events.sorted_by_time()]


def analyzed(path: Path) -> list[tuple[str, float, str]]:
    monitor = Monitor(load_spec())
    Pipeline(monitor).feed_all(open_log(path))
    return events_of(monitor)


async def replayed(path: Path, speed: float) -> list[tuple[str, float, str]]:
    monitor = Monitor(load_spec())
    source = ReplaySource(path, speed=speed)
    await asyncio.wait_for(source.run(Pipeline(monitor).feed), timeout=30)
    return events_of(monitor)


@pytest.mark.parametrize("speed", [0.0, 4.0, 20.0])
async def test_replay_speed_does_not_change_events(tmp_path: Path, speed: float) -> None:
    log = tmp_path / "faults.log"
    fault_log(log)
    expected = analyzed(log)
    kinds = [k for k, _, _ in expected]
    for kind in (
        "device_offline",
        "device_online",
        "heartbeat_lost",
        "heartbeat_restored",
        "bus_error",
        "broadcast",
    ):
        assert kind in kinds
    assert await replayed(log, speed) == expected
