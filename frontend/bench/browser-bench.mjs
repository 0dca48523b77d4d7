// @ts-check
/**
 * Browser benchmark (issue 7, item 4): the dashboard served by a running canwatch,
 * in Debian's Chromium, measured through the Chrome DevTools Protocol.
 *
 *   node bench/browser-bench.mjs --url http://127.0.0.1:PORT --duration 30 \
 *     --phases devices:0.5,devices-scroll:0.2,frames:0.2,buses:0.1 --out result.json
 *
 * bench/browser_bench.py makes the robot log, starts `canwatch serve --replay` and runs
 * this; run by hand, point --url at any server. Plain ESM JavaScript (type-checked by
 * `npx tsc -p bench`) so Node 20 runs it without a TypeScript loader.
 *
 * Method, per phase (startup = navigation until the first snapshot is drawn, then the
 * timed phases, each switching to its view with a real click):
 * - a Chrome trace (Tracing domain, devtools.timeline categories, the ones DevTools'
 *   Performance panel records). On the renderer main thread of the page
 *   (CrRendererMain of the process that hosts our URL) the top-level `RunTask` events
 *   are the tasks; one over 50 ms is a long task. Busy share = the union of those tasks
 *   within the phase window (performance.mark bench-start/bench-end, in the trace's
 *   clock) over the window's length. Frames drawn = the renderer compositor's
 *   `DrawFrame` events per second: frames with something new on screen (a static
 *   screen draws none), so it follows the updates, while the rAF rate below shows
 *   whether the main thread could have drawn at 60 Hz.
 *   Trace durations are wall time, so on a busy shared machine a descheduled main
 *   thread counts as busy; the tasks' thread time (tdur) gives `busy_cpu_share` and
 *   `long_task_cpu_ms`, and over all tasks `longest_task_cpu_ms` / `long_tasks_by_cpu`
 *   (thread time over 50 ms): the figures that do not depend on what else runs.
 * - `Performance.getMetrics` TaskDuration delta over its Timestamp delta: Chrome's own
 *   main-thread busy figure, a cross-check that needs no trace parsing.
 * - in the page (an init script): requestAnimationFrame callbacks (fps and the longest
 *   gap between two frames), a PerformanceObserver for 'longtask' entries, and the
 *   WebSocket messages received (proof that the load reached the page).
 * - `--trace-dir DIR`: each phase's trace saved as DIR/PHASE.json, the profile as
 *   DIR/PHASE.cpuprofile (DevTools' Performance panel loads both).
 * - `--profile PHASE`: also a V8 CPU profile (Profiler domain, 200 us sampling) of that
 *   phase; the top functions by self time go to the JSON's `top_functions`, and for
 *   the phase's three longest tasks their functions by inclusive time
 *   (`longest_tasks_profiled`).
 * Headless: no display; frames are paced by Chromium's internal 60 Hz begin-frame
 * source with software compositing (--disable-gpu).
 */
import { chromium } from '@playwright/test';
import { mkdirSync, writeFileSync } from 'node:fs';
import path from 'node:path';

/** Debian's chromium, never a downloaded build (same flags as e2e/helpers/chromium.ts). */
const CHROMIUM_PATH = process.env.CANWATCH_CHROMIUM ?? '/usr/bin/chromium';
const CHROMIUM_ARGS = [
  '--headless',
  '--no-sandbox',
  '--disable-gpu',
  '--disable-quic',
  '--no-first-run',
  '--disable-background-networking',
  '--disable-component-update',
  '--disable-sync',
];
const VIEWPORT = { width: 1280, height: 800 };
const LONG_TASK_MS = 50;
const TRACE_CATEGORIES = [
  'devtools.timeline',
  'disabled-by-default-devtools.timeline',
  'disabled-by-default-devtools.timeline.frame',
  'toplevel',
  'blink.user_timing',
];

