//! The compute kernel of NLPCA training: the hierarchical objective E_H + ν Σ w² and its
//! analytic gradient, evaluated over the training data cut into tiles of samples
//! ([`TiledObjective`]), with deterministic sums; and the one-sample decoder in the same
//! operation order.

use super::TAIL_WEIGHT;
use crate::fastmath::{tanh, tanh_fused_in_place};
use crate::optim::Objective;

/// Offsets of the layers in the flat parameter vector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Layout {
    /// Data dimension.
    pub(super) d: usize,
    /// Hidden width.
    pub(super) h: usize,
    /// Components.
    pub(super) k: usize,
}

impl Layout {
    pub(super) fn w1(&self) -> usize {
        0
    }
    pub(super) fn b1(&self) -> usize {
        self.h * self.d
    }
    pub(super) fn w2(&self) -> usize {
        self.b1() + self.h
    }
    pub(super) fn b2(&self) -> usize {
        self.w2() + self.k * self.h
    }
    pub(super) fn w3(&self) -> usize {
        self.b2() + self.k
    }
    pub(super) fn b3(&self) -> usize {
        self.w3() + self.h * self.k
    }
    pub(super) fn w4(&self) -> usize {
        self.b3() + self.h
    }
    pub(super) fn b4(&self) -> usize {
        self.w4() + self.d * self.h
    }
    pub(super) fn len(&self) -> usize {
        self.b4() + self.d
    }
    /// Number of sub-networks: k nested ones, plus 2..k when k ≥ 2.
    pub(super) fn subnets(&self) -> usize {
        if self.k >= 2 { self.k + 1 } else { 1 }
    }
}

/// `y += a · x`.
#[inline(always)]
pub(super) fn axpy(a: f64, x: &[f64], y: &mut [f64]) {
    for (y, x) in y.iter_mut().zip(x) {
        *y += a * x;
    }
}

/// Dot product with four fixed partial sums (deterministic, vectorisable).
#[inline(always)]
pub(super) fn dot(a: &[f64], b: &[f64]) -> f64 {
    crate::fastmath::dot_lanes::<4>(a, b)
}

/// Samples per tile of the evaluation. Every layer works on one tile at a time with its
/// accumulators in registers (six AVX2 vectors), so a weight is loaded once per tile and the
/// six independent vector chains hide the latency of the fused multiply–adds and of tanh.
/// Measured at k = 5, n = 833 on the 2-core dev machine (ms per evaluation with gradient):
/// 8 → 0.56, 16 → 0.47, 20 → 0.46, 24 → 0.44, 28 → 0.49, 32 → 0.51. (Changing it changes
/// results in the last bits: sums over outputs and sub-networks interleave with the tiles.)
const TILE: usize = 24;

/// Lanes of the gradient and error accumulators: each tile's sum over samples is folded into
/// `LANES` partial sums (one vector), and the lanes are added once per evaluation.
const LANES: usize = 4;

/// One value per sample of a tile.
type Tile = [f64; TILE];

/// Partial sums over samples, one per lane.
type Lanes = [f64; LANES];

/// `acc += a · x`, element by element (fused).
#[inline(always)]
fn axpy_tile(acc: &mut Tile, a: f64, x: &Tile) {
    for (acc, x) in acc.iter_mut().zip(x) {
        *acc = a.mul_add(*x, *acc);
    }
}

/// `a · x`, element by element.
#[inline(always)]
fn scale_tile(a: f64, x: &Tile) -> Tile {
    std::array::from_fn(|q| a * x[q])
}

/// `back ⊙ (1 − a²)`: a gradient through tanh, from tanh's output a.
#[inline(always)]
fn through_tanh(back: &Tile, a: &Tile) -> Tile {
    std::array::from_fn(|q| back[q] * (-a[q]).mul_add(a[q], 1.0))
}

/// Adds the tile's values to the lanes: sample q goes to lane q mod `LANES`, in order.
#[inline(always)]
fn add_fold(acc: &mut Lanes, t: &Tile) {
    for c in 0..TILE / LANES {
        for l in 0..LANES {
            acc[l] += t[c * LANES + l];
        }
    }
}

/// Adds the products `a · b` to the lanes (fused): sample q goes to lane q mod `LANES`, in
/// order.
#[inline(always)]
fn add_dot_fold(acc: &mut Lanes, a: &Tile, b: &Tile) {
    for c in 0..TILE / LANES {
        for l in 0..LANES {
            acc[l] = a[c * LANES + l].mul_add(b[c * LANES + l], acc[l]);
        }
    }
}

