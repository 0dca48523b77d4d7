import { fireEvent, render, screen, waitFor, within } from '@testing-library/svelte';
import { describe, expect, it, vi } from 'vitest';
import RecordingsList from './RecordingsList.svelte';
import SettingsMenu from './SettingsMenu.svelte';
import { FORMATS, recording } from '../test/recordings';
import type { RecordingsState } from '../lib/recordings';

describe('RecordingsList', () => {
  it('finished recordings get download and export links; the active one none', async () => {
    const load = vi.fn(async (): Promise<RecordingsState> => ({
      recordings: [recording({ name: 'canwatch_20260314_153000.log', active: true }), recording()],
      formats: FORMATS,
    }));
    render(RecordingsList, { props: { load } });
    const items = await screen.findAllByTestId('recording');
    expect(items).toHaveLength(2);
    expect(within(items[0]!).getByTestId('recording-active')).toHaveTextContent('recording…');
    expect(within(items[0]!).queryAllByRole('link')).toHaveLength(0);
    const wpilog = within(items[1]!).getByRole('link', { name: 'WPILog' });
    expect(wpilog).toHaveAttribute('href', '/api/recordings/2026-03-14_Q42_r1.log/export?to=wpilog');
    expect(wpilog).toHaveAttribute('download');
    expect(within(items[1]!).getByRole('link', { name: '.log' })).toHaveAttribute('href', '/api/recordings/2026-03-14_Q42_r1.log');
    expect(items[1]).toHaveTextContent('3.5 MB · 66,600 frames');
    await fireEvent.click(screen.getByTestId('recordings-refresh'));
    await waitFor(() => expect(load).toHaveBeenCalledTimes(2));
  });

  it('says so when there are none', async () => {
    render(RecordingsList, { props: { load: async () => ({ recordings: [], formats: FORMATS }) } });
    expect(await screen.findByTestId('recordings-empty')).toHaveTextContent('No recordings yet.');
  });

  it('an error is shown, not thrown', async () => {
    render(RecordingsList, { props: { load: async () => Promise.reject(new Error('Failed to fetch')) } });
    expect(await screen.findByTestId('recordings-error')).toHaveTextContent('Cannot list recordings: Failed to fetch');
  });
});

describe('SettingsMenu', () => {
  it('opens the recordings dialog; Escape closes it', async () => {
    const load = async (): Promise<RecordingsState> => ({ recordings: [recording()], formats: FORMATS });
    render(SettingsMenu, { props: { loadRecordings: load } });
    await fireEvent.click(screen.getByTestId('settings-menu'));
    expect(screen.queryByTestId('sound-toggle')).toBeNull(); // wide screen: no sound/theme here
    await fireEvent.click(screen.getByTestId('recordings-open'));
    const dialog = screen.getByRole('dialog', { name: 'Recordings' });
    expect(await within(dialog).findByRole('link', { name: 'CSV' })).toHaveAttribute(
      'href',
      '/api/recordings/2026-03-14_Q42_r1.log/export?to=csv',
    );
    await fireEvent.keyDown(document, { key: 'Escape' });
    expect(screen.queryByRole('dialog')).toBeNull();
  });

  it('on a phone it still holds sound and theme', async () => {
    const onToggleSound = vi.fn();
    render(SettingsMenu, { props: { soundOn: true, theme: 'dark', onToggleSound, onToggleTheme: () => {} } });
    await fireEvent.click(screen.getByTestId('settings-menu'));
    await fireEvent.click(screen.getByTestId('sound-toggle'));
    expect(onToggleSound).toHaveBeenCalledOnce();
    await fireEvent.click(screen.getByTestId('settings-menu'));
    expect(screen.getByTestId('recordings-open')).toBeInTheDocument();
  });
});
