//! What a viewer frame costs: a fitted run rendered from 24 cameras round
//! an orbit with its joints swept through their limits, as a user dragging
//! the mouse and the sliders would ask for them, at three sizes, with and
//! without parts colouring. Prints a markdown table of the median and 90th
//! percentile per frame: render (posing and rasterizing) and the whole
//! answer (with PNG encoding).
//!
//! `SCREWSPLAT_VIEW_RUN=RUN cargo bench -p screwsplat-view --bench frames`,
//! RUN a fit's folder (`screwsplat demo` writes one to
//! `screwsplat-demo/run`).

use screwsplat_view::{FrameRequest, Viewer};
use std::time::Instant;

const FRAMES: usize = 24;

fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

fn main() {
    let Some(run) = std::env::var_os("SCREWSPLAT_VIEW_RUN") else {
        eprintln!("frames: set SCREWSPLAT_VIEW_RUN to a run folder; nothing was measured");
        std::process::exit(2);
    };
    let viewer = Viewer::open(std::path::Path::new(&run)).expect("a run folder");
    let joints = &viewer.report().joints;
    println!(
        "run {} ({} Gaussians, {} joints), {} cores\n",
        run.to_string_lossy(),
        viewer.run_json()["gaussians"],
        joints.len(),
        rayon_threads()
    );
    println!("| size | parts | render median | render p90 | answer median | answer p90 |");
    println!("|---|---|---|---|---|---|");
    for (w, h) in [(160, 120), (320, 240), (640, 480)] {
        for parts in [false, true] {
            let (mut render, mut answer) = (Vec::new(), Vec::new());
            for i in 0..=FRAMES {
                let t = i as f64 / FRAMES as f64;
                let mut req: FrameRequest = viewer.defaults().clone();
                req.width = w;
                req.height = h;
                req.parts = parts;
                req.orbit.azimuth_deg += 360.0 * t;
                req.values = joints
                    .iter()
                    .map(|j| j.limits[0] + t * (j.limits[1] - j.limits[0]))
                    .collect();
                let start = Instant::now();
                let f = viewer.frame(&req).expect("a frame");
                if i > 0 {
                    // The first frame warms caches and the thread pool.
                    render.push(f.render_ms);
                    answer.push(start.elapsed().as_secs_f64() * 1e3);
                }
            }
            println!(
                "| {w}x{h} | {} | {:.1} ms | {:.1} ms | {:.1} ms | {:.1} ms |",
                if parts { "on" } else { "off" },
                percentile(&mut render, 0.5),
                percentile(&mut render, 0.9),
                percentile(&mut answer, 0.5),
                percentile(&mut answer, 0.9)
            );
        }
    }
}

fn rayon_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}
