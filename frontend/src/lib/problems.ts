/**
 * Problems that stay until understood. An alarm clears the moment its condition does,
 * but a SPARK that dropped out for 1.5 s during a match is exactly what the pit crew
 * must hear about afterwards, on any page opened later. So problems are built from the
 * event history (kept across reconnects) as well as the active alarms:
 *
 * - an *incident* is a critical condition this match, from its start event (e.g.
 *   `device_offline`) to its end event (`device_online`), named by the alarm key it
 *   raised (`device_offline:can_s0/2/5/3`); active while that alarm is, then *cleared*;
 * - a cleared incident stays a problem until acknowledged (or the next match);
 * - an active alarm no incident covers (a warning, a critical older than the history)
 *   is a problem while it holds;
 * - per device, its incidents this match add up to one summary ("1 outage, 1.5 s").
 *
 * Pure functions over protocol objects; the store keeps acknowledgements and the
 * match's start, the views format ages on the bus's log clock.
 */
import type { Alarm, Device, Event, Severity } from './protocol';
import { deviceKey, formatAge, formatMatchContext } from './format';
import { refName } from './alarms';

/** Start kind -> end kind and the alarm key the start raised. */
const INCIDENTS: Record<string, { end: string; key: (e: Event) => string | null }> = {
  device_offline: { end: 'device_online', key: (e) => (e.device ? `device_offline:${deviceKey(e.device)}` : null) },
  // per robot (one alarm whichever buses carry the heartbeat): the two ends may be on
  // different buses
  heartbeat_lost: { end: 'heartbeat_restored', key: () => 'heartbeat_lost:robot' },
  bus_off: { end: 'bus_recovered', key: (e) => `bus_off:${e.bus}` },
  source_lost: {
    end: 'source_restored',
    key: (e) => (typeof e.source === 'string' ? `source_lost:${e.source}` : null),
  },
};
const END_KINDS: Record<string, string> = Object.fromEntries(
  Object.entries(INCIDENTS).map(([start, v]) => [v.end, start]),
);
/** Device events that are problems in themselves (device health, issue 17's kinds). */
const DEVICE_TROUBLE = new Set(['device_fault', 'device_reset', 'sticky_fault', 'brownout', 'breaker_fault']);

export interface Incident {
  /** The alarm key it raised: `device_offline:<device key>`, `heartbeat_lost:<bus>` ... */
  id: string;
  kind: string;
  bus: string;
  deviceKey: string | null;
  /** Log time it started and (when cleared) ended. */
  start: number;
  end: number | null;
  /** How long it lasted (ms), once cleared. */
  durationMs: number | null;
  message: string;
  event: Event;
}

/**
 * Critical incidents from `events` at or after `since` (log time; the match's start),
 * oldest first. Events of a previous server run are left out: their times are of
 * another run. An incident whose end event is in the list is cleared.
 */
export function incidents(events: readonly Event[], since: number): Incident[] {
  const open = new Map<string, Incident>();
  const out: Incident[] = [];
  for (const e of events) {
    if (e.t < since || e.session === 'previous' || e.local === true) continue;
    const def = INCIDENTS[e.kind];
    if (def) {
      const id = def.key(e);
      if (!id || open.has(id)) continue;
      const inc: Incident = {
        id,
        kind: e.kind,
        bus: e.bus,
        deviceKey: e.device ? deviceKey(e.device) : null,
        start: e.t,
        end: null,
        durationMs: null,
        message: e.message,
        event: e,
      };
      open.set(id, inc);
      out.push(inc);
      continue;
    }
    const startKind = END_KINDS[e.kind];
    if (!startKind) continue;
    const id = INCIDENTS[startKind]!.key({ ...e, kind: startKind });
    const inc = id ? open.get(id) : undefined;
    if (!inc) continue;
    open.delete(inc.id);
    inc.end = e.t;
    const said = typeof e.outage_ms === 'number' ? e.outage_ms : typeof e.down_s === 'number' ? e.down_s * 1000 : null;
    inc.durationMs = said ?? Math.max(0, (e.t - inc.start) * 1000);
  }
  return out;
}

export interface DeviceTrouble {
  key: string;
  /** Outages this match (cleared and ongoing). */
  outages: number;
  /** The last cleared outage: how long, and when it ended (log time). */
  lastOutageMs: number | null;
  lastOutageEnd: number | null;
  longestOutageMs: number | null;
  offlineSince: number | null;
  /** Fault / reset / brownout events this match, newest last. */
  trouble: Event[];
  /** Log time of the newest thing in it (an acknowledgement after it hides it). */
  latest: number;
}

