//! The NLPCA trainings of the `nlpca` stage.
//!
//! 1. **ν on held-out frames.** Every `holdout_every`-th frame is held out; for each candidate
//!    weight decay ν a k = `select_k` model is trained (first seed) on the rest, and the ν with the
//!    lowest held-out reconstruction error wins. The held-out error is the mean over held-out
//!    frames of a caller's pose error; the stage passes the paper's metric (largest mandible
//!    vertex distance, mm), because the scaled se(3) units the training minimises hardly weigh
//!    rotations (1 rad counts like 1 mm, but moves the incisors by about 100 mm). Too small a ν over-fits (the issue saw k = 2 worse than k = 1 at ν = 1e-6),
//!    too large a ν flattens the curve; the held-out frames decide.
//! 2. **All models.** With that ν, k = 1..=`max_k` are trained on all frames: the rig's k with
//!    every seed, the other k with the first `other_k_seeds` seeds.
//! 3. **Kept model.** Per k, the seed with the lowest training objective E_H + ν Σ w² is kept. The
//!    choice never looks at test errors, and the spread over seeds is reported, so a lucky seed
//!    cannot make the model look better than it is.
//!
//! Every training is seeded and runs on its own (rayon over trainings), so the results are
//! bit-identical whatever the thread count.
//!
//! With [`Plan::bound`] = [`Bound::Pca`] every training minimises Scholz's E_H subject to each
//! nested error E_{1..j} staying at or below PCA's on the same terms
//! (`jawkit_learn::nlpca::constrained`): the method's objective over the networks that never
//! lose to PCA at any level. [`Plan::rig`] says where a chain's rig networks start.

use anyhow::{Result, anyhow};
use jawkit_learn::{Bound, Grow, Init, Nlpca, NlpcaConfig, Optimiser, Refine};

use crate::Xi;

/// What to train.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// Largest k; models k = 1..=max_k are trained.
    pub max_k: usize,
    /// The k whose held-out error chooses ν (the rig's k = 5).
    pub select_k: usize,
    /// Seeds of the initial weights of the `select_k` models (the rig's).
    pub seeds: Vec<u64>,
    /// How many of `seeds` (the first ones) the other k use (≥ 1; fewer saves time).
    pub other_k_seeds: usize,
    /// Candidate weight decays ν.
    pub nu_candidates: Vec<f64>,
    /// Every n-th frame (0, n, 2n, ...) is held out for choosing ν (≥ 2).
    pub holdout_every: usize,
    /// Optimiser iterations per training.
    pub iterations: usize,
    /// The optimiser.
    pub optimiser: Optimiser,
    /// Lever arm in mm per radian that weighs the rotation part of the se(3) vectors in the
    /// training error ([`crate::metric::lever_arm`]); `None` trains on the raw vectors (1 rad
    /// counted like 1 mm), as the paper does.
    pub lever_mm: Option<f64>,
    /// An input map (6 × 6, row-major) that replaces the lever arm's column weights when set:
    /// the training error is then the quadratic form it defines, e.g. the mandible vertices'
    /// mean squared displacement with the rotation–translation cross terms
    /// ([`crate::metric::displacement_map`]).
    pub input_map: Option<Vec<f64>>,
    /// Where each training starts.
    pub start: Start,
    /// The weight decay of a chain's models ([`Start::Chain`]; one ν serves every k, see
    /// [`Plan::chain_nu_scores`]).
    pub chain_nu: f64,
    /// The bounds of every training that starts at PCA's solution or grows from a smaller
    /// model: [`Bound::Pca`] keeps each nested error at or below PCA's
    /// (`jawkit_learn::nlpca::constrained`), [`Bound::None`] is Scholz's plain E_H. Random
    /// starts are always trained without bounds (they do not meet them to begin with).
    pub bound: Bound,
    /// Where a chain's rig networks (`select_k`, every seed) start ([`Start::Chain`] only).
    pub rig: RigStart,
    /// How a chain grows its model with k = d components (d the data's dimension: 6 for se(3)
    /// vectors), where PCA reconstructs exactly and so gives no bound: [`Grow::NewOnly`] trains
    /// the new component alone, so that every sub-network of the d − 1 model is kept exactly
    /// and the full reconstruction can only improve on it (issue 13: with [`Grow::All`] NLPCA-6
    /// came out 4–10 % above NLPCA-5 on the pose-only actor for four chain seeds of five, a
    /// trade the hierarchical error makes for its first levels); every k < d grows with
    /// [`Grow::All`].
    pub grow_last: Grow,
    /// The final refinement phase of every chained model with 2 ≤ k ≤ d under [`Bound::Pca`]
    /// ([`Nlpca::refine`]): its full reconstruction E_{1..k} minimised with every term of E_H
    /// held within `slack` of the trained value and at or below PCA's (issue 13: the trained
    /// E_{1..k} sits on PCA's bound, where E_H's weights trade it for E_1, so the reported
    /// error ranked NLPCA-4 and -5 against PCA by chance). `iterations` 0: no phase.
    pub refine: Refine,
}

