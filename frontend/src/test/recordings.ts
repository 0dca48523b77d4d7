// Recordings REST fixtures (lib/recordings.ts types) for the recordings tests.
import type { ExportFormatInfo, RecordingInfo } from '../lib/recordings';

export const FORMATS: ExportFormatInfo[] = [
  { format: 'wpilog', suffix: '.wpilog', media_type: 'application/octet-stream', description: 'WPILib data log', available: true },
  { format: 'csv', suffix: '.csv.zip', media_type: 'application/zip', description: 'zip of CSVs', available: true },
  { format: 'log', suffix: '_export.log', media_type: 'text/plain', description: 'candump', available: true },
  { format: 'asc', suffix: '.asc', media_type: 'text/plain', description: 'Vector ASC', available: true },
  { format: 'blf', suffix: '.blf', media_type: 'application/octet-stream', description: 'Vector BLF', available: true },
];

export function recording(extra: Partial<RecordingInfo> = {}): RecordingInfo {
  return { name: '2026-03-14_Q42_r1.log', size: 3_515_280, frames: 66_600, active: false, error: null, ...extra };
}
