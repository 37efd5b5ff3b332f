//! The `screwsplat` command line.

#![warn(missing_docs)]

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use screwsplat_data::{Dataset, read_dataset, summary, write_dataset};
use screwsplat_math::JointKind;
use screwsplat_run::{RunPaths, RunReport};
use screwsplat_scene::builtin;
use screwsplat_synth::{
    ConfigMode, ObjectSource, SynthOptions, contact_sheet, load_object, synthesize,
};
use screwsplat_train::{FitOptions, TrainConfig};
use std::path::{Path, PathBuf};

mod args;
mod bench;
mod estimate;
mod eval;
mod export;
mod goal;
mod plan;
mod render;
mod run_files;
mod splat;
mod view;

/// Recover articulated objects (parts, joint types, axes and angles, Gaussian
/// splats) from RGB images of an object in a few joint configurations.
#[derive(Parser)]
#[command(name = "screwsplat", version, about, long_about = None)]
struct Cli {
    /// Worker threads (default: all cores).
    #[arg(long, global = true, value_parser = args::threads)]
    threads: Option<usize>,
    /// No progress bars; only results and errors.
    #[arg(long, short, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the main job on a built-in example: synthesise the laptop at
    /// 160x120, recover its joint with the fast preset, compare with the truth.
    Demo {
        /// Output folder: the dataset goes to OUT/data, the fit to OUT/run.
        #[arg(long, default_value = "screwsplat-demo")]
        out: PathBuf,
        /// Optimisation steps (default: the fast preset's).
        #[arg(long)]
        iterations: Option<u64>,
    },
    /// Render a dataset of an articulated object on the paper's camera rig.
    Synth(SynthArgs),
    /// Print a summary of a dataset (any supported layout).
    Info {
        /// Dataset folder: ours (articulation.json), the official ScrewSplat
        /// layout, PARIS, or a single nerfstudio configuration.
        dataset: PathBuf,
    },
    /// List the built-in objects.
    Objects,
    /// Recover parts and joints from a dataset (ScrewSplat optimisation).
    Fit(FitArgs),
    /// Plain 3D Gaussian splatting of one configuration (no joints), with
    /// the standard 3DGS schedule; writes a 3DGS PLY.
    Splat(splat::SplatArgs),
    /// Plan a Franka Panda trajectory that moves one recovered joint.
    Plan(plan::PlanArgs),
    /// Estimate the joint values of the object seen in new images.
    Estimate(estimate::EstimateArgs),
    /// Render a fitted model: RGB, depth and part segmentation.
    Render(render::RenderArgs),
    /// Measure a fitted model against ground truth (metrics.json).
    Eval(eval::EvalArgs),
    /// Synthesise, fit and evaluate a suite of objects into one table.
    Bench(bench::BenchArgs),
    /// Pick target joint values from a text prompt with CLIP.
    Goal(goal::GoalArgs),
    /// Export a fitted model: URDF with part meshes, or 3DGS PLY.
    Export(export::ExportArgs),
    /// Draw the summary sheet of a run (RUN/summary.png).
    Summary(export::SummaryArgs),
    /// Serve a run to the browser: a slider per joint, orbit and zoom,
    /// parts colouring and the joint table.
    View(view::ViewArgs),
}

/// Fewest points on the object `--init-points` starts from; with fewer,
/// the fit starts from random Gaussians (a sparse model of a plain object
/// holds most of its points on the surroundings).
const MIN_SEED_POINTS: usize = 200;

#[derive(clap::Args)]
struct FitArgs {
    /// Dataset folder (any layout `info` reads) with at least two configurations.
    dataset: PathBuf,
    /// Divide the images' width and height by this factor on reading
    /// (block averages; intrinsics scale with them): photographs are far
    /// larger than a fit needs.
    #[arg(long, default_value_t = 1, value_parser = crate::args::count(1, screwsplat_data::MAX_DOWNSCALE as usize))]
    downscale: usize,
    #[command(flatten)]
    run: RunFolderArgs,
    #[command(flatten)]
    train: TrainConfig,
}

