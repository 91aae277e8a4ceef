//! The actor's anatomy at rest: teeth models cut from the CT meshes (or crown scans placed on
//! them), bones, condyle centres and the incisal point, all in one frame with the teeth in
//! occlusion.
//!
//! # Why each step
//!
//! - **Closing into occlusion.** ArtiSynth's `jaw.obj` and `maxilla.obj` share one frame, but
//!   measured vertex to surface the lower teeth stay at least 2.8 mm from the upper ones (the
//!   model's rest pose has the mouth slightly open). jawkit's contract is that the relative
//!   pose is the identity when the teeth are in occlusion, so the mandible is hinged shut about
//!   its intercondylar axis until the arches first touch (within [`CONTACT_MM`]).
//! - **Cutting the dentition.** The paper's teeth models are the dentition "roughly and
//!   manually marked out" of the scans (Yang et al. 2019, Fig. 8). We do the same
//!   deterministically: the occlusal plane is fitted through three support points (the
//!   incisal edge and the two molar regions), and a triangle is kept when all its corners lie
//!   within [`TeethCut::depth_mm`] of that plane and in front of [`TeethCut::back_y`], which
//!   keeps crowns and a band of gum and leaves out the ramus, palate and chin.
//! - **Boundary of interest.** The incisal "roof" of the front teeth (§4, Fig. 8 green): faces
//!   of the incisors and canines within [`BOI_BAND_MM`] of the incisal edge that face lingually
//!   and towards the occlusal plane.
//! - **Condyles.** The condylar heads are the top-posterior ends of the rami; the centre is
//!   taken under the top of the head by half its antero-posterior size. (The AmiraMesh
//!   landmark files of dynjaw are in another frame and name no condyles, so they are not used.)
//! - **Second teeth set.** The SJTU crown scans come centred on their own origins. Each arch is
//!   placed on the CT dentition by similarity ICP ([`crate::spatial::icp_similarity`]), from the
//!   two proper rotations that map its axes (x lateral, y vertical, z anterior) to the CT
//!   frame's; the better fit wins. The lower arch (with the mandible it sits on) is then
//!   hinged shut against the upper one like the CT teeth.

use std::sync::OnceLock;

use anyhow::{Context, Result, bail};
use glam::{DMat3, DQuat, DVec3};
use jawkit_geometry::{Mesh, Pose};
use serde::Serialize;

use crate::assets;
use crate::spatial::{IcpFit, Similarity, TriangleGrid, icp_similarity};

/// Teeth are "in contact" when their closest vertex–surface distance is this (mm).
pub const CONTACT_MM: f64 = 0.05;
/// Width of the boundary-of-interest band below/above the incisal edge (mm).
pub const BOI_BAND_MM: f64 = 3.0;

/// Which arch.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Arch {
    /// Maxillary teeth (their crowns point down, −z).
    Upper,
    /// Mandibular teeth (their crowns point up, +z).
    Lower,
}

impl Arch {
    /// +1 for the lower arch (crowns up), −1 for the upper.
    fn crown_sign(self) -> f64 {
        match self {
            Arch::Upper => -1.0,
            Arch::Lower => 1.0,
        }
    }
}

/// Where the teeth meshes come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum TeethSource {
    /// The dentition cut out of ArtiSynth dynjaw's CT meshes.
    ArtisynthCt,
    /// The SJTU crown scans of patient 0, placed on the CT dentition.
    SjtuCrowns,
}

/// How the dentition is cut from a CT mesh.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct TeethCut {
    /// Keep corners within this distance of the occlusal plane, towards the bone (mm).
    pub depth_mm: f64,
    /// Keep corners in front of this y (mm; the ramus and tuberosity are behind it).
    pub back_y: f64,
    /// Keep corners within this distance of the midline (mm; leaves out the external
    /// oblique ridge and the base of the ramus).
    pub max_abs_x: f64,
}

/// The occlusal plane of an arch: a point on it and its unit normal (pointing up, +z-ish).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Plane {
    /// A point on the plane.
    #[serde(serialize_with = "crate::ser::vec3")]
    pub point: DVec3,
    /// Unit normal, z component positive.
    #[serde(serialize_with = "crate::ser::vec3")]
    pub normal: DVec3,
}

