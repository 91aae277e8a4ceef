//! Checkerboard inner-corner detection with sub-pixel refinement.
//!
//! # Why it is written here rather than taken from a crate
//!
//! The candidates were `chess-corners` 2.1 (ChESS response, unordered corner points) and
//! `calib-targets` 0.16 (board grids built on `chess-corners`). Both declare
//! `rust-version = 1.91`, above this workspace's 1.89, so depending on them would raise the
//! project's minimum toolchain. `calib-targets` also pulls in seven sub-crates (ArUco, ChArUco,
//! PuzzleBoard, printing, a CLI with clap and tracing by default) for a job that needs one plain
//! chessboard. And neither reproduces OpenCV's `cornerSubPix`, whereas the calibration must
//! compare one to one with OpenCV. The detector below is about 500 lines and is tested against
//! OpenCV's own corners on OpenCV's sample images.
//!
//! # Method
//!
//! 1. Gaussian smoothing (σ = 1.5 px) and the Hessian; an X-junction of a checkerboard is a
//!    saddle, so the response `f_xy² − f_xx f_yy` is large there and about zero on straight
//!    edges of any orientation and negative on blobs.
//! 2. Local maxima of that response are kept when a ring of samples around them shows exactly
//!    four dark/bright sectors with enough contrast (the signature of an X-junction).
//! 3. Every kept candidate is refined with OpenCV's `cornerSubPix` algorithm (gradient
//!    orthogonality, 11x11 window with OpenCV's Gaussian mask, bilinear sampling of the
//!    unsmoothed image).
//! 4. The grid is grown from a seed by linear extrapolation and parallelogram prediction,
//!    and accepted only if it is a complete `cols x rows` rectangle.
//! 5. The order is OpenCV's: rows of `cols` corners, the second row on the clockwise side of
//!    the first in the image (x right, y down), and the first corner chosen by the colour of
//!    the first square where the board's parity allows it (`cols + rows` odd), else the
//!    corner nearest the image origin. On OpenCV's 26 sample images this is exactly the order
//!    OpenCV returns.
//! 6. A view is rejected (never silently used) when the refinement fails to converge at any
//!    corner of the board, which is what a blurred or low-contrast view does.

use image::GrayImage;
use std::collections::HashMap;

/// An image as `f32` samples, row-major, for interpolation and filtering.
#[derive(Clone, Debug)]
struct FloatImage {
    width: usize,
    height: usize,
    data: Vec<f32>,
}

impl FloatImage {
    fn from_gray(img: &GrayImage) -> Self {
        Self {
            width: img.width() as usize,
            height: img.height() as usize,
            data: img.as_raw().iter().map(|&v| v as f32).collect(),
        }
    }

    #[inline]
    fn at(&self, x: usize, y: usize) -> f32 {
        self.data[y * self.width + x]
    }

    /// Bilinear sample with replicated borders (OpenCV `getRectSubPix` semantics).
    #[inline]
    fn bilinear(&self, x: f64, y: f64) -> f64 {
        let xf = x.floor();
        let yf = y.floor();
        let ax = x - xf;
        let ay = y - yf;
        let w = self.width as i64;
        let h = self.height as i64;
        let cx = |v: i64| v.clamp(0, w - 1) as usize;
        let cy = |v: i64| v.clamp(0, h - 1) as usize;
        let x0 = xf as i64;
        let y0 = yf as i64;
        let (xa, xb, ya, yb) = (cx(x0), cx(x0 + 1), cy(y0), cy(y0 + 1));
        let p00 = self.at(xa, ya) as f64;
        let p10 = self.at(xb, ya) as f64;
        let p01 = self.at(xa, yb) as f64;
        let p11 = self.at(xb, yb) as f64;
        (1.0 - ay) * ((1.0 - ax) * p00 + ax * p10) + ay * ((1.0 - ax) * p01 + ax * p11)
    }

