/**
 * Issue 16: the dashboard tells the truth at a glance. Against real `canwatch serve`
 * processes in Debian's chromium: the verdict and the bus chips (a bus without a
 * heartbeat named), the REPLAY badge, a controller warning that clears when the error
 * frames stop, a 1.5 s dropout that stays a problem, the server killed and restarted
 * (stale bar, greyed values, reconnect event, history kept), recordings started and
 * stopped from the dashboard, and the phone: one page scroll, a header under 120 px.
 * Waits are on what the page shows, with generous timeouts; screenshots go to
 * test-artifacts/.
 */
import { mkdirSync, writeFileSync } from 'node:fs';
import path from 'node:path';
import type { Page } from '@playwright/test';
import { startBackend, type Backend } from './helpers/backend';
import {
  BATTERY_V,
  BRIEF_DROPOUT_S,
  BRIEF_KEY,
  DROPOUT_KEY,
  SECOND_BUS,
  writeLog,
} from './helpers/candump-log';
import { ARTIFACTS_DIR } from './helpers/paths';
import { expect, test } from './fixtures';

const LOG_DIR = path.join(ARTIFACTS_DIR, 'e2e');
const SHOTS = ARTIFACTS_DIR;

async function shot(page: Page, name: string): Promise<void> {
  mkdirSync(SHOTS, { recursive: true });
  await page.screenshot({ path: path.join(SHOTS, `${name}.png`) });
}

async function openAt(page: Page, url: string, tab = 'alarms'): Promise<void> {
  await page.goto(`${url}/#${tab}`);
  await expect(page.getByTestId('connection-state')).toHaveAttribute('data-state', 'open');
}

/** Every element that scrolls on its own (a scroll box inside the page's scroll). */
function nestedScrollers(page: Page): Promise<string[]> {
  return page.evaluate(() => {
    const out: string[] = [];
    for (const el of document.querySelectorAll<HTMLElement>('body *')) {
      const s = getComputedStyle(el);
      const scrolls = (v: string) => v === 'auto' || v === 'scroll';
      if ((scrolls(s.overflowY) && el.scrollHeight > el.clientHeight + 1) || (scrolls(s.overflowX) && el.scrollWidth > el.clientWidth + 1)) {
        out.push(`${el.tagName.toLowerCase()}.${el.className} ${el.scrollWidth}x${el.scrollHeight} in ${el.clientWidth}x${el.clientHeight}`);
      }
    }
    return out;
  });
}

