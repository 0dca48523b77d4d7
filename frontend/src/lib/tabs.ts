/** The views; the URL hash keeps the tab so a reload (or a shared link) stays put. */
export const TABS = [
  { id: 'alarms', label: 'Alarms' },
  { id: 'devices', label: 'Devices' },
  { id: 'frames', label: 'Frames' },
  { id: 'buses', label: 'Buses' },
  { id: 'matches', label: 'Matches' },
] as const;

export type TabId = (typeof TABS)[number]['id'];

export const DEFAULT_TAB: TabId = 'alarms';

export function tabFromHash(hash: string): TabId {
  const id = hash.replace(/^#\/?/, '').split(/[/?]/)[0]?.toLowerCase() ?? '';
  return (TABS.find((t) => t.id === id)?.id ?? DEFAULT_TAB) as TabId;
}
