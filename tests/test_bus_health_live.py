"""OS bus health in the live server: runtime, REST and WebSocket, through a fake ``ip``.

This machine has no AF_CAN, so ``ip`` is a small executable written into tmp_path
(``bus_health_ip``) that prints recorded fixtures (tests/fixtures/netlink), patched
into a sequence error-active -> warning -> passive -> bus-off -> restarted. Which
entry it prints is chosen by a step file per interface that the test writes, so the
sequence does not depend on timing. The real subprocess path is used throughout.
"""

from __future__ import annotations

import asyncio
import json
import stat
import sys
import time
from pathlib import Path
from typing import Any

import can
import httpx
import pydantic
import pytest
import websockets

from canwatch.api.app import create_app
from canwatch.config import Settings
from canwatch.live import LiveRuntime
from canwatch.live.bus_health import health_targets
from canwatch.protocol import EVENT_KINDS, Bus
from canwatch.sources.bus import LiveBusSource, parse_bus_spec
from canwatch.sources.factory import build_sources
from canwatch.sources.replay import ReplaySource
from tests.scenario import HEARTBEAT, heartbeat_payload
from tests.test_api import SPARK12, serving, wait_until, write_robot_log
from tests.test_ws import Reducer, live_server, receive

FIXTURES = Path(__file__).parent / "fixtures" / "netlink"
TIMEOUT_S = 10.0

_SCRIPT = r"""
import json, pathlib, sys, time
STATE = pathlib.Path(__STATE__)
FIXTURES = pathlib.Path(__FIXTURES__)
plan = json.loads((STATE / "plan.json").read_text())


def step(dev):
    step_file = STATE / f"{dev}.step"
    steps = plan[dev]
    return steps[min(int(step_file.read_text()) if step_file.exists() else 0, len(steps) - 1)]


def link_of(dev, entry):
    doc = json.loads((FIXTURES / entry["file"]).read_text())
    link = next(l for l in doc if l.get("ifname") == entry.get("link", l.get("ifname")))
    link["ifname"] = dev
    for path, value in entry.get("set", {}).items():
        *parents, leaf = path.split(".")
        obj = link
        for p in parents:
            obj = obj[p]
        obj[leaf] = value
    return link


dev = sys.argv[-1]
if sys.argv[-2:] == ["link", "show"]:  # every link: those whose step is a reading
    entries = {d: step(d) for d in plan}
    links = [link_of(d, e) for d, e in entries.items() if isinstance(e, dict)]
    sys.stdout.write(json.dumps([{"ifname": "lo", "link_type": "loopback"}, *links]))
    sys.exit(0)
if dev not in plan:
    sys.stderr.write(f'Device "{dev}" does not exist.\n')
    sys.exit(1)
entry = step(dev)
if entry == "vanished":
    sys.stderr.write(f'Device "{dev}" does not exist.\n')
    sys.exit(1)
if entry == "garbage":
    sys.stdout.write("[{\"ifname\": \"" + dev + "\", oops")
    sys.exit(0)
if entry == "exit3":
    sys.exit(3)
if entry == "hang":
    time.sleep(30)
sys.stdout.write(json.dumps([link_of(dev, entry)]))
"""


class FakeIp:
    """An executable ``ip`` answering ``ip -details -statistics -json link show dev X``
    and, for every link, ``... link show`` (the buses whose step is a reading)."""

    def __init__(self, tmp_path: Path) -> None:
        self.dir = tmp_path / "fake-ip"
        self.dir.mkdir()
        self.path = self.dir / "ip"
        body = _SCRIPT.replace("__STATE__", repr(str(self.dir))).replace(
            "__FIXTURES__", repr(str(FIXTURES))
        )
        self.path.write_text(f"#!{sys.executable}\n{body}")
        self.path.chmod(self.path.stat().st_mode | stat.S_IXUSR)
        self.plans: dict[str, list[Any]] = {}
        self._write()

    def _write(self) -> None:
        (self.dir / "plan.json").write_text(json.dumps(self.plans))

    def plan(self, dev: str, steps: list[Any]) -> None:
        self.plans[dev] = steps
        self._write()
        self.step(dev, 0)

    def step(self, dev: str, n: int) -> None:
        (self.dir / f"{dev}.step").write_text(str(n))