/// Where the rig's `select_k` networks of a chain start.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RigStart {
    /// Scholz's random weights, ν chosen on held-out frames.
    Random,
    /// PCA's solution, ν chosen on held-out frames (the seed draws the spare units).
    Pca,
    /// Grown from the chain's `select_k − 1` model with ν = `chain_nu`, one per seed (the
    /// seed draws the spare units).
    Chain,
}

/// Where the trainings of a plan start.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Start {
    /// Scholz's random weights for every k; ν chosen once, at `select_k`.
    Random,
    /// PCA's solution for every k ([`jawkit_learn::Init::Pca`]); ν chosen once, at `select_k`.
    Pca,
    /// k = 1 from PCA's solution, every k + 1 grown from k ([`Nlpca::grow`]) with ν =
    /// `chain_nu`; the rig's `select_k` networks are trained beside it from random starts, as
    /// for [`Start::Random`] (a chain's components interact, so Eq. 5 fits them worse).
    Chain,
}

/// The held-out score of one ν at one k.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NuScore {
    /// The number of components it was measured at.
    pub k: usize,
    /// The weight decay.
    pub nu: f64,
    /// Whether this ν was chosen for this k.
    pub chosen: bool,
    /// Mean held-out error (the caller's metric, e.g. mm).
    pub heldout: f64,
    /// Mean training error (same metric), for comparison.
    pub train: f64,
}

/// One trained model.
#[derive(Clone, Debug)]
pub struct Trained {
    /// Number of components.
    pub k: usize,
    /// Seed of its initial weights.
    pub seed: u64,
    /// Weight decay it was trained with.
    pub nu: f64,
    /// Whether it is the kept model of its k.
    pub kept: bool,
    /// The model.
    pub model: Nlpca,
}

/// Everything the stage trained.
#[derive(Clone, Debug)]
pub struct Outcome {
    /// Held-out score per ν candidate, in candidate order.
    pub nu_scores: Vec<NuScore>,
    /// The chosen ν.
    pub nu: f64,
    /// Every model, ordered by k then seed order.
    pub models: Vec<Trained>,
    /// For a chain, the rig's `select_k` models (random start, every seed; the lowest
    /// objective kept); empty otherwise, where the rig uses the `select_k` models of `models`.
    pub rig: Vec<Trained>,
}

/// [`Nlpca::train_all`], calling `done` after each training.
fn train_all(
    data: &[Xi],
    configs: &[NlpcaConfig],
    done: &(dyn Fn() + Sync),
) -> Vec<Result<Nlpca, jawkit_learn::LearnError>> {
    use rayon::prelude::*;
    configs
        .par_iter()
        .with_max_len(1)
        .map(|c| {
            let m = Nlpca::train(data, c);
            done();
            m
        })
        .collect()
}

/// The frames of a plan: all of them, and the training and held-out ones for choosing ν.
#[derive(Clone, Copy)]
struct Split<'a> {
    all: &'a [Xi],
    train: &'a [Xi],
    held: &'a [Xi],
}

/// Marks the score with the lowest held-out error as chosen (the first on a tie) and returns
/// its ν.
fn choose(scores: &mut [NuScore]) -> f64 {
    let best = (0..scores.len())
        .min_by(|&a, &b| scores[a].heldout.total_cmp(&scores[b].heldout))
        .expect("at least one candidate");
    scores[best].chosen = true;
    scores[best].nu
}

/// Marks the model with the lowest training objective as kept (the first on a tie).
fn keep_lowest(models: &mut [&mut Trained]) {
    if let Some(best) = (0..models.len()).min_by(|&a, &b| {
        models[a]
            .model
            .report
            .objective
            .total_cmp(&models[b].model.report.objective)
    }) {
        models[best].kept = true;
    }
}

/// A pose error: (captured, reconstructed) → error.
pub type Score<'a> = &'a (dyn Fn(&Xi, &Xi) -> f64 + Sync);

fn mean_score(model: &Nlpca, rows: &[Xi], score: Score<'_>) -> f64 {
    use rayon::prelude::*;
    let e: Vec<f64> = rows
        .par_iter()
        .map(|x| {
            let y: Xi = model
                .reconstruct(x)
                .expect("length 6")
                .try_into()
                .expect("six values");
            score(x, &y)
        })
        .collect();
    e.iter().sum::<f64>() / rows.len().max(1) as f64
}

impl Plan {
    /// The configuration of one training of this plan: k components, a seed and a weight decay,
    /// starting at PCA's solution for [`Start::Pca`] and [`Start::Chain`], at random weights
    /// for [`Start::Random`].
    pub fn config(&self, k: usize, seed: u64, nu: f64) -> NlpcaConfig {
        let init = match self.start {
            Start::Random => Init::Random,
            Start::Pca | Start::Chain => Init::PCA,
        };
        self.config_with(k, seed, nu, init)
    }

