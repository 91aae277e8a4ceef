//! Tracking overlays: for one synchronised frame, per camera, the video frame in grey with the
//! outlines of both masks and the fitted upper and lower models' silhouettes (projected through
//! the calibrated cameras at the tracked poses, filled by the tracker's coverage rule), cropped
//! to the teeth. The report stage draws them for a few frames ([`pick_frames`]) and
//! `jawkit show tracking --frame N --out DIR` for any frame; both build a [`Scene`] from the
//! same tables (`calibration.cameras`, `synchronisation.offsets`, `capture.meshes`,
//! `capture.video_files`, `capture.mask_files`, `tracking.poses`) and the capture folder.
//!
//! Synchronised frame k of camera c is that camera's frame k + offset\[c\] (as in tracking).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result, bail};
use jawkit_capture::types::Jaw;
use jawkit_geometry::{Camera, Mesh, Pose};
use jawkit_render::overlay::{Coverage, Paint, compose, grey_to_rgb};
use jawkit_render::project_mesh;
use jawkit_render::shade::Image;
use jawkit_report::Figure;
use jawkit_report::palette;
use jawkit_report::picture::{Key, KeyMark, Panel, Picture, render_picture};
use jawkit_table::{Batch, col_i64, col_str};
use jawkit_tables::tracking::PoseRow;
use jawkit_tables::{cameras, meshes};

/// Pixels of frame kept around the teeth in a crop.
const PAD: u32 = 16;
/// Crops narrower than this are enlarged by a whole factor (pixels stay square).
const MIN_WIDTH: u32 = 240;

/// The tracked poses of one frame: per jaw (upper, lower) the pose and the area error (%).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tracked {
    /// `T_world_from_mesh` of the upper and lower teeth.
    pub poses: [Pose; 2],
    /// Area error per jaw, %.
    pub area_error_pct: [f64; 2],
}

/// Everything an overlay of any frame needs.
pub struct Scene {
    /// The capture folder the file paths are relative to.
    pub root: PathBuf,
    /// The calibrated cameras, in the calibration's order.
    pub cameras: Vec<(String, Camera)>,
    /// Per camera: synchronised frame k is camera frame k + offset.
    pub offsets: Vec<i64>,
    /// The upper and lower teeth meshes.
    pub jaws: [Mesh; 2],
    /// (camera, camera frame) → video file.
    pub video: BTreeMap<(usize, i64), String>,
    /// (camera, jaw, camera frame) → mask file.
    pub masks: BTreeMap<(usize, usize, i64), String>,
    /// Synchronised frame → tracked poses.
    pub tracked: BTreeMap<i64, Tracked>,
}

/// The tables a [`Scene`] is built from.
pub struct SceneTables<'a> {
    /// `calibration.cameras`.
    pub cameras: &'a Batch,
    /// `synchronisation.offsets`.
    pub offsets: &'a Batch,
    /// `capture.meshes`.
    pub meshes: &'a Batch,
    /// `capture.video_files`.
    pub video_files: &'a Batch,
    /// `capture.mask_files`.
    pub mask_files: &'a Batch,
}

fn camera_index(cams: &[(String, Camera)], name: &str, file: &str) -> Result<usize> {
    cams.iter()
        .position(|(n, _)| n == name)
        .with_context(|| format!("{file}: camera `{name}` is not calibrated"))
}

/// (camera, frame) → path of the `capture.video_files` rows.
fn read_video(t: &Batch, cams: &[(String, Camera)]) -> Result<BTreeMap<(usize, i64), String>> {
    let (cam, frame, path) = (
        col_str(t, "camera")?,
        col_i64(t, "frame")?,
        col_str(t, "path")?,
    );
    let mut out = BTreeMap::new();
    for i in 0..cam.len() {
        out.insert(
            (camera_index(cams, &cam[i], &path[i])?, frame[i]),
            path[i].clone(),
        );
    }
    Ok(out)
}

/// (camera, jaw, frame) → path of the `capture.mask_files` rows.
fn read_masks(
    t: &Batch,
    cams: &[(String, Camera)],
) -> Result<BTreeMap<(usize, usize, i64), String>> {
    let (cam, jaw, frame) = (
        col_str(t, "camera")?,
        col_str(t, "jaw")?,
        col_i64(t, "frame")?,
    );
    let path = col_str(t, "path")?;
    let mut out = BTreeMap::new();
    for i in 0..cam.len() {
        let j = match Jaw::parse(&jaw[i]) {
            Some(Jaw::Upper) => 0,
            Some(Jaw::Lower) => 1,
            None => bail!("{}: jaw {:?} is neither upper nor lower", path[i], jaw[i]),
        };
        out.insert(
            (camera_index(cams, &cam[i], &path[i])?, j, frame[i]),
            path[i].clone(),
        );
    }
    Ok(out)
}

