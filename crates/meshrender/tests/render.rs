//! End-to-end checks of the reference rasterizer against analytic geometry.

use glam::{DVec2, DVec3, Vec2, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use screwsplat_math::{Camera, Intrinsics, Rigid};
use screwsplat_meshrender::{BACKGROUND_PART, RenderError, RenderOptions, RenderOutput, render};
use screwsplat_scene::{Material, Mesh, Texture, Triangle};
use std::sync::Arc;

fn intrinsics(f: f64, width: u32, height: u32) -> Intrinsics {
    Intrinsics {
        fx: f,
        fy: f,
        cx: width as f64 / 2.0,
        cy: height as f64 / 2.0,
        width,
        height,
    }
}

/// A camera at the world origin with camera axes equal to world axes.
fn identity_camera(f: f64, width: u32, height: u32) -> Camera {
    Camera::new(intrinsics(f, width, height), Rigid::IDENTITY)
}

fn solid(colour: [f32; 3]) -> Vec<Material> {
    vec![Material::solid("m", colour)]
}

/// Quad `a b c d` (in order around its boundary) as two triangles, UVs
/// (0,0) (1,0) (1,1) (0,1) at the corners.
fn quad(corners: [Vec3; 4]) -> Vec<Triangle> {
    let [a, b, c, d] = corners;
    let uv = [Vec2::ZERO, Vec2::X, Vec2::ONE, Vec2::Y];
    vec![
        Triangle {
            p: [a, b, c],
            uv: [uv[0], uv[1], uv[2]],
            material: 0,
        },
        Triangle {
            p: [a, c, d],
            uv: [uv[0], uv[2], uv[3]],
            material: 0,
        },
    ]
}

/// Axis-aligned rectangle facing the camera at depth `z`.
fn rect(x0: f32, y0: f32, x1: f32, y1: f32, z: f32) -> Vec<Triangle> {
    quad([
        Vec3::new(x0, y0, z),
        Vec3::new(x1, y0, z),
        Vec3::new(x1, y1, z),
        Vec3::new(x0, y1, z),
    ])
}

fn mesh(triangles: Vec<Triangle>, materials: Vec<Material>) -> Mesh {
    Mesh {
        triangles,
        materials,
    }
}

fn opts(s: u32) -> RenderOptions {
    RenderOptions {
        supersample: s,
        ..RenderOptions::default()
    }
}

fn px(out: &RenderOutput, x: u32, y: u32) -> usize {
    out.index(x, y).unwrap()
}

fn centre(i: u32, j: u32) -> DVec2 {
    DVec2::new(i as f64 + 0.5, j as f64 + 0.5)
}

/// Signed distance (pixels, positive inside) of `p` to a convex polygon.
fn inside_distance(poly: &[DVec2], p: DVec2) -> f64 {
    let area: f64 = (0..poly.len())
        .map(|k| poly[k].perp_dot(poly[(k + 1) % poly.len()]))
        .sum();
    (0..poly.len())
        .map(|k| {
            let (a, b) = (poly[k], poly[(k + 1) % poly.len()]);
            area.signum() * (b - a).perp_dot(p - a) / (b - a).length()
        })
        .fold(f64::INFINITY, f64::min)
}

/// Ray through pixel centre `uv` against a world triangle: the hit's camera
/// depth and the smallest barycentric coordinate (negative outside).
fn ray_cast(cam: &Camera, uv: DVec2, t: &Triangle) -> Option<(f64, f64)> {
    let k = &cam.intrinsics;
    let d = DVec3::new((uv.x - k.cx) / k.fx, (uv.y - k.cy) / k.fy, 1.0);
    let p = t.p.map(|p| cam.to_camera(p.as_dvec3()));
    let (e1, e2) = (p[1] - p[0], p[2] - p[0]);
    let n = e1.cross(e2);
    let denom = d.dot(n);
    if denom.abs() < 1e-12 {
        return None;
    }
    // d is scaled so that its z is 1: the ray parameter is the camera depth.
    let z = p[0].dot(n) / denom;
    let hit = d * z;
    let r = hit - p[0];
    let (d11, d12, d22) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
    let (r1, r2) = (r.dot(e1), r.dot(e2));
    let det = d11 * d22 - d12 * d12;
    let b1 = (d22 * r1 - d12 * r2) / det;
    let b2 = (d11 * r2 - d12 * r1) / det;
    Some((z, b1.min(b2).min(1.0 - b1 - b2)))
}

#[test]
fn facing_quad_has_exact_depth_part_and_alpha() {
    // u = 50 x + 32, v = 50 y + 24: the quad spans pixels 7..57 x 9..39.
    let cam = identity_camera(100.0, 64, 48);
    let parts = vec![
        Mesh::default(),
        mesh(rect(-0.5, -0.3, 0.5, 0.3, 2.0), solid([0.8, 0.4, 0.2])),
    ];
    let out = render(&parts, &cam, &RenderOptions::default()).unwrap();
    assert_eq!((out.width, out.height), (64, 48));
    for j in 0..48 {
        for i in 0..64 {
            let k = px(&out, i, j);
            let inside = (7..57).contains(&i) && (9..39).contains(&j);
            if inside {
                assert!((out.depth[k] - 2.0).abs() < 1e-5, "depth {}", out.depth[k]);
                assert_eq!(out.part[k], 1);
                assert_eq!(out.rgba[k][3], 1.0);
            } else {
                assert_eq!(out.depth[k], 0.0);
                assert_eq!(out.part[k], BACKGROUND_PART);
                assert_eq!(out.rgba[k], [0.0; 4]);
            }
        }
    }
    // Flat Lambert shading with the default headlight; the normal faces -z.
    let o = RenderOptions::default();
    let light = o.ambient + o.diffuse * (-o.light_dir_camera.normalize().z);
    let c = out.rgba[px(&out, 30, 20)];
    for (got, base) in c.iter().zip([0.8, 0.4, 0.2]) {
        assert!((got - light * base).abs() < 1e-6, "{c:?}");
    }
    // Image conversions.
    let d = out.depth_mm_u16();
    assert_eq!(d.get_pixel(30, 20).0[0], 2000);
    assert_eq!(d.get_pixel(0, 0).0[0], 0);
    assert_eq!(out.part_image().get_pixel(30, 20).0[0], 1);
    assert_eq!(out.part_image().get_pixel(0, 0).0[0], 255);
    let rgba8 = out.to_rgba8();
    assert_eq!(rgba8.get_pixel(30, 20).0[3], 255);
    assert_eq!(rgba8.get_pixel(0, 0).0, [0; 4]);
    assert_eq!(out.part_pixel_count(1), 50 * 30);
}

#[test]
fn silhouette_of_tilted_square_matches_projected_corners() {
    let cam = Camera::look_at(
        intrinsics(90.0, 96, 72),
        DVec3::new(0.7, -1.9, 0.8),
        DVec3::new(0.05, 0.0, 0.0),
        DVec3::Z,
    );
    // A square rotated in its plane and tilted away from the camera.
    let r = glam::Mat3::from_rotation_x(0.5) * glam::Mat3::from_rotation_z(0.3);
    let corners =
        [(-0.4, -0.4), (0.4, -0.4), (0.4, 0.4), (-0.4, 0.4)].map(|(x, y)| r * Vec3::new(x, y, 0.0));
    let parts = vec![mesh(quad(corners), solid([1.0; 3]))];
    let poly: Vec<DVec2> = corners
        .iter()
        .map(|c| cam.project(c.as_dvec3()).unwrap().0)
        .collect();
    for s in [1, 3, 5] {
        let out = render(&parts, &cam, &opts(s)).unwrap();
        let (mut inside, mut outside) = (0, 0);
        for j in 0..72 {
            for i in 0..96 {
                let d = inside_distance(&poly, centre(i, j));
                let p = out.part[px(&out, i, j)];
                if d > 1e-6 {
                    assert_eq!(p, 0, "pixel {i},{j} inside by {d}");
                    inside += 1;
                } else if d < -1e-6 {
                    assert_eq!(p, BACKGROUND_PART, "pixel {i},{j} outside by {d}");
                    outside += 1;
                }
            }
        }
        assert!(inside > 300 && outside > 500, "{inside} {outside}");
    }
}

#[test]
fn shared_diagonal_has_no_gap_or_seam() {
    // u = 32 x + 32 exactly: the quad spans pixels 8..48, and its diagonal
    // y = x passes exactly through every diagonal sample at any S.
    let cam = identity_camera(64.0, 64, 64);
    for s in [1, 3, 5] {
        for flip in [false, true] {
            let mut tris = rect(-0.75, -0.75, 0.5, 0.5, 2.0);
            if flip {
                // The other diagonal (from the other two corners).
                tris = quad([
                    Vec3::new(0.5, -0.75, 2.0),
                    Vec3::new(0.5, 0.5, 2.0),
                    Vec3::new(-0.75, 0.5, 2.0),
                    Vec3::new(-0.75, -0.75, 2.0),
                ]);
            }
            let parts = vec![mesh(tris, solid([1.0; 3]))];
            let out = render(&parts, &cam, &opts(s)).unwrap();
            for j in 0..64 {
                for i in 0..64 {
                    let k = px(&out, i, j);
                    let inside = (8..48).contains(&i) && (8..48).contains(&j);
                    let expected = if inside { 1.0 } else { 0.0 };
                    assert_eq!(out.rgba[k][3], expected, "alpha at {i},{j} (S = {s})");
                }
            }
        }
    }
}

#[test]
fn adjacent_triangles_of_a_fan_leave_no_cracks() {
    // A disc of thin triangles meeting at the centre, seen at an angle.
    let cam = Camera::look_at(
        intrinsics(70.0, 80, 60),
        DVec3::new(0.3, -1.5, 1.1),
        DVec3::ZERO,
        DVec3::Z,
    );
    let n = 37;
    let ring = |k: usize| {
        let a = k as f32 / n as f32 * std::f32::consts::TAU;
        Vec3::new(0.6 * a.cos(), 0.6 * a.sin(), 0.0)
    };
    let tris = (0..n)
        .map(|k| Triangle {
            p: [Vec3::ZERO, ring(k), ring(k + 1)],
            uv: [Vec2::ZERO; 3],
            material: 0,
        })
        .collect();
    let parts = vec![mesh(tris, solid([1.0; 3]))];
    let out = render(&parts, &cam, &opts(3)).unwrap();
    // Pixels well inside the polygon's projection are fully covered.
    let poly: Vec<DVec2> = (0..n)
        .map(|k| cam.project(ring(k).as_dvec3()).unwrap().0)
        .collect();
    let mut checked = 0;
    for j in 0..60 {
        for i in 0..80 {
            if inside_distance(&poly, centre(i, j)) > 1.0 {
                assert_eq!(out.rgba[px(&out, i, j)][3], 1.0, "crack at {i},{j}");
                checked += 1;
            }
        }
    }
    assert!(checked > 300);
}

#[test]
fn perspective_correct_checker_texture() {
    // An 8 x 8 checker on a floor receding from z = 0.6 to z = 8.
    let n = 8;
    let texels = (0..n * n)
        .map(|k| {
            if (k % n + k / n) % 2 == 0 {
                [1.0; 3]
            } else {
                [0.0; 3]
            }
        })
        .collect();
    let tex = Arc::new(Texture {
        width: n as u32,
        height: n as u32,
        texels,
    });
    let mut m = Material::solid("checker", [1.0; 3]);
    m.texture = Some(tex.clone());
    let corners = [
        Vec3::new(-1.0, 0.5, 0.6),
        Vec3::new(1.0, 0.5, 0.6),
        Vec3::new(1.0, 0.3, 8.0),
        Vec3::new(-1.0, 0.3, 8.0),
    ];
    let tris = quad(corners);
    let parts = vec![mesh(tris.clone(), vec![m])];
    let cam = identity_camera(60.0, 96, 64);
    // Pure ambient light of 1 leaves the texture value itself.
    let o = RenderOptions {
        supersample: 1,
        ambient: 1.0,
        diffuse: 0.0,
        ..RenderOptions::default()
    };
    let out = render(&parts, &cam, &o).unwrap();
    let (mut checked, mut affine_would_fail) = (0, 0);
    for j in 0..64 {
        for i in 0..96 {
            let c = centre(i, j);
            // Analytic UV from the ray-plane hit in either half.
            let Some((uv, z)) = tris.iter().find_map(|t| {
                let (z, bmin) = ray_cast(&cam, c, t)?;
                (bmin > 1e-9).then(|| {
                    let k = &cam.intrinsics;
                    let hit = DVec3::new((c.x - k.cx) / k.fx * z, (c.y - k.cy) / k.fy * z, z);
                    let a = corners[0].as_dvec3();
                    let eu = corners[1].as_dvec3() - a;
                    let ev = corners[3].as_dvec3() - a;
                    let r = hit - a;
                    (
                        DVec2::new(
                            r.dot(eu) / eu.length_squared(),
                            r.dot(ev) / ev.length_squared(),
                        ),
                        z,
                    )
                })
            }) else {
                continue;
            };
            let k = px(&out, i, j);
            assert!((out.depth[k] as f64 - z).abs() < 1e-4 * z);
            let expected = tex.sample(uv.as_vec2())[0];
            // Skip texels' bilinear transition zones (half a texel wide).
            let cell = uv * n as f64;
            let frac = |v: f64| (v - v.floor() - 0.5).abs();
            if frac(cell.x) > 0.4 || frac(cell.y) > 0.4 {
                continue;
            }
            let got = out.rgba[k][0];
            assert!(
                (got - expected).abs() < 1e-3,
                "{i},{j}: {got} vs {expected} at uv {uv}"
            );
            // Affine (screen-space) UV along v: linear in v between the rows.
            let v0 = cam.project(corners[0].as_dvec3()).unwrap().0.y;
            let v1 = cam.project(corners[3].as_dvec3()).unwrap().0.y;
            let affine_v = (c.y - v0) / (v1 - v0);
            if ((affine_v * n as f64).floor() as i64 - cell.y.floor() as i64) != 0 {
                affine_would_fail += 1;
            }
            checked += 1;
        }
    }
    assert!(checked > 300, "checked {checked}");
    assert!(
        affine_would_fail > 100,
        "not discriminating: {affine_would_fail}"
    );
}

#[test]
fn triangle_through_the_camera_plane_is_clipped() {
    let cam = identity_camera(40.0, 64, 48);
    // One corner behind the camera, two in front; the plane y = 0.2 - 0.05 z.
    let t = Triangle {
        p: [
            Vec3::new(0.0, 0.25, -1.0),
            Vec3::new(-2.0, 0.1, 2.0),
            Vec3::new(2.0, 0.1, 2.0),
        ],
        uv: [Vec2::ZERO; 3],
        material: 0,
    };
    // Also a triangle entirely behind and one exactly on the camera plane.
    let behind = Triangle {
        p: [
            Vec3::new(0.0, 0.0, -1.0),
            Vec3::new(1.0, 0.0, -1.0),
            Vec3::new(0.0, 1.0, -2.0),
        ],
        ..t
    };
    let on_plane = Triangle {
        p: [Vec3::ZERO, Vec3::X, Vec3::Y],
        ..t
    };
    let parts = vec![mesh(vec![t, behind, on_plane], solid([1.0; 3]))];
    for near in [1e-3, 0.5] {
        let o = RenderOptions {
            near,
            ..RenderOptions::default()
        };
        let out = render(&parts, &cam, &o).unwrap();
        let mut covered = 0;
        for j in 0..48 {
            for i in 0..64 {
                let k = px(&out, i, j);
                let hit = ray_cast(&cam, centre(i, j), &t);
                match hit {
                    Some((z, bmin)) if bmin > 1e-6 && z > near as f64 * (1.0 + 1e-6) => {
                        assert_eq!(out.part[k], 0, "{i},{j} should show the triangle");
                        assert!((out.depth[k] as f64 - z).abs() < 1e-4 * z);
                        covered += 1;
                    }
                    Some((z, bmin)) if bmin > 1e-6 && (z - near as f64).abs() < 1e-6 => {}
                    Some((_, bmin)) if bmin.abs() < 1e-6 => {}
                    _ => assert_eq!(out.part[k], BACKGROUND_PART, "{i},{j} should be empty"),
                }
            }
        }
        // The front part fills the lower half of the image (y down).
        assert!(covered > 500, "covered {covered}");
        assert!((0..64).all(|i| out.part[px(&out, i, 5)] == BACKGROUND_PART));
    }
}

#[test]
fn nearer_quad_wins_regardless_of_order() {
    let cam = identity_camera(50.0, 48, 48);
    let far = mesh(rect(-2.0, -2.0, 2.0, 2.0, 3.0), solid([0.0, 0.0, 1.0]));
    let near = mesh(rect(-0.2, -0.2, 0.2, 0.2, 2.0), solid([1.0, 0.0, 0.0]));
    for (parts, near_id) in [
        (vec![far.clone(), near.clone()], 1),
        (vec![near.clone(), far.clone()], 0),
    ] {
        let out = render(&parts, &cam, &opts(3)).unwrap();
        let k = px(&out, 24, 24);
        assert_eq!(out.part[k], near_id);
        assert!((out.depth[k] - 2.0).abs() < 1e-5);
        assert!(out.rgba[k][0] > 0.5 && out.rgba[k][2] == 0.0);
        let k = px(&out, 5, 5);
        assert_eq!(out.part[k], 1 - near_id);
        assert!((out.depth[k] - 3.0).abs() < 1e-5);
        // At the near quad's border the far one shows through: full coverage.
        for j in 0..48 {
            for i in 0..48 {
                assert_eq!(out.rgba[px(&out, i, j)][3], 1.0);
            }
        }
    }
}

/// A few hundred random textured triangles over three parts.
fn random_scene(seed: u64) -> Vec<Mesh> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let tex = Arc::new(Texture {
        width: 4,
        height: 4,
        texels: (0..16)
            .map(|k| [k as f32 / 15.0, 0.5, 1.0 - k as f32 / 15.0])
            .collect(),
    });
    let mut mat = Material::solid("t", [0.9, 0.8, 0.7]);
    mat.texture = Some(tex);
    (0..3)
        .map(|_| {
            let triangles = (0..300)
                .map(|_| {
                    let c = Vec3::new(
                        rng.random_range(-0.5..0.5),
                        rng.random_range(-0.5..0.5),
                        rng.random_range(-0.5..0.5),
                    );
                    let mut corner = || {
                        c + Vec3::new(
                            rng.random_range(-0.2..0.2),
                            rng.random_range(-0.2..0.2),
                            rng.random_range(-0.2..0.2),
                        )
                    };
                    Triangle {
                        p: [corner(), corner(), corner()],
                        uv: [Vec2::ZERO, Vec2::new(1.3, 0.2), Vec2::new(0.4, 2.1)],
                        material: 0,
                    }
                })
                .collect();
            mesh(
                triangles,
                vec![mat.clone(), Material::solid("s", [0.3, 0.6, 0.9])],
            )
        })
        .collect()
}

