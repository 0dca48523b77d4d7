"""Alarm noise: alarms per minute on healthy real-world traffic, and every injected fault found.

A false alarm is as bad as a missed one. Each healthy pattern (tests/realtraffic.py:
what real roboRIO and SystemCore captures carry) runs through the same Pipeline and
Monitor as ``canwatch analyze``; the target is 0 critical and 0 warning alarms. Each
fault is injected into a healthy robot; it must raise the alarm kind that names it, and
nothing else loud.

    .venv/bin/python bench/noise_bench.py             # 10 minutes of each pattern
    .venv/bin/python bench/noise_bench.py --quick     # CI: 1 minute each
    .venv/bin/python bench/noise_bench.py --json out.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
# CANWATCH_BENCH_BACKEND: measure another canwatch (a reference tree's backend/), as
# bench/common.py does
sys.path.insert(0, str(ROOT))
sys.path.insert(0, os.environ.get("CANWATCH_BENCH_BACKEND", str(ROOT / "backend")))

from tests import realtraffic as rt  # noqa: E402

from canwatch.frame import Frame  # noqa: E402
from canwatch.monitor.monitor import Monitor  # noqa: E402
from canwatch.pipeline import Pipeline  # noqa: E402
from canwatch.spec import load_spec  # noqa: E402

FIVE = ("can_s0", "can_s1", "can_s2", "can_s3", "can_s4")
PHASES = (
    rt.Phase(0.0),
    rt.Phase(20.0, enabled=True, autonomous=True, match_number=12, match_time=15),
    rt.Phase(35.0, enabled=True, match_number=12, match_time=135),
    rt.Phase(170.0, match_number=12),
)


def roborio_2020(s: float) -> list[Frame]:
    """Phoenix 5 Talons and Victors, a PDP, SPARKs with set-points, CTRE broadcasts,
    class-62 probes to numbers with nothing there, the controller's frame pairs; the
    controller's clock set 3 s in (the Driver Station connects)."""
    return rt.robot(0.0, s, phases=PHASES, clock_set_at=3.0)


def deduped_logger(s: float) -> list[Frame]:
    """The same robot, recorded by a logger that keeps only changed heartbeats."""
    return rt.deduped(rt.robot(0.0, s, phases=PHASES))


def systemcore_five_buses(s: float) -> list[Frame]:
    """SystemCore: the heartbeat on five buses, SPARKs and a PDH spread over them."""
    streams = []
    for k, bus in enumerate(FIVE):
        streams.append(rt.heartbeats(0.0, s, bus=bus, phases=PHASES))
        streams += [rt.spark(10 * k + n, 0.0, s, bus=bus, seed=k) for n in (1, 2, 3)]
    streams.append(rt.pdh(1, 0.0, s, bus="can_s0"))
    return rt.merged(*streams)


def phoenix6_unknown_apis(s: float) -> list[Frame]:
    """Devices whose frames are not public (a Talon FX on Phoenix 6, a Pigeon 2, a
    CANcoder: stand-in apis, periodic) beside known ones."""
    streams = [rt.heartbeats(0.0, s, phases=PHASES), rt.pdp(0, 0.0, s)]
    for n, (kind, apis) in enumerate(
        ((2, (0x160, 0x161, 0x162)), (4, (0x1A0, 0x1A1)), (7, (0x1C0, 0x1C1))), start=21
    ):
        for k, api in enumerate(apis):
            streams.append(
                rt.periodic(rt.frc_id(kind, 4, api, n), 0.003 * k, s, 0.010 * (k + 1), bytes(8))
            )
    return rt.merged(*streams)


def _spark_status1(number: int, s: float, flags: Callable[[float], int], **kw: Any) -> list[Frame]:
    """SPARK ``number`` (fw 25+) whose status 1 (0x2E1) payload is ``flags(t)`` as a
    little-endian integer (faults byte 0, warnings byte 2, sticky 3 and 5)."""
    base = [f for f in rt.spark(number, 0.0, s, **kw) if (f.arbitration_id >> 6) & 0x3FF != 0x2E1]
    status1 = [
        Frame(f.timestamp, f.bus, f.arbitration_id, flags(f.timestamp).to_bytes(8, "little"))
        for f in rt.spark(number, 0.0, s, **kw)
        if (f.arbitration_id >> 6) & 0x3FF == 0x2E1
    ]
    return rt.merged(base, status1)


HAS_RESET = 1 << 22  # status 1 warnings byte 2, bit 6 (REV's spark.public.dbc)
STICKY_HAS_RESET = 1 << 46  # sticky warnings byte 5, bit 6


