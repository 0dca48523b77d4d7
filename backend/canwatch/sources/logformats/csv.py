"""python-can's CSV logs, read forgivingly (a bad row is counted, the rest is read).

Format facts from python-can's ``can/io/csv.py`` (its CSVWriter is what the round-trip
tests use): a header line, then one row per frame::

    timestamp,arbitration_id,extended,remote,error,dlc,data
    1483389946.197,0x00dadada,1,0,0,6,WzQyLCA5XQ==

``timestamp`` a decimal float, ``arbitration_id`` hex (``0x`` optional), the three
flags ``1``/``0``, ``dlc`` decimal, ``data`` base64. python-can's reader stops at the
first row it cannot split and drops characters that are not base64; here such a row is
a bad line with its number (never a frame with other data than was written), and
reading goes on. An id carrying SocketCAN's error flag (a CSV written from raw SocketCAN
ids) is an error frame, as in every canwatch reader. CSV has no channel: frames are on
``default_bus``.
"""

from __future__ import annotations

import binascii
import io
from collections.abc import Generator
from pathlib import Path
from typing import Final

from canwatch.frame import CAN_EFF_MASK, CAN_ERR_FLAG, CAN_SFF_MASK, Frame
from canwatch.sources import readers
from canwatch.sources.logformats.text import numbered_blocks, special_line_reason

_FLAGS: Final = {b"0": False, b"1": True}

BadLines = list[tuple[int, int, str]]


class CsvLogReader(readers.BlockLogReader):
    """python-can CSV logs; see the module docstring."""

    def __init__(self, path: Path, default_bus: str, *, gzipped: bool = False) -> None:
        super().__init__(path, default_bus)
        self._file: io.BufferedIOBase | None = readers._open_binary(path, gzipped)

    def close(self) -> None:
        file, self._file = self._file, None
        if file is not None:
            file.close()

    def _row(self, line: bytes) -> Frame | str:
        """The frame of a row, or the reason it is none."""
        fields = line.rstrip(b"\r").split(b",")
        if len(fields) != 7:
            return f"{len(fields)} columns where 7 were expected"
        stamp, ident, extended, remote, error, dlc_text, data_text = fields
        flags = (
            _FLAGS.get(extended.strip()),
            _FLAGS.get(remote.strip()),
            _FLAGS.get(error.strip()),
        )
        if None in flags:
            return "extended/remote/error must be 0 or 1"
        is_extended, is_remote, is_error = (bool(f) for f in flags)
        try:
            t = float(stamp)
            raw = int(ident, 16)
            dlc = int(dlc_text)
        except ValueError:
            return "bad timestamp, id or dlc"
        if not -1e15 < t < 1e15 or not 0 <= dlc <= 64 or raw < 0 or raw > 0xFFFFFFFF:
            return "timestamp, id or dlc out of range"
        try:
            data = binascii.a2b_base64(data_text.strip(), strict_mode=True)
        except binascii.Error:
            return "data is not base64"
        if raw & CAN_ERR_FLAG:
            is_error = True
        if is_error or is_extended:
            arbitration_id = raw & CAN_EFF_MASK
        else:
            if raw > CAN_SFF_MASK:
                return "standard id above 0x7FF"
            arbitration_id = raw
        # CSV has no FD flag, and python-can's reader makes no FD frame: neither do we
        return Frame(t, self.default_bus, arbitration_id, data, is_extended, is_error, is_remote,
                     False, False, dlc)  # fmt: skip

    def _blocks(self) -> Generator[tuple[list[Frame], BadLines], None, None]:
        file = self._file
        if file is None:
            return
        number = 0
        header = True
        try:
            for first, block in numbered_blocks(file):
                frames: list[Frame] = []
                bad: BadLines = []
                for number, line in enumerate(block, start=first):
                    if header:  # python-can writes one header line (and reads past it)
                        header = False
                        if line.strip().lower().startswith(b"timestamp"):
                            continue
                    if not line.strip():
                        continue
                    special = special_line_reason(line)
                    if special is not None:
                        bad.append((len(frames), number, special))
                        continue
                    row = self._row(line)
                    if isinstance(row, str):
                        bad.append((len(frames), number, row))
                    else:
                        frames.append(row)
                yield frames, bad
        except (OSError, EOFError, ValueError) as exc:
            self.stats.mark_truncated(f"after line {number}: {readers._describe_exception(exc)}")
        finally:
            self.close()
