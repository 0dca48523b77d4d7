/**
 * Battery voltage for the header, from the power distribution's own report (REV PDH
 * or CTRE PDP `voltage`, decoded by the server from the frame specs). Motor
 * controllers also report the voltage they see, but behind their wiring; the PDH/PDP
 * is at the battery. Colours: under 7 V the roboRIO browns out (critical), under 9 V
 * the robot is sagging hard (warning).
 */
import type { Device } from './protocol';

export interface Battery {
  volts: number;
  text: string;
  tone: 'ok' | 'warn' | 'crit';
  /** Which device said it, e.g. "can_s0/8/5/1". */
  source: string;
}

const POWER_DISTRIBUTION = 8; // device type: Power Distribution Module

export function batteryVoltage(devices: Iterable<Device>): Battery | null {
  let best: Battery | null = null;
  for (const d of devices) {
    if (d.device_type !== POWER_DISTRIBUTION || d.status !== 'online') continue;
    for (const api of d.apis) {
      const v = api.signals?.voltage;
      if (typeof v !== 'number' || !Number.isFinite(v) || (api.units?.voltage ?? 'V') !== 'V') continue;
      if (best === null || d.key < best.source) {
        best = { volts: v, text: `${v.toFixed(1)} V`, tone: v < 7 ? 'crit' : v < 9 ? 'warn' : 'ok', source: d.key };
      }
    }
  }
  return best;
}