    /// [`Plan::config`] with the start given.
    fn config_with(&self, k: usize, seed: u64, nu: f64, init: Init) -> NlpcaConfig {
        NlpcaConfig {
            components: k,
            hidden: None,
            weight_decay: nu,
            iterations: self.iterations,
            seed,
            optimiser: self.optimiser,
            column_weights: match self.input_map {
                Some(_) => None,
                None => self.lever_mm.map(crate::metric::se3_weights),
            },
            input_map: self.input_map.clone(),
            init,
            // The bounds need a start that meets them (PCA's, or a bounded smaller model):
            // from random weights the constrained rounds end far from feasible (issue 13).
            bound: if init == Init::Random {
                Bound::None
            } else {
                self.bound
            },
        }
    }

    /// Runs the plan on `data` (all captured se(3) vectors, in frame order); `score` measures a
    /// reconstruction for the held-out choice of ν.
    pub fn run(&self, data: &[Xi], score: Score<'_>) -> Result<Outcome> {
        self.run_with_progress(data, score, &|| {})
    }

    /// The number of trainings [`Plan::run`] does: the ν candidates, then every k's seeds (for
    /// a chain: the chain's k = 1..max_k, and the rig's k with every seed).
    pub fn trainings(&self) -> usize {
        let top = self.max_k.max(self.select_k);
        self.nu_candidates.len()
            + match self.start {
                Start::Chain if self.rig == RigStart::Chain => {
                    return top + self.seeds.len();
                }
                Start::Chain => top + self.seeds.len(),
                Start::Random | Start::Pca => self.model_configs(0.0, Init::Random).len(),
            }
    }

    /// Every `holdout_every`-th frame held out: (training frames, held-out frames).
    fn split(&self, data: &[Xi]) -> (Vec<Xi>, Vec<Xi>) {
        let pick = |held: bool| -> Vec<Xi> {
            data.iter()
                .enumerate()
                .filter(|(i, _)| (i % self.holdout_every == 0) == held)
                .map(|(_, x)| *x)
                .collect()
        };
        (pick(false), pick(true))
    }

    /// The chained plan ([`Start::Chain`]): the chain k = 1..max_k (k = 1 from PCA's solution,
    /// each k + 1 grown from k, first seed, ν = `chain_nu`) and, beside it, the rig's
    /// `select_k` models from Scholz's random start with every seed, ν chosen on held-out
    /// frames as for [`Start::Random`]. Both run at once (rayon).
    fn run_chain(
        &self,
        split: &Split<'_>,
        score: Score<'_>,
        done: &(dyn Fn() + Sync),
    ) -> Result<Outcome> {
        if self.rig == RigStart::Chain {
            let chain = self.chain(split.all, self.chain_nu, done)?;
            let rig = self.grown_rig(split.all, &chain, done)?;
            let nu_scores = self.nu_scores_of(&rig, split, score);
            return Ok(Outcome {
                nu_scores,
                nu: self.chain_nu,
                models: chain,
                rig,
            });
        }
        let (chain, rig) = rayon::join(
            || self.chain(split.all, self.chain_nu, done),
            || self.run_separate(split, score, done),
        );
        let rig = rig?;
        Ok(Outcome {
            nu_scores: rig.nu_scores,
            nu: rig.nu,
            models: chain?,
            rig: rig.models,
        })
    }

    /// The rig's `select_k` networks grown from the chain's `select_k − 1` model, one per seed
    /// ([`RigStart::Chain`]; for `select_k` = 1, trained from PCA's solution), the lowest
    /// objective kept.
    fn grown_rig(
        &self,
        data: &[Xi],
        chain: &[Trained],
        done: &(dyn Fn() + Sync),
    ) -> Result<Vec<Trained>> {
        use rayon::prelude::*;
        let k = self.select_k;
        let from = chain.iter().find(|t| t.k + 1 == k);
        let grown: Vec<Result<Trained>> = self
            .seeds
            .par_iter()
            .with_max_len(1)
            .map(|&seed| {
                let c = self.config_with(k, seed, self.chain_nu, Init::PCA);
                let m = match from {
                    Some(p) => p.model.grow(data, &c, Grow::All),
                    None => Nlpca::train(data, &c),
                };
                done();
                let model =
                    m.map_err(|e| anyhow!("nlpca: rig network k = {k} seed {seed}: {e}"))?;
                Ok(Trained {
                    k,
                    seed,
                    nu: self.chain_nu,
                    kept: false,
                    model,
                })
            })
            .collect();
        let mut rig = grown.into_iter().collect::<Result<Vec<_>>>()?;
        keep_lowest(&mut rig.iter_mut().collect::<Vec<_>>());
        Ok(rig)
    }

    /// The one ν of grown rig networks as a [`NuScore`] (chosen), measured with the kept one's
    /// error on the held-out and the training frames (it saw both: a chain's ν is fixed, not
    /// chosen on held-out frames).
    fn nu_scores_of(&self, rig: &[Trained], split: &Split<'_>, score: Score<'_>) -> Vec<NuScore> {
        rig.iter()
            .filter(|t| t.kept)
            .map(|t| NuScore {
                k: t.k,
                nu: t.nu,
                chosen: true,
                heldout: mean_score(&t.model, split.held, score),
                train: mean_score(&t.model, split.train, score),
            })
            .collect()
    }