/// The `tracking.poses` rows by frame.
pub fn tracked_by_frame(rows: &[PoseRow]) -> BTreeMap<i64, Tracked> {
    let mut out: BTreeMap<i64, Tracked> = BTreeMap::new();
    for r in rows {
        let e = out.entry(r.frame).or_insert(Tracked {
            poses: [Pose::IDENTITY; 2],
            area_error_pct: [f64::NAN; 2],
        });
        let j = usize::from(r.jaw == Jaw::Lower);
        e.poses[j] = r.pose;
        e.area_error_pct[j] = r.area_error_pct;
    }
    out
}

impl Scene {
    /// Reads the tables; `root` is the capture folder.
    pub fn read(root: &Path, t: &SceneTables<'_>, poses: &[PoseRow]) -> Result<Scene> {
        let cams = cameras::read_cameras(t.cameras)?;
        let names: Vec<&str> = cams.iter().map(|(n, _)| n.as_str()).collect();
        let offsets = cameras::offsets_in_order(&cameras::read_offsets(t.offsets)?, &names)?;
        Ok(Scene {
            root: root.to_path_buf(),
            offsets,
            jaws: [
                meshes::read(t.meshes, "upper")?,
                meshes::read(t.meshes, "lower")?,
            ],
            video: read_video(t.video_files, &cams)?,
            masks: read_masks(t.mask_files, &cams)?,
            tracked: tracked_by_frame(poses),
            cameras: cams,
        })
    }

    /// The overlay of synchronised frame `k`: one panel per camera that has a video frame
    /// there. Errors name the frame and what is missing.
    pub fn overlay(&self, k: i64) -> Result<Figure> {
        let Some(t) = self.tracked.get(&k) else {
            let range = match (self.tracked.keys().next(), self.tracked.keys().next_back()) {
                (Some(a), Some(b)) => format!("{a} to {b}"),
                _ => "none".into(),
            };
            bail!("frame {k} was not tracked (tracked frames: {range}); pick one of those");
        };
        let mut views = Vec::new();
        for c in 0..self.cameras.len() {
            if let Some(v) = self.camera_view(c, k, t)? {
                views.push(v);
            }
        }
        if views.is_empty() {
            bail!(
                "frame {k}: no camera has a video frame there (synchronised frame {k} is camera frame {k} + its offset)"
            );
        }
        let panels = crop_panels(views);
        render_picture(&Picture {
            name: frame_name(k),
            title: format!(
                "Tracked frame {k}: area error upper {:.2} %, lower {:.2} %",
                t.area_error_pct[0], t.area_error_pct[1]
            ),
            columns: panels.len().min(3),
            panels,
            legend: legend(),
        })
    }

    /// One camera's full-size overlay and the box around its teeth; None without video.
    fn camera_view(&self, c: usize, k: i64, t: &Tracked) -> Result<Option<CameraView>> {
        let (name, cam) = &self.cameras[c];
        let f = k + self.offsets[c];
        let Some(video) = self.video.get(&(c, f)) else {
            return Ok(None);
        };
        let p = self.root.join(video);
        let camera_frame = u32::try_from(f).with_context(|| format!("{video}: frame {f}"))?;
        let grey = jawkit_capture::video_file::load_frame_gray8(&p, camera_frame)
            .with_context(|| format!("synchronised frame {k}, camera {name}"))?;
        if grey.dimensions() != (cam.width, cam.height) {
            bail!(
                "{}: the frame is {}x{} but camera {name} is calibrated at {}x{}",
                p.display(),
                grey.width(),
                grey.height(),
                cam.width,
                cam.height
            );
        }
        let mut img = grey_to_rgb(grey.as_raw(), cam.width, cam.height, 0.35);
        let masks = [0, 1].map(|j| self.mask(c, j, f, k));
        let sil = [0, 1].map(|j| {
            Coverage::of_mesh(
                &project_mesh(&self.jaws[j], &t.poses[j], cam),
                cam.width,
                cam.height,
            )
        });
        let mut paints = Vec::new();
        for (j, col) in [(0, palette::UPPER), (1, palette::LOWER)] {
            paints.push(Paint {
                coverage: &sil[j],
                fill: Some((palette::rgb(col), 0.35)),
                outline: Some(palette::rgb(col)),
            });
        }
        for m in masks.iter().flatten() {
            let m = m.as_ref().map_err(|e| anyhow::anyhow!("{e:#}"))?;
            paints.push(Paint {
                coverage: m,
                fill: None,
                outline: Some(palette::rgb(palette::MASK)),
            });
        }
        compose(&mut img, &paints);
        let covers: Vec<&Coverage> = sil
            .iter()
            .chain(masks.iter().flatten().filter_map(|m| m.as_ref().ok()))
            .collect();
        Ok(Some(CameraView {
            name: name.clone(),
            frame: f,
            bbox: bounding_box(&covers),
            img,
        }))
    }

