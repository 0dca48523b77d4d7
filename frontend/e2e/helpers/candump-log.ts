/**
 * Writes the robot the e2e tests watch: a candump -L log with the roboRIO universal
 * heartbeat (Qual 42 replay 1, teleop, red, watchdog on) and a few devices on can_s0,
 * one of which drops out for good after DROPOUT_AT_S, and a second bus with no
 * heartbeat (CANivore-style, can_s1: two Redux sensors) that reports a moment of
 * error frames at ERRORS_AT_S and is quiet after. The heartbeat is encoded from the
 * shared layout in shared/frc/heartbeat.json (big-endian uint64, fields from bit 0
 * up), so a layout change there changes this log too.
 *
 * `buildLog({ brief: true })` is the short-dropout robot: nothing drops for good, one
 * motor is silent for BRIEF_DROPOUT_S (1.5 s) from BRIEF_AT_S.
 */
import { mkdirSync, writeFileSync } from 'node:fs';
import path from 'node:path';
import heartbeatSpec from '../../../shared/frc/heartbeat.json' with { type: 'json' };

export const BUS = 'can_s0';
/**
 * The documented id (type 1 robot controller, NI, api 6/1, device 0), as the backend's
 * decode/heartbeat.py has it. Not heartbeat.json's `arbitration_id`: in revision
 * 2026-12 that decimal (17111104) is 0x01051840, a typo reported to the lead.
 */
export const HEARTBEAT_ID = 0x01011840;
export const LOG_START = 1_739_380_000; // 2025-02-12 17:06:40 UTC
/** Long enough to outlast the whole suite at --speed 1 (it is not looped). */
export const DURATION_S = 900;
export const DROPOUT_AT_S = 6;
/** The second bus (no heartbeat): its sensors and its moment of error frames. */
export const SECOND_BUS = 'can_s1';
export const ERRORS_AT_S = 12;
/** The short-dropout robot: motor BRIEF_DEVICE silent BRIEF_DROPOUT_S from BRIEF_AT_S. */
export const BRIEF_DEVICE = 2;
export const BRIEF_AT_S = 4;
export const BRIEF_DROPOUT_S = 1.5;
export const BRIEF_KEY = `can_s0/2/5/${BRIEF_DEVICE}`;
/** The PDH's battery voltage, as its status 4 says it (12.3 V). */
export const BATTERY_V = '12.3 V';
export const MATCH = { tournament_type: 2, match_number: 42, replay_number: 1 } as const;

/** REV motor controllers #1..#4 (type 2, manufacturer 5); #3 drops out. */
export const MOTORS = [1, 2, 3, 4];
export const DROPOUT_DEVICE = 3;
export const DROPOUT_KEY = `${BUS}/2/5/${DROPOUT_DEVICE}`;

export function frcId(deviceType: number, manufacturer: number, apiClass: number, apiIndex: number, deviceNumber: number): number {
  return ((deviceType << 24) | (manufacturer << 16) | (apiClass << 10) | (apiIndex << 6) | deviceNumber) >>> 0;
}

type Fields = Record<string, number | boolean>;

export function encodeHeartbeat(values: Fields): string {
  const layout = heartbeatSpec.layouts[0]!;
  let v = 0n;
  for (const f of layout.fields) {
    const raw = values[f.name];
    const n = BigInt(typeof raw === 'boolean' ? (raw ? 1 : 0) : (raw ?? 0));
    v |= (n & ((1n << BigInt(f.length)) - 1n)) << BigInt(f.start);
  }
  return v.toString(16).toUpperCase().padStart(layout.length * 2, '0');
}

function heartbeatAt(t: number): string {
  const d = new Date(t * 1000);
  const elapsed = t - LOG_START;
  return encodeHeartbeat({
    match_time: Math.max(0, 135 - Math.floor(elapsed)),
    ...MATCH,
    red_alliance: true,
    enabled: true,
    autonomous: false,
    test: false,
    watchdog: true,
    year: (d.getUTCFullYear() - 1900) % 64,
    month: d.getUTCMonth(), // 0-based on the wire (observed)
    day: d.getUTCDate(),
    hour: d.getUTCHours(),
    minute: d.getUTCMinutes(),
    second: d.getUTCSeconds(),
  });
}

