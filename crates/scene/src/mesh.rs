//! Triangle soups with materials. Colours are sRGB in `[0, 1]`; the reference
//! renderer shades directly in that space, which is enough for synthetic data.

use glam::{Vec2, Vec3};
use std::sync::Arc;

/// An RGB texture, sRGB in `[0, 1]`, row 0 at the top (image convention).
#[derive(Debug, Clone, PartialEq)]
pub struct Texture {
    /// Width in texels.
    pub width: u32,
    /// Height in texels.
    pub height: u32,
    /// Row-major texels.
    pub texels: Vec<[f32; 3]>,
}

impl Texture {
    /// Bilinear lookup with wrap-around; `uv` in OBJ convention (v up).
    pub fn sample(&self, uv: Vec2) -> [f32; 3] {
        let w = self.width as f32;
        let h = self.height as f32;
        let x = uv.x.rem_euclid(1.0) * w - 0.5;
        let y = (1.0 - uv.y.rem_euclid(1.0)) * h - 0.5;
        let x0 = x.floor();
        let y0 = y.floor();
        let fx = x - x0;
        let fy = y - y0;
        let wrap = |v: f32, n: u32| (v as i64).rem_euclid(n as i64) as usize;
        let (xa, xb) = (wrap(x0, self.width), wrap(x0 + 1.0, self.width));
        let (ya, yb) = (wrap(y0, self.height), wrap(y0 + 1.0, self.height));
        let t = |xx: usize, yy: usize| self.texels[yy * self.width as usize + xx];
        let (a, b, c, d) = (t(xa, ya), t(xb, ya), t(xa, yb), t(xb, yb));
        let mut out = [0.0; 3];
        for i in 0..3 {
            let top = a[i] + (b[i] - a[i]) * fx;
            let bot = c[i] + (d[i] - c[i]) * fx;
            out[i] = top + (bot - top) * fy;
        }
        out
    }
}

/// A surface material: diffuse colour, optionally modulated by a texture.
#[derive(Debug, Clone, PartialEq)]
pub struct Material {
    /// Name, for messages.
    pub name: String,
    /// Diffuse colour (sRGB, `[0, 1]`).
    pub diffuse: [f32; 3],
    /// Texture multiplied with `diffuse` where the triangle has UVs.
    pub texture: Option<Arc<Texture>>,
}

impl Material {
    /// A plain colour.
    pub fn solid(name: &str, diffuse: [f32; 3]) -> Self {
        Self {
            name: name.to_string(),
            diffuse,
            texture: None,
        }
    }
}

/// One triangle: corner positions, corner UVs and a material index.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Triangle {
    /// Corner positions (counter-clockwise seen from the front).
    pub p: [Vec3; 3],
    /// Corner texture coordinates (zero when the mesh has none).
    pub uv: [Vec2; 3],
    /// Index into the owning mesh's `materials`.
    pub material: u32,
}

impl Triangle {
    /// Area of the triangle.
    pub fn area(&self) -> f32 {
        0.5 * (self.p[1] - self.p[0])
            .cross(self.p[2] - self.p[0])
            .length()
    }

    /// Unit geometric normal (zero for degenerate triangles).
    pub fn normal(&self) -> Vec3 {
        (self.p[1] - self.p[0])
            .cross(self.p[2] - self.p[0])
            .normalize_or_zero()
    }
}

/// A triangle soup with its materials.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    /// Triangles.
    pub triangles: Vec<Triangle>,
    /// Materials referenced by `Triangle::material`.
    pub materials: Vec<Material>,
}

impl Mesh {
    /// Appends another mesh, re-indexing its materials.
    pub fn append(&mut self, other: &Mesh) {
        let base = self.materials.len() as u32;
        self.materials.extend(other.materials.iter().cloned());
        self.triangles
            .extend(other.triangles.iter().map(|t| Triangle {
                material: t.material + base,
                ..*t
            }));
    }

    /// Applies `f` to every corner position.
    pub fn map_positions(&mut self, f: impl Fn(Vec3) -> Vec3) {
        for t in &mut self.triangles {
            for p in &mut t.p {
                *p = f(*p);
            }
        }
    }

    /// Axis-aligned bounds `(min, max)`, or `None` when empty.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        let mut it = self.triangles.iter().flat_map(|t| t.p.iter());
        let first = *it.next()?;
        Some(it.fold((first, first), |(lo, hi), p| (lo.min(*p), hi.max(*p))))
    }

    /// Total surface area.
    pub fn area(&self) -> f32 {
        self.triangles.iter().map(Triangle::area).sum()
    }
}
