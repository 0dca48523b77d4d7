import { describe, expect, it } from 'vitest';
import { chipTone, chipsFor, loadDeviceHealth, type DeviceHealth } from './health';

const LIST: DeviceHealth[] = [
  {
    key: 'can_s0/2/5/12',
    label: 'SPARK MAX #12',
    firmware: '25.1.3',
    resets: 1,
    faults: [
      { words: 'Stall', severity: 'warning', state: 'active', meaning: '', check: '' },
      { words: 'Over temperature', severity: 'critical', state: 'active', meaning: '', check: '' },
      { words: 'CAN fault', severity: 'info', state: 'sticky', meaning: '', check: '' },
    ],
  },
];

describe('device health chips', () => {
  it('groups active (loudest first) and sticky chips of one device', () => {
    const g = chipsFor(LIST, 'can_s0/2/5/12');
    expect(g.active.map((c) => c.words)).toEqual(['Over temperature', 'Stall']);
    expect(g.sticky.map((c) => c.words)).toEqual(['CAN fault']);
    expect(g.firmware).toBe('25.1.3');
    expect(chipTone(g.active[0]!)).toBe('crit');
    expect(chipTone(g.sticky[0]!)).toBe('off');
  });

  it('has nothing for a device without faults', () => {
    expect(chipsFor(LIST, 'can_s0/2/5/1')).toEqual({ active: [], sticky: [], firmware: null, resets: 0 });
  });

  it('loads /api/faults', async () => {
    const ok = async () => new Response(JSON.stringify(LIST), { status: 200 });
    expect((await loadDeviceHealth(ok))[0]!.resets).toBe(1);
  });
});