/** What happened to each device this match: outages from incidents, plus device health events. */
export function deviceTrouble(
  events: readonly Event[],
  since: number,
  inc: readonly Incident[] = incidents(events, since),
): Map<string, DeviceTrouble> {
  const out = new Map<string, DeviceTrouble>();
  const get = (key: string): DeviceTrouble => {
    let t = out.get(key);
    if (!t) {
      t = {
        key,
        outages: 0,
        lastOutageMs: null,
        lastOutageEnd: null,
        longestOutageMs: null,
        offlineSince: null,
        trouble: [],
        latest: -Infinity,
      };
      out.set(key, t);
    }
    return t;
  };
  for (const i of inc) {
    if (i.kind !== 'device_offline' || !i.deviceKey) continue;
    const t = get(i.deviceKey);
    t.outages += 1;
    if (i.end === null) {
      t.offlineSince = i.start;
      t.latest = Math.max(t.latest, i.start);
    } else {
      t.lastOutageMs = i.durationMs;
      t.lastOutageEnd = i.end;
      t.longestOutageMs = Math.max(t.longestOutageMs ?? 0, i.durationMs ?? 0);
      t.latest = Math.max(t.latest, i.end);
    }
  }
  for (const e of events) {
    if (e.t < since || !e.device || e.session === 'previous' || !DEVICE_TROUBLE.has(e.kind)) continue;
    const t = get(deviceKey(e.device));
    t.trouble.push(e);
    t.latest = Math.max(t.latest, e.t);
  }
  return out;
}

/** "1 outage, 1.5 s, 20 s ago" / "3 outages, longest 2.0 s, last 20 s ago" / "offline for 12 s". */
export function troubleSummary(t: DeviceTrouble, clock: number | null): string {
  const parts: string[] = [];
  const ago = (at: number | null) => (at === null || clock === null ? '' : `${formatAge((clock - at) * 1000)} ago`);
  if (t.offlineSince !== null) {
    parts.push(clock === null ? 'offline' : `offline for ${formatAge((clock - t.offlineSince) * 1000)}`);
    if (t.outages > 1) parts.push(`${t.outages - 1} earlier outage${t.outages > 2 ? 's' : ''}`);
  } else if (t.outages === 1) {
    parts.push('1 outage', formatAge(t.lastOutageMs), ago(t.lastOutageEnd));
  } else if (t.outages > 1) {
    parts.push(`${t.outages} outages`, `longest ${formatAge(t.longestOutageMs)}`, `last ${ago(t.lastOutageEnd)}`);
  }
  for (const kind of new Set(t.trouble.map((e) => e.kind))) {
    const n = t.trouble.filter((e) => e.kind === kind).length;
    parts.push(`${n} ${kind.replace(/_/g, ' ')}${n > 1 ? 's' : ''}`);
  }
  return parts.filter(Boolean).join(', ');
}

export type ProblemTone = 'crit' | 'warn';

export interface Problem {
  /** The alarm key (incidents and alarms), or `device:<key>` for device health. */
  id: string;
  severity: Severity;
  /** The condition holds now (red); cleared ones are amber until acknowledged. */
  active: boolean;
  tone: ProblemTone;
  bus: string;
  deviceKey: string | null;
  /** Who: the device's name, else "bus can_s0". */
  subject: string;
  /** One line, the worst first: "SPARK MAX 3 offline for 12 s", "... back after 1.5 s". */
  text: string;
  /** The server's message (full text for the banner). */
  message: string;
  context: string;
  /** Log time it started; and of the newest thing in it (acknowledgements compare). */
  since: number;
  latest: number;
  acknowledged: boolean;
}

export interface ProblemInput {
  events: readonly Event[];
  alarms: readonly Alarm[];
  devices: ReadonlyMap<string, Device>;
  /** Log time the current match started (-Infinity: since the server started). */
  since: number;
  /** Acknowledged problem ids -> log time of the acknowledgement. */
  acks: ReadonlyMap<string, number>;
  /** Log now of a bus (the server's clock), for "offline for 12 s". */
  clock: (bus: string) => number | null;
}

const RANK: Record<Severity, number> = { critical: 0, warning: 1, info: 2 };

/** Sort: active critical, active warning, then cleared; newest first inside each. */
export function problemOrder(a: Problem, b: Problem): number {
  const ra = (a.active ? 0 : 2) + (RANK[a.severity] ?? 2);
  const rb = (b.active ? 0 : 2) + (RANK[b.severity] ?? 2);
  return ra - rb || b.latest - a.latest || a.id.localeCompare(b.id);
}

