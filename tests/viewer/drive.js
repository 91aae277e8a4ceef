// Drives `jawkit rig serve`'s page in Debian's headless Chromium through Playwright (pinned in
// package.json), as a person would: keyboard and mouse on the sliders and the mandible, clicks
// on the keyframe buttons. Prints one JSON object for tests/viewer.rs to check against jawkit.
//
//   node drive.js URL OUT_DIR
//
// Writes OUT_DIR/viewer.png (a screenshot) and the two downloads. Exits 1 on a page error.
'use strict';
const fs = require('fs');
const os = require('os');
const path = require('path');
const { chromium } = require('playwright-core');

const CHROMIUM = '/usr/bin/chromium';
// Without the background-networking flags a closed network refuses Chromium's own connections
// and slows the start; SwiftShader gives WebGL without a GPU (--enable-unsafe-swiftshader opts
// in explicitly, as newer Chromium no longer falls back to it by itself).
const ARGS = ['--headless', '--no-sandbox', '--disable-gpu', '--enable-unsafe-swiftshader', '--disable-quic',
  '--no-first-run', '--disable-background-networking', '--disable-component-update', '--disable-sync'];

const [url, out] = process.argv.slice(2);
if (!url || !out) {
  console.error('usage: node drive.js URL OUT_DIR');
  process.exit(2);
}
if (!fs.existsSync(CHROMIUM)) {
  console.error(`${CHROMIUM} is missing: install Debian's chromium (apt-get install chromium), as scripts/test does`);
  process.exit(2);
}

/** Sets slider j (0..2) to the fraction f of its current range, as a drag of it would. */
async function slideTo(page, j, f) {
  await page.evaluate(([j, f]) => {
    const s = document.getElementById(`d${j + 1}`);
    s.value = Number(s.min) + f * (Number(s.max) - Number(s.min));
    s.dispatchEvent(new Event('input', { bubbles: true }));
  }, [j, f]);
}

/** The pose as the page shows it: d, the mandible's matrix, and the sliders' ranges. */
async function shown(page) {
  return page.evaluate(() => {
    const v = window.jawkitViewer;
    const range = (id) => [Number(document.getElementById(id).min), Number(document.getElementById(id).max)];
    return { d: v.state.d, matrix: v.matrix(), d2_range: range('d2'), d3_range: range('d3'), valid: document.getElementById('validity').className };
  });
}

async function sliders(page) {
  const poses = [];
  for (const [f1, f2, f3] of [[0.2, 0.5, 0.5], [0.55, 0.8, 0.3], [0.85, 0.25, 0.7]]) {
    await slideTo(page, 0, f1);
    await slideTo(page, 1, f2);
    await slideTo(page, 2, f3);
    poses.push(await shown(page));
  }
  return poses;
}

/** 30 presses of the arrow keys on the d1 slider, one animation frame apart. */
async function steps(page) {
  await page.focus('#d1');
  for (let i = 0; i < 30; i++) {
    await page.keyboard.press(i < 15 ? 'ArrowRight' : 'ArrowLeft');
    await page.evaluate(() => new Promise((f) => requestAnimationFrame(() => requestAnimationFrame(f))));
  }
  return page.evaluate(() => window.jawkitViewer.stats.slider.slice(-30));
}

/** From a half-open pose, drags a visible point near the incisors 36 px down and 10 px right
 * in 12 moves. */
async function drag(page) {
  await slideTo(page, 0, 0.4);
  await slideTo(page, 1, 0.5);
  await slideTo(page, 2, 0.5);
  const at = await page.evaluate(() => window.jawkitViewer.mandiblePoint());
  if (!at) throw new Error('no mandible point is visible to drag');
  await page.mouse.move(at[0], at[1]);
  await page.mouse.down();
  for (let i = 1; i <= 12; i++) {
    await page.mouse.move(at[0] + (10 * i) / 12, at[1] + (36 * i) / 12);
    await page.waitForTimeout(16);
  }
  await page.mouse.up();
  await page.evaluate(() => window.jawkitViewer.idle());
  return page.evaluate(() => ({ ...window.jawkitViewer.view.lastDrag, ik: window.jawkitViewer.stats.ik }));
}

