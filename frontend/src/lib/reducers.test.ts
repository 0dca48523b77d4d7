import { describe, expect, it } from 'vitest';
import {
  applyDelta,
  applyFrames,
  applySnapshot,
  emptyFrames,
  emptyTelemetry,
  frameKey,
  isSeqGap,
  MAX_EVENTS,
  pruneFrames,
} from './reducers';
import { alarm, bus, delta, device, event, frameRow, framesMsg, match, snapshot, T0 } from '../test/fixtures';

describe('applySnapshot', () => {
  it('indexes devices by key, buses by name, match by bus', () => {
    const s = applySnapshot(
      emptyTelemetry(),
      snapshot({
        devices: [device({ device_number: 1 }), device({ device_number: 2 })],
        buses: [bus(), bus({ name: 'can_s1' })],
        match: [match(), match({ bus: 'can_s1' })],
      }),
    );
    expect([...s.devices.keys()]).toEqual(['can_s0/2/5/1', 'can_s0/2/5/2']);
    expect([...s.buses.keys()]).toEqual(['can_s0', 'can_s1']);
    expect([...s.match.keys()]).toEqual(['can_s0', 'can_s1']);
    expect(s.seq).toBe(1);
    expect(s.t).toBe(T0);
  });

  it('replaces everything, events included (a snapshot is the whole truth)', () => {
    let s = applySnapshot(emptyTelemetry(), snapshot({ devices: [device({ device_number: 1 })], events: [event(1)] }));
    s = applySnapshot(s, snapshot({ seq: 7, devices: [device({ device_number: 2 })], events: [event(9)] }));
    expect([...s.devices.keys()]).toEqual(['can_s0/2/5/2']);
    expect(s.events.map((e) => e.seq)).toEqual([9]);
    expect(s.seq).toBe(7);
  });

  it('keeps events oldest first whatever order they come in', () => {
    const s = applySnapshot(emptyTelemetry(), snapshot({ events: [event(3), event(1), event(2)] }));
    expect(s.events.map((e) => e.seq)).toEqual([1, 2, 3]);
  });
});

describe('applyDelta', () => {
  it('snapshot then deltas reconstruct the server state', () => {
    let s = applySnapshot(
      emptyTelemetry(),
      snapshot({
        devices: [device({ device_number: 1 }), device({ device_number: 2 })],
        alarms: [],
        events: [event(1)],
      }),
    );
    s = applyDelta(
      s,
      delta(2, {
        devices: [device({ device_number: 2, status: 'offline', frames_per_s: 0 })],
        alarms: [alarm({ key: 'device_offline:can_s0/2/5/2' })],
        events: [event(2, { severity: 'critical' })],
      }),
    );
    s = applyDelta(s, delta(3, { devices: [device({ device_number: 3 })], buses: [bus({ frames_per_s: 10 })] }));
    s = applyDelta(s, delta(4, { match: [match({ mode: 'autonomous', autonomous: true })], alarms: [] }));

    expect([...s.devices.keys()].sort()).toEqual(['can_s0/2/5/1', 'can_s0/2/5/2', 'can_s0/2/5/3']);
    expect(s.devices.get('can_s0/2/5/2')?.status).toBe('offline');
    expect(s.buses.get('can_s0')?.frames_per_s).toBe(10);
    expect(s.match.get('can_s0')?.mode).toBe('autonomous');
    expect(s.alarms).toEqual([]); // [] clears, as a complete active list
    expect(s.events.map((e) => e.seq)).toEqual([1, 2]);
    expect(s.seq).toBe(4);
    expect(s.t).toBeCloseTo(T0 + 0.3);
  });

  it('alarms null keeps the list; a list replaces it wholesale', () => {
    let s = applySnapshot(emptyTelemetry(), snapshot({ alarms: [alarm()] }));
    const before = s.alarms;
    s = applyDelta(s, delta(2, { alarms: null }));
    expect(s.alarms).toBe(before);
    s = applyDelta(s, delta(3, { alarms: [alarm({ key: 'b' }), alarm({ key: 'c' })] }));
    expect(s.alarms.map((a) => a.key)).toEqual(['b', 'c']);
  });

  it('keeps the identity of collections a delta did not touch', () => {
    const s1 = applySnapshot(emptyTelemetry(), snapshot());
    const s2 = applyDelta(s1, delta(2, { devices: [device({ frames: 2 })] }));
    expect(s2.devices).not.toBe(s1.devices);
    expect(s2.buses).toBe(s1.buses);
    expect(s2.match).toBe(s1.match);
    expect(s2.events).toBe(s1.events);
    expect(s1.devices.get('can_s0/2/5/12')?.frames).toBe(1000); // input not mutated
  });

  it('appends events keeping the newest MAX_EVENTS and skips ones already held', () => {
    let s = applySnapshot(emptyTelemetry(), snapshot({ events: [event(1), event(2)] }));
    s = applyDelta(s, delta(2, { events: [event(2), event(3)] }));
    expect(s.events.map((e) => e.seq)).toEqual([1, 2, 3]);
    const many = Array.from({ length: MAX_EVENTS + 50 }, (_, i) => event(10 + i));
    s = applyDelta(s, delta(3, { events: many }));
    expect(s.events).toHaveLength(MAX_EVENTS);
    expect(s.events[0]!.seq).toBe(10 + 50);
    expect(s.events.at(-1)!.seq).toBe(10 + MAX_EVENTS + 49);
  });

  it('replaces sources when present (the complete list), keeps them when left out', () => {
    const src = { name: 'replay', kind: 'replay', status: 'active' as const, frames: 1, bad_lines: 0, errors: 0, last_error: null };
    let s = applySnapshot(emptyTelemetry(), snapshot({ sources: [src, { ...src, name: 'can0' }] }));
    s = applyDelta(s, delta(2, { sources: [{ ...src, status: 'stopped' }] }));
    expect(s.sources).toEqual([{ ...src, status: 'stopped' }]);
    const same = applyDelta(s, delta(3));
    expect(same.sources).toBe(s.sources);
  });

  it('replaces a folded event (same seq, bigger count) in place', () => {
    let s = applySnapshot(emptyTelemetry(), snapshot({ events: [event(1), event(2, { count: 1 })] }));
    s = applyDelta(s, delta(2, { events: [event(2, { count: 5 }), event(3)] }));
    expect(s.events.map((e) => [e.seq, e.count ?? 1])).toEqual([
      [1, 1],
      [2, 5],
      [3, 1],
    ]);
    const again = applyDelta(s, delta(3, { events: [event(3, { count: 2 }), event(3, { count: 3 })] }));
    expect(again.events.at(-1)?.count).toBe(3);
    expect(again.events).toHaveLength(3);
  });

  it('keeps the last log time when a delta has none (null before the first frame)', () => {
    let s = applySnapshot(emptyTelemetry(), snapshot({ t: T0 }));
    s = applyDelta(s, delta(2, { t: null }));
    expect(s.t).toBe(T0);
  });
});

