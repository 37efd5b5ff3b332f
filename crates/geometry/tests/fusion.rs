//! TSDF fusion and marching cubes of analytic shapes seen by the paper's
//! rig, compared with exact samples of the shapes.

mod common;

use common::{Cube, Shape, Sphere, depth_map, well_seen};
use glam::{DMat3, DVec3};
use rayon::prelude::*;
use screwsplat_geometry::{
    DepthView, GeometryError, Mesh, Tsdf, TsdfGrid, chamfer, sample_surface,
};
use screwsplat_math::paper_rig;
use std::time::Instant;

struct Fused {
    mesh: Mesh,
    grid: TsdfGrid,
    fuse_seconds: f64,
    extract_seconds: f64,
}

fn fuse_shape(shape: &dyn Shape, lo: DVec3, hi: DVec3, width: u32, height: u32) -> Fused {
    let cameras = paper_rig(width, height);
    let depths: Vec<Vec<f32>> = cameras.par_iter().map(|c| depth_map(shape, c)).collect();
    let views: Vec<DepthView> = depths
        .iter()
        .zip(&cameras)
        .map(|(depth, camera)| DepthView { depth, camera })
        .collect();
    let grid = TsdfGrid::for_bounds(lo, hi).unwrap();
    let t = Instant::now();
    let tsdf = Tsdf::fuse(grid, &views).unwrap();
    let fuse_seconds = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let mesh = tsdf.extract_mesh();
    let extract_seconds = t.elapsed().as_secs_f64();
    mesh.validate().unwrap();
    Fused {
        mesh,
        grid,
        fuse_seconds,
        extract_seconds,
    }
}

const R: f64 = 0.15;

/// Directions of the Chamfer distance worth checking separately.
struct Report {
    /// Mesh samples to all exact samples: accuracy of what was built.
    accuracy: f64,
    /// Well-seen exact samples to mesh samples: completeness where the
    /// rig sees the surface within 60 degrees of its normal.
    completeness: f64,
    /// Both directions against all exact samples, as the protocol reports.
    total: f64,
    /// The same two directions between two independent exact samplings:
    /// what 2048 points cost even for a perfect mesh.
    floor_accuracy: f64,
    floor_completeness: f64,
}

fn report(name: &str, shape: &dyn Shape, mesh: &Mesh, exact: &[DVec3], other: &[DVec3]) -> Report {
    let ours = sample_surface(mesh, 2048, 1).unwrap();
    let seen = well_seen(shape, exact, &paper_rig(64, 48), 60f64.to_radians());
    let seen_other = well_seen(shape, other, &paper_rig(64, 48), 60f64.to_radians());
    let cd = chamfer(&ours, exact).unwrap();
    let r = Report {
        accuracy: cd.a_to_b,
        completeness: chamfer(&ours, &seen).unwrap().b_to_a,
        total: cd.total(),
        floor_accuracy: chamfer(other, exact).unwrap().a_to_b,
        floor_completeness: chamfer(&seen_other, &seen).unwrap().b_to_a,
    };
    eprintln!(
        "{name}: CD {:.3e} (mesh->exact {:.3e}, exact->mesh {:.3e}); \
         accuracy {:.3e} vs floor {:.3e}; completeness on {} well-seen points {:.3e} vs floor {:.3e}",
        r.total,
        cd.a_to_b,
        cd.b_to_a,
        r.accuracy,
        r.floor_accuracy,
        seen.len(),
        r.completeness,
        r.floor_completeness
    );
    r
}

#[test]
fn sphere_from_the_rig() {
    let sphere = Sphere { radius: R };
    let f = fuse_shape(&sphere, DVec3::splat(-R), DVec3::splat(R), 64, 48);
    // Box 0.33 on each side: voxel 0.33 / 64 = 5.2 mm, 65 voxels a side.
    assert_eq!(f.grid.dims(), [65, 65, 65]);

    // Pixels (14 mm across at this distance) are coarser than voxels, and
    // each voxel takes the depth of the pixel it falls in, so the surface
    // is off by about a third of a voxel. Measured: radial RMS 1.60 mm,
    // worst 6.84 mm (at the grazing rim of what the rig sees).
    let radial: Vec<f64> = f
        .mesh
        .vertices
        .iter()
        .map(|v| DVec3::from_array(v.map(f64::from)).length() - R)
        .collect();
    let rms = (radial.iter().map(|e| e * e).sum::<f64>() / radial.len() as f64).sqrt();
    let worst = radial.iter().fold(0.0f64, |a, e| a.max(e.abs()));
    let area_ratio = f.mesh.area() / (4.0 * std::f64::consts::PI * R * R);
    eprintln!(
        "sphere 64x48: {} vertices, {} triangles, radial RMS {rms:.3e}, worst {worst:.3e}, \
         area ratio {area_ratio:.4}",
        f.mesh.vertices.len(),
        f.mesh.triangles.len()
    );
    assert!(rms < 2.0e-3, "radial RMS {rms}");
    assert!(worst < 9.0e-3, "worst radial error {worst}");
    // No camera sees below about -71 degrees latitude and the band above
    // it only at grazing angles, so the mesh ends near -65 degrees.
    // Measured: 0.952 of the sphere's area.
    assert!(
        (0.93..0.98).contains(&area_ratio),
        "area ratio {area_ratio}"
    );

    let r = report(
        "sphere 64x48",
        &sphere,
        &f.mesh,
        &sphere.samples(2048, 2),
        &sphere.samples(2048, 3),
    );
    // Measured: CD 2.46e-4, of which the missing bottom cap makes most;
    // accuracy 4.66e-5 against a floor of 4.51e-5, completeness 4.29e-5
    // against 4.40e-5.
    assert!(r.total < 3.2e-4, "CD {}", r.total);
    assert!(r.accuracy < 1.25 * r.floor_accuracy);
    assert!(r.completeness < 1.25 * r.floor_completeness);
}

