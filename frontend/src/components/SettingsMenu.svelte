<!--
  Phone: theme, sound and recordings behind one 44 px button, so the four tabs keep
  their width; on a wide screen (theme and sound have their own buttons there) it holds
  only Recordings. Closes on Escape, on a click outside and after a choice.
-->
<script lang="ts">
  import type { RecordingsState } from '../lib/recordings';
  import type { RecordingControlState } from './RecordingControl.svelte';
  import RecordingsDialog from './RecordingsDialog.svelte';

  interface Props {
    soundOn?: boolean;
    theme?: 'dark' | 'light';
    onToggleSound?: () => void;
    onToggleTheme?: () => void;
    loadRecordings?: () => Promise<RecordingsState>; // tests: no network
    recordingControl?: RecordingControlState;
    recordingsVersion?: number;
  }

  let {
    soundOn = false,
    theme = 'dark',
    onToggleSound,
    onToggleTheme,
    loadRecordings,
    recordingControl,
    recordingsVersion,
  }: Props = $props();
  let open = $state(false);
  let showRecordings = $state(false);
  let root: HTMLDivElement | undefined = $state();

  $effect(() => {
    if (!open) return;
    const onDown = (e: PointerEvent) => {
      if (root && !root.contains(e.target as Node)) open = false;
    };
    const onKey = (e: KeyboardEvent) => {
      if (e.key === 'Escape') open = false;
    };
    document.addEventListener('pointerdown', onDown);
    document.addEventListener('keydown', onKey);
    return () => {
      document.removeEventListener('pointerdown', onDown);
      document.removeEventListener('keydown', onKey);
    };
  });
</script>

<div class="menu" bind:this={root}>
  <button
    type="button"
    class="trigger"
    aria-haspopup="true"
    aria-expanded={open}
    aria-label="Settings"
    data-testid="settings-menu"
    onclick={() => (open = !open)}
  >
    <svg viewBox="0 0 24 24" width="22" height="22" aria-hidden="true" fill="currentColor">
      <circle cx="12" cy="5" r="2.2" /><circle cx="12" cy="12" r="2.2" /><circle cx="12" cy="19" r="2.2" />
    </svg>
  </button>
  {#if open}
    <div class="pop panel">
      {#if onToggleSound}
        <button type="button" aria-pressed={soundOn} data-testid="sound-toggle" onclick={() => { onToggleSound(); open = false; }}>
          Alarm sound: {soundOn ? 'ON' : 'off'}
        </button>
      {/if}
      {#if onToggleTheme}
        <button type="button" data-testid="theme-toggle" onclick={() => { onToggleTheme(); open = false; }}>
          {theme === 'dark' ? 'Light theme' : 'Dark theme'}
        </button>
      {/if}
      <button type="button" data-testid="recordings-open" onclick={() => { showRecordings = true; open = false; }}>
        Recordings…
      </button>
    </div>
  {/if}
</div>
{#if showRecordings}
  <RecordingsDialog
    onClose={() => (showRecordings = false)}
    load={loadRecordings}
    control={recordingControl}
    version={recordingsVersion}
  />
{/if}

<style>
  .menu { position: relative; }
  .trigger {
    width: var(--touch);
    height: var(--touch);
    padding: 0;
    display: inline-flex;
    align-items: center;
    justify-content: center;
    background: transparent;
    border-color: transparent;
  }
  .pop {
    position: absolute;
    right: 0;
    top: calc(100% + 4px);
    z-index: 30;
    display: grid;
    gap: 6px;
    padding: 8px;
    min-width: 200px;
    box-shadow: 0 6px 20px rgb(0 0 0 / 0.4);
  }
  .pop button { text-align: left; }
</style>
