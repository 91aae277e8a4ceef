//! What the cameras look at: the two teeth meshes (each with its BVH, in its own frame) and
//! procedural soft tissue — a face "curtain" with the mouth opening (upper lip and cheeks move
//! with the upper teeth, lower lip and chin with the lower teeth) and a tongue blob.
//!
//! The curtain is an elliptic cylinder with a vertical axis (CT frame, +z up) wrapped a few
//! millimetres in front of the dental arches. Its front half is solid except for the mouth
//! opening between the lip lines; a ray through the opening meets the teeth, the tongue, the
//! inside of the cheeks, or the dark back of the mouth. Everything is intersected exactly
//! (quadrics analytically, triangles through the BVH), so a pixel's label is the first surface
//! along its ray: this is how the arches occlude each other and how lips and tongue cover the
//! teeth (including, at times, the boundary-of-interest region along the incisal edges).

use crate::bvh::{Aabb, Bvh};
use glam::DVec3;
use jawkit_geometry::{Mesh, Pose};

/// What a ray met first.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Label {
    /// Nothing: the room behind the actor.
    Background,
    /// Face skin.
    Skin,
    /// Lip tissue (near the lip lines).
    Lip,
    /// Inside of the cheeks or the back of the mouth.
    Cavity,
    /// The tongue.
    Tongue,
    /// Upper teeth.
    Upper,
    /// Lower teeth.
    Lower,
}

/// A closest hit in world coordinates.
#[derive(Clone, Copy, Debug)]
pub struct Hit {
    /// What was hit.
    pub label: Label,
    /// Ray parameter (mm along a unit direction).
    pub t: f64,
    /// Unit surface normal (world), facing the ray origin.
    pub normal: DVec3,
    /// How far behind the front of the mouth the point lies (mm, ≥ 0): darkens the interior.
    pub depth: f64,
}

/// The fixed shape of the soft tissue, derived once from the teeth meshes (CT frame, mm).
#[derive(Clone, Debug, PartialEq)]
pub struct Tissue {
    /// Ellipse centre x of the curtain.
    pub xc: f64,
    /// Ellipse centre y of the curtain (the solid part is y < yc).
    pub yc: f64,
    /// Semi-axis along x.
    pub a: f64,
    /// Semi-axis along y.
    pub b: f64,
    /// Half-angle of the mouth opening around the arch (radians); beyond it are the cheeks.
    pub corner_angle: f64,
    /// Height of the mouth corners (the occlusal plane), mm.
    pub z_corner: f64,
    /// Upper incisal edge height, mm.
    pub z_upper_incisal: f64,
    /// Lower incisal edge height, mm.
    pub z_lower_incisal: f64,
    /// Most anterior tooth y (incisors), mm.
    pub y_front: f64,
    /// Top of the face curtain, mm.
    pub z_top: f64,
    /// Bottom of the chin curtain, mm.
    pub z_bottom: f64,
    /// Tongue rest centre (lower-teeth frame), mm.
    pub tongue_centre: DVec3,
    /// Tongue semi-axes, mm.
    pub tongue_radii: DVec3,
}

impl Tissue {
    /// Fits the curtain around both arches (at rest, in occlusion) with `margin` mm of room in
    /// front and at the sides, so that protrusion and lateral excursions stay behind the lips.
    pub fn fit(upper: &Mesh, lower: &Mesh, margin: f64) -> Tissue {
        let (ul, uh) = upper.bounds();
        let (ll, lh) = lower.bounds();
        let lo = ul.min(ll);
        let hi = uh.max(lh);
        let xc = 0.5 * (lo.x + hi.x);
        let yc = hi.y - 0.25 * (hi.y - lo.y);
        let a0 = 0.5 * (hi.x - lo.x);
        let b0 = yc - lo.y;
        let mut s: f64 = 1.0;
        for p in upper.positions.iter().chain(&lower.positions) {
            if p.y < yc {
                s = s.max((((p.x - xc) / a0).powi(2) + ((p.y - yc) / b0).powi(2)).sqrt());
            }
        }
        let a = a0 * s + margin;
        let b = b0 * s + margin;
        let y_front = lo.y;
        let front = |m: &Mesh| {
            m.positions
                .iter()
                .filter(|p| p.y < y_front + 6.0)
                .copied()
                .collect::<Vec<_>>()
        };
        let uf = front(upper);
        let lf = front(lower);
        let z_upper_incisal = uf.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
        let z_lower_incisal = lf.iter().map(|p| p.z).fold(f64::NEG_INFINITY, f64::max);
        let z_corner = 0.5 * (z_upper_incisal + z_lower_incisal);
        Tissue {
            xc,
            yc,
            a,
            b,
            corner_angle: 52f64.to_radians(),
            z_corner,
            z_upper_incisal,
            z_lower_incisal,
            y_front,
            z_top: uh.z + 55.0,
            z_bottom: ll.z - 40.0,
            tongue_centre: DVec3::new(xc, y_front + 24.0, z_lower_incisal - 8.0),
            tongue_radii: DVec3::new(16.0, 20.0, 7.0),
        }
    }

