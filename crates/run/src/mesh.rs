//! Meshes of a posed model by the evaluation protocol (paper Appendix C.1,
//! as the official evaluation code does it):
//!
//! 1. pose the Gaussians being meshed ([`posed_gaussians`]): the whole
//!    model as rendered, or one part alone (its hard segmentation);
//! 2. take the bounding box of their centres, counting only Gaussians with
//!    an effective opacity of at least [`BOUNDS_MIN_OPACITY`], and build the
//!    protocol grid [`TsdfGrid::for_bounds`] on it (box + 10 %, voxel =
//!    smallest side / 64);
//! 3. render depth from the paper's 48 rig cameras at the chosen
//!    resolution; pixels with opacity below [`MASK_ALPHA`] are background;
//! 4. fuse the depth maps into a TSDF, with background pixels given a depth
//!    beyond the grid so that they carve free space (the official code sets
//!    empty pixels to a far depth likewise), and extract the surface by
//!    marching cubes.

use crate::error::{Result, RunError};
use crate::pose::{BOUNDS_MIN_OPACITY, Selection, posed_gaussians, visible_centres};
use crate::view::{MASK_ALPHA, WHITE, render_gaussians};
use glam::DVec3;
use screwsplat_geometry::{Mesh, Tsdf, TsdfGrid, bounds_of};
use screwsplat_math::{Camera, paper_rig};
use screwsplat_model::Model;
use screwsplat_render::Gaussians;

/// Settings of the meshing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MeshOptions {
    /// Width of the depth renders (the rig's intrinsics are scaled to it).
    pub width: u32,
    /// Height of the depth renders.
    pub height: u32,
}

impl Default for MeshOptions {
    /// The paper's 640x480.
    fn default() -> Self {
        Self {
            width: 640,
            height: 480,
        }
    }
}

impl MeshOptions {
    fn check(&self) -> Result<()> {
        if self.width < 8 || self.height < 8 || self.width > 8192 || self.height > 8192 {
            return Err(RunError::Options(format!(
                "mesh render size {}x{} is outside 8x8 .. 8192x8192",
                self.width, self.height
            )));
        }
        Ok(())
    }
}

/// A mesh and what it was made of.
#[derive(Debug, Clone)]
pub struct PartMesh {
    /// Which Gaussians were meshed.
    pub selection: Selection,
    /// The extracted surface.
    pub mesh: Mesh,
    /// Gaussians rendered.
    pub gaussians: usize,
    /// Voxel size of the fusion grid (scene units).
    pub voxel_size: f64,
}

/// The mesh of arbitrary Gaussians seen by `cameras`, by steps 2-4 of the
/// module documentation; also returns the grid used.
pub fn mesh_gaussians(g: &Gaussians, cameras: &[Camera], what: &str) -> Result<(Mesh, TsdfGrid)> {
    if cameras.is_empty() {
        return Err(RunError::Options("no camera to render depth from".into()));
    }
    let centres = visible_centres(g, BOUNDS_MIN_OPACITY);
    let Some((lo, hi)) = bounds_of(&centres) else {
        return Err(RunError::NothingToMesh {
            what: what.to_string(),
        });
    };
    let grid = TsdfGrid::for_bounds(lo, hi)?;
    let corners: Vec<DVec3> = (0..8)
        .map(|c| {
            let (a, b) = (grid.origin(), grid.max_point());
            DVec3::new(
                if c & 1 == 0 { a.x } else { b.x },
                if c & 2 == 0 { a.y } else { b.y },
                if c & 4 == 0 { a.z } else { b.z },
            )
        })
        .collect();
    let diagonal = (grid.max_point() - grid.origin()).length();
    let mut tsdf = Tsdf::new(grid);
    for cam in cameras {
        let view = render_gaussians(g, cam, WHITE)?;
        // Beyond every voxel, so background carves the whole ray.
        let far = corners
            .iter()
            .map(|&p| cam.to_camera(p).z)
            .fold(0.0f64, f64::max)
            + diagonal;
        let depth: Vec<f32> = view
            .depth
            .iter()
            .zip(&view.alpha)
            .map(|(&d, &a)| {
                if a >= MASK_ALPHA && d.is_finite() && d > 0.0 {
                    d
                } else {
                    far as f32
                }
            })
            .collect();
        tsdf.integrate(&depth, cam)?;
    }
    Ok((tsdf.extract_mesh(), grid))
}

