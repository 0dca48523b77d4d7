<!-- Phone: the verdict's per-bus chips, in the page below the compact header. -->
<script lang="ts">
  import BusChips from '../components/BusChips.svelte';
  import { useApp } from '../lib/stores/app.svelte';
  import { busChips } from '../lib/verdict';

  const app = useApp();
  const { telemetry, problems } = app;
  const heartbeatBuses = $derived(new Set(telemetry.match.keys()));
  const chips = $derived(
    busChips(telemetry.buses.values(), telemetry.devices.values(), heartbeatBuses, problems.open, app.live.stale),
  );
</script>

<BusChips {chips} />