    /// Angle around the arch of a point (0 = front, positive towards +x).
    fn angle(&self, p: DVec3) -> f64 {
        ((p.x - self.xc) / self.a).atan2(-(p.y - self.yc) / self.b)
    }

    fn shape(&self, phi: f64) -> f64 {
        let r = (phi / self.corner_angle).clamp(-1.0, 1.0);
        1.0 - r.powi(4)
    }

    /// Height of the upper lip line at angle `phi` for an exposure `gap` (mm above the upper
    /// incisal edge; negative covers the incisal edge).
    pub fn upper_lip_z(&self, phi: f64, gap: f64) -> f64 {
        self.z_corner + (self.z_upper_incisal + gap - self.z_corner) * self.shape(phi)
    }

    /// Height of the lower lip line (mm below the lower incisal edge; negative covers it).
    pub fn lower_lip_z(&self, phi: f64, gap: f64) -> f64 {
        self.z_corner + (self.z_lower_incisal - gap - self.z_corner) * self.shape(phi)
    }

    /// Points bounding the mouth opening, tongue and lips (upper frame, lower frame) for the
    /// region of interest.
    pub fn opening_bounds(&self, state: &TissueState) -> (Aabb, Aabb) {
        let sx = self.a * self.corner_angle.sin();
        let ymin = self.yc - self.b;
        let ymax = self.yc - self.b * self.corner_angle.cos();
        let mut up = Aabb::EMPTY;
        up.grow(DVec3::new(self.xc - sx, ymin, self.z_corner - 1.0));
        up.grow(DVec3::new(
            self.xc + sx,
            ymax,
            self.z_upper_incisal + state.upper_gap.max(0.0) + 8.0,
        ));
        let mut low = Aabb::EMPTY;
        low.grow(DVec3::new(
            self.xc - sx,
            ymin,
            self.z_lower_incisal - state.lower_gap.max(0.0) - 8.0,
        ));
        low.grow(DVec3::new(self.xc + sx, ymax, self.z_corner + 1.0));
        let c = self.tongue_centre + state.tongue_offset;
        low.grow(c - self.tongue_radii);
        low.grow(c + self.tongue_radii);
        (up, low)
    }
}

/// The time-varying tissue parameters of one moment.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct TissueState {
    /// Upper lip line, mm above the upper incisal edge (negative: lip covers the edge).
    pub upper_gap: f64,
    /// Lower lip line, mm below the lower incisal edge (negative: lip covers the edge).
    pub lower_gap: f64,
    /// Tongue displacement from rest (lower-teeth frame), mm.
    pub tongue_offset: DVec3,
}

/// The world placement of the rigid parts at one moment.
#[derive(Clone, Copy, Debug)]
pub struct Placement {
    /// T_world_from_upper.
    pub upper: Pose,
    /// T_world_from_lower.
    pub lower: Pose,
    /// Soft tissue.
    pub tissue: TissueState,
}

/// The renderable scene: meshes with BVHs and vertex normals, plus the tissue shape.
pub struct Scene {
    /// Upper teeth (upper frame).
    pub upper: Mesh,
    /// Lower teeth (lower frame).
    pub lower: Mesh,
    upper_bvh: Bvh,
    lower_bvh: Bvh,
    upper_normals: Vec<DVec3>,
    lower_normals: Vec<DVec3>,
    /// Soft tissue shape.
    pub tissue: Tissue,
}

