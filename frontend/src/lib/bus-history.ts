/**
 * Bounded client-side history of each bus's load, built from deltas, for the chart.
 * One sample per second of log time is enough (utilization is a 1 s window) and keeps
 * ten minutes at 600 points per bus.
 */
import type { Bus } from './protocol';

export interface BusSeries {
  t: number[];
  framesPerS: number[];
  /** Percent (0..100). */
  utilization: number[];
}

export type BusHistory = ReadonlyMap<string, BusSeries>;

export interface HistoryLimits {
  minIntervalS: number;
  maxAgeS: number;
}

export const DEFAULT_LIMITS: HistoryLimits = { minIntervalS: 1, maxAgeS: 600 };

export function appendBusSamples(
  history: BusHistory,
  buses: Iterable<Bus>,
  t: number,
  limits: HistoryLimits = DEFAULT_LIMITS,
): BusHistory {
  let next: Map<string, BusSeries> | null = null;
  for (const bus of buses) {
    const s = history.get(bus.name);
    const lastT = s && s.t.length > 0 ? s.t[s.t.length - 1]! : -Infinity;
    if (t < lastT) {
      // Log time went backwards: a new replay or a restarted source. Start over.
      next ??= new Map(history);
      next.set(bus.name, { t: [t], framesPerS: [bus.frames_per_s], utilization: [bus.utilization * 100] });
      continue;
    }
    if (t - lastT < limits.minIntervalS) continue;
    let start = 0;
    if (s) while (start < s.t.length && t - s.t[start]! > limits.maxAgeS) start++;
    const series: BusSeries = {
      t: [...(s?.t.slice(start) ?? []), t],
      framesPerS: [...(s?.framesPerS.slice(start) ?? []), bus.frames_per_s],
      utilization: [...(s?.utilization.slice(start) ?? []), bus.utilization * 100],
    };
    next ??= new Map(history);
    next.set(bus.name, series);
  }
  return next ?? history;
}
