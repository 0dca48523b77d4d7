<!--
  One bus's devices: sortable headers (buttons, so keyboard works), rows that open the
  detail panel on click / Enter / Space, Up/Down to move between rows. Windowed on the
  page's scroll; on a phone every row becomes a fixed-height card and the header a sort
  menu. Columns give way to the name as the table narrows (container queries), so a
  name is never cut. A device with an outage, fault or reset this match stays amber
  with what happened ("1 outage, 1.5 s, 20 s ago") until acknowledged.
-->
<script lang="ts">
  import { tick } from 'svelte';
  import type { Device } from '../lib/protocol';
  import {
    deviceRate,
    displayName,
    formatLastSeen,
    STATUS_LABEL,
    typeModel,
    type DeviceSort,
    type DeviceSortKey,
  } from '../lib/devices';
  import { formatAge, formatRate } from '../lib/format';
  import { troubleSummary, type DeviceTrouble } from '../lib/problems';
  import VirtualList from './VirtualList.svelte';

  interface Props {
    bus: string;
    devices: Device[];
    total: number;
    sort: DeviceSort;
    /** The server's log clock of this bus (ages are measured on it). */
    clock: number | null;
    /** The data is old: states read "unknown", not "online". */
    stale: boolean;
    /** This match's outages / faults per device key (lib/problems). */
    trouble: ReadonlyMap<string, DeviceTrouble>;
    /** Devices with an unacknowledged problem (highlighted). */
    problemKeys: ReadonlySet<string>;
    narrow: boolean;
    selectedKey: string | null;
    onSort: (key: DeviceSortKey) => void;
    onOpen: (key: string) => void;
  }

  let { bus, devices, total, sort, clock, stale, trouble, problemKeys, narrow, selectedKey, onSort, onOpen }: Props =
    $props();

  const COLUMNS: Array<{ key: DeviceSortKey; label: string; cls: string }> = [
    { key: 'name', label: 'Name', cls: 'c-name' },
    { key: 'manufacturer', label: 'Manufacturer', cls: 'c-mfr' },
    { key: 'type', label: 'Type / model', cls: 'c-type' },
    { key: 'device_number', label: '#', cls: 'c-num' },
    { key: 'status', label: 'Status', cls: 'c-status' },
    { key: 'frames_per_s', label: 'Frames/s', cls: 'c-fps' },
    { key: 'last_seen', label: 'Last seen', cls: 'c-seen' },
    { key: 'outages', label: 'This match', cls: 'c-out' },
  ];

  const rowHeight = $derived(narrow ? 112 : 48);

  function chip(d: Device): { tone: string; label: string; status: string } {
    if (stale) return { tone: 'off', label: 'UNKNOWN', status: 'unknown' };
    const tone = d.status === 'online' ? 'ok' : d.status === 'offline' ? 'crit' : 'warn';
    return { tone, label: STATUS_LABEL[d.status] ?? d.status, status: d.status };
  }

  function matchText(d: Device): string {
    const t = trouble.get(d.key);
    const text = t ? troubleSummary(t, clock) : '';
    if (text) return text;
    return d.outages > 0 ? `${d.outages} since start` : '—';
  }
  let list: VirtualList<Device> | undefined = $state();

  function ariaSort(key: DeviceSortKey): 'ascending' | 'descending' | 'none' {
    return sort.key === key ? (sort.dir === 'asc' ? 'ascending' : 'descending') : 'none';
  }


  async function focusRow(index: number) {
    if (index < 0 || index >= devices.length) return;
    list?.scrollToIndex(index);
    await tick();
    list?.element()?.querySelector<HTMLElement>(`[data-index="${index}"]`)?.focus();
  }

  function onRowKey(e: KeyboardEvent, d: Device, index: number) {
    if (e.key === 'Enter' || e.key === ' ') {
      e.preventDefault();
      onOpen(d.key);
    } else if (e.key === 'ArrowDown') {
      e.preventDefault();
      void focusRow(index + 1);
    } else if (e.key === 'ArrowUp') {
      e.preventDefault();
      void focusRow(index - 1);
    }
  }
</script>

