//! Arbitrary input never panics: it yields a result or an error.

use glam::{DMat3, DVec3};
use proptest::prelude::*;
use screwsplat_manip::affordance;
use screwsplat_manip::bo::{BoOptions, minimize};
use screwsplat_manip::panda::{IkOptions, Panda, READY};
use screwsplat_math::{JointKind, Rigid, Screw};

fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => -2.0f64..2.0,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(0.0),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn bo_never_panics(lo in any_f64(), width in any_f64(), nan_every in 1usize..4) {
        let mut k = 0;
        let f = |x: &[f64]| {
            k += 1;
            if k % nan_every == 0 { f64::NAN } else { x[0].sin() }
        };
        let o = BoOptions { n_calls: 12, n_candidates: 200, ..BoOptions::default() };
        let _ = minimize(f, &[(lo, lo + width)], &o);
    }

    #[test]
    fn affordance_never_panics(
        pts in prop::collection::vec((any_f64(), any_f64(), any_f64()), 0..40),
        w in (any_f64(), any_f64(), any_f64()),
        v in (any_f64(), any_f64(), any_f64()),
        prismatic in any::<bool>(),
    ) {
        let pts: Vec<DVec3> = pts.into_iter().map(|(x, y, z)| DVec3::new(x, y, z)).collect();
        let screw = Screw {
            kind: if prismatic { JointKind::Prismatic } else { JointKind::Revolute },
            w: DVec3::new(w.0, w.1, w.2),
            v: DVec3::new(v.0, v.1, v.2),
        };
        if let Ok(a) = affordance(&pts, &screw, DVec3::new(-0.5, 0.0, 0.0)) {
            prop_assert!(a.point.is_finite());
            prop_assert!(!a.selected.is_empty());
        }
    }

    #[test]
    fn ik_never_panics(x in any_f64(), y in any_f64(), z in any_f64(), yaw in any_f64()) {
        let robot = Panda::default();
        let target = Rigid::new(DMat3::from_rotation_z(yaw) * DMat3::from_rotation_x(3.0), DVec3::new(x, y, z));
        let o = IkOptions { restarts: 2, ..IkOptions::default() };
        if let Ok(s) = robot.ik(&target, &READY, &o) {
            prop_assert!(robot.within_limits(&s.joints));
        }
    }
}
