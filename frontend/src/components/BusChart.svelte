<!--
  Utilization and frames/s of one bus over the last 10 minutes (uPlot: small, fast,
  canvas), with the bus_load_high threshold as a dashed line, a red tick under every
  second that had error frames and a red band over every second with a bus-off. x is
  "seconds before the newest window" in one unit per axis ("-90 s ... now" or
  "-8 min ... now"), so it reads the same in a replay and live. The newest value is
  printed under the chart.
-->
<script module lang="ts">
  // Charts are built one per animation frame: five buses' uPlot set-ups (style reads,
  // canvas creation, the first draw) in one click task made a 60-70 ms long task when
  // switching to the Buses tab (bench/browser_bench.py, profiled).
  const queue: Array<() => void> = [];
  let queued = false;

  function nextFrame(run: () => void): void {
    if (typeof requestAnimationFrame === 'function') requestAnimationFrame(run);
    else setTimeout(run, 0);
  }

  function drain(): void {
    queue.shift()?.();
    if (queue.length > 0) nextFrame(drain);
    else queued = false;
  }

  /** Run `build` in a later frame, one build per frame; returns a cancel function. */
  function scheduleBuild(build: () => void): () => void {
    let live = true;
    queue.push(() => {
      if (live) build();
    });
    if (!queued) {
      queued = true;
      nextFrame(drain);
    }
    return () => {
      live = false;
    };
  }

  interface Palette {
    text: string;
    grid: string;
    fps: string;
    util: string;
    crit: string;
  }

  // Colours read from CSS once per theme, not once per chart (each read forces style).
  let palette: { theme: string; colours: Palette } | null = null;

  function coloursFor(el: HTMLElement, theme: string): Palette {
    if (palette?.theme === theme) return palette.colours;
    const style = getComputedStyle(el);
    const css = (name: string, fallback: string) => style.getPropertyValue(name).trim() || fallback;
    const colours = {
      text: css('--muted', '#999'),
      grid: css('--border', '#333'),
      fps: css('--info', '#79b8ff'),
      util: css('--warn', '#f0b429'),
      crit: css('--crit', '#ff6b61'),
    };
    palette = { theme, colours };
    return colours;
  }
</script>