<section class="bus-table" aria-label="Devices on {bus}">
  <h3 class="title">
    <span class="mono">{bus}</span>
    <span class="muted">{devices.length === total ? `${total} devices` : `${devices.length} of ${total} devices`}</span>
  </h3>
  {#if devices.length === 0}
    <p class="empty">No device matches the filter</p>
  {:else}
    <VirtualList
      bind:this={list}
      items={devices}
      {rowHeight}
      getKey={(d) => d.key}
      label="Devices on {bus}"
    >
      {#snippet header()}
        {#if narrow}
          <div class="sortbar" role="row">
            <div role="columnheader" class="sortpick">
              <label>
                <span class="muted">Sort</span>
                <select value={sort.key} onchange={(e) => onSort(e.currentTarget.value as DeviceSortKey)} aria-label="Sort devices by">
                  {#each COLUMNS as c (c.key)}<option value={c.key}>{c.label}</option>{/each}
                </select>
              </label>
            </div>
            <button type="button" onclick={() => onSort(sort.key)} aria-label="Reverse sort order">
              {sort.dir === 'asc' ? '▲ asc' : '▼ desc'}
            </button>
          </div>
        {:else}
          <div class="row head" role="row">
            {#each COLUMNS as c (c.key)}
              <span role="columnheader" class={c.cls} aria-sort={ariaSort(c.key)}>
                <button type="button" onclick={() => onSort(c.key)} data-testid="sort-{c.key}">
                  {c.label}
                  <span class="arrow" aria-hidden="true">{sort.key === c.key ? (sort.dir === 'asc' ? '▲' : '▼') : ''}</span>
                </button>
              </span>
            {/each}
          </div>
        {/if}
      {/snippet}
      {#snippet row(d: Device, index: number)}
        {@const c = chip(d)}
        {@const flagged = problemKeys.has(d.key)}
        <div
          class="row"
          class:selected={d.key === selectedKey}
          class:narrow
          class:flagged
          class:offline={!stale && d.status === 'offline'}
          role="row"
          tabindex="0"
          style:height="{rowHeight}px"
          aria-rowindex={index + 2}
          aria-selected={d.key === selectedKey}
          data-index={index}
          data-testid="device-row"
          data-key={d.key}
          data-status={c.status}
          data-flagged={flagged ? 'true' : 'false'}
          onclick={() => onOpen(d.key)}
          onkeydown={(e) => onRowKey(e, d, index)}
        >
          <span role="cell" class="c-name" title="{displayName(d)} ({d.key})" data-testid="device-name">{displayName(d)}</span>
          <span role="cell" class="c-mfr">{d.manufacturer_name}</span>
          <span role="cell" class="c-type" title={typeModel(d)}>{typeModel(d)}</span>
          <span role="cell" class="c-num"><span class="k">#</span>{d.device_number}</span>
          <span role="cell" class="c-status">
            <span class="chip {c.tone}" data-testid="device-status">{c.label}</span>
          </span>
          <span role="cell" class="c-fps"><span class="k">rate</span>{formatRate(deviceRate(d))}</span>
          <span role="cell" class="c-seen"><span class="k">seen</span>{formatLastSeen(d, clock, stale)}</span>
          <span
            role="cell"
            class="c-out"
            title="This match (since start: {d.outages} outages, longest {formatAge(d.longest_outage_ms)})"
          >
            <span class="k">this match</span><span data-testid="device-problem">{matchText(d)}</span>
          </span>
        </div>
      {/snippet}
    </VirtualList>
  {/if}
</section>

<style>
  .bus-table { display: grid; gap: 6px; min-width: 0; container-type: inline-size; }
  .title {
    margin: 0;
    display: flex;
    gap: 12px;
    align-items: baseline;
    font-size: 1rem;
  }
  .row {
    display: grid;
    grid-template-columns:
      minmax(16ch, 2.2fr) minmax(10ch, 1fr) minmax(10ch, 1.3fr) 4ch 10ch 8ch 9ch minmax(14ch, 1.6fr);
    align-items: center;
    gap: 0 10px;
    padding: 0 10px;
    border-bottom: 1px solid color-mix(in srgb, var(--border) 50%, transparent);
    cursor: pointer;
  }
  .row > span { overflow: hidden; text-overflow: ellipsis; min-width: 0; white-space: nowrap; }
  /* names wrap (two lines fit a row) instead of being cut */
  .row > .c-name, .row > .c-type {
    white-space: normal;
    overflow-wrap: anywhere;
    line-height: 1.15;
    display: -webkit-box;
    -webkit-box-orient: vertical;
    -webkit-line-clamp: 2;
    line-clamp: 2;
  }
  .row:hover { background: var(--surface-2); }
  .row.selected { background: var(--info-bg); box-shadow: inset 4px 0 0 var(--info); }
  .row:focus-visible { outline-offset: -3px; }
  .row.offline .c-name { color: var(--crit); font-weight: 700; }
  .row.flagged { box-shadow: inset 6px 0 0 var(--warn); background: color-mix(in srgb, var(--warn-bg) 40%, transparent); }
  .row.flagged.offline { box-shadow: inset 6px 0 0 var(--crit-solid); background: color-mix(in srgb, var(--crit-bg) 35%, transparent); }
  .row.flagged .c-out { color: var(--warn); font-weight: 700; white-space: normal; line-height: 1.15; }
  .row.flagged.offline .c-out { color: var(--crit); }
  .head { cursor: default; min-height: 44px; }
  .head:hover { background: transparent; }
  .head button {
    width: 100%;
    min-height: var(--touch);
    padding: 0 2px;
    border: 0;
    background: transparent;
    text-align: left;
    font-size: 0.85rem;
    color: var(--muted);
    display: flex;
    gap: 4px;
    align-items: center;
  }
  .head [aria-sort='ascending'] button,
  .head [aria-sort='descending'] button { color: var(--text); }
  .arrow { display: inline-block; width: 1.2ch; }
  .c-num, .c-fps, .c-seen { text-align: right; }
  .head .c-num button, .head .c-fps button, .head .c-seen button { justify-content: flex-end; }
  .c-name { font-weight: 600; }
  .k { display: none; color: var(--muted); font-size: 0.8rem; margin-right: 0.4ch; }
  .c-num .k { display: inline; margin-right: 0; }
  /* a narrower table (the detail open beside it): the maker goes first, then the type */
  @container (max-width: 1000px) {
    .row:not(.narrow) { grid-template-columns: minmax(16ch, 2.2fr) minmax(10ch, 1.2fr) 4ch 10ch 8ch 9ch minmax(12ch, 1.4fr); }
    .row:not(.narrow) > .c-mfr { display: none; }
  }
  @container (max-width: 860px) {
    .row:not(.narrow) { grid-template-columns: minmax(16ch, 2.4fr) 4ch 10ch 8ch 9ch minmax(12ch, 1.4fr); }
    .row:not(.narrow) > .c-type { display: none; }
  }
  @container (max-width: 640px) {
    .row:not(.narrow) { grid-template-columns: minmax(14ch, 2fr) 4ch 10ch 8ch minmax(12ch, 1.4fr); }
    .row:not(.narrow) > .c-seen { display: none; }
  }

  .sortbar {
    display: flex;
    gap: 8px;
    align-items: center;
    padding: 4px 8px;
  }
  .sortpick { flex: 1; min-width: 0; }
  .sortbar label { display: flex; gap: 6px; align-items: center; }
  .sortbar select { flex: 1; min-width: 0; }

  /* Phone: a card per device, fixed height for the windowing. */
  .row.narrow {
    grid-template-columns: minmax(0, 1fr) minmax(0, 1fr) auto;
    grid-template-areas:
      'name name status'
      'type type num'
      'fps seen seen'
      'out out out';
    gap: 2px 8px;
    padding: 6px 10px;
    align-content: center;
  }
  .narrow .c-name { grid-area: name; font-size: 1.05rem; }
  .narrow .c-status { grid-area: status; text-align: right; align-self: start; }
  .narrow .c-type { grid-area: type; font-size: 0.85rem; -webkit-line-clamp: 1; line-clamp: 1; }
  .narrow .c-mfr { display: none; }
  .narrow .c-num { grid-area: num; }
  .narrow .c-fps { grid-area: fps; text-align: left; font-size: 0.85rem; }
  .narrow .c-seen { grid-area: seen; text-align: left; font-size: 0.85rem; }
  .narrow .c-out { grid-area: out; font-size: 0.85rem; }
  .narrow .k { display: inline; }
</style>
