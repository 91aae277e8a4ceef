//! Where a training starts: Scholz's random weights, the PCA solution, or a trained model with
//! one component fewer (a warm start).
//!
//! # Starting at PCA ([`Init::Pca`])
//!
//! A network whose tanh units work in their linear range is a linear auto-encoder, and the
//! linear auto-encoder that minimises every nested error E_{1..j} at once is PCA. So the
//! network can begin at PCA's reconstruction: with p_j the j-th principal direction of the
//! scaled data and g_j a gain,
//!
//! - encoder unit j: a1_j = tanh(g_j p_j · x), and c_j = a1_j / g_j;
//! - decoder unit j: a3_j = tanh(g_j c_j), and the output adds (p_j / g_j) · a3_j.
//!
//! tanh(z) = z (1 − z²/3 + …), so the start differs from PCA's rank-j reconstruction by a
//! relative (g_j |c_j|)² / 3 or less. g_j = min(1, reach / max_n |p_j · x_n|) keeps every
//! pre-activation within ±`reach` while no weight grows beyond 1/g_j (a gain of 1 where the
//! component is already small keeps the weight-decay term low). The remaining hidden units
//! start with Scholz's random weights in [−0.1, 0.1] on their inputs and zero on their outputs,
//! so they change nothing at the start but receive a gradient at once (the network is not held
//! on the linear saddle).
//!
//! # Growing a model by one component ([`warm_weights`])
//!
//! A trained k-component model becomes the start of a k + 1 one: its weights are copied, the
//! new component's code c_{k+1} = q · x comes from one new encoder unit, and one new decoder
//! unit adds u · c_{k+1} to the output, both in the linear range as above; the new component
//! is not connected to the old units. Every sub-network that leaves c_{k+1} out is exactly the
//! old one, so E_{1..j} for j ≤ k are unchanged. (q, u) is the best rank-one linear map from
//! the data to the old model's residual R = X − Φ(X) (reduced-rank regression: B = X⁺ R, v the
//! leading right singular vector of X B, q = B v, u = v), so E_{1..k+1} starts at or below
//! E_{1..k} (to the tanh's curvature).

use nalgebra::DMatrix;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use super::kernel::Layout;
use crate::{LearnError, Pca};

/// How the weights of a training start.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize, Default)]
pub enum Init {
    /// Uniform in [−0.1, 0.1] from the seed, as Scholz does.
    #[default]
    Random,
    /// At PCA's reconstruction (module docs); `reach` bounds the tanh units' pre-activations
    /// over the training data (0.1: tanh within 0.34 % of linear).
    Pca {
        /// The largest |pre-activation| of a component's units over the data (> 0).
        reach: f64,
    },
}

/// The default reach of the linear units: tanh(0.1) is within 0.34 % of 0.1.
pub const DEFAULT_REACH: f64 = 0.1;

impl Init {
    /// [`Init::Pca`] with the default reach, [`DEFAULT_REACH`].
    pub const PCA: Init = Init::Pca {
        reach: DEFAULT_REACH,
    };
}

/// Uniform in [−0.1, 0.1].
fn draw(rng: &mut ChaCha8Rng) -> f64 {
    rng.random::<f64>() * 0.2 - 0.1
}

/// The gain that keeps g · |c| ≤ reach over `codes`, and at most 1.
fn gain(codes: impl Iterator<Item = f64>, reach: f64) -> f64 {
    let top = codes.fold(0.0f64, |m, c| m.max(c.abs()));
    if top > 0.0 {
        (reach / top).min(1.0)
    } else {
        1.0
    }
}

/// Random input weights and zero output weights for hidden units `from..h` of a layout whose
/// other weights are already set (encoder: W1 rows, b1; decoder: W3 rows, b3).
fn spare_units(lay: Layout, w: &mut [f64], from: usize, rng: &mut ChaCha8Rng) {
    let Layout { d, h, k } = lay;
    for i in from..h {
        for j in 0..d {
            w[lay.w1() + i * d + j] = draw(rng);
        }
        w[lay.b1() + i] = draw(rng);
        for j in 0..k {
            w[lay.w3() + i * k + j] = draw(rng);
        }
        w[lay.b3() + i] = draw(rng);
    }
}

