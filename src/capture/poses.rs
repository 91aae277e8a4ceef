//! `truth/poses.parquet`: one row per synchronised frame and jaw with the true
//! `T_world_from_mesh` as a unit quaternion `(qw, qx, qy, qz)` and translation `(tx, ty, tz)` (mm).
//!
//! Columns, in this order: `frame` (int64), `jaw` (utf8, `upper` or `lower`), `qw`, `qx`, `qy`,
//! `qz`, `tx`, `ty`, `tz` (float64). Rows are written in the order given; [`JawPoses`] writes
//! frame by frame, upper before lower. Bytes are deterministic (written through `jawkit-table`).

use std::path::Path;

use anyhow::{Context, Result, bail};
use glam::{DQuat, DVec3};
use jawkit_geometry::Pose;
use jawkit_table::{TableBuilder, col_f64, col_i64, col_str};

use crate::types::Jaw;

/// One row of `poses.parquet`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseRow {
    /// Synchronised frame index.
    pub frame: i64,
    /// Which arch.
    pub jaw: Jaw,
    /// `T_world_from_mesh` of that arch at that frame.
    pub pose: Pose,
}

/// The poses of both arches for frames `first_frame, first_frame + 1, ...`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct JawPoses {
    /// Synchronised index of the first frame.
    pub first_frame: i64,
    /// `T_world_from_upper` per frame.
    pub upper: Vec<Pose>,
    /// `T_world_from_lower` per frame (same length as `upper`).
    pub lower: Vec<Pose>,
}

impl JawPoses {
    /// The rows, frame by frame, upper before lower.
    pub fn to_rows(&self) -> Vec<PoseRow> {
        let mut rows = Vec::with_capacity(self.upper.len() * 2);
        for (i, (u, l)) in self.upper.iter().zip(&self.lower).enumerate() {
            let frame = self.first_frame + i as i64;
            rows.push(PoseRow {
                frame,
                jaw: Jaw::Upper,
                pose: *u,
            });
            rows.push(PoseRow {
                frame,
                jaw: Jaw::Lower,
                pose: *l,
            });
        }
        rows
    }

    /// Collects rows (any order) into per-jaw sequences. Every frame from the smallest to the
    /// largest must have exactly one row for each jaw.
    pub fn from_rows(rows: &[PoseRow]) -> Result<JawPoses> {
        if rows.is_empty() {
            return Ok(JawPoses::default());
        }
        let first = rows.iter().map(|r| r.frame).min().unwrap_or(0);
        let last = rows.iter().map(|r| r.frame).max().unwrap_or(0);
        let n = usize::try_from(last - first + 1).context("frame range too large")?;
        let mut upper: Vec<Option<Pose>> = vec![None; n];
        let mut lower: Vec<Option<Pose>> = vec![None; n];
        for r in rows {
            let slot = match r.jaw {
                Jaw::Upper => &mut upper[(r.frame - first) as usize],
                Jaw::Lower => &mut lower[(r.frame - first) as usize],
            };
            if slot.is_some() {
                bail!("two rows for frame {} jaw {}", r.frame, r.jaw);
            }
            *slot = Some(r.pose);
        }
        let collect = |v: Vec<Option<Pose>>, jaw: Jaw| -> Result<Vec<Pose>> {
            v.into_iter()
                .enumerate()
                .map(|(i, p)| {
                    p.with_context(|| format!("no row for frame {} jaw {jaw}", first + i as i64))
                })
                .collect()
        };
        Ok(JawPoses {
            first_frame: first,
            upper: collect(upper, Jaw::Upper)?,
            lower: collect(lower, Jaw::Lower)?,
        })
    }

    /// The relative jaw pose `T = T_upper⁻¹ T_lower` per frame (lower-teeth into upper-teeth
    /// coordinates; identity when the mouth is closed as scanned).
    pub fn relative(&self) -> Vec<Pose> {
        self.upper
            .iter()
            .zip(&self.lower)
            .map(|(u, l)| u.inverse() * *l)
            .collect()
    }
}

/// Encodes rows as deterministic Parquet bytes.
pub fn poses_to_parquet_bytes(rows: &[PoseRow]) -> Result<Vec<u8>> {
    let col = |f: fn(&PoseRow) -> f64| rows.iter().map(f).collect::<Vec<f64>>();
    let jaws: Vec<&str> = rows.iter().map(|r| r.jaw.as_str()).collect();
    let batch = TableBuilder::new()
        .i64("frame", rows.iter().map(|r| r.frame).collect())
        .str("jaw", &jaws)
        .f64("qw", col(|r| r.pose.rotation.w))
        .f64("qx", col(|r| r.pose.rotation.x))
        .f64("qy", col(|r| r.pose.rotation.y))
        .f64("qz", col(|r| r.pose.rotation.z))
        .f64("tx", col(|r| r.pose.translation.x))
        .f64("ty", col(|r| r.pose.translation.y))
        .f64("tz", col(|r| r.pose.translation.z))
        .build()?;
    jawkit_table::to_parquet_bytes(&batch)
}

