//! Procedural articulated objects compiled into the binary, so that demos
//! and tests need no files.
//!
//! World conventions: z up, metres, front towards +x. Every object is built
//! already centred near the origin (its placement stays the identity) and
//! stays inside `[-0.25, 0.25]³` over its whole joint range, the volume the
//! paper's 1 m hemispherical rig sees well. Parts are closed boxes with
//! distinct textured hues; positive joint values open.

use crate::mesh::Mesh;
use crate::object::{ArticulatedObject, Joint, Link, UrdfJointType};
use crate::procedural::{self, MeshBuilder};
use glam::{Vec3, vec3};
use screwsplat_math::Rigid;

/// Names accepted by [`builtin`].
pub const BUILTIN_NAMES: &[&str] = &[
    "laptop",
    "drawer",
    "fridge",
    "storage-3",
    "box-lid",
    "fridge-wide",
    "cabinet-5",
    "dresser-6",
];

/// The built-in object called `name`, or `None` for an unknown name.
pub fn builtin(name: &str) -> Option<ArticulatedObject> {
    let object = match name {
        "laptop" => laptop(),
        "drawer" => drawer(),
        "fridge" => fridge(),
        "storage-3" => storage3(),
        "box-lid" => box_lid(),
        "fridge-wide" => fridge_wide(),
        "cabinet-5" => cabinet5(),
        "dresser-6" => dresser6(),
        _ => return None,
    };
    Some(object)
}

/// A one-line description of the built-in object `name`, for listings.
pub fn describe(name: &str) -> Option<&'static str> {
    Some(match name {
        "laptop" => {
            "laptop 0.32 m wide; lid on a revolute hinge along the back of the base, 0 (closed) to 2.0 rad"
        }
        "drawer" => "chest 0.36 x 0.24 x 0.20 m with one drawer; prismatic, slides out 0 to 0.16 m",
        "fridge" => {
            "fridge 0.44 m tall; full-height door on a vertical revolute hinge, 0 to 1.6 rad"
        }
        "storage-3" => {
            "cabinet 0.38 x 0.24 x 0.32 m; hinged door (revolute, 0 to 1.6 rad) and two drawers (prismatic, 0 to 0.16 m)"
        }
        "box-lid" => {
            "open box 0.30 x 0.22 x 0.15 m; lid on a revolute hinge along the back, 0 (closed) to 2.0 rad"
        }
        "fridge-wide" => {
            "fridge 0.44 m tall; door on a vertical revolute hinge opening flat against the side, 0 to 3.0 rad (172 degrees)"
        }
        "cabinet-5" => {
            "cabinet 0.44 x 0.24 x 0.32 m; a door on each side (revolute, 0 to 1.6 rad) and three drawers in the middle (prismatic, 0 to 0.12 m)"
        }
        "dresser-6" => {
            "dresser 0.40 x 0.25 x 0.36 m; six drawers in two columns of three (prismatic, 0 to 0.12 m)"
        }
        _ => return None,
    })
}

/// Panel thickness of cabinets.
const PANEL: f32 = 0.012;

/// Collects the links and joints of an object whose movable parts all hang
/// off the base.
struct Assembly {
    links: Vec<Link>,
    joints: Vec<Joint>,
}

impl Assembly {
    /// Starts from the static body.
    fn new(base: Mesh) -> Self {
        Self {
            links: vec![Link {
                name: "base".into(),
                mesh: base,
            }],
            joints: Vec::new(),
        }
    }

    /// Adds a part attached to the base. `mesh` is in base coordinates at
    /// the closed configuration; it is moved into the joint frame, which
    /// sits at `point` (on the hinge axis for revolute joints) unrotated,
    /// so that the joint axis reads the same in base and joint frames.
    fn attach(
        &mut self,
        link: &str,
        kind: UrdfJointType,
        mut mesh: Mesh,
        point: Vec3,
        axis: Vec3,
        limits: (f64, f64),
    ) {
        mesh.map_positions(|p| p - point);
        self.links.push(Link {
            name: link.into(),
            mesh,
        });
        let suffix = if kind.is_rotational() {
            "hinge"
        } else {
            "slide"
        };
        self.joints.push(Joint {
            name: format!("{link}_{suffix}"),
            kind,
            parent: 0,
            child: self.links.len() - 1,
            origin: Rigid::from_translation(point.as_dvec3()),
            axis: axis.as_dvec3(),
            limits: Some(limits),
        });
    }

    fn finish(self, name: &str) -> ArticulatedObject {
        ArticulatedObject::new(name, self.links, self.joints)
            .expect("built-in objects are valid trees")
    }
}

