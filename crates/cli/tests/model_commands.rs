//! `plan`, `estimate` and `render` on a hand-built model: the trajectory
//! follows the screw, the estimate finds the rendered state, the images are
//! written, and bad requests are refused with a message.

use screwsplat_math::Screw;
use screwsplat_math::glam::DVec3;
use screwsplat_model::{JointAngles, Model, ScrewPrimitive, Screws, save_model};
use screwsplat_run::RunReport;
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
        joints: screwsplat_run::joints(&m, 0.1),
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
        capture: None,
        capture_joints: Vec::new(),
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
    // Outside the recovered limits [0, 0.8] only on request.
    let (ok, _, err) = screwsplat(&[
        "plan", run, "--joint", "0", "--from", "0", "--to", "1.5", "--out", out_s,
    ]);
    assert!(
        !ok && err.contains("--to 1.5 lies outside joint 0's recovered limits [0.0000, 0.8000]")
            && err.contains("--allow-outside-limits"),
        "{err}"
    );
    // The picture goes beside the JSON, never over it.
    let png = dir.path().join("plan.png");
    let (ok, _, err) = screwsplat(&[
        "plan",
        run,
        "--joint",
        "0",
        "--from",
        "0",
        "--to",
        "0.5",
        "--out",
        png.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("give a .json name"), "{err}");
}

/// Renders the hand-built model with its lid at `value` from a few rig
/// cameras and writes them as a one-configuration dataset.
fn write_views(run: &Path, value: f64, out: &Path) {
    use screwsplat_data::{Configuration, Dataset, Format, WriteMeta, write_dataset};
    let frames = rendered_views(run, value, &RIG_VIEWS);
    let ds = Dataset {
        source: out.to_path_buf(),
        format: Format::Memory,
        configurations: vec![Configuration {
            name: "0".into(),
            values: None,
            frames,
        }],
        eval: Vec::new(),
        ground_truth: None,
        capture: None,
        left_out: Vec::new(),
    };
    let meta = WriteMeta {
        object: "hand-built".into(),
        placement: serde_json::json!({}),
        extra: serde_json::json!({}),
        overwrite: true,
    };
    write_dataset(&ds, out, &meta).unwrap();
}

/// Eight cameras of the paper's rig (of 48), in opposite pairs.
const RIG_VIEWS: [isize; 8] = [0, 6, 12, 18, 24, 30, 36, 42];

/// The hand-built model with its lid at `value`, seen by the rig cameras
/// `views` (`-i`: camera `i` moved twice as far from the object).
fn rendered_views(run: &Path, value: f64, views: &[isize]) -> Vec<screwsplat_data::Frame> {
    use screwsplat_data::Frame;
    use screwsplat_model::{ReplicateOptions, load_model, replicate};
    use screwsplat_render::{CpuBackend, RasterBackend, RasterConfig};
    let (m, _) = load_model(&run.join("model.ssm")).unwrap();
    let mut angles = JointAngles::new(1, &m.screws.kinds());
    angles.set_angle(0, 0, value);
    let opts = ReplicateOptions {
        active_gamma: 0.1,
        min_alpha: 1.0 / 255.0,
        sh_degree: 0,
    };
    let (g, _, _) = replicate(&m.gaussians, &m.screws, &angles, 0, &opts);
    let cfg = RasterConfig {
        background: [1.0; 3],
        ..RasterConfig::default()
    };
    let rig = screwsplat_math::paper_rig(64, 48);
    views
        .iter()
        .map(|&v| {
            // A negative index is that camera twice as far from the object.
            let mut cam = rig[v.unsigned_abs()];
            if v < 0 {
                cam.world_to_camera.translation *= 2.0;
            }
            let rgb = CpuBackend.forward(&g, &cam, &cfg).unwrap().images.rgb;
            let img = image::RgbaImage::from_fn(64, 48, |x, y| {
                let i = ((y * 64 + x) * 3) as usize;
                let c = |k: usize| (rgb[i + k].clamp(0.0, 1.0) * 255.0).round() as u8;
                image::Rgba([c(0), c(1), c(2), 255])
            });
            Frame {
                name: format!("view_{v:02}"),
                camera: cam,
                image: img,
                mask: None,
                depth: None,
                segmentation: None,
            }
        })
        .collect()
}

/// Runs `estimate` on `run` with `args` after the run, writing `out`, and
/// gives the first joint's value and the command's output.
fn estimated(run: &Path, args: &[&str], out: &Path) -> (f64, serde_json::Value, String) {
    let mut all = vec!["estimate", run.to_str().unwrap()];
    all.extend_from_slice(args);
    all.extend(["--out", out.to_str().unwrap()]);
    let (ok, stdout, err) = screwsplat(&all);
    assert!(ok, "estimate {args:?} failed: {err}");
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(out).unwrap()).unwrap();
    (v["angles"][0].as_f64().unwrap(), v, stdout)
}

