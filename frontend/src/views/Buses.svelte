<!-- Per-bus state, OS bus health, load and errors, plus the frame sources feeding the server. -->
<script lang="ts">
  import BusCard from '../components/BusCard.svelte';
  import { formatCount } from '../lib/format';
  import { replayBadge } from '../lib/replay';
  import { useApp } from '../lib/stores/app.svelte';

  const app = useApp();
  const { telemetry, history, ui } = app;
  const buses = $derived([...telemetry.buses.values()].sort((a, b) => a.name.localeCompare(b.name)));

  const SOURCE_TONE: Record<string, string> = {
    active: 'ok',
    connecting: 'warn',
    waiting: 'off',
    stopped: 'off',
    error: 'crit',
  };
</script>

<div class="buses-view">
  {#if !telemetry.ready}
    <p class="empty">Waiting for the server…</p>
  {:else if buses.length === 0}
    <p class="empty">No bus seen yet</p>
  {:else}
    <div class="grid">
      {#each buses as bus (bus.name)}
        <BusCard
          {bus}
          series={history.history.get(bus.name)}
          theme={ui.theme}
          clock={telemetry.busNow(bus.name)}
          heartbeat={telemetry.match.has(bus.name)}
          stale={app.live.stale}
          logTime={app.logTime}
        />
      {/each}
    </div>
  {/if}

  {#if telemetry.sources.length > 0}
    <section class="sources panel" aria-labelledby="sources-title">
      <h2 id="sources-title" class="section-title">Sources</h2>
      <ul>
        {#each telemetry.sources as s (s.name)}
          <li>
            <strong class="mono">{s.name}</strong>
            <span class="muted">{s.kind}</span>
            <span class="chip {SOURCE_TONE[s.status] ?? 'off'}">{s.status}</span>
            <span>{formatCount(s.frames)} frames</span>
            {#if s.bad_lines > 0}<span class="warn">{formatCount(s.bad_lines)} bad lines</span>{/if}
            {#if s.errors > 0}<span class="bad">{s.errors} errors</span>{/if}
            {#if s.details?.type === 'replay'}
              {@const b = replayBadge({ details: s.details, status: s.status })}
              <span class="replay">{b.file} · {b.detail}</span>
            {/if}
            {#if s.last_error}<span class="bad err">{s.last_error}</span>{/if}
          </li>
        {/each}
      </ul>
    </section>
  {/if}
</div>

<style>
  .buses-view { display: grid; gap: 14px; }
  .replay { font-weight: 600; }
  .grid { display: grid; gap: 14px; grid-template-columns: repeat(auto-fit, minmax(min(100%, 520px), 1fr)); }
  .sources { padding: 12px; display: grid; gap: 8px; }
  ul { list-style: none; margin: 0; padding: 0; display: grid; gap: 6px; }
  li { display: flex; flex-wrap: wrap; gap: 4px 12px; align-items: center; overflow-wrap: anywhere; }
  .bad { color: var(--crit); }
  .warn { color: var(--warn); }
  .err { font-size: 0.85rem; }
</style>
