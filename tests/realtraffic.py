"""Real-world FRC CAN traffic patterns, built frame by frame (no canwatch encoders).

What real roboRIO captures showed and synthetic matches never had (canwatch issue 15):
the robot controller sending frames TO device addresses (Phoenix 5 control frames, REV
set-points, CTRE's class-62 probe bursts to device numbers where nothing is
installed), vendor broadcasts, the controller's own frame pairs, loggers that keep only
changed heartbeats, and the controller's clock before the Driver Station sets it. Each
pattern is a function returning frames; :func:`robot` puts a whole robot together.

Ids are written out in hex as they appear in candump (``0x02041441``), with the field
split in a comment, so a reader can check them against a capture.
"""

from __future__ import annotations

import datetime as dt
import random
from collections.abc import Iterable
from dataclasses import dataclass

from canwatch.frame import Frame

HEARTBEAT = 0x01011840  # NI, robot controller, api 0x061
NI_STATUS = 0x01011880  # NI, robot controller, api 0x062: sent in pairs, about 1 Hz
CTRE_BROADCAST = 0x0004007F  # type 0, CTRE, api 0x001, device 63
PROBE_PAYLOAD = bytes.fromhex("2D03000001000000")  # as seen in a 2020 capture

#: The controller's clock before the Driver Station connects (seen in real logs).
UNSYNCED = dt.datetime(2021, 7, 1, 17, 35, 0, tzinfo=dt.UTC)
MATCH_DAY = dt.datetime(2026, 3, 14, 15, 30, 0, tzinfo=dt.UTC)


def frc_id(device_type: int, manufacturer: int, api_id: int, device_number: int) -> int:
    return device_type << 24 | manufacturer << 16 | api_id << 6 | device_number


def periodic(
    arb: int,
    start: float,
    stop: float,
    period: float,
    data: bytes = bytes(8),
    bus: str = "can0",
    jitter: float = 0.0,
    rng: random.Random | None = None,
    gaps: Iterable[tuple[float, float]] = (),
) -> list[Frame]:
    """Frames every ``period`` from ``start`` while t < ``stop``; ``jitter``: each frame up
    to that late (never early: a scheduler runs late, not early); no frame inside a gap."""
    holes = list(gaps)
    out: list[Frame] = []
    n = 0
    while True:
        t = start + n * period
        if t >= stop - 1e-12:
            return out
        n += 1
        if any(a <= t < b for a, b in holes):
            continue
        if jitter and rng is not None:
            t += rng.uniform(0.0, jitter)
        out.append(Frame(round(t, 6), bus, arb, data))


def merged(*streams: Iterable[Frame]) -> list[Frame]:
    return sorted((f for s in streams for f in s), key=lambda f: f.timestamp)


# --------------------------------------------------------------------- the heartbeat
def heartbeat_bytes(
    when: dt.datetime,
    *,
    enabled: bool = False,
    autonomous: bool = False,
    test: bool = False,
    watchdog: bool | None = None,
    red: bool = True,
    match_number: int = 0,
    replay: int = 0,
    match_time: int = 255,
    tournament: int = 0,
) -> bytes:
    """The universal heartbeat laid out by hand from the facts table: a big-endian
    uint64, fields from the least significant bit up; year = (year - 1900) % 64,
    month 0-based, UTC."""
    if watchdog is None:
        watchdog = enabled
    fields = (  # (value, bits) from bit 0 up
        (match_time, 8),
        (match_number, 10),
        (replay, 6),
        (int(red), 1),
        (int(enabled), 1),
        (int(autonomous), 1),
        (int(test), 1),
        (int(watchdog), 1),
        (tournament, 3),
        ((when.year - 1900) % 64, 6),
        (when.month - 1, 4),
        (when.day, 5),
        (when.second, 6),
        (when.minute, 6),
        (when.hour, 5),
    )
    v, shift = 0, 0
    for value, bits in fields:
        v |= (value & ((1 << bits) - 1)) << shift
        shift += bits
    return v.to_bytes(8, "big")


@dataclass(frozen=True)
class Phase:
    """The robot's state from ``start`` (log time) on."""

    start: float
    enabled: bool = False
    autonomous: bool = False
    match_number: int = 0
    match_time: int = 255


