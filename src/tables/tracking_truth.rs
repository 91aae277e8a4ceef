//! The tables of `tracking_truth` (tracked poses measured against the true ones), read by the
//! report.
//!
//! `tracking_truth.frames`: one row per tracked frame with true poses: `frame`, `relative_mm`
//! (the largest mandible-vertex distance between the true and the tracked T_upper⁻¹ T_lower),
//! per jaw `rotation_deg_{upper,lower}` and `translation_mm_{upper,lower}` (world pose errors),
//! `area_error_pct_{upper,lower}` (the tracked row's own area error),
//! `floor_area_error_pct_{upper,lower}` (the area error at the true pose: what a perfect
//! tracker would report), `visible_fraction_{upper,lower}` (the fraction of the jaw's clean
//! silhouette at the true poses that is mask), `occluded` (lips or tongue hide more than
//! three quarters of a jaw's clean silhouette, where it is the front-most jaw at the true
//! poses) and `gap_floor_mm` (the relative error of the truth with the frames the tracker
//! could not see filled by the tracker's own rule from the true poses around them: 0 where
//! both jaws were seen).
//!
//! `tracking_truth.summary`: one row per measure and subset (`all`, `occluded`, `clear`):
//! `measure`, `subset`, `frames`, `mean`, `median`, `p95`.

use anyhow::Result;
use jawkit_table::{Batch, TableBuilder, col_bool, col_f64, col_i64, col_str};

/// One frame against the truth.
#[derive(Clone, Debug, PartialEq)]
pub struct TruthFrame {
    /// Synchronised frame index.
    pub frame: i64,
    /// Relative pose error, mm.
    pub relative_mm: f64,
    /// Per jaw (upper, lower), rotation error, degrees.
    pub rotation_deg: [f64; 2],
    /// Per jaw, translation error, mm.
    pub translation_mm: [f64; 2],
    /// Per jaw, the tracked row's area error, % (NaN without mask pixels).
    pub area_error_pct: [f64; 2],
    /// Per jaw, the area error at the true pose, %.
    pub floor_area_error_pct: [f64; 2],
    /// Per jaw, the fraction of its clean silhouette at the true poses that is mask.
    pub visible_fraction: [f64; 2],
    /// Whether a jaw is occluded at its true pose.
    pub occluded: bool,
    /// The gap floor, mm: the relative error of the truth with the unseen jaws filled in.
    pub gap_floor_mm: f64,
}

/// Writes `tracking_truth.frames`.
pub fn write_frames(rows: &[TruthFrame]) -> Result<Batch> {
    let col = |f: &dyn Fn(&TruthFrame) -> f64| rows.iter().map(f).collect::<Vec<f64>>();
    TableBuilder::new()
        .i64("frame", rows.iter().map(|r| r.frame).collect())
        .f64("relative_mm", col(&|r| r.relative_mm))
        .f64("rotation_deg_upper", col(&|r| r.rotation_deg[0]))
        .f64("rotation_deg_lower", col(&|r| r.rotation_deg[1]))
        .f64("translation_mm_upper", col(&|r| r.translation_mm[0]))
        .f64("translation_mm_lower", col(&|r| r.translation_mm[1]))
        .f64("area_error_pct_upper", col(&|r| r.area_error_pct[0]))
        .f64("area_error_pct_lower", col(&|r| r.area_error_pct[1]))
        .f64(
            "floor_area_error_pct_upper",
            col(&|r| r.floor_area_error_pct[0]),
        )
        .f64(
            "floor_area_error_pct_lower",
            col(&|r| r.floor_area_error_pct[1]),
        )
        .f64("visible_fraction_upper", col(&|r| r.visible_fraction[0]))
        .f64("visible_fraction_lower", col(&|r| r.visible_fraction[1]))
        .bool("occluded", rows.iter().map(|r| r.occluded).collect())
        .f64("gap_floor_mm", col(&|r| r.gap_floor_mm))
        .build()
}