/// `out[o] = b[o] + Σ_i w[o · inputs.len() + i] · inputs[i]` (a row-major layer), summed over
/// i in order with fused multiply–adds.
#[inline(always)]
fn affine_tiles(out: &mut [Tile], w: &[f64], b: &[f64], inputs: &[Tile]) {
    for (o, (out, row)) in out.iter_mut().zip(w.chunks_exact(inputs.len())).enumerate() {
        let mut acc = [b[o]; TILE];
        for (w, x) in row.iter().zip(inputs) {
            axpy_tile(&mut acc, *w, x);
        }
        *out = acc;
    }
}

/// tanh of every value of `tiles`, one tile (six independent vector chains) at a time.
#[inline(always)]
fn tanh_tiles(tiles: &mut [Tile]) {
    for t in tiles {
        tanh_fused_in_place(t);
    }
}

/// The lanes' total, in a fixed order.
#[inline(always)]
fn reduce(l: &Lanes) -> f64 {
    (l[0] + l[1]) + (l[2] + l[3])
}

/// The training data cut into tiles of [`TILE`] samples (the last one padded with zero samples
/// that a mask removes from every sum), and every buffer of one evaluation. Within a tile the
/// data are feature-major: one [`Tile`] per column, so every layer is a few loops over whole
/// tiles that the compiler turns into vector code, and nothing is allocated per evaluation.
/// Tiles are visited in a fixed order and every sum over samples goes to fixed lanes in a fixed
/// order, so results are reproducible bit for bit (and do not depend on the thread count: one
/// training runs on one thread).
pub(super) struct TiledObjective {
    lay: Layout,
    nu: f64,
    /// Scaled data: `x[t * d + j]` is column j of tile t.
    x: Vec<Tile>,
    /// 1 for a real sample of the last tile, 0 for padding; `None` when it is full.
    last_mask: Option<Tile>,
    /// Encoder hidden activations (h).
    a1: Vec<Tile>,
    /// Components (k).
    c: Vec<Tile>,
    /// The nested decoder pre-activation, one component added per sub-network (h).
    z: Vec<Tile>,
    /// Per sub-network (subnets × h): the decoder hidden activations, overwritten by their δ
    /// once back-propagated through W4.
    a3: Vec<Tile>,
    /// Output residuals of the current sub-network, times its weight in E_H (d).
    r: Vec<Tile>,
    /// ∂E/∂c (k).
    dc: Vec<Tile>,
    /// Gradient accumulators, one per parameter.
    grad_lanes: Vec<Lanes>,
    /// Σ r² accumulators, one per sub-network.
    err_lanes: Vec<Lanes>,
    /// E_S per sub-network after the last evaluation.
    pub(super) errors: Vec<f64>,
    /// The weight of each sub-network's E_S in the objective: 1 for the nested ones and
    /// [`TAIL_WEIGHT`] for 2..k (Scholz's E_H) unless [`TiledObjective::set_subnet_weights`]
    /// changed them.
    weights: Vec<f64>,
    /// The forward pass of every tile, kept for a later backward pass
    /// ([`TiledObjective::forward`]): per tile, [`Saved::per_tile`] tiles (empty until used).
    saved: Vec<Tile>,
    /// Whether `saved` holds a forward pass that no backward pass has used yet.
    fresh: bool,
}

/// Where one tile's forward state lies in [`TiledObjective::saved`]: the encoder activations
/// (h), the components (k), every sub-network's decoder activations (subnets × h) and its
/// masked output residuals before weighting (subnets × d).
#[derive(Clone, Copy)]
struct Saved {
    h: usize,
    k: usize,
    subnets: usize,
    d: usize,
}

impl Saved {
    fn of(lay: Layout) -> Saved {
        Saved {
            h: lay.h,
            k: lay.k,
            subnets: lay.subnets(),
            d: lay.d,
        }
    }

    fn per_tile(&self) -> usize {
        self.h + self.k + self.subnets * (self.h + self.d)
    }

