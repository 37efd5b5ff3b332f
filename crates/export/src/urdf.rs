//! A URDF robot description of a fitted model and its recovered joints,
//! for simulators, planners and robot software.
//!
//! # What is written
//! Into a folder: `<name>.urdf`, `meshes/<link>.obj` and
//! `meshes/<link>_collision.obj`.
//!
//! - One link `base_link` for the static base (part 0), and one link
//!   `part_<p>` per recovered joint for the part it moves (`p = screw + 1`),
//!   each the child of a joint `joint_<screw>` whose parent is the base:
//!   the screws of a ScrewSplat model all live in the base's frame, so the
//!   tree is flat.
//! - Joint type from the recovered kind; `axis` the recovered unit axis;
//!   the joint `origin` (`rpy` 0, so link axes stay parallel to the
//!   model's) is the recovered origin: for a revolute joint a point on the
//!   axis, so the child link's frame sits on the hinge line; for a
//!   prismatic joint the recovered reference point (the object centre).
//! - `limit` lower and upper are the smallest and largest recovered joint
//!   value over the training configurations (radians or scene units).
//!   Effort and velocity cannot be seen in images: they are placeholders
//!   ([`UrdfOptions`]), stated in a comment.
//! - Each link's visual geometry is its part's mesh (OBJ), expressed in
//!   the link's frame: the mesh of the model at all joint values 0 (the
//!   URDF's zero configuration) minus the joint origin, simplified to at
//!   most [`UrdfOptions::max_triangles`] triangles by vertex clustering.
//!   Its collision geometry is the convex hull of its meshes
//!   (`meshes/<link>_collision.obj`), and its `inertial` that of the solid
//!   hull at [`UrdfOptions::density`] (masses cannot be seen in images: the
//!   density is a stated assumption). Part meshes of screws without a
//!   recovered joint stay fixed to the base as extra geometry of
//!   `base_link` (with a note). Each visual mesh is textured: every vertex
//!   takes the colour of its part's nearest Gaussians (their
//!   view-independent colour), baked into `meshes/<file>.png` through the
//!   material `meshes/<file>.mtl`; the visual also has a material of its
//!   part's mean colour (weighted by opacity and footprint), for simulators
//!   that read no textures.
//! - An XML comment states the units and size of the object: lengths are
//!   the fit's scene units (those of the dataset's cameras; metres for
//!   datasets made by `synth`), with the bounding box of the meshes.
//!
//! Moving joint `j` of the URDF by `t` moves its link's geometry exactly as
//! the model's screw exponential `exp([S_j] t)` moves the part (a test
//! checks this through a URDF parser). A model without recovered joints
//! gives a single-link URDF, and [`UrdfExport::notes`] says so.

use crate::error::{ExportError, Result, create_dir};
use crate::texture::{PartColours, bake};
use glam::DVec3;
use screwsplat_geometry::{MassProperties, Mesh, convex_hull, mass_properties, simplify};
use screwsplat_math::{CaptureFrame, JointKind};
use screwsplat_model::Model;
use screwsplat_run::{JointReport, MeshOptions, RunError, Selection, mesh_model, write_atomic};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The mesh of one part, in the model's frame with every joint at 0.
#[derive(Debug, Clone, PartialEq)]
pub struct PartMeshInput {
    /// The part (0 = base, `j + 1` = moved by screw `j`).
    pub part: usize,
    /// Its surface.
    pub mesh: Mesh,
}

/// The part meshes [`write_urdf`] needs, made by the evaluation's depth
/// fusion ([`mesh_model`], 48 rig renders per part at `opts`' size) at
/// every joint value 0: the base and each part of a screw rendered in
/// training (confidence above the model's `min_confidence`). Parts with no
/// visible Gaussian are left out.
pub fn part_meshes(model: &Model, opts: &MeshOptions) -> Result<Vec<PartMeshInput>> {
    screwsplat_run::pose::check_model(model)?;
    let zero = vec![0.0; model.screws.len()];
    let mut out = Vec::new();
    for part in 0..model.gaussians.n_parts {
        if part > 0 && model.screws.gamma(part - 1) <= model.min_confidence {
            continue;
        }
        match mesh_model(model, &zero, Selection::Part(part), opts) {
            Ok(m) => out.push(PartMeshInput { part, mesh: m.mesh }),
            Err(RunError::NothingToMesh { .. }) => {}
            Err(e) => return Err(e.into()),
        }
    }
    Ok(out)
}

/// Names and placeholders of the URDF.
#[derive(Debug, Clone, PartialEq)]
pub struct UrdfOptions {
    /// The robot's name (also the file's: `<name>.urdf`).
    pub name: String,
    /// Joint effort limit written (not observable; a placeholder).
    pub effort: f64,
    /// Joint velocity limit written (not observable; a placeholder).
    pub velocity: f64,
    /// Where the fit's dataset was a capture moved into the scene frame
    /// (COLMAP, [`screwsplat_run::RunReport::capture`]): the URDF is
    /// written back in the capture's frame and units.
    pub capture: Option<CaptureFrame>,
    /// Most triangles of each visual mesh ([`DEFAULT_MAX_TRIANGLES`]).
    pub max_triangles: usize,
    /// Mass per cubic unit of the URDF's lengths, for the inertials
    /// ([`DEFAULT_DENSITY`]).
    pub density: f64,
}

/// Default [`UrdfOptions::max_triangles`]: what simulators draw without
/// effort, per link.
pub const DEFAULT_MAX_TRIANGLES: usize = 20_000;

/// Default [`UrdfOptions::density`]: 500 kg per cubic metre (a wooden or
/// plastic shell's solid hull weighs about this much less than the solid
/// material would).
pub const DEFAULT_DENSITY: f64 = 500.0;

impl Default for UrdfOptions {
    /// Name `object`, effort 10, velocity 1, the scene frame, at most
    /// 20,000 triangles a link, density 500.
    fn default() -> Self {
        Self {
            name: "object".into(),
            effort: 10.0,
            velocity: 1.0,
            capture: None,
            max_triangles: DEFAULT_MAX_TRIANGLES,
            density: DEFAULT_DENSITY,
        }
    }
}

/// Joints and link meshes moved from the scene frame into the capture's:
/// the base's meshes point by point, a part's meshes (relative to its
/// joint's origin) turned and scaled, prismatic limits scaled.
fn into_capture(c: &CaptureFrame, checked: &mut [Checked], links: &mut [Link]) {
    for j in checked.iter_mut() {
        j.origin = c.point_from(j.origin);
        j.axis = c.direction_from(j.axis);
        if j.kind == JointKind::Prismatic {
            j.lower = c.length_from(j.lower);
            j.upper = c.length_from(j.upper);
            for v in &mut j.angles {
                *v = c.length_from(*v);
            }
        }
    }
    for link in links.iter_mut() {
        let base = link.name == "base_link";
        for (_, mesh) in &mut link.geometry {
            for v in &mut mesh.vertices {
                let p = DVec3::from_array(v.map(f64::from));
                let q = if base {
                    c.point_from(p)
                } else {
                    c.direction_from(p) / c.scale
                };
                *v = q.as_vec3().to_array();
            }
        }
    }
}

