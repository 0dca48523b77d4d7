import { afterEach, beforeEach, describe, expect, it, vi } from 'vitest';
import type { ServerMessage } from './protocol';
import { backoffDelay, defaultWsUrl, WsClient, type ConnectionInfo, type WebSocketLike } from './ws-client';
import { delta, snapshot } from '../test/fixtures';

/** In-memory stand-in for the browser WebSocket (only in these client tests). */
class FakeSocket implements WebSocketLike {
  static all: FakeSocket[] = [];
  readyState = 0;
  sent: unknown[] = [];
  closed: { code?: number; reason?: string } | null = null;
  onopen: ((ev: unknown) => void) | null = null;
  onmessage: ((ev: { data: unknown }) => void) | null = null;
  onclose: ((ev: { code?: number; reason?: string }) => void) | null = null;
  onerror: ((ev: unknown) => void) | null = null;

  constructor(public url: string) {
    FakeSocket.all.push(this);
  }
  send(data: string) {
    this.sent.push(JSON.parse(data));
  }
  close(code?: number, reason?: string) {
    this.closed = { code, reason };
    this.readyState = 3;
  }
  // test drivers
  open() {
    this.readyState = 1;
    this.onopen?.({});
  }
  receive(msg: unknown) {
    this.onmessage?.({ data: typeof msg === 'string' ? msg : JSON.stringify(msg) });
  }
  drop(code = 1006) {
    this.readyState = 3;
    this.onclose?.({ code });
  }
  fail() {
    this.onerror?.({});
    this.drop();
  }
  types() {
    return this.sent.map((m) => (m as { type: string }).type);
  }
}

const last = () => FakeSocket.all[FakeSocket.all.length - 1]!;

function makeClient(extra: Partial<ConstructorParameters<typeof WsClient>[0]> = {}) {
  const messages: ServerMessage[] = [];
  const states: ConnectionInfo[] = [];
  const client = new WsClient({
    url: 'ws://robot.local/ws',
    createSocket: (url) => new FakeSocket(url),
    onMessage: (m) => messages.push(m),
    onState: (s) => states.push(s),
    random: () => 0.5,
    now: () => Date.now(),
    ...extra,
  });
  return { client, messages, states };
}

beforeEach(() => {
  FakeSocket.all = [];
  vi.useFakeTimers();
});
afterEach(() => {
  vi.useRealTimers();
});

describe('backoffDelay', () => {
  it('doubles per attempt from 250 ms and caps at 5 s', () => {
    const mid = () => 0.5; // equal jitter: 75% of the exponential value
    expect([0, 1, 2, 3, 4, 5, 6, 10].map((a) => backoffDelay(a, mid))).toEqual([
      188, 375, 750, 1500, 3000, 3750, 3750, 3750,
    ]);
  });
  it('jitters between half and the full exponential value', () => {
    expect(backoffDelay(3, () => 0)).toBe(1000);
    expect(backoffDelay(3, () => 0.999999)).toBe(2000);
    expect(backoffDelay(20, () => 0.999999)).toBe(5000);
  });
});

describe('defaultWsUrl', () => {
  it('follows the page protocol and host', () => {
    expect(defaultWsUrl({ protocol: 'http:', host: '10.0.0.2:8080' })).toBe('ws://10.0.0.2:8080/ws');
    expect(defaultWsUrl({ protocol: 'https:', host: 'pit.local' })).toBe('wss://pit.local/ws');
  });
});

