/**
 * Robot state from snapshot/delta messages. Messages are reduced immediately into a
 * plain working state (cheap, and never lost in a hidden tab); `publish()` copies the
 * collections that changed into `$state.raw` fields once per animation frame, so
 * Svelte re-renders at most once per frame and only what references a new value.
 */
import type { Alarm, Bus, DeltaMsg, Device, Event, HelloMsg, Match, SnapshotMsg, Source } from '../protocol';
import { countCritical } from '../alarms';
import { applyDelta, applyHello, applySnapshot, emptyTelemetry, type TelemetryState } from '../reducers';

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
  /** True once a snapshot arrived (before that "no devices" would be a lie). */
  ready = $state(false);

  criticalCount = $derived(countCritical(this.alarms));

  private working: TelemetryState = emptyTelemetry();
  private workingReceivedAt = 0;

  constructor(
    private readonly schedule: () => void,
    private readonly clientNow: () => number = () => performance.now(),
    /** Asks the server for a snapshot (a device patch had no base here). */
    private readonly resync: () => void = () => {},
  ) {}

  /** Patch fields ignored because this dashboard does not know them (a newer server). */
  get unknownPatchFields(): number {
    return this.working.unknownPatchFields;
  }

  ingest(msg: HelloMsg | SnapshotMsg | DeltaMsg): void {
    switch (msg.type) {
      case 'hello':
        this.working = applyHello(this.working, msg);
        break;
      case 'snapshot':
        this.working = applySnapshot(this.working, msg);
        this.workingReceivedAt = this.clientNow();
        break;
      case 'delta': {
        const before = this.working;
        this.working = applyDelta(before, msg);
        this.workingReceivedAt = this.clientNow();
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
    if (w.sources !== this.sources) this.sources = w.sources;
    if (changed.buses) this.buses = w.buses;
    if (w.devices !== this.devices) this.devices = w.devices;
    if (w.match !== this.match) this.match = w.match;
    if (changed.alarms) this.alarms = w.alarms;
    if (w.events !== this.events) this.events = w.events;
    if (w.seq !== null) this.ready = true;
    return changed;
  }

  /** Estimated log now: the last message's `t` plus client time since it arrived. */
  logNow(clientNowMs: number): number | null {
    if (this.t === null) return null;
    return this.t + Math.max(0, clientNowMs - this.receivedAt) / 1000;
  }
}
