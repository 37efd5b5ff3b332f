//! `bench`: synthesis, fits and evaluation of a suite of objects, seeds
//! and variants, in one table.

use crate::eval::{eval_run_on, metrics_options};
use crate::run_files::write_file;
use anyhow::{Context, Result, bail};
use screwsplat_data::{Dataset, Variant, read_dataset};
use screwsplat_eval::{
    Metrics, MetricsOptions, recognition_header, recognition_row, structure_correct, table_header,
    table_row,
};
use screwsplat_run::RunPaths;
use std::path::{Path, PathBuf};

/// Arguments of `bench`.
#[derive(clap::Args)]
pub struct BenchArgs {
    /// `builtin` (every built-in object), `partnet` (every object under
    /// --partnet-dir), built-in object names, or dataset / object paths.
    #[arg(long, num_args = 1.., required = true)]
    pub suite: Vec<String>,
    /// Folder for datasets, runs and the tables (`table.md`, `table.json`).
    #[arg(long, default_value = "bench")]
    pub out: PathBuf,
    /// Where the PartNet-Mobility objects are.
    #[arg(long, default_value = "../shared/partnet-mobility")]
    pub partnet_dir: PathBuf,
    /// Image width of synthesised datasets.
    #[arg(long, default_value_t = 160)]
    pub width: u32,
    /// Image height of synthesised datasets.
    #[arg(long, default_value_t = 120)]
    pub height: u32,
    /// Seeds to fit every object and variant with (default: `--seed`).
    #[arg(long, num_args = 1..)]
    pub seeds: Vec<u64>,
    /// Variants of every dataset: `all` (as it is), `k2:ends` (first and
    /// last configuration), `k2:I,J` (two chosen ones), `views:N` (the N
    /// views nearest the object's front, within 90 degrees of azimuth:
    /// +x for built-in objects, -x for PartNet-Mobility ones) or
    /// `views:N@AZIMUTH[/HALF_WIDTH]`.
    #[arg(long, num_args = 1.., default_values_t = [Variant::All])]
    pub variants: Vec<Variant>,
    /// Fits run at the same time (threads are shared among them).
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Skip meshes and Chamfer distances.
    #[arg(long)]
    pub no_geometry: bool,
    /// Depth resolution for meshing.
    #[arg(long, default_value_t = 640, value_parser = crate::args::side)]
    pub mesh_width: u32,
    /// Depth height for meshing.
    #[arg(long, default_value_t = 480, value_parser = crate::args::side)]
    pub mesh_height: u32,
    #[command(flatten)]
    pub train: screwsplat_train::TrainConfig,
}

/// One object of a suite: a name and where its dataset comes from.
struct Item {
    name: String,
    /// A dataset folder to read, or an object to synthesise.
    source: Source,
}

/// One fit of a bench: an object, a variant of its dataset and a seed.
struct Job {
    item: usize,
    variant: Variant,
    seed: u64,
}

impl Job {
    /// The run folder's name: the object, the variant unless `all`, the seed.
    fn run_name(&self, items: &[Item]) -> String {
        let mut name = items[self.item].name.clone();
        if self.variant != Variant::All {
            name.push('.');
            name.push_str(&self.variant.tag());
        }
        format!("{name}.seed{}", self.seed)
    }
}

/// Azimuth (degrees) of the front of the objects of `item`: built-in
/// objects face +x, PartNet-Mobility objects (and datasets rendered from
/// them) face -x.
fn front_azimuth(item: &Item) -> f64 {
    match &item.source {
        Source::Object(o) if screwsplat_scene::builtin::BUILTIN_NAMES.contains(&o.as_str()) => 0.0,
        _ => 180.0,
    }
}

enum Source {
    Dataset(PathBuf),
    Object(String),
}