/**
 * @typedef {{ name: string; ph: string; ts: number; dur?: number; tdur?: number; pid: number; tid: number;
 *   cat?: string; args?: Record<string, any> }} TraceEvent
 * @typedef {{ count: number; longest: number; durations: number[] }} LongTasks
 * @typedef {{
 *   name: string; duration_s: number; tasks: number; long_tasks: number;
 *   longest_task_ms: number; longest_task_cpu_ms: number; long_tasks_by_cpu: number; long_task_ms: number[]; long_task_cpu_ms: Array<number | null>; long_task_breakdown: Array<Record<string, number>>;
 *   busy_ms: number; busy_share: number; busy_share_metrics: number; cpu_ms: number; busy_cpu_share: number;
 *   fps_raf: number; raf_frames: number; max_frame_gap_ms: number; fps_drawn: number | null;
 *   observer_long_tasks: number; observer_longest_ms: number;
 *   ws_messages: number; ws_messages_per_s: number; ws_bytes_per_s: number;
 *   scroll?: { wheel_events: number; max_scroll_top: number; scrolled_px: number };
 *   longest_tasks_profiled?: Array<{task_ms: number; functions: Array<{function: string; url: string; line: number; total_ms: number}>}>
 * }} PhaseResult
 */

/** @param {string[]} argv */
function parseArgs(argv) {
  /** @type {Record<string, string>} */
  const out = {};
  for (let i = 0; i < argv.length; i++) {
    const a = argv[i] ?? '';
    if (!a.startsWith('--')) throw new Error(`unexpected argument ${a}`);
    out[a.slice(2)] = argv[i + 1] ?? '';
    i++;
  }
  const url = out.url;
  if (!url) throw new Error('--url is required');
  const phases = (out.phases ?? 'devices:0.5,devices-scroll:0.2,frames:0.2,buses:0.1')
    .split(',')
    .map((p) => {
      const [name, share] = p.split(':');
      return { name: name ?? '', share: Number(share) };
    });
  return {
    url,
    duration: Number(out.duration ?? '30'),
    phases,
    out: out.out ?? '',
    expectDevices: Number(out['expect-devices'] ?? '0'),
    profile: out.profile ?? '',
    traceDir: out['trace-dir'] ?? '',
    raf: out.raf !== '0',
  };
}

/** @param {number} ms */
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

/**
 * Installed before the app's own scripts: rAF counter, longtask observer, WS counter.
 * The rAF loop makes Chromium run a (cheap) main-thread frame every vsync; `--raf 0`
 * leaves it out, to see what it costs (fps is then not measured).
 * @param {boolean} countFrames
 */
function pageProbe(countFrames) {
  /** @type {any} */
  const w = window;
  const b = (w.__bench = { raf: 0, rafLast: 0, maxGap: 0, long: /** @type {number[]} */ ([]), ws: 0, wsBytes: 0 });
  /** @param {number} ts */
  const loop = (ts) => {
    if (b.rafLast) b.maxGap = Math.max(b.maxGap, ts - b.rafLast);
    b.rafLast = ts;
    b.raf++;
    requestAnimationFrame(loop);
  };
  if (countFrames) requestAnimationFrame(loop);
  try {
    new PerformanceObserver((list) => {
      for (const e of list.getEntries()) b.long.push(e.duration);
    }).observe({ type: 'longtask', buffered: true });
  } catch {
    /* no longtask support: the trace still counts them */
  }
  const Native = w.WebSocket;
  w.WebSocket = class extends Native {
    /** @param {any[]} args */
    constructor(...args) {
      super(...args);
      this.addEventListener('message', (/** @type {MessageEvent} */ e) => {
        b.ws++;
        b.wsBytes += typeof e.data === 'string' ? e.data.length : (e.data?.byteLength ?? 0);
      });
    }
  };
}

/**
 * @param {import('@playwright/test').CDPSession} cdp
 * @returns {Promise<Record<string, number>>}
 */
async function metrics(cdp) {
  const { metrics: list } = await cdp.send('Performance.getMetrics');
  return Object.fromEntries(list.map((m) => [m.name, m.value]));
}

/** @param {import('@playwright/test').CDPSession} cdp */
async function startTrace(cdp) {
  await cdp.send('Tracing.start', {
    transferMode: 'ReturnAsStream',
    traceConfig: { recordMode: 'recordAsMuchAsPossible', includedCategories: TRACE_CATEGORIES },
  });
}

/**
 * @param {import('@playwright/test').CDPSession} cdp
 * @returns {Promise<TraceEvent[]>}
 */
