"""What the line-based readers (ASC, TRC) share: numbered lines a block at a time, bounded.

Lines come from :func:`canwatch.sources.readers._line_blocks` (a megabyte at a time, an
overlong line replaced by a marker, a last line without a newline marked as cut), so a
gigabyte of junk costs bounded memory and every line keeps its number.
"""

from __future__ import annotations

import io
from collections.abc import Iterator
from typing import Final

from canwatch.sources import readers

#: Lines handed to a parser at once: the block size of BlockLogReader.
BLOCK_LINES: Final = readers.BATCH_FRAMES


def numbered_blocks(file: io.BufferedIOBase) -> Iterator[tuple[int, list[bytes]]]:
    """(number of the block's first line, its lines) for the whole file."""
    number = 1
    for chunk in readers._line_blocks(file, cr_ends_line=True):
        for start in range(0, len(chunk), BLOCK_LINES):
            block = chunk[start : start + BLOCK_LINES]
            yield number, block
            number += len(block)


def special_line_reason(line: bytes) -> str | None:
    """The reason for a line that stands for an overlong or cut line, else None."""
    if line is readers._CUT_LINE:
        return readers.CUT_LINE_REASON
    if line is readers._LONG_LINE:
        return f"line longer than {readers.MAX_LINE_BYTES} bytes"
    return None


def shown(line: bytes, limit: int = 60) -> str:
    """A line as it may appear inside a reason (escaped later by canwatch.text)."""
    text = line.strip().decode("ascii", "replace")
    return text if len(text) <= limit else text[:limit] + "..."


def hex_bytes(tokens: list[bytes]) -> bytes | None:
    """Tokens of two hex digits each as bytes; None if any token is not one."""
    try:
        # fromhex takes whitespace only between whole bytes: "ABC D" is an error
        data = bytes.fromhex(b" ".join(tokens).decode("ascii"))
    except (ValueError, UnicodeDecodeError):
        return None
    return data if len(data) == len(tokens) else None
