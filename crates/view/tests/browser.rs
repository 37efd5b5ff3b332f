//! The page in a real browser: headless Chromium loads it, its test script
//! moves the lid's slider as a user would, and the screenshots show what
//! our renderer draws for the same values, the lid moved and the base
//! where it was.
//!
//! Needs `chromium` (Debian's package) on PATH. Without it the test says
//! it was skipped, and fails where `SCREWSPLAT_REQUIRE_BROWSER` is set (CI
//! sets it). `SCREWSPLAT_KEEP_SCREENSHOTS=DIR` keeps the two screenshots.

mod common;

use common::{OPEN, lid_run, lid_viewer};
use image::RgbImage;
use screwsplat_run::view::WHITE;
use screwsplat_run::{Pose, Selection, render_view};
use screwsplat_view::Server;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;

const REQUIRE: &str = "SCREWSPLAT_REQUIRE_BROWSER";
const W: u32 = 320;
const H: u32 = 240;

fn chromium() -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    ["chromium", "chromium-browser", "google-chrome"]
        .iter()
        .flat_map(|name| std::env::split_paths(&path).map(move |d| d.join(name)))
        .find(|p| p.is_file())
}

/// A screenshot of `url` once the page has settled, and the page's title.
fn screenshot(browser: &Path, url: &str, dir: &Path, name: &str) -> (RgbImage, String) {
    let shot = dir.join(format!("{name}.png"));
    let common = |c: &mut Command| {
        c.args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            "--force-device-scale-factor=1",
            "--window-size=1100,700",
            // Virtual time does not run while a fetch is pending, so the
            // budget is spent only once every frame has arrived.
            "--virtual-time-budget=20000",
        ])
        .arg(format!(
            "--user-data-dir={}",
            dir.join(format!("profile-{name}")).display()
        ));
    };
    let mut c = Command::new(browser);
    common(&mut c);
    let out = c
        .arg(format!("--screenshot={}", shot.display()))
        .arg(url)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut c = Command::new(browser);
    common(&mut c);
    let dom = c.arg("--dump-dom").arg(url).output().unwrap();
    assert!(
        dom.status.success(),
        "{}",
        String::from_utf8_lossy(&dom.stderr)
    );
    let dom = String::from_utf8_lossy(&dom.stdout).to_string();
    let title = dom
        .split_once("<title>")
        .and_then(|(_, t)| t.split_once("</title>"))
        .map(|(t, _)| t.to_string())
        .unwrap_or_default();
    let img = image::open(&shot).unwrap().to_rgb8();
    (img, title)
}

fn crop(img: &RgbImage) -> RgbImage {
    image::imageops::crop_imm(img, 0, 0, W, H).to_image()
}

fn mean_abs(a: &RgbImage, b: &RgbImage, mask: impl Fn(usize) -> bool) -> (f64, usize) {
    let (mut sum, mut n) = (0.0, 0);
    for (i, (pa, pb)) in a.pixels().zip(b.pixels()).enumerate() {
        if mask(i) {
            sum += (0..3)
                .map(|k| (pa.0[k] as f64 - pb.0[k] as f64).abs())
                .sum::<f64>()
                / 3.0;
            n += 1;
        }
    }
    (sum / n.max(1) as f64, n)
}

#[test]
fn moving_the_slider_in_chromium_moves_the_lid_and_leaves_the_base() {
    let Some(browser) = chromium() else {
        if std::env::var_os(REQUIRE).is_some() {
            panic!("{REQUIRE} is set but no chromium is on PATH");
        }
        eprintln!("SKIPPED: no chromium on PATH; the viewer was not tested in a browser");
        return;
    };
    let server = Server::bind("127.0.0.1:0".parse().unwrap()).unwrap();
    let base_url = server.url().unwrap();
    std::thread::spawn(move || server.serve(Arc::new(lid_viewer())));
    let dir = tempfile::tempdir().unwrap();
    let page = format!("{base_url}?size={W}x{H}&scale=1");

    let (start, start_title) = screenshot(&browser, &page, dir.path(), "start");
    let (moved, moved_title) = screenshot(
        &browser,
        &format!("{page}&drive=0:{OPEN}"),
        dir.path(),
        "moved",
    );
    assert_eq!(start_title, "screwsplat view");
    assert_eq!(
        moved_title, "driven",
        "the page script did not see its frame"
    );
    if let Some(keep) = std::env::var_os("SCREWSPLAT_KEEP_SCREENSHOTS") {
        let keep = PathBuf::from(keep);
        std::fs::create_dir_all(&keep).unwrap();
        start.save(keep.join("viewer_start.png")).unwrap();
        moved.save(keep.join("viewer_moved.png")).unwrap();
    }
    let (start, moved) = (crop(&start), crop(&moved));

    // What our renderer draws for the same values and camera.
    let viewer = lid_viewer();
    let (model, _) = lid_run();
    let mut req = viewer.defaults().clone();
    req.width = W;
    req.height = H;
    let render = |open: f64, selection| {
        let values = viewer.screw_values(&[open]).unwrap();
        render_view(
            &model,
            Pose::Values(&values),
            selection,
            &viewer.camera(&req),
            WHITE,
        )
        .unwrap()
    };
    let (closed_view, open_view) = (
        render(0.0, Selection::Whole),
        render(OPEN, Selection::Whole),
    );
    // Where the lid adds nothing in either pose, only the base is seen.
    let (lid_closed, lid_open) = (
        render(0.0, Selection::Part(1)),
        render(OPEN, Selection::Part(1)),
    );
    let all = |_: usize| true;
    for (shot, view, what) in [
        (&start, &closed_view, "start"),
        (&moved, &open_view, "moved"),
    ] {
        let (diff, _) = mean_abs(shot, &view.rgb_image().unwrap(), all);
        assert!(
            diff < 1.0,
            "{what}: the page shows {diff} grey levels off the renderer's frame"
        );
    }

    // The base stays, the lid moves.
    let label = |v: &screwsplat_run::View, i: usize| v.segmentation[i];
    let base_both = |i: usize| {
        label(&closed_view, i) == 0
            && label(&open_view, i) == 0
            && lid_closed.alpha[i] < 0.01
            && lid_open.alpha[i] < 0.01
    };
    let lid_either = |i: usize| label(&closed_view, i) == 1 || label(&open_view, i) == 1;
    let (base_change, base_px) = mean_abs(&start, &moved, base_both);
    let (lid_change, lid_px) = mean_abs(&start, &moved, lid_either);
    assert!(
        base_px > 500 && lid_px > 500,
        "{base_px} base and {lid_px} lid pixels"
    );
    assert!(
        base_change < 3.0,
        "the base changed by {base_change} grey levels"
    );
    assert!(
        lid_change > 40.0,
        "the lid changed by only {lid_change} grey levels"
    );
}
