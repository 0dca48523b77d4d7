"""Recording every bus to a candump ``.log`` while the server watches it.

The sink hands each batch to the active :class:`Recorder`; lines are collected in
memory and written as one block of whole lines at least every second, so the file is
a valid candump log at any moment (at worst missing the last second) and is read by
``canwatch analyze`` or ``canplayer`` even while it grows. A write error (disk full, the
USB stick pulled) ends the recording and reports it; monitoring goes on. A block the
disk took only part of is cut back to its last whole line: the file still ends on a
frame (issue 14: a full disk left "(1773502211.9330" as the last line).

File names come from the robot's heartbeat when it is in a match
(``2026-03-14_Q42_r1.log``: the FMS date, tournament level, match and replay number),
else from the wall clock (``canwatch_20260314_153000.log``). A client never supplies
a path: downloads look the name up in the directory listing.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import errno
import os
import re
import stat
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

from canwatch.candump import format_line
from canwatch.decode.heartbeat import heartbeat_utc
from canwatch.frame import Frame
from canwatch.monitor.events import Alarm
from canwatch.monitor.match import reference_year
from canwatch.monitor.monitor import Monitor

FLUSH_INTERVAL = 1.0  # seconds: at most this much of the recording is only in memory
FLUSH_BYTES = 256 * 1024  # and at most this many bytes
RECORDING_SUFFIX = ".log"
# what the names we make look like; listing only shows files that could be ours
_SAFE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.\-]{0,200}\.log$")

FailureListener = Callable[["Recorder", str], None]


class Recorder:
    """One recording in progress: candump lines appended to an open file."""

    def __init__(
        self, stream: BinaryIO, path: Path, on_failure: FailureListener | None = None
    ) -> None:
        self.path = path
        self.name = path.name
        self.frames = 0  # frames accepted; all of them are in the file after stop()
        self.frames_written = 0  # frames in the file (fewer than accepted after a failure)
        self.bytes_written = 0
        self.active = True
        self.error: str | None = None
        self.started = time.time()
        self._stream: BinaryIO | None = stream
        self._on_failure = on_failure
        self._pending: list[str] = []
        self._pending_bytes = 0
        self._last_flush = time.monotonic()

    @classmethod
    def create(cls, path: Path, on_failure: FailureListener | None = None) -> Recorder:
        """Open a new file (never an existing one: mode ``x``) and start recording.

        Unbuffered: the recorder batches lines itself, and after a failed write no
        buffer may write a stale tail later."""
        stream = path.open("xb", buffering=0)
        return cls(stream, path, on_failure)

    def write(self, batch: Sequence[Frame]) -> None:
        """Hot path, once per batch: format and buffer; flush when due."""
        if not self.active:
            return
        text = "".join([format_line(f) for f in batch])
        self._pending.append(text)
        self._pending_bytes += len(text)
        self.frames += len(batch)
        if self._pending_bytes >= FLUSH_BYTES:
            self.flush()

    def tick(self) -> None:
        """Called by the live ticker: flush when a second has passed (a quiet bus too)."""
        if self.active and self._pending and time.monotonic() - self._last_flush >= FLUSH_INTERVAL:
            self.flush()

    def flush(self) -> None:
        """Write the buffered lines as one block and push them to the OS."""
        self._last_flush = time.monotonic()
        if not self.active or self._stream is None or not self._pending:
            return
        # candump lines are ASCII (hex, bus names checked by the readers and sources)
        data = "".join(self._pending).encode("ascii", "replace")
        self._pending.clear()
        self._pending_bytes = 0
        stream = self._stream
        try:
            view = memoryview(data)
            done = 0
            while done < len(data):  # a raw file may take part of a block (disk full)
                n = stream.write(view[done:])
                if not n:
                    raise OSError(errno.EIO, "the file took no bytes")
                done += n
            stream.flush()
        except OSError as exc:
            self._keep_whole_lines(data)
            self._fail(f"cannot write {self.name}: {exc.strerror or exc}")
            return
        self.bytes_written += len(data)
        self.frames_written += data.count(b"\n")

    def _keep_whole_lines(self, block: bytes) -> None:
        """A write failed partway through ``block`` (the disk filled up, the file hit
        its size limit): cut the file back to the last whole line that reached it, so
        the recording ends on a frame, never half of one."""
        stream = self._stream
        if stream is None:
            return
        try:
            fd = stream.fileno()
            st = os.fstat(fd)
            if not stat.S_ISREG(st.st_mode):
                return  # a device (/dev/full): nothing to cut
            landed = max(0, min(len(block), st.st_size - self.bytes_written))
            keep = block.rfind(b"\n", 0, landed) + 1  # 0 when no whole line landed
            os.ftruncate(fd, self.bytes_written + keep)
        except (OSError, ValueError):
            return  # the medium is gone: nothing more to save
        self.bytes_written += keep
        self.frames_written += block.count(b"\n", 0, keep)

    def stop(self) -> None:
        """Flush and close; safe to call twice."""
        if self.active:
            self.flush()
        self.active = False
        self._close()

    def _close(self) -> None:
        stream, self._stream = self._stream, None
        if stream is not None:
            # already failed or the medium is gone: nothing more to save
            with contextlib.suppress(OSError):
                stream.close()

    def _fail(self, reason: str) -> None:
        self.active = False
        self.error = reason
        self._pending.clear()
        self._close()
        if self._on_failure is not None:
            self._on_failure(self, reason)


# ---------------------------------------------------------------- names
def heartbeat_recording_name(monitor: Monitor) -> str | None:
    """``2026-03-14_Q42_r1.log`` from the latest heartbeat in a match, else None.

    The date is the heartbeat's own (FMS/Driver Station, UTC) date, so a recording
    is named for the match, but only when the controller's clock is set
    (``clock_synced``: within a day of this host's clock, and no later jump): before the
    Driver Station sets it the heartbeat holds a default date, and the host's date is
    the better guess.
    """
    for bus in sorted(monitor.matches):
        match = monitor.matches[bus]
        hb = match.latest
        if hb is None or hb.match_number <= 0:
            continue  # no FMS match: a match number of 0 names nothing
        live = match.to_live_dict(monitor.spec, match.latest_t, time.time())
        when = (
            heartbeat_utc(hb, reference_year(match.latest_t))
            if live is not None and live["clock_synced"]
            else None
        )
        day = (when or dt.datetime.now(dt.UTC)).strftime("%Y-%m-%d")
        short = monitor.spec.tournament_short.get(hb.tournament_type, "") or "M"
        return f"{day}_{short}{hb.match_number}_r{hb.replay_number}{RECORDING_SUFFIX}"
    return None


def clock_recording_name(now: float | None = None) -> str:
    stamp = dt.datetime.fromtimestamp(time.time() if now is None else now)
    return f"canwatch_{stamp:%Y%m%d_%H%M%S}{RECORDING_SUFFIX}"


def unique_path(directory: Path, name: str) -> Path:
    """``name`` in ``directory``, or ``stem_2.log``, ``stem_3.log``, ... if taken."""
    path = directory / name
    stem = name[: -len(RECORDING_SUFFIX)] if name.endswith(RECORDING_SUFFIX) else name
    n = 2
    while path.exists():
        path = directory / f"{stem}_{n}{RECORDING_SUFFIX}"
        n += 1
    return path


# ---------------------------------------------------------------- the directory
@dataclass(frozen=True, slots=True)
class RecordingInfo:
    name: str
    size: int
    frames: int
    active: bool
    error: str | None
    path: Path


@dataclass(frozen=True, slots=True)
class RecordingFile:
    """A listed recording as :meth:`RecordingStore.locate` finds it (no frame count)."""

    name: str
    path: Path
    size: int
    active: bool  # being written right now: not finished, not exportable


class RecordingError(Exception):
    """A recording could not be started or stopped; the message is for the client."""


class RecordingStore:
    """The record directory: at most one active recording, listing, lookup by name."""

    def __init__(self, directory: Path, on_failure: FailureListener | None = None) -> None:
        self.directory = directory
        self.active: Recorder | None = None
        self.last: Recorder | None = None  # the latest one, kept to report its error
        self._on_failure = on_failure
        # line counts of finished files, keyed by (name, size, mtime): counting a big
        # log on every listing would be slow, and a finished file does not change
        self._counts: dict[tuple[str, int, int], int] = {}

    @property
    def recording(self) -> bool:
        return self.active is not None and self.active.active

    def start(self, monitor: Monitor) -> Recorder:
        if self.recording:
            assert self.active is not None
            raise RecordingError(f"already recording to {self.active.name}")
        name = heartbeat_recording_name(monitor) or clock_recording_name()
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            # unique_path + mode "x": a name taken between the check and the open
            # (two servers, one folder) fails instead of overwriting
            recorder = Recorder.create(unique_path(self.directory, name), self._on_failure)
        except OSError as exc:
            raise RecordingError(
                f"cannot record to {self.directory}: {exc.strerror or exc}"
            ) from None
        self.active = self.last = recorder
        return recorder

    def stop(self) -> Recorder | None:
        recorder, self.active = self.active, None
        if recorder is not None:
            recorder.stop()
        return recorder

    def write(self, batch: Sequence[Frame]) -> None:
        recorder = self.active
        if recorder is not None:
            recorder.write(batch)
            if not recorder.active:  # failed inside write
                self.active = None

    def tick(self) -> None:
        recorder = self.active
        if recorder is not None:
            recorder.tick()
            if not recorder.active:
                self.active = None

    def list(self) -> list[RecordingInfo]:
        """Recordings in the directory, newest first; the active one shows live counts."""
        out: list[tuple[float, RecordingInfo]] = []
        try:
            entries = list(os.scandir(self.directory))
        except OSError:
            entries = []
        for entry in entries:
            if not _SAFE_NAME.match(entry.name):
                continue
            try:
                # no symlinks: the listing, and so downloads, stay inside the directory
                if not entry.is_file(follow_symlinks=False):
                    continue
                st = entry.stat(follow_symlinks=False)
            except OSError:
                continue
            rec = self.active if self.active and self.active.name == entry.name else None
            last = self.last if self.last and self.last.name == entry.name else None
            if rec is not None:
                frames = rec.frames
            else:
                frames = self._count(entry.name, Path(entry.path), st.st_size, st.st_mtime_ns)
            info = RecordingInfo(
                entry.name,
                st.st_size,
                frames,
                rec is not None,
                last.error if last else None,
                Path(entry.path),
            )
            out.append((st.st_mtime, info))
        out.sort(key=lambda item: (-item[0], item[1].name))
        return [info for _, info in out]

    def find(self, name: str) -> RecordingInfo | None:
        """The listed recording called exactly ``name`` (the name is never joined as a path)."""
        for info in self.list():
            if info.name == name:
                return info
        return None

    def locate(self, name: str) -> RecordingFile | None:
        """The listed recording called exactly ``name``, without counting its frames.

        The same directory scan and filters as :meth:`list` (the name is never joined
        as a path), but no line counting: cheap enough for the event loop, and what an
        export needs to know before it starts.
        """
        try:
            entries = list(os.scandir(self.directory))
        except OSError:
            return None
        for entry in entries:
            if entry.name != name or not _SAFE_NAME.match(entry.name):
                continue
            try:
                if not entry.is_file(follow_symlinks=False):
                    return None
                st = entry.stat(follow_symlinks=False)
            except OSError:
                return None
            active = self.active is not None and self.active.name == entry.name
            return RecordingFile(entry.name, Path(entry.path), st.st_size, active)
        return None

    def _count(self, name: str, path: Path, size: int, mtime_ns: int) -> int:
        key = (name, size, mtime_ns)
        count = self._counts.get(key)
        if count is None:
            count = _count_lines(path)
            if len(self._counts) > 1024:
                self._counts.clear()
            self._counts[key] = count
        return count


class RecordingControl:
    """Recordings of a live server: start and stop (the API, ``serve --record``), and
    the ``recording_failed`` event and alarm when one cannot start or ends early.

    ``now`` is the live log clock, so the event sorts among the bus's own events.
    """

    def __init__(self, directory: Path, monitor: Monitor, now: Callable[[], float | None]) -> None:
        self.monitor = monitor
        self._now = now
        self.store = RecordingStore(directory, on_failure=self.failed)

    def start(self) -> Recorder:
        """Raises :class:`RecordingError` (already recording / cannot open)."""
        recorder = self.store.start(self.monitor)
        self.monitor.alarms.clear("recording_failed")
        return recorder

    def stop(self) -> Recorder | None:
        return self.store.stop()

    def failed(self, recorder: Recorder | None, reason: str) -> None:
        """``recorder`` None: the recording never started."""
        monitor = self.monitor
        t = self._now() or 0.0
        buses = sorted(monitor.buses)
        bus = buses[0] if buses else ""
        message = f"Recording stopped: {reason}" if recorder else f"Recording failed: {reason}"
        monitor.events.emit(
            t,
            bus,
            "recording_failed",
            "critical",
            message,
            recording=recorder.name if recorder else None,
            # in the file; the rest were received but could not be written
            frames=recorder.frames_written if recorder else 0,
            frames_lost=recorder.frames - recorder.frames_written if recorder else 0,
        )
        # an alarm, not only an event: the crew believes it is recording until told
        monitor.alarms.raise_alarm(
            Alarm("recording_failed", "recording_failed", "critical", t, bus, message, None, None)
        )


def _count_lines(path: Path) -> int:
    """Frames in a candump log = its lines (a partial last line is not a frame)."""
    count = 0
    try:
        with path.open("rb") as f:
            while chunk := f.read(1 << 20):
                count += chunk.count(b"\n")
    except OSError:
        return 0
    return count
