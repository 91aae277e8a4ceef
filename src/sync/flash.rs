//! Finding flashes (lights switched off, then on again) in a series of mean frame intensities,
//! with the sub-frame times of both edges.
//!
//! **Time convention.** Frame `j` of a camera is exposed over `[j, j + 1)` of that camera's
//! time, measured in frames (a full-period exposure, as video cameras with a 360° shutter
//! approximately do). An edge at time `t` inside frame `floor(t)` leaves that frame partly lit:
//! its intensity is `dark + (lit - dark) · f` with `f` the lit fraction of its exposure.
//!
//! **Edge time from partial exposure.** Let the lights go off at `t_d`, and let frames `a-1`
//! and `a` be the last frame above and the first frame below the half-way level. The lit time in
//! `[a-1, a+1)` is `t_d - (a-1)`, and it is also `f_{a-1} + f_a`; so `t_d = a - 1 + f_{a-1} + f_a`,
//! whichever of the two frames the edge fell in, and exactly `a` when it fell on the boundary.
//! Likewise the rise at `t_r`, after the last dark frame `b`: `t_r = b + 2 - f_b - f_{b+1}`. The
//! lit fraction `f = (I - dark) / (lit - dark)` uses levels measured next to each edge (lit from
//! a few frames before the drop / after the rise, dark from the inside of the flash), so a slow
//! drift of the scene brightness does not bias it. Fractions are not clamped: clamping a fully
//! lit frame's noisy `f ≈ 1` would bias the edge time.
//!
//! **Robustness.** The lit/dark threshold comes from a two-level (2-means on medians) split of
//! the series; a dip counts as a flash only when its depth is many times the frame-to-frame
//! noise (robust MAD estimate) and a fair fraction of the lit level, and when both edges are
//! sharp (the frames just outside the transition windows are at the lit / dark levels). A slow
//! darkening of the scene, or a flash cut off by the start or end of the recording, is rejected
//! with a reason. The lights must stay off for at least two frames so that the two edges fall
//! in separate windows, and be on for most of the recording (the lit level starts from the
//! median of the series).

use serde::Serialize;

/// One flash: when the lights went off and came back on, in the camera's own frame time.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Flash {
    /// Time (frames) at which the lights went off.
    pub drop: f64,
    /// Time (frames) at which the lights came back on.
    pub rise: f64,
    /// Mean intensity with lights on, next to the drop.
    pub lit: f64,
    /// Mean intensity with lights off.
    pub dark: f64,
}

impl Flash {
    /// How long the lights were off (frames).
    pub fn duration(&self) -> f64 {
        self.rise - self.drop
    }
}

/// A dark stretch that was not accepted as a flash.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Rejected {
    /// First frame below the threshold.
    pub first: usize,
    /// Last frame below the threshold.
    pub last: usize,
    /// Why it is not a flash.
    pub reason: String,
}

/// Tuning of the flash detector; the defaults suit real and synthetic captures.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlashParams {
    /// The lit–dark difference must exceed this many noise standard deviations.
    pub min_contrast_sigma: f64,
    /// The lit–dark difference must exceed this fraction of the lit level.
    pub min_relative_drop: f64,
    /// Largest deviation (as a lit fraction) of the frames just outside a transition window
    /// from their expected level; larger means a slow change, not a switched light.
    pub sharpness_tolerance: f64,
    /// How many frames either side of a flash measure the lit level.
    pub level_window: usize,
}

impl Default for FlashParams {
    fn default() -> Self {
        Self {
            min_contrast_sigma: 12.0,
            min_relative_drop: 0.05,
            sharpness_tolerance: 0.25,
            level_window: 6,
        }
    }
}

/// Everything the detector found in one series.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FlashAnalysis {
    /// Accepted flashes, in time order.
    pub flashes: Vec<Flash>,
    /// Dark stretches that are not flashes, with the reason.
    pub rejected: Vec<Rejected>,
    /// Robust frame-to-frame noise standard deviation of the series.
    pub noise: f64,
    /// Lit level of the two-level split.
    pub lit: f64,
    /// Dark level of the two-level split (the series minimum if there is no dark stretch).
    pub dark: f64,
    /// Number of frames.
    pub frames: usize,
}

