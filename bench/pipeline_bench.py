"""Pipeline throughput: decode + state + alarms on frames already in memory, no I/O.

Frames are built first (outside the timing), cut into batches of ``Pipeline.BATCH``
and fed through ``Pipeline.feed`` into a fresh ``Monitor``, exactly as ``canwatch
analyze`` and the live server feed it. Three mixes:

``demo``         the demo robot (``DemoRobot(1)``): two SystemCore buses, heartbeats,
                 ~30 devices, payloads from a physics model, scheduled faults.
``random-pool``  one bus, 1,000 random 29-bit ids, a fresh random payload every frame.
``random``       one bus, every frame a fresh random 29-bit id and payload: past the
                 monitor's id cap (4,096) every frame is a dropped id, still counted
                 into the exact bus load.

Baselines, in the same run:

``bare``         a loop over the same batches touching each frame (timestamp, bus, id,
                 data): the floor any Python consumer of these frames pays.
``reference``    (``--ref REV``, default the pre-optimisation commit when this is a git
                 checkout) the same benchmark on the implementation at git revision REV,
                 extracted with ``git archive`` and run in a child process. Every field
                 of its report must equal ours: the same events and numbers (the
                 report has gained fields since, compared only in ours).

    .venv/bin/python bench/pipeline_bench.py              # 300,000 frames a mix, 5 runs
    .venv/bin/python bench/pipeline_bench.py --quick      # CI: 20,000 frames, 1 run

Figures are frames per CPU second of the process (median run); see common.py.
"""

from __future__ import annotations

import argparse
import gc
import hashlib
import io
import json
import os
import subprocess
import sys
import tarfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

import common
from common import Figure, fmt_rate

MIXES = ("demo", "random-pool", "random")


def make_frames(mix: str, count: int) -> list[Any]:
    if mix == "demo":
        return common.demo_frames(count)
    if mix == "random-pool":
        return common.random_frames(count, pool=1000)
    return common.random_frames(count)


def normalized_report(monitor: Any) -> dict[str, Any]:
    """The analyze report as JSON data, events without their sequence numbers.

    (The previous Pipeline.feed judged the buses of a batch in set order, which
    changes with the string hash seed, and events' seq with it; t, kind and text do
    not depend on it.) Events are sorted on fields every version has, so a report
    with more fields per event sorts the same.
    """
    from canwatch.report import analyze_report

    report = analyze_report(monitor)
    for key in ("events", "alarms_active_at_end"):
        for item in report[key]:
            item.pop("seq", None)
        report[key].sort(key=lambda e: json.dumps([e.get(k) for k in _EVENT_ORDER], default=str))
    data: dict[str, Any] = json.loads(json.dumps(report, default=str))
    return data


_EVENT_ORDER = ("t", "bus", "kind", "text", "message", "key")


