//! The readers under test, each with seeds our own writers made and the
//! invariants an accepted value must hold.

use crate::{Outcome, Syntax, Target};
use anyhow::{Context, Result};
use glam::DVec3;
use image::{Rgba, RgbaImage};
use screwsplat_data::npy::{NpyArray, NpyWriteType, encode_npy, parse_npy};
use screwsplat_data::{Configuration, Dataset, Frame, read_dataset, validate, write_transforms};
use screwsplat_geometry::Mesh;
use screwsplat_math::{Camera, Intrinsics, Rigid};
use screwsplat_model::{Model, load_model, save_model, splats};
use screwsplat_run::{JointReport, REPORT_FORMAT, RunReport, load_run};
use std::path::{Path, PathBuf};
use tempfile::TempDir;

/// Image size of the seed datasets: small, so that a case is quick.
const W: u32 = 8;
const H: u32 = 6;

/// Every target, each with its own scratch folder.
pub fn all() -> Result<Vec<Box<dyn Target>>> {
    Ok(vec![
        Box::new(Nerfstudio::new()?),
        Box::new(Npy::new()?),
        Box::new(Paris::new(ParisFile::Cameras)?),
        Box::new(Paris::new(ParisFile::Trans)?),
        Box::new(ModelFile::new()?),
        Box::new(Report::new()?),
        Box::new(Ply::new()?),
        Box::new(Colmap::new(ColmapFile::CamerasBin)?),
        Box::new(Colmap::new(ColmapFile::ImagesBin)?),
        Box::new(Colmap::new(ColmapFile::ImagesTxt)?),
    ])
}

fn intrinsics() -> Intrinsics {
    Intrinsics {
        fx: 7.0,
        fy: 7.0,
        cx: W as f64 / 2.0,
        cy: H as f64 / 2.0,
        width: W,
        height: H,
    }
}

/// A configuration of `views` frames around the origin with a checked
/// pattern and a partial alpha mask.
fn configuration(name: &str, views: u32) -> Configuration {
    let frames = (0..views)
        .map(|v| {
            let a = v as f64 * 2.1;
            let eye = DVec3::new(a.cos(), a.sin(), 0.5);
            Frame {
                name: format!("{v:04}"),
                camera: Camera::look_at(intrinsics(), eye, DVec3::ZERO, DVec3::Z),
                image: RgbaImage::from_fn(W, H, |x, y| {
                    let c = (x * 29 + y * 13 + v * 7) as u8;
                    Rgba([c, 255 - c, c / 2, if (x + y) % 3 == 0 { 0 } else { 255 }])
                }),
                mask: None,
                depth: None,
                segmentation: None,
            }
        })
        .collect();
    Configuration {
        name: name.into(),
        values: None,
        frames,
    }
}

fn write(path: &Path, bytes: &[u8]) -> bool {
    std::fs::write(path, bytes).is_ok()
}

/// An accepted dataset must be one the fit can use.
fn check_dataset(ds: &Dataset) -> Outcome {
    if let Err(e) = validate(ds) {
        return Outcome::Broken(format!("accepted a dataset that fails validation: {e}"));
    }
    Outcome::Accepted
}

/// `transforms.json` of one nerfstudio/Blender configuration.
pub struct Nerfstudio {
    dir: TempDir,
    seeds: Vec<Vec<u8>>,
}

impl Nerfstudio {
    /// Seeds: the file our writer makes, and a Blender-style one (field of
    /// view, no extensions, per-frame size).
    pub fn new() -> Result<Self> {
        let dir = tempfile::tempdir()?;
        let c = configuration("0", 3);
        write_transforms(&c, dir.path()).context("writing the nerfstudio seed")?;
        let ours = std::fs::read(dir.path().join("transforms.json"))?;
        let frames: Vec<serde_json::Value> = c
            .frames
            .iter()
            .map(|f| {
                serde_json::json!({
                    "file_path": format!("images/image_{}", f.name),
                    "transform_matrix": f.camera.to_opengl_c2w().to_rows(),
                    "w": W,
                    "h": H,
                })
            })
            .collect();
        let blender = serde_json::to_vec_pretty(&serde_json::json!({
            "camera_angle_x": intrinsics().fov_x(),
            "frames": frames,
        }))?;
        Ok(Self {
            dir,
            seeds: vec![ours, blender],
        })
    }
}