    /// Separable Gaussian blur with replicated borders.
    fn gaussian(&self, sigma: f64) -> FloatImage {
        let r = (3.0 * sigma).ceil() as i64;
        let mut k: Vec<f32> = (-r..=r)
            .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp() as f32)
            .collect();
        let s: f32 = k.iter().sum();
        k.iter_mut().for_each(|v| *v /= s);
        let (w, h, r) = (self.width, self.height, r as usize);
        // Horizontal pass: each row padded with replicated borders, then a sliding dot product.
        let mut tmp = vec![0f32; self.data.len()];
        let mut padded = vec![0f32; w + 2 * r];
        for y in 0..h {
            let row = &self.data[y * w..(y + 1) * w];
            padded[..r].fill(row[0]);
            padded[r..r + w].copy_from_slice(row);
            padded[r + w..].fill(row[w - 1]);
            for (x, o) in tmp[y * w..(y + 1) * w].iter_mut().enumerate() {
                *o = padded[x..x + k.len()]
                    .iter()
                    .zip(&k)
                    .map(|(a, b)| a * b)
                    .sum();
            }
        }
        // Vertical pass: whole rows at a time (contiguous, vectorisable).
        let mut out = vec![0f32; self.data.len()];
        for y in 0..h {
            let dst = &mut out[y * w..(y + 1) * w];
            for (i, kv) in k.iter().enumerate() {
                let yy = (y + i).saturating_sub(r).min(h - 1);
                for (o, v) in dst.iter_mut().zip(&tmp[yy * w..(yy + 1) * w]) {
                    *o += kv * v;
                }
            }
        }
        FloatImage {
            width: w,
            height: h,
            data: out,
        }
    }
}

/// Settings of the corner detector. The defaults suit boards whose squares are at least
/// about 12 px wide in the image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CornerOptions {
    /// Half-size of the `cornerSubPix` window in pixels (OpenCV's `winSize`; (5,5) → 5).
    pub subpix_half_window: usize,
    /// Iteration limit of the sub-pixel refinement.
    pub subpix_max_iters: usize,
    /// The refinement stops when a step moves the corner less than this (px).
    pub subpix_eps: f64,
    /// Smallest grey-level difference between the bright and dark sectors of a corner.
    pub min_contrast: f64,
}

impl Default for CornerOptions {
    fn default() -> Self {
        Self {
            subpix_half_window: 5,
            subpix_max_iters: 40,
            subpix_eps: 1e-3,
            min_contrast: 20.0,
        }
    }
}

/// Why a view's board was not accepted.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CornerError {
    /// Too few checkerboard-like corners in the image.
    #[error(
        "found only {found} checkerboard-like corners, a {cols}x{rows} board needs {needed}: is the board in view, lit and in focus?"
    )]
    TooFewCorners {
        /// Corners found.
        found: usize,
        /// Corners the board needs.
        needed: usize,
        /// Inner corners per row.
        cols: u32,
        /// Rows of inner corners.
        rows: u32,
    },
    /// A grid was found but of another size than the one asked for.
    #[error(
        "the largest checkerboard grid found has {found_cols}x{found_rows} inner corners, not the {cols}x{rows} asked for: check the board size (count inner corners, not squares) or whether the whole board is in view"
    )]
    WrongGrid {
        /// Columns of the grid found.
        found_cols: u32,
        /// Rows of the grid found.
        found_rows: u32,
        /// Columns asked for.
        cols: u32,
        /// Rows asked for.
        rows: u32,
    },
    /// The sub-pixel refinement did not converge at some corners of the board.
    #[error(
        "sub-pixel refinement did not converge at {failed} of {total} corners: the view is blurred or the board too small or low in contrast"
    )]
    RefinementFailed {
        /// Corners that failed.
        failed: usize,
        /// Corners of the board.
        total: usize,
    },
    /// The board size asked for is impossible.
    #[error("a board needs at least 2x2 inner corners, got {cols}x{rows}")]
    BadBoardSize {
        /// Columns asked for.
        cols: u32,
        /// Rows asked for.
        rows: u32,
    },
}

