//! The temporomandibular joint of the synthetic actor: two condyles, each riding on its own
//! curved articular eminence, and a mandible that hinges about the intercondylar axis.
//!
//! # Why a real joint
//!
//! The point of jawkit is to learn the low-dimensional, *curved* manifold of jaw poses
//! (Yang et al. 2019, §3). If the truth were a linear three-parameter formula, PCA would be
//! exact and NLPCA would have nothing to show. So the actor's mandible pose is the rigid
//! motion that puts both condyle centres on their own eminence surfaces and turns about the
//! axis through them; everything nonlinear follows from the geometry.
//!
//! # The eminence
//!
//! Each eminence is the surface traced by a condyle *centre* (the bony eminence offset by the
//! condyle radius and disc), so a condyle riding on it has clearance exactly 0. In its
//! near-sagittal plane its profile is the curvilinear TMJ of ArtiSynth's dynjaw model
//! (Hannam, Stavness, Lloyd and Fels 2008, "A dynamic model of jaw and hyoid biomechanics
//! during chewing", J. Biomech. 41(5)): a cubic from (0, 0) to (12, −5) mm whose slope turns
//! from −40° to −10°, continued along its end tangents. That curve lives in its own frame;
//! we tilt it by [`EminenceShape::tilt_deg`] so that the *sagittal condylar inclination*,
//! measured against the CT frame's horizontal (close to the Frankfort plane), falls in the
//! clinical band of about 30–45° (Okeson, *Management of Temporomandibular Disorders and
//! Occlusion*, 7th ed., ch. 1 and 5; mean sagittal condylar guidance 30–40° in axiographic
//! studies). The plane of the path converges medially by a few degrees, and the surface rises
//! slightly as the condyle moves medially (the medial wall of the fossa and eminence).
//!
//! # Ranges the presets use (with sources)
//!
//! - Maximum incisal opening 44–52 mm; opening rotation up to about 35–40° coupled with
//!   condylar translation of up to 15–20 mm, little at first and more later (Posselt 1952,
//!   "Studies in the mobility of the human mandible", the envelope of motion; Okeson ch. 1).
//! - Lateral excursion about 9–10 mm at the incisors to each side; the non-working
//!   (orbiting) condyle moves forward, down and medially, the working condyle mostly rotates
//!   with a small lateral side shift; Bennett angle about 7–15° (Bennett 1908; Okeson ch. 5;
//!   Lundeen and Wirth 1973).
//! - Protrusion about 8 mm, retrusion 1–2 mm at the incisors (Posselt 1952).
//! - Lateral and protrusive ranges shrink as the mouth opens (Posselt's envelope narrows
//!   towards maximum opening; Yang et al. 2019, §3.3 and Fig. 7).
//! - Intercondylar and condyle–incisor distances of about 100 mm (the Bonwill triangle,
//!   Bonwill 1899: an equilateral triangle of about 4 inches side).

use glam::{DQuat, DVec3};
use jawkit_geometry::Pose;
use serde::Serialize;

/// Which side of the actor (+x of the CT frame is the actor's left).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    /// The actor's left (+x).
    Left,
    /// The actor's right (−x).
    Right,
}

/// The sagittal shape of one eminence (all lengths mm, angles degrees).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EminenceShape {
    /// Forward length of the cubic in its own frame (ArtiSynth: 12 mm).
    pub length_mm: f64,
    /// Drop at the end of the cubic in its own frame (ArtiSynth: 5 mm).
    pub drop_mm: f64,
    /// Downward slope at the start, in its own frame (ArtiSynth: 40°).
    pub start_slope_deg: f64,
    /// Downward slope at the end, in its own frame (ArtiSynth: 10°).
    pub end_slope_deg: f64,
    /// Extra downward tilt of the curve's frame against the CT horizontal.
    pub tilt_deg: f64,
    /// How far the path's plane turns medially, anterior end inwards (horizontal angle).
    pub medial_convergence_deg: f64,
    /// Rise of the surface per squared mm of medial offset (1/mm): the slight medial wall.
    pub medial_wall_per_mm: f64,
}

