/**
 * Recording control for the dashboard: the current recording (polled from
 * `/api/health` every few seconds while the page is open, it is not on the WebSocket),
 * whether the server needs a token to start or stop one, and Start / Stop. The token
 * is kept in sessionStorage: the pit laptop's browser forgets it when the tab closes.
 */
import {
  loadHealth,
  startRecording,
  stopRecording,
  TokenError,
  type RecordingInfo,
} from '../recordings';

export const TOKEN_KEY = 'canwatch.token';
export const POLL_MS = 3000;

type Fetch = (input: string, init?: RequestInit) => Promise<Response>;

function session(): Storage | null {
  try {
    return typeof sessionStorage === 'undefined' ? null : sessionStorage;
  } catch {
    return null;
  }
}

export class RecordingStore {
  current = $state.raw<RecordingInfo | null>(null);
  tokenRequired = $state(false);
  /** A Start/Stop is on its way. */
  busy = $state(false);
  /** Why the last Start/Stop failed ('' when it did not). */
  error = $state('');
  /** The server refused the token (or none was given): ask for one. */
  needsToken = $state(false);
  /** Bumped after a Start/Stop so the list reloads. */
  version = $state(0);

  private timer: ReturnType<typeof setInterval> | null = null;

  constructor(private readonly fetchFn: Fetch) {}

  start(): void {
    if (this.timer) return;
    void this.refresh();
    // every POLL_MS; every second while a recording grows (its size and frames on screen)
    let ticks = 0;
    this.timer = setInterval(() => {
      ticks += 1;
      const due = this.current !== null || ticks % Math.round(POLL_MS / 1000) === 0;
      if (due && (typeof document === 'undefined' || document.visibilityState !== 'hidden')) void this.refresh();
    }, 1000);
  }

  stop(): void {
    if (this.timer) clearInterval(this.timer);
    this.timer = null;
  }

  async refresh(): Promise<void> {
    try {
      const h = await loadHealth(this.fetchFn);
      this.current = h.recording && h.recording.active ? h.recording : null;
      this.tokenRequired = h.token_required;
    } catch {
      // the server is away: the stale bar says so
    }
  }

  get token(): string | null {
    return session()?.getItem(TOKEN_KEY) || null;
  }

  setToken(token: string): void {
    const s = session();
    if (token) s?.setItem(TOKEN_KEY, token);
    else s?.removeItem(TOKEN_KEY);
    this.needsToken = false;
  }

  async toggle(): Promise<void> {
    if (this.busy) return;
    if (this.tokenRequired && !this.token) {
      this.needsToken = true;
      return;
    }
    this.busy = true;
    this.error = '';
    try {
      const rec = this.current
        ? await stopRecording(this.token, this.fetchFn)
        : await startRecording(this.token, this.fetchFn);
      this.current = rec.active ? rec : null;
      this.version += 1;
    } catch (e) {
      if (e instanceof TokenError) {
        this.needsToken = true;
        this.error = e.message;
      } else {
        this.error = e instanceof Error ? e.message : String(e);
      }
    } finally {
      this.busy = false;
    }
  }
}
