<!--
  The one answer, largest on screen: "CAN OK" or "N PROBLEMS" with the worst one in
  words, colour-coded (and always in words). Beside it, one chip per bus with its own
  verdict, devices online / expected and load; a REPLAY badge and the recording. On a
  phone (`compact`) one row also keeps the robot mode, match time and battery voltage,
  so the sticky header stays under 120 px.
-->
<script lang="ts">
  import type { BusChip, Verdict } from '../lib/verdict';
  import type { ReplayBadge } from '../lib/replay';
  import type { Mode } from '../lib/protocol';
  import BusChips from './BusChips.svelte';

  interface Props {
    verdict: Verdict;
    chips: BusChip[];
    compact: boolean;
    /** Phone only: the robot's mode, match time and battery, beside the verdict. */
    mode?: Mode | null;
    modeLabel?: string;
    matchTime?: string;
    battery?: { text: string; tone: string } | null;
    replay: ReplayBadge | null;
    /** "REC 31.6 MB · 120,000 frames" while recording. */
    recording: string | null;
    stale: boolean;
    onOpenProblems?: () => void;
  }

  let p: Props = $props();
</script>

<section
  class="verdict tone-{p.verdict.tone}"
  class:compact={p.compact}
  aria-label="CAN verdict"
  data-testid="verdict"
  data-tone={p.verdict.tone}
>
  <button
    type="button"
    class="answer"
    onclick={() => p.onOpenProblems?.()}
    title={p.verdict.worst || p.verdict.headline}
    aria-describedby="verdict-worst"
  >
    <span class="headline" data-testid="verdict-headline">{p.verdict.headline}</span>
    {#if p.verdict.worst}
      <span class="worst" id="verdict-worst" data-testid="verdict-worst">{p.verdict.worst}</span>
    {/if}
  </button>

  {#if p.compact}
    <div class="mini" class:stale={p.stale}>
      {#if p.replay}<span class="tag replay" data-testid="replay-badge" title={p.replay.title}>{p.replay.label}</span>{/if}
      <span class="mode" data-mode={p.mode ?? 'none'} data-testid="compact-mode">{p.modeLabel ?? '—'}</span>
      <span class="time" data-testid="compact-time"><span class="k">time</span>{p.matchTime ?? '—'}</span>
      <span class="batt tone-{p.battery?.tone ?? 'off'}" data-testid="compact-battery" title="Battery voltage at the power distribution (PDH / PDP)">
        <span class="k">batt</span>{p.battery?.text ?? '—'}
      </span>
    </div>
  {:else}
    <BusChips chips={p.chips} />
    <div class="badges">
      {#if p.replay}
        <span class="tag replay" data-testid="replay-badge" title={p.replay.title}>
          <strong>{p.replay.label}</strong>
          <span class="file mono">{p.replay.file}</span>
          <span class="detail" data-testid="replay-detail">{p.replay.detail}</span>
        </span>
      {/if}
      {#if p.recording}
        <span class="tag rec" data-testid="recording-badge"><strong>● REC</strong> {p.recording}</span>
      {/if}
    </div>
  {/if}
</section>

<style>
  .verdict {
    display: grid;
    /* a fixed first column: the worst line changing every second must not move the chips
       (nor change the sticky header's height, which every sticky element depends on) */
    grid-template-columns: minmax(18rem, 30rem) minmax(0, 1fr) auto;
    align-items: center;
    gap: 8px 16px;
    padding: 8px 16px;
    background: var(--surface);
    border-bottom: 1px solid var(--border);
    border-left: 10px solid var(--off);
  }
  .tone-ok { border-left-color: var(--ok); }
  .tone-warn { border-left-color: var(--warn); }
  .tone-crit { border-left-color: var(--crit-solid); background: color-mix(in srgb, var(--crit-bg) 55%, var(--surface)); }
  .answer {
    display: grid;
    gap: 0;
    justify-items: start;
    text-align: left;
    min-width: 0;
    min-height: 0;
    padding: 0;
    border: 0;
    background: transparent;
    cursor: pointer;
  }
  .answer:hover { background: transparent; }
  .headline {
    font-size: clamp(2rem, 4vw, 3rem);
    font-weight: 900;
    letter-spacing: 0.03em;
    line-height: 1.05;
    white-space: nowrap;
  }
  .tone-ok .headline { color: var(--ok); }
  .tone-warn .headline { color: var(--warn); }
  .tone-crit .headline { color: var(--crit); }
  .tone-off .headline { color: var(--muted); }
  .worst {
    font-size: 1rem;
    font-weight: 700;
    max-width: 60ch;
    overflow-wrap: anywhere;
    display: -webkit-box;
    -webkit-box-orient: vertical;
    -webkit-line-clamp: 2;
    line-clamp: 2;
    overflow: hidden;
  }
  .badges { display: flex; flex-wrap: wrap; gap: 6px; justify-content: flex-end; }
  .tag {
    display: inline-flex;
    gap: 6px;
    align-items: baseline;
    padding: 3px 10px;
    border-radius: var(--radius);
    font-size: 0.85rem;
    font-weight: 600;
    white-space: nowrap;
  }
  .replay { background: var(--mode-test); color: #fff; }
  .replay strong { letter-spacing: 0.06em; }
  .replay .file { max-width: 24ch; overflow: hidden; text-overflow: ellipsis; }
  .rec { background: var(--crit-bg); color: var(--crit); border: 1px solid var(--crit); }

  /* phone: one row, verdict + mode + match time + battery */
  .compact {
    grid-template-columns: minmax(0, 1fr) auto;
    padding: 4px 6px 4px 8px;
    gap: 6px;
    border-left-width: 8px;
    min-height: 60px;
  }
  .compact .headline { font-size: 1.55rem; }
  .compact .worst {
    font-size: 0.8rem;
    max-width: 100%;
    white-space: nowrap;
    overflow: hidden;
    text-overflow: ellipsis;
    display: block;
  }
  .compact .answer { width: 100%; }
  .mini {
    display: grid;
    grid-template-columns: auto auto auto;
    grid-template-rows: auto auto;
    align-items: center;
    justify-items: end;
    gap: 0 8px;
  }
  .mini .tag.replay { grid-column: 1 / -1; justify-self: end; padding: 0 6px; font-size: 0.7rem; }
  .mini .mode {
    padding: 2px 6px;
    border-radius: 6px;
    font-weight: 900;
    font-size: 0.95rem;
    color: #fff;
    background: var(--mode-disabled);
  }
  .mini .mode[data-mode='autonomous'] { background: var(--mode-auto); }
  .mini .mode[data-mode='teleop'] { background: var(--mode-teleop); }
  .mini .mode[data-mode='test'] { background: var(--mode-test); }
  .mini .mode[data-mode='none'] { background: var(--off); }
  .mini.stale .mode { background: var(--off); }
  .mini .time, .mini .batt {
    display: grid;
    justify-items: end;
    font-weight: 800;
    font-size: 1rem;
    line-height: 1.1;
  }
  .mini .k { font-size: 0.6rem; font-weight: 600; text-transform: uppercase; color: var(--muted); letter-spacing: 0.05em; }
  .batt.tone-warn { color: var(--warn); }
  .batt.tone-crit { color: var(--crit); }
  .mini.stale .time, .mini.stale .batt { color: var(--muted); }
  @media (max-width: 1100px) {
    .verdict:not(.compact) { grid-template-columns: minmax(16rem, 26rem) minmax(0, 1fr); }
    .verdict:not(.compact) .badges { grid-column: 1 / -1; justify-content: flex-start; }
  }
</style>
