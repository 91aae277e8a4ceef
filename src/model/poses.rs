//! Relative jaw poses and the pose files of pose-only actors.
//!
//! The model is built on the motion of the lower teeth relative to the upper teeth, which
//! removes head motion (Eq. 1–3): with T_U and T_L the world poses of the two meshes,
//! T = T_U⁻¹ T_L, i.e. R = R_Uᵀ R_L and t = R_Uᵀ (t_L − t_U). T maps lower-teeth (mandible)
//! coordinates into upper-teeth (skull) coordinates.
//!
//! Pose-only actors bring either a table of relative poses (frame, unit quaternion,
//! translation) or a whitespace-separated text file of se(3) vectors, one per line, in the
//! layout of the authors' `JawPose.txt`: three rotations (rad), then three translations (mm).
//! Every bad row is reported with its line number and what to fix.

use std::collections::BTreeMap;

use anyhow::{Result, bail};
use glam::{DQuat, DVec3};
use jawkit_geometry::Pose;

use crate::Xi;

/// How far from 1 a quaternion's norm may be before it is "not a rotation".
pub const QUAT_NORM_TOLERANCE: f64 = 1e-3;

/// The relative pose T = T_upper⁻¹ T_lower (Eq. 1–3).
pub fn relative_pose(upper: &Pose, lower: &Pose) -> Pose {
    let r = upper.rotation.conjugate() * lower.rotation;
    let t = upper.rotation.conjugate() * (lower.translation - upper.translation);
    Pose::new(r.normalize(), t)
}

/// One world pose row: frame, jaw ("upper" or "lower"), T_world_from_mesh.
#[derive(Clone, Copy, Debug)]
pub struct WorldPose<'a> {
    /// Synchronised frame.
    pub frame: i64,
    /// "upper" or "lower".
    pub jaw: &'a str,
    /// T_world_from_mesh.
    pub pose: Pose,
}

