//! Kinematic trees of rigid links and their posing.

use crate::SceneError;
use crate::mesh::Mesh;
use glam::{DVec3, Vec3};
use screwsplat_math::Rigid;

/// Joint types of URDF.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UrdfJointType {
    /// Rigid attachment.
    Fixed,
    /// Rotation about the axis within limits.
    Revolute,
    /// Translation along the axis within limits.
    Prismatic,
    /// Rotation about the axis without limits.
    Continuous,
}

impl UrdfJointType {
    /// Parses a URDF joint type name.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "fixed" => Some(Self::Fixed),
            "revolute" => Some(Self::Revolute),
            "prismatic" => Some(Self::Prismatic),
            "continuous" => Some(Self::Continuous),
            _ => None,
        }
    }

    /// Whether the joint rotates (revolute or continuous).
    pub fn is_rotational(self) -> bool {
        matches!(self, Self::Revolute | Self::Continuous)
    }

    /// Whether the joint has a degree of freedom.
    pub fn is_movable(self) -> bool {
        self != Self::Fixed
    }
}

/// A rigid link and its visual geometry in the link frame.
#[derive(Debug, Clone, Default)]
pub struct Link {
    /// Link name.
    pub name: String,
    /// Visual geometry, already placed by the visuals' origins.
    pub mesh: Mesh,
}

/// A joint between two links, as in URDF.
#[derive(Debug, Clone)]
pub struct Joint {
    /// Joint name.
    pub name: String,
    /// Joint type.
    pub kind: UrdfJointType,
    /// Parent link index.
    pub parent: usize,
    /// Child link index.
    pub child: usize,
    /// Pose of the joint frame in the parent link frame (URDF `<origin>`).
    pub origin: Rigid,
    /// Unit axis in the joint frame.
    pub axis: DVec3,
    /// Lower and upper limit (radians or scene units); `None` for continuous
    /// and fixed joints.
    pub limits: Option<(f64, f64)>,
}

impl Joint {
    /// Child-in-parent transform at joint value `q`.
    pub fn transform(&self, q: f64) -> Rigid {
        let motion = match self.kind {
            UrdfJointType::Fixed => Rigid::IDENTITY,
            UrdfJointType::Revolute | UrdfJointType::Continuous => {
                Rigid::rotation_about(self.axis, DVec3::ZERO, q)
            }
            UrdfJointType::Prismatic => Rigid::from_translation(self.axis * q),
        };
        self.origin * motion
    }
}

/// How the URDF root frame maps into the world: `p_world = scale * p + offset`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Placement {
    /// Uniform scale.
    pub scale: f64,
    /// Offset added after scaling.
    pub offset: DVec3,
}

impl Default for Placement {
    fn default() -> Self {
        Self {
            scale: 1.0,
            offset: DVec3::ZERO,
        }
    }
}

impl Placement {
    /// Maps a root-frame point into the world.
    pub fn apply(&self, p: DVec3) -> DVec3 {
        p * self.scale + self.offset
    }
}

/// A movable joint expressed in world coordinates at some configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorldJoint {
    /// Revolute (continuous counts as revolute) or prismatic.
    pub kind: UrdfJointType,
    /// Unit axis direction in the world.
    pub axis: DVec3,
    /// A point on the axis in the world (the joint frame origin).
    pub point: DVec3,
}

/// An articulated object: links, joints, and its placement in the world.
#[derive(Debug, Clone)]
pub struct ArticulatedObject {
    /// Object name.
    pub name: String,
    /// Links; geometry in link frames.
    pub links: Vec<Link>,
    /// Joints; together they form a tree over the links.
    pub joints: Vec<Joint>,
    /// Index of the root link.
    pub root: usize,
    /// Root frame to world.
    pub placement: Placement,
}