const hex8 = (id: number) => id.toString(16).toUpperCase().padStart(8, '0');
const byte = (n: number) => (n & 0xff).toString(16).toUpperCase().padStart(2, '0');

/** A SocketCAN controller error frame in candump form: CAN_ERR_FLAG | class, 8 bytes. */
function errorFrame(stamp: string): string {
  // class 0x004 controller + 0x200 counters valid; d[1] 0x08 tx_warning; TEC 96, REC 0
  return `${stamp} ${hex8(0x20000000 | 0x004 | 0x200)}#0008000000006000`;
}

export function buildLog(opts: { brief?: boolean; durationS?: number } = {}): string {
  const lines: string[] = [];
  const duration = opts.durationS ?? DURATION_S;
  const silent = (n: number, ms: number): boolean =>
    opts.brief
      ? n === BRIEF_DEVICE && ms >= BRIEF_AT_S * 1000 && ms < (BRIEF_AT_S + BRIEF_DROPOUT_S) * 1000
      : n === DROPOUT_DEVICE && ms >= DROPOUT_AT_S * 1000;
  for (let ms = 0; ms < duration * 1000; ms += 10) {
    const t = LOG_START + ms / 1000;
    const stamp = `(${t.toFixed(6)}) ${BUS}`;
    if (ms % 20 === 0) lines.push(`${stamp} ${hex8(HEARTBEAT_ID)}#${heartbeatAt(t)}`);
    if (ms % 20 === 10) {
      for (const n of MOTORS) {
        if (silent(n, ms)) continue;
        const k = Math.floor(ms / 20);
        // status 0 (applied output, faults) and status 1 (velocity, temperature, voltage)
        lines.push(`${stamp} ${hex8(frcId(2, 5, 6, 0, n))}#${byte(k)}${byte(k >> 8)}000000000000`);
        lines.push(`${stamp} ${hex8(frcId(2, 5, 6, 1, n))}#${byte(n * 10)}${byte(k * 3)}1E00${byte(120 + n)}000000`);
      }
    }
    if (ms % 50 === 0) {
      // a power distribution hub (type 8, REV) with changing channel currents; bits 30,
      // 31, 62 and 63 (channels 0-3 breaker faults) clear: no breaker tripped
      lines.push(`${stamp} ${hex8(frcId(8, 5, 6, 0, 1))}#${byte(ms / 50)}10203040506030`);
    }
    if (ms % 20 === 0) {
      // its status 4: battery 12.3 V (1574 x 0.0078125), system enabled, 40 A total
      lines.push(`${stamp} ${hex8(frcId(8, 5, 6, 4, 1))}#2616000014000000`);
    }
    if (!opts.brief && ms % 10 === 0) {
      // the second bus: no heartbeat; a Redux gyro (yaw at 10 ms) and encoder (20 ms)
      const s1 = `(${t.toFixed(6)}) ${SECOND_BUS}`;
      lines.push(`${s1} ${hex8(frcId(4, 14, 1, 15, 1))}#0000000000000000`);
      if (ms % 20 === 0) lines.push(`${s1} ${hex8(frcId(7, 14, 1, 15, 2))}#000400000000`);
      if (ms >= ERRORS_AT_S * 1000 && ms < ERRORS_AT_S * 1000 + 40) lines.push(errorFrame(s1));
    }
  }
  return lines.join('\n') + '\n';
}

export function writeLog(dir: string, name = 'e2e-robot.log', opts: Parameters<typeof buildLog>[0] = {}): string {
  mkdirSync(dir, { recursive: true });
  const file = path.join(dir, name);
  writeFileSync(file, buildLog(opts));
  return file;
}