<script lang="ts">
  import uPlot from 'uplot';
  import 'uplot/dist/uPlot.min.css';
  import { untrack } from 'svelte';
  import { TICK_STEPS, tickLabels, type BusSeries } from '../lib/bus-history';
  import { formatCount, formatPercent } from '../lib/format';

  interface Props {
    series: BusSeries | undefined;
    /** Re-create the chart when the theme changes (colours are read from CSS). */
    theme: string;
    label: string;
    /** bus_load_high above this utilization (0..1): the dashed line. */
    threshold?: number;
  }

  let { series, theme, label, threshold = 0.8 }: Props = $props();
  let host: HTMLDivElement | undefined = $state();
  let chart: uPlot | null = null;
  // read by the draw hook (not reactive: the chart redraws on setData)
  let marks: { errors: boolean[]; busOff: boolean[]; threshold: number } = { errors: [], busOff: [], threshold: 0.8 };

  const latest = $derived.by(() => {
    const s = series;
    const n = s ? s.t.length : 0;
    if (!s || n === 0) return null;
    return {
      util: formatPercent(s.utilization[n - 1]! / 100),
      fps: formatCount(s.framesPerS[n - 1]!),
      errors: s.errorFrames[n - 1]!,
      span: n,
    };
  });

  /** Threshold, error ticks and bus-off bands on the plot's canvas (after the series). */
  function drawMarks(u: uPlot, colours: Palette): void {
    const ctx = u.ctx;
    const { left, top, width, height } = u.bbox;
    const xs = u.data[0] as number[];
    ctx.save();
    for (let i = 0; i < xs.length; i++) {
      if (!marks.busOff[i] && !marks.errors[i]) continue;
      const x0 = u.valToPos(xs[i]!, 'x', true);
      const x1 = u.valToPos(xs[i]! + 1, 'x', true);
      ctx.fillStyle = colours.crit;
      if (marks.busOff[i]) {
        ctx.globalAlpha = 0.3;
        ctx.fillRect(x0, top, Math.max(2, x1 - x0), height);
      }
      ctx.globalAlpha = 1;
      ctx.fillRect(x0, top + height - 10 * devicePixelRatio, Math.max(2, x1 - x0), 10 * devicePixelRatio);
    }
    const y = u.valToPos(marks.threshold * 100, 'util', true);
    ctx.strokeStyle = colours.util;
    ctx.lineWidth = 1.5 * devicePixelRatio;
    ctx.setLineDash([6 * devicePixelRatio, 4 * devicePixelRatio]);
    ctx.beginPath();
    ctx.moveTo(left, y);
    ctx.lineTo(left + width, y);
    ctx.stroke();
    ctx.restore();
  }

  function toData(s: BusSeries | undefined): uPlot.AlignedData {
    marks = {
      errors: s ? s.errorFrames.map((n) => n > 0) : [],
      busOff: s ? s.busOff : [],
      threshold,
    };
    if (!s || s.t.length === 0) return [[], [], []];
    const last = s.t[s.t.length - 1]!;
    return [s.t.map((t) => t - last), s.utilization, s.framesPerS];
  }

  function options(width: number, colours: Palette): uPlot.Options {
    const axis = { stroke: colours.text, grid: { stroke: colours.grid, width: 1 }, ticks: { stroke: colours.grid, width: 1 } };
    return {
      width,
      height: 200,
      // Labels only: the newest values are printed under the chart.
      legend: { show: true, live: false },
      cursor: { drag: { x: false, y: false } },
      scales: {
        // At least the last minute, so a fresh history reads "it just started".
        x: { time: false, range: (_u, min) => [Math.min(min ?? 0, -60), 0] },
        util: { range: [0, 100] },
        fps: { range: (_u, _min, max) => [0, Math.max(10, max * 1.15)] },
      },
      axes: [
        {
          ...axis,
          incrs: TICK_STEPS,
          // one unit per axis: all seconds, or all minutes (lib/bus-history tickLabels)
          values: (_u, ticks, _axis, _space, incr) => tickLabels(ticks, incr),
        },
        { ...axis, scale: 'util', label: 'load %', labelSize: 18, size: 44 },
        { ...axis, scale: 'fps', side: 1, label: 'frames/s', labelSize: 18, size: 50, grid: { show: false } },
      ],
      series: [
        { label: 'seconds before now' },
        { label: 'load %', scale: 'util', stroke: colours.util, width: 2, points: { show: false }, value: (_u, v) => (v == null ? '—' : `${v.toFixed(1)} %`) },
        { label: 'frames/s', scale: 'fps', stroke: colours.fps, width: 1.5, points: { show: false }, value: (_u, v) => (v == null ? '—' : v.toFixed(0)) },
      ],
      hooks: { draw: [(u) => drawMarks(u, colours)] },
    };
  }

  // Build (and rebuild on theme change) the chart; uPlot owns its canvas. The width
  // comes from the ResizeObserver (no forced layout); the build waits its frame.
  $effect(() => {
    const currentTheme = theme;
    const el = host;
    if (!el || typeof HTMLCanvasElement === 'undefined') return;
    let c: uPlot | null = null;
    let width = 0;
    let cancel: (() => void) | null = null;
    const build = () => {
      try {
        // the newest data at build time; later changes arrive through setData below
        c = new uPlot(options(width, coloursFor(el, currentTheme)), untrack(() => toData(series)), el);
      } catch {
        return; // no canvas (jsdom): the numbers beside the chart still tell the story
      }
      chart = c;
    };
    const ro =
      typeof ResizeObserver !== 'undefined'
        ? new ResizeObserver((entries) => {
            width = Math.max(200, entries[0]?.contentRect.width || 600);
            if (c) c.setSize({ width, height: 200 });
            else cancel ??= scheduleBuild(build);
          })
        : null;
    if (ro) ro.observe(el);
    else {
      width = Math.max(200, el.clientWidth || 600);
      cancel = scheduleBuild(build);
    }
    return () => {
      cancel?.();
      ro?.disconnect();
      c?.destroy();
      chart = null;
    };
  });

  $effect(() => {
    const data = toData(series);
    chart?.setData(data);
  });
</script>

<figure class="wrap" data-testid="bus-chart-figure" data-points={series?.t.length ?? 0}>
  <div class="chart" bind:this={host} data-testid="bus-chart" role="img" aria-label={label}></div>
  <figcaption class="latest" data-testid="chart-latest">
    {#if latest}
      newest second: <strong data-testid="chart-latest-load">{latest.util}</strong> load ·
      <strong>{latest.fps}</strong> frames/s{#if latest.errors > 0} · <span class="bad">{latest.errors} error frames</span>{/if}
      <span class="muted">· dashed line: alarm above {formatPercent(threshold)} · red: error frames, band: bus-off</span>
    {:else}
      <span class="muted">no full second yet</span>
    {/if}
  </figcaption>
</figure>

<style>
  .wrap { margin: 0; display: grid; gap: 4px; min-width: 0; }
  .chart { min-height: 200px; width: 100%; min-width: 0; overflow: hidden; }
  .chart :global(.u-legend) { font-size: 0.8rem; color: var(--text); }
  .latest { font-size: 0.85rem; overflow-wrap: anywhere; }
  .bad { color: var(--crit); font-weight: 700; }
</style>