/// A handle on a face looking along +x at `front`: a bar on two posts,
/// centred at `(y, z)`, `length` long along y (or z when `vertical`).
fn handle(
    mb: &mut MeshBuilder,
    material: u32,
    front: f32,
    y: f32,
    z: f32,
    length: f32,
    vertical: bool,
) {
    const POST: f32 = 0.010;
    const DEPTH: f32 = 0.018;
    const BAR: f32 = 0.012;
    // (along, across) to (y, z).
    let at = |a: f32, c: f32| {
        if vertical {
            (y + c, z + a)
        } else {
            (y + a, z + c)
        }
    };
    let half = 0.5 * length;
    for end in [-1.0, 1.0] {
        let centre = end * (half - 0.5 * POST - 0.01);
        let (y0, z0) = at(centre - 0.5 * POST, -0.5 * POST);
        let (y1, z1) = at(centre + 0.5 * POST, 0.5 * POST);
        mb.cuboid(
            vec3(front, y0.min(y1), z0.min(z1)),
            vec3(front + DEPTH - 0.007, y0.max(y1), z0.max(z1)),
            material,
        );
    }
    let (y0, z0) = at(-half, -0.5 * BAR);
    let (y1, z1) = at(half, 0.5 * BAR);
    mb.cuboid(
        vec3(front + DEPTH - 0.007, y0.min(y1), z0.min(z1)),
        vec3(front + DEPTH, y0.max(y1), z0.max(z1)),
        material,
    );
}

/// A carcass open towards +x: bottom, top, two sides and a back, the sides
/// and back fitted between the others so that no faces overlap.
fn carcass(mb: &mut MeshBuilder, material: u32, min: Vec3, max: Vec3) {
    let t = PANEL;
    mb.cuboid(min, vec3(max.x, max.y, min.z + t), material);
    mb.cuboid(vec3(min.x, min.y, max.z - t), max, material);
    for (y0, y1) in [(min.y, min.y + t), (max.y - t, max.y)] {
        mb.cuboid(
            vec3(min.x, y0, min.z + t),
            vec3(max.x, y1, max.z - t),
            material,
        );
    }
    mb.cuboid(
        vec3(min.x, min.y + t, min.z + t),
        vec3(min.x + t, max.y - t, max.z - t),
        material,
    );
}

/// A drawer, in base coordinates at the closed configuration.
struct DrawerSpec {
    /// Hue of the front; the box gets a paler one.
    colour: [f32; 3],
    /// Texture seed.
    seed: u32,
    /// Front panel; its back face lies on the carcass front.
    front: (Vec3, Vec3),
    /// The carcass opening the box slides in (only y and z are used).
    opening: (Vec3, Vec3),
    /// Length of the box behind the front.
    depth: f32,
    /// Height of the box walls.
    height: f32,
}

/// The mesh of a drawer: front panel, handle, and a box of four walls
/// inside the opening with a small clearance all round.
fn drawer_part(spec: &DrawerSpec) -> Mesh {
    const GAP: f32 = 0.003;
    const WALL: f32 = 0.007;
    let mut mb = MeshBuilder::new();
    let face = mb.material("drawer_front", &procedural::checker(spec.colour, spec.seed));
    let inside = mb.material(
        "drawer_box",
        &procedural::checker(lighter(spec.colour), spec.seed ^ 0x10),
    );
    let metal = mb.material(
        "handle",
        &procedural::metal([0.78, 0.78, 0.8], spec.seed ^ 0x20),
    );
    let (front_min, front_max) = spec.front;
    let (inner_min, inner_max) = spec.opening;
    mb.cuboid(front_min, front_max, face);
    let front = front_min.x;
    let (x0, y0, z0) = (front - spec.depth, inner_min.y + GAP, inner_min.z + GAP);
    let (y1, z1) = (inner_max.y - GAP, z0 + spec.height);
    mb.cuboid(vec3(x0, y0, z0), vec3(front, y0 + WALL, z1), inside);
    mb.cuboid(vec3(x0, y1 - WALL, z0), vec3(front, y1, z1), inside);
    mb.cuboid(
        vec3(x0, y0 + WALL, z0),
        vec3(x0 + WALL, y1 - WALL, z1),
        inside,
    );
    mb.cuboid(
        vec3(x0 + WALL, y0 + WALL, z0),
        vec3(front, y1 - WALL, z0 + WALL),
        inside,
    );
    let centre = 0.5 * (front_min + front_max);
    let width = front_max.y - front_min.y;
    handle(
        &mut mb,
        metal,
        front_max.x,
        centre.y,
        centre.z,
        (0.4 * width).min(0.12),
        false,
    );
    mb.finish()
}

/// A paler version of `colour`, for insides.
fn lighter(colour: [f32; 3]) -> [f32; 3] {
    colour.map(|c| 0.55 * c + 0.45)
}

