<!-- Event history, newest first, with severity / kind / bus filters. -->
<script lang="ts">
  import type { EventFilter, EventView } from '../lib/alarms';

  interface Props {
    events: EventView[];
    total: number;
    filter: EventFilter;
    kinds: string[];
    buses: string[];
    canShowMore: boolean;
    onFilter: (f: EventFilter) => void;
    onShowMore: () => void;
  }

  let { events, total, filter, kinds, buses, canShowMore, onFilter, onShowMore }: Props = $props();

  function set<K extends keyof EventFilter>(key: K, value: EventFilter[K]) {
    onFilter({ ...filter, [key]: value });
  }
</script>

<section class="timeline" aria-labelledby="events-title">
  <div class="head">
    <h2 id="events-title" class="section-title">Events <span class="muted">({total})</span></h2>
    <div class="toolbar">
      <label>
        Severity
        <select
          value={filter.severity}
          onchange={(e) => set('severity', e.currentTarget.value as EventFilter['severity'])}
          data-testid="event-filter-severity"
        >
          <option value="">all</option>
          <option value="critical">critical</option>
          <option value="warning">warning</option>
          <option value="info">info</option>
        </select>
      </label>
      <label>
        Kind
        <select value={filter.kind} onchange={(e) => set('kind', e.currentTarget.value)}>
          <option value="">all</option>
          {#each kinds as k (k)}<option value={k}>{k}</option>{/each}
        </select>
      </label>
      <label>
        Bus
        <select value={filter.bus} onchange={(e) => set('bus', e.currentTarget.value)}>
          <option value="">all</option>
          {#each buses as b (b)}<option value={b}>{b}</option>{/each}
        </select>
      </label>
    </div>
  </div>

  {#if events.length === 0}
    <p class="empty">No events{filter.severity || filter.kind || filter.bus ? ' match the filter' : ' yet'}</p>
  {:else}
    <ol class="events">
      {#each events as e (e.seq)}
        <li class="event {e.severity}" class:previous={e.origin === 'previous run'} data-testid="event-item" data-kind={e.kind}>
          <div class="when">
            <span class="at">{e.at}</span>
            <span class="ago muted">{e.ago}</span>
          </div>
          <div class="what">
            <span class="sev {e.severity}">{e.severityLabel}</span>
            {#if e.subject}<strong>{e.subject}</strong>{/if}
            <span class="msg">{e.message}</span>
            {#if e.count > 1}<span class="count" title="repeats folded into this event">×{e.count}</span>{/if}
            <span class="meta muted">{[e.bus, e.kind, e.context, e.origin === 'server' ? '' : e.origin].filter(Boolean).join(' · ')}</span>
          </div>
        </li>
      {/each}
    </ol>
    {#if canShowMore}
      <button type="button" class="more" onclick={onShowMore}>Show older events</button>
    {/if}
  {/if}
</section>

<style>
  .timeline { display: grid; gap: 10px; }
  .head {
    display: flex;
    flex-wrap: wrap;
    justify-content: space-between;
    align-items: center;
    gap: 8px;
  }
  .events {
    list-style: none;
    margin: 0;
    padding: 0 0 0 12px;
    border-left: 3px solid var(--border);
    display: grid;
    gap: 2px;
  }
  .event {
    position: relative;
    display: grid;
    grid-template-columns: 11ch minmax(0, 1fr);
    gap: 10px;
    padding: 6px 8px;
    border-radius: 6px;
  }
  .event::before {
    content: '';
    position: absolute;
    left: -20px;
    top: 12px;
    width: 11px;
    height: 11px;
    border-radius: 50%;
    background: var(--info);
    border: 2px solid var(--bg);
  }
  .event.critical::before { background: var(--crit); }
  .event.warning::before { background: var(--warn); }
  .event:nth-child(odd) { background: var(--surface); }
  .event.previous { opacity: 0.75; }
  .when { display: flex; flex-direction: column; font-size: 0.85rem; }
  .at { font-weight: 700; }
  .ago { font-size: 0.75rem; }
  .what {
    display: flex;
    flex-wrap: wrap;
    gap: 2px 8px;
    align-items: baseline;
    min-width: 0;
    overflow-wrap: anywhere;
  }
  .sev { font-size: 0.75rem; font-weight: 800; }
  .sev.critical { color: var(--crit); }
  .sev.warning { color: var(--warn); }
  .sev.info { color: var(--info); }
  .meta { font-size: 0.8rem; }
  .count { font-weight: 800; color: var(--warn); }
  .more { justify-self: start; }
  @media (max-width: 480px) {
    .event { grid-template-columns: minmax(0, 1fr); gap: 2px; }
    .when { flex-direction: row; gap: 8px; align-items: baseline; }
  }
</style>
