//! Gaussians as PLY files in the layout of the original 3D Gaussian
//! Splatting code, which 3DGS viewers and tools open, and the way back into
//! a model's part-aware Gaussians.
//!
//! # Written files
//! Binary little endian, one `vertex` element with these `float`
//! properties in this order (62 per Gaussian):
//!
//! `x y z nx ny nz f_dc_0 f_dc_1 f_dc_2 f_rest_0 .. f_rest_44 opacity
//! scale_0 scale_1 scale_2 rot_0 rot_1 rot_2 rot_3`
//!
//! - `nx ny nz` are 0 (3DGS writes them and never reads them);
//! - `f_dc_c` is the degree-0 SH coefficient of channel `c` (colour is
//!   `SH + 0.5`, so `f_dc = (rgb - 0.5) / 0.2820948`);
//! - `f_rest` is channel-major as 3DGS writes it: `f_rest_0 .. f_rest_14`
//!   are coefficients 1..15 of red, `f_rest_15 .. f_rest_29` of green,
//!   `f_rest_30 .. f_rest_44` of blue. A model below SH degree 3 has its
//!   missing coefficients written as zeros, so the file always has 45
//!   (that is what 3DGS viewers expect, and zeros render identically);
//! - `opacity` is the logit (before the sigmoid), `scale_i` the natural
//!   log of the standard deviation, `rot` the quaternion `w x y z`, not
//!   necessarily unit.
//!
//! Posed model Gaussians ([`Splats::from_gaussians`]) are made plain first:
//! a replica's opacity multiplier (its part probability times its screw's
//! confidence) is folded into its opacity logit, and the SH coefficients of
//! a rotated part are rotated with it, because a plain 3DGS renderer knows
//! neither and must draw the same picture.
//!
//! # Read files
//! [`read_ply`] accepts these files and those of other 3DGS tools and
//! point clouds: ascii, binary little or big endian; properties in any
//! order and of any scalar type; other elements before or after `vertex`;
//! `f_rest` with 0, 9, 24 or 45 entries (SH degree 0 to 3). Only `x y z`
//! are required; what is missing gets the 3DGS initialisation:
//! `f_dc` from `red green blue` (integer types scaled by their maximum)
//! or grey, opacity 0.1, isotropic scales from the nearest-neighbour
//! distances, identity rotations. Non-finite values and zero quaternions
//! are errors naming the vertex.

use crate::error::ModelError;
use crate::{PartGaussians, nearest_neighbour_log_scales};
use screwsplat_math::CaptureFrame;
use screwsplat_ply::{Element, Encoding, Header, Property, Reader, Scalar, Writer};
use screwsplat_render::{Gaussians, sh_coeffs_for_degree};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

type Result<T> = std::result::Result<T, ModelError>;

fn invalid(message: impl Into<String>) -> ModelError {
    ModelError::InvalidSplats(message.into())
}

/// The degree-0 SH basis constant: colour `= SH_C0 * f_dc + 0.5`.
pub use screwsplat_render::SH_C0;

/// `f_rest` entries of a written file: 15 coefficients of SH degree 3 for
/// each of three channels.
pub const F_REST_LEN: usize = 45;

/// Opacity given to Gaussians of files without one (the 3DGS
/// initialisation).
pub const DEFAULT_OPACITY: f32 = 0.1;

/// Plain 3D Gaussians, as a 3DGS renderer draws them: no parts, no opacity
/// multipliers, no SH frames.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Splats {
    /// Centres.
    pub means: Vec<[f32; 3]>,
    /// Rotations `(w, x, y, z)`, not necessarily unit.
    pub quats: Vec<[f32; 4]>,
    /// Log standard deviations along the local axes.
    pub log_scales: Vec<[f32; 3]>,
    /// Opacity before the sigmoid.
    pub opacity_logits: Vec<f32>,
    /// SH coefficients `[gaussian][coefficient][channel]`.
    pub sh: Vec<f32>,
    /// SH coefficients per channel (1, 4, 9 or 16).
    pub sh_coeffs: usize,
}

impl Splats {
    /// Gaussians seeded at coloured points (colours in `[0, 1]`), as 3DGS
    /// starts from a structure-from-motion model: opacity
    /// [`DEFAULT_OPACITY`], isotropic scales from the nearest-neighbour
    /// distances, identity rotations, SH degree 0.
    pub fn from_points(points: &[([f32; 3], [f32; 3])]) -> Result<Self> {
        if points.is_empty() {
            return Err(invalid("no points to start from"));
        }
        let means: Vec<[f32; 3]> = points.iter().map(|p| p.0).collect();
        let log_scales = nearest_neighbour_log_scales(&means)
            .into_iter()
            .map(|v| [v; 3])
            .collect();
        let s = Self {
            quats: vec![[1.0, 0.0, 0.0, 0.0]; means.len()],
            log_scales,
            opacity_logits: vec![(DEFAULT_OPACITY / (1.0 - DEFAULT_OPACITY)).ln(); means.len()],
            sh: points
                .iter()
                .flat_map(|p| p.1.map(|c| (c - 0.5) / SH_C0))
                .collect(),
            sh_coeffs: 1,
            means,
        };
        s.validate()?;
        Ok(s)
    }