fn items(a: &BenchArgs) -> Result<Vec<Item>> {
    let mut out = Vec::new();
    for s in &a.suite {
        match s.as_str() {
            "builtin" => {
                for n in screwsplat_scene::builtin::BUILTIN_NAMES {
                    out.push(Item {
                        name: n.to_string(),
                        source: Source::Object(n.to_string()),
                    });
                }
            }
            "partnet" => {
                let dir = &a.partnet_dir;
                let mut found: Vec<PathBuf> = std::fs::read_dir(dir)
                    .with_context(|| format!("cannot list {}", dir.display()))?
                    .filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| p.join("mobility.urdf").is_file())
                    .collect();
                found.sort();
                if found.is_empty() {
                    bail!("{} holds no folder with a mobility.urdf", dir.display());
                }
                for p in found {
                    out.push(Item {
                        name: p.file_name().unwrap().to_string_lossy().into_owned(),
                        source: Source::Object(p.join("mobility.urdf").display().to_string()),
                    });
                }
            }
            name if screwsplat_scene::builtin::BUILTIN_NAMES.contains(&name)
                && !Path::new(name).exists() =>
            {
                out.push(Item {
                    name: name.to_string(),
                    source: Source::Object(name.to_string()),
                });
            }
            other => {
                let p = PathBuf::from(other);
                let name = p
                    .file_stem()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_else(|| other.to_string());
                if p.is_dir() && !p.join("mobility.urdf").is_file() {
                    out.push(Item {
                        name,
                        source: Source::Dataset(p),
                    });
                } else if p.exists() {
                    let name = if p.is_dir() {
                        name
                    } else {
                        p.parent()
                            .and_then(|d| d.file_name())
                            .map(|n| n.to_string_lossy().into_owned())
                            .unwrap_or(name)
                    };
                    out.push(Item {
                        name,
                        source: Source::Object(other.to_string()),
                    });
                } else {
                    bail!(
                        "{other} is neither a suite name (builtin, partnet), a built-in object nor an existing path"
                    );
                }
            }
        }
    }
    Ok(out)
}

