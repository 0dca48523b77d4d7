"""Frame-spec files and the signal decoder, against payloads laid out by hand.

Every layout below is transcribed from the facts (shared/spec/frc-can-facts.md,
section 4) and the sources the spec files cite (allwpilib's CTREPCM.cpp bit fields,
PDHFrames.h and PHFrames.cpp unpack code, REV's spark.public.dbc) independently of the
JSON specs, and every payload is built here with explicit bit arithmetic; the engine's
own encoder is only used in its round-trip test.
"""

from __future__ import annotations

import json
import math
import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import jsonschema
import pytest
from hypothesis import given
from hypothesis import strategies as st

from canwatch.decode.heartbeat import decode_heartbeat
from canwatch.decode.signals import (
    FrameSpec,
    FrameSpecError,
    builtin_frames_dir,
    load_device_spec,
    load_frame_specs,
    parse_device_spec,
)
from canwatch.spec import load_spec, shared_dir

SCHEMA = json.loads((shared_dir() / "schema" / "frames.schema.json").read_text())
SPEC_FILES = sorted(builtin_frames_dir().glob("*.json"))
REG = load_frame_specs()

FW25 = "SPARK (fw 25+)"
FW24 = "SPARK (fw 24 or older)"
ONES = (1 << 64) - 1


# --------------------------------------------------------------------------- helpers


def le_field(start: int, length: int, raw: int, size: int = 8, background: int = ONES) -> bytes:
    """LE bitstream: the field's bits at start.. in int.from_bytes(d, 'little'); every
    other bit comes from ``background`` (all ones by default, to catch bad masks)."""
    mask = (1 << length) - 1
    v = (background & ((1 << 8 * size) - 1) & ~(mask << start)) | ((raw & mask) << start)
    return v.to_bytes(size, "little")


def twos(value: int, length: int) -> int:
    return value & ((1 << length) - 1)


def pdp_pack(a: int, b: int, c: int, d: int, e: int, f: int) -> bytes:
    """Inverse of the facts' formulas a = d0<<2|d1>>6, b = (d1&0x3F)<<4|d2>>4,
    c = (d2&0x0F)<<6|d3>>2, d = (d3&3)<<8|d4, e = d5<<2|d6>>6, f = (d6&0x3F)<<4|d7>>4."""
    return bytes(
        [
            a >> 2,
            (a & 3) << 6 | b >> 4,
            (b & 0xF) << 4 | c >> 6,
            (c & 0x3F) << 2 | d >> 8,
            d & 0xFF,
            e >> 2,
            (e & 3) << 6 | f >> 4,
            (f & 0xF) << 4,
        ]
    )


class Case(NamedTuple):
    device_type: int
    manufacturer: int
    model: str
    api: int
    signal: str
    payload: bytes
    expected: float | int | bool


def pattern(length: int, salt: int = 0) -> int:
    """A raw value with mixed bits and its top bit set (so int fields read negative)."""
    return ((0x5A3C96E1F00FA55A >> salt) | 1 << 63) >> (64 - length)


def le_cases(
    dt: int,
    mfr: int,
    model: str,
    api: int,
    table: list[tuple[str, int, int, str, float, float]],
    size: int = 8,
) -> list[Case]:
    """(name, start, length, type, scale, offset) rows -> one isolated case per signal."""
    out = []
    for k, (name, start, length, kind, scale, offset) in enumerate(table):
        raw = pattern(length, k % 7)
        payload = le_field(start, length, raw, size)
        expected: float | int | bool
        if kind == "bool":
            payload_zero = le_field(start, length, 0, size)
            out.append(Case(dt, mfr, model, api, name, payload_zero, False))
            expected = True
        elif kind == "int":
            signed = raw - (1 << length) if raw >> (length - 1) else raw
            expected = signed * scale + offset
        else:
            expected = raw * scale + offset
        out.append(Case(dt, mfr, model, api, name, payload, expected))
    return out


def flags(names: list[str], first_bit: int) -> list[tuple[str, int, int, str, float, float]]:
    return [(n, first_bit + k, 1, "bool", 1, 0) for k, n in enumerate(names)]


# --------------------------------------------------------------------------- the facts, by hand

A = 0.125
CASES: list[Case] = []

# CTRE PDP (type 8, mfr 4), big-endian-packed 10-bit currents x 0.125 A
for api, first in ((0x050, 0), (0x051, 6)):
    for k in range(6):
        fields = [0x3FF] * 6  # every other channel saturated
        fields[k] = 0x2A5 - 37 * k
        CASES.append(
            Case(8, 4, "PDP", api, f"channel_{first + k}_current", pdp_pack(*fields), fields[k] * A)
        )
for k in range(4):
    fields = [0x3FF] * 4
    fields[k] = 0x1C3 + 11 * k
    payload = pdp_pack(*fields, 0, 0)[:5] + bytes([0xFF, 0xFF, 0xFF])
    CASES.append(Case(8, 4, "PDP", 0x052, f"channel_{12 + k}_current", payload, fields[k] * A))
status3 = pdp_pack(0x3FF, 0x3FF, 0x3FF, 0x3FF, 0, 0)[:5]
CASES += [
    Case(8, 4, "PDP", 0x052, "battery_resistance", status3 + bytes([23, 0xFF, 0xFF]), 23),
    Case(8, 4, "PDP", 0x052, "voltage", status3 + bytes([0xFF, 171, 0xFF]), 171 * 0.05 + 4.0),
    Case(
        8, 4, "PDP", 0x052, "temperature", status3 + bytes([0xFF, 0xFF, 90]), 90 * 1.0325 - 67.856
    ),
]


def pdp_energy(ms: int, current: int, power: int, energy: int) -> bytes:
    """d0 ms; I = d1<<4|d2>>4; P = (d2&0xF)<<12|d3<<4|d4>>4; E = (d4&0xF)<<24|d5<<16|d6<<8|d7."""
    return bytes(
        [
            ms,
            current >> 4,
            (current & 0xF) << 4 | power >> 12,
            (power >> 4) & 0xFF,
            (power & 0xF) << 4 | energy >> 24,
            (energy >> 16) & 0xFF,
            (energy >> 8) & 0xFF,
            energy & 0xFF,
        ]
    )


CASES += [
    Case(8, 4, "PDP", 0x05D, "sample_time", pdp_energy(20, 0xFFF, 0xFFFF, 0xFFFFFFF), 20),
    Case(8, 4, "PDP", 0x05D, "total_current", pdp_energy(255, 0xA5C, 0xFFFF, 0xFFFFFFF), 0xA5C * A),
    Case(8, 4, "PDP", 0x05D, "total_power", pdp_energy(255, 0xFFF, 0xC3A9, 0xFFFFFFF), 0xC3A9 * A),
    Case(8, 4, "PDP", 0x05D, "total_energy", pdp_energy(255, 0xFFF, 0xFFFF, 0x9ABCDEF), 0x9ABCDEF),
]

