"""The demo's match script: the 170 s match cycle, its phases and the scheduled faults.

Match cycle (170 s of log time, repeats forever; cycle offset = log offset mod 170 s)
-------------------------------------------------------------------------------------

============  ===========  ========================================  ==================
cycle offset  phase        heartbeat flags                           match_time
============  ===========  ========================================  ==================
0 - 8 s       pre-match    disabled, FMS match data already set      255 (no period
                                                                     timer running)
8 - 23 s      autonomous   enabled, autonomous, watchdog             15 .. 0
23 - 25 s     transition   disabled                                  0
25 - 160 s    teleop       enabled, watchdog                         135 .. 0
160 - 170 s   post-match   disabled                                  0
============  ===========  ========================================  ==================

Match data: qualification (tournament_type 2), match 42 replay 1 on the red alliance
in the first cycle, match 43 in the next, and so on. match_time is the remaining
period time truncated to whole seconds (a C cast of the DS's float), so it reads 15
only on the period's first heartbeat. The first heartbeat of each enable on each bus
has enabled=1 with watchdog=0, as seen on real robots. The date/time fields follow log
time (UTC, year raw = (year - 1900) % 64, month 0-based). The pre-match 255 and the 0
between periods are a choice: the facts file only documents 255 outside an FMS match.

Faults (fixed cycle offsets; also :data:`DEMO_FAULTS`; none in the first 20 s)
-----------------------------------------------------------------------------

=================  ======  =====================  =========================================
name               bus     cycle offset           what a log shows
=================  ======  =====================  =========================================
spark12_silent     can_s0  60.0 - 61.5 s          every frame of SPARK 12 (intake) missing:
                                                  a loose CAN connector. Its PDH channel
                                                  (9) drops to ~0 A meanwhile (the SPARK
                                                  sees no heartbeat so it disables) and
                                                  its status 1 carries a sticky CAN fault
                                                  from 61.5 s to the end of the cycle.
heartbeat_gap      can_s0  95.0 - 95.25 s         no heartbeat strictly between while
                                                  can_s1 keeps it: the controller's can_s0
                                                  transmit stalled (a bus-level fault, not
                                                  the robot program: bus_heartbeat_lost);
                                                  the late heartbeat goes out at 95.25 s
                                                  (250 ms after the last) and the 20 ms
                                                  grid resumes at 95.26 s. can_s0 devices
                                                  act disabled 95.1 - 95.25 s (no
                                                  heartbeat for 100 ms).
can_s1_bus_errors  can_s1  120.0 - 120.004 s      error frames (is_error): id 0x280 (bus
                                                  error 0x80 + counters valid 0x200) at
                                                  120.0, 120.0015, 120.003 s (TEC d[6] =
                                                  32, 64, 96), then id 0x204 (controller
                                                  0x04 + 0x200) at 120.0031 s with d[1] =
                                                  0x08 (TX warning); can_s1 is busy with
                                                  retransmissions until 120.004 s.
battery_brownout   can_s0  75.0 - 75.4 s          the battery sags to about 6.1 V: the PDH
                                                  reads it and sets its brownout flag,
                                                  every SPARK its brownout warning
                                                  (``brownout``, critical).
spark11_reboot     can_s0  135.0 - 135.8 s        SPARK 11 (arm) loses power: silent, its
                                                  PDH channel (8) at 0 A, then back with
                                                  has reset set until the cycle ends
                                                  (``device_offline`` + ``device_reset``).
=================  ======  =====================  =========================================

Adding a fault: one :class:`DemoFault` entry in :data:`DEMO_FAULTS`. The generator
(``robot.py``) silences the frames of ``device_silent`` and ``heartbeat_gap`` faults and
sends the ``error_frames`` of an ``error_frames`` fault; what the robot does about a
fault (disable, sticky flags) is the physics' and the value builders' to model, asking
:func:`heartbeat_lost`, :func:`device_silent` and :func:`dropped_out`. A new kind needs
its handling in those places.
"""

from __future__ import annotations

import datetime as dt
import math
from dataclasses import dataclass
from typing import Literal

from canwatch.sources.demo.devices import BUS_MAIN, BUS_SWERVE, DEVICE_BY_KEY, HEARTBEAT_ID

#: 2026-03-14 15:30:00 UTC: a fixed epoch so a default log is the same everywhere.
DEFAULT_START_TIME = dt.datetime(2026, 3, 14, 15, 30, tzinfo=dt.UTC).timestamp()

CYCLE_S = 170.0
FIRST_MATCH_NUMBER = 42
REPLAY_NUMBER = 1
TOURNAMENT_TYPE = 2  # Qualification (WPILib's match type enum; raw value 2)
RED_ALLIANCE = True

US = 1_000_000
CYCLE_US = 170 * US


