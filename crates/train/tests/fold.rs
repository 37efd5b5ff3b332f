//! Folding and splitting on scenes built by hand: a door whose value in
//! one configuration went wrong while an extra screw showed it there is
//! folded into one screw with the right value; two drawers that one slide
//! carried are split apart, each with its own values; a drawer that a
//! far hinge carried becomes a slide; values left in the wrong place are
//! searched back.

use glam::DVec3;
use screwsplat_data::Dataset;
use screwsplat_math::{Camera, Screw};
use screwsplat_model::{JointAngles, Model, PartGaussians, ScrewPrimitive, Screws};
use screwsplat_train::audit::{MIN_GAIN as AUDIT_MIN_GAIN, audit_values};
use screwsplat_train::fold::{FoldConfig, FoldViews, fold_redundant};
use screwsplat_train::retype::retype_slides;
use screwsplat_train::split::{SplitDecision, split_merged};

mod common;
use common::{Plate, intrinsics, plate, raster, rendered, ropts};

const DOOR_VALUES: [f64; 3] = [0.2, 0.5, 0.9];

/// The plates of these scenes: opaque Gaussians 2 cm apart.
const PLATE: Plate = Plate {
    step: 0.02,
    scale: 0.012,
    opacity_logit: 3.0,
};

/// Base plate, door plate on screw 0 (a revolute hinge along z through the
/// origin) and, when `extra`, a copy of the door on screw 1, a revolute
/// screw about a far axis that swings it out of every view except in
/// configuration 2.
fn scene(extra: bool) -> Model {
    let n_parts = if extra { 3 } else { 2 };
    let mut g = PartGaussians::empty(1, n_parts);
    plate(
        &mut g,
        (-0.2, 0.0),
        0.0,
        (-0.1, 0.1),
        [0.2, 0.3, 0.8],
        PLATE,
        0,
    );
    plate(
        &mut g,
        (0.02, 0.2),
        0.0,
        (-0.1, 0.1),
        [0.9, 0.5, 0.1],
        PLATE,
        1,
    );
    let door = ScrewPrimitive::new(Screw::revolute(DVec3::Z, DVec3::ZERO), 0.95);
    let mut items = vec![door];
    if extra {
        // The door as it stands in configuration 2, in screw 1's rest pose.
        let mut copy = PartGaussians::empty(1, n_parts);
        plate(
            &mut copy,
            (0.02, 0.2),
            0.0,
            (-0.1, 0.1),
            [0.9, 0.5, 0.1],
            PLATE,
            2,
        );
        let open = Screw::revolute(DVec3::Z, DVec3::ZERO).exp(DOOR_VALUES[2]);
        for i in 0..copy.len() {
            let p = DVec3::from_array(copy.means[i].map(f64::from));
            copy.means[i] = open.transform_point(p).as_vec3().to_array();
            let stride = copy.sh_coeffs * 3;
            g.push(
                copy.means[i],
                copy.quats[i],
                copy.log_scales[i],
                copy.opacity_logits[i],
                &copy.sh[i * stride..(i + 1) * stride],
                &copy.part_logits[i * n_parts..(i + 1) * n_parts],
            );
        }
        items.push(ScrewPrimitive::new(
            Screw::revolute(DVec3::Z, DVec3::new(3.0, 0.0, 0.0)),
            0.9,
        ));
    }
    let screws = Screws { items };
    let mut angles = JointAngles::for_screws(3, &screws);
    for (k, v) in DOOR_VALUES.into_iter().enumerate() {
        angles.set_angle(k, 0, v);
        if extra {
            angles.set_angle(k, 1, if k == 2 { 0.0 } else { 1.5 });
        }
    }
    Model {
        gaussians: g,
        screws,
        angles,
        sh_degree: 0,
        min_confidence: screwsplat_model::ACTIVE_CONFIDENCE,
    }
}

