//! Prints the screws proposed from a dataset's configurations beside its
//! ground truth: `cargo run --release -p screwsplat-train --example propose
//! -- DATASET [VARIANT [FRONT_DEG]]` (`PROPOSE_SEED=N` fits with seed N).

use screwsplat_data::{Variant, read_dataset};
use std::time::Instant;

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
        let front = args.get(2).and_then(|a| a.parse().ok()).unwrap_or(180.0);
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
    if let Some(seed) = std::env::var("PROPOSE_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        cfg.seed = seed;
    }
    let p = match screwsplat_train::propose::propose(&ds, &cfg) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    };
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
