//! The paper's pictures of the jaw, rendered from the `figure_poses` that `evaluation` writes
//! (shaded meshes: `jawkit_render::shade`; panels and labels: `jawkit_report::picture`):
//!
//! - Fig. 5a and 5b: the mandible at four values of PCA-1 and of NLPCA-1 from the actor's left,
//!   with the skull (or the upper teeth) where the capture has one, and under each a zoom on
//!   the left condyle: the eminence that `anatomy` measures the gap to (where truth exists:
//!   the true condyle centres of every frame, since the CT skull mesh stops short of the
//!   joint; else the captured condyle centres), the mode's condyle path, and this pose's
//!   condyle centre with its gap drawn to the nearest eminence point and written in mm
//!   (negative: sunk into the eminence);
//! - Fig. 6a: d2 (lateral) from the front, the actor's right and left named; Fig. 6b: d3
//!   (protrusive) from the left, forwards and backwards named, with condyle zooms;
//! - Fig. 12d: the final model's worst pose, captured and reconstructed, overlaid translucent
//!   in two colours with outlines, from the left and from the front.

use anyhow::Result;
use glam::{DVec2, DVec3};
use jawkit_geometry::{Mesh, Pose, se3};
use jawkit_render::shade::{Framing, Image, Layer, OrthoView, render, view_bounds};
use jawkit_report::Figure;
use jawkit_report::palette::{self, BONE, Rgb};
use jawkit_report::picture::{Key, KeyMark, Overlay, Panel, Picture, render_picture};
use jawkit_table::Batch;
use jawkit_tables::evaluation::{Axis, FigurePose, Key as PathKey, Paths};
use jawkit_tables::meshes;

/// A panel's size (px).
pub(super) const PANEL: (u32, u32) = (240, 200);
/// The width of a condyle zoom (mm).
const ZOOM_MM: f64 = 20.0;
/// The background of the renders.
const BACKGROUND: Rgb = [255, 255, 255];
/// The opacity of the skull over the mandible (the zygomatic arch is lateral to the condyle);
/// in the condyle zooms the mandible is translucent too, so the condyle paths show through.
const SKULL_ALPHA: f32 = 0.35;

/// The meshes the pictures show: the mandible, and the skull or else the upper teeth.
pub(super) struct JawMeshes {
    /// The mandible (the error metric's mesh), in the lower-teeth frame.
    pub mandible: Mesh,
    /// `skull` or `upper` (upper-teeth frame) and its name, where the actor has one.
    pub context: Option<(&'static str, Mesh)>,
}

impl JawMeshes {
    /// From the `meshes` table.
    pub(super) fn read(t: &Batch) -> Result<JawMeshes> {
        let names = jawkit_table::col_str(t, "name")?;
        let context = match ["skull", "upper"]
            .into_iter()
            .find(|n| names.iter().any(|m| m == n))
        {
            Some(n) => Some((n, meshes::read(t, n)?)),
            None => None,
        };
        Ok(JawMeshes {
            mandible: meshes::read_metric(t)?,
            context,
        })
    }

    /// The layers of one pose: the mandible opaque in `color`, the context translucent.
    fn layers(&self, xi: &[f64; 6], color: Rgb) -> Vec<Layer<'_>> {
        let mut v = vec![Layer::opaque(&self.mandible, se3::exp(*xi), color)];
        if let Some((_, m)) = &self.context {
            v.push(Layer {
                alpha: SKULL_ALPHA,
                outline: None,
                ..Layer::opaque(m, Pose::IDENTITY, BONE)
            });
        }
        v
    }
}

/// The view coordinates of a side or front view, as columns of `paths`.
fn view_axes(view: &OrthoView) -> (Axis, Axis) {
    if view.right == DVec3::X {
        (Axis::X, Axis::Z)
    } else {
        (Axis::Y, Axis::Z)
    }
}

fn panel(img: Image, title: String, overlays: Vec<Overlay>) -> Panel {
    Panel {
        width: img.width,
        height: img.height,
        rgb: img.rgb,
        title,
        overlays,
    }
}

fn text(at: (f64, f64), s: &str, size: u32) -> Overlay {
    Overlay::Text {
        at,
        text: s.to_string(),
        size,
        color: [40, 40, 40],
    }
}