def bus_off_fixture(**sets: Any) -> dict[str, Any]:
    """can_s1_bus_off.json (BUS-OFF, TEC 255, bus_off 3, restarts 2, tx dropped 11),
    with fields replaced by dotted path."""
    return {"file": "can_s1_bus_off.json", "set": sets}


_STATE = "linkinfo.info_data.state"
_TEC = "linkinfo.info_data.berr_counter.tx"
_X = "linkinfo.info_xstats."
#: error-active -> warning -> passive -> bus-off -> restarted, counters consistent
SEQUENCE: list[Any] = [
    bus_off_fixture(
        **{_STATE: "ERROR-ACTIVE", _TEC: 0, _X + "bus_off": 2, _X + "error_passive": 2}
    ),
    bus_off_fixture(
        **{_STATE: "ERROR-WARNING", _TEC: 100, _X + "bus_off": 2, _X + "error_passive": 2}
    ),
    bus_off_fixture(**{_STATE: "ERROR-PASSIVE", _TEC: 130, _X + "bus_off": 2}),
    bus_off_fixture(),  # the recorded fixture itself
    bus_off_fixture(
        **{_STATE: "ERROR-ACTIVE", _TEC: 0, _X + "restarts": 3, "stats64.tx.dropped": 12}
    ),
]


def health_settings(tmp_path: Path, fake: FakeIp, extra: list[str], **more: Any) -> Settings:
    values: dict[str, Any] = {
        "bus_health_ip": str(fake.path),
        "bus_health_extra": extra,
        "bus_health_interval": 0.05,
        "record_dir": tmp_path / "rec",
        "frontend_dist": tmp_path / "no-frontend",
    }
    values.update(more)
    return Settings(**values)


async def poll(runtime: LiveRuntime) -> None:
    """One round of what the poller's run loop does, driven by the test."""
    poller = runtime.health.poller
    assert poller is not None
    changes = await poller.poll_once()
    if changes:
        runtime.health.changed(changes)
    assert poller.last_poll_t is not None
    runtime.health.polled(poller.last_poll_t)


def buses(runtime: LiveRuntime) -> dict[str, dict[str, Any]]:
    rows = runtime.bus_dicts()
    for row in rows:
        Bus.model_validate(row)  # the REST model accepts it
    return {b["name"]: b for b in rows}


def health_events(runtime: LiveRuntime) -> list[tuple[str, str]]:
    return [
        (e.kind, e.severity) for e in runtime.monitor.events.events if e.kind.startswith("bus_")
    ]


def delta_buses(runtime: LiveRuntime) -> dict[str, dict[str, Any]]:
    delta = json.loads(runtime.tick().text(1))
    return {b["name"]: b for b in delta["buses"]}