/// Which surfaces a trace considers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Occluders {
    /// Teeth, lips, cheeks, tongue: the picture a camera takes.
    All,
    /// Teeth only (the arches still occlude each other): the clean truth silhouettes.
    TeethOnly,
}

impl Scene {
    /// Builds BVHs and the tissue model for two teeth meshes given in their own (CT) frames.
    pub fn new(upper: Mesh, lower: Mesh) -> Scene {
        let upper_bvh = Bvh::build(&upper.positions, &upper.triangles);
        let lower_bvh = Bvh::build(&lower.positions, &lower.triangles);
        let upper_normals = upper.vertex_normals();
        let lower_normals = lower.vertex_normals();
        let tissue = Tissue::fit(&upper, &lower, 7.0);
        Scene {
            upper,
            lower,
            upper_bvh,
            lower_bvh,
            upper_normals,
            lower_normals,
            tissue,
        }
    }

    /// Bounds of the upper and lower teeth in their own frames.
    pub fn teeth_bounds(&self) -> (Aabb, Aabb) {
        (self.upper_bvh.bounds(), self.lower_bvh.bounds())
    }

    fn mesh_hit(
        &self,
        lower: bool,
        pose_inv: &Pose,
        o: DVec3,
        d: DVec3,
        t_max: f64,
    ) -> Option<(f64, DVec3)> {
        let (bvh, mesh, normals) = if lower {
            (&self.lower_bvh, &self.lower, &self.lower_normals)
        } else {
            (&self.upper_bvh, &self.upper, &self.upper_normals)
        };
        let lo = pose_inv.transform_point(o);
        let ld = pose_inv.transform_vector(d);
        let h = bvh.closest_hit(lo, ld, t_max)?;
        let t = mesh.triangles[h.triangle as usize];
        let n = normals[t[0] as usize] * (1.0 - h.u - h.v)
            + normals[t[1] as usize] * h.u
            + normals[t[2] as usize] * h.v;
        let n = if n.length_squared() > 1e-20 {
            n.normalize()
        } else {
            mesh.face_normal(h.triangle as usize)
        };
        Some((h.t, n))
    }

    /// The first surface along the world ray `(o, d)` (`d` unit length).
    pub fn trace(
        &self,
        place: &Placement,
        inv: &(Pose, Pose),
        o: DVec3,
        d: DVec3,
        occ: Occluders,
    ) -> Hit {
        let (mut best, opening) = if occ == Occluders::All {
            self.soft_tissue_hit(place, inv, o, d)
        } else {
            (Nearest::NONE, false)
        };
        // Teeth last: the soft tissue found so far bounds the BVH searches (t_max), so rays
        // that end on lips or skin leave the hierarchy at its root box.
        if let Some((t, n)) = self.mesh_hit(false, &inv.0, o, d, best.t) {
            best = Nearest {
                label: Label::Upper,
                t,
                local_n: n,
                lower: false,
            };
        }
        if let Some((t, n)) = self.mesh_hit(true, &inv.1, o, d, best.t) {
            best = Nearest {
                label: Label::Lower,
                t,
                local_n: n,
                lower: true,
            };
        }
        self.hit_of(&best, opening, place, inv, o, d)
    }

    /// The nearest soft-tissue surface (curtains and tongue) along the world ray, and whether
    /// the ray passed through the mouth opening on the way.
    fn soft_tissue_hit(
        &self,
        place: &Placement,
        inv: &(Pose, Pose),
        o: DVec3,
        d: DVec3,
    ) -> (Nearest, bool) {
        let tis = &self.tissue;
        let (uo, ud) = (inv.0.transform_point(o), inv.0.transform_vector(d));
        let (upper, opening) = upper_curtain_hit(tis, place.tissue.upper_gap, uo, ud);
        let mut best = upper.unwrap_or(Nearest::NONE);
        let (lo, ld) = (inv.1.transform_point(o), inv.1.transform_vector(d));
        if let Some(lower) = lower_curtain_hit(tis, place.tissue.lower_gap, lo, ld, best.t) {
            best = lower;
        }
        // Tongue (lower frame).
        let c = tis.tongue_centre + place.tissue.tongue_offset;
        if let Some((t, n)) = ellipsoid_hit(c, tis.tongue_radii, lo, ld)
            && t < best.t
        {
            best = Nearest {
                label: Label::Tongue,
                t,
                local_n: n,
                lower: true,
            };
        }
        (best, opening)
    }

