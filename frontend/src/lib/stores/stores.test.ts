import { describe, expect, it, vi } from 'vitest';
import { testApp } from '../../test/app';
import { alarm, bus, delta, device, frameRow, framesMsg, match, snapshot, T0 } from '../../test/fixtures';

describe('App stores', () => {
  it('publishes reduced state once per flush, keeping untouched collections', () => {
    const { app, feed } = testApp();
    expect(app.telemetry.ready).toBe(false);
    feed(snapshot({ devices: [device({ device_number: 1 })] }));
    expect(app.telemetry.ready).toBe(true);
    const buses = app.telemetry.buses;
    feed(delta(2, { devices: [device({ device_number: 2 })] }));
    expect(app.telemetry.devices.size).toBe(2);
    expect(app.telemetry.buses).toBe(buses);
  });

  it('several messages before a flush publish only the final state', () => {
    const { app } = testApp();
    app.handleMessage(snapshot());
    app.handleMessage(delta(2, { devices: [device({ status: 'offline' })] }));
    expect(app.telemetry.devices.size).toBe(0); // nothing published yet
    app.flushNow();
    expect(app.telemetry.devices.get('can_s0/2/5/12')?.status).toBe('offline');
  });

  it('estimates log now on the client clock since the last message', () => {
    const { app, clock, feed } = testApp();
    feed(snapshot({ t: T0 }));
    expect(app.telemetry.logNow(clock.now + 500)).toBeCloseTo(T0 + 0.5);
  });

  it('counts active critical alarms; the banner holds them until acknowledged', () => {
    const { app, feed } = testApp();
    feed(snapshot({ alarms: [alarm(), alarm({ key: 'w', severity: 'warning' })] }));
    expect(app.telemetry.criticalCount).toBe(1);
    expect(app.problems.banner.map((p) => p.id)).toEqual([alarm().key]);
    expect(app.problems.open.map((p) => p.id)).toEqual([alarm().key, 'w']); // the verdict counts both
    app.problems.acknowledge([app.problems.banner[0]!.id]);
    feed(delta(2, { alarms: [alarm(), alarm({ key: 'w', severity: 'warning' })] }));
    expect(app.problems.banner).toEqual([]);
    expect(app.problems.open).toHaveLength(2); // still holding: still a problem
  });

  it('keeps bus history from the windows in published bus updates', () => {
    const { app, feed } = testApp();
    const w = (t: number, frames: number) => ({ t, t_utc: null, utilization: 0.1, frames, error_frames: 0, bus_off: false });
    feed(snapshot({ t: T0, buses: [bus({ window: w(T0 - 1, 4000) })] }));
    feed(delta(2, { t: T0 + 1, buses: [bus({ window: w(T0, 10) })] }));
    expect(app.history.history.get('can_s0')?.framesPerS).toEqual([4000, 10]);
  });


  it('server error messages are kept for display', () => {
    vi.spyOn(console, 'warn').mockImplementation(() => {});
    const { app, feed } = testApp();
    feed({ type: 'error', message: 'bad subscribe message' });
    expect(app.connection.serverError).toBe('bad subscribe message');
  });
});

describe('FramesStore', () => {
  it('subscribes through the client once per bus and drops old rows on a change', () => {
    const { app, feed } = testApp();
    const sub = vi.spyOn(app.client, 'subscribe');
    app.frames.subscribe({ bus: 'can_s0' });
    app.frames.subscribe({ bus: 'can_s0' });
    expect(sub).toHaveBeenCalledTimes(1);
    feed(framesMsg([frameRow({ id: 1 }), frameRow({ id: 2 })]));
    expect(app.frames.rows.size).toBe(2);
    app.frames.subscribe({ bus: 'can_s1' });
    app.flushNow();
    expect(app.frames.rows.size).toBe(0);
    expect(sub).toHaveBeenLastCalledWith({ bus: 'can_s1' });
  });

  it('ignores frames still in flight for the previous subscription', () => {
    const { app, feed } = testApp();
    app.frames.subscribe({ bus: 'can_s1' });
    feed(framesMsg([frameRow({ id: 1 })])); // answers { bus: 'can_s0' }
    app.flushNow();
    expect(app.frames.rows.size).toBe(0);
  });

  it('resubscribes when a patch row has no base (the whole view comes again)', () => {
    const { app, feed } = testApp();
    const sub = vi.spyOn(app.client, 'subscribe');
    app.frames.subscribe({ bus: 'can_s0' });
    feed(framesMsg([{ bus: 'can_s0', id: 9, extended: true, count: 3 }]));
    expect(sub).toHaveBeenCalledTimes(2);
    expect(sub).toHaveBeenLastCalledWith({ bus: 'can_s0' });
  });

  it('ignores frames when not subscribed', () => {
    const { app, feed } = testApp();
    feed(framesMsg([frameRow()]));
    expect(app.frames.rows.size).toBe(0);
  });

  it('pause freezes the rows and their clock; resume jumps to live', () => {
    const { app, clock, feed } = testApp();
    app.frames.subscribe({ bus: 'can_s0' });
    feed(framesMsg([frameRow({ id: 1, count: 1 })], T0));
    app.frames.setPaused(true);
    const frozenNow = app.frames.logNow(clock.now);
    clock.now += 5000;
    feed(framesMsg([frameRow({ id: 1, count: 2 })], T0 + 5));
    expect([...app.frames.rows.values()][0]!.count).toBe(1);
    expect(app.frames.logNow(clock.now)).toBe(frozenNow);
    app.frames.setPaused(false);
    app.flushNow();
    expect([...app.frames.rows.values()][0]!.count).toBe(2);
  });

  it('prunes ids that went silent', () => {
    const { app, clock, feed } = testApp();
    app.frames.subscribe({ bus: 'can_s0' });
    feed(framesMsg([frameRow({ id: 1, last_t: T0 }), frameRow({ id: 2, last_t: T0 })], T0));
    clock.now += 2000;
    feed(framesMsg([frameRow({ id: 2, last_t: T0 + 6 })], T0 + 6));
    expect([...app.frames.rows.values()].map((r) => r.id)).toEqual([2]);
  });
});

describe('match store wiring', () => {
  it('match by bus', () => {
    const { app, feed } = testApp();
    feed(snapshot({ match: [match(), match({ bus: 'can_s1' })] }));
    expect([...app.telemetry.match.keys()]).toEqual(['can_s0', 'can_s1']);
  });
});
