"""Traffic directions (shared/frc/traffic.json): valid, sourced, consistent, and right on
the ids real captures showed."""

from __future__ import annotations

import json

import jsonschema
import pytest

from canwatch.decode.traffic import TrafficError, build_table, load_traffic
from canwatch.spec import shared_dir

DOC = json.loads((shared_dir() / "frc" / "traffic.json").read_text())


def test_matches_its_schema_and_every_entry_cites_a_source() -> None:
    schema = json.loads((shared_dir() / "schema" / "traffic.schema.json").read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    jsonschema.Draft202012Validator(schema).validate(DOC)
    assert DOC["source"] and DOC["revision"] and DOC["unknown_rule"]
    for entry in DOC["entries"]:
        assert len(entry["source"]) > 20, entry["name"]


def test_no_api_is_in_two_entries() -> None:
    build_table(DOC)  # raises on overlap
    bad = {
        "entries": [
            {"manufacturer": 4, "device_types": [2], "apis": ["0x050-0x05F"],
             "direction": "status", "name": "a", "source": "x"},
            {"manufacturer": 4, "apis": ["0x05A"], "direction": "command", "name": "b",
             "source": "x"},
        ]
    }  # fmt: skip
    with pytest.raises(TrafficError, match="0x05A"):
        build_table(bad)


def _id(arb: int) -> tuple[int, int, int]:
    return (arb >> 24) & 0x1F, (arb >> 16) & 0xFF, (arb >> 6) & 0x3FF


@pytest.mark.parametrize(
    ("arb", "direction"),
    [
        (0x0104F947, "request"),  # the class-62 probe to Victor SPX 7
        (0x02040080 + 5, "command"),  # Phoenix 5 control 3 to Talon 5
        (0x02041441, "status"),  # Talon 1 status 2
        (0x01041441, "status"),  # Victor SPX 1 status 2
        (0x02041840 + 3, "response"),  # Phoenix 5 parameter response
        (0x01011840, "broadcast"),  # the universal heartbeat
        (0x01011880, "broadcast"),  # the roboRIO's undocumented frame
        (0x02050080 + 2, "command"),  # SPARK 2 duty-cycle set-point
        (0x0205B800 + 2, "status"),  # SPARK 2 status 0
        (0x02052C80, "broadcast"),  # SPARK secondary heartbeat
        (0x02052600 + 2, "response"),  # SPARK 2 firmware version (asked for)
        (0x08052600 + 1, "response"),  # PDH 1 version
        (0x08051900 + 1, "status"),  # PDH 1 status 4
        (0x09041C00, "command"),  # PCM 0 control
        (0x070E07C5, "status"),  # Canandmag 5 position
        (0x070E00C5, "request"),  # Canandmag 5 set setting (api 0x003)
        (0x070E0105, "response"),  # Canandmag 5 report setting (api 0x004)
        (0x02045800 + 21, "unknown"),  # a Talon FX on Phoenix 6: not public
        (0x0A080403, "unknown"),  # a team's own device
    ],
)
def test_directions_of_ids_seen_on_real_robots(arb: int, direction: str) -> None:
    assert load_traffic().direction(*_id(arb)) == direction


def test_commands_are_known_per_device_type() -> None:
    table = load_traffic()
    assert table.has_commands(2, 4) and table.has_commands(1, 4) and table.has_commands(2, 5)
    assert not table.has_commands(8, 5)  # the PDH only gets requests
