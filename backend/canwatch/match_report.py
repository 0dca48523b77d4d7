"""Match reports: each match the heartbeat cut (:mod:`canwatch.monitor.matches`) told as a
story from the events inside it: a one-line verdict, the problems (each with the event
kinds it sums up), the devices' outages, faults, resets and brownouts, the minimum
battery voltage, the peak bus load, the error frames and the root-cause hints.

Plain data for ``canwatch analyze`` (text and ``matches[]`` in JSON) and REST
``/api/matches``; the same function serves a finished log and a live robot.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from canwatch.monitor.events import Event
from canwatch.timefmt import iso_utc

if TYPE_CHECKING:
    from canwatch.monitor.matches import MatchRecord
    from canwatch.monitor.monitor import Monitor

CAUSE_WORDS = {
    "lost_power": "lost power",
    "lost_can": "lost CAN",
    "brownout": "dropped out in a brownout",
    "unknown": "went silent",
}
DEVICE_KINDS = (
    "device_offline",
    "device_reset",
    "device_fault",
    "sticky_fault",
    "breaker_fault",
    "duplicate_device",
    "brownout",
)
LOUD = ("critical", "warning")
RESET_AFTER = 3.0  # a reset this soon after an outage ends is that outage's story


def match_name(monitor: Monitor, m: MatchRecord, practice_index: int) -> str:
    if m.practice:
        return f"Practice {practice_index}"
    short = monitor.spec.tournament_short.get(m.match_type, "") or "M"
    name = f"{short}{m.match_number}"
    return f"{name} replay {m.replay_number}" if m.replay_number else name


def match_name_at(monitor: Monitor, m: MatchRecord) -> str:
    """``m``'s name as the match reports give it (practice runs are numbered)."""
    practice = sum(1 for x in monitor.match_log.matches if x.practice and x.id <= m.id)
    return match_name(monitor, m, practice)


def _when(e: Event) -> str:
    match = e.match
    if match is None:
        return f"at {e.t:.1f} s"
    if match.match_time != 255:
        return f"at T-{match.match_time} s {match.mode}"
    return f"in {match.mode}"


def _who(e: Event) -> str:
    if e.device is None:
        return e.bus
    return e.device.name or e.device.label or e.device.key


def _plain(e: Event) -> str:
    """The event's message without the match suffix ``_emit`` appended."""
    text = e.message
    if e.match is not None:
        suffix = f", {e.match.describe()}"
        if text.endswith(suffix):
            text = text[: -len(suffix)]
    return text


def _duration(ms: Any) -> str:
    if not isinstance(ms, int | float):
        return ""
    return f"{ms / 1000:.1f} s" if ms >= 1000 else f"{ms:.0f} ms"


def _problems(events: list[Event], end_open: bool) -> list[dict[str, Any]]:
    problems: list[dict[str, Any]] = []
    resets_told: set[int] = set()
    outages: dict[str, dict[str, Any]] = {}  # device key -> latest outage problem
    repeats: dict[tuple[str, str], dict[str, Any]] = {}
    for e in events:
        if e.severity not in LOUD:
            continue
        if e.kind == "device_offline":
            cause = str(e.fields.get("cause") or "unknown")
            outage = e.fields.get("outage_ms")
            what = CAUSE_WORDS.get(cause, "went silent")
            if outage is not None:
                text = f"{_who(e)} {what} for {_duration(outage)} {_when(e)}"
            else:
                back = "not back yet" if end_open else "never came back"
                text = f"{_who(e)} {what} {_when(e)}, {back}"
            p = {
                "kinds": ["device_offline"],
                "text": text,
                "t": e.t,
                "severity": e.severity,
                "device": e.device.to_dict() if e.device else None,
                "cause": cause,
                "hint": e.fields.get("hint"),
                "events": [e.seq],
            }
            problems.append(p)
            if e.device is not None:
                outages[e.device.key] = p
                p["_until"] = e.t + float(outage or 0) / 1000.0 + RESET_AFTER
        elif e.kind == "device_reset":
            p_out = outages.get(e.device.key) if e.device else None
            if p_out is not None and e.t <= p_out["_until"]:
                p_out["kinds"].append("device_reset")
                p_out["text"] += ", rebooted"
                p_out["events"].append(e.seq)
                resets_told.add(e.seq)
                continue
            problems.append(_one(e, f"{_who(e)} rebooted {_when(e)}"))
        elif e.kind == "brownout":
            v = e.fields.get("min_voltage")
            volts = f"battery down to {v:.2f} V" if isinstance(v, int | float) else "reported"
            dur = _duration(e.fields.get("duration_ms"))
            lasting = f" for {dur}" if e.fields.get("end") is not None and dur else ""
            problems.append(_one(e, f"brownout: {volts}{lasting} {_when(e)}"))
        elif e.kind == "breaker_fault":
            powered = e.fields.get("powered")
            on = f" ({powered})" if powered else ""
            how = "current fell to 0" if e.fields.get("inferred") else "breaker tripped"
            problems.append(
                _one(e, f"{_who(e)} channel {e.fields.get('channel')}{on}: {how} {_when(e)}")
            )
        else:
            # the same kind on the same device (or bus) again: one problem, counted
            key = (e.kind, e.device.key if e.device else e.bus)
            same = repeats.get(key)
            if same is not None:
                same["events"].append(e.seq)
                same["text"] = f"{same['_text']} (x{len(same['events'])})"
                continue
            p = _one(e, f"{e.kind}: {_plain(e)}")
            p["_text"] = p["text"]
            repeats[key] = p
            problems.append(p)
    for p in problems:
        p.pop("_until", None)
        p.pop("_text", None)
        p["t_utc"] = iso_utc(p["t"])
    return problems