impl Target for Nerfstudio {
    fn name(&self) -> &str {
        "nerfstudio transforms.json"
    }
    fn seeds(&self) -> &[Vec<u8>] {
        &self.seeds
    }
    fn syntax(&self) -> Syntax {
        Syntax::Json
    }
    fn check(&self, input: &[u8]) -> Outcome {
        let path = self.dir.path().join("transforms.json");
        if !write(&path, input) {
            return Outcome::Refused;
        }
        match read_dataset(self.dir.path()) {
            Ok(ds) => check_dataset(&ds),
            Err(_) => Outcome::Refused,
        }
    }
}

/// `.npy` arrays of the official layout (intrinsics, extrinsics, points).
pub struct Npy {
    seeds: Vec<Vec<u8>>,
}

impl Npy {
    /// Seeds: a 3x3 in `<f8`, a 4x4 in `<f4`, a 5x3 point list.
    pub fn new() -> Result<Self> {
        let array = |shape: Vec<usize>, ty| -> Result<Vec<u8>> {
            let n = shape.iter().product::<usize>();
            let data = (0..n).map(|i| i as f64 * 0.25 - 1.0).collect();
            let a = NpyArray::new(shape, data).map_err(anyhow::Error::msg)?;
            encode_npy(&a, ty).map_err(anyhow::Error::msg)
        };
        Ok(Self {
            seeds: vec![
                array(vec![3, 3], NpyWriteType::F8)?,
                array(vec![4, 4], NpyWriteType::F4)?,
                array(vec![5, 3], NpyWriteType::F8)?,
            ],
        })
    }
}

impl Target for Npy {
    fn name(&self) -> &str {
        "official .npy"
    }
    fn seeds(&self) -> &[Vec<u8>] {
        &self.seeds
    }
    fn syntax(&self) -> Syntax {
        Syntax::Binary
    }
    fn check(&self, input: &[u8]) -> Outcome {
        let Ok(a) = parse_npy(input) else {
            return Outcome::Refused;
        };
        let n = a.shape.iter().try_fold(1usize, |n, &d| n.checked_mul(d));
        if n != Some(a.data.len()) {
            return Outcome::Broken(format!("shape {:?} but {} values", a.shape, a.data.len()));
        }
        // An extrinsic matrix is used once it passes as a rigid transform.
        if let Ok(m) = a.matrix4()
            && let Ok(pose) = Rigid::from_rows(m)
            && !pose.to_rows().iter().flatten().all(|v| v.is_finite())
        {
            return Outcome::Broken(format!("a non-finite matrix passed as rigid: {m:?}"));
        }
        Outcome::Accepted
    }
}

/// Which PARIS file a target mutates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParisFile {
    /// `start/camera_train.json`.
    Cameras,
    /// `trans.json`.
    Trans,
}

/// A PARIS dataset with one of its JSON files mutated.
pub struct Paris {
    dir: TempDir,
    file: ParisFile,
    seeds: Vec<Vec<u8>>,
}

impl Paris {
    /// A two-state dataset of two views each; the seed is the chosen file.
    pub fn new(file: ParisFile) -> Result<Self> {
        let dir = tempfile::tempdir()?;
        let c = configuration("start", 2);
        let mut cameras = serde_json::Map::new();
        cameras.insert("K".into(), serde_json::json!(intrinsics().matrix_rows()));
        for state in ["start", "end"] {
            let images = dir.path().join(state).join("train");
            std::fs::create_dir_all(&images)?;
            for f in &c.frames {
                f.image.save(images.join(format!("{}.png", f.name)))?;
                cameras.insert(
                    f.name.clone(),
                    serde_json::json!(f.camera.to_opengl_c2w().to_rows()),
                );
            }
            std::fs::write(
                dir.path().join(state).join("camera_train.json"),
                serde_json::to_vec_pretty(&cameras)?,
            )?;
        }
        let trans = serde_json::json!({
            "input": {"motion": {"type": "rotate", "axis": {"o": [0.0, 0.1, 0.0], "d": [0.0, 0.0, 1.0]}}},
            "trans_info": {
                "axis": {"o": [0.0, 0.1, 0.0], "d": [0.0, 0.0, 1.0]},
                "type": "rotate",
                "rotate": {"l": 0.0, "r": 60.0},
                "translate": {"l": 0.0, "r": 0.0}
            }
        });
        std::fs::write(
            dir.path().join("trans.json"),
            serde_json::to_vec_pretty(&trans)?,
        )?;
        let paris = Self {
            seeds: vec![std::fs::read(Self::path(dir.path(), file))?],
            dir,
            file,
        };
        anyhow::ensure!(
            paris.check(&paris.seeds[0]) == Outcome::Accepted,
            "the PARIS seed does not read"
        );
        Ok(paris)
    }

