/** An App for view tests: no socket is opened, flushes run when the test says so. */
import { flushSync } from 'svelte';
import { App } from '../lib/stores/app.svelte';
import type { ServerMessage } from '../lib/protocol';

type Fetch = (input: string, init?: RequestInit) => Promise<Response>;

/** REST for tests: 404 for everything unless a test answers (no network in jsdom). */
export const noRest: Fetch = async () => new Response('{"detail":"not found"}', { status: 404 });

export function testApp(fetchFn: Fetch = noRest): {
  app: App;
  clock: { now: number; wall: number };
  feed: (...msgs: ServerMessage[]) => void;
} {
  const clock = { now: 1000, wall: Date.UTC(2025, 1, 12, 17, 6, 40) };
  const app = new App({
    clientNow: () => clock.now,
    wallNow: () => clock.wall,
    batcher: (flush) => ({ schedule: () => {}, flushNow: flush, dispose: () => {} }),
    fetch: fetchFn,
  });
  // connected: the views show live data (a test of the stale state closes it again)
  app.connection.info = { state: 'open', attempt: 0, retryInMs: null, lastError: null, url: 'ws://test/ws' };
  const feed = (...msgs: ServerMessage[]) => {
    for (const m of msgs) app.handleMessage(m);
    flushSync(() => app.flushNow());
  };
  return { app, clock, feed };
}
