"""Synchronous CAN log readers, chosen by file suffix, that never raise mid-file.

Why not just ``can.LogReader``: its candump reader (a) marks a line as an error frame
only when the bus-error class bit 0x80 is set, so controller (0x04) and bus-off (0x40)
error frames come back as ordinary frames with ids that look like FRC broadcasts, (b)
dies on the first bad line, and (c) is the slowest part of ``canwatch analyze`` on a
million-frame log. So ``.log`` (candump ``-L``) gets its own forgiving, fast parser,
and so do ASC, TRC, BLF, CSV, REVLOG and pcap/pcapng (``canwatch.sources.logformats``):
a bad line or record is counted with its line number or byte offset and skipped,
reading goes on, and a file that ends in damage (robot lost power while logging, a cut
copy) keeps every frame before it and records why it stopped. SQLite (``.db``) and
``.mf4`` go through python-can's readers, with python-can's warnings captured as
counted bad lines (never printed raw).

Every format except ``.db`` and ``.mf4`` may also be gzip-compressed
(``robot.log.gz``); those two need a real file to open.

Bus names: candump lines carry the interface name, which is used as is. ASC, BLF and
TRC only keep a channel *number*; channel n (1-based in the file) becomes ``can{n-1}``,
the SocketCAN naming python-can's own candump writer uses for integer channels, so a
can0/can1 log converted to BLF and back keeps its bus names. Formats without a channel
(CSV, SQLite, REVLOG version 1) use ``default_bus``.

Why one long module: every reader shares the counted-skip and stop-early rules and
the ``LogReader`` batching; one reader per format sits below them.
"""

from __future__ import annotations

import binascii
import dataclasses
import gzip
import io
import logging
import os
import sqlite3
import stat
from abc import ABC, abstractmethod
from collections.abc import Callable, Generator, Iterator
from dataclasses import dataclass, field
from itertools import islice
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Final, Protocol, cast

from canwatch.frame import CAN_EFF_MASK, CAN_ERR_FLAG, CAN_SFF_MASK, Frame

if TYPE_CHECKING:  # python-can is imported when a non-candump log is opened (~0.1 s)
    import can
    from can.io.generic import MessageReader

logger = logging.getLogger(__name__)

#: Suffixes :func:`open_log` accepts (each also with ``.gz`` appended, except those in
#: NO_GZIP_SUFFIXES).
SUPPORTED_SUFFIXES: Final = (
    ".log",
    ".asc",
    ".blf",
    ".trc",
    ".revlog",
    ".pcap",
    ".pcapng",
    ".mf4",
    ".csv",
    ".db",
)
#: Formats whose library needs a real file: gunzip them first.
NO_GZIP_SUFFIXES: Final = (".db", ".mf4")
GZIP_SUFFIX: Final = ".gz"

#: How many bad lines keep their line number and reason (the count is always exact).
MAX_BAD_LINE_SAMPLES: Final = 20

#: A candump line is under 200 bytes even for a 64-byte CAN FD frame; anything longer
#: than this is junk and is skipped without holding it in memory.
MAX_LINE_BYTES: Final = 4096

#: Distinct interface names one candump log may use (a robot has a handful of buses);
#: lines naming more are bad lines.
MAX_BUSES_PER_LOG: Final = 64

_CHUNK_BYTES: Final = 1 << 20
_GZIP_MAGIC: Final = b"\x1f\x8b"
_SQLITE_MAGIC: Final = b"SQLite format 3\x00"

# Caches keyed by the raw token: a robot has a few hundred distinct ids and a handful
# of buses, so validating each distinct token once and looking it up afterwards is the
# main reason this parser is fast. Capped so a file of junk cannot grow them forever.
_MAX_CACHED_TOKENS: Final = 8192

_CANFD_BRS: Final = 0x01
_CANFD_ESI: Final = 0x02
_CANFD_FDF: Final = 0x04  # newer kernels set it on every FD frame; carries no information
_CANFD_FLAGS: Final = _CANFD_BRS | _CANFD_ESI | _CANFD_FDF
_CANFD_LENGTHS: Final = frozenset((0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64))
# FD flags digit -> bitrate switch, for the fast path (ESI is not kept in a Frame).
_FD_FAST_FLAGS: Final = {
    f"{flags:X}".encode(): bool(flags & _CANFD_BRS) for flags in range(_CANFD_FLAGS + 1)
}
_HEX_DIGITS: Final = b"0123456789abcdefABCDEF"
_DIRECTIONS: Final = frozenset((b"R", b"T", b"r", b"t"))  # python-can's writer appends one