impl EminenceShape {
    /// ArtiSynth dynjaw's curvilinear TMJ, tilted by `tilt_deg`, with a 3° medial convergence
    /// and a gentle medial wall.
    pub fn artisynth(tilt_deg: f64) -> Self {
        Self {
            length_mm: 12.0,
            drop_mm: 5.0,
            start_slope_deg: 40.0,
            end_slope_deg: 10.0,
            tilt_deg,
            medial_convergence_deg: 3.0,
            medial_wall_per_mm: 0.05,
        }
    }
}

/// The range of the curve parameter the arc-length table covers (mm in the curve's frame).
const A_MIN: f64 = -10.0;
const A_MAX: f64 = 45.0;
const A_STEP: f64 = 0.01;

/// One articular eminence, as the surface of possible condyle-centre positions, in the skull
/// (upper teeth) frame.
#[derive(Clone, Debug, Serialize)]
pub struct Eminence {
    /// Which condyle rides on it.
    pub side: Side,
    /// The condyle centre at rest (closed mouth, teeth in occlusion); on the surface.
    #[serde(serialize_with = "crate::ser::vec3")]
    pub rest: DVec3,
    /// Unit horizontal direction of forward travel (anterior, turned medially).
    #[serde(serialize_with = "crate::ser::vec3")]
    pub forward: DVec3,
    /// Unit horizontal direction towards the midline, perpendicular to `forward`.
    #[serde(serialize_with = "crate::ser::vec3")]
    pub medial: DVec3,
    /// The shape parameters.
    pub shape: EminenceShape,
    #[serde(skip)]
    cubic: [f64; 3],
    #[serde(skip)]
    arc: Vec<f64>,
}

impl Eminence {
    /// Builds the eminence of `side` that passes through the rest condyle centre `rest`.
    pub fn new(side: Side, rest: DVec3, shape: EminenceShape) -> Self {
        let psi = shape.medial_convergence_deg.to_radians();
        let (forward, medial) = match side {
            // Anterior is −y; the left condyle's midline is towards −x.
            Side::Left => {
                let f = DVec3::new(-psi.sin(), -psi.cos(), 0.0);
                (f, f.cross(DVec3::Z))
            }
            Side::Right => {
                let f = DVec3::new(psi.sin(), -psi.cos(), 0.0);
                (f, -f.cross(DVec3::Z))
            }
        };
        let l = shape.length_mm;
        let c1 = -shape.start_slope_deg.to_radians().tan();
        let m1 = shape.end_slope_deg.to_radians().tan();
        // Hermite cubic b(a) = c1 a + c2 a² + c3 a³ with b(L) = −H, b'(L) = −tan(end).
        let a_rem = -shape.drop_mm - c1 * l;
        let b_rem = -m1 - c1;
        let c3 = (b_rem - 2.0 * a_rem / l) / (l * l);
        let c2 = a_rem / (l * l) - c3 * l;
        let mut e = Self {
            side,
            rest,
            forward,
            medial,
            shape,
            cubic: [c1, c2, c3],
            arc: Vec::new(),
        };
        let n = ((A_MAX - A_MIN) / A_STEP).round() as usize;
        let mut arc = Vec::with_capacity(n + 1);
        let mut s = 0.0;
        let mut prev = e.profile(A_MIN);
        arc.push(0.0);
        for i in 1..=n {
            let p = e.profile(A_MIN + i as f64 * A_STEP);
            s += ((p.0 - prev.0).powi(2) + (p.1 - prev.1).powi(2)).sqrt();
            arc.push(s);
            prev = p;
        }
        let zero = arc[(-A_MIN / A_STEP).round() as usize];
        for v in &mut arc {
            *v -= zero;
        }
        e.arc = arc;
        e
    }

    /// The profile in the curve's own frame: drop `b(a)` (negative is down) at forward `a`.
    fn own(&self, a: f64) -> (f64, f64) {
        let [c1, c2, c3] = self.cubic;
        let l = self.shape.length_mm;
        if a < 0.0 {
            (c1 * a, c1)
        } else if a > l {
            let m1 = self.shape.end_slope_deg.to_radians().tan();
            (-self.shape.drop_mm - m1 * (a - l), -m1)
        } else {
            (
                c1 * a + c2 * a * a + c3 * a * a * a,
                c1 + 2.0 * c2 * a + 3.0 * c3 * a * a,
            )
        }
    }