describe('WsClient', () => {
  it('connects, reports state and delivers messages', () => {
    const { client, messages, states } = makeClient();
    client.start();
    expect(states.at(-1)?.state).toBe('connecting');
    expect(last().url).toBe('ws://robot.local/ws');
    last().open();
    expect(states.at(-1)?.state).toBe('open');
    last().receive({ type: 'hello', server: 'canwatch', version: '0', protocol: 1, spec_revision: 'x', delta_hz: 10 });
    last().receive(snapshot({ seq: 1 }));
    last().receive(delta(2));
    expect(messages.map((m) => m.type)).toEqual(['hello', 'snapshot', 'delta']);
  });

  it('ignores garbage and unknown message types', () => {
    const { client, messages } = makeClient();
    client.start();
    last().open();
    last().receive('not json');
    last().receive({ type: 'nope' });
    last().receive({ type: 'delta' }); // no seq
    expect(messages).toEqual([]);
  });

  it('reconnects with growing backoff after drops, resetting after a good open', () => {
    const { client, states } = makeClient();
    client.start();
    last().drop();
    expect(states.at(-1)).toMatchObject({ state: 'closed', retryInMs: 188, attempt: 1 });
    vi.advanceTimersByTime(187);
    expect(FakeSocket.all).toHaveLength(1);
    vi.advanceTimersByTime(1);
    expect(FakeSocket.all).toHaveLength(2);
    last().fail();
    expect(states.at(-1)).toMatchObject({ state: 'error', retryInMs: 375, attempt: 2 });
    vi.advanceTimersByTime(375);
    expect(FakeSocket.all).toHaveLength(3);
    last().open();
    last().drop();
    expect(states.at(-1)?.retryInMs).toBe(188); // attempt counter reset by the open
  });

  it('never waits more than the cap between attempts', () => {
    const { client, states } = makeClient({ random: () => 0.999999 });
    client.start();
    let wait = 0;
    for (let i = 0; i < 12; i++) {
      last().drop();
      wait = states.at(-1)!.retryInMs!;
      expect(wait).toBeLessThanOrEqual(5000);
      vi.advanceTimersByTime(wait);
    }
    expect(wait).toBe(5000);
    expect(FakeSocket.all).toHaveLength(13);
  });

  it('re-sends the subscription after reconnecting', () => {
    const { client } = makeClient();
    client.start();
    last().open();
    client.subscribe({ bus: 'can_s1' });
    expect(last().sent).toEqual([{ type: 'subscribe', bus: 'can_s1' }]);
    last().drop();
    vi.advanceTimersByTime(5000);
    last().open();
    expect(last().sent).toEqual([{ type: 'subscribe', bus: 'can_s1' }]);
    client.unsubscribe();
    last().drop();
    vi.advanceTimersByTime(5000);
    last().open();
    expect(last().sent).toEqual([]);
  });

  it('on a seq gap drops deltas and asks for a snapshot until one arrives', () => {
    const { client, messages } = makeClient();
    client.start();
    last().open();
    last().receive(snapshot({ seq: 1 }));
    last().receive(delta(2));
    last().receive(delta(4)); // 3 was lost
    expect(last().types()).toEqual(['resync']);
    last().receive(delta(5)); // still based on the incomplete state: dropped
    last().receive(snapshot({ seq: 6 }));
    last().receive(delta(7));
    expect(messages.map((m) => `${m.type}${'seq' in m ? m.seq : ''}`)).toEqual([
      'snapshot1',
      'delta2',
      'snapshot6',
      'delta7',
    ]);
    expect(last().types()).toEqual(['resync']);
  });

  it('repeats the resync when no snapshot comes back', () => {
    const { client } = makeClient({ resyncRetryMs: 1000 });
    client.start();
    last().open();
    last().receive(snapshot({ seq: 1 }));
    last().receive(delta(3));
    vi.advanceTimersByTime(1000);
    expect(last().types()).toEqual(['resync', 'resync']);
    last().receive(snapshot({ seq: 4 }));
    vi.advanceTimersByTime(5000);
    expect(last().types().filter((t) => t === 'resync')).toHaveLength(2);
  });

  it('asks for a snapshot when a connection starts with deltas only', () => {
    const { client } = makeClient({ resyncRetryMs: 1000 });
    client.start();
    last().open();
    last().receive(delta(1));
    vi.advanceTimersByTime(1000);
    expect(last().types()).toContain('resync');
  });

  it('restarts seq tracking on a new connection', () => {
    const { client, messages } = makeClient();
    client.start();
    last().open();
    last().receive(snapshot({ seq: 1 }));
    last().receive(delta(2));
    last().drop();
    vi.advanceTimersByTime(5000);
    last().open();
    last().receive(snapshot({ seq: 1 }));
    last().receive(delta(2));
    expect(messages).toHaveLength(4);
    expect(last().types()).toEqual([]);
  });

  it('pings a silent connection and gives up on a dead one', () => {
    const { client, states } = makeClient({ pingAfterMs: 3000, deadAfterMs: 8000 });
    client.start();
    const s = last();
    s.open();
    vi.advanceTimersByTime(3000);
    expect(s.types()).toContain('ping');
    s.receive({ type: 'pong' });
    vi.advanceTimersByTime(7000);
    expect(s.closed).toBeNull();
    vi.advanceTimersByTime(1000);
    expect(s.closed?.code).toBe(4000);
    expect(states.at(-1)?.state).toBe('error');
    expect(states.at(-1)?.lastError).toMatch(/no data/);
    vi.advanceTimersByTime(5000);
    expect(FakeSocket.all.length).toBeGreaterThan(1); // reconnecting without waiting for close
  });

  it('stop() closes and does not reconnect', () => {
    const { client, states } = makeClient();
    client.start();
    last().open();
    client.stop();
    expect(last().closed?.code).toBe(1000);
    expect(states.at(-1)?.state).toBe('closed');
    vi.advanceTimersByTime(60_000);
    expect(FakeSocket.all).toHaveLength(1);
  });

  it('retryNow() skips the backoff wait', () => {
    const { client } = makeClient();
    client.start();
    last().drop();
    client.retryNow();
    expect(FakeSocket.all).toHaveLength(2);
    client.retryNow(); // already connecting: no second socket
    expect(FakeSocket.all).toHaveLength(2);
  });

  it('does not send while not open', () => {
    const { client } = makeClient();
    client.start();
    expect(client.send({ type: 'ping' })).toBe(false);
    expect(last().sent).toEqual([]);
  });
});
