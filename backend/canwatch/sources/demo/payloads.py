"""Payload builders: each stream's physical values, packed by its frame spec's encoder.

The demo states no bit layouts. A value builder returns a dict of signal name ->
physical value (volts, amps, rotations, flags, enum names) read from the physics; the
frame spec that the monitor decodes with (``shared/frc/frames/*.json``, found by device
type, manufacturer, api id and model once per run) encodes it through
:meth:`~canwatch.decode.signals.FrameSpec.encoder`, saturating like a device does.
Counters (positions, yaw) roll over instead (:data:`ROLL_OVER`). So the demo and the
decoders cannot disagree about a layout.

CTRE Phoenix 6 frames have no public layouts: their stand-ins are frame specs in the
same format in ``standins/`` beside this file. They are INVENTED, loaded only here and
never by the monitor (they are not in ``shared/frc/frames``), so the dashboard shows
those devices by id only, as it would a real robot's.

Two payloads have no layout to encode: the undocumented NI frame (a constant seeded
pattern, as an unknown status would look) and the SPARK's legacy status 0 (documented as
dummy content; its spec has no signals, so it encodes to zeros).

Adding a stream: a frame spec with its layout (built-in, or a stand-in here), a
``DemoStream`` in ``devices.py`` and an entry in its family's method below.
"""

from __future__ import annotations

import datetime as dt
import math
import random
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import lru_cache, partial
from pathlib import Path

from canwatch.decode.signals import (
    FrameSpec,
    FrameSpecRegistry,
    Value,
    load_frame_specs,
    load_spec_dir,
)
from canwatch.sources.demo.devices import (
    BUSES,
    CANCODERS,
    INVERTED_SPARKS,
    TALONS,
    DemoDevice,
    DemoStream,
    Family,
)
from canwatch.sources.demo.physics import DRIVE_FREE_RPS, LOW_CHANNEL_AMPS, Physics
from canwatch.sources.demo.script import (
    CYCLE_US,
    RED_ALLIANCE,
    REPLAY_NUMBER,
    TOURNAMENT_TYPE,
    US,
    match_number_for_cycle,
    match_phase_at,
    match_time_at,
)

STANDINS_DIR = Path(__file__).resolve().parent / "standins"

Values = Mapping[str, Value]
#: log offset (us) -> the payload
Builder = Callable[[int], bytes]


@dataclass(frozen=True, slots=True)
class Reused:
    """A value builder that returns the very same mapping while its values stay the
    same (the heartbeat's, cached per second): each mapping is encoded once."""

    values: Callable[[int], Values]


#: What a family gives for one api id: a value builder (log offset us -> values), values
#: that never change (encoded once), or opaque bytes (a frame with no layout).
Content = Callable[[int], Values] | Reused | Values | bytes

#: Signals that are counters: they roll over (two's complement) rather than saturate.
ROLL_OVER: dict[tuple[Family, int], tuple[str, ...]] = {
    ("canandmag", 0x01F): ("relative_position", "absolute_position"),
    ("talonfx", 0x160): ("position",),
    ("pigeon2", 0x1A0): ("yaw",),
    ("cancoder", 0x1C2): ("position",),
}

_PDH_CHANNELS = tuple(f"channel_{c}_current" for c in range(24))
# Pitch / roll / lateral noise (raw steps of the stand-ins' 1/256 deg, 1/2048 g fields).
_TILT_DEG = 150 / 256
_ACCEL_G = 80 / 2048


@lru_cache(maxsize=1)
def standin_specs() -> FrameSpecRegistry:
    """The demo's invented CTRE layouts (checked against the schema by the tests)."""
    return FrameSpecRegistry(load_spec_dir(STANDINS_DIR, schema=False))


def frame_spec(device: DemoDevice, stream: DemoStream) -> FrameSpec:
    """The spec that lays out one of the demo's streams (stand-in or built-in)."""
    registry = standin_specs() if device.standin else load_frame_specs()
    spec = registry.frame_for(device.device_type, device.manufacturer, stream.api_id, device.model)
    if spec is None:
        raise LookupError(f"{device.key}: no frame spec for api 0x{stream.api_id:03X}")
    if spec.length is not None and spec.length != stream.dlc:
        raise ValueError(f"{device.key}: api 0x{stream.api_id:03X} is {spec.length} bytes")
    return spec


