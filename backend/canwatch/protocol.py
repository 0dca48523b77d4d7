"""The wire protocol: typed models of every REST response and WebSocket message.

These models are the source of truth of the protocol (docs/protocol.md): REST routes
declare them as ``response_model``, the live engine validates each snapshot and delta
through them before it is serialized, and :func:`protocol_json_schema` exports them all
as one JSON schema for the frontend's ``protocol.ts`` cross-check. Field names are
exactly the protocol's. Objects come from the monitor as plain dicts
(``report.device_dict`` and friends, shared with ``canwatch analyze``); the models
check and document them.

This module sits below both ``canwatch.live`` and ``canwatch.api`` and imports
neither: the engine builds messages, the web layer serves them.

Why one long module: one model per wire object, all in one place so that the JSON
schema, the routes and the frontend's mirror have one source of truth.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated, Any, Final, Literal, get_args

from pydantic import MISSING, BaseModel, ConfigDict, Field
from pydantic.config import JsonDict
from pydantic.json_schema import SkipJsonSchema, models_json_schema

#: 2: deltas carry devices already sent as ``device_patches`` (changed fields only).
PROTOCOL_VERSION: Final = 2

Severity = Literal["critical", "warning", "info"]
Mode = Literal["disabled", "autonomous", "teleop", "test"]
#: online / offline: judged on the device's own frames; unanswered: the robot controller
#: commands it but it never sent a frame; missing: in the roster, never heard.
DeviceStatus = Literal["online", "offline", "unanswered", "missing"]
#: Who sends an api (shared/frc/traffic.json): the device (status, response), the robot
#: controller (command, request, broadcast), not public (unknown), or an 11-bit id.
ApiDirection = Literal[
    "status", "response", "command", "request", "broadcast", "unknown", "standard"
]
BusStateName = Literal["ok", "warning", "bus_off", "unknown"]
SourceStatusName = Literal["waiting", "connecting", "active", "error", "stopped"]
#: The CAN controller's state as the Linux kernel reports it (``ip -details link``).
CanStateName = Literal[
    "error-active", "error-warning", "error-passive", "bus-off", "stopped", "unknown"
]

EventKind = Literal[
    "device_offline",
    "device_online",
    # the robot controller commands an address that never answers, and its answer
    "device_unanswered",
    "device_answered",
    "device_found",
    "device_missing",
    "device_unexpected",
    "frame_gaps",
    "frame_too_fast",
    "nonconforming_id",
    # a vendor's id habit, noted once (Victor SPX on device type 1)
    "id_quirk",
    "broadcast",
    # per robot: the heartbeat stopped on every bus, and came back
    "heartbeat_lost",
    "heartbeat_restored",
    # one bus missed the heartbeat while another carried it
    "bus_heartbeat_lost",
    "bus_heartbeat_restored",
    "heartbeat_duplicate",
    "mode_change",
    "watchdog_off_while_enabled",
    "bus_off",
    "bus_error",
    "bus_recovered",
    "bus_load_high",
    "bus_load_normal",
    "bus_state",
    "source_failed",
    "source_lost",
    "source_restored",
    "recording_failed",
    # bus health from the operating system (SocketCAN, canwatch.sources.netlink)
    "bus_health_state",
    "bus_health_recovered",
    "bus_health_bus_off",
    "bus_health_error_passive",
    "bus_health_restart",
    "bus_health_tx_full",
    "bus_health_rx_overrun",
    "bus_health_rx_dropped",
    "bus_health_unavailable",
    "bus_health_available",
    # the 2027 heartbeat proposal (wpilib-docs PR 3341, canwatch.monitor.heartbeat)
    "heartbeat_layout",
    "heartbeat_layout_unknown",
    "buses_crossed",
    "buses_crossed_cleared",
    # the NetworkTables publisher (--nt, canwatch.live.networktables)
    "nt_connected",
    "nt_lost",
    "nt_restored",
    "nt_failed",
    # device health from payloads (monitor/health.py, shared/frc/health.json)
    "brownout",
    "device_reset",
    "device_fault",
    "sticky_fault",
    "breaker_fault",
    "firmware_mismatch",
    "duplicate_device",
]
#: Every event kind the server emits (the monitor's, plus the server's own);
#: ``GET /api/events?kind=`` accepts exactly these.
EVENT_KINDS: tuple[str, ...] = get_args(EventKind)


class _Model(BaseModel):
    # Responses are built by the server; a stray field is a bug to surface in tests.
    model_config = ConfigDict(extra="forbid")


# ---------------------------------------------------------------- shared objects
class DeviceRef(_Model):
    key: str = Field(description="bus/device_type/manufacturer/device_number: never changes")
    bus: str = Field(description="the bus it is on, e.g. can_s0")
    device_type: int = Field(description="FRC device type, 0-31 (2 = motor controller)")
    manufacturer: int = Field(
        description="FRC manufacturer id, 0-255 (5 = REV, 4 = CTR Electronics)"
    )
    device_number: int = Field(description="the CAN id set on the device, 0-63")
    name: str | None = Field(default=None, description="the roster's name; null: not in the roster")
    label: str = Field(
        description="how people name it at the time of the event, e.g. 'SPARK MAX/Flex #2' "
        "or 'Left drive (SPARK MAX #2)'; may improve later, the key does not change"
    )


class MatchContext(_Model):
    mode: Mode = Field(description="the robot's mode from the heartbeat when it happened")
    match_number: int = Field(description="FMS match number; 0 outside an FMS match")
    match_time: int = Field(
        description="match time from the heartbeat, s; 255 outside an FMS match"
    )
    tournament_type: int = Field(
        description="raw tournament type 0-3 (Match.tournament_name says it in words)"
    )


class DeviceApi(_Model):
    """One API (= one arbitration id) of a device."""

    api_id: int = Field(
        description="api class and index as one number: (api_class << 4) | api_index, 0-1023"
    )
    api_id_hex: str = Field(default="", description="api_id as hex, e.g. 0x061")
    api_class: int = Field(description="api class, 0-63 (bits 10-15 of the id)")
    api_index: int = Field(description="api index, 0-15 (bits 6-9 of the id)")
    direction: ApiDirection = Field(description="who sends it (shared/frc/traffic.json)")
    evidence: bool = Field(
        description="its frames are the device's own (status, response, or an unknown api "
        "proven periodic): they make the device online"
    )
    frames: int = Field(description="frames of this id since the start")
    period_ms: float | None = Field(
        description="median interval between its frames, ms; null before two"
    )
    rate_hz: float | None = Field(
        description="1 / period_ms, frames per second; 0 while the device is not online; null while unknown"
    )
    last_data: str = Field(description="payload of the latest frame, lower-case hex")
    last_t: float = Field(description="log time of its latest frame (s)")
    last_t_utc: str | None = Field(default=None, description="last_t as ISO 8601 UTC")
    arbitration_id: int = Field(description="the full 29-bit id (addition to protocol v1)")
    arbitration_id_hex: str = Field(
        default="", description="arbitration_id as hex, e.g. 0x0205B841"
    )
    signals: dict[str, float | int | bool | str] = Field(
        default_factory=dict, description="latest decoded values by signal name (frame specs)"
    )
    units: dict[str, str] = Field(default_factory=dict, description="unit by signal name")
    expected_period_ms: float | None = Field(
        default=None, description="the frame spec's default period, when known"
    )
    load_share: float = Field(default=0.0, description="share of its bus's bits on the wire, 0..1")


class Device(_Model):
    key: str = Field(description="bus/device_type/manufacturer/device_number")
    bus: str = Field(description="the bus it is on, e.g. can_s0")
    device_type: int = Field(description="FRC device type, 0-31 (2 = motor controller)")
    device_type_name: str = Field(description="the device type in words (the official table)")
    manufacturer: int = Field(
        description="FRC manufacturer id, 0-255 (5 = REV, 4 = CTR Electronics)"
    )
    manufacturer_name: str = Field(description="the manufacturer in words (the official table)")
    device_number: int = Field(description="the CAN id set on the device, 0-63")
    name: str | None = Field(description="the roster's name; null: not in the roster")
    pdh_channel: int | None = Field(
        default=None,
        description="the roster's pdh_channel: the PDH/PDP channel that powers it; null: not given",
    )
    model: str | None = Field(
        description="the roster's model, else what its frames show (shared/frc/models.json), "
        "e.g. 'SPARK MAX/Flex', 'Talon SRX/FX (Phoenix 5)'; may improve while frames arrive"
    )
    label: str = Field(description="how teams say it: 'SPARK MAX #2', 'Left drive (SPARK MAX #2)'")
    status: DeviceStatus = Field(
        description="online / offline on its own periodic frames; unanswered: commanded, never answered; missing: in the roster, never heard"
    )
    frames: int = Field(description="frames of its ids, both directions")
    host_frames: int = Field(description="of those, sent to it by the robot controller")
    first_seen: float | None = Field(description="its first frame of its own; null: never")
    first_seen_utc: str | None = Field(default=None, description="first_seen as ISO 8601 UTC")
    last_seen: float | None = Field(
        description="log time of its latest frame of its own (s); null: never"
    )
    last_seen_utc: str | None = Field(default=None, description="last_seen as ISO 8601 UTC")
    frames_per_s: float = Field(description="frames of its own per second")
    outages: int = Field(description="times it went offline")
    longest_outage_ms: float | None = Field(description="the longest outage, ms; null: none")
    apis: list[DeviceApi] = Field(
        description="every api (arbitration id) of it, both directions, by api_id"
    )
    load_share: float = Field(default=0.0, description="share of its bus's bits on the wire, 0..1")
    offline_after_ms: float | None = Field(
        default=None,
        description="silent this long (log time) means offline: 3 x its shortest median "
        "period, at least --offline-after; null until a period is known",
    )


# ---------------------------------------------------------------- patches (deltas only)
# A field left out of a patch did not change since the device's previous broadcast;
# MISSING (not None: null is a value, e.g. a device that loses its roster name) marks
# it, is left out of the JSON and keeps the field optional in the schema.
SignalValue = float | int | bool | str


def _described_as(whole: type[BaseModel]) -> Callable[[JsonDict], None]:
    """A patch's schema says what each field is with its whole object's description,
    and that a field left out did not change."""

    def describe(schema: JsonDict) -> None:
        described = whole.model_json_schema()["properties"]
        properties = schema.get("properties")
        assert isinstance(properties, dict)
        for name, prop in properties.items():
            if isinstance(prop, dict) and "description" not in prop:
                text = described[name]["description"]
                prop["description"] = f"{text} (left out: unchanged)"

    return describe


class DeviceApiPatch(_Model):
    """The changed fields of one api of a device. An api the device did not have at its
    previous broadcast comes with every field (a whole ``DeviceApi``)."""

    model_config = ConfigDict(extra="forbid", json_schema_extra=_described_as(DeviceApi))

    api_id: int = Field(description="which api: merge into the entry with this api_id")
    api_id_hex: str | MISSING = MISSING
    api_class: int | MISSING = MISSING
    api_index: int | MISSING = MISSING
    direction: ApiDirection | MISSING = MISSING
    evidence: bool | MISSING = MISSING
    frames: int | MISSING = MISSING
    period_ms: float | MISSING | None = MISSING
    rate_hz: float | MISSING | None = MISSING
    last_data: str | MISSING = MISSING
    last_t: float | MISSING = MISSING
    last_t_utc: str | MISSING | None = MISSING
    arbitration_id: int | MISSING = MISSING
    arbitration_id_hex: str | MISSING = MISSING
    signals: dict[str, SignalValue | None] | MISSING = Field(
        default=MISSING,
        description="only the signals whose value changed; null: the signal is gone "
        "(the payload no longer decodes it)",
    )
    units: dict[str, str | None] | MISSING = Field(
        default=MISSING, description="only the changed units; null: gone"
    )
    expected_period_ms: float | MISSING | None = MISSING
    load_share: float | MISSING = MISSING


class DevicePatch(_Model):
    """A device already broadcast: the CURRENT values of the fields that changed since
    its previous broadcast (docs/protocol.md, "Device patches")."""

    model_config = ConfigDict(extra="forbid", json_schema_extra=_described_as(Device))

    key: str = Field(description="which device: merge into the entry with this key")
    bus: str | MISSING = MISSING
    device_type: int | MISSING = MISSING
    device_type_name: str | MISSING = MISSING
    manufacturer: int | MISSING = MISSING
    manufacturer_name: str | MISSING = MISSING
    device_number: int | MISSING = MISSING
    name: str | MISSING | None = MISSING
    pdh_channel: int | MISSING | None = MISSING
    model: str | MISSING | None = MISSING
    label: str | MISSING = MISSING
    status: DeviceStatus | MISSING = MISSING
    frames: int | MISSING = MISSING
    host_frames: int | MISSING = MISSING
    first_seen: float | MISSING | None = MISSING
    first_seen_utc: str | MISSING | None = MISSING
    last_seen: float | MISSING | None = MISSING
    last_seen_utc: str | MISSING | None = MISSING
    frames_per_s: float | MISSING = MISSING
    outages: int | MISSING = MISSING
    longest_outage_ms: float | MISSING | None = MISSING
    apis: list[DeviceApiPatch] | MISSING = Field(
        default=MISSING, description="only the changed apis, merged by api_id"
    )
    load_share: float | MISSING = MISSING
    offline_after_ms: float | MISSING | None = MISSING


class BusErrors(_Model):
    bus_error: int = Field(
        description="error frames reporting a bus error (protocol violation, ack or bit error)"
    )
    bus_off: int = Field(description="error frames reporting bus-off")
    controller: int = Field(
        description="error frames reporting a controller problem (error-warning, error-passive, overflow)"
    )
    other: int = Field(description="other error frames (lost arbitration, transceiver, no class)")


class DriverStationCounters(_Model):
    """The four CAN counters of the FRC Driver Station's diagnostics, from the kernel."""

    bus_off: int = Field(description="times the controller went bus-off")
    tx_full: int = Field(description="frames the kernel could not send (transmit dropped)")
    receive: int | None = Field(description="receive error counter (REC); null: not readable")
    transmit: int | None = Field(description="transmit error counter (TEC); null: not readable")


