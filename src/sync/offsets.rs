//! Camera offsets from flashes matched across cameras.
//!
//! **Convention** (the capture format's, and `truth/sync.yaml`'s): synchronised frame `k` is
//! frame `k + offsets[c]` of camera `c`. Time runs on the reference camera's clock (normally
//! `cameras[0]`). If an event (an edge of a flash) happens at time `t_c` in camera c's frame
//! time and `t_ref` in the reference's, the continuous offset is `o_c = t_c - t_ref + s` with
//! one integer shift `s` common to all cameras; `offsets[c]` is `o_c` rounded to the nearest
//! integer (halves round up), `subframe[c] = o_c - offsets[c]` lies in `[-0.5, 0.5)`, and `s`
//! makes the smallest offset 0 (so every synchronised frame from 0 exists in every camera, as
//! far as the recordings overlap). The reference's `subframe` is 0.
//!
//! **Matching.** Each camera's flashes are matched to the reference's by trying every pairing
//! of one flash of each with equal durations (within a frame) as a hypothesis for the offset,
//! counting how many flashes then line up at both edges, and keeping the hypothesis that lines
//! up the most (then the smallest residual). Flashes of different lengths therefore identify
//! each other even when a camera missed one; two different hypotheses lining up equally many
//! flashes is reported as ambiguous rather than guessed.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::flash::{Flash, FlashParams, analyse_series};

/// Two edges (or durations) closer than this (frames) are the same.
const MATCH_TOLERANCE: f64 = 1.0;

/// The synchronisation of a set of cameras.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SyncResult {
    /// The camera whose clock is the time base (its `subframe` is 0).
    pub reference: String,
    /// Integer offset per camera: synchronised frame k = camera frame k + offset. Smallest is 0.
    pub offsets: BTreeMap<String, i64>,
    /// Sub-frame part per camera, in `[-0.5, 0.5)`; the continuous offset is offset + subframe.
    pub subframe: BTreeMap<String, f64>,
    /// The flashes found in each camera (its own frame time).
    pub flashes: BTreeMap<String, Vec<Flash>>,
    /// How many of each camera's flashes were matched to the reference's.
    pub matched: BTreeMap<String, usize>,
    /// RMS spread (frames) of the matched edges' time differences around the fitted offset.
    pub residual: BTreeMap<String, f64>,
}

impl SyncResult {
    /// The continuous offset `offsets[c] + subframe[c]` of a camera.
    pub fn continuous_offset(&self, camera: &str) -> Option<f64> {
        Some(*self.offsets.get(camera)? as f64 + self.subframe.get(camera).copied().unwrap_or(0.0))
    }
}

/// Why cameras could not be synchronised.
#[derive(Debug, thiserror::Error)]
pub enum SyncError {
    /// No series at all.
    #[error("no cameras to synchronise")]
    NoCameras,
    /// The reference camera is not among the series.
    #[error("reference camera `{0}` has no intensity series")]
    UnknownReference(String),
    /// Some cameras saw no usable flash.
    #[error(
        "no flash found in camera(s) {}: {}. Switch the lights off for a few frames and on again while every camera records",
        .cameras.join(", "),
        .details.join("; ")
    )]
    NoFlash {
        /// The cameras without a flash.
        cameras: Vec<String>,
        /// Per camera, what the detector saw.
        details: Vec<String>,
    },
    /// A camera's flashes line up with none of the reference's.
    #[error(
        "camera `{camera}`: none of its flashes (durations {durations}) matches a flash of the reference camera `{reference}` (durations {reference_durations})"
    )]
    NoMatch {
        /// The camera.
        camera: String,
        /// The reference camera.
        reference: String,
        /// The camera's flash durations.
        durations: String,
        /// The reference's flash durations.
        reference_durations: String,
    },
    /// Two different offsets explain a camera's flashes equally well.
    #[error(
        "camera `{camera}`: its flashes match the reference `{reference}`'s equally well at offsets {first:.2} and {second:.2} frames; use flashes of different lengths"
    )]
    Ambiguous {
        /// The camera.
        camera: String,
        /// The reference camera.
        reference: String,
        /// One candidate relative offset.
        first: f64,
        /// Another candidate relative offset.
        second: f64,
    },
}

/// Synchronises cameras from their mean-intensity series, with the first camera in map order
/// as the reference. Use [`offsets_with_reference`] to name `cameras[0]` explicitly.
pub fn offsets(series_per_camera: &BTreeMap<String, Vec<f64>>) -> Result<SyncResult, SyncError> {
    let reference = series_per_camera
        .keys()
        .next()
        .ok_or(SyncError::NoCameras)?
        .clone();
    offsets_with_reference(series_per_camera, &reference, &FlashParams::default())
}

/// Synchronises cameras from their mean-intensity series; `reference` is normally
/// `capture.yaml`'s `cameras[0]`.
pub fn offsets_with_reference(
    series_per_camera: &BTreeMap<String, Vec<f64>>,
    reference: &str,
    params: &FlashParams,
) -> Result<SyncResult, SyncError> {
    let mut flashes = BTreeMap::new();
    let (mut missing, mut details) = (Vec::new(), Vec::new());
    for (cam, series) in series_per_camera {
        let a = analyse_series(series, params);
        if a.flashes.is_empty() {
            missing.push(cam.clone());
            details.push(format!("`{cam}`: {}", a.explain()));
        }
        flashes.insert(cam.clone(), a.flashes);
    }
    if !series_per_camera.contains_key(reference) {
        return Err(SyncError::UnknownReference(reference.to_string()));
    }
    if !missing.is_empty() {
        return Err(SyncError::NoFlash {
            cameras: missing,
            details,
        });
    }
    offsets_from_flashes(&flashes, reference)
}

