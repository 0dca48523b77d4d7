<!--
  cansniffer-style table: one row per (bus, arbitration id), bytes that changed in the
  last frame highlighted, rows fading once their id went silent. Windowed.
-->
<script lang="ts">
  import type { FrameRow } from '../lib/protocol';
  import { describeId } from '../lib/frc-id';
  import { frameOpacity } from '../lib/frames';
  import { formatCount, formatId, formatPeriod, hexBytes } from '../lib/format';
  import { frameKey } from '../lib/reducers';
  import VirtualList from './VirtualList.svelte';

  interface Props {
    rows: FrameRow[];
    logNow: number | null;
    narrow: boolean;
    showBus: boolean;
  }

  let { rows, logNow, narrow, showBus }: Props = $props();
  const rowHeight = $derived(narrow ? 64 : 34);
</script>

<VirtualList
  items={rows}
  {rowHeight}
  getKey={frameKey}
  label="CAN frames by id"
  testid="frames-table"
>
  {#snippet header()}
    <div class="row head" class:narrow class:nobus={!showBus} role="row">
      {#if showBus}<span role="columnheader" class="c-bus">Bus</span>{/if}
      <span role="columnheader" class="c-id">Id</span>
      <span role="columnheader" class="c-dec">Decoded (type · maker · class/index · device)</span>
      <span role="columnheader" class="c-dlc">DLC</span>
      <span role="columnheader" class="c-data">Data</span>
      <span role="columnheader" class="c-per">Period</span>
      <span role="columnheader" class="c-cnt">Count</span>
    </div>
  {/snippet}
  {#snippet row(r: FrameRow)}
    {@const d = describeId(r.id, r.extended)}
    {@const changed = new Set(r.changed)}
    <div
      class="row"
      class:narrow
      class:nobus={!showBus}
      class:err={r.error}
      role="row"
      data-testid="frames-row"
      data-id={r.id}
      style:height="{rowHeight}px"
      style:opacity={logNow === null ? 1 : frameOpacity(r, logNow)}
    >
      {#if showBus}<span role="cell" class="c-bus">{r.bus}</span>{/if}
      <span role="cell" class="c-id mono">{formatId(r.id, r.extended)}{r.fd ? ' FD' : ''}</span>
      <span role="cell" class="c-dec" title={d.label}>
        {#if d.fields && d.kind === 'device'}
          <span class="lbl">{d.known ?? `${d.manufacturer_name} ${d.device_type_name}`}</span>
          <span class="f">#{d.fields.device_number} · {d.fields.api_class}/{d.fields.api_index}</span>
        {:else}
          <span class="lbl">{d.label}</span>
        {/if}
      </span>
      <span role="cell" class="c-dlc">{r.dlc}</span>
      <span role="cell" class="c-data mono">
        {#each hexBytes(r.data) as byte, i (i)}<span class="byte" class:changed={changed.has(i)}>{byte}</span>{/each}
      </span>
      <span role="cell" class="c-per">{formatPeriod(r.period_ms)}</span>
      <span role="cell" class="c-cnt">{formatCount(r.count)}</span>
    </div>
  {/snippet}
</VirtualList>

<style>
  .row {
    display: grid;
    grid-template-columns: 8ch 11ch minmax(22ch, 1fr) 4ch 14em 9ch 9ch;
    gap: 0 10px;
    align-items: center;
    padding: 0 10px;
    min-width: 940px;
    white-space: nowrap;
    border-bottom: 1px solid color-mix(in srgb, var(--border) 40%, transparent);
    font-size: 0.9rem;
    transition: opacity 0.4s linear;
  }
  .row.nobus { grid-template-columns: 11ch minmax(22ch, 1fr) 4ch 14em 9ch 9ch; min-width: 860px; }
  .row > span { overflow: hidden; text-overflow: ellipsis; min-width: 0; }
  .head { font-size: 0.8rem; color: var(--muted); min-height: 34px; }
  .err { color: var(--crit); }
  .c-dlc, .c-per, .c-cnt { text-align: right; }
  .c-id { font-weight: 700; }
  .c-dec { display: flex; gap: 8px; }
  .c-dec .lbl { overflow: hidden; text-overflow: ellipsis; }
  .c-dec .f { color: var(--muted); flex: none; }
  .c-data { letter-spacing: 0; }

  .row.narrow,
  .row.narrow.nobus {
    min-width: 0;
    grid-template-columns: auto minmax(0, 1fr) auto;
    grid-template-areas:
      'id dec dec'
      'data data cnt'
      'bus dlc per';
    gap: 0 8px;
    padding: 4px 8px;
    align-content: center;
    font-size: 0.85rem;
  }
  .narrow.head { display: none; }
  .narrow .c-id { grid-area: id; }
  .narrow .c-dec { grid-area: dec; }
  .narrow .c-data { grid-area: data; }
  .narrow .c-cnt { grid-area: cnt; }
  .narrow .c-bus { grid-area: bus; color: var(--muted); font-size: 0.75rem; }
  .narrow .c-dlc { grid-area: dlc; text-align: left; color: var(--muted); font-size: 0.75rem; }
  .narrow .c-dlc::before { content: 'dlc '; }
  .narrow .c-per { grid-area: per; color: var(--muted); font-size: 0.75rem; }
</style>