fn cameras() -> Vec<Camera> {
    let k = intrinsics(60.0, 64, 48);
    (0..6)
        .map(|i| {
            let a = (i as f64 / 6.0 - 0.25) * std::f64::consts::PI;
            Camera::look_at(k, DVec3::new(a.cos(), a.sin(), 0.5), DVec3::ZERO, DVec3::Z)
        })
        .collect()
}

/// Renders of `model` as a dataset.
fn dataset(model: &Model) -> Dataset {
    let values: Vec<Vec<f64>> = DOOR_VALUES.iter().map(|v| vec![*v]).collect();
    dataset_with(model, &values)
}

/// Renders of `model` as a dataset whose configurations hold `values`.
fn dataset_with(model: &Model, values: &[Vec<f64>]) -> Dataset {
    rendered(model, &cameras(), values, false)
}

#[test]
fn a_door_shown_by_another_screw_is_folded_back_with_its_value() {
    let truth = scene(false);
    let ds = dataset(&truth);
    let views = FoldViews::new(&ds, 6);
    let cfg = FoldConfig::default();
    let loss = |m: &Model| {
        views
            .loss(m, &raster(), &ropts(), cfg.lambda_dssim)
            .unwrap()
    };
    // The broken fit: the door screw swung the door to the wrong side in
    // configuration 2, where the extra screw shows it.
    let mut broken = scene(true);
    broken.angles.set_angle(2, 0, -1.2);
    let before = loss(&broken);
    // Folding alone leaves the door at its wrong value in configuration 2.
    let mut plain = broken.clone();
    assert!(plain.fold_screw(
        1,
        screwsplat_model::FoldTarget::Screw {
            screw: 0,
            config: 0
        }
    ));
    assert!(
        loss(&plain) > before * (1.0 + cfg.tolerance),
        "{} vs {before}",
        loss(&plain)
    );
    let search = fold_redundant(&mut broken, &views, &raster(), &ropts(), &cfg).unwrap();
    assert_eq!(search.applied.len(), 1, "{search:?}");
    assert_eq!(broken.screws.len(), 1);
    // The door's value in configuration 2 is back within a grid step.
    let v2 = broken.angles.angle(2, 0);
    assert!(
        (v2 - DOOR_VALUES[2]).abs() < 8f64.to_radians(),
        "value {v2}"
    );
    for (k, v) in DOOR_VALUES.iter().enumerate().take(2) {
        assert!((broken.angles.angle(k, 0) - v).abs() < 1e-6);
    }
    assert!(loss(&broken) < before, "{} vs {before}", loss(&broken));
}

/// `m` with one more screw, a slide that never moves, carrying a small
/// plate beside the base: a screw the images do not need.
fn with_static_screw(m: &Model) -> Model {
    let old = &m.gaussians;
    let n = old.n_parts + 1;
    let mut g = PartGaussians::empty(old.sh_coeffs, n);
    let stride = old.sh_coeffs * 3;
    for i in 0..old.len() {
        let mut logits = old.part_logits[i * old.n_parts..(i + 1) * old.n_parts].to_vec();
        logits.push(-30.0);
        g.push(
            old.means[i],
            old.quats[i],
            old.log_scales[i],
            old.opacity_logits[i],
            &old.sh[i * stride..(i + 1) * stride],
            &logits,
        );
    }
    plate(
        &mut g,
        (-0.2, -0.12),
        0.0,
        (0.12, 0.16),
        [0.1, 0.7, 0.3],
        PLATE,
        n - 1,
    );
    let mut screws = m.screws.clone();
    screws
        .items
        .push(ScrewPrimitive::new(Screw::prismatic(DVec3::X), 0.9));
    let mut angles = JointAngles::for_screws(m.n_configs(), &screws);
    for k in 0..m.n_configs() {
        for j in 0..m.screws.len() {
            angles.set_angle(k, j, m.angles.angle(k, j));
        }
    }
    Model {
        gaussians: g,
        screws,
        angles,
        sh_degree: m.sh_degree,
        min_confidence: screwsplat_model::ACTIVE_CONFIDENCE,
    }
}

