//! Procedural geometry and textures for the built-in objects: axis-aligned
//! boxes with physically scaled UVs and deterministic, tileable patterns.
//!
//! Every texture covers [`METRES_PER_UV`] of surface per tile, so texture
//! density is the same on every face of every object. Patterns come from an
//! integer hash, never from a clock or a random generator, so objects are
//! identical from run to run.

use crate::mesh::{Material, Mesh, Texture, Triangle};
use glam::{Vec2, Vec3};
use std::f32::consts::TAU;
use std::sync::Arc;

/// Metres of surface covered by one UV unit (one texture tile).
pub const METRES_PER_UV: f32 = 0.1;

/// Width and height of the generated textures, in texels.
pub const TEXTURE_SIZE: u32 = 128;

/// Outward normal, then the `u` and `v` directions of each box face, in the
/// order `-x, +x, -y, +y, -z, +z`. `u x v = normal`, so the quads are
/// counter-clockwise seen from outside and textures are not mirrored.
const FACES: [[Vec3; 3]; 6] = [
    [Vec3::NEG_X, Vec3::NEG_Y, Vec3::Z],
    [Vec3::X, Vec3::Y, Vec3::Z],
    [Vec3::NEG_Y, Vec3::X, Vec3::Z],
    [Vec3::Y, Vec3::NEG_X, Vec3::Z],
    [Vec3::NEG_Z, Vec3::X, Vec3::NEG_Y],
    [Vec3::Z, Vec3::X, Vec3::Y],
];

/// The 12 triangles of the axis-aligned box `[min, max]`, two per face in
/// the order `-x, +x, -y, +y, -z, +z`; `materials` gives each face's
/// material index. UVs are the face coordinates divided by
/// [`METRES_PER_UV`], measured from the frame origin so that adjacent boxes
/// continue each other's pattern.
pub fn cuboid(min: Vec3, max: Vec3, materials: [u32; 6]) -> [Triangle; 12] {
    debug_assert!(min.cmplt(max).all(), "empty box {min} .. {max}");
    let centre = 0.5 * (min + max);
    let half = 0.5 * (max - min);
    let mut out = [Triangle {
        p: [Vec3::ZERO; 3],
        uv: [Vec2::ZERO; 3],
        material: 0,
    }; 12];
    for (f, [n, u, v]) in FACES.iter().enumerate() {
        let extent = |d: Vec3| half.dot(d.abs());
        let face_centre = centre + *n * extent(*n);
        let corner = |su: f32, sv: f32| {
            let p = face_centre + *u * (su * extent(*u)) + *v * (sv * extent(*v));
            (p, Vec2::new(p.dot(*u), p.dot(*v)) / METRES_PER_UV)
        };
        let c = [
            corner(-1.0, -1.0),
            corner(1.0, -1.0),
            corner(1.0, 1.0),
            corner(-1.0, 1.0),
        ];
        for (k, [a, b, d]) in [[0, 1, 2], [0, 2, 3]].into_iter().enumerate() {
            out[2 * f + k] = Triangle {
                p: [c[a].0, c[b].0, c[d].0],
                uv: [c[a].1, c[b].1, c[d].1],
                material: materials[f],
            };
        }
    }
    out
}

/// Accumulates boxes and textured materials into one [`Mesh`].
#[derive(Debug, Clone, Default)]
pub struct MeshBuilder {
    mesh: Mesh,
}

impl MeshBuilder {
    /// An empty mesh.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a material showing `texture` as is (white diffuse) and returns
    /// its index.
    pub fn material(&mut self, name: &str, texture: &Arc<Texture>) -> u32 {
        self.mesh.materials.push(Material {
            name: name.to_string(),
            diffuse: [1.0; 3],
            texture: Some(texture.clone()),
        });
        (self.mesh.materials.len() - 1) as u32
    }

    /// Adds the box `[min, max]` with one material on every face.
    pub fn cuboid(&mut self, min: Vec3, max: Vec3, material: u32) -> &mut Self {
        self.cuboid_faces(min, max, [material; 6])
    }

    /// Adds the box `[min, max]` with per-face materials (see [`cuboid`]).
    pub fn cuboid_faces(&mut self, min: Vec3, max: Vec3, materials: [u32; 6]) -> &mut Self {
        self.mesh.triangles.extend(cuboid(min, max, materials));
        self
    }

    /// The finished mesh.
    pub fn finish(self) -> Mesh {
        self.mesh
    }
}

/// A 32-bit integer hash of a lattice point (lowbias32-style mixing).
fn hash(x: i32, y: i32, seed: u32) -> u32 {
    let mut h = (x as u32).wrapping_mul(0x8da6_b343)
        ^ (y as u32).wrapping_mul(0xd816_3841)
        ^ seed.wrapping_mul(0xcb1a_b31f);
    h ^= h >> 16;
    h = h.wrapping_mul(0x7feb_352d);
    h ^= h >> 15;
    h = h.wrapping_mul(0x846c_a68b);
    h ^ (h >> 16)
}

