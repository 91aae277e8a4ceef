//! jawkit-report: the figures and HTML pages of jawkit's reports.
//!
//! The report stages read their Parquet artefacts, turn them into the plain descriptions here
//! ([`Chart`], [`Histogram`]) and get back each figure as PNG bytes and SVG text, plus an HTML
//! page ([`html`]). Nothing here knows about jaws, so the figures are testable on their own.
//!
//! Fonts: plotters draws text with `ab_glyph` from a font we embed (DejaVu Sans, licence in
//! `fonts/LICENSE-DejaVu`), so no system fonts are needed and the output is the same everywhere.
//! Rendering is deterministic: the same description gives the same bytes.

pub mod html;

use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;

/// DejaVu Sans (Bitstream Vera licence), for every label.
static FONT: &[u8] = include_bytes!("fonts/DejaVuSans.ttf");

/// Registers the embedded font as "sans-serif" (idempotent).
pub fn register_fonts() -> Result<()> {
    static ONCE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *ONCE.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(anyhow!(
            "the embedded DejaVu Sans font could not be registered"
        ))
    }
}

/// A rendered figure.
#[derive(Clone, Debug, PartialEq)]
pub struct Figure {
    /// File stem (`fig5` gives `fig5.png` and `fig5.svg`).
    pub name: String,
    /// PNG bytes.
    pub png: Vec<u8>,
    /// SVG text.
    pub svg: String,
}

/// How a series is drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Mark {
    /// A polyline through the points in order.
    Line,
    /// A closed polyline (the last point joins the first).
    Polygon,
    /// Small dots.
    Points,
    /// Vertical bars from 0 (e.g. singular values).
    Bars,
}

/// One data series.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    /// Legend label (an empty label is left out of the legend).
    pub label: String,
    /// (x, y) points.
    pub points: Vec<(f64, f64)>,
    /// How to draw it.
    pub mark: Mark,
    /// Palette index (series with the same index share a colour).
    pub color: usize,
}

/// An x–y chart.
#[derive(Clone, Debug, PartialEq)]
pub struct Chart {
    /// File stem.
    pub name: String,
    /// Title drawn above the plot.
    pub title: String,
    /// x axis label.
    pub x_label: String,
    /// y axis label.
    pub y_label: String,
    /// The series.
    pub series: Vec<Series>,
    /// Equal units on both axes (for anatomy views in mm).
    pub equal_aspect: bool,
    /// Logarithmic y axis (for singular values).
    pub log_y: bool,
}

/// Overlaid histograms of several value sets on shared bins.
#[derive(Clone, Debug, PartialEq)]
pub struct Histogram {
    /// File stem.
    pub name: String,
    /// Title.
    pub title: String,
    /// x axis label.
    pub x_label: String,
    /// (label, values) per set.
    pub series: Vec<(String, Vec<f64>)>,
    /// Number of bins.
    pub bins: usize,
}

/// Figure size in pixels.
pub const SIZE: (u32, u32) = (800, 520);

const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(80, 80, 80),
];

fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

fn err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("drawing a figure: {e:?}")
}

fn bounds(series: &[Series]) -> ((f64, f64), (f64, f64)) {
    let mut x = (f64::INFINITY, f64::NEG_INFINITY);
    let mut y = (f64::INFINITY, f64::NEG_INFINITY);
    for s in series {
        for &(a, b) in &s.points {
            if a.is_finite() && b.is_finite() {
                x = (x.0.min(a), x.1.max(a));
                y = (y.0.min(b), y.1.max(b));
            }
        }
        if s.mark == Mark::Bars {
            y = (y.0.min(0.0), y.1.max(0.0));
        }
    }
    if !x.0.is_finite() {
        x = (0.0, 1.0);
        y = (0.0, 1.0);
    }
    let pad = |r: (f64, f64)| {
        let w = (r.1 - r.0).abs().max(1e-9);
        (r.0 - 0.05 * w, r.1 + 0.05 * w)
    };
    (pad(x), pad(y))
}

