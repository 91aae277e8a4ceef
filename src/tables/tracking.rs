//! `tracking.poses` (written by `tracking`, one table per frame as the stage's item results
//! too): one row per synchronised frame and jaw, `frame`, `jaw`, `qw qx qy qz tx ty tz` of
//! `T_world_from_mesh` (the layout of `truth/poses.parquet`, so [`crate::relative::read_world`]
//! reads it unchanged), then `energy` (the paper's E = E_SP + λ·E_BND), `area_error_pct`
//! (E_SP over the mask pixels, %), `iterations`, `flag` (`ok`, `reinitialised`, `lost`,
//! `skipped`, `hidden`), `cameras` (the cameras whose masks took part, comma-joined) and
//! `mask_px` (the jaw's mask pixels over those cameras).
//! An item result has more columns, left out of the poses ([`write_item`]): `wall_ms`, and
//! the seed the frame hands on to the next one's start (the tracker's first-pass fit,
//! [`ItemSeed`]): `seed_qw seed_qx seed_qy seed_qz seed_tx seed_ty seed_tz` and
//! `seed_area_error_pct`, `seed_energy`.
//!
//! `tracking.frames`: one row per item of the latest run, `frame`, `pass` (`forward`, one item
//! per frame; `backward`, one per frame of the backward repair's stretches), `wall_ms` (the
//! wall time of its tracking, ms, measured when it was tracked, in this run or an earlier one),
//! `retracked` (whether it was tracked in this run) and `reason` (why, from the engine's item
//! parts: which mask, start pose, table or parameter changed; empty when it was cached).

use anyhow::{Result, anyhow};
use glam::{DQuat, DVec3};
use jawkit_capture::types::Jaw;
use jawkit_geometry::Pose;
use jawkit_table::{Batch, TableBuilder, col_bool, col_f64, col_i64, col_str};

/// One row: one jaw in one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct PoseRow {
    /// Synchronised frame index.
    pub frame: i64,
    /// Which arch.
    pub jaw: Jaw,
    /// `T_world_from_mesh`.
    pub pose: Pose,
    /// The paper energy over the cameras used (NaN when the frame was skipped).
    pub energy: f64,
    /// E_SP over the mask pixels, % (NaN when skipped).
    pub area_error_pct: f64,
    /// Outer iterations of the optimiser.
    pub iterations: i64,
    /// How the pose came about (`jawkit_track::Flag::as_str`).
    pub flag: String,
    /// The cameras whose masks took part, in camera order.
    pub cameras: Vec<String>,
    /// The jaw's mask pixels over those cameras.
    pub mask_px: i64,
    /// How firmly the masks fix the pose: the fit's weakest curvature
    /// (`jawkit_track::fast::weakest_curvature`, squared pixels per mm² of model motion); NaN
    /// where there is none (not fitted, paper mode, or a table written without the column).
    pub curvature: f64,
}

/// Whether a `flag` names a pose fitted to the masks (`ok`, `reinitialised`), not one filled
/// between fitted frames (`hidden`, `lost`, `skipped`): `jawkit_track::Flag::is_tracked`, for
/// readers that do not link the tracker (a test of the `tracking` stage keeps the two equal).
pub fn is_fitted_flag(flag: &str) -> bool {
    matches!(flag, "ok" | "reinitialised")
}

/// Writes the rows in the order given.
pub fn write(rows: &[PoseRow]) -> Result<Batch> {
    builder(rows).build()
}

