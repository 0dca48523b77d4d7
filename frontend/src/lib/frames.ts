/**
 * cansniffer-style frame view rules: when a silent id fades and disappears, filters
 * and a stable row order (rows must not jump while a crew member reads them).
 */
import type { FrameRow } from './protocol';
import { decodeId } from './frc-id';
import { formatId } from './format';

/** An id is "silent" after 3 periods (at least 1 s) without a frame. */
export function fadeAfterS(row: Pick<FrameRow, 'period_ms'>): number {
  return Math.max(1, (3 * (row.period_ms ?? 0)) / 1000);
}

/** ... and leaves the table 4 s after that. */
export function goneAfterS(row: Pick<FrameRow, 'period_ms'>): number {
  return fadeAfterS(row) + 4;
}

/** 1 while live, then down to 0.3 as the silence approaches goneAfterS. */
export function frameOpacity(row: Pick<FrameRow, 'period_ms' | 'last_t'>, logNow: number): number {
  const silent = logNow - row.last_t;
  const fade = fadeAfterS(row);
  if (silent <= fade) return 1;
  const span = goneAfterS(row) - fade;
  return Math.max(0.3, 1 - (0.7 * (silent - fade)) / span);
}

export interface FrameFilter {
  bus: string;
  /** Manufacturer value as text ("" = any), from a select. */
  manufacturer: string;
  /** Device number as text ("" = any). */
  device: string;
  /** Substring of the hex id, "0x" optional. */
  idText: string;
}

export const EMPTY_FRAME_FILTER: FrameFilter = { bus: '', manufacturer: '', device: '', idText: '' };

export function filterFrames(rows: Iterable<FrameRow>, f: FrameFilter): FrameRow[] {
  const mfr = f.manufacturer === '' ? null : Number(f.manufacturer);
  const dev = f.device.trim() === '' ? null : Number(f.device.trim());
  const idText = f.idText.trim().toLowerCase().replace(/^0x/, '');
  const out: FrameRow[] = [];
  for (const r of rows) {
    if (f.bus && r.bus !== f.bus) continue;
    if (mfr !== null || (dev !== null && !Number.isNaN(dev))) {
      if (!r.extended) continue; // 11-bit ids have no FRC fields to match
      const fields = decodeId(r.id);
      if (mfr !== null && fields.manufacturer !== mfr) continue;
      if (dev !== null && !Number.isNaN(dev) && fields.device_number !== dev) continue;
    }
    if (idText && !formatId(r.id, r.extended).toLowerCase().slice(2).includes(idText)) continue;
    out.push(r);
  }
  out.sort(
    (a, b) =>
      a.bus.localeCompare(b.bus) || Number(a.extended) - Number(b.extended) || a.id - b.id,
  );
  return out;
}
