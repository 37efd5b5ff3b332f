//! A model posed at joint values: the Gaussians the rasterizer draws.
//!
//! Two selections of a model are posed:
//!
//! - [`Selection::Whole`]: the model as training renders it. Every
//!   part-aware Gaussian is replicated into its base copy and one copy per
//!   active screw (confidence above the model's `min_confidence`), each copy's opacity
//!   scaled by its part probability (and the screw's confidence), by
//!   [`screwsplat_model::replicate`]; copy `j + 1` is then moved by
//!   `exp([S_j] theta_j)`.
//! - [`Selection::Part`]`(p)`: the hard segmentation of part `p`. Only the
//!   Gaussians whose most probable part is `p` ([`Model::dominant_part`]),
//!   each once, at full opacity, moved rigidly by part `p`'s motion (none
//!   for the base). This is what a part looks like as a rigid body of its
//!   own, without the fractional copies that belong to other parts.
//!
//! Joint values are free: unlike the model's bounded per-configuration
//! angles they may be any finite number, so a model can be shown beyond
//! the range it was fitted on. Motions are computed in f64 and applied in
//! f32, as in replication, so posing at a training configuration's angles
//! reproduces what training rendered.

use crate::error::{Result, RunError};
use glam::{DQuat, DVec3};
use screwsplat_math::{JointKind, Rigid};
use screwsplat_model::{JointAngles, Model, replicate};
use screwsplat_render::{Gaussians, Labels, sh_coeffs_for_degree};
use serde::{Deserialize, Serialize};

/// Gaussians with an effective opacity below this do not count towards a
/// posed bounding box, as in the official evaluation code (0.005), so that
/// nearly transparent copies do not inflate the meshing grid.
pub const BOUNDS_MIN_OPACITY: f32 = 0.005;

/// Which Gaussians of a model to pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Selection {
    /// All of them, replicated as in training.
    Whole,
    /// The Gaussians whose most probable part is this one (0 = base,
    /// `j + 1` = the part moved by screw `j`), each once at full opacity.
    Part(usize),
}

impl std::fmt::Display for Selection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Whole => write!(f, "the whole model"),
            Self::Part(0) => write!(f, "part 0 (the base)"),
            Self::Part(p) => write!(f, "part {p} (moved by screw {})", p - 1),
        }
    }
}

/// Checks everything posing relies on: tensor shapes and finiteness, the
/// part count against the screws, the joint angles against the screws, and
/// the SH degree against the stored coefficients.
pub fn check_model(model: &Model) -> Result<()> {
    let g = &model.gaussians;
    g.validate()?;
    model.screws.validate()?;
    if g.n_parts != model.screws.len() + 1 {
        return Err(RunError::Model(format!(
            "the Gaussians have {} parts but there are {} screws (expected {} parts)",
            g.n_parts,
            model.screws.len(),
            model.screws.len() + 1
        )));
    }
    if g.n_parts > u16::MAX as usize {
        return Err(RunError::Model(format!(
            "{} parts are too many to label",
            g.n_parts
        )));
    }
    model.angles.validate(&model.screws)?;
    if model.sh_degree > 3 || sh_coeffs_for_degree(model.sh_degree) > g.sh_coeffs {
        return Err(RunError::Model(format!(
            "SH degree {} needs more than the {} stored coefficients",
            model.sh_degree, g.sh_coeffs
        )));
    }
    Ok(())
}

/// The model's joint value of every screw in training configuration `k`.
pub fn config_values(model: &Model, k: usize) -> Result<Vec<f64>> {
    let count = model.n_configs();
    if k >= count {
        return Err(RunError::ConfigIndex { index: k, count });
    }
    Ok((0..model.screws.len())
        .map(|j| model.angles.angle(k, j))
        .collect())
}

