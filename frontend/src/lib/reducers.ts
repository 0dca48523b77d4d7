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
  DeviceApi,
  DeviceApiPatch,
  DevicePatch,
  Event,
  FrameRow,
  FrameRowPatch,
  FramesMsg,
  HelloMsg,
  Match,
  SnapshotMsg,
  Source,
} from './protocol';
import { PROTOCOL_FIELDS } from './protocol-fields';
import { passStartOf } from './replay';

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
  /** Oldest first, at most MAX_EVENTS; kept across snapshots (see applySnapshot). */
  events: readonly Event[];
  /** Log time now of each bus, from the latest snapshot/delta (the server's clocks). */
  clocks: ReadonlyMap<string, number>;
  /** The server instance the state came from (hello.instance at the last snapshot). */
  instance: string | null;
  /**
   * Events the server sent while we were away that neither the held list nor the
   * snapshot's newest 200 hold: fetch them over REST (`/api/events?since=`).
   */
  eventGap: { afterSeq: number; afterT: number; beforeSeq: number } | null;
  /** A replay's current pass started at this log time (lib/replay passStartOf). */
  replayPassStart: number | null;
  /** Patch fields this dashboard does not know (a newer server), ignored; counted. */
  unknownPatchFields: number;
  /**
   * A patch had no base here (a device or api we do not hold): the state is wrong
   * until a snapshot, so the store asks for one. Cleared by the next snapshot.
   */
  needsResync: boolean;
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
    clocks: new Map(),
    instance: null,
    eventGap: null,
    replayPassStart: null,
    unknownPatchFields: 0,
    needsResync: false,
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

/** True for events the dashboard added itself (a reconnect) or kept from a previous
 * server run: the server never sends them again, so no snapshot may drop them. */
export function isLocalEvent(e: Event): boolean {
  return e.local === true || e.session === 'previous';
}

function clocksOf(clocks: Record<string, number> | undefined): ReadonlyMap<string, number> {
  return new Map(Object.entries(clocks ?? {}));
}

/**
 * Events after a (re)snapshot. The snapshot carries the newest 200; the history a page
 * already held is the user's, so it is never thrown away (a shrinking list hides what
 * happened): from the same server run, held events older than the snapshot's stay; from
 * a new run (another `instance`, the server restarted and counts seqs from 1 again) the
 * held events are kept as the previous run's, numbered below 0 so they sort first.
 */
export function snapshotEvents(
  held: readonly Event[],
  incoming: readonly Event[],
  restarted: boolean,
): { events: Event[]; gap: TelemetryState['eventGap'] } {
  const fresh = [...incoming].sort(byEventOrder);
  if (held.length === 0) return { events: fresh.slice(-MAX_EVENTS), gap: null };
  if (restarted) {
    const previous = held.map((e, i): Event => ({ ...e, seq: i - held.length, session: 'previous' }));
    return { events: previous.concat(fresh).slice(-MAX_EVENTS), gap: null };
  }
  const minSeq = fresh.length > 0 ? fresh[0]!.seq : Infinity;
  const kept = held.filter((e) => e.seq < minSeq || (isLocalEvent(e) && e.seq >= 0));
  const events = kept.concat(fresh).sort(byEventOrder).slice(-MAX_EVENTS);
  let gap: TelemetryState['eventGap'] = null;
  let lastHeld: Event | null = null;
  for (const e of held) if (!isLocalEvent(e) && (!lastHeld || e.seq > lastHeld.seq)) lastHeld = e;
  if (lastHeld && fresh.length > 0 && lastHeld.seq < minSeq - 1) {
    gap = { afterSeq: lastHeld.seq, afterT: lastHeld.t, beforeSeq: minSeq };
  }
  return { events, gap };
}

/**
 * A snapshot is the whole truth about the robot now: it replaces every collection,
 * except that the event history is merged (see snapshotEvents).
 */
export function applySnapshot(state: TelemetryState, msg: SnapshotMsg): TelemetryState {
  const instance = state.hello?.instance || null;
  const restarted = state.instance !== null && instance !== null && instance !== state.instance;
  const { events, gap } = snapshotEvents(state.events, msg.events ?? [], restarted);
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
    clocks: clocksOf(msg.clocks),
    instance: instance ?? state.instance,
    eventGap: gap,
    replayPassStart: passStartOf(msg.sources ?? [], msg.t),
    unknownPatchFields: state.unknownPatchFields,
    needsResync: false,
  };
}

