//! What the commands that use a fitted run share: loading its model,
//! writing results, rendering it, and the joint-value search box.

use anyhow::{Context, Result};
use screwsplat_math::Camera;
use screwsplat_model::{Model, load_model};
use screwsplat_run::{JointReport, Pose, RunPaths, Selection, render_view};
use std::path::Path;

/// Loads `RUN/model.ssm`.
pub fn load_model_at(run: &Path) -> Result<Model> {
    let p = RunPaths::new(run).model;
    Ok(load_model(&p)
        .with_context(|| format!("cannot load the model {}", p.display()))?
        .0)
}

/// Checks before any work that `--out` can be written.
pub fn check_out(path: &Path) -> Result<()> {
    screwsplat_files::check_writable(path).with_context(|| format!("--out {}", path.display()))
}

/// Writes `bytes` to `path` atomically, creating its folder first.
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    Ok(screwsplat_run::write_atomic(path, bytes)?)
}

/// RGB render `[y][x][c]` of `model` at screw values `values` from `cam`,
/// over white as in training.
pub fn render_rgb(model: &Model, values: &[f64], cam: &Camera) -> Result<Vec<f32>> {
    Ok(render_view(model, Pose::Values(values), Selection::Whole, cam, [1.0; 3])?.rgb)
}

/// Search box per recovered joint: its limits widened by a tenth of the
/// range, so that a state just beyond the seen ones can be found.
pub fn search_bounds(joints: &[JointReport]) -> Vec<(f64, f64)> {
    joints
        .iter()
        .map(|j| {
            let pad = 0.1 * (j.limits[1] - j.limits[0]).max(1e-3);
            (j.limits[0] - pad, j.limits[1] + pad)
        })
        .collect()
}

/// Screw values: `base` with each recovered joint's screw set from `x`
/// (one value per joint, in report order).
pub fn screw_values(joints: &[JointReport], base: &[f64], x: &[f64]) -> Vec<f64> {
    let mut v = base.to_vec();
    for (j, xj) in joints.iter().zip(x) {
        v[j.screw] = *xj;
    }
    v
}