#[test]
fn a_screw_that_carries_nothing_is_folded_before_values_are_searched() {
    let ds = dataset(&with_static_screw(&scene(false)));
    let views = FoldViews::new(&ds, 6);
    let cfg = FoldConfig::default();
    let mut broken = with_static_screw(&scene(true));
    broken.angles.set_angle(2, 0, -1.2);
    let search = fold_redundant(&mut broken, &views, &raster(), &ropts(), &cfg).unwrap();
    assert_eq!(search.applied.len(), 2, "{search:?}");
    // The static slide goes first, into the base, at no cost and with no
    // value searched; then the extra hinge into the door with the door's
    // value searched; the last pass finds the door needed.
    let first = &search.applied[0];
    assert_eq!(first.screw, 2, "{search:?}");
    assert!(matches!(
        first.target,
        screwsplat_model::FoldTarget::Base { .. }
    ));
    assert!(first.loss_after <= first.loss_before * 1.001, "{search:?}");
    assert_eq!(search.searched_passes, 2, "{search:?}");
    assert_eq!(broken.screws.len(), 1);
    let v2 = broken.angles.angle(2, 0);
    assert!(
        (v2 - DOOR_VALUES[2]).abs() < 8f64.to_radians(),
        "value {v2}"
    );
}

/// The default split gain of `fit`.
const MIN_GAIN: f64 = 0.05;

/// Values of the two drawers in the three configurations.
const DRAWER_VALUES: [[f64; 2]; 3] = [[0.0, 0.1], [0.06, 0.0], [0.12, 0.05]];

/// A base plate and two drawer fronts side by side, sliding along z:
/// with `merged` both on one screw (at the first drawer's values), else
/// each on its own.
fn drawers(merged: bool) -> Model {
    let n_parts = if merged { 2 } else { 3 };
    let mut g = PartGaussians::empty(1, n_parts);
    plate(
        &mut g,
        (-0.2, 0.0),
        0.0,
        (-0.08, 0.08),
        [0.2, 0.3, 0.8],
        PLATE,
        0,
    );
    plate(
        &mut g,
        (0.02, 0.2),
        0.0,
        (-0.06, 0.06),
        [0.9, 0.5, 0.1],
        PLATE,
        1,
    );
    let second = if merged { 1 } else { 2 };
    plate(
        &mut g,
        (0.24, 0.42),
        0.0,
        (-0.06, 0.06),
        [0.1, 0.8, 0.3],
        PLATE,
        second,
    );
    let slide = ScrewPrimitive::new(Screw::prismatic(DVec3::Z), 0.95);
    let items = if merged {
        vec![slide]
    } else {
        vec![slide, slide]
    };
    let screws = Screws { items };
    let mut angles = JointAngles::for_screws(3, &screws);
    for (k, v) in DRAWER_VALUES.iter().enumerate() {
        for (j, value) in v.iter().take(screws.len()).enumerate() {
            angles.set_angle(k, j, *value);
        }
    }
    Model {
        gaussians: g,
        screws,
        angles,
        sh_degree: 0,
        min_confidence: screwsplat_model::ACTIVE_CONFIDENCE,
    }
}

/// The splits `fit` would make on `model` with the default settings,
/// measured on six views per configuration of `ds`.
fn split_on(model: &mut Model, ds: &Dataset) -> Vec<SplitDecision> {
    let views = FoldViews::new(ds, 6);
    let cfg = FoldConfig::default();
    split_merged(
        model,
        &views,
        &raster(),
        &ropts(),
        MIN_GAIN,
        cfg.lambda_dssim,
        16,
    )
    .unwrap()
}