# REV PDH (type 8, mfr 5), LE bitstream
for n in range(3):
    table = [
        (f"channel_{6 * n + k}_current", s, 10, "uint", A, 0)
        for k, s in enumerate((0, 10, 20, 32, 42, 52))
    ]
    table += [
        (f"channel_{4 * n + k}_breaker_fault", s, 1, "bool", 1, 0)
        for k, s in enumerate((30, 31, 62, 63))
    ]
    CASES += le_cases(8, 5, "PDH", 0x060 + n, table)
CASES += le_cases(
    8,
    5,
    "PDH",
    0x063,
    [("channel_18_current", 0, 10, "uint", A, 0), ("channel_19_current", 10, 10, "uint", A, 0)]
    + [(f"channel_{12 + k}_breaker_fault", 20 + k, 1, "bool", 1, 0) for k in range(4)]
    + [(f"channel_{20 + k}_current", 24 + 8 * k, 8, "uint", 0.0625, 0) for k in range(4)]
    + [(f"channel_{16 + k}_breaker_fault", 56 + k, 1, "bool", 1, 0) for k in range(8)],
)
CASES += le_cases(
    8,
    5,
    "PDH",
    0x064,
    [
        ("voltage", 0, 12, "uint", 0.0078125, 0),
        ("system_enable", 12, 1, "bool", 1, 0),
        ("brownout", 16, 1, "bool", 1, 0),
        ("can_warning", 18, 1, "bool", 1, 0),
        ("hardware_fault", 19, 1, "bool", 1, 0),
        ("switchable_channel_on", 20, 1, "bool", 1, 0),
        ("total_current", 32, 8, "uint", 2, 0),
        # PDHFrames.h PDH_status_4_t: sticky faults after the switch channel state
        *flags(["sticky_brownout_fault"], 21),
        *flags(
            [
                "sticky_can_warning_fault",
                "sticky_can_bus_off_fault",
                "sticky_hardware_fault",
                "sticky_firmware_fault",
            ],
            23,
        ),
        *flags([f"sticky_channel_{20 + k}_breaker_fault" for k in range(4)], 27),
        *flags(["sticky_has_reset_fault"], 31),
        *flags([f"sticky_channel_{k}_breaker_fault" for k in range(20)], 40),
    ],
)
# PDHFrames.h PDH_version_t: fix, minor, year, hardware minor, major, 24-bit unique id
version = bytes([3, 1, 25, 0, 2, 0x56, 0x34, 0x12])
CASES += [
    Case(8, 5, "PDH", 0x098, name, version, value)
    for name, value in (("firmware_fix", 3), ("firmware_minor", 1), ("firmware_year", 25),
                        ("hardware_minor", 0), ("hardware_major", 2), ("unique_id", 0x123456))
]  # fmt: skip

# REV Pneumatic Hub (type 9, mfr 5), LE bitstream
CASES += le_cases(
    9,
    5,
    "Pneumatic Hub",
    0x060,
    [
        *flags([f"solenoid_{k}" for k in range(16)], 0),
        ("analog_0_voltage", 16, 8, "uint", 0.01961, 0),
        ("analog_1_voltage", 24, 8, "uint", 0.01961, 0),
        # PHFrames.cpp PH_status0_unpack: d4 bits 0-6, d5-d6 channel faults, d7 bits 0-1
        *flags(
            [
                "pressure_switch",
                "brownout_fault",
                "compressor_overcurrent_fault",
                "compressor_open_fault",
                "solenoid_overcurrent_fault",
                "can_warning_fault",
                "hardware_fault",
            ],
            32,
        ),
        *flags([f"solenoid_{k}_fault" for k in range(16)], 40),
        *flags(["compressor_on", "system_enabled", "robot_controller_present"], 56),
        ("compressor_config", 59, 2, "uint", 1, 0),
    ],
)
CASES += le_cases(
    9,
    5,
    "Pneumatic Hub",
    0x061,
    [
        ("voltage", 0, 8, "uint", 0.0625, 4.0),
        ("solenoid_voltage", 8, 12, "uint", 0.0078125, 0),
        ("compressor_current", 32, 8, "uint", A, 0),
        ("solenoid_current", 40, 8, "uint", A, 0),
        # PHFrames.cpp PH_status1_unpack: d6 bits 0-7 and d7 bit 0
        *flags(
            [
                "sticky_brownout_fault",
                "sticky_compressor_overcurrent_fault",
                "sticky_compressor_open_fault",
                "sticky_solenoid_overcurrent_fault",
                "sticky_can_warning_fault",
                "sticky_can_bus_off_fault",
                "sticky_hardware_fault",
                "sticky_firmware_fault",
                "sticky_has_reset_fault",
            ],
            48,
        ),
    ],
)

# CTRE PCM (type 9, mfr 4), allwpilib CTREPCM.cpp union PcmStatus1 (GCC bit fields: the
# first field is the least significant bit): d0 solenoids; d1 bit 0 compressorOn, 1
# stickyFaultFuseTripped, 2 stickyFaultCompCurrentTooHigh, 3 faultFuseTripped, 4
# faultCompCurrentTooHigh, 5 faultHardwareFailure, 6 isCloseloopEnabled, 7
# pressureSwitchEn; d2 battVoltage; d3 solenoidVoltageTop8; d4 compressorCurrentTop6 |
# solenoidVoltageBtm2 << 6; d5 StickyFault_dItooHigh, Fault_dItooHigh, moduleEnabled,
# closedLoopOutput, compressorCurrentBtm4 << 4.
for k in range(8):
    CASES.append(
        Case(9, 4, "PCM", 0x050, f"solenoid_{k}", bytes([1 << k, 0, 0, 0, 0, 0, 0, 0]), True)
    )
    CASES.append(
        Case(9, 4, "PCM", 0x050, f"solenoid_{k}", bytes([0xFF ^ (1 << k)] + [0xFF] * 7), False)
    )
PCM_D1 = [
    "compressor_on",
    "sticky_fault_solenoid_fuse_tripped",
    "sticky_fault_compressor_current_too_high",
    "fault_solenoid_fuse_tripped",
    "fault_compressor_current_too_high",
    "fault_hardware_failure",
    "closed_loop_enabled",
    "pressure_switch",
]
for k, name in enumerate(PCM_D1):
    CASES.append(Case(9, 4, "PCM", 0x050, name, bytes([0, 1 << k, 0, 0, 0, 0, 0, 0]), True))
    CASES.append(Case(9, 4, "PCM", 0x050, name, bytes([0xFF, 0xFF ^ 1 << k] + [0xFF] * 6), False))
