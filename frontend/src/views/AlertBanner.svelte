<!-- The banner of critical problems nobody acknowledged, on every view (lib/problems). -->
<script lang="ts">
  import AlarmBanner, { type BannerItem } from '../components/AlarmBanner.svelte';
  import { shortMessage, troubleSummary } from '../lib/problems';
  import { useApp } from '../lib/stores/app.svelte';

  const { problems, telemetry, ui } = useApp();

  /** "SPARK MAX 3 offline ..." under the subject "SPARK MAX 3": say the name once. */
  function withoutSubject(message: string, subject: string): string {
    return message.startsWith(`${subject} `) ? message.slice(subject.length + 1) : message;
  }

  const items = $derived<BannerItem[]>(
    problems.banner.map((p) => {
      const t = p.deviceKey ? problems.trouble.get(p.deviceKey) : undefined;
      const summary = !p.active && t ? troubleSummary(t, telemetry.busNow(p.bus)) : '';
      return {
        id: p.id,
        subject: p.subject,
        // active: the server's words; cleared: how long it lasted ("back after 1.5 s")
        message: p.active ? withoutSubject(shortMessage(p.message), p.subject) : p.text.slice(p.subject.length).trim(),
        detail: summary,
        bus: p.bus,
        context: p.context,
        active: p.active,
      };
    }),
  );
</script>

<AlarmBanner
  {items}
  compact={ui.narrow}
  onAck={(id) => problems.acknowledge([id])}
  onAckAll={() => problems.acknowledge(problems.banner.map((p) => p.id))}
/>
