//! Closest-point queries on a triangle mesh and similarity alignment of point sets.
//!
//! The actor needs both to build its anatomy: finding tooth contact when it closes the CT
//! mandible into occlusion, and placing the SJTU crown scans on the CT dentition by ICP
//! (iterative closest point with a similarity transform). A uniform grid is enough here:
//! the meshes have a few thousand near-uniform triangles and queries have a known radius.

use glam::{DMat3, DVec3};
use jawkit_geometry::Mesh;

/// The closest point of triangle `(a, b, c)` to `p` (Ericson, *Real-Time Collision Detection*,
/// §5.1.5): the Voronoi region of `p` decides between a vertex, an edge and the face.
pub fn closest_point_on_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}

/// A uniform grid over the triangles of a mesh for closest-point queries within a radius.
pub struct TriangleGrid {
    corners: Vec<[DVec3; 3]>,
    origin: DVec3,
    cell: f64,
    dims: [usize; 3],
    /// `starts[c]..starts[c + 1]` indexes `items` for cell `c`.
    starts: Vec<u32>,
    items: Vec<u32>,
}

impl TriangleGrid {
    /// Builds the grid with cubic cells of side `cell` (mm).
    pub fn new(mesh: &Mesh, cell: f64) -> Self {
        assert!(cell > 0.0, "grid cell must be positive");
        let corners: Vec<[DVec3; 3]> = (0..mesh.triangles.len())
            .map(|i| mesh.triangle_positions(i))
            .collect();
        let (lo, hi) = mesh.bounds();
        let origin = lo - DVec3::splat(cell);
        let extent = (hi - lo) + DVec3::splat(2.0 * cell);
        let dims = [
            ((extent.x / cell).ceil() as usize).max(1),
            ((extent.y / cell).ceil() as usize).max(1),
            ((extent.z / cell).ceil() as usize).max(1),
        ];
        let ncell = dims[0] * dims[1] * dims[2];
        let mut counts = vec![0u32; ncell + 1];
        let cell_range = |t: &[DVec3; 3]| {
            let tlo = t[0].min(t[1]).min(t[2]);
            let thi = t[0].max(t[1]).max(t[2]);
            let a = ((tlo - origin) / cell).floor();
            let b = ((thi - origin) / cell).floor();
            (a, b)
        };
        let index = |x: usize, y: usize, z: usize| (z * dims[1] + y) * dims[0] + x;
        for t in &corners {
            let (a, b) = cell_range(t);
            for z in a.z as usize..=b.z as usize {
                for y in a.y as usize..=b.y as usize {
                    for x in a.x as usize..=b.x as usize {
                        counts[index(x, y, z) + 1] += 1;
                    }
                }
            }
        }
        for i in 0..ncell {
            counts[i + 1] += counts[i];
        }
        let starts = counts.clone();
        let mut fill = counts;
        let mut items = vec![0u32; starts[ncell] as usize];
        for (ti, t) in corners.iter().enumerate() {
            let (a, b) = cell_range(t);
            for z in a.z as usize..=b.z as usize {
                for y in a.y as usize..=b.y as usize {
                    for x in a.x as usize..=b.x as usize {
                        let c = index(x, y, z);
                        items[fill[c] as usize] = ti as u32;
                        fill[c] += 1;
                    }
                }
            }
        }
        Self {
            corners,
            origin,
            cell,
            dims,
            starts,
            items,
        }
    }

    /// The closest surface point to `p` if one lies within `radius`: `(distance, point)`.
    /// Ties between triangles go to the lowest triangle index, so the answer is deterministic.
    ///
    /// Searches growing cubes (half a cell, then doubling up to `radius`): a triangle within
    /// distance r of `p` touches the cube of half-side r around it, so the first cube that
    /// holds a hit within its own r holds the closest point.
    pub fn closest_within(&self, p: DVec3, radius: f64) -> Option<(f64, DVec3)> {
        let mut r = (0.5 * self.cell).min(radius);
        loop {
            if let Some(hit) = self.closest_in_cube(p, r) {
                return Some(hit);
            }
            if r >= radius {
                return None;
            }
            r = (2.0 * r).min(radius);
        }
    }