# Stands in for a line longer than MAX_LINE_BYTES; compared by identity, so it must not
# be one of CPython's shared empty/one-byte bytes objects.
_LONG_LINE: Final = bytes(bytearray(b"\x00long line\x00"))
# Stands in for a last line without a newline (see _line_blocks); same rules.
_CUT_LINE: Final = bytes(bytearray(b"\x00cut line\x00"))
CUT_LINE_REASON: Final = "no newline at the end of the file: last line cut short, skipped"
COMMENT_LINE_REASON: Final = "comment line: candump writes none, so it is not part of the log"


#: Frames per list from :meth:`LogReader.batches` for readers without a faster path.
BATCH_FRAMES: Final = 1024

# The candump fast path builds Frames field by field (see CandumpLogReader._blocks);
# a field added to Frame must be set there too, so a mismatch fails at import.
_FRAME_FIELDS: Final = (
    "timestamp",
    "bus",
    "arbitration_id",
    "data",
    "is_extended",
    "is_error",
    "is_remote",
    "is_fd",
    "bitrate_switch",
    "dlc",
)
if tuple(f.name for f in dataclasses.fields(Frame)) != _FRAME_FIELDS:  # pragma: no cover
    raise ImportError("canwatch.frame.Frame changed: update CandumpLogReader._blocks")


class LogOpenError(Exception):
    """A log file could not be opened; the message is one line, fit for the CLI."""


@dataclass
class LogReadStats:
    """What reading one log found besides frames.

    ``bad_lines`` counts every line (text formats) or record / object (binary formats)
    that is not a frame and should have been one; ``bad_line_samples`` keeps the first
    MAX_BAD_LINE_SAMPLES as (position, reason), the position being a line number or,
    when ``position`` is ``"offset"``, a byte offset in the file. ``other_records``
    counts records that are valid but carry no frame (ASC status lines, TRC hardware
    status, REVLOG robot state): skipped, counted, not bad. ``notes`` are what the file
    says about itself that a user must hear (a logger that dropped frames).

    ``truncated`` means the file ended in damage (cut short, corrupt block, I/O error):
    every frame before it was delivered and ``error`` says what stopped the reader.
    While a log is being read, ``frames`` advances a block (up to BATCH_FRAMES
    lines) at a time; it is exact once iteration ends.
    """

    frames: int = 0
    bad_lines: int = 0
    bad_line_samples: list[tuple[int, str]] = field(default_factory=list)
    truncated: bool = False
    error: str | None = None
    position: str = "line"
    other_records: int = 0
    notes: list[str] = field(default_factory=list)

    def add_bad_line(self, line_number: int, reason: str) -> None:
        self.bad_lines += 1
        if len(self.bad_line_samples) < MAX_BAD_LINE_SAMPLES:
            self.bad_line_samples.append((line_number, reason))

    def mark_truncated(self, reason: str) -> None:
        self.truncated = True
        self.error = reason

    def add_note(self, note: str) -> None:
        if len(self.notes) < MAX_BAD_LINE_SAMPLES:
            self.notes.append(note)

    def where(self, position: int) -> str:
        """``line 12`` or ``byte 4096``: how a sample's position reads to a person."""
        return f"byte {position}" if self.position == "offset" else f"line {position}"

    @property
    def mostly_bad(self) -> bool:
        """More bad lines than frames: the file is mostly not what its suffix says."""
        return self.bad_lines > self.frames


def no_frames_message(path: Path, stats: LogReadStats) -> str:
    """The one-line error for a log in which no frame could be read (escaped)."""
    from canwatch.text import printable

    unit = "records" if stats.position == "offset" else "lines"
    why = stats.error or (f"{stats.bad_lines} bad {unit}" if stats.bad_lines else "no frames in it")
    first = ""
    if stats.bad_line_samples:
        where, reason = stats.bad_line_samples[0]
        first = f"; first at {stats.where(where)}: {reason}"
    return printable(f"{path}: no CAN frame could be read ({why}{first})", None)


