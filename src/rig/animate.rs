//! Keyframe animation (paper §5, Fig. 16): rig parameters at key times, interpolated per frame.
//!
//! KEYS.yaml reads `keys: [{t: 0.0, d: [d1, d2, d3]}, ...]` with times in seconds, strictly
//! increasing. The paper interpolates d linearly; [`Interpolation::Smooth`] is a cubic Hermite
//! curve through the keys with Catmull–Rom tangents (the neighbours' difference quotient; zero
//! at the first and last key, so the motion starts and stops at rest), which is C¹ where linear
//! interpolation has corners. Frames are at t₀ + i / fps up to the last key. A frame's d can
//! leave the bounds between two valid keys (the shapes are not convex, and a cubic overshoots),
//! so every frame is moved onto the bounds ([`crate::project`]) and the count is reported.

use anyhow::{Context, Result, bail};
use serde::Deserialize;

use crate::model::RigModel;
use crate::project::project;

/// One key of KEYS.yaml.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Key {
    /// Time (s).
    pub t: f64,
    /// Rig parameters.
    pub d: [f64; 3],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct KeysFile {
    keys: Vec<Key>,
}

/// How d goes from key to key.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Interpolation {
    /// Straight lines (the paper).
    Linear,
    /// Cubic Hermite with Catmull–Rom tangents (module docs).
    Smooth,
}

/// One animation frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    /// Frame number from 0.
    pub frame: i64,
    /// Time (s).
    pub t: f64,
    /// Rig parameters (valid).
    pub d: [f64; 3],
    /// Whether the interpolated d had to be moved onto the bounds.
    pub projected: bool,
}

/// Parses KEYS.yaml text; `what` names the file. Errors name the key (from 1) and its value:
/// no keys, a time or parameter that is not finite, times not strictly increasing.
pub fn parse_keys(text: &str, what: &str) -> Result<Vec<Key>> {
    let f: KeysFile = serde_norway::from_str(text)
        .with_context(|| format!("{what}: expected `keys: [{{t: 0.0, d: [d1, d2, d3]}}, ...]`"))?;
    check_keys(&f.keys, what)?;
    Ok(f.keys)
}

/// Fails unless `keys` can be interpolated: at least one, every value finite, times strictly
/// increasing; the error names the key (from 1) and its value, and `what` where they came
/// from.
pub fn check_keys(keys: &[Key], what: &str) -> Result<()> {
    if keys.is_empty() {
        bail!("{what}: `keys` is empty; give at least one key");
    }
    for (i, k) in keys.iter().enumerate() {
        if !k.t.is_finite() || k.d.iter().any(|v| !v.is_finite()) {
            bail!(
                "{what}: key {} (t = {}, d = {:?}) has a value that is not a finite number",
                i + 1,
                k.t,
                k.d
            );
        }
        if i > 0 {
            let p = keys[i - 1];
            if k.t == p.t {
                bail!(
                    "{what}: key {} has the same time t = {} as key {i}; times must increase strictly",
                    i + 1,
                    k.t
                );
            }
            if k.t < p.t {
                bail!(
                    "{what}: key {} (t = {}) comes before key {i} (t = {}); sort the keys by time",
                    i + 1,
                    k.t,
                    p.t
                );
            }
        }
    }
    Ok(())
}

/// The Catmull–Rom tangent of parameter `j` at key `i` (zero at the ends).
fn tangent(keys: &[Key], i: usize, j: usize) -> f64 {
    if i == 0 || i + 1 >= keys.len() {
        return 0.0;
    }
    (keys[i + 1].d[j] - keys[i - 1].d[j]) / (keys[i + 1].t - keys[i - 1].t)
}

