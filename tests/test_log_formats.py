"""Our own ASC, TRC, BLF, REVLOG and pcap/pcapng readers: every good frame kept, every bad
record counted with its position, no frame changed; python-can's warnings counted, never
printed raw; a log with no frame in it is an error (issue 18; issue 14 items 9 and 12).

Each binary format is written here by a writer of the test's own, from the format facts
cited in the reader's docstring, so the readers are checked against the format and not
against themselves.
"""

from __future__ import annotations

import logging
import struct
import subprocess
import sys
from collections.abc import Iterable, Iterator
from pathlib import Path

import can
import pytest

from canwatch.cli import main
from canwatch.frame import Frame
from canwatch.sources.readers import LogOpenError, LogReadStats, open_log

T0 = 1_700_000_000.0


def read_all(path: Path, default_bus: str = "can0") -> tuple[list[Frame], LogReadStats]:
    with open_log(path, default_bus=default_bus) as reader:
        frames = list(reader)
    return frames, reader.stats


def read_batches(path: Path) -> list[Frame]:
    with open_log(path) as reader:
        return [f for batch in reader.batches() for f in batch]


# --------------------------------------------------------------------- empty and garbage


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "canwatch.cli", *args], capture_output=True, text=True, timeout=120
    )


@pytest.mark.parametrize("suffix", [".asc", ".log", ".trc", ".blf", ".revlog", ".pcap"])
def test_a_log_with_no_frame_is_an_error_of_one_line(tmp_path: Path, suffix: str) -> None:
    # issue 14 item 12: `analyze garbage.asc` exited 0 with 0 frames and said nothing,
    # `garbage.log` exited 0 with "400 bad lines"
    path = tmp_path / f"garbage{suffix}"
    if suffix == ".blf":
        content = b"LOGG" + struct.pack("<L", 144) + bytes(136) + b"\x13\x37" * 2000
    elif suffix == ".pcap":
        content = struct.pack("<LHHlLLL", 0xA1B2C3D4, 2, 4, 0, 0, 65535, 227) + b"\xff" * 40
    else:
        content = b"".join(f"garbage line {n} \x1b[31m!\n".encode() for n in range(400))
    path.write_bytes(content)
    result = run_cli("analyze", str(path))
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "no CAN frame could be read" in lines[0], result.stderr
    assert "\x1b" not in result.stderr
    export = run_cli("export", str(path), "--to", "csv", str(tmp_path / "out.csv"))
    assert export.returncode == 2 and "no CAN frame could be read" in export.stderr
    assert not (tmp_path / "out.csv").exists()


def test_an_empty_log_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "empty.log"
    path.write_bytes(b"")
    result = run_cli("analyze", str(path))
    assert result.returncode == 2 and "no CAN frame could be read" in result.stderr


