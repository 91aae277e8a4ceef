//! The three-parameter rig (Eq. 5) and its refinement.
//!
//! # Reduction (paper §3.2.2)
//!
//! From the k = 5 hierarchical NLPCA Φ_gen with encoder Φ_extr, every captured pose x gets its
//! codes c = Φ_extr(x), and two derived data sets are formed:
//! D23 = Φ_gen(0, c2, c3, 0, 0) and D45 = Φ_gen(0, 0, 0, c4, c5). A one-component NLPCA of each
//! gives Φ2(d2) and Φ3(d3); with Φ1(d1) = Φ_gen(d1, 0, 0, 0, 0) the rig is
//! Φ(d) = Φ1(d1) + Φ2(d2) + Φ3(d3).
//!
//! # The offset, counted once
//!
//! The three parts are poses of the whole se(3) space, not displacements: each contains the
//! rest pose o = Φ_gen(0, 0, 0, 0, 0) (D23 and D45 pass through o where c2 = c3 = 0 or
//! c4 = c5 = 0, and Φ1(0) = o). Summing them would count o three times, so the rig is
//!
//! Φ(d) = o + (Φ1(d1) − o) + (Φ2(d2) − o) + (Φ3(d3) − o) = Φ1(d1) + Φ2(d2) + Φ3(d3) − 2 o,
//!
//! i.e. each part contributes its displacement from the rest pose ([`compose`], tested).
//!
//! # Which pair is lateral
//!
//! The paper's components 2–3 are lateral and 4–5 protrusive. On another actor the hierarchy may
//! order them the other way (protrusion can have more variance), so the pair whose part moves
//! the incisal point more along x (the actor's left–right) is taken as lateral
//! ([`Rig::swapped`] records the swap).
//!
//! # Signs and units
//!
//! A component's sign is arbitrary, so each is oriented against the incisal point p in the
//! lower-teeth frame, placed by each captured pose: d1 grows with opening (p moves down, −z),
//! d2 towards the actor's left (+x) and d3 with protrusion (forward, −y); "grows" means a
//! positive correlation over the captured poses. The d's are NLPCA component units: the raw
//! component-layer outputs of networks trained on data centred and scaled by 0.1 / (largest
//! per-column standard deviation), so they are dimensionless and of order ±0.3.
//!
//! # The refined rig
//!
//! Eq. 5 adds the parts in se(3), so it cannot express their interaction (the lateral range and
//! shape change as the mouth opens). [`RefinedRig`] keeps every pose's (d1, d2, d3), and so their
//! meaning, and adds a residual decoder R: (d1, d2, d3) → se(3), a [3, h, 6] tanh network fitted
//! to x − Φ(d) over all captured poses: Φ_ref(d) = Φ(d) + R(d). R starts at exactly zero (its
//! output layer is zero), so the refined rig is never worse than Eq. 5 on the training poses.

use anyhow::{Result, anyhow, bail};
use glam::DVec3;
use jawkit_geometry::se3;
use jawkit_learn::{Nlpca, NlpcaConfig, NlpcaParams};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::Xi;

/// Φ1 + Φ2 + Φ3 − 2 o: the three parts' displacements from the rest pose `o`, added to it once.
pub fn compose(phi1: &Xi, phi2: &Xi, phi3: &Xi, o: &Xi) -> Xi {
    std::array::from_fn(|i| o[i] + (phi1[i] - o[i]) + (phi2[i] - o[i]) + (phi3[i] - o[i]))
}

fn to_xi(v: Vec<f64>) -> Xi {
    v.try_into().expect("six values")
}

/// The rig of Eq. 5.
#[derive(Clone, Debug)]
pub struct Rig {
    /// Φ_gen / Φ_extr: the k = 5 model (component 1 oriented: d1 grows with opening).
    pub general: Nlpca,
    /// The one-component NLPCA of the lateral data set (Φ2).
    pub lateral: Nlpca,
    /// The one-component NLPCA of the protrusive data set (Φ3).
    pub protrusive: Nlpca,
    /// Whether components 4–5 (not 2–3) of the general model are the lateral pair.
    pub swapped: bool,
}