/// Laptop: a base with keyboard and trackpad, and a lid whose inner face is
/// a screen, hinged along the back edge of the base (axis -y, so that a
/// positive angle lifts the lid). The lid rotates about its own back-bottom
/// edge, so when open past 90 degrees it swings behind the base instead of
/// into it.
fn laptop() -> ArticulatedObject {
    // Depth along x, width along y; shifted forwards so that the opened lid
    // and the base together stay centred.
    let (x0, x1) = (-0.08, 0.14);
    let (y0, y1) = (-0.16, 0.16);
    let (z0, z1) = (-0.12, -0.10);
    let mut mb = MeshBuilder::new();
    let shell = mb.material("base_shell", &procedural::checker([0.70, 0.76, 0.86], 11));
    let keys = mb.material("keyboard", &procedural::key_grid(12));
    let pad = mb.material("trackpad", &procedural::checker([0.45, 0.47, 0.52], 13));
    mb.cuboid(vec3(x0, y0, z0), vec3(x1, y1, z1), shell);
    // Key rows land on whole 2 cm cells of the key texture.
    mb.cuboid(vec3(-0.06, -0.14, z1), vec3(0.04, 0.14, z1 + 0.0015), keys);
    mb.cuboid(vec3(0.07, -0.045, z1), vec3(0.125, 0.045, z1 + 0.0008), pad);
    let mut assembly = Assembly::new(mb.finish());

    // Closed, the lid lies 3 mm above the base: clear of the keys.
    let (l0, l1) = (z1 + 0.003, z1 + 0.011);
    let mut mb = MeshBuilder::new();
    let lid = mb.material("lid_shell", &procedural::checker([0.92, 0.58, 0.32], 14));
    let bezel = mb.material("bezel", &procedural::checker([0.30, 0.30, 0.34], 15));
    let display = mb.material("screen", &procedural::screen(16));
    mb.cuboid_faces(
        vec3(x0, y0, l0),
        vec3(x1, y1, l1),
        [lid, lid, lid, lid, bezel, lid],
    );
    // The display stands 0.5 mm proud of the bezel, still clear of the keys.
    mb.cuboid(
        vec3(x0 + 0.012, y0 + 0.012, l0 - 0.0005),
        vec3(x1 - 0.012, y1 - 0.012, l0),
        display,
    );
    assembly.attach(
        "lid",
        UrdfJointType::Revolute,
        mb.finish(),
        vec3(x0, 0.0, l0),
        Vec3::NEG_Y,
        (0.0, 2.0),
    );
    assembly.finish("laptop")
}

/// Chest with one drawer sliding out along +x; the carcass is open at the
/// front so that its cavity shows when the drawer is out.
fn drawer() -> ArticulatedObject {
    // The front sits at x = 0.055 so that the opened drawer and handle
    // (0.03 + 0.16 m further) stay inside 0.25.
    let front = 0.055;
    let min = vec3(front - 0.24, -0.18, -0.10);
    let max = vec3(front, 0.18, 0.10);
    let mut mb = MeshBuilder::new();
    let wood = mb.material("carcass", &procedural::wood([0.80, 0.58, 0.36], 21));
    carcass(&mut mb, wood, min, max);
    let mut assembly = Assembly::new(mb.finish());

    let t = PANEL;
    let reveal = 0.003;
    let drawer = drawer_part(&DrawerSpec {
        colour: [0.30, 0.68, 0.62],
        seed: 22,
        front: (
            vec3(front, min.y + reveal, min.z + reveal),
            vec3(front + t, max.y - reveal, max.z - reveal),
        ),
        opening: (min + Vec3::splat(t), max - Vec3::splat(t)),
        depth: 0.21,
        height: 0.12,
    });
    assembly.attach(
        "drawer",
        UrdfJointType::Prismatic,
        drawer,
        vec3(front, 0.0, 0.0),
        Vec3::X,
        (0.0, 0.16),
    );
    assembly.finish("drawer")
}

/// Fridge: a tall open-front body with two shelves and a full-height door
/// hinged on its +y vertical edge (axis +z). The hinge is at the door's
/// back edge, so the door swings out clear of the body.
fn fridge() -> ArticulatedObject {
    // Front at x = 0.02: the door (0.22 wide) opened to 90 degrees then
    // reaches x = 0.24.
    let front = 0.02;
    let min = vec3(front - 0.22, -0.11, -0.22);
    let max = vec3(front, 0.11, 0.22);
    let mut mb = MeshBuilder::new();
    let shell = mb.material("body", &procedural::checker([0.62, 0.78, 0.92], 31));
    let liner = mb.material("liner", &procedural::checker([0.92, 0.92, 0.86], 32));
    carcass(&mut mb, shell, min, max);
    for z in [-0.06, 0.07] {
        mb.cuboid(
            vec3(min.x + PANEL, min.y + PANEL, z),
            vec3(front - 0.02, max.y - PANEL, z + 0.008),
            liner,
        );
    }
    let mut assembly = Assembly::new(mb.finish());

    let mut mb = MeshBuilder::new();
    let door = mb.material("door", &procedural::checker([0.95, 0.72, 0.45], 33));
    let inner = mb.material("door_liner", &procedural::checker([0.96, 0.88, 0.78], 34));
    let metal = mb.material("handle", &procedural::metal([0.78, 0.78, 0.8], 35));
    let thick = 0.025;
    mb.cuboid_faces(
        vec3(front, min.y, min.z + 0.002),
        vec3(front + thick, max.y, max.z - 0.002),
        [inner, door, door, door, door, door],
    );
    handle(
        &mut mb,
        metal,
        front + thick,
        min.y + 0.025,
        0.09,
        0.16,
        true,
    );
    assembly.attach(
        "door",
        UrdfJointType::Revolute,
        mb.finish(),
        vec3(front, max.y, 0.0),
        Vec3::Z,
        (0.0, 1.6),
    );
    assembly.finish("fridge")
}

