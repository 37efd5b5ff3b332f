//! `screwsplat splat`: plain 3D Gaussian splatting of one configuration,
//! with the standard 3DGS schedule, held-out views and a 3DGS PLY.

use anyhow::{Context, Result, bail};
use screwsplat_data::{Configuration, Dataset, read_dataset};
use screwsplat_run::{RunPaths, RunReport, Selection, posed_gaussians, render_gaussians};
use screwsplat_train::TrainConfig;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// The held-out split's file in the run folder.
const SPLIT_FILE: &str = "splat.json";
/// The 3DGS PLY written at the end.
const PLY_FILE: &str = "point_cloud.ply";

/// Arguments of `screwsplat splat`.
#[derive(clap::Args)]
pub struct SplatArgs {
    /// Dataset folder (any layout `info` reads).
    dataset: PathBuf,
    /// The configuration to fit: its name or its index (default: the first).
    #[arg(long)]
    config: Option<String>,
    /// Hold out every this-many-th view of the configuration for PSNR and
    /// SSIM (the 3DGS convention is 8); 0 trains on every view.
    #[arg(long, default_value_t = 8)]
    test_every: usize,
    /// The run folder (it also gets point_cloud.ply) and the start.
    #[command(flatten)]
    run: crate::RunFolderArgs,
    /// Optimisation steps; 0 with --init-ply measures that PLY on the
    /// held-out views as it is (another trainer's output, say) and writes
    /// nothing.
    #[arg(long, default_value_t = screwsplat_train::config::STATIC_ITERATIONS)]
    iterations: u64,
    /// Seed for every random choice.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Initial number of Gaussians (random in the initial cube).
    #[arg(long, default_value_t = 10_000, value_parser = crate::args::count(1, usize::MAX))]
    init_gaussians: usize,
    /// Initial Gaussians are uniform in [-e, e]^3.
    #[arg(long, default_value_t = 0.5, value_parser = screwsplat_train::config::positive_f32)]
    init_extent: f32,
    /// Highest SH degree.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(0..=3))]
    sh_degree: u32,
    /// Raise the SH degree every this many steps.
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u64).range(1..))]
    sh_every: u64,
    /// Densify from this step.
    #[arg(long, default_value_t = 500)]
    densify_from: u64,
    /// Densify until this step (at or below --densify-from: never, which
    /// keeps the Gaussian count fixed).
    #[arg(long, default_value_t = 15_000)]
    densify_until: u64,
    /// Densify every this many steps.
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..))]
    densify_every: u64,
    /// Reset opacities every this many steps.
    #[arg(long, default_value_t = 3000, value_parser = clap::value_parser!(u64).range(1..))]
    opacity_reset_every: u64,
    /// Weight of D-SSIM in the image loss.
    #[arg(long, default_value_t = 0.2, value_parser = screwsplat_train::config::unit_f32)]
    lambda_dssim: f32,
    /// Write a checkpoint every this many steps.
    #[arg(long, default_value_t = 500, value_parser = clap::value_parser!(u64).range(1..))]
    checkpoint_every: u64,
}

/// Which views of which configuration a static run trains on, kept in the
/// run folder so that a resume trains on the same ones.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Split {
    /// The configuration's name.
    configuration: String,
    /// Every this-many-th view is held out (0: none).
    test_every: usize,
    /// The held-out views' names.
    test_views: Vec<String>,
}

/// What `splat` measured, added to report.json as `extra.static`.
#[derive(Debug, Clone, Serialize)]
struct Measured {
    configuration: String,
    train_views: usize,
    test_views: usize,
    test_every: usize,
    /// Mean PSNR (dB) of the held-out views, rendered over white.
    test_psnr_db: Option<f64>,
    /// Mean SSIM of the held-out views.
    test_ssim: Option<f64>,
    /// Wall-clock seconds per training step.
    seconds_per_step: f64,
}

/// The configuration `which` names (a name or an index; the first when
/// `None`).
fn pick<'a>(ds: &'a Dataset, which: Option<&str>) -> Result<&'a Configuration> {
    let Some(w) = which else {
        return ds
            .configurations
            .first()
            .context("the dataset has no configuration");
    };
    if let Some(c) = ds.configurations.iter().find(|c| c.name == w) {
        return Ok(c);
    }
    if let Ok(i) = w.parse::<usize>() {
        if let Some(c) = ds.configurations.get(i) {
            return Ok(c);
        }
        bail!(
            "--config {i}: the dataset has {} configurations (0 to {})",
            ds.configurations.len(),
            ds.configurations.len().saturating_sub(1)
        );
    }
    let names: Vec<&str> = ds.configurations.iter().map(|c| c.name.as_str()).collect();
    bail!(
        "--config {w}: no configuration of that name (there are {})",
        names.join(", ")
    )
}