# ---------------------------------------------------------------- the state sequence
async def test_sequence_active_warning_passive_bus_off_restarted(tmp_path: Path) -> None:
    fake = FakeIp(tmp_path)
    fake.plan("can_s0", SEQUENCE)
    runtime = LiveRuntime(health_settings(tmp_path, fake, ["can_s0"]), [])
    alarms = runtime.monitor.alarms
    key = "bus_health_state:can_s0"
    assert runtime.health.targets == {"can_s0": "can_s0"}
    assert buses(runtime)["can_s0"]["health"] is None  # not polled yet

    await poll(runtime)
    can_s0 = buses(runtime)["can_s0"]
    health = can_s0["health"]
    # no frame from this bus yet: listed anyway, with zero frames and its health
    assert (can_s0["frames"], can_s0["state"]) == (0, "unknown")
    assert (health["status"], health["error"], health["state"]) == ("ok", None, "error-active")
    assert health["driver_station"] == {"bus_off": 2, "tx_full": 11, "receive": 0, "transmit": 0}
    assert (health["restarts"], health["rx_dropped"], health["rx_overruns"]) == (2, 7, 2)
    assert (health["bitrate"], health["restart_ms"], health["up"]) == (1_000_000, 100, True)
    assert health_events(runtime) == []  # a healthy first reading is quiet
    assert "can_s0" in delta_buses(runtime)
    assert delta_buses(runtime) == {}  # unchanged: not sent again

    fake.step("can_s0", 1)
    await poll(runtime)
    assert buses(runtime)["can_s0"]["health"]["state"] == "error-warning"
    assert delta_buses(runtime)["can_s0"]["health"]["tec"] == 100
    assert (alarms.alarms[key].severity, alarms.alarms[key].kind) == ("warning", "bus_health_state")

    fake.step("can_s0", 2)
    await poll(runtime)
    assert delta_buses(runtime)["can_s0"]["health"]["state"] == "error-passive"
    assert (
        alarms.alarms[key].severity == "warning" and "ERROR-PASSIVE" in alarms.alarms[key].message
    )

    fake.step("can_s0", 3)
    await poll(runtime)
    sent = delta_buses(runtime)["can_s0"]["health"]
    assert sent["state"] == "bus-off"
    assert sent["driver_station"] == {"bus_off": 3, "tx_full": 11, "receive": 0, "transmit": 255}
    alarm = alarms.alarms[key]
    assert (alarm.severity, alarm.bus) == ("critical", "can_s0") and "BUS-OFF" in alarm.message
    polled_at = sent["polled_at"]
    await poll(runtime)  # the same reading again: nothing new to send, no new event
    assert delta_buses(runtime) == {}
    assert buses(runtime)["can_s0"]["health"]["polled_at"] == polled_at

    fake.step("can_s0", 4)
    await poll(runtime)
    health = delta_buses(runtime)["can_s0"]["health"]
    assert (health["state"], health["restarts"]) == ("error-active", 3)
    assert health["driver_station"]["tx_full"] == 12
    assert key not in alarms
    assert health_events(runtime) == [
        ("bus_health_state", "warning"),
        ("bus_health_state", "warning"),  # the error-passive count's rise is not repeated
        ("bus_health_state", "critical"),  # nor the bus-off count's
        ("bus_health_recovered", "info"),
        ("bus_health_tx_full", "warning"),
        ("bus_health_restart", "info"),
    ]
    events = {e.kind: e for e in runtime.monitor.events.events}
    assert events["bus_health_recovered"].message == "can_s0 is ERROR-ACTIVE again (was BUS-OFF)"
    assert events["bus_health_tx_full"].fields["delta"] == 1
    assert events["bus_health_restart"].fields["interface"] == "can_s0"
    assert {e.kind for e in runtime.monitor.events.events} <= set(EVENT_KINDS)
    # times are the poll's wall clock, ordered like the polls
    times = [e.t for e in runtime.monitor.events.events]
    assert times == sorted(times) and all(t > 1e9 for t in times)


async def test_counter_jumps_without_a_state_change_fold(tmp_path: Path) -> None:
    """restart-ms brings the bus back between two polls: only the counters tell."""
    fake = FakeIp(tmp_path)
    active = {_STATE: "ERROR-ACTIVE", _TEC: 0}
    fake.plan(
        "can_s2",
        [
            bus_off_fixture(**active),
            bus_off_fixture(**active, **{_X + "bus_off": 5, _X + "restarts": 4}),
            bus_off_fixture(**active, **{_X + "bus_off": 5, "stats64.tx.dropped": 14}),
            bus_off_fixture(**active, **{_X + "bus_off": 5, "stats64.tx.dropped": 20}),
        ],
    )
    runtime = LiveRuntime(health_settings(tmp_path, fake, ["can_s2"]), [])
    for step in range(4):
        fake.step("can_s2", step)
        await poll(runtime)
    assert health_events(runtime) == [
        ("bus_health_bus_off", "critical"),
        ("bus_health_restart", "info"),
        ("bus_health_tx_full", "warning"),  # two rises, folded into one event
    ]
    events = {e.kind: e for e in runtime.monitor.events.events}
    assert events["bus_health_bus_off"].fields["delta"] == 2
    assert "recovered since" in events["bus_health_bus_off"].message
    assert events["bus_health_restart"].fields["delta"] == 2
    tx_full = events["bus_health_tx_full"]
    assert (tx_full.fields["count"], tx_full.fields["delta"]) == (2, 3 + 6)
    assert not runtime.monitor.alarms.alarms  # one-shot events, no condition holds