#[test]
fn two_drawers_on_one_slide_are_split_with_their_own_values() {
    let values: Vec<Vec<f64>> = DRAWER_VALUES.iter().map(|v| v.to_vec()).collect();
    let ds = dataset_with(&drawers(false), &values);
    let mut merged = drawers(true);
    let splits = split_on(&mut merged, &ds);
    assert_eq!(splits.len(), 1, "{splits:?}");
    assert_eq!(merged.screws.len(), 2);
    assert!(splits[0].gain > MIN_GAIN && splits[0].loss_after < splits[0].loss_before);
    // Which screw holds which drawer: the copy took one half by position.
    let right_on_copy = (0..merged.gaussians.len())
        .find(|&i| merged.gaussians.means[i][0] > 0.22)
        .map(|i| merged.dominant_part(i) == 2)
        .unwrap();
    for (k, v) in DRAWER_VALUES.iter().enumerate() {
        let (left, right) = if right_on_copy { (0, 1) } else { (1, 0) };
        for (j, want) in [(left, v[0]), (right, v[1])] {
            let got = merged.angles.angle(k, j);
            assert!(
                (got - want).abs() < 0.01,
                "config {k} screw {j}: {got} vs {want}"
            );
        }
    }
}

#[test]
fn one_rigid_part_is_not_split() {
    // Both fronts on one slide in the truth as well.
    let truth = drawers(true);
    let values: Vec<Vec<f64>> = DRAWER_VALUES.iter().map(|v| vec![v[0]]).collect();
    let ds = dataset_with(&truth, &values);
    let mut model = truth.clone();
    let splits = split_on(&mut model, &ds);
    assert!(splits.is_empty(), "{splits:?}");
    assert_eq!(model, truth);
}

#[test]
fn a_drawer_carried_by_a_far_hinge_becomes_its_slide() {
    // Both fronts on one slide along z in the truth.
    let truth = drawers(true);
    let values: Vec<Vec<f64>> = DRAWER_VALUES.iter().map(|v| vec![v[0]]).collect();
    let ds = dataset_with(&truth, &values);
    let views = FoldViews::new(&ds, 6);
    let lambda = FoldConfig::default().lambda_dssim;
    let loss = |m: &Model| views.loss(m, &raster(), &ropts(), lambda).unwrap();
    // The broken fit: a hinge along y 1.5 units from the fronts' centre
    // moves them along z too, tilting them by up to 4.6 degrees.
    let mut broken = truth.clone();
    let lever = 1.5;
    let hinge = Screw::revolute(DVec3::Y, DVec3::new(0.22 - lever, 0.0, 0.0));
    broken.screws.items[0] = ScrewPrimitive::new(hinge, 0.95);
    let mut angles = JointAngles::for_screws(3, &broken.screws);
    for (k, v) in DRAWER_VALUES.iter().enumerate() {
        angles.set_angle(k, 0, -(v[0] / lever).asin());
    }
    broken.angles = angles;
    let before = loss(&broken);
    let decisions = retype_slides(&mut broken, &views, &raster(), &ropts(), lambda).unwrap();
    assert_eq!(decisions.len(), 1, "{decisions:?}");
    assert!(decisions[0].lever > 3.0, "{decisions:?}");
    let slide = broken.screws.screw(0);
    assert_eq!(slide.kind, screwsplat_math::JointKind::Prismatic);
    let dir = slide.direction();
    assert!(dir.z.abs() > 0.999, "{dir}");
    for (k, v) in DRAWER_VALUES.iter().enumerate() {
        let got = broken.angles.angle(k, 0) * dir.z;
        assert!((got - v[0]).abs() < 0.005, "config {k}: {got} vs {}", v[0]);
    }
    assert!(loss(&broken) < before, "{} vs {before}", loss(&broken));
}

#[test]
fn a_door_hinged_at_its_edge_keeps_its_hinge() {
    let truth = scene(false);
    let ds = dataset(&truth);
    let views = FoldViews::new(&ds, 6);
    let lambda = FoldConfig::default().lambda_dssim;
    let mut model = truth.clone();
    let decisions = retype_slides(&mut model, &views, &raster(), &ropts(), lambda).unwrap();
    assert!(decisions.is_empty(), "{decisions:?}");
    assert_eq!(model, truth);
}