    /// Tile `t`'s state cut into (a1, c, a3, residuals).
    #[inline(always)]
    fn split<'a>(
        &self,
        saved: &'a mut [Tile],
        t: usize,
    ) -> (
        &'a mut [Tile],
        &'a mut [Tile],
        &'a mut [Tile],
        &'a mut [Tile],
    ) {
        let tile = &mut saved[t * self.per_tile()..(t + 1) * self.per_tile()];
        let (a1, rest) = tile.split_at_mut(self.h);
        let (c, rest) = rest.split_at_mut(self.k);
        let (a3, res) = rest.split_at_mut(self.subnets * self.h);
        (a1, c, a3, res)
    }
}

impl TiledObjective {
    /// Tiles `scaled_rows` (scaled units) for a network of layout `lay` and weight decay `nu`.
    pub(super) fn new(lay: Layout, scaled_rows: &[Vec<f64>], nu: f64) -> TiledObjective {
        let (d, h, k) = (lay.d, lay.h, lay.k);
        let n = scaled_rows.len();
        let tiles = n.div_ceil(TILE);
        let mut x = vec![[0.0; TILE]; tiles * d];
        for (s, row) in scaled_rows.iter().enumerate() {
            let (t, q) = (s / TILE, s % TILE);
            for j in 0..d {
                x[t * d + j][q] = row[j];
            }
        }
        let last_mask = (!n.is_multiple_of(TILE))
            .then(|| std::array::from_fn(|q| if q < n % TILE { 1.0 } else { 0.0 }));
        TiledObjective {
            lay,
            nu,
            x,
            last_mask,
            a1: vec![[0.0; TILE]; h],
            c: vec![[0.0; TILE]; k],
            z: vec![[0.0; TILE]; h],
            a3: vec![[0.0; TILE]; lay.subnets() * h],
            r: vec![[0.0; TILE]; d],
            dc: vec![[0.0; TILE]; k],
            grad_lanes: vec![[0.0; LANES]; lay.len()],
            err_lanes: vec![[0.0; LANES]; lay.subnets()],
            errors: vec![0.0; lay.subnets()],
            weights: default_weights(lay),
            saved: Vec::new(),
            fresh: false,
        }
    }

    /// Weighs sub-network s's E_S by `w[s]` in the value and gradient of later evaluations
    /// (one weight per sub-network, in the order of [`TiledObjective::errors`]).
    pub(super) fn set_subnet_weights(&mut self, w: &[f64]) {
        assert_eq!(w.len(), self.weights.len(), "one weight per sub-network");
        self.weights.copy_from_slice(w);
    }

    /// The layout of the network this objective trains.
    pub(super) fn layout(&self) -> Layout {
        self.lay
    }