# ---------------------------------------------------------------- failures per bus
async def test_failures_are_reported_per_bus_and_nothing_crashes(tmp_path: Path) -> None:
    fake = FakeIp(tmp_path)
    fake.plan("can_s0", SEQUENCE)
    fake.plan("can_s1", ["garbage"])
    fake.plan("can_s3", ["exit3"])
    fake.plan("can_s4", ["hang"])
    # can_s2 is in no plan: the fake answers like ip for a vanished adapter
    extra = ["can_s0", "can_s1", "can_s2", "can_s3", "can_s4"]
    runtime = LiveRuntime(health_settings(tmp_path, fake, extra, bus_health_timeout=1.5), [])
    started = time.monotonic()
    await poll(runtime)
    assert time.monotonic() - started < 5.0  # the hung one was killed at its timeout
    health = {name: b["health"] for name, b in buses(runtime).items()}
    assert health["can_s0"]["status"] == "ok"
    for name in extra[1:]:
        assert (health[name]["status"], health[name]["state"]) == ("error", "unknown")
        assert health[name]["driver_station"] is None  # never read
    assert health["can_s1"]["error"].startswith("ip printed invalid JSON")
    assert health["can_s2"]["error"] == 'Device "can_s2" does not exist.'
    assert health["can_s3"]["error"].endswith("exited 3")
    assert health["can_s4"]["error"].endswith("took longer than 1.5 s")
    alarms = runtime.monitor.alarms.alarms
    for name in extra[1:]:
        assert alarms[f"bus_health:{name}"].severity == "warning"
        assert alarms[f"bus_health:{name}"].kind == "bus_health_unavailable"
    runtime.tick()  # the ticker carries on

    # still failing: no second event; then the adapter comes back
    await poll(runtime)
    assert [k for k, _ in health_events(runtime)].count("bus_health_unavailable") == 4
    fake.plan("can_s2", SEQUENCE)
    await poll(runtime)
    assert buses(runtime)["can_s2"]["health"]["status"] == "ok"
    assert "bus_health:can_s2" not in alarms
    assert ("bus_health_available", "info") in health_events(runtime)


async def test_vanished_interface_keeps_the_last_counters(tmp_path: Path) -> None:
    fake = FakeIp(tmp_path)
    fake.plan("can0", [SEQUENCE[3], "vanished", SEQUENCE[4]])
    runtime = LiveRuntime(health_settings(tmp_path, fake, ["can0"]), [])
    await poll(runtime)
    assert "bus_health_state:can0" in runtime.monitor.alarms  # bus-off
    fake.step("can0", 1)  # the USB adapter is pulled out
    await poll(runtime)
    health = buses(runtime)["can0"]["health"]
    assert (health["status"], health["state"]) == ("error", "unknown")
    assert health["driver_station"]["bus_off"] == 3  # last known, still shown
    assert delta_buses(runtime)["can0"]["health"]["status"] == "error"
    # the last known bad state stays an alarm until a reading says otherwise
    assert "bus_health_state:can0" in runtime.monitor.alarms
    fake.step("can0", 2)
    await poll(runtime)
    assert "bus_health_state:can0" not in runtime.monitor.alarms
    assert "bus_health:can0" not in runtime.monitor.alarms


