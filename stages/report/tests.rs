//! Pixel checks of the report's plots of the bounds (Fig. 7) and of synthesis (Fig. 13), drawn
//! by the functions the report uses (the jaw pictures have theirs in `jaw_figures`, the plot
//! primitives in `jawkit_report`).

use jawkit_report::palette::{self, Rgb};
use jawkit_report::{render_chart, render_histogram};

use super::{fig7_chart, fig13_histogram};

/// The pixels of a PNG within `tol` of colour `c` in every channel.
fn pixels_of(png: &[u8], c: Rgb, tol: u8) -> Vec<(u32, u32)> {
    let img = image::load_from_memory(png).unwrap().to_rgb8();
    img.enumerate_pixels()
        .filter(|(_, _, p)| (0..3).all(|k| p.0[k].abs_diff(c[k]) <= tol))
        .map(|(x, y, _)| (x, y))
        .collect()
}

/// `c` drawn at opacity `a` over white, as plotters mixes it.
fn over_white(c: Rgb, a: f64) -> Rgb {
    c.map(|v| (f64::from(v) * a + 255.0 * (1.0 - a)).round() as u8)
}

/// How often the SVG has a text element reading exactly `text` (plotters writes the text on a
/// line of its own).
fn texts(svg: &str, text: &str) -> usize {
    svg.matches(&format!(">\n{text}\n</text>")).count()
        + svg.matches(&format!(">{text}</text>")).count()
}

fn mean_x(p: &[(u32, u32)]) -> f64 {
    p.iter().map(|q| f64::from(q.0)).sum::<f64>() / p.len() as f64
}

#[test]
fn fig7_draws_the_captured_parameters_inside_their_alpha_shape() {
    // A cluster of captured (d1, d2) in the lower left, and the shape's boundary around it.
    let points: Vec<(f64, f64)> = (0..25)
        .map(|i| (0.2 + 0.02 * f64::from(i % 5), -2.0 + 0.2 * f64::from(i / 5)))
        .collect();
    let boundary = vec![
        (0.1, -3.0),
        (0.4, -3.0),
        (0.4, -0.5),
        (0.1, -0.5),
        (0.1, -3.0),
    ];
    let corner = vec![(0.9, 2.5), (1.0, 2.5), (1.0, 3.0), (0.9, 2.5)];
    let c = fig7_chart("fig7a", "d2 (mm)", 0.3, points, vec![boundary, corner]);
    let f = render_chart(&c).unwrap();
    let grey = pixels_of(&f.png, palette::rgb(palette::CAPTURED), 10);
    let orange = pixels_of(&f.png, palette::rgb(palette::BOUNDS), 10);
    assert!(
        grey.len() > 25 && orange.len() > 50,
        "dots and lines are drawn"
    );
    // On the row through the dots, the boundary is on both sides of them.
    let row = grey[grey.len() / 2].1;
    let xs: Vec<u32> = grey.iter().filter(|p| p.1 == row).map(|p| p.0).collect();
    let (lo, hi) = (*xs.iter().min().unwrap(), *xs.iter().max().unwrap());
    let on_row: Vec<u32> = orange
        .iter()
        .filter(|p| p.1.abs_diff(row) <= 1)
        .map(|p| p.0)
        .collect();
    assert!(on_row.iter().any(|&x| x < lo), "boundary left of the dots");
    assert!(on_row.iter().any(|&x| x > hi), "boundary right of the dots");
    // Both entries of the legend, and the second loop is not listed again.
    let svg = f.svg.unwrap();
    assert_eq!(texts(&svg, "alpha shape"), 1, "one legend entry per kind");
    assert_eq!(texts(&svg, "captured poses"), 1);
}

#[test]
fn fig13_draws_the_bounded_poses_nearer_the_captured_ones() {
    // With the bounds the synthesised poses are near the captured ones; without, far.
    let with: Vec<f64> = (0..200).map(|i| 0.2 + 0.004 * f64::from(i)).collect();
    let without: Vec<f64> = (0..200).map(|i| 2.0 + 0.01 * f64::from(i)).collect();
    let f = render_histogram(&fig13_histogram(with, without)).unwrap();
    let bars = |c: usize| pixels_of(&f.png, over_white(palette::rgb(c), 0.45), 6);
    let (green, blue) = (bars(palette::FINAL), bars(palette::UNBOUNDED));
    assert!(
        green.len() > 500 && blue.len() > 500,
        "both histograms are drawn"
    );
    assert!(
        mean_x(&green) + 100.0 < mean_x(&blue),
        "the bounded poses' bars are left of (nearer than) the unbounded ones"
    );
    let svg = f.svg.unwrap();
    assert!(texts(&svg, "with bounds") == 1 && texts(&svg, "without bounds") == 1);
    assert_eq!(texts(&svg, "poses"), 1, "the y axis counts poses");
}
