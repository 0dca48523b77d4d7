<!-- One bus: state, OS controller health, load, error counters and its history chart. -->
<script lang="ts">
  import type { Bus } from '../lib/protocol';
  import type { BusSeries } from '../lib/bus-history';
  import { busHeadline } from '../lib/bus-health';
  import { formatBitrate, formatCount, formatPercent, formatRate } from '../lib/format';
  import BusChart from './BusChart.svelte';
  import BusHealthPanel from './BusHealthPanel.svelte';

  interface Props {
    bus: Bus;
    series: BusSeries | undefined;
    theme: string;
  }

  let { bus, series, theme }: Props = $props();

  // the worse of the frames' verdict and the OS controller's state
  const st = $derived(busHeadline(bus));
  const errorTotal = $derived(bus.errors.bus_error + bus.errors.bus_off + bus.errors.controller + bus.errors.other);
</script>

<section class="bus panel" class:crit={st.tone === 'crit'} aria-labelledby="bus-{bus.name}" data-testid="bus-card">
  <header>
    <h2 id="bus-{bus.name}" class="section-title mono">{bus.name}</h2>
    <span class="chip {st.tone}" data-testid="bus-state">{st.label}</span>
    <span class="muted">{formatBitrate(bus.bitrate)}</span>
  </header>
  <BusHealthPanel health={bus.health} bus={bus.name} />
  <dl class="stats">
    <div><dt>Frames/s</dt><dd>{formatRate(bus.frames_per_s)}</dd></div>
    <div><dt>Utilization</dt><dd class:hot={bus.utilization > 0.8}>{formatPercent(bus.utilization)}</dd></div>
    <div><dt>Peak</dt><dd>{formatPercent(bus.utilization_peak)}</dd></div>
    <div><dt>Frames</dt><dd>{formatCount(bus.frames)}</dd></div>
    <div><dt>Error frames</dt><dd class:bad={bus.error_frames > 0}>{formatCount(bus.error_frames)}</dd></div>
  </dl>
  <dl class="errors" aria-label="Error counters">
    <div><dt>bus error</dt><dd class:bad={bus.errors.bus_error > 0}>{formatCount(bus.errors.bus_error)}</dd></div>
    <div><dt>bus off</dt><dd class:bad={bus.errors.bus_off > 0}>{formatCount(bus.errors.bus_off)}</dd></div>
    <div><dt>controller</dt><dd class:bad={bus.errors.controller > 0}>{formatCount(bus.errors.controller)}</dd></div>
    <div><dt>other</dt><dd class:bad={bus.errors.other > 0}>{formatCount(bus.errors.other)}</dd></div>
    <div><dt>total</dt><dd class:bad={errorTotal > 0}>{formatCount(errorTotal)}</dd></div>
  </dl>
  <BusChart {series} {theme} label="Frames per second and utilization of {bus.name} over the last minutes" />
</section>

<style>
  .bus { padding: 12px; display: grid; gap: 10px; min-width: 0; }
  .bus.crit { border: 2px solid var(--crit-solid); }
  header { display: flex; flex-wrap: wrap; gap: 10px; align-items: center; }
  dl { margin: 0; display: grid; grid-template-columns: repeat(auto-fill, minmax(9.5ch, 1fr)); gap: 6px 14px; }
  dt { font-size: 0.75rem; color: var(--muted); text-transform: uppercase; letter-spacing: 0.04em; }
  dd { margin: 0; font-weight: 700; font-size: 1.15rem; white-space: nowrap; }
  .errors dd { font-size: 1rem; }
  .bad { color: var(--crit); }
  .hot { color: var(--warn); }
</style>
