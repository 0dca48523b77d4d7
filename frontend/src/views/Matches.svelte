<!-- Matches: the current match live, earlier ones since start-up below it, each with its
     verdict line, battery minimum, problems and root-cause hints (GET /api/matches). -->
<script lang="ts">
  import { onMount } from 'svelte';
  import {
    CAUSE_WORDS,
    loadMatches,
    matchTone,
    modeTimeline,
    orderMatches,
    voltsText,
    voltsTone,
    type MatchReport,
  } from '../lib/matches';

  const POLL_MS = 2000;
  let matches: MatchReport[] = $state.raw([]);
  let error: string | null = $state(null);
  let loaded = $state(false);

  async function refresh(): Promise<void> {
    try {
      matches = orderMatches(await loadMatches());
      error = null;
    } catch (e) {
      error = e instanceof Error ? e.message : String(e);
    } finally {
      loaded = true;
    }
  }

  onMount(() => {
    void refresh();
    const timer = setInterval(() => void refresh(), POLL_MS);
    return () => clearInterval(timer);
  });

  const TONE: Record<string, string> = { critical: 'crit', warning: 'warn', ok: 'ok', info: 'info' };
</script>

<div class="matches-view" data-testid="matches-view">
  {#if error}
    <p class="empty" role="status">Matches unavailable: {error}</p>
  {/if}
  {#if !loaded}
    <p class="empty">Loading matches…</p>
  {:else if matches.length === 0}
    <p class="empty">No match yet: a match starts with the heartbeat's match number, or when the robot is enabled</p>
  {:else}
    {#each matches as m (m.match_id)}
      <section class="panel match" data-testid="match" data-id={m.match_id} data-live={m.live}>
        <h2 class="verdict {TONE[matchTone(m)]}" data-testid="match-verdict">
          {#if m.live}<span class="chip info">LIVE</span>{/if}
          {m.verdict}
        </h2>
        <p class="facts">
          <span>{modeTimeline(m)}</span>
          <span>{m.duration_s.toFixed(0)} s</span>
          {#if m.live && m.battery_now != null}
            <span class={TONE[voltsTone(m.battery_now)]} data-testid="match-battery-now">
              battery now {voltsText(m.battery_now)}
            </span>
          {/if}
          <span class={TONE[voltsTone(m.min_voltage)]} data-testid="match-min-voltage">
            battery min {voltsText(m.min_voltage)}
          </span>
          <span>peak load {(m.peak_bus_load * 100).toFixed(0)} %</span>
          {#if m.error_frames > 0}<span class="warn">{m.error_frames} error frames</span>{/if}
        </p>
        {#if m.problems.length > 0}
          <ul class="problems">
            {#each m.problems as p (p.events[0])}
              <li class={TONE[p.severity]}>
                {p.text}
                {#if p.cause && p.cause !== 'unknown'}<span class="chip {TONE[p.severity]}">{CAUSE_WORDS[p.cause] ?? p.cause}</span>{/if}
              </li>
            {/each}
          </ul>
        {/if}
        {#each m.hints as hint (hint)}
          <p class="hint">Check: {hint}</p>
        {/each}
        {#if m.devices.some((d) => d.faults.length || d.sticky_faults.length)}
          <ul class="devices">
            {#each m.devices.filter((d) => d.faults.length || d.sticky_faults.length) as d (d.device.key)}
              <li>
                <strong>{d.device.name ?? d.device.label}</strong>
                {#each d.faults as f (f)}<span class="chip warn">{f}</span>{/each}
                {#each d.sticky_faults as f (f)}<span class="chip off">{f} (since power-up)</span>{/each}
              </li>
            {/each}
          </ul>
        {/if}
      </section>
    {/each}
  {/if}
</div>

<style>
  .matches-view {
    display: grid;
    gap: 12px;
  }
  .match {
    padding: 12px;
  }
  .verdict {
    margin: 0 0 6px;
    font-size: 1.05rem;
    overflow-wrap: anywhere;
  }
  .facts {
    display: flex;
    flex-wrap: wrap;
    gap: 4px 14px;
    margin: 0 0 6px;
    color: var(--muted);
  }
  .problems,
  .devices {
    margin: 6px 0;
    padding-left: 18px;
  }
  .problems li,
  .devices li {
    margin: 2px 0;
    overflow-wrap: anywhere;
  }
  .hint {
    margin: 4px 0;
    padding: 4px 8px;
    border-left: 3px solid var(--warn);
    background: var(--warn-bg);
  }
  .crit {
    color: var(--crit);
  }
  .warn {
    color: var(--warn);
  }
  .empty {
    color: var(--muted);
  }
</style>
