"""A fast slcan (Lawicel serial-line CAN) source: CANable-style USB adapters at full rate.

Why not python-can's ``slcan`` interface: it reads the serial port one byte per call
and hands over one frame per ``recv``, which tops out near 4,000 frames/s, half of a
saturated 1 Mbit/s FRC bus (about 7,000-7,800 extended frames/s), so it silently falls
behind exactly when the bus is busiest. This source reads whatever the port has in one
call (``read(in_waiting or 1)``), splits on ``\\r`` and parses a whole chunk at a time.

Threading, and why: a reader thread owns the port (pyserial, blocking reads with a short
timeout) and parses each chunk into :class:`~canwatch.frame.Frame` objects; whole
batches cross into asyncio with ``loop.call_soon_threadsafe``, one call per chunk, not
per frame. An asyncio reader on the port's file descriptor would save the thread but
only works where the port is a pollable fd: not on Windows (the Proactor loop has no
``add_reader``, and pyserial there is overlapped I/O on a handle), which is where many
teams plug a CANable into the Driver Station laptop. The thread also keeps parsing off
the loop's critical path; the GIL switches every few ms, so the loop stays responsive.
At most ``MAX_PENDING_FRAMES`` are in flight (parsed, not yet taken by the consumer);
beyond that the thread drops whole batches and counts them (``dropped_frames``) rather
than growing memory while the consumer, or the whole event loop, is stuck.

Adapter timestamps: after ``Z1`` an adapter appends 4 hex digits of milliseconds
(0..59999, wrapping every 60 s) to each frame. They are unwrapped against the host
clock (the host's elapsed time decides how many whole wraps passed, so a bus silent for
minutes still lands right) and mapped to host epoch time by the minimum observed
latency, allowed to creep up by at most the crystal drift budget, so a stalled host does
not drag timestamps forward and no frame is ever stamped later than its arrival. A jump
of more than 2 s between the two clocks is the host clock being set, and is followed. An
adapter that ignores ``Z1`` (answers BEL) still works: frames without the 4 digits get
the host time of the read.

Line types parsed: ``t``/``T`` (data, 11/29-bit), ``r``/``R`` (remote), ``d``/``D``
(CAN FD), ``b``/``B`` (CAN FD with bit rate switch). Empty lines (``\\r``, a command's
OK) and ``z``/``Z`` (transmit acknowledgements) are skipped; BEL (``\\a``, a command
error or an adapter-side fault) is counted in ``adapter_errors``; anything else is a
bad line, counted with a sample of the first few.

Bus spec: ``slcanfast:/dev/ttyACM0@1000000[,timestamps=false][,listen_only=true]
[,tty_baudrate=115200][,data_bitrate=5000000][,name=robot]``. The channel may be any
pyserial URL (``COM5``, ``/dev/tty.usbmodem1101``, ``socket://host:port``).

Why one long module: the line parser, the chunked serial reader and the source share
the adapter's state (timestamps, counters); each is a section below.
"""

from __future__ import annotations

import asyncio
import binascii
import contextlib
import dataclasses
import logging
import threading
import time
from collections import deque
from collections.abc import AsyncIterator, Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Final

import serial

from canwatch.frame import Frame
from canwatch.sources.base import FrameSource, SourceStatus
from canwatch.sources.bus import BusSpec, convert_option, parse_bus_spec

logger = logging.getLogger(__name__)

__all__ = [
    "INTERFACE",
    "AdapterClock",
    "SlcanParser",
    "SlcanSource",
    "SlcanStats",
    "is_slcanfast_spec",
    "open_sequence",
    "parse_slcanfast_spec",
]

INTERFACE: Final = "slcanfast"

#: slcan ``Sn`` codes (Lawicel; S7 is 800k there and 750k on CANable; S9 is CANable's 83.3k).
BITRATE_CODES: Final = {
    10_000: b"S0",
    20_000: b"S1",
    50_000: b"S2",
    100_000: b"S3",
    125_000: b"S4",
    250_000: b"S5",
    500_000: b"S6",
    750_000: b"S7",
    800_000: b"S7",
    1_000_000: b"S8",
    83_300: b"S9",
}
#: CAN FD data-phase codes (CANable 2.0 slcan firmware).
DATA_BITRATE_CODES: Final = {2_000_000: b"Y2", 5_000_000: b"Y5"}
DEFAULT_BITRATE: Final = 1_000_000  # every FRC bus

