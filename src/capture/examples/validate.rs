//! Validates a capture folder and prints the report (or every defect) and the time taken.
//!
//! `cargo run -p jawkit-capture --example validate -- CAPTURE_DIR`

use std::time::Instant;

fn main() {
    let Some(dir) = std::env::args().nth(1) else {
        eprintln!("usage: validate CAPTURE_DIR");
        std::process::exit(2);
    };
    let t = Instant::now();
    let result = jawkit_capture::validate(&dir);
    let s = t.elapsed().as_secs_f64();
    match result {
        Ok(report) => {
            print!("{report}");
            println!("validated in {s:.2} s");
        }
        Err(errors) => {
            print!("{errors}");
            println!("validated in {s:.2} s");
            std::process::exit(1);
        }
    }
}