impl FlashAnalysis {
    /// A one-line account of why no flash was found (for error messages).
    pub fn explain(&self) -> String {
        let mut s = format!(
            "{} frames, lit level {:.2}, lowest {:.2}, noise {:.3}",
            self.frames, self.lit, self.dark, self.noise
        );
        if self.rejected.is_empty() {
            s.push_str("; no dark stretch deep enough to be lights off");
        }
        for r in &self.rejected {
            s.push_str(&format!(
                "; frames {}..={} rejected: {}",
                r.first, r.last, r.reason
            ));
        }
        s
    }
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Robust standard deviation of the frame-to-frame noise (MAD of first differences / √2).
pub fn noise_sigma(series: &[f64]) -> f64 {
    let mut d: Vec<f64> = series.windows(2).map(|w| (w[1] - w[0]).abs()).collect();
    if d.is_empty() {
        return 0.0;
    }
    1.4826 * median(&mut d) / std::f64::consts::SQRT_2
}

/// Finds the flashes of a series with the default parameters.
pub fn find_flashes(series: &[f64]) -> Vec<Flash> {
    analyse_series(series, &FlashParams::default()).flashes
}

/// Finds the flashes of a series and reports what it rejected and why.
pub fn analyse_series(series: &[f64], params: &FlashParams) -> FlashAnalysis {
    let n = series.len();
    let scale = series.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let noise = noise_sigma(series).max(1e-9 * scale).max(1e-12);
    let mut all: Vec<f64> = series.to_vec();
    let lit = median(&mut all);
    let dark = series.iter().copied().fold(f64::INFINITY, f64::min);
    let mut analysis = FlashAnalysis {
        flashes: vec![],
        rejected: vec![],
        noise,
        lit,
        dark,
        frames: n,
    };
    if n < 4 || !(lit - dark).is_finite() {
        return analysis;
    }
    let mut detector = Detector {
        series,
        params,
        noise,
        threshold: 0.5 * (lit + dark),
        lit,
        global_dark: dark,
    };
    if !detector.deep_enough(lit, dark) {
        return analysis;
    }
    let dark = detector.split_levels(dark);
    analysis.lit = detector.lit;
    analysis.dark = dark;
    if !detector.deep_enough(detector.lit, dark) {
        return analysis;
    }
    let runs = detector.dark_runs();
    detector.global_dark = detector.inside_dark_level(&runs).unwrap_or(dark);
    for &(a, b) in &runs {
        match detector.judge_run(a, b) {
            Ok(flash) => analysis.flashes.push(flash),
            Err(reason) => analysis.rejected.push(Rejected {
                first: a,
                last: b,
                reason,
            }),
        }
    }
    analysis
}

/// The state of one series' analysis once its noise and levels are known.
struct Detector<'a> {
    series: &'a [f64],
    params: &'a FlashParams,
    /// Robust frame-to-frame noise standard deviation.
    noise: f64,
    /// Intensity at or below which a frame counts as dark.
    threshold: f64,
    /// Lit level of the two-level split.
    lit: f64,
    /// Camera-wide dark level, used for flashes too short to have an inside.
    global_dark: f64,
}