async function endTrace(cdp) {
  /** @type {Promise<any>} */
  const complete = new Promise((resolve) => cdp.once('Tracing.tracingComplete', resolve));
  await cdp.send('Tracing.end');
  const { stream } = await complete;
  const chunks = [];
  for (;;) {
    const r = await cdp.send('IO.read', { handle: stream, size: 4 << 20 });
    chunks.push(r.base64Encoded ? Buffer.from(r.data, 'base64').toString('utf8') : r.data);
    if (r.eof) break;
  }
  await cdp.send('IO.close', { handle: stream });
  const parsed = JSON.parse(chunks.join(''));
  return Array.isArray(parsed) ? parsed : parsed.traceEvents;
}

/**
 * The page's renderer main thread: CrRendererMain in the process whose frame has our
 * URL (TracingStartedInBrowser lists frames and their processes), else the busiest.
 * @param {TraceEvent[]} events
 * @param {string} url
 */
function mainThread(events, url) {
  /** @type {Map<string, string>} */
  const names = new Map();
  for (const e of events) {
    if (e.ph === 'M' && e.name === 'thread_name') names.set(`${e.pid}:${e.tid}`, e.args?.name ?? '');
  }
  const mains = [...names].filter(([, n]) => n === 'CrRendererMain').map(([k]) => k);
  /** @type {Set<number>} */
  const ourPids = new Set();
  for (const e of events) {
    if (e.name === 'TracingStartedInBrowser') {
      for (const f of e.args?.data?.frames ?? []) {
        if (typeof f.url === 'string' && f.url.startsWith(url) && f.processId) ourPids.add(f.processId);
      }
    }
  }
  const ours = mains.filter((k) => ourPids.has(Number(k.split(':')[0])));
  if (ours.length === 1) return ours[0];
  /** @type {Map<string, number>} */
  const busy = new Map();
  for (const e of events) {
    if (e.ph === 'X' && (e.name === 'RunTask' || e.name === 'ThreadControllerImpl::RunTask')) {
      const k = `${e.pid}:${e.tid}`;
      busy.set(k, (busy.get(k) ?? 0) + (e.dur ?? 0));
    }
  }
  const candidates = ours.length > 0 ? ours : mains;
  return candidates.sort((a, b) => (busy.get(b) ?? 0) - (busy.get(a) ?? 0))[0];
}

/**
 * Tasks, long tasks, busy share and frames drawn of one phase's trace.
 * @param {TraceEvent[]} events
 * @param {string} url
 */