/// Sets hidden unit `unit` of encoder and decoder to carry component `j` linearly: code
/// c_j = tanh(g q · x)/g (plus nothing else), output += u · tanh(g c_j)/g.
fn linear_unit(lay: Layout, w: &mut [f64], unit: usize, j: usize, q: &[f64], u: &[f64], g: f64) {
    let Layout { d, h, k } = lay;
    for (o, q) in q.iter().enumerate() {
        w[lay.w1() + unit * d + o] = g * q;
    }
    w[lay.w2() + j * h + unit] = 1.0 / g;
    w[lay.w3() + unit * k + j] = g;
    for (o, u) in u.iter().enumerate() {
        w[lay.w4() + o * h + unit] = u / g;
    }
}

/// The initial weights of `lay` at PCA's reconstruction of the (centred, scaled) rows.
pub(super) fn pca_weights(
    lay: Layout,
    scaled: &[Vec<f64>],
    reach: f64,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<f64>, LearnError> {
    check(lay, reach, 0)?;
    let pca = Pca::fit(scaled)?;
    let mut w = vec![0.0; lay.len()];
    spare_units(lay, &mut w, lay.k.min(pca.components.len()), rng);
    for (j, p) in pca.components.iter().take(lay.k).enumerate() {
        let codes = scaled
            .iter()
            .map(|x| p.iter().zip(x).map(|(p, x)| p * x).sum::<f64>());
        linear_unit(lay, &mut w, j, j, p, p, gain(codes, reach));
    }
    Ok(w)
}

/// Refuses a reach that is not positive and a layout with fewer hidden units than the linear
/// units it needs (`k`, or one more than `old_h` for a warm start).
fn check(lay: Layout, reach: f64, old_h: usize) -> Result<(), LearnError> {
    if !(reach > 0.0 && reach.is_finite()) {
        return Err(LearnError::InvalidSetting {
            name: "init.reach".into(),
            value: reach.to_string(),
            why: "must be finite and > 0 (default 0.1)".into(),
        });
    }
    let need = if old_h > 0 { old_h + 1 } else { lay.k };
    if lay.h < need {
        return Err(LearnError::InvalidSetting {
            name: "hidden".into(),
            value: lay.h.to_string(),
            why: format!("a start from PCA or a smaller model needs at least {need} hidden units"),
        });
    }
    Ok(())
}

/// The best rank-one linear map x ↦ u (q · x) onto `residual` (module docs): (q, u), u of
/// unit length. None when the residual has nothing the data can explain linearly.
pub(super) fn rank_one_fit(x: &[Vec<f64>], residual: &[Vec<f64>]) -> Option<(Vec<f64>, Vec<f64>)> {
    let (n, d) = (x.len(), x.first()?.len());
    let xm = DMatrix::from_fn(n, d, |i, j| x[i][j]);
    let rm = DMatrix::from_fn(n, d, |i, j| residual[i][j]);
    let b = xm.clone().pseudo_inverse(1e-12).ok()? * rm;
    let fitted = &xm * &b;
    let svd = fitted.svd(false, true);
    let v_t = svd.v_t?;
    let top = (0..svd.singular_values.len())
        .max_by(|&a, &c| svd.singular_values[a].total_cmp(&svd.singular_values[c]))?;
    if svd.singular_values[top] <= 0.0 {
        return None;
    }
    let v: Vec<f64> = v_t.row(top).iter().copied().collect();
    let q: Vec<f64> = (0..d)
        .map(|r| (0..d).map(|c| b[(r, c)] * v[c]).sum())
        .collect();
    Some((q, v))
}

/// What a warm start grows from.
pub(super) struct Start<'a> {
    /// The smaller model's layout (k components).
    pub(super) old: Layout,
    /// Its weights.
    pub(super) old_w: &'a [f64],
    /// The reach of the new component's linear units.
    pub(super) reach: f64,
    /// Whether the smaller model's sub-networks must stay exactly as they are while training
    /// ([`super::Grow::NewOnly`]): the new decoder units then see the new component only.
    pub(super) keep_old: bool,
}