    fn path(root: &Path, file: ParisFile) -> PathBuf {
        match file {
            ParisFile::Cameras => root.join("start/camera_train.json"),
            ParisFile::Trans => root.join("trans.json"),
        }
    }
}

impl Target for Paris {
    fn name(&self) -> &str {
        match self.file {
            ParisFile::Cameras => "PARIS camera_train.json",
            ParisFile::Trans => "PARIS trans.json",
        }
    }
    fn seeds(&self) -> &[Vec<u8>] {
        &self.seeds
    }
    fn syntax(&self) -> Syntax {
        Syntax::Json
    }
    fn check(&self, input: &[u8]) -> Outcome {
        if !write(&Self::path(self.dir.path(), self.file), input) {
            return Outcome::Refused;
        }
        let Ok(ds) = read_dataset(self.dir.path()) else {
            return Outcome::Refused;
        };
        if let broken @ Outcome::Broken(_) = check_dataset(&ds) {
            return broken;
        }
        let joints = ds.ground_truth.as_ref().map_or(&[][..], |g| &g.joints[..]);
        for j in joints {
            let finite =
                j.axis.is_finite() && j.point.is_finite() && j.values.iter().all(|v| v.is_finite());
            if !finite || (j.axis.length() - 1.0).abs() > 1e-9 {
                return Outcome::Broken(format!("accepted a joint that is not usable: {j:?}"));
            }
        }
        Outcome::Accepted
    }
}

/// A small model of two screws over three configurations.
fn seed_model(n: usize, sh_coeffs: usize, seed: u64) -> Model {
    Model::init(n, 0.3, 1, 1, 3, sh_coeffs, seed)
}

/// `model.ssm`, the fitted model.
pub struct ModelFile {
    dir: TempDir,
    seeds: Vec<Vec<u8>>,
}

impl ModelFile {
    /// Seeds: models with SH degree 0 and 1, saved by our writer.
    pub fn new() -> Result<Self> {
        let dir = tempfile::tempdir()?;
        let mut seeds = Vec::new();
        for (i, (n, sh)) in [(6, 1), (4, 4)].into_iter().enumerate() {
            let path = dir.path().join(format!("seed{i}.ssm"));
            let extra = serde_json::json!({"step": 10 * i});
            save_model(&path, &seed_model(n, sh, i as u64), &extra)?;
            seeds.push(std::fs::read(&path)?);
        }
        Ok(Self { dir, seeds })
    }
}

impl Target for ModelFile {
    fn name(&self) -> &str {
        "model.ssm"
    }
    fn seeds(&self) -> &[Vec<u8>] {
        &self.seeds
    }
    fn syntax(&self) -> Syntax {
        Syntax::Binary
    }
    fn check(&self, input: &[u8]) -> Outcome {
        let path = self.dir.path().join("model.ssm");
        if !write(&path, input) {
            return Outcome::Refused;
        }
        match load_model(&path) {
            Err(_) => Outcome::Refused,
            Ok((model, _)) => match screwsplat_run::pose::check_model(&model) {
                Ok(()) => Outcome::Accepted,
                Err(e) => Outcome::Broken(format!("loaded a model posing refuses: {e}")),
            },
        }
    }
    /// Rewrites the trailing CRC-32, so that mutations reach the parser.
    fn reseal(&self, input: &mut Vec<u8>) {
        if input.len() >= 4 {
            let n = input.len() - 4;
            let crc = crc32fast::hash(&input[..n]);
            input[n..].copy_from_slice(&crc.to_le_bytes());
        }
    }
}