/// Per screw, the midpoint of the model's joint values in training
/// configurations `a` and `b`.
pub fn midpoint_values(model: &Model, a: usize, b: usize) -> Result<Vec<f64>> {
    let va = config_values(model, a)?;
    let vb = config_values(model, b)?;
    Ok(va.iter().zip(&vb).map(|(x, y)| 0.5 * (x + y)).collect())
}

/// Checks that `values` holds one finite value per screw.
pub fn check_values(model: &Model, values: &[f64]) -> Result<()> {
    if values.len() != model.screws.len() {
        return Err(RunError::ValueCount {
            expected: model.screws.len(),
            got: values.len(),
        });
    }
    if let Some((index, &value)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(RunError::NonFiniteValue { index, value });
    }
    Ok(())
}

/// A rigid motion in the f32 form replication applies.
#[derive(Debug, Clone, Copy)]
struct Motion {
    /// Rotation, row-major.
    r: [f32; 9],
    t: [f32; 3],
    /// The rotation as a `(w, x, y, z)` quaternion.
    q: [f32; 4],
    /// Whether the rotation is not the identity by construction.
    rotates: bool,
}

impl Motion {
    const IDENTITY: Motion = Motion {
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        t: [0.0; 3],
        q: [1.0, 0.0, 0.0, 0.0],
        rotates: false,
    };

    fn of(m: &Rigid, q: DQuat, rotates: bool) -> Self {
        Self {
            r: m.rotation.transpose().to_cols_array().map(|x| x as f32),
            t: m.translation.to_array().map(|x| x as f32),
            q: [q.w, q.x, q.y, q.z].map(|x| x as f32),
            rotates,
        }
    }

    fn point(&self, p: [f32; 3]) -> [f32; 3] {
        let a = &self.r;
        [
            a[0] * p[0] + a[1] * p[1] + a[2] * p[2] + self.t[0],
            a[3] * p[0] + a[4] * p[1] + a[5] * p[2] + self.t[1],
            a[6] * p[0] + a[7] * p[1] + a[8] * p[2] + self.t[2],
        ]
    }

    /// `q_R ⊗ q` (Hamilton product, `(w, x, y, z)`).
    fn quat(&self, b: [f32; 4]) -> [f32; 4] {
        let a = self.q;
        [
            a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
            a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
            a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
            a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
        ]
    }
}

/// The motion of every part at `values` (part 0 stays put).
fn part_motions(model: &Model, values: &[f64]) -> Vec<Motion> {
    std::iter::once(Motion::IDENTITY)
        .chain(values.iter().enumerate().map(|(j, &theta)| {
            let s = model.screws.screw(j);
            let m = s.exp(theta);
            match s.kind {
                JointKind::Revolute => Motion::of(&m, DQuat::from_axis_angle(s.w, theta), true),
                JointKind::Prismatic => Motion::of(&m, DQuat::IDENTITY, false),
            }
        }))
        .collect()
}

