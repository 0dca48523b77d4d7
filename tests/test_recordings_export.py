"""``GET /api/recordings/{name}/export?to=``: a finished recording converted by the server.

Recordings are real: a log replayed through the runtime with ``record`` on, stopped
over the API. Each export is read back (wpilog with wpiutil's DataLogReader, ASC/BLF
with python-can's readers through ``open_log``) and compared with what
``canwatch export`` writes for the same file and the same monitor options. The
concurrency cap and the "live view keeps going" checks block the conversion thread
on an event, so nothing depends on how fast this machine is.
"""

from __future__ import annotations

import asyncio
import importlib
import io
import re
import threading
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
import schemathesis
import websockets
from fastapi import FastAPI

from canwatch import cli, protocol
from canwatch.api.app import create_app
from canwatch.api.routes import recordings as routes
from canwatch.candump import format_line
from canwatch.config import Settings
from canwatch.export import EXPORT_FORMATS, ExportCancelled, export_log
from canwatch.sources.readers import open_log
from tests.test_api import (
    replay_settings,
    robot_frames,
    runtime_of,
    serving,
    wait_until,
    write_robot_log,
)
from tests.test_export import read_wpilog
from tests.test_ws import live_server, receive

TIMEOUT_S = 10.0
ROSTER = (
    "[[device]]\n"
    'bus = "can_s0"\ndevice_type = 2\nmanufacturer = 5\ndevice_number = 12\n'
    'name = "Left drive leader"\n'
    "[[device]]\n"
    'bus = "can_s0"\ndevice_type = 2\nmanufacturer = 5\ndevice_number = 61\n'
    'name = "Never heard"\n'
)
OFFLINE_AFTER = "0.3"  # not the default: the export must use the server's value


@pytest.fixture
def wpilog() -> Any:
    # robotpy-wpiutil is a required dependency: a broken install fails, never skips
    return importlib.import_module("wpiutil.log")


def frame_keys(path: Path) -> list[tuple[Any, ...]]:
    with open_log(path) as reader:
        return [
            (round(f.timestamp, 3), f.bus, f.arbitration_id, f.data, f.is_error, f.is_extended)
            for f in reader
        ]


def cli_export(tmp_path: Path, src: Path, fmt: str, roster: Path) -> list[Path]:
    """``canwatch export SRC --to FMT`` with the options the server runs with."""
    out_dir = tmp_path / f"cli-{fmt}"
    out_dir.mkdir()
    out = out_dir / f"{src.stem}.{fmt}"
    argv = ["export", str(src), "--to", fmt, str(out)]
    assert cli.main([*argv, "--roster", str(roster), "--offline-after", OFFLINE_AFTER]) == 0
    return sorted(out_dir.iterdir())


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(routes.TEMP_PREFIX))


def server_settings(tmp_path: Path, log: Path, **extra: Any) -> Settings:
    roster = tmp_path / "robot.toml"
    roster.write_text(ROSTER)
    values: dict[str, Any] = {"record": True, "roster": roster, "offline_after": OFFLINE_AFTER}
    return replay_settings(tmp_path, log, **{**values, **extra})


async def recorded(app: FastAPI, client: httpx.AsyncClient) -> str:
    """Let the replay run into the recording, stop it over the API, return its name."""
    runtime = runtime_of(app)
    await wait_until(lambda: runtime.sources_done, TIMEOUT_S)
    stopped = await client.delete("/api/recordings")
    assert stopped.status_code == 200, stopped.text
    name: str = stopped.json()["name"]
    return name


