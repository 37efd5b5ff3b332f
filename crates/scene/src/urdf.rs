//! URDF loading (the subset PartNet-Mobility uses) into an
//! [`ArticulatedObject`].
//!
//! Read: links with their `<visual>` elements (`<origin>`, and `<mesh>` OBJ
//! geometry with `scale`, or `<box>`), and `fixed`, `revolute`, `prismatic`
//! and `continuous` joints with `<origin>`, `<axis>`, `<parent>`,
//! `<child>` and `<limit>`. Collision and inertial elements are ignored.

use crate::SceneError;
use crate::mesh::{Material, Mesh, Triangle};
use crate::obj::{DEFAULT_DIFFUSE, TextureCache, load_obj_cached};
use crate::object::{ArticulatedObject, Joint, Link, UrdfJointType};
use glam::{DVec3, Vec2, Vec3};
use roxmltree::Node;
use screwsplat_math::Rigid;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Loads a URDF file and the OBJ meshes it names (relative to its folder).
///
/// The object is named after the URDF's folder (PartNet-Mobility folders are
/// named like `laptop-10040`, while robot names are opaque hashes), or after
/// the robot when the folder has no name.
pub fn load_urdf(path: &Path) -> Result<ArticulatedObject, SceneError> {
    let err = |message: String| SceneError::Parse {
        path: path.to_path_buf(),
        message,
    };
    let bytes = std::fs::read(path).map_err(|source| SceneError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let text = String::from_utf8(bytes).map_err(|e| err(format!("not UTF-8 text: {e}")))?;
    let doc = roxmltree::Document::parse(&text).map_err(|e| err(format!("malformed XML: {e}")))?;
    let robot = doc.root_element();
    if !robot.has_tag_name("robot") {
        return Err(err(format!(
            "the root element is <{}>, expected <robot>",
            robot.tag_name().name()
        )));
    }
    let dir = path.parent().unwrap_or(Path::new(""));
    let mut textures = TextureCache::new();

    let mut links = Vec::new();
    let mut index: HashMap<&str, usize> = HashMap::new();
    for node in elements(robot, "link") {
        let name = node
            .attribute("name")
            .ok_or_else(|| err("a <link> has no name".into()))?;
        if index.insert(name, links.len()).is_some() {
            return Err(err(format!("link '{name}' is defined twice")));
        }
        let mut mesh = Mesh::default();
        for visual in elements(node, "visual") {
            let part = load_visual(visual, dir, &mut textures)
                .map_err(|e| err(format!("link '{name}': {e}")))?;
            mesh.append(&part);
        }
        links.push(Link {
            name: name.to_string(),
            mesh,
        });
    }

    // Joints may come before the links they join, hence a second pass.
    let mut joints: Vec<Joint> = Vec::new();
    for node in elements(robot, "joint") {
        let joint = parse_joint(node, &index).map_err(err)?;
        if joints.iter().any(|j| j.name == joint.name) {
            return Err(err(format!("joint '{}' is defined twice", joint.name)));
        }
        joints.push(joint);
    }

    let name = folder_name(dir)
        .or_else(|| robot.attribute("name").map(str::to_string))
        .unwrap_or_else(|| "robot".to_string());
    ArticulatedObject::new(name, links, joints).map_err(|e| err(e.to_string()))
}

/// Child elements of `node` with tag `tag`.
fn elements<'a, 'input>(
    node: Node<'a, 'input>,
    tag: &'static str,
) -> impl Iterator<Item = Node<'a, 'input>> {
    node.children().filter(move |n| n.has_tag_name(tag))
}

/// The first child element of `node` with tag `tag`.
fn element<'a, 'input>(node: Node<'a, 'input>, tag: &'static str) -> Option<Node<'a, 'input>> {
    elements(node, tag).next()
}

/// The name of `dir` itself (resolving `.` and an empty path).
fn folder_name(dir: &Path) -> Option<String> {
    let dir = if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    };
    let dir = std::fs::canonicalize(dir).ok()?;
    Some(dir.file_name()?.to_string_lossy().into_owned())
}

