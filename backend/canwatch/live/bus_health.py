"""Bus health from the operating system: kernel CAN controller readings -> bus state and events.

On Linux the kernel keeps each SocketCAN controller's state (error-active, warning,
passive, bus-off) and error counters, which frames alone never show. The runtime
polls them once a second for every ``socketcan:`` bus (plus the buses listed in
``bus_health_extra``) through :class:`~canwatch.sources.netlink.BusHealthPoller`;
:class:`BusHealthWatch` keeps each bus's latest reading as its wire ``health`` and
turns changes into ``bus_health_*`` events and alarms. A bus that is polled but has
sent no frame yet (a bus-off bus, a robot that is off) is listed anyway, with zero
frames (:meth:`BusHealthWatch.unheard_bus`), so its health can be seen.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Iterable
from typing import Any

from canwatch.config import Settings
from canwatch.monitor.controller import MEANING
from canwatch.monitor.events import Alarm, Severity
from canwatch.monitor.monitor import Monitor
from canwatch.sources.base import FrameSource
from canwatch.sources.netlink import BusHealth as OsBusHealth
from canwatch.sources.netlink import BusHealthChange, BusHealthPoller, CanState
from canwatch.timefmt import iso_utc

logger = logging.getLogger(__name__)

#: The kernel's states beyond the four of fault confinement.
OS_MEANING: dict[str, str] = {
    "stopped": "the interface is down (ip link set ... up, or the adapter is gone)",
    "unknown": "the kernel reports no state",
}

#: Repeats of one counter event (TX full every second on a sick bus) fold into one
#: event within this many seconds, with ``count`` and the summed ``delta``.
HEALTH_FOLD_S = 10.0

#: Kernel state -> wire state. SLEEPING (a low-power mode) takes no part in the bus.
HEALTH_STATES: dict[CanState, str] = {
    CanState.ERROR_ACTIVE: "error-active",
    CanState.ERROR_WARNING: "error-warning",
    CanState.ERROR_PASSIVE: "error-passive",
    CanState.BUS_OFF: "bus-off",
    CanState.STOPPED: "stopped",
    CanState.SLEEPING: "stopped",
    CanState.UNKNOWN: "unknown",
}
#: netlink change kind -> event kind (state changes split into state / recovered).
_HEALTH_EVENT_KINDS: dict[str, str] = {
    "bus_off": "bus_health_bus_off",
    "error_passive": "bus_health_error_passive",
    "rx_overrun": "bus_health_rx_overrun",
    "rx_dropped": "bus_health_rx_dropped",
    "tx_full": "bus_health_tx_full",
}


def health_dict(
    interface: str, reading: OsBusHealth | None, error: str | None, polled_at: float
) -> dict[str, Any]:
    """The wire ``BusHealth`` of one bus: the last good reading, and whether the latest
    poll failed (then ``state`` is unknown and the counters are the last known)."""
    r = reading
    return {
        "interface": interface,
        "status": "ok" if error is None else "error",
        "error": error,
        "polled_at": polled_at,
        "polled_at_utc": iso_utc(polled_at),
        "state": HEALTH_STATES[r.state] if r is not None and error is None else "unknown",
        "driver_station": (
            {
                "bus_off": r.bus_off,
                "tx_full": r.tx_full,
                "receive": r.receive_errors,
                "transmit": r.transmit_errors,
            }
            if r is not None
            else None
        ),
        "tec": r.tx_error_counter if r else None,
        "rec": r.rx_error_counter if r else None,
        "restarts": r.restarts if r else None,
        "rx_dropped": r.rx_dropped if r else None,
        "rx_overruns": r.rx_overruns if r else None,
        "bus_errors": r.bus_errors if r else None,
        "error_warning": r.error_warning_count if r else None,
        "error_passive": r.error_passive_count if r else None,
        "up": r.up if r else None,
        "bitrate": r.bitrate if r else None,
        "restart_ms": r.restart_ms if r else None,
    }


def health_targets(settings: Settings, sources: Iterable[FrameSource]) -> dict[str, str]:
    """Bus name -> Linux interface to poll: every ``socketcan:`` bus (its channel is
    the interface), then ``bus_health_extra``. Empty when ``bus_health`` is off."""
    if not settings.bus_health:
        return {}
    out: dict[str, str] = {}
    for source in sources:
        spec = getattr(source, "spec", None)  # canwatch.sources.bus.BusSpec
        if getattr(spec, "interface", None) == "socketcan":
            name, channel = getattr(spec, "name", ""), getattr(spec, "channel", "")
            if isinstance(name, str) and isinstance(channel, str) and name and channel:
                out[name] = channel
    out.update(settings.bus_health_extra_map())
    return out


class BusHealthWatch:
    """The OS's view of every polled bus, and the events its changes make.

    ``health`` (bus -> wire ``BusHealth``) and ``dirty`` (buses whose health changed
    since the delta builder last sent them) are read by the live delta.
    """

    def __init__(
        self, settings: Settings, sources: Iterable[FrameSource], monitor: Monitor
    ) -> None:
        self.monitor = monitor
        #: bus name -> interface polled (see health_targets)
        self.targets = health_targets(settings, sources)
        self._iface_bus: dict[str, str] = {}
        for bus_name, iface in self.targets.items():
            self._iface_bus.setdefault(iface, bus_name)
        self.poller: BusHealthPoller | None = None
        if self.targets:
            self.poller = BusHealthPoller(
                list(self.targets.values()),
                interval=settings.bus_health_interval,
                timeout=settings.bus_health_timeout,
                ip=settings.bus_health_ip,
            )
        self.health: dict[str, dict[str, Any]] = {}  # bus -> wire BusHealth
        self.dirty: set[str] = set()  # buses whose health changed since sent
        self._seen: dict[str, OsBusHealth] = {}  # last good reading handled
        self._os_since: dict[str, tuple[str, float]] = {}  # bus -> (OS state, since)
        self._task: asyncio.Task[None] | None = None

    # ------------------------------------------------------------ lifecycle
    def start(self) -> None:
        if self.poller is not None and self._task is None:
            self._task = asyncio.create_task(self._run(self.poller), name="bus-health")

    async def stop(self) -> None:
        task, self._task = self._task, None
        if task is not None:
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)

    # ------------------------------------------------------------ polling
    async def _run(self, poller: BusHealthPoller) -> None:
        """Poll until cancelled. ``ip`` failures are per-bus statuses inside the poller;
        anything else (a bug) is logged and polling starts again: never a dead server."""
        while True:
            try:
                await poller.run(self.changed, self.polled)
            except asyncio.CancelledError:
                raise
            except Exception:
                logger.exception("bus health poller failed; restarting it")
                await asyncio.sleep(poller.interval)

    def _label(self, bus: str, iface: str) -> str:
        return bus if bus == iface else f"{bus} ({iface})"

    def _event(
        self,
        t: float,
        bus: str,
        iface: str,
        kind: str,
        severity: Severity,
        message: str,
        *,
        fold: bool = False,
        alarm_key: str | None = None,
        **fields: Any,
    ) -> None:
        # The netlink messages start with the interface name; say the bus name too.
        if message.startswith(iface):
            message = self._label(bus, iface) + message[len(iface) :]
        match = self.monitor.match_context(bus, t)
        text = f"{message}, {match.describe()}" if match else message
        event = self.monitor.events.emit(
            t,
            bus,
            kind,
            severity,
            text,
            None,
            match,
            fold_key=f"{kind}:{bus}" if fold else None,
            fold_window=HEALTH_FOLD_S,
            interface=iface,
            **fields,
        )
        if fold and int(event.fields.get("count", 1)) > 1:
            # folded into an earlier event: keep its delta the total of the repeats
            event.fields["delta"] = int(event.fields.get("delta", 0)) + int(fields.get("delta", 0))
        if alarm_key is not None:
            self.monitor.alarms.raise_alarm(
                Alarm(alarm_key, kind, severity, t, bus, text, None, match)
            )

    def changed(self, changes: list[BusHealthChange]) -> None:
        """One poll's changes -> events and alarms (called by the poller).

        Times are the poll's wall clock (``time.time()``): the kernel's counters carry
        no timestamps, and SocketCAN stamps frames with the same wall clock, so these
        events sort among the bus's other events. Only live buses are polled.
        """
        try:
            self._changed(changes)
        except Exception:
            logger.exception("bus health events failed")

    def _changed(self, changes: list[BusHealthChange]) -> None:
        # a state change to BUS-OFF (ERROR-PASSIVE) already says what the bus-off
        # (error-passive) count's rise in the same poll would say again
        entered = {
            (c.bus, c.current.state)
            for c in changes
            if c.kind == "state_changed" and not c.clears and c.current is not None
        }
        alarms = self.monitor.alarms
        for c in changes:
            bus = self._iface_bus.get(c.bus, c.bus)
            state = c.current.state.value if c.current is not None else None
            if c.kind == "state_changed":
                key = f"bus_health_state:{bus}"
                if c.clears:
                    if alarms.clear(key) is not None:  # only a bad state is recovered from
                        self._event(
                            c.t, bus, c.bus, "bus_health_recovered", "info", c.message, state=state
                        )
                else:
                    self._event(
                        c.t,
                        bus,
                        c.bus,
                        "bus_health_state",
                        c.severity,
                        c.message,
                        alarm_key=key,
                        state=state,
                        tec=c.current.tx_error_counter if c.current else None,
                        rec=c.current.rx_error_counter if c.current else None,
                    )
            elif c.kind == "unavailable":
                self._event(
                    c.t,
                    bus,
                    c.bus,
                    "bus_health_unavailable",
                    "warning",
                    c.message,
                    alarm_key=f"bus_health:{bus}",
                )
            elif c.kind == "available":
                if alarms.clear(f"bus_health:{bus}") is not None:
                    self._event(
                        c.t, bus, c.bus, "bus_health_available", "info", c.message, state=state
                    )
            elif c.kind in _HEALTH_EVENT_KINDS:
                if (c.kind == "bus_off" and (c.bus, CanState.BUS_OFF) in entered) or (
                    c.kind == "error_passive" and (c.bus, CanState.ERROR_PASSIVE) in entered
                ):
                    continue
                self._event(
                    c.t,
                    bus,
                    c.bus,
                    _HEALTH_EVENT_KINDS[c.kind],
                    c.severity,
                    c.message,
                    fold=True,
                    delta=c.delta,
                    state=state,
                )

    def polled(self, t: float) -> None:
        """After every poll: refresh each bus's ``health``, mark what changed."""
        poller = self.poller
        if poller is None:
            return
        for bus, iface in self.targets.items():
            reading = poller.latest.get(iface)
            error = poller.errors.get(iface)
            if reading is None and error is None:
                continue  # not polled yet
            content = health_dict(iface, reading, error, 0.0)
            previous = self.health.get(bus)
            if previous is None or {**previous, "polled_at": 0.0, "polled_at_utc": None} != content:
                # polled_at moves only with the content: a delta carries health only
                # when it changed, and REST equals the state rebuilt from deltas
                content["polled_at"] = t
                content["polled_at_utc"] = iso_utc(t)
                self.health[bus] = content
                self.dirty.add(bus)
            if reading is not None and error is None:
                self._restarts(t, bus, iface, reading)

    def _restarts(self, t: float, bus: str, iface: str, reading: OsBusHealth) -> None:
        seen = self._seen.get(bus)
        self._seen[bus] = reading
        delta = reading.restarts - seen.restarts if seen is not None else 0
        if delta > 0:  # a decrease: the interface was recreated, a new baseline
            times = "once" if delta == 1 else f"{delta} times"
            self._event(
                t,
                bus,
                iface,
                "bus_health_restart",
                "info",
                f"{iface} controller restarted after bus-off ({times})",
                fold=True,
                delta=delta,
                state=reading.state.value,
            )

    def get(self, name: str) -> dict[str, Any] | None:
        """The wire ``health`` of a bus; None when the OS has nothing for it."""
        return self.health.get(name)

    def controller(self, name: str) -> dict[str, Any] | None:
        """The wire ``controller`` of a bus from the OS (``source: "os"``) when its latest
        poll worked, else None (the caller uses the error frames' view).

        ``since`` is the poll time at which the OS first reported the current state.
        """
        health = self.health.get(name)
        if health is None or health["status"] != "ok" or health["state"] == "unknown":
            self._os_since.pop(name, None)
            return None
        state = str(health["state"])
        held = self._os_since.get(name)
        if held is None or held[0] != state:
            held = self._os_since[name] = (state, float(health["polled_at"]))
        tec, rec = health["tec"], health["rec"]
        counters = f" (TEC {tec}, REC {rec})" if tec is not None else ""
        return {
            "state": state,
            "since": held[1],
            "since_utc": iso_utc(held[1]),
            "reason": f"the kernel reports {state}{counters}",
            "meaning": OS_MEANING.get(state, MEANING.get(state, "")),
            "tec": tec,
            "rec": rec,
            "source": "os",
        }

    def unheard_bus(self, name: str) -> dict[str, Any]:
        """A polled bus no frame has come from yet: zero counters, its OS health."""
        settings = self.monitor.settings
        nominal = settings.bitrates.get(name, (settings.nominal_bitrate, None))[0]
        return {
            "name": name,
            "frames": 0,
            "error_frames": 0,
            "frames_per_s": 0.0,
            "utilization": 0.0,
            "utilization_peak": 0.0,
            "bitrate": nominal,
            "errors": {"bus_error": 0, "bus_off": 0, "controller": 0, "other": 0},
            "state": "unknown",
            "health": self.health.get(name),
            "controller": self.controller(name),
            "load_threshold": settings.bus_load_threshold,
            "window": None,
        }
