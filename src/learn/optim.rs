//! Unconstrained minimisers for smooth objectives: Polak–Ribière conjugate gradient with a
//! golden-section line search (the optimiser of Scholz's NLPCA), L-BFGS, and L-BFGS with
//! stall detection, restarts and early termination ([`lbfgs_restarting`], NLPCA's default).
//!
//! Comparisons are written `!(a < b)` on purpose: they are also true when a value is NaN,
//! which must count as "no progress".
//!
//! All are deterministic (fixed operation order; restart kicks come from a seeded RNG) and work
//! on a flat parameter vector, so the NLPCA training and any stage that fine-tunes a composed
//! decoder share them.

#![allow(clippy::neg_cmp_op_on_partial_ord)]

/// A smooth function of a parameter vector with an analytic gradient.
pub trait Objective {
    /// f(x).
    fn value(&mut self, x: &[f64]) -> f64;
    /// f(x), writing ∇f(x) into `grad` (same length as `x`).
    fn value_and_gradient(&mut self, x: &[f64], grad: &mut [f64]) -> f64;
}

/// What a minimiser did.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OptimReport {
    /// The objective at the returned parameters.
    pub value: f64,
    /// Iterations (line searches) performed.
    pub iterations: usize,
    /// Objective evaluations, with or without gradient.
    pub evaluations: usize,
}

/// Dot product with eight fixed partial sums: deterministic, vectorisable, and with enough
/// independent additions in flight that the L-BFGS two-loop recursion (2m dot products per
/// iteration) is not bound by the latency of one accumulator.
#[inline(always)]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    crate::fastmath::dot_lanes::<8>(a, b)
}

fn step_to(out: &mut [f64], x: &[f64], a: f64, d: &[f64]) {
    for ((o, x), d) in out.iter_mut().zip(x).zip(d) {
        *o = x + a * d;
    }
}

/// Polak–Ribière conjugate gradient with a golden-section line search, as in Scholz's NLPCA.
///
/// Each iteration brackets the minimum along the search direction (growing the step by the
/// golden ratio) and then narrows the bracket by golden-section search to a relative width of
/// 1e-3 (at most 40 evaluations). β = max(0, gᵀ(g − g_prev) / g_prevᵀ g_prev) (PR+); the
/// direction restarts at steepest descent when the error rises, when the direction is not a
/// descent direction, and every `x.len()` iterations. Stops after `max_iterations`, or when no
/// step along steepest descent lowers the error.
pub fn conjugate_gradient<O: Objective>(
    obj: &mut O,
    x: &mut [f64],
    max_iterations: usize,
) -> OptimReport {
    const PHI: f64 = 1.618_033_988_749_895;
    let n = x.len();
    let mut g = vec![0.0; n];
    let mut g_new = vec![0.0; n];
    let mut trial = vec![0.0; n];
    let mut f = obj.value_and_gradient(x, &mut g);
    let mut evaluations = 1;
    let mut d: Vec<f64> = g.iter().map(|v| -v).collect();
    let mut step = 1.0 / dot(&g, &g).sqrt().max(1e-300);
    let mut iterations = 0;
    let mut since_restart = 0;
    while iterations < max_iterations {
        let slope = dot(&g, &d);
        if !(slope < 0.0) {
            d.iter_mut().zip(&g).for_each(|(d, g)| *d = -g);
            since_restart = 0;
            if dot(&g, &g) == 0.0 {
                break;
            }
            continue;
        }
        iterations += 1;
        // Bracket: a < b < c with f(b) below f(a) and f(c).
        let mut phi_eval = |a: f64, trial: &mut [f64], evals: &mut usize| {
            step_to(trial, x, a, &d);
            *evals += 1;
            obj.value(trial)
        };
        let (a, fa) = (0.0, f);
        let mut b = step;
        let mut fb = phi_eval(b, &mut trial, &mut evaluations);
        let mut shrinks = 0;
        while !(fb < fa) && shrinks < 60 {
            b /= PHI * PHI;
            fb = phi_eval(b, &mut trial, &mut evaluations);
            shrinks += 1;
        }
        if !(fb < fa) {
            // No decrease even for a tiny step.
            if since_restart == 0 {
                break;
            }
            d.iter_mut().zip(&g).for_each(|(d, g)| *d = -g);
            since_restart = 0;
            continue;
        }
        let mut c = b * (1.0 + PHI);
        let mut fc = phi_eval(c, &mut trial, &mut evaluations);
        let mut grows = 0;
        let mut lo = a;
        while fc < fb && grows < 60 {
            lo = b;
            b = c;
            fb = fc;
            c = b + PHI * (b - lo);
            fc = phi_eval(c, &mut trial, &mut evaluations);
            grows += 1;
        }
        // Golden-section search on [lo, c] around b.
        let (mut l, mut r) = (lo, c);
        let (mut m, mut fm) = (b, fb);
        let mut iters = 0;
        while (r - l) > 1e-3 * m.abs() && iters < 40 {
            let right = (r - m) > (m - l);
            let probe = if right {
                m + (r - m) / (PHI * PHI)
            } else {
                m - (m - l) / (PHI * PHI)
            };
            let fp = phi_eval(probe, &mut trial, &mut evaluations);
            if fp < fm {
                if right {
                    l = m;
                } else {
                    r = m;
                }
                m = probe;
                fm = fp;
            } else if right {
                r = probe;
            } else {
                l = probe;
            }
            iters += 1;
        }
        step_to(&mut trial, x, m, &d);
        x.copy_from_slice(&trial);
        let f_new = obj.value_and_gradient(x, &mut g_new);
        evaluations += 1;
        step = m;
        let gg = dot(&g, &g);
        let beta = ((dot(&g_new, &g_new) - dot(&g_new, &g)) / gg).max(0.0);
        since_restart += 1;
        let restart = f_new > f || since_restart >= n || !beta.is_finite();
        for (d, gn) in d.iter_mut().zip(&g_new) {
            *d = if restart { -gn } else { -gn + beta * *d };
        }
        if restart {
            since_restart = 0;
        }
        std::mem::swap(&mut g, &mut g_new);
        f = f_new;
    }
    OptimReport {
        value: f,
        iterations,
        evaluations,
    }
}

