"""Bus health from ``ip -details -statistics -json link show``: parsing and alarms."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import stat
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import pytest

from canwatch.sources.netlink import (
    BusHealth,
    BusHealthPoller,
    CanState,
    CommandResult,
    IpLinkParseError,
    detect_changes,
    parse_ip_link_json,
    run_command,
)

FIXTURES = Path(__file__).parent / "fixtures" / "netlink"


def fixture(name: str) -> str:
    return (FIXTURES / name).read_text()


def only(name: str) -> BusHealth:
    (health,) = parse_ip_link_json(fixture(name))
    return health


# ---------------------------------------------------------------------- parsing


def test_systemcore_bus_healthy() -> None:
    h = only("can_s0_error_active.json")
    assert h.bus == "can_s0"
    assert h.state is CanState.ERROR_ACTIVE
    assert (h.up, h.operstate) == (True, "UP")
    assert (h.tx_error_counter, h.rx_error_counter) == (0, 0)
    assert (h.bitrate, h.data_bitrate, h.restart_ms) == (1_000_000, 5_000_000, 100)
    assert (h.rx_frames, h.tx_frames) == (1_234_567, 10_240)
    assert (h.bus_off, h.tx_full, h.receive_errors, h.transmit_errors) == (0, 0, 0, 0)


def test_canable_unterminated_is_error_passive() -> None:
    h = only("can0_error_passive_gs_usb.json")
    assert h.state is CanState.ERROR_PASSIVE
    assert h.transmit_errors == 128 and h.receive_errors == 0
    assert h.bus_errors == 57 and h.error_passive_count == 1 and h.error_warning_count == 1
    assert h.restart_ms == 0
    assert h.data_bitrate is None


def test_bus_off_counters() -> None:
    h = only("can_s1_bus_off.json")
    assert h.state is CanState.BUS_OFF
    assert (h.bus_off_count, h.restarts, h.arbitration_lost) == (3, 2, 3)
    assert (h.rx_dropped, h.rx_overruns, h.tx_dropped) == (7, 2, 11)
    assert (h.rx_errors, h.tx_errors) == (812, 3)
    d = h.to_dict()
    assert d["state"] == "BUS-OFF"
    assert d["driver_station"] == {"bus_off": 3, "tx_full": 11, "receive": 0, "transmit": 255}
    json.dumps(d)  # the API can send it as is


def test_interface_down_is_stopped() -> None:
    h = only("can_s2_stopped_down.json")
    assert h.state is CanState.STOPPED
    assert not h.up and h.operstate == "DOWN"


def test_many_links_skip_non_can_and_read_vcan_as_unknown() -> None:
    links = parse_ip_link_json(fixture("systemcore_all_buses.json"))
    assert [h.bus for h in links] == ["can_s0", "can_s1", "can_s2", "can_s3", "can_s4", "vcan0"]
    assert links[3].state is CanState.ERROR_WARNING and links[3].transmit_errors == 100
    vcan = links[-1]
    assert vcan.state is CanState.UNKNOWN
    assert vcan.tx_error_counter is None and vcan.rx_frames == 42


def test_old_iproute2_bare_state_is_repaired() -> None:
    text = fixture("can0_old_iproute2_bare_state.json")
    with pytest.raises(json.JSONDecodeError):
        json.loads(text)
    h = only("can0_old_iproute2_bare_state.json")
    assert h.state is CanState.ERROR_WARNING
    assert (h.transmit_errors, h.receive_errors, h.bitrate) == (96, 3, 1_000_000)


def test_bare_state_as_first_member_is_repaired() -> None:
    text = (
        '[{"ifname":"can0","link_type":"can","linkinfo":{"info_kind":"can","info_data":'
        '{state BUS-OFF "berr_counter":{"tx":0,"rx":0}}}}]'
    )
    assert only_text(text).state is CanState.BUS_OFF


def only_text(text: str) -> BusHealth:
    (health,) = parse_ip_link_json(text)
    return health


@pytest.mark.parametrize(
    "text", ["", 'Device "can9" does not exist.', "{not json", '{"ifname": "can0"}']
)
def test_garbage_raises_parse_error(text: str) -> None:
    with pytest.raises(IpLinkParseError):
        parse_ip_link_json(text)


def test_missing_and_odd_fields_do_not_crash() -> None:
    text = json.dumps(
        [
            {"ifname": "can0", "link_type": "can"},
            {"ifname": "can1", "link_type": "can", "linkinfo": {"info_data": {"state": "NEW"}}},
            {"ifname": "can2", "link_type": "can", "stats64": {"rx": {"dropped": "x"}}},
            {"link_type": "can"},
            "junk",
        ]
    )
    links = parse_ip_link_json(text)
    assert [h.bus for h in links] == ["can0", "can1", "can2"]
    assert all(h.state is CanState.UNKNOWN for h in links)
    assert links[2].rx_dropped == 0


# ------------------------------------------------------------------ change detection


def health(**changes: object) -> BusHealth:
    return dataclasses.replace(only("can_s0_error_active.json"), **changes)  # type: ignore[arg-type]


def test_first_reading_healthy_is_quiet() -> None:
    assert detect_changes(None, health(), 1.0) == []


def test_first_reading_bus_off_alarms() -> None:
    (change,) = detect_changes(None, only("can_s1_bus_off.json"), 1.0)
    assert (change.kind, change.severity, change.alarm_key) == (
        "state_changed",
        "critical",
        "bus_state:can_s1",
    )
    assert not change.clears and "BUS-OFF" in change.message


def test_state_goes_bad_then_recovers() -> None:
    ok = health()
    passive = health(state=CanState.ERROR_PASSIVE, tx_error_counter=130, error_passive_count=1)
    changes = detect_changes(ok, passive, 2.0)
    assert [c.kind for c in changes] == ["state_changed", "error_passive"]
    assert changes[0].severity == "warning" and "TEC 130" in changes[0].message
    (back,) = detect_changes(passive, health(error_passive_count=1), 3.0)
    assert back.clears and back.alarm_key == "bus_state:can_s0" and back.severity == "info"


def test_bus_off_between_polls_is_caught_by_the_counter() -> None:
    # restart-ms 100 brings the bus back within one poll: the state never shows
    # BUS-OFF, the counter does.
    before = health(bus_off_count=1, restarts=1)
    after = health(bus_off_count=3, restarts=3)
    (change,) = detect_changes(before, after, 5.0)
    assert (change.kind, change.severity, change.delta) == ("bus_off", "critical", 2)
    assert "2 times" in change.message and "recovered" in change.message
    assert change.alarm_key is None


def test_drop_and_overrun_counters() -> None:
    changes = detect_changes(health(), health(rx_overruns=4, rx_dropped=1, tx_dropped=9), 1.0)
    assert {c.kind: c.delta for c in changes} == {"rx_overrun": 4, "rx_dropped": 1, "tx_full": 9}


def test_counter_reset_is_a_new_baseline() -> None:
    assert detect_changes(health(rx_dropped=50, bus_off_count=2), health(), 1.0) == []


# ------------------------------------------------------------------- the poller


class FakeIp:
    """Answers ``ip ... dev BUS`` from fixtures, swappable per bus between polls, and
    ``ip ... link show`` (every link) with the links of every answer that is one (or
    ``answers["*"]``)."""

    def __init__(self, answers: dict[str, str | CommandResult | Exception]) -> None:
        self.answers = answers
        self.calls: list[list[str]] = []

    async def __call__(self, argv: Sequence[str], timeout: float) -> CommandResult:
        self.calls.append(list(argv))
        if argv[-1] == "show":  # every link, as ip lists them: the buses that answer one
            answer = self.answers.get("*") or json.dumps(
                [
                    link
                    for a in self.answers.values()
                    if isinstance(a, str)
                    for link in json.loads(a)
                ]
            )
        else:
            answer = self.answers[argv[-1]]
        if isinstance(answer, Exception):
            raise answer
        if isinstance(answer, CommandResult):
            return answer
        return CommandResult(0, answer.encode(), b"")


async def test_poller_reports_changes_per_bus() -> None:
    fake = FakeIp(
        {
            "can_s0": fixture("can_s0_error_active.json"),
            "can_s1": fixture("can_s0_error_active.json"),
        }
    )
    poller = BusHealthPoller(["can_s0", "can_s1"], runner=fake, clock=lambda: 100.0)
    # can_s1's answer names can_s0: the bus asked for is not in it
    assert [c.kind for c in await poller.poll_once()] == ["unavailable"]
    assert poller.errors == {"can_s1": "can_s1 is not a CAN interface"}
    # one ip for every link; can_s1 was not in it, so it was asked for on its own
    assert fake.calls == [
        ["ip", "-details", "-statistics", "-json", "link", "show"],
        ["ip", "-details", "-statistics", "-json", "link", "show", "dev", "can_s1"],
    ]

    fake.answers["can_s1"] = fixture("can_s1_bus_off.json")
    changes = await poller.poll_once()
    assert [(c.bus, c.kind) for c in changes] == [
        ("can_s1", "available"),
        ("can_s1", "state_changed"),
    ]
    assert changes[0].clears and changes[0].alarm_key == "bus_health:can_s1"
    assert poller.latest["can_s1"].state is CanState.BUS_OFF and not poller.errors
    assert await poller.poll_once() == []  # nothing changed
    snap = poller.snapshot()
    assert [row["bus"] for row in snap] == ["can_s0", "can_s1"]
    assert snap[1]["state"] == "BUS-OFF" and snap[1]["error"] is None


async def test_poller_reads_every_bus_with_one_ip_call() -> None:
    fake = FakeIp(
        {
            "can_s0": fixture("can_s0_error_active.json"),
            "can_s1": fixture("can_s1_bus_off.json"),
        }
    )
    poller = BusHealthPoller(["can_s0", "can_s1"], runner=fake, clock=lambda: 100.0)
    changes = await poller.poll_once()
    assert [(c.bus, c.kind) for c in changes] == [("can_s1", "state_changed")]
    assert poller.latest["can_s0"].state is CanState.ERROR_ACTIVE
    assert poller.latest["can_s1"].state is CanState.BUS_OFF
    assert fake.calls == [["ip", "-details", "-statistics", "-json", "link", "show"]]
    # the one call fails: every bus is read on its own, each with its own answer
    fake.answers["*"] = CommandResult(1, b"", b"Cannot send dump request\n")
    assert await poller.poll_once() == []
    assert [c[-1] for c in fake.calls[1:]] == ["show", "can_s0", "can_s1"]
    assert not poller.errors
    fake.answers["*"] = "[{},{}]"  # links with nothing in them: not a reading of any bus
    fake.answers["can_s1"] = CommandResult(1, b"", b'Device "can_s1" does not exist.\n')
    (change,) = await poller.poll_once()
    assert (change.bus, change.kind) == ("can_s1", "unavailable")
    assert poller.errors == {"can_s1": 'Device "can_s1" does not exist.'}
    # the one call still does not show it: the reason stands without asking again
    del fake.answers["*"]
    asked = len(fake.calls)
    assert await poller.poll_once() == []
    assert fake.calls[asked:] == [["ip", "-details", "-statistics", "-json", "link", "show"]]
    assert poller.errors == {"can_s1": 'Device "can_s1" does not exist.'}
    fake.answers["can_s1"] = fixture("can_s1_bus_off.json")  # plugged back in
    changes = await poller.poll_once()
    assert [(c.bus, c.kind) for c in changes] == [("can_s1", "available")]
    assert not poller.errors and len(fake.calls) == asked + 2


async def test_poller_failures_reported_once() -> None:
    gone = CommandResult(1, b"", b'Device "can_s4" does not exist.\n')
    fake = FakeIp({"can_s4": gone})
    poller = BusHealthPoller(["can_s4"], runner=fake)
    (change,) = await poller.poll_once()
    assert change.kind == "unavailable" and 'Device "can_s4" does not exist.' in change.message
    assert await poller.poll_once() == []  # still gone: no repeat
    fake.answers["can_s4"] = TimeoutError()
    assert await poller.poll_once() == []
    assert "took longer" in poller.errors["can_s4"]
    fake.answers["can_s4"] = FileNotFoundError()
    await poller.poll_once()
    assert "iproute2" in poller.errors["can_s4"]


@pytest.mark.skipif(shutil.which("ip") is None, reason="iproute2 not installed")
async def test_real_ip_on_loopback_is_not_a_can_interface() -> None:
    poller = BusHealthPoller(["lo", "canwatch_no_such_bus"])
    changes = await poller.poll_once()
    assert {c.bus: c.kind for c in changes} == {
        "lo": "unavailable",
        "canwatch_no_such_bus": "unavailable",
    }
    assert poller.errors["lo"] == "lo is not a CAN interface"
    assert "does not exist" in poller.errors["canwatch_no_such_bus"]
    await poller.close()


def fake_ip_script(tmp_path: Path, body: str) -> str:
    script = tmp_path / "ip"
    script.write_text(f"#!{sys.executable}\n{body}\n")
    script.chmod(script.stat().st_mode | stat.S_IXUSR)
    return str(script)


async def test_real_subprocess_with_fixture(tmp_path: Path) -> None:
    ip = fake_ip_script(
        tmp_path,
        f"import sys; sys.stdout.write(open({str(FIXTURES / 'can_s1_bus_off.json')!r}).read())",
    )
    poller = BusHealthPoller(["can_s1"], ip=ip)
    (change,) = await poller.poll_once()
    assert change.kind == "state_changed" and change.severity == "critical"


async def test_hung_ip_is_killed_within_the_timeout(tmp_path: Path) -> None:
    ip = fake_ip_script(tmp_path, "import time; time.sleep(30)")
    poller = BusHealthPoller(["can0"], ip=ip, timeout=0.3)
    started = time.monotonic()
    (change,) = await poller.poll_once()
    assert time.monotonic() - started < 5.0
    assert change.kind == "unavailable" and "took longer than 0.3 s" in change.message


async def test_run_command_caps_output(tmp_path: Path) -> None:
    ip = fake_ip_script(tmp_path, "import sys; sys.stdout.write('x' * 100000)")
    with pytest.raises(IpLinkParseError):
        await run_command([ip], timeout=5.0, max_output=1000)
    result = await run_command([ip], timeout=5.0)
    assert result.returncode == 0 and len(result.stdout) == 100000


async def test_run_loop_polls_on_interval() -> None:
    import asyncio

    fake = FakeIp({"can0": fixture("can0_error_passive_gs_usb.json")})
    poller = BusHealthPoller(["can0"], runner=fake, interval=0.05)
    seen: list[str] = []
    task = asyncio.create_task(poller.run(lambda changes: seen.extend(c.kind for c in changes)))
    await asyncio.sleep(0.3)
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await task
    assert seen == ["state_changed"]  # reported once, not every poll
    assert 3 <= poller.polls <= 10


def test_bad_poller_arguments() -> None:
    with pytest.raises(ValueError):
        BusHealthPoller(["can0"], interval=0)
    assert BusHealthPoller(["can0", "can0", "can1"]).buses == ["can0", "can1"]


def test_fixtures_are_real_files() -> None:
    names = sorted(p.name for p in FIXTURES.glob("*.json"))
    assert len(names) >= 6
    assert all(os.path.getsize(FIXTURES / n) > 100 for n in names)


# ------------------------------------------------- one long-running ``ip -batch -``

#: a fake ``ip`` that logs each start (its argv) and, in batch mode, answers each input
#: line with ANSWER (the fixture's JSON on one line) unless told to hang; one-shot calls
#: print the fixture as ``ip`` does
FAKE_BATCH_IP = """
import json, os, sys, time
log, fixture, mode = os.environ["FAKE_IP_LOG"], os.environ["FAKE_IP_FIXTURE"], os.environ["FAKE_IP_MODE"]
with open(log, "a") as f:
    f.write(json.dumps({"pid": os.getpid(), "argv": sys.argv[1:]}) + "\\n")
