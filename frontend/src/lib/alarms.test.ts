import { describe, expect, it } from 'vitest';
import { alarmView, countCritical, eventView, filterEvents, sortAlarms } from './alarms';
import { alarm, device, event, T0 } from '../test/fixtures';

describe('sortAlarms', () => {
  it('puts critical on top, then warning, info; newest first inside a severity', () => {
    const sorted = sortAlarms([
      alarm({ key: 'i', severity: 'info', since: T0 }),
      alarm({ key: 'w-old', severity: 'warning', since: T0 - 100 }),
      alarm({ key: 'c-old', severity: 'critical', since: T0 - 50 }),
      alarm({ key: 'w-new', severity: 'warning', since: T0 - 1 }),
      alarm({ key: 'c-new', severity: 'critical', since: T0 - 2 }),
    ]);
    expect(sorted.map((a) => a.key)).toEqual(['c-new', 'c-old', 'w-new', 'w-old', 'i']);
  });
  it('counts critical alarms for the tab badge', () => {
    expect(countCritical([alarm(), alarm({ key: 'x', severity: 'warning' })])).toBe(1);
  });
});

describe('view models', () => {
  it('alarm line: device name, held time, match context', () => {
    const devices = new Map([[device().key, device({ model: 'SPARK MAX' })]]);
    const v = alarmView(alarm({ since: T0 - 12 }), devices, () => T0);
    expect(v.subject).toBe('SPARK MAX #12'); // the server's label
    expect(v.held).toBe('12 s');
    expect(v.context).toBe('Q42 teleop T-45 s');
    expect(v.severityLabel).toBe('CRITICAL');
  });
  it('falls back to table names, then to the bus', () => {
    expect(alarmView(alarm(), new Map(), () => T0).subject).toBe('REV Robotics Motor Controller 12');
    expect(alarmView(alarm({ device: null }), new Map(), () => T0).subject).toBe('bus can_s0');
  });
  it('prefers the roster name from the device table', () => {
    const devices = new Map([[device().key, device({ name: 'Left drive front' })]]);
    expect(alarmView(alarm(), devices, () => T0).subject).toBe('Left drive front');
  });
  it("event times in a replay are positions in the log, with the loop; ages on the bus's clock", () => {
    const replay = { type: 'replay' as const, file: 'q42.log', speed: 1, loop: true, loop_number: 2, position_s: 30, length_s: 150 };
    const clock = () => T0 + 200;
    const r = { details: replay, passStart: T0 + 170 }; // pass 2 began at T0 + 170
    expect(eventView(event(1, { t: T0 + 195 }), new Map(), clock, r).at).toBe('0:25.0, loop 2');
    expect(eventView(event(1, { t: T0 + 100 }), new Map(), clock, r).at).toBe('1:20.0, loop 1');
    expect(eventView(event(1, { t: T0 + 195 }), new Map(), clock, r).ago).toBe('5.0 s ago');
  });
  it('says where an event came from: the dashboard, or a previous server run', () => {
    expect(eventView(event(1, { local: true }), new Map(), () => T0).origin).toBe('dashboard');
    expect(eventView(event(-3, { session: 'previous' }), new Map(), () => T0)).toMatchObject({ origin: 'previous run', ago: '' });
  });
  it('event count of folded repeats', () => {
    expect(eventView(event(1, { count: 7 }), new Map(), () => T0).count).toBe(7);
    expect(eventView(event(1), new Map(), () => T0).count).toBe(1);
  });
});

describe('filterEvents', () => {
  const events = [
    event(1, { severity: 'info', kind: 'mode_change' }),
    event(2, { severity: 'critical', kind: 'device_offline' }),
    event(3, { severity: 'critical', kind: 'device_offline', bus: 'can_s1' }),
    event(4, { severity: 'warning', kind: 'bus_error' }),
  ];
  it('newest first', () => {
    expect(filterEvents(events, { severity: '', kind: '', bus: '' }).map((e) => e.seq)).toEqual([4, 3, 2, 1]);
  });
  it('by severity, kind and bus, with a limit', () => {
    expect(filterEvents(events, { severity: 'critical', kind: '', bus: '' }).map((e) => e.seq)).toEqual([3, 2]);
    expect(filterEvents(events, { severity: '', kind: 'device_offline', bus: 'can_s0' }).map((e) => e.seq)).toEqual([2]);
    expect(filterEvents(events, { severity: '', kind: '', bus: '' }, 2).map((e) => e.seq)).toEqual([4, 3]);
  });
});
