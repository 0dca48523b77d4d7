"""``canwatch analyze --format text``: the analyze report as aligned tables for people."""

from __future__ import annotations

import datetime as dt
from collections.abc import Sequence
from typing import Any, Final

from canwatch.text import printable

#: Lines of the text report's long lists; the rest is counted ("... N more").
MAX_MODE_LINES: Final = 40
MAX_EVENT_LINES: Final = 500


def _table(headers: Sequence[str], rows: Sequence[Sequence[object]]) -> list[str]:
    cells = [[str(h) for h in headers]] + [["" if c is None else str(c) for c in r] for r in rows]
    widths = [max(len(row[i]) for row in cells) for i in range(len(headers))]
    lines = []
    for n, row in enumerate(cells):
        lines.append(
            "  ".join(
                c.rjust(w) if _numeric(c) and n else c.ljust(w)
                for c, w in zip(row, widths, strict=True)
            ).rstrip()
        )
        if n == 0:
            lines.append("  ".join("-" * w for w in widths))
    return lines


def _numeric(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _clock(t: float | None) -> str:
    if t is None:
        return "-"
    if t > 946_684_800:
        return dt.datetime.fromtimestamp(t, dt.UTC).strftime("%Y-%m-%d %H:%M:%S.%f")[:-3] + "Z"
    return f"{t:.3f} s"


def _matches(matches: list[dict[str, Any]]) -> list[str]:
    """One block per match: verdict, times, power and bus, problems, hints."""
    if not matches:
        return []
    out = ["", f"Matches ({len(matches)})"]
    for m in matches:
        volts = f"{m['min_voltage']:.2f} V" if m.get("min_voltage") is not None else "-"
        modes = " > ".join(x["mode"] for x in m["modes"])
        out.append(f"  {m['verdict']}")
        out.append(
            f"    {_clock(m['start'])} - {_clock(m['end'])} ({m['duration_s']:.0f} s)  {modes}"
        )
        out.append(
            f"    min battery {volts}  peak bus load {m['peak_bus_load'] * 100:.0f} %  "
            f"error frames {m['error_frames']}"
        )
        if len(m["problems"]) > 3:  # the verdict names the first three
            for p in m["problems"]:
                out.append(f"    - {p['text']}")
        for hint in m["hints"]:
            out.append(f"    hint: {hint}")
    return out


def render_text(report: dict[str, Any]) -> str:
    out: list[str] = []
    span = (report["end"] - report["start"]) if report["start"] is not None else 0.0
    out.append(
        f"{report['frames']} frames ({report['error_frames']} error frames, "
        f"{report['bad_lines']} bad lines) over {span:.3f} s, "
        f"{_clock(report['start'])} .. {_clock(report['end'])}"
    )
    out.append("")
    out.append("Buses")
    out += _table(
        ["bus", "frames", "error frames", "peak load %", "bus off"],
        [
            [
                b["name"],
                b["frames"],
                b["error_frames"],
                f"{b['utilization_peak'] * 100:.1f}",
                b["errors"]["bus_off"],
            ]
            for b in report["buses"]
        ],
    )
    out.append("")
    out.append(f"Devices ({len(report['devices'])})")
    rows = []
    for d in report["devices"]:
        periods = [
            a["period_ms"] for a in d["apis"] if a["period_ms"] is not None and a["evidence"]
        ]
        rows.append(
            [
                d["bus"],
                d["label"],
                d["status"],
                d["device_number"],
                d["frames"],
                d["host_frames"],
                len(d["apis"]),
                f"{min(periods):.1f}" if periods else "-",
                d.get("outages", 0),
                f"{d['longest_outage_ms']:.0f}" if d.get("longest_outage_ms") else "-",
            ]
        )
    out += _table(
        [
            "bus",
            "device",
            "status",
            "number",
            "frames",
            "from host",
            "apis",
            "fastest ms",
            "outages",
            "longest ms",
        ],
        rows,
    )
    other = report.get("other_traffic", [])
    if other:
        out.append("")
        kinds: dict[str, list[int]] = {}
        for row in other:
            entry = kinds.setdefault(row["kind"], [0, 0])
            entry[0] += 1
            entry[1] += row["frames"]
        out.append(f"Other traffic ({len(other)} ids, not any device's own)")
        out += _table(["kind", "ids", "frames"], [[k, n, f] for k, (n, f) in sorted(kinds.items())])
    hb = report["heartbeat"]
    out.append("")
    period = f"{hb['period_ms']:.1f} ms" if hb["period_ms"] is not None else "-"
    shown = len(hb["samples"])
    total = hb.get("samples_total", shown)
    counted = f"{shown} samples" if total == shown else f"{shown} of {total} samples"
    out.append(f"Heartbeat: {hb['frames']} frames, median period {period}, {counted}")
    modes: list[tuple[float, str, int, str, str]] = []
    for s in hb["samples"]:
        if not modes or modes[-1][1] != s["mode"]:
            # the controller's date only once its clock is set: before the Driver
            # Station sets it, the date is a default, not the match's
            date = s["time_utc"] if s.get("clock_synced") and s["time_utc"] else "clock not set"
            modes.append((s["t"], s["mode"], s["match_number"], s["bus"], date))
    for t, mode, number, bus, date in modes[:MAX_MODE_LINES]:
        out.append(f"  {_clock(t)}  {bus}  {mode}  match {number}  ({date})")
    if len(modes) > MAX_MODE_LINES:
        out.append(f"  ... {len(modes) - MAX_MODE_LINES} more mode changes (use --format json)")
    out += _matches(report.get("matches", []))
    health = report.get("device_health", [])
    if health:
        out.append("")
        out.append(f"Device health ({len(health)})")
        for d in health:
            chips = ", ".join(
                c["words"] + (" (since power-up)" if c["state"] == "sticky" else "")
                for c in d["faults"]
            )
            fw = f"  firmware {d['firmware']}" if d.get("firmware") else ""
            resets = f"  resets {d['resets']}" if d.get("resets") else ""
            out.append(f"  {d['label']}{fw}{resets}{'  ' + chips if chips else ''}")
    events = report["events"]
    out.append("")
    out.append(f"Events ({len(events)})")
    for e in events[:MAX_EVENT_LINES]:
        count = f" x{e['count']}" if e.get("count", 1) > 1 else ""
        out.append(
            f"  {_clock(e['t'])}  {e['severity']:<8}  {e['bus']:<8}  {e['kind']:<26}  {e['message']}{count}"
        )
    if len(events) > MAX_EVENT_LINES:
        out.append(f"  ... {len(events) - MAX_EVENT_LINES} more (use --format json)")
    active = report.get("alarms_active_at_end", [])
    out.append("")
    out.append(f"Alarms active at end ({len(active)})")
    for a in active:
        out.append(f"  {a['severity']:<8}  {a['bus']:<8}  {a['message']}")
    # every field may come from a file or the bus (a roster name, a bus name): no
    # control character reaches the terminal, and none can start a forged line
    return "\n".join(printable(line, None) for line in out) + "\n"