/// A candidate X-junction.
#[derive(Clone, Copy, Debug)]
struct Candidate {
    pos: [f64; 2],
    response: f32,
    converged: bool,
}

/// Finds the `cols x rows` inner corners of a checkerboard in `img`, in OpenCV's order
/// (row by row, `cols` corners per row), refined to sub-pixel accuracy. Pixel centres are at
/// integer coordinates.
///
/// The first corner is fixed by the board's colours only when `cols + rows` is odd (e.g. 9x6);
/// a board with `cols + rows` even looks the same turned by 180°, and then the corner nearest
/// the image origin is taken, which two cameras seeing the board from very different angles
/// may not agree on. Use boards with `cols + rows` odd for rigs, as OpenCV recommends.
pub fn find_corners(
    img: &GrayImage,
    cols: u32,
    rows: u32,
    opts: &CornerOptions,
) -> Result<Vec<[f64; 2]>, CornerError> {
    if cols < 2 || rows < 2 {
        return Err(CornerError::BadBoardSize { cols, rows });
    }
    let raw = FloatImage::from_gray(img);
    let smooth = raw.gaussian(1.5);
    let needed = (cols * rows) as usize;
    let mut cands = saddle_candidates(&smooth, opts);
    if cands.len() < needed {
        return Err(CornerError::TooFewCorners {
            found: cands.len(),
            needed,
            cols,
            rows,
        });
    }
    // Refine every candidate, then merge those that converged onto the same corner.
    for c in cands.iter_mut() {
        (c.pos, c.converged) = corner_subpix_checked(&raw, c.pos, opts);
    }
    cands.sort_by(|a, b| b.response.total_cmp(&a.response));
    let mut kept: Vec<Candidate> = Vec::with_capacity(cands.len());
    for c in cands {
        if kept.iter().all(|k| dist2(k.pos, c.pos) > 4.0) {
            kept.push(c);
        }
    }
    if kept.len() < needed {
        return Err(CornerError::TooFewCorners {
            found: kept.len(),
            needed,
            cols,
            rows,
        });
    }
    let pts: Vec<[f64; 2]> = kept.iter().map(|c| c.pos).collect();
    // Try seeds in order of response; keep the largest grid for the error message.
    let mut best: Option<(u32, u32)> = None;
    for seed in 0..pts.len().min(40) {
        let Some(grid) = grow_grid(&pts, seed) else {
            continue;
        };
        let (gc, gr) = (grid.cols as u32, grid.rows as u32);
        if (gc == cols && gr == rows) || (gc == rows && gr == cols) {
            let failed = grid.cells.iter().filter(|&&i| !kept[i].converged).count();
            if failed > 0 {
                return Err(CornerError::RefinementFailed {
                    failed,
                    total: needed,
                });
            }
            let ordered = order_grid(&grid, &pts, &smooth, cols, rows);
            return Ok(ordered);
        }
        if best.is_none_or(|(bc, br)| gc * gr > bc * br) {
            best = Some((gc, gr));
        }
    }
    let (found_cols, found_rows) = best.unwrap_or((0, 0));
    if found_cols * found_rows >= 4 {
        Err(CornerError::WrongGrid {
            found_cols,
            found_rows,
            cols,
            rows,
        })
    } else {
        Err(CornerError::TooFewCorners {
            found: 0,
            needed,
            cols,
            rows,
        })
    }
}

fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}

