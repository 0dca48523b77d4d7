/**
 * New critical alarms that nobody has acknowledged yet: they drive the full-width
 * banner and the optional beep. Acknowledged ids are remembered for this page's life
 * so a reconnect (fresh snapshot with the same alarms) does not raise them again.
 */
import type { Alarm } from '../protocol';
import { updateAlerts, type PendingAlert } from '../alarms';

export class AlertStore {
  pending = $state.raw<readonly PendingAlert[]>([]);
  private readonly acknowledged = new Set<string>();

  constructor(private readonly onRaised: (raised: PendingAlert[]) => void = () => {}) {}

  observe(alarms: readonly Alarm[]): void {
    const { pending, raised } = updateAlerts(this.pending, alarms, this.acknowledged);
    const same = pending.length === this.pending.length && pending.every((p, i) => p === this.pending[i]);
    if (!same) this.pending = pending;
    if (raised.length > 0) this.onRaised(raised);
  }

  acknowledge(id: string): void {
    this.acknowledged.add(id);
    this.pending = this.pending.filter((p) => p.id !== id);
  }

  acknowledgeAll(): void {
    for (const p of this.pending) this.acknowledged.add(p.id);
    this.pending = [];
  }
}
