/**
 * Bounded client-side history of each bus's load, for the chart. The server keeps the
 * last 10 minutes of closed 1 s windows (`GET /api/buses/history`), so a fresh page
 * starts with history instead of an empty chart; each delta's bus carries its newest
 * closed window (`Bus.window`), appended once by its start time. Both are log time.
 */
import type { Bus, LoadWindow } from './protocol';

export interface BusSeries {
  /** Window start, log time (s). */
  t: number[];
  framesPerS: number[];
  /** Percent (0..100). */
  utilization: number[];
  errorFrames: number[];
  busOff: boolean[];
}

export type BusHistory = ReadonlyMap<string, BusSeries>;

/** `GET /api/buses/history` item (backend: `protocol.BusLoadHistory`). */
export interface BusLoadHistory {
  bus: string;
  interval_s: number;
  windows: LoadWindow[];
  dropped: number;
}

export const HISTORY_URL = '/api/buses/history';

export const MAX_AGE_S = 600;

function emptySeries(): BusSeries {
  return { t: [], framesPerS: [], utilization: [], errorFrames: [], busOff: [] };
}

function push(s: BusSeries, w: LoadWindow): void {
  s.t.push(w.t);
  s.framesPerS.push(w.frames);
  s.utilization.push(w.utilization * 100);
  s.errorFrames.push(w.error_frames);
  s.busOff.push(w.bus_off);
}

function trimmed(s: BusSeries, maxAgeS: number): BusSeries {
  const last = s.t[s.t.length - 1];
  if (last === undefined) return s;
  let start = 0;
  while (start < s.t.length && last - s.t[start]! >= maxAgeS) start++;
  if (start === 0) return s;
  return {
    t: s.t.slice(start),
    framesPerS: s.framesPerS.slice(start),
    utilization: s.utilization.slice(start),
    errorFrames: s.errorFrames.slice(start),
    busOff: s.busOff.slice(start),
  };
}

function copy(s: BusSeries): BusSeries {
  return {
    t: [...s.t],
    framesPerS: [...s.framesPerS],
    utilization: [...s.utilization],
    errorFrames: [...s.errorFrames],
    busOff: [...s.busOff],
  };
}

/** Append each bus's newest closed window once (by its start time). A window before
 * the held ones means log time went back (a new replay, a restarted source): start over. */
export function appendBusWindows(history: BusHistory, buses: Iterable<Bus>, maxAgeS = MAX_AGE_S): BusHistory {
  let next: Map<string, BusSeries> | null = null;
  for (const bus of buses) {
    const w = bus.window;
    if (!w) continue;
    const s = history.get(bus.name);
    const lastT = s && s.t.length > 0 ? s.t[s.t.length - 1]! : -Infinity;
    if (w.t === lastT) continue;
    let series: BusSeries;
    if (w.t < lastT) {
      if (s!.t.includes(w.t)) continue; // a window we hold (a re-sent bus)
      series = emptySeries();
    } else {
      series = s ? copy(s) : emptySeries();
    }
    push(series, w);
    next ??= new Map(history);
    next.set(bus.name, trimmed(series, maxAgeS));
  }
  return next ?? history;
}

/** The server's history of each bus, then the windows held here that are newer. */
export function seedBusHistory(history: BusHistory, fetched: readonly BusLoadHistory[], maxAgeS = MAX_AGE_S): BusHistory {
  if (fetched.length === 0) return history;
  const next = new Map(history);
  for (const h of fetched) {
    const series = emptySeries();
    for (const w of h.windows) push(series, w);
    const last = series.t[series.t.length - 1] ?? -Infinity;
    const held = history.get(h.bus);
    if (held) {
      for (let i = 0; i < held.t.length; i++) {
        if (held.t[i]! > last) {
          push(series, {
            t: held.t[i]!,
            t_utc: null,
            frames: held.framesPerS[i]!,
            utilization: held.utilization[i]! / 100,
            error_frames: held.errorFrames[i]!,
            bus_off: held.busOff[i]!,
          });
        }
      }
    }
    next.set(h.bus, trimmed(series, maxAgeS));
  }
  return next;
}

export async function loadBusHistory(
  fetchFn: (input: string, init?: RequestInit) => Promise<Response> = (u, i) => fetch(u, i),
): Promise<BusLoadHistory[]> {
  const response = await fetchFn(HISTORY_URL, { headers: { Accept: 'application/json' } });
  if (!response.ok) throw new Error(`${response.status} ${response.statusText}`.trim());
  return (await response.json()) as BusLoadHistory[];
}

/**
 * x-axis ticks of the chart, in seconds before now (negative), labelled in ONE unit
 * per axis: seconds while the tick step is under a minute ("-90 s", "-60 s", "-30 s"),
 * minutes from there ("-4 min", "-2 min"); 0 is "now".
 */
export function tickLabels(ticks: readonly number[], step: number): string[] {
  const minutes = step >= 60;
  return ticks.map((v) => {
    if (Math.abs(v) < 1e-9) return 'now';
    return minutes ? `${+(v / 60).toFixed(1)} min` : `${Math.round(v)} s`;
  });
}

/** Tick steps the chart may use (s): every label then reads in whole units. */
export const TICK_STEPS = [5, 10, 15, 30, 60, 120, 180, 300, 600];
