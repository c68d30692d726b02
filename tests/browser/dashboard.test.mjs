// The gcs dashboard in a real browser: Debian's chromium, headless, driven
// by playwright-core, against a gcs daemon with its built-in SITL vehicle.
// A gain set in the page is checked on the MAVLink side with pymavlink.
// Screenshots of the main views land in tests/browser/screenshots/.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { spawn, execFileSync } from 'node:child_process';
import { mkdtempSync, mkdirSync, rmSync } from 'node:fs';
import { createServer } from 'node:net';
import { createSocket } from 'node:dgram';
import { tmpdir } from 'node:os';
import { join, dirname } from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';

const HERE = dirname(fileURLToPath(import.meta.url));
const ROOT = join(HERE, '..', '..');
const GCS = process.env.GCS || join(ROOT, 'target', 'release', 'gcs');
const FC_SITL = process.env.FC_SITL || join(ROOT, 'target', 'release', 'fc-sitl');
const PYTHON = process.env.PYTHON || join(ROOT, '.venv', 'bin', 'python');
const TOKEN = 'browser-test-token';
const SHOTS = join(HERE, 'screenshots');

const freeTcp = () => new Promise((res) => { const s = createServer(); s.listen(0, '127.0.0.1', () => { const p = s.address().port; s.close(() => res(p)); }); });
const freeUdp = () => new Promise((res) => { const s = createSocket('udp4'); s.bind(0, '127.0.0.1', () => { const p = s.address().port; s.close(() => res(p)); }); });

let daemon, browser, page, base, udpPort, dataDir;
const problems = [];
// Refusals the tests provoke on purpose; any other failed request is a problem.
const expectedRefusals = [];
const refusals = [];

async function until(what, fn, timeoutMs = 15000) {
  const end = Date.now() + timeoutMs;
  let last;
  while (Date.now() < end) {
    try { last = await fn(); if (last) return last; } catch (e) { last = e; }
    await new Promise((r) => setTimeout(r, 100));
  }
  throw new Error('timed out waiting for ' + what + ' (last: ' + last + ')');
}

before(async () => {
  dataDir = mkdtempSync(join(tmpdir(), 'vetor-browser-'));
  const http = await freeTcp();
  udpPort = await freeUdp();
  base = 'http://127.0.0.1:' + http;
  daemon = spawn(GCS, ['--data-dir', dataDir, '--http', '127.0.0.1:' + http, '--no-default-endpoints',
    '--endpoint', 'udpin:127.0.0.1:' + udpPort, '--token', TOKEN], { stdio: ['ignore', 'pipe', 'pipe'] });
  daemon.stderr.on('data', () => {});
  daemon.stdout.on('data', () => {});
  await until('the daemon and its vehicle', async () => {
    const r = await fetch(base + '/api/v1/vehicle');
    const v = await r.json();
    return v.connected && v.params.received === v.params.count;
  }, 30000);
  browser = await chromium.launch({
    executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
      '--disable-background-networking', '--disable-component-update', '--disable-sync'],
  });
  page = await browser.newPage({ viewport: { width: 1280, height: 900 } });
  page.on('console', (m) => {
    // The browser logs every 4xx/5xx response; those are checked one by one below.
    if (m.type() === 'error' && !/^Failed to load resource: the server responded with a status of/.test(m.text())) problems.push('console: ' + m.text());
  });
  page.on('response', (r) => { if (r.status() >= 400) refusals.push(r.request().method() + ' ' + new URL(r.url()).pathname + ' ' + r.status()); });
  page.on('pageerror', (e) => problems.push('page error: ' + e.message));
  page.on('dialog', (d) => d.accept());
  await page.goto(base + '/');
  await page.fill('[data-testid=token]', TOKEN);
  await page.click('[data-testid=token-save]');
  mkdirSync(SHOTS, { recursive: true });
});

after(async () => {
  if (browser) await browser.close();
  if (daemon) { daemon.kill('SIGTERM'); await new Promise((r) => setTimeout(r, 300)); daemon.kill('SIGKILL'); }
  if (dataDir) rmSync(dataDir, { recursive: true, force: true });
});

const text = (id) => page.textContent('[data-testid=' + id + ']');

