"""Device health from frames: brownouts, resets, breakers, CAN breaks, duplicate ids,
firmware mismatch, faults; each scenario built from frames (payloads packed by the frame
specs' encoder), asserting the exact alarms, the hint's cause and the match report."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import pytest

from canwatch.decode.signals import Value, load_frame_specs
from canwatch.frame import Frame
from canwatch.monitor.health_rules import load_health_rules
from canwatch.monitor.monitor import Monitor, MonitorSettings
from canwatch.monitor.roster import parse_roster
from canwatch.pipeline import Pipeline
from canwatch.spec import load_spec
from tests import realtraffic as rt

SPECS = load_frame_specs()
FW25 = "SPARK (fw 25+)"
LOUD = ("critical", "warning")
# a qualification match: 15 s auto, teleop, then disabled
Q7 = (
    rt.Phase(0.0, match_number=7),
    rt.Phase(2.0, enabled=True, autonomous=True, match_number=7, match_time=15),
    rt.Phase(5.0, enabled=True, match_number=7, match_time=135),
    rt.Phase(28.0, match_number=7),
)


def enc(
    dt: int, mfr: int, api: int, values: Mapping[str, Value], model: str | None = None
) -> bytes:
    spec = SPECS.frame_for(dt, mfr, api, model)
    assert spec is not None
    return spec.encode(values)


def stream(
    arb: int,
    start: float,
    stop: float,
    period: float,
    payload: Any,
    bus: str = "can0",
    gaps: Iterable[tuple[float, float]] = (),
) -> list[Frame]:
    """Frames whose payload is ``payload(t)`` (or fixed bytes)."""
    out = []
    for f in rt.periodic(arb, start, stop, period, b"", bus, gaps=gaps):
        data = payload(f.timestamp) if callable(payload) else payload
        out.append(Frame(f.timestamp, bus, arb, data))
    return out


def pdh_frames(
    number: int,
    stop: float,
    volts: Any = 12.4,
    currents: Any = None,
    breaker: Any = None,
    brownout: Any = None,
) -> list[Frame]:
    """A PDH: status 4 with ``volts(t)``, status 0-3 with ``currents(t) -> {ch: A}`` and
    ``breaker(t) -> {ch}`` tripped."""

    def v(t: float) -> bytes:
        volt = volts(t) if callable(volts) else volts
        bo = bool(brownout(t)) if brownout else False
        return enc(8, 5, 0x064, {"voltage": volt, "system_enable": True, "brownout": bo})

    out = stream(rt.frc_id(8, 5, 0x064, number), 0.004, stop, 0.020, v)
    for k, api in enumerate((0x060, 0x061, 0x062, 0x063)):
        spec = SPECS.frame_for(8, 5, api, "PDH")
        assert spec is not None
        names = {s.name for s in spec.signals}

        def payload(t: float, api: int = api, names: set[str] = names) -> bytes:
            amps = currents(t) if currents else {}
            tripped = breaker(t) if breaker else set()
            vals: dict[str, Value] = {}
            for ch, a in amps.items():
                if f"channel_{ch}_current" in names:
                    vals[f"channel_{ch}_current"] = a
            for ch in tripped:
                if f"channel_{ch}_breaker_fault" in names:
                    vals[f"channel_{ch}_breaker_fault"] = True
            return enc(8, 5, api, vals, "PDH")

        out += stream(rt.frc_id(8, 5, api, number), 0.001 * k, stop, 0.020, payload)
    return out


def spark_frames(
    number: int,
    stop: float,
    *,
    bus: str = "can0",
    status1: Any = None,
    outages: Iterable[tuple[float, float]] = (),
    serial: int | None = None,
    start: float = 0.0,
) -> list[Frame]:
    """A SPARK (fw 25+): status 0 / 2 / unique id as realtraffic's, status 1 from
    ``status1(t) -> {signal: bool}``."""
    base = [
        f
        for f in rt.spark(number, start, stop, bus=bus, outages=outages, setpoints=False)
        if (f.arbitration_id >> 6) & 0x3FF not in (0x2E1, 0x2F0)
    ]

    def s1(t: float) -> bytes:
        return enc(2, 5, 0x2E1, status1(t) if status1 else {}, FW25)

    uid = serial if serial is not None else 0x1234_0000 + number
    return rt.merged(
        base,
        stream(rt.frc_id(2, 5, 0x2E1, number), start + 0.003, stop, 0.250, s1, bus, outages),
        stream(
            rt.frc_id(2, 5, 0x2F0, number),
            start + 0.007,
            stop,
            2.0,
            uid.to_bytes(4, "little"),
            bus,
            outages,
        ),
    )


def run(frames: list[Frame], roster: str | None = None, **settings: Any) -> Monitor:
    monitor = Monitor(
        load_spec(),
        MonitorSettings(**settings),
        parse_roster(roster) if roster else None,
    )
    Pipeline(monitor).feed_all(frames)
    return monitor


def loud(monitor: Monitor) -> list[tuple[str, str]]:
    return [
        (e.kind, e.device.label if e.device else "")
        for e in monitor.events.sorted_by_time()
        if e.severity in LOUD
    ]


def kinds(monitor: Monitor, kind: str) -> list[Any]:
    return [e for e in monitor.events.sorted_by_time() if e.kind == kind]


def reports(monitor: Monitor) -> list[dict[str, Any]]:
    from canwatch.match_report import match_reports

    return match_reports(monitor)


# --------------------------------------------------------------------------- rules


def test_rules_name_real_signals_and_public_sources() -> None:
    rules = load_health_rules()
    for w in rules.watches.values():
        assert w.source, w
        for r in w.flags:
            assert r.words and r.meaning and r.check
    spark = rules.watches[(2, 5, 0x2E1)]
    by_signal = {r.signal: r for r in spark.flags}
    assert by_signal["warning_has_reset"].event == "device_reset"
    assert by_signal["warning_brownout"].event == "brownout"
    assert by_signal["sticky_fault_sensor"].state == "sticky"
    breakers = [r for w in rules.watches.values() for r in w.flags if r.event == "breaker_fault"]
    assert sorted(r.channel for r in breakers) == list(range(24))


# --------------------------------------------------------------------------- healthy


def test_healthy_robot_with_power_and_boot_flags_raises_nothing() -> None:
    """A SPARK that booted before the log (has reset latched), a PDH reading a battery
    that sags to 9.5 V under load: no alarm, and the latched flag is no reset."""

    def booted(_t: float) -> dict[str, Value]:
        return {"warning_has_reset": True, "sticky_warning_has_reset": True}

    frames = rt.merged(
        rt.heartbeats(0.0, 30.0, phases=Q7),
        pdh_frames(1, 30.0, volts=lambda t: rt.battery_volts(t)),
        spark_frames(3, 30.0, status1=booted),
        spark_frames(4, 30.0),
    )
    m = run(frames)
    assert loud(m) == []
    assert kinds(m, "device_reset") == [] and kinds(m, "brownout") == []
    [q7] = reports(m)
    assert q7["verdict"] == "Q7: no problems"
    assert q7["problems"] == []
    assert 9.0 < q7["min_voltage"] < 10.0


# --------------------------------------------------------------------------- scenarios


def test_brownout_dip_has_min_voltage_and_duration() -> None:
    def volts(t: float) -> float:
        return 6.0 if 10.0 <= t < 10.4 else 12.4

    frames = rt.merged(rt.heartbeats(0.0, 20.0, phases=Q7), pdh_frames(1, 20.0, volts=volts))
    m = run(frames)
    assert loud(m) == [("brownout", "PDH #1")]
    [ev] = kinds(m, "brownout")
    assert ev.severity == "critical"  # under 6.3 V
    assert ev.fields["min_voltage"] == pytest.approx(6.0, abs=0.01)
    assert ev.fields["duration_ms"] == pytest.approx(400.0, abs=25.0)
    assert ev.t == pytest.approx(10.0, abs=0.025)
    assert "brownout:can0" not in m.alarms  # over: the alarm cleared
    [q7] = reports(m)
    assert q7["min_voltage"] == pytest.approx(6.0, abs=0.01)
    assert [p["kinds"] for p in q7["problems"]] == [["brownout"]]
    assert q7["verdict"].startswith("Q7: 1 problem: brownout: battery down to 6.00 V for 4")


def test_brownout_thresholds_are_settings() -> None:
    def volts(t: float) -> float:
        return 7.4 if 10.0 <= t < 10.4 else 12.4

    frames = rt.merged(rt.heartbeats(0.0, 20.0, phases=Q7), pdh_frames(1, 20.0, volts=volts))
    assert kinds(run(frames), "brownout") == []
    [ev] = kinds(run(frames, brownout_warning=7.5, brownout_critical=7.0), "brownout")
    assert ev.severity == "warning"


def test_spark_reset_while_enabled_is_critical_and_names_the_device() -> None:
    # SPARK 12 reboots at 14 s (teleop): silent 0.8 s, back with has reset set
    def status1(t: float) -> dict[str, Value]:
        return {"warning_has_reset": t >= 14.8, "sticky_warning_has_reset": t >= 14.8}

    roster = """
