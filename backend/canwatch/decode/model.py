"""Guess a device's model from what it sends (rules in ``shared/frc/models.json``).

Rules are tried in order; the first whose device type and manufacturer match, whose
``any_api`` list holds an api the device has sent (without ``any_api``: any api at
all) and whose ``no_api`` list holds none, names the model. For example a REV motor
controller that sent 0x2E0 is ``"SPARK (fw 25+)"``; one that sent class 6 status
(0x060-0x06F) and nothing at 0x2E* is ``"SPARK (fw 24 or older)"``. The names are
the ones the frame specs list in their ``models``, so a guess picks the right spec
where models share an api id (SPARK 0x060).

A guess can change as more apis are seen: call again with the growing set.
"""

from __future__ import annotations

import json
from collections.abc import Collection
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from canwatch.spec import shared_dir

ApiRange = tuple[int, int]  # inclusive


@dataclass(frozen=True, slots=True)
class ModelRule:
    model: str
    device_type: int
    manufacturer: int
    any_api: tuple[ApiRange, ...] = ()  # empty: any api at all
    no_api: tuple[ApiRange, ...] = ()
    note: str | None = None

    def matches(self, device_type: int, manufacturer: int, api_ids: Collection[int]) -> bool:
        if device_type != self.device_type or manufacturer != self.manufacturer or not api_ids:
            return False
        if self.any_api and not any(_hit(a, self.any_api) for a in api_ids):
            return False
        return not any(_hit(a, self.no_api) for a in api_ids)


def _hit(api: int, ranges: tuple[ApiRange, ...]) -> bool:
    return any(lo <= api <= hi for lo, hi in ranges)


def parse_api_range(text: str) -> ApiRange:
    """``"0x2F0"`` -> (0x2F0, 0x2F0); ``"0x2E0-0x2EF"`` -> (0x2E0, 0x2EF)."""
    lo_text, _, hi_text = text.partition("-")
    lo = int(lo_text, 16)
    hi = int(hi_text, 16) if hi_text else lo
    if not 0 <= lo <= hi <= 0x3FF:
        raise ValueError(f"bad api range {text!r}")
    return lo, hi


def build_rules(doc: dict[str, object]) -> tuple[ModelRule, ...]:
    rules = doc["rules"]
    assert isinstance(rules, list)
    return tuple(
        ModelRule(
            model=str(r["model"]),
            device_type=int(r["device_type"]),
            manufacturer=int(r["manufacturer"]),
            any_api=tuple(parse_api_range(a) for a in r.get("any_api", ())),
            no_api=tuple(parse_api_range(a) for a in r.get("no_api", ())),
            note=r.get("note"),
        )
        for r in rules
    )


@lru_cache(maxsize=4)
def load_model_rules(root: Path | None = None) -> tuple[ModelRule, ...]:
    """``frc/models.json`` under ``root`` (default: the shared folder), loaded once."""
    path = (root or shared_dir()) / "frc" / "models.json"
    with path.open(encoding="utf-8") as f:
        doc = json.load(f)
    return build_rules(doc)


def guess_model(
    device_type: int,
    manufacturer: int,
    api_ids: Collection[int],
    rules: tuple[ModelRule, ...] | None = None,
) -> str | None:
    """The model name of the first matching rule, or ``None`` (unknown / nothing seen)."""
    for rule in load_model_rules() if rules is None else rules:
        if rule.matches(device_type, manufacturer, api_ids):
            return rule.model
    return None
