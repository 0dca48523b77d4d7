<!-- Tab bar + theme/sound toggles, wired to the UI store and the alarm count. -->
<script lang="ts">
  import IconToggle from '../components/IconToggle.svelte';
  import type { RecordingControlState } from '../components/RecordingControl.svelte';
  import SettingsMenu from '../components/SettingsMenu.svelte';
  import Tabs, { type TabItem } from '../components/Tabs.svelte';
  import { unlockAudio, beep } from '../lib/sound';
  import { useApp } from '../lib/stores/app.svelte';
  import { TABS, type TabId } from '../lib/tabs';

  const { ui, telemetry, recording } = useApp();

  const control = $derived<RecordingControlState>({
    current: recording.current,
    tokenRequired: recording.tokenRequired,
    needsToken: recording.needsToken,
    busy: recording.busy,
    error: recording.error,
    onToggle: () => void recording.toggle(),
    onToken: (t) => recording.setToken(t),
  });

  const tabs = $derived<TabItem[]>(
    TABS.map((t) =>
      t.id === 'alarms'
        ? {
            ...t,
            badge: telemetry.criticalCount,
            badgeLabel: `${telemetry.criticalCount} active critical alarms`,
          }
        : { ...t },
    ),
  );

  function toggleSound() {
    const on = !ui.soundOn;
    if (on && unlockAudio()) beep(); // the click is the gesture browsers want; beep confirms
    ui.setSound(on);
  }
</script>

<Tabs {tabs} active={ui.tab} onSelect={(id) => ui.setTab(id as TabId)}>
  {#snippet end()}
    {#if ui.narrow}
      <SettingsMenu
        soundOn={ui.soundOn}
        theme={ui.theme}
        onToggleSound={toggleSound}
        onToggleTheme={() => ui.toggleTheme()}
        recordingControl={control}
        recordingsVersion={recording.version}
      />
    {:else}
    <IconToggle
      icon={ui.soundOn ? 'sound-on' : 'sound-off'}
      label={ui.soundOn ? 'Alarm sound on' : 'Alarm sound off'}
      pressed={ui.soundOn}
      testid="sound-toggle"
      onclick={toggleSound}
    />
    <IconToggle
      icon={ui.theme === 'dark' ? 'sun' : 'moon'}
      label={ui.theme === 'dark' ? 'Switch to light theme' : 'Switch to dark theme'}
      testid="theme-toggle"
      onclick={() => ui.toggleTheme()}
    />
    <SettingsMenu recordingControl={control} recordingsVersion={recording.version} />
    {/if}
  {/snippet}
</Tabs>