# ---------------------------------------------------------------- API == CLI
async def test_every_format_equals_what_canwatch_export_writes(tmp_path: Path, wpilog: Any) -> None:
    log = tmp_path / "robot.log"
    frames = write_robot_log(log)
    settings = server_settings(tmp_path, log)
    app = create_app(settings)
    rec_dir = settings.record_dir
    downloads: dict[str, httpx.Response] = {}
    async with serving(app) as client:
        name = await recorded(app, client)
        for fmt in EXPORT_FORMATS:
            response = await client.get(f"/api/recordings/{name}/export", params={"to": fmt})
            assert response.status_code == 200, (fmt, response.text)
            downloads[fmt] = response
            assert leftovers(rec_dir) == []  # the temporary folder went with the response
        listing = (await client.get("/api/recordings")).json()
    assert [r["name"] for r in listing] == [name]  # no export shows up as a recording
    src = rec_dir / name
    stem = src.stem
    assert settings.roster is not None

    for fmt, response in downloads.items():
        assert response.headers["x-canwatch-frames"] == str(len(frames))
        assert response.headers["x-canwatch-bad-lines"] == "0"
        assert "x-canwatch-read-error" not in response.headers
        disposition = response.headers["content-disposition"]
        expected_name = {"csv": f"{stem}.csv.zip", "log": f"{stem}_export.log"}.get(
            fmt, f"{stem}.{fmt}"
        )
        assert disposition == f'attachment; filename="{expected_name}"', fmt
        media = response.headers["content-type"].split(";")[0]
        assert media == routes.DOWNLOADS[fmt].media_type.split(";")[0]

    # candump: byte for byte
    (cli_log,) = cli_export(tmp_path, src, "log", settings.roster)
    assert downloads["log"].content == cli_log.read_bytes() == src.read_bytes()

    # ASC / BLF: the same frames as the CLI's file (their headers carry the write time)
    for fmt in ("asc", "blf"):
        (cli_out,) = cli_export(tmp_path, src, fmt, settings.roster)
        api_out = tmp_path / f"api.{fmt}"
        api_out.write_bytes(downloads[fmt].content)
        assert frame_keys(api_out) == frame_keys(cli_out)
        assert len(frame_keys(api_out)) == len(frames)

    # CSV: the zip holds exactly the CLI's two files, byte for byte
    cli_csv = cli_export(tmp_path, src, "csv", settings.roster)
    with zipfile.ZipFile(io.BytesIO(downloads["csv"].content)) as zf:
        assert sorted(zf.namelist()) == sorted(p.name for p in cli_csv)
        for path in cli_csv:
            assert zf.read(path.name) == path.read_bytes(), path.name

    # wpilog: read back with WPILib's reader, same entries as the CLI's
    (cli_wpilog,) = cli_export(tmp_path, src, "wpilog", settings.roster)
    api_wpilog = tmp_path / "api.wpilog"
    api_wpilog.write_bytes(downloads["wpilog"].content)
    header, entries = read_wpilog(wpilog, api_wpilog)
    assert (header, entries) == read_wpilog(wpilog, cli_wpilog)
    assert [v for _, v in entries["/CAN/can_s0/Heartbeat/Enabled"][2]] == [False, True]
    # the server's roster named the SPARK, as --roster does for the CLI; its series stay
    # under its key whatever it is called
    online = entries["/CAN/can_s0/Devices/2/5/12/Online"][2]
    labels = [v for _, v in entries["/CAN/can_s0/Devices/2/5/12/Label"][2]]
    assert labels and labels[-1].startswith("Left drive leader (")
    assert [v for _, v in online] == [True, False, True]  # the 0.7 s outage
    events = [v for _, v in entries["/canwatch/Events"][2]]
    assert any("device_missing" in e and "Never heard" in e for e in events)


async def test_formats_are_listed(tmp_path: Path) -> None:
    app = create_app(replay_settings(tmp_path, write_robot_log_once(tmp_path)))
    async with serving(app) as client:
        formats = (await client.get("/api/recordings/formats")).json()
        spec = (await client.get("/openapi.json")).json()
    assert [f["format"] for f in formats] == list(EXPORT_FORMATS)
    assert {f["format"]: f["suffix"] for f in formats}["csv"] == ".csv.zip"
    assert all(isinstance(f["available"], bool) and f["description"] for f in formats)
    op = spec["paths"]["/api/recordings/{name}/export"]["get"]
    (to,) = [p for p in op["parameters"] if p["name"] == "to"]
    assert to["in"] == "query" and to["required"] and to["schema"]["enum"] == list(EXPORT_FORMATS)
    assert {"404", "409", "422", "503"} <= set(op["responses"])


