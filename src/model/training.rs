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

use anyhow::{Result, anyhow};
use jawkit_learn::{Nlpca, NlpcaConfig, Optimiser};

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
}

/// The held-out score of one ν.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NuScore {
    /// The weight decay.
    pub nu: f64,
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
    /// The configuration of one training of this plan: k components, a seed and a weight decay.
    pub fn config(&self, k: usize, seed: u64, nu: f64) -> NlpcaConfig {
        NlpcaConfig {
            components: k,
            hidden: None,
            weight_decay: nu,
            iterations: self.iterations,
            seed,
            optimiser: self.optimiser,
            column_weights: self.lever_mm.map(crate::metric::se3_weights),
        }
    }

    /// Runs the plan on `data` (all captured se(3) vectors, in frame order); `score` measures a
    /// reconstruction for the held-out choice of ν.
    pub fn run(&self, data: &[Xi], score: Score<'_>) -> Result<Outcome> {
        self.run_with_progress(data, score, &|| {})
    }

    /// The number of trainings [`Plan::run`] does: the ν candidates, then every k's seeds.
    pub fn trainings(&self) -> usize {
        self.nu_candidates.len() + self.model_configs(0.0).len()
    }

    /// The trainings on all frames once ν is chosen: k = 1..=max_k, the rig's k with every
    /// seed, the other k with the first `other_k_seeds`.
    fn model_configs(&self, nu: f64) -> Vec<NlpcaConfig> {
        let mut configs = Vec::new();
        for k in 1..=self.max_k.max(self.select_k) {
            let n = if k == self.select_k {
                self.seeds.len()
            } else {
                self.other_k_seeds.max(1).min(self.seeds.len())
            };
            for &seed in &self.seeds[..n] {
                configs.push(self.config(k, seed, nu));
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
        let train: Vec<Xi> = data
            .iter()
            .enumerate()
            .filter(|(i, _)| i % self.holdout_every != 0)
            .map(|(_, x)| *x)
            .collect();
        let held: Vec<Xi> = data
            .iter()
            .enumerate()
            .filter(|(i, _)| i % self.holdout_every == 0)
            .map(|(_, x)| *x)
            .collect();
        let configs: Vec<NlpcaConfig> = self
            .nu_candidates
            .iter()
            .map(|&nu| self.config(self.select_k, self.seeds[0], nu))
            .collect();
        let nu_runs = train_all(&train, &configs, done);
        let mut nu_scores = Vec::new();
        for (nu, m) in self.nu_candidates.iter().zip(nu_runs) {
            let m = m.map_err(|e| {
                anyhow!(
                    "nlpca: training k = {} with ν = {nu} for the held-out choice: {e}",
                    self.select_k
                )
            })?;
            nu_scores.push(NuScore {
                nu: *nu,
                heldout: mean_score(&m, &held, score),
                train: mean_score(&m, &train, score),
            });
        }
        let nu = nu_scores
            .iter()
            .min_by(|a, b| a.heldout.total_cmp(&b.heldout))
            .map(|s| s.nu)
            .expect("at least one candidate");
        let configs = self.model_configs(nu);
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
            let best = models
                .iter()
                .enumerate()
                .filter(|(_, t)| t.k == k)
                .min_by(|a, b| {
                    a.1.model
                        .report
                        .objective
                        .total_cmp(&b.1.model.report.objective)
                })
                .map(|(i, _)| i)
                .expect("one model per k");
            models[best].kept = true;
        }
        Ok(Outcome {
            nu_scores,
            nu,
            models,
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
}
