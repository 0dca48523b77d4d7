<!-- One chip per bus: its verdict, devices online / expected, load; "no heartbeat" said. -->
<script lang="ts">
  import type { BusChip } from '../lib/verdict';

  interface Props {
    chips: BusChip[];
  }
  let { chips }: Props = $props();
</script>

{#if chips.length > 0}
  <ul class="chips" aria-label="Buses" data-testid="bus-chips">
    {#each chips as c (c.bus)}
      <li class="bus-chip tone-{c.tone}" title={c.title} data-testid="bus-chip" data-bus={c.bus} data-tone={c.tone}>
        <span class="name mono">{c.bus}</span>
        <span class="state" data-testid="bus-chip-state">{c.label}</span>
        <span class="n" title="devices online / expected">{c.devices}</span>
        <span class="load" title="bus load, last second">{c.load}</span>
        {#if !c.heartbeat}<span class="nohb">no heartbeat</span>{/if}
      </li>
    {/each}
  </ul>
{/if}

<style>
  .chips { list-style: none; margin: 0; padding: 0; display: flex; flex-wrap: wrap; gap: 6px; min-width: 0; }
  .bus-chip {
    display: inline-flex;
    flex-wrap: wrap;
    align-items: baseline;
    gap: 2px 8px;
    padding: 4px 10px;
    border-radius: var(--radius);
    border: 2px solid var(--border);
    background: var(--surface-2);
    font-size: 0.9rem;
    font-weight: 600;
  }
  .name, .state { font-weight: 800; }
  .tone-ok { border-color: var(--ok); }
  .tone-ok .state { color: var(--ok); }
  .tone-warn { border-color: var(--warn); }
  .tone-warn .state { color: var(--warn); }
  .tone-crit { border-color: var(--crit-solid); }
  .tone-crit .state { color: var(--crit); }
  .tone-off .state { color: var(--muted); }
  .nohb { color: var(--muted); font-size: 0.8rem; font-weight: 500; }
</style>