/// Storage cabinet: a door on the -y half hinged on its outer vertical edge
/// (axis -z, so a positive angle swings it out), and two drawers stacked on
/// the +y half. Door and drawers are split by a central divider, so their
/// ranges never meet.
fn storage3() -> ArticulatedObject {
    let front = 0.03;
    let min = vec3(front - 0.24, -0.19, -0.16);
    let max = vec3(front, 0.19, 0.16);
    let t = PANEL;
    let mut mb = MeshBuilder::new();
    let wood = mb.material("carcass", &procedural::wood([0.78, 0.60, 0.42], 41));
    carcass(&mut mb, wood, min, max);
    let (x_in, h) = (min.x + t, 0.5 * t);
    // Vertical divider, the drawers' horizontal divider and the door side's shelf.
    mb.cuboid(vec3(x_in, -h, min.z + t), vec3(front, h, max.z - t), wood);
    mb.cuboid(vec3(x_in, h, -h), vec3(front, max.y - t, h), wood);
    mb.cuboid(
        vec3(x_in, min.y + t, -0.004),
        vec3(front - 0.02, -h, 0.004),
        wood,
    );
    let mut assembly = Assembly::new(mb.finish());

    let reveal = 0.0015;
    let mut mb = MeshBuilder::new();
    let door = mb.material("door", &procedural::checker([0.40, 0.55, 0.88], 42));
    let inner = mb.material(
        "door_inside",
        &procedural::checker(lighter([0.40, 0.55, 0.88]), 43),
    );
    let metal = mb.material("handle", &procedural::metal([0.78, 0.78, 0.8], 44));
    mb.cuboid_faces(
        vec3(front, min.y, min.z + reveal),
        vec3(front + 0.015, -reveal, max.z - reveal),
        [inner, door, door, door, door, door],
    );
    handle(&mut mb, metal, front + 0.015, -0.022, 0.0, 0.11, true);
    assembly.attach(
        "door",
        UrdfJointType::Revolute,
        mb.finish(),
        vec3(front, min.y, 0.0),
        Vec3::NEG_Z,
        (0.0, 1.6),
    );

    for (name, colour, seed, z0, z1) in [
        ("drawer_top", [0.90, 0.42, 0.36], 45, 0.0, max.z),
        ("drawer_bottom", [0.46, 0.76, 0.38], 46, min.z, 0.0),
    ] {
        // Each drawer's opening is bounded by the carcass on one side and
        // by the horizontal divider on the other.
        let part = drawer_part(&DrawerSpec {
            colour,
            seed,
            front: (
                vec3(front, reveal, z0 + reveal),
                vec3(front + t, max.y - reveal, z1 - reveal),
            ),
            opening: (
                vec3(x_in, h, z0 + if z0 < 0.0 { t } else { h }),
                vec3(front, max.y - t, z1 - if z1 > 0.0 { t } else { h }),
            ),
            depth: 0.19,
            height: 0.09,
        });
        let centre = vec3(front, 0.5 * max.y, 0.5 * (z0 + z1));
        assembly.attach(
            name,
            UrdfJointType::Prismatic,
            part,
            centre,
            Vec3::X,
            (0.0, 0.16),
        );
    }
    assembly.finish("storage-3")
}

/// Open box with a lid hinged along the back top edge (axis -y), like the
/// laptop but with a cavity and a knob.
fn box_lid() -> ArticulatedObject {
    let min = vec3(-0.09, -0.15, -0.15);
    let max = vec3(0.13, 0.15, 0.0);
    let t = PANEL;
    let mut mb = MeshBuilder::new();
    let body = mb.material("box", &procedural::wood([0.72, 0.62, 0.48], 51));
    mb.cuboid(min, vec3(max.x, max.y, min.z + t), body);
    for (y0, y1) in [(min.y, min.y + t), (max.y - t, max.y)] {
        mb.cuboid(vec3(min.x, y0, min.z + t), vec3(max.x, y1, max.z), body);
    }
    for (x0, x1) in [(min.x, min.x + t), (max.x - t, max.x)] {
        mb.cuboid(
            vec3(x0, min.y + t, min.z + t),
            vec3(x1, max.y - t, max.z),
            body,
        );
    }
    let mut assembly = Assembly::new(mb.finish());

    // 1 mm above the rim, so closed lid and rim never share a plane.
    let z0 = max.z + 0.001;
    let mut mb = MeshBuilder::new();
    let lid = mb.material("lid", &procedural::checker([0.55, 0.45, 0.85], 52));
    let knob = mb.material("knob", &procedural::metal([0.85, 0.78, 0.5], 53));
    mb.cuboid(vec3(min.x, min.y, z0), vec3(max.x, max.y, z0 + 0.02), lid);
    mb.cuboid(
        vec3(max.x, -0.03, z0 + 0.004),
        vec3(max.x + 0.012, 0.03, z0 + 0.016),
        knob,
    );
    assembly.attach(
        "lid",
        UrdfJointType::Revolute,
        mb.finish(),
        vec3(min.x, 0.0, z0),
        Vec3::NEG_Y,
        (0.0, 2.0),
    );
    assembly.finish("box-lid")
}

