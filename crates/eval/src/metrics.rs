//! The paper's three kinds of metrics (Section 5.1, Appendix C.1) for a
//! fitted model against a dataset's ground truth, the `metrics.json` they
//! are saved as, and a row of the paper's Table 1.
//!
//! # Motion
//! Recovered joints are matched to ground-truth joints by
//! [`compare_joints`] (Hungarian matching on the axis angle, a type
//! mismatch costing 90 degrees more). A ground-truth joint left without a
//! match is a failure; recovered joints left over are extra. Per matched
//! pair: the axis angle error (degrees, sign-free), for two revolute
//! joints the distance between the axis lines (scene units, and in
//! millimetres assuming scene units are metres), and the largest joint
//! value error over the training configurations after removing the
//! arbitrary sign and offset.
//!
//! # Geometry
//! Evaluated at every training configuration `k`: the model posed at its
//! own recovered angles for `k` (its angles are relative to its reference
//! configuration, so the ground-truth values cannot be used directly) is
//! compared with the ground-truth samples of `k`. Ground truth exists for
//! every training configuration, and averaging over all of them measures
//! each part where the fit saw it, instead of at one arbitrary state. Per
//! configuration:
//!
//! - CD-s: the base part's mesh ([`Selection::Part`]`(0)`) against the
//!   `static` samples; the base never moves, so it is meshed once;
//! - CD-m: for each matched ground-truth joint `i`, the mesh of the part of
//!   the recovered joint it matched (part `screw + 1`) against the samples
//!   of the part joint `i` moves (`movable_<i+1>`);
//! - CD-w: the whole model's mesh against the `whole` samples.
//!
//! Meshes come from [`mesh_model`]; [`MetricsOptions::samples`] points
//! (2048) are drawn from each with a fixed seed. Each value is the
//! bidirectional Chamfer-L2 distance of [`screwsplat_geometry::chamfer()`]
//! (sum of the two mean squared nearest-neighbour distances) in scene
//! units squared. The headline CD-s and CD-w are means over the
//! configurations, CD-m the mean over matched joints of their means over
//! the configurations.
//!
//! **Units.** `metrics.json` keeps scene units squared. The paper's tables
//! label the Chamfer columns "mm", but their magnitudes (ScrewSplat's CD-w
//! 0.261 on objects about 0.4 m across, meshed with voxels of about 5 mm)
//! only fit the squared distance in m² multiplied by 1000, the convention of
//! the PARIS evaluation the paper compares with; squared millimetres would
//! mean sub-millimetre accuracy from 5 mm voxels. [`table_row`] therefore
//! prints Chamfer values times [`CHAMFER_TABLE_SCALE`] (10³), and the
//! position error in the paper's unit of 0.1 scene units
//! ([`POSITION_TABLE_UNIT`], "Pos., 0.1m").
//!
//! # Appearance
//! For every unseen evaluation configuration ([`Dataset::unseen_eval`]) the
//! two neighbouring training configurations `k` and `k + 1` are found by
//! its joint values when it and the training configurations have them (it
//! must equal their midpoint within [`PLACE_TOLERANCE`]), otherwise by its
//! name ending in `<k>.5` (`eval/1.5` lies between `train/1` and
//! `train/2`). The model is rendered whole at the midpoint of its own
//! angles in `k` and `k + 1`, over white as in training, from the camera of
//! every view, and compared with the view's image composited over white:
//! PSNR (dB, `10 log10(1 / MSE)` on `[0, 1]` values, the render clamped to
//! `[0, 1]`) and SSIM (3DGS's 11x11 Gaussian window) per view, averaged
//! over all views of all unseen configurations.
//!
//! **Identical images.** PSNR is infinite when a render equals its target
//! exactly. The MSE is floored at 10⁻¹² so such a view scores
//! [`PSNR_CAP_DB`] (120 dB), as the training logs do, keeping means finite
//! and JSON valid; [`AppearanceMetrics::capped_views`] counts them.
//!
//! # Refusals
//! The evaluation refuses (with an [`EvalError`]) a dataset without ground
//! truth, a model fitted to a different number of training configurations,
//! ground-truth joints without one value per configuration, recovered
//! joints that do not fit the model, and evaluation configurations that
//! cannot be placed. A part that cannot be meshed (no visible Gaussian, a
//! flat box, an empty surface) or ground truth without samples for a part
//! leaves that number out (`null`) with a line in [`Metrics::notes`].

use crate::error::{EvalError, Result};
use crate::motion::{JointLine, compare_joints};
use glam::DVec3;
use screwsplat_data::{Configuration, Dataset, GroundTruth, GtJoint};
use screwsplat_geometry::{chamfer, sample_surface};
use screwsplat_math::JointKind;
use screwsplat_model::Model;
use screwsplat_run::RunError;
use screwsplat_run::pose::check_model;
use screwsplat_run::view::WHITE;
use screwsplat_run::{
    JointReport, MeshOptions, RunReport, Selection, config_values, mesh_model, midpoint_values,
    posed_gaussians, render_gaussians, write_atomic,
};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Format tag of `metrics.json`.
pub const METRICS_FORMAT: &str = "screwsplat-metrics/1";

/// PSNR given to a view whose render equals its target (dB).
pub use screwsplat_render::PSNR_CAP_DB;

