//! `truth` (written by `capture`): the texts of a synthetic capture's `truth/*.yaml`, one row,
//! empty strings for a real capture.

use crate::types::{Generator, Landmarks, PassageKind, from_yaml};
use anyhow::Result;
use jawkit_table::{Batch, TableBuilder, col_str};

/// The truth texts (empty where a capture has none).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Truth {
    /// `truth/cameras.yaml`.
    pub cameras_yaml: String,
    /// `truth/sync.yaml`.
    pub sync_yaml: String,
    /// `truth/landmarks.yaml`.
    pub landmarks_yaml: String,
    /// `truth/generator.yaml`.
    pub generator_yaml: String,
}

/// Writes the table.
pub fn write(t: &Truth) -> Result<Batch> {
    TableBuilder::new()
        .str("cameras_yaml", &[&t.cameras_yaml])
        .str("sync_yaml", &[&t.sync_yaml])
        .str("landmarks_yaml", &[&t.landmarks_yaml])
        .str("generator_yaml", &[&t.generator_yaml])
        .build()
}

/// Reads an optional truth input: empty texts when it is not bound.
pub fn read_optional(t: Option<&Batch>) -> Result<Truth> {
    t.map_or_else(|| Ok(Truth::default()), read)
}

/// Reads the table.
pub fn read(t: &Batch) -> Result<Truth> {
    let first =
        |c: &str| -> Result<String> { Ok(col_str(t, c)?.into_iter().next().unwrap_or_default()) };
    Ok(Truth {
        cameras_yaml: first("cameras_yaml")?,
        sync_yaml: first("sync_yaml")?,
        landmarks_yaml: first("landmarks_yaml")?,
        generator_yaml: first("generator_yaml")?,
    })
}

impl Truth {
    /// The landmarks, when the capture has them.
    pub fn landmarks(&self) -> Result<Option<Landmarks>> {
        if self.landmarks_yaml.trim().is_empty() {
            return Ok(None);
        }
        Ok(Some(from_yaml(
            &self.landmarks_yaml,
            "truth/landmarks.yaml",
        )?))
    }

    /// The frame ranges (inclusive) of the opening passages, when the generator names any.
    pub fn opening_frames(&self) -> Result<Option<Vec<(i64, i64)>>> {
        if self.generator_yaml.trim().is_empty() {
            return Ok(None);
        }
        let generator: Generator = from_yaml(&self.generator_yaml, "truth/generator.yaml")?;
        let r: Vec<(i64, i64)> = generator
            .passages
            .iter()
            .filter(|p| p.kind == PassageKind::Opening)
            .map(|p| (p.first, p.last))
            .collect();
        Ok(if r.is_empty() { None } else { Some(r) })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_an_empty_truth_has_nothing() {
        let t = Truth {
            sync_yaml: "offsets: {}\n".into(),
            ..Default::default()
        };
        let back = read(&write(&t).unwrap()).unwrap();
        assert_eq!(back, t);
        assert!(back.landmarks().unwrap().is_none());
        assert!(back.opening_frames().unwrap().is_none());
    }
}
