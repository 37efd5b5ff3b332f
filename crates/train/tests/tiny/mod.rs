//! The tiny fits of the train tests: a 32x24 synthetic dataset and a
//! 60-step schedule that crosses every phase and still fits something.

use screwsplat_data::Dataset;
use screwsplat_synth::{ObjectSource, SynthOptions, load_object, synthesize};
use screwsplat_train::{FitOptions, TrainConfig};

/// `object` synthesised at 32x24 from 6 views in `configs` configurations.
pub fn tiny(object: &str, configs: usize) -> Dataset {
    let opts = SynthOptions {
        width: 32,
        height: 24,
        configs,
        views: Some(6),
        samples: 64,
        ..SynthOptions::default()
    };
    let src = ObjectSource::parse(object).unwrap();
    let obj = load_object(&src, &opts).unwrap();
    synthesize(&obj, &src, &opts, &|_, _| {}).unwrap().dataset
}

/// 60 steps, a checkpoint every 20, a record every 10.
pub fn config() -> TrainConfig {
    TrainConfig {
        iterations: Some(60),
        init_gaussians: 400,
        // Few screws, so that each Gaussian's share of a part is visible
        // within 60 steps and the fit does not end empty.
        init_extent: 0.25,
        revolute_screws: 1,
        prismatic_screws: 1,
        starts: 1,
        opacity_reset_every: 1_000_000,
        checkpoint_every: 20,
        log_every: 10,
        // Scaled by 60/30000: densification from step 4 every 2 steps,
        // re-initialisation at 20, screw pruning at 40, so a resume crosses
        // every phase.
        densify_from: 2000,
        densify_every: 1000,
        reinit_at: vec![10_000],
        screw_prune_at: 20_000,
        ..TrainConfig::default()
    }
}

/// A fresh fit (`--force`) or a resume of `dir` with [`config`].
pub fn opts(dir: &std::path::Path, resume: bool, stop_after: Option<u64>) -> FitOptions {
    FitOptions {
        config: config(),
        run_dir: dir.to_path_buf(),
        resume,
        force: !resume,
        dataset_path: "memory".into(),
        stop_after,
        init: None,
        given: Vec::new(),
    }
}
