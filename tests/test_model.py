"""Model guesses from the apis a device sends (shared/frc/models.json)."""

from __future__ import annotations

import json

import jsonschema
import pytest

from canwatch.decode.model import (
    ModelRule,
    build_rules,
    guess_model,
    load_model_rules,
    parse_api_range,
)
from canwatch.decode.signals import load_frame_specs
from canwatch.spec import shared_dir

RULES_DOC = json.loads((shared_dir() / "frc" / "models.json").read_text())


def test_rules_match_schema() -> None:
    schema = json.loads((shared_dir() / "schema" / "models.schema.json").read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    jsonschema.Draft202012Validator(schema).validate(RULES_DOC)
    assert RULES_DOC["source"] and RULES_DOC["revision"]


@pytest.mark.parametrize(
    ("device_type", "manufacturer", "apis", "model"),
    [
        (2, 5, {0x2E0, 0x2E1, 0x060}, "SPARK (fw 25+)"),
        (2, 5, {0x2E1}, "SPARK (fw 25+)"),
        (2, 5, {0x060}, "SPARK (fw 24 or older)"),
        (2, 5, {0x060, 0x061, 0x062}, "SPARK (fw 24 or older)"),
        (2, 5, {0x060, 0x2F0}, "SPARK (fw 25+)"),
        (2, 5, {0x098}, "SPARK"),
        (2, 4, {0x050, 0x051}, "Talon SRX / Victor SPX (Phoenix 5)"),
        (2, 4, {0x058}, "Talon SRX / Victor SPX (Phoenix 5)"),
        (2, 4, {0x059, 0x3E0}, "CTRE motor controller (Phoenix 6)"),
        (8, 4, {0x050, 0x051, 0x052, 0x05D}, "PDP"),
        (8, 5, {0x060, 0x064}, "PDH"),
        (9, 4, {0x050}, "PCM"),
        (9, 5, {0x060, 0x061}, "Pneumatic Hub"),
        (4, 4, {0x100}, "Pigeon 2"),
        (7, 4, {0x100}, "CANcoder"),
        (7, 14, {0x01F, 0x01E, 0x006}, "Canandmag"),
        (4, 14, {0x01F}, "Canandgyro"),
        (6, 6, {0x001}, "LaserCAN"),
        (1, 1, {0x061, 0x062}, "Robot controller (roboRIO / SystemCore)"),
        (10, 8, {0x010}, None),  # team-use device: no rule
        (2, 5, set(), None),  # nothing seen yet
    ],
)
def test_guesses(device_type: int, manufacturer: int, apis: set[int], model: str | None) -> None:
    assert guess_model(device_type, manufacturer, apis) == model


def test_guess_names_pick_the_frame_specs() -> None:
    """Every guessed model with a spec for its type + manufacturer selects that spec."""
    reg = load_frame_specs()
    for rule in load_model_rules():
        specs = reg.device_specs(rule.device_type, rule.manufacturer)
        if not specs or rule.model == "SPARK":
            continue
        assert reg.device_spec(rule.device_type, rule.manufacturer, rule.model) is not None, rule
    # and the SPARK clash at 0x060 resolves through the guess
    fw24 = guess_model(2, 5, {0x060, 0x061})
    fw25 = guess_model(2, 5, {0x060, 0x2E0})
    assert reg.expected_period_ms(2, 5, 0x060, fw24) == 10
    assert reg.expected_period_ms(2, 5, 0x060, fw25) == 1000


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
