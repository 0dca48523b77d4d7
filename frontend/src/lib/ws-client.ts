/**
 * WebSocket client for /ws: plain TypeScript, no Svelte, so the reconnect and
 * resync rules are unit-tested with a fake socket and fake timers.
 *
 * Rules (docs/protocol.md):
 * - reconnect forever with exponential backoff + jitter capped at ~5 s: a pit laptop
 *   sleeps, a phone changes Wi-Fi, the backend restarts between matches;
 * - after (re)connecting the server sends hello + snapshot; the current subscription
 *   is sent again because the server forgot it with the old connection;
 * - snapshot/delta `seq` must grow by one: on a gap, deltas are dropped and
 *   `{"type":"resync"}` sent until a snapshot arrives (retried if it does not);
 * - a silent connection is probed with `ping` and dropped when nothing at all comes
 *   back, because a dead TCP link (cable pulled) may never fire `close`.
 */
import type { ClientMessage, ServerMessage, Subscription } from './protocol';
import { parseServerMessage } from './protocol';
import { isSeqGap } from './reducers';

export type ConnectionState = 'connecting' | 'open' | 'closed' | 'error';

/** The part of the browser WebSocket this client uses (lets tests inject a fake). */
export interface WebSocketLike {
  readonly readyState: number;
  onopen: ((ev: unknown) => void) | null;
  onmessage: ((ev: { data: unknown }) => void) | null;
  onclose: ((ev: { code?: number; reason?: string }) => void) | null;
  onerror: ((ev: unknown) => void) | null;
  send(data: string): void;
  close(code?: number, reason?: string): void;
}

export type WebSocketFactory = (url: string) => WebSocketLike;

export interface ConnectionInfo {
  state: ConnectionState;
  /** Failed attempts since the last successful open. */
  attempt: number;
  /** Delay before the next attempt when closed/error, else null. */
  retryInMs: number | null;
  /** Why the last connection ended, if known. */
  lastError: string | null;
  url: string;
}

export interface WsClientOptions {
  onMessage: (msg: ServerMessage) => void;
  onState?: (info: ConnectionInfo) => void;
  url?: string;
  createSocket?: WebSocketFactory;
  random?: () => number;
  now?: () => number;
  baseDelayMs?: number;
  maxDelayMs?: number;
  /** Send a ping after this long without any message. */
  pingAfterMs?: number;
  /** Give the connection up after this long without any message. */
  deadAfterMs?: number;
  /** Ask for a snapshot again if none arrived this long after asking. */
  resyncRetryMs?: number;
}

const OPEN = 1;

/**
 * Delay before reconnect attempt `attempt` (0-based): exponential, capped, with
 * "equal jitter" (half fixed, half random) so that ten phones in a pit do not hit a
 * restarted backend in lockstep, yet no attempt comes back instantly.
 */
export function backoffDelay(attempt: number, random: () => number, baseMs = 250, capMs = 5000): number {
  const exp = Math.min(capMs, baseMs * 2 ** Math.max(0, attempt));
  return Math.round(exp / 2 + (random() * exp) / 2);
}

/** ws(s)://<host>/ws of the page itself: the backend serves both. */
export function defaultWsUrl(loc: Pick<Location, 'protocol' | 'host'> = location): string {
  return `${loc.protocol === 'https:' ? 'wss' : 'ws'}://${loc.host}/ws`;
}

export class WsClient {
  private readonly opts: Required<Omit<WsClientOptions, 'onState' | 'url'>> &
    Pick<WsClientOptions, 'onState'>;
  readonly url: string;
  private socket: WebSocketLike | null = null;
  private state: ConnectionState = 'closed';
  private attempt = 0;
  private retryInMs: number | null = null;
  private lastError: string | null = null;
  private running = false;
  private reconnectTimer: ReturnType<typeof setTimeout> | null = null;
  private livenessTimer: ReturnType<typeof setInterval> | null = null;
  private resyncTimer: ReturnType<typeof setTimeout> | null = null;
  private lastRxAt = 0;
  private lastPingAt = 0;
  private lastSeq: number | null = null;
  private awaitingSnapshot = true;
  private subscription: Subscription | null = null;

  constructor(options: WsClientOptions) {
    this.url = options.url ?? defaultWsUrl();
    this.opts = {
      onMessage: options.onMessage,
      onState: options.onState,
      createSocket: options.createSocket ?? ((url) => new WebSocket(url) as unknown as WebSocketLike),
      random: options.random ?? Math.random,
      now: options.now ?? (() => Date.now()),
      baseDelayMs: options.baseDelayMs ?? 250,
      maxDelayMs: options.maxDelayMs ?? 5000,
      pingAfterMs: options.pingAfterMs ?? 3000,
      deadAfterMs: options.deadAfterMs ?? 8000,
      resyncRetryMs: options.resyncRetryMs ?? 3000,
    };
  }

  get info(): ConnectionInfo {
    return {
      state: this.state,
      attempt: this.attempt,
      retryInMs: this.retryInMs,
      lastError: this.lastError,
      url: this.url,
    };
  }

  start(): void {
    if (this.running) return;
    this.running = true;
    this.connect();
  }

  stop(): void {
    this.running = false;
    this.clearTimers();
    const s = this.socket;
    this.socket = null;
    if (s) {
      s.onopen = s.onmessage = s.onclose = s.onerror = null;
      s.close(1000, 'client stopped');
    }
    this.retryInMs = null;
    this.setState('closed');
  }

