import { fireEvent, render, screen, within } from '@testing-library/svelte';
import { describe, expect, it, vi } from 'vitest';
import DeviceDetail from './DeviceDetail.svelte';
import { api, device, T0 } from '../test/fixtures';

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
    render(DeviceDetail, { device: d, payloads: new Map(), clock: null, onClose: () => {} });
    expect(screen.getByTestId('device-load-share')).toHaveTextContent('12.3 % of can_s0 bits');
    const [first, second] = screen.getAllByTestId('device-api');
    expect(within(first!).getByText('10.0 % of bus')).toBeInTheDocument();
    expect(first).toHaveTextContent('spec 20.0 ms');
    expect(within(second!).getByText('2.3 % of bus')).toBeInTheDocument();
    expect(second).not.toHaveTextContent('spec');
  });

  it('signal names break instead of overlapping, units are written properly, an offline device reads 0/s', () => {
    const d = device({
      status: 'offline',
      last_seen: T0 - 12,
      apis: [
        api({
          rate_hz: 0,
          last_t: T0 - 12,
          signals: { sticky_warning_brownout: true, motor_temperature: 31, velocity: 1234.5 },
          units: { motor_temperature: 'C', velocity: 'rpm' },
        }),
      ],
    });
    render(DeviceDetail, { device: d, payloads: new Map(), clock: T0, onClose: () => {} });
    expect(screen.getByTestId('api-rate')).toHaveTextContent('0.0/s');
    const api0 = screen.getByTestId('device-api');
    expect(api0).toHaveTextContent('31 °C');
    expect(api0).toHaveTextContent('1234.5 rpm');
    expect(api0).toHaveTextContent('last 12 s ago');
    const name = within(api0).getByTitle('sticky_warning_brownout');
    expect(name.textContent).toBe('sticky_\u200bwarning_\u200bbrownout');
    expect(screen.getByTestId('api-arbitration-id')).toHaveTextContent('0x0205184C');
  });
  it('this match: what happened, and an Acknowledge', async () => {
    const onAcknowledge = vi.fn();
    const trouble = {
      key: device().key,
      outages: 1,
      lastOutageMs: 1500,
      lastOutageEnd: T0 - 20,
      longestOutageMs: 1500,
      offlineSince: null,
      trouble: [],
      latest: T0 - 20,
    };
    render(DeviceDetail, { device: device(), payloads: new Map(), clock: T0, trouble, flagged: true, onAcknowledge, onClose: () => {} });
    expect(screen.getByTestId('detail-problem')).toHaveTextContent('This match: 1 outage, 1.5 s, 20 s ago');
    await fireEvent.click(screen.getByTestId('detail-ack'));
    expect(onAcknowledge).toHaveBeenCalled();
  });
});
