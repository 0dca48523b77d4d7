/**
 * Pure state transitions from server messages. No Svelte, no I/O: every function
 * returns a NEW state and never mutates its input, so a store can hand the result to
 * `$state.raw` and Svelte sees a changed reference exactly where something changed
 * (an untouched collection keeps its identity and its views skip the update).
 */
import type {
  Alarm,
  Bus,
  DeltaMsg,
  Device,
  Event,
  FrameRow,
  FramesMsg,
  HelloMsg,
  Match,
  SnapshotMsg,
  Source,
} from './protocol';

/** Events kept in the browser (the snapshot brings 200, deltas append). */
export const MAX_EVENTS = 500;

export interface TelemetryState {
  hello: HelloMsg | null;
  /** seq of the last snapshot/delta applied; null before the first snapshot. */
  seq: number | null;
  /** Log now (s) of the last snapshot/delta. */
  t: number | null;
  sources: readonly Source[];
  buses: ReadonlyMap<string, Bus>;
  devices: ReadonlyMap<string, Device>;
  /** Latest heartbeat per bus. */
  match: ReadonlyMap<string, Match>;
  alarms: readonly Alarm[];
  /** Oldest first, at most MAX_EVENTS. */
  events: readonly Event[];
}

export function emptyTelemetry(): TelemetryState {
  return {
    hello: null,
    seq: null,
    t: null,
    sources: [],
    buses: new Map(),
    devices: new Map(),
    match: new Map(),
    alarms: [],
    events: [],
  };
}

function indexBy<T>(items: readonly T[], key: (item: T) => string): Map<string, T> {
  const m = new Map<string, T>();
  for (const item of items) m.set(key(item), item);
  return m;
}

function replaceBy<T>(
  current: ReadonlyMap<string, T>,
  changed: readonly T[] | undefined,
  key: (item: T) => string,
): ReadonlyMap<string, T> {
  if (!changed || changed.length === 0) return current; // keep identity: nothing to redraw
  const next = new Map(current);
  for (const item of changed) next.set(key(item), item);
  return next;
}

const byEventOrder = (a: Event, b: Event): number => a.seq - b.seq || a.t - b.t;

export function applyHello(state: TelemetryState, msg: HelloMsg): TelemetryState {
  return { ...state, hello: msg };
}

/** A snapshot is the whole truth: it replaces everything (events included). */
export function applySnapshot(state: TelemetryState, msg: SnapshotMsg): TelemetryState {
  const events = [...(msg.events ?? [])].sort(byEventOrder).slice(-MAX_EVENTS);
  return {
    hello: state.hello,
    seq: msg.seq,
    t: msg.t,
    sources: msg.sources ?? [],
    buses: indexBy(msg.buses ?? [], (b) => b.name),
    devices: indexBy(msg.devices ?? [], (d) => d.key),
    match: indexBy(msg.match ?? [], (m) => m.bus),
    alarms: msg.alarms ?? [],
    events,
  };
}

/**
 * Add a delta's events: new seqs are appended (newest MAX_EVENTS kept); a seq already
 * held replaces the old copy, because the server re-sends a folded event (repeats
 * within 1 s counted on the first one) with the same seq and a bigger `count`.
 */
export function mergeEvents(current: readonly Event[], incoming: readonly Event[]): readonly Event[] {
  if (incoming.length === 0) return current;
  const lastSeq = current.length > 0 ? current[current.length - 1]!.seq : -Infinity;
  let replaced: Event[] | null = null;
  const fresh: Event[] = [];
  for (const e of incoming) {
    if (e.seq > lastSeq) {
      fresh.push(e);
      continue;
    }
    // Folded events are recent: search from the end.
    const target = replaced ?? current;
    for (let i = target.length - 1; i >= 0; i--) {
      const held = target[i]!;
      if (held.seq === e.seq) {
        replaced ??= [...current];
        replaced[i] = e;
        break;
      }
      if (held.seq < e.seq) break; // older than everything we hold from here on
    }
  }
  if (fresh.length === 0) return replaced ?? current;
  // A fresh seq may repeat inside one message (folded twice): keep the last copy.
  const bySeq = new Map<number, Event>();
  for (const e of fresh) bySeq.set(e.seq, e);
  const merged = (replaced ?? current).concat([...bySeq.values()].sort(byEventOrder));
  return merged.length > MAX_EVENTS ? merged.slice(-MAX_EVENTS) : merged;
}

/**
 * Merge a delta: devices replaced by `key`, buses by `name`, match by `bus`; sources
 * and alarms wholesale when present; events merged by seq (see mergeEvents).
 */
export function applyDelta(state: TelemetryState, msg: DeltaMsg): TelemetryState {
  const events = mergeEvents(state.events, msg.events ?? []);
  return {
    hello: state.hello,
    seq: msg.seq,
    t: msg.t ?? state.t,
    // Complete when present (a removed source must go), absent when unchanged.
    sources: msg.sources ?? state.sources,
    buses: replaceBy(state.buses, msg.buses, (b) => b.name),
    devices: replaceBy(state.devices, msg.devices, (d) => d.key),
    match: replaceBy(state.match, msg.match, (m) => m.bus),
    alarms: msg.alarms ?? state.alarms,
    events,
  };
}

/**
 * True when `seq` does not follow `lastSeq` for a delta. The protocol numbers every
 * snapshot/delta sent to this client one by one; after a gap the client's state is
 * missing changes it can never get back, so it must ask for a snapshot. A snapshot
 * itself never causes a gap: it restarts the count.
 */
export function isSeqGap(lastSeq: number | null, msg: { type: string; seq: number }): boolean {
  if (msg.type !== 'delta') return false;
  if (lastSeq === null) return true; // a delta before any snapshot has no base
  return msg.seq !== lastSeq + 1;
}

// ---- frames (cansniffer view) -----------------------------------------------------

export interface FramesState {
  t: number | null;
  /** By frameKey(); the message carries only changed rows. */
  rows: ReadonlyMap<string, FrameRow>;
}

export function emptyFrames(): FramesState {
  return { t: null, rows: new Map() };
}

export function frameKey(row: Pick<FrameRow, 'bus' | 'id' | 'extended'>): string {
  return `${row.bus}|${row.extended ? 'x' : 's'}${row.id}`;
}

export function applyFrames(state: FramesState, msg: FramesMsg): FramesState {
  return { t: msg.t ?? state.t, rows: replaceBy(state.rows, msg.rows, frameKey) };
}

/** Drop rows silent for longer than `goneAfterS(row)` of log time (ids that went away). */
export function pruneFrames(
  state: FramesState,
  logNow: number,
  goneAfterS: (row: FrameRow) => number,
): FramesState {
  let next: Map<string, FrameRow> | null = null;
  for (const [k, row] of state.rows) {
    if (logNow - row.last_t > goneAfterS(row)) {
      next ??= new Map(state.rows);
      next.delete(k);
    }
  }
  return next ? { ...state, rows: next } : state;
}
