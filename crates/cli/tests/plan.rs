//! `screwsplat plan` on a hand-built model: the trajectory follows the
//! screw, and bad requests are refused with a message.

use screwsplat_math::Screw;
use screwsplat_math::glam::DVec3;
use screwsplat_model::{JointAngles, Model, ScrewPrimitive, Screws, save_model};
use screwsplat_train::RunReport;
use std::path::Path;
use std::process::Command;

fn screwsplat(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_screwsplat"))
        .args(args)
        .output()
        .expect("binary runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A box-shaped base and a lid hinged along y at x = -0.1, z = 0.05.
fn write_run(dir: &Path) -> Screw {
    let hinge = Screw::revolute(DVec3::Y, DVec3::new(-0.1, 0.0, 0.05));
    let mut m = Model::init(0, 0.2, 0, 0, 2, 1, 0);
    m.screws = Screws {
        items: vec![ScrewPrimitive::new(hinge, 0.95)],
    };
    m.angles = JointAngles::for_screws(2, &m.screws);
    m.angles.set_angle(1, 0, 0.8);
    let mut g = screwsplat_model::PartGaussians::empty(1, 2);
    for i in 0..20 {
        for k in 0..10 {
            let (x, y) = (-0.1 + 0.01 * i as f32, -0.05 + 0.01 * k as f32);
            g.push(
                [x, y, 0.0],
                [1.0, 0.0, 0.0, 0.0],
                [-4.5; 3],
                2.0,
                &[0.5; 3],
                &[5.0, -5.0],
            );
            g.push(
                [x, y, 0.06],
                [1.0, 0.0, 0.0, 0.0],
                [-4.5; 3],
                2.0,
                &[0.2; 3],
                &[-5.0, 5.0],
            );
        }
    }
    m.gaussians = g;
    save_model(&dir.join("model.ssm"), &m, &serde_json::json!({})).unwrap();
    let report = RunReport {
        format: "screwsplat-report/1".into(),
        joints: screwsplat_train::report::joints(&m, 0.1),
        configurations: vec!["0".into(), "1".into()],
        iterations: 0,
        seconds: 0.0,
        peak_memory_mib: 0.0,
        final_loss: 0.0,
        train_psnr: 0.0,
        gaussians: m.gaussians.len(),
        base_gaussians: 200,
        steps_per_second: Default::default(),
        threads: 1,
        dataset: "hand-built".into(),
        extra: serde_json::json!({}),
    };
    std::fs::write(
        dir.join("report.json"),
        serde_json::to_vec_pretty(&report).unwrap(),
    )
    .unwrap();
    hinge
}

#[test]
fn plan_follows_the_screw_and_refuses_bad_requests() {
    let dir = tempfile::tempdir().unwrap();
    let hinge = write_run(dir.path());
    let run = dir.path().to_str().unwrap();
    let out = dir.path().join("plan.json");
    let out_s = out.to_str().unwrap();
    let (ok, stdout, err) = screwsplat(&[
        "plan", run, "--joint", "0", "--from", "0", "--to", "0.5", "--out", out_s,
    ]);
    assert!(ok, "plan failed: {err}");
    assert!(stdout.contains("planned 20 waypoints"), "{stdout}");
    assert!(out.with_extension("png").is_file());
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    let wps = v["waypoints"].as_array().unwrap();
    assert_eq!(wps.len(), 20);
    let tip = |w: &serde_json::Value| {
        let t: Vec<f64> = w["tip"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        DVec3::new(t[0], t[1], t[2])
    };
    let value = |w: &serde_json::Value| w["screw_value"].as_f64().unwrap();
    let (first, last) = (&wps[0], &wps[19]);
    // The end is the start moved by the screw through the covered angle.
    let moved = hinge
        .exp(value(last) - value(first))
        .transform_point(tip(first));
    assert!(
        (moved - tip(last)).length() < 1e-9,
        "{moved} vs {}",
        tip(last)
    );
    assert!((value(last) - 0.5).abs() < 1e-12);
    // The affordance point lies on the lid, far from the hinge.
    let a: Vec<f64> = v["affordance"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert!((a[2] - 0.06).abs() < 1e-6 && a[0] > 0.05, "{a:?}");

    let (ok, _, err) = screwsplat(&[
        "plan", run, "--joint", "3", "--from", "0", "--to", "0.5", "--out", out_s,
    ]);
    assert!(!ok && err.contains("joint 3 does not exist"), "{err}");
    let (ok, _, err) = screwsplat(&[
        "plan",
        run,
        "--joint",
        "0",
        "--from",
        "0",
        "--to",
        "0.5",
        "--base-pose",
        "5,0,0",
        "--out",
        out_s,
    ]);
    assert!(!ok && err.contains("unreachable"), "{err}");
    let (ok, _, err) = screwsplat(&[
        "plan",
        run,
        "--joint",
        "0",
        "--from",
        "0",
        "--to",
        "0.5",
        "--base-pose",
        "1,2",
        "--out",
        out_s,
    ]);
    assert!(!ok && err.contains("--base-pose"), "{err}");
}
