/**
 * Pure formatting for the pit screen. Everything a person reads goes through here so
 * the wording is the same in every view and testable without a DOM. "—" (em dash)
 * always means "no value", never zero.
 */
import type { DeviceRef, Match, MatchContext, Mode } from './protocol';
import { deviceTypeName, manufacturerName, tournamentName, tournamentShort } from './spec';

export const NONE = '—';

const MODE_LABEL: Record<Mode, string> = {
  disabled: 'DISABLED',
  autonomous: 'AUTO',
  teleop: 'TELEOP',
  test: 'TEST',
};

const MODE_WORD: Record<Mode, string> = {
  disabled: 'disabled',
  autonomous: 'auto',
  teleop: 'teleop',
  test: 'test',
};

/** Big match-bar label: DISABLED / AUTO / TELEOP / TEST. */
export function modeLabel(mode: Mode | null | undefined): string {
  return mode ? (MODE_LABEL[mode] ?? String(mode).toUpperCase()) : NONE;
}

/** Lower-case word used inside sentences ("Q42 teleop T-45 s"). */
export function modeWord(mode: Mode): string {
  return MODE_WORD[mode] ?? String(mode);
}

// Display words per tournament short code. The codes and full names come from the
// shared table; "Qual"/"Elim" are only the match bar's shorter wording of those names.
const MATCH_WORD: Record<string, string> = { P: 'Practice', Q: 'Qual', E: 'Elim' };

interface MatchId {
  tournament_type: number;
  match_number: number;
  replay_number?: number;
}

/** "Qual 42 r1", "Practice 3", "—" outside a match (type 0 and number 0). */
export function formatMatch(m: MatchId | null | undefined): string {
  if (!m) return NONE;
  if (m.tournament_type === 0 && m.match_number === 0) return NONE;
  const short = tournamentShort(m.tournament_type);
  const word =
    m.tournament_type === 0 ? 'Match' : (MATCH_WORD[short] ?? tournamentName(m.tournament_type));
  const replay = m.replay_number && m.replay_number > 0 ? ` r${m.replay_number}` : '';
  return `${word} ${m.match_number}${replay}`;
}

/** Compact form for alarm lines: "Q42", "P3", "" outside a match. */
export function formatMatchShort(m: MatchId | null | undefined): string {
  if (!m || (m.tournament_type === 0 && m.match_number === 0)) return '';
  const short = tournamentShort(m.tournament_type) || 'M';
  const replay = m.replay_number && m.replay_number > 0 ? `r${m.replay_number}` : '';
  return `${short}${m.match_number}${replay}`;
}

/** Seconds left in the period as "2:15"; 255 (outside an FMS match, observed) -> "—". */
export function formatMatchTime(seconds: number | null | undefined): string {
  if (seconds == null || seconds === 255 || seconds < 0 || !Number.isFinite(seconds)) return NONE;
  const s = Math.floor(seconds);
  return `${Math.floor(s / 60)}:${String(s % 60).padStart(2, '0')}`;
}

/** Where an alarm happened in the match: "Q42 teleop T-45 s"; "" without a heartbeat. */
export function formatMatchContext(ctx: MatchContext | null | undefined): string {
  if (!ctx) return '';
  const parts: string[] = [];
  const match = formatMatchShort(ctx);
  if (match) parts.push(match);
  parts.push(modeWord(ctx.mode));
  if (ctx.match_time !== 255 && ctx.match_time >= 0) parts.push(`T-${ctx.match_time} s`);
  return parts.join(' ');
}

/**
 * The heartbeat's 6-bit year is (calendar year - 1900) mod 64 (observed) and wraps
 * every 64 years: pick the candidate nearest to `nowYear`.
 */
export function resolveHeartbeatYear(raw: number, nowYear: number): number {
  const base = 1900 + (raw & 0x3f);
  const k = Math.round((nowYear - base) / 64);
  return base + 64 * k;
}

/**
 * The robot's clock from the heartbeat as a Date (UTC fields, month 0-based, observed).
 * Prefers the server's `time_utc` (it already unwrapped the year); null when the
 * fields cannot be a date, or the server says the controller's clock is not set yet.
 */
export function heartbeatDate(m: Match | null | undefined, now: Date = new Date()): Date | null {
  // before the Driver Station sets the controller's clock its date is a default: not shown
  if (!m || m.clock_synced === false) return null;
  if (m.time_utc) {
    const d = new Date(m.time_utc);
    if (!Number.isNaN(d.getTime())) return d;
  }
  if (m.month > 11 || m.day < 1 || m.day > 31 || m.hour > 23 || m.minute > 59 || m.second > 59) {
    return null;
  }
  const year = resolveHeartbeatYear(m.year, now.getUTCFullYear());
  return new Date(Date.UTC(year, m.month, m.day, m.hour, m.minute, m.second));
}

const pad2 = (n: number): string => String(n).padStart(2, '0');

/** Local wall-clock time "14:05:09" (24 h, fixed width) or "—". */
export function formatTimeOfDay(d: Date | null | undefined): string {
  if (!d || Number.isNaN(d.getTime())) return NONE;
  return `${pad2(d.getHours())}:${pad2(d.getMinutes())}:${pad2(d.getSeconds())}`;
}

/** Log time (seconds) as local time of day when it looks like epoch time, else "t=12.3 s". */
export function formatLogTime(t: number): string {
  if (t > 1e9) return formatTimeOfDay(new Date(t * 1000));
  return `t=${t.toFixed(1)} s`;
}

