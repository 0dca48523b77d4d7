"""Verdicts on real robot traffic (canwatch issue 15): presence, names, one key, one story,
the controller's clock, every frame accounted for. Each test is one of the issue's
observed defects, built from the patterns in ``tests/realtraffic.py``."""

from __future__ import annotations

import datetime as dt
import itertools
import json
from pathlib import Path
from typing import Any

import pytest

from canwatch.frame import Frame
from canwatch.monitor.events import Event
from canwatch.monitor.monitor import Monitor, MonitorSettings
from canwatch.pipeline import Pipeline
from canwatch.report import analyze_report
from canwatch.report_text import render_text
from canwatch.spec import load_spec
from tests import realtraffic as rt


def run(frames: list[Frame], batch: int = 1024, **settings: Any) -> Monitor:
    monitor = Monitor(load_spec(), MonitorSettings(**settings))
    pipeline = Pipeline(monitor)
    for i in range(0, len(frames), batch):
        pipeline.feed(frames[i : i + batch])
    return monitor


def events(monitor: Monitor, *kinds: str) -> list[Event]:
    return [e for e in monitor.events.sorted_by_time() if not kinds or e.kind in kinds]


def loud(monitor: Monitor) -> list[tuple[str, str]]:
    return [(e.kind, e.message) for e in events(monitor) if e.severity != "info"]


# ----------------------------------------------------------------- 1: host frames
def test_class62_probe_bursts_are_neither_devices_nor_alarms() -> None:
    """The issue's repro: ten bursts of twenty 0104F947#2D03000001000000 frames 5 ms
    apart, 0.9 s apart. Old code: a "Robot Controller 7" device and 9 critical
    device_offline."""
    frames = [
        Frame(round(b * 0.9 + i * 0.005, 6), "can0", 0x0104F947, rt.PROBE_PAYLOAD)
        for b in range(10)
        for i in range(20)
    ]
    monitor = run(frames)
    report = analyze_report(monitor)
    assert report["devices"] == []
    assert not events(monitor, "device_offline", "device_online", "device_unanswered")
    assert report["other_traffic"] == [
        {
            "bus": "can0",
            "arbitration_id": 0x0104F947,
            "is_extended": True,
            "kind": "host_request",
            "frames": 200,
            "period_ms": 5.0,
        }
    ]


def test_a_commanded_device_that_never_answers_is_unanswered_with_one_warning() -> None:
    """Phoenix 5 control frames to Talon 5, which is not there: status "unanswered" and
    ONE device_unanswered warning with the issue's wording, never online/offline."""
    frames = rt.merged(
        rt.heartbeats(0.0, 10.0),
        rt.phoenix5_motor(5, 0.0, 10.0, answers=False),
        rt.phoenix5_motor(1, 0.0, 10.0),
    )
    monitor = run(frames)
    report = analyze_report(monitor)
    by_key = {d["key"]: d for d in report["devices"]}
    assert by_key["can0/2/4/5"]["status"] == "unanswered"
    assert by_key["can0/2/4/5"]["first_seen"] is None
    assert by_key["can0/2/4/1"]["status"] == "online"
    warned = events(monitor, "device_unanswered")
    assert len(warned) == 1 and warned[0].severity == "warning"
    assert warned[0].message.startswith(
        "robot code commands Talon SRX/FX (Phoenix 5) #5 but it never answers: "
        "wrong CAN id, unplugged or unpowered"
    )
    assert warned[0].t == pytest.approx(3.0, abs=0.002)
    assert "device_unanswered:can0/2/4/5" in monitor.alarms
    assert not events(monitor, "device_offline", "device_online", "frame_gaps")


def test_unanswered_then_answering_is_told_once_and_replay_invariant() -> None:
    frames = rt.merged(
        rt.periodic(0x02040081, 0.0, 30.0, 0.010),  # control 3 to Talon 1
        rt.periodic(0x02041441, 15.0, 30.0, 0.010),  # its status 2 from 15 s
    )
    runs = [run(frames, batch) for batch in (7, 1024, len(frames))]
    told = [[(e.kind, round(e.t, 6)) for e in events(m)] for m in runs]
    assert (
        told[0]
        == told[1]
        == told[2]
        == [
            ("device_unanswered", 3.0),
            ("device_answered", 15.0),
        ]
    )
    assert not runs[0].alarms.alarms