text = open(fixture).read()
if "-batch" not in sys.argv:
    sys.stdout.write(text)
    sys.exit(0)
if mode == "no-batch":
    sys.stderr.write('Option "-batch" is unknown\\n')
    sys.exit(255)
for line in sys.stdin:
    if mode == "hang":
        time.sleep(60)
    sys.stdout.write(json.dumps(json.loads(text)) + "\\n")
    sys.stdout.flush()
"""


def fake_batch_ip(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, mode: str) -> tuple[str, Path]:
    log = tmp_path / "starts.jsonl"
    monkeypatch.setenv("FAKE_IP_LOG", str(log))
    monkeypatch.setenv("FAKE_IP_FIXTURE", str(FIXTURES / "can_s1_bus_off.json"))
    monkeypatch.setenv("FAKE_IP_MODE", mode)
    return fake_ip_script(tmp_path, FAKE_BATCH_IP), log


def starts(log: Path) -> list[dict[str, object]]:
    return [json.loads(line) for line in log.read_text().splitlines()]


def gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


async def test_one_batch_child_answers_every_poll(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    ip, log = fake_batch_ip(tmp_path, monkeypatch, "answer")
    poller = BusHealthPoller(["can_s1"], ip=ip)
    (change,) = await poller.poll_once()
    assert change.kind == "state_changed" and change.severity == "critical"
    for _ in range(4):
        assert await poller.poll_once() == []
    assert poller.latest["can_s1"].state is CanState.BUS_OFF
    (child,) = starts(log)  # one process for five polls, not five
    assert child["argv"] == [
        "-details", "-statistics", "-json", "-force", "-batch", "-",
    ]  # fmt: skip
    await poller.close()
    assert gone(int(str(child["pid"])))


async def test_an_ip_without_batch_mode_falls_back_to_one_call_a_poll(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    ip, log = fake_batch_ip(tmp_path, monkeypatch, "no-batch")
    poller = BusHealthPoller(["can_s1", "can_s2"], ip=ip)
    for _ in range(5):
        await poller.poll_once()
    assert poller.latest["can_s1"].state is CanState.BUS_OFF  # every poll read it
    assert poller.errors == {"can_s2": "can_s2 is not a CAN interface"}  # its own reason
    kinds = ["batch" if "-batch" in s["argv"] else "one-shot" for s in starts(log)]  # type: ignore[operator]
    # three batch children fail, then one-shot calls only; can_s2's own call once
    assert kinds.count("batch") == 3
    assert kinds.count("one-shot") == 5 + 1


async def test_a_hung_batch_child_is_killed_and_the_poll_still_reads(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    ip, log = fake_batch_ip(tmp_path, monkeypatch, "hang")
    poller = BusHealthPoller(["can_s1"], ip=ip, timeout=0.3)
    started = time.monotonic()
    (change,) = await poller.poll_once()
    assert time.monotonic() - started < 5.0
    assert change.kind == "state_changed"  # from the one-shot call
    batch, one_shot = starts(log)
    assert "-batch" in batch["argv"] and "-batch" not in one_shot["argv"]  # type: ignore[operator]
    assert gone(int(str(batch["pid"])))  # killed and reaped, not left behind


async def test_stopping_the_run_loop_stops_the_batch_child(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import asyncio

    ip, log = fake_batch_ip(tmp_path, monkeypatch, "answer")
    poller = BusHealthPoller(["can_s1"], ip=ip, interval=0.05)
    task = asyncio.create_task(poller.run(lambda changes: None))
    while poller.polls < 3:
        await asyncio.sleep(0.01)
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await task
    (child,) = starts(log)
    assert gone(int(str(child["pid"])))


@pytest.mark.skipif(shutil.which("ip") is None, reason="iproute2 not installed")
async def test_real_ip_batch_answers_each_command_with_one_flushed_line() -> None:
    # what the batch child rests on: iproute2 writes each command's JSON as one line
    # and flushes it while its stdin stays open
    from canwatch.sources.ip_batch import IpBatch

    batch = IpBatch(
        ["ip", "-details", "-statistics", "-json", "-force", "-batch", "-"], 5.0, 1 << 20
    )
    try:
        for _ in range(3):
            links = json.loads(await batch.ask("link show"))
            assert any(link.get("ifname") == "lo" for link in links)
        assert (batch.started, batch.answers) == (1, 3)
    finally:
        await batch.close()