  /** Skip the backoff wait (e.g. the browser says it is back online). */
  retryNow(): void {
    if (!this.running || this.socket) return;
    if (this.reconnectTimer) clearTimeout(this.reconnectTimer);
    this.reconnectTimer = null;
    this.connect();
  }

  /** Send if connected; messages are not queued (the state they carry is re-sent on open). */
  send(msg: ClientMessage): boolean {
    if (!this.socket || this.socket.readyState !== OPEN) return false;
    this.socket.send(JSON.stringify(msg));
    return true;
  }

  /** Remembered and re-sent after every reconnect (the server keeps one per connection). */
  subscribe(sub: Subscription): void {
    this.subscription = { ...sub };
    this.send({ type: 'subscribe', ...sub });
  }

  unsubscribe(): void {
    this.subscription = null;
    this.send({ type: 'unsubscribe' });
  }

  /** Ask for a fresh snapshot; deltas are dropped until it arrives. */
  resync(): void {
    this.awaitingSnapshot = true;
    this.send({ type: 'resync' });
    this.armResyncTimer();
  }

  private connect(): void {
    this.reconnectTimer = null;
    this.retryInMs = null;
    this.setState('connecting');
    let socket: WebSocketLike;
    try {
      socket = this.opts.createSocket(this.url);
    } catch (err) {
      this.lastError = err instanceof Error ? err.message : String(err);
      this.setState('error');
      this.scheduleReconnect();
      return;
    }
    this.socket = socket;
    socket.onopen = () => this.handleOpen(socket);
    socket.onmessage = (ev) => this.handleMessage(socket, ev.data);
    socket.onerror = () => {
      if (this.socket !== socket) return;
      this.lastError = 'connection error';
      this.setState('error');
    };
    socket.onclose = (ev) => this.handleClose(socket, ev.code, ev.reason);
  }

  private handleOpen(socket: WebSocketLike): void {
    if (this.socket !== socket) return;
    this.attempt = 0;
    this.lastError = null;
    this.lastSeq = null;
    this.awaitingSnapshot = true; // the server sends one unasked; the timer covers a lost one
    this.lastRxAt = this.opts.now();
    this.lastPingAt = 0;
    this.setState('open');
    if (this.subscription) this.send({ type: 'subscribe', ...this.subscription });
    this.armResyncTimer();
    this.livenessTimer = setInterval(() => this.checkLiveness(socket), 1000);
  }

  private handleMessage(socket: WebSocketLike, data: unknown): void {
    if (this.socket !== socket) return;
    this.lastRxAt = this.opts.now();
    if (typeof data !== 'string') return;
    const msg = parseServerMessage(data);
    if (!msg) return;
    if (msg.type === 'snapshot') {
      this.lastSeq = msg.seq;
      this.awaitingSnapshot = false;
      if (this.resyncTimer) clearTimeout(this.resyncTimer);
      this.resyncTimer = null;
    } else if (msg.type === 'delta') {
      if (this.awaitingSnapshot) return; // would apply on a state we know is incomplete
      if (isSeqGap(this.lastSeq, msg)) {
        this.resync();
        return;
      }
      this.lastSeq = msg.seq;
    }
    this.opts.onMessage(msg);
  }

  private handleClose(socket: WebSocketLike, code?: number, reason?: string): void {
    if (this.socket !== socket) return;
    socket.onopen = socket.onmessage = socket.onclose = socket.onerror = null;
    this.socket = null;
    this.clearTimers();
    if (!this.running) {
      this.setState('closed');
      return;
    }
    if (this.state !== 'error' || !this.lastError) {
      this.lastError = reason ? `closed: ${reason}` : code && code !== 1000 ? `closed (${code})` : 'closed';
    }
    this.scheduleReconnect();
  }

  private scheduleReconnect(): void {
    const delay = backoffDelay(this.attempt, this.opts.random, this.opts.baseDelayMs, this.opts.maxDelayMs);
    this.attempt += 1;
    this.retryInMs = delay;
    // Keep "error" visible when the attempt failed; a clean close reads "closed".
    this.setState(this.state === 'error' ? 'error' : 'closed');
    this.reconnectTimer = setTimeout(() => this.connect(), delay);
  }

  private checkLiveness(socket: WebSocketLike): void {
    if (this.socket !== socket) return;
    const now = this.opts.now();
    const silent = now - this.lastRxAt;
    if (silent >= this.opts.deadAfterMs) {
      this.lastError = `no data for ${Math.round(silent / 1000)} s`;
      this.setState('error');
      socket.close(4000, 'silent');
      this.handleClose(socket); // a dead link may never deliver the close event
      return;
    }
    if (silent >= this.opts.pingAfterMs && now - this.lastPingAt >= this.opts.pingAfterMs) {
      this.lastPingAt = now;
      this.send({ type: 'ping' });
    }
  }

  private armResyncTimer(): void {
    if (this.resyncTimer) clearTimeout(this.resyncTimer);
    this.resyncTimer = setTimeout(() => {
      this.resyncTimer = null;
      if (this.awaitingSnapshot && this.socket) this.resync();
    }, this.opts.resyncRetryMs);
  }

  private clearTimers(): void {
    if (this.reconnectTimer) clearTimeout(this.reconnectTimer);
    if (this.livenessTimer) clearInterval(this.livenessTimer);
    if (this.resyncTimer) clearTimeout(this.resyncTimer);
    this.reconnectTimer = this.livenessTimer = this.resyncTimer = null;
  }

  private setState(state: ConnectionState): void {
    this.state = state;
    this.opts.onState?.(this.info);
  }
}
