//! The `vs_truth` tables of `calibration` and `synchronisation` (synthetic actors; no rows for
//! a real capture), and the summaries the report prints of them.

use anyhow::Result;
use jawkit_table::{Batch, TableBuilder, col_bool, col_f64};

/// One camera of `calibration.vs_truth`.
#[derive(Clone, Debug, PartialEq)]
pub struct CalibrationRow {
    /// Camera name.
    pub camera: String,
    /// Largest relative error of fx, fy, cx, cy.
    pub intrinsics_rel_err: f64,
    /// Rotation error (degrees).
    pub rotation_deg: f64,
    /// Camera-centre error (mm).
    pub centre_mm: f64,
}

/// Writes `calibration.vs_truth`.
pub fn write_calibration(rows: &[CalibrationRow]) -> Result<Batch> {
    TableBuilder::new()
        .str(
            "camera",
            &rows.iter().map(|r| r.camera.as_str()).collect::<Vec<_>>(),
        )
        .f64(
            "intrinsics_rel_err",
            rows.iter().map(|r| r.intrinsics_rel_err).collect(),
        )
        .f64(
            "rotation_deg",
            rows.iter().map(|r| r.rotation_deg).collect(),
        )
        .f64("centre_mm", rows.iter().map(|r| r.centre_mm).collect())
        .build()
}

/// The largest finite value, if any.
fn max_finite(v: Vec<f64>) -> Option<f64> {
    v.into_iter()
        .filter(|x| x.is_finite())
        .fold(None, |m: Option<f64>, x| Some(m.map_or(x, |m| m.max(x))))
}

/// The worst errors of `calibration.vs_truth`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CalibrationSummary {
    /// Largest relative intrinsics error.
    pub intrinsics_rel_err_max: Option<f64>,
    /// Largest rotation error (degrees).
    pub rotation_deg_max: Option<f64>,
    /// Largest centre error (mm).
    pub centre_mm_max: Option<f64>,
}

/// Reads `calibration.vs_truth` as its worst errors (None when it has no rows).
pub fn read_calibration(t: &Batch) -> Result<Option<CalibrationSummary>> {
    if t.num_rows() == 0 {
        return Ok(None);
    }
    Ok(Some(CalibrationSummary {
        intrinsics_rel_err_max: max_finite(col_f64(t, "intrinsics_rel_err")?),
        rotation_deg_max: max_finite(col_f64(t, "rotation_deg")?),
        centre_mm_max: max_finite(col_f64(t, "centre_mm")?),
    }))
}

/// One camera of `synchronisation.vs_truth`.
#[derive(Clone, Debug, PartialEq)]
pub struct SynchronisationRow {
    /// Camera name.
    pub camera: String,
    /// The true offset (frames).
    pub true_offset: i64,
    /// The found offset (frames).
    pub offset: i64,
    /// Whether the found offset, relative to the first camera's, is the true one.
    pub exact: bool,
    /// Sub-frame error (frames; NaN where the capture simulates no sub-frame offsets).
    pub subframe_err: f64,
}

/// Writes `synchronisation.vs_truth`.
pub fn write_synchronisation(rows: &[SynchronisationRow]) -> Result<Batch> {
    TableBuilder::new()
        .str(
            "camera",
            &rows.iter().map(|r| r.camera.as_str()).collect::<Vec<_>>(),
        )
        .i64("true_offset", rows.iter().map(|r| r.true_offset).collect())
        .i64("offset", rows.iter().map(|r| r.offset).collect())
        .bool("exact", rows.iter().map(|r| r.exact).collect())
        .f64(
            "subframe_err",
            rows.iter().map(|r| r.subframe_err).collect(),
        )
        .meta(
            "note",
            "subframe_err is NaN where the capture simulates no sub-frame offsets",
        )
        .build()
}

/// The summary of `synchronisation.vs_truth`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SynchronisationSummary {
    /// Whether every camera's integer offset is exact.
    pub offsets_exact: bool,
    /// Largest sub-frame error (frames).
    pub subframe_err_max: Option<f64>,
}

/// Reads `synchronisation.vs_truth` (written by the stage: camera, true and found offset,
/// exact, sub-frame error) as its summary (None when it has no rows).
pub fn read_synchronisation(t: &Batch) -> Result<Option<SynchronisationSummary>> {
    if t.num_rows() == 0 {
        return Ok(None);
    }
    Ok(Some(SynchronisationSummary {
        offsets_exact: col_bool(t, "exact")?.iter().all(|&e| e),
        subframe_err_max: max_finite(col_f64(t, "subframe_err")?),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn calibration_summary_takes_the_finite_maxima() {
        let rows = [
            CalibrationRow {
                camera: "a".into(),
                intrinsics_rel_err: 0.01,
                rotation_deg: f64::NAN,
                centre_mm: 2.0,
            },
            CalibrationRow {
                camera: "b".into(),
                intrinsics_rel_err: 0.03,
                rotation_deg: f64::NAN,
                centre_mm: 1.0,
            },
        ];
        let s = read_calibration(&write_calibration(&rows).unwrap())
            .unwrap()
            .unwrap();
        assert_eq!(s.intrinsics_rel_err_max, Some(0.03));
        assert_eq!(s.rotation_deg_max, None);
        assert_eq!(s.centre_mm_max, Some(2.0));
        assert!(
            read_calibration(&write_calibration(&[]).unwrap())
                .unwrap()
                .is_none()
        );
    }
}
