"""``canwatch serve`` as a real process on 127.0.0.1 (a free port): ready, clean exit."""

from __future__ import annotations

import asyncio
import gc
import io
import json
import os
import re
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest
from fastapi import FastAPI
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

import canwatch.api.server as server_module
from canwatch.api.server import make_server
from canwatch.config import Settings
from tests.test_api import write_robot_log

CANWATCH = [sys.executable, "-m", "canwatch.cli"]


class Served:
    def __init__(self, proc: subprocess.Popen[str], port: int, stderr: str, ready_s: float) -> None:
        self.proc = proc
        self.port = port
        self.stderr = stderr
        self.ready_s = ready_s
        self.url = f"http://127.0.0.1:{port}"


def start(*args: str, env: dict[str, str] | None = None, timeout: float = 30.0) -> Served:
    """Spawn the server on a free port; returns once /api/health answers."""
    started = time.monotonic()
    proc = subprocess.Popen(
        [*CANWATCH, "serve", "--port", "0", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, **(env or {})},
    )
    assert proc.stderr is not None
    seen = ""
    port = None
    deadline = started + timeout
    while port is None:
        if time.monotonic() > deadline or proc.poll() is not None:
            proc.kill()
            raise AssertionError(f"server did not start: {seen}{proc.stderr.read()}")
        ready, _, _ = select.select([proc.stderr], [], [], 0.1)
        if ready:
            line = proc.stderr.readline()
            seen += line
            match = re.search(r"serving http://127\.0\.0\.1:(\d+)/", line)
            if match:
                port = int(match.group(1))
    while True:
        try:
            if httpx.get(f"http://127.0.0.1:{port}/api/health", timeout=1.0).status_code == 200:
                break
        except httpx.TransportError:
            pass
        assert time.monotonic() < deadline, "no answer on /api/health"
        time.sleep(0.02)
    return Served(proc, port, seen, time.monotonic() - started)


def stop(served: Served, sig: int = signal.SIGTERM, timeout: float = 20.0) -> tuple[int, float]:
    began = time.monotonic()
    served.proc.send_signal(sig)
    try:
        code = served.proc.wait(timeout)
    except subprocess.TimeoutExpired:
        served.proc.kill()
        raise
    return code, time.monotonic() - began


def test_sigterm_exits_0_with_the_recording_flushed(tmp_path: Path) -> None:
    log = tmp_path / "robot.log"
    frames = write_robot_log(log)
    record = tmp_path / "rec"
    served = start("--replay", str(log), "--speed", "0", "--record", str(record))
    try:
        deadline = time.monotonic() + 10
        while True:
            health = httpx.get(f"{served.url}/api/health").json()
            if health["sources"][0]["status"] == "stopped":
                break
            assert time.monotonic() < deadline
            time.sleep(0.05)
        assert health["frames"] == len(frames)
        assert health["recording"]["active"] is True
    finally:
        code, _ = stop(served)
    # start-up and shutdown times are measured in bench/, not asserted here
    assert code == 0
    (recording,) = record.iterdir()
    assert recording.name.startswith("canwatch_") and recording.suffix == ".log"
    lines = recording.read_text().splitlines()
    assert len(lines) == len(frames)  # every frame, flushed at shutdown
    assert lines == log.read_text().splitlines()


def test_no_source_serves_the_demo_and_ctrl_c_is_clean(tmp_path: Path) -> None:
    served = start(env={"CANWATCH_RECORD_DIR": str(tmp_path)})
    try:
        assert "serving the built-in demo robot" in served.stderr
        deadline = time.monotonic() + 5
        while True:
            health = httpx.get(f"{served.url}/api/health").json()
            if health["frames"] > 0:
                break
            assert time.monotonic() < deadline
            time.sleep(0.05)
        assert health["sources"][0]["kind"] == "demo"
        assert health["sources"][0]["status"] == "active"
        devices = httpx.get(f"{served.url}/api/devices").json()
        assert devices
        # a dashboard still connected does not hold up the shutdown
        with connect(f"ws://127.0.0.1:{served.port}/ws", open_timeout=5) as ws:
            assert json.loads(ws.recv(timeout=5))["type"] == "hello"
            code, _ = stop(served, signal.SIGINT)
            with pytest.raises(ConnectionClosed):
                for _ in range(1000):  # what was already sent, then the close (1012)
                    ws.recv(timeout=5)
    finally:
        if served.proc.poll() is None:
            code, _ = stop(served, signal.SIGINT)
    assert code == 0


