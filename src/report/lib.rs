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
pub mod palette;
pub mod picture;

use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::coord::ranged1d::{KeyPointHint, NoDefaultFormatting, Ranged, ValueFormatter};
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
    /// File stem (`fig5` gives `fig5.png` and, for a plot, `fig5.svg`).
    pub name: String,
    /// PNG bytes.
    pub png: Vec<u8>,
    /// SVG text, for a plot (a rendered picture of the jaw has none).
    pub svg: Option<String>,
}

/// How a series is drawn; its legend entry shows the same mark.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Mark {
    /// A solid polyline through the points in order.
    Line,
    /// A dashed polyline through the points in order.
    Dashed,
    /// A closed polyline (the last point joins the first).
    Polygon,
    /// Markers only (a dot unless the series names another [`Shape`]).
    Points,
    /// Vertical bars from 0 (e.g. singular values).
    Bars,
}

/// A marker drawn at every point of a series (and in its legend entry).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shape {
    /// A filled dot.
    Dot,
    /// A filled square.
    Square,
    /// A filled triangle.
    Triangle,
    /// A cross.
    Cross,
}

impl Shape {
    /// The `i`-th shape, cycling (e.g. one per actor).
    pub fn nth(i: usize) -> Shape {
        [Shape::Dot, Shape::Square, Shape::Triangle, Shape::Cross][i % 4]
    }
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
    /// Colour: an index into [`palette::COLORS`] (series with the same index share a colour).
    pub color: usize,
    /// A marker at every point, besides the mark (`Mark::Points` without one draws dots).
    pub marker: Option<Shape>,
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
    /// The x axis counts (k, a component, a frame): ticks at integers only.
    pub integer_x: bool,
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
    /// (label, values, palette index) per set.
    pub series: Vec<(String, Vec<f64>, usize)>,
    /// Number of bins.
    pub bins: usize,
}

/// Figure size in pixels.
pub const SIZE: (u32, u32) = (800, 520);

fn color(i: usize) -> RGBColor {
    let [r, g, b] = palette::rgb(i);
    RGBColor(r, g, b)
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

/// Integer tick positions in `[lo, hi]`: every integer, or every 2nd, 5th, 10th, 20th … so that
/// there are at most `max` of them (at least one step of 1).
pub fn integer_ticks(lo: f64, hi: f64, max: usize) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite()) || hi < lo {
        return Vec::new();
    }
    let max = max.max(1) as f64;
    let mut step = 1.0;
    let mut k = 0;
    while (hi.floor() - lo.ceil()) / step + 1.0 > max {
        step *= [2.0, 2.5, 2.0][k % 3];
        k += 1;
    }
    let first = (lo / step).ceil() * step + 0.0;
    let n = ((hi - first) / step).floor() as i64;
    (0..=n.max(-1)).map(|i| first + step * i as f64).collect()
}

/// A linear axis whose ticks are integers (from [`integer_ticks`]), labelled without a
/// fractional part: plotters' own f64 axes put ticks at 1.5 or label 2 as "2.0".
#[derive(Clone, Debug)]
struct IntegerAxis {
    lo: f64,
    hi: f64,
    ticks: Vec<f64>,
}

impl IntegerAxis {
    fn new(lo: f64, hi: f64, max_ticks: usize) -> IntegerAxis {
        IntegerAxis {
            lo,
            hi,
            ticks: integer_ticks(lo, hi, max_ticks),
        }
    }
}

impl Ranged for IntegerAxis {
    type FormatOption = NoDefaultFormatting;
    type ValueType = f64;

    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        let t = (v - self.lo) / (self.hi - self.lo).max(1e-12);
        limit.0 + (t * f64::from(limit.1 - limit.0)).round() as i32
    }

    fn key_points<H: KeyPointHint>(&self, _hint: H) -> Vec<f64> {
        self.ticks.clone()
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.lo..self.hi
    }
}

impl ValueFormatter<f64> for IntegerAxis {
    fn format(v: &f64) -> String {
        format!("{:.0}", v + 0.0)
    }
}

