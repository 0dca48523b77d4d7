"""Run every benchmark in bench/ and write BENCHMARKS.md at the repo root.

``pipeline_bench.py`` and ``analyze_bench.py`` report structured figures (tables with
their baselines and ratios, below); any other ``bench/*_bench.py`` is run with the same
``--quick`` choice and its output is included as printed.

    .venv/bin/python bench/run_all.py            # full figures -> BENCHMARKS.md (~15 min)
    .venv/bin/python bench/run_all.py --quick    # CI: seconds; prints the page, writes
                                                 # nothing unless --output is given
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

import common
from common import fmt_rate

BENCH = Path(__file__).resolve().parent
STRUCTURED = ("pipeline_bench.py", "analyze_bench.py", "browser_bench.py", "noise_bench.py")
TARGET_PIPELINE = 250_000  # frames/s on one core (the target)
TARGET_ANALYZE = 1.5  # analyze frames/s over can.LogReader's, same file (aim 3x)
TARGET_LONG_TASK_MS = 50.0  # browser: no task over this
TARGET_BUSY = 0.25  # browser: main thread busy share under this


def run(script: str, quick: bool, json_out: Path | None) -> tuple[str, float]:
    argv = [sys.executable, str(BENCH / script)]
    if quick:
        argv.append("--quick")
    if json_out is not None:
        argv += ["--json", str(json_out)]
    start = time.perf_counter()
    proc = subprocess.run(argv, capture_output=True, text=True, check=False)
    elapsed = time.perf_counter() - start
    sys.stdout.write(proc.stdout)
    if proc.returncode != 0:
        sys.stderr.write(proc.stderr)
        raise SystemExit(f"{script} failed with exit code {proc.returncode}")
    return proc.stdout, elapsed


def pipeline_section(data: dict[str, Any]) -> list[str]:
    ref = data["reference"]
    refs = ref["results"] or {}
    out = [
        "## Pipeline: decode + state + alarms, frames in memory",
        "",
        f"`bench/pipeline_bench.py`: {data['frames']:,} frames per mix, median of "
        f"{data['repeat']} runs, frames per CPU second. Baselines measured in the same run: "
        "a bare loop touching each frame, and the pre-optimisation implementation "
        f"(git `{ref['rev']}`, run from `git archive` in a child process). "
        "*same*: its report equals ours (events compared without sequence numbers).",
        "",
        "| mix | bare loop /s | pipeline /s | pipeline / bare | reference /s | speed-up | same | "
        f"target {TARGET_PIPELINE:,}/s |",
        "|---|---:|---:|---:|---:|---:|:-:|:-:|",
    ]
    for r in data["results"]:
        bare = r["figures"]["bare"]["rate_cpu"]
        pipe = r["figures"]["pipeline"]["rate_cpu"]
        rr = refs.get(r["mix"])
        ref_rate = rr["figures"]["pipeline"]["rate_cpu"] if rr else None
        out.append(
            f"| {r['mix']} | {fmt_rate(bare)} | {fmt_rate(pipe)} | {pipe / bare:.3f} | "
            + (f"{fmt_rate(ref_rate)} | {pipe / ref_rate:.2f}x | " if ref_rate else "- | - | ")
            + ("yes" if rr and rr["digest"] == r["digest"] else ("NO" if rr else "-"))
            + f" | {'met' if pipe >= TARGET_PIPELINE else 'missed'} |"
        )
    return [*out, ""]


def analyze_section(data: dict[str, Any]) -> list[str]:
    out = [
        "## `canwatch analyze` end to end vs `can.LogReader`",
        "",
        f"`bench/analyze_bench.py`: the demo robot's first {data['frames']:,} frames as "
        f"candump .log, BLF and ASC; median of {data['repeat']} runs, each a whole child "
        "process (start-up included), frames per CPU second of that process. The bare "
        "`can.LogReader` loop over the same file is measured in the same run.",
        "",
        "| format | file size | can.LogReader /s | analyze /s | ratio (CPU) | ratio (wall) | "
        f"target {TARGET_ANALYZE}x |",
        "|---|---:|---:|---:|---:|---:|:-:|",
    ]
    for r in data["results"]:
        lr = r["figures"]["logreader"]["rate_cpu"]
        an = r["figures"]["analyze"]["rate_cpu"]
        target = (
            ("met" if r["ratio_cpu"] >= TARGET_ANALYZE else "missed")
            if r["format"] == ".log"
            else "n/a (python-can's reader)"
        )
        out.append(
            f"| {r['format']} | {r['bytes'] / 1e6:.1f} MB | {fmt_rate(lr)} | {fmt_rate(an)} | "
            f"{r['ratio_cpu']:.2f}x | {r['ratio_wall']:.2f}x | {target} |"
        )
    return [*out, ""]


def browser_section(data: dict[str, Any]) -> list[str]:
    head = ["## Browser: the dashboard in Chromium", ""]
    if "skipped" in data:
        return [*head, f"`bench/browser_bench.py` skipped: {data['skipped']}", ""]
    rb = data["robot"]
    out = [
        *head,
        f"`bench/browser_bench.py`: {data['chromium']} headless {data['viewport']}, the built "
        f"frontend served by `canwatch serve --replay --loop` of {rb['devices']} devices "
        f"({rb['ids']} ids at 10 Hz, {rb['frames_per_s']:,.0f} frames/s on {rb['buses']} bus(es)), "
        f"{data['duration_s']:g} s of updates. Figures from the Chrome DevTools protocol: a "
        "trace per phase (top-level tasks on the page's main thread; long = over 50 ms), "
        "`Performance.getMetrics`, requestAnimationFrame in the page. Load average "
        f"{data['load_average_start']} -> {data['load_average_end']}; server "
        f"{data['server_cpu_share'] * 100:.0f} % of a core. *busy*: wall time in tasks / "
        "phase; *cpu*: their thread time (not stretched by other jobs on this shared "
        "machine). fps headless is paced by Chromium's internal 60 Hz clock.",
        "",
        "| phase | s | long tasks (wall / cpu) | longest ms (wall / cpu) | busy (wall / cpu) | "
        f"fps (rAF) | none over {TARGET_LONG_TASK_MS:.0f} ms (wall / cpu) | "
        f"busy < {TARGET_BUSY:.0%} (wall / cpu) |",
        "|---|---:|---:|---:|---:|---:|:-:|:-:|",
    ]
    for p in [*data["phases"], data["total"]]:
        info = p["name"] == "startup"
        ok = [
            p["longest_task_ms"] <= TARGET_LONG_TASK_MS,
            p["longest_task_cpu_ms"] <= TARGET_LONG_TASK_MS,
            p["busy_share"] < TARGET_BUSY,
            p["busy_cpu_share"] < TARGET_BUSY,
        ]
        v = ["info" if info else ("met" if x else "missed") for x in ok]
        out.append(
            f"| {p['name']}{' (page load)' if info else ''} | {p['duration_s']:.1f} | "
            f"{p['long_tasks']} / {p['long_tasks_by_cpu']} | "
            f"{p['longest_task_ms']:.1f} / {p['longest_task_cpu_ms']:.1f} | "
            f"{p['busy_share'] * 100:.1f} % / {p['busy_cpu_share'] * 100:.1f} % | "
            + (f"{p['fps_raf']:.1f}" if not info else "-")
            + f" | {v[0]} / {v[1]} | {v[2]} / {v[3]} |"
        )
    return [*out, ""]


def noise_section(data: dict[str, Any]) -> list[str]:
    """Alarms per minute on healthy traffic (target 0 critical, 0 warning) and faults found."""
    import noise_bench

    return [
        "## Alarm noise: healthy real-world traffic and injected faults",
        "",
        "`bench/noise_bench.py`: each healthy pattern of `tests/realtraffic.py` through the "
        "analyze pipeline (target: 0 critical and 0 warning alarms), then each fault "
        "injected into a healthy robot (it must raise the kind that names it).",
        "",
        noise_bench.render(data),
        "",
    ]


def page(
    info: dict[str, Any],
    quick: bool,
    structured: dict[str, dict[str, Any]],
    others: list[tuple[str, str, float]],
) -> str:
    lines = [
        "# Benchmarks",
        "",
        "Written by `bench/run_all.py`"
        + (" --quick (CI inputs: these figures only show the scripts run)" if quick else "")
        + ".",
        "",
        f"- Date: {info['date']}",
        f"- Machine: {info['nproc']} cores, {info['cpu']} ({info['platform']})",
        f"- Python: {info['implementation']} {info['python']}",
        f"- Load average at start: {info['load_average']} (a shared machine: figures are "
        "per CPU second, see bench/common.py)",
        "",
    ]
    if "pipeline_bench.py" in structured:
        lines += pipeline_section(structured["pipeline_bench.py"])
    if "analyze_bench.py" in structured:
        lines += analyze_section(structured["analyze_bench.py"])
    if "browser_bench.py" in structured:
        lines += browser_section(structured["browser_bench.py"])
    if "noise_bench.py" in structured:
        lines += noise_section(structured["noise_bench.py"])
    for script, output, elapsed in others:
        lines += [f"## `bench/{script}`", "", f"Output as printed ({elapsed:.0f} s):", ""]
        lines += ["```", output.rstrip(), "```", ""]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--quick", action="store_true", help="every script with --quick")
    p.add_argument("--output", type=Path, help="default: BENCHMARKS.md (not with --quick)")
    p.add_argument("--only", help="comma-separated script names to run")
    args = p.parse_args(argv)
    output = args.output or (None if args.quick else common.ROOT / "BENCHMARKS.md")
    info = common.machine()
    scripts = sorted(p.name for p in BENCH.glob("*_bench.py"))
    if args.only:
        scripts = [s for s in scripts if s in args.only.split(",")]
    structured: dict[str, dict[str, Any]] = {}
    others: list[tuple[str, str, float]] = []
    with tempfile.TemporaryDirectory() as tmp:
        for script in scripts:
            print(f"== {script}", flush=True)
            if script in STRUCTURED:
                json_out = Path(tmp) / f"{script}.json"
                run(script, args.quick, json_out)
                structured[script] = json.loads(json_out.read_text())
            else:
                output_text, elapsed = run(script, args.quick, None)
                others.append((script, output_text, elapsed))
    text = page(info, args.quick, structured, others)
    if output is None:
        print(text)
    else:
        output.write_text(text)
        print(f"wrote {output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