[[device]]
bus = "can0"
device_type = 2
manufacturer = 5
device_number = 12
name = "Shooter left"
model = "SPARK MAX"
"""
    frames = rt.merged(
        rt.heartbeats(0.0, 25.0, phases=Q7),
        spark_frames(12, 25.0, status1=status1, outages=[(14.0, 14.8)]),
    )
    m = run(frames, roster)
    label = "Shooter left (SPARK MAX #12)"
    assert loud(m) == [("device_offline", label), ("device_reset", label)]
    [reset] = kinds(m, "device_reset")
    assert reset.severity == "critical"
    assert reset.message.startswith(
        f"{label} rebooted after its outage (Has reset): check its power"
    )
    assert "Q7 teleop, T-" in reset.message
    assert reset.device.to_dict()["name"] == "Shooter left"
    [off] = kinds(m, "device_offline")
    assert off.fields["cause"] == "lost_power"
    [q7] = reports(m)
    kinds_ = [p["kinds"] for p in q7["problems"]]
    assert kinds_ == [["device_offline", "device_reset"]]
    assert "Shooter left lost power" in q7["problems"][0]["text"]
    assert q7["devices"][0]["resets"] == 1 and q7["devices"][0]["outages"] == 1


def test_reset_while_disabled_is_a_warning() -> None:
    def status1(t: float) -> dict[str, Value]:
        return {"warning_has_reset": t >= 29.8}

    frames = rt.merged(
        rt.heartbeats(0.0, 35.0, phases=Q7),
        spark_frames(12, 35.0, status1=status1, outages=[(29.0, 29.8)]),
    )
    [reset] = kinds(run(frames), "device_reset")
    assert reset.severity == "warning"


ROSTER_CHAIN = """
[[device]]
bus = "can0"
device_type = "Power Distribution Module"
manufacturer = "REV Robotics"
device_number = 1
name = "PDH"