_OPTIONS: Final = frozenset(("timestamps", "listen_only", "tty_baudrate", "data_bitrate"))

#: The reader thread's read timeout: how long close() can wait for it to notice.
READ_TIMEOUT_S: Final = 0.1
#: Frames in flight (parsed, not yet taken by the consumer) before whole batches are
#: dropped: about 25 s of a saturated bus.
MAX_PENDING_FRAMES: Final = 200_000
#: A frame line is at most 1 + 8 + 1 + 128 + 4 = 142 bytes (64-byte FD, timestamp).
MAX_LINE_BYTES: Final = 256
MAX_BAD_LINE_SAMPLES: Final = 20
#: How many frames one yielded batch may carry when several chunks are waiting.
MAX_BATCH_FRAMES: Final = 8192

_TIMESTAMP_WRAP_MS: Final = 60_000
#: Upper bound of adapter-vs-host crystal drift the clock mapping may follow (200 ppm).
_DRIFT_BUDGET: Final = 200e-6
#: A disagreement between adapter and host time beyond this is the host clock being
#: set (NTP, the Driver Station syncing it), not drift or latency: start over from it.
_CLOCK_STEP_S: Final = 2.0

_FD_LENGTHS: Final = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)
_HEX_VALUE: Final = {c: int(chr(c), 16) for c in b"0123456789abcdefABCDEF"}
_BEL: Final = 0x07


# --------------------------------------------------------------------------- bus spec


def is_slcanfast_spec(text: str) -> bool:
    """True for ``slcanfast:...`` (any case): route it here, not to python-can."""
    return text.strip().lower().startswith(INTERFACE + ":")


def parse_slcanfast_spec(text: str) -> BusSpec:
    """Parse ``slcanfast:CHANNEL[@BITRATE][,key=value...]`` into a :class:`BusSpec`.

    The grammar is :func:`canwatch.sources.bus.parse_bus_spec`'s (which only knows
    python-can's interfaces, so this borrows it through ``slcan:``); options are
    checked here. ValueError with a one-line reason.
    """
    stripped = text.strip()
    if not is_slcanfast_spec(stripped):
        raise ValueError(f"not a {INTERFACE}: bus spec: {text!r}")
    spec = parse_bus_spec("slcan:" + stripped[len(INTERFACE) + 1 :])
    spec = dataclasses.replace(spec, interface=INTERFACE)
    _check_options(spec)
    return spec


def _check_options(spec: BusSpec) -> None:
    unknown = sorted(set(spec.options) - _OPTIONS)
    if unknown:
        known = ", ".join(sorted(_OPTIONS))
        raise ValueError(f"{INTERFACE}: unknown option {unknown[0]!r}; known: {known}, name")
    bitrate = spec.bitrate or DEFAULT_BITRATE
    if bitrate not in BITRATE_CODES:
        rates = ", ".join(str(b) for b in sorted(BITRATE_CODES))
        raise ValueError(f"{INTERFACE}: bitrate {bitrate} not settable over slcan; one of {rates}")
    for key in ("timestamps", "listen_only"):
        if key in spec.options and not isinstance(convert_option(spec.options[key]), bool):
            raise ValueError(f"{INTERFACE}: {key}= takes true or false")
    baud = convert_option(spec.options.get("tty_baudrate", "115200"))
    if not isinstance(baud, int) or isinstance(baud, bool) or baud <= 0:
        raise ValueError(f"{INTERFACE}: tty_baudrate= takes a positive integer")
    if "data_bitrate" in spec.options:
        data = convert_option(spec.options["data_bitrate"])
        if data not in DATA_BITRATE_CODES:
            rates = ", ".join(str(b) for b in DATA_BITRATE_CODES)
            raise ValueError(f"{INTERFACE}: data_bitrate= takes one of {rates}")