/// Fridge whose door opens flat against its side: a narrow body and a
/// full-height door hinged on its +y back edge (axis +z), from closed to
/// 172 degrees, so that the joint moves far from every reference
/// configuration (the official bounded joint values reach 90 degrees).
fn fridge_wide() -> ArticulatedObject {
    // The body sits towards -y so that the door, swung round to +y, keeps
    // the swept volume centred.
    let front = 0.03;
    let min = vec3(front - 0.20, -0.17, -0.22);
    let max = vec3(front, 0.03, 0.22);
    let mut mb = MeshBuilder::new();
    let shell = mb.material("body", &procedural::checker([0.55, 0.85, 0.70], 71));
    let liner = mb.material("liner", &procedural::checker([0.93, 0.90, 0.84], 72));
    carcass(&mut mb, shell, min, max);
    for z in [-0.07, 0.06] {
        mb.cuboid(
            vec3(min.x + PANEL, min.y + PANEL, z),
            vec3(front - 0.02, max.y - PANEL, z + 0.008),
            liner,
        );
    }
    let mut assembly = Assembly::new(mb.finish());

    let mut mb = MeshBuilder::new();
    let door = mb.material("door", &procedural::checker([0.86, 0.40, 0.52], 73));
    let inner = mb.material("door_liner", &procedural::checker([0.95, 0.84, 0.86], 74));
    let metal = mb.material("handle", &procedural::metal([0.78, 0.78, 0.8], 75));
    let thick = 0.022;
    mb.cuboid_faces(
        vec3(front, min.y, min.z + 0.002),
        vec3(front + thick, max.y, max.z - 0.002),
        [inner, door, door, door, door, door],
    );
    handle(
        &mut mb,
        metal,
        front + thick,
        min.y + 0.025,
        0.08,
        0.16,
        true,
    );
    assembly.attach(
        "door",
        UrdfJointType::Revolute,
        mb.finish(),
        vec3(front, max.y, 0.0),
        Vec3::Z,
        (0.0, 3.0),
    );
    assembly.finish("fridge-wide")
}

/// A drawer per cell of a column: its front covers the cell's share of the
/// carcass front, and its box slides in the opening between the shelves.
struct Column {
    /// Front panel extent along y.
    front_y: (f32, f32),
    /// Opening extent along y (inside the walls).
    open_y: (f32, f32),
}

/// Adds one drawer per row of `column`, rows split by shelves at `shelves`
/// (z of their centres) inside `min..max`; `colours` gives each drawer's
/// hue and texture seed, top row first.
#[allow(clippy::too_many_arguments)]
fn drawer_column(
    assembly: &mut Assembly,
    base: &mut MeshBuilder,
    wood: u32,
    column: &Column,
    shelves: &[f32],
    min: Vec3,
    max: Vec3,
    names: &[&str],
    colours: &[([f32; 3], u32)],
) {
    let (t, h, reveal) = (PANEL, 0.5 * PANEL, 0.0015);
    let front = max.x;
    let x_in = min.x + t;
    for &z in shelves {
        base.cuboid(
            vec3(x_in, column.open_y.0, z - h),
            vec3(front, column.open_y.1, z + h),
            wood,
        );
    }
    // Cell bounds along z, top first: carcass or shelf centres.
    let mut bounds = vec![max.z];
    bounds.extend(shelves.iter().rev());
    bounds.push(min.z);
    for (row, (name, &(colour, seed))) in names.iter().zip(colours).enumerate() {
        let (z1, z0) = (bounds[row], bounds[row + 1]);
        let inner_z0 = if row + 1 == bounds.len() - 1 {
            z0 + t
        } else {
            z0 + h
        };
        let inner_z1 = if row == 0 { z1 - t } else { z1 - h };
        let part = drawer_part(&DrawerSpec {
            colour,
            seed,
            front: (
                vec3(front, column.front_y.0 + reveal, z0 + reveal),
                vec3(front + t, column.front_y.1 - reveal, z1 - reveal),
            ),
            opening: (
                vec3(x_in, column.open_y.0, inner_z0),
                vec3(front, column.open_y.1, inner_z1),
            ),
            depth: 0.2,
            height: 0.6 * (inner_z1 - inner_z0),
        });
        let centre = vec3(
            front,
            0.5 * (column.front_y.0 + column.front_y.1),
            0.5 * (z0 + z1),
        );
        assembly.attach(
            name,
            UrdfJointType::Prismatic,
            part,
            centre,
            Vec3::X,
            (0.0, 0.12),
        );
    }
}

