"""Heartbeat state per bus: the robot's mode and match, its clock, and the samples analyze reports."""

from __future__ import annotations

import datetime as dt
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from canwatch.decode.heartbeat import Heartbeat, SystemInfo, heartbeat_utc
from canwatch.spec import SpecTables
from canwatch.timefmt import iso_utc

#: Heartbeat change points kept per monitor, all buses together (a full day of changes
#: of one robot); beyond that they are only counted (``samples_dropped``).
MAX_SAMPLES = 200_000
CLOCK_JUMP = 3600.0  # the controller's clock jumping forward by more than this: it was set
CLOCK_DAY = 86_400.0  # a heartbeat date more than this from the epoch clock: not set yet
EPOCH_2000 = 946_684_800.0  # frame timestamps after 2000-01-01 are epoch time

#: The fields that say what the robot does (the rest is its clock): a heartbeat that
#: changes one of these is a state change, the others are clock ticks.
STATE_FIELDS = (
    "enabled",
    "autonomous",
    "test",
    "watchdog",
    "red_alliance",
    "match_number",
    "replay_number",
    "tournament_type",
)


def heartbeat_fields(hb: Heartbeat) -> dict[str, Any]:
    return {
        "match_time": hb.match_time,
        "match_number": hb.match_number,
        "replay_number": hb.replay_number,
        "red_alliance": hb.red_alliance,
        "enabled": hb.enabled,
        "autonomous": hb.autonomous,
        "test": hb.test,
        "watchdog": hb.watchdog,
        "tournament_type": hb.tournament_type,
        "year": hb.year,
        "month": hb.month,
        "day": hb.day,
        "hour": hb.hour,
        "minute": hb.minute,
        "second": hb.second,
        "mode": hb.mode,
    }


def reference_year(t: float) -> int:
    """Year to resolve the heartbeat's 6-bit year against: the frame's own date when
    its timestamp is epoch time, else today (not a timing judgment, only a calendar)."""
    if t > EPOCH_2000:
        return dt.datetime.fromtimestamp(t, dt.UTC).year
    return dt.datetime.now(dt.UTC).year


def heartbeat_epoch(hb: Heartbeat, t: float) -> float | None:
    """The heartbeat's date as epoch seconds (None: its fields are not a date)."""
    when = heartbeat_utc(hb, reference_year(t))
    return when.timestamp() if when is not None else None


def sample_dict(t: float, bus: str, hb: Heartbeat, clock_synced: bool = True) -> dict[str, Any]:
    """One heartbeat sample as the report, REST and exports carry it.

    ``clock_synced`` False: the controller's clock was not set yet (before the Driver
    Station connects it holds a default date), so ``time_utc`` is what the frame says,
    not the match's date; nothing should show it as one."""
    out: dict[str, Any] = {"t": t, "bus": bus}
    out.update(heartbeat_fields(hb))
    when = heartbeat_utc(hb, reference_year(t))
    out["time_utc"] = when.isoformat().replace("+00:00", "Z") if when else None
    out["clock_synced"] = clock_synced and when is not None
    return out


def is_state_change(a: Heartbeat, b: Heartbeat) -> bool:
    return any(getattr(a, f) != getattr(b, f) for f in STATE_FIELDS)


@dataclass(slots=True)
class Silence:
    """One spell without heartbeat on a bus: from ``start`` (last heartbeat + timeout)
    to ``end`` (the next heartbeat; None while it lasts). ``story``: ``pending`` until
    known, ``bus`` (another bus carried the heartbeat meanwhile) or ``robot`` (every
    bus was silent)."""

    start: float
    end: float | None = None
    story: str = "pending"


@dataclass(slots=True)
class SampleBudget:
    """The heartbeat samples all buses may still keep (None: no limit), and the count of
    those not kept."""

    left: int | None = MAX_SAMPLES
    dropped: int = 0