PCM_D5 = ["sticky_fault_compressor_shorted", "fault_compressor_shorted", "module_enabled",
          "closed_loop_output"]  # fmt: skip
for k, name in enumerate(PCM_D5):
    CASES.append(Case(9, 4, "PCM", 0x050, name, bytes([0] * 5 + [1 << k, 0, 0]), True))
    CASES.append(
        Case(9, 4, "PCM", 0x050, name, bytes([0xFF] * 5 + [0xFF ^ 1 << k, 0xFF, 0xFF]), False)
    )
CASES.append(Case(9, 4, "PCM", 0x050, "voltage", bytes([0, 0, 177, 0, 0, 0, 0, 0]), 177 * 0.05 + 4))
sol_raw = 0x2A5  # top 8 bits in d3, bottom 2 in d4 bits 6-7
CASES.append(
    Case(9, 4, "PCM", 0x050, "solenoid_voltage",
         bytes([0xFF] * 3 + [sol_raw >> 2, (sol_raw & 3) << 6 | 0x3F, 0xFF, 0xFF, 0xFF]),
         sol_raw * 0.03125)
)  # fmt: skip
# status sol faults 0x51: d0 blacklist; d1 bits 4-7 compressor not connected (sticky, now),
# solenoid jumper (sticky, now)
CASES.append(Case(9, 4, "PCM", 0x051, "solenoid_blacklist", bytes([0xA5, 0xFF]), 0xA5))
for k, name in enumerate(["sticky_fault_compressor_not_connected", "fault_compressor_not_connected",
                          "sticky_fault_solenoid_jumper", "fault_solenoid_jumper"]):  # fmt: skip
    CASES.append(Case(9, 4, "PCM", 0x051, name, bytes([0, 1 << (4 + k)]), True))
    CASES.append(Case(9, 4, "PCM", 0x051, name, bytes([0xFF, 0xFF ^ 1 << (4 + k)]), False))
# compressor amps = ((d4 & 0x3F) << 4 | d5 >> 4) x 0.03125
amps_raw = 0x2D7
CASES.append(
    Case(
        9,
        4,
        "PCM",
        0x050,
        "compressor_current",
        bytes([0xFF] * 4 + [0xC0 | amps_raw >> 4, (amps_raw & 0xF) << 4 | 0xF, 0xFF, 0xFF]),
        amps_raw * 0.03125,
    )
)

# REV SPARK MAX / Flex firmware 25+ (type 2, mfr 5), LE bitstream
CASES += le_cases(
    2,
    5,
    FW25,
    0x2E0,
    [
        ("applied_output", 0, 16, "int", 3.082369457075716e-05, 0),
        ("voltage", 16, 12, "uint", 0.0073260073260073, 0),
        ("current", 28, 12, "uint", 0.0366300366300366, 0),
        ("motor_temperature", 40, 8, "uint", 1, 0),
        *flags(
            [
                "hard_forward_limit",
                "hard_reverse_limit",
                "soft_forward_limit",
                "soft_reverse_limit",
                "inverted",
                "heartbeat_lock",
            ],
            48,
        ),
    ],
)
FAULTS = ["other", "motor_type", "sensor", "can", "temperature", "drv", "esc_eeprom", "firmware"]
WARNINGS = [
    "brownout",
    "overcurrent",
    "esc_eeprom",
    "ext_eeprom",
    "sensor",
    "stall",
    "has_reset",
    "other",
]
CASES += le_cases(
    2,
    5,
    FW25,
    0x2E1,
    flags([f"fault_{n}" for n in FAULTS], 0)
    + flags([f"warning_{n}" for n in WARNINGS], 16)
    + flags([f"sticky_fault_{n}" for n in FAULTS], 24)
    + flags([f"sticky_warning_{n}" for n in WARNINGS], 40)
    + flags(["is_follower"], 48),
)
CASES += [
    Case(2, 5, FW25, 0x2E2, "velocity", struct.pack("<ff", -1234.5, 0.0), -1234.5),
    Case(2, 5, FW25, 0x2E2, "position", struct.pack("<ff", 0.0, 98.25), 98.25),
    Case(2, 5, FW25, 0x2F0, "unique_id", bytes([0x78, 0x56, 0x34, 0x12]), 0x12345678),
]
# REV's spark.public.dbc STATUS_3..9
CASES += le_cases(
    2,
    5,
    FW25,
    0x2E3,
    [
        ("analog_voltage", 0, 10, "uint", 0.0048973607038123, 0),
        ("analog_velocity", 10, 22, "int", 0.007812026887906498, 0),
    ],
)
CASES.append(Case(2, 5, FW25, 0x2E3, "analog_position", struct.pack("<If", 0, -2.5), -2.5))
for api, (vel, pos) in {
    0x2E4: ("external_encoder_velocity", "external_encoder_position"),
    0x2E5: ("duty_cycle_encoder_velocity", "duty_cycle_encoder_position"),
    0x2E9: ("maxmotion_position_setpoint", "maxmotion_velocity_setpoint"),
}.items():
    CASES.append(Case(2, 5, FW25, api, vel, struct.pack("<ff", 12.75, 0.0), 12.75))
    CASES.append(Case(2, 5, FW25, api, pos, struct.pack("<ff", 0.0, -0.5), -0.5))
CASES += le_cases(
    2,
    5,
    FW25,
    0x2E6,
    [
        ("unadjusted_duty_cycle", 0, 16, "uint", 1.541161211566339e-05, 0),
        ("duty_cycle_period", 16, 16, "uint", 1, 0),
        *flags(["duty_cycle_no_signal"], 32),
    ],
)
CASES.append(Case(2, 5, FW25, 0x2E7, "i_accumulation", struct.pack("<ff", 3.5, 0), 3.5))
CASES.append(Case(2, 5, FW25, 0x2E8, "setpoint", struct.pack("<ff", 1500.0, 0), 1500.0))
CASES += le_cases(
    2, 5, FW25, 0x2E8, [*flags(["is_at_setpoint"], 32), ("selected_pid_slot", 33, 4, "uint", 1, 0)]
)
# REV's DBC: BUILD 23|16@0+ (big-endian: d2 high, d3 low); REV's converter readUInt16BE(2)
fw = bytes([25, 3, 0x01, 0x2C, 0, 7])  # 25.3 build 300 (0x012C big-endian), debug 0, hw rev 7
CASES += [
    Case(2, 5, FW25, 0x098, "firmware_major", fw, 25),
    Case(2, 5, FW25, 0x098, "firmware_minor", fw, 3),
    Case(2, 5, FW25, 0x098, "firmware_build", fw, 300),
    Case(2, 5, FW25, 0x098, "debug", bytes([25, 3, 0x01, 0x2C, 1, 7]), 1),
    Case(2, 5, FW25, 0x098, "hardware_revision", fw, 7),
]