fn assert_bitwise_equal(a: &RenderOutput, b: &RenderOutput) {
    assert_eq!((a.width, a.height), (b.width, b.height));
    assert_eq!(a.part, b.part);
    let bits = |o: &RenderOutput| {
        (
            o.depth.iter().map(|d| d.to_bits()).collect::<Vec<_>>(),
            o.rgba
                .iter()
                .flatten()
                .map(|c| c.to_bits())
                .collect::<Vec<_>>(),
        )
    };
    assert!(bits(a) == bits(b), "outputs differ");
}

#[test]
fn output_is_deterministic_across_runs_and_thread_counts() {
    let parts = random_scene(3);
    // A camera inside the cloud: exercises near clipping too.
    let cams = [
        Camera::look_at(
            intrinsics(80.0, 100, 70),
            DVec3::new(1.5, -1.2, 0.7),
            DVec3::ZERO,
            DVec3::Z,
        ),
        Camera::look_at(
            intrinsics(60.0, 50, 40),
            DVec3::new(0.1, -0.1, 0.0),
            DVec3::X,
            DVec3::Z,
        ),
    ];
    for cam in &cams {
        let o = opts(3);
        let first = render(&parts, cam, &o).unwrap();
        assert!(first.part.iter().any(|&p| p != BACKGROUND_PART));
        assert_bitwise_equal(&first, &render(&parts, cam, &o).unwrap());
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let out = pool.install(|| render(&parts, cam, &o)).unwrap();
            assert_bitwise_equal(&first, &out);
        }
    }
}

