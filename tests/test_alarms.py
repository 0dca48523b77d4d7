"""Alarm scenarios on log time; expected events are computed here from the scenario."""

from __future__ import annotations

import pytest

from canwatch.frame import Frame
from canwatch.monitor.monitor import Monitor, MonitorSettings
from canwatch.pipeline import Pipeline
from canwatch.spec import load_spec
from tests.scenario import HEARTBEAT, frc_id, heartbeat_payload, merged, periodic

SPARK_12 = frc_id(2, 5, 0x2E0, 12)  # SPARK status 0, device 12


def run(frames: list[Frame], batch: int = 1024, **settings: object) -> Monitor:
    monitor = Monitor(load_spec(), MonitorSettings(**settings))  # type: ignore[arg-type]
    pipeline = Pipeline(monitor)
    for i in range(0, len(frames), batch):
        pipeline.feed(frames[i : i + batch])
    return monitor


def kinds(monitor: Monitor) -> list[tuple[str, float]]:
    return [(e.kind, round(e.t, 6)) for e in monitor.events.sorted_by_time()]


def teleop_heartbeats(start: float, stop: float, bus: str = "can0") -> list[Frame]:
    return periodic(
        HEARTBEAT, start, stop, 0.020, heartbeat_payload(enabled=True, match_time=45), bus
    )


def test_heartbeat_gap_is_lost_then_restored() -> None:
    before = teleop_heartbeats(0.0, 1.0)  # last one at 0.98
    after = teleop_heartbeats(1.3, 2.0)
    monitor = run(before + after)
    events = [(k, t) for k, t in kinds(monitor) if k.startswith("heartbeat")]
    assert events == [("heartbeat_lost", 0.98 + 0.100), ("heartbeat_restored", 1.3)]
    lost = next(e for e in monitor.events.events if e.kind == "heartbeat_lost")
    assert lost.severity == "critical"
    assert lost.match is not None and lost.match.mode == "teleop" and lost.match.match_number == 42
    assert "Q42 teleop, T-45 s" in lost.message
    assert not monitor.alarms.alarms  # restored: nothing active


def test_heartbeat_gap_of_90_ms_is_fine() -> None:
    monitor = run(teleop_heartbeats(0.0, 1.0) + teleop_heartbeats(1.07, 2.0))  # 0.98 -> 1.07
    assert not [k for k, _ in kinds(monitor) if k.startswith("heartbeat")]


def test_heartbeat_stopping_at_the_end_of_the_log_is_an_alarm_only_if_time_goes_on() -> None:
    hb = teleop_heartbeats(0.0, 1.0)
    spark = periodic(SPARK_12, 0.0, 1.5, 0.010)  # bus time goes on past the last heartbeat
    monitor = run(merged(hb, spark))
    assert ("heartbeat_lost", 1.08) in kinds(monitor)
    assert "heartbeat_lost:robot" in monitor.alarms
    quiet = run(hb)  # the log simply ends: no outage
    assert "heartbeat_lost" not in [k for k, _ in kinds(quiet)]


def test_device_dropout_offline_and_online_with_outage() -> None:
    spark = periodic(SPARK_12, 0.0, 2.0, 0.010) + periodic(SPARK_12, 3.5, 5.0, 0.010)
    hb = teleop_heartbeats(0.0, 5.0)
    monitor = run(merged(spark, hb))
    last = 1.99
    offline = [e for e in monitor.events.events if e.kind == "device_offline"]
    online = [e for e in monitor.events.events if e.kind == "device_online"]
    assert len(offline) == 1 and len(online) == 1
    assert offline[0].t == pytest.approx(last + 0.5)
    assert offline[0].severity == "critical"
    assert offline[0].device is not None and offline[0].device.device_number == 12
    assert online[0].t == pytest.approx(3.5)
    assert online[0].fields["outage_ms"] == pytest.approx((3.5 - last) * 1000, abs=0.1)
    device = monitor.devices["can0/2/5/12"]
    assert device.outages == 1 and device.longest_outage == pytest.approx(3.5 - last)
    assert "SPARK MAX/Flex #12 offline" in offline[0].message and "Q42 teleop" in offline[0].message


