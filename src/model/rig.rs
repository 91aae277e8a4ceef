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
//! # The parts fitted together
//!
//! Each part is first fitted to its own data set: Φ1 is the general network's first component,
//! Φ2 and Φ3 one-component NLPCAs of D23 and D45. None is fitted to what the poses need of it,
//! and Eq. 5 is an additive model, so [`Rig::fit_parts`] fits the three decoders together to
//! the captured poses, every pose's codes held (its encoders stay the paper's). For that Φ1
//! gets a decoder of its own ([`Rig::opening`], `Nlpca::component`: it starts as
//! Φ_gen(c1, 0, 0, 0, 0) exactly), since the general network's decoder also gives o and the
//! part data, and the parts may be widened first (`Nlpca::widened`: exact until the fit uses
//! the new units). o stays the general network's rest pose, counted once; after the fit it is
//! the constant of the additive model, and each part's value at d = 0 is what the fit made it.
//! On actor-a's true poses this takes Eq. 5 from 0.398 mm (the lateral and protrusive parts
//! backfitted, Φ1 as it was) to 0.333 mm, within 0.02 mm of the additive form's floor with
//! these codes (0.315–0.321 mm: every part a free polynomial curve, example `eq5_limit`); with
//! every pose's codes free too the floor is 0.17–0.22 mm (README).
//!
//! # Which components are lateral
//!
//! The paper's components 2–3 are lateral and 4–5 protrusive. That order is a fact of its data,
//! not of the method: on another actor the hierarchy may give protrusion more variance than one
//! of the lateral components, or put lateral and protrusive motion in one component each and
//! leave 4–5 with little. So each of components 2–5 is assigned by what it does: the
//! incisal point's spread along x (the actor's left–right) under Φ_gen with only that component
//! set, against its spread along y (forwards–backwards). Components that move it more sideways
//! form the lateral group, the others the protrusive group ([`Rig::lateral_group`],
//! [`Rig::protrusive_group`]); D23 and D45 are Φ_gen of each group's codes. On
//! data like the paper's, where 2–3 move the incisors sideways and 4–5 forwards, this gives its
//! pairs. If one group would be empty, the paper's pairs are used.
//!
//! # Signs and units
//!
//! A component's sign is arbitrary, so each is oriented against the incisal point p in the
//! lower-teeth frame: d1 grows with opening (over the captured poses, p moves down, −z, as d1
//! grows: a positive correlation); d2 is oriented so that its part Φ2 moves p towards the actor's
//! left (+x) and d3 so that Φ3 moves it forwards (−y), the direction a user driving the rig sees.
//!
//! The networks' own codes c are dimensionless and of arbitrary scale (the paper's c1 spans
//! −0.19..0.33), so the rig maps each to a unit a user can read, by an affine map
//! d = (c − offset) · gain ([`Unit`]):
//! - **d1, the opening, is a fraction of the captured range**: 0 at the most closed captured
//!   pose, 1 at the widest.
//! - **d2 and d3 are millimetres of incisal-point travel**: 0 at the rest pose o, and one unit is
//!   one millimetre of the incisal point's movement to the left (d2) or forwards (d3) under its
//!   part Φ2 or Φ3, the least-squares slope over the captured poses (the map is linear in c, so
//!   it is exact on average and within the parts' curvature elsewhere).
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
use jawkit_learn::{Nlpca, NlpcaConfig, NlpcaWeights};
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

/// The affine map from a network code c to a rig parameter: d = (c − offset) · gain.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Unit {
    /// The code at d = 0.
    pub offset: f64,
    /// Rig units per code unit (> 0).
    pub gain: f64,
}

impl Unit {
    /// The identity map.
    pub const IDENTITY: Unit = Unit {
        offset: 0.0,
        gain: 1.0,
    };

    /// d of a code.
    pub fn to_param(&self, c: f64) -> f64 {
        (c - self.offset) * self.gain
    }

    /// The code of d.
    pub fn to_code(&self, d: f64) -> f64 {
        d / self.gain + self.offset
    }
}

