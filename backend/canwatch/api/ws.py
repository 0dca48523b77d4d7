"""``/ws``: hello, snapshot, then one delta per tick; cansniffer frames on subscription.

Each client has a bounded queue and its own sender task, so the ticker only ever does
``put_nowait``. When a client's queue is full (it reads slower than the server
produces) its queued deltas are dropped and it gets a fresh snapshot once it catches
up: newest wins, and nothing it is behind on is worth sending. A send that has not
finished after ``ws_send_timeout`` (10 s) means the client is stuck: it is
disconnected. So a phone that stops reading slows neither ingestion nor other clients.

Frames messages are built per client, so their rows can be patches over exactly what
this client was sent (``_row_patches``): a held row carries its key and what changed.

Client messages are small JSON objects; a bad one (not JSON, unknown type, oversize,
bad fields) gets ``{"type":"error"}`` and the connection stays open. A client that
keeps sending junk, or floods, is closed with 1008.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import re
import time
from collections.abc import Callable, Iterable, MutableMapping
from typing import Any, Final

from fastapi import APIRouter, WebSocket
from pydantic import TypeAdapter, ValidationError
from starlette.websockets import WebSocketDisconnect, WebSocketState

from canwatch import protocol
from canwatch.api.connections import is_loopback_address
from canwatch.api.deps import origin_allowed
from canwatch.config import Settings
from canwatch.live import LiveRuntime
from canwatch.live.delta import (
    FRAME_ROW_KEY,
    FramesTick,
    FrameView,
    LiveClient,
    SerializedDelta,
    frame_row_patch,
)

logger = logging.getLogger(__name__)

router = APIRouter()

MAX_CLIENT_MESSAGE: Final = 64 * 1024  # bytes; protocol messages are < 200 bytes
RATE_WINDOW_S: Final = 1.0
MAX_MESSAGES_PER_WINDOW: Final = 50  # a UI sends a few per second at most
MAX_ERRORS: Final = 20  # bad messages per connection before it is closed
ERROR_WINDOW_S: Final = 10.0
CLOSE_POLICY: Final = 1008
CLOSE_TRY_AGAIN: Final = 1013
#: Snapshots a client may ask for (``resync``): two at once, then two a second; one
#: asked for beyond that comes when the client has a token again (never dropped).
RESYNC_BURST: Final = 2
RESYNC_PER_S: Final = 2.0
_DEVICE_KEY = re.compile(r"^[^/\s]{1,64}/\d{1,2}/\d{1,3}/\d{1,2}$")
_CLIENT_MESSAGE: TypeAdapter[Any] = TypeAdapter(protocol.ClientMessage)
_KNOWN_TYPES: Final = ("subscribe", "unsubscribe", "resync", "ping")

#: Aborts the TCP connection of a WebSocket scope; set by the server runner (the
#: ASGI interface has no way to drop a connection whose send buffer never drains).
ConnectionAborter = Callable[[MutableMapping[str, Any]], bool]


class _Snapshot:
    """Queue marker: build a snapshot from the state at the moment it is sent."""


SNAPSHOT: Final = _Snapshot()
QueueItem = SerializedDelta | _Snapshot | str


class _Control(str):
    """An answer to the client (pong, error): kept when queued deltas are dropped."""

    __slots__ = ()


class TokenBucket:
    """``rate`` per second, at most ``capacity`` saved up; starts full."""

    def __init__(self, rate: float, capacity: float) -> None:
        self.rate = rate
        self.capacity = capacity
        self.tokens = capacity
        self._at = time.monotonic()

    def _refill(self) -> None:
        now = time.monotonic()
        self.tokens = min(self.capacity, self.tokens + (now - self._at) * self.rate)
        self._at = now

    def take(self, amount: float = 1.0) -> bool:
        self._refill()
        if self.tokens >= amount:
            self.tokens -= amount
            return True
        return False

    def wait_for(self, amount: float) -> float:
        """Seconds until ``amount`` (at most a full bucket) is there."""
        self._refill()
        need = min(amount, self.capacity)
        return 0.0 if self.tokens >= need else (need - self.tokens) / self.rate

    def spend(self, amount: float) -> None:
        self._refill()
        self.tokens -= amount  # may go below 0: a big message is paid for after


class WsClient:
    """One connected dashboard: its queue, sequence numbers and frame subscription."""

    def __init__(
        self,
        websocket: WebSocket,
        runtime: LiveRuntime,
        settings: Settings,
        aborter: ConnectionAborter | None,
    ) -> None:
        self.websocket = websocket
        self.runtime = runtime
        self.queue: asyncio.Queue[QueueItem] = asyncio.Queue(settings.ws_queue)
        self.send_timeout = settings.ws_send_timeout
        self.aborter = aborter
        self.view: FrameView | None = None
        self.seq = 0  # snapshots + deltas sent
        self.frames_seq = 0
        self.bytes_sent = 0
        self.overflows = 0  # times its queued deltas were dropped
        self.stuck = False
        self.address: str | None = None  # the client's IP address (the per-address limit)
        self._wants_snapshot = False
        self._snapshot_tick = -1  # deltas of this tick or older are in the snapshot
        self._frames_full = True  # next frames message carries the whole view
        # rows as last queued to this client, by (bus, id, extended): the patch base
        self._rows_sent: dict[tuple[Any, ...], dict[str, Any]] = {}
        self._recent: list[float] = []
        self._errors: list[float] = []
        # rate by cost: snapshots on request, and the bytes this client is sent
        self._resyncs = TokenBucket(RESYNC_PER_S, RESYNC_BURST)
        self._resync_deferred = False
        self._bytes = TokenBucket(settings.ws_client_bytes_per_s, settings.ws_client_bytes_per_s)
        self.snapshots_sent = 0
        self._snapshot_size = 0  # bytes of the last snapshot sent (the next is alike)
        self.throttled_s = 0.0  # time its sender waited for its byte budget

    # ------------------------------------------------------------ from the ticker
    def on_tick(self, delta: SerializedDelta, frames: FramesTick | None) -> None:
        if self._resync_deferred:
            self._resync()
        if not self._wants_snapshot:
            self._offer(delta)
        view = self.view
        if view is not None and frames is not None and not self._wants_snapshot:
            full = self._frames_full
            rows = self._row_patches(self.runtime.frame_rows(view, None if full else frames), full)
            if rows or full:
                self._frames_full = False
                self.frames_seq += 1
                message = protocol.Frames.model_validate(
                    {
                        "seq": self.frames_seq,
                        "t": self.runtime.log_now(),
                        "subscription": view.as_dict(),
                        "rows": rows,
                    }
                )
                self._offer(message.model_dump_json())

    def _row_patches(self, rows: list[dict[str, Any]], full: bool) -> list[dict[str, Any]]:
        """Rows this client holds go as patches (changed fields only); new ones whole.

        Per client (frames messages are), so the base is exactly what it was queued; a
        dropped queue sets ``_frames_full`` and the next message starts over in full.
        """
        sent = self._rows_sent
        if full:
            sent.clear()
        out = []
        for row in rows:
            key = tuple(row[k] for k in FRAME_ROW_KEY)
            previous = sent.get(key)
            sent[key] = row
            if previous is None:
                out.append(row)
            elif (patch := frame_row_patch(previous, row)) is not None:
                out.append(patch)
        return out

    def _resync(self) -> None:
        """The client asked for a snapshot: now if it has a token, else when it does
        (asked again meanwhile, it still gets one)."""
        if self._wants_snapshot:  # one is on its way already
            self._resync_deferred = False
        elif self._resyncs.take():
            self._resync_deferred = False
            self.request_snapshot()
        else:
            self._resync_deferred = True

    def request_snapshot(self) -> None:
        if not self._wants_snapshot:
            self._wants_snapshot = True
            self._offer(SNAPSHOT)

    def _offer(self, item: QueueItem) -> None:
        try:
            self.queue.put_nowait(item)
        except asyncio.QueueFull:
            self._overflow(item)

    def _overflow(self, item: QueueItem) -> None:
        """Newest wins: drop queued deltas and frames, keep answers, resync by snapshot."""
        kept: list[QueueItem] = []
        while not self.queue.empty():
            queued = self.queue.get_nowait()
            if isinstance(queued, _Control):
                kept.append(queued)
        if isinstance(item, _Control):
            kept.append(item)
        self.overflows += 1
        self._frames_full = True  # the frames it missed are in the next full view
        self._wants_snapshot = True
        self.queue.put_nowait(SNAPSHOT)
        for answer in kept[-(self.queue.maxsize - 1) :]:
            self.queue.put_nowait(answer)

    # ------------------------------------------------------------ sender task
    async def send_loop(self) -> None:
        runtime = self.runtime
        while True:
            item = await self.queue.get()
            if isinstance(item, _Snapshot):
                # the byte budget first: the snapshot then shows the state once it is
                # sent, not the state of a second ago
                await self._wait_for_budget(self._snapshot_size)
                self._wants_snapshot = False
                self.seq += 1
                self._snapshot_tick = runtime.tick_count
                text = runtime.snapshot_text(self.seq)
                self._snapshot_size = len(text)
                self.snapshots_sent += 1
            elif isinstance(item, SerializedDelta):
                if item.tick <= self._snapshot_tick:
                    continue  # built before the snapshot it would follow: already in it
                self.seq += 1
                text = item.text(self.seq)
                await self._wait_for_budget(len(text))
            else:
                text = item
            self._bytes.spend(len(text))
            try:
                # a timeout scope, not wait_for: no task of its own per message
                async with asyncio.timeout(self.send_timeout):
                    await self.websocket.send_text(text)
            except TimeoutError:
                self.stuck = True
                logger.info("WebSocket client stuck for %.0f s: disconnecting", self.send_timeout)
                if self.aborter is not None:
                    self.aborter(self.websocket.scope)
                return
            self.bytes_sent += len(text)

    async def _wait_for_budget(self, size: int) -> None:
        """Hold this client's sender until its byte budget allows ``size`` bytes: a
        client that asks for much (snapshots, the biggest frames view) gets it at its
        budget's pace, and costs every other client nothing."""
        wait = self._bytes.wait_for(size)
        if wait > 0:
            self.throttled_s += wait
            await asyncio.sleep(wait)

    # ------------------------------------------------------------ receiving
    async def receive_loop(self) -> None:
        ws = self.websocket
        while True:
            message = await ws.receive()
            if message["type"] == "websocket.disconnect":
                return
            if self._flooding():
                await self._close(CLOSE_POLICY, "too many messages")
                return
            text = message.get("text")
            if text is None:
                self._error("binary messages are not supported; send JSON text")
            else:
                self._handle(text)
            if self._too_many_errors():
                await self._close(CLOSE_POLICY, "too many bad messages")
                return

    def _handle(self, text: str) -> None:
        if len(text) > MAX_CLIENT_MESSAGE or len(text.encode()) > MAX_CLIENT_MESSAGE:
            self._error(f"message too large ({len(text.encode())} bytes, max {MAX_CLIENT_MESSAGE})")
            return
        try:
            data = json.loads(text)
        except ValueError:
            self._error("message is not JSON")
            return
        except RecursionError:  # 64 KiB of "[": deeper than the parser goes
            self._error("message is nested too deeply; protocol messages are flat objects")
            return
        if not isinstance(data, dict):
            self._error("message must be a JSON object with a type")
            return
        kind = data.get("type")
        if kind not in _KNOWN_TYPES:
            self._error(f"unknown message type {kind!r}; expected one of {', '.join(_KNOWN_TYPES)}")
            return
        try:
            msg = _CLIENT_MESSAGE.validate_python(data)
        except ValidationError as exc:
            first = exc.errors()[0]
            where = ".".join(str(p) for p in first["loc"][1:]) or kind
            self._error(f"bad {kind} message: {where}: {first['msg']}")
            return
        if isinstance(msg, protocol.SubscribeRequest):
            self._subscribe(msg)
        elif isinstance(msg, protocol.UnsubscribeRequest):
            self.view = None
        elif isinstance(msg, protocol.ResyncRequest):
            self._resync()
        else:
            self._offer(_Control(protocol.Pong().model_dump_json()))

    def _subscribe(self, msg: protocol.SubscribeRequest) -> None:
        if (msg.bus is None) == (msg.device_key is None):
            self._error("subscribe needs exactly one of bus or device_key")
            return
        if msg.device_key is not None and not _DEVICE_KEY.match(msg.device_key):
            self._error("device_key must look like bus/device_type/manufacturer/device_number")
            return
        self.view = FrameView(bus=msg.bus, device_key=msg.device_key)
        self._frames_full = True

    def _error(self, message: str) -> None:
        self._errors.append(time.monotonic())
        self._offer(_Control(protocol.ErrorMessage(message=message).model_dump_json()))

    def _flooding(self) -> bool:
        now = time.monotonic()
        self._recent = [t for t in self._recent if now - t < RATE_WINDOW_S]
        self._recent.append(now)
        return len(self._recent) > MAX_MESSAGES_PER_WINDOW

    def _too_many_errors(self) -> bool:
        now = time.monotonic()
        self._errors = [t for t in self._errors if now - t < ERROR_WINDOW_S]
        return len(self._errors) > MAX_ERRORS

    async def _close(self, code: int, reason: str) -> None:
        logger.info("closing WebSocket client: %s", reason)
        with contextlib.suppress(Exception):
            await asyncio.wait_for(self.websocket.close(code=code, reason=reason), 2.0)


