//! Animated GIFs of recovered joints: the model rendered from one camera
//! while a joint sweeps from the lower limit of its recovered range to the
//! upper one and back, the other screws held at a fixed pose.
//!
//! Each joint takes `frames` frames: frame `i` puts it at
//! `lower + (upper - lower) * (1 - |1 - 2 i / frames|)`, so the sweep
//! starts at the lower limit, reaches the upper one half way, and the last
//! frame leads back into the first when the GIF loops. [`Sweep::All`]
//! sweeps every joint in turn (`frames` each). Limits are the smallest and
//! largest recovered value over the training configurations, as in the
//! URDF export.

use crate::error::{ExportError, Result};
use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, Frame, RgbaImage};
use screwsplat_math::{Camera, paper_rig};
use screwsplat_model::Model;
use screwsplat_run::view::WHITE;
use screwsplat_run::{JointReport, Pose, Selection, render_view, write_atomic};
use std::path::Path;

/// Camera `index` (0..48) of the paper's rig at `width` x `height`.
pub fn rig_camera(index: usize, width: u32, height: u32) -> Result<Camera> {
    if !(8..=4096).contains(&width) || !(8..=4096).contains(&height) {
        return Err(ExportError::Options(format!(
            "image size {width}x{height} is outside 8x8 .. 4096x4096"
        )));
    }
    let rig = paper_rig(width, height);
    let n = rig.len();
    rig.into_iter().nth(index).ok_or_else(|| {
        ExportError::Options(format!(
            "rig camera {index} does not exist: the rig has {n}"
        ))
    })
}

/// The pose of the screws that are not being swept.
#[derive(Debug, Clone, PartialEq)]
pub enum FixedPose {
    /// The model's joint values in training configuration `k`.
    Config(usize),
    /// One value per screw of the model.
    Values(Vec<f64>),
}

/// Which joints move.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sweep {
    /// Joint `i` of the list given (not the screw index).
    Joint(usize),
    /// Every joint of the list, one after the other.
    All,
}

/// How to film a sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct AnimOptions {
    /// The camera (see [`rig_camera`]).
    pub camera: Camera,
    /// Frames per joint, at least 2.
    pub frames: usize,
    /// Pose of the other screws.
    pub fixed: FixedPose,
    /// Time each frame is shown, in milliseconds (GIF stores hundredths
    /// of a second; at least 20, which viewers honour).
    pub delay_ms: u32,
    /// Background colour behind the object.
    pub background: [f32; 3],
}

impl AnimOptions {
    /// 24 frames per joint at 80 ms, the rest at training configuration 0,
    /// on the training background (white).
    pub fn new(camera: Camera) -> Self {
        Self {
            camera,
            frames: 24,
            fixed: FixedPose::Config(0),
            delay_ms: 80,
            background: WHITE,
        }
    }

    fn check(&self) -> Result<()> {
        if !(2..=10_000).contains(&self.frames) {
            return Err(ExportError::Options(format!(
                "{} frames per joint; 2 to 10000 are allowed",
                self.frames
            )));
        }
        if !(20..=655_350).contains(&self.delay_ms) {
            return Err(ExportError::Options(format!(
                "frame delay {} ms is outside 20 .. 655350 ms",
                self.delay_ms
            )));
        }
        if let Err(e) = self.camera.intrinsics.validate() {
            return Err(ExportError::Options(format!("camera: {e}")));
        }
        let k = &self.camera.intrinsics;
        if k.width > 4096 || k.height > 4096 {
            return Err(ExportError::Options(format!(
                "image size {}x{} is above 4096x4096",
                k.width, k.height
            )));
        }
        if !self.background.iter().all(|v| v.is_finite()) {
            return Err(ExportError::Options("background is not finite".into()));
        }
        Ok(())
    }
}

/// The smallest and largest recovered value of a joint.
pub(crate) fn joint_limits(index: usize, j: &JointReport) -> Result<(f64, f64)> {
    let bad = |message: String| ExportError::Joint {
        index,
        screw: j.screw,
        message,
    };
    if j.angles.is_empty() {
        return Err(bad("no joint values to take the range from".into()));
    }
    if let Some(v) = j.angles.iter().find(|v| !v.is_finite()) {
        return Err(bad(format!("joint value {v} is not finite")));
    }
    Ok((
        j.angles.iter().copied().fold(f64::INFINITY, f64::min),
        j.angles.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    ))
}

