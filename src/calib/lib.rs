//! Checkerboard calibration of one camera, a stereo pair or a set of cameras (paper §5).
//!
//! The pipeline is OpenCV's, reimplemented so that results compare one to one with
//! `findChessboardCorners` + `cornerSubPix` + `calibrateCamera` / `stereoCalibrate`:
//!
//! - [`corners`]: inner corners of a `cols x rows` board, in OpenCV's order, sub-pixel;
//! - [`model`]: the pinhole + Brown–Conrady (k1, k2, p1, p2, k3) projection and its Jacobians;
//! - `intrinsics`: Zhang's closed-form start and Levenberg–Marquardt per camera;
//! - `extrinsics`: relative camera poses from shots sharing a name, then one bundle adjustment
//!   over every camera's intrinsics, the camera extrinsics (world = first camera) and the board
//!   poses;
//! - [`bundle`]: the sparse-aware Levenberg–Marquardt solver both use (public for diagnostics
//!   such as `examples/calib_sim_check.rs`, which holds some intrinsics at the truth).
//!
//! Besides OpenCV's outputs, the results carry per-view RMS with outlier views named, the
//! parameters' standard deviations (`σ² = RSS/(2N − p) · (JᵀJ)⁻¹`), and the views that were
//! rejected with the reason. Units: the board square in the caller's unit (mm in jawkit),
//! pixels with centres at integer coordinates.

#![warn(missing_docs)]

pub mod bundle;
pub mod corners;
pub mod coverage;
mod extrinsics;
mod intrinsics;
pub mod model;

pub use corners::{CornerError, CornerOptions, find_corners};
pub use extrinsics::{
    CalibratedCamera, CameraSetResult, CameraViews, ShotCorners, StereoPose, StereoResult,
    calibrate_camera_set, calibrate_camera_set_corners, calibrate_stereo,
};
pub use model::Intrinsics;

use glam::DVec3;
use image::GrayImage;
use rayon::prelude::*;
use serde::Serialize;

/// Minimum number of accepted views to calibrate one camera's intrinsics.
pub const MIN_VIEWS: usize = 3;

/// A view is named an outlier when its RMS exceeds this multiple of the camera's median.
pub const OUTLIER_FACTOR: f64 = 3.0;

/// Everything that stops a calibration, naming the image, camera or shot at fault.
#[derive(Debug, thiserror::Error)]
pub enum CalibError {
    /// The board was not accepted in a view.
    #[error("{path}: {reason}")]
    View {
        /// The image (or `camera/shot`).
        path: String,
        /// Why.
        reason: CornerError,
    },
    /// The images of one camera differ in size.
    #[error(
        "{path}: image is {got_w}x{got_h} but the camera's first image is {want_w}x{want_h}; every view of a camera must have the same size"
    )]
    SizeMismatch {
        /// The odd image.
        path: String,
        /// Its width.
        got_w: u32,
        /// Its height.
        got_h: u32,
        /// Expected width.
        want_w: u32,
        /// Expected height.
        want_h: u32,
    },
    /// Too few usable views for a camera.
    #[error(
        "{camera}: only {used} of {total} views show the whole board, at least {MIN_VIEWS} are needed; rejected: {rejected}"
    )]
    TooFewViews {
        /// The camera, e.g. `camera cam1` or `calibration images`.
        camera: String,
        /// Accepted views.
        used: usize,
        /// Views given.
        total: usize,
        /// The rejected views and reasons, `; `-separated.
        rejected: String,
    },
    /// The board's square side is not a positive number.
    #[error(
        "the board's square side is {square}: give the side of one square as a positive number (mm in a capture; its unit is the unit of the extrinsics)"
    )]
    BadSquare {
        /// The value given.
        square: f64,
    },
    /// The closed-form start failed (views degenerate, e.g. all fronto-parallel).
    #[error(
        "camera {camera}: the views do not determine the intrinsics (closed form failed); tilt the board differently between views"
    )]
    Degenerate {
        /// Camera name.
        camera: String,
    },
    /// A camera shares no shot with the cameras already placed.
    #[error(
        "camera {camera} shares no accepted checkerboard shot with camera {world} or any camera linked to it, so its pose is unknown; shots it saw alone: {alone}; add shots in which {camera} and another camera both see the whole board"
    )]
    Unlinked {
        /// Camera name.
        camera: String,
        /// The world camera.
        world: String,
        /// The shots it saw that no other camera saw.
        alone: String,
    },
    /// The stereo inputs are inconsistent.
    #[error("{0}")]
    Input(String),
}

