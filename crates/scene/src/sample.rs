//! Area-weighted uniform sampling of surfaces, for Chamfer distances against
//! ground truth.
//!
//! Points are chosen as a triangle (with probability proportional to its
//! area) and uniform barycentric coordinates in it. [`sample_parts`] makes
//! that choice on the link-frame meshes, before posing, so one seed gives the
//! same material points at every configuration: posing is rigid (plus the
//! placement's uniform scale), so the area weights would be the same anyway,
//! and choosing before posing keeps rounding from ever changing a choice.

use crate::mesh::{Mesh, Triangle};
use crate::object::ArticulatedObject;
use glam::DVec3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Samples on the rigid parts of an object at one configuration.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PartSamples {
    /// `parts[p]`: points on part `p` of [`ArticulatedObject::posed_parts`]
    /// (empty when the part has no area).
    pub parts: Vec<Vec<DVec3>>,
    /// Points on the whole object, drawn independently of `parts`.
    pub whole: Vec<DVec3>,
}

/// A point on a triangle list, independent of where the triangles are:
/// `p0 + b1 (p1 - p0) + b2 (p2 - p0)` on triangle `triangle`.
#[derive(Debug, Clone, Copy)]
struct SurfacePoint {
    triangle: usize,
    b1: f64,
    b2: f64,
}

/// Area of a triangle, in f64 so that large meshes sum accurately.
fn area(t: &Triangle) -> f64 {
    let [a, b, c] = t.p.map(|p| p.as_dvec3());
    0.5 * (b - a).cross(c - a).length()
}

/// The point `s` on triangle `t`.
fn point_on(t: &Triangle, s: SurfacePoint) -> DVec3 {
    let [a, b, c] = t.p.map(|p| p.as_dvec3());
    a + (b - a) * s.b1 + (c - a) * s.b2
}

/// `n` points on triangles with areas `areas`, area-weighted; none when the
/// total area is zero.
fn choose(areas: &[f64], n: usize, rng: &mut ChaCha8Rng) -> Vec<SurfacePoint> {
    let mut cdf = Vec::with_capacity(areas.len());
    let mut total = 0.0;
    for &a in areas {
        // Non-finite areas (from overflow) are skipped rather than poisoning
        // every weight.
        if a.is_finite() && a > 0.0 {
            total += a;
        }
        cdf.push(total);
    }
    let Some(last) = areas.iter().rposition(|&a| a.is_finite() && a > 0.0) else {
        return Vec::new();
    };
    (0..n)
        .map(|_| {
            let u = rng.random::<f64>() * total;
            // The first triangle whose cumulative area passes `u`; clamped
            // since rounding can make `u` equal the total.
            let triangle = cdf.partition_point(|&c| c <= u).min(last);
            // Square root of one uniform makes the density uniform in area.
            let s = rng.random::<f64>().sqrt();
            let r = rng.random::<f64>();
            SurfacePoint {
                triangle,
                b1: s * (1.0 - r),
                b2: s * r,
            }
        })
        .collect()
}

/// A generator for stream `stream` of `seed`, so that the draws for
/// different parts do not depend on each other.
fn rng(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    rng
}

/// `n` points uniformly distributed over the area of `mesh`, the same for
/// the same seed. Empty when the mesh has no area.
pub fn sample_surface(mesh: &Mesh, n: usize, seed: u64) -> Vec<glam::DVec3> {
    let areas: Vec<f64> = mesh.triangles.iter().map(area).collect();
    choose(&areas, n, &mut rng(seed, 0))
        .into_iter()
        .map(|s| point_on(&mesh.triangles[s.triangle], s))
        .collect()
}

