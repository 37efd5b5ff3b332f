//! Rendering throughput on a random textured scene of 20k triangles.

use criterion::{Criterion, criterion_group, criterion_main};
use glam::{DVec3, Vec2, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use screwsplat_math::{Camera, Intrinsics};
use screwsplat_meshrender::{RenderOptions, render};
use screwsplat_scene::{Material, Mesh, Texture, Triangle};
use std::hint::black_box;
use std::sync::Arc;

/// Random triangles of a few centimetres in a 1 m cube around the origin,
/// split over four parts, all sharing one checker texture.
fn scene(n: usize) -> Vec<Mesh> {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let texels = (0..64 * 64)
        .map(|i| {
            if (i % 64 / 8 + i / 64 / 8) % 2 == 0 {
                [0.9; 3]
            } else {
                [0.2; 3]
            }
        })
        .collect();
    let tex = Arc::new(Texture {
        width: 64,
        height: 64,
        texels,
    });
    let mut parts = vec![Mesh::default(); 4];
    for (p, mesh) in parts.iter_mut().enumerate() {
        let mut m = Material::solid("checker", [0.8, 0.6 + 0.1 * p as f32, 0.5]);
        m.texture = Some(tex.clone());
        mesh.materials.push(m);
    }
    for k in 0..n {
        let c = Vec3::new(
            rng.random_range(-0.5..0.5),
            rng.random_range(-0.5..0.5),
            rng.random_range(-0.5..0.5),
        );
        let mut corner = || {
            c + Vec3::new(
                rng.random_range(-0.05..0.05),
                rng.random_range(-0.05..0.05),
                rng.random_range(-0.05..0.05),
            )
        };
        let p = [corner(), corner(), corner()];
        let uv = [Vec2::ZERO, Vec2::X, Vec2::ONE];
        parts[k % 4].triangles.push(Triangle { p, uv, material: 0 });
    }
    parts
}

fn camera(width: u32, height: u32) -> Camera {
    let k = Intrinsics {
        fx: 0.9 * width as f64,
        fy: 0.9 * width as f64,
        cx: 0.5 * width as f64,
        cy: 0.5 * height as f64,
        width,
        height,
    };
    Camera::look_at(k, DVec3::new(1.2, -1.6, 0.9), DVec3::ZERO, DVec3::Z)
}

fn bench(c: &mut Criterion) {
    let parts = scene(20_000);
    let opts = RenderOptions::default();
    for (w, h) in [(160, 120), (640, 480)] {
        let cam = camera(w, h);
        c.bench_function(&format!("render_20k_tris_{w}x{h}_s3"), |b| {
            b.iter(|| render(black_box(&parts), &cam, &opts))
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
