"""Matches cut from the heartbeat, their reports in analyze (text and JSON) and REST, and
the roster keys the root-cause hints read (``pdh_channel``, ``can_order``)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from canwatch.candump import format_line
from canwatch.match_report import match_reports
from canwatch.monitor.monitor import Monitor
from canwatch.monitor.roster import RosterError, parse_roster
from canwatch.pipeline import Pipeline
from canwatch.protocol import MatchReport
from canwatch.spec import load_spec
from tests import realtraffic as rt
from tests.test_api import replay_settings, replayed, serving

ROOT = Path(__file__).resolve().parents[1]


def run(frames: list) -> Monitor:  # type: ignore[type-arg]
    m = Monitor(load_spec())
    Pipeline(m).feed_all(frames)
    return m


def test_practice_runs_and_fms_matches_are_cut_by_the_heartbeat() -> None:
    phases = [
        rt.Phase(0.0),
        # practice run 1: auto, 1 s disabled gap, teleop (one run), then disabled
        rt.Phase(2.0, enabled=True, autonomous=True),
        rt.Phase(4.0),
        rt.Phase(5.0, enabled=True),
        rt.Phase(9.0),
        # practice run 2 after 6 s disabled
        rt.Phase(15.0, enabled=True),
        rt.Phase(17.0),
        # Q12: FMS data arrives, then auto and teleop
        rt.Phase(25.0, match_number=12),
        rt.Phase(27.0, enabled=True, autonomous=True, match_number=12, match_time=15),
        rt.Phase(30.0, enabled=True, match_number=12, match_time=135),
        rt.Phase(40.0, match_number=12),
        # Q13
        rt.Phase(45.0, match_number=13),
    ]
    m = run(rt.heartbeats(0.0, 50.0, phases=phases))
    reports = match_reports(m)
    assert [r["name"] for r in reports] == ["Practice 1", "Practice 2", "Q12", "Q13"]
    p1, p2, q12, q13 = reports
    assert p1["start"] == pytest.approx(2.0) and p1["end"] == pytest.approx(9.0)
    assert [x["mode"] for x in p1["modes"]] == ["autonomous", "disabled", "teleop", "disabled"]
    assert p2["start"] == pytest.approx(15.0) and p2["practice"]
    assert q12["match_number"] == 12 and q12["match_type"] == 2 and not q12["practice"]
    assert q12["start"] == pytest.approx(25.0) and q12["end"] < 45.0
    assert [x["mode"] for x in q12["modes"]] == ["disabled", "autonomous", "teleop", "disabled"]
    assert q13["live"] and not q12["live"]
    for r in reports:
        MatchReport.model_validate(r)  # the wire model holds every report
        assert r["verdict"] == f"{r['name']}: no problems"


def test_a_dropout_is_a_problem_of_its_match_only() -> None:
    phases = [
        rt.Phase(0.0, match_number=7),
        rt.Phase(1.0, enabled=True, match_number=7, match_time=100),
        rt.Phase(10.0, match_number=8),
        rt.Phase(11.0, enabled=True, match_number=8, match_time=100),
    ]
    frames = rt.merged(
        rt.heartbeats(0.0, 20.0, phases=phases),
        rt.spark(4, 0.0, 20.0, outages=[(13.0, 14.5)], setpoints=False),
    )
    q7, q8 = match_reports(run(frames))
    assert q7["verdict"] == "Q7: no problems"
    [problem] = q8["problems"]
    assert problem["kinds"] == ["device_offline"]
    # back without its has-reset flag rising: it kept power, so it lost CAN
    assert problem["text"] == "SPARK MAX/Flex #4 lost CAN for 1.5 s at T-100 s teleop"
    assert q8["verdict"] == f"Q8: 1 problem: {problem['text']}"
    assert q8["devices"][0]["outages"] == 1
    assert q8["devices"][0]["longest_outage_ms"] == pytest.approx(1500, abs=15)
    assert q8["hints"] == [
        "SPARK MAX/Flex #4: it came back without a reset, so it kept power: check its CAN "
        "wires and connectors"
    ]


def _log(tmp_path: Path) -> Path:
    phases = [
        rt.Phase(0.0, match_number=7),
        rt.Phase(1.0, enabled=True, match_number=7, match_time=100),
    ]
    frames = rt.merged(
        rt.heartbeats(0.0, 12.0, phases=phases),
        rt.pdh(1, 0.0, 12.0),
        rt.spark(4, 0.0, 12.0, outages=[(5.0, 6.5)], setpoints=False),
    )
    log = tmp_path / "robot.log"
    log.write_text("".join(format_line(f) for f in frames))
    return log


def test_analyze_prints_one_block_per_match_and_json_carries_matches(tmp_path: Path) -> None:
    log = _log(tmp_path)
    cli = [sys.executable, "-m", "canwatch.cli", "analyze", str(log)]
    text = subprocess.run(cli, capture_output=True, text=True, check=True, cwd=ROOT).stdout
    assert "Matches (1)" in text
    assert "  Q7: 1 problem: SPARK MAX/Flex #4 lost CAN for 1.5 s at T-100 s teleop" in text
    assert "min battery" in text
    out = subprocess.run(
        [*cli, "--format", "json"], capture_output=True, text=True, check=True, cwd=ROOT
    ).stdout
    report = json.loads(out)
    [q7] = report["matches"]
    assert q7["match_number"] == 7 and q7["replay_number"] == 0
    assert 9.0 < q7["min_voltage"] < 12.7  # the PDH's battery under load
    assert q7["min_voltage"] <= q7["battery_now"] < 12.8  # the log ends in Q7
    assert {"match_number", "match_type", "replay_number", "start", "end", "verdict"} <= set(q7)
    assert q7["problems"][0]["kinds"] == ["device_offline"]


def test_brownout_volts_flag(tmp_path: Path) -> None:
    log = _log(tmp_path)
    cli = [sys.executable, "-m", "canwatch.cli", "analyze", str(log), "--format", "json"]
    high = subprocess.run(
        [*cli, "--brownout-volts", "12.7,6.3"], capture_output=True, text=True, cwd=ROOT
    )
    assert high.returncode == 0, high.stderr
    kinds = [e["kind"] for e in json.loads(high.stdout)["events"]]
    assert "brownout" in kinds  # every reading is under 12.7 V
    bad = subprocess.run(
        [*cli, "--brownout-volts", "6,7"], capture_output=True, text=True, cwd=ROOT
    )
    assert bad.returncode == 2 and "CRIT <= WARN" in bad.stderr


async def test_rest_matches_equal_the_analyze_report(tmp_path: Path) -> None:
    from canwatch.api.app import create_app

    log = _log(tmp_path)
    m = Monitor(load_spec())
    from canwatch.sources.readers import open_log

    with open_log(log) as reader:
        Pipeline(m).feed_all(reader)
    expected = match_reports(m)
    app = create_app(replay_settings(tmp_path, log))
    async with serving(app) as client:
        await replayed(app)
        listed = (await client.get("/api/matches")).json()
        one = (await client.get("/api/matches/1")).json()
        missing = await client.get("/api/matches/99")
        spec = (await client.get("/openapi.json")).json()
    assert [r["verdict"] for r in listed] == [r["verdict"] for r in expected]
    assert one["match_id"] == 1 and one["verdict"] == expected[0]["verdict"]
    assert missing.status_code == 404
    assert "/api/matches" in spec["paths"] and "/api/matches/{match_id}" in spec["paths"]


def test_roster_pdh_channel_and_can_order() -> None:
    text = """