/** Two keys (the current pose at t = 0, another at t = 1), played, then both downloads. */
async function keyframes(page) {
  await page.fill('#key-time', '0');
  await page.click('#add-key');
  await slideTo(page, 0, 0.7);
  await page.fill('#key-time', '1');
  await page.click('#add-key');
  const keys = await page.evaluate(() => window.jawkitViewer.state.keys);
  await page.click('#play');
  // Drop frames on purpose: three times during the second of playback, the page is busy for
  // 150 ms (as a slow software renderer would keep it); the pose shown must still be the one due.
  await page.waitForFunction(() => window.jawkitViewer.state.playing !== null, null, { timeout: 10000 });
  for (let i = 0; i < 3; i++) {
    await page.evaluate(() => new Promise((f) => requestAnimationFrame(() => { const t = performance.now(); while (performance.now() - t < 150); f(); })));
    await page.waitForTimeout(80);
  }
  await page.waitForFunction(() => window.jawkitViewer.stats.played !== null, null, { timeout: 10000 });
  const played = await page.evaluate(() => window.jawkitViewer.stats.played);
  const files = {};
  for (const ext of ['glb', 'parquet']) {
    const [dl] = await Promise.all([page.waitForEvent('download'), page.click(`#download-${ext}`)]);
    files[ext] = path.join(out, dl.suggestedFilename());
    await dl.saveAs(files[ext]);
  }
  return { keys, played, files };
}

async function main() {
  const profile = fs.mkdtempSync(path.join(os.tmpdir(), 'jawkit-chromium-'));
  const t0 = Date.now();
  const ctx = await chromium.launchPersistentContext(profile, {
    executablePath: CHROMIUM, headless: true, args: ARGS, viewport: { width: 1000, height: 640 }, acceptDownloads: true,
  });
  const errors = [];
  try {
    const page = ctx.pages()[0] || (await ctx.newPage());
    page.on('pageerror', (e) => errors.push(String(e)));
    page.on('console', (m) => m.type() === 'error' && errors.push(m.text()));
    const launchMs = Date.now() - t0;
    await page.goto(`${url}?measure`);
    await page.waitForFunction(() => window.jawkitViewer && window.jawkitViewer.stats.loadMs !== null, null, { timeout: 20000 });
    const load = await page.evaluate(() => ({
      loadMs: window.jawkitViewer.stats.loadMs,
      marks: window.jawkitViewer.stats.marks,
      domContentLoadedMs: performance.getEntriesByType('navigation')[0].domContentLoadedEventEnd,
      webgl: (() => { const g = document.createElement('canvas').getContext('webgl2'); const x = g && g.getExtension('WEBGL_debug_renderer_info'); return x ? g.getParameter(x.UNMASKED_RENDERER_WEBGL) : String(!!g); })(),
      title: document.getElementById('title').textContent,
      software: window.jawkitViewer.stats.renderer.software,
      material: window.jawkitViewer.view.mandible.material.type,
      // What the page requested.
      resources: performance.getEntriesByType('resource').map((e) => ({ path: new URL(e.name).pathname, initiator: e.initiatorType })),
    }));
    const poses = await sliders(page);
    const slider = await steps(page);
    const dragged = await drag(page);
    const keys = await keyframes(page);
    await page.evaluate(() => window.jawkitViewer.setD(window.jawkitViewer.state.keys[1].d));
    await page.evaluate(() => new Promise((f) => requestAnimationFrame(() => requestAnimationFrame(f))));
    const screenshot = path.join(out, 'viewer.png');
    await page.screenshot({ path: screenshot });
    const status = await page.textContent('#status');
    console.log(JSON.stringify({ launchMs, load, poses, slider, drag: dragged, keyframes: keys, screenshot, status, errors }));
  } finally {
    await ctx.close();
    fs.rmSync(profile, { recursive: true, force: true });
  }
  process.exit(errors.length ? 1 : 0);
}

main().catch((e) => {
  console.error(e && e.stack ? e.stack : String(e));
  process.exit(1);
});
