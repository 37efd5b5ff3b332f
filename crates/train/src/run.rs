//! A whole fit as a command runs it: run folder, resume, checkpoints, logs,
//! curves, the final model and `report.json`.

use crate::checkpoint::{CheckpointMeta, load_checkpoint, remove_optimizer_files, save_checkpoint};
pub use crate::checkpoint::{StartChoice, dataset_fingerprint};
use crate::config::TrainConfig;
use crate::fit::{StepInfo, TrainError, Trainer, phase};
use crate::log::{TrainLog, plot_curves, read_log};
use crate::profile::{Profile, Stage};
use crate::propose::{Proposals, for_start, propose, seed_model};
use crate::report::peak_memory_mib;
use screwsplat_data::Dataset;
use screwsplat_model::save_model;
use screwsplat_render::{CpuBackend, RasterBackend};
use screwsplat_run::{REPORT_FORMAT, RunPaths, RunReport, joints};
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
    /// point cloud or a previous model); ignored where a checkpoint is
    /// resumed (a resume of a run killed before its first checkpoint starts
    /// from them). Their part
    /// count must be the model's (screws + 1).
    pub init: Option<screwsplat_model::PartGaussians>,
    /// Fields of `config` the user set explicitly (their serde names, as
    /// `beta` for `--beta`). A resume refuses any of them that differs from
    /// the run's own configuration, rather than silently ignoring it.
    pub given: Vec<String>,
}

/// Refuses a resume whose explicitly given settings differ from the run's.
fn check_given(
    saved: &TrainConfig,
    given: &TrainConfig,
    names: &[String],
) -> Result<(), TrainError> {
    let (a, b) = (
        serde_json::to_value(saved).map_err(|e| TrainError::Io(e.to_string()))?,
        serde_json::to_value(given).map_err(|e| TrainError::Io(e.to_string()))?,
    );
    for name in names {
        if a.get(name) != b.get(name) {
            return Err(TrainError::Io(format!(
                "--{} {} differs from the run's {} (config.json): a resumed run keeps its \
                 configuration; start again with --force to change it",
                name.replace('_', "-"),
                b.get(name).unwrap_or(&serde_json::Value::Null),
                a.get(name).unwrap_or(&serde_json::Value::Null)
            )));
        }
    }
    Ok(())
}

/// Writes `bytes` to `path` atomically and durably
/// ([`screwsplat_files::write_atomic`]).
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), TrainError> {
    screwsplat_files::write_atomic(path, bytes).map_err(|e| TrainError::Io(e.to_string()))
}

type PhaseTime = Profile;

/// Where the steps of one trainer fall in the whole fit, for progress.
struct FitProgress<'p> {
    report: &'p mut dyn FnMut(&StepInfo),
    /// Steps of the whole fit done before this trainer's first step.
    offset: u64,
    /// Steps of the whole fit.
    total: u64,
    start: Option<(u64, u64)>,
}

/// Trains `t` up to step `end`, appending to `log` and checkpointing into
/// `dir` on the way; returns the seconds spent so far.
#[allow(clippy::too_many_arguments)]
fn train_to(
    t: &mut Trainer<'_>,
    dir: &Path,
    log: &mut TrainLog,
    end: u64,
    seconds_before: f64,
    meta: &mut CheckpointMeta,
    phase_time: &mut PhaseTime,
    progress: &mut FitProgress<'_>,
) -> Result<f64, TrainError> {
    let p = RunPaths::new(dir);
    let window = t.schedule.select_window();
    let compares = t.config.starts > 1 && meta.starts.is_none();
    let started = Instant::now();
    let mut window_start = Instant::now();
    let mut window_steps = 0u64;
    while t.step < end {
        let ph = phase(&t.schedule, t.step).to_string();
        let t0 = Instant::now();
        let (loss, psnr) = t.step_once()?;
        let mut stages = t.step_times;
        let t1 = Instant::now();
        window_steps += 1;
        if compares && window.contains(&t.step) {
            meta.window.0 += loss as f64;
            meta.window.1 += 1;
        }
        (progress.report)(&StepInfo {
            step: t.step,
            total: t.schedule.iterations,
            fit_done: progress.offset + t.step,
            fit_total: progress.total,
            start: progress.start,
            proposing: None,
            loss,
            psnr,
            gaussians: t.model.gaussians.len(),
            confident: t.confident(),
        });
        if t.step.is_multiple_of(t.config.log_every.max(1)) || t.step == end {
            let sps = window_steps as f32 / window_start.elapsed().as_secs_f32().max(1e-6);
            let mut rec = t.take_record(&started, sps);
            rec.seconds += seconds_before;
            log.append(&rec).map_err(|e| TrainError::io(&p.log, e))?;
            window_start = Instant::now();
            window_steps = 0;
        }
        if t.step.is_multiple_of(t.config.checkpoint_every.max(1)) && t.step < end {
            save_checkpoint(
                t,
                dir,
                seconds_before + started.elapsed().as_secs_f64(),
                meta,
            )?;
        }
        stages.add(Stage::LogCheckpoint, t1.elapsed());
        phase_time
            .entry(ph)
            .or_default()
            .record(&stages, t0.elapsed().as_secs_f64());
    }
    Ok(seconds_before + started.elapsed().as_secs_f64())
}

