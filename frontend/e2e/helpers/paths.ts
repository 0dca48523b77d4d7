import { fileURLToPath } from 'node:url';
import path from 'node:path';

/** frontend/ and the repo root, wherever the repo is cloned. */
export const FRONTEND_DIR = fileURLToPath(new URL('../..', import.meta.url));
export const REPO_ROOT = path.resolve(FRONTEND_DIR, '..');
/** Screenshots and logs of a run (git-ignored). */
export const ARTIFACTS_DIR = path.join(REPO_ROOT, 'test-artifacts');