    /// The [`Hit`] of the nearest surface: world normal facing the ray and depth behind the
    /// front of the mouth; with nothing hit, the dark back of the mouth if the ray went
    /// through the opening, else the background.
    fn hit_of(
        &self,
        best: &Nearest,
        opening: bool,
        place: &Placement,
        inv: &(Pose, Pose),
        o: DVec3,
        d: DVec3,
    ) -> Hit {
        if best.label == Label::Background {
            let (label, depth) = if opening {
                (Label::Cavity, 80.0)
            } else {
                (Label::Background, 0.0)
            };
            return Hit {
                label,
                t: f64::INFINITY,
                normal: -d,
                depth,
            };
        }
        let pose = if best.lower {
            &place.lower
        } else {
            &place.upper
        };
        let mut n = pose.transform_vector(best.local_n).normalize_or_zero();
        if n.dot(d) > 0.0 {
            n = -n;
        }
        // Depth behind the front of the mouth, measured in the upper frame.
        let p_up = inv.0.transform_point(o + best.t * d);
        Hit {
            label: best.label,
            t: best.t,
            normal: n,
            depth: (p_up.y - (self.tissue.y_front - 3.0)).max(0.0),
        }
    }
}

/// The upper curtain (upper frame; ray `(uo, ud)`): cheeks everywhere beyond the corners, face
/// above the upper lip line `gap` from the incisal edge. Returns its first surface, and
/// whether the ray crossed the curtain's opening before it.
fn upper_curtain_hit(tis: &Tissue, gap: f64, uo: DVec3, ud: DVec3) -> (Option<Nearest>, bool) {
    let mut opening = false;
    for (t, p) in cylinder_hits(tis, uo, ud) {
        if p.z > tis.z_top || p.z < tis.z_bottom {
            continue;
        }
        // The back half of the cylinder is all cheek and head.
        let phi = tis.angle(p);
        let lip_z = tis.upper_lip_z(phi, gap);
        let cheek = phi.abs() > tis.corner_angle || p.y >= tis.yc;
        if cheek || p.z > lip_z {
            let normal = cyl_normal(tis, p);
            let outside = ud.dot(normal) < 0.0;
            let label = if !outside {
                Label::Cavity
            } else if !cheek && p.z < lip_z + 6.0 {
                Label::Lip
            } else {
                Label::Skin
            };
            let hit = Nearest {
                label,
                t,
                local_n: normal,
                lower: false,
            };
            return (Some(hit), opening);
        }
        opening = true;
    }
    (None, opening)
}

/// The lower curtain (lower frame; ray `(lo, ld)`): chin and lower lip below the lower lip
/// line `gap` from the incisal edge; its first surface nearer than `t_max`.
fn lower_curtain_hit(tis: &Tissue, gap: f64, lo: DVec3, ld: DVec3, t_max: f64) -> Option<Nearest> {
    for (t, p) in cylinder_hits(tis, lo, ld) {
        if t >= t_max {
            break;
        }
        if p.y >= tis.yc || p.z < tis.z_bottom || p.z > tis.z_corner + 1.0 {
            continue;
        }
        let phi = tis.angle(p);
        if phi.abs() > tis.corner_angle {
            continue;
        }
        let lip_z = tis.lower_lip_z(phi, gap);
        if p.z < lip_z {
            let normal = cyl_normal(tis, p);
            let outside = ld.dot(normal) < 0.0;
            let label = if !outside {
                Label::Cavity
            } else if p.z > lip_z - 6.0 {
                Label::Lip
            } else {
                Label::Skin
            };
            return Some(Nearest {
                label,
                t,
                local_n: normal,
                lower: true,
            });
        }
    }
    None
}