/// How the stage of independent starts ended.
enum StartsOutcome<'a> {
    /// Every start reached the comparison step; the chosen one, loaded.
    Chosen {
        trainer: Box<Trainer<'a>>,
        choice: StartChoice,
        /// Seconds of every start together.
        seconds: f64,
    },
    /// `stop_after` came first; the report of the start it stopped.
    Stopped(Box<RunReport>),
}

/// Trains each start up to the comparison step (resuming the ones a
/// checkpoint holds) and loads the one with the lowest training objective
/// over the comparison window. A start that found a far motion lowers the
/// loss on every view that shows the part moved, so every start that went
/// on to recover the joint had a lower mean than every one that did not
/// (BENCHMARKS.md); a single render of a few fold views at one step ranked
/// a failing start first on the built-in fridge-wide.
fn run_starts<'a>(
    dataset: &'a Dataset,
    config: &TrainConfig,
    opts: &FitOptions,
    proposals: &Proposals,
    phase_time: &mut PhaseTime,
    report_progress: &mut dyn FnMut(&StepInfo),
) -> Result<StartsOutcome<'a>, TrainError> {
    let s = config.resolved();
    let n = config.starts;
    let fit_total = config.fit_steps();
    let window = s.select_window();
    let (mut losses, mut seeds) = (Vec::new(), Vec::new());
    let mut seconds_all = 0.0;
    let end = s.select_at.min(opts.stop_after.unwrap_or(u64::MAX));
    for i in 0..n {
        let dir = RunPaths::new(&opts.run_dir).start(i);
        std::fs::create_dir_all(&dir).map_err(|e| TrainError::io(&dir, e))?;
        let p = RunPaths::new(&dir);
        let mut t = Trainer::for_start(dataset, config.clone(), i)?;
        let mut seconds = 0.0;
        let mut meta = CheckpointMeta {
            start: i,
            ..Default::default()
        };
        if p.checkpoint.exists() {
            (seconds, meta) = load_checkpoint(&mut t, &dir)?;
            if meta.start != i {
                return Err(TrainError::io(
                    &p.checkpoint,
                    format!("the checkpoint is start {}, not {i}", meta.start),
                ));
            }
            TrainLog::truncate_after(&p.log, t.step).map_err(|e| TrainError::io(&p.log, e))?;
        } else {
            // No checkpoint to continue: a resume starts this start as a
            // new one would, from the given Gaussians too.
            if let Some(g) = &opts.init {
                t.replace_gaussians(g.clone())?;
            }
            seed_model(&mut t.model, &for_start(&proposals.items, i));
            if p.log.exists() {
                std::fs::remove_file(&p.log).map_err(|e| TrainError::io(&p.log, e))?;
            }
        }
        let loss = match meta.select_loss {
            Some(l) => l,
            None => {
                let mut log = TrainLog::open(&p.log).map_err(|e| TrainError::io(&p.log, e))?;
                let mut progress = FitProgress {
                    report: report_progress,
                    offset: i * s.select_at,
                    total: fit_total,
                    start: Some((i, n)),
                };
                seconds = train_to(
                    &mut t,
                    &dir,
                    &mut log,
                    end,
                    seconds,
                    &mut meta,
                    phase_time,
                    &mut progress,
                )?;
                if t.step < s.select_at {
                    save_checkpoint(&t, &dir, seconds, &meta)?;
                    let rep = report(&t, opts, seconds, phase_time, None, f64::NAN, None);
                    return Ok(StartsOutcome::Stopped(Box::new(rep)));
                }
                let expected = window.clone().count() as u64;
                if meta.window.1 != expected {
                    return Err(TrainError::io(
                        &p.checkpoint,
                        format!(
                            "start {i} holds the training loss of {} of the steps {}..={} \
                             it is compared on (a checkpoint of an older version?); \
                             start the fit again with --force",
                            meta.window.1,
                            window.start(),
                            window.end()
                        ),
                    ));
                }
                let l = meta.window.0 / expected as f64;
                meta.select_loss = Some(l);
                save_checkpoint(&t, &dir, seconds, &meta)?;
                l
            }
        };
        losses.push(loss);
        seeds.push(t.seed);
        seconds_all += seconds;
    }
    // A start whose loss is not a number never wins.
    let key = |l: f64| if l.is_nan() { f64::INFINITY } else { l };
    let chosen = (0..losses.len())
        .min_by(|&a, &b| key(losses[a]).total_cmp(&key(losses[b])).then(a.cmp(&b)))
        .unwrap_or(0) as u64;
    let dir = RunPaths::new(&opts.run_dir).start(chosen);
    let mut t = Trainer::for_start(dataset, config.clone(), chosen)?;
    load_checkpoint(&mut t, &dir)?;
    Ok(StartsOutcome::Chosen {
        trainer: Box::new(t),
        choice: StartChoice {
            select_at: s.select_at,
            seeds,
            losses,
            chosen,
        },
        seconds: seconds_all,
    })
}

