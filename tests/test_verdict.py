"""The one-line verdict ("CAN OK" / "2 problems: ...") from frames through the real monitor."""

from __future__ import annotations

from pathlib import Path

from canwatch.config import MonitorOptions
from canwatch.frame import Frame
from canwatch.monitor.events import Alarm, MatchContext
from canwatch.monitor.factory import build_monitor
from canwatch.monitor.monitor import Monitor
from canwatch.pipeline import Pipeline
from canwatch.verdict import (
    LINE_MAX,
    NO_TRAFFIC,
    OK_LINE,
    alarm_summary,
    monitor_verdict,
    problem_line,
    verdict,
)
from tests.scenario import HEARTBEAT, frc_id, heartbeat_payload, merged, periodic

SPARK12 = frc_id(2, 5, 0x2E0, 12)
SPARK7 = frc_id(2, 5, 0x2E0, 7)


def robot(roster: Path | None = None) -> Monitor:
    return build_monitor(MonitorOptions(roster=roster))


def heartbeat(start: float, stop: float, bus: str = "can_s0", enabled: bool = True) -> list[Frame]:
    return [
        Frame(f.timestamp, bus, HEARTBEAT, heartbeat_payload(enabled=enabled, match_time=45))
        for f in periodic(HEARTBEAT, start, stop, 0.020, bus=bus)
    ]


def test_nothing_heard_is_not_ok() -> None:
    v = monitor_verdict(robot())
    assert not v.ok and v.problems == (NO_TRAFFIC,) and v.line == f"1 problem: {NO_TRAFFIC}"


def test_healthy_robot_is_can_ok() -> None:
    monitor = robot()
    Pipeline(monitor).feed(
        merged(heartbeat(0.0, 3.0), periodic(SPARK12, 0.001, 3.0, 0.010, bus="can_s0"))
    )
    v = monitor_verdict(monitor)
    assert v.ok and v.line == OK_LINE and v.count == 0


def test_problems_from_frames_most_severe_first_without_match_context(tmp_path: Path) -> None:
    roster = tmp_path / "robot.toml"
    roster.write_text(
        '[[device]]\nbus = "can_s0"\ndevice_type = 2\nmanufacturer = 5\ndevice_number = 12\n'
        'name = "Left drive leader"\n'
        '[[device]]\nbus = "can_s0"\ndevice_type = 2\nmanufacturer = 5\ndevice_number = 20\n'
        'name = "Intake"\n'
    )
    monitor = robot(roster)
    # SPARK 12 talks for 1 s then goes silent; SPARK 20 (Intake) is never heard
    Pipeline(monitor).feed(
        merged(heartbeat(0.0, 4.0), periodic(SPARK12, 0.001, 1.0, 0.010, bus="can_s0"))
    )
    monitor.advance("can_s0")
    v = monitor_verdict(monitor)
    assert not v.ok and v.count == 2
    offline, missing = v.problems
    assert offline.startswith("Left drive leader") and "offline" in offline  # critical first
    assert missing.startswith("Intake") and "not heard" in missing  # then the warning
    assert "T-45" not in v.line and "teleop" not in v.line  # no match context
    assert v.line == f"2 problems: {offline}; {missing}"
    # the alarms themselves still carry the context
    assert any("T-45" in a.message for a in monitor.alarms.ordered())


def alarm(kind: str, severity: str, message: str, since: float = 0.0) -> Alarm:
    return Alarm(f"{kind}:x", kind, severity, since, "can_s0", message, None, None)  # type: ignore[arg-type]


def test_canwatch_plumbing_and_info_are_not_problems() -> None:
    alarms = [
        alarm("recording_failed", "critical", "Recording failed: disk full"),
        alarm("bus_health_unavailable", "warning", "can_s0: OS counters unavailable"),
        alarm("nt_lost", "warning", "NetworkTables: lost 10.12.34.2:5810"),
        alarm("device_found", "info", "SPARK 3 heard"),
    ]
    assert verdict(alarms, heard=True).ok
    lost = [*alarms, alarm("source_lost", "critical", "Source can_s1 (bus) lost")]
    v = verdict(lost, heard=True)
    assert v.problems == ("Source can_s1 (bus) lost",)  # a bus canwatch cannot see is one


def test_summary_strips_only_the_context_the_monitor_appended() -> None:
    match = MatchContext("teleop", 42, 45, 2, "Q")
    with_context = Alarm("k", "device_offline", "critical", 0.0, "b", "SPARK 12 offline, Q42 teleop, T-45 s", None, match)  # fmt: skip
    assert alarm_summary(with_context) == "SPARK 12 offline"
    other = Alarm(
        "k", "device_offline", "critical", 0.0, "b", "SPARK 12 offline, late", None, match
    )
    assert alarm_summary(other) == "SPARK 12 offline, late"


def test_line_is_cut_with_a_count_of_the_rest() -> None:
    problems = tuple(f"SPARK MAX {n} offline (silent > 500 ms)" for n in range(1, 21))
    line = problem_line(problems)
    assert len(line) <= LINE_MAX and line.startswith("20 problems: SPARK MAX 1 offline")
    shown = line.count("offline")
    assert line.endswith(f"; +{20 - shown} more") and shown >= 3
    assert problem_line(("a",)) == "1 problem: a"
    assert problem_line(("a", "b")) == "2 problems: a; b"
    long = problem_line(("x" * 500, "y"))
    assert len(long) <= LINE_MAX and long.endswith("…; y")
