//! `screwsplat goal`: joint values matching a text prompt, by minimising a
//! CLIP loss over renders of the fitted model (the paper's directional
//! CLIP loss, or the plain cosine similarity it compares against).

use crate::run_files::{render_rgb, screw_values, search_bounds, write_file};
use anyhow::{Context, Result, bail};
use screwsplat_clip::{ClipImage, ClipModel, DirectionalClipLoss, cosine_loss};
use screwsplat_manip::{BoOptions, minimize};
use screwsplat_math::paper_rig;
use screwsplat_run::load_run;
use std::path::PathBuf;

/// Which CLIP loss to minimise.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum GoalLoss {
    /// 1 - cos(E(render) - E(current image), E(prompt) - E(current text)).
    Directional,
    /// 1 - cos(E(render), E(prompt)).
    Cosine,
}

/// Arguments of `goal`.
#[derive(clap::Args)]
pub struct GoalArgs {
    /// Run folder of a fit.
    pub run: PathBuf,
    /// The target state in words, e.g. "an open laptop".
    #[arg(long)]
    pub prompt: String,
    /// The current state in words, e.g. "a closed laptop" (directional loss).
    #[arg(long, default_value = "")]
    pub current_text: String,
    /// The current appearance: the model rendered at this training configuration.
    #[arg(long, default_value_t = 0, conflicts_with = "current_image")]
    pub current_config: usize,
    /// The current appearance: an image file instead.
    #[arg(long)]
    pub current_image: Option<PathBuf>,
    /// Rig camera (0-47) the renders are seen from.
    #[arg(long, default_value_t = 3)]
    pub camera: usize,
    /// CLIP ViT-B/32 weights: `model.safetensors` of the Hugging Face
    /// repository openai/clip-vit-base-patch32, or the folder holding it.
    #[arg(long)]
    pub clip_weights: PathBuf,
    /// Loss to minimise.
    #[arg(long, value_enum, default_value_t = GoalLoss::Directional)]
    pub loss: GoalLoss,
    /// Objective evaluations of the Bayesian optimisation.
    #[arg(long, default_value_t = 50, value_parser = crate::args::count(1, 100_000))]
    pub calls: usize,
    /// Of which random at the start (at most --calls).
    #[arg(long, default_value_t = 10, value_parser = crate::args::count(1, 100_000))]
    pub initial: usize,
    /// Seed of the optimisation.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output JSON file; the current and target renders go beside it as `<stem>.png`.
    #[arg(long)]
    pub out: PathBuf,
}

/// What [`choose`] found.
#[derive(Debug, Clone)]
pub struct GoalResult {
    /// Best values, one per searched dimension.
    pub values: Vec<f64>,
    /// Loss there.
    pub loss: f64,
    /// Evaluations made.
    pub evaluations: usize,
}

/// An RGB image `[y][x][c]` in `[0, 1]` with its width and height.
pub type RgbBuffer = (Vec<f32>, usize, usize);

/// What the goal is measured against.
pub struct GoalQuery<'a> {
    /// The current appearance: RGB `[y][x][c]` in `[0, 1]`, width, height.
    pub current: (&'a [f32], usize, usize),
    /// The current state in words.
    pub current_text: &'a str,
    /// The target state in words.
    pub prompt: &'a str,
    /// The loss.
    pub loss: GoalLoss,
}

