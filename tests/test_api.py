"""REST API against the real app fed by replayed logs and python-can's virtual bus.

The app runs with its lifespan (sources and ticker started) behind httpx's ASGI
transport; the logs are written here from hand-built frames.
"""

from __future__ import annotations

import asyncio
import contextlib
import datetime as dt
import time
from collections.abc import AsyncIterator, Callable
from pathlib import Path
from typing import Any

import can
import httpx
import jsonschema
import pytest
from fastapi import FastAPI

from canwatch.api.app import create_app
from canwatch.api.deps import check_bearer, effective_token, origin_allowed
from canwatch.candump import format_line
from canwatch.config import Settings, is_loopback_host
from canwatch.frame import Frame
from canwatch.live import LiveRuntime
from canwatch.monitor.factory import build_monitor
from canwatch.pipeline import Pipeline
from canwatch.protocol import EVENT_KINDS, protocol_json_schema
from canwatch.report import analyze_report
from canwatch.sources.bus import LiveBusSource, parse_bus_spec
from canwatch.sources.readers import open_log
from canwatch.sources.replay import ReplaySource
from tests.scenario import HEARTBEAT, frc_id, heartbeat_payload, merged, periodic

BASE = "http://127.0.0.1:8080"
SPARK12 = frc_id(2, 5, 0x2E0, 12)
SPARK12_STATUS1 = frc_id(2, 5, 0x2E1, 12)
PDH = frc_id(8, 5, 0x064, 1)


# ---------------------------------------------------------------- shared test helpers
def robot_frames() -> list[Frame]:
    """3 s of a small robot: heartbeat (disabled, then teleop in Q42), SPARK 12 with a
    0.7 s outage, a PDH and an 11-bit id on a second bus, one CAN error frame."""
    hb: list[Frame] = []
    for n in range(150):
        t = round(1000.0 + n * 0.020, 6)
        enabled = t >= 1001.0
        hb.append(Frame(t, "can_s0", HEARTBEAT, heartbeat_payload(enabled=enabled)))
    spark = [
        f
        for f in periodic(SPARK12, 1000.0, 1003.0, 0.010, bytes(range(8)), bus="can_s0")
        if not 1001.5 <= f.timestamp < 1002.2
    ]
    status1 = [
        Frame(f.timestamp, f.bus, f.arbitration_id, bytes([n % 256, 0, 7, 0]))
        for n, f in enumerate(periodic(SPARK12_STATUS1, 1000.005, 1003.0, 0.050, bus="can_s0"))
        if not 1001.5 <= f.timestamp < 1002.2
    ]
    pdh = periodic(PDH, 1000.002, 1003.0, 0.050, bytes(8), bus="can_s1")
    std = periodic(0x123, 1000.003, 1003.0, 0.100, b"\xde\xad", bus="can_s1")
    for f in std:
        f.is_extended = False
    error = [Frame(1001.5, "can_s1", 0x80, bytes(8), is_error=True)]
    return merged(hb, spark, status1, pdh, std, error)


def write_robot_log(path: Path) -> list[Frame]:
    frames = robot_frames()
    path.write_text("".join(format_line(f) for f in frames))
    return frames


async def wait_until(cond: Callable[[], bool], timeout: float, step: float = 0.02) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"condition not met within {timeout} s")
        await asyncio.sleep(step)


@contextlib.asynccontextmanager
async def serving(app: FastAPI, base_url: str = BASE) -> AsyncIterator[httpx.AsyncClient]:
    """The app with its lifespan running, and an HTTP client talking to it in-process."""
    async with app.router.lifespan_context(app):
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url=base_url) as client:
            yield client


def runtime_of(app: FastAPI) -> LiveRuntime:
    runtime: LiveRuntime = app.state.runtime
    return runtime


async def replayed(app: FastAPI) -> LiveRuntime:
    runtime = runtime_of(app)
    await wait_until(lambda: runtime.sources_done, 10.0)
    runtime.tick()
    return runtime


def replay_settings(tmp_path: Path, log: Path, **extra: Any) -> Settings:
    values: dict[str, Any] = {
        "replay": log,
        "speed": 0,
        "record_dir": tmp_path / "recordings",
        "frontend_dist": tmp_path / "no-frontend",
    }
    values.update(extra)
    return Settings(**values)


