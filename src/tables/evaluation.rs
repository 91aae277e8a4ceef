//! The tables of `evaluation`: `errors`, `synthesis`, `paths`, `metrics`.
//!
//! - `errors`: model, frame, error_mm (largest mandible-vertex distance) per model and pose;
//! - `synthesis`: bounded, d1 d2 d3, nearest_frame, nearest_mm per synthesised pose;
//! - `paths`: figure, series, point, frame, t, x y z (upper-teeth frame, mm), gap (signed
//!   condyle distance to the eminence, mm, NaN where unknown): the points the report draws;
//! - `figure_poses`: figure, series, t, frame, se(3) vector w1..w3 v1..v3 (the mandible in the
//!   upper-teeth frame), gap_left and gap_right (mm, NaN where unknown): the poses the report
//!   renders (the mandible at four values of each mode, the captured and reconstructed worst
//!   pose);
//! - `metrics`: key, value.

use std::collections::BTreeMap;

use anyhow::Result;
use glam::DVec3;
use jawkit_table::{Batch, TableBuilder, col_bool, col_f64, col_i64, col_str};

/// The `errors` table, built model by model.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Errors {
    /// Model name per row.
    pub model: Vec<String>,
    /// Frame per row.
    pub frame: Vec<i64>,
    /// Error (mm) per row.
    pub error_mm: Vec<f64>,
}

impl Errors {
    /// Adds one model's errors, one per frame.
    pub fn add(&mut self, name: &str, frames: &[i64], errs: Vec<f64>) {
        self.model
            .extend(std::iter::repeat_n(name.to_string(), errs.len()));
        self.frame.extend_from_slice(frames);
        self.error_mm.extend(errs);
    }

    /// Writes the table.
    pub fn write(&self) -> Result<Batch> {
        TableBuilder::new()
            .str("model", &self.model)
            .i64("frame", self.frame.clone())
            .f64("error_mm", self.error_mm.clone())
            .build()
    }
}

/// Reads `errors` as the errors of each model, in frame order.
pub fn read_errors(t: &Batch) -> Result<BTreeMap<String, Vec<f64>>> {
    let m = col_str(t, "model")?;
    let e = col_f64(t, "error_mm")?;
    let mut out: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for (m, e) in m.into_iter().zip(e) {
        out.entry(m).or_default().push(e);
    }
    Ok(out)
}

/// One synthesised pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SynthRow {
    /// Whether it was drawn within the bounds.
    pub bounded: bool,
    /// Its rig parameters.
    pub d: [f64; 3],
    /// The closest captured pose's frame.
    pub nearest_frame: i64,
    /// The distance to it (mm).
    pub nearest_mm: f64,
}

/// Writes `synthesis`.
pub fn write_synthesis(rows: &[SynthRow]) -> Result<Batch> {
    TableBuilder::new()
        .bool("bounded", rows.iter().map(|r| r.bounded).collect())
        .f64("d1", rows.iter().map(|r| r.d[0]).collect())
        .f64("d2", rows.iter().map(|r| r.d[1]).collect())
        .f64("d3", rows.iter().map(|r| r.d[2]).collect())
        .i64(
            "nearest_frame",
            rows.iter().map(|r| r.nearest_frame).collect(),
        )
        .f64("nearest_mm", rows.iter().map(|r| r.nearest_mm).collect())
        .build()
}

/// Reads `synthesis`.
pub fn read_synthesis(t: &Batch) -> Result<Vec<SynthRow>> {
    let b = col_bool(t, "bounded")?;
    let (d1, d2, d3) = (col_f64(t, "d1")?, col_f64(t, "d2")?, col_f64(t, "d3")?);
    let f = col_i64(t, "nearest_frame")?;
    let n = col_f64(t, "nearest_mm")?;
    Ok((0..b.len())
        .map(|i| SynthRow {
            bounded: b[i],
            d: [d1[i], d2[i], d3[i]],
            nearest_frame: f[i],
            nearest_mm: n[i],
        })
        .collect())
}

/// The `paths` table, column by column.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Paths {
    /// Figure (`fig5`, `fig6`, `fig12d`).
    pub figure: Vec<String>,
    /// Series within the figure.
    pub series: Vec<String>,
    /// Which point (`incisal`, `condyle_left`, `condyle_right`, `vertex`).
    pub point: Vec<String>,
    /// Frame (−1 for a point on a mode curve).
    pub frame: Vec<i64>,
    /// Mode parameter (or the error of the worst pose for `fig12d`).
    pub t: Vec<f64>,
    /// Position in the upper-teeth frame (mm).
    pub p: Vec<DVec3>,
    /// Signed condyle gap to the eminence (mm, NaN where unknown).
    pub gap: Vec<f64>,
}

/// Which rows of [`Paths`] a figure draws.
#[derive(Clone, Copy, Debug)]
pub struct Key<'a> {
    /// Figure.
    pub figure: &'a str,
    /// Series.
    pub series: &'a str,
    /// Point.
    pub point: &'a str,
}

/// A column of [`Paths`] a figure plots.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Axis {
    /// x (mm).
    X,
    /// y (mm).
    Y,
    /// z (mm).
    Z,
    /// The mode parameter.
    T,
    /// The condyle gap.
    Gap,
}

