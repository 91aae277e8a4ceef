//! `se3` (written by `log`): frame, wx wy wz (rad), vx vy vz (mm) per relative pose.

use anyhow::{Result, bail};
use jawkit_model::Xi;
use jawkit_table::{Batch, TableBuilder, col_f64, col_i64};

/// The six columns of an se(3) vector, rotation first.
pub const COLUMNS: [&str; 6] = ["wx", "wy", "wz", "vx", "vy", "vz"];

/// The se(3) vectors of the captured frames.
#[derive(Clone, Debug, PartialEq)]
pub struct Se3 {
    /// Frame numbers.
    pub frames: Vec<i64>,
    /// One se(3) vector per frame.
    pub xs: Vec<Xi>,
}

/// Writes the table.
pub fn write(frames: &[i64], xs: &[Xi]) -> Result<Batch> {
    let mut b = TableBuilder::new().i64("frame", frames.to_vec());
    for (j, c) in COLUMNS.iter().enumerate() {
        b = b.f64(c, xs.iter().map(|x| x[j]).collect());
    }
    b.meta(
        "units",
        "wx wy wz: rotation vector (rad); vx vy vz: translational part (mm)",
    )
    .build()
}

/// Reads the table; an empty one is an error (no model can be fitted to it).
pub fn read(t: &Batch) -> Result<Se3> {
    let frames = col_i64(t, "frame")?;
    let cols: Vec<Vec<f64>> = COLUMNS
        .iter()
        .map(|c| col_f64(t, c))
        .collect::<Result<_>>()?;
    let xs: Vec<Xi> = (0..frames.len())
        .map(|i| std::array::from_fn(|j| cols[j][i]))
        .collect();
    if xs.is_empty() {
        bail!("the se(3) table has no rows");
    }
    Ok(Se3 { frames, xs })
}

/// The rows whose frame is in one of the inclusive ranges.
pub fn select(s: &Se3, ranges: &[(i64, i64)]) -> Se3 {
    let (frames, xs) = s
        .frames
        .iter()
        .zip(&s.xs)
        .filter(|(f, _)| ranges.iter().any(|(a, b)| *f >= a && *f <= b))
        .map(|(f, x)| (*f, *x))
        .unzip();
    Se3 { frames, xs }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_selects() {
        let xs = vec![[0.1, 0.2, 0.3, 1.0, 2.0, 3.0], [0.0; 6], [1.0; 6]];
        let s = read(&write(&[3, 4, 9], &xs).unwrap()).unwrap();
        assert_eq!(s.frames, [3, 4, 9]);
        assert_eq!(s.xs, xs);
        let sel = select(&s, &[(4, 9)]);
        assert_eq!(sel.frames, [4, 9]);
        assert_eq!(sel.xs, xs[1..]);
        assert!(read(&write(&[], &[]).unwrap()).is_err());
    }
}