/// Equal units on both axes: widens the smaller range to the plot area's shape.
fn equalise(x: &mut (f64, f64), y: &mut (f64, f64)) {
    // Plot area is roughly (w − 90) × (h − 100) pixels.
    let (w, h) = ((SIZE.0 - 90) as f64, (SIZE.1 - 100) as f64);
    let (sx, sy) = ((x.1 - x.0) / w, (y.1 - y.0) / h);
    if sx > sy {
        let m = 0.5 * (y.0 + y.1);
        *y = (m - 0.5 * sx * h, m + 0.5 * sx * h);
    } else {
        let m = 0.5 * (x.0 + x.1);
        *x = (m - 0.5 * sy * w, m + 0.5 * sy * w);
    }
}

/// The lower end of a log axis: half the smallest positive value.
fn log_floor(series: &[Series]) -> f64 {
    let lo = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.1))
        .filter(|v| *v > 0.0)
        .fold(f64::INFINITY, f64::min);
    if lo.is_finite() { lo * 0.5 } else { 1e-3 }
}

fn draw_chart<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, c: &Chart) -> Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let (mut x, mut y) = bounds(&c.series);
    if c.equal_aspect {
        equalise(&mut x, &mut y);
    }
    let mut b = ChartBuilder::on(&root);
    b.caption(&c.title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60);
    let xs = IntegerAxis::new(x.0, x.1, 12);
    if c.log_y {
        let lo = log_floor(&c.series);
        let yr = (lo, y.1.max(lo * 10.0));
        let ys = (yr.0..yr.1).log_scale();
        if c.integer_x {
            let mut ch = b.build_cartesian_2d(xs, ys).map_err(err)?;
            finish_chart(&mut ch, c, (x, yr))?;
        } else {
            let mut ch = b.build_cartesian_2d(x.0..x.1, ys).map_err(err)?;
            finish_chart(&mut ch, c, (x, yr))?;
        }
    } else if c.integer_x {
        let mut ch = b.build_cartesian_2d(xs, y.0..y.1).map_err(err)?;
        finish_chart(&mut ch, c, (x, y))?;
    } else {
        let mut ch = b.build_cartesian_2d(x.0..x.1, y.0..y.1).map_err(err)?;
        finish_chart(&mut ch, c, (x, y))?;
    }
    root.present().map_err(err)?;
    Ok(())
}

/// The axes, every series and the legend of a chart.
fn finish_chart<'a, DB, X, Y>(
    ch: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    c: &Chart,
    ranges: ((f64, f64), (f64, f64)),
) -> Result<()>
where
    DB: DrawingBackend + 'a,
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    ch.configure_mesh()
        .x_desc(c.x_label.as_str())
        .y_desc(c.y_label.as_str())
        .x_label_formatter(&|v| tick_text(*v))
        .y_label_formatter(&|v| tick_text(*v))
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(err)?;
    for s in &c.series {
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .copied()
            .filter(|p| p.0.is_finite() && p.1.is_finite() && (!c.log_y || p.1 > 0.0))
            .collect();
        draw_series(ch, s, &pts)?;
    }
    if c.series.iter().any(|s| !s.label.is_empty()) {
        ch.configure_series_labels()
            .position(legend_corner(c, ranges.0, ranges.1))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .draw()
            .map_err(err)?;
    }
    Ok(())
}

/// A tick label with as many decimals as it needs (`-50`, `0.25`), not plotters' fixed ones
/// (`-50.0`).
fn tick_text(v: f64) -> String {
    let t = format!("{:.4}", v + 0.0);
    let t = t.trim_end_matches('0').trim_end_matches('.');
    if t == "-0" { "0".into() } else { t.into() }
}

