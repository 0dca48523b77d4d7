"""``canwatch analyze`` end to end vs bare ``can.LogReader`` iteration of the same file.

The input is the demo robot's first N frames (default 1,000,000, about 300 s of a
two-bus robot) written three ways: candump ``.log`` (as ``canwatch demo`` writes it),
and ``.blf`` / ``.asc`` by python-can's own writers. For each file, in the same run,
alternating:

``logreader``  a child process: ``for msg in can.LogReader(path): n += 1``
``analyze``    a child process: ``python -m canwatch.cli analyze path --format json``
               (read, decode, state, alarms, the report), its report checked for N
               frames.

Both are timed as whole processes (interpreter start and imports included), by the
child's CPU time (see common.py; wall time is in the JSON). ``.log`` goes through
canwatch's own candump parser; ``.blf`` and ``.asc`` through python-can's readers, as
can.LogReader does, so there the ratio is bounded by python-can's parsing.

    .venv/bin/python bench/analyze_bench.py            # 1,000,000 frames, 3 runs
    .venv/bin/python bench/analyze_bench.py --quick    # CI: 20,000 frames, 1 run

Generated logs are cached in the temp directory (``--clear-cache`` rebuilds them).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

import common
from common import Figure, fmt_rate

FORMATS = (".log", ".blf", ".asc")

LOGREADER = """\
import sys
import can
n = 0
for _ in can.LogReader(sys.argv[1]):
    n += 1
print(n)
"""


def measure(suffix: str, count: int, repeat: int) -> dict[str, Any]:
    path = common.demo_log(count, suffix)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        logreader = Figure("logreader", count)
        analyze = Figure("analyze", count)

        def run_logreader() -> common.Sample:
            sample = common.time_child([sys.executable, "-c", LOGREADER, str(path)], out)
            got = int(out.read_text())
            if got != count:
                raise RuntimeError(f"can.LogReader read {got} frames of {count} in {path}")
            return sample

        def run_analyze() -> common.Sample:
            argv = [sys.executable, "-m", "canwatch.cli", "analyze", str(path), "--format", "json"]
            sample = common.time_child(argv, out)
            frames = json.loads(out.read_text())["frames"]
            if frames != count:
                raise RuntimeError(f"analyze counted {frames} frames of {count} in {path}")
            return sample

        common.interleave([(logreader, run_logreader), (analyze, run_analyze)], repeat)
    return {
        "format": suffix,
        "frames": count,
        "bytes": path.stat().st_size,
        "figures": {f.name: f.to_dict() for f in (logreader, analyze)},
        "ratio_cpu": analyze.rate / logreader.rate,
        "ratio_wall": analyze.wall_rate / logreader.wall_rate,
    }


def print_table(results: list[dict[str, Any]]) -> None:
    print(
        f"{'format':<7} {'frames':>10} {'LogReader /s':>13} {'analyze /s':>11} {'ratio':>6}", end=""
    )
    print(f" {'(wall ratio)':>12}")
    for r in results:
        lr = r["figures"]["logreader"]["rate_cpu"]
        an = r["figures"]["analyze"]["rate_cpu"]
        print(
            f"{r['format']:<7} {r['frames']:>10,} {fmt_rate(lr):>13} {fmt_rate(an):>11}"
            f" {r['ratio_cpu']:>6.2f} {r['ratio_wall']:>12.2f}"
        )
    print("(frames per CPU second of the whole process, median run; ratio: analyze / LogReader)")


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--frames", type=int, default=1_000_000)
    p.add_argument("--repeat", type=int, default=3, help="runs per figure (median)")
    p.add_argument("--formats", default=",".join(FORMATS), help="comma-separated suffixes")
    p.add_argument("--quick", action="store_true", help="CI: 20,000 frames, 1 run")
    p.add_argument("--clear-cache", action="store_true", help="rebuild the generated logs")
    p.add_argument("--json", type=Path, help="write the results here")
    args = p.parse_args(argv)
    if args.quick:
        args.frames, args.repeat = 20_000, 1
    if args.clear_cache:
        common.clear_cache()
    info = common.machine()
    print(f"analyze benchmark: {info['cpu']}, {info['nproc']} cores, Python {info['python']}")
    results = [measure(s, args.frames, args.repeat) for s in args.formats.split(",") if s]
    print_table(results)
    common.write_json(
        args.json,
        {
            "benchmark": "analyze",
            "machine": info,
            "frames": args.frames,
            "repeat": args.repeat,
            "results": results,
        },
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