    /// Which weights the chain trains when it grows a model to `k` components on data of
    /// dimension `d`: [`Plan::grow_last`] at k ≥ d, [`Grow::All`] below.
    pub fn grow_of(&self, k: usize, d: usize) -> Grow {
        if k >= d { self.grow_last } else { Grow::All }
    }

    /// One chain on `data` with weight decay `nu`: k = 1 from PCA's solution, each k + 1 grown
    /// from k ([`Grow::All`]; at k = d as [`Plan::grow_last`] says), the first seed; every
    /// model kept (one per k).
    fn chain(&self, data: &[Xi], nu: f64, done: &(dyn Fn() + Sync)) -> Result<Vec<Trained>> {
        let mut models: Vec<Trained> = Vec::new();
        for k in 1..=self.max_k.max(self.select_k) {
            let c = self.config_with(k, self.seeds[0], nu, Init::PCA);
            let m = match models.last() {
                None => Nlpca::train(data, &c),
                Some(p) => p.model.grow(data, &c, self.grow_of(k, p.model.dim())),
            }
            .and_then(|m| self.refined(m, data, &c));
            done();
            let model =
                m.map_err(|e| anyhow!("nlpca: chained training k = {k} with ν = {nu}: {e}"))?;
            models.push(Trained {
                k,
                seed: c.seed,
                nu,
                kept: true,
                model,
            });
        }
        Ok(models)
    }

    /// A chained model after [`Plan::refine`]'s phase: refined for 2 ≤ k ≤ d under
    /// [`Bound::Pca`], returned as it is otherwise. At k = d PCA bounds every level but the
    /// last (it reconstructs exactly), so the phase holds levels 1..d − 1 at PCA's bounds and
    /// within the slack of the grown model's, which [`Grow::NewOnly`] made the k = d − 1
    /// model's, and lowers the full reconstruction, which growing the new component alone
    /// could not trade against them (issue 13: NLPCA-6 up to 2.4 % above NLPCA-5).
    fn refined(
        &self,
        m: Nlpca,
        data: &[Xi],
        c: &NlpcaConfig,
    ) -> Result<Nlpca, jawkit_learn::LearnError> {
        let k = m.components();
        if self.bound == Bound::Pca && k >= 2 && k <= m.dim() {
            m.refine(data, c, self.refine)
        } else {
            Ok(m)
        }
    }

    /// The held-out error of a chain per ν candidate and k, each chain trained on the
    /// training frames alone: whether one ν serves every k (a measurement for the README;
    /// the stage uses `chain_nu`). The scores are ordered by candidate, then k, and the best
    /// ν of each k is marked chosen.
    pub fn chain_nu_scores(&self, data: &[Xi], score: Score<'_>) -> Result<Vec<NuScore>> {
        use rayon::prelude::*;
        let (train, held) = self.split(data);
        let chains: Vec<Result<Vec<Trained>>> = self
            .nu_candidates
            .par_iter()
            .with_max_len(1)
            .map(|&nu| self.chain(&train, nu, &|| {}))
            .collect();
        let mut scores = Vec::new();
        for chain in chains {
            scores.extend(chain?.iter().map(|t| NuScore {
                k: t.k,
                nu: t.nu,
                chosen: false,
                heldout: mean_score(&t.model, &held, score),
                train: mean_score(&t.model, &train, score),
            }));
        }
        for k in 1..=self.max_k.max(self.select_k) {
            let mut of_k: Vec<NuScore> = scores.iter().filter(|s| s.k == k).copied().collect();
            let nu = choose(&mut of_k);
            for s in scores.iter_mut().filter(|s| s.k == k) {
                s.chosen = s.nu == nu;
            }
        }
        Ok(scores)
    }

    /// The trainings on all frames once ν is chosen: k = 1..=max_k, the rig's k with every
    /// seed, the other k with the first `other_k_seeds` (for a chain, the rig's k alone).
    fn model_configs(&self, nu: f64, init: Init) -> Vec<NlpcaConfig> {
        let mut configs = Vec::new();
        for k in 1..=self.max_k.max(self.select_k) {
            if self.start == Start::Chain && k != self.select_k {
                continue;
            }
            let n = if k == self.select_k {
                self.seeds.len()
            } else {
                self.other_k_seeds.max(1).min(self.seeds.len())
            };
            for &seed in &self.seeds[..n] {
                configs.push(self.config_with(k, seed, nu, init));
            }
        }
        configs
    }

