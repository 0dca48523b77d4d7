<!--
  Frames/s and utilization of one bus over the last minutes (uPlot: small, fast,
  canvas). x is "seconds ago" so the axis reads the same in a replay and live.
-->
<script lang="ts">
  import uPlot from 'uplot';
  import 'uplot/dist/uPlot.min.css';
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

  function css(name: string, fallback: string): string {
    if (!host) return fallback;
    return getComputedStyle(host).getPropertyValue(name).trim() || fallback;
  }

  // Build (and rebuild on theme change) the chart; uPlot owns its canvas.
  $effect(() => {
    void theme;
    const el = host;
    if (!el || typeof HTMLCanvasElement === 'undefined') return;
    const text = css('--muted', '#999');
    const grid = css('--border', '#333');
    const fps = css('--info', '#79b8ff');
    const util = css('--warn', '#f0b429');
    const width = Math.max(200, el.clientWidth || 600);
    const axis = { stroke: text, grid: { stroke: grid, width: 1 }, ticks: { stroke: grid, width: 1 } };
    const opts: uPlot.Options = {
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
        { label: 'frames/s', scale: 'fps', stroke: fps, width: 2, points: { show: false }, value: (_u, v) => (v == null ? '—' : v.toFixed(0)) },
        { label: 'util %', scale: 'util', stroke: util, width: 2, points: { show: false }, value: (_u, v) => (v == null ? '—' : `${v.toFixed(1)} %`) },
      ],
    };
    let c: uPlot;
    try {
      c = new uPlot(opts, toData(series), el);
    } catch {
      return; // no canvas (jsdom): the numbers beside the chart still tell the story
    }
    chart = c;
    const ro =
      typeof ResizeObserver !== 'undefined'
        ? new ResizeObserver(() => c.setSize({ width: Math.max(200, el.clientWidth), height: 200 }))
        : null;
    ro?.observe(el);
    return () => {
      ro?.disconnect();
      c.destroy();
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