def report_digest(report: dict[str, Any]) -> str:
    text = json.dumps(report, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# Fields the reference reports as null that later versions fill in (device models
# guessed from the apis a device sends).
_FILLED_SINCE = frozenset(("model",))


def project(ours: Any, ref: Any) -> Any:
    """``ours`` cut down to the fields ``ref`` has (recursively): the reference may
    predate fields added to the report since (signals, load shares, ...)."""
    if isinstance(ref, dict) and isinstance(ours, dict):
        return {
            k: None if v is None and k in _FILLED_SINCE else project(ours[k], v)
            for k, v in ref.items()
            if k in ours
        }
    if isinstance(ref, list) and isinstance(ours, list) and len(ref) == len(ours):
        return [project(o, r) for o, r in zip(ours, ref, strict=True)]
    return ours


def same_report(ours: dict[str, Any], ref: dict[str, Any]) -> bool:
    """Every field of the reference's report is in ours, with the same value.

    But for event messages: they name devices, by the model guessed since (so
    "Pigeon 2 4 offline" was "CTR Electronics Gyro Sensor 4 offline"); their numbers
    are in the events' own fields, which are compared. And events of kinds added
    since (the frame-spec period checks) are not in the reference to compare with.
    """
    ours = _comparable(ours)
    return bool(_comparable(project(ours, ref)) == _comparable(ref))


_KINDS_SINCE = frozenset(("frame_gaps", "frame_too_fast"))


def _comparable(report: dict[str, Any]) -> dict[str, Any]:
    out = dict(report)
    for key in ("events", "alarms_active_at_end"):
        out[key] = [
            {k: v for k, v in e.items() if k != "message"}
            for e in report[key]
            if e.get("kind") not in _KINDS_SINCE
        ]
    return out


def measure(mix: str, count: int, repeat: int) -> dict[str, Any]:
    """Bare loop and pipeline on one mix, in this process."""
    from canwatch.monitor import busload
    from canwatch.monitor.monitor import Monitor
    from canwatch.pipeline import BATCH, Pipeline
    from canwatch.spec import load_spec

    spec = load_spec()
    chunks = common.batches(make_frames(mix, count), BATCH)
    # The input is alive for the whole run; keep the cyclic GC from rescanning it in
    # both the baseline and the pipeline (it is not the pipeline's own cost).
    gc.collect()
    gc.freeze()

    def bare() -> None:
        for batch in chunks:
            for f in batch:
                f.timestamp, f.bus, f.arbitration_id, f.data  # noqa: B018

    monitors: list[Any] = []

    def pipeline() -> None:
        busload.clear_memo()
        monitor = Monitor(spec)
        feed = Pipeline(monitor).feed
        for batch in chunks:
            feed(batch)
        monitors[:] = [monitor]

    figures = [Figure("bare", count), Figure("pipeline", count)]
    common.interleave(
        [
            (figures[0], lambda: common.time_call(bare)),
            (figures[1], lambda: common.time_call(pipeline)),
        ],
        repeat,
    )
    gc.unfreeze()
    report = normalized_report(monitors[0])
    return {
        "mix": mix,
        "frames": count,
        "figures": {f.name: f.to_dict() for f in figures},
        "digest": report_digest(report),
        "report": report,
    }


# ------------------------------------------------------------------ the reference
def reference_tree(rev: str) -> Path | None:
    """``git archive`` of REV's backend/canwatch and shared/, cached; None if unavailable."""
    dest = common.CACHE_DIR / f"ref-{rev}"
    if (dest / "backend" / "canwatch").is_dir():
        return dest
    try:
        proc = subprocess.run(
            ["git", "-C", str(common.ROOT), "archive", rev, "backend/canwatch", "shared"],
            capture_output=True,
            check=False,
        )
    except OSError:
        return None
    if proc.returncode != 0:
        return None
    tmp = dest.with_name(dest.name + ".part")
    with tarfile.open(fileobj=io.BytesIO(proc.stdout)) as tar:
        tar.extractall(tmp, filter="data")
    tmp.replace(dest)
    return dest


def run_worker(backend: str, mixes: Sequence[str], count: int, repeat: int) -> list[Any]:
    env = dict(os.environ, CANWATCH_BENCH_BACKEND=backend)
    argv = [sys.executable, __file__, "--worker", "--frames", str(count), "--repeat", str(repeat)]
    argv += ["--mix", ",".join(mixes)]
    proc = subprocess.run(argv, env=env, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"reference worker failed: {proc.stderr[-2000:]}")
    result: list[Any] = json.loads(proc.stdout.splitlines()[-1])
    return result


# ------------------------------------------------------------------ main
def print_table(results: list[dict[str, Any]], reference: dict[str, Any] | None) -> None:
    print(f"{'mix':<12} {'frames':>8} {'bare /s':>12} {'pipeline /s':>12} {'x bare':>7}", end="")
    print(f" {'ref /s':>11} {'x ref':>6} {'same':>5}" if reference else "")
    for r in results:
        bare = r["figures"]["bare"]["rate_cpu"]
        pipe = r["figures"]["pipeline"]["rate_cpu"]
        line = f"{r['mix']:<12} {r['frames']:>8,} {fmt_rate(bare):>12} {fmt_rate(pipe):>12}"
        line += f" {pipe / bare:>7.3f}"
        ref = reference.get(r["mix"]) if reference else None
        if ref is not None:
            ref_pipe = ref["figures"]["pipeline"]["rate_cpu"]
            same = "yes" if r["same"] else "NO"
            line += f" {fmt_rate(ref_pipe):>11} {pipe / ref_pipe:>6.2f} {same:>5}"
        print(line)
    print("(frames per CPU second, median run; x bare: pipeline / bare loop)")


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--frames", type=int, default=300_000, help="frames per mix")
    p.add_argument("--repeat", type=int, default=5, help="runs per figure (median)")
    p.add_argument("--mix", default=",".join(MIXES), help="comma-separated mixes")
    p.add_argument("--quick", action="store_true", help="CI: 20,000 frames, 1 run, no ref")
    p.add_argument(
        "--ref",
        default=None,
        help=f"git revision to compare with (default {common.PRE_OPTIMISATION_REV}; 'none')",
    )
    p.add_argument("--json", type=Path, help="write the results here")
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    mixes = [m for m in args.mix.split(",") if m]
    if args.quick:
        args.frames, args.repeat = 20_000, 1
    if args.worker:
        print(json.dumps([measure(m, args.frames, args.repeat) for m in mixes]))
        return 0

    info = common.machine()
    print(f"pipeline benchmark: {info['cpu']}, {info['nproc']} cores, Python {info['python']}")
    results = [measure(m, args.frames, args.repeat) for m in mixes]
    ref_rev = args.ref or ("none" if args.quick else common.PRE_OPTIMISATION_REV)
    reference: dict[str, Any] | None = None
    ref_note = "not run"
    if ref_rev != "none":
        tree = reference_tree(ref_rev)
        if tree is None:
            ref_note = f"{ref_rev}: not available (no git history here)"
        else:
            ref_results = run_worker(str(tree / "backend"), mixes, args.frames, args.repeat)
            reference = {r["mix"]: r for r in ref_results}
            ref_note = ref_rev
    for r in results:
        ref = reference.get(r["mix"]) if reference else None
        r["same"] = None if ref is None else same_report(r["report"], ref["report"])
        if ref is not None and r["same"]:
            # run_all.py compares digests: equal iff the reports agree (same_report)
            r["digest"] = ref["digest"]
    for r in [*results, *(reference or {}).values()]:
        del r["report"]  # compared above; too big for the JSON
    print_table(results, reference)
    print(f"reference implementation: {ref_note}")
    common.write_json(
        args.json,
        {
            "benchmark": "pipeline",
            "machine": info,
            "frames": args.frames,
            "repeat": args.repeat,
            "results": results,
            "reference": {"rev": ref_note, "results": reference},
        },
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