def analyze(log: Path) -> dict[str, Any]:
    """What `canwatch analyze` reports for the same log."""
    monitor = build_monitor(Settings())
    with open_log(log) as reader:
        Pipeline(monitor).feed_all(reader)
    return analyze_report(monitor)


# ---------------------------------------------------------------- REST == analyze
async def test_rest_matches_the_analyze_report(tmp_path: Path) -> None:
    log = tmp_path / "robot.log"
    frames = write_robot_log(log)
    report = analyze(log)
    app = create_app(replay_settings(tmp_path, log))
    async with serving(app) as client:
        await replayed(app)
        devices = (await client.get("/api/devices")).json()
        events = (await client.get("/api/events", params={"limit": 10000})).json()
        alarms = (await client.get("/api/alarms")).json()
        buses = (await client.get("/api/buses")).json()
        health = (await client.get("/api/health")).json()
        match = (await client.get("/api/match")).json()

    assert health["frames"] == len(frames) == report["frames"]
    assert health["sources"][0]["status"] == "stopped"
    assert health["sources"][0]["frames"] == len(frames)

    assert [d["key"] for d in devices] == [d["key"] for d in report["devices"]]
    for live, offline in zip(devices, report["devices"], strict=True):
        for field, value in offline.items():
            if field == "apis":
                assert len(live["apis"]) == len(value)
                for api_live, api_offline in zip(live["apis"], value, strict=True):
                    assert {k: api_live[k] for k in api_offline} == api_offline
            else:
                assert live[field] == value, field
        assert live["status"] == "online"
    spark = next(d for d in devices if d["key"] == "can_s0/2/5/12")
    assert spark["outages"] == 1 and spark["longest_outage_ms"] == pytest.approx(710.0, abs=1)

    assert events == report["events"]
    assert {"device_offline", "device_online", "mode_change", "bus_error"} <= {
        e["kind"] for e in events
    }
    assert alarms == report["alarms_active_at_end"]
    for bus, offline_bus in zip(buses, report["buses"], strict=True):
        assert bus["name"] == offline_bus["name"]
        assert bus["frames"] == offline_bus["frames"]
        assert bus["error_frames"] == offline_bus["error_frames"]
        assert bus["errors"] == offline_bus["errors"]
        assert bus["utilization_peak"] == offline_bus["utilization_peak"]
    last_hb = report["heartbeat"]["samples"][-1]
    assert [m["bus"] for m in match] == ["can_s0"]
    assert {k: match[0][k] for k in last_hb} == last_hb
    assert match[0]["age_ms"] < 100 and match[0]["heartbeat_ok"] is True  # log time, not wall


async def test_filters_and_single_device(tmp_path: Path) -> None:
    log = tmp_path / "robot.log"
    write_robot_log(log)
    app = create_app(replay_settings(tmp_path, log))
    async with serving(app) as client:
        await replayed(app)

        async def keys(**params: str) -> list[str]:
            response = await client.get("/api/devices", params=params)
            assert response.status_code == 200, response.text
            return [d["key"] for d in response.json()]

        assert await keys(bus="can_s1") == ["can_s1/8/5/1"]
        assert await keys(manufacturer="REV") == ["can_s0/2/5/12", "can_s1/8/5/1"]
        assert await keys(manufacturer="5", device_type="motor controller") == ["can_s0/2/5/12"]
        assert await keys(status="offline") == []
        assert await keys(device_type="1") == []  # the roboRIO's heartbeat is no device

        one = await client.get("/api/devices/can_s0/2/5/12")
        assert one.status_code == 200 and one.json()["frames"] > 0
        missing = await client.get("/api/devices/can_s0/2/5/13")
        assert missing.status_code == 404
        assert "can_s0/2/5/13" in missing.json()["detail"]

        frames = await client.get("/api/frames", params={"bus": "can_s0", "id": hex(PDH)})
        assert frames.json() == []
        rows = (await client.get("/api/frames", params={"id": hex(SPARK12), "limit": 5})).json()
        assert len(rows) == 5 and {r["id"] for r in rows} == {SPARK12}
        assert [r["t"] for r in rows] == sorted(r["t"] for r in rows)
        assert rows[-1]["t"] == pytest.approx(1002.99)
        std = (await client.get("/api/frames", params={"id": str(0x123), "limit": 1})).json()
        assert std[0]["extended"] is False and std[0]["data"] == "dead"

        kinds = (await client.get("/api/events", params={"kind": "device_offline"})).json()
        assert [e["kind"] for e in kinds] == ["device_offline"]
        late = (await client.get("/api/events", params={"since": 1001.6})).json()
        assert late and all(e["t"] > 1001.6 for e in late)
        assert len((await client.get("/api/events", params={"limit": 1})).json()) == 1