class BusHealth(_Model):
    """The operating system's view of one SocketCAN bus (``ip -details -statistics link``).

    Counters are cumulative since the interface was created and null until the first
    good reading. When the latest poll failed, ``status`` is ``error``, ``state`` is
    ``unknown`` and the counters are those of the last good reading.
    """

    interface: str = Field(description="the Linux network interface polled, e.g. can_s0")
    status: Literal["ok", "error"] = Field(description="did the latest poll succeed")
    error: str | None = Field(description="why the latest poll failed")
    polled_at: float = Field(
        description="wall-clock time of the poll that produced this content (unchanged "
        "while polls read the same values)"
    )
    polled_at_utc: str | None = Field(default=None, description="polled_at as ISO 8601 UTC")
    state: CanStateName = Field(
        description="the controller's state as the kernel reports it; unknown when the poll failed"
    )
    driver_station: DriverStationCounters | None = Field(
        description="the FRC Driver Station's four CAN counters; null before a good reading"
    )
    tec: int | None = Field(description="transmit error counter: >= 128 error-passive")
    rec: int | None = Field(description="receive error counter")
    restarts: int | None = Field(description="restarts after bus-off (restart-ms or by hand)")
    rx_dropped: int | None = Field(description="received frames the kernel had no room for")
    rx_overruns: int | None = Field(description="received frames lost: controller overrun")
    bus_errors: int | None = Field(description="bus errors the controller counted")
    error_warning: int | None = Field(description="times it entered error-warning")
    error_passive: int | None = Field(description="times it entered error-passive")
    up: bool | None = Field(description="the interface is administratively up")
    bitrate: int | None = Field(description="the controller's configured bit rate")
    restart_ms: int | None = Field(description="0: a bus-off bus stays off until restarted")