def _flag(spec: BusSpec, key: str, default: bool) -> bool:
    value = convert_option(spec.options[key]) if key in spec.options else default
    return bool(value)


def open_sequence(spec: BusSpec) -> list[bytes]:
    """Commands sent after ``C`` (close): bit rate(s), timestamps, open."""
    commands = [BITRATE_CODES[spec.bitrate or DEFAULT_BITRATE]]
    if "data_bitrate" in spec.options:
        data = convert_option(spec.options["data_bitrate"])
        commands.append(DATA_BITRATE_CODES[int(data)])
    if _flag(spec, "timestamps", True):
        commands.append(b"Z1")
    commands.append(b"L" if _flag(spec, "listen_only", False) else b"O")
    return [c + b"\r" for c in commands]


# ----------------------------------------------------------------------------- clock


class AdapterClock:
    """Maps the adapter's wrapping millisecond counter to host epoch seconds."""

    def __init__(self, drift_budget: float = _DRIFT_BUDGET) -> None:
        self.drift_budget = drift_budget
        self._last_raw: int | None = None
        self._last_host = 0.0
        self._unwrapped_ms = 0
        self._offset = 0.0  # host time of adapter time 0 (min latency seen, drifting)
        self._last_t = float("-inf")
        self.wraps = 0
        self.clock_steps = 0  # host clock changes followed (re-anchored)

    def to_host(self, raw_ms: int, host_now: float) -> float:
        last_raw = self._last_raw
        if last_raw is None:
            self._unwrapped_ms = raw_ms
            self._offset = host_now - raw_ms / 1000.0
        else:
            step = (raw_ms - last_raw) % _TIMESTAMP_WRAP_MS
            if raw_ms < last_raw:
                self.wraps += 1
            # The adapter counter only says where we are within a minute; the host
            # clock says how many whole minutes went by (a bus silent for 3 minutes).
            host_elapsed_ms = (host_now - self._last_host) * 1000.0
            whole = max(0, round((host_elapsed_ms - step) / _TIMESTAMP_WRAP_MS))
            self.wraps += whole
            self._unwrapped_ms += step + whole * _TIMESTAMP_WRAP_MS
            adapter_s = self._unwrapped_ms / 1000.0
            candidate = host_now - adapter_s
            if abs(candidate - self._offset) > _CLOCK_STEP_S:
                # The host clock was set: follow it at once, even backwards, rather
                # than stamp every frame with one time until it catches up.
                self.clock_steps += 1
                self._offset = candidate
                self._last_t = float("-inf")
            elif candidate < self._offset:
                self._offset = candidate  # a faster delivery: the latency was smaller
            else:
                # A slow adapter crystal makes the true offset grow; follow it at the
                # drift budget at most, so a host stall (late reads) barely moves it.
                allowed = self._offset + self.drift_budget * (host_now - self._last_host)
                self._offset = min(candidate, allowed)
        self._last_raw = raw_ms
        self._last_host = host_now
        t = self._offset + self._unwrapped_ms / 1000.0
        if t < self._last_t:
            t = self._last_t  # the offset stepped down: keep time monotonic
        self._last_t = t
        return t


# ---------------------------------------------------------------------------- parser


@dataclass(slots=True)
class SlcanStats:
    frames: int = 0
    timestamped: int = 0  # frames that carried the adapter's Z1 timestamp
    bad_lines: int = 0
    adapter_errors: int = 0  # BEL replies: a refused command or an adapter fault
    dropped_frames: int = 0  # parsed but dropped: the consumer fell behind
    bytes_read: int = 0
    bad_line_samples: list[tuple[str, str]] = field(default_factory=list)

    def add_bad(self, line: bytes, reason: str) -> None:
        self.bad_lines += 1
        if len(self.bad_line_samples) < MAX_BAD_LINE_SAMPLES:
            self.bad_line_samples.append((reason, repr(line[:48])))


