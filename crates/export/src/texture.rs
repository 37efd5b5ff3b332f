//! Colour for the URDF's visual meshes: each vertex takes the colour of
//! the nearest Gaussians of its part, and the colours are baked into a
//! texture (one small cell per triangle, its texels interpolating the
//! corners' colours), which simulators and mesh viewers read through the
//! OBJ's material.

use crate::{ExportError, Result};
use glam::DVec3;
use image::{Rgb, RgbImage};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use screwsplat_model::Model;

/// Gaussians averaged for each vertex's colour.
const NEAREST: usize = 8;
/// Texels per side of a triangle's cell.
const CELL: u32 = 4;
/// Gaussians fainter than this do not colour vertices (floaters and the
/// near-transparent fringe).
const MIN_OPACITY: f64 = 0.2;

/// The Gaussians of one part at the model's reference pose: centres,
/// view-independent colours and weights.
pub(crate) struct PartColours {
    tree: Option<ImmutableKdTree<f64, 3>>,
    colours: Vec<[f64; 3]>,
    weights: Vec<f64>,
}

impl PartColours {
    /// The Gaussians whose most probable part is `part`.
    pub(crate) fn new(model: &Model, part: usize) -> Self {
        let g = &model.gaussians;
        let (mut points, mut colours, mut weights) = (Vec::new(), Vec::new(), Vec::new());
        for i in 0..g.len() {
            let opacity = 1.0 / (1.0 + (-g.opacity_logits[i] as f64).exp());
            if model.dominant_part(i) != part || opacity < MIN_OPACITY {
                continue;
            }
            let m = g.means[i].map(f64::from);
            if !m.iter().all(|v| v.is_finite()) {
                continue;
            }
            let dc = &g.sh[i * g.sh_coeffs * 3..i * g.sh_coeffs * 3 + 3];
            points.push(m);
            colours.push(std::array::from_fn(|c| {
                (screwsplat_render::SH_C0 as f64 * dc[c] as f64 + 0.5).clamp(0.0, 1.0)
            }));
            weights.push(opacity);
        }
        let tree = (!points.is_empty())
            .then(|| ImmutableKdTree::new_from_slice(&points).ok())
            .flatten();
        Self {
            tree,
            colours,
            weights,
        }
    }

    /// The colour at `p` (scene frame): the opacity- and inverse-distance-
    /// weighted mean of the nearest Gaussians' colours; `None` without any.
    pub(crate) fn at(&self, p: DVec3) -> Option<[f64; 3]> {
        let tree = self.tree.as_ref()?;
        let hits = tree
            .query(&p.to_array())
            .nearest_n::<SquaredEuclidean<f64>>(std::num::NonZeroUsize::new(NEAREST)?)
            .execute();
        let (mut sum, mut wsum) = ([0.0; 3], 0.0);
        for h in hits {
            let i = h.item as usize;
            let w = self.weights[i] / (h.distance + 1e-8);
            for (s, c) in sum.iter_mut().zip(self.colours[i]) {
                *s += w * c;
            }
            wsum += w;
        }
        (wsum > 0.0).then(|| sum.map(|s| s / wsum))
    }
}

/// A texture and three texture coordinates per triangle.
pub(crate) struct Baked {
    /// The texture.
    pub texture: RgbImage,
    /// OBJ texture coordinates (`v` up), three per triangle.
    pub uvs: Vec<[f32; 2]>,
}