    /// The sagittal profile at curve parameter `a`: `(forward u, up w)` in mm from the rest
    /// point, after the tilt.
    pub fn profile(&self, a: f64) -> (f64, f64) {
        let (b, _) = self.own(a);
        let t = self.shape.tilt_deg.to_radians();
        (a * t.cos() + b * t.sin(), -a * t.sin() + b * t.cos())
    }

    /// The derivative of [`Eminence::profile`] with respect to `a`.
    fn profile_derivative(&self, a: f64) -> (f64, f64) {
        let (_, db) = self.own(a);
        let t = self.shape.tilt_deg.to_radians();
        (t.cos() + db * t.sin(), -t.sin() + db * t.cos())
    }

    /// The medial-wall rise at medial offset `m` (mm).
    fn wall(&self, m: f64) -> f64 {
        self.shape.medial_wall_per_mm * m * m
    }

    /// The surface point at curve parameter `a` and medial offset `m` (mm; negative is lateral).
    pub fn point(&self, a: f64, m: f64) -> DVec3 {
        let (u, w) = self.profile(a);
        self.rest + u * self.forward + m * self.medial + (w + self.wall(m)) * DVec3::Z
    }

    /// Signed arc length (mm) along the sagittal profile from the rest point to parameter `a`.
    pub fn arc_length(&self, a: f64) -> f64 {
        let x = (a - A_MIN) / A_STEP;
        if x <= 0.0 {
            return self.arc[0] + (a - A_MIN) * self.speed(A_MIN);
        }
        let last = self.arc.len() - 1;
        if x >= last as f64 {
            return self.arc[last] + (a - A_MAX) * self.speed(A_MAX);
        }
        let i = x.floor() as usize;
        let f = x - i as f64;
        self.arc[i] * (1.0 - f) + self.arc[i + 1] * f
    }

    fn speed(&self, a: f64) -> f64 {
        let (du, dw) = self.profile_derivative(a);
        (du * du + dw * dw).sqrt()
    }

    /// The curve parameter at signed arc length `s` from the rest point.
    pub fn param_at_arc(&self, s: f64) -> f64 {
        let last = self.arc.len() - 1;
        if s <= self.arc[0] {
            return A_MIN + (s - self.arc[0]) / self.speed(A_MIN);
        }
        if s >= self.arc[last] {
            return A_MAX + (s - self.arc[last]) / self.speed(A_MAX);
        }
        let i = self
            .arc
            .partition_point(|&v| v <= s)
            .saturating_sub(1)
            .min(last - 1);
        let f = (s - self.arc[i]) / (self.arc[i + 1] - self.arc[i]);
        A_MIN + (i as f64 + f) * A_STEP
    }

    /// The surface point at arc length `s` along the path and medial offset `m`.
    pub fn point_at_arc(&self, s: f64, m: f64) -> DVec3 {
        self.point(self.param_at_arc(s), m)
    }

    /// Signed distance (mm) of a condyle centre above the eminence surface: positive when it
    /// has lifted off, negative when it sinks in, 0 when it rides on it.
    ///
    /// Measured in the sagittal section of the path (the plane spanned by `forward` and +z),
    /// after removing the medial-wall rise at the point's medial offset; this is the exact
    /// Euclidean distance for a point in the path's plane and a close approximation within a
    /// few mm of it.
    pub fn clearance(&self, point: DVec3) -> f64 {
        let d = point - self.rest;
        let u = d.dot(self.forward);
        let m = d.dot(self.medial);
        let h = d.z - self.wall(m);
        let dist2 = |a: f64| {
            let (pu, pw) = self.profile(a);
            (pu - u).powi(2) + (pw - h).powi(2)
        };
        // Coarse scan, then golden-section refinement around the best sample.
        let step = 0.25;
        let n = ((A_MAX - A_MIN) / step) as usize;
        let mut best = (A_MIN, dist2(A_MIN));
        for i in 1..=n {
            let a = A_MIN + i as f64 * step;
            let v = dist2(a);
            if v < best.1 {
                best = (a, v);
            }
        }
        let (mut lo, mut hi) = (best.0 - step, best.0 + step);
        let g = 0.5 * (5f64.sqrt() - 1.0);
        for _ in 0..60 {
            let x1 = hi - g * (hi - lo);
            let x2 = lo + g * (hi - lo);
            if dist2(x1) < dist2(x2) {
                hi = x2;
            } else {
                lo = x1;
            }
        }
        let a = 0.5 * (lo + hi);
        let (pu, pw) = self.profile(a);
        let (du, dw) = self.profile_derivative(a);
        let len = (du * du + dw * dw).sqrt();
        // The upward normal of a curve running forward: the tangent turned a quarter anticlockwise.
        let (nu, nw) = (-dw / len, du / len);
        let dist = dist2(a).sqrt();
        let sign = (u - pu) * nu + (h - pw) * nw;
        if sign < 0.0 { -dist } else { dist }
    }