# Redux Canandmag (type 7, mfr 14), LE
ROT = 1 / 16384
rel = -123456  # int32 at 0; magnet status 2 bit at 32; uint14 absolute at 34
absolute = 0x2ABC
pos = twos(rel, 32).to_bytes(4, "little") + bytes([0b10 | (absolute & 0x3F) << 2, absolute >> 6])
CASES += [
    Case(7, 14, "Canandmag", 0x01F, "relative_position", pos, rel * ROT),
    Case(7, 14, "Canandmag", 0x01F, "magnet_status", pos, 0b10),
    Case(7, 14, "Canandmag", 0x01F, "absolute_position", pos, absolute * ROT),
]
CASES += le_cases(7, 14, "Canandmag", 0x01E, [("velocity", 0, 22, "int", 1 / 1024, 0)])
# Redux's canandmag.dbc status: faults byte 0, sticky faults byte 1 (bit 0 first, bit 7
# reserved), temperature int8 byte 2
MAG_FAULTS = [
    "power_cycle",
    "can_id_conflict",
    "can_general_error",
    "out_of_temperature_range",
    "hardware_fault",
    "magnet_out_of_range",
    "under_volt",
]
CASES += le_cases(
    7,
    14,
    "Canandmag",
    0x006,
    [
        *flags([f"faults_{n}" for n in MAG_FAULTS], 0),
        *flags([f"sticky_faults_{n}" for n in MAG_FAULTS], 8),
    ],
)
CASES += [
    Case(7, 14, "Canandmag", 0x006, "temperature", bytes([0x81, 0x42, 0xF6]), -10),
    Case(7, 14, "Canandmag", 0x006, "temperature", bytes([0x81, 0x42, 0x23]), 35),
]
# Redux's cananddevice.toml CAN_ID_ERROR (api 0x001): one 64-bit device-unique value
for model, dt in (("Canandmag", 7), ("Canandgyro", 4)):
    CASES.append(
        Case(
            dt,
            14,
            model,
            0x001,
            "addr_value",
            (0x0123456789ABCDEF).to_bytes(8, "little"),
            0x0123456789ABCDEF,
        )
    )

# Redux Canandgyro (type 4, mfr 14), LE
# canandgyro.toml STATUS (api 0x006): faults byte 0, sticky faults byte 1 (types.faults,
# bit 0 first), temperature int16 in 1/256 C at byte 2
GYRO_FAULTS = [
    "power_cycle",
    "can_id_conflict",
    "can_general_error",
    "out_of_temperature_range",
    "hardware_fault",
    "calibrating",
    "angular_velocity_saturation",
    "acceleration_saturation",
]
CASES += le_cases(
    4,
    14,
    "Canandgyro",
    0x006,
    [
        *flags([f"faults_{n}" for n in GYRO_FAULTS], 0),
        *flags([f"sticky_faults_{n}" for n in GYRO_FAULTS], 8),
    ],
)
CASES += [
    Case(4, 14, "Canandgyro", 0x006, "temperature", bytes([0, 0, 0x80, 0x19]), 25.5),
    Case(4, 14, "Canandgyro", 0x006, "temperature", bytes([0, 0, 0x00, 0xFB]), -5.0),
]
CASES += [
    Case(4, 14, "Canandgyro", 0x01F, "yaw", struct.pack("<fh", 1.5, 0), 1.5),
    Case(4, 14, "Canandgyro", 0x01F, "wraps", struct.pack("<fh", 1.5, -3), -3),
]
quat = struct.pack("<hhhh", 32767, -16384, 100, -32767)
for c, raw in zip("wxyz", (32767, -16384, 100, -32767), strict=True):
    CASES.append(Case(4, 14, "Canandgyro", 0x01E, f"quaternion_{c}", quat, raw / 32767))


# Universal heartbeat: the facts' "on the wire" column, one builder per field
def hb(**f: int) -> bytes:
    d = [0] * 8
    d[7] = f.get("match_time", 0)
    mn = f.get("match_number", 0)
    d[6] = mn & 0xFF
    d[5] = mn >> 8 | f.get("replay_number", 0) << 2
    d[4] = (
        f.get("red_alliance", 0)
        | f.get("enabled", 0) << 1
        | f.get("autonomous", 0) << 2
        | f.get("test", 0) << 3
        | f.get("watchdog", 0) << 4
        | f.get("tournament_type", 0) << 5
    )
    month = f.get("month", 0)
    d[3] = f.get("year", 0) | (month & 3) << 6
    sec, minute = f.get("second", 0), f.get("minute", 0)
    d[2] = month >> 2 | f.get("day", 0) << 2 | (sec & 1) << 7
    d[1] = sec >> 1 | (minute & 7) << 5
    d[0] = minute >> 3 | f.get("hour", 0) << 3
    return bytes(d)


HB_FIELDS = {
    "match_time": 201,
    "match_number": 0x2C7,
    "replay_number": 45,
    "red_alliance": 1,
    "enabled": 1,
    "autonomous": 1,
    "test": 1,
    "watchdog": 1,
    "tournament_type": 5,
    "year": 58,
    "month": 11,
    "day": 29,
    "second": 59,
    "minute": 45,
    "hour": 21,
}
BOOL_HB = {"red_alliance", "enabled", "autonomous", "test", "watchdog"}
for name, value in HB_FIELDS.items():
    CASES.append(
        Case(
            1,
            1,
            "Robot controller (roboRIO / SystemCore)",
            0x061,
            name,
            hb(**{name: value}),
            bool(value) if name in BOOL_HB else value,
        )
    )


# --------------------------------------------------------------------------- spec files


@pytest.mark.parametrize("path", SPEC_FILES, ids=lambda p: p.name)
def test_spec_file_matches_schema(path: Path) -> None:
    doc = json.loads(path.read_text())
    jsonschema.Draft202012Validator(SCHEMA).validate(doc)
    assert doc["source"] and doc["revision"] and doc["model"]
    assert load_device_spec(path).frames


def test_schema_itself_is_valid() -> None:
    jsonschema.Draft202012Validator.check_schema(SCHEMA)


