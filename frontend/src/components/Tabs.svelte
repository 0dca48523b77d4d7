<!--
  WAI-ARIA tabs with automatic activation: Left/Right (and Home/End) move between
  tabs, the badge counts active critical alarms so the Alarms tab shouts from any tab.
-->
<script module lang="ts">
  export interface TabItem {
    id: string;
    label: string;
    badge?: number;
    badgeLabel?: string;
  }
</script>

<script lang="ts">
  import type { Snippet } from 'svelte';

  interface Props {
    tabs: TabItem[];
    active: string;
    onSelect: (id: string) => void;
    /** Extra controls at the end of the bar (theme, sound). */
    end?: Snippet;
  }

  let { tabs, active, onSelect, end }: Props = $props();
  let list: HTMLDivElement | undefined = $state();

  function onKeydown(e: KeyboardEvent, index: number) {
    let next = -1;
    if (e.key === 'ArrowRight') next = (index + 1) % tabs.length;
    else if (e.key === 'ArrowLeft') next = (index - 1 + tabs.length) % tabs.length;
    else if (e.key === 'Home') next = 0;
    else if (e.key === 'End') next = tabs.length - 1;
    if (next < 0) return;
    e.preventDefault();
    const tab = tabs[next]!;
    onSelect(tab.id);
    list?.querySelector<HTMLButtonElement>(`#tab-${tab.id}`)?.focus();
  }
</script>

<nav class="tabs-bar" aria-label="Views">
  <div class="tabs" role="tablist" bind:this={list}>
    {#each tabs as tab, i (tab.id)}
      <button
        type="button"
        role="tab"
        id="tab-{tab.id}"
        aria-selected={tab.id === active}
        aria-controls="panel-{tab.id}"
        tabindex={tab.id === active ? 0 : -1}
        class:active={tab.id === active}
        onclick={() => onSelect(tab.id)}
        onkeydown={(e) => onKeydown(e, i)}
      >
        <span>{tab.label}</span>
        {#if tab.badge}
          <span class="badge" data-testid="tab-badge-{tab.id}" aria-label={tab.badgeLabel ?? String(tab.badge)}>
            {tab.badge}
          </span>
        {/if}
      </button>
    {/each}
  </div>
  {#if end}<div class="end">{@render end()}</div>{/if}
</nav>

<style>
  .tabs-bar {
    display: flex;
    align-items: stretch;
    gap: 8px;
    padding: 0 8px;
    background: var(--surface);
    border-bottom: 1px solid var(--border);
  }
  .tabs {
    display: flex;
    flex: 1 1 auto;
    min-width: 0;
  }
  [role='tab'] {
    flex: 1 1 0;
    max-width: 180px;
    min-width: 0;
    min-height: 48px;
    border: 0;
    border-bottom: 4px solid transparent;
    border-radius: 0;
    background: transparent;
    color: var(--muted);
    padding: 0 4px;
    display: inline-flex;
    align-items: center;
    justify-content: center;
    gap: 6px;
    font-size: 1rem;
  }
  [role='tab'].active {
    color: var(--text);
    border-bottom-color: var(--info);
  }
  .badge {
    min-width: 1.6em;
    padding: 0 6px;
    border-radius: 999px;
    background: var(--crit-solid);
    color: #fff;
    font-size: 0.8rem;
    line-height: 1.5;
    font-weight: 800;
  }
  @media (max-width: 420px) {
    .tabs-bar { padding: 0 2px; gap: 2px; }
    [role='tab'] { font-size: 0.95rem; gap: 4px; }
    .badge { padding: 0 4px; }
  }
  .end {
    display: flex;
    align-items: center;
    gap: 4px;
    flex: none;
  }
</style>
