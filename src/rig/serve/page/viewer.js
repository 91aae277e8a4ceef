// The three-slider viewer of `jawkit rig serve` (paper §5, Fig. 14): the rig's T(d) evaluated
// here from its export document (rig.js), drag IK and keyframe files from the server
// (src/rig/serve/routes.rs). Three.js r185 is served from /three/ (vendored, no network).
// window.jawkitViewer exposes the state and the timings for the browser test (tests/viewer.rs).
import * as THREE from 'three';
import { OrbitControls } from '/three/OrbitControls.js';
import * as rig from '/rig.js';

const $ = (id) => document.getElementById(id);
const state = { doc: null, d: [0, 0, 0], keys: [], drag: null, ikBusy: false, playing: null, dirty: true };
const stats = { loadMs: null, frames: 0, slider: [], ik: [], played: null };
const view = {};
let pendingInput = null;
// `?measure`: a slider step's time includes the frame's rasterisation (a one-pixel read waits for
// it), not only its submission; the browser test sets it.
const MEASURE = new URLSearchParams(location.search).has('measure');
const marks = {};
let idleWaiters = [];

async function getJson(url) {
  const r = await fetch(url);
  if (!r.ok) throw new Error(`GET ${url}: ${r.status}`);
  return r.json();
}

async function post(url, body) {
  const r = await fetch(url, { method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify(body) });
  if (!r.ok) {
    const e = await r.json().catch(() => ({ error: `${r.status}` }));
    throw new Error(e.error);
  }
  return r;
}

/** A mesh from the server's binary form: u32 n, u32 m, 3n f32 positions, 3m u32 ids. */
async function getMesh(name) {
  const r = await fetch(`/api/mesh/${name}`);
  if (!r.ok) throw new Error(`GET /api/mesh/${name}: ${r.status}`);
  const buf = await r.arrayBuffer();
  const [n, m] = new Uint32Array(buf, 0, 2);
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.BufferAttribute(new Float32Array(buf, 8, 3 * n), 3));
  g.setIndex(new THREE.BufferAttribute(new Uint32Array(buf, 8 + 12 * n, 3 * m), 1));
  g.computeVertexNormals();
  g.computeBoundingSphere();
  return g;
}

/**
 * Bone, matte. A software renderer (SwiftShader, llvmpipe) gets Lambert shading: the physically
 * based shader's longer fragment program took SwiftShader 311 ms median to compile and draw
 * actor-a's first frame against 178 (README), a GPU gets the physically based one.
 */
function material(color) {
  const side = THREE.DoubleSide;
  if (stats.renderer.software) return new THREE.MeshLambertMaterial({ color, side });
  return new THREE.MeshStandardMaterial({ color, roughness: 0.65, metalness: 0, side });
}

/** Whether WebGL is drawn in software (the renderer's name, where the browser gives it). */
function software() {
  const gl = document.createElement('canvas').getContext('webgl2');
  const ext = gl && gl.getExtension('WEBGL_debug_renderer_info');
  const name = ext ? String(gl.getParameter(ext.UNMASKED_RENDERER_WEBGL)) : '';
  gl?.getExtension('WEBGL_lose_context')?.loseContext();
  return /swiftshader|llvmpipe|software/i.test(name);
}

/** Renderer, camera (z up, the actor's frame), lights, controls. */
function makeScene(canvas) {
  // A software renderer (SwiftShader, llvmpipe) draws 4× multisampling at a quarter of the speed.
  const soft = software();
  view.renderer = new THREE.WebGLRenderer({ canvas, antialias: !soft, preserveDrawingBuffer: true });
  view.renderer.setPixelRatio(soft ? 1 : window.devicePixelRatio);
  stats.renderer = { software: soft, antialias: !soft };
  view.scene = new THREE.Scene();
  view.scene.background = new THREE.Color(0xdfe4ea);
  view.camera = new THREE.PerspectiveCamera(35, 1, 1, 10000);
  view.camera.up.set(0, 0, 1);
  const sky = new THREE.HemisphereLight(0xffffff, 0x59606b, 1.6);
  sky.position.set(0, 0, 1);
  const key = new THREE.DirectionalLight(0xffffff, 1.8);
  key.position.set(-1, 1, 2);
  view.camera.add(key);
  view.scene.add(sky, view.camera);
  view.controls = new OrbitControls(view.camera, canvas);
  view.controls.addEventListener('change', () => { state.dirty = true; });
  new ResizeObserver(resize).observe(canvas);
}