class LogReader(ABC):
    """One pass over one log file: iterate it once for :class:`Frame` objects.

    The file is opened by :func:`open_log` (so open errors surface there) and closed
    when iteration ends or :meth:`close` is called. Iteration never raises because of
    file content; damage ends it early and is recorded in :attr:`stats`.
    """

    def __init__(self, path: Path, default_bus: str) -> None:
        self.path = path
        self.default_bus = default_bus
        self.stats = LogReadStats()
        self._started = False

    def __iter__(self) -> Iterator[Frame]:
        self._start()
        return self._frames()

    def batches(self) -> Iterator[list[Frame]]:
        """The same frames as iteration, as lists of consecutive frames (any length).

        For bulk consumers (``canwatch analyze``): the candump reader hands over a
        block of up to BATCH_FRAMES lines at a time, which saves a generator step per
        frame. A reader
        is read once, by either ``iter()`` or ``batches()``. ``stats`` may run up to a
        block ahead of the frames delivered; with ``iter()`` it never runs ahead.
        """
        self._start()
        return self._batches()

    def _start(self) -> None:
        if self._started:
            raise RuntimeError(f"{self.path.name} was already read; open it again")
        self._started = True

    @abstractmethod
    def _frames(self) -> Iterator[Frame]:
        """Yield frames; record damage in ``self.stats`` instead of raising."""

    def _batches(self) -> Iterator[list[Frame]]:
        """Lists of up to BATCH_FRAMES frames from ``_frames`` (override to go faster)."""
        frames = self._frames()
        while batch := list(islice(frames, BATCH_FRAMES)):
            yield batch

    @abstractmethod
    def close(self) -> None:
        """Release the file; safe to call twice."""

    def __enter__(self) -> LogReader:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def open_log(path: str | os.PathLike[str], default_bus: str = "can0") -> LogReader:
    """Open a CAN log for reading, choosing the reader by suffix.

    Raises :class:`LogOpenError` if the file is missing, unreadable, not a regular
    file, of an unknown format, or not what its suffix claims.
    """
    log_path = Path(path)
    suffix, gzipped = _log_format(log_path)
    try:
        st = log_path.stat()
    except FileNotFoundError:
        raise LogOpenError(f"{log_path}: no such file") from None
    except PermissionError:
        raise LogOpenError(f"{log_path}: permission denied") from None
    except OSError as exc:
        raise LogOpenError(f"{log_path}: cannot open ({exc.strerror or exc})") from None
    if not stat.S_ISREG(st.st_mode):
        raise LogOpenError(f"{log_path}: not a regular file")
    try:
        reader_class = _reader_class(suffix)
        if reader_class is None:
            return PythonCanLogReader(log_path, default_bus, suffix=suffix, gzipped=gzipped)
        return reader_class(log_path, default_bus, gzipped=gzipped)
    except LogOpenError:
        raise
    except PermissionError:
        raise LogOpenError(f"{log_path}: permission denied") from None
    except OSError as exc:
        raise LogOpenError(f"{log_path}: cannot open ({exc.strerror or exc})") from None


class _ReaderClass(Protocol):
    def __call__(self, path: Path, default_bus: str, *, gzipped: bool = False) -> LogReader: ...


def _reader_class(suffix: str) -> _ReaderClass | None:
    """Our reader for a suffix; None for the formats read through python-can."""
    if suffix == ".log":
        return CandumpLogReader
    if suffix == ".asc":
        from canwatch.sources.logformats.asc import AscLogReader

        return AscLogReader
    if suffix == ".trc":
        from canwatch.sources.logformats.trc import TrcLogReader

        return TrcLogReader
    if suffix == ".blf":
        from canwatch.sources.logformats.blf import BlfLogReader

        return BlfLogReader
    if suffix == ".revlog":
        from canwatch.sources.logformats.revlog import RevlogReader

        return RevlogReader
    if suffix in (".pcap", ".pcapng"):
        from canwatch.sources.logformats.pcap import PcapLogReader

        return PcapLogReader
    if suffix == ".csv":
        from canwatch.sources.logformats.csv import CsvLogReader

        return CsvLogReader
    return None


def _log_format(path: Path) -> tuple[str, bool]:
    """(format suffix, gzipped) from the file name; LogOpenError if unsupported."""
    suffixes = [s.lower() for s in path.suffixes]
    supported = ", ".join(SUPPORTED_SUFFIXES)
    gzipped = bool(suffixes) and suffixes[-1] == GZIP_SUFFIX
    if gzipped:
        suffixes.pop()
    suffix = suffixes[-1] if suffixes else ""
    if suffix not in SUPPORTED_SUFFIXES:
        shown = "".join(path.suffixes) or "(none)"
        raise LogOpenError(
            f"{path}: unknown log format {shown!r}; supported: {supported} "
            f"(each also as {GZIP_SUFFIX}, except {', '.join(NO_GZIP_SUFFIXES)})"
        )
    if gzipped and suffix in NO_GZIP_SUFFIXES:
        raise LogOpenError(f"{path}: a {suffix} log cannot be read gzipped; gunzip it first")
    return suffix, gzipped


def _open_binary(path: Path, gzipped: bool) -> io.BufferedIOBase:
    """Open raw or gzip bytes; a file claiming .gz must carry the gzip magic."""
    if not gzipped:
        return path.open("rb")
    with path.open("rb") as probe:
        if probe.read(2) != _GZIP_MAGIC:
            raise LogOpenError(f"{path}: not a gzip file")
    # From the path, not a file object: GzipFile closes only files it opened itself.
    return gzip.GzipFile(path, mode="rb")


def _describe_exception(exc: BaseException) -> str:
    text = str(exc)
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


# --------------------------------------------------------------------------- candump


