<!--
  Live frames of one bus. Subscribes while this tab is shown (frames are the heaviest
  message; no need to receive them on the Alarms tab) and re-subscribes when the bus
  changes: the server takes exactly one bus (or device) per subscription.
-->
<script lang="ts">
  import { untrack } from 'svelte';
  import FramesTable from '../components/FramesTable.svelte';
  import { EMPTY_FRAME_FILTER, filterFrames, type FrameFilter } from '../lib/frames';
  import { manufacturerList } from '../lib/spec';
  import { useApp } from '../lib/stores/app.svelte';

  const app = useApp();
  const { frames, telemetry, clock, ui } = app;

  let filter = $state<FrameFilter>({ ...EMPTY_FRAME_FILTER });
  /** Chosen by the user; until then the first bus the server knows. */
  let chosenBus = $state('');

  const busNames = $derived([...telemetry.buses.keys()].sort());
  const bus = $derived(chosenBus && busNames.includes(chosenBus) ? chosenBus : (busNames[0] ?? ''));
  const manufacturers = manufacturerList();

  $effect(() => {
    const b = bus;
    if (b) untrack(() => frames.subscribe({ bus: b }));
  });
  $effect(() => {
    // Silent ids must fade and leave even when no new frames message arrives.
    const timer = setInterval(() => app.tick(), 500);
    return () => {
      clearInterval(timer);
      frames.unsubscribe();
    };
  });

  // Rows of another bus can linger for one frame after switching: filter them too.
  const rows = $derived(filterFrames(frames.rows.values(), { ...filter, bus }));
  const logNow = $derived(frames.logNow(clock.now));
</script>

<div class="frames-view">
  <div class="toolbar frames-toolbar">
    <label>
      Bus
      <select value={bus} onchange={(e) => (chosenBus = e.currentTarget.value)} data-testid="frames-bus">
        {#if busNames.length === 0}<option value="">—</option>{/if}
        {#each busNames as b (b)}<option value={b}>{b}</option>{/each}
      </select>
    </label>
    <label>
      Maker
      <select
        value={filter.manufacturer}
        onchange={(e) => (filter = { ...filter, manufacturer: e.currentTarget.value })}
      >
        <option value="">all</option>
        {#each manufacturers as m (m.value)}<option value={String(m.value)}>{m.name}</option>{/each}
      </select>
    </label>
    <label>
      Device #
      <input
        type="text"
        inputmode="numeric"
        size="4"
        value={filter.device}
        oninput={(e) => (filter = { ...filter, device: e.currentTarget.value })}
      />
    </label>
    <label>
      Id
      <input
        type="text"
        size="10"
        placeholder="hex"
        spellcheck="false"
        value={filter.idText}
        oninput={(e) => (filter = { ...filter, idText: e.currentTarget.value })}
        data-testid="frames-id-filter"
      />
    </label>
    <button
      type="button"
      class="pause"
      class:paused={frames.paused}
      aria-pressed={frames.paused}
      data-testid="frames-pause"
      onclick={() => frames.setPaused(!frames.paused)}
    >
      {frames.paused ? '▶ Resume' : '❚❚ Pause'}
    </button>
    <span class="count muted">{rows.length} ids{frames.paused ? ' · paused' : ''}</span>
  </div>

  {#if rows.length === 0}
    <p class="empty">
      {!bus ? 'No bus seen yet' : frames.rows.size === 0 ? `Waiting for frames on ${bus}…` : 'No id matches the filter'}
    </p>
  {:else}
    <FramesTable {rows} {logNow} narrow={ui.narrow} showBus={false} />
  {/if}
</div>

<style>
  .frames-view { display: grid; gap: 10px; }
  .toolbar input { width: auto; min-width: 0; }
  .pause { min-width: 12ch; }
  .pause.paused { background: var(--warn-bg); border-color: var(--warn); color: var(--warn); }
  .count { min-width: 12ch; }
  @media (max-width: 700px) {
    .frames-toolbar {
      display: grid;
      grid-template-columns: 1fr 1fr;
      gap: 6px;
    }
    .frames-toolbar label { min-width: 0; }
    .frames-toolbar label :global(select),
    .frames-toolbar label :global(input) { flex: 1; min-width: 0; width: 100%; }
    .count { min-width: 0; align-self: center; }
  }
</style>