function resize() {
  const c = view.renderer.domElement;
  view.renderer.setSize(c.clientWidth, c.clientHeight, false);
  view.camera.aspect = c.clientWidth / Math.max(1, c.clientHeight);
  view.camera.updateProjectionMatrix();
  state.dirty = true;
}

/** The meshes: the skull (or upper teeth) fixed, the mandible moved by T(d). */
function addMeshes(mandible, skull) {
  view.mandible = new THREE.Mesh(mandible, material(0xeadfc8));
  view.mandible.matrixAutoUpdate = false;
  view.meshes = [view.mandible];
  if (skull) view.meshes.push(new THREE.Mesh(skull, material(0xd3d0c8)));
  view.scene.add(...view.meshes);
  const marker = (color) => {
    const m = new THREE.Mesh(new THREE.SphereGeometry(1, 16, 12), new THREE.MeshBasicMaterial({ color }));
    m.visible = false;
    view.scene.add(m);
    return m;
  };
  view.picked = marker(0x1f5fd6);
  view.target = marker(0xd62f1f);
}

/** A three-quarter view from the actor's front right, slightly above, of the meshes as posed. */
function frame() {
  view.scene.updateMatrixWorld();
  const box = new THREE.Box3();
  view.meshes.forEach((m) => box.expandByObject(m));
  const centre = box.getCenter(new THREE.Vector3());
  const r = box.getSize(new THREE.Vector3()).length() / 2;
  view.picked.scale.setScalar(0.02 * r);
  view.target.scale.setScalar(0.02 * r);
  const dir = new THREE.Vector3(-0.62, -0.74, 0.26).normalize();
  view.camera.position.copy(centre).addScaledVector(dir, 3.0 * r);
  view.camera.near = 0.05 * r;
  view.camera.far = 20 * r;
  view.camera.updateProjectionMatrix();
  view.controls.target.copy(centre);
  view.controls.update();
}

/** The mandible's matrix: T(d), row-major from rig.js. */
function showPose(m) {
  view.mandible.matrix.set(...m[0], ...m[1], ...m[2], ...m[3]);
  view.mandible.matrixWorldNeedsUpdate = true;
  state.dirty = true;
}

const fmt = (v, n = 2) => (Math.abs(v) < 5e-7 ? 0 : v).toFixed(n);

/** The slider's range: the hull of the valid intervals (shown below it) at this opening. */
function setRange(j, intervals) {
  const s = $(`d${j + 1}`);
  if (intervals.length === 0) {
    $(`r${j + 1}`).textContent = 'no valid values at this opening';
    return;
  }
  const [lo, hi] = [intervals[0][0], intervals[intervals.length - 1][1]];
  s.min = lo;
  s.max = hi;
  s.step = (hi - lo) / 500;
  $(`r${j + 1}`).textContent = `valid: ${intervals.map(([a, b]) => `${fmt(a)} .. ${fmt(b)}`).join(', ')} mm`;
}

/** The incisal point's travel from d = (0, 0, 0), upper-teeth frame (x left, −y forwards, z up). */
function feedback(m) {
  const p = state.doc.incisal_point;
  const [a, b] = [rig.apply(m, p), rig.apply(view.restPose, p)];
  const dx = a.map((v, i) => v - b[i]);
  $('incisor').textContent = `${fmt(Math.hypot(...dx))} mm from closed`;
  $('incisor-parts').textContent = `left ${fmt(dx[0])}, forwards ${fmt(-dx[1])}, down ${fmt(-dx[2])} mm`;
  const ok = rig.contains(state.doc, state.d);
  $('validity').textContent = ok ? '✓ valid: within the alpha-shape bounds' : '✗ outside the bounds';
  $('validity').className = ok ? 'valid' : 'invalid';
}

