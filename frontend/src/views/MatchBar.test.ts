import { render, screen } from '@testing-library/svelte';
import { flushSync } from 'svelte';
import { describe, expect, it } from 'vitest';
import MatchBar from './MatchBar.svelte';
import { appContext } from '../lib/stores/app.svelte';
import { testApp } from '../test/app';
import { delta, match, snapshot } from '../test/fixtures';

describe('MatchBar', () => {
  it('shows mode, match, match time, alliance and a green heartbeat', () => {
    const { app, feed } = testApp();
    feed(snapshot({ match: [match()] }));
    render(MatchBar, { context: appContext(app) });
    expect(screen.getByTestId('match-mode')).toHaveTextContent('TELEOP');
    expect(screen.getByTestId('match-number')).toHaveTextContent('Qual 42 r1');
    expect(screen.getByTestId('match-time')).toHaveTextContent('2:15');
    expect(screen.getByTestId('alliance')).toHaveTextContent('RED');
    expect(screen.getByTestId('heartbeat-lamp')).toHaveAttribute('data-tone', 'ok');
    expect(screen.getByTestId('heartbeat-lamp')).toHaveTextContent('12 ms');
    expect(screen.getByTestId('actuators')).toHaveTextContent('ACTUATORS ON');
  });

  it('follows deltas: mode change, 255 match time, late heartbeat', () => {
    const { app, feed } = testApp();
    feed(snapshot({ match: [match()] }));
    render(MatchBar, { context: appContext(app) });
    feed(delta(2, { match: [match({ mode: 'autonomous', autonomous: true, match_time: 255 })] }));
    expect(screen.getByTestId('match-mode')).toHaveTextContent('AUTO');
    expect(screen.getByTestId('match-time')).toHaveTextContent('—');
    feed(delta(3, { match: [match({ age_ms: 250, heartbeat_ok: false })] }));
    expect(screen.getByTestId('heartbeat-lamp')).toHaveAttribute('data-tone', 'crit');
    expect(screen.getByTestId('heartbeat-lamp')).toHaveTextContent('HB LATE');
  });

  it('turns the heartbeat red and says "est." when the server goes quiet', () => {
    const { app, clock, feed } = testApp();
    feed(snapshot({ match: [match({ age_ms: 15 })] }));
    app.connection.info = { ...app.connection.info, state: 'open' };
    render(MatchBar, { context: appContext(app) });
    expect(screen.getByTestId('heartbeat-note')).toHaveTextContent('live');
    expect(screen.getByTestId('heartbeat-lamp')).toHaveAttribute('data-tone', 'ok');
    flushSync(() => {
      clock.now += 1200;
      app.clock.set(clock.now);
    });
    expect(screen.getByTestId('heartbeat-lamp')).toHaveAttribute('data-tone', 'crit');
    expect(screen.getByTestId('heartbeat-note')).toHaveTextContent(/est\./);
  });

  it('without a heartbeat says so', () => {
    const { app, feed } = testApp();
    feed(snapshot({ match: [] }));
    render(MatchBar, { context: appContext(app) });
    expect(screen.getByTestId('match-mode')).toHaveTextContent('NO ROBOT');
    expect(screen.getByTestId('heartbeat-lamp')).toHaveTextContent('NO HEARTBEAT');
    expect(screen.getByTestId('match-number')).toHaveTextContent('—');
  });

  it('with several buses shows the freshest and a per-bus indicator', () => {
    const { app, feed } = testApp();
    feed(
      snapshot({
        match: [
          match({ bus: 'can_s0', t: 100, heartbeat_ok: false, age_ms: 900, match_number: 1 }),
          match({ bus: 'can_s1', t: 101, match_number: 7, tournament_type: 1, replay_number: 0 }),
        ],
      }),
    );
    render(MatchBar, { context: appContext(app) });
    expect(screen.getByTestId('match-number')).toHaveTextContent('Practice 7');
    const perBus = screen.getByTestId('bus-heartbeats');
    expect(perBus).toHaveTextContent('can_s0');
    expect(perBus).toHaveTextContent('can_s1');
  });

  it('shows the connection state', () => {
    const { app, feed } = testApp();
    feed(snapshot());
    render(MatchBar, { context: appContext(app) });
    expect(screen.getByTestId('connection-state')).toHaveAttribute('data-state', 'open');
    flushSync(() => {
      app.connection.info = { state: 'closed', attempt: 2, retryInMs: 1500, lastError: 'closed (1006)', url: 'ws://x/ws' };
    });
    expect(screen.getByTestId('connection-state')).toHaveTextContent('NO SERVER');
    expect(screen.getByTestId('connection-state')).toHaveTextContent('retry in 1.5 s');
  });
});
