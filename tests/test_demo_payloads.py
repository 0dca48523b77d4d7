"""The demo robot's payloads against the monitor's decoders: the same numbers.

The demo packs physical values through the frame specs; here its payloads are decoded
by the monitor's registry (``load_frame_specs()``, the built-in specs only) and
compared with the physics state they came from. The run's RNG is replaced by one whose
``random()`` is always 0.5, which zeroes the measurement noise (every noise term is
``(rnd() - 0.5) * a``), so the expected values follow from the physics alone.
"""

from __future__ import annotations

import math
import random

import pytest

from canwatch.decode.signals import FrameSpecRegistry, Value, load_frame_specs
from canwatch.sources.demo import DEMO_DEVICES, DemoRobot
from canwatch.sources.demo.devices import DemoDevice, DemoStream
from canwatch.sources.demo.payloads import Builder, Payloads, standin_specs
from canwatch.sources.demo.physics import SIM_DT_US, Physics

MONITOR = load_frame_specs()
T0 = 1_700_000_000.0


class NoNoise(random.Random):
    def random(self) -> float:
        return 0.5


def device(key: str) -> DemoDevice:
    return next(d for d in DEMO_DEVICES if d.key == key)


def stream(d: DemoDevice, api: int) -> DemoStream:
    return next(s for s in d.streams if s.api_id == api)


class Robot:
    """Physics and payload builders without the scheduler, stepped by hand."""

    def __init__(self) -> None:
        rng = NoNoise(1)
        self.phys = Physics(rng)
        self.payloads = Payloads(self.phys, rng, T0)
        self.t = 0
        self.builders: dict[tuple[str, int], Builder] = {}

    def run_to(self, seconds: float) -> None:
        end = round(seconds * 1_000_000)
        while self.t <= end:
            self.phys.step(self.t)
            self.t += SIM_DT_US

    def payload(self, key: str, api: int) -> bytes:
        d = device(key)
        s = stream(d, api)
        if (key, api) not in self.builders:
            self.builders[(key, api)] = self.payloads.builder(d, s, uid=0x12345678)
        data = self.builders[(key, api)](self.t)
        assert len(data) == s.dlc
        return data

    def decode(self, key: str, api: int, registry: FrameSpecRegistry = MONITOR) -> dict[str, Value]:
        d = device(key)
        values = registry.decode(
            d.device_type, d.manufacturer, api, self.payload(key, api), d.model
        )
        assert values, f"nothing of {key} 0x{api:03X} decodes"
        return values


# Moments of one match: pre-match, autonomous, teleop while SPARK 12 is cut off, teleop.
MOMENTS = (3.0, 12.0, 60.7, 101.3)


@pytest.fixture(params=MOMENTS, ids=lambda t: f"{t}s")
def robot(request: pytest.FixtureRequest) -> Robot:
    r = Robot()
    r.run_to(request.param)
    return r


def test_pdh_voltage_and_currents(robot: Robot) -> None:
    p = robot.phys
    status4 = robot.decode("pdh1", 0x064)
    assert status4["voltage"] == pytest.approx(p.volts, abs=0.0078125 / 2)
    assert status4["total_current"] == pytest.approx(p.total_amps, abs=1.0)
    assert status4["system_enable"] is p.alive0
    assert status4["switchable_channel_on"] is True
    for api, first in ((0x060, 0), (0x061, 6), (0x062, 12)):
        values = robot.decode("pdh1", api)
        for c in range(first, first + 6):
            assert values[f"channel_{c}_current"] == pytest.approx(p.pdh_amps[c], abs=0.0625)
    low = robot.decode("pdh1", 0x063)
    assert [low[f"channel_{c}_current"] for c in (20, 21, 22, 23)] == pytest.approx(
        [1.8, 0.7, 0.35, 1.2], abs=0.0625 / 2
    )


@pytest.mark.parametrize("n", [1, 2, 3, 4, 11, 12])
def test_spark_status_0_and_2(robot: Robot, n: int) -> None:
    p = robot.phys
    duty, amps, rpm, pos = p.spark[n]
    s0 = robot.decode(f"spark{n}", 0x2E0)
    assert s0["applied_output"] == pytest.approx(duty, abs=3.0824e-5 / 2)
    assert s0["current"] == pytest.approx(abs(amps), abs=0.03663 / 2)
    assert s0["voltage"] == pytest.approx(p.volts - 0.01 * abs(amps), abs=0.007326 / 2)
    assert s0["motor_temperature"] == round(p.spark_temp[n])
    assert s0["inverted"] is (n in (2, 4))
    assert s0["heartbeat_lock"] is True
    s2 = robot.decode(f"spark{n}", 0x2E2)
    assert s2["velocity"] == pytest.approx(rpm, rel=1e-6, abs=1e-3)
    assert s2["position"] == pytest.approx(pos, rel=1e-6, abs=1e-6)


