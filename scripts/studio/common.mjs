// Shared by check.mjs and bench.mjs: start `armctl studio` on a free port and open its page in headless Chromium.
import { spawn } from 'node:child_process';
import { chromium } from 'playwright-core';

export function chromiumPath() {
  return process.env.CHROMIUM || '/usr/bin/chromium';
}

// Starts the studio and resolves with { url, origin, proc } once it prints its URL.
export function startStudio(armctl, args) {
  return new Promise((resolve, reject) => {
    const proc = spawn(armctl, ['studio', '--port', '0', ...args], { stdio: ['ignore', 'pipe', 'pipe'] });
    let out = '', err = '';
    const timer = setTimeout(() => reject(new Error('armctl studio printed no URL within 20 s: ' + out + err)), 20000);
    proc.stdout.on('data', (d) => {
      out += d;
      const m = /open (http:\/\/\S+)/.exec(out);
      if (m) { clearTimeout(timer); resolve({ url: m[1], origin: new URL(m[1]).origin, proc }); }
    });
    proc.stderr.on('data', (d) => { err += d; });
    proc.on('exit', (code) => { clearTimeout(timer); reject(new Error(`armctl studio exited with ${code}: ${out}${err}`)); });
  });
}

export async function launch() {
  return chromium.launch({ executablePath: chromiumPath(), headless: true, args: ['--no-sandbox'] });
}

// Opens the page and records console errors, page errors and every request that is not to the server.
export async function openPage(browser, studio, options = {}) {
  const context = await browser.newContext({ acceptDownloads: true, viewport: { width: 1500, height: 1200 }, ...options });
  const page = await context.newPage();
  const problems = [];
  page.on('console', (m) => { if (m.type() === 'error') problems.push('console error: ' + m.text()); });
  page.on('pageerror', (e) => problems.push('page error: ' + e.message));
  page.on('request', (r) => {
    const u = r.url();
    if (!u.startsWith(studio.origin + '/') && !u.startsWith('blob:') && !u.startsWith('data:')) problems.push('request outside the server: ' + u);
  });
  page.on('requestfailed', (r) => {
    const why = r.failure() ? r.failure().errorText : '';
    if (!/ERR_ABORTED/.test(why)) problems.push('failed request: ' + r.url() + ' ' + why);
  });
  return { context, page, problems };
}

// Sets a slider as a drag does: the value, then `input` (and `change` when `release`).
export async function moveSlider(page, path, value, release = true) {
  await page.evaluate(([path, value, release]) => {
    const s = document.querySelector(`input[type=range][data-path="${path}"]`);
    if (!s) throw new Error('no slider ' + path);
    s.value = String(value);
    s.dispatchEvent(new Event('input', { bubbles: true }));
    if (release) s.dispatchEvent(new Event('change', { bubbles: true }));
  }, [path, value, release]);
}

export async function waitRuns(page, n, what = 'runs', timeout = 60000) {
  await page.waitForFunction(([n, what]) => window.studio && window.studio[what] >= n, [n, what], { timeout });
}

export function median(xs) {
  const s = [...xs].sort((a, b) => a - b);
  return s.length % 2 ? s[(s.length - 1) / 2] : (s[s.length / 2 - 1] + s[s.length / 2]) / 2;
}