/// `report.json` beside a valid model: what every command after the fit
/// reads.
pub struct Report {
    dir: TempDir,
    model: Model,
    seeds: Vec<Vec<u8>>,
}

impl Report {
    /// Seed: the report of a two-joint model.
    pub fn new() -> Result<Self> {
        let dir = tempfile::tempdir()?;
        let model = seed_model(6, 1, 3);
        save_model(
            &dir.path().join("model.ssm"),
            &model,
            &serde_json::json!({}),
        )?;
        let report = RunReport {
            format: REPORT_FORMAT.into(),
            joints: screwsplat_run::joints(&model, model.min_confidence),
            configurations: (0..model.n_configs())
                .map(|k| format!("train/{k}"))
                .collect(),
            iterations: 100,
            seconds: 1.5,
            peak_memory_mib: 20.0,
            final_loss: 0.01,
            train_psnr: 30.0,
            gaussians: model.gaussians.len(),
            base_gaussians: 2,
            steps_per_second: [("joint".to_string(), 50.0)].into_iter().collect(),
            threads: 2,
            dataset: "data".into(),
            extra: serde_json::json!({"preset": "fast"}),
            capture: None,
            capture_joints: Vec::new(),
        };
        let seeds = vec![serde_json::to_vec_pretty(&report)?];
        let target = Self { dir, model, seeds };
        anyhow::ensure!(
            target.check(&target.seeds[0]) == Outcome::Accepted,
            "the report seed does not read"
        );
        Ok(target)
    }
}

/// Whether a report's joint says what the model says of its screw.
fn joint_matches(j: &JointReport, truth: &[JointReport]) -> bool {
    let close = |a: &[f64], b: &[f64]| {
        a.len() == b.len()
            && a.iter()
                .zip(b)
                .all(|(x, y)| (x - y).abs() <= 1e-6 * (1.0 + y.abs()))
    };
    truth.iter().any(|t| {
        t.screw == j.screw
            && t.kind == j.kind
            && close(&j.axis, &t.axis)
            && close(&j.origin, &t.origin)
            && close(&j.angles, &t.angles)
            && close(&j.limits, &t.limits)
    })
}

impl Target for Report {
    fn name(&self) -> &str {
        "report.json"
    }
    fn seeds(&self) -> &[Vec<u8>] {
        &self.seeds
    }
    fn syntax(&self) -> Syntax {
        Syntax::Json
    }
    fn check(&self, input: &[u8]) -> Outcome {
        if !write(&self.dir.path().join("report.json"), input) {
            return Outcome::Refused;
        }
        let Ok((_, report)) = load_run(self.dir.path()) else {
            return Outcome::Refused;
        };
        let truth = screwsplat_run::joints(&self.model, self.model.min_confidence);
        match report.joints.iter().find(|j| !joint_matches(j, &truth)) {
            None => Outcome::Accepted,
            Some(j) => Outcome::Broken(format!(
                "accepted a report whose joint on screw {} disagrees with the model: {j:?}",
                j.screw
            )),
        }
    }
}

/// PLY files: 3DGS Gaussians, meshes and point sets, each through the
/// reader its users call.
pub struct Ply {
    seeds: Vec<Vec<u8>>,
}

impl Ply {
    /// Seeds: a 3DGS PLY of a posed model, binary and ascii meshes, a point
    /// set.
    pub fn new() -> Result<Self> {
        let model = seed_model(5, 4, 5);
        let g = screwsplat_run::pose::posed_gaussians(
            &model,
            &screwsplat_run::pose::config_values(&model, 0)?,
            screwsplat_run::pose::Selection::Whole,
        )?;
        let splat_file = splats::encode_ply(&splats::Splats::from_gaussians(&g)?)?;
        let mesh = Mesh::new(
            vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.0, 0.0, 1.0],
            ],
            vec![[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]],
        )?;
        let ascii_mesh = b"ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\n\
            property float y\nproperty float z\nelement face 2\n\
            property list uchar int vertex_indices\nend_header\n\
            0 0 0\n1 0 0\n1 1 0\n0 1 0\n3 0 1 2\n4 0 1 2 3\n"
            .to_vec();
        let points = screwsplat_data::ply::encode_ply(&[
            DVec3::ZERO,
            DVec3::new(0.1, 0.2, 0.3),
            DVec3::new(-1.0, 2.0, 0.5),
        ]);
        Ok(Self {
            seeds: vec![splat_file, mesh.encode_ply()?, ascii_mesh, points],
        })
    }
}

