"""Convert a CAN log into what other FRC tools open: ``canwatch export``.

==========  ============================================================================
format      what is written
==========  ============================================================================
``log``     candump ``-L`` lines (the recorder's own formatter, :func:`format_line`:
            error frames keep their class bits, buses keep their names)
``asc``     Vector ASC through python-can's writer (``can.Logger`` picks it by suffix)
``blf``     Vector BLF, the same way
``csv``     one row per heartbeat sample (``t, bus`` and every heartbeat field, see
            :data:`HEARTBEAT_COLUMNS`); beside it ``<name>_signals.csv`` (every decoded
            signal at each change, with its unit), ``<name>_events.csv`` (every event
            with its device and match context) and ``<name>_periodic.csv`` (device and
            bus counters sampled every 100 ms of log time, on change)
``wpilog``  a WPILib data log (``wpiutil.log``; AdvantageScope opens it) with the same
            content as entries (:class:`canwatch.export_sinks.WpilogSink` names them)
==========  ============================================================================

Frames are read with :func:`canwatch.sources.readers.open_log` (so any log canwatch
reads can be exported, damaged ones up to the damage) and, for ``csv`` and ``wpilog``,
fed through the same :class:`~canwatch.pipeline.Pipeline` and
:class:`~canwatch.monitor.monitor.Monitor` as ``canwatch analyze``: the exported events
are exactly the ones ``analyze`` reports.

ASC and BLF keep a channel *number*, not a name: ``canN`` is written as channel N and
other names get the next free number (:attr:`ExportStats.channels` says which), so
reading the file back with canwatch gives ``can0``/``can1`` again. Error frames lose
their class bits there (the formats have no field for them).

wpilog time: DataLog timestamps are integer microseconds. By default they count from
the first frame of the log (``time_base="relative"``), which is how AdvantageScope
shows a robot's own logs (FPGA time since boot); the log's epoch start is in the
file's extra header and in ``/canwatch/LogStartEpoch``. ``time_base="absolute"`` writes
epoch microseconds instead. Time 0 is written as 1 us: ``DataLog`` reads 0 as "now".
Values are written when they change (DataLog readers hold a value until the next
record), except events, which are written as they happen.

Output is written to a temporary file in the same folder and renamed into place at
the end, so a failed export never leaves half a file under the final name.

The monitored exports (csv, wpilog) live in :mod:`canwatch.export_sinks`.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final, Literal, get_args

import can

from canwatch.candump import format_line
from canwatch.export_sinks import (
    EVENT_COLUMNS,
    HEARTBEAT_COLUMNS,
    PERIODIC_COLUMNS,
    SAMPLE_PERIOD_S,
    SIGNAL_COLUMNS,
    CsvSink,
    DeviceNames,
    ExportWriteError,
    SignalDecoder,
    Sink,
    TimeBase,
    WpilogSink,
    walk,
)
from canwatch.frame import Frame
from canwatch.monitor.monitor import Monitor
from canwatch.pipeline import BATCH
from canwatch.sources.readers import (
    SUPPORTED_SUFFIXES,
    LogOpenError,
    LogReadStats,
    no_frames_message,
    open_log,
)
from canwatch.spec import load_spec

ExportFormat = Literal["wpilog", "csv", "log", "asc", "blf"]
EXPORT_FORMATS: Final[tuple[str, ...]] = get_args(ExportFormat)
__all__ = [
    "EVENT_COLUMNS",
    "HEARTBEAT_COLUMNS",
    "PERIODIC_COLUMNS",
    "SAMPLE_PERIOD_S",
    "SIGNAL_COLUMNS",
]

SIGNALS_CSV_SUFFIX: Final = "_signals.csv"
#: What a csv export writes beside the heartbeat CSV (each when it has rows).
CSV_SIBLING_SUFFIXES: Final = (SIGNALS_CSV_SUFFIX, "_events.csv", "_periodic.csv")


class ExportError(Exception):
    """The export cannot be done; the message is one line, fit for the CLI."""


class ExportCancelled(ExportError):
    """``export_log``'s ``cancel`` event was set."""


