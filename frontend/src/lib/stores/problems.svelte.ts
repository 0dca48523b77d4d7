/**
 * Problems this match (lib/problems.ts) and who has looked at them. An acknowledgement
 * is the log time up to which a problem was seen: something newer about it (another
 * outage) brings it back. Acknowledgements are kept in localStorage per server run
 * (`instance`), so a reload does not raise them again and a restarted server, whose
 * log times start over, does not inherit them. The match's start is where "this
 * match" begins: the log time the freshest heartbeat's match changed (on a page opened
 * mid-match: the first event of that match the history holds).
 */
import type { Match } from '../protocol';
import {
  bannerProblems,
  deviceTrouble,
  openProblems,
  problemDevices,
  problems,
  type DeviceTrouble,
  type Problem,
} from '../problems';
import type { TelemetryStore } from './telemetry.svelte';

export const ACKS_KEY = 'canwatch.acks';

function storage(): Storage | null {
  try {
    return typeof localStorage === 'undefined' ? null : localStorage;
  } catch {
    return null;
  }
}

function matchIdOf(m: Pick<Match, 'tournament_type' | 'match_number' | 'replay_number'>): string {
  return `${m.tournament_type}/${m.match_number}/${m.replay_number}`;
}

export class ProblemsStore {
  /** Problem id -> log time acknowledged up to. */
  acks = $state.raw<ReadonlyMap<string, number>>(new Map());
  /** Log time the current match started; -Infinity: everything since the server started. */
  matchStart = $state.raw(-Infinity);

  private matchId: string | null = null;
  private instance: string | null = null;
  private readonly seenActive = new Set<string>();

  /** Every problem, in problemOrder. */
  all = $derived.by((): Problem[] =>
    problems({
      events: this.telemetry.events,
      alarms: this.telemetry.alarms,
      devices: this.telemetry.devices,
      since: this.matchStart,
      acks: this.acks,
      clock: (bus) => this.telemetry.busNow(bus),
    }),
  );
  /** Active, or cleared and not acknowledged: what the verdict counts. */
  open = $derived.by(() => openProblems(this.all));
  /** Critical and not acknowledged: the banner. */
  banner = $derived.by(() => bannerProblems(this.all));
  /** Per device: outages, faults and resets this match. */
  trouble = $derived.by((): Map<string, DeviceTrouble> => deviceTrouble(this.telemetry.events, this.matchStart));
  /** Device keys the Devices view counts as "Problems". */
  devices = $derived.by(() => problemDevices(this.telemetry.devices.values(), this.trouble, this.acks));

  constructor(
    private readonly telemetry: TelemetryStore,
    private readonly onRaised: (ids: string[]) => void = () => {},
  ) {}

  /** The server run changed (or became known): its acknowledgements, if any were kept. */
  setInstance(instance: string | null): void {
    if (instance === this.instance) return;
    this.instance = instance;
    this.matchId = null;
    this.matchStart = -Infinity;
    this.seenActive.clear();
    let acks = new Map<string, number>();
    try {
      const raw = storage()?.getItem(ACKS_KEY);
      const kept = raw ? (JSON.parse(raw) as { instance?: string; acks?: [string, number][] }) : null;
      if (kept && kept.instance === instance && Array.isArray(kept.acks)) acks = new Map(kept.acks);
    } catch {
      // unreadable: start without
    }
    this.acks = acks;
  }

  /** Follow the freshest heartbeat's match: a new match starts "this match" afresh. */
  observeMatch(m: Match | null): void {
    if (!m) return;
    const id = matchIdOf(m);
    if (id === this.matchId) return;
    const first = this.matchId === null;
    this.matchId = id;
    if (first) {
      // a page opened mid-match: the match began at its first event we hold (or before)
      const events = this.telemetry.events;
      const inMatch = events.find(
        (e) =>
          e.match &&
          e.match.match_number === m.match_number &&
          e.match.tournament_type === m.tournament_type &&
          e.session !== 'previous',
      );
      const other = events.some(
        (e) => e.match && (e.match.match_number !== m.match_number || e.match.tournament_type !== m.tournament_type),
      );
      this.matchStart = other && inMatch ? inMatch.t : -Infinity;
    } else {
      this.matchStart = m.t;
    }
  }

  /** After each publish: which critical problems just became active (for the beep). */
  observe(): void {
    const raised: string[] = [];
    const now = new Set<string>();
    for (const p of this.all) {
      if (!p.active || p.severity !== 'critical') continue;
      now.add(p.id);
      if (!this.seenActive.has(p.id) && !p.acknowledged) raised.push(p.id);
    }
    this.seenActive.clear();
    for (const id of now) this.seenActive.add(id);
    if (raised.length > 0) this.onRaised(raised);
  }

  acknowledge(ids: readonly string[]): void {
    if (ids.length === 0) return;
    const next = new Map(this.acks);
    for (const id of ids) {
      const p = this.all.find((x) => x.id === id);
      const at = p ? p.latest : (this.telemetry.t ?? 0);
      next.set(id, Math.max(next.get(id) ?? -Infinity, at));
    }
    this.acks = next;
    this.save();
  }

  /** A device's row: every problem about it (its outages, its faults). */
  acknowledgeDevice(key: string): void {
    const ids = this.all.filter((p) => p.deviceKey === key).map((p) => p.id);
    const t = this.trouble.get(key);
    const next = new Map(this.acks);
    for (const id of [...ids, `device_offline:${key}`, `device:${key}`]) {
      const p = this.all.find((x) => x.id === id);
      next.set(id, Math.max(next.get(id) ?? -Infinity, p?.latest ?? t?.latest ?? -Infinity));
    }
    this.acks = next;
    this.save();
  }

  acknowledgeAll(): void {
    this.acknowledge(this.banner.map((p) => p.id).concat(this.open.filter((p) => !p.active).map((p) => p.id)));
  }

  private save(): void {
    if (this.instance === null) return;
    try {
      storage()?.setItem(ACKS_KEY, JSON.stringify({ instance: this.instance, acks: [...this.acks] }));
    } catch {
      // full or disabled: kept for this page only
    }
  }
}
