//! Truncated signed distance fusion of depth maps on a regular voxel grid.
//!
//! Each voxel stores a signed distance to the nearest observed surface
//! along the camera's optical axis, divided by the truncation distance and
//! clamped to `[-1, 1]`: positive in front of surfaces (seen free space),
//! negative behind them. Depth maps are fused by a weighted running average,
//! as in the TSDF code of the official ScrewSplat release:
//!
//! - a voxel is projected into the view and looks up the pixel containing
//!   it (pixel `(i, j)` covers `[i, i + 1) x [j, j + 1)`);
//! - with that pixel's depth `d` (camera-space z) and the voxel's own
//!   camera-space z, the difference `d - z` is the signed distance;
//! - voxels outside the image, in front of the camera's plane, on pixels
//!   without data, or more than the truncation distance behind the surface
//!   are left alone, so space hidden behind a surface stays unobserved;
//! - otherwise `min(1, (d - z) / truncation)` enters the voxel's average.
//!
//! The truncation distance defaults to [`Tsdf::DEFAULT_TRUNCATION_VOXELS`]
//! voxels, the value of the official code.

use crate::error::{GeometryError, Result};
use crate::marching_cubes::marching_cubes;
use crate::mesh::Mesh;
use glam::DVec3;
use rayon::prelude::*;
use screwsplat_math::Camera;

/// The most voxels a grid may have: 2^26 voxels take 512 MiB as values and
/// weights, beyond which a mistaken box would exhaust memory.
pub const MAX_VOXELS: usize = 1 << 26;

/// A regular grid of sample points: voxel `(x, y, z)` sits at
/// `origin + voxel_size * (x, y, z)`, for `x < dims[0]` and so on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TsdfGrid {
    origin: DVec3,
    voxel_size: f64,
    dims: [usize; 3],
}

impl TsdfGrid {
    /// Voxels along the smallest side of the enlarged box in
    /// [`TsdfGrid::for_bounds`].
    pub const PROTOCOL_DIVISIONS: f64 = 64.0;
    /// Relative enlargement of each side of the box in
    /// [`TsdfGrid::for_bounds`].
    pub const PROTOCOL_MARGIN: f64 = 0.1;
    /// No side of a [`TsdfGrid::for_bounds`] box is shorter than the
    /// longest one divided by this.
    pub const MIN_SIDE_FRACTION: f64 = 8.0;

    /// A grid from its first sample point, spacing and size.
    ///
    /// Errors when a value is not finite, the spacing is not positive, a
    /// dimension is below 2 (no cell to extract) or there are more than
    /// [`MAX_VOXELS`] voxels.
    pub fn new(origin: DVec3, voxel_size: f64, dims: [usize; 3]) -> Result<Self> {
        if !origin.is_finite() {
            return Err(GeometryError::Grid(format!(
                "origin {origin} is not finite"
            )));
        }
        if !(voxel_size.is_finite() && voxel_size > 0.0) {
            return Err(GeometryError::Grid(format!(
                "voxel size must be positive and finite, got {voxel_size}"
            )));
        }
        if dims.iter().any(|&d| d < 2) {
            return Err(GeometryError::Grid(format!(
                "every dimension needs at least 2 voxels, got {dims:?}"
            )));
        }
        let count = dims
            .iter()
            .try_fold(1usize, |acc, &d| acc.checked_mul(d))
            .filter(|&n| n <= MAX_VOXELS);
        if count.is_none() {
            return Err(GeometryError::Grid(format!(
                "{dims:?} voxels exceed the limit of {MAX_VOXELS}"
            )));
        }
        Ok(Self {
            origin,
            voxel_size,
            dims,
        })
    }

    /// The smallest grid with spacing `voxel_size` whose samples span the
    /// box `[min, max]`, starting at `min`.
    pub fn covering(min: DVec3, max: DVec3, voxel_size: f64) -> Result<Self> {
        check_box(min, max)?;
        if !(voxel_size.is_finite() && voxel_size > 0.0) {
            return Err(GeometryError::Grid(format!(
                "voxel size must be positive and finite, got {voxel_size}"
            )));
        }
        let cells = ((max - min) / voxel_size).ceil();
        if cells.max_element() > MAX_VOXELS as f64 {
            return Err(GeometryError::Grid(format!(
                "box {min} .. {max} at voxel size {voxel_size} exceeds the limit of {MAX_VOXELS} voxels"
            )));
        }
        // One more sample than cells, so the last sample reaches `max`; at
        // least one cell per axis so a flat box still has a layer of cells.
        let dims = cells.to_array().map(|c| (c as usize).max(1) + 1);
        Self::new(min, voxel_size, dims)
    }

