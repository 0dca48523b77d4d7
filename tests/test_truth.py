"""Issue 16 on the server side: what the dashboard needs to tell the truth.

Controller states that decay when error frames stop, load windows with error and
bus-off markers and their 10-minute history, steady device rates and 0/s when offline,
a per-bus log-time clock in every delta, a server instance id (restart detection),
the replay's visible state, and REST friendliness (ISO 8601 times, hex ids).
"""

from __future__ import annotations

import json
import math
import random
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from canwatch.api.app import create_app
from canwatch.candump import format_line
from canwatch.config import Settings
from canwatch.frame import Frame
from canwatch.monitor.controller import QUIET_S
from canwatch.monitor.factory import build_monitor
from canwatch.pipeline import Pipeline
from canwatch.protocol import Delta, Health, Hello, Snapshot
from canwatch.report import device_dict
from canwatch.sources.replay import ReplaySource
from canwatch.timefmt import hex_id, iso_utc
from tests.scenario import HEARTBEAT, frc_id, heartbeat_payload, merged, periodic
from tests.test_api import replay_settings, replayed, runtime_of, serving, wait_until

SPARK = frc_id(2, 5, 0x2E0, 3)
T0 = 1_739_380_000.0


def run(frames: list[Frame]) -> Any:
    monitor = build_monitor(Settings())
    Pipeline(monitor).feed_all(sorted(frames, key=lambda f: f.timestamp))
    return monitor


def ctrl(t: float, state_bits: int, tec: int | None = None) -> Frame:
    """A SocketCAN controller error frame (class 0x004, d[1] the state; 0x200: counters)."""
    data = bytearray(8)
    data[1] = state_bits
    cls = 0x004
    if tec is not None:
        cls |= 0x200
        data[6], data[7] = tec, 0
    return Frame(t, "can0", cls, bytes(data), is_error=True)


# ---------------------------------------------------------------- controller state
def test_error_warning_decays_to_active_after_a_quiet_period() -> None:
    traffic = periodic(SPARK, T0, T0 + 20, 0.010, bus="can0")
    # 4 ms of error frames at 2 s, tx_warning with TEC 96 (the issue's "WARNING six
    # minutes later while Alarms said none")
    errors = [ctrl(T0 + 2 + i * 0.001, 0x08, tec=96) for i in range(4)]
    monitor = run(merged(traffic, errors))
    bus = monitor.buses["can0"]
    assert bus.state == "ok"
    assert bus.controller.state == "error-active"
    assert bus.controller.reason == f"no error frames for {QUIET_S:.0f} s"
    assert bus.controller.since == T0 + 2.003 + QUIET_S
    kinds = [(e.kind, e.severity) for e in monitor.events.sorted_by_time()]
    assert ("bus_state", "warning") in kinds and ("bus_recovered", "info") in kinds
    entered = next(e for e in monitor.events.events if e.kind == "bus_state")
    assert entered.fields["state"] == "error-warning" and entered.fields["tec"] == 96
    assert "TEC 96" in entered.message and "passed 96" in entered.message
    back = next(e for e in monitor.events.events if e.kind == "bus_recovered")
    assert back.t == T0 + 2.003 + QUIET_S
    assert "bus_state:can0" not in monitor.alarms


def test_error_warning_stays_while_error_frames_keep_coming() -> None:
    traffic = periodic(SPARK, T0, T0 + 10, 0.010, bus="can0")
    errors = [ctrl(T0 + 1 + i * 1.0, 0x08) for i in range(9)]  # one a second: never quiet
    monitor = run(merged(traffic, errors))
    assert monitor.buses["can0"].state == "warning"
    assert monitor.buses["can0"].controller.state == "error-warning"
    assert "bus_state:can0" in monitor.alarms  # the chip and the alarms agree


def test_error_passive_and_the_kernels_back_to_active_report() -> None:
    traffic = periodic(SPARK, T0, T0 + 3, 0.010, bus="can0")
    frames = merged(traffic, [ctrl(T0 + 1, 0x20, tec=130), ctrl(T0 + 1.5, 0x40)])
    monitor = run(frames)
    states = [
        (e.kind, e.fields["state"])
        for e in monitor.events.sorted_by_time()
        if e.kind in ("bus_state", "bus_recovered")
    ]
    assert states == [("bus_state", "error-passive"), ("bus_recovered", "error-active")]
    c = monitor.buses["can0"].controller
    assert (c.state, c.since, c.reason) == (
        "error-active",
        T0 + 1.5,
        "error frame: controller (active)",
    )