impl Detector<'_> {
    /// Whether a lit/dark pair is far enough apart, in noise and relative to the lit level.
    fn deep_enough(&self, lit: f64, dark: f64) -> bool {
        lit - dark >= self.params.min_contrast_sigma * self.noise
            && lit - dark >= self.params.min_relative_drop * lit.abs()
    }

    fn is_dark(&self, j: usize) -> bool {
        self.series[j] <= self.threshold
    }

    /// Two-level split: medians of the two sides of the mid level, iterated. Sets `lit` and
    /// `threshold`, and returns the dark level.
    fn split_levels(&mut self, mut dark: f64) -> f64 {
        for _ in 0..20 {
            let threshold = self.threshold;
            let mut hi: Vec<f64> = self
                .series
                .iter()
                .copied()
                .filter(|&v| v > threshold)
                .collect();
            let mut lo: Vec<f64> = self
                .series
                .iter()
                .copied()
                .filter(|&v| v <= threshold)
                .collect();
            if hi.is_empty() || lo.is_empty() {
                break;
            }
            let (h, l) = (median(&mut hi), median(&mut lo));
            let t = 0.5 * (h + l);
            (self.lit, dark) = (h, l);
            if t == threshold {
                break;
            }
            self.threshold = t;
        }
        dark
    }

    /// Runs `(first, last)` of consecutive dark frames.
    fn dark_runs(&self) -> Vec<(usize, usize)> {
        let n = self.series.len();
        let mut runs = Vec::new();
        let mut j = 0;
        while j < n {
            if self.is_dark(j) {
                let a = j;
                while j + 1 < n && self.is_dark(j + 1) {
                    j += 1;
                }
                runs.push((a, j));
            }
            j += 1;
        }
        runs
    }

    /// Camera-wide dark level from the insides of the runs (frames not next to an edge);
    /// `None` when no run has an inside.
    fn inside_dark_level(&self, runs: &[(usize, usize)]) -> Option<f64> {
        let mut inside: Vec<f64> = runs
            .iter()
            .filter(|(a, b)| b > a)
            .flat_map(|&(a, b)| (a + 1)..b)
            .map(|j| self.series[j])
            .collect();
        (!inside.is_empty()).then(|| median(&mut inside))
    }

    /// Median of the lit frames of `range` (clipped to the series), if any.
    fn lit_level(&self, range: std::ops::Range<isize>) -> Option<f64> {
        let n = self.series.len();
        let mut v: Vec<f64> = range
            .filter(|&j| j >= 0 && (j as usize) < n && !self.is_dark(j as usize))
            .map(|j| self.series[j as usize])
            .collect();
        (!v.is_empty()).then(|| median(&mut v))
    }

    /// Accepts the dark run `a..=b` as a flash with its edge times, or says why not.
    fn judge_run(&self, a: usize, b: usize) -> Result<Flash, String> {
        let n = self.series.len();
        if a == 0 || b == n - 1 {
            let which = if a == 0 { "start" } else { "end" };
            return Err(format!("cut off by the {which} of the recording"));
        }
        if a == b {
            return Err(
                "a single dark frame: lights off under two frames, the edges cannot be separated"
                    .into(),
            );
        }
        let (lit_before, lit_after, d) = self.flash_levels(a, b);
        if !self.deep_enough(lit_before, d) || !self.deep_enough(lit_after, d) {
            let noise = self.noise;
            return Err(format!(
                "too shallow (lit {lit_before:.2} / {lit_after:.2}, dark {d:.2}, noise {noise:.3})"
            ));
        }
        let edges = Edges {
            series: self.series,
            lit_before,
            lit_after,
            dark: d,
        };
        let tol = self
            .params
            .sharpness_tolerance
            .max(4.0 * self.noise / (lit_before - d).min(lit_after - d));
        let slow = edges.slow_frames(a, b, tol);
        if !slow.is_empty() {
            return Err(format!(
                "the intensity changes gradually, not a switched light ({})",
                slow.join("; ")
            ));
        }
        Ok(edges.flash(a, b))
    }

    /// Lit levels before the drop and after the rise, and the dark level, of the run `a..=b`
    /// (`0 < a < b < n - 1`).
    fn flash_levels(&self, a: usize, b: usize) -> (f64, f64, f64) {
        let k = self.params.level_window as isize;
        let (ai, bi) = (a as isize, b as isize);
        let lit_before = self
            .lit_level(ai - 2 - k..ai - 2)
            .or_else(|| self.lit_level(ai - 2..ai - 1))
            .unwrap_or(self.lit);
        let lit_after = self
            .lit_level(bi + 3..bi + 3 + k)
            .or_else(|| self.lit_level(bi + 2..bi + 3))
            .unwrap_or(self.lit);
        let d = if b - a >= 2 {
            let mut v: Vec<f64> = ((a + 1)..b).map(|j| self.series[j]).collect();
            median(&mut v)
        } else {
            self.global_dark
        };
        (lit_before, lit_after, d)
    }
}

/// The levels beside one flash, which turn intensities into lit fractions.
struct Edges<'a> {
    series: &'a [f64],
    lit_before: f64,
    lit_after: f64,
    dark: f64,
}