test.describe('desktop 1280x800', () => {
  test.use({ viewport: { width: 1280, height: 800 } });

  test('the verdict, the bus chips (a bus without heartbeat named) and the REPLAY badge', async ({ page, dashboard }) => {
    await dashboard.open('alarms');
    // the landing view: the permanent dropout makes it a problem, said in words
    await expect(page.getByTestId('verdict-headline')).toHaveText(/^\d+ PROBLEMS?$/, { timeout: 30_000 });
    await expect(page.getByTestId('verdict-worst')).toContainText('offline for');
    const verdictSize = await page.getByTestId('verdict-headline').evaluate((el) => parseFloat(getComputedStyle(el).fontSize));
    const modeSize = await page.getByTestId('match-mode').evaluate((el) => parseFloat(getComputedStyle(el).fontSize));
    expect(verdictSize, 'the verdict is the largest element').toBeGreaterThan(modeSize);
    const second = page.locator(`[data-testid="bus-chip"][data-bus="${SECOND_BUS}"]`);
    await expect(second).toContainText(SECOND_BUS);
    await expect(second).toContainText('no heartbeat');
    await expect(second).toContainText('2/2'); // its two sensors online
    await expect(page.locator('[data-testid="bus-chip"][data-bus="can_s0"]')).toContainText('can_s0');
    const badge = page.getByTestId('replay-badge');
    await expect(badge).toContainText('REPLAY');
    await expect(badge).toContainText('e2e-robot.log');
    await expect(page.getByTestId('replay-detail')).toHaveText(/^×1 · \d+:\d\d\.\d \/ 15:00\.0$/);
    await expect(page.getByTestId('heartbeat-note')).toHaveText('replay');
    await shot(page, 'desktop-verdict-replay');
  });

  test('error frames, then quiet: the bus controller is back to ok, with the reason', async ({ page, dashboard }) => {
    await dashboard.open('alarms');
    const events = page.getByTestId('event-item');
    await expect(events.filter({ hasText: `CAN controller on ${SECOND_BUS} error-warning` })).toHaveCount(1, { timeout: 30_000 });
    await expect(events.filter({ hasText: `CAN controller on ${SECOND_BUS} back to error-active (no error frames for 5 s)` })).toHaveCount(1, {
      timeout: 30_000,
    });
    await page.getByRole('tab', { name: /Buses/ }).click();
    const card = page.locator(`[data-testid="bus-card"][data-bus="${SECOND_BUS}"]`);
    await expect(card.getByTestId('bus-state')).toHaveText('OK');
    await expect(card.getByTestId('controller-label')).toHaveText('OK');
    await expect(card.getByTestId('controller-reason')).toHaveText('no error frames for 5 s');
    await expect(card.getByTestId('bus-no-heartbeat')).toBeVisible();
    await expect(page.locator(`[data-testid="bus-chip"][data-bus="${SECOND_BUS}"]`)).toHaveAttribute('data-tone', 'ok');
    // the chart came with the server's history and reads its newest second
    await expect(card.getByTestId('chart-latest-load')).toHaveText(/^\d+\.\d %$/);
    await expect(card.getByTestId('bus-chart').locator('canvas').first()).toBeVisible();
    await shot(page, 'desktop-buses-after-errors');
  });

  test('the device table reads names, states and the battery; the detail a frame id and bytes', async ({ page, dashboard }) => {
    await dashboard.open('devices');
    const dropped = page.locator(`[data-testid="device-row"][data-key="${DROPOUT_KEY}"]`);
    await expect(dropped.getByTestId('device-status')).toHaveText('OFFLINE', { timeout: 30_000 });
    await expect(dropped.getByTestId('device-problem')).toContainText('offline for');
    const pdh = page.locator('[data-testid="device-row"][data-key="can_s0/8/5/1"]');
    await expect(pdh.getByTestId('device-status')).toHaveText('online');
    await pdh.click();
    const detail = page.getByTestId('device-detail');
    await expect(detail).toContainText('12.297 V'); // the PDH's status 4, decoded with its unit
    // power: the PDH's total current (status 4 says 40 A) and its channels' currents
    await expect(detail.getByTestId('power-total')).toHaveText('Total current 40.0 A');
    await expect(detail.getByTestId('power-channel').first()).toContainText(/^0\s*\d+\.\d A/);
    // the match bar: battery now and its minimum this match (Q42, from the server)
    await expect(page.getByTestId('match-battery')).toHaveText(`batt ${BATTERY_V}, min ${BATTERY_V}`);
    await expect(detail.getByTestId('api-arbitration-id').first()).toHaveText('0x08051801');
    await expect(detail.getByTestId('api-payload').first()).toHaveText(/^([0-9A-F]{2}\s*){8}$/);
    // names are never cut, even with the detail open beside the table
    const cut = await page.getByTestId('device-name').evaluateAll((els) =>
      els.filter((e) => e.scrollWidth > e.clientWidth + 1 || e.scrollHeight > e.clientHeight + 1).map((e) => e.textContent),
    );
    expect(cut).toEqual([]);
    await shot(page, 'desktop-devices-detail');
  });

  test("a fresh page's load chart starts with the server's history", async ({ page, dashboard }) => {
    await dashboard.open('buses');
    const figure = page.locator(`[data-testid="bus-chart-figure"]`).first();
    // the first points the chart shows are the server's last minutes, not one delta's. The
    // first delta may be drawn before the history answers (one point), so wait for the
    // history; 8 s is less than live deltas alone need for 10 one-second windows.
    await expect
      .poll(async () => Number(await figure.getAttribute('data-points')), { timeout: 8_000 })
      .toBeGreaterThanOrEqual(10);
  });

  test('recordings: start and stop from the dashboard, then the list with downloads', async ({ page, dashboard }) => {
    await dashboard.open('alarms');
    await page.getByTestId('settings-menu').click();
    await page.getByTestId('recordings-open').click();
    const dialog = page.getByTestId('recordings-dialog');
    await expect(dialog.getByTestId('recording-current')).toHaveText('Not recording');
    await dialog.getByTestId('recording-start').click();
    await expect(dialog.getByTestId('recording-current')).toContainText('● Recording', { timeout: 15_000 });
    await expect(dialog.getByTestId('recording-current')).toContainText(/\d[\d,]* frames/);
    await expect(page.getByTestId('recording-badge')).toContainText('REC');
    await shot(page, 'desktop-recording');
    await dialog.getByTestId('recording-stop').click();
    await expect(dialog.getByTestId('recording-current')).toHaveText('Not recording', { timeout: 15_000 });
    const item = dialog.getByTestId('recording').first();
    await expect(item).toContainText(/^(canwatch_\d{8}_\d{6}|\d{4}-\d\d-\d\d_Q42_r1)(_\d+)?\.log \d/);
    await expect(item.getByRole('link', { name: '.log' })).toHaveAttribute('href', /\/api\/recordings\/.+\.log$/);
    await expect(item.getByRole('link', { name: 'WPILog' })).toHaveAttribute('href', /export\?to=wpilog$/);
  });
});

