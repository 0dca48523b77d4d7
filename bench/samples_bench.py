"""Heartbeat samples bounded: report size and peak memory of ``canwatch analyze`` on a
log of a million heartbeats.

Two logs, each ``--frames`` heartbeats 20 ms apart on one bus (a million: 5.6 hours):

``ticking``   a robot's clock ticking once a second (one change point per second)
``distinct``  every heartbeat different from the one before (the match time counts
              every frame): one change point per frame, the worst case

Each is analyzed with ``--format json`` in a child process, by this checkout and (with
``--ref REV``, default the commit before the bound) by the implementation at git
revision REV, extracted with ``git archive``; also with ``--full`` here. Reported: the
JSON report's size, the child's peak RSS, its CPU time, and the samples the report
holds and counts.

    .venv/bin/python bench/samples_bench.py              # 1,000,000 heartbeats
    .venv/bin/python bench/samples_bench.py --quick      # CI: 50,000, no reference
"""

from __future__ import annotations

import argparse
import io
import json
import os
import subprocess
import sys
import tarfile
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.realtraffic import HEARTBEAT, MATCH_DAY, heartbeat_bytes  # noqa: E402

CACHE = Path(tempfile.gettempdir()) / "canwatch-bench"
#: The last commit before heartbeat samples were bounded (issue 15).
REF_REV = "e8c3e5e"

_CHILD = """
import resource, runpy, sys, time
sys.argv = ["canwatch"] + sys.argv[1:]
code = 0
try:
    runpy.run_module("canwatch.cli", run_name="__main__")
except SystemExit as exc:
    code = exc.code or 0
finally:
    ru = resource.getrusage(resource.RUSAGE_SELF)
    print(f"@@ {ru.ru_maxrss} {ru.ru_utime + ru.ru_stime}", file=sys.stderr)
sys.exit(code)
"""


def write_log(path: Path, frames: int, flavor: str) -> None:
    import datetime as dt

    with path.open("w", encoding="ascii") as f:
        lines = []
        for n in range(frames):
            t = n * 0.020
            when = MATCH_DAY + dt.timedelta(seconds=int(t))
            match_time = n % 256 if flavor == "distinct" else 255
            data = heartbeat_bytes(when, match_time=match_time)
            lines.append(f"({1_773_500_000 + t:.6f}) can0 {HEARTBEAT:08X}#{data.hex().upper()}\n")
            if len(lines) >= 10_000:
                f.writelines(lines)
                lines.clear()
        f.writelines(lines)


def reference_tree(rev: str) -> Path | None:
    dest = CACHE / f"ref-{rev}"
    if (dest / "backend" / "canwatch").is_dir():
        return dest
    proc = subprocess.run(
        ["git", "-C", str(ROOT), "archive", rev, "backend/canwatch", "shared"],
        capture_output=True,
        check=False,
    )
    if proc.returncode != 0:
        return None
    tmp = dest.with_name(dest.name + ".part")
    with tarfile.open(fileobj=io.BytesIO(proc.stdout)) as tar:
        tar.extractall(tmp, filter="data")
    tmp.replace(dest)
    return dest


def analyze(backend: Path, log: Path, *extra: str) -> dict[str, Any]:
    out = log.with_suffix(".json")
    env = dict(
        os.environ, PYTHONPATH=str(backend), CANWATCH_SHARED_DIR=str(backend.parent / "shared")
    )
    with out.open("wb") as stdout:
        proc = subprocess.run(
            [sys.executable, "-c", _CHILD, "analyze", str(log), "--format", "json", *extra],
            stdout=stdout,
            stderr=subprocess.PIPE,
            env=env,
            check=False,
        )
    err = proc.stderr.decode(errors="replace")
    stats = next(line for line in err.splitlines() if line.startswith("@@ ")).split()
    if proc.returncode != 0:
        raise RuntimeError(err[-2000:])
    size = out.stat().st_size
    with out.open("rb") as f:
        hb = json.load(f)["heartbeat"]
    out.unlink()
    return {
        "report_bytes": size,
        "peak_rss_kib": int(stats[1]),
        "cpu_s": round(float(stats[2]), 2),
        "samples": len(hb["samples"]),
        "samples_total": hb.get("samples_total"),
    }


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--frames", type=int, default=1_000_000)
    p.add_argument("--quick", action="store_true", help="CI: 50,000 heartbeats, no reference")
    p.add_argument("--ref", default=REF_REV, help="git revision to compare with ('none')")
    p.add_argument("--json", type=Path)
    args = p.parse_args(argv)
    if args.quick:
        args.frames, args.ref = 50_000, "none"
    CACHE.mkdir(parents=True, exist_ok=True)
    ours = ROOT / "backend"
    ref = reference_tree(args.ref) if args.ref != "none" else None
    rows = []
    for flavor in ("ticking", "distinct"):
        log = CACHE / f"heartbeats-{flavor}-{args.frames}.log"
        if not log.exists():
            write_log(log, args.frames, flavor)
        runs = [
            ("this checkout", analyze(ours, log)),
            ("this checkout --full", analyze(ours, log, "--full")),
        ]
        if ref is not None:
            runs.insert(0, (f"before ({args.ref})", analyze(ref / "backend", log)))
        for who, r in runs:
            rows.append({"log": flavor, "who": who, **r})
    print(f"{args.frames:,} heartbeats (20 ms), canwatch analyze --format json")
    print(f"{'log':<9} {'implementation':<22} {'report MB':>10} {'peak RSS MB':>12} {'CPU s':>7} "
          f"{'samples':>9} {'counted':>9}")  # fmt: skip
    for r in rows:
        total = "-" if r["samples_total"] is None else f"{r['samples_total']:,}"
        print(
            f"{r['log']:<9} {r['who']:<22} {r['report_bytes'] / 1e6:>10.1f} "
            f"{r['peak_rss_kib'] / 1024:>12.0f} {r['cpu_s']:>7.1f} {r['samples']:>9,} {total:>9}"
        )
    if args.json is not None:
        args.json.write_text(json.dumps({"frames": args.frames, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
