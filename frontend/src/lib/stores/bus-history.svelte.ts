/** Chart history per bus: the server's last 10 minutes, then each delta's newest window. */
import type { Bus } from '../protocol';
import { appendBusWindows, seedBusHistory, type BusHistory, type BusLoadHistory } from '../bus-history';

export class BusHistoryStore {
  history = $state.raw<BusHistory>(new Map());

  add(buses: Iterable<Bus>): void {
    const next = appendBusWindows(this.history, buses);
    if (next !== this.history) this.history = next;
  }

  seed(fetched: readonly BusLoadHistory[]): void {
    this.history = seedBusHistory(this.history, fetched);
  }
}