    /// The mask of camera `c`, jaw `j`, camera frame `f`, if segmented.
    fn mask(&self, c: usize, j: usize, f: i64, k: i64) -> Option<Result<Coverage>> {
        let rel = self.masks.get(&(c, j, f))?;
        let p = self.root.join(rel);
        Some(
            jawkit_capture::images::load_mask(&p)
                .with_context(|| {
                    format!(
                        "synchronised frame {k}, camera {}: the mask {rel}",
                        self.cameras[c].0
                    )
                })
                .map(|m| {
                    Coverage::of_mask(&jawkit_render::Mask {
                        width: m.width,
                        height: m.height,
                        data: m.to_bytes(),
                    })
                }),
        )
    }
}

/// The file stem of frame k's overlay.
pub fn frame_name(k: i64) -> String {
    format!("tracking_frame_{k:06}")
}

fn legend() -> Vec<Key> {
    vec![
        Key {
            label: "mask outline (both jaws)".into(),
            color: palette::rgb(palette::MASK),
            mark: KeyMark::Line,
        },
        Key {
            label: "upper model silhouette".into(),
            color: palette::rgb(palette::UPPER),
            mark: KeyMark::Swatch,
        },
        Key {
            label: "lower model silhouette".into(),
            color: palette::rgb(palette::LOWER),
            mark: KeyMark::Swatch,
        },
    ]
}

/// One camera's overlay before cropping.
struct CameraView {
    name: String,
    frame: i64,
    /// (x0, y0, x1, y1), inclusive, of what is drawn; None if nothing.
    bbox: Option<(u32, u32, u32, u32)>,
    img: Image,
}

/// The inclusive bounding box of every covered pixel.
fn bounding_box(covers: &[&Coverage]) -> Option<(u32, u32, u32, u32)> {
    let mut b: Option<(u32, u32, u32, u32)> = None;
    for c in covers {
        for (i, _) in c.covered.iter().enumerate().filter(|(_, v)| **v) {
            let (x, y) = ((i % c.width as usize) as u32, (i / c.width as usize) as u32);
            let o = b.get_or_insert((x, y, x, y));
            *o = (o.0.min(x), o.1.min(y), o.2.max(x), o.3.max(y));
        }
    }
    b
}

/// The crop of every view: one size for all (the largest box, padded), centred on each view's
/// box and kept inside its image, enlarged by a whole factor when narrow.
fn crop_panels(views: Vec<CameraView>) -> Vec<Panel> {
    let size = |v: &CameraView| match v.bbox {
        Some((x0, y0, x1, y1)) => (x1 - x0 + 1 + 2 * PAD, y1 - y0 + 1 + 2 * PAD),
        None => (v.img.width, v.img.height),
    };
    let w = views
        .iter()
        .map(|v| size(v).0.min(v.img.width))
        .max()
        .unwrap_or(1);
    let h = views
        .iter()
        .map(|v| size(v).1.min(v.img.height))
        .max()
        .unwrap_or(1);
    let scale = (MIN_WIDTH / w.max(1)).max(1);
    views
        .into_iter()
        .map(|v| {
            let (cx, cy) = v.bbox.map_or((v.img.width / 2, v.img.height / 2), |b| {
                ((b.0 + b.2) / 2, (b.1 + b.3) / 2)
            });
            let x0 = cx.saturating_sub(w / 2).min(v.img.width.saturating_sub(w));
            let y0 = cy.saturating_sub(h / 2).min(v.img.height.saturating_sub(h));
            let rgb = crop(
                &v.img,
                (x0, y0),
                (w.min(v.img.width), h.min(v.img.height)),
                scale,
            );
            Panel {
                width: w.min(v.img.width) * scale,
                height: h.min(v.img.height) * scale,
                rgb,
                title: format!("{} (its frame {})", v.name, v.frame),
                overlays: Vec::new(),
            }
        })
        .collect()
}

