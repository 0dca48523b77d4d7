"""``export_log``: candump / ASC / BLF round trips, heartbeat and signal CSV, wpilog."""

from __future__ import annotations

import csv
import gzip
import importlib
import json
from collections import defaultdict
from pathlib import Path
from typing import Any

import pytest

from canwatch.candump import format_line
from canwatch.decode.signals import load_frame_specs
from canwatch.export import (
    HEARTBEAT_COLUMNS,
    SIGNAL_COLUMNS,
    ExportError,
    default_output,
    export_log,
)
from canwatch.frame import Frame
from canwatch.monitor.monitor import Monitor
from canwatch.pipeline import Pipeline
from canwatch.sources.readers import open_log
from canwatch.spec import load_spec
from tests.scenario import HEARTBEAT, frc_id, heartbeat_payload, merged, periodic


@pytest.fixture
def wpilog() -> Any:
    """wpiutil.log; only the wpilog tests need robotpy-wpiutil."""
    # robotpy-wpiutil is a required dependency: a broken install fails, never skips
    return importlib.import_module("wpiutil.log")


T0 = 1_773_500_000.0  # 2026-03-14, an epoch log like candump -L writes
SPARK = frc_id(2, 5, 0x2E0, 12)  # REV SPARK 12, status (fw 25+)
PDP_STATUS_1 = frc_id(8, 4, 0x050, 0)  # CTRE PDP 0, status 1 (channel currents)


def pdp_payload(amps: float) -> bytes:
    spec = load_frame_specs().frame_for_id(PDP_STATUS_1)
    assert spec is not None and spec.name == "status_1"
    return spec.encode({"channel_0_current": amps})


def robot_frames() -> list[Frame]:
    """3 s of a robot: disabled, then teleop at 1.0 s; SPARK 12 silent 1.0-1.8 s;
    PDP channel 0 draws 12.5 A from 2.0 s; an error frame on can1."""
    frames = merged(
        periodic(HEARTBEAT, 0.0, 1.0, 0.020, heartbeat_payload(enabled=False)),
        periodic(HEARTBEAT, 1.0, 3.0, 0.020, heartbeat_payload(enabled=True, match_time=90)),
        periodic(SPARK, 0.0, 1.0, 0.010) + periodic(SPARK, 1.8, 3.0, 0.010),
        periodic(PDP_STATUS_1, 0.0, 2.0, 0.025, pdp_payload(0.0))
        + periodic(PDP_STATUS_1, 2.0, 3.0, 0.025, pdp_payload(12.5)),
        periodic(frc_id(8, 5, 0x060, 1), 0.005, 3.0, 0.020, bytes(8), bus="can1"),
        [Frame(2.2, "can1", 0x80, bytes(8), is_error=True)],
        [Frame(2.5, "can0", 0x123, b"\x01\x02", is_extended=False)],
    )
    for f in frames:
        f.timestamp = round(f.timestamp + T0, 6)
    return frames


@pytest.fixture
def robot_log(tmp_path: Path) -> Path:
    path = tmp_path / "robot.log"
    path.write_text("".join(format_line(f) for f in robot_frames()))
    return path


def analyzed(path: Path) -> Monitor:
    monitor = Monitor(load_spec())
    Pipeline(monitor).feed_all(open_log(path))
    return monitor


def key(f: Frame) -> tuple[Any, ...]:
    return (f.bus, f.arbitration_id, f.data, f.is_extended, f.is_error, f.is_remote)


# ------------------------------------------------------------------ frame formats


def test_candump_round_trip_keeps_everything(robot_log: Path, tmp_path: Path) -> None:
    out = tmp_path / "copy.log"
    stats = export_log(robot_log, "log", out)
    assert stats.outputs == [out] and stats.frames == stats.written == len(robot_frames())
    again = list(open_log(out))
    assert [key(f) for f in again] == [key(f) for f in robot_frames()]
    assert [f.timestamp for f in again] == [f.timestamp for f in robot_frames()]


@pytest.mark.parametrize("fmt", ["asc", "blf"])
def test_vector_formats_round_trip(robot_log: Path, tmp_path: Path, fmt: str) -> None:
    out = tmp_path / f"robot.{fmt}"
    stats = export_log(robot_log, fmt, out)  # type: ignore[arg-type]
    assert stats.channels == {"can0": 0, "can1": 1}
    original = robot_frames()
    again = list(open_log(out))
    assert len(again) == len(original) == stats.written
    data_frames = [f for f in original if not f.is_error]
    back = [f for f in again if not f.is_error]
    assert [key(f) for f in back] == [key(f) for f in data_frames]  # bus names survive
    assert sum(f.is_error for f in again) == 1
    for a, b in zip(back, data_frames, strict=True):
        assert a.timestamp == pytest.approx(b.timestamp, abs=2e-3)