/// What [`write_urdf`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct UrdfExport {
    /// The URDF file.
    pub urdf: PathBuf,
    /// The mesh files, in the order the links list them.
    pub meshes: Vec<PathBuf>,
    /// The visual meshes' textures (`meshes/<file>.png`, each with its
    /// material `meshes/<file>.mtl`), in the same order.
    pub textures: Vec<PathBuf>,
    /// Links written (the base and one per joint).
    pub links: usize,
    /// Joints written.
    pub joints: usize,
    /// Things a reader should know: a single-link URDF, parts without a
    /// recovered joint, links without a mesh.
    pub notes: Vec<String>,
}

/// Largest angle (radians) between a recovered axis and its screw's axis,
/// and largest distance of a revolute origin from the screw's axis
/// (relative to the origin's distance from the model origin, plus one),
/// beyond which the joint is taken to belong to another model: a report
/// stores both in f64, so the two agree far closer than this.
const AGREEMENT: f64 = 1e-6;

/// A joint checked against the model, ready to write.
struct Checked {
    index: usize,
    screw: usize,
    kind: JointKind,
    axis: DVec3,
    origin: DVec3,
    lower: f64,
    upper: f64,
    confidence: f32,
    angles: Vec<f64>,
}

fn check_joints(model: &Model, joints: &[JointReport]) -> Result<Vec<Checked>> {
    let ns = model.screws.len();
    let mut seen = vec![None; ns];
    let mut out = Vec::with_capacity(joints.len());
    for (index, j) in joints.iter().enumerate() {
        let bad = |message: String| ExportError::Joint {
            index,
            screw: j.screw,
            message,
        };
        if j.screw >= ns {
            return Err(bad(format!("the model has only {ns} screws")));
        }
        if let Some(other) = seen[j.screw] {
            return Err(bad(format!("joint {other} already stands for this screw")));
        }
        seen[j.screw] = Some(index);
        let screw = model.screws.screw(j.screw);
        let kind_ok = matches!(
            (j.kind, screw.kind),
            (JointKind::Revolute, JointKind::Revolute)
                | (JointKind::Prismatic, JointKind::Prismatic)
        );
        if !kind_ok {
            return Err(bad(format!(
                "it is {} but the model's screw is {:?}",
                j.kind.as_str(),
                screw.kind
            )));
        }
        let axis = DVec3::from_array(j.axis);
        let origin = DVec3::from_array(j.origin);
        if !axis.is_finite() || axis.length() < 1e-12 {
            return Err(bad(format!("axis {:?} is not a direction", j.axis)));
        }
        if !origin.is_finite() {
            return Err(bad(format!("origin {:?} is not finite", j.origin)));
        }
        let axis = axis.normalize();
        let dot = axis.dot(screw.direction()).clamp(-1.0, 1.0);
        if dot.acos() > AGREEMENT {
            return Err(bad(format!(
                "axis {:?} is {:.3e} rad off the model's screw axis {:?} (a joint of another \
                 model, or an axis with its sign flipped)",
                j.axis,
                dot.acos(),
                screw.direction().to_array()
            )));
        }
        if screw.kind == JointKind::Revolute {
            let off = (origin - screw.point_nearest(origin)).length();
            if off > AGREEMENT * (1.0 + origin.length()) {
                return Err(bad(format!(
                    "origin {:?} is {off:.3e} off the model's screw axis",
                    j.origin
                )));
            }
        }
        if j.angles.is_empty() {
            return Err(bad("no joint values to take the limits from".into()));
        }
        if let Some(v) = j.angles.iter().find(|v| !v.is_finite()) {
            return Err(bad(format!("joint value {v} is not finite")));
        }
        let lower = j.angles.iter().copied().fold(f64::INFINITY, f64::min);
        let upper = j.angles.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        out.push(Checked {
            index,
            screw: j.screw,
            kind: j.kind,
            axis,
            origin,
            lower,
            upper,
            confidence: j.confidence,
            angles: j.angles.clone(),
        });
    }
    Ok(out)
}