@pytest.mark.parametrize(
    ("path", "params"),
    [
        ("/api/events", {"limit": "0"}),
        ("/api/events", {"limit": "10001"}),
        ("/api/events", {"limit": "ten"}),
        ("/api/events", {"since": "yesterday"}),
        ("/api/events", {"since": "nan"}),
        ("/api/events", {"kind": "robot_exploded"}),
        ("/api/frames", {"id": "0xZZ"}),
        ("/api/frames", {"id": "0x20000000"}),
        ("/api/frames", {"id": "-1"}),
        ("/api/frames", {"limit": "0"}),
        ("/api/devices", {"manufacturer": "Acme Anvils"}),
        ("/api/devices", {"manufacturer": "300"}),
        ("/api/devices", {"device_type": "m"}),  # ambiguous: Motor Controller, Miscellaneous
        ("/api/devices", {"status": "sleeping"}),
        ("/api/devices/can_s0/32/5/1", {}),
        ("/api/devices/can_s0/2/256/1", {}),
        ("/api/devices/can_s0/2/5/64", {}),
        ("/api/devices/can_s0/x/5/1", {}),
    ],
)
async def test_bad_parameters_are_422_with_a_message(
    tmp_path: Path, path: str, params: dict[str, str]
) -> None:
    app = create_app(replay_settings(tmp_path, write_log_once(tmp_path)))
    async with serving(app) as client:
        response = await client.get(path, params=params)
    assert response.status_code == 422, response.text
    detail = response.json()["detail"]
    assert isinstance(detail, str) and detail


def write_log_once(tmp_path: Path) -> Path:
    log = tmp_path / "robot.log"
    if not log.exists():
        write_robot_log(log)
    return log


async def test_unknown_paths_and_names_are_404(tmp_path: Path) -> None:
    app = create_app(replay_settings(tmp_path, write_log_once(tmp_path)))
    async with serving(app) as client:
        for path in (
            "/api/nope",
            "/api/recordings/missing.log",
            "/api/recordings/..%2F..%2Fetc%2Fpasswd",
            "/api/recordings/%2E%2E",
        ):
            response = await client.get(path)
            assert response.status_code == 404, path
            assert isinstance(response.json()["detail"], str)


# ---------------------------------------------------------------- recordings
async def test_recording_over_the_api_writes_every_frame(tmp_path: Path) -> None:
    """Frames sent on python-can's virtual bus while recording == lines in the file."""
    channel = f"canwatch-test-{time.monotonic_ns()}"
    settings = Settings(
        buses=[f"virtual:{channel},name=can_s0"],
        record_dir=tmp_path / "rec",
        frontend_dist=tmp_path / "none",
    )
    source = LiveBusSource(parse_bus_spec(settings.buses[0]))
    app = create_app(settings, sources=[source])
    runtime = runtime_of(app)
    robot = can.Bus(interface="virtual", channel=channel)
    try:
        async with serving(app) as client:
            await wait_until(lambda: source.status.value == "active", 5.0)

            def send(arb: int, data: bytes) -> None:
                robot.send(can.Message(arbitration_id=arb, data=data, is_extended_id=True))

            # the controller's clock set: within a day of this host's (else the host's
            # date names the recording, see record.heartbeat_recording_name)
            today = dt.datetime.now(dt.UTC) - dt.timedelta(hours=3)
            day = today.strftime("%Y-%m-%d")
            for _ in range(5):
                send(HEARTBEAT, heartbeat_payload(match_number=42, replay=1, tournament=2,
                                                  when=today))  # fmt: skip
            await wait_until(lambda: runtime.monitor.frames == 5, 5.0)
            assert (await client.delete("/api/recordings")).status_code == 409
            started = await client.post("/api/recordings")
            assert started.status_code == 201, started.text
            name = started.json()["name"]
            assert name == f"{day}_Q42_r1.log" and started.json()["active"]
            assert (await client.post("/api/recordings")).status_code == 409

            sent = 0
            for n in range(400):
                send(SPARK12, n.to_bytes(2, "little") * 4)
                sent += 1
                if n % 100 == 99:
                    await asyncio.sleep(0.02)
            await wait_until(lambda: runtime.monitor.frames == 5 + sent, 5.0)
            listing = (await client.get("/api/recordings")).json()
            assert listing[0]["name"] == name and listing[0]["active"]
            assert listing[0]["frames"] == sent
            stopped = await client.delete("/api/recordings")
            assert stopped.status_code == 200 and not stopped.json()["active"]
            for _ in range(10):  # after the stop: not recorded
                send(SPARK12, bytes(8))
            await wait_until(lambda: runtime.monitor.frames == 5 + sent + 10, 5.0)

            path = tmp_path / "rec" / name
            lines = path.read_text().splitlines()
            assert len(lines) == sent == stopped.json()["frames"]
            download = await client.get(f"/api/recordings/{name}")
            assert download.status_code == 200 and download.text == path.read_text()
            again = await client.post("/api/recordings")
            assert again.json()["name"] == f"{day}_Q42_r1_2.log"  # never overwrites
            await client.delete("/api/recordings")
    finally:
        robot.shutdown()


