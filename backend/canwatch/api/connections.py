"""Connection hygiene under the app: header size and read timeouts, connection caps, stalled writes.

uvicorn's HTTP parser (httptools) sets no limit on a request's header: one 200 MB header
line held the event loop for over two minutes, with ``/api/health`` unanswered and the
RSS past 300 MB. It has no timeout for a connection that never sends a whole request,
so 1,010 idle sockets used up a 1,024-file limit and every new request was reset (and a
source that reconnected then could not open its device). None of that is the app's
business (the ASGI app only sees complete requests), so it is handled here, in a
subclass of uvicorn's ``HttpToolsProtocol`` that :mod:`canwatch.api.server` hands to
uvicorn:

- **Header size**: a request line plus headers over ``max_header_bytes`` (16 KiB),
  measured on each read before the parser sees it, is answered ``431`` and the
  connection closed; memory stays flat whatever the client sends.
- **Request read timeout**: a request must arrive whole (headers and body) within
  ``request_timeout`` (10 s) of its first byte, and a new connection must send one
  within that time: else ``408`` and close. Idle keep-alive connections are closed by
  uvicorn after ``timeout_keep_alive`` (5 s).
- **Stalled writes**: a response whose reader stops reading (the transport's buffer
  stays full) for ``write_stall_timeout`` (30 s) is aborted, which frees its socket
  and, for an export, its temporary file and the export slot.
- **Connection caps**: at most ``max_connections`` open connections (HTTP and
  WebSocket together, further lowered to what the open-file limit allows: see
  :func:`connection_cap`), at most ``max_connections_per_address`` from one address,
  and the last ``loopback_reserved_connections`` of the cap only for this machine
  (the pit laptop's own dashboard always gets in). A connection over a cap is
  answered ``503`` with ``Retry-After``, so it holds a file descriptor for half a
  second at most, and the sources, which open their own, never run out.

Every refusal closes gently: the answer, then end of our side, and what the client
still sends is read and dropped for up to 0.5 s / 64 KiB, so it reads its 431, 408 or
503 instead of a reset; at most 16 connections close this way at once (they count in
:data:`FD_RESERVE`), the rest at once.
"""

from __future__ import annotations

import asyncio
import ipaddress
import logging
import resource
from dataclasses import dataclass, field
from typing import Any, Final

from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

logger = logging.getLogger(__name__)

#: File descriptors kept free of connections: the sources (a socket or serial port
#: each, reopened on reconnect), the recording, an export's files, the `ip` polls'
#: pipes, the event loop's own.
FD_RESERVE: Final = 64
#: Descriptors one connection may hold at once: its socket and a file it is sent.
FDS_PER_CONNECTION: Final = 2
#: Whatever the limits, at least this many connections are allowed.
MIN_CONNECTIONS: Final = 16
RETRY_AFTER_S: Final = 5
#: After a refusal (431, 408, 503): how long and how much of what the client still
#: sends is read and dropped, so it can read the answer before the connection ends.
LINGER_S: Final = 0.5
LINGER_BYTES: Final = 64 * 1024
#: At most this many refused connections linger at once (part of FD_RESERVE); past
#: that a refusal closes at once.
MAX_LINGERING: Final = 16


@dataclass(frozen=True, slots=True)
class ConnectionLimits:
    max_header_bytes: int = 16 * 1024
    request_timeout: float = 10.0
    write_stall_timeout: float = 30.0
    max_connections: int = 512
    max_connections_per_address: int = 32
    loopback_reserved_connections: int = 16


@dataclass(slots=True)
class ConnectionGuard:
    """The limits in force and what they refused (``/api/health`` shows the counts)."""

    limits: ConnectionLimits
    #: ``limits.max_connections`` lowered to what the open-file limit allows.
    cap: int
    refused: int = 0
    header_too_large: int = 0
    timed_out: int = 0
    stalled: int = 0
    lingering: int = 0  # refused connections being closed gently (at most MAX_LINGERING)
    #: connections by client address (HTTP and WebSocket), kept by the protocol class
    by_address: dict[str, int] = field(default_factory=dict)

    @property
    def open(self) -> int:
        return sum(self.by_address.values())

    def admit(self, address: str | None) -> bool:
        """May a new connection from ``address`` stay open? Counts it when yes."""
        limits = self.limits
        total = self.open
        key = address or ""
        over = total >= self.cap
        if not (address is None or is_loopback_address(address)):
            # the network shares what the reserve for this machine leaves
            reserved = min(limits.loopback_reserved_connections, self.cap - 1)
            network = sum(n for a, n in self.by_address.items() if not _is_local(a))
            over = over or network >= self.cap - reserved
        if over or self.by_address.get(key, 0) >= limits.max_connections_per_address:
            self.refused += 1
            return False
        self.by_address[key] = self.by_address.get(key, 0) + 1
        return True

    def release(self, address: str | None) -> None:
        key = address or ""
        count = self.by_address.get(key, 0) - 1
        if count > 0:
            self.by_address[key] = count
        else:
            self.by_address.pop(key, None)