/// `hash` mapped to `[0, 1)`.
fn unit_hash(x: i32, y: i32, seed: u32) -> f32 {
    (hash(x, y, seed) >> 8) as f32 / (1u32 << 24) as f32
}

/// Smooth value noise in `[0, 1]` on a `period` x `period` lattice over the
/// unit square, wrapping so that textures tile without seams.
fn tile_noise(u: f32, v: f32, period: i32, seed: u32) -> f32 {
    let x = u * period as f32;
    let y = v * period as f32;
    let (x0, y0) = (x.floor(), y.floor());
    let smooth = |t: f32| t * t * (3.0 - 2.0 * t);
    let (fx, fy) = (smooth(x - x0), smooth(y - y0));
    let at = |i: i32, j: i32| {
        unit_hash(
            (x0 as i32 + i).rem_euclid(period),
            (y0 as i32 + j).rem_euclid(period),
            seed,
        )
    };
    let top = at(0, 0) + (at(1, 0) - at(0, 0)) * fx;
    let bottom = at(0, 1) + (at(1, 1) - at(0, 1)) * fx;
    top + (bottom - top) * fy
}

/// Noise centred on zero, in `[-1, 1]`.
fn signed_noise(u: f32, v: f32, period: i32, seed: u32) -> f32 {
    2.0 * tile_noise(u, v, period, seed) - 1.0
}

/// `colour` scaled by `lum`.
fn shade(colour: [f32; 3], lum: f32) -> [f32; 3] {
    colour.map(|c| c * lum)
}

/// A [`TEXTURE_SIZE`]² texture with `f(u, v)` at each texel centre (`u`,
/// `v` in `[0, 1)`, v up as in OBJ); results are clamped to `[0, 1]`.
pub fn texture_from_fn(f: impl Fn(f32, f32) -> [f32; 3]) -> Arc<Texture> {
    let n = TEXTURE_SIZE;
    let texels = (0..n * n)
        .map(|i| {
            let (x, y) = (i % n, i / n);
            let u = (x as f32 + 0.5) / n as f32;
            let v = 1.0 - (y as f32 + 0.5) / n as f32;
            f(u, v).map(|c| c.clamp(0.0, 1.0))
        })
        .collect();
    Arc::new(Texture {
        width: n,
        height: n,
        texels,
    })
}

/// Checker cells per tile: 2 cm cells, about 3 px at 160x120 from 1 m, so
/// they are resolved without aliasing yet give corners to localise on.
const CELLS: f32 = 5.0;

/// A checker of 2 cm cells in `colour`, each cell's brightness varied by a
/// hash and the whole modulated by 2.5 and 5 cm value noise, so that no two
/// places of a face look alike.
pub fn checker(colour: [f32; 3], seed: u32) -> Arc<Texture> {
    texture_from_fn(|u, v| {
        let (cx, cy) = ((u * CELLS).floor() as i32, (v * CELLS).floor() as i32);
        let parity = if (cx + cy) % 2 == 0 { 1.0 } else { -1.0 };
        let cell = 2.0 * unit_hash(cx, cy, seed) - 1.0;
        let lum = 0.62
            + 0.14 * parity
            + 0.10 * cell
            + 0.10 * signed_noise(u, v, 4, seed ^ 0x51)
            + 0.06 * signed_noise(u, v, 2, seed ^ 0xa7);
        shade(colour, lum)
    })
}

/// Wood-like grain: rings about 2.5 cm apart running along `u`, warped by
/// value noise, with darker blotches so the pattern also varies along the
/// grain.
pub fn wood(colour: [f32; 3], seed: u32) -> Arc<Texture> {
    texture_from_fn(|u, v| {
        let warp = 0.8 * tile_noise(u, v, 2, seed) + 0.4 * tile_noise(u, v, 4, seed ^ 0x33);
        let ring = 0.5 + 0.5 * (TAU * (4.0 * v + warp)).sin();
        let lum = 0.50 + 0.34 * ring * ring + 0.12 * signed_noise(u, v, 4, seed ^ 0x77);
        shade(colour, lum)
    })
}

/// Slightly mottled metal for handles.
pub fn metal(colour: [f32; 3], seed: u32) -> Arc<Texture> {
    texture_from_fn(|u, v| {
        let lum =
            0.82 + 0.10 * signed_noise(u, v, 4, seed) + 0.06 * signed_noise(u, v, 2, seed ^ 9);
        shade(colour, lum)
    })
}

