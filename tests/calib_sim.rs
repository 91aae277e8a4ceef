//! The simulator's calibration views, calibrated by `jawkit-calib`: checks that need both
//! crates (`jawkit-calib` does not depend on `jawkit-sim`). The measurement loop over presets,
//! seeds and shot counts is `examples/calib_sim_check.rs`.

#[path = "support/calib_sim.rs"]
mod calib_sim;

use calib_sim::{design_check, intrinsics_rel_err_max, set_errors};
use jawkit_sim::{BOARD, CALIBRATION_SHOTS, SimOptions, Simulation};

/// The design's predicted rotation σ: 0.05–0.06° with the old shots that every camera had to
/// see whole, now below 0.035° with 20 shots (close-ups in the image corners) and below
/// 0.025° with 40, where one draw of the errors meets issue 5 (rotation 0.05°, centres 0.2 mm,
/// intrinsics 0.2 %). With 20 shots σ ≈ 0.03° still lets about one set of cameras in ten
/// exceed 0.05°.
#[test]
fn the_simulators_shots_determine_the_camera_rotations() {
    let (sigma, _, _) = design_check(20);
    eprintln!("20 shots: predicted rotation σ {sigma:.4?} deg");
    assert!(sigma.iter().all(|&v| v < 0.035), "σ {sigma:?}");
    let (sigma, errors, rel) = design_check(40);
    eprintln!(
        "40 shots: predicted rotation σ {sigma:.4?} deg, errors {:.4?}",
        errors.iter().map(|e| e[4]).collect::<Vec<_>>()
    );
    assert!(sigma.iter().all(|&v| v < 0.025), "σ {sigma:?}");
    assert!(
        errors.iter().all(|e| e[4] < 0.05 && e[5] < 0.2),
        "{errors:?}"
    );
    assert!(rel < 0.002, "intrinsics {rel}");
}

/// `Simulation::calibration_view` of the capture's own board poses gives exactly the
/// calibration PNGs the capture holds, so checks built on it see what the pipeline sees.
#[test]
fn calibration_views_are_the_capture_files() {
    let opts = SimOptions {
        frames: 4,
        size: (160, 90),
        seed: 21,
        subframe: true,
    };
    let sim = Simulation::new("tiny", &opts).unwrap();
    for shot in [0, CALIBRATION_SHOTS - 1] {
        let files = sim.item_files(shot).unwrap();
        assert_eq!(files.len(), sim.cameras().len());
        for (c, cam) in sim.cameras().iter().enumerate() {
            let (_, png) = files
                .iter()
                .find(|(path, _)| path == &format!("calibration/{}/shot{shot:02}.png", cam.name))
                .expect("one file per camera");
            let file = image::load_from_memory(png).unwrap().to_luma8().into_raw();
            assert!(
                file == sim.calibration_view(shot, &sim.board_poses()[shot], c),
                "{}: shot {shot}",
                cam.name
            );
        }
    }
}

/// The pipeline's path on a reduced capture: the simulator's shots of the `tiny` preset,
/// rendered, detected and calibrated by `calibrate_camera_set`, recover the truth cameras
/// to issue 5's accuracy.
#[test]
fn rendered_views_calibrate_to_the_truth_cameras() {
    let opts = SimOptions {
        frames: 2,
        seed: 1,
        ..Default::default()
    };
    let s = calib_sim::setup("tiny", &opts, CALIBRATION_SHOTS);
    let set =
        jawkit_calib::calibrate_camera_set(&s.views, "cam0", BOARD.cols, BOARD.rows, BOARD.square)
            .unwrap();
    let errors = set_errors(&set, &s.cams);
    let rel = intrinsics_rel_err_max(&set, &s.cams);
    eprintln!(
        "errors {errors:.4?}, intrinsics within {:.3} %",
        100.0 * rel
    );
    assert!(
        errors.iter().all(|e| e[4] < 0.05 && e[5] < 0.2),
        "{errors:?}"
    );
    assert!(rel < 0.002, "intrinsics {rel}");
}
