import { describe, expect, it } from 'vitest';
import { busHeadline, controllerState, driverStationCounters, healthDetail } from './bus-health';
import { bus, busHealth } from '../test/fixtures';

describe('bus health', () => {
  it('names every controller state in words, not colour alone', () => {
    const states = ['error-active', 'error-warning', 'error-passive', 'bus-off', 'stopped', 'unknown'] as const;
    const views = states.map((state) => controllerState(busHealth({ state })));
    expect(views.map((v) => [v.label, v.tone])).toEqual([
      ['OK', 'ok'],
      ['WARNING', 'warn'],
      ['ERROR PASSIVE', 'warn'],
      ['BUS OFF', 'crit'],
      ['STOPPED', 'warn'],
      ['UNKNOWN', 'off'],
    ]);
    expect(views.every((v) => v.hint.length > 0)).toBe(true);
  });

  it('a failed poll reads as unknown, with the reason', () => {
    const v = controllerState(busHealth({ status: 'error', state: 'unknown', error: "'ip' not found" }));
    expect(v).toEqual({ tone: 'off', label: 'UNKNOWN', hint: "OS counters unavailable: 'ip' not found" });
  });

  it('the headline is the worse of the frames and the controller', () => {
    expect(busHeadline(bus())).toEqual({ tone: 'ok', label: 'OK' });
    expect(busHeadline(bus({ health: busHealth({ state: 'bus-off' }) }))).toEqual({ tone: 'crit', label: 'BUS OFF' });
    expect(busHeadline(bus({ health: busHealth({ state: 'error-passive' }) })).label).toBe('ERROR PASSIVE');
    // error frames said bus off, the controller is back: frames win until they recover
    expect(busHeadline(bus({ state: 'bus_off', health: busHealth() })).label).toBe('BUS OFF');
    // a polled bus with no frame yet: the controller's word
    expect(busHeadline(bus({ state: 'unknown', health: busHealth() }))).toEqual({ tone: 'ok', label: 'OK' });
    // a failed poll does not hide what the frames say
    const failed = busHealth({ status: 'error', state: 'unknown', error: 'x' });
    expect(busHeadline(bus({ state: 'warning', health: failed })).label).toBe('WARNING');
    expect(busHeadline(bus({ health: failed })).label).toBe('OK');
  });

  it('the four Driver Station counters, with thresholds', () => {
    const h = busHealth({ driver_station: { bus_off: 3, tx_full: 11, receive: 97, transmit: 255 } });
    expect(driverStationCounters(h).map((c) => [c.label, c.value, c.tone])).toEqual([
      ['Bus Off', '3', 'warn'],
      ['TX Full', '11', 'warn'],
      ['Receive', '97', 'warn'],
      ['Transmit', '255', 'crit'],
    ]);
    const healthy = driverStationCounters(busHealth());
    expect(healthy.map((c) => c.tone)).toEqual(['ok', 'ok', 'ok', 'ok']);
    const unreadable = busHealth({ driver_station: { bus_off: 0, tx_full: 0, receive: null, transmit: null } });
    expect(driverStationCounters(unreadable).map((c) => c.value)).toEqual(['0', '0', '—', '—']);
    const never = driverStationCounters(busHealth({ driver_station: null }));
    expect(never.map((c) => [c.value, c.tone])).toEqual([
      ['—', 'off'],
      ['—', 'off'],
      ['—', 'off'],
      ['—', 'off'],
    ]);
  });

  it('details in one line', () => {
    expect(healthDetail(busHealth({ restarts: 2, rx_dropped: 7, rx_overruns: 1, bus_errors: 1234 }))).toBe(
      '2 restarts · 7 rx dropped · 1 overrun · 1,234 bus errors · restart-ms 100',
    );
    expect(healthDetail(busHealth({ restart_ms: 0, restarts: 1 }))).toContain('1 restart · ');
    expect(healthDetail(busHealth({ restart_ms: 0 }))).toContain('no auto restart (restart-ms 0)');
  });
});
