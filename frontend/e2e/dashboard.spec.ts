/**
 * The pit crew's questions, asked of the real backend (screenshots of every view, both
 * sizes and themes: truth.spec.ts) replaying e2e-robot.log
 * (helpers/candump-log.ts): Qual 42 replay 1 in teleop; REV motor controllers #1..#4
 * and a PDH on can_s0; motor controller #3 drops out DROPOUT_AT_S into the log.
 */
import { DROPOUT_KEY, MOTORS } from './helpers/candump-log';
import { expect, test } from './fixtures';

const TABS = ['alarms', 'devices', 'frames', 'buses'] as const;

test.describe('desktop 1280x800', () => {
  test.use({ viewport: { width: 1280, height: 800 } });

  test('the match bar shows the robot mode and the match', async ({ page, dashboard }) => {
    await dashboard.open();
    await expect(page.getByTestId('match-mode')).toHaveText('TELEOP');
    await expect(page.getByTestId('match-number')).toHaveText('Qual 42 r1');
    await expect(page.getByTestId('heartbeat-lamp')).toHaveAttribute('data-tone', 'ok');
    await expect(page.getByTestId('alliance')).toContainText('RED');
  });

  test('the device table lists the devices', async ({ page, dashboard }) => {
    await dashboard.open('devices');
    const rows = page.getByTestId('device-row');
    await expect(rows.first()).toBeVisible();
    for (const n of MOTORS) {
      await expect(page.locator(`[data-testid="device-row"][data-key="can_s0/2/5/${n}"]`)).toBeVisible();
    }
    await expect(page.locator('[data-testid="device-row"][data-key="can_s0/8/5/1"]')).toBeVisible();
    // sorting by clicking a header keeps every row
    const before = await rows.count();
    await page.getByTestId('sort-device_number').first().click();
    await expect(rows).toHaveCount(before);
  });

  test('a device dropout raises an alarm and the critical banner', async ({ page, dashboard }) => {
    await dashboard.open('alarms');
    const item = page.locator(`[data-testid="alarm-item"][data-key*="${DROPOUT_KEY}"]`);
    await expect(item).toBeVisible({ timeout: 30_000 });
    await expect(item).toHaveAttribute('data-severity', 'critical');
    await expect(page.getByTestId('alarm-banner')).toBeVisible();
    await expect(page.getByRole('alert')).toContainText('CRITICAL');
    await expect(page.getByTestId('tab-badge-alarms')).toBeVisible();
    // the device table agrees
    await page.getByRole('tab', { name: /Devices/ }).click();
    await expect(page.locator(`[data-testid="device-row"][data-key="${DROPOUT_KEY}"]`)).toHaveAttribute(
      'data-status',
      'offline',
    );
    await page.getByTestId('alarm-ack').click();
    await expect(page.getByTestId('alarm-banner')).toHaveCount(0);
  });

  test('the frames view shows live ids after subscribing, with their id and bytes', async ({ page, dashboard }) => {
    await dashboard.open('frames');
    const heartbeat = page.locator('[data-testid="frames-row"][data-id="16848960"]'); // 0x01011840
    await expect(heartbeat).toBeVisible();
    await expect(heartbeat.locator('.c-id')).toHaveText('0x01011840');
    await expect(heartbeat.locator('.c-data')).toHaveText(/^([0-9A-F]{2}){8}$/);
    const pdh = page.locator(`[data-testid="frames-row"][data-id="${0x08051901}"]`); // PDH status 4
    await expect(pdh.locator('.c-data')).toHaveText('2616000014000000');
  });

  test('the buses view draws the load chart', async ({ page, dashboard }) => {
    await dashboard.open('buses');
    await expect(page.getByTestId('bus-chart').first()).toBeVisible();
    await expect(page.getByTestId('bus-chart').locator('canvas').first()).toBeVisible();
  });

  test('light theme: toggle, remembered after a reload', async ({ page, dashboard }) => {
    await dashboard.open('alarms');
    await expect(page.locator('html')).toHaveAttribute('data-theme', 'dark');
    await page.getByTestId('theme-toggle').click();
    await expect(page.locator('html')).toHaveAttribute('data-theme', 'light');
    await page.reload();
    await expect(page.locator('html')).toHaveAttribute('data-theme', 'light');
    await dashboard.screenshot('desktop-alarms-light');
  });

  test('the URL hash keeps the tab', async ({ page, dashboard }) => {
    await dashboard.open('buses');
    await expect(page.getByRole('tab', { name: /Buses/ })).toHaveAttribute('aria-selected', 'true');
    await page.getByRole('tab', { name: /Devices/ }).click();
    await page.reload();
    await expect(page.getByRole('tab', { name: /Devices/ })).toHaveAttribute('aria-selected', 'true');
  });
});

test.describe('phone 390x844', () => {
  test.use({ viewport: { width: 390, height: 844 }, hasTouch: true, isMobile: true });

  test('no horizontal page scrolling on any tab', async ({ page, dashboard }) => {
    await dashboard.open('alarms');
    for (const tab of TABS) {
      await page.getByRole('tab', { name: new RegExp(tab, 'i') }).click();
      await page.waitForTimeout(800);
      const { scrollWidth, innerWidth } = await dashboard.horizontalOverflow();
      expect(scrollWidth, `#${tab} scrolls sideways`).toBeLessThanOrEqual(innerWidth);
    }
  });

  test('the compact header is readable on a phone', async ({ page, dashboard }) => {
    await dashboard.open();
    await expect(page.getByTestId('verdict-headline')).toBeInViewport();
    await expect(page.getByTestId('compact-mode')).toHaveText('TELEOP');
    await expect(page.getByTestId('compact-time')).toBeInViewport();
    await expect(page.getByTestId('match-number')).toHaveText('Qual 42 r1');
    await expect(page.getByTestId('heartbeat-lamp')).toBeInViewport();
  });

});
