/**
 * Writes the robot the e2e tests watch: a candump -L log of one bus with the roboRIO
 * universal heartbeat (Qual 42 replay 1, teleop, red, watchdog on) and a few devices,
 * one of which drops out after DROPOUT_AT_S. The heartbeat is encoded from the shared
 * layout in shared/frc/heartbeat.json (big-endian uint64, fields from bit 0 up), so a
 * layout change there changes this log too.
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
export const DURATION_S = 150;
export const DROPOUT_AT_S = 6;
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

export function buildLog(): string {
  const lines: string[] = [];
  for (let ms = 0; ms < DURATION_S * 1000; ms += 10) {
    const t = LOG_START + ms / 1000;
    const stamp = `(${t.toFixed(6)}) ${BUS}`;
    if (ms % 20 === 0) lines.push(`${stamp} ${hex8(HEARTBEAT_ID)}#${heartbeatAt(t)}`);
    if (ms % 20 === 10) {
      for (const n of MOTORS) {
        if (n === DROPOUT_DEVICE && ms >= DROPOUT_AT_S * 1000) continue;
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
  }
  return lines.join('\n') + '\n';
}

export function writeLog(dir: string): string {
  mkdirSync(dir, { recursive: true });
  const file = path.join(dir, 'e2e-robot.log');
  writeFileSync(file, buildLog());
  return file;
}
