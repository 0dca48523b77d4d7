"""Matches cut from the heartbeat, as it arrives: one per FMS match (match number, type,
replay) and one per practice run (enabled from a disabled robot with no FMS match number,
until disabled for more than RUN_GAP); with the mode timeline, the minimum battery
voltage, the peak bus load and the error frames seen inside each.

The report (:mod:`canwatch.match_report`) adds what the events say about each one.
Only one bus's heartbeat cuts matches (the first that carries one): on SystemCore the
controller sends the same heartbeat on every bus.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from canwatch.decode.heartbeat import Heartbeat

RUN_GAP = 5.0  # a practice run ends after this long disabled (auto -> teleop has ~1 s)
MAX_MATCHES = 1000  # kept; older ones are counted in MatchLog.dropped


@dataclass(slots=True)
class MatchRecord:
    id: int
    match_number: int
    match_type: int  # the heartbeat's tournament type (0 none, 1 practice, 2 qual, 3 elim)
    replay_number: int
    start: float
    end: float
    bus: str
    practice: bool  # no FMS match number: a run from enable to disable
    modes: list[tuple[float, str]] = field(default_factory=list)
    min_voltage: float | None = None
    peak_bus_load: float = 0.0
    error_frames: int = 0
    open: bool = True
    disabled_since: float | None = None


class MatchLog:
    """The matches so far; the monitor feeds it every heartbeat of the cutting bus."""

    def __init__(self) -> None:
        self.matches: list[MatchRecord] = []
        self.bus: str | None = None
        self.dropped = 0
        self._next = 1
        self._last: Heartbeat | None = None

    @property
    def current(self) -> MatchRecord | None:
        if self.matches and self.matches[-1].open:
            return self.matches[-1]
        return None

    @property
    def current_min_voltage(self) -> float | None:
        """The current match's lowest battery voltage so far (V), for the live match bar."""
        m = self.current
        return round(m.min_voltage, 3) if m is not None and m.min_voltage is not None else None

    def heartbeat(self, bus: str, t: float, hb: Heartbeat) -> None:
        if self.bus is None:
            self.bus = bus
        elif bus != self.bus:
            return
        last = self._last
        if last is hb:
            return
        self._last = hb
        cur = self.current
        mode = hb.mode
        enabled = mode != "disabled"
        if hb.match_number > 0:
            key = (hb.match_number, hb.tournament_type, hb.replay_number)
            if cur is not None and (cur.practice or key != self._key(cur)):
                # ends at its own last heartbeat (a practice run: when it was disabled)
                self._close(cur, cur.disabled_since if cur.practice and cur.disabled_since
                            else cur.end)  # fmt: skip
                cur = None
            if cur is None:
                cur = self._open(bus, t, hb, practice=False)
        else:
            if cur is not None and not cur.practice:
                self._close(cur, cur.end)
                cur = None
            if cur is None:
                if not enabled:
                    return
                cur = self._open(bus, t, hb, practice=True)
            elif not enabled:
                if cur.disabled_since is None:
                    cur.disabled_since = t
                elif t - cur.disabled_since > RUN_GAP:
                    self._close(cur, cur.disabled_since)
                    return
            elif cur.disabled_since is not None and t - cur.disabled_since > RUN_GAP:
                # enabled again after a long pause (judged here too: a heartbeat that
                # repeats is seen once per change, so the pause may end unobserved)
                self._close(cur, cur.disabled_since)
                cur = self._open(bus, t, hb, practice=True)
            else:
                cur.disabled_since = None
        cur.end = t
        if not cur.modes or cur.modes[-1][1] != mode:
            cur.modes.append((t, mode))

    @staticmethod
    def _key(m: MatchRecord) -> tuple[int, int, int]:
        return (m.match_number, m.match_type, m.replay_number)

    def _open(self, bus: str, t: float, hb: Heartbeat, practice: bool) -> MatchRecord:
        m = MatchRecord(
            self._next,
            hb.match_number,
            hb.tournament_type,
            hb.replay_number,
            t,
            t,
            bus,
            practice,
        )
        self._next += 1
        self.matches.append(m)
        if len(self.matches) > MAX_MATCHES:
            del self.matches[0]
            self.dropped += 1
        return m

    def _close(self, m: MatchRecord, end: float) -> None:
        m.open = False
        m.end = end
        if m.modes and m.modes[-1][0] > end:
            m.modes = [x for x in m.modes if x[0] <= end] or m.modes[:1]

    def at(self, t: float) -> MatchRecord | None:
        for m in reversed(self.matches):
            if m.start <= t <= m.end or (m.open and t >= m.start):
                return m
            if m.end < t:
                return None
        return None

    # fed by the monitor and the health engine
    def voltage(self, t: float, v: float) -> None:
        m = self.current
        if m is not None and t >= m.start and (m.min_voltage is None or v < m.min_voltage):
            m.min_voltage = v

    def bus_load(self, t: float, utilization: float) -> None:
        m = self.current
        if m is not None and t >= m.start and utilization > m.peak_bus_load:
            m.peak_bus_load = utilization

    def error_frame(self, t: float) -> None:
        m = self.current
        if m is not None and t >= m.start:
            m.error_frames += 1