# ----------------------------------------------------------------- 2: names
def test_names_follow_the_evidence() -> None:
    """Old code: "CTR Electronics Robot Controller 1" with no model for a Victor SPX,
    "CTRE motor controller (Phoenix 6)" for a 2022 Talon, "SPARK (fw 25+) 2" for a SPARK."""
    frames = rt.merged(
        rt.heartbeats(0.0, 5.0),
        rt.phoenix5_motor(13, 0.0, 5.0, victor=True),  # 0x0104.... | 13
        rt.phoenix5_motor(5, 0.0, 5.0),
        rt.spark(2, 0.0, 5.0),
        rt.spark(3, 0.0, 5.0, flex=True),
    )
    monitor = run(frames)
    labels = {d["key"]: d["label"] for d in analyze_report(monitor)["devices"]}
    assert labels == {
        "can0/1/4/13": "Victor SPX #13",
        "can0/2/4/5": "Talon SRX/FX (Phoenix 5) #5",
        "can0/2/5/2": "SPARK MAX/Flex #2",
        "can0/2/5/3": "SPARK Flex #3",
    }
    assert not [e for e in events(monitor) if "Phoenix 6" in e.message]


def test_victor_spx_device_type_is_one_info_note_not_a_warning_per_id() -> None:
    frames = rt.merged(
        rt.heartbeats(0.0, 3.0),
        *(rt.phoenix5_motor(n, 0.0, 3.0, victor=True) for n in (11, 12, 13)),
    )
    monitor = run(frames)
    notes = events(monitor, "id_quirk")
    assert len(notes) == 1 and notes[0].severity == "info"
    assert "Victor SPX" in notes[0].message
    assert not events(monitor, "nonconforming_id")


def test_a_roster_name_comes_first(tmp_path: Path) -> None:
    from canwatch.monitor.roster import load_roster

    roster = tmp_path / "robot.toml"
    roster.write_text(
        '[[device]]\nbus = "can0"\ndevice_type = 2\nmanufacturer = 5\ndevice_number = 2\n'
        'name = "Left drive"\nmodel = "SPARK MAX"\n'
    )
    monitor = Monitor(load_spec(), MonitorSettings(), load_roster(roster))
    Pipeline(monitor).feed_all(rt.merged(rt.heartbeats(0.0, 3.0), rt.spark(2, 0.0, 3.0)))
    (device,) = analyze_report(monitor)["devices"]
    assert device["label"] == "Left drive (SPARK MAX #2)"


# ----------------------------------------------------------------- 3: one stable key
def test_a_model_that_improves_mid_log_does_not_split_the_wpilog(tmp_path: Path) -> None:
    """The issue's repro: 02040081 every 10 ms for 30 s, 02041441 from 15 s. Old code:
    two device trees in the wpilog, Online only under the first."""
    pytest.importorskip("wpiutil")
    from wpiutil.log import DataLogReader

    from canwatch.export import export_log

    log = tmp_path / "talon.log"
    frames = rt.merged(
        rt.periodic(0x02040081, 0.0, 30.0, 0.010),
        rt.periodic(0x02041441, 15.0, 30.0, 0.010),
    )
    log.write_text(
        "".join(
            f"({1_700_000_000 + f.timestamp:.6f}) can0 {f.arbitration_id:08X}#{f.data.hex()}\n"
            for f in frames
        )
    )
    out = tmp_path / "talon.wpilog"
    export_log(log, "wpilog", out)
    names: dict[int, str] = {}
    online: list[tuple[int, bool]] = []
    for record in DataLogReader(str(out)):
        if record.isStart():
            start = record.getStartData()
            names[start.entry] = start.name
        elif not record.isControl() and names.get(record.getEntry(), "").endswith("/Online"):
            online.append((record.getTimestamp(), record.getBoolean()))
    trees = {n.rsplit("/", 1)[0] for n in names.values() if n.startswith("/CAN/can0/Devices/")}
    assert trees == {"/CAN/can0/Devices/2/4/1"}
    assert [v for _, v in online] == [False, True]  # commanded from 0 s, answers at 15 s
    assert online[0][0] <= 1_000 and online[1][0] == pytest.approx(15_000_000, abs=20_000)


def test_one_key_everywhere_in_events_and_reports() -> None:
    frames = rt.merged(rt.heartbeats(0.0, 20.0), rt.spark(2, 0.0, 20.0, outages=[(5.0, 6.5)]))
    monitor = run(frames)
    report = analyze_report(monitor)
    keys = {e["device"]["key"] for e in report["events"] if e["device"]}
    assert keys == {"can0/2/5/2"}
    assert all(e["device"]["label"] == "SPARK MAX/Flex #2" for e in report["events"] if e["device"])