#[test]
fn turned_cube_from_the_rig() {
    // Turned about z and tipped a little, so no voxel axis is aligned
    // with a face, yet the bottom face stays out of every camera's sight.
    let rotation = DMat3::from_rotation_z(0.4) * DMat3::from_rotation_x(0.15);
    let cube = Cube {
        half: 0.1,
        rotation,
    };
    let corners: Vec<DVec3> = (0..8)
        .map(|c| {
            let s = |bit: usize| if c >> bit & 1 == 1 { 0.1 } else { -0.1 };
            rotation * DVec3::new(s(0), s(1), s(2))
        })
        .collect();
    let (lo, hi) = screwsplat_geometry::bounds_of(&corners).unwrap();
    let f = fuse_shape(&cube, lo, hi, 64, 48);
    let area_ratio = f.mesh.area() / 0.24;
    eprintln!(
        "cube 64x48: voxel {:.3e}, {} triangles, area ratio {area_ratio:.4}",
        f.grid.voxel_size(),
        f.mesh.triangles.len()
    );
    let r = report(
        "cube 64x48",
        &cube,
        &f.mesh,
        &cube.samples(2048, 2),
        &cube.samples(2048, 3),
    );
    assert!(r.accuracy < 1.25 * r.floor_accuracy);
    assert!(r.completeness < 1.25 * r.floor_completeness);
    // Measured: CD 3.64e-4, most of it the unseen bottom face; accuracy
    // 4.02e-5 and completeness 3.48e-5, within 5 % of the floor or below.
    assert!(r.total < 4.5e-4, "CD {}", r.total);
    // Five of six faces are seen (5/6 of the area), and the roughness of
    // fusing 64x48 depth maps (vertex RMS 2 mm off the faces) adds some:
    // measured 0.893 (0.844 at 160x120).
    assert!(
        (0.80..0.93).contains(&area_ratio),
        "area ratio {area_ratio}"
    );
}

#[test]
fn mismatched_depth_is_an_error() {
    let cameras = paper_rig(64, 48);
    let grid = TsdfGrid::for_bounds(DVec3::splat(-R), DVec3::splat(R)).unwrap();
    let depth = vec![1.0f32; 64 * 47];
    let views = [DepthView {
        depth: &depth,
        camera: &cameras[0],
    }];
    let err = Tsdf::fuse(grid, &views).unwrap_err();
    assert!(matches!(err, GeometryError::DepthSize { got: 3008, .. }));
    assert!(err.to_string().contains("64x48"), "{err}");
}

/// Timing at the resolution the demo uses; run with
/// `cargo test --release -p screwsplat-geometry -- --ignored --nocapture`.
#[test]
#[ignore = "timing report, not a check"]
fn sphere_timing_160x120() {
    let sphere = Sphere { radius: R };
    let t = Instant::now();
    let f = fuse_shape(&sphere, DVec3::splat(-R), DVec3::splat(R), 160, 120);
    let total = t.elapsed().as_secs_f64();
    let ours = sample_surface(&f.mesh, 2048, 1).unwrap();
    let exact = sphere.samples(2048, 2);
    let t = Instant::now();
    let cd = chamfer(&ours, &exact).unwrap();
    let cd_seconds = t.elapsed().as_secs_f64();
    eprintln!(
        "sphere 160x120 on {} threads: fuse 48 views {:.3} s, marching cubes {:.3} s \
         ({} triangles), with ray casting {:.3} s; CD {:.4e} in {:.4} s",
        rayon::current_num_threads(),
        f.fuse_seconds,
        f.extract_seconds,
        f.mesh.triangles.len(),
        total,
        cd.total(),
        cd_seconds
    );
}