class SlcanParser:
    """Bytes from the adapter in, frames out; keeps the partial last line between calls."""

    def __init__(self, bus: str, clock: AdapterClock | None = None) -> None:
        self.bus = bus
        self.clock = clock or AdapterClock()
        self.stats = SlcanStats()
        self._tail = b""

    def restart(self) -> None:
        """A new session with the adapter (reopened, replugged): its millisecond
        counter and any half line start over; the counts go on."""
        self.clock = AdapterClock(self.clock.drift_budget)
        self._tail = b""

    def feed(self, chunk: bytes, host_now: float) -> list[Frame]:
        self.stats.bytes_read += len(chunk)
        lines = (self._tail + chunk).split(b"\r") if self._tail else chunk.split(b"\r")
        tail = lines.pop()
        if len(tail) > MAX_LINE_BYTES:
            self.stats.add_bad(tail, "line too long")
            tail = b""
        self._tail = tail
        return self.parse_lines(lines, host_now)

    def parse_lines(self, lines: Sequence[bytes], host_now: float) -> list[Frame]:
        frames: list[Frame] = []
        append = frames.append
        stats = self.stats
        bus = self.bus
        unhex = binascii.unhexlify
        to_host = self.clock.to_host
        for line in lines:
            if not line:
                continue  # "\r": a command's OK
            kind = line[0]
            if kind == _BEL:
                stripped = line.lstrip(b"\x07")
                stats.adapter_errors += len(line) - len(stripped)
                line = stripped
                if not line:
                    continue
                kind = line[0]
            try:
                # Hot path first: 29-bit data frames are nearly all of FRC traffic.
                # isalnum() before int(): int() would also take " 1f", "+1f" and "1_f".
                if kind == 0x54 or kind == 0x74:  # "T" / "t"
                    extended = kind == 0x54
                    id_end = 9 if extended else 4
                    dlc = line[id_end] - 48
                    if not 0 <= dlc <= 8:
                        stats.add_bad(line, "bad DLC")
                        continue
                    end = id_end + 1 + 2 * dlc
                    ident_text = line[1:id_end]
                    data = unhex(line[id_end + 1 : end])
                    n = len(line)
                    if not ident_text.isalnum() or len(data) != dlc:
                        stats.add_bad(line, "bad id or data")
                        continue
                    ident = int(ident_text, 16)
                    if ident > (0x1FFFFFFF if extended else 0x7FF):
                        stats.add_bad(line, "id out of range")
                        continue
                    if n == end:
                        t = host_now
                    elif n == end + 4 and line[end:].isalnum():
                        t = to_host(int(line[end:], 16), host_now)
                        stats.timestamped += 1
                    else:
                        stats.add_bad(line, "wrong length for DLC")
                        continue
                    append(Frame(t, bus, ident, data, extended))
                elif kind == 0x52 or kind == 0x72:  # "R" / "r"
                    extended = kind == 0x52
                    id_end = 9 if extended else 4
                    dlc = line[id_end] - 48
                    ident_text = line[1:id_end]
                    if not 0 <= dlc <= 8 or not ident_text.isalnum():
                        stats.add_bad(line, "bad remote frame")
                        continue
                    ident = int(ident_text, 16)
                    if ident > (0x1FFFFFFF if extended else 0x7FF):
                        stats.add_bad(line, "id out of range")
                        continue
                    n = len(line)
                    if n == id_end + 1:
                        t = host_now
                    elif n == id_end + 5 and line[id_end + 1 :].isalnum():
                        t = to_host(int(line[id_end + 1 :], 16), host_now)
                        stats.timestamped += 1
                    else:
                        stats.add_bad(line, "wrong length for remote frame")
                        continue
                    append(Frame(t, bus, ident, b"", extended, False, True, dlc=dlc))
                elif kind in b"dDbB":
                    extended = kind in b"DB"
                    id_end = 9 if extended else 4
                    code = _HEX_VALUE.get(line[id_end])
                    ident_text = line[1:id_end]
                    if code is None or not ident_text.isalnum():
                        stats.add_bad(line, "bad CAN FD frame")
                        continue
                    ident = int(ident_text, 16)
                    if ident > (0x1FFFFFFF if extended else 0x7FF):
                        stats.add_bad(line, "id out of range")
                        continue
                    length = _FD_LENGTHS[code]
                    end = id_end + 1 + 2 * length
                    data = unhex(line[id_end + 1 : end])
                    n = len(line)
                    if len(data) != length:
                        stats.add_bad(line, "bad CAN FD data")
                        continue
                    if n == end:
                        t = host_now
                    elif n == end + 4 and line[end:].isalnum():
                        t = to_host(int(line[end:], 16), host_now)
                        stats.timestamped += 1
                    else:
                        stats.add_bad(line, "wrong length for CAN FD DLC")
                        continue
                    brs = kind in b"bB"
                    append(Frame(t, bus, ident, data, extended, False, False, True, brs))
                elif kind in b"zZ" and len(line) == 1:
                    continue  # transmit acknowledged (we never send, another client may)
                else:
                    stats.add_bad(line, "not an slcan frame")
            except IndexError:
                stats.add_bad(line, "line cut short")
            except ValueError:  # binascii.Error is a ValueError
                stats.add_bad(line, "not hex")
        stats.frames += len(frames)
        return frames