/// Dresser with six drawers (six prismatic joints) in two columns of three,
/// split by a vertical divider and a shelf between rows.
fn dresser6() -> ArticulatedObject {
    let front = 0.06;
    let min = vec3(front - 0.25, -0.2, -0.18);
    let max = vec3(front, 0.2, 0.18);
    let (t, h) = (PANEL, 0.5 * PANEL);
    let mut mb = MeshBuilder::new();
    let wood = mb.material("carcass", &procedural::wood([0.66, 0.50, 0.36], 61));
    carcass(&mut mb, wood, min, max);
    mb.cuboid(
        vec3(min.x + t, -h, min.z + t),
        vec3(front, h, max.z - t),
        wood,
    );
    let shelves = [-0.06, 0.06];
    let mut assembly = Assembly::new(Mesh::default());
    let left = Column {
        front_y: (min.y, 0.0),
        open_y: (min.y + t, -h),
    };
    let right = Column {
        front_y: (0.0, max.y),
        open_y: (h, max.y - t),
    };
    drawer_column(
        &mut assembly,
        &mut mb,
        wood,
        &left,
        &shelves,
        min,
        max,
        &[
            "drawer_left_top",
            "drawer_left_middle",
            "drawer_left_bottom",
        ],
        &[
            ([0.90, 0.42, 0.36], 62),
            ([0.46, 0.76, 0.38], 63),
            ([0.36, 0.52, 0.90], 64),
        ],
    );
    drawer_column(
        &mut assembly,
        &mut mb,
        wood,
        &right,
        &shelves,
        min,
        max,
        &[
            "drawer_right_top",
            "drawer_right_middle",
            "drawer_right_bottom",
        ],
        &[
            ([0.92, 0.78, 0.30], 65),
            ([0.70, 0.40, 0.80], 66),
            ([0.30, 0.78, 0.80], 67),
        ],
    );
    assembly.links[0].mesh = mb.finish();
    assembly.finish("dresser-6")
}