    /// The evaluation protocol's grid for an object with bounds
    /// `[min, max]` (of the posed Gaussians, say): the box is enlarged by
    /// [`TsdfGrid::PROTOCOL_MARGIN`] (10 %) of its size along each axis,
    /// half on either side, and the voxel size is the smallest side of the
    /// enlarged box divided by [`TsdfGrid::PROTOCOL_DIVISIONS`] (64).
    ///
    /// Sides shorter than the longest one divided by
    /// [`TsdfGrid::MIN_SIDE_FRACTION`] are widened to that first.
    ///
    /// Errors when the box is a point, inverted or not finite.
    pub fn for_bounds(min: DVec3, max: DVec3) -> Result<Self> {
        check_box(min, max)?;
        let size = (max - min) * (1.0 + Self::PROTOCOL_MARGIN);
        if size.max_element() <= 0.0 {
            return Err(GeometryError::Grid(format!(
                "box {min} .. {max} is a single point, so it gives no voxel size"
            )));
        }
        // A flat or very thin box (one part of an object, such as a lid)
        // would give a tiny voxel and a huge grid, and no room on either
        // side of its surface: its thin sides grow to an eighth of the
        // longest one. Boxes of whole objects are rarely that thin, so the
        // protocol's rule is unchanged for them.
        let size = size.max(DVec3::splat(size.max_element() / Self::MIN_SIDE_FRACTION));
        let centre = 0.5 * (min + max);
        let lo = centre - 0.5 * size;
        Self::covering(
            lo,
            centre + 0.5 * size,
            size.min_element() / Self::PROTOCOL_DIVISIONS,
        )
    }

    /// Position of voxel `(0, 0, 0)`.
    pub fn origin(&self) -> DVec3 {
        self.origin
    }

    /// Spacing between voxel centres.
    pub fn voxel_size(&self) -> f64 {
        self.voxel_size
    }

    /// Voxels along x, y and z.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// Total number of voxels.
    pub fn len(&self) -> usize {
        self.dims.iter().product()
    }

    /// Always false: a grid has at least 2 voxels per axis.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Linear index of voxel `(x, y, z)`, x fastest.
    pub fn index(&self, x: usize, y: usize, z: usize) -> usize {
        x + self.dims[0] * (y + self.dims[1] * z)
    }

    /// Voxel coordinates of linear index `i`.
    pub fn coords(&self, i: usize) -> [usize; 3] {
        let [nx, ny, _] = self.dims;
        [i % nx, (i / nx) % ny, i / (nx * ny)]
    }

    /// World position of voxel `(x, y, z)`.
    pub fn point(&self, x: usize, y: usize, z: usize) -> DVec3 {
        self.origin + self.voxel_size * DVec3::new(x as f64, y as f64, z as f64)
    }

    /// Position of the last voxel, the far corner of the sampled box.
    pub fn max_point(&self) -> DVec3 {
        let [nx, ny, nz] = self.dims;
        self.point(nx - 1, ny - 1, nz - 1)
    }
}

fn check_box(min: DVec3, max: DVec3) -> Result<()> {
    if !(min.is_finite() && max.is_finite()) {
        return Err(GeometryError::Grid(format!(
            "box {min} .. {max} is not finite"
        )));
    }
    if min.cmpgt(max).any() {
        return Err(GeometryError::Grid(format!(
            "box minimum {min} exceeds its maximum {max}"
        )));
    }
    Ok(())
}

/// One depth map and the camera that saw it.
#[derive(Debug, Clone, Copy)]
pub struct DepthView<'a> {
    /// Camera-space z per pixel, row-major, `width * height` values; 0 or
    /// non-finite where there is no data.
    pub depth: &'a [f32],
    /// The camera, whose intrinsics give the image size.
    pub camera: &'a Camera,
}

