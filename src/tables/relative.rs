//! `relative` (written by `relative` and `import`): frame, qw qx qy qz tx ty tz of the relative
//! pose T = T_upper⁻¹ T_lower (lower-teeth frame to upper-teeth frame, mm). Also reads the
//! world-pose tables (`capture.truth_poses`, `tracking.poses`: frame, jaw, qw..tz of
//! T_world_from_mesh) as relative poses.

use anyhow::Result;
use glam::{DQuat, DVec3};
use jawkit_geometry::Pose;
use jawkit_model::poses::{WorldPose, relative_from_rows, relative_from_world};
use jawkit_table::{Batch, TableBuilder, col_f64, col_i64, col_str};

/// Quaternions (w, x, y, z) and translations of a pose table.
type Columns = (Vec<[f64; 4]>, Vec<[f64; 3]>);

fn pose_columns(t: &Batch) -> Result<Columns> {
    let c = |n: &str| col_f64(t, n);
    let (qw, qx, qy, qz) = (c("qw")?, c("qx")?, c("qy")?, c("qz")?);
    let (tx, ty, tz) = (c("tx")?, c("ty")?, c("tz")?);
    let q = (0..qw.len())
        .map(|i| [qw[i], qx[i], qy[i], qz[i]])
        .collect();
    let t = (0..tx.len()).map(|i| [tx[i], ty[i], tz[i]]).collect();
    Ok((q, t))
}

/// Reads a relative-pose table: (frame, T) per row.
pub fn read(t: &Batch) -> Result<Vec<(i64, Pose)>> {
    let (q, tr) = pose_columns(t)?;
    relative_from_rows(&col_i64(t, "frame")?, &q, &tr)
}

/// Writes a relative-pose table.
pub fn write(rows: &[(i64, Pose)]) -> Result<Batch> {
    let g = |f: &dyn Fn(&Pose) -> f64| rows.iter().map(|(_, p)| f(p)).collect::<Vec<f64>>();
    TableBuilder::new()
        .i64("frame", rows.iter().map(|r| r.0).collect())
        .f64("qw", g(&|p| p.rotation.w))
        .f64("qx", g(&|p| p.rotation.x))
        .f64("qy", g(&|p| p.rotation.y))
        .f64("qz", g(&|p| p.rotation.z))
        .f64("tx", g(&|p| p.translation.x))
        .f64("ty", g(&|p| p.translation.y))
        .f64("tz", g(&|p| p.translation.z))
        .meta(
            "pose",
            "T = T_upper^-1 T_lower: lower-teeth frame to upper-teeth frame; mm",
        )
        .build()
}

/// Reads a world-pose table (frame, jaw, qw..tz of T_world_from_mesh) as relative poses.
pub fn read_world(t: &Batch) -> Result<Vec<(i64, Pose)>> {
    let frames = col_i64(t, "frame")?;
    let jaws = col_str(t, "jaw")?;
    let (q, tr) = pose_columns(t)?;
    let rows: Vec<WorldPose<'_>> = (0..frames.len())
        .map(|i| WorldPose {
            frame: frames[i],
            jaw: jaws[i].as_str(),
            pose: Pose::new(
                DQuat::from_xyzw(q[i][1], q[i][2], q[i][3], q[i][0]),
                DVec3::from_array(tr[i]),
            ),
        })
        .collect();
    relative_from_world(&rows)
}

/// Reads a world-pose table as `(frame, [T_upper, T_lower])` per frame that has both jaws,
/// in frame order (for measuring tracked poses against the true ones).
pub fn read_world_pairs(t: &Batch) -> Result<Vec<(i64, [Pose; 2])>> {
    let frames = col_i64(t, "frame")?;
    let jaws = col_str(t, "jaw")?;
    let (q, tr) = pose_columns(t)?;
    let mut by_frame: std::collections::BTreeMap<i64, [Option<Pose>; 2]> = Default::default();
    for i in 0..frames.len() {
        let j = match jaws[i].as_str() {
            "upper" => 0,
            "lower" => 1,
            other => anyhow::bail!(
                "row {i} (frame {}): jaw {other:?} is neither upper nor lower",
                frames[i]
            ),
        };
        let pose = Pose::new(
            DQuat::from_xyzw(q[i][1], q[i][2], q[i][3], q[i][0]),
            DVec3::from_array(tr[i]),
        );
        by_frame.entry(frames[i]).or_default()[j] = Some(pose);
    }
    Ok(by_frame
        .into_iter()
        .filter_map(|(k, [u, l])| Some((k, [u?, l?])))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn world_pairs_keep_the_frames_with_both_jaws() {
        let p = Pose::new(DQuat::from_rotation_x(0.2), DVec3::new(1.0, -2.0, 3.5));
        type Row = (i64, String, DQuat, DVec3);
        let row = |frame: i64, jaw: &str, pose: &Pose| -> Row {
            (frame, jaw.to_string(), pose.rotation, pose.translation)
        };
        let rows = [
            row(3, "lower", &p),
            row(3, "upper", &Pose::IDENTITY),
            row(4, "upper", &p),
        ];
        let c = |f: &dyn Fn(&Row) -> f64| rows.iter().map(f).collect();
        let jaws: Vec<&str> = rows.iter().map(|r| r.1.as_str()).collect();
        let t = TableBuilder::new()
            .i64("frame", rows.iter().map(|r| r.0).collect())
            .str("jaw", &jaws)
            .f64("qw", c(&|r| r.2.w))
            .f64("qx", c(&|r| r.2.x))
            .f64("qy", c(&|r| r.2.y))
            .f64("qz", c(&|r| r.2.z))
            .f64("tx", c(&|r| r.3.x))
            .f64("ty", c(&|r| r.3.y))
            .f64("tz", c(&|r| r.3.z))
            .build()
            .unwrap();
        let pairs = read_world_pairs(&t).unwrap();
        assert_eq!(pairs.len(), 1);
        assert_eq!(pairs[0].0, 3);
        assert_eq!(pairs[0].1[0], Pose::IDENTITY);
        assert!((pairs[0].1[1].translation - p.translation).length() < 1e-12);
    }

    #[test]
    fn round_trips() {
        let p = Pose::new(DQuat::from_rotation_x(0.2), DVec3::new(1.0, -2.0, 3.5));
        let rows = vec![(0, Pose::IDENTITY), (5, p)];
        let back = read(&write(&rows).unwrap()).unwrap();
        assert_eq!(back.len(), 2);
        assert_eq!(back[1].0, 5);
        assert!((back[1].1.translation - p.translation).length() < 1e-12);
        assert!(back[1].1.rotation.angle_between(p.rotation) < 1e-12);
    }
}
