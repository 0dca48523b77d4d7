/**
 * Before the e2e run: check the browser and the built dashboard, write the robot log,
 * start the backend on a free port and hand its URL to the tests through the
 * environment (Playwright passes global-setup's process.env to its workers).
 * CANWATCH_E2E_BASE_URL points the tests at a server that is already running instead.
 */
import { existsSync } from 'node:fs';
import path from 'node:path';
import { startBackend } from './helpers/backend';
import { writeLog } from './helpers/candump-log';
import { assertChromium } from './helpers/chromium';
import { ARTIFACTS_DIR, FRONTEND_DIR } from './helpers/paths';

export default async function globalSetup(): Promise<(() => Promise<void>) | undefined> {
  assertChromium();
  if (process.env.CANWATCH_E2E_BASE_URL) return undefined;
  if (!existsSync(path.join(FRONTEND_DIR, 'dist', 'index.html'))) {
    throw new Error('e2e: frontend/dist is missing: run `npm run build` (or scripts/setup-frontend.sh) first');
  }
  const logDir = path.join(ARTIFACTS_DIR, 'e2e');
  const log = writeLog(logDir);
  const backend = await startBackend({ log, logDir, recordDir: path.join(logDir, 'recordings') });
  process.env.CANWATCH_E2E_BASE_URL = backend.url;
  return () => backend.stop();
}