# ----------------------------------------------------------------- 4: one incident, one story
def test_one_outage_of_a_spark_is_one_offline_online_pair() -> None:
    """Old code: four events, one of them "api 0x2E1 missing ... while the device kept
    talking" though it was silent."""
    frames = rt.merged(rt.heartbeats(0.0, 10.0), rt.spark(2, 0.0, 10.0, outages=[(4.0, 5.5)]))
    for batch in (1, 64, 1024):
        monitor = run(frames, batch)
        told = [e.kind for e in events(monitor) if e.device is not None]
        assert told == ["device_offline", "device_online"], batch
        assert not [e for e in events(monitor) if "kept talking" in e.message]


def test_a_gap_while_the_device_kept_talking_is_still_told() -> None:
    spark = [
        f
        for f in rt.spark(2, 0.0, 10.0)
        if not (f.arbitration_id == rt.frc_id(2, 5, 0x2E1, 2) and 4.0 <= f.timestamp < 6.0)
    ]
    monitor = run(rt.merged(rt.heartbeats(0.0, 10.0), spark))
    gaps = events(monitor, "frame_gaps")
    assert len(gaps) == 1 and "api 0x2E1" in gaps[0].message and "kept talking" in gaps[0].message


def test_a_heartbeat_gap_is_heartbeat_lost_alone() -> None:
    """Old code added "Robot controller 0 api 0x061 missing" beside "Heartbeat lost"."""
    frames = rt.merged(
        rt.heartbeats(0.0, 10.0, gaps=[(4.0, 5.0)]),
        rt.controller_pairs(0.0, 10.0),
        rt.pdp(0, 0.0, 10.0),
    )
    monitor = run(frames)
    assert [e.kind for e in events(monitor)] == ["heartbeat_lost", "heartbeat_restored"]


def test_the_controllers_frame_pairs_are_not_too_fast() -> None:
    """0x01011880 twice 24-31 ms apart each second is the roboRIO's normal traffic."""
    frames = rt.merged(rt.heartbeats(0.0, 60.0), rt.controller_pairs(0.0, 60.0))
    monitor = run(frames)
    assert not events(monitor, "frame_too_fast")
    assert not monitor.devices  # the controller is the host, not a device


def test_frame_pairs_of_a_device_are_one_send_each() -> None:
    spark = rt.spark(2, 0.0, 20.0)
    twice = [Frame(f.timestamp + 0.0004, f.bus, f.arbitration_id, f.data) for f in spark
             if f.arbitration_id == rt.frc_id(2, 5, 0x2E1, 2)]  # fmt: skip
    monitor = run(rt.merged(rt.heartbeats(0.0, 20.0), spark, twice))
    assert not events(monitor, "frame_too_fast")


def test_two_devices_with_one_number_are_still_too_fast() -> None:
    a = rt.spark(2, 0.0, 20.0, setpoints=False, seed=1)
    b = [Frame(f.timestamp + 0.105, f.bus, f.arbitration_id, f.data) for f in a]
    monitor = run(rt.merged(rt.heartbeats(0.0, 21.0), a, b))
    fast = {e.fields["api_id"] for e in events(monitor, "frame_too_fast")}
    assert 0x2E1 in fast


FIVE = ("can_s0", "can_s1", "can_s2", "can_s3", "can_s4")


def _five(stop: float, **kwargs: Any) -> list[Frame]:
    phases = [
        rt.Phase(0.0),
        rt.Phase(3.0, enabled=True, autonomous=True),
        rt.Phase(6.0, enabled=True),
    ]
    streams = []
    for bus in FIVE:
        streams.append(rt.heartbeats(0.0, stop, bus=bus, phases=phases, **kwargs.get(bus, {})))
        streams.append(rt.pdh(1, 0.0, stop, bus=bus))
    return rt.merged(*streams)


def test_mode_changes_on_five_buses_are_one_event_each() -> None:
    monitor = run(_five(10.0))
    changes = events(monitor, "mode_change")
    assert [(e.fields["from"], e.fields["to"]) for e in changes] == [
        ("disabled", "autonomous"),
        ("autonomous", "teleop"),
    ]
    assert all(e.fields["buses"] == list(FIVE) for e in changes)


def test_heartbeat_lost_on_every_bus_is_one_robot_event() -> None:
    gaps = {bus: {"gaps": [(7.0, 8.0)]} for bus in FIVE}
    for batch in (3, 1024):
        monitor = run(_five(10.0, **gaps), batch)
        told = [(e.kind, round(e.t, 3)) for e in events(monitor) if "heartbeat" in e.kind]
        assert told == [("heartbeat_lost", 7.08), ("heartbeat_restored", 8.0)], batch
        lost = events(monitor, "heartbeat_lost")[0]
        assert lost.severity == "critical" and lost.fields["buses"] == list(FIVE)