class BusController(_Model):
    """The CAN controller's state, and when and why it last changed.

    From the OS (``source: "os"``, SocketCAN's ``ip -details link``) where it reports
    one, else from the bus's error frames (``source: "error_frames"``): error-warning
    and error-passive there go back to error-active after 5 s of log time without an
    error frame (canwatch.monitor.controller).
    """

    state: CanStateName = Field(
        description="error-active (healthy), error-warning (an error counter passed 96), "
        "error-passive (passed 127), bus-off (the controller stopped sending); the OS also "
        "reports stopped (interface down) and unknown"
    )
    since: float | None = Field(
        description="log time of the last change (the OS's: its poll's wall-clock time); "
        "null: never changed"
    )
    since_utc: str | None = Field(default=None, description="since as ISO 8601 UTC")
    reason: str = Field(description="why it is in this state, e.g. 'no error frames for 5 s'")
    meaning: str = Field(description="what the state means for the robot, in plain words")
    tec: int | None = Field(
        description="transmit error counter (TEC; +8 per failed send, -1 per good one): "
        "96 warning, 128 error-passive, over 255 bus-off; null when unknown"
    )
    rec: int | None = Field(
        description="receive error counter (REC; +1 per bad frame received): 96 warning, "
        "128 error-passive; null when unknown"
    )
    source: Literal["os", "error_frames"] = Field(description="where the state comes from")