/// The corner of the plot where the legend covers the fewest data: of the four corner boxes (a
/// third of the plot's width, and a line of height per legend entry), the one with the fewest
/// points in it, a line counting at every point and half-way between (upper right on a tie).
/// `(x0, x1)` and `(y0, y1)` are the plotted ranges.
fn legend_corner(c: &Chart, (x0, x1): (f64, f64), (y0, y1): (f64, f64)) -> SeriesLabelPosition {
    let fy = |y: f64| if c.log_y { y.max(1e-300).log10() } else { y };
    let (ylo, yhi) = (fy(y0), fy(y1));
    let entries = c.series.iter().filter(|s| !s.label.is_empty()).count();
    let (w, h) = (1.0 / 3.0, (0.08 * entries as f64 + 0.04).min(0.6));
    let unit = |(x, y): (f64, f64)| ((x - x0) / (x1 - x0), (fy(y) - ylo) / (yhi - ylo));
    let mut pts: Vec<(f64, f64)> = Vec::new();
    for s in &c.series {
        let finite: Vec<(f64, f64)> = s
            .points
            .iter()
            .copied()
            .filter(|p| p.0.is_finite() && p.1.is_finite())
            .collect();
        pts.extend(finite.iter().map(|p| unit(*p)));
        if matches!(s.mark, Mark::Line | Mark::Dashed | Mark::Polygon) {
            pts.extend(finite.windows(2).map(|p| {
                let (a, b) = (unit(p[0]), unit(p[1]));
                (0.5 * (a.0 + b.0), 0.5 * (a.1 + b.1))
            }));
        }
    }
    let corners = [
        (SeriesLabelPosition::UpperRight, (1.0 - w, 1.0 - h)),
        (SeriesLabelPosition::UpperLeft, (0.0, 1.0 - h)),
        (SeriesLabelPosition::LowerRight, (1.0 - w, 0.0)),
        (SeriesLabelPosition::LowerLeft, (0.0, 0.0)),
    ];
    let inside = |(bx, by): (f64, f64)| {
        pts.iter()
            .filter(|(x, y)| (bx..=bx + w).contains(x) && (by..=by + h).contains(y))
            .count()
    };
    corners
        .into_iter()
        .min_by_key(|(_, b)| inside(*b))
        .map(|(p, _)| p)
        .expect("four corners")
}

/// A marker at `at` (data or pixel coordinates) drawn in `col`: one element type for every
/// shape (a macro, as the composed element's type is only inferred).
macro_rules! marker_element {
    ($shape:expr, $col:expr, $at:expr) => {{
        let m = marker_parts($shape);
        let [a, b] = m.strokes;
        EmptyElement::at($at)
            + plotters::element::Polygon::new(m.fill, $col.filled())
            + PathElement::new(a, $col.stroke_width(2))
            + PathElement::new(b, $col.stroke_width(2))
    }};
}

/// The legend entry of a mark (10 px right of `(x, y)` is its centre): a line for a line, a
/// dashed line for a dashed one, a swatch for bars, the marker for points, and the marker over
/// the line where a line has one.
macro_rules! legend_mark {
    ($mark:expr, $shape:expr, $col:expr, $xy:expr) => {{
        let (seg_a, seg_b, fill) = legend_parts($mark, $col);
        let m = marker_parts($shape);
        let [a, b] = m.strokes;
        EmptyElement::at($xy)
            + PathElement::new(seg_a, $col.stroke_width(2))
            + PathElement::new(seg_b, $col.stroke_width(2))
            + Rectangle::new([(2, -5), (18, 5)], fill)
            + plotters::element::Polygon::new(
                m.fill.iter().map(|(x, y)| (x + 10, *y)).collect::<Vec<_>>(),
                $col.filled(),
            )
            + PathElement::new(
                a.iter().map(|(x, y)| (x + 10, *y)).collect::<Vec<_>>(),
                $col.stroke_width(2),
            )
            + PathElement::new(
                b.iter().map(|(x, y)| (x + 10, *y)).collect::<Vec<_>>(),
                $col.stroke_width(2),
            )
    }};
}

