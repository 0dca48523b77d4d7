"""Roster files: good ones, names and aliases, and every error with its exact line."""

from __future__ import annotations

from pathlib import Path

import pytest

from canwatch.monitor.roster import Roster, RosterEntry, RosterError, load_roster, parse_roster

GOOD = """\
# robot.toml
[[device]]
bus = "can_s0"
device_type = 2            # or a name: "Motor Controller"
manufacturer = 5           # or a name: "REV Robotics" (aliases allowed)
device_number = 12
name = "Left drive leader"
model = "SPARK MAX"        # optional

[[device]]
bus = "can_s0"
device_type = "motor controller"
manufacturer = "rev ROBOTICS"
device_number = 13
name = "Left drive follower"

[[device]]
bus = "can_s1"
device_type = "Gyro Sensor"
manufacturer = "CTR Electronics"
device_number = 0x0
name = "  Pigeon 2  "
"""


def parse(text: str) -> Roster:
    return parse_roster(text, "robot.toml")


def error(text: str) -> RosterError:
    with pytest.raises(RosterError) as info:
        parse(text)
    return info.value


def device(body: str, bus: str = "can_s0") -> str:
    """One [[device]] table; the header is the first line of the result."""
    return f'[[device]]\nbus = "{bus}"\n' + body


OK = 'device_type = 2\nmanufacturer = 5\ndevice_number = 1\nname = "Intake"\n'


# ---------------------------------------------------------------- good files
def test_good_file() -> None:
    roster = parse(GOOD)
    assert roster.entries == (
        RosterEntry("can_s0", 2, 5, 12, "Left drive leader", "SPARK MAX"),
        RosterEntry("can_s0", 2, 5, 13, "Left drive follower", None),
        RosterEntry("can_s1", 4, 4, 0, "Pigeon 2", None),
    )
    assert roster.lookup("can_s0", 2, 5, 13) is roster.entries[1]
    assert roster.lookup("can_s1", 4, 4, 0) is roster.entries[2]
    assert roster.lookup("can_s1", 2, 5, 13) is None  # right device, wrong bus
    assert roster.lookup("can_s0", 2, 5, 14) is None
    assert roster.buses() == {"can_s0", "can_s1"}
    assert roster.for_bus("can_s1") == (roster.entries[2],)
    assert len(roster) == 3 and list(roster) == list(roster.entries)


def test_load_roster_from_file(tmp_path: Path) -> None:
    path = tmp_path / "robot.toml"
    path.write_text(GOOD, encoding="utf-8")
    assert load_roster(path).entries == parse(GOOD).entries
    assert load_roster(str(path)).buses() == {"can_s0", "can_s1"}


def test_windows_bom_and_crlf(tmp_path: Path) -> None:
    path = tmp_path / "robot.toml"
    path.write_bytes(b"\xef\xbb\xbf" + GOOD.replace("\n", "\r\n").encode())
    assert len(load_roster(path)) == 3
    bad = GOOD.replace("device_number = 13", "device_number = 99").replace("\n", "\r\n")
    path.write_bytes(b"\xef\xbb\xbf" + bad.encode())
    with pytest.raises(RosterError) as info:
        load_roster(path)
    assert info.value.line == 14


def test_empty_roster() -> None:
    assert len(parse("# nothing expected yet\n")) == 0
    assert not parse("")


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ('"Luminary Micro"', 2),
        ('"Limelight"', 2),  # alias: WPILib's 2027 name for 2
        ('"limelight"', 2),
        ('"DEKA"', 3),
        ('"first"', 3),  # alias
        ('"  Redux   Robotics "', 14),  # spaces do not matter
        ('"NI"', 1),
        ("21", 21),  # reserved today, maybe next season's vendor: accepted as a number
        ("255", 255),
        ("0", 0),
    ],
)
def test_manufacturer_names_and_aliases(name: str, value: int) -> None:
    text = device(f'device_type = 2\nmanufacturer = {name}\ndevice_number = 1\nname = "x"\n')
    assert parse(text).entries[0].manufacturer == value


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ('"Power Distribution Module"', 8),
        ('"PNEUMATICS controller"', 9),
        ('"Firmware Update"', 31),
        ("14", 14),  # reserved number: accepted
        ("31", 31),
    ],
)
def test_device_type_names(name: str, value: int) -> None:
    text = device(f'device_type = {name}\nmanufacturer = 5\ndevice_number = 1\nname = "x"\n')
    assert parse(text).entries[0].device_type == value