/// Fits `dataset` and writes the run folder; returns the report.
pub fn fit(
    dataset: &Dataset,
    opts: &FitOptions,
    progress: &mut dyn FnMut(&StepInfo),
) -> Result<RunReport, TrainError> {
    let dir = &opts.run_dir;
    let p = RunPaths::new(dir);
    let starts_dir = p.starts.clone();
    if opts.resume && opts.force {
        return Err(TrainError::Io(
            "--resume continues a run and --force starts it over: give one of them".into(),
        ));
    }
    std::fs::create_dir_all(dir).map_err(|e| TrainError::io(dir, e))?;
    // Held until the fit returns: a second fit into the folder is refused.
    let _lock = lock_run(&p)?;
    // With the folder locked, any temporary file in it is a killed
    // writer's.
    for d in [dir.as_path(), starts_dir.as_path()] {
        if d.is_dir() {
            screwsplat_files::remove_stale_temporaries(d).map_err(|e| TrainError::io(d, e))?;
        }
    }
    let mut config = opts.config.clone();
    if opts.resume {
        let text = std::fs::read_to_string(&p.config).map_err(|e| TrainError::io(&p.config, e))?;
        config = serde_json::from_str(&text).map_err(|e| TrainError::io(&p.config, e))?;
        check_given(&config, &opts.config, &opts.given)?;
        if let Some(rep) = finished(&p)? {
            return Ok(rep);
        }
    } else if !opts.force
        && let Some(f) = [
            &p.checkpoint,
            &starts_dir,
            &p.config,
            &p.log,
            &p.report,
            &p.model,
            &p.proposals,
        ]
        .into_iter()
        .find(|f| f.exists())
    {
        return Err(TrainError::Io(format!(
            "{} already holds a run ({} exists; use --resume to continue it or --force to \
             start over)",
            dir.display(),
            f.display()
        )));
    }
    if config.spawn.is_some() {
        // The ablation's single screw is fixed: there is nothing to discover.
        config.starts = 1;
    }
    config.check().map_err(|e| TrainError::io(&p.config, e))?;
    let n_starts = config.starts;
    let schedule = config.resolved();
    let fit_total = config.fit_steps();
    let mut phase_time = PhaseTime::new();
    let mut seconds_before = 0.0;
    let mut resumed_at = None;
    let mut meta = CheckpointMeta::default();
    let mut t = Trainer::new(dataset, config.clone())?;
    if opts.resume && p.checkpoint.exists() {
        (seconds_before, meta) = load_checkpoint(&mut t, dir)?;
        resumed_at = Some(t.step);
        TrainLog::truncate_after(&p.log, t.step).map_err(|e| TrainError::io(&p.log, e))?;
    } else {
        let json = serde_json::to_vec_pretty(&config).map_err(|e| TrainError::io(&p.config, e))?;
        write_atomic(&p.config, &json)?;
        if p.log.exists() {
            std::fs::remove_file(&p.log).map_err(|e| TrainError::io(&p.log, e))?;
        }
        if !opts.resume && starts_dir.exists() {
            std::fs::remove_dir_all(&starts_dir).map_err(|e| TrainError::io(&starts_dir, e))?;
        }
        if !opts.resume && p.proposals.exists() {
            std::fs::remove_file(&p.proposals).map_err(|e| TrainError::io(&p.proposals, e))?;
        }
        let proposals = proposals_for(dataset, &config, &p, progress)?;
        if n_starts > 1 {
            match run_starts(
                dataset,
                &config,
                opts,
                &proposals,
                &mut phase_time,
                progress,
            )? {
                StartsOutcome::Stopped(rep) => return Ok(*rep),
                StartsOutcome::Chosen {
                    trainer,
                    choice,
                    seconds,
                } => {
                    t = *trainer;
                    let won = RunPaths::new(&p.start(choice.chosen));
                    let bytes = std::fs::read(&won.log).map_err(|e| TrainError::io(&won.log, e))?;
                    write_atomic(&p.log, &bytes)?;
                    meta = CheckpointMeta {
                        start: choice.chosen,
                        starts: Some(choice),
                        select_loss: None,
                        window: (0.0, 0),
                    };
                    seconds_before = seconds;
                    save_checkpoint(&t, dir, seconds_before, &meta)?;
                    // The run's own checkpoint now holds the chosen start;
                    // the starts keep their logs.
                    for i in 0..n_starts {
                        let sp = RunPaths::new(&p.start(i));
                        if sp.checkpoint.exists() {
                            std::fs::remove_file(&sp.checkpoint)
                                .map_err(|e| TrainError::io(&sp.checkpoint, e))?;
                        }
                        remove_optimizer_files(&p.start(i), None)?;
                    }
                }
            }
        } else {
            init_gaussians(&mut t, opts)?;
            seed_model(&mut t.model, &for_start(&proposals.items, 0));
        }
    }
    let mut log = TrainLog::open(&p.log).map_err(|e| TrainError::io(&p.log, e))?;
    let total = t.schedule.iterations;
    let end = opts.stop_after.map_or(total, |s| s.min(total));
    let mut fp = FitProgress {
        report: progress,
        offset: (n_starts - 1) * schedule.select_at,
        total: fit_total,
        start: None,
    };
    let seconds = train_to(
        &mut t,
        dir,
        &mut log,
        end,
        seconds_before,
        &mut meta,
        &mut phase_time,
        &mut fp,
    )?;
    save_checkpoint(&t, dir, seconds, &meta)?;
    let choice = meta.starts.as_ref();
    if t.step < total {
        // Stopped early on request: the checkpoint is the result.
        return Ok(report(
            &t,
            opts,
            seconds,
            &phase_time,
            resumed_at,
            f64::NAN,
            choice,
        ));
    }
    let extra = serde_json::json!({
        "configurations": dataset.configurations.iter().map(|c| c.name.clone()).collect::<Vec<_>>(),
        "step": t.step,
    });
    save_model(&p.model, &t.model, &extra).map_err(|e| TrainError::io(&p.model, e))?;
    let (train_psnr, blank_psnr) = training_psnr(&t)?;
    let mut rep = report(
        &t,
        opts,
        seconds,
        &phase_time,
        resumed_at,
        train_psnr,
        choice,
    );
    let coverage = crate::fold::FoldViews::new(t.dataset, t.config.fold_views)
        .part_coverage(&t.model, &t.raster, &t.replicate_options())
        .map_err(|e| TrainError::Render {
            step: t.step,
            message: e.to_string(),
        })?;
    crate::report::mark_evidence(&mut rep.joints, &t.folds.kept_costs, &coverage);
    rep.set_capture(t.dataset.capture);
    if p.proposals.exists() {
        let text =
            std::fs::read_to_string(&p.proposals).map_err(|e| TrainError::io(&p.proposals, e))?;
        let v: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| TrainError::io(&p.proposals, e))?;
        if let Some(m) = rep.extra.as_object_mut() {
            m.insert("proposals".into(), v);
        }
    }
    let json = serde_json::to_vec_pretty(&rep).map_err(|e| TrainError::io(&p.report, e))?;
    write_atomic(&p.report, &json)?;
    if let Ok(records) = read_log(&p.log) {
        let img = plot_curves(&records);
        let mut png = Vec::new();
        img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
            .map_err(|e| TrainError::io(&p.curves, e))?;
        write_atomic(&p.curves, &png)?;
    }
    check_not_empty(&t.model, train_psnr, blank_psnr)?;
    Ok(rep)
}