/// The nearest surface found so far along a ray in [`Scene::trace`]: what it is, where, and
/// its normal in the frame it was found in (the lower teeth's or the upper teeth's).
struct Nearest {
    label: Label,
    t: f64,
    local_n: DVec3,
    lower: bool,
}

impl Nearest {
    /// Nothing found yet.
    const NONE: Nearest = Nearest {
        label: Label::Background,
        t: f64::INFINITY,
        local_n: DVec3::ZERO,
        lower: false,
    };
}

/// Both intersections (t > 0, increasing) of a ray with the curtain's infinite elliptic
/// cylinder, with the local hit points.
fn cylinder_hits(tis: &Tissue, o: DVec3, d: DVec3) -> impl Iterator<Item = (f64, DVec3)> {
    let x = (o.x - tis.xc) / tis.a;
    let y = (o.y - tis.yc) / tis.b;
    let dx = d.x / tis.a;
    let dy = d.y / tis.b;
    let qa = dx * dx + dy * dy;
    let qb = 2.0 * (x * dx + y * dy);
    let qc = x * x + y * y - 1.0;
    let disc = qb * qb - 4.0 * qa * qc;
    let mut roots = [f64::NAN; 2];
    if qa > 1e-18 && disc >= 0.0 {
        let s = disc.sqrt();
        roots = [(-qb - s) / (2.0 * qa), (-qb + s) / (2.0 * qa)];
    }
    roots
        .into_iter()
        .filter(|t| *t > 1e-9)
        .map(move |t| (t, o + t * d))
}

/// Outward normal of the curtain cylinder at `p` (local frame).
fn cyl_normal(tis: &Tissue, p: DVec3) -> DVec3 {
    DVec3::new(
        (p.x - tis.xc) / (tis.a * tis.a),
        (p.y - tis.yc) / (tis.b * tis.b),
        0.0,
    )
    .normalize()
}

