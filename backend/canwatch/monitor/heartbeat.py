"""The robot's heartbeat on every bus: mode, watchdog, duplicates, and who went silent.

One controller sends the universal heartbeat on each of its buses (five on SystemCore),
so the story is told per robot: one ``mode_change`` when the mode changes, one
``heartbeat_lost`` when the heartbeat stops on every bus, and a bus-level
``bus_heartbeat_lost`` when one bus misses it while another carries it (that bus's
wiring or transceiver, not the robot program). Both are judged on frame timestamps
only: a bus's silence starts at its last heartbeat plus its timeout, and its story is
known once another bus shows a heartbeat within 100 ms of that start (the bus alone) or
once every bus is silent at the same time (the robot).

The timeout follows each bus's cadence: 100 ms (the spec) on a bus that carries the
heartbeat every 20 ms; on a log whose logger keeps only changed heartbeats (about one a
second, every interval ending in a change) 1.5 s; no judgment before the cadence is
known (3 intervals), so the first frames of a log are not an outage.

Layouts are data (``shared/frc/heartbeat.json``): the current one is the default; a bus
switches to the 2027 proposal's (wpilib-docs PR 3341: flags only) once its heartbeat
arrives as CAN FD or its system information packet is heard (``heartbeat_layout``,
info), and that packet then gives the match state and the clock. A heartbeat of a length
no layout has is never decoded: it still proves the controller alive, is counted, its
bytes are kept and one ``heartbeat_layout_unknown`` warning per bus says so. An
information packet whose bus number is not the bus it arrived on raises the critical
``buses_crossed`` ("the cable for bus 2 is plugged into can_s1").
"""

from __future__ import annotations

from collections.abc import Callable

from canwatch.decode.heartbeat import (
    Heartbeat,
    HeartbeatError,
    compose,
    decode_fields,
    decode_heartbeat,
    decode_system_info,
)
from canwatch.monitor.events import ActiveAlarms
from canwatch.monitor.match import BusMatch, SampleBudget, Silence
from canwatch.monitor.state import BusState
from canwatch.spec import HeartbeatLayout, InfoPacket, SpecTables

HEARTBEAT_TIMEOUT = 0.100  # spec: no heartbeat for 100 ms -> robot program hung
DEDUPED_TIMEOUT = 1.5  # a log of changed heartbeats only: the clock changes every second
CARRY_MARGIN = 0.100  # another bus's heartbeat this soon after a silence began: it carried on
WATCHDOG_GRACE = 0.100  # enabled without watchdog for a frame or two is normal
DUPLICATE_PERIOD = 0.015  # a single controller sends every 20 ms
HEARTBEAT_MEMO = 1024  # decoded heartbeat payloads kept (one new payload a second)
ROBOT_KEY = "robot"

Emit = Callable[..., object]