def test_bus_names_without_a_number_get_free_channels(tmp_path: Path) -> None:
    src = tmp_path / "sc.log"
    frames = [Frame(T0 + i * 0.01, bus, 0x01011840, bytes(8)) for i, bus in
              enumerate(["can_s0", "can1", "can_s3", "can_s0"])]  # fmt: skip
    src.write_text("".join(format_line(f) for f in frames))
    stats = export_log(src, "blf", tmp_path / "sc.blf")
    assert stats.channels == {"can_s0": 0, "can1": 1, "can_s3": 2}


# --------------------------------------------------------------------------- csv


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def test_csv_heartbeat_samples_and_decoded_signals(robot_log: Path, tmp_path: Path) -> None:
    out = tmp_path / "robot.csv"
    stats = export_log(robot_log, "csv", out)
    signals_path = tmp_path / "robot_signals.csv"
    assert set(stats.outputs) == {
        out,
        signals_path,
        tmp_path / "robot_events.csv",
        tmp_path / "robot_periodic.csv",
    }
    rows = read_csv(out)
    assert list(rows[0]) == list(HEARTBEAT_COLUMNS)
    monitor = analyzed(robot_log)
    assert len(rows) == len(monitor.matches["can0"].final_samples()) == stats.heartbeat_samples
    assert rows[0]["mode"] == "disabled" and rows[0]["enabled"] == "0"
    assert float(rows[0]["t"]) == pytest.approx(T0)
    teleop = next(r for r in rows if r["mode"] == "teleop")
    assert float(teleop["t"]) == pytest.approx(T0 + 1.0)
    assert (teleop["enabled"], teleop["watchdog"], teleop["match_time"]) == ("1", "1", "90")
    assert (teleop["match_number"], teleop["time_utc"]) == ("42", "2026-03-14T15:30:00Z")
    assert stats.events == len(monitor.events.events)

    sig = read_csv(signals_path)
    assert list(sig[0]) == list(SIGNAL_COLUMNS)
    ch0 = [r for r in sig if r["signal"] == "channel_0_current" and r["bus"] == "can0"]
    assert [(float(r["value"]), r["unit"]) for r in ch0] == [(0.0, "A"), (12.5, "A")]
    assert float(ch0[1]["t"]) == pytest.approx(T0 + 2.0)
    assert ch0[0]["device"] == "can0/8/4/0" and ch0[0]["label"] == "PDP #0"  # key, label
    assert ch0[0]["frame"] == "status_1"
    assert any(r["bus"] == "can1" for r in sig)  # the REV PDH on can1 decodes too
    assert stats.signal_values == len(sig)


def test_csv_without_signals(robot_log: Path, tmp_path: Path) -> None:
    stats = export_log(robot_log, "csv", tmp_path / "hb.csv", signals=False)
    assert stats.signal_values == 0
    assert tmp_path / "hb_signals.csv" not in stats.outputs and tmp_path / "hb.csv" in stats.outputs


# ------------------------------------------------------------------------ wpilog


def read_wpilog(
    wpilog: Any, path: Path
) -> tuple[str, dict[str, tuple[str, str, list[tuple[int, Any]]]]]:
    """(extra header, name -> (type, metadata, [(timestamp us, value)]))."""
    reader = wpilog.DataLogReader(str(path))
    assert reader.isValid()
    starts: dict[int, tuple[str, str, str]] = {}
    entries: dict[str, tuple[str, str, list[tuple[int, Any]]]] = {}
    getters = {
        "boolean": "getBoolean",
        "int64": "getInteger",
        "double": "getDouble",
        "string": "getString",
    }
    for record in reader:
        if record.isStart():
            data = record.getStartData()
            starts[data.entry] = (data.name, data.type, data.metadata)
            entries[data.name] = (data.type, data.metadata, [])
        elif not record.isControl():
            name, kind, _ = starts[record.getEntry()]
            value = getattr(record, getters[kind])()
            entries[name][2].append((record.getTimestamp(), value))
    return reader.getExtraHeader(), entries


def us(seconds: float) -> int:
    return round(seconds * 1_000_000)


