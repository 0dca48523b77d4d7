/**
 * Power in view: the match bar's battery line ("12.3 V, min 10.9 V": now from the PDH/PDP,
 * the minimum this match from the server's match log) and the PDH/PDP detail's current
 * table (total current; each channel's current with the roster devices it powers, from
 * the roster's `pdh_channel`). Plain functions; the views render them.
 */
import type { Battery } from './battery';
import type { Device } from './protocol';

const POWER_DISTRIBUTION = 8; // device type: Power Distribution Module
const CHANNEL_CURRENT = /^channel_(\d+)_current$/;
const CHANNEL_BREAKER = /^channel_(\d+)_breaker_fault$/;

type Tone = 'ok' | 'warn' | 'crit';

/** Under 7 V the roboRIO browns out (critical), under 9 V the robot sags hard (warning). */
export function voltsTone(v: number): Tone {
  return v < 7 ? 'crit' : v < 9 ? 'warn' : 'ok';
}

export interface BatteryLine {
  /** "12.3 V, min 10.9 V"; "12.3 V" outside a match; "—" without a PDH/PDP reading. */
  text: string;
  /** The worse of now and the minimum. */
  tone: Tone | 'off';
  title: string;
}

const WORSE: Record<Tone, number> = { ok: 0, warn: 1, crit: 2 };

export function batteryLine(now: Battery | null, matchMin: number | null | undefined): BatteryLine {
  const min = typeof matchMin === 'number' && Number.isFinite(matchMin) ? matchMin : null;
  const parts: string[] = [];
  if (now) parts.push(now.text);
  if (min !== null) parts.push(`min ${min.toFixed(1)} V`);
  const tones = [now?.tone, min !== null ? voltsTone(min) : undefined].filter((t): t is Tone => !!t);
  const tone = tones.length ? tones.reduce((a, b) => (WORSE[b] > WORSE[a] ? b : a)) : 'off';
  const title =
    'Battery voltage at the power distribution (PDH / PDP)' +
    (min !== null ? '; min: the lowest since this match started' : '; no match running: no minimum');
  return { text: parts.length ? parts.join(', ') : '—', tone, title };
}

export interface ChannelRow {
  channel: number;
  /** Amps, or null when the channel's frame has not been seen. */
  amps: number | null;
  /** "12.5 A" or "—". */
  text: string;
  /** What the roster says the channel powers (its names, else labels); empty: nobody said. */
  powers: string[];
  breakerFault: boolean;
}

export interface PowerView {
  totalAmps: number | null;
  /** "42.0 A" or "—". */
  totalText: string;
  channels: ChannelRow[];
}

function amps(v: number | null): string {
  return v === null ? '—' : `${v.toFixed(1)} A`;
}

/**
 * The current table of a PDH / PDP (null for any other device): every channel it reports,
 * in channel order, with the roster devices it powers.
 */
export function powerView(pd: Device, devices: Iterable<Device>): PowerView | null {
  if (pd.device_type !== POWER_DISTRIBUTION) return null;
  let total: number | null = null;
  const current = new Map<number, number | null>();
  const faults = new Set<number>();
  for (const api of pd.apis) {
    for (const [name, value] of Object.entries(api.signals ?? {})) {
      const unit = api.units?.[name];
      if (name === 'total_current' && typeof value === 'number' && (unit ?? 'A') === 'A') total = value;
      const c = CHANNEL_CURRENT.exec(name);
      if (c && (unit ?? 'A') === 'A') {
        current.set(Number(c[1]), typeof value === 'number' && Number.isFinite(value) ? value : null);
      }
      const b = CHANNEL_BREAKER.exec(name);
      if (b && value === true) faults.add(Number(b[1]));
    }
  }
  const powers = new Map<number, string[]>();
  for (const d of devices) {
    if (d.pdh_channel == null || d.key === pd.key) continue;
    const list = powers.get(d.pdh_channel) ?? [];
    list.push(d.name ?? d.label);
    powers.set(d.pdh_channel, list);
  }
  // a channel the roster names but this PD never reported stays listed: the name is known
  const channels = [...new Set([...current.keys(), ...powers.keys()])].sort((a, b) => a - b);
  return {
    totalAmps: total,
    totalText: amps(total),
    channels: channels.map((ch) => {
      const a = current.get(ch) ?? null;
      return {
        channel: ch,
        amps: a,
        text: amps(a),
        powers: (powers.get(ch) ?? []).sort(),
        breakerFault: faults.has(ch),
      };
    }),
  };
}
