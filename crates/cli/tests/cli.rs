//! The binary end to end: `synth` then `info`, and clear errors.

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

fn synth_and_info(object: &str, joint_count: usize, kinds: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ds");
    let out_s = out.to_str().unwrap();
    let (ok, _, err) = screwsplat(&[
        "synth", object, "--out", out_s, "--width", "64", "--height", "48", "--quiet",
    ]);
    assert!(ok, "synth {object} failed: {err}");
    assert!(out.join("contact_sheet.png").is_file());
    assert!(out.join("train/0/transforms.json").is_file());
    let (ok, info, err) = screwsplat(&["info", out_s]);
    assert!(ok, "info failed: {err}");
    assert!(
        info.contains("training configurations: 5 (240 views)"),
        "{info}"
    );
    assert!(info.contains("48 views, 64x48"), "{info}");
    assert!(
        info.contains(&format!("ground-truth joints: {joint_count}")),
        "{info}"
    );
    for kind in kinds {
        assert!(info.contains(kind), "{info}");
    }
    // A second synth into the same folder is refused without --force.
    let (ok, _, err) = screwsplat(&["synth", object, "--out", out_s, "--quiet"]);
    assert!(!ok && err.contains("--force"), "{err}");
}

#[test]
fn synth_builtins() {
    synth_and_info("laptop", 1, &["revolute"]);
    synth_and_info("drawer", 1, &["prismatic"]);
    synth_and_info("storage-3", 3, &["revolute", "prismatic"]);
}

#[test]
#[cfg_attr(
    shared_missing,
    ignore = "needs the sample data in ../shared beside the repository"
)]
fn synth_partnet_storage() {
    let urdf = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/partnet-mobility/storage-40147/mobility.urdf"
    );
    assert!(
        Path::new(urdf).exists(),
        "this test needs {urdf}, which is missing"
    );
    synth_and_info(urdf, 2, &["revolute", "prismatic"]);
}

#[test]
fn errors_are_clear() {
    let (ok, _, err) = screwsplat(&["info", "/no/such/dataset"]);
    assert!(!ok && err.contains("/no/such/dataset"), "{err}");
    let (ok, _, err) = screwsplat(&["synth", "teapot", "--out", "x"]);
    assert!(!ok && err.contains("laptop"), "{err}");
    // Out-of-range counts are refused by the parser, naming the range,
    // before any work: none is clamped in silence.
    for (args, expect) in [
        (
            &["synth", "laptop", "--out", "x", "--views", "0"][..],
            "0 is outside 1..=48",
        ),
        (
            &["synth", "laptop", "--out", "x", "--views", "100"],
            "100 is outside 1..=48",
        ),
        (
            &["synth", "laptop", "--out", "x", "--supersample", "2"],
            "must be odd",
        ),
        (
            &["synth", "laptop", "--out", "x", "--width", "0"],
            "0 is outside 1..=16384",
        ),
        (&["--threads", "10000", "info", "x"], "per core"),
        (
            &[
                "plan",
                "r",
                "--joint",
                "0",
                "--from",
                "0",
                "--to",
                "1",
                "--out",
                "p.json",
                "--waypoints",
                "0",
            ],
            "0 is outside 2..=100000",
        ),
        (
            &["render", "r", "--gif", "a.gif", "--all", "--frames", "0"],
            "0 is outside 2..=10000",
        ),
        (
            &["eval", "r", "--gt", "d", "--mesh-width", "0"],
            "0 is outside 1..=16384",
        ),
        (
            &["export", "r", "--meshes", "m", "--mesh-height", "0"],
            "0 is outside 1..=16384",
        ),
        (
            &[
                "goal",
                "r",
                "--prompt",
                "open",
                "--clip-weights",
                "w",
                "--out",
                "g.json",
                "--calls",
                "0",
            ],
            "0 is outside 1..=100000",
        ),
    ] {
        let (ok, _, err) = screwsplat(args);
        assert!(!ok && err.contains(expect), "{args:?}: {err}");
    }
    let (ok, _, err) = screwsplat(&[
        "estimate",
        "r",
        "--images",
        "i",
        "--calls",
        "5",
        "--initial",
        "6",
    ]);
    assert!(
        !ok && err.contains("--initial 6 is more than --calls 5"),
        "{err}"
    );
    // An --out that cannot be written is refused before any work (here,
    // before the run is even read).
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("a_file");
    std::fs::write(&file, b"x").unwrap();
    let out = file.join("result.json");
    for cmd in ["estimate", "eval", "plan"] {
        let mut args = vec![cmd, "/no/such/run", "--out", out.to_str().unwrap()];
        args.extend(match cmd {
            "estimate" => &["--images", "/no/such/images"][..],
            "eval" => &["--gt", "/no/such/dataset"],
            _ => &["--joint", "0", "--from", "0", "--to", "1"],
        });
        let (ok, _, err) = screwsplat(&args);
        assert!(
            !ok && err.contains("--out") && err.contains("cannot create the folder of"),
            "{cmd}: {err}"
        );
    }
    // Every number flag of a fit is checked when parsed, before any work.
    for (flag, bad) in [
        ("--refit-steps", "100001"),
        ("--split-gain", "-1"),
        ("--beta", "nan"),
        ("--min-confidence", "1.5"),
        ("--lambda-dssim", "2"),
        ("--sh-degree", "4"),
        ("--iterations", "0"),
        ("--motion-lr-scale", "0"),
        ("--scene-extent", "-1"),
        ("--fold-tolerance", "inf"),
        ("--min-range-revolute", "-0.1"),
    ] {
        let arg = format!("{flag}={bad}");
        let (ok, _, err) = screwsplat(&["fit", "/no/such/dataset", "--out", "x", &arg]);
        assert!(
            !ok && err.contains(flag) && err.contains(bad),
            "{flag} {bad}: {err}"
        );
    }
}