/// The serialisable rig.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RigParams {
    /// [`Rig::general`].
    pub general: NlpcaParams,
    /// [`Rig::lateral`].
    pub lateral: NlpcaParams,
    /// [`Rig::protrusive`].
    pub protrusive: NlpcaParams,
    /// [`Rig::swapped`].
    pub swapped: bool,
}

fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let mut s = 0.0;
    for (x, y) in a.iter().zip(b) {
        s += (x - ma) * (y - mb);
    }
    s
}

fn std_dev(v: &[f64]) -> f64 {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n).sqrt()
}

impl Rig {
    /// The rest pose o = Φ_gen(0).
    pub fn offset(&self) -> Xi {
        to_xi(self.general.decode(&[0.0; 5]).expect("k = 5"))
    }

    fn pair(&self, lateral: bool) -> [usize; 2] {
        if lateral != self.swapped {
            [1, 2]
        } else {
            [3, 4]
        }
    }

    /// Φ_gen with only the components of one pair kept from `codes`.
    fn part_data(general: &Nlpca, codes: &[f64], pair: [usize; 2]) -> Xi {
        let mut c = [0.0; 5];
        for j in pair {
            c[j] = codes[j];
        }
        to_xi(general.decode(&c).expect("k = 5"))
    }

    /// D23 (or D45 when swapped) of `x`: the lateral data point.
    pub fn lateral_data(&self, x: &Xi) -> Xi {
        Self::part_data(
            &self.general,
            &self.general.encode(x).expect("d = 6"),
            self.pair(true),
        )
    }

    /// D45 (or D23 when swapped) of `x`: the protrusive data point.
    pub fn protrusive_data(&self, x: &Xi) -> Xi {
        Self::part_data(
            &self.general,
            &self.general.encode(x).expect("d = 6"),
            self.pair(false),
        )
    }

    /// Builds the rig from the k = 5 model `general` and the captured poses `data`; the two
    /// one-component models are trained with `part` (its `components` is forced to 1).
    /// `incisal` is the incisal point in the lower-teeth frame (mm), for the signs.
    pub fn build(general: &Nlpca, data: &[Xi], part: &NlpcaConfig, incisal: DVec3) -> Result<Rig> {
        if general.components() != 5 || general.dim() != 6 {
            bail!(
                "the rig needs the k = 5 NLPCA of 6-D se(3) vectors (got k = {}, d = {})",
                general.components(),
                general.dim()
            );
        }
        if data.len() < 3 {
            bail!(
                "the rig needs at least 3 captured poses (got {})",
                data.len()
            );
        }
        let codes: Vec<Vec<f64>> = data
            .iter()
            .map(|x| general.encode(x).expect("d = 6"))
            .collect();
        let d23: Vec<Xi> = codes
            .iter()
            .map(|c| Self::part_data(general, c, [1, 2]))
            .collect();
        let d45: Vec<Xi> = codes
            .iter()
            .map(|c| Self::part_data(general, c, [3, 4]))
            .collect();
        let inc_x = |d: &[Xi]| {
            std_dev(
                &d.iter()
                    .map(|x| se3::exp(*x).transform_point(incisal).x)
                    .collect::<Vec<_>>(),
            )
        };
        let swapped = inc_x(&d45) > inc_x(&d23);
        let (lat_data, pro_data) = if swapped { (d45, d23) } else { (d23, d45) };
        let mut cfg = part.clone();
        cfg.components = 1;
        let (lat, pro) = rayon::join(
            || Nlpca::train(&lat_data, &cfg),
            || Nlpca::train(&pro_data, &cfg),
        );
        let mut rig = Rig {
            general: general.clone(),
            lateral: lat.map_err(|e| {
                anyhow!("training the lateral part (one-component NLPCA of D23): {e}")
            })?,
            protrusive: pro.map_err(|e| {
                anyhow!("training the protrusive part (one-component NLPCA of D45): {e}")
            })?,
            swapped,
        };
        rig.orient(data, incisal);
        Ok(rig)
    }