/// Bakes per-vertex `colours` of a mesh with `triangles` into a texture:
/// triangle `t` gets cell `t` of a square grid, its corners at three
/// corners of the cell (half a texel in), and every texel of the cell the
/// corners' colours interpolated at its centre (extrapolated and clamped
/// outside the triangle, so that filtering at the edges blends nothing
/// foreign).
pub(crate) fn bake(triangles: &[[u32; 3]], colours: &[[f64; 3]]) -> Result<Baked> {
    if let Some(t) = triangles
        .iter()
        .find(|t| t.iter().any(|&v| v as usize >= colours.len()))
    {
        return Err(ExportError::Options(format!(
            "triangle {t:?} names a vertex beyond the {} coloured ones",
            colours.len()
        )));
    }
    let cells = (triangles.len().max(1) as f64).sqrt().ceil() as u32;
    let side = cells * CELL;
    let mut texture = RgbImage::new(side, side);
    let mut uvs = Vec::with_capacity(3 * triangles.len());
    let inset = 0.5;
    let span = CELL as f64 - 2.0 * inset;
    for (t, tri) in triangles.iter().enumerate() {
        let (cx, cy) = ((t as u32 % cells) * CELL, (t as u32 / cells) * CELL);
        // Corners in texel space: a, a + span x, a + span y.
        let a = (cx as f64 + inset, cy as f64 + inset);
        let corners = [a, (a.0 + span, a.1), (a.0, a.1 + span)];
        for (x, y) in corners {
            uvs.push([(x / side as f64) as f32, (1.0 - y / side as f64) as f32]);
        }
        let [c0, c1, c2] = tri.map(|v| colours[v as usize]);
        for ty in 0..CELL {
            for tx in 0..CELL {
                // Barycentric weights of the texel centre.
                let u = ((cx + tx) as f64 + 0.5 - a.0) / span;
                let v = ((cy + ty) as f64 + 0.5 - a.1) / span;
                let rgb: [u8; 3] = std::array::from_fn(|k| {
                    let c = (1.0 - u - v) * c0[k] + u * c1[k] + v * c2[k];
                    (c.clamp(0.0, 1.0) * 255.0).round() as u8
                });
                texture.put_pixel(cx + tx, cy + ty, Rgb(rgb));
            }
        }
    }
    Ok(Baked { texture, uvs })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bilinear lookup of an OBJ texture coordinate.
    fn sample(tex: &RgbImage, uv: [f64; 2]) -> [f64; 3] {
        let (w, h) = tex.dimensions();
        let x = uv[0] * w as f64 - 0.5;
        let y = (1.0 - uv[1]) * h as f64 - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let px = |x: f64, y: f64| {
            let p = tex.get_pixel(
                x.clamp(0.0, w as f64 - 1.0) as u32,
                y.clamp(0.0, h as f64 - 1.0) as u32,
            );
            p.0.map(|c| c as f64 / 255.0)
        };
        let (a, b, c, d) = (
            px(x0, y0),
            px(x0 + 1.0, y0),
            px(x0, y0 + 1.0),
            px(x0 + 1.0, y0 + 1.0),
        );
        std::array::from_fn(|k| {
            (1.0 - fy) * ((1.0 - fx) * a[k] + fx * b[k]) + fy * ((1.0 - fx) * c[k] + fx * d[k])
        })
    }

    #[test]
    fn the_texture_gives_back_each_corner_and_the_colours_between() {
        // A fan of triangles sharing vertex 0, each corner another colour.
        let colours: Vec<[f64; 3]> = (0..12)
            .map(|i| {
                [
                    i as f64 / 11.0,
                    1.0 - i as f64 / 11.0,
                    ((i * 5) % 12) as f64 / 11.0,
                ]
            })
            .collect();
        let triangles: Vec<[u32; 3]> = (1..11).map(|i| [0, i, i + 1]).collect();
        let baked = bake(&triangles, &colours).unwrap();
        assert_eq!(baked.uvs.len(), 3 * triangles.len());
        for (t, tri) in triangles.iter().enumerate() {
            let uv = |k: usize| baked.uvs[3 * t + k].map(f64::from);
            for k in 0..3 {
                let got = sample(&baked.texture, uv(k));
                let want = colours[tri[k] as usize];
                for c in 0..3 {
                    assert!(
                        (got[c] - want[c]).abs() < 1.5 / 255.0,
                        "triangle {t} corner {k}: {got:?} vs {want:?}"
                    );
                }
            }
            // The centroid is the mean of the corners (the texture is linear
            // over the cell).
            let centre = [0, 1].map(|d| (uv(0)[d] + uv(1)[d] + uv(2)[d]) / 3.0);
            let got = sample(&baked.texture, centre);
            for c in 0..3 {
                let want = tri.iter().map(|&v| colours[v as usize][c]).sum::<f64>() / 3.0;
                assert!((got[c] - want).abs() < 1.5 / 255.0, "triangle {t} centre");
            }
        }
        let err = bake(&[[0, 1, 12]], &colours).err().unwrap().to_string();
        assert!(err.contains("beyond the 12"), "{err}");
    }
}
