/**
 * A replay must never look like a robot. The REPLAY badge says which file, at what
 * speed, where in it and which loop; and because a looped replay moves every pass
 * later in log time (so time keeps going forward), event times in a replay are shown
 * as positions in the log ("1:23.4, loop 2"), never as a clock time that would
 * disagree with the robot clock recorded in the heartbeat.
 */
import type { ReplayDetails, Source } from './protocol';

export interface ReplayState {
  details: ReplayDetails;
  status: Source['status'];
}

/** The replay among the sources (the server replays one log at a time). */
export function replayOf(sources: readonly Source[]): ReplayState | null {
  for (const s of sources) {
    if (s.details?.type === 'replay') return { details: s.details, status: s.status };
  }
  return null;
}

/** A position in a log as "1:23.4" (m:ss.s, the same width all the way). */
export function formatPosition(s: number): string {
  const tenths = Math.round(Math.max(0, s) * 10); // round first: 899.99 s is 15:00.0
  const m = Math.floor(tenths / 600);
  const rest = (tenths - m * 600) / 10;
  return `${m}:${rest.toFixed(1).padStart(4, '0')}`;
}

function speedText(speed: number): string {
  return speed === 0 ? 'max speed' : `×${Number.isInteger(speed) ? speed : speed.toFixed(1)}`;
}

export interface ReplayBadge {
  /** "REPLAY" or "REPLAY ENDED". */
  label: string;
  file: string;
  /** "×1 · 1:23.4 / 2:30.0 · loop 2". */
  detail: string;
  title: string;
}

/** The built-in demo robot is not a robot either: a DEMO badge, never "live". */
export function demoBadge(sources: readonly Source[]): ReplayBadge | null {
  const demo = sources.find((s) => s.kind === 'demo' || s.details?.type === 'demo');
  if (!demo) return null;
  return {
    label: 'DEMO',
    file: 'simulated robot',
    detail: demo.status === 'active' ? 'not a real robot' : demo.status,
    title: 'The built-in demo robot (canwatch demo / serve --demo): nothing on screen is a real robot',
  };
}

export function replayBadge(r: ReplayState): ReplayBadge {
  const d = r.details;
  const ended = r.status === 'stopped' || r.status === 'error';
  const position = `${d.position_s === null ? '—' : formatPosition(d.position_s)} / ${d.length_s === null ? '?' : formatPosition(d.length_s)}`;
  const parts = [speedText(d.speed), position];
  if (d.loop) parts.push(`loop ${d.loop_number}`);
  return {
    label: ended ? 'REPLAY ENDED' : 'REPLAY',
    file: d.file,
    detail: parts.join(' · '),
    title: `Replaying ${d.file} (not a live robot): ${parts.join(', ')}${d.loop ? ', starts again at its end' : ''}`,
  };
}

/**
 * The log time the current pass started at: the message's log now minus the position
 * the same message reported (the two come together; the source's details are re-sent
 * about once a second, the clocks every tick, so they must not be mixed).
 */
export function passStartOf(sources: readonly Source[], t: number | null): number | null {
  const r = replayOf(sources);
  const position = r?.details.position_s;
  return position != null && t !== null ? t - position : null;
}

/**
 * Where log time `t` falls in the replayed log, given where the current pass started;
 * earlier passes one log length (plus one frame gap, not known here: the position is
 * off by that much) before it.
 */
export function replayPosition(t: number, passStart: number, d: ReplayDetails): { position: number; loop: number } {
  if (t >= passStart || d.length_s === null || d.length_s <= 0 || !d.loop) {
    return { position: Math.max(0, t - passStart), loop: d.loop_number };
  }
  const back = Math.ceil((passStart - t) / d.length_s);
  const loop = Math.max(1, d.loop_number - back);
  return { position: Math.max(0, t - (passStart - back * d.length_s)), loop };
}

/** An event time in a replay: "1:23.4" or "1:23.4, loop 2" when the log loops. */
export function formatReplayTime(t: number, passStart: number, d: ReplayDetails): string {
  const { position, loop } = replayPosition(t, passStart, d);
  return d.loop ? `${formatPosition(position)}, loop ${loop}` : formatPosition(position);
}
