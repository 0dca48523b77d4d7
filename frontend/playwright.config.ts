/**
 * e2e against the real backend (`canwatch serve --replay`, started by
 * e2e/global-setup.ts) in Debian's chromium. One worker: one backend, and its replay
 * clock is shared by every test.
 */
import { defineConfig } from '@playwright/test';
import path from 'node:path';
import { CHROMIUM_ARGS, CHROMIUM_PATH } from './e2e/helpers/chromium';
import { ARTIFACTS_DIR } from './e2e/helpers/paths';

export default defineConfig({
  testDir: './e2e',
  testMatch: '**/*.spec.ts',
  globalSetup: './e2e/global-setup.ts',
  timeout: 60_000,
  expect: { timeout: 15_000 },
  fullyParallel: false,
  workers: 1,
  retries: 0,
  reporter: [['list']],
  outputDir: path.join(ARTIFACTS_DIR, 'playwright'),
  use: {
    browserName: 'chromium',
    headless: true,
    launchOptions: { executablePath: CHROMIUM_PATH, args: CHROMIUM_ARGS },
    viewport: { width: 1280, height: 800 },
    // The dashboard's own default; Playwright would otherwise emulate a light system theme.
    colorScheme: 'dark',
    trace: 'retain-on-failure',
    screenshot: 'only-on-failure',
  },
});
