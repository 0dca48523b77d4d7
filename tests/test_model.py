"""Device models and frame layouts from what a device sends (shared/frc/models.json)."""

from __future__ import annotations

import json

import jsonschema
import pytest

from canwatch.decode.model import (
    ModelRule,
    PayloadTest,
    build_rules,
    build_tables,
    frame_layout,
    guess_model,
    load_model_tables,
    parse_api_range,
)
from canwatch.decode.signals import load_frame_specs
from canwatch.spec import shared_dir

RULES_DOC = json.loads((shared_dir() / "frc" / "models.json").read_text())


def test_rules_match_schema_and_cite_sources() -> None:
    schema = json.loads((shared_dir() / "schema" / "models.schema.json").read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    jsonschema.Draft202012Validator(schema).validate(RULES_DOC)
    assert RULES_DOC["source"] and RULES_DOC["revision"] and RULES_DOC["naming"]
    for rule in RULES_DOC["rules"]:
        assert rule["source"], rule["model"]
    for quirk in RULES_DOC["quirks"]:
        assert quirk["source"] and quirk["note"]


def _status0(model_bits: int) -> bytes:
    """A SPARK status 0 payload with the 4-bit model field (bits 54-57) set."""
    return (model_bits << 54).to_bytes(8, "little")


@pytest.mark.parametrize(
    ("device_type", "manufacturer", "apis", "model"),
    [
        (2, 5, {0x2E0, 0x2E1, 0x060}, "SPARK MAX/Flex"),
        (2, 5, {0x060}, "SPARK MAX/Flex"),
        (2, 5, {0x098}, "SPARK MAX/Flex"),
        (2, 5, {0x2E0: _status0(1)}, "SPARK Flex"),
        (2, 5, {0x2E0: _status0(0)}, "SPARK MAX/Flex"),  # 0: older firmware sends 0 too
        (2, 5, {0x0C5: (2).to_bytes(3, "little")}, "SPARK Flex"),  # standard motor interface
        (2, 5, {0x0C5: (1).to_bytes(3, "little")}, "SPARK MAX/Flex"),  # MAX or Flex Dock
        (1, 4, {0x051}, "Victor SPX"),
        (1, 4, {0x002}, "Victor SPX"),
        (2, 4, {0x050, 0x051}, "Talon SRX/FX (Phoenix 5)"),
        (2, 4, {0x002}, "Talon SRX/FX (Phoenix 5)"),  # only its control frames seen
        (2, 4, {0x160, 0x161}, "CTRE motor controller"),  # nothing shows Phoenix 5 or 6
        (8, 4, {0x050, 0x051, 0x052, 0x05D}, "PDP"),
        (8, 5, {0x060, 0x064}, "PDH"),
        (9, 4, {0x050}, "PCM"),
        (9, 5, {0x060, 0x061}, "Pneumatic Hub"),
        (4, 4, {0x100}, "Pigeon 2"),
        (7, 4, {0x100}, "CANcoder"),
        (7, 14, {0x01F, 0x01E, 0x006}, "Canandmag"),
        (4, 14, {0x01F}, "Canandgyro"),
        (6, 6, {0x001}, "LaserCAN"),
        (1, 1, {0x061, 0x062}, None),  # the robot controller is the host, not a device
        (10, 8, {0x010}, None),  # team-use device: no rule
        (2, 5, set(), None),  # nothing seen yet
    ],
)
def test_guesses(device_type: int, manufacturer: int, apis: object, model: str | None) -> None:
    assert guess_model(device_type, manufacturer, apis) == model  # type: ignore[arg-type]


def test_no_rule_claims_phoenix_6() -> None:
    """CTRE publishes no Phoenix 6 frame: no model may claim it (issue 15, wrong names)."""
    assert not [r.model for r in load_model_tables().rules if "Phoenix 6" in r.model]


@pytest.mark.parametrize(
    ("apis", "layout"),
    [
        ({0x2E0, 0x2E1, 0x060}, "SPARK (fw 25+)"),
        ({0x2E1}, "SPARK (fw 25+)"),
        ({0x060}, "SPARK (fw 24 or older)"),
        ({0x060, 0x061, 0x062}, "SPARK (fw 24 or older)"),
        ({0x060, 0x2F0}, "SPARK (fw 25+)"),
        ({0x098}, None),
    ],
)
def test_spark_layouts(apis: set[int], layout: str | None) -> None:
    assert frame_layout(2, 5, apis) == layout


def test_layouts_and_models_pick_the_frame_specs() -> None:
    """Every layout names a spec; every model with a spec for its pair selects it."""
    reg = load_frame_specs()
    tables = load_model_tables()
    for rule in tables.layouts:
        assert reg.device_spec(rule.device_type, rule.manufacturer, rule.layout) is not None
    for m in tables.rules:
        specs = reg.device_specs(m.device_type, m.manufacturer)
        if len(specs) == 1:
            assert reg.device_spec(m.device_type, m.manufacturer, m.model) is not None, m
    # the SPARK clash at 0x060 resolves through the layout
    fw24 = frame_layout(2, 5, {0x060, 0x061})
    fw25 = frame_layout(2, 5, {0x060, 0x2E0})
    assert reg.expected_period_ms(2, 5, 0x060, fw24) == 10
    assert reg.expected_period_ms(2, 5, 0x060, fw25) == 1000


def test_payload_test_reads_a_little_endian_bit_stream() -> None:
    test = PayloadTest(0x2E0, 54, 4, 1)
    assert test.passes(_status0(1))
    assert not test.passes(_status0(2))
    assert not test.passes(bytes(4))  # too short to hold the field


def test_api_ranges() -> None:
    assert parse_api_range("0x2F0") == (0x2F0, 0x2F0)
    assert parse_api_range("0x2E0-0x2EF") == (0x2E0, 0x2EF)
    with pytest.raises(ValueError):
        parse_api_range("0x2EF-0x2E0")
    with pytest.raises(ValueError):
        parse_api_range("0x400")


def test_custom_rules_are_ordered() -> None:
    rules = build_rules(
        {
            "rules": [
                {"model": "B", "device_type": 10, "manufacturer": 8, "any_api": ["0x010"]},
                {"model": "A", "device_type": 10, "manufacturer": 8, "no_api": ["0x011"]},
            ]
        }
    )
    assert rules[1] == ModelRule("A", 10, 8, (), ((0x011, 0x011),))
    assert guess_model(10, 8, {0x010, 0x011}, rules) == "B"
    assert guess_model(10, 8, {0x012}, rules) == "A"
    assert guess_model(10, 8, {0x011}, rules) is None


def test_quirks_are_noted_per_pair() -> None:
    tables = build_tables(RULES_DOC)
    quirk = tables.quirk(1, 4)
    assert quirk is not None and "Victor SPX" in quirk.note
    assert tables.quirk(2, 4) is None


def test_the_payloads_a_pairs_rules_read_are_listed_once() -> None:
    tables = load_model_tables()
    assert tables.payload_apis(2, 5) == (0x2E0, 0x0C5)  # SPARK: status 0, motor interface
    assert tables.has_payload_rules(2, 5)
    assert tables.payload_apis(2, 4) == () and not tables.has_payload_rules(2, 4)


def test_a_kept_identity_follows_the_payloads_its_rules_read() -> None:
    """refresh_identity keeps its inputs and skips a device whose apis and read payloads
    did not change: the model must still follow a new status 0, and stay once named."""
    from canwatch.frame import Frame
    from canwatch.monitor.monitor import Monitor
    from canwatch.spec import load_spec

    monitor = Monitor(load_spec())
    status0 = 2 << 24 | 5 << 16 | 0x2E0 << 6 | 3
    status1 = 2 << 24 | 5 << 16 | 0x2E1 << 6 | 3

    def send(t: float, arb: int, data: bytes) -> str:
        monitor.process([Frame(t, "can0", arb, data)])
        (device,) = monitor.devices.values()
        return monitor.device_ref(device).label

    assert send(1.00, status0, _status0(0)) == "SPARK MAX/Flex #3"
    assert send(1.01, status1, bytes(8)) == "SPARK MAX/Flex #3"  # a new api, same answer
    for i in range(5):  # the same payloads: nothing to recompute
        assert send(1.02 + i * 0.01, status0, _status0(0)) == "SPARK MAX/Flex #3"
    assert send(1.10, status0, _status0(1)) == "SPARK Flex #3"  # the read payload changed
    # a later status 0 without the field is no evidence against it (models.json)
    assert send(1.11, status0, _status0(0)) == "SPARK Flex #3"
    assert send(1.12, status0, _status0(0)) == "SPARK Flex #3"
