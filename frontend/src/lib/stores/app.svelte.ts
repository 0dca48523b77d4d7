/**
 * One object holding every store plus the WebSocket client, created once by main.ts
 * and handed to views through Svelte context (tests build their own with a fake
 * message feed and pass it the same way). Components never see it: views read it and
 * pass props down.
 */
import { getContext, setContext } from 'svelte';
import type { Event, ServerMessage } from '../protocol';
import { createBatcher, type Batcher } from '../batch';
import { loadBusHistory } from '../bus-history';
import { formatLogTime } from '../format';
import { freshestMatch } from '../match';
import { formatReplayTime, replayOf } from '../replay';
import { staleness, type Staleness } from '../staleness';
import { beep } from '../sound';
import { WsClient, type WebSocketFactory } from '../ws-client';
import { BusHistoryStore } from './bus-history.svelte';
import { Clock } from './clock.svelte';
import { ConnectionStore } from './connection.svelte';
import { FramesStore } from './frames.svelte';
import { ProblemsStore } from './problems.svelte';
import { RecordingStore } from './recording.svelte';
import { TelemetryStore } from './telemetry.svelte';
import { UiStore } from './ui.svelte';

export interface AppOptions {
  url?: string;
  createSocket?: WebSocketFactory;
  clientNow?: () => number;
  /** Tests flush by hand. */
  batcher?: (flush: () => void) => Batcher;
  /** Browser wall clock (ms since epoch): only for "showing data from 14:00:18". */
  wallNow?: () => number;
  /** REST (event backfill, load history, recordings); tests pass a fake. */
  fetch?: (input: string, init?: RequestInit) => Promise<Response>;
}

export class App {
  readonly clock: Clock;
  readonly telemetry: TelemetryStore;
  readonly frames: FramesStore;
  readonly history = new BusHistoryStore();
  readonly problems: ProblemsStore;
  readonly recording: RecordingStore;
  readonly ui = new UiStore();
  readonly connection = new ConnectionStore();
  readonly client: WsClient;
  private readonly batcher: Batcher;
  private beepTimer: ReturnType<typeof setInterval> | null = null;

  constructor(opts: AppOptions = {}) {
    const clientNow = opts.clientNow ?? (() => performance.now());
    this.clock = new Clock(100, clientNow);
    this.batcher = (opts.batcher ?? ((f) => createBatcher(f)))(() => this.flush());
    const schedule = () => this.batcher.schedule();
    this.client = new WsClient({
      ...(opts.url ? { url: opts.url } : {}),
      ...(opts.createSocket ? { createSocket: opts.createSocket } : {}),
      onMessage: (msg) => this.handleMessage(msg),
      onState: (info) => {
        if (info.state !== 'open') this.telemetry.markDisconnected();
        this.connection.info = info;
      },
    });
    const fetchFn = opts.fetch ?? ((u: string, i?: RequestInit) => fetch(u, i));
    this.fetchFn = fetchFn;
    this.telemetry = new TelemetryStore(schedule, clientNow, () => this.client.resync(), opts.wallNow);
    this.telemetry.onEventGap = (afterT) => void this.backfillEvents(afterT);
    this.frames = new FramesStore(
      schedule,
      { subscribe: (s) => this.client.subscribe(s), unsubscribe: () => this.client.unsubscribe() },
      clientNow,
    );
    this.problems = new ProblemsStore(this.telemetry, () => {
      if (this.ui.soundOn) beep();
    });
    this.recording = new RecordingStore(fetchFn);
  }

  /** Is the screen live? (lib/staleness: socket down, or no delta for 2 s). */
  readonly live: Staleness = $derived.by(() =>
    staleness({
      connection: this.connection.info.state,
      ready: this.telemetry.ready,
      receivedAtMs: this.telemetry.receivedAt,
      receivedWallMs: this.telemetry.receivedWall,
      nowMs: this.clock.now,
    }),
  );

  /**
   * How a log time reads everywhere: the time of day of the log's clock, or, in a
   * replay, the position in the log ("1:23.4, loop 2"; lib/replay).
   */
  readonly logTime: (t: number) => string = $derived.by(() => {
    const r = replayOf(this.telemetry.sources);
    const passStart = this.telemetry.replayPassStart;
    if (!r || passStart === null) return formatLogTime;
    return (t: number) => formatReplayTime(t, passStart, r.details);
  });

  private readonly fetchFn: (input: string, init?: RequestInit) => Promise<Response>;
  private historyFor: string | null = null;

  /** Events a reconnect's snapshot does not cover: from REST, merged by seq. */
  private async backfillEvents(afterT: number): Promise<void> {
    try {
      const r = await this.fetchFn(`/api/events?since=${afterT - 1e-6}&limit=10000`, {
        headers: { Accept: 'application/json' },
      });
      if (r.ok) this.telemetry.backfill((await r.json()) as Event[]);
    } catch {
      // the snapshot's newest 200 are shown; the rest stays on the server (REST)
    }
  }

  /** The server's last 10 minutes of load per bus, once per server run (and reconnect). */
  private async seedHistory(): Promise<void> {
    try {
      this.history.seed(await loadBusHistory(this.fetchFn));
    } catch {
      // the chart fills from the deltas instead
    }
  }

  handleMessage(msg: ServerMessage): void {
    switch (msg.type) {
      case 'hello':
      case 'snapshot':
        this.telemetry.ingest(msg);
        this.historyFor = null; // a fresh snapshot (a reconnect, a resync): fetch again
        break;
      case 'delta':
        this.telemetry.ingest(msg);
        break;
      case 'frames':
        this.frames.ingest(msg);
        break;
      case 'error':
        // The server did not understand something we sent: a frontend bug worth a log line.
        console.warn('canwatch server:', msg.message);
        this.connection.serverError = msg.message;
        break;
      case 'pong':
        break;
    }
  }

  /** Once per animation frame at most: publish reduced state to the reactive stores. */
  private flush(): void {
    const changed = this.telemetry.publish();
    this.frames.publish();
    const t = this.telemetry;
    if (changed.buses) this.history.add(t.buses.values());
    if (t.ready && this.historyFor === null) {
      this.historyFor = t.instance ?? '';
      void this.seedHistory();
    }
    this.problems.setInstance(t.instance);
    this.problems.observeMatch(freshestMatch(t.match.values()));
    this.problems.observe();
  }

  flushNow(): void {
    this.batcher.flushNow();
  }

  /** Ask the batcher for a flush (views call this on a timer to prune silent frames). */
  tick(): void {
    this.batcher.schedule();
  }

  start(): void {
    this.clock.start();
    this.client.start();
    this.recording.start();
    // While critical alarms wait for acknowledgement, repeat the beep (pits are loud).
    this.beepTimer = setInterval(() => {
      if (this.ui.soundOn && this.problems.banner.some((p) => p.active)) beep();
    }, 5000);
  }

  stop(): void {
    this.client.stop();
    this.recording.stop();
    this.clock.stop();
    this.batcher.dispose();
    if (this.beepTimer) clearInterval(this.beepTimer);
    this.beepTimer = null;
  }
}

const APP_KEY = Symbol('canwatch-app');

export function provideApp(app: App): void {
  setContext(APP_KEY, app);
}

export function useApp(): App {
  const app = getContext<App | undefined>(APP_KEY);
  if (!app) throw new Error('canwatch: App not provided (wrap the view in <App> or pass context)');
  return app;
}

/** For @testing-library/svelte's `context` render option. */
export function appContext(app: App): Map<symbol, App> {
  return new Map([[APP_KEY, app]]);
}
