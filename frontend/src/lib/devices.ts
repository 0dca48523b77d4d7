/**
 * Device table logic: display names, sorting and filtering, grouped per bus.
 * The default order puts problems first (offline, then missing) because the question
 * in the pit is "what is wrong", not "what is there".
 */
import type { Device, DeviceStatus } from './protocol';
import { deviceName, formatAge } from './format';

export type DeviceSortKey =
  | 'name'
  | 'manufacturer'
  | 'type'
  | 'device_number'
  | 'status'
  | 'frames_per_s'
  | 'last_seen'
  | 'outages';

export type SortDir = 'asc' | 'desc';

export interface DeviceSort {
  key: DeviceSortKey;
  dir: SortDir;
}

export type StatusFilter = 'all' | 'problem' | DeviceStatus;

export interface DeviceFilter {
  text: string;
  status: StatusFilter;
}

export const DEFAULT_SORT: DeviceSort = { key: 'status', dir: 'asc' };

export const STATUS_RANK: Record<DeviceStatus, number> = {
  offline: 0,
  unanswered: 1,
  missing: 2,
  online: 3,
};

/** Unanswered: robot code commands it, it never sent a frame (wrong id, unplugged). */
export const STATUS_LABEL: Record<DeviceStatus, string> = {
  online: 'online',
  offline: 'OFFLINE',
  unanswered: 'NO ANSWER',
  missing: 'MISSING',
};

/** "SPARK MAX" or the device type name from the shared table when the model is unknown. */
export function typeModel(d: Device): string {
  return d.model ? `${d.model}` : d.device_type_name;
}

/**
 * "Last seen", measured on the server's log clock of the device's bus (sent every
 * tick), never the browser's. The server re-sends an online device's counters once a
 * second, so its `last_seen` may lag by that much; an online device was by definition
 * heard within its offline threshold, so it reads "< 500 ms", steady, instead of a
 * number that climbs to 1 s and drops back. An offline device's `last_seen` is final:
 * its age counts up exactly, tick by tick.
 */
export function lastSeenAgeMs(d: Pick<Device, 'last_seen'>, clock: number | null): number | null {
  if (d.last_seen === null || clock === null) return null;
  return Math.max(0, (clock - d.last_seen) * 1000);
}

export function formatLastSeen(
  d: Pick<Device, 'last_seen' | 'status' | 'offline_after_ms'>,
  clock: number | null,
  stale = false,
): string {
  if (d.last_seen === null) return 'never';
  const age = lastSeenAgeMs(d, clock);
  if (age === null) return '—';
  // old data: an online device's age is not known (it was fresh when the data stopped)
  if (d.status === 'online' && stale) return '—';
  if (d.status === 'online') {
    const threshold = d.offline_after_ms ?? null;
    if (threshold !== null && threshold > 0) return `< ${formatAge(threshold)}`;
    if (age < 1500) return '< 1 s';
  }
  return formatAge(age);
}

/** Frames/s as the table shows it: 0 for a device that is not online now. */
export function deviceRate(d: Pick<Device, 'status' | 'frames_per_s'>): number {
  return d.status === 'online' ? d.frames_per_s : 0;
}

/**
 * The name column: the roster name (the model and number have columns of their own),
 * else the server's label ("SPARK MAX/Flex #2"), else a name from the shared tables.
 */
export function displayName(d: Device): string {
  return d.name?.trim() || d.label || deviceName(d, d.model);
}

function compareBy(key: DeviceSortKey, a: Device, b: Device): number {
  switch (key) {
    case 'name':
      return displayName(a).localeCompare(displayName(b), undefined, { numeric: true });
    case 'manufacturer':
      return a.manufacturer_name.localeCompare(b.manufacturer_name);
    case 'type':
      return typeModel(a).localeCompare(typeModel(b));
    case 'device_number':
      return a.device_number - b.device_number;
    case 'status':
      return (STATUS_RANK[a.status] ?? 3) - (STATUS_RANK[b.status] ?? 3);
    case 'frames_per_s':
      return a.frames_per_s - b.frames_per_s;
    case 'last_seen':
      // Ascending = most recently seen first; never seen sorts last.
      return (b.last_seen ?? -Infinity) - (a.last_seen ?? -Infinity);
    case 'outages':
      return a.outages - b.outages;
  }
}