class HeartbeatWatch:
    """Heartbeat state of every bus and of the robot; events through ``emit``."""

    def __init__(
        self,
        layout: HeartbeatLayout,
        emit: Emit,
        alarms: ActiveAlarms,
        keep_samples: bool,
        budget: SampleBudget,
        spec: SpecTables | None = None,
    ) -> None:
        self.layout = layout
        self.spec = spec
        #: the layouts a bus may switch to (heartbeat.json's selected_when), by name
        self.layouts = {
            lay.name: lay for lay in (spec.heartbeat_layouts if spec else ()) if lay.selected_when
        }
        self.info_packet: InfoPacket | None = (
            spec.info_packets[0] if spec and spec.info_packets else None
        )
        # (layout, payload, bus match, its packet's version) -> decoded 2027 heartbeat
        self._decoded_other: dict[tuple[str, bytes, int, int], Heartbeat] = {}
        self.emit = emit
        self.alarms = alarms
        self.keep_samples = keep_samples
        self.budget = budget
        self.matches: dict[str, BusMatch] = {}
        self._decoded: dict[bytes, Heartbeat] = {}  # payload -> decoded, bounded
        self.robot_lost = False
        self.robot_mode: str | None = None
        self.watchdog_off_since: float | None = None
        self.watchdog_alarm = False

    # ------------------------------------------------------------------ per frame
    def _match(self, bus: str) -> BusMatch:
        match = self.matches.get(bus)
        if match is None:
            match = self.matches[bus] = BusMatch(bus)
        return match

    def frame(self, bus: BusState, t: float, data: bytes, fd: bool = False) -> None:
        match = self._match(bus.name)
        if match.layout_name is None and fd and self.layouts:
            self._switch(match, t, "fd")
        key = data if type(data) is bytes else bytes(data)
        if match.layout_name is None:
            # Decoded once per distinct payload: a robot resends the same heartbeat for a
            # second at a time (the match time ticks in seconds). A Heartbeat is frozen,
            # so every repeat shares the object; `hb is prev` below marks such a repeat.
            hb = self._decoded.get(key)
            if hb is None:
                try:
                    hb = decode_heartbeat(data, self.layout)
                except HeartbeatError:
                    self._unknown(match, t, key, fd)
                    return
                if len(self._decoded) >= HEARTBEAT_MEMO:
                    self._decoded.clear()
                self._decoded[key] = hb
        else:
            found = self._decoded_2027(match, key)
            if found is None:
                self._unknown(match, t, key, fd)
                return
            hb = found
        prev = match.latest
        match.latest = hb
        self._timing(match, t, hb is not prev)
        if hb is not prev:
            match.note(t, hb)
            match.clock(t, hb)
            self._mode(match, t, prev, hb)
        self._watchdog(match, t, hb)
        self._duplicate(bus, match, t, hb)
        if hb is not prev:
            match.record_sample(t, hb, self.keep_samples, self.budget)

    def _timing(self, match: BusMatch, t: float, changed: bool) -> None:
        """One more heartbeat on the bus at ``t``: its cadence, silences, carriers."""
        if match.frames:
            gap = t - match.latest_t
            if gap > match.timeout and match.judged and not match.lost:
                self._silent(match, match.latest_t + match.timeout)
            if gap >= 0.0:
                match.interval(gap, changed, HEARTBEAT_TIMEOUT, DEDUPED_TIMEOUT)
        match.frames += 1
        match.latest_t = t
        match.dirty = True
        if len(self.matches) > 1:
            self._carried(match, t)
        silence = match.silence
        if silence is not None and silence.end is None:
            self._resumed(match, t)

    # ------------------------------------------------------------------ layouts
    def _decoded_2027(self, match: BusMatch, key: bytes) -> Heartbeat | None:
        """The heartbeat in the bus's 2027 layout, with its latest information packet."""
        layout = self.layouts[str(match.layout_name)]
        if len(key) != layout.length:
            return None
        memo = (layout.name, key, id(match), match.info_seq)
        hb = self._decoded_other.get(memo)
        if hb is None:
            hb = compose(decode_fields(key, layout.fields), match.info)
            if len(self._decoded_other) >= HEARTBEAT_MEMO:
                self._decoded_other.clear()
            self._decoded_other[memo] = hb
        return hb

    def _switch(self, match: BusMatch, t: float, why: str) -> None:
        """The bus shows a layout other than the default (``why``: fd or a packet)."""
        for name, layout in self.layouts.items():
            if why in layout.selected_when:
                match.layout_name = name
                what = "its heartbeat is CAN FD" if why == "fd" else "its system information packet"
                self.emit(
                    t,
                    match.bus,
                    "heartbeat_layout",
                    "info",
                    f"{match.bus} sends the {layout.status} 2027 heartbeat ({what}): match and "
                    "clock come from the information packet",
                    extra={"layout": name, "selected_by": why},
                )
                return

    def _unknown(self, match: BusMatch, t: float, data: bytes, fd: bool) -> None:
        """A heartbeat-id frame no layout reads: alive, counted, kept raw, never decoded."""
        match.bad_frames += 1
        match.unknown_frames += 1
        match.unknown_raw = data
        self._timing(match, t, False)
        if match.unknown_frames == 1:
            kind = "CAN FD frame" if fd else "frame"
            self.emit(
                t,
                match.bus,
                "heartbeat_layout_unknown",
                "warning",
                f"Heartbeat on {match.bus} is a {len(data)}-byte {kind}, a layout canwatch "
                "does not know: its bytes are kept, nothing is decoded from them",
                extra={"length": len(data), "fd": fd, "raw": data.hex()},
            )

    def info_frame(self, bus: BusState, t: float, arbitration_id: int, data: bytes) -> None:
        """The controller's system information packet (2027 proposal) on ``bus``."""
        packet = self.info_packet
        if packet is None:
            return
        match = self._match(bus.name)
        if len(data) != packet.length:
            match.unknown_frames += 1
            match.unknown_raw = bytes(data)
            if match.unknown_frames == 1:
                self.emit(
                    t,
                    bus.name,
                    "heartbeat_layout_unknown",
                    "warning",
                    f"System information packet on {bus.name} has {len(data)} bytes, a "
                    "layout canwatch does not know: nothing is decoded from it",
                    extra={"length": len(data), "raw": bytes(data).hex()},
                )
            return
        info = decode_system_info(arbitration_id, bytes(data), packet.fields)
        match.info_frames += 1
        match.info_t = t
        if info != match.info:
            match.info = info
            match.info_seq += 1
            match.dirty = True
        if match.layout_name is None and self.layouts:
            self._switch(match, t, packet.name)
        expected = self.spec.bus_number(bus.name) if self.spec is not None else None
        if expected is None:
            return
        if info.bus_number != expected and not match.crossed:
            match.crossed = True
            self.emit(
                t,
                bus.name,
                "buses_crossed",
                "critical",
                f"The cable for bus {info.bus_number} is plugged into {bus.name}: the "
                f"controller's bus {info.bus_number} information packet arrived there",
                alarm_key=f"buses_crossed:{bus.name}",
                extra={"bus_number": info.bus_number, "expected_bus_number": expected},
            )
        elif info.bus_number == expected and match.crossed:
            match.crossed = False
            self.alarms.clear(f"buses_crossed:{bus.name}")
            self.emit(
                t,
                bus.name,
                "buses_crossed_cleared",
                "info",
                f"{bus.name} carries its own bus {expected} again",
                extra={"bus_number": info.bus_number, "expected_bus_number": expected},
            )

    def advance(self, bus_name: str, now: float) -> None:
        """A bus's clock moved to ``now``: a heartbeat silent past its timeout is lost."""
        match = self.matches.get(bus_name)
        if (
            match is not None
            and match.judged
            and not match.lost
            and now - match.latest_t > match.timeout
        ):
            self._silent(match, match.latest_t + match.timeout)

    # ------------------------------------------------------------------ silences
    def _silent(self, match: BusMatch, start: float) -> None:
        match.silence = Silence(start)
        match.dirty = True
        self._judge_robot()

    def _carried(self, carrier: BusMatch, t: float) -> None:
        """A heartbeat on ``carrier`` at ``t``: other buses that went silent just before
        are silent on their own (the robot carried on)."""
        marked = False
        for match in self.matches.values():
            if match is carrier:
                continue
            if t - match.latest_t > match.timeout and match.judged and not match.lost:
                match.silence = Silence(match.latest_t + match.timeout)
                marked = True
            s = match.silence
            if s is None or s.story != "pending" or not s.start < t <= s.start + CARRY_MARGIN:
                continue
            if s.end is not None and t >= s.end:
                continue  # it had resumed before this heartbeat
            s.story = "bus"
            self._bus_lost(match, carrier, s)
        if marked:
            self._judge_robot()

    def _judge_robot(self) -> None:
        """Every judged bus silent at once: the robot's heartbeat is lost."""
        if self.robot_lost:
            return
        judged = [m for m in self.matches.values() if m.judged]
        if not judged:
            return
        spells = [m.silence for m in judged]
        if any(s is None or s.story != "pending" for s in spells):
            return  # a bus carries the heartbeat, or this spell is told already
        start = max(s.start for s in spells if s is not None)
        ends = [s.end for s in spells if s is not None and s.end is not None]
        end = min(ends) if ends else None
        if end is not None and end <= start:
            return  # one bus was back before the last one went silent: no common spell
        for s in spells:
            if s is not None:
                s.story = "robot"
        last = max(judged, key=lambda m: (m.silence.start if m.silence else 0.0, m.bus))
        self.robot_lost = True
        buses = sorted(m.bus for m in judged)
        what = "on every bus" if len(buses) > 1 else "on " + buses[0]
        timeout = max(m.timeout for m in judged)
        self.emit(
            start,
            last.bus,
            "heartbeat_lost",
            "critical",
            f"Heartbeat lost {what}: robot program hung or controller gone "
            f"(no heartbeat for {timeout * 1000:.0f} ms)",
            alarm_key=f"heartbeat_lost:{ROBOT_KEY}",
            last_heartbeat=round(start - last.timeout, 6),
            buses=buses,
        )
        if end is not None:  # a bus was back already: the spell is over too
            back = sorted(m.bus for m in judged if m.silence is not None and m.silence.end == end)
            self._robot_restored(back[0], end)

    def _resumed(self, match: BusMatch, t: float) -> None:
        s = match.silence
        assert s is not None
        s.end = t
        match.dirty = True
        if s.story == "bus":
            self.alarms.clear(f"bus_heartbeat_lost:{match.bus}")
            self.emit(
                t,
                match.bus,
                "bus_heartbeat_restored",
                "info",
                f"Heartbeat back on {match.bus} after {(t - s.start + match.timeout) * 1000:.0f} ms",
                buses=[match.bus],
            )
        elif s.story == "robot" and self.robot_lost:
            self._robot_restored(match.bus, t)
        elif s.story == "pending":
            self._judge_robot()  # the spell is over, but it may have been common to all

    def _robot_restored(self, bus: str, t: float) -> None:
        self.robot_lost = False
        self.alarms.clear(f"heartbeat_lost:{ROBOT_KEY}")
        self.emit(
            t,
            bus,
            "heartbeat_restored",
            "info",
            "Heartbeat restored",
            buses=sorted(self.matches),
        )

    def _bus_lost(self, match: BusMatch, carrier: BusMatch, s: Silence) -> None:
        others = sorted(m.bus for m in self.matches.values() if m is not match and not m.lost)
        carriers = others or [carrier.bus]
        self.emit(
            s.start,
            match.bus,
            "bus_heartbeat_lost",
            "warning",
            f"No heartbeat on {match.bus} for {match.timeout * 1000:.0f} ms while "
            f"{', '.join(carriers)} {'carries' if len(carriers) == 1 else 'carry'} it: "
            f"{match.bus}'s wiring or CAN interface, not the robot program",
            alarm_key=None if s.end is not None else f"bus_heartbeat_lost:{match.bus}",
            buses=[match.bus],
            carried_by=carriers,
        )
        if s.end is not None:  # it had resumed already: tell the end too
            self.emit(
                s.end,
                match.bus,
                "bus_heartbeat_restored",
                "info",
                f"Heartbeat back on {match.bus} after "
                f"{(s.end - s.start + match.timeout) * 1000:.0f} ms",
                buses=[match.bus],
            )

    # ------------------------------------------------------------------ content
    def _mode(self, match: BusMatch, t: float, prev: Heartbeat | None, hb: Heartbeat) -> None:
        """One mode_change per robot: the first bus that shows the new mode tells it."""
        if prev is not None and prev.mode != hb.mode and hb.mode != self.robot_mode:
            self.emit(
                t,
                match.bus,
                "mode_change",
                "info",
                f"Robot {self.robot_mode or prev.mode} -> {hb.mode}",
                extra={"from": self.robot_mode or prev.mode, "to": hb.mode},
                buses=sorted(self.matches),
            )
        self.robot_mode = hb.mode

    def _watchdog(self, match: BusMatch, t: float, hb: Heartbeat) -> None:
        if hb.enabled and not hb.watchdog:
            if self.watchdog_off_since is None:
                self.watchdog_off_since = t
            elif not self.watchdog_alarm and t - self.watchdog_off_since > WATCHDOG_GRACE:
                self.watchdog_alarm = True
                self.emit(
                    self.watchdog_off_since + WATCHDOG_GRACE,
                    match.bus,
                    "watchdog_off_while_enabled",
                    "warning",
                    "Robot enabled but system watchdog off: actuators are disabled",
                    alarm_key=f"watchdog_off_while_enabled:{ROBOT_KEY}",
                    buses=sorted(self.matches),
                )
        else:
            self.watchdog_off_since = None
            if self.watchdog_alarm:
                self.watchdog_alarm = False
                self.alarms.clear(f"watchdog_off_while_enabled:{ROBOT_KEY}")

    def _duplicate(self, bus: BusState, match: BusMatch, t: float, hb: Heartbeat) -> None:
        """Two heartbeat sources on one bus: a period under 15 ms, or interleaved states."""
        recent = match.recent
        if len(recent) >= 2 and hb is recent[-1]:
            # the same heartbeat again (the decode memo shares it): identity == idb below
            match.flips = max(0, match.flips - 1)
        elif len(recent) >= 2:
            identity = _identity(hb)
            ida, idb = _identity(recent[-2]), _identity(recent[-1])
            if identity == ida and identity != idb:
                match.flips += 1
            elif identity == idb:
                match.flips = max(0, match.flips - 1)
        recent.append(hb)
        if len(recent) > 4:
            del recent[0]
        stats = bus.ids.get(0x01011840)
        period: float | None = None
        # The median is never below the shortest interval, so the sort is needed only
        # when some interval is short: the hot path counts the intervals under
        # DUPLICATE_PERIOD for this id (its fast_limit, set by the monitor).
        if stats is not None and stats.fast_intervals and stats.frames >= 10:
            period = stats.median_period()
        too_fast = period is not None and period < DUPLICATE_PERIOD
        if not match.duplicate and (too_fast or match.flips >= 3):
            match.duplicate = True
            why = (
                f"median period {period * 1000:.1f} ms"
                if too_fast and period is not None
                else "two interleaved match states"
            )
            self.emit(
                t,
                bus.name,
                "heartbeat_duplicate",
                "critical",
                f"Two heartbeat sources on one bus ({why}): expect motor stutter",
                alarm_key=f"heartbeat_duplicate:{bus.name}",
            )
        elif match.duplicate and not too_fast and match.flips == 0:
            match.duplicate = False
            self.alarms.clear(f"heartbeat_duplicate:{bus.name}")


def _identity(hb: Heartbeat) -> tuple[object, ...]:
    return (
        hb.enabled,
        hb.autonomous,
        hb.test,
        hb.match_number,
        hb.hour,
        hb.minute,
        hb.red_alliance,
    )