fn draw_chart<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, c: &Chart) -> Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let ((mut x0, mut x1), (mut y0, mut y1)) = bounds(&c.series);
    if c.equal_aspect {
        // Plot area is roughly (w − 90) × (h − 90) pixels; widen the smaller range to match.
        let (w, h) = ((SIZE.0 - 90) as f64, (SIZE.1 - 100) as f64);
        let (sx, sy) = ((x1 - x0) / w, (y1 - y0) / h);
        if sx > sy {
            let m = 0.5 * (y0 + y1);
            y0 = m - 0.5 * sx * h;
            y1 = m + 0.5 * sx * h;
        } else {
            let m = 0.5 * (x0 + x1);
            x0 = m - 0.5 * sy * w;
            x1 = m + 0.5 * sy * w;
        }
    }
    let mut b = ChartBuilder::on(&root);
    b.caption(&c.title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60);
    if c.log_y {
        let lo = c
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.1))
            .filter(|v| *v > 0.0)
            .fold(f64::INFINITY, f64::min);
        let lo = if lo.is_finite() { lo * 0.5 } else { 1e-3 };
        let mut ch = b
            .build_cartesian_2d(x0..x1, (lo..y1.max(lo * 10.0)).log_scale())
            .map_err(err)?;
        ch.configure_mesh()
            .x_desc(c.x_label.as_str())
            .y_desc(c.y_label.as_str())
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(err)?;
        for s in &c.series {
            let col = color(s.color);
            let pts: Vec<(f64, f64)> = s.points.iter().copied().filter(|p| p.1 > 0.0).collect();
            let a = ch
                .draw_series(pts.iter().map(|&p| Circle::new(p, 4, col.filled())))
                .map_err(err)?;
            if !s.label.is_empty() {
                a.label(s.label.as_str())
                    .legend(move |(x, y)| Circle::new((x + 10, y), 4, col.filled()));
            }
            ch.draw_series(LineSeries::new(pts, col.stroke_width(2)))
                .map_err(err)?;
        }
        ch.configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .draw()
            .map_err(err)?;
    } else {
        let mut ch = b.build_cartesian_2d(x0..x1, y0..y1).map_err(err)?;
        ch.configure_mesh()
            .x_desc(c.x_label.as_str())
            .y_desc(c.y_label.as_str())
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(err)?;
        for s in &c.series {
            let col = color(s.color);
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .copied()
                .filter(|p| p.0.is_finite() && p.1.is_finite())
                .collect();
            let anno = match s.mark {
                Mark::Line => ch
                    .draw_series(LineSeries::new(pts, col.stroke_width(2)))
                    .map_err(err)?,
                Mark::Polygon => {
                    let mut closed = pts.clone();
                    if let Some(f) = pts.first() {
                        closed.push(*f);
                    }
                    ch.draw_series(LineSeries::new(closed, col.stroke_width(2)))
                        .map_err(err)?
                }
                Mark::Points => ch
                    .draw_series(
                        pts.iter()
                            .map(|&p| Circle::new(p, 2, col.mix(0.6).filled())),
                    )
                    .map_err(err)?,
                Mark::Bars => {
                    let w = 0.35;
                    ch.draw_series(pts.iter().map(|&(x, y)| {
                        Rectangle::new([(x - w, 0.0), (x + w, y)], col.mix(0.8).filled())
                    }))
                    .map_err(err)?
                }
            };
            if !s.label.is_empty() {
                anno.label(s.label.as_str()).legend(move |(x, y)| {
                    Rectangle::new([(x, y - 4), (x + 16, y + 4)], col.filled())
                });
            }
        }
        if c.series.iter().any(|s| !s.label.is_empty()) {
            ch.configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", 13))
                .draw()
                .map_err(err)?;
        }
    }
    root.present().map_err(err)?;
    Ok(())
}

/// The shared bins of a histogram: (lower edge, width).
pub fn bins(h: &Histogram) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for (_, v) in &h.series {
        for &x in v.iter().filter(|x| x.is_finite()) {
            lo = lo.min(x);
            hi = hi.max(x);
        }
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let lo = lo.min(0.0);
    let w = ((hi - lo) / h.bins.max(1) as f64).max(1e-9);
    (lo, w)
}

/// The counts per bin of each set.
pub fn counts(h: &Histogram) -> Vec<Vec<usize>> {
    let (lo, w) = bins(h);
    let n = h.bins.max(1);
    h.series
        .iter()
        .map(|(_, v)| {
            let mut c = vec![0usize; n];
            for &x in v.iter().filter(|x| x.is_finite()) {
                let i = (((x - lo) / w) as usize).min(n - 1);
                c[i] += 1;
            }
            c
        })
        .collect()
}