# ---------------------------------------------------------------------------- source


class _Bridge:
    """The reader thread -> asyncio hand-over.

    The thread calls :meth:`offer` (under a lock) before posting a batch, so frames in
    flight (posted but not yet taken by the consumer) stay bounded even while the event
    loop is blocked and cannot run the posted callbacks. :meth:`put`, :meth:`fail`,
    :meth:`end` and :meth:`take` run in the event loop thread.
    """

    def __init__(self, max_pending: int, stats: SlcanStats) -> None:
        self.batches: deque[list[Frame]] = deque()
        self.max_pending = max_pending
        self.stats = stats
        self.failure: BaseException | None = None
        self.ended = False
        self.wake = asyncio.Event()
        self._lock = threading.Lock()
        self._in_flight = 0

    def offer(self, count: int) -> bool:
        """Reader thread: may a batch of ``count`` frames be posted? Counts drops."""
        with self._lock:
            if self._in_flight + count > self.max_pending:
                self.stats.dropped_frames += count
                return False
            self._in_flight += count
            return True

    def put(self, batch: list[Frame]) -> None:
        self.batches.append(batch)
        self.wake.set()

    def fail(self, exc: BaseException) -> None:
        if self.failure is None:
            self.failure = exc
        self.wake.set()

    def end(self) -> None:
        self.ended = True
        self.wake.set()

    def take(self) -> list[Frame]:
        """Everything waiting, merged up to MAX_BATCH_FRAMES."""
        batch = self.batches.popleft()
        while self.batches and len(batch) + len(self.batches[0]) <= MAX_BATCH_FRAMES:
            batch = batch + self.batches.popleft()
        with self._lock:
            self._in_flight -= len(batch)
        return batch


SerialFactory = Callable[..., Any]