    /// Number of Gaussians.
    pub fn len(&self) -> usize {
        self.means.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.means.is_empty()
    }

    /// Checks shapes, finiteness and non-zero quaternions, naming the first
    /// bad Gaussian.
    pub fn validate(&self) -> Result<()> {
        let n = self.len();
        if ![1, 4, 9, 16].contains(&self.sh_coeffs) {
            return Err(invalid(format!(
                "{} SH coefficients per channel; expected 1, 4, 9 or 16",
                self.sh_coeffs
            )));
        }
        for (what, got, want) in [
            ("quats", self.quats.len(), n),
            ("log_scales", self.log_scales.len(), n),
            ("opacity_logits", self.opacity_logits.len(), n),
            ("sh", self.sh.len(), n * self.sh_coeffs * 3),
        ] {
            if got != want {
                return Err(invalid(format!(
                    "Gaussians: `{what}` has {got} entries, {want} expected for {n} Gaussians"
                )));
            }
        }
        let stride = self.sh_coeffs * 3;
        for i in 0..n {
            let finite = self.means[i].iter().all(|v| v.is_finite())
                && self.quats[i].iter().all(|v| v.is_finite())
                && self.log_scales[i].iter().all(|v| v.is_finite())
                && self.opacity_logits[i].is_finite()
                && self.sh[i * stride..(i + 1) * stride]
                    .iter()
                    .all(|v| v.is_finite());
            if !finite {
                return Err(invalid(format!("Gaussian {i} has a non-finite parameter")));
            }
            if self.quats[i].iter().all(|&v| v == 0.0) {
                return Err(invalid(format!("Gaussian {i} has a zero quaternion")));
            }
        }
        Ok(())
    }

    /// Plain Gaussians drawing what the rasterizer draws for `g`: opacity
    /// multipliers folded into the logits, SH coefficients rotated into the
    /// world frame where `g` has SH frames, and only the coefficients of
    /// the active SH degree kept. Labels are dropped.
    pub fn from_gaussians(g: &Gaussians) -> Result<Self> {
        g.validate()
            .map_err(|e| invalid(format!("Gaussians to export: {e}")))?;
        let n = g.len();
        let active = sh_coeffs_for_degree(g.sh_degree).min(g.sh_coeffs);
        let stride_in = g.sh_coeffs * 3;
        let mut out = Self {
            means: g.means.clone(),
            quats: g.quats.clone(),
            log_scales: g.log_scales.clone(),
            opacity_logits: g.opacity_logits.clone(),
            sh: Vec::with_capacity(n * active * 3),
            sh_coeffs: active,
        };
        for i in 0..n {
            out.sh
                .extend_from_slice(&g.sh[i * stride_in..i * stride_in + active * 3]);
        }
        if let Some(scale) = &g.opacity_scale {
            for (l, &s) in out.opacity_logits.iter_mut().zip(scale) {
                *l = scaled_logit(*l, s);
            }
        }
        if let (Some(frames), true) = (&g.sh_frame, active > 1) {
            // Every Gaussian of a part shares its part's rotation, so a
            // handful of rotations cover the whole model.
            let mut cache: HashMap<[u32; 9], screwsplat_render::ShRotation> = HashMap::new();
            for (i, f) in frames.iter().enumerate() {
                let rot = cache
                    .entry(f.map(f32::to_bits))
                    .or_insert_with(|| screwsplat_render::ShRotation::for_frame(f));
                rot.apply(&mut out.sh[i * active * 3..(i + 1) * active * 3], active);
            }
        }
        Ok(out)
    }

