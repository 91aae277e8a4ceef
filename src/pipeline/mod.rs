//! Turns a [`Workflow`] into the engine's graph: which stage runs for which actor, and which
//! outputs feed which inputs. This is the only place that knows the pipeline's shape.

pub mod model;
pub mod tracking;

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Result, bail};
use jawkit_engine::{Binding, Graph, Node, Stage};

use crate::stages;
use crate::workflow::{Actor, PoseSource, Workflow};

/// The group of nodes that compare actors.
pub const ALL: &str = "all";

/// Builds the graph of every actor of the workflow.
pub fn build(wf: &Workflow) -> Result<Graph> {
    let stages: BTreeMap<&'static str, Arc<dyn Stage>> = stages::all()
        .into_iter()
        .map(|s| (s.spec().name, s))
        .collect();
    for name in wf.params.keys() {
        if !stages.contains_key(name.as_str()) {
            let known: Vec<&str> = stages.keys().copied().collect();
            bail!(
                "{}: params.{name}: there is no stage `{name}` (stages: {})",
                wf.path.display(),
                known.join(", ")
            );
        }
    }
    let b = Builder { wf, stages };
    let mut g = Graph::new();
    let mut reports = Vec::new();
    for (name, actor) in &wf.actors {
        reports.push((name.clone(), b.actor(&mut g, name, actor)?));
    }
    model::add_compare(&b, &mut g, &reports)?;
    Ok(g)
}

/// Resolves and checks every node's parameters against its stage's parameter struct, so that
/// an unknown name, a wrong type or an out-of-range value is refused before any stage runs.
pub fn check_params(wf: &Workflow, g: &Graph) -> Result<()> {
    for n in g.nodes() {
        n.resolved_params()
            .map_err(|e| anyhow::anyhow!("{}: node `{}`: {e:#}", wf.path.display(), n.id))?;
    }
    Ok(())
}

/// Makes nodes with the workflow's parameters.
pub struct Builder<'a> {
    wf: &'a Workflow,
    stages: BTreeMap<&'static str, Arc<dyn Stage>>,
}