/** Age or duration: "340 ms", "2.4 s", "12 s", "3 min 04 s", "1 h 02 min", "—". */
export function formatAge(ms: number | null | undefined): string {
  if (ms == null || !Number.isFinite(ms)) return NONE;
  const v = Math.max(0, ms);
  if (v < 1000) return `${Math.round(v)} ms`;
  const s = v / 1000;
  if (s < 10) return `${s.toFixed(1)} s`;
  if (s < 60) return `${Math.floor(s)} s`;
  const totalS = Math.floor(s);
  if (totalS < 3600) return `${Math.floor(totalS / 60)} min ${pad2(totalS % 60)} s`;
  return `${Math.floor(totalS / 3600)} h ${pad2(Math.floor((totalS % 3600) / 60))} min`;
}

/** Frames per second: "49.8/s", "1234/s", "—". */
export function formatRate(hz: number | null | undefined): string {
  if (hz == null || !Number.isFinite(hz)) return NONE;
  if (hz >= 100) return `${Math.round(hz)}/s`;
  return `${hz.toFixed(1)}/s`;
}

/** Frame period: "20.0 ms", "1.00 s", "—". */
export function formatPeriod(ms: number | null | undefined): string {
  if (ms == null || !Number.isFinite(ms)) return NONE;
  if (ms >= 1000) return `${(ms / 1000).toFixed(2)} s`;
  return `${ms.toFixed(1)} ms`;
}

/** Bus utilization (0..1) as "34.5 %". */
export function formatPercent(fraction: number | null | undefined): string {
  if (fraction == null || !Number.isFinite(fraction)) return NONE;
  return `${(fraction * 100).toFixed(1)} %`;
}

/**
 * Counters with "," thousands separators. Fixed format (the pit laptop may be set to
 * any locale) and hand-rolled: toLocaleString builds a formatter per call and showed
 * up in profiles of 600 frame rows updating at 10 Hz.
 */
export function formatCount(n: number | null | undefined): string {
  if (n == null || !Number.isFinite(n)) return NONE;
  const v = Math.round(n);
  const digits = String(Math.abs(v));
  let out = '';
  for (let i = 0; i < digits.length; i++) {
    if (i > 0 && (digits.length - i) % 3 === 0) out += ',';
    out += digits[i];
  }
  return v < 0 ? `-${out}` : out;
}

/** "1 Mbit/s", "500 kbit/s". */
export function formatBitrate(bps: number): string {
  if (!bps) return NONE;
  if (bps >= 1_000_000) return `${bps / 1_000_000} Mbit/s`;
  return `${bps / 1000} kbit/s`;
}

/** Payload hex string -> upper-case byte pairs ("b84e" -> ["B8", "4E"]). */
export function hexBytes(hex: string): string[] {
  const clean = hex.replace(/[^0-9a-fA-F]/g, '').toUpperCase();
  const out: string[] = [];
  for (let i = 0; i + 1 < clean.length; i += 2) out.push(clean.slice(i, i + 2));
  return out;
}

/** "B8 4E 0E BC 00 00 00 FF". */
export function formatHex(hex: string): string {
  return hexBytes(hex).join(' ');
}

/** Indices of bytes that differ between two payloads (length changes count as changed). */
export function changedBytes(prevHex: string | null | undefined, curHex: string): number[] {
  const cur = hexBytes(curHex);
  if (prevHex == null) return [];
  const prev = hexBytes(prevHex);
  const out: number[] = [];
  for (let i = 0; i < cur.length; i++) if (cur[i] !== prev[i]) out.push(i);
  return out;
}

/** Arbitration id: 29-bit "0x01011840", 11-bit "0x123". */
export function formatId(id: number, extended: boolean): string {
  const digits = extended ? 8 : 3;
  return `0x${id.toString(16).toUpperCase().padStart(digits, '0')}`;
}

/** API id (10 bits) as hex: "0x061". */
export function formatApiId(apiId: number): string {
  return `0x${apiId.toString(16).toUpperCase().padStart(3, '0')}`;
}

/**
 * What the pit crew calls a device: the roster name, else the model + number
 * ("SPARK MAX 12"), else manufacturer + device type + number from the shared table
 * ("REV Robotics Motor Controller 12").
 */
export function deviceName(ref: DeviceRef, model?: string | null): string {
  const name = ref.name?.trim();
  if (name) return name;
  if (model && model.trim()) return `${model.trim()} ${ref.device_number}`;
  return `${manufacturerName(ref.manufacturer)} ${deviceTypeName(ref.device_type)} ${ref.device_number}`;
}

/** The stable key the backend uses for a device: "bus/device_type/manufacturer/device_number". */
export function deviceKey(ref: DeviceRef): string {
  return `${ref.bus}/${ref.device_type}/${ref.manufacturer}/${ref.device_number}`;
}

/** Units as people write them: the spec data's plain "C" (and "degC") is "°C". */
export function formatUnit(unit: string | null | undefined): string {
  if (!unit) return '';
  if (unit === 'C' || unit === 'degC' || unit === 'deg C') return '°C';
  if (unit === 'deg') return '°';
  if (unit === 'deg/s') return '°/s';
  return unit;
}

/** Signal value for the detail panel: numbers trimmed to 4 significant decimals. */
export function formatSignal(value: number | string | boolean | null | undefined, unit?: string): string {
  if (value == null) return NONE;
  let text: string;
  if (typeof value === 'number') {
    text = Number.isInteger(value) ? String(value) : value.toFixed(Math.abs(value) >= 100 ? 1 : 3);
  } else {
    text = String(value);
  }
  const u = formatUnit(unit);
  return u ? `${text} ${u}` : text;
}