async def test_recording_dir_not_writable_is_503_not_500(tmp_path: Path) -> None:
    blocker = tmp_path / "rec"
    blocker.write_text("a file where the folder should be")
    app = create_app(replay_settings(tmp_path, write_log_once(tmp_path), record_dir=blocker))
    async with serving(app) as client:
        response = await client.post("/api/recordings")
    assert response.status_code == 503
    assert "cannot record" in response.json()["detail"]


async def test_request_body_is_limited(tmp_path: Path) -> None:
    app = create_app(replay_settings(tmp_path, write_log_once(tmp_path)))
    async with serving(app) as client:
        response = await client.post("/api/recordings", content=b"x" * 100_000)
        assert response.status_code == 413
        assert not runtime_of(app).recordings.recording


# ---------------------------------------------------------------- safety
def test_token_logic() -> None:
    assert is_loopback_host("127.0.0.1") and is_loopback_host("::1")
    assert is_loopback_host("localhost") and is_loopback_host("127.8.9.10")
    assert not is_loopback_host("0.0.0.0") and not is_loopback_host("10.17.0.5")
    assert not is_loopback_host("::") and not is_loopback_host("pit-laptop.local")

    assert effective_token(Settings()) == (None, False)
    assert effective_token(Settings(token="abc")) == ("abc", False)
    token, generated = effective_token(Settings(host="0.0.0.0"))
    assert generated and token is not None and len(token) >= 20
    assert effective_token(Settings(host="0.0.0.0", token="given")) == ("given", False)

    assert check_bearer(None, None) is None
    assert check_bearer("t0k", "Bearer t0k") is None
    assert check_bearer("t0k", "bearer t0k") is None
    assert check_bearer("t0k", None) is not None
    assert check_bearer("t0k", "Bearer nope") == "wrong token"
    assert check_bearer("t0k", "Basic dDBrOg==") is not None


async def test_token_required_when_not_loopback(tmp_path: Path) -> None:
    """The dependency as a non-loopback bind configures it (nothing is bound here)."""
    settings = replay_settings(tmp_path, write_log_once(tmp_path), host="0.0.0.0")
    app = create_app(settings)
    token = app.state.token
    assert app.state.token_generated and token
    async with serving(app) as client:
        assert (await client.get("/api/devices")).status_code == 200  # watching stays open
        denied = await client.post("/api/recordings")
        assert denied.status_code == 401 and "token" in denied.json()["detail"]
        wrong = await client.post("/api/recordings", headers={"Authorization": "Bearer x"})
        assert wrong.status_code == 401
        ok = await client.post("/api/recordings", headers={"Authorization": f"Bearer {token}"})
        assert ok.status_code == 201
        assert (await client.delete("/api/recordings")).status_code == 401
        stop = await client.delete("/api/recordings", headers={"Authorization": f"Bearer {token}"})
        assert stop.status_code == 200