/// One mode's picture: what it shows and how it is labelled.
pub(super) struct ModeSpec<'a> {
    /// File stem.
    pub name: &'a str,
    /// Title.
    pub title: String,
    /// `figure_poses` rows (figure, series).
    pub key: (&'a str, &'a str),
    /// The view.
    pub view: OrthoView,
    /// Palette index of the mandible.
    pub color: usize,
    /// A panel's title from the mode's value.
    pub label: &'a dyn Fn(f64) -> String,
    /// The names of the picture's left and right ends (e.g. "← anterior").
    pub ends: (&'a str, &'a str),
    /// `paths` rows of the mode's condyle path (figure, series), for the zooms; None: no zoom.
    pub zoom: Option<(&'a str, &'a str)>,
}

/// The picture of one mode: a row of full views, and a row of condyle zooms where the poses
/// know their condyles.
pub(super) fn mode_picture(
    m: &JawMeshes,
    poses: &[FigurePose],
    paths: &Paths,
    spec: &ModeSpec<'_>,
) -> Result<Figure> {
    let rows: Vec<&FigurePose> = poses
        .iter()
        .filter(|p| (p.figure.as_str(), p.series.as_str()) == spec.key)
        .collect();
    let col = palette::rgb(spec.color);
    let mandibles: Vec<Layer<'_>> = rows
        .iter()
        .map(|p| Layer::opaque(&m.mandible, se3::exp(p.xi), col))
        .collect();
    let (lo, hi) = view_bounds(&spec.view, &mandibles);
    let framing = Framing::fit_box(lo, hi, PANEL.0, PANEL.1, 10);
    let mut panels: Vec<Panel> = rows
        .iter()
        .map(|p| {
            let img = render(&spec.view, &framing, &m.layers(&p.xi, col), BACKGROUND);
            let mut marks = vec![
                text((4.0, f64::from(PANEL.1) - 16.0), spec.ends.0, 12),
                text(
                    (
                        f64::from(PANEL.0) - 8.0 - 7.0 * spec.ends.1.chars().count() as f64,
                        f64::from(PANEL.1) - 16.0,
                    ),
                    spec.ends.1,
                    12,
                ),
            ];
            if spec.view == OrthoView::FRONT {
                marks.push(midline(&framing));
            }
            panel(img, (spec.label)(p.t), marks)
        })
        .collect();
    let zoomable = rows.iter().all(|p| p.condyles[0].is_finite());
    if let (Some(path), true) = (spec.zoom, zoomable) {
        for p in &rows {
            panels.push(condyle_zoom(m, p, paths, spec, path));
        }
    }
    let mut legend = vec![Key {
        label: "mandible".into(),
        color: col,
        mark: KeyMark::Swatch,
    }];
    if let Some((name, _)) = &m.context {
        legend.push(Key {
            label: format!("{name} (translucent)"),
            color: BONE,
            mark: KeyMark::Swatch,
        });
    }
    if spec.zoom.is_some() && zoomable {
        legend.extend(zoom_keys(col, !left_eminence(paths).is_empty()));
    }
    render_picture(&Picture {
        name: spec.name.into(),
        title: spec.title.clone(),
        columns: rows.len().max(1),
        panels,
        legend,
    })
}

/// The eminence samples of the left condyle (the true condyle centres `anatomy` measures gaps
/// to; empty without truth).
fn left_eminence(paths: &Paths) -> Vec<DVec3> {
    let k = PathKey {
        figure: "eminence",
        series: "truth",
        point: "condyle_left",
    };
    let xy = paths.select(k, Axis::X, Axis::Y);
    let z = paths.select(k, Axis::Z, Axis::T);
    xy.into_iter()
        .zip(z)
        .map(|((x, y), (z, _))| DVec3::new(x, y, z))
        .collect()
}

/// The eminence sample nearest to `p`: the point `jawkit_model::anatomy::SampledEminence::gap`
/// measures the gap to (the same rule; a test checks that the two agree).
fn nearest(samples: &[DVec3], p: DVec3) -> Option<DVec3> {
    samples.iter().copied().min_by(|a, b| {
        (*a - p)
            .length_squared()
            .total_cmp(&(*b - p).length_squared())
    })
}

