//! How a training step's stages grow with the number of Gaussians, the
//! number of screws and the image size: the built-in laptop rendered in
//! memory, a fresh model of the given size, densification and pruning off so
//! the Gaussian count stays as given, and the stages of steps 20..120
//! averaged (the first steps, with their first allocations, are left out).
//! Prints one markdown table per sweep.
//!
//! `cargo bench -p screwsplat-train --bench step_growth [-- --quick]`;
//! `--quick` runs each sweep's smallest and largest point only.

use screwsplat_data::Dataset;
use screwsplat_synth::{ObjectSource, SynthOptions, load_object, synthesize};
use screwsplat_train::profile::{STAGES, StageTimes};
use screwsplat_train::{TrainConfig, Trainer};
use std::time::{Duration, Instant};

/// Steps left out before timing.
const WARMUP: u64 = 20;
/// Steps timed per point.
const TIMED: u64 = 100;

fn laptop(width: u32, height: u32) -> Dataset {
    let opts = SynthOptions {
        width,
        height,
        supersample: 1,
        ..SynthOptions::default()
    };
    let src = ObjectSource::parse("laptop").expect("built-in object");
    let obj = load_object(&src, &opts).expect("built-in laptop");
    synthesize(&obj, &src, &opts, &|_, _| {})
        .expect("synthesis")
        .dataset
}

/// Stage times per step and wall time per step of one point.
fn measure(ds: &Dataset, gaussians: usize, revolute: usize, prismatic: usize) -> (StageTimes, f64) {
    let config = TrainConfig {
        init_gaussians: gaussians,
        revolute_screws: revolute,
        prismatic_screws: prismatic,
        // No densification, pruning, resets or re-initialisations within
        // the timed steps: the sizes stay as given.
        iterations: Some(30_000),
        absolute_schedule: true,
        densify_until: 0,
        propose_screws: false,
        starts: 1,
        seed: 3,
        ..TrainConfig::default()
    };
    let mut t = Trainer::new(ds, config).expect("trainer");
    for _ in 0..WARMUP {
        t.step_once().expect("step");
    }
    let mut sum = StageTimes::default();
    let started = Instant::now();
    for _ in 0..TIMED {
        t.step_once().expect("step");
        for (stage, _) in STAGES {
            sum.add(stage, t.step_times.get(stage));
        }
    }
    let wall = started.elapsed().as_secs_f64() * 1e3 / TIMED as f64;
    assert_eq!(
        t.model.gaussians.len(),
        gaussians,
        "the Gaussian count changed while timing"
    );
    (sum, wall)
}

fn ms(d: Duration) -> String {
    format!("{:.2}", d.as_secs_f64() * 1e3 / TIMED as f64)
}

fn table(title: &str, columns: &[String], rows: &[(StageTimes, f64)]) {
    println!("\n{title}\n");
    println!("| stage | {} |", columns.join(" | "));
    println!("|---|{}", "---:|".repeat(columns.len()));
    for (stage, name) in STAGES {
        let cells: Vec<String> = rows.iter().map(|(s, _)| ms(s.get(stage))).collect();
        println!("| {name} | {} |", cells.join(" | "));
    }
    let cells: Vec<String> = rows.iter().map(|(_, w)| format!("**{w:.2}**")).collect();
    println!("| **step (wall)** | {} |", cells.join(" | "));
}

fn pick<T: Copy>(all: &[T], quick: bool) -> Vec<T> {
    if quick {
        vec![all[0], all[all.len() - 1]]
    } else {
        all.to_vec()
    }
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let threads = rayon::current_num_threads();
    println!(
        "milliseconds per step, steps {WARMUP}..{} of a fresh model, {threads} thread(s)",
        WARMUP + TIMED
    );
    let small = laptop(160, 120);

    let counts = pick(&[2_500usize, 5_000, 10_000, 20_000, 40_000], quick);
    let rows: Vec<_> = counts.iter().map(|&n| measure(&small, n, 8, 8)).collect();
    let cols: Vec<String> = counts
        .iter()
        .map(|n| format!("{:.1}k", *n as f64 / 1e3))
        .collect();
    table("By Gaussians (160x120, 16 screws):", &cols, &rows);

    // A fresh model gives each of a Gaussian's 1 + S copies an equal part
    // probability: past 21 screws every screw copy (opacity 0.1, confidence
    // 0.9) falls below the 1/255 alpha cut, and only the base copies are
    // drawn, barely.
    let screws = pick(&[(0usize, 0usize), (1, 1), (4, 4), (8, 8), (12, 12)], quick);
    let rows: Vec<_> = screws
        .iter()
        .map(|&(r, p)| measure(&small, 10_000, r, p))
        .collect();
    let cols: Vec<String> = screws.iter().map(|(r, p)| format!("{}", r + p)).collect();
    table("By screws (160x120, 10k Gaussians):", &cols, &rows);

    let sizes = pick(&[(160u32, 120u32), (320, 240), (640, 480)], quick);
    let rows: Vec<_> = sizes
        .iter()
        .map(|&(w, h)| {
            let ds = if (w, h) == (160, 120) {
                small.clone()
            } else {
                laptop(w, h)
            };
            measure(&ds, 10_000, 8, 8)
        })
        .collect();
    let cols: Vec<String> = sizes.iter().map(|(w, h)| format!("{w}x{h}")).collect();
    table("By image size (10k Gaussians, 16 screws):", &cols, &rows);
}
