<!-- Builds the match bar's props from the stores (see components/MatchStatus). -->
<script lang="ts">
  import MatchStatus, { type BusHeartbeat } from '../components/MatchStatus.svelte';
  import {
    formatAge,
    formatMatch,
    formatMatchTime,
    formatTimeOfDay,
    heartbeatDate,
    modeLabel,
  } from '../lib/format';
  import { batteryVoltage } from '../lib/battery';
  import { batteryLine } from '../lib/power';
  import { deltaIntervalMs, freshestMatch, heartbeatStatus } from '../lib/match';
  import { tournamentName } from '../lib/spec';
  import { replayOf } from '../lib/replay';
  import { useApp } from '../lib/stores/app.svelte';

  let { factsOnly = false }: { factsOnly?: boolean } = $props();
  const app = useApp();
  const { telemetry, clock, connection } = app;

  const matches = $derived([...telemetry.match.values()].sort((a, b) => a.bus.localeCompare(b.bus)));
  const shown = $derived(freshestMatch(matches));
  const interval = $derived(deltaIntervalMs(telemetry.hello?.delta_hz));
  const age = $derived(
    shown ? heartbeatStatus(shown, telemetry.receivedAt, clock.now, interval) : null,
  );
  const conn = $derived(connection.info);

  const buses = $derived<BusHeartbeat[]>(
    matches.map((m) => {
      const a = heartbeatStatus(m, telemetry.receivedAt, clock.now, interval);
      return { bus: m.bus, late: a.late, age: formatAge(a.ageMs), shown: m === shown };
    }),
  );

  const connectionDetail = $derived.by(() => {
    if (conn.state === 'open') return `connected to ${conn.url}`;
    if (conn.state === 'connecting') return 'connecting…';
    // the stale bar says what it means; here only when the next try comes
    return conn.retryInMs !== null ? `retry in ${formatAge(conn.retryInMs)}` : 'tap to retry';
  });
  const replay = $derived(replayOf(telemetry.sources));

  const note = $derived.by(() => {
    if (!age) return telemetry.ready ? 'no heartbeat seen' : 'waiting for server';
    // Say plainly when the number is the browser's guess, and since when.
    if (age.estimated || conn.state !== 'open') return `est., no update ${formatAge(age.sinceMsgMs)}`;
    return replay ? 'replay' : telemetry.sources.some((s) => s.kind === 'demo') ? 'demo' : 'live';
  });

  // now from the PDH/PDP's own report; the minimum this match from the server's match log
  const battery = $derived(batteryLine(batteryVoltage(telemetry.devices.values()), shown?.match_min_voltage));

  // The clock re-renders this 10x a second; the date only changes when a heartbeat does.
  const timeOfDay = $derived(formatTimeOfDay(heartbeatDate(shown)));
</script>

<MatchStatus
  mode={shown?.mode ?? null}
  modeLabel={shown ? modeLabel(shown.mode) : 'NO ROBOT'}
  actuators={shown ? shown.watchdog : null}
  alliance={shown ? (shown.red_alliance ? 'red' : 'blue') : null}
  match={formatMatch(shown)}
  matchTitle={shown
    ? `${shown.tournament_name ?? tournamentName(shown.tournament_type)} (raw type ${shown.tournament_type}, mapping observed)`
    : undefined}
  matchTime={formatMatchTime(shown?.match_time)}
  {timeOfDay}
  hasHeartbeat={!!shown}
  heartbeatAge={age ? formatAge(age.ageMs) : '—'}
  heartbeatLate={age ? age.late : true}
  heartbeatNote={note}
  bus={shown?.bus ?? null}
  {buses}
  connection={conn.state}
  {connectionDetail}
  onRetry={() => app.client.retryNow()}
  stale={app.live.stale}
  {factsOnly}
  clockLabel={replay ? 'recorded clock' : 'clock'}
  {battery}
/>