/// d at time `t` (clamped to the keys' span).
pub fn interpolate(keys: &[Key], t: f64, how: Interpolation) -> [f64; 3] {
    let last = keys.len() - 1;
    if t <= keys[0].t || last == 0 {
        return keys[0].d;
    }
    if t >= keys[last].t {
        return keys[last].d;
    }
    let i = keys.partition_point(|k| k.t <= t) - 1;
    let (a, b) = (keys[i], keys[i + 1]);
    let h = b.t - a.t;
    let s = (t - a.t) / h;
    std::array::from_fn(|j| match how {
        Interpolation::Linear => a.d[j] + s * (b.d[j] - a.d[j]),
        Interpolation::Smooth => {
            let (s2, s3) = (s * s, s * s * s);
            (2.0 * s3 - 3.0 * s2 + 1.0) * a.d[j]
                + (s3 - 2.0 * s2 + s) * h * tangent(keys, i, j)
                + (-2.0 * s3 + 3.0 * s2) * b.d[j]
                + (s3 - s2) * h * tangent(keys, i + 1, j)
        }
    })
}

/// The frames at `fps` from the first key to the last, each on the bounds.
pub fn frames(m: &RigModel, keys: &[Key], fps: f64, how: Interpolation) -> Vec<Frame> {
    let (t0, t1) = (keys[0].t, keys[keys.len() - 1].t);
    let n = ((t1 - t0) * fps + 1e-9).floor() as i64 + 1;
    (0..n)
        .map(|i| {
            let t = t0 + i as f64 / fps;
            let d = interpolate(keys, t, how);
            let p = project(&m.region, d).unwrap_or(d);
            Frame {
                frame: i,
                t,
                d: p,
                projected: p != d,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn keys() -> Vec<Key> {
        parse_keys(
            "keys:\n  - {t: 0.0, d: [0.0, 0.0, 0.0]}\n  - {t: 1.0, d: [1.0, 2.0, -2.0]}\n  - {t: 3.0, d: [0.0, 4.0, 0.0]}\n",
            "k.yaml",
        )
        .unwrap()
    }

    #[test]
    fn linear_and_smooth_pass_through_the_keys() {
        let k = keys();
        for how in [Interpolation::Linear, Interpolation::Smooth] {
            for key in &k {
                let d = interpolate(&k, key.t, how);
                assert!(
                    (0..3).all(|j| (d[j] - key.d[j]).abs() < 1e-12),
                    "{how:?} {d:?}"
                );
            }
        }
        assert_eq!(
            interpolate(&k, 0.5, Interpolation::Linear),
            [0.5, 1.0, -1.0]
        );
        assert_eq!(
            interpolate(&k, 2.0, Interpolation::Linear),
            [0.5, 3.0, -1.0]
        );
        // Smooth: zero slope at the ends, the Catmull–Rom slope (4 − 0) / 3 of d2 at key 2.
        let s = |t: f64| interpolate(&k, t, Interpolation::Smooth)[1];
        let e = 1e-6;
        assert!(((s(e) - s(0.0)) / e).abs() < 1e-4);
        assert!(((s(1.0 + e) - s(1.0 - e)) / (2.0 * e) - 4.0 / 3.0).abs() < 1e-4);
    }

    #[test]
    fn bad_keys_are_named() {
        let e = parse_keys(
            "keys:\n  - {t: 1.0, d: [0, 0, 0]}\n  - {t: 0.5, d: [0, 0, 0]}\n",
            "k.yaml",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("key 2 (t = 0.5) comes before key 1 (t = 1)"),
            "{e}"
        );
        let e = parse_keys(
            "keys:\n  - {t: 1.0, d: [0, 0, 0]}\n  - {t: 1.0, d: [0, 1, 0]}\n",
            "k.yaml",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("key 2 has the same time t = 1 as key 1"), "{e}");
        let e = parse_keys("keys: []\n", "k.yaml").unwrap_err().to_string();
        assert!(e.contains("empty"), "{e}");
        let e = format!(
            "{:#}",
            parse_keys("keys:\n  - {t: 0, d: [0, 0]}\n", "k.yaml").unwrap_err()
        );
        assert!(e.contains("k.yaml") && e.contains("line 2"), "{e}");
    }
}