impl Paths {
    /// Adds one point.
    pub fn push(&mut self, k: Key<'_>, frame: i64, t: f64, p: DVec3, gap: f64) {
        self.figure.push(k.figure.into());
        self.series.push(k.series.into());
        self.point.push(k.point.into());
        self.frame.push(frame);
        self.t.push(t);
        self.p.push(p);
        self.gap.push(gap);
    }

    /// Writes the table.
    pub fn write(&self) -> Result<Batch> {
        TableBuilder::new()
            .str("figure", &self.figure)
            .str("series", &self.series)
            .str("point", &self.point)
            .i64("frame", self.frame.clone())
            .f64("t", self.t.clone())
            .f64("x", self.p.iter().map(|p| p.x).collect())
            .f64("y", self.p.iter().map(|p| p.y).collect())
            .f64("z", self.p.iter().map(|p| p.z).collect())
            .f64("gap", self.gap.clone())
            .meta("frame", "points in the upper-teeth frame, mm; gap: signed condyle distance to the eminence (mm)")
            .build()
    }

    /// Reads the table.
    pub fn read(t: &Batch) -> Result<Paths> {
        let (x, y, z) = (col_f64(t, "x")?, col_f64(t, "y")?, col_f64(t, "z")?);
        Ok(Paths {
            figure: col_str(t, "figure")?,
            series: col_str(t, "series")?,
            point: col_str(t, "point")?,
            frame: col_i64(t, "frame")?,
            t: col_f64(t, "t")?,
            p: (0..x.len()).map(|i| DVec3::new(x[i], y[i], z[i])).collect(),
            gap: col_f64(t, "gap")?,
        })
    }

    fn value(&self, i: usize, a: Axis) -> f64 {
        match a {
            Axis::X => self.p[i].x,
            Axis::Y => self.p[i].y,
            Axis::Z => self.p[i].z,
            Axis::T => self.t[i],
            Axis::Gap => self.gap[i],
        }
    }

    /// (a, b) of the rows of one key, in row order.
    pub fn select(&self, k: Key<'_>, a: Axis, b: Axis) -> Vec<(f64, f64)> {
        (0..self.t.len())
            .filter(|&i| {
                self.figure[i] == k.figure && self.series[i] == k.series && self.point[i] == k.point
            })
            .map(|i| (self.value(i, a), self.value(i, b)))
            .collect()
    }

    /// The frame of the first row of a figure.
    pub fn first_frame(&self, figure: &str) -> Option<i64> {
        self.frame
            .iter()
            .zip(&self.figure)
            .find(|(_, f)| *f == figure)
            .map(|(f, _)| *f)
    }
}

/// One pose the report renders: the mandible placed by `xi` in the upper-teeth frame.
#[derive(Clone, Debug, PartialEq)]
pub struct FigurePose {
    /// Figure (`fig5`, `fig6`, `fig12d`).
    pub figure: String,
    /// Series within it (`pca1`, `nlpca1`, `lateral`, `protrusive`, `captured`, `final`).
    pub series: String,
    /// The mode's parameter (the error of the pose, mm, for `fig12d`).
    pub t: f64,
    /// The captured frame (−1 for a pose on a mode).
    pub frame: i64,
    /// The relative pose as an se(3) vector (ω, v).
    pub xi: [f64; 6],
    /// Signed gaps of the left and right condyle centres to the eminence (mm, NaN unknown).
    pub gap: [f64; 2],
    /// The left and right condyle centres placed by the pose (upper-teeth frame, mm; NaN where
    /// the actor has no condyle landmarks).
    pub condyles: [DVec3; 2],
}

const XI_COLUMNS: [&str; 6] = ["w1", "w2", "w3", "v1", "v2", "v3"];

/// Writes `figure_poses`.
pub fn write_figure_poses(rows: &[FigurePose]) -> Result<Batch> {
    let mut b = TableBuilder::new()
        .str(
            "figure",
            &rows.iter().map(|r| r.figure.as_str()).collect::<Vec<_>>(),
        )
        .str(
            "series",
            &rows.iter().map(|r| r.series.as_str()).collect::<Vec<_>>(),
        )
        .f64("t", rows.iter().map(|r| r.t).collect())
        .i64("frame", rows.iter().map(|r| r.frame).collect());
    for (j, name) in XI_COLUMNS.iter().enumerate() {
        b = b.f64(name, rows.iter().map(|r| r.xi[j]).collect());
    }
    for (side, name) in ["left", "right"].iter().enumerate() {
        for (axis, a) in ["x", "y", "z"].iter().enumerate() {
            let v = rows
                .iter()
                .map(|r| r.condyles[side].to_array()[axis])
                .collect();
            b = b.f64(&format!("condyle_{name}_{a}"), v);
        }
    }
    b.f64("gap_left", rows.iter().map(|r| r.gap[0]).collect())
        .f64("gap_right", rows.iter().map(|r| r.gap[1]).collect())
        .meta(
            "frame",
            "relative mandible poses T_upper^-1 T_lower as se(3) (rad, mm); gaps in mm",
        )
        .build()
}

