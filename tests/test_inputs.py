"""Input files (roster, DBC, frame specs): regular files only, bounded, one-line errors.

Issue 14, item 8: ``--roster /dev/zero`` grew to 8 GB in 8 s; a FIFO roster and a
``/dev/zero`` symlink as ``--dbc`` or inside ``--spec-dir`` hung; a TOML nested 5,000
deep gave a RecursionError traceback and exit 1. Item 9: the ``--dbc`` error echoed
raw bytes of the file.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from canwatch.inputs import InputFileError, read_input_file
from canwatch.text import printable

DEMO_LINE = "(1700000000.000000) can0 01011840#B84E0EBC000000FF\n"


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    # bounded: the old code hung on a FIFO or /dev/zero; a hang is a failure here
    return subprocess.run(
        [sys.executable, "-m", "canwatch.cli", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=60,
    )


@pytest.fixture
def log(tmp_path: Path) -> Path:
    path = tmp_path / "robot.log"
    path.write_text(DEMO_LINE * 3)
    return path


def _assert_one_line_error(result: subprocess.CompletedProcess[str], *words: str) -> None:
    assert result.returncode == 2, result.stderr[-2000:]
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr[-2000:]
    assert "Traceback" not in result.stderr
    for word in words:
        assert word in lines[0], lines[0]


def test_regular_file_is_read(tmp_path: Path) -> None:
    path = tmp_path / "a.toml"
    path.write_bytes(b"x = 1\n")
    assert read_input_file(path, "roster") == b"x = 1\n"


def test_device_file_fifo_directory_and_missing_are_refused(tmp_path: Path) -> None:
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    link = tmp_path / "zero.dbc"
    link.symlink_to("/dev/zero")
    cases = {
        Path("/dev/zero"): "not a regular file",
        link: "not a regular file",
        fifo: "not a regular file",
        tmp_path: "is a directory",
        tmp_path / "missing": "No such file",
    }
    for path, reason in cases.items():
        with pytest.raises(InputFileError) as info:
            read_input_file(path, "roster")
        assert reason in str(info.value) and str(path) in str(info.value)
        assert "\n" not in str(info.value)


def test_size_limit(tmp_path: Path) -> None:
    path = tmp_path / "big.toml"
    path.write_bytes(b"#" * 1001)
    assert len(read_input_file(path, "roster", max_bytes=1001)) == 1001
    with pytest.raises(InputFileError, match="over the limit of 1000"):
        read_input_file(path, "roster", max_bytes=1000)


def test_printable_escapes_control_characters() -> None:
    assert printable("ok\x1b[2J\x07\x9b line") == "ok\\x1b[2J\\x07\\x9b line"
    assert printable("x" * 300).endswith("...") and len(printable("x" * 300)) == 203
    assert printable("é 12 V", None) == "é 12 V"


def test_roster_from_dev_zero_fifo_and_deep_nesting_is_one_line(tmp_path: Path, log: Path) -> None:
    fifo = tmp_path / "roster.toml"
    os.mkfifo(fifo)
    deep = tmp_path / "deep.toml"
    deep.write_text("x = " + "[" * 5000 + "]" * 5000 + "\n")
    for roster, word in (("/dev/zero", "not a regular file"), (str(fifo), "not a regular file"),
                         (str(deep), "nested too deeply")):  # fmt: skip
        _assert_one_line_error(_cli("analyze", str(log), "--roster", roster, cwd=tmp_path), word)


def test_dbc_symlink_to_dev_zero_and_control_bytes(tmp_path: Path, log: Path) -> None:
    link = tmp_path / "zero.dbc"
    link.symlink_to("/dev/zero")
    _assert_one_line_error(_cli("analyze", str(log), "--dbc", str(link), cwd=tmp_path), "zero.dbc")
    bad = tmp_path / "evil.dbc"
    bad.write_bytes(b'VERSION "\x1b]0;pwned\x07"\nBO_ junk \x1b[31m\n')
    result = _cli("analyze", str(log), "--dbc", str(bad), cwd=tmp_path)
    _assert_one_line_error(result, "evil.dbc")
    assert "\x1b" not in result.stderr and "\x07" not in result.stderr


def test_spec_dir_with_a_dev_zero_symlink_and_deep_json(tmp_path: Path, log: Path) -> None:
    specs = tmp_path / "specs"
    specs.mkdir()
    (specs / "zero.json").symlink_to("/dev/zero")
    _assert_one_line_error(
        _cli("analyze", str(log), "--spec-dir", str(specs), cwd=tmp_path), "zero.json"
    )
    (specs / "zero.json").unlink()
    (specs / "deep.json").write_text("[" * 100_000 + "]" * 100_000)
    _assert_one_line_error(
        _cli("analyze", str(log), "--spec-dir", str(specs), cwd=tmp_path), "nested too deeply"
    )


def test_the_size_limit_is_a_setting(
    tmp_path: Path, log: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``CANWATCH_MAX_INPUT_BYTES`` sets the limit for every command (8 MiB without)."""
    from canwatch.inputs import DEFAULT_MAX_BYTES, MAX_BYTES_ENV, max_input_bytes

    monkeypatch.delenv(MAX_BYTES_ENV, raising=False)
    assert max_input_bytes() == DEFAULT_MAX_BYTES == 8 * 1024 * 1024
    roster = tmp_path / "robot.toml"
    roster.write_text("# a comment\n" * 6000)  # 72,000 bytes, no devices
    monkeypatch.setenv(MAX_BYTES_ENV, "65536")
    with pytest.raises(InputFileError, match="over the limit of 65536"):
        read_input_file(roster, "roster")
    monkeypatch.setenv(MAX_BYTES_ENV, "lots")
    with pytest.raises(InputFileError, match="CANWATCH_MAX_INPUT_BYTES='lots'"):
        read_input_file(roster, "roster")
    monkeypatch.setenv(MAX_BYTES_ENV, "65536")
    _assert_one_line_error(
        _cli("analyze", str(log), "--roster", str(roster), cwd=tmp_path), "over the limit of 65536"
    )
    monkeypatch.setenv(MAX_BYTES_ENV, "100000")
    assert _cli("analyze", str(log), "--roster", str(roster), cwd=tmp_path).returncode == 0
