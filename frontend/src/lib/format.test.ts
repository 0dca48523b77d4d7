import { describe, expect, it } from 'vitest';
import ids from '../../../shared/frc/ids.json';
import {
  changedBytes,
  deviceKey,
  deviceName,
  formatAge,
  formatCount,
  formatHex,
  formatId,
  formatMatch,
  formatMatchContext,
  formatMatchShort,
  formatMatchTime,
  formatPercent,
  formatPeriod,
  formatRate,
  formatTimeOfDay,
  heartbeatDate,
  hexBytes,
  modeLabel,
  resolveHeartbeatYear,
} from './format';
import { broadcastName, deviceTypeName, manufacturerName, tournamentName, tournamentShort } from './spec';
import { match } from '../test/fixtures';

describe('shared spec tables', () => {
  it('names come from shared/frc/ids.json', () => {
    for (const m of ids.manufacturers) expect(manufacturerName(m.value)).toBe(m.name);
    for (const t of ids.device_types) expect(deviceTypeName(t.value)).toBe(t.name);
    expect(manufacturerName(5)).toBe('REV Robotics');
    expect(deviceTypeName(2)).toBe('Motor Controller');
    expect(broadcastName(5)).toBe('Heartbeat');
  });
  it('unknown values read "Reserved (N)" like the backend', () => {
    expect(manufacturerName(200)).toBe('Reserved (200)');
    expect(deviceTypeName(20)).toBe('Reserved (20)');
    expect(tournamentName(6)).toBe('Reserved (6)');
  });
  it('tournament short names P / Q / E', () => {
    expect([0, 1, 2, 3].map(tournamentShort)).toEqual(['', 'P', 'Q', 'E']);
  });
});

describe('match', () => {
  it('formats type + number + replay', () => {
    expect(formatMatch({ tournament_type: 2, match_number: 42, replay_number: 1 })).toBe('Qual 42 r1');
    expect(formatMatch({ tournament_type: 1, match_number: 3, replay_number: 0 })).toBe('Practice 3');
    expect(formatMatch({ tournament_type: 3, match_number: 7 })).toBe('Elim 7');
    expect(formatMatch({ tournament_type: 0, match_number: 0, replay_number: 0 })).toBe('—');
    expect(formatMatch(null)).toBe('—');
    expect(formatMatch({ tournament_type: 5, match_number: 2 })).toBe('Reserved (5) 2');
  });
  it('short form for alarm lines', () => {
    expect(formatMatchShort({ tournament_type: 2, match_number: 42 })).toBe('Q42');
    expect(formatMatchShort({ tournament_type: 2, match_number: 42, replay_number: 2 })).toBe('Q42r2');
    expect(formatMatchShort({ tournament_type: 0, match_number: 0 })).toBe('');
  });
  it('match time: 255 (outside a match) is a dash', () => {
    expect(formatMatchTime(255)).toBe('—');
    expect(formatMatchTime(135)).toBe('2:15');
    expect(formatMatchTime(9)).toBe('0:09');
    expect(formatMatchTime(0)).toBe('0:00');
    expect(formatMatchTime(null)).toBe('—');
  });
  it('match context for alarms', () => {
    expect(formatMatchContext({ mode: 'teleop', match_number: 42, match_time: 45, tournament_type: 2 })).toBe(
      'Q42 teleop T-45 s',
    );
    expect(formatMatchContext({ mode: 'autonomous', match_number: 0, match_time: 255, tournament_type: 0 })).toBe('auto');
    expect(formatMatchContext(null)).toBe('');
  });
  it('mode labels', () => {
    expect(modeLabel('disabled')).toBe('DISABLED');
    expect(modeLabel('autonomous')).toBe('AUTO');
    expect(modeLabel('teleop')).toBe('TELEOP');
    expect(modeLabel('test')).toBe('TEST');
    expect(modeLabel(null)).toBe('—');
  });
});