# ------------------------------------------------------------------------- match cycle


@dataclass(frozen=True, slots=True)
class MatchPhase:
    name: Literal["prematch", "autonomous", "transition", "teleop", "postmatch"]
    start_s: float  # cycle offset, inclusive
    end_s: float  # cycle offset, exclusive
    enabled: bool
    autonomous: bool


MATCH_PHASES: tuple[MatchPhase, ...] = (
    MatchPhase("prematch", 0.0, 8.0, False, False),
    MatchPhase("autonomous", 8.0, 23.0, True, True),
    MatchPhase("transition", 23.0, 25.0, False, False),
    MatchPhase("teleop", 25.0, 160.0, True, False),
    MatchPhase("postmatch", 160.0, CYCLE_S, False, False),
)
AUTO = MATCH_PHASES[1]
TELEOP = MATCH_PHASES[3]


def match_phase_at(cycle_offset_s: float) -> MatchPhase:
    """The phase at an offset within a cycle (0 <= offset < :data:`CYCLE_S`)."""
    for phase in MATCH_PHASES:
        if cycle_offset_s < phase.end_s:
            return phase
    return MATCH_PHASES[-1]


def match_time_at(cycle_offset_s: float) -> int:
    """Heartbeat match_time: remaining period seconds, truncated; 255 before the match."""
    phase = match_phase_at(cycle_offset_s)
    if phase.name == "prematch":
        return 255
    if phase.enabled:
        return max(0, math.floor(phase.end_s - cycle_offset_s))
    return 0


def match_number_for_cycle(cycle: int) -> int:
    """Match 42 first, then the next number each cycle (wrapping inside the 10-bit field)."""
    return (FIRST_MATCH_NUMBER - 1 + cycle) % 1023 + 1


# ------------------------------------------------------------------------------ faults

FaultKind = Literal["device_silent", "device_reboot", "heartbeat_gap", "error_frames", "brownout"]


@dataclass(frozen=True, slots=True)
class ErrorFrame:
    """One SocketCAN error frame of an ``error_frames`` fault."""

    at_s: float  # cycle offset
    arbitration_id: int  # CAN_ERR_* class bits
    data: bytes


@dataclass(frozen=True, slots=True)
class DemoFault:
    """One scheduled fault; ``start_s``/``end_s`` are cycle offsets (repeats every cycle)."""

    name: str
    kind: FaultKind
    bus: str
    #: frames that go missing (device_silent, heartbeat_gap) or the error classes sent
    arbitration_ids: tuple[int, ...]
    start_s: float
    end_s: float
    description: str
    #: device_silent: the key of the device (:data:`DEVICE_BY_KEY`) that goes silent
    device: str | None = None
    #: error_frames: what is sent; the bus is busy from start_s to end_s
    error_frames: tuple[ErrorFrame, ...] = ()

    def windows(self, duration_s: float) -> list[tuple[float, float]]:
        """(start, end) log offsets of every occurrence that starts before ``duration_s``."""
        out: list[tuple[float, float]] = []
        cycle = 0
        while cycle * CYCLE_S + self.start_s < duration_s:
            out.append((cycle * CYCLE_S + self.start_s, cycle * CYCLE_S + self.end_s))
            cycle += 1
        return out


HB_TIMEOUT_S = 0.1  # devices act disabled after 100 ms without a heartbeat

# SocketCAN error classes (linux/can/error.h) and controller-state bits in d[1].
CAN_ERR_CRTL = 0x04
CAN_ERR_BUSERROR = 0x80
CAN_ERR_CNT = 0x200  # TEC/REC in d[6]/d[7] are valid (readers ignore them without it)
CAN_ERR_CRTL_RX_WARNING = 0x04
CAN_ERR_CRTL_TX_WARNING = 0x08
_BUS_ERROR_ID = CAN_ERR_BUSERROR | CAN_ERR_CNT  # 0x280
_CONTROLLER_ID = CAN_ERR_CRTL | CAN_ERR_CNT  # 0x204

_BUS_ERRORS_START = 120.0
# d[6]/d[7] = TEC/REC. Drivers throttle bus-error reports, so each report stands for
# several errors (TEC +8 each) and the counter climbs 32 -> 64 -> 96; crossing 96 is the
# TX warning the controller-class frame reports.
_BUS_ERRORS = (
    ErrorFrame(_BUS_ERRORS_START, _BUS_ERROR_ID, bytes((0, 0, 0, 0, 0, 0, 32, 0))),
    ErrorFrame(_BUS_ERRORS_START + 0.0015, _BUS_ERROR_ID, bytes((0, 0, 0, 0, 0, 0, 64, 0))),
    ErrorFrame(_BUS_ERRORS_START + 0.003, _BUS_ERROR_ID, bytes((0, 0, 0, 0, 0, 0, 96, 0))),
    ErrorFrame(
        _BUS_ERRORS_START + 0.0031,
        _CONTROLLER_ID,
        bytes((0, CAN_ERR_CRTL_TX_WARNING, 0, 0, 0, 0, 96, 0)),
    ),
)