class BlockLogReader(LogReader):
    """A reader whose ``_blocks()`` hands over a block of frames at a time.

    Each block is (frames, bad lines), a bad line being (number of frames before it in
    the block, position, reason); damage is recorded in ``stats`` by ``_blocks``.
    Iteration delivers frame by frame with bad lines recorded where they were in the
    file; ``batches()`` hands over whole blocks.
    """

    def _frames(self) -> Iterator[Frame]:
        # Frame by frame, bad lines recorded where they were in the file, so a consumer
        # reading stats while iterating (a paced replay) never sees them early.
        stats = self.stats
        blocks = self._blocks()
        try:
            for frames, bad_lines in blocks:
                delivered = 0  # published per block (and when iteration stops early)
                try:
                    for index, line_number, reason in bad_lines:
                        for frame in frames[delivered:index]:
                            delivered += 1
                            yield frame
                        stats.add_bad_line(line_number, reason)
                    for frame in frames[delivered:]:
                        delivered += 1
                        yield frame
                finally:
                    stats.frames += delivered
        finally:
            blocks.close()

    def _batches(self) -> Iterator[list[Frame]]:
        stats = self.stats
        blocks = self._blocks()
        try:
            for frames, bad_lines in blocks:
                for _, line_number, reason in bad_lines:
                    stats.add_bad_line(line_number, reason)
                stats.frames += len(frames)
                if frames:
                    yield frames
        finally:
            blocks.close()

    @abstractmethod
    def _blocks(self) -> Generator[tuple[list[Frame], list[tuple[int, int, str]]], None, None]:
        """Per block of the file: its frames and its bad lines (see the class)."""


class CandumpLogReader(BlockLogReader):
    """candump ``-L`` lines: ``(1700000000.123456) can0 01011840#B84E0EBC000000FF``."""

    def __init__(self, path: Path, default_bus: str, *, gzipped: bool = False) -> None:
        super().__init__(path, default_bus)
        self._file: io.BufferedIOBase | None = _open_binary(path, gzipped)

    def close(self) -> None:
        file, self._file = self._file, None
        if file is not None:
            file.close()

    def _blocks(self) -> Generator[tuple[list[Frame], list[tuple[int, int, str]]], None, None]:
        """Per block of the file: its frames, and its bad lines as (number of frames
        before it in the block, line number, reason). Damage is recorded in stats."""
        file = self._file
        if file is None:
            return
        stats = self.stats
        ids: dict[bytes, tuple[int, bool, bool]] = {}
        buses: dict[bytes, str] = {}
        unhexlify = binascii.unhexlify
        new_frame = Frame.__new__
        line_number = 0
        try:
            for chunk_lines in _line_blocks(file):
                # A block is at most BATCH_FRAMES lines: its frames, consumed before the
                # next block is parsed, die young, which keeps the cyclic GC cheap.
                for start in range(0, len(chunk_lines), BATCH_FRAMES):
                    block = chunk_lines[start : start + BATCH_FRAMES]
                    fast = _plain_block(block, ids, buses)
                    if fast is not None:
                        line_number += len(block)
                        yield fast, []
                        continue
                    frames: list[Frame] = []
                    bad_lines: list[tuple[int, int, str]] = []
                    append = frames.append
                    for line in block:
                        line_number += 1
                        parts = line.split()
                        # Fast path, inlined because it runs a million times per log: a
                        # classic frame whose id and bus tokens were already validated by
                        # _parse_candump_fields (only valid tokens enter the caches). Any
                        # doubt falls through to that function, which has the full grammar
                        # and the reasons; tests check both paths agree.
                        if len(parts) == 3:
                            stamp, bus_token, body = parts
                            id_token, hash_mark, payload = body.partition(b"#")
                            ident = ids.get(id_token)
                            bus = buses.get(bus_token)
                            if (
                                ident is not None
                                and bus is not None
                                and hash_mark
                                and stamp[0] == 40  # "("
                                and stamp[-1] == 41  # ")"
                            ):
                                try:
                                    timestamp = float(stamp[1:-1])
                                    if payload[:1] == b"#":
                                        brs = _FD_FAST_FLAGS.get(payload[1:2])
                                        data = unhexlify(payload[2:])
                                        if (
                                            brs is not None
                                            and len(data) in _CANFD_LENGTHS
                                            and -1e15 < timestamp < 1e15
                                        ):
                                            append(
                                                Frame(
                                                    timestamp,
                                                    bus,
                                                    ident[0],
                                                    data,
                                                    ident[1],
                                                    ident[2],
                                                    False,
                                                    True,
                                                    brs,
                                                )
                                            )
                                            continue
                                    else:
                                        data = unhexlify(payload)
                                        if len(data) <= 8 and -1e15 < timestamp < 1e15:
                                            # Frame(timestamp, bus, id, data, ext, err) without
                                            # the dataclass __init__ (a third of the cost of
                                            # a line): every field set, as the _FRAME_FIELDS check
                                            # makes sure at import.
                                            frame = new_frame(Frame)
                                            frame.timestamp = timestamp
                                            frame.bus = bus
                                            frame.arbitration_id = ident[0]
                                            frame.data = data
                                            frame.is_extended = ident[1]
                                            frame.is_error = ident[2]
                                            frame.is_remote = False
                                            frame.is_fd = False
                                            frame.bitrate_switch = False
                                            frame.dlc = len(data)
                                            append(frame)
                                            continue
                                except ValueError:  # binascii.Error too: remote, junk
                                    pass
                        elif not parts:
                            continue  # blank lines are not bad
                        try:
                            append(_parse_candump_fields(parts, ids, buses))
                        except _BadLine as bad:
                            if bad.reason is not None:
                                reason = _bad_line_reason(line, bad.reason)
                                bad_lines.append((len(frames), line_number, reason))
                    yield frames, bad_lines
        except (OSError, EOFError, ValueError) as exc:
            # I/O error or damaged gzip stream (zlib.error, BadGzipFile, EOFError on a
            # cut .gz): keep what was read.
            stats.mark_truncated(f"after line {line_number}: {_describe_exception(exc)}")
        finally:
            self.close()


