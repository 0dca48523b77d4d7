/**
 * Per-API payload history for the device detail panel: the previous payload the
 * browser saw for each api_id, so the panel can highlight the bytes that changed.
 * (Deltas carry only the last payload; "previous" is whatever this client saw before.)
 */
import type { DeviceApi } from './protocol';
import { changedBytes } from './format';

export interface PayloadView {
  current: string;
  previous: string | null;
  changed: number[];
}

export function trackPayloads(
  prev: ReadonlyMap<number, PayloadView>,
  apis: readonly DeviceApi[],
): ReadonlyMap<number, PayloadView> {
  let next: Map<number, PayloadView> | null = null;
  for (const api of apis) {
    const seen = prev.get(api.api_id);
    if (seen && seen.current === api.last_data) continue;
    next ??= new Map(prev);
    next.set(api.api_id, {
      current: api.last_data,
      previous: seen?.current ?? null,
      changed: seen ? changedBytes(seen.current, api.last_data) : [],
    });
  }
  return next ?? prev;
}
