import { fireEvent, render, screen, within } from '@testing-library/svelte';
import { describe, expect, it } from 'vitest';
import Devices from './Devices.svelte';
import { appContext } from '../lib/stores/app.svelte';
import { testApp } from '../test/app';
import { api, delta, device, snapshot } from '../test/fixtures';

function names(): string[] {
  return screen.getAllByTestId('device-row').map((r) => r.querySelector('.c-name')!.textContent!.trim());
}

function setup() {
  const { app, feed } = testApp();
  feed(
    snapshot({
      devices: [
        device({ device_number: 3, name: 'Intake' }),
        device({ device_number: 1, name: 'Arm', status: 'offline' }),
        device({ device_number: 2, name: 'Climber', model: 'Talon FX', manufacturer: 4, manufacturer_name: 'CTR Electronics' }),
        device({ bus: 'can_s1', device_number: 9, name: 'Shooter' }),
      ],
    }),
  );
  render(Devices, { context: appContext(app) });
  return { app, feed };
}

describe('Devices view', () => {
  it('one table per bus, problems first by default', () => {
    setup();
    expect(screen.getByRole('table', { name: 'Devices on can_s0' })).toBeInTheDocument();
    expect(screen.getByRole('table', { name: 'Devices on can_s1' })).toBeInTheDocument();
    expect(names()).toEqual(['Arm', 'Climber', 'Intake', 'Shooter']);
    const arm = screen.getAllByTestId('device-row')[0]!;
    expect(arm).toHaveAttribute('data-status', 'offline');
    expect(arm).toHaveTextContent('OFFLINE');
  });

  it('sorts by clicking a header, again to reverse, with aria-sort', async () => {
    setup();
    const table = screen.getByRole('table', { name: 'Devices on can_s0' });
    const nameHeader = within(table).getByTestId('sort-name');
    await fireEvent.click(nameHeader);
    expect(names()).toEqual(['Arm', 'Climber', 'Intake', 'Shooter']);
    expect(nameHeader.parentElement).toHaveAttribute('aria-sort', 'ascending');
    await fireEvent.click(nameHeader);
    expect(names().slice(0, 3)).toEqual(['Intake', 'Climber', 'Arm']);
    expect(nameHeader.parentElement).toHaveAttribute('aria-sort', 'descending');
    await fireEvent.click(within(table).getByTestId('sort-device_number'));
    expect(names().slice(0, 3)).toEqual(['Arm', 'Climber', 'Intake']);
  });

  it('filters by text and by status', async () => {
    setup();
    await fireEvent.input(screen.getByTestId('device-filter'), { target: { value: 'talon' } });
    expect(names()).toEqual(['Climber']);
    await fireEvent.input(screen.getByTestId('device-filter'), { target: { value: '' } });
    await fireEvent.click(screen.getByTestId('status-filter-problem'));
    expect(names()).toEqual(['Arm']);
    expect(screen.getByTestId('status-filter-problem')).toHaveAttribute('aria-checked', 'true');
  });

  it('Enter on a row opens the detail; changed payload bytes are highlighted', async () => {
    const { feed } = setup();
    const intake = screen.getAllByTestId('device-row').find((r) => r.textContent!.includes('Intake'))!;
    await fireEvent.keyDown(intake, { key: 'Enter' });
    const detail = screen.getByTestId('device-detail');
    expect(detail).toHaveTextContent('Intake');
    expect(detail).toHaveTextContent('0x061');
    expect(detail.querySelectorAll('.byte.changed')).toHaveLength(0);

    feed(delta(2, { devices: [device({ device_number: 3, name: 'Intake', apis: [api({ last_data: '00112233445566ff' })] })] }));
    const changed = [...screen.getByTestId('device-detail').querySelectorAll('.byte.changed')].map((b) => b.textContent);
    expect(changed).toEqual(['FF']);

    await fireEvent.click(within(screen.getByTestId('device-detail')).getByRole('button', { name: /close/i }));
    expect(screen.queryByTestId('device-detail')).toBeNull();
  });

  it('renders decoded signals with units when the api carries them', async () => {
    const { app, feed } = testApp();
    feed(
      snapshot({
        devices: [device({ apis: [api({ signals: { bus_voltage: 12.34, faults: 0 }, units: { bus_voltage: 'V' } })] })],
      }),
    );
    render(Devices, { context: appContext(app) });
    await fireEvent.click(screen.getByTestId('device-row'));
    const detail = screen.getByTestId('device-detail');
    expect(within(detail).getByTitle('bus_voltage')).toBeInTheDocument();
    expect(detail).toHaveTextContent('12.340 V');
  });
});
