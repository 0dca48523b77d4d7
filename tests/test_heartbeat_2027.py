"""The next heartbeat (wpilib-docs PR 3341) as data, and the controllers' bus names.

The proposal keeps the heartbeat's id and flag bits, reserves the rest, and moves the
match state and clock into a once-a-second "system information" packet whose device
number is the bus number. ``shared/frc/heartbeat.json`` holds both layouts (the current
one stays the default) and the packet; these tests hold the tables to the proposal's
text and to the real frames of the current layout.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from canwatch.config import MonitorOptions, Settings
from canwatch.decode.heartbeat import decode_heartbeat
from canwatch.frame import Frame
from canwatch.monitor.events import Event
from canwatch.monitor.factory import build_monitor
from canwatch.monitor.monitor import Monitor
from canwatch.monitor.roster import parse_roster
from canwatch.pipeline import Pipeline
from canwatch.sources.bus import parse_bus_spec
from canwatch.spec import load_spec, shared_dir
from canwatch.verdict import monitor_verdict

SPEC = load_spec()
DOC = json.loads((shared_dir() / "frc" / "heartbeat.json").read_text())
SYSTEMCORE = [f"can_s{n}" for n in range(5)]
MOTIONCORE = [f"can_d{n}" for n in range(20)]


def test_the_current_layout_stays_the_default() -> None:
    default, proposed = SPEC.heartbeat_layouts
    assert default.name == "universal_heartbeat" and default.status == "current"
    assert default.selected_when == ()
    assert proposed.status == "proposed" and set(proposed.selected_when) == {
        "fd",
        "system_information",
    }
    # a real frame still decodes as before (facts table): red, enabled, watchdog
    hb = decode_heartbeat(bytes.fromhex("39c70e7d130000ff"), default)
    assert (hb.red_alliance, hb.enabled, hb.watchdog, hb.year, hb.month, hb.day) == (
        True, True, True, 61, 9, 3,
    )  # fmt: skip


def test_proposed_heartbeat_keeps_the_flag_bits_and_reserves_the_rest() -> None:
    default, proposed = SPEC.heartbeat_layouts
    assert proposed.arbitration_id == default.arbitration_id == 0x01011840
    assert proposed.length == default.length == 8
    flags = {"red_alliance", "enabled", "autonomous", "test", "watchdog"}
    old = {f.name: (f.start, f.length) for f in default.fields}
    new = {f.name: (f.start, f.length) for f in proposed.fields}
    assert {k: new[k] for k in flags} == {k: old[k] for k in flags}
    # the FTC bit is the current layout's top replay bit (ThadHouse, SystemcoreTesting#332)
    assert new["ftc_motor_override"] == (23, 1)
    assert set(new) == flags | {"ftc_motor_override"}  # nothing read from reserved bits


def test_system_information_packet_per_the_proposal() -> None:
    (packet,) = SPEC.info_packets
    assert packet.name == "system_information" and packet.status == "proposed"
    # 0x01FF10XX: device type 1, manufacturer 255, the bus number as device number
    assert packet.arbitration_id == 0x01FF1000
    assert packet.arbitration_id >> 24 == 1 and (packet.arbitration_id >> 16) & 0xFF == 255
    assert packet.matches(0x01FF1000) and packet.matches(0x01FF1004)
    assert packet.matches(0x01FF4002)  # "API ID 0x100", as the text also says
    assert not packet.matches(0x01011840) and not packet.matches(0x01FE1000)
    assert packet.period_ms == 1000 and packet.length == 8
    fields = {f.name: (f.start, f.length) for f in packet.fields}
    assert fields["match_time"] == (0, 8) and fields["match_number"] == (8, 10)
    assert fields["replay_number"] == (18, 5)  # 5 bits in the proposal's table
    assert "tournament_type" not in fields  # its place contradicts the table: not decoded
    default = {f.name: (f.start, f.length) for f in SPEC.heartbeat_layouts[0].fields}
    for name in ("year", "month", "day", "hour", "minute", "second"):
        assert fields[name] == default[name], name


def test_every_proposed_entry_cites_its_source() -> None:
    for entry in [*DOC["layouts"], *DOC["packets"], *DOC["bus_numbers"]]:
        if entry.get("status") == "proposed":
            assert "3341" in entry["source"], entry["name"]
    assert "0ce618ffd43a285ea9592c83cd7597e8a626e29a" in DOC["source"]


@pytest.mark.parametrize("bus", [*SYSTEMCORE, "can_s5", "can0", *MOTIONCORE])
def test_bus_numbers_come_from_systemcore_names_only(bus: str) -> None:
    expected = int(bus[5:]) if bus in SYSTEMCORE else None
    assert SPEC.bus_number(bus) == expected


@pytest.mark.parametrize("bus", [*SYSTEMCORE, "can_d0", "can_d9", "can_d19"])
def test_controller_bus_names_are_accepted_everywhere(bus: str, tmp_path: Path) -> None:
    spec = parse_bus_spec(f"socketcan:{bus}")
    assert (spec.channel, spec.name) == (bus, bus)
    settings = Settings(buses=[f"socketcan:{bus}"], bus_health_extra=[bus, f"x_{bus}={bus}"])
    assert settings.bus_health_extra_map() == {bus: bus, f"x_{bus}": bus}
    roster = parse_roster(
        f'[[device]]\nbus = "{bus}"\ndevice_type = 2\nmanufacturer = 5\ndevice_number = 3\nname = "Arm"\n'
    )
    assert roster.buses() == {bus}


# ---------------------------------------------------------------------- from frames
HB = 0x01011840
INFO = 0x01FF1000  # | bus number


def hb2027(enabled: bool = True, auto: bool = False, reserved: int = 0) -> bytes:
    """A 2027 heartbeat: the flags at bits 24-28 (red, enabled, auto, test, watchdog) of
    the big-endian uint64, anything else reserved (``reserved`` fills those bits)."""
    flags = 1 | int(enabled) << 1 | int(auto) << 2 | int(enabled) << 4
    v = (reserved & ~(0x1F << 24) & ~(1 << 23)) | flags << 24
    return v.to_bytes(8, "big")


def info_payload(match_number: int = 42, match_time: int = 100) -> bytes:
    # match time bits 0-7, match number 8-17, replay 18-22; 2026-03-14 15:30:00 UTC
    v = match_time | match_number << 8 | 1 << 18
    v |= 62 << 32 | 2 << 38 | 14 << 42 | 0 << 47 | 30 << 53 | 15 << 59
    return v.to_bytes(8, "big")


def feed(frames: list[Frame], monitor: Monitor | None = None) -> Monitor:
    monitor = monitor or build_monitor(MonitorOptions())
    Pipeline(monitor).feed(sorted(frames, key=lambda f: f.timestamp))
    return monitor


def kinds(monitor: Monitor, kind: str) -> list[Event]:
    return [e for e in monitor.events.events if e.kind == kind]


def test_fd_heartbeat_is_read_with_the_2027_layout_never_its_reserved_bits() -> None:
    # reserved bits full of ones: read with the current layout they would be a date,
    # a match number and a tournament type
    payload = hb2027(enabled=True, auto=True, reserved=(1 << 64) - 1)
    frames = [
        Frame(k * 0.02, "can_s0", HB, payload, is_fd=True, bitrate_switch=True) for k in range(100)
    ]
    monitor = feed(frames)
    match = monitor.matches["can_s0"]
    hb = match.latest
    assert hb is not None and match.layout_name == "universal_heartbeat_2027"
    assert (hb.enabled, hb.autonomous, hb.watchdog, hb.mode) == (True, True, True, "autonomous")
    assert (hb.match_number, hb.match_time, hb.tournament_type, hb.day) == (0, 255, 0, 0)
    assert not match.clock_synced(match.latest_t, hb)  # no date until the packet says one
    (switched,) = kinds(monitor, "heartbeat_layout")
    assert switched.fields["selected_by"] == "fd" and switched.severity == "info"
    assert not kinds(monitor, "heartbeat_lost") and not kinds(monitor, "heartbeat_layout_unknown")


def test_information_packet_gives_the_match_and_clock_of_a_2027_heartbeat() -> None:
    hb = [Frame(k * 0.02, "can_s1", HB, hb2027()) for k in range(150)]
    info = [Frame(0.5 + k, "can_s1", INFO | 1, info_payload(42, 100 - k)) for k in range(3)]
    monitor = feed(hb + info)
    match = monitor.matches["can_s1"]
    latest = match.latest
    assert latest is not None and match.layout_name == "universal_heartbeat_2027"
    assert (latest.match_number, latest.match_time, latest.replay_number) == (42, 98, 1)
    assert (latest.year, latest.month, latest.day, latest.hour, latest.minute) == (
        62,
        2,
        14,
        15,
        30,
    )
    assert latest.tournament_type == 0  # not decoded: the proposal's table contradicts itself
    live = match.to_live_dict(SPEC, match.latest_t)
    assert live is not None and live["tournament_name"] == "Unknown (2027 heartbeat)"
    (switched,) = kinds(monitor, "heartbeat_layout")
    assert switched.fields["selected_by"] == "system_information"
    assert match.info is not None and match.info.bus_number == 1 and match.info_frames == 3
    assert not kinds(monitor, "buses_crossed")
    assert not [d for d in monitor.devices.values() if d.manufacturer == 255]  # no device
    assert not kinds(monitor, "nonconforming_id")


def test_a_bus_number_from_another_bus_is_buses_crossed() -> None:
    hb = [Frame(k * 0.02, "can_s1", HB, hb2027()) for k in range(400)]
    info = [Frame(0.5 + k, "can_s1", INFO | (2 if k < 4 else 1), info_payload()) for k in range(7)]
    monitor = feed(hb + info[:4])
    (crossed,) = kinds(monitor, "buses_crossed")
    assert crossed.severity == "critical"
    assert crossed.message.startswith("The cable for bus 2 is plugged into can_s1")
    assert crossed.fields["bus_number"] == 2 and crossed.fields["expected_bus_number"] == 1
    assert "buses_crossed:can_s1" in monitor.alarms
    assert monitor_verdict(monitor).problems[0].startswith("The cable for bus 2")
    feed(info[4:], monitor)  # fixed: the packet now says 1
    assert "buses_crossed:can_s1" not in monitor.alarms
    assert len(kinds(monitor, "buses_crossed")) == 1 and kinds(monitor, "buses_crossed_cleared")


def test_both_ids_of_the_proposal_are_the_packet_and_expansion_buses_are_not_judged() -> None:
    monitor = feed([Frame(0.1, "can_s3", 0x01FF4000 | 3, info_payload())])
    assert monitor.matches["can_s3"].info is not None and not kinds(monitor, "buses_crossed")
    monitor = feed([Frame(0.1, "can_d7", INFO | 2, info_payload())])  # Motioncore: no numbering
    assert monitor.matches["can_d7"].info is not None and not kinds(monitor, "buses_crossed")


def test_unknown_heartbeat_length_is_one_warning_kept_raw_and_still_alive() -> None:
    payload = bytes(range(16))  # a 16-byte FD heartbeat: no layout has 16 bytes
    frames = [Frame(k * 0.02, "can_s0", HB, payload, is_fd=True) for k in range(200)]
    monitor = feed(frames)
    match = monitor.matches["can_s0"]
    (warning,) = kinds(monitor, "heartbeat_layout_unknown")
    assert warning.severity == "warning" and warning.fields["raw"] == payload.hex()
    assert warning.fields["length"] == 16 and warning.fields["fd"] is True
    assert match.unknown_frames == 200 and match.unknown_raw == payload
    assert match.latest is None  # nothing decoded: no mode, no match, no date
    assert not kinds(monitor, "heartbeat_lost")  # the controller is alive
    monitor.advance("can_s0", 200 * 0.02 + 0.5)  # then it stops
    assert kinds(monitor, "heartbeat_lost")


def test_unknown_length_on_the_current_layout_is_never_decoded() -> None:
    good = bytes.fromhex("39c70e7d130000ff")
    frames = [Frame(k * 0.02, "can_s0", HB, good) for k in range(50)]
    frames += [Frame(1.0 + k * 0.02, "can_s0", HB, good[:6]) for k in range(5)]
    monitor = feed(frames)
    match = monitor.matches["can_s0"]
    assert match.latest is not None and match.latest.match_time == 0xFF  # the last good one
    assert len(kinds(monitor, "heartbeat_layout_unknown")) == 1 and match.unknown_frames == 5
    assert match.layout_name is None  # the default layout stays
