//! `eval`: a fitted run measured against its dataset's ground truth.

use crate::run_files::{load_model_at, write_file};
use anyhow::Result;
use screwsplat_data::{Dataset, read_dataset};
use screwsplat_eval::{Metrics, MetricsOptions, evaluate, table_header, table_row, write_metrics};
use screwsplat_run::{MeshOptions, RunPaths, read_report};
use std::path::{Path, PathBuf};

/// Arguments of `eval`.
#[derive(clap::Args)]
pub struct EvalArgs {
    /// Run folder of a fit.
    pub run: PathBuf,
    /// Ground-truth dataset (the one fitted, with its ground truth).
    #[arg(long)]
    pub gt: PathBuf,
    /// Output file (default RUN/metrics.json); a Markdown row goes beside it.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Skip meshes and Chamfer distances (the slow part).
    #[arg(long)]
    pub no_geometry: bool,
    /// Skip PSNR/SSIM at the unseen configurations.
    #[arg(long)]
    pub no_appearance: bool,
    /// Depth resolution for meshing (the protocol's 640x480 by default).
    #[arg(long, default_value_t = 640, value_parser = crate::args::side)]
    pub mesh_width: u32,
    /// Depth height for meshing.
    #[arg(long, default_value_t = 480, value_parser = crate::args::side)]
    pub mesh_height: u32,
}

/// Evaluates one run and writes `metrics.json` and `metrics.md`.
pub fn eval_run(run: &Path, gt: &Path, out: &Path, opts: &MetricsOptions) -> Result<Metrics> {
    eval_run_on(run, &read_dataset(gt)?, out, opts)
}

/// [`eval_run`] against a dataset already in memory.
pub(crate) fn eval_run_on(
    run: &Path,
    ds: &Dataset,
    out: &Path,
    opts: &MetricsOptions,
) -> Result<Metrics> {
    let model = load_model_at(run)?;
    let facts = read_report(&RunPaths::new(run).report)?;
    let m = evaluate(&model, &facts.joints, ds, Some(&facts), opts)?;
    write_metrics(out, &m)?;
    let name = run
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "run".into());
    let md = format!("{}\n{}\n", table_header(), table_row(&name, &m));
    write_file(&out.with_extension("md"), md.as_bytes())?;
    Ok(m)
}

pub(crate) fn metrics_options(
    no_geometry: bool,
    no_appearance: bool,
    w: u32,
    h: u32,
) -> MetricsOptions {
    MetricsOptions {
        mesh: MeshOptions {
            width: w,
            height: h,
        },
        geometry: !no_geometry,
        appearance: !no_appearance,
        ..MetricsOptions::default()
    }
}

/// Runs `eval`.
pub fn eval(a: &EvalArgs) -> Result<()> {
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| RunPaths::new(&a.run).metrics);
    crate::run_files::check_out(&out)?;
    let opts = metrics_options(a.no_geometry, a.no_appearance, a.mesh_width, a.mesh_height);
    let m = eval_run(&a.run, &a.gt, &out, &opts)?;
    let name = a
        .run
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    println!("{}\n{}", table_header(), table_row(&name, &m));
    for n in &m.notes {
        println!("note: {n}");
    }
    println!("wrote {}", out.display());
    Ok(())
}
