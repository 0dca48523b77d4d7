/**
 * Optional alarm beep through WebAudio (no audio file to ship or fetch). Browsers only
 * allow sound after a user gesture, so the context is created when sound is switched on.
 */
type AudioCtor = typeof AudioContext;

let ctx: AudioContext | null = null;

function audioCtor(): AudioCtor | null {
  const w = globalThis as unknown as { AudioContext?: AudioCtor; webkitAudioContext?: AudioCtor };
  return w.AudioContext ?? w.webkitAudioContext ?? null;
}

/** Call from the click that enables sound. */
export function unlockAudio(): boolean {
  const Ctor = audioCtor();
  if (!Ctor) return false;
  ctx ??= new Ctor();
  void ctx.resume?.();
  return true;
}

/** Three short, loud 880/660 Hz beeps: cuts through pit noise better than one tone. */
export function beep(): void {
  if (!ctx) return;
  const t0 = ctx.currentTime;
  for (let i = 0; i < 3; i++) {
    const osc = ctx.createOscillator();
    const gain = ctx.createGain();
    osc.type = 'square';
    osc.frequency.value = i % 2 === 0 ? 880 : 660;
    const start = t0 + i * 0.22;
    gain.gain.setValueAtTime(0.0001, start);
    gain.gain.exponentialRampToValueAtTime(0.3, start + 0.01);
    gain.gain.exponentialRampToValueAtTime(0.0001, start + 0.18);
    osc.connect(gain).connect(ctx.destination);
    osc.start(start);
    osc.stop(start + 0.2);
  }
}