/// Saddle-point candidates: local maxima of `f_xy² − f_xx f_yy` that pass the ring test.
fn saddle_candidates(s: &FloatImage, opts: &CornerOptions) -> Vec<Candidate> {
    let (w, h) = (s.width, s.height);
    let mut resp = vec![0f32; w * h];
    let mut max_r = 0f32;
    for y in 1..h.saturating_sub(1) {
        for x in 1..w.saturating_sub(1) {
            let c = s.at(x, y);
            let fxx = s.at(x + 1, y) + s.at(x - 1, y) - 2.0 * c;
            let fyy = s.at(x, y + 1) + s.at(x, y - 1) - 2.0 * c;
            let fxy = 0.25
                * (s.at(x + 1, y + 1) + s.at(x - 1, y - 1)
                    - s.at(x + 1, y - 1)
                    - s.at(x - 1, y + 1));
            let r = fxy * fxy - fxx * fyy;
            resp[y * w + x] = r;
            max_r = max_r.max(r);
        }
    }
    if max_r <= 0.0 {
        return Vec::new();
    }
    let thr = 0.01 * max_r;
    let nms = 3usize;
    let border = 7usize;
    let mut out = Vec::new();
    for y in border..h.saturating_sub(border) {
        for x in border..w.saturating_sub(border) {
            let r = resp[y * w + x];
            if r < thr {
                continue;
            }
            let mut is_max = true;
            'n: for yy in y - nms..=y + nms {
                for xx in x - nms..=x + nms {
                    let o = resp[yy * w + xx];
                    // Ties broken by raster order so that plateaus give exactly one point.
                    if o > r || (o == r && (yy * w + xx) < (y * w + x)) {
                        is_max = false;
                        break 'n;
                    }
                }
            }
            if is_max && ring_test(s, x as f64, y as f64, opts.min_contrast) {
                out.push(Candidate {
                    pos: [x as f64, y as f64],
                    response: r,
                    converged: false,
                });
            }
        }
    }
    out
}

/// True when a ring around (x, y) shows four alternating sectors (an X-junction).
fn ring_test(s: &FloatImage, x: f64, y: f64, min_contrast: f64) -> bool {
    const N: usize = 32;
    for radius in [4.0, 6.0] {
        let mut v = [0f64; N];
        for (i, vi) in v.iter_mut().enumerate() {
            let a = i as f64 * std::f64::consts::TAU / N as f64;
            *vi = s.bilinear(x + radius * a.cos(), y + radius * a.sin());
        }
        let (mn, mx) = v
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), &c| (a.min(c), b.max(c)));
        if mx - mn < min_contrast {
            return false;
        }
        let mid = 0.5 * (mn + mx);
        let bits: Vec<bool> = v.iter().map(|&c| c > mid).collect();
        let changes = (0..N).filter(|&i| bits[i] != bits[(i + 1) % N]).count();
        if changes != 4 {
            return false;
        }
        // An X-junction is point-symmetric: opposite samples agree (a T- or L-junction at the
        // board's border does not).
        let asym = (0..N / 2).map(|i| (v[i] - v[i + N / 2]).abs()).sum::<f64>() / (N / 2) as f64;
        if asym > 0.25 * (mx - mn) {
            return false;
        }
    }
    true
}