[[device]]
bus = "can0"
device_type = 2
manufacturer = 5
device_number = 1
name = "Intake roller"
pdh_channel = 3
can_order = 1

[[device]]
bus = "can0"
device_type = 2
manufacturer = 5
device_number = 2
name = "Shooter left"
pdh_channel = 9
can_order = 2

[[device]]
bus = "can0"
device_type = 2
manufacturer = 5
device_number = 3
name = "Shooter right"
pdh_channel = 10
can_order = 3
"""


def test_breaker_trip_on_a_pdh_channel_with_its_device_silent() -> None:
    # Shooter left (SPARK 2 on channel 9) draws 20 A; the breaker opens at 12 s
    def amps(t: float) -> dict[int, float]:
        return {3: 2.0, 9: 0.0 if t >= 12.0 else 20.0, 10: 20.0}

    frames = rt.merged(
        rt.heartbeats(0.0, 25.0, phases=Q7),
        pdh_frames(1, 25.0, currents=amps, breaker=lambda t: {9} if t >= 12.0 else set()),
        spark_frames(1, 25.0),
        spark_frames(2, 25.0, outages=[(12.0, 40.0)]),
        spark_frames(3, 25.0),
    )
    m = run(frames, ROSTER_CHAIN)
    assert loud(m) == [
        ("breaker_fault", "PDH (PDH #1)"),
        ("device_offline", "Shooter left (SPARK MAX/Flex #2)"),
    ]
    [trip] = kinds(m, "breaker_fault")
    assert trip.fields["channel"] == 9 and trip.fields["powered"] == "Shooter left"
    assert trip.fields["inferred"] is False
    [off] = kinds(m, "device_offline")
    assert off.fields["cause"] == "lost_power"
    assert "breaker (channel 9) tripped" in off.fields["hint"]
    [q7] = reports(m)
    assert [p["kinds"] for p in q7["problems"]] == [["breaker_fault"], ["device_offline"]]


def test_channel_current_falling_to_zero_infers_the_breaker() -> None:
    def amps(t: float) -> dict[int, float]:
        return {3: 2.0, 9: 0.0 if t >= 12.0 else 20.0, 10: 20.0}

    frames = rt.merged(
        rt.heartbeats(0.0, 25.0, phases=Q7),
        pdh_frames(1, 25.0, currents=amps),
        spark_frames(1, 25.0),
        spark_frames(2, 25.0, outages=[(12.0, 40.0)]),
        spark_frames(3, 25.0),
    )
    m = run(frames, ROSTER_CHAIN)
    [trip] = kinds(m, "breaker_fault")
    assert trip.fields["inferred"] is True and trip.fields["channel"] == 9
    [off] = kinds(m, "device_offline")
    assert off.fields["cause"] == "lost_power"
    assert "fell from 20.0 A to 0" in off.fields["hint"]


def test_can_break_silences_the_second_half_of_the_wiring_order() -> None:
    # the CAN wire between Intake roller and Shooter left opens at 12 s: both shooters
    # go silent while their channels still carry current
    def amps(_t: float) -> dict[int, float]:
        return {3: 2.0, 9: 1.5, 10: 1.5}

    frames = rt.merged(
        rt.heartbeats(0.0, 25.0, phases=Q7),
        pdh_frames(1, 25.0, currents=amps),
        spark_frames(1, 25.0),
        spark_frames(2, 25.0, outages=[(12.0, 40.0)]),
        spark_frames(3, 25.0, outages=[(12.0, 40.0)]),
    )
    m = run(frames, ROSTER_CHAIN)
    assert loud(m) == [
        ("device_offline", "Shooter left (SPARK MAX/Flex #2)"),
        ("device_offline", "Shooter right (SPARK MAX/Flex #3)"),
    ]
    want = (
        "everything after Intake roller went silent: check the CAN wire between Intake "
        "roller and Shooter left"
    )
    for off in kinds(m, "device_offline"):
        assert off.fields["cause"] == "lost_can"
        assert off.fields["hint"] == want
    [q7] = reports(m)
    assert want in q7["hints"]
    assert q7["verdict"].startswith("Q7: 2 problems: Shooter left lost CAN")


def test_lost_can_single_device_with_current_flowing() -> None:
    def amps(_t: float) -> dict[int, float]:
        return {3: 2.0, 9: 4.0, 10: 1.5}

    frames = rt.merged(
        rt.heartbeats(0.0, 25.0, phases=Q7),
        pdh_frames(1, 25.0, currents=amps),
        spark_frames(1, 25.0),
        spark_frames(2, 25.0, outages=[(12.0, 13.5)]),
        spark_frames(3, 25.0),
    )
    m = run(frames, ROSTER_CHAIN)
    [off] = kinds(m, "device_offline")
    assert off.fields["cause"] == "lost_can"
    [q7] = reports(m)
    [problem] = q7["problems"]
    assert problem["text"].startswith("Shooter left lost CAN for 1.5 s at T-")


def test_duplicate_spark_id_from_two_serials() -> None:
    frames = rt.merged(
        rt.heartbeats(0.0, 20.0, phases=Q7),
        spark_frames(5, 20.0, serial=0xAAAA0001),
        spark_frames(5, 20.0, serial=0xBBBB0002, start=0.005),
    )
    m = run(frames)
    dup = kinds(m, "duplicate_device")
    assert len(dup) == 1
    assert dup[0].severity == "critical"
    assert dup[0].fields["inferred"] is True
    assert dup[0].fields["serials"] == [0xAAAA0001, 0xBBBB0002]
    assert "duplicate_device:can0/2/5/5" in m.alarms
    assert ("duplicate_device", "SPARK MAX/Flex #5") in loud(m)


def test_redux_can_id_conflict_bit_is_a_duplicate_device() -> None:
    def status(t: float) -> bytes:
        return enc(7, 14, 0x006, {"faults_can_id_conflict": 8.0 <= t < 9.0, "temperature": 30})

    frames = rt.merged(
        rt.heartbeats(0.0, 15.0, phases=Q7),
        stream(rt.frc_id(7, 14, 0x006, 4), 0.0, 15.0, 0.100, status),
        stream(rt.frc_id(7, 14, 0x01F, 4), 0.001, 15.0, 0.020, bytes(6)),
    )
    m = run(frames)
    assert loud(m) == [("duplicate_device", "Canandmag #4")]
    assert "duplicate_device:can0/7/14/4" not in m.alarms  # cleared with the bit


def test_firmware_mismatch_is_one_info_alarm() -> None:
    def fw(major: int, minor: int, build: int) -> bytes:
        values: dict[str, Value] = {
            "firmware_major": major,
            "firmware_minor": minor,
            "firmware_build": build,
        }
        return enc(2, 5, 0x098, values, FW25)

    frames = rt.merged(
        rt.heartbeats(0.0, 10.0, phases=Q7),
        *(spark_frames(n, 10.0) for n in (1, 2, 3)),
        [Frame(0.5, "can0", rt.frc_id(2, 5, 0x098, 1), fw(25, 1, 3))],
        [Frame(0.6, "can0", rt.frc_id(2, 5, 0x098, 2), fw(25, 1, 3))],
        [Frame(0.7, "can0", rt.frc_id(2, 5, 0x098, 3), fw(24, 2, 1))],
    )
    m = run(frames)
    assert loud(m) == []
    [ev] = kinds(m, "firmware_mismatch")
    assert ev.severity == "info"
    assert ev.fields["versions"] == {
        "24.2.1": ["SPARK MAX/Flex #3"],
        "25.1.3": ["SPARK MAX/Flex #1", "SPARK MAX/Flex #2"],
    }
    assert "firmware_mismatch:SPARK MAX / SPARK Flex" in m.alarms


def test_active_faults_listed_once_and_sticky_since_power_up() -> None:
    def status1(t: float) -> dict[str, Value]:
        return {
            "sticky_fault_sensor": True,  # latched before the log
            "warning_overcurrent": 10.0 <= t < 11.0,
            "fault_temperature": 10.5 <= t < 11.0,
        }

    frames = rt.merged(rt.heartbeats(0.0, 20.0, phases=Q7), spark_frames(8, 20.0, status1=status1))
    m = run(frames)
    faults = kinds(m, "device_fault")
    assert [e.fields["faults"] for e in faults] == [
        ["Over current"],
        ["Over current", "Over temperature"],
    ]
    assert [e.severity for e in faults] == ["warning", "critical"]
    [sticky] = kinds(m, "sticky_fault")
    assert sticky.fields["faults"] == ["Sensor fault"]
    assert "since last power-up" in sticky.message and sticky.severity == "info"
    assert "device_fault:can0/2/5/8" not in m.alarms  # cleared
    chips = m.health.active_faults("can0/2/5/8")
    assert [c["words"] for c in chips] == ["Sensor fault"]


def test_same_answers_whatever_the_batch_sizes() -> None:
    def volts(t: float) -> float:
        return 6.0 if 10.0 <= t < 10.4 else 12.4

    def status1(t: float) -> dict[str, Value]:
        return {"warning_has_reset": t >= 14.8}

    frames = rt.merged(
        rt.heartbeats(0.0, 20.0, phases=Q7),
        pdh_frames(1, 20.0, volts=volts),
        spark_frames(12, 20.0, status1=status1, outages=[(14.0, 14.8)]),
    )

    def story(batch: int) -> list[tuple[Any, ...]]:
        m = Monitor(load_spec())
        p = Pipeline(m)
        for i in range(0, len(frames), batch):
            p.feed(frames[i : i + batch])
        return [
            (e.kind, e.t, e.severity, e.message, sorted(e.fields.items()))
            for e in m.events.sorted_by_time()
        ]

    assert story(1) == story(997) == story(len(frames))