def powered_robot(s: float) -> list[Frame]:
    """A robot on a PDH whose battery sags to 9.5 V on every hard push, with SPARKs that
    booted before the log (has reset latched, as after every power-up) and one with a
    sticky sensor fault from last week: nothing here is a problem now."""
    streams = [rt.heartbeats(0.0, s, phases=PHASES), rt.pdh(1, 0.0, s)]
    streams.append(_spark_status1(31, s, lambda t: HAS_RESET | STICKY_HAS_RESET))
    streams.append(_spark_status1(32, s, lambda t: STICKY_HAS_RESET | 1 << 26))  # sticky sensor
    streams.append(rt.spark(33, 0.0, s))
    return rt.merged(*streams)


HEALTHY: dict[str, Callable[[float], list[Frame]]] = {
    "roboRIO 2020 (Phoenix 5, probes, broadcasts)": roborio_2020,
    "logger keeping only changed heartbeats": deduped_logger,
    "SystemCore, heartbeat on five buses": systemcore_five_buses,
    "devices with unpublished frames (Phoenix 6)": phoenix6_unknown_apis,
    "PDH battery sag, SPARK boot flags and old sticky faults": powered_robot,
}


@dataclass(frozen=True)
class Fault:
    name: str
    expect: str  # the event kind that must say it
    frames: Callable[[float], list[Frame]]


def _with(s: float, *extra: list[Frame], **robot: Any) -> list[Frame]:
    return rt.merged(rt.robot(0.0, s, phases=PHASES, **robot), *extra)


def _spark_outage(s: float) -> list[Frame]:
    base = [f for f in rt.robot(0.0, s, phases=PHASES) if (f.arbitration_id & 0x3F) != 21
            or (f.arbitration_id >> 16) & 0xFF != 5]  # fmt: skip
    return rt.merged(base, rt.spark(21, 0.0, s, outages=[(s / 2, s / 2 + 1.5)]))


def _unplugged_talon(s: float) -> list[Frame]:
    return _with(s, rt.phoenix5_motor(9, 0.0, s, answers=False))


def _heartbeat_stops(s: float) -> list[Frame]:
    return [f for f in rt.robot(0.0, s, phases=PHASES)
            if not (f.arbitration_id == rt.HEARTBEAT and s / 2 <= f.timestamp < s / 2 + 1)]  # fmt: skip


def _one_bus_misses(s: float) -> list[Frame]:
    return [f for f in systemcore_five_buses(s)
            if not (f.bus == "can_s2" and f.arbitration_id == rt.HEARTBEAT
                    and s / 2 <= f.timestamp < s / 2 + 1)]  # fmt: skip


def _duplicate_number(s: float) -> list[Frame]:
    twin = [Frame(round(f.timestamp + 0.105, 6), f.bus, f.arbitration_id, f.data)
            for f in rt.spark(22, 0.0, s - 0.2, setpoints=False, seed=9)]  # fmt: skip
    return _with(s, twin)


def _disable_broadcast(s: float) -> list[Frame]:
    return _with(s, [Frame(s / 2, "can0", 0x00000000, b"")])


def _bus_off(s: float) -> list[Frame]:
    return _with(s, [Frame(s / 2, "can0", 0x40, bytes(8), is_error=True)])


def _two_controllers(s: float) -> list[Frame]:
    second = rt.heartbeats(s / 2, s, phases=[rt.Phase(0.0, enabled=False, match_number=99)])
    return _with(s, [Frame(round(f.timestamp + 0.007, 6), f.bus, f.arbitration_id, f.data)
                     for f in second])  # fmt: skip


def _brownout(s: float) -> list[Frame]:
    dip = (s / 2, s / 2 + 0.3)
    frames = []
    low = (round(6.0 / 0.0078125) | 1 << 12 | 1 << 16).to_bytes(8, "little")  # + brownout bit
    for f in powered_robot(s):
        status4 = (f.arbitration_id >> 6) & 0x3FF == 0x064 and (f.arbitration_id >> 16) & 0xFF == 5
        if status4 and dip[0] <= f.timestamp < dip[1]:
            f = Frame(f.timestamp, f.bus, f.arbitration_id, low)
        frames.append(f)
    return frames


def _spark_reset(s: float) -> list[Frame]:
    at = s / 2
    base = [f for f in powered_robot(s) if (f.arbitration_id & 0x3F) != 33]
    return rt.merged(
        base,
        _spark_status1(33, s, lambda t: HAS_RESET if t >= at + 0.8 else 0,
                       outages=[(at, at + 0.8)]),
    )  # fmt: skip


def _two_serials(s: float) -> list[Frame]:
    twin = [
        Frame(round(f.timestamp + 0.005, 6), f.bus, f.arbitration_id,
              (0x7777_0000).to_bytes(4, "little") if (f.arbitration_id >> 6) & 0x3FF == 0x2F0
              else f.data)
        for f in rt.spark(33, 0.0, s, setpoints=False, seed=5)
    ]  # fmt: skip
    return rt.merged(powered_robot(s), twin)