class LoadWindow(_Model):
    """One closed 1 s window of bus load (log time ``[t, t + 1)``)."""

    t: float = Field(description="start of the window, log time (s)")
    t_utc: str | None = Field(default=None, description="t as ISO 8601 UTC")
    utilization: float = Field(ge=0, le=1, description="wire time / 1 s, 0..1")
    frames: int = Field(description="frames in the window")
    error_frames: int = Field(description="error frames reported in the window")
    bus_off: bool = Field(description="an error frame in the window said bus-off")


class Bus(_Model):
    name: str = Field(description="the bus, e.g. can_s0 (a replay: the bus named in the log)")
    frames: int = Field(description="frames received since the start (error frames included)")
    error_frames: int = Field(description="error frames received since the start")
    frames_per_s: float = Field(description="frames in the last closed 1 s load window")
    utilization: float = Field(ge=0, le=1, description="last full 1 s window")
    utilization_peak: float = Field(
        ge=0, le=1, description="highest utilization of the kept load windows (10 minutes), 0..1"
    )
    bitrate: int = Field(description="the bit rate the load is computed at, bit/s")
    errors: BusErrors = Field(description="error frames by class")
    state: BusStateName = Field(
        description="ok / warning (error frames seen, controller error-warning or -passive) / bus_off / unknown (its source is down)"
    )
    health: BusHealth | None = Field(
        default=None,
        description="the OS's controller state and counters; null when the OS has none "
        "(replay, demo, non-SocketCAN interfaces, bus health off)",
    )
    controller: BusController | None = Field(
        default=None, description="the controller's state with time and reason"
    )
    load_threshold: float = Field(
        default=0.8, ge=0, le=1, description="bus_load_high above this utilization, 0..1"
    )
    window: LoadWindow | None = Field(
        default=None, description="the last closed 1 s load window; null before one closed"
    )


class BusLoadHistory(_Model):
    """``GET /api/buses/history``: the server's last 10 minutes of one bus's load windows."""

    bus: str = Field(description="the bus, e.g. can_s0")
    interval_s: float = Field(description="window length, seconds (1)")
    windows: list[LoadWindow] = Field(description="oldest first, at most 600")
    dropped: int = Field(description="older windows no longer kept")


class Match(_Model):
    """Latest heartbeat of one bus."""

    t: float = Field(description="log time of this heartbeat (s)")
    bus: str = Field(description="the bus it came on")
    match_time: int = Field(
        description="seconds, as the Driver Station shows it; 255 outside an FMS match"
    )
    match_number: int = Field(description="FMS match number; 0 outside an FMS match")
    replay_number: int = Field(description="FMS replay number; 0 outside an FMS match")
    red_alliance: bool = Field(description="the robot is on the red alliance")
    enabled: bool = Field(description="the robot is enabled")
    autonomous: bool = Field(description="autonomous mode bit")
    test: bool = Field(description="test mode bit")
    watchdog: bool = Field(description="system watchdog: actuators may run only while true")
    tournament_type: int = Field(
        description="raw tournament type 0-3 (tournament_name says it in words)"
    )
    year: int = Field(
        description="raw heartbeat year: (calendar year - 1900) mod 64; time_utc has the calendar year"
    )
    month: int = Field(
        description="raw heartbeat month, 0-based (0 = January); time_utc has the calendar month"
    )
    day: int = Field(description="day of the month, 1-31")
    hour: int = Field(description="hour, UTC, 0-23")
    minute: int = Field(description="minute, 0-59")
    second: int = Field(description="second, 0-59")
    mode: Mode = Field(
        description="disabled / autonomous / teleop / test, from enabled, autonomous and test"
    )
    time_utc: str | None = Field(
        description="the heartbeat's date as sent; not the match's date unless clock_synced"
    )
    clock_synced: bool = Field(
        description="false before the Driver Station set the controller's clock: the date "
        "is more than a day from the host's clock, or the clock jumped forward later"
    )
    t_utc: str | None = Field(default=None, description="t (log time) as ISO 8601 UTC")
    age_ms: float = Field(description="log now - t, ms: how old this heartbeat is")
    heartbeat_ok: bool = Field(
        description="age_ms within the heartbeat timeout (100 ms) and no silence: the robot program is alive"
    )
    tournament_name: str = Field(description="e.g. Qualification (addition to protocol v1)")
    match_min_voltage: float | None = Field(
        default=None,
        description="lowest battery voltage (PDH/PDP) since the current match started, V; "
        "null outside a match or before any reading",
    )


class Event(BaseModel):
    """A thing that happened; kind-specific fields (``count``, ``outage_ms``, ...) ride along."""

    model_config = ConfigDict(extra="allow")

    seq: int = Field(description="increases by one per event; a folded repeat keeps its seq")
    t: float = Field(description="log time it happened (s)")
    t_utc: str | None = Field(default=None, description="t as ISO 8601 UTC")
    bus: str = Field(
        description="the bus it happened on (per-robot events: the first of their buses)"
    )
    kind: str = Field(description="one of EVENT_KINDS; new kinds may be added")
    severity: Severity = Field(description="critical / warning / info")
    message: str = Field(description="what happened, in words")
    device: DeviceRef | None = Field(description="the device it is about; null: none")
    match: MatchContext | None = Field(
        description="the match state when it happened; null: no heartbeat yet"
    )