/// `n` points on each part of `obj` posed at joint values `q`, and `n` on the
/// whole, in world coordinates.
///
/// The points are material points: which triangle and where in it is chosen
/// from `seed` alone, never from `q`, so `sample_parts(obj, q0, n, s)` and
/// `sample_parts(obj, q1, n, s)` give corresponding points, sample `i` of
/// one being sample `i` of the other carried by the joints' motion.
///
/// # Panics
///
/// When `q` does not hold one value per movable joint.
pub fn sample_parts(obj: &ArticulatedObject, q: &[f64], n: usize, seed: u64) -> PartSamples {
    let poses = obj.link_poses(q);
    let link_parts = obj.link_parts();
    // Each part's triangles as (link, triangle), in the order posed_parts
    // appends them.
    let mut members: Vec<Vec<(usize, usize)>> = vec![Vec::new(); obj.part_count()];
    for (li, link) in obj.links.iter().enumerate() {
        members[link_parts[li]].extend((0..link.mesh.triangles.len()).map(|ti| (li, ti)));
    }
    let sample = |tris: &[(usize, usize)], stream: u64| -> Vec<DVec3> {
        let areas: Vec<f64> = tris
            .iter()
            .map(|&(li, ti)| area(&obj.links[li].mesh.triangles[ti]))
            .collect();
        choose(&areas, n, &mut rng(seed, stream))
            .into_iter()
            .map(|s| {
                let (li, ti) = tris[s.triangle];
                let local = point_on(&obj.links[li].mesh.triangles[ti], s);
                obj.placement.apply(poses[li].transform_point(local))
            })
            .collect()
    };
    let parts = members
        .iter()
        .enumerate()
        .map(|(p, tris)| sample(tris, p as u64 + 1))
        .collect();
    let whole = sample(&members.concat(), 0);
    PartSamples { parts, whole }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Material;
    use crate::object::{Joint, Link, UrdfJointType};
    use glam::{Vec2, Vec3};
    use screwsplat_math::Rigid;

    fn mesh(tris: &[[[f32; 3]; 3]]) -> Mesh {
        Mesh {
            triangles: tris
                .iter()
                .map(|t| Triangle {
                    p: t.map(Vec3::from),
                    uv: [Vec2::ZERO; 3],
                    material: 0,
                })
                .collect(),
            materials: vec![Material::solid("m", [1.0; 3])],
        }
    }

    fn unit_square() -> Mesh {
        mesh(&[
            [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]],
            [[0.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]],
        ])
    }

    /// A base square and a door square hinged on the z axis through x = 1.
    fn hinged() -> ArticulatedObject {
        let mut door = unit_square();
        door.map_positions(|p| Vec3::new(p.x, 0.0, p.y));
        let links = vec![
            Link {
                name: "base".into(),
                mesh: unit_square(),
            },
            Link {
                name: "door".into(),
                mesh: door,
            },
        ];
        let joints = vec![Joint {
            name: "hinge".into(),
            kind: UrdfJointType::Revolute,
            parent: 0,
            child: 1,
            origin: Rigid::from_translation(DVec3::X),
            axis: DVec3::Z,
            limits: Some((-2.0, 2.0)),
        }];
        let mut obj = ArticulatedObject::new("hinged", links, joints).unwrap();
        obj.placement.scale = 2.0;
        obj.placement.offset = DVec3::new(0.0, 0.0, 1.0);
        obj
    }

    #[test]
    fn samples_lie_on_the_surface() {
        let pts = sample_surface(&unit_square(), 2000, 3);
        assert_eq!(pts.len(), 2000);
        for p in &pts {
            assert_eq!(p.z, 0.0);
            assert!(
                (0.0..=1.0).contains(&p.x) && (0.0..=1.0).contains(&p.y),
                "{p}"
            );
        }
        // Uniform over the square: the mean is near its centre.
        let mean = pts.iter().sum::<DVec3>() / pts.len() as f64;
        assert!(
            mean.truncate().distance(glam::DVec2::splat(0.5)) < 0.03,
            "{mean}"
        );
    }

    #[test]
    fn deterministic_for_a_seed() {
        let m = unit_square();
        assert_eq!(sample_surface(&m, 100, 7), sample_surface(&m, 100, 7));
        assert_ne!(sample_surface(&m, 100, 7), sample_surface(&m, 100, 8));
        let o = hinged();
        assert_eq!(
            sample_parts(&o, &[0.3], 50, 1),
            sample_parts(&o, &[0.3], 50, 1)
        );
    }

    #[test]
    fn empty_and_degenerate_meshes_give_no_points() {
        assert!(sample_surface(&Mesh::default(), 10, 0).is_empty());
        let flat = mesh(&[[[0.0; 3], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]]);
        assert!(sample_surface(&flat, 10, 0).is_empty());
        assert!(sample_surface(&unit_square(), 0, 0).is_empty());
    }

    #[test]
    fn weights_follow_area() {
        // Areas 3 : 1, far apart so that each point tells its triangle.
        let m = mesh(&[
            [[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [0.0, 2.0, 0.0]],
            [[10.0, 0.0, 0.0], [11.0, 0.0, 0.0], [10.0, 2.0, 0.0]],
        ]);
        let pts = sample_surface(&m, 40_000, 11);
        let big = pts.iter().filter(|p| p.x < 5.0).count() as f64;
        let ratio = big / (pts.len() as f64 - big);
        assert!((ratio - 3.0).abs() < 0.15, "ratio {ratio}");
    }

    #[test]
    fn samples_are_material_points_across_configurations() {
        let o = hinged();
        let a = sample_parts(&o, &[0.0], 500, 5);
        let b = sample_parts(&o, &[1.1], 500, 5);
        assert_eq!(a.parts.len(), 2);
        assert!(a.parts.iter().all(|p| p.len() == 500));
        assert_eq!(a.whole.len(), 500);
        // The base does not move: the very same points.
        assert_eq!(a.parts[0], b.parts[0]);
        // The door's points are carried by the hinge: a rotation about the
        // world axis through (2, 0, 1) (placement applied).
        let turn = Rigid::rotation_about(DVec3::Z, DVec3::new(2.0, 0.0, 1.0), 1.1);
        for (p, q) in a.parts[1].iter().zip(&b.parts[1]) {
            assert!(turn.transform_point(*p).abs_diff_eq(*q, 1e-5), "{p} {q}");
        }
        // Whole-object samples correspond too, on both parts in proportion
        // to area (equal here).
        let on_door = a.whole.iter().filter(|p| p.x > 2.0 + 1e-9).count();
        assert!((200..300).contains(&on_door), "{on_door}");
        for (p, q) in a.whole.iter().zip(&b.whole) {
            let moved = turn.transform_point(*p);
            assert!(p.abs_diff_eq(*q, 1e-12) || moved.abs_diff_eq(*q, 1e-5));
        }
        // Points lie on the posed meshes: the door stands in the plane y = 0.
        assert!(a.parts[1].iter().all(|p| p.y.abs() < 1e-6));
    }

    #[test]
    fn a_part_without_area_gets_no_points() {
        let links = vec![
            Link {
                name: "base".into(),
                mesh: unit_square(),
            },
            Link {
                name: "empty".into(),
                mesh: Mesh::default(),
            },
        ];
        let joints = vec![Joint {
            name: "slide".into(),
            kind: UrdfJointType::Prismatic,
            parent: 0,
            child: 1,
            origin: Rigid::IDENTITY,
            axis: DVec3::X,
            limits: Some((0.0, 1.0)),
        }];
        let o = ArticulatedObject::new("o", links, joints).unwrap();
        let s = sample_parts(&o, &[0.5], 10, 0);
        assert_eq!(s.parts[0].len(), 10);
        assert!(s.parts[1].is_empty());
        assert_eq!(s.whole.len(), 10);
    }
}