    /// E_H + ν Σ w², and its gradient when `grad` is given. The forward pass is the same with
    /// and without gradient, so line searches see exactly the values the gradient belongs to.
    ///
    /// Back-propagation through all sub-networks at once: sub-network s keeps the component set
    /// S_s; its decoder error δ_s (h per sample, at the first decoder layer's pre-activation)
    /// reaches component j iff j ∈ S_s, so component j receives D_j = Σ_{s ∋ j} δ_s,
    /// accumulated as a suffix sum over the nested sets plus the 2..k set.
    ///
    /// Multiply–adds are fused (`f64::mul_add`, one rounding), so the result is the same on
    /// every CPU; where the CPU has AVX-512F and FMA the code is compiled for them (8 lanes;
    /// 14–15 % less CPU than AVX2 on the dev machine's AMD EPYC, `nlpca_time`), else for AVX2
    /// and FMA, elsewhere each fused multiply–add is a libm call (same bits on every path,
    /// the last about 15 times slower on this machine).
    pub(super) fn evaluate(&mut self, w: &[f64], grad: Option<&mut [f64]>) -> f64 {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx512f") && std::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU supports AVX-512F and FMA (checked just above).
            return unsafe { self.evaluate_avx512(w, grad) };
        }
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU supports AVX2 and FMA (checked just above).
            return unsafe { self.evaluate_avx2_fma(w, grad) };
        }
        self.evaluate_body(w, grad)
    }

    /// The same code compiled for AVX2 and FMA (4 lanes instead of SSE2's 2, and the FMA
    /// instruction for `mul_add`). Rust never contracts a·b + c into FMA by itself nor reorders
    /// sums, and `mul_add` is one IEEE rounding on either path, so the results are
    /// bit-identical to the baseline path's.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn evaluate_avx2_fma(&mut self, w: &[f64], grad: Option<&mut [f64]>) -> f64 {
        self.evaluate_body(w, grad)
    }

    /// [`TiledObjective::evaluate`] compiled for AVX-512F (8 lanes; the same element-wise
    /// operations in the same order, so the same bits as `evaluate_avx2_fma`).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx2,fma")]
    pub(super) unsafe fn evaluate_avx512(&mut self, w: &[f64], grad: Option<&mut [f64]>) -> f64 {
        self.evaluate_body(w, grad)
    }

    /// [`TiledObjective::evaluate`] without the choice of instruction set.
    #[inline(always)]
    pub(super) fn evaluate_body(&mut self, w: &[f64], grad: Option<&mut [f64]>) -> f64 {
        let with_grad = grad.is_some();
        if with_grad {
            self.grad_lanes.fill([0.0; LANES]);
        }
        self.err_lanes.fill([0.0; LANES]);
        let tiles = self.tiles();
        for t in 0..tiles {
            let mask = if t + 1 == tiles { self.last_mask } else { None };
            self.tile_pass(t, mask.as_ref(), w, with_grad);
        }
        let total = self.total();
        if let Some(g) = grad {
            self.gradient(w, g);
        }
        total + self.nu * dot(w, w)
    }

    /// The number of tiles.
    fn tiles(&self) -> usize {
        self.x.len() / self.lay.d
    }

    /// E_S per sub-network from the error lanes (into [`TiledObjective::errors`]) and their
    /// weighted sum.
    #[inline(always)]
    fn total(&mut self) -> f64 {
        let mut total = 0.0;
        for ((e, l), w) in self
            .errors
            .iter_mut()
            .zip(&self.err_lanes)
            .zip(&self.weights)
        {
            *e = 0.5 * reduce(l);
            total += w * *e;
        }
        total
    }

    /// The gradient from the gradient lanes, with the weight decay's 2ν w.
    #[inline(always)]
    fn gradient(&self, w: &[f64], grad: &mut [f64]) {
        for ((g, l), w) in grad.iter_mut().zip(&self.grad_lanes).zip(w) {
            *g = reduce(l) + 2.0 * self.nu * w;
        }
    }

    /// The forward half of [`TiledObjective::evaluate`]: the value at `w` (and the errors
    /// E_S), with every tile's forward state kept, so that [`TiledObjective::backward`] can
    /// then give the gradient under sub-network weights chosen after seeing these errors
    /// (the bounded objective, `constrained.rs`) without a second forward pass. The same
    /// operations in the same order as `evaluate`, so the same bits.
    pub(super) fn forward(&mut self, w: &[f64]) -> f64 {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx512f") && std::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU supports AVX-512F and FMA (checked just above).
            return unsafe { self.forward_avx512(w) };
        }
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU supports AVX2 and FMA (checked just above).
            return unsafe { self.forward_avx2_fma(w) };
        }
        self.forward_body(w)
    }

    /// [`TiledObjective::forward`] compiled for AVX2 and FMA (see `evaluate_avx2_fma`).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn forward_avx2_fma(&mut self, w: &[f64]) -> f64 {
        self.forward_body(w)
    }

    /// [`TiledObjective::forward`] compiled for AVX-512F (8 lanes; the same element-wise
    /// operations in the same order, so the same bits as `forward_avx2_fma`).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx2,fma")]
    pub(super) unsafe fn forward_avx512(&mut self, w: &[f64]) -> f64 {
        self.forward_body(w)
    }

    /// [`TiledObjective::forward`] without the choice of instruction set.
    #[inline(always)]
    pub(super) fn forward_body(&mut self, w: &[f64]) -> f64 {
        let tiles = self.tiles();
        let per_tile = Saved::of(self.lay).per_tile();
        self.saved.resize(tiles * per_tile, [0.0; TILE]);
        self.err_lanes.fill([0.0; LANES]);
        for t in 0..tiles {
            let mask = if t + 1 == tiles { self.last_mask } else { None };
            self.tile_forward(t, mask.as_ref(), w);
        }
        self.fresh = true;
        self.total() + self.nu * dot(w, w)
    }

    /// The gradient at the `w` of the last [`TiledObjective::forward`] under the sub-network
    /// weights set now ([`TiledObjective::set_subnet_weights`]): what `evaluate(w, grad)`
    /// would give with those weights, bit for bit. Uses up the kept forward state (the
    /// back-propagation writes over it), so it needs a `forward` before each call.
    pub(super) fn backward(&mut self, w: &[f64], grad: &mut [f64]) {
        assert!(
            self.fresh,
            "TiledObjective::backward needs a forward pass first"
        );
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx512f") && std::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU supports AVX-512F and FMA (checked just above).
            return unsafe { self.backward_avx512(w, grad) };
        }
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU supports AVX2 and FMA (checked just above).
            return unsafe { self.backward_avx2_fma(w, grad) };
        }
        self.backward_body(w, grad)
    }

    /// [`TiledObjective::backward`] compiled for AVX2 and FMA (see `evaluate_avx2_fma`).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn backward_avx2_fma(&mut self, w: &[f64], grad: &mut [f64]) {
        self.backward_body(w, grad)
    }

    /// [`TiledObjective::backward`] compiled for AVX-512F (8 lanes; the same element-wise
    /// operations in the same order, so the same bits as `backward_avx2_fma`).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx2,fma")]
    pub(super) unsafe fn backward_avx512(&mut self, w: &[f64], grad: &mut [f64]) {
        self.backward_body(w, grad)
    }

    /// [`TiledObjective::backward`] without the choice of instruction set.
    #[inline(always)]
    pub(super) fn backward_body(&mut self, w: &[f64], grad: &mut [f64]) {
        self.fresh = false;
        self.grad_lanes.fill([0.0; LANES]);
        for t in 0..self.tiles() {
            self.tile_backward(t, w);
        }
        self.gradient(w, grad);
    }

    /// The forward half of [`TiledObjective::tile_pass`] into tile `t`'s kept state, the
    /// residuals kept before their sub-network's weight.
    #[inline(always)]
    fn tile_forward(&mut self, t: usize, mask: Option<&Tile>, w: &[f64]) {
        let lay = self.lay;
        let (d, h) = (lay.d, lay.h);
        let TiledObjective {
            x,
            z,
            err_lanes,
            saved,
            ..
        } = self;
        let x = &x[t * d..(t + 1) * d];
        let p = lay.split(w);
        let (a1, c, a3, res) = Saved::of(lay).split(saved, t);
        affine_tiles(a1, p.w1, p.b1, x);
        tanh_tiles(a1);
        affine_tiles(c, p.w2, p.b2, a1);
        for (z, &b) in z.iter_mut().zip(p.b3) {
            *z = [b; TILE];
        }
        for s in 0..lay.subnets() {
            let a3 = &mut a3[s * h..(s + 1) * h];
            decoder_forward(lay, s, &p, c, z, a3);
            let r = &mut res[s * d..(s + 1) * d];
            output_error(lay, 1.0, &p, x, mask, a3, r, &mut err_lanes[s]);
        }
    }

    /// The backward half of [`TiledObjective::tile_pass`] from tile `t`'s kept state: each
    /// sub-network's residuals times its weight, then the same back-propagation.
    #[inline(always)]
    fn tile_backward(&mut self, t: usize, w: &[f64]) {
        let lay = self.lay;
        let (d, h) = (lay.d, lay.h);
        let TiledObjective {
            x,
            r,
            dc,
            grad_lanes: g,
            weights,
            saved,
            ..
        } = self;
        let x = &x[t * d..(t + 1) * d];
        let p = lay.split(w);
        let (a1, c, a3, res) = Saved::of(lay).split(saved, t);
        for s in 0..lay.subnets() {
            for o in 0..d {
                r[o] = scale_tile(weights[s], &res[s * d + o]);
            }
            output_backward(lay, &p, r, &mut a3[s * h..(s + 1) * h], g);
        }
        components_backward(lay, &p, a3, c, dc, g);
        encoder_backward(lay, &p, x, a1, dc, g);
    }

    /// Adds tile `t`'s squared errors to `err_lanes` and, when `with_grad`, its gradient
    /// (without weight decay) to `grad_lanes`. `mask` zeroes the padding's residuals.
    #[inline(always)]
    fn tile_pass(&mut self, t: usize, mask: Option<&Tile>, w: &[f64], with_grad: bool) {
        let lay = self.lay;
        let (d, h) = (lay.d, lay.h);
        let TiledObjective {
            x,
            a1,
            c,
            z,
            a3,
            r,
            dc,
            grad_lanes: g,
            err_lanes,
            weights,
            ..
        } = self;
        let x = &x[t * d..(t + 1) * d];
        let p = lay.split(w);
        // Encoder.
        affine_tiles(a1, p.w1, p.b1, x);
        tanh_tiles(a1);
        affine_tiles(c, p.w2, p.b2, a1);
        // Decoder, once per sub-network: the nested ones add one component each to z.
        for (z, &b) in z.iter_mut().zip(p.b3) {
            *z = [b; TILE];
        }
        for s in 0..lay.subnets() {
            let a3 = &mut a3[s * h..(s + 1) * h];
            decoder_forward(lay, s, &p, c, z, a3);
            output_error(lay, weights[s], &p, x, mask, a3, r, &mut err_lanes[s]);
            if with_grad {
                output_backward(lay, &p, r, a3, g);
            }
        }
        if with_grad {
            components_backward(lay, &p, a3, c, dc, g);
            encoder_backward(lay, &p, x, a1, dc, g);
        }
    }
}