fn slope(x: &[f64], y: &[f64]) -> f64 {
    let v = correlation(x, x);
    if v > 0.0 { correlation(x, y) / v } else { 0.0 }
}

/// The least-squares slope of the incisal point's travel along `axis` (mm) against the code of a
/// one-component part `net`, over the codes `c`.
fn part_slope(net: &Nlpca, c: &[f64], incisal: DVec3, axis: &dyn Fn(DVec3) -> f64) -> f64 {
    let travel: Vec<f64> = c
        .iter()
        .map(|c| axis(se3::exp(to_xi(net.decode(&[*c]).expect("k = 1"))).transform_point(incisal)))
        .collect();
    slope(c, &travel)
}

/// The rig of Eq. 5.
#[derive(Clone, Debug)]
pub struct Rig {
    /// Φ_gen / Φ_extr: the k = 5 model (component 1 oriented: d1 grows with opening). Its
    /// encoder gives every code, its decoder the rest pose o and the part data.
    pub general: Nlpca,
    /// Φ1: the one-component network of the general model's component 1
    /// (`Nlpca::component`), whose decoder starts as Φ_gen(c1, 0, 0, 0, 0) and is fitted with
    /// the other two parts ([`Rig::fit_parts`]).
    pub opening: Nlpca,
    /// The one-component NLPCA of the lateral data set (Φ2).
    pub lateral: Nlpca,
    /// The one-component NLPCA of the protrusive data set (Φ3).
    pub protrusive: Nlpca,
    /// The components (0-based: 1..=4 are the paper's c2..c5) of the lateral part.
    pub lateral_group: Vec<usize>,
    /// The components of the protrusive part.
    pub protrusive_group: Vec<usize>,
    /// The units of (d1, d2, d3) (module docs).
    pub units: [Unit; 3],
}

/// The serialisable rig.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RigParams {
    /// [`Rig::general`].
    pub general: NlpcaWeights,
    /// [`Rig::opening`].
    pub opening: NlpcaWeights,
    /// [`Rig::lateral`].
    pub lateral: NlpcaWeights,
    /// [`Rig::protrusive`].
    pub protrusive: NlpcaWeights,
    /// [`Rig::lateral_group`].
    pub lateral_group: Vec<usize>,
    /// [`Rig::protrusive_group`].
    pub protrusive_group: Vec<usize>,
    /// [`Rig::units`].
    pub units: [Unit; 3],
}