#[test]
fn partial_coverage_follows_the_sample_grid() {
    // At z = 2, u = 32 x + 20 exactly (dyadic): x = (u - 20) / 32.
    let cam = identity_camera(64.0, 40, 40);
    let world_x = |u: f32| (u - 20.0) / 32.0;
    let s = 3;
    let o = opts(s);
    let colour = [0.2, 0.6, 1.0];
    // Samples sit at i + 1/6, i + 1/2, i + 5/6. A left edge at i + 1/3
    // (between samples) leaves two of the three columns covered.
    let edge = 10.0 + 1.0 / 3.0;
    let right = vec![mesh(
        rect(world_x(edge), -0.25, 0.25, 0.25, 2.0),
        solid(colour),
    )];
    let out = render(&right, &cam, &o).unwrap();
    let k = px(&out, 10, 20);
    assert_eq!(out.rgba[k][3], 2.0 / 3.0);
    // Straight alpha: the colour is the surface's, not darkened.
    let full = out.rgba[px(&out, 15, 20)];
    for (got, want) in out.rgba[k].iter().zip(&full).take(3) {
        assert!((got - want).abs() < 1e-6);
    }
    // The centre sample (10.5) is covered, so the pixel has depth and part.
    assert_eq!(out.part[k], 0);
    assert!((out.depth[k] - 2.0).abs() < 1e-5);

    // An edge exactly through the middle column of samples: the top-left
    // rule gives those samples to exactly one of the two quads.
    let mid = world_x(10.5);
    let left = vec![mesh(
        rect(world_x(4.0), -0.25, mid, 0.25, 2.0),
        solid(colour),
    )];
    let right = vec![mesh(rect(mid, -0.25, 0.25, 0.25, 2.0), solid(colour))];
    let a_left = render(&left, &cam, &o).unwrap().rgba[k][3];
    let a_right = render(&right, &cam, &o).unwrap().rgba[k][3];
    assert_eq!(a_left + a_right, 1.0);
    assert_eq!(a_right, 2.0 / 3.0, "left edges own their samples");
    assert_eq!(a_left, 1.0 / 3.0);

    // An opaque background composites into the partial pixel.
    let right = vec![mesh(
        rect(world_x(edge), -0.25, 0.25, 0.25, 2.0),
        solid(colour),
    )];
    let ob = RenderOptions {
        background: [1.0, 0.0, 0.0, 1.0],
        ..o
    };
    let out = render(&right, &cam, &ob).unwrap();
    let c = out.rgba[k];
    assert_eq!(c[3], 1.0);
    assert!((c[0] - (1.0 + 2.0 * full[0]) / 3.0).abs() < 1e-6);
    assert!((c[1] - 2.0 * full[1] / 3.0).abs() < 1e-6);
    assert_eq!(out.rgba[px(&out, 0, 0)], [1.0, 0.0, 0.0, 1.0]);
}

