//! `jawkit check CAPTURE_DIR`: the user's checker. It runs [`crate::validate`] on a folder
//! without a workflow and turns the outcome into a listing of every defect (file and what to
//! fix) and an exit code: 0 clean, 1 errors, 3 warnings only. Notes (facts that change no
//! result, such as a scan open at the gum line) are listed after them and count for nothing.

use std::fmt;
use std::path::Path;

use crate::issue::{Issue, ValidationReport};

/// The outcome of checking a folder.
#[derive(Clone, Debug, PartialEq)]
pub struct Checked {
    /// The folder as given.
    pub root: String,
    /// Errors (the folder is unusable), in the validator's order.
    pub errors: Vec<Issue>,
    /// Warnings (the folder works; the user may want to fix them).
    pub warnings: Vec<Issue>,
    /// Notes of a valid folder (they change no result, nor the exit code).
    pub notes: Vec<Issue>,
    /// The inventory, for a valid folder.
    pub report: Option<ValidationReport>,
}

/// Exit code of a clean folder.
pub const CLEAN: i32 = 0;
/// Exit code of a folder with errors.
pub const ERRORS: i32 = 1;
/// Exit code of a folder with warnings and no errors.
pub const WARNINGS: i32 = 3;

/// Checks a capture folder: every error and warning at once.
pub fn check(path: impl AsRef<Path>) -> Checked {
    let root = path.as_ref().display().to_string();
    match crate::validate(path) {
        Ok(report) => Checked {
            root,
            errors: vec![],
            warnings: report.warnings.clone(),
            notes: report.notes.clone(),
            report: Some(report),
        },
        Err(e) => Checked {
            root,
            errors: e.errors,
            warnings: e.warnings,
            notes: vec![],
            report: None,
        },
    }
}

impl Checked {
    /// 0 clean, 1 errors, 3 warnings only.
    pub fn exit_code(&self) -> i32 {
        if !self.errors.is_empty() {
            ERRORS
        } else if !self.warnings.is_empty() {
            WARNINGS
        } else {
            CLEAN
        }
    }
}

impl fmt::Display for Checked {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for i in self.errors.iter().chain(&self.warnings).chain(&self.notes) {
            writeln!(f, "{i}")?;
        }
        let verdict = match (self.errors.len(), self.warnings.len()) {
            (0, 0) => "clean".to_string(),
            (0, w) => format!("usable, with {w} warning(s)"),
            (e, w) => format!("not usable: {e} error(s) and {w} warning(s)"),
        };
        write!(f, "{}: {verdict}", self.root)?;
        if let Some(r) = &self.report {
            write!(f, "; {}", r.to_string().lines().next().unwrap_or(""))?;
        }
        writeln!(f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exit_codes_follow_the_worst_issue() {
        let mut c = Checked {
            root: "cap".into(),
            errors: vec![],
            warnings: vec![],
            notes: vec![Issue::note("meshes/upper.stl", "open at the gum line")],
            report: None,
        };
        assert_eq!(c.exit_code(), CLEAN, "a note changes nothing");
        assert!(
            c.to_string().contains("note: meshes/upper.stl: open"),
            "{c}"
        );
        assert!(c.to_string().contains("cap: clean"), "{c}");
        c.warnings
            .push(Issue::warning("masks/cam0", "2 of 9 frames have no mask"));
        assert_eq!(c.exit_code(), WARNINGS);
        assert!(c.to_string().contains("usable, with 1 warning(s)"), "{c}");
        c.errors.push(Issue::error("init.yaml", "missing"));
        assert_eq!(c.exit_code(), ERRORS);
        let text = c.to_string();
        assert!(
            text.starts_with("error: init.yaml: missing\nwarning: masks/cam0"),
            "{text}"
        );
    }

    #[test]
    fn a_missing_folder_is_an_error_naming_it() {
        let c = check("/nonexistent/capture");
        assert_eq!(c.exit_code(), ERRORS);
        assert!(c.to_string().contains("/nonexistent/capture"), "{c}");
    }
}
