/** An App for view tests: no socket is opened, flushes run when the test says so. */
import { flushSync } from 'svelte';
import { App } from '../lib/stores/app.svelte';
import type { ServerMessage } from '../lib/protocol';

export function testApp(): { app: App; clock: { now: number }; feed: (...msgs: ServerMessage[]) => void } {
  const clock = { now: 1000 };
  const app = new App({
    clientNow: () => clock.now,
    batcher: (flush) => ({ schedule: () => {}, flushNow: flush, dispose: () => {} }),
  });
  const feed = (...msgs: ServerMessage[]) => {
    for (const m of msgs) app.handleMessage(m);
    flushSync(() => app.flushNow());
  };
  return { app, clock, feed };
}