fn zoom_keys(col: Rgb, eminence: bool) -> Vec<Key> {
    let first = if eminence {
        Key {
            label: "eminence (true condyle centres)".into(),
            color: palette::rgb(palette::CAPTURED),
            mark: KeyMark::Dot,
        }
    } else {
        Key {
            label: "captured condyle centres (opening poses)".into(),
            color: palette::rgb(palette::CAPTURED),
            mark: KeyMark::Dot,
        }
    };
    let mut keys = vec![
        first,
        Key {
            label: "the mode's condyle path".into(),
            color: col,
            mark: KeyMark::Line,
        },
        Key {
            label: "this pose's condyle centre".into(),
            color: palette::rgb(palette::TRUTH),
            mark: KeyMark::Dot,
        },
    ];
    if eminence {
        keys.push(Key {
            label: "gap to the nearest eminence point".into(),
            color: palette::rgb(palette::GAP),
            mark: KeyMark::Line,
        });
    }
    keys
}

/// A zoom on the left condyle of one pose: the eminence that `anatomy` measures the gap to (or,
/// without truth, the captured condyle centres), the mode's path, and the pose's centre with
/// its gap drawn to the nearest eminence point and written in mm.
fn condyle_zoom(
    m: &JawMeshes,
    p: &FigurePose,
    paths: &Paths,
    spec: &ModeSpec<'_>,
    (figure, series): (&str, &str),
) -> Panel {
    let c = spec.view.coords(p.condyles[0]);
    let framing = Framing::around(DVec2::new(c.x, c.y), ZOOM_MM, PANEL.0, PANEL.1);
    let col = palette::rgb(spec.color);
    let mut layers = m.layers(&p.xi, col);
    layers[0].alpha = 0.5;
    let img = render(&spec.view, &framing, &layers, BACKGROUND);
    let (a, b) = view_axes(&spec.view);
    let to_px = |(x, y): (f64, f64)| {
        let q = framing.pixel_of(DVec2::new(x, y));
        (q.x, q.y)
    };
    let at = |q: DVec3| {
        let v = spec.view.coords(q);
        to_px((v.x, v.y))
    };
    let key = |figure, series| PathKey {
        figure,
        series,
        point: "condyle_left",
    };
    let eminence = left_eminence(paths);
    let grey = palette::rgb(palette::CAPTURED);
    let mut overlays: Vec<Overlay> = if eminence.is_empty() {
        paths
            .select(key("fig5", "captured"), a, b)
            .into_iter()
            .map(|q| Overlay::Dot {
                at: to_px(q),
                radius: 2,
                color: grey,
            })
            .collect()
    } else {
        eminence
            .iter()
            .map(|q| Overlay::Dot {
                at: at(*q),
                radius: 1,
                color: grey,
            })
            .collect()
    };
    let path: Vec<(f64, f64)> = paths
        .select(key(figure, series), a, b)
        .into_iter()
        .map(to_px)
        .collect();
    if path.len() > 1 {
        overlays.push(Overlay::Line {
            points: path,
            color: col,
            width: 2,
        });
    }
    if let Some(q) = nearest(&eminence, p.condyles[0]) {
        overlays.push(Overlay::Line {
            points: vec![at(p.condyles[0]), at(q)],
            color: palette::rgb(palette::GAP),
            width: 3,
        });
    }
    overlays.push(Overlay::Dot {
        at: to_px((c.x, c.y)),
        radius: 2,
        color: palette::rgb(palette::TRUTH),
    });
    overlays.push(text((4.0, 4.0), &gap_text(p.gap[0]), 13));
    let title = format!("left condyle, {:.0} mm across", ZOOM_MM);
    panel(img, title, overlays)
}

/// The skull's midline (x = 0 of the upper-teeth frame) in a front view, so that a sideways
/// shift of the mandible shows.
fn midline(framing: &Framing) -> Overlay {
    let x = framing.pixel_of(DVec2::new(0.0, 0.0)).x;
    Overlay::Line {
        points: vec![(x, 0.0), (x, f64::from(framing.height) - 20.0)],
        color: palette::rgb(palette::TRUTH),
        width: 1,
    }
}