def _is_local(key: str) -> bool:
    return not key or is_loopback_address(key)


def is_loopback_address(address: str) -> bool:
    try:
        return ipaddress.ip_address(address.split("%", 1)[0]).is_loopback
    except ValueError:
        return False


def open_file_limit() -> int | None:
    """The soft RLIMIT_NOFILE of this process; None when unlimited or unknown."""
    try:
        soft, _ = resource.getrlimit(resource.RLIMIT_NOFILE)
    except (OSError, ValueError):
        return None
    return None if soft == resource.RLIM_INFINITY else int(soft)


def connection_cap(max_connections: int, nofile: int | None) -> int:
    """``max_connections``, lowered so that connections (2 descriptors each at worst)
    plus :data:`FD_RESERVE` fit in the open-file limit ``nofile``."""
    if nofile is None:
        return max_connections
    allowed = (nofile - FD_RESERVE) // FDS_PER_CONNECTION
    return max(MIN_CONNECTIONS, min(max_connections, allowed))


_STATUS_TEXT: Final = {
    408: b"Request Timeout",
    431: b"Request Header Fields Too Large",
    503: b"Service Unavailable",
}


def _plain_response(status: int, message: str, extra: bytes = b"") -> bytes:
    body = message.encode("ascii")
    return (
        b"HTTP/1.1 %d %s\r\ncontent-type: text/plain; charset=utf-8\r\n"
        b"content-length: %d\r\nconnection: close\r\n%s\r\n%s"
        % (status, _STATUS_TEXT[status], len(body), extra, body)
    )