function analyseTrace(events, url) {
  const thread = mainThread(events, url);
  if (!thread) throw new Error('trace: no CrRendererMain thread');
  const [pid, tid] = thread.split(':').map(Number);
  const onMain = events.filter((e) => e.pid === pid && e.tid === tid);
  const mark = (/** @type {string} */ name) => events.find((e) => e.name === name && e.cat?.includes('user_timing'))?.ts;
  const timedEvents = onMain.filter((e) => e.ph === 'X');
  const start = mark('bench-start') ?? Math.min(...timedEvents.map((e) => e.ts));
  const end = mark('bench-end') ?? Math.max(...timedEvents.map((e) => e.ts + (e.dur ?? 0)));
  // DevTools' own task event; the toplevel category's twin when it is absent.
  let taskName = 'RunTask';
  if (!onMain.some((e) => e.ph === 'X' && e.name === taskName)) taskName = 'ThreadControllerImpl::RunTask';
  const all = onMain.filter((e) => e.ph === 'X' && e.name === taskName).sort((a, b) => a.ts - b.ts);
  /** @type {TraceEvent[]} */
  const top = [];
  let until = -Infinity;
  for (const e of all) {
    if (e.ts >= until) {
      top.push(e); // not nested inside the previous top-level task
      until = e.ts + (e.dur ?? 0);
    }
  }
  let busyUs = 0;
  let cpuUs = 0;
  let maxCpu = 0;
  let maxWall = 0;
  let longByCpu = 0;
  const long = [];
  let tasks = 0;
  for (const e of top) {
    const a = Math.max(e.ts, start);
    const b = Math.min(e.ts + (e.dur ?? 0), end);
    if (b <= a) continue;
    tasks++;
    busyUs += b - a;
    // thread time, pro rata for a task cut by the window's edge
    cpuUs += (e.tdur ?? e.dur ?? 0) * ((b - a) / Math.max(e.dur ?? 0, 1));
    if ((e.dur ?? 0) / 1000 > LONG_TASK_MS) long.push(e);
    maxWall = Math.max(maxWall, (e.dur ?? 0) / 1000);
    const cpu = (e.tdur ?? e.dur ?? 0) / 1000;
    maxCpu = Math.max(maxCpu, cpu);
    if (cpu > LONG_TASK_MS) longByCpu++;
  }
  // What a long task spent its time on: complete events inside it, by name (nested ones
  // overlap their parents, so these are inclusive times, for pointing at a culprit).
  const breakdown = long.map((t) => {
    /** @type {Record<string, number>} */
    const by = {};
    for (const e of onMain) {
      if (e === t || e.ph !== 'X' || e.ts < t.ts || e.ts + (e.dur ?? 0) > t.ts + (t.dur ?? 0)) continue;
      if (e.name === 'RunTask' || e.name === 'ThreadControllerImpl::RunTask') continue;
      const key = e.name === 'FunctionCall' ? `FunctionCall ${e.args?.data?.functionName || e.args?.data?.url || ''}`.trim() : e.name;
      by[key] = (by[key] ?? 0) + (e.dur ?? 0) / 1000;
    }
    return Object.fromEntries(
      Object.entries(by)
        .sort((x, y) => y[1] - x[1])
        .slice(0, 8)
        .map(([k, v]) => [k, Math.round(v * 10) / 10]),
    );
  });
  const drawn = events.filter((e) => e.pid === pid && e.name === 'DrawFrame' && e.ts >= start && e.ts <= end);
  const windowS = (end - start) / 1e6;
  return {
    windowS,
    tasks,
    busyMs: busyUs / 1000,
    cpuMs: cpuUs / 1000,
    maxCpu,
    maxWall,
    longByCpu,
    long: long.map((e) => (e.dur ?? 0) / 1000),
    // the three longest tasks, long or not: where a profile looks for culprits
    longestWindows: top
      .filter((e) => e.ts >= start && e.ts <= end)
      .sort((a, b) => (b.dur ?? 0) - (a.dur ?? 0))
      .slice(0, 3)
      .map((e) => [e.ts, e.ts + (e.dur ?? 0), (e.dur ?? 0) / 1000]),
    // thread time of each long task (tdur): far below its wall time means the thread
    // was descheduled (a busy shared machine), not that the page worked that long
    longCpu: long.map((e) => (e.tdur === undefined ? null : e.tdur / 1000)),
    breakdown,
    fpsDrawn: drawn.length > 0 ? drawn.length / windowS : null,
  };
}

/**
 * V8 CPU profile -> top functions by self time.
 * @param {any} profile
 */