def write_robot_log_once(tmp_path: Path) -> Path:
    log = tmp_path / "robot.log"
    if not log.exists():
        write_robot_log(log)
    return log


# ---------------------------------------------------------------- refusals
async def test_active_unknown_and_bad_format(tmp_path: Path) -> None:
    settings = server_settings(tmp_path, write_robot_log_once(tmp_path))
    app = create_app(settings)
    async with serving(app) as client:
        runtime = runtime_of(app)
        await wait_until(lambda: runtime.sources_done, TIMEOUT_S)
        active = runtime.recordings.active
        assert active is not None and active.active
        busy = await client.get(f"/api/recordings/{active.name}/export", params={"to": "csv"})
        assert busy.status_code == 409
        assert "still being recorded" in busy.json()["detail"]
        await client.delete("/api/recordings")
        (rec_dir := settings.record_dir).joinpath("notes.txt").write_text("not a recording")
        for bad in (
            "missing.log",
            "notes.txt",
            "..%2F..%2Frobot.log",
            "%2E%2E%2Frobot.log",
            f"..%2Frecordings%2F{active.name}",
        ):
            response = await client.get(f"/api/recordings/{bad}/export", params={"to": "log"})
            assert response.status_code == 404, bad
            assert isinstance(response.json()["detail"], str)
        for params in ({"to": "mf4"}, {"to": "WPILOG"}, {}):
            response = await client.get(f"/api/recordings/{active.name}/export", params=params)
            assert response.status_code == 422, params
            assert "to" in response.json()["detail"]
        ok = await client.get(f"/api/recordings/{active.name}/export", params={"to": "log"})
        assert ok.status_code == 200
    assert leftovers(rec_dir) == []


async def test_damaged_recordings(tmp_path: Path) -> None:
    """Bad lines are skipped and counted (as the CLI reports them), good frames exported;
    a file with no frame at all is a clear 422; a cut last line is one bad line."""
    rec_dir = tmp_path / "recordings"
    rec_dir.mkdir()
    frames = robot_frames()
    lines = [format_line(f) for f in frames]
    garbage = ["(1000.5) can_s0 GARBAGE#zz\n", "not a frame at all\n"]
    damaged = [*lines[:100], *garbage, *lines[100:]]
    (rec_dir / "damaged.log").write_text("".join(damaged))
    (rec_dir / "cut.log").write_text("".join(lines) + lines[0][:20])  # power lost mid-write
    (rec_dir / "junk.log").write_text("this is\nnot a CAN log\n")
    app = create_app(replay_settings(tmp_path, write_robot_log_once(tmp_path)))
    async with serving(app) as client:
        bad = await client.get("/api/recordings/damaged.log/export", params={"to": "log"})
        cut = await client.get("/api/recordings/cut.log/export", params={"to": "blf"})
        junk = await client.get("/api/recordings/junk.log/export", params={"to": "wpilog"})
    assert bad.status_code == 200
    assert bad.headers["x-canwatch-bad-lines"] == "2"
    assert bad.headers["x-canwatch-frames"] == str(len(frames))
    assert bad.text == "".join(lines)  # every good frame, nothing else
    assert cut.status_code == 200 and cut.headers["x-canwatch-bad-lines"] == "1"
    api_blf = tmp_path / "cut.blf"
    api_blf.write_bytes(cut.content)
    assert len(frame_keys(api_blf)) == len(frames)
    assert junk.status_code == 422
    assert junk.json()["detail"] == "junk.log: no CAN frame could be read (2 bad lines)"
    assert leftovers(rec_dir) == []