    /// Sagittal condylar inclination (degrees, positive downwards) of the chord from the rest
    /// point to the point `travel_mm` of arc along the path, against the horizontal.
    pub fn inclination_deg(&self, travel_mm: f64) -> f64 {
        let (u, w) = self.profile(self.param_at_arc(travel_mm));
        (-w).atan2(u).to_degrees()
    }
}

/// How the controls drive the joint (mm, degrees, fractions). See the module docs for sources.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct JointParams {
    /// Hinge rotation about the intercondylar axis at full opening (degrees).
    pub opening_rotation_deg: f64,
    /// Condylar arc travel along the eminence at full opening (mm).
    pub opening_travel_mm: f64,
    /// Exponent of the travel's onset: travel = full · opening^exponent (little at first).
    pub opening_travel_exponent: f64,
    /// Asymmetry of opening: the left condyle travels (1 + a), the right (1 − a) times as far.
    pub opening_asymmetry: f64,
    /// Condylar arc travel of full protrusion (mm).
    pub protrusion_travel_mm: f64,
    /// Condylar arc travel (backwards) of full retrusion (mm).
    pub retrusion_travel_mm: f64,
    /// Arc travel of the orbiting (non-working) condyle at full lateral excursion (mm).
    pub lateral_travel_mm: f64,
    /// Arc travel of the working condyle at full lateral excursion (mm; small, may be < 0).
    pub working_travel_mm: f64,
    /// Bennett guidance: the mandible shifts towards the working side by tan(angle) times the
    /// orbiting condyle's forward travel (degrees).
    pub bennett_deg: f64,
    /// Fraction by which the lateral and protrusive ranges shrink at full opening.
    pub range_shrink: f64,
    /// Largest free side play of the mandible (mm), an extra freedom.
    pub side_play_mm: f64,
    /// Largest free lead of one condyle over the other (arc mm), an extra freedom.
    pub lead_mm: f64,
    /// Largest lift of a condyle off its eminence (mm), an extra freedom (distraction).
    pub lift_mm: f64,
}

/// One frame's joint controls. The first three are the big motions, the rest small freedoms.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Controls {
    /// Mouth opening, 0 (teeth in occlusion) to 1 (maximum).
    pub opening: f64,
    /// Lateral excursion, −1 (full to the actor's right) to 1 (full to the actor's left).
    pub lateral: f64,
    /// Protrusion 0..1, retrusion −1..0.
    pub protrusion: f64,
    /// Side play −1..1 (fraction of [`JointParams::side_play_mm`], + towards the left).
    pub side_play: f64,
    /// Lead −1..1 (fraction of [`JointParams::lead_mm`], + = left condyle ahead).
    pub lead: f64,
    /// Lift of the left condyle 0..1 (fraction of [`JointParams::lift_mm`]).
    pub lift_left: f64,
    /// Lift of the right condyle 0..1.
    pub lift_right: f64,
}

/// The solved state of the joint for one set of controls.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointState {
    /// T_upper_from_lower: the mandible's pose in the skull frame.
    pub pose: Pose,
    /// Left condyle centre in the skull frame.
    pub condyle_left: DVec3,
    /// Right condyle centre in the skull frame.
    pub condyle_right: DVec3,
    /// Arc positions (mm) of the left and right condyles on their eminences.
    pub arc: [f64; 2],
    /// Hinge angle about the intercondylar axis (radians, + opens).
    pub hinge: f64,
}

