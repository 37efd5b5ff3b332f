//! Prints the screws proposed from a dataset's configurations beside its
//! ground truth: `cargo run --release -p screwsplat-train --example propose
//! -- DATASET [VARIANT [FRONT_DEG]]` (`PROPOSE_SEED=N` fits with seed N,
//! `PROPOSE_STEPS=N` fits each configuration for N steps, `PROPOSE_CACHE=FILE`
//! keeps the fitted clouds there and reads them from there when it exists,
//! `PROPOSE_MIN_SCORE=S` lists proposals scoring at least S).

use screwsplat_data::{Variant, read_dataset};
use std::time::Instant;

/// The value of environment variable `name`, `default` when it is unset;
/// a value that does not parse, or that `ok` refuses, ends the run naming it.
fn env_or<T: std::str::FromStr>(name: &str, default: T, ok: impl Fn(&T) -> bool) -> T {
    let Ok(text) = std::env::var(name) else {
        return default;
    };
    match text.parse() {
        Ok(v) if ok(&v) => v,
        _ => {
            eprintln!("error: {name}={text} is not a valid value");
            std::process::exit(2);
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(path) = args.first() else {
        eprintln!("usage: propose DATASET [VARIANT]");
        std::process::exit(2);
    };
    let mut ds = match read_dataset(std::path::Path::new(path)) {
        Ok(d) => d,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    };
    if let Some(v) = args.get(1) {
        let v: Variant = match v.parse() {
            Ok(v) => v,
            Err(e) => {
                eprintln!("error: {e}");
                std::process::exit(2);
            }
        };
        let front: f64 = match args.get(2).map(|a| a.parse::<f64>()) {
            None => 180.0,
            Some(Ok(f)) if f.is_finite() && f > 0.0 => f,
            Some(_) => {
                eprintln!("error: FRONT_DEG {} is not a positive angle", args[2]);
                std::process::exit(2);
            }
        };
        ds = match v.apply(&ds, front) {
            Ok(d) => d,
            Err(e) => {
                eprintln!("error: {e}");
                std::process::exit(1);
            }
        };
    }
    let t = Instant::now();
    let mut cfg = screwsplat_train::TrainConfig::default();
    cfg.seed = env_or("PROPOSE_SEED", cfg.seed, |_| true);
    use screwsplat_train::propose::{MIN_SCORE, SPLAT_STEPS, propose_from_clouds, surface_clouds};
    let steps = env_or("PROPOSE_STEPS", SPLAT_STEPS, |&n| n > 0);
    // The static fits take most of the time: PROPOSE_CACHE=FILE keeps their
    // clouds, so that the proposals from them can be tried again at once.
    let cache = std::env::var_os("PROPOSE_CACHE").map(std::path::PathBuf::from);
    type Clouds = Vec<Vec<([f64; 3], f64)>>;
    // The file holds one dataset's clouds for one seed and step count: it is
    // the caller's to keep apart.
    let cached: Option<Clouds> = match cache.as_ref().filter(|f| f.exists()) {
        None => None,
        Some(f) => match std::fs::read(f)
            .map_err(|e| e.to_string())
            .and_then(|b| serde_json::from_slice(&b).map_err(|e| e.to_string()))
        {
            Ok(c) => Some(c),
            Err(e) => {
                eprintln!("error: {}: {e}", f.display());
                std::process::exit(1);
            }
        },
    };
    let clouds = match cached {
        Some(c) => c
            .into_iter()
            .map(|v| v.into_iter().map(|(p, s)| (p.into(), s)).collect())
            .collect(),
        None => match surface_clouds(&ds, &cfg, steps, &mut |_| {}) {
            Ok(c) => {
                if let Some(f) = &cache {
                    let plain: Clouds = c
                        .iter()
                        .map(|v| v.iter().map(|(p, s)| (p.to_array(), *s)).collect())
                        .collect();
                    let bytes = serde_json::to_vec(&plain).expect("plain numbers");
                    screwsplat_files::write_atomic(f, &bytes)
                        .unwrap_or_else(|e| eprintln!("warning: {}: {e}", f.display()));
                }
                c
            }
            Err(e) => {
                eprintln!("error: {e}");
                std::process::exit(1);
            }
        },
    };
    let min_score = env_or("PROPOSE_MIN_SCORE", MIN_SCORE, |s: &f64| s.is_finite());
    let p = propose_from_clouds(&clouds, cfg.init_extent as f64, min_score);
    println!(
        "{:.2} s, voxel {:.4}, {}",
        t.elapsed().as_secs_f64(),
        p.voxel,
        p.note
    );
    for q in &p.items {
        println!(
            "{:?} axis {:.3?} point {:.3?} values {:.3?} score {:.3} pair {:?} rms {:.2}",
            q.kind, q.axis, q.point, q.values, q.score, q.pair, q.rms_voxels
        );
    }
    if let Some(gt) = &ds.ground_truth {
        for j in &gt.joints {
            println!(
                "truth {:?} axis {:.3} point {:.3} values {:.3?}",
                j.kind, j.axis, j.point, j.values
            );
        }
    }
}
