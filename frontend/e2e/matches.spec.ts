/**
 * The Matches view against the real backend replaying e2e-robot.log: Qual 42 replay 1,
 * whose motor controller #3 drops out DROPOUT_AT_S into the log, reads as one live match
 * with its verdict line naming the dropout (beside whatever else the log's buses say).
 */
import { DROPOUT_DEVICE } from './helpers/candump-log';
import { expect, test } from './fixtures';

test('the Matches view tells the match with its dropout', async ({ page, dashboard }) => {
  await page.goto(`${dashboard.url}/#matches`);
  await expect(page.getByTestId('connection-state')).toHaveAttribute('data-state', 'open');
  const match = page.getByTestId('match').first();
  await expect(match).toBeVisible({ timeout: 30_000 });
  const verdict = match.getByTestId('match-verdict');
  await expect(verdict).toContainText('Q42 replay 1', { timeout: 30_000 });
  await expect(verdict).toContainText(`#${DROPOUT_DEVICE}`, { timeout: 30_000 });
  await expect(verdict).toContainText('went silent');
});
