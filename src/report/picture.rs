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
    /// The legend, in one row under the panels.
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
        (
            cols * (w + GAP) + GAP,
            TITLE_H + rows * (h + PANEL_TITLE_H + GAP) + LEGEND_H,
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
) -> Result<()> {
    let px = |(x, y): (f64, f64)| (x0 as i32 + x.round() as i32, y0 as i32 + y.round() as i32);
    match o {
        Overlay::Line {
            points,
            color,
            width,
        } => {
            let pts: Vec<(i32, i32)> = points.iter().map(|p| px(*p)).collect();
            root.draw(&PathElement::new(pts, rgb(*color).stroke_width(*width)))
        }
        Overlay::Dot { at, radius, color } => {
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

/// Draws the legend in one row from `(x, y)`.
fn draw_legend<DB: DrawingBackend>(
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
        let (tw, _) = root.estimate_text_size(&k.label, &style).map_err(err)?;
        root.draw(&Text::new(k.label.clone(), (x + 24, y - 8), style))
            .map_err(err)?;
        x += 24 + tw as i32 + 22;
    }
    Ok(())
}

/// Renders a picture to PNG.
pub fn render_picture(p: &Picture) -> Result<Figure> {
    register_fonts()?;
    let (w, h) = p.size();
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
                draw_overlay(&root, o, (x0, y0))?;
            }
        }
        draw_legend(
            &root,
            &p.legend,
            (GAP as i32 + 4, (h - LEGEND_H / 2) as i32),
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
}
