import { describe, expect, it, vi } from 'vitest';
import { appendBusWindows, seedBusHistory, tickLabels } from './bus-history';
import type { LoadWindow } from './protocol';
import { createBatcher } from './batch';
import { fadeAfterS, filterFrames, frameOpacity, goneAfterS } from './frames';
import { freshestMatch, heartbeatStatus } from './match';
import { trackPayloads } from './payloads';
import { tabFromHash } from './tabs';
import { initialTheme } from './theme';
import { visibleRange } from './virtual';
import { api, bus, frameRow, match, T0 } from '../test/fixtures';

describe('heartbeat', () => {
  it('shows the server age while messages arrive on schedule', () => {
    const s = heartbeatStatus(match({ age_ms: 18 }), 1000, 1090, 100);
    expect(s).toMatchObject({ ageMs: 18, estimated: false, late: false });
  });
  it('extrapolates (and says so) once the server is overdue', () => {
    const s = heartbeatStatus(match({ age_ms: 18 }), 1000, 1300, 100);
    expect(s).toMatchObject({ ageMs: 318, estimated: true, late: true });
  });
  it('trusts heartbeat_ok from the server', () => {
    expect(heartbeatStatus(match({ age_ms: 40, heartbeat_ok: false }), 0, 0).late).toBe(true);
    expect(heartbeatStatus(match({ age_ms: 101 }), 0, 0).late).toBe(true);
  });
  it('shows the live heartbeat, then the freshest, when there are several buses', () => {
    const a = match({ bus: 'can_s0', t: T0 - 1, heartbeat_ok: true });
    const b = match({ bus: 'can_s1', t: T0, heartbeat_ok: false, age_ms: 900 });
    const c = match({ bus: 'can_s2', t: T0 - 0.5, heartbeat_ok: true });
    expect(freshestMatch([a, b, c])?.bus).toBe('can_s2');
    expect(freshestMatch([])).toBeNull();
  });
});

describe('frames view rules', () => {
  it('fades after 3 periods (at least 1 s) and goes 4 s later', () => {
    expect(fadeAfterS({ period_ms: 20 })).toBe(1);
    expect(fadeAfterS({ period_ms: 1000 })).toBe(3);
    expect(goneAfterS({ period_ms: null })).toBe(5);
    expect(frameOpacity({ period_ms: 20, last_t: T0 }, T0 + 0.5)).toBe(1);
    expect(frameOpacity({ period_ms: 20, last_t: T0 }, T0 + 3)).toBeLessThan(1);
    expect(frameOpacity({ period_ms: 20, last_t: T0 }, T0 + 100)).toBe(0.3);
  });
  it('filters by manufacturer, device number and id text; sorts by id', () => {
    const rows = [
      frameRow({ id: (2 << 24) | (5 << 16) | 12 }),
      frameRow({ id: (2 << 24) | (4 << 16) | 12 }),
      frameRow({ id: (2 << 24) | (5 << 16) | 3 }),
      frameRow({ id: 0x123, extended: false }),
    ];
    const f = { bus: '', manufacturer: '', device: '', idText: '' };
    expect(filterFrames(rows, { ...f, manufacturer: '5' }).map((r) => r.id & 0x3f)).toEqual([3, 12]);
    expect(filterFrames(rows, { ...f, device: '12' })).toHaveLength(2);
    expect(filterFrames(rows, { ...f, idText: '0x123' }).map((r) => r.id)).toEqual([0x123]);
    expect(filterFrames(rows, f).map((r) => r.extended)).toEqual([false, true, true, true]);
  });
});

