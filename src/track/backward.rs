//! The backward repair: the stretches where the forward chain had trouble, tracked again from
//! the firm frames after them, backwards in time.
//!
//! Why: when a jaw comes back from behind the lips, the forward chain starts it from the pose
//! it had when it vanished (or from a fit to a sliver that slid), and a wrong minimum then
//! passes for a few frames, is flagged lost, and is found again only some frames later. On
//! actor-a two such passages (frames 157–165, the lower jaw, 8–17° off; 224–237, the upper jaw,
//! up to 6 mm off) held most of the frames over 2 mm. Tracked backwards from the frames after
//! the jaw is found again, the same passage is a jaw that slowly disappears, starting from the
//! right pose: what the forward chain does well. A repaired frame keeps whichever fit, forward
//! or backward, has the lower paper energy of its first pass (its masks against its pose only,
//! every camera at the synchronised time, so the two are comparable).
//!
//! What is repaired ([`windows`]): per jaw, clusters of troubled frames: lost, re-initialised,
//! or tracked with a curvature below [`BackwardParams::min_curvature`] of the jaw's median
//! (two such frames at most [`BackwardParams::cluster_gap`] frames apart belong to one cluster),
//! each from its first troubled frame to the end of the first run of
//! [`BackwardParams::anchor_frames`] consecutive `ok` frames after it (the anchor). A cluster
//! with no anchor within [`BackwardParams::max_anchor_search`] frames is left as it is.
//!
//! The weak fits count since a chain that passes through a fit the masks hardly fixed carries
//! its error on: on actor-a, after the first passes that the exposures rescue
//! ([`crate::Tracker`]'s second pass) stopped being lost at frames 274–286, the lower jaw's
//! chain slid at frame 290 (curvature 62, the median about 500) and ended 2.0 mm off at 291,
//! where a fit from the true pose ends 0.4 mm off. With them the repair tracks 59 more
//! frames of 833 and `relative_mm`'s p95 falls from 2.00 to 1.91 mm.

use crate::tracker::{Flag, JawFrame};

/// Which stretches the backward repair tracks again.
#[derive(Clone, Debug, PartialEq)]
pub struct BackwardParams {
    /// Troubled frames (lost or re-initialised) at most this many frames apart form one cluster.
    pub cluster_gap: usize,
    /// A cluster's anchor ends the first run of this many consecutive `ok` frames after it.
    pub anchor_frames: usize,
    /// How far after a cluster's last troubled frame the anchor's run may end.
    pub max_anchor_search: usize,
    /// A tracked fit whose curvature is below this fraction of the jaw's median
    /// ([`crate::tracker::undetermined_fits`]) is troubled too (0: none is).
    pub min_curvature: f64,
}

impl Default for BackwardParams {
    fn default() -> Self {
        BackwardParams {
            cluster_gap: 10,
            anchor_frames: 5,
            max_anchor_search: 30,
            min_curvature: 0.25,
        }
    }
}

/// A stretch of one jaw to track again: frames `first..anchor` (indices into the sequence),
/// backwards from `anchor`, whose own fit starts the chain.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Window {
    /// The first troubled frame.
    pub first: usize,
    /// The last frame of the run of `ok` frames after the cluster (not re-tracked).
    pub anchor: usize,
}

impl Window {
    /// Whether frame `k` is re-tracked in this window.
    pub fn contains(&self, k: usize) -> bool {
        (self.first..self.anchor).contains(&k)
    }
}

/// The windows of one jaw's forward results, in frame order (see the module documentation).
pub fn windows(frames: &[JawFrame], p: &BackwardParams) -> Vec<Window> {
    let weak = crate::tracker::undetermined_fits(frames, p.min_curvature);
    clusters(frames, &weak, p.cluster_gap)
        .into_iter()
        .filter_map(|(first, last)| {
            anchor_after(frames, last, p).map(|anchor| Window { first, anchor })
        })
        .collect()
}

/// Whether the forward chain had trouble in the frame.
fn troubled(f: &JawFrame) -> bool {
    matches!(f.flag, Flag::Lost | Flag::Reinitialised)
}

/// The clusters of troubled frames (or `weak` ones), `(first, last)`.
fn clusters(frames: &[JawFrame], weak: &[bool], gap: usize) -> Vec<(usize, usize)> {
    let mut out: Vec<(usize, usize)> = Vec::new();
    for k in (0..frames.len()).filter(|&k| troubled(&frames[k]) || weak[k]) {
        match out.last_mut() {
            Some((_, last)) if k - *last <= gap => *last = k,
            _ => out.push((k, k)),
        }
    }
    out
}