    /// Flips d1, d2, d3 so that they grow with opening (incisal −z), towards the left (+x) and
    /// with protrusion (−y).
    fn orient(&mut self, data: &[Xi], incisal: DVec3) {
        let d: Vec<[f64; 3]> = data.iter().map(|x| self.encode(x)).collect();
        let p: Vec<DVec3> = data
            .iter()
            .map(|x| se3::exp(*x).transform_point(incisal))
            .collect();
        let col = |j: usize| d.iter().map(|d| d[j]).collect::<Vec<_>>();
        if correlation(&col(0), &p.iter().map(|p| -p.z).collect::<Vec<_>>()) < 0.0 {
            self.general.flip_component(0);
        }
        if correlation(&col(1), &p.iter().map(|p| p.x).collect::<Vec<_>>()) < 0.0 {
            self.lateral.flip_component(0);
        }
        if correlation(&col(2), &p.iter().map(|p| -p.y).collect::<Vec<_>>()) < 0.0 {
            self.protrusive.flip_component(0);
        }
    }

    /// (d1, d2, d3) of a pose.
    pub fn encode(&self, x: &Xi) -> [f64; 3] {
        let c = self.general.encode(x).expect("d = 6");
        let lat = Self::part_data(&self.general, &c, self.pair(true));
        let pro = Self::part_data(&self.general, &c, self.pair(false));
        [
            c[0],
            self.lateral.encode(&lat).expect("d = 6")[0],
            self.protrusive.encode(&pro).expect("d = 6")[0],
        ]
    }

    /// Φ1(d1), Φ2(d2), Φ3(d3).
    pub fn parts(&self, d: [f64; 3]) -> [Xi; 3] {
        [
            to_xi(
                self.general
                    .decode(&[d[0], 0.0, 0.0, 0.0, 0.0])
                    .expect("k = 5"),
            ),
            to_xi(self.lateral.decode(&[d[1]]).expect("k = 1")),
            to_xi(self.protrusive.decode(&[d[2]]).expect("k = 1")),
        ]
    }

    /// Φ(d) of Eq. 5, with the offset counted once ([`compose`]).
    pub fn decode(&self, d: [f64; 3]) -> Xi {
        let [a, b, c] = self.parts(d);
        compose(&a, &b, &c, &self.offset())
    }

    /// The serialisable form.
    pub fn to_params(&self) -> RigParams {
        RigParams {
            general: self.general.to_params(),
            lateral: self.lateral.to_params(),
            protrusive: self.protrusive.to_params(),
            swapped: self.swapped,
        }
    }

    /// Rebuilds a rig from [`Rig::to_params`].
    pub fn from_params(p: &RigParams) -> Result<Rig> {
        let m = |q: &NlpcaParams, what: &str| {
            Nlpca::from_params(q).map_err(|e| anyhow!("rig part `{what}`: {e}"))
        };
        Ok(Rig {
            general: m(&p.general, "general")?,
            lateral: m(&p.lateral, "lateral")?,
            protrusive: m(&p.protrusive, "protrusive")?,
            swapped: p.swapped,
        })
    }
}

/// Eq. 5 plus a residual decoder of (d1, d2, d3) that captures the parts' interaction.
#[derive(Clone, Debug)]
pub struct RefinedRig {
    /// The Eq. 5 rig; its encoder gives (d1, d2, d3).
    pub base: Rig,
    /// R(d): a k = 3 network of which only the decoder is used (mean 0).
    pub residual: Nlpca,
}

/// The serialisable refined rig.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RefinedParams {
    /// The base rig.
    pub base: RigParams,
    /// The residual network.
    pub residual: NlpcaParams,
}

