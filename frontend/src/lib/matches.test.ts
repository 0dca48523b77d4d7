import { describe, expect, it } from 'vitest';
import { loadMatches, matchTone, modeTimeline, orderMatches, voltsText, voltsTone, type MatchReport } from './matches';

function report(over: Partial<MatchReport> = {}): MatchReport {
  return {
    match_id: 1, name: 'Q42', match_number: 42, match_type: 2, match_type_name: 'Qualification',
    replay_number: 0, practice: false, live: false, bus: 'can_s0', start: 0, end: 150,
    duration_s: 150, verdict: 'Q42: no problems', problems: [],
    modes: [{ t: 0, mode: 'disabled' }, { t: 8, mode: 'autonomous' }, { t: 25, mode: 'teleop' }],
    devices: [], min_voltage: 11.2, peak_bus_load: 0.3, error_frames: 0, hints: [], events: 3,
    ...over,
  };
}

describe('matches', () => {
  it('orders the live match first, then the newest', () => {
    const a = report({ match_id: 1, start: 0 });
    const b = report({ match_id: 2, start: 200 });
    const c = report({ match_id: 3, start: 400, live: true });
    expect(orderMatches([a, b, c]).map((m) => m.match_id)).toEqual([3, 2, 1]);
  });

  it('tones a match by its worst problem', () => {
    const p = { kinds: ['device_offline'], text: 'x', t: 1, device: null, events: [1] };
    expect(matchTone(report())).toBe('ok');
    expect(matchTone(report({ problems: [{ ...p, severity: 'warning' }] }))).toBe('warning');
    expect(matchTone(report({ problems: [{ ...p, severity: 'warning' }, { ...p, severity: 'critical' }] }))).toBe(
      'critical',
    );
  });

  it('says battery volts and their tone', () => {
    expect(voltsText(11.84)).toBe('11.8 V');
    expect(voltsText(null)).toBe('-');
    expect(voltsTone(6.1)).toBe('critical');
    expect(voltsTone(6.8)).toBe('warning');
    expect(voltsTone(12)).toBe('ok');
  });

  it('reads the mode timeline', () => {
    expect(modeTimeline(report())).toBe('disabled > autonomous > teleop');
  });

  it('loads /api/matches and says a failure', async () => {
    const ok = async () => new Response(JSON.stringify([report()]), { status: 200 });
    expect((await loadMatches(ok))[0]!.verdict).toBe('Q42: no problems');
    const bad = async () => new Response('', { status: 503, statusText: 'Service Unavailable' });
    await expect(loadMatches(bad)).rejects.toThrow('503 Service Unavailable');
  });
});