/// Refuses a fit whose model shows nothing: no Gaussian above the alpha
/// cut, or training images matched no better than by the white background
/// alone. The files are written, for a look at what went wrong.
fn check_not_empty(
    model: &screwsplat_model::Model,
    psnr: f64,
    blank: f64,
) -> Result<(), TrainError> {
    let g = &model.gaussians;
    let visible = (0..g.len())
        .filter(|&i| g.opacity(i) >= screwsplat_render::ALPHA_MIN)
        .count();
    if visible == 0 {
        return Err(TrainError::Empty(format!(
            "the fit ended with no visible Gaussian ({} in all): the schedule is too short or \
             the images show nothing to fit",
            g.len()
        )));
    }
    // Written so that a NaN PSNR counts as showing nothing.
    let better = psnr > blank;
    if !better {
        return Err(TrainError::Empty(format!(
            "the fit matches the training images no better than a blank white picture \
             (PSNR {psnr:.2} dB against {blank:.2} dB): the schedule is too short or the \
             images show nothing to fit"
        )));
    }
    Ok(())
}

/// The report of a finished run in `p`, which a resume leaves as it is.
fn finished(p: &RunPaths) -> Result<Option<RunReport>, TrainError> {
    if !done(p) {
        return Ok(None);
    }
    screwsplat_run::read_report(&p.report)
        .map(Some)
        .map_err(|e| TrainError::Io(e.to_string()))
}