def heartbeats(
    start: float,
    stop: float,
    *,
    bus: str = "can0",
    clock0: dt.datetime = MATCH_DAY,
    phases: Iterable[Phase] = (),
    clock_set_at: float | None = None,
    unsynced: dt.datetime = UNSYNCED,
    gaps: Iterable[tuple[float, float]] = (),
    period: float = 0.020,
) -> list[Frame]:
    """The controller's heartbeat every 20 ms. Its clock reads ``clock0`` at ``start``
    and ticks with log time; with ``clock_set_at`` it reads ``unsynced`` (the default
    before the Driver Station connects) until then, then jumps to the real time."""
    plan = sorted(phases, key=lambda p: p.start) or [Phase(start)]
    holes = list(gaps)
    out: list[Frame] = []
    n = 0
    while True:
        t = start + n * period
        if t >= stop - 1e-12:
            return out
        n += 1
        if any(a <= t < b for a, b in holes):
            continue
        phase = plan[0]
        for p in plan:
            if p.start <= t:
                phase = p
        if clock_set_at is not None and t < clock_set_at:
            when = unsynced + dt.timedelta(seconds=t - start)
        else:
            when = clock0 + dt.timedelta(seconds=t - start)
        data = heartbeat_bytes(
            when,
            enabled=phase.enabled,
            autonomous=phase.autonomous,
            match_number=phase.match_number,
            match_time=phase.match_time,
            tournament=2 if phase.match_number else 0,
        )
        out.append(Frame(round(t, 6), bus, HEARTBEAT, data))


def deduped(frames: Iterable[Frame]) -> list[Frame]:
    """What a logger that drops repeated heartbeats writes: a heartbeat only when its
    payload differs from the one before (other frames as they came)."""
    out: list[Frame] = []
    last: bytes | None = None
    for f in frames:
        if f.arbitration_id == HEARTBEAT and f.is_extended:
            if f.data == last:
                continue
            last = f.data
        out.append(f)
    return out


def controller_pairs(start: float, stop: float, bus: str = "can0", seed: int = 1) -> list[Frame]:
    """The roboRIO's undocumented 0x01011880 (7 bytes): twice each second, 24-31 ms apart."""
    rng = random.Random(seed)
    out = []
    t = start + 0.3
    while t < stop:
        out.append(Frame(round(t, 6), bus, NI_STATUS, bytes(7)))
        out.append(Frame(round(t + rng.uniform(0.024, 0.031), 6), bus, NI_STATUS, bytes(7)))
        t += 1.0
    return out


# --------------------------------------------------------------------- CTRE Phoenix 5
def phoenix5_motor(
    number: int,
    start: float,
    stop: float,
    *,
    victor: bool = False,
    bus: str = "can0",
    answers: bool = True,
    outages: Iterable[tuple[float, float]] = (),
    seed: int = 0,
) -> list[Frame]:
    """A Talon SRX (type 2) or Victor SPX (type 1, as Phoenix 5 addresses it) with the
    robot controller's control frames and, if it ``answers``, its status frames.

    Control 3 (api 0x002, 0x02040080 + n) every 10 ms, control 2 enable (api 0x001) every
    50 ms; status 1 (0x050) 10 ms, status 2 (0x051) 20 ms, status 4 (0x053) 160 ms,
    status 15 firmware (0x05E) 250 ms. ``outages``: spans with no status frame."""
    rng = random.Random(seed * 7919 + number)
    kind = 1 if victor else 2
    out = periodic(frc_id(kind, 4, 0x002, number), start, stop, 0.010, bytes(8), bus, 0.0008, rng)
    out += periodic(frc_id(kind, 4, 0x001, number), start + 0.003, stop, 0.050, bytes(2), bus)
    if answers:
        for api, period in ((0x050, 0.010), (0x051, 0.020), (0x053, 0.160), (0x05E, 0.250)):
            out += periodic(
                frc_id(kind, 4, api, number),
                start + 0.001 + api * 1e-5,
                stop,
                period,
                bytes(8),
                bus,
                0.0015,
                rng,
                outages,
            )
    return out


def class62_probes(
    numbers: Iterable[int],
    start: float,
    stop: float,
    *,
    device_type: int = 1,
    api: int = 0x3E5,
    bus: str = "can0",
    burst: int = 20,
    spacing: float = 0.005,
    every: float = 0.9,
) -> list[Frame]:
    """CTRE's class-62 probe bursts: ``burst`` frames ``spacing`` apart to each number,
    one burst per number every ``every`` seconds (the issue's repro: 0x0104F947 =
    Victor SPX 7, api 0x3E5, twenty frames 5 ms apart, bursts 0.9 s apart)."""
    out = []
    nums = list(numbers)
    t = start
    while t < stop:
        for k, n in enumerate(nums):
            base = t + k * burst * spacing
            for i in range(burst):
                out.append(
                    Frame(round(base + i * spacing, 6), bus, frc_id(device_type, 4, api, n),
                          PROBE_PAYLOAD)
                )  # fmt: skip
        t += every
    return [f for f in out if f.timestamp < stop]


def ctre_broadcasts(start: float, stop: float, bus: str = "can0") -> list[Frame]:
    """CTRE's vendor broadcast 0x0004007F (type 0, CTRE, device 63), about 1 Hz."""
    return periodic(CTRE_BROADCAST, start + 0.11, stop, 1.0, bytes(8), bus)


def battery_volts(t: float, seed: int = 0) -> float:
    """A healthy battery under a driven robot: 12.6 V resting, sagging to about 9.5 V
    on hard accelerations (a few seconds apart), never near a brownout."""
    rng = random.Random(int(t * 50) * 7919 + seed)
    phase = (t % 7.0) / 7.0
    sag = 3.0 * max(0.0, 1.0 - abs(phase - 0.5) * 8.0)
    return round(12.6 - sag - rng.uniform(0.0, 0.15), 3)