test.describe('a 1.5 s dropout stays a problem', () => {
  test.use({ viewport: { width: 1280, height: 800 } });
  let server: Backend;
  test.beforeAll(async () => {
    const log = writeLog(LOG_DIR, 'e2e-brief-dropout.log', { brief: true, durationS: 300 });
    server = await startBackend({ log, logDir: LOG_DIR, outName: 'backend-brief.log' });
  });
  test.afterAll(async () => server?.stop());

  test('Problems 1 and the amber row 10 s later; the banner amber "back after 1.5 s"', async ({ page }) => {
    await openAt(page, server.url, 'devices');
    const row = page.locator(`[data-testid="device-row"][data-key="${BRIEF_KEY}"]`);
    // back online, and the row still says what happened, 10 s and more after
    await expect
      .poll(
        async () => {
          const text = (await row.getByTestId('device-problem').textContent()) ?? '';
          // e.g. "1 outage, 1.5 s, 12 s ago": the outage and how long ago, on the log clock
          const m = /^1 outage, 1\.5 s, (\d+(?:\.\d)?) s ago$/.exec(text.trim());
          return m ? Number(m[1]) : -1;
        },
        { timeout: 60_000, intervals: [500] },
      )
      .toBeGreaterThanOrEqual(10);
    await expect(row.getByTestId('device-status')).toHaveText('online');
    await expect(row).toHaveAttribute('data-flagged', 'true');
    await expect(page.getByTestId('status-filter-problem')).toHaveText(/Problems\s+1$/);
    const banner = page.getByTestId('alarm-banner');
    await expect(banner).toHaveAttribute('data-active', 'false');
    await expect(banner).toContainText(`CLEARED:`);
    await expect(banner).toContainText(`back after ${BRIEF_DROPOUT_S.toFixed(1)} s`);
    await expect(page.getByTestId('verdict-headline')).toHaveText('1 PROBLEM');
    await shot(page, 'desktop-brief-dropout');
    // a page opened later still says so (from the server's event history)
    const later = await page.context().newPage();
    await openAt(later, server.url, 'devices');
    await expect(later.locator(`[data-testid="device-row"][data-key="${BRIEF_KEY}"]`)).toHaveAttribute('data-flagged', 'true');
    await later.close();
    // acknowledged: understood, gone
    await banner.getByTestId('alarm-ack').click();
    await expect(page.getByTestId('alarm-banner')).toHaveCount(0);
    await expect(page.getByTestId('verdict-headline')).toHaveText('CAN OK');
    await expect(row).toHaveAttribute('data-flagged', 'false');
  });
});

test.describe('a looped replay at speed', () => {
  test.use({ viewport: { width: 1280, height: 800 } });
  let server: Backend;
  test.beforeAll(async () => {
    // 10 s of log at x2: a pass every 5 s; motor #3 drops out 6 s into each pass
    const log = writeLog(LOG_DIR, 'e2e-loop.log', { durationS: 10 });
    server = await startBackend({ log, logDir: LOG_DIR, outName: 'backend-loop.log', speed: 2, extraArgs: ['--loop'] });
  });
  test.afterAll(async () => server?.stop());

  test('the REPLAY badge reads file, speed, position / length and the loop; event times are log positions', async ({ page }) => {
    await openAt(page, server.url, 'alarms');
    const badge = page.getByTestId('replay-badge');
    await expect(badge).toContainText('REPLAY');
    await expect(badge).toContainText('e2e-loop.log');
    const detail = page.getByTestId('replay-detail');
    // e.g. "×2 · 0:03.4 / 0:10.0 · loop 2": the pass number grows as the log starts again
    await expect
      .poll(
        async () => {
          const m = /^×2 · (\d+):(\d\d\.\d) \/ 0:(?:09\.9|10\.0) · loop (\d+)$/.exec(((await detail.textContent()) ?? '').trim());
          return m ? Number(m[3]) : -1;
        },
        { timeout: 40_000, intervals: [500] },
      )
      .toBeGreaterThanOrEqual(2);
    const position = /· (\d+):(\d\d\.\d) \//.exec((await detail.textContent()) ?? '');
    expect(position).not.toBeNull();
    expect(Number(position![1]) * 60 + Number(position![2])).toBeLessThanOrEqual(10);
    // the dropout of a later pass is listed at its position in the log and its loop,
    // never at a wall-clock time that the next pass would contradict
    const offline = page.getByTestId('event-item').filter({ hasText: 'offline' });
    await expect(offline.first()).toBeVisible({ timeout: 30_000 });
    const times = await page.locator('[data-testid="event-item"] .at').allTextContents();
    expect(times.length).toBeGreaterThan(0);
    for (const at of times) expect(at.trim(), 'an event time in a replay').toMatch(/^\d+:\d\d\.\d, loop \d+$/);
    await expect(page.getByTestId('heartbeat-note')).toHaveText('replay');
    await shot(page, 'desktop-replay-loop');
  });
});