def test_slow_device_is_not_offline_between_frames() -> None:
    # a status frame once a second (0x098, the PDH's version, is an answer, not a status:
    # it would set no threshold at all)
    slow = periodic(frc_id(8, 5, 0x064, 1), 0.0, 10.0, 1.0)
    hb = teleop_heartbeats(0.0, 10.0)
    monitor = run(merged(slow, hb))
    assert "device_offline" not in [k for k, _ in kinds(monitor)]
    assert monitor.devices["can0/8/5/1"].threshold == pytest.approx(3.0)


def test_offline_after_option_raises_the_threshold() -> None:
    spark = periodic(SPARK_12, 0.0, 2.0, 0.010) + periodic(SPARK_12, 2.79, 3.0, 0.010)
    hb = teleop_heartbeats(0.0, 3.0)
    assert "device_offline" in [k for k, _ in kinds(run(merged(spark, hb)))]
    assert "device_offline" not in [k for k, _ in kinds(run(merged(spark, hb), offline_after=1.0))]


def test_broadcasts_are_named_with_severity() -> None:
    frames = [
        Frame(0.5, "can0", 0x00000000, b""),
        Frame(0.6, "can0", 0x00000080, b""),
        Frame(0.7, "can0", 0x000002C0, b""),
    ]
    monitor = run(frames)
    got = [(e.kind, e.severity, e.fields["broadcast"]) for e in monitor.events.sorted_by_time()]
    # index = id >> 6 & 0xF: 0 Disable, 2 System Reset, 11 reserved
    assert got == [
        ("broadcast", "critical", "Disable"),
        ("broadcast", "info", "System Reset"),
        ("broadcast", "info", "Reserved (11)"),
    ]
    assert not monitor.devices  # type 0 is not a device


def test_vendor_broadcast_is_not_a_global_broadcast() -> None:
    monitor = run([Frame(0.1, "can0", 0x000E0000, bytes(8))])
    assert not monitor.events.events and not monitor.devices


def test_nonconforming_ids_once_per_id() -> None:
    reserved_mfr = frc_id(2, 77, 0x2E0, 3)
    reserved_type = frc_id(20, 5, 0x001, 3)
    frames = merged(periodic(reserved_mfr, 0, 1, 0.1), periodic(reserved_type, 0.05, 1, 0.1))
    monitor = run(frames)
    events = [e for e in monitor.events.events if e.kind == "nonconforming_id"]
    assert sorted(e.fields["arbitration_id"] for e in events) == sorted(
        [reserved_mfr, reserved_type]
    )
    assert all(e.severity == "warning" for e in events)
    assert "reserved manufacturer 77" in " ".join(e.message for e in events)


def test_error_frames_bus_off_and_folding() -> None:
    err = [Frame(1.0 + i * 0.1, "can0", 0x80, bytes(8), is_error=True) for i in range(5)]
    bus_off = Frame(2.0, "can0", 0x40, bytes(8), is_error=True)
    ctrl = Frame(3.0, "can0", 0x04, bytes([0, 0x04, 0, 0, 0, 0, 0, 0]), is_error=True)
    recovered = Frame(4.0, "can0", SPARK_12, bytes(8))
    monitor = run([*err, bus_off, ctrl, recovered])
    bus_errors = [e for e in monitor.events.sorted_by_time() if e.kind == "bus_error"]
    assert bus_errors[0].fields["count"] == 5  # five identical within 1 s -> one event
    assert bus_errors[0].severity == "warning"
    assert [e.kind for e in monitor.events.sorted_by_time() if e.kind.startswith("bus_o")] == [
        "bus_off"
    ]
    assert bus_errors[1].fields["controller"] == ["rx_warning"]
    assert monitor.buses["can0"].errors == {
        "bus_error": 5,
        "bus_off": 1,
        "controller": 1,
        "other": 0,
    }
    assert monitor.error_frames == 7 and monitor.buses["can0"].error_frames == 7
    assert "bus_off:can0" not in monitor.alarms  # traffic resumed
    assert "bus_recovered" in [e.kind for e in monitor.events.events]


