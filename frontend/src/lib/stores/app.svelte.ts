/**
 * One object holding every store plus the WebSocket client, created once by main.ts
 * and handed to views through Svelte context (tests build their own with a fake
 * message feed and pass it the same way). Components never see it: views read it and
 * pass props down.
 */
import { getContext, setContext } from 'svelte';
import type { ServerMessage } from '../protocol';
import { createBatcher, type Batcher } from '../batch';
import { beep } from '../sound';
import { WsClient, type WebSocketFactory } from '../ws-client';
import { AlertStore } from './alerts.svelte';
import { BusHistoryStore } from './bus-history.svelte';
import { Clock } from './clock.svelte';
import { ConnectionStore } from './connection.svelte';
import { FramesStore } from './frames.svelte';
import { TelemetryStore } from './telemetry.svelte';
import { UiStore } from './ui.svelte';

export interface AppOptions {
  url?: string;
  createSocket?: WebSocketFactory;
  clientNow?: () => number;
  /** Tests flush by hand. */
  batcher?: (flush: () => void) => Batcher;
}

export class App {
  readonly clock: Clock;
  readonly telemetry: TelemetryStore;
  readonly frames: FramesStore;
  readonly history = new BusHistoryStore();
  readonly alerts: AlertStore;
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
      onState: (info) => (this.connection.info = info),
    });
    this.telemetry = new TelemetryStore(schedule, clientNow, () => this.client.resync());
    this.frames = new FramesStore(
      schedule,
      { subscribe: (s) => this.client.subscribe(s), unsubscribe: () => this.client.unsubscribe() },
      clientNow,
    );
    this.alerts = new AlertStore(() => {
      if (this.ui.soundOn) beep();
    });
  }

  handleMessage(msg: ServerMessage): void {
    switch (msg.type) {
      case 'hello':
      case 'snapshot':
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
    if (changed.buses) this.history.add(this.telemetry.buses.values(), this.telemetry.t);
    if (changed.alarms) this.alerts.observe(this.telemetry.alarms);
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
    // While critical alarms wait for acknowledgement, repeat the beep (pits are loud).
    this.beepTimer = setInterval(() => {
      if (this.ui.soundOn && this.alerts.pending.some((p) => p.active)) beep();
    }, 5000);
  }

  stop(): void {
    this.client.stop();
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
