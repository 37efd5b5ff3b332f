//! Rasterizer benchmark on a fixed scene: 100,000 Gaussians uniform in
//! [-0.25, 0.25]^3, scales 3-15 mm with random rotations, opacities 0.3-0.9,
//! SH degree 3, seen from camera 13 of the paper's rig at 320x240; plus the
//! scaling over Gaussian count and resolution. Prints medians as a Markdown
//! table. `BENCH_RUNS=n` sets the runs per measurement (default 31).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use screwsplat_math::{Camera, paper_rig};
use screwsplat_render::{
    CpuBackend, Gaussians, Gradients, ImageGrads, RasterBackend, RasterConfig, loss_and_grad,
};
use std::hint::black_box;
use std::time::Instant;

fn scene(n: usize, seed: u64) -> Gaussians {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    let mut g = Gaussians::empty(3);
    let mut sh = [0.0f32; 48];
    for _ in 0..n {
        let mean = [0, 1, 2].map(|_| r.random_range(-0.25f32..0.25));
        let q = glam::Quat::from_xyzw(
            r.random_range(-1.0..1.0),
            r.random_range(-1.0..1.0),
            r.random_range(-1.0..1.0),
            r.random_range(-1.0..1.0),
        )
        .normalize();
        let s: f32 = r.random_range(0.003..0.015);
        // Isotropic-ish: each axis within 25 % of the base scale.
        let ls = [0, 1, 2].map(|_| (s * r.random_range(0.8f32..1.25)).ln());
        let o: f32 = r.random_range(0.3..0.9);
        for (k, v) in sh.iter_mut().enumerate() {
            *v = if k < 3 {
                r.random_range(-1.0..1.0)
            } else {
                r.random_range(-0.2..0.2)
            };
        }
        g.push(mean, [q.w, q.x, q.y, q.z], ls, (o / (1.0 - o)).ln(), &sh);
    }
    g
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    // BENCH_STAT=min reports the fastest run instead (useful on a busy machine).
    if std::env::var("BENCH_STAT").is_ok_and(|s| s == "min") {
        return v[0];
    }
    v[v.len() / 2]
}

struct Timing {
    forward: f64,
    backward: f64,
    loss: f64,
    total: f64,
    evaluated: u64,
    pairs: usize,
    visible: usize,
}

fn measure(g: &Gaussians, cam: &Camera, runs: usize) -> Timing {
    let cfg = RasterConfig {
        background: [1.0; 3],
        ..RasterConfig::default()
    };
    let (w, h) = (
        cam.intrinsics.width as usize,
        cam.intrinsics.height as usize,
    );
    let target: Vec<f32> = (0..w * h * 3)
        .map(|i| ((i * 7919) % 1000) as f32 / 1000.0)
        .collect();
    let (mut tf, mut tb, mut tl, mut tt) = (vec![], vec![], vec![], vec![]);
    let mut last = None;
    // Reused across steps, as a training loop does.
    let mut grads = Gradients::default();
    for run in 0..runs + 2 {
        let t0 = Instant::now();
        let fwd = CpuBackend.forward(g, cam, &cfg).unwrap();
        let t1 = Instant::now();
        let (loss, grad) = loss_and_grad(&fwd.images.rgb, &target, w, h, 0.2).unwrap();
        let t2 = Instant::now();
        let image_grads = ImageGrads {
            rgb: &grad,
            alpha: None,
            depth: None,
        };
        CpuBackend
            .backward_into(g, cam, &cfg, &fwd, &image_grads, &mut grads)
            .unwrap();
        let t3 = Instant::now();
        black_box((loss, &grads));
        // The first two runs warm caches and the thread pool.
        if run >= 2 {
            tf.push((t1 - t0).as_secs_f64());
            tl.push((t2 - t1).as_secs_f64());
            tb.push((t3 - t2).as_secs_f64());
            tt.push((t3 - t0).as_secs_f64());
        }
        last = Some(fwd.stats);
    }
    let s = last.unwrap();
    Timing {
        forward: median(tf),
        backward: median(tb),
        loss: median(tl),
        total: median(tt),
        evaluated: s.evaluated_pairs,
        pairs: s.tile_pairs,
        visible: s.visible,
    }
}

fn row(label: &str, t: &Timing) {
    println!(
        "| {label} | {} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.0} | {:.0} |",
        t.visible,
        t.pairs,
        t.forward * 1e3,
        t.backward * 1e3,
        t.loss * 1e3,
        t.total * 1e3,
        t.evaluated as f64 / t.forward / 1e6,
        t.evaluated as f64 / 1e3,
    );
}

fn main() {
    // Ignore the flags `cargo bench` passes (e.g. --bench).
    let runs: usize = std::env::var("BENCH_RUNS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(31);
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.to_string())
        })
        .unwrap_or_default();
    println!(
        "{cpu}; rayon threads: {}; load before: {}",
        rayon::current_num_threads(),
        load.trim()
    );
    println!(
        "median of {runs} runs, times in ms; pairs/s = evaluated Gaussian-pixel pairs per second of forward\n"
    );
    println!(
        "| case | visible | tile pairs | forward | backward | loss | fwd+loss+bwd | Mpairs/s fwd | evaluated (k) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    let main_scene = scene(100_000, 1);
    let cam = paper_rig(320, 240)[13];
    row(
        "100k, 320x240 (target scene)",
        &measure(&main_scene, &cam, runs),
    );
    if std::env::var("BENCH_QUICK").is_ok() {
        return;
    }
    for n in [10_000, 300_000] {
        let g = scene(n, 1);
        row(&format!("{}k, 320x240", n / 1000), &measure(&g, &cam, runs));
    }
    for (w, h) in [(160, 120), (640, 480)] {
        let cam = paper_rig(w, h)[13];
        row(&format!("100k, {w}x{h}"), &measure(&main_scene, &cam, runs));
    }
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!("\nload after: {}", load.trim());
}
