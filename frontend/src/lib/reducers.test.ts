import { describe, expect, it } from 'vitest';
import type { Device, DeviceApi, DeviceApiPatch, DevicePatch } from './protocol';
import {
  addLocalEvent,
  fillEventGap,
  applyHello,
  applyApiPatch,
  applyDelta,
  applyDevicePatch,
  applyFrames,
  applySnapshot,
  emptyFrames,
  emptyTelemetry,
  frameKey,
  isSeqGap,
  MAX_EVENTS,
  pruneFrames,
} from './reducers';
import { alarm, api, bus, delta, device, event, frameRow, framesMsg, match, snapshot, T0 } from '../test/fixtures';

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

  it('replaces the robot state but keeps the event history (never a shrinking list)', () => {
    const hello = { type: 'hello' as const, server: 'canwatch', version: '0', protocol: 2, spec_revision: 'x', delta_hz: 10, instance: 'run-a' };
    let s = applyHello(emptyTelemetry(), hello);
    const held = Array.from({ length: 6 }, (_, i) => event(i + 1));
    s = applySnapshot(s, snapshot({ devices: [device({ device_number: 1 })], events: held }));
    expect(s.instance).toBe('run-a');
    // reconnect to the same run: the snapshot's newest events overlap what we hold
    s = applySnapshot(s, snapshot({ seq: 7, devices: [device({ device_number: 2 })], events: [event(5), event(6), event(7)] }));
    expect([...s.devices.keys()]).toEqual(['can_s0/2/5/2']);
    expect(s.events.map((e) => e.seq)).toEqual([1, 2, 3, 4, 5, 6, 7]);
    expect(s.eventGap).toBeNull();
    expect(s.seq).toBe(7);
  });

  it('flags the events a reconnect snapshot does not cover, and fills them from REST', () => {
    let s = applySnapshot(emptyTelemetry(), snapshot({ events: [event(1), event(2)] }));
    s = applySnapshot(s, snapshot({ seq: 3, events: [event(300), event(301)] }));
    expect(s.eventGap).toEqual({ afterSeq: 2, afterT: event(2).t, beforeSeq: 300 });
    s = fillEventGap(s, [event(2), event(3), event(4), event(300)]);
    expect(s.events.map((e) => e.seq)).toEqual([1, 2, 3, 4, 300, 301]);
    expect(s.eventGap).toBeNull();
  });

  it('a restarted server (another instance): the old run is kept below, numbered under 0', () => {
    const hello = (instance: string) => ({ type: 'hello' as const, server: 'canwatch', version: '0', protocol: 2, spec_revision: 'x', delta_hz: 10, instance });
    let s = applySnapshot(applyHello(emptyTelemetry(), hello('a')), snapshot({ events: [event(1), event(2), event(3)] }));
    s = applySnapshot(applyHello(s, hello('b')), snapshot({ seq: 1, events: [event(1, { message: 'new run' })] }));
    expect(s.events.map((e) => [e.seq, e.session ?? 'now'])).toEqual([
      [-3, 'previous'],
      [-2, 'previous'],
      [-1, 'previous'],
      [1, 'now'],
    ]);
    expect(s.instance).toBe('b');
    // the next delta's events still go after
    s = applyDelta(s, delta(2, { events: [event(2)] }));
    expect(s.events.at(-1)!.seq).toBe(2);
  });

  it('the dashboard\'s own events sort after what it holds and survive a resync', () => {
    let s = applySnapshot(emptyTelemetry(), snapshot({ events: [event(1), event(2)] }));
    const e = { t: T0, bus: '', kind: 'reconnected', severity: 'info' as const, message: 'Reconnected', device: null, match: null };
    s = addLocalEvent(s, e);
    s = addLocalEvent(s, e);
    expect(s.events.map((x) => x.seq)).toEqual([1, 2, 2.5, 2.75]);
    s = applyDelta(s, delta(2, { events: [event(3)] }));
    s = applySnapshot(s, snapshot({ seq: 9, events: [event(2), event(3)] }));
    expect(s.events.map((x) => x.seq)).toEqual([1, 2, 2.5, 2.75, 3]);
  });

  it('keeps the per-bus clocks of every message', () => {
    let s = applySnapshot(emptyTelemetry(), snapshot({ clocks: { can_s0: T0, can_s1: T0 - 1 } }));
    expect(s.clocks.get('can_s1')).toBe(T0 - 1);
    s = applyDelta(s, delta(2, { clocks: { can_s0: T0 + 0.1, can_s1: T0 - 0.9 } }));
    expect(s.clocks.get('can_s0')).toBe(T0 + 0.1);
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
    const src = { name: 'replay', kind: 'replay', status: 'active' as const, frames: 1, bad_lines: 0, errors: 0, last_error: null, details: null };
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

/** What the server sends: the fields of `next` that differ from `prev` (live/delta.py's device_patch). */
function diffApi(prev: DeviceApi, next: DeviceApi): DeviceApiPatch {
  const out: Record<string, unknown> = { api_id: next.api_id };
  for (const [k, v] of Object.entries(next)) {
    if (k === 'signals' || k === 'units') {
      const before = prev[k] as Record<string, unknown>;
      const now = v as Record<string, unknown>;
      const named: Record<string, unknown> = {};
      for (const [n, x] of Object.entries(now)) if (before[n] !== x) named[n] = x;
      for (const n of Object.keys(before)) if (!(n in now)) named[n] = null;
      if (Object.keys(named).length) out[k] = named;
    } else if (JSON.stringify((prev as unknown as Record<string, unknown>)[k]) !== JSON.stringify(v)) out[k] = v;
  }
  return out as unknown as DeviceApiPatch;
}

function diffDevice(prev: Device, next: Device): DevicePatch {
  const out: Record<string, unknown> = { key: next.key };
  for (const [k, v] of Object.entries(next)) {
    if (k === 'apis') {
      const before = new Map(prev.apis.map((a) => [a.api_id, a]));
      const apis = next.apis
        .map((a) => (before.has(a.api_id) ? diffApi(before.get(a.api_id)!, a) : a))
        .filter((a) => Object.keys(a).length > 1);
      if (apis.length) out.apis = apis;
    } else if (JSON.stringify((prev as unknown as Record<string, unknown>)[k]) !== JSON.stringify(v)) out[k] = v;
  }
  return out as unknown as DevicePatch;
}

describe('device patches', () => {
  const before = device({
    apis: [
      api({ api_id: 0x60, signals: { applied_output: 0.1, faults: 0 }, units: { applied_output: '%' } }),
      api({ api_id: 0x61, signals: { velocity: 0, temperature: 30 } }),
    ],
  });
  const after = device({
    status: 'offline',
    frames: 1500,
    last_seen: T0 + 1,
    name: 'left drive',
    apis: [
      api({ api_id: 0x60, frames: 150, signals: { applied_output: 0.5 }, units: {} }), // faults gone
      api({ api_id: 0x61, signals: { velocity: 120.5, temperature: 30, current: 4 }, last_data: 'ff' }),
      api({ api_id: 0x62, frames: 1, signals: { position: 3 } }), // a new api, in full
    ],
  });

  it('a patch over the snapshot entry equals the full entry', () => {
    const patch = diffDevice(before, after);
    expect(patch).not.toHaveProperty('model'); // unchanged fields stay out
    expect(applyDevicePatch(before, patch)).toEqual({ value: after, unknown: 0, missingBase: false });
  });

  it('merges apis by api_id and keeps them sorted, a new one added whole', () => {
    const patch: DevicePatch = { key: before.key, apis: [api({ api_id: 0x5f }), { api_id: 0x61, frames: 7 }] };
    const r = applyDevicePatch(before, patch).value;
    expect(r.apis.map((a) => a.api_id)).toEqual([0x5f, 0x60, 0x61]);
    expect(r.apis[2]).toEqual({ ...before.apis[1], frames: 7 });
    expect(r.apis[1]).toBe(before.apis[0]); // untouched api keeps its identity
  });

  it('merges signals by name; null removes one', () => {
    const r = applyApiPatch(before.apis[0], { api_id: 0x60, signals: { faults: null, applied_output: 1 } });
    expect(r.value.signals).toEqual({ applied_output: 1 });
    expect(r.value.units).toEqual({ applied_output: '%' });
  });

  it('applies patches in a delta, leaving the input state alone', () => {
    const s1 = applySnapshot(emptyTelemetry(), snapshot({ devices: [before, device({ device_number: 3 })] }));
    const s2 = applyDelta(s1, delta(2, { device_patches: [diffDevice(before, after)] }));
    expect(s2.devices.get(before.key)).toEqual(after);
    expect(s1.devices.get(before.key)).toBe(before);
    expect(s2.devices.get('can_s0/2/5/3')).toBe(s1.devices.get('can_s0/2/5/3'));
    expect(s2.needsResync).toBe(false);
  });

  it('ignores and counts fields it does not know (a newer server)', () => {
    const s1 = applySnapshot(emptyTelemetry(), snapshot({ devices: [before] }));
    const patch = { key: before.key, frames: 5, brownout: true, apis: [{ api_id: 0x60, crc: 1 }] } as unknown as DevicePatch;
    const s2 = applyDelta(s1, delta(2, { device_patches: [patch] }));
    expect(s2.devices.get(before.key)).toEqual({ ...before, frames: 5 });
    expect(s2.unknownPatchFields).toBe(2);
    expect(s2.needsResync).toBe(false);
  });

  it('asks for a resync when a patch has no base: an unknown device or a partial new api', () => {
    const s1 = applySnapshot(emptyTelemetry(), snapshot({ devices: [before] }));
    const lost = applyDelta(s1, delta(2, { device_patches: [{ key: 'can_s0/2/5/40', frames: 1 }] }));
    expect(lost.needsResync).toBe(true);
    expect(lost.devices.has('can_s0/2/5/40')).toBe(false);
    const partial = applyDelta(s1, delta(2, { device_patches: [{ key: before.key, apis: [{ api_id: 0x70, frames: 1 }] }] }));
    expect(partial.needsResync).toBe(true);
    // the snapshot that answers clears it
    expect(applySnapshot(lost, snapshot({ devices: [before] })).needsResync).toBe(false);
  });
});

describe('frame row patches', () => {
  it('merges a patch row over the held row; a new row must come whole', () => {
    let s = applyFrames(emptyFrames(), framesMsg([frameRow({ id: 1 })]));
    s = applyFrames(s, framesMsg([{ bus: 'can_s0', id: 1, extended: true, count: 7, data: 'ff' }]));
    expect(s.rows.get(frameKey(frameRow({ id: 1 })))).toEqual(frameRow({ id: 1, count: 7, data: 'ff' }));
    const lost = applyFrames(s, framesMsg([{ bus: 'can_s0', id: 2, extended: true, count: 1 }]));
    expect(lost.rows.size).toBe(1);
    expect(lost.missingRows).toBe(1);
  });

  it('a pruned row stays the base of the next patch and comes back', () => {
    let s = applyFrames(emptyFrames(), framesMsg([frameRow({ id: 1, last_t: T0 })]));
    s = pruneFrames(s, T0 + 12, () => 10);
    expect(s.rows.size).toBe(0);
    s = applyFrames(s, framesMsg([{ bus: 'can_s0', id: 1, extended: true, last_t: T0 + 20, count: 2 }]));
    expect(s.rows.get(frameKey(frameRow({ id: 1 })))).toEqual(frameRow({ id: 1, last_t: T0 + 20, count: 2 }));
    expect(s.gone.size).toBe(0);
    expect(s.missingRows).toBe(0);
  });
});
