<!-- 44 px square toggle with an inline SVG icon (no icon font: nothing to fetch). -->
<script lang="ts">
  interface Props {
    icon: 'sun' | 'moon' | 'sound-on' | 'sound-off';
    label: string;
    pressed?: boolean;
    testid?: string;
    onclick: () => void;
  }

  let { icon, label, pressed, testid, onclick }: Props = $props();
</script>

<button type="button" class="icon" aria-label={label} title={label} aria-pressed={pressed} data-testid={testid} {onclick}>
  <svg viewBox="0 0 24 24" width="22" height="22" aria-hidden="true" fill="none" stroke="currentColor" stroke-width="2" stroke-linecap="round" stroke-linejoin="round">
    {#if icon === 'sun'}
      <circle cx="12" cy="12" r="4" />
      <path d="M12 2v2M12 20v2M4.9 4.9l1.4 1.4M17.7 17.7l1.4 1.4M2 12h2M20 12h2M4.9 19.1l1.4-1.4M17.7 6.3l1.4-1.4" />
    {:else if icon === 'moon'}
      <path d="M21 12.8A9 9 0 1 1 11.2 3a7 7 0 0 0 9.8 9.8z" />
    {:else if icon === 'sound-on'}
      <path d="M11 5 6 9H2v6h4l5 4V5z" />
      <path d="M15.5 8.5a5 5 0 0 1 0 7M19 5a10 10 0 0 1 0 14" />
    {:else}
      <path d="M11 5 6 9H2v6h4l5 4V5z" />
      <path d="M23 9l-6 6M17 9l6 6" />
    {/if}
  </svg>
</button>

<style>
  .icon {
    width: var(--touch);
    height: var(--touch);
    padding: 0;
    display: inline-flex;
    align-items: center;
    justify-content: center;
    background: transparent;
    border-color: transparent;
  }
  .icon[aria-pressed='true'] {
    color: var(--warn);
  }
</style>
