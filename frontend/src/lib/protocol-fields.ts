/**
 * Run-time lists of the protocol's field names, so a test can hold protocol.ts
 * against the backend's JSON schema (interfaces vanish at run time). The type checks
 * below fail to compile when a list misses a field of its interface or names one it
 * does not have, so the lists cannot drift from protocol.ts.
 */
import type {
  Alarm,
  Bus,
  BusErrors,
  BusController,
  BusHealth,
  DeltaMsg,
  Device,
  DeviceApi,
  DeviceApiPatch,
  DevicePatch,
  DeviceRef,
  FrameRow,
  FrameRowPatch,
  FramesMsg,
  HelloMsg,
  Match,
  MatchContext,
  SnapshotMsg,
  DriverStationCounters,
  LoadWindow,
  Source,
  BusDetails,
  SlcanDetails,
  ReplayDetails,
  DemoDetails,
} from './protocol';
import type { BusLoadHistory } from './bus-history';
import type { RecordingInfo } from './recordings';

type Exactly<T, L extends readonly PropertyKey[]> = [Exclude<keyof T, L[number]>] extends [never]
  ? [Exclude<L[number], keyof T>] extends [never]
    ? true
    : false
  : false;
const check = <T extends true>(): T | undefined => undefined;

const DEVICE_REF = ['key', 'bus', 'device_type', 'manufacturer', 'device_number', 'name', 'label'] as const;
const MATCH_CONTEXT = ['mode', 'match_number', 'match_time', 'tournament_type'] as const;
const DEVICE_API = [
  'api_id', 'api_id_hex', 'api_class', 'api_index', 'direction', 'evidence', 'frames', 'period_ms',
  'rate_hz', 'last_data', 'last_t', 'last_t_utc', 'arbitration_id', 'arbitration_id_hex', 'signals',
  'units', 'expected_period_ms', 'load_share',
] as const; // prettier-ignore
const DEVICE = [
  'key', 'bus', 'device_type', 'device_type_name', 'manufacturer', 'manufacturer_name',
  'device_number', 'name', 'pdh_channel', 'model', 'label', 'status', 'frames', 'host_frames', 'first_seen',
  'first_seen_utc', 'last_seen', 'last_seen_utc', 'frames_per_s', 'outages', 'longest_outage_ms',
  'apis', 'load_share', 'offline_after_ms',
] as const; // prettier-ignore
/** A patch has every field of its object (all but the key optional). */
const DEVICE_API_PATCH = DEVICE_API;
const DEVICE_PATCH = DEVICE;
const BUS_ERRORS = ['bus_error', 'bus_off', 'controller', 'other'] as const;
const DRIVER_STATION = ['bus_off', 'tx_full', 'receive', 'transmit'] as const;
const BUS_HEALTH = [
  'interface', 'status', 'error', 'polled_at', 'polled_at_utc', 'state', 'driver_station', 'tec', 'rec', 'restarts',
  'rx_dropped', 'rx_overruns', 'bus_errors', 'error_warning', 'error_passive', 'up', 'bitrate',
  'restart_ms',
] as const; // prettier-ignore
const BUS_CONTROLLER = [
  'state', 'since', 'since_utc', 'reason', 'meaning', 'tec', 'rec', 'source',
] as const; // prettier-ignore
const LOAD_WINDOW = ['t', 't_utc', 'utilization', 'frames', 'error_frames', 'bus_off'] as const;
/** REST-only objects the dashboard reads (lib/bus-history, lib/recordings). */
const BUS_LOAD_HISTORY = ['bus', 'interval_s', 'windows', 'dropped'] as const;
const RECORDING = ['name', 'size', 'frames', 'active', 'error'] as const;
const BUS = [
  'name', 'frames', 'error_frames', 'frames_per_s', 'utilization', 'utilization_peak', 'bitrate',
  'errors', 'state', 'health', 'controller', 'load_threshold', 'window',
] as const; // prettier-ignore
const MATCH = [
  't', 'bus', 'match_time', 'match_number', 'replay_number', 'red_alliance', 'enabled',
  'autonomous', 'test', 'watchdog', 'tournament_type', 'year', 'month', 'day', 'hour', 'minute',
  'second', 'mode', 'time_utc', 't_utc', 'clock_synced', 'age_ms', 'heartbeat_ok', 'tournament_name',
  'match_min_voltage',
] as const; // prettier-ignore
/** Event's named fields; kind-specific extras ride along. */
const EVENT = ['seq', 't', 't_utc', 'bus', 'kind', 'severity', 'message', 'device', 'match'] as const;
const ALARM = [
  'key', 'kind', 'severity', 'since', 'since_utc', 'bus', 'message', 'device', 'match',
] as const; // prettier-ignore
const SOURCE = [
  'name', 'kind', 'status', 'frames', 'bad_lines', 'errors', 'last_error', 'details',
] as const; // prettier-ignore
const BUS_DETAILS = ['type', 'interface', 'channel', 'bitrate', 'dropped_frames'] as const;
const SLCAN_DETAILS = [
  'type', 'channel', 'bitrate', 'adapter_errors', 'dropped_frames', 'timestamped',
] as const; // prettier-ignore
const REPLAY_DETAILS = [
  'type', 'file', 'speed', 'loop', 'loop_number', 'position_s', 'length_s',
] as const; // prettier-ignore
const DEMO_DETAILS = ['type', 'speed'] as const;
const FRAME_ROW = [
  'bus', 'id', 'extended', 'dlc', 'data', 'changed', 'period_ms', 'count', 'last_t', 'error', 'fd',
] as const; // prettier-ignore
const FRAME_ROW_PATCH = FRAME_ROW;
const HELLO = ['type', 'server', 'version', 'protocol', 'spec_revision', 'delta_hz', 'instance'] as const;
const MESSAGE_STATE = [
  'type', 'seq', 't', 'sources', 'buses', 'devices', 'match', 'alarms', 'events', 'clocks',
] as const; // prettier-ignore
const SNAPSHOT = [...MESSAGE_STATE, 'events_held', 'events_dropped'] as const;
const DELTA = [...MESSAGE_STATE, 'device_patches', 'events_not_sent'] as const;
const FRAMES = ['type', 'seq', 't', 'subscription', 'rows'] as const;