/// The run folder of `fit` and `splat`, and where its Gaussians start.
#[derive(clap::Args)]
pub(crate) struct RunFolderArgs {
    /// Run folder: model, checkpoints, report.json, curves.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Continue the run in --out from its last checkpoint.
    #[arg(long)]
    pub(crate) resume: bool,
    /// Start over even if --out already holds a run.
    #[arg(long)]
    pub(crate) force: bool,
    /// Start from the Gaussians of this 3DGS PLY file (a point cloud or an
    /// exported model) instead of random ones; part probabilities start
    /// uniform, as in the paper.
    #[arg(long)]
    pub(crate) init_ply: Option<PathBuf>,
    /// Start from the points of the dataset's COLMAP model (`points3D`)
    /// that lie on the object (inside its masks in at least half the
    /// views that see them), moved into the scene frame, instead of random
    /// Gaussians, as 3DGS starts from structure from motion (COLMAP
    /// datasets only; with fewer than 200 such points the fit starts from
    /// random Gaussians and says so).
    #[arg(long, conflicts_with = "init_ply")]
    pub(crate) init_points: bool,
}

#[derive(Clone, Copy, ValueEnum)]
enum Mode {
    /// Evenly spaced over the joint limits.
    Sequential,
    /// Stratified random joint values.
    Random,
    /// Sequential for one joint, random for several.
    Auto,
}

#[derive(clap::Args)]
struct SynthArgs {
    /// A built-in object name (see `screwsplat objects`) or a `mobility.urdf` path.
    object: String,
    /// Output dataset folder.
    #[arg(long)]
    out: PathBuf,
    /// Image width (intrinsics scale with it).
    #[arg(long, default_value_t = 640, value_parser = args::side)]
    width: u32,
    /// Image height.
    #[arg(long, default_value_t = 480, value_parser = args::side)]
    height: u32,
    /// Number of training configurations.
    #[arg(long, default_value_t = 5)]
    configs: usize,
    /// How joint values are chosen.
    #[arg(long, value_enum, default_value_t = Mode::Auto)]
    mode: Mode,
    /// Seed for every random choice.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Number of rig cameras (evenly chosen among the paper's 48).
    #[arg(long, value_parser = args::count(1, screwsplat_math::rig::PAPER_RIG_VIEWS))]
    views: Option<usize>,
    /// Supersampling per axis for anti-aliasing (odd, 1 to 15).
    #[arg(long, default_value_t = 3, value_parser = args::odd_supersample)]
    supersample: u32,
    /// Surface samples per part and configuration.
    #[arg(long, default_value_t = 2048)]
    samples: usize,
    /// Uniform scale for URDF objects (default: fit the largest side to --extent).
    #[arg(long)]
    scale: Option<f64>,
    /// Largest side of the object after automatic scaling, in metres.
    #[arg(long, default_value_t = 0.4)]
    extent: f64,
    /// Keep the URDF root at the world origin instead of centring the object.
    #[arg(long)]
    no_center: bool,
    /// Replace the output folder if it exists.
    #[arg(long)]
    force: bool,
}

fn main() {
    use clap::{CommandFactory, FromArgMatches};
    let matches = Cli::command().get_matches();
    let cli = Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    let given = matches
        .subcommand_matches("fit")
        .or_else(|| matches.subcommand_matches("splat"))
        .map(given_train_flags)
        .unwrap_or_default();
    if let Err(e) = run(cli, given) {
        eprintln!("error: {}", error_message(&e));
        std::process::exit(1);
    }
}

/// The error and its causes joined by ": ", leaving out a cause whose text
/// the message already holds (our errors quote the operating system's
/// words, and `{:#}` would repeat them).
fn error_message(e: &anyhow::Error) -> String {
    let mut message = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if message.contains(&text) {
            continue;
        }
        if !message.is_empty() {
            message.push_str(": ");
        }
        message.push_str(&text);
    }
    message
}

/// Prints the dataset's warnings to stderr, where they are seen even when
/// the output is piped.
fn warn_about(ds: &Dataset) {
    for w in ds.warnings() {
        eprintln!("warning: {w}");
    }
}

/// The training settings given on the command line of `fit` or `splat` (not left at
/// their defaults), by their field names.
fn given_train_flags(m: &clap::ArgMatches) -> Vec<String> {
    let fields = serde_json::to_value(TrainConfig::default()).unwrap_or_default();
    m.ids()
        .map(|id| id.as_str())
        .filter(|id| fields.get(id).is_some())
        .filter(|id| m.value_source(id) == Some(clap::parser::ValueSource::CommandLine))
        .map(String::from)
        .collect()
}