def test_wpilog_reads_back_with_wpiutil(robot_log: Path, tmp_path: Path, wpilog: Any) -> None:
    out = tmp_path / "robot.wpilog"
    stats = export_log(robot_log, "wpilog", out)
    assert stats.outputs == [out]
    header, entries = read_wpilog(wpilog, out)
    assert json.loads(header)["log_start_epoch"] == pytest.approx(T0)
    assert entries["/canwatch/LogStartEpoch"][2] == [(1, pytest.approx(T0))]

    enabled = entries["/CAN/can0/Heartbeat/Enabled"]
    assert enabled[0] == "boolean"
    assert [v for _, v in enabled[2]] == [False, True]  # written on change only
    assert enabled[2][1][0] == us(1.0)
    mode = entries["/CAN/can0/Heartbeat/Mode"][2]
    assert [v for _, v in mode] == ["disabled", "teleop"]
    assert entries["/CAN/can0/Heartbeat/MatchTime"][2][-1] == (us(1.0), 90)
    assert entries["/CAN/can0/Heartbeat/MatchNumber"][0] == "int64"
    assert [v for _, v in entries["DS:enabled"][2]] == [False, True]  # AdvantageScope's key

    spark = next(n for n in entries if n.startswith("/CAN/can0/Devices/") and "12" in n
                 and n.endswith("/Online"))  # fmt: skip
    online = entries[spark][2]
    assert [v for _, v in online] == [True, False, True]
    offline_at = online[1][0]
    assert us(0.99) < offline_at < us(1.8)
    assert online[2][0] == us(1.8)
    frames_entry = entries[spark.replace("/Online", "/Frames")][2]
    counts = [v for _, v in frames_entry]
    assert counts == sorted(counts) and counts[-1] == 220  # 100 + 120 frames

    events = [v for _, v in entries["/canwatch/Events"][2]]
    assert stats.events == len(events) == len(analyzed(robot_log).events.events)
    assert any("device_offline" in e and "12" in e for e in events)
    assert any(e.startswith("[warning] bus_error can1") for e in events)

    current = next(
        n for n in entries if n.startswith("/CAN/can0/") and n.endswith("/channel_0_current")
    )
    kind, metadata, values = entries[current]
    assert (kind, json.loads(metadata)) == ("double", {"unit": "A"})
    assert values == [(1, 0.0), (us(2.0), 12.5)]

    util = entries["/CAN/can0/Utilization"][2]
    assert 0 < max(v for _, v in util) < 100
    assert entries["/CAN/can1/ErrorFrames"][2][-1][1] == 1


def test_wpilog_absolute_time_base(robot_log: Path, tmp_path: Path, wpilog: Any) -> None:
    out = tmp_path / "abs.wpilog"
    export_log(robot_log, "wpilog", out, time_base="absolute")
    _, entries = read_wpilog(wpilog, out)
    assert entries["/CAN/can0/Heartbeat/Enabled"][2][1][0] == us(T0 + 1.0)


def test_empty_log_exports_valid_empty_files(tmp_path: Path) -> None:
    src = tmp_path / "empty.log"
    src.write_text("")
    for fmt in ("log", "asc", "blf", "csv"):
        stats = export_log(src, fmt, tmp_path / f"empty_out.{fmt}")  # type: ignore[arg-type]
        assert stats.frames == 0 and stats.outputs == [tmp_path / f"empty_out.{fmt}"]
    assert read_csv(tmp_path / "empty_out.csv") == []
    assert list(open_log(tmp_path / "empty_out.blf")) == []


def test_empty_log_exports_a_valid_wpilog(tmp_path: Path, wpilog: Any) -> None:
    src = tmp_path / "empty.log"
    src.write_text("")
    stats = export_log(src, "wpilog", tmp_path / "empty_out.wpilog")
    assert stats.frames == 0 and stats.outputs == [tmp_path / "empty_out.wpilog"]
    _, entries = read_wpilog(wpilog, tmp_path / "empty_out.wpilog")
    assert entries == {"/canwatch/Source": ("string", "", [(1, "empty.log")])}


