//! The second look at weakly supported screws (`refit_steps`): a screw
//! that only hides a face which one configuration never shows is folded
//! once the Gaussians around that face have had a few steps to adapt,
//! although folding it right away costs more than the fold tolerance.

use glam::DVec3;
use screwsplat_data::Dataset;
use screwsplat_math::{Camera, Screw};
use screwsplat_model::{JointAngles, Model, PartGaussians, ScrewPrimitive, Screws};
use screwsplat_train::adam::ModelOptimizer;
use screwsplat_train::densify::DensifyStats;
use screwsplat_train::{TrainConfig, Trainer};

mod common;
use common::{Plate, intrinsics, plate, rendered};

const W: u32 = 64;
const H: u32 = 48;

/// Values of the door in the two configurations: shut, then swung right
/// round so that its hidden face looks at the cameras.
const DOOR: [f64; 2] = [0.0, std::f64::consts::PI];

/// The plates of this scene: Gaussians 1.5 cm apart.
fn style(opacity_logit: f32) -> Plate {
    Plate {
        step: 0.015,
        scale: 0.01,
        opacity_logit,
    }
}

/// The fit a two-configuration capture invites: a base plate, a
/// half-transparent door on a hinge along z through the origin, and the
/// door's back face (red, opaque) on a slide of its own that carries it
/// out of every view while the door is shut, where that face looks away
/// from every camera; in configuration 1 the slide leaves it where the
/// swung door shows it.
fn hider() -> Model {
    let mut g = PartGaussians::empty(1, 3);
    plate(
        &mut g,
        (-0.2, 0.2),
        0.0,
        (-0.3, -0.15),
        [0.2, 0.3, 0.8],
        style(3.0),
        0,
    );
    plate(
        &mut g,
        (0.02, 0.2),
        0.0,
        (-0.1, 0.1),
        [0.9, 0.6, 0.1],
        style(-1.5),
        1,
    );
    // The back face as the swung door shows it, inside the door's frame:
    // behind the door at y < 0 when shut, turned half a turn about z.
    plate(
        &mut g,
        (-0.16, -0.06),
        0.012,
        (-0.05, 0.05),
        [0.9, 0.1, 0.1],
        style(3.0),
        2,
    );
    let screws = Screws {
        items: vec![
            ScrewPrimitive::new(Screw::revolute(DVec3::Z, DVec3::ZERO), 0.9),
            ScrewPrimitive::new(Screw::prismatic(DVec3::Z), 0.9),
        ],
    };
    let mut angles = JointAngles::for_screws(2, &screws);
    for (k, v) in DOOR.into_iter().enumerate() {
        angles.set_angle(k, 0, v);
        angles.set_angle(k, 1, if k == 0 { 3.0 } else { 0.0 });
    }
    Model {
        gaussians: g,
        screws,
        angles,
        sh_degree: 0,
        min_confidence: screwsplat_model::ACTIVE_CONFIDENCE,
    }
}

/// Six cameras on the side the shut door faces.
fn cameras() -> Vec<Camera> {
    let k = intrinsics(90.0, W, H);
    (0..6)
        .map(|i| {
            let a = (25.0 + 26.0 * i as f64).to_radians();
            Camera::look_at(
                k,
                DVec3::new(a.cos(), a.sin(), 0.4),
                DVec3::new(0.0, 0.0, -0.08),
                DVec3::Z,
            )
        })
        .collect()
}

/// Renders of `model`, with a fixed pattern of pixel noise that no
/// Gaussian explains (as real images always leave a residual).
fn dataset(model: &Model) -> Dataset {
    let values: Vec<Vec<f64>> = DOOR.iter().map(|v| vec![*v]).collect();
    rendered(model, &cameras(), &values, true)
}

/// A trainer holding the hider fit one step before the pruning step.
fn trainer(ds: &Dataset, refit_steps: u64) -> Trainer<'_> {
    let config = TrainConfig {
        refit_steps,
        fold_views: 6,
        sh_degree: 0,
        ..TrainConfig::default()
    };
    let mut t = Trainer::new(ds, config).unwrap();
    t.schedule.screw_prune_at = 1;
    t.schedule.densify_until = 0;
    t.schedule.reinit_at.clear();
    t.model = hider();
    t.optimizer = ModelOptimizer::new(&t.model, *t.optimizer.learning_rates());
    t.stats = DensifyStats::new(t.model.gaussians.len());
    t
}

#[test]
fn a_slide_that_only_hides_a_face_is_folded_after_the_refit() {
    let ds = dataset(&hider());
    // Without the refit the fold search keeps the slide: folding it into
    // the hinge shows the red face through the half-transparent door.
    let mut plain = trainer(&ds, 0);
    plain.step_once().unwrap();
    assert_eq!(plain.model.screws.len(), 2, "{:?}", plain.folds);
    let cost = plain.folds.kept_costs[1];
    assert!(cost > 0.15 && cost < 0.5, "fold cost of the slide {cost}");

    let mut t = trainer(&ds, 300);
    t.step_once().unwrap();
    assert_eq!(t.model.screws.len(), 1, "{:?}", t.folds);
    let d = t.folds.applied.last().unwrap();
    assert_eq!(d.refit_steps, 300);
    assert!(d.loss_after <= d.loss_before * 1.15, "{d:?}");
    // What is left is the hinge, with the door's values.
    assert_eq!(
        t.model.screws.items[0].kind,
        screwsplat_math::JointKind::Revolute
    );
    let swing = t.model.angles.angle(1, 0) - t.model.angles.angle(0, 0);
    assert!((swing - DOOR[1]).abs() < 0.05, "swing {swing}");
}