    fn closest_in_cube(&self, p: DVec3, radius: f64) -> Option<(f64, DVec3)> {
        let lo = ((p - DVec3::splat(radius) - self.origin) / self.cell).floor();
        let hi = ((p + DVec3::splat(radius) - self.origin) / self.cell).floor();
        let clamp = |v: f64, n: usize| -> Option<usize> {
            if v < 0.0 {
                Some(0)
            } else if v as usize >= n {
                None
            } else {
                Some(v as usize)
            }
        };
        if hi.x < 0.0 || hi.y < 0.0 || hi.z < 0.0 {
            return None;
        }
        let (x0, y0, z0) = (
            clamp(lo.x, self.dims[0])?,
            clamp(lo.y, self.dims[1])?,
            clamp(lo.z, self.dims[2])?,
        );
        let x1 = (hi.x as usize).min(self.dims[0] - 1);
        let y1 = (hi.y as usize).min(self.dims[1] - 1);
        let z1 = (hi.z as usize).min(self.dims[2] - 1);
        let mut best: Option<(f64, u32, DVec3)> = None;
        for z in z0..=z1 {
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let c = (z * self.dims[1] + y) * self.dims[0] + x;
                    for &ti in &self.items[self.starts[c] as usize..self.starts[c + 1] as usize] {
                        let [a, b, cc] = self.corners[ti as usize];
                        let q = closest_point_on_triangle(p, a, b, cc);
                        let d = (q - p).length();
                        let better = match best {
                            None => true,
                            Some((bd, bi, _)) => d < bd || (d == bd && ti < bi),
                        };
                        if better {
                            best = Some((d, ti, q));
                        }
                    }
                }
            }
        }
        best.filter(|(d, _, _)| *d <= radius)
            .map(|(d, _, q)| (d, q))
    }
}

/// A similarity transform `x ↦ s R x + t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Similarity {
    /// Uniform scale.
    pub scale: f64,
    /// Rotation matrix.
    pub rotation: DMat3,
    /// Translation (mm).
    pub translation: DVec3,
}

impl Similarity {
    /// The identity.
    pub const IDENTITY: Similarity = Similarity {
        scale: 1.0,
        rotation: DMat3::IDENTITY,
        translation: DVec3::ZERO,
    };

    /// Applies the transform to a point.
    pub fn apply(&self, p: DVec3) -> DVec3 {
        self.scale * (self.rotation * p) + self.translation
    }

    /// `self ∘ other`: first `other`, then `self`.
    pub fn compose(&self, other: &Similarity) -> Similarity {
        Similarity {
            scale: self.scale * other.scale,
            rotation: self.rotation * other.rotation,
            translation: self.apply(other.translation),
        }
    }
}

