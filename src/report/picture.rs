//! Pictures: rendered images (the jaw from a side, a tracked frame in one camera) laid out as
//! a grid of panels, each with a title and with lines, dots and text drawn over it, under a
//! title and over a legend. PNG only: the panels are pixels already.
//!
//! Text is drawn with the embedded font (see the crate documentation), so a picture is the same
//! bytes everywhere.

use anyhow::Result;
use plotters::prelude::*;

use crate::palette::Rgb;
use crate::{Figure, err, png_bytes, register_fonts};

/// Something drawn over a panel, in the panel's pixels (x right, y down).
#[derive(Clone, Debug, PartialEq)]
pub enum Overlay {
    /// A polyline.
    Line {
        /// Its points.
        points: Vec<(f64, f64)>,
        /// Its colour.
        color: Rgb,
        /// Its width (px).
        width: u32,
    },
    /// A filled dot.
    Dot {
        /// Its centre.
        at: (f64, f64),
        /// Its radius (px).
        radius: u32,
        /// Its colour.
        color: Rgb,
    },
    /// A label (its top-left corner at `at`).
    Text {
        /// Where.
        at: (f64, f64),
        /// What.
        text: String,
        /// Font size (px).
        size: u32,
        /// Colour.
        color: Rgb,
    },
}

/// One rendered image of a picture, with its title above it.
#[derive(Clone, Debug, PartialEq)]
pub struct Panel {
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// `width * height * 3` bytes, row-major RGB.
    pub rgb: Vec<u8>,
    /// The title above it.
    pub title: String,
    /// What is drawn over it.
    pub overlays: Vec<Overlay>,
}

/// How a legend entry looks: as what it names is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KeyMark {
    /// A filled patch (a shaded mesh, a silhouette).
    Swatch,
    /// A line (a path, an outline).
    Line,
    /// A dot (a point).
    Dot,
}

/// A legend entry.
#[derive(Clone, Debug, PartialEq)]
pub struct Key {
    /// Its label.
    pub label: String,
    /// Its colour.
    pub color: Rgb,
    /// Its mark.
    pub mark: KeyMark,
}

/// A grid of panels (row-major, `columns` across; every panel of one size) under a title and
/// over a legend.
#[derive(Clone, Debug, PartialEq)]
pub struct Picture {
    /// File stem.
    pub name: String,
    /// Title.
    pub title: String,
    /// Panels across.
    pub columns: usize,
    /// The panels.
    pub panels: Vec<Panel>,
    /// The legend, under the panels, in as many rows as the picture's width needs.
    pub legend: Vec<Key>,
}

/// The title band's height (px).
pub const TITLE_H: u32 = 34;
/// A panel title's band (px).
pub const PANEL_TITLE_H: u32 = 20;
/// The legend band's height (px).
pub const LEGEND_H: u32 = 30;
/// The gap between panels (px).
pub const GAP: u32 = 6;

impl Picture {
    /// The size of one panel (the first's; all are the same).
    fn cell(&self) -> (u32, u32) {
        self.panels.first().map_or((1, 1), |p| (p.width, p.height))
    }

    fn rows(&self) -> usize {
        self.panels.len().div_ceil(self.columns.max(1))
    }

    /// The picture's size (px).
    pub fn size(&self) -> (u32, u32) {
        let (w, h) = self.cell();
        let cols = self.columns.max(1).min(self.panels.len().max(1)) as u32;
        let rows = self.rows() as u32;
        let width = cols * (w + GAP) + GAP;
        let legend_rows = legend_rows(&self.legend, width).len().max(1) as u32;
        (
            width,
            TITLE_H + rows * (h + PANEL_TITLE_H + GAP) + legend_rows * LEGEND_H,
        )
    }

    /// The top-left pixel of panel `i`'s image in the picture.
    pub fn origin(&self, i: usize) -> (u32, u32) {
        let (w, h) = self.cell();
        let (c, r) = (
            (i % self.columns.max(1)) as u32,
            (i / self.columns.max(1)) as u32,
        );
        (
            GAP + c * (w + GAP),
            TITLE_H + r * (h + PANEL_TITLE_H + GAP) + PANEL_TITLE_H,
        )
    }
}

/// Copies every panel's pixels into the canvas.
fn blit(p: &Picture, canvas: &mut [u8], width: u32) {
    for (i, panel) in p.panels.iter().enumerate() {
        let (x0, y0) = p.origin(i);
        let row = 3 * panel.width as usize;
        for y in 0..panel.height as usize {
            let src = &panel.rgb[y * row..(y + 1) * row];
            let at = 3 * ((y0 as usize + y) * width as usize + x0 as usize);
            canvas[at..at + row].copy_from_slice(src);
        }
    }
}

fn rgb(c: Rgb) -> RGBColor {
    RGBColor(c[0], c[1], c[2])
}