/// The initial weights of `lay` (k + 1 components) grown from `start.old` (k components);
/// `residual` is the old model's x − Φ(x) for every scaled row (module docs).
pub(super) fn warm_weights(
    lay: Layout,
    start: &Start<'_>,
    scaled: &[Vec<f64>],
    residual: &[Vec<f64>],
    rng: &mut ChaCha8Rng,
) -> Result<Vec<f64>, LearnError> {
    let old = start.old;
    check(lay, start.reach, old.h)?;
    if lay.k != old.k + 1 || lay.d != old.d {
        return Err(LearnError::InvalidSetting {
            name: "components".into(),
            value: lay.k.to_string(),
            why: format!("a warm start grows a {}-component model by one", old.k),
        });
    }
    let mut w = vec![0.0; lay.len()];
    spare_units(lay, &mut w, old.h + 1, rng);
    if start.keep_old {
        for i in old.h..lay.h {
            for j in 0..old.k {
                w[lay.w3() + i * lay.k + j] = 0.0;
            }
            w[lay.b3() + i] = 0.0;
        }
    }
    copy_old(lay, old, start.old_w, &mut w);
    if let Some((q, u)) = rank_one_fit(scaled, residual) {
        let codes = scaled
            .iter()
            .map(|x| q.iter().zip(x).map(|(q, x)| q * x).sum::<f64>());
        linear_unit(lay, &mut w, old.h, old.k, &q, &u, gain(codes, start.reach));
    }
    Ok(w)
}

/// The weights of `lay` that only the sub-networks with the new component (index `old.k`)
/// use: the new encoder units (W1 rows, b1), the new component's W2 row and b2, its W3 column,
/// and the new decoder units' output columns of W4. (The new decoder units' other W3 entries
/// and b3 stay at zero, so they are silent while the new component is.)
pub(super) fn new_only(lay: Layout, old: Layout) -> Vec<usize> {
    let Layout { d, h, k } = lay;
    let new = old.k;
    let mut free = Vec::new();
    for i in old.h..h {
        free.extend((0..d).map(|j| lay.w1() + i * d + j));
        free.push(lay.b1() + i);
    }
    free.extend((0..h).map(|i| lay.w2() + new * h + i));
    free.push(lay.b2() + new);
    free.extend((0..h).map(|i| lay.w3() + i * k + new));
    for o in 0..d {
        free.extend((old.h..h).map(|i| lay.w4() + o * h + i));
    }
    free.sort_unstable();
    free
}

/// Copies every weight of the old layout into the new one (same d, more units and one more
/// component); the new entries are left as they are.
fn copy_old(lay: Layout, old: Layout, o: &[f64], w: &mut [f64]) {
    let (d, h, k) = (old.d, old.h, old.k);
    for i in 0..h {
        for j in 0..d {
            w[lay.w1() + i * d + j] = o[old.w1() + i * d + j];
        }
        w[lay.b1() + i] = o[old.b1() + i];
        for j in 0..k {
            w[lay.w3() + i * lay.k + j] = o[old.w3() + i * k + j];
        }
        w[lay.b3() + i] = o[old.b3() + i];
    }
    for j in 0..k {
        for i in 0..h {
            w[lay.w2() + j * lay.h + i] = o[old.w2() + j * h + i];
        }
        w[lay.b2() + j] = o[old.b2() + j];
    }
    for r in 0..d {
        for i in 0..h {
            w[lay.w4() + r * lay.h + i] = o[old.w4() + r * h + i];
        }
        w[lay.b4() + r] = o[old.b4() + r];
    }
}