/// A view that was not used, and why.
#[derive(Clone, Debug, Serialize)]
pub struct RejectedView {
    /// The image path, or `camera/shot` for in-memory views.
    pub view: String,
    /// The reason, human readable.
    pub reason: String,
}

/// One used view's fit.
#[derive(Clone, Debug, Serialize)]
pub struct ViewFit {
    /// The image path, or the shot name.
    pub view: String,
    /// RMS reprojection error of the view, px.
    pub rms: f64,
    /// True when `rms > OUTLIER_FACTOR × median` over the camera's views.
    pub outlier: bool,
}

/// Standard deviations of the intrinsics, px (distortion unitless).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct IntrinsicsStd {
    /// σ of fx.
    pub fx: f64,
    /// σ of fy.
    pub fy: f64,
    /// σ of cx.
    pub cx: f64,
    /// σ of cy.
    pub cy: f64,
    /// σ of (k1, k2, p1, p2, k3).
    pub dist: [f64; 5],
}

impl IntrinsicsStd {
    fn from_array(s: &[f64; 9]) -> Self {
        Self {
            fx: s[0],
            fy: s[1],
            cx: s[2],
            cy: s[3],
            dist: [s[4], s[5], s[6], s[7], s[8]],
        }
    }
}

/// The calibration of one camera, shaped like the CLI's JSON
/// (`rms, fx, fy, cx, cy, dist, views_used` plus details).
#[derive(Clone, Debug, Serialize)]
pub struct CalibrationResult {
    /// RMS reprojection error over all used corners, px (OpenCV's definition).
    pub rms: f64,
    /// Focal length x, px.
    pub fx: f64,
    /// Focal length y, px.
    pub fy: f64,
    /// Principal point x, px.
    pub cx: f64,
    /// Principal point y, px.
    pub cy: f64,
    /// Distortion (k1, k2, p1, p2, k3).
    pub dist: [f64; 5],
    /// Number of views used.
    pub views_used: usize,
    /// Image width, px.
    pub width: u32,
    /// Image height, px.
    pub height: u32,
    /// Standard deviations of the parameters.
    pub std: IntrinsicsStd,
    /// Per-view fit, in input order.
    pub views: Vec<ViewFit>,
    /// Names of the outlier views.
    pub outliers: Vec<String>,
    /// Views not used, with the reason.
    pub rejected: Vec<RejectedView>,
    /// Where the views cannot determine the intrinsics (too few distinct board orientations,
    /// too little tilt): what is wrong and what to shoot ([`coverage::view_set_defect`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub views_defect: Option<String>,
}

impl CalibrationResult {
    /// The intrinsics alone.
    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics {
            fx: self.fx,
            fy: self.fy,
            cx: self.cx,
            cy: self.cy,
            dist: self.dist,
        }
    }

    pub(crate) fn build(
        intr: Intrinsics,
        std: &[f64; 9],
        rss: f64,
        n_points: usize,
        size: (u32, u32),
        fits: Vec<(String, f64)>,
        rejected: Vec<RejectedView>,
    ) -> Self {
        let mut rms_sorted: Vec<f64> = fits.iter().map(|f| f.1).collect();
        rms_sorted.sort_by(|a, b| a.total_cmp(b));
        let median = rms_sorted.get(rms_sorted.len() / 2).copied().unwrap_or(0.0);
        let views: Vec<ViewFit> = fits
            .into_iter()
            .map(|(view, rms)| ViewFit {
                outlier: rms > OUTLIER_FACTOR * median && median > 0.0,
                view,
                rms,
            })
            .collect();
        let outliers = views
            .iter()
            .filter(|v| v.outlier)
            .map(|v| v.view.clone())
            .collect();
        Self {
            rms: (rss / n_points.max(1) as f64).sqrt(),
            fx: intr.fx,
            fy: intr.fy,
            cx: intr.cx,
            cy: intr.cy,
            dist: intr.dist,
            views_used: views.len(),
            width: size.0,
            height: size.1,
            std: IntrinsicsStd::from_array(std),
            views,
            outliers,
            rejected,
            views_defect: None,
        }
    }
}