/// The end of the first run of `anchor_frames` consecutive `ok` frames after `last`.
fn anchor_after(frames: &[JawFrame], last: usize, p: &BackwardParams) -> Option<usize> {
    let end = (last + p.max_anchor_search).min(frames.len().saturating_sub(1));
    let mut run = 0;
    for (k, f) in frames.iter().enumerate().take(end + 1).skip(last + 1) {
        run = if f.flag == Flag::Ok { run + 1 } else { 0 };
        if run >= p.anchor_frames.max(1) {
            return Some(k);
        }
    }
    None
}

/// The frame spans of several jaws' windows merged, `(first, anchor)` in frame order: both
/// jaws are tracked together in a frame, so overlapping windows are one backward chain.
pub fn spans(per_jaw: &[Vec<Window>]) -> Vec<Window> {
    let mut all: Vec<Window> = per_jaw.iter().flatten().copied().collect();
    all.sort_by_key(|w| (w.first, w.anchor));
    let mut out: Vec<Window> = Vec::new();
    for w in all {
        match out.last_mut() {
            Some(s) if w.first <= s.anchor => s.anchor = s.anchor.max(w.anchor),
            _ => out.push(w),
        }
    }
    out
}

/// Frames of the anchor's run that seed the backward chain, at most this many.
pub const SEED_FRAMES: usize = 10;

/// The forward frames that start a backward chain at `anchor`: up to [`SEED_FRAMES`] frames
/// from `anchor` onwards, latest first, so that [`crate::tracker::start_from`] over them (and
/// then over the backward results appended) sees the anchor as the previous frame.
pub fn chain_seed(frames: &[JawFrame], anchor: usize) -> Vec<JawFrame> {
    let end = (anchor + SEED_FRAMES).min(frames.len());
    frames[anchor..end].iter().rev().cloned().collect()
}

/// Whether the backward fit replaces the forward one: it is tracked, and the forward one is
/// not, or its first pass has the higher paper energy ([`crate::Seed::energy`], every camera
/// at the synchronised time in both; a NaN energy is the higher one).
pub fn prefer_backward(forward: &JawFrame, backward: &JawFrame) -> bool {
    let (f, b) = (forward.seed.energy, backward.seed.energy);
    let lower = match (f.is_nan(), b.is_nan()) {
        (_, true) => false,
        (true, false) => true,
        (false, false) => b < f,
    };
    backward.flag.is_tracked() && (!forward.flag.is_tracked() || lower)
}

