// The rig evaluated from its export document (docs/rig-export.md, "jawkit-rig/2") alone:
// T(d) and the bounds, in the page, so that a slider step needs no round trip. The browser test
// (tests/viewer.rs) checks T(d) against `jawkit rig pose` and the ranges against its bounds check.

/** One decoder network at the codes c: tanh layer, linear layer, then y / scale + mean. */
export function net(n, c) {
  const a = n.W1.map((row, i) => Math.tanh(n.b1[i] + row.reduce((s, w, j) => s + w * c[j], 0)));
  return n.W2.map((row, o) => (n.b2[o] + row.reduce((s, w, i) => s + w * a[i], 0)) / n.scale[o] + n.mean[o]);
}

/** The se(3) vector (ω, v) of the relative pose at d (Eq. 5, plus the residual when refined). */
export function xi(doc, d) {
  const c = d.map((v, j) => v / doc.parameters[j].unit.gain + doc.parameters[j].unit.code_offset);
  const dec = doc.decoders;
  const p1 = net(dec.opening, [c[0]]);
  const p2 = net(dec.lateral, [c[1]]);
  const p3 = net(dec.protrusive, [c[2]]);
  const o = net(dec.general, [0, 0, 0, 0, 0]);
  let x = p1.map((v, i) => v + p2[i] + p3[i] - 2 * o[i]);
  if (doc.model === 'refined') {
    const r = net(dec.residual, d);
    x = x.map((v, i) => v + r[i]);
  }
  return x;
}

/** The SE(3) exponential of (ω, v): the row-major 4×4 [R t; 0 1]. */
export function exp(x) {
  const [wx, wy, wz] = x;
  const th2 = wx * wx + wy * wy + wz * wz;
  const th = Math.sqrt(th2);
  // sin θ / θ, (1 − cos θ) / θ², (θ − sin θ) / θ³, by their series near 0.
  const small = th < 1e-4;
  const a = small ? 1 - th2 / 6 : Math.sin(th) / th;
  const b = small ? 0.5 - th2 / 24 : (1 - Math.cos(th)) / th2;
  const c = small ? 1 / 6 - th2 / 120 : (th - Math.sin(th)) / (th2 * th);
  const W = [[0, -wz, wy], [wz, 0, -wx], [-wy, wx, 0]];
  const W2 = W.map((r, i) => r.map((_, j) => W[i][0] * W[0][j] + W[i][1] * W[1][j] + W[i][2] * W[2][j]));
  const id = (i, j) => (i === j ? 1 : 0);
  const R = W.map((r, i) => r.map((w, j) => id(i, j) + a * w + b * W2[i][j]));
  const V = W.map((r, i) => r.map((w, j) => id(i, j) + b * w + c * W2[i][j]));
  const t = V.map((r) => r[0] * x[3] + r[1] * x[4] + r[2] * x[5]);
  return [[...R[0], t[0]], [...R[1], t[1]], [...R[2], t[2]], [0, 0, 0, 1]];
}

/** T(d), row-major 4×4: lower-teeth frame to upper-teeth frame, mm. */
export function pose(doc, d) {
  return exp(xi(doc, d));
}

/** M p for a row-major 4×4 and a point. */
export function apply(m, p) {
  return [0, 1, 2].map((i) => m[i][0] * p[0] + m[i][1] * p[1] + m[i][2] * p[2] + m[i][3]);
}

/** The sorted y where the line x = const crosses the loops (an edge counts on [min, max) of x). */
export function crossings(loops, x) {
  const ys = [];
  for (const l of loops) {
    for (let i = 0; i < l.length; i++) {
      const [a, b] = [l[i], l[(i + 1) % l.length]];
      if ((a[0] <= x && x < b[0]) || (b[0] <= x && x < a[0])) {
        ys.push(a[1] + ((x - a[0]) / (b[0] - a[0])) * (b[1] - a[1]));
      }
    }
  }
  return ys.sort((p, q) => p - q);
}

/** The valid intervals [[lo, hi], ...] of d2 ('d1d2') or d3 ('d1d3') at opening d1. */
export function ranges(doc, shape, d1) {
  const ys = crossings(doc.bounds[shape], d1);
  const out = [];
  for (let i = 0; i + 1 < ys.length; i += 2) out.push([ys[i], ys[i + 1]]);
  return out;
}

/** Whether d lies within both alpha shapes. */
export function contains(doc, d) {
  const inside = (iv, v) => iv.some(([a, b]) => a < v && v < b);
  return inside(ranges(doc, 'd1d2', d[0]), d[1]) && inside(ranges(doc, 'd1d3', d[0]), d[2]);
}

/** The point of the intervals nearest v, a millionth of its interval's width inside. */
export function nearest(intervals, v) {
  let best = null;
  for (const [a, b] of intervals) {
    const e = 1e-6 * (b - a);
    const x = v > a && v < b ? v : Math.min(Math.max(v, a + e), b - e);
    if (best === null || Math.abs(x - v) < Math.abs(best - v)) best = x;
  }
  return best;
}

/** d at opening d1 with d2 and d3 moved to their nearest valid values; null where there are none. */
function atOpening(doc, d1, d) {
  const d2 = nearest(ranges(doc, 'd1d2', d1), d[1]);
  const d3 = nearest(ranges(doc, 'd1d3', d1), d[2]);
  return d2 === null || d3 === null ? null : [d1, d2, d3];
}

/**
 * d moved onto the bounds as `--clamp` does (src/rig/project.rs): d1 clamped to its range and
 * kept, d2 and d3 moved to the nearest valid value at that opening; where the opening has none
 * (its very ends, a gap), the nearest opening that has them, in steps of 1/400 of the range.
 */
export function project(doc, d) {
  const [lo, hi] = doc.bounds.d1_range;
  const d1 = Math.min(Math.max(d[0], lo), hi);
  const step = (hi - lo) / 400;
  for (let k = 0; k <= 400; k++) {
    for (const s of k === 0 ? [0] : [1, -1]) {
      const p = atOpening(doc, Math.min(Math.max(d1 + s * k * step, lo), hi), d);
      if (p !== null) return p;
    }
  }
  return null;
}