/// OpenCV's `cornerSubPix`: moves `p` to the point where the image gradients in the window
/// are orthogonal to the vectors from the point, with OpenCV's mask `exp(-(x/w)²-(y/w)²)`.
/// Also says whether it converged (stopped by `subpix_eps` inside the window); like OpenCV, a
/// point that runs out of the window is put back where it started.
fn corner_subpix_checked(img: &FloatImage, p: [f64; 2], opts: &CornerOptions) -> ([f64; 2], bool) {
    let mut converged = false;
    let hw = opts.subpix_half_window as i64;
    let win = (2 * hw + 1) as usize;
    let mut mask = vec![0f64; win * win];
    for i in 0..win {
        let y = (i as f64 - hw as f64) / hw as f64;
        for j in 0..win {
            let x = (j as f64 - hw as f64) / hw as f64;
            mask[i * win + j] = (-y * y).exp() * (-x * x).exp();
        }
    }
    let side = win + 2;
    let mut patch = vec![0f64; side * side];
    let mut c = p;
    for _ in 0..opts.subpix_max_iters {
        for i in 0..side {
            for j in 0..side {
                patch[i * side + j] = img.bilinear(
                    c[0] + j as f64 - (hw + 1) as f64,
                    c[1] + i as f64 - (hw + 1) as f64,
                );
            }
        }
        let (mut a, mut b, mut cc, mut bb1, mut bb2) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for i in 0..win {
            let py = i as f64 - hw as f64;
            for j in 0..win {
                let m = mask[i * win + j];
                let at = |ii: usize, jj: usize| patch[ii * side + jj];
                let gx = at(i + 1, j + 2) - at(i + 1, j);
                let gy = at(i + 2, j + 1) - at(i, j + 1);
                let gxx = gx * gx * m;
                let gxy = gx * gy * m;
                let gyy = gy * gy * m;
                let px = j as f64 - hw as f64;
                a += gxx;
                b += gxy;
                cc += gyy;
                bb1 += gxx * px + gxy * py;
                bb2 += gxy * px + gyy * py;
            }
        }
        let det = a * cc - b * b;
        if det.abs() <= f64::EPSILON * f64::EPSILON {
            break;
        }
        let n = [
            c[0] + (cc * bb1 - b * bb2) / det,
            c[1] + (-b * bb1 + a * bb2) / det,
        ];
        let step2 = dist2(n, c);
        c = n;
        if c[0] < 0.0 || c[1] < 0.0 || c[0] >= img.width as f64 || c[1] >= img.height as f64 {
            break;
        }
        if step2 <= opts.subpix_eps * opts.subpix_eps {
            converged = true;
            break;
        }
    }
    if (c[0] - p[0]).abs() > hw as f64 || (c[1] - p[1]).abs() > hw as f64 {
        (p, false)
    } else {
        (c, converged)
    }
}

/// A grid of candidate indices, `cells[r * cols + c]`, in the grown (not yet OpenCV) order.
#[derive(Clone, Debug)]
struct Grid {
    cols: usize,
    rows: usize,
    cells: Vec<usize>,
}

/// Grows a grid from candidate `seed`; returns it when it is a complete rectangle.
fn grow_grid(pts: &[[f64; 2]], seed: usize) -> Option<Grid> {
    let p0 = pts[seed];
    let mut by_dist: Vec<(f64, usize)> = pts
        .iter()
        .enumerate()
        .filter(|&(i, _)| i != seed)
        .map(|(i, &q)| (dist2(p0, q), i))
        .collect();
    by_dist.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let &(d1, n1) = by_dist.first()?;
    let u = sub(pts[n1], p0);
    let n2 = by_dist.iter().skip(1).take(8).find(|&&(d, i)| {
        let v = sub(pts[i], p0);
        let cos = (u[0] * v[0] + u[1] * v[1]) / (d1.sqrt() * d.sqrt());
        cos.abs() < 0.5 && d < 2.5 * d1
    })?;
    let mut cell: HashMap<(i32, i32), usize> = HashMap::new();
    let mut used = vec![false; pts.len()];
    cell.insert((0, 0), seed);
    cell.insert((1, 0), n1);
    cell.insert((0, 1), n2.1);
    used[seed] = true;
    used[n1] = true;
    used[n2.1] = true;
    loop {
        let mut frontier: Vec<(i32, i32)> = Vec::new();
        for &(i, j) in cell.keys() {
            for (di, dj) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
                let k = (i + di, j + dj);
                if !cell.contains_key(&k) {
                    frontier.push(k);
                }
            }
        }
        frontier.sort_unstable();
        frontier.dedup();
        let mut added = false;
        for k in frontier {
            let Some((pred, step)) = predict(&cell, pts, k) else {
                continue;
            };
            let r2 = (0.3 * step).powi(2);
            let mut best: Option<(f64, usize)> = None;
            for (i, &q) in pts.iter().enumerate() {
                let d = dist2(q, pred);
                if d < r2 && best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, i));
                }
            }
            if let Some((_, i)) = best
                && !used[i]
            {
                used[i] = true;
                cell.insert(k, i);
                added = true;
            }
        }
        if !added {
            break;
        }
    }
    largest_full_rectangle(&cell)
}