/// Board corners in the board frame, OpenCV's order: `(i·square, j·square, 0)` for corner
/// `j·cols + i`.
pub fn board_points(cols: u32, rows: u32, square: f64) -> Vec<DVec3> {
    (0..rows)
        .flat_map(|j| (0..cols).map(move |i| DVec3::new(i as f64 * square, j as f64 * square, 0.0)))
        .collect()
}

/// Corner detection of many views in parallel (results in input order, so deterministic).
pub(crate) fn detect_all(
    images: &[(String, &GrayImage)],
    cols: u32,
    rows: u32,
) -> Vec<Result<Vec<[f64; 2]>, CornerError>> {
    let opts = CornerOptions::default();
    images
        .par_iter()
        .map(|(_, img)| find_corners(img, cols, rows, &opts))
        .collect()
}

/// Calibrates one camera from checkerboard images (`cols x rows` inner corners, `square` in
/// the unit wanted for the poses). Views where the whole board is not found are listed in
/// `rejected`; fewer than [`MIN_VIEWS`] accepted views is an error that lists the reasons.
///
/// Each view is `(name, image)`, the name (e.g. the file it was read from) labelling it in
/// messages; reading the images is the caller's job, since this crate reads no files.
pub fn calibrate_images(
    views: &[(String, GrayImage)],
    cols: u32,
    rows: u32,
    square: f64,
) -> Result<CalibrationResult, CalibError> {
    let named: Vec<(String, &GrayImage)> = views.iter().map(|(n, i)| (n.clone(), i)).collect();
    calibrate_gray("calibration images", &named, cols, rows, square)
}

/// Calibrates one camera from in-memory views (`(name, image)`); `camera` labels the
/// camera in error messages.
pub fn calibrate_gray(
    camera: &str,
    views: &[(String, &GrayImage)],
    cols: u32,
    rows: u32,
    square: f64,
) -> Result<CalibrationResult, CalibError> {
    if cols < 2 || rows < 2 {
        return Err(CalibError::View {
            path: camera.to_string(),
            reason: CornerError::BadBoardSize { cols, rows },
        });
    }
    if !(square.is_finite() && square > 0.0) {
        return Err(CalibError::BadSquare { square });
    }
    let (w, h) = check_sizes(views)?;
    let found = detect_all(views, cols, rows);
    let mut used_names = Vec::new();
    let mut used = Vec::new();
    let mut rejected = Vec::new();
    for ((name, _), r) in views.iter().zip(found) {
        match r {
            Ok(c) => {
                used_names.push(name.clone());
                used.push(c);
            }
            Err(e) => rejected.push(RejectedView {
                view: name.clone(),
                reason: e.to_string(),
            }),
        }
    }
    if used.len() < MIN_VIEWS {
        return Err(too_few(camera, used.len(), views.len(), &rejected));
    }
    let object = board_points(cols, rows, square);
    let single = intrinsics::calibrate_single(&object, &used, w, h).ok_or_else(|| {
        CalibError::Degenerate {
            camera: camera.to_string(),
        }
    })?;
    let fits = used_names
        .into_iter()
        .zip(single.per_view_rms.iter().copied())
        .collect();
    let mut result = CalibrationResult::build(
        single.intr,
        &single.solution.intr_std[0],
        single.solution.rss,
        single.solution.n_points,
        (w, h),
        fits,
        rejected,
    );
    result.views_defect = coverage::view_set_defect(&single.poses);
    Ok(result)
}

pub(crate) fn too_few(
    camera: &str,
    used: usize,
    total: usize,
    rejected: &[RejectedView],
) -> CalibError {
    CalibError::TooFewViews {
        camera: camera.to_string(),
        used,
        total,
        rejected: rejected
            .iter()
            .map(|r| format!("{}: {}", r.view, r.reason))
            .collect::<Vec<_>>()
            .join("; "),
    }
}

