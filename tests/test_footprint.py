"""``--lean`` drops nothing a user sees, and the footprint benchmark runs end to end.

The lean profile keeps numpy out of the server (``canwatch.monitor.busload``'s bulk bit
counting): the same exact bit counts, frame by frame. Checked in a fresh interpreter,
because this test process has long imported numpy. The benchmark's quick run checks
that every figure is there, never how fast anything was (a shared machine).
"""

from __future__ import annotations

import json
import platform
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

LEAN_CHECK = """
import json, sys
from canwatch.config import Settings
from canwatch.live import LiveRuntime
from canwatch.sources.demo import DemoRobot
lean = sys.argv[1] == "lean"
runtime = LiveRuntime(Settings(lean=lean, bus_health=False, record_dir=sys.argv[2]), [])
frames = list(DemoRobot(seed=1).frames(6.0))
for i in range(0, len(frames), 400):  # big batches: the bulk path's size
    runtime.pipeline.feed(frames[i : i + 400])
buses = {n: [b.total_bits, b.load.nominal_bits, b.frames] for n, b in runtime.monitor.buses.items()}
print(json.dumps({"numpy": "numpy" in sys.modules, "buses": buses}))
"""


def run_check(profile: str, tmp: Path) -> dict[str, object]:
    out = subprocess.run(
        [sys.executable, "-c", LEAN_CHECK, profile, str(tmp)],
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
        cwd=tmp,
    ).stdout
    result: dict[str, object] = json.loads(out.splitlines()[-1])
    return result


def test_lean_counts_the_same_bits_without_numpy(tmp_path: Path) -> None:
    lean = run_check("lean", tmp_path)
    default = run_check("default", tmp_path)
    assert lean["numpy"] is False
    assert default["numpy"] is True  # the check can fail: big batches do use numpy
    assert lean["buses"] == default["buses"]


def test_footprint_bench_quick_reports_every_figure(tmp_path: Path) -> None:
    out = tmp_path / "footprint.json"
    # the server on an interpreter of its own (--server-python), here this one wrapped
    # so that its use shows
    used = tmp_path / "server-python-used"
    server_python = tmp_path / "server-python"
    server_python.write_text(f'#!/bin/sh\necho "$@" >> "{used}"\nexec "{sys.executable}" "$@"\n')
    server_python.chmod(0o755)
    proc = subprocess.run(
        [
            sys.executable, str(ROOT / "bench" / "footprint_bench.py"), "--quick",
            "--loads", "realistic", "--profiles", "lean", "--json", str(out),
            "--server-python", str(server_python),
        ],
        capture_output=True, text=True, timeout=300, stdin=subprocess.DEVNULL, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    report = json.loads(out.read_text())
    assert report["server_python"]["path"] == str(server_python)
    assert report["server_python"]["version"] == platform.python_version()
    assert "socketcan_shim.py serve" in used.read_text()  # the server ran on it
    (result,) = report["results"]
    assert result["load"] == "realistic" and result["profile"] == "lean"
    assert result["lost_max"] == 0 and result["errors"] == []
    assert 0 < result["cpu_pct_median"] < 200 and 20 < result["rss_mb_median"] < 1000
    assert result["nt_topics"] > 10  # the server published to the NT server
    assert result["dashboard_msgs_s"] > 5  # the dashboard got its 10 Hz deltas
    assert "load average" in proc.stdout
