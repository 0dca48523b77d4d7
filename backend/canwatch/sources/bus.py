"""Live CAN buses through python-can: a roboRIO or SystemCore SocketCAN bus, a CANable
on slcan, a socketcand bridge, python-can's in-process ``virtual`` bus for tests.

Why python-can's own Notifier + AsyncBufferedReader and not a thread of our own: they
are the library's supported bridge into asyncio and pick the cheapest mechanism per
interface (the loop watches the bus file descriptor where there is one, a receive
thread otherwise). Two gaps in python-can 4.6 are closed here, narrowly, by subclassing
(python-can issue #1865): a ``recv`` that raises inside the event-loop reader never
reaches ``on_error`` (it is only logged, and a dead serial port then spins the loop),
and ``AsyncBufferedReader`` ignores ``on_error``, leaving its consumer waiting forever.
With both closed, a bus that fails ends :meth:`LiveBusSource._stream` with the bus's
exception, so the source goes to status error.
Likewise python-can's socketcand client, which takes a server that closed the
connection for a silent bus: :class:`_SocketcandBus` turns end of stream into an error.

Bus specs on the command line read ``IFACE:CHANNEL[@BITRATE][,key=value...]``, e.g.
``socketcan:can_s1``, ``slcan:/dev/ttyACM0@1000000``, ``virtual:test,name=demo_bus``.
"""

from __future__ import annotations

import asyncio
import logging
import re
import socket
import time
from collections.abc import AsyncIterator, Sequence
from dataclasses import dataclass, field
from pathlib import PurePath
from typing import Any, Final

import can
from can.interfaces.socketcand import SocketCanDaemonBus

from canwatch.frame import Frame
from canwatch.sources.base import FrameSource, SourceStatus
from canwatch.sources.readers import frame_from_message
from canwatch.sources.socketcan import SocketcanReader

logger = logging.getLogger(__name__)

#: The receive thread (buses without a file descriptor) checks for shutdown this
#: often; it bounds how long :meth:`LiveBusSource.close` can block the event loop.
_RX_POLL_S: Final = 0.05
_STOP_JOIN_S: Final = 1.0
_SOCKETCAND_PROBE_S: Final = 2.0

_RESERVED_OPTIONS: Final = frozenset(("interface", "channel", "bitrate"))
_TRUE: Final = frozenset(("true", "yes", "on"))
_FALSE: Final = frozenset(("false", "no", "off"))
_INT_RE: Final = re.compile(r"[+-]?\d+")
_FLOAT_RE: Final = re.compile(r"[+-]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][+-]?\d+)?")
_BITRATE_RE: Final = re.compile(r"(\d+(?:\.\d+)?)([kKmM]?)")


@dataclass(frozen=True)
class BusSpec:
    """Which python-can bus to open and the canwatch bus name its frames carry.

    ``options`` keeps the values as typed; :meth:`bus_kwargs` converts them.
    """

    interface: str
    channel: str
    bitrate: int | None = None
    name: str = ""
    options: dict[str, str] = field(default_factory=dict, hash=False)

    def bus_kwargs(self) -> dict[str, Any]:
        """Keyword arguments for ``can.Bus``."""
        kwargs: dict[str, Any] = {"interface": self.interface, "channel": self.channel}
        if self.bitrate is not None:
            kwargs["bitrate"] = self.bitrate
        kwargs.update({key: convert_option(value) for key, value in self.options.items()})
        return kwargs

    def __str__(self) -> str:
        text = f"{self.interface}:{self.channel}"
        if self.bitrate is not None:
            text += f"@{self.bitrate}"
        if self.name != default_bus_name(self.channel):
            text += f",name={self.name}"
        return text + "".join(f",{key}={value}" for key, value in self.options.items())