/// Escapes text for an XML attribute value.
fn xml_attr(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

/// Three numbers as URDF writes vectors; `{}` on f64 prints the shortest
/// text that reads back exactly.
fn v3(v: DVec3) -> String {
    format!("{} {} {}", v.x, v.y, v.z)
}

/// `mesh` moved by `-offset` (into a link frame at `offset`).
fn shifted(mesh: &Mesh, offset: DVec3) -> Mesh {
    Mesh {
        vertices: mesh
            .vertices
            .iter()
            .map(|v| {
                (DVec3::from_array(v.map(f64::from)) - offset)
                    .as_vec3()
                    .to_array()
            })
            .collect(),
        triangles: mesh.triangles.clone(),
    }
}

/// Writes the URDF of the module documentation for `model` with the
/// recovered `joints` (from `report.json` or
/// [`screwsplat_run::joints`]) into `dir` (created when
/// missing). `meshes` are the part meshes ([`part_meshes`], or any others
/// in the model's frame at joint values 0); links whose part has none are
/// written without geometry and noted.
///
/// Joints must fit the model: an existing screw each, at most one joint per
/// screw, the screw's kind, its axis (same sign) and, for revolute joints,
/// an origin on it. Everything is checked before the first file is written.
pub fn write_urdf(
    dir: &Path,
    model: &Model,
    joints: &[JointReport],
    meshes: &[PartMeshInput],
    opts: &UrdfOptions,
) -> Result<UrdfExport> {
    screwsplat_run::pose::check_model(model)?;
    let name = check_options(opts)?;
    let checked = check_joints(model, joints)?;
    let by_part = meshes_by_part(model, meshes)?;
    let mut notes = Vec::new();
    let mut checked = checked;
    let mut links = plan_links(&by_part, &checked, &mut notes);
    let colours = part_colours(model);
    for link in &mut links {
        let part = match link.name.strip_prefix("part_") {
            Some(p) => p.parse().unwrap_or(0),
            None => 0,
        };
        link.colour = colours.get(part).copied().flatten();
    }
    let mut size = size_note(model, &by_part);
    check_simulator_options(opts)?;
    if let Some(c) = &opts.capture {
        into_capture(c, &mut checked, &mut links);
        size = format!(
            "{size} (scene units; {} capture units each)",
            c.length_from(1.0)
        );
    }
    finish_links(&mut links, opts, &mut notes);
    let xml = urdf_xml(name, &links, &checked, opts, &size);

    // Every file is encoded before the first is written, so that a mesh
    // or texture that fails leaves the folder as it was; the URDF goes last.
    let mut files: Vec<(PathBuf, Vec<u8>)> = Vec::new();
    let mut mesh_files = Vec::new();
    let mut textures = Vec::new();
    let mut part_colours: Vec<Option<PartColours>> =
        (0..model.gaussians.n_parts).map(|_| None).collect();
    for link in &links {
        for (file, mesh) in &link.geometry {
            let path = dir.join(mesh_path(file));
            mesh.validate()?;
            let part = part_of_file(file).min(part_colours.len().saturating_sub(1));
            let source = part_colours[part].get_or_insert_with(|| PartColours::new(model, part));
            let colours: Option<Vec<[f64; 3]>> =
                mesh.vertices
                    .iter()
                    .map(|v| {
                        source.at(link
                            .to_scene(DVec3::from_array(v.map(f64::from)), opts.capture.as_ref()))
                    })
                    .collect();
            match colours {
                Some(colours) => {
                    let baked = bake(&mesh.triangles, &colours)?;
                    let (mtl, png) = (format!("{file}.mtl"), format!("{file}.png"));
                    let obj = mesh.encode_obj_textured(&baked.uvs, &mtl, file)?;
                    files.push((path.clone(), obj.into_bytes()));
                    let texture_path = dir.join("meshes").join(&png);
                    let mut bytes = Vec::new();
                    baked
                        .texture
                        .write_to(
                            &mut std::io::Cursor::new(&mut bytes),
                            image::ImageFormat::Png,
                        )
                        .map_err(|e| ExportError::Options(format!("cannot encode {png}: {e}")))?;
                    files.push((texture_path.clone(), bytes));
                    let material = format!(
                        "# the colours of the part's Gaussians, per vertex, baked\nnewmtl {file}\nKa 0 0 0\nKd 1 1 1\nKs 0 0 0\nmap_Kd {png}\n"
                    );
                    files.push((dir.join("meshes").join(&mtl), material.into_bytes()));
                    textures.push(texture_path);
                }
                None => {
                    notes.push(format!(
                        "{file}: its part has no Gaussians to colour it; no texture"
                    ));
                    files.push((path.clone(), mesh.encode_obj().into_bytes()));
                }
            }
            mesh_files.push(path);
        }
        if let Some((hull, _)) = &link.collision {
            let path = dir.join(mesh_path(&collision_file(&link.name)));
            hull.validate()?;
            files.push((path.clone(), hull.encode_obj().into_bytes()));
            mesh_files.push(path);
        }
    }
    create_dir(&dir.join("meshes"))?;
    for (path, bytes) in &files {
        write_atomic(path, bytes)?;
    }
    let urdf = dir.join(format!("{name}.urdf"));
    write_atomic(&urdf, xml.as_bytes())?;
    Ok(UrdfExport {
        urdf,
        meshes: mesh_files,
        textures,
        links: links.len(),
        joints: checked.len(),
        notes,
    })
}

/// The robot name, after checking it and the limits.
fn check_options(opts: &UrdfOptions) -> Result<&str> {
    let name = opts.name.trim();
    if name.is_empty() || name.contains(['/', '\\']) || name.starts_with('.') {
        return Err(ExportError::Options(format!(
            "robot name {:?} must be a non-empty file name without path separators",
            opts.name
        )));
    }
    for (what, v) in [("effort", opts.effort), ("velocity", opts.velocity)] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(ExportError::Options(format!(
                "{what} limit {v} must be finite and not negative"
            )));
        }
    }
    Ok(name)
}

/// The mesh given for each part, if any, after checking each.
fn meshes_by_part<'a>(model: &Model, meshes: &'a [PartMeshInput]) -> Result<Vec<Option<&'a Mesh>>> {
    let n_parts = model.gaussians.n_parts;
    let mut by_part: Vec<Option<&Mesh>> = vec![None; n_parts];
    for (k, m) in meshes.iter().enumerate() {
        if m.part >= n_parts {
            return Err(ExportError::Options(format!(
                "mesh {k} is for part {}, but the model has {n_parts} parts",
                m.part
            )));
        }
        if by_part[m.part].is_some() {
            return Err(ExportError::Options(format!(
                "two meshes are given for part {}",
                m.part
            )));
        }
        m.mesh
            .validate()
            .map_err(|e| ExportError::Options(format!("mesh {k} (part {}): {e}", m.part)))?;
        by_part[m.part] = Some(&m.mesh);
    }
    Ok(by_part)
}

/// A link and the meshes it carries, in its own frame.
struct Link {
    name: String,
    /// Mesh file stem and mesh.
    geometry: Vec<(String, Mesh)>,
    /// The convex hull of the geometry, and its mass properties.
    collision: Option<(Mesh, MassProperties)>,
    /// The part's colour, as the visual's material.
    colour: Option<[f64; 3]>,
    /// Where the link frame's origin is in the scene frame (the joint's
    /// origin; zero for the base), before any move into a capture's frame.
    scene_offset: DVec3,
}

impl Link {
    /// A point of this link's meshes, as written, in the model's scene
    /// frame at joint values 0.
    fn to_scene(&self, p: DVec3, capture: Option<&CaptureFrame>) -> DVec3 {
        match capture {
            None => p + self.scene_offset,
            Some(c) if self.name == "base_link" => c.point_into(p),
            Some(c) => c.scale * (c.rotation * p) + self.scene_offset,
        }
    }
}

/// The part whose mesh a visual file stem names: `base_link` is part 0,
/// `base_link_part_<p>` and `part_<p>` part `p`.
fn part_of_file(file: &str) -> usize {
    file.rsplit_once("part_")
        .and_then(|(_, p)| p.parse().ok())
        .unwrap_or(0)
}

/// The mean colour of each part's Gaussians (their view-independent
/// colour, weighted by opacity and footprint), `None` for a part without
/// Gaussians.
fn part_colours(model: &Model) -> Vec<Option<[f64; 3]>> {
    let g = &model.gaussians;
    let mut sums = vec![([0.0f64; 3], 0.0f64); g.n_parts];
    for i in 0..g.len() {
        let p = model.dominant_part(i);
        let opacity = 1.0 / (1.0 + (-g.opacity_logits[i] as f64).exp());
        let [a, b, c] = g.log_scales[i].map(f64::from);
        // The footprint of its two largest axes.
        let footprint = (a + b + c - a.min(b).min(c)).exp();
        let w = opacity * footprint;
        if !w.is_finite() {
            continue;
        }
        let dc = &g.sh[i * g.sh_coeffs * 3..i * g.sh_coeffs * 3 + 3];
        for (s, d) in sums[p].0.iter_mut().zip(dc) {
            *s += w * (screwsplat_render::SH_C0 as f64 * *d as f64 + 0.5).clamp(0.0, 1.0);
        }
        sums[p].1 += w;
    }
    sums.into_iter()
        .map(|(s, w)| (w > 0.0).then(|| s.map(|v| v / w)))
        .collect()
}