def test_damaged_source_exports_what_was_readable(robot_log: Path, tmp_path: Path) -> None:
    src = tmp_path / "cut.log.gz"
    blob = gzip.compress(robot_log.read_bytes())
    src.write_bytes(blob[: len(blob) // 2])
    stats = export_log(src, "log", tmp_path / "cut.log")
    assert stats.read_error is not None
    assert 0 < stats.written == stats.frames < len(robot_frames())


# ------------------------------------------------------------------------ errors


def test_refusals(robot_log: Path, tmp_path: Path) -> None:
    with pytest.raises(ExportError, match="unknown export format"):
        export_log(robot_log, "mf4", tmp_path / "x.mf4")  # type: ignore[arg-type]
    with pytest.raises(ExportError, match=r"must end in \.wpilog"):
        export_log(robot_log, "wpilog", tmp_path / "x.log")
    with pytest.raises(ExportError, match="already exists"):
        export_log(robot_log, "log", robot_log)
    with pytest.raises(ExportError, match="no such file"):
        export_log(tmp_path / "missing.log", "log", tmp_path / "y.log")
    with pytest.raises(ExportError, match="no such folder"):
        export_log(robot_log, "csv", tmp_path / "nope" / "x.csv")
    with pytest.raises(ExportError, match="source log itself"):
        export_log(robot_log, "log", robot_log, overwrite=True)
    existing = tmp_path / "again.log"
    existing.write_text("old")
    export_log(robot_log, "log", existing, overwrite=True)
    assert existing.read_text() != "old"


class ExplodingMonitor(Monitor):
    def __init__(self) -> None:
        super().__init__(load_spec())
        self.batches = 0

    def process(self, frames: Any) -> None:
        self.batches += 1
        if self.batches == 4:
            raise RuntimeError("boom")
        super().process(frames)


@pytest.mark.parametrize("fmt", ["csv", "wpilog"])
def test_failed_export_leaves_no_file_behind(
    robot_log: Path, tmp_path: Path, fmt: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    if fmt == "wpilog":
        importlib.import_module("wpiutil.log")  # required: fails when broken
    monkeypatch.setattr("canwatch.export.BATCH", 100)  # fail after output has started
    out = tmp_path / "out" / f"robot.{fmt}"
    out.parent.mkdir()
    with pytest.raises(RuntimeError, match="boom"):
        export_log(robot_log, fmt, out, monitor=ExplodingMonitor())  # type: ignore[arg-type]
    assert list(out.parent.iterdir()) == []


def test_stats_to_dict_is_json(robot_log: Path, tmp_path: Path) -> None:
    stats = export_log(robot_log, "csv", tmp_path / "s.csv")
    d = stats.to_dict()
    json.dumps(d)
    assert d["format"] == "csv" and d["frames"] == len(robot_frames())


def test_every_frame_is_read_once(robot_log: Path, tmp_path: Path, wpilog: Any) -> None:
    per_bus: dict[str, int] = defaultdict(int)
    for f in robot_frames():
        per_bus[f.bus] += 1
    stats = export_log(robot_log, "wpilog", tmp_path / "n.wpilog")
    # SPARK 12, the PDP and the PDH on can1 (the controller's heartbeat is no device)
    assert stats.frames == sum(per_bus.values()) and stats.devices == 3


def test_default_output_names() -> None:
    assert default_output(Path("/x/robot.log"), "wpilog") == Path("/x/robot.wpilog")
    assert default_output(Path("/x/Q42.log.gz"), "csv") == Path("/x/Q42.csv")
    assert default_output(Path("/x/robot.log"), "log") == Path("/x/robot_export.log")
    assert default_output(Path("/x/m.blf"), "asc") == Path("/x/m.asc")


def test_signals_csv_beside_follows_the_overwrite_rule(robot_log: Path, tmp_path: Path) -> None:
    out = tmp_path / "r.csv"
    export_log(robot_log, "csv", out)
    out.unlink()
    with pytest.raises(ExportError, match=r"r_signals\.csv: already exists"):
        export_log(robot_log, "csv", out)
    stats = export_log(robot_log, "csv", out, overwrite=True, signals=False)
    assert out in stats.outputs and tmp_path / "r_signals.csv" not in stats.outputs
    assert not (tmp_path / "r_signals.csv").exists()  # the stale one went with it


def test_wpilog_without_robotpy_wpiutil_says_what_to_install(
    robot_log: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import importlib

    real = importlib.import_module

    def no_wpiutil(name: str, package: str | None = None) -> Any:
        if name.startswith("wpiutil"):
            raise ImportError(name)
        return real(name, package)

    monkeypatch.setattr(importlib, "import_module", no_wpiutil)
    with pytest.raises(ExportError, match="pip install robotpy-wpiutil"):
        export_log(robot_log, "wpilog", tmp_path / "x.wpilog")
    assert list(tmp_path.glob("*.wpilog")) == []