/// Minimises the CLIP loss of `render(x)` over `bounds` with Bayesian
/// optimisation. `render` returns an RGB image `[y][x][c]` in `[0, 1]`.
pub fn choose(
    clip: &ClipModel,
    render: &dyn Fn(&[f64]) -> Result<RgbBuffer>,
    q: &GoalQuery<'_>,
    bounds: &[(f64, f64)],
    bo: &BoOptions,
) -> Result<GoalResult> {
    let (current, current_text, prompt, loss) = (q.current, q.current_text, q.prompt, q.loss);
    let cur = ClipImage::from_f32(current.0, current.1, current.2);
    let directional = DirectionalClipLoss::new(clip, &cur, current_text, prompt)?;
    let text = clip.encode_text(prompt)?;
    let mut failure: Option<anyhow::Error> = None;
    let mut objective = |x: &[f64]| -> f64 {
        let r = (|| -> Result<f64> {
            let (rgb, w, h) = render(x)?;
            let img = ClipImage::from_f32(&rgb, w, h);
            let e = clip.encode_image(&img)?;
            Ok(match loss {
                GoalLoss::Directional => directional.loss_of_embedding(&e) as f64,
                GoalLoss::Cosine => cosine_loss(&e, &text) as f64,
            })
        })();
        r.unwrap_or_else(|e| {
            failure.get_or_insert(e);
            f64::NAN
        })
    };
    let res = minimize(&mut objective, bounds, bo);
    if let Some(e) = failure {
        return Err(e);
    }
    let res = res.context("the Bayesian optimisation failed")?;
    Ok(GoalResult {
        values: res.best_x,
        loss: res.best_value,
        evaluations: res.history.len(),
    })
}