def test_settings_come_from_the_environment_too(tmp_path: Path) -> None:
    log = tmp_path / "robot.log"
    write_robot_log(log)
    served = start(env={"CANWATCH_REPLAY": str(log), "CANWATCH_SPEED": "0"})
    try:
        health = httpx.get(f"{served.url}/api/health").json()
        assert health["sources"][0]["name"] == "replay:robot.log"
        assert "demo" not in served.stderr
    finally:
        assert stop(served)[0] == 0


@pytest.mark.parametrize(
    ("args", "env", "needle"),
    [
        (["--port", "0", "--bus", "nonsense"], {}, "bad --bus"),
        (["--port", "0", "--bus", "warpdrive:can0"], {}, "unknown CAN interface"),
        (["--port", "0", "--replay", "/nonexistent/match.log"], {}, "no such file"),
        (["--port", "0", "--roster", "/nonexistent/roster.toml"], {}, "roster"),
        (["--port", "0", "--speed", "fast"], {}, "not a number"),
        ([], {"CANWATCH_PORT": "99999"}, "port"),
        (["--port", "0"], {"CANWATCH_REPLAY": "/nonexistent/env.log"}, "no such file"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(
    args: list[str], env: dict[str, str], needle: str
) -> None:
    proc = subprocess.run(
        [*CANWATCH, "serve", *args],
        capture_output=True,
        text=True,
        timeout=20,
        env={**os.environ, **env},
    )
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert needle.lower() in proc.stderr.lower()
    errors = [line for line in proc.stderr.splitlines() if "error:" in line]
    assert len(errors) == 1, proc.stderr
    if not proc.stderr.startswith("usage:"):  # ours, not argparse's (which adds usage)
        assert proc.stderr.count("\n") == 1, proc.stderr


async def test_the_servers_loop_sleeps_long_and_still_stops_at_once(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """uvicorn's main loop wakes ten times a second to notice a shutdown; canwatch's
    sleeps MAIN_LOOP_S (each wake-up costs a cold core beside a robot program) and is
    woken by the shutdown request itself, not by its timer."""
    monkeypatch.setattr(server_module, "MAIN_LOOP_S", 60.0)  # only a request can end it
    server = make_server(FastAPI(), Settings(port=0), out=io.StringIO())
    counters: list[int] = []
    on_tick = server.on_tick

    async def counting(counter: int) -> bool:
        counters.append(counter)
        return await on_tick(counter)

    monkeypatch.setattr(server, "on_tick", counting)
    task = asyncio.create_task(server.serve())
    deadline = time.monotonic() + 10
    while not server.started:
        assert time.monotonic() < deadline and not task.done()
        await asyncio.sleep(0.01)
    await asyncio.sleep(1.0)
    assert counters == [0]  # uvicorn's own loop: 10 wake-ups by now
    assert any(name == b"date" for name, _ in server.server_state.default_headers)
    server.should_exit = True
    await asyncio.wait_for(task, 10.0)  # not the 60 s sleep
    assert counters == [0, 10]  # one more look, then out; the Date header's count kept


async def test_the_serving_process_keeps_start_up_out_of_the_gcs_scans() -> None:
    """While it serves, what start-up built is frozen and the young generation is
    collected every YOUNG_GC_THRESHOLD allocations; both are put back at shutdown (a
    test process, or a second server in it, gets CPython's settings again)."""
    before = gc.get_threshold()
    assert gc.get_freeze_count() == 0
    server = make_server(FastAPI(), Settings(port=0), out=io.StringIO())
    task = asyncio.create_task(server.serve())
    deadline = time.monotonic() + 10
    while not server.started:
        assert time.monotonic() < deadline and not task.done()
        await asyncio.sleep(0.01)
    await asyncio.sleep(0.05)  # the main loop has begun
    try:
        assert gc.get_threshold()[0] == max(before[0], server_module.YOUNG_GC_THRESHOLD)
        assert gc.get_threshold()[1:] == before[1:]
        assert gc.get_freeze_count() > 1000  # modules, the app, ...
        assert gc.isenabled()
    finally:
        server.should_exit = True
        await asyncio.wait_for(task, 10.0)
    assert gc.get_threshold() == before
    assert gc.get_freeze_count() == 0