# ------------------------------------------------------------ candump: whole blocks
# A block of plain lines, the whole of a robot's log: "(%010d.%06d) bus id#data" with a
# classic payload (0..8 bytes), id and bus tokens already in the caches. The line loop
# above parses such a line in ~2.7 us, a fifth of it float() of the timestamp (17
# digits: CPython's correctly rounded strtod takes its slow path). _plain_block parses
# the block without it and reads the timestamps all at once with numpy:
#
#     "(1773502200.000352)"  cols 0 and 18 parens, 11 the dot, the rest 16 digits
#     N = 1773502200000352   the digits as one integer (int64)
#     t = N / 1e6            exactly float("1773502200.000352"): N < 2**53 and 1e6
#                            are exact doubles, so the one IEEE division is the
#                            correctly rounded decimal (Clinger's fast path)
#
# Any other line (new id or bus token, FD, remote, comment, bad line, odd timestamp)
# makes it return None and the block goes through the line loop, which has the full
# grammar: the same frames either way (tests check both paths agree).

_STAMP_LENGTH: Final = 19
_STAMP_DIGITS: Final = (*range(1, 11), *range(12, 18))


def _plain_block(
    lines: list[bytes],
    ids: dict[bytes, tuple[int, bool, bool]],
    buses: dict[bytes, str],
) -> list[Frame] | None:
    """The frames of a block of plain lines, or None if any line is not one (above)."""
    if len(lines) < 64:  # numpy's fixed cost; the line loop is as fast here
        return None
    unhexlify = binascii.unhexlify
    new_frame = Frame.__new__
    frames: list[Frame] = []
    stamps: list[bytes] = []
    append = frames.append
    add_stamp = stamps.append
    for line in lines:
        parts = line.split()
        if len(parts) != 3:
            return None
        stamp, bus_token, body = parts
        id_token, hash_mark, payload = body.partition(b"#")
        ident = ids.get(id_token)
        bus = buses.get(bus_token)
        if ident is None or bus is None or not hash_mark or len(stamp) != _STAMP_LENGTH:
            return None
        try:
            data = unhexlify(payload)
        except ValueError:  # binascii.Error: FD, remote, len8_dlc suffix, junk
            return None
        if len(data) > 8:
            return None
        # as in _blocks: every field set (the timestamp below), no dataclass __init__
        frame = new_frame(Frame)
        frame.bus = bus
        frame.arbitration_id = ident[0]
        frame.data = data
        frame.is_extended = ident[1]
        frame.is_error = ident[2]
        frame.is_remote = False
        frame.is_fd = False
        frame.bitrate_switch = False
        frame.dlc = len(data)
        append(frame)
        add_stamp(stamp)
    times = _stamp_times(stamps)
    if times is None:
        return None
    for frame, t in zip(frames, times, strict=True):
        frame.timestamp = t
    return frames


def _stamp_times(stamps: list[bytes]) -> list[float] | None:
    """float(s[1:-1]) of each 19-byte stamp "(dddddddddd.dddddd)", or None if any is
    not of that form or past 2**53 microseconds (see above)."""
    import numpy as np

    table = np.frombuffer(b"".join(stamps), np.uint8).reshape(len(stamps), _STAMP_LENGTH)
    digits = table[:, _STAMP_DIGITS] - np.uint8(48)  # a non-digit wraps above 9
    if (
        (digits > 9).any()
        or (table[:, 0] != 40).any()  # "("
        or (table[:, 11] != 46).any()  # "."
        or (table[:, 18] != 41).any()  # ")"
    ):
        return None
    micros = digits.astype(np.int64) @ (10 ** np.arange(15, -1, -1, dtype=np.int64))
    if int(micros.max()) > 2**53:
        return None
    times: list[float] = (micros / 1e6).tolist()
    return times


