import { render, screen, within } from '@testing-library/svelte';
import { describe, expect, it } from 'vitest';
import DeviceDetail from './DeviceDetail.svelte';
import { api, device } from '../test/fixtures';

describe('DeviceDetail', () => {
  it("shows the device's and each api's share of the bus and the spec period", () => {
    const d = device({
      device_number: 7,
      name: 'Shooter',
      load_share: 0.1234,
      apis: [
        api({ api_id: 0x061, load_share: 0.1, expected_period_ms: 20 }),
        api({ api_id: 0x062, load_share: 0.0234, expected_period_ms: null }),
      ],
    });
    render(DeviceDetail, { device: d, payloads: new Map(), logNow: null, onClose: () => {} });
    expect(screen.getByTestId('device-load-share')).toHaveTextContent('12.3 % of can_s0 bits');
    const [first, second] = screen.getAllByTestId('device-api');
    expect(within(first!).getByText('10.0 % of bus')).toBeInTheDocument();
    expect(first).toHaveTextContent('(spec 20.0 ms)');
    expect(within(second!).getByText('2.3 % of bus')).toBeInTheDocument();
    expect(second).not.toHaveTextContent('spec');
  });
});