/// The columns of [`write`].
fn builder(rows: &[PoseRow]) -> TableBuilder {
    let col = |f: &dyn Fn(&PoseRow) -> f64| rows.iter().map(f).collect::<Vec<f64>>();
    let jaws: Vec<&str> = rows.iter().map(|r| r.jaw.as_str()).collect();
    let cameras: Vec<String> = rows.iter().map(|r| r.cameras.join(",")).collect();
    let flags: Vec<&str> = rows.iter().map(|r| r.flag.as_str()).collect();
    let poses: Vec<Pose> = rows.iter().map(|r| r.pose).collect();
    let b = TableBuilder::new()
        .i64("frame", rows.iter().map(|r| r.frame).collect())
        .str("jaw", &jaws);
    pose_columns(b, "", &poses)
        .f64("energy", col(&|r| r.energy))
        .f64("area_error_pct", col(&|r| r.area_error_pct))
        .i64("iterations", rows.iter().map(|r| r.iterations).collect())
        .str("flag", &flags)
        .str("cameras", &cameras)
        .i64("mask_px", rows.iter().map(|r| r.mask_px).collect())
        .f64("curvature", col(&|r| r.curvature))
        .meta(
            "pose",
            "T_world_from_mesh per synchronised frame and jaw; t in mm; energy = E_SP + lambda E_BND (px); area_error_pct = E_SP / mask px",
        )
}

/// What an item's row hands on to the next frame's start: the first-pass fit of the jaw (the
/// row's pose is the refined one) and its area error (%).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ItemSeed {
    /// The first pass' `T_world_from_mesh`.
    pub pose: Pose,
    /// Its E_SP over the mask pixels, % (NaN where not evaluated).
    pub area_error_pct: f64,
    /// Its paper energy (NaN where not evaluated).
    pub energy: f64,
}

/// An item's result: the rows of one frame, each row's seed and the wall time of its tracking
/// (ms).
pub fn write_item(rows: &[PoseRow], seeds: &[ItemSeed], wall_ms: f64) -> Result<Batch> {
    if seeds.len() != rows.len() {
        return Err(anyhow!(
            "tracking item: {} rows but {} seeds",
            rows.len(),
            seeds.len()
        ));
    }
    let poses: Vec<Pose> = seeds.iter().map(|s| s.pose).collect();
    let b = builder(rows).f64("wall_ms", vec![wall_ms; rows.len()]);
    pose_columns(b, "seed_", &poses)
        .f64(
            "seed_area_error_pct",
            seeds.iter().map(|s| s.area_error_pct).collect(),
        )
        .f64("seed_energy", seeds.iter().map(|s| s.energy).collect())
        .build()
}

/// Adds the columns `{prefix}qw … {prefix}tz` of `poses`.
fn pose_columns(b: TableBuilder, prefix: &str, poses: &[Pose]) -> TableBuilder {
    let col = |f: &dyn Fn(&Pose) -> f64| poses.iter().map(f).collect::<Vec<f64>>();
    let name = |n: &str| format!("{prefix}{n}");
    b.f64(&name("qw"), col(&|p| p.rotation.w))
        .f64(&name("qx"), col(&|p| p.rotation.x))
        .f64(&name("qy"), col(&|p| p.rotation.y))
        .f64(&name("qz"), col(&|p| p.rotation.z))
        .f64(&name("tx"), col(&|p| p.translation.x))
        .f64(&name("ty"), col(&|p| p.translation.y))
        .f64(&name("tz"), col(&|p| p.translation.z))
}

/// Reads the columns `{prefix}qw … {prefix}tz` as poses.
fn read_pose_columns(t: &Batch, prefix: &str) -> Result<Vec<Pose>> {
    let c = |n: &str| col_f64(t, &format!("{prefix}{n}"));
    let (qw, qx, qy, qz) = (c("qw")?, c("qx")?, c("qy")?, c("qz")?);
    let (tx, ty, tz) = (c("tx")?, c("ty")?, c("tz")?);
    Ok((0..qw.len())
        .map(|i| {
            Pose::new(
                DQuat::from_xyzw(qx[i], qy[i], qz[i], qw[i]),
                DVec3::new(tx[i], ty[i], tz[i]),
            )
        })
        .collect())
}

/// The seeds of an item's result ([`write_item`]), one per row.
pub fn item_seeds(t: &Batch) -> Result<Vec<ItemSeed>> {
    let poses = read_pose_columns(t, "seed_")?;
    let area = col_f64(t, "seed_area_error_pct")?;
    let energy = col_f64(t, "seed_energy")?;
    Ok(poses
        .into_iter()
        .zip(area.into_iter().zip(energy))
        .map(|(pose, (area_error_pct, energy))| ItemSeed {
            pose,
            area_error_pct,
            energy,
        })
        .collect())
}