/// Whether [`fit`] found the run finished, so a resume did nothing.
pub fn is_finished(run_dir: &Path) -> bool {
    done(&RunPaths::new(run_dir))
}

/// A fit writes the report last, and only once it ran to its end.
fn done(p: &RunPaths) -> bool {
    p.report.exists() && p.model.exists()
}

/// Locks the run folder for this process: an advisory lock on its lock
/// file, released when the returned file is dropped (or the process
/// ends, however it ends). The file holds the holder's process id, so a
/// refused fit can say which process has the folder.
fn lock_run(p: &RunPaths) -> Result<std::fs::File, TrainError> {
    use std::io::{Read, Seek, Write};
    let mut f = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&p.lock)
        .map_err(|e| TrainError::io(&p.lock, e))?;
    match f.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            let mut holder = String::new();
            let _ = f.read_to_string(&mut holder);
            let holder = holder.trim();
            let who = if holder.is_empty() {
                "another process".to_string()
            } else {
                format!("process {holder}")
            };
            return Err(TrainError::Io(format!(
                "{} is in use by another fit ({who} holds {}); wait for it to end or choose \
                 another --out",
                p.lock.parent().unwrap_or(&p.lock).display(),
                p.lock.display()
            )));
        }
        Err(std::fs::TryLockError::Error(e)) => return Err(TrainError::io(&p.lock, e)),
    }
    f.set_len(0).map_err(|e| TrainError::io(&p.lock, e))?;
    f.rewind().map_err(|e| TrainError::io(&p.lock, e))?;
    writeln!(f, "{}", std::process::id()).map_err(|e| TrainError::io(&p.lock, e))?;
    Ok(f)
}