impl ArticulatedObject {
    /// Builds an object and checks that the joints form a tree whose root is
    /// the only link without a parent.
    pub fn new(
        name: impl Into<String>,
        links: Vec<Link>,
        joints: Vec<Joint>,
    ) -> Result<Self, SceneError> {
        let n = links.len();
        if n == 0 {
            return Err(SceneError::Invalid("object has no links".into()));
        }
        let mut parent_of = vec![None; n];
        for (ji, j) in joints.iter().enumerate() {
            if j.parent >= n || j.child >= n {
                return Err(SceneError::Invalid(format!(
                    "joint '{}' refers to a link index out of range",
                    j.name
                )));
            }
            if parent_of[j.child].replace(ji).is_some() {
                return Err(SceneError::Invalid(format!(
                    "link '{}' is the child of more than one joint",
                    links[j.child].name
                )));
            }
            if j.kind.is_movable() && (!j.axis.is_finite() || j.axis.length() < 1e-9) {
                return Err(SceneError::Invalid(format!(
                    "joint '{}' has a zero or non-finite axis",
                    j.name
                )));
            }
            if let Some((lo, hi)) = j.limits
                && (!lo.is_finite() || !hi.is_finite() || lo > hi)
            {
                return Err(SceneError::Invalid(format!(
                    "joint '{}' has invalid limits [{lo}, {hi}]",
                    j.name
                )));
            }
        }
        let roots: Vec<usize> = (0..n).filter(|&i| parent_of[i].is_none()).collect();
        if roots.len() != 1 {
            let names: Vec<&str> = roots.iter().map(|&i| links[i].name.as_str()).collect();
            return Err(SceneError::Invalid(format!(
                "the joints must form one tree; links without a parent: {names:?}"
            )));
        }
        let mut joints = joints;
        for j in &mut joints {
            if j.kind.is_movable() {
                j.axis = j.axis.normalize();
            }
        }
        let obj = Self {
            name: name.into(),
            links,
            joints,
            root: roots[0],
            placement: Placement::default(),
        };
        // Detect cycles: every link must reach the root.
        for i in 0..n {
            let mut cur = i;
            let mut steps = 0;
            while let Some(ji) = parent_of[cur] {
                cur = obj.joints[ji].parent;
                steps += 1;
                if steps > n {
                    return Err(SceneError::Invalid(format!(
                        "joint graph has a cycle through link '{}'",
                        obj.links[i].name
                    )));
                }
            }
        }
        Ok(obj)
    }

    /// Indices (into `joints`) of the movable joints, in declaration order:
    /// the order of joint values everywhere.
    pub fn movable_joints(&self) -> Vec<usize> {
        (0..self.joints.len())
            .filter(|&j| self.joints[j].kind.is_movable())
            .collect()
    }

    /// Number of degrees of freedom.
    pub fn dof(&self) -> usize {
        self.movable_joints().len()
    }

    /// Index of the joint whose child is `link`, if any.
    fn parent_joint(&self, link: usize) -> Option<usize> {
        self.joints.iter().position(|j| j.child == link)
    }

    /// Link-to-root transforms at movable joint values `q` (one per movable
    /// joint, in [`Self::movable_joints`] order).
    pub fn link_poses(&self, q: &[f64]) -> Vec<Rigid> {
        let movable = self.movable_joints();
        assert_eq!(q.len(), movable.len(), "one value per movable joint");
        let value = |ji: usize| {
            movable
                .iter()
                .position(|&m| m == ji)
                .map(|k| q[k])
                .unwrap_or(0.0)
        };
        let mut poses: Vec<Option<Rigid>> = vec![None; self.links.len()];
        poses[self.root] = Some(Rigid::IDENTITY);
        // Resolve top-down; the tree was validated in `new`.
        fn resolve(
            obj: &ArticulatedObject,
            link: usize,
            poses: &mut Vec<Option<Rigid>>,
            value: &dyn Fn(usize) -> f64,
        ) -> Rigid {
            if let Some(p) = poses[link] {
                return p;
            }
            let ji = obj.parent_joint(link).expect("non-root link has a parent");
            let j = &obj.joints[ji];
            let parent = resolve(obj, j.parent, poses, value);
            let pose = parent * j.transform(value(ji));
            poses[link] = Some(pose);
            pose
        }
        (0..self.links.len())
            .map(|l| resolve(self, l, &mut poses, &value))
            .collect()
    }

    /// Rigid part of every link: 0 for links attached to the root through
    /// fixed joints only, otherwise `1 + k` where `k` is the position (in
    /// [`Self::movable_joints`]) of the nearest movable joint above the link.
    pub fn link_parts(&self) -> Vec<usize> {
        let movable = self.movable_joints();
        (0..self.links.len())
            .map(|l| {
                let mut cur = l;
                while let Some(ji) = self.parent_joint(cur) {
                    if let Some(k) = movable.iter().position(|&m| m == ji) {
                        return k + 1;
                    }
                    cur = self.joints[ji].parent;
                }
                0
            })
            .collect()
    }