pub(crate) fn check_sizes(views: &[(String, &GrayImage)]) -> Result<(u32, u32), CalibError> {
    let Some((_, first)) = views.first() else {
        return Err(CalibError::Input("no images given".into()));
    };
    let (w, h) = first.dimensions();
    for (name, img) in views {
        if img.dimensions() != (w, h) {
            return Err(CalibError::SizeMismatch {
                path: name.clone(),
                got_w: img.width(),
                got_h: img.height(),
                want_w: w,
                want_h: h,
            });
        }
    }
    Ok((w, h))
}

#[cfg(test)]
pub(crate) mod testutil {
    use std::path::{Path, PathBuf};

    use image::GrayImage;

    /// Reads an image as 8-bit grey (tests only: the crate itself reads no files).
    pub fn read_gray(path: &Path) -> Result<GrayImage, image::ImageError> {
        image::open(path).map(|i| i.to_luma8())
    }

    /// Reads images as named views, each named by its path.
    pub fn load(paths: &[PathBuf]) -> Vec<(String, GrayImage)> {
        paths
            .iter()
            .map(|p| (p.display().to_string(), read_gray(p).unwrap()))
            .collect()
    }

    /// A file of this crate's `testdata/`.
    pub fn testdata(name: &str) -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("testdata")
            .join(name)
    }

    /// OpenCV's own calibration of its 13 left images (9x6 board, square 1), from the reference
    /// results listed in `../shared/data/README.md`: RMS (px).
    pub const OPENCV_LEFT_RMS: f64 = 0.196334638034;
    /// The same: fx, fy, cx, cy (px).
    pub const OPENCV_LEFT_INTRINSICS: [f64; 4] =
        [532.80992189, 532.93346422, 342.4952186, 233.8879292];
    /// The same: distortion (k1, k2, p1, p2, k3).
    pub const OPENCV_LEFT_DIST: [f64; 5] = [
        -0.281325576,
        0.0291130406,
        0.00121234330,
        -0.000140825372,
        0.154865844,
    ];

    /// The OpenCV sample images of one side, `left` or `right`.
    pub fn opencv_images(side: &str) -> Vec<PathBuf> {
        [1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 13, 14]
            .iter()
            .map(|i| testdata(&format!("opencv-calib/{side}{i:02}.jpg")))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use std::path::{Path, PathBuf};

    use super::testutil::*;
    use super::*;

    #[test]
    fn left_images_match_opencv() {
        let t = std::time::Instant::now();
        let r = calibrate_images(&load(&opencv_images("left")), 9, 6, 1.0).unwrap();
        eprintln!("left: {:?}", t.elapsed());
        eprintln!("{}", serde_json::to_string_pretty(&r).unwrap());
        assert_eq!(r.views_used, 13);
        assert!((r.rms - OPENCV_LEFT_RMS).abs() < 0.01, "rms {}", r.rms);
        for (got, want) in [r.fx, r.fy, r.cx, r.cy]
            .into_iter()
            .zip(OPENCV_LEFT_INTRINSICS)
        {
            assert!((got - want).abs() < 1.0, "{got} vs {want}");
        }
        // Distortion: k2 and k3 are strongly correlated, so compare against their σ.
        let want = OPENCV_LEFT_DIST;
        for (i, w) in want.iter().enumerate() {
            let (got, sd) = (r.dist[i], r.std.dist[i]);
            assert!(
                (got - w).abs() < 2.0 * sd,
                "dist {i}: {got} vs {w} (σ {sd})"
            );
        }
        // Standard deviations: positive and small next to the values.
        assert!(
            r.std.fx > 0.0 && r.std.fx < 5.0 && r.std.cx > 0.0 && r.std.cx < 5.0,
            "{:?}",
            r.std
        );
        assert!(r.outliers.is_empty());
    }

    #[test]
    fn right_images_match_opencv() {
        let r = calibrate_images(&load(&opencv_images("right")), 9, 6, 1.0).unwrap();
        eprintln!(
            "right: rms {} fx {} fy {} cx {} cy {} dist {:?}",
            r.rms, r.fx, r.fy, r.cx, r.cy, r.dist
        );
        assert!((r.rms - 0.2077).abs() < 0.01, "rms {}", r.rms);
        for (got, want) in [
            (r.fx, 537.43),
            (r.fy, 536.95),
            (r.cx, 327.61),
            (r.cy, 248.89),
        ] {
            assert!((got - want).abs() < 1.0, "{got} vs {want}");
        }
    }

    fn opencv_corners(side: &str) -> Vec<Vec<[f64; 2]>> {
        let v: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(testdata("opencv-calib-corners.json")).unwrap(),
        )
        .unwrap();
        opencv_images(side)
            .iter()
            .map(|p| {
                let name = p.file_name().unwrap().to_str().unwrap();
                v["corners"][name]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|q| [q[0].as_f64().unwrap(), q[1].as_f64().unwrap()])
                    .collect()
            })
            .collect()
    }

    /// With OpenCV's own corners the solver alone must reproduce OpenCV's calibration tightly,
    /// distortion included (OpenCV's test tolerance: 0.001 L1 on the distortion).
    #[test]
    fn solver_on_opencv_corners_matches_opencv_tightly() {
        let object = board_points(9, 6, 1.0);
        let views = opencv_corners("left");
        let t = std::time::Instant::now();
        let s = intrinsics::calibrate_single(&object, &views, 640, 480).unwrap();
        eprintln!(
            "13-view solve: {:?}, {} iterations",
            t.elapsed(),
            s.solution.iterations
        );
        let rms = (s.solution.rss / s.solution.n_points as f64).sqrt();
        eprintln!("rms {rms} {:?}", s.intr);
        assert!((rms - OPENCV_LEFT_RMS).abs() < 0.002, "rms {rms}");
        let k = s.intr;
        for (got, want) in [k.fx, k.fy, k.cx, k.cy]
            .into_iter()
            .zip(OPENCV_LEFT_INTRINSICS)
        {
            assert!((got - want).abs() < 0.2, "{got} vs {want}");
        }
        let want = OPENCV_LEFT_DIST;
        let l1: f64 = k.dist.iter().zip(want).map(|(a, b)| (a - b).abs()).sum();
        assert!(l1 < 0.01, "dist {:?}, L1 {l1}", k.dist);
        // Deterministic: a second run is bit-identical.
        let again = intrinsics::calibrate_single(&object, &views, 640, 480).unwrap();
        assert_eq!(again.intr, s.intr);
        assert_eq!(again.solution.rss.to_bits(), s.solution.rss.to_bits());
    }

    fn blurred(path: &Path, sigma: f32) -> PathBuf {
        let img = read_gray(path).unwrap();
        let b = image::imageops::blur(&img, sigma);
        let dir = std::env::temp_dir().join(format!("jawkit-calib-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join(format!(
            "blurred-{sigma}-{}.png",
            path.file_stem().unwrap().to_str().unwrap()
        ));
        b.save(&out).unwrap();
        out
    }

    #[test]
    fn blurred_view_is_rejected_with_its_path() {
        let sharp = testdata("opencv-calib/left03.jpg");
        let path = blurred(&sharp, 4.0);
        let img = read_gray(&path).unwrap();
        let err = find_corners(&img, 9, 6, &CornerOptions::default()).unwrap_err();
        assert!(matches!(err, CornerError::RefinementFailed { .. }), "{err}");
        // A mild blur is accepted, and then it does not move the corners (it is symmetric).
        let sharp_corners =
            find_corners(&read_gray(&sharp).unwrap(), 9, 6, &CornerOptions::default()).unwrap();
        let mild = find_corners(
            &read_gray(&blurred(&sharp, 2.0)).unwrap(),
            9,
            6,
            &CornerOptions::default(),
        )
        .unwrap();
        let worst = sharp_corners
            .iter()
            .zip(&mild)
            .map(|(a, b)| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt())
            .fold(0.0, f64::max);
        assert!(worst < 0.3, "mild blur moved a corner by {worst} px");
        let mut paths = opencv_images("left");
        paths[2] = path.clone();
        let r = calibrate_images(&load(&paths), 9, 6, 1.0).unwrap();
        assert_eq!(r.views_used, 12);
        assert_eq!(r.rejected.len(), 1);
        assert_eq!(r.rejected[0].view, path.display().to_string());
        // Only three usable views left out of the blur: a clear error naming each rejected image.
        let few: Vec<PathBuf> = opencv_images("left")[..4]
            .iter()
            .enumerate()
            .map(|(i, p)| if i < 2 { blurred(p, 4.0) } else { p.clone() })
            .collect();
        let e = calibrate_images(&load(&few), 9, 6, 1.0)
            .unwrap_err()
            .to_string();
        eprintln!("{e}");
        assert!(
            e.starts_with("calibration images: only 2 of 4")
                && e.contains("blurred-4-left01.png")
                && e.contains("blurred-4-left02.png"),
            "{e}"
        );
    }

    #[test]
    fn wrong_board_size_is_named() {
        let img = read_gray(&testdata("opencv-calib/left01.jpg")).unwrap();
        for (c, r) in [(8, 6), (9, 5), (10, 6)] {
            let e = find_corners(&img, c, r, &CornerOptions::default()).unwrap_err();
            assert!(
                matches!(
                    e,
                    CornerError::WrongGrid {
                        found_cols: 9,
                        found_rows: 6,
                        ..
                    }
                ),
                "{c}x{r}: {e}"
            );
            assert!(e.to_string().contains("9x6"), "{e}");
        }
        let e = calibrate_images(&load(&opencv_images("left")[..3]), 8, 6, 1.0)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("left01.jpg") && e.contains("has 9x6 inner corners, not the 8x6"),
            "{e}"
        );
        // The transposed size is the same board.
        let found = find_corners(&img, 6, 9, &CornerOptions::default()).unwrap();
        assert_eq!(found.len(), 54);
    }

    #[test]
    fn stereo_pair_matches_the_reference_geometry() {
        let t = std::time::Instant::now();
        let r = calibrate_stereo(
            &load(&opencv_images("left")),
            &load(&opencv_images("right")),
            9,
            6,
            1.0,
        )
        .unwrap();
        eprintln!(
            "stereo {:?}: {}",
            t.elapsed(),
            serde_json::to_string(&r.stereo).unwrap()
        );
        assert!(
            (r.stereo.baseline - 3.34).abs() < 0.05,
            "baseline {}",
            r.stereo.baseline
        );
        let tx = r.stereo.t[0];
        assert!(
            tx < 0.0 && tx.abs() > 0.99 * r.stereo.baseline,
            "T {:?}",
            r.stereo.t
        );
        assert!(
            r.stereo.rotation_deg < 1.0,
            "rotation {}",
            r.stereo.rotation_deg
        );
        assert!((r.first.fx - 532.8).abs() < 2.0 && (r.second.fx - 537.4).abs() < 2.0);
        assert!(r.first.rms < 0.25 && r.second.rms < 0.25);
        assert!(r.seen_by_one_camera.is_empty());
        let json = serde_json::to_value(&r).unwrap();
        for k in ["rms", "fx", "fy", "cx", "cy", "dist", "views_used"] {
            assert!(
                json.get(k).is_some() && json["second"].get(k).is_some(),
                "{k}"
            );
        }
        assert!(json["stereo"]["R"].is_array() && json["stereo"]["T"].is_array());
    }

    #[test]
    fn board_seen_by_one_camera_is_named() {
        let left = opencv_images("left");
        let mut right = opencv_images("right");
        right[4] = blurred(&right[4], 4.0);
        let r = calibrate_stereo(&load(&left), &load(&right), 9, 6, 1.0).unwrap();
        assert_eq!(r.seen_by_one_camera.len(), 1);
        let v = &r.seen_by_one_camera[0];
        assert!(
            v.view.ends_with("left05.jpg") && v.reason.contains("blurred-4-right05.png"),
            "{v:?}"
        );
        assert_eq!(r.second.rejected.len(), 1);
        // A camera none of whose shots another camera saw cannot be placed: an error naming it.
        let load = |side: &str, prefix: &str| -> Vec<(String, GrayImage)> {
            opencv_images(side)
                .iter()
                .take(4)
                .enumerate()
                .map(|(i, p)| (format!("{prefix}{i}"), read_gray(p).unwrap()))
                .collect()
        };
        let mut views = std::collections::BTreeMap::new();
        views.insert("cam0".to_string(), load("left", "shot"));
        views.insert("cam1".to_string(), load("right", "other"));
        let e = calibrate_camera_set(&views, "cam0", 9, 6, 1.0)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("camera cam1 shares no accepted checkerboard shot with camera cam0")
                && e.contains("other0"),
            "{e}"
        );
    }
}
