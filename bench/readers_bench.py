"""Log readers: canwatch's own readers vs python-can's on the same files, frames per CPU second.

The input is the demo robot's first N frames (default 300,000) written as candump
``.log`` (canwatch's writer), ``.asc``, ``.trc`` and ``.blf`` (python-can's writers;
its TRC writer leaves out CAN FD and error frames) and ``.revlog`` (REVLOG version 1,
written here from the format facts in canwatch.sources.logformats.revlog: periodic
records of 16-byte entries, ms times). In this process, alternating, median of the
runs:

``python-can``  ``for msg in Reader(path)`` with python-can's reader for the format
                (CanutilsLogReader, ASCReader, TRCReader, BLFReader); REVLOG has none
``canwatch``    every frame of ``open_log(path).batches()``: what analyze reads

    .venv/bin/python bench/readers_bench.py            # 300,000 frames, 3 runs
    .venv/bin/python bench/readers_bench.py --quick    # CI: 20,000 frames, 1 run

Both sides must agree on the frame count (python-can's ASC reader and ours read the
same lines), or the run fails.
"""

from __future__ import annotations

import argparse
import struct
import sys
from collections.abc import Callable, Iterator
from itertools import islice
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

import common
from common import Figure, fmt_rate

FORMATS = (".log", ".asc", ".trc", ".blf", ".revlog")


def revlog_log(count: int) -> Path:
    """The first ``count`` demo frames as a REVLOG v1 file (one bus, ms times)."""
    common.CACHE_DIR.mkdir(parents=True, exist_ok=True)
    path = common.CACHE_DIR / f"demo-{count}.revlog"
    if path.exists():
        return path
    from canwatch.sources.demo import DemoRobot

    frames = islice(DemoRobot(1).frames(float("inf")), count)
    t0: float | None = None
    out = bytearray()
    entries = bytearray()
    for frame in frames:
        t0 = frame.timestamp if t0 is None else t0
        ms = round((frame.timestamp - t0) * 1000)
        entries += struct.pack("<LL8s", ms, frame.arbitration_id, frame.data[:8].ljust(8, b"\0"))
        if len(entries) >= 16 * 200:  # REVLib writes a record per loop
            out += bytes([1 << 2, 2]) + len(entries).to_bytes(2, "little") + entries
            entries.clear()
    if entries:
        out += bytes([1 << 2, 2]) + len(entries).to_bytes(2, "little") + entries
    tmp = path.with_name(path.name + ".part")
    tmp.write_bytes(bytes(out))
    tmp.replace(path)
    return path


def trc_log(count: int) -> Path:
    common.CACHE_DIR.mkdir(parents=True, exist_ok=True)
    path = common.CACHE_DIR / f"demo-{count}.trc"
    if path.exists():
        return path
    import logging

    import can

    from canwatch.sources.demo import DemoRobot

    logging.getLogger("can.io.trc").setLevel(logging.ERROR)  # "CAN FD is not implemented"
    frames = islice(DemoRobot(1).frames(float("inf")), count)
    tmp = path.with_name(path.name + ".part")
    writer = can.TRCWriter(str(tmp))
    try:
        for msg in common._messages(frames):
            writer.on_message_received(msg)
    finally:
        writer.stop()
    tmp.replace(path)
    return path


def log_file(suffix: str, count: int) -> Path:
    if suffix == ".revlog":
        return revlog_log(count)
    if suffix == ".trc":
        return trc_log(count)
    return common.demo_log(count, suffix)


def python_can_reader(suffix: str, path: Path) -> Iterator[Any] | None:
    import can

    if suffix == ".log":
        return iter(can.CanutilsLogReader(str(path)))
    if suffix == ".asc":
        return iter(can.ASCReader(str(path), relative_timestamp=False))
    if suffix == ".trc":
        return iter(can.TRCReader(str(path)))
    if suffix == ".blf":
        return iter(can.BLFReader(str(path)))
    return None


def count_python_can(suffix: str, path: Path) -> int:
    reader = python_can_reader(suffix, path)
    assert reader is not None
    n = 0
    for _ in reader:
        n += 1
    return n


def count_canwatch(path: Path) -> int:
    from canwatch.sources.readers import open_log

    n = 0
    with open_log(path) as reader:
        for batch in reader.batches():
            n += len(batch)
    return n


def measure(suffix: str, count: int, repeat: int) -> dict[str, Any]:
    import logging

    logging.getLogger("can").setLevel(logging.ERROR)
    path = log_file(suffix, count)
    frames = count_canwatch(path)
    ours = Figure("canwatch", frames)
    figures: list[tuple[Figure, Callable[[], common.Sample]]] = [
        (ours, lambda: common.time_call(lambda: count_canwatch(path)))
    ]
    theirs: Figure | None = None
    if suffix != ".revlog":
        got = count_python_can(suffix, path)
        if got != frames:
            raise RuntimeError(f"{path}: python-can read {got} frames, canwatch {frames}")
        theirs = Figure("python-can", frames)
        figures.insert(
            0, (theirs, lambda: common.time_call(lambda: count_python_can(suffix, path)))
        )
    common.interleave(figures, repeat)
    return {
        "format": suffix,
        "frames": frames,
        "bytes": path.stat().st_size,
        "figures": {f.name: f.to_dict() for f, _ in figures},
        "ratio_cpu": ours.rate / theirs.rate if theirs else None,
    }


def table(results: list[dict[str, Any]]) -> list[str]:
    out = [
        "| format | frames | file size | python-can reader /s | canwatch reader /s | ratio |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for r in results:
        theirs = r["figures"].get("python-can")
        ours = r["figures"]["canwatch"]
        out.append(
            f"| {r['format']} | {r['frames']:,} | {r['bytes'] / 1e6:.1f} MB | "
            + (fmt_rate(theirs["rate_cpu"]) if theirs else "(none)")
            + f" | {fmt_rate(ours['rate_cpu'])} | "
            + (f"{r['ratio_cpu']:.2f}x" if r["ratio_cpu"] else "-")
            + " |"
        )
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="20,000 frames, 1 run")
    parser.add_argument("--frames", type=int, default=None)
    parser.add_argument("--repeat", type=int, default=None)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    count = args.frames or (20_000 if args.quick else 300_000)
    repeat = args.repeat or (1 if args.quick else 3)
    results = [measure(suffix, count, repeat) for suffix in FORMATS]
    print("## Log readers: canwatch's vs python-can's, same files")
    print()
    print(
        f"`bench/readers_bench.py`: the demo robot's first {count:,} frames per format, "
        f"median of {repeat} runs in one process, frames per CPU second (reading only)."
    )
    print()
    print("\n".join(table(results)))
    print()
    common.write_json(args.json, {"frames": count, "repeat": repeat, "results": results})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