def test_bus_off_does_not_decay_but_traffic_ends_it() -> None:
    bus_off = Frame(T0 + 1, "can0", 0x40, bytes(8), is_error=True)
    quiet = run([Frame(T0, "can0", SPARK, bytes(8)), bus_off])
    monitor_state = quiet.buses["can0"]
    quiet.advance("can0", T0 + 60)
    assert (monitor_state.state, monitor_state.controller.state) == ("bus_off", "bus-off")
    monitor = run(
        [Frame(T0, "can0", SPARK, bytes(8)), bus_off, Frame(T0 + 2, "can0", SPARK, bytes(8))]
    )
    c = monitor.buses["can0"].controller
    assert (c.state, c.reason) == ("error-active", "traffic again after bus-off")


def test_load_windows_carry_error_frames_and_bus_off() -> None:
    traffic = periodic(SPARK, T0, T0 + 4, 0.010, bus="can0")
    errors = [Frame(T0 + 1.2, "can0", 0x80, bytes(8), is_error=True) for _ in range(3)]
    errors.append(Frame(T0 + 2.5, "can0", 0x40, bytes(8), is_error=True))
    monitor = run(merged(traffic, errors))
    windows = {w.start: w for w in monitor.buses["can0"].load.history}
    assert windows[T0 + 1].error_frames == 3 and not windows[T0 + 1].bus_off
    assert windows[T0 + 2].error_frames == 1 and windows[T0 + 2].bus_off
    assert windows[T0].error_frames == 0


# ---------------------------------------------------------------- device rates
def test_a_steady_device_reads_the_same_rate_every_second_and_0_when_offline() -> None:
    monitor = build_monitor(Settings())
    pipeline = Pipeline(monitor)
    frames = periodic(SPARK, T0, T0 + 20, 0.0064, bus="can0")  # 156.25 frames/s
    rates = []
    for second in range(20):
        pipeline.feed([f for f in frames if T0 + second <= f.timestamp < T0 + second + 1])
        device = monitor.devices["can0/2/5/3"]
        rates.append(device_dict(monitor, device, live=True)["frames_per_s"])
    assert set(rates[6:]) == {156.0}, rates  # one 1 s window flickers 156 / 157
    monitor.advance("can0", T0 + 25)
    wire = device_dict(monitor, monitor.devices["can0/2/5/3"], live=True)
    assert wire["status"] == "offline"
    assert wire["frames_per_s"] == 0.0
    assert all(api["rate_hz"] == 0.0 for api in wire["apis"])
    assert wire["offline_after_ms"] == 500.0


# ---------------------------------------------------------------- REST friendliness
def test_times_as_iso_and_ids_as_hex() -> None:
    assert iso_utc(1739380000.25) == "2025-02-12T17:06:40.250Z"
    assert iso_utc(12.5) is None and iso_utc(None) is None  # not epoch time: no date
    assert hex_id(0x0205B841) == "0x0205B841" and hex_id(0x123, extended=False) == "0x123"


def test_iso_times_are_exactly_datetimes_text() -> None:
    """iso_utc formats each second once; the text must stay datetime's to the last digit,
    across rounding to the next second and back and forth between seconds."""

    def reference(t: float) -> str:
        text = datetime.fromtimestamp(t, UTC).isoformat(timespec="milliseconds")
        return text.replace("+00:00", "Z")

    rng = random.Random(3)
    times = [rng.uniform(1.1e9, 3.9e9) for _ in range(20_000)]
    base = 1739380000
    times += [base + k / 1e6 - 5e-7 for k in range(-2000, 2000)]  # half-microsecond edges
    times += [base + 0.9999995, base + 0.9999994, base - 1e-7, math.nextafter(base, 0)]
    times += [base + 0.5, base - 0.5, base + 0.5, base + 3601.25]  # seconds revisited
    assert [iso_utc(t) for t in times] == [reference(t) for t in times]


def robot_log(path: Path) -> None:
    hb = [
        Frame(f.timestamp, f.bus, HEARTBEAT, heartbeat_payload(enabled=True))
        for f in periodic(HEARTBEAT, T0, T0 + 3, 0.020, bus="can_s0")
    ]
    spark = periodic(SPARK, T0 + 0.005, T0 + 3, 0.010, bytes(range(8)), bus="can_s0")
    second_bus = [  # SPARK 9 silent from 1.5 s to 2.5 s: a device_offline event
        f
        for f in periodic(frc_id(2, 5, 0x2E0, 9), T0, T0 + 3, 0.010, bus="can_s1")
        if not T0 + 1.5 <= f.timestamp < T0 + 2.5
    ]
    errors = [ctrl(T0 + 1.0, 0x08, tec=100)]
    errors[0].bus = "can_s1"
    path.write_text("".join(format_line(f) for f in merged(hb, spark, second_bus, errors)))