/// Whitespace-separated finite numbers of attribute `attr`, exactly `N` of
/// them; `None` when the attribute is absent.
fn numbers<const N: usize>(node: Node, attr: &str) -> Result<Option<[f64; N]>, String> {
    let Some(text) = node.attribute(attr) else {
        return Ok(None);
    };
    let bad = || {
        format!(
            "<{} {attr}=\"{text}\"> is not {N} numbers",
            node.tag_name().name()
        )
    };
    let mut out = [0.0; N];
    let mut tokens = text.split_whitespace();
    for slot in &mut out {
        *slot = tokens
            .next()
            .and_then(|t| t.parse::<f64>().ok())
            .filter(|x| x.is_finite())
            .ok_or_else(bad)?;
    }
    if tokens.next().is_some() {
        return Err(bad());
    }
    Ok(Some(out))
}

/// A 3-vector attribute, `default` when absent.
fn vec3(node: Node, attr: &str, default: DVec3) -> Result<DVec3, String> {
    Ok(numbers::<3>(node, attr)?.map_or(default, DVec3::from))
}

/// The `<origin xyz rpy>` child of `node`; identity when absent.
fn origin(node: Node) -> Result<Rigid, String> {
    match element(node, "origin") {
        None => Ok(Rigid::IDENTITY),
        Some(o) => Ok(Rigid::from_xyz_rpy(
            vec3(o, "xyz", DVec3::ZERO)?,
            vec3(o, "rpy", DVec3::ZERO)?,
        )),
    }
}

/// One `<visual>`: its geometry placed by its origin, in the link frame.
fn load_visual(visual: Node, dir: &Path, textures: &mut TextureCache) -> Result<Mesh, String> {
    let placement = origin(visual)?;
    let geometry = element(visual, "geometry").ok_or("<visual> without <geometry>")?;
    let shape = geometry
        .children()
        .find(Node::is_element)
        .ok_or("<geometry> is empty")?;
    let mut mesh = match shape.tag_name().name() {
        "mesh" => {
            let filename = shape
                .attribute("filename")
                .ok_or("<mesh> without a filename")?;
            let file = resolve_mesh_path(dir, filename);
            let is_obj = file
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("obj"));
            if !is_obj {
                return Err(format!(
                    "mesh {} is not an OBJ file, the only mesh format supported",
                    file.display()
                ));
            }
            if !file.is_file() {
                return Err(format!("mesh file {} not found", file.display()));
            }
            let mut mesh = load_obj_cached(&file, textures).map_err(|e| e.to_string())?;
            if let Some(s) = mesh_scale(shape)? {
                scale_mesh(&mut mesh, s);
            }
            mesh
        }
        "box" => {
            let size = numbers::<3>(shape, "size")?.ok_or("<box> without a size")?;
            let size = DVec3::from(size);
            if size.min_element() <= 0.0 {
                return Err(format!("<box size> must be positive, got {size}"));
            }
            box_mesh(size.as_vec3(), visual_material(visual)?)
        }
        other => return Err(format!("unsupported geometry <{other}>")),
    };
    mesh.map_positions(|p| placement.transform_point(p.as_dvec3()).as_vec3());
    Ok(mesh)
}

/// The file a mesh `filename` names. `package://pkg/rest` is looked up as
/// `pkg/rest`, then as `rest`, relative to the URDF's folder: the package is
/// usually that folder itself.
fn resolve_mesh_path(dir: &Path, filename: &str) -> PathBuf {
    if let Some(rest) = filename.strip_prefix("package://") {
        let direct = dir.join(rest);
        if !direct.is_file()
            && let Some((_, tail)) = rest.split_once('/')
            && dir.join(tail).is_file()
        {
            return dir.join(tail);
        }
        return direct;
    }
    if let Some(rest) = filename.strip_prefix("file://") {
        return PathBuf::from(rest);
    }
    dir.join(filename)
}