/// Factor from scene units squared to the Chamfer columns of the paper's
/// tables.
pub const CHAMFER_TABLE_SCALE: f64 = 1e3;

/// The unit of the paper's position column, in scene units (0.1 m).
pub const POSITION_TABLE_UNIT: f64 = 0.1;

/// Largest difference (radians or scene units) between an evaluation
/// configuration's joint values and the midpoint of two training
/// configurations for it to count as that midpoint.
pub const PLACE_TOLERANCE: f64 = 1e-4;

/// Settings of [`evaluate`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MetricsOptions {
    /// Resolution of the depth renders meshes are fused from.
    pub mesh: MeshOptions,
    /// Points sampled from each mesh (the paper's 2048).
    pub samples: usize,
    /// Seed of the mesh sampling.
    pub seed: u64,
    /// Whether to compute the geometry metrics (the slow part).
    pub geometry: bool,
    /// Whether to compute the appearance metrics.
    pub appearance: bool,
}

impl Default for MetricsOptions {
    /// The paper's protocol: 640x480 depth, 2048 samples, everything on.
    fn default() -> Self {
        Self {
            mesh: MeshOptions::default(),
            samples: 2048,
            seed: 0,
            geometry: true,
            appearance: true,
        }
    }
}

/// How one ground-truth joint was recovered.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointMetrics {
    /// Index of the ground-truth joint.
    pub truth: usize,
    /// Its name.
    pub name: String,
    /// Its type.
    #[serde(rename = "type")]
    pub kind: JointKind,
    /// Index of the matched recovered joint; `None` is a failure.
    pub recovered: Option<usize>,
    /// The matched joint's screw in the model (it moves part `screw + 1`).
    pub screw: Option<usize>,
    /// The matched joint's type.
    pub recovered_type: Option<JointKind>,
    /// Whether the matched joint has the right type.
    pub type_correct: bool,
    /// Axis angle error in degrees.
    pub angle_error_deg: Option<f64>,
    /// Distance between the axis lines (scene units), for two revolute
    /// joints.
    pub position_error: Option<f64>,
    /// The same in millimetres (scene units taken as metres).
    pub position_error_mm: Option<f64>,
    /// Largest joint value error over the training configurations after
    /// removing sign and offset (radians or scene units).
    pub value_error: Option<f64>,
    /// The value error in degrees, for revolute joints.
    pub value_error_deg: Option<f64>,
    /// The value error in millimetres, for prismatic joints.
    pub value_error_mm: Option<f64>,
}

/// Motion metrics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MotionMetrics {
    /// Ground-truth joints.
    pub truth_joints: usize,
    /// Recovered joints.
    pub recovered_joints: usize,
    /// Ground-truth joints without a match.
    pub failures: usize,
    /// Recovered joints matched to no ground-truth joint.
    pub extra_joints: usize,
    /// Whether as many joints were recovered as there are.
    pub count_correct: bool,
    /// Fraction of ground-truth joints matched with the right type.
    pub type_accuracy: f64,
    /// Mean axis angle error over matched joints (degrees).
    pub angle_error_deg: Option<f64>,
    /// Mean position error over matched revolute pairs (scene units).
    pub position_error: Option<f64>,
    /// The same in millimetres.
    pub position_error_mm: Option<f64>,
    /// Per ground-truth joint.
    pub joints: Vec<JointMetrics>,
    /// Indices of the extra recovered joints.
    pub extra: Vec<usize>,
    /// Indices of the recovered joints the fit flagged as weakly supported.
    #[serde(default)]
    pub weak: Vec<usize>,
}

/// Chamfer distances at one training configuration (scene units squared).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConfigGeometry {
    /// Name of the configuration.
    pub config: String,
    /// Base part against the static samples.
    pub cd_s: Option<f64>,
    /// Per ground-truth joint: its matched part against its part's samples.
    pub cd_m: Vec<Option<f64>>,
    /// Whole model against the whole-object samples.
    pub cd_w: Option<f64>,
}

/// Geometry metrics (see the module documentation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeometryMetrics {
    /// The unit of every distance here.
    pub units: String,
    /// Points sampled per mesh.
    pub samples: usize,
    /// Width of the depth renders.
    pub width: u32,
    /// Height of the depth renders.
    pub height: u32,
    /// Mean CD-s over configurations.
    pub cd_s: Option<f64>,
    /// Mean over matched joints of their mean CD-m over configurations.
    pub cd_m: Option<f64>,
    /// Mean CD-w over configurations.
    pub cd_w: Option<f64>,
    /// Per ground-truth joint, its mean CD-m over configurations.
    pub cd_m_per_joint: Vec<Option<f64>>,
    /// Per training configuration.
    pub configs: Vec<ConfigGeometry>,
}

/// Appearance at one unseen configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConfigAppearance {
    /// Name of the evaluation configuration.
    pub config: String,
    /// The two training configurations it lies between.
    pub between: [usize; 2],
    /// Views compared.
    pub views: usize,
    /// Mean PSNR over its views (dB).
    pub psnr_db: f64,
    /// Mean SSIM over its views.
    pub ssim: f64,
}

