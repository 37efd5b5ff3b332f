//! Fits on tiny synthetic data: resuming reproduces an uninterrupted run,
//! bad input and divergence are reported.

use screwsplat_data::Dataset;
use screwsplat_synth::{ObjectSource, SynthOptions, load_object, synthesize};
use screwsplat_train::{FitOptions, TrainConfig, TrainError, Trainer, fit};

fn tiny(object: &str, configs: usize) -> Dataset {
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

fn config() -> TrainConfig {
    TrainConfig {
        iterations: Some(60),
        init_gaussians: 400,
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

fn opts(dir: &std::path::Path, resume: bool, stop_after: Option<u64>) -> FitOptions {
    FitOptions {
        config: config(),
        run_dir: dir.to_path_buf(),
        resume,
        force: !resume,
        dataset_path: "memory".into(),
        stop_after,
        init: None,
    }
}

#[test]
fn resume_matches_an_uninterrupted_run() {
    let ds = tiny("drawer", 2);
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let full = fit(&ds, &opts(a.path(), false, None), &mut |_| {}).unwrap();
    // 30 steps, then a resume: the checkpoint at step 20 is the latest
    // periodic one, plus the one written when the run stops at 30.
    fit(&ds, &opts(b.path(), false, Some(30)), &mut |_| {}).unwrap();
    let resumed = fit(&ds, &opts(b.path(), true, None), &mut |_| {}).unwrap();
    assert_eq!(full.iterations, 60);
    assert_eq!(resumed.iterations, 60);
    let ma = std::fs::read(a.path().join("model.ssm")).unwrap();
    let mb = std::fs::read(b.path().join("model.ssm")).unwrap();
    assert!(ma == mb, "resumed model differs from the uninterrupted one");
    assert_eq!(full.joints.len(), resumed.joints.len());
    for f in [
        "report.json",
        "curves.png",
        "train_log.jsonl",
        "config.json",
        "checkpoint.ssm",
    ] {
        assert!(b.path().join(f).is_file(), "{f} missing");
    }
    let log = std::fs::read_to_string(b.path().join("train_log.jsonl")).unwrap();
    let steps: Vec<u64> = log
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["step"]
                .as_u64()
                .unwrap()
        })
        .collect();
    assert_eq!(steps, vec![10, 20, 30, 40, 50, 60]);
}

#[test]
fn one_configuration_is_refused() {
    let mut ds = tiny("laptop", 2);
    ds.configurations.truncate(1);
    let err = Trainer::new(&ds, config()).err().unwrap().to_string();
    assert!(err.contains("at least 2"), "{err}");
}

#[test]
fn divergence_is_reported_with_step_and_group() {
    let ds = tiny("laptop", 2);
    let mut t = Trainer::new(&ds, config()).unwrap();
    t.step_once().unwrap();
    t.model.angles.raw[0] = f32::NAN;
    match t.step_once() {
        Err(TrainError::NonFinite { step, what, .. }) => {
            assert_eq!(step, 1);
            assert!(
                what.contains("joint angles") || what.contains("gradient"),
                "{what}"
            );
        }
        Err(e) => {
            // The renderer may reject the moved Gaussians first; it must
            // still say which step and which tensor.
            let m = e.to_string();
            assert!(m.contains("step 1") && m.contains("means"), "{m}");
        }
        Ok(_) => panic!("NaN went unnoticed"),
    }
}

#[test]
fn existing_run_is_not_overwritten_without_force() {
    let ds = tiny("drawer", 2);
    let a = tempfile::tempdir().unwrap();
    fit(&ds, &opts(a.path(), false, Some(20)), &mut |_| {}).unwrap();
    let mut o = opts(a.path(), false, None);
    o.force = false;
    let err = fit(&ds, &o, &mut |_| {}).err().unwrap().to_string();
    assert!(err.contains("--resume"), "{err}");
}