    /// Number of rigid parts (base plus one per movable joint).
    pub fn part_count(&self) -> usize {
        self.dof() + 1
    }

    /// World-space triangles of each part at joint values `q`: element `p`
    /// holds part `p`'s mesh.
    pub fn posed_parts(&self, q: &[f64]) -> Vec<Mesh> {
        let poses = self.link_poses(q);
        let parts = self.link_parts();
        let mut out = vec![Mesh::default(); self.part_count()];
        for (li, link) in self.links.iter().enumerate() {
            let t = self.placed(&poses[li]);
            let mut m = link.mesh.clone();
            m.map_positions(|p| {
                let w = t.0.transform_point(p.as_dvec3()) * t.1 + t.2;
                w.as_vec3()
            });
            out[parts[li]].append(&m);
        }
        out
    }

    /// (rigid, scale, offset) taking link coordinates to the world.
    fn placed(&self, link_pose: &Rigid) -> (Rigid, f64, DVec3) {
        (*link_pose, self.placement.scale, self.placement.offset)
    }

    /// Movable joints in world coordinates at joint values `q`.
    pub fn world_joints(&self, q: &[f64]) -> Vec<WorldJoint> {
        let poses = self.link_poses(q);
        self.movable_joints()
            .into_iter()
            .map(|ji| {
                let j = &self.joints[ji];
                let frame = poses[j.parent] * j.origin;
                let kind = if j.kind.is_rotational() {
                    UrdfJointType::Revolute
                } else {
                    UrdfJointType::Prismatic
                };
                WorldJoint {
                    kind,
                    axis: frame.transform_vector(j.axis).normalize(),
                    point: self.placement.apply(frame.translation),
                }
            })
            .collect()
    }

    /// Limits of each movable joint; continuous joints get `[-pi, pi]`.
    pub fn joint_limits(&self) -> Vec<(f64, f64)> {
        self.movable_joints()
            .into_iter()
            .map(|ji| {
                let j = &self.joints[ji];
                j.limits
                    .unwrap_or((-std::f64::consts::PI, std::f64::consts::PI))
            })
            .collect()
    }

    /// World bounds of the whole object at `q`.
    pub fn bounds(&self, q: &[f64]) -> Option<(Vec3, Vec3)> {
        let mut all = Mesh::default();
        for m in self.posed_parts(q) {
            all.append(&m);
        }
        all.bounds()
    }