/** Sets d (moved onto the bounds), the sliders' ranges and values, the pose and the feedback. */
function setD(d) {
  const doc = state.doc;
  state.d = rig.project(doc, d) ?? d;
  setRange(1, rig.ranges(doc, 'd1d2', state.d[0]));
  setRange(2, rig.ranges(doc, 'd1d3', state.d[0]));
  for (let j = 0; j < 3; j++) {
    $(`d${j + 1}`).value = state.d[j];
    $(`v${j + 1}`).textContent = fmt(state.d[j], 3);
  }
  const m = rig.pose(doc, state.d);
  showPose(m);
  feedback(m);
}

function makeSliders() {
  const [lo, hi] = state.doc.bounds.d1_range;
  const s1 = $('d1');
  s1.min = lo;
  s1.max = hi;
  s1.step = (hi - lo) / 1000;
  $('r1').textContent = `valid: ${fmt(lo, 3)} .. ${fmt(hi, 3)} (fraction of the captured opening)`;
  for (let j = 0; j < 3; j++) {
    $(`d${j + 1}`).addEventListener('input', (e) => {
      const t0 = performance.now();
      const d = [...state.d];
      d[j] = Number(e.target.value);
      setD(d);
      pendingInput = { t0, frame: stats.frames };
    });
  }
}

/** Waits until the frame is drawn: reading one pixel back blocks until the GPU is done. */
function finish() {
  const gl = view.renderer.getContext();
  gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, new Uint8Array(4));
}

/** Renders when something changed; a slider step's time to the frame that shows it is kept. */
function loop() {
  stats.frames++;
  playStep();
  if (state.dirty) {
    view.renderer.render(view.scene, view.camera);
    state.dirty = false;
    if (pendingInput && MEASURE) finish();
    if (pendingInput) {
      stats.slider.push({ ms: performance.now() - pendingInput.t0, frames: stats.frames - pendingInput.frame });
      pendingInput = null;
    }
    if (stats.loadMs === null) {
      marks.submitted = performance.now();
      finish();
      stats.loadMs = performance.now();
      stats.marks = { ...marks, firstFrame: stats.loadMs };
    }
  }
  requestAnimationFrame(loop);
}

// ---- Drag IK: pick a mandible point, drag it in the plane facing the camera. ----

function ray(e) {
  const c = view.renderer.domElement.getBoundingClientRect();
  const ndc = new THREE.Vector2(((e.clientX - c.left) / c.width) * 2 - 1, -((e.clientY - c.top) / c.height) * 2 + 1);
  const rc = new THREE.Raycaster();
  rc.setFromCamera(ndc, view.camera);
  return rc;
}

function onDown(e) {
  view.scene.updateMatrixWorld();
  const hit = ray(e).intersectObjects(view.meshes)[0];
  if (!hit || hit.object !== view.mandible) return;
  view.controls.enabled = false;
  const local = view.mandible.worldToLocal(hit.point.clone());
  const normal = view.camera.getWorldDirection(new THREE.Vector3());
  state.drag = { point: local.toArray(), from: [...state.d], plane: new THREE.Plane().setFromNormalAndCoplanarPoint(normal, hit.point), pending: null };
  view.picked.position.copy(hit.point);
  view.picked.visible = true;
  state.dirty = true;
}

function onMove(e) {
  if (!state.drag) return;
  const q = ray(e).ray.intersectPlane(state.drag.plane, new THREE.Vector3());
  if (!q) return;
  state.drag.pending = q.toArray();
  view.target.position.copy(q);
  view.target.visible = true;
  solveIk();
}

function onUp() {
  if (!state.drag) return;
  view.controls.enabled = true;
  state.drag.released = true;
  solveIk();
}