/// The screws proposed for the run: read from the run folder when an
/// earlier, killed fit of it made them, made and written otherwise; none
/// when `--propose-screws false`.
fn proposals_for(
    dataset: &Dataset,
    config: &TrainConfig,
    p: &RunPaths,
    progress: &mut dyn FnMut(&StepInfo),
) -> Result<Proposals, TrainError> {
    if !config.propose_screws || config.spawn.is_some() {
        return Ok(Proposals::default());
    }
    if p.proposals.exists() {
        let text =
            std::fs::read_to_string(&p.proposals).map_err(|e| TrainError::io(&p.proposals, e))?;
        let got: Proposals =
            serde_json::from_str(&text).map_err(|e| TrainError::io(&p.proposals, e))?;
        let k = dataset.configurations.len();
        for (i, q) in got.items.iter().enumerate() {
            let problem = if q.values.len() != k {
                Some(format!("{} values for {k} configurations", q.values.len()))
            } else if !q
                .axis
                .iter()
                .chain(&q.point)
                .chain(&q.values)
                .all(|v| v.is_finite())
            {
                Some("a value that is not a finite number".to_string())
            } else if glam::DVec3::from_array(q.axis).length() < 1e-9 {
                Some("a zero axis".to_string())
            } else {
                None
            };
            if let Some(problem) = problem {
                return Err(TrainError::io(
                    &p.proposals,
                    format!("proposal {i} has {problem}"),
                ));
            }
        }
        return Ok(got);
    }
    let made = propose(dataset, config, progress)?;
    let json = serde_json::to_vec_pretty(&made).map_err(|e| TrainError::io(&p.proposals, e))?;
    write_atomic(&p.proposals, &json)?;
    Ok(made)
}

/// A fresh single start begins from the given Gaussians, if any.
fn init_gaussians(t: &mut Trainer<'_>, opts: &FitOptions) -> Result<(), TrainError> {
    // Called only where no checkpoint was loaded, resume or not.
    if let Some(g) = &opts.init {
        t.replace_gaussians(g.clone())?;
    }
    Ok(())
}

/// Mean PSNR of the model over every training image, and of a blank white
/// picture (the background alone) for comparison.
fn training_psnr(t: &Trainer<'_>) -> Result<(f64, f64), TrainError> {
    let backend = CpuBackend;
    let opts = t.replicate_options();
    let (mut sum, mut blank) = (0.0, 0.0);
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
            let target = f.rgb_over_white();
            let psnr = |rgb: &[f32]| {
                screwsplat_render::psnr(rgb, &target).map_err(|e| TrainError::Render {
                    step: t.step,
                    message: e.to_string(),
                })
            };
            sum += psnr(&out.images.rgb)?;
            blank += psnr(&vec![1.0; target.len()])?;
            n += 1;
        }
    }
    let n = n.max(1) as f64;
    Ok((sum / n, blank / n))
}

fn report(
    t: &Trainer<'_>,
    opts: &FitOptions,
    seconds: f64,
    phase_time: &PhaseTime,
    resumed_at: Option<u64>,
    train_psnr: f64,
    starts: Option<&StartChoice>,
) -> RunReport {
    let base = (0..t.model.gaussians.len())
        .filter(|&i| t.model.dominant_part(i) == 0)
        .count();
    let log = read_log(&RunPaths::new(&opts.run_dir).log).unwrap_or_default();
    let mut recovered = joints(&t.model, t.config.min_confidence);
    crate::report::mark_evidence(&mut recovered, &t.folds.kept_costs, &[]);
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
            .map(|(k, p)| (k.clone(), p.steps_per_second()))
            .collect(),
        threads: rayon::current_num_threads(),
        dataset: opts.dataset_path.clone(),
        extra: serde_json::json!({
            "config": t.config,
            "schedule": t.schedule,
            "resumed_at": resumed_at,
            "folds": t.folds,
            "splits": t.splits,
            "retyped": t.retyped,
            "audited": t.audited,
            "pruned_invisible": t.pruned_invisible,
            "starts": starts,
            "profile": crate::profile::to_json(phase_time),
        }),
        capture: None,
        capture_joints: Vec::new(),
    }
}
