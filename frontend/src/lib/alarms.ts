/**
 * Alarm ordering, the event filter and the views of alarms and events (what stays
 * until acknowledged is lib/problems).
 * Plain functions over protocol objects, so the rules are tested without a DOM.
 */
import type { Alarm, Device, Event, ReplayDetails, Severity } from './protocol';
import { deviceKey, deviceName, formatAge, formatLogTime, formatMatchContext } from './format';
import { formatReplayTime } from './replay';

/** Log now of a bus: the server's clock of that bus (null before any frame). */
export type BusClock = (bus: string) => number | null;

export const SEVERITY_RANK: Record<Severity, number> = { critical: 0, warning: 1, info: 2 };

export const SEVERITY_LABEL: Record<Severity, string> = {
  critical: 'CRITICAL',
  warning: 'WARNING',
  info: 'INFO',
};

/** Critical on top, then warning, info; inside a severity the newest condition first. */
export function sortAlarms(alarms: readonly Alarm[]): Alarm[] {
  return [...alarms].sort(
    (a, b) =>
      (SEVERITY_RANK[a.severity] ?? 9) - (SEVERITY_RANK[b.severity] ?? 9) ||
      b.since - a.since ||
      a.key.localeCompare(b.key),
  );
}

export function countCritical(alarms: readonly Alarm[]): number {
  let n = 0;
  for (const a of alarms) if (a.severity === 'critical') n++;
  return n;
}

export interface EventFilter {
  severity: Severity | '';
  kind: string;
  bus: string;
}

/** Newest first, filtered; `limit` bounds what the timeline renders. */
export function filterEvents(events: readonly Event[], f: EventFilter, limit = Infinity): Event[] {
  const out: Event[] = [];
  for (let i = events.length - 1; i >= 0 && out.length < limit; i--) {
    const e = events[i]!;
    if (f.severity && e.severity !== f.severity) continue;
    if (f.kind && e.kind !== f.kind) continue;
    if (f.bus && e.bus !== f.bus) continue;
    out.push(e);
  }
  return out;
}

/** Distinct values for the filter menus, sorted. */
export function distinct<T>(items: readonly T[], pick: (item: T) => string): string[] {
  return [...new Set(items.map(pick))].filter(Boolean).sort();
}

// ---- view models -------------------------------------------------------------------

export interface AlarmView {
  key: string;
  severity: Severity;
  severityLabel: string;
  /** Device name when the alarm is about a device, else the bus. */
  subject: string;
  message: string;
  bus: string;
  /** How long the condition has held: "12 s". */
  held: string;
  /** "Q42 teleop T-45 s" or "". */
  context: string;
  kind: string;
}

/** Device name as the crew knows it, with the model from the device table when known. */
export function refName(
  ref: Alarm['device'],
  devices: ReadonlyMap<string, Device>,
): string | null {
  if (!ref) return null;
  const d = devices.get(deviceKey(ref));
  const name = ref.name?.trim() || d?.name?.trim();
  if (name) return name;
  // the device's label now (it may have improved since the alarm), else the alarm's own
  if (d?.label) return d.label;
  if (ref.label) return ref.label;
  return deviceName(ref, d?.model ?? null);
}

export function alarmView(a: Alarm, devices: ReadonlyMap<string, Device>, clock: BusClock): AlarmView {
  const logNow = clock(a.bus);
  return {
    key: a.key,
    severity: a.severity,
    severityLabel: SEVERITY_LABEL[a.severity] ?? String(a.severity).toUpperCase(),
    subject: refName(a.device, devices) ?? `bus ${a.bus}`,
    message: a.message,
    bus: a.bus,
    held: logNow === null ? '—' : formatAge((logNow - a.since) * 1000),
    context: formatMatchContext(a.match),
    kind: a.kind,
  };
}

export interface EventView {
  seq: number;
  severity: Severity;
  severityLabel: string;
  kind: string;
  bus: string;
  subject: string | null;
  message: string;
  /** "14:05:09" for epoch log times. */
  at: string;
  ago: string;
  context: string;
  /** Repeats folded into this event by the server (shown as "×N"), 1 when single. */
  count: number;
  /** Added by the dashboard (a reconnect) or kept from before a server restart. */
  origin: 'server' | 'dashboard' | 'previous run';
}

/**
 * `replay`: the replay being shown, if any; its event times are positions in the log
 * ("1:23.4, loop 2"), never clock times (lib/replay). Ages are on the bus's log clock.
 */
export function eventView(
  e: Event,
  devices: ReadonlyMap<string, Device>,
  clock: BusClock,
  replay: { details: ReplayDetails; passStart: number } | null = null,
): EventView {
  const previous = e.session === 'previous';
  const local = e.local === true;
  // the dashboard's own events and the previous run's have no clock of this run
  const logNow = previous ? null : clock(e.bus) ?? clock('');

  return {
    seq: e.seq,
    severity: e.severity,
    severityLabel: SEVERITY_LABEL[e.severity] ?? String(e.severity).toUpperCase(),
    kind: e.kind,
    bus: e.bus,
    subject: refName(e.device, devices),
    message: e.message,
    at: replay && !previous ? formatReplayTime(e.t, replay.passStart, replay.details) : formatLogTime(e.t),
    ago: logNow === null || local ? '' : `${formatAge((logNow - e.t) * 1000)} ago`,
    context: formatMatchContext(e.match),
    count: typeof e.count === 'number' && e.count > 1 ? e.count : 1,
    origin: previous ? 'previous run' : local ? 'dashboard' : 'server',
  };
}
