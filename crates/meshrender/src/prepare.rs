//! World-space triangles to clipped, shaded screen-space triangles.

use crate::RenderOptions;
use glam::{DVec2, DVec3, Vec2};
use screwsplat_math::Camera;
use screwsplat_scene::{Mesh, Texture, Triangle};

/// Diffuse colour for triangles whose material index is out of range.
const FALLBACK_DIFFUSE: [f32; 3] = [0.7, 0.7, 0.7];

/// One edge function `E(p) = dx * (p.y - oy) - dy * (p.x - ox)`, positive
/// inside the triangle.
///
/// The origin and direction come from the edge's endpoints in a canonical
/// order and are negated when the triangle traverses the edge the other way.
/// Negation is exact in IEEE arithmetic, so two triangles sharing an edge
/// compute bit-identical values of opposite sign at every sample: no sample
/// can be inside both or neither.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Edge {
    pub ox: f64,
    pub oy: f64,
    pub dx: f64,
    pub dy: f64,
    /// Top-left rule: whether samples exactly on the edge belong to this
    /// triangle. Exactly one of two triangles sharing an edge has it set.
    pub inclusive: bool,
}

impl Edge {
    /// The edge from `a` to `b`, for a triangle lying to its positive side.
    fn new(a: DVec2, b: DVec2) -> Self {
        let forward = (a.y, a.x) < (b.y, b.x);
        let (o, d) = if forward { (a, b - a) } else { (b, a - b) };
        let (dx, dy) = if forward { (d.x, d.y) } else { (-d.x, -d.y) };
        // The inward normal is (-dy, dx): include ties on left edges (normal
        // points +x) and top edges (normal points +y, i.e. down the image).
        let inclusive = dy < 0.0 || (dy == 0.0 && dx > 0.0);
        Self {
            ox: o.x,
            oy: o.y,
            dx,
            dy,
            inclusive,
        }
    }

    /// The edge function at `(x, y)`.
    #[inline]
    pub fn eval(&self, x: f64, y: f64) -> f64 {
        self.row(y) - self.dy * (x - self.ox)
    }

    /// The `y`-only term of [`Edge::eval`], hoisted out of a row of samples.
    #[inline]
    pub fn row(&self, y: f64) -> f64 {
        self.dx * (y - self.oy)
    }

    /// Whether an edge value counts as inside.
    #[inline]
    pub fn covers(&self, e: f64) -> bool {
        e > 0.0 || (e == 0.0 && self.inclusive)
    }
}

/// A triangle ready to rasterise: screen-space edges, perspective attributes
/// and its flat-shaded colour.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ScreenTri<'a> {
    /// `edges[i]` is the edge opposite vertex `i`, so its value is vertex
    /// `i`'s unnormalised barycentric weight.
    pub edges: [Edge; 3],
    /// `1 / z` at each vertex.
    pub inv_z: [f64; 3],
    /// Texture coordinates at each vertex.
    pub uv: [Vec2; 3],
    /// Screen-space bounding box.
    pub min: DVec2,
    pub max: DVec2,
    /// Lighting times material diffuse colour.
    pub colour: [f32; 3],
    pub texture: Option<&'a Texture>,
    pub part: u8,
}

impl ScreenTri<'_> {
    /// Whether the sample at `(x, y)` is covered.
    #[cfg(test)]
    pub fn covers(&self, x: f64, y: f64) -> bool {
        self.edges.iter().all(|e| e.covers(e.eval(x, y)))
    }

    /// Perspective-correct `1/z` and UV at `(x, y)` (meaningful inside the
    /// triangle), or `None` where the weights do not normalise.
    #[inline]
    pub fn interpolate(&self, x: f64, y: f64) -> Option<(f64, DVec2)> {
        let w = self.edges.map(|e| e.eval(x, y));
        self.interpolate_weights(w)
    }

    /// As [`ScreenTri::interpolate`], from unnormalised barycentric weights.
    #[inline]
    pub fn interpolate_weights(&self, w: [f64; 3]) -> Option<(f64, DVec2)> {
        let sum = w[0] + w[1] + w[2];
        if sum.is_nan() || sum <= 0.0 {
            return None;
        }
        // Attributes are affine in 3D, so attribute/z and 1/z are affine in
        // screen space; divide the two to undo the projection.
        let pw = [0, 1, 2].map(|i| w[i] / sum * self.inv_z[i]);
        let inv_z = pw[0] + pw[1] + pw[2];
        let uv = (self.uv[0].as_dvec2() * pw[0]
            + self.uv[1].as_dvec2() * pw[1]
            + self.uv[2].as_dvec2() * pw[2])
            / inv_z;
        Some((inv_z, uv))
    }
}