/** Every problem: active alarms (critical, warning) and this match's cleared incidents. */
export function problems(p: ProblemInput): Problem[] {
  const active = new Map(p.alarms.filter((a) => a.severity !== 'info').map((a) => [a.key, a]));
  const inc = incidents(p.events, p.since);
  const out: Problem[] = [];
  const covered = new Set<string>();
  const acked = (id: string, latest: number) => (p.acks.get(id) ?? -Infinity) >= latest;
  for (const i of inc) {
    const alarm = active.get(i.id);
    const isActive = alarm !== undefined;
    covered.add(i.id);
    if (!isActive && i.end === null) {
      // no end event in the history, yet no alarm: it ended beyond what we hold
      continue;
    }
    const subject = refName(i.event.device, p.devices) ?? `bus ${i.bus}`;
    const clock = p.clock(i.bus);
    const latest = i.end ?? i.start;
    let text: string;
    if (isActive) {
      text = i.kind === 'device_offline' && clock !== null
        ? `${subject} offline for ${formatAge((clock - i.start) * 1000)}`
        : `${subject}: ${shortMessage(alarm.message)}`;
    } else {
      text = `${subject} back after ${formatAge(i.durationMs)}`;
    }
    out.push({
      id: i.id,
      severity: 'critical',
      active: isActive,
      tone: isActive ? 'crit' : 'warn',
      bus: i.bus,
      deviceKey: i.deviceKey,
      subject,
      text,
      message: isActive ? alarm.message : i.message,
      context: formatMatchContext(i.event.match),
      since: i.start,
      latest,
      acknowledged: acked(i.id, latest),
    });
  }
  for (const a of active.values()) {
    if (covered.has(a.key)) continue;
    const subject = refName(a.device, p.devices) ?? `bus ${a.bus}`;
    out.push({
      id: a.key,
      severity: a.severity,
      active: true,
      tone: a.severity === 'critical' ? 'crit' : 'warn',
      bus: a.bus,
      deviceKey: a.device ? deviceKey(a.device) : null,
      subject,
      text: `${subject}: ${shortMessage(a.message)}`,
      message: a.message,
      context: formatMatchContext(a.match),
      since: a.since,
      latest: a.since,
      acknowledged: acked(a.key, a.since),
    });
  }
  // device health events (faults, resets) this match: one problem per device
  for (const [key, t] of deviceTrouble(p.events, p.since, inc)) {
    if (t.trouble.length === 0) continue;
    const id = `device:${key}`;
    const last = t.trouble[t.trouble.length - 1]!;
    const subject = refName(last.device, p.devices) ?? key;
    out.push({
      id,
      severity: last.severity === 'critical' ? 'critical' : 'warning',
      active: false,
      tone: 'warn',
      bus: last.bus,
      deviceKey: key,
      subject,
      text: `${subject}: ${shortMessage(last.message)}`,
      message: last.message,
      context: formatMatchContext(last.match),
      since: t.trouble[0]!.t,
      latest: t.latest,
      acknowledged: acked(id, t.latest),
    });
  }
  return out.sort(problemOrder);
}

/** Problems a person still has to look at: those holding now and the unacknowledged. */
export function openProblems(all: readonly Problem[]): Problem[] {
  return all.filter((p) => p.active || !p.acknowledged);
}

/** The banner: critical problems nobody acknowledged (active red, cleared amber). */
export function bannerProblems(all: readonly Problem[]): Problem[] {
  return all.filter((p) => !p.acknowledged && p.severity === 'critical');
}

/** Devices with something this match (an outage, a fault, a reset), not acknowledged,
 * or offline / unanswered / missing now: the Devices view's "Problems". */
export function problemDevices(
  devices: Iterable<Device>,
  trouble: ReadonlyMap<string, DeviceTrouble>,
  acks: ReadonlyMap<string, number>,
): Set<string> {
  const out = new Set<string>();
  for (const d of devices) {
    if (d.status === 'offline' || d.status === 'missing' || d.status === 'unanswered') {
      out.add(d.key);
      continue;
    }
    const t = trouble.get(d.key);
    if (!t) continue;
    const ackT = Math.max(acks.get(`device_offline:${d.key}`) ?? -Infinity, acks.get(`device:${d.key}`) ?? -Infinity);
    if (t.latest > ackT) out.add(d.key);
  }
  return out;
}

/**
 * The server's message without what the screen already says around it: the match
 * context suffix (", Q42 teleop, T-45 s") is shown apart.
 */
export function shortMessage(message: string): string {
  return message.replace(/, (?:[A-Z]{1,2}\d+ )?(?:disabled|auto|autonomous|teleop|test)(?:, T-\d+ s)?$/, '');
}