/// Limited-memory BFGS with `memory` correction pairs and a strong-Wolfe line search
/// (Nocedal and Wright, Algorithms 3.5 and 3.6: c₁ = 1e-4, c₂ = 0.9, first trial step 1,
/// doubling while the slope is still negative, then zooming by safeguarded quadratic
/// interpolation).
///
/// Correction pairs with sᵀy ≤ 1e-12 ‖s‖ ‖y‖ are skipped (keeps the inverse Hessian estimate
/// positive definite). When a line search fails the memory is cleared and steepest descent is
/// tried once more; a second failure stops the run (the optimum is reached to rounding).
///
/// This is [`lbfgs_restarting`] with restarts switched off.
pub fn lbfgs<O: Objective>(
    obj: &mut O,
    x: &mut [f64],
    max_iterations: usize,
    memory: usize,
) -> OptimReport {
    lbfgs_restarting(
        obj,
        x,
        &LbfgsSettings {
            max_iterations,
            memory,
            ..LbfgsSettings::plain()
        },
    )
}

/// Settings of [`lbfgs_restarting`]: L-BFGS that notices when it stalls on a plateau.
///
/// Every `window` iterations the objective is compared with its value `window` iterations
/// before. When the relative decrease (f_before − f_now) / |f_now| is below `stall_tolerance`,
/// the run has stalled: while restarts remain, the correction memory is cleared and every
/// parameter is moved by a small deterministic kick, `kick · (|x_i| + 0.01) · u_i` with u_i
/// uniform in [−1, 1] from `ChaCha8Rng::seed_from_u64(seed + restart)`; the kicked point is
/// kept only if the run later ends below the best value seen, otherwise the best point is
/// returned. With no restart left the run stops early (the relative-improvement termination).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LbfgsSettings {
    /// Maximum iterations (line searches) in all.
    pub max_iterations: usize,
    /// Number of correction pairs kept.
    pub memory: usize,
    /// Iterations between stall checks; 0 switches stall detection (and restarts) off.
    pub window: usize,
    /// Relative decrease per window below which the run counts as stalled.
    pub stall_tolerance: f64,
    /// How many times a stalled run is restarted before it stops.
    pub restarts: usize,
    /// Relative size of the random kick at a restart (0: only the memory is cleared).
    pub kick: f64,
    /// Seed of the kicks.
    pub seed: u64,
}