test('live values arrive at the vehicle rate and change', async () => {
  await until('a roll value', async () => (await page.textContent('#v-roll')) !== '–');
  const rate = await until('the live rate', async () => {
    const m = /ATTITUDE (\d+) Hz/.exec(await text('live-rate'));
    return m && Number(m[1]) > 0 ? Number(m[1]) : null;
  });
  assert.ok(rate >= 80 && rate <= 120, 'every ATTITUDE sample reaches the page: ' + rate + ' Hz');
  const a = await page.textContent('#v-yaw');
  const b = await until('a new value', async () => { const v = await page.textContent('#v-yaw'); return v !== a ? v : null; }, 5000);
  assert.notEqual(a, b);
  assert.match(await text('link-state'), /link: up/);
  assert.match(await text('armed-state'), /disarmed/);
});

test('a gain changed in the page reaches the vehicle', async () => {
  const input = '[data-testid=param-PP_OMEGA_N]';
  await page.waitForSelector(input);
  await page.fill(input, '11');
  await page.dispatchEvent(input, 'change');
  await until('applied', async () => (await text('state-PP_OMEGA_N')) === 'applied' && (await page.inputValue(input)) === '11');
  // Ask the vehicle itself, over MAVLink, through the daemon's udpin endpoint.
  const out = execFileSync(PYTHON, ['-c', `
import os, sys
os.environ['MAVLINK20'] = '1'
from pymavlink import mavutil
m = mavutil.mavlink_connection('udpout:127.0.0.1:${udpPort}', source_system=255, source_component=191)
m.mav.heartbeat_send(6, 8, 0, 0, 0)
for _ in range(50):
    m.mav.param_request_read_send(1, 1, b'PP_OMEGA_N', -1)
    p = m.recv_match(type='PARAM_VALUE', blocking=True, timeout=0.5)
    if p and p.param_id == 'PP_OMEGA_N':
        print(p.param_value); sys.exit(0)
sys.exit('no PARAM_VALUE')
`], { timeout: 30000 }).toString().trim();
  assert.equal(Number(out), 11);
});

test('a rejected value is shown as rejected and the field reverts', async () => {
  const input = '[data-testid=param-PP_OMEGA_N]';
  expectedRefusals.push('PUT /api/v1/params/PP_OMEGA_N 422');
  await page.fill(input, '400');
  await page.dispatchEvent(input, 'change');
  await until('rejected', async () => (await text('state-PP_OMEGA_N')) === 'rejected');
  assert.equal(await page.inputValue(input), '11');
  assert.match(await text('message'), /out of range/);
  // The vehicle refuses a controller change while armed; checked below too.
});

test('the step test is refused on the ground and shows its metrics in flight', async () => {
  assert.ok(await page.isDisabled('[data-testid=step-run]'));
  await until('the reason', async () => /Arm and take off first/.test(await text('step-why')));
  await page.screenshot({ path: join(SHOTS, 'desktop-disarmed.png'), fullPage: true });
  await until('armed', async () => {
    await page.click('[data-testid=arm]');
    await new Promise((r) => setTimeout(r, 700));
    return /ARMED/.test(await text('armed-state'));
  }, 20000);
  await page.click('[data-testid=takeoff]');
  await until('the step test allowed', async () => !(await page.isDisabled('[data-testid=step-run]')), 10000);
  await page.selectOption('[data-testid=step-axis]', 'roll');
  await page.fill('[data-testid=step-deg]', '10');
  await page.click('[data-testid=step-run]');
  const rows = await until('metrics', async () => {
    const cells = await page.$$eval('[data-testid=step-metrics] tbody tr:first-child td', (t) => t.map((c) => c.textContent));
    return cells.length === 5 && cells[1] !== '–' ? cells : null;
  }, 30000);
  assert.equal(rows[0], 'this run');
  // Against the design's own prediction, with the bounds that
  // fc/tests/step_prediction.rs shows a loop gain off by 1.5 breaks.
  const design = JSON.parse(execFileSync(FC_SITL, ['design', '--controller', 'pole-placement', '--json']));
  const predicted = design.axes.find((a) => a.axis === 'roll').predicted_step;
  const [rise, overshoot, settling] = [Number(rows[1]), Number(rows[2]), Number(rows[3])];
  assert.ok(Math.abs(rise - predicted.rise_time_s) <= 0.25 * predicted.rise_time_s,
    `roll step rise ${rise} s, predicted ${predicted.rise_time_s} s`);
  assert.ok(Math.abs(overshoot - predicted.overshoot_pct) <= 2.0,
    `overshoot ${overshoot} %, predicted ${predicted.overshoot_pct} %`);
  assert.ok(Math.abs(settling - predicted.settling_time_s) <= 0.25,
    `settling ${settling} s, predicted ${predicted.settling_time_s} s`);
  assert.ok(Math.abs(Number(rows[4])) < 1, 'steady-state error ' + rows[4] + ' deg');
  await page.screenshot({ path: join(SHOTS, 'desktop-step-test.png'), fullPage: true });
  // A controller change while armed is refused by the vehicle, and the page says so.
  expectedRefusals.push('PUT /api/v1/params/CTRL_TYPE 409');
  await page.selectOption('[data-testid=controller]', '3');
  await until('refusal', async () => /only while disarmed/.test(await text('message')));
  assert.equal(await page.inputValue('[data-testid=controller]'), '0');
});

