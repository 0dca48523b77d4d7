<!-- A status lamp: coloured dot + text (colour alone is never the message). -->
<script module lang="ts">
  export type LampTone = 'ok' | 'warn' | 'crit' | 'off' | 'info';
</script>

<script lang="ts">

  interface Props {
    tone: LampTone;
    label: string;
    /** Extra text after the label, kept at a fixed width so updates do not shift things. */
    detail?: string;
    testid?: string;
    title?: string;
  }

  let { tone, label, detail, testid, title }: Props = $props();
</script>

<span class="lamp {tone}" data-testid={testid} data-tone={tone} {title}>
  <span class="dot" aria-hidden="true"></span>
  <span class="label">{label}</span>
  {#if detail !== undefined}<span class="detail">{detail}</span>{/if}
</span>

<style>
  .lamp {
    display: inline-flex;
    align-items: center;
    gap: 6px;
    white-space: nowrap;
    font-weight: 700;
    font-size: 0.85rem;
    min-width: 0;
  }
  .dot {
    width: 14px;
    height: 14px;
    border-radius: 50%;
    flex: none;
    background: var(--off);
    box-shadow: 0 0 0 2px color-mix(in srgb, var(--off) 35%, transparent);
  }
  .ok .dot { background: var(--ok); box-shadow: 0 0 8px var(--ok); }
  .warn .dot { background: var(--warn); box-shadow: 0 0 8px var(--warn); }
  .crit .dot { background: var(--crit); box-shadow: 0 0 10px var(--crit); animation: blink 0.8s steps(2) infinite; }
  .info .dot { background: var(--info); }
  .ok .label { color: var(--ok); }
  .warn .label { color: var(--warn); }
  .crit .label { color: var(--crit); }
  .off .label { color: var(--muted); }
  .detail {
    font-weight: 600;
    color: var(--text);
    display: inline-block;
    min-width: 6ch;
    text-align: right;
  }
  @keyframes blink {
    50% { opacity: 0.35; }
  }
</style>
