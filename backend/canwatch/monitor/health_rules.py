"""The health rules (``shared/frc/health.json``) loaded into lookup tables: which frame's
which signal means what, how loud, and what to check.

No code per vendor: a rule names a device type, manufacturer, api and the frame spec's
signal; :mod:`canwatch.monitor.health` judges them on frame timestamps.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

from canwatch.spec import shared_dir

EVENTS = (
    "device_fault",
    "sticky_fault",
    "device_reset",
    "brownout",
    "breaker_fault",
    "duplicate_device",
)
SEVERITIES = ("critical", "warning", "info")
WatchKey = tuple[int, int, int]  # device_type, manufacturer, api id


class HealthRulesError(ValueError):
    """health.json is unusable: the message names the rule."""


@dataclass(frozen=True, slots=True)
class FlagRule:
    """One boolean signal and what it means when true."""

    signal: str
    event: str
    words: str  # the chip a mechanic reads: "Brownout", "Has reset"
    severity: str
    state: str  # "active" or "sticky"
    meaning: str
    check: str
    channel: int | None = None  # power channel of a per-channel rule ({n})


@dataclass(frozen=True, slots=True)
class Firmware:
    group: str  # devices compared with each other ("SPARK MAX / SPARK Flex")
    version: str  # format over the frame's signals


@dataclass(slots=True)
class FrameWatch:
    """Everything the health engine reads from one (type, manufacturer, api)."""

    device_type: int
    manufacturer: int
    api: int
    model: str  # the frame spec model that decodes it
    flags: list[FlagRule] = field(default_factory=list)
    voltage: str | None = None  # battery voltage signal (a PDH / PDP)
    currents: list[tuple[str, int]] = field(default_factory=list)  # (signal, channel)
    identity: str | None = None  # a device-unique serial signal
    firmware: Firmware | None = None
    source: str = ""


@dataclass(frozen=True, slots=True)
class Brownout:
    warning_volts: float = 7.0
    critical_volts: float = 6.3
    recover_margin_volts: float = 0.3
    plausible_min_volts: float = 4.5


@dataclass(frozen=True, slots=True)
class LostPower:
    flowing_amps: float = 0.5
    zero_amps: float = 0.125


@dataclass(slots=True)
class HealthRules:
    watches: dict[WatchKey, FrameWatch]
    brownout: Brownout
    lost_power: LostPower
    #: (device_type, manufacturer) of power distributors -> channel count
    power_devices: dict[tuple[int, int], int]
    revision: str = ""

    def rules_for(self, device_type: int, manufacturer: int) -> list[FlagRule]:
        return [
            r
            for (t, m, _), w in self.watches.items()
            if (t, m) == (device_type, manufacturer)
            for r in w.flags
        ]


def _api_list(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.strip().partition("-")
        a = int(lo, 16)
        b = int(hi, 16) if hi else a
        out.extend(range(a, b + 1))
    return out


def _watch(watches: dict[WatchKey, FrameWatch], item: dict[str, Any], api: int) -> FrameWatch:
    key = (int(item["device_type"]), int(item["manufacturer"]), api)
    w = watches.get(key)
    if w is None:
        w = watches[key] = FrameWatch(key[0], key[1], api, str(item["model"]))
        w.source = str(item.get("source", ""))
    return w


def parse_health_rules(doc: dict[str, Any]) -> HealthRules:
    watches: dict[WatchKey, FrameWatch] = {}
    power: dict[tuple[int, int], int] = {}
    for item in doc.get("power", []):
        pair = (int(item["device_type"]), int(item["manufacturer"]))
        power[pair] = int(item["channels"])
        v = item.get("voltage")
        if v:
            _watch(watches, item, int(v["api"], 16)).voltage = str(v["signal"])
        for api in [a for s in item["current_apis"] for a in _api_list(s)]:
            _watch(watches, item, api)
    for item in doc.get("flags", []):
        pair = (int(item["device_type"]), int(item["manufacturer"]))
        for api in _api_list(str(item["api"])):
            w = _watch(watches, item, api)
            for signal, rule in item["signals"].items():
                event, severity, state = rule["event"], rule["severity"], rule["state"]
                if (
                    event not in EVENTS
                    or severity not in SEVERITIES
                    or state
                    not in (
                        "active",
                        "sticky",
                    )
                ):
                    raise HealthRulesError(
                        f"health.json: {signal}: event, severity or state not known "
                        f"({event}, {severity}, {state})"
                    )
                chans: list[int | None] = (
                    list(range(power.get(pair, 0))) if "{n}" in signal else [None]
                )
                for ch in chans:
                    name = signal.replace("{n}", str(ch)) if ch is not None else signal
                    w.flags.append(
                        FlagRule(
                            name,
                            event,
                            str(rule["words"]),
                            severity,
                            state,
                            str(rule["meaning"]),
                            str(rule["check"]),
                            ch,
                        )
                    )
    for item in doc.get("identity", []):
        _watch(watches, item, int(item["api"], 16)).identity = str(item["signal"])
    for item in doc.get("firmware", []):
        w = _watch(watches, item, int(item["api"], 16))
        w.firmware = Firmware(str(item["group"]), str(item["version"]))
    b = doc.get("brownout", {})
    lp = doc.get("lost_power", {})
    return HealthRules(
        watches,
        Brownout(
            float(b.get("warning_volts", 7.0)),
            float(b.get("critical_volts", 6.3)),
            float(b.get("recover_margin_volts", 0.3)),
            float(b.get("plausible_min_volts", 4.5)),
        ),
        LostPower(float(lp.get("flowing_amps", 0.5)), float(lp.get("zero_amps", 0.125))),
        power,
        str(doc.get("revision", "")),
    )


def _currents(doc: dict[str, Any], rules: HealthRules) -> None:
    """Per-channel current signals, attached to the frames that carry them (the frame
    spec says which api holds which channel; the rule only names the template)."""
    from canwatch.decode.signals import load_frame_specs

    specs = load_frame_specs()
    for item in doc.get("power", []):
        template = str(item["current"])
        for api in [a for s in item["current_apis"] for a in _api_list(s)]:
            spec = specs.frame_for(
                int(item["device_type"]), int(item["manufacturer"]), api, str(item["model"])
            )
            if spec is None:
                raise HealthRulesError(f"health.json: no frame spec for {item['model']} {api:#05x}")
            names = {s.name for s in spec.signals}
            w = rules.watches[(int(item["device_type"]), int(item["manufacturer"]), api)]
            for ch in range(int(item["channels"])):
                name = template.replace("{n}", str(ch))
                if name in names:
                    w.currents.append((name, ch))


@lru_cache(maxsize=4)
def load_health_rules(path: Path | None = None) -> HealthRules:
    """The rules from ``shared/frc/health.json`` (or ``path``), checked against the
    built-in frame specs: every signal a rule names must exist."""
    from canwatch.decode.signals import load_frame_specs

    file = path or shared_dir() / "frc" / "health.json"
    doc = json.loads(file.read_text(encoding="utf-8"))
    rules = parse_health_rules(doc)
    _currents(doc, rules)
    specs = load_frame_specs()
    for w in rules.watches.values():
        spec = specs.frame_for(w.device_type, w.manufacturer, w.api, w.model)
        if spec is None:
            raise HealthRulesError(f"health.json: no frame spec for {w.model} {w.api:#05x}")
        names = {s.name for s in spec.signals}
        # a per-channel rule ({n}) belongs to the frames that carry that channel
        w.flags = [r for r in w.flags if r.channel is None or r.signal in names]
        wanted = [r.signal for r in w.flags] + [s for s in (w.voltage, w.identity) if s is not None]
        missing = [s for s in wanted if s not in names]
        if missing:
            raise HealthRulesError(
                f"health.json: {w.model} {w.api:#05x} has no signal {', '.join(missing)}"
            )
    return rules