/// Appearance metrics (see the module documentation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AppearanceMetrics {
    /// Mean PSNR over all views of all unseen configurations (dB).
    pub psnr_db: Option<f64>,
    /// Mean SSIM over the same views.
    pub ssim: Option<f64>,
    /// Views compared.
    pub views: usize,
    /// Views whose PSNR was capped at [`PSNR_CAP_DB`].
    pub capped_views: usize,
    /// Per unseen configuration.
    pub configs: Vec<ConfigAppearance>,
}

/// Facts of the fit, when a report gave them.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FitFacts {
    /// Wall-clock seconds.
    pub seconds: Option<f64>,
    /// Peak memory in MiB.
    pub peak_memory_mib: Option<f64>,
    /// Steps run.
    pub iterations: Option<u64>,
}

/// Everything `metrics.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// [`METRICS_FORMAT`].
    pub format: String,
    /// Training configurations compared.
    pub configurations: usize,
    /// Motion metrics.
    pub motion: MotionMetrics,
    /// Geometry metrics, when computed.
    pub geometry: Option<GeometryMetrics>,
    /// Appearance metrics, when computed.
    pub appearance: Option<AppearanceMetrics>,
    /// Facts of the fit.
    pub fit: FitFacts,
    /// Why any number is missing.
    pub notes: Vec<String>,
}

/// Mean of the values present; `None` when there are none.
fn mean_of(values: impl IntoIterator<Item = Option<f64>>) -> Option<f64> {
    let (sum, n) = values
        .into_iter()
        .flatten()
        .fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    (n > 0).then(|| sum / n as f64)
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

fn line(kind: JointKind, axis: DVec3, point: DVec3) -> JointLine {
    JointLine {
        revolute: kind == JointKind::Revolute,
        axis,
        point,
    }
}

/// Motion metrics of `recovered` against the ground-truth joints `truth`
/// (see the module documentation).
pub fn motion_metrics(truth: &[GtJoint], recovered: &[JointReport]) -> MotionMetrics {
    let t_lines: Vec<JointLine> = truth
        .iter()
        .map(|g| line(g.kind, g.axis, g.point))
        .collect();
    let r_lines: Vec<JointLine> = recovered
        .iter()
        .map(|r| {
            line(
                r.kind,
                DVec3::from_array(r.axis),
                DVec3::from_array(r.origin),
            )
        })
        .collect();
    let t_values: Vec<Vec<f64>> = truth.iter().map(|g| g.values.clone()).collect();
    let r_values: Vec<Vec<f64>> = recovered.iter().map(|r| r.angles.clone()).collect();
    let joints: Vec<JointMetrics> = compare_joints(&t_lines, &t_values, &r_lines, &r_values)
        .into_iter()
        .map(|c| {
            let g = &truth[c.matched.truth];
            let r = c.matched.recovered.map(|i| &recovered[i]);
            let value_error = r.and_then(|_| finite(c.value_error));
            let revolute = g.kind == JointKind::Revolute;
            JointMetrics {
                truth: c.matched.truth,
                name: g.name.clone(),
                kind: g.kind,
                recovered: c.matched.recovered,
                screw: r.map(|r| r.screw),
                recovered_type: r.map(|r| r.kind),
                type_correct: c.matched.type_correct,
                angle_error_deg: r.and_then(|_| finite(c.matched.angle_error_deg)),
                position_error: c.matched.position_error.and_then(finite),
                position_error_mm: c.matched.position_error.and_then(finite).map(|p| p * 1e3),
                value_error,
                value_error_deg: value_error.filter(|_| revolute).map(f64::to_degrees),
                value_error_mm: value_error.filter(|_| !revolute).map(|v| v * 1e3),
            }
        })
        .collect();
    let failures = joints.iter().filter(|j| j.recovered.is_none()).count();
    let extra: Vec<usize> = (0..recovered.len())
        .filter(|r| !joints.iter().any(|j| j.recovered == Some(*r)))
        .collect();
    let position_error = mean_of(joints.iter().map(|j| j.position_error));
    MotionMetrics {
        truth_joints: truth.len(),
        recovered_joints: recovered.len(),
        failures,
        extra_joints: extra.len(),
        count_correct: truth.len() == recovered.len(),
        type_accuracy: if truth.is_empty() {
            1.0
        } else {
            joints.iter().filter(|j| j.type_correct).count() as f64 / truth.len() as f64
        },
        angle_error_deg: mean_of(joints.iter().map(|j| j.angle_error_deg)),
        position_error,
        position_error_mm: position_error.map(|p| p * 1e3),
        joints,
        extra,
        weak: (0..recovered.len())
            .filter(|&r| recovered[r].weak)
            .collect(),
    }
}

/// The bidirectional Chamfer-L2 distance between mesh samples and
/// ground-truth points, in scene units squared.
pub fn chamfer_distance(mesh_points: &[[f32; 3]], truth: &[DVec3]) -> Result<f64> {
    Ok(chamfer(mesh_points, truth)?.total())
}

/// PSNR (dB) of `render` against `target` ([`screwsplat_render::psnr`]),
/// the render clamped to `[0, 1]` first as a saved image would be.
pub fn psnr_capped(render: &[f32], target: &[f32]) -> Result<f64> {
    let clamped: Vec<f32> = render.iter().map(|v| v.clamp(0.0, 1.0)).collect();
    screwsplat_render::psnr(&clamped, target)
        .map_err(|e| EvalError::Options(format!("PSNR needs two finite images of one size: {e}")))
}

/// The training configurations `(k, k + 1)` an evaluation configuration
/// lies between (see the module documentation).
pub fn neighbours(ds: &Dataset, eval: &Configuration) -> Result<(usize, usize)> {
    let train = &ds.configurations;
    if let Some(v) = &eval.values {
        for k in 0..train.len().saturating_sub(1) {
            let (Some(a), Some(b)) = (&train[k].values, &train[k + 1].values) else {
                continue;
            };
            if a.len() == v.len()
                && b.len() == v.len()
                && v.iter()
                    .zip(a.iter().zip(b))
                    .all(|(x, (p, q))| (x - 0.5 * (p + q)).abs() <= PLACE_TOLERANCE)
            {
                return Ok((k, k + 1));
            }
        }
    }
    let leaf = eval.name.rsplit('/').next().unwrap_or(&eval.name);
    if let Ok(x) = leaf.parse::<f64>()
        && x.is_finite()
        && x >= 0.0
        && x.fract() == 0.5
    {
        let k = x.floor() as usize;
        if k + 1 < train.len() {
            return Ok((k, k + 1));
        }
    }
    Err(EvalError::Unplaced {
        name: eval.name.clone(),
    })
}

/// Checks the dataset, model and recovered joints belong together; returns
/// the ground truth.
fn check_inputs<'a>(
    model: &Model,
    joints: &[JointReport],
    ds: &'a Dataset,
) -> Result<&'a GroundTruth> {
    check_model(model)?;
    let gt = ds.ground_truth.as_ref().ok_or(EvalError::NoGroundTruth)?;
    let k = ds.configurations.len();
    if k != model.n_configs() {
        return Err(EvalError::ConfigCount {
            dataset: k,
            model: model.n_configs(),
        });
    }
    for (i, g) in gt.joints.iter().enumerate() {
        if g.values.len() != k {
            return Err(EvalError::Joints(format!(
                "ground-truth joint {i} ({:?}) has {} values for {k} training configurations",
                g.name,
                g.values.len()
            )));
        }
        if !(g.axis.is_finite() && g.point.is_finite() && g.axis.length_squared() > 0.0) {
            return Err(EvalError::Joints(format!(
                "ground-truth joint {i} ({:?}) has a zero or non-finite axis or point",
                g.name
            )));
        }
    }
    for (i, r) in joints.iter().enumerate() {
        if r.angles.len() != k {
            return Err(EvalError::Joints(format!(
                "recovered joint {i} has {} angles for {k} training configurations",
                r.angles.len()
            )));
        }
        if r.screw >= model.screws.len() {
            return Err(EvalError::Joints(format!(
                "recovered joint {i} names screw {}, but the model has {} screws",
                r.screw,
                model.screws.len()
            )));
        }
        let kind = model.screws.items[r.screw].kind;
        if kind != r.kind {
            return Err(EvalError::Joints(format!(
                "recovered joint {i} is {} but screw {} of the model is {}",
                r.kind.as_str(),
                r.screw,
                kind.as_str()
            )));
        }
        let axis = DVec3::from_array(r.axis);
        if !(axis.is_finite() && axis.length_squared() > 0.0)
            || r.origin.iter().chain(&r.angles).any(|v| !v.is_finite())
        {
            return Err(EvalError::Joints(format!(
                "recovered joint {i} has a zero or non-finite axis, origin or angle"
            )));
        }
    }
    Ok(gt)
}

