// End-to-end checks of `armctl studio` in headless Chromium (run by .ci/run):
//   node scripts/studio/check.mjs --armctl target/release/armctl --out target/ci-studio
// Loads the page, moves the Kp slider and checks that the plots and the certificate change and equal what
// `armctl run` / `armctl certify` give for the saved scenario; pin and compare; undo/redo; the URL state; a bad value
// shows its error next to its control; export; a URDF scenario; a dual-arm scenario's second circle; no console errors
// and no request beyond the server.
// Screenshots go to the output folder.
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';
import { startStudio, launch, openPage, moveSlider, waitRuns } from './common.mjs';

const argv = process.argv.slice(2);
const opt = (name, dflt) => { const i = argv.indexOf(name); return i >= 0 ? argv[i + 1] : dflt; };
const armctl = path.resolve(opt('--armctl', 'target/release/armctl'));
const out = path.resolve(opt('--out', 'target/ci-studio'));
fs.rmSync(out, { recursive: true, force: true });
fs.mkdirSync(out, { recursive: true });

let failures = 0, passes = 0;
function check(ok, what) {
  if (ok) { passes++; console.log('ok   ' + what); } else { failures++; console.log('FAIL ' + what); }
}
// Deep equality, key order aside (the server's JSON objects are key-sorted, the CLI's follow the struct order).
const same = (a, b) => {
  if (a === b) return true;
  if (typeof a !== 'object' || typeof b !== 'object' || a === null || b === null) return false;
  if (Array.isArray(a) !== Array.isArray(b)) return false;
  const ka = Object.keys(a), kb = Object.keys(b);
  return ka.length === kb.length && ka.every((k) => same(a[k], b[k]));
};
const cli = (args) => execFileSync(armctl, args, { encoding: 'utf8', stdio: ['ignore', 'pipe', 'pipe'] });
const settled = async (page) => {
  // The newest run and its certificate are on the page.
  await page.waitForFunction(() => {
    const s = window.studio;
    return s.lastRun && s.lastRun.seq === s.seq && s.lastCert && s.lastCert.seq === s.seq;
  }, null, { timeout: 120000 });
};
const drawn = (page) => page.evaluate(() => [...document.querySelectorAll('canvas.chart')].map((c) => +c.dataset.drawn || 0));

