/**
 * Bus health from the operating system (SocketCAN), as the pit crew reads it: the CAN
 * controller's state and the Driver Station's four counters. Pure, so the wording and
 * the thresholds are tested without a DOM. Every tone comes with text (never colour
 * alone).
 */
import type { Bus, BusController, BusHealth, CanState } from './protocol';
import { NONE, formatCount } from './format';

export type Tone = 'ok' | 'warn' | 'crit' | 'off';

export interface StateView {
  tone: Tone;
  label: string;
  /** One short sentence: what it means for the robot. */
  hint: string;
}

const CONTROLLER: Record<CanState, StateView> = {
  'error-active': { tone: 'ok', label: 'OK', hint: 'error-active: the controller is healthy' },
  'error-warning': { tone: 'warn', label: 'WARNING', hint: 'error-warning: errors are building up' },
  'error-passive': {
    tone: 'warn',
    label: 'ERROR PASSIVE',
    hint: 'error-passive: check wiring and termination',
  },
  'bus-off': { tone: 'crit', label: 'BUS OFF', hint: 'bus-off: the controller stopped sending' },
  stopped: { tone: 'warn', label: 'STOPPED', hint: 'the interface is down' },
  unknown: { tone: 'off', label: 'UNKNOWN', hint: 'the controller reports no state' },
};

/** The controller state of a health reading; a failed poll reads as unknown. */
export function controllerState(h: BusHealth): StateView {
  if (h.status === 'error') {
    return { tone: 'off', label: 'UNKNOWN', hint: `OS counters unavailable: ${h.error ?? 'poll failed'}` };
  }
  return CONTROLLER[h.state] ?? { tone: 'off', label: String(h.state).toUpperCase(), hint: '' };
}

const RANK: Record<Tone, number> = { off: 0, ok: 1, warn: 2, crit: 3 };

const MONITOR: Record<Bus['state'], { tone: Tone; label: string }> = {
  ok: { tone: 'ok', label: 'OK' },
  warning: { tone: 'warn', label: 'WARNING' },
  bus_off: { tone: 'crit', label: 'BUS OFF' },
  unknown: { tone: 'off', label: 'UNKNOWN' },
};

/**
 * The bus card's headline chip: the worse of what the frames said (error frames, the
 * monitor's `state`) and what the kernel says (`health.state`). On a tie the
 * controller's word wins: it is the more precise ("ERROR PASSIVE" over "WARNING").
 */
export function busHeadline(bus: Bus): { tone: Tone; label: string } {
  const frames = MONITOR[bus.state] ?? { tone: 'off' as Tone, label: String(bus.state).toUpperCase() };
  const h = bus.health;
  if (!h || h.status !== 'ok') return frames;
  const os = controllerState(h);
  return RANK[os.tone] >= RANK[frames.tone] ? { tone: os.tone, label: os.label } : frames;
}

export interface CounterView {
  key: 'bus_off' | 'tx_full' | 'receive' | 'transmit';
  /** The Driver Station's own name for it. */
  label: string;
  value: string;
  tone: Tone;
  title: string;
}

/** TEC/REC: 96 is error-warning, 128 error-passive (ISO 11898). */
function errorCounterTone(n: number | null): Tone {
  if (n === null) return 'off';
  if (n >= 128) return 'crit';
  if (n >= 96) return 'warn';
  return 'ok';
}

/** The Driver Station's four: Bus Off, TX Full, Receive, Transmit. */
export function driverStationCounters(h: BusHealth): CounterView[] {
  const ds = h.driver_station;
  const count = (n: number | null | undefined) => (n === null || n === undefined ? NONE : formatCount(n));
  return [
    {
      key: 'bus_off',
      label: 'Bus Off',
      value: count(ds?.bus_off),
      // cumulative: a past bus-off is worth a look; the state says whether it is off now
      tone: ds ? (ds.bus_off > 0 ? 'warn' : 'ok') : 'off',
      title: 'times the controller went bus-off (since the interface was created)',
    },
    {
      key: 'tx_full',
      label: 'TX Full',
      value: count(ds?.tx_full),
      tone: ds ? (ds.tx_full > 0 ? 'warn' : 'ok') : 'off',
      title: 'frames the kernel could not send (transmit dropped)',
    },
    {
      key: 'receive',
      label: 'Receive',
      value: count(ds?.receive),
      tone: errorCounterTone(ds?.receive ?? null),
      title: 'receive error counter (REC)',
    },
    {
      key: 'transmit',
      label: 'Transmit',
      value: count(ds?.transmit),
      tone: errorCounterTone(ds?.transmit ?? null),
      title: 'transmit error counter (TEC): 128 error-passive, over 255 bus-off',
    },
  ];
}

/** The rest in one line: "2 restarts · 7 rx dropped · 2 overruns · restart-ms 100". */
export function healthDetail(h: BusHealth): string {
  const parts: string[] = [];
  const add = (n: number | null, one: string, many: string = one) => {
    if (n !== null) parts.push(`${formatCount(n)} ${n === 1 ? one : many}`);
  };
  add(h.restarts, 'restart', 'restarts');
  add(h.rx_dropped, 'rx dropped');
  add(h.rx_overruns, 'overrun', 'overruns');
  add(h.bus_errors, 'bus error', 'bus errors');
  if (h.restart_ms !== null) {
    parts.push(h.restart_ms === 0 ? 'no auto restart (restart-ms 0)' : `restart-ms ${h.restart_ms}`);
  }
  return parts.join(' · ');
}

// ---- the controller's state with time and reason (Bus.controller) ----------------------

export interface ControllerView {
  tone: Tone;
  label: string;
  /** "since 14:00:18 (12 s)" or "" when it never changed. */
  since: string;
  /** Why, as the server says it ("no error frames for 5 s"). */
  reason: string;
  /** What it means for the robot. */
  meaning: string;
  /** "TEC 96 · REC 0" or "" when unknown. */
  counters: string;
  /** "from the kernel" / "from error frames". */
  source: string;
}

/** TEC and REC in words: what a pit crew reads beside the numbers. */
export const COUNTERS_EXPLAINED =
  'TEC / REC: the controller\'s transmit / receive error counters. Each failed send adds 8 ' +
  'to TEC, each bad frame received adds 1 to REC, each good frame takes 1 off: ' +
  '96 or more is error-warning, 128 error-passive, over 255 (TEC) bus-off.';

export const DRIVER_STATION_EXPLAINED =
  'Driver Station counters: Bus Off = times the controller went bus-off; TX Full = frames ' +
  'that could not be sent (the transmit queue was full: the bus is saturated or nothing ' +
  'acknowledges); Receive / Transmit = REC / TEC now.';

export function controllerView(
  c: BusController,
  clock: number | null,
  formatTime: (t: number) => string,
  formatAgo: (ms: number) => string,
): ControllerView {
  const view = CONTROLLER[c.state] ?? { tone: 'off' as Tone, label: String(c.state).toUpperCase(), hint: '' };
  let since = '';
  if (c.since !== null) {
    since = `since ${formatTime(c.since)}`;
    if (clock !== null && c.source === 'error_frames') since += ` (${formatAgo(Math.max(0, clock - c.since) * 1000)})`;
  }
  return {
    tone: view.tone,
    label: view.label,
    since,
    reason: c.reason,
    meaning: c.meaning,
    counters: c.tec === null && c.rec === null ? '' : `TEC ${c.tec ?? '?'} · REC ${c.rec ?? '?'}`,
    source: c.source === 'os' ? 'from the kernel (SocketCAN)' : 'from the bus\'s error frames',
  };
}
