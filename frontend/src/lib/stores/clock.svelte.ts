/**
 * A ticking client clock (ms, performance.now()) so ages keep counting between
 * server messages: a heartbeat age that freezes when the server goes quiet would hide
 * exactly the failure the match bar is there to show.
 */
export class Clock {
  now = $state(0);
  private timer: ReturnType<typeof setInterval> | null = null;

  constructor(
    private readonly intervalMs = 100,
    private readonly source: () => number = () => performance.now(),
  ) {
    this.now = source();
  }

  start(): void {
    if (this.timer) return;
    this.timer = setInterval(() => (this.now = this.source()), this.intervalMs);
  }

  stop(): void {
    if (this.timer) clearInterval(this.timer);
    this.timer = null;
  }

  /** Tests: move the clock by hand. */
  set(ms: number): void {
    this.now = ms;
  }
}