async def test_missing_ip_command(tmp_path: Path) -> None:
    fake = FakeIp(tmp_path)
    settings = health_settings(
        tmp_path, fake, ["can_s0", "can_s1"], bus_health_ip=str(tmp_path / "no-such-ip")
    )
    runtime = LiveRuntime(settings, [])
    await poll(runtime)
    for b in buses(runtime).values():
        assert b["health"]["status"] == "error"
        assert "not found: bus health needs iproute2" in b["health"]["error"]


async def test_a_broken_event_handler_does_not_stop_polling(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    fake = FakeIp(tmp_path)
    fake.plan("can_s0", SEQUENCE)
    runtime = LiveRuntime(health_settings(tmp_path, fake, ["can_s0"]), [])

    def boom(*_: object) -> None:
        raise RuntimeError("bug")

    monkeypatch.setattr(runtime.health, "_changed", boom)
    poller = runtime.health.poller
    assert poller is not None
    await runtime.start()
    try:
        fake.step("can_s0", 3)
        polls = poller.polls
        await wait_until(lambda: poller.polls > polls + 2, TIMEOUT_S)
        assert runtime.health._task is not None and not runtime.health._task.done()
        assert buses(runtime)["can_s0"]["health"]["state"] == "bus-off"
    finally:
        await runtime.stop()
    assert runtime.health._task is None


# ---------------------------------------------------------------- which buses are polled
def test_socketcan_buses_are_polled_by_their_channel(tmp_path: Path) -> None:
    settings = Settings(
        buses=["socketcan:can_s0", "socketcan:can0,name=drive", "virtual:x,name=sim"],
        record_dir=tmp_path,
    )
    sources = build_sources(settings)
    assert health_targets(settings, sources) == {"can_s0": "can_s0", "drive": "can0"}
    runtime = LiveRuntime(settings, sources)
    assert runtime.health.poller is not None and runtime.health.poller.buses == ["can_s0", "can0"]
    assert runtime.health.poller.ip == "ip"
    off = settings.model_copy(update={"bus_health": False})
    assert health_targets(off, sources) == {}
    assert LiveRuntime(off, sources).health.poller is None
    extra = Settings(bus_health_extra=["sim", "arm=can_s3"], record_dir=tmp_path)
    assert health_targets(extra, []) == {"sim": "sim", "arm": "can_s3"}


def test_settings_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CANWATCH_BUS_HEALTH", "false")
    monkeypatch.setenv("CANWATCH_BUS_HEALTH_IP", "/sbin/ip")
    monkeypatch.setenv("CANWATCH_BUS_HEALTH_EXTRA", "can_s0, drive=can1")
    settings = Settings()
    assert (settings.bus_health, settings.bus_health_ip) == (False, "/sbin/ip")
    assert settings.bus_health_extra_map() == {"can_s0": "can_s0", "drive": "can1"}
    assert (settings.bus_health_interval, settings.bus_health_timeout) == (1.0, 2.0)
    for bad in ("drive=", "=can0", "a=-x", "a=has space", "a=sixteen_chars_xx"):
        monkeypatch.setenv("CANWATCH_BUS_HEALTH_EXTRA", bad)
        with pytest.raises(pydantic.ValidationError):
            Settings()


async def test_renamed_bus_says_both_names(tmp_path: Path) -> None:
    fake = FakeIp(tmp_path)
    fake.plan("can0", [SEQUENCE[3]])
    runtime = LiveRuntime(health_settings(tmp_path, fake, ["drive=can0"]), [])
    await poll(runtime)
    health = buses(runtime)["drive"]["health"]
    assert (health["interface"], health["state"]) == ("can0", "bus-off")
    (event,) = runtime.monitor.events.events
    assert event.bus == "drive" and event.message.startswith("drive (can0) is BUS-OFF")


async def test_replay_has_no_health(tmp_path: Path) -> None:
    log = tmp_path / "robot.log"
    write_robot_log(log)
    settings = Settings(replay=log, speed=0, record_dir=tmp_path / "rec")
    app = create_app(settings, sources=[ReplaySource(log, speed=0)])
    async with serving(app) as client:
        runtime: LiveRuntime = app.state.runtime
        await wait_until(lambda: runtime.sources_done, TIMEOUT_S)
        rows = (await client.get("/api/buses")).json()
    assert runtime.health.poller is None
    assert rows and all(b["health"] is None for b in rows)


# ---------------------------------------------------------------- end to end: REST + WS
async def test_rest_and_websocket_end_to_end(tmp_path: Path) -> None:
    """A real server: a virtual bus with traffic, polled through the fake ``ip``."""
    fake = FakeIp(tmp_path)
    fake.plan("can_s0", SEQUENCE)
    fake.plan("can_s1", ["garbage"])
    channel = f"canwatch-health-{time.monotonic_ns()}"
    settings = health_settings(
        tmp_path, fake, ["can_s0", "can_s1"], buses=[f"virtual:{channel},name=can_s0"]
    )
    app = create_app(settings, sources=[LiveBusSource(parse_bus_spec(settings.buses[0]))])
    robot = can.Bus(interface="virtual", channel=channel)
    reducer = Reducer()

    async def until(cond: Any, what: str) -> None:
        deadline = time.monotonic() + TIMEOUT_S
        while not cond():
            assert time.monotonic() < deadline, f"no delta with {what}"
            reducer.apply(await receive(ws))

    def health(bus: str) -> dict[str, Any] | None:
        row = reducer.buses.get(bus)
        return row["health"] if row else None

    try:
        async with (
            live_server(app, settings) as port,
            websockets.connect(f"ws://127.0.0.1:{port}/ws") as ws,
            httpx.AsyncClient(base_url=f"http://127.0.0.1:{port}") as http,
        ):
            await receive(ws)  # hello
            reducer.apply(await receive(ws))  # snapshot
            for n in range(5):
                robot.send(can.Message(arbitration_id=HEARTBEAT, data=heartbeat_payload()))
                robot.send(can.Message(arbitration_id=SPARK12, data=bytes([n]) * 8))
            await until(lambda: (health("can_s0") or {}).get("state") == "error-active", "ok")
            await until(lambda: (reducer.buses["can_s0"]["frames"]) >= 10, "frames")
            await until(lambda: (health("can_s1") or {}).get("status") == "error", "error")

            fake.step("can_s0", 3)
            await until(lambda: health("can_s0")["state"] == "bus-off", "bus-off")  # type: ignore[index]
            assert health("can_s0")["driver_station"]["bus_off"] == 3  # type: ignore[index]
            await until(
                lambda: any(a["key"] == "bus_health_state:can_s0" for a in reducer.alarms), "alarm"
            )
            alarm = next(a for a in reducer.alarms if a["key"] == "bus_health_state:can_s0")
            assert alarm["severity"] == "critical" and alarm["kind"] == "bus_health_state"

            rest = {b["name"]: b for b in (await http.get("/api/buses")).json()}
            assert rest["can_s0"]["health"] == health("can_s0")
            assert rest["can_s1"]["health"] == health("can_s1")
            assert rest["can_s1"]["frames"] == 0 and rest["can_s1"]["health"]["error"]

            fake.step("can_s0", 4)
            await until(lambda: health("can_s0")["state"] == "error-active", "restart")  # type: ignore[index]
            await until(
                lambda: not any(a["key"] == "bus_health_state:can_s0" for a in reducer.alarms),
                "alarm cleared",
            )
            await until(
                lambda: any(e["kind"] == "bus_health_recovered" for e in reducer.events.values()),
                "recovery event",
            )
            kinds = (await http.get("/api/events", params={"kind": "bus_health_state"})).json()
            assert [e["severity"] for e in kinds] == ["critical"]
            assert kinds[0]["bus"] == "can_s0" and kinds[0]["state"] == "BUS-OFF"
            assert (await http.get("/api/health")).status_code == 200
    finally:
        robot.shutdown()
    await asyncio.sleep(0)