def convert_option(value: str) -> bool | int | float | str:
    """An option value as python-can wants it.

    ``true/false/yes/no/on/off`` (any case) become bools, decimal integers ints,
    decimal numbers with a point or exponent floats; everything else (host names,
    paths, ``0x`` values) stays a string.
    """
    lowered = value.lower()
    if lowered in _TRUE:
        return True
    if lowered in _FALSE:
        return False
    if _INT_RE.fullmatch(value):
        return int(value)
    if _FLOAT_RE.fullmatch(value):
        return float(value)
    return value


def default_bus_name(channel: str) -> str:
    """``can0`` stays ``can0``; a device path like ``/dev/ttyACM0`` becomes ``ttyACM0``."""
    if "/" in channel or "\\" in channel:
        return PurePath(channel.replace("\\", "/")).name or channel
    return channel


def parse_bus_spec(text: str) -> BusSpec:
    """Parse ``IFACE:CHANNEL[@BITRATE][,key=value...]``; ValueError with a one-line reason.

    The interface ends at the first colon (channels may contain colons). ``@`` sets the
    CAN bitrate (``1000000``, ``500k``, ``1M``); an slcan serial baud rate is the
    ``tty_baudrate=`` option. ``name=`` sets the bus name frames carry.
    """
    spec_text = text.strip()
    if not spec_text:
        raise ValueError("empty bus spec; expected IFACE:CHANNEL[@BITRATE][,key=value...]")
    interface, colon, rest = spec_text.partition(":")
    interface = interface.strip().lower()
    if not colon or not interface:
        raise ValueError("expected IFACE:CHANNEL[@BITRATE][,key=value...], e.g. socketcan:can0")
    if interface not in can.interfaces.VALID_INTERFACES:
        known = ", ".join(sorted(can.interfaces.VALID_INTERFACES))
        raise ValueError(f"unknown CAN interface {interface!r}; python-can knows: {known}")

    channel_part, *option_parts = (part.strip() for part in rest.split(","))
    channel, at, bitrate_text = channel_part.rpartition("@")
    if not at:
        channel, bitrate_text = channel_part, ""
    channel = channel.strip()
    if not channel:
        raise ValueError(f"missing channel after {interface!r}:")
    if any(ch.isspace() for ch in channel):
        raise ValueError(f"channel {channel!r} contains spaces")
    bitrate = _parse_bitrate(bitrate_text.strip()) if at else None

    options: dict[str, str] = {}
    name: str | None = None
    for part in option_parts:
        key, equals, value = part.partition("=")
        key, value = key.strip(), value.strip()
        if not equals or not key.isidentifier():
            raise ValueError(f"option {part!r} is not key=value")
        if key in options or (key == "name" and name is not None):
            raise ValueError(f"option {key!r} given twice")
        if key in _RESERVED_OPTIONS:
            raise ValueError(f"set {key} with IFACE:CHANNEL@BITRATE, not as {key}=")
        if key == "name":
            name = _check_name(value)
        else:
            options[key] = value
    return BusSpec(
        interface=interface,
        channel=channel,
        bitrate=bitrate,
        name=name if name is not None else default_bus_name(channel),
        options=options,
    )


def _parse_bitrate(text: str) -> int:
    match = _BITRATE_RE.fullmatch(text)
    if match is None:
        raise ValueError(f"bitrate {text!r} is not a number (e.g. 1000000)")
    scale = {"": 1, "k": 1_000, "m": 1_000_000}[match.group(2).lower()]
    value = float(match.group(1)) * scale
    if value <= 0 or value != int(value):
        raise ValueError(f"bitrate {text!r} must be a positive integer")
    return int(value)


def _check_name(name: str) -> str:
    # The name ends up as the interface field of candump lines: no spaces.
    if not name or not name.isprintable() or any(ch.isspace() for ch in name):
        raise ValueError(f"name {name!r} must be non-empty, no spaces")
    return name


# Put in the reader's queue to wake the consumer when the bus failed.
_BUS_FAILED: Final = can.Message()


