/** Builders for protocol objects in tests: valid defaults, override what matters. */
import type {
  Alarm,
  Bus,
  BusHealth,
  DeltaMsg,
  Device,
  DeviceApi,
  Event,
  FrameRow,
  FramesMsg,
  Match,
  SnapshotMsg,
  Subscription,
} from '../lib/protocol';

export const T0 = 1_739_380_000; // log time, epoch seconds (as candump logs carry)

export function api(over: Partial<DeviceApi> = {}): DeviceApi {
  return {
    api_id: 0x61,
    api_id_hex: '0x061',
    api_class: 6,
    api_index: 1,
    direction: 'status',
    evidence: true,
    frames: 100,
    period_ms: 20,
    rate_hz: 50,
    last_data: '0011223344556677',
    last_t: T0,
    last_t_utc: null,
    arbitration_id: 0x02051840 | 12,
    arbitration_id_hex: '0x0205184C',
    signals: {},
    units: {},
    expected_period_ms: null,
    load_share: 0,
    ...over,
  };
}

export function device(over: Partial<Device> & { device_number?: number } = {}): Device {
  const bus = over.bus ?? 'can_s0';
  const device_type = over.device_type ?? 2;
  const manufacturer = over.manufacturer ?? 5;
  const device_number = over.device_number ?? 12;
  return {
    key: `${bus}/${device_type}/${manufacturer}/${device_number}`,
    bus,
    device_type,
    device_type_name: 'Motor Controller',
    manufacturer,
    manufacturer_name: 'REV Robotics',
    device_number,
    name: null,
    model: 'SPARK MAX',
    label: `${over.name ? `${over.name} (` : ''}${over.model ?? 'SPARK MAX'} #${device_number}${over.name ? ')' : ''}`,
    status: 'online',
    frames: 1000,
    host_frames: 0,
    first_seen: T0 - 60,
    first_seen_utc: null,
    last_seen: T0,
    last_seen_utc: null,
    frames_per_s: 150,
    outages: 0,
    longest_outage_ms: null,
    apis: [api()],
    load_share: 0,
    offline_after_ms: 500,
    ...over,
  };
}

export function bus(over: Partial<Bus> = {}): Bus {
  return {
    name: 'can_s0',
    frames: 100_000,
    error_frames: 0,
    frames_per_s: 4000,
    utilization: 0.42,
    utilization_peak: 0.6,
    bitrate: 1_000_000,
    errors: { bus_error: 0, bus_off: 0, controller: 0, other: 0 },
    state: 'ok',
    health: null,
    controller: {
      state: 'error-active',
      since: null,
      since_utc: null,
      reason: 'no error frames',
      meaning: 'healthy',
      tec: null,
      rec: null,
      source: 'error_frames',
    },
    load_threshold: 0.8,
    window: null,
    ...over,
  };
}

/** A healthy SocketCAN reading (error-active, no errors); override what matters. */
export function busHealth(over: Partial<BusHealth> = {}): BusHealth {
  return {
    interface: 'can_s0',
    status: 'ok',
    error: null,
    polled_at: T0,
    polled_at_utc: null,
    state: 'error-active',
    driver_station: { bus_off: 0, tx_full: 0, receive: 0, transmit: 0 },
    tec: 0,
    rec: 0,
    restarts: 0,
    rx_dropped: 0,
    rx_overruns: 0,
    bus_errors: 0,
    error_warning: 0,
    error_passive: 0,
    up: true,
    bitrate: 1_000_000,
    restart_ms: 100,
    ...over,
  };
}

export function match(over: Partial<Match> = {}): Match {
  return {
    t: T0 - 0.012,
    bus: 'can_s0',
    match_time: 135,
    match_number: 42,
    replay_number: 1,
    red_alliance: true,
    enabled: true,
    autonomous: false,
    test: false,
    watchdog: true,
    tournament_type: 2,
    year: 125,
    month: 1,
    day: 12,
    hour: 16,
    minute: 45,
    second: 23,
    mode: 'teleop',
    time_utc: null,
    t_utc: null,
    clock_synced: true,
    age_ms: 12,
    heartbeat_ok: true,
    tournament_name: 'Qualification',
    ...over,
  };
}

export function alarm(over: Partial<Alarm> = {}): Alarm {
  return {
    key: 'device_offline:can_s0/2/5/12',
    kind: 'device_offline',
    severity: 'critical',
    since: T0 - 5,
    since_utc: null,
    bus: 'can_s0',
    message: 'no frames for 500 ms',
    device: { bus: 'can_s0', device_type: 2, manufacturer: 5, device_number: 12, name: null },
    match: { mode: 'teleop', match_number: 42, match_time: 45, tournament_type: 2 },
    ...over,
  };
}

export function event(seq: number, over: Partial<Event> = {}): Event {
  return {
    seq,
    t: T0 - 100 + seq,
    bus: 'can_s0',
    kind: 'device_offline',
    severity: 'warning',
    message: `event ${seq}`,
    device: null,
    match: null,
    ...over,
  };
}

export function snapshot(over: Partial<SnapshotMsg> = {}): SnapshotMsg {
  return {
    type: 'snapshot',
    seq: 1,
    t: T0,
    sources: [],
    buses: [bus()],
    devices: [device()],
    match: [match()],
    alarms: [],
    events: [],
    clocks: { can_s0: T0 },
    events_held: 0,
    events_dropped: 0,
    ...over,
  };
}

export function delta(seq: number, over: Partial<DeltaMsg> = {}): DeltaMsg {
  return {
    type: 'delta',
    seq,
    t: T0 + (seq - 1) * 0.1,
    buses: [],
    devices: [],
    device_patches: [],
    match: [],
    alarms: null,
    events: [],
    clocks: { can_s0: T0 + (seq - 1) * 0.1 },
    ...over,
  };
}

export function frameRow(over: Partial<FrameRow> = {}): FrameRow {
  return {
    bus: 'can_s0',
    id: 0x0205184c,
    extended: true,
    dlc: 8,
    data: '0011223344556677',
    changed: [],
    period_ms: 20,
    count: 10,
    last_t: T0,
    error: false,
    fd: false,
    ...over,
  };
}

/** A frames message; the server echoes the subscription it answers (bus can_s0 here). */
export function framesMsg(
  rows: FramesMsg['rows'],
  t = T0,
  seq = 1,
  subscription: Subscription = { bus: 'can_s0' },
): FramesMsg {
  return { type: 'frames', seq, t, subscription, rows };
}
