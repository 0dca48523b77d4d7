/**
 * `dashboard` fixture: the base URL comes from global-setup at run time (after the
 * config was read), so tests open pages through this helper rather than baseURL.
 */
import { test as base, expect, type Page } from '@playwright/test';
import { mkdirSync } from 'node:fs';
import path from 'node:path';
import { ARTIFACTS_DIR } from './helpers/paths';

export interface Dashboard {
  url: string;
  open(tab?: 'alarms' | 'devices' | 'frames' | 'buses'): Promise<void>;
  screenshot(name: string): Promise<string>;
  horizontalOverflow(): Promise<{ scrollWidth: number; innerWidth: number }>;
}

export const test = base.extend<{ dashboard: Dashboard }>({
  dashboard: async ({ page }, use) => {
    const url = process.env.CANWATCH_E2E_BASE_URL;
    if (!url) throw new Error('e2e: CANWATCH_E2E_BASE_URL not set (global-setup did not run?)');
    await use(makeDashboard(page, url));
  },
});

function makeDashboard(page: Page, url: string): Dashboard {
  return {
    url,
    async open(tab = 'alarms') {
      await page.goto(`${url}/#${tab}`);
      // Connected and the first snapshot applied.
      await expect(page.getByTestId('connection-state')).toHaveAttribute('data-state', 'open');
    },
    async screenshot(name) {
      mkdirSync(ARTIFACTS_DIR, { recursive: true });
      const file = path.join(ARTIFACTS_DIR, `${name}.png`);
      await page.screenshot({ path: file });
      return file;
    },
    horizontalOverflow() {
      return page.evaluate(() => ({
        scrollWidth: document.scrollingElement!.scrollWidth,
        innerWidth: window.innerWidth,
      }));
    },
  };
}

export { expect };
