/**
 * Robot state from snapshot/delta messages. Messages are reduced immediately into a
 * plain working state (cheap, and never lost in a hidden tab); `publish()` copies the
 * collections that changed into `$state.raw` fields once per animation frame, so
 * Svelte re-renders at most once per frame and only what references a new value.
 */
import type { Alarm, Bus, DeltaMsg, Device, Event, HelloMsg, Match, SnapshotMsg, Source } from '../protocol';
import { countCritical } from '../alarms';
import {
  addLocalEvent,
  applyDelta,
  applyHello,
  applySnapshot,
  emptyTelemetry,
  fillEventGap,
  type TelemetryState,
} from '../reducers';
import { reconnectMessage } from '../staleness';

export class TelemetryStore {
  hello = $state.raw<HelloMsg | null>(null);
  /** Log now (s) of the last snapshot/delta, and the client time (ms) it arrived. */
  t = $state.raw<number | null>(null);
  receivedAt = $state.raw(0);
  sources = $state.raw<readonly Source[]>([]);
  buses = $state.raw<ReadonlyMap<string, Bus>>(new Map());
  devices = $state.raw<ReadonlyMap<string, Device>>(new Map());
  match = $state.raw<ReadonlyMap<string, Match>>(new Map());
  alarms = $state.raw<readonly Alarm[]>([]);
  events = $state.raw<readonly Event[]>([]);
  /** Log time now of each bus (the server's clocks, every tick). */
  clocks = $state.raw<ReadonlyMap<string, number>>(new Map());
  /** Browser wall clock (ms) when the last snapshot/delta arrived: "data from 14:00:18". */
  receivedWall = $state.raw(0);
  /** The server run the data is from (hello.instance). */
  instance = $state.raw<string | null>(null);
  /** A replay's current pass started at this log time (null: not a replay). */
  replayPassStart = $state.raw<number | null>(null);
  /** True once a snapshot arrived (before that "no devices" would be a lie). */
  ready = $state(false);

  criticalCount = $derived(countCritical(this.alarms));

  private working: TelemetryState = emptyTelemetry();
  private workingReceivedAt = 0;
  private workingReceivedWall = 0;
  /** Set when the connection dropped after data came: the next snapshot is a reconnect. */
  private lostAt: number | null = null;
  /** Asks for the events a reconnect's snapshot does not cover (REST `since`). */
  onEventGap: ((afterT: number) => void) | null = null;

  constructor(
    private readonly schedule: () => void,
    private readonly clientNow: () => number = () => performance.now(),
    /** Asks the server for a snapshot (a device patch had no base here). */
    private readonly resync: () => void = () => {},
    private readonly wallNow: () => number = () => Date.now(),
  ) {}

  /** The connection is down (or silent): remember since when, for the reconnect event. */
  markDisconnected(): void {
    if (this.working.seq !== null && this.lostAt === null) this.lostAt = this.workingReceivedAt;
  }

  /** Patch fields ignored because this dashboard does not know them (a newer server). */
  get unknownPatchFields(): number {
    return this.working.unknownPatchFields;
  }

  ingest(msg: HelloMsg | SnapshotMsg | DeltaMsg): void {
    switch (msg.type) {
      case 'hello':
        this.working = applyHello(this.working, msg);
        break;
      case 'snapshot': {
        const heldInstance = this.working.instance;
        const hadData = this.working.seq !== null;
        this.working = applySnapshot(this.working, msg);
        const now = this.clientNow();
        if (hadData && this.lostAt !== null) {
          const restarted = heldInstance !== null && this.working.instance !== heldInstance;
          const downMs = Math.max(0, now - this.lostAt);
          this.working = addLocalEvent(this.working, {
            t: msg.t ?? this.working.t ?? 0,
            bus: '',
            kind: 'reconnected',
            severity: restarted ? 'warning' : 'info',
            message: reconnectMessage(restarted, downMs),
            device: null,
            match: null,
            restarted,
            down_ms: Math.round(downMs),
          });
        }
        this.lostAt = null;
        this.workingReceivedAt = now;
        this.workingReceivedWall = this.wallNow();
        if (this.working.eventGap) this.onEventGap?.(this.working.eventGap.afterT);
        break;
      }
      case 'delta': {
        const before = this.working;
        this.working = applyDelta(before, msg);
        this.workingReceivedAt = this.clientNow();
        this.workingReceivedWall = this.wallNow();
        if (this.working.unknownPatchFields > before.unknownPatchFields && before.unknownPatchFields === 0) {
          console.warn('canwatch: ignoring device patch fields this dashboard does not know (newer server?)');
        }
        // once per loss: the snapshot that answers clears the flag
        if (this.working.needsResync && !before.needsResync) this.resync();
        break;
      }
    }
    this.schedule();
  }

  /** Copy changed collections to the reactive fields; returns what changed. */
  publish(): { buses: boolean; alarms: boolean } {
    const w = this.working;
    const changed = { buses: w.buses !== this.buses, alarms: w.alarms !== this.alarms };
    if (w.hello !== this.hello) this.hello = w.hello;
    if (w.t !== this.t) this.t = w.t;
    this.receivedAt = this.workingReceivedAt;
    this.receivedWall = this.workingReceivedWall;
    if (w.clocks !== this.clocks) this.clocks = w.clocks;
    if (w.instance !== this.instance) this.instance = w.instance;
    if (w.replayPassStart !== this.replayPassStart) this.replayPassStart = w.replayPassStart;
    if (w.sources !== this.sources) this.sources = w.sources;
    if (changed.buses) this.buses = w.buses;
    if (w.devices !== this.devices) this.devices = w.devices;
    if (w.match !== this.match) this.match = w.match;
    if (changed.alarms) this.alarms = w.alarms;
    if (w.events !== this.events) this.events = w.events;
    if (w.seq !== null) this.ready = true;
    return changed;
  }

  /** Fill the history a reconnect's snapshot did not cover (REST `/api/events?since=`). */
  backfill(events: readonly Event[]): void {
    this.working = fillEventGap(this.working, events);
    this.schedule();
  }

  /** Log now of one bus: the server's clock of that bus (else the message's `t`). */
  busNow(bus: string): number | null {
    return this.clocks.get(bus) ?? this.t;
  }

  /** Estimated log now: the last message's `t` plus client time since it arrived. */
  logNow(clientNowMs: number): number | null {
    if (this.t === null) return null;
    return this.t + Math.max(0, clientNowMs - this.receivedAt) / 1000;
  }
}
