//! A simulated `tiny` capture shared by a test binary (simulated once, copied for each test
//! that changes it), and `jawkit check` on a folder.
#![allow(dead_code)] // each test file uses its own subset

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use super::support::{jawkit, simulate_tiny};

/// The shared capture folder: `jawkit simulate --preset tiny --frames 20`, made once.
pub fn fixture() -> &'static Path {
    static DIR: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &DIR.get_or_init(|| {
        let d = tempfile::tempdir().unwrap();
        let cap = d.path().join("cap");
        simulate_tiny(&cap, &["--frames", "20"]);
        (d, cap)
    })
    .1
}

/// A private copy of the shared capture at `dir/cap`.
pub fn copy_fixture(dir: &Path) -> PathBuf {
    let to = dir.join("cap");
    copy_tree(fixture(), &to);
    to
}

/// Copies a folder recursively (files and folders only).
pub fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let dest = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_tree(&e.path(), &dest);
        } else {
            std::fs::copy(e.path(), &dest).unwrap();
        }
    }
}

/// `jawkit check DIR`: the exit code and stdout.
pub fn check(dir: &Path) -> (i32, String) {
    let o = jawkit().arg("check").arg(dir).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    (o.status.code().unwrap_or(-1), text)
}

/// The first file (sorted) of a folder of the capture, relative to it.
pub fn first_file(cap: &Path, folder: &str) -> String {
    let mut names: Vec<String> = std::fs::read_dir(cap.join(folder))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    format!("{folder}/{}", names[0])
}

/// Cuts a file to `fraction` of its bytes.
pub fn truncate(path: &Path, fraction: f64) {
    let bytes = std::fs::read(path).unwrap();
    std::fs::write(path, &bytes[..(bytes.len() as f64 * fraction) as usize]).unwrap();
}
