<!-- Problems that cleared this match: amber, each with what happened, until acknowledged. -->
<script module lang="ts">
  export interface ProblemItem {
    id: string;
    /** "SPARK MAX 3 back after 1.5 s". */
    text: string;
    /** "1 outage, 1.5 s, 20 s ago". */
    detail: string;
    bus: string;
    context: string;
  }
</script>

<script lang="ts">
  interface Props {
    items: ProblemItem[];
    onAck: (id: string) => void;
    onAckAll: () => void;
  }
  let { items, onAck, onAckAll }: Props = $props();
</script>

<ul class="problems" aria-label="Cleared problems">
  {#each items as p (p.id)}
    <li class="problem" data-testid="cleared-problem" data-id={p.id}>
      <span class="chip warn">CLEARED</span>
      <strong class="text">{p.text}</strong>
      <button type="button" onclick={() => onAck(p.id)} data-testid="cleared-ack">Acknowledge</button>
      {#if p.detail}<div class="detail">{p.detail}</div>{/if}
      <div class="meta"><span>{p.bus}</span>{#if p.context}<span>{p.context}</span>{/if}</div>
    </li>
  {/each}
</ul>
{#if items.length > 1}
  <button type="button" class="all" onclick={onAckAll}>Acknowledge all {items.length}</button>
{/if}

<style>
  .problems { list-style: none; margin: 0; padding: 0; display: grid; gap: 8px; }
  .problem {
    display: grid;
    grid-template-columns: auto minmax(0, 1fr) auto;
    grid-template-areas:
      'chip text ack'
      '. detail detail'
      '. meta meta';
    gap: 2px 10px;
    align-items: center;
    padding: 10px 12px;
    background: color-mix(in srgb, var(--warn-bg) 45%, var(--surface));
    border: 1px solid var(--border);
    border-left: 6px solid var(--warn);
    border-radius: var(--radius);
  }
  .chip { grid-area: chip; }
  .text { grid-area: text; overflow-wrap: anywhere; font-size: 1.05rem; }
  button { grid-area: ack; }
  .detail { grid-area: detail; color: var(--warn); font-weight: 700; }
  .meta { grid-area: meta; display: flex; flex-wrap: wrap; gap: 2px 12px; color: var(--muted); font-size: 0.85rem; }
  .all { justify-self: start; }
  @media (max-width: 480px) {
    .problem {
      grid-template-columns: minmax(0, 1fr) auto;
      grid-template-areas: 'chip ack' 'text text' 'detail detail' 'meta meta';
    }
  }
</style>