#[test]
fn estimate_recovers_the_value_of_new_views() {
    let dir = tempfile::tempdir().unwrap();
    write_run(dir.path());
    let views = dir.path().join("views");
    write_views(dir.path(), 0.5, &views);
    let out = dir.path().join("estimate.json");
    let images = views.to_str().unwrap();
    let (got, _, stdout) = estimated(dir.path(), &["--images", images], &out);
    assert!(
        (got - 0.5).abs() < 2f64.to_radians(),
        "estimated {got} rad, true 0.5 rad\n{stdout}"
    );
    let (ok, _, err) = screwsplat(&[
        "estimate",
        dir.path().to_str().unwrap(),
        "--images",
        views.to_str().unwrap(),
        "--config",
        "4",
    ]);
    assert!(!ok && err.contains("--config 4 does not exist"), "{err}");
    // At half the size, as after `fit --downscale 2`: 32x24 images of a
    // box a fifth of the view across pin the lid less well.
    let (half, _, stdout) = estimated(dir.path(), &["--images", images, "--downscale", "2"], &out);
    assert!(
        (half - 0.5).abs() < 5f64.to_radians(),
        "estimated {half} rad at half size, true 0.5 rad\n{stdout}"
    );
    let (ok, _, err) = screwsplat(&[
        "estimate",
        dir.path().to_str().unwrap(),
        "--images",
        views.to_str().unwrap(),
        "--downscale",
        "0",
    ]);
    assert!(!ok && err.contains("--downscale"), "{err}");
}

/// Writes a COLMAP text model of `photos` (capture-frame poses and
/// images, named `<configuration>/<view>.png`) under `root`.
fn write_colmap(root: &Path, photos: &[(String, screwsplat_math::Rigid, image::RgbaImage)]) {
    use std::fmt::Write as _;
    let k = screwsplat_math::paper_rig(64, 48)[0].intrinsics;
    std::fs::create_dir_all(root.join("sparse/0")).unwrap();
    std::fs::write(
        root.join("sparse/0/cameras.txt"),
        format!("1 PINHOLE 64 48 {} {} {} {}\n", k.fx, k.fy, k.cx, k.cy),
    )
    .unwrap();
    let mut images = String::new();
    for (i, (name, pose, img)) in photos.iter().enumerate() {
        let q = screwsplat_math::glam::DQuat::from_mat3(&pose.rotation);
        let t = pose.translation;
        let _ = writeln!(
            images,
            "{} {} {} {} {} {} {} {} 1 {name}\n",
            i + 1,
            q.w,
            q.x,
            q.y,
            q.z,
            t.x,
            t.y,
            t.z
        );
        let p = root.join("images").join(name);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        img.save(&p).unwrap();
    }
    std::fs::write(root.join("sparse/0/images.txt"), images).unwrap();
    std::fs::write(root.join("sparse/0/points3D.txt"), "").unwrap();
}