/// A TSDF volume: normalised signed distances and their weights on a grid.
#[derive(Debug, Clone)]
pub struct Tsdf {
    grid: TsdfGrid,
    truncation: f64,
    values: Vec<f32>,
    weights: Vec<f32>,
}

impl Tsdf {
    /// Default truncation distance in voxels.
    pub const DEFAULT_TRUNCATION_VOXELS: f64 = 4.0;

    /// An empty volume with truncation [`Tsdf::DEFAULT_TRUNCATION_VOXELS`]
    /// voxels.
    pub fn new(grid: TsdfGrid) -> Self {
        Self {
            grid,
            truncation: Self::DEFAULT_TRUNCATION_VOXELS * grid.voxel_size(),
            values: vec![1.0; grid.len()],
            weights: vec![0.0; grid.len()],
        }
    }

    /// An empty volume with truncation distance `truncation` in scene
    /// units; errors unless it is positive and finite.
    pub fn with_truncation(grid: TsdfGrid, truncation: f64) -> Result<Self> {
        if !(truncation.is_finite() && truncation > 0.0) {
            return Err(GeometryError::Parameter(format!(
                "truncation must be positive and finite, got {truncation}"
            )));
        }
        Ok(Self {
            truncation,
            ..Self::new(grid)
        })
    }

