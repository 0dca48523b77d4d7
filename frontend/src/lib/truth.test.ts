/** Issue 16's pure rules: stale, verdict, problems that stay, replay, battery, units. */
import { describe, expect, it } from 'vitest';
import { batteryVoltage } from './battery';
import { formatSignal, formatUnit } from './format';
import {
  bannerProblems,
  deviceTrouble,
  incidents,
  openProblems,
  problemDevices,
  problems,
  shortMessage,
  troubleSummary,
  type ProblemInput,
} from './problems';
import { demoBadge, formatPosition, formatReplayTime, passStartOf, replayBadge, replayOf } from './replay';
import { reconnectMessage, STALE_AFTER_MS, staleness } from './staleness';
import { busChips, verdict } from './verdict';
import type { DeviceRef, ReplayDetails } from './protocol';
import { alarm, api, bus, busHealth, device, event, T0 } from '../test/fixtures';

const WALL = new Date(2025, 1, 12, 14, 0, 18).getTime(); // local 14:00:18

describe('staleness', () => {
  const base = { connection: 'open' as const, ready: true, receivedAtMs: 1000, receivedWallMs: WALL, nowMs: 1000 };
  it('is live while deltas arrive, stale after 2 s without one or with the socket down', () => {
    expect(staleness(base).stale).toBe(false);
    expect(staleness({ ...base, nowMs: 1000 + STALE_AFTER_MS }).stale).toBe(false);
    const silent = staleness({ ...base, nowMs: 1000 + STALE_AFTER_MS + 1 });
    expect(silent).toMatchObject({ stale: true, reason: 'silent' });
    const down = staleness({ ...base, connection: 'closed', nowMs: 36_000 });
    expect(down.text).toBe('Disconnected: showing data from 14:00:18 (35 s ago)');
    expect(down.short).toBe('disconnected for 35 s');
  });
  it('is not stale before the first snapshot (nothing is shown as data yet)', () => {
    expect(staleness({ ...base, ready: false, connection: 'closed' }).stale).toBe(false);
  });
  it('the reconnect event says which it was', () => {
    expect(reconnectMessage(false, 35_000)).toBe('Reconnected: the server was unreachable for 35 s');
    expect(reconnectMessage(true, 4_000)).toMatch(/^Reconnected: the server restarted \(no data for 4\.0 s\)/);
  });
});

const REF: DeviceRef = { bus: 'can_s0', device_type: 2, manufacturer: 5, device_number: 3, name: null };
const KEY = 'can_s0/2/5/3';
const offline = (t: number, seq = 1) => event(seq, { kind: 'device_offline', severity: 'critical', t, device: REF, message: `SPARK MAX 3 offline (silent > 500 ms), Q42 teleop, T-45 s` });
const online = (t: number, ms: number, seq = 2) => event(seq, { kind: 'device_online', severity: 'info', t, device: REF, outage_ms: ms });

function input(over: Partial<ProblemInput> = {}): ProblemInput {
  return {
    events: [],
    alarms: [],
    devices: new Map([[KEY, device({ device_number: 3, model: 'SPARK MAX' })]]),
    since: -Infinity,
    acks: new Map(),
    clock: () => T0,
    ...over,
  };
}