/// All metrics of `model` with its recovered `joints` (from
/// [`crate::read_report`] or [`crate::joints_from_model`]) against the
/// ground truth of `ds`; `facts` adds the fit's time and memory.
pub fn evaluate(
    model: &Model,
    joints: &[JointReport],
    ds: &Dataset,
    facts: Option<&RunReport>,
    opts: &MetricsOptions,
) -> Result<Metrics> {
    let gt = check_inputs(model, joints, ds)?;
    if opts.samples == 0 {
        return Err(EvalError::Options(
            "at least one point per mesh must be sampled".into(),
        ));
    }
    let mut notes = Vec::new();
    let motion = motion_metrics(&gt.joints, joints);
    for j in motion.joints.iter().filter(|j| j.recovered.is_none()) {
        notes.push(format!(
            "ground-truth joint {} ({:?}) was not recovered: no motion errors or CD-m for it",
            j.truth, j.name
        ));
    }
    let geometry = if opts.geometry {
        Some(geometry_metrics(model, &motion, ds, gt, opts, &mut notes)?)
    } else {
        None
    };
    let appearance = if opts.appearance {
        Some(appearance_metrics(model, ds, &mut notes)?)
    } else {
        None
    };
    Ok(Metrics {
        format: METRICS_FORMAT.into(),
        configurations: ds.configurations.len(),
        motion,
        geometry,
        appearance,
        fit: facts
            .map(|f| FitFacts {
                // 0 is what a report that does not say reads as.
                seconds: Some(f.seconds).filter(|v| *v > 0.0),
                peak_memory_mib: Some(f.peak_memory_mib).filter(|v| *v > 0.0),
                iterations: Some(f.iterations).filter(|v| *v > 0),
            })
            .unwrap_or_default(),
        notes,
    })
}

