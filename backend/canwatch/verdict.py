"""The one-line CAN verdict: "CAN OK" or "2 problems: Left drive leader offline; ...".

What a driver or a pit student reads first, on a driver dashboard (NetworkTables,
:mod:`canwatch.live.networktables`) or anywhere else that wants one line. The rules:

- a **problem** is an active alarm of severity critical or warning about the robot's CAN
  (a device offline or missing, the heartbeat lost, a bus off or overloaded, a bus
  source lost, ...); alarms about canwatch's own plumbing (a failed recording, OS bus
  counters that cannot be read, the NetworkTables connection) are not problems of the
  robot and stay out of the count (they are still in the list of active alarms);
- problems are ordered most severe first, then oldest first (the alarms' own order);
- each problem is its alarm's message without the match context ("..., Q42 teleop,
  T-45 s"): the driver knows what match it is;
- nothing heard at all is not "CAN OK": the verdict never claims more than it knows.

A plain function of the monitor's active alarms, so every consumer says the same thing.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Final

from canwatch.monitor.events import Alarm
from canwatch.monitor.monitor import Monitor

OK_LINE: Final = "CAN OK"
NO_TRAFFIC: Final = "no CAN traffic heard yet"
PROBLEM_SEVERITIES: Final = frozenset({"critical", "warning"})
#: alarm kinds about canwatch itself, not the robot's CAN
NOT_ROBOT_PROBLEMS: Final = frozenset({"recording_failed", "bus_health_unavailable", "nt_lost"})
#: the line stays readable in one dashboard widget; the rest is "; +N more"
LINE_MAX: Final = 200


@dataclass(frozen=True, slots=True)
class Verdict:
    ok: bool
    line: str
    problems: tuple[str, ...]

    @property
    def count(self) -> int:
        return len(self.problems)


def alarm_summary(alarm: Alarm) -> str:
    """The alarm's message without the match context the monitor appended."""
    if alarm.match is not None:
        suffix = f", {alarm.match.describe()}"
        if alarm.message.endswith(suffix):
            return alarm.message[: -len(suffix)]
    return alarm.message


def is_problem(alarm: Alarm) -> bool:
    return alarm.severity in PROBLEM_SEVERITIES and alarm.kind not in NOT_ROBOT_PROBLEMS


def problem_line(problems: tuple[str, ...], line_max: int = LINE_MAX) -> str:
    """``"2 problems: a; b"``, cut to ``line_max`` with ``"; +N more"``."""
    count = len(problems)
    head = f"{count} problem{'s' if count != 1 else ''}: "
    reserve = len(f"; +{count - 1} more") if count > 1 else 0
    line = head + problems[0]
    if len(line) > line_max - reserve:  # one long problem: cut its text
        line = line[: max(len(head) + 1, line_max - reserve - 1)] + "…"
    for shown, text in enumerate(problems[1:], start=1):
        more = count - shown - 1
        tail = f"; +{more} more" if more else ""
        if len(line) + 2 + len(text) + len(tail) > line_max:
            return f"{line}; +{count - shown} more"
        line = f"{line}; {text}"
    return line


def verdict(alarms: Iterable[Alarm], heard: bool) -> Verdict:
    """The verdict from active alarms in :meth:`ActiveAlarms.ordered` order; ``heard``:
    whether any frame arrived at all."""
    problems = tuple(alarm_summary(a) for a in alarms if is_problem(a))
    if not heard:
        problems = (NO_TRAFFIC, *problems)
    if not problems:
        return Verdict(True, OK_LINE, ())
    return Verdict(False, problem_line(problems), problems)


def monitor_verdict(monitor: Monitor) -> Verdict:
    return verdict(monitor.alarms.ordered(), monitor.frames > 0)
