//! The model stages' wiring (issue 4): from poses to the rig, its bounds, errors and reports.
//!
//! Per actor: `relative` (or `import` for a pose-only actor) → `log` → `pca`, `nlpca` →
//! `reduction` → `bounds` → `evaluation` → `report`. Every edge is an artefact, so a changed
//! parameter reruns only what reads it: α of `bounds` reruns `bounds`, `evaluation` and `report`.
//! Once for all actors: `all/compare`, reading each actor's `evaluation.errors`.

use std::path::PathBuf;

use anyhow::{Result, anyhow};
use jawkit_engine::{Binding, Graph};

use super::{ALL, Builder};

/// What an actor offers the model stages.
pub struct Sources {
    /// Actor name (the node group).
    pub group: String,
    /// T_world_from_mesh per frame and jaw (truth or tracking), for captured actors.
    pub world_poses: Option<Binding>,
    /// A pose-only actor's pose file (Parquet of relative poses, or text of se(3) vectors).
    pub pose_file: Option<PathBuf>,
    /// A pose-only actor's mesh for the error metric.
    pub mesh_file: Option<PathBuf>,
    /// `capture.meshes`.
    pub meshes: Option<Binding>,
    /// `capture.truth_poses`, where the capture has truth/.
    pub truth_poses: Option<Binding>,
    /// `capture.truth`, where the capture has truth/.
    pub truth: Option<Binding>,
    /// `calibration.vs_truth` and `synchronisation.vs_truth`, where the capture has truth/.
    pub vs_truth: Option<(Binding, Binding)>,
    /// What the report reads of the tracking, for tracked actors.
    pub tracking: Option<super::tracking::TrackingReport>,
}

/// Adds the model nodes of one actor; returns the id of its report node.
pub fn add_model(b: &Builder<'_>, g: &mut Graph, s: &Sources) -> Result<String> {
    let group = s.group.as_str();
    let id = |st: &str| format!("{group}/{st}");
    let out = |st: &str, o: &str| Binding::output(&id(st), o);
    let (relative, meshes) = match (&s.world_poses, &s.pose_file, &s.mesh_file) {
        (Some(poses), _, _) => {
            g.add(b.node(group, "relative").input("poses", poses.clone()))?;
            let meshes = s.meshes.clone().ok_or_else(|| {
                anyhow!("actor `{group}`: captured poses need the capture's meshes")
            })?;
            (out("relative", "relative"), meshes)
        }
        (None, Some(p), Some(m)) => {
            g.add(
                b.node(group, "import")
                    .input("poses", Binding::external(p.clone()))
                    .input("mesh", Binding::external(m.clone())),
            )?;
            (out("import", "relative"), out("import", "meshes"))
        }
        _ => {
            return Err(anyhow!(
                "actor `{group}` has neither world poses nor a pose file with a mesh"
            ));
        }
    };
    g.add(b.node(group, "log").input("relative", relative))?;
    let se3 = out("log", "se3");
    g.add(b.node(group, "pca").input("se3", se3.clone()))?;
    let mut n = b
        .node(group, "nlpca")
        .input("se3", se3.clone())
        .input("meshes", meshes.clone());
    if let Some(t) = &s.truth {
        n = n.input("truth", t.clone());
    }
    g.add(n)?;
    let mut r = b
        .node(group, "reduction")
        .input("se3", se3.clone())
        .input("models", out("nlpca", "models"))
        .input("meshes", meshes.clone());
    if let Some(t) = &s.truth {
        r = r.input("truth", t.clone());
    }
    g.add(r)?;
    g.add(
        b.node(group, "bounds")
            .input("params", out("reduction", "params")),
    )?;
    let mut e = b
        .node(group, "evaluation")
        .input("se3", se3)
        .input("pca", out("pca", "pca"))
        .input("models", out("nlpca", "models"))
        .input("rig", out("reduction", "rig"))
        .input("params", out("reduction", "params"))
        .input("bounds", out("bounds", "bounds"))
        .input("meshes", meshes.clone());
    if let Some(t) = &s.truth_poses {
        e = e.input("truth_poses", t.clone());
    }
    if let Some(t) = &s.truth {
        e = e.input("truth", t.clone());
    }
    g.add(e)?;
    let mut report = super::tracking::bind_report(b.node(group, "report"), s.tracking.as_ref());
    if let Some((c, y)) = &s.vs_truth {
        report = report
            .input("calibration_vs_truth", c.clone())
            .input("synchronisation_vs_truth", y.clone());
    }
    g.add(
        report
            .input("pca", out("pca", "pca"))
            .input("models", out("nlpca", "models"))
            .input("nu_selection", out("nlpca", "nu_selection"))
            .input("params", out("reduction", "params"))
            .input("bounds", out("bounds", "bounds"))
            .input("errors", out("evaluation", "errors"))
            .input("synthesis", out("evaluation", "synthesis"))
            .input("paths", out("evaluation", "paths"))
            .input("figure_poses", out("evaluation", "figure_poses"))
            .input("metrics", out("evaluation", "metrics"))
            .input("meshes", meshes),
    )?;
    Ok(id("report"))
}

/// Adds the cross-actor comparison `all/compare`, reading each actor's evaluation errors and
/// metrics.
pub fn add_compare(b: &Builder<'_>, g: &mut Graph, reports: &[(String, String)]) -> Result<()> {
    if reports.is_empty() {
        return Ok(());
    }
    let mut n = b.node(ALL, "compare");
    for (actor, report) in reports {
        let group = report.split('/').next().unwrap_or(actor);
        n = n
            .input(
                &format!("errors.{actor}"),
                Binding::output(&format!("{group}/evaluation"), "errors"),
            )
            .input(
                &format!("metrics.{actor}"),
                Binding::output(&format!("{group}/evaluation"), "metrics"),
            );
    }
    g.add(n)?;
    Ok(())
}