check<Exactly<DeviceRef, typeof DEVICE_REF>>();
check<Exactly<MatchContext, typeof MATCH_CONTEXT>>();
check<Exactly<DeviceApi, typeof DEVICE_API>>();
check<Exactly<Device, typeof DEVICE>>();
check<Exactly<DeviceApiPatch, typeof DEVICE_API_PATCH>>();
check<Exactly<DevicePatch, typeof DEVICE_PATCH>>();
check<Exactly<BusErrors, typeof BUS_ERRORS>>();
check<Exactly<DriverStationCounters, typeof DRIVER_STATION>>();
check<Exactly<BusHealth, typeof BUS_HEALTH>>();
check<Exactly<BusController, typeof BUS_CONTROLLER>>();
check<Exactly<LoadWindow, typeof LOAD_WINDOW>>();
check<Exactly<BusLoadHistory, typeof BUS_LOAD_HISTORY>>();
check<Exactly<RecordingInfo, typeof RECORDING>>();
check<Exactly<Bus, typeof BUS>>();
check<Exactly<Match, typeof MATCH>>();
check<Exactly<Alarm, typeof ALARM>>();
check<Exactly<Source, typeof SOURCE>>();
check<Exactly<BusDetails, typeof BUS_DETAILS>>();
check<Exactly<SlcanDetails, typeof SLCAN_DETAILS>>();
check<Exactly<ReplayDetails, typeof REPLAY_DETAILS>>();
check<Exactly<DemoDetails, typeof DEMO_DETAILS>>();
check<Exactly<FrameRow, typeof FRAME_ROW>>();
check<Exactly<FrameRowPatch, typeof FRAME_ROW_PATCH>>();
check<Exactly<HelloMsg, typeof HELLO>>();
check<Exactly<SnapshotMsg, typeof SNAPSHOT>>();
check<Exactly<DeltaMsg, typeof DELTA>>();
check<Exactly<FramesMsg, typeof FRAMES>>();

/** Schema $defs name -> the fields protocol.ts has for it. */
export const PROTOCOL_FIELDS: Record<string, readonly string[]> = {
  DeviceRef: DEVICE_REF,
  MatchContext: MATCH_CONTEXT,
  DeviceApi: DEVICE_API,
  Device: DEVICE,
  DeviceApiPatch: DEVICE_API_PATCH,
  DevicePatch: DEVICE_PATCH,
  BusErrors: BUS_ERRORS,
  DriverStationCounters: DRIVER_STATION,
  BusHealth: BUS_HEALTH,
  BusController: BUS_CONTROLLER,
  LoadWindow: LOAD_WINDOW,
  BusLoadHistory: BUS_LOAD_HISTORY,
  Recording: RECORDING,
  Bus: BUS,
  Match: MATCH,
  Event: EVENT,
  Alarm: ALARM,
  Source: SOURCE,
  BusDetails: BUS_DETAILS,
  SlcanDetails: SLCAN_DETAILS,
  ReplayDetails: REPLAY_DETAILS,
  DemoDetails: DEMO_DETAILS,
  FrameRow: FRAME_ROW,
  FrameRowPatch: FRAME_ROW_PATCH,
  Hello: HELLO,
  Snapshot: SNAPSHOT,
  Delta: DELTA,
  Frames: FRAMES,
};

/** Fields the frontend types but the backend does not send (none today). */
export const FRONTEND_ONLY: Record<string, readonly string[]> = {};