/// Whether a jaw's backward chain in `span` starts (again) at frame `frame`: at the span's
/// anchor, and at the anchor of each of the jaw's own windows (`own`) in it. The span's anchor
/// is the later of the two jaws' anchors, for the other jaw a frame that may not be tracked,
/// where its chain only serves as the occluder until its own window begins.
pub fn chain_starts_at(own: &[Window], span: &Window, frame: usize) -> bool {
    frame == span.anchor || own.iter().any(|w| w.anchor == frame)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tracker::{Seed, start_from};
    use jawkit_geometry::Pose;

    fn frame(flag: Flag, energy: f64) -> JawFrame {
        JawFrame {
            pose: Pose::IDENTITY,
            energy,
            area_error_pct: 1.0,
            iterations: 1,
            evaluations: 1,
            flag,
            cameras: vec![],
            mask_px: 100,
            curvature: 100.0,
            seed: Seed {
                pose: Pose::IDENTITY,
                area_error_pct: 1.0,
                energy,
            },
        }
    }

    fn sequence(flags: &str) -> Vec<JawFrame> {
        flags
            .chars()
            .map(|c| {
                let flag = match c {
                    'o' => Flag::Ok,
                    'r' => Flag::Reinitialised,
                    'l' => Flag::Lost,
                    'h' => Flag::Hidden,
                    _ => Flag::Skipped,
                };
                frame(flag, 1.0)
            })
            .collect()
    }

    fn small() -> BackwardParams {
        BackwardParams {
            cluster_gap: 2,
            anchor_frames: 3,
            max_anchor_search: 6,
            min_curvature: 0.25,
        }
    }

    #[test]
    fn a_fit_the_masks_hardly_fixed_opens_a_window_as_a_lost_one_does() {
        //                      0123456789
        let mut f = sequence("oooooooooo");
        f[4].curvature = 20.0; // a fifth of the median 100: below a quarter
        f[6].curvature = 30.0; // above a quarter
        let weak = windows(&f, &small());
        assert_eq!(
            weak,
            vec![Window {
                first: 4,
                anchor: 7
            }]
        );
        f[4].curvature = 30.0;
        assert_eq!(windows(&f, &small()), vec![]);
        let off = BackwardParams {
            min_curvature: 0.0,
            ..small()
        };
        f[4].curvature = 1.0;
        assert_eq!(windows(&f, &off), vec![]);
    }

    #[test]
    fn a_cluster_runs_from_its_first_troubled_frame_to_its_anchor() {
        //                      0123456789
        let f = sequence("ohhlolroooo");
        assert_eq!(
            windows(&f, &small()),
            vec![Window {
                first: 3,
                anchor: 9
            }]
        );
    }

    #[test]
    fn troubled_frames_further_apart_than_the_gap_are_two_windows() {
        //                      0123456789012345
        let f = sequence("olooooolooooooo");
        let w = windows(&f, &small());
        assert_eq!(
            w,
            vec![
                Window {
                    first: 1,
                    anchor: 4
                },
                Window {
                    first: 7,
                    anchor: 10
                }
            ]
        );
        assert!(w[0].contains(1) && w[0].contains(3) && !w[0].contains(4));
    }

    #[test]
    fn a_cluster_without_an_anchor_in_reach_is_left_alone() {
        assert!(windows(&sequence("olooh oooo"), &small()).is_empty());
        assert!(windows(&sequence("oool"), &small()).is_empty());
        assert!(windows(&sequence("oooooo"), &small()).is_empty());
    }

    #[test]
    fn overlapping_windows_of_the_two_jaws_are_one_span() {
        let a = vec![
            Window {
                first: 2,
                anchor: 8,
            },
            Window {
                first: 20,
                anchor: 25,
            },
        ];
        let b = vec![
            Window {
                first: 6,
                anchor: 12,
            },
            Window {
                first: 13,
                anchor: 15,
            },
        ];
        assert_eq!(
            spans(&[a, b]),
            vec![
                Window {
                    first: 2,
                    anchor: 12
                },
                Window {
                    first: 13,
                    anchor: 15
                },
                Window {
                    first: 20,
                    anchor: 25
                }
            ]
        );
    }

    #[test]
    fn the_chain_starts_at_the_anchor_with_the_frames_after_it_behind() {
        let mut f = sequence("oooooo");
        for (k, x) in f.iter_mut().enumerate() {
            x.seed.pose = Pose::new(glam::DQuat::IDENTITY, glam::DVec3::new(k as f64, 0.0, 0.0));
        }
        let chain = chain_seed(&f, 2);
        assert_eq!(chain.len(), 4);
        let s = start_from(&chain, Pose::IDENTITY);
        assert_eq!(s.previous.translation.x, 2.0);
        assert_eq!(s.before.map(|b| b.translation.x), Some(3.0));
        // The constant-velocity prediction runs backwards in time.
        assert!((s.prediction().translation.x - 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_backward_fit_replaces_a_lost_one_or_a_worse_one_only() {
        let ok = |e| frame(Flag::Ok, e);
        assert!(prefer_backward(&frame(Flag::Lost, 1.0), &ok(5.0)));
        assert!(prefer_backward(&ok(5.0), &ok(4.0)));
        assert!(!prefer_backward(&ok(4.0), &ok(5.0)));
        assert!(!prefer_backward(&ok(4.0), &frame(Flag::Lost, 1.0)));
        assert!(!prefer_backward(
            &frame(Flag::Hidden, f64::NAN),
            &frame(Flag::Hidden, 0.0)
        ));
        assert!(prefer_backward(&frame(Flag::Ok, f64::NAN), &ok(5.0)));
        assert!(!prefer_backward(&ok(5.0), &frame(Flag::Ok, f64::NAN)));
        // The first passes' energies decide, not the reported poses' (which may see the
        // cameras at their exposures in one chain and not in the other).
        let mut refined = ok(4.0);
        refined.energy = 1.0;
        assert!(!prefer_backward(&ok(3.0), &refined));
    }

    #[test]
    fn a_jaw_s_chain_starts_at_the_span_s_anchor_and_again_at_its_own() {
        let span = Window {
            first: 2,
            anchor: 30,
        };
        let w = [
            Window {
                first: 2,
                anchor: 8,
            },
            Window {
                first: 20,
                anchor: 25,
            },
        ];
        assert!(chain_starts_at(&w, &span, 30));
        assert!(chain_starts_at(&w, &span, 8) && chain_starts_at(&w, &span, 25));
        assert!(!chain_starts_at(&w, &span, 7) && !chain_starts_at(&[], &span, 25));
    }
}