/// The largest completely filled axis-aligned rectangle of grid cells (ties: the first in
/// raster order of its corner). Spurious corners next to the board extend the grown grid by a
/// few scattered cells; the board itself is the largest full rectangle.
fn largest_full_rectangle(cell: &HashMap<(i32, i32), usize>) -> Option<Grid> {
    let imin = cell.keys().map(|k| k.0).min()?;
    let imax = cell.keys().map(|k| k.0).max()?;
    let jmin = cell.keys().map(|k| k.1).min()?;
    let jmax = cell.keys().map(|k| k.1).max()?;
    let (w, h) = ((imax - imin + 1) as usize, (jmax - jmin + 1) as usize);
    // Prefix sums of occupancy.
    let mut sum = vec![0usize; (w + 1) * (h + 1)];
    for j in 0..h {
        for i in 0..w {
            let filled = cell.contains_key(&(imin + i as i32, jmin + j as i32)) as usize;
            sum[(j + 1) * (w + 1) + i + 1] =
                filled + sum[j * (w + 1) + i + 1] + sum[(j + 1) * (w + 1) + i]
                    - sum[j * (w + 1) + i];
        }
    }
    let count = |i0: usize, j0: usize, i1: usize, j1: usize| {
        sum[j1 * (w + 1) + i1] + sum[j0 * (w + 1) + i0]
            - sum[j0 * (w + 1) + i1]
            - sum[j1 * (w + 1) + i0]
    };
    let mut best: Option<(usize, usize, usize, usize)> = None;
    for j0 in 0..h {
        for i0 in 0..w {
            for j1 in j0 + 1..=h {
                for i1 in i0 + 1..=w {
                    let area = (i1 - i0) * (j1 - j0);
                    if count(i0, j0, i1, j1) == area
                        && best.is_none_or(|(a, b, c, d)| area > (c - a) * (d - b))
                    {
                        best = Some((i0, j0, i1, j1));
                    }
                }
            }
        }
    }
    let (i0, j0, i1, j1) = best?;
    let (cols, rows) = (i1 - i0, j1 - j0);
    let mut cells = Vec::with_capacity(cols * rows);
    for j in j0..j1 {
        for i in i0..i1 {
            cells.push(cell[&(imin + i as i32, jmin + j as i32)]);
        }
    }
    Some(Grid { cols, rows, cells })
}

fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

/// Predicted position of grid cell `k` from its filled neighbours, and the local step length.
fn predict(
    cell: &HashMap<(i32, i32), usize>,
    pts: &[[f64; 2]],
    k: (i32, i32),
) -> Option<([f64; 2], f64)> {
    let get = |i: i32, j: i32| cell.get(&(i, j)).map(|&n| pts[n]);
    let (i, j) = k;
    // Parallelogram from an adjacent filled corner.
    for (di, dj) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
        let (ai, aj) = (i - di, j - dj);
        let Some(a) = get(ai, aj) else { continue };
        for (ei, ej) in [(dj, di), (-dj, -di)] {
            if let (Some(b), Some(c)) = (get(ai + ei, aj + ej), get(i + ei, j + ej)) {
                let pred = [a[0] + c[0] - b[0], a[1] + c[1] - b[1]];
                let step = dist2(c, b).sqrt();
                return Some((pred, step));
            }
        }
    }
    // Linear extrapolation along a row or column.
    for (di, dj) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
        if let (Some(a), Some(b)) = (get(i - di, j - dj), get(i - 2 * di, j - 2 * dj)) {
            let pred = [2.0 * a[0] - b[0], 2.0 * a[1] - b[1]];
            return Some((pred, dist2(a, b).sqrt()));
        }
    }
    None
}

