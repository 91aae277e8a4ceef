//! The tables of `evaluation`: `errors`, `synthesis`, `paths`, `metrics`.
//!
//! - `errors`: model, frame, error_mm (largest mandible-vertex distance) per model and pose;
//! - `synthesis`: bounded, d1 d2 d3, nearest_frame, nearest_mm per synthesised pose;
//! - `paths`: figure, series, point, frame, t, x y z (upper-teeth frame, mm), gap (signed
//!   condyle distance to the eminence, mm, NaN where unknown): the points the report draws;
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