/// The least-squares similarity taking `src[i]` to `dst[i]` (Umeyama 1991, "Least-squares
/// estimation of transformation parameters between two point patterns"), with the reflection
/// guard of the SVD solution. With `with_scale == false` it is the Kabsch rigid fit.
pub fn umeyama(src: &[DVec3], dst: &[DVec3], with_scale: bool) -> Similarity {
    assert_eq!(src.len(), dst.len(), "umeyama needs paired points");
    assert!(src.len() >= 3, "umeyama needs at least 3 pairs");
    let n = src.len() as f64;
    let ms = src.iter().copied().sum::<DVec3>() / n;
    let md = dst.iter().copied().sum::<DVec3>() / n;
    let mut cov = nalgebra::Matrix3::<f64>::zeros();
    let mut var_s = 0.0;
    for (s, d) in src.iter().zip(dst) {
        let a = *s - ms;
        let b = *d - md;
        var_s += a.length_squared();
        cov += nalgebra::Vector3::new(b.x, b.y, b.z)
            * nalgebra::Vector3::new(a.x, a.y, a.z).transpose();
    }
    cov /= n;
    var_s /= n;
    let svd = cov.svd(true, true);
    let u = svd.u.expect("svd u");
    let vt = svd.v_t.expect("svd v_t");
    let mut e = nalgebra::Matrix3::<f64>::identity();
    if (u * vt).determinant() < 0.0 {
        e[(2, 2)] = -1.0;
    }
    let r = u * e * vt;
    let trace_ds: f64 = (0..3).map(|i| svd.singular_values[i] * e[(i, i)]).sum();
    let scale = if with_scale && var_s > 0.0 {
        trace_ds / var_s
    } else {
        1.0
    };
    let rotation = DMat3::from_cols(
        DVec3::new(r[(0, 0)], r[(1, 0)], r[(2, 0)]),
        DVec3::new(r[(0, 1)], r[(1, 1)], r[(2, 1)]),
        DVec3::new(r[(0, 2)], r[(1, 2)], r[(2, 2)]),
    );
    let translation = md - scale * (rotation * ms);
    Similarity {
        scale,
        rotation,
        translation,
    }
}

/// Result of [`icp_similarity`].
#[derive(Clone, Copy, Debug)]
pub struct IcpFit {
    /// The fitted transform from source to target.
    pub transform: Similarity,
    /// Root-mean-square distance of the kept (untrimmed) pairs at the end (mm).
    pub rms: f64,
    /// Fraction of source points that found a target point within the radius.
    pub matched: f64,
}