/// The condyle's gap as a reader says it.
fn gap_text(gap: f64) -> String {
    if !gap.is_finite() {
        "gap unknown (no truth)".into()
    } else if gap < 0.0 {
        format!("sunk in by {:.2} mm", -gap)
    } else {
        format!("lifted off by {gap:.2} mm")
    }
}

/// The two panels of Fig. 12d (from the left, from the front): the captured and the
/// reconstructed mandible, translucent, outlined, each in its colour.
pub(super) fn worst_pose_panels(
    m: &JawMeshes,
    captured: &FigurePose,
    rec: &FigurePose,
) -> Vec<Panel> {
    let layer = |p: &FigurePose, c: usize| Layer {
        alpha: 0.55,
        outline: Some(palette::rgb(c)),
        ..Layer::opaque(&m.mandible, se3::exp(p.xi), palette::rgb(c))
    };
    let layers = [
        layer(captured, palette::CAPTURED),
        layer(rec, palette::FINAL),
    ];
    [
        (OrthoView::SIDE, "from the left (anterior on the left)"),
        (
            OrthoView::FRONT,
            "from the front (actor's left on the right)",
        ),
    ]
    .into_iter()
    .map(|(view, title)| {
        let framing = Framing::fit(&view, &layers, PANEL.0 * 3 / 2, PANEL.1 * 3 / 2, 10);
        panel(
            render(&view, &framing, &layers, BACKGROUND),
            title.into(),
            Vec::new(),
        )
    })
    .collect()
}

