/**
 * FRC 29-bit arbitration id fields (same layout as backend/canwatch/decode/can_id.py):
 *
 *     28    24 23          16 15        10 9      6 5        0
 *    +--------+--------------+------------+--------+----------+
 *    | type 5 | manufacturer | api class 6| index 4| device 6 |
 *    +--------+--------------+------------+--------+----------+
 *
 * Type 0 is not a device: with manufacturer 0 it is a global broadcast, with another
 * manufacturer that vendor's broadcast. Standard 11-bit ids are outside the scheme.
 */
import { broadcastName, deviceTypeName, knownIdName, manufacturerName } from './spec';

export type IdKind = 'device' | 'broadcast' | 'vendor_broadcast' | 'standard';

export interface FrcIdFields {
  device_type: number;
  manufacturer: number;
  api_id: number;
  api_class: number;
  api_index: number;
  device_number: number;
}

export interface IdDescription {
  kind: IdKind;
  fields: FrcIdFields | null;
  /** One short human label for tables: "REV Robotics Motor Controller #12". */
  label: string;
  device_type_name: string | null;
  manufacturer_name: string | null;
  /** Well-known ids from the shared table ("Universal heartbeat") or broadcast names. */
  known: string | null;
}

export function decodeId(id: number): FrcIdFields {
  const apiId = (id >>> 6) & 0x3ff;
  return {
    device_type: (id >>> 24) & 0x1f,
    manufacturer: (id >>> 16) & 0xff,
    api_id: apiId,
    api_class: apiId >> 4,
    api_index: apiId & 0xf,
    device_number: id & 0x3f,
  };
}

export function idKind(id: number, extended: boolean): IdKind {
  if (!extended) return 'standard';
  if ((id >>> 24) & 0x1f) return 'device';
  if ((id >>> 16) & 0xff) return 'vendor_broadcast';
  return 'broadcast';
}

const cache = new Map<number, IdDescription>();

/** Decoded, named id; memoized because the frames view asks for 600 ids 10x a second. */
export function describeId(id: number, extended: boolean): IdDescription {
  const cacheKey = extended ? id : -1 - id;
  const hit = cache.get(cacheKey);
  if (hit) return hit;
  const kind = idKind(id, extended);
  let d: IdDescription;
  if (kind === 'standard') {
    d = {
      kind,
      fields: null,
      label: 'standard 11-bit id (not FRC)',
      device_type_name: null,
      manufacturer_name: null,
      known: null,
    };
  } else {
    const f = decodeId(id);
    const typeName = deviceTypeName(f.device_type);
    const mfrName = manufacturerName(f.manufacturer);
    let known = knownIdName(id);
    let label: string;
    if (kind === 'broadcast') {
      const b = f.api_class === 0 ? broadcastName(f.api_index) : `Reserved (class ${f.api_class})`;
      known = known ?? `Broadcast: ${b}`;
      label = known;
    } else if (kind === 'vendor_broadcast') {
      label = `${mfrName} broadcast`;
    } else {
      label = known ?? `${mfrName} ${typeName} #${f.device_number}`;
    }
    d = { kind, fields: f, label, device_type_name: typeName, manufacturer_name: mfrName, known };
  }
  if (cache.size > 8192) cache.clear(); // bound memory if a bus spews random ids
  cache.set(cacheKey, d);
  return d;
}