@router.websocket("/ws")
async def websocket_endpoint(websocket: WebSocket) -> None:
    app = websocket.app
    runtime: LiveRuntime = app.state.runtime
    settings: Settings = app.state.settings
    if not origin_allowed(
        websocket.headers.get("origin"),
        websocket.headers.get("host"),
        settings.allowed_origins,
        websocket.url.scheme,
    ):
        # before accept: the browser gets HTTP 403 and no connection
        await websocket.close(code=CLOSE_POLICY, reason="origin not allowed")
        return
    await websocket.accept()
    address = websocket.client.host if websocket.client is not None else None
    refusal = admission_refusal(runtime.clients, address, settings)
    if refusal is not None:
        await websocket.close(code=CLOSE_TRY_AGAIN, reason=refusal)
        return
    aborter: ConnectionAborter | None = getattr(app.state, "abort_connection", None)
    client = WsClient(websocket, runtime, settings, aborter)
    client.address = address
    client.queue.put_nowait(_Control(runtime.hello().model_dump_json()))
    client.request_snapshot()
    runtime.clients.add(client)
    sender = asyncio.create_task(client.send_loop(), name="ws-send")
    receiver = asyncio.create_task(client.receive_loop(), name="ws-receive")
    try:
        await asyncio.wait({sender, receiver}, return_when=asyncio.FIRST_COMPLETED)
    finally:
        runtime.clients.discard(client)
        for task in (sender, receiver):
            task.cancel()
        results = await asyncio.gather(sender, receiver, return_exceptions=True)
        for result in results:
            if isinstance(result, Exception) and not isinstance(
                result, (WebSocketDisconnect, asyncio.CancelledError, RuntimeError, OSError)
            ):
                logger.warning("WebSocket client ended with %r", result)
        if (
            not client.stuck
            and websocket.application_state is WebSocketState.CONNECTED
            and websocket.client_state is WebSocketState.CONNECTED
        ):
            with contextlib.suppress(Exception):
                await asyncio.wait_for(websocket.close(), 2.0)


