<!-- The OS's view of one SocketCAN bus: controller state and the Driver Station's four. -->
<script lang="ts">
  import type { BusHealth } from '../lib/protocol';
  import {
    controllerState,
    COUNTERS_EXPLAINED,
    DRIVER_STATION_EXPLAINED,
    driverStationCounters,
    healthDetail,
  } from '../lib/bus-health';

  interface Props {
    health: BusHealth | null;
    bus: string;
  }

  let { health, bus }: Props = $props();

  const st = $derived(health ? controllerState(health) : null);
  const counters = $derived(health ? driverStationCounters(health) : []);
  const detail = $derived(health ? healthDetail(health) : '');
</script>

{#if health && st}
  <section class="health sev-{st.tone}" aria-label="CAN controller of {bus}" data-testid="bus-health">
    <div class="state">
      <span class="muted label">Controller</span>
      <span class="chip big {st.tone}" data-testid="controller-state">{st.label}</span>
      <span class="hint" class:bad={st.tone === 'crit'}>{st.hint}</span>
    </div>
    <dl class="ds" aria-label="Driver Station CAN counters">
      {#each counters as c (c.key)}
        <div title={c.title} data-testid="ds-{c.key}">
          <dt>{c.label}</dt>
          <dd class="tone-{c.tone}">{c.value}</dd>
        </div>
      {/each}
    </dl>
    {#if detail}<p class="detail muted">{detail}</p>{/if}
    <p class="detail muted" data-testid="ds-explained">{DRIVER_STATION_EXPLAINED} {COUNTERS_EXPLAINED}</p>
  </section>
{:else}
  <p class="muted none" data-testid="bus-health-none">OS counters: not available</p>
{/if}

<style>
  .health { display: grid; gap: 8px; padding: 8px 10px; border-radius: var(--radius); border: 1px solid var(--border); }
  .health.sev-crit { border: 3px solid var(--crit-solid); background: var(--crit-bg); }
  .health.sev-crit .chip.big { background: var(--crit-solid); color: #fff; }
  .health.sev-warn { border-color: var(--warn); }
  .state { display: flex; flex-wrap: wrap; gap: 6px 10px; align-items: center; }
  .label { font-size: 0.75rem; text-transform: uppercase; letter-spacing: 0.04em; }
  .chip.big { font-size: 1.05rem; padding: 3px 12px; }
  .hint { font-size: 0.9rem; }
  .ds { margin: 0; display: grid; grid-template-columns: repeat(4, minmax(0, 1fr)); gap: 6px 14px; }
  dt { font-size: 0.75rem; color: var(--muted); text-transform: uppercase; letter-spacing: 0.04em; }
  dd { margin: 0; font-weight: 700; font-size: 1.3rem; white-space: nowrap; }
  .tone-warn { color: var(--warn); }
  .tone-crit { color: var(--crit); }
  .bad { color: var(--crit); font-weight: 700; }
  .detail { margin: 0; font-size: 0.85rem; overflow-wrap: anywhere; }
  .none { margin: 0; font-size: 0.85rem; }
</style>
