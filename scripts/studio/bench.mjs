// Latency of `armctl studio` in a real browser: from a slider's input event to the redrawn plots (the animation
// frame after the page drew the new run), for each scenario given, over repeated moves of the Kp 1 slider.
//   node scripts/studio/bench.mjs --armctl target/release/armctl [--moves 40] [scenario ...]
// Default scenarios: the built-in thesis one and scenarios/ur5-quintic.toml. Prints the median and the 90th
// percentile per scenario; `--json FILE` also writes them.
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { startStudio, launch, openPage, moveSlider, waitRuns, median } from './common.mjs';

const argv = process.argv.slice(2);
const opt = (name, dflt) => { const i = argv.indexOf(name); if (i < 0) return dflt; const v = argv[i + 1]; argv.splice(i, 2); return v; };
const armctl = path.resolve(opt('--armctl', 'target/release/armctl'));
const moves = +opt('--moves', '40');
const jsonOut = opt('--json', null);
const scenarios = argv.length ? argv : ['thesis', 'scenarios/ur5-quintic.toml'];

const browser = await launch();
const results = [];
for (const sc of scenarios) {
  const studio = await startStudio(armctl, [sc]);
  try {
    const { page, problems } = await openPage(browser, studio);
    await page.goto(studio.url);
    await waitRuns(page, 1);
    // The certificate of the opening state first (about a second of one core); during a drag it waits until the
    // slider rests, so the timed moves, back to back, run without it.
    await page.waitForFunction(() => window.studio.lastCert, null, { timeout: 120000 });
    const kp0 = await page.evaluate(() => { const k = window.studio.state().controller.kp[0]; return Array.isArray(k) ? k[0] : k; });
    // Warm-up, then the timed moves: Kp 1 alternates within a factor of 2 around its value (each a new run).
    for (let k = 0; k < moves + 3; k++) {
      const n = await page.evaluate(() => window.studio.latencies.length);
      const v = Math.log10(kp0) + 0.3 * Math.sin(k + 1);
      await moveSlider(page, 'controller.kp.0', v, false);
      await page.waitForFunction((n) => window.studio.latencies.length > n, n, { timeout: 60000 });
    }
    const lat = (await page.evaluate(() => window.studio.latencies)).slice(-moves);
    const parts = (await page.evaluate(() => window.studio.timings)).slice(-moves);
    const part = (k) => median(parts.map((p) => p[k]));
    const sorted = [...lat].sort((a, b) => a - b);
    const wall = await page.evaluate(() => window.studio.lastRun.wall_ms);
    const r = {
      scenario: sc, moves, median_ms: median(lat), p90_ms: sorted[Math.floor(0.9 * (sorted.length - 1))], simulation_ms: wall,
      parts_median_ms: { before_request: part('before'), server_transfer_parse: part('answer'), draw: part('draw'), next_frame: part('frame') }
    };
    results.push(r);
    console.log(`${sc}: slider -> redrawn plots, median ${r.median_ms.toFixed(1)} ms, p90 ${r.p90_ms.toFixed(1)} ms over ${moves} moves (the simulation itself: ${wall.toFixed(1)} ms)`);
    const p = r.parts_median_ms;
    console.log(`  medians of the parts: event -> request ${p.before_request.toFixed(1)} ms, server + transfer + JSON ${p.server_transfer_parse.toFixed(1)} ms, drawing ${p.draw.toFixed(1)} ms, to the next frame ${p.next_frame.toFixed(1)} ms`);
    if (problems.length) { console.log('page problems: ' + problems.join('; ')); process.exitCode = 1; }
  } finally {
    studio.proc.kill();
  }
}
await browser.close();
const cpu = os.cpus()[0] ? os.cpus()[0].model : 'unknown CPU';
console.log(`machine: ${cpu}, ${os.cpus().length} cores; Chromium headless`);
if (jsonOut) fs.writeFileSync(jsonOut, JSON.stringify({ machine: cpu, cores: os.cpus().length, results }, null, 2));