/// The matching and offset step alone, on flashes already found.
pub fn offsets_from_flashes(
    flashes: &BTreeMap<String, Vec<Flash>>,
    reference: &str,
) -> Result<SyncResult, SyncError> {
    let refs = flashes
        .get(reference)
        .ok_or_else(|| SyncError::UnknownReference(reference.to_string()))?;
    let durations = |f: &[Flash]| {
        f.iter()
            .map(|x| format!("{:.1}", x.duration()))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut relative = BTreeMap::new();
    let mut matched = BTreeMap::new();
    let mut residual = BTreeMap::new();
    for (cam, mine) in flashes {
        if mine.is_empty() || refs.is_empty() {
            let cameras = if refs.is_empty() {
                vec![reference.to_string()]
            } else {
                vec![cam.clone()]
            };
            return Err(SyncError::NoFlash {
                cameras,
                details: vec!["no flashes given".into()],
            });
        }
        if cam == reference {
            relative.insert(cam.clone(), 0.0);
            matched.insert(cam.clone(), mine.len());
            residual.insert(cam.clone(), 0.0);
            continue;
        }
        // Hypotheses: (matches, residual, delta, pairs).
        let mut hyps: Vec<Hypothesis> = Vec::new();
        for fc in mine {
            for fr in refs {
                if (fc.duration() - fr.duration()).abs() > MATCH_TOLERANCE {
                    continue;
                }
                let delta = 0.5 * ((fc.drop - fr.drop) + (fc.rise - fr.rise));
                let (pairs, res) = line_up(mine, refs, delta);
                hyps.push(Hypothesis {
                    matches: pairs.len(),
                    residual: res,
                    delta,
                    pairs,
                });
            }
        }
        hyps.sort_by(|a, b| {
            b.matches
                .cmp(&a.matches)
                .then(a.residual.total_cmp(&b.residual))
                .then(a.delta.total_cmp(&b.delta))
        });
        let Some(best) = hyps.first() else {
            return Err(SyncError::NoMatch {
                camera: cam.clone(),
                reference: reference.to_string(),
                durations: durations(mine),
                reference_durations: durations(refs),
            });
        };
        if let Some(other) = hyps
            .iter()
            .find(|h| h.matches == best.matches && (h.delta - best.delta).abs() > MATCH_TOLERANCE)
        {
            return Err(SyncError::Ambiguous {
                camera: cam.clone(),
                reference: reference.to_string(),
                first: best.delta,
                second: other.delta,
            });
        }
        // Least squares over both edges of every matched flash: the mean difference.
        let diffs: Vec<f64> = best
            .pairs
            .iter()
            .flat_map(|&(i, j)| [mine[i].drop - refs[j].drop, mine[i].rise - refs[j].rise])
            .collect();
        let rel = diffs.iter().sum::<f64>() / diffs.len() as f64;
        let rms =
            (diffs.iter().map(|d| (d - rel) * (d - rel)).sum::<f64>() / diffs.len() as f64).sqrt();
        relative.insert(cam.clone(), rel);
        matched.insert(cam.clone(), best.pairs.len());
        residual.insert(cam.clone(), rms);
    }
    let whole: BTreeMap<String, i64> = relative
        .iter()
        .map(|(c, &r)| (c.clone(), (r + 0.5).floor() as i64))
        .collect();
    let shift = -whole.values().copied().min().unwrap_or(0);
    let subframe = relative
        .iter()
        .map(|(c, &r)| (c.clone(), r - whole[c] as f64))
        .collect();
    let offsets = whole.into_iter().map(|(c, k)| (c, k + shift)).collect();
    Ok(SyncResult {
        reference: reference.to_string(),
        offsets,
        subframe,
        flashes: flashes.clone(),
        matched,
        residual,
    })
}

/// One candidate relative offset and how well it lines the flashes up.
struct Hypothesis {
    /// Number of flashes lined up.
    matches: usize,
    /// Summed absolute edge residual of those (frames).
    residual: f64,
    /// Relative offset camera − reference (frames).
    delta: f64,
    /// (camera flash, reference flash) index pairs.
    pairs: Vec<(usize, usize)>,
}

/// Pairs flashes of a camera with the reference's under a relative offset `delta`: each
/// camera flash with the reference flash whose two edges are both within tolerance (closest
/// first, each reference flash used once). Returns the pairs and the summed edge residual.
fn line_up(mine: &[Flash], refs: &[Flash], delta: f64) -> (Vec<(usize, usize)>, f64) {
    let mut used = vec![false; refs.len()];
    let mut pairs = Vec::new();
    let mut total = 0.0;
    for (i, fc) in mine.iter().enumerate() {
        let best = refs
            .iter()
            .enumerate()
            .filter(|(j, _)| !used[*j])
            .map(|(j, fr)| {
                (
                    j,
                    (fc.drop - delta - fr.drop).abs(),
                    (fc.rise - delta - fr.rise).abs(),
                )
            })
            .filter(|&(_, d, r)| d <= MATCH_TOLERANCE && r <= MATCH_TOLERANCE)
            .min_by(|a, b| (a.1 + a.2).total_cmp(&(b.1 + b.2)));
        if let Some((j, d, r)) = best {
            used[j] = true;
            pairs.push((i, j));
            total += d + r;
        }
    }
    (pairs, total)
}