def test_doubled_heartbeat_is_detected() -> None:
    a = periodic(HEARTBEAT, 0.0, 1.0, 0.020, heartbeat_payload(enabled=False))
    b = periodic(HEARTBEAT, 0.010, 1.0, 0.020, heartbeat_payload(enabled=False))
    monitor = run(merged(a, b))
    dup = [e for e in monitor.events.events if e.kind == "heartbeat_duplicate"]
    assert len(dup) == 1 and dup[0].severity == "critical"
    single = run(a)
    assert not [e for e in single.events.events if e.kind == "heartbeat_duplicate"]


def test_interleaved_match_states_are_a_duplicate_even_at_20_ms() -> None:
    frames = []
    for n in range(50):
        data = heartbeat_payload(enabled=n % 2 == 0, match_time=100)
        frames.append(Frame(n * 0.020, "can0", HEARTBEAT, data))
    monitor = run(frames)
    assert "heartbeat_duplicate" in [e.kind for e in monitor.events.events]


def test_watchdog_off_while_enabled() -> None:
    ok = periodic(HEARTBEAT, 0.0, 1.0, 0.020, heartbeat_payload(enabled=True, watchdog=True))
    bad = periodic(HEARTBEAT, 1.0, 1.3, 0.020, heartbeat_payload(enabled=True, watchdog=False))
    blip = periodic(HEARTBEAT, 1.3, 1.34, 0.020, heartbeat_payload(enabled=True, watchdog=True))
    short = periodic(HEARTBEAT, 1.34, 1.38, 0.020, heartbeat_payload(enabled=True, watchdog=False))
    tail = periodic(HEARTBEAT, 1.38, 2.0, 0.020, heartbeat_payload(enabled=True, watchdog=True))
    monitor = run(ok + bad + blip + short + tail)
    events = [e for e in monitor.events.events if e.kind == "watchdog_off_while_enabled"]
    assert [round(e.t, 6) for e in events] == [1.1]  # off since 1.0; the 40 ms blip is normal
    assert not monitor.alarms.alarms


def test_mode_changes_through_a_match() -> None:
    frames = (
        periodic(HEARTBEAT, 0.0, 1.0, 0.02, heartbeat_payload())
        + periodic(HEARTBEAT, 1.0, 2.0, 0.02, heartbeat_payload(enabled=True, autonomous=True))
        + periodic(HEARTBEAT, 2.0, 3.0, 0.02, heartbeat_payload(enabled=True))
        + periodic(HEARTBEAT, 3.0, 3.1, 0.02, heartbeat_payload(enabled=True, test=True))
        + periodic(HEARTBEAT, 3.1, 3.2, 0.02, heartbeat_payload())
    )
    monitor = run(frames)
    changes = [
        (e.fields["from"], e.fields["to"], round(e.t, 6))
        for e in monitor.events.sorted_by_time()
        if e.kind == "mode_change"
    ]
    assert changes == [
        ("disabled", "autonomous", 1.0),
        ("autonomous", "teleop", 2.0),
        ("teleop", "test", 3.0),
        ("test", "disabled", 3.1),
    ]


def test_saturated_bus_raises_bus_load_high_then_normal() -> None:
    # 8-byte extended frames of all-0x55 data: no stuff bits in the data, so each is the
    # same size; 7000 of them per second is well over 80 % of 1 Mbit/s.
    busy = periodic(frc_id(2, 5, 0x2E0, 1), 0.0, 3.0, 1 / 7000, bytes([0x55] * 8))
    calm = periodic(frc_id(2, 5, 0x2E0, 1), 3.0, 6.0, 0.010, bytes([0x55] * 8))
    monitor = run(busy + calm)
    load = [
        (e.kind, round(e.t, 6))
        for e in monitor.events.sorted_by_time()
        if e.kind.startswith("bus_load")
    ]
    assert load == [("bus_load_high", 1.0), ("bus_load_normal", 4.0)]
    assert monitor.buses["can0"].load.peak > 0.8