/** Events fetched over REST to fill an eventGap: merged by seq, the gap closed. */
export function fillEventGap(state: TelemetryState, fetched: readonly Event[]): TelemetryState {
  const gap = state.eventGap;
  if (!gap) return state;
  const have = new Set(state.events.map((e) => e.seq));
  const missing = fetched.filter((e) => e.seq > gap.afterSeq && e.seq < gap.beforeSeq && !have.has(e.seq));
  if (missing.length === 0) return { ...state, eventGap: null };
  const events = state.events.concat(missing).sort(byEventOrder).slice(-MAX_EVENTS);
  return { ...state, events, eventGap: null };
}

/**
 * An event of the dashboard's own (a reconnect), placed after everything held: its
 * seq sits half-way to the next server seq so it sorts there and never collides.
 */
export function addLocalEvent(
  state: TelemetryState,
  e: Pick<Event, 't' | 'bus' | 'kind' | 'severity' | 'message' | 'device' | 'match'> & Record<string, unknown>,
): TelemetryState {
  const last = state.events.length > 0 ? state.events[state.events.length - 1]!.seq : 0;
  // half-way to the next integer: after a local x.5 comes x.75, then x.875 ...
  const seq = last + (Math.floor(last) + 1 - last) / 2;
  const event: Event = { ...e, seq, local: true };
  return { ...state, events: state.events.concat(event).slice(-MAX_EVENTS) };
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

// ---- device patches ------------------------------------------------------------------

const DEVICE_FIELDS: ReadonlySet<string> = new Set(PROTOCOL_FIELDS.Device);
/** What a new api must come with (its first broadcast); later fields may be absent
 * from an older server, so they do not count as a lost base. */
const API_FIELDS: readonly (keyof DeviceApi)[] = [
  'api_id', 'api_class', 'api_index', 'direction', 'evidence', 'frames', 'period_ms', 'rate_hz',
  'last_data', 'last_t', 'arbitration_id', 'signals', 'units', 'expected_period_ms', 'load_share',
]; // prettier-ignore
const API_FIELD_SET: ReadonlySet<string> = new Set(PROTOCOL_FIELDS.DeviceApi);

/** What merging one patch found besides the new value. */
export interface PatchResult<T> {
  value: T;
  /** Fields this dashboard does not know: ignored (a newer server's additions). */
  unknown: number;
  /** The patch needed a base it did not get (an incomplete new api). */
  missingBase: boolean;
}

/** Name-by-name merge of `signals`/`units`: a null value removes the name. */
export function mergeNamed<V>(
  current: Readonly<Record<string, V>>,
  patch: Readonly<Record<string, V | null>>,
): Record<string, V> {
  const next: Record<string, V> = { ...current };
  for (const [name, value] of Object.entries(patch)) {
    if (value === null) delete next[name];
    else next[name] = value;
  }
  return next;
}

/** One api patch over the api it names (or, for a new api, over nothing). */
export function applyApiPatch(current: DeviceApi | undefined, patch: DeviceApiPatch): PatchResult<DeviceApi> {
  let unknown = 0;
  const next: Record<string, unknown> = current ? { ...current } : {};
  for (const [field, value] of Object.entries(patch)) {
    if (!API_FIELD_SET.has(field)) unknown += 1;
    else if (field === 'signals' || field === 'units') {
      const held = (current?.[field] ?? {}) as Record<string, unknown>;
      next[field] = mergeNamed(held, value as Record<string, unknown>);
    } else next[field] = value;
  }
  // a new api comes whole; one missing a field means we lost its first broadcast
  const missingBase = !current && API_FIELDS.some((f) => !(f in next));
  return { value: next as unknown as DeviceApi, unknown, missingBase };
}

/**
 * A device patch over the device as held: changed top-level fields replaced, `apis`
 * merged by `api_id` (new ones added, kept sorted by api_id like the server's list).
 */
export function applyDevicePatch(current: Device, patch: DevicePatch): PatchResult<Device> {
  let unknown = 0;
  let missingBase = false;
  const next: Record<string, unknown> = { ...current };
  for (const [field, value] of Object.entries(patch)) {
    if (!DEVICE_FIELDS.has(field)) {
      unknown += 1;
      continue;
    }
    if (field !== 'apis') {
      next[field] = value;
      continue;
    }
    const byId = new Map(current.apis.map((a) => [a.api_id, a]));
    for (const apiPatch of value as DeviceApiPatch[]) {
      const r = applyApiPatch(byId.get(apiPatch.api_id), apiPatch);
      unknown += r.unknown;
      missingBase ||= r.missingBase;
      byId.set(apiPatch.api_id, r.value);
    }
    next.apis = [...byId.values()].sort((a, b) => a.api_id - b.api_id);
  }
  return { value: next as unknown as Device, unknown, missingBase };
}

function patchDevices(
  state: TelemetryState,
  full: readonly Device[] | undefined,
  patches: readonly DevicePatch[] | undefined,
): { devices: ReadonlyMap<string, Device>; unknown: number; missingBase: boolean } {
  const replaced = replaceBy(state.devices, full, (d) => d.key);
  if (!patches || patches.length === 0) return { devices: replaced, unknown: 0, missingBase: false };
  const next = replaced === state.devices ? new Map(replaced) : (replaced as Map<string, Device>);
  let unknown = 0;
  let missingBase = false;
  for (const patch of patches) {
    const held = next.get(patch.key);
    if (!held) {
      missingBase = true; // every patched device was broadcast before: we lost that
      continue;
    }
    const r = applyDevicePatch(held, patch);
    next.set(patch.key, r.value);
    unknown += r.unknown;
    missingBase ||= r.missingBase;
  }
  return { devices: next, unknown, missingBase };
}

/**
 * Merge a delta: devices replaced by `key` (full entries) or patched (device_patches),
 * buses by `name`, match by `bus`; sources and alarms wholesale when present; events
 * merged by seq (see mergeEvents).
 */
export function applyDelta(state: TelemetryState, msg: DeltaMsg): TelemetryState {
  const events = mergeEvents(state.events, msg.events ?? []);
  const patched = patchDevices(state, msg.devices, msg.device_patches);
  return {
    hello: state.hello,
    seq: msg.seq,
    t: msg.t ?? state.t,
    // Complete when present (a removed source must go), absent when unchanged.
    sources: msg.sources ?? state.sources,
    buses: replaceBy(state.buses, msg.buses, (b) => b.name),
    devices: patched.devices,
    match: replaceBy(state.match, msg.match, (m) => m.bus),
    alarms: msg.alarms ?? state.alarms,
    events,
    clocks: msg.clocks ? clocksOf(msg.clocks) : state.clocks,
    instance: state.instance,
    eventGap: state.eventGap,
    replayPassStart: msg.sources ? passStartOf(msg.sources, msg.t ?? state.t) : state.replayPassStart,
    unknownPatchFields: state.unknownPatchFields + patched.unknown,
    needsResync: state.needsResync || patched.missingBase,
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
  /** By frameKey(); the message carries only changed rows, held ones as patches. */
  rows: ReadonlyMap<string, FrameRow>;
  /**
   * Rows pruned from view (silent ids) kept as the base of the server's next patch:
   * the server does not know we hid them. A patch revives the row.
   */
  gone: ReadonlyMap<string, FrameRow>;
  /** Patch rows that had no base here (should not happen): the store resubscribes. */
  missingRows: number;
}

export function emptyFrames(): FramesState {
  return { t: null, rows: new Map(), gone: new Map(), missingRows: 0 };
}

export function frameKey(row: Pick<FrameRow, 'bus' | 'id' | 'extended'>): string {
  return `${row.bus}|${row.extended ? 'x' : 's'}${row.id}`;
}

const FRAME_ROW_FIELDS: readonly (keyof FrameRow)[] = [
  'bus', 'id', 'extended', 'dlc', 'data', 'changed', 'period_ms', 'count', 'last_t', 'error', 'fd',
]; // prettier-ignore

/** Rows merged by frameKey: a held (or hidden) row takes the patch's fields; a new row
 * must come whole, else it is dropped and counted in `missingRows`. */
export function applyFrames(state: FramesState, msg: FramesMsg): FramesState {
  const t = msg.t ?? state.t;
  if (!msg.rows || msg.rows.length === 0) return { ...state, t };
  const rows = new Map(state.rows);
  let gone: Map<string, FrameRow> | null = null;
  let missingRows = state.missingRows;
  for (const row of msg.rows as readonly FrameRowPatch[]) {
    const k = frameKey(row);
    const held = rows.get(k) ?? state.gone.get(k);
    if (held) {
      rows.set(k, { ...held, ...row });
      if (state.gone.has(k)) (gone ??= new Map(state.gone)).delete(k);
    } else if (FRAME_ROW_FIELDS.every((f) => f in row)) {
      rows.set(k, row as FrameRow);
    } else {
      missingRows += 1;
    }
  }
  return { t, rows, gone: gone ?? state.gone, missingRows };
}

/** Hide rows silent for longer than `goneAfterS(row)` of log time (ids that went away);
 * they stay in `gone` as the base of a later patch. */
export function pruneFrames(
  state: FramesState,
  logNow: number,
  goneAfterS: (row: FrameRow) => number,
): FramesState {
  let next: Map<string, FrameRow> | null = null;
  let gone: Map<string, FrameRow> | null = null;
  for (const [k, row] of state.rows) {
    if (logNow - row.last_t > goneAfterS(row)) {
      next ??= new Map(state.rows);
      next.delete(k);
      (gone ??= new Map(state.gone)).set(k, row);
    }
  }
  return next ? { ...state, rows: next, gone: gone ?? state.gone } : state;
}
