//! The first-frame clicks of `init.yaml`: per jaw, six well spread vertices that two or more
//! cameras see at the init frame, with their noisy pixel positions in each of those cameras.

use crate::image_ops;
use crate::scene::{Label, Occluders, Placement};
use crate::simulation::Simulation;
use crate::streams::{self, rng_for};
use anyhow::{Result, bail};
use glam::DVec3;
use jawkit_capture as cap;
use jawkit_geometry::{Mesh, Pose};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;

/// Vertices drawn per jaw as candidates.
const CANDIDATES: usize = 600;
/// Clicks per jaw.
const CLICKS: usize = 6;

/// A candidate click: a vertex and the cameras that see it.
type Candidate = (u32, Vec<usize>);

/// The init.yaml of `sim`: clicks on both jaws at the first script frame.
pub(crate) fn make_init(sim: &Simulation) -> Result<cap::InitYaml> {
    let k = sim.timeline.preroll;
    let place = sim.placement_at(k as f64);
    let mut rng = rng_for(sim.opts.seed, streams::INIT, 0);
    let mut jaws = Vec::new();
    for (jaw, mesh, pose, label) in [
        ("upper", &sim.scene.upper, place.upper, Label::Upper),
        ("lower", &sim.scene.lower, place.lower, Label::Lower),
    ] {
        let cands = candidates(sim, &place, mesh, pose, label, &mut rng);
        if cands.len() < 4 {
            bail!(
                "only {} {jaw} vertices are visible in two cameras at frame {k}: cannot write init.yaml",
                cands.len()
            );
        }
        let mut chosen = farthest_points(mesh, &cands);
        chosen.sort_by_key(|&i| cands[i].0);
        let clicks = chosen
            .into_iter()
            .map(|i| click(sim, k, mesh, label, &cands[i], &mut rng))
            .collect();
        jaws.push(clicks);
    }
    let lower = jaws.pop().unwrap();
    let upper = jaws.pop().unwrap();
    Ok(cap::InitYaml {
        frame: k as i64,
        upper,
        lower,
    })
}

/// Random vertices of `mesh` (placed at `pose`) that face and are seen by two or more
/// cameras, sorted by vertex and without repeats.
fn candidates(
    sim: &Simulation,
    place: &Placement,
    mesh: &Mesh,
    pose: Pose,
    label: Label,
    rng: &mut ChaCha8Rng,
) -> Vec<Candidate> {
    let normals = mesh.vertex_normals();
    let mut cands = Vec::new();
    for _ in 0..CANDIDATES {
        let v = rng.random_range(0..mesh.positions.len());
        let p = pose.transform_point(mesh.positions[v]);
        let n = pose.transform_vector(normals[v]);
        let seen: Vec<usize> = (0..sim.cams.len())
            .filter(|&c| {
                (sim.cams[c].centre() - p).normalize().dot(n) > 0.35
                    && visible(sim, c, place, p, label)
            })
            .collect();
        if seen.len() >= 2 {
            cands.push((v as u32, seen));
        }
    }
    cands.sort_by_key(|c| c.0);
    cands.dedup_by_key(|c| c.0);
    cands
}

/// Farthest-point choice of up to [`CLICKS`] candidates (indices into `cands`), starting from
/// the first; ties go to the lower index.
fn farthest_points(mesh: &Mesh, cands: &[Candidate]) -> Vec<usize> {
    let pos = |v: u32| mesh.positions[v as usize];
    let gap = |i: usize, chosen: &[usize]| {
        chosen
            .iter()
            .map(|&c| pos(cands[i].0).distance(pos(cands[c].0)))
            .fold(f64::INFINITY, f64::min)
    };
    let mut chosen = vec![0usize];
    while chosen.len() < CLICKS.min(cands.len()) {
        let next = (0..cands.len())
            .filter(|i| !chosen.contains(i))
            .max_by(|&a, &b| gap(a, &chosen).total_cmp(&gap(b, &chosen)).then(b.cmp(&a)))
            .unwrap();
        chosen.push(next);
    }
    chosen
}

/// The click on candidate `cand` at synchronised frame `k`: its pixel in every camera that
/// sees it, plus Gaussian noise of `click_noise_px` (at 1920 px width, at least 0.75 px),
/// rounded to 0.01 px.
fn click(
    sim: &Simulation,
    k: usize,
    mesh: &Mesh,
    label: Label,
    cand: &Candidate,
    rng: &mut ChaCha8Rng,
) -> cap::Click {
    let (v, seen) = cand;
    let mut pixels = BTreeMap::new();
    for &c in seen {
        let tau = sim.timeline.exposure_start(c, k as i64);
        let pc = sim.placement_at(tau);
        let jaw = if label == Label::Upper {
            pc.upper
        } else {
            pc.lower
        };
        let cam = &sim.cams[c];
        let px = cam
            .pixel_of(jaw.transform_point(mesh.positions[*v as usize]))
            .unwrap();
        let sigma = (sim.actor.noise.click_noise_px * cam.camera.width as f64 / 1920.0).max(0.75);
        let nx = sigma * image_ops::gaussian(rng);
        let ny = sigma * image_ops::gaussian(rng);
        pixels.insert(cam.name.clone(), [round2(px.x + nx), round2(px.y + ny)]);
    }
    cap::Click { vertex: *v, pixels }
}

/// Whether the point `p` (world) is the first surface seen from camera `c` at `place`, and
/// 3 % of the width or more inside the image.
fn visible(sim: &Simulation, c: usize, place: &Placement, p: DVec3, label: Label) -> bool {
    let cam = &sim.cams[c];
    let o = cam.centre();
    let v = p - o;
    let dist = v.length();
    let d = v / dist;
    let inverse = (place.upper.inverse(), place.lower.inverse());
    let hit = sim.scene.trace(place, &inverse, o, d, Occluders::All);
    let Some(px) = cam.pixel_of(p) else {
        return false;
    };
    let (w, h) = (cam.camera.width as f64, cam.camera.height as f64);
    let m = 0.03 * w;
    hit.label == label
        && (hit.t - dist).abs() < 0.05
        && px.x > m
        && px.y > m
        && px.x < w - m
        && px.y < h - m
}

/// `v` rounded to two decimals.
fn round2(v: f64) -> f64 {
    (v * 100.0).round() / 100.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round2_keeps_two_decimals() {
        assert_eq!(round2(1.234), 1.23);
        assert_eq!(round2(-1.235_1), -1.24);
    }

    #[test]
    fn farthest_points_spread_out() {
        let mesh = Mesh {
            positions: (0..10).map(|i| DVec3::new(i as f64, 0.0, 0.0)).collect(),
            ..Default::default()
        };
        let cands: Vec<Candidate> = (0..10).map(|v| (v, vec![0, 1])).collect();
        // From vertex 0: the farthest is 9, then the middle of the largest gap (4 or 5: 4 has
        // the lower index among the ties), then ...
        let chosen = farthest_points(&mesh, &cands);
        assert_eq!(&chosen[..3], &[0, 9, 4]);
        assert_eq!(chosen.len(), CLICKS);
    }
}
