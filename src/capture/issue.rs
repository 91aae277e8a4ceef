//! Defects found in a capture folder.
//!
//! Validation collects every defect at once instead of stopping at the first, so a user fixes
//! a folder in one pass. Each [`Issue`] names the file (relative to the capture folder) and says
//! what is wrong and what to do; errors make the folder unusable, warnings do not (e.g. a few
//! missing masks just mean those frames were not segmented).

use std::fmt;

/// How bad a defect is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Severity {
    /// Worth knowing, changes nothing: the pipeline runs and its results are as good (e.g. a
    /// scan open at the gum line, which the silhouettes do not see). Printed, never counted.
    Note,
    /// The pipeline can run; the result may be poorer or the user may want to know.
    Warning,
    /// The folder breaks the contract; the pipeline must not run on it.
    Error,
}

/// One defect: where it is and what to fix.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Issue {
    /// Error or warning.
    pub severity: Severity,
    /// The file or folder at fault, relative to the capture folder, `/`-separated.
    pub file: String,
    /// What is wrong (naming the frame, camera or key) and what to fix.
    pub message: String,
}

impl Issue {
    /// An error-level issue.
    pub fn error(file: impl Into<String>, message: impl Into<String>) -> Issue {
        Issue {
            severity: Severity::Error,
            file: file.into(),
            message: message.into(),
        }
    }

    /// A note: a fact about the folder that changes no result.
    pub fn note(file: impl Into<String>, message: impl Into<String>) -> Issue {
        Issue {
            severity: Severity::Note,
            file: file.into(),
            message: message.into(),
        }
    }

    /// A warning-level issue.
    pub fn warning(file: impl Into<String>, message: impl Into<String>) -> Issue {
        Issue {
            severity: Severity::Warning,
            file: file.into(),
            message: message.into(),
        }
    }
}

impl fmt::Display for Issue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let level = match self.severity {
            Severity::Error => "error",
            Severity::Warning => "warning",
            Severity::Note => "note",
        };
        write!(f, "{level}: {}: {}", self.file, self.message)
    }
}

/// What a successful validation found: the warnings and a short inventory.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ValidationReport {
    /// Defects that do not stop the pipeline.
    pub warnings: Vec<Issue>,
    /// Facts that change no result ([`Severity::Note`]).
    pub notes: Vec<Issue>,
    /// Camera name → number of video frames.
    pub frames: Vec<(String, usize)>,
    /// Number of mask files found (all cameras and jaws).
    pub masks: usize,
    /// Number of calibration shots found (all cameras).
    pub calibration_shots: usize,
    /// Whether `truth/` is present (a synthetic capture).
    pub has_truth: bool,
}

impl fmt::Display for ValidationReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let frames: Vec<String> = self
            .frames
            .iter()
            .map(|(c, n)| format!("{c}: {n}"))
            .collect();
        writeln!(
            f,
            "valid capture: frames per camera {{{}}}, {} masks, {} calibration shots{}",
            frames.join(", "),
            self.masks,
            self.calibration_shots,
            if self.has_truth { ", with truth/" } else { "" }
        )?;
        for w in self.warnings.iter().chain(&self.notes) {
            writeln!(f, "{w}")?;
        }
        Ok(())
    }
}

/// Every defect of a folder that failed validation (errors first, then warnings).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ValidationErrors {
    /// The capture folder as given.
    pub root: String,
    /// Error-level issues (at least one).
    pub errors: Vec<Issue>,
    /// Warning-level issues found on the way.
    pub warnings: Vec<Issue>,
}

impl ValidationErrors {
    /// Whether any issue (error or warning) mentions `text` in its file or message.
    pub fn mentions(&self, text: &str) -> bool {
        self.errors
            .iter()
            .chain(&self.warnings)
            .any(|i| i.file.contains(text) || i.message.contains(text))
    }
}

impl fmt::Display for ValidationErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "capture folder {} has {} error(s) and {} warning(s):",
            self.root,
            self.errors.len(),
            self.warnings.len()
        )?;
        for i in self.errors.iter().chain(&self.warnings) {
            writeln!(f, "  {i}")?;
        }
        Ok(())
    }
}

impl std::error::Error for ValidationErrors {}

/// Writes frame numbers compactly as `000004, 000010-000012`, at most `max` ranges.
pub fn format_frames(frames: &[u32], max: usize) -> String {
    let mut ranges: Vec<(u32, u32)> = Vec::new();
    for &f in frames {
        match ranges.last_mut() {
            Some((_, b)) if *b + 1 == f => *b = f,
            _ => ranges.push((f, f)),
        }
    }
    let mut parts: Vec<String> = ranges
        .iter()
        .take(max)
        .map(|&(a, b)| {
            if a == b {
                format!("{a:06}")
            } else {
                format!("{a:06}-{b:06}")
            }
        })
        .collect();
    if ranges.len() > max {
        parts.push(format!("and {} more ranges", ranges.len() - max));
    }
    parts.join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_compressed_into_ranges() {
        assert_eq!(
            format_frames(&[4, 10, 11, 12, 20], 5),
            "000004, 000010-000012, 000020"
        );
        assert_eq!(
            format_frames(&[1, 3, 5], 2),
            "000001, 000003, and 1 more ranges"
        );
        assert_eq!(format_frames(&[], 2), "");
    }

    #[test]
    fn display_names_level_and_file() {
        let i = Issue::error("video/cam0/000001.png", "bad");
        assert_eq!(i.to_string(), "error: video/cam0/000001.png: bad");
    }
}