impl LbfgsSettings {
    /// Plain L-BFGS: 3000 iterations, memory 10, no stall detection.
    pub fn plain() -> LbfgsSettings {
        LbfgsSettings {
            max_iterations: 3000,
            memory: 10,
            window: 0,
            stall_tolerance: 0.0,
            restarts: 0,
            kick: 0.0,
            seed: 0,
        }
    }
}

/// L-BFGS ([`lbfgs`]) with stall detection, restarts and early termination, see
/// [`LbfgsSettings`]. Deterministic: the kicks come from a seeded ChaCha8 generator. Returns
/// the best point seen (in `x`) and its value.
pub fn lbfgs_restarting<O: Objective>(
    obj: &mut O,
    x: &mut [f64],
    settings: &LbfgsSettings,
) -> OptimReport {
    let n = x.len();
    let max_iterations = settings.max_iterations;
    let mut g = vec![0.0; n];
    let mut g_new = vec![0.0; n];
    let mut trial = vec![0.0; n];
    let mut d = vec![0.0; n];
    let mut mem = Corrections::new(settings.memory.max(1), n);
    let mut f = obj.value_and_gradient(x, &mut g);
    let mut evaluations = 1;
    let mut iterations = 0;
    let mut failed_once = false;
    let mut best_x = x.to_vec();
    let mut best_f = f;
    let mut window_f = f;
    let mut since_check = 0;
    let mut restarts_done = 0;
    while iterations < max_iterations {
        if settings.window > 0 && since_check >= settings.window {
            since_check = 0;
            let stalled = !((window_f - f) > settings.stall_tolerance * f.abs());
            window_f = f;
            if stalled {
                if f < best_f {
                    best_f = f;
                    best_x.copy_from_slice(x);
                }
                if restarts_done >= settings.restarts {
                    break;
                }
                // Restart from the best point seen, kicked.
                x.copy_from_slice(&best_x);
                kick(x, settings, restarts_done);
                restarts_done += 1;
                mem.clear();
                failed_once = false;
                f = obj.value_and_gradient(x, &mut g);
                evaluations += 1;
                window_f = f;
            }
        }
        // Two-loop recursion: d = -H g.
        mem.direction(&mut d, &g);
        let mut slope = dot(&g, &d);
        if !(slope < 0.0) {
            d.iter_mut().zip(&g).for_each(|(d, g)| *d = -g);
            slope = dot(&g, &d);
            if slope == 0.0 {
                break;
            }
        }
        iterations += 1;
        since_check += 1;
        let accepted = wolfe_line_search(
            obj,
            x,
            f,
            &d,
            slope,
            &mut trial,
            &mut g_new,
            &mut evaluations,
        );
        let Some(f_new) = accepted else {
            if failed_once || mem.is_empty() {
                if settings.window > 0 && restarts_done < settings.restarts {
                    // Converged to rounding here: let the next check restart.
                    since_check = settings.window;
                    window_f = f;
                    continue;
                }
                break;
            }
            failed_once = true;
            mem.clear();
            continue;
        };
        failed_once = false;
        mem.update(x, &trial, &g, &g_new);
        x.copy_from_slice(&trial);
        std::mem::swap(&mut g, &mut g_new);
        f = f_new;
    }
    if settings.window > 0 && !(f <= best_f) {
        x.copy_from_slice(&best_x);
        f = best_f;
    }
    OptimReport {
        value: f,
        iterations,
        evaluations,
    }
}

