//! `render`: a fitted model's colour, depth and parts from any camera, at
//! any joint values.

use crate::run_files::load_model_at;
use anyhow::{Context, Result, bail};
use screwsplat_math::glam::DVec3;
use screwsplat_math::{Camera, paper_rig};
use screwsplat_model::Model;
use screwsplat_run::{Pose, RunPaths, Selection, read_report, render_view};
use std::path::{Path, PathBuf};

/// Arguments of `render`.
#[derive(clap::Args)]
pub struct RenderArgs {
    /// Run folder of a fit.
    pub run: PathBuf,
    /// Render at the model's angles of this training configuration.
    #[arg(long, conflicts_with = "angles")]
    pub config: Option<usize>,
    /// Render at these joint values, one per joint of report.json
    /// (comma separated, radians or scene units).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub angles: Option<Vec<f64>>,
    /// Rig camera (0-47).
    #[arg(long, default_value_t = 3, conflicts_with = "look_from")]
    pub camera: usize,
    /// A camera at this point looking at the origin (z up), instead of a rig camera.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub look_from: Option<Vec<f64>>,
    /// Image width (rig intrinsics scale with it).
    #[arg(long, default_value_t = 640)]
    pub width: u32,
    /// Image height.
    #[arg(long, default_value_t = 480)]
    pub height: u32,
    /// Output folder: `render.png`, `render_depth.png` (16-bit mm),
    /// `render_depth.f32` (raw little-endian camera z), `render_parts.png`.
    #[arg(long, required_unless_present = "gif")]
    pub out: Option<PathBuf>,
    /// Animate joint J (its index in report.json) through its range and back.
    #[arg(long, requires = "gif")]
    pub sweep: Option<usize>,
    /// Animate every joint in turn.
    #[arg(long, requires = "gif", conflicts_with = "sweep")]
    pub all: bool,
    /// GIF file for --sweep / --all.
    #[arg(long)]
    pub gif: Option<PathBuf>,
    /// Frames per sweep.
    #[arg(long, default_value_t = 24, value_parser = crate::args::count(2, 10_000))]
    pub frames: usize,
}

/// Joint values for every screw from values given per report joint.
fn screw_values(model: &Model, run: &Path, per_joint: &[f64]) -> Result<Vec<f64>> {
    let facts = read_report(&RunPaths::new(run).report)?;
    if per_joint.len() != facts.joints.len() {
        bail!(
            "--angles has {} value(s) but the model has {} recovered joint(s)",
            per_joint.len(),
            facts.joints.len()
        );
    }
    if let Some(v) = per_joint.iter().find(|v| !v.is_finite()) {
        bail!("--angles holds {v}, which is not a finite number");
    }
    let mut values = vec![0.0; model.screws.len()];
    for (j, v) in facts.joints.iter().zip(per_joint) {
        if j.screw >= values.len() {
            bail!(
                "report.json names screw {} the model does not have",
                j.screw
            );
        }
        values[j.screw] = *v;
    }
    Ok(values)
}

/// Runs `render`.
pub fn render(a: &RenderArgs) -> Result<()> {
    let model = load_model_at(&a.run)?;
    let cam: Camera = match &a.look_from {
        Some(p) => {
            if p.len() != 3 || p.iter().any(|v| !v.is_finite()) {
                bail!("--look-from needs three finite numbers x,y,z");
            }
            let eye = DVec3::new(p[0], p[1], p[2]);
            if eye.length() < 1e-6 {
                bail!("--look-from must not be the origin, which the camera looks at");
            }
            let up = if eye.normalize().z.abs() > 0.999 {
                DVec3::Y
            } else {
                DVec3::Z
            };
            Camera::look_at(
                paper_rig(a.width, a.height)[0].intrinsics,
                eye,
                DVec3::ZERO,
                up,
            )
        }
        None => *paper_rig(a.width, a.height)
            .get(a.camera)
            .with_context(|| format!("--camera {} is not a rig camera (0-47)", a.camera))?,
    };
    let values;
    let pose = match (&a.angles, a.config) {
        (Some(v), _) => {
            values = screw_values(&model, &a.run, v)?;
            Pose::Values(&values)
        }
        (None, Some(k)) => Pose::Config(k),
        (None, None) => Pose::Config(0),
    };
    if let Some(gif) = &a.gif {
        let facts = read_report(&RunPaths::new(&a.run).report)?;
        let sweep = match (a.sweep, a.all) {
            (Some(j), _) => screwsplat_export::Sweep::Joint(j),
            (None, true) => screwsplat_export::Sweep::All,
            (None, false) => bail!("--gif needs --sweep J or --all"),
        };
        let mut opts = screwsplat_export::AnimOptions::new(cam);
        opts.frames = a.frames;
        opts.fixed = match &pose {
            Pose::Values(v) => screwsplat_export::FixedPose::Values(v.to_vec()),
            Pose::Config(k) => screwsplat_export::FixedPose::Config(*k),
            Pose::Midpoint(k, _) => screwsplat_export::FixedPose::Config(*k),
        };
        let n = screwsplat_export::write_gif(gif, &model, &facts.joints, sweep, &opts)?;
        println!("wrote {} ({n} frames)", gif.display());
    }
    if let Some(out) = &a.out {
        let view = render_view(&model, pose, Selection::Whole, &cam, [1.0; 3])?;
        std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
        let files = view.write_files(out, "render")?;
        println!(
            "wrote {}, {}, {} and {}",
            files.rgb.display(),
            files.depth_png.display(),
            files.depth_f32.display(),
            files.parts.display()
        );
    }
    Ok(())
}
