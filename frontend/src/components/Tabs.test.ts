import { fireEvent, render, screen } from '@testing-library/svelte';
import { describe, expect, it, vi } from 'vitest';
import Tabs from './Tabs.svelte';

describe('Tabs', () => {
  const tabs = [
    { id: 'alarms', label: 'Alarms', badge: 2, badgeLabel: '2 active critical alarms' },
    { id: 'devices', label: 'Devices' },
    { id: 'frames', label: 'Frames' },
  ];

  it('marks the active tab and shows the critical badge', () => {
    render(Tabs, { props: { tabs, active: 'alarms', onSelect: () => {} } });
    expect(screen.getByRole('tab', { name: /Alarms/ })).toHaveAttribute('aria-selected', 'true');
    expect(screen.getByTestId('tab-badge-alarms')).toHaveTextContent('2');
    expect(screen.getByRole('tab', { name: 'Devices' })).toHaveAttribute('tabindex', '-1');
  });

  it('arrow keys, Home and End select tabs', async () => {
    const onSelect = vi.fn();
    render(Tabs, { props: { tabs, active: 'alarms', onSelect } });
    const first = screen.getByRole('tab', { name: /Alarms/ });
    await fireEvent.keyDown(first, { key: 'ArrowRight' });
    expect(onSelect).toHaveBeenLastCalledWith('devices');
    await fireEvent.keyDown(first, { key: 'ArrowLeft' });
    expect(onSelect).toHaveBeenLastCalledWith('frames');
    await fireEvent.keyDown(first, { key: 'End' });
    expect(onSelect).toHaveBeenLastCalledWith('frames');
    await fireEvent.keyDown(first, { key: 'Home' });
    expect(onSelect).toHaveBeenLastCalledWith('alarms');
  });
});
