"""The browser benchmark's quick run: it runs end to end and reports every figure.

``bench/browser_bench.py --quick`` writes the 300-device robot log, starts the real
``canwatch serve --replay --loop``, drives the built dashboard in Debian's Chromium
through ``frontend/bench/browser-bench.mjs`` and prints the per-phase table. This
test checks that the page got the load (every device and frame id shown, WebSocket
messages in every phase) and that each figure is present and sane, never how fast
anything was: the machine is shared and timings are not a test's business.

Skipped, with the reason, when the browser or the built frontend is missing (CI can
run pytest before ``scripts/setup-frontend.sh`` builds ``frontend/dist``).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "bench" / "browser_bench.py"
sys.path.insert(0, str(ROOT / "bench"))

import browser_bench  # noqa: E402

PHASES = ["startup", "devices", "devices-scroll", "frames", "buses"]


def test_robot_is_300_devices_and_600_ids_at_10_hz(tmp_path: Path) -> None:
    log = tmp_path / "robot.log"
    meta = browser_bench.write_log(log, 1.0, buses=1)
    assert meta["devices"] == 300 and meta["ids"] == 600
    lines = log.read_text().splitlines()
    ids = {line.split()[2].split("#")[0] for line in lines}
    assert len(ids) == 601  # the device ids and the heartbeat
    assert "01011840" in ids
    # 10 frames of each id in one second, 50 heartbeats
    assert len(lines) == 600 * 10 + 50
    stamps = [float(line[1:].split(")")[0]) for line in lines]
    assert stamps == sorted(stamps)


def test_quick_run_reports_every_phase(tmp_path: Path) -> None:
    missing = browser_bench.missing_prerequisite(browser_bench.FRONTEND / "dist")
    # `make test` sets these up (frontend/dist, Debian's chromium): missing is a broken
    # setup, which must fail here rather than skip
    assert not missing, f"browser benchmark needs {missing}: run bash scripts/setup-frontend.sh"
    out = tmp_path / "browser.json"
    proc = subprocess.run(
        [sys.executable, str(BENCH), "--quick", "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=240,
        stdin=subprocess.DEVNULL,
        check=False,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    r = json.loads(out.read_text())
    assert r["problems"] == []
    assert r["devices_seen"] == 300  # the robot controller's heartbeat is no device
    assert r["frame_ids_seen"] == 601
    assert [p["name"] for p in r["phases"]] == PHASES
    for p in r["phases"]:
        assert p["duration_s"] > 0 and p["tasks"] > 0, p
        assert 0 < p["busy_share"] <= 1.0 and 0 < p["busy_cpu_share"] <= 1.0, p
        assert p["longest_task_ms"] >= 0 and len(p["long_task_ms"]) == p["long_tasks"], p
        assert p["longest_task_cpu_ms"] > 0 and p["long_tasks_by_cpu"] >= 0, p
        if p["name"] != "startup":
            assert p["ws_messages"] > 0 and p["raf_frames"] > 0, p
    assert r["phases"][2]["scroll"]["scrolled_px"] > 0  # the wheel did move the list
    t = r["total"]
    assert t["tasks"] > 0 and t["fps_raf"] > 0 and 0 < t["busy_share"] <= 1.0
    heads = ("browser benchmark:", "all update phases, wall time:", "thread time:", "fps headless")
    for head in (*heads, "load average"):
        assert head in proc.stdout, head
    for name in PHASES:
        assert any(line.startswith(name + " ") for line in proc.stdout.splitlines()), name