    /// Fuses `views` into a new volume on `grid`.
    pub fn fuse(grid: TsdfGrid, views: &[DepthView<'_>]) -> Result<Self> {
        let mut tsdf = Self::new(grid);
        for v in views {
            tsdf.integrate(v.depth, v.camera)?;
        }
        Ok(tsdf)
    }

    /// The grid.
    pub fn grid(&self) -> &TsdfGrid {
        &self.grid
    }

    /// Truncation distance in scene units.
    pub fn truncation(&self) -> f64 {
        self.truncation
    }

    /// Normalised signed distances in `[-1, 1]`, indexed like
    /// [`TsdfGrid::index`]; 1 where unobserved.
    pub fn values(&self) -> &[f32] {
        &self.values
    }

    /// Accumulated observation weights; 0 where unobserved.
    pub fn weights(&self) -> &[f32] {
        &self.weights
    }

    /// Signed distance of voxel `(x, y, z)` in scene units, `None` when it
    /// is outside the grid or unobserved.
    pub fn distance(&self, x: usize, y: usize, z: usize) -> Option<f64> {
        let [nx, ny, nz] = self.grid.dims();
        if x >= nx || y >= ny || z >= nz {
            return None;
        }
        let i = self.grid.index(x, y, z);
        (self.weights[i] > 0.0).then(|| self.values[i] as f64 * self.truncation)
    }

    /// Number of voxels with at least one observation.
    pub fn observed(&self) -> usize {
        self.weights.iter().filter(|&&w| w > 0.0).count()
    }

    /// Fuses one depth map with weight 1.
    pub fn integrate(&mut self, depth: &[f32], camera: &Camera) -> Result<()> {
        self.integrate_weighted(depth, camera, 1.0)
    }

    /// Fuses one depth map (camera-space z per pixel, row-major; 0 or
    /// non-finite where there is no data) seen by `camera`, with
    /// observation weight `weight`.
    ///
    /// Errors, leaving the volume unchanged, when the depth map does not
    /// have one value per pixel, holds a negative depth, the camera is
    /// invalid, or the weight is not positive and finite.
    pub fn integrate_weighted(
        &mut self,
        depth: &[f32],
        camera: &Camera,
        weight: f32,
    ) -> Result<()> {
        check_view(depth, camera)?;
        if !(weight.is_finite() && weight > 0.0) {
            return Err(GeometryError::Parameter(format!(
                "observation weight must be positive and finite, got {weight}"
            )));
        }
        let k = camera.intrinsics;
        let (w, h) = (k.width as usize, k.height as usize);
        let r = camera.world_to_camera.rotation;
        let vs = self.grid.voxel_size();
        // Camera-space position of voxel (x, y, z) is
        // base + x * sx + y * sy + z * sz: one add per voxel, no matrices.
        let base = camera.to_camera(self.grid.origin());
        let (sx, sy, sz) = (r.x_axis * vs, r.y_axis * vs, r.z_axis * vs);
        let trunc = self.truncation;
        let [nx, ny, _] = self.grid.dims();
        let weight = weight as f64;
        self.values
            .par_chunks_mut(nx * ny)
            .zip(self.weights.par_chunks_mut(nx * ny))
            .enumerate()
            .for_each(|(z, (values, weights))| {
                let layer = base + sz * z as f64;
                for y in 0..ny {
                    let row = layer + sy * y as f64;
                    for x in 0..nx {
                        let p = row + sx * x as f64;
                        // The same test as `Camera::project`.
                        if p.z <= 1e-9 {
                            continue;
                        }
                        let u = k.fx * p.x / p.z + k.cx;
                        let v = k.fy * p.y / p.z + k.cy;
                        // Written so that NaN fails too.
                        if !(u >= 0.0 && v >= 0.0 && u < w as f64 && v < h as f64) {
                            continue;
                        }
                        let d = depth[v as usize * w + u as usize];
                        if !(d.is_finite() && d > 0.0) {
                            continue;
                        }
                        let diff = d as f64 - p.z;
                        if diff < -trunc {
                            continue;
                        }
                        let sdf = (diff / trunc).min(1.0);
                        let i = x + nx * y;
                        let w_old = weights[i] as f64;
                        let w_new = w_old + weight;
                        values[i] = ((values[i] as f64 * w_old + sdf * weight) / w_new) as f32;
                        weights[i] = w_new as f32;
                    }
                }
            });
        Ok(())
    }

    /// The zero level set as a mesh, by [`marching_cubes`]; cells touching
    /// unobserved voxels are skipped.
    pub fn extract_mesh(&self) -> Mesh {
        marching_cubes(&self.grid, &self.values, &self.weights)
            .expect("a volume's arrays match its grid")
    }
}

fn check_view(depth: &[f32], camera: &Camera) -> Result<()> {
    let k = &camera.intrinsics;
    k.validate().map_err(GeometryError::Camera)?;
    let pose = &camera.world_to_camera;
    if !(pose.rotation.is_finite() && pose.translation.is_finite()) {
        return Err(GeometryError::Camera("pose is not finite".into()));
    }
    screwsplat_math::rigid::check_rotation(&pose.rotation)
        .map_err(|e| GeometryError::Camera(e.to_string()))?;
    let expected = k.width as usize * k.height as usize;
    if depth.len() != expected {
        return Err(GeometryError::DepthSize {
            got: depth.len(),
            width: k.width,
            height: k.height,
            expected,
        });
    }
    if let Some(i) = depth.iter().position(|&d| d < 0.0 && d.is_finite()) {
        return Err(GeometryError::NegativeDepth {
            x: (i % k.width as usize) as u32,
            y: (i / k.width as usize) as u32,
            value: depth[i],
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use screwsplat_math::{Intrinsics, Rigid};

    #[test]
    fn protocol_grid() {
        let g =
            TsdfGrid::for_bounds(DVec3::new(-0.2, -0.1, 0.0), DVec3::new(0.2, 0.1, 0.05)).unwrap();
        // Enlarged sides 0.44, 0.22, 0.055; voxel 0.055 / 64.
        let vs = 0.055 / 64.0;
        assert!((g.voxel_size() - vs).abs() < 1e-15);
        assert!(
            g.origin()
                .abs_diff_eq(DVec3::new(-0.22, -0.11, -0.0025), 1e-12)
        );
        assert!(
            g.max_point()
                .cmpge(DVec3::new(0.22, 0.11, 0.0525) - 1e-12)
                .all()
        );
        assert!(
            g.max_point()
                .cmplt(DVec3::new(0.22, 0.11, 0.0525) + vs)
                .all()
        );
        assert_eq!(g.dims()[2], 65);
        let i = g.index(3, 4, 5);
        assert_eq!(g.coords(i), [3, 4, 5]);
    }

    #[test]
    fn grid_rejects_bad_boxes() {
        let z = DVec3::ZERO;
        for (lo, hi) in [(z, z), (DVec3::ONE, z), (z, DVec3::new(f64::NAN, 1.0, 1.0))] {
            assert!(
                matches!(TsdfGrid::for_bounds(lo, hi), Err(GeometryError::Grid(_))),
                "{lo} .. {hi}"
            );
        }
        // A flat box gets thin sides of an eighth of its longest.
        let flat = TsdfGrid::for_bounds(z, DVec3::new(1.0, 1.0, 0.0)).unwrap();
        assert!((flat.voxel_size() - 1.1 / 8.0 / 64.0).abs() < 1e-12);
        assert!(flat.origin().z < -0.06 && flat.max_point().z > 0.06);
        assert!(TsdfGrid::new(z, 0.0, [4, 4, 4]).is_err());
        assert!(TsdfGrid::new(z, 1.0, [1, 4, 4]).is_err());
        assert!(TsdfGrid::covering(z, DVec3::ONE, -1.0).is_err());
    }

    fn camera(width: u32, height: u32) -> Camera {
        let k = Intrinsics {
            fx: 50.0,
            fy: 50.0,
            cx: width as f64 / 2.0,
            cy: height as f64 / 2.0,
            width,
            height,
        };
        Camera::look_at(k, DVec3::new(0.0, 0.0, 1.0), DVec3::ZERO, DVec3::Y)
    }

    #[test]
    fn plane_gives_truncated_distances() {
        // A camera looking down -z at a wall at z = 0: depth 1 everywhere.
        let cam = camera(40, 30);
        let depth = vec![1.0f32; 40 * 30];
        let grid = TsdfGrid::new(DVec3::new(-0.05, -0.05, -0.1), 0.01, [11, 11, 21]).unwrap();
        let mut tsdf = Tsdf::new(grid);
        tsdf.integrate(&depth, &cam).unwrap();
        let t = tsdf.truncation();
        assert!((t - 0.04).abs() < 1e-15);
        for z in 0..21 {
            let world_z = -0.1 + 0.01 * z as f64;
            let got = tsdf.distance(5, 5, z);
            if world_z < -t - 1e-9 {
                assert_eq!(got, None, "z {world_z}");
            } else if world_z > -t + 1e-9 {
                let want = world_z.min(t);
                assert!((got.unwrap() - want).abs() < 1e-6, "z {world_z}: {got:?}");
            }
        }
        // Fusing the same view again leaves the average where it was.
        let before = tsdf.values().to_vec();
        tsdf.integrate(&depth, &cam).unwrap();
        assert_eq!(before, tsdf.values());
        assert!(tsdf.weights().iter().all(|&w| w == 0.0 || w == 2.0));
    }

    #[test]
    fn bad_views_are_refused_and_change_nothing() {
        let cam = camera(40, 30);
        let grid = TsdfGrid::new(DVec3::splat(-0.05), 0.01, [11, 11, 11]).unwrap();
        let mut tsdf = Tsdf::new(grid);
        let err = tsdf.integrate(&vec![1.0; 40 * 29], &cam).unwrap_err();
        assert!(matches!(
            err,
            GeometryError::DepthSize {
                got: 1160,
                width: 40,
                height: 30,
                expected: 1200
            }
        ));
        assert!(err.to_string().contains("40x30"), "{err}");
        let mut depth = vec![1.0; 40 * 30];
        depth[41] = -0.5;
        assert!(matches!(
            tsdf.integrate(&depth, &cam),
            Err(GeometryError::NegativeDepth { x: 1, y: 1, .. })
        ));
        depth[41] = f32::NAN;
        tsdf.integrate(&depth, &cam).unwrap();
        let mut broken = cam;
        broken.intrinsics.fx = f64::NAN;
        assert!(matches!(
            tsdf.integrate(&depth, &broken),
            Err(GeometryError::Camera(_))
        ));
        broken = cam;
        broken.world_to_camera = Rigid::new(
            broken.world_to_camera.rotation * 2.0,
            broken.world_to_camera.translation,
        );
        assert!(matches!(
            tsdf.integrate(&depth, &broken),
            Err(GeometryError::Camera(_))
        ));
        assert!(tsdf.integrate_weighted(&depth, &cam, 0.0).is_err());
        assert!(Tsdf::with_truncation(grid, f64::INFINITY).is_err());
        let w: f32 = tsdf.weights().iter().sum();
        // Only the one good view was fused.
        assert_eq!(w as usize, tsdf.observed());
    }
}
