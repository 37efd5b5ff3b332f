//! A whole fit as a command runs it: run folder, resume, checkpoints, logs,
//! curves, the final model and `report.json`.

use crate::adam::ModelOptimizer;
use crate::config::TrainConfig;
use crate::densify::DensifyStats;
use crate::fit::{StepInfo, TrainError, Trainer, phase, run_paths};
use crate::log::{TrainLog, plot_curves, read_log};
use crate::report::{REPORT_FORMAT, RunReport, joints, peak_memory_mib};
use screwsplat_data::Dataset;
use screwsplat_model::{load_model, save_model};
use screwsplat_render::{CpuBackend, RasterBackend};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// How to run a fit.
#[derive(Debug, Clone)]
pub struct FitOptions {
    /// The configuration (ignored on resume: the run's saved one is used).
    pub config: TrainConfig,
    /// The run folder.
    pub run_dir: PathBuf,
    /// Continue from the run's last checkpoint.
    pub resume: bool,
    /// Start over even if the run folder holds a run.
    pub force: bool,
    /// Where the dataset came from, for the report.
    pub dataset_path: String,
    /// Stop after this many steps in total (for tests of resuming).
    pub stop_after: Option<u64>,
    /// Start from these Gaussians instead of the random initialisation (a
    /// point cloud or a previous model); ignored on resume. Their part
    /// count must be the model's (screws + 1).
    pub init: Option<screwsplat_model::PartGaussians>,
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> TrainError {
    TrainError::Io(format!("{}: {e}", path.display()))
}

/// Writes `bytes` to `path` atomically (temporary file, then rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), TrainError> {
    let tmp = path.with_extension(format!("tmp-{}", std::process::id()));
    std::fs::write(&tmp, bytes).map_err(|e| io_err(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| io_err(path, e))
}

fn save_checkpoint(t: &Trainer<'_>, dir: &Path, seconds: f64) -> Result<(), TrainError> {
    let p = run_paths(dir);
    crate::adam::save_state(&p.optimizer, &t.optimizer, &t.stats)
        .map_err(|e| io_err(&p.optimizer, e))?;
    let extra = serde_json::json!({
        "step": t.step,
        "seconds": seconds,
        "folds": t.folds,
        "splits": t.splits,
        "pruned_invisible": t.pruned_invisible,
    });
    // The model is written last: a checkpoint counts once its model exists
    // and names the step the optimiser file was saved at.
    save_model(&p.checkpoint, &t.model, &extra).map_err(|e| io_err(&p.checkpoint, e))
}

/// Fits `dataset` and writes the run folder; returns the report.
pub fn fit(
    dataset: &Dataset,
    opts: &FitOptions,
    progress: &mut dyn FnMut(&StepInfo),
) -> Result<RunReport, TrainError> {
    let dir = &opts.run_dir;
    let p = run_paths(dir);
    std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
    let mut config = opts.config.clone();
    let mut seconds_before = 0.0;
    let mut resumed_at = None;
    if opts.resume {
        let text = std::fs::read_to_string(&p.config).map_err(|e| io_err(&p.config, e))?;
        config = serde_json::from_str(&text).map_err(|e| io_err(&p.config, e))?;
        config.check().map_err(|e| io_err(&p.config, e))?;
    } else if p.checkpoint.exists() && !opts.force {
        return Err(TrainError::Io(format!(
            "{} already holds a run (use --resume to continue it or --force to start over)",
            dir.display()
        )));
    }
    let mut t = Trainer::new(dataset, config.clone())?;
    if let (Some(g), false) = (&opts.init, opts.resume) {
        t.replace_gaussians(g.clone())?;
    }
    if opts.resume && p.checkpoint.exists() {
        let (model, extra) = load_model(&p.checkpoint).map_err(|e| io_err(&p.checkpoint, e))?;
        let (opt, stats): (ModelOptimizer, DensifyStats) =
            crate::adam::load_state(&p.optimizer).map_err(|e| io_err(&p.optimizer, e))?;
        if model.n_configs() != dataset.configurations.len() {
            return Err(TrainError::Dataset(format!(
                "the checkpoint has {} configurations but the dataset has {}",
                model.n_configs(),
                dataset.configurations.len()
            )));
        }
        t.model = model;
        t.optimizer = opt;
        t.stats = stats;
        t.step = extra["step"].as_u64().unwrap_or(0);
        seconds_before = extra["seconds"].as_f64().unwrap_or(0.0);
        t.folds = serde_json::from_value(extra["folds"].clone()).unwrap_or_default();
        t.splits = serde_json::from_value(extra["splits"].clone()).unwrap_or_default();
        t.pruned_invisible = extra["pruned_invisible"].as_u64().unwrap_or(0) as usize;
        resumed_at = Some(t.step);
        TrainLog::truncate_after(&p.log, t.step).map_err(|e| io_err(&p.log, e))?;
    } else {
        let json = serde_json::to_vec_pretty(&config).map_err(|e| io_err(&p.config, e))?;
        write_atomic(&p.config, &json)?;
        if p.log.exists() {
            std::fs::remove_file(&p.log).map_err(|e| io_err(&p.log, e))?;
        }
    }
    let mut log = TrainLog::open(&p.log).map_err(|e| io_err(&p.log, e))?;
    let started = Instant::now();
    let total = t.schedule.iterations;
    let end = opts.stop_after.map_or(total, |s| s.min(total));
    let mut phase_time: BTreeMap<String, (f64, u64)> = BTreeMap::new();
    let mut window_start = Instant::now();
    let mut window_steps = 0u64;
    while t.step < end {
        let ph = phase(&t.schedule, t.step).to_string();
        let t0 = Instant::now();
        let (loss, psnr) = t.step_once()?;
        let e = phase_time.entry(ph).or_default();
        e.0 += t0.elapsed().as_secs_f64();
        e.1 += 1;
        window_steps += 1;
        progress(&StepInfo {
            step: t.step,
            total,
            loss,
            psnr,
            gaussians: t.model.gaussians.len(),
            confident: t.confident(),
        });
        if t.step % config.log_every.max(1) == 0 || t.step == end {
            let sps = window_steps as f32 / window_start.elapsed().as_secs_f32().max(1e-6);
            let mut rec = t.take_record(&started, sps);
            rec.seconds += seconds_before;
            log.append(&rec).map_err(|e| io_err(&p.log, e))?;
            window_start = Instant::now();
            window_steps = 0;
        }
        if t.step % config.checkpoint_every.max(1) == 0 && t.step < end {
            save_checkpoint(&t, dir, seconds_before + started.elapsed().as_secs_f64())?;
        }
    }
    let seconds = seconds_before + started.elapsed().as_secs_f64();
    save_checkpoint(&t, dir, seconds)?;
    if t.step < total {
        // Stopped early on request: the checkpoint is the result.
        return Ok(report(&t, opts, seconds, &phase_time, resumed_at, f64::NAN));
    }
    let extra = serde_json::json!({
        "configurations": dataset.configurations.iter().map(|c| c.name.clone()).collect::<Vec<_>>(),
        "step": t.step,
    });
    save_model(&p.model, &t.model, &extra).map_err(|e| io_err(&p.model, e))?;
    let train_psnr = training_psnr(&t)?;
    let rep = report(&t, opts, seconds, &phase_time, resumed_at, train_psnr);
    let json = serde_json::to_vec_pretty(&rep).map_err(|e| io_err(&p.report, e))?;
    write_atomic(&p.report, &json)?;
    if let Ok(records) = read_log(&p.log) {
        let img = plot_curves(&records);
        let mut png = Vec::new();
        img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
            .map_err(|e| io_err(&p.curves, e))?;
        write_atomic(&p.curves, &png)?;
    }
    Ok(rep)
}

/// Mean PSNR of the model over every training image.
fn training_psnr(t: &Trainer<'_>) -> Result<f64, TrainError> {
    let backend = CpuBackend;
    let opts = screwsplat_model::ReplicateOptions {
        active_gamma: t.config.min_confidence,
        min_alpha: t.raster.alpha_min,
        sh_degree: t.model.sh_degree,
    };
    let mut sum = 0.0;
    let mut n = 0usize;
    for (ci, c) in t.dataset.configurations.iter().enumerate() {
        let m = &t.model;
        let (gs, _, _) = screwsplat_model::replicate(&m.gaussians, &m.screws, &m.angles, ci, &opts);
        for f in &c.frames {
            let out =
                backend
                    .forward(&gs, &f.camera, &t.raster)
                    .map_err(|e| TrainError::Render {
                        step: t.step,
                        message: e.to_string(),
                    })?;
            let target = crate::fit::target_rgb(&f.image);
            sum += crate::fit::psnr_db(&out.images.rgb, &target);
            n += 1;
        }
    }
    Ok(sum / n.max(1) as f64)
}

fn report(
    t: &Trainer<'_>,
    opts: &FitOptions,
    seconds: f64,
    phase_time: &BTreeMap<String, (f64, u64)>,
    resumed_at: Option<u64>,
    train_psnr: f64,
) -> RunReport {
    let base = (0..t.model.gaussians.len())
        .filter(|&i| t.model.dominant_part(i) == 0)
        .count();
    let log = read_log(&run_paths(&opts.run_dir).log).unwrap_or_default();
    let mut recovered = joints(&t.model, t.config.min_confidence);
    crate::report::mark_evidence(&mut recovered, &t.folds.kept_costs);
    RunReport {
        format: REPORT_FORMAT.into(),
        joints: recovered,
        configurations: t
            .dataset
            .configurations
            .iter()
            .map(|c| c.name.clone())
            .collect(),
        iterations: t.step,
        seconds,
        peak_memory_mib: peak_memory_mib(),
        final_loss: log.last().map(|r| r.loss).unwrap_or(f32::NAN),
        train_psnr,
        gaussians: t.model.gaussians.len(),
        base_gaussians: base,
        steps_per_second: phase_time
            .iter()
            .map(|(k, (s, n))| (k.clone(), *n as f64 / s.max(1e-9)))
            .collect(),
        threads: rayon::current_num_threads(),
        dataset: opts.dataset_path.clone(),
        extra: serde_json::json!({
            "config": t.config,
            "schedule": t.schedule,
            "resumed_at": resumed_at,
            "folds": t.folds,
            "splits": t.splits,
            "pruned_invisible": t.pruned_invisible,
        }),
    }
}
