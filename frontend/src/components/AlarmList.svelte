<!-- Active alarms, already ordered (critical first) by the caller. -->
<script lang="ts">
  import type { AlarmView } from '../lib/alarms';

  interface Props {
    items: AlarmView[];
    /** False until the first snapshot: "no alarms" would be a lie before that. */
    ready: boolean;
    /** The data is old: "no active alarms" would be a lie too. */
    stale?: boolean;
  }

  let { items, ready, stale = false }: Props = $props();
</script>

{#if !ready}
  <p class="empty">Waiting for the server…</p>
{:else if items.length === 0 && stale}
  <p class="empty" data-testid="alarms-unknown">Alarms unknown: no live data from the server</p>
{:else if items.length === 0}
  <p class="empty all-clear" data-testid="alarms-clear">No active alarms</p>
{:else}
  <ul class="alarms" aria-label="Active alarms">
    {#each items as a (a.key)}
      <li class="alarm {a.severity}" data-testid="alarm-item" data-severity={a.severity} data-key={a.key}>
        <span class="chip {a.severity === 'critical' ? 'crit' : a.severity === 'warning' ? 'warn' : 'info'}">
          {a.severityLabel}
        </span>
        <strong class="subject">{a.subject}</strong>
        <span class="held" title="How long this has held">held {a.held}</span>
        <div class="msg">{a.message}</div>
        <div class="meta">
          <span>{a.bus}</span>
          {#if a.context}<span>{a.context}</span>{/if}
          <span class="kind">{a.kind}</span>
        </div>
      </li>
    {/each}
  </ul>
{/if}

<style>
  .alarms {
    list-style: none;
    margin: 0;
    padding: 0;
    display: grid;
    gap: 8px;
  }
  .alarm {
    display: grid;
    grid-template-columns: 10ch minmax(0, 1fr) auto;
    grid-template-areas:
      'chip subject held'
      '. msg msg'
      '. meta meta';
    gap: 2px 10px;
    align-items: center;
    padding: 10px 12px;
    background: var(--surface);
    border: 1px solid var(--border);
    border-left: 6px solid var(--info);
    border-radius: var(--radius);
  }
  .alarm.critical { border-left-color: var(--crit-solid); background: color-mix(in srgb, var(--crit-bg) 45%, var(--surface)); }
  .alarm.warning { border-left-color: var(--warn); }
  .chip { grid-area: chip; justify-content: center; justify-self: start; }
  .subject { grid-area: subject; font-size: 1.1rem; overflow-wrap: anywhere; min-width: 0; }
  .held { grid-area: held; font-weight: 700; white-space: nowrap; text-align: right; min-width: 10ch; }
  .msg { grid-area: msg; overflow-wrap: anywhere; min-width: 0; }
  .meta {
    grid-area: meta;
    display: flex;
    flex-wrap: wrap;
    gap: 2px 12px;
    font-size: 0.85rem;
    color: var(--muted);
    min-width: 0;
  }
  .kind { font-family: var(--mono); font-size: 0.8rem; }
  .all-clear { color: var(--ok); font-weight: 700; font-size: 1.2rem; }
  @media (max-width: 480px) {
    .alarm {
      grid-template-columns: minmax(0, 1fr) auto;
      grid-template-areas:
        'chip held'
        'subject subject'
        'msg msg'
        'meta meta';
      padding: 8px 10px;
    }
  }
</style>
