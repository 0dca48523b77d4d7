<!-- The unacknowledged-critical banner, shown above the tabs on every view. -->
<script lang="ts">
  import AlarmBanner, { type BannerItem } from '../components/AlarmBanner.svelte';
  import { refName } from '../lib/alarms';
  import { formatMatchContext } from '../lib/format';
  import { useApp } from '../lib/stores/app.svelte';

  const { alerts, telemetry, ui } = useApp();

  const items = $derived<BannerItem[]>(
    alerts.pending.map((p) => ({
      id: p.id,
      subject: refName(p.alarm.device, telemetry.devices) ?? `bus ${p.alarm.bus}`,
      message: p.alarm.message,
      bus: p.alarm.bus,
      context: formatMatchContext(p.alarm.match),
      active: p.active,
    })),
  );
</script>

<AlarmBanner
  {items}
  compact={ui.narrow}
  onAck={(id) => alerts.acknowledge(id)}
  onAckAll={() => alerts.acknowledgeAll()}
/>