impl Target for Ply {
    fn name(&self) -> &str {
        "PLY (3DGS, mesh, points)"
    }
    fn seeds(&self) -> &[Vec<u8>] {
        &self.seeds
    }
    fn syntax(&self) -> Syntax {
        Syntax::Binary
    }
    fn check(&self, input: &[u8]) -> Outcome {
        let mut accepted = false;
        if let Ok(s) = splats::decode_ply(input) {
            if let Err(e) = s.validate() {
                return Outcome::Broken(format!("decoded Gaussians that fail validation: {e}"));
            }
            accepted = true;
        }
        if let Ok(m) = Mesh::decode_ply(input) {
            let n = m.vertices.len() as u64;
            if m.vertices.iter().flatten().any(|v| !v.is_finite())
                || m.triangles.iter().flatten().any(|&i| i as u64 >= n)
            {
                return Outcome::Broken("decoded a mesh with bad vertices or indices".into());
            }
            accepted = true;
        }
        if let Ok(p) = screwsplat_data::ply::parse_ply(input) {
            if p.iter().any(|p| !p.is_finite()) {
                return Outcome::Broken("decoded a non-finite point".into());
            }
            accepted = true;
        }
        if accepted {
            Outcome::Accepted
        } else {
            Outcome::Refused
        }
    }
}

/// Which file of a COLMAP model a target mutates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColmapFile {
    /// `sparse/0/cameras.bin` (the images in `images.bin`).
    CamerasBin,
    /// `sparse/0/images.bin` (the cameras in `cameras.bin`).
    ImagesBin,
    /// `sparse/0/images.txt` (the cameras in `cameras.txt`).
    ImagesTxt,
}

impl ColmapFile {
    fn file(self) -> &'static str {
        match self {
            ColmapFile::CamerasBin => "cameras.bin",
            ColmapFile::ImagesBin => "images.bin",
            ColmapFile::ImagesTxt => "images.txt",
        }
    }
}

/// A COLMAP dataset of two configurations of two views each, one of its
/// model files mutated.
pub struct Colmap {
    dir: TempDir,
    file: ColmapFile,
    seeds: Vec<Vec<u8>>,
}

/// The seed capture's images: `(configuration/name, world-to-camera)`.
fn colmap_views() -> Vec<(String, Rigid)> {
    (0..4)
        .map(|v| {
            let a = v as f64 * 1.6;
            let eye = DVec3::new(3.0 * a.cos(), 3.0 * a.sin(), 1.0);
            let pose = Camera::look_at(intrinsics(), eye, DVec3::ZERO, DVec3::Z).world_to_camera;
            (
                format!("{}/{v:04}.png", ["closed", "open"][v as usize / 2]),
                pose,
            )
        })
        .collect()
}

fn qvec(r: &glam::DMat3) -> [f64; 4] {
    let q = glam::DQuat::from_mat3(r);
    [q.w, q.x, q.y, q.z]
}

/// `cameras.bin` with one PINHOLE and one SIMPLE_RADIAL camera, as COLMAP
/// writes it.
fn cameras_bin() -> Vec<u8> {
    let k = intrinsics();
    let mut b = Vec::new();
    b.extend(2u64.to_le_bytes());
    for (id, model, params) in [
        (1u32, 1i32, vec![k.fx, k.fy, k.cx, k.cy]),
        (2, 2, vec![k.fx, k.cx, k.cy, 0.01]),
    ] {
        b.extend(id.to_le_bytes());
        b.extend(model.to_le_bytes());
        b.extend((W as u64).to_le_bytes());
        b.extend((H as u64).to_le_bytes());
        for p in params {
            b.extend(p.to_le_bytes());
        }
    }
    b
}