describe('problems that stay until understood', () => {
  it('a 1.5 s outage that cleared is a problem: amber, "back after 1.5 s", until acknowledged', () => {
    const events = [offline(T0 - 21.5), online(T0 - 20, 1500)];
    const all = problems(input({ events }));
    expect(all).toHaveLength(1);
    expect(all[0]).toMatchObject({ id: `device_offline:${KEY}`, active: false, tone: 'warn', text: 'SPARK MAX #3 back after 1.5 s' });
    expect(openProblems(all)).toHaveLength(1);
    expect(bannerProblems(all)).toHaveLength(1);
    const trouble = deviceTrouble(events, -Infinity);
    expect(troubleSummary(trouble.get(KEY)!, T0)).toBe('1 outage, 1.5 s, 20 s ago');
    expect(problemDevices([device({ device_number: 3 })], trouble, new Map())).toEqual(new Set([KEY]));
    // acknowledged: gone from the banner, the verdict and the Problems count
    const acks = new Map([[`device_offline:${KEY}`, T0 - 20]]);
    const acked = problems(input({ events, acks }));
    expect(openProblems(acked)).toHaveLength(0);
    expect(bannerProblems(acked)).toHaveLength(0);
    expect(problemDevices([device({ device_number: 3 })], trouble, acks).size).toBe(0);
    // a new outage after the acknowledgement brings it back
    const again = problems(input({ events: [...events, offline(T0 - 5, 3), online(T0 - 4, 1000, 4)], acks }));
    expect(openProblems(again).map((p) => p.text)).toEqual(['SPARK MAX #3 back after 1.0 s']);
  });

  it('an ongoing outage is red and says for how long; the server message loses its match suffix', () => {
    const all = problems(input({ events: [offline(T0 - 12)], alarms: [alarm({ key: `device_offline:${KEY}`, device: REF, message: 'SPARK MAX 3 offline (silent > 500 ms), Q42 teleop, T-45 s' })] }));
    expect(all[0]).toMatchObject({ active: true, tone: 'crit', text: 'SPARK MAX #3 offline for 12 s' });
    expect(shortMessage('Heartbeat lost: robot program hung, Q42 teleop, T-45 s')).toBe('Heartbeat lost: robot program hung');
    expect(shortMessage('CAN error on can0: bus_error, disabled')).toBe('CAN error on can0: bus_error');
  });

  it('"this match": events before the match started do not count', () => {
    const events = [offline(T0 - 100), online(T0 - 99, 1000), offline(T0 - 10, 3), online(T0 - 9, 800, 4)];
    const all = problems(input({ events, since: T0 - 50 }));
    expect(all.map((p) => p.text)).toEqual(['SPARK MAX #3 back after 800 ms']);
    expect(troubleSummary(deviceTrouble(events, -Infinity).get(KEY)!, T0)).toBe('2 outages, longest 1.0 s, last 9.0 s ago');
  });

  it('warnings and criticals without an incident come from the active alarms; cleared non-device ones too', () => {
    const all = problems(
      input({
        alarms: [alarm({ key: 'bus_state:can_s1', kind: 'bus_state', severity: 'warning', bus: 'can_s1', device: null, message: 'CAN controller on can_s1 error-warning' })],
        events: [
          event(1, { kind: 'heartbeat_lost', severity: 'critical', t: T0 - 30, message: 'Heartbeat lost' }),
          event(2, { kind: 'heartbeat_restored', severity: 'info', t: T0 - 29 }),
        ],
      }),
    );
    expect(all.map((p) => [p.id, p.active, p.text])).toEqual([
      ['bus_state:can_s1', true, 'bus can_s1: CAN controller on can_s1 error-warning'],
      ['heartbeat_lost:robot', false, 'bus can_s0 back after 1.0 s'],
    ]);
  });

  it('events of a previous server run and the dashboard\'s own are no incidents', () => {
    expect(incidents([{ ...offline(T0 - 5), session: 'previous' }, { ...offline(T0 - 4, 2), local: true }], -Infinity)).toEqual([]);
  });
});

describe('verdict', () => {
  const p = (over: object) => problems(input(over));
  it('CAN OK, or N PROBLEMS with the worst in words, colour-coded', () => {
    expect(verdict({ ready: true, stale: false, staleText: '', problems: [], busCount: 1 })).toMatchObject({ tone: 'ok', headline: 'CAN OK' });
    const one = openProblems(p({ events: [offline(T0 - 21.5), online(T0 - 20, 1500)] }));
    expect(verdict({ ready: true, stale: false, staleText: '', problems: one, busCount: 1 })).toMatchObject({
      tone: 'warn',
      headline: '1 PROBLEM',
      worst: 'SPARK MAX #3 back after 1.5 s',
    });
    const two = openProblems(p({ events: [offline(T0 - 3)], alarms: [alarm({ key: `device_offline:${KEY}`, device: REF }), alarm({ key: 'w', severity: 'warning', device: null })] }));
    expect(verdict({ ready: true, stale: false, staleText: '', problems: two, busCount: 1 })).toMatchObject({
      tone: 'crit',
      headline: '2 PROBLEMS',
      worst: 'SPARK MAX #3 offline for 3.0 s',
    });
  });
  it('no verdict on old data or before the server', () => {
    expect(verdict({ ready: true, stale: true, staleText: 'disconnected for 35 s', problems: [], busCount: 1 })).toMatchObject({
      tone: 'off',
      headline: 'NO LIVE DATA',
      worst: 'disconnected for 35 s',
    });
    expect(verdict({ ready: false, stale: false, staleText: '', problems: [], busCount: 0 }).headline).toBe('CONNECTING');
  });
  it('one chip per bus, heartbeat or not, with its verdict, devices online / expected and load', () => {
    const chips = busChips(
      [bus({ name: 'can_s0', utilization: 0.42 }), bus({ name: 'canivore', utilization: 0.1, health: busHealth({ interface: 'canivore', state: 'bus-off' }) })],
      [device(), device({ device_number: 3, status: 'offline' }), device({ bus: 'canivore', device_number: 1 })],
      new Set(['can_s0']),
      [],
      false,
    );
    expect(chips.map((c) => [c.bus, c.label, c.devices, c.load, c.heartbeat, c.tone])).toEqual([
      ['can_s0', 'OK', '1/2', '42.0 %', true, 'ok'],
      ['canivore', 'BUS OFF', '1/1', '10.0 %', false, 'crit'],
    ]);
    const stale = busChips([bus()], [device()], new Set(), [], true);
    expect(stale[0]).toMatchObject({ label: 'UNKNOWN', tone: 'off', devices: '?/1' });
  });
});

