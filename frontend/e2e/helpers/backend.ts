/**
 * Starts the real backend as a subprocess for the e2e run:
 *   canwatch serve --replay <log> --speed 1 --port <free port> --host 127.0.0.1
 * and waits until GET /api/health answers. Output goes to a log file beside the
 * screenshots, so a failing run shows what the server said.
 */
import { spawn, type ChildProcess } from 'node:child_process';
import { createWriteStream, existsSync, mkdirSync } from 'node:fs';
import net from 'node:net';
import path from 'node:path';
import { REPO_ROOT } from './paths';

export interface Backend {
  url: string;
  port: number;
  process: ChildProcess;
  stop(): Promise<void>;
  /** kill -9: the server vanishes as a crash or a pulled cable would have it. */
  kill(): Promise<void>;
}

/** The backend's console script in the repo's virtualenv (override: CANWATCH_BIN). */
export function backendBinary(): string {
  return process.env.CANWATCH_BIN ?? path.join(REPO_ROOT, '.venv', 'bin', 'canwatch');
}

/** A free TCP port on 127.0.0.1 (bind to 0, read it back, release it). */
export function freePort(): Promise<number> {
  return new Promise((resolve, reject) => {
    const srv = net.createServer();
    srv.unref();
    srv.on('error', reject);
    srv.listen(0, '127.0.0.1', () => {
      const addr = srv.address();
      const port = typeof addr === 'object' && addr ? addr.port : 0;
      srv.close(() => (port ? resolve(port) : reject(new Error('no free port'))));
    });
  });
}

export async function waitForHealth(url: string, timeoutMs: number, alive: () => boolean): Promise<void> {
  const deadline = Date.now() + timeoutMs;
  let lastError = '';
  while (Date.now() < deadline) {
    if (!alive()) throw new Error('e2e: the backend exited before /api/health answered');
    try {
      const res = await fetch(`${url}/api/health`, { signal: AbortSignal.timeout(1000) });
      if (res.ok) return;
      lastError = `HTTP ${res.status}`;
    } catch (err) {
      lastError = err instanceof Error ? err.message : String(err);
    }
    await new Promise((r) => setTimeout(r, 200));
  }
  throw new Error(`e2e: ${url}/api/health did not answer within ${timeoutMs} ms (${lastError})`);
}

export interface BackendOptions {
  log: string;
  logDir: string;
  speed?: number;
  /** A given port (a restarted server comes back where the page expects it). */
  port?: number;
  /** Name of the server's output file in logDir. */
  outName?: string;
  /** Recordings folder (`--record-dir`). */
  recordDir?: string;
  extraArgs?: string[];
}

export async function startBackend(opts: BackendOptions): Promise<Backend> {
  const bin = backendBinary();
  if (!existsSync(bin)) {
    throw new Error(`e2e: backend not found at ${bin}. Run \`make setup\` in the repo root (or set CANWATCH_BIN).`);
  }
  const port = opts.port ?? (await freePort());
  const args = ['serve', '--replay', opts.log, '--speed', String(opts.speed ?? 1), '--port', String(port), '--host', '127.0.0.1'];
  if (opts.recordDir) args.push('--record-dir', opts.recordDir);
  args.push(...(opts.extraArgs ?? []));
  mkdirSync(opts.logDir, { recursive: true });
  const out = createWriteStream(path.join(opts.logDir, opts.outName ?? 'backend.log'), { flags: 'a' });
  out.write(`$ ${bin} ${args.join(' ')}\n`);
  const child = spawn(bin, args, { cwd: REPO_ROOT, stdio: ['ignore', 'pipe', 'pipe'], env: { ...process.env } });
  child.stdout?.pipe(out, { end: false });
  child.stderr?.pipe(out, { end: false });
  let exited = false;
  child.on('exit', () => (exited = true));

  const url = `http://127.0.0.1:${port}`;
  const stop = async () => {
    if (exited) return;
    child.kill('SIGTERM');
    await new Promise<void>((resolve) => {
      const force = setTimeout(() => {
        if (!exited) child.kill('SIGKILL');
        resolve();
      }, 5000);
      child.on('exit', () => {
        clearTimeout(force);
        resolve();
      });
    });
    out.end();
  };
  try {
    await waitForHealth(url, 30_000, () => !exited);
  } catch (err) {
    await stop();
    throw err;
  }
  const kill = async () => {
    if (exited) return;
    child.kill('SIGKILL');
    await new Promise<void>((resolve) => (exited ? resolve() : child.on('exit', () => resolve())));
    out.end();
  };
  return { url, port, process: child, stop, kill };
}