test.describe('a server that needs its token', () => {
  test.use({ viewport: { width: 1280, height: 800 } });
  let server: Backend;
  test.beforeAll(async () => {
    const log = writeLog(LOG_DIR, 'e2e-token.log', { durationS: 120 });
    server = await startBackend({
      log,
      logDir: LOG_DIR,
      outName: 'backend-token.log',
      recordDir: path.join(LOG_DIR, 'recordings-token'),
      extraArgs: ['--token', 'pit-crew-42'],
    });
  });
  test.afterAll(async () => server?.stop());

  test('Start asks for the token, a wrong one is refused, the right one records', async ({ page }) => {
    await openAt(page, server.url, 'alarms');
    await page.getByTestId('settings-menu').click();
    await page.getByTestId('recordings-open').click();
    const dialog = page.getByTestId('recordings-dialog');
    await dialog.getByTestId('recording-start').click();
    await expect(dialog.getByTestId('recording-token')).toBeVisible();
    await dialog.getByTestId('recording-token').fill('wrong');
    await dialog.getByTestId('recording-token-submit').click();
    await expect(dialog.getByTestId('recording-error')).toHaveText('wrong token');
    await dialog.getByTestId('recording-token').fill('pit-crew-42');
    await dialog.getByTestId('recording-token-submit').click();
    await expect(dialog.getByTestId('recording-current')).toContainText('● Recording', { timeout: 15_000 });
    await shot(page, 'desktop-recording-token');
    await dialog.getByTestId('recording-stop').click(); // the token is kept for this tab
    await expect(dialog.getByTestId('recording-current')).toHaveText('Not recording', { timeout: 15_000 });
  });
});

test.describe('the server killed and restarted', () => {
  test.use({ viewport: { width: 1280, height: 800 } });
  let server: Backend;
  let log: string;
  test.beforeAll(async () => {
    log = writeLog(LOG_DIR, 'e2e-restart.log', { durationS: 300 });
    server = await startBackend({ log, logDir: LOG_DIR, outName: 'backend-restart.log' });
  });
  test.afterAll(async () => server?.stop());

  test('stale bar, greyed values, devices unknown; on restart an event and the history kept', async ({ page }) => {
    await openAt(page, server.url, 'alarms');
    const events = page.getByTestId('event-item');
    const messages = page.locator('[data-testid="event-item"] .msg');
    await expect(events.filter({ hasText: 'offline' }).first()).toBeVisible({ timeout: 30_000 });
    const before = await messages.allTextContents();
    expect(before.length).toBeGreaterThan(0);

    await server.kill();
    const bar = page.getByTestId('stale-bar');
    await expect(bar).toHaveText(/^Disconnected: showing data from \d\d:\d\d:\d\d \((\d+(\.\d)? s|\d+ ms) ago\)/, { timeout: 30_000 });
    await expect(page.getByTestId('verdict-headline')).toHaveText('NO LIVE DATA');
    await expect(page.locator('main')).toHaveAttribute('data-stale', 'true');
    const filter = await page.locator('main > [role="tabpanel"]').evaluate((el) => getComputedStyle(el).filter);
    expect(filter).toContain('grayscale');
    await expect(page.getByTestId('alarms-unknown')).toHaveCount(0); // alarms are listed, greyed
    await expect(page.getByTestId('match-mode')).toContainText('last known');
    await page.getByRole('tab', { name: /Devices/ }).click();
    await expect(page.getByTestId('device-status').first()).toHaveText('UNKNOWN');
    await expect(page.locator('[data-testid="device-row"][data-status="online"]')).toHaveCount(0);
    await shot(page, 'desktop-stale');

    server = await startBackend({ log, logDir: LOG_DIR, outName: 'backend-restart.log', port: server.port });
    await expect(page.getByTestId('stale-bar')).toHaveCount(0, { timeout: 30_000 });
    await page.getByRole('tab', { name: /Alarms/ }).click();
    const reconnect = events.filter({ hasText: 'Reconnected: the server restarted' });
    await expect(reconnect).toHaveCount(1, { timeout: 15_000 });
    const after = await messages.allTextContents();
    // the history a page held is kept: every earlier event is still listed
    for (const message of before) expect(after, `kept: ${message}`).toContain(message);
    expect(after.length).toBeGreaterThan(before.length);
    await expect(events.filter({ hasText: 'previous run' }).first()).toBeVisible();
    await expect(page.getByTestId('verdict-headline')).not.toHaveText('NO LIVE DATA');
    await shot(page, 'desktop-reconnected');
  });
});