class _BusReader(can.AsyncBufferedReader):
    """AsyncBufferedReader that hands a bus failure to whoever awaits the next message."""

    def __init__(self) -> None:
        super().__init__()
        self.failure: Exception | None = None

    def on_error(self, exc: Exception) -> None:
        # Called in the event loop thread (the Notifier routes it there).
        if self.failure is None:
            self.failure = exc
            self.buffer.put_nowait(_BUS_FAILED)


class _Notifier(can.Notifier):
    """can.Notifier whose event-loop reader reports recv failures like its thread does."""

    def _on_message_available(self, bus: can.BusABC) -> None:
        try:
            super()._on_message_available(bus)
        except Exception as exc:
            self.exception = exc
            # A dead device's descriptor stays readable: stop watching it or the
            # loop calls us again at once, forever.
            if self._loop is not None:
                for reader in self._readers:
                    if isinstance(reader, int):
                        self._loop.remove_reader(reader)
            if not self._on_error(exc):
                raise

    def _rx_thread(self, bus: can.BusABC) -> None:
        # With a loop, python-can hands the failure to on_error through the loop and
        # then re-raises it in this thread, which prints a traceback on the console
        # for an unplugged adapter; the failure is already on its way, so end quietly.
        try:
            super()._rx_thread(bus)
        except Exception as exc:
            if self._loop is None:
                raise
            logger.debug("receive thread ended: %r", exc)


class LiveBusSource(FrameSource):
    """Frames from one live python-can bus; ``kind`` is the python-can interface name."""

    kind = "live"

    def __init__(self, spec: BusSpec | str) -> None:
        self.spec = parse_bus_spec(spec) if isinstance(spec, str) else spec
        super().__init__(f"{self.spec.interface}:{self.spec.name}")
        self.kind = self.spec.interface
        self._bus: can.BusABC | None = None
        self._notifier: _Notifier | None = None
        self._socketcan: SocketcanReader | None = None

    def details(self) -> dict[str, object]:
        return {
            "type": "bus",
            "interface": self.spec.interface,
            "channel": self.spec.channel,
            "bitrate": self.spec.bitrate,
            "dropped_frames": self._socketcan.dropped if self._socketcan is not None else None,
        }

    def take_queued(self) -> Sequence[Frame]:
        """Every frame the SocketCAN reader's socket holds now, counted as the reader's
        batches are (the live ticker takes them before it judges: sources/socketcan.py);
        nothing for other interfaces, or while the bus is not active. A failing socket is
        left to the reader, which is woken to raise it."""
        reader = self._socketcan
        if reader is None or self.status is not SourceStatus.ACTIVE:
            return []
        try:
            batch = reader.take()
        except Exception:
            reader.wake()
            return []
        if batch:
            self.stats.frames += len(batch)
            self.stats.batches += 1
        return batch

    async def _open_bus(self) -> can.BusABC:
        # Opening can block for seconds (slcan sleeps after opening the port, USB
        # adapters enumerate), so it runs in a worker thread.
        kwargs = self.spec.bus_kwargs()
        opener = _open_socketcand if self.spec.interface == "socketcand" else can.Bus
        opening = asyncio.ensure_future(asyncio.to_thread(opener, **kwargs))
        try:
            return await asyncio.shield(opening)
        except asyncio.CancelledError:
            # The thread cannot be interrupted; shut the bus down when it arrives.
            opening.add_done_callback(_shutdown_opened_bus)
            raise

    async def _stream(self) -> AsyncIterator[Sequence[Frame]]:
        loop = asyncio.get_running_loop()
        self._bus = await self._open_bus()
        sock = getattr(self._bus, "socket", None)
        if self.spec.interface == "socketcan" and isinstance(sock, socket.socket):
            # our chunked reader: every queued frame per wake-up (sources/socketcan.py)
            self._socketcan = SocketcanReader(sock, self.spec.name)
            yield []  # the bus is open: active, even before the first frame arrives
            async for frames in self._socketcan.batches():
                yield frames
            return
        reader = _BusReader()
        self._notifier = _Notifier(self._bus, [reader], timeout=_RX_POLL_S, loop=loop)
        yield []  # the bus is open: active, even before the first frame arrives

        bus_name = self.spec.name
        queue = reader.buffer
        while True:
            msg = await queue.get()
            batch: list[Frame] = []
            # One wake-up, one batch: take everything already buffered without awaiting.
            while msg is not _BUS_FAILED:
                frame = frame_from_message(msg, bus_name)
                if not frame.timestamp:  # interfaces without hardware time leave 0
                    frame.timestamp = time.time()
                batch.append(frame)
                try:
                    msg = queue.get_nowait()
                except asyncio.QueueEmpty:
                    break
            if batch:
                yield batch
            if msg is _BUS_FAILED:
                assert reader.failure is not None
                raise reader.failure

    def close(self) -> None:
        notifier, self._notifier = self._notifier, None
        if notifier is not None:
            try:
                notifier.stop(timeout=_STOP_JOIN_S)
            except Exception:
                logger.warning("%s: stopping the notifier failed", self.name, exc_info=True)
        bus, self._bus = self._bus, None
        if bus is not None:
            try:
                bus.shutdown()
            except Exception:
                # After a failure (device unplugged) a clean shutdown is not expected.
                failed = self.status is SourceStatus.ERROR
                logger.log(
                    logging.DEBUG if failed else logging.WARNING,
                    "%s: bus shutdown failed",
                    self.name,
                    exc_info=True,
                )
        # run() does not reach its "stopped" when the task is cancelled; a closed bus
        # that did not fail is stopped.
        if self.status not in (SourceStatus.ERROR, SourceStatus.STOPPED):
            self.set_status(SourceStatus.STOPPED)


