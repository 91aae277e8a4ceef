//! The simulation's random streams. Every piece of work (the cameras, the timeline, each
//! calibration view, each video moment, the clicks, the tissue motion) draws from its own
//! ChaCha8 generator seeded by (seed, stream, index), so a capture folder is byte-identical
//! for the same preset, options and seed, whatever the thread scheduling.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The cameras' placement and intrinsics, then their gains.
pub(crate) const CAMERAS: u64 = 1;
/// Camera offsets, sub-frame offsets and the flash.
pub(crate) const TIMELINE: u64 = 2;
/// The calibration board placement (`index` = `u64::MAX`) and each view of it (`index` =
/// 16 shot + camera: blur, gain, then the sensor noise of `boards::render_board`).
pub(crate) const CALIBRATION: u64 = 3;
/// Each camera's video frame and masks at one moment (`index` = 16 moment + camera).
pub(crate) const VIDEO: u64 = 4;
/// The init.yaml clicks.
pub(crate) const INIT: u64 = 5;
/// The lips' and tongue's motion curves.
pub(crate) const TISSUE: u64 = 6;

/// SplitMix64's finaliser over the combined words: a per-item seed that does not depend on
/// scheduling.
fn mix(seed: u64, a: u64, b: u64) -> u64 {
    let mut z =
        seed ^ a.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ b.wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The generator of item `index` of `stream` under `seed`.
pub(crate) fn rng_for(seed: u64, stream: u64, index: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(mix(seed, stream, index))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let draw = |s, t, i| rng_for(s, t, i).next_u64();
        assert_eq!(draw(3, VIDEO, 17), draw(3, VIDEO, 17));
        let all = [
            draw(3, VIDEO, 17),
            draw(3, VIDEO, 18),
            draw(3, INIT, 17),
            draw(4, VIDEO, 17),
        ];
        for i in 0..all.len() {
            for j in 0..i {
                assert_ne!(all[i], all[j], "streams {i} and {j} coincide");
            }
        }
    }

    #[test]
    fn mix_is_splitmix64_of_the_combined_words() {
        // SplitMix64's first output for state 0x9E3779B97F4A7C15 (seed 0 advanced once) is
        // 0xE220A8397B1DCDAF; with a = 1, b = 0 and seed 0, `mix` finalises exactly that state.
        assert_eq!(mix(0, 1, 0), 0xE220_A839_7B1D_CDAF);
    }
}
