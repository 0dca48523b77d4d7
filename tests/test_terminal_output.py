"""Terminal injection (issue 14, item 9): no control character from a file or the bus
reaches the terminal or a log.

A ``.trc`` line of ESC sequences was echoed raw by python-can's warning (recolouring,
retitling, clearing the user's terminal); the ``--dbc`` error echoed raw bytes of the
file (tests/test_inputs.py). The CLI now escapes stderr as a whole for the length of
a command, whoever prints (canwatch, python-can, uvicorn, Python's warnings), and the
text report escapes each of its lines.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from canwatch.monitor.roster import parse_roster
from tests.scenario import frc_id

CANWATCH = [sys.executable, "-m", "canwatch.cli"]
EVIL = "\x1b[31m\x1b]0;pwned\x07\x1b[2J\x9b2J\r"
RAW = (b"\x1b", b"\x07", b"\r", "\x9b".encode())


def run(*args: str) -> subprocess.CompletedProcess[bytes]:
    return subprocess.run(
        [*CANWATCH, *args], capture_output=True, timeout=60, stdin=subprocess.DEVNULL
    )


def no_control_bytes(out: bytes) -> None:
    for raw in RAW:
        assert raw not in out, out[-400:]


def test_a_trc_line_of_escape_sequences_is_escaped_on_stderr(tmp_path: Path) -> None:
    trc = tmp_path / "evil.trc"
    trc.write_bytes(
        b";$FILEVERSION=2.1\n;$STARTTIME=45000.0\n;$COLUMNS=N,O,T,I,d,l,D\n"
        b"      1      0.100 DT 0100 Rx 8 00 01 02 03 04 05 06 07\n"
        + EVIL.encode()
        + b"\n      3      0.200 DT 0100 Rx 8 00 01 02 03 04 05 06 07\n"
    )
    proc = run("analyze", str(trc))
    no_control_bytes(proc.stderr)
    no_control_bytes(proc.stdout)


def test_a_file_name_with_escape_sequences_is_escaped_in_the_error(tmp_path: Path) -> None:
    name = tmp_path / f"ev{EVIL}il.log"
    proc = run("analyze", str(name))
    assert proc.returncode == 2
    no_control_bytes(proc.stderr)
    assert b"\\x1b[31m" in proc.stderr  # visible, and traceable to the bytes


def test_a_roster_name_with_escape_sequences_is_escaped_in_the_text_report(
    tmp_path: Path,
) -> None:
    roster = tmp_path / "robot.toml"
    name = "Left\\u001b[2J\\nFAKE LINE\\u0007"  # TOML escapes: ESC, a newline, BEL
    roster.write_text(
        f'[[device]]\nbus = "can0"\ndevice_type = 2\nmanufacturer = 5\ndevice_number = 12\n'
        f'name = "{name}"\n'
    )
    assert parse_roster(roster.read_text(), "robot.toml").entries[0].name.startswith("Left\x1b")
    log = tmp_path / "robot.log"
    spark = frc_id(2, 5, 0x2E0, 12)
    log.write_text(
        "".join(f"({1000 + n * 0.01:.6f}) can0 {spark:08X}#0001020304050607\n" for n in range(50))
        + f"({1002.0:.6f}) can0 {spark:08X}#0001020304050607\n"  # back after an outage
    )
    proc = run("analyze", str(log), "--roster", str(roster))
    assert proc.returncode == 0, proc.stderr
    no_control_bytes(proc.stdout)
    # the name's newline did not forge a report line of its own
    assert not any(line.startswith(b"FAKE LINE") for line in proc.stdout.splitlines())
    assert b"\\x1b[2J\\x0aFAKE LINE\\x07" in proc.stdout


def test_log_lines_and_warnings_are_escaped(tmp_path: Path) -> None:
    """A log record (python-can's logger, no handler: Python's last resort) and a
    warning, both quoting bus data, inside the CLI's stderr escaping."""
    code = (
        "import logging, sys, warnings\n"
        "from canwatch.text import printable_stderr\n"
        "with printable_stderr():\n"
        f"    logging.getLogger('can.io').warning('bad line %r', {EVIL!r})\n"
        f"    logging.getLogger('can.io').warning('raw: ' + {EVIL!r})\n"
        f"    warnings.warn('frame ' + {EVIL!r})\n"
        f"    print('plain print ' + {EVIL!r}, file=sys.stderr)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=60)
    assert proc.returncode == 0
    no_control_bytes(proc.stderr)
    assert proc.stderr.count(b"\\x1b[31m") == 4 and b"plain print" in proc.stderr