impl Edges<'_> {
    /// Lit fraction of frame `j` against the level before the drop.
    fn f_drop(&self, j: usize) -> f64 {
        (self.series[j] - self.dark) / (self.lit_before - self.dark)
    }

    /// Lit fraction of frame `j` against the level after the rise.
    fn f_rise(&self, j: usize) -> f64 {
        (self.series[j] - self.dark) / (self.lit_after - self.dark)
    }

    /// Sharpness: the frame before the drop window is lit, after the rise window is lit, and
    /// the frames just inside the flash (outside the windows) are dark. Returns a description
    /// of each frame off its level by more than `tol`.
    fn slow_frames(&self, a: usize, b: usize, tol: f64) -> Vec<String> {
        let n = self.series.len();
        let mut slow = Vec::new();
        if a >= 2 && (self.f_drop(a - 2) - 1.0).abs() > tol {
            slow.push(format!(
                "frame {} is at lit fraction {:.2} before the drop",
                a - 2,
                self.f_drop(a - 2)
            ));
        }
        if b + 2 < n && (self.f_rise(b + 2) - 1.0).abs() > tol {
            slow.push(format!(
                "frame {} is at lit fraction {:.2} after the rise",
                b + 2,
                self.f_rise(b + 2)
            ));
        }
        if a + 1 < b && self.f_drop(a + 1).abs() > tol {
            slow.push(format!(
                "frame {} is at lit fraction {:.2} after the drop",
                a + 1,
                self.f_drop(a + 1)
            ));
        }
        if b > a + 2 && self.f_rise(b - 1).abs() > tol {
            slow.push(format!(
                "frame {} is at lit fraction {:.2} before the rise",
                b - 1,
                self.f_rise(b - 1)
            ));
        }
        slow
    }

    /// The flash of the run `a..=b` with its edge times from partial exposure.
    fn flash(&self, a: usize, b: usize) -> Flash {
        let drop = ((a - 1) as f64 + self.f_drop(a - 1) + self.f_drop(a))
            .clamp((a - 1) as f64, (a + 1) as f64);
        let rise =
            ((b + 2) as f64 - self.f_rise(b) - self.f_rise(b + 1)).clamp(b as f64, (b + 2) as f64);
        Flash {
            drop,
            rise,
            lit: self.lit_before,
            dark: self.dark,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Box-exposure rendering of lights-off intervals `[off, on)` in camera time.
    pub(crate) fn render(n: usize, offs: &[(f64, f64)], lit: f64, dark: f64) -> Vec<f64> {
        (0..n)
            .map(|j| {
                let (s, e) = (j as f64, j as f64 + 1.0);
                let off: f64 = offs
                    .iter()
                    .map(|&(a, b)| (e.min(b) - s.max(a)).max(0.0))
                    .sum();
                dark + (lit - dark) * (1.0 - off)
            })
            .collect()
    }

    #[test]
    fn noiseless_edges_are_exact_in_every_position() {
        for &(off, on) in &[
            (20.0, 30.0),
            (20.3, 30.8),
            (20.7, 25.1),
            (20.5, 22.5),
            (19.999, 23.0),
        ] {
            let s = render(60, &[(off, on)], 120.0, 30.0);
            let f = find_flashes(&s);
            assert_eq!(
                f.len(),
                1,
                "{off} {on}: {:?}",
                analyse_series(&s, &FlashParams::default())
            );
            assert!((f[0].drop - off).abs() < 1e-9, "{off}: {}", f[0].drop);
            assert!((f[0].rise - on).abs() < 1e-9, "{on}: {}", f[0].rise);
            assert!((f[0].duration() - (on - off)).abs() < 1e-9);
        }
    }

    #[test]
    fn flat_series_has_no_flash() {
        let s: Vec<f64> = (0..50)
            .map(|i| 100.0 + 0.1 * ((i * 7919) % 13) as f64)
            .collect();
        let a = analyse_series(&s, &FlashParams::default());
        assert!(a.flashes.is_empty());
        assert!(a.explain().contains("no dark stretch"), "{}", a.explain());
    }

    #[test]
    fn slow_darkening_is_rejected() {
        // A 20-frame smooth dip to 40% (e.g. the mouth opening), not a switched light.
        let s: Vec<f64> = (0..80)
            .map(|i| {
                let x = (i as f64 - 40.0) / 10.0;
                100.0 - 60.0 * (-x * x).exp()
            })
            .collect();
        let a = analyse_series(&s, &FlashParams::default());
        assert!(a.flashes.is_empty(), "{:?}", a.flashes);
        assert!(
            a.rejected.iter().any(|r| r.reason.contains("gradually")),
            "{}",
            a.explain()
        );
    }

    #[test]
    fn flash_cut_off_by_recording_start_is_ignored() {
        let s = render(40, &[(-3.0, 2.4), (15.2, 21.6)], 100.0, 10.0);
        let a = analyse_series(&s, &FlashParams::default());
        assert_eq!(a.flashes.len(), 1);
        assert!((a.flashes[0].drop - 15.2).abs() < 1e-9);
        assert!(a.rejected[0].reason.contains("start"), "{}", a.explain());
    }

    #[test]
    fn one_dark_frame_is_rejected_with_reason() {
        let s = render(40, &[(15.0, 16.0)], 100.0, 10.0);
        let a = analyse_series(&s, &FlashParams::default());
        assert!(a.flashes.is_empty());
        assert!(a.explain().contains("single dark frame"), "{}", a.explain());
    }

    #[test]
    fn noise_sigma_of_alternating_noise() {
        // ±1 alternating: differences all 2 → sigma 1.4826*2/√2.
        let s: Vec<f64> = (0..100)
            .map(|i| if i % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        assert!((noise_sigma(&s) - 1.4826 * 2.0 / 2f64.sqrt()).abs() < 1e-12);
    }
}
