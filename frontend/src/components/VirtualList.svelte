<!--
  Fixed-row-height windowing inside its own scroll container: only rows in (or near)
  the viewport exist in the DOM, so 600 rows updating at 10 Hz cost ~40 rows of work.
  The container scrolls, never the page (no horizontal page scroll on a phone).
-->
<script lang="ts" generics="T">
  import type { Snippet } from 'svelte';
  import { visibleRange } from '../lib/virtual';

  interface Props {
    items: readonly T[];
    rowHeight: number;
    getKey: (item: T) => string;
    row: Snippet<[T, number]>;
    header?: Snippet;
    /** CSS max-height of the scroll container. */
    maxHeight?: string;
    label: string;
    testid?: string;
    /** jsdom has no layout: assume this viewport height when none can be measured. */
    fallbackHeight?: number;
  }

  let {
    items,
    rowHeight,
    getKey,
    row,
    header,
    maxHeight = '70vh',
    label,
    testid,
    fallbackHeight = 720,
  }: Props = $props();

  let viewport: HTMLDivElement | undefined = $state();
  let scrollTop = $state(0);
  let measured = $state(0);

  const viewportHeight = $derived(measured > 0 ? measured : fallbackHeight);
  const range = $derived(visibleRange(scrollTop, viewportHeight, rowHeight, items.length));
  const visible = $derived(items.slice(range.start, range.end));

  // Measure in the ResizeObserver callback (it fires once on observe, after layout):
  // reading clientHeight right at mount would force a synchronous layout.
  $effect(() => {
    const el = viewport;
    if (!el || typeof ResizeObserver === 'undefined') return;
    const ro = new ResizeObserver(() => (measured = el.clientHeight));
    ro.observe(el);
    return () => ro.disconnect();
  });

  /** Bring row `index` into view (keyboard navigation past the rendered window). */
  export function scrollToIndex(index: number): void {
    const el = viewport;
    if (!el) return;
    const headerH = (el.querySelector('[data-vl-header]') as HTMLElement | null)?.offsetHeight ?? 0;
    const top = index * rowHeight;
    const visibleH = el.clientHeight - headerH;
    if (top < el.scrollTop) el.scrollTop = top;
    else if (top + rowHeight > el.scrollTop + visibleH) el.scrollTop = top + rowHeight - visibleH;
    scrollTop = el.scrollTop;
  }

  export function element(): HTMLDivElement | undefined {
    return viewport;
  }
</script>

<div
  class="viewport"
  bind:this={viewport}
  style:max-height={maxHeight}
  onscroll={() => (scrollTop = viewport?.scrollTop ?? 0)}
  role="table"
  aria-label={label}
  aria-rowcount={items.length + 1}
  data-testid={testid}
>
  {#if header}
    <div class="header" data-vl-header role="rowgroup">{@render header()}</div>
  {/if}
  <div role="rowgroup" style:height="{items.length * rowHeight}px" class="body">
    <div style:transform="translateY({range.padTop}px)">
      {#each visible as item, i (getKey(item))}
        {@render row(item, range.start + i)}
      {/each}
    </div>
  </div>
</div>

<style>
  .viewport {
    overflow: auto;
    overscroll-behavior: contain;
    position: relative;
    contain: content;
    border: 1px solid var(--border);
    border-radius: var(--radius);
    background: var(--surface);
  }
  .header {
    position: sticky;
    top: 0;
    z-index: 2;
    background: var(--surface-2);
    border-bottom: 1px solid var(--border);
  }
  .body {
    position: relative;
  }
</style>
