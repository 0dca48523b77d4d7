/** Device health chips from `GET /api/faults` (canwatch.monitor.health): a device's
 *  active faults and its sticky faults since power-up, in plain words. */

export interface FaultChip {
  words: string;
  severity: 'critical' | 'warning' | 'info';
  state: 'active' | 'sticky';
  meaning: string;
  check: string;
}

export interface DeviceHealth {
  key: string;
  label: string;
  firmware: string | null;
  resets: number;
  faults: FaultChip[];
}

export const FAULTS_URL = '/api/faults';

type Fetch = (url: string, init?: RequestInit) => Promise<Response>;

export async function loadDeviceHealth(fetchFn: Fetch = (u, i) => fetch(u, i)): Promise<DeviceHealth[]> {
  const response = await fetchFn(FAULTS_URL, { headers: { accept: 'application/json' } });
  if (!response.ok) throw new Error(`${response.status} ${response.statusText}`.trim());
  return (await response.json()) as DeviceHealth[];
}

export interface ChipGroups {
  active: FaultChip[];
  sticky: FaultChip[];
  firmware: string | null;
  resets: number;
}

const RANK: Record<string, number> = { critical: 0, warning: 1, info: 2 };

/** One device's chips, the loudest active ones first. */
export function chipsFor(list: readonly DeviceHealth[], key: string): ChipGroups {
  const found = list.find((d) => d.key === key);
  if (!found) return { active: [], sticky: [], firmware: null, resets: 0 };
  const active = found.faults
    .filter((c) => c.state === 'active')
    .sort((a, b) => (RANK[a.severity] ?? 3) - (RANK[b.severity] ?? 3));
  return {
    active,
    sticky: found.faults.filter((c) => c.state === 'sticky'),
    firmware: found.firmware,
    resets: found.resets,
  };
}

export function chipTone(c: FaultChip): 'crit' | 'warn' | 'info' | 'off' {
  if (c.state === 'sticky') return 'off';
  return c.severity === 'critical' ? 'crit' : c.severity === 'warning' ? 'warn' : 'info';
}