    /// A placement that scales the root frame uniformly so that the largest
    /// side of the bounding box at joint values `q` is `max_extent`, and puts
    /// the box centre at the world origin. The current placement plays no
    /// part. An object without geometry gets the identity; a degenerate box
    /// or a `max_extent` that is not positive and finite keeps scale 1.
    ///
    /// # Panics
    ///
    /// When `q` does not hold one value per movable joint.
    pub fn fit_placement(&self, q: &[f64], max_extent: f64) -> Placement {
        let poses = self.link_poses(q);
        let mut lo = DVec3::INFINITY;
        let mut hi = DVec3::NEG_INFINITY;
        for (link, pose) in self.links.iter().zip(&poses) {
            for p in link.mesh.triangles.iter().flat_map(|t| t.p.iter()) {
                let w = pose.transform_point(p.as_dvec3());
                lo = lo.min(w);
                hi = hi.max(w);
            }
        }
        if lo.x > hi.x {
            return Placement::default();
        }
        let side = (hi - lo).max_element();
        let scale = if side > 0.0 && max_extent > 0.0 && max_extent.is_finite() {
            max_extent / side
        } else {
            1.0
        };
        Placement {
            scale,
            offset: -(lo + hi) * 0.5 * scale,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{Material, Triangle};
    use glam::Vec2;

    fn tri_at(x: f32) -> Mesh {
        Mesh {
            triangles: vec![Triangle {
                p: [
                    Vec3::new(x, 0.0, 0.0),
                    Vec3::new(x, 1.0, 0.0),
                    Vec3::new(x, 0.0, 1.0),
                ],
                uv: [Vec2::ZERO; 3],
                material: 0,
            }],
            materials: vec![Material::solid("m", [1.0; 3])],
        }
    }

    fn chain() -> ArticulatedObject {
        // root -fixed-> a -revolute(z at x=1)-> b -prismatic(x)-> c
        let links = vec![
            Link {
                name: "root".into(),
                mesh: Mesh::default(),
            },
            Link {
                name: "a".into(),
                mesh: tri_at(0.0),
            },
            Link {
                name: "b".into(),
                mesh: tri_at(2.0),
            },
            Link {
                name: "c".into(),
                mesh: tri_at(3.0),
            },
        ];
        let joints = vec![
            Joint {
                name: "fix".into(),
                kind: UrdfJointType::Fixed,
                parent: 0,
                child: 1,
                origin: Rigid::IDENTITY,
                axis: DVec3::X,
                limits: None,
            },
            Joint {
                name: "rev".into(),
                kind: UrdfJointType::Revolute,
                parent: 1,
                child: 2,
                origin: Rigid::from_translation(DVec3::new(1.0, 0.0, 0.0)),
                axis: DVec3::Z,
                limits: Some((-1.0, 1.0)),
            },
            Joint {
                name: "pri".into(),
                kind: UrdfJointType::Prismatic,
                parent: 2,
                child: 3,
                origin: Rigid::IDENTITY,
                axis: DVec3::X,
                limits: Some((0.0, 0.5)),
            },
        ];
        ArticulatedObject::new("chain", links, joints).unwrap()
    }

    #[test]
    fn parts_follow_nearest_movable_joint() {
        let o = chain();
        assert_eq!(o.link_parts(), vec![0, 0, 1, 2]);
        assert_eq!(o.dof(), 2);
    }

    #[test]
    fn chained_joints_compose() {
        let o = chain();
        let poses = o.link_poses(&[std::f64::consts::FRAC_PI_2, 0.5]);
        // b's frame sits at (1,0,0) turned 90 degrees about z: its (2,0,0) is (1,2,0).
        let p = poses[2].transform_point(DVec3::new(2.0, 0.0, 0.0));
        assert!(p.abs_diff_eq(DVec3::new(1.0, 2.0, 0.0), 1e-12));
        // c slides 0.5 along b's x, which now points along world y.
        let p = poses[3].transform_point(DVec3::ZERO);
        assert!(p.abs_diff_eq(DVec3::new(1.0, 0.5, 0.0), 1e-12));
        let wj = o.world_joints(&[std::f64::consts::FRAC_PI_2, 0.5]);
        assert!(wj[1].axis.abs_diff_eq(DVec3::Y, 1e-12));
    }

    #[test]
    fn rejects_two_roots_and_cycles() {
        let links = vec![
            Link {
                name: "a".into(),
                mesh: Mesh::default(),
            },
            Link {
                name: "b".into(),
                mesh: Mesh::default(),
            },
        ];
        assert!(ArticulatedObject::new("x", links.clone(), vec![]).is_err());
        let j = |p, c| Joint {
            name: "j".into(),
            kind: UrdfJointType::Fixed,
            parent: p,
            child: c,
            origin: Rigid::IDENTITY,
            axis: DVec3::X,
            limits: None,
        };
        assert!(ArticulatedObject::new("x", links, vec![j(0, 1), j(1, 0)]).is_err());
    }

    #[test]
    fn fit_placement_centres_and_scales() {
        let mut o = chain();
        o.placement.scale = 7.0;
        let q = [0.0, 0.0];
        let p = o.fit_placement(&q, 2.0);
        assert!((p.scale - 0.5).abs() < 1e-12);
        o.placement = p;
        let (lo, hi) = o.bounds(&q).unwrap();
        assert!(lo.abs_diff_eq(Vec3::new(-1.0, -0.25, -0.25), 1e-6), "{lo}");
        assert!(hi.abs_diff_eq(Vec3::new(1.0, 0.25, 0.25), 1e-6), "{hi}");
        assert_eq!(o.fit_placement(&q, f64::NAN).scale, 1.0);
        let empty = ArticulatedObject::new(
            "e",
            vec![Link {
                name: "a".into(),
                mesh: Mesh::default(),
            }],
            vec![],
        )
        .unwrap();
        assert_eq!(empty.fit_placement(&[], 1.0), Placement::default());
    }
}
