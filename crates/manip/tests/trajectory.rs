//! Gripper trajectories along a screw: the ends follow the screw motion,
//! every waypoint's joints reproduce its gripper pose, and unreachable goals
//! are reported.

use glam::DVec3;
use screwsplat_manip::panda::{Panda, pose_distance};
use screwsplat_manip::trajectory::{
    DEFAULT_REVOLUTE_APPROACH, Trajectory, TrajectoryError, TrajectoryOptions, plan, plan_for_part,
    tip_path,
};
use screwsplat_manip::{affordance, panda::IkError};
use screwsplat_math::{Rigid, Screw};
use std::time::Instant;

/// A robot standing 0.6 m behind the object, 0.1 m below its base plane.
fn robot() -> Panda {
    Panda::new(Rigid::from_translation(DVec3::new(-0.6, 0.0, -0.1)))
}

/// A laptop lid closed flat at z = 0.03, hinged along y at x = 0.1; it
/// reaches 0.25 m towards the robot. Positive angles lift its front edge.
fn lid() -> (Vec<DVec3>, Screw) {
    let pts = (0..=25)
        .flat_map(|i| {
            (-5..=5).map(move |j| DVec3::new(0.1 - 0.01 * i as f64, 0.03 * j as f64, 0.03))
        })
        .collect();
    (pts, Screw::revolute(DVec3::Y, DVec3::new(0.1, 0.0, 0.03)))
}

/// A drawer box from x = 0 to 0.2 at height 0.1, pulled towards the robot.
fn drawer() -> (Vec<DVec3>, Screw) {
    let pts = (0..=20)
        .flat_map(|i| (-3..=3).map(move |j| DVec3::new(0.01 * i as f64, 0.05 * j as f64, 0.1)))
        .collect();
    (pts, Screw::prismatic(-DVec3::X))
}

fn check_waypoints(robot: &Panda, traj: &Trajectory) -> (f64, f64) {
    let (mut worst_p, mut worst_a) = (0.0f64, 0.0f64);
    for w in &traj.waypoints {
        let gripper = Rigid::from_rows(w.gripper).unwrap();
        assert_eq!(gripper.translation.to_array(), w.tip);
        assert!(gripper.rotation.z_axis.abs_diff_eq(-DVec3::Z, 1e-12));
        assert!(robot.within_limits(&w.joints));
        let (p, a) = pose_distance(&robot.fk(&w.joints), &gripper);
        assert!(p < 1e-3 && a < 0.5f64.to_radians(), "{p} m, {a} rad");
        worst_p = worst_p.max(p);
        worst_a = worst_a.max(a);
    }
    (worst_p, worst_a)
}

#[test]
fn waypoint_joints_reproduce_the_gripper_poses() {
    let robot = robot();
    let options = TrajectoryOptions::default();
    for (name, (pts, screw), from, to) in
        [("lid", lid(), 0.0, 1.2), ("drawer", drawer(), 0.0, 0.15)]
    {
        let t = Instant::now();
        let traj = plan_for_part(&robot, &pts, &screw, from, to, &options).unwrap();
        let elapsed = t.elapsed().as_secs_f64();
        assert_eq!(traj.waypoints.len(), 20);
        let (p, a) = check_waypoints(&robot, &traj);
        eprintln!(
            "{name}: worst FK error {p:.2e} m, {:.2e} deg; largest joint step {:.3} rad; {:.1} ms",
            a.to_degrees(),
            traj.max_joint_step(),
            elapsed * 1e3
        );
        // Warm starts keep the arm on one branch: no jumps between waypoints.
        assert!(traj.max_joint_step() < 0.5, "{}", traj.max_joint_step());
    }
}

#[test]
fn trajectory_ends_follow_the_screw_motion() {
    let robot = robot();
    let options = TrajectoryOptions::default();
    let (pts, screw) = lid();
    let a = affordance(&pts, &screw, robot.base.translation).unwrap();
    // The lid's front edge is picked: 10 % of 286 points rounds up to 29,
    // the two outermost rows of 11 (x = -0.15, -0.14) and 7 of the next.
    assert_eq!(a.selected.len(), 29);
    assert!(
        a.point.x < -0.125 && (a.point.z - 0.03).abs() < 1e-12,
        "{:?}",
        a.point
    );
    let (from, to) = (0.2, 1.0);
    let traj = plan(&robot, &screw, a.point, from, to, &options).unwrap();
    let start_value = from - DEFAULT_REVOLUTE_APPROACH;
    let first = &traj.waypoints[0];
    let last = traj.waypoints.last().unwrap();
    assert!((first.screw_value - start_value).abs() < 1e-15);
    assert_eq!(last.screw_value, to);
    let start_tip = screw.exp(start_value).transform_point(a.point);
    assert!(DVec3::from(first.tip).abs_diff_eq(start_tip, 1e-12));
    let end_tip = screw.exp(to - start_value).transform_point(start_tip);
    assert!(
        DVec3::from(last.tip).abs_diff_eq(end_tip, 1e-12),
        "{:?} vs {end_tip:?}",
        last.tip
    );
    // Every tip stays at the affordance point's radius from the hinge.
    let radius = |p: DVec3| {
        let r = p - DVec3::new(0.1, 0.0, 0.03);
        (r - DVec3::Y * r.y).length()
    };
    for w in &traj.waypoints {
        assert!((radius(DVec3::from(w.tip)) - radius(a.point)).abs() < 1e-12);
    }

    // Prismatic, closing (decreasing value): the offset is taken against the
    // motion, so the path starts at from + offset.
    let (pts, screw) = drawer();
    let o = TrajectoryOptions {
        approach_offset: Some(0.05),
        waypoints: 7,
        ..TrajectoryOptions::default()
    };
    let a = affordance(&pts, &screw, robot.base.translation).unwrap();
    let path = tip_path(&screw, a.point, 0.15, 0.0, &o).unwrap();
    assert_eq!(path.len(), 7);
    assert!((path[0].0 - 0.2).abs() < 1e-15 && path[6].0 == 0.0);
    let moved = screw.exp(0.0 - 0.2).transform_point(path[0].1);
    assert!(path[6].1.abs_diff_eq(moved, 1e-12));
    // Points measured at another joint value are carried from there.
    let o2 = TrajectoryOptions {
        reference_value: 0.1,
        ..o.clone()
    };
    let shifted = tip_path(&screw, a.point, 0.15, 0.0, &o2).unwrap();
    assert!(shifted[0].1.abs_diff_eq(path[0].1 + DVec3::X * 0.1, 1e-12));
}

