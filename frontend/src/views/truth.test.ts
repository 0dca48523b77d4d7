/** Issue 16 in the views: the stale state, the reconnect event, the verdict, recordings. */
import { fireEvent, render, screen, waitFor, within } from '@testing-library/svelte';
import { flushSync } from 'svelte';
import { describe, expect, it, vi } from 'vitest';
import Alarms from './Alarms.svelte';
import Devices from './Devices.svelte';
import Verdict from './Verdict.svelte';
import RecordingsList from '../components/RecordingsList.svelte';
import type { RecordingControlState } from '../components/RecordingControl.svelte';
import { appContext } from '../lib/stores/app.svelte';
import { ACKS_KEY } from '../lib/stores/problems.svelte';
import type { HelloMsg } from '../lib/protocol';
import { testApp } from '../test/app';
import { FORMATS, recording } from '../test/recordings';
import { alarm, delta, device, event, match, snapshot, T0 } from '../test/fixtures';

const hello = (instance: string): HelloMsg => ({
  type: 'hello',
  server: 'canwatch',
  version: '0',
  protocol: 2,
  spec_revision: 'x',
  delta_hz: 10,
  instance,
});

function disconnect(app: ReturnType<typeof testApp>['app']): void {
  flushSync(() => {
    app.connection.info = { state: 'closed', attempt: 1, retryInMs: 1000, lastError: 'closed (1006)', url: 'ws://x/ws' };
  });
  app.telemetry.markDisconnected();
}

describe('stale: the server went away', () => {
  it('devices read "unknown", not online; alarms "unknown", not "No active alarms"', () => {
    const { app, clock, feed } = testApp();
    feed(snapshot({ devices: [device({ name: 'Intake' })] }));
    render(Devices, { context: appContext(app) });
    render(Alarms, { context: appContext(app) });
    expect(screen.getByTestId('device-status')).toHaveTextContent('online');
    expect(screen.getByTestId('alarms-clear')).toBeInTheDocument();
    disconnect(app);
    flushSync(() => clock.now += 35_000);
    flushSync(() => app.clock.set(clock.now));
    expect(app.live.text).toBe('Disconnected: showing data from ' + app.live.text.slice(32, 40) + ' (35 s ago)');
    const row = screen.getByTestId('device-row');
    expect(row).toHaveAttribute('data-status', 'unknown');
    expect(within(row).getByTestId('device-status')).toHaveTextContent('UNKNOWN');
    expect(screen.getByTestId('alarms-unknown')).toHaveTextContent('Alarms unknown: no live data');
  });

  it('no delta for 2 s is stale too, with the socket open', () => {
    const { app, clock, feed } = testApp();
    feed(snapshot());
    flushSync(() => app.clock.set(clock.now + 2500));
    expect(app.live).toMatchObject({ stale: true, reason: 'silent' });
    feed(delta(2));
    flushSync(() => app.clock.set(clock.now + 2500)); // the delta came at clock.now: fresh again
    expect(app.live.stale).toBe(true); // clock.now did not move in this fake: receivedAt is old
  });

  it('a reconnect adds an event and keeps the history; a restart is said so', () => {
    const { app, clock, feed } = testApp();
    feed(hello('run-a'), snapshot({ events: [event(1), event(2), event(3), event(4), event(5), event(6)] }));
    disconnect(app);
    clock.now += 35_000;
    feed(hello('run-a'), snapshot({ seq: 1, events: [event(5), event(6)] })); // the newest only
    const kinds = app.telemetry.events.map((e) => e.kind);
    expect(app.telemetry.events).toHaveLength(7); // 6 kept + the reconnect: never shrinks
    expect(kinds.at(-1)).toBe('reconnected');
    expect(app.telemetry.events.at(-1)!.message).toBe('Reconnected: the server was unreachable for 35 s');

    disconnect(app);
    clock.now += 4_000;
    feed(hello('run-b'), snapshot({ seq: 1, events: [event(1, { message: 'new run' })] }));
    const last = app.telemetry.events.at(-1)!;
    expect(last.message).toMatch(/^Reconnected: the server restarted/);
    expect(app.telemetry.events.filter((e) => e.session === 'previous')).toHaveLength(7);
    render(Alarms, { context: appContext(app) });
    expect(screen.getAllByTestId('event-item')[0]).toHaveTextContent('Reconnected: the server restarted');
  });

  it('events the reconnect snapshot does not cover are fetched over REST', async () => {
    const fetched: string[] = [];
    const fetchFn = vi.fn(async (url: string) => {
      fetched.push(url);
      if (url.startsWith('/api/events')) return new Response(JSON.stringify([event(3), event(4)]), { status: 200 });
      return new Response('{}', { status: 404 });
    });
    const { app, feed } = testApp(fetchFn);
    feed(hello('a'), snapshot({ events: [event(1), event(2)] }));
    disconnect(app);
    feed(hello('a'), snapshot({ seq: 1, events: [event(5), event(6)] }));
    await waitFor(
      () => {
        app.flushNow();
        expect(app.telemetry.events.map((e) => e.seq).filter(Number.isInteger)).toEqual([1, 2, 3, 4, 5, 6]);
      },
      { timeout: 2000 },
    );
    expect(fetched.some((u) => u.startsWith(`/api/events?since=${event(2).t - 1e-6}`))).toBe(true);
  });
});