/// Reads `figure_poses`.
pub fn read_figure_poses(t: &Batch) -> Result<Vec<FigurePose>> {
    let (figure, series) = (col_str(t, "figure")?, col_str(t, "series")?);
    let (tt, frame) = (col_f64(t, "t")?, col_i64(t, "frame")?);
    let xi: Vec<Vec<f64>> = XI_COLUMNS
        .iter()
        .map(|c| col_f64(t, c))
        .collect::<Result<_>>()?;
    let (gl, gr) = (col_f64(t, "gap_left")?, col_f64(t, "gap_right")?);
    let mut c: Vec<Vec<f64>> = Vec::new();
    for name in ["left", "right"] {
        for a in ["x", "y", "z"] {
            c.push(col_f64(t, &format!("condyle_{name}_{a}"))?);
        }
    }
    let condyle =
        |side: usize, i: usize| DVec3::new(c[3 * side][i], c[3 * side + 1][i], c[3 * side + 2][i]);
    Ok((0..figure.len())
        .map(|i| FigurePose {
            figure: figure[i].clone(),
            series: series[i].clone(),
            t: tt[i],
            frame: frame[i],
            xi: std::array::from_fn(|j| xi[j][i]),
            gap: [gl[i], gr[i]],
            condyles: [condyle(0, i), condyle(1, i)],
        })
        .collect())
}

/// Writes `metrics`.
pub fn write_metrics(m: &[(String, f64)]) -> Result<Batch> {
    TableBuilder::new()
        .str("key", &m.iter().map(|m| m.0.as_str()).collect::<Vec<_>>())
        .f64("value", m.iter().map(|m| m.1).collect())
        .build()
}

/// Reads `metrics` by key.
pub fn read_metrics(t: &Batch) -> Result<BTreeMap<String, f64>> {
    Ok(col_str(t, "key")?
        .into_iter()
        .zip(col_f64(t, "value")?)
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_group_by_model_in_frame_order() {
        let mut e = Errors::default();
        e.add("pca-1", &[1, 2], vec![0.5, 0.7]);
        e.add("final", &[1, 2], vec![0.1, 0.2]);
        let m = read_errors(&e.write().unwrap()).unwrap();
        assert_eq!(m["pca-1"], [0.5, 0.7]);
        assert_eq!(m["final"], [0.1, 0.2]);
    }

    #[test]
    fn paths_round_trip_and_select_by_key() {
        let mut p = Paths::default();
        let k = Key {
            figure: "fig5",
            series: "pca1",
            point: "incisal",
        };
        p.push(k, -1, 0.5, DVec3::new(1.0, 2.0, 3.0), f64::NAN);
        p.push(
            Key {
                point: "condyle_left",
                ..k
            },
            7,
            0.5,
            DVec3::ZERO,
            0.25,
        );
        let back = Paths::read(&p.write().unwrap()).unwrap();
        assert_eq!(back.select(k, Axis::Y, Axis::Z), [(2.0, 3.0)]);
        assert_eq!(
            back.select(
                Key {
                    point: "condyle_left",
                    ..k
                },
                Axis::T,
                Axis::Gap
            ),
            [(0.5, 0.25)]
        );
        assert_eq!(back.first_frame("fig5"), Some(-1));
    }

    #[test]
    fn figure_poses_round_trip() {
        let rows = vec![
            FigurePose {
                figure: "fig5".into(),
                series: "pca1".into(),
                t: -0.5,
                frame: -1,
                xi: [0.1, 0.2, 0.3, 1.0, 2.0, 3.0],
                gap: [0.25, f64::NAN],
                condyles: [DVec3::new(50.0, 10.0, 20.0), DVec3::new(-50.0, 10.0, 20.0)],
            },
            FigurePose {
                figure: "fig12d".into(),
                series: "final".into(),
                t: 2.5,
                frame: 7,
                xi: [0.0; 6],
                gap: [f64::NAN; 2],
                condyles: [DVec3::NAN; 2],
            },
        ];
        let back = read_figure_poses(&write_figure_poses(&rows).unwrap()).unwrap();
        assert_eq!(back.len(), 2);
        assert_eq!(back[0].xi, rows[0].xi);
        assert_eq!(back[0].gap[0], 0.25);
        assert!(back[0].gap[1].is_nan());
        assert_eq!(back[1].frame, 7);
        assert_eq!(back[0].condyles, rows[0].condyles);
        assert!(back[1].condyles[1].x.is_nan());
        assert_eq!(back[1].series, "final");
    }

    #[test]
    fn synthesis_and_metrics_round_trip() {
        let rows = [SynthRow {
            bounded: true,
            d: [0.1, 0.2, 0.3],
            nearest_frame: 4,
            nearest_mm: 1.5,
        }];
        assert_eq!(
            read_synthesis(&write_synthesis(&rows).unwrap()).unwrap(),
            rows
        );
        let m = vec![("a.b".to_string(), 2.0)];
        assert_eq!(
            read_metrics(&write_metrics(&m).unwrap()).unwrap()["a.b"],
            2.0
        );
    }
}