/// The "on" pieces of a dashed polyline, `on` px of dash and `off` px of gap (by `to_px`), the
/// pattern running on across vertices, each piece a straight segment in data coordinates.
/// Drawn one by one, like [`Mark::Line`]'s segments, so that no join is ever made: plotters
/// mitres the join of a 2 px line at a sharp turn into a spike far out of the plot (a frame
/// series that jumps up and back down, as the tracking area error does, is full of them).
fn dash_pieces(
    pts: &[(f64, f64)],
    to_px: impl Fn(&(f64, f64)) -> (i32, i32),
    (on, off): (f64, f64),
) -> Vec<[(f64, f64); 2]> {
    let mut out = Vec::new();
    let mut phase = 0.0;
    for w in pts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let (pa, pb) = (to_px(&a), to_px(&b));
        let len = f64::from(pb.0 - pa.0).hypot(f64::from(pb.1 - pa.1));
        let at = |t: f64| (a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t);
        let mut done = 0.0;
        while done < len {
            let pos = phase % (on + off);
            let (dash, left) = if pos < on {
                (true, on - pos)
            } else {
                (false, on + off - pos)
            };
            let step = left.min(len - done);
            if dash {
                out.push([at(done / len), at((done + step) / len)]);
            }
            done += step;
            phase += step;
        }
    }
    out
}

/// A polyline as its segments, each its own element (no joins: [`dash_pieces`] says why).
fn segments(pts: &[(f64, f64)], style: ShapeStyle) -> Vec<PathElement<(f64, f64)>> {
    pts.windows(2)
        .map(|w| PathElement::new(vec![w[0], w[1]], style))
        .collect()
}

/// Draws one series by its mark and marker, and gives it the matching legend entry.
fn draw_series<'a, DB, X, Y>(
    ch: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    s: &Series,
    pts: &[(f64, f64)],
) -> Result<()>
where
    DB: DrawingBackend + 'a,
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let col = color(s.color);
    let line = col.stroke_width(2);
    let mut closed = pts.to_vec();
    let anno = match s.mark {
        Mark::Line => ch.draw_series(segments(pts, line)),
        Mark::Dashed => {
            let pieces = dash_pieces(pts, |p| ch.backend_coord(p), (8.0, 5.0));
            ch.draw_series(
                pieces
                    .into_iter()
                    .map(|p| PathElement::new(p.to_vec(), line)),
            )
        }
        Mark::Polygon => {
            closed.extend(pts.first().copied());
            ch.draw_series(segments(&closed, line))
        }
        Mark::Points => ch.draw_series(std::iter::empty::<Circle<(f64, f64), i32>>()),
        Mark::Bars => ch.draw_series(pts.iter().map(|&(x, y)| {
            Rectangle::new([(x - 0.35, 0.0), (x + 0.35, y)], col.mix(0.8).filled())
        })),
    }
    .map_err(err)?;
    if !s.label.is_empty() {
        let (mark, marker) = (s.mark, legend_marker(s));
        anno.label(s.label.as_str())
            .legend(move |(x, y)| legend_mark!(mark, marker, col, (x, y)));
    }
    let shape = match s.mark {
        Mark::Points => Some(s.marker.unwrap_or(Shape::Dot)),
        _ => s.marker,
    };
    if shape.is_some() {
        ch.draw_series(pts.iter().map(|&p| marker_element!(shape, col, p)))
            .map_err(err)?;
    }
    Ok(())
}

/// The marker a series' legend shows: its own, or a dot for `Mark::Points`.
fn legend_marker(s: &Series) -> Option<Shape> {
    match s.mark {
        Mark::Points => Some(s.marker.unwrap_or(Shape::Dot)),
        _ => s.marker,
    }
}

/// A marker as pixel offsets around its point: a filled polygon and two strokes (a cross's),
/// each empty where the shape has none, so that every marker is one element type.
struct MarkerParts {
    fill: Vec<(i32, i32)>,
    strokes: [Vec<(i32, i32)>; 2],
}

/// The parts of a marker of radius 4 px (none for `None`).
fn marker_parts(shape: Option<Shape>) -> MarkerParts {
    let r = 4;
    let none = MarkerParts {
        fill: Vec::new(),
        strokes: [Vec::new(), Vec::new()],
    };
    match shape {
        None => none,
        Some(Shape::Dot) => MarkerParts {
            fill: (0..16)
                .map(|i| {
                    let a = std::f64::consts::TAU * f64::from(i) / 16.0;
                    (
                        (4.5 * a.cos()).round() as i32,
                        (4.5 * a.sin()).round() as i32,
                    )
                })
                .collect(),
            ..none
        },
        Some(Shape::Square) => MarkerParts {
            fill: vec![(-r, -r), (r, -r), (r, r), (-r, r)],
            ..none
        },
        Some(Shape::Triangle) => MarkerParts {
            fill: vec![(0, -r - 1), (r + 1, r), (-r - 1, r)],
            ..none
        },
        Some(Shape::Cross) => MarkerParts {
            fill: Vec::new(),
            strokes: [vec![(-r, -r), (r, r)], vec![(-r, r), (r, -r)]],
        },
    }
}

