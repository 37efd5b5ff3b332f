//! Tiled, parallel z-buffer rasterisation of prepared triangles.
//!
//! Triangles are binned into square tiles; each tile is rasterised on its own
//! into a private sample buffer (visibility first, shading only for the
//! visible sample), so tiles run in parallel without shared mutable state and
//! the result does not depend on scheduling.

use crate::BACKGROUND_PART;
use crate::prepare::ScreenTri;
use rayon::prelude::*;

/// Tile edge in pixels.
const TILE: u32 = 16;

/// Sample-buffer marker for "no triangle".
const NONE: u32 = u32::MAX;

/// Per-worker scratch, reused across tiles to avoid allocation per tile.
struct Scratch {
    /// Nearest `1/z` per sample (larger is nearer; 0 is empty).
    inv_z: Vec<f64>,
    /// Index of the nearest triangle per sample.
    tri: Vec<u32>,
    /// Sample x and y positions of the current tile.
    xs: Vec<f64>,
    ys: Vec<f64>,
}

/// A finished tile.
struct TileOut {
    x0: u32,
    y0: u32,
    w: u32,
    rgba: Vec<[f32; 4]>,
    depth: Vec<f32>,
    part: Vec<u8>,
}

/// Output buffers: straight RGBA, depth and part id.
pub(crate) type Buffers = (Vec<[f32; 4]>, Vec<f32>, Vec<u8>);

