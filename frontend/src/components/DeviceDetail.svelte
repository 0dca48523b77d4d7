<!--
  Detail of one device: facts, then every API it sends with rate, period and the last
  payload, bytes that changed since the previous payload this browser saw highlighted,
  and decoded signals when the backend sends them (optional `signals` / `units`).
-->
<script lang="ts">
  import type { Device } from '../lib/protocol';
  import FaultChips from './FaultChips.svelte';
  import type { PayloadView } from '../lib/payloads';
  import type { PowerView } from '../lib/power';
  import { deviceRate, displayName, formatLastSeen, STATUS_LABEL, typeModel } from '../lib/devices';
  import {
    formatAge,
    formatApiId,
    formatCount,
    formatId,
    formatLogTime,
    formatPercent,
    formatPeriod,
    formatRate,
    formatSignal,
    hexBytes,
  } from '../lib/format';
  import { troubleSummary, type DeviceTrouble } from '../lib/problems';

  interface Props {
    device: Device;
    payloads: ReadonlyMap<number, PayloadView>;
    /** The server's log clock of the device's bus. */
    clock: number | null;
    stale?: boolean;
    /** This match's outages / faults (null: none). */
    trouble?: DeviceTrouble | null;
    /** It has an unacknowledged problem this match. */
    flagged?: boolean;
    onAcknowledge?: () => void;
    onClose: () => void;
    /** How a log time reads (a clock time, or a position in a replay). */
    logTime?: (t: number) => string;
    /** A PDH / PDP: total and per-channel currents with the roster's names (lib/power). */
    power?: PowerView | null;
  }

  let {
    device,
    payloads,
    clock,
    stale = false,
    trouble = null,
    flagged = false,
    onAcknowledge,
    onClose,
    logTime = formatLogTime,
    power = null,
  }: Props = $props();
  let closeButton: HTMLButtonElement | undefined = $state();

  // Move focus into the panel when it opens (keyboard and screen-reader users).
  $effect(() => {
    closeButton?.focus();
  });

  const apis = $derived([...device.apis].sort((a, b) => a.api_id - b.api_id));

  const online = $derived(device.status === 'online' && !stale);
  const status = $derived(
    stale
      ? { tone: 'off', label: 'UNKNOWN' }
      : {
          tone: device.status === 'online' ? 'ok' : device.status === 'offline' ? 'crit' : 'warn',
          label: STATUS_LABEL[device.status] ?? device.status,
        },
  );
  const summary = $derived(trouble ? troubleSummary(trouble, clock) : '');

  function ago(t: number | null): string {
    if (t === null) return 'never';
    return clock === null ? '—' : `${formatAge((clock - t) * 1000)} ago`;
  }

  /** Signal names are identifiers (snake_case): let them break after "_", never overlap. */
  function breakable(name: string): string {
    return name.replace(/_/g, '_\u200b');
  }

  function onKeydown(e: KeyboardEvent) {
    if (e.key === 'Escape') {
      e.preventDefault();
      onClose();
    }
  }
</script>