/// Fig. 12d as a picture.
pub(super) fn worst_pose_picture(m: &JawMeshes, poses: &[FigurePose]) -> Result<Option<Figure>> {
    let find = |s: &str| poses.iter().find(|p| p.figure == "fig12d" && p.series == s);
    let (Some(c), Some(r)) = (find("captured"), find("final")) else {
        return Ok(None);
    };
    let legend = vec![
        Key {
            label: "captured".into(),
            color: palette::rgb(palette::CAPTURED),
            mark: KeyMark::Swatch,
        },
        Key {
            label: "reconstructed by Eq. 5".into(),
            color: palette::rgb(palette::FINAL),
            mark: KeyMark::Swatch,
        },
    ];
    let fig = render_picture(&Picture {
        name: "fig12d".into(),
        title: format!(
            "Fig. 12d: the worst pose of the final model (frame {}, {:.2} mm)",
            c.frame, c.t
        ),
        columns: 2,
        panels: worst_pose_panels(m, c, r),
        legend,
    })?;
    Ok(Some(fig))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A box of 40 × 10 × 10 mm (x, y, z) around the origin: a stand-in mandible.
    fn block() -> Mesh {
        let mut obj = String::new();
        for i in 0..8 {
            let c = |b: usize, h: f64| if i & b != 0 { h } else { -h };
            obj.push_str(&format!("v {} {} {}\n", c(1, 20.0), c(2, 5.0), c(4, 5.0)));
        }
        for f in [
            [1, 3, 4, 2],
            [5, 6, 8, 7],
            [1, 2, 6, 5],
            [3, 7, 8, 4],
            [1, 5, 7, 3],
            [2, 4, 8, 6],
        ] {
            obj.push_str(&format!(
                "f {} {} {}\nf {} {} {}\n",
                f[0], f[1], f[2], f[0], f[2], f[3]
            ));
        }
        Mesh::parse_obj(&obj).unwrap()
    }

    fn pose(series: &str, y: f64) -> FigurePose {
        FigurePose {
            figure: "fig12d".into(),
            series: series.into(),
            t: 3.0,
            frame: 5,
            xi: [0.0, 0.0, 0.0, 0.0, y, 0.0],
            gap: [f64::NAN; 2],
            condyles: [DVec3::NAN; 2],
        }
    }

    fn close(p: [u8; 3], c: Rgb) -> bool {
        (0..3).all(|k| (i32::from(p[k]) - i32::from(c[k])).abs() < 60)
    }

    #[test]
    fn the_worst_pose_shows_each_mandible_in_its_colour_where_they_differ() {
        let m = JawMeshes {
            mandible: block(),
            context: None,
        };
        // The reconstruction sits 6 mm behind (+y) the captured pose.
        let (cap, rec) = (pose("captured", 0.0), pose("final", 6.0));
        let panels = worst_pose_panels(&m, &cap, &rec);
        let side = &panels[0];
        let px = |x: u32, y: u32| {
            let i = 3 * (y * side.width + x) as usize;
            [side.rgb[i], side.rgb[i + 1], side.rgb[i + 2]]
        };
        // Side view: y to the right. The captured box spans y ∈ [−5, 5], the other [1, 11]:
        // the left end is only captured, the right end only reconstructed, the middle both.
        let row = side.height / 2;
        let coloured: Vec<u32> = (0..side.width)
            .filter(|&x| px(x, row) != BACKGROUND)
            .collect();
        let (first, last) = (coloured[0], *coloured.last().unwrap());
        let third = (last - first) / 6;
        let grey = palette::rgb(palette::CAPTURED);
        let green = palette::rgb(palette::FINAL);
        let only_cap = px(first + third, row);
        let only_rec = px(last - third, row);
        let both = px((first + last) / 2, row);
        assert!(
            close(only_cap, [180, 180, 180]) && only_cap[0] == only_cap[1],
            "{only_cap:?}"
        );
        assert!(
            only_rec[1] > only_rec[0] + 40,
            "green where only the reconstruction is: {only_rec:?}"
        );
        assert_ne!(both, only_cap);
        assert_ne!(both, only_rec);
        // Both outlines are drawn in their own colours.
        assert!(side.rgb.chunks(3).any(|p| p == grey));
        assert!(side.rgb.chunks(3).any(|p| p == green));
        let fig = worst_pose_picture(&m, &[cap, rec]).unwrap().unwrap();
        assert!(fig.svg.is_none() && fig.png.starts_with(&[0x89, b'P']));
    }

    /// Where `img` has colour `c` (within the tolerance of [`close`]).
    fn pixels_of(img: &image::RgbImage, c: Rgb) -> Vec<(u32, u32)> {
        img.enumerate_pixels()
            .filter(|(_, _, p)| close(p.0, c) && (0..3).all(|k| p.0[k].abs_diff(c[k]) < 25))
            .map(|(x, y, _)| (x, y))
            .collect()
    }

    #[test]
    fn a_condyle_zoom_draws_the_eminence_and_the_gap_to_its_nearest_point() {
        let m = JawMeshes {
            mandible: block(),
            context: None,
        };
        // The condyle centre sits on the block's top back edge, 1 mm under an eminence that
        // runs along y at z = 6: sunk in by 1 mm, its nearest eminence point straight above.
        let condyle = DVec3::new(20.0, 5.0, 5.0);
        let p = FigurePose {
            figure: "fig5".into(),
            series: "pca1".into(),
            t: 0.0,
            frame: -1,
            xi: [0.0; 6],
            gap: [-1.0, 0.0],
            condyles: [condyle, DVec3::new(-20.0, 5.0, 5.0)],
        };
        let mut paths = Paths::default();
        let key = PathKey {
            figure: "eminence",
            series: "truth",
            point: "condyle_left",
        };
        for i in 0..21 {
            let q = DVec3::new(20.0, -5.0 + 0.5 * f64::from(i), 6.0);
            paths.push(key, i64::from(i), 0.0, q, 0.0);
        }
        let spec = ModeSpec {
            name: "fig5a",
            title: "t".into(),
            key: ("fig5", "pca1"),
            view: OrthoView::SIDE,
            color: palette::PCA,
            label: &|t| format!("t = {t}"),
            ends: ("", ""),
            zoom: Some(("fig5", "pca1")),
        };
        let panel = condyle_zoom(&m, &p, &paths, &spec, ("fig5", "pca1"));
        let fig = render_picture(&Picture {
            name: "zoom".into(),
            title: String::new(),
            columns: 1,
            panels: vec![panel],
            legend: Vec::new(),
        })
        .unwrap();
        let img = image::load_from_memory(&fig.png).unwrap().to_rgb8();
        let gap = pixels_of(&img, palette::rgb(palette::GAP));
        let grey = pixels_of(&img, palette::rgb(palette::CAPTURED));
        let black = pixels_of(&img, palette::rgb(palette::TRUTH));
        assert!(
            !gap.is_empty() && grey.len() > 21,
            "the gap and the eminence are drawn"
        );
        let span = |v: &[(u32, u32)], f: fn(&(u32, u32)) -> u32| {
            v.iter().map(f).max().unwrap() - v.iter().map(f).min().unwrap()
        };
        // 20 mm over 240 px: the 1 mm gap is a vertical stroke of about 12 px, above the centre
        // and below the eminence's row of dots.
        assert!(span(&gap, |p| p.0) <= 4, "vertical: {gap:?}");
        assert!(
            (8..=15).contains(&span(&gap, |p| p.1)),
            "1 mm long: {gap:?}"
        );
        let (gx, top, bottom) = (
            gap[0].0,
            gap.iter().map(|p| p.1).min().unwrap(),
            gap.iter().map(|p| p.1).max().unwrap(),
        );
        let near = |q: &(u32, u32), y: u32| q.0.abs_diff(gx) <= 5 && q.1.abs_diff(y) <= 5;
        assert!(
            black.iter().any(|q| near(q, bottom)),
            "the stroke starts at the condyle centre (black dot) below"
        );
        assert!(
            grey.iter().any(|q| near(q, top)),
            "and ends at the eminence (grey dots) above"
        );
        let below = grey.iter().filter(|q| q.1 > bottom + 2).count();
        assert_eq!(below, 0, "no eminence point under the condyle");
    }

    #[test]
    fn the_zoom_draws_the_gap_to_the_point_anatomy_measures_it_to() {
        use jawkit_model::anatomy::SampledEminence;
        let left: Vec<DVec3> = (0..40)
            .map(|i| {
                let a = 0.1 * f64::from(i);
                DVec3::new(20.0 + a.sin(), 10.0 * a.cos(), 40.0 + 3.0 * a)
            })
            .collect();
        let e = SampledEminence {
            left: left.clone(),
            right: Vec::new(),
        };
        for p in [
            DVec3::new(20.0, 3.0, 45.0),
            DVec3::new(21.0, -8.0, 30.0),
            DVec3::new(19.0, 9.0, 60.0),
        ] {
            let q = nearest(&left, p).unwrap();
            assert!(((p - q).length() - e.gap(0, p).abs()).abs() < 1e-12);
        }
        assert_eq!(nearest(&[], DVec3::ZERO), None);
    }

    #[test]
    fn a_mode_picture_has_one_panel_per_value_and_a_zoom_where_condyles_are_known() {
        let m = JawMeshes {
            mandible: block(),
            context: None,
        };
        let poses: Vec<FigurePose> = (0..4)
            .map(|i| FigurePose {
                figure: "fig5".into(),
                series: "pca1".into(),
                t: f64::from(i),
                frame: -1,
                xi: [0.1 * f64::from(i), 0.0, 0.0, 0.0, 0.0, 0.0],
                gap: [-0.5, 0.2],
                condyles: [DVec3::new(20.0, 5.0, 5.0), DVec3::new(-20.0, 5.0, 5.0)],
            })
            .collect();
        let spec = ModeSpec {
            name: "fig5a",
            title: "t".into(),
            key: ("fig5", "pca1"),
            view: OrthoView::SIDE,
            color: palette::PCA,
            label: &|t| format!("t = {t}"),
            ends: ("← anterior", "posterior →"),
            zoom: Some(("fig5", "pca1")),
        };
        let f = mode_picture(&m, &poses, &Paths::default(), &spec).unwrap();
        let img = image::load_from_memory(&f.png).unwrap().to_rgb8();
        let (w, h) = img.dimensions();
        assert_eq!(w, 4 * (PANEL.0 + 6) + 6, "four panels across");
        assert!(h > 2 * PANEL.1, "a row of zooms under the views");
        assert!(img.pixels().any(|p| close(p.0, palette::rgb(palette::PCA))));
        assert_eq!(gap_text(-0.5), "sunk in by 0.50 mm");
        assert_eq!(gap_text(0.25), "lifted off by 0.25 mm");
    }
}
