"""Bus health from the Linux kernel: CAN controller state and error counters.

A SocketCAN socket never tells you the controller is error-passive or how often it
went bus-off (python-can's ``SocketcanBus.state`` always says ACTIVE); the kernel keeps
all of it per interface and ``ip`` prints it::

    ip -details -statistics -json link show dev can_s0

This module polls that command once a second (one call for every bus, then one for each
bus that call did not show) and turns the JSON into a
:class:`BusHealth`, including the four counters FRC teams know from the Driver
Station's CAN diagnostics:

=================  ===============================  ===================================
Driver Station     here                             from (iproute2 JSON)
=================  ===============================  ===================================
Bus Off            :attr:`BusHealth.bus_off`        linkinfo.info_xstats.bus_off
TX Full            :attr:`BusHealth.tx_full`        stats64.tx.dropped (see below)
Receive            :attr:`BusHealth.receive_errors`   linkinfo.info_data.berr_counter.rx
Transmit           :attr:`BusHealth.transmit_errors`  linkinfo.info_data.berr_counter.tx
=================  ===============================  ===================================

"Receive" and "Transmit" are the controller's error counters (REC/TEC), not frame
counts: TEC >= 128 is error-passive, > 255 bus-off. "TX Full" on a roboRIO counts
sends refused because the transmit buffer was full; the nearest SocketCAN counter in
``ip link`` is the transmit ``dropped`` count. A send refused with ENOBUFS because the
queueing discipline is full is counted only by ``tc -s qdisc``, which is not read here.

Where the keys come from (iproute2 ``ip/iplink_can.c`` and ``ip/ipaddress.c``):
``linkinfo.info_data`` holds ``state`` (ERROR-ACTIVE, ERROR-WARNING, ERROR-PASSIVE,
BUS-OFF, STOPPED, SLEEPING), ``berr_counter`` {tx, rx} (only for drivers that can read
the counters), ``restart_ms``, ``bittiming`` and, on CAN FD, ``data_bittiming``;
``linkinfo.info_xstats`` holds {restarts, bus_error, arbitration_lost, error_warning,
error_passive, bus_off}; ``stats64.rx`` {bytes, packets, errors, dropped, over_errors,
multicast} and ``stats64.tx`` {bytes, packets, errors, dropped, carrier_errors,
collisions}. ``sample_point`` is a number in older releases and a string in newer ones;
it is not used. Old releases (before the JSON conversion of the CAN state) wrote
``state ERROR-ACTIVE`` as bare text into the JSON; :func:`parse_ip_link_json` repairs
that one known defect rather than losing the bus.

Why a subprocess and not a netlink socket of our own: ``ip`` is on every Linux that has
SocketCAN (SystemCore, a laptop, the Docker image), its JSON is a stable interface, and
a netlink client would mean a dependency or a few hundred lines of struct packing for
a once-a-second read. Each call is bounded in time and output. The every-link read goes
to one long-running ``ip -batch -`` child (:mod:`canwatch.sources.ip_batch`: the same
JSON without a process start a second); when it gives no answer the poll makes a
one-shot call, and after three such failures in a row the poller keeps to those.

Why every link and not ``ip link show type can``: iproute2 6.1 answers that filter with
empty objects (``[{},{},{}]``); the links are filtered here by ``link_type``. A bus that
call does not show (a missing adapter), or every bus when it fails, is read with its own
``dev`` call, so one bus never hides the others and each keeps its own reason.

Why one long module: parsing the ``ip`` JSON, judging changes and polling share one
data model (:class:`BusHealth`); the parser alone is half of it, for the quirks above.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import re
import time
from collections.abc import Awaitable, Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from enum import StrEnum
from typing import Any, Final, Literal

from canwatch.sources.ip_batch import IpBatch, resolve_program

__all__ = [
    "BusHealth",
    "BusHealthChange",
    "BusHealthPoller",
    "CanState",
    "CommandResult",
    "IpLinkParseError",
    "parse_ip_link_json",
    "run_command",
]

logger = logging.getLogger(__name__)

POLL_INTERVAL_S: Final = 1.0
COMMAND_TIMEOUT_S: Final = 2.0
#: One CAN link's JSON is about 1.5 kB; anything near this is not ``ip`` talking.
MAX_OUTPUT_BYTES: Final = 256 * 1024
#: batch children that fail in a row (no answer at all) before the poller keeps to
#: one-shot calls: an ``ip`` without a batch mode, or one that does not flush
BATCH_FAILURES_TO_GIVE_UP: Final = 3


class CanState(StrEnum):
    """Controller state as the kernel reports it (``can_state_names`` in iproute2)."""

    ERROR_ACTIVE = "ERROR-ACTIVE"  # healthy: TEC and REC below 96
    ERROR_WARNING = "ERROR-WARNING"  # a counter reached 96: wiring or termination trouble
    ERROR_PASSIVE = "ERROR-PASSIVE"  # a counter reached 128: frames still flow, barely
    BUS_OFF = "BUS-OFF"  # TEC passed 255: this controller stopped sending
    STOPPED = "STOPPED"  # interface down (``ip link set ... down``) or not started
    SLEEPING = "SLEEPING"
    UNKNOWN = "UNKNOWN"  # the driver reports no state (or one newer than this list)


#: States worth an alarm while they hold, with their severity.
_BAD_STATES: Final[Mapping[CanState, Literal["critical", "warning"]]] = {
    CanState.BUS_OFF: "critical",
    CanState.ERROR_PASSIVE: "warning",
    CanState.ERROR_WARNING: "warning",
    CanState.STOPPED: "warning",
}


class IpLinkParseError(ValueError):
    """``ip`` printed something that is not the JSON it documents."""


@dataclass(frozen=True, slots=True)
class BusHealth:
    """One reading of one SocketCAN interface.

    Counters are cumulative since the interface was created (they reset when a USB
    adapter is unplugged and plugged back in). ``tx_error_counter``/``rx_error_counter``
    are None when the driver cannot read the controller's counters.
    """

    bus: str
    state: CanState
    operstate: str  # "UP", "DOWN", "UNKNOWN" (the kernel's link state, not CAN's)
    up: bool  # administratively up (the UP flag)
    tx_error_counter: int | None  # TEC
    rx_error_counter: int | None  # REC
    bus_off_count: int = 0
    restarts: int = 0  # automatic (restart-ms) or manual restarts after bus-off
    bus_errors: int = 0
    arbitration_lost: int = 0
    error_warning_count: int = 0  # times the controller entered ERROR-WARNING
    error_passive_count: int = 0  # times it entered ERROR-PASSIVE
    rx_frames: int = 0
    tx_frames: int = 0
    rx_errors: int = 0
    tx_errors: int = 0
    rx_dropped: int = 0  # the kernel had no room for a received frame
    rx_overruns: int = 0  # controller FIFO overrun (stats64.rx.over_errors): frames lost
    tx_dropped: int = 0
    bitrate: int | None = None
    data_bitrate: int | None = None  # CAN FD data phase
    restart_ms: int | None = None  # 0: a bus-off bus stays off until restarted by hand

    # ----------------------------------------------- the Driver Station's four
    @property
    def bus_off(self) -> int:
        return self.bus_off_count

    @property
    def tx_full(self) -> int:
        return self.tx_dropped

    @property
    def receive_errors(self) -> int | None:
        return self.rx_error_counter

    @property
    def transmit_errors(self) -> int | None:
        return self.tx_error_counter

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["state"] = self.state.value
        out["driver_station"] = {
            "bus_off": self.bus_off,
            "tx_full": self.tx_full,
            "receive": self.receive_errors,
            "transmit": self.transmit_errors,
        }
        return out


# ------------------------------------------------------------------------- parsing

_STATE_NAMES: Final = "|".join(re.escape(s.value) for s in CanState)
# Old iproute2 printed the state with fprintf even in JSON mode: bare text between
# two JSON values, with the separating comma (if any) after it.
_BARE_STATE_RE: Final = re.compile(rf"state ({_STATE_NAMES}) ")


def _repair_bare_state(text: str) -> str:
    def fix(match: re.Match[str]) -> str:
        before = text[: match.start()].rstrip()
        after = text[match.end() :].lstrip()
        field = f'"state":"{match.group(1)}"'
        if before.endswith("{"):
            # first member of info_data: the next member has no comma of its own
            return field + ("," if after.startswith('"') else "")
        return "," + field

    return _BARE_STATE_RE.sub(fix, text)


def _int(obj: Mapping[str, Any], key: str) -> int:
    value = obj.get(key, 0)
    return int(value) if isinstance(value, int | float) and not isinstance(value, bool) else 0


def _opt_int(obj: Mapping[str, Any] | None, key: str) -> int | None:
    if not isinstance(obj, Mapping):
        return None
    value = obj.get(key)
    if isinstance(value, int | float) and not isinstance(value, bool):
        return int(value)
    return None


def _mapping(obj: Any, key: str) -> Mapping[str, Any]:
    value = obj.get(key) if isinstance(obj, Mapping) else None
    return value if isinstance(value, Mapping) else {}


def _parse_link(link: Mapping[str, Any]) -> BusHealth | None:
    if link.get("link_type") != "can":
        return None  # lo, eth0, wlan0 (a vcan is "can" too and reads as state UNKNOWN)
    name = link.get("ifname")
    if not isinstance(name, str) or not name:
        return None
    linkinfo = _mapping(link, "linkinfo")
    data = _mapping(linkinfo, "info_data")
    xstats = _mapping(linkinfo, "info_xstats")
    stats = _mapping(link, "stats64")
    rx, tx = _mapping(stats, "rx"), _mapping(stats, "tx")
    berr = data.get("berr_counter")
    state_text = data.get("state")
    try:
        state = CanState(state_text) if isinstance(state_text, str) else CanState.UNKNOWN
    except ValueError:
        state = CanState.UNKNOWN
    flags = link.get("flags")
    operstate = link.get("operstate")
    return BusHealth(
        bus=name,
        state=state,
        operstate=operstate if isinstance(operstate, str) else "UNKNOWN",
        up=isinstance(flags, list) and "UP" in flags,
        tx_error_counter=_opt_int(berr, "tx"),
        rx_error_counter=_opt_int(berr, "rx"),
        bus_off_count=_int(xstats, "bus_off"),
        restarts=_int(xstats, "restarts"),
        bus_errors=_int(xstats, "bus_error"),
        arbitration_lost=_int(xstats, "arbitration_lost"),
        error_warning_count=_int(xstats, "error_warning"),
        error_passive_count=_int(xstats, "error_passive"),
        rx_frames=_int(rx, "packets"),
        tx_frames=_int(tx, "packets"),
        rx_errors=_int(rx, "errors"),
        tx_errors=_int(tx, "errors"),
        rx_dropped=_int(rx, "dropped"),
        rx_overruns=_int(rx, "over_errors"),
        tx_dropped=_int(tx, "dropped"),
        bitrate=_opt_int(_mapping(data, "bittiming"), "bitrate")
        or _opt_int(data, "bittiming_bitrate"),
        data_bitrate=_opt_int(_mapping(data, "data_bittiming"), "bitrate")
        or _opt_int(data, "data_bittiming_bitrate"),
        restart_ms=_opt_int(data, "restart_ms"),
    )


def parse_ip_link_json(text: str) -> list[BusHealth]:
    """The CAN links in the output of ``ip -details -statistics -json link show``.

    Links that are not CAN (``lo``, ``eth0``) are skipped; a ``vcan`` has no
    controller and reads as state UNKNOWN with zero counters. Raises
    :class:`IpLinkParseError` when the text is not the documented JSON.
    """
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        repaired = _repair_bare_state(text)
        if repaired == text:
            raise IpLinkParseError(f"ip printed invalid JSON: {exc}") from None
        try:
            doc = json.loads(repaired)
        except json.JSONDecodeError:
            raise IpLinkParseError(f"ip printed invalid JSON: {exc}") from None
    if not isinstance(doc, list):
        raise IpLinkParseError(f"expected a JSON list of links, got {type(doc).__name__}")
    out: list[BusHealth] = []
    for link in doc:
        if isinstance(link, Mapping):
            health = _parse_link(link)
            if health is not None:
                out.append(health)
    return out


# ------------------------------------------------------------------ running ``ip``


@dataclass(frozen=True, slots=True)
class CommandResult:
    returncode: int
    stdout: bytes
    stderr: bytes


CommandRunner = Callable[[Sequence[str], float], Awaitable[CommandResult]]


async def _read_capped(stream: asyncio.StreamReader | None, cap: int) -> bytes:
    if stream is None:
        return b""
    chunks: list[bytes] = []
    size = 0
    while chunk := await stream.read(65536):
        size += len(chunk)
        if size > cap:
            raise IpLinkParseError(f"ip printed more than {cap} bytes")
        chunks.append(chunk)
    return b"".join(chunks)


async def run_command(
    argv: Sequence[str], timeout: float, max_output: int = MAX_OUTPUT_BYTES
) -> CommandResult:
    """Run ``argv`` without a shell; kill it after ``timeout`` s or ``max_output`` bytes.

    Raises TimeoutError, FileNotFoundError (no such program) or IpLinkParseError.
    """
    argv = [resolve_program(argv[0]), *argv[1:]]
    proc = await asyncio.create_subprocess_exec(
        *argv,
        stdin=asyncio.subprocess.DEVNULL,
        stdout=asyncio.subprocess.PIPE,
        stderr=asyncio.subprocess.PIPE,
    )
    try:
        async with asyncio.timeout(timeout):
            stdout, stderr = await asyncio.gather(
                _read_capped(proc.stdout, max_output), _read_capped(proc.stderr, max_output)
            )
            returncode = await proc.wait()
    except BaseException:
        # Timed out, too much output or cancelled: never leave the child behind.
        with contextlib.suppress(ProcessLookupError):
            proc.kill()
        with contextlib.suppress(Exception):
            await asyncio.shield(proc.wait())
        raise
    return CommandResult(returncode, stdout, stderr)


# ------------------------------------------------------------------ change detection

ChangeKind = Literal[
    "state_changed",  # the controller state changed (alarm while bad, cleared when active)
    "bus_off",  # bus-off count went up (caught even when restart-ms recovered it already)
    "error_passive",  # error-passive count went up between two polls
    "rx_overrun",  # controller FIFO overruns: received frames lost
    "rx_dropped",  # kernel dropped received frames
    "tx_full",  # transmit drops (the Driver Station's TX Full)
    "unavailable",  # the interface vanished or ``ip`` failed
    "available",  # readable again after being unavailable
]
Severity = Literal["critical", "warning", "info"]


@dataclass(frozen=True, slots=True)
class BusHealthChange:
    """Something about a bus changed between two polls; the lead turns these into events.

    ``alarm_key`` names a condition that holds until a later change with ``clears`` set
    and the same key (bus state, availability); counter increases are one-shot events
    with ``alarm_key`` None. ``t`` is wall-clock time of the poll (the kernel's counters
    have no timestamps of their own).
    """

    t: float
    bus: str
    kind: ChangeKind
    severity: Severity
    message: str
    previous: BusHealth | None
    current: BusHealth | None
    alarm_key: str | None = None
    clears: bool = False
    delta: int = 0

    def to_dict(self) -> dict[str, Any]:
        return {
            "t": self.t,
            "bus": self.bus,
            "kind": self.kind,
            "severity": self.severity,
            "message": self.message,
            "alarm_key": self.alarm_key,
            "clears": self.clears,
            "delta": self.delta,
            "state": self.current.state.value if self.current else None,
        }


# (attribute, kind, severity, what it means to a team)
_COUNTER_WATCH: Final[tuple[tuple[str, ChangeKind, Severity, str], ...]] = (
    ("bus_off_count", "bus_off", "critical", "went bus-off"),
    ("error_passive_count", "error_passive", "warning", "went error-passive"),
    ("rx_overruns", "rx_overrun", "warning", "controller overrun: received frames lost"),
    ("rx_dropped", "rx_dropped", "warning", "kernel dropped received frames"),
    ("tx_dropped", "tx_full", "warning", "transmit dropped (TX full)"),
)


def _state_message(bus: str, health: BusHealth) -> str:
    counters = ""
    if health.tx_error_counter is not None and health.rx_error_counter is not None:
        counters = f" (TEC {health.tx_error_counter}, REC {health.rx_error_counter})"
    state = health.state
    if state is CanState.BUS_OFF:
        tail = (
            ": it stays off until restarted (restart-ms is 0)"
            if health.restart_ms == 0
            else ": the controller stopped sending"
        )
        return f"{bus} is BUS-OFF{counters}{tail}"
    if state is CanState.ERROR_PASSIVE:
        return f"{bus} is ERROR-PASSIVE{counters}: check wiring and termination"
    if state is CanState.ERROR_WARNING:
        return f"{bus} is ERROR-WARNING{counters}: errors are building up"
    if state is CanState.STOPPED:
        return f"{bus} is STOPPED: the interface is down"
    return f"{bus} is {state.value}{counters}"


def detect_changes(
    previous: BusHealth | None, current: BusHealth, t: float
) -> list[BusHealthChange]:
    """What changed from ``previous`` to ``current`` (None: the first reading)."""
    bus = current.bus
    out: list[BusHealthChange] = []
    key = f"bus_state:{bus}"
    prev_state = previous.state if previous is not None else None
    if prev_state is not current.state:
        bad = _BAD_STATES.get(current.state)
        if bad is not None:
            out.append(
                BusHealthChange(
                    t,
                    bus,
                    "state_changed",
                    bad,
                    _state_message(bus, current),
                    previous,
                    current,
                    alarm_key=key,
                )
            )
        elif previous is not None:
            was = prev_state.value if prev_state is not None else "?"
            out.append(
                BusHealthChange(
                    t,
                    bus,
                    "state_changed",
                    "info",
                    f"{bus} is {current.state.value} again (was {was})",
                    previous,
                    current,
                    alarm_key=key,
                    clears=True,
                )
            )
    if previous is None:
        return out
    for attr, kind, severity, meaning in _COUNTER_WATCH:
        delta = int(getattr(current, attr)) - int(getattr(previous, attr))
        # A decrease means the interface was recreated (adapter replugged): new baseline.
        if delta > 0:
            times = "once" if delta == 1 else f"{delta} times"
            message = f"{bus} {meaning}" + (
                f" ({times})" if kind in ("bus_off", "error_passive") else f": {delta}"
            )
            if kind == "bus_off" and current.state is not CanState.BUS_OFF:
                message += ", recovered since (restart-ms)"
            out.append(
                BusHealthChange(t, bus, kind, severity, message, previous, current, delta=delta)
            )
    return out


class BusHealthPoller:
    """Polls ``ip`` for each SocketCAN bus and reports what changed.

    ``latest`` holds the last good reading per bus, ``errors`` why the last poll of a
    bus failed. :meth:`poll_once` is the unit tests drive; :meth:`run` calls it every
    ``interval`` seconds until cancelled.
    """

    def __init__(
        self,
        buses: Sequence[str],
        *,
        interval: float = POLL_INTERVAL_S,
        timeout: float = COMMAND_TIMEOUT_S,
        ip: str = "ip",
        runner: CommandRunner | None = None,
        clock: Callable[[], float] = time.time,
    ) -> None:
        if interval <= 0 or timeout <= 0:
            raise ValueError("interval and timeout must be > 0")
        self.buses = list(dict.fromkeys(buses))
        self.interval = interval
        self.timeout = timeout
        self.ip = ip
        self._runner: CommandRunner = runner or run_command
        self._clock = clock
        # one ``ip -batch -`` child for the every-link read (see ip_batch), only with
        # the real runner: a test's runner answers one-shot calls
        self._batch: IpBatch | None = (
            IpBatch(
                [ip, "-details", "-statistics", "-json", "-force", "-batch", "-"],
                timeout,
                MAX_OUTPUT_BYTES,
            )
            if runner is None
            else None
        )
        self._batch_failures = 0
        self.latest: dict[str, BusHealth] = {}
        self.errors: dict[str, str] = {}
        self.polls = 0
        self.last_poll_t: float | None = None  # ``clock()`` time of the latest poll

    def command(self, bus: str | None = None) -> list[str]:
        """``ip`` for one bus, or for every link (``bus`` None)."""
        argv = [self.ip, "-details", "-statistics", "-json", "link", "show"]
        return argv if bus is None else [*argv, "dev", bus]

    async def _run_ip(self, argv: list[str]) -> str:
        try:
            result = await self._runner(argv, self.timeout)
        except FileNotFoundError:
            raise OSError(f"{self.ip!r} not found: bus health needs iproute2 (Linux)") from None
        except TimeoutError:
            raise OSError(f"{self.ip} took longer than {self.timeout:g} s") from None
        if result.returncode != 0:
            reason = result.stderr.decode("utf-8", "replace").strip().splitlines()
            raise OSError(reason[0] if reason else f"{self.ip} exited {result.returncode}")
        return result.stdout.decode("utf-8", "replace")

    async def read(self, bus: str) -> BusHealth:
        """One bus's health now; raises with a one-line reason when it cannot be read."""
        for health in parse_ip_link_json(await self._run_ip(self.command(bus))):
            if health.bus == bus:
                return health
        raise OSError(f"{bus} is not a CAN interface")

    async def read_all(self) -> dict[str, BusHealth]:
        """Every CAN link's health from one ``ip`` call (bus name -> reading): the
        batch child's answer when it gives one, else a one-shot call."""
        links: list[BusHealth] | None = None
        batch = self._batch
        if batch is not None:
            try:
                links = parse_ip_link_json(await batch.ask("link show"))
            except (OSError, IpLinkParseError) as exc:
                await batch.close()
                self._batch_failures += 1
                if self._batch_failures >= BATCH_FAILURES_TO_GIVE_UP:
                    self._batch = None
                    logger.info("bus health: %s; one ip call a poll from now on", exc)
                else:
                    logger.debug("bus health: %s; one ip call for this poll", exc)
            else:
                self._batch_failures = 0
        if links is None:
            links = parse_ip_link_json(await self._run_ip(self.command()))
        return {health.bus: health for health in links}

    async def close(self) -> None:
        """Stop the batch child, if one runs (the poller can poll again after)."""
        if self._batch is not None:
            await self._batch.close()

    async def _read_buses(self) -> list[BusHealth | BaseException]:
        # One ``ip`` for all the buses when there are several or the batch child
        # answers (each one-shot call costs about 2 ms of CPU: BENCHMARKS.md,
        # footprint). A bus that call does not show is read
        # on its own the first time, so its reason (``Device "can_s4" does not exist.``,
        # a timeout) is its own; while the one call goes on not showing it, that reason
        # stands without asking again. When the one call fails, every bus is read on its
        # own as before: one bus never hides the others.
        found: dict[str, BusHealth] | None = None
        if len(self.buses) > 1 or self._batch is not None:
            try:
                found = await self.read_all()
            except (OSError, IpLinkParseError) as exc:
                logger.debug("one ip call for every bus failed: %s", exc)
        by_bus: dict[str, BusHealth | BaseException] = dict(found or {})
        missing = [bus for bus in self.buses if bus not in by_bus]
        if found is not None:
            for bus in missing:
                if bus in self.errors:  # still not there: the same reason
                    by_bus[bus] = OSError(self.errors[bus])
            missing = [bus for bus in missing if bus not in by_bus]
        alone = await asyncio.gather(*(self.read(bus) for bus in missing), return_exceptions=True)
        by_bus.update(zip(missing, alone, strict=True))
        return [by_bus[bus] for bus in self.buses]

    async def poll_once(self) -> list[BusHealthChange]:
        """Read every bus once and return the changes, bus by bus."""
        results = await self._read_buses()
        t = self._clock()
        self.polls += 1
        self.last_poll_t = t
        changes: list[BusHealthChange] = []
        for bus, result in zip(self.buses, results, strict=True):
            if isinstance(result, BaseException):
                if not isinstance(result, Exception):
                    raise result  # CancelledError, KeyboardInterrupt
                changes.extend(self._failed(bus, result, t))
                continue
            previous = self.latest.get(bus)
            if bus in self.errors:
                del self.errors[bus]
                changes.append(
                    BusHealthChange(
                        t,
                        bus,
                        "available",
                        "info",
                        f"{bus} health readable again",
                        previous,
                        result,
                        alarm_key=f"bus_health:{bus}",
                        clears=True,
                    )
                )
            changes.extend(detect_changes(previous, result, t))
            self.latest[bus] = result
        return changes

    def _failed(self, bus: str, exc: Exception, t: float) -> list[BusHealthChange]:
        reason = str(exc) or type(exc).__name__
        first = bus not in self.errors
        self.errors[bus] = reason
        if not first:
            return []
        return [
            BusHealthChange(
                t,
                bus,
                "unavailable",
                "warning",
                f"{bus} health unavailable: {reason}",
                self.latest.get(bus),
                None,
                alarm_key=f"bus_health:{bus}",
            )
        ]

    async def run(
        self,
        on_changes: Callable[[list[BusHealthChange]], None],
        on_poll: Callable[[float], None] | None = None,
    ) -> None:
        """Poll every ``interval`` s (on the monotonic clock) until cancelled.

        ``on_changes`` gets each poll's changes (when there are any), then ``on_poll``
        the poll's time after every poll: counters such as TEC move without a change.
        """
        next_poll = time.monotonic()
        try:
            while True:
                changes = await self.poll_once()
                if changes:
                    on_changes(changes)
                if on_poll is not None and self.last_poll_t is not None:
                    on_poll(self.last_poll_t)
                next_poll += self.interval
                delay = next_poll - time.monotonic()
                if delay < 0:  # a slow poll: skip the missed slots rather than burst
                    next_poll = time.monotonic()
                    delay = 0.0
                await asyncio.sleep(delay)
        finally:
            await self.close()

    def snapshot(self) -> list[dict[str, Any]]:
        """Latest health per bus for the API (``error`` set when the last poll failed)."""
        out: list[dict[str, Any]] = []
        for bus in self.buses:
            health = self.latest.get(bus)
            row: dict[str, Any] = health.to_dict() if health else {"bus": bus}
            row["error"] = self.errors.get(bus)
            out.append(row)
        return out