    /// The NLPCA-1 of one passage (e.g. the opening passage of a synthetic actor, for the
    /// comparison with PCA-1 in Fig. 5): one training per seed of the plan with the chosen ν,
    /// the lowest objective kept (as for every k). None when the passage has fewer than three
    /// poses, too few to fit a curve.
    pub fn train_passage(&self, passage: &[Xi], nu: f64) -> Result<Option<Vec<Trained>>> {
        if passage.len() < 3 {
            return Ok(None);
        }
        let configs: Vec<NlpcaConfig> = self
            .seeds
            .iter()
            .map(|&seed| self.config(1, seed, nu))
            .collect();
        let mut trained: Vec<Trained> = Nlpca::train_all(passage, &configs)
            .into_iter()
            .zip(&configs)
            .map(|(m, c)| {
                m.map(|model| Trained {
                    k: 1,
                    seed: c.seed,
                    nu,
                    kept: false,
                    model,
                })
                .map_err(|e| anyhow!("NLPCA-1 of the passage, seed {}: {e}", c.seed))
            })
            .collect::<Result<_>>()?;
        let best = (0..trained.len())
            .min_by(|&a, &b| {
                trained[a]
                    .model
                    .report
                    .objective
                    .total_cmp(&trained[b].model.report.objective)
            })
            .ok_or_else(|| anyhow!("the plan has no seeds"))?;
        trained[best].kept = true;
        Ok(Some(trained))
    }

    /// [`Plan::run`], calling `done` after each of the [`Plan::trainings`] trainings (from the
    /// worker threads, in no fixed order: for a progress bar).
    pub fn run_with_progress(
        &self,
        data: &[Xi],
        score: Score<'_>,
        done: &(dyn Fn() + Sync),
    ) -> Result<Outcome> {
        if self.max_k == 0 || self.select_k == 0 {
            return Err(anyhow!(
                "nlpca: need max_k ≥ 1 and select_k ≥ 1 (got {} and {})",
                self.max_k,
                self.select_k
            ));
        }
        if self.seeds.is_empty() || self.nu_candidates.is_empty() {
            return Err(anyhow!("nlpca: need at least one seed and one ν candidate"));
        }
        if self.holdout_every < 2 {
            return Err(anyhow!(
                "nlpca: holdout_every = {} must be ≥ 2",
                self.holdout_every
            ));
        }
        let (train, held) = self.split(data);
        let split = Split {
            all: data,
            train: &train,
            held: &held,
        };
        match self.start {
            Start::Chain => self.run_chain(&split, score, done),
            Start::Random | Start::Pca => self.run_separate(&split, score, done),
        }
    }

    /// The plan with every k trained on its own (random or PCA start), ν chosen at `select_k`;
    /// for a chain, the rig's models alone (random start).
    fn run_separate(
        &self,
        split: &Split<'_>,
        score: Score<'_>,
        done: &(dyn Fn() + Sync),
    ) -> Result<Outcome> {
        let Split {
            all: data,
            train,
            held,
        } = *split;
        let init = match (self.start, self.rig) {
            (Start::Pca, _) | (Start::Chain, RigStart::Pca | RigStart::Chain) => Init::PCA,
            (Start::Random, _) | (Start::Chain, RigStart::Random) => Init::Random,
        };
        let configs: Vec<NlpcaConfig> = self
            .nu_candidates
            .iter()
            .map(|&nu| self.config_with(self.select_k, self.seeds[0], nu, init))
            .collect();
        let nu_runs = train_all(train, &configs, done);
        let mut nu_scores = Vec::new();
        for (nu, m) in self.nu_candidates.iter().zip(nu_runs) {
            let m = m.map_err(|e| {
                anyhow!(
                    "nlpca: training k = {} with ν = {nu} for the held-out choice: {e}",
                    self.select_k
                )
            })?;
            nu_scores.push(NuScore {
                k: self.select_k,
                nu: *nu,
                chosen: false,
                heldout: mean_score(&m, held, score),
                train: mean_score(&m, train, score),
            });
        }
        let nu = choose(&mut nu_scores);
        let configs = self.model_configs(nu, init);
        let runs = train_all(data, &configs, done);
        let mut models = Vec::new();
        for (c, m) in configs.iter().zip(runs) {
            let m = m.map_err(|e| {
                anyhow!("nlpca: training k = {} seed {}: {e}", c.components, c.seed)
            })?;
            models.push(Trained {
                k: c.components,
                seed: c.seed,
                nu,
                kept: false,
                model: m,
            });
        }
        for k in 1..=self.max_k.max(self.select_k) {
            let mut of_k: Vec<&mut Trained> = models.iter_mut().filter(|t| t.k == k).collect();
            keep_lowest(&mut of_k);
        }
        Ok(Outcome {
            nu_scores,
            nu,
            models,
            rig: Vec::new(),
        })
    }
}