def test_builtin_specs_cover_the_facts_devices() -> None:
    pairs = {(d.device_type, d.manufacturer, d.model) for d in REG.devices}
    assert {(8, 4), (8, 5), (9, 4), (9, 5), (2, 5), (7, 14), (4, 14), (1, 1)} == {
        (t, m) for t, m, _ in pairs
    }
    assert len(REG.device_specs(2, 5)) == 2  # SPARK firmware 24 and 25+


def test_every_decoded_signal_has_a_hand_built_case() -> None:
    in_specs = {
        (d.device_type, d.manufacturer, f.api_id, s.name)
        for d in REG.devices
        for f in d.frames
        for s in f.signals
    }
    in_cases = {(c.device_type, c.manufacturer, c.api, c.signal) for c in CASES}
    assert in_specs - in_cases == set(), "signals without a hand-built test"
    assert in_cases - in_specs == set(), "cases for signals no spec has"


@pytest.mark.parametrize(
    "case", CASES, ids=[f"{c.model}-0x{c.api:03X}-{c.signal}-{i}" for i, c in enumerate(CASES)]
)
def test_signal_decodes_hand_built_payload(case: Case) -> None:
    out = REG.decode(case.device_type, case.manufacturer, case.api, case.payload, case.model)
    got = out[case.signal]
    if isinstance(case.expected, bool):
        assert got is case.expected
    else:
        assert not isinstance(got, (bool, str))
        assert got == pytest.approx(case.expected, rel=1e-6, abs=1e-9)


# --------------------------------------------------------------------------- real frames


def test_real_pdp_frame_reads_12_8_volts_20_9_c() -> None:
    data = bytes.fromhex("00 00 00 00 00 ff b0 56")
    arb = 0x08041480
    spec = REG.frame_for_id(arb)
    assert spec is not None and spec.name == "status_3" and spec.model == "PDP"
    out = spec.decode(data)
    assert round(float(out["voltage"]), 1) == 12.8
    assert round(float(out["temperature"]), 1) == 20.9
    assert out["battery_resistance"] == 255
    assert all(out[f"channel_{k}_current"] == 0 for k in range(12, 16))
    assert REG.units(8, 4, 0x052)["voltage"] == "V"


def test_pdp_status_1_worked_example() -> None:
    # a..f = 1, 2, 3, 4, 5, 6 (raw) -> worked out by hand from the facts' formulas:
    # d0 = 1>>2 = 0; d1 = (1&3)<<6 | 2>>4 = 0x40; d2 = (2&0xF)<<4 | 3>>6 = 0x20;
    # d3 = (3&0x3F)<<2 | 4>>8 = 0x0C; d4 = 4; d5 = 5>>2 = 1; d6 = (5&3)<<6 | 6>>4 = 0x40;
    # d7 = (6&0xF)<<4 = 0x60
    data = bytes([0x00, 0x40, 0x20, 0x0C, 0x04, 0x01, 0x40, 0x60])
    out = REG.decode(8, 4, 0x050, data)
    assert [out[f"channel_{k}_current"] for k in range(6)] == [k * 0.125 for k in range(1, 7)]


@pytest.mark.parametrize(
    ("payload", "expected"),
    [
        (
            "b8 4e 0e bc 00 00 00 ff",
            dict(
                match_time=255,
                enabled=False,
                year=60,
                month=10,
                day=3,
                hour=23,
                minute=2,
                second=28,
            ),
        ),
        (
            "39 c7 0e 7d 13 00 00 ff",
            dict(
                red_alliance=True,
                enabled=True,
                watchdog=True,
                year=61,
                month=9,
                day=3,
                hour=7,
                minute=14,
                second=14,
            ),
        ),
        ("39 d7 0e 7d 02 00 00 ff", dict(enabled=True, watchdog=False)),
        (
            "85 ab b0 7a 00 00 00 ff",
            dict(year=58, month=1, day=12, hour=16, minute=45, second=23, enabled=False),
        ),
    ],
)
def test_heartbeat_vectors(payload: str, expected: dict[str, Any]) -> None:
    out = REG.decode(1, 1, 0x061, bytes.fromhex(payload))
    for k, v in expected.items():
        assert out[k] == v, k


@given(st.binary(min_size=8, max_size=8))
def test_heartbeat_spec_agrees_with_heartbeat_json(data: bytes) -> None:
    hb_decoded = decode_heartbeat(data, load_spec().heartbeat_layouts[0])
    out = REG.decode(1, 1, 0x061, data)
    names = {f.name for f in load_spec().heartbeat_layouts[0].fields}
    assert set(out) == names
    for name in names:
        assert out[name] == getattr(hb_decoded, name), name


def test_spark_status_0_worked_example() -> None:
    # applied -0.5 -> raw round(-0.5 / 3.0824e-5) = -16221 = 0xC0A3 (LE: a3 c0);
    # volts 12.0 -> raw 1638 = 0x666; amps 40 A -> raw 1092 = 0x444 at bit 28;
    # d2 = 0x66, d3 = 0x6 | (0x444 & 0xF) << 4 = 0x46, d4 = 0x444 >> 4 = 0x44;
    # temp d5 = 41; d6 = 0b010001: hard forward limit + inverted
    data = bytes([0xA3, 0xC0, 0x66, 0x46, 0x44, 41, 0b010001, 0])
    out = REG.decode(2, 5, 0x2E0, data, FW25)
    # scales exactly as REV's DBC has them (the facts round them to 3.0824e-5 etc.)
    assert out["applied_output"] == pytest.approx(-16221 * 3.082369457075716e-05)
    assert out["voltage"] == pytest.approx(1638 * 0.0073260073260073)
    assert out["current"] == pytest.approx(1092 * 0.0366300366300366)
    assert out["motor_temperature"] == 41
    assert out["hard_forward_limit"] is True and out["inverted"] is True
    assert out["hard_reverse_limit"] is False and out["heartbeat_lock"] is False
    assert REG.units(2, 5, 0x2E0)["current"] == "A"


# --------------------------------------------------------------------------- lookups


def test_spark_0x060_is_picked_by_model() -> None:
    assert REG.frame_for(2, 5, 0x060) is None  # ambiguous without a model
    assert len(REG.candidates(2, 5, 0x060)) == 2
    fw25 = REG.frame_for(2, 5, 0x060, FW25)
    fw24 = REG.frame_for(2, 5, 0x060, FW24)
    assert fw25 is not None and fw25.name == "legacy_status_0" and fw25.period_ms == 1000
    assert fw24 is not None and fw24.name == "status_0" and fw24.period_ms == 10
    assert REG.expected_period_ms(2, 5, 0x060) is None
    assert REG.expected_period_ms(2, 5, 0x060, FW25) == 1000
    assert (
        REG.expected_period_ms(2, 5, 0x060, "spark max / spark flex (firmware 24 or older)") == 10
    )
    # unique to one model: found without a model; a known model uses its own spec only
    assert REG.expected_period_ms(2, 5, 0x2E0) == 10
    assert REG.expected_period_ms(2, 5, 0x2E1) == 250
    assert REG.frame_for(2, 5, 0x061, FW25) is None
    # a model no spec knows (e.g. a roster's free text) falls back to unambiguous apis
    assert REG.expected_period_ms(2, 5, 0x2E0, "NEO 550 on the arm") == 10


