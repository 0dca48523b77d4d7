<!--
  One bus's devices: sortable headers (buttons, so keyboard works), rows that open the
  detail panel on click / Enter / Space, Up/Down to move between rows. Windowed; on a
  phone every row becomes a fixed-height card and the header a sort menu.
-->
<script lang="ts">
  import { tick } from 'svelte';
  import type { Device } from '../lib/protocol';
  import {
    displayName,
    formatLastSeen,
    STATUS_LABEL,
    typeModel,
    type DeviceSort,
    type DeviceSortKey,
  } from '../lib/devices';
  import { formatAge, formatCount, formatRate } from '../lib/format';
  import VirtualList from './VirtualList.svelte';

  interface Props {
    bus: string;
    devices: Device[];
    total: number;
    sort: DeviceSort;
    logNow: number | null;
    narrow: boolean;
    selectedKey: string | null;
    onSort: (key: DeviceSortKey) => void;
    onOpen: (key: string) => void;
  }

  let { bus, devices, total, sort, logNow, narrow, selectedKey, onSort, onOpen }: Props = $props();

  const COLUMNS: Array<{ key: DeviceSortKey; label: string; cls: string }> = [
    { key: 'name', label: 'Name', cls: 'c-name' },
    { key: 'manufacturer', label: 'Manufacturer', cls: 'c-mfr' },
    { key: 'type', label: 'Type / model', cls: 'c-type' },
    { key: 'device_number', label: '#', cls: 'c-num' },
    { key: 'status', label: 'Status', cls: 'c-status' },
    { key: 'frames_per_s', label: 'Frames/s', cls: 'c-fps' },
    { key: 'last_seen', label: 'Last seen', cls: 'c-seen' },
    { key: 'outages', label: 'Outages', cls: 'c-out' },
  ];

  const rowHeight = $derived(narrow ? 84 : 44);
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
      maxHeight={narrow ? '62vh' : '66vh'}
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
        <div
          class="row"
          class:selected={d.key === selectedKey}
          class:narrow
          role="row"
          tabindex="0"
          style:height="{rowHeight}px"
          aria-rowindex={index + 2}
          aria-selected={d.key === selectedKey}
          data-index={index}
          data-testid="device-row"
          data-key={d.key}
          data-status={d.status}
          onclick={() => onOpen(d.key)}
          onkeydown={(e) => onRowKey(e, d, index)}
        >
          <span role="cell" class="c-name" title={d.key}>{displayName(d)}</span>
          <span role="cell" class="c-mfr">{d.manufacturer_name}</span>
          <span role="cell" class="c-type">{typeModel(d)}</span>
          <span role="cell" class="c-num"><span class="k">#</span>{d.device_number}</span>
          <span role="cell" class="c-status">
            <span class="chip {d.status === 'online' ? 'ok' : d.status === 'offline' ? 'crit' : 'warn'}">
              {STATUS_LABEL[d.status] ?? d.status}
            </span>
          </span>
          <span role="cell" class="c-fps">{formatRate(d.frames_per_s)}</span>
          <span role="cell" class="c-seen"><span class="k">seen</span>{formatLastSeen(d, logNow)}</span>
          <span role="cell" class="c-out" title="Outages (longest {formatAge(d.longest_outage_ms)})">
            <span class="k">outages</span>{formatCount(d.outages)}
          </span>
        </div>
      {/snippet}
    </VirtualList>
  {/if}
</section>

<style>
  .bus-table { display: grid; gap: 6px; min-width: 0; }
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
      minmax(14ch, 2fr) minmax(11ch, 1.3fr) minmax(11ch, 1.3fr) 5ch 10ch 9ch 10ch 8ch;
    align-items: center;
    gap: 0 10px;
    padding: 0 10px;
    min-width: 760px;
    border-bottom: 1px solid color-mix(in srgb, var(--border) 50%, transparent);
    white-space: nowrap;
    cursor: pointer;
  }
  .row > span { overflow: hidden; text-overflow: ellipsis; min-width: 0; }
  .row:hover { background: var(--surface-2); }
  .row.selected { background: var(--info-bg); box-shadow: inset 4px 0 0 var(--info); }
  .row:focus-visible { outline-offset: -3px; }
  .row[data-status='offline'] .c-name { color: var(--crit); font-weight: 700; }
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
  .c-num, .c-fps, .c-seen, .c-out { text-align: right; }
  .head .c-num button, .head .c-fps button, .head .c-seen button, .head .c-out button { justify-content: flex-end; }
  .c-name { font-weight: 600; }
  .k { display: none; color: var(--muted); font-size: 0.8rem; margin-right: 0.4ch; }
  .c-num .k { display: inline; margin-right: 0; }

  .sortbar {
    display: flex;
    gap: 8px;
    align-items: center;
    padding: 4px 8px;
  }
  .sortpick { flex: 1; min-width: 0; }
  .sortbar label { display: flex; gap: 6px; align-items: center; }
  .sortbar select { flex: 1; min-width: 0; }

  /* Phone: a 3-line card per device, fixed height for the windowing. */
  .row.narrow {
    min-width: 0;
    grid-template-columns: minmax(0, 1fr) minmax(0, 1fr) auto;
    grid-template-areas:
      'name name status'
      'type mfr num'
      'fps seen out';
    gap: 2px 8px;
    padding: 6px 10px;
    align-content: center;
  }
  .narrow .c-name { grid-area: name; font-size: 1.05rem; }
  .narrow .c-status { grid-area: status; text-align: right; }
  .narrow .c-type { grid-area: type; font-size: 0.85rem; }
  .narrow .c-mfr { grid-area: mfr; font-size: 0.85rem; color: var(--muted); }
  .narrow .c-num { grid-area: num; }
  .narrow .c-fps { grid-area: fps; text-align: left; font-size: 0.85rem; }
  .narrow .c-seen { grid-area: seen; text-align: left; font-size: 0.85rem; }
  .narrow .c-out { grid-area: out; font-size: 0.85rem; }
  .narrow .k { display: inline; }
</style>