#[test]
fn unreachable_goal_is_reported_with_indices() {
    let robot = robot();
    let (pts, _) = drawer();
    // Sliding 3 m away from the robot: the first waypoints are reachable,
    // the later ones are not.
    let screw = Screw::prismatic(DVec3::X);
    let options = TrajectoryOptions {
        waypoints: 10,
        ..TrajectoryOptions::default()
    };
    match plan_for_part(&robot, &pts, &screw, 0.0, 3.0, &options) {
        Err(TrajectoryError::Unreachable {
            indices,
            total,
            first,
            error,
            ..
        }) => {
            eprintln!("unreachable waypoints {indices:?} of {total}");
            assert_eq!(total, 10);
            assert!(first > 0 && indices[0] == first);
            assert_eq!(*indices.last().unwrap(), 9);
            assert!(matches!(error, IkError::Unreachable { .. }));
        }
        other => panic!("expected Unreachable, got {other:?}"),
    }
}

#[test]
fn trajectory_serialises_to_the_documented_shape() {
    let robot = robot();
    let (pts, screw) = drawer();
    let options = TrajectoryOptions {
        waypoints: 3,
        ..TrajectoryOptions::default()
    };
    let traj = plan_for_part(&robot, &pts, &screw, 0.0, 0.1, &options).unwrap();
    let v: serde_json::Value = serde_json::to_value(&traj).unwrap();
    let w = &v["waypoints"];
    assert_eq!(w.as_array().unwrap().len(), 3);
    assert_eq!(w[0]["tip"].as_array().unwrap().len(), 3);
    let g = w[0]["gripper"].as_array().unwrap();
    assert_eq!(g.len(), 4);
    assert!(g.iter().all(|r| r.as_array().unwrap().len() == 4));
    assert_eq!(w[0]["joints"].as_array().unwrap().len(), 7);
    let back: Trajectory = serde_json::from_value(v).unwrap();
    assert_eq!(back.waypoints.len(), 3);
}

#[test]
fn bad_input_is_an_error() {
    let robot = robot();
    let (pts, screw) = lid();
    let o = TrajectoryOptions::default();
    let p = DVec3::new(-0.1, 0.0, 0.03);
    let invalid = |r: Result<Trajectory, TrajectoryError>| {
        assert!(matches!(r, Err(TrajectoryError::InvalidInput(_))), "{r:?}");
    };
    invalid(plan(&robot, &screw, p, f64::NAN, 1.0, &o));
    invalid(plan(&robot, &screw, DVec3::NAN, 0.0, 1.0, &o));
    invalid(plan(
        &robot,
        &screw,
        p,
        0.0,
        1.0,
        &TrajectoryOptions {
            waypoints: 1,
            ..o.clone()
        },
    ));
    invalid(plan(
        &robot,
        &screw,
        p,
        0.0,
        1.0,
        &TrajectoryOptions {
            approach_offset: Some(-0.1),
            ..o.clone()
        },
    ));
    invalid(plan(
        &robot,
        &screw,
        p,
        0.0,
        1.0,
        &TrajectoryOptions {
            gripper_yaw: f64::INFINITY,
            ..o.clone()
        },
    ));
    let broken = Screw {
        w: DVec3::ZERO,
        ..screw
    };
    invalid(plan(&robot, &broken, p, 0.0, 1.0, &o));
    assert!(matches!(
        plan_for_part(&robot, &[], &screw, 0.0, 1.0, &o),
        Err(TrajectoryError::Affordance(_))
    ));
    // No motion: every waypoint sits at the start, no offset applied.
    let still = tip_path(&screw, p, 0.4, 0.4, &o).unwrap();
    assert!(still.iter().all(|(v, _)| *v == 0.4));
    let _ = pts;
}