/// Runs `bench`: for every object, variant and seed, synthesise (if
/// needed), fit (unless finished), evaluate, and rewrite the tables after
/// every fit, so an interrupted suite keeps its finished rows and resumes
/// where it stopped.
pub fn bench(a: &BenchArgs, quiet: bool) -> Result<()> {
    let list = items(a)?;
    let seeds = if a.seeds.is_empty() {
        vec![a.train.seed]
    } else {
        a.seeds.clone()
    };
    let mut jobs_list = Vec::new();
    for item in 0..list.len() {
        for variant in &a.variants {
            for &seed in &seeds {
                jobs_list.push(Job {
                    item,
                    variant: variant.clone(),
                    seed,
                });
            }
        }
    }
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create {}", a.out.display()))?;
    let opts = metrics_options(a.no_geometry, false, a.mesh_width, a.mesh_height);
    let jobs = a.jobs.clamp(1, jobs_list.len().max(1));
    let threads = rayon::current_num_threads();
    let per_job = (threads / jobs).max(1);
    let results: std::sync::Mutex<Vec<Option<Metrics>>> =
        std::sync::Mutex::new(vec![None; jobs_list.len()]);
    let next = std::sync::atomic::AtomicUsize::new(0);
    let errors: std::sync::Mutex<Vec<String>> = std::sync::Mutex::new(Vec::new());
    // Datasets are read (or synthesised) once per object.
    let datasets: Vec<std::sync::OnceLock<std::result::Result<(PathBuf, Dataset), String>>> = (0
        ..list.len())
        .map(|_| std::sync::OnceLock::new())
        .collect();
    let write_tables = || -> Result<()> {
        let r = results.lock().expect("no panics while holding the lock");
        write_file(
            &a.out.join("table.md"),
            bench_tables(&list, &jobs_list, &r).as_bytes(),
        )?;
        let rows: Vec<serde_json::Value> = jobs_list
            .iter()
            .zip(r.iter())
            .filter_map(|(j, m)| {
                m.as_ref().map(|m| {
                    serde_json::json!({
                        "object": list[j.item].name,
                        "variant": j.variant.to_string(),
                        "seed": j.seed,
                        "run": j.run_name(&list),
                        "structure_correct": structure_correct(m),
                        "metrics": m,
                    })
                })
            })
            .collect();
        let json = serde_json::json!({
            "preset": a.train.preset,
            "iterations": a.train.resolved().iterations,
            "width": a.width,
            "height": a.height,
            "rows": rows,
        });
        write_file(
            &a.out.join("table.json"),
            &serde_json::to_vec_pretty(&json)?,
        )
    };
    std::thread::scope(|s| {
        for _ in 0..jobs {
            s.spawn(|| {
                let pool = match rayon::ThreadPoolBuilder::new().num_threads(per_job).build() {
                    Ok(p) => p,
                    Err(e) => {
                        errors.lock().unwrap().push(format!("thread pool: {e}"));
                        return;
                    }
                };
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                    let Some(job) = jobs_list.get(i) else { break };
                    let item = &list[job.item];
                    let tag = format!("[{}/{}] {}", i + 1, jobs_list.len(), job.run_name(&list));
                    let res = pool.install(|| {
                        let data = datasets[job.item]
                            .get_or_init(|| load_item(a, item).map_err(|e| format!("{e:#}")));
                        let (path, ds) = data.as_ref().map_err(|e| anyhow::anyhow!("{e}"))?;
                        bench_one(a, &tag, path, ds, job, &list, &opts, quiet)
                    });
                    match res {
                        Ok(m) => {
                            results.lock().unwrap()[i] = Some(m);
                            if let Err(e) = write_tables() {
                                errors.lock().unwrap().push(format!("tables: {e:#}"));
                            }
                        }
                        Err(e) => {
                            eprintln!("{tag}: FAILED: {e:#}");
                            errors.lock().unwrap().push(format!("{tag}: {e:#}"));
                        }
                    }
                }
            });
        }
    });
    write_tables()?;
    let table = std::fs::read_to_string(a.out.join("table.md"))?;
    println!("{table}");
    println!("wrote {}", a.out.join("table.md").display());
    let errors = errors.into_inner().unwrap();
    if !errors.is_empty() {
        bail!("{} fit(s) failed:\n  {}", errors.len(), errors.join("\n  "));
    }
    Ok(())
}

