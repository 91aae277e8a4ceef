//! `workflow.yaml`: which actors to process, where the store is, and every stage parameter.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use serde::Deserialize;

/// Where the model stages get their poses from.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "lowercase")]
pub enum PoseSource {
    /// Poses tracked from the masks (the real pipeline).
    #[default]
    Tracking,
    /// The true poses of a synthetic actor (an ablation that skips tracking).
    Truth,
}

/// One actor: a capture folder, a synthetic actor, or poses without video.
#[derive(Clone, Debug, PartialEq)]
pub enum Actor {
    /// A recorded capture folder (capture-format.md).
    Capture {
        /// The folder.
        path: PathBuf,
    },
    /// A synthetic actor made by the `simulate` stage.
    Simulate {
        /// Parameters of the `simulate` stage (preset, frames, seed, size, ...).
        params: serde_json::Map<String, serde_json::Value>,
    },
    /// Poses from elsewhere (Parquet of relative poses, or a text file of se(3) vectors).
    Poses {
        /// The pose file.
        poses: PathBuf,
        /// The mesh for the error metric, in the lower-teeth frame.
        mesh: PathBuf,
    },
}

/// A parsed workflow.
#[derive(Clone, Debug)]
pub struct Workflow {
    /// The file it came from.
    pub path: PathBuf,
    /// Content store folder.
    pub store: PathBuf,
    /// Folder receiving `<actor>/index.html` and the cross-actor `index.html`.
    pub reports: PathBuf,
    /// Pose source for the model stages.
    pub poses: PoseSource,
    /// Actors by name, in name order.
    pub actors: BTreeMap<String, Actor>,
    /// `params.<stage>.<name>`.
    pub params: BTreeMap<String, serde_json::Map<String, serde_json::Value>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Raw {
    #[serde(default)]
    store: Option<PathBuf>,
    #[serde(default)]
    reports: Option<PathBuf>,
    #[serde(default)]
    poses: PoseSource,
    actors: BTreeMap<String, serde_json::Value>,
    #[serde(default)]
    params: BTreeMap<String, serde_json::Map<String, serde_json::Value>>,
}

impl Workflow {
    /// Reads a workflow file, applying `--set KEY=VALUE` overrides first.
    pub fn load(path: &Path, sets: &[String]) -> Result<Workflow> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading the workflow file {}", path.display()))?;
        Self::parse(&text, path, sets)
    }

    /// Parses workflow text; `path` is used for messages and to resolve relative paths.
    pub fn parse(text: &str, path: &Path, sets: &[String]) -> Result<Workflow> {
        // YAML's own value type refuses a key given twice (with its line); JSON's keeps the last.
        serde_norway::from_str::<serde_norway::Value>(text).map_err(|e| {
            anyhow!(
                "{} is not valid YAML: {e} (give each key once)",
                path.display()
            )
        })?;
        let mut v: serde_json::Value = serde_norway::from_str(text)
            .with_context(|| format!("{} is not valid YAML", path.display()))?;
        if v.is_null() {
            bail!(
                "{} is empty: a workflow needs at least `actors:` (see the README's workflow section)",
                path.display()
            );
        }
        if !v.is_object() {
            bail!(
                "{}: a workflow is a map of `poses`, `store`, `reports`, `actors` and `params` (see the README's workflow section)",
                path.display()
            );
        }
        for s in sets {
            apply_set(&mut v, s).with_context(|| format!("--set {s} (over {})", path.display()))?;
        }
        let raw: Raw = serde_json::from_value(v).map_err(|e| {
            anyhow!(
                "{}: {e} (see the README's workflow section)",
                path.display()
            )
        })?;
        let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
        let base = if base.as_os_str().is_empty() {
            PathBuf::from(".")
        } else {
            base
        };
        let resolve = |p: PathBuf| if p.is_absolute() { p } else { base.join(p) };
        let mut actors = BTreeMap::new();
        if raw.actors.is_empty() {
            bail!(
                "{}: `actors:` is empty; name at least one actor",
                path.display()
            );
        }
        for (name, a) in raw.actors {
            if name.is_empty()
                || !name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
            {
                bail!(
                    "{}: actor name `{name}` may only use letters, digits, - and _",
                    path.display()
                );
            }
            let obj = a.as_object().ok_or_else(|| {
                anyhow!(
                    "{}: actors.{name} must be a map with `capture:`, `simulate:` or `poses:`",
                    path.display()
                )
            })?;
            let keys: Vec<&str> = obj.keys().map(String::as_str).collect();
            let actor = match keys.as_slice() {
                ["capture"] => Actor::Capture {
                    path: resolve(path_of(&obj["capture"], path, &name, "capture")?),
                },
                ["simulate"] => Actor::Simulate {
                    params: obj["simulate"].as_object().cloned().ok_or_else(|| {
                        anyhow!(
                            "{}: actors.{name}.simulate must be a map (preset, frames, seed, ...)",
                            path.display()
                        )
                    })?,
                },
                k if k.len() == 2 && k.contains(&"poses") && k.contains(&"mesh") => Actor::Poses {
                    poses: resolve(path_of(&obj["poses"], path, &name, "poses")?),
                    mesh: resolve(path_of(&obj["mesh"], path, &name, "mesh")?),
                },
                _ => bail!(
                    "{}: actors.{name} has keys [{}]; use exactly one of `capture: PATH`, `simulate: {{...}}`, or `poses: FILE` with `mesh: FILE`",
                    path.display(),
                    keys.join(", ")
                ),
            };
            actors.insert(name, actor);
        }
        Ok(Workflow {
            path: path.to_path_buf(),
            store: resolve(raw.store.unwrap_or_else(|| PathBuf::from(".jawkit/store"))),
            reports: resolve(raw.reports.unwrap_or_else(|| PathBuf::from("reports"))),
            poses: raw.poses,
            actors,
            params: raw.params,
        })
    }
}