#[test]
fn estimate_on_a_capture_takes_new_photos_into_the_fits_frame() {
    use screwsplat_math::glam::DMat3;
    use screwsplat_math::{CaptureFrame, Rigid};
    let dir = tempfile::tempdir().unwrap();
    write_run(dir.path());
    // The capture: COLMAP's frame tilted, moved and at twice the scene's
    // scale. The fit's frame is the normalisation of its training photos,
    // which gives this one back: the eight rig views come in opposite
    // pairs looking at the origin, and the tilt is the shortest turn of
    // their mean up to z, as the normalisation picks it.
    let tilt = DVec3::new(0.3, -0.5, 0.8).normalize();
    let colmap = CaptureFrame {
        scale: 0.5,
        rotation: DMat3::from_quat(screwsplat_math::glam::DQuat::from_rotation_arc(
            tilt,
            DVec3::Z,
        )),
        centre: DVec3::new(3.0, -1.0, 2.0),
    };
    let shot = |value: f64, config: &str, other: &CaptureFrame, views: &[isize]| {
        rendered_views(dir.path(), value, views)
            .into_iter()
            .map(|f| {
                (
                    format!("{config}/{}.png", f.name),
                    other.pose_from(&f.camera.world_to_camera),
                    f.image,
                )
            })
            .collect::<Vec<(String, Rigid, image::RgbaImage)>>()
    };
    let training: Vec<_> = [
        shot(0.0, "0", &colmap, &RIG_VIEWS),
        shot(0.8, "1", &colmap, &RIG_VIEWS),
    ]
    .concat();
    // The new photos from other cameras, on one side and twice as far
    // away: with them the reader's own normalisation is not the fit's frame.
    let new_views = [-1, -14, -27, -40, -3, -16];
    let poses: Vec<Rigid> = training.iter().map(|p| p.1).collect();
    let fit_frame = screwsplat_data::colmap::normalisation(&poses).unwrap();
    assert!((fit_frame.centre - colmap.centre).length() < 1e-9);
    assert!((fit_frame.scale - colmap.scale).abs() < 1e-9);
    assert!((fit_frame.rotation * DVec3::X - colmap.rotation * DVec3::X).length() < 1e-9);
    let report_path = dir.path().join("report.json");
    let mut report: RunReport =
        serde_json::from_slice(&std::fs::read(&report_path).unwrap()).unwrap();
    report.set_capture(Some(fit_frame));
    std::fs::write(&report_path, serde_json::to_vec_pretty(&report).unwrap()).unwrap();

    // New photos with the lid at 0.5, registered with the fit's photos.
    let same = dir.path().join("same");
    write_colmap(
        &same,
        &[training.clone(), shot(0.5, "now", &colmap, &new_views)].concat(),
    );
    let out = dir.path().join("estimate.json");
    let run = dir.path().to_str().unwrap();
    let (got, v, stdout) = estimated(
        dir.path(),
        &["--images", same.to_str().unwrap(), "--config", "now"],
        &out,
    );
    assert!(
        (got - 0.5).abs() < 0.5f64.to_radians(),
        "estimated {got} rad, true 0.5 rad\n{stdout}"
    );
    assert_eq!(
        v["capture_angles"][0].as_f64(),
        Some(got),
        "a hinge's value has no unit"
    );

    // Another reconstruction of the same photos (another frame): refused.
    let other = CaptureFrame {
        scale: 0.8,
        rotation: DMat3::from_rotation_y(-0.4),
        centre: DVec3::new(-1.0, 0.5, 0.0),
    };
    let moved = dir.path().join("moved");
    write_colmap(
        &moved,
        &[
            shot(0.0, "0", &other, &RIG_VIEWS),
            shot(0.8, "1", &other, &RIG_VIEWS),
            shot(0.5, "now", &other, &new_views),
        ]
        .concat(),
    );
    let (ok, _, err) = screwsplat(&[
        "estimate",
        run,
        "--images",
        moved.to_str().unwrap(),
        "--config",
        "now",
    ]);
    assert!(
        !ok && err.contains("not the fit's COLMAP reconstruction"),
        "{err}"
    );
    // Photos that are no capture at all: refused, saying what to give.
    let plain = dir.path().join("plain");
    write_views(dir.path(), 0.5, &plain);
    let (ok, _, err) = screwsplat(&["estimate", run, "--images", plain.to_str().unwrap()]);
    assert!(!ok && err.contains("image_registrator"), "{err}");
    let (ok, _, err) = screwsplat(&[
        "estimate",
        run,
        "--images",
        same.to_str().unwrap(),
        "--config",
        "later",
    ]);
    assert!(
        !ok && err.contains("--config later does not exist") && err.contains("now"),
        "{err}"
    );
}

#[test]
fn render_writes_every_image_and_checks_the_angles() {
    let dir = tempfile::tempdir().unwrap();
    write_run(dir.path());
    let run = dir.path().to_str().unwrap();
    let out = dir.path().join("render");
    let out_s = out.to_str().unwrap();
    let (ok, _, err) = screwsplat(&[
        "render", run, "--angles", "0.3", "--width", "64", "--height", "48", "--out", out_s,
    ]);
    assert!(ok, "render failed: {err}");
    let rgb = image::open(out.join("render.png")).unwrap();
    assert_eq!((rgb.width(), rgb.height()), (64, 48));
    let depth = std::fs::read(out.join("render_depth.f32")).unwrap();
    assert_eq!(depth.len(), 64 * 48 * 4);
    let z: Vec<f32> = depth
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    // The rig looks from about 1 m: the surface is there, the rest is 0.
    assert!(z.iter().any(|&d| d > 0.7 && d < 1.3));
    assert!(z.contains(&0.0));
    assert!(out.join("render_depth.png").is_file());
    assert!(out.join("render_parts.png").is_file());
    let (ok, _, err) = screwsplat(&["render", run, "--angles", "1,2", "--out", out_s]);
    assert!(!ok && err.contains("--angles has 2 value(s)"), "{err}");
    let (ok, _, err) = screwsplat(&["render", run, "--camera", "60", "--out", out_s]);
    assert!(!ok && err.contains("not a rig camera"), "{err}");
}

