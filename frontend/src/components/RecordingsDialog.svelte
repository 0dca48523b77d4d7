<!-- The recordings list over the dashboard; closes on Escape, the backdrop or "Close". -->
<script lang="ts">
  import type { RecordingsState } from '../lib/recordings';
  import type { RecordingControlState } from './RecordingControl.svelte';
  import RecordingsList from './RecordingsList.svelte';

  interface Props {
    onClose: () => void;
    load?: () => Promise<RecordingsState>;
    control?: RecordingControlState;
    version?: number;
  }

  let { onClose, load, control, version }: Props = $props();

  $effect(() => {
    const onKey = (e: KeyboardEvent) => {
      if (e.key === 'Escape') onClose();
    };
    document.addEventListener('keydown', onKey);
    return () => document.removeEventListener('keydown', onKey);
  });
</script>

<!-- svelte-ignore a11y_click_events_have_key_events, a11y_no_static_element_interactions -->
<div class="backdrop" onclick={(e) => e.target === e.currentTarget && onClose()}>
  <div class="dialog panel" role="dialog" aria-modal="true" aria-labelledby="recordings-title" data-testid="recordings-dialog">
    <div class="bar">
      <h2 id="recordings-title">Recordings</h2>
      <button type="button" onclick={onClose} data-testid="recordings-close">Close</button>
    </div>
    <RecordingsList {load} {control} {version} />
  </div>
</div>

<style>
  .backdrop {
    position: fixed;
    inset: 0;
    z-index: 40;
    background: rgb(0 0 0 / 0.5);
    display: grid;
    place-items: start center;
    padding: 24px 12px;
    overflow: auto;
  }
  .dialog {
    width: min(640px, 100%);
    padding: 12px;
    display: grid;
    gap: 8px;
    box-shadow: 0 6px 20px rgb(0 0 0 / 0.4);
  }
  .bar { display: flex; align-items: center; justify-content: space-between; gap: 8px; }
  h2 { margin: 0; font-size: 1.1em; }
</style>