/// Draws one overlay, offset by the panel's origin.
fn draw_overlay<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    o: &Overlay,
    (x0, y0): (u32, u32),
    (w, h): (u32, u32),
) -> Result<()> {
    let px = |(x, y): (f64, f64)| (x0 as i32 + x.round() as i32, y0 as i32 + y.round() as i32);
    let size = (f64::from(w), f64::from(h));
    match o {
        Overlay::Line {
            points,
            color,
            width,
        } => {
            for seg in points.windows(2) {
                if let Some((a, b)) = clip_segment(seg[0], seg[1], size) {
                    let style = rgb(*color).stroke_width(*width);
                    root.draw(&PathElement::new(vec![px(a), px(b)], style))
                        .map_err(err)?;
                }
            }
            Ok(())
        }
        Overlay::Dot { at, radius, color } => {
            let inside = (0.0..=size.0).contains(&at.0) && (0.0..=size.1).contains(&at.1);
            if !inside {
                return Ok(());
            }
            root.draw(&Circle::new(px(*at), *radius as i32, rgb(*color).filled()))
        }
        Overlay::Text {
            at,
            text,
            size,
            color,
        } => root.draw(&Text::new(
            text.clone(),
            px(*at),
            ("sans-serif", *size as f64).into_font().color(&rgb(*color)),
        )),
    }
    .map_err(err)
}

/// The part of segment `a`–`b` inside the rectangle [0, w] × [0, h] (Liang–Barsky), or None:
/// an overlay stays within its panel.
fn clip_segment(
    a: (f64, f64),
    b: (f64, f64),
    (w, h): (f64, f64),
) -> Option<((f64, f64), (f64, f64))> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [(-dx, a.0), (dx, w - a.0), (-dy, a.1), (dy, h - a.1)] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    (t0 <= t1).then_some((
        (a.0 + t0 * dx, a.1 + t0 * dy),
        (a.0 + t1 * dx, a.1 + t1 * dy),
    ))
}

/// The width (px) of a legend entry: its mark, its label and the space after it.
fn key_width(k: &Key) -> u32 {
    // The estimate falls back to 8 px a character if the font cannot be had.
    let _ = register_fonts();
    let font = ("sans-serif", 14.0).into_font();
    let text = font
        .box_size(&k.label)
        .map_or(8 * k.label.chars().count() as u32, |(w, _)| w);
    24 + text + 22
}

/// The legend's entries, row by row, so that no row is wider than `width` (an entry wider
/// than a row gets a row of its own).
fn legend_rows(keys: &[Key], width: u32) -> Vec<&[Key]> {
    let (mut rows, mut start, mut used) = (Vec::new(), 0, GAP + 4);
    for (i, k) in keys.iter().enumerate() {
        let w = key_width(k);
        if i > start && used + w > width {
            rows.push(&keys[start..i]);
            (start, used) = (i, GAP + 4);
        }
        used += w;
    }
    if start < keys.len() {
        rows.push(&keys[start..]);
    }
    rows
}

/// Draws the legend, its rows [`LEGEND_H`] apart, the first centred on `y`.
fn draw_legend<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    keys: &[Key],
    width: u32,
    (x0, y0): (i32, i32),
) -> Result<()> {
    for (r, row) in legend_rows(keys, width).into_iter().enumerate() {
        draw_legend_row(root, row, (x0, y0 + (r as u32 * LEGEND_H) as i32))?;
    }
    Ok(())
}

/// Draws one row of the legend from `(x, y)`.
fn draw_legend_row<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    keys: &[Key],
    (mut x, y): (i32, i32),
) -> Result<()> {
    for k in keys {
        let c = rgb(k.color);
        match k.mark {
            KeyMark::Swatch => {
                root.draw(&Rectangle::new([(x, y - 6), (x + 18, y + 6)], c.filled()))
            }
            KeyMark::Line => root.draw(&PathElement::new(
                vec![(x, y), (x + 18, y)],
                c.stroke_width(3),
            )),
            KeyMark::Dot => root.draw(&Circle::new((x + 9, y), 4, c.filled())),
        }
        .map_err(err)?;
        let style = ("sans-serif", 14.0).into_font().color(&BLACK);
        root.draw(&Text::new(k.label.clone(), (x + 24, y - 8), style))
            .map_err(err)?;
        x += key_width(k) as i32;
    }
    Ok(())
}

