/** Chart history per bus, appended from published bus updates (see lib/bus-history.ts). */
import type { Bus } from '../protocol';
import { appendBusSamples, type BusHistory } from '../bus-history';

export class BusHistoryStore {
  history = $state.raw<BusHistory>(new Map());

  add(buses: Iterable<Bus>, t: number | null): void {
    if (t === null) return;
    const next = appendBusSamples(this.history, buses, t);
    if (next !== this.history) this.history = next;
  }
}
