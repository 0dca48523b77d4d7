/**
 * Is what the screen shows still live? The server sends a delta every tick (10 Hz),
 * empty ones included, so a connection that is open but silent for STALE_AFTER_MS is
 * as dead as a closed one: a frozen TELEOP tile must not look live. Pure, so the rule
 * is tested without a socket; the wall clock here is the browser's and is only ever
 * shown as "data from 14:00:18 (35 s ago)", never mixed with log time.
 */
import type { ConnectionState } from './ws-client';
import { formatAge, formatTimeOfDay } from './format';

export const STALE_AFTER_MS = 2000;

export interface StaleInput {
  connection: ConnectionState;
  /** False until the first snapshot: before that nothing is shown as data. */
  ready: boolean;
  /** Client clock (ms, performance.now) when the last snapshot or delta arrived. */
  receivedAtMs: number;
  /** Browser wall clock (ms since epoch) at that moment, for "data from 14:00:18". */
  receivedWallMs: number;
  nowMs: number;
}

export interface Staleness {
  stale: boolean;
  /** Why: the socket is down, or it is open but nothing came for STALE_AFTER_MS. */
  reason: 'disconnected' | 'silent' | null;
  /** How old the data on screen is (ms). */
  ageMs: number;
  /** The full-width bar's text; '' when live. */
  text: string;
  /** The verdict's line: "disconnected for 35 s" / "no update for 3.0 s". */
  short: string;
}

export function staleness(s: StaleInput): Staleness {
  const ageMs = Math.max(0, s.nowMs - s.receivedAtMs);
  if (!s.ready) return { stale: false, reason: null, ageMs, text: '', short: '' };
  const reason = s.connection !== 'open' ? 'disconnected' : ageMs > STALE_AFTER_MS ? 'silent' : null;
  if (!reason) return { stale: false, reason: null, ageMs, text: '', short: '' };
  const from = `showing data from ${formatTimeOfDay(new Date(s.receivedWallMs))} (${formatAge(ageMs)} ago)`;
  const text = reason === 'disconnected' ? `Disconnected: ${from}` : `No update from the server: ${from}`;
  const short = `${reason === 'disconnected' ? 'disconnected for' : 'no update for'} ${formatAge(ageMs)}`;
  return { stale: true, reason, ageMs, text, short };
}

/**
 * The timeline entry a reconnect adds: whether the server restarted (another
 * `instance` in its hello) or was only unreachable, and for how long.
 */
export function reconnectMessage(restarted: boolean, downMs: number): string {
  const down = formatAge(downMs);
  return restarted
    ? `Reconnected: the server restarted (no data for ${down}); events before the restart are kept below`
    : `Reconnected: the server was unreachable for ${down}`;
}