fn path_of(v: &serde_json::Value, wf: &Path, actor: &str, key: &str) -> Result<PathBuf> {
    v.as_str()
        .map(PathBuf::from)
        .ok_or_else(|| anyhow!("{}: actors.{actor}.{key} must be a path", wf.display()))
}

/// Applies one `KEY=VALUE` override: KEY is a dotted path (maps are created as needed), VALUE
/// is parsed as YAML (`0.2`, `true`, `[640, 360]`, `actor-b`).
pub fn apply_set(root: &mut serde_json::Value, set: &str) -> Result<()> {
    let (key, value) = set
        .split_once('=')
        .ok_or_else(|| anyhow!("expected KEY=VALUE, e.g. params.bounds.alpha=0.2"))?;
    let value: serde_json::Value =
        serde_norway::from_str(value).with_context(|| format!("`{value}` is not a YAML value"))?;
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        bail!("`{key}` is not a dotted path like params.bounds.alpha");
    }
    let mut cur = root;
    for (i, p) in parts.iter().enumerate() {
        if cur.is_null() {
            *cur = serde_json::Value::Object(Default::default());
        }
        let obj = cur.as_object_mut().ok_or_else(|| {
            anyhow!(
                "`{}` is not a map, so `{key}` cannot be set",
                parts[..i].join(".")
            )
        })?;
        if i + 1 == parts.len() {
            obj.insert(p.to_string(), value);
            return Ok(());
        }
        cur = obj.entry(p.to_string()).or_insert(serde_json::Value::Null);
    }
    unreachable!()
}

#[cfg(test)]
mod tests {
    use super::*;

    const WF: &str = "poses: truth\nactors:\n  actor-a:\n    simulate: {preset: actor-a, frames: 120}\nparams:\n  bounds: {alpha: 0.12}\n";

    #[test]
    fn parses_and_overrides() {
        let sets = vec![
            "params.bounds.alpha=0.2".to_string(),
            "actors.actor-a.simulate.frames=833".to_string(),
            "params.nlpca.seeds=[1, 2]".to_string(),
        ];
        let w = Workflow::parse(WF, Path::new("/x/workflow.yaml"), &sets).unwrap();
        assert_eq!(w.poses, PoseSource::Truth);
        assert_eq!(w.store, PathBuf::from("/x/.jawkit/store"));
        assert_eq!(w.params["bounds"]["alpha"], serde_json::json!(0.2));
        assert_eq!(w.params["nlpca"]["seeds"], serde_json::json!([1, 2]));
        match &w.actors["actor-a"] {
            Actor::Simulate { params } => assert_eq!(params["frames"], serde_json::json!(833)),
            a => panic!("{a:?}"),
        }
    }

    #[test]
    fn bad_actor_names_the_key() {
        let e =
            Workflow::parse("actors:\n  a: {video: x}\n", Path::new("w.yaml"), &[]).unwrap_err();
        assert!(
            format!("{e:#}").contains("actors.a has keys [video]"),
            "{e:#}"
        );
        let e = Workflow::parse(
            "actors: {a: {capture: x}}\nextra: 1\n",
            Path::new("w.yaml"),
            &[],
        )
        .unwrap_err();
        assert!(format!("{e:#}").contains("extra"), "{e:#}");
        let e = apply_set(&mut serde_json::json!({"a": 1}), "a.b=2").unwrap_err();
        assert!(e.to_string().contains("`a` is not a map"), "{e}");
    }

    #[test]
    fn empty_workflows_and_duplicate_keys_are_refused_naming_the_file() {
        let p = Path::new("w.yaml");
        for text in ["", "# nothing\n"] {
            let e = format!("{:#}", Workflow::parse(text, p, &[]).unwrap_err());
            assert!(
                e.contains("w.yaml is empty: a workflow needs at least `actors:`"),
                "{e}"
            );
        }
        let e = format!("{:#}", Workflow::parse("[1, 2]\n", p, &[]).unwrap_err());
        assert!(e.contains("a workflow is a map"), "{e}");
        let twice = "actors: {a: {capture: x}}\nstore: s1\nstore: s2\n";
        let e = format!("{:#}", Workflow::parse(twice, p, &[]).unwrap_err());
        assert!(e.contains("duplicate entry with key \"store\""), "{e}");
        let e = format!(
            "{:#}",
            Workflow::parse(WF, p, &["params.x".into()]).unwrap_err()
        );
        assert!(
            e.contains("--set params.x (over w.yaml): expected KEY=VALUE"),
            "{e}"
        );
    }
}
