<!--
  The match bar: robot mode in big type, then the few facts that tell a pit crew in
  two seconds whether the robot is alive (heartbeat), allowed to move (watchdog) and
  where it is in the match. All values have fixed-width slots.
-->
<script module lang="ts">
  export interface BusHeartbeat {
    bus: string;
    late: boolean;
    age: string;
    shown: boolean;
  }
</script>

<script lang="ts">
  import type { Mode } from '../lib/protocol';
  import type { ConnectionState } from '../lib/ws-client';
  import type { BatteryLine } from '../lib/power';
  import Lamp, { type LampTone } from './Lamp.svelte';

  interface Props {
    mode: Mode | null;
    modeLabel: string;
    /** System watchdog bit; null without a heartbeat. */
    actuators: boolean | null;
    alliance: 'red' | 'blue' | null;
    match: string;
    matchTitle?: string;
    matchTime: string;
    timeOfDay: string;
    heartbeatAge: string;
    heartbeatLate: boolean;
    /** e.g. "live" or "est. +1.2 s" when the server has been quiet. */
    heartbeatNote: string;
    hasHeartbeat: boolean;
    bus: string | null;
    buses: BusHeartbeat[];
    connection: ConnectionState;
    connectionDetail: string;
    onRetry?: () => void;
    /** The data is old (server gone or silent): grey, and said. */
    stale?: boolean;
    /** Phone: the mode and match time are in the compact header; show the rest. */
    factsOnly?: boolean;
    /** "clock" live, "recorded clock" in a replay (the log's heartbeat time). */
    clockLabel?: string;
    /** Battery now and its minimum this match ("12.3 V, min 10.9 V"). */
    battery?: BatteryLine | null;
  }

  let p: Props = $props();

  const connTone: Record<ConnectionState, LampTone> = {
    open: 'ok',
    connecting: 'warn',
    closed: 'crit',
    error: 'crit',
  };
  const connLabel: Record<ConnectionState, string> = {
    open: 'SERVER OK',
    connecting: 'CONNECTING',
    closed: 'NO SERVER',
    error: 'NO SERVER',
  };
</script>