# ---------------------------------------------------------------- CPU cap, live view
class Gate:
    """Wraps the exporter so the conversion waits, in its worker thread, until opened."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.entered = threading.Event()
        self.open = threading.Event()
        self.threads: list[threading.Thread] = []
        self.outcomes: list[str] = []
        self.cancel: threading.Event | None = None  # the conversion's cancel event
        real: Callable[..., Any] = routes.export_log

        def gated(*args: Any, **kwargs: Any) -> Any:
            self.threads.append(threading.current_thread())
            self.cancel = kwargs.get("cancel")
            self.entered.set()
            assert self.open.wait(TIMEOUT_S), "gate never opened"
            try:
                stats = real(*args, **kwargs)
            except ExportCancelled:
                self.outcomes.append("cancelled")
                raise
            self.outcomes.append("done")
            return stats

        monkeypatch.setattr(routes, "export_log", gated)

    async def wait_entered(self) -> None:
        await wait_until(self.entered.is_set, TIMEOUT_S)


@pytest.fixture
def gate(monkeypatch: pytest.MonkeyPatch) -> Iterator[Gate]:
    g = Gate(monkeypatch)
    try:
        yield g
    finally:
        g.open.set()  # never leave a worker thread waiting


def put_recording(folder: Path, name: str = "2026-03-14_Q42_r1.log") -> str:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / name).write_text("".join(format_line(f) for f in robot_frames()))
    return name


async def test_one_export_at_a_time_the_next_gets_503(tmp_path: Path, gate: Gate) -> None:
    settings = replay_settings(tmp_path, write_robot_log_once(tmp_path))
    name = put_recording(settings.record_dir)
    app = create_app(settings)
    url = f"/api/recordings/{name}/export"
    async with serving(app) as client:
        first = asyncio.create_task(client.get(url, params={"to": "wpilog"}))
        await gate.wait_entered()
        second = await client.get(url, params={"to": "csv"})
        assert second.status_code == 503
        assert second.headers["retry-after"] == str(routes.RETRY_AFTER_S)
        assert "another export is running" in second.json()["detail"]
        # downloading the recording itself is not a conversion: never refused
        assert (await client.get(f"/api/recordings/{name}")).status_code == 200
        gate.open.set()
        assert (await first).status_code == 200
        again = await client.get(url, params={"to": "csv"})  # the slot is free again
        assert again.status_code == 200
    assert gate.threads and threading.main_thread() not in gate.threads


async def test_a_client_that_hangs_up_frees_the_slot_and_the_files(
    tmp_path: Path, gate: Gate
) -> None:
    settings = replay_settings(tmp_path, write_robot_log_once(tmp_path))
    name = put_recording(settings.record_dir)
    app = create_app(settings)
    async with serving(app) as client:
        request = asyncio.create_task(
            client.get(f"/api/recordings/{name}/export", params={"to": "asc"})
        )
        await gate.wait_entered()
        request.cancel()  # the phone left the pit Wi-Fi
        with pytest.raises(asyncio.CancelledError):
            await request
        slots = routes.export_slots_of(app)
        assert slots.busy == 1  # held until the thread has really stopped
        gate.open.set()
        await wait_until(lambda: slots.busy == 0, TIMEOUT_S)
        assert gate.outcomes == ["cancelled"]  # stopped at its first batch, not finished
        await wait_until(lambda: leftovers(settings.record_dir) == [], TIMEOUT_S)
        ok = await client.get(f"/api/recordings/{name}/export", params={"to": "asc"})
        assert ok.status_code == 200


async def test_websocket_deltas_keep_flowing_while_exporting(tmp_path: Path, gate: Gate) -> None:
    """A live robot (the demo source, on the live clock) over a real uvicorn server:
    while a conversion is in progress, the WebSocket gets delta after delta and the
    monitor keeps counting frames."""
    settings = Settings(
        demo=True, record_dir=tmp_path / "recordings", frontend_dist=tmp_path / "none"
    )
    name = put_recording(settings.record_dir)
    app = create_app(settings)
    runtime = runtime_of(app)
    async with (
        live_server(app, settings) as port,
        websockets.connect(f"ws://127.0.0.1:{port}/ws") as ws,
        httpx.AsyncClient(base_url=f"http://127.0.0.1:{port}") as client,
    ):
        assert (await receive(ws))["type"] == "hello"
        snapshot = await receive(ws)
        assert snapshot["type"] == "snapshot"
        export = asyncio.create_task(
            client.get(f"/api/recordings/{name}/export", params={"to": "wpilog"})
        )
        await gate.wait_entered()
        frames_before = runtime.monitor.frames
        seqs = []
        while len(seqs) < 5:
            msg = await receive(ws)
            if msg["type"] == "delta":
                seqs.append(msg["seq"])
        assert not export.done() and gate.entered.is_set() and not gate.open.is_set()
        assert seqs == list(range(seqs[0], seqs[0] + 5))  # no gap, no stall
        assert runtime.monitor.frames > frames_before  # ingestion went on too
        gate.open.set()
        response = await export
        assert response.status_code == 200 and response.content


# ---------------------------------------------------------------- odds and ends
def test_export_log_stops_when_cancelled(tmp_path: Path) -> None:
    src = write_robot_log_once(tmp_path)
    cancel = threading.Event()
    cancel.set()
    for fmt in EXPORT_FORMATS:
        out = tmp_path / f"out.{fmt}"
        with pytest.raises(ExportCancelled):
            export_log(src, fmt, out, cancel=cancel)
        assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["robot.log"]  # no partial files
    stats = export_log(src, "log", tmp_path / "whole.log", cancel=threading.Event())
    assert stats.frames == len(robot_frames())


def test_export_responses_conform_to_the_openapi_schema(tmp_path: Path) -> None:
    """Schemathesis's checks (status, content type, declared headers) on real 200s: the
    schemathesis run over every endpoint cannot guess a recording's name."""
    settings = replay_settings(
        tmp_path, write_robot_log_once(tmp_path), allowed_origins=["http://testserver"]
    )
    name = put_recording(settings.record_dir)
    app = create_app(settings)
    operation = schemathesis.openapi.from_asgi("/openapi.json", app)[
        "/api/recordings/{name}/export"
    ]["GET"]
    for fmt in EXPORT_FORMATS:
        case = operation.Case(path_parameters={"name": name}, query={"to": fmt})
        assert case.call_and_validate().status_code == 200, fmt
    missing = operation.Case(path_parameters={"name": "missing.log"}, query={"to": "csv"})
    assert missing.call_and_validate().status_code == 404