impl Plane {
    /// Signed height of `p` above the plane (mm).
    pub fn height(&self, p: DVec3) -> f64 {
        (p - self.point).dot(self.normal)
    }
}

/// The three support points of an arch's occlusal surface and the plane through them: the
/// most occlusal vertex near the midline at the front, and in each molar region.
pub fn occlusal_plane(mesh: &Mesh, arch: Arch) -> Result<Plane> {
    let (lo, _) = mesh.bounds();
    let sign = arch.crown_sign();
    let extreme = |pred: &dyn Fn(DVec3) -> bool, what: &str| -> Result<DVec3> {
        mesh.positions
            .iter()
            .copied()
            .filter(|&p| pred(p))
            .max_by(|a, b| (sign * a.z).total_cmp(&(sign * b.z)))
            .with_context(|| {
                format!("{arch:?} arch: no vertex in the {what} region to fit the occlusal plane")
            })
    };
    let front = extreme(&|p| p.x.abs() < 6.0 && p.y < lo.y + 10.0, "incisal")?;
    let molar_y = |p: DVec3| p.y > lo.y + 25.0 && p.y < lo.y + 40.0;
    let left = extreme(&|p| p.x > 15.0 && p.x < 40.0 && molar_y(p), "left molar")?;
    let right = extreme(&|p| p.x < -15.0 && p.x > -40.0 && molar_y(p), "right molar")?;
    let mut normal = (left - front).cross(right - front).normalize();
    if normal.z < 0.0 {
        normal = -normal;
    }
    Ok(Plane {
        point: front,
        normal,
    })
}

/// The dentition of a CT mesh: triangles whose corners all lie within the cut's depth of the
/// occlusal plane (towards the bone) and in front of its back limit.
pub fn cut_dentition(mesh: &Mesh, arch: Arch, cut: TeethCut) -> Result<Mesh> {
    let plane = occlusal_plane(mesh, arch)?;
    let sign = arch.crown_sign();
    let keep_vertex: Vec<bool> = mesh
        .positions
        .iter()
        .map(|&p| {
            sign * plane.height(p) > -cut.depth_mm && p.y < cut.back_y && p.x.abs() < cut.max_abs_x
        })
        .collect();
    let keep: Vec<bool> = mesh
        .triangles
        .iter()
        .map(|t| t.iter().all(|&v| keep_vertex[v as usize]))
        .collect();
    let (teeth, _) = mesh.submesh(&keep);
    if teeth.triangles.len() < 100 {
        bail!(
            "{arch:?} arch: the dentition cut kept only {} triangles",
            teeth.triangles.len()
        );
    }
    Ok(teeth)
}

/// Whether the triangles of a teeth model wind outwards: the faces within 1.5 mm of the
/// occlusal plane (cusp tips and incisal edges) must then face, area-weighted, towards the
/// opposing arch. Works for open crown scans, where a signed volume means nothing.
pub fn winds_outward(mesh: &Mesh, arch: Arch) -> Result<bool> {
    let plane = occlusal_plane(mesh, arch)?;
    let sign = arch.crown_sign();
    let mut sum = 0.0;
    for i in 0..mesh.triangles.len() {
        let [a, b, c] = mesh.triangle_positions(i);
        if sign * plane.height((a + b + c) / 3.0) > -1.5 {
            sum += 0.5 * (b - a).cross(c - a).dot(plane.normal) * sign;
        }
    }
    Ok(sum > 0.0)
}

/// Signed volume of a closed mesh (positive when its triangles wind outwards).
pub fn signed_volume(mesh: &Mesh) -> f64 {
    (0..mesh.triangles.len())
        .map(|i| {
            let [a, b, c] = mesh.triangle_positions(i);
            a.dot(b.cross(c)) / 6.0
        })
        .sum()
}