/// Puts a complete grid in OpenCV's order.
fn order_grid(
    grid: &Grid,
    pts: &[[f64; 2]],
    smooth: &FloatImage,
    cols: u32,
    rows: u32,
) -> Vec<[f64; 2]> {
    let (cols, rows) = (cols as usize, rows as usize);
    // Lay the grid out as rows of `cols`.
    let mut g: Vec<[f64; 2]> = Vec::with_capacity(cols * rows);
    if grid.cols == cols && grid.rows == rows {
        g.extend(grid.cells.iter().map(|&i| pts[i]));
    } else {
        for r in 0..rows {
            for c in 0..cols {
                g.push(pts[grid.cells[c * grid.cols + r]]);
            }
        }
    }
    // Handedness: the next row lies clockwise (image y down) of the row direction.
    let u = sub(g[1], g[0]);
    let v = sub(g[cols], g[0]);
    if u[0] * v[1] - u[1] * v[0] < 0.0 {
        g = (0..rows)
            .flat_map(|r| (0..cols).rev().map(move |c| (r, c)))
            .map(|(r, c)| g[r * cols + c])
            .collect();
    }
    // The two remaining candidates: as is, or rotated by 180°.
    let rotated: Vec<[f64; 2]> = g.iter().rev().copied().collect();
    let choose_rotated = if (cols + rows) % 2 == 1 {
        // The 180° rotation swaps the colours of the first square: use that.
        first_square_dark(&rotated, smooth, cols) && !first_square_dark(&g, smooth, cols)
    } else if cols == rows {
        false
    } else {
        rotated[0][0] + rotated[0][1] < g[0][0] + g[0][1]
    };
    if choose_rotated { rotated } else { g }
}

/// Whether the square between corners 0, 1, cols, cols+1 is darker than its neighbour
/// between corners 1, 2, cols+1, cols+2.
fn first_square_dark(g: &[[f64; 2]], s: &FloatImage, cols: usize) -> bool {
    let centre = |a: usize| {
        let q = [g[a], g[a + 1], g[a + cols], g[a + cols + 1]];
        let x = q.iter().map(|p| p[0]).sum::<f64>() / 4.0;
        let y = q.iter().map(|p| p[1]).sum::<f64>() / 4.0;
        s.bilinear(x, y)
    };
    centre(0) < centre(1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    pub(crate) fn testdata(name: &str) -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("testdata")
            .join(name)
    }

    fn reference() -> serde_json::Value {
        serde_json::from_str(
            &std::fs::read_to_string(testdata("opencv-calib-corners.json")).unwrap(),
        )
        .unwrap()
    }

    #[test]
    fn matches_opencv_corners_on_all_sample_images() {
        let r = reference();
        let corners = r["corners"].as_object().unwrap();
        let mut total = 0.0;
        let mut n = 0usize;
        let mut worst = 0.0f64;
        for (name, pts) in corners {
            let img = image::open(testdata(&format!("opencv-calib/{name}")))
                .unwrap()
                .to_luma8();
            let t = std::time::Instant::now();
            let found = find_corners(&img, 9, 6, &CornerOptions::default())
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            let el = t.elapsed();
            let pts = pts.as_array().unwrap();
            assert_eq!(found.len(), pts.len());
            let mut img_sum = 0.0;
            for (f, p) in found.iter().zip(pts) {
                let d = dist2(*f, [p[0].as_f64().unwrap(), p[1].as_f64().unwrap()]).sqrt();
                img_sum += d;
                worst = worst.max(d);
            }
            eprintln!(
                "{name}: mean {:.4} px  ({el:?})",
                img_sum / found.len() as f64
            );
            total += img_sum;
            n += found.len();
        }
        let mean = total / n as f64;
        eprintln!("mean distance to OpenCV {mean:.4} px, worst {worst:.4} px over {n} corners");
        assert!(mean < 0.1, "mean {mean}");
    }
}