class _BadLine(Exception):
    """A line that is not a frame; ``reason`` None means skip it silently (comment)."""

    def __init__(self, reason: str | None) -> None:
        super().__init__(reason)
        self.reason = reason


def _bad_line_reason(line: bytes, reason: str) -> str:
    if line is _CUT_LINE:
        return CUT_LINE_REASON
    if line is _LONG_LINE or len(line) > MAX_LINE_BYTES:
        return f"line longer than {MAX_LINE_BYTES} bytes"
    return reason


def _line_blocks(file: io.BufferedIOBase, cr_ends_line: bool = False) -> Iterator[list[bytes]]:
    """Lines (without newline) a megabyte at a time; an overlong line becomes _LONG_LINE.

    Reading big chunks and splitting them is far faster than line iteration, and it
    bounds memory: a gigabyte with no newline is skipped, not loaded. ``read1`` (at
    most one underlying read) rather than ``read``: on a cut ``.gz``, ``read`` raises
    and drops the whole partly decompressed chunk, ``read1`` hands it over first.
    """
    tail = b""
    in_long_line = False
    while True:
        chunk = file.read1(_CHUNK_BYTES)
        if not chunk:
            break
        lines = chunk.split(b"\n")
        if in_long_line:
            if len(lines) == 1:
                continue  # still inside the overlong line
            del lines[0]  # its end; the line was already reported
            in_long_line = False
        elif tail:
            lines[0] = tail + lines[0]
        tail = lines.pop()
        if len(tail) > MAX_LINE_BYTES:
            lines.append(_LONG_LINE)
            tail = b""
            in_long_line = True
        if lines:
            yield lines
    if tail.strip():
        # No newline at the end: the writer was cut off mid-line (power loss, disk
        # full, a partial copy), and a cut line can still parse, as a frame with
        # fewer data bytes than were sent. Writers end every line, so skip it, counted.
        # ``cr_ends_line``: in the CRLF formats (TRC, ASC from Windows tools) a file cut
        # between the CR and the LF still holds the whole line.
        yield [tail] if cr_ends_line and tail.endswith(b"\r") else [_CUT_LINE]


def parse_candump_line(line: str | bytes) -> Frame:
    """Parse one candump ``-L`` line; ValueError with the reason if it is not a frame."""
    raw = line.encode("utf-8", "surrogateescape") if isinstance(line, str) else line
    parts = raw.split()
    if not parts:
        raise ValueError("blank line")
    try:
        return _parse_candump_fields(parts, {}, {})
    except _BadLine as bad:
        raise ValueError(bad.reason or "comment line") from None


def _parse_candump_fields(
    parts: list[bytes],
    ids: dict[bytes, tuple[int, bool, bool]],
    buses: dict[bytes, str],
) -> Frame:
    """The candump grammar; raises _BadLine. Ordered so a plain data frame is cheapest."""
    if len(parts) != 3:
        first = parts[0]
        if first[:1] == b"#" or first[:2] == b"//":
            # candump writes no comment lines: a human or another tool added this one
            raise _BadLine(COMMENT_LINE_REASON)
        if len(parts) == 4 and parts[3] in _DIRECTIONS:
            del parts[3]
        else:
            raise _BadLine("expected '(timestamp) interface id#data'")
    stamp, bus_token, body = parts

    if stamp[:1] != b"(" or stamp[-1:] != b")":
        raise _BadLine("timestamp not in parentheses")
    try:
        timestamp = float(stamp[1:-1])
    except ValueError:
        raise _BadLine("bad timestamp") from None
    if not -1e15 < timestamp < 1e15:  # also rejects nan and inf
        raise _BadLine("bad timestamp")

    bus = buses.get(bus_token)
    if bus is None:
        if len(buses) >= MAX_BUSES_PER_LOG:
            # every name becomes a bus with its own state in the monitor: a damaged
            # or hostile log must not create them without bound
            raise _BadLine(f"more than {MAX_BUSES_PER_LOG} interface names in one log")
        bus = _check_bus_name(bus_token)
        buses[bus_token] = bus

    sep = body.find(b"#")
    if sep < 0:
        raise _BadLine("missing '#' between id and data")
    id_token = body[:sep]
    ident = ids.get(id_token)
    if ident is None:
        ident = _check_id(id_token)
        if len(ids) < _MAX_CACHED_TOKENS:
            ids[id_token] = ident
    arbitration_id, is_extended, is_error = ident

    payload = body[sep + 1 :]
    kind = payload[:1]
    if kind == b"#":
        return _parse_fd(timestamp, bus, ident, payload)
    if kind == b"R" or kind == b"r":
        return _parse_remote(timestamp, bus, ident, payload)
    try:
        data = binascii.unhexlify(payload)
    except binascii.Error:
        data = _parse_odd_classic_payload(payload)
    if len(data) > 8:
        raise _BadLine("classic CAN data longer than 8 bytes")
    return Frame(timestamp, bus, arbitration_id, data, is_extended, is_error)


