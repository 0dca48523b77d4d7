<!-- Builds the verdict bar's props: problems, staleness, buses, replay, recording. -->
<script lang="ts">
  import VerdictBar from '../components/VerdictBar.svelte';
  import { batteryVoltage } from '../lib/battery';
  import { formatMatchTime, modeLabel } from '../lib/format';
  import { freshestMatch } from '../lib/match';
  import { recordingLine } from '../lib/recordings';
  import { demoBadge, replayBadge, replayOf } from '../lib/replay';
  import { useApp } from '../lib/stores/app.svelte';
  import { busChips, verdict } from '../lib/verdict';

  const app = useApp();
  const { telemetry, problems, ui, recording } = app;

  const live = $derived(app.live);
  const v = $derived(
    verdict({
      ready: telemetry.ready,
      stale: live.stale,
      staleText: live.short,
      problems: problems.open,
      busCount: telemetry.buses.size,
    }),
  );
  const heartbeatBuses = $derived(new Set(telemetry.match.keys()));
  const chips = $derived(busChips(telemetry.buses.values(), telemetry.devices.values(), heartbeatBuses, problems.open, live.stale));
  const replay = $derived.by(() => {
    const r = replayOf(telemetry.sources);
    return r ? replayBadge(r) : demoBadge(telemetry.sources);
  });
  const shown = $derived(freshestMatch(telemetry.match.values()));
  const battery = $derived(batteryVoltage(telemetry.devices.values()));
  const rec = $derived(recording.current ? recordingLine(recording.current) : null);
</script>

<VerdictBar
  verdict={v}
  {chips}
  compact={ui.narrow}
  mode={shown?.mode ?? null}
  modeLabel={shown ? modeLabel(shown.mode) : 'NO HB'}
  matchTime={formatMatchTime(shown?.match_time)}
  {battery}
  {replay}
  recording={rec}
  stale={live.stale}
  onOpenProblems={() => ui.setTab('alarms')}
/>
