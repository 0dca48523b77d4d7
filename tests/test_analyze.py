"""`canwatch analyze` end to end on logs written here, checked against our own counts."""

from __future__ import annotations

import itertools
import json
import statistics
import subprocess
import sys
from pathlib import Path

import pytest

from canwatch.cli import main
from tests.scenario import HEARTBEAT, frc_id, heartbeat_payload

CANWATCH = [sys.executable, "-m", "canwatch.cli"]


def write_log(path: Path) -> dict[str, object]:
    """A 3 s log on two buses with a mode change, two devices, junk lines, error frames.

    Returns the numbers the report must show, counted while writing."""
    lines: list[str] = []
    spark = frc_id(2, 5, 0x2E0, 12)
    pdh = frc_id(8, 5, 0x064, 1)
    hb_payloads: list[bytes] = []
    for n in range(150):  # heartbeat every 20 ms on can_s0, disabled -> auto at 1.0 s
        t = 1000.0 + n * 0.020
        data = heartbeat_payload(
            enabled=t >= 1001.0, autonomous=t >= 1001.0, match_time=15 if t >= 1001.0 else 255
        )
        hb_payloads.append(data)
        lines.append(f"({t:.6f}) can_s0 {HEARTBEAT:08X}#{data.hex().upper()}")
    for n in range(300):  # SPARK status 0 every 10 ms
        lines.append(f"({1000.0 + n * 0.010:.6f}) can_s0 {spark:08X}#0102030405060708")
    for n in range(60):  # PDH on the second bus every 50 ms
        lines.append(f"({1000.005 + n * 0.050:.6f}) can_s1 {pdh:08X}#00112233")
    lines.append("(1001.500000) can_s1 20000080#0000000000000000")  # bus error class
    lines.append("(1001.600000) can_s1 20000040#0000000000000000")  # bus-off class
    lines.append("(1002.000000) can_s1 123#DEAD")  # standard 11-bit id
    lines.sort(key=lambda line: float(line[1 : line.index(")")]))
    junk = ["garbage line", "(1001.0) can_s0 XYZ#00", "(1001.1) can_s0 123#0"]
    # junk goes in at known line numbers (1-based): after lines 10, 20, 30
    for k, bad in enumerate(junk):
        lines.insert(10 * (k + 1) + k, bad)
    path.write_text("\n".join(lines) + "\n")
    changes = 1 + sum(1 for a, b in itertools.pairwise(hb_payloads) if a != b)
    return {
        "frames": 150 + 300 + 60 + 3,
        "error_frames": 2,
        "bad_lines": 3,
        "bad_line_numbers": [11, 22, 33],
        "samples": changes + 1,  # every change, plus the last heartbeat
    }