def _check_bus_name(token: bytes) -> str:
    try:
        name = token.decode("ascii")
    except UnicodeDecodeError:
        raise _BadLine("interface name is not ASCII") from None
    if not name.isprintable():
        raise _BadLine("interface name has control characters")
    return name


def _check_id(token: bytes) -> tuple[int, bool, bool]:
    """(arbitration id, extended, error frame) for an id token, validated once."""
    if len(token) not in (3, 8):
        raise _BadLine("id must be 3 (standard) or 8 (extended) hex digits")
    if token.translate(None, _HEX_DIGITS):
        raise _BadLine("id is not hex")
    value = int(token, 16)
    if len(token) == 3:
        if value > CAN_SFF_MASK:
            raise _BadLine("standard id above 0x7FF")
        return value, False, False
    if value & CAN_ERR_FLAG:
        if value & ~(CAN_ERR_FLAG | CAN_EFF_MASK):
            raise _BadLine("error frame id has other flag bits set")
        # SocketCAN error frame: the low bits are the error class (0x04 controller,
        # 0x40 bus-off, 0x80 bus error, 0x100 restarted, ...), not a device id.
        return value & CAN_EFF_MASK, True, True
    if value > CAN_EFF_MASK:
        raise _BadLine("extended id has flag bits set")
    return value, True, False


def _unhex(text: bytes) -> bytes:
    try:
        return binascii.unhexlify(text)
    except binascii.Error:
        if len(text) % 2:
            raise _BadLine("odd number of hex digits in data") from None
        raise _BadLine("data is not hex") from None


def _parse_odd_classic_payload(payload: bytes) -> bytes:
    """Data that failed the fast path: the ``_<len8_dlc>`` suffix, or a bad line."""
    data_text, underscore, dlc_text = payload.partition(b"_")
    if underscore:
        # can-utils writes 8 data bytes plus "_9".."_F" for a raw DLC above 8.
        data = _unhex(data_text)
        if len(data) != 8 or len(dlc_text) != 1 or dlc_text not in b"9ABCDEFabcdef":
            raise _BadLine("bad raw DLC suffix")
        return data
    return _unhex(payload)


def _parse_fd(timestamp: float, bus: str, ident: tuple[int, bool, bool], payload: bytes) -> Frame:
    arbitration_id, is_extended, is_error = ident
    flags_text = payload[1:2]
    if not flags_text or flags_text not in b"0123456789ABCDEFabcdef":
        raise _BadLine("CAN FD frame without a flags digit")
    flags = int(flags_text, 16)
    if flags & ~_CANFD_FLAGS:
        raise _BadLine("unknown CAN FD flags")
    data = _unhex(payload[2:])
    if len(data) not in _CANFD_LENGTHS:
        raise _BadLine(f"CAN FD length {len(data)} is not a valid FD length")
    return Frame(
        timestamp,
        bus,
        arbitration_id,
        data,
        is_extended,
        is_error,
        False,
        True,
        bool(flags & _CANFD_BRS),
    )


def _parse_remote(
    timestamp: float, bus: str, ident: tuple[int, bool, bool], payload: bytes
) -> Frame:
    arbitration_id, is_extended, is_error = ident
    dlc_text = payload[1:]
    if not dlc_text:
        dlc = 0
    elif len(dlc_text) == 1 and dlc_text in b"012345678":
        dlc = int(dlc_text)
    else:
        raise _BadLine("bad remote frame DLC")
    return Frame(timestamp, bus, arbitration_id, b"", is_extended, is_error, True, dlc=dlc)


# ------------------------------------------------------------------------ python-can


def bus_name_for_channel(channel: object, default_bus: str) -> str:
    """The canwatch bus name for a python-can message channel (see module docstring)."""
    if channel is None or channel == "":
        return default_bus
    if isinstance(channel, int):
        return f"can{channel}"
    return str(channel)


def frame_from_message(msg: can.Message, bus: str) -> Frame:
    """Convert a python-can message, recognising error frames by flag or id bit."""
    arbitration_id = int(msg.arbitration_id)
    is_error = bool(msg.is_error_frame)
    if arbitration_id & CAN_ERR_FLAG:
        # Readers that pass the raw SocketCAN id through leave the class in the low bits.
        is_error = True
    if is_error or msg.is_extended_id:
        arbitration_id &= CAN_EFF_MASK
    else:
        arbitration_id &= CAN_SFF_MASK
    data = bytes(msg.data) if msg.data is not None else b""
    return Frame(
        float(msg.timestamp),
        bus,
        arbitration_id,
        data,
        bool(msg.is_extended_id),
        is_error,
        bool(msg.is_remote_frame),
        bool(msg.is_fd),
        bool(msg.bitrate_switch),
        int(msg.dlc),
    )


