"""WebSocket /ws against a real uvicorn server on 127.0.0.1 (a free port), in-process.

Every server message is checked against the pydantic models and the exported JSON
schema; a small reducer applies snapshot + deltas the way the dashboard does.
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import io
import json
import os
import socket
import struct
import time
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

import can
import httpx
import jsonschema
import pytest
import websockets
from fastapi import FastAPI
from pydantic import TypeAdapter
from websockets.asyncio.client import ClientConnection

from canwatch.api.app import create_app
from canwatch.api.server import make_server
from canwatch.api.ws import WsClient
from canwatch.config import Settings
from canwatch.live import LiveRuntime
from canwatch.protocol import ServerMessage, protocol_json_schema
from canwatch.sources.bus import LiveBusSource, parse_bus_spec
from canwatch.sources.demo import DemoSource, write_demo_log
from tests.scenario import HEARTBEAT, heartbeat_payload
from tests.test_api import SPARK12, SPARK12_STATUS1, replay_settings, wait_until, write_robot_log
from tests.test_live_patches import apply_devices

SERVER_MESSAGE: TypeAdapter[Any] = TypeAdapter(ServerMessage)
_SCHEMA = protocol_json_schema()
_VALIDATORS = {
    kind: jsonschema.Draft202012Validator({"$defs": _SCHEMA["$defs"], **ref})
    for kind, ref in _SCHEMA["messages"]["server"].items()
}


def check_message(text: str) -> dict[str, Any]:
    """A server message, validated by the models and by the exported JSON schema."""
    SERVER_MESSAGE.validate_json(text)
    data: dict[str, Any] = json.loads(text)
    _VALIDATORS[data["type"]].validate(data)
    return data


@contextlib.asynccontextmanager
async def live_server(app: FastAPI, settings: Settings) -> AsyncIterator[int]:
    # port 0: a free port picked by the kernel, never a fixed one another server may hold
    server = make_server(app, settings.model_copy(update={"port": 0}), out=io.StringIO())
    task = asyncio.create_task(server.serve())
    await wait_until(lambda: server.started or task.done(), 5.0)
    assert server.started, "server did not start"
    try:
        yield server.bound[0][1]
    finally:
        server.should_exit = True
        await asyncio.wait_for(task, 10.0)


def runtime_of(app: FastAPI) -> LiveRuntime:
    runtime: LiveRuntime = app.state.runtime
    return runtime


class Reducer:
    """Applies snapshot + deltas like the dashboard: replace by key / name / bus / seq,
    device patches merged (tests.test_live_patches.merge_device)."""

    def __init__(self) -> None:
        self.seq: int | None = None
        self.devices: dict[str, dict[str, Any]] = {}
        self.buses: dict[str, dict[str, Any]] = {}
        self.match: dict[str, dict[str, Any]] = {}
        self.sources: dict[str, dict[str, Any]] = {}
        self.alarms: list[dict[str, Any]] = []
        self.events: dict[int, dict[str, Any]] = {}
        self.deltas = 0
        self.patches = 0

    def apply(self, msg: dict[str, Any]) -> None:
        if msg["type"] == "snapshot":
            self.seq = msg["seq"]
            self.devices = {d["key"]: d for d in msg["devices"]}
            self.buses = {b["name"]: b for b in msg["buses"]}
            self.match = {m["bus"]: m for m in msg["match"]}
            self.sources = {s["name"]: s for s in msg["sources"]}
            self.alarms = msg["alarms"]
            self.events = {e["seq"]: e for e in msg["events"]}
        elif msg["type"] == "delta":
            assert self.seq is not None, "delta before snapshot"
            assert msg["seq"] == self.seq + 1, "gap in seq"
            self.seq = msg["seq"]
            self.deltas += 1
            apply_devices(self.devices, msg)
            self.patches += len(msg["device_patches"])
            self.buses.update({b["name"]: b for b in msg["buses"]})
            self.match.update({m["bus"]: m for m in msg["match"]})
            if "sources" in msg:
                self.sources = {s["name"]: s for s in msg["sources"]}
            if msg["alarms"] is not None:
                self.alarms = msg["alarms"]
            self.events.update({e["seq"]: e for e in msg["events"]})


async def receive(ws: ClientConnection, timeout: float = 5.0) -> dict[str, Any]:
    text = await asyncio.wait_for(ws.recv(), timeout)
    assert isinstance(text, str)
    return check_message(text)


async def next_of(ws: ClientConnection, kind: str, timeout: float = 5.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while True:
        msg = await receive(ws, max(0.05, deadline - time.monotonic()))
        if msg["type"] == kind:
            return msg


# ---------------------------------------------------------------- snapshot + deltas
@pytest.mark.parametrize("robot", ["small", "demo"])
async def test_snapshot_and_deltas_rebuild_the_rest_state(tmp_path: Path, robot: str) -> None:
    log = tmp_path / "robot.log"
    if robot == "small":
        write_robot_log(log)  # 3 s of log time, replayed at 2x
        speed = 2.0
    else:  # the demo robot: ~20 devices with decoded signals, patches over many ticks
        write_demo_log(log, 20.0, seed=5)
        speed = 5.0
    settings = replay_settings(tmp_path, log, speed=speed)
    app = create_app(settings)
    runtime = runtime_of(app)
    async with live_server(app, settings) as port:
        reducer = Reducer()
        # The snapshot is built at some tick between these two readings (the loop runs on
        # while this client connects and reads it): the delta count is bound by both.
        ticks_before_snapshot = runtime.tick_count
        async with websockets.connect(f"ws://127.0.0.1:{port}/ws") as ws:
            hello = await receive(ws)
            assert hello["type"] == "hello" and hello["protocol"] == 2
            assert hello["delta_hz"] == settings.delta_hz
            first = await receive(ws)
            assert first["type"] == "snapshot"
            reducer.apply(first)
            ticks_at_snapshot = runtime.tick_count
            tick_at_done: int | None = None
            # counters-only updates go out within a second of ticks, or two after an
            # off-slot status change: counted in the server's ticks, not in wall time (a
            # busy machine runs fewer ticks in 2 s; CI read a share one patch stale);
            # then every delta the server has sent is read: none queued, none in flight
            settle = 2 * settings.delta_hz + 3
            deadline = time.monotonic() + 60
            while True:
                assert time.monotonic() < deadline, (runtime.tick_count, tick_at_done)
                reducer.apply(await receive(ws))
                if tick_at_done is None and runtime.sources_done:
                    tick_at_done = runtime.tick_count
                if tick_at_done is not None and runtime.tick_count - tick_at_done >= settle:
                    (client,) = runtime.clients
                    if client.queue.empty() and reducer.seq == client.seq:  # type: ignore[attr-defined]
                        break
            ticks = runtime.tick_count - ticks_at_snapshot
            ticks_most = runtime.tick_count - ticks_before_snapshot
            async with httpx.AsyncClient(base_url=f"http://127.0.0.1:{port}") as http:
                devices = (await http.get("/api/devices")).json()
                buses = (await http.get("/api/buses")).json()
                match = (await http.get("/api/match")).json()
                alarms = (await http.get("/api/alarms")).json()
                events = (await http.get("/api/events", params={"limit": 10000})).json()
    # one delta per tick (empty ones too), none lost; at most two still in flight
    assert ticks - 2 <= reducer.deltas <= ticks_most + 1, (reducer.deltas, ticks, ticks_most)
    assert ticks >= 15
    # devices after their first delta come as patches (the small robot has two devices:
    # the SPARK, whose outage is two status changes, and the PDH; its heartbeat is no device)
    assert reducer.patches >= (2 if robot == "small" else 25), reducer.patches
    for d in devices:
        got = reducer.devices[d["key"]]
        assert got == d, {k: (got[k], v) for k, v in d.items() if got[k] != v}
    assert reducer.devices == {d["key"]: d for d in devices}
    assert sum(d["frames"] for d in devices) > 0
    assert reducer.buses == {b["name"]: b for b in buses}
    for m in match:
        got_match = reducer.match[m["bus"]]
        assert got_match == m, {
            k: (got_match.get(k), v) for k, v in m.items() if got_match.get(k) != v
        }
    assert reducer.match == {m["bus"]: m for m in match}
    assert reducer.alarms == alarms
    assert reducer.events == {e["seq"]: e for e in events}
    if robot == "small":
        assert {e["kind"] for e in events} >= {"device_offline", "device_online"}
    assert reducer.sources["replay:robot.log"]["status"] == "stopped"


async def test_live_bus_silence_goes_out_as_status_change(tmp_path: Path) -> None:
    """python-can virtual bus: the robot stops talking; the live clock notices."""
    channel = f"canwatch-ws-{time.monotonic_ns()}"
    settings = Settings(
        buses=[f"virtual:{channel},name=can_s0"],
        record_dir=tmp_path,
        frontend_dist=tmp_path / "none",
    )
    app = create_app(settings, sources=[LiveBusSource(parse_bus_spec(settings.buses[0]))])
    robot = can.Bus(interface="virtual", channel=channel)
    try:
        async with (
            live_server(app, settings) as port,
            websockets.connect(f"ws://127.0.0.1:{port}/ws") as ws,
        ):
            reducer = Reducer()
            await receive(ws)
            reducer.apply(await receive(ws))
            for n in range(30):  # 0.3 s of robot, timestamps from the bus (wall clock)
                robot.send(can.Message(arbitration_id=HEARTBEAT, data=heartbeat_payload()))
                robot.send(can.Message(arbitration_id=SPARK12, data=bytes([n]) * 8))
                await asyncio.sleep(0.01)
            silent_since = time.monotonic()
            while "can_s0/2/5/12" not in reducer.devices or (
                reducer.devices["can_s0/2/5/12"]["status"] != "offline"
            ):
                reducer.apply(await receive(ws))
                assert time.monotonic() - silent_since < 10.0, "never went offline"
            # offline after 0.5 s of silence on the bus's own clock (judged on log time,
            # so a loaded machine delivers it later, never judges it differently), and
            # the status change went out as it happened, not with the once-a-second
            # counters: the alarm came in the same delta as the status
            device = reducer.devices["can_s0/2/5/12"]
            offline = max(
                (
                    e
                    for e in reducer.events.values()
                    if e["kind"] == "device_offline"
                    and e["device"] is not None
                    and e["device"]["device_number"] == 12
                ),
                key=lambda e: e["seq"],
            )
            assert offline["t"] == pytest.approx(device["last_seen"] + 0.5, abs=1e-6)
            keys = {a["key"] for a in reducer.alarms}
            assert "device_offline:can_s0/2/5/12" in keys
            assert "heartbeat_lost:robot" in keys
            assert reducer.match["can_s0"]["heartbeat_ok"] is False
    finally:
        robot.shutdown()


# ---------------------------------------------------------------- slow clients
def _raw_ws_connect(port: int) -> socket.socket:
    """A WebSocket client that completes the handshake and then never reads.

    A tiny receive buffer, so the server's send path fills within a second or two.
    """
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 2048)
    sock.settimeout(5.0)
    sock.connect(("127.0.0.1", port))
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall(
        (
            f"GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
            f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
            "Sec-WebSocket-Version: 13\r\n\r\n"
        ).encode()
    )
    head = b""
    while b"\r\n\r\n" not in head:
        head += sock.recv(1)
    assert head.startswith(b"HTTP/1.1 101"), head
    return sock


def _masked_text_frame(text: str) -> bytes:
    payload = text.encode()
    mask = os.urandom(4)
    assert len(payload) < 126
    masked = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
    return struct.pack("!BB", 0x81, 0x80 | len(payload)) + mask + masked


def _drain_until_closed(sock: socket.socket, timeout: float) -> bool:
    """Read everything; True when the server has closed or reset the connection."""
    sock.settimeout(0.5)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            if not sock.recv(65536):
                return True
        except TimeoutError:
            continue
        except ConnectionResetError:
            return True
    return False


async def test_a_client_that_never_reads_does_not_slow_the_others(tmp_path: Path) -> None:
    settings = Settings(
        demo=True,
        speed=1.0,
        ws_queue=4,
        ws_send_timeout=2.0,
        record_dir=tmp_path,
        frontend_dist=tmp_path / "none",
    )
    demo = DemoSource(speed=1.0)
    app = create_app(settings, sources=[demo])
    runtime = runtime_of(app)
    async with live_server(app, settings) as port:
        await wait_until(lambda: demo.stats.frames > 0, 5.0)
        stuck = await asyncio.to_thread(_raw_ws_connect, port)
        try:
            # the big view: every id of the main bus, 10 times a second
            await asyncio.to_thread(
                stuck.sendall, _masked_text_frame('{"type":"subscribe","bus":"can_s0"}')
            )
            await wait_until(lambda: len(runtime.clients) == 1, 2.0)
            (slow,) = runtime.clients
            assert isinstance(slow, WsClient)
            async with websockets.connect(f"ws://127.0.0.1:{port}/ws", max_size=None) as ws:
                await next_of(ws, "snapshot")
                frames_before = demo.stats.frames
                ticks_before = runtime.tick_count
                deltas = 0
                seq = None
                # 40 ticks (4 s at 10 Hz) of the stalled client: counted in ticks, so a
                # loaded machine takes longer but checks the same thing
                while runtime.tick_count < ticks_before + 40:
                    msg = await receive(ws)
                    if msg["type"] == "delta":
                        assert seq is None or msg["seq"] == seq + 1
                        seq = msg["seq"]
                        deltas += 1
                ticks = runtime.tick_count - ticks_before
                ingested = demo.stats.frames - frames_before
            # the reading client got every tick's delta while the other stalled (its
            # rate against the wall clock is bench/live_bench.py's), and every frame the
            # demo made was ingested: the stalled client held nothing up
            assert deltas >= ticks - 2, (deltas, ticks)
            assert ingested > 0
            assert runtime.monitor.frames == demo.stats.frames
            assert slow.overflows > 0  # its queued deltas were dropped, a snapshot owed
            # stuck longer than ws_send_timeout: disconnected
            await wait_until(lambda: slow not in runtime.clients, settings.ws_send_timeout + 3)
            assert slow.stuck
            assert await asyncio.to_thread(_drain_until_closed, stuck, 5.0)
        finally:
            stuck.close()


# ---------------------------------------------------------------- client messages
async def test_bad_client_messages_get_an_error_and_the_connection_stays(tmp_path: Path) -> None:
    log = tmp_path / "robot.log"
    write_robot_log(log)
    settings = replay_settings(tmp_path, log)
    app = create_app(settings)
    async with (
        live_server(app, settings) as port,
        websockets.connect(f"ws://127.0.0.1:{port}/ws", max_size=None) as ws,
    ):
        await next_of(ws, "snapshot")
        bad: list[str | bytes] = [
            "this is not json",
            "[1, 2, 3]",
            '{"no_type": true}',
            '{"type": "launch_missiles"}',
            '{"type": "subscribe", "bus": 5}',
            '{"type": "subscribe"}',
            '{"type": "subscribe", "bus": "can_s0", "device_key": "can_s0/2/5/12"}',
            '{"type": "subscribe", "device_key": "../../etc"}',
            '{"type": "ping", "extra": 1}',
            json.dumps({"type": "ping", "pad": "x" * 70_000}),
            b"\x00\x01binary",
        ]
        for message in bad:
            await ws.send(message)
            error = await next_of(ws, "error")
            assert isinstance(error["message"], str) and error["message"]
        await ws.send('{"type": "ping"}')
        assert (await next_of(ws, "pong"))["type"] == "pong"
        await ws.send('{"type": "resync"}')
        snapshot = await next_of(ws, "snapshot")
        assert snapshot["devices"]


async def test_a_flood_is_closed_with_1008(tmp_path: Path) -> None:
    log = tmp_path / "robot.log"
    write_robot_log(log)
    settings = replay_settings(tmp_path, log)
    app = create_app(settings)
    async with (
        live_server(app, settings) as port,
        websockets.connect(f"ws://127.0.0.1:{port}/ws") as ws,
    ):
        await next_of(ws, "snapshot")
        with pytest.raises(websockets.ConnectionClosed) as closed:
            for _ in range(500):
                await ws.send("junk")
            while True:
                await asyncio.wait_for(ws.recv(), 5.0)
        assert closed.value.rcvd is not None and closed.value.rcvd.code == 1008


async def test_origin_check(tmp_path: Path) -> None:
    log = tmp_path / "robot.log"
    write_robot_log(log)
    settings = replay_settings(tmp_path, log, allowed_origins=["http://localhost:5173"])
    app = create_app(settings)
    async with live_server(app, settings) as port:
        url = f"ws://127.0.0.1:{port}/ws"
        with pytest.raises(websockets.InvalidStatus) as rejected:
            async with websockets.connect(url, origin="http://evil.example"):  # type: ignore[arg-type]
                pass
        assert rejected.value.response.status_code == 403
        for origin in (f"http://127.0.0.1:{port}", "http://localhost:5173", None):
            async with websockets.connect(url, origin=origin) as ws:  # type: ignore[arg-type]
                assert (await receive(ws))["type"] == "hello"


# ---------------------------------------------------------------- frame subscriptions
async def test_device_subscription_streams_changed_rows(tmp_path: Path) -> None:
    channel = f"canwatch-frames-{time.monotonic_ns()}"
    settings = Settings(
        buses=[f"virtual:{channel},name=can_s0"],
        record_dir=tmp_path,
        frontend_dist=tmp_path / "none",
        offline_after=30,
    )
    app = create_app(settings, sources=[LiveBusSource(parse_bus_spec(settings.buses[0]))])
    runtime = runtime_of(app)
    robot = can.Bus(interface="virtual", channel=channel)
    try:
        async with (
            live_server(app, settings) as port,
            websockets.connect(f"ws://127.0.0.1:{port}/ws") as ws,
        ):
            await next_of(ws, "snapshot")
            for arb in (SPARK12, SPARK12_STATUS1, HEARTBEAT):
                robot.send(can.Message(arbitration_id=arb, data=bytes(8)))
            await wait_until(lambda: runtime.monitor.frames == 3, 5.0)
            await ws.send(json.dumps({"type": "subscribe", "device_key": "can_s0/2/5/12"}))
            full = await next_of(ws, "frames")
            assert full["subscription"] == {"device_key": "can_s0/2/5/12"}
            assert sorted(r["id"] for r in full["rows"]) == sorted([SPARK12, SPARK12_STATUS1])

            rows = {(r["bus"], r["id"], r["extended"]): r for r in full["rows"]}
            started = time.monotonic()
            ticks_before = runtime_of(app).tick_count
            frames_messages = 0
            patched: list[dict[str, Any]] = []
            changed_seen: list[list[int]] = []
            n = 0
            while time.monotonic() - started < 2.0:
                n += 1
                # byte 0 counts, byte 5 stays: only index 0 changes
                robot.send(
                    can.Message(arbitration_id=SPARK12, data=bytes([n % 256, 0, 0, 0, 0, 9, 0, 0]))
                )
                robot.send(can.Message(arbitration_id=HEARTBEAT, data=heartbeat_payload()))
                with contextlib.suppress(TimeoutError):
                    msg = await receive(ws, timeout=0.01)
                    if msg["type"] == "frames":
                        frames_messages += 1
                        assert {r["id"] for r in msg["rows"]} <= {SPARK12, SPARK12_STATUS1}
                        for r in msg["rows"]:  # held rows come as patches: merge
                            key = (r["bus"], r["id"], r["extended"])
                            rows[key] = {**rows[key], **r}
                            patched.append(r)
                        changed_seen.extend(
                            rows[k]["changed"] for k in rows if k[1] == SPARK12 and len(msg["rows"])
                        )
                await asyncio.sleep(0.005)
            ticks = runtime_of(app).tick_count - ticks_before
            # at most one frames message per frames interval (10 per second): counted in
            # the server's ticks, not the wall clock
            every = runtime_of(app)._frames_every
            assert 5 <= frames_messages <= ticks // every + 1, (frames_messages, ticks)
            assert changed_seen and changed_seen[-1] == [0]
            # a patch carries the key and what changed: never the static error / fd flags
            assert patched and all("error" not in r and "fd" not in r for r in patched)
            assert {"count", "last_t", "data"} <= set(patched[-1])

            await ws.send('{"type": "unsubscribe"}')
            await ws.send('{"type": "ping"}')
            await next_of(ws, "pong")
            robot.send(can.Message(arbitration_id=SPARK12, data=bytes(8)))
            quiet_until = time.monotonic() + 0.5
            while time.monotonic() < quiet_until:
                with contextlib.suppress(TimeoutError):
                    assert (await receive(ws, timeout=0.1))["type"] != "frames"
    finally:
        robot.shutdown()