/// First intersection of a ray with an axis-aligned ellipsoid, with the outward normal.
pub fn ellipsoid_hit(c: DVec3, r: DVec3, o: DVec3, d: DVec3) -> Option<(f64, DVec3)> {
    let oo = (o - c) / r;
    let dd = d / r;
    let qa = dd.length_squared();
    let qb = 2.0 * oo.dot(dd);
    let qc = oo.length_squared() - 1.0;
    let disc = qb * qb - 4.0 * qa * qc;
    if disc < 0.0 {
        return None;
    }
    let s = disc.sqrt();
    let t0 = (-qb - s) / (2.0 * qa);
    let t1 = (-qb + s) / (2.0 * qa);
    let t = if t0 > 1e-9 {
        t0
    } else if t1 > 1e-9 {
        t1
    } else {
        return None;
    };
    let p = o + t * d;
    Some((t, ((p - c) / (r * r)).normalize()))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A closed box mesh.
    pub(crate) fn box_mesh(lo: DVec3, hi: DVec3) -> Mesh {
        let mut positions = Vec::new();
        for i in 0..8 {
            positions.push(DVec3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            ));
        }
        let triangles = vec![
            [0, 2, 1],
            [1, 2, 3],
            [4, 5, 6],
            [5, 7, 6],
            [0, 1, 4],
            [1, 5, 4],
            [2, 6, 3],
            [3, 6, 7],
            [0, 4, 2],
            [2, 4, 6],
            [1, 3, 5],
            [3, 7, 5],
        ];
        let boi = vec![false; 12];
        Mesh {
            positions,
            triangles,
            boi,
        }
    }

    fn scene() -> Scene {
        // Upper "arch" above z = 0, lower below, incisors at y = -45.
        let upper = box_mesh(DVec3::new(-25.0, -45.0, 0.5), DVec3::new(25.0, -5.0, 10.0));
        let lower = box_mesh(DVec3::new(-22.0, -43.0, -10.0), DVec3::new(22.0, -5.0, 1.5));
        Scene::new(upper, lower)
    }

    fn rest() -> Placement {
        Placement {
            upper: Pose::IDENTITY,
            lower: Pose::IDENTITY,
            tissue: TissueState {
                upper_gap: 5.0,
                lower_gap: 5.0,
                tongue_offset: DVec3::ZERO,
            },
        }
    }

    #[test]
    fn ellipsoid_known_hit() {
        let (t, n) = ellipsoid_hit(
            DVec3::ZERO,
            DVec3::new(2.0, 3.0, 4.0),
            DVec3::new(0.0, -10.0, 0.0),
            DVec3::Y,
        )
        .unwrap();
        assert!((t - 7.0).abs() < 1e-12);
        assert!((n - DVec3::NEG_Y).length() < 1e-12);
    }

    #[test]
    fn curtain_encloses_the_teeth_and_has_an_opening() {
        let s = scene();
        let tis = &s.tissue;
        for p in s.upper.positions.iter().chain(&s.lower.positions) {
            let r = ((p.x - tis.xc) / tis.a).powi(2) + ((p.y - tis.yc) / tis.b).powi(2);
            assert!(r < 1.0 || p.y >= tis.yc, "{p:?} outside the curtain");
        }
        let place = rest();
        let inv = (place.upper.inverse(), place.lower.inverse());
        // Straight from the front at the upper incisors (lip gap 5 mm exposes them).
        let o = DVec3::new(0.0, -200.0, 2.5);
        let h = s.trace(&place, &inv, o, DVec3::Y, Occluders::All);
        assert_eq!(h.label, Label::Upper);
        assert!((h.t - 155.0).abs() < 1e-9);
        // Well above the lip line: skin.
        let h = s.trace(
            &place,
            &inv,
            DVec3::new(0.0, -200.0, 30.0),
            DVec3::Y,
            Occluders::All,
        );
        assert_eq!(h.label, Label::Skin);
        // Just above the lip line: lip.
        let h = s.trace(
            &place,
            &inv,
            DVec3::new(0.0, -200.0, tis.upper_lip_z(0.0, 5.0) + 1.0),
            DVec3::Y,
            Occluders::All,
        );
        assert_eq!(h.label, Label::Lip);
        // The same ray without occluders reaches the teeth.
        let h = s.trace(
            &place,
            &inv,
            DVec3::new(0.0, -200.0, 8.0),
            DVec3::Y,
            Occluders::TeethOnly,
        );
        assert_eq!(h.label, Label::Upper);
        // A lip that covers the incisal edge hides the teeth there.
        let mut covered = rest();
        covered.tissue.upper_gap = -2.0;
        covered.tissue.lower_gap = -2.0;
        let h = s.trace(
            &covered,
            &inv,
            DVec3::new(0.0, -200.0, 1.0),
            DVec3::Y,
            Occluders::All,
        );
        assert_eq!(h.label, Label::Lip);
        // Far above everything: background.
        let h = s.trace(
            &place,
            &inv,
            DVec3::new(0.0, -200.0, 200.0),
            DVec3::Y,
            Occluders::All,
        );
        assert_eq!(h.label, Label::Background);
    }

    #[test]
    fn lower_curtain_moves_with_the_lower_jaw() {
        let s = scene();
        let mut place = rest();
        // Open: drop the lower jaw 15 mm.
        place.lower = Pose::new(glam::DQuat::IDENTITY, DVec3::new(0.0, 0.0, -15.0));
        let inv = (place.upper.inverse(), place.lower.inverse());
        // At z = -12 (inside the open mouth, below the lower-frame-incisal edge moved down?):
        // lower incisal edge is now at 1.5 - 15 = -13.5; lower teeth exposed 5 mm below it.
        let h = s.trace(
            &place,
            &inv,
            DVec3::new(0.0, -200.0, -16.0),
            DVec3::Y,
            Occluders::All,
        );
        assert_eq!(h.label, Label::Lower);
        // Between the arches at z = -5 the ray passes the opening into the mouth.
        let h = s.trace(
            &place,
            &inv,
            DVec3::new(0.0, -200.0, -5.0),
            DVec3::Y,
            Occluders::All,
        );
        assert!(
            matches!(h.label, Label::Tongue | Label::Cavity | Label::Background),
            "{:?}",
            h.label
        );
    }
}
