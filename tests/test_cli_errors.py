"""Config errors on the real command line: one clear line on stderr, exit code 2.

Each case runs ``python -m canwatch.cli`` as a subprocess, the way a student types it
in the pit: a bus spec with a typo, a replay or roster that is missing, a folder, not
what its name says, or bad TOML (we run as root, so an unreadable file is a folder or
bad content rather than chmod 000), numbers out of range or not numbers at all, an
address that cannot be listened on. The cases run a few at a time, since each one is
a Python start-up.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import pytest

CANWATCH = [sys.executable, "-m", "canwatch.cli"]


@dataclass(frozen=True)
class Case:
    id: str
    args: list[str]
    needle: str
    env: dict[str, str] = field(default_factory=dict)


def cases(tmp: Path, busy_port: int) -> list[Case]:
    (tmp / "logs.log").mkdir()
    (tmp / "fake.log.gz").write_text("plain text, not gzip\n")
    (tmp / "fake.blf").write_bytes(b"NOPE" + bytes(200))
    (tmp / "robot.log").write_text("(1700000000.000000) can0 123#11\n")
    (tmp / "roster_dir").mkdir()
    (tmp / "bad.toml").write_text('[[device]\nbus = "can_s0"\n')
    (tmp / "bad_values.toml").write_text(
        '[[device]]\nbus = "can_s0"\ndevice_type = "Toaster"\nmanufacturer = 5\n'
        'device_number = 1\nname = "x"\n'
    )
    log = str(tmp / "robot.log")
    serve = ["serve", "--port", "0"]
    return [
        # --bus
        Case("bus-no-colon", [*serve, "--bus", "nonsense"], "bad --bus"),
        Case("bus-interface", [*serve, "--bus", "warpdrive:can0"], "unknown CAN interface"),
        Case("bus-no-channel", [*serve, "--bus", "socketcan:"], "missing channel"),
        Case("bus-name-space", [*serve, "--bus", "virtual:x,name=a b"], "no spaces"),
        Case("bus-reserved-option", [*serve, "--bus", "virtual:x,bitrate=5"], "IFACE:CHANNEL@"),
        Case("bus-option-twice", [*serve, "--bus", "virtual:x,a=1,a=2"], "given twice"),
        Case("bus-bitrate", [*serve, "--bus", "slcan:/dev/ttyACM0@fast"], "not a number"),
        # --replay
        Case("replay-missing", [*serve, "--replay", str(tmp / "gone.log")], "no such file"),
        Case("replay-folder", [*serve, "--replay", str(tmp / "logs.log")], "not a regular file"),
        Case("replay-format", [*serve, "--replay", str(tmp / "x.wpilog")], "unknown log format"),
        Case("replay-not-gzip", [*serve, "--replay", str(tmp / "fake.log.gz")], "not a gzip"),
        # --roster
        Case("roster-missing", [*serve, "--roster", str(tmp / "gone.toml")], "roster"),
        Case("roster-folder", [*serve, "--roster", str(tmp / "roster_dir")], "is a directory"),
        Case("roster-bad-toml", [*serve, "--roster", str(tmp / "bad.toml")], "invalid TOML"),
        Case("roster-bad-values", [*serve, "--roster", str(tmp / "bad_values.toml")], "device"),
        # numbers
        Case("port-text", ["serve", "--port", "abc"], "not a port number"),
        Case("port-range", ["serve", "--port", "70000"], "out of range"),
        Case("speed-negative", [*serve, "--speed", "-1"], "speed must be"),
        Case("speed-nan", [*serve, "--speed", "nan"], "speed must be"),
        Case("offline-nan", [*serve, "--offline-after", "nan"], "not a finite number"),
        Case("offline-zero", [*serve, "--offline-after", "0"], "must be > 0"),
        Case("delta-hz-high", [*serve, "--delta-hz", "1000"], "--delta-hz"),
        Case("load-threshold", [*serve, "--load-threshold", "150"], "less than or equal to 100"),
        Case("bitrate-text", [*serve, "--bitrate", "1k"], "not an integer bit rate"),
        Case("unknown-flag", [*serve, "--turbo"], "unrecognized arguments"),
        # where to listen
        Case("host-bad", ["serve", "--host", "256.0.0.1", "--port", "0"], "cannot listen on"),
        Case("port-taken", ["serve", "--port", str(busy_port)], "address already in use"),
        # the same through the environment
        Case("env-port", ["serve"], "port", {"CANWATCH_PORT": "99999"}),
        Case("env-buses-json", serve, "buses", {"CANWATCH_BUSES": "[broken"}),
        Case("env-delta-nan", serve, "finite number", {"CANWATCH_DELTA_HZ": "nan"}),
        Case("env-record-bool", serve, "boolean", {"CANWATCH_RECORD": "maybe"}),
        # analyze and demo
        Case("analyze-missing", ["analyze", str(tmp / "gone.log")], "no such file"),
        Case("analyze-not-blf", ["analyze", str(tmp / "fake.blf")], "not a BLF file"),
        Case("analyze-roster", ["analyze", log, "--roster", str(tmp / "bad.toml")], "TOML"),
        Case("analyze-offline-inf", ["analyze", log, "--offline-after", "inf"], "finite"),
        Case("analyze-format", ["analyze", log, "--format", "xml"], "invalid choice"),
        Case("demo-folder", ["demo", "--write", str(tmp / "no" / "x.log")], "cannot write"),
        Case("demo-duration", ["demo", "--write", str(tmp / "d.log"), "--duration", "0"], "> 0"),
        Case("no-command", [], "required"),
    ]


@dataclass(frozen=True)
class Outcome:
    code: int
    stdout: str
    stderr: str


def run(case: Case) -> Outcome:
    proc = subprocess.run(
        [*CANWATCH, *case.args],
        capture_output=True,
        text=True,
        timeout=30,
        env={**os.environ, **case.env},
        stdin=subprocess.DEVNULL,
    )
    return Outcome(proc.returncode, proc.stdout, proc.stderr)


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, tuple[Case, Outcome]]]:
    tmp = tmp_path_factory.mktemp("cli")
    with socket.socket() as busy:  # a port another program already listens on
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        todo = cases(tmp, busy.getsockname()[1])
        with ThreadPoolExecutor(max_workers=4) as pool:
            results = list(pool.map(run, todo))
        yield {c.id: (c, r) for c, r in zip(todo, results, strict=True)}


# the ids of cases(), spelled out so pytest can collect them without building files
CASE_IDS = [
    "bus-no-colon",
    "bus-interface",
    "bus-no-channel",
    "bus-name-space",
    "bus-reserved-option",
    "bus-option-twice",
    "bus-bitrate",
    "replay-missing",
    "replay-folder",
    "replay-format",
    "replay-not-gzip",
    "roster-missing",
    "roster-folder",
    "roster-bad-toml",
    "roster-bad-values",
    "port-text",
    "port-range",
    "speed-negative",
    "speed-nan",
    "offline-nan",
    "offline-zero",
    "delta-hz-high",
    "load-threshold",
    "bitrate-text",
    "unknown-flag",
    "host-bad",
    "port-taken",
    "env-port",
    "env-buses-json",
    "env-delta-nan",
    "env-record-bool",
    "analyze-missing",
    "analyze-not-blf",
    "analyze-roster",
    "analyze-offline-inf",
    "analyze-format",
    "demo-folder",
    "demo-duration",
    "no-command",
]


def test_every_case_is_listed(outcomes: dict[str, tuple[Case, Outcome]]) -> None:
    assert sorted(outcomes) == sorted(CASE_IDS)


@pytest.mark.parametrize("case_id", CASE_IDS)
def test_one_clear_line_and_exit_2(outcomes: dict[str, tuple[Case, Outcome]], case_id: str) -> None:
    case, out = outcomes[case_id]
    assert out.code == 2, out.stderr
    assert "Traceback" not in out.stderr
    lines = out.stderr.splitlines()
    assert len(lines) == 1, out.stderr
    (line,) = lines
    assert line.startswith("canwatch") and "error:" in line, line
    assert case.needle.lower() in line.lower(), line
    assert out.stdout == ""  # nothing half-started: no banner, no token


def test_serve_names_the_bad_frame_spec_file(tmp_path: Path) -> None:
    specs = tmp_path / "specs"
    specs.mkdir()
    (specs / "arm.json").write_text('{"source": "team", "revision": "1"}')
    proc = subprocess.run(
        [sys.executable, "-m", "canwatch.cli", "serve", "--demo", "--port", "0", "--spec-dir", str(specs)],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert proc.returncode == 2
    (line,) = proc.stderr.strip().splitlines()
    assert "arm.json" in line and "Traceback" not in proc.stderr