/// Marks the boundary-of-interest faces of a teeth model and moves them to the end of the
/// triangle list (so that the OBJ writer's `g teeth` / `g boi` order reads back identical).
///
/// A face is BOI when its centroid lies in the incisor–canine region (within 14 mm behind the
/// most anterior tooth point and 22 mm of the midline), within [`BOI_BAND_MM`] of the incisal
/// edge, and its outward normal faces lingually and towards the occlusal plane (dot product
/// with `(0, 1, ±1)/√2`, + for the lower arch, above 0.2). `outward` says whether the triangles wind outwards.
pub fn mark_boi(mesh: &Mesh, arch: Arch, outward: bool) -> Result<Mesh> {
    let plane = occlusal_plane(mesh, arch)?;
    let sign = arch.crown_sign();
    let (lo, _) = mesh.bounds();
    let lingual_occlusal = DVec3::new(0.0, 1.0, sign).normalize();
    let flip = if outward { 1.0 } else { -1.0 };
    let flags: Vec<bool> = (0..mesh.triangles.len())
        .map(|i| {
            let [a, b, c] = mesh.triangle_positions(i);
            let centre = (a + b + c) / 3.0;
            let front = centre.y < lo.y + 14.0 && centre.x.abs() < 22.0;
            let band = sign * plane.height(centre) > -BOI_BAND_MM;
            let facing = flip * mesh.face_normal(i).dot(lingual_occlusal) > 0.2;
            front && band && facing
        })
        .collect();
    let count = flags.iter().filter(|&&f| f).count();
    if count < 20 {
        bail!("{arch:?} arch: only {count} boundary-of-interest faces found");
    }
    let mut order: Vec<usize> = (0..mesh.triangles.len()).filter(|&i| !flags[i]).collect();
    order.extend((0..mesh.triangles.len()).filter(|&i| flags[i]));
    Ok(Mesh {
        positions: mesh.positions.clone(),
        triangles: order.iter().map(|&i| mesh.triangles[i]).collect(),
        boi: order.iter().map(|&i| flags[i]).collect(),
    })
}

/// The condyle centres `(left, right)` of a mandible mesh (left is +x).
///
/// On each side the condylar head is the set of vertices within 10 mm of the ramus' posterior
/// end and 8 mm of its top; the centre is the middle of the head's extent in x and y, and half
/// its antero-posterior size (clamped to 3–6 mm, a condyle head's radius) under its top.
pub fn condyle_centres(mandible: &Mesh) -> Result<(DVec3, DVec3)> {
    let side = |sign: f64| -> Result<DVec3> {
        let ramus: Vec<DVec3> = mandible
            .positions
            .iter()
            .copied()
            .filter(|p| sign * p.x > 25.0)
            .collect();
        let y_back = ramus.iter().map(|p| p.y).fold(f64::NEG_INFINITY, f64::max);
        let post: Vec<DVec3> = ramus.into_iter().filter(|p| p.y > y_back - 10.0).collect();
        let z_top = post.iter().map(|p| p.z).fold(f64::NEG_INFINITY, f64::max);
        let head: Vec<DVec3> = post.into_iter().filter(|p| p.z > z_top - 8.0).collect();
        if head.len() < 5 {
            bail!(
                "mandible: found only {} vertices on the condylar head at x sign {sign}",
                head.len()
            );
        }
        let lo = head
            .iter()
            .fold(DVec3::splat(f64::INFINITY), |a, &p| a.min(p));
        let hi = head
            .iter()
            .fold(DVec3::splat(f64::NEG_INFINITY), |a, &p| a.max(p));
        let radius = (0.5 * (hi.y - lo.y)).clamp(3.0, 6.0);
        Ok(DVec3::new(
            0.5 * (lo.x + hi.x),
            0.5 * (lo.y + hi.y),
            z_top - radius,
        ))
    };
    Ok((side(1.0)?, side(-1.0)?))
}

/// The lower incisal point: the midpoint of the most occlusal vertex left and right of the
/// midline among the front teeth (within 5 mm of the midline, 8 mm of the most anterior point).
pub fn incisal_point(lower: &Mesh) -> Result<DVec3> {
    let (lo, _) = lower.bounds();
    let top = |sign: f64| {
        lower
            .positions
            .iter()
            .copied()
            .filter(|p| sign * p.x > 0.0 && p.x.abs() < 5.0 && p.y < lo.y + 8.0)
            .max_by(|a, b| a.z.total_cmp(&b.z))
    };
    match (top(1.0), top(-1.0)) {
        (Some(a), Some(b)) => Ok(0.5 * (a + b)),
        _ => bail!("lower teeth: no vertices near the midline at the front for the incisal point"),
    }
}