fn run(cli: Cli, given: Vec<String>) -> Result<()> {
    if let Some(t) = cli.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build_global()
            .context("cannot configure the thread pool")?;
    }
    match cli.command {
        Command::Demo { out, iterations } => demo(&out, iterations, cli.quiet),
        Command::Synth(a) => synth(&a, cli.quiet).map(|_| ()),
        Command::Info { dataset } => {
            let ds = read_dataset(&dataset)?;
            print!("{}", summary(&ds));
            warn_about(&ds);
            Ok(())
        }
        Command::Fit(a) => {
            let ds = read_dataset(&a.dataset)?
                .downscaled(a.downscale as u32)
                .map_err(anyhow::Error::msg)?;
            warn_about(&ds);
            let screws = match a.train.spawn {
                Some(_) => 1,
                None => a.train.revolute_screws + a.train.prismatic_screws,
            };
            let sh = ((a.train.sh_degree + 1) * (a.train.sh_degree + 1)) as usize;
            use screwsplat_model::splats::{ImportOptions, Parts, Splats, import_ply};
            let import = ImportOptions {
                n_parts: screws + 1,
                sh_coeffs: Some(sh),
                ..Default::default()
            };
            let init = match &a.run.init_ply {
                Some(p) => Some(
                    import_ply(p, &Parts::Uniform, &import)
                        .with_context(|| format!("cannot start from {}", p.display()))?,
                ),
                None if a.run.init_points => {
                    use screwsplat_data::colmap::{
                        points_on_object, read_sparse, seed_points, sparse_dir,
                    };
                    let (Some(capture), Some(dir)) = (ds.capture, sparse_dir(&a.dataset)) else {
                        bail!(
                            "--init-points starts from a COLMAP model's points3D, and {} is not a COLMAP dataset",
                            a.dataset.display()
                        );
                    };
                    let all = seed_points(&read_sparse(&dir)?, &capture);
                    if all.is_empty() {
                        bail!("--init-points: {} has no points3D", dir.display());
                    }
                    let on_object = points_on_object(&all, &ds);
                    if on_object.len() < MIN_SEED_POINTS {
                        eprintln!(
                            "note: --init-points: only {} of the {} points3D lie on the object (inside its masks), \
                             fewer than {MIN_SEED_POINTS}: starting from random Gaussians instead",
                            on_object.len(),
                            all.len()
                        );
                        None
                    } else {
                        eprintln!(
                            "starting from the {} of {} points3D that lie on the object (inside its masks)",
                            on_object.len(),
                            all.len()
                        );
                        let points: Vec<([f32; 3], [f32; 3])> = on_object
                            .into_iter()
                            .map(|(p, c)| (p.map(|v| v as f32), c))
                            .collect();
                        Some(
                            Splats::from_points(&points)
                                .and_then(|s| s.to_part_gaussians(&Parts::Uniform, &import))
                                .with_context(|| {
                                    format!("cannot start from the points in {}", dir.display())
                                })?,
                        )
                    }
                }
                None => None,
            };
            let rep = fit_dataset(
                &ds,
                &a.dataset,
                &a.run.out,
                a.train.clone().with_preset_defaults(&given),
                a.run.resume,
                a.run.force,
                cli.quiet,
                init,
                given,
            )?;
            print_joints(&rep, &ds);
            Ok(())
        }
        Command::Splat(a) => splat::splat(&a, cli.quiet, given),
        Command::Plan(a) => plan::plan(&a),
        Command::Estimate(a) => estimate::estimate(&a),
        Command::Render(a) => render::render(&a),
        Command::Eval(a) => eval::eval(&a),
        Command::Bench(a) => bench::bench(&a, cli.quiet),
        Command::Goal(a) => goal::goal(&a),
        Command::Export(a) => export::export(&a),
        Command::Summary(a) => export::summary(&a),
        Command::View(a) => view::view(&a),
        Command::Objects => {
            for n in builtin::BUILTIN_NAMES {
                println!("{n:12} {}", builtin::describe(n).unwrap_or(""));
            }
            Ok(())
        }
    }
}

