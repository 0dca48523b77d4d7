/**
 * Recordings in the pit: which finished recordings the server has and the links that
 * download them (the candump .log as recorded) or export them (.wpilog for
 * AdvantageScope, a zip of the CSVs, ...). Plain links to the REST endpoints: the
 * browser does the download, nothing is held in memory here.
 *
 * The REST types are defined here, not in protocol.ts: they are REST-only
 * (`GET /api/recordings`, `GET /api/recordings/formats`), never on the WebSocket.
 */

/** `GET /api/recordings` item (backend: `protocol.Recording`). */
export interface RecordingInfo {
  name: string;
  size: number;
  frames: number;
  active: boolean;
  error: string | null;
}

export type ExportFormat = 'wpilog' | 'csv' | 'log' | 'asc' | 'blf';

/** `GET /api/recordings/formats` item (backend: `routes.recordings.ExportFormatInfo`). */
export interface ExportFormatInfo {
  format: ExportFormat;
  suffix: string;
  media_type: string;
  description: string;
  available: boolean;
}

export interface RecordingLink {
  label: string;
  href: string;
  title: string;
  primary: boolean; // the ones a pit crew wants: the log itself, AdvantageScope, CSV
}

export const RECORDINGS_URL = '/api/recordings';
export const FORMATS_URL = '/api/recordings/formats';

/** Labels in the order shown. `log` is left out: the recording *is* a candump log. */
const EXPORT_LABELS: ReadonlyArray<[ExportFormat, string, boolean]> = [
  ['wpilog', 'WPILog', true],
  ['csv', 'CSV', true],
  ['asc', 'ASC', false],
  ['blf', 'BLF', false],
];

export function downloadUrl(name: string): string {
  return `${RECORDINGS_URL}/${encodeURIComponent(name)}`;
}

export function exportUrl(name: string, format: ExportFormat): string {
  return `${downloadUrl(name)}/export?to=${format}`;
}

/** The links of one recording; none while it is still being written (the server
 *  answers 409 until it is stopped). Formats the server lacks are left out. */
export function recordingLinks(rec: RecordingInfo, formats: readonly ExportFormatInfo[]): RecordingLink[] {
  if (rec.active) return [];
  const links: RecordingLink[] = [
    { label: '.log', href: downloadUrl(rec.name), title: `${rec.name} as recorded (candump)`, primary: true },
  ];
  for (const [format, label, primary] of EXPORT_LABELS) {
    const info = formats.find((f) => f.format === format);
    if (!info || !info.available) continue;
    links.push({ label, href: exportUrl(rec.name, format), title: info.description, primary });
  }
  return links;
}

/** Bytes as people read them: 512 B, 3.4 KB, 31.6 MB (powers of 1000, like file managers). */
export function formatSize(bytes: number): string {
  if (!Number.isFinite(bytes) || bytes < 0) return '—';
  if (bytes < 1000) return `${bytes} B`;
  const units = ['KB', 'MB', 'GB', 'TB'];
  let value = bytes / 1000;
  let unit = 0;
  while (value >= 1000 && unit < units.length - 1) {
    value /= 1000;
    unit += 1;
  }
  return `${value < 10 ? value.toFixed(1) : Math.round(value)} ${units[unit]}`;
}

export interface RecordingsState {
  recordings: RecordingInfo[];
  formats: ExportFormatInfo[];
}

type Fetch = (input: string, init?: RequestInit) => Promise<Response>;

async function getJson<T>(fetchFn: Fetch, url: string): Promise<T> {
  const response = await fetchFn(url, { headers: { Accept: 'application/json' } });
  if (!response.ok) {
    let detail = `${response.status} ${response.statusText}`.trim();
    try {
      const body = (await response.json()) as { detail?: unknown };
      if (typeof body.detail === 'string') detail = body.detail;
    } catch {
      // not JSON: the status line says enough
    }
    throw new Error(detail);
  }
  return (await response.json()) as T;
}

/** The listing (newest first, as the server sends it) and the export formats. An
 *  older server without `/formats` still lists its recordings (downloads only). */
export async function loadRecordings(fetchFn: Fetch = (u, i) => fetch(u, i)): Promise<RecordingsState> {
  const [recordings, formats] = await Promise.all([
    getJson<RecordingInfo[]>(fetchFn, RECORDINGS_URL),
    getJson<ExportFormatInfo[]>(fetchFn, FORMATS_URL).catch((): ExportFormatInfo[] => []),
  ]);
  return { recordings, formats };
}

// ---- recording control (POST / DELETE /api/recordings) -------------------------------

/** `GET /api/health`, the part the recordings panel reads (backend: `protocol.Health`). */
export interface HealthInfo {
  recording: RecordingInfo | null;
  token_required: boolean;
  instance: string;
}

/** The server said 401: it needs (another) token. `message` is its reason. */
export class TokenError extends Error {}

export async function loadHealth(fetchFn: Fetch = (u, i) => fetch(u, i)): Promise<HealthInfo> {
  const h = await getJson<Partial<HealthInfo>>(fetchFn, '/api/health');
  return { recording: h.recording ?? null, token_required: h.token_required ?? false, instance: h.instance ?? '' };
}

async function control(fetchFn: Fetch, method: 'POST' | 'DELETE', token: string | null): Promise<RecordingInfo> {
  const headers: Record<string, string> = { Accept: 'application/json' };
  if (token) headers.Authorization = `Bearer ${token}`;
  const response = await fetchFn(RECORDINGS_URL, { method, headers });
  if (response.ok) return (await response.json()) as RecordingInfo;
  let detail = `${response.status} ${response.statusText}`.trim();
  try {
    const body = (await response.json()) as { detail?: unknown };
    if (typeof body.detail === 'string') detail = body.detail;
  } catch {
    // not JSON
  }
  if (response.status === 401) throw new TokenError(detail);
  throw new Error(detail);
}

/** Start recording every bus; the server names the file (from the heartbeat's match). */
export function startRecording(token: string | null, fetchFn: Fetch = (u, i) => fetch(u, i)): Promise<RecordingInfo> {
  return control(fetchFn, 'POST', token);
}

export function stopRecording(token: string | null, fetchFn: Fetch = (u, i) => fetch(u, i)): Promise<RecordingInfo> {
  return control(fetchFn, 'DELETE', token);
}

/** "REC 2:31 · 31.6 MB · 120,000 frames" for the header and the panel. */
export function recordingLine(rec: RecordingInfo): string {
  return `${formatSize(rec.size)} · ${formatCountSimple(rec.frames)} frames`;
}

function formatCountSimple(n: number): string {
  return String(Math.round(n)).replace(/\B(?=(\d{3})+(?!\d))/g, ',');
}