impl Outcome {
    /// The kept model with `k` components.
    pub fn kept(&self, k: usize) -> Option<&Trained> {
        self.models.iter().find(|t| t.k == k && t.kept)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil;

    const NO_REFINE: Refine = Refine {
        iterations: 0,
        slack: 0.0,
    };

    #[test]
    fn plan_keeps_one_model_per_k_and_is_deterministic() {
        let data = testutil::jaw_poses(100, 3);
        let plan = Plan {
            max_k: 2,
            select_k: 2,
            seeds: vec![1, 2],
            other_k_seeds: 1,
            nu_candidates: vec![1e-2, 1e-3],
            holdout_every: 5,
            iterations: 40,
            optimiser: NlpcaConfig::DEFAULT_OPTIMISER,
            lever_mm: Some(crate::metric::lever_arm(&testutil::mandible_points())),
            input_map: None,
            start: Start::Random,
            chain_nu: 1e-4,
            bound: Bound::None,
            rig: RigStart::Random,
            grow_last: Grow::NewOnly,
            refine: NO_REFINE,
        };
        let pts = testutil::mandible_points();
        let score = |a: &Xi, b: &Xi| crate::metric::pose_error(&pts, a, b);
        let a = plan.run(&data, &score).unwrap();
        assert_eq!(a.models.len(), 3);
        assert_eq!(a.nu_scores.len(), 2);
        assert!(a.nu_scores.iter().any(|s| s.nu == a.nu));
        let chosen = a.nu_scores.iter().find(|s| s.nu == a.nu).unwrap();
        assert!(a.nu_scores.iter().all(|s| s.heldout >= chosen.heldout));
        for k in 1..=2 {
            let kept = a.kept(k).unwrap();
            assert!(
                a.models
                    .iter()
                    .filter(|t| t.k == k)
                    .all(|t| t.model.report.objective >= kept.model.report.objective)
            );
            assert_eq!(a.models.iter().filter(|t| t.k == k && t.kept).count(), 1);
        }
        let count = std::sync::atomic::AtomicUsize::new(0);
        let b = plan
            .run_with_progress(&data, &score, &|| {
                count.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            })
            .unwrap();
        assert_eq!(count.into_inner(), plan.trainings());
        assert_eq!(plan.trainings(), 2 + 2 + 1);
        for (x, y) in a.models.iter().zip(&b.models) {
            assert_eq!(x.model.to_params(), y.model.to_params());
        }
    }

    #[test]
    fn a_passage_keeps_its_lowest_objective_seed() {
        let data = testutil::jaw_poses(60, 4);
        let plan = Plan {
            max_k: 1,
            select_k: 1,
            seeds: vec![1, 2, 3],
            other_k_seeds: 1,
            nu_candidates: vec![1e-3],
            holdout_every: 5,
            iterations: 30,
            optimiser: NlpcaConfig::DEFAULT_OPTIMISER,
            lever_mm: None,
            input_map: None,
            start: Start::Random,
            chain_nu: 1e-4,
            bound: Bound::None,
            rig: RigStart::Random,
            grow_last: Grow::NewOnly,
            refine: NO_REFINE,
        };
        let t = plan.train_passage(&data[..30], 1e-3).unwrap().unwrap();
        assert_eq!(t.len(), 3);
        assert!(t.iter().all(|m| m.k == 1 && m.nu == 1e-3));
        let kept: Vec<&Trained> = t.iter().filter(|m| m.kept).collect();
        assert_eq!(kept.len(), 1);
        let low = t
            .iter()
            .map(|m| m.model.report.objective)
            .fold(f64::INFINITY, f64::min);
        assert_eq!(kept[0].model.report.objective, low);
        assert!(plan.train_passage(&data[..2], 1e-3).unwrap().is_none());
    }

    #[test]
    fn a_chain_grows_every_k_and_trains_the_rig_apart() {
        let data = testutil::jaw_poses(100, 3);
        let pts = testutil::mandible_points();
        let plan = Plan {
            max_k: 3,
            select_k: 2,
            seeds: vec![1, 2],
            other_k_seeds: 1,
            nu_candidates: vec![1e-3, 1e-4],
            holdout_every: 5,
            iterations: 40,
            optimiser: NlpcaConfig::DEFAULT_OPTIMISER,
            lever_mm: Some(crate::metric::lever_arm(&pts)),
            input_map: None,
            start: Start::Chain,
            chain_nu: 1e-4,
            bound: Bound::None,
            rig: RigStart::Random,
            grow_last: Grow::NewOnly,
            refine: NO_REFINE,
        };
        let score = |a: &Xi, b: &Xi| crate::metric::pose_error(&pts, a, b);
        let count = std::sync::atomic::AtomicUsize::new(0);
        let a = plan
            .run_with_progress(&data, &score, &|| {
                count.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            })
            .unwrap();
        assert_eq!(count.into_inner(), plan.trainings());
        assert_eq!(plan.trainings(), 2 + 3 + 2);
        // The chain: one kept model per k, with chain_nu, each starting where k − 1 ended.
        assert_eq!(a.models.len(), 3);
        for (k, t) in (1..=3).zip(&a.models) {
            assert!(t.k == k && t.kept && t.nu == 1e-4 && t.seed == 1);
            assert!(t.model.report.objective <= t.model.report.start_objective);
        }
        // The rig's networks: every seed of select_k, ν chosen on held-out frames, one kept.
        assert_eq!(a.rig.len(), 2);
        assert!(a.rig.iter().all(|t| t.k == 2 && t.nu == a.nu));
        assert_eq!(a.rig.iter().filter(|t| t.kept).count(), 1);
        let kept = a.rig.iter().find(|t| t.kept).unwrap();
        assert!(
            a.rig
                .iter()
                .all(|t| t.model.report.objective >= kept.model.report.objective)
        );
        assert_eq!(a.nu_scores.iter().filter(|s| s.chosen).count(), 1);
        // Deterministic.
        let b = plan.run(&data, &score).unwrap();
        for (x, y) in a
            .models
            .iter()
            .chain(&a.rig)
            .zip(b.models.iter().chain(&b.rig))
        {
            assert_eq!(x.model.to_params(), y.model.to_params());
        }
        // The per-k ν measurement: every candidate at every k, one best per k.
        let s = plan.chain_nu_scores(&data, &score).unwrap();
        assert_eq!(s.len(), 2 * 3);
        for k in 1..=3 {
            let of_k: Vec<&NuScore> = s.iter().filter(|s| s.k == k).collect();
            assert_eq!(of_k.iter().filter(|s| s.chosen).count(), 1);
            let best = of_k.iter().find(|s| s.chosen).unwrap();
            assert!(of_k.iter().all(|s| s.heldout >= best.heldout));
        }
    }

    #[test]
    fn a_bounded_chain_grows_the_rig_from_its_smaller_model() {
        let data = testutil::jaw_poses(100, 3);
        let pts = testutil::mandible_points();
        let plan = Plan {
            max_k: 3,
            select_k: 3,
            seeds: vec![1, 2],
            other_k_seeds: 1,
            nu_candidates: vec![1e-3, 1e-4],
            holdout_every: 5,
            iterations: 60,
            optimiser: NlpcaConfig::DEFAULT_OPTIMISER,
            lever_mm: Some(crate::metric::lever_arm(&pts)),
            input_map: None,
            start: Start::Chain,
            chain_nu: 1e-4,
            bound: Bound::Pca,
            rig: RigStart::Chain,
            grow_last: Grow::NewOnly,
            refine: NO_REFINE,
        };
        let score = |a: &Xi, b: &Xi| crate::metric::pose_error(&pts, a, b);
        let count = std::sync::atomic::AtomicUsize::new(0);
        let a = plan
            .run_with_progress(&data, &score, &|| {
                count.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            })
            .unwrap();
        // No held-out trainings: the chain, then one grown rig network per seed.
        assert_eq!(plan.trainings(), 3 + 2);
        assert_eq!(count.into_inner(), plan.trainings());
        // Every model starts at PCA or grows from a bounded one, so every one is bounded.
        for t in a.models.iter().chain(&a.rig) {
            assert!(t.model.report.bound_excess.is_some(), "k = {}", t.k);
        }
        // The rig: k = 3 grown from the chain's k = 2 with chain_nu, one per seed, one kept.
        assert_eq!(a.rig.len(), 2);
        assert!(a.rig.iter().all(|t| t.k == 3 && t.nu == 1e-4));
        assert_eq!(a.rig.iter().filter(|t| t.kept).count(), 1);
        let k2 = a.kept(2).unwrap();
        let grown = k2
            .model
            .grow(&data, &plan.config_with(3, 1, 1e-4, Init::PCA), Grow::All)
            .unwrap();
        assert_eq!(grown.to_params(), a.rig[0].model.to_params());
        // One ν, reported as chosen.
        assert_eq!(a.nu, 1e-4);
        assert_eq!(a.nu_scores.len(), 1);
        assert!(a.nu_scores[0].chosen && a.nu_scores[0].k == 3);
        // Random starts are never bounded (they do not meet the bounds to begin with).
        let random = Plan {
            start: Start::Random,
            ..plan.clone()
        };
        assert_eq!(random.config(3, 1, 1e-4).bound, Bound::None);
        assert_eq!(plan.config(3, 1, 1e-4).bound, Bound::Pca);
    }

    /// The stage's bounded chain on the displacement metric (one seed, ν = 1e-4, chained
    /// rig, no refinement) with the given levels and iterations.
    fn bounded_chain(
        pts: &[glam::DVec3],
        max_k: usize,
        select_k: usize,
        iterations: usize,
    ) -> Plan {
        Plan {
            max_k,
            select_k,
            seeds: vec![1],
            other_k_seeds: 1,
            nu_candidates: vec![1e-4],
            holdout_every: 5,
            iterations,
            optimiser: NlpcaConfig::DEFAULT_OPTIMISER,
            lever_mm: None,
            input_map: crate::metric::displacement_map(pts),
            start: Start::Chain,
            chain_nu: 1e-4,
            bound: Bound::Pca,
            rig: RigStart::Chain,
            grow_last: Grow::NewOnly,
            refine: NO_REFINE,
        }
    }

    #[test]
    fn a_chain_completes_the_last_level_with_the_new_component_alone() {
        let data = testutil::jaw_poses(100, 3);
        let pts = testutil::mandible_points();
        let plan = bounded_chain(&pts, 6, 5, 300);
        let score = |a: &Xi, b: &Xi| crate::metric::pose_error(&pts, a, b);
        let a = plan.run(&data, &score).unwrap();
        let (k5, k6) = (&a.kept(5).unwrap().model, &a.kept(6).unwrap().model);
        // Every sub-network of the k = 5 model is kept exactly: k = 6 = d only adds.
        for x in data.iter().step_by(7) {
            for j in 1..=5 {
                assert_eq!(
                    k6.reconstruct_first(x, j).unwrap(),
                    k5.reconstruct_first(x, j).unwrap(),
                    "E_1..{j}"
                );
            }
        }
        // The full reconstruction is held at the k = 5 model's (its bound, whose floor τ is
        // 1e-7 of the data's total, here 0.5 % of E_1..5: these toy poses leave almost nothing
        // after three components).
        let (e5, e6) = (k5.hierarchy(&data).unwrap(), k6.hierarchy(&data).unwrap());
        assert!(
            e6.subnet_errors[5] <= e5.subnet_errors[4] * 1.01,
            "{e6:?} vs {e5:?}"
        );
        // Growing every weight (the previous scheme) moves the smaller levels.
        let all = Plan {
            grow_last: Grow::All,
            ..plan.clone()
        };
        let b = all.run(&data, &score).unwrap();
        let b6 = &b.kept(6).unwrap().model;
        assert_eq!(b.kept(5).unwrap().model.to_params(), k5.to_params());
        assert!(
            data.iter()
                .any(|x| b6.reconstruct_first(x, 1).unwrap() != k5.reconstruct_first(x, 1).unwrap())
        );
    }

    #[test]
    fn a_bounded_chain_refines_its_last_level_within_the_slack_of_the_grown_model() {
        let data = testutil::jaw_poses(100, 3);
        let pts = testutil::mandible_points();
        let refine = Refine {
            iterations: 200,
            slack: 0.02,
        };
        let plan = Plan {
            refine,
            ..bounded_chain(&pts, 6, 5, 300)
        };
        let score = |a: &Xi, b: &Xi| crate::metric::pose_error(&pts, a, b);
        let out = plan.run(&data, &score).unwrap();
        let (k5, k6) = (&out.kept(5).unwrap().model, &out.kept(6).unwrap().model);
        // k = 6 = d: the k = 5 model grown by its new component alone, then the phase.
        let c = plan.config_with(6, 1, 1e-4, Init::PCA);
        let grown = k5.grow(&data, &c, Grow::NewOnly).unwrap();
        let refined = grown.refine(&data, &c, refine).unwrap();
        assert_eq!(refined.to_params(), k6.to_params());
        // The phase never raises the full reconstruction and holds every other term of E_H
        // within the slack of the grown model's (to the constraint's feasibility tolerance).
        // (On these toy poses three components leave almost nothing and it finds no better
        // point; `jawkit_learn`'s refinement test has it lower E_1..d at k = d.)
        let (g, r) = (
            grown.hierarchy(&data).unwrap(),
            k6.hierarchy(&data).unwrap(),
        );
        assert!(r.subnet_errors[5] <= g.subnet_errors[5], "{r:?} vs {g:?}");
        for j in 0..5 {
            let cap = g.subnet_errors[j] * (1.0 + refine.slack);
            assert!(
                r.subnet_errors[j] <= cap * (1.0 + jawkit_learn::nlpca::constrained::FEASIBLE),
                "E_1..{}: {} above {cap}",
                j + 1,
                r.subnet_errors[j]
            );
        }
    }

    #[test]
    fn a_bounded_chain_refines_its_models_from_two_components_on() {
        let data = testutil::jaw_poses(100, 3);
        let pts = testutil::mandible_points();
        let off = bounded_chain(&pts, 3, 3, 800);
        let on = Plan {
            refine: Refine {
                iterations: 200,
                slack: 0.02,
            },
            ..off.clone()
        };
        let score = |a: &Xi, b: &Xi| crate::metric::pose_error(&pts, a, b);
        let (a, b) = (
            on.run(&data, &score).unwrap(),
            off.run(&data, &score).unwrap(),
        );
        let (on1, off1) = (&a.kept(1).unwrap().model, &b.kept(1).unwrap().model);
        // k = 1: E_H is E_1 alone, nothing to refine.
        assert_eq!(on1.to_params(), off1.to_params());
        // k = 2: the same training, then the phase, which lowers the full reconstruction.
        let (on2, off2) = (&a.kept(2).unwrap().model, &b.kept(2).unwrap().model);
        let c = on.config_with(2, 1, 1e-4, Init::PCA);
        assert_eq!(
            off2.refine(&data, &c, on.refine).unwrap().to_params(),
            on2.to_params()
        );
        assert!(
            on2.report.subnet_errors[1] < off2.report.subnet_errors[1],
            "{:?} vs {:?}",
            on2.report,
            off2.report
        );
        // Without bounds there is no phase (its caps are the bounded training's).
        let free = Plan {
            bound: Bound::None,
            ..on.clone()
        };
        assert_eq!(free.refined(off2.clone(), &data, &c).unwrap(), *off2);
    }
}