/// A vertex during clipping, in camera space.
#[derive(Debug, Clone, Copy)]
struct ClipVert {
    p: DVec3,
    uv: Vec2,
}

/// Everything per-render that triangle preparation needs.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Context {
    camera: Camera,
    near: f64,
    light: DVec3,
    ambient: f32,
    diffuse: f32,
    width: f64,
    height: f64,
}

impl Context {
    pub fn new(camera: &Camera, opts: &RenderOptions) -> Self {
        Self {
            camera: *camera,
            near: f64::from(opts.near),
            light: opts.light_dir_camera.as_dvec3().normalize_or_zero(),
            ambient: opts.ambient,
            diffuse: opts.diffuse,
            width: f64::from(camera.intrinsics.width),
            height: f64::from(camera.intrinsics.height),
        }
    }

    /// Transforms, shades, clips and projects one triangle. Clipping against
    /// the near plane yields at most a quadrilateral, hence two triangles.
    pub fn prepare<'a>(
        &self,
        tri: &Triangle,
        mesh: &'a Mesh,
        part: u8,
    ) -> [Option<ScreenTri<'a>>; 2] {
        let mut out = [None, None];
        let c = tri.p.map(|p| self.camera.to_camera(p.as_dvec3()));
        if c.iter().any(|p| !p.is_finite()) {
            return out;
        }
        if c.iter().all(|p| p.z < self.near) {
            return out;
        }
        let n = (c[1] - c[0]).cross(c[2] - c[0]);
        let len = n.length();
        if !(len > 0.0 && len.is_finite()) {
            return out;
        }
        let mut n = n / len;
        // Two-sided: turn the normal towards the camera at the origin.
        if n.dot(c[0] + c[1] + c[2]) > 0.0 {
            n = -n;
        }
        let light = self.ambient + self.diffuse * n.dot(self.light).max(0.0) as f32;

        let (diffuse, texture) = match mesh.materials.get(tri.material as usize) {
            Some(m) => (m.diffuse, m.texture.as_deref().filter(|t| texture_ok(t))),
            None => (FALLBACK_DIFFUSE, None),
        };
        let colour = diffuse.map(|d| d * light);
        let uv = tri.uv.map(|t| if t.is_finite() { t } else { Vec2::ZERO });

        let verts = [0, 1, 2].map(|i| ClipVert { p: c[i], uv: uv[i] });
        let mut poly = [verts[0]; 4];
        let n_poly = clip_near(&verts, self.near, &mut poly);
        if n_poly < 3 {
            return out;
        }
        let screen = poly.map(|v| self.project(v));
        let mut k = 0;
        for fan in 1..n_poly - 1 {
            let t = self.screen_tri(
                [screen[0], screen[fan], screen[fan + 1]],
                colour,
                texture,
                part,
            );
            if let Some(t) = t {
                out[k] = Some(t);
                k += 1;
            }
        }
        out
    }

    /// Screen position (same arithmetic as [`Camera::project`], so vertices
    /// land bit-exactly where callers project them), `1/z` and UV.
    fn project(&self, v: ClipVert) -> (DVec2, f64, Vec2) {
        let k = &self.camera.intrinsics;
        let s = DVec2::new(k.fx * v.p.x / v.p.z + k.cx, k.fy * v.p.y / v.p.z + k.cy);
        (s, 1.0 / v.p.z, v.uv)
    }

    fn screen_tri<'a>(
        &self,
        mut v: [(DVec2, f64, Vec2); 3],
        colour: [f32; 3],
        texture: Option<&'a Texture>,
        part: u8,
    ) -> Option<ScreenTri<'a>> {
        if v.iter().any(|(s, _, _)| !s.is_finite()) {
            return None;
        }
        let area2 = (v[1].0 - v[0].0).perp_dot(v[2].0 - v[0].0);
        // Also rejects areas that overflow, where edge values would too.
        if !area2.is_finite() || area2 == 0.0 {
            return None;
        }
        if area2 < 0.0 {
            v.swap(1, 2);
        }
        let [a, b, c] = [v[0].0, v[1].0, v[2].0];
        let min = a.min(b).min(c);
        let max = a.max(b).max(c);
        if max.x < 0.0 || max.y < 0.0 || min.x > self.width || min.y > self.height {
            return None;
        }
        Some(ScreenTri {
            edges: [Edge::new(b, c), Edge::new(c, a), Edge::new(a, b)],
            inv_z: [v[0].1, v[1].1, v[2].1],
            uv: [v[0].2, v[1].2, v[2].2],
            min,
            max,
            colour,
            texture,
            part,
        })
    }
}

