/**
 * Lookups over the spec tables in the repo's shared/frc/ids.json: the same file the
 * backend reads (canwatch/spec.py), imported here at build time, never copied. Names
 * follow the backend's rules so both sides print the same thing: every value has a
 * name, unknown ones read "Reserved (N)".
 */
import ids from '../../../shared/frc/ids.json';

interface NamedValue {
  value: number;
  name: string;
  aliases?: string[];
}

interface TournamentType {
  value: number;
  name: string;
  short: string;
}

interface Broadcast {
  value: number;
  name: string;
  severity: string;
}

interface KnownId {
  arbitration_id: number;
  hex?: string;
  name: string;
  period_ms?: number;
}

function byValue<T extends { value: number }>(rows: readonly T[]): ReadonlyMap<number, T> {
  return new Map(rows.map((r) => [r.value, r]));
}

const deviceTypes = byValue<NamedValue>(ids.device_types);
const manufacturers = byValue<NamedValue>(ids.manufacturers);
const broadcasts = byValue<Broadcast>(ids.broadcasts);
const tournaments = byValue<TournamentType>(ids.tournament_types);
// Keyed by the decimal id; a backend test checks it agrees with the "hex" field.
const knownIds: ReadonlyMap<number, KnownId> = new Map(
  (ids.known_ids as KnownId[]).map((k) => [k.arbitration_id, k]),
);

export const SPEC_REVISION: string = ids.revision;

export function deviceTypeName(value: number): string {
  return deviceTypes.get(value & 0x1f)?.name ?? `Reserved (${value & 0x1f})`;
}

export function manufacturerName(value: number): string {
  return manufacturers.get(value & 0xff)?.name ?? `Reserved (${value & 0xff})`;
}

/** Global broadcast (device type 0, manufacturer 0, api class 0) name by api index. */
export function broadcastName(apiIndex: number): string {
  return broadcasts.get(apiIndex)?.name ?? `Reserved (${apiIndex})`;
}

export function tournamentName(value: number): string {
  return tournaments.get(value)?.name ?? `Reserved (${value})`;
}

/** "P" / "Q" / "E" from the shared table, "" for none, "T<raw>" for a reserved value. */
export function tournamentShort(value: number): string {
  const t = tournaments.get(value);
  return t ? t.short : `T${value}`;
}

export function knownIdName(arbitrationId: number): string | null {
  return knownIds.get(arbitrationId)?.name ?? null;
}

/** All issued manufacturers (for filter menus), in table order. */
export function manufacturerList(): ReadonlyArray<{ value: number; name: string }> {
  return ids.manufacturers.map((m) => ({ value: m.value, name: m.name }));
}