test('the identify view fits three chirp records, shows the retune and applies the model', async () => {
  // At the poles test 2 left (PP_OMEGA_N 11), where an unshaped yaw
  // command once fell into a limit cycle under the yaw chirp: the vehicle's
  // spin-up filter keeps it off the ESC limits.
  const pp = await (await fetch(base + '/api/v1/params/PP_OMEGA_N', { headers: { Authorization: 'Bearer ' + TOKEN } })).json();
  assert.equal(pp.value, 11);
  // Still flying from the step test; one chirp record per axis.
  for (const axis of ['roll', 'pitch', 'yaw']) {
    await page.selectOption('[data-testid=excite-axis]', axis);
    await page.click('[data-testid=excite]');
    await until('the ' + axis + ' chirp record', async () => new RegExp('Chirp record on ' + axis + ' done').test(await text('message')), 40000);
  }
  await until('three ticked records', async () => (await page.$$('[data-testid=identify-use]:checked')).length === 3);
  await page.click('[data-testid=identify-run]');
  const rows = await until('the estimates', async () => {
    const msg = await text('message');
    if (/Identification failed/.test(msg)) throw new Error(msg);
    const r = await page.$$eval('[data-testid=identify-estimates] tbody tr', (t) => t.map((tr) => [...tr.children].map((c) => c.textContent)));
    return r.length === 3 ? r : null;
  }, 120000).catch(async (e) => { throw new Error(e.message + '; the page says: ' + (await text('message'))); });
  // The built-in SITL vehicle is the model it flies: its inertias come back,
  // each within 5 % of the parameter in force.
  for (const [axis, value, , inForce] of rows) {
    assert.ok(Math.abs(Number(value) - Number(inForce)) < 0.05 * Number(inForce), axis + ': ' + value + ' vs ' + inForce);
  }
  assert.match(await text('identify-thrust'), /hover thrust 0\.2[67]/);
  // The fit over each axis and the predicted steps: six plots with their lines.
  assert.equal(await page.$$eval('[data-testid=identify-fits] canvas', (c) => c.length), 3);
  assert.equal(await page.$$eval('[data-testid=identify-steps] canvas', (c) => c.length), 3);
  const gains = await page.$$eval('[data-testid=identify-gains] tbody tr', (t) => t.map((tr) => [...tr.children].map((c) => c.textContent)));
  assert.deepEqual(gains.map((g) => g[0]), ['roll', 'pitch', 'yaw']);
  await page.screenshot({ path: join(SHOTS, 'desktop-identify.png'), fullPage: true });
  await page.click('[data-testid=identify-apply]');
  await until('applied', async () => /Model applied/.test(await text('message')), 30000);
  // The vehicle holds the identified roll inertia now.
  const ixx = await (await fetch(base + '/api/v1/params/MDL_IXX')).json();
  assert.ok(Math.abs(ixx.value - Number(rows[0][1])) < 1e-4, ixx.value + ' vs ' + rows[0][1]);
});

test('kill stops the vehicle and the records list shows the step record', async () => {
  await page.click('[data-testid=kill]');
  await until('disarmed', async () => /disarmed/.test(await text('armed-state')), 10000);
  await page.click('#records-refresh');
  await until('a record row', async () => (await page.$$('[data-testid=record-list] tr')).length >= 1);
  await page.setViewportSize({ width: 390, height: 844 });
  await new Promise((r) => setTimeout(r, 500));
  await page.screenshot({ path: join(SHOTS, 'phone.png'), fullPage: true });
  const overflow = await page.evaluate(() => document.documentElement.scrollWidth - window.innerWidth);
  assert.ok(overflow <= 1, 'no horizontal scrolling at phone width: ' + overflow + ' px');
});

test('no console errors and no failed requests but the provoked refusals', () => {
  assert.deepEqual(problems, []);
  const unexpected = refusals.filter((r) => !expectedRefusals.includes(r) && !/^POST \/api\/v1\/arm 409$/.test(r));
  assert.deepEqual(unexpected, [], 'unexpected failed requests');
});