/// Runs `goal`.
pub fn goal(a: &GoalArgs) -> Result<()> {
    crate::run_files::check_out(&a.out)?;
    if a.initial > a.calls {
        bail!(
            "--initial {} is more than --calls {}: the random start is part of the calls",
            a.initial,
            a.calls
        );
    }
    let (model, report) = load_run(&a.run)?;
    if report.joints.is_empty() {
        bail!("the model has no recovered joint: there is nothing to move");
    }
    let clip = ClipModel::load(&a.clip_weights)?;
    let rig = paper_rig(320, 240);
    let Some(cam) = rig.get(a.camera).copied() else {
        bail!("--camera {} is not a rig camera (0-47)", a.camera);
    };
    let ns = model.screws.len();
    let current_values: Vec<f64> = match a.current_image {
        Some(_) => vec![0.0; ns],
        None => {
            if a.current_config >= model.n_configs() {
                bail!(
                    "--current-config {} does not exist: the model has {} configurations",
                    a.current_config,
                    model.n_configs()
                );
            }
            (0..ns)
                .map(|j| model.angles.angle(a.current_config, j))
                .collect()
        }
    };
    let (current, cw, ch) = match &a.current_image {
        Some(p) => {
            let img = image::open(p)
                .with_context(|| format!("cannot read the image {}", p.display()))?
                .to_rgb8();
            let (w, h) = (img.width() as usize, img.height() as usize);
            (
                img.into_raw().iter().map(|v| *v as f32 / 255.0).collect(),
                w,
                h,
            )
        }
        None => (render_rgb(&model, &current_values, &cam)?, 320, 240),
    };
    let bounds = search_bounds(&report.joints);
    let to_values = |x: &[f64]| screw_values(&report.joints, &current_values, x);
    let render = |x: &[f64]| -> Result<(Vec<f32>, usize, usize)> {
        Ok((render_rgb(&model, &to_values(x), &cam)?, 320, 240))
    };
    let res = choose(
        &clip,
        &render,
        &GoalQuery {
            current: (&current, cw, ch),
            current_text: &a.current_text,
            prompt: &a.prompt,
            loss: a.loss,
        },
        &bounds,
        &BoOptions {
            n_calls: a.calls,
            n_initial_points: a.initial,
            seed: a.seed,
            ..BoOptions::default()
        },
    )?;
    let target = render_rgb(&model, &to_values(&res.values), &cam)?;
    // Current and target side by side.
    let side = image::RgbImage::from_fn(640, 240, |x, y| {
        let (src, xx) = if x < 320 {
            (&current, x)
        } else {
            (&target, x - 320)
        };
        let (sw, sh) = if x < 320 { (cw, ch) } else { (320, 240) };
        let sx = (xx as usize * sw / 320).min(sw - 1);
        let sy = (y as usize * sh / 240).min(sh - 1);
        let i = (sy * sw + sx) * 3;
        let c = |k: usize| (src[i + k].clamp(0.0, 1.0) * 255.0).round() as u8;
        image::Rgb([c(0), c(1), c(2)])
    });
    let mut png = Vec::new();
    side.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .context("cannot encode the picture")?;
    let png_path = a.out.with_extension("png");
    write_file(&png_path, &png)?;
    let json = serde_json::json!({
        "prompt": a.prompt,
        "current_text": a.current_text,
        "loss_kind": format!("{:?}", a.loss).to_lowercase(),
        "angles": res.values,
        "types": report.joints.iter().map(|j| j.kind).collect::<Vec<_>>(),
        "loss": res.loss,
        "evaluations": res.evaluations,
        "camera": a.camera,
    });
    write_file(&a.out, &serde_json::to_vec_pretty(&json)?)?;
    for (i, (j, v)) in report.joints.iter().zip(&res.values).enumerate() {
        println!("joint {i} ({}): {v:.4}", j.kind);
    }
    println!(
        "CLIP loss {:.4} after {} evaluations; wrote {} and {}",
        res.loss,
        res.evaluations,
        a.out.display(),
        png_path.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use screwsplat_clip::testing::{tiny_config, write_random_weights};

    /// A 1-D "renderer": a horizontal colour ramp whose phase follows x.
    fn ramp(x: &[f64]) -> Result<(Vec<f32>, usize, usize)> {
        let (w, h) = (48, 40);
        let mut out = Vec::with_capacity(w * h * 3);
        for _y in 0..h {
            for i in 0..w {
                let t = i as f64 / w as f64;
                let v = (0.5 + 0.5 * (6.0 * t + 3.0 * x[0]).sin()) as f32;
                out.extend_from_slice(&[v, 1.0 - v, 0.5 * v]);
            }
        }
        Ok((out, w, h))
    }

    #[test]
    fn the_search_finds_the_lowest_loss_deterministically() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("model.safetensors");
        write_random_weights(&path, &tiny_config(), 7).unwrap();
        let clip = ClipModel::load_with_config(&path, tiny_config()).unwrap();
        let (cur, w, h) = ramp(&[0.0]).unwrap();
        let bo = BoOptions {
            n_calls: 30,
            n_initial_points: 8,
            ..BoOptions::default()
        };
        let bounds = [(-1.0, 1.0)];
        for loss in [GoalLoss::Directional, GoalLoss::Cosine] {
            let run = || {
                let q = GoalQuery {
                    current: (&cur, w, h),
                    current_text: "a closed box",
                    prompt: "an open box",
                    loss,
                };
                choose(&clip, &ramp, &q, &bounds, &bo).unwrap()
            };
            let a = run();
            let b = run();
            assert_eq!(a.values, b.values, "same seed, same result");
            assert_eq!(a.evaluations, 30);
            // No point of a dense grid is clearly better than what was found.
            let img = |x: f64| {
                let (rgb, w, h) = ramp(&[x]).unwrap();
                clip.encode_image(&ClipImage::from_f32(&rgb, w, h)).unwrap()
            };
            let d = DirectionalClipLoss::new(
                &clip,
                &ClipImage::from_f32(&cur, w, h),
                "a closed box",
                "an open box",
            )
            .unwrap();
            let text = clip.encode_text("an open box").unwrap();
            let f = |x: f64| match loss {
                GoalLoss::Directional => d.loss_of_embedding(&img(x)) as f64,
                GoalLoss::Cosine => cosine_loss(&img(x), &text) as f64,
            };
            let grid_min = (0..=40)
                .map(|i| f(-1.0 + i as f64 / 20.0))
                .fold(f64::INFINITY, f64::min);
            assert!(
                a.loss <= grid_min + 0.02 * grid_min.abs().max(1e-3),
                "{loss:?}: found {} but the grid reaches {grid_min}",
                a.loss
            );
            assert!((f(a.values[0]) - a.loss).abs() < 1e-6);
        }
    }
}
