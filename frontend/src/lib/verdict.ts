/**
 * The one answer at the top of every view: "CAN OK", or "2 PROBLEMS" with the worst in
 * words, and a chip per bus with its own verdict, devices online / expected and load.
 * Pure: the rules are tested without a DOM. Every tone comes with words.
 */
import type { Bus, Device } from './protocol';
import type { Tone } from './bus-health';
import { busHeadline } from './bus-health';
import { formatPercent } from './format';
import type { Problem } from './problems';

export interface Verdict {
  tone: Tone;
  /** "CAN OK", "1 PROBLEM", "3 PROBLEMS", "NO LIVE DATA", "CONNECTING" ... */
  headline: string;
  /** The worst problem in words (or why there is no verdict); '' when all is well. */
  worst: string;
  count: number;
}

export interface VerdictInput {
  ready: boolean;
  stale: boolean;
  /** Why it is stale, in words ("disconnected 35 s ago"). */
  staleText: string;
  /** Open problems, in problemOrder. */
  problems: readonly Problem[];
  busCount: number;
}

export function verdict(v: VerdictInput): Verdict {
  if (!v.ready) return { tone: 'off', headline: 'CONNECTING', worst: 'waiting for the server', count: 0 };
  if (v.stale) return { tone: 'off', headline: 'NO LIVE DATA', worst: v.staleText, count: v.problems.length };
  if (v.busCount === 0) return { tone: 'off', headline: 'NO CAN DATA', worst: 'no bus has sent a frame yet', count: 0 };
  const n = v.problems.length;
  if (n === 0) return { tone: 'ok', headline: 'CAN OK', worst: '', count: 0 };
  const worst = v.problems[0]!;
  const tone: Tone = v.problems.some((p) => p.active && p.severity === 'critical') ? 'crit' : 'warn';
  return { tone, headline: `${n} PROBLEM${n === 1 ? '' : 'S'}`, worst: worst.text, count: n };
}

export interface BusChip {
  bus: string;
  tone: Tone;
  /** "OK", "BUS OFF", "WARNING", "2 PROBLEMS", "UNKNOWN". */
  label: string;
  /** "5/6 devices" (online / expected: every device heard or in the roster). */
  devices: string;
  online: number;
  expected: number;
  /** "42.0 %". */
  load: string;
  /** False for a bus with no heartbeat (a CANivore-style second bus): said, not alarmed. */
  heartbeat: boolean;
  title: string;
}

const TONE_RANK: Record<Tone, number> = { off: 0, ok: 1, warn: 2, crit: 3 };

/** One chip per bus heard (or polled), in name order. */
export function busChips(
  buses: Iterable<Bus>,
  devices: Iterable<Device>,
  heartbeatBuses: ReadonlySet<string>,
  open: readonly Problem[],
  stale: boolean,
): BusChip[] {
  const counts = new Map<string, { online: number; expected: number }>();
  for (const d of devices) {
    let c = counts.get(d.bus);
    if (!c) counts.set(d.bus, (c = { online: 0, expected: 0 }));
    c.expected += 1;
    if (d.status === 'online') c.online += 1;
  }
  const out: BusChip[] = [];
  for (const bus of [...buses].sort((a, b) => a.name.localeCompare(b.name))) {
    const c = counts.get(bus.name) ?? { online: 0, expected: 0 };
    const head = busHeadline(bus);
    const mine = open.filter((p) => p.bus === bus.name);
    let tone: Tone = head.tone;
    let label = head.label;
    if (mine.length > 0) {
      const pTone: Tone = mine.some((p) => p.active && p.severity === 'critical') ? 'crit' : 'warn';
      if (TONE_RANK[pTone] >= TONE_RANK[tone]) {
        tone = pTone;
        label = `${mine.length} PROBLEM${mine.length === 1 ? '' : 'S'}`;
      }
    }
    if (stale) {
      tone = 'off';
      label = 'UNKNOWN';
    }
    const heartbeat = heartbeatBuses.has(bus.name);
    out.push({
      bus: bus.name,
      tone,
      label,
      devices: `${stale ? '?' : c.online}/${c.expected}`,
      online: c.online,
      expected: c.expected,
      load: formatPercent(bus.utilization),
      heartbeat,
      title: [
        `${bus.name}: ${label}`,
        `${c.online} of ${c.expected} devices online`,
        `load ${formatPercent(bus.utilization)}`,
        heartbeat ? 'robot heartbeat on this bus' : 'no robot heartbeat on this bus (normal for a second bus)',
      ].join(' · '),
    });
  }
  return out;
}