/// The parameter vector cut into its layers.
struct Weights<'a> {
    w1: &'a [f64],
    b1: &'a [f64],
    w2: &'a [f64],
    b2: &'a [f64],
    w3: &'a [f64],
    b3: &'a [f64],
    w4: &'a [f64],
    b4: &'a [f64],
}

impl Layout {
    /// `w` cut into its layers.
    #[inline(always)]
    fn split<'a>(&self, w: &'a [f64]) -> Weights<'a> {
        Weights {
            w1: &w[self.w1()..self.b1()],
            b1: &w[self.b1()..self.w2()],
            w2: &w[self.w2()..self.b2()],
            b2: &w[self.b2()..self.w3()],
            w3: &w[self.w3()..self.b3()],
            b3: &w[self.b3()..self.w4()],
            w4: &w[self.w4()..self.b4()],
            b4: &w[self.b4()..],
        }
    }
}

/// Sub-network `s`'s decoder hidden activations `a3` (h) from the components `c`: the nested
/// sub-networks add component s to the running pre-activation `z`; the 2..k one is the full
/// pre-activation without component 1.
#[inline(always)]
fn decoder_forward(
    lay: Layout,
    s: usize,
    p: &Weights,
    c: &[Tile],
    z: &mut [Tile],
    a3: &mut [Tile],
) {
    let k = lay.k;
    for i in 0..lay.h {
        a3[i] = if s < k {
            axpy_tile(&mut z[i], p.w3[i * k + s], &c[s]);
            z[i]
        } else {
            let w0 = p.w3[i * k];
            std::array::from_fn(|q| (-w0).mul_add(c[0][q], z[i][q]))
        };
    }
    tanh_tiles(a3);
}

