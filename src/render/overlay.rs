//! Tracking overlays: a camera's video frame in grey with the masks' outlines and the fitted
//! models' silhouettes drawn over it, so a reader sees at a glance where the tracker and the
//! segmentation disagree. Silhouettes are filled by the coverage rule of the counts
//! ([`crate::cpu::triangle_spans`]): the pixels drawn are the pixels the energy counts.

use crate::cpu::{Rect, triangle_spans, triangle_vertices};
use crate::shade::{Image, is_edge};
use crate::{Mask, ProjectedMesh};

/// Which pixels of a `width × height` picture something covers, row-major.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Coverage {
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// One flag per pixel.
    pub covered: Vec<bool>,
}

impl Coverage {
    /// The silhouette of a projected mesh (every triangle, front or back facing).
    pub fn of_mesh(mesh: &ProjectedMesh, width: u32, height: u32) -> Coverage {
        let mut covered = vec![false; width as usize * height as usize];
        let rect = Rect::full(width, height);
        for t in 0..mesh.triangles.len() {
            triangle_spans(triangle_vertices(mesh, t), rect, |row, x0, x1| {
                let base = row as usize * width as usize;
                covered[base + x0 as usize..=base + x1 as usize].fill(true);
            });
        }
        Coverage {
            width,
            height,
            covered,
        }
    }

    /// The teeth pixels of a mask.
    pub fn of_mask(mask: &Mask) -> Coverage {
        Coverage {
            width: mask.width,
            height: mask.height,
            covered: mask.data.iter().map(|&b| b != 0).collect(),
        }
    }

    /// The covered pixels with an uncovered 4-neighbour (or on the picture's border).
    pub fn outline(&self) -> Vec<bool> {
        let (w, h) = (self.width as usize, self.height as usize);
        let mut out = vec![false; w * h];
        for y in 0..h {
            for x in 0..w {
                out[y * w + x] = is_edge(|i| self.covered[i], w, h, x, y);
            }
        }
        out
    }
}

/// How one coverage is drawn: a translucent fill and an outline, each optional.
#[derive(Clone, Copy, Debug)]
pub struct Paint<'a> {
    /// What is drawn.
    pub coverage: &'a Coverage,
    /// Fill colour and opacity.
    pub fill: Option<([u8; 3], f32)>,
    /// Outline colour.
    pub outline: Option<[u8; 3]>,
}

/// The grey frame (`width * height` bytes) as RGB, dimmed towards white by `fade` in `[0, 1]`
/// so that colours drawn over it stand out.
pub fn grey_to_rgb(grey: &[u8], width: u32, height: u32, fade: f32) -> Image {
    let mut img = Image::filled(width, height, [255, 255, 255]);
    for (i, &g) in grey
        .iter()
        .enumerate()
        .take(width as usize * height as usize)
    {
        let v = (f32::from(g) * (1.0 - fade) + 255.0 * fade).round() as u8;
        img.rgb[3 * i..3 * i + 3].copy_from_slice(&[v, v, v]);
    }
    img
}

/// Draws `paints` over `img` in order: all fills first, then all outlines, so no fill hides
/// an outline. Paints of another size than the picture are skipped.
pub fn compose(img: &mut Image, paints: &[Paint<'_>]) {
    let (w, h) = (img.width, img.height);
    let fits = |p: &Paint<'_>| p.coverage.width == w && p.coverage.height == h;
    for p in paints.iter().filter(|p| fits(p)) {
        if let Some((c, a)) = p.fill {
            let c = c.map(f32::from);
            for (i, _) in p.coverage.covered.iter().enumerate().filter(|(_, v)| **v) {
                img.blend(i, c, a);
            }
        }
    }
    for p in paints.iter().filter(|p| fits(p)) {
        if let Some(c) = p.outline {
            for (i, _) in p.coverage.outline().iter().enumerate().filter(|(_, v)| **v) {
                img.rgb[3 * i..3 * i + 3].copy_from_slice(&c);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_square_silhouette_is_filled_and_outlined_over_the_frame() {
        let mesh = ProjectedMesh {
            vertices: vec![[2.0, 2.0], [7.0, 2.0], [7.0, 7.0], [2.0, 7.0]],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
            boi: vec![false, false],
        };
        let cov = Coverage::of_mesh(&mesh, 10, 10);
        // Top-left rule: centres 2..=6 in both directions.
        assert_eq!(cov.covered.iter().filter(|v| **v).count(), 25);
        let outline = cov.outline();
        assert!(outline[2 * 10 + 2] && outline[6 * 10 + 4] && !outline[4 * 10 + 4]);
        let mut data = vec![0u8; 100];
        data[5 * 10 + 5] = 1;
        let mask = Coverage::of_mask(&Mask {
            width: 10,
            height: 10,
            data,
        });
        let mut img = grey_to_rgb(&[100u8; 100], 10, 10, 0.5);
        assert_eq!(img.get(0, 0), [178, 178, 178]);
        compose(
            &mut img,
            &[
                Paint {
                    coverage: &cov,
                    fill: Some(([0, 0, 255], 0.5)),
                    outline: Some([0, 0, 200]),
                },
                Paint {
                    coverage: &mask,
                    fill: None,
                    outline: Some([255, 255, 0]),
                },
            ],
        );
        assert_eq!(img.get(2, 2), [0, 0, 200]);
        assert_eq!(
            img.get(5, 5),
            [255, 255, 0],
            "the mask's outline is drawn over the fill"
        );
        let inside = img.get(4, 4);
        assert!(inside[2] > inside[0] && inside[0] > 0, "{inside:?}");
        assert_eq!(img.get(9, 9), [178, 178, 178]);
    }
}
