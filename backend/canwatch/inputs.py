"""Reading the files a user points canwatch at (roster, DBC, frame specs): bounded, regular files only.

A roster of ``/dev/zero`` must not grow to gigabytes, a FIFO must not hang start-up,
and a symlink to a device file is no better than the device. :func:`read_input_file`
opens the path without blocking, checks it is a regular file (after following
symlinks), and reads at most ``max_bytes`` + 1 bytes, so whatever the path is, reading
it costs bounded time and memory. Every problem is an :class:`InputFileError` whose
message is one line naming the file.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import Final

#: Default size limit of one input file: a big robot's roster is a few kB, REV's
#: DBCs are under 100 kB, the largest frame-spec file is ~12 kB.
DEFAULT_MAX_BYTES: Final = 8 * 1024 * 1024
#: The environment variable that sets another limit (bytes), for every command.
MAX_BYTES_ENV: Final = "CANWATCH_MAX_INPUT_BYTES"
_MAX_BYTES_RANGE: Final = (1024, 1024 * 1024 * 1024)


class InputFileError(ValueError):
    """An input file cannot be used: one line that names it."""


def max_input_bytes() -> int:
    """The size limit in force: ``CANWATCH_MAX_INPUT_BYTES`` if set, else 8 MiB. Read
    when a file is read (never at import), so every command and test sees the same."""
    text = os.environ.get(MAX_BYTES_ENV, "").strip()
    if not text:
        return DEFAULT_MAX_BYTES
    low, high = _MAX_BYTES_RANGE
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not low <= value <= high:
        raise InputFileError(f"{MAX_BYTES_ENV}={text!r}: expected bytes, {low}..{high}")
    return value


def read_input_file(path: Path, what: str, max_bytes: int | None = None) -> bytes:
    """The bytes of the regular file ``path``; ``what`` names it in errors ("roster").

    ``max_bytes`` None: :func:`max_input_bytes`."""
    if max_bytes is None:
        max_bytes = max_input_bytes()
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0)
    try:
        fd = os.open(path, flags)  # O_NONBLOCK: opening a FIFO with no writer returns
    except OSError as exc:
        raise InputFileError(f"{path}: cannot read {what}: {exc.strerror or exc}") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            kind = "is a directory" if stat.S_ISDIR(info.st_mode) else "not a regular file"
            raise InputFileError(f"{path}: cannot read {what}: {kind}")
        if info.st_size > max_bytes:
            raise InputFileError(
                f"{path}: {what} is {info.st_size} bytes, over the limit of {max_bytes}"
            )
        chunks: list[bytes] = []
        size = 0
        while size <= max_bytes:  # the file may grow while it is read
            chunk = os.read(fd, min(1 << 20, max_bytes + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        if size > max_bytes:
            raise InputFileError(f"{path}: {what} is over the limit of {max_bytes} bytes")
        return b"".join(chunks)
    except OSError as exc:
        raise InputFileError(f"{path}: cannot read {what}: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