/// `images.bin` of [`colmap_views`], one 2D point each.
fn images_bin() -> Vec<u8> {
    let views = colmap_views();
    let mut b = Vec::new();
    b.extend((views.len() as u64).to_le_bytes());
    for (i, (name, pose)) in views.iter().enumerate() {
        b.extend((i as u32 + 1).to_le_bytes());
        for v in qvec(&pose.rotation) {
            b.extend(v.to_le_bytes());
        }
        for v in pose.translation.to_array() {
            b.extend(v.to_le_bytes());
        }
        b.extend((i as u32 % 2 + 1).to_le_bytes());
        b.extend(name.as_bytes());
        b.push(0);
        b.extend(1u64.to_le_bytes());
        b.extend(1.5f64.to_le_bytes());
        b.extend(2.5f64.to_le_bytes());
        b.extend((-1i64).to_le_bytes());
    }
    b
}

fn images_txt() -> Vec<u8> {
    let mut s = String::from("# IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n");
    for (i, (name, pose)) in colmap_views().iter().enumerate() {
        let [w, x, y, z] = qvec(&pose.rotation);
        let t = pose.translation;
        s += &format!(
            "{} {w} {x} {y} {z} {} {} {} {} {name}\n1.5 2.5 -1\n",
            i + 1,
            t.x,
            t.y,
            t.z,
            i % 2 + 1
        );
    }
    s.into_bytes()
}

impl Colmap {
    /// The dataset on disk, with the chosen file as the seed.
    pub fn new(file: ColmapFile) -> Result<Self> {
        let dir = tempfile::tempdir()?;
        let sparse = dir.path().join("sparse/0");
        std::fs::create_dir_all(&sparse)?;
        let k = intrinsics();
        match file {
            ColmapFile::ImagesTxt => std::fs::write(
                sparse.join("cameras.txt"),
                format!(
                    "1 PINHOLE {W} {H} {} {} {} {}\n2 SIMPLE_RADIAL {W} {H} {} {} {} 0.01\n",
                    k.fx, k.fy, k.cx, k.cy, k.fx, k.cx, k.cy
                ),
            )?,
            _ => std::fs::write(sparse.join("cameras.bin"), cameras_bin())?,
        }
        if file == ColmapFile::CamerasBin {
            std::fs::write(sparse.join("images.bin"), images_bin())?;
        }
        let c = configuration("0", 4);
        for ((name, _), f) in colmap_views().iter().zip(&c.frames) {
            let p = dir.path().join("images").join(name);
            std::fs::create_dir_all(p.parent().context("image folder")?)?;
            f.image.save(&p)?;
        }
        let seed = match file {
            ColmapFile::CamerasBin => cameras_bin(),
            ColmapFile::ImagesBin => images_bin(),
            ColmapFile::ImagesTxt => images_txt(),
        };
        let t = Self {
            dir,
            file,
            seeds: vec![seed],
        };
        // The seed must read, or the campaign tests nothing.
        std::fs::write(t.path(), &t.seeds[0])?;
        screwsplat_data::read_colmap(t.dir.path()).context("reading the COLMAP seed")?;
        Ok(t)
    }

    fn path(&self) -> PathBuf {
        self.dir.path().join("sparse/0").join(self.file.file())
    }
}

impl Target for Colmap {
    fn name(&self) -> &str {
        match self.file {
            ColmapFile::CamerasBin => "COLMAP cameras.bin",
            ColmapFile::ImagesBin => "COLMAP images.bin",
            ColmapFile::ImagesTxt => "COLMAP images.txt",
        }
    }
    fn seeds(&self) -> &[Vec<u8>] {
        &self.seeds
    }
    fn syntax(&self) -> Syntax {
        Syntax::Binary
    }
    fn check(&self, input: &[u8]) -> Outcome {
        if !write(&self.path(), input) {
            return Outcome::Refused;
        }
        match read_dataset(self.dir.path()) {
            Ok(ds) => {
                if ds.capture.is_none() {
                    return Outcome::Broken("a COLMAP dataset without its normalisation".into());
                }
                check_dataset(&ds)
            }
            Err(_) => Outcome::Refused,
        }
    }
}