def test_origin_logic() -> None:
    assert origin_allowed(None, "127.0.0.1:8080", [], "http")
    assert origin_allowed("http://127.0.0.1:8080", "127.0.0.1:8080", [], "http")
    assert origin_allowed("http://pit.local", "pit.local:80", [], "http")
    assert origin_allowed("https://pit.local", "pit.local", [], "https")
    assert not origin_allowed("http://127.0.0.1:5173", "127.0.0.1:8080", [], "http")
    assert not origin_allowed("http://evil.example", "127.0.0.1:8080", [], "http")
    assert not origin_allowed("null", "127.0.0.1:8080", [], "http")
    assert origin_allowed(
        "http://localhost:5173", "127.0.0.1:8080", ["http://localhost:5173"], "http"
    )


async def test_cross_origin_browsers_cannot_mutate(tmp_path: Path) -> None:
    settings = replay_settings(
        tmp_path, write_log_once(tmp_path), allowed_origins="http://localhost:5173"
    )
    app = create_app(settings)
    async with serving(app) as client:
        evil = await client.post("/api/recordings", headers={"Origin": "http://evil.example"})
        assert evil.status_code == 403
        assert not runtime_of(app).recordings.recording
        same = await client.post("/api/recordings", headers={"Origin": BASE})
        assert same.status_code == 201
        dev = await client.delete("/api/recordings", headers={"Origin": "http://localhost:5173"})
        assert dev.status_code == 200
        # CORS: allowed origin gets the header, others do not
        pre = await client.options(
            "/api/devices",
            headers={"Origin": "http://localhost:5173", "Access-Control-Request-Method": "GET"},
        )
        assert pre.headers.get("access-control-allow-origin") == "http://localhost:5173"
        other = await client.get("/api/devices", headers={"Origin": "http://evil.example"})
        assert "access-control-allow-origin" not in other.headers


# ---------------------------------------------------------------- docs, frontend, schema
async def test_docs_work_offline(tmp_path: Path) -> None:
    app = create_app(replay_settings(tmp_path, write_log_once(tmp_path)))
    async with serving(app) as client:
        docs = await client.get("/docs")
        spec = await client.get("/openapi.json")
    assert docs.status_code == 200 and "/openapi.json" in docs.text
    assert "http://" not in docs.text and "https://" not in docs.text  # nothing remote
    paths = spec.json()["paths"]
    for path in (
        "/api/health",
        "/api/devices",
        "/api/devices/{bus}/{device_type}/{manufacturer}/{device_number}",
        "/api/match",
        "/api/alarms",
        "/api/events",
        "/api/buses",
        "/api/frames",
        "/api/recordings",
        "/api/recordings/{name}",
    ):
        assert path in paths


async def test_frontend_served_with_spa_fallback(tmp_path: Path) -> None:
    dist = tmp_path / "dist"
    (dist / "assets").mkdir(parents=True)
    (dist / "index.html").write_text("<html>canwatch spa</html>")
    (dist / "assets" / "app.js").write_text("console.log(1)")
    (tmp_path / "secret.txt").write_text("secret")
    settings = replay_settings(tmp_path, write_log_once(tmp_path), frontend_dist=dist)
    app = create_app(settings)
    async with serving(app) as client:
        index = await client.get("/")
        assert "canwatch spa" in index.text
        assert index.headers["x-frame-options"] == "DENY"
        assert "frame-ancestors 'none'" in index.headers["content-security-policy"]
        assert (await client.get("/assets/app.js")).text == "console.log(1)"
        assert "canwatch spa" in (await client.get("/devices/can_s0")).text
        assert (await client.get("/assets/old-1234.js")).status_code == 404
        escaped = await client.get("/..%2Fsecret.txt")
        assert "secret" not in escaped.text or escaped.status_code == 404
        api = await client.get("/api/devices")
        assert api.headers["x-frame-options"] == "DENY"


async def test_without_frontend_root_says_how_to_build_it(tmp_path: Path) -> None:
    app = create_app(replay_settings(tmp_path, write_log_once(tmp_path)))
    async with serving(app) as client:
        page = await client.get("/")
    assert page.status_code == 200 and "make setup" in page.text


