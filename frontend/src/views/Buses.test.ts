import { render, screen, within } from '@testing-library/svelte';
import { describe, expect, it, vi } from 'vitest';
import Buses from './Buses.svelte';
import { bus, busHealth, snapshot } from '../test/fixtures';
import { testApp } from '../test/app';
import { appContext } from '../lib/stores/app.svelte';

vi.mock('../components/BusChart.svelte', () => ({ default: () => {} }));

describe('Buses view', () => {
  it('lists every bus state on top, a bus-off one in words', () => {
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
    const summary = within(screen.getByTestId('bus-summary'));
    expect(summary.getAllByRole('button').map((b) => b.textContent?.replace(/\s+/g, ' ').trim())).toEqual([
      'can_s0 OK',
      'can_s1 BUS OFF',
      'replay_bus OK',
    ]);
    expect(summary.getByRole('button', { name: /can_s1/ })).toHaveClass('crit');
    expect(screen.getAllByTestId('bus-card')).toHaveLength(3);
    expect(screen.getAllByTestId('bus-health-none')).toHaveLength(1);
  });
});
