// @vitest-environment node
/**
 * protocol.ts against the backend's JSON schema (canwatch.protocol, the source of
 * truth). The schema comes from $CANWATCH_PROTOCOL_SCHEMA (a JSON file) or from the
 * repo's virtualenv. When neither can produce it the test FAILS, saying why: a skipped
 * contract test is one that never catches a drift (run `make backend-setup`).
 */
import { execFileSync } from 'node:child_process';
import { existsSync, readFileSync } from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { describe, expect, it } from 'vitest';
import { FRONTEND_ONLY, PROTOCOL_FIELDS } from './protocol-fields';

interface SchemaDef {
  properties?: Record<string, unknown>;
}

type Schema = { $defs: Record<string, SchemaDef> };

function loadSchema(): Schema | string {
  const file = process.env.CANWATCH_PROTOCOL_SCHEMA;
  if (file) return JSON.parse(readFileSync(file, 'utf8')) as Schema;
  const repo = path.resolve(fileURLToPath(new URL('.', import.meta.url)), '../../..');
  const python = path.join(repo, '.venv', 'bin', 'python');
  if (!existsSync(python)) return `no backend at ${python}: run \`make backend-setup\` (or set CANWATCH_PROTOCOL_SCHEMA)`;
  try {
    const out = execFileSync(
      python,
      ['-c', 'import json; from canwatch.protocol import protocol_json_schema as s; print(json.dumps(s()))'],
      { cwd: repo, encoding: 'utf8', timeout: 60_000, stdio: ['ignore', 'pipe', 'pipe'] },
    );
    return JSON.parse(out) as Schema;
  } catch (err) {
    const e = err as { stderr?: string; message?: string };
    return `the backend could not produce its schema: ${(e.stderr || e.message || String(err)).trim().split('\n').slice(-3).join(' / ')}`;
  }
}

const loaded = loadSchema();

describe('protocol.ts matches the backend schema', () => {
  it('the backend produces its schema', () => {
    expect(typeof loaded === 'string' ? loaded : 'ok').toBe('ok');
  });
  for (const [name, fields] of Object.entries(PROTOCOL_FIELDS)) {
    it(name, () => {
      if (typeof loaded === 'string') throw new Error(loaded);
      const def = loaded.$defs[name];
      expect(def, `schema has no $defs.${name}`).toBeDefined();
      const backend = Object.keys(def!.properties ?? {}).sort();
      const ours = fields.filter((f) => !(FRONTEND_ONLY[name] ?? []).includes(f)).sort();
      expect(ours).toEqual(backend);
    });
  }
});