/// The joint values of every frame (one per screw of the model each), in
/// frame order; see the module documentation.
pub fn sweep_values(
    model: &Model,
    joints: &[JointReport],
    sweep: Sweep,
    opts: &AnimOptions,
) -> Result<Vec<Vec<f64>>> {
    opts.check()?;
    let fixed = FixedPose::values(&opts.fixed, model)?;
    let which: Vec<usize> = match sweep {
        Sweep::Joint(i) if i < joints.len() => vec![i],
        Sweep::Joint(i) => {
            return Err(ExportError::Options(format!(
                "joint {i} does not exist: {} joints were recovered",
                joints.len()
            )));
        }
        Sweep::All if joints.is_empty() => {
            return Err(ExportError::Options(
                "no recovered joints to sweep: the model is one rigid body".into(),
            ));
        }
        Sweep::All => (0..joints.len()).collect(),
    };
    let mut out = Vec::with_capacity(which.len() * opts.frames);
    for i in which {
        let j = &joints[i];
        if j.screw >= fixed.len() {
            return Err(ExportError::Joint {
                index: i,
                screw: j.screw,
                message: format!("the model has only {} screws", fixed.len()),
            });
        }
        let (lo, hi) = joint_limits(i, j)?;
        for f in 0..opts.frames {
            let phase = 1.0 - (1.0 - 2.0 * f as f64 / opts.frames as f64).abs();
            let mut v = fixed.clone();
            v[j.screw] = lo + (hi - lo) * phase;
            out.push(v);
        }
    }
    Ok(out)
}

impl FixedPose {
    /// One value per screw of `model`.
    fn values(&self, model: &Model) -> Result<Vec<f64>> {
        let v = match self {
            FixedPose::Config(k) => Pose::Config(*k).values(model)?,
            FixedPose::Values(v) => v.clone(),
        };
        screwsplat_run::pose::check_values(model, &v)?;
        Ok(v)
    }
}

/// The frames of the sweep: the whole model rendered at each of
/// [`sweep_values`].
pub fn sweep_frames(
    model: &Model,
    joints: &[JointReport],
    sweep: Sweep,
    opts: &AnimOptions,
) -> Result<Vec<RgbaImage>> {
    sweep_values(model, joints, sweep, opts)?
        .iter()
        .map(|v| {
            let view = render_view(
                model,
                Pose::Values(v),
                Selection::Whole,
                &opts.camera,
                opts.background,
            )?;
            Ok(image::DynamicImage::ImageRgb8(view.rgb_image()?).to_rgba8())
        })
        .collect()
}

/// Encodes frames as a GIF that loops forever, each shown `delay_ms`.
pub fn encode_gif(frames: &[RgbaImage], delay_ms: u32) -> Result<Vec<u8>> {
    let encode = |e: image::ImageError| ExportError::Encode {
        what: "a GIF",
        message: e.to_string(),
    };
    let Some(first) = frames.first() else {
        return Err(ExportError::Options("no frames to encode".into()));
    };
    if let Some(k) = frames
        .iter()
        .position(|f| f.dimensions() != first.dimensions())
    {
        return Err(ExportError::Options(format!(
            "frame {k} is {:?}, frame 0 {:?}: every frame needs the same size",
            frames[k].dimensions(),
            first.dimensions()
        )));
    }
    let mut bytes = Vec::new();
    {
        // Speed 10 of 30 quantises well enough for renders and keeps long
        // sweeps quick to encode (speed 1 is several times slower).
        let mut enc = GifEncoder::new_with_speed(&mut bytes, 10);
        enc.set_repeat(Repeat::Infinite).map_err(encode)?;
        for f in frames {
            enc.encode_frame(Frame::from_parts(
                f.clone(),
                0,
                0,
                Delay::from_numer_denom_ms(delay_ms, 1),
            ))
            .map_err(encode)?;
        }
    }
    Ok(bytes)
}