class MatchMode(_Model):
    t: float = Field(description="log time the mode began, s")
    t_utc: str | None = Field(description="t as ISO 8601 UTC (null: log time is not epoch)")
    mode: Mode = Field(description="the robot's mode from then on")


class MatchProblem(_Model):
    kinds: list[str] = Field(description="the event kinds it sums up")
    text: str = Field(description="one line: 'FR drive lost CAN for 1.5 s at T-89 s teleop'")
    t: float = Field(description="log time of its first event, s")
    t_utc: str | None = Field(description="t as ISO 8601 UTC (null: log time is not epoch)")
    severity: Severity = Field(description="its loudest event's severity")
    device: DeviceRef | None = Field(description="the device it is about; null: a bus or the robot")
    events: list[int] = Field(description="seq of the events it sums up")
    cause: str | None = Field(
        default=None, description="a dropout's cause: lost_power, lost_can, brownout, unknown"
    )
    hint: str | None = Field(default=None, description="a dropout's root-cause hint: what to check")


class MatchDevice(_Model):
    device: DeviceRef = Field(description="the device")
    outages: int = Field(description="device_offline events in the match")
    longest_outage_ms: float = Field(description="its longest outage that ended, ms")
    resets: int = Field(description="device_reset events in the match")
    faults: list[str] = Field(description="active faults seen in the match, plain words")
    sticky_faults: list[str] = Field(description="sticky faults (since last power-up) reported")
    brownouts: int = Field(description="brownout events it measured or flagged")
    breaker_faults: int = Field(description="breaker_fault events about it")
    causes: list[str] = Field(description="the causes of its dropouts")


class MatchReport(_Model):
    """One match the heartbeat cut (an FMS match, or a practice run), as a story."""

    match_id: int = Field(
        description="1, 2, ... since start-up (or the log's start); the {id} of /api/matches/{id}"
    )
    name: str = Field(description="'Q42', 'E3 replay 1', 'Practice 2'")
    match_number: int = Field(description="the heartbeat's match number (0: a practice run)")
    match_type: int = Field(description="the heartbeat's tournament type, raw")
    match_type_name: str = Field(description="the tournament type's name (shared/frc/ids.json)")
    replay_number: int = Field(description="the heartbeat's replay number")
    practice: bool = Field(description="no FMS match number: a run from enable to disable")
    live: bool = Field(description="still going on")
    bus: str = Field(description="the bus whose heartbeat cut it")
    start: float = Field(description="log time of its first heartbeat, s")
    end: float = Field(
        description="log time of its last heartbeat (a practice run: its disable), s"
    )
    duration_s: float = Field(description="end - start, s")
    verdict: str = Field(description="one line: 'Q42: 1 problem: FR drive lost CAN ...'")
    problems: list[MatchProblem] = Field(
        description="its warning and critical stories, in time order"
    )
    modes: list[MatchMode] = Field(description="the mode timeline")
    devices: list[MatchDevice] = Field(
        description="devices with outages, faults, resets or brownouts"
    )
    min_voltage: float | None = Field(description="lowest battery voltage (PDH/PDP), V")
    battery_now: float | None = Field(
        default=None, description="the latest battery voltage, V (the live match only)"
    )
    peak_bus_load: float = Field(description="0..1, the highest 1 s window")
    error_frames: int = Field(description="CAN error frames inside it")
    hints: list[str] = Field(description="root-cause hints of its dropouts")
    events: int = Field(description="events inside it")


class FaultChip(_Model):
    words: str = Field(description="plain words: 'Brownout', 'Has reset', 'Over current'")
    severity: Severity = Field(description="how loud (shared/frc/health.json)")
    state: Literal["active", "sticky"] = Field(description="sticky: since last power-up")
    meaning: str = Field(description="what it means, in plain words")
    check: str = Field(description="what to check")


class DeviceHealth(_Model):
    """A device with something to say about its health (shared/frc/health.json)."""

    key: str = Field(description="bus/device_type/manufacturer/device_number")
    label: str = Field(description="how teams say it: 'Shooter left (SPARK MAX #12)'")
    firmware: str | None = Field(description="from its firmware frame (SPARK, PDH)")
    resets: int = Field(description="reboots seen since start-up")
    faults: list[FaultChip] = Field(description="active faults first, then sticky ones")


class Alarm(_Model):
    key: str = Field(description="stable while the condition holds")
    kind: str = Field(description="the event kind that raised it")
    severity: Severity = Field(description="critical / warning / info")
    since: float = Field(description="log time the condition began (s)")
    since_utc: str | None = Field(default=None, description="since as ISO 8601 UTC")
    bus: str = Field(description="the bus it is on")
    message: str = Field(description="what is wrong, in words")
    device: DeviceRef | None = Field(description="the device it is about; null: none")
    match: MatchContext | None = Field(
        description="the match state when it began; null: no heartbeat yet"
    )


# ---------------------------------------------------------------- sources
# What varies by kind of source lives in ``details``, one model per kind (tagged by
# ``type``), never in ad-hoc fields of ``Source``: a field one source adds can then not
# break every response that carries sources (issue 14: slcanfast's extra counters did).
class BusDetails(_Model):
    """A live bus opened through python-can (socketcan, slcan, socketcand, virtual, ...)."""

    type: Literal["bus"] = Field(default="bus", description="tag: bus")
    interface: str = Field(description="the python-can interface, e.g. socketcan")
    channel: str = Field(description="e.g. can_s0, /dev/ttyACM0")
    bitrate: int | None = Field(description="the CAN bit rate asked for; null: the interface's")
    dropped_frames: int | None = Field(
        default=None,
        description="SocketCAN: frames the kernel dropped because canwatch's receive queue "
        "was full (SO_RXQ_OVFL); null on other interfaces",
    )