/// `<mesh scale>`: three factors, or one for all axes.
fn mesh_scale(shape: Node) -> Result<Option<DVec3>, String> {
    let Some(text) = shape.attribute("scale") else {
        return Ok(None);
    };
    if text.split_whitespace().count() == 1 {
        let s: f64 = text
            .trim()
            .parse()
            .ok()
            .filter(|x: &f64| x.is_finite())
            .ok_or_else(|| format!("<mesh scale=\"{text}\"> is not a number"))?;
        return Ok(Some(DVec3::splat(s)));
    }
    Ok(numbers::<3>(shape, "scale")?.map(DVec3::from))
}

/// Scales positions per axis; a mirroring scale would turn the triangles
/// inside out, so their winding is reversed then.
fn scale_mesh(mesh: &mut Mesh, s: DVec3) {
    let s = s.as_vec3();
    mesh.map_positions(|p| p * s);
    if s.x * s.y * s.z < 0.0 {
        for t in &mut mesh.triangles {
            t.p.swap(1, 2);
            t.uv.swap(1, 2);
        }
    }
}

/// The colour of a `<visual>`'s inline `<material><color rgba>`, or grey.
fn visual_material(visual: Node) -> Result<Material, String> {
    let material = element(visual, "material");
    let name = material
        .and_then(|m| m.attribute("name"))
        .unwrap_or("default");
    let rgba = match material.and_then(|m| element(m, "color")) {
        Some(c) => numbers::<4>(c, "rgba")?,
        None => None,
    };
    let diffuse = rgba.map_or(DEFAULT_DIFFUSE, |c| {
        [c[0], c[1], c[2]].map(|x| x.clamp(0.0, 1.0) as f32)
    });
    Ok(Material::solid(name, diffuse))
}

/// A solid box centred at the origin, faces wound outwards.
fn box_mesh(size: Vec3, material: Material) -> Mesh {
    let h = size * 0.5;
    let mut triangles = Vec::with_capacity(12);
    let uv = [Vec2::ZERO, Vec2::X, Vec2::ONE, Vec2::Y];
    for axis in 0..3 {
        // (u, v, axis) is right-handed, so u x v points out of the + face.
        let mut u = Vec3::ZERO;
        u[(axis + 1) % 3] = h[(axis + 1) % 3];
        let mut v = Vec3::ZERO;
        v[(axis + 2) % 3] = h[(axis + 2) % 3];
        for sign in [1.0f32, -1.0] {
            let mut c = Vec3::ZERO;
            c[axis] = sign * h[axis];
            let mut q = [c - u - v, c + u - v, c + u + v, c - u + v];
            let mut quv = uv;
            if sign < 0.0 {
                q.reverse();
                quv.reverse();
            }
            for (a, b) in [(1, 2), (2, 3)] {
                triangles.push(Triangle {
                    p: [q[0], q[a], q[b]],
                    uv: [quv[0], quv[a], quv[b]],
                    material: 0,
                });
            }
        }
    }
    Mesh {
        triangles,
        materials: vec![material],
    }
}

