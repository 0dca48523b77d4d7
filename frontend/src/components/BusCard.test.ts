import { render, screen, within } from '@testing-library/svelte';
import { describe, expect, it, vi } from 'vitest';
import BusCard from './BusCard.svelte';
import { bus, busHealth } from '../test/fixtures';

// the chart (uPlot, canvas) is not what is tested here, and jsdom has no canvas
vi.mock('./BusChart.svelte', () => ({ default: () => {} }));

function card(over: Parameters<typeof bus>[0]) {
  render(BusCard, { bus: bus(over), series: undefined, theme: 'dark' });
}

describe('BusCard bus health', () => {
  it('a bus-off controller is the headline, in words and with the four counters', () => {
    card({
      health: busHealth({
        state: 'bus-off',
        tec: 255,
        driver_station: { bus_off: 3, tx_full: 11, receive: 0, transmit: 255 },
        restarts: 2,
      }),
    });
    expect(screen.getByTestId('bus-state')).toHaveTextContent('BUS OFF');
    expect(screen.getByTestId('bus-state')).toHaveClass('crit');
    expect(screen.getByTestId('controller-state')).toHaveTextContent('BUS OFF');
    expect(screen.getByTestId('bus-health')).toHaveTextContent('the controller stopped sending');
    const counters = within(screen.getByLabelText('Driver Station CAN counters'));
    expect(counters.getByTestId('ds-bus_off')).toHaveTextContent('Bus Off 3');
    expect(counters.getByTestId('ds-tx_full')).toHaveTextContent('TX Full 11');
    expect(counters.getByTestId('ds-receive')).toHaveTextContent('Receive 0');
    expect(counters.getByTestId('ds-transmit')).toHaveTextContent('Transmit 255');
    expect(screen.getByTestId('bus-health')).toHaveTextContent('2 restarts');
    expect(screen.queryByTestId('bus-health-none')).toBeNull();
  });

  it('says so when the OS has no counters (replay, demo, other adapters)', () => {
    card({ health: null });
    expect(screen.getByTestId('bus-health-none')).toHaveTextContent('OS counters: not available');
    expect(screen.queryByTestId('bus-health')).toBeNull();
    expect(screen.getByTestId('bus-state')).toHaveTextContent('OK');
  });

  it('a failed poll shows why', () => {
    card({ health: busHealth({ status: 'error', state: 'unknown', error: 'Device "can0" does not exist.' }) });
    expect(screen.getByTestId('controller-state')).toHaveTextContent('UNKNOWN');
    expect(screen.getByTestId('bus-health')).toHaveTextContent('OS counters unavailable: Device "can0" does not exist.');
  });
});
