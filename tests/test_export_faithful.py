"""Exports say what ``analyze`` says (issue 18): each export read back (DataLogReader for
wpilog, csv for csv) and compared with the analyze report of the same log; decoders
compose (every --dbc, folders, dialects) on every path; periodic values on log time."""

from __future__ import annotations

import csv
import itertools
import json
import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import pytest

from canwatch.cli import main
from canwatch.export import export_log
from canwatch.export_sinks import EVENT_COLUMNS, HEARTBEAT_COLUMNS, heartbeat_entry
from canwatch.sources.demo import write_demo_log

wpilog = pytest.importorskip("wpiutil.log")  # a required dependency: never skipped here

BALL_DBC = """VERSION ""

BS_:

BU_: team

BO_ 2315812864 ball_state: 4 team
 SG_ slot0 : 0|8@1+ (1,0) [0|4] "balls" Vector__XXX
"""

REDUX_DIALECT_DBC = """VERSION ""

BS_:

BU_: canandmag

BO_ 2265843648 position_output: 6 canandmag
 SG_ relative_position : 0|32@1- (0.00006103515625,0) [-2147483648|2147483647] "rot" Vector__XXX
 SG_ magnet_status : 32|2@1+ (1,0) [0|3] "" Vector__XXX
 SG_ absolute_position : 34|14@1+ (0.00006103515625,0) [0|16383] "rot" Vector__XXX

CM_ BO_ 2265843648 position_output "Position frame";
CM_ SG_ 2265843648 relative_position "32-bit signed relative position";
"""


def read_wpilog(path: Path) -> dict[str, tuple[str, str, list[tuple[int, Any]]]]:
    reader = wpilog.DataLogReader(str(path))
    assert reader.isValid()
    starts: dict[int, tuple[str, str]] = {}
    entries: dict[str, tuple[str, str, list[tuple[int, Any]]]] = {}
    getters = {"boolean": "getBoolean", "int64": "getInteger", "double": "getDouble",
               "string": "getString"}  # fmt: skip
    for record in reader:
        if record.isStart():
            data = record.getStartData()
            starts[data.entry] = (data.name, data.type)
            entries[data.name] = (data.type, data.metadata, [])
        elif not record.isControl():
            name, kind = starts[record.getEntry()]
            entries[name][2].append((record.getTimestamp(), getattr(record, getters[kind])()))
    return entries


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def analyze_json(log: Path, capsys: pytest.CaptureFixture[str], *args: str) -> dict[str, Any]:
    assert main(["analyze", str(log), "--format", "json", *args]) == 0
    report: dict[str, Any] = json.loads(capsys.readouterr().out)
    return report


def csv_text(value: Any) -> str:
    if isinstance(value, bool):
        return str(int(value))
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


@pytest.fixture(scope="module")
def demo_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("demo") / "demo.log"
    write_demo_log(path, 30.0, seed=3)
    return path