/**
 * Sort with stable tie-breakers (type, number, key) so rows never shuffle at 10 Hz.
 * By status, a device with a problem this match comes right after the offline and
 * missing ones, before the healthy.
 */
export function sortDevices(devices: readonly Device[], sort: DeviceSort, problems?: ReadonlySet<string>): Device[] {
  const sign = sort.dir === 'asc' ? 1 : -1;
  const flagged = (d: Device) => (problems?.has(d.key) && d.status === 'online' ? 0 : 1);
  return [...devices].sort(
    (a, b) =>
      sign * compareBy(sort.key, a, b) ||
      (sort.key === 'status' ? sign * (flagged(a) - flagged(b)) : 0) ||
      a.device_type - b.device_type ||
      a.manufacturer - b.manufacturer ||
      a.device_number - b.device_number ||
      a.key.localeCompare(b.key),
  );
}

function haystack(d: Device): string {
  return [
    displayName(d),
    d.model ?? '',
    d.manufacturer_name,
    d.device_type_name,
    `#${d.device_number}`,
    String(d.device_number),
    d.key,
    d.status,
  ]
    .join(' ')
    .toLowerCase();
}

/**
 * Every word of the text must match somewhere (name, model, maker, type, number, key).
 * "Problems" are the devices in `problems` (offline, missing, or with an outage, fault
 * or reset this match: lib/problems problemDevices); without the set, not online.
 */
export function filterDevices(devices: readonly Device[], f: DeviceFilter, problems?: ReadonlySet<string>): Device[] {
  const words = f.text.toLowerCase().split(/\s+/).filter(Boolean);
  const isProblem = (d: Device) => (problems ? problems.has(d.key) : d.status !== 'online');
  return devices.filter((d) => {
    if (f.status === 'problem' ? !isProblem(d) : f.status !== 'all' && d.status !== f.status) {
      return false;
    }
    if (words.length === 0) return true;
    const h = haystack(d);
    return words.every((w) => h.includes(w));
  });
}

/** Filter, sort and group by bus (buses in name order). */
export function groupDevices(
  devices: Iterable<Device>,
  f: DeviceFilter,
  sort: DeviceSort,
  problems?: ReadonlySet<string>,
): Array<{ bus: string; devices: Device[]; total: number }> {
  const byBus = new Map<string, Device[]>();
  for (const d of devices) {
    let list = byBus.get(d.bus);
    if (!list) byBus.set(d.bus, (list = []));
    list.push(d);
  }
  return [...byBus.keys()]
    .sort()
    .map((bus) => {
      const all = byBus.get(bus)!;
      return { bus, devices: sortDevices(filterDevices(all, f, problems), sort, problems), total: all.length };
    });
}

/** Clicking a header: a new column sorts ascending, the same column flips direction. */
export function nextSort(current: DeviceSort, key: DeviceSortKey): DeviceSort {
  if (current.key === key) return { key, dir: current.dir === 'asc' ? 'desc' : 'asc' };
  // Numbers that mean "activity" read best biggest-first.
  const dir: SortDir = key === 'frames_per_s' || key === 'outages' ? 'desc' : 'asc';
  return { key, dir };
}

export function statusCounts(devices: Iterable<Device>): Record<DeviceStatus, number> {
  const c: Record<DeviceStatus, number> = { online: 0, offline: 0, unanswered: 0, missing: 0 };
  for (const d of devices) c[d.status] = (c[d.status] ?? 0) + 1;
  return c;
}
