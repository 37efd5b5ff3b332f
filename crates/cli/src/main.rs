//! The `screwsplat` command line.

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use screwsplat_data::{read_dataset, summary, write_dataset};
use screwsplat_scene::builtin;
use screwsplat_synth::{
    ConfigMode, ObjectSource, SynthOptions, contact_sheet, load_object, synthesize,
};
use std::path::{Path, PathBuf};

/// Recover articulated objects (parts, joint types, axes and angles, Gaussian
/// splats) from RGB images of an object in a few joint configurations.
#[derive(Parser)]
#[command(name = "screwsplat", version, about, long_about = None)]
struct Cli {
    /// Worker threads (default: all cores).
    #[arg(long, global = true)]
    threads: Option<usize>,
    /// No progress bars; only results and errors.
    #[arg(long, short, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the main job on a built-in example: synthesise the laptop and show what was made.
    Demo {
        /// Output folder for the demo dataset.
        #[arg(long, default_value = "screwsplat-demo")]
        out: PathBuf,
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
    #[arg(long, default_value_t = 640)]
    width: u32,
    /// Image height.
    #[arg(long, default_value_t = 480)]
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
    #[arg(long)]
    views: Option<usize>,
    /// Supersampling per axis for anti-aliasing (odd).
    #[arg(long, default_value_t = 3)]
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
    let cli = Cli::parse();
    if let Err(e) = run(cli) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> Result<()> {
    if let Some(t) = cli.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t.max(1))
            .build_global()
            .context("cannot configure the thread pool")?;
    }
    match cli.command {
        Command::Demo { out } => demo(&out, cli.quiet),
        Command::Synth(a) => synth(&a, cli.quiet).map(|_| ()),
        Command::Info { dataset } => {
            let ds = read_dataset(&dataset)?;
            print!("{}", summary(&ds));
            Ok(())
        }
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
    sheet
        .save(&sheet_path)
        .with_context(|| format!("cannot write {}", sheet_path.display()))?;
    if !quiet {
        eprintln!("wrote {} and {}", a.out.display(), sheet_path.display());
    }
    Ok(a.out.clone())
}

fn demo(out: &Path, quiet: bool) -> Result<()> {
    let args = SynthArgs {
        object: "laptop".into(),
        out: out.to_path_buf(),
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
    Ok(())
}
