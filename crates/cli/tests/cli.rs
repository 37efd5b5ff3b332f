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
fn synth_partnet_storage() {
    let urdf = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/partnet-mobility/storage-40147/mobility.urdf"
    );
    if !Path::new(urdf).exists() {
        eprintln!("skipping: {urdf} not found");
        return;
    }
    synth_and_info(urdf, 2, &["revolute", "prismatic"]);
}

#[test]
fn errors_are_clear() {
    let (ok, _, err) = screwsplat(&["info", "/no/such/dataset"]);
    assert!(!ok && err.contains("/no/such/dataset"), "{err}");
    let (ok, _, err) = screwsplat(&["synth", "teapot", "--out", "x"]);
    assert!(!ok && err.contains("laptop"), "{err}");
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