class Payloads:
    """The value builders of one generation run, reading its physics and RNG.

    Random draws happen in the order the frames are built, so keep each builder's
    draws (``rnd()``, ``getrandbits``) in the order they are written: a seed must give
    the same frames byte for byte.
    """

    def __init__(self, phys: Physics, rng: random.Random, start_time: float) -> None:
        self.phys = phys
        self.rng = rng
        self.rnd = rng.random
        self.start_time = start_time
        self.hb_prev_enabled = [False] * len(BUSES)
        self.hb_cache: dict[tuple[int, int, int, str, bool], Values] = {}
        self._families: dict[Family, Callable[[DemoDevice, int], dict[int, Content]]] = {
            "heartbeat": self._heartbeat,
            "ni": self._ni,
            "pdh": self._pdh,
            "spark": self._spark,
            "ph": self._ph,
            "canandmag": self._canandmag,
            "talonfx": self._talonfx,
            "pigeon2": self._pigeon2,
            "cancoder": self._cancoder,
        }

    def builder(self, device: DemoDevice, stream: DemoStream, uid: int) -> Builder:
        """``t_us -> payload`` for one stream; ``uid`` is the device's seeded serial."""
        content = self._families[device.family](device, uid)[stream.api_id]
        if isinstance(content, bytes):
            payload = content
        else:
            wrap = ROLL_OVER.get((device.family, stream.api_id), ())
            encode = frame_spec(device, stream).encoder(stream.dlc, overflow="saturate", wrap=wrap)
            if isinstance(content, Reused):
                return _reusing(encode, content.values)
            if callable(content):
                return partial(_build, encode, content)
            payload = encode(content)
        if len(payload) != stream.dlc:
            raise ValueError(f"{device.key}: api 0x{stream.api_id:03X} payload is not its dlc")
        return constant(payload)

    # ---------------------------------------------------------------- families
    # Each returns {api id: content} for one device.

    def _heartbeat(self, device: DemoDevice, _uid: int) -> dict[int, Content]:
        return {0x061: Reused(partial(self._heartbeat_values, BUSES.index(device.bus)))}

    def _ni(self, _device: DemoDevice, uid: int) -> dict[int, Content]:
        # Content undocumented; a constant seeded pattern like an unknown status.
        return {0x062: uid.to_bytes(4, "little") + bytes(3)}

    def _pdh(self, _device: DemoDevice, _uid: int) -> dict[int, Content]:
        six = {
            0x060 + k: partial(self._pdh_six, _PDH_CHANNELS[6 * k : 6 * k + 6], 6 * k)
            for k in range(3)
        }
        return {**six, 0x063: self._pdh3, 0x064: self._pdh4}

    def _spark(self, device: DemoDevice, uid: int) -> dict[int, Content]:
        n = device.device_number
        return {
            0x2E0: partial(self._spark_status0, n, n in INVERTED_SPARKS),
            0x2E1: partial(self._spark_status1, device.key),
            0x2E2: partial(self._spark_status2, n),
            0x060: {},  # legacy status 0: "dummy content, so old software sees it"
            0x2F0: {"unique_id": uid},
        }

    def _ph(self, _device: DemoDevice, _uid: int) -> dict[int, Content]:
        return {0x060: self._ph0, 0x061: self._ph1}

    def _canandmag(self, _device: DemoDevice, _uid: int) -> dict[int, Content]:
        return {0x01F: self._mag_position, 0x01E: self._mag_velocity, 0x006: self._mag_status}

    def _talonfx(self, device: DemoDevice, uid: int) -> dict[int, Content]:
        i = TALONS.index(device.device_number)
        return {
            0x160: partial(self._talon0, i),
            0x161: partial(self._talon1, i),
            0x162: partial(self._talon2, i),
            0x163: partial(self._talon3, i),
            0x164: _version(uid),
        }

    def _pigeon2(self, _device: DemoDevice, uid: int) -> dict[int, Content]:
        return {
            0x1A0: self._pigeon0,
            0x1A1: self._pigeon1,
            0x1A2: self._pigeon2_accel,
            0x1A3: self._pigeon3,
            0x1A4: _version(uid),
        }

    def _cancoder(self, device: DemoDevice, uid: int) -> dict[int, Content]:
        i = CANCODERS.index(device.device_number)
        return {
            0x1C0: partial(self._cancoder0, i),
            0x1C1: self._cancoder1,
            0x1C2: partial(self._cancoder2, i),
            0x1C3: _version(uid),
        }

    # ---------------------------------------------------------------- values

    def _heartbeat_values(self, bus_index: int, t_us: int) -> Values:
        cycle, ct_us = divmod(t_us, CYCLE_US)
        ct = ct_us / US
        phase = match_phase_at(ct)
        enabled = phase.enabled
        # The first heartbeat of an enable has watchdog 0 (seen on real robots).
        watchdog = enabled and self.hb_prev_enabled[bus_index]
        self.hb_prev_enabled[bus_index] = enabled
        second = math.floor(self.start_time + t_us / US)
        # Fifty heartbeats a second share their fields: work each combination out once.
        key = (second, match_time_at(ct), cycle, phase.name, watchdog)
        values = self.hb_cache.get(key)
        if values is None:
            utc = dt.datetime.fromtimestamp(second, dt.UTC)
            values = {
                "match_time": key[1],
                "match_number": match_number_for_cycle(cycle),
                "replay_number": REPLAY_NUMBER,
                "red_alliance": RED_ALLIANCE,
                "enabled": enabled,
                "autonomous": phase.autonomous,
                "test": False,
                "watchdog": watchdog,
                "tournament_type": TOURNAMENT_TYPE,
                "year": (utc.year - 1900) % 64,
                "month": utc.month - 1,
                "day": utc.day,
                "hour": utc.hour,
                "minute": utc.minute,
                "second": utc.second,
            }
            if len(self.hb_cache) > 64:  # only the current second is ever asked again
                self.hb_cache.clear()
            self.hb_cache[key] = values
        return values

    # Measurement noise: uniform in [-a, a), drawn from the run's one RNG (deterministic).
    def _pdh_six(self, names: tuple[str, ...], first: int, _t: int) -> Values:
        ch = self.phys.pdh_amps[first : first + 6]
        rnd = self.rnd
        return {
            name: abs(a + (rnd() - 0.5) * 0.2) if a else 0
            for name, a in zip(names, ch, strict=True)
        }

    def _pdh3(self, _t: int) -> Values:
        rnd = self.rnd
        return {  # channels 18, 19 unused (0 A)
            name: a + (rnd() - 0.5) * 0.1
            for name, a in zip(_PDH_CHANNELS[20:], LOW_CHANNEL_AMPS, strict=True)
        }

    def _pdh4(self, _t: int) -> Values:
        p = self.phys
        return {
            "voltage": p.volts + (self.rnd() - 0.5) * 0.04,
            "system_enable": p.alive0,  # as the hub sees the heartbeat
            "switchable_channel_on": True,  # the LEDs
            "total_current": p.total_amps,
            "brownout": p.brownout,
        }

    def _spark_status0(self, n: int, inverted: bool, _t: int) -> Values:
        p = self.phys
        duty, amps, _rpm, _pos = p.spark[n]
        rnd = self.rnd
        amps = abs(amps + (rnd() - 0.5) * 0.16)
        return {
            "applied_output": duty,
            "voltage": p.volts - 0.01 * amps + (rnd() - 0.5) * 0.03,
            "current": amps,
            "motor_temperature": p.spark_temp[n],
            "inverted": inverted,
            "heartbeat_lock": True,  # locked onto the FRC heartbeat
        }

    def _spark_status1(self, key: str, _t: int) -> Values:
        # A sticky CAN fault once the device has dropped off the bus this match; the
        # brownout warning while the battery sags; has reset once it rebooted.
        p = self.phys
        reset = key in p.has_reset
        return {
            "sticky_fault_can": key in p.dropped_out,
            "warning_brownout": p.brownout,
            "warning_has_reset": reset,
            "sticky_warning_has_reset": reset,
        }

    def _spark_status2(self, n: int, _t: int) -> Values:
        _duty, _amps, rpm, pos = self.phys.spark[n]
        return {"velocity": rpm + (self.rnd() - 0.5), "position": pos}

    def _ph0(self, _t: int) -> Values:
        p = self.phys
        on = p.alive0  # the hub drops all outputs while disabled
        return {
            # Double solenoid on channels 0/1.
            "solenoid_0": on and p.deployed,
            "solenoid_1": on and not p.deployed,
            # REV analog pressure sensor
            "analog_0_voltage": 5.0 * (0.004 * p.pressure + 0.1) + (self.rnd() - 0.5) * 0.02,
            "pressure_switch": p.pressure < 115.0,  # the system is not full
            "compressor_on": p.compressor,
            "system_enabled": on,
        }

    def _ph1(self, _t: int) -> Values:
        p = self.phys
        rnd = self.rnd
        comp = p.compressor_amps + (rnd() - 0.5) * 0.4 if p.compressor else 0.0
        return {
            "voltage": p.volts - 0.05,
            "solenoid_voltage": 12.0 + (rnd() - 0.5) * 0.06,
            "compressor_current": comp,
            "solenoid_current": p.solenoid_amps,
        }

    def _mag_position(self, _t: int) -> Values:
        p = self.phys
        rotations = p.arm_pos / (2 * math.pi)
        return {
            "relative_position": rotations,
            "magnet_status": 0,  # in range
            "absolute_position": (rotations + p.arm_abs_offset) % 1.0,
        }

    def _mag_velocity(self, _t: int) -> Values:
        rps = self.phys.arm_vel / (2 * math.pi)
        return {"velocity": rps + (self.rnd() - 0.5) * 0.004}

    def _mag_status(self, _t: int) -> Values:
        return {"temperature": 31 + (self.rnd() - 0.5) * 1.2}

    # Stand-ins (invented layouts). Values follow the physics so they change slowly and
    # plausibly.
    def _talon0(self, i: int, _t: int) -> Values:
        p = self.phys
        return {
            "position": p.drive_pos[i],
            "velocity": p.drive_rps[i],
            "duty_cycle": p.drive_duty[i],
        }

    def _talon1(self, i: int, _t: int) -> Values:
        p = self.phys
        amps = p.drive_amps[i]
        rnd = self.rnd
        return {
            "supply_voltage": p.volts + (rnd() - 0.5) * 0.04,
            "stator_current": amps * 1.4 + (rnd() - 0.5) * 0.2,
            "supply_current": amps,
            "torque_current": amps if p.drive_duty[i] >= 0 else -amps,
        }

    def _talon2(self, i: int, _t: int) -> Values:
        p = self.phys
        temp = p.talon_temp[i]
        return {
            "device_temperature": temp,
            "processor_temperature": temp + 8,
            "control_mode": "duty_cycle" if p.enabled else "disabled",
            "closed_loop_error_magnitude": abs(p.drive_lag[i]),
            "noise": self.rng.getrandbits(4),
        }

    def _talon3(self, i: int, _t: int) -> Values:
        p = self.phys
        return {
            "closed_loop_error": p.drive_lag[i],
            "closed_loop_reference": p.drive_duty[i] * DRIVE_FREE_RPS,
        }

    def _pigeon0(self, _t: int) -> Values:
        rnd = self.rnd
        return {
            "yaw": math.degrees(self.phys.yaw),
            "pitch": (rnd() - 0.5) * _TILT_DEG,  # ~0.3 deg
            "roll": (rnd() - 0.5) * _TILT_DEG,
        }

    def _pigeon1(self, _t: int) -> Values:
        rnd = self.rnd
        yaw_rate = math.degrees(self.phys.omega) + (rnd() - 0.5) * 0.8
        return {
            "angular_velocity_x": rnd() - 0.5,
            "angular_velocity_y": rnd() - 0.5,
            "angular_velocity_z": yaw_rate,
        }

    def _pigeon2_accel(self, _t: int) -> Values:
        rnd = self.rnd
        return {
            "acceleration_x": (rnd() - 0.5) * _ACCEL_G,
            "acceleration_y": (rnd() - 0.5) * _ACCEL_G,
            "acceleration_z": 1.0 + (rnd() - 0.5) * 0.02,  # 1 g on z
        }

    def _pigeon3(self, _t: int) -> Values:
        return {
            "temperature": 33.0 + (self.rnd() - 0.5) * 0.4,
            "supply_voltage": self.phys.volts,
        }

    def _cancoder0(self, i: int, _t: int) -> Values:
        p = self.phys
        return {
            "absolute_position": (p.angle[i] / (2 * math.pi) + p.cancoder_offset[i] + 0.5) % 1.0
            - 0.5,
            "velocity": p.steer_rate[i] / (2 * math.pi),
        }

    def _cancoder1(self, _t: int) -> Values:
        return {"supply_voltage": self.phys.volts - 0.3, "magnet_health": "green"}

    def _cancoder2(self, i: int, _t: int) -> Values:
        p = self.phys
        return {"position": p.angle[i] / (2 * math.pi) + p.cancoder_offset[i]}


def _version(uid: int) -> Values:
    """The stand-ins' faults / version frame: no faults, firmware 25.3.<seeded build>."""
    return {"version_major": 25, "version_minor": 3, "version_build": uid & 0xFFFF}


def _build(encode: Callable[[Values], bytes], values: Callable[[int], Values], t: int) -> bytes:
    return encode(values(t))


def _reusing(encode: Callable[[Values], bytes], values: Callable[[int], Values]) -> Builder:
    last_values: Values | None = None
    last_payload = b""

    def build(t: int) -> bytes:
        nonlocal last_values, last_payload
        v = values(t)
        if v is not last_values:
            last_values, last_payload = v, encode(v)
        return last_payload

    return build


def constant(payload: bytes) -> Builder:
    """A builder that always sends ``payload``."""
    return partial(_constant, payload)


def _constant(payload: bytes, _t: int) -> bytes:
    return payload
