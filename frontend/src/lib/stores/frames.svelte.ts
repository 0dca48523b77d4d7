/**
 * The cansniffer rows of the current subscription. Same publish-per-frame scheme as
 * the telemetry store; pausing freezes what is shown (and its clock) while the rows
 * keep being reduced underneath, so resuming jumps straight to the live picture.
 */
import type { FrameRow, FramesMsg, Subscription } from '../protocol';
import { applyFrames, emptyFrames, pruneFrames, type FramesState } from '../reducers';
import { goneAfterS } from '../frames';

export interface FrameSubscriber {
  subscribe(sub: Subscription): void;
  unsubscribe(): void;
}

export class FramesStore {
  rows = $state.raw<ReadonlyMap<string, FrameRow>>(new Map());
  t = $state.raw<number | null>(null);
  receivedAt = $state.raw(0);
  paused = $state(false);
  subscribed = $state(false);
  subscription = $state.raw<Subscription | null>(null);

  private working: FramesState = emptyFrames();
  private workingReceivedAt = 0;
  private pausedAt: number | null = null;

  constructor(
    private readonly schedule: () => void,
    private readonly server: FrameSubscriber,
    private readonly clientNow: () => number = () => performance.now(),
  ) {}

  subscribe(sub: Subscription): void {
    const same =
      this.subscribed &&
      (this.subscription?.bus ?? null) === (sub.bus ?? null) &&
      (this.subscription?.device_key ?? null) === (sub.device_key ?? null);
    if (same) return;
    // Rows of the old subscription will not be updated any more: start clean.
    this.working = emptyFrames();
    this.subscription = sub;
    this.subscribed = true;
    this.server.subscribe(sub);
    this.schedule();
  }

  unsubscribe(): void {
    if (!this.subscribed) return;
    this.subscribed = false;
    this.subscription = null;
    this.server.unsubscribe();
  }

  ingest(msg: FramesMsg): void {
    if (!this.subscribed || !this.current(msg)) return;
    const missing = this.working.missingRows;
    this.working = applyFrames(this.working, msg);
    if (this.working.missingRows > missing && this.subscription) {
      // a patch without its row: ask for the whole view again (a fresh subscribe)
      this.server.subscribe(this.subscription);
    }
    this.workingReceivedAt = this.clientNow();
    this.schedule();
  }

  /** A message of this subscription, not one still in flight for the previous view. */
  private current(msg: FramesMsg): boolean {
    const sub = this.subscription;
    return (
      (msg.subscription?.bus ?? null) === (sub?.bus ?? null) &&
      (msg.subscription?.device_key ?? null) === (sub?.device_key ?? null)
    );
  }

  setPaused(paused: boolean): void {
    this.paused = paused;
    this.pausedAt = paused ? this.clientNow() : null;
    if (!paused) this.schedule();
  }

  /** Called once per animation frame by the app's batcher and by the view's tick. */
  publish(): void {
    if (this.paused) return;
    const now = this.logNow(this.clientNow(), true);
    if (now !== null) this.working = pruneFrames(this.working, now, goneAfterS);
    if (this.working.rows !== this.rows) this.rows = this.working.rows;
    if (this.working.t !== this.t) this.t = this.working.t;
    this.receivedAt = this.workingReceivedAt;
  }

  /** Log now for fading rows; frozen while paused. */
  logNow(clientNowMs: number, working = false): number | null {
    const t = working ? this.working.t : this.t;
    const at = working ? this.workingReceivedAt : this.receivedAt;
    if (t === null) return null;
    const ms = this.paused && this.pausedAt !== null ? this.pausedAt : clientNowMs;
    return t + Math.max(0, ms - at) / 1000;
  }
}