/// Pairs the upper and lower world poses of every frame and returns (frame, T) sorted by frame.
///
/// Fails naming the frame when a frame lacks one of the jaws or has one twice, and on unknown jaw names.
pub fn relative_from_world(rows: &[WorldPose<'_>]) -> Result<Vec<(i64, Pose)>> {
    let mut by_frame: BTreeMap<i64, (Option<Pose>, Option<Pose>)> = BTreeMap::new();
    for (i, r) in rows.iter().enumerate() {
        let e = by_frame.entry(r.frame).or_default();
        let slot = match r.jaw {
            "upper" => &mut e.0,
            "lower" => &mut e.1,
            other => bail!(
                "pose row {i} (frame {}): jaw `{other}` is neither `upper` nor `lower`",
                r.frame
            ),
        };
        if slot.is_some() {
            bail!(
                "frame {} has two `{}` poses; each frame needs exactly one upper and one lower",
                r.frame,
                r.jaw
            );
        }
        check_rotation(r.pose.rotation, &format!("frame {} jaw {}", r.frame, r.jaw))?;
        *slot = Some(r.pose);
    }
    if by_frame.is_empty() {
        bail!("the pose table is empty: no frames to model");
    }
    by_frame
        .into_iter()
        .map(|(f, (u, l))| match (u, l) {
            (Some(u), Some(l)) => Ok((f, relative_pose(&u, &l))),
            (None, _) => bail!("frame {f} has a lower pose but no upper pose"),
            (_, None) => bail!("frame {f} has an upper pose but no lower pose"),
        })
        .collect()
}

fn check_rotation(q: DQuat, what: &str) -> Result<()> {
    let v = [q.w, q.x, q.y, q.z];
    if v.iter().any(|c| !c.is_finite()) {
        bail!("{what}: the quaternion {v:?} is not finite");
    }
    let n = q.length();
    if (n - 1.0).abs() > QUAT_NORM_TOLERANCE {
        bail!(
            "{what}: the quaternion {v:?} has norm {n:.6}, so it is not a rotation (need a unit quaternion qw qx qy qz)"
        );
    }
    Ok(())
}

/// Relative poses given as rows (frame, [qw, qx, qy, qz], [tx, ty, tz]), as in a pose-only
/// actor's Parquet file. Rows are numbered from 1 in errors ("row 3"). Returns (frame, T) sorted
/// by frame; quaternions are normalised after the check.
pub fn relative_from_rows(
    frames: &[i64],
    quats: &[[f64; 4]],
    trans: &[[f64; 3]],
) -> Result<Vec<(i64, Pose)>> {
    if frames.is_empty() {
        bail!("the pose table has no rows");
    }
    let mut out = Vec::with_capacity(frames.len());
    let mut seen = std::collections::BTreeSet::new();
    for (i, ((&f, q), t)) in frames.iter().zip(quats).zip(trans).enumerate() {
        let what = format!("row {} (frame {f})", i + 1);
        if !seen.insert(f) {
            bail!("{what}: frame {f} appears twice");
        }
        if t.iter().any(|c| !c.is_finite()) {
            bail!("{what}: the translation {t:?} is not finite");
        }
        let q = DQuat::from_xyzw(q[1], q[2], q[3], q[0]);
        check_rotation(q, &what)?;
        out.push((f, Pose::new(q.normalize(), DVec3::from_array(*t))));
    }
    out.sort_by_key(|(f, _)| *f);
    Ok(out)
}

/// Parses a whitespace-separated text file of se(3) vectors, six numbers a line (ωx ωy ωz in
/// rad, then vx vy vz in mm). Blank lines and lines starting with `#` are skipped; frames are
/// numbered 0, 1, ... in file order over the kept lines.
///
/// Errors name the file (`what`), the line (from 1) and the problem: a wrong column count, a
/// value that is not a number, NaN/infinite values, or a rotation vector longer than π (not the
/// principal log of a rotation).
pub fn parse_se3_text(text: &str, what: &str) -> Result<Vec<Xi>> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line_no = i + 1;
        let s = line.trim();
        if s.is_empty() || s.starts_with('#') {
            continue;
        }
        let cols: Vec<&str> = s.split_whitespace().collect();
        if cols.len() != 6 {
            bail!(
                "{what} line {line_no}: {} columns, expected 6 (ωx ωy ωz in rad, then vx vy vz in mm)",
                cols.len()
            );
        }
        let mut xi = [0.0; 6];
        for (j, c) in cols.iter().enumerate() {
            let v: f64 = c.parse().map_err(|_| {
                anyhow::anyhow!(
                    "{what} line {line_no}, column {}: `{c}` is not a number",
                    j + 1
                )
            })?;
            if !v.is_finite() {
                bail!(
                    "{what} line {line_no}, column {}: {c} is not a finite number",
                    j + 1
                );
            }
            xi[j] = v;
        }
        let theta = (xi[0] * xi[0] + xi[1] * xi[1] + xi[2] * xi[2]).sqrt();
        if theta > std::f64::consts::PI + 1e-9 {
            bail!(
                "{what} line {line_no}: the rotation vector has angle {theta:.4} rad > π, so it is not the log of a rotation; \
                 the columns must be ωx ωy ωz (rad) then vx vy vz (mm)"
            );
        }
        out.push(xi);
    }
    if out.is_empty() {
        bail!("{what}: no pose lines (expected six numbers a line)");
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use jawkit_geometry::se3;

    fn pose(w: [f64; 3], t: [f64; 3]) -> Pose {
        Pose::new(se3::so3_exp(DVec3::from_array(w)), DVec3::from_array(t))
    }

    #[test]
    fn relative_pose_matches_composition() {
        let u = pose([0.1, -0.2, 0.3], [1.0, 2.0, 3.0]);
        let l = pose([-0.3, 0.1, 0.05], [-4.0, 0.5, 9.0]);
        let t = relative_pose(&u, &l);
        let want = u.inverse().compose(&l);
        let p = DVec3::new(3.0, -45.0, 7.0);
        assert!((t.transform_point(p) - want.transform_point(p)).length() < 1e-12);
        // Upper ∘ T places the lower mesh where the world says.
        assert!((u.compose(&t).transform_point(p) - l.transform_point(p)).length() < 1e-12);
    }

    #[test]
    fn relative_is_invariant_to_head_motion() {
        let u = pose([0.1, -0.2, 0.3], [1.0, 2.0, 3.0]);
        let l = pose([-0.3, 0.1, 0.05], [-4.0, 0.5, 9.0]);
        let head = pose([0.5, 0.4, -0.2], [10.0, -20.0, 5.0]);
        let a = relative_pose(&u, &l);
        let b = relative_pose(&head.compose(&u), &head.compose(&l));
        assert!(
            se3::log(&a)
                .iter()
                .zip(se3::log(&b))
                .all(|(x, y)| (x - y).abs() < 1e-12)
        );
    }

    #[test]
    fn world_rows_pair_and_report_missing_jaw() {
        let u = pose([0.0; 3], [0.0; 3]);
        let l = pose([0.2, 0.0, 0.0], [0.0, 1.0, 0.0]);
        let rows = [
            WorldPose {
                frame: 1,
                jaw: "lower",
                pose: l,
            },
            WorldPose {
                frame: 1,
                jaw: "upper",
                pose: u,
            },
            WorldPose {
                frame: 0,
                jaw: "upper",
                pose: u,
            },
            WorldPose {
                frame: 0,
                jaw: "lower",
                pose: u,
            },
        ];
        let r = relative_from_world(&rows).unwrap();
        assert_eq!(r.iter().map(|x| x.0).collect::<Vec<_>>(), vec![0, 1]);
        assert!((r[1].1.translation - DVec3::new(0.0, 1.0, 0.0)).length() < 1e-15);
        let e = relative_from_world(&rows[..3]).unwrap_err().to_string();
        assert!(e.contains("frame 0") && e.contains("no lower"), "{e}");
    }

    #[test]
    fn text_parses_and_names_bad_lines() {
        let ok = "# comment\n0.1 0 0 1 2 3\n\n-0.2 0.01 0 0 0 -1\n";
        let v = parse_se3_text(ok, "JawPose.txt").unwrap();
        assert_eq!(v.len(), 2);
        assert_eq!(v[1], [-0.2, 0.01, 0.0, 0.0, 0.0, -1.0]);
        let e = parse_se3_text("0 0 0 0 0 0\n1 2 3 4 5\n", "f.txt")
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 2") && e.contains("5 columns"), "{e}");
        let e = parse_se3_text("0 0 0 0 0 0\n0 0 NaN 0 0 0\n", "f.txt")
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 2") && e.contains("column 3"), "{e}");
        let e = parse_se3_text("0 0 x 0 0 0\n", "f.txt")
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 1") && e.contains("not a number"), "{e}");
        let e = parse_se3_text("4 0 0 0 0 0\n", "f.txt")
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 1") && e.contains("π"), "{e}");
    }

    #[test]
    fn rows_reject_non_rotations_by_row() {
        let q = [[1.0, 0.0, 0.0, 0.0], [0.5, 0.5, 0.0, 0.0]];
        let t = [[0.0; 3], [1.0, 2.0, 3.0]];
        let e = relative_from_rows(&[0, 1], &q, &t).unwrap_err().to_string();
        assert!(e.contains("row 2") && e.contains("not a rotation"), "{e}");
        let t2 = [[0.0; 3], [f64::NAN, 0.0, 0.0]];
        let e = relative_from_rows(&[0, 1], &[q[0], q[0]], &t2)
            .unwrap_err()
            .to_string();
        assert!(e.contains("row 2") && e.contains("not finite"), "{e}");
        let r = relative_from_rows(&[5, 2], &[q[0], q[0]], &[t[0], t[1]]).unwrap();
        assert_eq!(r[0].0, 2);
    }
}