def test_protocol_schema_exports_every_object() -> None:
    schema = protocol_json_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    defs = schema["$defs"]
    for name in ("Device", "Bus", "Match", "Event", "Alarm", "Source", "FrameRow"):
        assert name in defs
    assert set(schema["messages"]["server"]) == {
        "hello",
        "snapshot",
        "delta",
        "frames",
        "pong",
        "error",
    }
    assert set(schema["messages"]["client"]) == {"subscribe", "unsubscribe", "resync", "ping"}
    assert "sources" not in defs["Delta"]["required"]  # left out when unchanged
    assert "alarms" in defs["Delta"]["required"]  # null when unchanged
    assert schema["event_kinds"] == list(EVENT_KINDS)


def _undescribed(schemas: dict[str, Any]) -> list[str]:
    return [
        f"{name}.{field}"
        for name, schema in schemas.items()
        for field, prop in (schema.get("properties") or {}).items()
        if not str(prop.get("description", "")).strip()
    ]


def test_every_schema_field_and_parameter_has_a_description(tmp_path: Path) -> None:
    """Issue 16: a script writer reads what each field means in the schema (38 of 152
    fields had a description). Every field of the protocol schema and of the OpenAPI
    components, and every operation's parameter, says what it is."""
    protocol_defs = protocol_json_schema()["$defs"]
    assert len(protocol_defs) > 30
    assert _undescribed(protocol_defs) == []
    openapi = create_app(replay_settings(tmp_path, write_log_once(tmp_path))).openapi()
    assert _undescribed(openapi["components"]["schemas"]) == []
    parameters = [
        f"{method.upper()} {path} {p['name']}"
        for path, operations in openapi["paths"].items()
        for method, operation in operations.items()
        for p in operation.get("parameters", [])
        if not str(p.get("description", "")).strip()
    ]
    assert parameters == []
    # every time a REST object carries is also ISO 8601 UTC, every id also hex; the
    # WebSocket's per-tick stream objects (log "now" of a message, the frame rows sent
    # up to 10 times a second per id) carry the numbers only
    stream_only = {"Snapshot", "Delta", "Frames", "FrameRow", "FrameRowPatch"}
    times = {"t", "since", "last_t", "first_seen", "last_seen", "polled_at"}
    ids = {"id", "api_id", "arbitration_id"}
    unpaired = [
        f"{name}.{field}"
        for name, schema in protocol_defs.items()
        if name not in stream_only
        for field in schema.get("properties", {})
        if (field in times and f"{field}_utc" not in schema["properties"])
        or (field in ids and f"{field}_hex" not in schema["properties"])
    ]
    assert unpaired == []
    # a patch's field says what its whole object's does, and that absent = unchanged
    patch = protocol_defs["DevicePatch"]["properties"]["label"]["description"]
    assert patch.startswith("how teams say it") and patch.endswith("(left out: unchanged)")


async def test_a_lost_source_is_retried_and_the_others_go_on(tmp_path: Path) -> None:
    """A bus that cannot open (no SocketCAN in this kernel) next to a working replay:
    source_lost alarm, retried with backoff (tests/test_faults.py), the replay goes on."""
    log = tmp_path / "robot.log"
    frames = write_robot_log(log)
    broken = LiveBusSource(parse_bus_spec("socketcan:can_s9"))
    replay = ReplaySource(log, speed=0)
    app = create_app(replay_settings(tmp_path, log), sources=[broken, replay])
    async with serving(app) as client:
        runtime = runtime_of(app)
        # the live bus is retried forever, so wait for the replay and the bus's first
        # failure, not for every source (under load the replay can end first)
        await wait_until(
            lambda: replay.status == "stopped" and broken.stats.last_error is not None, 10.0
        )
        runtime.tick()
        health = (await client.get("/api/health")).json()
        lost = (await client.get("/api/events", params={"kind": "source_lost"})).json()
        alarms = (await client.get("/api/alarms")).json()
    by_name = {s["name"]: s for s in health["sources"]}
    assert by_name[broken.name]["status"] in ("error", "connecting")  # between retries
    assert by_name[broken.name]["last_error"]
    assert by_name[replay.name]["status"] == "stopped"
    assert runtime.monitor.frames == len(frames)
    assert [e["source"] for e in lost] == [broken.name]
    assert lost[0]["severity"] == "critical" and lost[0]["bus"] == "can_s9"
    assert f"source_lost:{broken.name}" in {a["key"] for a in alarms}