/// Ground-truth points of one part at one configuration.
fn truth_points<'a>(
    gt: &'a GroundTruth,
    config: &str,
    part: impl Fn(&screwsplat_data::SurfaceSamples) -> bool,
) -> Option<&'a [DVec3]> {
    gt.samples
        .iter()
        .find(|s| s.config == config && part(s) && !s.points.is_empty())
        .map(|s| s.points.as_slice())
}

/// Mesh samples of `selection` at `values`, or a note saying why not.
fn mesh_samples(
    model: &Model,
    values: &[f64],
    selection: Selection,
    opts: &MetricsOptions,
) -> std::result::Result<Vec<[f32; 3]>, String> {
    let m = mesh_model(model, values, selection, &opts.mesh).map_err(|e| e.to_string())?;
    sample_surface(&m.mesh, opts.samples, opts.seed).map_err(|e| format!("{selection}: {e}"))
}

/// Geometry metrics (see the module documentation).
pub fn geometry_metrics(
    model: &Model,
    motion: &MotionMetrics,
    ds: &Dataset,
    gt: &GroundTruth,
    opts: &MetricsOptions,
    notes: &mut Vec<String>,
) -> Result<GeometryMetrics> {
    let cd = |mesh: &std::result::Result<Vec<[f32; 3]>, String>,
              truth: Option<&[DVec3]>,
              what: String,
              notes: &mut Vec<String>| {
        match (mesh, truth) {
            (Ok(m), Some(t)) => match chamfer_distance(m, t) {
                Ok(v) => Some(v),
                Err(e) => {
                    notes.push(format!("{what}: {e}"));
                    None
                }
            },
            (Err(e), _) => {
                notes.push(format!("{what}: cannot mesh the model: {e}"));
                None
            }
            (_, None) => {
                notes.push(format!("{what}: the ground truth has no samples"));
                None
            }
        }
    };
    // The base does not move, so one mesh serves every configuration.
    let base = mesh_samples(model, &config_values(model, 0)?, Selection::Part(0), opts);
    let mut configs = Vec::new();
    for (k, c) in ds.configurations.iter().enumerate() {
        let values = config_values(model, k)?;
        let name = &c.name;
        let cd_s = cd(
            &base,
            truth_points(gt, name, |s| s.part == "static"),
            format!("CD-s at {name}"),
            notes,
        );
        let whole = mesh_samples(model, &values, Selection::Whole, opts);
        let cd_w = cd(
            &whole,
            truth_points(gt, name, |s| s.part == "whole"),
            format!("CD-w at {name}"),
            notes,
        );
        let cd_m = motion
            .joints
            .iter()
            .map(|j| {
                let screw = j.screw?;
                let part = mesh_samples(model, &values, Selection::Part(screw + 1), opts);
                let movable = format!("movable_{}", j.truth + 1);
                cd(
                    &part,
                    truth_points(gt, name, |s| {
                        s.joint == Some(j.truth) || (s.joint.is_none() && s.part == movable)
                    }),
                    format!("CD-m of joint {} at {name}", j.truth),
                    notes,
                )
            })
            .collect();
        configs.push(ConfigGeometry {
            config: name.clone(),
            cd_s,
            cd_m,
            cd_w,
        });
    }
    let cd_m_per_joint: Vec<Option<f64>> = (0..motion.joints.len())
        .map(|j| mean_of(configs.iter().map(|c| c.cd_m[j])))
        .collect();
    Ok(GeometryMetrics {
        units: "scene units squared (the paper's tables show them times 1000)".into(),
        samples: opts.samples,
        width: opts.mesh.width,
        height: opts.mesh.height,
        cd_s: mean_of(configs.iter().map(|c| c.cd_s)),
        cd_m: mean_of(cd_m_per_joint.iter().copied()),
        cd_w: mean_of(configs.iter().map(|c| c.cd_w)),
        cd_m_per_joint,
        configs,
    })
}

/// Appearance metrics (see the module documentation).
pub fn appearance_metrics(
    model: &Model,
    ds: &Dataset,
    notes: &mut Vec<String>,
) -> Result<AppearanceMetrics> {
    let unseen = ds.unseen_eval();
    if unseen.is_empty() {
        notes.push("the dataset has no unseen evaluation configuration: no PSNR or SSIM".into());
    }
    let (mut psnrs, mut ssims, mut capped) = (Vec::new(), Vec::new(), 0usize);
    let mut configs = Vec::new();
    for e in unseen {
        let (a, b) = neighbours(ds, e)?;
        let g = posed_gaussians(model, &midpoint_values(model, a, b)?, Selection::Whole)?;
        let (mut p_sum, mut s_sum) = (0.0, 0.0);
        for f in &e.frames {
            let k = f.camera.intrinsics;
            if (f.image.width(), f.image.height()) != (k.width, k.height) {
                return Err(EvalError::ImageSize {
                    what: format!("image {} of {}", f.name, e.name),
                    got_w: f.image.width(),
                    got_h: f.image.height(),
                    want_w: k.width,
                    want_h: k.height,
                });
            }
            let view = render_gaussians(&g, &f.camera, WHITE)?;
            let render: Vec<f32> = view.rgb.iter().map(|v| v.clamp(0.0, 1.0)).collect();
            let target = f.rgb_over_white();
            let p = psnr_capped(&render, &target)?;
            if p >= PSNR_CAP_DB {
                capped += 1;
            }
            let s = screwsplat_render::ssim(&render, &target, k.width as usize, k.height as usize)?
                as f64;
            p_sum += p;
            s_sum += s;
            psnrs.push(p);
            ssims.push(s);
        }
        let n = e.frames.len();
        if n == 0 {
            notes.push(format!("evaluation configuration {} has no views", e.name));
            continue;
        }
        configs.push(ConfigAppearance {
            config: e.name.clone(),
            between: [a, b],
            views: n,
            psnr_db: p_sum / n as f64,
            ssim: s_sum / n as f64,
        });
    }
    Ok(AppearanceMetrics {
        psnr_db: mean_of(psnrs.iter().copied().map(Some)),
        ssim: mean_of(ssims.iter().copied().map(Some)),
        views: psnrs.len(),
        capped_views: capped,
        configs,
    })
}