def pdp(number: int, start: float, stop: float, bus: str = "can0") -> list[Frame]:
    """CTRE PDP status 1-3 and energy (0x050-0x052, 0x05D), 25 ms; status 3 carries the
    battery voltage (d6 x 0.05 + 4 V) and 21 C."""
    out: list[Frame] = []
    for k, api in enumerate((0x050, 0x051, 0x052, 0x05D)):
        out += periodic(frc_id(8, 4, api, number), start + 0.002 * k, stop, 0.025, bytes(8), bus)
    return [
        f
        if (f.arbitration_id >> 6) & 0x3FF != 0x052
        else Frame(
            f.timestamp,
            f.bus,
            f.arbitration_id,
            bytes([0, 0, 0, 0, 0, 0, round((battery_volts(f.timestamp) - 4.0) / 0.05), 86]),
        )
        for f in out
    ]


# --------------------------------------------------------------------- REV
def spark(
    number: int,
    start: float,
    stop: float,
    *,
    bus: str = "can0",
    flex: bool | None = None,
    outages: Iterable[tuple[float, float]] = (),
    setpoints: bool = True,
    seed: int = 0,
) -> list[Frame]:
    """A SPARK on firmware 25+: status 0 (0x2E0) 10 ms, status 1 (0x2E1) 250 ms, status 2
    (0x2E2) 20 ms, legacy status 0 (0x060) 1 s, unique id (0x2F0) 2 s; with ``setpoints``
    the robot controller's duty-cycle set-point (api 0x002) every 20 ms, which goes on
    through an outage. ``flex``: True sets status 0's model bits (54-57) to 1, False to
    0, None leaves them 0 (older firmware)."""
    rng = random.Random(seed * 104729 + number)
    model = 1 if flex else 0
    status0 = (model << 54 | 0x0ABC << 16).to_bytes(8, "little")
    out: list[Frame] = []
    for api, period, data in (
        (0x2E0, 0.010, status0),
        (0x2E1, 0.250, bytes(8)),
        (0x2E2, 0.020, bytes(8)),
        (0x060, 1.000, bytes.fromhex("0000ffffffff0000")),
        (0x2F0, 2.000, (0x1234_0000 + number).to_bytes(4, "little")),
    ):
        out += periodic(
            frc_id(2, 5, api, number), start + api * 1e-5, stop, period, data, bus, 0.0008, rng,
            outages,
        )  # fmt: skip
    if setpoints:
        out += periodic(frc_id(2, 5, 0x002, number), start + 0.004, stop, 0.020, bytes(8), bus)
    return out


def pdh(number: int, start: float, stop: float, bus: str = "can0") -> list[Frame]:
    """REV PDH status 0-4 (0x060-0x064), 20 ms; status 4 carries the battery voltage
    (12 bit at 0, x 0.0078125 V) with the system enabled bit (12)."""
    out: list[Frame] = []
    for k, api in enumerate(range(0x060, 0x065)):
        out += periodic(frc_id(8, 5, api, number), start + 0.001 * k, stop, 0.020, bytes(8), bus)
    return [
        f
        if (f.arbitration_id >> 6) & 0x3FF != 0x064
        else Frame(
            f.timestamp,
            f.bus,
            f.arbitration_id,
            (round(battery_volts(f.timestamp, number) / 0.0078125) | 1 << 12).to_bytes(8, "little"),
        )
        for f in out
    ]


# --------------------------------------------------------------------- robots
def robot(
    start: float,
    stop: float,
    *,
    bus: str = "can0",
    phases: Iterable[Phase] = (),
    clock_set_at: float | None = None,
    probes: bool = True,
) -> list[Frame]:
    """A healthy 2020-style roboRIO robot: heartbeat and the controller's frame pairs,
    four Talon SRX and two Victor SPX on Phoenix 5, a PDP, two SPARKs with set-points,
    CTRE broadcasts, and Phoenix Tuner's class-62 probes to numbers with nothing there."""
    frames: list[list[Frame]] = [
        heartbeats(start, stop, bus=bus, phases=phases, clock_set_at=clock_set_at),
        controller_pairs(start, stop, bus),
        ctre_broadcasts(start, stop, bus),
        pdp(0, start, stop, bus),
    ]
    for n in (1, 2, 3, 4):
        frames.append(phoenix5_motor(n, start, stop, bus=bus))
    for n in (11, 12):
        frames.append(phoenix5_motor(n, start, stop, bus=bus, victor=True))
    for n in (21, 22):
        frames.append(spark(n, start, stop, bus=bus))
    if probes:
        frames.append(class62_probes((5, 6, 7, 8), start + 0.5, stop, bus=bus))
        frames.append(class62_probes((5, 6), start + 0.7, stop, device_type=2, bus=bus))
    return merged(*frames)