def test_periods_from_the_facts() -> None:
    assert REG.expected_period_ms(1, 1, 0x061) == 20  # heartbeat
    assert REG.expected_period_ms(7, 14, 0x01F) == 20  # Canandmag
    assert REG.expected_period_ms(4, 14, 0x01F) == 10  # Canandgyro yaw
    assert REG.expected_period_ms(8, 5, 0x060) == 20  # PDH
    assert REG.period_range_ms(8, 4, 0x050) == (25, 50)  # PDP 25-50 ms
    assert REG.period_range_ms(8, 5, 0x060) == (20, 20)
    assert REG.expected_period_ms(2, 5, 0x098) is None  # requested, not periodic
    assert REG.expected_period_ms(9, 5, 0x060) is None  # periodic, period not documented
    assert REG.expected_period_ms(2, 4, 0x050) is None  # no spec at all
    assert REG.decode(2, 4, 0x050, b"\x00" * 8) == {}
    assert REG.decode(2, 4, 0x2E3, b"\x00" * 8, FW25) == {}  # another manufacturer


@pytest.mark.parametrize("length", range(0, 12))
def test_wrong_payload_lengths_decode_what_fits(length: int) -> None:
    data = bytes(range(1, length + 1))
    out = REG.decode(8, 4, 0x052, data)
    # status 3 fields end in bytes 1, 2, 3, 4, 5 (resistance), 6 (volts), 7 (temp)
    ends = {"channel_12_current": 1, "channel_13_current": 2, "channel_14_current": 3}
    ends |= {"channel_15_current": 4, "battery_resistance": 5, "voltage": 6, "temperature": 7}
    assert set(out) == {n for n, last in ends.items() if last < length}


@given(st.binary(max_size=70))
def test_no_frame_raises_on_any_payload(data: bytes) -> None:
    for dev in REG.devices:
        for f in dev.frames:
            out = f.decode(data)
            assert set(out) <= {s.name for s in f.signals}
            json.dumps(out, allow_nan=False)


# --------------------------------------------------------------------------- engine properties


def one_signal(
    start: int, length: int, order: str, kind: str = "uint", size: int = 8, **extra: Any
) -> FrameSpec:
    doc = {
        "source": "test",
        "revision": "1",
        "device_type": 10,
        "manufacturer": 8,
        "model": "Test",
        "frames": [
            {
                "name": "f",
                "api_class": 1,
                "api_index": 2,
                "length": size,
                "period_ms": None,
                "enabled_by_default": None,
                "periodic": False,
                "signals": [
                    {
                        "name": "x",
                        "start": start,
                        "length": length,
                        "byte_order": order,
                        "type": kind,
                        **extra,
                    }
                ],
            }
        ],
    }
    return parse_device_spec(doc, "test.json").frames[0]


@st.composite
def le_layout(draw: Callable[..., Any]) -> tuple[int, int, int, int]:
    size = draw(st.integers(1, 64))
    length = draw(st.integers(1, min(64, 8 * size)))
    start = draw(st.integers(0, 8 * size - length))
    value = draw(st.integers(0, (1 << length) - 1))
    return size, start, length, value