def _one(e: Event, text: str) -> dict[str, Any]:
    return {
        "kinds": [e.kind],
        "text": text,
        "t": e.t,
        "severity": e.severity,
        "device": e.device.to_dict() if e.device else None,
        "events": [e.seq],
    }


def _devices(events: list[Event]) -> list[dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for e in events:
        if e.device is None or e.kind not in DEVICE_KINDS:
            continue
        d = out.get(e.device.key)
        if d is None:
            d = out[e.device.key] = {
                "device": e.device.to_dict(),
                "outages": 0,
                "longest_outage_ms": 0.0,
                "resets": 0,
                "faults": [],
                "sticky_faults": [],
                "brownouts": 0,
                "breaker_faults": 0,
                "causes": [],
            }
        if e.kind == "device_offline":
            d["outages"] += 1
            ms = e.fields.get("outage_ms")
            if isinstance(ms, int | float):
                d["longest_outage_ms"] = max(d["longest_outage_ms"], float(ms))
            cause = e.fields.get("cause")
            if cause and cause not in d["causes"]:
                d["causes"].append(cause)
        elif e.kind == "device_reset":
            d["resets"] += 1
        elif e.kind == "device_fault":
            for w in e.fields.get("faults", []):
                if w not in d["faults"]:
                    d["faults"].append(w)
        elif e.kind == "sticky_fault":
            for w in e.fields.get("faults", []):
                if w not in d["sticky_faults"]:
                    d["sticky_faults"].append(w)
        elif e.kind == "brownout":
            d["brownouts"] += 1
        elif e.kind == "breaker_fault":
            d["breaker_faults"] += 1
    return list(out.values())


def verdict(name: str, problems: list[dict[str, Any]]) -> str:
    if not problems:
        return f"{name}: no problems"
    n = len(problems)
    shown = "; ".join(p["text"] for p in problems[:3])
    more = f"; and {n - 3} more" if n > 3 else ""
    return f"{name}: {n} problem{'s' if n != 1 else ''}: {shown}{more}"


def _battery_now(monitor: Monitor) -> float | None:
    """The latest battery voltage any PDH / PDP reported (V)."""
    readings = monitor.health.voltage.values()
    if not readings:
        return None
    return round(max(readings)[1], 3)


def match_report(monitor: Monitor, m: MatchRecord, practice_index: int) -> dict[str, Any]:
    events = [
        e for e in monitor.events.sorted_by_time() if m.start <= e.t and (e.t <= m.end or m.open)
    ]
    name = match_name(monitor, m, practice_index)
    problems = _problems(events, m.open)
    hints: list[str] = []
    for e in events:
        hint = e.fields.get("hint") if e.kind == "device_offline" else None
        if isinstance(hint, str) and "group" not in e.fields:
            hint = f"{_who(e)}: {hint}"  # a group's hint names its devices itself
        if isinstance(hint, str) and hint not in hints:
            hints.append(hint)
    return {
        "match_id": m.id,
        "name": name,
        "match_number": m.match_number,
        "match_type": m.match_type,
        "match_type_name": monitor.spec.tournament_name(m.match_type),
        "replay_number": m.replay_number,
        "practice": m.practice,
        "live": m.open,
        "bus": m.bus,
        "start": m.start,
        "end": m.end,
        "duration_s": round(m.end - m.start, 3),
        "verdict": verdict(name, problems),
        "problems": problems,
        "modes": [{"t": t, "t_utc": iso_utc(t), "mode": mode} for t, mode in m.modes],
        "devices": _devices(events),
        "min_voltage": round(m.min_voltage, 3) if m.min_voltage is not None else None,
        "battery_now": _battery_now(monitor) if m.open else None,
        "peak_bus_load": round(m.peak_bus_load, 4),
        "error_frames": m.error_frames,
        "hints": hints,
        "events": len(events),
    }


def match_reports(monitor: Monitor) -> list[dict[str, Any]]:
    """Every match so far, oldest first."""
    out = []
    practice = 0
    for m in monitor.match_log.matches:
        if m.practice:
            practice += 1
        out.append(match_report(monitor, m, practice))
    return out