class SlcanSource(FrameSource):
    """Frames from an slcan adapter, read fast (see the module docstring)."""

    kind = INTERFACE

    def __init__(
        self,
        spec: BusSpec | str,
        *,
        serial_factory: SerialFactory | None = None,
        max_pending_frames: int = MAX_PENDING_FRAMES,
    ) -> None:
        if isinstance(spec, str):
            spec = parse_slcanfast_spec(spec)
        else:
            _check_options(spec)
        self.spec = spec
        super().__init__(f"{INTERFACE}:{spec.name}")
        self.parser = SlcanParser(spec.name)
        self._serial_factory: SerialFactory = serial_factory or serial.serial_for_url
        self._max_pending = max_pending_frames
        self._serial: Any = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

    # ------------------------------------------------------------ reader thread side
    def _open_port(self) -> Any:
        """Open the port and start the adapter (worker thread: this blocks)."""
        baud = int(convert_option(self.spec.options.get("tty_baudrate", "115200")))
        port = self._serial_factory(
            self.spec.channel, baudrate=baud, timeout=READ_TIMEOUT_S, write_timeout=1.0
        )
        try:
            # Close first: an adapter left open by a crashed run refuses S/Z with BEL.
            port.write(b"C\r")
            port.flush()
            _drain(port, quiet_s=0.02, limit_s=0.2)
            for command in open_sequence(self.spec):
                port.write(command)
            port.flush()
        except Exception:
            with contextlib.suppress(Exception):
                port.close()
            raise
        return port

    def _read_loop(self, port: Any, loop: asyncio.AbstractEventLoop, bridge: _Bridge) -> None:
        parser = self.parser
        stop = self._stop
        now = time.time
        post = loop.call_soon_threadsafe
        try:
            while not stop.is_set():
                chunk = port.read(port.in_waiting or 1)
                if not chunk:
                    continue  # read timeout: check for stop
                frames = parser.feed(chunk, now())
                if frames and bridge.offer(len(frames)):
                    post(bridge.put, frames)
        except Exception as exc:
            if not stop.is_set():  # closing the port under the thread is not a failure
                with contextlib.suppress(RuntimeError):  # loop already closed
                    post(bridge.fail, exc)
                return
        with contextlib.suppress(RuntimeError):
            post(bridge.end)

    # ------------------------------------------------------------------- loop side
    async def _stream(self) -> AsyncIterator[Sequence[Frame]]:
        loop = asyncio.get_running_loop()
        bridge = _Bridge(self._max_pending, self.parser.stats)
        self._stop.clear()
        self.parser.restart()
        opening = asyncio.ensure_future(asyncio.to_thread(self._open_port))
        try:
            port = await asyncio.shield(opening)
        except asyncio.CancelledError:
            opening.add_done_callback(_close_opened_port)
            raise
        self._serial = port
        self._thread = threading.Thread(
            target=self._read_loop, args=(port, loop, bridge), name=f"slcan {self.spec.name}"
        )
        self._thread.daemon = True
        self._thread.start()
        yield []  # the port is open: active, before the first frame
        while True:
            await bridge.wake.wait()
            bridge.wake.clear()
            while bridge.batches:
                yield bridge.take()
            # the base class's counter, which the health page shows for every source
            self.stats.bad_lines = self.parser.stats.bad_lines
            failure = bridge.failure
            if failure is not None:
                if isinstance(failure, serial.SerialException | OSError):
                    raise ConnectionError(
                        f"slcan adapter gone or unreadable: {failure}"
                    ) from failure
                raise failure
            if bridge.ended:
                return

    def close(self) -> None:
        self._stop.set()
        port, self._serial = self._serial, None
        thread, self._thread = self._thread, None
        if port is not None:
            with contextlib.suppress(Exception):
                port.cancel_read()  # wake the reader now instead of at its timeout
        if thread is not None:
            thread.join(timeout=2 * READ_TIMEOUT_S + 0.5)
        if port is not None:
            failed = self.status is SourceStatus.ERROR
            try:
                if not failed:
                    port.write(b"C\r")  # leave the adapter closed, as we found it
                    port.flush()
            except Exception:
                logger.debug("%s: closing the adapter channel failed", self.name, exc_info=True)
            with contextlib.suppress(Exception):
                port.close()
        if self.status not in (SourceStatus.ERROR, SourceStatus.STOPPED):
            self.set_status(SourceStatus.STOPPED)

    def describe(self) -> dict[str, object]:
        out = super().describe()
        out["bad_lines"] = self.parser.stats.bad_lines  # the parser's count is the live one
        return out

    def details(self) -> dict[str, object]:
        stats = self.parser.stats
        return {
            "type": INTERFACE,
            "channel": self.spec.channel,
            "bitrate": self.spec.bitrate or DEFAULT_BITRATE,
            "adapter_errors": stats.adapter_errors,
            "dropped_frames": stats.dropped_frames,
            "timestamped": stats.timestamped,
        }


def _drain(port: Any, quiet_s: float, limit_s: float) -> None:
    """Discard the adapter's replies and stale frames until it has been quiet."""
    deadline = time.monotonic() + limit_s
    old_timeout = port.timeout
    port.timeout = quiet_s
    try:
        while time.monotonic() < deadline:
            if not port.read(max(port.in_waiting, 1)):
                break
    finally:
        port.timeout = old_timeout


def _close_opened_port(opening: asyncio.Future[Any]) -> None:
    if opening.cancelled() or opening.exception() is not None:
        return
    with contextlib.suppress(Exception):
        opening.result().close()
