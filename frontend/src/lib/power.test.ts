import { describe, expect, it } from 'vitest';
import { batteryVoltage } from './battery';
import { batteryLine, powerView } from './power';
import { api, device } from '../test/fixtures';

const pdh = (signals: Record<string, number | boolean>, units: Record<string, string> = {}) =>
  device({
    device_type: 8,
    device_number: 1,
    model: 'PDH',
    apis: [
      api({
        api_id: 0x61,
        signals,
        units: { ...Object.fromEntries(Object.keys(signals).filter((k) => k.endsWith('current')).map((k) => [k, 'A'])), ...units },
      }),
    ],
  });

describe('batteryLine', () => {
  it('reads now and the minimum this match', () => {
    const now = batteryVoltage([pdh({ voltage: 12.34 }, { voltage: 'V' })]);
    expect(batteryLine(now, 10.91)).toMatchObject({ text: '12.3 V, min 10.9 V', tone: 'ok' });
  });
  it('takes the worse tone: a brownout earlier this match stays red', () => {
    const now = batteryVoltage([pdh({ voltage: 12.1 }, { voltage: 'V' })]);
    expect(batteryLine(now, 6.5)).toMatchObject({ text: '12.1 V, min 6.5 V', tone: 'crit' });
  });
  it('claims no minimum outside a match, nothing without a reading', () => {
    const now = batteryVoltage([pdh({ voltage: 12.5 }, { voltage: 'V' })]);
    expect(batteryLine(now, null).text).toBe('12.5 V');
    expect(batteryLine(null, undefined)).toMatchObject({ text: '—', tone: 'off' });
    expect(batteryLine(null, 11.0).text).toBe('min 11.0 V');
  });
});

describe('powerView', () => {
  it('lists total and per-channel currents with the roster names of the channels', () => {
    const pd = pdh({ channel_0_current: 1.25, channel_1_current: 40, channel_2_current: 0, total_current: 41.3, channel_1_breaker_fault: true });
    const devices = [
      pd,
      device({ device_number: 3, name: 'FL drive', pdh_channel: 1 }),
      device({ device_number: 4, name: 'FL steer', pdh_channel: 1 }),
      device({ device_number: 5, pdh_channel: 0 }), // in the roster without a name: its label
      device({ device_number: 6, name: 'Intake' }), // no channel given
      device({ device_number: 7, name: 'Climber', pdh_channel: 23, status: 'missing', apis: [] }),
    ];
    const view = powerView(pd, devices);
    expect(view?.totalText).toBe('41.3 A');
    expect(view?.channels.map((c) => [c.channel, c.text, c.powers, c.breakerFault])).toEqual([
      [0, '1.3 A', ['SPARK MAX #5'], false],
      [1, '40.0 A', ['FL drive', 'FL steer'], true],
      [2, '0.0 A', [], false],
      [23, '—', ['Climber'], false], // named in the roster, never reported: still listed
    ]);
  });
  it('is null for a device that is not a power distribution', () => {
    expect(powerView(device(), [])).toBeNull();
  });
  it('says nothing it does not know', () => {
    expect(powerView(pdh({}), [])).toEqual({ totalAmps: null, totalText: '—', channels: [] });
  });
});