/// Renders a picture to PNG.
pub fn render_picture(p: &Picture) -> Result<Figure> {
    register_fonts()?;
    let (w, h) = p.size();
    let legend_h = legend_rows(&p.legend, w).len().max(1) as u32 * LEGEND_H;
    let mut canvas = vec![255u8; 3 * w as usize * h as usize];
    blit(p, &mut canvas, w);
    {
        let root = BitMapBackend::with_buffer(&mut canvas, (w, h)).into_drawing_area();
        let title = ("sans-serif", 19.0).into_font().color(&BLACK);
        root.draw(&Text::new(p.title.clone(), (GAP as i32, 8), title))
            .map_err(err)?;
        for (i, panel) in p.panels.iter().enumerate() {
            let (x0, y0) = p.origin(i);
            let style = ("sans-serif", 14.0).into_font().color(&BLACK);
            let at = (x0 as i32 + 2, (y0 - PANEL_TITLE_H) as i32 + 2);
            root.draw(&Text::new(panel.title.clone(), at, style))
                .map_err(err)?;
            for o in &panel.overlays {
                draw_overlay(&root, o, (x0, y0), (panel.width, panel.height))?;
            }
        }
        draw_legend(
            &root,
            &p.legend,
            w,
            (GAP as i32 + 4, (h - legend_h + LEGEND_H / 2) as i32),
        )?;
        root.present().map_err(err)?;
    }
    Ok(Figure {
        name: p.name.clone(),
        png: png_bytes(w, h, canvas)?,
        svg: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn panel(c: u8) -> Panel {
        Panel {
            width: 40,
            height: 30,
            rgb: vec![c; 40 * 30 * 3],
            title: format!("panel {c}"),
            overlays: vec![Overlay::Dot {
                at: (20.0, 15.0),
                radius: 3,
                color: [255, 0, 0],
            }],
        }
    }

    #[test]
    fn panels_are_laid_out_in_a_grid_and_drawn_with_their_overlays() {
        let p = Picture {
            name: "grid".into(),
            title: "A grid".into(),
            columns: 2,
            panels: vec![panel(10), panel(20), panel(30)],
            legend: vec![Key {
                label: "red dot".into(),
                color: [255, 0, 0],
                mark: KeyMark::Dot,
            }],
        };
        let (w, h) = p.size();
        assert_eq!(w, 2 * (40 + GAP) + GAP);
        assert_eq!(h, TITLE_H + 2 * (30 + PANEL_TITLE_H + GAP) + LEGEND_H);
        assert_eq!(
            p.origin(2),
            (GAP, TITLE_H + 30 + PANEL_TITLE_H + GAP + PANEL_TITLE_H)
        );
        let f = render_picture(&p).unwrap();
        assert!(f.svg.is_none());
        let img = image::load_from_memory(&f.png).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (w, h));
        let (x0, y0) = p.origin(1);
        assert_eq!(img.get_pixel(x0 + 2, y0 + 2).0, [20, 20, 20]);
        assert_eq!(img.get_pixel(x0 + 20, y0 + 15).0, [255, 0, 0]);
        assert_eq!(render_picture(&p).unwrap(), f, "deterministic");
    }

    #[test]
    fn overlays_are_clipped_to_their_panel() {
        let (w, h) = (40.0, 30.0);
        assert_eq!(
            clip_segment((-10.0, 15.0), (50.0, 15.0), (w, h)),
            Some(((0.0, 15.0), (40.0, 15.0)))
        );
        assert_eq!(clip_segment((50.0, 0.0), (60.0, 30.0), (w, h)), None);
        assert_eq!(
            clip_segment((5.0, 5.0), (10.0, 10.0), (w, h)),
            Some(((5.0, 5.0), (10.0, 10.0)))
        );
        // A line across two panels is drawn in its own only.
        let mut a = panel(10);
        a.overlays = vec![Overlay::Line {
            points: vec![(20.0, 15.0), (200.0, 15.0)],
            color: [0, 0, 255],
            width: 2,
        }];
        let p = Picture {
            name: "clip".into(),
            title: String::new(),
            columns: 2,
            panels: vec![a, panel(20)],
            legend: Vec::new(),
        };
        let img = image::load_from_memory(&render_picture(&p).unwrap().png)
            .unwrap()
            .to_rgb8();
        let (x1, _) = p.origin(1);
        let blue_x: Vec<u32> = img
            .enumerate_pixels()
            .filter(|(_, _, q)| q.0 == [0, 0, 255])
            .map(|(x, _, _)| x)
            .collect();
        assert!(
            !blue_x.is_empty() && blue_x.iter().all(|&x| x < x1),
            "{blue_x:?}"
        );
    }

    #[test]
    fn a_legend_wider_than_the_picture_wraps_and_shows_every_entry() {
        register_fonts().unwrap();
        let key = |label: &str, color| Key {
            label: label.into(),
            color,
            mark: KeyMark::Swatch,
        };
        let legend = vec![
            key("a long first entry of the legend", [200, 0, 0]),
            key("a second entry just as long as it", [0, 200, 0]),
            key("the last one", [0, 0, 200]),
        ];
        let p = Picture {
            name: "wrap".into(),
            title: String::new(),
            columns: 2,
            panels: vec![panel(10), panel(20)],
            legend,
        };
        let (w, h) = p.size();
        let rows = legend_rows(&p.legend, w);
        assert!(
            rows.len() >= 2,
            "{} entries in one row of {w} px",
            rows[0].len()
        );
        assert_eq!(
            h,
            TITLE_H + 30 + PANEL_TITLE_H + GAP + rows.len() as u32 * LEGEND_H
        );
        let img = image::load_from_memory(&render_picture(&p).unwrap().png)
            .unwrap()
            .to_rgb8();
        for c in [[200, 0, 0], [0, 200, 0], [0, 0, 200]] {
            assert!(img.pixels().any(|q| q.0 == c), "the swatch {c:?} is drawn");
        }
    }
}