/// One `<joint>`, with links resolved through `index`.
fn parse_joint(node: Node, index: &HashMap<&str, usize>) -> Result<Joint, String> {
    let name = node.attribute("name").ok_or("a <joint> has no name")?;
    let ty = node
        .attribute("type")
        .ok_or_else(|| format!("joint '{name}' has no type"))?;
    let kind = UrdfJointType::parse(ty).ok_or_else(|| {
        format!(
            "joint '{name}' has unsupported type '{ty}' \
             (expected fixed, revolute, prismatic or continuous)"
        )
    })?;
    let link = |tag: &'static str| -> Result<usize, String> {
        let l = element(node, tag)
            .and_then(|n| n.attribute("link"))
            .ok_or_else(|| format!("joint '{name}' has no <{tag} link=\"...\">"))?;
        index
            .get(l)
            .copied()
            .ok_or_else(|| format!("joint '{name}' names unknown {tag} link '{l}'"))
    };
    let parent = link("parent")?;
    let child = link("child")?;
    let context = |e: String| format!("joint '{name}': {e}");
    let origin = origin(node).map_err(context)?;
    let axis = match element(node, "axis") {
        Some(a) => vec3(a, "xyz", DVec3::X).map_err(context)?,
        None => DVec3::X,
    };
    let limits = match kind {
        UrdfJointType::Revolute | UrdfJointType::Prismatic => {
            let limit = element(node, "limit")
                .ok_or_else(|| format!("{ty} joint '{name}' has no <limit>"))?;
            // URDF defaults missing bounds to zero.
            let bound = |attr: &str| -> Result<f64, String> {
                match limit.attribute(attr) {
                    None => Ok(0.0),
                    Some(s) => s.trim().parse::<f64>().map_err(|_| {
                        format!("joint '{name}': <limit {attr}=\"{s}\"> is not a number")
                    }),
                }
            };
            Some((bound("lower")?, bound("upper")?))
        }
        UrdfJointType::Fixed | UrdfJointType::Continuous => None,
    };
    Ok(Joint {
        name: name.to_string(),
        kind,
        parent,
        child,
        origin,
        axis,
        limits,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;
    use std::fs;
    use std::time::Instant;

    const PARTNET: &str = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/partnet-mobility"
    );

    /// The real object `name` from the shared data beside the repository.
    /// The tests that call this are ignored where `../shared` was absent
    /// at build time; one that runs without it
    /// (`SCREWSPLAT_REQUIRE_SHARED=1`) fails saying what is missing.
    fn partnet(name: &str) -> ArticulatedObject {
        let path = Path::new(PARTNET).join(name).join("mobility.urdf");
        assert!(
            path.is_file(),
            "this test needs {}, which is missing",
            path.display()
        );
        let start = Instant::now();
        let obj = load_urdf(&path).unwrap();
        let elapsed = start.elapsed();
        let triangles: usize = obj.links.iter().map(|l| l.mesh.triangles.len()).sum();
        let textures: std::collections::HashSet<_> = obj
            .links
            .iter()
            .flat_map(|l| &l.mesh.materials)
            .filter_map(|m| m.texture.as_ref().map(std::sync::Arc::as_ptr))
            .collect();
        eprintln!(
            "{name}: {} links, {triangles} triangles, {} distinct textures, loaded in {elapsed:.0?}",
            obj.links.len(),
            textures.len(),
        );
        obj
    }

    fn kinds(obj: &ArticulatedObject) -> Vec<UrdfJointType> {
        obj.movable_joints()
            .into_iter()
            .map(|j| obj.joints[j].kind)
            .collect()
    }

    /// Asserts `a` is `b` or `-b`.
    fn assert_parallel(a: DVec3, b: DVec3) {
        assert!(
            a.abs_diff_eq(b, 1e-9) || a.abs_diff_eq(-b, 1e-9),
            "{a} vs {b}"
        );
    }

    /// Rigid motion of `link` between configurations `q0` and `q1`.
    fn motion(obj: &ArticulatedObject, link: usize, q0: &[f64], q1: &[f64]) -> Rigid {
        obj.link_poses(q1)[link] * obj.link_poses(q0)[link].inverse()
    }

    fn max_vertex_shift(a: &Mesh, b: &Mesh) -> f32 {
        assert_eq!(a.triangles.len(), b.triangles.len());
        a.triangles
            .iter()
            .zip(&b.triangles)
            .flat_map(|(s, t)| (0..3).map(move |i| (s.p[i] - t.p[i]).length()))
            .fold(0.0, f32::max)
    }

    #[test]
    #[cfg_attr(
        shared_missing,
        ignore = "needs the sample data in ../shared beside the repository"
    )]
    fn laptop_revolute_joint_in_world() {
        let obj = partnet("laptop-10040");
        assert_eq!(obj.name, "laptop-10040");
        assert_eq!(kinds(&obj), [UrdfJointType::Revolute]);
        assert_eq!(obj.part_count(), 2);
        let link = |n: &str| obj.links.iter().position(|l| l.name == n).unwrap();
        assert!(obj.links[link("base")].mesh.triangles.is_empty());
        assert!(!obj.links[link("link_0")].mesh.triangles.is_empty());
        assert!(!obj.links[link("link_1")].mesh.triangles.is_empty());
        // Axis [-1 0 0] through the base joint's rpy (pi/2, 0, -pi/2): world y,
        // as in the Blender ground truth of this laptop.
        let wj = obj.world_joints(&[0.0]);
        assert_eq!(wj[0].kind, UrdfJointType::Revolute);
        assert_parallel(wj[0].axis, DVec3::Y);
        assert!(
            wj[0]
                .point
                .abs_diff_eq(DVec3::new(0.105701, 0.0, -0.117405), 1e-5),
            "{}",
            wj[0].point
        );
        assert_eq!(
            obj.joint_limits()[0],
            (-2.3387411976724017, 0.7539822368615502)
        );

        // Points on the axis stay put when the joint turns.
        let m = motion(&obj, link("link_1"), &[0.0], &[-1.2]);
        for t in [-1.0, 0.0, 0.3] {
            let p = wj[0].point + wj[0].axis * t;
            assert!(m.transform_point(p).abs_diff_eq(p, 1e-12));
        }
        let off = wj[0].point + DVec3::X * 0.1;
        assert!(m.transform_point(off).distance(off) > 0.05);

        // Only the lid moves.
        let a = obj.posed_parts(&[0.0]);
        let b = obj.posed_parts(&[-1.2]);
        assert_eq!(max_vertex_shift(&a[0], &b[0]), 0.0);
        assert!(max_vertex_shift(&a[1], &b[1]) > 0.05);
    }

    #[test]
    #[cfg_attr(
        shared_missing,
        ignore = "needs the sample data in ../shared beside the repository"
    )]
    fn laptop_bounds_match_blender_ground_truth() {
        let mut obj = partnet("laptop-10040");
        // Scale 0.25 and the bounding box at the first training configuration
        // (lid closed) of the Blender renders of this object.
        obj.placement.scale = 0.25;
        let (lo, hi) = obj.bounds(&[-2.3387411976724017]).unwrap();
        let want_lo = Vec3::new(-0.184704, -0.160572, -0.043205);
        let want_hi = Vec3::new(0.034841, 0.156567, -0.020936);
        assert!(
            lo.abs_diff_eq(want_lo, 1e-4) && hi.abs_diff_eq(want_hi, 1e-4),
            "{lo} {hi}"
        );
    }

    #[test]
    #[cfg_attr(
        shared_missing,
        ignore = "needs the sample data in ../shared beside the repository"
    )]
    fn drawer_prismatic_joint_translates_its_part() {
        let obj = partnet("drawer-20279");
        assert_eq!(obj.name, "drawer-20279");
        assert_eq!(kinds(&obj), [UrdfJointType::Prismatic]);
        assert_eq!(obj.joints.len(), 2);
        let lim = obj.joint_limits()[0];
        assert!((lim.0 + 0.188).abs() < 1e-9 && (lim.1 - 0.2).abs() < 1e-12);
        // Axis [0 0 1] through rpy (pi/2, 0, -pi/2) is world -x.
        let wj = obj.world_joints(&[0.0]);
        assert_eq!(wj[0].kind, UrdfJointType::Prismatic);
        assert!(wj[0].axis.abs_diff_eq(-DVec3::X, 1e-9), "{}", wj[0].axis);
        let a = obj.posed_parts(&[0.0]);
        let b = obj.posed_parts(&[0.15]);
        assert!(a.iter().all(|m| !m.triangles.is_empty()));
        assert_eq!(max_vertex_shift(&a[0], &b[0]), 0.0);
        let shift = (wj[0].axis * 0.15).as_vec3();
        for (s, t) in a[1].triangles.iter().zip(&b[1].triangles) {
            assert!((s.p[0] + shift).abs_diff_eq(t.p[0], 1e-5));
        }
    }

    #[test]
    #[cfg_attr(
        shared_missing,
        ignore = "needs the sample data in ../shared beside the repository"
    )]
    fn storage_has_a_door_and_a_drawer() {
        let obj = partnet("storage-40147");
        assert_eq!(
            kinds(&obj),
            [UrdfJointType::Revolute, UrdfJointType::Prismatic]
        );
        assert_eq!(obj.part_count(), 3);
        let wj = obj.world_joints(&[0.0, 0.0]);
        // The door turns about the vertical; the drawer slides along -x.
        assert_parallel(wj[0].axis, DVec3::Z);
        assert!(wj[1].axis.abs_diff_eq(-DVec3::X, 1e-9), "{}", wj[1].axis);
        let zero = obj.posed_parts(&[0.0, 0.0]);
        assert!(zero.iter().all(|m| !m.triangles.is_empty()));
        let door = obj.posed_parts(&[FRAC_PI_2, 0.0]);
        assert_eq!(max_vertex_shift(&zero[0], &door[0]), 0.0);
        assert!(max_vertex_shift(&zero[1], &door[1]) > 0.1);
        assert_eq!(max_vertex_shift(&zero[2], &door[2]), 0.0);
        // Textured materials share decoded images.
        let textured: Vec<_> = obj
            .links
            .iter()
            .flat_map(|l| &l.mesh.materials)
            .filter_map(|m| m.texture.as_ref())
            .collect();
        assert!(!textured.is_empty());
        let distinct: std::collections::HashSet<_> =
            textured.iter().map(|t| std::sync::Arc::as_ptr(t)).collect();
        assert!(distinct.len() < textured.len(), "textures are not shared");
    }

    fn write_urdf(dir: &Path, body: &str) -> PathBuf {
        let path = dir.join("robot.urdf");
        fs::write(
            &path,
            format!("<?xml version=\"1.0\"?>\n<robot name=\"r\">{body}</robot>"),
        )
        .unwrap();
        path
    }

    fn load_err(body: &str) -> String {
        let dir = tempfile::tempdir().unwrap();
        let path = write_urdf(dir.path(), body);
        let msg = load_urdf(&path).unwrap_err().to_string();
        assert!(msg.contains("robot.urdf"), "{msg}");
        msg
    }

    const TWO_LINKS: &str = r#"<link name="a"/><link name="b"/>"#;

    #[test]
    fn unknown_joint_type_is_named() {
        let msg = load_err(&format!(
            r#"{TWO_LINKS}<joint name="j" type="floating"><parent link="a"/><child link="b"/></joint>"#
        ));
        assert!(msg.contains("'j'") && msg.contains("floating"), "{msg}");
        let msg = load_err(&format!(
            r#"{TWO_LINKS}<joint name="k" type="revolut"><parent link="a"/><child link="b"/></joint>"#
        ));
        assert!(msg.contains("'k'") && msg.contains("revolut"), "{msg}");
    }

    #[test]
    fn unknown_link_is_named() {
        let msg = load_err(&format!(
            r#"{TWO_LINKS}<joint name="j" type="fixed"><parent link="a"/><child link="c"/></joint>"#
        ));
        assert!(msg.contains("'j'") && msg.contains("'c'"), "{msg}");
    }

    #[test]
    fn missing_mesh_names_file_and_link() {
        let msg = load_err(
            r#"<link name="body"><visual><geometry><mesh filename="parts/none.obj"/></geometry></visual></link>"#,
        );
        assert!(msg.contains("none.obj") && msg.contains("'body'"), "{msg}");
    }

    #[test]
    fn malformed_xml_and_other_mistakes_are_errors() {
        let msg = load_err(r#"<link name="a"><visual></link>"#);
        assert!(msg.contains("malformed XML"), "{msg}");
        let msg = load_err(&format!(
            r#"{TWO_LINKS}<joint name="j" type="revolute"><parent link="a"/><child link="b"/></joint>"#
        ));
        assert!(msg.contains("'j'") && msg.contains("<limit>"), "{msg}");
        let msg = load_err(&format!(
            r#"{TWO_LINKS}<joint name="j" type="fixed"><origin xyz="0 0"/><parent link="a"/><child link="b"/></joint>"#
        ));
        assert!(msg.contains("'j'") && msg.contains("xyz"), "{msg}");
        let msg = load_err(TWO_LINKS);
        assert!(msg.contains("one tree"), "{msg}");
        let msg = load_err(r#"<link name="a"/><link name="a"/>"#);
        assert!(msg.contains("twice"), "{msg}");
        let msg = load_err(
            r#"<link name="a"><visual><geometry><sphere radius="1"/></geometry></visual></link>"#,
        );
        assert!(msg.contains("sphere"), "{msg}");
        let dir = tempfile::tempdir().unwrap();
        let err = load_urdf(&dir.path().join("absent.urdf")).unwrap_err();
        assert!(matches!(err, SceneError::Io { .. }));
    }

    #[test]
    fn visual_origin_scale_and_package_paths() {
        let dir = tempfile::tempdir().unwrap();
        fs::create_dir(dir.path().join("meshes")).unwrap();
        fs::write(
            dir.path().join("meshes/tri.obj"),
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
        )
        .unwrap();
        let path = write_urdf(
            dir.path(),
            r#"
            <link name="base">
              <visual>
                <origin xyz="1 2 3" rpy="0 0 1.5707963267948966"/>
                <geometry><mesh filename="package://pkg/meshes/tri.obj" scale="2 2 2"/></geometry>
              </visual>
              <visual>
                <geometry><box size="1 2 4"/></geometry>
                <material name="red"><color rgba="1 0 0 1"/></material>
              </visual>
              <collision><geometry><mesh filename="gone.obj"/></geometry></collision>
            </link>
            <link name="wheel"/>
            <joint name="spin" type="continuous">
              <parent link="base"/><child link="wheel"/><axis xyz="0 0 2"/>
            </joint>"#,
        );
        let obj = load_urdf(&path).unwrap();
        let mesh = &obj.links[0].mesh;
        assert_eq!(mesh.triangles.len(), 13);
        // (2, 0, 0) after scaling, turned 90 degrees about z, then moved.
        let p = mesh.triangles[0].p[1];
        assert!(p.abs_diff_eq(Vec3::new(1.0, 4.0, 3.0), 1e-6), "{p}");
        assert_eq!(mesh.materials[1].diffuse, [1.0, 0.0, 0.0]);
        // A closed box: 2 * (1*2 + 2*4 + 1*4), every face wound outwards.
        let boxed = &mesh.triangles[1..];
        let area: f32 = boxed.iter().map(Triangle::area).sum();
        assert!((area - 28.0).abs() < 1e-4);
        for t in boxed {
            let centre = (t.p[0] + t.p[1] + t.p[2]) / 3.0;
            assert!(t.normal().dot(centre) > 0.0);
        }
        assert_eq!(obj.joints[0].limits, None);
        assert_eq!(obj.joints[0].axis, DVec3::Z);
        assert_eq!(obj.name, dir.path().file_name().unwrap().to_str().unwrap());
    }
}
