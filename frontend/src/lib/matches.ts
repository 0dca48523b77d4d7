/** Match reports from `GET /api/matches` (canwatch.match_report): types, loading and the
 *  words the Matches view shows. Plain TS so vitest can call it directly. */

export type Severity = 'critical' | 'warning' | 'info';

export interface MatchDeviceRef {
  key: string;
  label: string;
  name: string | null;
}

export interface MatchProblem {
  kinds: string[];
  text: string;
  t: number;
  severity: Severity;
  device: MatchDeviceRef | null;
  events: number[];
  cause?: string | null;
  hint?: string | null;
}

export interface MatchDeviceStory {
  device: MatchDeviceRef;
  outages: number;
  longest_outage_ms: number;
  resets: number;
  faults: string[];
  sticky_faults: string[];
  brownouts: number;
  breaker_faults: number;
  causes: string[];
}

export interface MatchReport {
  match_id: number;
  name: string;
  match_number: number;
  match_type: number;
  match_type_name: string;
  replay_number: number;
  practice: boolean;
  live: boolean;
  bus: string;
  start: number;
  end: number;
  duration_s: number;
  verdict: string;
  problems: MatchProblem[];
  modes: { t: number; t_utc?: string | null; mode: string }[];
  devices: MatchDeviceStory[];
  min_voltage: number | null;
  battery_now?: number | null;
  peak_bus_load: number;
  error_frames: number;
  hints: string[];
  events: number;
}

export const MATCHES_URL = '/api/matches';

type Fetch = (url: string, init?: RequestInit) => Promise<Response>;

export async function loadMatches(fetchFn: Fetch = (u, i) => fetch(u, i)): Promise<MatchReport[]> {
  const response = await fetchFn(MATCHES_URL, { headers: { accept: 'application/json' } });
  if (!response.ok) throw new Error(`${response.status} ${response.statusText}`.trim());
  return (await response.json()) as MatchReport[];
}

/** The current match first (live), then earlier ones, newest first. */
export function orderMatches(matches: readonly MatchReport[]): MatchReport[] {
  return [...matches].sort((a, b) => Number(b.live) - Number(a.live) || b.start - a.start);
}

/** The worst severity among its problems, or 'ok'. */
export function matchTone(m: MatchReport): Severity | 'ok' {
  if (m.problems.some((p) => p.severity === 'critical')) return 'critical';
  if (m.problems.some((p) => p.severity === 'warning')) return 'warning';
  return 'ok';
}

/** Battery volts as the pit reads them: "11.8 V", or "-" without a PDH/PDP reading;
 *  under 7 V it is a brownout, under 6.3 V critical (the backend's defaults). */
export function voltsText(v: number | null | undefined): string {
  return v === null || v === undefined || !Number.isFinite(v) ? '-' : `${v.toFixed(1)} V`;
}

export function voltsTone(v: number | null | undefined): Severity | 'ok' {
  if (v === null || v === undefined) return 'ok';
  if (v < 6.3) return 'critical';
  if (v < 7.0) return 'warning';
  return 'ok';
}

export function modeTimeline(m: MatchReport): string {
  return m.modes.map((x) => x.mode).join(' > ');
}

/** Plain words for a dropout's cause. */
export const CAUSE_WORDS: Record<string, string> = {
  lost_power: 'lost power',
  lost_can: 'lost CAN',
  brownout: 'brownout',
  unknown: 'cause unknown',
};
