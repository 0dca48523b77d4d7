<!--
  Start / Stop a recording of every bus, and the file being written (size, frames).
  When the server needs its token (a non-loopback bind; `canwatch serve` prints it),
  asks for it once; the browser keeps it for this tab.
-->
<script module lang="ts">
  import type { RecordingInfo } from '../lib/recordings';

  export interface RecordingControlState {
    current: RecordingInfo | null;
    tokenRequired: boolean;
    needsToken: boolean;
    busy: boolean;
    error: string;
    onToggle: () => void;
    onToken: (token: string) => void;
  }
</script>

<script lang="ts">
  import { formatCount } from '../lib/format';
  import { formatSize } from '../lib/recordings';

  let { control }: { control: RecordingControlState } = $props();
  let token = $state('');
</script>

<div class="control" data-testid="recording-control">
  {#if control.current}
    <p class="now live" data-testid="recording-current">
      <strong>● Recording</strong>
      <span class="name">{control.current.name}</span>
      <span>{formatSize(control.current.size)} · {formatCount(control.current.frames)} frames</span>
    </p>
  {:else}
    <p class="now muted" data-testid="recording-current">Not recording</p>
  {/if}
  <button
    type="button"
    class:stop={!!control.current}
    disabled={control.busy}
    onclick={control.onToggle}
    data-testid={control.current ? 'recording-stop' : 'recording-start'}
  >
    {control.busy ? '…' : control.current ? 'Stop recording' : 'Start recording'}
  </button>
  {#if control.needsToken}
    <form
      class="token"
      onsubmit={(e) => {
        e.preventDefault();
        control.onToken(token.trim());
        token = '';
        control.onToggle();
      }}
    >
      <label>
        <span>This server needs its token to start or stop recordings (printed by <code>canwatch serve</code>):</span>
        <input type="password" bind:value={token} autocomplete="off" data-testid="recording-token" placeholder="token" />
      </label>
      <button type="submit" disabled={!token.trim()} data-testid="recording-token-submit">Use token</button>
    </form>
  {/if}
  {#if control.error}<p class="error" role="alert" data-testid="recording-error">{control.error}</p>{/if}
</div>

<style>
  .control { display: grid; gap: 8px; padding: 8px; border: 1px solid var(--border); border-radius: 6px; }
  .now { margin: 0; display: flex; flex-wrap: wrap; gap: 4px 10px; align-items: baseline; }
  .live strong { color: var(--crit); }
  .name { font-weight: 600; overflow-wrap: anywhere; }
  button { justify-self: start; }
  button.stop { background: var(--crit-bg); border-color: var(--crit); color: var(--crit); }
  .token { display: grid; gap: 6px; }
  .token label { display: grid; gap: 4px; font-size: 0.9rem; }
  .token input { min-height: var(--touch); border-radius: var(--radius); border: 1px solid var(--border); background: var(--surface-2); padding: 0 10px; }
  .error { margin: 0; color: var(--crit); font-weight: 600; }
</style>
