//! Panda kinematics: the hand-computed zero pose, the Jacobian, and inverse
//! kinematics round trips.

use glam::{DMat3, DVec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use screwsplat_manip::panda::{
    self, IkError, IkOptions, JOINT_LIMITS, Joints, Panda, READY, pose_distance,
};
use screwsplat_math::Rigid;
use std::f64::consts::FRAC_1_SQRT_2;

#[test]
fn zero_configuration_matches_the_dh_table_by_hand() {
    // See the calculation in the `panda` module notes.
    let tcp = Panda::default().fk(&[0.0; 7]);
    assert!(
        tcp.translation
            .abs_diff_eq(DVec3::new(0.088, 0.0, 0.8226), 1e-12),
        "{:?}",
        tcp.translation
    );
    let r = tcp.rotation;
    assert!(
        r.x_axis
            .abs_diff_eq(DVec3::new(FRAC_1_SQRT_2, FRAC_1_SQRT_2, 0.0), 1e-12)
    );
    assert!(
        r.y_axis
            .abs_diff_eq(DVec3::new(FRAC_1_SQRT_2, -FRAC_1_SQRT_2, 0.0), 1e-12)
    );
    assert!(r.z_axis.abs_diff_eq(DVec3::new(0.0, 0.0, -1.0), 1e-12));
}

#[test]
fn ready_pose_points_the_hand_down() {
    let tcp = Panda::default().fk(&READY);
    let down = DMat3::from_rotation_x(std::f64::consts::PI);
    assert!(tcp.rotation.abs_diff_eq(down, 1e-12), "{:?}", tcp.rotation);
    // Flange of the ready pose at x = 0.3069 m, z = 0.5903 m (Franka's
    // documented ready pose), TCP 0.1034 m below.
    assert!(
        (tcp.translation.x - 0.3069).abs() < 1e-3,
        "{:?}",
        tcp.translation
    );
    assert!(tcp.translation.y.abs() < 1e-12);
    assert!(
        (tcp.translation.z - (0.5903 - 0.1034)).abs() < 1e-3,
        "{:?}",
        tcp.translation
    );
}

#[test]
fn base_pose_moves_the_whole_arm() {
    let base = Rigid::from_xyz_rpy(DVec3::new(-0.5, 0.2, -0.1), DVec3::new(0.0, 0.0, 0.7));
    let q: Joints = [0.3, -0.2, 0.4, -1.8, 0.1, 1.7, -0.5];
    let world = Panda::new(base).fk(&q);
    let expect = base * Panda::default().fk(&q);
    let (p, a) = pose_distance(&world, &expect);
    assert!(p < 1e-12 && a < 1e-12);
}

#[test]
fn jacobian_matches_finite_differences() {
    let robot = Panda::new(Rigid::from_xyz_rpy(
        DVec3::new(0.1, 0.0, 0.2),
        DVec3::new(0.0, 0.0, 1.0),
    ));
    let q: Joints = [0.3, -0.2, 0.4, -1.8, 0.1, 1.7, -0.5];
    let j = robot.jacobian(&q);
    let h = 1e-6;
    let t0 = robot.fk(&q);
    for k in 0..7 {
        let mut qp = q;
        qp[k] += h;
        let tp = robot.fk(&qp);
        let dp = (tp.translation - t0.translation) / h;
        let dw = panda::rotation_vector(&(tp.rotation * t0.rotation.transpose())) / h;
        let col = [dp.x, dp.y, dp.z, dw.x, dw.y, dw.z];
        for r in 0..6 {
            assert!(
                (col[r] - j[r][k]).abs() < 1e-5,
                "row {r} joint {k}: {} vs {}",
                col[r],
                j[r][k]
            );
        }
    }
}

/// Random configurations inside the limits, with a margin.
fn random_configs(n: usize, seed: u64) -> Vec<Joints> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            std::array::from_fn(|i| {
                let (lo, hi) = JOINT_LIMITS[i];
                let m = 0.1 * (hi - lo);
                rng.random_range(lo + m..hi - m)
            })
        })
        .collect()
}

