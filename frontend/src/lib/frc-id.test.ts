import { describe, expect, it } from 'vitest';
import { decodeId, describeId, idKind } from './frc-id';

describe('FRC arbitration ids', () => {
  it('splits the 29-bit id into its fields', () => {
    // SPARK MAX #12: type 2, REV (5), api class 6 index 1
    const id = (2 << 24) | (5 << 16) | (6 << 10) | (1 << 6) | 12;
    expect(decodeId(id)).toEqual({
      device_type: 2,
      manufacturer: 5,
      api_id: 0x61,
      api_class: 6,
      api_index: 1,
      device_number: 12,
    });
  });
  it('classifies ids', () => {
    expect(idKind(0x123, false)).toBe('standard');
    expect(idKind(0x01011840, true)).toBe('device');
    expect(idKind(0x000e0000, true)).toBe('vendor_broadcast');
    expect(idKind(0x00000000, true)).toBe('broadcast');
  });
  it('names well-known ids and broadcasts from the shared table', () => {
    expect(describeId(0x01011840, true).label).toBe('Universal heartbeat');
    expect(describeId(0x00000000, true).label).toBe('Broadcast: Disable');
    expect(describeId(0x000e0000, true).label).toBe('Redux Robotics broadcast');
    expect(describeId((2 << 24) | (5 << 16) | 12, true).label).toBe('REV Robotics Motor Controller #12');
    expect(describeId(0x123, false).label).toMatch(/11-bit/);
    expect(describeId(0x123, false).fields).toBeNull();
  });
});
