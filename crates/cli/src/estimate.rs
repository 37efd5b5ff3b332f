//! `screwsplat estimate`: the joint values of an object seen in new images,
//! found by Bayesian optimisation of the rendering loss within the
//! recovered limits, then refined by gradient descent through the renderer.

use crate::run_files::{screw_values, search_bounds, write_file};
use anyhow::{Context, Result, bail};
use screwsplat_data::read_dataset;
use screwsplat_manip::{BoOptions, minimize};
use screwsplat_math::Camera;
use screwsplat_model::{JointAngles, Model, ReplicateOptions};
use screwsplat_render::{CpuBackend, RasterConfig};
use screwsplat_run::load_run;
use screwsplat_train::adam::Moments;
use screwsplat_train::step::Posed;
use std::path::PathBuf;
use std::time::Instant;

/// Views `estimate` uses when not told.
const DEFAULT_VIEWS: usize = 12;

/// Arguments of `estimate`.
#[derive(clap::Args)]
pub struct EstimateArgs {
    /// Run folder of a fit (model.ssm and report.json).
    pub run: PathBuf,
    /// Images with cameras of the object in the unknown configuration: any
    /// layout `info` reads (for example one `eval/` folder).
    #[arg(long)]
    pub images: PathBuf,
    /// Which configuration of `--images` to use when it holds several: its
    /// index or its name (a capture's folder under `images/`).
    #[arg(long, default_value = "0")]
    pub config: String,
    /// Divide the images' width and height by this factor on reading, as
    /// `fit --downscale` does: estimate at the size the fit saw (on a
    /// capture fitted with `--downscale 3`, full-size photos put a slide
    /// 3.3 mm off where photos at the fit's size put it within 0.06 mm).
    #[arg(long, default_value_t = 1, value_parser = crate::args::count(1, screwsplat_data::MAX_DOWNSCALE as usize))]
    pub downscale: usize,
    /// Views used, evenly chosen among the configuration's (default: 12,
    /// or all of them where there are fewer).
    #[arg(long, value_parser = crate::args::count(1, 100_000))]
    pub views: Option<usize>,
    /// Objective evaluations of the Bayesian optimisation.
    #[arg(long, default_value_t = 50, value_parser = crate::args::count(1, 100_000))]
    pub calls: usize,
    /// Of which random at the start (at most --calls).
    #[arg(long, default_value_t = 10, value_parser = crate::args::count(1, 100_000))]
    pub initial: usize,
    /// Gradient steps of the local refinement (0: none).
    #[arg(long, default_value_t = 60)]
    pub refine_steps: usize,
    /// Seed of the optimisation.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output JSON file.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Learning rate of the local refinement's Adam on the raw angles.
const REFINE_LR: f64 = 0.01;

/// Views with their targets composited over white.
struct Views {
    cams: Vec<Camera>,
    targets: Vec<Vec<f32>>,
}

/// Model at one set of screw values, with its loss and gradient.
struct Objective<'a> {
    model: &'a Model,
    views: &'a Views,
    raster: RasterConfig,
    ropts: ReplicateOptions,
}

impl Objective<'_> {
    fn angles(&self, values: &[f64]) -> JointAngles {
        let mut a = JointAngles::new(1, &self.model.screws.kinds());
        for (j, v) in values.iter().enumerate() {
            a.set_angle(0, j, *v);
        }
        a
    }

    /// Mean image loss over the views and, when asked, its gradient with
    /// respect to the raw (bounded) angle parameters.
    fn eval(&self, angles: &JointAngles, grad: bool) -> Result<(f64, Vec<f64>)> {
        let posed = Posed::new(self.model, angles, 0, &self.ropts);
        let mut total = 0.0;
        let mut g = vec![0.0; self.model.screws.len()];
        for (cam, target) in self.views.cams.iter().zip(&self.views.targets) {
            let step = posed
                .render_loss_grad(&CpuBackend, cam, &self.raster, target, 0.2, grad)
                .map_err(|e| anyhow::anyhow!("rendering failed: {e}"))?;
            total += step.loss as f64;
            if let Some(sg) = step.grads {
                for (gj, d) in g.iter_mut().zip(&sg.model.angles_raw) {
                    *gj += *d as f64;
                }
            }
        }
        let n = self.views.cams.len().max(1) as f64;
        Ok((total / n, g.into_iter().map(|v| v / n).collect()))
    }
}

