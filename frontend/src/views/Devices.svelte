<!-- Device tables per bus, filter bar and the detail panel of the selected device. -->
<script lang="ts">
  import { tick, untrack } from 'svelte';
  import DeviceDetail from '../components/DeviceDetail.svelte';
  import DeviceTable from '../components/DeviceTable.svelte';
  import {
    DEFAULT_SORT,
    groupDevices,
    nextSort,
    statusCounts,
    type DeviceFilter,
    type DeviceSort,
    type StatusFilter,
  } from '../lib/devices';
  import { trackPayloads, type PayloadView } from '../lib/payloads';
  import { powerView } from '../lib/power';
  import { useApp } from '../lib/stores/app.svelte';

  const app = useApp();
  const { telemetry, ui, problems } = app;

  let filter = $state<DeviceFilter>({ text: '', status: 'all' });
  let sort = $state<DeviceSort>(DEFAULT_SORT);
  let selectedKey = $state<string | null>(null);
  let payloads = $state.raw<ReadonlyMap<number, PayloadView>>(new Map());
  let returnFocusTo: HTMLElement | null = null;

  const stale = $derived(app.live.stale);
  const groups = $derived(groupDevices(telemetry.devices.values(), filter, sort, problems.devices));
  const counts = $derived(statusCounts(telemetry.devices.values()));
  const selected = $derived(selectedKey ? (telemetry.devices.get(selectedKey) ?? null) : null);

  // Remember each API's previous payload while its device is open, to mark changed bytes.
  $effect(() => {
    const d = selected;
    if (!d) return;
    payloads = trackPayloads(
      untrack(() => payloads),
      d.apis,
    );
  });

  let returnScroll = 0;
  let detailWrap: HTMLDivElement | undefined = $state();
  const inPlace = () => typeof window !== 'undefined' && window.matchMedia?.('(max-width: 1099px)').matches;

  function open(key: string) {
    if (key !== selectedKey) payloads = new Map();
    returnFocusTo = document.activeElement as HTMLElement | null;
    if (selectedKey === null) returnScroll = window.scrollY;
    selectedKey = key;
    // in place of the list: bring the detail's top just under the sticky header
    if (inPlace()) void tick().then(() => detailWrap?.scrollIntoView({ block: 'start' }));
  }

  function close() {
    selectedKey = null;
    payloads = new Map();
    if (inPlace()) requestAnimationFrame(() => window.scrollTo(0, returnScroll));
    returnFocusTo?.focus?.({ preventScroll: true });
    returnFocusTo = null;
  }

  const STATUS_OPTIONS: Array<{ value: StatusFilter; label: string }> = [
    { value: 'all', label: 'All' },
    { value: 'problem', label: 'Problems' },
    { value: 'offline', label: 'Offline' },
    { value: 'unanswered', label: 'No answer' },
    { value: 'missing', label: 'Missing' },
    { value: 'online', label: 'Online' },
  ];

  function countFor(v: StatusFilter): number {
    if (v === 'all') return counts.online + counts.offline + counts.unanswered + counts.missing;
    if (v === 'problem') return problems.devices.size;
    return counts[v];
  }
</script>

<div class="devices-view" class:with-detail={!!selected}>
  <div class="main">
    <div class="toolbar filters">
      <label class="search">
        <span class="visually-hidden">Filter devices</span>
        <input
          type="search"
          placeholder="Filter: name, model, maker, #number"
          value={filter.text}
          oninput={(e) => (filter = { ...filter, text: e.currentTarget.value })}
          data-testid="device-filter"
          autocomplete="off"
          spellcheck="false"
        />
      </label>
      <div class="status-filter" role="radiogroup" aria-label="Status filter">
        {#each STATUS_OPTIONS as o (o.value)}
          <button
            type="button"
            role="radio"
            aria-checked={filter.status === o.value}
            class:on={filter.status === o.value}
            data-testid="status-filter-{o.value}"
            onclick={() => (filter = { ...filter, status: o.value })}
          >
            {o.label} <span class="n">{countFor(o.value)}</span>
          </button>
        {/each}
      </div>
    </div>

    {#if !telemetry.ready}
      <p class="empty">Waiting for the server…</p>
    {:else if groups.length === 0}
      <p class="empty">No devices seen yet</p>
    {:else}
      {#each groups as g (g.bus)}
        <DeviceTable
          bus={g.bus}
          devices={g.devices}
          total={g.total}
          {sort}
          clock={telemetry.busNow(g.bus)}
          {stale}
          trouble={problems.trouble}
          problemKeys={problems.devices}
          narrow={ui.narrow}
          {selectedKey}
          onSort={(key) => (sort = nextSort(sort, key))}
          onOpen={open}
        />
      {/each}
    {/if}
  </div>

  {#if selected}
    <div class="detail-wrap" bind:this={detailWrap}>
      <DeviceDetail
        device={selected}
        {payloads}
        clock={telemetry.busNow(selected.bus)}
        {stale}
        trouble={problems.trouble.get(selected.key) ?? null}
        flagged={problems.devices.has(selected.key)}
        onAcknowledge={() => problems.acknowledgeDevice(selected.key)}
        onClose={close}
        logTime={app.logTime}
        power={powerView(selected, telemetry.devices.values())}
      />
    </div>
  {/if}
</div>

<style>
  .devices-view {
    display: grid;
    gap: 12px;
    grid-template-columns: minmax(0, 1fr);
  }
  .main { display: grid; gap: 14px; min-width: 0; align-content: start; }
  .filters { align-items: stretch; }
  .search { flex: 1 1 240px; }
  .search input { width: 100%; }
  .status-filter { display: flex; flex-wrap: wrap; gap: 4px; }
  .status-filter button { padding: 0 10px; font-weight: 600; }
  .status-filter button.on { background: var(--info-bg); border-color: var(--info); color: var(--text); }
  .n { color: var(--muted); font-weight: 500; min-width: 2ch; display: inline-block; }
  .detail-wrap {
    min-width: 0;
    scroll-margin-top: calc(var(--header-h, 0px) + 8px);
  }
  /* Phone / small tablet: the detail takes the list's place in the page (one page
     scroll, the sticky header with the verdict stays in sight); Close brings the list
     back where it was. */
  @media (max-width: 1099px) {
    .devices-view.with-detail .main { display: none; }
  }
  @media (min-width: 1100px) {
    .devices-view.with-detail { grid-template-columns: minmax(0, 1fr) minmax(380px, 34%); }
    .detail-wrap {
      position: sticky;
      top: var(--header-h, 160px);
      max-height: calc(100vh - var(--header-h, 160px) - 16px);
      overflow: auto;
      align-self: start;
    }
  }
</style>