/// A laptop keyboard: dark keys on a 2 cm pitch with darker gaps and light
/// legends on most keys. Rows are stacked along `u` and run along `v`
/// (with a per-row stagger), matching a keyboard whose depth is along `u`.
pub fn key_grid(seed: u32) -> Arc<Texture> {
    const STAGGER: [f32; 5] = [0.0, 0.3, 0.55, 0.8, 0.15];
    texture_from_fn(|u, v| {
        let row = (u * CELLS).floor() as i32;
        let fu = (u * CELLS).fract();
        let kv = v * CELLS + STAGGER[row.rem_euclid(5) as usize];
        let key = (kv.floor() as i32).rem_euclid(5);
        let fv = kv.fract();
        let inside = |f: f32, lo: f32, hi: f32| f > lo && f < hi;
        if !(inside(fu, 0.09, 0.91) && inside(fv, 0.09, 0.91)) {
            return [0.04, 0.04, 0.05];
        }
        let h = unit_hash(row, key, seed);
        if h > 0.25 && inside(fu, 0.45, 0.70) && inside(fv, 0.25, 0.25 + 0.3 * h) {
            return [0.85, 0.87, 0.9];
        }
        shade([0.30, 0.31, 0.34], 0.8 + 0.4 * h)
    })
}

/// A lit screen: a dark background with coloured windows, text-like bars
/// and empty areas on a 2.5 cm grid.
pub fn screen(seed: u32) -> Arc<Texture> {
    const PALETTE: [[f32; 3]; 6] = [
        [0.90, 0.30, 0.25],
        [0.25, 0.75, 0.40],
        [0.30, 0.50, 0.95],
        [0.95, 0.80, 0.25],
        [0.80, 0.35, 0.85],
        [0.25, 0.80, 0.85],
    ];
    const GRID: f32 = 4.0;
    texture_from_fn(|u, v| {
        let glow = tile_noise(u, v, 2, seed);
        let background = [0.04 + 0.06 * glow, 0.05, 0.10 + 0.08 * (1.0 - glow)];
        let (cx, cy) = ((u * GRID).floor() as i32, (v * GRID).floor() as i32);
        let (fu, fv) = ((u * GRID).fract(), (v * GRID).fract());
        let kind = unit_hash(cx, cy, seed);
        let colour = PALETTE[(hash(cx, cy, seed ^ 0x5eed) % 6) as usize];
        let inset = 0.08 + 0.12 * unit_hash(cx, cy, seed ^ 0x1);
        let inside = fu > inset && fu < 1.0 - inset && fv > inset && fv < 1.0 - inset;
        if kind < 0.45 && inside {
            // A window with a title bar along its top.
            if fv > 1.0 - inset - 0.15 {
                shade(colour, 1.0)
            } else {
                shade(colour, 0.55)
            }
        } else if kind < 0.75 && inside {
            // Three lines of "text" of varying length.
            let line = (fv * 3.0).floor() as i32;
            let length = 0.4 + 0.6 * unit_hash(cx * 3 + line, cy, seed ^ 0x2);
            if (fv * 3.0).fract() < 0.5 && fu < inset + length * (1.0 - 2.0 * inset) {
                [0.85, 0.86, 0.88]
            } else {
                background
            }
        } else {
            background
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn textures_are_deterministic_and_tile() {
        let a = checker([0.8, 0.4, 0.2], 3);
        let b = checker([0.8, 0.4, 0.2], 3);
        assert_eq!(a, b);
        assert_ne!(a, checker([0.8, 0.4, 0.2], 4));
        // Value noise wraps: the lattice value at u = 1 equals the one at u = 0.
        for k in 0..16 {
            let v = k as f32 / 16.0;
            assert!((tile_noise(0.0, v, 4, 7) - tile_noise(1.0, v, 4, 7)).abs() < 1e-6);
            assert!((tile_noise(v, 0.0, 2, 7) - tile_noise(v, 1.0, 2, 7)).abs() < 1e-6);
        }
    }

    #[test]
    fn patterns_have_contrast() {
        for t in [
            checker([0.8, 0.6, 0.4], 1),
            wood([0.7, 0.5, 0.3], 2),
            key_grid(3),
            screen(4),
            metal([0.8, 0.8, 0.8], 5),
        ] {
            let lum: Vec<f32> = t
                .texels
                .iter()
                .map(|c| c.iter().sum::<f32>() / 3.0)
                .collect();
            let mean = lum.iter().sum::<f32>() / lum.len() as f32;
            let var = lum.iter().map(|l| (l - mean).powi(2)).sum::<f32>() / lum.len() as f32;
            assert!(var.sqrt() > 0.02, "flat texture: std {}", var.sqrt());
            assert!(t.texels.iter().flatten().all(|c| (0.0..=1.0).contains(c)));
        }
    }
}