/// Settings of the refinement.
#[derive(Clone, Debug, PartialEq)]
pub struct RefineConfig {
    /// Hidden width of the residual decoder.
    pub hidden: usize,
    /// Weight decay ν of the residual decoder's parameters.
    pub weight_decay: f64,
    /// L-BFGS iterations.
    pub iterations: usize,
    /// Seed of the hidden layer's initial weights.
    pub seed: u64,
}

impl RefinedRig {
    /// Fits the residual decoder to `data` − Φ(d) with every pose's d from the base rig.
    pub fn fit(base: &Rig, data: &[Xi], cfg: &RefineConfig) -> Result<RefinedRig> {
        let codes: Vec<[f64; 3]> = data.iter().map(|x| base.encode(x)).collect();
        let targets: Vec<Xi> = data
            .iter()
            .zip(&codes)
            .map(|(x, d)| {
                let y = base.decode(*d);
                std::array::from_fn(|i| x[i] - y[i])
            })
            .collect();
        let h = cfg.hidden.max(1);
        let (d, k) = (6usize, 3usize);
        let enc_len = h * d + h + k * h + k;
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        let mut weights = vec![0.0; enc_len];
        // Decoder: W3 (h × k) and b3 spread the tanh units over the codes' range; W4, b4 = 0 so
        // that R ≡ 0 at the start.
        let spread = {
            let mut s = 0.0f64;
            for j in 0..3 {
                s = s.max(std_dev(&codes.iter().map(|c| c[j]).collect::<Vec<_>>()));
            }
            if s > 0.0 { 1.0 / s } else { 1.0 }
        };
        for _ in 0..h * k {
            weights.push((rng.random::<f64>() * 2.0 - 1.0) * spread);
        }
        for _ in 0..h {
            weights.push(rng.random::<f64>() * 2.0 - 1.0);
        }
        weights.extend(std::iter::repeat_n(0.0, d * h + d));
        let params = NlpcaParams {
            layer_sizes: vec![d, h, k, h, d],
            weights,
            mean: vec![0.0; d],
            scale: base.general.scale(),
        };
        let mut residual =
            Nlpca::from_params(&params).map_err(|e| anyhow!("residual decoder: {e}"))?;
        let code_rows: Vec<Vec<f64>> = codes.iter().map(|c| c.to_vec()).collect();
        residual
            .fine_tune_decoder(&targets, &code_rows, cfg.weight_decay, cfg.iterations)
            .map_err(|e| anyhow!("fitting the refined rig's residual decoder: {e}"))?;
        Ok(RefinedRig {
            base: base.clone(),
            residual,
        })
    }

    /// (d1, d2, d3) of a pose (the base rig's).
    pub fn encode(&self, x: &Xi) -> [f64; 3] {
        self.base.encode(x)
    }

    /// Φ_ref(d) = Φ(d) + R(d).
    pub fn decode(&self, d: [f64; 3]) -> Xi {
        let y = self.base.decode(d);
        let r = self.residual.decode(&d).expect("k = 3");
        std::array::from_fn(|i| y[i] + r[i])
    }

    /// The serialisable form.
    pub fn to_params(&self) -> RefinedParams {
        RefinedParams {
            base: self.base.to_params(),
            residual: self.residual.to_params(),
        }
    }

