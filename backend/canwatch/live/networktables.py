"""CAN health on NetworkTables for driver dashboards (``--nt TEAM|HOST[:PORT]``).

canwatch becomes an NT4 client of the robot's NetworkTables server (pyntcore, WPILib's
own ntcore) and publishes under ``/canwatch/``; an Elastic, Shuffleboard or AdvantageScope
user adds one widget (``/canwatch/ok`` as a boolean box, ``/canwatch/verdict`` as text)
and sees CAN health beside the rest of the robot. The topics are a contract
(docs/protocol.md, "NetworkTables"):

=================================  =========  ===============================================
``/canwatch/ok``                   boolean    true when the verdict is "CAN OK"
``/canwatch/verdict``              string     "CAN OK" or "2 problems: ...; ..." (verdict.py)
``/canwatch/problems``             integer    how many problems
``/canwatch/alarms``               string[]   every active alarm's message, most severe first
``/canwatch/buses/<bus>/load``     double     bus load, percent of the last 1 s window
``/canwatch/buses/<bus>/state``    string     ok | warning | bus_off | unknown
``/canwatch/buses/<bus>/fps``      double     frames per second, last 1 s window
``/canwatch/devices/<bus>/<name>`` boolean    device online on its own frames (roster name, else label)
``/canwatch/events``               string     each new event's text (``--nt-events`` only)
``/canwatch/version``              string     canwatch's version
=================================  =========  ===============================================

Supervised like a bus source, and never in the monitor's way: ntcore runs the network
in its own thread and reconnects by itself; :meth:`NtPublisher.tick`, called by the live
ticker, only hands changed values to ntcore (``set`` queues and returns) and watches the
connection: the first connection is ``nt_connected`` (info), a loss ``nt_lost``
(warning, alarm ``nt_lost`` until it is back), the return ``nt_restored`` (info, with
how long it was down). When canwatch goes away its topics go with it (they are not
retained), so a dashboard never shows a stale "CAN OK".
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Final

from canwatch import __version__
from canwatch.config import NtTarget
from canwatch.monitor.events import Alarm
from canwatch.monitor.monitor import Monitor
from canwatch.monitor.state import BusState
from canwatch.report import device_status, missing_devices
from canwatch.verdict import monitor_verdict

if TYPE_CHECKING:
    import ntcore

logger = logging.getLogger(__name__)

ROOT: Final = "/canwatch"
IDENTITY: Final = "canwatch"
PUBLISH_INTERVAL_S: Final = 0.2  # at most 5 updates a second
NAMES_INTERVAL_S: Final = 1.0  # device names (roster, model guesses) change rarely
ALARM_KEY: Final = "nt_lost"


def topic_part(name: str) -> str:
    """A name as one level of an NT topic path (``/`` separates levels)."""
    cleaned = " ".join(name.replace("/", "-").split())
    return cleaned or "unnamed"


class NtPublisher:
    """The NT4 client and its publishers; driven by the live ticker (:meth:`tick`)."""

    def __init__(
        self,
        target: NtTarget,
        monitor: Monitor,
        *,
        bus_state: Callable[[BusState], str],
        log_now: Callable[[], float | None],
        events: bool = False,
        identity: str = IDENTITY,
        monotonic: Callable[[], float] = time.monotonic,
    ) -> None:
        self.target = target
        self.monitor = monitor
        self.bus_state = bus_state
        self.log_now = log_now
        self.publish_events = events
        self.identity = identity
        self.monotonic = monotonic
        self.status = "stopped"  # connecting | connected | lost | error | stopped
        self.server: str | None = None
        self.last_error: str | None = None
        self.updates = 0  # values handed to ntcore
        self.events_sent = 0
        self._inst: ntcore.NetworkTableInstance | None = None
        self._ever_connected = False
        self._lost_since: float | None = None
        self._next_publish = 0.0
        self._next_names = 0.0
        self._pubs: dict[str, Any] = {}  # topic -> ntcore publisher
        self._sent: dict[str, Any] = {}  # topic -> last value handed over
        self._device_topics: dict[str, str] = {}  # device key -> topic
        self._event_pub: Any = None
        self._event_seq = 0
        self._ntcore: Any = None  # the module, imported when the client starts

    # ------------------------------------------------------------ lifecycle
    def start(self) -> None:
        try:
            import ntcore
        except ImportError as exc:  # a broken install: say so, keep monitoring
            self._fail(f"pyntcore is not importable: {exc}")
            return
        try:
            inst = ntcore.NetworkTableInstance.create()
            inst.startClient4(self.identity)
            if self.target.team is not None:
                inst.setServerTeam(self.target.team, self.target.port)
            else:
                inst.setServer(self.target.host or "", self.target.port)
        except Exception as exc:
            self._fail(f"cannot start the NetworkTables client: {exc}")
            return
        self._inst = inst
        self.status = "connecting"
        self._ntcore = ntcore
        self._pubs.clear()
        self._sent.clear()
        if self.publish_events:
            options = ntcore.PubSubOptions(sendAll=True, keepDuplicates=True)
            self._event_pub = inst.getStringTopic(f"{ROOT}/events").publish(options)
            # only what happens from now on: the history is on the dashboard's event log
            events = self.monitor.events.events
            self._event_seq = events[-1].seq if events else 0
        logger.info("NetworkTables: connecting to %s", self.target.describe())

    def stop(self) -> None:
        inst, self._inst = self._inst, None
        if inst is not None:
            try:
                inst.stopClient()
                self._ntcore.NetworkTableInstance.destroy(inst)
            except Exception:
                logger.exception("NetworkTables: stopping the client failed")
        self._pubs.clear()
        self._event_pub = None
        if self.status != "error":
            self.status = "stopped"

    def _fail(self, message: str) -> None:
        self.status = "error"
        self.last_error = message
        logger.warning("NetworkTables: %s", message)
        self._emit(self.log_now() or 0.0, "nt_failed", "warning", f"NetworkTables: {message}")

    # ------------------------------------------------------------ tick
    def tick(self) -> None:
        """Watch the connection; at most every PUBLISH_INTERVAL_S hand changed values over."""
        inst = self._inst
        if inst is None:
            return
        self._watch_connection(inst)
        now = self.monotonic()
        if now < self._next_publish:
            return
        self._next_publish = now + PUBLISH_INTERVAL_S
        self._publish(inst, now)

    def _watch_connection(self, inst: ntcore.NetworkTableInstance) -> None:
        connected = inst.isConnected()
        if connected and self.status != "connected":
            conns = inst.getConnections()
            self.server = f"{conns[0].remote_ip}:{conns[0].remote_port}" if conns else None
            where = self.server or self.target.describe()
            t = self.log_now() or 0.0
            if not self._ever_connected:
                self._ever_connected = True
                self._emit(
                    t, "nt_connected", "info", f"NetworkTables: publishing {ROOT}/ to {where}"
                )
            else:
                down = self.monotonic() - (self._lost_since or self.monotonic())
                self.monitor.alarms.clear(ALARM_KEY)
                self._emit(
                    t,
                    "nt_restored",
                    "info",
                    f"NetworkTables: {where} back after {down:.1f} s",
                    down_s=round(down, 3),
                )
            self._lost_since = None
            self.status = "connected"
            self._sent.clear()  # a fresh server: hand every value over again
        elif not connected and self.status == "connected":
            self._lost_since = self.monotonic()
            self.status = "lost"
            t = self.log_now() or 0.0
            where = self.server or self.target.describe()
            message = f"NetworkTables: lost {where}; reconnecting"
            self._emit(t, "nt_lost", "warning", message)
            bus = self._event_bus()
            self.monitor.alarms.raise_alarm(
                Alarm(ALARM_KEY, "nt_lost", "warning", t, bus, message, None, None)
            )

    def _event_bus(self) -> str:
        buses = sorted(self.monitor.buses)
        return buses[0] if buses else ""

    def _emit(self, t: float, kind: str, severity: Any, message: str, **fields: Any) -> None:
        logger.info("%s", message)
        self.monitor.events.emit(t, self._event_bus(), kind, severity, message, **fields)

    # ------------------------------------------------------------ publishing
    def _set(self, inst: ntcore.NetworkTableInstance, topic: str, kind: str, value: Any) -> None:
        if self._sent.get(topic, _UNSET) == value:
            return
        pub = self._pubs.get(topic)
        if pub is None:
            if kind == "boolean":
                pub = inst.getBooleanTopic(topic).publish()
            elif kind == "string":
                pub = inst.getStringTopic(topic).publish()
            elif kind == "integer":
                pub = inst.getIntegerTopic(topic).publish()
            elif kind == "double":
                pub = inst.getDoubleTopic(topic).publish()
            else:
                pub = inst.getStringArrayTopic(topic).publish()
            self._pubs[topic] = pub
        pub.set(value)
        self._sent[topic] = value
        self.updates += 1

    def _publish(self, inst: ntcore.NetworkTableInstance, now: float) -> None:
        monitor = self.monitor
        verdict = monitor_verdict(monitor)
        self._set(inst, f"{ROOT}/version", "string", __version__)
        self._set(inst, f"{ROOT}/ok", "boolean", verdict.ok)
        self._set(inst, f"{ROOT}/verdict", "string", verdict.line)
        self._set(inst, f"{ROOT}/problems", "integer", verdict.count)
        alarms = [a.message for a in monitor.alarms.ordered()]
        self._set(inst, f"{ROOT}/alarms", "string[]", alarms)
        for name, bus in monitor.buses.items():
            base = f"{ROOT}/buses/{topic_part(name)}"
            load = bus.load
            self._set(inst, f"{base}/load", "double", round(load.utilization * 100.0, 1))
            self._set(inst, f"{base}/fps", "double", float(load.frames_per_s))
            self._set(inst, f"{base}/state", "string", self.bus_state(bus))
        if now >= self._next_names or len(self._device_topics) < len(monitor.devices):
            self._next_names = now + NAMES_INTERVAL_S
            self._device_topics = self._name_devices()
        for key, device in monitor.devices.items():
            topic = self._device_topics.get(key)
            if topic is not None:  # an unanswered device (only commanded) is not online
                self._set(inst, topic, "boolean", device_status(device) == "online")
        for missing in missing_devices(monitor):
            topic = self._device_topics.get(str(missing["key"]))
            if topic is not None:
                self._set(inst, topic, "boolean", False)
        if self._event_pub is not None:
            self._publish_events()

    def _name_devices(self) -> dict[str, str]:
        """Device key -> topic, by roster name or label; equal names get their key."""
        monitor = self.monitor
        named: dict[str, str] = {}
        for key, device in monitor.devices.items():
            ref = monitor.device_ref(device)
            name = ref.name or ref.label or monitor.device_label(ref)
            named[key] = f"{topic_part(device.bus)}/{topic_part(name)}"
        for missing in missing_devices(monitor):
            name = missing.get("name") or missing.get("label") or str(missing["key"])
            named[str(missing["key"])] = (
                f"{topic_part(str(missing['bus']))}/{topic_part(str(name))}"
            )
        seen: dict[str, int] = {}
        for path in named.values():
            seen[path] = seen.get(path, 0) + 1
        return {
            key: f"{ROOT}/devices/{path}" if seen[path] == 1 else f"{ROOT}/devices/{path} ({key})"
            for key, path in named.items()
        }

    def _publish_events(self) -> None:
        events = self.monitor.events.events
        new = []
        for event in reversed(events):
            if event.seq <= self._event_seq:
                break
            new.append(event)
        for event in reversed(new):
            self._event_pub.set(f"[{event.severity}] {event.message}")
            self.events_sent += 1
        if new:
            self._event_seq = new[0].seq

    def describe(self) -> dict[str, Any]:
        return {
            "target": self.target.describe(),
            "status": self.status,
            "server": self.server if self.status == "connected" else None,
            "topics": len(self._pubs) + (1 if self._event_pub is not None else 0),
            "updates": self.updates,
            "events": self.events_sent,
            "last_error": self.last_error,
        }


_UNSET: Final = object()
