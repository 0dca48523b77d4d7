/**
 * Debian's chromium, never a downloaded browser build (`npx playwright install`
 * cannot work on these machines). The flags keep it off the network: the pit has no
 * internet and the tests must not try to reach it either.
 */
import { existsSync } from 'node:fs';

export const CHROMIUM_PATH = process.env.CANWATCH_CHROMIUM ?? '/usr/bin/chromium';

export const CHROMIUM_ARGS = [
  '--headless',
  '--no-sandbox',
  '--disable-gpu',
  '--disable-quic',
  '--no-first-run',
  '--disable-background-networking',
  '--disable-component-update',
  '--disable-sync',
];

export function assertChromium(): void {
  if (!existsSync(CHROMIUM_PATH)) {
    throw new Error(
      `e2e: no browser at ${CHROMIUM_PATH}. Install Debian's chromium ` +
        '(scripts/setup-frontend.sh does it as root: apt-get install -y chromium) ' +
        'or set CANWATCH_CHROMIUM to another Chromium binary.',
    );
  }
}
