"""Text from files and the bus made safe to print: no control characters reach a terminal or a log.

A log line, a DBC file or a bus name is data, not terminal input: an ESC sequence in
a ``.trc`` line must not recolour, move the cursor or retitle the user's terminal.
:func:`printable` replaces every control character (C0, DEL, C1) with a
visible escape (``\\x1b``), so the text stays readable and the bytes stay traceable.

:class:`PrintableStream` does the same for a whole stream: the CLI puts one in front
of stderr for the length of a command, so every message, warning and log line
(canwatch's, python-can's, uvicorn's), whoever prints it and whatever it quotes, is
escaped; only newlines and tabs pass. Escaping at the stream, not at each print, is
what makes "every string" true: a warning python-can prints itself is covered too.
"""

from __future__ import annotations

import contextlib
import re
import sys
from collections.abc import Iterator
from typing import Any, Final, TextIO

_CONTROL: Final = re.compile(r"[\x00-\x1f\x7f-\x9f]")
_CONTROL_BUT_LINES: Final = re.compile(r"[\x00-\x08\x0b-\x1f\x7f-\x9f]")


def _escape(match: re.Match[str]) -> str:
    return f"\\x{ord(match.group()):02x}"


def printable(text: str, max_chars: int | None = 200) -> str:
    """``text`` with control characters escaped, cut to ``max_chars`` (None: whole)."""
    if max_chars is not None and len(text) > max_chars:
        text = text[:max_chars] + "..."
    return _CONTROL.sub(_escape, text)


class PrintableStream:
    """A text stream whose writes have their control characters escaped (newlines and
    tabs kept); everything else is the wrapped stream's."""

    def __init__(self, stream: TextIO) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        self._stream.write(_CONTROL_BUT_LINES.sub(_escape, text))
        return len(text)

    def writelines(self, lines: Any) -> None:
        for line in lines:
            self.write(line)

    def __getattr__(self, name: str) -> Any:  # flush, fileno, isatty, encoding, ...
        return getattr(self._stream, name)


@contextlib.contextmanager
def printable_stderr() -> Iterator[None]:
    """``sys.stderr`` escaped for the duration (see :class:`PrintableStream`)."""
    original = sys.stderr
    if isinstance(original, PrintableStream):
        yield
        return
    sys.stderr = PrintableStream(original)
    try:
        yield
    finally:
        sys.stderr = original