impl Builder<'_> {
    /// A node of `stage` for `group`, with `params.<stage>` from the workflow.
    pub fn node(&self, group: &str, stage: &str) -> Node {
        let s = self
            .stages
            .get(stage)
            .unwrap_or_else(|| panic!("no stage `{stage}`"))
            .clone();
        let p = self.wf.params.get(stage).cloned().unwrap_or_default();
        let code = crate::fingerprint::of(stage);
        Node::new(group, s).with_params(p).with_code(code)
    }

    /// The `smoothing` node, its `lambda` that of `params.tracking.lambda` where the workflow
    /// sets one: the smoothed rows are scored with the energy the tracker minimised.
    pub fn smoothing_node(&self, group: &str) -> Node {
        let mut n = self.node(group, "smoothing");
        if let Some(l) = self.wf.params.get("tracking").and_then(|t| t.get("lambda")) {
            n.params.insert("lambda".into(), l.clone());
        }
        n
    }

    fn actor(&self, g: &mut Graph, name: &str, actor: &Actor) -> Result<String> {
        let id = |s: &str| format!("{name}/{s}");
        let folder = match actor {
            Actor::Poses { poses, mesh } => {
                let src = model::Sources {
                    group: name.to_string(),
                    world_poses: None,
                    pose_file: Some(poses.clone()),
                    mesh_file: Some(mesh.clone()),
                    meshes: None,
                    truth_poses: None,
                    truth: None,
                    vs_truth: None,
                    tracking: None,
                };
                return model::add_model(self, g, &src);
            }
            Actor::Capture { path } => Binding::external(path.clone()),
            Actor::Simulate { params } => {
                g.add(self.node(name, "simulate").with_params(params.clone()))?;
                Binding::output(&id("simulate"), "folder")
            }
        };
        g.add(self.node(name, "capture").input("folder", folder.clone()))?;
        let cap = |o: &str| Binding::output(&id("capture"), o);
        let truth = has_truth(actor);
        // Calibration and synchronisation run for every capture: their reports (and, where the
        // capture has truth/, their errors against it) are worth having even when the model
        // stages use the true poses.
        let loc = folder.clone().unkeyed();
        let mut calib = self
            .node(name, "calibration")
            .input("calibration_files", cap("calibration_files"))
            .input("meta", cap("meta"))
            .input("folder", loc.clone());
        let mut sync = self
            .node(name, "synchronisation")
            .input("video_files", cap("video_files"))
            .input("meta", cap("meta"))
            .input("folder", loc.clone());
        if truth {
            calib = calib.input("truth", cap("truth"));
            sync = sync.input("truth", cap("truth"));
        }
        g.add(calib)?;
        g.add(sync)?;
        let mut tracked = None;
        let world_poses = match self.wf.poses {
            PoseSource::Truth => {
                if let Actor::Capture { path } = actor {
                    let poses = path.join("truth").join("poses.parquet");
                    if !poses.is_file() {
                        bail!(
                            "{}: `poses: truth` needs the true poses {}, which actor `{name}`'s capture does not have (only a capture written by `jawkit simulate` has truth/); use `poses: tracking`",
                            self.wf.path.display(),
                            poses.display()
                        );
                    }
                }
                cap("truth_poses")
            }
            PoseSource::Tracking => {
                g.add(
                    self.node(name, "tracking")
                        .input("mask_files", cap("mask_files"))
                        .input("meshes", cap("meshes"))
                        .input("init", cap("init"))
                        .input("cameras", Binding::output(&id("calibration"), "cameras"))
                        .input(
                            "offsets",
                            Binding::output(&id("synchronisation"), "offsets"),
                        )
                        .input("folder", loc.clone()),
                )?;
                let truth_poses = truth.then(|| cap("truth_poses"));
                let t = tracking::add(self, g, name, truth_poses, loc)?;
                let smoothed = t.poses.clone();
                tracked = Some(t);
                smoothed
            }
        };
        let src = model::Sources {
            group: name.to_string(),
            world_poses: Some(world_poses),
            pose_file: None,
            mesh_file: None,
            meshes: Some(cap("meshes")),
            truth_poses: truth.then(|| cap("truth_poses")),
            truth: truth.then(|| cap("truth")),
            vs_truth: truth.then(|| {
                (
                    Binding::output(&id("calibration"), "vs_truth"),
                    Binding::output(&id("synchronisation"), "vs_truth"),
                )
            }),
            tracking: tracked,
        };
        model::add_model(self, g, &src)
    }
}

/// Whether an actor's capture has `truth/` to be measured against: a simulated one always, a
/// capture folder where it has a `truth/` folder (as `jawkit simulate --out DIR` writes). The
/// `capture` stage validates that folder's files, naming any that is missing or malformed, so
/// a truth of a recorded capture is read exactly as a simulated one's.
fn has_truth(actor: &Actor) -> bool {
    match actor {
        Actor::Simulate { .. } => true,
        Actor::Capture { path } => path.join("truth").is_dir(),
        Actor::Poses { .. } => false,
    }
}

/// Where a report node's folder is published, relative to the workflow's `reports:` folder.
pub fn publish_dir(wf: &Workflow, group: &str) -> PathBuf {
    if group == ALL {
        wf.reports.clone()
    } else {
        wf.reports.join(group)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn smoothing_scores_with_the_tracking_lambda() {
        let text = include_str!("../../workflow.yaml");
        let node_lambda = |sets: &[String]| {
            let wf = Workflow::parse(text, std::path::Path::new("/x/workflow.yaml"), sets).unwrap();
            let g = build(&wf).unwrap();
            let n = g
                .node("actor-a/smoothing")
                .expect("the default actor is tracked");
            n.params.get("lambda").cloned()
        };
        let set = |s: &str| vec![s.to_string()];
        assert_eq!(
            node_lambda(&set("params.tracking.lambda=0.7")),
            Some(serde_json::json!(0.7))
        );
        // A workflow that sets none leaves the stage's default, the tracker's.
        let own = node_lambda(&[]);
        assert!(
            own.is_none() || own == Some(serde_json::json!(0.4)),
            "{own:?}"
        );
    }
}