@given(le_layout(), st.integers(0, (1 << 512) - 1))
def test_le_field_written_bit_by_bit_decodes_back(
    layout: tuple[int, int, int, int], noise: int
) -> None:
    size, start, length, value = layout
    d = bytearray(noise.to_bytes(64, "little")[:size])
    for i in range(length):  # bit start+i of the LE bitstream = bit (n % 8) of d[n // 8]
        n = start + i
        if value >> i & 1:
            d[n // 8] |= 1 << (n % 8)
        else:
            d[n // 8] &= ~(1 << (n % 8)) & 0xFF
    assert one_signal(start, length, "little_endian", size=size).decode(bytes(d))["x"] == value


@st.composite
def be_layout(draw: Callable[..., Any]) -> tuple[int, int, int, int]:
    size = draw(st.integers(1, 64))
    msb_byte = draw(st.integers(0, size - 1))
    msb_bit = draw(st.integers(0, 7))
    room = (size - 1 - msb_byte) * 8 + msb_bit + 1  # bits from the MSB down to d[-1] bit 0
    length = draw(st.integers(1, min(64, room)))
    value = draw(st.integers(0, (1 << length) - 1))
    return size, msb_byte * 8 + msb_bit, length, value


@given(be_layout(), st.integers(0, (1 << 512) - 1))
def test_be_field_written_by_hand_decodes_back(
    layout: tuple[int, int, int, int], noise: int
) -> None:
    size, start, length, value = layout
    # Motorola: walk from the MSB at `start` down the byte, then bit 7 of the next byte
    d = bytearray(noise.to_bytes(64, "little")[:size])
    byte, bit = start // 8, start % 8
    for i in reversed(range(length)):
        if value >> i & 1:
            d[byte] |= 1 << bit
        else:
            d[byte] &= ~(1 << bit) & 0xFF
        byte, bit = (byte, bit - 1) if bit else (byte + 1, 7)
    # the same field seen as a big-endian integer of the whole payload
    lsb = 8 * (size - 1 - start // 8) + start % 8 - length + 1
    assert (int.from_bytes(d, "big") >> lsb) & ((1 << length) - 1) == value
    assert one_signal(start, length, "big_endian", size=size).decode(bytes(d))["x"] == value


@given(st.integers(0, 7), st.integers(1, 8), st.binary(min_size=8, max_size=8))
def test_whole_bytes_le_and_be_are_the_two_byte_orders(first: int, count: int, data: bytes) -> None:
    count = min(count, 8 - first)
    chunk = data[first : first + count]
    le = one_signal(8 * first, 8 * count, "little_endian").decode(data)["x"]
    be = one_signal(8 * first + 7, 8 * count, "big_endian").decode(data)["x"]
    assert le == int.from_bytes(chunk, "little")
    assert be == int.from_bytes(chunk, "big")
    if count == 1:
        assert le == be == data[first]


@given(st.integers(-(1 << 15), (1 << 15) - 1))
def test_signed_le_and_be(value: int) -> None:
    raw = value & 0xFFFF
    le_data = bytes([0xEE, raw & 0xFF, raw >> 8, 0xEE])
    be_data = bytes([0xEE, raw >> 8, raw & 0xFF, 0xEE])
    assert one_signal(8, 16, "little_endian", "int", size=4).decode(le_data)["x"] == value
    assert one_signal(15, 16, "big_endian", "int", size=4).decode(be_data)["x"] == value


@given(st.floats(width=32, allow_nan=False, allow_infinity=False))
def test_float32_both_orders(x: float) -> None:
    assert (
        one_signal(0, 32, "little_endian", "float", size=4).decode(struct.pack("<f", x))["x"] == x
    )
    assert one_signal(7, 32, "big_endian", "float", size=4).decode(struct.pack(">f", x))["x"] == x


def test_float64_and_non_finite_floats_stay_json_safe() -> None:
    f64 = one_signal(0, 64, "little_endian", "float")
    assert f64.decode(struct.pack("<d", -2.5e300))["x"] == -2.5e300
    f32 = one_signal(0, 32, "little_endian", "float", size=4)
    assert f32.decode(struct.pack("<f", math.nan))["x"] == "nan"
    assert f32.decode(struct.pack("<f", -math.inf))["x"] == "-inf"


def test_scale_offset_types_and_enum() -> None:
    assert one_signal(0, 8, "little_endian", scale=2, offset=-10).decode(b"\x07")["x"] == 4
    assert isinstance(one_signal(0, 8, "little_endian", scale=2).decode(b"\x07")["x"], int)
    half = one_signal(0, 8, "little_endian", scale=0.5).decode(b"\x07")["x"]
    assert half == 3.5 and isinstance(half, float)
    named = one_signal(0, 2, "little_endian", enum={"0": "off", "2": "on"})
    assert named.decode(b"\x02")["x"] == "on"
    assert named.decode(b"\x01")["x"] == 1  # no name: the number
    signed_named = one_signal(0, 8, "little_endian", "int", enum={"-1": "invalid"})
    assert signed_named.decode(b"\xff")["x"] == "invalid"
    assert signed_named.decode(b"\xfe")["x"] == -2


def test_unit_lookup() -> None:
    assert one_signal(0, 8, "little_endian", unit="rpm").units() == {"x": "rpm"}
    assert one_signal(0, 8, "little_endian").units() == {}


#: A physical quantity by its name; analog sensors read what the sensor wired to them
#: measures (their unit is the team's conversion), so no unit is claimed for them.
QUANTITY_WORDS = ("velocity", "position", "current", "voltage", "temperature", "angle")
UNIT_DEPENDS_ON_SENSOR = {"analog_velocity", "analog_position"}


def test_every_physical_quantity_in_the_frame_specs_has_a_unit() -> None:
    """Issue 16: "velocity/position without units". Every signal of the shipped frame
    specs that names a physical quantity says its unit (the dashboard and REST show it)."""
    without = [
        f"{path.name}:{frame['name']}.{signal['name']}"
        for path in sorted((shared_dir() / "frc" / "frames").glob("*.json"))
        for frame in json.loads(path.read_text())["frames"]
        for signal in frame["signals"]
        if signal.get("type") != "bool"
        and any(word in signal["name"] for word in QUANTITY_WORDS)
        and signal["name"] not in UNIT_DEPENDS_ON_SENSOR
        and not signal.get("unit")
    ]
    assert without == []
    assert REG.units(2, 5, 0x2E4) == {
        "external_encoder_velocity": "rpm",
        "external_encoder_position": "rot",
    }


def test_a_big_frame_decodes_the_same_every_time() -> None:
    """The PDH's 18-signal frame, decoded 2,000 times (its speed is measured in
    bench/pipeline_bench.py, never asserted here): the same values every time."""
    spec = REG.frame_for(8, 5, 0x063)
    assert spec is not None
    data = bytes(range(8))
    first = spec.decode(data)
    assert len(first) >= 10
    assert all(spec.decode(data) == first for _ in range(2000))


# --------------------------------------------------------------------------- encoder round trip


@pytest.mark.parametrize("path", SPEC_FILES, ids=lambda p: p.name)
def test_encoder_round_trips_every_builtin_frame(path: Path) -> None:
    for f in load_device_spec(path).frames:
        if not f.signals:
            continue
        values: dict[str, float | int | bool] = {}
        for k, s in enumerate(f.signals):
            if s.type == "bool":
                values[s.name] = k % 2 == 0
            elif s.type == "float":
                values[s.name] = 0.25 * (k + 1)
            else:
                top = (1 << (s.length - 1)) - 1
                values[s.name] = (k * 37 % max(top, 1)) * s.scale + s.offset
        out = f.decode(f.encode(values))
        for name, v in values.items():
            assert out[name] == pytest.approx(v), (f.name, name)


def test_encoder_rejects_values_that_do_not_fit() -> None:
    f = one_signal(0, 4, "little_endian", size=1)
    with pytest.raises(ValueError, match="does not fit"):
        f.encode({"x": 16})
    with pytest.raises(ValueError, match="no signal"):
        f.encode({"y": 1})


# --------------------------------------------------------------------------- user spec files


def user_doc(**frame_changes: Any) -> dict[str, Any]:
    return {
        "source": "team 9999 arm controller",
        "revision": "1",
        "device_type": 10,
        "manufacturer": 8,
        "model": "Arm board",
        "frames": [
            {
                "name": f"status_{k}",
                "api_class": 1,
                "api_index": k,
                "length": 8,
                "period_ms": 20,
                "enabled_by_default": True,
                "periodic": True,
                "signals": [
                    {
                        "name": "angle",
                        "start": 0,
                        "length": 16,
                        "byte_order": "little_endian",
                        "type": "int",
                        "scale": 0.01,
                        "unit": "deg",
                    },
                    {
                        "name": "limit",
                        "start": 16,
                        "length": 1,
                        "byte_order": "little_endian",
                        "type": "bool",
                    },
                ],
            }
            for k in range(3)
        ],
    }


def write(tmp: Path, doc: Any, name: str = "arm.json") -> Path:
    d = tmp / "robot_specs"
    d.mkdir(exist_ok=True)
    (d / name).write_text(json.dumps(doc))
    return d


def problems_for(tmp_path: Path, doc: Any) -> str:
    d = write(tmp_path, doc)
    with pytest.raises(FrameSpecError) as info:
        load_frame_specs([d])
    return str(info.value)


def test_user_spec_loads_and_decodes(tmp_path: Path) -> None:
    reg = load_frame_specs([write(tmp_path, user_doc())])
    # angle -12.34 deg -> raw -1234 = 0xFB2E (LE: 2e fb); limit bit 16 = d2 bit 0
    out = reg.decode(10, 8, 0x011, bytes([0x2E, 0xFB, 0x01, 0, 0, 0, 0, 0]))
    assert out["angle"] == pytest.approx(-12.34) and out["limit"] is True
    assert reg.units(10, 8, 0x011) == {"angle": "deg"}
    assert reg.expected_period_ms(10, 8, 0x012) == 20
    assert reg.expected_period_ms(8, 4, 0x052) == 25  # built-ins still there


def test_user_error_names_file_and_field(tmp_path: Path) -> None:
    doc = user_doc()
    doc["frames"][2]["signals"][0]["length"] = 65
    msg = problems_for(tmp_path, doc)
    assert (
        f"{tmp_path / 'robot_specs' / 'arm.json'}: frames[2].signals[0].length: must be 1..64"
        in msg
    )


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        (
            lambda d: d["frames"][0]["signals"][1].pop("byte_order"),
            "frames[0].signals[1].byte_order: missing required field",
        ),
        (
            lambda d: d["frames"][1]["signals"][0].update(byte_order="motorola"),
            'frames[1].signals[0].byte_order: must be one of "little_endian", "big_endian"',
        ),
        (lambda d: d["frames"][0].update(api_class=64), "frames[0].api_class: must be 0..63"),
        (
            lambda d: d["frames"][0]["signals"][0].update(units="deg"),
            "frames[0].signals[0]: unknown field: 'units' was unexpected",
        ),
        (
            lambda d: d["frames"][0]["signals"][0].update(name="Angle"),
            "frames[0].signals[0].name: must match",
        ),
        (lambda d: d.update(device_type="ten"), "device_type: must be integer"),
        (lambda d: d.pop("revision"), "revision: missing required field"),
        (
            lambda d: d["frames"][1]["signals"][0].update(start=56),
            "frames[1].signals[0].start: the signal reaches byte 8, beyond a 8-byte frame",
        ),
        (
            lambda d: d["frames"][1].update(length=2),
            "frames[1].signals[1].start: the signal reaches byte 2, beyond a 2-byte frame",
        ),
        (
            lambda d: d["frames"][2]["signals"][1].update(name="angle"),
            "frames[2].signals[1].name: duplicate signal name 'angle'",
        ),
        (
            lambda d: d["frames"][2].update(api_index=0),
            "frames[2]: api 0x010 already defined by frames[0]",
        ),
        (
            lambda d: d["frames"][2].update(name="status_0"),
            "frames[2].name: duplicate frame name 'status_0'",
        ),
        (
            lambda d: d["frames"][0]["signals"][0].update(type="float"),
            "frames[0].signals[0].length: a float must be 32 or 64 bits",
        ),
        (
            lambda d: d["frames"][0]["signals"][0].update(type="bool"),
            "frames[0].signals[0].length: a bool must be 1 bit",
        ),
        (
            lambda d: d["frames"][0]["signals"][0].update(scale=0),
            "frames[0].signals[0].scale: must not be 0",
        ),
        (lambda d: d["frames"][0].update(api_hex="0x011"), "frames[0].api_hex: 0x011 disagrees"),
        (
            lambda d: d["frames"][0]["signals"][1].update(enum={"2": "x"}),
            "frames[0].signals[1].enum.2: value does not fit in 1 bits",
        ),
        (
            lambda d: d["frames"][0].update(period_max_ms=5),
            "frames[0].period_max_ms: must be >= period_ms",
        ),
    ],
)
def test_user_spec_errors(
    tmp_path: Path, change: Callable[[dict[str, Any]], object], expected: str
) -> None:
    doc = user_doc()
    change(doc)
    msg = problems_for(tmp_path, doc)
    path = tmp_path / "robot_specs" / "arm.json"
    assert f"{path}: {expected}" in msg, msg


def test_user_spec_bad_json_and_missing_dir(tmp_path: Path) -> None:
    d = tmp_path / "robot_specs"
    d.mkdir()
    (d / "arm.json").write_text('{"source": "x",\n  "revision": }')
    with pytest.raises(FrameSpecError, match=r"arm\.json: line 2 column 15: invalid JSON"):
        load_frame_specs([d])
    with pytest.raises(FrameSpecError, match="nowhere: not a directory"):
        load_frame_specs([tmp_path / "nowhere"])


def test_all_bad_files_are_reported_at_once(tmp_path: Path) -> None:
    bad1, bad2 = user_doc(), user_doc()
    bad1["frames"][0]["length"] = 99
    bad2["model"] = "Other"
    bad2["frames"][1]["signals"][0]["length"] = 0
    d = write(tmp_path, bad1, "a.json")
    write(tmp_path, bad2, "b.json")
    with pytest.raises(FrameSpecError) as info:
        load_frame_specs([d])
    assert len(info.value.problems) == 2
    assert "a.json: frames[0].length: must be 0..64" in info.value.problems[0]
    assert "b.json: frames[1].signals[0].length: must be 1..64" in info.value.problems[1]


def test_duplicate_model_in_one_dir_is_an_error(tmp_path: Path) -> None:
    d = write(tmp_path, user_doc(), "a.json")
    write(tmp_path, user_doc(), "b.json")
    with pytest.raises(
        FrameSpecError, match=r"b\.json: model: 'Arm board' .* already defined by .*a\.json"
    ):
        load_frame_specs([d])


def test_user_spec_overrides_a_builtin_model_and_adds_models(tmp_path: Path) -> None:
    pdh = json.loads((builtin_frames_dir() / "rev_pdh.json").read_text())
    pdh["frames"] = [f for f in pdh["frames"] if f["api_index"] == 4]
    pdh["frames"][0]["period_ms"] = 40
    d = write(tmp_path, pdh, "my_pdh.json")
    other = user_doc()
    other.update(device_type=8, manufacturer=5, model="PDH prototype")
    write(tmp_path, other, "proto.json")
    reg = load_frame_specs([d])
    assert reg.expected_period_ms(8, 5, 0x064, "PDH") == 40
    assert reg.frame_for(8, 5, 0x060, "PDH") is None  # replaced whole
    assert reg.frame_for(8, 5, 0x010, "PDH prototype") is not None
    assert {s.model for s in reg.device_specs(8, 5)} == {"PDH", "PDH prototype"}
    assert load_frame_specs().expected_period_ms(8, 5, 0x064) == 20  # built-in untouched


def test_builtin_signals_do_not_overlap() -> None:
    for dev in REG.devices:
        for f in dev.frames:
            used: dict[int, str] = {}
            for s in f.signals:
                for bit in s.wire_bits():
                    assert bit not in used, f"{dev.path}: {f.name}: {s.name} overlaps {used[bit]}"
                    used[bit] = s.name
