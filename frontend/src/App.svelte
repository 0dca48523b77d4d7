<!-- Shell: sticky header (match bar, alarm banner, tabs) and the active view. -->
<script lang="ts">
  import { onMount } from 'svelte';
  import { provideApp, type App } from './lib/stores/app.svelte';
  import { unlockAudio } from './lib/sound';
  import { PROTOCOL_VERSION } from './lib/protocol';
  import { TABS } from './lib/tabs';
  import AlertBanner from './views/AlertBanner.svelte';
  import Alarms from './views/Alarms.svelte';
  import Buses from './views/Buses.svelte';
  import Devices from './views/Devices.svelte';
  import Frames from './views/Frames.svelte';
  import MatchBar from './views/MatchBar.svelte';
  import Matches from './views/Matches.svelte';
  import Nav from './views/Nav.svelte';
  import Verdict from './views/Verdict.svelte';
  import BusStrip from './views/BusStrip.svelte';
  import StaleBar from './components/StaleBar.svelte';

  let { app }: { app: App } = $props();
  // svelte-ignore state_referenced_locally
  provideApp(app);

  let header: HTMLElement | undefined = $state();
  const tab = $derived(app.ui.tab);
  const hello = $derived(app.telemetry.hello);
  const tabLabel = $derived(TABS.find((t) => t.id === tab)?.label ?? '');
  const live = $derived(app.live);
  const narrow = $derived(app.ui.narrow);

  onMount(() => {
    app.ui.attach(window);
    app.start();
    const retry = () => app.client.retryNow();
    const onVisible = () => document.visibilityState === 'visible' && retry();
    window.addEventListener('online', retry);
    document.addEventListener('visibilitychange', onVisible);
    // Audio needs a gesture: if sound was left on, unlock it at the first tap/key.
    const unlock = () => {
      if (app.ui.soundOn) unlockAudio();
    };
    window.addEventListener('pointerdown', unlock, { once: true });
    window.addEventListener('keydown', unlock, { once: true });
    // Sticky side panels sit below the sticky header, whose height varies (banner, phone).
    // Setting a custom property on <html> restyles the whole page: only when it changed.
    let headerH = -1;
    const ro = new ResizeObserver(() => {
      const h = header?.offsetHeight ?? 0;
      if (h === headerH) return;
      headerH = h;
      document.documentElement.style.setProperty('--header-h', `${h}px`);
    });
    if (header) ro.observe(header);
    return () => {
      window.removeEventListener('online', retry);
      document.removeEventListener('visibilitychange', onVisible);
      window.removeEventListener('pointerdown', unlock);
      window.removeEventListener('keydown', unlock);
      ro.disconnect();
      app.ui.detach();
      app.stop();
    };
  });
</script>

<header class="top" bind:this={header} data-testid="header">
  <Verdict />
  {#if live.stale}<StaleBar text={live.text} onRetry={() => app.client.retryNow()} />{/if}
  {#if !narrow}
    <MatchBar />
    <AlertBanner />
  {/if}
  {#if hello && hello.protocol !== PROTOCOL_VERSION}
    <p class="notice" role="status" data-testid="protocol-notice">
      The server speaks protocol {hello.protocol}, this dashboard {PROTOCOL_VERSION}: some values may be
      missing. Rebuild the frontend (scripts/setup-frontend.sh).
    </p>
  {/if}
  <Nav />
</header>

<main class:stale={live.stale} data-stale={live.stale ? 'true' : 'false'}>
  {#if narrow}
    <!-- phone: what does not fit the 120 px header comes first in the page, once -->
    <div class="phone-top">
      <AlertBanner />
      <BusStrip />
      <MatchBar factsOnly />
    </div>
  {/if}
  <div id="panel-{tab}" role="tabpanel" aria-labelledby="tab-{tab}" aria-label={tabLabel}>
    {#if tab === 'alarms'}
      <Alarms />
    {:else if tab === 'devices'}
      <Devices />
    {:else if tab === 'frames'}
      <Frames />
    {:else if tab === 'matches'}
      <Matches />
    {:else}
      <Buses />
    {/if}
  </div>
</main>

<style>
  .top {
    position: sticky;
    top: 0;
    z-index: 20;
    box-shadow: 0 2px 10px rgb(0 0 0 / 0.25);
  }
  .notice {
    margin: 0;
    padding: 6px 12px;
    background: var(--warn-bg);
    color: var(--warn);
    font-weight: 600;
    border-bottom: 1px solid var(--border);
  }
  .phone-top { display: grid; gap: 8px; margin: -4px -4px 12px; }
  /* the data on screen is old: grey it so nothing reads as live */
  main.stale > [role='tabpanel'], main.stale .phone-top :global(.bar) { filter: grayscale(1); opacity: 0.55; }
  main {
    padding: 12px;
    max-width: 1800px;
    margin: 0 auto;
    min-width: 0;
  }
  @media (min-width: 900px) {
    main { padding: 16px 20px; }
  }
</style>