@dataclass
class ExportStats:
    """What one export read and wrote."""

    fmt: str
    src: Path
    out: Path
    frames: int = 0  # frames read from the source
    written: int = 0  # frames (log/asc/blf), rows (csv) or records (wpilog) written
    heartbeat_samples: int = 0
    signal_values: int = 0  # decoded signal values written (csv rows / wpilog records)
    events: int = 0
    devices: int = 0
    bad_lines: int = 0
    read_error: str | None = None  # the source ended in damage; frames before it are in
    outputs: list[Path] = field(default_factory=list)
    channels: dict[str, int] = field(default_factory=dict)  # bus -> ASC/BLF channel
    seconds: float = 0.0
    read: LogReadStats | None = None  # what reading the source found

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": self.fmt,
            "src": str(self.src),
            "out": str(self.out),
            "frames": self.frames,
            "written": self.written,
            "heartbeat_samples": self.heartbeat_samples,
            "signal_values": self.signal_values,
            "events": self.events,
            "devices": self.devices,
            "bad_lines": self.bad_lines,
            "read_error": self.read_error,
            "outputs": [str(p) for p in self.outputs],
            "channels": self.channels,
            "seconds": round(self.seconds, 3),
        }


def export_log(
    src: Path,
    fmt: ExportFormat,
    out: Path,
    *,
    default_bus: str = "can0",
    overwrite: bool = False,
    monitor: Monitor | None = None,
    time_base: TimeBase = "relative",
    signals: bool = True,
    cancel: threading.Event | None = None,
    require_frames: bool = False,
) -> ExportStats:
    """Read the log ``src`` and write it to ``out`` as ``fmt``.

    ``out`` must end in the format's suffix (``.wpilog``, ``.csv``, ``.log``, ``.asc``,
    ``.blf``) and, unless ``overwrite``, must not exist. ``monitor`` (csv, wpilog) lets
    the CLI pass its roster and thresholds; the default is the ``analyze`` default.
    ``signals`` False leaves decoded device signals out. ``cancel``, set from another
    thread, stops the export within a batch of frames (:class:`ExportCancelled`, no
    file left behind): the server's way to stop a conversion nobody waits for any more.
    Raises :class:`ExportError`.
    """
    started = time.monotonic()
    if fmt not in EXPORT_FORMATS:
        raise ExportError(f"unknown export format {fmt!r}; one of {', '.join(EXPORT_FORMATS)}")
    src, out = Path(src), Path(out)
    if out.suffix.lower() != f".{fmt}":
        raise ExportError(f"{out}: a {fmt} export must end in .{fmt}")
    if out.exists() and not overwrite:
        raise ExportError(f"{out}: already exists (use --force to replace it)")
    if not out.parent.is_dir():
        raise ExportError(f"{out.parent}: no such folder")
    with contextlib.suppress(OSError):
        if src.resolve() == out.resolve():
            raise ExportError(f"{out}: is the source log itself")
    # The CSVs written beside the heartbeat CSV follow the same rules.
    siblings = csv_sibling_paths(out) if fmt == "csv" else []
    for sibling in siblings:
        if sibling.exists() and not overwrite:
            raise ExportError(f"{sibling}: already exists (use --force to replace it)")
    try:
        reader = open_log(src, default_bus=default_bus)
    except LogOpenError as exc:
        raise ExportError(str(exc)) from None

    stats = ExportStats(fmt=fmt, src=src, out=out)
    staged: list[tuple[Path, Path]] = []  # (temporary, final)

    def stage(final: Path) -> Path:
        tmp = final.with_name(f".{final.stem}.{os.getpid()}.partial{final.suffix}")
        staged.append((tmp, final))
        return tmp

    try:
        with reader:
            frames: Iterable[Frame] = reader if cancel is None else _until(reader, cancel)
            if fmt == "log":
                _write_candump(frames, stage(out), stats)
            elif fmt in ("asc", "blf"):
                _write_python_can(frames, stage(out), stats)
            else:
                mon = monitor or Monitor(load_spec())
                names = DeviceNames(mon)
                decoder = SignalDecoder(mon, names) if signals else None
                try:
                    if fmt == "csv":
                        sink: Sink = CsvSink(
                            stage(out), lambda suffix: stage(out.with_name(out.stem + suffix)),
                            stats, names,
                        )  # fmt: skip
                    else:
                        sink = WpilogSink(stage(out), stats, time_base, src, names)
                except ExportWriteError as exc:
                    raise ExportError(str(exc)) from None
                try:
                    walk(frames, mon, sink, decoder)
                except ExportWriteError as exc:
                    raise ExportError(str(exc)) from None
                finally:
                    sink.close()
                stats.devices = len(mon.devices)
            stats.frames = reader.stats.frames
            stats.bad_lines = reader.stats.bad_lines
            stats.read_error = reader.stats.error
            stats.read = reader.stats
            if require_frames and reader.stats.frames == 0:
                raise ExportError(no_frames_message(src, reader.stats))
        for tmp, final in staged:
            if tmp.exists():
                os.replace(tmp, final)
                stats.outputs.append(final)
        for sibling in siblings:
            if overwrite and sibling not in stats.outputs and sibling.exists():
                sibling.unlink()  # from an earlier export: it is not about this log
    except OSError as exc:
        raise ExportError(f"{out}: cannot write ({exc.strerror or exc})") from None
    finally:
        for tmp, _ in staged:
            with contextlib.suppress(OSError):
                tmp.unlink()
    stats.seconds = time.monotonic() - started
    return stats