@dataclass(slots=True)
class BusMatch:
    """Latest heartbeat on one bus and what the alarms need to judge it."""

    bus: str
    latest: Heartbeat | None = None
    latest_t: float = 0.0
    frames: int = 0
    bad_frames: int = 0
    # Cadence: "periodic" (every 20 ms: judged with the spec's 100 ms), "deduped" (a
    # logger that keeps only changed heartbeats: about one a second), "unknown" (not
    # judged yet). From the recent intervals: short = 100 ms or less.
    cadence: str = "unknown"
    timeout: float = 0.1
    recent_short: deque[bool] = field(default_factory=lambda: deque(maxlen=16))
    shorts: int = 0  # how many of recent_short are short
    changed_long: int = 0  # long intervals in a row that ended with a changed heartbeat
    silence: Silence | None = None
    duplicate: bool = False
    recent: list[Heartbeat] = field(default_factory=list)  # last few, for interleave checks
    flips: int = 0  # A B A patterns among recent heartbeats
    samples: list[tuple[float, Heartbeat]] = field(default_factory=list)
    samples_dropped: int = 0
    last_sampled: Heartbeat | None = None
    # the controller's clock: the log time of its last forward jump (the Driver Station
    # set it), and the previous distinct heartbeat's date and log time
    clock_jump_t: float | None = None
    last_epoch: float | None = None
    last_epoch_t: float = 0.0
    # recent distinct heartbeats, so an event detected late (at the end of a batch)
    # still gets the match context of its own time stamp, not of the detection time
    changes: deque[tuple[float, Heartbeat]] = field(default_factory=lambda: deque(maxlen=512))
    dirty: bool = True
    # the 2027 heartbeat (wpilib-docs PR 3341): the layout in force once the bus shows
    # it (None: the default), and its system information packet
    layout_name: str | None = None
    info: SystemInfo | None = None
    info_t: float = 0.0
    info_frames: int = 0
    info_seq: int = 0  # bumps when the packet's content changes
    crossed: bool = False  # its bus number is another bus's (buses_crossed)
    # heartbeat-id frames of a layout canwatch does not know: counted, the last kept raw
    unknown_frames: int = 0
    unknown_raw: bytes | None = None

    @property
    def judged(self) -> bool:
        return self.cadence != "unknown"

    @property
    def lost(self) -> bool:
        """No heartbeat on this bus right now (a silence is open)."""
        return self.silence is not None and self.silence.end is None

    def note(self, t: float, hb: Heartbeat) -> None:
        if not self.changes or self.changes[-1][1] != hb:
            self.changes.append((t, hb))

    def at(self, t: float) -> Heartbeat | None:
        """The heartbeat in force at log time ``t`` (the latest one not after it)."""
        for ht, hb in reversed(self.changes):
            if ht <= t:
                return hb
        return None

    def interval(
        self, gap: float, changed: bool, short_limit: float, deduped_timeout: float
    ) -> None:
        """Learn the cadence from one more interval between heartbeats."""
        short = gap <= short_limit
        recent = self.recent_short
        if len(recent) == recent.maxlen and recent[0]:
            self.shorts -= 1  # the append drops the oldest
        recent.append(short)
        if short:
            self.shorts += 1
            self.changed_long = 0
            if self.cadence == "periodic":
                return  # the common case: nothing to learn
        elif changed:
            self.changed_long += 1
        else:
            self.changed_long = 0
        n = len(recent)
        if n >= 3 and self.shorts * 4 >= n * 3:
            self.cadence, self.timeout = "periodic", short_limit
        elif self.shorts == 0 and self.changed_long >= 3:
            self.cadence, self.timeout = "deduped", deduped_timeout

    def clock(self, t: float, hb: Heartbeat) -> None:
        """A distinct heartbeat: notice the controller's clock jumping forward."""
        epoch = heartbeat_epoch(hb, t)
        if epoch is None:
            return
        if (
            self.last_epoch is not None
            and (epoch - self.last_epoch) - (t - self.last_epoch_t) > CLOCK_JUMP
        ):
            self.clock_jump_t = t
        self.last_epoch, self.last_epoch_t = epoch, t

    def clock_synced(self, t: float, hb: Heartbeat, calendar: bool = True) -> bool:
        """Is the controller's clock set at log time ``t``? False before its last forward
        jump of more than an hour, and (``calendar``) when the frame timestamps are epoch
        time and the heartbeat's date is more than a day from them (the logger's
        calendar, not a timing judgment)."""
        if self.clock_jump_t is not None and t < self.clock_jump_t:
            return False
        epoch = heartbeat_epoch(hb, t)
        if epoch is None:
            return False
        return not (calendar and t > EPOCH_2000 and abs(epoch - t) > CLOCK_DAY)

    def record_sample(self, t: float, hb: Heartbeat, keep: bool, budget: SampleBudget) -> None:
        if not keep or hb == self.last_sampled:
            return
        self.last_sampled = hb
        if budget.left is None or budget.left > 0:
            self.samples.append((t, hb))
            if budget.left is not None:
                budget.left -= 1
        else:
            self.samples_dropped += 1
            budget.dropped += 1

    def final_samples(self) -> list[tuple[float, Heartbeat]]:
        """Changed samples plus the last heartbeat (the first is always a change)."""
        out = list(self.samples)
        if self.latest is not None and (not out or out[-1][0] != self.latest_t):
            out.append((self.latest_t, self.latest))
        return out

    def sample(self, t: float, hb: Heartbeat) -> dict[str, Any]:
        return sample_dict(t, self.bus, hb, self.clock_synced(t, hb))

    def live_state(self, now: float, wall_now: float | None = None) -> tuple[bool, bool]:
        """(``heartbeat_ok``, ``clock_synced``) exactly as :meth:`to_live_dict` shows
        them, without building it (the live tick asks ten times a second)."""
        hb = self.latest
        if hb is None:
            return False, False
        synced = self.clock_synced(self.latest_t, hb)
        if synced and wall_now is not None:
            epoch = heartbeat_epoch(hb, wall_now)
            synced = epoch is not None and abs(epoch - wall_now) <= CLOCK_DAY
        return max(0.0, now - self.latest_t) <= self.timeout and not self.lost, synced

    def to_live_dict(
        self, spec: SpecTables, now: float, wall_now: float | None = None
    ) -> dict[str, Any] | None:
        """The latest heartbeat for REST and the WebSocket.

        ``wall_now``: the host's clock, for a live bus (None for a replay, which carries
        its own calendar in its frames). Comparing the heartbeat's date with it is a
        calendar check (is the controller's clock set at all?), not a timing judgment:
        every timing judgment stays on frame timestamps.
        """
        if self.latest is None:
            return None
        out = self.sample(self.latest_t, self.latest)
        out["t_utc"] = iso_utc(self.latest_t)
        out["heartbeat_ok"], out["clock_synced"] = self.live_state(now, wall_now)
        out["age_ms"] = round(max(0.0, now - self.latest_t) * 1000.0, 1)
        if self.layout_name is None:
            out["tournament_name"] = spec.tournament_name(self.latest.tournament_type)
        else:  # the 2027 packet's tournament type is not decoded (heartbeat.json says why)
            out["tournament_name"] = "Unknown (2027 heartbeat)"
        return out