/// Splits `c`'s views into training and held-out ones: every
/// `test_every`-th view (the 1st, the (n+1)-th, ...) is held out.
fn split(c: &Configuration, test_every: usize) -> Result<(Configuration, Vec<usize>)> {
    let is_held = |i: usize| test_every > 0 && i.is_multiple_of(test_every);
    let held: Vec<usize> = (0..c.frames.len()).filter(|&i| is_held(i)).collect();
    let train = Configuration {
        name: c.name.clone(),
        values: c.values.clone(),
        frames: c
            .frames
            .iter()
            .enumerate()
            .filter(|&(i, _)| !is_held(i))
            .map(|(_, f)| f.clone())
            .collect(),
    };
    if train.frames.is_empty() {
        bail!(
            "--test-every {test_every} leaves no training view of configuration {} ({} views)",
            c.name,
            c.frames.len()
        );
    }
    Ok((train, held))
}

/// The training settings of a static fit from the command line.
fn train_config(a: &SplatArgs) -> TrainConfig {
    TrainConfig {
        iterations: Some(a.iterations),
        seed: a.seed,
        init_gaussians: a.init_gaussians,
        init_extent: a.init_extent,
        sh_degree: a.sh_degree,
        sh_every: a.sh_every,
        densify_from: a.densify_from,
        densify_until: a.densify_until,
        densify_every: a.densify_every,
        opacity_reset_every: a.opacity_reset_every,
        lambda_dssim: a.lambda_dssim,
        checkpoint_every: a.checkpoint_every,
        ..TrainConfig::default()
    }
    .into_static()
}

/// Mean PSNR and SSIM of `model` on `frames`, over white.
fn held_out(
    model: &screwsplat_model::Model,
    frames: &[&screwsplat_data::Frame],
) -> Result<(f64, f64)> {
    let g = posed_gaussians(model, &[], Selection::Whole)?;
    let (mut p, mut s) = (0.0, 0.0);
    for f in frames {
        let view = render_gaussians(&g, &f.camera, [1.0; 3])?;
        let rgb: Vec<f32> = view.rgb.iter().map(|v| v.clamp(0.0, 1.0)).collect();
        let target = f.rgb_over_white();
        p += screwsplat_render::psnr(&rgb, &target)?;
        let k = f.camera.intrinsics;
        s += screwsplat_render::ssim(&rgb, &target, k.width as usize, k.height as usize)? as f64;
    }
    let n = frames.len().max(1) as f64;
    Ok((p / n, s / n))
}

