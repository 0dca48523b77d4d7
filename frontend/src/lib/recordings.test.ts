import { describe, expect, it, vi } from 'vitest';
import {
  downloadUrl,
  exportUrl,
  formatSize,
  loadRecordings,
  recordingLinks,
} from './recordings';
import { FORMATS, recording } from '../test/recordings';

function json(body: unknown, status = 200): Response {
  return new Response(JSON.stringify(body), { status, headers: { 'Content-Type': 'application/json' } });
}

describe('recording links', () => {
  it('point at the REST endpoints, names encoded', () => {
    expect(downloadUrl('a b.log')).toBe('/api/recordings/a%20b.log');
    expect(exportUrl('2026-03-14_Q42_r1.log', 'wpilog')).toBe('/api/recordings/2026-03-14_Q42_r1.log/export?to=wpilog');
  });

  it('a finished recording: the .log itself, then WPILog and CSV, then ASC and BLF', () => {
    const links = recordingLinks(recording(), FORMATS);
    expect(links.map((l) => l.label)).toEqual(['.log', 'WPILog', 'CSV', 'ASC', 'BLF']);
    expect(links.map((l) => l.primary)).toEqual([true, true, true, false, false]);
    expect(links[0]!.href).toBe('/api/recordings/2026-03-14_Q42_r1.log');
    expect(links[1]!.href).toBe('/api/recordings/2026-03-14_Q42_r1.log/export?to=wpilog');
    expect(links[1]!.title).toBe('WPILib data log');
  });

  it('none while recording; formats the server lacks are left out', () => {
    expect(recordingLinks(recording({ active: true }), FORMATS)).toEqual([]);
    const noWpilog = FORMATS.map((f) => (f.format === 'wpilog' ? { ...f, available: false } : f));
    expect(recordingLinks(recording(), noWpilog).map((l) => l.label)).toEqual(['.log', 'CSV', 'ASC', 'BLF']);
    expect(recordingLinks(recording(), []).map((l) => l.label)).toEqual(['.log']);
  });
});

describe('formatSize', () => {
  it('powers of 1000, one decimal below 10', () => {
    expect(formatSize(0)).toBe('0 B');
    expect(formatSize(999)).toBe('999 B');
    expect(formatSize(3_400)).toBe('3.4 KB');
    expect(formatSize(31_624_853)).toBe('32 MB');
    expect(formatSize(2_500_000_000)).toBe('2.5 GB');
    expect(formatSize(-1)).toBe('—');
  });
});

describe('loadRecordings', () => {
  it('fetches the listing and the formats', async () => {
    const fetchFn = vi.fn(async (url: string) => json(url.endsWith('/formats') ? FORMATS : [recording()]));
    const state = await loadRecordings(fetchFn);
    expect(fetchFn.mock.calls.map((c) => c[0]).sort()).toEqual(['/api/recordings', '/api/recordings/formats']);
    expect(state.recordings).toEqual([recording()]);
    expect(state.formats).toEqual(FORMATS);
  });

  it("the server's detail is the error; without /formats the list still loads", async () => {
    await expect(loadRecordings(async () => json({ detail: 'host not allowed' }, 403))).rejects.toThrow('host not allowed');
    const old = await loadRecordings(async (url: string) => (url.endsWith('/formats') ? json({ detail: 'no' }, 404) : json([recording()])));
    expect(old.formats).toEqual([]);
    expect(old.recordings).toHaveLength(1);
  });
});