/// The `(w, h)` region at `(x0, y0)` of `img`, each pixel repeated `scale` times each way.
fn crop(img: &Image, (x0, y0): (u32, u32), (w, h): (u32, u32), scale: u32) -> Vec<u8> {
    let mut out = Vec::with_capacity((3 * w * h * scale * scale) as usize);
    for y in 0..h * scale {
        for x in 0..w * scale {
            out.extend_from_slice(&img.get(x0 + x / scale, y0 + y / scale));
        }
    }
    out
}

/// The frames to overlay: the worst and the best by the mean area error of both jaws, and `even`
/// evenly spaced ones, each once, in frame order, with why it was picked.
pub fn pick_frames(tracked: &BTreeMap<i64, Tracked>, even: usize) -> Vec<(i64, String)> {
    let score = |t: &Tracked| (t.area_error_pct[0] + t.area_error_pct[1]) / 2.0;
    let scored: Vec<(i64, f64)> = tracked
        .iter()
        .map(|(k, t)| (*k, score(t)))
        .filter(|(_, s)| s.is_finite())
        .collect();
    let mut out: BTreeMap<i64, String> = BTreeMap::new();
    let by = |a: &&(i64, f64), b: &&(i64, f64)| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0));
    if let Some((k, s)) = scored.iter().max_by(by) {
        out.insert(*k, format!("worst, {s:.2} %"));
    }
    if let Some((k, s)) = scored.iter().min_by(by) {
        out.entry(*k).or_insert(format!("best, {s:.2} %"));
    }
    let n = scored.len();
    for i in 0..even.min(n) {
        let (k, s) = scored[i * (n - 1) / (even - 1).max(1)];
        out.entry(k).or_insert(format!("{s:.2} %"));
    }
    out.into_iter().collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tracked(errs: &[(i64, f64)]) -> BTreeMap<i64, Tracked> {
        errs.iter()
            .map(|&(k, e)| {
                (
                    k,
                    Tracked {
                        poses: [Pose::IDENTITY; 2],
                        area_error_pct: [e, e],
                    },
                )
            })
            .collect()
    }

    #[test]
    fn picked_frames_are_the_worst_the_best_and_evenly_spaced_each_once() {
        let t = tracked(&[
            (10, 3.0),
            (11, 9.0),
            (12, 1.0),
            (13, 2.0),
            (14, f64::NAN),
            (15, 4.0),
        ]);
        let p = pick_frames(&t, 3);
        let frames: Vec<i64> = p.iter().map(|x| x.0).collect();
        assert_eq!(frames, [10, 11, 12, 15]);
        assert_eq!(p[1].1, "worst, 9.00 %");
        assert_eq!(p[2].1, "best, 1.00 %");
        assert!(pick_frames(&BTreeMap::new(), 3).is_empty());
    }

    #[test]
    fn crops_share_one_size_and_enlarge_small_ones() {
        let mut img = Image::filled(100, 80, [200, 200, 200]);
        img.set(50, 40, [1, 2, 3]);
        let v = |bbox| CameraView {
            name: "cam".into(),
            frame: 3,
            bbox,
            img: img.clone(),
        };
        let panels = crop_panels(vec![v(Some((45, 35, 55, 45))), v(Some((0, 0, 4, 4)))]);
        let (w, h) = (11 + 2 * PAD, 11 + 2 * PAD);
        let scale = MIN_WIDTH / w;
        assert!(
            panels
                .iter()
                .all(|p| p.width == w * scale && p.height == h * scale)
        );
        let p = &panels[0];
        let at = |x: u32, y: u32| {
            let i = 3 * (y * p.width + x) as usize;
            [p.rgb[i], p.rgb[i + 1], p.rgb[i + 2]]
        };
        // The marked pixel (50, 40) is the crop's centre, scale × scale pixels large.
        let (cx, cy) = ((50 - (50 - w / 2)) * scale, (40 - (40 - h / 2)) * scale);
        assert_eq!(at(cx, cy), [1, 2, 3]);
        assert_eq!(at(cx + scale - 1, cy + scale - 1), [1, 2, 3]);
        assert_eq!(at(cx + scale, cy), [200, 200, 200]);
    }
}