def run_json(path: Path, *extra: str) -> tuple[dict[str, object], str]:
    proc = subprocess.run(
        [*CANWATCH, "analyze", str(path), "--format", "json", *extra],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    return json.loads(proc.stdout), proc.stderr


def test_analyze_json_report(tmp_path: Path) -> None:
    log = tmp_path / "robot.log"
    expected = write_log(log)
    report, stderr = run_json(log)
    assert report["frames"] == expected["frames"]
    assert report["error_frames"] == expected["error_frames"]
    assert report["bad_lines"] == expected["bad_lines"]
    for line_no in expected["bad_line_numbers"]:  # type: ignore[attr-defined]
        assert f"robot.log:{line_no}:" in stderr
    assert report["start"] == pytest.approx(1000.0) and report["end"] == pytest.approx(1002.99)
    buses = {b["name"]: b for b in report["buses"]}  # type: ignore[attr-defined]
    assert buses["can_s0"]["frames"] == 450 and buses["can_s1"]["frames"] == 63
    assert buses["can_s1"]["error_frames"] == 2
    devices = {
        (d["bus"], d["device_type"], d["manufacturer"], d["device_number"]): d
        for d in report["devices"]
    }  # type: ignore[attr-defined]
    # the controller's heartbeat is its own traffic to every device, not a device
    assert set(devices) == {("can_s0", 2, 5, 12), ("can_s1", 8, 5, 1)}
    other = {(o["bus"], o["arbitration_id"]): o for o in report["other_traffic"]}  # type: ignore[attr-defined]
    assert other[("can_s0", HEARTBEAT)]["kind"] == "broadcast"
    assert other[("can_s0", HEARTBEAT)]["frames"] == 150
    assert other[("can_s1", 0x123)]["kind"] == "standard"
    spark = devices[("can_s0", 2, 5, 12)]
    assert spark["frames"] == 300 and spark["manufacturer_name"] == "REV Robotics"
    assert spark["label"] == "SPARK MAX/Flex #12" and spark["status"] == "online"
    assert spark["device_type_name"] == "Motor Controller"
    assert spark["first_seen"] == pytest.approx(1000.0) and spark["last_seen"] == pytest.approx(
        1002.99
    )
    (api,) = spark["apis"]
    assert (api["api_id"], api["api_class"], api["api_index"], api["frames"]) == (0x2E0, 46, 0, 300)
    assert api["period_ms"] == pytest.approx(10.0, abs=1e-3)
    pdh = devices[("can_s1", 8, 5, 1)]
    assert pdh["apis"][0]["period_ms"] == pytest.approx(50.0, abs=1e-3)
    hb = report["heartbeat"]
    assert hb["frames"] == 150 and hb["period_ms"] == pytest.approx(20.0, abs=1e-3)  # type: ignore[index]
    samples = hb["samples"]  # type: ignore[index]
    assert len(samples) == expected["samples"]
    first_auto = next(s for s in samples if s["mode"] == "autonomous")
    assert first_auto["t"] == pytest.approx(1001.0) and first_auto["match_number"] == 42
    assert first_auto["tournament_type"] == 2 and first_auto["red_alliance"] is True
    assert (first_auto["year"], first_auto["month"], first_auto["day"]) == (62, 2, 14)
    assert samples[0]["mode"] == "disabled" and samples[-1]["t"] == pytest.approx(1002.98)
    kinds = [e["kind"] for e in report["events"]]  # type: ignore[attr-defined]
    assert kinds.count("mode_change") == 1 and "bus_error" in kinds and "bus_off" in kinds
    assert [e["t"] for e in report["events"]] == sorted(e["t"] for e in report["events"])  # type: ignore[attr-defined]


def test_analyze_text_report(tmp_path: Path) -> None:
    log = tmp_path / "robot.log"
    write_log(log)
    proc = subprocess.run(
        [*CANWATCH, "analyze", str(log), "--format", "text"],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    assert "513 frames" in proc.stdout
    assert "SPARK MAX/Flex #12" in proc.stdout and "PDH #1" in proc.stdout
    assert "mode_change" in proc.stdout


def test_unreadable_file_is_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["analyze", str(tmp_path / "missing.log")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("canwatch: error:") and "missing.log" in err[0]
    (tmp_path / "x.weird").write_text("hello")
    assert main(["analyze", str(tmp_path / "x.weird")]) == 2


def test_bad_options_exit_2(tmp_path: Path) -> None:
    proc = subprocess.run(
        [*CANWATCH, "analyze", "x.log", "--offline-after", "-1"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2 and "must be > 0" in proc.stderr


def test_demo_log_analyzes(tmp_path: Path) -> None:
    log = tmp_path / "demo.log"
    assert main(["demo", "--write", str(log), "--duration", "30"]) == 0
    report, _ = run_json(log)
    frames_in_file = sum(1 for line in log.read_text().splitlines() if line.strip())
    assert report["frames"] == frames_in_file and report["bad_lines"] == 0
    buses = {b["name"] for b in report["buses"]}  # type: ignore[attr-defined]
    assert {"can_s0", "can_s1"} <= buses
    period = report["heartbeat"]["period_ms"]  # type: ignore[index]
    assert period == pytest.approx(20.0, abs=0.5)
    modes = [s["mode"] for s in report["heartbeat"]["samples"]]  # type: ignore[index]
    assert "autonomous" in modes
    spark_periods = [
        a["period_ms"]
        for d in report["devices"]
        for a in d["apis"]  # type: ignore[attr-defined]
        if d["manufacturer"] == 5 and d["device_type"] == 2 and a["api_id"] == 0x2E0
    ]
    assert spark_periods and statistics.median(spark_periods) == pytest.approx(10.0, abs=0.5)


def test_export_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = tmp_path / "robot.log"
    write_log(log)
    out = tmp_path / "robot.asc"
    assert main(["export", str(log), "--to", "asc", str(out)]) == 0
    assert out.stat().st_size > 0
    assert main(["export", str(log), "--to", "asc", str(out)]) == 2  # exists: not replaced
    assert "canwatch: error:" in capsys.readouterr().err
    report, _ = run_json(out)
    # every frame survives; ASC keeps channel numbers only, so the buses come back as can0/can1
    assert (report["frames"], report["error_frames"]) == (513, 2)
    assert [b["name"] for b in report["buses"]] == ["can0", "can1"]  # type: ignore[attr-defined]


def test_signals_and_model_in_the_report(tmp_path: Path) -> None:
    # the real PDP frame from the facts file: 12.8 V, 20.9 C
    lines = [f"({1000 + n * 0.025:.6f}) can0 08041480#0000000000FFB056" for n in range(40)]
    log = tmp_path / "pdp.log"
    log.write_text("\n".join(lines) + "\n")
    report, _ = run_json(log)
    (pdp,) = report["devices"]  # type: ignore[misc]
    assert pdp["model"] == "PDP"
    (api,) = pdp["apis"]
    assert api["api_id"] == 0x052
    assert api["signals"]["voltage"] == pytest.approx(0xB0 * 0.05 + 4.0)  # 12.8
    assert api["signals"]["temperature"] == pytest.approx(0x56 * 1.0325 - 67.856, abs=1e-3)
    assert api["units"]["voltage"] == "V"


def test_spec_dir_adds_a_team_device(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    specs = tmp_path / "specs"
    specs.mkdir()
    frame = {
        "name": "status", "api_class": 1, "api_index": 0, "length": 2, "period_ms": 20,
        "enabled_by_default": True, "periodic": True,
        "signals": [{"name": "arm_angle", "start": 0, "length": 16, "byte_order": "little_endian",
                     "type": "uint", "scale": 0.1, "offset": 0, "unit": "deg"}],
    }  # fmt: skip
    doc = {"source": "team 9999", "revision": "1", "device_type": 10, "manufacturer": 8,
           "model": "Arm sensor", "frames": [frame]}  # fmt: skip
    (specs / "arm.json").write_text(json.dumps(doc))
    arb = frc_id(10, 8, 0x010, 3)
    # 0x0384 = 900 -> 90.0 deg, little-endian: d[0] = 0x84, d[1] = 0x03
    log = tmp_path / "team.log"
    log.write_text("".join(f"({n * 0.02:.6f}) can0 {arb:08X}#8403\n" for n in range(10)))
    report, _ = run_json(log, "--spec-dir", str(specs))
    (api,) = report["devices"][0]["apis"]  # type: ignore[index]
    assert api["signals"] == {"arm_angle": pytest.approx(90.0)} and api["units"] == {
        "arm_angle": "deg"
    }
    frame["signals"][0]["length"] = 99  # type: ignore[index]
    (specs / "arm.json").write_text(json.dumps(doc))
    assert main(["analyze", str(log), "--spec-dir", str(specs)]) == 2
    err = capsys.readouterr().err
    assert "arm.json" in err and "signals[0].length" in err


def test_signals_csv_and_top_talkers(tmp_path: Path) -> None:
    pdp = "08041480#0000000000FFB056"  # 12.8 V
    spark = f"{frc_id(2, 5, 0x2E0, 12):08X}#5555555555555555"
    lines = []
    for n in range(40):
        lines.append(f"({1000 + n * 0.025:.6f}) can0 {pdp}")
        lines.append(f"({1000.001 + n * 0.025:.6f}) can0 {spark}")
        lines.append(f"({1000.002 + n * 0.025:.6f}) can0 {spark}")
    log = tmp_path / "mix.log"
    log.write_text("\n".join(lines) + "\n")
    out = tmp_path / "signals.csv"
    report, _ = run_json(log, "--signals", str(out))
    rows = out.read_text().splitlines()
    assert rows[0] == "t,bus,device,label,frame,signal,value,unit"
    voltage = [r for r in rows[1:] if ",voltage," in r and r.split(",")[3].startswith("PDP")]
    assert len(voltage) == 1 and voltage[0].endswith(",12.8,V")  # one row per change
    assert voltage[0].split(",")[2] == "can0/8/4/0"  # the device's key
    shares = {d["device_type"]: d["load_share"] for d in report["devices"]}  # type: ignore[attr-defined]
    # two identical-size 8-byte frames of the SPARK per PDP frame; sizes differ only in
    # their stuff bits, so the SPARK carries about 2/3 of the bits
    assert shares[2] + shares[8] == pytest.approx(1.0)
    assert 0.6 < shares[2] < 0.72
