<!-- One bus: state, the controller with time and reason, OS health, load, errors, history chart. -->
<script lang="ts">
  import type { Bus } from '../lib/protocol';
  import type { BusSeries } from '../lib/bus-history';
  import { busHeadline, controllerView, COUNTERS_EXPLAINED } from '../lib/bus-health';
  import { formatAge, formatBitrate, formatCount, formatLogTime, formatPercent, formatRate } from '../lib/format';
  import BusChart from './BusChart.svelte';
  import BusHealthPanel from './BusHealthPanel.svelte';

  interface Props {
    bus: Bus;
    series: BusSeries | undefined;
    theme: string;
    /** The server's log clock of this bus. */
    clock?: number | null;
    /** A robot heartbeat is on this bus (a second bus usually has none: said, not alarmed). */
    heartbeat?: boolean;
    stale?: boolean;
    /** How a log time reads (a clock time, or a position in a replay). */
    logTime?: (t: number) => string;
  }

  let { bus, series, theme, clock = null, heartbeat = true, stale = false, logTime = formatLogTime }: Props = $props();

  // the worse of the frames' verdict and the OS controller's state
  const st = $derived(stale ? { tone: 'off', label: 'UNKNOWN' } : busHeadline(bus));
  const errorTotal = $derived(bus.errors.bus_error + bus.errors.bus_off + bus.errors.controller + bus.errors.other);
  const ctrl = $derived(bus.controller ? controllerView(bus.controller, clock, logTime, formatAge) : null);
  const threshold = $derived(bus.load_threshold ?? 0.8);
</script>

<section class="bus panel" class:crit={st.tone === 'crit'} aria-labelledby="bus-{bus.name}" data-testid="bus-card" data-bus={bus.name}>
  <header>
    <h2 id="bus-{bus.name}" class="section-title mono">{bus.name}</h2>
    <span class="chip {st.tone}" data-testid="bus-state">{st.label}</span>
    <span class="muted">{formatBitrate(bus.bitrate)}</span>
    {#if !heartbeat}<span class="muted nohb" data-testid="bus-no-heartbeat">no robot heartbeat on this bus</span>{/if}
  </header>
  {#if ctrl}
    <div class="controller tone-{ctrl.tone}" data-testid="bus-controller">
      <div class="line">
        <span class="muted label">Controller</span>
        <strong data-testid="controller-label">{ctrl.label}</strong>
        {#if ctrl.since}<span>{ctrl.since}</span>{/if}
        {#if ctrl.counters}<span class="mono" title={COUNTERS_EXPLAINED}>{ctrl.counters}</span>{/if}
      </div>
      <div class="why"><span data-testid="controller-reason">{ctrl.reason}</span> · <span class="muted">{ctrl.meaning}; {ctrl.source}</span></div>
      {#if ctrl.counters && !bus.health}<p class="explain muted">{COUNTERS_EXPLAINED}</p>{/if}
    </div>
  {/if}
  <BusHealthPanel health={bus.health} bus={bus.name} />
  <dl class="stats">
    <div><dt>Frames/s</dt><dd>{formatRate(bus.frames_per_s)}</dd></div>
    <div><dt>Utilization</dt><dd class:hot={bus.utilization > threshold}>{formatPercent(bus.utilization)}</dd></div>
    <div><dt>Peak</dt><dd>{formatPercent(bus.utilization_peak)}</dd></div>
    <div><dt>Frames</dt><dd>{formatCount(bus.frames)}</dd></div>
    <div><dt>Error frames</dt><dd class:bad={bus.error_frames > 0}>{formatCount(bus.error_frames)}</dd></div>
  </dl>
  <dl class="errors" aria-label="Error counters">
    <div title="protocol errors seen on the bus (bit, stuff, form, CRC, ACK)"><dt>bus error</dt><dd class:bad={bus.errors.bus_error > 0}>{formatCount(bus.errors.bus_error)}</dd></div>
    <div title="the controller went bus-off (stopped sending)"><dt>bus off</dt><dd class:bad={bus.errors.bus_off > 0}>{formatCount(bus.errors.bus_off)}</dd></div>
    <div title="controller state reports (warning, passive, overflow)"><dt>controller</dt><dd class:bad={bus.errors.controller > 0}>{formatCount(bus.errors.controller)}</dd></div>
    <div title="other error frames (no ACK, arbitration lost, transceiver ...)"><dt>other</dt><dd class:bad={bus.errors.other > 0}>{formatCount(bus.errors.other)}</dd></div>
    <div><dt>total</dt><dd class:bad={errorTotal > 0}>{formatCount(errorTotal)}</dd></div>
  </dl>
  <BusChart {series} {theme} {threshold} label="Utilization and frames per second of {bus.name} over the last minutes" />
</section>

<style>
  .bus { padding: 12px; display: grid; gap: 10px; min-width: 0; }
  .bus.crit { border: 2px solid var(--crit-solid); }
  header { display: flex; flex-wrap: wrap; gap: 10px; align-items: center; }
  .nohb { font-size: 0.85rem; }
  .controller { display: grid; gap: 2px; padding: 6px 10px; border-radius: var(--radius); border: 1px solid var(--border); }
  .controller.tone-warn { border-color: var(--warn); }
  .controller.tone-warn strong { color: var(--warn); }
  .controller.tone-crit { border: 2px solid var(--crit-solid); }
  .controller.tone-crit strong { color: var(--crit); }
  .controller.tone-ok strong { color: var(--ok); }
  .line { display: flex; flex-wrap: wrap; gap: 4px 10px; align-items: baseline; }
  .label { font-size: 0.75rem; text-transform: uppercase; letter-spacing: 0.04em; }
  .why { font-size: 0.9rem; overflow-wrap: anywhere; }
  .explain { margin: 0; font-size: 0.8rem; }
  dl { margin: 0; display: grid; grid-template-columns: repeat(auto-fill, minmax(9.5ch, 1fr)); gap: 6px 14px; }
  dt { font-size: 0.75rem; color: var(--muted); text-transform: uppercase; letter-spacing: 0.04em; }
  dd { margin: 0; font-weight: 700; font-size: 1.15rem; white-space: nowrap; }
  .errors dd { font-size: 1rem; }
  .bad { color: var(--crit); }
  .hot { color: var(--warn); }
</style>
