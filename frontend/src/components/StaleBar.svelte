<!-- Full-width: the screen is showing old data (server gone, or silent for 2 s). -->
<script lang="ts">
  interface Props {
    text: string;
    onRetry?: () => void;
  }
  let { text, onRetry }: Props = $props();
</script>

<div class="stale-bar" role="alert" data-testid="stale-bar">
  <span class="text">{text}</span>
  {#if onRetry}<button type="button" onclick={onRetry}>Retry now</button>{/if}
</div>

<style>
  .stale-bar {
    display: flex;
    flex-wrap: wrap;
    align-items: center;
    justify-content: space-between;
    gap: 6px 12px;
    padding: 8px 12px;
    background: repeating-linear-gradient(135deg, #3a3f47, #3a3f47 12px, #2b2f35 12px, #2b2f35 24px);
    color: #fff;
    font-weight: 800;
    font-size: 1.05rem;
    border-bottom: 3px solid var(--warn);
  }
  .text { overflow-wrap: anywhere; min-width: 0; }
  button { background: #fff; color: #111; border-color: #fff; min-height: 36px; }
</style>