/// Moves every parameter by the restart kick `kick · (|x_i| + 0.01) · u_i`, u_i uniform in
/// [−1, 1] from `ChaCha8Rng::seed_from_u64(seed + restart)`.
fn kick(x: &mut [f64], settings: &LbfgsSettings, restart: usize) {
    use rand::{RngExt, SeedableRng};
    let mut rng =
        rand_chacha::ChaCha8Rng::seed_from_u64(settings.seed.wrapping_add(restart as u64));
    for v in x.iter_mut() {
        let u = rng.random::<f64>() * 2.0 - 1.0;
        *v += settings.kick * (v.abs() + 0.01) * u;
    }
}

/// The L-BFGS correction pairs (s = x_new − x, y = g_new − g, ρ = 1 / sᵀy), oldest first, at
/// most `memory` of them, with the scratch buffers of the next pair and of the recursion.
struct Corrections {
    memory: usize,
    s_hist: Vec<Vec<f64>>,
    y_hist: Vec<Vec<f64>>,
    rho_hist: Vec<f64>,
    alpha: Vec<f64>,
    s_new: Vec<f64>,
    y_new: Vec<f64>,
}

impl Corrections {
    fn new(memory: usize, n: usize) -> Corrections {
        Corrections {
            memory,
            s_hist: Vec::with_capacity(memory),
            y_hist: Vec::with_capacity(memory),
            rho_hist: Vec::with_capacity(memory),
            alpha: vec![0.0; memory],
            s_new: vec![0.0; n],
            y_new: vec![0.0; n],
        }
    }

    fn is_empty(&self) -> bool {
        self.s_hist.is_empty()
    }

    /// Forgets every pair (the next direction is steepest descent).
    fn clear(&mut self) {
        self.s_hist.clear();
        self.y_hist.clear();
        self.rho_hist.clear();
    }

    /// d = −H g ([`two_loop`]).
    fn direction(&mut self, d: &mut [f64], g: &[f64]) {
        two_loop(
            d,
            g,
            &self.s_hist,
            &self.y_hist,
            &self.rho_hist,
            &mut self.alpha,
        );
    }

    /// Adds the pair of the step from `x` to `trial` (gradients `g`, `g_new`) when its
    /// curvature sᵀy is clearly positive.
    fn update(&mut self, x: &[f64], trial: &[f64], g: &[f64], g_new: &[f64]) {
        for ((s, t), x) in self.s_new.iter_mut().zip(trial).zip(x) {
            *s = t - x;
        }
        for ((y, a), b) in self.y_new.iter_mut().zip(g_new).zip(g) {
            *y = a - b;
        }
        let (s_new, y_new) = (&self.s_new, &self.y_new);
        let sy = dot(s_new, y_new);
        if sy > 1e-12 * dot(s_new, s_new).sqrt() * dot(y_new, y_new).sqrt() {
            // Once the memory is full, the oldest pair's buffers become the next scratch
            // buffers (no allocation per iteration).
            let n = self.s_new.len();
            let (s_spare, y_spare) = if self.s_hist.len() == self.memory {
                self.rho_hist.remove(0);
                (self.s_hist.remove(0), self.y_hist.remove(0))
            } else {
                (vec![0.0; n], vec![0.0; n])
            };
            self.s_hist
                .push(std::mem::replace(&mut self.s_new, s_spare));
            self.y_hist
                .push(std::mem::replace(&mut self.y_new, y_spare));
            self.rho_hist.push(1.0 / sy);
        }
    }
}

/// The L-BFGS two-loop recursion (Nocedal and Wright, Algorithm 7.4): d = −H g with the
/// inverse Hessian estimate H of the correction pairs (oldest first) and the initial scaling
/// γ = sᵀy / yᵀy of the newest pair (with no pair: steepest descent of length at most 1).
///
/// Where the CPU has AVX2 the same code is compiled for it (4 lanes instead of SSE2's 2):
/// Rust neither fuses nor reorders these additions and products, so the bits are the same.
fn two_loop(
    d: &mut [f64],
    g: &[f64],
    s_hist: &[Vec<f64>],
    y_hist: &[Vec<f64>],
    rho_hist: &[f64],
    alpha: &mut [f64],
) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx512f") {
        // SAFETY: the CPU supports AVX-512F (checked just above).
        return unsafe { two_loop_avx512(d, g, s_hist, y_hist, rho_hist, alpha) };
    }
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked just above).
        return unsafe { two_loop_avx2(d, g, s_hist, y_hist, rho_hist, alpha) };
    }
    two_loop_body(d, g, s_hist, y_hist, rho_hist, alpha)
}