/// Writes `metrics.json` (pretty JSON, atomically).
pub fn write_metrics(path: &Path, m: &Metrics) -> Result<()> {
    let mut bytes = serde_json::to_vec_pretty(m).map_err(|e| RunError::Format {
        path: path.to_path_buf(),
        message: format!("cannot encode metrics: {e}"),
    })?;
    bytes.push(b'\n');
    Ok(write_atomic(path, &bytes)?)
}

/// Reads a `metrics.json` written by [`write_metrics`].
pub fn read_metrics(path: &Path) -> Result<Metrics> {
    let bytes = std::fs::read(path).map_err(|source| RunError::Io {
        path: path.to_path_buf(),
        action: "cannot read the metrics",
        source,
    })?;
    let m: Metrics = serde_json::from_slice(&bytes).map_err(|e| RunError::Format {
        path: path.to_path_buf(),
        message: format!("not a metrics file: {e}"),
    })?;
    if m.format != METRICS_FORMAT {
        return Err(RunError::Format {
            path: path.to_path_buf(),
            message: format!("format {:?}, expected {METRICS_FORMAT:?}", m.format),
        }
        .into());
    }
    Ok(m)
}

/// The header and separator lines of the Markdown table [`table_row`]
/// fills, in the column order of the paper's Table 1.
pub fn table_header() -> String {
    "| Object | CD-s | CD-m | CD-w | Ang. (deg) | Pos. (0.1 m) | PSNR | SSIM | Fit time | Peak memory |\n\
     |---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
        .into()
}

/// One Markdown row in the layout of the paper's Table 1: Chamfer
/// distances times 10³ (3 decimals), mean axis angle error in degrees,
/// mean revolute position error in units of 0.1 scene units, PSNR (2
/// decimals) and SSIM (3 decimals), then the fit's time (minutes) and peak
/// memory (MiB). Missing numbers print as `-`; a failed joint is marked
/// after the angle error.
pub fn table_row(name: &str, m: &Metrics) -> String {
    let num = |v: Option<f64>, scale: f64, digits: usize| match v {
        Some(v) if v.is_finite() => format!("{:.*}", digits, v * scale),
        _ => "-".to_string(),
    };
    let g = m.geometry.as_ref();
    let a = m.appearance.as_ref();
    let mut ang = num(m.motion.angle_error_deg, 1.0, 3);
    if m.motion.failures > 0 {
        ang.push_str(&format!(" ({} failed)", m.motion.failures));
    }
    let cells = [
        name.replace('|', "\\|"),
        num(g.and_then(|g| g.cd_s), CHAMFER_TABLE_SCALE, 3),
        num(g.and_then(|g| g.cd_m), CHAMFER_TABLE_SCALE, 3),
        num(g.and_then(|g| g.cd_w), CHAMFER_TABLE_SCALE, 3),
        ang,
        num(m.motion.position_error, 1.0 / POSITION_TABLE_UNIT, 3),
        num(a.and_then(|a| a.psnr_db), 1.0, 2),
        num(a.and_then(|a| a.ssim), 1.0, 3),
        m.fit
            .seconds
            .filter(|s| s.is_finite())
            .map_or("-".into(), |s| format!("{:.1} min", s / 60.0)),
        m.fit
            .peak_memory_mib
            .filter(|s| s.is_finite() && *s > 0.0)
            .map_or("-".into(), |s| format!("{s:.0} MiB")),
    ];
    format!("| {} |", cells.join(" | "))
}

/// Header of the recognition table [`recognition_row`] fills.
pub fn recognition_header() -> String {
    "| Object | Variant | Seed | Joints (truth) | Types | Axis error (deg) | Position error (mm) | Value error | Fit time |\n\
     |---|---|---:|---|---|---|---|---|---:|"
        .into()
}