<!-- svelte-ignore a11y_no_noninteractive_element_interactions -->
<section class="detail panel" aria-labelledby="detail-title" data-testid="device-detail" onkeydown={onKeydown}>
  <header>
    <div class="title">
      <h2 id="detail-title">{displayName(device)}</h2>
      <span class="chip {status.tone}" data-testid="detail-status">{status.label}</span>
    </div>
    <button type="button" bind:this={closeButton} onclick={onClose} aria-label="Close device detail">Close</button>
  </header>

  {#if summary || flagged}
    <div class="this-match" class:flagged data-testid="detail-problem">
      <span><strong>This match:</strong> {summary || 'offline'}</span>
      {#if flagged && onAcknowledge}
        <button type="button" onclick={onAcknowledge} data-testid="detail-ack">Acknowledge</button>
      {/if}
    </div>
  {/if}

  <FaultChips deviceKey={device.key} />

  <dl class="facts">
    <div><dt>Key</dt><dd class="mono">{device.key}</dd></div>
    <div><dt>Bus</dt><dd>{device.bus}</dd></div>
    <div><dt>Manufacturer</dt><dd>{device.manufacturer_name} <span class="muted">({device.manufacturer})</span></dd></div>
    <div><dt>Device type</dt><dd>{device.device_type_name} <span class="muted">({device.device_type})</span></dd></div>
    <div><dt>Model</dt><dd>{device.model ?? '—'}</dd></div>
    <div><dt>Device number</dt><dd>{device.device_number}</dd></div>
    <div><dt>Frames</dt><dd>{formatCount(device.frames)} · {formatRate(deviceRate(device))}</dd></div>
    <div><dt>Bus share</dt><dd data-testid="device-load-share">{formatPercent(device.load_share)} <span class="muted">of {device.bus} bits</span></dd></div>
    <div><dt>First seen</dt><dd>{device.first_seen === null ? 'never' : logTime(device.first_seen)}</dd></div>
    <div><dt>Last seen</dt><dd>{formatLastSeen(device, clock, stale)}{online || device.last_seen === null ? '' : ' ago'}</dd></div>
    <div><dt>Offline after</dt><dd>{device.offline_after_ms == null ? '—' : `${formatAge(device.offline_after_ms)} silent`}</dd></div>
    <div><dt>Outages</dt><dd>{device.outages} <span class="muted">since start (longest {formatAge(device.longest_outage_ms)})</span></dd></div>
    <div><dt>Type / model</dt><dd>{typeModel(device)}</dd></div>
  </dl>

  {#if power}
    <h3 class="section-title">Power <span class="muted">{online ? '' : '(last known)'}</span></h3>
    <p class="total" data-testid="power-total">Total current <strong>{power.totalText}</strong></p>
    {#if power.channels.length > 0}
      <table class="channels" data-testid="power-channels">
        <thead><tr><th scope="col">Ch</th><th scope="col">Current</th><th scope="col">Powers</th></tr></thead>
        <tbody>
          {#each power.channels as c (c.channel)}
            <tr class:named={c.powers.length > 0} class:fault={c.breakerFault} data-testid="power-channel">
              <td class="mono">{c.channel}</td>
              <td class="mono amps">{c.text}{#if c.breakerFault} <span class="chip crit">breaker</span>{/if}</td>
              <td>{c.powers.length ? c.powers.join(', ') : '—'}</td>
            </tr>
          {/each}
        </tbody>
      </table>
    {/if}
  {/if}
  <h3 class="section-title">APIs <span class="muted">({apis.length})</span></h3>
  {#if apis.length === 0}
    <p class="empty">No frames from this device yet</p>
  {:else}
    <ul class="apis">
      {#each apis as api (api.api_id)}
        {@const p = payloads.get(api.api_id)}
        {@const changed = new Set(p?.changed ?? [])}
        <li class="api" data-testid="device-api">
          <div class="api-head">
            <span class="mono id" title="api id (class {api.api_class}, index {api.api_index})">{formatApiId(api.api_id)}</span>
            <span class="mono muted" data-testid="api-arbitration-id" title="arbitration id">{formatId(api.arbitration_id, true)}</span>
            <span data-testid="api-rate">{formatRate(online ? api.rate_hz : 0)}</span>
            <span>period {formatPeriod(api.period_ms)}</span>
            {#if api.expected_period_ms != null}<span class="muted">spec {formatPeriod(api.expected_period_ms)}</span>{/if}
            <span title="share of the bus's bits on the wire">{formatPercent(api.load_share)} of bus</span>
            <span class="muted">{formatCount(api.frames)} frames{online ? '' : ` · last ${ago(api.last_t)}`}</span>
          </div>
          <div class="payload mono" aria-label="Last payload" data-testid="api-payload">
            {#each hexBytes(api.last_data) as byte, i (i)}
              <span class="byte" class:changed={changed.has(i)}>{byte}</span>
            {/each}
            {#if hexBytes(api.last_data).length === 0}<span class="muted">(no data)</span>{/if}
          </div>
          {#if api.signals && Object.keys(api.signals).length > 0}
            <dl class="signals">
              {#each Object.entries(api.signals) as [name, value] (name)}
                <div class:on={value === true}>
                  <dt title={name}>{breakable(name)}</dt>
                  <dd>{formatSignal(value, api.units?.[name])}</dd>
                </div>
              {/each}
            </dl>
          {/if}
        </li>
      {/each}
    </ul>
  {/if}
</section>

<style>
  .detail {
    display: grid;
    gap: 12px;
    padding: 12px;
    min-width: 0;
    align-content: start;
  }
  header {
    display: flex;
    justify-content: space-between;
    gap: 8px;
    align-items: flex-start;
  }
  .title { display: flex; flex-wrap: wrap; gap: 8px; align-items: center; min-width: 0; }
  h2 { margin: 0; font-size: 1.3rem; overflow-wrap: anywhere; }
  .facts {
    margin: 0;
    display: grid;
    grid-template-columns: repeat(auto-fill, minmax(15ch, 1fr));
    gap: 8px 16px;
  }
  .facts div, .signals div { min-width: 0; }
  dt { font-size: 0.75rem; color: var(--muted); text-transform: uppercase; letter-spacing: 0.04em; }
  dd { margin: 0; font-weight: 600; overflow-wrap: anywhere; }
  .total { margin: 0; }
  .channels { border-collapse: collapse; width: 100%; max-width: 40rem; font-size: 0.95rem; }
  .channels th { text-align: left; font-size: 0.75rem; color: var(--muted); text-transform: uppercase; }
  .channels td, .channels th { padding: 2px 8px; border-bottom: 1px solid var(--border); }
  .channels .amps { text-align: right; white-space: nowrap; }
  .channels tr:not(.named) td:last-child { color: var(--muted); }
  .channels tr.fault td { color: var(--crit); }
  .apis { list-style: none; margin: 0; padding: 0; display: grid; gap: 8px; }
  .api {
    padding: 8px;
    border: 1px solid var(--border);
    border-radius: var(--radius);
    background: var(--surface-2);
    display: grid;
    gap: 6px;
  }
  .api-head { display: flex; flex-wrap: wrap; gap: 2px 14px; font-size: 0.9rem; }
  .id { font-weight: 700; }
  .payload { font-size: 1.05rem; display: flex; flex-wrap: wrap; gap: 2px; }
  .signals {
    margin: 0;
    display: grid;
    grid-template-columns: repeat(auto-fill, minmax(min(100%, 15ch), 1fr));
    gap: 6px 12px;
  }
  .signals dt {
    font-family: var(--mono);
    text-transform: none;
    letter-spacing: 0;
    font-size: 0.75rem;
    overflow-wrap: anywhere;
  }
  .signals dd { font-size: 0.95rem; }
  .signals .on dd { color: var(--warn); }
  .this-match {
    display: flex;
    flex-wrap: wrap;
    gap: 6px 12px;
    align-items: center;
    justify-content: space-between;
    padding: 8px 10px;
    border-radius: var(--radius);
    border: 1px solid var(--border);
  }
  .this-match.flagged { border-color: var(--warn); background: var(--warn-bg); }
</style>