/// [`two_loop`] compiled for AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn two_loop_avx2(
    d: &mut [f64],
    g: &[f64],
    s_hist: &[Vec<f64>],
    y_hist: &[Vec<f64>],
    rho_hist: &[f64],
    alpha: &mut [f64],
) {
    two_loop_body(d, g, s_hist, y_hist, rho_hist, alpha)
}

/// [`two_loop`] compiled for AVX-512F (the same operations in the same order: the same bits).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2")]
unsafe fn two_loop_avx512(
    d: &mut [f64],
    g: &[f64],
    s_hist: &[Vec<f64>],
    y_hist: &[Vec<f64>],
    rho_hist: &[f64],
    alpha: &mut [f64],
) {
    two_loop_body(d, g, s_hist, y_hist, rho_hist, alpha)
}

/// [`two_loop`] without the choice of instruction set.
#[inline(always)]
fn two_loop_body(
    d: &mut [f64],
    g: &[f64],
    s_hist: &[Vec<f64>],
    y_hist: &[Vec<f64>],
    rho_hist: &[f64],
    alpha: &mut [f64],
) {
    d.iter_mut().zip(g).for_each(|(d, g)| *d = -g);
    let m = s_hist.len();
    for i in (0..m).rev() {
        alpha[i] = rho_hist[i] * dot(&s_hist[i], d);
        let a = alpha[i];
        d.iter_mut().zip(&y_hist[i]).for_each(|(d, y)| *d -= a * y);
    }
    if m > 0 {
        let gamma = dot(&s_hist[m - 1], &y_hist[m - 1]) / dot(&y_hist[m - 1], &y_hist[m - 1]);
        d.iter_mut().for_each(|d| *d *= gamma);
    } else {
        let scale = 1.0 / dot(g, g).sqrt().max(1e-300);
        d.iter_mut().for_each(|d| *d *= scale.min(1.0));
    }
    for i in 0..m {
        let b = rho_hist[i] * dot(&y_hist[i], d);
        let c = alpha[i] - b;
        d.iter_mut().zip(&s_hist[i]).for_each(|(d, s)| *d += c * s);
    }
}