/// The rigid hinge rotation by `angle` (radians, + opens) about the axis through `pivot`
/// along `axis` (unit, right to left condyle).
pub fn hinge(pivot: DVec3, axis: DVec3, angle: f64) -> Pose {
    let r = DQuat::from_axis_angle(axis, angle);
    Pose::new(r, pivot - r * pivot)
}

/// Closes the lower arch about the hinge axis until the arches touch: returns the hinge angle
/// (radians, negative closes) at which the smallest vertex-to-surface distance between them
/// (both ways) is [`CONTACT_MM`], starting from `start` (an angle at which they are apart).
///
/// Sphere tracing: no vertex is farther than `lever` from the axis, so turning by
/// `(gap − contact) / lever` cannot make any vertex cross the other surface.
pub fn close_into_occlusion(
    upper: &Mesh,
    lower: &Mesh,
    pivot: DVec3,
    axis: DVec3,
    start: f64,
) -> Result<f64> {
    const RADIUS: f64 = 1.5;
    let upper_grid = TriangleGrid::new(upper, RADIUS);
    let lower_grid = TriangleGrid::new(lower, RADIUS);
    // Only the vertices facing the other arch can make first contact.
    let up_plane = occlusal_plane(upper, Arch::Upper)?;
    let low_plane = occlusal_plane(lower, Arch::Lower)?;
    let lower_pts: Vec<DVec3> = lower
        .positions
        .iter()
        .copied()
        .filter(|&p| low_plane.height(p) > -3.0)
        .collect();
    let upper_pts: Vec<DVec3> = upper
        .positions
        .iter()
        .copied()
        .filter(|&p| up_plane.height(p) < 3.0)
        .collect();
    let dist_to_axis = |p: DVec3| (p - pivot).cross(axis).length();
    let lever = lower_pts
        .iter()
        .chain(&upper_pts)
        .map(|&p| dist_to_axis(p))
        .fold(1.0, f64::max);
    let gap = |angle: f64| -> f64 {
        let h = hinge(pivot, axis, angle);
        let hi = h.inverse();
        let a = lower_pts
            .iter()
            .map(|&p| {
                upper_grid
                    .closest_within(h.transform_point(p), RADIUS)
                    .map_or(RADIUS, |r| r.0)
            })
            .fold(RADIUS, f64::min);
        let b = upper_pts
            .iter()
            .map(|&p| {
                lower_grid
                    .closest_within(hi.transform_point(p), RADIUS)
                    .map_or(RADIUS, |r| r.0)
            })
            .fold(RADIUS, f64::min);
        a.min(b)
    };
    let mut angle = start;
    let mut g = gap(angle);
    let mut opened = 0;
    while g <= 2.0 * CONTACT_MM {
        opened += 1;
        if opened > 20 {
            bail!("the arches interpenetrate even with the mouth opened 20° beyond the start");
        }
        angle += 1f64.to_radians();
        g = gap(angle);
    }
    for _ in 0..1000 {
        if g - CONTACT_MM < 0.005 {
            return Ok(angle);
        }
        angle -= 0.9 * (g - CONTACT_MM) / lever;
        g = gap(angle);
        if angle < -0.5 {
            bail!("the arches never touched while closing the mandible by 30°");
        }
    }
    Ok(angle)
}

/// Everything the actor's anatomy holds at rest, in one frame (the CT frame; mm).
#[derive(Clone, Debug)]
pub struct Anatomy {
    /// Upper teeth model (BOI faces last).
    pub upper: Mesh,
    /// Lower teeth model (BOI faces last), in occlusion with `upper`.
    pub lower: Mesh,
    /// The mandible (whole `jaw.obj`), moved with the lower teeth.
    pub mandible: Mesh,
    /// The skull (`maxilla.obj`).
    pub skull: Mesh,
    /// Left condyle centre (+x).
    pub condyle_left: DVec3,
    /// Right condyle centre.
    pub condyle_right: DVec3,
    /// Lower incisal point.
    pub incisal: DVec3,
    /// How the anatomy was built (closing angle, ICP fits), for the generator record.
    pub build: serde_json::Value,
}

