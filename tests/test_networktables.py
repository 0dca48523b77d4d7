"""``--nt``: canwatch publishes CAN health to a real NT4 server (pyntcore) on 127.0.0.1.

The server is WPILib's own ntcore, hosted in this process on a free loopback port, as
the robot program hosts it; the values are read back through the server's own
subscriptions. The server is then stopped and started again: canwatch says so
(``nt_lost`` with an alarm, ``nt_restored``) and publishes again, and monitoring never
waits for it.
"""

from __future__ import annotations

import asyncio
import socket
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import ntcore
import pytest

from canwatch import __version__, protocol
from canwatch.candump import format_line
from canwatch.cli import build_parser
from canwatch.config import NtTarget, Settings
from canwatch.frame import Frame
from canwatch.live import LiveRuntime
from canwatch.live.networktables import topic_part
from canwatch.protocol import EVENT_KINDS
from canwatch.sources.factory import build_sources
from tests.scenario import HEARTBEAT, frc_id, heartbeat_payload, merged, periodic

SPARK12 = frc_id(2, 5, 0x2E0, 12)
PDH = frc_id(8, 5, 0x064, 1)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


async def wait_for(cond: Callable[[], bool], timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, f"no {what} within {timeout} s"
        await asyncio.sleep(0.05)


class Server:
    """An NT4 server like the robot program's, on 127.0.0.1:port."""

    def __init__(self, folder: Path, port: int) -> None:
        self.folder, self.port = folder, port
        self.inst = ntcore.NetworkTableInstance.create()
        self.subs: dict[str, ntcore.GenericSubscriber] = {}

    def start(self) -> None:
        self.inst.startServer(
            persist_filename=str(self.folder / "networktables.json"),
            listen_address="127.0.0.1",
            port3=0,
            port4=self.port,
        )

    def stop(self) -> None:
        self.inst.stopServer()

    def value(self, topic: str) -> object:
        sub = self.subs.get(topic)
        if sub is None:
            sub = self.subs[topic] = self.inst.getTopic(topic).genericSubscribe()
        got = sub.get()
        return got.value() if got.isValid() else None

    async def read(self, topic: str, timeout: float = 10.0) -> object:
        """The topic's value once the server has one (a new subscriber gets it shortly)."""
        await wait_for(lambda: self.value(topic) is not None, timeout, topic)
        return self.value(topic)


@pytest.fixture
def server(tmp_path: Path) -> Iterator[Server]:
    srv = Server(tmp_path, free_port())
    srv.start()
    yield srv
    srv.stop()
    ntcore.NetworkTableInstance.destroy(srv.inst)


def write_log(path: Path) -> None:
    """4 s on can_s0: heartbeat throughout; SPARK 12 stops at 1 s; a PDH on can_s1."""
    hb = [
        Frame(f.timestamp, "can_s0", HEARTBEAT, heartbeat_payload(enabled=True, match_time=30))
        for f in periodic(HEARTBEAT, 0.0, 4.0, 0.020, bus="can_s0")
    ]
    spark = periodic(SPARK12, 0.001, 1.0, 0.010, bus="can_s0")
    pdh = periodic(PDH, 0.002, 4.0, 0.050, bus="can_s1")
    frames = merged(hb, spark, pdh)
    path.write_text("".join(format_line(f) for f in frames))


def write_roster(path: Path) -> None:
    path.write_text(
        '[[device]]\nbus = "can_s0"\ndevice_type = 2\nmanufacturer = 5\ndevice_number = 12\n'
        'name = "Left drive leader"\n'
        '[[device]]\nbus = "can_s0"\ndevice_type = 2\nmanufacturer = 5\ndevice_number = 20\n'
        'name = "Intake/roller"\n'
    )


async def test_topics_reach_the_robots_server_and_follow_its_restarts(
    server: Server, tmp_path: Path
) -> None:
    log, roster = tmp_path / "robot.log", tmp_path / "robot.toml"
    write_log(log)
    write_roster(roster)
    settings = Settings(
        replay=log, speed=0, roster=roster, bus_health=False, nt_events=True,
        nt=f"127.0.0.1:{server.port}", record_dir=tmp_path / "rec",
    )  # fmt: skip
    runtime = LiveRuntime(settings, build_sources(settings))
    await runtime.start()
    try:
        assert runtime.nt is not None
        await wait_for(lambda: runtime.sources_done, 20, "end of the replay")
        await wait_for(lambda: server.value("/canwatch/problems") == 2, 20, "problems on NT")
        assert await server.read("/canwatch/ok") is False
        verdict = await server.read("/canwatch/verdict")
        assert isinstance(verdict, str) and verdict.startswith("2 problems: Left drive leader")
        assert "Intake/roller" in verdict and "T-30" not in verdict
        alarms = await server.read("/canwatch/alarms")
        assert isinstance(alarms, list) and len(alarms) == 2 and "T-30" in alarms[0]
        assert await server.read("/canwatch/version") == __version__
        assert await server.read("/canwatch/devices/can_s0/Left drive leader") is False
        assert await server.read("/canwatch/devices/can_s0/Intake-roller") is False  # never heard
        assert await server.read("/canwatch/devices/can_s1/PDH #1") is True
        assert await server.read("/canwatch/buses/can_s0/state") == "ok"
        load = await server.read("/canwatch/buses/can_s0/load")
        assert isinstance(load, float) and 0.0 < load < 100.0
        assert isinstance(await server.read("/canwatch/buses/can_s1/fps"), float)
        event = await server.read("/canwatch/events")
        assert isinstance(event, str) and event.startswith("[")
        kinds = [e.kind for e in runtime.monitor.events.events]
        assert "nt_connected" in kinds
        health = runtime.nt.describe()
        protocol.NetworkTablesStatus.model_validate(health)  # /api/health's shape
        assert health["status"] == "connected" and health["updates"] >= 10
        assert str(health["server"]).startswith("127.0.0.1:")

        # the robot program restarts: its server goes away and comes back
        server.stop()
        await wait_for(lambda: "nt_lost" in runtime.monitor.alarms, 15, "nt_lost alarm")
        assert runtime.nt.status == "lost"
        frames_before = runtime.monitor.frames
        server.start()
        await wait_for(
            lambda: runtime.nt is not None and runtime.nt.status == "connected", 30, "reconnect"
        )
        assert "nt_lost" not in runtime.monitor.alarms
        restored = [e for e in runtime.monitor.events.events if e.kind == "nt_restored"]
        assert restored and restored[-1].fields["down_s"] > 0
        await wait_for(lambda: server.value("/canwatch/problems") == 2, 20, "problems again")
        assert runtime.monitor.frames == frames_before  # the replay was not disturbed
    finally:
        await runtime.stop()
    assert runtime.nt.status == "stopped"


async def test_no_server_never_blocks_monitoring(tmp_path: Path) -> None:
    log = tmp_path / "robot.log"
    write_log(log)
    # nobody listens on this port: the client keeps trying, the replay runs regardless
    settings = Settings(
        replay=log, speed=0, bus_health=False, nt=f"127.0.0.1:{free_port()}",
        record_dir=tmp_path / "rec",
    )  # fmt: skip
    runtime = LiveRuntime(settings, build_sources(settings))
    await runtime.start()
    try:
        await wait_for(lambda: runtime.sources_done, 20, "end of the replay")
        assert runtime.monitor.frames > 300
        assert runtime.nt is not None and runtime.nt.status == "connecting"
        assert not [e for e in runtime.monitor.events.events if e.kind.startswith("nt_")]
    finally:
        await runtime.stop()


def test_nt_kinds_are_protocol_event_kinds() -> None:
    assert {"nt_connected", "nt_lost", "nt_restored", "nt_failed"} <= set(EVENT_KINDS)


@pytest.mark.parametrize(
    ("text", "team", "host", "port"),
    [
        ("1234", 1234, None, 5810),
        ("10.12.34.2", None, "10.12.34.2", 5810),
        ("robot.local:5811", None, "robot.local", 5811),
        ("[::1]:5810", None, "::1", 5810),
        ("localhost", None, "localhost", 5810),
    ],
)
def test_nt_target_forms(text: str, team: int | None, host: str | None, port: int) -> None:
    target = NtTarget.parse(text)
    assert (target.team, target.host, target.port) == (team, host, port)


@pytest.mark.parametrize("bad", ["0", "99999", "host:0", "host:x", "::1", "[::1", "a b", "-x"])
def test_bad_nt_targets_are_one_line_errors(bad: str) -> None:
    with pytest.raises(ValueError):
        NtTarget.parse(bad)
    with pytest.raises(ValueError, match="nt"):
        Settings(nt=bad)


def test_nt_from_flag_env_and_off(monkeypatch: pytest.MonkeyPatch) -> None:
    args = build_parser().parse_args(["serve", "--nt", "1234", "--nt-events"])
    assert args.nt == "1234" and args.nt_events is True
    monkeypatch.setenv("CANWATCH_NT", "10.12.34.2:5810")
    assert Settings().nt_target() == NtTarget(None, "10.12.34.2", 5810)
    monkeypatch.setenv("CANWATCH_NT", "")
    assert Settings().nt is None and Settings().nt_target() is None


def test_topic_names_are_one_level() -> None:
    assert topic_part("Intake/roller") == "Intake-roller"
    assert topic_part("  two   spaces ") == "two spaces"
    assert topic_part("") == "unnamed"