/** One IK request at a time; the newest target waits for the one in flight. */
async function solveIk() {
  const drag = state.drag;
  if (state.ikBusy || !drag) return;
  if (!drag.pending) {
    if (drag.released) finishDrag(drag);
    return;
  }
  const target = drag.pending;
  drag.pending = null;
  state.ikBusy = true;
  const t0 = performance.now();
  try {
    const r = await (await post('/api/ik', { point: drag.point, target, from: state.d })).json();
    stats.ik.push({ roundTripMs: performance.now() - t0, solveMs: r.ms, residualMm: r.residual_mm });
    setD(r.d);
    drag.last = { target, d: r.d, residualMm: r.residual_mm };
    $('ik').textContent = `IK: ${fmt(r.residual_mm)} mm from the target, ${fmt(r.ms, 2)} ms`;
    view.picked.position.fromArray(rig.apply(rig.pose(state.doc, state.d), drag.point));
  } catch (err) {
    $('status').textContent = err.message;
  }
  state.ikBusy = false;
  solveIk();
}

function finishDrag(drag) {
  view.lastDrag = { point: drag.point, from: drag.from, target: drag.last?.target, d: drag.last?.d, residualMm: drag.last?.residualMm };
  state.drag = null;
  view.picked.visible = view.target.visible = false;
  state.dirty = true;
  idleWaiters.forEach((f) => f());
  idleWaiters = [];
}

// ---- Keyframes: kept here, interpolated and written by the server. ----

function showKeys() {
  const ol = $('keys');
  ol.replaceChildren(...state.keys.map((k, i) => {
    const li = document.createElement('li');
    li.textContent = `t ${fmt(k.t)} s: (${k.d.map((v) => fmt(v, 3)).join(', ')}) `;
    const go = Object.assign(document.createElement('button'), { textContent: 'go', onclick: () => setD(k.d) });
    const del = Object.assign(document.createElement('button'), { textContent: '×', onclick: () => { state.keys.splice(i, 1); showKeys(); } });
    li.append(go, del);
    return li;
  }));
}

/** Stores the current pose at the time field's t (replacing a key at the same t). */
function addKey() {
  const t = Number($('key-time').value);
  if (!(t >= 0)) {
    $('status').textContent = `key time ${$('key-time').value}: give seconds ≥ 0`;
    return;
  }
  state.keys = state.keys.filter((k) => k.t !== t).concat([{ t, d: [...state.d] }]).sort((a, b) => a.t - b.t);
  $('key-time').value = state.keys[state.keys.length - 1].t + 1;
  $('status').textContent = '';
  showKeys();
}

function animationRequest() {
  return { keys: state.keys, fps: Number($('fps').value), smooth: $('smooth').checked };
}

async function play() {
  try {
    const r = await (await post('/api/animate.json', animationRequest())).json();
    state.playing = { frames: r.frames, start: performance.now(), shown: 0, samples: [] };
    $('status').textContent = r.moved ? `${r.moved} frames were moved onto the bounds` : '';
  } catch (err) {
    $('status').textContent = err.message;
  }
}

/**
 * Shows the pose due now. Playback is time-based: each drawn frame shows d at its own time,
 * interpolated linearly between the two animation frames (at the requested rate) around it, so
 * a frame the browser drops (software rendering, a busy page) is skipped, never shown late, and
 * the animation lasts as long as its keys say. The last frame is shown at the last key's time.
 */
function playStep() {
  const p = state.playing;
  if (!p) return;
  const f = p.frames;
  const elapsed = (performance.now() - p.start) / 1000;
  const t = Math.min(f[0].t + elapsed, f[f.length - 1].t);
  const d = dAt(f, t);
  setD(d);
  p.shown++;
  // What is shown: d moved onto the bounds (setD), not the blend of the two frames.
  if (p.samples.length < 600) p.samples.push({ t, d: [...state.d], frame: stats.frames });
  if (t >= f[f.length - 1].t) {
    stats.played = { frames: f.length, shown: p.shown, seconds: elapsed, samples: p.samples };
    state.playing = null;
  }
}

/** d at time `t` of frames `f` (sorted by t): linear between the frames around `t`. */
function dAt(f, t) {
  const j = f.findIndex((x) => x.t > t);
  if (j <= 0) return [...f[j < 0 ? f.length - 1 : 0].d];
  const [a, b] = [f[j - 1], f[j]];
  const w = (t - a.t) / (b.t - a.t);
  return a.d.map((v, k) => v + w * (b.d[k] - v));
}