/// The images' cameras in the frame of the run's model. A capture's run
/// needs photos registered in the fit's own COLMAP reconstruction: their
/// reader's normalisation is replaced by the fit's, after checking that
/// the fit's photos, where the reconstruction holds them, give that frame
/// back.
fn in_run_frame(
    ds: screwsplat_data::Dataset,
    report: &screwsplat_run::RunReport,
    images: &std::path::Path,
) -> Result<screwsplat_data::Dataset> {
    use screwsplat_data::colmap::{frame_difference, reframed};
    match (&report.capture, &ds.capture) {
        (None, None) => Ok(ds),
        (Some(_), None) => bail!(
            "the run was fitted from a COLMAP capture, but {} is not one: register the new photos \
             in the fit's COLMAP reconstruction (colmap image_registrator) and give that",
            images.display()
        ),
        (None, Some(_)) => bail!(
            "{} is a COLMAP capture, but the run was not fitted from one: its cameras are in a frame \
             the model does not share",
            images.display()
        ),
        (Some(frame), Some(_)) => {
            match frame_difference(&ds, frame, &report.configurations)
                .map_err(anyhow::Error::msg)?
            {
                Some(d) if !d.is_small() => bail!(
                    "{} is not the fit's COLMAP reconstruction: the fit's photos in it give a frame \
                     {:.3} units, {:.1} % in scale and {:.2} degrees from the fit's; register the new \
                     photos in the fit's reconstruction (colmap image_registrator)",
                    images.display(),
                    d.centre,
                    100.0 * d.scale,
                    d.rotation_deg
                ),
                Some(_) => {}
                None => eprintln!(
                    "warning: {} holds none of the fit's configurations ({}), so nothing shows that \
                     it is the fit's COLMAP reconstruction; its poses are taken as being in the fit's frame",
                    images.display(),
                    report.configurations.join(", ")
                ),
            }
            reframed(&ds, *frame).map_err(anyhow::Error::msg)
        }
    }
}