    /// The same Gaussians in a capture's frame and units, undoing a
    /// reader's normalisation ([`CaptureFrame`]): centres mapped back,
    /// rotations and SH turned with the frame, scales divided by its scale.
    /// A camera of the capture sees them as the matching scene camera saw
    /// these.
    pub fn into_capture(&self, c: &CaptureFrame) -> Splats {
        let back = c.rotation.transpose();
        let q_back = glam::DQuat::from_mat3(&back);
        let ln_scale = c.scale.ln() as f32;
        let mut out = self.clone();
        for m in &mut out.means {
            *m = c
                .point_from(glam::DVec3::from_array(m.map(f64::from)))
                .as_vec3()
                .to_array();
        }
        for q in &mut out.quats {
            let [w, x, y, z] = q.map(f64::from);
            let r = q_back * glam::DQuat::from_xyzw(x, y, z, w);
            *q = [r.w as f32, r.x as f32, r.y as f32, r.z as f32];
        }
        for s in &mut out.log_scales {
            *s = s.map(|v| v - ln_scale);
        }
        if self.sh_coeffs > 1 {
            // The frame that takes scene directions to capture ones, row-major.
            let f = c.rotation.to_cols_array().map(|v| v as f32);
            let rot = screwsplat_render::ShRotation::for_frame(&f);
            let n = self.sh_coeffs * 3;
            for sh in out.sh.chunks_exact_mut(n) {
                rot.apply(sh, self.sh_coeffs);
            }
        }
        out
    }

    /// The same Gaussians for the rasterizer, with every stored SH
    /// coefficient active.
    pub fn to_gaussians(&self) -> Gaussians {
        let degree = match self.sh_coeffs {
            16 => 3,
            9 => 2,
            4 => 1,
            _ => 0,
        };
        Gaussians {
            means: self.means.clone(),
            quats: self.quats.clone(),
            log_scales: self.log_scales.clone(),
            opacity_logits: self.opacity_logits.clone(),
            sh: self.sh.clone(),
            sh_coeffs: self.sh_coeffs,
            sh_degree: degree,
            ..Gaussians::default()
        }
    }

    /// Part-aware Gaussians for a model or a fit to start from: every
    /// Gaussian gets the part `parts` says, with the logit
    /// `opts.part_logit` for that part and 0 for the others ([`Parts::Uniform`]
    /// gives all zeros), and `opts.sh_coeffs` coefficients per channel
    /// (extra ones are dropped, missing ones are zero).
    pub fn to_part_gaussians(&self, parts: &Parts, opts: &ImportOptions) -> Result<PartGaussians> {
        self.validate()?;
        opts.check()?;
        let n = self.len();
        let sh_out = opts.sh_coeffs.unwrap_or(self.sh_coeffs);
        let part_of = |i: usize| -> Result<Option<usize>> {
            let p = match parts {
                Parts::Uniform => return Ok(None),
                Parts::Part(p) => *p,
                Parts::PerGaussian(v) => v[i],
            };
            if p >= opts.n_parts {
                return Err(invalid(format!(
                    "Gaussian {i} is assigned part {p}, but there are {} parts",
                    opts.n_parts
                )));
            }
            Ok(Some(p))
        };
        if let Parts::PerGaussian(v) = parts
            && v.len() != n
        {
            return Err(invalid(format!(
                "{} part indices given for {n} Gaussians",
                v.len()
            )));
        }
        let mut out = PartGaussians::empty(sh_out, opts.n_parts);
        let (stride_in, keep) = (self.sh_coeffs * 3, sh_out.min(self.sh_coeffs) * 3);
        let mut sh = vec![0.0f32; sh_out * 3];
        let mut logits = vec![0.0f32; opts.n_parts];
        for i in 0..n {
            sh.fill(0.0);
            sh[..keep].copy_from_slice(&self.sh[i * stride_in..i * stride_in + keep]);
            logits.fill(0.0);
            if let Some(p) = part_of(i)? {
                logits[p] = opts.part_logit;
            }
            out.push(
                self.means[i],
                self.quats[i],
                self.log_scales[i],
                self.opacity_logits[i],
                &sh,
                &logits,
            );
        }
        Ok(out)
    }
}

/// `logit(sigmoid(logit) * scale)`, unchanged for `scale == 1`
/// ([`crate::scaled_opacity_logit`]).
fn scaled_logit(logit: f32, scale: f32) -> f32 {
    if scale == 1.0 {
        return logit;
    }
    crate::scaled_opacity_logit(logit, scale as f64, 1.0)
}

/// Which part imported Gaussians belong to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Parts {
    /// Uniform part probabilities (all logits 0), as the paper initialises
    /// a fit.
    Uniform,
    /// All in this part (0 = the base).
    Part(usize),
    /// One part per Gaussian, in file order.
    PerGaussian(Vec<usize>),
}

/// How imported Gaussians become part-aware.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImportOptions {
    /// Parts per Gaussian: the model's screws + 1.
    pub n_parts: usize,
    /// SH coefficients per channel to store (1, 4, 9 or 16); `None` keeps
    /// those of the file.
    pub sh_coeffs: Option<usize>,
    /// Logit of the assigned part (the others get 0); 10 makes it all but
    /// certain among up to 17 parts (probability above 0.999).
    pub part_logit: f32,
}

impl Default for ImportOptions {
    /// One part (the base), the file's SH coefficients, part logit 10.
    fn default() -> Self {
        Self {
            n_parts: 1,
            sh_coeffs: None,
            part_logit: 10.0,
        }
    }
}