describe('heartbeat time of day', () => {
  it('unwraps the 6-bit year to the candidate nearest now', () => {
    expect(resolveHeartbeatYear(58, 2026)).toBe(2022);
    expect(resolveHeartbeatYear(60, 2024)).toBe(2024);
    expect(resolveHeartbeatYear(63, 2027)).toBe(2027);
    expect(resolveHeartbeatYear(0, 2028)).toBe(2028);
    expect(resolveHeartbeatYear(63, 2028)).toBe(2027);
  });
  it('reads the fields as UTC with a 0-based month (facts test vector 85 ab b0 7a ...)', () => {
    // 2022, month 1 (Feb), day 12, 16:45:23 UTC
    const m = match({ year: 58, month: 1, day: 12, hour: 16, minute: 45, second: 23, time_utc: null });
    const d = heartbeatDate(m, new Date(Date.UTC(2026, 0, 1)));
    expect(d?.toISOString()).toBe('2022-02-12T16:45:23.000Z');
    // shown in local time, 24 h, fixed width
    expect(formatTimeOfDay(d)).toBe(
      `${String(d!.getHours()).padStart(2, '0')}:${String(d!.getMinutes()).padStart(2, '0')}:${String(d!.getSeconds()).padStart(2, '0')}`,
    );
  });
  it('shows no date while the controller clock is not set', () => {
    expect(heartbeatDate(match({ time_utc: '2021-07-01T17:35:00Z', clock_synced: false }))).toBeNull();
  });
  it("prefers the server's time_utc", () => {
    const d = heartbeatDate(match({ time_utc: '2024-11-03T23:02:28Z', day: 0 }));
    expect(d?.toISOString()).toBe('2024-11-03T23:02:28.000Z');
  });
  it('no date from impossible fields (clock not set yet)', () => {
    expect(heartbeatDate(match({ day: 0 }))).toBeNull();
    expect(heartbeatDate(match({ month: 12 }))).toBeNull();
    expect(formatTimeOfDay(null)).toBe('—');
  });
});

describe('numbers', () => {
  it('ages', () => {
    expect(formatAge(340)).toBe('340 ms');
    expect(formatAge(2400)).toBe('2.4 s');
    expect(formatAge(12_300)).toBe('12 s');
    expect(formatAge(184_000)).toBe('3 min 04 s');
    expect(formatAge(3_720_000)).toBe('1 h 02 min');
    expect(formatAge(null)).toBe('—');
    expect(formatAge(-5)).toBe('0 ms');
  });
  it('rates, periods, percent, counts', () => {
    expect(formatRate(49.84)).toBe('49.8/s');
    expect(formatRate(1234.4)).toBe('1234/s');
    expect(formatRate(null)).toBe('—');
    expect(formatPeriod(20)).toBe('20.0 ms');
    expect(formatPeriod(1000)).toBe('1.00 s');
    expect(formatPercent(0.3456)).toBe('34.6 %');
    expect(formatCount(1234567)).toBe('1,234,567');
    expect(formatCount(999)).toBe('999');
    expect(formatCount(-1000)).toBe('-1,000');
  });
});

describe('hex', () => {
  it('bytes and ids', () => {
    expect(hexBytes('b84e0ebc000000ff')).toEqual(['B8', '4E', '0E', 'BC', '00', '00', '00', 'FF']);
    expect(formatHex('b84e0e')).toBe('B8 4E 0E');
    expect(hexBytes('')).toEqual([]);
    expect(formatId(0x01011840, true)).toBe('0x01011840');
    expect(formatId(0x1f, false)).toBe('0x01F');
  });
  it('changed bytes between payloads', () => {
    expect(changedBytes('00112233', '00112299')).toEqual([3]);
    expect(changedBytes('0011', '001122')).toEqual([2]);
    expect(changedBytes(null, '0011')).toEqual([]);
  });
});

describe('device names', () => {
  const ref = { bus: 'can_s0', device_type: 2, manufacturer: 5, device_number: 12 };
  it('roster name first, then model + number, then table names', () => {
    expect(deviceName({ ...ref, name: 'Left drive front' }, 'SPARK MAX')).toBe('Left drive front');
    expect(deviceName(ref, 'SPARK MAX')).toBe('SPARK MAX 12');
    expect(deviceName(ref)).toBe('REV Robotics Motor Controller 12');
    expect(deviceName({ ...ref, name: '  ' }, null)).toBe('REV Robotics Motor Controller 12');
  });
  it('device key as the backend builds it', () => {
    expect(deviceKey(ref)).toBe('can_s0/2/5/12');
  });
});