/// `net` widened to `hidden` tanh units (as it is if it has as many): each new unit
/// tanh(w (c − q)) with its bend q at the next of evenly spaced quantiles of the codes `c` and
/// w = 2 / their standard deviation, so that the new units cover the codes' range the way a
/// spline's knots do.
fn widened(net: &Nlpca, c: &[f64], hidden: usize) -> Nlpca {
    let extra = hidden.saturating_sub(net.hidden());
    if extra == 0 {
        return net.clone();
    }
    let mut sorted = c.to_vec();
    sorted.sort_by(f64::total_cmp);
    let s = std_dev(c);
    let w = if s > 0.0 { 2.0 / s } else { 1.0 };
    let units: Vec<(Vec<f64>, f64)> = (0..extra)
        .map(|i| {
            let at = ((i as f64 + 0.5) / extra as f64 * sorted.len() as f64) as usize;
            (vec![w], -w * sorted[at.min(sorted.len() - 1)])
        })
        .collect();
    net.widened(&units).expect("one component")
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

    fn group(&self, lateral: bool) -> &[usize] {
        if lateral {
            &self.lateral_group
        } else {
            &self.protrusive_group
        }
    }

    /// Φ_gen with only the components of one group kept from `codes`.
    fn part_data(general: &Nlpca, codes: &[f64], group: &[usize]) -> Xi {
        let mut c = [0.0; 5];
        for &j in group {
            c[j] = codes[j];
        }
        to_xi(general.decode(&c).expect("k = 5"))
    }

    /// The lateral and protrusive groups of components 2–5 (module docs).
    pub fn groups(general: &Nlpca, codes: &[Vec<f64>], incisal: DVec3) -> [Vec<usize>; 2] {
        let (mut lat, mut pro) = (Vec::new(), Vec::new());
        for j in 1..5 {
            let p: Vec<DVec3> = codes
                .iter()
                .map(|c| se3::exp(Self::part_data(general, c, &[j])).transform_point(incisal))
                .collect();
            let sx = std_dev(&p.iter().map(|p| p.x).collect::<Vec<_>>());
            let sy = std_dev(&p.iter().map(|p| p.y).collect::<Vec<_>>());
            if sx > sy { lat.push(j) } else { pro.push(j) }
        }
        if lat.is_empty() || pro.is_empty() {
            [vec![1, 2], vec![3, 4]]
        } else {
            [lat, pro]
        }
    }

    /// The lateral data point of `x` (D23 on the paper's data): Φ_gen of its lateral group.
    pub fn lateral_data(&self, x: &Xi) -> Xi {
        Self::part_data(
            &self.general,
            &self.general.encode(x).expect("d = 6"),
            self.group(true),
        )
    }

    /// The protrusive data point of `x` (D45 on the paper's data).
    pub fn protrusive_data(&self, x: &Xi) -> Xi {
        Self::part_data(
            &self.general,
            &self.general.encode(x).expect("d = 6"),
            self.group(false),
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
        let [lateral_group, protrusive_group] = Self::groups(general, &codes, incisal);
        let lat_data: Vec<Xi> = codes
            .iter()
            .map(|c| Self::part_data(general, c, &lateral_group))
            .collect();
        let pro_data: Vec<Xi> = codes
            .iter()
            .map(|c| Self::part_data(general, c, &protrusive_group))
            .collect();
        let mut cfg = part.clone();
        cfg.components = 1;
        let (lat, pro) = rayon::join(
            || Nlpca::train(&lat_data, &cfg),
            || Nlpca::train(&pro_data, &cfg),
        );
        let mut rig = Rig {
            general: general.clone(),
            opening: general.component(0),
            lateral: lat.map_err(|e| {
                anyhow!("training the lateral part (one-component NLPCA of D23): {e}")
            })?,
            protrusive: pro.map_err(|e| {
                anyhow!("training the protrusive part (one-component NLPCA of D45): {e}")
            })?,
            lateral_group,
            protrusive_group,
            units: [Unit::IDENTITY; 3],
        };
        rig.orient_and_scale(data, incisal);
        Ok(rig)
    }

    /// Fits Eq. 5 as the additive model it is: the decoders of its three parts, Φ1 (the
    /// opening network), Φ2 and Φ3, fine-tuned together (`Nlpca::fine_tune_sum`) so that
    /// Φ1(c1) + Φ2(c2) + Φ3(c3) − 2 o reconstructs the captured poses `data`, every pose's codes
    /// held, in the general model's scaled units (the training's metric), weight decay `nu`, at
    /// most `iterations` L-BFGS iterations. A part with fewer than `hidden` tanh units is first
    /// widened to `hidden` (`Nlpca::widened`: the new units bend at quantiles of its codes and
    /// start with zero output weights, so the rig is unchanged until the fit uses them). Each part was fitted to its own data set (Φ1 is the
    /// general network's first component, Φ2 and Φ3 the one-component NLPCAs of D23 and D45),
    /// not to what the poses need of it. The encoders, o and so the codes stay as they are;
    /// the error can only fall (L-BFGS never returns a worse point); the units of d2 and d3 are
    /// fitted again afterwards (`incisal`, as in [`Rig::build`]). 0 iterations: unchanged.
    pub fn fit_parts(
        &mut self,
        data: &[Xi],
        iterations: usize,
        hidden: usize,
        nu: f64,
        incisal: DVec3,
    ) -> Result<()> {
        if iterations == 0 {
            return Ok(());
        }
        let codes: Vec<[f64; 3]> = data.iter().map(|x| self.codes(x)).collect();
        let per_part: Vec<Vec<Vec<f64>>> = (0..3)
            .map(|j| codes.iter().map(|c| vec![c[j]]).collect())
            .collect();
        let minus_2o: Vec<f64> = self.offset().iter().map(|o| -2.0 * o).collect();
        let parts = [&self.opening, &self.lateral, &self.protrusive];
        let mut parts: [Nlpca; 3] = std::array::from_fn(|j| {
            let c: Vec<f64> = codes.iter().map(|c| c[j]).collect();
            widened(parts[j], &c, hidden)
        });
        Nlpca::fine_tune_sum(
            &mut parts,
            &per_part,
            data,
            &minus_2o,
            &self.general,
            nu,
            iterations,
        )
        .map_err(|e| anyhow!("fitting the rig's three parts to the poses: {e}"))?;
        let [opening, lateral, protrusive] = parts;
        (self.opening, self.lateral, self.protrusive) = (opening, lateral, protrusive);
        self.orient_and_scale(data, incisal);
        Ok(())
    }

    /// The network codes (c1 of the general model, and the lateral and protrusive parts' codes)
    /// of a pose, before [`Rig::units`].
    pub fn codes(&self, x: &Xi) -> [f64; 3] {
        let c = self.general.encode(x).expect("d = 6");
        let lat = Self::part_data(&self.general, &c, self.group(true));
        let pro = Self::part_data(&self.general, &c, self.group(false));
        [
            c[0],
            self.lateral.encode(&lat).expect("d = 6")[0],
            self.protrusive.encode(&pro).expect("d = 6")[0],
        ]
    }

    /// Orients d1, d2 and d3 and fits their units (module docs) in one pass over the captured
    /// poses: d1 is flipped so that it grows with opening (the incisal point moves down, −z), d2
    /// and d3 so that their parts move the incisal point towards the left (+x) and forwards
    /// (−y), the direction a user driving the rig sees. Flipping a component negates its code
    /// exactly, so the codes and slopes taken before a flip serve after it with their sign
    /// changed.
    fn orient_and_scale(&mut self, data: &[Xi], incisal: DVec3) {
        let codes: Vec<[f64; 3]> = data.iter().map(|x| self.codes(x)).collect();
        let col = |j: usize| codes.iter().map(|c| c[j]).collect::<Vec<_>>();
        let down: Vec<f64> = data
            .iter()
            .map(|x| -se3::exp(*x).transform_point(incisal).z)
            .collect();
        let mut c1 = col(0);
        if correlation(&c1, &down) < 0.0 {
            self.general.flip_component(0);
            self.opening.flip_component(0);
            c1.iter_mut().for_each(|c| *c = -*c);
        }
        let (lo, hi) = c1
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), c| {
                (a.min(*c), b.max(*c))
            });
        let d1 = Unit {
            offset: lo,
            gain: if hi > lo { 1.0 / (hi - lo) } else { 1.0 },
        };
        let o = self.offset();
        let part_unit = |net: &mut Nlpca, c: &[f64], axis: &dyn Fn(DVec3) -> f64| {
            let s = part_slope(net, c, incisal, axis);
            if s < 0.0 {
                net.flip_component(0);
            }
            let g = s.abs();
            Unit {
                offset: net.encode(&o).expect("d = 6")[0],
                gain: if g > 0.0 && g.is_finite() { g } else { 1.0 },
            }
        };
        let d2 = part_unit(&mut self.lateral, &col(1), &|p| p.x);
        let d3 = part_unit(&mut self.protrusive, &col(2), &|p| -p.y);
        self.units = [d1, d2, d3];
    }

    /// (d1, d2, d3) of a pose, in the rig's units.
    pub fn encode(&self, x: &Xi) -> [f64; 3] {
        let c = self.codes(x);
        std::array::from_fn(|j| self.units[j].to_param(c[j]))
    }

    /// Φ1(d1), Φ2(d2), Φ3(d3).
    pub fn parts(&self, d: [f64; 3]) -> [Xi; 3] {
        let d: [f64; 3] = std::array::from_fn(|j| self.units[j].to_code(d[j]));
        [
            to_xi(self.opening.decode(&[d[0]]).expect("k = 1")),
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
            opening: self.opening.to_params(),
            lateral: self.lateral.to_params(),
            protrusive: self.protrusive.to_params(),
            lateral_group: self.lateral_group.clone(),
            protrusive_group: self.protrusive_group.clone(),
            units: self.units,
        }
    }

    /// Rebuilds a rig from [`Rig::to_params`].
    pub fn from_params(p: &RigParams) -> Result<Rig> {
        let m = |q: &NlpcaWeights, what: &str, k: usize| {
            let net = Nlpca::from_params(q).map_err(|e| anyhow!("rig part `{what}`: {e}"))?;
            if net.components() != k || net.dim() != 6 {
                bail!(
                    "rig part `{what}`: a network of {k} component(s) on 6-D se(3) vectors is \
                     needed (got k = {}, d = {}): rerun the reduction stage",
                    net.components(),
                    net.dim()
                );
            }
            Ok(net)
        };
        Ok(Rig {
            general: m(&p.general, "general", 5)?,
            opening: m(&p.opening, "opening", 1)?,
            lateral: m(&p.lateral, "lateral", 1)?,
            protrusive: m(&p.protrusive, "protrusive", 1)?,
            lateral_group: p.lateral_group.clone(),
            protrusive_group: p.protrusive_group.clone(),
            units: p.units,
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
    pub residual: NlpcaWeights,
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
        // Per code: 1 / its spread, so that every d (a fraction, or mm) reaches the tanh's bend.
        let spread: [f64; 3] = std::array::from_fn(|j| {
            let s = std_dev(&codes.iter().map(|c| c[j]).collect::<Vec<_>>());
            if s > 0.0 { 1.0 / s } else { 1.0 }
        });
        for t in 0..h * k {
            weights.push((rng.random::<f64>() * 2.0 - 1.0) * spread[t % k]);
        }
        for _ in 0..h {
            weights.push(rng.random::<f64>() * 2.0 - 1.0);
        }
        weights.extend(std::iter::repeat_n(0.0, d * h + d));
        let params = NlpcaWeights {
            layer_sizes: vec![d, h, k, h, d],
            weights,
            mean: vec![0.0; d],
            scale: base.general.scale().to_vec(),
            input_map: base.general.input_map().map(<[f64]>::to_vec),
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

/// The number of NLPCA components the rig is reduced from (the paper's five: opening, two
/// lateral, two protrusive).
pub const RIG_K: usize = 5;

/// Which seed's rig is kept: the one whose Eq. 5 rig reconstructs the captured poses best
/// (lowest mean of the mandible-vertex metric over `data`; the first on a tie). Not the NLPCA's
/// lowest objective: that objective cannot see whether the five components add up as Eq. 5
/// assumes, and after long trainings the lowest objective can come with the worst rig.
/// None when there are no rigs.
pub fn kept_rig(rigs: &[&Rig], data: &[Xi], points: &[DVec3]) -> Option<usize> {
    let recs: Vec<Vec<Xi>> = rigs
        .iter()
        .map(|r| data.iter().map(|x| r.decode(r.encode(x))).collect())
        .collect();
    lowest_mean_error(&recs, data, points)
}

/// The index of the reconstruction of `data` with the lowest mean pose error over `points`
/// (the first on a tie); None when there are none.
pub fn lowest_mean_error(recs: &[Vec<Xi>], data: &[Xi], points: &[DVec3]) -> Option<usize> {
    let fit: Vec<f64> = recs
        .iter()
        .map(|rec| crate::Stats::of(&crate::metric::pose_errors(points, data, rec)).mean)
        .collect();
    (0..recs.len()).min_by(|&a, &b| fit[a].total_cmp(&fit[b]))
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
        // The groups split components 2–5 (0-based 1..=4) between lateral and protrusive.
        let mut all: Vec<usize> = rig
            .lateral_group
            .iter()
            .chain(&rig.protrusive_group)
            .copied()
            .collect();
        all.sort();
        assert_eq!(all, vec![1, 2, 3, 4]);
        assert!(!rig.lateral_group.is_empty() && !rig.protrusive_group.is_empty());
        // Units: d1 spans 0..1 over the data; d2 and d3 are 0 at the rest pose, and one unit
        // moves the incisal point by about 1 mm under its part.
        let (lo, hi) = ds
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), d| {
                (a.min(d[0]), b.max(d[0]))
            });
        assert!(lo.abs() < 1e-12 && (hi - 1.0).abs() < 1e-12, "{lo} {hi}");
        let rest = rig.units;
        assert!((rig.lateral.encode(&o).unwrap()[0] - rest[1].offset).abs() < 1e-15);
        let inc = |x: &Xi| se3::exp(*x).transform_point(testutil::INCISAL);
        let x0 = inc(&rig.parts([0.0, 0.0, 0.0])[1]).x;
        let x1 = inc(&rig.parts([0.0, 0.5, 0.0])[1]).x;
        assert!(
            ((x1 - x0) / 0.5 - 1.0).abs() < 0.25,
            "0.5 units of d2 move the incisal point {} mm to the left",
            x1 - x0
        );
        let y0 = -inc(&rig.parts([0.0, 0.0, 0.0])[2]).y;
        let y1 = -inc(&rig.parts([0.0, 0.0, 0.5])[2]).y;
        assert!(
            ((y1 - y0) / 0.5 - 1.0).abs() < 0.25,
            "0.5 units of d3 move the incisal point {} mm forwards",
            y1 - y0
        );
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

    #[test]
    fn the_kept_reconstruction_has_the_lowest_mean_error_first_on_ties() {
        let data = testutil::jaw_poses(30, 2);
        let pts = testutil::mandible_points();
        let shift = |d: f64| -> Vec<Xi> {
            data.iter()
                .map(|x| {
                    let mut y = *x;
                    y[3] += d;
                    y
                })
                .collect()
        };
        let recs = vec![shift(0.5), shift(0.1), shift(0.1), shift(2.0)];
        assert_eq!(lowest_mean_error(&recs, &data, &pts), Some(1));
        assert_eq!(lowest_mean_error(&[], &data, &pts), None);
        assert_eq!(kept_rig(&[], &data, &pts), None);
    }

    /// Σ ‖x − Φ(d(x))‖² over `data`: Eq. 5's squared error in raw se(3) units.
    fn eq5_squared_error(rig: &Rig, data: &[Xi]) -> f64 {
        data.iter()
            .map(|x| {
                let y = rig.decode(rig.encode(x));
                (0..6).map(|i| (x[i] - y[i]).powi(2)).sum::<f64>()
            })
            .sum()
    }

    #[test]
    fn fitting_the_parts_lowers_eq5s_error_and_keeps_the_codes_and_units() {
        let data = testutil::jaw_poses(120, 11);
        let pts = testutil::mandible_points();
        // The general model in the mandible displacement metric, as the pipeline trains it:
        // the fit measures the error in its units.
        let general = Nlpca::train(
            &data,
            &NlpcaConfig {
                input_map: crate::metric::displacement_map(&pts),
                ..quick(5, 1)
            },
        )
        .unwrap();
        let rig = Rig::build(&general, &data, &quick(1, 2), testutil::INCISAL).unwrap();
        // Before the fit Φ1 is the general network's first component.
        let d = rig.encode(&data[5]);
        let c1 = rig.units[0].to_code(d[0]);
        let want = general_part(&rig, c1);
        let got = rig.parts(d)[0];
        for j in 0..6 {
            assert!((got[j] - want[j]).abs() < 1e-12, "{got:?} vs {want:?}");
        }
        let mut fitted = rig.clone();
        fitted
            .fit_parts(&data, 200, 12, 0.0, testutil::INCISAL)
            .unwrap();
        // The parts are fitted to what the poses need of them: a lower squared error in the
        // general model's units (what the fit minimises, ν = 0), and a lower mean error in mm,
        // by more than rounding.
        let (before, after) = (
            eq5_scaled_error(&rig, &data),
            eq5_scaled_error(&fitted, &data),
        );
        eprintln!(
            "scaled {before} -> {after}, raw {} -> {}",
            eq5_squared_error(&rig, &data),
            eq5_squared_error(&fitted, &data)
        );
        assert!(after < 0.98 * before, "{before} -> {after}");
        let mm = |r: &Rig| {
            let rec: Vec<Xi> = data.iter().map(|x| r.decode(r.encode(x))).collect();
            crate::metric::Stats::of(&crate::metric::pose_errors(&pts, &data, &rec)).mean
        };
        eprintln!("mm {} -> {}", mm(&rig), mm(&fitted));
        assert!(mm(&fitted) < mm(&rig), "{} -> {}", mm(&rig), mm(&fitted));
        // Φ1 has moved off the general network's component; the general network has not.
        assert_ne!(fitted.opening.to_params(), rig.opening.to_params());
        assert_eq!(fitted.general.to_params(), rig.general.to_params());
        // The encoders are untouched: the network codes of every pose are the same (up to a
        // part's sign), d1's unit too, and d2, d3 stay 0 at the rest pose.
        for x in data.iter().step_by(13) {
            let (a, b) = (rig.codes(x), fitted.codes(x));
            assert_eq!(a[0], b[0]);
            assert_eq!(a[1].abs(), b[1].abs());
            assert_eq!(a[2].abs(), b[2].abs());
        }
        assert_eq!(fitted.units[0], rig.units[0]);
        let o = fitted.offset();
        assert!((fitted.lateral.encode(&o).unwrap()[0] - fitted.units[1].offset).abs() < 1e-15);
        assert!((fitted.protrusive.encode(&o).unwrap()[0] - fitted.units[2].offset).abs() < 1e-15);
        // Deterministic, round-trips through params, and 0 iterations leave the rig as it is.
        let mut again = rig.clone();
        again
            .fit_parts(&data, 200, 12, 0.0, testutil::INCISAL)
            .unwrap();
        assert_eq!(again.to_params(), fitted.to_params());
        let back = Rig::from_params(&fitted.to_params()).unwrap();
        assert_eq!(back.decode(d), fitted.decode(d));
        let mut none = rig.clone();
        none.fit_parts(&data, 0, 12, 0.0, testutil::INCISAL)
            .unwrap();
        assert_eq!(none.to_params(), rig.to_params());
    }

    #[test]
    fn fitting_the_parts_never_raises_the_error_at_any_iteration_cap() {
        // L-BFGS returns its best point, so every cap gives at most the start's error (ν = 0:
        // the objective is the squared error itself, in the general model's units).
        let data = testutil::jaw_poses(80, 4);
        let general = Nlpca::train(&data, &quick(5, 3)).unwrap();
        let rig = Rig::build(&general, &data, &quick(1, 4), testutil::INCISAL).unwrap();
        let start = eq5_scaled_error(&rig, &data);
        let mut last = start;
        for cap in [1, 5, 40] {
            let mut r = rig.clone();
            r.fit_parts(&data, cap, 12, 0.0, testutil::INCISAL).unwrap();
            let e = eq5_scaled_error(&r, &data);
            assert!(e <= start * (1.0 + 1e-12), "cap {cap}: {start} -> {e}");
            last = e;
        }
        assert!(last < start, "{start} -> {last}");
    }

    /// Φ_gen(c1, 0, 0, 0, 0) of the rig's general network.
    fn general_part(rig: &Rig, c1: f64) -> Xi {
        to_xi(rig.general.decode(&[c1, 0.0, 0.0, 0.0, 0.0]).unwrap())
    }

    /// ½ Σ ‖M scale ⊙ (x − Φ(d(x)))‖² over `data`: Eq. 5's error in the general model's
    /// scaled units (its input map when it has one), what [`Rig::fit_parts`] minimises.
    fn eq5_scaled_error(rig: &Rig, data: &[Xi]) -> f64 {
        let (scale, map) = (rig.general.scale(), rig.general.input_map());
        data.iter()
            .map(|x| {
                let y = rig.decode(rig.encode(x));
                let v: Vec<f64> = (0..6).map(|i| (x[i] - y[i]) * scale[i]).collect();
                let r: Vec<f64> = match map {
                    Some(m) => (0..6)
                        .map(|i| (0..6).map(|j| m[i * 6 + j] * v[j]).sum())
                        .collect(),
                    None => v,
                };
                0.5 * r.iter().map(|r| r * r).sum::<f64>()
            })
            .sum()
    }
}