/// The Gaussians of `selection` posed at `values` (one per screw, radians
/// or scene units), ready to render, labelled by part (label `p` for part
/// `p`, as many labels as the model has parts). See the module
/// documentation for what each selection holds.
pub fn posed_gaussians(model: &Model, values: &[f64], selection: Selection) -> Result<Gaussians> {
    check_model(model)?;
    check_values(model, values)?;
    let motions = part_motions(model, values);
    let g = &model.gaussians;
    let n_parts = g.n_parts;
    let sh_out = sh_coeffs_for_degree(model.sh_degree);
    match selection {
        Selection::Whole => {
            // Replicated at zero angles, then moved: replication then only
            // decides which copies exist and their opacity, and the motion
            // may use values outside the model's bounded angle range.
            let zero = JointAngles::new(1, &model.screws.kinds());
            let (mut out, map, _) =
                replicate(g, &model.screws, &zero, 0, &model.replicate_options());
            for (r, &p) in map.part.iter().enumerate() {
                let m = &motions[p as usize];
                if p == 0 {
                    continue;
                }
                out.means[r] = m.point(out.means[r]);
                out.quats[r] = m.quat(out.quats[r]);
                if let (Some(frames), true) = (out.sh_frame.as_mut(), m.rotates) {
                    frames[r] = m.r;
                }
            }
            Ok(out)
        }
        Selection::Part(p) => {
            if p >= n_parts {
                return Err(RunError::PartIndex {
                    part: p,
                    count: n_parts,
                });
            }
            let m = &motions[p];
            let mut out = Gaussians {
                sh_coeffs: sh_out,
                sh_degree: model.sh_degree,
                ..Gaussians::default()
            };
            let stride = g.sh_coeffs * 3;
            for i in (0..g.len()).filter(|&i| model.dominant_part(i) == p) {
                out.means.push(m.point(g.means[i]));
                out.quats.push(m.quat(g.quats[i]));
                out.log_scales.push(g.log_scales[i]);
                out.opacity_logits.push(g.opacity_logits[i]);
                out.sh
                    .extend_from_slice(&g.sh[i * stride..i * stride + sh_out * 3]);
            }
            let n = out.len();
            if m.rotates {
                out.sh_frame = Some(vec![m.r; n]);
            }
            out.labels = Some(Labels {
                ids: vec![p as u16; n],
                count: n_parts,
            });
            Ok(out)
        }
    }
}