/// Renders the sweep and writes it to `path` as a GIF, atomically;
/// returns the number of frames.
pub fn write_gif(
    path: &Path,
    model: &Model,
    joints: &[JointReport],
    sweep: Sweep,
    opts: &AnimOptions,
) -> Result<usize> {
    let frames = sweep_frames(model, joints, sweep, opts)?;
    write_atomic(path, &encode_gif(&frames, opts.delay_ms)?)?;
    Ok(frames.len())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::{test_camera, test_model};
    use image::AnimationDecoder;
    use image::codecs::gif::GifDecoder;

    #[test]
    fn a_sweep_has_its_frames_and_moves() {
        let model = test_model();
        let joints = screwsplat_run::joints(&model, screwsplat_model::ACTIVE_CONFIDENCE);
        let opts = AnimOptions {
            frames: 6,
            ..AnimOptions::new(test_camera())
        };
        let values = sweep_values(&model, &joints, Sweep::All, &opts).unwrap();
        assert_eq!(values.len(), 12);
        // Joint 0 (the hinge, screw 0) from its lower limit to the upper and
        // back; the slide stays at configuration 0.
        let (lo, hi) = joint_limits(0, &joints[0]).unwrap();
        assert!((values[0][0] - lo).abs() < 1e-12 && (values[3][0] - hi).abs() < 1e-12);
        assert!(values[..6].iter().all(|v| v[1] == 0.0));
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("sweep.gif");
        let n = write_gif(&p, &model, &joints, Sweep::Joint(0), &opts).unwrap();
        assert_eq!(n, 6);
        let dec =
            GifDecoder::new(std::io::BufReader::new(std::fs::File::open(&p).unwrap())).unwrap();
        let frames = dec.into_frames().collect_frames().unwrap();
        assert_eq!(frames.len(), 6);
        for f in &frames {
            assert_eq!(f.buffer().dimensions(), (64, 48));
        }
        let diff = |a: &RgbaImage, b: &RgbaImage| {
            a.pixels()
                .zip(b.pixels())
                .filter(|(x, y)| x.0.iter().zip(y.0).any(|(u, v)| u.abs_diff(v) > 24))
                .count()
        };
        let (f0, f3) = (frames[0].buffer(), frames[3].buffer());
        assert!(diff(f0, f3) > 20, "the lid did not move: {}", diff(f0, f3));
        // A joint that does not move gives the same picture every frame.
        let mut still = joints.clone();
        still[0].angles = vec![0.2, 0.2];
        let frames = sweep_frames(&model, &still, Sweep::Joint(0), &opts).unwrap();
        assert_eq!(diff(&frames[0], &frames[3]), 0);
    }

    #[test]
    fn bad_requests_are_errors() {
        let model = test_model();
        let joints = screwsplat_run::joints(&model, screwsplat_model::ACTIVE_CONFIDENCE);
        let opts = AnimOptions::new(test_camera());
        let e = sweep_values(&model, &joints, Sweep::Joint(5), &opts)
            .unwrap_err()
            .to_string();
        assert!(e.contains("joint 5 does not exist"), "{e}");
        let e = sweep_values(&model, &[], Sweep::All, &opts)
            .unwrap_err()
            .to_string();
        assert!(e.contains("no recovered joints"), "{e}");
        let bad = AnimOptions {
            fixed: FixedPose::Values(vec![0.0]),
            ..opts.clone()
        };
        let e = sweep_values(&model, &joints, Sweep::All, &bad)
            .unwrap_err()
            .to_string();
        assert!(e.contains("1 joint values were given"), "{e}");
        let bad = AnimOptions {
            frames: 1,
            ..opts.clone()
        };
        assert!(sweep_values(&model, &joints, Sweep::All, &bad).is_err());
        assert!(rig_camera(48, 64, 48).is_err());
        assert_eq!(rig_camera(13, 64, 48).unwrap().intrinsics.width, 64);
        let dir = tempfile::tempdir().unwrap();
        let e = write_gif(
            &dir.path().join("missing-folder/x.gif"),
            &model,
            &joints,
            Sweep::Joint(0),
            &AnimOptions { frames: 2, ..opts },
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("missing-folder"), "{e}");
    }
}
