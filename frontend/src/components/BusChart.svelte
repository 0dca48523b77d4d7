<!--
  Frames/s and utilization of one bus over the last minutes (uPlot: small, fast,
  canvas). x is "seconds ago" so the axis reads the same in a replay and live.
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
    };
    palette = { theme, colours };
    return colours;
  }
</script>

<script lang="ts">
  import uPlot from 'uplot';
  import 'uplot/dist/uPlot.min.css';
  import { untrack } from 'svelte';
  import type { BusSeries } from '../lib/bus-history';

  interface Props {
    series: BusSeries | undefined;
    /** Re-create the chart when the theme changes (colours are read from CSS). */
    theme: string;
    label: string;
  }

  let { series, theme, label }: Props = $props();
  let host: HTMLDivElement | undefined = $state();
  let chart: uPlot | null = null;

  function toData(s: BusSeries | undefined): uPlot.AlignedData {
    if (!s || s.t.length === 0) return [[], [], []];
    const last = s.t[s.t.length - 1]!;
    return [s.t.map((t) => t - last), s.framesPerS, s.utilization];
  }

  function options(width: number, colours: Palette): uPlot.Options {
    const axis = { stroke: colours.text, grid: { stroke: colours.grid, width: 1 }, ticks: { stroke: colours.grid, width: 1 } };
    return {
      width,
      height: 200,
      // Labels only: the current values are printed beside the chart already.
      legend: { show: true, live: false },
      cursor: { drag: { x: false, y: false } },
      scales: {
        // At least the last minute, so a fresh history reads "it just started".
        x: { time: false, range: (_u, min) => [Math.min(min ?? 0, -60), 0] },
        fps: { range: (_u, _min, max) => [0, Math.max(10, max * 1.15)] }, util: { range: [0, 100] } },
      axes: [
        {
          ...axis,
          incrs: [1, 2, 5, 10, 15, 30, 60, 120, 300, 600],
          values: (_u, ticks) => ticks.map((v) => (v === 0 ? 'now' : v % 60 === 0 ? `${v / 60} min` : `${v} s`)),
        },
        { ...axis, scale: 'fps', label: 'frames/s', labelSize: 18, size: 50 },
        { ...axis, scale: 'util', side: 1, label: 'util %', labelSize: 18, size: 44, grid: { show: false } },
      ],
      series: [
        { label: 'seconds ago' },
        { label: 'frames/s', scale: 'fps', stroke: colours.fps, width: 2, points: { show: false }, value: (_u, v) => (v == null ? '—' : v.toFixed(0)) },
        { label: 'util %', scale: 'util', stroke: colours.util, width: 2, points: { show: false }, value: (_u, v) => (v == null ? '—' : `${v.toFixed(1)} %`) },
      ],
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

<div class="chart" bind:this={host} data-testid="bus-chart" role="img" aria-label={label}></div>

<style>
  .chart { min-height: 200px; width: 100%; min-width: 0; overflow: hidden; }
  .chart :global(.u-legend) { font-size: 0.8rem; color: var(--text); }
</style>