async function download(ext) {
  try {
    const r = await post(`/api/animate.${ext}`, animationRequest());
    const name = (r.headers.get('Content-Disposition') || '').match(/filename="([^"]+)"/)?.[1] || `animation.${ext}`;
    const a = Object.assign(document.createElement('a'), { href: URL.createObjectURL(await r.blob()), download: name });
    a.click();
    setTimeout(() => URL.revokeObjectURL(a.href), 10000);
  } catch (err) {
    $('status').textContent = err.message;
  }
}

function wireButtons() {
  $('add-key').onclick = addKey;
  $('play').onclick = play;
  $('download-glb').onclick = () => download('glb');
  $('download-parquet').onclick = () => download('parquet');
  const c = view.renderer.domElement;
  c.addEventListener('pointerdown', onDown, { capture: true });
  window.addEventListener('pointermove', onMove);
  window.addEventListener('pointerup', onUp);
}

// ---- For the test: where a mandible point is on screen, and when a drag has finished. ----

function screenOf(local) {
  const p = new THREE.Vector3().fromArray(rig.apply(rig.pose(state.doc, state.d), local)).project(view.camera);
  const c = view.renderer.domElement.getBoundingClientRect();
  return [c.left + ((p.x + 1) / 2) * c.width, c.top + ((1 - p.y) / 2) * c.height];
}

/** A screen point over the visible mandible near the incisors: of its vertices (every
 * n/400-th) on screen, the one nearest the incisal point whose ray hits the mandible first. */
function mandiblePoint() {
  view.scene.updateMatrixWorld();
  const pos = view.mandible.geometry.getAttribute('position');
  const inc = new THREE.Vector3().fromArray(state.doc.incisal_point);
  const step = Math.max(1, Math.floor(pos.count / 400));
  const near = [];
  for (let i = 0; i < pos.count; i += step) {
    const v = new THREE.Vector3().fromBufferAttribute(pos, i);
    near.push({ v: v.toArray(), dist: v.distanceTo(inc) });
  }
  near.sort((p, q) => p.dist - q.dist);
  const c = view.renderer.domElement.getBoundingClientRect();
  for (const { v } of near.slice(0, 80)) {
    const [x, y] = screenOf(v);
    if (x < c.left || x > c.right || y < c.top || y > c.bottom) continue;
    const hit = ray({ clientX: x, clientY: y }).intersectObjects(view.meshes)[0];
    if (hit && hit.object === view.mandible) return [x, y];
  }
  return null;
}

async function main() {
  marks.scripts = performance.now();
  makeScene($('view'));
  marks.scene = performance.now();
  try {
    // The mandible is on its way while the rig document is read.
    const mandibleMesh = getMesh('mandible');
    const doc = await getJson('/api/rig');
    state.doc = doc;
    marks.rig = performance.now();
    const [mandible, skull] = await Promise.all([mandibleMesh, doc.viewer.skull ? getMesh('skull') : null]);
    marks.meshes = performance.now();
    $('title').textContent = `${doc.actor}: ${doc.model} rig`;
    view.restPose = rig.pose(doc, [0, 0, 0]);
    addMeshes(mandible, skull);
    makeSliders();
    wireButtons();
    const [lo, hi] = doc.bounds.d1_range;
    setD(rig.project(doc, [lo + 0.35 * (hi - lo), 0, 0]));
    frame();
    resize();
  } catch (err) {
    $('status').textContent = `the viewer could not start: ${err.message}`;
    throw err;
  }
  requestAnimationFrame(loop);
}

window.jawkitViewer = {
  state,
  stats,
  view,
  setD,
  screenOf,
  mandiblePoint,
  /** The mandible's matrix, row-major. */
  matrix: () => { const e = view.mandible.matrix.elements; return [0, 1, 2, 3].map((i) => [e[i], e[4 + i], e[8 + i], e[12 + i]]); },
  /** Resolves when the current drag (if any) is released and its IK answered. */
  idle: () => new Promise((f) => (state.drag ? idleWaiters.push(f) : f())),
  ready: main(),
};