/// A polyline of a legend mark, in pixel offsets from the legend entry (empty: none).
type Segment = Vec<(i32, i32)>;

/// The line segments and the swatch fill of a legend mark (pixel offsets; empty where none).
fn legend_parts(mark: Mark, col: RGBColor) -> (Segment, Segment, ShapeStyle) {
    let swatch = col.filled();
    let none = TRANSPARENT.filled();
    match mark {
        Mark::Line | Mark::Polygon => (vec![(0, 0), (20, 0)], Vec::new(), none),
        Mark::Dashed => (vec![(0, 0), (7, 0)], vec![(13, 0), (20, 0)], none),
        Mark::Bars => (Vec::new(), Vec::new(), swatch),
        Mark::Points => (Vec::new(), Vec::new(), none),
    }
}

/// The shared bins of a histogram: (lower edge, width).
pub fn bins(h: &Histogram) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for (_, v, _) in &h.series {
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
        .map(|(_, v, _)| {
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
        .build_cartesian_2d(lo..lo + w * n as f64, IntegerAxis::new(0.0, top * 1.08, 10))
        .map_err(err)?;
    ch.configure_mesh()
        .x_desc(h.x_label.as_str())
        .y_desc("poses")
        .x_label_formatter(&|v| tick_text(*v))
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(err)?;
    for ((label, _, ci), counts) in h.series.iter().zip(&c) {
        let col = color(*ci);
        ch.draw_series(counts.iter().enumerate().map(|(i, &k)| {
            let x = lo + w * i as f64;
            Rectangle::new([(x, 0.0), (x + w, k as f64)], col.mix(0.45).filled())
        }))
        .map_err(err)?
        .label(label.as_str())
        .legend(move |(x, y)| {
            Rectangle::new([(x + 2, y - 5), (x + 18, y + 5)], col.mix(0.6).filled())
        });
    }
    ch.configure_series_labels()
        .position(histogram_corner(&c))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .draw()
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// The upper corner whose third of the bins is lower (upper right on a tie): where the legend
/// covers the fewest bars.
fn histogram_corner(counts: &[Vec<usize>]) -> SeriesLabelPosition {
    let n = counts.iter().map(Vec::len).max().unwrap_or(0);
    let third = n.div_ceil(3);
    let tallest = |r: std::ops::Range<usize>| {
        counts
            .iter()
            .flat_map(|c| c[r.clone()].iter().copied())
            .max()
            .unwrap_or(0)
    };
    if tallest(0..third) < tallest(n - third..n) {
        SeriesLabelPosition::UpperLeft
    } else {
        SeriesLabelPosition::UpperRight
    }
}

/// PNG bytes of a `width × height` RGB buffer (the encoder is deterministic: same pixels, same
/// bytes).
pub fn png_bytes(width: u32, height: u32, rgb: Vec<u8>) -> Result<Vec<u8>> {
    let img = image::RgbImage::from_raw(width, height, rgb)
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
        png: png_bytes(SIZE.0, SIZE.1, rgb)?,
        svg: Some(svg),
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

    fn series(label: &str, points: Vec<(f64, f64)>, mark: Mark, color: usize) -> Series {
        Series {
            label: label.into(),
            points,
            mark,
            color,
            marker: None,
        }
    }

    fn chart(series: Vec<Series>) -> Chart {
        Chart {
            name: "t".into(),
            title: "Test chart".into(),
            x_label: "x (mm)".into(),
            y_label: "y (mm)".into(),
            series,
            equal_aspect: false,
            log_y: false,
            integer_x: false,
        }
    }

    fn mixed() -> Chart {
        let mut c = chart(vec![
            series(
                "line",
                (0..20)
                    .map(|i| (i as f64, (i as f64 * 0.3).sin()))
                    .collect(),
                Mark::Line,
                0,
            ),
            series("dots", vec![(1.0, 0.5), (2.0, -0.5)], Mark::Points, 1),
            series(
                "",
                vec![(0.0, 0.0), (5.0, 0.0), (5.0, 1.0)],
                Mark::Polygon,
                2,
            ),
        ]);
        c.equal_aspect = true;
        c
    }

    #[test]
    fn chart_renders_png_and_svg_deterministically() {
        let a = render_chart(&mixed()).unwrap();
        assert!(a.png.starts_with(&[0x89, b'P', b'N', b'G']));
        let svg = a.svg.as_deref().unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("Test chart"));
        let b = render_chart(&mixed()).unwrap();
        assert_eq!(a, b);
        let mut c = mixed();
        c.log_y = true;
        c.integer_x = true;
        c.equal_aspect = false;
        c.series[0].points = vec![(1.0, 10.0), (2.0, 0.7), (3.0, 0.07)];
        c.series[0].marker = Some(Shape::Square);
        assert!(render_chart(&c).unwrap().svg.unwrap().contains("<svg"));
    }

    #[test]
    fn integer_ticks_are_integers_and_few() {
        assert_eq!(
            integer_ticks(0.75, 6.25, 12),
            [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
        );
        assert_eq!(integer_ticks(0.0, 4.0, 3), [0.0, 2.0, 4.0]);
        let t = integer_ticks(-3.0, 830.0, 10);
        assert!(t.len() <= 10 && t.len() >= 4, "{t:?}");
        assert!(t.iter().all(|v| v.fract() == 0.0), "{t:?}");
        assert_eq!(t[1] - t[0], 100.0);
        assert!(integer_ticks(0.2, 0.8, 5).is_empty());
    }

    /// The bounding box (x0, y0, x1, y1) of the pixels near `c`, in a PNG.
    fn bbox_of(png: &[u8], c: [u8; 3]) -> Option<(u32, u32, u32, u32)> {
        let img = image::load_from_memory(png).unwrap().to_rgb8();
        let near = |p: [u8; 3]| (0..3).all(|k| (i32::from(p[k]) - i32::from(c[k])).abs() < 30);
        let mut b: Option<(u32, u32, u32, u32)> = None;
        for (x, y, p) in img.enumerate_pixels() {
            if near(p.0) {
                let o = b.get_or_insert((x, y, x, y));
                *o = (o.0.min(x), o.1.min(y), o.2.max(x), o.3.max(y));
            }
        }
        b
    }

    /// The legend mark of a series whose points are all NaN: nothing of it is plotted, so its
    /// colour marks only the legend.
    fn legend_bbox(mark: Mark, marker: Option<Shape>) -> (u32, u32) {
        let mut s = series(
            "only in the legend",
            vec![(f64::NAN, f64::NAN)],
            mark,
            palette::NLPCA,
        );
        s.marker = marker;
        let f = render_chart(&chart(vec![s])).unwrap();
        let (x0, y0, x1, y1) =
            bbox_of(&f.png, palette::rgb(palette::NLPCA)).expect("a legend mark");
        (x1 - x0 + 1, y1 - y0 + 1)
    }

    #[test]
    fn legend_marks_match_what_is_drawn() {
        let (w, h) = legend_bbox(Mark::Line, None);
        assert!(w >= 18 && h <= 3, "a line is long and thin: {w} x {h}");
        let (w, h) = legend_bbox(Mark::Points, None);
        assert!(
            (6..=11).contains(&w) && (6..=11).contains(&h),
            "a dot: {w} x {h}"
        );
        let (w, h) = legend_bbox(Mark::Line, Some(Shape::Square));
        assert!(
            w >= 18 && (8..=11).contains(&h),
            "a line with a square on it: {w} x {h}"
        );
        let (w, h) = legend_bbox(Mark::Bars, None);
        assert!(w >= 14 && h >= 9, "a swatch for bars: {w} x {h}");
    }

    #[test]
    fn tick_labels_have_the_decimals_they_need() {
        assert_eq!(tick_text(-50.0), "-50");
        assert_eq!(tick_text(0.30000000000000004), "0.3");
        assert_eq!(tick_text(-0.0), "0");
        assert_eq!(tick_text(2.5), "2.5");
        assert_eq!(tick_text(0.001), "0.001");
    }

    #[test]
    fn the_legend_goes_to_the_emptiest_corner() {
        // Data fill the upper right: the legend goes to the upper left.
        let pts: Vec<(f64, f64)> = (0..50)
            .map(|i| (8.0 + 0.04 * f64::from(i), 9.0 + 0.02 * f64::from(i)))
            .chain([(0.0, 0.0), (10.0, 0.0)])
            .collect();
        let c = chart(vec![series("dots", pts, Mark::Points, 0)]);
        let ((x0, x1), (y0, y1)) = bounds(&c.series);
        assert!(matches!(
            legend_corner(&c, (x0, x1), (y0, y1)),
            SeriesLabelPosition::UpperLeft
        ));
        // A line through the upper left and upper right: the legend goes below.
        let line = vec![(0.0, 10.0), (5.0, 10.0), (10.0, 10.0), (10.0, 0.0)];
        let c = chart(vec![series("line", line, Mark::Line, 0)]);
        let ((x0, x1), (y0, y1)) = bounds(&c.series);
        assert!(matches!(
            legend_corner(&c, (x0, x1), (y0, y1)),
            SeriesLabelPosition::LowerLeft
        ));
        // Histograms: the legend sits over the lower third of the bins.
        assert!(matches!(
            histogram_corner(&[vec![1, 1, 9, 9, 9, 9]]),
            SeriesLabelPosition::UpperLeft
        ));
        assert!(matches!(
            histogram_corner(&[vec![9, 9, 1, 1, 1, 1]]),
            SeriesLabelPosition::UpperRight
        ));
    }

    #[test]
    fn a_series_that_jumps_up_and_down_stays_inside_the_plot() {
        // Hundreds of frames a pixel apart, every other one 40 up: sharp turns everywhere.
        let pts: Vec<(f64, f64)> = (0..800)
            .map(|i| (f64::from(i), if i % 2 == 0 { 1.0 } else { 41.0 }))
            .collect();
        for mark in [Mark::Line, Mark::Dashed] {
            let c = chart(vec![series("", pts.clone(), mark, palette::NLPCA)]);
            let f = render_chart(&c).unwrap();
            let (_, y0, _, y1) = bbox_of(&f.png, palette::rgb(palette::NLPCA)).unwrap();
            assert!(
                y0 > 30 && y1 < SIZE.1 - 40,
                "{mark:?}: strokes from y = {y0} to {y1} leave the plot"
            );
        }
        // Dashes run on across vertices: 13 px periods, 8 of them drawn.
        let d = dash_pieces(
            &[(0.0, 0.0), (10.0, 0.0), (26.0, 0.0)],
            |p| (p.0 as i32, 0),
            (8.0, 5.0),
        );
        assert_eq!(d, [[(0.0, 0.0), (8.0, 0.0)], [(13.0, 0.0), (21.0, 0.0)]]);
    }

    #[test]
    fn histogram_counts_every_value_once() {
        let h = Histogram {
            name: "h".into(),
            title: "errors".into(),
            x_label: "mm".into(),
            series: vec![
                ("a".into(), vec![0.1, 0.2, 0.9, 1.0], palette::PCA),
                ("b".into(), vec![0.5], palette::NLPCA),
            ],
            bins: 4,
        };
        let c = counts(&h);
        assert_eq!(c[0].iter().sum::<usize>(), 4);
        assert_eq!(c[0], vec![2, 0, 0, 2]);
        assert_eq!(c[1], vec![0, 0, 1, 0]);
        let f = render_histogram(&h).unwrap();
        assert!(f.png.len() > 1000 && f.svg.unwrap().contains("errors"));
    }
}