#[test]
fn values_left_in_the_wrong_place_are_searched_back_and_right_ones_stay() {
    let lambda = FoldConfig::default().lambda_dssim;
    // Two drawers, the second pushed 9 cm the wrong way in configuration
    // 1, and a door swung to the wrong side in configuration 2: training
    // cannot bring either back along its gradient.
    let values: Vec<Vec<f64>> = DRAWER_VALUES.iter().map(|v| v.to_vec()).collect();
    let truth = drawers(false);
    let ds = dataset_with(&truth, &values);
    let views = FoldViews::new(&ds, 6);
    let mut broken = truth.clone();
    broken.angles.set_angle(1, 1, -0.09);
    let moved = audit_values(&mut broken, &views, &raster(), &ropts(), lambda)
        .unwrap()
        .moved;
    assert_eq!(moved.len(), 1, "{moved:?}");
    assert_eq!((moved[0].screw, moved[0].config), (1, 1));
    assert!((moved[0].from + 0.09).abs() < 1e-6, "{moved:?}");
    assert!(moved[0].loss_after < moved[0].loss_before * (1.0 - AUDIT_MIN_GAIN));
    let got = broken.angles.angle(1, 1);
    assert!((got - DRAWER_VALUES[1][1]).abs() < 0.003, "{got}");

    let truth = scene(false);
    let ds = dataset(&truth);
    let views = FoldViews::new(&ds, 6);
    let mut broken = truth.clone();
    broken.angles.set_angle(2, 0, -1.2);
    let moved = audit_values(&mut broken, &views, &raster(), &ropts(), lambda)
        .unwrap()
        .moved;
    assert_eq!(moved.len(), 1, "{moved:?}");
    let got = broken.angles.angle(2, 0);
    assert!(
        (got - DOOR_VALUES[2]).abs() < 1f64.to_radians(),
        "{got} vs {}",
        DOOR_VALUES[2]
    );

    // Where every value is right, nothing moves.
    let mut model = truth.clone();
    let audit = audit_values(&mut model, &views, &raster(), &ropts(), lambda).unwrap();
    assert!(audit.moved.is_empty(), "{audit:?}");
    assert_eq!(model, truth);
}

#[test]
fn a_door_every_configuration_shows_turning_a_little_is_not_held_still() {
    // The door turns 4 degrees between configurations, in noisy images:
    // holding it still at the median configuration costs about 8 %, within
    // the general tolerance but above the one for shown parts into the base.
    let mut truth = scene(false);
    let vals = [0.2, 0.27, 0.34];
    for (k, v) in vals.iter().enumerate() {
        truth.angles.set_angle(k, 0, *v);
    }
    let values: Vec<Vec<f64>> = vals.iter().map(|v| vec![*v]).collect();
    let ds = rendered(&truth, &cameras(), &values, true);
    let views = FoldViews::new(&ds, 6);
    let cfg = FoldConfig::default();
    let mut kept = truth.clone();
    let search = fold_redundant(&mut kept, &views, &raster(), &ropts(), &cfg).unwrap();
    assert!(search.applied.is_empty(), "{search:?}");
    assert_eq!(kept.screws.len(), 1);
    let cost = search.kept_costs[0];
    assert!(
        cost > cfg.shown_into_base_tolerance && cost < cfg.tolerance,
        "{search:?}"
    );
    // With one tolerance for every fold the door is held still.
    let loose = FoldConfig {
        shown_into_base_tolerance: cfg.tolerance,
        ..cfg
    };
    let mut folded = truth.clone();
    let search = fold_redundant(&mut folded, &views, &raster(), &ropts(), &loose).unwrap();
    assert_eq!(search.applied.len(), 1, "{search:?}");
    assert!(matches!(
        search.applied[0].target,
        screwsplat_model::FoldTarget::Base { .. }
    ));
    assert!(folded.screws.is_empty());
}