/// Cabinet with five joints: a door on each side, each hinged on its outer
/// edge (revolute), and three drawers stacked in the middle column
/// (prismatic).
fn cabinet5() -> ArticulatedObject {
    let front = 0.05;
    let min = vec3(front - 0.24, -0.22, -0.16);
    let max = vec3(front, 0.22, 0.16);
    let (t, h, reveal) = (PANEL, 0.5 * PANEL, 0.0015);
    let split = 0.075;
    let mut mb = MeshBuilder::new();
    let wood = mb.material("carcass", &procedural::wood([0.74, 0.64, 0.50], 81));
    carcass(&mut mb, wood, min, max);
    for y in [-split, split] {
        mb.cuboid(
            vec3(min.x + t, y - h, min.z + t),
            vec3(front, y + h, max.z - t),
            wood,
        );
    }
    // A shelf behind each door.
    for (y0, y1) in [(min.y + t, -split - h), (split + h, max.y - t)] {
        mb.cuboid(
            vec3(min.x + t, y0, -0.004),
            vec3(front - 0.02, y1, 0.004),
            wood,
        );
    }
    let mut assembly = Assembly::new(Mesh::default());
    for (name, colour, seed, y0, y1, hinge_y, axis) in [
        (
            "door_left",
            [0.40, 0.55, 0.88],
            82,
            min.y,
            -split - reveal,
            min.y,
            Vec3::NEG_Z,
        ),
        (
            "door_right",
            [0.88, 0.52, 0.40],
            84,
            split + reveal,
            max.y,
            max.y,
            Vec3::Z,
        ),
    ] {
        let mut dm = MeshBuilder::new();
        let door = dm.material("door", &procedural::checker(colour, seed));
        let inner = dm.material(
            "door_inside",
            &procedural::checker(lighter(colour), seed + 1),
        );
        let metal = dm.material("handle", &procedural::metal([0.78, 0.78, 0.8], seed + 2));
        dm.cuboid_faces(
            vec3(front, y0, min.z + reveal),
            vec3(front + 0.015, y1, max.z - reveal),
            [inner, door, door, door, door, door],
        );
        // The handle sits by the free edge.
        let free = if hinge_y < 0.0 { y1 - 0.02 } else { y0 + 0.02 };
        handle(&mut dm, metal, front + 0.015, free, 0.0, 0.11, true);
        assembly.attach(
            name,
            UrdfJointType::Revolute,
            dm.finish(),
            vec3(front, hinge_y, 0.0),
            axis,
            (0.0, 1.6),
        );
    }
    let middle = Column {
        front_y: (-split, split),
        open_y: (-split + h, split - h),
    };
    drawer_column(
        &mut assembly,
        &mut mb,
        wood,
        &middle,
        &[-0.055, 0.055],
        min,
        max,
        &["drawer_top", "drawer_middle", "drawer_bottom"],
        &[
            ([0.46, 0.76, 0.38], 86),
            ([0.92, 0.78, 0.30], 87),
            ([0.70, 0.40, 0.80], 88),
        ],
    );
    assembly.links[0].mesh = mb.finish();
    assembly.finish("cabinet-5")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Triangle;
    use crate::procedural::{METRES_PER_UV, cuboid};
    use glam::DVec3;
    use std::sync::Arc;

    fn all() -> Vec<ArticulatedObject> {
        BUILTIN_NAMES
            .iter()
            .map(|n| builtin(n).unwrap_or_else(|| panic!("{n} does not build")))
            .collect()
    }

    /// Joint configurations to check: a 5-value grid per joint (limits,
    /// quarters, middle), plus 90 degrees where a revolute range holds it,
    /// since that is where a hinged part reaches farthest.
    fn configurations(o: &ArticulatedObject) -> Vec<Vec<f64>> {
        let mut out = vec![Vec::new()];
        for (k, (lo, hi)) in o.joint_limits().into_iter().enumerate() {
            let mut values: Vec<f64> = (0..5).map(|i| lo + (hi - lo) * i as f64 / 4.0).collect();
            let right = std::f64::consts::FRAC_PI_2;
            if o.joints[o.movable_joints()[k]].kind.is_rotational() && lo < right && right < hi {
                values.push(right);
            }
            out = out
                .into_iter()
                .flat_map(|q| {
                    values.iter().map(move |&v| {
                        let mut q = q.clone();
                        q.push(v);
                        q
                    })
                })
                .collect();
        }
        out
    }

    /// Boxes of a link mesh in its link frame: the builder emits 12
    /// triangles per box.
    fn boxes(mesh: &Mesh) -> Vec<(Vec3, Vec3)> {
        assert_eq!(mesh.triangles.len() % 12, 0);
        mesh.triangles
            .chunks(12)
            .map(|c| {
                let ps = c.iter().flat_map(|t| t.p);
                ps.fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
                    (lo.min(p), hi.max(p))
                })
            })
            .collect()
    }

    #[test]
    fn every_name_builds_and_is_described() {
        for (name, o) in BUILTIN_NAMES.iter().zip(all()) {
            assert_eq!(o.name, *name);
            assert_eq!(o.links[o.root].name, "base");
            assert!(describe(name).is_some_and(|d| !d.is_empty()));
        }
        assert!(builtin("toaster").is_none());
        assert!(describe("toaster").is_none());
        for required in ["laptop", "drawer", "fridge", "storage-3"] {
            assert!(BUILTIN_NAMES.contains(&required));
        }
    }

    #[test]
    fn builtin_joint_types() {
        let kinds = |name: &str| -> Vec<UrdfJointType> {
            let o = builtin(name).unwrap();
            o.movable_joints()
                .iter()
                .map(|&j| o.joints[j].kind)
                .collect()
        };
        use UrdfJointType::{Prismatic, Revolute};
        assert_eq!(kinds("laptop"), [Revolute]);
        assert_eq!(kinds("drawer"), [Prismatic]);
        assert_eq!(kinds("fridge"), [Revolute]);
        assert_eq!(kinds("storage-3"), [Revolute, Prismatic, Prismatic]);
        assert_eq!(kinds("box-lid"), [Revolute]);
        assert_eq!(kinds("fridge-wide"), [Revolute]);
        assert_eq!(
            kinds("cabinet-5"),
            [Revolute, Revolute, Prismatic, Prismatic, Prismatic]
        );
        assert_eq!(kinds("dresser-6"), [Prismatic; 6]);
        for o in all() {
            for j in &o.joints {
                let (lo, hi) = j.limits.expect("every built-in joint has limits");
                assert!(
                    lo == 0.0 && hi > 0.0,
                    "{}: closed at 0, opening positive",
                    j.name
                );
                assert!((j.axis.length() - 1.0).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn builtin_fits_the_rig_over_the_joint_range() {
        for o in all() {
            let mut max_side = 0.0f32;
            let (mut swept_lo, mut swept_hi) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
            for q in configurations(&o) {
                let (lo, hi) = o.bounds(&q).unwrap();
                (swept_lo, swept_hi) = (swept_lo.min(lo), swept_hi.max(hi));
                assert!(
                    lo.cmpge(Vec3::splat(-0.26)).all() && hi.cmple(Vec3::splat(0.26)).all(),
                    "{} at {q:?}: bounds {lo} .. {hi}",
                    o.name
                );
                max_side = max_side.max((hi - lo).max_element());
            }
            assert!(max_side >= 0.2, "{} is too small: {max_side}", o.name);
            // The volume swept over the range is roughly centred.
            let centre = 0.5 * (swept_lo + swept_hi);
            assert!(
                centre.abs().max_element() < 0.1,
                "{}: centre {centre}",
                o.name
            );
        }
    }

    #[test]
    fn builtin_triangles_are_sound_and_textured() {
        for o in all() {
            for link in &o.links {
                assert!(!link.mesh.triangles.is_empty(), "{}: empty link", link.name);
                for t in &link.mesh.triangles {
                    assert!(t.p.iter().all(|p| p.is_finite()));
                    assert!(t.area() > 1e-8, "{}: degenerate triangle", link.name);
                    let m = &link.mesh.materials[t.material as usize];
                    assert!(m.texture.is_some(), "{}: untextured {}", link.name, m.name);
                }
            }
            let q = vec![0.0; o.dof()];
            for (p, part) in o.posed_parts(&q).iter().enumerate() {
                assert!(!part.triangles.is_empty(), "{} part {p} is empty", o.name);
                assert!(part.materials.iter().all(|m| m.texture.is_some()));
            }
        }
    }

    #[test]
    fn builtin_uvs_have_uniform_density() {
        for o in all() {
            for t in o.links.iter().flat_map(|l| &l.mesh.triangles) {
                for (a, b) in [(0, 1), (1, 2), (2, 0)] {
                    let world = (t.p[a] - t.p[b]).length();
                    let uv = (t.uv[a] - t.uv[b]).length() * METRES_PER_UV;
                    assert!((world - uv).abs() < 1e-5, "{world} m vs {uv} m in UV");
                }
            }
        }
    }

    #[test]
    fn builtin_box_faces_point_outward() {
        let check = |tris: &[Triangle]| {
            let n = tris.len() as f32 * 3.0;
            let centre = tris.iter().flat_map(|t| t.p).sum::<Vec3>() / n;
            for t in tris {
                let face_centre = (t.p[0] + t.p[1] + t.p[2]) / 3.0;
                assert!(t.normal().dot(face_centre - centre) > 0.0);
            }
        };
        let tris = cuboid(vec3(-0.1, 0.2, 0.3), vec3(0.05, 0.25, 0.7), [0; 6]);
        check(&tris);
        // The normals cover all six directions.
        let normals: Vec<Vec3> = tris.iter().map(Triangle::normal).collect();
        for axis in [Vec3::X, Vec3::Y, Vec3::Z] {
            for s in [-1.0, 1.0] {
                assert_eq!(
                    normals.iter().filter(|n| n.dot(axis * s) > 0.999).count(),
                    2
                );
            }
        }
        for o in all() {
            for link in &o.links {
                link.mesh.triangles.chunks(12).for_each(check);
            }
        }
    }

    #[test]
    fn builtin_revolute_axes_stay_fixed() {
        for o in all() {
            let zero = vec![0.0; o.dof()];
            let base = o.world_joints(&zero);
            for (k, &ji) in o.movable_joints().iter().enumerate() {
                let j = &o.joints[ji];
                if !j.kind.is_rotational() {
                    continue;
                }
                let child = j.child;
                let closed = o.link_poses(&zero)[child];
                let (_, hi) = j.limits.unwrap();
                let mut q = zero.clone();
                for v in [0.3 * hi, hi] {
                    q[k] = v;
                    let wj = o.world_joints(&q);
                    assert!(wj[k].point.abs_diff_eq(base[k].point, 1e-12));
                    let pose = o.link_poses(&q)[child];
                    for s in [-0.2, 0.0, 0.3] {
                        let p = wj[k].point + wj[k].axis * s;
                        let local = closed.inverse().transform_point(p);
                        let moved = pose.transform_point(local);
                        assert!(moved.abs_diff_eq(p, 1e-9), "{}: axis point moved", o.name);
                    }
                    // And the part did move.
                    let far = closed
                        .inverse()
                        .transform_point(wj[k].point + DVec3::X * 0.1);
                    assert!(
                        pose.transform_point(far)
                            .distance(closed.transform_point(far))
                            > 1e-3
                    );
                }
            }
        }
    }

    #[test]
    fn builtin_drawers_slide_by_the_joint_value() {
        for o in all() {
            let zero = vec![0.0; o.dof()];
            let closed = o.posed_parts(&zero);
            for (k, &ji) in o.movable_joints().iter().enumerate() {
                let j = &o.joints[ji];
                if j.kind != UrdfJointType::Prismatic {
                    continue;
                }
                let axis = o.world_joints(&zero)[k].axis;
                let mut q = zero.clone();
                q[k] = 0.1;
                let open = o.posed_parts(&q);
                for (p, (a, b)) in closed.iter().zip(&open).enumerate() {
                    let expected = if p == k + 1 { axis * 0.1 } else { DVec3::ZERO };
                    for (ta, tb) in a.triangles.iter().zip(&b.triangles) {
                        for (pa, pb) in ta.p.iter().zip(tb.p) {
                            let d = (pb - *pa).as_dvec3();
                            assert!(
                                d.abs_diff_eq(expected, 1e-6),
                                "{} part {p}: moved {d}",
                                o.name
                            );
                        }
                    }
                }
            }
        }
    }

    /// No corner of any box of one part lies inside a box of another part,
    /// anywhere on the configuration grid: doors swing out, drawers slide
    /// out, and nothing passes through the body.
    #[test]
    fn builtin_parts_do_not_collide() {
        for o in all() {
            let link_boxes: Vec<Vec<(Vec3, Vec3)>> =
                o.links.iter().map(|l| boxes(&l.mesh)).collect();
            for q in configurations(&o) {
                let poses = o.link_poses(&q);
                for a in 0..o.links.len() {
                    for b in 0..o.links.len() {
                        if a == b {
                            continue;
                        }
                        let to_b = poses[b].inverse() * poses[a];
                        for &(lo, hi) in &link_boxes[a] {
                            for i in 0..8 {
                                let c = vec3(
                                    if i & 1 == 0 { lo.x } else { hi.x },
                                    if i & 2 == 0 { lo.y } else { hi.y },
                                    if i & 4 == 0 { lo.z } else { hi.z },
                                );
                                let p = to_b.transform_point(c.as_dvec3()).as_vec3();
                                for &(blo, bhi) in &link_boxes[b] {
                                    let inside =
                                        p.cmpgt(blo + 1e-4).all() && p.cmplt(bhi - 1e-4).all();
                                    assert!(
                                        !inside,
                                        "{} at {q:?}: {} passes through {}",
                                        o.name, o.links[a].name, o.links[b].name
                                    );
                                }
                            }
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn builtin_parts_have_distinct_textures() {
        for o in all() {
            let firsts: Vec<_> = o
                .links
                .iter()
                .map(|l| l.mesh.materials[0].texture.clone().unwrap())
                .collect();
            for i in 0..firsts.len() {
                for j in i + 1..firsts.len() {
                    assert!(!Arc::ptr_eq(&firsts[i], &firsts[j]));
                    assert_ne!(firsts[i].texels[0], firsts[j].texels[0], "{}", o.name);
                }
            }
        }
    }
}