# ------------------------------------------------------------ frames -> frame files


def _until(frames: Iterable[Frame], cancel: threading.Event) -> Iterator[Frame]:
    """``frames``, checking ``cancel`` once per BATCH frames (costs nothing per frame)."""
    for n, frame in enumerate(frames):
        if not n % BATCH and cancel.is_set():
            raise ExportCancelled("export cancelled")
        yield frame


def default_output(src: Path, fmt: ExportFormat) -> Path:
    """Where ``canwatch export`` writes without ``-o``: the log's name with the format's
    suffix (``robot.log.gz`` -> ``robot.wpilog``), ``robot_export.log`` for ``log``."""
    name = Path(src).name
    lowered = name.lower()
    for suffix in (".gz", *SUPPORTED_SUFFIXES):
        if lowered.endswith(suffix):
            name, lowered = name[: -len(suffix)], lowered[: -len(suffix)]
    out = Path(src).with_name(f"{name or 'export'}.{fmt}")
    if out.name.lower() == Path(src).name.lower():
        out = out.with_name(f"{name}_export.{fmt}")
    return out


def signals_csv_path(out: Path) -> Path:
    """The decoded-signals CSV written beside a heartbeat CSV ``out``."""
    return out.with_name(out.stem + SIGNALS_CSV_SUFFIX)


def csv_sibling_paths(out: Path) -> list[Path]:
    """Every CSV a csv export may write beside ``out`` (signals, events, periodic)."""
    return [out.with_name(out.stem + suffix) for suffix in CSV_SIBLING_SUFFIXES]


def _write_candump(frames: Iterable[Frame], path: Path, stats: ExportStats) -> None:
    with path.open("w", encoding="utf-8", newline="\n") as f:
        lines: list[str] = []
        for frame in frames:
            lines.append(format_line(frame))
            if len(lines) >= BATCH:
                f.write("".join(lines))
                stats.written += len(lines)
                lines.clear()
        f.write("".join(lines))
        stats.written += len(lines)


def channel_for(bus: str, channels: dict[str, int]) -> int:
    """ASC/BLF channel number for a bus: ``canN`` -> N, other names the next free one."""
    known = channels.get(bus)
    if known is not None:
        return known
    number: int | None = None
    if bus.startswith("can") and bus[3:].isdigit():
        number = int(bus[3:])
        if number in channels.values():
            number = None
    if number is None:
        used = set(channels.values())
        number = next(n for n in range(len(used) + 1) if n not in used)
    channels[bus] = number
    return number


def _message(frame: Frame, channel: int) -> can.Message:
    return can.Message(
        timestamp=frame.timestamp,
        arbitration_id=frame.arbitration_id,
        is_extended_id=frame.is_extended,
        is_remote_frame=frame.is_remote,
        is_error_frame=frame.is_error,
        is_fd=frame.is_fd,
        bitrate_switch=frame.bitrate_switch,
        dlc=frame.dlc,
        data=frame.data,
        channel=channel,
        check=False,
    )


def _write_python_can(frames: Iterable[Frame], path: Path, stats: ExportStats) -> None:
    # can.Logger chooses ASCWriter / BLFWriter from the (temporary) file's suffix.
    writer = can.Logger(str(path))
    try:
        channels = stats.channels
        for frame in frames:
            channel = channels.get(frame.bus)
            if channel is None:
                channel = channel_for(frame.bus, channels)
            writer.on_message_received(_message(frame, channel))
            stats.written += 1
    finally:
        writer.stop()