describe('bus history', () => {
  const win = (t: number, over: Partial<LoadWindow> = {}): LoadWindow => ({
    t,
    t_utc: null,
    utilization: 0.5,
    frames: 100,
    error_frames: 0,
    bus_off: false,
    ...over,
  });
  it('appends each closed window once, by its start, bounded to 10 minutes', () => {
    let h = appendBusWindows(new Map(), [bus({ window: win(T0) })]);
    h = appendBusWindows(h, [bus({ window: win(T0) })]); // the same window again
    expect(h.get('can_s0')?.t).toEqual([T0]);
    for (let i = 1; i <= 20; i++) h = appendBusWindows(h, [bus({ window: win(T0 + i, { utilization: 0.25 }) })], 10);
    const s = h.get('can_s0')!;
    expect(s.t[0]).toBe(T0 + 11);
    expect(s.t).toHaveLength(10);
    expect(s.utilization.at(-1)).toBe(25);
    h = appendBusWindows(h, [bus({ window: win(T0 - 100) })]); // log time went back: a new replay
    expect(h.get('can_s0')?.t).toEqual([T0 - 100]);
  });
  it('keeps identity when nothing was added', () => {
    const h = appendBusWindows(new Map(), [bus({ window: win(T0) })]);
    expect(appendBusWindows(h, [bus({ window: win(T0) })])).toBe(h);
    expect(appendBusWindows(h, [bus({ window: null })])).toBe(h);
  });
  it("starts from the server's history, keeping newer windows held here", () => {
    let h = appendBusWindows(new Map(), [bus({ window: win(T0 + 5) })]);
    h = seedBusHistory(h, [
      { bus: 'can_s0', interval_s: 1, windows: [win(T0 + 3, { error_frames: 2 }), win(T0 + 4, { bus_off: true })], dropped: 0 },
    ]);
    const s = h.get('can_s0')!;
    expect(s.t).toEqual([T0 + 3, T0 + 4, T0 + 5]);
    expect(s.errorFrames).toEqual([2, 0, 0]);
    expect(s.busOff).toEqual([false, true, false]);
  });
  it('labels ticks in one unit per axis', () => {
    expect(tickLabels([-90, -60, -30, 0], 30)).toEqual(['-90 s', '-60 s', '-30 s', 'now']);
    expect(tickLabels([-480, -240, 0], 240)).toEqual(['-8 min', '-4 min', 'now']);
    expect(tickLabels([-120, -60, 0], 60)).toEqual(['-2 min', '-1 min', 'now']);
  });
});

describe('payload tracking (device detail)', () => {
  it('marks bytes that changed since the previous payload seen', () => {
    let p = trackPayloads(new Map(), [api({ last_data: '0011' })]);
    expect(p.get(0x61)).toEqual({ current: '0011', previous: null, changed: [] });
    const same = trackPayloads(p, [api({ last_data: '0011' })]);
    expect(same).toBe(p);
    p = trackPayloads(p, [api({ last_data: '0012' })]);
    expect(p.get(0x61)).toEqual({ current: '0012', previous: '0011', changed: [1] });
  });
});

describe('windowing', () => {
  it('renders only rows near the viewport', () => {
    expect(visibleRange(0, 300, 30, 1000, 2)).toEqual({ start: 0, end: 12, padTop: 0, padBottom: 988 * 30 });
    const r = visibleRange(3000, 300, 30, 1000, 2);
    expect([r.start, r.end]).toEqual([98, 112]);
    expect(visibleRange(0, 300, 30, 0)).toEqual({ start: 0, end: 0, padTop: 0, padBottom: 0 });
  });
});

describe('batching', () => {
  it('one flush per animation frame however many changes', () => {
    let cb: (() => void) | null = null;
    const flush = vi.fn();
    const b = createBatcher(flush, 250, {
      requestFrame: (f) => ((cb = f), 1),
      cancelFrame: () => {},
      setTimer: () => 0,
      clearTimer: () => {},
    });
    b.schedule();
    b.schedule();
    b.schedule();
    expect(flush).not.toHaveBeenCalled();
    cb!();
    expect(flush).toHaveBeenCalledTimes(1);
    b.schedule();
    cb!();
    expect(flush).toHaveBeenCalledTimes(2);
  });
  it('falls back to a timer when animation frames stop (hidden tab)', () => {
    vi.useFakeTimers();
    const flush = vi.fn();
    const b = createBatcher(flush, 250, { requestFrame: () => 1, cancelFrame: () => {} });
    b.schedule();
    vi.advanceTimersByTime(250);
    expect(flush).toHaveBeenCalledTimes(1);
    vi.useRealTimers();
  });
});

describe('navigation and theme', () => {
  it('tab from the URL hash, Alarms by default', () => {
    expect(tabFromHash('#devices')).toBe('devices');
    expect(tabFromHash('#/frames')).toBe('frames');
    expect(tabFromHash('')).toBe('alarms');
    expect(tabFromHash('#nope')).toBe('alarms');
  });
  it('stored theme wins, then prefers-color-scheme, else dark', () => {
    expect(initialTheme('light', false)).toBe('light');
    expect(initialTheme('dark', true)).toBe('dark');
    expect(initialTheme(null, true)).toBe('light');
    expect(initialTheme(null, false)).toBe('dark');
  });
});