def test_spark_sticky_can_fault_after_the_dropout(robot: Robot) -> None:
    # SPARK 12 is cut off 60.0 - 61.5 s: a sticky CAN fault from then to the match end.
    expected = robot.t / 1e6 >= 61.5
    assert robot.decode("spark12", 0x2E1)["sticky_fault_can"] is expected
    assert robot.decode("spark11", 0x2E1)["sticky_fault_can"] is False


def test_pneumatic_hub_and_canandmag(robot: Robot) -> None:
    p = robot.phys
    s0 = robot.decode("ph1", 0x060)
    assert s0["analog_0_voltage"] == pytest.approx(5.0 * (0.004 * p.pressure + 0.1), abs=0.01)
    assert s0["compressor_on"] is p.compressor
    assert s0["system_enabled"] is p.alive0
    assert (s0["solenoid_0"], s0["solenoid_1"]) == (
        p.alive0 and p.deployed,
        p.alive0 and not p.deployed,
    )
    s1 = robot.decode("ph1", 0x061)
    assert s1["voltage"] == pytest.approx(p.volts - 0.05, abs=0.0625 / 2)
    assert s1["solenoid_current"] == pytest.approx(p.solenoid_amps, abs=0.0625)
    mag = robot.decode("canandmag5", 0x01F)
    rotations = p.arm_pos / (2 * math.pi)
    assert mag["relative_position"] == pytest.approx(rotations, abs=1 / 32768)
    absolute = (rotations + p.arm_abs_offset) % 1.0
    assert mag["absolute_position"] == pytest.approx(absolute, abs=1 / 32768)
    assert robot.decode("canandmag5", 0x01E)["velocity"] == pytest.approx(
        p.arm_vel / (2 * math.pi), abs=1 / 2048
    )


def test_heartbeat_through_the_frame_spec(robot: Robot) -> None:
    hb = robot.decode("heartbeat_s0", 0x061)
    assert hb["enabled"] is robot.phys.enabled
    assert (hb["match_number"], hb["tournament_type"], hb["red_alliance"]) == (42, 2, True)


def test_the_monitor_never_decodes_the_stand_ins() -> None:
    # CTRE publishes no layouts: the built-in specs know none of the demo's CTRE frames;
    # the demo's private stand-ins (which only the demo loads) lay them out.
    robot = Robot()
    robot.run_to(40.0)
    standins = [d for d in DEMO_DEVICES if d.standin]
    assert {d.manufacturer for d in standins} == {4}
    for d in standins:
        assert MONITOR.device_specs(d.device_type, d.manufacturer) == ()
        for s in d.streams:
            data = robot.payload(d.key, s.api_id)
            assert MONITOR.decode(d.device_type, d.manufacturer, s.api_id, data) == {}
            assert robot.decode(d.key, s.api_id, standin_specs())
    p = robot.phys
    talon = robot.decode("talonfx21", 0x161, standin_specs())
    assert talon["supply_voltage"] == pytest.approx(p.volts, abs=0.005)
    assert talon["supply_current"] == pytest.approx(p.drive_amps[0], abs=0.005)
    pigeon = robot.decode("pigeon30", 0x1A0, standin_specs())
    assert pigeon["yaw"] == pytest.approx(math.degrees(p.yaw), abs=1 / 512)
    cancoder = robot.decode("cancoder33", 0x1C1, standin_specs())
    assert cancoder["magnet_health"] == "green"
    version = robot.decode("cancoder33", 0x1C3, standin_specs())
    assert (version["version_major"], version["version_minor"]) == (25, 3)
    assert version["version_build"] == 0x5678  # the low 16 bits of the device's serial


def test_every_demo_frame_decodes_with_the_monitor_specs() -> None:
    # The real generator (noise and all): every frame of a device with a public layout
    # decodes to its spec's signals, through the registry the monitor uses.
    by_id = {(d.bus, d.arbitration_id(s.api_id)): (d, s) for d in DEMO_DEVICES for s in d.streams}
    seen = set()
    for f in DemoRobot(seed=3).frames(2.0):
        d, s = by_id[(f.bus, f.arbitration_id)]
        if d.standin:
            continue
        spec = MONITOR.frame_for(d.device_type, d.manufacturer, s.api_id, d.model)
        assert spec is not None, d.key
        values = spec.decode(f.data)
        assert set(values) == {sig.name for sig in spec.signals}
        seen.add(d.key)
    assert seen == {d.key for d in DEMO_DEVICES if not d.standin}