/// Each link's visual meshes simplified and its collision hull and
/// inertial made, in the frame they are written in.
fn finish_links(links: &mut [Link], opts: &UrdfOptions, notes: &mut Vec<String>) {
    for link in links.iter_mut() {
        // The hull of the full meshes: cluster means lie inside them.
        let points: Vec<[f32; 3]> = link
            .geometry
            .iter()
            .flat_map(|(_, m)| m.vertices.iter().copied())
            .collect();
        for (_, mesh) in &mut link.geometry {
            *mesh = simplify(mesh, opts.max_triangles);
        }
        if points.is_empty() {
            continue;
        }
        match convex_hull(&points).and_then(|h| {
            let p = mass_properties(&h, opts.density)?;
            Ok((h, p))
        }) {
            Ok(c) => link.collision = Some(c),
            Err(e) => notes.push(format!(
                "{}: no collision hull or inertial ({e}); its visual mesh stands in for collision",
                link.name
            )),
        }
    }
}

/// The file stem of a link's collision hull.
fn collision_file(link: &str) -> String {
    format!("{link}_collision")
}

/// Refuses a triangle budget or density no simulator can use.
fn check_simulator_options(opts: &UrdfOptions) -> Result<()> {
    if opts.max_triangles < 4 {
        return Err(ExportError::Options(format!(
            "max_triangles {} leaves no mesh (at least 4)",
            opts.max_triangles
        )));
    }
    if !(opts.density.is_finite() && opts.density > 0.0) {
        return Err(ExportError::Options(format!(
            "density {} is not a positive number",
            opts.density
        )));
    }
    Ok(())
}

/// Where the mesh with file stem `file` goes, relative to the URDF.
fn mesh_path(file: &str) -> String {
    format!("meshes/{file}.obj")
}

/// `base_link` with the base and every part without a recovered joint,
/// then one link per joint, its mesh moved into the joint's frame. What is
/// missing is said in `notes`.
fn plan_links(
    by_part: &[Option<&Mesh>],
    checked: &[Checked],
    notes: &mut Vec<String>,
) -> Vec<Link> {
    if checked.is_empty() {
        notes.push(
            "no recovered joints: the URDF has a single link, base_link, holding the whole object"
                .to_string(),
        );
    }
    let mut base_geometry = Vec::new();
    if let Some(m) = by_part[0] {
        base_geometry.push(("base_link".to_string(), m.clone()));
    }
    let articulated: Vec<usize> = checked.iter().map(|c| c.screw + 1).collect();
    for (p, m) in by_part.iter().enumerate().skip(1) {
        if let (Some(m), false) = (m, articulated.contains(&p)) {
            notes.push(format!(
                "part {p} (screw {}) has no recovered joint: its mesh is fixed to base_link",
                p - 1
            ));
            base_geometry.push((format!("base_link_part_{p}"), (*m).clone()));
        }
    }
    if base_geometry.is_empty() {
        notes.push("base_link has no mesh (none was given for the base)".into());
    }
    let mut links = vec![Link {
        name: "base_link".into(),
        geometry: base_geometry,
        collision: None,
        colour: None,
        scene_offset: DVec3::ZERO,
    }];
    for c in checked {
        let link = format!("part_{}", c.screw + 1);
        let geometry = match by_part[c.screw + 1] {
            Some(m) => vec![(link.clone(), shifted(m, c.origin))],
            None => {
                notes.push(format!(
                    "{link} (joint_{}) has no mesh (none was given for part {})",
                    c.screw,
                    c.screw + 1
                ));
                Vec::new()
            }
        };
        links.push(Link {
            name: link,
            geometry,
            collision: None,
            colour: None,
            scene_offset: c.origin,
        });
    }
    links
}

/// The object's size, from the meshes in the model frame (or the Gaussian
/// centres when there are none), for the URDF's opening comment.
fn size_note(model: &Model, by_part: &[Option<&Mesh>]) -> String {
    let world_points: Vec<[f32; 3]> = by_part
        .iter()
        .flatten()
        .flat_map(|m| m.vertices.iter().copied())
        .collect();
    let pts = if world_points.is_empty() {
        &model.gaussians.means
    } else {
        &world_points
    };
    match screwsplat_geometry::bounds_of(pts) {
        Some((lo, hi)) => {
            let e = hi - lo;
            format!(
                "Object size: bounding box {:.4} x {:.4} x {:.4} (largest side {:.4}) from \
                 ({:.4}, {:.4}, {:.4}) to ({:.4}, {:.4}, {:.4}) in the zero configuration.",
                e.x,
                e.y,
                e.z,
                e.max_element(),
                lo.x,
                lo.y,
                lo.z,
                hi.x,
                hi.y,
                hi.z
            )
        }
        None => "Object size: unknown (no mesh and no Gaussian).".into(),
    }
}