/// A sub-network's output residuals `r` (d) against the data `x`, masked, added squared to
/// `err`; then multiplied by the sub-network's `weight` in the objective for the
/// back-propagation (a weight of 1 leaves the residuals' bits as they are).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn output_error(
    lay: Layout,
    weight: f64,
    p: &Weights,
    x: &[Tile],
    mask: Option<&Tile>,
    a3: &[Tile],
    r: &mut [Tile],
    err: &mut Lanes,
) {
    affine_tiles(r, p.w4, p.b4, a3);
    for o in 0..lay.d {
        let mut y = r[o];
        for q in 0..TILE {
            y[q] -= x[o][q];
        }
        if let Some(m) = mask {
            y = std::array::from_fn(|q| y[q] * m[q]);
        }
        add_dot_fold(err, &y, &y);
        r[o] = scale_tile(weight, &y);
    }
}

/// The gradient of W4 and b4 from one sub-network's residuals `r`, and its δ (the error at
/// the decoder's first pre-activation, `(W4ᵀ r) ⊙ (1 − a3²)`) written over `a3`.
#[inline(always)]
fn output_backward(lay: Layout, p: &Weights, r: &[Tile], a3: &mut [Tile], g: &mut [Lanes]) {
    let (d, h) = (lay.d, lay.h);
    for o in 0..d {
        add_fold(&mut g[lay.b4() + o], &r[o]);
    }
    let g4 = &mut g[lay.w4()..lay.b4()];
    for i in 0..h {
        let a = a3[i];
        let mut back = scale_tile(p.w4[i], &r[0]);
        add_dot_fold(&mut g4[i], &r[0], &a);
        for o in 1..d {
            add_dot_fold(&mut g4[o * h + i], &r[o], &a);
            axpy_tile(&mut back, p.w4[o * h + i], &r[o]);
        }
        a3[i] = through_tanh(&back, &a);
    }
}