def test_roster_refuses_duplicates_built_by_hand() -> None:
    e = RosterEntry("can_s0", 2, 5, 1, "a")
    with pytest.raises(ValueError):
        Roster([e, RosterEntry("can_s0", 2, 5, 1, "b")])


# ---------------------------------------------------------------- errors
def test_toml_syntax_error_keeps_tomllib_position() -> None:
    text = GOOD.replace("device_number = 13", "device_number = ")  # line 14
    err = error(text)
    assert err.line == 14
    assert str(err).startswith("robot.toml:14: invalid TOML: ")
    assert "(at line 14, column" in str(err)  # tomllib's own message is kept


def test_toml_error_at_end_of_document() -> None:
    err = error('[[device]]\nbus = "can_s0"\nname = """never closed\n')
    assert err.line is not None and str(err).startswith(f"robot.toml:{err.line}: invalid TOML")


def test_toml_duplicate_key_is_a_toml_error() -> None:
    err = error(device(OK + "device_number = 2\n"))  # line 7
    assert err.line == 7 and "invalid TOML" in str(err)


# Each case: roster text, expected line, a piece of the message.
# Line numbers count from 1; GOOD has devices at lines 2, 10 and 17.
CASES = [
    # missing key: reported at the [[device]] header of that table (line 10)
    (
        GOOD.replace("device_number = 13\n", ""),
        10,
        "device #2 ('Left drive follower'): missing 'device_number'",
    ),
    (GOOD.replace('bus = "can_s1"\n', ""), 17, "device #3 ('Pigeon 2'): missing 'bus'"),
    (GOOD.replace('name = "Left drive leader"\n', ""), 2, "device #1: missing 'name'"),
    # wrong types: at the key's own line
    (GOOD.replace("device_number = 13", 'device_number = "13"'), 14, "whole number 0-63"),
    (GOOD.replace("device_number = 13", "device_number = 13.0"), 14, "not 13.0"),
    (GOOD.replace("device_number = 12", "device_number = true"), 6, "not True"),
    (GOOD.replace("device_type = 2 ", "device_type = false "), 4, "number 0-31 or a name"),
    (GOOD.replace("manufacturer = 5 ", "manufacturer = [5] "), 5, "number 0-255 or a name"),
    (GOOD.replace('device_type = "Gyro Sensor"', 'device_type = "4"'), 19, "is quoted"),
    (GOOD.replace('bus = "can_s1"', "bus = 1"), 18, "bus must be a bus name"),
    (GOOD.replace('bus = "can_s1"', 'bus = ""'), 18, "bus must be a bus name"),
    (GOOD.replace('bus = "can_s1"', 'bus = "can s1"'), 18, "contains spaces"),
    (GOOD.replace('name = "Left drive follower"', "name = 7"), 15, "name must be text"),
    (GOOD.replace('model = "SPARK MAX"', "model = 1"), 8, "model must be text"),
    (GOOD.replace('model = "SPARK MAX"', 'model = ""'), 8, "model is empty"),
    # out of range
    (GOOD.replace("device_type = 2 ", "device_type = 32 "), 4, "device_type 32 out of range 0-31"),
    (GOOD.replace("device_type = 2 ", "device_type = -1 "), 4, "device_type -1 out of range"),
    (GOOD.replace("device_type = 2 ", "device_type = 0 "), 4, "device_type 0 is Broadcast"),
    (
        GOOD.replace('device_type = "Gyro Sensor"', 'device_type = "broadcast messages"'),
        19,
        "device_type 0 is Broadcast, not a device",
    ),
    (GOOD.replace("manufacturer = 5 ", "manufacturer = 256 "), 5, "manufacturer 256 out of range"),
    (GOOD.replace("device_number = 12", "device_number = 64"), 6, "device_number 64 out of range"),
    (GOOD.replace("device_number = 12", "device_number = -1"), 6, "device_number -1 out of range"),
    # unknown names, with a hint when one is close
    (
        GOOD.replace('"motor controller"', '"Motor Controler"'),
        12,
        "unknown device_type name 'Motor Controler'; did you mean 'Motor Controller'?",
    ),
    (
        GOOD.replace('"CTR Electronics"', '"CTRE Electronics"'),
        20,
        "did you mean 'CTR Electronics'?",
    ),
    (GOOD.replace('"rev ROBOTICS"', '"Acme"'), 13, "unknown manufacturer name 'Acme'"),
    (GOOD.replace('"rev ROBOTICS"', '"Reserved (30)"'), 13, "unknown manufacturer name"),
    (GOOD.replace('"Gyro Sensor"', '"Reserved (20)"'), 19, "unknown device_type name"),
    # duplicate device: at the second table, naming the first and its line
    (
        GOOD.replace("device_number = 13", "device_number = 12"),
        10,
        "device #2 ('Left drive follower'): same bus, device_type, manufacturer and "
        "device_number as device #1 ('Left drive leader') (line 2)",
    ),
    # same numbers by name and by number are the same device
    (
        GOOD.replace("device_number = 13", "device_number = 12").replace(
            '"rev ROBOTICS"', '"REV Robotics"'
        ),
        10,
        "as device #1",
    ),
    # empty name
    (GOOD.replace('"Left drive follower"', '"   "'), 15, "device #2: name is empty"),
    # unknown keys
    (GOOD.replace("device_number = 13", "device_numbr = 13"), 14, "did you mean 'device_number'?"),
    (GOOD.replace("model =", "colour ="), 8, "unknown key 'colour'"),
    (GOOD + "[device.extra]\nx = 1\n", 23, "unknown key 'extra'"),
    (GOOD + "can.speed = 1\n", 23, "unknown key 'can'"),
    ("team = 1234\n\n" + GOOD, 1, "unknown top-level key 'team'"),
    (GOOD + '\n[robot]\nname = "x"\n', 24, "unknown top-level key 'robot'"),
    ('\n[device]\nbus = "can_s0"\n', 2, "two brackets"),
    ("device = 5\n", 1, "'device' must be [[device]] tables"),
]


