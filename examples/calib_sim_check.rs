//! Measures how well `jawkit-calib` recovers the simulator's cameras, and why (issue 5:
//! rotation within 0.05°, centres within 0.2 mm, intrinsics within 0.2 %).
//!
//! `cargo run --release --example calib_sim_check` renders one preset's calibration shots in
//! memory (exactly the PNGs `jawkit-sim` writes), calibrates them as the pipeline does and
//! splits the error into its causes:
//!
//! - exact corners (the truth cameras' projections of the truth boards): the solver and the
//!   view geometry alone;
//! - the detector's mean offset from the truth (a bias, unlike noise, does not average out);
//! - the detected corners with the intrinsics held at the truth: the extrinsics' own share;
//! - exact corners plus independent Gaussian noise of the detector's measured RMS: what the
//!   noise alone costs with these views, over several draws.
//!
//! `cargo run --release --example calib_sim_check -- proxy` checks the view design alone, with
//! no rendering: the solver's predicted rotation σ with each group of intrinsics held at the
//! truth, which tells through which parameter the rotation error comes.
//!
//! Environment: `JAWKIT_PRESETS=actor-a,actor-b,actor-c` (default `actor-a`), `JAWKIT_SEED=2`
//! for other cameras (default 1), `JAWKIT_SHOTS=20,40` for other numbers of shots than the
//! simulator's `CALIBRATION_SHOTS`. The fast checks of the same code are `tests/calib_sim.rs`.

#[path = "../tests/support/calib_sim.rs"]
mod calib_sim;

fn env_or(name: &str, default: &str) -> String {
    std::env::var(name).unwrap_or_else(|_| default.to_string())
}

fn main() {
    let mode = std::env::args().nth(1).unwrap_or_else(|| "check".into());
    let seed: u64 = env_or("JAWKIT_SEED", "1")
        .parse()
        .expect("JAWKIT_SEED must be a whole number");
    let default_shots = jawkit_sim::CALIBRATION_SHOTS.to_string();
    let shots: Vec<usize> = env_or("JAWKIT_SHOTS", &default_shots)
        .split(',')
        .map(|s| {
            s.parse()
                .expect("JAWKIT_SHOTS must be whole numbers, comma-separated")
        })
        .collect();
    let presets = env_or("JAWKIT_PRESETS", "actor-a");
    for preset in presets.split(',') {
        for &n in &shots {
            match mode.as_str() {
                "check" => {
                    calib_sim::check_preset(preset, seed, n);
                }
                "proxy" => calib_sim::proxy(preset, seed, n, 0.04),
                other => {
                    eprintln!("unknown mode {other}: use `check` (default) or `proxy`");
                    std::process::exit(2);
                }
            }
        }
    }
}
