"""The demo robot's device table: every device, its bus, its id fields and its frame streams.

can_s0 (SystemCore main bus): heartbeat 0x01011840 (20 ms) and the undocumented NI
frame 0x01011880 (7 bytes, 1 s); REV PDH 1 (status 0-4, 20 ms); REV SPARK MAX/Flex
fw 25+ 1-4 (swerve steering, FL FR BL BR) and 11 (arm), 12 (intake): status 0 10 ms,
status 1 250 ms, status 2 20 ms, legacy 0x060 1 s, unique id 0x2F0 2 s; REV Pneumatic
Hub 1 (status 0 20 ms, status 1 50 ms); Redux Canandmag 5 on the arm pivot (position
20 ms, velocity 20 ms, status 100 ms).

can_s1: heartbeat (20 ms); CTRE Talon FX 21-24 (swerve drive), Pigeon 2 30, CANcoder
31-34 (module absolute angles). CTRE publishes no Phoenix 6 frame layouts, so their api
ids and payloads are stand-ins (layouts in ``standins/``, never loaded by the monitor),
with periods chosen so each device's load matches CTRE's published default (Talon FX
~4 %, Pigeon 2 ~3 %, CANcoder ~1.7 % of 1 Mbit/s).

Load: can_s0 about 1,414 frames/s (about 20 % of 1 Mbit/s), can_s1 about 1,916
frames/s (about 27 %): busy like a real robot, far from saturation.

Adding a device: one :class:`DemoDevice` entry here (its ``model`` names the frame spec
that lays out its payloads) plus, for a new ``family``, its value builders in
``payloads.py``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from canwatch.decode.can_id import encode_id

BUS_MAIN = "can_s0"
BUS_SWERVE = "can_s1"
BUSES = (BUS_MAIN, BUS_SWERVE)

HEARTBEAT_ID = 0x01011840
NI_STATUS_ID = 0x01011880


@dataclass(frozen=True, slots=True)
class DemoStream:
    api_id: int
    period_ms: int
    dlc: int
    label: str


Family = Literal[
    "heartbeat", "ni", "pdh", "spark", "ph", "canandmag", "talonfx", "pigeon2", "cancoder"
]


@dataclass(frozen=True, slots=True)
class DemoDevice:
    key: str
    label: str
    family: Family  # picks the value builders (payloads.py)
    bus: str
    device_type: int
    manufacturer: int
    device_number: int
    streams: tuple[DemoStream, ...]
    #: The frame spec's model (or alias) that lays out this device's payloads.
    model: str = ""
    #: True: the layouts are the demo's invented stand-ins (``standins/``), not the
    #: monitor's built-in specs.
    standin: bool = False

    def arbitration_id(self, api_id: int) -> int:
        return encode_id(
            self.device_type, self.manufacturer, api_id >> 4, api_id & 0xF, self.device_number
        )

    @property
    def arbitration_ids(self) -> tuple[int, ...]:
        return tuple(self.arbitration_id(s.api_id) for s in self.streams)


_HEARTBEAT_STREAMS = (DemoStream(0x061, 20, 8, "universal heartbeat"),)
_PDH_STREAMS = (
    DemoStream(0x060, 20, 8, "status 0: ch 0-5"),
    DemoStream(0x061, 20, 8, "status 1: ch 6-11"),
    DemoStream(0x062, 20, 8, "status 2: ch 12-17"),
    DemoStream(0x063, 20, 8, "status 3: ch 18-23"),
    DemoStream(0x064, 20, 8, "status 4: bus volts, total current"),
)
_SPARK_STREAMS = (
    DemoStream(0x2E0, 10, 8, "status 0: output, volts, amps, temp"),
    DemoStream(0x2E1, 250, 8, "status 1: faults, warnings"),
    DemoStream(0x2E2, 20, 8, "status 2: encoder velocity, position"),
    DemoStream(0x060, 1000, 8, "legacy status 0 (dummy)"),
    DemoStream(0x2F0, 2000, 4, "unique id"),
)
_PH_STREAMS = (
    DemoStream(0x060, 20, 8, "status 0: solenoids, analog, compressor"),
    DemoStream(0x061, 50, 8, "status 1: volts, currents"),
)
_CANANDMAG_STREAMS = (
    DemoStream(0x01F, 20, 6, "position"),
    DemoStream(0x01E, 20, 3, "velocity"),
    DemoStream(0x006, 100, 8, "status"),
)
# Stand-ins: CTRE publishes no Phoenix 6 frame layouts, so these api ids and payloads are
# invented (kept clear of the documented Talon SRX 0x050-0x05F and diagnostics class 62).
# Periods are set so each device's load is near CTRE's published CAN 2.0 default.
_TALONFX_STREAMS = (
    DemoStream(0x160, 10, 8, "stand-in: position, velocity, duty"),
    DemoStream(0x161, 10, 8, "stand-in: supply volts, currents"),
    DemoStream(0x162, 20, 8, "stand-in: temperatures, control mode"),
    DemoStream(0x163, 50, 8, "stand-in: closed-loop error, reference"),
    DemoStream(0x164, 250, 8, "stand-in: faults, version"),
)
_PIGEON2_STREAMS = (
    DemoStream(0x1A0, 10, 8, "stand-in: yaw, pitch, roll"),
    DemoStream(0x1A1, 10, 8, "stand-in: angular velocity"),
    DemoStream(0x1A2, 50, 8, "stand-in: acceleration"),
    DemoStream(0x1A3, 100, 8, "stand-in: temperature, supply volts"),
    DemoStream(0x1A4, 250, 8, "stand-in: faults, version"),
)
_CANCODER_STREAMS = (
    DemoStream(0x1C0, 10, 8, "stand-in: absolute position, velocity"),
    DemoStream(0x1C1, 50, 8, "stand-in: supply volts, magnet health"),
    DemoStream(0x1C2, 100, 8, "stand-in: multi-turn position"),
    DemoStream(0x1C3, 250, 8, "stand-in: faults, version"),
)

MODULES = ("FL", "FR", "BL", "BR")
STEER_SPARKS = (1, 2, 3, 4)
ARM_SPARK = 11
INTAKE_SPARK = 12
SPARKS = (*STEER_SPARKS, ARM_SPARK, INTAKE_SPARK)
INVERTED_SPARKS = frozenset((2, 4))  # right-side steer motors mounted mirrored
TALONS = (21, 22, 23, 24)
PIGEON = 30
CANCODERS = (31, 32, 33, 34)

_SPARK_MODEL = "SPARK (fw 25+)"


def _spark_label(number: int) -> str:
    if number in STEER_SPARKS:
        return f"SPARK {number} swerve steer {MODULES[STEER_SPARKS.index(number)]}"
    return f"SPARK {number} {'arm' if number == ARM_SPARK else 'intake'}"


#: Every device of the demo robot, with its frames (api id, period, dlc).
DEMO_DEVICES: tuple[DemoDevice, ...] = (
    DemoDevice(
        "heartbeat_s0",
        "SystemCore heartbeat",
        "heartbeat",
        BUS_MAIN,
        1,
        1,
        0,
        _HEARTBEAT_STREAMS,
        model="SystemCore",
    ),
    DemoDevice(
        "ni_s0",
        "NI status 0x062 (undocumented)",
        "ni",
        BUS_MAIN,
        1,
        1,
        0,
        (DemoStream(0x062, 1000, 7, "undocumented NI frame"),),
        model="SystemCore",
    ),
    DemoDevice("pdh1", "REV PDH 1", "pdh", BUS_MAIN, 8, 5, 1, _PDH_STREAMS, model="REV PDH"),
    *(
        DemoDevice(
            f"spark{n}", _spark_label(n), "spark", BUS_MAIN, 2, 5, n, _SPARK_STREAMS, _SPARK_MODEL
        )
        for n in SPARKS
    ),
    DemoDevice(
        "ph1", "REV Pneumatic Hub 1", "ph", BUS_MAIN, 9, 5, 1, _PH_STREAMS, "REV Pneumatic Hub"
    ),
    DemoDevice(
        "canandmag5",
        "Redux Canandmag 5 arm pivot",
        "canandmag",
        BUS_MAIN,
        7,
        14,
        5,
        _CANANDMAG_STREAMS,
        model="Redux Canandmag",
    ),
    DemoDevice(
        "heartbeat_s1",
        "SystemCore heartbeat",
        "heartbeat",
        BUS_SWERVE,
        1,
        1,
        0,
        _HEARTBEAT_STREAMS,
        model="SystemCore",
    ),
    *(
        DemoDevice(
            f"talonfx{n}",
            f"Talon FX {n} swerve drive {MODULES[i]}",
            "talonfx",
            BUS_SWERVE,
            2,
            4,
            n,
            _TALONFX_STREAMS,
            model="Talon FX",
            standin=True,
        )
        for i, n in enumerate(TALONS)
    ),
    DemoDevice(
        "pigeon30",
        "Pigeon 2 30",
        "pigeon2",
        BUS_SWERVE,
        4,
        4,
        PIGEON,
        _PIGEON2_STREAMS,
        model="Pigeon 2",
        standin=True,
    ),
    *(
        DemoDevice(
            f"cancoder{n}",
            f"CANcoder {n} module {MODULES[i]}",
            "cancoder",
            BUS_SWERVE,
            7,
            4,
            n,
            _CANCODER_STREAMS,
            model="CANcoder",
            standin=True,
        )
        for i, n in enumerate(CANCODERS)
    ),
)
DEVICE_BY_KEY = {d.key: d for d in DEMO_DEVICES}