/// Runs `estimate`.
pub fn estimate(a: &EstimateArgs) -> Result<()> {
    if let Some(out) = &a.out {
        crate::run_files::check_out(out)?;
    }
    if a.initial > a.calls {
        bail!(
            "--initial {} is more than --calls {}: the random start is part of the calls",
            a.initial,
            a.calls
        );
    }
    let started = Instant::now();
    let (model, report) = load_run(&a.run)?;
    let ds = read_dataset(&a.images)?
        .downscaled(a.downscale as u32)
        .map_err(anyhow::Error::msg)?;
    let ds = in_run_frame(ds, &report, &a.images)?;
    let found = match a.config.parse::<usize>() {
        Ok(k) => ds.configurations.get(k),
        Err(_) => ds.configurations.iter().find(|c| c.name == a.config),
    };
    let Some(conf) = found else {
        bail!(
            "--config {} does not exist: {} holds {} configuration(s) ({})",
            a.config,
            a.images.display(),
            ds.configurations.len(),
            ds.configurations
                .iter()
                .map(|c| c.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        );
    };
    if conf.frames.is_empty() {
        bail!(
            "configuration {} of {} has no images",
            conf.name,
            a.images.display()
        );
    }
    if report.joints.is_empty() {
        bail!("the model has no recovered joint: nothing to estimate");
    }
    let n = conf.frames.len();
    let take = match a.views {
        None => n.min(DEFAULT_VIEWS),
        Some(v) if v > n => bail!(
            "--views {v} is more than the {n} images of configuration {}",
            conf.name
        ),
        Some(v) => v,
    };
    let mut views = Views {
        cams: Vec::new(),
        targets: Vec::new(),
    };
    for t in 0..take {
        let f = &conf.frames[t * n / take];
        views.cams.push(f.camera);
        views.targets.push(f.rgb_over_white());
    }
    let obj = Objective {
        model: &model,
        views: &views,
        raster: RasterConfig {
            background: [1.0; 3],
            ..RasterConfig::default()
        },
        ropts: model.replicate_options(),
    };
    let bounds = search_bounds(&report.joints);
    let ns = model.screws.len();
    let zeros = vec![0.0; ns];
    let to_values = |x: &[f64]| screw_values(&report.joints, &zeros, x);
    let mut failure: Option<anyhow::Error> = None;
    let bo = minimize(
        |x| match obj.eval(&obj.angles(&to_values(x)), false) {
            Ok((l, _)) => l,
            Err(e) => {
                failure.get_or_insert(e);
                f64::NAN
            }
        },
        &bounds,
        &BoOptions {
            n_calls: a.calls,
            n_initial_points: a.initial,
            seed: a.seed,
            ..BoOptions::default()
        },
    );
    if let Some(e) = failure {
        return Err(e);
    }
    let bo = bo.context("the Bayesian optimisation failed")?;
    let bo_values = to_values(&bo.best_x);

    // Local refinement: Adam on the raw angle parameters, keeping the best.
    let mut angles = obj.angles(&bo_values);
    let mut best = (bo.best_value, angles.clone());
    let mut moments = Moments::zeros(ns);
    for step in 1..=a.refine_steps {
        let (loss, g) = obj.eval(&angles, true)?;
        if loss < best.0 {
            best = (loss, angles.clone());
        }
        // Stepped in f64, stored in f32 as the model keeps its angles.
        let mut raw: Vec<f64> = angles.raw.iter().map(|&x| x as f64).collect();
        moments.step(&mut raw, &g, REFINE_LR, step as u64);
        for (r, x) in angles.raw.iter_mut().zip(raw) {
            *r = x as f32;
        }
    }
    if a.refine_steps > 0 {
        let (loss, _) = obj.eval(&angles, false)?;
        if loss < best.0 {
            best = (loss, angles.clone());
        }
    }
    let values: Vec<f64> = report
        .joints
        .iter()
        .map(|j| best.1.angle(0, j.screw))
        .collect();
    let seconds = started.elapsed().as_secs_f64();
    // Slides in the capture's units too, as `capture_joints` gives them.
    let capture_values: Option<Vec<f64>> = report.capture.map(|c| {
        report
            .joints
            .iter()
            .zip(&values)
            .map(|(j, &v)| match j.kind {
                screwsplat_math::JointKind::Revolute => v,
                screwsplat_math::JointKind::Prismatic => c.length_from(v),
            })
            .collect()
    });
    for (i, (j, v)) in report.joints.iter().zip(&values).enumerate() {
        if j.kind == screwsplat_math::JointKind::Revolute {
            println!(
                "joint {i} ({}): {:.4} rad ({:.2} deg)",
                j.kind,
                v,
                v.to_degrees()
            );
        } else if let Some(c) = &capture_values {
            println!(
                "joint {i} ({}): {:.4} ({:.4} capture units)",
                j.kind, v, c[i]
            );
        } else {
            println!("joint {i} ({}): {:.4}", j.kind, v);
        }
    }
    println!(
        "loss {:.5} (after the Bayesian optimisation {:.5}), {} views, {:.1} s",
        best.0,
        bo.best_value,
        views.cams.len(),
        seconds
    );
    if let Some(out) = &a.out {
        let mut json = serde_json::json!({
            "angles": values,
            "types": report.joints.iter().map(|j| j.kind).collect::<Vec<_>>(),
            "loss": best.0,
            "bo_loss": bo.best_value,
            "bo_angles": report.joints.iter().map(|j| bo_values[j.screw]).collect::<Vec<_>>(),
            "evaluations": bo.history.len(),
            "refine_steps": a.refine_steps,
            "views": views.cams.len(),
            "seconds": seconds,
        });
        if let Some(c) = capture_values {
            json["capture_angles"] = serde_json::json!(c);
        }
        write_file(out, &serde_json::to_vec_pretty(&json)?)?;
        println!("wrote {}", out.display());
    }
    Ok(())
}