fn draw_histogram<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, h: &Histogram) -> Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let (lo, w) = bins(h);
    let n = h.bins.max(1);
    let c = counts(h);
    let top = c.iter().flatten().copied().max().unwrap_or(1).max(1) as f64;
    let mut ch = ChartBuilder::on(&root)
        .caption(&h.title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(lo..lo + w * n as f64, 0.0..top * 1.08)
        .map_err(err)?;
    ch.configure_mesh()
        .x_desc(h.x_label.as_str())
        .y_desc("poses")
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(err)?;
    for (si, ((label, _), counts)) in h.series.iter().zip(&c).enumerate() {
        let col = color(si);
        ch.draw_series(counts.iter().enumerate().map(|(i, &k)| {
            let x = lo + w * i as f64;
            Rectangle::new([(x, 0.0), (x + w, k as f64)], col.mix(0.45).filled())
        }))
        .map_err(err)?
        .label(label.as_str())
        .legend(move |(x, y)| Rectangle::new([(x, y - 4), (x + 16, y + 4)], col.mix(0.6).filled()));
    }
    ch.configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .draw()
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

fn png_bytes(rgb: Vec<u8>) -> Result<Vec<u8>> {
    let img = image::RgbImage::from_raw(SIZE.0, SIZE.1, rgb)
        .ok_or_else(|| anyhow!("figure buffer has the wrong size"))?;
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png)
        .map_err(|e| anyhow!("encoding a PNG: {e}"))?;
    Ok(out.into_inner())
}

/// A figure that can be drawn on any plotters backend (once for the PNG, once for the SVG).
trait Drawable {
    fn name(&self) -> &str;
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<()>;
}

impl Drawable for Chart {
    fn name(&self) -> &str {
        &self.name
    }
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<()> {
        draw_chart(root, self)
    }
}

impl Drawable for Histogram {
    fn name(&self) -> &str {
        &self.name
    }
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<()> {
        draw_histogram(root, self)
    }
}

/// Draws `item` into a PNG and an SVG of [`SIZE`].
fn render<T: Drawable>(item: &T) -> Result<Figure> {
    register_fonts()?;
    let mut rgb = vec![0u8; (SIZE.0 * SIZE.1 * 3) as usize];
    item.draw(BitMapBackend::with_buffer(&mut rgb, SIZE).into_drawing_area())?;
    let mut svg = String::new();
    item.draw(SVGBackend::with_string(&mut svg, SIZE).into_drawing_area())?;
    Ok(Figure {
        name: item.name().to_string(),
        png: png_bytes(rgb)?,
        svg,
    })
}

/// Renders a chart to PNG and SVG.
pub fn render_chart(c: &Chart) -> Result<Figure> {
    render(c)
}

/// Renders overlaid histograms to PNG and SVG.
pub fn render_histogram(h: &Histogram) -> Result<Figure> {
    render(h)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chart() -> Chart {
        Chart {
            name: "t".into(),
            title: "Test chart".into(),
            x_label: "x (mm)".into(),
            y_label: "y (mm)".into(),
            series: vec![
                Series {
                    label: "line".into(),
                    points: (0..20)
                        .map(|i| (i as f64, (i as f64 * 0.3).sin()))
                        .collect(),
                    mark: Mark::Line,
                    color: 0,
                },
                Series {
                    label: "dots".into(),
                    points: vec![(1.0, 0.5), (2.0, -0.5)],
                    mark: Mark::Points,
                    color: 1,
                },
                Series {
                    label: String::new(),
                    points: vec![(0.0, 0.0), (5.0, 0.0), (5.0, 1.0)],
                    mark: Mark::Polygon,
                    color: 2,
                },
            ],
            equal_aspect: true,
            log_y: false,
        }
    }

    #[test]
    fn chart_renders_png_and_svg_deterministically() {
        let a = render_chart(&chart()).unwrap();
        assert!(a.png.starts_with(&[0x89, b'P', b'N', b'G']));
        assert!(a.svg.starts_with("<svg") && a.svg.contains("Test chart"));
        let b = render_chart(&chart()).unwrap();
        assert_eq!(a, b);
        let mut c = chart();
        c.log_y = true;
        c.equal_aspect = false;
        c.series[0].points = vec![(1.0, 10.0), (2.0, 0.7), (3.0, 0.07)];
        assert!(render_chart(&c).unwrap().svg.contains("<svg"));
    }

    #[test]
    fn histogram_counts_every_value_once() {
        let h = Histogram {
            name: "h".into(),
            title: "errors".into(),
            x_label: "mm".into(),
            series: vec![
                ("a".into(), vec![0.1, 0.2, 0.9, 1.0]),
                ("b".into(), vec![0.5]),
            ],
            bins: 4,
        };
        let c = counts(&h);
        assert_eq!(c[0].iter().sum::<usize>(), 4);
        assert_eq!(c[0], vec![2, 0, 0, 2]);
        assert_eq!(c[1], vec![0, 0, 1, 0]);
        let f = render_histogram(&h).unwrap();
        assert!(f.png.len() > 1000 && f.svg.contains("errors"));
    }
}