describe('isSeqGap', () => {
  it('accepts consecutive deltas', () => {
    expect(isSeqGap(1, { type: 'delta', seq: 2 })).toBe(false);
  });
  it('flags a skipped or repeated seq', () => {
    expect(isSeqGap(1, { type: 'delta', seq: 3 })).toBe(true);
    expect(isSeqGap(5, { type: 'delta', seq: 5 })).toBe(true);
  });
  it('flags a delta before any snapshot', () => {
    expect(isSeqGap(null, { type: 'delta', seq: 1 })).toBe(true);
  });
  it('never flags a snapshot (it restarts the count)', () => {
    expect(isSeqGap(1, { type: 'snapshot', seq: 9 })).toBe(false);
  });
});

describe('frames', () => {
  it('merges changed rows by bus + id and keeps the others', () => {
    let s = applyFrames(emptyFrames(), framesMsg([frameRow({ id: 1 }), frameRow({ id: 2 })]));
    s = applyFrames(s, framesMsg([frameRow({ id: 2, count: 99 }), frameRow({ id: 2, bus: 'can_s1' })], T0 + 1));
    expect(s.rows.size).toBe(3);
    expect(s.rows.get(frameKey({ bus: 'can_s0', id: 2, extended: true }))?.count).toBe(99);
    expect(s.t).toBe(T0 + 1);
  });

  it('does not confuse an 11-bit id with the same 29-bit number', () => {
    const s = applyFrames(emptyFrames(), framesMsg([frameRow({ id: 0x100 }), frameRow({ id: 0x100, extended: false })]));
    expect(s.rows.size).toBe(2);
  });

  it('prunes rows silent for longer than their limit, keeping identity otherwise', () => {
    const s = applyFrames(emptyFrames(), framesMsg([frameRow({ id: 1, last_t: T0 }), frameRow({ id: 2, last_t: T0 + 9 })]));
    const kept = pruneFrames(s, T0 + 9, () => 10);
    expect(kept).toBe(s);
    const pruned = pruneFrames(s, T0 + 12, () => 10);
    expect([...pruned.rows.values()].map((r) => r.id)).toEqual([2]);
  });
});
