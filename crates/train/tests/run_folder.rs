//! A run folder cannot be lost or silently wrong: a kill between the
//! writes of a checkpoint, a second fit into the same folder, a resume of
//! a finished run and a fit that ends showing nothing.

mod tiny;

use screwsplat_train::fit;
use std::path::Path;
use tiny::opts;

/// The drawer in two configurations.
fn tiny() -> screwsplat_data::Dataset {
    tiny::tiny("drawer", 2)
}

/// The message of a fit that must fail.
fn fit_error(ds: &screwsplat_data::Dataset, o: &screwsplat_train::FitOptions) -> String {
    match fit(ds, o, &mut |_| {}) {
        Ok(_) => panic!("the fit was expected to fail"),
        Err(e) => e.to_string(),
    }
}

fn optimizer_files(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.ends_with(".opt"))
        .collect();
    v.sort();
    v
}

#[test]
fn a_kill_between_the_checkpoint_writes_resumes_from_the_last_whole_pair() {
    let ds = tiny();
    let (a, b, c) = (
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
    );
    let full = fit(&ds, &opts(a.path(), false, None), &mut |_| {}).unwrap();
    fit(&ds, &opts(b.path(), false, Some(20)), &mut |_| {}).unwrap();
    // One optimiser state, the one the checkpoint names.
    assert_eq!(optimizer_files(b.path()), ["checkpoint-000000020.opt"]);
    // What a kill after the optimiser write of step 40 and before the
    // model's rename leaves: step 40's optimiser state beside step 20's
    // checkpoint.
    fit(&ds, &opts(c.path(), false, Some(40)), &mut |_| {}).unwrap();
    for name in optimizer_files(c.path()) {
        std::fs::copy(c.path().join(&name), b.path().join(&name)).unwrap();
    }
    let resumed = fit(&ds, &opts(b.path(), true, None), &mut |_| {}).unwrap();
    assert_eq!(resumed.joints, full.joints);
    let ma = std::fs::read(a.path().join("model.ssm")).unwrap();
    let mb = std::fs::read(b.path().join("model.ssm")).unwrap();
    assert!(
        ma == mb,
        "the resumed model differs from the uninterrupted one"
    );
    // The stray state went with the next checkpoint.
    assert_eq!(optimizer_files(b.path()), ["checkpoint-000000060.opt"]);

    // A pair that does not belong together (as an older version could
    // leave) is refused with the reason, not resumed.
    let d = tempfile::tempdir().unwrap();
    fit(&ds, &opts(d.path(), false, Some(20)), &mut |_| {}).unwrap();
    std::fs::copy(
        c.path().join("checkpoint-000000040.opt"),
        d.path().join("checkpoint-000000020.opt"),
    )
    .unwrap();
    let err = fit_error(&ds, &opts(d.path(), true, None));
    assert!(
        err.contains("checkpoint-000000020.opt") && err.contains("does not belong to"),
        "{err}"
    );
}

#[test]
fn a_second_fit_into_a_folder_in_use_is_refused_naming_the_holder() {
    let ds = tiny();
    let dir = tempfile::tempdir().unwrap();
    let (started_tx, started_rx) = std::sync::mpsc::channel();
    let (go_tx, go_rx) = std::sync::mpsc::channel::<()>();
    let (ds, dir_path) = (&ds, dir.path());
    std::thread::scope(|s| {
        let first = s.spawn(move || {
            let mut told = false;
            fit(ds, &opts(dir_path, false, Some(20)), &mut |_| {
                if !told {
                    told = true;
                    started_tx.send(()).unwrap();
                    go_rx.recv().unwrap();
                }
            })
        });
        started_rx.recv().unwrap();
        let err = fit_error(ds, &opts(dir_path, false, Some(20)));
        assert!(
            err.contains("in use by another fit")
                && err.contains(&format!("process {}", std::process::id())),
            "{err}"
        );
        go_tx.send(()).unwrap();
        first.join().unwrap().unwrap();
    });
    // Released with the fit: the folder can be resumed.
    fit(ds, &opts(dir.path(), true, Some(40)), &mut |_| {}).unwrap();
}

#[test]
fn any_run_file_marks_a_folder_as_taken() {
    let ds = tiny();
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("config.json"), b"{}").unwrap();
    let mut o = opts(dir.path(), false, Some(20));
    o.force = false;
    let err = fit_error(&ds, &o);
    assert!(
        err.contains("already holds a run") && err.contains("config.json"),
        "{err}"
    );
}

#[test]
fn resuming_a_finished_run_changes_nothing() {
    let ds = tiny();
    let dir = tempfile::tempdir().unwrap();
    let full = fit(&ds, &opts(dir.path(), false, None), &mut |_| {}).unwrap();
    let files = [
        "report.json",
        "model.ssm",
        "checkpoint.ssm",
        "train_log.jsonl",
    ];
    let before: Vec<Vec<u8>> = files
        .iter()
        .map(|f| std::fs::read(dir.path().join(f)).unwrap())
        .collect();
    let again = fit(&ds, &opts(dir.path(), true, None), &mut |_| {}).unwrap();
    assert_eq!(again.seconds, full.seconds);
    for (f, b) in files.iter().zip(&before) {
        assert_eq!(
            &std::fs::read(dir.path().join(f)).unwrap(),
            b,
            "{f} changed"
        );
    }
    assert!(screwsplat_train::run::is_finished(dir.path()));
    // What a writer killed mid-file leaves is cleared by the next fit.
    let stale = dir
        .path()
        .join(format!("{}k1ll3d", screwsplat_files::TEMP_PREFIX));
    std::fs::write(&stale, b"half a file").unwrap();
    fit(&ds, &opts(dir.path(), true, None), &mut |_| {}).unwrap();
    assert!(!stale.exists());
    let mut both = opts(dir.path(), true, None);
    both.force = true;
    let err = fit_error(&ds, &both);
    assert!(err.contains("give one of them"), "{err}");
}