#[test]
fn export_and_summary_write_their_files() {
    let dir = tempfile::tempdir().unwrap();
    write_run(dir.path());
    let run = dir.path().to_str().unwrap();
    let p = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    let (ok, out, err) = screwsplat(&[
        "export",
        run,
        "--urdf",
        &p("urdf"),
        "--ply",
        &p("g.ply"),
        "--meshes",
        &p("meshes"),
        "--mesh-width",
        "64",
        "--mesh-height",
        "48",
    ]);
    assert!(ok, "export failed: {err}");
    assert!(out.contains("1 joint(s)"), "{out}");
    let urdf = std::fs::read_to_string(dir.path().join("urdf").join(format!(
        "{}.urdf",
        dir.path().file_name().unwrap().to_string_lossy().replace(['.', ' '], "_")
    )))
    .unwrap();
    assert!(urdf.contains("type=\"revolute\""), "{urdf}");
    for f in ["whole", "base", "part1"] {
        assert!(
            dir.path().join("meshes").join(format!("{f}.ply")).is_file(),
            "{f}"
        );
        assert!(
            dir.path().join("meshes").join(format!("{f}.obj")).is_file(),
            "{f}"
        );
    }
    let ply = std::fs::read(dir.path().join("g.ply")).unwrap();
    assert!(ply.starts_with(b"ply\nformat binary_little_endian 1.0\nelement vertex 400\n"));
    let (ok, _, err) = screwsplat(&["export", run, "--ply", &p("g.ply"), "--config", "9"]);
    assert!(!ok && err.contains("--config 9 does not exist"), "{err}");
    let (ok, _, err) = screwsplat(&[
        "render",
        run,
        "--sweep",
        "0",
        "--gif",
        &p("lid.gif"),
        "--width",
        "64",
        "--height",
        "48",
        "--frames",
        "4",
    ]);
    assert!(ok, "render --gif failed: {err}");
    assert!(
        std::fs::read(dir.path().join("lid.gif"))
            .unwrap()
            .starts_with(b"GIF89a")
    );
    let (ok, _, err) = screwsplat(&["summary", run, "--out", &p("summary.png")]);
    assert!(ok, "summary failed: {err}");
    assert!(image::open(dir.path().join("summary.png")).unwrap().width() > 300);
}

#[test]
fn a_fit_can_start_from_an_exported_ply() {
    let dir = tempfile::tempdir().unwrap();
    write_run(dir.path());
    let run = dir.path().to_str().unwrap();
    let p = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    let (ok, _, err) = screwsplat(&["export", run, "--ply", &p("g.ply")]);
    assert!(ok, "export failed: {err}");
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
        "4",
        "--samples",
        "64",
        "--configs",
        "2",
        "--quiet",
    ]);
    assert!(ok, "synth failed: {err}");
    let (ok, _, err) = screwsplat(&[
        "fit",
        &p("ds"),
        "--out",
        &p("fit"),
        "--init-ply",
        &p("g.ply"),
        "--iterations",
        "20",
        "--densify-until",
        "0",
        "--log-every",
        "10",
        "--quiet",
    ]);
    assert!(ok, "fit failed: {err}");
    let log = std::fs::read_to_string(dir.path().join("fit/train_log.jsonl")).unwrap();
    let first: serde_json::Value = serde_json::from_str(log.lines().next().unwrap()).unwrap();
    assert_eq!(first["gaussians"].as_u64(), Some(400), "{first}");
    std::fs::write(
        dir.path().join("bad.ply"),
        b"ply\nformat ascii 1.0\nend_header\n",
    )
    .unwrap();
    let (ok, _, err) = screwsplat(&[
        "fit",
        &p("ds"),
        "--out",
        &p("fit2"),
        "--init-ply",
        &p("bad.ply"),
        "--quiet",
    ]);
    assert!(!ok && err.contains("cannot start from"), "{err}");
}