class SlcanDetails(_Model):
    """Our own fast slcan reader (``slcanfast:``): the adapter's counters."""

    type: Literal["slcanfast"] = Field(default="slcanfast", description="tag: slcanfast")
    channel: str = Field(description="the serial port or pyserial URL")
    bitrate: int = Field(description="the CAN bit rate the adapter was opened at")
    adapter_errors: int = Field(description="BEL replies: a refused command or an adapter fault")
    dropped_frames: int = Field(description="frames read but dropped: the server fell behind")
    timestamped: int = Field(description="frames that carried the adapter's own timestamp")


class ReplayDetails(_Model):
    """A recorded log played as if live: this screen shows the past."""

    type: Literal["replay"] = Field(default="replay", description="tag: replay")
    file: str = Field(description="the log's file name (no folder)")
    speed: float = Field(
        description="1 = real time, 10 = ten times faster, 0 = as fast as possible"
    )
    loop: bool = Field(description="the log starts again at its end")
    loop_number: int = Field(description="the pass being played: 1 = the first")
    position_s: float | None = Field(
        description="log seconds from the log's start to the latest frame delivered in this "
        "pass; null before the first frame"
    )
    length_s: float | None = Field(
        description="the log's span in seconds; null while unknown (known from the first "
        "and last lines of a candump log, else once the first pass ended)"
    )


class DemoDetails(_Model):
    """The built-in simulated robot: nothing on screen is a real robot."""

    type: Literal["demo"] = Field(default="demo", description="tag: demo")
    speed: float = Field(description="simulated seconds per wall second")


SourceDetails = Annotated[
    BusDetails | SlcanDetails | ReplayDetails | DemoDetails, Field(discriminator="type")
]


class Source(_Model):
    name: str = Field(
        description="the source as given on the command line, e.g. can_s0 or the log's path"
    )
    kind: str = Field(description="replay, demo, slcanfast, or the python-can interface")
    status: SourceStatusName = Field(description="waiting / connecting / active / error / stopped")
    frames: int = Field(description="frames it delivered since the start")
    bad_lines: int = Field(description="input it could not parse, counted and skipped")
    errors: int = Field(description="read errors since the start (each retried)")
    last_error: str | None = Field(description="the latest error in words; null: none")
    details: SourceDetails | None = Field(
        description="what this kind of source adds (tagged by type); null: nothing"
    )


class FrameRow(_Model):
    """cansniffer-style row: one per bus + arbitration id."""

    bus: str = Field(description="the bus")
    id: int = Field(description="arbitration id (11- or 29-bit)")
    extended: bool = Field(description="a 29-bit id")
    dlc: int = Field(description="payload length, bytes")
    data: str = Field(description="latest payload, lower-case hex")
    changed: list[int] = Field(description="byte indexes that differ from the previous payload")
    period_ms: float | None = Field(
        description="median interval between its frames, ms; null before two"
    )
    count: int = Field(description="frames of this id since the start")
    last_t: float = Field(description="log time of its latest frame (s)")
    error: bool = Field(description="an error frame")
    fd: bool = Field(description="a CAN FD frame")


class FrameRowPatch(_Model):
    """A row this client already holds: its key (bus, id, extended) and the fields that
    changed since the row was last sent to this client."""

    model_config = ConfigDict(extra="forbid", json_schema_extra=_described_as(FrameRow))

    bus: str = Field(description="which row: bus, id and extended are its key")
    id: int = Field(description="arbitration id (11- or 29-bit), part of the row's key")
    extended: bool = Field(description="a 29-bit id, part of the row's key")
    dlc: int | MISSING = MISSING
    data: str | MISSING = MISSING
    changed: list[int] | MISSING = MISSING
    period_ms: float | MISSING | None = MISSING
    count: int | MISSING = MISSING
    last_t: float | MISSING = MISSING
    error: bool | MISSING = MISSING
    fd: bool | MISSING = MISSING


# ---------------------------------------------------------------- WebSocket: server -> client
def _absent(value: object) -> bool:
    return value is None


class Hello(_Model):
    type: Literal["hello"] = Field(default="hello", description="tag: hello")
    server: Literal["canwatch"] = Field(default="canwatch", description="always canwatch")
    version: str = Field(description="the server's version")
    protocol: Literal[2] = Field(
        default=PROTOCOL_VERSION, description="protocol version (2: device patches)"
    )
    spec_revision: str = Field(
        description="revision of the shared FRC spec tables the server decodes with"
    )
    delta_hz: float = Field(description="deltas per second the server sends")
    instance: str = Field(
        default="",
        description="random per server start: a dashboard that reconnects to another "
        "instance knows the server restarted",
    )


class Snapshot(_Model):
    type: Literal["snapshot"] = Field(default="snapshot", description="tag: snapshot")
    seq: int = Field(
        description="+1 per snapshot or delta sent to this client: deltas go on from it"
    )
    t: float | None = Field(description="log time now; null before the first frame")
    sources: list[Source] = Field(description="every source")
    buses: list[Bus] = Field(description="every bus heard")
    devices: list[Device] = Field(description="every device, roster devices never heard as missing")
    match: list[Match] = Field(description="the latest heartbeat of each bus that has one")
    alarms: list[Alarm] = Field(description="the active alarms")
    events: list[Event] = Field(description="the newest 200 of the server's event history")
    events_held: int = Field(
        description="events in the server's history now (GET /api/events reads them)"
    )
    events_dropped: int = Field(
        description="events the bounded history let go since the server started (oldest "
        "first): gone for good"
    )
    clocks: dict[str, float] = Field(
        default_factory=dict,
        description="log time now of each bus (s): ages (last seen) are measured on it",
    )


