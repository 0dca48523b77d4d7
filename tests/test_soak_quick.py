"""The soak benchmark's quick run, as CI runs it: nothing lost, deltas keep coming.

``bench/soak.py --quick`` drives the live server for a few seconds with two busy
buses, dashboards that read and phones that never do (see its docstring). This test
checks what it reports about correctness, never its speed: 0 frames lost by the
pipeline and the recorder, and every reading client receiving deltas in sequence.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

SOAK = Path(__file__).resolve().parents[1] / "bench" / "soak.py"


def test_quick_soak_loses_nothing_and_keeps_the_deltas_coming(tmp_path: Path) -> None:
    out = tmp_path / "soak.json"
    proc = subprocess.run(
        [sys.executable, str(SOAK), "--quick", "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
        stdin=subprocess.DEVNULL,
    )
    assert proc.returncode in (0, 1), proc.stderr  # 1: a check failed; see below which
    summary = json.loads(out.read_text())
    assert summary["frames_made"] > 0
    assert summary["lost"] == 0, proc.stdout
    assert summary["frames_recorded"] == summary["frames_made"], proc.stdout
    assert summary["readers"] > 0 and summary["reader_deltas_min"] > 0, proc.stdout
    assert summary["reader_seq_gaps"] == 0, proc.stdout
    assert summary["reader_resnapshots"] == 0, proc.stdout  # no reader fell behind
    assert summary["reader_errors"] == [], proc.stdout
    assert summary["stalled"] > 0  # the phones that never read were there all along
    assert "soak: " in proc.stdout and "lost 0" in proc.stdout
