//! Readers of two capture-side tables that the tracking stage and `jawkit bench tracking`
//! read: `calibration.cameras` (one row per camera: `camera`, `width`, `height`, `fx fy cx cy`,
//! `k1 k2 p1 p2 k3`, the extrinsic rotation `r00..r22` and translation `tx ty tz`, world to
//! camera, OpenCV) and `synchronisation.offsets` (`camera`, integer `offset`: synchronised
//! frame k is that camera's frame k + offset). Their writers are the calibration and
//! synchronisation stages, which keep out of jawkit-tables so that their keys do not follow
//! the model crates (README, "What a key tracks").

use std::collections::BTreeMap;

use anyhow::{Result, anyhow};
use glam::DVec3;
use jawkit_geometry::{Camera, Pose};
use jawkit_table::{Batch, col_f64, col_i64, col_str, col_u32};

/// The calibrated cameras of a `calibration.cameras` table, in its row order, with their names.
pub fn read_cameras(t: &Batch) -> Result<Vec<(String, Camera)>> {
    let names = col_str(t, "camera")?;
    let f = |n: &str| col_f64(t, n);
    let (fx, fy, cx, cy) = (f("fx")?, f("fy")?, f("cx")?, f("cy")?);
    let dist: Vec<Vec<f64>> = ["k1", "k2", "p1", "p2", "k3"]
        .iter()
        .map(|n| f(n))
        .collect::<Result<_>>()?;
    let r: Vec<Vec<f64>> = (0..9)
        .map(|k| f(&format!("r{}{}", k / 3, k % 3)))
        .collect::<Result<_>>()?;
    let tr: Vec<Vec<f64>> = ["tx", "ty", "tz"]
        .iter()
        .map(|n| f(n))
        .collect::<Result<_>>()?;
    let (w, h) = (col_u32(t, "width")?, col_u32(t, "height")?);
    Ok((0..names.len())
        .map(|i| {
            let rows: [[f64; 3]; 3] =
                std::array::from_fn(|a| std::array::from_fn(|b| r[a * 3 + b][i]));
            let extrinsic = Pose::from_rotation_matrix(
                jawkit_capture::mat3_from_rows(&rows),
                DVec3::new(tr[0][i], tr[1][i], tr[2][i]),
            );
            let camera = Camera {
                width: w[i],
                height: h[i],
                fx: fx[i],
                fy: fy[i],
                cx: cx[i],
                cy: cy[i],
                dist: std::array::from_fn(|k| dist[k][i]),
                extrinsic,
            };
            (names[i].clone(), camera)
        })
        .collect())
}

/// Each camera's integer offset of a `synchronisation.offsets` table, by camera name.
pub fn read_offsets(t: &Batch) -> Result<BTreeMap<String, i64>> {
    let names = col_str(t, "camera")?;
    let offsets = col_i64(t, "offset")?;
    Ok(names.into_iter().zip(offsets).collect())
}

/// Each camera's sub-frame offset of a `synchronisation.offsets` table (frames, in
/// [-0.5, 0.5); the continuous offset is `offset + subframe`, so camera c's frame of
/// synchronised frame k is exposed at k − subframe of the reference camera's clock), by
/// camera name.
pub fn read_subframes(t: &Batch) -> Result<BTreeMap<String, f64>> {
    let names = col_str(t, "camera")?;
    let subframes = col_f64(t, "subframe")?;
    Ok(names.into_iter().zip(subframes).collect())
}

/// The offsets (or sub-frame offsets) of `cameras`, in their order; a camera missing from the
/// table is an error naming it.
pub fn offsets_in_order<T: Copy>(
    offsets: &BTreeMap<String, T>,
    cameras: &[&str],
) -> Result<Vec<T>> {
    cameras
        .iter()
        .map(|c| {
            offsets
                .get(*c)
                .copied()
                .ok_or_else(|| anyhow!("synchronisation.offsets has no camera `{c}`"))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use jawkit_table::TableBuilder;

    #[test]
    fn cameras_and_offsets_read_back_by_name() {
        let mut b = TableBuilder::new()
            .str("camera", &["cam0"])
            .u32("width", vec![640])
            .u32("height", vec![360]);
        let values = [
            ("fx", 500.0),
            ("fy", 501.0),
            ("cx", 320.0),
            ("cy", 180.0),
            ("k1", 0.1),
            ("k2", 0.0),
            ("p1", 0.0),
            ("p2", 0.0),
            ("k3", 0.0),
            ("tx", 1.0),
            ("ty", 2.0),
            ("tz", 300.0),
        ];
        for (n, v) in values {
            b = b.f64(n, vec![v]);
        }
        for k in 0..9 {
            let v = if k / 3 == k % 3 { 1.0 } else { 0.0 };
            b = b.f64(&format!("r{}{}", k / 3, k % 3), vec![v]);
        }
        let cams = read_cameras(&b.build().unwrap()).unwrap();
        assert_eq!(cams.len(), 1);
        let (name, c) = &cams[0];
        assert_eq!(
            (name.as_str(), c.width, c.height, c.fy),
            ("cam0", 640, 360, 501.0)
        );
        assert_eq!(c.dist[0], 0.1);
        assert!((c.extrinsic.translation - DVec3::new(1.0, 2.0, 300.0)).length() < 1e-12);
        let t = TableBuilder::new()
            .str("camera", &["cam1", "cam0"])
            .i64("offset", vec![3, -2])
            .f64("subframe", vec![0.25, 0.0])
            .build()
            .unwrap();
        let o = read_offsets(&t).unwrap();
        assert_eq!(
            offsets_in_order(&read_subframes(&t).unwrap(), &["cam1", "cam0"]).unwrap(),
            vec![0.25, 0.0]
        );
        assert_eq!(
            offsets_in_order(&o, &["cam0", "cam1"]).unwrap(),
            vec![-2, 3]
        );
        let e = offsets_in_order(&o, &["cam2"]).unwrap_err().to_string();
        assert!(e.contains("cam2"), "{e}");
    }
}