def test_heartbeat_missing_on_one_bus_is_a_bus_story() -> None:
    for batch in (3, 1024):
        monitor = run(_five(10.0, can_s2={"gaps": [(7.0, 8.0)]}), batch)
        told = [(e.kind, e.bus, round(e.t, 3)) for e in events(monitor) if "heartbeat" in e.kind]
        assert told == [
            ("bus_heartbeat_lost", "can_s2", 7.08),
            ("bus_heartbeat_restored", "can_s2", 8.0),
        ], batch
        (lost,) = events(monitor, "bus_heartbeat_lost")
        assert lost.severity == "warning"
        assert "can_s2" in lost.message and "not the robot program" in lost.message


def test_a_logger_that_keeps_only_changed_heartbeats_is_not_a_lost_heartbeat() -> None:
    frames = rt.deduped(rt.merged(rt.heartbeats(0.0, 30.0), rt.pdp(0, 0.0, 30.0)))
    assert sum(f.arbitration_id == rt.HEARTBEAT for f in frames) < 40  # about one a second
    monitor = run(frames)
    assert not loud(monitor)
    assert monitor.matches["can0"].cadence == "deduped"


def test_a_deduped_heartbeat_that_stops_is_still_lost() -> None:
    frames = rt.deduped(
        rt.merged(rt.heartbeats(0.0, 30.0, gaps=[(10.0, 20.0)]), rt.pdp(0, 0.0, 30.0))
    )
    monitor = run(frames)
    assert [e.kind for e in events(monitor, "heartbeat_lost", "heartbeat_restored")] == [
        "heartbeat_lost",
        "heartbeat_restored",
    ]


# ----------------------------------------------------------------- 5: the controller's clock
def test_heartbeats_before_the_clock_is_set_are_not_synced() -> None:
    """Real logs start at 2021-07-01 17:35 UTC, then jump to the real date. Old code
    showed the first as fact."""
    frames = rt.merged(rt.heartbeats(0.0, 10.0, clock_set_at=4.0), rt.pdp(0, 0.0, 10.0))
    report = analyze_report(run(frames))
    samples = report["heartbeat"]["samples"]
    before = [s for s in samples if s["t"] < 4.0]
    after = [s for s in samples if s["t"] >= 4.0]
    assert before and after
    assert not any(s["clock_synced"] for s in before)
    assert all(s["clock_synced"] for s in after)
    assert before[0]["time_utc"].startswith("2021-07-01T17:35")
    text = render_text(report)
    assert "2021-07-01" not in text and "clock not set" in text


def test_an_unset_clock_is_not_synced_against_the_logs_epoch_time() -> None:
    """A log that ends before the Driver Station connects has no jump; its candump
    timestamps (epoch) are a calendar to check the date against."""
    t0 = dt.datetime(2026, 3, 14, 15, 0, tzinfo=dt.UTC).timestamp()
    frames = rt.heartbeats(t0, t0 + 5.0, clock0=rt.UNSYNCED)
    report = analyze_report(run(frames))
    assert report["heartbeat"]["samples"]
    assert not any(s["clock_synced"] for s in report["heartbeat"]["samples"])


def test_the_live_match_says_when_the_clock_is_not_set() -> None:
    monitor = run(rt.heartbeats(0.0, 2.0, clock0=rt.UNSYNCED))
    live = monitor.matches["can0"].to_live_dict(
        monitor.spec, 2.0, dt.datetime.now(dt.UTC).timestamp()
    )
    assert live is not None and live["clock_synced"] is False
    synced = run(rt.heartbeats(0.0, 2.0, clock0=dt.datetime.now(dt.UTC)))
    live = synced.matches["can0"].to_live_dict(
        synced.spec, 2.0, dt.datetime.now(dt.UTC).timestamp()
    )
    assert live is not None and live["clock_synced"] is True


def test_recordings_are_not_named_for_an_unset_clock() -> None:
    from canwatch.record import heartbeat_recording_name

    monitor = run(
        rt.heartbeats(0.0, 2.0, clock0=rt.UNSYNCED, phases=[rt.Phase(0.0, match_number=7)])
    )
    name = heartbeat_recording_name(monitor)
    assert name is not None and "Q7" in name and not name.startswith("2021-")