/// The mesh of `selection` of `model` posed at `values` (one per screw),
/// fused from the paper's 48 rig cameras at `opts`' resolution.
pub fn mesh_model(
    model: &Model,
    values: &[f64],
    selection: Selection,
    opts: &MeshOptions,
) -> Result<PartMesh> {
    opts.check()?;
    let g = posed_gaussians(model, values, selection)?;
    let cameras = paper_rig(opts.width, opts.height);
    let (mesh, grid) = mesh_gaussians(&g, &cameras, &selection.to_string())?;
    Ok(PartMesh {
        selection,
        mesh,
        gaussians: g.len(),
        voxel_size: grid.voxel_size(),
    })
}

/// Meshes of the whole model and of every part at `values`: the base and
/// each part of an active screw (confidence above the model's
/// `min_confidence`, as in training). Parts without a visible Gaussian are left out. The
/// whole model comes first, then the parts in index order.
pub fn mesh_parts(model: &Model, values: &[f64], opts: &MeshOptions) -> Result<Vec<PartMesh>> {
    let mut out = vec![mesh_model(model, values, Selection::Whole, opts)?];
    for p in 0..model.gaussians.n_parts {
        if p > 0 && model.screws.gamma(p - 1) <= model.min_confidence {
            continue;
        }
        match mesh_model(model, values, Selection::Part(p), opts) {
            Ok(m) => out.push(m),
            Err(RunError::NothingToMesh { .. }) => {}
            Err(e) => return Err(e),
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Small opaque Gaussians on a sphere of radius 0.1 at the origin.
    fn sphere(n: usize, sigma: f32) -> Gaussians {
        let mut g = Gaussians::empty(0);
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        for i in 0..n {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).sqrt();
            let a = golden * i as f64;
            let p = DVec3::new(r * a.cos(), r * a.sin(), z) * 0.1;
            g.push(
                p.as_vec3().to_array(),
                [1.0, 0.0, 0.0, 0.0],
                [sigma.ln(); 3],
                4.0,
                &[0.0; 3],
            );
        }
        g
    }

    #[test]
    fn a_sphere_of_splats_meshes_onto_the_sphere() {
        let g = sphere(6000, 0.003);
        let cams = paper_rig(160, 120);
        let (mesh, grid) = mesh_gaussians(&g, &cams, "sphere").unwrap();
        // Box of the centres 0.2 wide, + 10 %, / 64.
        assert!((grid.voxel_size() - 0.22 / 64.0).abs() < 1e-4);
        let radial: Vec<f64> = mesh
            .vertices
            .iter()
            .map(|v| DVec3::from_array(v.map(f64::from)).length() - 0.1)
            .collect();
        let mean = radial.iter().sum::<f64>() / radial.len() as f64;
        let rms = (radial.iter().map(|d| d * d).sum::<f64>() / radial.len() as f64).sqrt();
        // The surface comes out a little outside the centres: opacity
        // reaches the 0.5 mask about a splat radius (3 mm) beyond them, so
        // silhouettes and with them the carved hull are that much wider,
        // and a pixel spans 6.6 mm at the rig's 1 m at this resolution
        // (measured: 6.5 mm here, 4.0 mm at 640x480).
        assert!(mesh.vertices.iter().any(|v| v[2] > 0.095));
        assert!(mean > 0.0 && mean < 0.008, "mean radial offset {mean}");
        assert!(rms < 0.009, "rms radial offset {rms}");
    }

    #[test]
    fn nothing_visible_is_nothing_to_mesh() {
        let mut g = sphere(10, 0.003);
        g.opacity_logits.fill(-20.0);
        let e = mesh_gaussians(&g, &paper_rig(16, 12), "faint").unwrap_err();
        assert!(
            e.to_string().contains("faint has no visible Gaussian"),
            "{e}"
        );
        let e = mesh_gaussians(&sphere(10, 0.003), &[], "x").unwrap_err();
        assert!(e.to_string().contains("no camera"), "{e}");
    }
}