/// The wall time (ms) of an item's result; NaN where it has none.
pub fn item_wall_ms(t: &Batch) -> f64 {
    col_f64(t, "wall_ms")
        .ok()
        .and_then(|v| v.first().copied())
        .unwrap_or(f64::NAN)
}

/// Frame numbers as compact ranges: `3-5, 9, 12-13`.
pub fn compact_ranges(frames: &[i64]) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut i = 0;
    while i < frames.len() {
        let mut j = i;
        while j + 1 < frames.len() && frames[j + 1] == frames[j] + 1 {
            j += 1;
        }
        parts.push(if i == j {
            frames[i].to_string()
        } else {
            format!("{}-{}", frames[i], frames[j])
        });
        i = j + 1;
    }
    parts.join(", ")
}

/// One row of `tracking.frames`.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameRow {
    /// Synchronised frame index.
    pub frame: i64,
    /// Which pass tracked it: `forward` (every frame, in order) or `backward` (the repair of a
    /// stretch where the forward chain lost a jaw, from the frames after it).
    pub pass: String,
    /// Wall time of its tracking, ms (NaN where unknown).
    pub wall_ms: f64,
    /// Whether it was tracked in this run (false: its result was cached).
    pub retracked: bool,
    /// Why it was tracked; empty when cached.
    pub reason: String,
}

/// `tracking.frames`' `pass` of an item of the forward chain (one per frame).
pub const PASS_FORWARD: &str = "forward";

/// `tracking.frames`' `pass` of an item of the backward repair.
pub const PASS_BACKWARD: &str = "backward";

/// Writes `tracking.frames`.
pub fn write_frames(rows: &[FrameRow]) -> Result<Batch> {
    let reasons: Vec<&str> = rows.iter().map(|r| r.reason.as_str()).collect();
    let passes: Vec<&str> = rows.iter().map(|r| r.pass.as_str()).collect();
    TableBuilder::new()
        .i64("frame", rows.iter().map(|r| r.frame).collect())
        .str("pass", &passes)
        .f64("wall_ms", rows.iter().map(|r| r.wall_ms).collect())
        .bool("retracked", rows.iter().map(|r| r.retracked).collect())
        .str("reason", &reasons)
        .build()
}

/// Reads `tracking.frames`.
pub fn read_frames(t: &Batch) -> Result<Vec<FrameRow>> {
    let (frame, ms) = (col_i64(t, "frame")?, col_f64(t, "wall_ms")?);
    let (re, reason) = (col_bool(t, "retracked")?, col_str(t, "reason")?);
    let pass = col_str(t, "pass")?;
    Ok((0..frame.len())
        .map(|i| FrameRow {
            frame: frame[i],
            pass: pass[i].clone(),
            wall_ms: ms[i],
            retracked: re[i],
            reason: reason[i].clone(),
        })
        .collect())
}