/// The tables of a bench: recognition per fit, a summary per object and
/// variant over the seeds, and the paper's Table 1 layout per fit.
fn bench_tables(list: &[Item], jobs: &[Job], results: &[Option<Metrics>]) -> String {
    let mut md = String::from("## Recognition\n\n");
    md.push_str(&recognition_header());
    md.push('\n');
    for (j, m) in jobs.iter().zip(results) {
        if let Some(m) = m {
            md.push_str(&recognition_row(
                &list[j.item].name,
                &j.variant.to_string(),
                j.seed,
                m,
            ));
            md.push('\n');
        }
    }
    md.push_str(
        "\n## Over seeds\n\n| Object | Variant | Right structure | Mean axis error (deg) | \
         Max position error (mm) | Max value error (deg / mm) | Mean fit time |\n\
         |---|---|---:|---:|---:|---:|---:|\n",
    );
    let mut keys: Vec<(usize, String)> = Vec::new();
    for j in jobs {
        let k = (j.item, j.variant.to_string());
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    for (item, variant) in keys {
        let done: Vec<&Metrics> = jobs
            .iter()
            .zip(results)
            .filter(|(j, _)| j.item == item && j.variant.to_string() == variant)
            .filter_map(|(_, m)| m.as_ref())
            .collect();
        if done.is_empty() {
            continue;
        }
        let right = done.iter().filter(|m| structure_correct(m)).count();
        let joints = done.iter().flat_map(|m| m.motion.joints.iter());
        let axis: Vec<f64> = joints.clone().filter_map(|j| j.angle_error_deg).collect();
        let max = |v: Vec<f64>| {
            v.into_iter()
                .fold(None, |a: Option<f64>, b| Some(a.map_or(b, |a| a.max(b))))
        };
        let pos = max(joints.clone().filter_map(|j| j.position_error_mm).collect());
        let deg = max(joints.clone().filter_map(|j| j.value_error_deg).collect());
        let mm = max(joints.filter_map(|j| j.value_error_mm).collect());
        let secs: Vec<f64> = done.iter().filter_map(|m| m.fit.seconds).collect();
        let f = |v: Option<f64>, d: usize| v.map_or("-".to_string(), |v| format!("{v:.d$}"));
        let mean = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
        md.push_str(&format!(
            "| {} | {variant} | {right}/{} | {} | {} | {} / {} | {} |\n",
            list[item].name,
            done.len(),
            f(mean(&axis), 3),
            f(pos, 2),
            f(deg, 2),
            f(mm, 2),
            mean(&secs).map_or("-".into(), |s| format!("{:.1} min", s / 60.0)),
        ));
    }
    md.push_str("\n## Table 1 layout\n\n");
    md.push_str(&table_header());
    md.push('\n');
    for (j, m) in jobs.iter().zip(results) {
        if let Some(m) = m {
            md.push_str(&table_row(&j.run_name(list), m));
            md.push('\n');
        }
    }
    md
}

/// The dataset of a suite item, synthesised into `<out>/data/<name>` first
/// when it is an object.
fn load_item(a: &BenchArgs, item: &Item) -> Result<(PathBuf, Dataset)> {
    let data = match &item.source {
        Source::Dataset(p) => p.clone(),
        Source::Object(obj) => {
            let parent = a.out.join("data");
            std::fs::create_dir_all(&parent)
                .with_context(|| format!("cannot create {}", parent.display()))?;
            let dir = parent.join(&item.name);
            if !dir.join("articulation.json").is_file() {
                eprintln!("{}: synthesising {}x{}", item.name, a.width, a.height);
                let args = crate::SynthArgs {
                    object: obj.clone(),
                    out: dir.clone(),
                    width: a.width,
                    height: a.height,
                    configs: 5,
                    mode: crate::Mode::Auto,
                    seed: 0,
                    views: None,
                    supersample: 3,
                    samples: 2048,
                    scale: None,
                    extent: 0.4,
                    no_center: false,
                    force: true,
                };
                crate::synth(&args, true)?;
            }
            dir
        }
    };
    let ds = read_dataset(&data)?;
    Ok((data, ds))
}

#[allow(clippy::too_many_arguments)]
fn bench_one(
    a: &BenchArgs,
    tag: &str,
    data: &Path,
    ds: &Dataset,
    job: &Job,
    list: &[Item],
    opts: &MetricsOptions,
    quiet: bool,
) -> Result<Metrics> {
    let variant = job
        .variant
        .apply(ds, front_azimuth(&list[job.item]))
        .with_context(|| format!("variant {}", job.variant))?;
    let run = a.out.join("runs").join(job.run_name(list));
    let paths = RunPaths::new(&run);
    if !paths.report.is_file() || !paths.model.is_file() {
        let resume = paths.checkpoint.is_file() && paths.config.is_file();
        eprintln!("{tag}: fitting{}", if resume { " (resuming)" } else { "" });
        let config = screwsplat_train::TrainConfig {
            seed: job.seed,
            ..a.train.clone()
        };
        let source = if job.variant == Variant::All {
            data.display().to_string()
        } else {
            format!("{} ({})", data.display(), job.variant)
        };
        let rep = crate::fit_dataset(
            &variant,
            Path::new(&source),
            &run,
            config,
            resume,
            !resume,
            quiet || a.jobs > 1,
            None,
            Vec::new(),
        )?;
        eprintln!(
            "{tag}: {} joint(s) in {:.0} s",
            rep.joints.len(),
            rep.seconds
        );
    }
    eprintln!("{tag}: evaluating");
    eval_run_on(&run, &variant, &paths.metrics, opts)
}
