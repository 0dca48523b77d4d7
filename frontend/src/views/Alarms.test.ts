import { fireEvent, render, screen, within } from '@testing-library/svelte';
import { describe, expect, it } from 'vitest';
import Alarms from './Alarms.svelte';
import AlertBanner from './AlertBanner.svelte';
import { appContext } from '../lib/stores/app.svelte';
import { testApp } from '../test/app';
import { alarm, delta, device, event, snapshot, T0 } from '../test/fixtures';

describe('Alarms view', () => {
  it('lists active alarms critical first, with device name, held time and match', () => {
    const { app, feed } = testApp();
    feed(
      snapshot({
        t: T0,
        devices: [device({ name: 'Left drive front' })],
        alarms: [
          alarm({ key: 'w', severity: 'warning', since: T0 - 1, device: null, message: 'bus load 85 %' }),
          alarm({ key: 'i', severity: 'info', since: T0 - 1, device: null }),
          alarm({ since: T0 - 45 }),
        ],
      }),
    );
    render(Alarms, { context: appContext(app) });
    const items = screen.getAllByTestId('alarm-item');
    expect(items.map((i) => i.dataset.severity)).toEqual(['critical', 'warning', 'info']);
    expect(items[0]).toHaveTextContent('Left drive front');
    expect(items[0]).toHaveTextContent('held 45 s');
    expect(items[0]).toHaveTextContent('Q42 teleop T-45 s');
  });

  it('says so when there is nothing wrong (only after the first snapshot)', () => {
    const { app, feed } = testApp();
    render(Alarms, { context: appContext(app) });
    expect(screen.queryByTestId('alarms-clear')).toBeNull();
    feed(snapshot());
    expect(screen.getByTestId('alarms-clear')).toHaveTextContent('No active alarms');
  });

  it('event timeline newest first, filterable by severity', async () => {
    const { app, feed } = testApp();
    feed(
      snapshot({
        events: [
          event(1, { severity: 'info', message: 'first' }),
          event(2, { severity: 'critical', message: 'second' }),
          event(3, { severity: 'warning', message: 'third' }),
        ],
      }),
    );
    render(Alarms, { context: appContext(app) });
    expect(screen.getAllByTestId('event-item').map((e) => e.textContent)).toEqual([
      expect.stringContaining('third'),
      expect.stringContaining('second'),
      expect.stringContaining('first'),
    ]);
    await fireEvent.change(screen.getByTestId('event-filter-severity'), { target: { value: 'critical' } });
    expect(screen.getAllByTestId('event-item')).toHaveLength(1);
    expect(screen.getByTestId('event-item')).toHaveTextContent('second');
  });
});

describe('critical alarm banner', () => {
  it('appears for a new critical alarm; once cleared turns amber "back after", until acknowledged', async () => {
    const { app, feed } = testApp();
    feed(snapshot({ devices: [device({ model: 'SPARK MAX' })] }));
    render(AlertBanner, { context: appContext(app) });
    expect(screen.queryByRole('alert')).toBeNull();

    const ref = alarm().device;
    const offline = event(1, { kind: 'device_offline', severity: 'critical', t: T0 - 5, device: ref, message: 'SPARK MAX 12 offline' });
    feed(delta(2, { alarms: [alarm()], events: [offline] }));
    const banner = screen.getByRole('alert');
    expect(banner).toHaveAttribute('data-testid', 'alarm-banner');
    expect(banner).toHaveAttribute('data-active', 'true');
    expect(banner).toHaveTextContent('CRITICAL');
    expect(banner).toHaveTextContent('SPARK MAX #12');

    const online = event(2, { kind: 'device_online', severity: 'info', t: T0 - 3.5, device: ref, outage_ms: 1500 });
    feed(delta(3, { alarms: [], events: [online] })); // condition cleared: still shown, amber
    const cleared = screen.getByRole('alert');
    expect(cleared).toHaveAttribute('data-active', 'false');
    expect(cleared).toHaveTextContent('CLEARED: SPARK MAX #12 back after 1.5 s (1 outage, 1.5 s, 3.7 s ago)');

    await fireEvent.click(within(screen.getByRole('alert')).getByRole('button', { name: 'Acknowledge' }));
    expect(screen.queryByRole('alert')).toBeNull();
  });

  it('a page opened after the dropout still shows it (from the event history)', () => {
    const { app, feed } = testApp();
    const ref = alarm().device;
    feed(
      snapshot({
        devices: [device({ model: 'SPARK MAX' })],
        events: [
          event(1, { kind: 'device_offline', severity: 'critical', t: T0 - 25, device: ref }),
          event(2, { kind: 'device_online', severity: 'info', t: T0 - 23.5, device: ref, outage_ms: 1500 }),
        ],
      }),
    );
    render(AlertBanner, { context: appContext(app) });
    expect(screen.getByRole('alert')).toHaveTextContent('SPARK MAX #12 back after 1.5 s');
    expect(app.problems.devices.has(device().key)).toBe(true);
  });

  it('ignores warnings', () => {
    const { app, feed } = testApp();
    feed(snapshot({ alarms: [alarm({ severity: 'warning' })] }));
    render(AlertBanner, { context: appContext(app) });
    expect(screen.queryByRole('alert')).toBeNull();
  });
});