def _overcurrent(s: float) -> list[Frame]:
    base = [f for f in powered_robot(s) if (f.arbitration_id & 0x3F) != 33]
    return rt.merged(
        base,
        _spark_status1(33, s, lambda t: 1 << 17 if s / 2 <= t < s / 2 + 1 else 0),
    )


FAULTS = (
    Fault("SPARK silent 1.5 s", "device_offline", _spark_outage),
    Fault("Talon commanded, unplugged", "device_unanswered", _unplugged_talon),
    Fault("heartbeat stops 1 s", "heartbeat_lost", _heartbeat_stops),
    Fault("heartbeat missing on one of five buses", "bus_heartbeat_lost", _one_bus_misses),
    Fault("two SPARKs with one number", "frame_too_fast", _duplicate_number),
    Fault("Disable broadcast", "broadcast", _disable_broadcast),
    Fault("bus off", "bus_off", _bus_off),
    Fault("two heartbeat sources", "heartbeat_duplicate", _two_controllers),
    Fault("battery dips to 6.0 V (PDH brownout)", "brownout", _brownout),
    Fault("SPARK reboots while enabled", "device_reset", _spark_reset),
    Fault("two SPARKs, two serials, one id", "duplicate_device", _two_serials),
    Fault("SPARK over current warning", "device_fault", _overcurrent),
)


def run(frames: list[Frame]) -> Monitor:
    monitor = Monitor(load_spec())
    Pipeline(monitor).feed_all(frames)
    return monitor


def healthy(seconds: float) -> list[dict[str, Any]]:
    out = []
    for name, build in HEALTHY.items():
        frames = build(seconds)
        monitor = run(frames)
        loud = [e for e in monitor.events.events if e.severity != "info"]
        minutes = seconds / 60.0
        out.append(
            {
                "pattern": name,
                "minutes": round(minutes, 2),
                "frames": len(frames),
                "devices": len(monitor.devices),
                "critical_per_min": round(sum(e.severity == "critical" for e in loud) / minutes, 3),
                "warning_per_min": round(sum(e.severity == "warning" for e in loud) / minutes, 3),
                "info_per_min": round(
                    sum(e.severity == "info" for e in monitor.events.events) / minutes, 3
                ),
                "loud": sorted({f"{e.kind}: {e.message}" for e in loud})[:5],
            }
        )
    return out


def faults(seconds: float) -> list[dict[str, Any]]:
    out = []
    for fault in FAULTS:
        monitor = run(fault.frames(seconds))
        loud = [e for e in monitor.events.events if e.severity != "info"]
        found = [e for e in monitor.events.events if e.kind == fault.expect]
        others = sorted({e.kind for e in loud if e.kind != fault.expect})
        out.append(
            {
                "fault": fault.name,
                "expect": fault.expect,
                "found": bool(found),
                "times": len(found),
                "other_loud": others,
            }
        )
    return out


def render(result: dict[str, Any]) -> str:
    lines = [
        f"Healthy traffic ({result['seconds'] / 60:.0f} min each): alarms per minute",
        "",
        "| pattern | frames | devices | critical/min | warning/min | info/min |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for r in result["healthy"]:
        lines.append(
            f"| {r['pattern']} | {r['frames']:,} | {r['devices']} | {r['critical_per_min']} | "
            f"{r['warning_per_min']} | {r['info_per_min']} |"
        )
    lines += ["", "Injected faults", "", "| fault | expected | found | times | other loud |",
              "|---|---|:-:|---:|---|"]  # fmt: skip
    for r in result["faults"]:
        lines.append(
            f"| {r['fault']} | `{r['expect']}` | {'yes' if r['found'] else 'NO'} | {r['times']} "
            f"| {', '.join(r['other_loud']) or '-'} |"
        )
    quiet = all(r["critical_per_min"] == 0 and r["warning_per_min"] == 0 for r in result["healthy"])
    found = all(r["found"] for r in result["faults"])
    lines += ["", f"target 0 critical / 0 warning on healthy traffic: {'met' if quiet else 'MISSED'}; "
              f"every fault found: {'yes' if found else 'NO'}"]  # fmt: skip
    for r in result["healthy"]:
        for text in r["loud"]:
            lines.append(f"  {r['pattern']}: {text}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--seconds", type=float, default=600.0, help="of each healthy pattern")
    p.add_argument("--quick", action="store_true", help="CI: 60 s of each")
    p.add_argument("--json", type=Path, help="write the results here")
    args = p.parse_args(argv)
    seconds = 60.0 if args.quick else args.seconds
    result = {
        "seconds": seconds,
        "healthy": healthy(seconds),
        "faults": faults(min(seconds, 120.0)),
    }
    print(render(result))
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
