"""A device's model and frame layout from what it sends (rules in ``shared/frc/models.json``).

Three tables, all data:

- ``rules`` name the model people read ("SPARK MAX/Flex", "Victor SPX"). Tried in
  order; the first whose device type and manufacturer match, whose ``any_api`` list
  holds an api the device has sent (without ``any_api``: any api at all), whose
  ``no_api`` list holds none, and whose ``payload`` test (if any) the latest frame of
  that api passes, names it. A model is named only on evidence: where no frame tells
  two models apart the name says both.
- ``layouts`` pick the frame specs a device's payloads decode with ("SPARK (fw 25+)":
  firmware 25 moved the SPARK's status frames), the same way but on apis only.
- ``quirks`` are vendor id habits the monitor notes once (Victor SPX on device type 1).

Everything may change as more apis are seen: call again with the growing set.
"""

from __future__ import annotations

import json
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

from canwatch.spec import shared_dir

ApiRange = tuple[int, int]  # inclusive

#: What a rule reads from a device: its api ids, and where known the latest payload
#: of each (a plain collection of api ids passes no payload test).
ApiPayloads = Mapping[int, bytes] | Collection[int]


@dataclass(frozen=True, slots=True)
class PayloadTest:
    """``length`` bits at ``start`` of the latest ``api`` frame (LE bit stream) == ``equals``."""

    api: int
    start: int
    length: int
    equals: int

    def passes(self, data: bytes) -> bool:
        end = self.start + self.length
        if len(data) * 8 < end:
            return False
        value = (int.from_bytes(data, "little") >> self.start) & ((1 << self.length) - 1)
        return value == self.equals


@dataclass(frozen=True, slots=True)
class ModelRule:
    model: str
    device_type: int
    manufacturer: int
    any_api: tuple[ApiRange, ...] = ()  # empty: any api at all
    no_api: tuple[ApiRange, ...] = ()
    payload: PayloadTest | None = None
    note: str | None = None
    source: str = ""

    def matches(self, device_type: int, manufacturer: int, apis: ApiPayloads) -> bool:
        if device_type != self.device_type or manufacturer != self.manufacturer or not apis:
            return False
        if self.any_api and not any(_hit(a, self.any_api) for a in apis):
            return False
        if any(_hit(a, self.no_api) for a in apis):
            return False
        test = self.payload
        if test is None:
            return True
        if not isinstance(apis, Mapping):
            return False
        data = apis.get(test.api)
        return data is not None and test.passes(data)


@dataclass(frozen=True, slots=True)
class LayoutRule:
    layout: str  # a frame spec's model or alias
    device_type: int
    manufacturer: int
    any_api: tuple[ApiRange, ...] = ()
    no_api: tuple[ApiRange, ...] = ()

    def matches(self, device_type: int, manufacturer: int, api_ids: Collection[int]) -> bool:
        if device_type != self.device_type or manufacturer != self.manufacturer or not api_ids:
            return False
        if self.any_api and not any(_hit(a, self.any_api) for a in api_ids):
            return False
        return not any(_hit(a, self.no_api) for a in api_ids)


@dataclass(frozen=True, slots=True)
class Quirk:
    device_type: int
    manufacturer: int
    note: str
    source: str


@dataclass(frozen=True, slots=True)
class ModelTables:
    rules: tuple[ModelRule, ...]
    layouts: tuple[LayoutRule, ...]
    quirks: tuple[Quirk, ...]

    def quirk(self, device_type: int, manufacturer: int) -> Quirk | None:
        for q in self.quirks:
            if q.device_type == device_type and q.manufacturer == manufacturer:
                return q
        return None

    # payload_apis' answers, one per pair asked (the rules never change)
    _payload_apis: dict[tuple[int, int], tuple[int, ...]] = field(
        default_factory=dict, compare=False, repr=False
    )

    def payload_apis(self, device_type: int, manufacturer: int) -> tuple[int, ...]:
        """The apis whose payloads this pair's rules read, in order (empty: none)."""
        pair = (device_type, manufacturer)
        found = self._payload_apis.get(pair)
        if found is None:
            found = self._payload_apis[pair] = tuple(
                dict.fromkeys(
                    r.payload.api
                    for r in self.rules
                    if r.payload is not None
                    and r.device_type == device_type
                    and r.manufacturer == manufacturer
                )
            )
        return found

    def has_payload_rules(self, device_type: int, manufacturer: int) -> bool:
        """Can more frames of the same apis still change this pair's model?"""
        return bool(self.payload_apis(device_type, manufacturer))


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


def _ranges(items: Any) -> tuple[ApiRange, ...]:
    return tuple(parse_api_range(a) for a in items or ())


def build_rules(doc: Mapping[str, Any]) -> tuple[ModelRule, ...]:
    out = []
    for r in doc["rules"]:
        p = r.get("payload")
        out.append(
            ModelRule(
                model=str(r["model"]),
                device_type=int(r["device_type"]),
                manufacturer=int(r["manufacturer"]),
                any_api=_ranges(r.get("any_api")),
                no_api=_ranges(r.get("no_api")),
                payload=PayloadTest(
                    parse_api_range(p["api"])[0],
                    int(p["start"]),
                    int(p["length"]),
                    int(p["equals"]),
                )
                if p
                else None,
                note=r.get("note"),
                source=str(r.get("source", "")),
            )
        )
    return tuple(out)


def build_tables(doc: Mapping[str, Any]) -> ModelTables:
    return ModelTables(
        rules=build_rules(doc),
        layouts=tuple(
            LayoutRule(
                layout=str(r["layout"]),
                device_type=int(r["device_type"]),
                manufacturer=int(r["manufacturer"]),
                any_api=_ranges(r.get("any_api")),
                no_api=_ranges(r.get("no_api")),
            )
            for r in doc.get("layouts", ())
        ),
        quirks=tuple(
            Quirk(int(q["device_type"]), int(q["manufacturer"]), str(q["note"]), str(q["source"]))
            for q in doc.get("quirks", ())
        ),
    )


@lru_cache(maxsize=4)
def load_model_tables(root: Path | None = None) -> ModelTables:
    """``frc/models.json`` under ``root`` (default: the shared folder), loaded once."""
    path = (root or shared_dir()) / "frc" / "models.json"
    with path.open(encoding="utf-8") as f:
        doc = json.load(f)
    return build_tables(doc)


def load_model_rules(root: Path | None = None) -> tuple[ModelRule, ...]:
    return load_model_tables(root).rules


def guess_model(
    device_type: int,
    manufacturer: int,
    apis: ApiPayloads,
    rules: tuple[ModelRule, ...] | None = None,
) -> str | None:
    """The model name of the first matching rule, or ``None`` (unknown / nothing seen).

    ``apis``: the api ids the device sent, or a mapping of them to their latest payload
    (needed by the rules that read a field, e.g. a SPARK's model bits)."""
    for rule in load_model_tables().rules if rules is None else rules:
        if rule.matches(device_type, manufacturer, apis):
            return rule.model
    return None


def frame_layout(
    device_type: int,
    manufacturer: int,
    api_ids: Collection[int],
    layouts: tuple[LayoutRule, ...] | None = None,
) -> str | None:
    """The frame-spec model to decode this device's payloads with, or ``None`` (the only
    spec of the device type and manufacturer, if there is one, decides)."""
    for rule in load_model_tables().layouts if layouts is None else layouts:
        if rule.matches(device_type, manufacturer, api_ids):
            return rule.layout
    return None