const browser = await launch();
const studio = await startStudio(armctl, ['--out', path.join(out, 'export')]);
try {
  const { page, problems } = await openPage(browser, studio);
  await page.goto(studio.url);
  await waitRuns(page, 1);
  await settled(page);
  const first = await page.evaluate(() => ({ run: window.studio.lastRun, cert: window.studio.lastCert }));
  check(first.run.ok && first.run.series.t.length > 100, 'the thesis scenario runs when the page opens');
  check(first.cert.status === 'CERTIFIED', `the certificate is shown (${first.cert.status})`);
  const certText = await page.textContent('#cert');
  check(certText.includes('r1*') && certText.includes('binding condition'), 'the certificate panel names r1* and the binding condition');
  await page.screenshot({ path: path.join(out, 'thesis.png'), fullPage: true });

  // The thesis run equals `armctl run` on the built-in scenario.
  const cliThesis = JSON.parse(cli(['run', '--json', '-q', '--no-figures', '--out', path.join(out, 'cli-thesis')]));
  check(Object.keys(first.run.metrics).every((k) => same(cliThesis[k], first.run.metrics[k])), 'the opening run has the metrics of `armctl run`');

  // Move Kp 1 to 2000 (from 800): the band shrinks, the plots redraw, the certificate changes.
  const before = await drawn(page);
  await moveSlider(page, 'controller.kp.0', Math.log10(2000));
  await settled(page);
  const moved = await page.evaluate(() => ({ run: window.studio.lastRun, cert: window.studio.lastCert, state: window.studio.state() }));
  const after = await drawn(page);
  const kp1 = moved.state.controller.kp[0];
  check(kp1 === 2000, `the slider set Kp 1 = ${kp1} (three significant digits)`);
  check(moved.run.metrics.steady.max_error_norm_rad < first.run.metrics.steady.max_error_norm_rad,
    `the band moves with Kp 1: ${first.run.metrics.steady.max_error_norm_rad.toFixed(5)} -> ${moved.run.metrics.steady.max_error_norm_rad.toFixed(5)} rad`);
  check(after.every((n, i) => n > before[i]), 'every chart redrew');
  check(moved.cert.report.certificate.r1 !== first.cert.report.certificate.r1,
    `r1* moves with Kp 1: ${first.cert.report.certificate.r1.toFixed(4)} -> ${moved.cert.report.certificate.r1.toFixed(4)} rad`);

  // Save scenario: the download is the TOML that `armctl run` and `armctl certify` reproduce exactly.
  const [download] = await Promise.all([page.waitForEvent('download'), page.click('#save')]);
  const saved = path.join(out, 'saved.toml');
  await download.saveAs(saved);
  const cliRun = JSON.parse(cli(['run', saved, '--json', '-q', '--no-figures', '--out', path.join(out, 'cli-saved')]));
  const keys = Object.keys(moved.run.metrics);
  check(keys.length > 5 && keys.every((k) => same(cliRun[k], moved.run.metrics[k])),
    'the saved scenario run by `armctl run` gives the same metrics, every one');
  const cliCert = JSON.parse(cli(['certify', saved, '--json']));
  check(cliCert.status === moved.cert.status && cliCert.certificate.r1 === moved.cert.report.certificate.r1,
    `\`armctl certify\` on the saved scenario: ${cliCert.status}, r1* = ${cliCert.certificate.r1} (the page: ${moved.cert.report.certificate.r1})`);

  // Pin, then change Kd 1: the pinned run stays as an overlay.
  await page.click('#pin');
  await moveSlider(page, 'controller.kd.0', Math.log10(60));
  await settled(page);
  const pins = await page.evaluate(() => window.studio.pins.length);
  check(pins === 1, 'a pinned run is kept while the gains change');
  await page.screenshot({ path: path.join(out, 'pinned.png'), fullPage: true });

  // Undo twice gives back Kp 1 = 800, Kd 1 = 140 (and the first run's metrics); redo brings Kd back.
  await page.click('#undo');
  await page.click('#undo');
  await settled(page);
  const undone = await page.evaluate(() => ({ s: window.studio.state(), run: window.studio.lastRun }));
  check(undone.s.controller.kp[0] === 800 && undone.s.controller.kd[0] === 140, 'undo restores the gains');
  check(undone.run.metrics.steady.max_error_norm_rad === first.run.metrics.steady.max_error_norm_rad, 'undo reruns to the first metrics');
  await page.click('#redo');
  await settled(page);
  check((await page.evaluate(() => window.studio.state().controller.kp[0])) === kp1, 'redo reapplies Kp 1');

  // The URL holds the state: a new page opened on it starts from the same scenario.
  const link = page.url();
  const second = await openPage(browser, studio);
  await second.page.goto(link);
  await waitRuns(second.page, 1);
  const state2 = await second.page.evaluate(() => window.studio.state());
  const state1 = await page.evaluate(() => window.studio.state());
  check(same(state1, state2), 'a page opened on the link has the same state');
  await second.context.close();
  problems.push(...second.problems);

  // A bad value: Kp 1 = -5 typed into its field shows the CLI's message next to the Kp control.
  await page.fill('input[type=text][data-path="controller.kp.0"]', '-5');
  await page.press('input[type=text][data-path="controller.kp.0"]', 'Enter');
  await page.waitForFunction(() => window.studio.lastRun && window.studio.lastRun.seq === window.studio.seq && !window.studio.lastRun.ok);
  const bad = await page.evaluate(() => {
    const msgs = [...document.querySelectorAll('.msg')].filter((m) => !m.hidden && m.textContent);
    const rowBad = document.querySelector('.row.bad[data-key="controller.kp"]');
    return { msgs: msgs.map((m) => m.textContent), row: !!rowBad, status: document.getElementById('status').className, err: window.studio.lastRun.error };
  });
  check(bad.row && bad.msgs.length >= 1 && bad.msgs[0].includes('controller.kp') && bad.status === 'error',
    `a bad value shows its error at its control: ${bad.msgs[0] || '(none)'}`);
  await page.screenshot({ path: path.join(out, 'bad-value.png'), fullPage: true });
  await page.click('#undo');
  await settled(page);
  check((await page.evaluate(() => window.studio.lastRun.ok && document.querySelectorAll('.row.bad').length === 0)), 'undo clears the error');

  // A diverging choice is shown as diverged with its time.
  await page.fill('input[type=text][data-path="simulation.control_rate_hz"]', '150');
  await page.press('input[type=text][data-path="simulation.control_rate_hz"]', 'Enter');
  await page.waitForFunction(() => window.studio.lastRun && window.studio.lastRun.seq === window.studio.seq);
  const div = await page.evaluate(() => ({ r: window.studio.lastRun, status: document.getElementById('status').textContent }));
  check(!!div.r.diverged && /DIVERGED at t = /.test(div.status), `a diverging run says so: ${div.status.slice(0, 90)}`);
  await page.click('#undo');
  await settled(page);

  // Outside the theorem: torque limits make the certificate NOT APPLICABLE, naming the key.
  await page.fill('input[type=text][data-path="effects.saturation.torque_limit.0"]', '50');
  await page.press('input[type=text][data-path="effects.saturation.torque_limit.0"]', 'Enter');
  await settled(page);
  const na = await page.evaluate(() => ({ c: window.studio.lastCert, text: document.getElementById('cert').textContent, r: window.studio.lastRun }));
  check(na.r.ok && na.c.status === 'NOT APPLICABLE' && na.text.includes('effects.saturation'),
    `a saturated loop runs and its certificate says NOT APPLICABLE and why: ${(na.c.report.reasons || [])[0] || ''}`.slice(0, 160));
  await page.click('#undo');
  await settled(page);

  // Full gain matrices: an off-diagonal entry is taken and run.
  await page.check('#full-gains');
  await settled(page);
  await page.fill('input[data-path="controller.kp.0.1"]', '10');
  await page.press('input[data-path="controller.kp.0.1"]', 'Enter');
  await page.fill('input[data-path="controller.kp.1.0"]', '10');
  await page.press('input[data-path="controller.kp.1.0"]', 'Enter');
  await settled(page);
  const full = await page.evaluate(() => ({ s: window.studio.state(), r: window.studio.lastRun }));
  check(full.r.ok && JSON.stringify(full.s.controller.kp) === JSON.stringify([[2000, 10], [10, 600]]) && full.r.info.kp[0][1] === 10,
    `full matrices: Kp = ${JSON.stringify(full.s.controller.kp)} runs`);

  // Another reference: a quintic move replaces the circle and runs.
  await page.selectOption('select[data-key="reference.type"]', 'quintic');
  await settled(page);
  const quintic = await page.evaluate(() => window.studio.lastRun);
  check(quintic.ok && /quintic/i.test(quintic.info.reference), `the reference type switches: ${quintic.info.reference}`);
  for (let k = 0; k < 4; k++) await page.click('#undo');
  await settled(page);
  check(await page.evaluate(() => window.studio.state().reference.type === 'circle' && !Array.isArray(window.studio.state().controller.kp[0])),
    'undo walks back through the reference and the matrices');

  // A long run shows its progress and stops on request (900 s of the loop sampled at 20 kHz).
  await page.fill('input[type=text][data-path="simulation.control_rate_hz"]', '20000');
  await page.press('input[type=text][data-path="simulation.control_rate_hz"]', 'Enter');
  await settled(page);
  await page.fill('input[type=text][data-path="simulation.t_end"]', '900');
  await page.press('input[type=text][data-path="simulation.t_end"]', 'Enter');
  await page.waitForSelector('#progress:not([hidden])', { timeout: 30000 });
  const shown = await page.evaluate(() => document.getElementById('progress-bar').value);
  await page.screenshot({ path: path.join(out, 'progress.png') });
  await page.click('#stop');
  await page.waitForFunction(() => window.studio.lastRun && window.studio.lastRun.seq === window.studio.seq, null, { timeout: 60000 });
  const stopped = await page.evaluate(() => ({ r: window.studio.lastRun, status: document.getElementById('status').textContent }));
  check(!!stopped.r.stopped && !stopped.r.stopped.deadline && /STOPPED at t = /.test(stopped.status),
    `a long run shows its progress (${(100 * shown).toFixed(0)} % when first shown) and stops on request: ${stopped.status.slice(0, 60)}`);
  await page.click('#undo');
  await page.click('#undo');
  await settled(page);

  // Export writes report.html and scenario.toml under the output folder only.
  await page.click('#export');
  await page.waitForFunction(() => window.studio.lastExport, null, { timeout: 60000 });
  const exp = await page.evaluate(() => window.studio.lastExport);
  const exportDir = path.join(out, 'export');
  check(exp.ok && exp.files.length === 2 && exp.files.every((f) => path.resolve(f).startsWith(exportDir + path.sep) && fs.existsSync(f)),
    `export writes under the output folder: ${(exp.files || []).map((f) => path.relative(out, f)).join(', ')}`);
  check(problems.length === 0, 'no console errors and no request beyond the server' + (problems.length ? ': ' + problems.join('; ') : ''));
  await page.context().close();
} finally {
  studio.proc.kill();
}

