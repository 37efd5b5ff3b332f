//! The one in-memory dataset type every reader produces.

use glam::DVec3;
use image::{GrayImage, RgbaImage};
use screwsplat_math::{Camera, CaptureFrame, JointKind};
use std::path::PathBuf;

/// Where a dataset was read from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    /// Our layout: per-configuration nerfstudio `transforms.json` plus
    /// `articulation.json`.
    Screwsplat,
    /// The official ScrewSplat layout (`.npy` cameras).
    Official,
    /// The PARIS layout (`start/`, `end/`).
    Paris,
    /// A single nerfstudio / Blender `transforms.json` (one configuration).
    Nerfstudio,
    /// A COLMAP sparse model with one image folder per configuration.
    Colmap,
    /// Built in memory.
    Memory,
}

/// One image with its camera.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Name of the frame (file stem), stable across configurations of the
    /// same view.
    pub name: String,
    /// Camera of this frame.
    pub camera: Camera,
    /// RGBA image; alpha is the object mask where the source has one
    /// (fully opaque otherwise).
    pub image: RgbaImage,
    /// A separate mask, where the source gives one.
    pub mask: Option<GrayImage>,
    /// Depth (camera z, scene units) per pixel, row-major, 0 where there is
    /// no surface; where the source gives one.
    pub depth: Option<Vec<f32>>,
    /// Part id per pixel (0 = base, 1 + i = part moved by ground-truth joint
    /// i, 255 = background), where the source gives one.
    pub segmentation: Option<GrayImage>,
}

impl Frame {
    /// The image composited over white, `[y][x][channel]` in `[0, 1]`:
    /// what a fit renders against, since every fit renders on white. The
    /// coverage of a pixel is its alpha times its mask value, where the
    /// frame has a mask (a mask of another size than the image is ignored:
    /// readers refuse one).
    pub fn rgb_over_white(&self) -> Vec<f32> {
        let img = &self.image;
        let mask = self
            .mask
            .as_ref()
            .filter(|m| m.dimensions() == img.dimensions());
        let mut out = Vec::with_capacity(img.width() as usize * img.height() as usize * 3);
        for (i, p) in img.pixels().enumerate() {
            let m = mask.map_or(1.0, |m| m.as_raw()[i] as f32 / 255.0);
            let a = p.0[3] as f32 / 255.0 * m;
            for c in 0..3 {
                out.push(p.0[c] as f32 / 255.0 * a + (1.0 - a));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use screwsplat_math::{Intrinsics, Rigid};

    fn frame(mask: Option<GrayImage>) -> Frame {
        let k = Intrinsics {
            fx: 2.0,
            fy: 2.0,
            cx: 1.0,
            cy: 0.5,
            width: 2,
            height: 1,
        };
        Frame {
            name: "f".into(),
            camera: Camera::new(k, Rigid::default()),
            // A red pixel and a half-transparent blue one.
            image: RgbaImage::from_raw(2, 1, vec![255, 0, 0, 255, 0, 0, 255, 128]).unwrap(),
            mask,
            depth: None,
            segmentation: None,
        }
    }

    #[test]
    fn a_mask_takes_the_background_out_as_alpha_does() {
        let close = |a: &[f32], b: &[f32]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6);
        let half = 1.0 - 128.0 / 255.0;
        assert!(close(
            &frame(None).rgb_over_white(),
            &[1.0, 0.0, 0.0, half, half, 1.0]
        ));
        // The mask drops the red pixel and keeps the blue one as it was.
        let mask = GrayImage::from_raw(2, 1, vec![0, 255]).unwrap();
        assert!(close(
            &frame(Some(mask)).rgb_over_white(),
            &[1.0, 1.0, 1.0, half, half, 1.0]
        ));
    }
}

/// The frames of one joint configuration.
#[derive(Debug, Clone)]
pub struct Configuration {
    /// Name (usually the folder name).
    pub name: String,
    /// Ground-truth joint values of this configuration, one per
    /// ground-truth joint, when known.
    pub values: Option<Vec<f64>>,
    /// Frames.
    pub frames: Vec<Frame>,
}

/// A ground-truth joint, in world coordinates of the reference
/// configuration (the axis of a joint that is itself carried by another
/// moving part is given at the first configuration).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GtJoint {
    /// Name.
    pub name: String,
    /// Type.
    #[serde(rename = "type")]
    pub kind: JointKind,
    /// Unit axis direction.
    pub axis: DVec3,
    /// A point on the axis (for revolute joints, the point nearest the
    /// object centre).
    pub point: DVec3,
    /// Value per training configuration (radians or scene units).
    pub values: Vec<f64>,
    /// Value per evaluation configuration, when there are any.
    #[serde(default)]
    pub eval_values: Vec<f64>,
    /// Joint limits `[lower, upper]`.
    pub limits: [f64; 2],
}

/// Points sampled on the surface of one rigid part (or the whole object) at
/// one configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct SurfaceSamples {
    /// Name of the configuration the points belong to.
    pub config: String,
    /// Part name: `static`, `movable_<i>` (i = 1-based ground-truth joint
    /// index) or `whole`.
    pub part: String,
    /// Index of the ground-truth joint that moves this part (`None` for the
    /// static part and the whole object).
    pub joint: Option<usize>,
    /// The points.
    pub points: Vec<DVec3>,
}