/// Runs `screwsplat splat`.
pub fn splat(a: &SplatArgs, quiet: bool, given: Vec<String>) -> Result<()> {
    let ds = read_dataset(&a.dataset)?;
    crate::warn_about(&ds);
    let c = pick(&ds, a.config.as_deref())?;
    let (train, held) = split(c, a.test_every)?;
    if a.iterations == 0 {
        return measure_only(a, c, &held);
    }
    let want = Split {
        configuration: c.name.clone(),
        test_every: a.test_every,
        test_views: held.iter().map(|&i| c.frames[i].name.clone()).collect(),
    };
    let split_path = a.run.out.join(SPLIT_FILE);
    // A resumed run keeps its views: a finished run is checked against the
    // split written when it finished, an unfinished one by the fit, whose
    // checkpoint records the training views it was given.
    if a.run.resume && !a.run.force && split_path.exists() {
        let text = std::fs::read_to_string(&split_path)
            .with_context(|| format!("cannot read {}", split_path.display()))?;
        let saved: Split = serde_json::from_str(&text)
            .with_context(|| format!("cannot read {}", split_path.display()))?;
        if saved != want {
            bail!(
                "--config {} --test-every {} differ from the run's configuration {} and \
                 --test-every {} ({}): a resumed run keeps its views; start again with --force",
                want.configuration,
                want.test_every,
                saved.configuration,
                saved.test_every,
                split_path.display()
            );
        }
    }
    let one = ds.with_only(train);
    let init = match &a.run.init_ply {
        None => None,
        Some(p) => {
            use screwsplat_model::splats::{ImportOptions, Parts, import_ply};
            let sh = ((a.sh_degree + 1) * (a.sh_degree + 1)) as usize;
            let opts = ImportOptions {
                n_parts: 1,
                sh_coeffs: Some(sh),
                ..Default::default()
            };
            Some(
                import_ply(p, &Parts::Uniform, &opts)
                    .with_context(|| format!("cannot start from {}", p.display()))?,
            )
        }
    };
    let mut rep = crate::fit_dataset(
        &one,
        &a.dataset,
        &a.run.out,
        train_config(a),
        a.run.resume,
        a.run.force,
        quiet,
        init,
        given,
    )?;
    let json = serde_json::to_vec_pretty(&want)?;
    screwsplat_files::write_atomic(&split_path, &json)
        .with_context(|| format!("cannot write {}", split_path.display()))?;
    let paths = RunPaths::new(&a.run.out);
    let (model, _) = screwsplat_model::load_model(&paths.model)
        .with_context(|| format!("cannot read {}", paths.model.display()))?;
    let test: Vec<&screwsplat_data::Frame> = held.iter().map(|&i| &c.frames[i]).collect();
    let (psnr, ssim) = if test.is_empty() {
        (None, None)
    } else {
        let (p, s) = held_out(&model, &test)?;
        (Some(p), Some(s))
    };
    let measured = Measured {
        configuration: c.name.clone(),
        train_views: one.configurations[0].frames.len(),
        test_views: test.len(),
        test_every: a.test_every,
        test_psnr_db: psnr,
        test_ssim: ssim,
        seconds_per_step: rep.seconds / rep.iterations.max(1) as f64,
    };
    write_report(&paths, &mut rep, &measured)?;
    let ply = a.run.out.join(PLY_FILE);
    let n = screwsplat_export::write_model_ply(&ply, &model, &[], Selection::Whole, None)
        .with_context(|| format!("cannot write {}", ply.display()))?;
    println!(
        "{}: {} training views, {} Gaussians, {:.3} s/step",
        c.name, measured.train_views, n, measured.seconds_per_step
    );
    match (psnr, ssim) {
        (Some(p), Some(s)) => println!(
            "held-out views ({}): PSNR {p:.2} dB, SSIM {s:.4}",
            measured.test_views
        ),
        _ => println!("no held-out views (--test-every 0)"),
    }
    println!("wrote {}", ply.display());
    Ok(())
}

/// `--iterations 0`: the held-out PSNR and SSIM of the --init-ply
/// Gaussians as they are.
fn measure_only(a: &SplatArgs, c: &Configuration, held: &[usize]) -> Result<()> {
    let Some(p) = &a.run.init_ply else {
        bail!("--iterations 0 trains nothing: give --init-ply FILE to measure that PLY");
    };
    if held.is_empty() {
        bail!("--iterations 0 measures the held-out views, and --test-every 0 holds out none");
    }
    use screwsplat_model::splats::{ImportOptions, Parts, import_ply};
    let opts = ImportOptions {
        n_parts: 1,
        ..Default::default()
    };
    let gaussians = import_ply(p, &Parts::Uniform, &opts)
        .with_context(|| format!("cannot read {}", p.display()))?;
    let sh_degree = ((gaussians.sh_coeffs as f64).sqrt().round() as u32).saturating_sub(1);
    let mut model = screwsplat_model::Model::init(0, 0.5, 0, 0, 1, gaussians.sh_coeffs, 0);
    model.gaussians = gaussians;
    model.sh_degree = sh_degree;
    let test: Vec<&screwsplat_data::Frame> = held.iter().map(|&i| &c.frames[i]).collect();
    let (psnr, ssim) = held_out(&model, &test)?;
    println!(
        "{}: held-out views ({}) of {}: PSNR {psnr:.2} dB, SSIM {ssim:.4}",
        p.display(),
        test.len(),
        c.name
    );
    Ok(())
}

/// Adds `measured` to the run's report.json as `extra.static`.
fn write_report(paths: &RunPaths, rep: &mut RunReport, measured: &Measured) -> Result<()> {
    if let Some(m) = rep.extra.as_object_mut() {
        m.insert("static".into(), serde_json::to_value(measured)?);
    }
    let json = serde_json::to_vec_pretty(rep)?;
    screwsplat_files::write_atomic(&paths.report, &json)
        .with_context(|| format!("cannot write {}", paths.report.display()))?;
    Ok(())
}