def test_roster_missing_and_unexpected() -> None:
    from canwatch.monitor.roster import parse_roster

    roster = parse_roster(
        """
[[device]]
bus = "can0"
device_type = 2
manufacturer = 5
device_number = 12
name = "Left drive leader"

[[device]]
bus = "can0"
device_type = "Power Distribution Module"
manufacturer = "REV Robotics"
device_number = 1
name = "PDH"
""",
        "robot.toml",
    )
    frames = merged(
        periodic(SPARK_12, 0.0, 3.0, 0.010), periodic(frc_id(2, 5, 0x2E0, 7), 0.0, 3.0, 0.010)
    )
    monitor = Monitor(load_spec(), MonitorSettings(), roster)
    Pipeline(monitor).feed_all(frames)
    events = {
        (e.kind, e.device.device_number if e.device else None): e for e in monitor.events.events
    }
    assert events[("device_missing", 1)].t == pytest.approx(2.0)
    assert events[("device_missing", 1)].device.name == "PDH"  # type: ignore[union-attr]
    assert ("device_unexpected", 7) in events and ("device_unexpected", 12) not in events
    assert "device_missing:can0/8/5/1" in monitor.alarms
    offline_name = monitor.device_label(monitor.devices["can0/2/5/12"])
    assert offline_name.startswith("Left drive leader")


@pytest.mark.parametrize("batch", [1, 7, 100, 5000])
def test_events_do_not_depend_on_batching(batch: int) -> None:
    spark = periodic(SPARK_12, 0.0, 2.0, 0.010) + periodic(SPARK_12, 3.5, 5.0, 0.010)
    hb = teleop_heartbeats(0.0, 1.0) + teleop_heartbeats(1.5, 5.0)
    err = [Frame(2.5, "can0", 0x80, bytes(8), is_error=True)]
    frames = merged(spark, hb, err)
    reference = [
        (e.kind, e.t, e.message) for e in run(frames, batch=len(frames)).events.sorted_by_time()
    ]
    got = [(e.kind, e.t, e.message) for e in run(frames, batch=batch).events.sorted_by_time()]
    assert got == reference and len(reference) >= 5


def test_frame_gaps_while_the_device_keeps_talking() -> None:
    # SPARK status 0 (10 ms in the spec) stops for 200 ms while its status 1 goes on
    status0 = periodic(SPARK_12, 0.0, 1.0, 0.010) + periodic(SPARK_12, 1.2, 2.0, 0.010)
    status2 = periodic(frc_id(2, 5, 0x2E2, 12), 0.005, 2.0, 0.020)
    monitor = run(merged(status0, status2))
    gaps = [e for e in monitor.events.events if e.kind == "frame_gaps"]
    assert len(gaps) == 1 and gaps[0].t == pytest.approx(1.2)
    assert gaps[0].fields["api_id"] == 0x2E0 and gaps[0].fields["gap_ms"] == pytest.approx(210.0)
    assert "device_offline" not in [e.kind for e in monitor.events.events]


def test_frame_too_fast_means_a_duplicate_device_number() -> None:
    # two SPARKs both set to 12: status 0 arrives every 5 ms instead of 10
    a = periodic(SPARK_12, 0.0, 2.0, 0.010)
    b = periodic(SPARK_12, 0.005, 2.0, 0.010)
    monitor = run(merged(a, b))
    fast = [e for e in monitor.events.events if e.kind == "frame_too_fast"]
    assert len(fast) == 1 and fast[0].fields["expected_ms"] == pytest.approx(10.0)
    assert fast[0].fields["period_ms"] == pytest.approx(5.0)
    single = run(a)
    assert not [e for e in single.events.events if e.kind == "frame_too_fast"]
