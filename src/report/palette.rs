//! The one palette of every figure: Okabe and Ito's eight colours, which stay distinct under the
//! common colour-vision deficiencies, with one colour fixed per model, per jaw and per kind of
//! data, so that PCA is the same blue in every figure of every report.
//!
//! A [`crate::Series`] names its colour by index into [`COLORS`]; the constants below are the
//! indices figures use. Actors take [`actor`]`(i)`, cycling through the colours in a fixed order.

/// An sRGB colour.
pub type Rgb = [u8; 3];

/// Okabe–Ito (2008), then a neutral grey for captured data.
pub const COLORS: [Rgb; 9] = [
    [0, 114, 178],   // 0 blue
    [213, 94, 0],    // 1 vermillion
    [0, 158, 115],   // 2 bluish green
    [230, 159, 0],   // 3 orange
    [204, 121, 167], // 4 reddish purple
    [86, 180, 233],  // 5 sky blue
    [240, 228, 66],  // 6 yellow
    [0, 0, 0],       // 7 black
    [120, 120, 120], // 8 grey
];

/// PCA (and PCA-k).
pub const PCA: usize = 0;
/// NLPCA (and NLPCA-k).
pub const NLPCA: usize = 1;
/// The final 3-parameter model (Eq. 5).
pub const FINAL: usize = 2;
/// The refined 3-parameter model.
pub const REFINED: usize = 4;
/// Truth (the true poses, the floor at the true poses).
pub const TRUTH: usize = 7;
/// Captured data (poses, the captured mandible).
pub const CAPTURED: usize = 8;
/// The upper jaw (tracking).
pub const UPPER: usize = 5;
/// The lower jaw (tracking).
pub const LOWER: usize = 3;
/// Mask outlines (tracking overlays).
pub const MASK: usize = 6;
/// Alpha-shape bounds (Fig. 7).
pub const BOUNDS: usize = 3;
/// Rig poses drawn without bounds (Fig. 13; with bounds they are [`FINAL`]'s).
pub const UNBOUNDED: usize = 5;
/// A condyle's gap to the eminence (the condyle zooms of Fig. 5 and 6b).
pub const GAP: usize = 4;
/// A second quantity of one model (e.g. the standard deviation beside the singular value).
pub const SECOND: usize = 2;

/// The colour of palette index `i` (indices wrap).
pub fn rgb(i: usize) -> Rgb {
    COLORS[i % COLORS.len()]
}

/// The colour index of the `i`-th actor (in the workflow's order of actors): the seven colours
/// other than grey and yellow (too light for lines on white), cycling.
pub fn actor(i: usize) -> usize {
    const ORDER: [usize; 7] = [0, 1, 2, 3, 4, 5, 7];
    ORDER[i % ORDER.len()]
}

/// The bone colour of the skull and of the mandible in jaw pictures.
pub const BONE: Rgb = [226, 218, 200];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn models_jaws_and_actors_get_distinct_colours() {
        let named = [PCA, NLPCA, FINAL, REFINED, TRUTH, CAPTURED];
        for (i, a) in named.iter().enumerate() {
            for b in &named[i + 1..] {
                assert_ne!(rgb(*a), rgb(*b));
            }
        }
        let jaws = [UPPER, LOWER, MASK];
        for (i, a) in jaws.iter().enumerate() {
            assert!(!jaws[i + 1..].contains(a));
        }
        let actors: Vec<Rgb> = (0..7).map(|i| rgb(actor(i))).collect();
        for (i, a) in actors.iter().enumerate() {
            assert!(!actors[i + 1..].contains(a));
        }
        assert_eq!(actor(7), actor(0));
    }
}
