//! Fits on tiny synthetic data: resuming reproduces an uninterrupted run,
//! bad input and divergence are reported.

mod tiny;

use screwsplat_train::{FitOptions, TrainError, Trainer, fit};
use tiny::{config, opts, tiny};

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

/// The tiny schedule with the opacity resets moved past the comparison at
/// step 30 (on the losses of steps 28 to 30), so that the starts render
/// something there; every step is logged.
fn starts_opts(dir: &std::path::Path, resume: bool, stop_after: Option<u64>) -> FitOptions {
    let mut o = opts(dir, resume, stop_after);
    o.config.starts = 3;
    o.config.densify_from = 16_000;
    o.config.opacity_reset_every = 1_000_000;
    o.config.log_every = 1;
    o
}

/// Start `i`'s logged training losses of steps `from..=to`.
fn start_losses(run: &std::path::Path, i: usize, from: u64, to: u64) -> Vec<f64> {
    let log = run
        .join("starts")
        .join(i.to_string())
        .join("train_log.jsonl");
    std::fs::read_to_string(log)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|r| r["step"].as_u64().is_some_and(|s| (from..=to).contains(&s)))
        .map(|r| r["loss"].as_f64().unwrap())
        .collect()
}

fn starts_of(rep: &screwsplat_run::RunReport) -> (Vec<u64>, Vec<f64>, u64) {
    let s = &rep.extra["starts"];
    let seeds = s["seeds"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    let losses = s["losses"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    (seeds, losses, s["chosen"].as_u64().unwrap())
}

#[test]
fn the_start_with_the_lowest_loss_goes_on_as_a_single_start_of_its_seed_would() {
    let ds = tiny("drawer", 2);
    let a = tempfile::tempdir().unwrap();
    let rep = fit(&ds, &starts_opts(a.path(), false, None), &mut |_| {}).unwrap();
    let (seeds, losses, chosen) = starts_of(&rep);
    assert_eq!(seeds.len(), 3);
    assert_eq!(seeds[0], config().seed, "start 0 keeps the fit's seed");
    assert!(seeds[1] != seeds[0] && seeds[2] != seeds[0] && seeds[1] != seeds[2]);
    let best = losses.iter().cloned().fold(f64::INFINITY, f64::min);
    assert_eq!(losses[chosen as usize], best, "{losses:?}");
    // Each start is judged by its mean training loss of steps 28 to 30.
    for (i, &l) in losses.iter().enumerate() {
        let logged = start_losses(a.path(), i, 28, 30);
        assert_eq!(logged.len(), 3, "start {i}");
        let mean = logged.iter().sum::<f64>() / 3.0;
        assert!(
            (l - mean).abs() <= 1e-6 * mean,
            "start {i}: {l} against {mean}"
        );
    }
    assert!(
        losses.iter().any(|&l| l != best),
        "the starts differ: {losses:?}"
    );
    for i in 0..3 {
        let d = a.path().join("starts").join(i.to_string());
        assert!(
            d.join("train_log.jsonl").is_file(),
            "start {i} keeps its log"
        );
        assert!(
            !d.join("checkpoint.ssm").exists(),
            "start {i}'s checkpoint is gone"
        );
    }
    // One start seeded as the chosen one is the same run, step for step.
    let b = tempfile::tempdir().unwrap();
    let mut one = starts_opts(b.path(), false, None);
    one.config.starts = 1;
    one.config.seed = seeds[chosen as usize];
    let single = fit(&ds, &one, &mut |_| {}).unwrap();
    assert!(single.extra["starts"].is_null());
    let ma = std::fs::read(a.path().join("model.ssm")).unwrap();
    let mb = std::fs::read(b.path().join("model.ssm")).unwrap();
    assert!(
        ma == mb,
        "the chosen start did not continue as its single-start run"
    );
    assert_eq!(
        std::fs::read_to_string(a.path().join("train_log.jsonl"))
            .unwrap()
            .lines()
            .count(),
        std::fs::read_to_string(b.path().join("train_log.jsonl"))
            .unwrap()
            .lines()
            .count()
    );
}

#[test]
fn a_fit_stopped_among_its_starts_resumes_to_the_same_model() {
    let ds = tiny("drawer", 2);
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let full = fit(&ds, &starts_opts(a.path(), false, None), &mut |_| {}).unwrap();
    // Stops start 0 at step 29 of 30, inside the steps it is judged on;
    // the resume finishes it, trains the other two and goes on with the
    // chosen one.
    fit(&ds, &starts_opts(b.path(), false, Some(29)), &mut |_| {}).unwrap();
    assert!(b.path().join("starts/0/checkpoint.ssm").is_file());
    assert!(!b.path().join("checkpoint.ssm").exists());
    let resumed = fit(&ds, &starts_opts(b.path(), true, None), &mut |_| {}).unwrap();
    assert_eq!(starts_of(&full), starts_of(&resumed));
    let ma = std::fs::read(a.path().join("model.ssm")).unwrap();
    let mb = std::fs::read(b.path().join("model.ssm")).unwrap();
    assert!(ma == mb, "resumed model differs from the uninterrupted one");
    // Without --resume or --force the starts are not overwritten either.
    let c = tempfile::tempdir().unwrap();
    fit(&ds, &starts_opts(c.path(), false, Some(20)), &mut |_| {}).unwrap();
    let mut o = starts_opts(c.path(), false, None);
    o.force = false;
    let err = fit(&ds, &o, &mut |_| {}).err().unwrap().to_string();
    assert!(err.contains("--resume"), "{err}");
}

#[test]
fn a_damaged_record_in_a_start_checkpoint_is_refused() {
    let ds = tiny("drawer", 2);
    for (key, bad) in [
        ("select_window", serde_json::json!(["much", 2])),
        ("starts", serde_json::json!({"chosen": "one"})),
        ("folds", serde_json::json!({"kept_costs": "cheap"})),
        ("audited", serde_json::json!([1, 2])),
        ("step", serde_json::json!(-3)),
        ("seconds", serde_json::json!("long")),
        ("start", serde_json::json!("first")),
        ("select_loss", serde_json::json!([0.1])),
    ] {
        let d = tempfile::tempdir().unwrap();
        fit(&ds, &starts_opts(d.path(), false, Some(29)), &mut |_| {}).unwrap();
        let ckpt = d.path().join("starts/0/checkpoint.ssm");
        let (model, mut extra) = screwsplat_model::load_model(&ckpt).unwrap();
        extra[key] = bad;
        screwsplat_model::save_model(&ckpt, &model, &extra).unwrap();
        let before = std::fs::read(&ckpt).unwrap();
        let err = fit(&ds, &starts_opts(d.path(), true, None), &mut |_| {})
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("checkpoint.ssm"), "{key}: {err}");
        let expected = match key {
            "starts" => "record of the starts",
            "select_window" => "comparison window",
            "step" => "not a step count",
            _ => key,
        };
        assert!(err.contains(expected), "{key}: {err}");
        assert_eq!(std::fs::read(&ckpt).unwrap(), before, "{key}: kept intact");
    }
}
