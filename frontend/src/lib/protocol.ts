/**
 * TypeScript mirror of the canwatch wire protocol, version 2 (docs/protocol.md).
 *
 * The backend's pydantic models (backend/canwatch/protocol.py) are the source of
 * truth; field names here are spelled exactly as on the wire (snake_case) so a message
 * can be used as-is without a mapping layer. All `t` values are LOG time in seconds
 * (frame timestamps), never the browser's clock.
 */

/** 2: deltas carry devices already sent as `device_patches` (changed fields only). */
export const PROTOCOL_VERSION = 2;

export type Mode = 'disabled' | 'autonomous' | 'teleop' | 'test';
export type Severity = 'critical' | 'warning' | 'info';
/**
 * online / offline: judged on the device's own frames; unanswered: the robot controller
 * commands it but it never sent a frame; missing: in the roster, never heard.
 */
export type DeviceStatus = 'online' | 'offline' | 'unanswered' | 'missing';
/** Who sends an api (shared/frc/traffic.json): the device, the robot controller, not public. */
export type ApiDirection = 'status' | 'response' | 'command' | 'request' | 'broadcast' | 'unknown' | 'standard';
export type BusState = 'ok' | 'warning' | 'bus_off' | 'unknown';
export type SourceStatus = 'waiting' | 'connecting' | 'active' | 'error' | 'stopped';
/** The CAN controller's state as the Linux kernel reports it (bus health). */
export type CanState = 'error-active' | 'error-warning' | 'error-passive' | 'bus-off' | 'stopped' | 'unknown';

/** Identifies a device inside events and alarms (no counters). */
export interface DeviceRef {
  /** "bus/device_type/manufacturer/device_number": never changes. */
  key?: string;
  bus: string;
  device_type: number;
  manufacturer: number;
  device_number: number;
  name?: string | null;
  /** How people named it when the event was raised, e.g. "SPARK MAX/Flex #2". */
  label?: string;
}

/** Match state from the latest heartbeat on the event's bus, when it was raised. */
export interface MatchContext {
  mode: Mode;
  match_number: number;
  match_time: number;
  tournament_type: number;
}

/** One API (api_class + api_index) a device has been seen sending. */
export interface DeviceApi {
  api_id: number;
  /** api_id as hex, e.g. "0x061". */
  api_id_hex: string;
  api_class: number;
  api_index: number;
  /** Who sends it: the device (status, response), the robot controller, or not public. */
  direction: ApiDirection;
  /** Its frames are the device's own: they make the device online. */
  evidence: boolean;
  frames: number;
  period_ms: number | null;
  rate_hz: number | null;
  /** Hex string of the last payload, e.g. "b84e0ebc000000ff". */
  last_data: string;
  last_t: number;
  /** last_t as ISO 8601 UTC (null when log time is not epoch time). */
  last_t_utc: string | null;
  /** The full 29-bit id of this api. */
  arbitration_id: number;
  /** arbitration_id as hex, e.g. "0x0205B841". */
  arbitration_id_hex: string;
  /** Decoded values when a frame spec knows this frame's layout ({} otherwise). */
  signals: Record<string, number | string | boolean | null>;
  /** Unit per signal name (e.g. "V", "A", "rpm"). */
  units: Record<string, string>;
  /** The frame spec's default period, when known. */
  expected_period_ms: number | null;
  /** Share of its bus's bits on the wire, 0..1 (the top talkers). */
  load_share: number;
}

export interface Device {
  /** "bus/device_type/manufacturer/device_number", e.g. "can_s0/2/5/12". */
  key: string;
  bus: string;
  device_type: number;
  device_type_name: string;
  manufacturer: number;
  manufacturer_name: string;
  device_number: number;
  /** From the roster (what the team calls it), null when not in the roster. */
  name: string | null;
  /** From the roster: the PDH/PDP channel that powers it; null or absent when not given. */
  pdh_channel?: number | null;
  /** From the roster, else what its frames show, e.g. "SPARK MAX/Flex"; may improve. */
  model: string | null;
  /** How teams say it: "SPARK MAX #2", "Left drive (SPARK MAX #2)". */
  label: string;
  status: DeviceStatus;
  /** Frames of its ids, both directions. */
  frames: number;
  /** Of those, sent to it by the robot controller (commands, requests). */
  host_frames: number;
  /** Its first frame of its own; null: it never answered. */
  first_seen: number | null;
  first_seen_utc: string | null;
  last_seen: number | null;
  last_seen_utc: string | null;
  /** Mean of the last 5 one-second windows, whole frames from 10/s; 0 while offline. */
  frames_per_s: number;
  outages: number;
  longest_outage_ms: number | null;
  apis: DeviceApi[];
  /** Share of its bus's bits on the wire, 0..1 (the top talkers). */
  load_share: number;
  /** Silent this long (log time) means offline; null until a period is known. */
  offline_after_ms: number | null;
}