class GuardedHttpProtocol(HttpToolsProtocol):
    """uvicorn's httptools protocol with the limits of :class:`ConnectionGuard`.

    A subclass per server (:func:`guarded_protocol`) carries the guard as a class
    attribute: uvicorn builds protocols with a fixed set of arguments.
    """

    guard: ConnectionGuard

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._address: str | None = None
        self._admitted = False
        self._awaiting_request = True  # between requests, or inside one not yet whole
        self._header_bytes = 0  # of the request being received, counted before parsing
        self._header_tail = b""  # the last 3 bytes read, for a blank line split in two
        self._in_headers = True
        self._read_timer: asyncio.TimerHandle | None = None
        self._stall_timer: asyncio.TimerHandle | None = None
        self._upgraded = False
        self._lingering = False
        self._linger_left = 0

    # ------------------------------------------------------------ connection
    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._address = self.client[0] if self.client else None
        if not self.guard.admit(self._address):
            logger.debug("refusing a connection from %s: over a connection cap", self._address)
            self._reply_and_close(
                503,
                "too many connections; try again",
                b"retry-after: %d\r\n" % RETRY_AFTER_S,
            )
            return
        self._admitted = True
        self._start_read_timer()

    def connection_lost(self, exc: Exception | None) -> None:
        self._cancel_timers()
        if self._lingering:
            self._lingering = False
            self.guard.lingering -= 1
        if self._admitted and not self._upgraded:
            self._admitted = False
            self.guard.release(self._address)
        super().connection_lost(exc)

    def handle_websocket_upgrade(self) -> None:
        # the WebSocket protocol takes the transport over; the guard's count moves
        # with it (released when that connection is lost, see guarded_ws_protocol)
        self._cancel_timers()
        self._upgraded = True
        super().handle_websocket_upgrade()
        new_protocol = self.transport.get_protocol()
        if self._admitted and isinstance(new_protocol, _GuardedWebSocket):
            new_protocol.guarded_address = (self.guard, self._address)
        elif self._admitted:
            self.guard.release(self._address)
        self._admitted = False

    # ------------------------------------------------------------ reading
    def data_received(self, data: bytes) -> None:
        if self._lingering:  # answered and closing: read nothing more
            self._linger_left -= len(data)
            if self._linger_left < 0:
                self.transport.abort()
            return
        if self._in_headers:
            # measured before the parser sees the bytes: where the header ends in this
            # read (the blank line, maybe split over two reads), or the whole read
            window = self._header_tail + data
            end = window.find(b"\r\n\r\n")
            if end >= 0:
                size = self._header_bytes + end + 4 - len(self._header_tail)
            else:
                size = self._header_bytes + len(data)
            limit = self.guard.limits.max_header_bytes
            if size > limit:
                self.guard.header_too_large += 1
                self._reply_and_close(431, f"request header over {limit} bytes")
                return
            self._header_bytes += len(data)
            self._header_tail = window[-3:]
        super().data_received(data)

    def on_message_begin(self) -> None:
        super().on_message_begin()
        # the count is not reset here: this read was counted already, before parsing
        self._in_headers = True
        self._awaiting_request = True
        if self._read_timer is None:
            self._start_read_timer()

    def on_headers_complete(self) -> None:
        self._in_headers = False
        self._header_bytes = 0
        self._header_tail = b""
        super().on_headers_complete()

    def on_message_complete(self) -> None:
        super().on_message_complete()
        self._awaiting_request = False
        if self._read_timer is not None:
            self._read_timer.cancel()
            self._read_timer = None

    def _start_read_timer(self) -> None:
        self._read_timer = self.loop.call_later(
            self.guard.limits.request_timeout, self._read_timed_out
        )

    def _read_timed_out(self) -> None:
        self._read_timer = None
        if self.transport.is_closing() or not self._awaiting_request:
            return
        self.guard.timed_out += 1
        if self.cycle is None or not self.cycle.response_started:
            self._reply_and_close(408, "request not received in time")
        else:
            self.transport.close()

    # ------------------------------------------------------------ writing
    def pause_writing(self) -> None:
        super().pause_writing()
        if self._stall_timer is None:
            self._stall_timer = self.loop.call_later(
                self.guard.limits.write_stall_timeout, self._write_stalled
            )

    def resume_writing(self) -> None:
        super().resume_writing()
        if self._stall_timer is not None:
            self._stall_timer.cancel()
            self._stall_timer = None

    def _write_stalled(self) -> None:
        self._stall_timer = None
        if not self.transport.is_closing():
            self.guard.stalled += 1
            logger.info("aborting a response its reader stopped reading: %s", self._address)
        self.transport.abort()

    # ------------------------------------------------------------ helpers
    def _reply_and_close(self, status: int, message: str, extra: bytes = b"") -> None:
        """Answer, then a lingering close: end our side (FIN after the answer) and drop
        what the client still sends for a moment, so it reads the answer instead of a
        reset; a client that keeps sending past :data:`LINGER_BYTES` is cut off."""
        self._cancel_timers()
        transport = self.transport
        if transport.is_closing() or self._lingering:
            return
        transport.write(_plain_response(status, message, extra))
        guard = self.guard
        if guard.lingering >= MAX_LINGERING or not transport.can_write_eof():
            transport.close()  # a flood of refusals must not hold descriptors
            return
        transport.write_eof()
        guard.lingering += 1
        self._lingering = True
        self._linger_left = LINGER_BYTES
        self._read_timer = self.loop.call_later(LINGER_S, transport.abort)

    def _cancel_timers(self) -> None:
        for timer in (self._read_timer, self._stall_timer):
            if timer is not None:
                timer.cancel()
        self._read_timer = self._stall_timer = None


class _GuardedWebSocket:
    """Marker of the WebSocket protocol class made by :func:`guarded_ws_protocol`."""

    guarded_address: tuple[ConnectionGuard, str | None] | None = None


def guarded_protocol(guard: ConnectionGuard) -> type[GuardedHttpProtocol]:
    """The HTTP protocol class of one server, bound to its guard."""
    return type("CanwatchHttpProtocol", (GuardedHttpProtocol,), {"guard": guard})


def guarded_ws_protocol(base: type[asyncio.Protocol]) -> type[asyncio.Protocol]:
    """uvicorn's WebSocket protocol class, giving the guard its count back when the
    upgraded connection ends."""

    def connection_lost(self: Any, exc: Exception | None) -> None:
        held, self.guarded_address = self.guarded_address, None
        if held is not None:
            guard, address = held
            guard.release(address)
        base.connection_lost(self, exc)

    return type(
        "CanwatchWebSocketProtocol",
        (base, _GuardedWebSocket),
        {"connection_lost": connection_lost},
    )