/// Reads the rows; an unknown jaw name is an error naming the row.
pub fn read(t: &Batch) -> Result<Vec<PoseRow>> {
    let c = |n: &str| col_f64(t, n);
    let poses = read_pose_columns(t, "")?;
    let (energy, area) = (c("energy")?, c("area_error_pct")?);
    let (frame, iterations) = (col_i64(t, "frame")?, col_i64(t, "iterations")?);
    let mask_px = col_i64(t, "mask_px")?;
    // Tables written before the column (or by other tools) read as "not known".
    let curvature = match t.column_by_name("curvature") {
        Some(_) => col_f64(t, "curvature")?,
        None => vec![f64::NAN; frame.len()],
    };
    let (jaw, flag, cameras) = (
        col_str(t, "jaw")?,
        col_str(t, "flag")?,
        col_str(t, "cameras")?,
    );
    (0..frame.len())
        .map(|i| {
            Ok(PoseRow {
                frame: frame[i],
                jaw: Jaw::parse(&jaw[i]).ok_or_else(|| {
                    anyhow!(
                        "tracking.poses row {i} (frame {}): jaw {:?} is neither upper nor lower",
                        frame[i],
                        jaw[i]
                    )
                })?,
                pose: poses[i],
                energy: energy[i],
                area_error_pct: area[i],
                iterations: iterations[i],
                flag: flag[i].clone(),
                cameras: if cameras[i].is_empty() {
                    Vec::new()
                } else {
                    cameras[i].split(',').map(str::to_string).collect()
                },
                mask_px: mask_px[i],
                curvature: curvature[i],
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_listed_as_ranges() {
        assert_eq!(compact_ranges(&[3, 4, 5, 9, 12, 13]), "3-5, 9, 12-13");
        assert_eq!(compact_ranges(&[7]), "7");
        assert_eq!(compact_ranges(&[]), "");
    }

    #[test]
    fn round_trips_exactly_and_reads_as_world_poses() {
        let p = Pose::new(DQuat::from_rotation_y(0.3), DVec3::new(1.0, 2.0, -3.0));
        let rows = vec![
            PoseRow {
                frame: 4,
                jaw: Jaw::Upper,
                pose: Pose::IDENTITY,
                energy: 12.5,
                area_error_pct: 0.7,
                iterations: 3,
                flag: "ok".into(),
                cameras: vec!["cam0".into(), "cam1".into()],
                mask_px: 812,
                curvature: 123.5,
            },
            PoseRow {
                frame: 4,
                jaw: Jaw::Lower,
                pose: p,
                energy: f64::NAN,
                area_error_pct: f64::NAN,
                iterations: 0,
                flag: "skipped".into(),
                cameras: vec![],
                mask_px: 0,
                curvature: f64::NAN,
            },
        ];
        let t = write(&rows).unwrap();
        let back = read(&t).unwrap();
        assert_eq!(back[0], rows[0]);
        assert_eq!(back[1].pose, p);
        assert!(back[1].energy.is_nan() && back[1].cameras.is_empty());
        let seeds = [
            ItemSeed {
                pose: Pose::new(DQuat::from_rotation_y(0.1), DVec3::new(4.0, 5.0, 6.0)),
                area_error_pct: 0.5,
                energy: 120.0,
            },
            ItemSeed {
                pose: p,
                area_error_pct: f64::NAN,
                energy: f64::NAN,
            },
        ];
        let item = write_item(&rows, &seeds, 12.5).unwrap();
        assert_eq!(read(&item).unwrap()[0], rows[0]);
        assert_eq!(item_wall_ms(&item), 12.5);
        assert!(item_wall_ms(&t).is_nan());
        let back = item_seeds(&item).unwrap();
        assert_eq!(back[0], seeds[0]);
        assert_eq!(back[1].pose, p);
        assert!(back[1].area_error_pct.is_nan());
        assert!(item_seeds(&t).is_err(), "a poses table has no seeds");
        assert!(write_item(&rows, &seeds[..1], 1.0).is_err());
        let frames = vec![FrameRow {
            frame: 4,
            pass: "backward".into(),
            wall_ms: 3.0,
            retracked: true,
            reason: "`mask cam0/lower` changed".into(),
        }];
        assert_eq!(
            read_frames(&write_frames(&frames).unwrap()).unwrap(),
            frames
        );
        let rel = crate::relative::read_world(&t).unwrap();
        assert_eq!(rel.len(), 1);
        assert!((rel[0].1.translation - p.translation).length() < 1e-12);
    }

    #[test]
    fn a_table_without_the_curvature_column_reads_it_as_unknown() {
        let row = PoseRow {
            frame: 1,
            jaw: Jaw::Upper,
            pose: Pose::IDENTITY,
            energy: 1.0,
            area_error_pct: 1.0,
            iterations: 1,
            flag: "ok".into(),
            cameras: vec!["cam0".into()],
            mask_px: 10,
            curvature: 5.0,
        };
        let full = write(std::slice::from_ref(&row)).unwrap();
        let i = full.schema().index_of("curvature").unwrap();
        let mut without = full.clone();
        without.remove_column(i);
        let back = read(&without).unwrap();
        assert!(back[0].curvature.is_nan());
        assert_eq!(back[0].mask_px, row.mask_px);
    }
}