/// Finds a step a along `d` satisfying the strong Wolfe conditions. On success `trial` holds
/// x + a d, `g_trial` the gradient there, and the value is returned.
#[allow(clippy::too_many_arguments)]
fn wolfe_line_search<O: Objective>(
    obj: &mut O,
    x: &[f64],
    f0: f64,
    d: &[f64],
    slope0: f64,
    trial: &mut [f64],
    g_trial: &mut [f64],
    evaluations: &mut usize,
) -> Option<f64> {
    const C1: f64 = 1e-4;
    const C2: f64 = 0.9;
    let mut eval = |a: f64, trial: &mut [f64], g: &mut [f64], evaluations: &mut usize| {
        step_to(trial, x, a, d);
        *evaluations += 1;
        let f = obj.value_and_gradient(trial, g);
        (f, dot(g, d))
    };
    let sufficient = |a: f64, f: f64| f.is_finite() && f <= f0 + C1 * a * slope0;
    let curvature = |s: f64| s.abs() <= -C2 * slope0;
    // (step, value, slope) of the bracket ends.
    let (mut lo, mut hi);
    let mut prev = (0.0, f0, slope0);
    let mut a = 1.0;
    let mut i = 0;
    loop {
        let (f, s) = eval(a, trial, g_trial, evaluations);
        if !sufficient(a, f) || (i > 0 && f >= prev.1) {
            lo = prev;
            hi = (a, f, s);
            break;
        }
        if curvature(s) {
            return Some(f);
        }
        if s >= 0.0 {
            lo = (a, f, s);
            hi = prev;
            break;
        }
        prev = (a, f, s);
        a *= 2.0;
        i += 1;
        if i >= 30 {
            // Still descending after growing the step 2^30 times: take it.
            return Some(f);
        }
    }
    for _ in 0..30 {
        let (al, fl, sl) = lo;
        let ah = hi.0;
        let width = ah - al;
        // Minimiser of the quadratic through (al, fl, sl) and (ah, fh), safeguarded.
        let denom = 2.0 * (hi.1 - fl - sl * width);
        let mut a = if hi.1.is_finite() && denom > 0.0 {
            al - sl * width * width / denom
        } else {
            al + 0.5 * width
        };
        let (min, max) = if width > 0.0 {
            (al + 0.1 * width, ah - 0.1 * width)
        } else {
            (ah - 0.1 * width, al + 0.1 * width)
        };
        if !(a >= min && a <= max) {
            a = al + 0.5 * width;
        }
        let (f, s) = eval(a, trial, g_trial, evaluations);
        if !sufficient(a, f) || f >= fl {
            hi = (a, f, s);
        } else {
            if curvature(s) {
                return Some(f);
            }
            if s * (ah - al) >= 0.0 {
                hi = lo;
            }
            lo = (a, f, s);
        }
        if (hi.0 - lo.0).abs() <= 1e-14 * lo.0.abs().max(1e-300) {
            break;
        }
    }
    // No Wolfe point found: accept the best sufficient-decrease step if there is one.
    if lo.0 > 0.0 && lo.1 < f0 {
        let (f, _) = eval(lo.0, trial, g_trial, evaluations);
        return Some(f);
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_two_loop_recursion_is_the_same_on_both_instruction_sets() {
        // `two_loop` takes the AVX2 path where the CPU has it; `two_loop_body` here is the
        // baseline build. 37 values leave a remainder after the 8 lanes.
        let v = |seed: f64, n: usize| -> Vec<f64> {
            (0..n).map(|i| (seed * (i as f64 + 1.0)).sin()).collect()
        };
        let n = 37;
        let s_hist: Vec<Vec<f64>> = (0..5).map(|m| v(0.3 + m as f64, n)).collect();
        let y_hist: Vec<Vec<f64>> = (0..5).map(|m| v(1.7 + m as f64, n)).collect();
        let rho: Vec<f64> = s_hist
            .iter()
            .zip(&y_hist)
            .map(|(s, y)| 1.0 / dot(s, y))
            .collect();
        let g = v(0.11, n);
        let (mut d1, mut d2) = (vec![0.0; n], vec![0.0; n]);
        let (mut a1, mut a2) = (vec![0.0; 5], vec![0.0; 5]);
        two_loop(&mut d1, &g, &s_hist, &y_hist, &rho, &mut a1);
        two_loop_body(&mut d2, &g, &s_hist, &y_hist, &rho, &mut a2);
        assert!(d1.iter().zip(&d2).all(|(a, b)| a.to_bits() == b.to_bits()));
        assert!(
            d1.iter().zip(&g).any(|(d, g)| *d != -g),
            "the pairs change d"
        );
    }

    /// The Rosenbrock function in 4 dimensions (minimum 0 at all ones).
    struct Rosenbrock;
    impl Objective for Rosenbrock {
        fn value(&mut self, x: &[f64]) -> f64 {
            let mut g = vec![0.0; x.len()];
            self.value_and_gradient(x, &mut g)
        }
        fn value_and_gradient(&mut self, x: &[f64], g: &mut [f64]) -> f64 {
            g.iter_mut().for_each(|g| *g = 0.0);
            let mut f = 0.0;
            for i in 0..x.len() - 1 {
                let a = x[i + 1] - x[i] * x[i];
                let b = 1.0 - x[i];
                f += 100.0 * a * a + b * b;
                g[i] += -400.0 * a * x[i] - 2.0 * b;
                g[i + 1] += 200.0 * a;
            }
            f
        }
    }

    /// A convex quadratic ½ xᵀ diag(1..n) x − Σ x (minimum at x_i = 1/i).
    struct Quadratic;
    impl Objective for Quadratic {
        fn value(&mut self, x: &[f64]) -> f64 {
            let mut g = vec![0.0; x.len()];
            self.value_and_gradient(x, &mut g)
        }
        fn value_and_gradient(&mut self, x: &[f64], g: &mut [f64]) -> f64 {
            let mut f = 0.0;
            for (i, (x, g)) in x.iter().zip(g.iter_mut()).enumerate() {
                let a = (i + 1) as f64;
                f += 0.5 * a * x * x - x;
                *g = a * x - 1.0;
            }
            f
        }
    }

    #[test]
    fn both_minimise_rosenbrock() {
        let mut x = vec![-1.2, 1.0, -1.2, 1.0];
        let r = lbfgs(&mut Rosenbrock, &mut x, 500, 10);
        assert!(r.value < 1e-12, "{r:?}");
        assert!(x.iter().all(|v| (v - 1.0).abs() < 1e-5), "{x:?}");
        let mut x = vec![-1.2, 1.0, -1.2, 1.0];
        let r = conjugate_gradient(&mut Rosenbrock, &mut x, 2000);
        assert!(r.value < 1e-8, "{r:?}");
        assert!(x.iter().all(|v| (v - 1.0).abs() < 1e-3), "{x:?}");
    }

    #[test]
    fn cg_solves_a_quadratic_in_about_n_steps() {
        let mut x = vec![0.0; 8];
        let r = conjugate_gradient(&mut Quadratic, &mut x, 30);
        for (i, v) in x.iter().enumerate() {
            assert!((v - 1.0 / (i + 1) as f64).abs() < 1e-4, "{x:?} {r:?}");
        }
        let mut y = vec![0.0; 8];
        lbfgs(&mut Quadratic, &mut y, 100, 5);
        for (i, v) in y.iter().enumerate() {
            assert!((v - 1.0 / (i + 1) as f64).abs() < 1e-8, "{y:?}");
        }
    }

    #[test]
    fn restarting_lbfgs_without_window_is_plain_lbfgs() {
        let mut x = vec![-1.2, 1.0, -1.2, 1.0];
        let a = lbfgs(&mut Rosenbrock, &mut x, 40, 7);
        let mut y = vec![-1.2, 1.0, -1.2, 1.0];
        let settings = LbfgsSettings {
            max_iterations: 40,
            memory: 7,
            ..LbfgsSettings::plain()
        };
        let b = lbfgs_restarting(&mut Rosenbrock, &mut y, &settings);
        assert_eq!(a, b);
        assert_eq!(x, y);
    }

    #[test]
    fn stalled_runs_stop_early_and_restarts_keep_the_best_point() {
        // A quadratic converges in a few iterations; the stall check then ends the run long
        // before the cap.
        let mut x = vec![0.0; 8];
        let settings = LbfgsSettings {
            max_iterations: 10_000,
            memory: 5,
            window: 20,
            stall_tolerance: 1e-9,
            ..LbfgsSettings::plain()
        };
        let r = lbfgs_restarting(&mut Quadratic, &mut x, &settings);
        assert!(r.iterations <= 40, "{r:?}");
        for (i, v) in x.iter().enumerate() {
            assert!((v - 1.0 / (i + 1) as f64).abs() < 1e-8, "{x:?}");
        }
        // With kicks, the result is still the minimum (the best point is kept), the extra
        // restarts cost evaluations, and the same seed gives the same bits.
        let kicked = LbfgsSettings {
            restarts: 3,
            kick: 0.1,
            seed: 7,
            ..settings
        };
        let mut y = vec![0.0; 8];
        let a = lbfgs_restarting(&mut Rosenbrock, &mut y, &kicked);
        let mut z = vec![0.0; 8];
        let b = lbfgs_restarting(&mut Rosenbrock, &mut z, &kicked);
        assert_eq!(a, b);
        assert_eq!(y, z);
        assert!(a.value < 1e-10, "{a:?}");
        let mut w = vec![0.0; 8];
        let plain = lbfgs_restarting(&mut Rosenbrock, &mut w, &settings);
        assert!(a.evaluations > plain.evaluations, "{a:?} {plain:?}");
        assert!(!(a.value > plain.value.max(1e-10)), "{a:?} {plain:?}");
    }
}