<div class="bar" class:stale={p.stale} class:facts-only={p.factsOnly} data-mode={p.mode ?? 'none'} data-stale={p.stale ? 'true' : 'false'}>
  {#if !p.factsOnly}
    <div class="mode" data-testid="match-mode" aria-label="Robot mode {p.modeLabel}">
      {p.modeLabel}
      {#if p.stale}<span class="last">last known</span>{/if}
    </div>
  {/if}

  <div class="match">
    <div class="match-number" data-testid="match-number" title={p.matchTitle}>{p.match}</div>
    {#if !p.factsOnly}
      <div class="match-time" data-testid="match-time" aria-label="Match time">
        <span class="k">time</span>
        {p.matchTime}
      </div>
    {/if}
  </div>

  <div class="facts">
    <span class="fact hb">
      <Lamp
        testid="heartbeat-lamp"
        tone={!p.hasHeartbeat ? 'crit' : p.heartbeatLate ? 'crit' : 'ok'}
        label={!p.hasHeartbeat ? 'NO HEARTBEAT' : p.heartbeatLate ? 'HB LATE' : 'HB'}
        detail={p.hasHeartbeat ? p.heartbeatAge : undefined}
        title="Heartbeat age (robot program alive when under 100 ms)"
      />
      <span class="note" data-testid="heartbeat-note">{p.heartbeatNote}</span>
    </span>

    <span class="fact" data-testid="actuators">
      {#if p.actuators === null}
        <Lamp tone="off" label="ACTUATORS ?" />
      {:else if p.actuators}
        <Lamp tone="ok" label="ACTUATORS ON" title="System watchdog set: motors may run" />
      {:else}
        <Lamp tone="off" label="ACTUATORS OFF" title="System watchdog clear: motors held off" />
      {/if}
    </span>

    <span class="fact alliance {p.alliance ?? 'none'}" data-testid="alliance">
      {p.alliance === 'red' ? 'RED' : p.alliance === 'blue' ? 'BLUE' : '—'}
      <span class="visually-hidden">alliance</span>
    </span>

    {#if p.battery}
      <span class="fact batt tone-{p.battery.tone}" data-testid="match-battery" title={p.battery.title}>
        <span class="k">batt</span>
        <span class="v">{p.battery.text}</span>
      </span>
    {/if}

    <span class="fact clock" title="Robot clock (heartbeat, UTC shown in local time)">
      <span class="k">{p.clockLabel ?? 'clock'}</span>
      <span class="v" data-testid="time-of-day">{p.timeOfDay}</span>
    </span>

    <button
      class="fact conn"
      type="button"
      data-testid="connection-state"
      data-state={p.connection}
      title={p.connectionDetail}
      onclick={() => p.onRetry?.()}
      disabled={p.connection === 'open'}
    >
      <Lamp tone={connTone[p.connection]} label={connLabel[p.connection]} />
      {#if p.connection !== 'open'}<span class="note">{p.connectionDetail}</span>{/if}
    </button>

    {#if p.buses.length > 1}
      <ul class="buses" aria-label="Heartbeat per bus" data-testid="bus-heartbeats">
        {#each p.buses as b (b.bus)}
          <li class:shown={b.shown} title={b.shown ? 'shown above (freshest heartbeat)' : undefined}>
            <Lamp tone={b.late ? 'crit' : 'ok'} label={b.bus} detail={b.age} />
          </li>
        {/each}
      </ul>
    {/if}
  </div>
</div>

<style>
  .bar {
    display: grid;
    grid-template-columns: minmax(0, 1fr) auto;
    grid-template-areas:
      'mode match'
      'facts facts';
    gap: 6px 10px;
    padding: 6px 8px;
    background: var(--surface);
    border-bottom: 1px solid var(--border);
  }
  .mode {
    grid-area: mode;
    display: flex;
    align-items: center;
    justify-content: center;
    min-height: 52px;
    padding: 0 10px;
    border-radius: var(--radius);
    font-size: clamp(1.6rem, 7vw, 2.6rem);
    font-weight: 900;
    letter-spacing: 0.04em;
    color: #fff;
    background: var(--mode-disabled);
    white-space: nowrap;
  }
  [data-mode='autonomous'] .mode { background: var(--mode-auto); }
  [data-mode='teleop'] .mode { background: var(--mode-teleop); }
  [data-mode='test'] .mode { background: var(--mode-test); }
  [data-mode='none'] .mode { background: var(--crit-solid); font-size: clamp(1.2rem, 5vw, 1.8rem); }
  .stale .mode, .stale[data-mode] .mode { background: var(--off); color: #eee; }
  .stale .match, .stale .facts { filter: grayscale(1); opacity: 0.6; }
  .mode { flex-direction: column; line-height: 1.05; }
  .last { font-size: 0.7rem; font-weight: 700; letter-spacing: 0.04em; text-transform: uppercase; }
  .facts-only { grid-template-columns: minmax(0, 1fr); grid-template-areas: 'match' 'facts'; padding: 4px 8px; }
  .facts-only .match { align-items: flex-start; }
  .facts-only .match-number { font-size: 1.05rem; }

  .match {
    grid-area: match;
    display: flex;
    flex-direction: column;
    justify-content: center;
    align-items: flex-end;
    min-width: 0;
  }
  .match-number {
    font-size: clamp(1.15rem, 5vw, 1.8rem);
    font-weight: 800;
    white-space: nowrap;
  }
  .match-time {
    font-size: 1.2rem;
    font-weight: 700;
    white-space: nowrap;
  }
  .k {
    font-size: 0.7rem;
    font-weight: 600;
    text-transform: uppercase;
    color: var(--muted);
    letter-spacing: 0.05em;
  }
  .facts {
    grid-area: facts;
    display: flex;
    flex-wrap: wrap;
    gap: 2px 12px;
    align-items: center;
    min-width: 0;
  }
  .fact {
    display: inline-flex;
    align-items: center;
    gap: 6px;
    min-height: 28px;
  }
  .note {
    font-size: 0.75rem;
    color: var(--muted);
    white-space: nowrap;
  }
  .hb .note { min-width: 4ch; }
  .alliance {
    padding: 1px 8px;
    border-radius: 6px;
    font-weight: 800;
    color: #fff;
    min-width: 5.5ch;
    justify-content: center;
    background: var(--off);
    min-height: 26px;
  }
  .alliance.red { background: var(--alliance-red); }
  .alliance.blue { background: var(--alliance-blue); }
  .clock .v { font-weight: 700; min-width: 8ch; }
  .batt .v { font-weight: 700; white-space: nowrap; font-variant-numeric: tabular-nums; }
  .batt.tone-warn .v { color: var(--warn); }
  .batt.tone-crit .v { color: var(--crit); }
  .conn {
    min-height: var(--touch);
    background: transparent;
    border-color: var(--crit);
    padding: 0 10px;
    gap: 8px;
    max-width: 100%;
  }
  .conn .note { white-space: normal; text-align: left; }
  .conn:disabled {
    cursor: default;
    border-color: transparent;
    padding: 0;
    min-height: 28px;
    opacity: 1;
  }
  .buses {
    list-style: none;
    margin: 0;
    padding: 0;
    display: flex;
    flex-wrap: wrap;
    gap: 0 12px;
  }
  .buses li { opacity: 0.8; }
  .buses li.shown { opacity: 1; }
  .buses :global(.lamp) { font-size: 0.75rem; }
  .buses :global(.dot) { width: 10px; height: 10px; }

  @media (min-width: 900px) {
    .bar {
      grid-template-columns: auto auto minmax(0, 1fr);
      grid-template-areas: 'mode match facts';
      align-items: center;
      padding: 8px 16px;
      gap: 6px 24px;
    }
    .mode { min-width: 9ch; min-height: 48px; font-size: 1.7rem; }
    .match { align-items: flex-start; min-width: 11ch; }
    .facts { justify-content: flex-end; gap: 4px 18px; }
    .fact :global(.lamp) { font-size: 0.95rem; }
  }
</style>