async def test_rest_and_ws_messages_carry_the_new_fields(tmp_path: Path) -> None:
    log = tmp_path / "robot.log"
    robot_log(log)
    app = create_app(replay_settings(tmp_path, log))
    async with serving(app) as client:
        runtime = await replayed(app)
        devices = (await client.get("/api/devices")).json()
        spark = next(d for d in devices if d["key"] == "can_s0/2/5/3")
        assert spark["last_seen_utc"] == iso_utc(spark["last_seen"])
        assert spark["first_seen_utc"] == "2025-02-12T17:06:40.005Z"
        api = spark["apis"][0]
        assert api["arbitration_id_hex"] == "0x0205B803" and api["api_id_hex"] == "0x2E0"
        assert api["last_t_utc"] == iso_utc(api["last_t"])
        assert spark["offline_after_ms"] == 500.0

        events = (await client.get("/api/events")).json()
        assert events and all(e["t_utc"] == iso_utc(e["t"]) for e in events)
        offline = [e for e in events if e["kind"] == "device_offline"]
        assert offline and offline[0]["last_seen_utc"] == iso_utc(offline[0]["last_seen"])
        frames = (await client.get("/api/frames", params={"limit": 5})).json()
        assert all(f["t_utc"] == iso_utc(f["t"]) and f["id_hex"].startswith("0x") for f in frames)
        match = (await client.get("/api/match")).json()
        assert match[0]["t_utc"] == iso_utc(match[0]["t"])

        buses = {b["name"]: b for b in (await client.get("/api/buses")).json()}
        assert buses["can_s0"]["load_threshold"] == 0.8
        assert buses["can_s0"]["controller"]["state"] == "error-active"
        assert buses["can_s0"]["window"]["t"] == T0 + 1  # the last full second
        sick = buses["can_s1"]["controller"]
        assert (sick["state"], sick["tec"], sick["source"]) == (
            "error-warning",
            100,
            "error_frames",
        )
        assert sick["since_utc"] == "2025-02-12T17:06:41.000Z"

        history = (await client.get("/api/buses/history")).json()
        by_bus = {h["bus"]: h for h in history}
        assert [w["t"] for w in by_bus["can_s1"]["windows"]] == [T0, T0 + 1]
        assert by_bus["can_s1"]["windows"][1]["error_frames"] == 1
        assert by_bus["can_s1"]["dropped"] == 0
        one = (await client.get("/api/buses/history", params={"bus": "can_s0"})).json()
        assert [h["bus"] for h in one] == ["can_s0"]

        health = Health.model_validate((await client.get("/api/health")).json())
        assert health.instance == runtime.instance and len(health.instance) == 16
        assert health.token_required is False
        assert health.t_utc == iso_utc(health.t)

        snapshot = runtime.snapshot(1)
        assert set(snapshot.clocks) == {"can_s0", "can_s1"}
        assert snapshot.clocks["can_s0"] == round(runtime.bus_now("can_s0"), 6)
        delta = Delta.model_validate(json.loads(runtime.tick().text(2)))
        assert delta.clocks == snapshot.clocks  # every tick, even an empty delta
        assert Hello.model_validate(runtime.hello().model_dump()).instance == runtime.instance
    other = create_app(replay_settings(tmp_path, log))
    assert runtime_of(other).instance != runtime.instance  # a restart is a new instance
    assert isinstance(snapshot, Snapshot)


async def test_token_required_is_reported(tmp_path: Path) -> None:
    log = tmp_path / "robot.log"
    robot_log(log)
    app = create_app(replay_settings(tmp_path, log, token="s3cret"))
    async with serving(app) as client:
        assert (await client.get("/api/health")).json()["token_required"] is True


# ---------------------------------------------------------------- replay details
async def test_replay_position_starts_again_with_each_pass(tmp_path: Path) -> None:
    """The dashboard places a replay's events by ``t - position_s`` (the pass's start):
    position_s must be within the pass, growing, and start again with the next one
    (the details themselves: tests/test_sources.py, lane i14)."""
    import asyncio

    log = tmp_path / "match.log"
    robot_log(log)
    source = ReplaySource(log, speed=10, loop=True)  # paced: many batches per pass
    seen: list[dict[str, Any]] = []

    def sink(batch: Any) -> None:
        seen.append(dict(source.details()))

    task = asyncio.create_task(source.run(sink))
    await wait_until(lambda: source.passes >= 2 and bool(seen), 20.0)
    task.cancel()
    await asyncio.gather(task, return_exceptions=True)
    first_pass = [d["position_s"] for d in seen if d["loop_number"] == 1]
    assert first_pass == sorted(first_pass) and first_pass[-1] <= 2.995
    second = [d["position_s"] for d in seen if d["loop_number"] == 2]
    assert second and second[0] < 1.0  # the position starts again with the pass