def _zero(value: object) -> bool:
    return value == 0


class Delta(_Model):
    type: Literal["delta"] = Field(default="delta", description="tag: delta")
    seq: int = Field(
        description="+1 per snapshot or delta sent to this client; a gap: ask for a snapshot (resync)"
    )
    t: float | None = Field(description="log time now; null before the first frame")
    sources: list[Source] | SkipJsonSchema[None] = Field(
        default=None, exclude_if=_absent, description="left out when no source changed"
    )
    buses: list[Bus] = Field(description="buses that changed (replace by name)")
    devices: list[Device] = Field(
        description="devices this delta stream has not carried before, in full (replace by key)"
    )
    device_patches: list[DevicePatch] = Field(
        description="devices already carried: only what changed since their previous "
        "broadcast (merge by key)"
    )
    match: list[Match] = Field(description="heartbeats that changed (replace by bus)")
    alarms: list[Alarm] | None = Field(description="the complete active list when it changed")
    events: list[Event] = Field(description="new events, and folded ones again (same seq)")
    clocks: dict[str, float] = Field(
        default_factory=dict,
        description="log time now of each bus (s), in every delta: ages are measured on it",
    )
    events_not_sent: int = Field(
        default=0,
        exclude_if=_zero,
        description="changed events of this tick beyond the 1,000 a delta carries (the "
        "oldest of them): in the history, GET /api/events; left out when 0",
    )


class Subscription(_Model):
    """Exactly one of the two; the other is left out of the message."""

    bus: str | SkipJsonSchema[None] = Field(
        default=None, exclude_if=_absent, description="every frame row of this bus"
    )
    device_key: str | SkipJsonSchema[None] = Field(
        default=None, exclude_if=_absent, description="the frame rows of this device"
    )


class Frames(_Model):
    type: Literal["frames"] = Field(default="frames", description="tag: frames")
    seq: int = Field(description="counts frames messages to this client (its own sequence)")
    t: float | None = Field(description="log time now; null before the first frame")
    subscription: Subscription = Field(description="what these rows are of")
    rows: list[FrameRow | FrameRowPatch] = Field(
        description="rows new to this client whole, the others as patches (merge by "
        "bus + id + extended)"
    )


class Pong(_Model):
    type: Literal["pong"] = Field(default="pong", description="tag: pong, the answer to ping")


class ErrorMessage(_Model):
    type: Literal["error"] = Field(default="error", description="tag: error")
    message: str = Field(description="what was wrong with the client's message")


ServerMessage = Annotated[
    Hello | Snapshot | Delta | Frames | Pong | ErrorMessage, Field(discriminator="type")
]


# ---------------------------------------------------------------- WebSocket: client -> server
class _ClientModel(BaseModel):
    model_config = ConfigDict(extra="forbid")


class SubscribeRequest(_ClientModel):
    type: Literal["subscribe"] = Field(description="tag: subscribe")
    bus: str | None = Field(
        default=None,
        min_length=1,
        max_length=64,
        description="frame rows of this bus (or device_key)",
    )
    device_key: str | None = Field(
        default=None, min_length=1, max_length=128, description="frame rows of this device (or bus)"
    )


class UnsubscribeRequest(_ClientModel):
    type: Literal["unsubscribe"] = Field(description="tag: unsubscribe: no more frames messages")


class ResyncRequest(_ClientModel):
    type: Literal["resync"] = Field(description="tag: resync: send a fresh snapshot")


class PingRequest(_ClientModel):
    type: Literal["ping"] = Field(description="tag: ping: the server answers pong")


ClientMessage = Annotated[
    SubscribeRequest | UnsubscribeRequest | ResyncRequest | PingRequest,
    Field(discriminator="type"),
]


# ---------------------------------------------------------------- REST
class Recording(_Model):
    name: str = Field(description="file name in the recordings folder")
    size: int = Field(description="bytes on disk")
    frames: int = Field(description="frames written")
    active: bool = Field(description="being written now")
    error: str | None = Field(default=None, description="why it stopped early, if it did")


class HistoryBound(_Model):
    """One of the server's bounded histories: what it holds now, its limit, and how much
    it let go (oldest first) since the server started."""

    held: int = Field(description="entries held now")
    limit: int = Field(description="entries held at most")
    dropped: int = Field(description="entries let go (oldest first) since the start")


class ConnectionCounts(_Model):
    """The server's connection limits at work (docs/security.md)."""

    open: int = Field(description="HTTP and WebSocket connections open now")
    limit: int = Field(description="at most this many (lowered to the open-file limit)")
    refused: int = Field(description="connections refused over a cap (503) since the start")
    header_too_large: int = Field(description="requests refused: header over the limit (431)")
    timed_out: int = Field(description="requests not received in time (408)")
    stalled: int = Field(description="responses aborted: their reader stopped reading")


class NetworkTablesStatus(_Model):
    """The NetworkTables publisher (``--nt``): where it publishes and how that goes."""

    target: str = Field(description='what --nt named: "team 1234" or "host:port"')
    status: Literal["connecting", "connected", "lost", "error", "stopped"] = Field(
        description="connecting (no server yet), connected, lost (was connected, retrying), "
        "error (the publisher failed: last_error), stopped"
    )
    server: str | None = Field(description="the server's address while connected")
    topics: int = Field(description="topics published under /canwatch/")
    updates: int = Field(description="values handed to NetworkTables since start")
    events: int = Field(description="event texts published on /canwatch/events")
    last_error: str | None = Field(description="why the publisher failed; null: it did not")