/**
 * The changed fields of one api in a device patch, merged into the api with this
 * `api_id`; an api the device did not have before comes with every field.
 * `signals`/`units` hold only the changed names; null means the name is gone.
 */
export interface DeviceApiPatch extends Partial<Omit<DeviceApi, 'api_id' | 'signals' | 'units'>> {
  api_id: number;
  signals?: Record<string, number | string | boolean | null>;
  units?: Record<string, string | null>;
}

/**
 * A device already sent: the CURRENT values of the fields that changed since its
 * previous broadcast (a left-out field did not change). Merged into the device with
 * this `key`; `apis` lists only the changed apis.
 */
export interface DevicePatch extends Partial<Omit<Device, 'key' | 'apis'>> {
  key: string;
  apis?: DeviceApiPatch[];
}

export interface BusErrors {
  bus_error: number;
  bus_off: number;
  controller: number;
  other: number;
}

/** The Driver Station's four CAN counters, read from the kernel. */
export interface DriverStationCounters {
  /** Times the controller went bus-off. */
  bus_off: number;
  /** Frames the kernel could not send (transmit dropped). */
  tx_full: number;
  /** Receive error counter (REC); null when the driver cannot read it. */
  receive: number | null;
  /** Transmit error counter (TEC): >= 128 error-passive, > 255 bus-off. */
  transmit: number | null;
}

/**
 * The operating system's view of one SocketCAN bus (`ip -details -statistics link`).
 * Counters are cumulative and null until the first good reading; when the latest
 * poll failed, status is 'error', state 'unknown' and the counters the last known.
 */
export interface BusHealth {
  /** The Linux interface polled, e.g. "can_s0". */
  interface: string;
  status: 'ok' | 'error';
  /** Why the latest poll failed. */
  error: string | null;
  /** WALL-CLOCK time of the poll that produced this content (SocketCAN's clock). */
  polled_at: number;
  polled_at_utc: string | null;
  state: CanState;
  driver_station: DriverStationCounters | null;
  tec: number | null;
  rec: number | null;
  restarts: number | null;
  rx_dropped: number | null;
  rx_overruns: number | null;
  bus_errors: number | null;
  error_warning: number | null;
  error_passive: number | null;
  up: boolean | null;
  bitrate: number | null;
  /** 0: a bus-off bus stays off until restarted by hand. */
  restart_ms: number | null;
}

/** The CAN controller's state, and when and why it last changed. */
export interface BusController {
  state: CanState;
  /** Log time of the last change (the OS's: its poll time); null: never changed. */
  since: number | null;
  since_utc: string | null;
  /** e.g. "no error frames for 5 s". */
  reason: string;
  /** What it means for the robot, in plain words. */
  meaning: string;
  tec: number | null;
  rec: number | null;
  source: 'os' | 'error_frames';
}

/** One closed 1 s window of bus load, log time [t, t + 1). */
export interface LoadWindow {
  t: number;
  t_utc: string | null;
  /** 0..1 */
  utilization: number;
  frames: number;
  error_frames: number;
  bus_off: boolean;
}

export interface Bus {
  name: string;
  frames: number;
  error_frames: number;
  frames_per_s: number;
  /** 0..1 over the last full 1 s window. */
  utilization: number;
  utilization_peak: number;
  bitrate: number;
  errors: BusErrors;
  state: BusState;
  /** OS controller state and counters; null for replay, demo, non-SocketCAN buses. */
  health: BusHealth | null;
  /** The controller's state with time and reason (OS where it has one, else error frames). */
  controller: BusController | null;
  /** bus_load_high above this utilization, 0..1. */
  load_threshold: number;
  /** The last closed 1 s window (null before one closed). */
  window: LoadWindow | null;
}