impl Anatomy {
    /// The anatomy stretched by `scale` in y and z and `scale · width` in x, about the origin:
    /// an actor of another size and intercondylar width.
    pub fn stretched(&self, scale: f64, width: f64) -> Anatomy {
        let s = DVec3::new(scale * width, scale, scale);
        let map = |m: &Mesh| Mesh {
            positions: m.positions.iter().map(|&p| p * s).collect(),
            triangles: m.triangles.clone(),
            boi: m.boi.clone(),
        };
        Anatomy {
            upper: map(&self.upper),
            lower: map(&self.lower),
            mandible: map(&self.mandible),
            skull: map(&self.skull),
            condyle_left: self.condyle_left * s,
            condyle_right: self.condyle_right * s,
            incisal: self.incisal * s,
            build: self.build.clone(),
        }
    }
}

/// The cut used for ArtiSynth dynjaw's meshes.
pub const ARTISYNTH_CUT_LOWER: TeethCut = TeethCut {
    depth_mm: 7.0,
    back_y: 1.5,
    max_abs_x: 35.0,
};
/// The cut used for ArtiSynth dynjaw's maxilla.
pub const ARTISYNTH_CUT_UPPER: TeethCut = TeethCut {
    depth_mm: 8.0,
    back_y: 1.0,
    max_abs_x: 36.0,
};

/// `raw` with its boundary of interest marked, for the arch's own outward winding.
fn marked(raw: &Mesh, arch: Arch) -> Result<Mesh> {
    mark_boi(raw, arch, winds_outward(raw, arch)?)
}

fn build_artisynth() -> Result<Anatomy> {
    let jaw = assets::jaw()?;
    let maxilla = assets::maxilla()?;
    let (cl, cr) = condyle_centres(jaw)?;
    let axis = (cl - cr).normalize();
    let pivot = 0.5 * (cl + cr);
    let upper_raw = cut_dentition(maxilla, Arch::Upper, ARTISYNTH_CUT_UPPER)?;
    let lower_open = cut_dentition(jaw, Arch::Lower, ARTISYNTH_CUT_LOWER)?;
    let closing = close_into_occlusion(&upper_raw, &lower_open, pivot, axis, 0.0)?;
    let shut = hinge(pivot, axis, closing);
    let mandible = jaw.transformed(&shut);
    let lower_raw = lower_open.transformed(&shut);
    let upper = marked(&upper_raw, Arch::Upper)?;
    let lower = marked(&lower_raw, Arch::Lower)?;
    let incisal = incisal_point(&lower)?;
    Ok(Anatomy {
        upper,
        lower,
        mandible,
        skull: maxilla.clone(),
        condyle_left: cl,
        condyle_right: cr,
        incisal,
        build: serde_json::json!({
            "teeth": "artisynth-ct",
            "closing_hinge_deg": closing.to_degrees(),
            "cut_lower": ARTISYNTH_CUT_LOWER,
            "cut_upper": ARTISYNTH_CUT_UPPER,
        }),
    })
}