class _SocketcandBus(SocketCanDaemonBus):
    """python-can's socketcand client, noticing when the server closes the connection.

    Its ``_recv_internal`` reads ``b""`` from a closed socket as "no message yet", so a
    socketcand server that goes away (robot rebooted, bridge restarted) leaves the bus
    looking alive and silent forever, with the receive thread spinning on a socket that
    is always readable. After each empty receive this peeks at the socket: end of
    stream is a :class:`can.CanOperationError`, which fails the source (and so gets it
    reconnected).
    """

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        msg, filtered = super()._recv_internal(timeout)  # type: ignore[no-untyped-call]
        if msg is None and self._peer_closed():
            raise can.CanOperationError("socketcand server closed the connection")
        return msg, filtered

    def _peer_closed(self) -> bool:
        sock = getattr(self, "_SocketCanDaemonBus__socket", None)  # the parent's private
        if not isinstance(sock, socket.socket):
            return False
        try:
            return sock.recv(1, socket.MSG_PEEK | socket.MSG_DONTWAIT) == b""
        except (BlockingIOError, InterruptedError):
            return False  # open, nothing to read
        except OSError:
            return True  # reset, closed by shutdown(): gone either way


def _open_socketcand(**kwargs: Any) -> can.BusABC:
    """Probe the server first: python-can retries a refused connect for 10 s in a busy
    loop, logging a warning per attempt, which is what every reconnect attempt to a
    server that is down would cost."""
    kwargs.pop("interface", None)
    host, port = kwargs.get("host"), kwargs.get("port")
    if host is None or port is None:
        raise can.CanInitializationError(
            "socketcand needs host= and port=, e.g. socketcand:can0,host=10.0.0.2,port=29536"
        )
    with socket.create_connection((str(host), int(port)), timeout=_SOCKETCAND_PROBE_S):
        pass
    return _SocketcandBus(**kwargs)  # type: ignore[no-untyped-call]


def _shutdown_opened_bus(opening: asyncio.Future[can.BusABC]) -> None:
    if opening.cancelled() or opening.exception() is not None:
        return
    try:
        opening.result().shutdown()
    except Exception:
        logger.warning("shutting down a bus opened after cancel failed", exc_info=True)