/** The latest universal heartbeat of one bus (raw fields as decoded). */
export interface Match {
  t: number;
  bus: string;
  /** Seconds left in the match period; 255 outside an FMS match (observed). */
  match_time: number;
  match_number: number;
  replay_number: number;
  red_alliance: boolean;
  enabled: boolean;
  autonomous: boolean;
  test: boolean;
  /** System watchdog: actuators may run only while set. */
  watchdog: boolean;
  tournament_type: number;
  /** Raw 6-bit field: (calendar year - 1900) mod 64 (observed). */
  year: number;
  /** Raw field, 0-based: 0 = January (observed). */
  month: number;
  day: number;
  /** UTC (observed). */
  hour: number;
  minute: number;
  second: number;
  mode: Mode;
  /** ISO time resolved by the server (year unwrapped), null when unknown. */
  time_utc: string | null;
  /** t (log time) as ISO 8601 UTC. */
  t_utc: string | null;
  /** False before the Driver Station set the controller's clock: time_utc is not a date to show. */
  clock_synced: boolean;
  /** Log now - t when the server sent it. */
  age_ms: number;
  /** age_ms <= 100 and no heartbeat_lost alarm: the robot program is alive. */
  heartbeat_ok: boolean;
  /** e.g. "Qualification". */
  tournament_name: string;
  /** Lowest battery voltage (PDH/PDP) since the current match started, V; null outside a match or before any reading. */
  match_min_voltage?: number | null;
}

export interface Event {
  seq: number;
  t: number;
  t_utc?: string | null;
  bus: string;
  kind: string;
  severity: Severity;
  message: string;
  device: DeviceRef | null;
  match: MatchContext | null;
  /** Kind-specific extra fields (e.g. outage_ms) ride along untyped. */
  [extra: string]: unknown;
}

/** A condition that holds now; `key` is stable while it holds. */
export interface Alarm {
  key: string;
  kind: string;
  severity: Severity;
  since: number;
  since_utc: string | null;
  bus: string;
  message: string;
  device: DeviceRef | null;
  match: MatchContext | null;
}

/** A live bus through python-can (socketcan, slcan, socketcand, virtual, ...). */
export interface BusDetails {
  type: 'bus';
  interface: string;
  channel: string;
  /** The CAN bit rate asked for; null: the interface's own. */
  bitrate: number | null;
  /** SocketCAN: frames the kernel dropped, canwatch's receive queue full; null elsewhere. */
  dropped_frames: number | null;
}

/** canwatch's fast slcan reader (`slcanfast:`): the adapter's counters. */
export interface SlcanDetails {
  type: 'slcanfast';
  channel: string;
  bitrate: number;
  adapter_errors: number;
  /** Frames read but dropped because the server fell behind. */
  dropped_frames: number;
  timestamped: number;
}

/** A recorded log played as if live: the screen shows the past. */
export interface ReplayDetails {
  type: 'replay';
  /** The log's file name, no folder. */
  file: string;
  /** 1 = real time, 0 = as fast as possible. */
  speed: number;
  loop: boolean;
  /** The pass being played, 1 = the first. */
  loop_number: number;
  /** Log seconds from the log's start to the latest frame of this pass; null before one. */
  position_s: number | null;
  /** The log's span; null while unknown. */
  length_s: number | null;
}

/** The built-in simulated robot. */
export interface DemoDetails {
  type: 'demo';
  speed: number;
}

export type SourceDetails = BusDetails | SlcanDetails | ReplayDetails | DemoDetails;

export interface Source {
  name: string;
  /** replay, demo, slcanfast, or the python-can interface. */
  kind: string;
  status: SourceStatus;
  frames: number;
  bad_lines: number;
  errors: number;
  last_error: string | null;
  /** What this kind of source adds, tagged by `type`; null: nothing. */
  details: SourceDetails | null;
}