/// The URDF document.
fn urdf_xml(
    name: &str,
    links: &[Link],
    checked: &[Checked],
    opts: &UrdfOptions,
    size_note: &str,
) -> String {
    let mut x = String::new();
    let _ = writeln!(x, "<?xml version=\"1.0\"?>");
    let _ = writeln!(
        x,
        "<!-- Articulated object recovered from images by ScrewSplat: {} joint(s).",
        checked.len()
    );
    if opts.capture.is_some() {
        let _ = writeln!(
            x,
            "     Lengths and frames are those of the capture the dataset was read from \
             (its COLMAP model's), into which the fit's scene frame is mapped back."
        );
    } else {
        let _ = writeln!(
            x,
            "     Lengths are in the scene units of the fit, those of the dataset's cameras \
             (metres for datasets made by screwsplat synth, which scales objects to a 0.4 m \
             largest side unless told otherwise)."
        );
    }
    let _ = writeln!(x, "     {size_note}");
    let _ = writeln!(
        x,
        "     Joint limits are the range of the recovered joint values; effort {} and \
         velocity {} are placeholders (not observable in images). Visual meshes have at \
         most {} triangles; collision shapes are convex hulls, and inertials those of the \
         solid hulls at an assumed density of {} per cubic unit. -->",
        opts.effort, opts.velocity, opts.max_triangles, opts.density
    );
    let _ = writeln!(x, "<robot name=\"{}\">", xml_attr(name));
    for link in links {
        if link.geometry.is_empty() {
            let _ = writeln!(x, "  <link name=\"{}\"/>", link.name);
            continue;
        }
        let _ = writeln!(x, "  <link name=\"{}\">", link.name);
        if let Some((_, p)) = &link.collision {
            let i = p.inertia;
            let _ = writeln!(x, "    <inertial>");
            let _ = writeln!(x, "      <origin xyz=\"{}\" rpy=\"0 0 0\"/>", v3(p.centre));
            let _ = writeln!(x, "      <mass value=\"{}\"/>", p.mass);
            let _ = writeln!(
                x,
                "      <inertia ixx=\"{}\" ixy=\"{}\" ixz=\"{}\" iyy=\"{}\" iyz=\"{}\" izz=\"{}\"/>",
                i.x_axis.x, i.y_axis.x, i.z_axis.x, i.y_axis.y, i.z_axis.y, i.z_axis.z
            );
            let _ = writeln!(x, "    </inertial>");
        }
        let shape = |x: &mut String, tag: &str, file: &str| {
            let _ = writeln!(x, "    <{tag}>");
            let _ = writeln!(x, "      <origin xyz=\"0 0 0\" rpy=\"0 0 0\"/>");
            let _ = writeln!(x, "      <geometry>");
            let _ = writeln!(x, "        <mesh filename=\"{}\"/>", mesh_path(file));
            let _ = writeln!(x, "      </geometry>");
            if let (Some([r, g, b]), "visual") = (link.colour, tag) {
                let _ = writeln!(x, "      <material name=\"{}_colour\">", link.name);
                let _ = writeln!(x, "        <color rgba=\"{r:.4} {g:.4} {b:.4} 1\"/>");
                let _ = writeln!(x, "      </material>");
            }
            let _ = writeln!(x, "    </{tag}>");
        };
        for (file, _) in &link.geometry {
            shape(&mut x, "visual", file);
        }
        match &link.collision {
            Some(_) => shape(&mut x, "collision", &collision_file(&link.name)),
            None => {
                for (file, _) in &link.geometry {
                    shape(&mut x, "collision", file);
                }
            }
        }
        let _ = writeln!(x, "  </link>");
    }
    for c in checked {
        let values: Vec<String> = c.angles.iter().map(|v| format!("{v:.6}")).collect();
        let _ = writeln!(
            x,
            "  <!-- Recovered joint {} = screw {} (confidence {:.3}); joint values per \
             training configuration: {}. -->",
            c.index,
            c.screw,
            c.confidence,
            values.join(", ")
        );
        let _ = writeln!(
            x,
            "  <joint name=\"joint_{}\" type=\"{}\">",
            c.screw,
            c.kind.as_str()
        );
        let _ = writeln!(x, "    <parent link=\"base_link\"/>");
        let _ = writeln!(x, "    <child link=\"part_{}\"/>", c.screw + 1);
        let _ = writeln!(x, "    <origin xyz=\"{}\" rpy=\"0 0 0\"/>", v3(c.origin));
        let _ = writeln!(x, "    <axis xyz=\"{}\"/>", v3(c.axis));
        let _ = writeln!(
            x,
            "    <limit lower=\"{}\" upper=\"{}\" effort=\"{}\" velocity=\"{}\"/>",
            c.lower, c.upper, opts.effort, opts.velocity
        );
        let _ = writeln!(x, "  </joint>");
    }
    let _ = writeln!(x, "</robot>");
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::test_model;
    use glam::{DMat3, DQuat};

    /// A small tetrahedron around `c`.
    fn tetra(c: [f32; 3]) -> Mesh {
        let d = 0.02;
        Mesh::new(
            vec![
                [c[0] + d, c[1], c[2]],
                [c[0], c[1] + d, c[2]],
                [c[0], c[1], c[2] + d],
                [c[0] - 0.3 * d, c[1] - 0.2 * d, c[2] - 0.4 * d],
            ],
            vec![[0, 1, 2], [0, 3, 1], [1, 3, 2], [2, 3, 0]],
        )
        .unwrap()
    }

    fn meshes() -> Vec<PartMeshInput> {
        [[0.0, 0.0, -0.03], [0.01, 0.02, 0.07], [0.08, -0.01, -0.05]]
            .into_iter()
            .enumerate()
            .map(|(part, c)| PartMeshInput {
                part,
                mesh: tetra(c),
            })
            .collect()
    }

    fn read_obj(path: &Path) -> Vec<DVec3> {
        std::fs::read_to_string(path)
            .unwrap()
            .lines()
            .filter_map(|l| l.strip_prefix("v "))
            .map(|l| {
                let v: Vec<f64> = l.split_whitespace().map(|w| w.parse().unwrap()).collect();
                DVec3::new(v[0], v[1], v[2])
            })
            .collect()
    }

    /// An OBJ file of `v` and `f` lines as a mesh.
    fn read_obj_mesh(path: &Path) -> Mesh {
        let text = std::fs::read_to_string(path).unwrap();
        let triangles = text
            .lines()
            .filter_map(|l| l.strip_prefix("f "))
            .map(|l| {
                let i: Vec<u32> = l
                    .split_whitespace()
                    .map(|w| w.split('/').next().unwrap().parse::<u32>().unwrap() - 1)
                    .collect();
                [i[0], i[1], i[2]]
            })
            .collect();
        let vertices = read_obj(path)
            .iter()
            .map(|v| v.as_vec3().to_array())
            .collect();
        Mesh::new(vertices, triangles).unwrap()
    }

    /// URDF `rpy` (fixed axes x, y, z: `R = Rz(yaw) Ry(pitch) Rx(roll)`).
    fn rpy(v: [f64; 3]) -> DMat3 {
        DMat3::from_rotation_z(v[2]) * DMat3::from_rotation_y(v[1]) * DMat3::from_rotation_x(v[0])
    }

    #[test]
    fn the_urdf_parses_and_moves_parts_like_the_screws() {
        let model = test_model();
        let joints = screwsplat_run::joints(&model, screwsplat_model::ACTIVE_CONFIDENCE);
        assert_eq!(joints.len(), 2);
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("export");
        let meshes = meshes();
        let r = write_urdf(&out, &model, &joints, &meshes, &UrdfOptions::default()).unwrap();
        assert_eq!((r.links, r.joints), (3, 2));
        assert!(r.notes.is_empty(), "{:?}", r.notes);
        assert_eq!(r.urdf, out.join("object.urdf"));
        let text = std::fs::read_to_string(&r.urdf).unwrap();
        assert!(text.contains("Lengths are in the scene units"));
        let robot = urdf_rs::read_file(&r.urdf).unwrap();
        assert_eq!(robot.name, "object");
        assert_eq!(robot.links.len(), 3);
        assert_eq!(robot.joints.len(), 2);
        let colours = part_colours(&model);
        for link in &robot.links {
            assert_eq!(link.visual.len(), 1, "{}", link.name);
            assert_eq!(link.collision.len(), 1, "{}", link.name);
            // Coloured as its part's Gaussians are, on average.
            let part: usize = link
                .name
                .strip_prefix("part_")
                .map_or(0, |p| p.parse().unwrap());
            let rgba = link.visual[0]
                .material
                .as_ref()
                .unwrap()
                .color
                .as_ref()
                .unwrap()
                .rgba
                .0;
            let want = colours[part].unwrap();
            for c in 0..3 {
                assert!(
                    (rgba[c] - want[c]).abs() < 1e-4 && (0.0..=1.0).contains(&rgba[c]),
                    "{}: {rgba:?}",
                    link.name
                );
            }
            assert_eq!(rgba[3], 1.0);
            let urdf_rs::Geometry::Mesh { filename, .. } = &link.visual[0].geometry else {
                panic!("{}: not a mesh", link.name);
            };
            assert!(out.join(filename).is_file(), "{filename} missing");
        }
        for j in &joints {
            let screw = model.screws.screw(j.screw);
            let uj = robot
                .joints
                .iter()
                .find(|u| u.name == format!("joint_{}", j.screw))
                .unwrap();
            let want_type = match j.kind {
                JointKind::Revolute => urdf_rs::JointType::Revolute,
                JointKind::Prismatic => urdf_rs::JointType::Prismatic,
            };
            assert_eq!(uj.joint_type, want_type);
            assert_eq!(uj.parent.link, "base_link");
            let axis = DVec3::from_array(uj.axis.xyz.0);
            assert!(axis.abs_diff_eq(DVec3::from_array(j.axis), 1e-12));
            let origin = DVec3::from_array(uj.origin.xyz.0);
            assert!(origin.abs_diff_eq(DVec3::from_array(j.origin), 1e-12));
            let lo = j.angles.iter().copied().fold(f64::MAX, f64::min);
            let hi = j.angles.iter().copied().fold(f64::MIN, f64::max);
            assert_eq!((uj.limit.lower, uj.limit.upper), (lo, hi));
            assert!(hi > lo);
            // The child link's mesh, moved by the URDF kinematics, lands
            // where the screw moves the part's mesh.
            let link = robot
                .links
                .iter()
                .find(|l| l.name == uj.child.link)
                .unwrap();
            let urdf_rs::Geometry::Mesh { filename, .. } = &link.visual[0].geometry else {
                panic!();
            };
            let local = read_obj(&out.join(filename));
            let world = &meshes[j.screw + 1].mesh.vertices;
            assert_eq!(local.len(), world.len());
            let frame = rpy(uj.origin.rpy.0);
            for t in [lo, hi, 0.5 * (lo + hi), -0.3] {
                let motion = screw.exp(t);
                for (l, w) in local.iter().zip(world) {
                    let in_joint = match uj.joint_type {
                        urdf_rs::JointType::Revolute => DQuat::from_axis_angle(axis, t) * *l,
                        _ => *l + axis * t,
                    };
                    let got = origin + frame * in_joint;
                    let want = motion.transform_point(DVec3::from_array(w.map(f64::from)));
                    assert!(
                        (got - want).length() < 1e-6,
                        "joint {} at {t}: {got} vs {want}",
                        j.screw
                    );
                }
            }
        }
    }

    /// Each visual mesh's texture, sampled at its vertices' texture
    /// coordinates, by link name.
    fn texture_at_vertices(urdf: &Path) -> Vec<(String, Vec<[u8; 3]>)> {
        let dir = urdf.parent().unwrap();
        let robot = urdf_rs::read_file(urdf).unwrap();
        let mut out = Vec::new();
        for link in &robot.links {
            for v in &link.visual {
                let urdf_rs::Geometry::Mesh { filename, .. } = &v.geometry else {
                    panic!();
                };
                let obj = std::fs::read_to_string(dir.join(filename)).unwrap();
                let mtl = obj
                    .lines()
                    .find_map(|l| l.strip_prefix("mtllib "))
                    .expect("a material file");
                let mtl = std::fs::read_to_string(dir.join("meshes").join(mtl)).unwrap();
                let png = mtl
                    .lines()
                    .find_map(|l| l.strip_prefix("map_Kd "))
                    .expect("a texture");
                let tex = image::open(dir.join("meshes").join(png)).unwrap().to_rgb8();
                let (w, h) = tex.dimensions();
                let texels = obj
                    .lines()
                    .filter_map(|l| l.strip_prefix("vt "))
                    .map(|l| {
                        let uv: Vec<f64> =
                            l.split_whitespace().map(|x| x.parse().unwrap()).collect();
                        let x = (uv[0] * w as f64).floor() as u32;
                        let y = ((1.0 - uv[1]) * h as f64).floor() as u32;
                        tex.get_pixel(x.min(w - 1), y.min(h - 1)).0
                    })
                    .collect();
                out.push((link.name.clone(), texels));
            }
        }
        out
    }

    #[test]
    fn each_visual_is_textured_with_its_parts_colours_in_either_frame() {
        let c = CaptureFrame {
            scale: 0.25,
            rotation: DMat3::from_rotation_x(0.9) * DMat3::from_rotation_z(-0.4),
            centre: DVec3::new(3.0, -1.0, 2.0),
        };
        // One colour per part: every texel of a link's texture is it.
        let mut model = test_model();
        let rgb = [[0.8f32, 0.2, 0.1], [0.1, 0.7, 0.2], [0.2, 0.3, 0.9]];
        let parts: Vec<usize> = (0..model.gaussians.len())
            .map(|i| model.dominant_part(i))
            .collect();
        let n = model.gaussians.sh_coeffs * 3;
        for (i, p) in parts.iter().enumerate() {
            for (k, v) in rgb[*p].iter().enumerate() {
                model.gaussians.sh[i * n + k] = (v - 0.5) / screwsplat_render::SH_C0;
            }
        }
        let joints = screwsplat_run::joints(&model, screwsplat_model::ACTIVE_CONFIDENCE);
        let meshes = meshes();
        let dir = tempfile::tempdir().unwrap();
        let r = write_urdf(
            dir.path(),
            &model,
            &joints,
            &meshes,
            &UrdfOptions::default(),
        )
        .unwrap();
        assert_eq!(r.textures.len(), 3);
        for (link, texels) in texture_at_vertices(&r.urdf) {
            let part = part_of_file(&link);
            let want = rgb[part].map(|v| (v * 255.0).round() as i32);
            assert!(!texels.is_empty());
            for t in texels {
                for k in 0..3 {
                    assert!(
                        (t[k] as i32 - want[k]).abs() <= 1,
                        "{link}: {t:?} vs {want:?}"
                    );
                }
            }
        }
        // Colours that vary over each part: the capture's URDF, whose meshes
        // are the same ones moved, samples the Gaussians at the same places.
        let model = test_model();
        let joints = screwsplat_run::joints(&model, screwsplat_model::ACTIVE_CONFIDENCE);
        let scene_dir = tempfile::tempdir().unwrap();
        let capture_dir = tempfile::tempdir().unwrap();
        let scene = write_urdf(
            scene_dir.path(),
            &model,
            &joints,
            &meshes,
            &UrdfOptions::default(),
        )
        .unwrap();
        let opts = UrdfOptions {
            capture: Some(c),
            ..UrdfOptions::default()
        };
        let capture = write_urdf(capture_dir.path(), &model, &joints, &meshes, &opts).unwrap();
        let (a, b) = (
            texture_at_vertices(&scene.urdf),
            texture_at_vertices(&capture.urdf),
        );
        // Vertices pass through f32 in either frame: a grey level may round
        // the other way.
        assert_eq!(a.len(), b.len());
        for ((la, ta), (lb, tb)) in a.iter().zip(&b) {
            assert_eq!((la, ta.len()), (lb, tb.len()));
            for (x, y) in ta.iter().zip(tb) {
                assert!(
                    (0..3).all(|k| (x[k] as i32 - y[k] as i32).abs() <= 1),
                    "{la}: {x:?} vs {y:?}"
                );
            }
        }
        let distinct: std::collections::BTreeSet<[u8; 3]> =
            a.iter().flat_map(|(_, t)| t.iter().copied()).collect();
        assert!(distinct.len() > 3, "the colours do not vary: {distinct:?}");
    }

    #[test]
    fn a_capture_urdf_moves_parts_where_the_capture_sees_them() {
        let model = test_model();
        let joints = screwsplat_run::joints(&model, screwsplat_model::ACTIVE_CONFIDENCE);
        let c = CaptureFrame {
            scale: 0.25,
            rotation: DMat3::from_rotation_x(0.9) * DMat3::from_rotation_z(-0.4),
            centre: DVec3::new(3.0, -1.0, 2.0),
        };
        let dir = tempfile::tempdir().unwrap();
        let meshes = meshes();
        let opts = UrdfOptions {
            capture: Some(c),
            ..UrdfOptions::default()
        };
        let r = write_urdf(dir.path(), &model, &joints, &meshes, &opts).unwrap();
        let text = std::fs::read_to_string(&r.urdf).unwrap();
        assert!(text.contains("those of the capture"), "{text}");
        let robot = urdf_rs::read_file(&r.urdf).unwrap();
        let base = robot.links.iter().find(|l| l.name == "base_link").unwrap();
        let urdf_rs::Geometry::Mesh { filename, .. } = &base.visual[0].geometry else {
            panic!();
        };
        for (l, w) in read_obj(&dir.path().join(filename))
            .iter()
            .zip(&meshes[0].mesh.vertices)
        {
            let want = c.point_from(DVec3::from_array(w.map(f64::from)));
            assert!((*l - want).length() < 1e-5, "{l} vs {want}");
        }
        for j in &joints {
            let screw = model.screws.screw(j.screw);
            let uj = robot
                .joints
                .iter()
                .find(|u| u.name == format!("joint_{}", j.screw))
                .unwrap();
            let axis = DVec3::from_array(uj.axis.xyz.0);
            let origin = DVec3::from_array(uj.origin.xyz.0);
            let link = robot
                .links
                .iter()
                .find(|l| l.name == uj.child.link)
                .unwrap();
            let urdf_rs::Geometry::Mesh { filename, .. } = &link.visual[0].geometry else {
                panic!();
            };
            let local = read_obj(&dir.path().join(filename));
            let world = &meshes[j.screw + 1].mesh.vertices;
            // Scene value t is capture value t (revolute) or t / scale.
            for t in [0.0, 0.2, -0.3] {
                let tc = match j.kind {
                    JointKind::Revolute => t,
                    JointKind::Prismatic => c.length_from(t),
                };
                let motion = screw.exp(t);
                for (l, w) in local.iter().zip(world) {
                    let in_joint = match uj.joint_type {
                        urdf_rs::JointType::Revolute => DQuat::from_axis_angle(axis, tc) * *l,
                        _ => *l + axis * tc,
                    };
                    let got = origin + in_joint;
                    let want =
                        c.point_from(motion.transform_point(DVec3::from_array(w.map(f64::from))));
                    assert!(
                        (got - want).length() < 1e-5,
                        "joint {} at {t}: {got} vs {want}",
                        j.screw
                    );
                }
            }
        }
    }

    #[test]
    fn fused_part_meshes_sit_on_their_parts() {
        let model = test_model();
        let meshes = part_meshes(
            &model,
            &MeshOptions {
                width: 48,
                height: 36,
            },
        )
        .unwrap();
        assert_eq!(meshes.iter().map(|m| m.part).collect::<Vec<_>>(), [0, 1, 2]);
        for m in &meshes {
            assert!(!m.mesh.is_empty(), "part {}", m.part);
            let centres: Vec<[f32; 3]> = (0..model.gaussians.len())
                .filter(|&i| model.dominant_part(i) == m.part)
                .map(|i| model.gaussians.means[i])
                .collect();
            let (lo, hi) = screwsplat_geometry::bounds_of(&centres).unwrap();
            // Within a few splat radii (about 2 cm here) of the centres.
            for v in &m.mesh.vertices {
                let p = DVec3::from_array(v.map(f64::from));
                assert!(
                    p.cmpge(lo - 0.05).all() && p.cmple(hi + 0.05).all(),
                    "part {}: {p} outside {lo}..{hi}",
                    m.part
                );
            }
        }
        let dir = tempfile::tempdir().unwrap();
        let joints = screwsplat_run::joints(&model, screwsplat_model::ACTIVE_CONFIDENCE);
        let r = write_urdf(
            dir.path(),
            &model,
            &joints,
            &meshes,
            &UrdfOptions::default(),
        )
        .unwrap();
        assert!(r.notes.is_empty(), "{:?}", r.notes);
        // A visual mesh and a collision hull per link.
        assert_eq!(r.meshes.len(), 6);
        // For a simulator: visual meshes within the budget, convex
        // collision hulls, and the hulls' inertials at the density.
        let most = meshes.iter().map(|m| m.mesh.triangles.len()).max().unwrap();
        let budget = most / 3;
        let opts = UrdfOptions {
            max_triangles: budget,
            density: 800.0,
            ..UrdfOptions::default()
        };
        let small = tempfile::tempdir().unwrap();
        let r = write_urdf(small.path(), &model, &joints, &meshes, &opts).unwrap();
        let robot = urdf_rs::read_file(&r.urdf).unwrap();
        for link in &robot.links {
            let file = |g: &urdf_rs::Geometry| match g {
                urdf_rs::Geometry::Mesh { filename, .. } => small.path().join(filename),
                _ => panic!("{}: not a mesh", link.name),
            };
            let visual = read_obj_mesh(&file(&link.visual[0].geometry));
            assert!(visual.triangles.len() <= budget, "{}", link.name);
            let hull = read_obj_mesh(&file(&link.collision[0].geometry));
            let c = hull
                .vertices
                .iter()
                .map(|v| DVec3::from_array(v.map(f64::from)))
                .sum::<DVec3>()
                / hull.vertices.len() as f64;
            for t in 0..hull.triangles.len() {
                let [a, b, cc] = hull.triangle(t).unwrap();
                let n = (b - a).cross(cc - a);
                assert!(n.dot(c - a) <= 1e-9, "{}: a face faces inwards", link.name);
            }
            let p = mass_properties(&hull, 800.0).unwrap();
            let i = &link.inertial;
            assert!((i.mass.value - p.mass).abs() < 1e-9 * p.mass.max(1.0));
            assert!(i.mass.value > 0.0 && i.inertia.ixx > 0.0 && i.inertia.izz > 0.0);
            let com = DVec3::from_array(i.origin.xyz.0);
            assert!((com - p.centre).length() < 1e-9, "{}", link.name);
        }
        let bad = |o: UrdfOptions| {
            write_urdf(small.path(), &model, &joints, &meshes, &o)
                .unwrap_err()
                .to_string()
        };
        assert!(
            bad(UrdfOptions {
                max_triangles: 2,
                ..UrdfOptions::default()
            })
            .contains("max_triangles")
        );
        assert!(
            bad(UrdfOptions {
                density: f64::NAN,
                ..UrdfOptions::default()
            })
            .contains("density")
        );
    }

    /// Whether `python3` with `mujoco` runs; `false` after saying the
    /// test is skipped, a failure where CI requires it.
    fn mujoco(test: &str) -> bool {
        let ok = std::process::Command::new("python3")
            .args(["-c", "import mujoco"])
            .output()
            .is_ok_and(|o| o.status.success());
        if !ok {
            assert!(
                std::env::var_os("SCREWSPLAT_REQUIRE_PYTHON").is_none(),
                "{test}: python3 with mujoco is required (SCREWSPLAT_REQUIRE_PYTHON is set): pip install mujoco"
            );
            eprintln!("{test}: SKIPPED: python3 with mujoco is not available (pip install mujoco)");
        }
        ok
    }

    #[test]
    fn mujoco_loads_the_urdf_and_moves_each_part_where_the_screw_does() {
        if !mujoco("mujoco_loads_the_urdf_and_moves_each_part_where_the_screw_does") {
            return;
        }
        let model = test_model();
        let joints = screwsplat_run::joints(&model, screwsplat_model::ACTIVE_CONFIDENCE);
        let meshes = meshes();
        let dir = tempfile::tempdir().unwrap();
        let r = write_urdf(
            dir.path(),
            &model,
            &joints,
            &meshes,
            &UrdfOptions::default(),
        )
        .unwrap();
        let mut checks = Vec::new();
        for j in &joints {
            let screw = model.screws.screw(j.screw);
            let local = dir.path().join(mesh_path(&format!("part_{}", j.screw + 1)));
            for t in [j.limits[0], j.limits[1], 0.5 * (j.limits[0] + j.limits[1])] {
                // Where the model's own screw puts the part's mesh.
                let expected: Vec<[f64; 3]> = meshes[j.screw + 1]
                    .mesh
                    .vertices
                    .iter()
                    .map(|v| {
                        screw
                            .exp(t)
                            .transform_point(DVec3::from_array(v.map(f64::from)))
                            .to_array()
                    })
                    .collect();
                checks.push(serde_json::json!({
                    "joint": format!("joint_{}", j.screw), "value": t,
                    "link": format!("part_{}", j.screw + 1),
                    "local_obj": local, "expected": expected,
                }));
            }
        }
        let spec = dir.path().join("spec.json");
        let out = dir.path().join("out.json");
        std::fs::write(
            &spec,
            serde_json::to_vec(&serde_json::json!({"urdf": r.urdf, "checks": checks})).unwrap(),
        )
        .unwrap();
        let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/mujoco/check_urdf.py");
        let o = std::process::Command::new("python3")
            .arg(script)
            .arg(&spec)
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let got: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
        assert_eq!(got["bodies"], 3, "{got}");
        assert_eq!(got["joints"], 2, "{got}");
        for c in got["checks"].as_array().unwrap() {
            // Within f32 rounding of the OBJ files, well inside a millimetre.
            assert!(c["max_error"].as_f64().unwrap() < 1e-5, "{c}");
            assert!(
                (c["qpos"].as_f64().unwrap() - c["value"].as_f64().unwrap()).abs() < 1e-9,
                "{c}"
            );
        }
        eprintln!(
            "MuJoCo loaded the URDF in {:.4} s",
            got["load_seconds"].as_f64().unwrap()
        );
    }

    #[test]
    fn no_joints_give_a_single_link_and_say_so() {
        let model = test_model();
        let dir = tempfile::tempdir().unwrap();
        let r = write_urdf(dir.path(), &model, &[], &meshes(), &UrdfOptions::default()).unwrap();
        assert_eq!((r.links, r.joints), (1, 0));
        assert!(r.notes[0].contains("single link"), "{:?}", r.notes);
        assert!(r.notes.iter().any(|n| n.contains("part 2 (screw 1)")));
        let robot = urdf_rs::read_file(&r.urdf).unwrap();
        assert_eq!(robot.links.len(), 1);
        assert!(robot.joints.is_empty());
        // The base carries every part's mesh, fixed.
        assert_eq!(robot.links[0].visual.len(), 3);
        assert!(r.meshes.iter().all(|m| m.is_file()));
    }

    #[test]
    fn bad_paths_and_joints_are_clear_errors() {
        let model = test_model();
        let joints = screwsplat_run::joints(&model, screwsplat_model::ACTIVE_CONFIDENCE);
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("a_file");
        std::fs::write(&file, b"x").unwrap();
        let e = write_urdf(
            &file.join("out"),
            &model,
            &joints,
            &meshes(),
            &UrdfOptions::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("a_file/out/meshes: cannot create the output folder"),
            "{e}"
        );
        let e = write_urdf(&file, &model, &joints, &meshes(), &UrdfOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("cannot create the output folder"), "{e}");
        let mut wrong = joints.clone();
        wrong[0].axis = wrong[0].axis.map(|v| -v);
        let e = write_urdf(
            dir.path(),
            &model,
            &wrong,
            &meshes(),
            &UrdfOptions::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("recovered joint 0") && e.contains("off the model's screw axis"),
            "{e}"
        );
        let mut wrong = joints.clone();
        wrong[1].screw = 7;
        let e = write_urdf(
            dir.path(),
            &model,
            &wrong,
            &meshes(),
            &UrdfOptions::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("only 2 screws"), "{e}");
        let mut m = meshes();
        m[1].part = 9;
        let e = write_urdf(dir.path(), &model, &joints, &m, &UrdfOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("mesh 1 is for part 9"), "{e}");
        // Nothing was written by the failed calls.
        assert!(!dir.path().join("object.urdf").exists());
    }
}