async def test_a_monitor_file_gone_since_start_is_a_clear_500(tmp_path: Path) -> None:
    """The export builds its monitor from the server's settings at export time."""
    settings = server_settings(tmp_path, write_robot_log_once(tmp_path), record=False)
    name = put_recording(settings.record_dir)
    app = create_app(settings)
    async with serving(app) as client:
        assert settings.roster is not None
        settings.roster.unlink()
        response = await client.get(f"/api/recordings/{name}/export", params={"to": "wpilog"})
        log = await client.get(f"/api/recordings/{name}/export", params={"to": "log"})
    assert response.status_code == 500
    assert response.json()["detail"].startswith(f"cannot export {name} to wpilog: ")
    assert "robot.toml" in response.json()["detail"]
    assert log.status_code == 500  # every format builds the same monitor, as the CLI does
    assert leftovers(settings.record_dir) == []


def test_the_frontend_types_match_the_models() -> None:
    """frontend/src/lib/recordings.ts declares the REST types itself (they are not in
    protocol.ts): its fields must be the models' fields."""
    source = (Path(__file__).parents[1] / "frontend/src/lib/recordings.ts").read_text()

    def fields(interface: str) -> set[str]:
        body = re.search(rf"interface {interface} \{{(.*?)\n\}}", source, re.S)
        assert body is not None, interface
        return set(re.findall(r"^\s+(\w+)\??:", body.group(1), re.M))

    assert fields("RecordingInfo") == set(protocol.Recording.model_fields)
    assert fields("ExportFormatInfo") == set(routes.ExportFormatInfo.model_fields)
    union = re.search(r"type ExportFormat = (.*);", source)
    assert union is not None
    assert re.findall(r"'(\w+)'", union.group(1)) == list(EXPORT_FORMATS)