#[test]
fn back_faces_are_lit_like_front_faces() {
    let cam = identity_camera(50.0, 32, 32);
    let front = rect(-0.3, -0.3, 0.3, 0.3, 2.0);
    let back: Vec<Triangle> = front
        .iter()
        .map(|t| Triangle {
            p: [t.p[0], t.p[2], t.p[1]],
            ..*t
        })
        .collect();
    let a = render(&[mesh(front, solid([0.5; 3]))], &cam, &opts(3)).unwrap();
    let b = render(&[mesh(back, solid([0.5; 3]))], &cam, &opts(3)).unwrap();
    let k = px(&a, 16, 16);
    assert_eq!(a.rgba[k], b.rgba[k]);
    assert!(a.rgba[k][0] > 0.4);
}

#[test]
fn even_supersampling_rounds_up_to_odd() {
    assert_eq!(opts(2).samples_per_axis(), 3);
    assert_eq!(opts(4).samples_per_axis(), 5);
    assert_eq!(opts(5).samples_per_axis(), 5);
    let cam = identity_camera(40.0, 40, 40);
    let parts = vec![mesh(rect(-0.2, -0.2, 0.2, 0.2, 2.0), solid([1.0; 3]))];
    assert_eq!(
        render(&parts, &cam, &opts(2)).unwrap(),
        render(&parts, &cam, &opts(3)).unwrap()
    );
}