/// Places a crown scan on a CT arch by similarity ICP from the two axis-mapping rotations.
fn place_arch(scan: &Mesh, target: &Mesh, arch: Arch) -> Result<(Similarity, IcpFit)> {
    let grid = TriangleGrid::new(target, 2.0);
    // A sparse sample finds the pose, a denser one refines it.
    let sparse: Vec<DVec3> = scan.positions.iter().step_by(25).copied().collect();
    let source: Vec<DVec3> = scan.positions.iter().step_by(8).copied().collect();
    // (x, y, z) ↦ (x, −z, y) and (−x, −z, −y): both proper rotations sending the scan's
    // anterior +z to the CT's −y.
    let candidates = [
        DMat3::from_cols(DVec3::X, DVec3::Z, -DVec3::Y),
        DMat3::from_cols(-DVec3::X, -DVec3::Z, -DVec3::Y),
    ];
    let (tlo, thi) = target.bounds();
    let sign = arch.crown_sign();
    let mut best: Option<(Similarity, IcpFit)> = None;
    for r in candidates {
        let rotated: Vec<DVec3> = scan.positions.iter().map(|&p| r * p).collect();
        let lo = rotated
            .iter()
            .fold(DVec3::splat(f64::INFINITY), |a, &p| a.min(p));
        let hi = rotated
            .iter()
            .fold(DVec3::splat(f64::NEG_INFINITY), |a, &p| a.max(p));
        let scale = (thi.x - tlo.x) / (hi.x - lo.x);
        // Match the x centre, the front, and the occlusal extreme.
        let occl_src = if sign > 0.0 { hi.z } else { lo.z };
        let occl_dst = occlusal_plane(target, arch)?.point.z;
        let t = DVec3::new(
            0.5 * (tlo.x + thi.x) - scale * 0.5 * (lo.x + hi.x),
            tlo.y - scale * lo.y,
            occl_dst - scale * occl_src,
        );
        let init = Similarity {
            scale,
            rotation: r,
            translation: t,
        };
        let coarse = icp_similarity(&sparse, &grid, init, 4.0, 0.2, 30);
        let fine = icp_similarity(&source, &grid, coarse.transform, 1.5, 0.1, 10);
        let better = match &best {
            None => true,
            Some((_, b)) => fine.rms * (2.0 - fine.matched) < b.rms * (2.0 - b.matched),
        };
        if better {
            best = Some((fine.transform, fine));
        }
    }
    let (t, fit) = best.expect("two candidates");
    if fit.matched < 0.7 || fit.rms > 1.5 {
        bail!(
            "{arch:?} crown scan: ICP onto the CT dentition failed (rms {:.2} mm, {:.0}% matched)",
            fit.rms,
            100.0 * fit.matched
        );
    }
    Ok((t, fit))
}

fn build_sjtu() -> Result<Anatomy> {
    let ct = base_anatomy(TeethSource::ArtisynthCt)?;
    let up_scan = assets::sjtu_upper()?;
    let low_scan = assets::sjtu_lower()?;
    let (tu, fu) = place_arch(up_scan, &ct.upper, Arch::Upper)?;
    let (tl, fl) = place_arch(low_scan, &ct.lower, Arch::Lower)?;
    let apply = |m: &Mesh, s: &Similarity| Mesh {
        positions: m.positions.iter().map(|&p| s.apply(p)).collect(),
        triangles: m.triangles.clone(),
        boi: vec![false; m.triangles.len()],
    };
    let upper_raw = apply(up_scan, &tu);
    let lower_placed = apply(low_scan, &tl);
    let axis = (ct.condyle_left - ct.condyle_right).normalize();
    let pivot = 0.5 * (ct.condyle_left + ct.condyle_right);
    let closing = close_into_occlusion(&upper_raw, &lower_placed, pivot, axis, 3f64.to_radians())?;
    let shut = hinge(pivot, axis, closing);
    let lower_raw = lower_placed.transformed(&shut);
    let upper = marked(&upper_raw, Arch::Upper)?;
    let lower = marked(&lower_raw, Arch::Lower)?;
    let incisal = incisal_point(&lower)?;
    let fit_json = |s: &Similarity, f: &IcpFit| {
        serde_json::json!({"scale": s.scale, "rms_mm": f.rms, "matched": f.matched,
            "rotation_deg": DQuat::from_mat3(&s.rotation).to_axis_angle().1.to_degrees(),
            "translation_mm": [s.translation.x, s.translation.y, s.translation.z]})
    };
    Ok(Anatomy {
        upper,
        lower,
        mandible: ct.mandible.transformed(&shut),
        skull: ct.skull.clone(),
        condyle_left: ct.condyle_left,
        condyle_right: ct.condyle_right,
        incisal,
        build: serde_json::json!({
            "teeth": "sjtu-crowns",
            "bones": ct.build,
            "icp_upper": fit_json(&tu, &fu),
            "icp_lower": fit_json(&tl, &fl),
            "closing_hinge_deg": closing.to_degrees(),
        }),
    })
}