test.describe('phone 390x844', () => {
  test.use({ viewport: { width: 390, height: 844 }, hasTouch: true, isMobile: true });

  for (const theme of ['dark', 'light'] as const) {
    test(`one page scroll, a header under 120 px (${theme})`, async ({ page, dashboard }) => {
      await page.emulateMedia({ colorScheme: theme });
      await page.addInitScript((t) => localStorage.setItem('canwatch.theme', t), theme);
      await dashboard.open('devices');
      await expect(page.locator(`[data-testid="device-row"][data-key="${DROPOUT_KEY}"]`)).toHaveAttribute('data-status', 'offline', {
        timeout: 30_000,
      });
      const header = await page.getByTestId('header').boundingBox();
      expect(header).not.toBeNull();
      mkdirSync(ARTIFACTS_DIR, { recursive: true });
      writeFileSync(path.join(ARTIFACTS_DIR, `phone-header-${theme}.json`), JSON.stringify({ height_px: header!.height }) + '\n');
      console.log(`phone header height (${theme}): ${header!.height} px`);
      expect(header!.height).toBeLessThan(120);
      // the compact header keeps the verdict, mode, match time and battery
      await expect(page.getByTestId('verdict-headline')).toBeInViewport();
      await expect(page.getByTestId('compact-mode')).toHaveText('TELEOP');
      await expect(page.getByTestId('compact-time')).toContainText(/\d:\d\d/);
      await expect(page.getByTestId('compact-battery')).toContainText(BATTERY_V);
      for (const tab of ['alarms', 'devices', 'frames', 'buses']) {
        await page.getByRole('tab', { name: new RegExp(tab, 'i') }).click();
        await expect(page.getByRole('tab', { name: new RegExp(tab, 'i') })).toHaveAttribute('aria-selected', 'true');
        await page.waitForTimeout(300); // the view's first rows
        expect(await nestedScrollers(page), `#${tab} has a scroll box inside the page`).toEqual([]);
        const { scrollWidth, innerWidth } = await dashboard.horizontalOverflow();
        expect(scrollWidth, `#${tab} scrolls sideways`).toBeLessThanOrEqual(innerWidth);
        await shot(page, `phone-${tab}-${theme}`);
      }
      // the device detail keeps the verdict bar in sight
      await page.getByRole('tab', { name: /Devices/ }).click();
      await page.locator(`[data-testid="device-row"][data-key="${DROPOUT_KEY}"]`).click();
      await expect(page.getByTestId('device-detail')).toBeVisible();
      await expect(page.getByTestId('verdict-headline')).toBeInViewport();
      await expect(page.getByTestId('detail-status')).toHaveText('OFFLINE');
      expect(await nestedScrollers(page)).toEqual([]);
      await shot(page, `phone-device-detail-${theme}`);
    });
  }

  test('the banner text wraps in full', async ({ page, dashboard }) => {
    await dashboard.open('alarms');
    const banner = page.getByTestId('alarm-banner');
    await expect(banner).toBeVisible({ timeout: 30_000 });
    const cut = await banner.locator('.text').evaluate((el) => el.scrollHeight > el.clientHeight + 1 || el.scrollWidth > el.clientWidth + 1);
    expect(cut).toBe(false);
    await expect(banner).toContainText('offline');
    await shot(page, 'phone-banner');
  });
});

test.describe('desktop themes', () => {
  test.use({ viewport: { width: 1280, height: 800 } });
  for (const theme of ['dark', 'light'] as const) {
    test(`every view (${theme})`, async ({ page, dashboard }) => {
      await page.addInitScript((t) => localStorage.setItem('canwatch.theme', t), theme);
      await dashboard.open('alarms');
      await expect(page.locator('html')).toHaveAttribute('data-theme', theme);
      for (const tab of ['alarms', 'devices', 'frames', 'buses']) {
        await page.getByRole('tab', { name: new RegExp(tab, 'i') }).click();
        await page.waitForTimeout(800);
        await shot(page, `desktop-${tab}-${theme}`);
      }
    });
  }
});
