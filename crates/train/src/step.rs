//! One render of a posed model, its loss and its gradients: the model is
//! replicated for a configuration, rasterized, compared with a target by the
//! 3DGS photometric loss, and the loss is back-propagated through the
//! rasterizer and the replication onto every model parameter. The trainer
//! takes this step on one training view; the joint estimation on each view
//! of a configuration it does not know.

use screwsplat_math::Camera;
use screwsplat_model::{
    JointAngles, Model, ModelGrads, ReplicaCache, ReplicaMap, ReplicateOptions, backward, replicate,
};
use screwsplat_render::{
    Gaussians, Gradients, ImageGrads, RasterBackend, RasterConfig, RenderError, Rendered,
    loss_and_grad,
};
use std::time::{Duration, Instant};

/// A model's Gaussians and screws at some joint angles, replicated for one
/// configuration: ready to render from any number of cameras.
pub struct Posed<'a> {
    model: &'a Model,
    angles: &'a JointAngles,
    config: usize,
    gaussians: Gaussians,
    map: ReplicaMap,
    cache: ReplicaCache,
}

/// What [`Posed::render_loss_grad`] gives.
pub struct RenderStep<S> {
    /// The forward pass: images, screen radii, the backend's state.
    pub render: Rendered<S>,
    /// `(1 - lambda) L1 + lambda (1 - SSIM)` against the target.
    pub loss: f32,
    /// The loss's gradients, when asked for and the loss is finite.
    pub grads: Option<StepGrads>,
    /// Where the time went.
    pub times: StepTimes,
}

/// Time of the stages of one [`RenderStep`] after the rasterizer's forward
/// pass (whose stages are in its [`screwsplat_render::RenderStats`]).
#[derive(Debug, Clone, Copy, Default)]
pub struct StepTimes {
    /// The loss and its image gradient.
    pub loss: Duration,
    /// The rasterizer's backward pass.
    pub raster_backward: Duration,
    /// The replication's backward pass onto the model parameters.
    pub model_backward: Duration,
}

/// The gradients of one [`RenderStep`]'s loss.
pub struct StepGrads {
    /// With respect to the replicated Gaussians, with 3DGS's densification
    /// statistic ([`Gradients::grad2d_norm`]).
    pub replicas: Gradients,
    /// With respect to every model parameter, for the configuration posed.
    pub model: ModelGrads,
}

impl<'a> Posed<'a> {
    /// `model`'s Gaussians and screws at `angles` (the model's own, or
    /// others for the same screws) in configuration `config`.
    ///
    /// # Panics
    /// As [`replicate`], when `angles` or `config` do not fit the model.
    pub fn new(
        model: &'a Model,
        angles: &'a JointAngles,
        config: usize,
        opts: &ReplicateOptions,
    ) -> Self {
        let (gaussians, map, cache) =
            replicate(&model.gaussians, &model.screws, angles, config, opts);
        Self {
            model,
            angles,
            config,
            gaussians,
            map,
            cache,
        }
    }

    /// Which part-aware Gaussian and part each replica comes from.
    pub fn map(&self) -> &ReplicaMap {
        &self.map
    }

    /// Renders the posed model from `camera`, takes the loss against
    /// `target` (RGB over the render's background, `[y][x][c]`) with D-SSIM
    /// weight `lambda_dssim`, and with `grad` back-propagates it. A
    /// non-finite loss gets no gradients: there is nothing to descend, and
    /// the caller says so.
    pub fn render_loss_grad<B: RasterBackend>(
        &self,
        backend: &B,
        camera: &Camera,
        raster: &RasterConfig,
        target: &[f32],
        lambda_dssim: f32,
        grad: bool,
    ) -> Result<RenderStep<B::State>, RenderError> {
        let (w, h) = (
            camera.intrinsics.width as usize,
            camera.intrinsics.height as usize,
        );
        let render = backend.forward(&self.gaussians, camera, raster)?;
        let mut times = StepTimes::default();
        let t = Instant::now();
        let (loss, d_rgb) = loss_and_grad(&render.images.rgb, target, w, h, lambda_dssim)?;
        times.loss = t.elapsed();
        let grads = if grad && loss.is_finite() {
            let image_grads = ImageGrads {
                rgb: &d_rgb,
                alpha: None,
                depth: None,
            };
            let t = Instant::now();
            let replicas =
                backend.backward(&self.gaussians, camera, raster, &render, &image_grads)?;
            times.raster_backward = t.elapsed();
            let t = Instant::now();
            let m = self.model;
            let model = backward(
                &m.gaussians,
                &m.screws,
                self.angles,
                self.config,
                &self.map,
                &self.cache,
                &replicas,
            );
            times.model_backward = t.elapsed();
            Some(StepGrads { replicas, model })
        } else {
            None
        };
        Ok(RenderStep {
            render,
            loss,
            grads,
            times,
        })
    }
}
