import { describe, expect, it } from 'vitest';
import {
  deviceRate,
  displayName,
  filterDevices,
  formatLastSeen,
  groupDevices,
  nextSort,
  sortDevices,
  statusCounts,
} from './devices';
import { device, T0 } from '../test/fixtures';

const devs = [
  device({ device_number: 3, status: 'online', frames_per_s: 50 }),
  device({ device_number: 1, status: 'offline', frames_per_s: 0 }),
  device({ device_number: 2, status: 'missing', frames_per_s: 0, last_seen: null, model: null }),
  device({ device_number: 5, device_type: 8, manufacturer: 5, model: 'PDH', name: 'Power', frames_per_s: 40 }),
  device({ device_number: 4, bus: 'can_s1', manufacturer: 4, manufacturer_name: 'CTR Electronics', model: 'Talon FX' }),
];

describe('sortDevices', () => {
  it('default status order puts problems first', () => {
    const s = sortDevices(devs, { key: 'status', dir: 'asc' });
    expect(s.map((d) => d.status).slice(0, 2)).toEqual(['offline', 'missing']);
  });
  it('an unanswered device (commanded, never a frame back) is a problem after offline', () => {
    const withUnanswered = [...devs, device({ device_number: 9, status: 'unanswered', first_seen: null })];
    const s = sortDevices(withUnanswered, { key: 'status', dir: 'asc' });
    expect(s.map((d) => d.status).slice(0, 3)).toEqual(['offline', 'unanswered', 'missing']);
    expect(filterDevices(withUnanswered, { text: '', status: 'problem' }).map((d) => d.device_number)).toContain(9);
  });
  it('by number both ways, stable tie-breaks', () => {
    expect(sortDevices(devs, { key: 'device_number', dir: 'asc' }).map((d) => d.device_number)).toEqual([1, 2, 3, 4, 5]);
    expect(sortDevices(devs, { key: 'device_number', dir: 'desc' }).map((d) => d.device_number)).toEqual([5, 4, 3, 2, 1]);
  });
  it('by name uses what the crew sees (roster, model + number, table names)', () => {
    const names = sortDevices(devs, { key: 'name', dir: 'asc' }).map((d) => d.device_number);
    // Power (roster), then the labels: SPARK MAX #1, SPARK MAX #2 (no model: the server's
    // label), SPARK MAX #3, Talon FX #4
    expect(names).toEqual([5, 1, 2, 3, 4]);
  });
  it('clicking a header toggles direction; activity columns start descending', () => {
    expect(nextSort({ key: 'name', dir: 'asc' }, 'name')).toEqual({ key: 'name', dir: 'desc' });
    expect(nextSort({ key: 'name', dir: 'asc' }, 'frames_per_s')).toEqual({ key: 'frames_per_s', dir: 'desc' });
    expect(nextSort({ key: 'name', dir: 'asc' }, 'device_number')).toEqual({ key: 'device_number', dir: 'asc' });
  });
});

describe('filterDevices', () => {
  it('text matches name, model, maker and number; every word must match', () => {
    expect(filterDevices(devs, { text: 'talon', status: 'all' }).map((d) => d.device_number)).toEqual([4]);
    expect(filterDevices(devs, { text: 'spark 3', status: 'all' }).map((d) => d.device_number)).toEqual([3]);
    expect(filterDevices(devs, { text: '#5', status: 'all' }).map((d) => d.device_number)).toEqual([5]);
    expect(filterDevices(devs, { text: 'power', status: 'all' }).map((d) => d.device_number)).toEqual([5]);
  });
  it('status filter, including "problem" = not online', () => {
    expect(filterDevices(devs, { text: '', status: 'problem' }).map((d) => d.device_number)).toEqual([1, 2]);
    expect(filterDevices(devs, { text: '', status: 'offline' }).map((d) => d.device_number)).toEqual([1]);
  });
  it('groups per bus with totals', () => {
    const g = groupDevices(devs, { text: '', status: 'problem' }, { key: 'device_number', dir: 'asc' });
    expect(g.map((x) => [x.bus, x.devices.length, x.total])).toEqual([
      ['can_s0', 2, 4],
      ['can_s1', 0, 1],
    ]);
  });
  it('counts statuses', () => {
    expect(statusCounts(devs)).toEqual({ online: 3, offline: 1, unanswered: 0, missing: 1 });
  });
});

describe('formatLastSeen (on the bus clock)', () => {
  it('an online device reads "< its threshold", steady; an offline one its exact age', () => {
    expect(formatLastSeen(device({ last_seen: T0 - 0.9 }), T0)).toBe('< 500 ms');
    expect(formatLastSeen(device({ last_seen: T0 - 0.1 }), T0)).toBe('< 500 ms');
    expect(formatLastSeen(device({ last_seen: T0 - 0.9, offline_after_ms: null }), T0)).toBe('< 1 s');
    expect(formatLastSeen(device({ status: 'offline', last_seen: T0 - 0.9 }), T0)).toBe('900 ms');
    expect(formatLastSeen(device({ status: 'offline', last_seen: T0 - 12 }), T0)).toBe('12 s');
    expect(formatLastSeen(device({ last_seen: null }), T0)).toBe('never');
  });
  it('stale data: an online device\'s age is unknown, an offline one keeps its age', () => {
    expect(formatLastSeen(device({ last_seen: T0 - 0.2 }), T0, true)).toBe('—');
    expect(formatLastSeen(device({ status: 'offline', last_seen: T0 - 35 }), T0, true)).toBe('35 s');
  });
  it('prefers the server label; an offline device reads 0/s', () => {
    expect(displayName(device({ label: 'SPARK MAX #2' }))).toBe('SPARK MAX #2');
    expect(displayName(device({ label: 'Intake (SPARK MAX #2)', name: 'Intake' }))).toBe('Intake');
    expect(deviceRate(device({ status: 'offline', frames_per_s: 150 }))).toBe(0);
  });
});