#[test]
fn ik_reproduces_reachable_poses() {
    let robot = Panda::new(Rigid::from_xyz_rpy(
        DVec3::new(-0.4, 0.1, 0.0),
        DVec3::new(0.0, 0.0, 0.3),
    ));
    let options = IkOptions::default();
    let start = std::time::Instant::now();
    let (mut worst_p, mut worst_a, mut restarts) = (0.0f64, 0.0f64, 0);
    let n = 100;
    for q in random_configs(n, 7) {
        let target = robot.fk(&q);
        let sol = robot.ik(&target, &READY, &options).expect("reachable pose");
        assert!(robot.within_limits(&sol.joints), "{:?}", sol.joints);
        let (p, a) = pose_distance(&robot.fk(&sol.joints), &target);
        assert!(p < 1e-3 && a < 0.5f64.to_radians(), "{p} m, {a} rad");
        worst_p = worst_p.max(p);
        worst_a = worst_a.max(a);
        restarts += sol.attempt;
    }
    eprintln!(
        "IK on {n} random poses: worst {:.3e} m, {:.3e} deg, {restarts} restarts in all, {:.1} ms per solve",
        worst_p,
        worst_a.to_degrees(),
        start.elapsed().as_secs_f64() * 1e3 / n as f64
    );
    assert!(worst_p <= options.position_tolerance && worst_a <= options.orientation_tolerance);
}

#[test]
fn ik_is_deterministic() {
    let robot = Panda::default();
    let target = robot.fk(&random_configs(1, 11)[0]);
    let a = robot.ik(&target, &[0.0; 7], &IkOptions::default()).unwrap();
    let b = robot.ik(&target, &[0.0; 7], &IkOptions::default()).unwrap();
    assert_eq!(a, b);
}

#[test]
fn unreachable_pose_is_an_error_not_a_clipped_result() {
    let robot = Panda::default();
    let far = Rigid::new(
        DMat3::from_rotation_x(std::f64::consts::PI),
        DVec3::new(3.0, 0.0, 0.5),
    );
    match robot.ik(&far, &READY, &IkOptions::default()) {
        Err(IkError::Unreachable {
            attempts,
            position_error,
            ..
        }) => {
            assert_eq!(attempts, 11);
            // The arm reaches about 0.86 m from its shoulder.
            assert!(position_error > 1.5, "{position_error}");
        }
        other => panic!("expected Unreachable, got {other:?}"),
    }
}

#[test]
fn bad_ik_input_is_an_error() {
    let robot = Panda::default();
    let mut nan = robot.fk(&READY);
    nan.translation.x = f64::NAN;
    assert_eq!(
        robot.ik(&nan, &READY, &IkOptions::default()),
        Err(IkError::NonFiniteTarget)
    );
    let mut skewed = robot.fk(&READY);
    skewed.rotation.x_axis *= 2.0;
    assert!(matches!(
        robot.ik(&skewed, &READY, &IkOptions::default()),
        Err(IkError::BadRotation(_))
    ));
    let good = robot.fk(&READY);
    let mut seed = READY;
    seed[3] = f64::INFINITY;
    assert!(matches!(
        robot.ik(&good, &seed, &IkOptions::default()),
        Err(IkError::NonFiniteSeed { joint: 4, .. })
    ));
    let options = IkOptions {
        position_tolerance: 0.0,
        ..IkOptions::default()
    };
    assert!(matches!(
        robot.ik(&good, &READY, &options),
        Err(IkError::InvalidOption(_))
    ));
    let mut inverted = Panda::default();
    inverted.limits[2] = (1.0, -1.0);
    assert!(matches!(
        inverted.ik(&good, &READY, &IkOptions::default()),
        Err(IkError::InvalidRobot(_))
    ));
    let mut no_base = Panda::default();
    no_base.base.translation.y = f64::NAN;
    assert!(matches!(
        no_base.ik(&good, &READY, &IkOptions::default()),
        Err(IkError::InvalidRobot(_))
    ));
    // A seed outside the limits is clamped, not rejected.
    let sol = robot.ik(&good, &[0.0; 7], &IkOptions::default()).unwrap();
    assert!(robot.within_limits(&sol.joints));
}