/// Ground truth of an articulated object.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GroundTruth {
    /// Joints, in the order of configuration values.
    pub joints: Vec<GtJoint>,
    /// Surface samples per part and configuration (training and eval).
    pub samples: Vec<SurfaceSamples>,
}

/// A dataset: K training configurations, optional unseen evaluation
/// configurations, optional ground truth.
#[derive(Debug, Clone)]
pub struct Dataset {
    /// Where it came from.
    pub source: PathBuf,
    /// Its format.
    pub format: Format,
    /// Training configurations, in order.
    pub configurations: Vec<Configuration>,
    /// Unseen (e.g. midpoint) configurations for appearance metrics.
    pub eval: Vec<Configuration>,
    /// Ground truth, when known.
    pub ground_truth: Option<GroundTruth>,
    /// How the reader moved a capture into the frame fits assume, where it
    /// did (COLMAP): outputs map back through it.
    pub capture: Option<CaptureFrame>,
    /// What the reader found but did not use (images COLMAP did not
    /// register, for example), one sentence each: [`Dataset::warnings`]
    /// passes them on.
    pub left_out: Vec<String>,
}

/// How close two joint values must be to count as the same configuration:
/// loose enough for values stored in single precision.
pub const SAME_VALUE_TOLERANCE: f64 = 1e-5;

impl Dataset {
    /// A dataset from the same source with `c` as its one training
    /// configuration, and no evaluation configurations or ground truth:
    /// what a static fit of one configuration trains on.
    pub fn with_only(&self, c: Configuration) -> Dataset {
        Dataset {
            source: self.source.clone(),
            format: self.format,
            configurations: vec![c],
            eval: Vec::new(),
            ground_truth: None,
            capture: self.capture,
            left_out: Vec::new(),
        }
    }

    /// Total number of training frames.
    pub fn frame_count(&self) -> usize {
        self.configurations.iter().map(|c| c.frames.len()).sum()
    }

    /// Training frames that mark no background: no mask, and an image
    /// without alpha or fully opaque (a JPEG, or a PNG saved without alpha).
    pub fn unmasked_frames(&self) -> usize {
        self.configurations
            .iter()
            .flat_map(|c| &c.frames)
            .filter(|f| f.mask.is_none() && f.image.pixels().all(|p| p[3] == u8::MAX))
            .count()
    }

    /// What a fit of this dataset accepts but its user should hear about,
    /// one sentence each.
    pub fn warnings(&self) -> Vec<String> {
        let mut out = self.left_out.clone();
        let unmasked = self.unmasked_frames();
        if unmasked > 0 {
            out.push(format!(
                "{unmasked} of {} training images have no alpha channel (or are fully opaque) and no mask: \
                 the fit takes their background for part of the object; give images with alpha or masks",
                self.frame_count()
            ));
        }
        out
    }

    /// Evaluation configurations whose joint values differ from those of
    /// every training configuration (within [`SAME_VALUE_TOLERANCE`]): the
    /// ones appearance metrics at unseen configurations use. Evaluation
    /// configurations without values count as unseen.
    pub fn unseen_eval(&self) -> Vec<&Configuration> {
        self.eval
            .iter()
            .filter(|e| !self.is_training_state(e))
            .collect()
    }

    /// Whether a configuration has the joint values of a training
    /// configuration.
    pub fn is_training_state(&self, c: &Configuration) -> bool {
        let Some(v) = &c.values else { return false };
        self.configurations.iter().any(|t| {
            t.values.as_ref().is_some_and(|tv| {
                tv.len() == v.len()
                    && tv
                        .iter()
                        .zip(v)
                        .all(|(a, b)| (a - b).abs() <= SAME_VALUE_TOLERANCE)
            })
        })
    }

    /// A training or evaluation configuration by name.
    pub fn configuration(&self, name: &str) -> Option<&Configuration> {
        self.configurations
            .iter()
            .chain(&self.eval)
            .find(|c| c.name == name)
    }
}