/// Whether `Texture::sample` can index this texture safely.
fn texture_ok(t: &Texture) -> bool {
    t.width > 0
        && t.height > 0
        && (t.width as usize).checked_mul(t.height as usize) == Some(t.texels.len())
}

/// Sutherland–Hodgman against `z >= near`; writes the polygon to `out` and
/// returns its vertex count (0, 3 or 4).
fn clip_near(tri: &[ClipVert; 3], near: f64, out: &mut [ClipVert; 4]) -> usize {
    let mut n = 0;
    for i in 0..3 {
        let a = tri[i];
        let b = tri[(i + 1) % 3];
        let a_in = a.p.z >= near;
        let b_in = b.p.z >= near;
        if a_in {
            out[n] = a;
            n += 1;
        }
        if a_in != b_in {
            // Interpolate from the kept endpoint so that a neighbour clipping
            // the same edge in the other direction gets the identical vertex.
            let (keep, drop) = if a_in { (a, b) } else { (b, a) };
            let t = (near - keep.p.z) / (drop.p.z - keep.p.z);
            let mut p = keep.p + (drop.p - keep.p) * t;
            p.z = near;
            let uv = keep.uv + (drop.uv - keep.uv) * t as f32;
            out[n] = ClipVert { p, uv };
            n += 1;
        }
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;
    use screwsplat_math::{Intrinsics, Rigid};
    use screwsplat_scene::Material;

    fn camera() -> Camera {
        let k = Intrinsics {
            fx: 80.0,
            fy: 80.0,
            cx: 40.0,
            cy: 30.0,
            width: 80,
            height: 60,
        };
        Camera::new(k, Rigid::IDENTITY)
    }

    fn mesh() -> Mesh {
        Mesh {
            triangles: vec![],
            materials: vec![Material::solid("m", [1.0; 3])],
        }
    }

    fn tri(p: [[f32; 3]; 3], uv: [[f32; 2]; 3]) -> Triangle {
        Triangle {
            p: p.map(glam::Vec3::from),
            uv: uv.map(Vec2::from),
            material: 0,
        }
    }

    /// Perspective-correct UV at pixel centres of a strongly slanted quad
    /// matches the analytic UV of the ray-plane intersection.
    #[test]
    fn perspective_correct_uv_matches_ray_plane_intersection() {
        let cam = camera();
        let ctx = Context::new(&cam, &RenderOptions::default());
        let m = mesh();
        // A floor-like quad receding from z = 0.5 to z = 10: UV (u, v) maps to
        // the point origin + u * eu + v * ev.
        let origin = DVec3::new(-1.0, 0.4, 0.5);
        let eu = DVec3::new(2.0, 0.0, 0.0);
        let ev = DVec3::new(0.0, 0.2, 9.5);
        let at = |u: f64, v: f64| (origin + eu * u + ev * v).as_vec3().to_array();
        let quad = [
            tri(
                [at(0., 0.), at(1., 0.), at(1., 1.)],
                [[0., 0.], [1., 0.], [1., 1.]],
            ),
            tri(
                [at(0., 0.), at(1., 1.), at(0., 1.)],
                [[0., 0.], [1., 1.], [0., 1.]],
            ),
        ];
        let normal = eu.cross(ev);
        let mut checked = 0;
        let mut max_affine_err: f64 = 0.0;
        for t in &quad {
            let st = ctx.prepare(t, &m, 0)[0].expect("quad half is visible");
            assert!(ctx.prepare(t, &m, 0)[1].is_none());
            for j in 0..60 {
                for i in 0..80 {
                    let (x, y) = (i as f64 + 0.5, j as f64 + 0.5);
                    if !st.covers(x, y) {
                        continue;
                    }
                    let (inv_z, uv) = st.interpolate(x, y).unwrap();
                    // Ray through the pixel centre, intersected with the plane.
                    let d = DVec3::new((x - 40.0) / 80.0, (y - 30.0) / 80.0, 1.0);
                    let s = origin.dot(normal) / d.dot(normal);
                    let hit = d * s;
                    let rel = hit - origin;
                    // Solve rel = u * eu + v * ev (eu, ev orthogonal).
                    let u = rel.dot(eu) / eu.length_squared();
                    let v = rel.dot(ev) / ev.length_squared();
                    assert!((uv.x - u).abs() < 1e-5, "u {} vs {u} at {x},{y}", uv.x);
                    assert!((uv.y - v).abs() < 1e-5, "v {} vs {v} at {x},{y}", uv.y);
                    assert!((1.0 / inv_z - hit.z).abs() < 1e-5 * hit.z);
                    // Screen-affine interpolation would be far off here.
                    let w = st.edges.map(|e| e.eval(x, y));
                    let sum = w[0] + w[1] + w[2];
                    let affine_v = (0..3).map(|k| w[k] / sum * st.uv[k].y as f64).sum::<f64>();
                    max_affine_err = max_affine_err.max((affine_v - v).abs());
                    checked += 1;
                }
            }
        }
        assert!(checked > 500, "only {checked} pixels checked");
        assert!(
            max_affine_err > 0.1,
            "test is not discriminating: {max_affine_err}"
        );
    }

    #[test]
    fn near_clip_keeps_front_part_and_shares_clipped_vertices() {
        let near = 0.1;
        let a = ClipVert {
            p: DVec3::new(0.0, 0.0, -1.0),
            uv: Vec2::ZERO,
        };
        let b = ClipVert {
            p: DVec3::new(1.0, 0.0, 2.0),
            uv: Vec2::ONE,
        };
        let c = ClipVert {
            p: DVec3::new(0.0, 1.0, 2.0),
            uv: Vec2::X,
        };
        let mut out = [a; 4];
        assert_eq!(clip_near(&[a, b, c], near, &mut out), 4);
        assert!(out.iter().all(|v| v.p.z >= near));
        // The neighbour across edge a-b traverses it as b-a.
        let d = ClipVert {
            p: DVec3::new(1.0, -1.0, 2.0),
            uv: Vec2::Y,
        };
        let mut out2 = [a; 4];
        assert_eq!(clip_near(&[b, a, d], near, &mut out2), 4);
        let ab_1 = out.iter().find(|v| v.p.z == near && v.p.y == 0.0).unwrap();
        let ab_2 = out2.iter().find(|v| v.p.z == near && v.p.y == 0.0).unwrap();
        assert_eq!(ab_1.p, ab_2.p);
        assert_eq!(ab_1.uv, ab_2.uv);
        // Fully behind.
        let behind = [a, a, a];
        assert_eq!(clip_near(&behind, near, &mut out), 0);
    }

    #[test]
    fn bad_triangles_are_skipped() {
        let ctx = Context::new(&camera(), &RenderOptions::default());
        let m = mesh();
        let uv = [[0.0; 2]; 3];
        let nan = tri([[f32::NAN, 0., 1.], [1., 0., 1.], [0., 1., 1.]], uv);
        let degenerate = tri([[0., 0., 1.], [1., 1., 1.], [2., 2., 1.]], uv);
        let behind = tri([[0., 0., -1.], [1., 0., -1.], [0., 1., -1.]], uv);
        let huge = tri(
            [[f32::MAX, 0., 1.], [-f32::MAX, 0., 1.], [0., f32::MAX, 1.]],
            uv,
        );
        for t in [nan, degenerate, behind, huge] {
            let _ = ctx.prepare(&t, &m, 0);
        }
        assert!(ctx.prepare(&nan, &m, 0).iter().all(Option::is_none));
        assert!(ctx.prepare(&degenerate, &m, 0).iter().all(Option::is_none));
        assert!(ctx.prepare(&behind, &m, 0).iter().all(Option::is_none));
    }
}
