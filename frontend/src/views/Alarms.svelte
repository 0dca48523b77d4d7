<!-- Active alarms (critical first) and the event timeline below them. -->
<script lang="ts">
  import AlarmList from '../components/AlarmList.svelte';
  import EventTimeline from '../components/EventTimeline.svelte';
  import {
    alarmView,
    distinct,
    eventView,
    filterEvents,
    sortAlarms,
    type EventFilter,
  } from '../lib/alarms';
  import { useApp } from '../lib/stores/app.svelte';

  const { telemetry, clock } = useApp();

  const PAGE = 100;
  let filter = $state<EventFilter>({ severity: '', kind: '', bus: '' });
  let limit = $state(PAGE);

  const logNow = $derived(telemetry.logNow(clock.now));
  const sorted = $derived(sortAlarms(telemetry.alarms));
  const alarms = $derived(sorted.map((a) => alarmView(a, telemetry.devices, logNow)));
  const matching = $derived(filterEvents(telemetry.events, filter));
  const events = $derived(matching.slice(0, limit).map((e) => eventView(e, telemetry.devices, logNow)));
  const kinds = $derived(distinct(telemetry.events, (e) => e.kind));
  const buses = $derived(distinct(telemetry.events, (e) => e.bus));
</script>

<div class="alarms-view">
  <section aria-labelledby="active-title">
    <h2 id="active-title" class="section-title">
      Active alarms <span class="muted">({alarms.length})</span>
    </h2>
    <AlarmList items={alarms} ready={telemetry.ready} />
  </section>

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