/// One Markdown row of the recognition table: how many joints were found
/// against the truth (extras and failures named), whether every matched
/// type is right, and per ground-truth joint (in order, `/`-separated) the
/// axis angle error, the revolute position error and the largest joint
/// value error (degrees or millimetres); `-` where a number does not apply
/// and `x` for a joint that was not recovered.
pub fn recognition_row(object: &str, variant: &str, seed: u64, m: &Metrics) -> String {
    let mo = &m.motion;
    let mut count = format!("{} ({})", mo.recovered_joints, mo.truth_joints);
    if !mo.count_correct {
        count = format!("**{count}**");
    }
    if !mo.weak.is_empty() {
        count.push_str(&format!(", {} weak", mo.weak.len()));
    }
    let wrong: Vec<String> = mo
        .joints
        .iter()
        .filter(|j| j.recovered.is_some() && !j.type_correct)
        .map(|j| j.name.clone())
        .collect();
    let types = if mo.failures > 0 {
        format!("**{} not found**", mo.failures)
    } else if wrong.is_empty() {
        "right".to_string()
    } else {
        format!("**wrong: {}**", wrong.join(", "))
    };
    let per = |f: &dyn Fn(&JointMetrics) -> Option<String>| {
        mo.joints
            .iter()
            .map(|j| {
                if j.recovered.is_none() {
                    "x".to_string()
                } else {
                    f(j).unwrap_or_else(|| "-".into())
                }
            })
            .collect::<Vec<_>>()
            .join(" / ")
    };
    let axis = per(&|j| j.angle_error_deg.map(|v| format!("{v:.3}")));
    let pos = per(&|j| j.position_error_mm.map(|v| format!("{v:.2}")));
    let value = per(&|j| {
        j.value_error_deg
            .map(|v| format!("{v:.2} deg"))
            .or_else(|| j.value_error_mm.map(|v| format!("{v:.2} mm")))
    });
    let time = m
        .fit
        .seconds
        .filter(|s| s.is_finite())
        .map_or("-".into(), |s| format!("{:.1} min", s / 60.0));
    let cells = [
        object.replace('|', "\\|"),
        variant.replace('|', "\\|"),
        seed.to_string(),
        count,
        types,
        axis,
        pos,
        value,
        time,
    ];
    format!("| {} |", cells.join(" | "))
}

