import { render, screen, within } from '@testing-library/svelte';
import { describe, expect, it, vi } from 'vitest';
import Buses from './Buses.svelte';
import { bus, busHealth, snapshot } from '../test/fixtures';
import { testApp } from '../test/app';
import { appContext } from '../lib/stores/app.svelte';

vi.mock('../components/BusChart.svelte', () => ({ default: () => {} }));

describe('Buses view', () => {
  it('every bus with its state, a bus-off one in words', () => {
    const { app, feed } = testApp();
    feed(
      snapshot({
        buses: [
          bus({ name: 'can_s0', health: busHealth() }),
          bus({ name: 'can_s1', health: busHealth({ interface: 'can_s1', state: 'bus-off' }) }),
          bus({ name: 'replay_bus', health: null }),
        ],
      }),
    );
    render(Buses, { context: appContext(app) });
    const states = screen.getAllByTestId('bus-card').map((c) => within(c).getByTestId('bus-state'));
    expect(states.map((s) => s.textContent?.trim())).toEqual(['OK', 'BUS OFF', 'OK']);
    expect(states[1]).toHaveClass('crit');
    expect(screen.getAllByTestId('bus-card')).toHaveLength(3);
    expect(screen.getAllByTestId('bus-health-none')).toHaveLength(1);
  });
});
