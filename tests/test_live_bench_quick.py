"""The live-server benchmark's quick run, as CI runs it: it runs and reports its figures.

``bench/live_bench.py --quick`` drives the real server on 127.0.0.1 for a few seconds
per load (the stress and the realistic robot) with a few WebSocket clients in another
process; CANviz is not installed or run in CI. This test checks that every figure is
reported with its target, never the figures' values against the targets (a shared CI
machine): the one value checked is 0 frames lost, which is correctness, not speed.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / "bench" / "live_bench.py"
FIGURES = ("frames lost", "server CPU", "latency p99", "bytes/s per client", "RSS flat")


def test_quick_live_bench_reports_every_figure(tmp_path: Path) -> None:
    out = tmp_path / "live.json"
    proc = subprocess.run(
        [sys.executable, str(BENCH), "--quick", "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=180,
        stdin=subprocess.DEVNULL,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads(out.read_text())
    assert set(summary["loads"]) == {"stress", "realistic robot"}
    for name, load in summary["loads"].items():
        assert load["frames_made"] > 0, name
        assert load["lost"] == 0, (name, proc.stdout)
        assert set(load["targets"]) == set(FIGURES), name
        for key in ("server_cpu_pct", "sources_cpu_pct", "rss_mb_start", "rss_mb_end"):
            assert isinstance(load[key], float), (name, key)
        clients = load["clients"]
        assert clients["dashboard"] is not None, (name, proc.stdout)
        assert clients["dashboard"]["payload_bytes_per_s"]["max"] > 0, name
        assert clients["dashboard"]["messages_per_s"]["median"] > 0, name
        assert clients["latency_samples"] > 0, (name, proc.stdout)
        assert clients["latency_p99_ms"] is not None, name
        assert clients["errors"] == [], (name, clients["errors"])
    assert summary["canviz"] == {"skipped": "--quick"}
    for figure in FIGURES:
        assert proc.stdout.count(f"  {figure}") == 2, figure
    assert "CANviz comparison: skipped" in proc.stdout