/// The two eminences and the control law: maps [`Controls`] to a mandible pose.
#[derive(Clone, Debug, Serialize)]
pub struct Joint {
    /// The left eminence (skull frame).
    pub left: Eminence,
    /// The right eminence (skull frame).
    pub right: Eminence,
    /// The control law.
    pub params: JointParams,
}

impl Joint {
    /// A joint from its eminences (whose rest points are the condyle centres) and parameters.
    pub fn new(left: Eminence, right: Eminence, params: JointParams) -> Self {
        Self {
            left,
            right,
            params,
        }
    }

    /// Intercondylar distance at rest (mm).
    pub fn intercondylar_distance(&self) -> f64 {
        (self.left.rest - self.right.rest).length()
    }

    /// Solves the joint: each condyle's arc position from the controls, the side shift from
    /// Bennett guidance and play, the small symmetric medial offset that keeps the two
    /// condyles at their rigid distance (found by bisection), then the rigid motion that puts
    /// both centres there and turns by the hinge angle about the new intercondylar axis.
    pub fn solve(&self, c: &Controls) -> JointState {
        let p = &self.params;
        let o = c.opening.clamp(0.0, 1.0);
        let range = 1.0 - p.range_shrink * o;
        let s_open = p.opening_travel_mm * o.powf(p.opening_travel_exponent);
        let s_prot = if c.protrusion >= 0.0 {
            p.protrusion_travel_mm * c.protrusion.min(1.0)
        } else {
            p.retrusion_travel_mm * c.protrusion.max(-1.0)
        } * range;
        let lat = c.lateral.clamp(-1.0, 1.0);
        let orbit = p.lateral_travel_mm * lat.abs() * range;
        let work = p.working_travel_mm * lat.abs() * range;
        let lead = 0.5 * p.lead_mm * c.lead.clamp(-1.0, 1.0);
        let base_l = s_open * (1.0 + p.opening_asymmetry) + s_prot;
        let base_r = s_open * (1.0 - p.opening_asymmetry) + s_prot;
        // lateral > 0: towards the left, so the left condyle works and the right orbits.
        let (extra_l, extra_r) = if lat >= 0.0 {
            (work, orbit)
        } else {
            (orbit, work)
        };
        let s_l = base_l + extra_l + lead;
        let s_r = base_r + extra_r - lead;
        // Bennett guidance from the orbiting condyle's forward (horizontal) travel.
        let forward_of = |e: &Eminence, from: f64, to: f64| {
            e.profile(e.param_at_arc(to)).0 - e.profile(e.param_at_arc(from)).0
        };
        let orbit_forward = if lat >= 0.0 {
            forward_of(&self.right, base_r, s_r)
        } else {
            forward_of(&self.left, base_l, s_l)
        };
        let shift = lat.signum() * p.bennett_deg.to_radians().tan() * orbit_forward.max(0.0)
            + p.side_play_mm * c.side_play.clamp(-1.0, 1.0);
        let m_l = shift * self.left.medial.x;
        let m_r = shift * self.right.medial.x;
        let lift_l = p.lift_mm * c.lift_left.clamp(0.0, 1.0);
        let lift_r = p.lift_mm * c.lift_right.clamp(0.0, 1.0);
        let a_l = self.left.param_at_arc(s_l);
        let a_r = self.right.param_at_arc(s_r);
        let place = |t: f64| {
            (
                self.left.point(a_l, m_l + t) + lift_l * DVec3::Z,
                self.right.point(a_r, m_r + t) + lift_r * DVec3::Z,
            )
        };
        let d0 = self.intercondylar_distance();
        let gap = |t: f64| {
            let (l, r) = place(t);
            (l - r).length() - d0
        };
        // Moving both condyles medially brings them together: gap decreases in t.
        let (mut lo, mut hi) = (-8.0, 8.0);
        for _ in 0..80 {
            let mid = 0.5 * (lo + hi);
            if gap(mid) > 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let (cl, cr) = place(0.5 * (lo + hi));
        let hinge = p.opening_rotation_deg.to_radians() * o;
        let a0 = (self.left.rest - self.right.rest) / d0;
        let a1 = (cl - cr).normalize();
        let rotation =
            (DQuat::from_axis_angle(a1, hinge) * DQuat::from_rotation_arc(a0, a1)).normalize();
        let mid0 = 0.5 * (self.left.rest + self.right.rest);
        let mid1 = 0.5 * (cl + cr);
        let pose = Pose::new(rotation, mid1 - rotation * mid0);
        JointState {
            pose,
            condyle_left: cl,
            condyle_right: cr,
            arc: [s_l, s_r],
            hinge,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn joint() -> Joint {
        let l = Eminence::new(
            Side::Left,
            DVec3::new(47.0, 29.0, 47.0),
            EminenceShape::artisynth(12.0),
        );
        let r = Eminence::new(
            Side::Right,
            DVec3::new(-47.0, 29.0, 47.0),
            EminenceShape::artisynth(12.0),
        );
        Joint::new(
            l,
            r,
            JointParams {
                opening_rotation_deg: 36.0,
                opening_travel_mm: 16.0,
                opening_travel_exponent: 2.0,
                opening_asymmetry: 0.0,
                protrusion_travel_mm: 10.0,
                retrusion_travel_mm: 1.5,
                lateral_travel_mm: 10.0,
                working_travel_mm: 0.5,
                bennett_deg: 9.0,
                range_shrink: 0.6,
                side_play_mm: 0.4,
                lead_mm: 0.6,
                lift_mm: 0.3,
            },
        )
    }

    #[test]
    fn artisynth_cubic_hits_its_end_conditions() {
        let e = Eminence::new(Side::Left, DVec3::ZERO, EminenceShape::artisynth(0.0));
        let (u, w) = e.profile(12.0);
        assert!((u - 12.0).abs() < 1e-12 && (w + 5.0).abs() < 1e-12);
        let (_, d0) = e.own(0.0);
        let (_, d1) = e.own(12.0);
        assert!((d0.atan().to_degrees() + 40.0).abs() < 1e-9);
        assert!((d1.atan().to_degrees() + 10.0).abs() < 1e-9);
        // C1 continuity at the joins with the straight extensions.
        let (b_in, s_in) = e.own(12.0 - 1e-9);
        let (b_out, s_out) = e.own(12.0 + 1e-9);
        assert!((b_in - b_out).abs() < 1e-7 && (s_in - s_out).abs() < 1e-6);
    }

    #[test]
    fn arc_length_round_trips_and_is_near_exact() {
        let e = Eminence::new(
            Side::Right,
            DVec3::new(1.0, 2.0, 3.0),
            EminenceShape::artisynth(12.0),
        );
        for &s in &[-3.0, -0.5, 0.0, 2.0, 7.5, 13.0, 19.0, 60.0] {
            let a = e.param_at_arc(s);
            assert!((e.arc_length(a) - s).abs() < 1e-9, "s {s}");
        }
        // On the straight part behind the rest point, arc = |a| · speed exactly.
        let a = -4.0;
        let (u, w) = e.profile(a);
        assert!((e.arc_length(a) + (u * u + w * w).sqrt()).abs() < 1e-9);
        // Along the curve, arc length exceeds the chord.
        let (u, w) = e.profile(12.0);
        assert!(e.arc_length(12.0) > (u * u + w * w).sqrt());
    }

    #[test]
    fn clearance_is_zero_on_surface_and_signed() {
        let e = Eminence::new(
            Side::Left,
            DVec3::new(47.0, 29.0, 47.0),
            EminenceShape::artisynth(12.0),
        );
        for &s in &[-1.5, 0.0, 3.0, 9.0, 17.0] {
            for &m in &[-1.0, 0.0, 2.0] {
                let p = e.point_at_arc(s, m);
                assert!(
                    e.clearance(p).abs() < 1e-6,
                    "s {s} m {m}: {}",
                    e.clearance(p)
                );
                assert!(
                    (e.clearance(p + 0.5 * DVec3::Z) - 0.5 * e.clearance(p + DVec3::Z)).abs()
                        < 0.05
                );
                assert!(e.clearance(p + 0.5 * DVec3::Z) > 0.3);
                assert!(e.clearance(p - 0.5 * DVec3::Z) < -0.3);
            }
        }
    }

    #[test]
    fn inclination_in_clinical_band() {
        let e = Eminence::new(Side::Left, DVec3::ZERO, EminenceShape::artisynth(12.0));
        let inc = e.inclination_deg(10.0);
        assert!((30.0..=45.0).contains(&inc), "{inc}");
    }

    #[test]
    fn rest_controls_give_identity() {
        let s = joint().solve(&Controls::default());
        assert!(s.pose.translation.length() < 1e-9);
        assert!(s.pose.rotation.angle_between(DQuat::IDENTITY) < 1e-9);
    }

    #[test]
    fn solved_pose_is_rigid_and_on_the_eminences() {
        let j = joint();
        let c = Controls {
            opening: 0.4,
            lateral: -0.7,
            protrusion: 0.3,
            side_play: 0.5,
            lead: -0.4,
            lift_left: 0.5,
            lift_right: 0.0,
        };
        let s = j.solve(&c);
        assert!((s.pose.transform_point(j.left.rest) - s.condyle_left).length() < 1e-9);
        assert!((s.pose.transform_point(j.right.rest) - s.condyle_right).length() < 1e-9);
        assert!(j.right.clearance(s.condyle_right).abs() < 1e-6);
        let lift = j.left.clearance(s.condyle_left);
        assert!(
            lift > 0.0 && lift <= j.params.lift_mm * 0.5 + 1e-6,
            "{lift}"
        );
    }

    #[test]
    fn lateral_moves_the_orbiting_condyle_forward_down_medially() {
        let j = joint();
        // To the actor's right: the left condyle orbits.
        let s = j.solve(&Controls {
            lateral: -1.0,
            ..Default::default()
        });
        let d = s.condyle_left - j.left.rest;
        assert!(d.dot(j.left.forward) > 5.0);
        assert!(d.z < -2.0);
        assert!(d.dot(j.left.medial) > 0.5);
        let w = s.condyle_right - j.right.rest;
        assert!(
            w.length() < d.length() * 0.35,
            "working condyle moved {w:?}"
        );
        // The lateral range shrinks as the mouth opens.
        let dx = |o: f64| {
            let a = j.solve(&Controls {
                opening: o,
                lateral: -1.0,
                ..Default::default()
            });
            let b = j.solve(&Controls {
                opening: o,
                ..Default::default()
            });
            let inc = DVec3::new(0.0, -46.0, 45.0);
            (a.pose.transform_point(inc) - b.pose.transform_point(inc))
                .x
                .abs()
        };
        assert!(dx(0.0) > dx(0.6) * 1.15, "{} vs {}", dx(0.0), dx(0.6));
    }

    #[test]
    fn condyles_never_sink_and_the_mandible_stays_rigid() {
        use rand::{RngExt, SeedableRng};
        let j = joint();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for _ in 0..300 {
            let c = Controls {
                opening: rng.random_range(0.0..1.0),
                lateral: rng.random_range(-1.0..1.0),
                protrusion: rng.random_range(-1.0..1.0),
                side_play: rng.random_range(-1.0..1.0),
                lead: rng.random_range(-1.0..1.0),
                lift_left: rng.random_range(0.0..1.0),
                lift_right: rng.random_range(0.0..1.0),
            };
            let s = j.solve(&c);
            assert!(j.left.clearance(s.condyle_left) >= -1e-9, "{c:?}");
            assert!(j.right.clearance(s.condyle_right) >= -1e-9, "{c:?}");
            assert!(
                ((s.condyle_left - s.condyle_right).length() - j.intercondylar_distance()).abs()
                    < 1e-9
            );
            assert!((s.pose.transform_point(j.left.rest) - s.condyle_left).length() < 1e-9);
        }
    }

    #[test]
    fn opening_translates_little_first_more_later() {
        let j = joint();
        let travel = |o: f64| {
            let s = j.solve(&Controls {
                opening: o,
                ..Default::default()
            });
            (s.condyle_left - j.left.rest).length()
        };
        assert!(travel(0.25) < 0.15 * travel(1.0));
        assert!(travel(1.0) - travel(0.75) > travel(0.25) - travel(0.0));
    }
}
