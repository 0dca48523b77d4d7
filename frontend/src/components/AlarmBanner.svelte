<!--
  Full-width banner of critical problems nobody acknowledged: red while the condition
  holds, amber once it cleared ("back after 1.5 s"), until a person acknowledges it (a
  dropout mid-match must be noticed). The full text wraps; nothing is cut.
-->
<script module lang="ts">
  export interface BannerItem {
    id: string;
    subject: string;
    message: string;
    /** e.g. "1 outage, 1.5 s, 20 s ago" for a cleared one. */
    detail?: string;
    bus: string;
    context: string;
    active: boolean;
  }
</script>

<script lang="ts">
  interface Props {
    items: BannerItem[];
    onAck: (id: string) => void;
    onAckAll: () => void;
    /** Phone: one button that acknowledges everything listed, to keep the banner short. */
    compact?: boolean;
  }

  let { items, onAck, onAckAll, compact = false }: Props = $props();
  const first = $derived(items[0]);
</script>

{#if first}
  <div
    class="banner"
    class:compact
    class:cleared={!first.active}
    role="alert"
    data-testid="alarm-banner"
    data-active={first.active ? 'true' : 'false'}
  >
    <div class="text">
      <strong class="head">{first.active ? 'CRITICAL' : 'CLEARED'}:</strong>
      <span class="subject">{first.subject}</span>
      <span class="msg">{first.message}</span>
      {#if first.detail}<span class="detail">({first.detail})</span>{/if}
      <span class="meta">{first.bus}{first.context ? ` · ${first.context}` : ''}</span>
      {#if items.length > 1}
        <span class="more">+{items.length - 1} more unacknowledged</span>
      {/if}
    </div>
    <div class="actions">
      {#if compact && items.length > 1}
        <button type="button" data-testid="alarm-ack" onclick={onAckAll}>Ack all {items.length}</button>
      {:else}
        <button type="button" data-testid="alarm-ack" onclick={() => onAck(first.id)}>Acknowledge</button>
        {#if items.length > 1}
          <button type="button" data-testid="alarm-ack-all" onclick={onAckAll}>All ({items.length})</button>
        {/if}
      {/if}
    </div>
  </div>
{/if}

<style>
  .banner {
    display: flex;
    flex-wrap: wrap;
    align-items: center;
    gap: 8px 16px;
    padding: 10px 12px;
    background: var(--crit-solid);
    color: #fff;
    border-bottom: 3px solid #fff;
    animation: flash 1s ease-in-out 3;
  }
  .text {
    flex: 1 1 260px;
    min-width: 0;
    display: flex;
    flex-wrap: wrap;
    gap: 2px 8px;
    align-items: baseline;
    font-size: 1.05rem;
    overflow-wrap: anywhere;
  }
  .head { font-weight: 900; letter-spacing: 0.04em; }
  .subject { font-weight: 800; }
  .meta, .more { font-size: 0.85rem; opacity: 0.95; }
  .actions { display: flex; gap: 8px; flex-wrap: wrap; }
  button {
    background: #fff;
    color: #7a0b06;
    border-color: #fff;
    font-weight: 800;
  }
  button:hover { background: #ffe3e0; }
  .compact {
    flex-wrap: nowrap;
    padding: 6px 8px;
    gap: 8px;
  }
  .cleared {
    background: var(--warn-bg);
    color: var(--text);
    border-bottom-color: var(--warn);
    animation: none;
  }
  .cleared .head { color: var(--warn); }
  .cleared button { background: var(--warn); color: #111; border-color: var(--warn); }
  .detail { font-weight: 600; }
  .compact .text {
    flex: 1 1 auto;
    display: block;
    font-size: 0.95rem;
    line-height: 1.3;
  }
  .compact .text > span,
  .compact .text > strong { display: inline; margin-right: 0.4ch; }
  .compact .actions { flex: none; }
  .compact button { padding: 0 10px; }
  @keyframes flash {
    50% { filter: brightness(1.35); }
  }
</style>
