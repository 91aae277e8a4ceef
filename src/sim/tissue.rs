//! The motion of the lips and the tongue over the timeline: smooth pseudo-random curves
//! ([`Wiggle`]) turned into the lip gaps and tongue offset of a [`TissueState`].

use crate::scene::TissueState;
use glam::DVec3;
use rand::{Rng, RngExt};

/// Smooth pseudo-random curve in [-1, 1]: a normalised sum of three sinusoids.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Wiggle {
    waves: [[f64; 3]; 3], // frequency (rad/frame), phase, weight
}

impl Wiggle {
    /// Three sinusoids with periods drawn in `min_period..max_period` frames.
    pub(crate) fn new(rng: &mut impl Rng, min_period: f64, max_period: f64) -> Self {
        let mut waves = [[0.0; 3]; 3];
        for w in &mut waves {
            let period = rng.random_range(min_period..max_period);
            *w = [
                std::f64::consts::TAU / period,
                rng.random_range(0.0..std::f64::consts::TAU),
                rng.random_range(0.4..1.0),
            ];
        }
        Self { waves }
    }

    /// The first sinusoid alone (reaches ±1 once per period).
    pub(crate) fn first(&self, t: f64) -> f64 {
        (self.waves[0][0] * t + self.waves[0][1]).sin()
    }

    /// The weighted mean of the three sinusoids at `t`.
    pub(crate) fn at(&self, t: f64) -> f64 {
        let total: f64 = self.waves.iter().map(|w| w[2]).sum();
        self.waves
            .iter()
            .map(|w| w[2] * (w[0] * t + w[1]).sin())
            .sum::<f64>()
            / total
    }
}

/// The soft tissue's motion: lip and tongue curves, how much they cover the teeth, and the
/// frame around which the lips open for the clicks.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct TissueMotion {
    lips: [Wiggle; 4],
    tongue: [Wiggle; 3],
    /// `NoiseLevels::occlusion`, clamped to [0, 1].
    occlusion: f64,
    /// The init.yaml frame (cam0 clock).
    init: f64,
}

impl TissueMotion {
    /// Draws the curves from `rng` (four lip curves, then three tongue curves).
    pub(crate) fn draw(occlusion: f64, init: f64, rng: &mut impl Rng) -> Self {
        let lips = [
            Wiggle::new(rng, 30.0, 140.0),
            Wiggle::new(rng, 30.0, 140.0),
            Wiggle::new(rng, 30.0, 90.0),
            Wiggle::new(rng, 30.0, 90.0),
        ];
        let tongue = [
            Wiggle::new(rng, 40.0, 160.0),
            Wiggle::new(rng, 40.0, 160.0),
            Wiggle::new(rng, 40.0, 160.0),
        ];
        Self {
            lips,
            tongue,
            occlusion: occlusion.clamp(0.0, 1.0),
            init,
        }
    }

    /// Lip gaps and tongue offset at time `tau` (cam0 clock, frames):
    /// gap = 7 − 4 occlusion + 4 w(t) − 10 episode(w′(t)), blended up to at least 4.5 mm near
    /// the init frame, where an episode is a lip sliding over the incisal edge whenever the
    /// first sinusoid of w′ passes a threshold that drops as `occlusion` grows.
    pub(crate) fn at(&self, tau: f64) -> TissueState {
        let occ = self.occlusion;
        // Lips open wide enough around the first tracked frame for the clicks.
        let bump = (-((tau - self.init) / 8.0).powi(2)).exp();
        let threshold = 0.6 - 0.4 * occ;
        let episode = |w: &Wiggle| ((w.first(tau) - threshold) / (1.0 - threshold)).clamp(0.0, 1.0);
        let open_init = |g: f64| g + (4.5 - g).max(0.0) * bump;
        let upper_gap =
            open_init(7.0 - 4.0 * occ + 4.0 * self.lips[0].at(tau) - 10.0 * episode(&self.lips[2]));
        let lower_gap =
            open_init(7.0 - 4.0 * occ + 4.0 * self.lips[1].at(tau) - 10.0 * episode(&self.lips[3]));
        let tongue_offset = DVec3::new(
            2.5 * self.tongue[0].at(tau),
            -3.0 + 5.0 * self.tongue[1].at(tau),
            1.0 + (1.5 + 3.0 * occ) * self.tongue[2].at(tau),
        );
        TissueState {
            upper_gap,
            lower_gap,
            tongue_offset,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn wiggles_stay_in_range_and_are_smooth() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let w = Wiggle::new(&mut rng, 30.0, 90.0);
        for k in 0..400 {
            let t = k as f64 * 0.5;
            assert!(w.at(t).abs() <= 1.0 && w.first(t).abs() <= 1.0);
            // |d/dt| <= max frequency = 2π/30 per frame.
            assert!((w.at(t + 0.01) - w.at(t)).abs() <= 0.01 * std::f64::consts::TAU / 30.0);
        }
    }

    #[test]
    fn lips_open_at_least_4_5_mm_at_the_init_frame() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let m = TissueMotion::draw(1.0, 20.0, &mut rng);
        let s = m.at(20.0);
        assert!(
            s.upper_gap >= 4.5 - 1e-12 && s.lower_gap >= 4.5 - 1e-12,
            "{s:?}"
        );
    }
}