[[device]]
bus = "can0"
device_type = 2
manufacturer = 5
device_number = 3
name = "Shooter"
pdh_channel = 9
can_order = 2
"""
    [entry] = parse_roster(text).entries
    assert (entry.pdh_channel, entry.can_order) == (9, 2)
    with pytest.raises(RosterError, match=r"<roster>:8: .*pdh_channel .* 0-23, not 24"):
        parse_roster(text.replace("pdh_channel = 9", "pdh_channel = 24"))
    with pytest.raises(RosterError, match="can_order"):
        parse_roster(text.replace("can_order = 2", 'can_order = "2"'))
    with pytest.raises(RosterError, match="did you mean 'pdh_channel'"):
        parse_roster(text.replace("pdh_channel", "pdh_chanel"))


def test_wpilog_carries_health_events_with_their_match_and_final_story(tmp_path: Path) -> None:
    import importlib

    from canwatch.export import export_log
    from tests.test_export import read_wpilog
    from tests.test_health import Q7, pdh_frames, spark_frames

    def volts(t: float) -> float:
        return 6.0 if 10.0 <= t < 10.4 else 12.4

    def status1(t: float) -> dict[str, bool]:
        return {"warning_has_reset": t >= 14.8}

    frames = rt.merged(
        rt.heartbeats(0.0, 25.0, phases=Q7),
        pdh_frames(1, 25.0, volts=volts),
        spark_frames(12, 25.0, status1=status1, outages=[(14.0, 14.8)]),
    )
    log = tmp_path / "q7.log"
    log.write_text("".join(format_line(f) for f in frames))
    out = tmp_path / "q7.wpilog"
    export_log(log, "wpilog", out)
    _, entries = read_wpilog(importlib.import_module("wpiutil.log"), out)
    records = [json.loads(v) for _, v in entries["/canwatch/EventRecords"][2]]
    by_kind = {r["kind"]: r for r in records}
    assert [r["kind"] for r in records].count("brownout") == 1  # once, with its end
    assert by_kind["brownout"]["duration_ms"] == pytest.approx(400, abs=25)
    assert by_kind["brownout"]["match_name"] == "Q7"
    assert by_kind["device_offline"]["cause"] == "lost_power"  # told on its return
    assert by_kind["device_reset"]["match_id"] == 1
    times = [r["t"] for r in records]
    assert times == sorted(times)


async def test_rest_faults_lists_chips_in_plain_words(tmp_path: Path) -> None:
    from canwatch.api.app import create_app
    from tests.test_health import Q7, spark_frames

    def status1(t: float) -> dict[str, bool]:
        return {"sticky_fault_sensor": True, "warning_stall": t >= 5.0}

    frames = rt.merged(rt.heartbeats(0.0, 8.0, phases=Q7), spark_frames(8, 8.0, status1=status1))
    log = tmp_path / "faults.log"
    log.write_text("".join(format_line(f) for f in frames))
    app = create_app(replay_settings(tmp_path, log))
    async with serving(app) as client:
        await replayed(app)
        [spark] = (await client.get("/api/faults")).json()
    assert spark["key"] == "can0/2/5/8"
    assert [(c["words"], c["state"]) for c in spark["faults"]] == [
        ("Stall", "active"),
        ("Sensor fault", "sticky"),
    ]


async def test_the_live_heartbeat_carries_this_matchs_battery_minimum(tmp_path: Path) -> None:
    """The match bar's "min" comes from the server: /api/match and the snapshot's match carry
    the live match report's min_voltage; without a match it is null."""
    from canwatch.api.app import create_app

    log = _log(tmp_path)
    app = create_app(replay_settings(tmp_path, log))
    async with serving(app) as client:
        runtime = await replayed(app)
        [live] = [r for r in (await client.get("/api/matches")).json() if r["live"]]
        heartbeats = (await client.get("/api/match")).json()
        snapshot = runtime.snapshot(0).model_dump()
    assert live["min_voltage"] is not None and 9.0 < live["min_voltage"] < 12.7
    assert [h["match_min_voltage"] for h in heartbeats] == [live["min_voltage"]]
    assert [h["match_min_voltage"] for h in snapshot["match"]] == [live["min_voltage"]]
    m = run(rt.heartbeats(0.0, 2.0))  # disabled, no FMS match number: no match
    assert m.match_log.current_min_voltage is None


def test_devices_carry_the_rosters_pdh_channel() -> None:
    """The PDH detail names its channels from the roster: each device, heard or missing,
    carries its ``pdh_channel`` on the wire (null when the roster does not say)."""
    from canwatch.report import device_dict, missing_devices

    roster = parse_roster(
        "".join(
            f'[[device]]\nbus = "can0"\ndevice_type = 2\nmanufacturer = 5\n'
            f'device_number = {n}\nname = "{name}"\n{extra}\n'
            for n, name, extra in [
                (4, "Shooter", "pdh_channel = 9"),
                (5, "Climber", "pdh_channel = 23"),
                (6, "Intake", ""),
            ]
        )
    )
    m = Monitor(load_spec(), roster=roster)
    Pipeline(m).feed_all(rt.merged(rt.spark(4, 0.0, 2.0), rt.pdh(1, 0.0, 2.0)))
    heard = {d.device_number: device_dict(m, d)["pdh_channel"] for d in m.devices.values()}
    assert heard == {4: 9, 1: None}  # the PDH itself is not in the roster
    missing = {d["name"]: d["pdh_channel"] for d in missing_devices(m)}
    assert missing == {"Climber": 23, "Intake": None}