class PythonCanLogReader(LogReader):
    """SQLite and MF4 logs through python-can's readers.

    python-can's readers report odd lines through the ``can`` logger; while one of
    them runs, :class:`_CapturedWarnings` takes those records: each warning is a
    counted bad line with its reason (escaped when printed), never raw text on the
    user's terminal. MF4 needs asammdf (``pip install canwatch[mf4]``).
    """

    def __init__(self, path: Path, default_bus: str, *, suffix: str, gzipped: bool = False) -> None:
        super().__init__(path, default_bus)
        self.suffix = suffix
        self.gzipped = gzipped
        self._reader: MessageReader | None = self._open_reader()

    def _open_reader(self) -> MessageReader:
        if self.suffix == ".db":
            return _open_sqlite(self.path)
        return _open_mf4(self.path)

    def close(self) -> None:
        reader, self._reader = self._reader, None
        if reader is not None:
            try:
                reader.stop()
            except Exception:  # closing a damaged file must not mask the real story
                logger.debug("closing %s failed", self.path, exc_info=True)

    def _frames(self) -> Iterator[Frame]:
        stats = self.stats
        default_bus = self.default_bus
        names: dict[object, str] = {}
        # a warning's position is the number of frames read before it (no lines here)
        captured = _CapturedWarnings(stats, lambda: stats.frames)
        try:
            with captured:
                reader = self._reader
                if reader is None:
                    return
                try:
                    for msg in reader:
                        channel = msg.channel
                        bus = names.get(channel)
                        if bus is None:
                            if len(names) >= MAX_BUSES_PER_LOG:
                                captured.bad(f"more than {MAX_BUSES_PER_LOG} channels in one log")
                                continue
                            bus = bus_name_for_channel(channel, default_bus)
                            names[channel] = bus
                        frame = frame_from_message(msg, bus)
                        stats.frames += 1
                        yield frame
                except Exception as exc:
                    stats.mark_truncated(f"after {stats.frames} frames: {_describe_exception(exc)}")
                    return
        finally:
            self.close()


class _CapturedWarnings(logging.Handler):
    """While a python-can reader runs: its ``can.*`` warnings become counted bad lines.

    The ``can`` logger stops propagating meanwhile, so nothing reaches the terminal
    raw; ``position`` gives the current line (or frame count) for the sample.
    """

    def __init__(self, stats: LogReadStats, position: Callable[[], int]) -> None:
        super().__init__(logging.WARNING)
        self._stats = stats
        self._position = position
        self._logger = logging.getLogger("can")
        self._propagate = True

    def emit(self, record: logging.LogRecord) -> None:
        try:
            message = record.getMessage()
        except Exception:  # a record whose arguments do not format
            message = str(record.msg)
        self.bad(f"python-can: {message}")

    def bad(self, reason: str) -> None:
        from canwatch.text import printable

        self._stats.add_bad_line(self._position(), printable(reason))

    def __enter__(self) -> _CapturedWarnings:
        self._propagate = self._logger.propagate
        self._logger.addHandler(self)
        self._logger.propagate = False
        return self

    def __exit__(self, *exc: object) -> None:
        self._logger.removeHandler(self)
        self._logger.propagate = self._propagate


def _open_mf4(path: Path) -> MessageReader:
    import importlib.util

    if importlib.util.find_spec("asammdf") is None:
        raise LogOpenError(f"{path}: reading .mf4 needs asammdf: pip install 'canwatch[mf4]'")
    import can

    try:
        return cast("MessageReader", can.MF4Reader(str(path)))
    except Exception as exc:
        raise LogOpenError(f"{path}: unreadable MF4 file ({_describe_exception(exc)})") from None


def _open_sqlite(path: Path) -> MessageReader:
    with path.open("rb") as probe:
        if probe.read(len(_SQLITE_MAGIC)) != _SQLITE_MAGIC:
            raise LogOpenError(f"{path}: not an SQLite database")
    try:
        # Read-only URI: a plain connect() would create the file if it vanished.
        connection = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True)
        try:
            row = connection.execute(
                "SELECT 1 FROM sqlite_master WHERE type='table' AND name='messages'"
            ).fetchone()
        finally:
            connection.close()
    except sqlite3.Error as exc:
        raise LogOpenError(f"{path}: unreadable SQLite database ({exc})") from None
    if row is None:
        raise LogOpenError(f"{path}: SQLite database has no 'messages' table (python-can format)")
    import can

    return can.SqliteReader(str(path))