#[test]
fn view_serves_the_run_on_the_loopback_address_and_refuses_a_missing_one() {
    use std::io::{BufRead, BufReader, Read, Write};
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    std::fs::create_dir_all(&run).unwrap();
    write_run(&run);
    let mut child = Command::new(env!("CARGO_BIN_EXE_screwsplat"))
        .args(["view", run.to_str().unwrap(), "--port", "0"])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("http://127.0.0.1:"))
        .unwrap_or_else(|| panic!("no URL in {line:?}"));
    let addr = url.trim_start_matches("http://").trim_end_matches('/');
    let mut s = std::net::TcpStream::connect(addr).unwrap();
    s.write_all(b"GET /api/run HTTP/1.1\r\nHost: x\r\n\r\n")
        .unwrap();
    let mut body = String::new();
    s.read_to_string(&mut body).unwrap();
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(body.starts_with("HTTP/1.1 200 OK"), "{body}");
    assert!(body.contains("\"revolute\""), "{body}");

    let (ok, _, err) = screwsplat(&["view", dir.path().join("none").to_str().unwrap()]);
    assert!(!ok);
    assert!(err.contains("cannot view") && err.contains("none"), "{err}");
    let (ok, _, err) = screwsplat(&["view", run.to_str().unwrap(), "--host", "localhost"]);
    assert!(!ok && err.contains("--host"), "{err}");
}

#[test]
fn a_captures_plan_is_made_in_its_frame_and_metres() {
    use screwsplat_math::CaptureFrame;
    use screwsplat_math::glam::DMat3;
    let dir = tempfile::tempdir().unwrap();
    let scene_run = dir.path().join("scene");
    let capture_run = dir.path().join("capture");
    for run in [&scene_run, &capture_run] {
        std::fs::create_dir_all(run).unwrap();
        write_run(run);
    }
    // The same run as if fitted from a capture whose frame is turned 0.4 rad
    // about z, moved, and at half the scene's scale.
    let c = CaptureFrame {
        scale: 0.5,
        rotation: DMat3::from_rotation_z(0.4),
        centre: DVec3::new(0.2, -0.1, 0.3),
    };
    let report_path = capture_run.join("report.json");
    let mut report: RunReport =
        serde_json::from_slice(&std::fs::read(&report_path).unwrap()).unwrap();
    report.set_capture(Some(c));
    std::fs::write(&report_path, serde_json::to_vec_pretty(&report).unwrap()).unwrap();

    let plan = |run: &Path, base: &str, metres: &str| {
        let out = run.join("plan.json");
        let (ok, _, err) = screwsplat(&[
            "plan",
            run.to_str().unwrap(),
            "--joint",
            "0",
            "--from",
            "0",
            "--to",
            "0.5",
            "--base-pose",
            base,
            "--metres-per-unit",
            metres,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(ok, "plan failed: {err}");
        serde_json::from_slice::<serde_json::Value>(&std::fs::read(&out).unwrap()).unwrap()
    };
    let scene = plan(&scene_run, "-0.6,0,-0.2,0", "1");
    // The same robot base, given in the capture's frame: one capture unit
    // is 0.5 scene units, so 0.5 metres.
    let metric = |p: DVec3| c.scale * c.point_from(p);
    let b = metric(DVec3::new(-0.6, 0.0, -0.2));
    let base = format!("{},{},{},{}", b.x, b.y, b.z, (-0.4f64).to_degrees());
    let capture = plan(&capture_run, &base, "0.5");
    assert_eq!(scene["frame"], "scene");
    assert_eq!(capture["frame"], "capture");
    let v3 = |v: &serde_json::Value| {
        let t: Vec<f64> = serde_json::from_value(v.clone()).unwrap();
        DVec3::new(t[0], t[1], t[2])
    };
    let (ws, wc) = (
        scene["waypoints"].as_array().unwrap(),
        capture["waypoints"].as_array().unwrap(),
    );
    assert_eq!(ws.len(), wc.len());
    for (s, k) in ws.iter().zip(wc) {
        let d = (metric(v3(&s["tip"])) - v3(&k["tip"])).length();
        assert!(d < 1e-6, "tip {d} apart");
        // The gripper's centre follows; its roll about the approach is
        // chosen in the planning frame's axes, so the robot's joints may differ.
        let g = |w: &serde_json::Value| {
            let m: [[f64; 4]; 4] = serde_json::from_value(w["gripper"].clone()).unwrap();
            DVec3::new(m[0][3], m[1][3], m[2][3])
        };
        let d = (metric(g(s)) - g(k)).length();
        assert!(d < 1e-5, "gripper {d} apart");
    }
    let d = (metric(v3(&scene["affordance"])) - v3(&capture["affordance"])).length();
    assert!(d < 1e-6, "affordance {d} apart");
    let (ok, _, err) = screwsplat(&[
        "plan",
        capture_run.to_str().unwrap(),
        "--joint",
        "0",
        "--from",
        "0",
        "--to",
        "0.5",
        "--metres-per-unit",
        "0",
        "--out",
        capture_run.join("p.json").to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("--metres-per-unit"), "{err}");
}