def admission_refusal(
    clients: Iterable[LiveClient], address: str | None, settings: Settings
) -> str | None:
    """Why a new dashboard from ``address`` may not join (the close reason), or None.

    At most ``max_clients`` (64) in all and ``max_clients_per_address`` (8) from one
    address; the last ``loopback_reserved_clients`` (4) slots are for this machine, so
    phones filling the server never lock out the pit laptop's own dashboard.
    """
    present = list(clients)
    if len(present) >= settings.max_clients:
        return "too many clients"
    if not (address is None or is_loopback_address(address)):
        # the network shares what the reserve for this machine leaves
        reserved = min(settings.loopback_reserved_clients, settings.max_clients - 1)
        network = sum(
            1 for c in present if c.address is not None and not is_loopback_address(c.address)
        )
        if network >= settings.max_clients - reserved:
            return "too many clients"
    if sum(1 for c in present if c.address == address) >= settings.max_clients_per_address:
        return "too many clients from this address"
    return None


def uvicorn_aborter(server: Any) -> ConnectionAborter:
    """Drop the TCP connection behind a WebSocket scope, for a running uvicorn.Server.

    Relies on uvicorn keeping its protocol objects (each with ``scope`` and ``transport``)
    in ``server.server_state.connections``; if that ever changes this returns False and
    the stuck client is only forgotten (its socket then waits for keepalive).
    """

    def abort(scope: MutableMapping[str, Any]) -> bool:
        state = getattr(server, "server_state", None)
        for connection in list(getattr(state, "connections", ())):
            if getattr(connection, "scope", None) is scope:
                transport = getattr(connection, "transport", None)
                if transport is not None:
                    transport.abort()
                    return True
        return False

    return abort