impl ImportOptions {
    fn check(&self) -> Result<()> {
        if self.n_parts == 0 {
            return Err(invalid("at least one part (the base) is needed"));
        }
        if let Some(k) = self.sh_coeffs
            && ![1, 4, 9, 16].contains(&k)
        {
            return Err(invalid(format!(
                "{k} SH coefficients per channel; expected 1, 4, 9 or 16"
            )));
        }
        if !self.part_logit.is_finite() {
            return Err(invalid(format!(
                "part logit {} is not finite",
                self.part_logit
            )));
        }
        Ok(())
    }
}

/// Names of the properties of a written file, in order.
fn written_names() -> Vec<String> {
    let mut names: Vec<String> = ["x", "y", "z", "nx", "ny", "nz"].map(String::from).to_vec();
    names.extend((0..3).map(|c| format!("f_dc_{c}")));
    names.extend((0..F_REST_LEN).map(|k| format!("f_rest_{k}")));
    names.push("opacity".into());
    names.extend((0..3).map(|k| format!("scale_{k}")));
    names.extend((0..4).map(|k| format!("rot_{k}")));
    names
}

/// The file of the module documentation, in memory.
pub fn encode_ply(splats: &Splats) -> Result<Vec<u8>> {
    splats.validate()?;
    let names = written_names();
    let per = names.len();
    let props = names
        .into_iter()
        .map(|n| Property::scalar(Scalar::F32, n))
        .collect();
    let mut w = Writer::new(Header::new(
        Encoding::BinaryLittleEndian,
        vec![Element::new("vertex", splats.len(), props)],
    ));
    let k = splats.sh_coeffs;
    let rest_per_channel = F_REST_LEN / 3;
    let mut row = vec![0.0f32; per];
    for i in 0..splats.len() {
        row.fill(0.0);
        row[..3].copy_from_slice(&splats.means[i]);
        let sh = &splats.sh[i * k * 3..(i + 1) * k * 3];
        row[6..9].copy_from_slice(&sh[..3]);
        for coeff in 1..k {
            for c in 0..3 {
                row[9 + c * rest_per_channel + coeff - 1] = sh[coeff * 3 + c];
            }
        }
        let o = 9 + F_REST_LEN;
        row[o] = splats.opacity_logits[i];
        row[o + 1..o + 4].copy_from_slice(&splats.log_scales[i]);
        row[o + 4..o + 8].copy_from_slice(&splats.quats[i]);
        for &v in &row {
            w.push(v as f64).map_err(|e| invalid(e.to_string()))?;
        }
    }
    w.finish().map_err(|e| invalid(e.to_string()))
}

/// Writes `splats` as the PLY file of the module documentation,
/// atomically.
pub fn write_ply(path: &Path, splats: &Splats) -> Result<()> {
    screwsplat_files::write_atomic(path, &encode_ply(splats)?).map_err(|e| ModelError::Io {
        path: e.path.clone(),
        kind: e.source.kind(),
        message: format!("{}: {}", e.action, e.source),
    })
}

/// Reads a PLY file of Gaussians or points (see the module
/// documentation).
pub fn read_ply(path: &Path) -> Result<Splats> {
    let bytes = std::fs::read(path).map_err(|e| ModelError::Io {
        path: path.to_path_buf(),
        kind: e.kind(),
        message: format!("cannot read the PLY file: {e}"),
    })?;
    decode(&bytes).map_err(|message| ModelError::Format {
        path: path.to_path_buf(),
        message,
    })
}

/// Reads a PLY file into part-aware Gaussians
/// ([`Splats::to_part_gaussians`]).
pub fn import_ply(path: &Path, parts: &Parts, opts: &ImportOptions) -> Result<PartGaussians> {
    read_ply(path)?.to_part_gaussians(parts, opts)
}

/// Reads several PLY files into one set of part-aware Gaussians, the
/// Gaussians of each file in the part given beside it (the one-file-per-part
/// export, say). With `opts.sh_coeffs` `None` the largest SH count among
/// the files is kept.
pub fn import_part_plys(files: &[(usize, PathBuf)], opts: &ImportOptions) -> Result<PartGaussians> {
    opts.check()?;
    let read: Vec<(usize, Splats)> = files
        .iter()
        .map(|(p, path)| Ok((*p, read_ply(path)?)))
        .collect::<Result<_>>()?;
    let sh = opts
        .sh_coeffs
        .unwrap_or_else(|| read.iter().map(|(_, s)| s.sh_coeffs).max().unwrap_or(1));
    let one = ImportOptions {
        sh_coeffs: Some(sh),
        ..*opts
    };
    let mut out = PartGaussians::empty(sh, opts.n_parts);
    for ((part, s), (_, path)) in read.iter().zip(files) {
        let g = s
            .to_part_gaussians(&Parts::Part(*part), &one)
            .map_err(|e| match e {
                ModelError::InvalidSplats(message) => ModelError::Format {
                    path: path.clone(),
                    message,
                },
                e => e,
            })?;
        out.means.extend_from_slice(&g.means);
        out.quats.extend_from_slice(&g.quats);
        out.log_scales.extend_from_slice(&g.log_scales);
        out.opacity_logits.extend_from_slice(&g.opacity_logits);
        out.sh.extend_from_slice(&g.sh);
        out.part_logits.extend_from_slice(&g.part_logits);
    }
    Ok(out)
}