// A URDF arm: the bundled UR5 scenario loads, runs and certifies on the page.
const ur5 = await startStudio(armctl, ['scenarios/ur5-quintic.toml', '--out', path.join(out, 'export')]);
try {
  const { page, problems } = await openPage(browser, ur5);
  await page.goto(ur5.url);
  await waitRuns(page, 1);
  await page.waitForFunction(() => window.studio.lastCert && window.studio.lastCert.seq === window.studio.seq, null, { timeout: 120000 });
  const r = await page.evaluate(() => ({ run: window.studio.lastRun, cert: window.studio.lastCert, sliders: document.querySelectorAll('input[type=range][data-path^="controller.kp"]').length }));
  check(r.run.ok && r.run.dof === 6 && r.sliders === 6, `the UR5 scenario runs with a Kp slider per joint (${r.sliders})`);
  check(typeof r.cert.status === 'string' || r.cert.error, `its certificate panel answers: ${r.cert.status || r.cert.error}`);
  await page.screenshot({ path: path.join(out, 'ur5.png'), fullPage: true });
  check(problems.length === 0, 'UR5 page: no console errors' + (problems.length ? ': ' + problems.join('; ') : ''));
} finally {
  ur5.proc.kill();
}

// A dual-arm robot: the second hand's circle (`[[reference.also]]`) has controls of its own, a change runs, and a bad
// value shows its error at that circle's control.
const dual = await startStudio(armctl, ['scenarios/dual-panda-circles.toml', '--out', path.join(out, 'export')]);
try {
  const { page, problems } = await openPage(browser, dual);
  const current = () => page.waitForFunction(() => window.studio.lastRun && window.studio.lastRun.seq === window.studio.seq,
    null, { timeout: 120000 });
  await page.goto(dual.url);
  await waitRuns(page, 1, 'runs', 120000);
  await current();
  const fields = await page.evaluate(() => [...document.querySelectorAll('input[type=text][data-path^="reference.also.0."]')]
    .map((i) => i.dataset.path));
  check(fields.length === 6, `the second hand's circle has its own controls: ${fields.join(', ')}`);
  const radius = 'input[type=text][data-path="reference.also.0.radius"]';
  await page.fill(radius, '0.05');
  await page.press(radius, 'Enter');
  await current();
  const moved = await page.evaluate(() => ({ run: window.studio.lastRun, state: window.studio.state() }));
  const alsoToml = (moved.run.toml || '').split('[[reference.also]]')[1] || '';
  check(moved.run.ok && moved.state.reference.also[0].radius === 0.05 && /\nradius = 0\.05\n/.test(alsoToml),
    `a new radius for the second circle runs and is in the scenario's [[reference.also]] (ok: ${moved.run.ok})`);
  await page.fill(radius, '-1');
  await page.press(radius, 'Enter');
  await current();
  const bad = await page.evaluate(() => ({
    row: !!document.querySelector('.row.bad[data-key="reference.also[0].radius"]'),
    msgs: [...document.querySelectorAll('.msg')].filter((m) => !m.hidden && m.textContent).map((m) => m.textContent),
  }));
  check(bad.row && bad.msgs.some((m) => m.includes('reference.also[0].radius')),
    `a bad radius of the second circle shows its error at its control: ${bad.msgs[0] || '(none)'}`);
  await page.screenshot({ path: path.join(out, 'dual-panda.png'), fullPage: true });
  check(problems.length === 0, 'dual-arm page: no console errors' + (problems.length ? ': ' + problems.join('; ') : ''));
} finally {
  dual.proc.kill();
  await browser.close();
}
console.log(`${passes} passed, ${failures} failed`);
process.exit(failures ? 1 : 0);
