"""Every benchmark's ``--quick`` variant runs and reports its figures (not how fast)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "bench"
OURS = ("pipeline_bench.py", "analyze_bench.py", "noise_bench.py")
# live_bench.py and browser_bench.py have their own quick tests (tests/test_*_bench_quick.py)
OWN_TESTS = ("live_bench.py", "browser_bench.py")
OTHERS = sorted(p.name for p in BENCH.glob("*_bench.py") if p.name not in (*OURS, *OWN_TESTS))


def run(script: str, *args: str, timeout: float = 300) -> str:
    proc = subprocess.run(
        [sys.executable, str(BENCH / script), "--quick", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc.stdout


def test_pipeline_bench_quick() -> None:
    out = run("pipeline_bench.py")
    for mix in ("demo", "random-pool", "random"):
        line = next(line for line in out.splitlines() if line.startswith(mix + " "))
        # mix, frames, bare /s, pipeline /s, ratio: all figures present
        assert len(line.split()) >= 5, line
    assert "frames per CPU second" in out


def test_analyze_bench_quick() -> None:
    out = run("analyze_bench.py")
    for suffix in (".log", ".blf", ".asc"):
        line = next(line for line in out.splitlines() if line.startswith(suffix + " "))
        assert len(line.split()) >= 5, line
    assert "ratio: analyze / LogReader" in out


def test_noise_bench_quick_meets_its_target() -> None:
    """Healthy real-world traffic raises no critical or warning alarm; every fault is found."""
    out = run("noise_bench.py")
    assert "target 0 critical / 0 warning on healthy traffic: met" in out, out
    assert "every fault found: yes" in out, out


@pytest.mark.parametrize("script", OTHERS)
def test_other_bench_quick(script: str) -> None:
    assert run(script).strip()


def test_run_all_quick_writes_the_page(tmp_path: Path) -> None:
    page = tmp_path / "BENCHMARKS.md"
    run("run_all.py", "--only", "pipeline_bench.py,analyze_bench.py", "--output", str(page))
    text = page.read_text()
    assert "## Pipeline" in text and "## `canwatch analyze`" in text
    assert "cores" in text and "Python" in text and "Date:" in text
    for row in ("| demo |", "| random |", "| .log |", "| .blf |", "| .asc |"):
        assert row in text, row