// ---------------------------------------------------------------------
// Reading.

/// The value that stands for full intensity in a colour of type `t`.
fn colour_max(t: Scalar) -> f64 {
    t.integer_range().map_or(1.0, |(_, hi)| hi)
}

/// Where each quantity sits in a vertex row.
struct Layout {
    xyz: [usize; 3],
    dc: Option<[usize; 3]>,
    rest: Vec<usize>,
    opacity: Option<usize>,
    scale: Option<[usize; 3]>,
    rot: Option<[usize; 4]>,
    colour: Option<([usize; 3], f64)>,
}

fn layout(el: &Element) -> std::result::Result<Layout, String> {
    let find = |name: &str| el.property(name);
    if let Some(p) = el.properties.iter().find(|p| p.list.is_some()) {
        return Err(format!(
            "vertex property {} is a list; Gaussians have scalar properties only",
            p.name
        ));
    }
    let group = |names: &[String]| -> std::result::Result<Option<Vec<usize>>, String> {
        let found: Vec<Option<usize>> = names.iter().map(|n| find(n)).collect();
        if found.iter().all(Option::is_none) {
            return Ok(None);
        }
        if let Some(k) = found.iter().position(Option::is_none) {
            let have: Vec<&str> = names
                .iter()
                .zip(&found)
                .filter(|(_, f)| f.is_some())
                .map(|(n, _)| n.as_str())
                .collect();
            return Err(format!(
                "vertex has {} but not {}",
                have.join(", "),
                names[k]
            ));
        }
        Ok(Some(found.into_iter().flatten().collect()))
    };
    let names = |prefix: &str, n: usize| -> Vec<String> {
        (0..n).map(|k| format!("{prefix}{k}")).collect()
    };
    let to3 = |v: Vec<usize>| [v[0], v[1], v[2]];
    let xyz = group(&["x", "y", "z"].map(String::from))?.ok_or("vertex has no x, y, z position")?;
    let rest_count = el
        .properties
        .iter()
        .filter(|p| p.name.starts_with("f_rest_"))
        .count();
    if ![0, 9, 24, 45].contains(&rest_count) {
        return Err(format!(
            "{rest_count} f_rest properties; SH degrees 0 to 3 have 0, 9, 24 or 45"
        ));
    }
    let rest = group(&names("f_rest_", rest_count))?.unwrap_or_default();
    let colour = group(&["red", "green", "blue"].map(String::from))?
        .map(|v| (to3(v.clone()), colour_max(el.properties[v[0]].scalar)));
    Ok(Layout {
        xyz: to3(xyz),
        dc: group(&names("f_dc_", 3))?.map(to3),
        rest,
        opacity: find("opacity"),
        scale: group(&names("scale_", 3))?.map(to3),
        rot: group(&names("rot_", 4))?.map(|v| [v[0], v[1], v[2], v[3]]),
        colour,
    })
}

/// Decodes PLY bytes (see the module documentation).
pub fn decode_ply(bytes: &[u8]) -> Result<Splats> {
    decode(bytes).map_err(ModelError::Ply)
}

