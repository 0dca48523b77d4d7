"""The spec data in shared/ is valid against its schema and loads into full tables."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import pytest

from canwatch.spec import load_spec, shared_dir

FRC = shared_dir() / "frc"
SCHEMA = shared_dir() / "schema"


@pytest.mark.parametrize(
    ("data", "schema"),
    [("ids.json", "ids.schema.json"), ("heartbeat.json", "heartbeat.schema.json")],
)
def test_spec_files_match_schema(data: str, schema: str) -> None:
    instance = json.loads((FRC / data).read_text())
    jsonschema.Draft202012Validator(json.loads((SCHEMA / schema).read_text())).validate(instance)
    assert instance["source"] and instance["revision"]


def test_schema_rejects_a_broken_table(tmp_path: Path) -> None:
    instance = json.loads((FRC / "ids.json").read_text())
    del instance["revision"]
    validator = jsonschema.Draft202012Validator(
        json.loads((SCHEMA / "ids.schema.json").read_text())
    )
    assert not validator.is_valid(instance)


def test_values_are_unique_and_reserved_ranges_do_not_overlap_names() -> None:
    ids = json.loads((FRC / "ids.json").read_text())
    for table, reserved in (
        ("device_types", "device_type_reserved"),
        ("manufacturers", "manufacturer_reserved"),
    ):
        values = [e["value"] for e in ids[table]]
        assert len(values) == len(set(values))
        reserved_values = {v for lo, hi in ids[reserved] for v in range(lo, hi + 1)}
        assert not reserved_values & set(values)


def test_heartbeat_fields_tile_64_bits_exactly() -> None:
    layout = json.loads((FRC / "heartbeat.json").read_text())["layouts"][0]
    bits = sorted(b for f in layout["fields"] for b in range(f["start"], f["start"] + f["length"]))
    assert bits == list(range(64))


def test_tables_name_every_value() -> None:
    spec = load_spec()
    assert len(spec.device_type_names) == 32 and len(spec.manufacturer_names) == 256
    assert spec.device_type_name(2) == "Motor Controller"
    assert spec.device_type_name(20) == "Reserved (20)"
    assert spec.device_type_name(31) == "Firmware Update"
    assert spec.manufacturer_name(14) == "Redux Robotics"
    assert spec.manufacturer_name(200) == "Reserved (200)"
    assert spec.manufacturer_aliases[2] == ("Limelight",)
    assert spec.manufacturer_name(2) == "Luminary Micro"
    assert spec.broadcast_name(0) == "Disable" and spec.broadcast_name(10) == "System Resume"
    assert spec.broadcast_name(13) == "Reserved (13)"
    assert 14 in spec.device_type_reserved and 31 not in spec.device_type_reserved
    assert 21 in spec.manufacturer_reserved and 20 not in spec.manufacturer_reserved
    assert spec.tournament_name(2) == "Qualification" and spec.tournament_name(6) == "Reserved (6)"


def test_tables_are_read_only() -> None:
    spec = load_spec()
    with pytest.raises(TypeError):
        spec.broadcasts[99] = spec.broadcasts[0]  # type: ignore[index]
    with pytest.raises(AttributeError):
        spec.revision = "x"  # type: ignore[misc]


def test_known_ids_agree_with_their_hex_and_the_decoder() -> None:
    from canwatch.decode.heartbeat import HEARTBEAT_ID

    ids = json.loads((FRC / "ids.json").read_text())
    for known in ids["known_ids"]:
        assert known["arbitration_id"] == int(known["hex"], 16), known["name"]
    assert load_spec().heartbeat_layouts[0].arbitration_id == HEARTBEAT_ID == 0x01011840