/// Reads `tracking_truth.frames`.
pub fn read_frames(t: &Batch) -> Result<Vec<TruthFrame>> {
    let c = |n: &str| col_f64(t, n);
    let (frame, rel, occ) = (
        col_i64(t, "frame")?,
        c("relative_mm")?,
        col_bool(t, "occluded")?,
    );
    let (ru, rl) = (c("rotation_deg_upper")?, c("rotation_deg_lower")?);
    let (tu, tl) = (c("translation_mm_upper")?, c("translation_mm_lower")?);
    let (au, al) = (c("area_error_pct_upper")?, c("area_error_pct_lower")?);
    let (fu, fl) = (
        c("floor_area_error_pct_upper")?,
        c("floor_area_error_pct_lower")?,
    );
    let (vu, vl) = (c("visible_fraction_upper")?, c("visible_fraction_lower")?);
    let gap = c("gap_floor_mm")?;
    Ok((0..frame.len())
        .map(|i| TruthFrame {
            frame: frame[i],
            relative_mm: rel[i],
            rotation_deg: [ru[i], rl[i]],
            translation_mm: [tu[i], tl[i]],
            area_error_pct: [au[i], al[i]],
            floor_area_error_pct: [fu[i], fl[i]],
            visible_fraction: [vu[i], vl[i]],
            occluded: occ[i],
            gap_floor_mm: gap[i],
        })
        .collect())
}

/// One measure over one subset of the frames.
#[derive(Clone, Debug, PartialEq)]
pub struct SummaryRow {
    /// `relative_mm`, `rotation_deg.upper`, `translation_mm.lower`, `floor_area_error_pct`, ...
    pub measure: String,
    /// `all`, `occluded` or `clear`.
    pub subset: String,
    /// Frames in the subset.
    pub frames: i64,
    /// Mean of the finite values.
    pub mean: f64,
    /// Median.
    pub median: f64,
    /// 95th percentile.
    pub p95: f64,
}

/// Writes `tracking_truth.summary`.
pub fn write_summary(rows: &[SummaryRow]) -> Result<Batch> {
    let m: Vec<&str> = rows.iter().map(|r| r.measure.as_str()).collect();
    let s: Vec<&str> = rows.iter().map(|r| r.subset.as_str()).collect();
    TableBuilder::new()
        .str("measure", &m)
        .str("subset", &s)
        .i64("frames", rows.iter().map(|r| r.frames).collect())
        .f64("mean", rows.iter().map(|r| r.mean).collect())
        .f64("median", rows.iter().map(|r| r.median).collect())
        .f64("p95", rows.iter().map(|r| r.p95).collect())
        .build()
}

/// Reads `tracking_truth.summary`.
pub fn read_summary(t: &Batch) -> Result<Vec<SummaryRow>> {
    let (m, s) = (col_str(t, "measure")?, col_str(t, "subset")?);
    let n = col_i64(t, "frames")?;
    let (mean, median, p95) = (
        col_f64(t, "mean")?,
        col_f64(t, "median")?,
        col_f64(t, "p95")?,
    );
    Ok((0..m.len())
        .map(|i| SummaryRow {
            measure: m[i].clone(),
            subset: s[i].clone(),
            frames: n[i],
            mean: mean[i],
            median: median[i],
            p95: p95[i],
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_tables_round_trip() {
        let f = vec![TruthFrame {
            frame: 7,
            relative_mm: 0.25,
            rotation_deg: [0.1, 0.2],
            translation_mm: [0.3, 0.4],
            area_error_pct: [1.5, f64::NAN],
            floor_area_error_pct: [0.5, f64::NAN],
            visible_fraction: [0.75, 0.25],
            occluded: true,
            gap_floor_mm: 1.5,
        }];
        let back = read_frames(&write_frames(&f).unwrap()).unwrap();
        assert_eq!(back[0].rotation_deg, [0.1, 0.2]);
        assert_eq!(back[0].visible_fraction, [0.75, 0.25]);
        assert_eq!(back[0].gap_floor_mm, 1.5);
        assert!(back[0].floor_area_error_pct[1].is_nan() && back[0].occluded);
        let s = vec![SummaryRow {
            measure: "relative_mm".into(),
            subset: "all".into(),
            frames: 1,
            mean: 0.25,
            median: 0.25,
            p95: 0.25,
        }];
        assert_eq!(read_summary(&write_summary(&s).unwrap()).unwrap(), s);
    }
}
