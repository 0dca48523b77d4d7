/**
 * Coalesce many "something changed" calls into one flush per animation frame.
 *
 * Messages may arrive faster than the screen refreshes (a delta and a frames message
 * in the same frame, or a burst after a stall); reducing each is cheap, rendering
 * each is not. A timeout backs the animation frame up because browsers stop calling
 * requestAnimationFrame in hidden tabs, and the alarm logic (banner, beep) must still
 * see new alarms there.
 */
export interface BatcherDeps {
  requestFrame?: (cb: () => void) => number;
  cancelFrame?: (handle: number) => void;
  setTimer?: (cb: () => void, ms: number) => unknown;
  clearTimer?: (handle: unknown) => void;
}

export interface Batcher {
  schedule(): void;
  /** Run the pending flush now (tests, teardown). */
  flushNow(): void;
  dispose(): void;
}

export function createBatcher(flush: () => void, fallbackMs = 250, deps: BatcherDeps = {}): Batcher {
  const requestFrame =
    deps.requestFrame ??
    (typeof requestAnimationFrame === 'function'
      ? (cb: () => void) => requestAnimationFrame(cb)
      : null);
  const cancelFrame =
    deps.cancelFrame ?? (typeof cancelAnimationFrame === 'function' ? cancelAnimationFrame : () => {});
  const setTimer = deps.setTimer ?? ((cb: () => void, ms: number) => setTimeout(cb, ms));
  const clearTimer = deps.clearTimer ?? ((h: unknown) => clearTimeout(h as ReturnType<typeof setTimeout>));

  let frame: number | null = null;
  let timer: unknown = null;
  let pending = false;

  const run = () => {
    if (frame !== null) cancelFrame(frame);
    if (timer !== null) clearTimer(timer);
    frame = null;
    timer = null;
    if (!pending) return;
    pending = false;
    flush();
  };

  return {
    schedule() {
      if (pending) return;
      pending = true;
      if (requestFrame) frame = requestFrame(run);
      timer = setTimer(run, fallbackMs);
    },
    flushNow: run,
    dispose() {
      pending = false;
      run();
    },
  };
}