function topFunctions(profile, n = 15) {
  /** @type {Map<number, any>} */
  const nodes = new Map(profile.nodes.map((/** @type {any} */ nd) => [nd.id, nd]));
  /** @type {Map<string, {function: string; url: string; line: number; self_ms: number}>} */
  const by = new Map();
  const samples = profile.samples ?? [];
  const deltas = profile.timeDeltas ?? [];
  for (let i = 0; i < samples.length; i++) {
    const cf = nodes.get(samples[i])?.callFrame;
    if (!cf) continue;
    const key = `${cf.functionName}|${cf.url}|${cf.lineNumber}|${cf.columnNumber}`;
    const entry = by.get(key) ?? {
      function: cf.functionName || '(anonymous)',
      url: String(cf.url).replace(/^.*\/assets\//, 'assets/'),
      line: cf.lineNumber + 1,
      self_ms: 0,
    };
    entry.self_ms += (deltas[i + 1] ?? deltas[i] ?? 0) / 1000;
    by.set(key, entry);
  }
  return [...by.values()]
    .filter((f) => f.function !== '(idle)')
    .sort((a, b) => b.self_ms - a.self_ms)
    .slice(0, n)
    .map((f) => ({ ...f, self_ms: Math.round(f.self_ms * 10) / 10 }));
}

/**
 * What the page ran during each long task: V8 profile samples whose time (TimeTicks
 * microseconds, the trace's clock) falls in the task, each function counted once per
 * sample it is on the stack of (inclusive time), top `n` per task.
 * @param {any} profile
 * @param {number[][]} windows
 */
function longTaskFunctions(profile, windows, n = 12) {
  /** @type {Map<number, any>} */
  const nodes = new Map(profile.nodes.map((/** @type {any} */ nd) => [nd.id, nd]));
  /** @type {Map<number, number>} */
  const parent = new Map();
  for (const nd of profile.nodes) for (const c of nd.children ?? []) parent.set(c, nd.id);
  const samples = profile.samples ?? [];
  const deltas = profile.timeDeltas ?? [];
  /** @type {number[]} */
  const times = [];
  let t = profile.startTime;
  for (const d of deltas) times.push((t += d));
  return windows.map(([from, to]) => {
    /** @type {Map<string, {function: string; url: string; line: number; total_ms: number}>} */
    const by = new Map();
    for (let i = 0; i < samples.length; i++) {
      const at = times[i] ?? 0;
      if (at < (from ?? 0) || at > (to ?? 0)) continue;
      const dt = (deltas[i + 1] ?? 0) / 1000;
      const seen = new Set();
      for (let id = samples[i]; id !== undefined; id = parent.get(id)) {
        const cf = nodes.get(id)?.callFrame;
        if (!cf || cf.functionName === '(root)') continue;
        const key = `${cf.functionName}|${cf.url}|${cf.lineNumber}`;
        if (seen.has(key)) continue;
        seen.add(key);
        const entry = by.get(key) ?? {
          function: cf.functionName || '(anonymous)',
          url: String(cf.url).replace(/^.*\/assets\//, 'assets/'),
          line: cf.lineNumber + 1,
          total_ms: 0,
        };
        entry.total_ms += dt;
        by.set(key, entry);
      }
    }
    return [...by.values()]
      .sort((a, b) => b.total_ms - a.total_ms)
      .slice(0, n)
      .map((f) => ({ ...f, total_ms: Math.round(f.total_ms * 10) / 10 }));
  });
}

/** @param {import('@playwright/test').Page} page */
async function resetProbe(page) {
  await page.evaluate(() => {
    const b = /** @type {any} */ (window).__bench;
    Object.assign(b, { raf: 0, rafLast: 0, maxGap: 0, long: [], ws: 0, wsBytes: 0 });
    performance.clearMarks();
    performance.mark('bench-start');
  });
}

/**
 * @param {import('@playwright/test').Page} page
 * @param {boolean} markEnd
 */
async function readProbe(page, markEnd) {
  return page.evaluate((markEnd) => {
    if (markEnd) performance.mark('bench-end');
    const b = /** @type {any} */ (window).__bench;
    return { raf: b.raf, maxGap: b.maxGap, long: [...b.long], ws: b.ws, wsBytes: b.wsBytes };
  }, markEnd);
}

/** @param {string} text */
const firstNumber = (text) => Number((/\d+/.exec(text.replace(/[,\s]/g, '')) ?? ['0'])[0]);

/**
 * Wheel up and down the device list until `untilMs` (performance.now of this process).
 * The list is windowed on the page's own scroll (one scroll, no scroll box inside the
 * page), so the position read back is the page's. It is read only every tenth notch:
 * each read is a CDP call, a task on the very main thread being measured.
 * @param {import('@playwright/test').Page} page
 * @param {number} untilMs
 */
async function scrollDevices(page, untilMs) {
  const list = page.locator('[role="table"][aria-label^="Devices on"]').first();
  const box = await list.boundingBox();
  if (!box) throw new Error('devices-scroll: no device list on the page');
  await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
  const read = () =>
    page.evaluate(() => {
      const el = /** @type {Element} */ (document.scrollingElement);
      return { top: el.scrollTop, max: el.scrollHeight - window.innerHeight };
    });
  const step = 180; // about four rows per notch, like a mouse wheel
  let { top: pos, max } = await read();
  let dir = 1;
  let wheelEvents = 0;
  let maxTop = pos;
  let scrolled = 0;
  let last = pos;
  while (performance.now() < untilMs) {
    await page.mouse.wheel(0, dir * step);
    wheelEvents++;
    pos = Math.min(max, Math.max(0, pos + dir * step));
    if (wheelEvents % 10 === 0) {
      ({ top: pos, max } = await read());
      scrolled += Math.abs(pos - last);
      last = pos;
      maxTop = Math.max(maxTop, pos);
    }
    if (dir > 0 && pos >= max - 1) dir = -1;
    else if (dir < 0 && pos <= 0) dir = 1;
    await sleep(40);
  }
  const end = await read();
  scrolled += Math.abs(end.top - last);
  maxTop = Math.max(maxTop, end.top);
  return { wheel_events: wheelEvents, max_scroll_top: maxTop, scrolled_px: Math.round(scrolled) };
}

async function main() {
  const args = parseArgs(process.argv.slice(2));
  const browser = await chromium.launch({ executablePath: CHROMIUM_PATH, headless: true, args: CHROMIUM_ARGS });
  try {
    const context = await browser.newContext({ viewport: VIEWPORT, colorScheme: 'dark' });
    await context.addInitScript(pageProbe, args.raf);
    const page = await context.newPage();
    const cdp = await context.newCDPSession(page);
    await cdp.send('Performance.enable', { timeDomain: 'timeTicks' });
    if (args.profile) {
      await cdp.send('Profiler.enable');
      await cdp.send('Profiler.setSamplingInterval', { interval: 200 });
    }
    /** @type {PhaseResult[]} */
    const phases = [];
    /** @type {any[] | null} */
    let top = null;

    /**
     * @param {string} name
     * @param {(untilMs: number) => Promise<any>} body
     * @param {number} seconds
     * @param {boolean} [timed]
     */
    const phase = async (name, body, seconds, timed = true) => {
      await startTrace(cdp);
      const m0 = await metrics(cdp);
      // the profiler's start is itself a long task in the renderer: keep it out of the window
      if (args.profile === name) await cdp.send('Profiler.start');
      if (timed) await resetProbe(page);
      const untilMs = performance.now() + seconds * 1000;
      const extra = await body(untilMs);
      const left = untilMs - performance.now();
      if (timed && left > 0) await sleep(left);
      // startup has no marks: its window is the trace's extent on the page's main thread
      const probe = await readProbe(page, timed);
      const profile = args.profile === name ? (await cdp.send('Profiler.stop')).profile : null;
      if (profile) top = topFunctions(profile);
      if (profile && args.traceDir) {
        mkdirSync(args.traceDir, { recursive: true });
        writeFileSync(path.join(args.traceDir, `${name}.cpuprofile`), JSON.stringify(profile));
      }
      const m1 = await metrics(cdp);
      const events = await endTrace(cdp);
      if (args.traceDir) {
        mkdirSync(args.traceDir, { recursive: true });
        writeFileSync(path.join(args.traceDir, `${name}.json`), JSON.stringify({ traceEvents: events }));
      }
      const trace = analyseTrace(events, args.url);
      const dt = (m1.Timestamp ?? 0) - (m0.Timestamp ?? 0);
      const windowS = trace.windowS;
      /** @type {PhaseResult} */
      const r = {
        name,
        duration_s: windowS,
        tasks: trace.tasks,
        long_tasks: trace.long.length,
        longest_task_ms: trace.maxWall,
        long_task_ms: trace.long.map((x) => Math.round(x * 10) / 10),
        // the same targets on thread time: what the page itself cost, whatever else ran
        longest_task_cpu_ms: trace.maxCpu,
        long_tasks_by_cpu: trace.longByCpu,
        long_task_cpu_ms: trace.longCpu.map((x) => (x === null ? null : Math.round(x * 10) / 10)),
        long_task_breakdown: trace.breakdown,
        busy_ms: trace.busyMs,
        busy_share: trace.busyMs / 1000 / windowS,
        cpu_ms: trace.cpuMs,
        busy_cpu_share: trace.cpuMs / 1000 / windowS,
        busy_share_metrics: dt > 0 ? ((m1.TaskDuration ?? 0) - (m0.TaskDuration ?? 0)) / dt : 0,
        fps_raf: timed ? probe.raf / windowS : 0,
        raf_frames: probe.raf,
        max_frame_gap_ms: probe.maxGap,
        fps_drawn: timed ? trace.fpsDrawn : null,
        observer_long_tasks: probe.long.length,
        observer_longest_ms: Math.max(0, ...probe.long),
        ws_messages: probe.ws,
        ws_messages_per_s: probe.ws / windowS,
        ws_bytes_per_s: probe.wsBytes / windowS,
      };
      if (extra) r.scroll = extra;
      if (profile) {
        const fns = longTaskFunctions(profile, trace.longestWindows);
        r.longest_tasks_profiled = trace.longestWindows.map((w, i) => ({
          task_ms: Math.round((w[2] ?? 0) * 10) / 10,
          functions: fns[i] ?? [],
        }));
      }
      phases.push(r);
      process.stderr.write(
        `${name}: ${r.tasks} tasks, ${r.long_tasks} long (max ${r.longest_task_ms.toFixed(1)} ms), ` +
          `busy ${(r.busy_share * 100).toFixed(1)} %, ${r.fps_raf.toFixed(1)} fps\n`,
      );
    };

    // startup: navigation until every expected device is counted in the Devices view
    const allCount = page.getByTestId('status-filter-all');
    let devicesSeen = 0;
    await phase(
      'startup',
      async () => {
        await page.goto(`${args.url}/#devices`);
        await page.getByTestId('connection-state').and(page.locator('[data-state="open"]')).waitFor({ timeout: 20_000 });
        await page.getByTestId('device-row').first().waitFor({ timeout: 20_000 });
        const deadline = Date.now() + 20_000;
        while (Date.now() < deadline) {
          devicesSeen = firstNumber(await allCount.innerText());
          if (!args.expectDevices || devicesSeen >= args.expectDevices) break;
          await sleep(100);
        }
      },
      0,
      false,
    );

    let frameIds = 0;
    for (const p of args.phases) {
      const seconds = p.share * args.duration;
      if (p.name === 'devices') {
        await page.getByRole('tab', { name: /Devices/ }).click();
        await phase('devices', async () => undefined, seconds);
        devicesSeen = Math.max(devicesSeen, firstNumber(await allCount.innerText()));
      } else if (p.name === 'devices-scroll') {
        await page.getByRole('tab', { name: /Devices/ }).click();
        await phase('devices-scroll', (until) => scrollDevices(page, until), seconds);
      } else if (p.name === 'frames') {
        await phase(
          'frames',
          async () => {
            await page.getByRole('tab', { name: /Frames/ }).click();
            await page.getByTestId('frames-row').first().waitFor({ timeout: 10_000 });
          },
          seconds,
        );
        frameIds = firstNumber(await page.locator('.frames-toolbar .count').innerText());
      } else if (p.name === 'buses') {
        await phase(
          'buses',
          async () => {
            await page.getByRole('tab', { name: /Buses/ }).click();
            await page.getByTestId('bus-chart').first().waitFor({ timeout: 10_000 });
          },
          seconds,
        );
      } else {
        throw new Error(`unknown phase ${p.name}`);
      }
    }

    const timed = phases.filter((p) => p.name !== 'startup');
    const sum = (/** @type {(p: PhaseResult) => number} */ f) => timed.reduce((s, p) => s + f(p), 0);
    const dur = sum((p) => p.duration_s);
    const result = {
      chromium: `Chromium ${browser.version()}`,
      headless: true,
      viewport: `${VIEWPORT.width}x${VIEWPORT.height}`,
      devices_seen: devicesSeen,
      frame_ids_seen: frameIds,
      phases,
      total: {
        name: 'total',
        duration_s: dur,
        tasks: sum((p) => p.tasks),
        long_tasks: sum((p) => p.long_tasks),
        longest_task_ms: Math.max(0, ...timed.map((p) => p.longest_task_ms)),
        longest_task_cpu_ms: Math.max(0, ...timed.map((p) => p.longest_task_cpu_ms)),
        long_tasks_by_cpu: sum((p) => p.long_tasks_by_cpu),
        busy_share: sum((p) => p.busy_ms) / 1000 / dur,
        busy_share_metrics: sum((p) => p.busy_share_metrics * p.duration_s) / dur,
        busy_cpu_share: sum((p) => p.cpu_ms) / 1000 / dur,
        fps_raf: sum((p) => p.raf_frames) / dur,
        max_frame_gap_ms: Math.max(0, ...timed.map((p) => p.max_frame_gap_ms)),
        observer_long_tasks: sum((p) => p.observer_long_tasks),
        observer_longest_ms: Math.max(0, ...timed.map((p) => p.observer_longest_ms)),
        ws_messages: sum((p) => p.ws_messages),
      },
      top_functions: top,
      profiled_phase: args.profile || null,
    };
    const text = JSON.stringify(result, null, 1);
    if (args.out) writeFileSync(args.out, text + '\n');
    else process.stdout.write(text + '\n');
  } finally {
    await browser.close();
  }
}

main().catch((err) => {
  process.stderr.write(`browser-bench: ${err instanceof Error ? (err.stack ?? err.message) : String(err)}\n`);
  process.exit(1);
});
