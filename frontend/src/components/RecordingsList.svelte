<!--
  Start / Stop (with the current file), then finished recordings with plain download
  links: the .log as recorded, and exports the server converts on request (WPILog for
  AdvantageScope, a zip of CSVs, ASC, BLF). Loads when shown, after a Start/Stop and on
  "Refresh"; the list is small and changes only between matches.
-->
<script lang="ts">
  import { onMount, untrack } from 'svelte';
  import RecordingControl, { type RecordingControlState } from './RecordingControl.svelte';
  import { formatCount } from '../lib/format';
  import {
    formatSize,
    loadRecordings,
    recordingLinks,
    type RecordingsState,
  } from '../lib/recordings';

  interface Props {
    load?: () => Promise<RecordingsState>;
    /** Start / Stop and the current file (views wire the recording store). */
    control?: RecordingControlState;
    /** Bumped after a Start / Stop: the list loads again. */
    version?: number;
  }

  let { load, control, version = 0 }: Props = $props();
  let data: RecordingsState | null = $state(null);
  let error: string | null = $state(null);
  let loading = $state(false);

  async function refresh() {
    loading = true;
    try {
      data = await (load ?? loadRecordings)();
      error = null;
    } catch (e) {
      error = e instanceof Error ? e.message : String(e);
    } finally {
      loading = false;
    }
  }

  onMount(() => {
    void refresh();
  });
  let seenVersion = untrack(() => version);
  $effect(() => {
    if (version !== seenVersion) {
      seenVersion = version;
      void refresh();
    }
  });
</script>

<section class="recordings" aria-label="Recordings" data-testid="recordings">
  {#if control}<RecordingControl {control} />{/if}
  <div class="head">
    <p class="hint">Exports take a few seconds per minute of recording; one at a time.</p>
    <button type="button" onclick={refresh} disabled={loading} data-testid="recordings-refresh">
      {loading ? 'Loading…' : 'Refresh'}
    </button>
  </div>
  {#if error}
    <p class="error" role="alert" data-testid="recordings-error">Cannot list recordings: {error}</p>
  {/if}
  {#if data}
    {#if data.recordings.length === 0}
      <p class="empty" data-testid="recordings-empty">
        No recordings yet.{control ? ' Start one above: every bus is written to a candump .log.' : ''}
      </p>
    {:else}
      <ul>
        {#each data.recordings as rec (rec.name)}
          <li data-testid="recording">
            <div class="name">{rec.name}</div>
            <div class="meta">
              {formatSize(rec.size)} · {formatCount(rec.frames)} frames
              {#if rec.active}<span class="live" data-testid="recording-active">recording…</span>{/if}
            </div>
            {#if rec.error}<div class="error">Stopped early: {rec.error}</div>{/if}
            <div class="links">
              {#each recordingLinks(rec, data.formats) as link (link.href)}
                <a href={link.href} download class:secondary={!link.primary} title={link.title}>{link.label}</a>
              {/each}
            </div>
          </li>
        {/each}
      </ul>
    {/if}
  {/if}
</section>

<style>
  .recordings { display: grid; gap: 8px; }
  .head { display: flex; gap: 8px; align-items: center; justify-content: space-between; }
  .hint { margin: 0; font-size: 0.85em; opacity: 0.75; }
  ul { list-style: none; margin: 0; padding: 0; display: grid; gap: 8px; }
  li { padding: 8px; border: 1px solid var(--border); border-radius: 6px; }
  .name { font-weight: 600; overflow-wrap: anywhere; }
  .meta { font-size: 0.85em; opacity: 0.8; }
  .live { margin-left: 6px; color: var(--warn); font-weight: 600; }
  .error { color: var(--warn); }
  .empty { margin: 0; opacity: 0.75; }
  .links { display: flex; flex-wrap: wrap; gap: 6px; margin-top: 6px; }
  .links a {
    display: inline-flex;
    align-items: center;
    min-height: var(--touch);
    padding: 0 12px;
    border: 1px solid var(--border);
    border-radius: 6px;
    font-weight: 600;
    text-decoration: none;
  }
  .links a.secondary { font-weight: 400; opacity: 0.8; }
</style>