/// The gradient of W3 and b3 from every sub-network's δ (`a3`, subnets × h), and ∂E/∂c
/// (`dc`): component j receives D_j = Σ_{s ≥ j} δ_s (nested sets), plus δ_tail for j ≥ 1.
#[inline(always)]
fn components_backward(
    lay: Layout,
    p: &Weights,
    a3: &[Tile],
    c: &[Tile],
    dc: &mut [Tile],
    g: &mut [Lanes],
) {
    let (h, k) = (lay.h, lay.k);
    let tail = lay.subnets() > k;
    for i in 0..h {
        let mut running = a3[(k - 1) * h + i];
        for j in (0..k).rev() {
            if j < k - 1 {
                let delta = &a3[j * h + i];
                for q in 0..TILE {
                    running[q] += delta[q];
                }
            }
            let dj: Tile = if tail && j >= 1 {
                let tail = &a3[k * h + i];
                std::array::from_fn(|q| running[q] + tail[q])
            } else {
                running
            };
            add_dot_fold(&mut g[lay.w3() + i * k + j], &dj, &c[j]);
            if i == 0 {
                dc[j] = scale_tile(p.w3[j], &dj);
            } else {
                axpy_tile(&mut dc[j], p.w3[i * k + j], &dj);
            }
        }
        // ∂E/∂b3 = Σ_s δ_s: the nested sets' sum is the last running sum.
        if tail {
            for q in 0..TILE {
                running[q] += a3[k * h + i][q];
            }
        }
        add_fold(&mut g[lay.b3() + i], &running);
    }
}

/// The gradient of the encoder (W1, b1, W2, b2) from ∂E/∂c (`dc`), the encoder activations
/// `a1` and the data `x`.
#[inline(always)]
fn encoder_backward(
    lay: Layout,
    p: &Weights,
    x: &[Tile],
    a1: &[Tile],
    dc: &[Tile],
    g: &mut [Lanes],
) {
    let (d, h, k) = (lay.d, lay.h, lay.k);
    for j in 0..k {
        add_fold(&mut g[lay.b2() + j], &dc[j]);
    }
    for i in 0..h {
        let a = a1[i];
        let mut back = scale_tile(p.w2[i], &dc[0]);
        add_dot_fold(&mut g[lay.w2() + i], &dc[0], &a);
        for j in 1..k {
            add_dot_fold(&mut g[lay.w2() + j * h + i], &dc[j], &a);
            axpy_tile(&mut back, p.w2[j * h + i], &dc[j]);
        }
        let delta = through_tanh(&back, &a);
        add_fold(&mut g[lay.b1() + i], &delta);
        for j in 0..d {
            add_dot_fold(&mut g[lay.w1() + i * d + j], &delta, &x[j]);
        }
    }
}

impl Objective for TiledObjective {
    fn value(&mut self, x: &[f64]) -> f64 {
        self.evaluate(x, None)
    }
    fn value_and_gradient(&mut self, x: &[f64], grad: &mut [f64]) -> f64 {
        self.evaluate(x, Some(grad))
    }
}

/// Scholz's weights of the sub-networks in E_H: 1 for E_{1..j}, [`TAIL_WEIGHT`] for E_{2..k}.
pub(super) fn default_weights(lay: Layout) -> Vec<f64> {
    (0..lay.subnets())
        .map(|s| if s < lay.k { 1.0 } else { TAIL_WEIGHT })
        .collect()
}

/// Decoder of one code vector in scaled units, with the same operation order as the training.
pub(super) fn decode_one(lay: Layout, w: &[f64], c: &[f64]) -> Vec<f64> {
    let Layout { d, h, k } = lay;
    let a: Vec<f64> = (0..h)
        .map(|i| {
            let mut z = w[lay.b3() + i];
            for (j, c) in c.iter().enumerate() {
                z += w[lay.w3() + i * k + j] * c;
            }
            tanh(z)
        })
        .collect();
    (0..d)
        .map(|o| {
            let mut y = w[lay.b4() + o];
            for (i, a) in a.iter().enumerate() {
                y += w[lay.w4() + o * h + i] * a;
            }
            y
        })
        .collect()
}