#[test]
fn a_fit_that_ends_showing_nothing_is_an_error() {
    // Blank images: the best any model can do is the white background.
    let mut ds = tiny();
    for c in &mut ds.configurations {
        for f in &mut c.frames {
            for p in f.image.pixels_mut() {
                *p = image::Rgba([255, 255, 255, 255]);
            }
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let err = fit_error(&ds, &opts(dir.path(), false, None));
    assert!(
        err.contains("no visible Gaussian") || err.contains("no better than a blank white"),
        "{err}"
    );
    // The files are there to look at.
    assert!(dir.path().join("model.ssm").is_file());
}

#[test]
fn a_resume_with_other_images_or_other_settings_is_refused() {
    let ds = tiny();
    let dir = tempfile::tempdir().unwrap();
    fit(&ds, &opts(dir.path(), false, Some(20)), &mut |_| {}).unwrap();
    let mut other = ds.clone();
    other.configurations[1].frames[2]
        .image
        .put_pixel(5, 5, image::Rgba([1, 2, 3, 255]));
    let err = fit_error(&other, &opts(dir.path(), true, None));
    assert!(
        err.contains("made from other images") && err.contains("configuration 1"),
        "{err}"
    );
    // A damaged fingerprint is refused too, not skipped.
    let ckpt = dir.path().join("checkpoint.ssm");
    let (model, mut extra) = screwsplat_model::load_model(&ckpt).unwrap();
    let good = extra["dataset"].clone();
    extra["dataset"] = serde_json::json!("broken");
    screwsplat_model::save_model(&ckpt, &model, &extra).unwrap();
    let err = fit_error(&ds, &opts(dir.path(), true, None));
    assert!(err.contains("its dataset fingerprint"), "{err}");
    extra["dataset"] = good;
    screwsplat_model::save_model(&ckpt, &model, &extra).unwrap();
    // A setting given again with another value is refused; one left out
    // keeps the run's own.
    let mut o = opts(dir.path(), true, Some(40));
    o.config.beta = 0.5;
    o.given = vec!["beta".into()];
    let err = fit_error(&ds, &o);
    assert!(
        err.contains("--beta 0.5 differs from the run's 0.002"),
        "{err}"
    );
    o.given.clear();
    let rep = fit(&ds, &o, &mut |_| {}).unwrap();
    assert_eq!(rep.iterations, 40);
}

#[test]
fn the_proposals_are_made_once_kept_in_the_folder_and_reported() {
    let ds = tiny();
    let dir = tempfile::tempdir().unwrap();
    let mut heard = Vec::new();
    fit(&ds, &opts(dir.path(), false, Some(20)), &mut |s| {
        heard.push((s.proposing, s.fit_done, s.fit_total))
    })
    .unwrap();
    let path = dir.path().join("proposals.json");
    let made: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    // A fifth of the 60-step fit for each configuration's static fit.
    assert_eq!(made["splat_steps"], 12);
    // Progress tells of every step of both static fits, counted over the
    // two, before the first training step.
    let static_fits: Vec<_> = heard.iter().take_while(|h| h.0.is_some()).collect();
    assert_eq!(static_fits.len(), 24);
    for (n, h) in static_fits.iter().enumerate() {
        assert_eq!(**h, (Some((n / 12, 2)), n as u64 + 1, 24));
    }
    assert!(heard[24..].iter().all(|h| h.0.is_none()));
    assert_eq!(heard.len(), 24 + 20);
    // A resumed fit reads what the killed one made instead of making it
    // again, and the report carries it.
    let mut edited = made.clone();
    edited["note"] = "kept from the first fit".into();
    std::fs::write(&path, serde_json::to_vec(&edited).unwrap()).unwrap();
    let rep = fit(&ds, &opts(dir.path(), true, None), &mut |_| {}).unwrap();
    assert_eq!(rep.extra["proposals"]["note"], "kept from the first fit");
    // A damaged file is refused by a fit that needs it, naming it.
    let mut bad = made.clone();
    bad["items"] = serde_json::json!([{
        "kind": "revolute", "axis": [0.0, 0.0, 0.0], "point": [0.0, 0.0, 0.0],
        "values": [0.0, 1.0], "score": 1.0, "pair": [0, 1], "rms_voxels": 1.0
    }]);
    let run3 = tempfile::tempdir().unwrap();
    std::fs::write(
        run3.path().join("proposals.json"),
        serde_json::to_vec(&bad).unwrap(),
    )
    .unwrap();
    std::fs::write(
        run3.path().join("config.json"),
        serde_json::to_vec(&tiny::config()).unwrap(),
    )
    .unwrap();
    let err = fit_error(&ds, &opts(run3.path(), true, None));
    assert!(
        err.contains("proposals.json") && err.contains("zero axis"),
        "{err}"
    );
    // A fresh fit into the folder makes them again.
    let rep = fit(&ds, &opts(dir.path(), false, None), &mut |_| {}).unwrap();
    assert_eq!(rep.extra["proposals"]["note"], made["note"]);
}