fn progress_bar(total: u64, quiet: bool, what: &str) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(total);
    pb.set_style(
        ProgressStyle::with_template("{msg:12} [{bar:40}] {pos}/{len} {elapsed_precise} eta {eta}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    pb.set_message(what.to_string());
    pb
}

fn synth(a: &SynthArgs, quiet: bool) -> Result<PathBuf> {
    let source = ObjectSource::parse(&a.object)?;
    if let Some(parent) = a.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("cannot create {}", parent.display()))?;
    }
    let opts = SynthOptions {
        width: a.width,
        height: a.height,
        configs: a.configs,
        mode: match a.mode {
            Mode::Sequential => ConfigMode::Sequential,
            Mode::Random => ConfigMode::Random,
            Mode::Auto => ConfigMode::Auto,
        },
        seed: a.seed,
        supersample: a.supersample,
        samples: a.samples,
        views: a.views,
        scale: a.scale,
        max_extent: a.extent,
        center: !a.no_center,
    };
    if a.out.exists()
        && !a.force
        && a.out
            .read_dir()
            .map(|mut d| d.next().is_some())
            .unwrap_or(true)
    {
        bail!(
            "{}: folder exists and is not empty (use --force to replace it)",
            a.out.display()
        );
    }
    let obj = load_object(&source, &opts)?;
    let pb = progress_bar(0, quiet, "rendering");
    let made = synthesize(&obj, &source, &opts, &|done, total| {
        pb.set_length(total as u64);
        pb.set_position(done as u64);
    })?;
    pb.finish_and_clear();
    let mut meta = made.meta;
    meta.overwrite = a.force;
    write_dataset(&made.dataset, &a.out, &meta)?;
    let sheet = contact_sheet(
        &made.dataset,
        &format!(
            "{} ({} views)",
            obj.name,
            made.dataset.configurations[0].frames.len()
        ),
        4,
    );
    let sheet_path = a.out.join("contact_sheet.png");
    let mut png = Vec::new();
    sheet
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .context("cannot encode the contact sheet")?;
    run_files::write_file(&sheet_path, &png)?;
    if !quiet {
        eprintln!("wrote {} and {}", a.out.display(), sheet_path.display());
    }
    Ok(a.out.clone())
}