/// Centres of the Gaussians whose effective opacity (`sigmoid(logit)`
/// times the opacity multiplier) is at least `min_opacity`.
pub fn visible_centres(g: &Gaussians, min_opacity: f32) -> Vec<DVec3> {
    g.means
        .iter()
        .zip(&g.opacity_logits)
        .enumerate()
        .filter(|&(i, (_, &logit))| {
            let op = 1.0 / (1.0 + (-logit).exp());
            let scale = g
                .opacity_scale
                .as_ref()
                .and_then(|s| s.get(i).copied())
                .unwrap_or(1.0);
            op * scale >= min_opacity
        })
        .map(|(_, (m, _))| DVec3::from_array(m.map(f64::from)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use screwsplat_math::Screw;
    use screwsplat_model::{ACTIVE_CONFIDENCE, ReplicateOptions};
    use screwsplat_model::{PartGaussians, ScrewPrimitive, Screws};
    use screwsplat_render::ALPHA_MIN;

    /// Three Gaussians, one mostly on each part; a revolute screw about a
    /// vertical axis through (0.1, 0, 0) and a prismatic one along y.
    fn model() -> Model {
        let mut g = PartGaussians::empty(4, 3);
        let sh: Vec<f32> = (0..12).map(|i| 0.01 * i as f32).collect();
        for (i, p) in [[0.0, 0.0, 0.0], [0.2, 0.0, 0.1], [0.0, 0.3, -0.1]]
            .into_iter()
            .enumerate()
        {
            let mut logits = [0.0f32; 3];
            logits[i] = 3.0;
            g.push(p, [0.9, 0.1, 0.0, 0.2], [-4.0; 3], 2.0, &sh, &logits);
        }
        let screws = Screws {
            items: vec![
                ScrewPrimitive::new(Screw::revolute(DVec3::Z, DVec3::new(0.1, 0.0, 0.0)), 0.8),
                ScrewPrimitive::new(Screw::prismatic(DVec3::Y), 0.7),
            ],
        };
        let mut angles = JointAngles::new(2, &screws.kinds());
        angles.set_angle(1, 0, 0.9);
        angles.set_angle(1, 1, 0.12);
        Model {
            gaussians: g,
            screws,
            angles,
            sh_degree: 1,
            min_confidence: ACTIVE_CONFIDENCE,
        }
    }

    #[test]
    fn posing_renders_the_screws_the_fit_rendered() {
        // A fit with --min-confidence 0.05 rendered a screw at 0.07 in
        // training; posing must too, and must not at the default cut.
        let mut m = model();
        m.screws.items[1] = ScrewPrimitive::new(Screw::prismatic(DVec3::Y), 0.07);
        let values = [0.0, 0.1];
        let parts = |m: &Model| {
            let g = posed_gaussians(m, &values, Selection::Whole).unwrap();
            let mut seen: Vec<u16> = g.labels.unwrap().ids;
            seen.sort_unstable();
            seen.dedup();
            seen
        };
        assert_eq!(parts(&m), vec![0, 1]);
        m.min_confidence = 0.05;
        assert_eq!(parts(&m), vec![0, 1, 2]);
    }

    #[test]
    fn posing_at_a_configuration_reproduces_replication() {
        let m = model();
        let opts = ReplicateOptions {
            active_gamma: ACTIVE_CONFIDENCE,
            min_alpha: ALPHA_MIN,
            sh_degree: 1,
        };
        for k in 0..2 {
            let (want, _, _) = replicate(&m.gaussians, &m.screws, &m.angles, k, &opts);
            let got =
                posed_gaussians(&m, &config_values(&m, k).unwrap(), Selection::Whole).unwrap();
            assert_eq!(got.len(), want.len());
            let close = |a: &[f32], b: &[f32]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6);
            assert!(close(got.means.as_flattened(), want.means.as_flattened()));
            assert!(close(got.quats.as_flattened(), want.quats.as_flattened()));
            assert!(close(
                got.sh_frame.as_ref().unwrap().as_flattened(),
                want.sh_frame.as_ref().unwrap().as_flattened()
            ));
            assert_eq!(got.opacity_scale, want.opacity_scale);
            assert_eq!(got.labels, want.labels);
            assert_eq!(got.sh, want.sh);
        }
    }

    #[test]
    fn parts_move_rigidly_to_any_value() {
        let m = model();
        // 3 rad is beyond the model's bounded angle range; posing allows it.
        let g = posed_gaussians(&m, &[3.0, -0.5], Selection::Part(1)).unwrap();
        assert_eq!(g.len(), 1);
        let q = DVec3::new(0.1, 0.0, 0.0);
        let want = q + glam::DQuat::from_rotation_z(3.0) * (DVec3::new(0.2, 0.0, 0.1) - q);
        let got = DVec3::from_array(g.means[0].map(f64::from));
        assert!(got.abs_diff_eq(want, 1e-6), "{got} vs {want}");
        assert!(g.sh_frame.is_some() && g.opacity_scale.is_none());
        assert_eq!(g.labels.as_ref().unwrap().ids, [1]);
        assert_eq!(g.sh.len(), 12, "SH degree 1: 4 coefficients x 3");
        let p = posed_gaussians(&m, &[3.0, -0.5], Selection::Part(2)).unwrap();
        assert!(
            DVec3::from_array(p.means[0].map(f64::from))
                .abs_diff_eq(DVec3::new(0.0, -0.2, -0.1), 1e-6)
        );
        assert!(p.sh_frame.is_none());
        let base = posed_gaussians(&m, &[3.0, -0.5], Selection::Part(0)).unwrap();
        assert_eq!(base.means, [[0.0; 3]]);
        assert_eq!(visible_centres(&base, 0.5).len(), 1);
        assert_eq!(visible_centres(&base, 0.9).len(), 0);
    }

    #[test]
    fn inconsistent_models_are_refused() {
        let mut m = model();
        m.sh_degree = 2;
        assert!(
            check_model(&m)
                .unwrap_err()
                .to_string()
                .contains("SH degree 2")
        );
        let mut m = model();
        m.gaussians.part_logits.pop();
        assert!(check_model(&m).is_err());
        let mut m = model();
        m.screws.items.pop();
        assert!(check_model(&m).unwrap_err().to_string().contains("parts"));
        let mut m = model();
        m.gaussians.means[1][0] = f32::NAN;
        assert!(posed_gaussians(&m, &[0.0, 0.0], Selection::Whole).is_err());
    }
}
