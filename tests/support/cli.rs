//! What the command-line tests share: the binary, the success check, a simulated capture
//! folder and a workflow that points at it.
#![allow(dead_code)] // each test file uses its own subset

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The `jawkit` binary of this build, without the caller's logging settings.
pub fn jawkit() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_jawkit"));
    c.env_remove("RUST_LOG");
    c
}

/// Fails with jawkit's stderr unless it succeeded.
pub fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "jawkit failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// `jawkit simulate --preset tiny --quiet ARGS --out OUT`, which must succeed.
pub fn simulate_tiny(out: &Path, args: &[&str]) {
    let o = jawkit()
        .args(["simulate", "--preset", "tiny", "--quiet"])
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    ok(&o);
}

/// Writes `dir/NAME`: a `poses: tracking` workflow with its own store and one `capture:`
/// actor `cap` reading the folder `cap`.
pub fn capture_workflow(dir: &Path, name: &str, store: &str, cap: &Path) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(
        &p,
        format!(
            "poses: tracking\nstore: {store}\nactors:\n  cap:\n    capture: {}\n",
            cap.display()
        ),
    )
    .unwrap();
    p
}
