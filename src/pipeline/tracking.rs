//! The tracking side's wiring beyond the `tracking` node itself: `smoothing` (the poses the
//! model is built from), `tracking_truth` for an actor with true poses, and what the report
//! reads of them.

use anyhow::Result;
use jawkit_engine::{Binding, Graph, Node};

use super::Builder;

/// What the report reads of the tracking: `smoothing.poses` and `tracking.frames`, and where
/// truth exists `tracking_truth.frames` and `tracking_truth.summary`.
pub struct TrackingReport {
    /// `smoothing.poses`: the smoothed tracked poses, which the model stages read too.
    pub poses: Binding,
    /// `tracking.frames`.
    pub frames: Binding,
    /// `tracking_truth.frames` and `.summary`.
    pub truth: Option<(Binding, Binding)>,
    /// What the overlays are drawn from: `calibration.cameras`, `synchronisation.offsets`,
    /// `capture.video_files`, `capture.mask_files` and the capture folder (a location).
    pub overlays: [(&'static str, Binding); 5],
}

/// Adds `<actor>/smoothing` after `<actor>/tracking`, and `<actor>/tracking_truth` (measuring
/// the smoothed poses) when the actor has true poses (`truth_poses`, a capture output); returns
/// the report's bindings. `folder` is the capture folder as a location.
pub fn add(
    b: &Builder<'_>,
    g: &mut Graph,
    actor: &str,
    truth_poses: Option<Binding>,
    folder: Binding,
) -> Result<TrackingReport> {
    let out = |st: &str, o: &str| Binding::output(&format!("{actor}/{st}"), o);
    g.add(
        b.smoothing_node(actor)
            .input("poses", out("tracking", "poses"))
            .input("meshes", out("capture", "meshes"))
            .input("mask_files", out("capture", "mask_files"))
            .input("cameras", out("calibration", "cameras"))
            .input("offsets", out("synchronisation", "offsets"))
            .input("folder", folder.clone()),
    )?;
    let truth = match truth_poses {
        Some(t) => {
            g.add(
                b.node(actor, "tracking_truth")
                    .input("poses", out("smoothing", "poses"))
                    .input("truth_poses", t)
                    .input("meshes", out("capture", "meshes"))
                    .input("mask_files", out("capture", "mask_files"))
                    .input("cameras", out("calibration", "cameras"))
                    .input("offsets", out("synchronisation", "offsets"))
                    .input("folder", folder.clone()),
            )?;
            Some((
                out("tracking_truth", "frames"),
                out("tracking_truth", "summary"),
            ))
        }
        None => None,
    };
    Ok(TrackingReport {
        poses: out("smoothing", "poses"),
        frames: out("tracking", "frames"),
        truth,
        overlays: [
            ("tracking_cameras", out("calibration", "cameras")),
            ("tracking_offsets", out("synchronisation", "offsets")),
            ("video_files", out("capture", "video_files")),
            ("mask_files", out("capture", "mask_files")),
            ("capture_folder", folder),
        ],
    })
}

/// The report node with its tracking inputs bound (none for an actor that was not tracked).
pub fn bind_report(n: Node, t: Option<&TrackingReport>) -> Node {
    let Some(t) = t else {
        return n;
    };
    let mut n = n
        .input("tracking_poses", t.poses.clone())
        .input("tracking_frames", t.frames.clone());
    for (name, b) in &t.overlays {
        n = n.input(name, b.clone());
    }
    match &t.truth {
        Some((f, s)) => n
            .input("tracking_truth_frames", f.clone())
            .input("tracking_truth_summary", s.clone()),
        None => n,
    }
}