def test_wpilog_and_csv_say_what_analyze_says(
    demo_log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    report = analyze_json(demo_log, capsys)
    start = report["start"]
    wp = tmp_path / "demo.wpilog"
    export_log(demo_log, "wpilog", wp)
    entries = read_wpilog(wp)
    hb_csv = tmp_path / "demo.csv"
    export_log(demo_log, "csv", hb_csv)

    # heartbeat: every sample field, CSV row for row; wpilog entry by entry (on change)
    samples = report["heartbeat"]["samples"]
    assert samples
    rows = read_csv(hb_csv)
    assert len(rows) == len(samples)
    for row, sample in zip(rows, samples, strict=True):
        assert set(sample) <= set(row)
        for field, value in sample.items():
            if field == "t":
                assert float(row["t"]) == pytest.approx(value, abs=1e-6)
            else:
                assert row[field] == csv_text(value), field
    by_bus: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for s in samples:
        by_bus[s["bus"]].append(s)
    for bus, bus_samples in by_bus.items():
        for field in bus_samples[0]:
            if field in ("t", "bus"):
                continue
            changes: list[tuple[int, Any]] = []
            for s in bus_samples:
                value = "" if s[field] is None else s[field]
                if not changes or changes[-1][1] != value:
                    changes.append((max(1, round((s["t"] - start) * 1e6)), value))
            got = entries[f"/CAN/{bus}/Heartbeat/{heartbeat_entry(field)}"][2]
            assert got == changes, field
    for field in ("year", "month", "day", "hour", "minute", "second", "time_utc"):
        assert heartbeat_entry(field) in {n.rsplit("/", 1)[-1] for n in entries}

    # events: the report's list, field for field, in the wpilog and the events CSV
    want = [{k: v for k, v in e.items() if k != "seq"} for e in report["events"]]
    got_records = [json.loads(v) for _, v in entries["/canwatch/EventRecords"][2]]
    extra = ("device_key", "device_label", "match_id", "match_name")
    assert [{k: v for k, v in g.items() if k not in extra} for g in got_records] == want
    # the match each event happened in, named as the report's matches[] name it
    names = {m["match_id"]: m["name"] for m in report["matches"]}
    assert all(names[g["match_id"]] == g["match_name"] for g in got_records if g["match_id"])
    assert all(g["match"] is not None for g in got_records if g["bus"] in by_bus)
    event_rows = read_csv(tmp_path / "demo_events.csv")
    assert list(event_rows[0]) == list(EVENT_COLUMNS)
    assert [(r["kind"], r["bus"], r["message"], r["device"]) for r in event_rows] == [
        (e["kind"], e["bus"], e["message"], _key(e["device"])) for e in want
    ]
    for r, e in zip(event_rows, want, strict=True):
        match = e["match"] or {}
        assert r["mode"] == match.get("mode", "")
        assert r["match_time"] == csv_text(match.get("match_time"))

    # signals: the last value of every decoded signal equals the report's latest
    signal_rows = read_csv(tmp_path / "demo_signals.csv")
    last_csv = {(r["device"], r["frame"], r["signal"]): r for r in signal_rows}
    compared = 0
    for device in report["devices"]:
        for api in device["apis"]:
            if (device["device_type"], api["api_id"]) == (1, 0x061):
                continue  # the heartbeat: its fields are the heartbeat entries above
            for name, value in api["signals"].items():
                found = [k for k in last_csv if k[0] == device["key"] and k[2] == name]
                assert found, (device["key"], name)
                (k,) = [k for k in found if _same(last_csv[k]["value"], value)] or found[:1]
                assert _same(last_csv[k]["value"], value), (k, value)
                assert last_csv[k]["unit"] == api["units"].get(name, "")
                entry = [n for n in entries if n.endswith(f"/{k[1]}/{name}") and
                         f"/CAN/{device['bus']}/Devices/" in n]  # fmt: skip
                assert entry, (device["key"], name)
                compared += 1
    assert compared > 20

    # devices, keyed by bus/type/manufacturer/number: final frame counts and labels
    for device in report["devices"]:
        path = (
            f"/CAN/{device['bus']}/Devices/{device['device_type']}/{device['manufacturer']}/"
            f"{device['device_number']}"
        )
        assert entries[path + "/Frames"][2][-1][1] == device["frames"]
        assert entries[path + "/Label"][0] == "string"


def _key(device: dict[str, Any] | None) -> str:
    if device is None:
        return ""
    return f"{device['bus']}/{device['device_type']}/{device['manufacturer']}/{device['device_number']}"


def _same(text: str, value: Any) -> bool:
    if isinstance(value, bool):
        return text == str(int(value))
    if isinstance(value, float | int):
        try:
            return math.isclose(float(text), float(value), rel_tol=1e-6, abs_tol=1e-6)
        except ValueError:
            return False
    return text == str(value)


def test_periodic_values_are_sampled_on_log_time(tmp_path: Path) -> None:
    # issue 18 repro: on a 1 frame/s log the first sample appeared at 985 s
    log = tmp_path / "slow.log"
    log.write_text(
        "".join(
            f"({1_700_000_000 + n}.000000) can0 0205B803#{n % 256:02X}00000000000000\n"
            for n in range(1100)
        )
    )
    out = tmp_path / "slow.wpilog"
    export_log(log, "wpilog", out)
    entries = read_wpilog(out)
    frames = next(e for n, e in entries.items() if n.endswith("/Frames"))[2]
    assert frames[0] == (100_000, 1)  # 0.1 s of log time: the first frame counted
    assert frames[1] == (1_100_000, 2)
    times = [t for t, _ in frames]
    assert all(b - a < 1_100_000 for a, b in itertools.pairwise(times))
    util = entries["/CAN/can0/Utilization"][2]
    assert util[0][0] == 100_000
    periodic = read_csv(export_dir_csv(log, tmp_path) / "slow_periodic.csv")
    first = next(r for r in periodic if r["name"] == "Frames")
    assert (float(first["t"]), first["value"]) == (1_700_000_000.1, "1")


def export_dir_csv(log: Path, tmp_path: Path) -> Path:
    out = tmp_path / "csv"
    out.mkdir(exist_ok=True)
    export_log(log, "csv", out / "slow.csv")
    return out


def ball_log(path: Path) -> Path:
    path.write_text(
        "".join(
            f"({1_700_000_000 + n * 0.02:.6f}) can0 0A088003#0{n % 5}000303\n" for n in range(100)
        )
    )
    return path


def test_dbc_reaches_signals_csv_and_every_export(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # issue 18 repro: --dbc reached the JSON report's last values only
    dbc = tmp_path / "ball.dbc"
    dbc.write_text(BALL_DBC)
    log = ball_log(tmp_path / "ball.log")
    signals = tmp_path / "signals.csv"
    report = analyze_json(log, capsys, "--dbc", str(dbc), "--signals", str(signals))
    (device,) = report["devices"]
    assert device["apis"][0]["signals"] == {"slot0": 4}
    assert device["apis"][0]["units"] == {"slot0": "balls"}
    rows = read_csv(signals)
    assert [int(r["value"]) for r in rows] == [n % 5 for n in range(100)]
    assert {(r["frame"], r["signal"], r["unit"]) for r in rows} == {
        ("ball_state", "slot0", "balls")
    }
    assert (
        main(["export", str(log), "--to", "wpilog", str(tmp_path / "b.wpilog"), "--dbc", str(dbc)])
        == 0
    )
    entries = read_wpilog(tmp_path / "b.wpilog")
    (name,) = [n for n in entries if n.endswith("/ball_state/slot0")]
    kind, metadata, values = entries[name]
    assert kind == "double" and json.loads(metadata) == {"unit": "balls"} and len(values) == 100
    assert (
        main(["export", str(log), "--to", "csv", str(tmp_path / "b.csv"), "--dbc", str(dbc)]) == 0
    )
    assert len(read_csv(tmp_path / "b_signals.csv")) == 100


def test_many_dbcs_and_folders_are_one_set(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # issue 18: a second --dbc silently replaced the first
    (tmp_path / "vendor").mkdir()
    (tmp_path / "vendor" / "ball.dbc").write_text(BALL_DBC)
    mag = tmp_path / "canandmag.dbc"
    mag.write_text(REDUX_DIALECT_DBC)
    log = ball_log(tmp_path / "mix.log")
    with log.open("a") as f:
        f.write("(1700000003.000000) can0 070E07C5#0040000000C0\n")
    report = analyze_json(log, capsys, "--dbc", str(tmp_path / "vendor"), "--dbc", str(mag))
    signals = {d["key"]: d["apis"][0]["signals"] for d in report["devices"]}
    assert signals["can0/10/8/3"] == {"slot0": 4}
    mag_signals = signals["can0/7/14/5"]
    assert mag_signals["relative_position"] == pytest.approx(0x4000 / 16384)
    assert mag_signals["absolute_position"] == pytest.approx(((0xC000 >> 2) & 0x3FFF) / 16384)


def test_redux_dialect_reads_with_one_line_warning(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # issue 18: Redux's `CM_ BO_ <id> <name> "..."` lines were refused (exit 2)
    mag = tmp_path / "canandmag.dbc"
    mag.write_text(REDUX_DIALECT_DBC)
    log = tmp_path / "mag.log"
    # relative 16384 (1 rot), magnet 0, absolute 8192 (0.5 rot): bits 34.. of d4-d5
    payload = (16384).to_bytes(4, "little") + (8192 << 2).to_bytes(2, "little")
    log.write_text(f"(1700000000.000000) can0 070E07C5#{payload.hex()}\n")
    assert main(["analyze", str(log), "--format", "json", "--dbc", str(mag)]) == 0
    out, err = capsys.readouterr()
    warnings = [line for line in err.splitlines() if "warning" in line]
    assert len(warnings) == 1 and "Redux" in warnings[0] and "1 'CM_ BO_" in warnings[0]
    (device,) = json.loads(out)["devices"]
    assert device["apis"][0]["signals"]["relative_position"] == pytest.approx(1.0)
    assert device["apis"][0]["signals"]["absolute_position"] == pytest.approx(0.5)
    assert device["apis"][0]["units"]["relative_position"] == "rot"


def test_a_message_defined_twice_names_both_files(tmp_path: Path) -> None:
    a = tmp_path / "a.dbc"
    b = tmp_path / "b.dbc"
    a.write_text(BALL_DBC)
    b.write_text(BALL_DBC.replace("ball_state", "balls_again"))
    log = ball_log(tmp_path / "x.log")
    import subprocess
    import sys

    result = subprocess.run(
        [sys.executable, "-m", "canwatch.cli", "analyze", str(log), "--dbc", str(a), "--dbc", str(b)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert result.returncode == 2
    (line,) = result.stderr.strip().splitlines()
    assert "0x0A088000 is defined twice" in line
    assert f"{a}:7" in line and f"{b}:7" in line


def test_dbc_syntax_error_names_file_line_and_column(tmp_path: Path) -> None:
    from canwatch.decode.dbc import DbcError, load_dbcs

    bad = tmp_path / "bad.dbc"
    bad.write_text(BALL_DBC + ' SG_ slot1 : 8|8@1+ (1,0) [0|4] ""  Vector__XXX junk\n')
    with pytest.raises(DbcError, match=r"bad\.dbc:9:49: invalid syntax near 'junk'"):
        load_dbcs([bad])


def test_canwatch_dbc_env_takes_a_comma_list(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from canwatch.config import Settings

    monkeypatch.setenv("CANWATCH_DBC", f"{tmp_path / 'a.dbc'},{tmp_path / 'dir'}")
    assert Settings().dbc == [tmp_path / "a.dbc", tmp_path / "dir"]
    monkeypatch.setenv("CANWATCH_DBC", str(tmp_path / "one.dbc"))
    assert Settings().dbc == [tmp_path / "one.dbc"]


def test_heartbeat_columns_are_the_report_fields() -> None:
    from canwatch.decode.heartbeat import decode_heartbeat
    from canwatch.monitor.match import sample_dict
    from canwatch.spec import load_spec

    hb = decode_heartbeat(bytes.fromhex("b84e0ebc000000ff"), load_spec().heartbeat_layouts[0])
    assert set(sample_dict(1_700_000_000.0, "can0", hb)) <= set(HEARTBEAT_COLUMNS)


def test_rest_and_websocket_decode_with_the_same_set(tmp_path: Path) -> None:
    # the live device objects (what /api/devices and the WebSocket send) use the same
    # decoders as analyze: two DBC files, one set
    from canwatch.config import Settings
    from canwatch.monitor.factory import build_monitor
    from canwatch.pipeline import Pipeline
    from canwatch.report import device_dict
    from canwatch.sources.readers import open_log

    ball = tmp_path / "ball.dbc"
    ball.write_text(BALL_DBC)
    mag = tmp_path / "canandmag.dbc"
    mag.write_text(REDUX_DIALECT_DBC)
    log = ball_log(tmp_path / "live.log")
    with log.open("a") as f:
        f.write("(1700000003.000000) can0 070E07C5#0040000000C0\n")
    monitor = build_monitor(Settings(dbc=[ball, mag]))
    Pipeline(monitor).feed_all(open_log(log))
    live = {key: device_dict(monitor, d, live=True) for key, d in monitor.devices.items()}
    assert live["can0/10/8/3"]["apis"][0]["signals"] == {"slot0": 4}
    assert live["can0/7/14/5"]["apis"][0]["signals"]["relative_position"] == pytest.approx(1.0)