/// Iterative closest point with a similarity transform: source points are matched to their
/// closest point on the target surface within `radius`, the worst `trim` fraction of pairs is
/// dropped, and the similarity is refitted, for `iterations` rounds from `initial`.
pub fn icp_similarity(
    source: &[DVec3],
    target: &TriangleGrid,
    initial: Similarity,
    radius: f64,
    trim: f64,
    iterations: usize,
) -> IcpFit {
    let mut current = initial;
    let mut rms = f64::INFINITY;
    let mut matched = 0.0;
    for _ in 0..iterations {
        let mut pairs: Vec<(f64, DVec3, DVec3)> = source
            .iter()
            .filter_map(|&p| {
                let q = current.apply(p);
                target.closest_within(q, radius).map(|(d, c)| (d, p, c))
            })
            .collect();
        matched = pairs.len() as f64 / source.len().max(1) as f64;
        if pairs.len() < 10 {
            break;
        }
        // Stable sort keeps equal distances in source order: deterministic.
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        let keep = ((pairs.len() as f64) * (1.0 - trim)).ceil() as usize;
        let kept = &pairs[..keep.max(10).min(pairs.len())];
        rms = (kept.iter().map(|(d, _, _)| d * d).sum::<f64>() / kept.len() as f64).sqrt();
        let src: Vec<DVec3> = kept.iter().map(|(_, p, _)| *p).collect();
        let dst: Vec<DVec3> = kept.iter().map(|(_, _, c)| *c).collect();
        current = umeyama(&src, &dst, true);
    }
    IcpFit {
        transform: current,
        rms,
        matched,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DQuat;

    fn tetra() -> Mesh {
        Mesh {
            positions: vec![
                DVec3::ZERO,
                DVec3::X * 10.0,
                DVec3::Y * 10.0,
                DVec3::Z * 10.0,
            ],
            triangles: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
            boi: vec![false; 4],
        }
    }

    #[test]
    fn closest_point_regions() {
        let (a, b, c) = (DVec3::ZERO, DVec3::X, DVec3::Y);
        assert!(
            (closest_point_on_triangle(DVec3::new(0.2, 0.2, 5.0), a, b, c)
                - DVec3::new(0.2, 0.2, 0.0))
            .length()
                < 1e-15
        );
        assert_eq!(
            closest_point_on_triangle(DVec3::new(-1.0, -1.0, 0.0), a, b, c),
            a
        );
        assert_eq!(
            closest_point_on_triangle(DVec3::new(3.0, -0.5, 1.0), a, b, c),
            b
        );
        let e = closest_point_on_triangle(DVec3::new(0.5, -2.0, 0.0), a, b, c);
        assert!((e - DVec3::new(0.5, 0.0, 0.0)).length() < 1e-15);
        let h = closest_point_on_triangle(DVec3::new(1.0, 1.0, 0.0), a, b, c);
        assert!((h - DVec3::new(0.5, 0.5, 0.0)).length() < 1e-15);
    }

    #[test]
    fn grid_matches_brute_force() {
        let m = tetra();
        let g = TriangleGrid::new(&m, 1.5);
        for k in 0..200 {
            let t = k as f64;
            let p = DVec3::new(
                (t * 0.37).sin() * 8.0 + 3.0,
                (t * 0.71).cos() * 8.0 + 3.0,
                (t * 0.13).sin() * 8.0 + 3.0,
            );
            let brute = (0..4)
                .map(|i| {
                    let [a, b, c] = m.triangle_positions(i);
                    (closest_point_on_triangle(p, a, b, c) - p).length()
                })
                .fold(f64::INFINITY, f64::min);
            match g.closest_within(p, 3.0) {
                Some((d, _)) => assert!((d - brute).abs() < 1e-12, "{d} vs {brute}"),
                None => assert!(brute > 3.0, "missed a point at {brute}"),
            }
        }
    }

    #[test]
    fn umeyama_recovers_similarity() {
        let truth = Similarity {
            scale: 1.07,
            rotation: DMat3::from_quat(DQuat::from_euler(glam::EulerRot::XYZ, 0.3, -0.5, 1.2)),
            translation: DVec3::new(3.0, -4.0, 10.0),
        };
        let src: Vec<DVec3> = (0..20)
            .map(|i| {
                let t = i as f64;
                DVec3::new(t.sin() * 5.0, (t * 1.3).cos() * 7.0, t * 0.4)
            })
            .collect();
        let dst: Vec<DVec3> = src.iter().map(|&p| truth.apply(p)).collect();
        let fit = umeyama(&src, &dst, true);
        assert!((fit.scale - truth.scale).abs() < 1e-12);
        assert!((fit.rotation - truth.rotation).abs_diff_eq(DMat3::ZERO, 1e-12));
        assert!((fit.translation - truth.translation).length() < 1e-10);
        let rigid = umeyama(
            &src,
            &src.iter().map(|&p| truth.rotation * p).collect::<Vec<_>>(),
            false,
        );
        assert_eq!(rigid.scale, 1.0);
        assert!((rigid.rotation - truth.rotation).abs_diff_eq(DMat3::ZERO, 1e-12));
    }

    #[test]
    fn icp_recovers_small_offset() {
        // Dense points sampled on the tetrahedron's faces, moved a little: ICP brings them back.
        let m = tetra();
        let mut src = Vec::new();
        for i in 0..4 {
            let [a, b, c] = m.triangle_positions(i);
            for u in 0..8 {
                for v in 0..(8 - u) {
                    let (fu, fv) = (u as f64 / 8.0 + 0.03, v as f64 / 8.0 + 0.03);
                    src.push(a + (b - a) * fu + (c - a) * fv);
                }
            }
        }
        let g = TriangleGrid::new(&m, 2.0);
        let offset = Similarity {
            scale: 1.0,
            rotation: DMat3::from_quat(DQuat::from_rotation_z(0.03)),
            translation: DVec3::new(0.3, -0.2, 0.1),
        };
        let moved: Vec<DVec3> = src.iter().map(|&p| offset.apply(p)).collect();
        let fit = icp_similarity(&moved, &g, Similarity::IDENTITY, 3.0, 0.0, 60);
        assert!(fit.rms < 0.02, "rms {}", fit.rms);
        assert!(fit.matched > 0.99);
    }
}