/** cansniffer-style row: one per bus + arbitration id. */
export interface FrameRow {
  bus: string;
  id: number;
  extended: boolean;
  dlc: number;
  data: string;
  /** Byte indices that changed since the previous frame of this id. */
  changed: number[];
  period_ms: number | null;
  count: number;
  last_t: number;
  error: boolean;
  fd: boolean;
}

/**
 * A row this client already holds: its key (bus, id, extended) and the fields that
 * changed since the row was last sent to it. Rows new to the client come whole.
 */
export interface FrameRowPatch extends Partial<Omit<FrameRow, 'bus' | 'id' | 'extended'>> {
  bus: string;
  id: number;
  extended: boolean;
}

/** The server accepts exactly one of the two (backend api/ws.py). */
export interface Subscription {
  bus?: string | null;
  device_key?: string | null;
}

// ---- server -> client -------------------------------------------------------------

export interface HelloMsg {
  type: 'hello';
  server: string;
  version: string;
  protocol: number;
  spec_revision: string;
  delta_hz: number;
  /** Random per server start: another value after a reconnect means it restarted. */
  instance: string;
}

export interface SnapshotMsg {
  type: 'snapshot';
  seq: number;
  /** Log time now; null before the first frame. */
  t: number | null;
  sources: Source[];
  buses: Bus[];
  devices: Device[];
  match: Match[];
  alarms: Alarm[];
  /** The newest 200 of the server's event history. */
  events: Event[];
  /** Log time now of each bus (s): ages are measured on it. */
  clocks: Record<string, number>;
  /** Events in the server's history now (GET /api/events reads them). */
  events_held: number;
  /** Events the bounded history let go since the server started: gone for good. */
  events_dropped: number;
}

export interface DeltaMsg {
  type: 'delta';
  seq: number;
  t: number | null;
  /** The complete list; left out when no source changed. */
  sources?: Source[];
  buses: Bus[];
  /** Devices this delta stream never carried: in full (replace by key). */
  devices: Device[];
  /** Devices already carried: only the fields that changed (merge by key). */
  device_patches: DevicePatch[];
  match: Match[];
  /** The complete active list when it changed, else null. */
  alarms: Alarm[] | null;
  /** New events, and folded ones again (same seq, bumped `count`). */
  events: Event[];
  /** Log time now of each bus, in every delta. */
  clocks: Record<string, number>;
  /** Changed events of this tick beyond the 1,000 a delta carries (in the history);
   * left out when 0. */
  events_not_sent?: number;
}

export interface FramesMsg {
  type: 'frames';
  /** Counts frames messages to this client: its own sequence, not the delta one. */
  seq: number;
  t: number | null;
  subscription: Subscription;
  /** Rows new to this client whole, the others as patches (merge by frameKey). */
  rows: (FrameRow | FrameRowPatch)[];
}

export interface ErrorMsg {
  type: 'error';
  message: string;
}

export interface PongMsg {
  type: 'pong';
}

export type ServerMessage = HelloMsg | SnapshotMsg | DeltaMsg | FramesMsg | ErrorMsg | PongMsg;

// ---- client -> server -------------------------------------------------------------

export interface SubscribeMsg extends Subscription {
  type: 'subscribe';
}

export type ClientMessage =
  | SubscribeMsg
  | { type: 'unsubscribe' }
  | { type: 'resync' }
  | { type: 'ping' };

const SERVER_TYPES = new Set<string>(['hello', 'snapshot', 'delta', 'frames', 'error', 'pong']);

/**
 * Parse one WebSocket text message. Only the envelope is checked (a known `type`, and
 * a numeric `seq` where the protocol has one): the server is ours and validated by its
 * own schema, and checking every field of 300 devices at 10 Hz would cost frame time.
 * Returns null for anything that is not a protocol message.
 */
export function parseServerMessage(text: string): ServerMessage | null {
  let value: unknown;
  try {
    value = JSON.parse(text);
  } catch {
    return null;
  }
  if (typeof value !== 'object' || value === null) return null;
  const type = (value as { type?: unknown }).type;
  if (typeof type !== 'string' || !SERVER_TYPES.has(type)) return null;
  if (type === 'snapshot' || type === 'delta' || type === 'frames') {
    const seq = (value as { seq?: unknown }).seq;
    if (typeof seq !== 'number') return null;
  }
  return value as ServerMessage;
}
