//! A bounded mutation campaign per reader: no input makes a reader panic or
//! accept a value its users would refuse. `SCREWSPLAT_FUZZ_CASES` sets the
//! inputs per reader (default 1500); the `screwsplat-fuzz` binary runs
//! longer campaigns.

use screwsplat_fuzz::{Target, run, targets};

fn cases() -> u64 {
    match std::env::var("SCREWSPLAT_FUZZ_CASES") {
        Err(_) => 1500,
        Ok(s) => match s.parse() {
            Ok(n) if n > 0 => n,
            _ => panic!("SCREWSPLAT_FUZZ_CASES={s:?} is not a positive number of inputs"),
        },
    }
}

fn campaign(target: &dyn Target) {
    let tally = run(target, cases(), 1);
    let shown: Vec<String> = tally
        .failures
        .iter()
        .take(5)
        .map(|f| {
            format!(
                "case {}: {} (input {:?})",
                f.case,
                f.message,
                String::from_utf8_lossy(&f.input)
            )
        })
        .collect();
    assert!(
        tally.failures.is_empty(),
        "{}: {} of {} inputs failed:\n{}",
        target.name(),
        tally.failures.len(),
        tally.cases,
        shown.join("\n")
    );
    // A campaign that never gets past the parser, or never trips it, tests
    // nothing.
    assert!(
        tally.accepted > target.seeds().len() as u64,
        "{}: {tally:?}",
        target.name()
    );
    assert!(tally.refused > 0, "{}: {tally:?}", target.name());
}

fn by_name(name: &str) -> Box<dyn Target> {
    targets::all()
        .unwrap()
        .into_iter()
        .find(|t| t.name().starts_with(name))
        .unwrap_or_else(|| panic!("no reader named {name}"))
}

#[test]
fn nerfstudio_transforms() {
    campaign(by_name("nerfstudio").as_ref());
}

#[test]
fn official_npy() {
    campaign(by_name("official .npy").as_ref());
}

#[test]
fn paris_cameras() {
    campaign(by_name("PARIS camera").as_ref());
}

#[test]
fn paris_trans() {
    campaign(by_name("PARIS trans").as_ref());
}

#[test]
fn model_file() {
    campaign(by_name("model.ssm").as_ref());
}

#[test]
fn report() {
    campaign(by_name("report.json").as_ref());
}

#[test]
fn ply() {
    campaign(by_name("PLY").as_ref());
}

#[test]
fn colmap_cameras_bin() {
    campaign(by_name("COLMAP cameras.bin").as_ref());
}

#[test]
fn colmap_images_bin() {
    campaign(by_name("COLMAP images.bin").as_ref());
}

#[test]
fn colmap_images_txt() {
    campaign(by_name("COLMAP images.txt").as_ref());
}