/// The rest anatomy of a teeth source at natural size, built once per process.
pub fn base_anatomy(source: TeethSource) -> Result<&'static Anatomy> {
    static CT: OnceLock<std::result::Result<Anatomy, String>> = OnceLock::new();
    static SJTU: OnceLock<std::result::Result<Anatomy, String>> = OnceLock::new();
    let cell = match source {
        TeethSource::ArtisynthCt => {
            CT.get_or_init(|| build_artisynth().map_err(|e| format!("{e:#}")))
        }
        TeethSource::SjtuCrowns => SJTU.get_or_init(|| build_sjtu().map_err(|e| format!("{e:#}"))),
    };
    cell.as_ref()
        .map_err(|e| anyhow::anyhow!("building the {source:?} anatomy: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ct_anatomy_is_plausible() {
        let a = base_anatomy(TeethSource::ArtisynthCt).unwrap();
        let d = a.condyle_left - a.condyle_right;
        assert!(
            (85.0..110.0).contains(&d.length()),
            "intercondylar {}",
            d.length()
        );
        assert!(d.y.abs() < 3.0 && d.z.abs() < 3.0);
        assert!(
            a.condyle_left.y > 20.0 && a.condyle_left.z > 40.0,
            "{:?}",
            a.condyle_left
        );
        assert!(
            a.incisal.y < -40.0 && a.incisal.x.abs() < 2.0,
            "{:?}",
            a.incisal
        );
        let ci = (a.condyle_left - a.incisal).length();
        assert!((80.0..110.0).contains(&ci), "condyle-incisor {ci}");
        let closing = a.build["closing_hinge_deg"].as_f64().unwrap();
        assert!((-10.0..-1.0).contains(&closing), "closing {closing}");
        for m in [&a.upper, &a.lower] {
            m.validate().unwrap();
            let nb = m.boi.iter().filter(|&&b| b).count();
            assert!(
                nb > 20 && nb < m.triangles.len() / 5,
                "boi {nb} of {}",
                m.triangles.len()
            );
            // BOI faces are last.
            let first = m.boi.iter().position(|&b| b).unwrap();
            assert!(m.boi[first..].iter().all(|&b| b));
        }
        // The teeth are cut out: far fewer vertices than the bones, none of the ramus.
        assert!(a.lower.positions.len() * 10 < a.mandible.positions.len() * 7);
        assert!(a.lower.bounds().1.y < 3.5);
        // ArtiSynth's meshes wind outwards (jaw.obj is closed: its signed volume agrees).
        assert!(winds_outward(&a.upper, Arch::Upper).unwrap());
        assert!(winds_outward(&a.lower, Arch::Lower).unwrap());
        assert!(signed_volume(assets::jaw().unwrap()) > 0.0);
        // Upper BOI is at the front and near the incisal edge.
        let (boi, _) = a.upper.boi_submesh();
        let (lo, hi) = boi.bounds();
        assert!(hi.y < -30.0 && lo.z > 40.0, "{lo:?} {hi:?}");
    }

    #[test]
    fn occlusion_is_contact_not_penetration() {
        let a = base_anatomy(TeethSource::ArtisynthCt).unwrap();
        let grid = TriangleGrid::new(&a.upper, 2.0);
        let min = a
            .lower
            .positions
            .iter()
            .filter_map(|&p| grid.closest_within(p, 2.0).map(|r| r.0))
            .fold(f64::INFINITY, f64::min);
        assert!(
            (CONTACT_MM * 0.5..0.2).contains(&min),
            "closest lower vertex to the upper teeth: {min}"
        );
    }

    #[test]
    fn hinge_keeps_the_axis_fixed() {
        let h = hinge(DVec3::new(1.0, 2.0, 3.0), DVec3::X, 0.3);
        assert!(
            (h.transform_point(DVec3::new(5.0, 2.0, 3.0)) - DVec3::new(5.0, 2.0, 3.0)).length()
                < 1e-12
        );
        // Opening sends a point in front of the axis (−y) downwards.
        assert!(h.transform_point(DVec3::new(1.0, -50.0, 3.0)).z < 3.0);
    }
}
