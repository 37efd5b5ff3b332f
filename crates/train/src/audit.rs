//! Every kept joint's value searched again in every configuration, at the
//! pruning step, after the fold search, the splits and the retypes.
//!
//! Training moves a value only along its gradient, so a part that one
//! configuration pushed behind another surface stays there: on the built-in
//! dresser a drawer's value in one configuration sat 58 mm inside the body,
//! where nothing of it shows, while the drawer's front was drawn by other
//! Gaussians. Each value is searched on a grid around it, a full turn or
//! 0.3 scene units either way (the fold search's value search, judged on
//! a third of the configuration's fold views), and the value found is
//! kept only when that configuration's loss on all of its fold views
//! falls by at least [`MIN_GAIN`]: judged on the third
//! alone, a door of a Blender cabinet swung 77 degrees into its cabinet
//! lowered that loss by 4 % and raised it on all the views by 129 %.

use crate::fold::{FoldViews, search_value};
use screwsplat_model::{Model, ReplicateOptions};
use screwsplat_render::{RasterConfig, RenderError};
use serde::{Deserialize, Serialize};

/// Smallest relative decrease of a configuration's fold-view loss for
/// which a searched value replaces the trained one. The dresser's drawer
/// gained 8.6 %; values the search moved by about a millimetre, which
/// training then settles anyway, changed the loss by at most 0.6 %.
pub const MIN_GAIN: f64 = 0.02;

/// One value that the audit moved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AuditDecision {
    /// Index of the screw.
    pub screw: usize,
    /// Configuration whose value moved.
    pub config: usize,
    /// The trained value (radians or scene units).
    pub from: f64,
    /// The searched value.
    pub to: f64,
    /// That configuration's fold-view loss with the trained value.
    pub loss_before: f64,
    /// The same with the searched value.
    pub loss_after: f64,
}

/// What the audit did.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Audit {
    /// The values moved, in order.
    pub moved: Vec<AuditDecision>,
    /// Seconds the audit took.
    pub seconds: f64,
}

/// Searches every screw's value in every configuration, screw by screw,
/// keeping a new value where it lowers that configuration's loss by
/// [`MIN_GAIN`].
pub fn audit_values(
    model: &mut Model,
    views: &FoldViews<'_>,
    raster: &RasterConfig,
    ropts: &ReplicateOptions,
    lambda: f32,
) -> Result<Audit, RenderError> {
    let started = std::time::Instant::now();
    let mut moved = Vec::new();
    let mut losses = (0..model.n_configs())
        .map(|k| views.loss_of(model, Some(k), 1, f64::INFINITY, raster, ropts, lambda))
        .collect::<Result<Vec<f64>, _>>()?;
    for j in 0..model.screws.len() {
        for (k, loss) in losses.iter_mut().enumerate() {
            let from = model.angles.angle(k, j);
            search_value(model, k, j, views, raster, ropts, lambda)?;
            let to = model.angles.angle(k, j);
            if to == from {
                continue;
            }
            // Only a loss below the bar matters, so the measurement may
            // stop once it is above.
            let bar = *loss * (1.0 - MIN_GAIN);
            let after = views.loss_of(model, Some(k), 1, bar, raster, ropts, lambda)?;
            if after < bar {
                moved.push(AuditDecision {
                    screw: j,
                    config: k,
                    from,
                    to,
                    loss_before: *loss,
                    loss_after: after,
                });
                *loss = after;
            } else {
                model.angles.set_angle(k, j, from);
            }
        }
    }
    Ok(Audit {
        moved,
        seconds: started.elapsed().as_secs_f64(),
    })
}