fn demo(out: &Path, iterations: Option<u64>, quiet: bool) -> Result<()> {
    let args = SynthArgs {
        object: "laptop".into(),
        out: out.join("data"),
        width: 160,
        height: 120,
        configs: 5,
        mode: Mode::Auto,
        seed: 0,
        views: None,
        supersample: 3,
        samples: 2048,
        scale: None,
        extent: 0.4,
        no_center: false,
        force: true,
    };
    let dir = synth(&args, quiet)?;
    let ds = read_dataset(&dir)?;
    println!("Synthesised the built-in laptop into {}:", dir.display());
    print!("{}", summary(&ds));
    println!(
        "A contact sheet of the renders is at {}.",
        dir.join("contact_sheet.png").display()
    );
    let run = out.join("run");
    println!(
        "Fitting with the fast preset into {} (a few minutes on two cores)...",
        run.display()
    );
    let config = TrainConfig {
        iterations,
        ..TrainConfig::default()
    };
    let rep = fit_dataset(
        &ds,
        &dir,
        &run,
        config,
        false,
        true,
        quiet,
        None,
        Vec::new(),
    )?;
    print_joints(&rep, &ds);
    println!(
        "Report: {}; training curves: {}",
        RunPaths::new(&run).report.display(),
        RunPaths::new(&run).curves.display()
    );
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn fit_dataset(
    ds: &Dataset,
    path: &Path,
    out: &Path,
    config: TrainConfig,
    resume: bool,
    force: bool,
    quiet: bool,
    init: Option<screwsplat_model::PartGaussians>,
    given: Vec<String>,
) -> Result<RunReport> {
    if resume && !force && screwsplat_train::run::is_finished(out) {
        println!(
            "{} holds a finished fit: nothing to resume (its report and model are left as they are)",
            out.display()
        );
    }
    let total = config.fit_steps();
    let pb = if quiet {
        ProgressBar::hidden()
    } else {
        let pb = ProgressBar::new(total);
        pb.set_style(
            ProgressStyle::with_template(
                "{prefix} [{bar:30}] {pos}/{len} {per_sec} eta {eta} {msg}",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        pb.set_prefix("fit");
        pb
    };
    let opts = FitOptions {
        config,
        run_dir: out.to_path_buf(),
        resume,
        force,
        dataset_path: path.display().to_string(),
        stop_after: None,
        init,
        given,
    };
    let mut proposing = false;
    let rep = screwsplat_train::fit(ds, &opts, &mut |s| {
        if proposing != s.proposing.is_some() {
            // The static fits and the fit itself count their own steps.
            proposing = s.proposing.is_some();
            pb.set_prefix(if proposing { "propose" } else { "fit" });
            pb.reset();
        }
        pb.set_length(s.fit_total);
        pb.set_position(s.fit_done);
        if s.step % 10 == 0 {
            let (what, screws) = match (s.proposing, s.start) {
                (Some((i, k)), _) => (
                    format!("configuration {}/{k} alone: ", i + 1),
                    String::new(),
                ),
                (None, Some((i, n))) => (
                    format!("start {}/{n} ", i + 1),
                    format!(" screws [{}]", s.confident),
                ),
                (None, None) => (String::new(), format!(" screws [{}]", s.confident)),
            };
            pb.set_message(format!(
                "{what}loss {:.4} psnr {:.1} G {}{screws}",
                s.loss, s.psnr, s.gaussians
            ));
        }
    })?;
    pb.finish_and_clear();
    let sheet = out.join("summary.png");
    if let Err(e) = export::write_run_summary(out, Some(ds), &sheet) {
        eprintln!("warning: the summary sheet could not be drawn: {e:#}");
    }
    Ok(rep)
}

/// Prints recovered joints, and beside them the ground truth when the
/// dataset has it.
fn print_joints(rep: &RunReport, ds: &Dataset) {
    use screwsplat_eval::{JointLine, compare_joints};
    use screwsplat_math::glam::DVec3;
    println!(
        "fit: {} steps in {:.0} s, {} Gaussians, training PSNR {:.2} dB, peak memory {:.0} MiB",
        rep.iterations, rep.seconds, rep.gaussians, rep.train_psnr, rep.peak_memory_mib
    );
    let starts = &rep.extra["starts"];
    if let (Some(losses), Some(chosen), Some(at)) = (
        starts["losses"].as_array(),
        starts["chosen"].as_u64(),
        starts["select_at"].as_u64(),
    ) {
        let l: Vec<String> = losses
            .iter()
            .map(|v| v.as_f64().map_or("-".into(), |x| format!("{x:.4}")))
            .collect();
        let w = screwsplat_train::config::select_window(at).count();
        println!(
            "{} starts compared at step {at} (mean training loss of its last {w} steps: {}): \
             start {} went on",
            losses.len(),
            l.join(", "),
            chosen + 1
        );
    }
    let proposals = &rep.extra["proposals"];
    if let Some(items) = proposals["items"].as_array() {
        let seconds = proposals["seconds"].as_f64().unwrap_or(f64::NAN);
        if items.is_empty() {
            let note = proposals["note"].as_str().unwrap_or("");
            println!("screws proposed before training ({seconds:.0} s): none ({note})");
        } else {
            let list: Vec<String> = items
                .iter()
                .map(|q| {
                    format!(
                        "{} (score {:.2})",
                        q["kind"].as_str().unwrap_or("?"),
                        q["score"].as_f64().unwrap_or(f64::NAN)
                    )
                })
                .collect();
            println!(
                "screws proposed before training ({seconds:.0} s): {}",
                list.join(", ")
            );
        }
    }
    let applied = rep.extra["folds"]["applied"].as_array();
    let folds = applied.map_or(0, |f| f.len());
    let refitted = applied.map_or(0, |f| {
        f.iter()
            .filter(|d| d["refit_steps"].as_u64().unwrap_or(0) > 0)
            .count()
    });
    if folds > 0 {
        let after = if refitted > 0 {
            format!(" ({refitted} of them hidden in a configuration, judged after a refit)")
        } else {
            String::new()
        };
        println!("folded {folds} redundant screw(s) at the pruning step{after}");
    }
    let splits = rep.extra["splits"].as_array().map_or(0, |s| s.len());
    if splits > 0 {
        println!("split {splits} screw(s) carrying two parts at the pruning step");
    }
    let retyped = rep.extra["retyped"].as_array().map_or(0, |s| s.len());
    if retyped > 0 {
        println!("turned {retyped} hinge(s) moving their part as a slide into slides");
    }
    let audited = rep.extra["audited"]["moved"]
        .as_array()
        .map_or(0, |s| s.len());
    if audited > 0 {
        println!("moved {audited} joint value(s) that training had left in a worse place");
    }
    println!("recovered joints: {}", rep.joints.len());
    for (i, j) in rep.joints.iter().enumerate() {
        let evidence = match j.fold_cost {
            Some(c) if j.weak => format!(", fold cost {:+.0}% (WEAK: may be spurious)", 100.0 * c),
            Some(c) => format!(", fold cost {:+.0}%", 100.0 * c),
            None => String::new(),
        };
        println!(
            "  [{i}] {:9} axis [{:7.4} {:7.4} {:7.4}] origin [{:7.4} {:7.4} {:7.4}] confidence {:.3}{evidence}",
            j.kind,
            j.axis[0],
            j.axis[1],
            j.axis[2],
            j.origin[0],
            j.origin[1],
            j.origin[2],
            j.confidence
        );
        let vals: Vec<String> = j
            .angles
            .iter()
            .map(|a| {
                if j.kind == JointKind::Revolute {
                    format!("{:.2} deg", a.to_degrees())
                } else {
                    format!("{a:.4}")
                }
            })
            .collect();
        println!("      values: {}", vals.join(", "));
    }
    let Some(gt) = &ds.ground_truth else { return };
    let truth: Vec<JointLine> = gt
        .joints
        .iter()
        .map(|g| JointLine {
            revolute: g.kind == JointKind::Revolute,
            axis: g.axis,
            point: g.point,
        })
        .collect();
    let rec: Vec<JointLine> = rep
        .joints
        .iter()
        .map(|j| JointLine {
            revolute: j.kind == JointKind::Revolute,
            axis: DVec3::from_array(j.axis),
            point: DVec3::from_array(j.origin),
        })
        .collect();
    println!("ground truth: {} joint(s)", truth.len());
    let truth_values: Vec<Vec<f64>> = gt.joints.iter().map(|g| g.values.clone()).collect();
    let rec_values: Vec<Vec<f64>> = rep.joints.iter().map(|j| j.angles.clone()).collect();
    for c in compare_joints(&truth, &truth_values, &rec, &rec_values) {
        let m = &c.matched;
        let g = &gt.joints[m.truth];
        match m.recovered {
            None => println!("  {} ({}): NOT RECOVERED", g.name, g.kind.as_str()),
            Some(r) => {
                let j = &rep.joints[r];
                let (ve_s, pos) = if g.kind == screwsplat_math::JointKind::Revolute {
                    (
                        format!("{:.2} deg", c.value_error.to_degrees()),
                        m.position_error
                            .map(|p| format!(", position error {:.1} mm", p * 1000.0))
                            .unwrap_or_default(),
                    )
                } else {
                    (format!("{:.1} mm", c.value_error * 1000.0), String::new())
                };
                println!(
                    "  {} ({}) -> [{r}] {}{}: axis error {:.2} deg{pos}, value error {ve_s}",
                    g.name,
                    g.kind.as_str(),
                    j.kind,
                    if m.type_correct { "" } else { " (WRONG TYPE)" },
                    m.angle_error_deg,
                );
            }
        }
    }
    let extra = rep.joints.len().saturating_sub(truth.len());
    if extra > 0 {
        println!("  {extra} extra joint(s) recovered");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn given_training_flags_are_those_on_the_command_line() {
        let m = Cli::command().get_matches_from([
            "screwsplat",
            "fit",
            "data",
            "--out",
            "run",
            "--resume",
            "--beta",
            "0.5",
            "--min-confidence=0.05",
        ]);
        let mut given = given_train_flags(m.subcommand_matches("fit").unwrap());
        given.sort();
        assert_eq!(given, ["beta", "min_confidence"]);
    }

    #[test]
    fn an_error_message_names_each_cause_once() {
        let io = std::io::Error::from_raw_os_error(40);
        let os = io.to_string();
        let e = anyhow::Error::new(screwsplat_data::DataError::io("a", io));
        let message = error_message(&e);
        assert_eq!(message.matches(&os).count(), 1, "{message}");
        let chained = anyhow::anyhow!("inner").context("outer");
        assert_eq!(error_message(&chained), "outer: inner");
    }
}