# ----------------------------------------------------------------- 6: every frame
def test_every_frame_is_accounted_for() -> None:
    """CTRE broadcasts, standard ids, probes, the controller's own frames: old code
    dropped 2,337 of 201,216 frames of the 2020 capture from the report."""
    frames = rt.merged(
        rt.robot(0.0, 20.0),
        [
            Frame(round(1.0 + i * 0.1, 6), "can0", 0x123, b"\x01", is_extended=False)
            for i in range(50)
        ],
        [Frame(2.0, "can0", 0x20000080, bytes(8), is_error=True)],
        [Frame(3.0, "can0", rt.frc_id(2, 5, 0x098, 21), b"", is_remote=True)],
    )
    report = analyze_report(run(frames))
    devices = sum(d["frames"] for d in report["devices"])
    other = sum(o["frames"] for o in report["other_traffic"])
    dropped = sum(b["ids_dropped"] for b in report["buses"])
    assert devices + other + report["error_frames"] + dropped == report["frames"] == len(frames)
    kinds = {o["kind"] for o in report["other_traffic"]}
    assert {"broadcast", "vendor_broadcast", "standard", "host_request"} <= kinds
    assert all(d["status"] in ("online", "offline", "unanswered") for d in report["devices"])
    row = next(o for o in report["other_traffic"] if o["arbitration_id"] == rt.CTRE_BROADCAST)
    assert row["kind"] == "vendor_broadcast" and row["period_ms"] == pytest.approx(1000.0)


def test_a_healthy_real_robot_raises_no_alarm() -> None:
    phases = [rt.Phase(0.0), rt.Phase(5.0, enabled=True, autonomous=True, match_number=12),
              rt.Phase(20.0, enabled=True, match_number=12)]  # fmt: skip
    frames = rt.robot(0.0, 60.0, phases=phases, clock_set_at=2.0)
    monitor = run(frames)
    assert not loud(monitor)
    report = analyze_report(monitor)
    assert {d["status"] for d in report["devices"]} == {"online"}
    assert len(report["devices"]) == 9  # 4 Talons, 2 Victors, 2 SPARKs, the PDP


# ----------------------------------------------------------------- heartbeat samples bounded
def test_heartbeat_samples_are_bounded_with_a_count() -> None:
    """Every heartbeat distinct (its state toggles): the report keeps at most
    REPORT_SAMPLES, says how many there were, and the monitor's memory is bounded."""
    from canwatch.report import REPORT_SAMPLES

    n = REPORT_SAMPLES + 5_000
    frames = [
        Frame(i * 0.02, "can0", rt.HEARTBEAT,
              rt.heartbeat_bytes(rt.MATCH_DAY, red=bool(i % 2), match_number=i % 1000))
        for i in range(n)
    ]  # fmt: skip
    monitor = run(frames, max_heartbeat_samples=12_000)
    report = analyze_report(monitor)
    hb = report["heartbeat"]
    assert len(hb["samples"]) == REPORT_SAMPLES + 1  # the change points, and the last heartbeat
    assert hb["samples_total"] == n and hb["samples_omitted"] == n - REPORT_SAMPLES
    assert monitor.heartbeat_samples_dropped == n - 12_000
    full = analyze_report(monitor, full=True)["heartbeat"]
    assert len(full["samples"]) == 12_000 + 1  # every kept change point, plus the last
    assert len(json.dumps(report)) < 8_000_000


def test_clock_ticks_are_thinned_evenly_to_the_budget() -> None:
    """A clock that changes every heartbeat: REPORT_SAMPLES samples spread over the whole
    log (not its start), the mode changes all kept."""
    from canwatch.report import REPORT_SAMPLES

    n = REPORT_SAMPLES * 2 + 500
    frames = [
        Frame(i * 0.02, "can0", rt.HEARTBEAT,
              rt.heartbeat_bytes(rt.MATCH_DAY + dt.timedelta(seconds=i), enabled=i >= n // 2))
        for i in range(n)
    ]  # fmt: skip
    samples = analyze_report(run(frames))["heartbeat"]["samples"]
    assert len(samples) == REPORT_SAMPLES + 1  # and the last heartbeat
    assert samples[-1]["t"] == pytest.approx((n - 1) * 0.02)
    assert samples[-2]["t"] > (n - 10) * 0.02  # spread to the end of the log
    assert sum(1 for a, b in itertools.pairwise(samples) if a["enabled"] != b["enabled"]) == 1
    assert any(s["t"] == pytest.approx((n // 2) * 0.02) for s in samples)  # the mode change