#[test]
fn help_lists_subcommands() {
    let (ok, out, _) = screwsplat(&["--help"]);
    assert!(ok);
    for c in ["demo", "synth", "info", "objects"] {
        assert!(out.contains(c), "{out}");
    }
    let (ok, out, _) = screwsplat(&["objects"]);
    assert!(
        ok && out.contains("storage-3") && out.contains("fridge"),
        "{out}"
    );
}

/// `bench` over variants and seeds: one run per object, variant and seed,
/// and one table with a row for each and a summary over the seeds.
#[test]
fn bench_runs_every_variant_and_seed_into_one_table() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    let (ok, _, err) = screwsplat(&[
        "synth",
        "drawer",
        "--out",
        &p("ds"),
        "--width",
        "32",
        "--height",
        "24",
        "--views",
        "12",
        "--samples",
        "64",
        "--configs",
        "3",
        "--quiet",
    ]);
    assert!(ok, "synth failed: {err}");
    let (ok, out, err) = screwsplat(&[
        "bench",
        "--suite",
        &p("ds"),
        "--variants",
        "all",
        "k2:0,2",
        "views:4@0",
        "--seeds",
        "0",
        "1",
        "--out",
        &p("bench"),
        "--iterations",
        "60",
        "--fold-tolerance",
        "0",
        // The tiny schedule of the train crate's tests, with few screws
        // and no opacity reset, so that 60 steps fit something (a fit that
        // ends empty is an error).
        "--densify-from",
        "2000",
        "--densify-every",
        "1000",
        "--reinit-at",
        "10000",
        "--screw-prune-at",
        "20000",
        "--revolute-screws",
        "1",
        "--prismatic-screws",
        "1",
        "--starts",
        "1",
        "--init-extent",
        "0.25",
        "--opacity-reset-every",
        "1000000",
        "--no-geometry",
        "--quiet",
    ]);
    assert!(ok, "bench failed: {err}\n{out}");
    let table = std::fs::read_to_string(dir.path().join("bench/table.md")).unwrap();
    for (variant, tag) in [
        ("all", ""),
        ("k2:0,2", ".k2-0-2"),
        ("views:4@0", ".views4-az0"),
    ] {
        for seed in [0, 1] {
            let row = format!("| ds | {variant} | {seed} |");
            assert!(table.contains(&row), "{row} missing:\n{table}");
            let run = dir.path().join(format!("bench/runs/ds{tag}.seed{seed}"));
            assert!(run.join("report.json").is_file(), "{}", run.display());
        }
        assert!(table.contains(&format!("| ds | {variant} | ")), "{table}");
    }
    assert!(table.contains("## Over seeds"), "{table}");
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("bench/table.json")).unwrap())
            .unwrap();
    let rows = json["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 6);
    assert!(
        rows.iter()
            .any(|r| r["variant"] == "k2:0,2" && r["seed"] == 1)
    );
    // The two-configuration variant was fitted on two configurations.
    let rep: serde_json::Value = serde_json::from_slice(
        &std::fs::read(dir.path().join("bench/runs/ds.k2-0-2.seed0/report.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(rep["configurations"].as_array().unwrap().len(), 2);
    // A bad variant is refused before anything runs.
    let (ok, _, err) = screwsplat(&[
        "bench",
        "--suite",
        &p("ds"),
        "--variants",
        "k2:0",
        "--out",
        &p("b2"),
    ]);
    assert!(!ok && err.contains("variant"), "{err}");
}

#[test]
fn splat_fits_one_configuration_holds_out_views_and_writes_a_ply() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dir.path().join("ds");
    let ds_s = ds.to_str().unwrap();
    let (ok, _, err) = screwsplat(&[
        "synth", "laptop", "--out", ds_s, "--width", "64", "--height", "48", "--quiet",
    ]);
    assert!(ok, "synth failed: {err}");
    let run = dir.path().join("run");
    let run_s = run.to_str().unwrap();
    let fit = |extra: &[&str]| {
        let mut args = vec![
            "splat",
            ds_s,
            "--out",
            run_s,
            "--iterations",
            "300",
            "--densify-from",
            "50",
            "--densify-until",
            "250",
            "--densify-every",
            "50",
            "--threads",
            "2",
            "--quiet",
        ];
        args.extend_from_slice(extra);
        screwsplat(&args)
    };
    let (ok, out, err) = fit(&["--config", "2"]);
    assert!(ok, "splat failed: {err}");
    assert!(out.contains("held-out views (6)"), "{out}");
    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("report.json")).unwrap()).unwrap();
    let st = &rep["extra"]["static"];
    assert_eq!(st["configuration"], "train/2", "{st}");
    assert_eq!(
        (st["train_views"].as_u64(), st["test_views"].as_u64()),
        (Some(42), Some(6))
    );
    let psnr = st["test_psnr_db"].as_f64().unwrap();
    // White alone scores about 14 dB on these views.
    assert!(psnr > 22.0, "held-out PSNR {psnr}");
    assert_eq!(rep["joints"].as_array().map(Vec::len), Some(0));
    assert_eq!(rep["iterations"], 300);
    let schedule = &rep["extra"]["schedule"];
    assert!(
        schedule["reinit_at"].as_array().unwrap().is_empty(),
        "{schedule}"
    );
    assert_eq!(schedule["densify_until"], 250, "absolute steps: {schedule}");
    let ply = std::fs::read(run.join("point_cloud.ply")).unwrap();
    let end = ply
        .windows(10)
        .position(|w| w == b"end_header")
        .expect("a PLY header");
    let head = String::from_utf8_lossy(&ply[..end]).into_owned();
    let n: usize = head
        .lines()
        .find_map(|l| l.strip_prefix("element vertex "))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or(0);
    assert!(head.starts_with("ply\n") && n > 50, "{head}");
    assert!(head.contains("property float f_dc_0") && head.contains("property float rot_3"));

    // The PLY measured as it is scores what the run measured.
    let ply_s = run.join("point_cloud.ply");
    let (ok, out, err) = screwsplat(&[
        "splat",
        ds_s,
        "--config",
        "2",
        "--out",
        run_s,
        "--iterations",
        "0",
        "--init-ply",
        ply_s.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let again: f64 = out
        .split("PSNR ")
        .nth(1)
        .and_then(|t| t.split(" dB").next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no PSNR in {out}"));
    assert!((again - psnr).abs() < 0.01, "{again} against {psnr}");
    let (ok, _, err) = screwsplat(&["splat", ds_s, "--out", run_s, "--iterations", "0"]);
    assert!(!ok && err.contains("give --init-ply"), "{err}");

    // The folder holds a run: neither a silent restart nor another split.
    let (ok, _, err) = fit(&["--config", "2"]);
    assert!(!ok && err.contains("already holds a run"), "{err}");
    let (ok, _, err) = fit(&["--config", "1", "--resume"]);
    assert!(!ok && err.contains("keeps its views"), "{err}");
    let (ok, out, err) = fit(&["--config", "2", "--resume"]);
    assert!(ok && out.contains("held-out views (6)"), "{out}{err}");
    let (ok, _, err) = fit(&["--config", "9", "--force"]);
    assert!(!ok && err.contains("5 configurations"), "{err}");
    let (ok, _, err) = fit(&["--config", "drawer", "--force"]);
    assert!(
        !ok && err.contains("no configuration of that name"),
        "{err}"
    );
    let (ok, _, err) = fit(&["--test-every", "1", "--force"]);
    assert!(!ok && err.contains("leaves no training view"), "{err}");
}

#[path = "../../data/tests/colmap/pycolmap.rs"]
mod pycolmap;

#[test]
fn a_colmap_capture_is_described_and_fitted_from_its_points() {
    if !pycolmap::available("a_colmap_capture_is_described_and_fitted_from_its_points") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let synth = dir.path().join("synth");
    let (ok, _, err) = screwsplat(&[
        "synth",
        "laptop",
        "--out",
        synth.to_str().unwrap(),
        "--width",
        "32",
        "--height",
        "24",
        "--views",
        "8",
        "--configs",
        "2",
        "-q",
    ]);
    assert!(ok, "{err}");
    // The synthetic laptop as a COLMAP capture: its cameras, its images in
    // a folder per configuration and its surface as points3D.
    let ds = screwsplat_data::read_dataset(&synth).unwrap();
    let root = dir.path().join("capture");
    let k = ds.configurations[0].frames[0].camera.intrinsics;
    let mut images = Vec::new();
    for (ci, c) in ds.configurations.iter().enumerate() {
        for f in &c.frames {
            let name = format!("state_{ci}/{}.png", f.name);
            let p = root.join("images").join(&name);
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            f.image.save(&p).unwrap();
            let pose = f.camera.world_to_camera;
            let q = screwsplat_math::glam::DQuat::from_mat3(&pose.rotation);
            images.push(format!(
                r#"{{"id": {}, "camera_id": 1, "name": "{name}", "qvec": [{}, {}, {}, {}], "tvec": [{}, {}, {}]}}"#,
                images.len() + 1,
                q.w,
                q.x,
                q.y,
                q.z,
                pose.translation.x,
                pose.translation.y,
                pose.translation.z
            ));
        }
    }
    let points: Vec<String> = ds.ground_truth.as_ref().unwrap().samples[0]
        .points
        .iter()
        .take(300)
        .map(|p| {
            format!(
                r#"{{"xyz": [{}, {}, {}], "rgb": [128, 128, 128]}}"#,
                p.x, p.y, p.z
            )
        })
        .collect();
    let spec = format!(
        r#"{{"cameras": [{{"id": 1, "model": "PINHOLE", "width": {}, "height": {}, "params": [{}, {}, {}, {}]}}], "images": [{}], "points": [{}]}}"#,
        k.width,
        k.height,
        k.fx,
        k.fy,
        k.cx,
        k.cy,
        images.join(","),
        points.join(",")
    );
    let written = dir.path().join("written");
    pycolmap::write_model(&spec, &written);
    std::fs::rename(written.join("text"), root.join("sparse")).unwrap();

    let (ok, out, err) = screwsplat(&["info", root.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(
        out.contains("format: colmap") && out.contains("normalised from the capture"),
        "{out}"
    );
    assert!(
        out.contains("state_0: 8 views") && out.contains("state_1: 8 views"),
        "{out}"
    );

    // --init-points needs a COLMAP model, and is not --init-ply.
    let run = dir.path().join("run");
    let (ok, _, err) = screwsplat(&[
        "fit",
        synth.to_str().unwrap(),
        "--init-points",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("not a COLMAP dataset"), "{err}");
    let (ok, _, err) = screwsplat(&[
        "fit",
        root.to_str().unwrap(),
        "--init-points",
        "--init-ply",
        "x.ply",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("--init-ply"), "{err}");
    let (ok, _, err) = screwsplat(&[
        "fit",
        root.to_str().unwrap(),
        "--init-points",
        "--iterations",
        "200",
        "--revolute-screws",
        "1",
        "--prismatic-screws",
        "1",
        "--starts",
        "1",
        "--propose-screws",
        "false",
        "--out",
        run.to_str().unwrap(),
        "-q",
    ]);
    assert!(ok, "{err}");
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("report.json")).unwrap()).unwrap();
    assert!(
        report["capture"]["scale"].as_f64().unwrap() > 0.0,
        "{report}"
    );
    // The fit started from the 300 points, not from the 10,000 random
    // Gaussians of a fresh start: at the first record, a few densification
    // steps later, it holds a few hundred.
    let log = std::fs::read_to_string(run.join("train_log.jsonl")).unwrap();
    let first: serde_json::Value = serde_json::from_str(log.lines().next().unwrap()).unwrap();
    let n = first["gaussians"].as_u64().unwrap();
    assert!((300..2000).contains(&n), "{first}");
}