/// Decodes Parquet bytes of the `poses.parquet` layout; `what` names the source in errors.
pub fn poses_from_parquet_bytes(bytes: &[u8], what: &str) -> Result<Vec<PoseRow>> {
    let batch = jawkit_table::from_parquet_bytes(bytes)
        .with_context(|| format!("{what}: not a readable Parquet file"))?;
    let ctx = || {
        format!(
            "{what}: expected columns frame (int64), jaw (utf8), qw qx qy qz tx ty tz (float64)"
        )
    };
    let frame = col_i64(&batch, "frame").with_context(ctx)?;
    let jaw = col_str(&batch, "jaw").with_context(ctx)?;
    let names = ["qw", "qx", "qy", "qz", "tx", "ty", "tz"];
    let mut cols = Vec::with_capacity(7);
    for n in names {
        cols.push(col_f64(&batch, n).with_context(ctx)?);
    }
    let mut rows = Vec::with_capacity(frame.len());
    for i in 0..frame.len() {
        let Some(j) = Jaw::parse(&jaw[i]) else {
            bail!(
                "{what}: row {i} (frame {}): jaw is `{}`, expected `upper` or `lower`",
                frame[i],
                jaw[i]
            );
        };
        let q = DQuat::from_xyzw(cols[1][i], cols[2][i], cols[3][i], cols[0][i]);
        let norm = q.length();
        if !norm.is_finite() || (norm - 1.0).abs() > 1e-6 {
            bail!(
                "{what}: row {i} (frame {}, {j}): quaternion norm is {norm}, expected a unit quaternion",
                frame[i]
            );
        }
        let t = DVec3::new(cols[4][i], cols[5][i], cols[6][i]);
        if !t.is_finite() {
            bail!(
                "{what}: row {i} (frame {}, {j}): translation is not finite",
                frame[i]
            );
        }
        rows.push(PoseRow {
            frame: frame[i],
            jaw: j,
            pose: Pose::new(q.normalize(), t),
        });
    }
    Ok(rows)
}

/// Writes `poses.parquet` atomically.
pub fn write_poses_parquet(path: &Path, rows: &[PoseRow]) -> Result<()> {
    jawkit_table::write_atomic(path, &poses_to_parquet_bytes(rows)?)
}

/// Reads `poses.parquet`; errors name the file.
pub fn read_poses_parquet(path: &Path) -> Result<Vec<PoseRow>> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    poses_from_parquet_bytes(&bytes, &path.display().to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> JawPoses {
        let upper = (0..5)
            .map(|i| {
                Pose::new(
                    DQuat::from_rotation_y(0.01 * i as f64),
                    DVec3::new(1.0, 2.0, 200.0 + i as f64),
                )
            })
            .collect();
        let lower = (0..5)
            .map(|i| {
                Pose::new(
                    DQuat::from_rotation_x(-0.05 * i as f64).normalize(),
                    DVec3::new(1.0, 2.5, 201.0 - 0.1 * i as f64),
                )
            })
            .collect();
        JawPoses {
            first_frame: 10,
            upper,
            lower,
        }
    }

    #[test]
    fn parquet_round_trip_is_exact_and_deterministic() {
        let poses = sample();
        let rows = poses.to_rows();
        let a = poses_to_parquet_bytes(&rows).unwrap();
        let b = poses_to_parquet_bytes(&rows).unwrap();
        assert_eq!(a, b);
        let back = poses_from_parquet_bytes(&a, "mem").unwrap();
        assert_eq!(back.len(), 10);
        for (x, y) in back.iter().zip(&rows) {
            assert_eq!(x.frame, y.frame);
            assert_eq!(x.jaw, y.jaw);
            assert!((x.pose.rotation - y.pose.rotation).length() < 1e-15);
            assert_eq!(x.pose.translation, y.pose.translation);
        }
        assert_eq!(JawPoses::from_rows(&back).unwrap().first_frame, 10);
    }

    #[test]
    fn file_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("poses.parquet");
        let rows = sample().to_rows();
        write_poses_parquet(&p, &rows).unwrap();
        let back = JawPoses::from_rows(&read_poses_parquet(&p).unwrap()).unwrap();
        assert_eq!(back.upper.len(), 5);
        assert!((back.lower[3].translation - sample().lower[3].translation).length() == 0.0);
    }

    #[test]
    fn from_rows_reports_missing_and_duplicate_rows() {
        let mut rows = sample().to_rows();
        rows.remove(3); // frame 11, lower
        let err = JawPoses::from_rows(&rows).unwrap_err().to_string();
        assert!(err.contains("frame 11 jaw lower"), "{err}");
        let mut rows = sample().to_rows();
        rows.push(rows[0]);
        let err = JawPoses::from_rows(&rows).unwrap_err().to_string();
        assert!(err.contains("two rows for frame 10 jaw upper"), "{err}");
    }

    #[test]
    fn relative_pose_is_identity_when_equal() {
        let p = sample();
        let same = JawPoses {
            first_frame: 0,
            upper: p.upper.clone(),
            lower: p.upper.clone(),
        };
        for t in same.relative() {
            assert!(t.translation.length() < 1e-12);
            assert!(t.rotation.angle_between(DQuat::IDENTITY) < 1e-7);
        }
        // T_upper * T == T_lower
        for ((u, l), t) in p.upper.iter().zip(&p.lower).zip(p.relative()) {
            let x = DVec3::new(3.0, -1.0, 2.0);
            assert!(((*u * t).transform_point(x) - l.transform_point(x)).length() < 1e-12);
        }
    }

    #[test]
    fn bad_jaw_name_is_reported_with_row() {
        let batch = TableBuilder::new()
            .i64("frame", vec![0])
            .str("jaw", &["middle"])
            .f64("qw", vec![1.0])
            .f64("qx", vec![0.0])
            .f64("qy", vec![0.0])
            .f64("qz", vec![0.0])
            .f64("tx", vec![0.0])
            .f64("ty", vec![0.0])
            .f64("tz", vec![0.0])
            .build()
            .unwrap();
        let bytes = jawkit_table::to_parquet_bytes(&batch).unwrap();
        let err = poses_from_parquet_bytes(&bytes, "truth/poses.parquet")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("truth/poses.parquet") && err.contains("middle"),
            "{err}"
        );
    }
}