    /// Rebuilds from [`RefinedRig::to_params`].
    pub fn from_params(p: &RefinedParams) -> Result<RefinedRig> {
        Ok(RefinedRig {
            base: Rig::from_params(&p.base)?,
            residual: Nlpca::from_params(&p.residual)
                .map_err(|e| anyhow!("residual decoder: {e}"))?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil;

    fn quick(k: usize, seed: u64) -> NlpcaConfig {
        NlpcaConfig {
            iterations: 120,
            seed,
            ..NlpcaConfig::new(k)
        }
    }

    #[test]
    fn offset_is_counted_once() {
        // An additive function f(c) = o + g1(c1) + g23 + g45 is reproduced exactly when each
        // part is the function with the other components zeroed.
        let o = [0.1, -0.2, 0.3, 1.0, -2.0, 3.0];
        let g = |s: f64, i: usize| -> Xi {
            std::array::from_fn(|j| o[j] + s * (i + j) as f64 * 0.1 + s * s * 0.01)
        };
        let (a, b, c) = (0.3, -0.7, 0.5);
        let want: Xi = std::array::from_fn(|j| {
            o[j] + (g(a, 0)[j] - o[j]) + (g(b, 1)[j] - o[j]) + (g(c, 2)[j] - o[j])
        });
        let got = compose(&g(a, 0), &g(b, 1), &g(c, 2), &o);
        for j in 0..6 {
            assert!((got[j] - want[j]).abs() < 1e-15);
        }
        // At the rest pose every part is o, and so is the sum (not 3 o).
        assert_eq!(compose(&o, &o, &o, &o), o);
    }

    #[test]
    fn rig_decodes_its_parts_oriented_and_round_trips_params() {
        let data = testutil::jaw_poses(120, 7);
        let general = Nlpca::train(&data, &quick(5, 1)).unwrap();
        let rig = Rig::build(&general, &data, &quick(1, 2), testutil::INCISAL).unwrap();
        // Eq. 5 with the offset once, and Φ(d1, ·) built from parts.
        let d = rig.encode(&data[3]);
        let [p1, p2, p3] = rig.parts(d);
        let o = rig.offset();
        let y = rig.decode(d);
        for j in 0..6 {
            assert!((y[j] - (p1[j] + p2[j] + p3[j] - 2.0 * o[j])).abs() < 1e-12);
        }
        // Signs: d1 grows with opening (incisal point moves down).
        let ds: Vec<[f64; 3]> = data.iter().map(|x| rig.encode(x)).collect();
        let inc: Vec<DVec3> = data
            .iter()
            .map(|x| se3::exp(*x).transform_point(testutil::INCISAL))
            .collect();
        let c = |j: usize, f: &dyn Fn(DVec3) -> f64| {
            correlation(
                &ds.iter().map(|d| d[j]).collect::<Vec<_>>(),
                &inc.iter().map(|p| f(*p)).collect::<Vec<_>>(),
            )
        };
        assert!(c(0, &|p| -p.z) > 0.0);
        assert!(c(1, &|p| p.x) > 0.0);
        assert!(c(2, &|p| -p.y) > 0.0);
        // Round trip through params.
        let back = Rig::from_params(&rig.to_params()).unwrap();
        assert_eq!(back.decode(d), y);
        assert_eq!(back.encode(&data[3]), d);
    }

    #[test]
    fn refined_rig_is_no_worse_on_training_poses() {
        let data = testutil::jaw_poses(120, 9);
        let pts = testutil::mandible_points();
        let general = Nlpca::train(&data, &quick(5, 1)).unwrap();
        let rig = Rig::build(&general, &data, &quick(1, 2), testutil::INCISAL).unwrap();
        let refined = RefinedRig::fit(
            &rig,
            &data,
            &RefineConfig {
                hidden: 10,
                weight_decay: 1e-6,
                iterations: 100,
                seed: 1,
            },
        )
        .unwrap();
        let err = |f: &dyn Fn(&Xi) -> Xi| {
            data.iter()
                .map(|x| crate::metric::pose_error(&pts, x, &f(x)))
                .sum::<f64>()
                / data.len() as f64
        };
        let e5 = err(&|x| rig.decode(rig.encode(x)));
        let er = err(&|x| refined.decode(refined.encode(x)));
        assert!(er < e5, "refined {er} vs Eq. 5 {e5}");
        let back = RefinedRig::from_params(&refined.to_params()).unwrap();
        let d = refined.encode(&data[0]);
        assert_eq!(back.decode(d), refined.decode(d));
    }
}