#[test]
fn empty_scene_is_background() {
    let cam = identity_camera(40.0, 20, 10);
    let o = RenderOptions {
        background: [0.1, 0.2, 0.3, 0.0],
        ..RenderOptions::default()
    };
    for parts in [vec![], vec![Mesh::default(), Mesh::default()]] {
        let out = render(&parts, &cam, &o).unwrap();
        assert_eq!(out.rgba.len(), 200);
        assert!(out.rgba.iter().all(|c| *c == [0.1, 0.2, 0.3, 0.0]));
        assert!(out.depth.iter().all(|&d| d == 0.0));
        assert!(out.part.iter().all(|&p| p == BACKGROUND_PART));
    }
}

#[test]
fn bad_input_is_an_error_or_skipped_never_a_panic() {
    let parts = vec![mesh(rect(-0.2, -0.2, 0.2, 0.2, 2.0), solid([1.0; 3]))];
    let mut k = intrinsics(40.0, 40, 40);
    k.width = 0;
    assert!(matches!(
        render(&parts, &Camera::new(k, Rigid::IDENTITY), &opts(3)),
        Err(RenderError::InvalidCamera(_))
    ));
    let mut k = intrinsics(40.0, 40, 40);
    k.fx = f64::NAN;
    assert!(render(&parts, &Camera::new(k, Rigid::IDENTITY), &opts(3)).is_err());
    let mut pose = Rigid::IDENTITY;
    pose.translation.x = f64::INFINITY;
    assert!(
        render(
            &parts,
            &Camera::new(intrinsics(40.0, 40, 40), pose),
            &opts(3)
        )
        .is_err()
    );
    let cam = identity_camera(40.0, 40, 40);
    for o in [
        opts(0),
        opts(16),
        RenderOptions {
            near: 0.0,
            ..opts(3)
        },
        RenderOptions {
            near: f32::NAN,
            ..opts(3)
        },
        RenderOptions {
            ambient: f32::INFINITY,
            ..opts(3)
        },
        RenderOptions {
            background: [f32::NAN; 4],
            ..opts(3)
        },
    ] {
        assert!(matches!(
            render(&parts, &cam, &o),
            Err(RenderError::InvalidOptions(_))
        ));
    }
    assert!(matches!(
        render(&vec![Mesh::default(); 256], &cam, &opts(3)),
        Err(RenderError::TooManyParts(256))
    ));
    assert!(matches!(
        render(&parts, &identity_camera(40.0, 100_000, 100_000), &opts(1)),
        Err(RenderError::ImageTooLarge { .. })
    ));

    // Broken meshes render what is valid and skip the rest.
    let broken_tex = Arc::new(Texture {
        width: 4,
        height: 4,
        texels: vec![[1.0; 3]; 3],
    });
    let mut m = Material::solid("broken", [1.0; 3]);
    m.texture = Some(broken_tex);
    let mut tris = rect(-0.2, -0.2, 0.2, 0.2, 2.0);
    tris[1].material = 7;
    tris.push(Triangle {
        p: [Vec3::NAN, Vec3::ONE, Vec3::X],
        uv: [Vec2::NAN; 3],
        material: 0,
    });
    tris.push(Triangle {
        p: [
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(1.0, 1.0, 1.0),
            Vec3::new(2.0, 2.0, 1.0),
        ],
        uv: [Vec2::splat(f32::INFINITY); 3],
        material: 0,
    });
    tris[0].uv = [Vec2::NAN; 3];
    let out = render(&[mesh(tris, vec![m])], &cam, &opts(3)).unwrap();
    assert_eq!(out.part[px(&out, 20, 20)], 0);
    assert!(out.rgba.iter().flatten().all(|v| v.is_finite()));

    // Inconsistent hand-made outputs still convert.
    let odd = RenderOutput {
        width: 3,
        height: 2,
        rgba: vec![],
        depth: vec![1.0],
        part: vec![],
    };
    assert_eq!(odd.to_rgba8().dimensions(), (3, 2));
    assert_eq!(odd.depth_mm_u16().get_pixel(0, 0).0[0], 1000);
    assert_eq!(odd.part_image().get_pixel(2, 1).0[0], BACKGROUND_PART);
}

#[test]
fn depth_mm_rounds_and_clamps() {
    let out = RenderOutput {
        width: 4,
        height: 1,
        rgba: vec![[0.0; 4]; 4],
        depth: vec![0.0, 1.2345, 100.0, 1e-5],
        part: vec![BACKGROUND_PART; 4],
    };
    let d = out.depth_mm_u16();
    let v: Vec<u16> = d.pixels().map(|p| p.0[0]).collect();
    assert_eq!(v, vec![0, 1235, 65535, 1]);
}