fn decode(bytes: &[u8]) -> std::result::Result<Splats, String> {
    let mut reader = Reader::new(bytes).map_err(|e| e.to_string())?;
    let el = reader
        .header()
        .element("vertex")
        .ok_or("the file has no vertex element")?
        .clone();
    let lay = layout(&el)?;
    let n = el.count;
    let sh_coeffs = 1 + lay.rest.len() / 3;
    // An ascii count is not checked against the size up front; cap the
    // reservation so a lying header cannot exhaust memory.
    let cap = n.min(bytes.len() / 2);
    let mut s = Splats {
        means: Vec::with_capacity(cap),
        quats: Vec::with_capacity(cap),
        log_scales: Vec::with_capacity(cap),
        opacity_logits: Vec::with_capacity(cap),
        sh: Vec::with_capacity(cap * sh_coeffs * 3),
        sh_coeffs,
    };
    let default_opacity = (DEFAULT_OPACITY / (1.0 - DEFAULT_OPACITY)).ln();
    let rest_per_channel = lay.rest.len() / 3;
    reader
        .read("vertex", |row| {
            let get = |k: usize| -> std::result::Result<f32, String> {
                let v = row.get(k);
                let name = &el.properties[k].name;
                if v.is_nan() {
                    Err(format!("{name} is NaN"))
                } else if !v.is_finite() || !(v as f32).is_finite() {
                    Err(format!("{name} is not finite ({v})"))
                } else {
                    Ok(v as f32)
                }
            };
            s.means
                .push([get(lay.xyz[0])?, get(lay.xyz[1])?, get(lay.xyz[2])?]);
            let quat = match lay.rot {
                Some(q) => [get(q[0])?, get(q[1])?, get(q[2])?, get(q[3])?],
                None => [1.0, 0.0, 0.0, 0.0],
            };
            if quat.iter().all(|&v| v == 0.0) {
                return Err("rotation rot_0..rot_3 is zero, which is no rotation".into());
            }
            s.quats.push(quat);
            s.log_scales.push(match lay.scale {
                Some(k) => [get(k[0])?, get(k[1])?, get(k[2])?],
                None => [0.0; 3], // filled in from neighbours below
            });
            s.opacity_logits.push(match lay.opacity {
                Some(k) => get(k)?,
                None => default_opacity,
            });
            let dc = match (lay.dc, lay.colour) {
                (Some(k), _) => [get(k[0])?, get(k[1])?, get(k[2])?],
                (None, Some((k, max))) => {
                    let mut dc = [0.0f32; 3];
                    for (d, &kk) in dc.iter_mut().zip(&k) {
                        *d = ((get(kk)? as f64 / max - 0.5) / SH_C0 as f64) as f32;
                    }
                    dc
                }
                (None, None) => [0.0; 3],
            };
            s.sh.extend_from_slice(&dc);
            for coeff in 1..sh_coeffs {
                for c in 0..3 {
                    s.sh.push(get(lay.rest[c * rest_per_channel + coeff - 1])?);
                }
            }
            Ok(())
        })
        .map_err(|e| e.to_string())?;
    if lay.scale.is_none() {
        for (ls, v) in s
            .log_scales
            .iter_mut()
            .zip(nearest_neighbour_log_scales(&s.means))
        {
            *ls = [v; 3];
        }
    }
    // Finite inputs can still give non-finite derived values (neighbour
    // distances that overflow): nothing unusable leaves the decoder.
    s.validate().map_err(|e| match lay.scale {
        Some(_) => e.to_string(),
        None => format!("{e} (its scales are derived from neighbour distances)"),
    })?;
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splats_in_the_capture_frame_render_as_the_capture_camera_sees_them() {
        use screwsplat_math::{Camera, Intrinsics};
        use screwsplat_render::{CpuBackend, RasterBackend, RasterConfig};
        let n = 40;
        let mut s = Splats {
            sh_coeffs: 9,
            ..Default::default()
        };
        for i in 0..n {
            let a = i as f32 * 0.37;
            s.means
                .push([0.2 * a.cos(), 0.2 * a.sin(), 0.1 * (a * 1.3).sin()]);
            s.quats.push([1.0, 0.1 * a.sin(), 0.2, -0.1 * a.cos()]);
            s.log_scales.push([-3.5, -3.0 + 0.1 * a.sin(), -3.8]);
            s.opacity_logits.push(1.0);
            for k in 0..27 {
                s.sh.push(0.3 * ((i * 27 + k) as f32 * 0.71).sin());
            }
        }
        let c = CaptureFrame {
            scale: 0.4,
            rotation: glam::DMat3::from_rotation_x(1.1) * glam::DMat3::from_rotation_y(-0.5),
            centre: glam::DVec3::new(1.0, -2.0, 0.3),
        };
        let k = Intrinsics {
            fx: 60.0,
            fy: 60.0,
            cx: 24.0,
            cy: 18.0,
            width: 48,
            height: 36,
        };
        let scene_cam = Camera::look_at(
            k,
            glam::DVec3::new(0.7, 0.5, 0.4),
            glam::DVec3::ZERO,
            glam::DVec3::Z,
        );
        // The capture camera that the reader would have turned into it.
        let w2c = scene_cam.world_to_camera;
        let r = w2c.rotation * c.rotation;
        let capture_cam = Camera::new(
            k,
            screwsplat_math::Rigid::new(r, w2c.translation / c.scale - r * c.centre),
        );
        let cfg = RasterConfig::default();
        let a = CpuBackend
            .forward(&s.to_gaussians(), &scene_cam, &cfg)
            .unwrap()
            .images
            .rgb;
        let b = CpuBackend
            .forward(&s.into_capture(&c).to_gaussians(), &capture_cam, &cfg)
            .unwrap()
            .images
            .rgb;
        let diff = a
            .iter()
            .zip(&b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f32::max);
        assert!(a.iter().any(|v| *v < 0.99), "the splats are in view");
        assert!(diff < 2e-3, "largest difference {diff}");
    }

    #[test]
    fn points_seed_gaussians_as_a_point_cloud_file_does() {
        let pts = [
            ([0.0, 0.0, 0.0], [1.0, 0.5, 0.0]),
            ([0.1, 0.0, 0.0], [0.0, 0.0, 1.0]),
        ];
        let s = Splats::from_points(&pts).unwrap();
        let ply = b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n\
            property float z\nproperty float red\nproperty float green\nproperty float blue\n\
            end_header\n0 0 0 1 0.5 0\n0.1 0 0 0 0 1\n";
        let from_file = decode_ply(ply).unwrap();
        assert_eq!(s.means, from_file.means);
        assert_eq!(s.log_scales, from_file.log_scales);
        assert_eq!(s.opacity_logits, from_file.opacity_logits);
        for (a, b) in s.sh.iter().zip(&from_file.sh) {
            assert!((a - b).abs() < 1e-6);
        }
        assert!(Splats::from_points(&[]).is_err());
        assert!(Splats::from_points(&[([f32::NAN, 0.0, 0.0], [0.0; 3])]).is_err());
    }

    /// `n` Gaussians with every parameter distinct and SH degree 3.
    fn splats(n: usize) -> Splats {
        let f = |i: usize, k: usize| (((i * 31 + k * 7) % 19) as f32 - 9.0) * 0.05;
        Splats {
            means: (0..n).map(|i| [f(i, 0), f(i, 1), f(i, 2)]).collect(),
            quats: (0..n).map(|i| [1.0, f(i, 3), f(i, 4), f(i, 5)]).collect(),
            log_scales: (0..n)
                .map(|i| [f(i, 6) - 4.0, -4.0, f(i, 8) - 3.0])
                .collect(),
            opacity_logits: (0..n).map(|i| f(i, 9) * 4.0).collect(),
            sh: (0..n * 48).map(|k| f(k / 48, k % 48 + 10)).collect(),
            sh_coeffs: 16,
        }
    }

    #[test]
    fn bytes_round_trip_exactly_in_the_3dgs_layout() {
        let s = splats(7);
        let bytes = encode_ply(&s).unwrap();
        assert_eq!(decode_ply(&bytes).unwrap(), s);
        let header = String::from_utf8_lossy(&bytes[..bytes.len() - 7 * 62 * 4]).to_string();
        let names: Vec<&str> = header
            .lines()
            .filter_map(|l| l.strip_prefix("property float "))
            .collect();
        assert_eq!(names.len(), 62);
        assert_eq!(
            names[..9],
            [
                "x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"
            ]
        );
        assert_eq!(
            names[54..],
            [
                "opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"
            ]
        );
        // Channel-major f_rest: red's coefficient 1 is f_rest_0, green's f_rest_15.
        let body = &bytes[bytes.len() - 7 * 62 * 4..];
        let at = |k: usize| f32::from_le_bytes(body[4 * k..4 * k + 4].try_into().unwrap());
        assert_eq!(at(9), s.sh[3]);
        assert_eq!(at(9 + 15), s.sh[4]);
    }

    #[test]
    fn lower_degrees_are_padded_and_read_back_as_degree_three() {
        let mut s = splats(3);
        s.sh = (0..3)
            .flat_map(|i| s.sh[i * 48..i * 48 + 12].to_vec())
            .collect();
        s.sh_coeffs = 4;
        let back = decode_ply(&encode_ply(&s).unwrap()).unwrap();
        assert_eq!(back.sh_coeffs, 16);
        for i in 0..3 {
            assert_eq!(back.sh[i * 48..i * 48 + 12], s.sh[i * 12..(i + 1) * 12]);
            assert!(back.sh[i * 48 + 12..(i + 1) * 48].iter().all(|&v| v == 0.0));
        }
    }

    #[test]
    fn other_tools_files_are_read() {
        // Shuffled properties, ascii, degree 1, a face element first.
        let text = "ply\nformat ascii 1.0\ncomment from elsewhere\nelement face 1\n\
            property list uchar int vertex_indices\nelement vertex 2\n\
            property float rot_1\nproperty float rot_2\nproperty float rot_3\nproperty float rot_0\n\
            property double z\nproperty float y\nproperty float x\n\
            property float scale_0\nproperty float scale_1\nproperty float scale_2\n\
            property float opacity\nproperty float f_dc_0\nproperty float f_dc_1\nproperty float f_dc_2\n"
            .to_string()
            + &(0..9).map(|k| format!("property float f_rest_{k}\n")).collect::<String>()
            + "end_header\n3 0 1 2\n"
            + "0 0 0 1  3 2 1  -4 -5 -6  0.5  0.1 0.2 0.3  1 2 3 4 5 6 7 8 9\n"
            + "0.5 0 0 0.5  1 1 1  -4 -4 -4  -1  0 0 0  0 0 0 0 0 0 0 0 0\n";
        let s = decode_ply(text.as_bytes()).unwrap();
        assert_eq!(s.len(), 2);
        assert_eq!(s.means[0], [1.0, 2.0, 3.0]);
        assert_eq!(s.quats[0], [1.0, 0.0, 0.0, 0.0]);
        assert_eq!(s.quats[1], [0.5, 0.5, 0.0, 0.0]);
        assert_eq!(s.log_scales[0], [-4.0, -5.0, -6.0]);
        assert_eq!(s.sh_coeffs, 4);
        // Channel-major f_rest: red 1, 2, 3; green 4, 5, 6; blue 7, 8, 9.
        assert_eq!(
            s.sh[..12],
            [0.1, 0.2, 0.3, 1.0, 4.0, 7.0, 2.0, 5.0, 8.0, 3.0, 6.0, 9.0]
        );
        // A bare coloured point cloud, binary big endian.
        let mut b = b"ply\nformat binary_big_endian 1.0\nelement vertex 3\nproperty float x\n\
            property float y\nproperty float z\nproperty uchar red\nproperty uchar green\n\
            property uchar blue\nend_header\n"
            .to_vec();
        for (i, rgb) in [[255u8, 0, 128], [0, 0, 0], [10, 20, 30]]
            .iter()
            .enumerate()
        {
            for v in [i as f32 * 0.01, 0.0, 0.0] {
                b.extend_from_slice(&v.to_be_bytes());
            }
            b.extend_from_slice(rgb);
        }
        let s = decode_ply(&b).unwrap();
        assert_eq!(s.sh_coeffs, 1);
        assert!((SH_C0 * s.sh[0] + 0.5 - 1.0).abs() < 1e-6);
        assert!((SH_C0 * s.sh[2] + 0.5 - 128.0 / 255.0).abs() < 1e-6);
        assert!((1.0 / (1.0 + (-s.opacity_logits[0]).exp()) - 0.1).abs() < 1e-6);
        // Neighbours 1 cm apart on a line.
        assert!(s.log_scales[1][0].exp() > 0.005 && s.log_scales[1][0].exp() < 0.02);
        let g = s
            .to_part_gaussians(
                &Parts::Part(0),
                &ImportOptions {
                    n_parts: 3,
                    sh_coeffs: Some(16),
                    ..ImportOptions::default()
                },
            )
            .unwrap();
        g.validate().unwrap();
        assert_eq!((g.n_parts, g.sh_coeffs, g.len()), (3, 16, 3));
        assert_eq!(g.logits(2), [10.0, 0.0, 0.0]);
    }

    #[test]
    fn bad_files_are_errors_naming_the_place() {
        let s = splats(4);
        let mut bytes = encode_ply(&s).unwrap();
        let body = bytes.len() - s.len() * 62 * 4;
        // Vertex 2's y.
        let at = body + 2 * 62 * 4 + 4;
        bytes[at..at + 4].copy_from_slice(&f32::NAN.to_le_bytes());
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad.ply");
        std::fs::write(&p, &bytes).unwrap();
        let e = read_ply(&p).unwrap_err().to_string();
        assert!(
            e.contains("bad.ply") && e.contains("vertex 2: y is NaN"),
            "{e}"
        );
        let e = decode_ply(&bytes[..body + 100]).unwrap_err().to_string();
        assert!(e.contains("only 100 bytes follow the header"), "{e}");
        let ascii =
            b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n\
            property float z\nend_header\n0 0 0\n1 nan 0\n";
        let e = decode_ply(ascii).unwrap_err().to_string();
        assert!(e.contains("vertex 1: y is NaN"), "{e}");
        let e = decode_ply(
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("has x but not y"), "{e}");
        let e = decode_ply(b"solid stl").unwrap_err().to_string();
        assert!(e.contains("not a PLY file"), "{e}");
        let e = read_ply(&dir.path().join("none.ply"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("none.ply: cannot read"), "{e}");
        let e = s
            .to_part_gaussians(&Parts::Part(4), &ImportOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("assigned part 4, but there are 1 parts"), "{e}");
        // Importing per part names the file whose part does not exist.
        let good = dir.path().join("good.ply");
        write_ply(&good, &s).unwrap();
        let e = import_part_plys(&[(0, good.clone()), (3, good)], &ImportOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("good.ply: Gaussian 0 is assigned part 3"), "{e}");
    }
}