def test_a_mostly_bad_log_says_so_first(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "mostly.log"
    good = "(1700000000.000000) can0 01011840#B84E0EBC000000FF\n"
    path.write_text(good * 3 + "junk\n" * 10)
    assert main(["analyze", str(path), "--format", "json"]) == 0
    err = capsys.readouterr().err
    assert err.splitlines()[0].endswith(
        "WARNING: MOSTLY UNREADABLE: 10 bad lines against 3 frames; "
        "is this really a CAN log of this format?"
    )


def test_a_hash_line_in_candump_is_a_counted_bad_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # issue 18: a candump line starting with '#' was skipped silently
    path = tmp_path / "robot.log"
    path.write_text(
        "(1700000000.000000) can0 01011840#B84E0EBC000000FF\n"
        "# (1700000000.010000) can0 01011840#B84E0EBC000000FF\n"
        "(1700000000.020000) can0 01011840#B84E0EBC000000FF\n"
    )
    import json

    assert main(["analyze", str(path), "--format", "json"]) == 0
    out, err = capsys.readouterr()
    report = json.loads(out)
    assert report["frames"] == 2 and report["bad_lines"] == 1
    assert "robot.log:2: skipped: comment line" in err


# --------------------------------------------------------------------- python-can warnings


def test_python_can_warnings_are_counted_bad_lines_never_raw_output(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capfd: pytest.CaptureFixture[str]
) -> None:
    # issue 14 item 9: python-can's warning echoed a line of ESC sequences to the
    # terminal and was not counted. SQLite is still read by python-can: make it warn.
    path = tmp_path / "robot.db"
    writer = can.SqliteWriter(str(path))
    for i in range(3):
        writer.on_message_received(can.Message(timestamp=T0 + i, arbitration_id=0x100 + i))
    writer.stop()
    real_iter = can.SqliteReader.__iter__

    def warning_iter(self: can.SqliteReader) -> Iterator[can.Message]:
        for n, msg in enumerate(real_iter(self)):
            if n == 1:
                logging.getLogger("can.io.sqlite").warning(
                    "odd row '%s'", "\x1b]0;owned\x07\x1b[2J"
                )
            yield msg

    monkeypatch.setattr(can.SqliteReader, "__iter__", warning_iter)
    frames, stats = read_all(path)
    assert len(frames) == 3
    assert stats.bad_lines == 1
    (_, reason) = stats.bad_line_samples[0]
    assert "\x1b" not in reason and "\\x1b" in reason and reason.startswith("python-can:")
    out, err = capfd.readouterr()
    assert "\x1b" not in out + err


def test_csv_keeps_reading_after_a_bad_row(tmp_path: Path) -> None:
    # python-can's CSV reader stopped at the first row it could not split (issue 18)
    path = tmp_path / "robot.csv"
    writer = can.Logger(str(path))
    msgs = [can.Message(timestamp=T0 + i, arbitration_id=0x100 + i, data=bytes([i] * 3))
            for i in range(6)]  # fmt: skip
    for msg in msgs:
        writer.on_message_received(msg)
    writer.stop()
    lines = path.read_text().splitlines()
    lines[2] = lines[2] + ",extra"  # 8 columns
    lines[4] = lines[4].rsplit(",", 1)[0] + ",AAE*"  # not base64
    path.write_text("\n".join(lines) + "\n")
    frames, stats = read_all(path)
    assert [f.arbitration_id for f in frames] == [0x100, 0x102, 0x104, 0x105]
    assert [n for n, _ in stats.bad_line_samples] == [3, 5]
    assert not stats.truncated


def test_a_trc_line_of_escape_sequences_is_counted_and_escaped(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "robot.trc"
    path.write_bytes(
        b";$FILEVERSION=1.1\r\n;$STARTTIME=44548.6028595139\r\n"
        b"     1)     17535.4  Rx     00000100  8  00 00 00 00 00 00 00 00 \r\n"
        b"     2)     17536.0  Rx \x1b]0;owned\x07\x1b[2J 8 00\r\n"
        b"     3)     17537.4  Rx     00000100  8  00 00 00 00 00 00 00 01 \r\n"
    )
    assert main(["analyze", str(path)]) == 0
    err = capsys.readouterr().err
    assert "robot.trc:4: skipped" in err and "\x1b" not in err


# --------------------------------------------------------------------------------- ASC

ASC_SAMPLE = """date Sat Sep 30 15:06:13.191 2017
base hex  timestamps absolute
internal events logged
// version 9.0.0
Begin Triggerblock Sat Sep 30 15:06:13.191 2017
   0.000000 Start of measurement
   0.015991 CAN 1 Status:chip status error active
   1.015991 1  100x            Rx   d 8 01 02 03 04 05 06 07 08  Length = 228000 BitCount = 118 ID = 256x
   1.015992 2  7FF             Tx   r 4
   1.015993 2  123             Rx   d 2 AA BB
   2.501000 1  ErrorFrame
   2.600000 1  Statistic: D 0 R 0 XD 0 XR 0 E 0 O 0 B 0.00%
   2.700000 1  100x            Rx   d 8 ZZ 02 03 04 05 06 07 08
   3.000000 CANFD   1 Rx        1A0x  msg_name                         1 0 d 12 01 02 03 04 05 06 07 08 09 0A 0B 0C        0    0     3000        0        0        0        0        0
   3.100000 CANFD   1 Tx        1A1x                                   0 0 8  8 11 22 33 44 55 66 77 88        0    0     1000        0        0        0        0        0
   3.200000 CANFD   2 Rx        1A2x                                   0 0 3  3 01 02 03        0    0     0        0        0        0        0        0
   4.000000 1  200x Rx d 8 01 02
this is not an ASC line
End TriggerBlock
"""


def test_asc_grammar(tmp_path: Path) -> None:
    path = tmp_path / "vector.asc"
    path.write_text(ASC_SAMPLE)
    frames, stats = read_all(path)
    import datetime as dt

    start = dt.datetime(2017, 9, 30, 15, 6, 13, 191000).timestamp()  # local time
    got = [(round(f.timestamp - start, 6), f.bus, f.arbitration_id, f.is_extended) for f in frames]
    assert got == [
        (1.015991, "can0", 0x100, True),
        (1.015992, "can1", 0x7FF, False),
        (1.015993, "can1", 0x123, False),
        (2.501, "can0", 0, True),
        (3.0, "can0", 0x1A0, True),
        (3.1, "can0", 0x1A1, True),
        (3.2, "can1", 0x1A2, True),
    ]
    data, remote, short, error, fd_brs, fd_plain, classic_on_fd = frames
    assert data.data == bytes(range(1, 9)) and not data.is_fd
    assert remote.is_remote and remote.dlc == 4 and remote.data == b""
    assert short.data == b"\xaa\xbb"
    assert error.is_error and error.data == b""
    assert fd_brs.is_fd and fd_brs.bitrate_switch and fd_brs.data == bytes(range(1, 13))
    assert fd_plain.is_fd and not fd_plain.bitrate_switch and fd_plain.dlc == 8
    assert not classic_on_fd.is_fd  # flags 0: EDL clear
    assert [n for n, _ in stats.bad_line_samples] == [13, 17, 18]
    assert "not hex" in stats.bad_line_samples[0][1]
    assert "2 data bytes where 8" in stats.bad_line_samples[1][1]
    assert stats.other_records == 3  # start of measurement, chip status, statistic
    assert read_batches(path) == frames


def test_asc_decimal_base_and_unreadable_date(tmp_path: Path) -> None:
    path = tmp_path / "dec.asc"
    path.write_text(
        "base dec  timestamps absolute\nBegin Triggerblock someday\n"
        "   0.500000 1  256             Rx   d 2 10 255\n"
    )
    (frame,), stats = read_all(path)
    assert (frame.timestamp, frame.arbitration_id, frame.data) == (0.5, 256, b"\x0a\xff")
    assert stats.notes and "unreadable trigger block date" in stats.notes[0]


# --------------------------------------------------------------------------------- TRC

TRC_SAMPLES = {
    "1.0": """;##########################################################################
;   C:\\TraceFile.trc
;----+- ---+--- ----+--- + -+ -- -- ...
     1)  1841 0001 8 00 11 22 33 44 55 66 77
     2)  1842 0008 4 ERROR 00 19 08 08
     3)  1843 FFFFFFFF 4 00 00 00 04 ------BUSLIGHT
     4)  1844 0100 3 RTR
     5)  1845 1ABCDEF0 2 AB CD
""",
    "1.1": """;$FILEVERSION=1.1
;$STARTTIME=44548.6028595139
     1)     17535.4  Tx     00000100  8  00 11 22 33 44 55 66 77
     2)     17540.3  Warng  FFFFFFFF  4  00 00 00 08  BUSHEAVY
     3)     17541.0  Rx         0100  3  RTR
     4)     17542.0  Error      0000  4  00 19 08 08
     5)     17543.5  Rx     1ABCDEF0  2  AB CD
""",
    "1.2": """;$FILEVERSION=1.2
;$STARTTIME=44548.6028595139
     1)     17535.4 1  Tx     00000100  8  00 11 22 33 44 55 66 77
     2)     17540.3 1  Warng  FFFFFFFF  4  00 00 00 08  BUSHEAVY
     3)     17541.0 2  Rx         0100  3  RTR
     4)     17542.0 1  Error      0000  4  00 19 08 08
     5)     17543.5 2  Rx     1ABCDEF0  2  AB CD
""",
    "1.3": """;$FILEVERSION=1.3
;$STARTTIME=44548.6028595139
     1)        17535.4 1  Tx    00000100 -  8    00 11 22 33 44 55 66 77
     2)        17540.3 1  Warng FFFFFFFF -  4    00 00 00 08 BUSHEAVY
     3)        17541.0 2  Rx        0100 -  3    RTR
     4)        17542.0 1  Error     0000 -  4    00 19 08 08
     5)        17543.5 2  Rx    1ABCDEF0 -  2    AB CD
""",
    "2.0": """;$FILEVERSION=2.0
;$STARTTIME=44548.6028595139
;$COLUMNS=N,O,T,I,d,l,D
      1     17535.400 DT 00000100 Tx 8  00 11 22 33 44 55 66 77
      2     17540.300 ST          Rx    00 00 00 08
      3     17541.000 RR     0100 Rx 3
      4     17542.000 ER          Rx    04 00 00 00 00
      5     17543.500 DT 1ABCDEF0 Rx 2  AB CD
      6     17544.000 FB 1ABCDEF1 Rx 12 01 02 03 04 05 06 07 08 09 0A 0B 0C
""",
    "2.1": """;$FILEVERSION=2.1
;$STARTTIME=44548.6028595139
;$COLUMNS=N,O,T,B,I,d,R,L,D
      1     17535.400 DT 1  00000100 Tx -  8    00 11 22 33 44 55 66 77
      2     17540.300 ST 1         - Rx -  4    00 00 00 08
      3     17541.000 RR 2      0100 Rx -  3
      4     17542.000 ER 1         - Rx -  5    04 00 00 00 00
      5     17543.500 DT 2  1ABCDEF0 Rx -  2    AB CD
      6     17544.000 FE 1  1ABCDEF1 Rx -  9    01 02 03 04 05 06 07 08 09 0A 0B 0C
""",
}


@pytest.mark.parametrize("version", sorted(TRC_SAMPLES))
def test_trc_versions(tmp_path: Path, version: str) -> None:
    path = tmp_path / f"v{version}.trc"
    path.write_bytes(TRC_SAMPLES[version].replace("\n", "\r\n").encode())
    frames, stats = read_all(path)
    assert stats.bad_lines == 0, stats.bad_line_samples
    assert stats.other_records == 1  # the warning / hardware status line
    by_kind = {
        "data": frames[0],
        "remote": next(f for f in frames if f.is_remote),
        "error": next(f for f in frames if f.is_error),
        "ext": next(f for f in frames if f.arbitration_id == 0x1ABCDEF0),
    }
    assert by_kind["data"].data == bytes.fromhex("0011223344556677")
    assert by_kind["data"].arbitration_id == (0x0001 if version == "1.0" else 0x100)
    assert by_kind["remote"].dlc == 3 and by_kind["remote"].arbitration_id == 0x100
    assert by_kind["remote"].is_extended is False
    assert by_kind["ext"].is_extended and by_kind["ext"].data == b"\xab\xcd"
    start = 0.0 if version == "1.0" else 1639837687.062
    offset = 1.8415 if version == "1.0" else 17.5354
    assert by_kind["data"].timestamp == pytest.approx(start + offset, abs=2e-3)
    if version in ("1.2", "1.3", "2.1"):
        assert by_kind["ext"].bus == "can1"
    if version.startswith("2"):
        fd = frames[-1]
        assert fd.is_fd and len(fd.data) == 12
        assert fd.bitrate_switch is (version == "2.0")  # FB: BRS; FE: ESI only


def test_trc_keeps_reading_after_bad_lines(tmp_path: Path) -> None:
    text = TRC_SAMPLES["2.1"].replace("00 11 22 33", "00 1Z 22 33").replace(" RR 2 ", " QQ 2 ")
    path = tmp_path / "bad.trc"
    path.write_text(text)
    frames, stats = read_all(path)
    assert len(frames) == 3 and stats.bad_lines == 2
    assert [n for n, _ in stats.bad_line_samples] == [4, 6]


# --------------------------------------------------------------------------------- BLF


def write_python_can(path: Path, msgs: Iterable[can.Message], **kwargs: object) -> None:
    writer = can.Logger(str(path), **kwargs)
    for msg in msgs:
        writer.on_message_received(msg)
    writer.stop()


def blf_messages(n: int = 600) -> list[can.Message]:
    return [
        can.Message(
            timestamp=T0 + i * 0.001,
            arbitration_id=0x02052000 + i % 64,
            data=bytes([i % 256] * (i % 9)),
            channel=i % 2,
        )
        for i in range(n)
    ]


def test_blf_damaged_object_is_counted_and_reading_goes_on(tmp_path: Path) -> None:
    msgs = blf_messages()
    path = tmp_path / "robot.blf"
    write_python_can(path, msgs, max_container_size=2048, compression_level=0)
    content = bytearray(path.read_bytes())
    # break the signature of the 200th inner object: one bad object, all others kept
    hits = [i for i in range(len(content)) if content[i : i + 4] == b"LOBJ"]
    inner = [h for h in hits if int.from_bytes(content[h + 12 : h + 16], "little") == 1]
    victim = inner[200]
    content[victim : victim + 4] = b"XXXX"
    path.write_bytes(bytes(content))
    frames, stats = read_all(path)
    assert stats.bad_lines >= 1 and stats.position == "offset"
    assert len(frames) == len(msgs) - 1
    assert all(sample[0] > 0 for sample in stats.bad_line_samples)
    assert not stats.truncated


def test_blf_corrupt_container_keeps_the_others(tmp_path: Path) -> None:
    msgs = blf_messages()
    path = tmp_path / "robot.blf"
    write_python_can(path, msgs, max_container_size=2048)
    content = bytearray(path.read_bytes())
    tops = []
    pos = 144
    while pos + 16 <= len(content):
        tops.append(pos)
        size = int.from_bytes(content[pos + 8 : pos + 12], "little")
        pos += size + size % 4
    damaged = tops[3]
    content[damaged + 40 : damaged + 60] = bytes(20)  # inside the compressed stream
    path.write_bytes(bytes(content))
    frames, stats = read_all(path)
    assert stats.bad_lines >= 1
    assert any(where == damaged for where, _ in stats.bad_line_samples)
    assert len(frames) > len(msgs) * 0.6  # the containers after the damaged one too
    ids_after = {f.timestamp for f in frames}
    assert round(msgs[-1].timestamp, 6) in {round(t, 6) for t in ids_after}


# --------------------------------------------------------------------------------- REVLOG


def revlog_record(entry: int, payload: bytes) -> bytes:
    """One REVLOG record: bitfield, entry id, payload size, payload (shortest widths)."""
    id_len = max(1, (entry.bit_length() + 7) // 8)
    size_len = max(1, (len(payload).bit_length() + 7) // 8)
    bits = (id_len - 1) | (size_len - 1) << 2
    return (
        bytes([bits])
        + entry.to_bytes(id_len, "little")
        + len(payload).to_bytes(size_len, "little")
        + payload
    )


SPARK_STATUS_0 = 0x0205B800  # type 2, REV, api 0x2E0 (status 0), device 0
SPARK_FIRMWARE = 0x02052600  # api 0x098


def revlog_v1(loops: int = 5) -> tuple[bytes, list[tuple[float, int, bytes]]]:
    out = b""
    want: list[tuple[float, int, bytes]] = []
    firmware = revlog_record(1, struct.pack("<L6s", SPARK_FIRMWARE | 3, bytes([25, 0, 0, 4, 0, 1])))
    for loop in range(loops):
        out += firmware  # REVLib repeats the firmware table every loop
        entries = b""
        for k in range(3):
            ms = 1000 + loop * 20 + k
            data = bytes([loop, k, 0, 0, 0, 0, 0, 0x10])
            entries += struct.pack("<LL8s", ms, SPARK_STATUS_0 | 3, data)
            if loop == 0 and k == 0:
                want.append((ms / 1000, SPARK_FIRMWARE | 3, bytes([25, 0, 0, 4, 0, 1])))
            want.append((ms / 1000, SPARK_STATUS_0 | 3, data))
        out += revlog_record(2, entries)
    return out, want


def test_revlog_v1(tmp_path: Path) -> None:
    content, want = revlog_v1()
    path = tmp_path / "match.revlog"
    path.write_bytes(content)
    frames, stats = read_all(path, default_bus="can0")
    assert [(f.timestamp, f.arbitration_id, f.data) for f in frames] == want
    assert {f.bus for f in frames} == {"can0"} and all(f.is_extended for f in frames)
    assert stats.bad_lines == 0 and not stats.truncated


def test_revlog_truncated_keeps_every_whole_record(tmp_path: Path) -> None:
    content, _ = revlog_v1()
    records = []
    pos = 0
    while pos < len(content):  # record boundaries, by the writer's layout
        bits = content[pos]
        id_len, size_len = (bits & 3) + 1, (bits >> 2 & 3) + 1
        size = int.from_bytes(content[pos + 1 + id_len : pos + 1 + id_len + size_len], "little")
        pos += 1 + id_len + size_len + size
        records.append(pos)
    cut_at = records[6] + 5  # 5 bytes into the 8th record
    path = tmp_path / "cut.revlog"
    path.write_bytes(content[:cut_at])
    frames, stats = read_all(path)
    whole = read_all_bytes(tmp_path, content[: records[6]])
    assert frames == whole
    assert stats.truncated and stats.bad_lines == 1
    assert stats.bad_line_samples[0][0] == records[6]


def read_all_bytes(tmp_path: Path, content: bytes) -> list[Frame]:
    path = tmp_path / "part.revlog"
    path.write_bytes(content)
    return read_all(path)[0]


def short_string(text: str) -> bytes:
    raw = text.encode()
    return bytes([len(raw)]) + raw


def test_revlog_v2_buses_fd_and_dropped_frames(tmp_path: Path) -> None:
    header = revlog_record(
        3, b"REVLOG" + bytes([2, 0]) + struct.pack("<QQ", 5, 0) + short_string("t")
    )
    buses = revlog_record(
        4, bytes([0]) + short_string("CAN_S0") + bytes([1]) + short_string("CAN_S1")
    )
    frames0 = revlog_record(
        6,
        struct.pack("<QB", 1_000_000, 0)
        + struct.pack("<HLB", 0, SPARK_STATUS_0 | 3, 8)
        + bytes(8)
        + struct.pack("<HLB", 1_234, SPARK_STATUS_0 | 3, 12)
        + bytes(range(12)),
    )
    frames7 = revlog_record(
        6, struct.pack("<QB", 1_000_500, 7) + struct.pack("<HLB", 0, 0x0205B840, 8) + bytes(8)
    )
    diag = revlog_record(10, struct.pack("<Q", 2_000_000) + struct.pack("<BBL", 1, 1, 12))
    state = revlog_record(7, struct.pack("<QQ", 10, 1 << 58))
    path = tmp_path / "v2.revlog"
    path.write_bytes(header + buses + frames0 + frames7 + state + diag + revlog_record(42, b"xyz"))
    frames, stats = read_all(path)
    assert [(f.timestamp, f.bus, len(f.data), f.is_fd) for f in frames] == [
        (1.0, "CAN_S0", 8, False),
        (1.001234, "CAN_S0", 12, True),
        (1.0005, "CAN_7", 8, False),  # not in the bus table: REV's fallback name
    ]
    assert any("dropped 12 frames on CAN_S1" in n for n in stats.notes)
    assert stats.other_records == 3 and stats.bad_lines == 0


def test_revlog_opens_in_analyze(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    content, want = revlog_v1(loops=30)
    path = tmp_path / "match.revlog"
    path.write_bytes(content)
    import json

    assert main(["analyze", str(path), "--format", "json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["frames"] == len(want)
    (device,) = report["devices"]
    assert device["device_number"] == 3 and device["manufacturer"] == 5


# --------------------------------------------------------------------------------- pcap


def socketcan_bytes(frame: Frame, order: str) -> bytes:
    raw = frame.arbitration_id
    if frame.is_extended:
        raw |= 0x80000000
    if frame.is_remote:
        raw |= 0x40000000
    if frame.is_error:
        raw |= 0x20000000
    fd_flags = (0x04 if frame.is_fd else 0) | (0x01 if frame.bitrate_switch else 0)
    length = frame.dlc if frame.is_remote else len(frame.data)
    size = 64 if frame.is_fd else 8
    head = raw.to_bytes(4, "big" if order == ">" else "little") + bytes([length, fd_flags, 0, 0])
    return head + frame.data.ljust(size, b"\x00")


PCAP_FRAMES = [
    Frame(T0 + 0.000001, "can0", 0x01011840, bytes.fromhex("b84e0ebc000000ff")),
    Frame(T0 + 0.5, "can0", 0x123, b"\x01\x02", is_extended=False),
    Frame(T0 + 0.6, "can0", 0x0205B801, bytes(range(12)), is_fd=True, bitrate_switch=True),
    Frame(T0 + 0.7, "can0", 0x7FF, b"", is_extended=False, is_remote=True, dlc=3),
    Frame(T0 + 0.8, "can0", 0x04, bytes.fromhex("0004000000007f00"), is_error=True),
]


def pcap_file(link_type: int, packets: list[tuple[float, bytes]], nanos: bool = False) -> bytes:
    magic = 0xA1B23C4D if nanos else 0xA1B2C3D4
    out = struct.pack("<LHHlLLL", magic, 2, 4, 0, 0, 262144, link_type)
    for t, packet in packets:
        seconds = int(t)
        fraction = round((t - seconds) * (1e9 if nanos else 1e6))
        out += struct.pack("<LLLL", seconds, fraction, len(packet), len(packet)) + packet
    return out


def sll(protocol: int, body: bytes) -> bytes:
    return struct.pack(">HHH8sH", 0, 280, 0, bytes(8), protocol) + body


def sll2(protocol: int, ifindex: int, body: bytes) -> bytes:
    return struct.pack(">HHLHBB8s", protocol, 0, ifindex, 280, 0, 0, bytes(8)) + body


def assert_same(got: list[Frame], want: list[Frame], bus: str | None = None) -> None:
    assert len(got) == len(want)
    for g, w in zip(got, want, strict=True):
        assert g.timestamp == pytest.approx(w.timestamp, abs=1e-6)
        assert (g.arbitration_id, g.data, g.is_extended, g.is_error, g.is_remote) == (
            w.arbitration_id,
            w.data,
            w.is_extended,
            w.is_error,
            w.is_remote,
        )
        assert (g.is_fd, g.bitrate_switch, g.dlc) == (w.is_fd, w.bitrate_switch, w.dlc)
        assert g.bus == (bus or w.bus)


@pytest.mark.parametrize("nanos", [False, True])
def test_pcap_socketcan_link_type(tmp_path: Path, nanos: bool) -> None:
    path = tmp_path / "tcpdump.pcap"
    path.write_bytes(
        pcap_file(227, [(f.timestamp, socketcan_bytes(f, ">")) for f in PCAP_FRAMES], nanos)
    )
    frames, stats = read_all(path)
    assert_same(frames, PCAP_FRAMES)
    assert stats.bad_lines == 0


def test_pcap_linux_cooked_captures(tmp_path: Path) -> None:
    packets = [
        (f.timestamp, sll(0x000D if f.is_fd else 0x000C, socketcan_bytes(f, "<")))
        for f in PCAP_FRAMES
    ]
    packets.insert(2, (T0 + 0.55, sll(0x0800, b"\x45" + bytes(19))))  # an IP packet
    path = tmp_path / "sll.pcap"
    path.write_bytes(pcap_file(113, packets))
    frames, stats = read_all(path)
    assert_same(frames, PCAP_FRAMES)
    assert stats.other_records == 1
    path2 = tmp_path / "any.pcap"
    path2.write_bytes(
        pcap_file(
            276,
            [
                (
                    f.timestamp,
                    sll2(
                        0x000C if not f.is_fd else 0x000D,
                        7 if i % 2 else 9,
                        socketcan_bytes(f, "<"),
                    ),
                )
                for i, f in enumerate(PCAP_FRAMES)
            ],
        )
    )
    frames2, _ = read_all(path2)
    assert [f.bus for f in frames2] == ["ifindex9", "ifindex7", "ifindex9", "ifindex7", "ifindex9"]


def pcapng_block(block_type: int, body: bytes) -> bytes:
    body = body.ljust((len(body) + 3) // 4 * 4, b"\x00")
    total = len(body) + 12
    return struct.pack("<LL", block_type, total) + body + struct.pack("<L", total)


def pcapng_option(code: int, value: bytes) -> bytes:
    return struct.pack("<HH", code, len(value)) + value.ljust((len(value) + 3) // 4 * 4, b"\x00")


def test_pcapng_interface_names_and_resolution(tmp_path: Path) -> None:
    shb = pcapng_block(0x0A0D0D0A, struct.pack("<LHHq", 0x1A2B3C4D, 1, 0, -1))
    idb0 = pcapng_block(
        1,
        struct.pack("<HHL", 227, 0, 262144)
        + pcapng_option(2, b"can1")
        + pcapng_option(9, bytes([9]))
        + pcapng_option(0, b""),
    )
    idb1 = pcapng_block(1, struct.pack("<HHL", 227, 0, 262144) + pcapng_option(2, b"any"))
    blocks = shb + idb0 + idb1
    for i, f in enumerate(PCAP_FRAMES):
        iface = i % 2
        ticks = round(f.timestamp * (1e9 if iface == 0 else 1e6))
        packet = socketcan_bytes(f, ">")
        blocks += pcapng_block(
            6,
            struct.pack("<LLLLL", iface, ticks >> 32, ticks & 0xFFFFFFFF, len(packet), len(packet))
            + packet,
        )
    blocks += pcapng_block(3, struct.pack("<L", 16) + bytes(16))  # no time stamp: bad
    path = tmp_path / "wireshark.pcapng"
    path.write_bytes(blocks)
    frames, stats = read_all(path, default_bus="robot")
    assert [f.bus for f in frames] == ["can1", "robot", "can1", "robot", "can1"]
    for got, want in zip(frames, PCAP_FRAMES, strict=True):
        assert_same([got], [want], bus=got.bus)
    assert stats.bad_lines == 1 and "no time stamp" in stats.bad_line_samples[0][1]


def test_cut_pcap_keeps_every_whole_packet(tmp_path: Path) -> None:
    content = pcap_file(227, [(f.timestamp, socketcan_bytes(f, ">")) for f in PCAP_FRAMES])
    path = tmp_path / "cut.pcap"
    path.write_bytes(content[:-10])
    frames, stats = read_all(path)
    assert_same(frames, PCAP_FRAMES[:-1])
    assert stats.truncated and "cut short" in (stats.error or "")


# --------------------------------------------------------------------------------- MF4


def test_mf4_without_asammdf_says_what_to_install(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "asammdf" else real(name, *a)
    )
    path = tmp_path / "robot.mf4"
    path.write_bytes(b"MDF     4.10    " + bytes(48))
    with pytest.raises(LogOpenError, match=r"pip install 'canwatch\[mf4\]'"):
        open_log(path)


def test_mf4_round_trip_through_python_cans_writer(tmp_path: Path) -> None:
    # asammdf is the optional mf4 extra (not in the lock): checked where it is installed
    pytest.importorskip("asammdf", reason="the optional mf4 extra (asammdf) is not installed")
    msgs = blf_messages(50)
    path = tmp_path / "robot.mf4"
    write_python_can(path, msgs)
    frames, stats = read_all(path)
    assert len(frames) == len(msgs) and stats.bad_lines == 0
    for f, m in zip(frames, msgs, strict=True):
        assert f.timestamp == pytest.approx(m.timestamp, abs=1e-5)
        assert (f.arbitration_id, f.data) == (m.arbitration_id, bytes(m.data))


def test_trc_fast_path_agrees_with_the_full_grammar(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from canwatch.sources.logformats.trc import TrcLogReader

    msgs = [m for m in blf_messages(400) if True]
    path = tmp_path / "fast.trc"
    write_python_can(path, msgs)
    text = path.read_text().replace(" 00000", " 0000Z", 3)  # a few lines the fast path refuses
    path.write_text(text)
    fast, fast_stats = read_all(path)
    monkeypatch.setattr(TrcLogReader, "_fast_layout", lambda self: None)
    slow, slow_stats = read_all(path)
    assert fast == slow and len(fast) > 390
    assert fast_stats.bad_line_samples == slow_stats.bad_line_samples