/// Rasterises `tris` into a `width x height` image with `s x s` samples per
/// pixel (`s` odd) over straight-alpha `background`.
pub(crate) fn rasterize(
    tris: &[ScreenTri<'_>],
    width: u32,
    height: u32,
    s: u32,
    background: [f32; 4],
) -> Buffers {
    let tiles_x = width.div_ceil(TILE);
    let tiles_y = height.div_ceil(TILE);
    let bins = bin(tris, width, height, tiles_x, tiles_y);

    let tiles: Vec<TileOut> = bins
        .par_iter()
        .enumerate()
        .map_init(
            || {
                let n = (TILE * s) as usize;
                Scratch {
                    inv_z: vec![0.0; n * n],
                    tri: vec![NONE; n * n],
                    xs: Vec::with_capacity(n),
                    ys: Vec::with_capacity(n),
                }
            },
            |scratch, (t, bin)| {
                let tx = t as u32 % tiles_x;
                let ty = t as u32 / tiles_x;
                let x0 = tx * TILE;
                let y0 = ty * TILE;
                let w = TILE.min(width - x0);
                let h = TILE.min(height - y0);
                raster_tile(tris, bin, x0, y0, w, h, s, background, scratch)
            },
        )
        .collect();

    let n = width as usize * height as usize;
    let mut rgba = vec![[0.0; 4]; n];
    let mut depth = vec![0.0; n];
    let mut part = vec![BACKGROUND_PART; n];
    for tile in &tiles {
        let w = tile.w as usize;
        for (r, ((c, d), p)) in tile
            .rgba
            .chunks_exact(w)
            .zip(tile.depth.chunks_exact(w))
            .zip(tile.part.chunks_exact(w))
            .enumerate()
        {
            let start = (tile.y0 as usize + r) * width as usize + tile.x0 as usize;
            rgba[start..start + w].copy_from_slice(c);
            depth[start..start + w].copy_from_slice(d);
            part[start..start + w].copy_from_slice(p);
        }
    }
    (rgba, depth, part)
}

/// Lists, per tile, the triangles whose bounding box touches it, in
/// triangle order (which fixes the depth-tie winner).
fn bin(
    tris: &[ScreenTri<'_>],
    width: u32,
    height: u32,
    tiles_x: u32,
    tiles_y: u32,
) -> Vec<Vec<u32>> {
    let mut bins = vec![Vec::new(); (tiles_x * tiles_y) as usize];
    let clamp = |v: f64, n: u32| v.floor().clamp(0.0, f64::from(n - 1)) as u32;
    for (k, t) in tris.iter().enumerate() {
        let (px0, px1) = (clamp(t.min.x, width), clamp(t.max.x, width));
        let (py0, py1) = (clamp(t.min.y, height), clamp(t.max.y, height));
        for ty in py0 / TILE..=py1 / TILE {
            for tx in px0 / TILE..=px1 / TILE {
                bins[(ty * tiles_x + tx) as usize].push(k as u32);
            }
        }
    }
    bins
}

/// Sample positions `i + (a + 0.5) / s` for pixels `first..first + count`.
fn sample_positions(out: &mut Vec<f64>, first: u32, count: u32, s: u32) {
    out.clear();
    for i in first..first + count {
        for a in 0..s {
            out.push(f64::from(i) + (f64::from(a) + 0.5) / f64::from(s));
        }
    }
}

/// Range of sample indices (of `n` starting at pixel `first`) that may lie
/// in `[lo, hi]`; conservative, the edge tests decide exactly.
fn sample_range(lo: f64, hi: f64, first: u32, s: u32, n: usize) -> (usize, usize) {
    let to_index = |v: f64| (v - f64::from(first)) * f64::from(s) - 0.5;
    let a = to_index(lo).floor().clamp(0.0, n as f64) as usize;
    let b = (to_index(hi).ceil() + 1.0).clamp(0.0, n as f64) as usize;
    (a, b)
}

#[allow(clippy::too_many_arguments)]
fn raster_tile(
    tris: &[ScreenTri<'_>],
    bin: &[u32],
    x0: u32,
    y0: u32,
    w: u32,
    h: u32,
    s: u32,
    background: [f32; 4],
    scratch: &mut Scratch,
) -> TileOut {
    let sw = (w * s) as usize;
    let sh = (h * s) as usize;
    let Scratch { inv_z, tri, xs, ys } = scratch;
    inv_z[..sw * sh].fill(0.0);
    tri[..sw * sh].fill(NONE);
    sample_positions(xs, x0, w, s);
    sample_positions(ys, y0, h, s);

    for &k in bin {
        let t = &tris[k as usize];
        let (kx0, kx1) = sample_range(t.min.x, t.max.x, x0, s, sw);
        let (ky0, ky1) = sample_range(t.min.y, t.max.y, y0, s, sh);
        let [e0, e1, e2] = t.edges;
        for (ky, &y) in (ky0..ky1).zip(&ys[ky0..ky1]) {
            let (r0, r1, r2) = (e0.row(y), e1.row(y), e2.row(y));
            let row = ky * sw;
            let depth_row = &mut inv_z[row + kx0..row + kx1];
            let tri_row = &mut tri[row + kx0..row + kx1];
            for ((&x, best), id) in xs[kx0..kx1].iter().zip(depth_row).zip(tri_row) {
                // Same expression as `Edge::eval`, with the row term hoisted.
                let w0 = r0 - e0.dy * (x - e0.ox);
                let w1 = r1 - e1.dy * (x - e1.ox);
                let w2 = r2 - e2.dy * (x - e2.ox);
                if !(e0.covers(w0) && e1.covers(w1) && e2.covers(w2)) {
                    continue;
                }
                let sum = w0 + w1 + w2;
                if sum.is_nan() || sum <= 0.0 {
                    continue;
                }
                let iz = (w0 * t.inv_z[0] + w1 * t.inv_z[1] + w2 * t.inv_z[2]) / sum;
                // Strictly nearer wins, so exact ties keep the earlier triangle.
                if iz > *best {
                    *best = iz;
                    *id = k;
                }
            }
        }
    }

    resolve(tris, x0, y0, w, h, s, background, scratch)
}

/// Shades the visible samples and reduces them to pixels.
#[allow(clippy::too_many_arguments)]
fn resolve(
    tris: &[ScreenTri<'_>],
    x0: u32,
    y0: u32,
    w: u32,
    h: u32,
    s: u32,
    background: [f32; 4],
    scratch: &Scratch,
) -> TileOut {
    let n_px = (w * h) as usize;
    let mut out = TileOut {
        x0,
        y0,
        w,
        rgba: Vec::with_capacity(n_px),
        depth: Vec::with_capacity(n_px),
        part: Vec::with_capacity(n_px),
    };
    let sw = (w * s) as usize;
    let su = s as usize;
    let centre = su / 2;
    let n_samples = (s * s) as f32;
    let [bg_r, bg_g, bg_b, bg_a] = background;
    for py in 0..h as usize {
        for px in 0..w as usize {
            let mut sum = [0.0f32; 3];
            let mut covered = 0u32;
            let mut depth = 0.0f32;
            let mut part = BACKGROUND_PART;
            for b in 0..su {
                let ky = py * su + b;
                for a in 0..su {
                    let kx = px * su + a;
                    let idx = ky * sw + kx;
                    let k = scratch.tri[idx];
                    if k == NONE {
                        continue;
                    }
                    let t = &tris[k as usize];
                    let c = shade(t, scratch.xs[kx], scratch.ys[ky]);
                    for (acc, v) in sum.iter_mut().zip(c) {
                        *acc += v;
                    }
                    covered += 1;
                    if a == centre && b == centre {
                        depth = (1.0 / scratch.inv_z[idx]) as f32;
                        part = t.part;
                    }
                }
            }
            // Composite in premultiplied form, then un-premultiply: with a
            // transparent background this is the mean over covered samples.
            let uncovered = (s * s - covered) as f32;
            let alpha = (covered as f32 + uncovered * bg_a) / n_samples;
            let rgba = if alpha > 0.0 {
                let bg = [bg_r, bg_g, bg_b];
                let mut c = [0.0; 4];
                for i in 0..3 {
                    let premul = (sum[i] + uncovered * bg_a * bg[i]) / n_samples;
                    c[i] = (premul / alpha).clamp(0.0, 1.0);
                }
                c[3] = alpha.clamp(0.0, 1.0);
                c
            } else {
                [bg_r, bg_g, bg_b, 0.0]
            };
            out.rgba.push(rgba);
            out.depth.push(depth);
            out.part.push(part);
        }
    }
    out
}

/// Colour of a visible sample.
#[inline]
fn shade(t: &ScreenTri<'_>, x: f64, y: f64) -> [f32; 3] {
    let mut c = t.colour;
    if let Some(tex) = t.texture
        && let Some((_, uv)) = t.interpolate(x, y)
    {
        let texel = tex.sample(uv.as_vec2());
        for (ci, ti) in c.iter_mut().zip(texel) {
            *ci *= ti;
        }
    }
    // NaN-safe clamp: non-finite colours become black rather than spreading.
    c.map(|v| if v > 0.0 { v.min(1.0) } else { 0.0 })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::RenderOptions;
    use crate::prepare::Context;
    use glam::{Vec2, Vec3};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use screwsplat_math::{Camera, Intrinsics, Rigid};
    use screwsplat_scene::{Material, Mesh, Triangle};

    /// A jittered grid mesh at z = 1 seen by an identity camera, prepared.
    /// With `snap`, vertices sit on an 8 x 8 per pixel sample grid.
    fn jittered_grid(rng: &mut ChaCha8Rng, n: usize, snap: bool) -> Vec<ScreenTri<'static>> {
        let k = Intrinsics {
            fx: 64.0,
            fy: 64.0,
            cx: 32.0,
            cy: 32.0,
            width: 64,
            height: 64,
        };
        let cam = Camera::new(k, Rigid::IDENTITY);
        let ctx = Context::new(&cam, &RenderOptions::default());
        let mesh: &'static Mesh = Box::leak(Box::new(Mesh {
            triangles: vec![],
            materials: vec![Material::solid("m", [1.0; 3])],
        }));
        let mut pts = vec![vec![Vec3::ZERO; n + 1]; n + 1];
        for (j, row) in pts.iter_mut().enumerate() {
            for (i, p) in row.iter_mut().enumerate() {
                let mut x = -0.4 + 0.8 * i as f32 / n as f32;
                let mut y = -0.4 + 0.8 * j as f32 / n as f32;
                let inner = i > 0 && j > 0 && i < n && j < n;
                if inner {
                    let jitter = 0.25 * 0.8 / n as f32;
                    x += rng.random_range(-jitter..jitter);
                    y += rng.random_range(-jitter..jitter);
                }
                if snap {
                    // Put vertices on sample positions to stress the ties.
                    // (dyadic, so exact in f32 and after projection).
                    let on_grid = |v: f32| {
                        let u = (((v * 64.0 + 32.0) * 8.0 - 0.5).round() + 0.5) / 8.0;
                        (u - 32.0) / 64.0
                    };
                    x = on_grid(x);
                    y = on_grid(y);
                }
                *p = Vec3::new(x, y, 1.0);
            }
        }
        let mut out = Vec::new();
        for j in 0..n {
            for i in 0..n {
                let (a, b, c, d) = (pts[j][i], pts[j][i + 1], pts[j + 1][i + 1], pts[j + 1][i]);
                // Alternate the diagonal and the winding.
                let tris = if (i + j) % 2 == 0 {
                    [[a, b, c], [a, c, d]]
                } else {
                    [[b, d, a], [b, c, d]]
                };
                for p in tris {
                    let t = Triangle {
                        p,
                        uv: [Vec2::ZERO; 3],
                        material: 0,
                    };
                    out.extend(ctx.prepare(&t, mesh, 0).into_iter().flatten());
                }
            }
        }
        out
    }

    /// Every sample strictly inside a triangulated region is covered by
    /// exactly one triangle, including samples on shared edges and vertices.
    #[test]
    fn shared_edges_cover_each_sample_exactly_once() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for (n, snap) in [(4, false), (7, true), (12, false), (12, true)] {
            let tris = jittered_grid(&mut rng, n, snap);
            assert_eq!(tris.len(), 2 * n * n);
            let (lo, hi) = {
                let lo = tris.iter().map(|t| t.min).reduce(|a, b| a.min(b)).unwrap();
                let hi = tris.iter().map(|t| t.max).reduce(|a, b| a.max(b)).unwrap();
                (lo, hi)
            };
            let s = 8.0;
            let mut on_edge = 0;
            for sy in 0..64 * 8 {
                for sx in 0..64 * 8 {
                    let x = (sx as f64 + 0.5) / s;
                    let y = (sy as f64 + 0.5) / s;
                    // Keep clear of the outer boundary, which has no neighbour.
                    if x <= lo.x + 0.5 || x >= hi.x - 0.5 || y <= lo.y + 0.5 || y >= hi.y - 0.5 {
                        continue;
                    }
                    let count = tris.iter().filter(|t| t.covers(x, y)).count();
                    assert_eq!(
                        count, 1,
                        "sample ({x}, {y}) covered {count} times (n = {n})"
                    );
                    if tris
                        .iter()
                        .any(|t| t.edges.iter().any(|e| e.eval(x, y) == 0.0))
                    {
                        on_edge += 1;
                    }
                }
            }
            if snap {
                assert!(on_edge > 20, "only {on_edge} samples on edges");
            }
        }
    }

    #[test]
    fn sample_positions_put_the_centre_sample_on_the_pixel_centre() {
        let mut xs = Vec::new();
        for s in [1, 3, 5, 7, 9, 15] {
            sample_positions(&mut xs, 10, 3, s);
            for p in 0..3 {
                let c = xs[p * s as usize + s as usize / 2];
                assert_eq!(c, 10.0 + p as f64 + 0.5);
            }
        }
    }
}