#: The scheduled faults (cycle offsets); the module docstring has the same table. All
#: inside teleop and after the first 20 s, so a short log starts clean.
DEMO_FAULTS: tuple[DemoFault, ...] = (
    DemoFault(
        "spark12_silent",
        "device_silent",
        BUS_MAIN,
        DEVICE_BY_KEY["spark12"].arbitration_ids,
        60.0,
        61.5,
        "SPARK 12 (intake) sends nothing strictly between start and end: a loose CAN "
        "connector. Sticky CAN fault in its status 1 afterwards, until the cycle ends.",
        device="spark12",
    ),
    DemoFault(
        "heartbeat_gap",
        "heartbeat_gap",
        BUS_MAIN,
        (HEARTBEAT_ID,),
        95.0,
        95.25,
        "No can_s0 heartbeat strictly between start and end while can_s1 keeps it (the "
        "controller's can_s0 transmit stalled): heartbeats at start and end are 250 ms "
        "apart; the 20 ms grid resumes after.",
    ),
    DemoFault(
        "can_s1_bus_errors",
        "error_frames",
        BUS_SWERVE,
        (_BUS_ERROR_ID, _CONTROLLER_ID),
        _BUS_ERRORS_START,
        _BUS_ERRORS_START + 0.004,
        "Three bus-error error frames (id 0x280: class 0x80 + counters valid 0x200), TEC "
        "32/64/96, then one controller error frame (0x204: class 0x04 + 0x200) with "
        "d[1]=0x08 TX warning.",
        error_frames=_BUS_ERRORS,
    ),
    DemoFault(
        "battery_brownout",
        "brownout",
        BUS_MAIN,
        (),
        75.0,
        75.4,
        "The battery sags to about 6.1 V under a hard push (a tired battery, a loose main "
        "lead): the PDH reads it and sets its brownout flag, every SPARK sets its brownout "
        "warning.",
    ),
    DemoFault(
        "spark11_reboot",
        "device_reboot",
        BUS_MAIN,
        DEVICE_BY_KEY["spark11"].arbitration_ids,
        135.0,
        135.8,
        "SPARK 11 (arm) loses power for a moment (a loose power connector): silent strictly "
        "between start and end, its PDH channel (8) at 0 A meanwhile, then back with its "
        "has-reset warning (active and sticky) until the cycle ends.",
        device="spark11",
    ),
)


# ------------------------------------------------ what the robot sees of the faults
# The physics asks these at every 10 ms step; a handful of faults, so a scan is cheap.


def heartbeat_lost(bus: str, cycle_offset_s: float) -> bool:
    """Devices on ``bus`` have seen no heartbeat for 100 ms (they act disabled)."""
    return any(
        f.kind == "heartbeat_gap"
        and f.bus == bus
        and f.start_s + HB_TIMEOUT_S < cycle_offset_s < f.end_s
        for f in DEMO_FAULTS
    )


def device_silent(key: str, cycle_offset_s: float) -> bool:
    """The device is cut off the bus (it sees no heartbeat either, so it disables)."""
    return any(
        f.kind == "device_silent" and f.device == key and f.start_s < cycle_offset_s < f.end_s
        for f in DEMO_FAULTS
    )


def unpowered(key: str, cycle_offset_s: float) -> bool:
    """The device is rebooting (a ``device_reboot`` fault): no power, no frames."""
    return any(
        f.kind == "device_reboot" and f.device == key and f.start_s < cycle_offset_s < f.end_s
        for f in DEMO_FAULTS
    )


def has_reset(key: str, cycle_offset_s: float) -> bool:
    """The device rebooted earlier in this cycle: its has-reset flag until the pit clears it."""
    return any(
        f.kind == "device_reboot" and f.device == key and cycle_offset_s >= f.end_s
        for f in DEMO_FAULTS
    )


def brownout_at(cycle_offset_s: float) -> bool:
    """A ``brownout`` fault holds: the battery sags under its brownout level."""
    return any(f.kind == "brownout" and f.start_s <= cycle_offset_s < f.end_s for f in DEMO_FAULTS)


def dropped_out(key: str, cycle_offset_s: float) -> bool:
    """The device has been cut off earlier in this cycle (a sticky CAN fault until the
    next match, when the pit clears it)."""
    return any(
        f.kind == "device_silent" and f.device == key and cycle_offset_s >= f.end_s
        for f in DEMO_FAULTS
    )