@pytest.mark.parametrize(("text", "line", "message"), CASES)
def test_error_line_and_message(text: str, line: int, message: str) -> None:
    err = error(text)
    assert err.line == line, str(err)
    assert str(err).startswith(f"robot.toml:{line}: ")
    assert message in str(err)
    assert err.source == "robot.toml"


def test_inline_device_array_errors_point_at_the_key() -> None:
    # no [[device]] headers to count: the line of `device = [` is the best there is
    text = (
        "# inline form\n"
        "device = [\n"
        '  { bus = "can_s0", device_type = 2, manufacturer = 5, device_number = 1, name = "a" },\n'
        '  { bus = "can_s0", device_type = 2, manufacturer = 5, device_number = 99, name = "b" },\n'
        "]\n"
    )
    err = error(text)
    assert err.line == 2
    assert "device #2 ('b'): device_number 99 out of range" in str(err)
    good = text.replace("99", "2")
    assert [e.name for e in parse(good).entries] == ["a", "b"]


def test_header_with_comment_and_quotes_still_counts() -> None:
    text = device(OK) + '[[ "device" ]]  # second\nbus = "can_s0"\n' + OK.replace("= 1\n", "= 64\n")
    err = error(text)
    # lines 1-6 first table; 7 quoted header, 8 bus, 9 type, 10 manufacturer, 11 number
    assert err.line == 11
    assert "device #2 ('Intake')" in str(err)


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nope.toml"
    with pytest.raises(RosterError) as info:
        load_roster(path)
    assert str(info.value) == f"{path}: cannot read roster file: No such file or directory"
    assert info.value.line is None


def test_directory_is_not_a_roster(tmp_path: Path) -> None:
    with pytest.raises(RosterError) as info:
        load_roster(tmp_path)
    assert str(info.value).startswith(f"{tmp_path}: cannot read roster file: ")
    assert "directory" in str(info.value).lower()


def test_not_utf8(tmp_path: Path) -> None:
    path = tmp_path / "robot.toml"
    path.write_bytes(b'[[device]]\nbus = "can_s0"\nname = "caf\xe9"\n')
    with pytest.raises(RosterError) as info:
        load_roster(path)
    assert info.value.line == 3 and "not UTF-8" in str(info.value)


def test_roster_error_is_a_value_error() -> None:
    assert issubclass(RosterError, ValueError)


def test_device_type_alias_from_older_docs() -> None:
    roster = parse_roster(
        '[[device]]\nbus = "can0"\ndevice_type = "Ultrasonic Sensor"\nmanufacturer = "Grapple"\n'
        'device_number = 3\nname = "LaserCAN"\n',
        "robot.toml",
    )
    (entry,) = roster.entries
    assert (entry.device_type, entry.manufacturer) == (6, 6)