describe('the verdict', () => {
  it('CAN OK with a chip per bus; N PROBLEMS with the worst in words', () => {
    const { app, feed } = testApp();
    feed(snapshot({ devices: [device({ model: 'SPARK MAX' })], match: [match()] }));
    render(Verdict, { context: appContext(app) });
    expect(screen.getByTestId('verdict-headline')).toHaveTextContent('CAN OK');
    expect(screen.getByTestId('bus-chip')).toHaveTextContent('can_s0 OK 1/1 42.0 %');
    const ref = alarm().device;
    feed(
      delta(2, {
        alarms: [alarm()],
        events: [event(1, { kind: 'device_offline', severity: 'critical', t: T0 - 5, device: ref })],
        device_patches: [{ key: device().key, status: 'offline' }],
      }),
    );
    expect(screen.getByTestId('verdict-headline')).toHaveTextContent('1 PROBLEM');
    expect(screen.getByTestId('verdict-worst')).toHaveTextContent('SPARK MAX #12 offline for 5.1 s');
    expect(screen.getByTestId('verdict')).toHaveAttribute('data-tone', 'crit');
    expect(screen.getByTestId('bus-chip')).toHaveTextContent('can_s0 1 PROBLEM 0/1');
  });

  it('a bus without heartbeat is named, and said to have none', () => {
    const { app, feed } = testApp();
    feed(snapshot({ buses: [snapshot().buses[0]!, { ...snapshot().buses[0]!, name: 'canivore' }], match: [match()] }));
    render(Verdict, { context: appContext(app) });
    const chips = screen.getAllByTestId('bus-chip');
    expect(chips.map((c) => c.dataset.bus)).toEqual(['can_s0', 'canivore']);
    expect(chips[1]).toHaveTextContent('no heartbeat');
    expect(chips[0]).not.toHaveTextContent('no heartbeat');
  });
});

describe('problems store', () => {
  it('acknowledgements are kept per server run; a new match starts afresh', () => {
    localStorage.removeItem(ACKS_KEY);
    const ref = alarm().device;
    const events = [
      event(1, { kind: 'device_offline', severity: 'critical', t: T0 - 25, device: ref, match: { mode: 'teleop', match_number: 42, match_time: 50, tournament_type: 2 } }),
      event(2, { kind: 'device_online', severity: 'info', t: T0 - 23.5, device: ref, outage_ms: 1500 }),
    ];
    const first = testApp();
    first.feed(hello('run-a'), snapshot({ events, match: [match()] }));
    expect(first.app.problems.banner).toHaveLength(1);
    first.app.problems.acknowledge([first.app.problems.banner[0]!.id]);
    expect(first.app.problems.banner).toHaveLength(0);
    // a reload of the page: still acknowledged
    const reload = testApp();
    reload.feed(hello('run-a'), snapshot({ events, match: [match()] }));
    expect(reload.app.problems.banner).toHaveLength(0);
    // another server run: its own problems
    const restarted = testApp();
    restarted.feed(hello('run-b'), snapshot({ events, match: [match()] }));
    expect(restarted.app.problems.banner).toHaveLength(1);
    // the next match: this match's problems start from its first heartbeat
    restarted.feed(delta(2, { match: [match({ match_number: 43, t: T0 + 1 })] }));
    expect(restarted.app.problems.matchStart).toBe(T0 + 1);
    expect(restarted.app.problems.banner).toHaveLength(0);
  });
});

describe('recordings: start / stop from the dashboard', () => {
  it('asks for the token when the server needs one, shows the current file', async () => {
    const onToggle = vi.fn();
    const onToken = vi.fn();
    const control: RecordingControlState = {
      current: recording({ name: 'canwatch_20260314_153000.log', active: true, size: 31_600_000, frames: 120_000 }),
      tokenRequired: true,
      needsToken: true,
      busy: false,
      error: 'this server needs a token to change things',
      onToggle,
      onToken,
    };
    render(RecordingsList, { props: { load: async () => ({ recordings: [recording()], formats: FORMATS }), control } });
    expect(screen.getByTestId('recording-current')).toHaveTextContent('● Recording canwatch_20260314_153000.log 32 MB · 120,000 frames');
    expect(screen.getByTestId('recording-stop')).toHaveTextContent('Stop recording');
    await fireEvent.input(screen.getByTestId('recording-token'), { target: { value: ' s3cret ' } });
    await fireEvent.click(screen.getByTestId('recording-token-submit'));
    expect(onToken).toHaveBeenCalledWith('s3cret');
    expect(onToggle).toHaveBeenCalled();
    expect(await screen.findAllByTestId('recording')).toHaveLength(1);
  });

  it('the store sends the token and asks again on 401', async () => {
    const calls: Array<{ method: string; auth: string | null }> = [];
    const fetchFn = vi.fn(async (url: string, init?: RequestInit) => {
      if (url === '/api/health') return new Response(JSON.stringify({ recording: null, token_required: true, instance: 'a' }));
      const headers = (init?.headers ?? {}) as Record<string, string>;
      calls.push({ method: init?.method ?? 'GET', auth: headers.Authorization ?? null });
      if (headers.Authorization !== 'Bearer good') return new Response('{"detail":"wrong token"}', { status: 401 });
      return new Response(JSON.stringify(recording({ active: true })), { status: 201 });
    });
    const { app } = testApp(fetchFn);
    await app.recording.refresh();
    expect(app.recording.tokenRequired).toBe(true);
    sessionStorage.clear();
    await app.recording.toggle();
    expect(app.recording.needsToken).toBe(true); // asked before sending anything
    expect(calls).toHaveLength(0);
    app.recording.setToken('bad');
    await app.recording.toggle();
    expect(app.recording).toMatchObject({ needsToken: true, error: 'wrong token' });
    app.recording.setToken('good');
    await app.recording.toggle();
    expect(calls.map((c) => c.auth)).toEqual(['Bearer bad', 'Bearer good']);
    expect(app.recording.current?.active).toBe(true);
  });
});
