<!--
  Fixed-row-height windowing on the PAGE's scroll: only rows in (or near) the window
  exist in the DOM, so 600 rows updating at 10 Hz cost ~40 rows of work, and there is
  one scroll, the page's (no scroll box inside a scroll box on a phone). The header row
  sticks below the app's sticky header (--header-h).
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
    label: string;
    testid?: string;
    /** jsdom has no layout: assume this window height when none can be measured. */
    fallbackHeight?: number;
  }

  let { items, rowHeight, getKey, row, header, label, testid, fallbackHeight = 720 }: Props = $props();

  let root: HTMLDivElement | undefined = $state();
  let body: HTMLDivElement | undefined = $state();
  /** Pixels of the list body above the window's top (0 while the list starts below it). */
  let scrolledIn = $state(0);
  let windowHeight = $state(0);

  const viewportHeight = $derived(windowHeight > 0 ? windowHeight : fallbackHeight);
  const range = $derived(visibleRange(scrolledIn, viewportHeight, rowHeight, items.length));
  const visible = $derived(items.slice(range.start, range.end));

  function measure(): void {
    const el = body;
    if (!el || typeof window === 'undefined') return;
    const top = el.getBoundingClientRect().top;
    const h = window.innerHeight || 0;
    scrolledIn = Math.max(0, -top);
    // the part of the window the body can occupy (it may start below the window's top)
    windowHeight = h > 0 ? Math.max(rowHeight, h - Math.max(0, top)) : 0;
  }

  // Re-measure on scroll and resize, at most once per animation frame (the rect read
  // happens in the frame, after layout, so it forces nothing).
  $effect(() => {
    if (typeof window === 'undefined') return;
    let queued = false;
    const onScroll = () => {
      if (queued) return;
      queued = true;
      requestAnimationFrame(() => {
        queued = false;
        measure();
      });
    };
    window.addEventListener('scroll', onScroll, { passive: true });
    window.addEventListener('resize', onScroll, { passive: true });
    onScroll();
    return () => {
      window.removeEventListener('scroll', onScroll);
      window.removeEventListener('resize', onScroll);
    };
  });

  // A list above this one that grew or shrank moves it without a scroll: measure
  // again when the number of rows (and so the page's layout) changes.
  $effect(() => {
    void items.length;
    if (typeof requestAnimationFrame === 'function') requestAnimationFrame(measure);
  });

  /** Bring row `index` into view below the sticky headers (keyboard navigation). */
  export function scrollToIndex(index: number): void {
    const el = body;
    if (!el || typeof window === 'undefined') return;
    const sticky =
      (parseFloat(getComputedStyle(document.documentElement).getPropertyValue('--header-h')) || 0) +
      ((root?.querySelector('[data-vl-header]') as HTMLElement | null)?.offsetHeight ?? 0);
    const rowTop = el.getBoundingClientRect().top + index * rowHeight;
    if (rowTop < sticky) window.scrollBy(0, rowTop - sticky);
    else if (rowTop + rowHeight > window.innerHeight) window.scrollBy(0, rowTop + rowHeight - window.innerHeight);
    measure();
  }

  export function element(): HTMLDivElement | undefined {
    return root;
  }
</script>

<div class="list" bind:this={root} role="table" aria-label={label} aria-rowcount={items.length + 1} data-testid={testid}>
  {#if header}
    <div class="header" data-vl-header role="rowgroup">{@render header()}</div>
  {/if}
  <div role="rowgroup" style:height="{items.length * rowHeight}px" class="body" bind:this={body}>
    <div style:transform="translateY({range.padTop}px)">
      {#each visible as item, i (getKey(item))}
        {@render row(item, range.start + i)}
      {/each}
    </div>
  </div>
</div>

<style>
  .list {
    position: relative;
    border: 1px solid var(--border);
    border-radius: var(--radius);
    background: var(--surface);
    min-width: 0;
  }
  .header {
    position: sticky;
    top: var(--header-h, 0px);
    z-index: 2;
    background: var(--surface-2);
    border-bottom: 1px solid var(--border);
    border-radius: var(--radius) var(--radius) 0 0;
  }
  .body {
    position: relative;
    overflow: hidden;
  }
</style>
