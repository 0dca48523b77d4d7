<!-- Active alarms (critical first), problems that cleared this match, and the event timeline. -->
<script lang="ts">
  import AlarmList from '../components/AlarmList.svelte';
  import EventTimeline from '../components/EventTimeline.svelte';
  import ProblemList, { type ProblemItem } from '../components/ProblemList.svelte';
  import {
    alarmView,
    distinct,
    eventView,
    filterEvents,
    sortAlarms,
    type EventFilter,
  } from '../lib/alarms';
  import { troubleSummary } from '../lib/problems';
  import { replayOf } from '../lib/replay';
  import { useApp } from '../lib/stores/app.svelte';

  const app = useApp();
  const { telemetry, problems } = app;

  const PAGE = 100;
  let filter = $state<EventFilter>({ severity: '', kind: '', bus: '' });
  let limit = $state(PAGE);

  const clock = (bus: string) => telemetry.busNow(bus);
  const replay = $derived.by(() => {
    const r = replayOf(telemetry.sources);
    const passStart = telemetry.replayPassStart;
    return r && passStart !== null ? { details: r.details, passStart } : null;
  });
  const sorted = $derived(sortAlarms(telemetry.alarms));
  const alarms = $derived(sorted.map((a) => alarmView(a, telemetry.devices, clock)));
  const matching = $derived(filterEvents(telemetry.events, filter));
  const events = $derived(matching.slice(0, limit).map((e) => eventView(e, telemetry.devices, clock, replay)));
  const kinds = $derived(distinct(telemetry.events, (e) => e.kind));
  const buses = $derived(distinct(telemetry.events, (e) => e.bus));
  const cleared = $derived<ProblemItem[]>(
    problems.open
      .filter((p) => !p.active)
      .map((p) => {
        const t = p.deviceKey ? problems.trouble.get(p.deviceKey) : undefined;
        return { id: p.id, text: p.text, detail: t ? troubleSummary(t, clock(p.bus)) : '', bus: p.bus, context: p.context };
      }),
  );
</script>

<div class="alarms-view">
  <section aria-labelledby="active-title">
    <h2 id="active-title" class="section-title">
      Active alarms <span class="muted">({alarms.length})</span>
    </h2>
    <AlarmList items={alarms} ready={telemetry.ready} stale={app.live.stale} />
  </section>

  {#if cleared.length > 0}
    <section aria-labelledby="cleared-title">
      <h2 id="cleared-title" class="section-title">
        Cleared this match, not yet acknowledged <span class="muted">({cleared.length})</span>
      </h2>
      <ProblemList
        items={cleared}
        onAck={(id) => problems.acknowledge([id])}
        onAckAll={() => problems.acknowledge(cleared.map((c) => c.id))}
      />
    </section>
  {/if}

  <EventTimeline
    {events}
    total={telemetry.events.length}
    {filter}
    {kinds}
    {buses}
    canShowMore={matching.length > limit}
    onFilter={(f) => {
      filter = f;
      limit = PAGE;
    }}
    onShowMore={() => (limit += PAGE)}
  />
</div>

<style>
  .alarms-view {
    display: grid;
    gap: 20px;
  }
  section {
    display: grid;
    gap: 10px;
  }
</style>