describe('replay', () => {
  const d: ReplayDetails = { type: 'replay', file: 'q42.log', speed: 5, loop: true, loop_number: 2, position_s: 83.4, length_s: 150 };
  it('a badge with file, speed, position / length and loop', () => {
    const src = { name: 'replay:q42.log', kind: 'replay', status: 'active' as const, frames: 1, bad_lines: 0, errors: 0, last_error: null, details: d };
    const r = replayOf([src]);
    expect(replayBadge(r!)).toMatchObject({ label: 'REPLAY', file: 'q42.log', detail: '×5 · 1:23.4 / 2:30.0 · loop 2' });
    expect(replayBadge({ details: { ...d, loop: false, speed: 1 }, status: 'stopped' }).label).toBe('REPLAY ENDED');
    expect(replayOf([{ ...src, kind: 'socketcan', details: null }])).toBeNull();
    expect(demoBadge([{ ...src, kind: 'demo', details: null }])).toMatchObject({ label: 'DEMO', detail: 'not a real robot' });
    expect(demoBadge([{ ...src, kind: 'socketcan', details: null }])).toBeNull();
  });
  it('event times are positions in the log, by pass', () => {
    expect(formatPosition(83.44)).toBe('1:23.4');
    expect(formatPosition(5)).toBe('0:05.0');
    expect(formatPosition(899.99)).toBe('15:00.0');
    const src = { name: 'r', kind: 'replay', status: 'active' as const, frames: 1, bad_lines: 0, errors: 0, last_error: null, details: d };
    const passStart = passStartOf([src], T0 + 233.4)!; // the message's t minus its position
    expect(passStart).toBeCloseTo(T0 + 150);
    expect(formatReplayTime(T0 + 160, passStart, d)).toBe('0:10.0, loop 2');
    expect(formatReplayTime(T0 + 10, passStart, d)).toBe('0:10.0, loop 1');
    expect(formatReplayTime(T0 + 10, T0, { ...d, loop: false, loop_number: 1, position_s: 20 })).toBe('0:10.0');
  });
});

describe('battery and units', () => {
  it('the PDH / PDP voltage, not a motor controller\'s', () => {
    const pdh = device({ device_type: 8, device_number: 1, apis: [api({ signals: { voltage: 12.34 }, units: { voltage: 'V' } })] });
    pdh.key = 'can_s0/8/5/1';
    const spark = device({ apis: [api({ signals: { voltage: 11.0 }, units: { voltage: 'V' } })] });
    expect(batteryVoltage([spark, pdh])).toMatchObject({ text: '12.3 V', tone: 'ok' });
    expect(batteryVoltage([spark])).toBeNull();
    expect(batteryVoltage([{ ...pdh, apis: [api({ signals: { voltage: 6.5 } })] }])?.tone).toBe('crit');
  });
  it('"31 °C", not "31 C"', () => {
    expect(formatUnit('C')).toBe('°C');
    expect(formatSignal(31, 'C')).toBe('31 °C');
    expect(formatSignal(2.5, 'rot/s')).toBe('2.500 rot/s');
    expect(formatSignal(true)).toBe('true');
  });
});
