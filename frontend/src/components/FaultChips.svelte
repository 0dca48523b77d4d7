<!-- A device's faults as a mechanic says them: active chips, then sticky ones since its
     last power-up, its firmware and resets (GET /api/faults); nothing when all is well. -->
<script lang="ts">
  import { onMount } from 'svelte';
  import { chipTone, chipsFor, loadDeviceHealth, type DeviceHealth } from '../lib/health';

  let { deviceKey }: { deviceKey: string } = $props();
  let list: DeviceHealth[] = $state.raw([]);
  const POLL_MS = 2000;

  onMount(() => {
    const refresh = () =>
      loadDeviceHealth()
        .then((l) => (list = l))
        .catch(() => {}); // an older server, or offline: no chips
    void refresh();
    const timer = setInterval(refresh, POLL_MS);
    return () => clearInterval(timer);
  });

  const groups = $derived(chipsFor(list, deviceKey));
</script>

{#if groups.active.length || groups.sticky.length || groups.firmware || groups.resets}
  <div class="fault-chips" data-testid="fault-chips">
    {#each groups.active as c (c.words)}
      <span class="chip {chipTone(c)}" title="{c.meaning}: check {c.check}" data-testid="fault-chip">{c.words}</span>
    {/each}
    {#each groups.sticky as c (c.words)}
      <span class="chip {chipTone(c)}" title="since last power-up" data-testid="sticky-chip">{c.words} (since power-up)</span>
    {/each}
    {#if groups.resets}<span class="chip warn">rebooted {groups.resets}×</span>{/if}
    {#if groups.firmware}<span class="muted">firmware {groups.firmware}</span>{/if}
  </div>
{/if}

<style>
  .fault-chips {
    display: flex;
    flex-wrap: wrap;
    gap: 6px;
    align-items: center;
    margin: 4px 0 10px;
  }
</style>