/// Whether a fit recovered exactly the true joints, each of the right type.
pub fn structure_correct(m: &Metrics) -> bool {
    let mo = &m.motion;
    mo.count_correct && mo.failures == 0 && mo.joints.iter().all(|j| j.type_correct)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid_points() -> Vec<DVec3> {
        // A 10 x 10 x 10 lattice with spacing 0.125, exact in f32 too.
        (0..1000)
            .map(|i| DVec3::new((i % 10) as f64, ((i / 10) % 10) as f64, (i / 100) as f64) * 0.125)
            .collect()
    }

    fn as_f32(p: &[DVec3]) -> Vec<[f32; 3]> {
        p.iter().map(|p| p.as_vec3().to_array()).collect()
    }

    #[test]
    fn chamfer_of_identical_sets_is_zero() {
        let p = grid_points();
        assert_eq!(chamfer_distance(&as_f32(&p), &p).unwrap(), 0.0);
    }

    #[test]
    fn chamfer_of_a_small_shift_is_its_square_per_direction() {
        let p = grid_points();
        let d = DVec3::new(0.02, -0.01, 0.0);
        let shifted: Vec<DVec3> = p.iter().map(|q| *q + d).collect();
        let c = chamfer(&as_f32(&shifted), &p).unwrap();
        // Within half the spacing every point's nearest neighbour is its
        // own copy: |d|^2 = 5e-4 each way.
        // (The shifted set is rounded to f32, hence the tolerance.)
        assert!((c.a_to_b - 5e-4).abs() < 1e-8, "{c:?}");
        assert!((c.b_to_a - 5e-4).abs() < 1e-8, "{c:?}");
        let total = chamfer_distance(&as_f32(&shifted), &p).unwrap();
        assert!((total - 1e-3).abs() < 2e-8);
        assert!(chamfer_distance(&[], &p).is_err());
    }

    #[test]
    fn psnr_of_an_image_with_itself_is_capped() {
        let a = vec![0.25f32; 30];
        assert_eq!(psnr_capped(&a, &a).unwrap(), PSNR_CAP_DB);
        // Uniform error 0.1: MSE 0.01, 20 dB.
        let b = vec![0.35f32; 30];
        assert!((psnr_capped(&b, &a).unwrap() - 20.0).abs() < 1e-5);
        // Renders are clamped to [0, 1] before comparing.
        let over = vec![1.5f32; 30];
        assert_eq!(psnr_capped(&over, &[1.0; 30]).unwrap(), PSNR_CAP_DB);
        assert!(psnr_capped(&a, &a[..3]).is_err());
        assert!(psnr_capped(&[f32::NAN; 3], &[0.0; 3]).is_err());
    }

    #[test]
    fn ssim_of_one_pixel_matches_the_formula() {
        // One pixel, zero-padded 11x11 window: every local statistic is the
        // centre weight W times the pixel's value (or product), so
        // mu = W x, sigma^2 = W x^2 - (W x)^2, sigma_xy = W x y - W^2 x y.
        let half = 5.0f64;
        let taps: Vec<f64> = (0..11)
            .map(|i| (-((i as f64 - half).powi(2)) / (2.0 * 1.5 * 1.5)).exp())
            .collect();
        let w = (taps[5] / taps.iter().sum::<f64>()).powi(2);
        let (c1, c2) = (0.01f64.powi(2), 0.03f64.powi(2));
        let ssim1 = |x: f64, y: f64| {
            let (mx, my) = (w * x, w * y);
            let (sx, sy, sxy) = (
                w * x * x - mx * mx,
                w * y * y - my * my,
                w * x * y - mx * my,
            );
            (2.0 * mx * my + c1) * (2.0 * sxy + c2) / ((mx * mx + my * my + c1) * (sx + sy + c2))
        };
        let a = [0.5f32, 0.2, 0.9];
        let b = [0.25f32, 0.2, 0.1];
        let hand = (0..3).map(|c| ssim1(a[c] as f64, b[c] as f64)).sum::<f64>() / 3.0;
        let got = screwsplat_render::ssim(&a, &b, 1, 1).unwrap() as f64;
        assert!((got - hand).abs() < 1e-5, "ssim {got}, by hand {hand}");
        assert!(hand < 0.99, "a case that is not trivially 1: {hand}");
        assert!((screwsplat_render::ssim(&a, &a, 1, 1).unwrap() - 1.0).abs() < 1e-6);
    }

    fn config(name: &str, values: Option<Vec<f64>>) -> Configuration {
        Configuration {
            name: name.into(),
            values,
            frames: Vec::new(),
        }
    }

    fn three_configs() -> Dataset {
        Dataset {
            source: Default::default(),
            format: screwsplat_data::Format::Memory,
            configurations: (0..3)
                .map(|k| config(&format!("train/{k}"), Some(vec![0.2 * k as f64])))
                .collect(),
            eval: Vec::new(),
            ground_truth: None,
            capture: None,
            left_out: Vec::new(),
        }
    }

    #[test]
    fn neighbours_come_from_values_then_names() {
        let ds = three_configs();
        // By values: 0.3 is the midpoint of configurations 1 and 2, whatever
        // the name says.
        let e = config("eval/0.5", Some(vec![0.3]));
        assert_eq!(neighbours(&ds, &e).unwrap(), (1, 2));
        // By name when values are absent.
        assert_eq!(neighbours(&ds, &config("eval/1.5", None)).unwrap(), (1, 2));
        assert_eq!(neighbours(&ds, &config("0.5", None)).unwrap(), (0, 1));
        for bad in ["eval/2.5", "eval/1", "eval/mid", "eval/-0.5", "eval/NaN"] {
            let e = neighbours(&ds, &config(bad, None)).unwrap_err();
            assert!(e.to_string().contains(bad), "{e}");
        }
        // Values that are no midpoint fall back to the name.
        assert_eq!(
            neighbours(&ds, &config("eval/0.5", Some(vec![0.7]))).unwrap(),
            (0, 1)
        );
    }

    #[test]
    fn motion_counts_failures_extras_and_types() {
        let gt = |kind, axis: DVec3| GtJoint {
            name: "j".into(),
            kind,
            axis,
            point: DVec3::ZERO,
            values: vec![0.0, 1.0],
            eval_values: Vec::new(),
            limits: [0.0, 1.0],
        };
        let rec = |kind, axis: [f64; 3], origin: [f64; 3]| JointReport {
            kind,
            axis,
            origin,
            angles: vec![0.5, -0.5],
            limits: [-0.5, 0.5],
            confidence: 0.9,
            screw: 0,
            gaussians: 0,
            fold_cost: None,
            part_share: None,
            weak: false,
        };
        let truth = [gt(JointKind::Revolute, DVec3::Z)];
        let m = motion_metrics(
            &truth,
            &[
                rec(JointKind::Revolute, [0.0, 0.0, -1.0], [0.003, 0.004, 0.0]),
                rec(JointKind::Prismatic, [1.0, 0.0, 0.0], [0.0; 3]),
            ],
        );
        assert_eq!(
            (m.failures, m.extra_joints, m.extra.clone()),
            (0, 1, vec![1])
        );
        assert!(!m.count_correct);
        assert_eq!(m.type_accuracy, 1.0);
        let j = &m.joints[0];
        assert!(j.angle_error_deg.unwrap() < 1e-9);
        assert!((j.position_error_mm.unwrap() - 5.0).abs() < 1e-9);
        // Axis flipped, values negated: no value error.
        assert!(j.value_error.unwrap() < 1e-12);
        assert!(j.value_error_deg.is_some() && j.value_error_mm.is_none());
        let none = motion_metrics(&truth, &[]);
        assert_eq!((none.failures, none.type_accuracy), (1, 0.0));
        assert!(none.joints[0].angle_error_deg.is_none());
    }

    #[test]
    fn table_rows_use_the_paper_units() {
        let m = Metrics {
            format: METRICS_FORMAT.into(),
            configurations: 5,
            motion: motion_metrics(&[], &[]),
            geometry: Some(GeometryMetrics {
                units: String::new(),
                samples: 2048,
                width: 640,
                height: 480,
                cd_s: Some(0.000319),
                cd_m: None,
                cd_w: Some(0.000261),
                cd_m_per_joint: Vec::new(),
                configs: Vec::new(),
            }),
            appearance: None,
            fit: FitFacts {
                seconds: Some(480.0),
                peak_memory_mib: Some(2867.0),
                iterations: None,
            },
            notes: Vec::new(),
        };
        let mut m = m;
        m.motion.angle_error_deg = Some(0.084);
        m.motion.position_error = Some(0.001);
        let row = table_row("laptop|x", &m);
        assert_eq!(
            row,
            "| laptop\\|x | 0.319 | - | 0.261 | 0.084 | 0.010 | - | - | 8.0 min | 2867 MiB |"
        );
        assert_eq!(
            table_header().lines().next().unwrap().matches('|').count(),
            row.matches('|').count() - 1
        );
    }
}