class Health(_Model):
    status: Literal["ok"] = Field(default="ok", description="always ok when the server answers")
    server: Literal["canwatch"] = Field(default="canwatch", description="always canwatch")
    version: str = Field(description="the server's version")
    protocol: Literal[2] = Field(
        default=PROTOCOL_VERSION, description="protocol version of its WebSocket"
    )
    spec_revision: str = Field(description="revision of the shared FRC spec tables")
    uptime_s: float = Field(description="seconds since the server started (wall clock)")
    t: float | None = Field(description="log time now")
    t_utc: str | None = Field(default=None, description="t as ISO 8601 UTC")
    clients: int = Field(description="WebSocket clients connected")
    frames: int = Field(description="frames processed since start")
    sources: list[Source] = Field(description="every source")
    recording: Recording | None = Field(description="the recording being written; null: none")
    instance: str = Field(default="", description="random per server start (as in hello)")
    token_required: bool = Field(
        default=False,
        description="starting/stopping a recording needs Authorization: Bearer <token>",
    )
    events: HistoryBound = Field(description="the event history (the dashboard, /api/events)")
    frame_ring: HistoryBound = Field(description="the recent raw frames (/api/frames)")
    connections: ConnectionCounts | None = Field(
        default=None, description="null when not served by canwatch's own server (tests)"
    )
    ids_dropped: int = Field(
        default=0, description="arbitration ids not tracked: a bus past 4,096 ids (all buses)"
    )
    devices_dropped: int = Field(
        default=0, description="devices not tracked: past 4,096 devices in all"
    )
    networktables: NetworkTablesStatus | None = Field(
        default=None, description="the --nt publisher; null when off"
    )


class RawFrame(_Model):
    """One received frame from the recent-frames ring."""

    t: float = Field(description="frame timestamp, log time (s)")
    t_utc: str | None = Field(default=None, description="t as ISO 8601 UTC")
    bus: str = Field(description="the bus")
    id: int = Field(description="arbitration id (11- or 29-bit)")
    id_hex: str = Field(default="", description="id as hex: 0x0205B841 (29-bit), 0x123 (11-bit)")
    extended: bool = Field(description="a 29-bit id")
    dlc: int = Field(description="payload length, bytes")
    data: str = Field(description="payload, lower-case hex")
    error: bool = Field(description="an error frame")
    remote: bool = Field(description="a remote (RTR) frame")
    fd: bool = Field(description="a CAN FD frame")
    brs: bool = Field(description="CAN FD bit rate switch")


class ErrorResponse(_Model):
    detail: str = Field(description="what was wrong, in one line")


def protocol_json_schema() -> dict[str, Any]:
    """One JSON schema (draft 2020-12) with every protocol object and message in ``$defs``.

    ``messages.server`` / ``messages.client`` list the WebSocket messages by their
    ``type``; ``rest`` maps each REST path to its response object.
    """
    objects: list[type[BaseModel]] = [
        DeviceRef, MatchContext, DeviceApi, Device, DeviceApiPatch, DevicePatch, BusErrors, DriverStationCounters,
        BusHealth, BusController, LoadWindow, Bus, BusLoadHistory, Match, Event, Alarm,
        BusDetails, SlcanDetails, ReplayDetails, DemoDetails, Source,
        FrameRow, FrameRowPatch, Subscription,
        Hello, Snapshot, Delta, Frames, Pong, ErrorMessage,
        SubscribeRequest, UnsubscribeRequest, ResyncRequest, PingRequest,
        Recording, HistoryBound, ConnectionCounts, Health, RawFrame, ErrorResponse,
        MatchMode, MatchProblem, MatchDevice, MatchReport, FaultChip, DeviceHealth,
    ]  # fmt: skip
    _, top = models_json_schema(
        [(m, "serialization") for m in objects], ref_template="#/$defs/{model}"
    )
    ref = "#/$defs/{}".format
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "canwatch protocol",
        "version": PROTOCOL_VERSION,
        "$defs": top["$defs"],
        "messages": {
            "server": {
                "hello": {"$ref": ref("Hello")},
                "snapshot": {"$ref": ref("Snapshot")},
                "delta": {"$ref": ref("Delta")},
                "frames": {"$ref": ref("Frames")},
                "pong": {"$ref": ref("Pong")},
                "error": {"$ref": ref("ErrorMessage")},
            },
            "client": {
                "subscribe": {"$ref": ref("SubscribeRequest")},
                "unsubscribe": {"$ref": ref("UnsubscribeRequest")},
                "resync": {"$ref": ref("ResyncRequest")},
                "ping": {"$ref": ref("PingRequest")},
            },
        },
        "rest": {
            "/api/health": {"$ref": ref("Health")},
            "/api/devices": {"type": "array", "items": {"$ref": ref("Device")}},
            "/api/devices/{bus}/{device_type}/{manufacturer}/{device_number}": {
                "$ref": ref("Device")
            },
            "/api/match": {"type": "array", "items": {"$ref": ref("Match")}},
            "/api/matches": {"type": "array", "items": {"$ref": ref("MatchReport")}},
            "/api/matches/{id}": {"$ref": ref("MatchReport")},
            "/api/faults": {"type": "array", "items": {"$ref": ref("DeviceHealth")}},
            "/api/alarms": {"type": "array", "items": {"$ref": ref("Alarm")}},
            "/api/events": {"type": "array", "items": {"$ref": ref("Event")}},
            "/api/buses": {"type": "array", "items": {"$ref": ref("Bus")}},
            "/api/buses/history": {"type": "array", "items": {"$ref": ref("BusLoadHistory")}},
            "/api/frames": {"type": "array", "items": {"$ref": ref("RawFrame")}},
            "/api/recordings": {"type": "array", "items": {"$ref": ref("Recording")}},
            "error": {"$ref": ref("ErrorResponse")},
        },
        "event_kinds": list(EVENT_KINDS),
    }
