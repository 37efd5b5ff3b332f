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
//! A posed model ([`model_splats`]) is turned into plain Gaussians first:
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

use crate::error::{ExportError, Result};
use screwsplat_model::{Model, PartGaussians, nearest_neighbour_log_scales};
use screwsplat_render::{Gaussians, sh_coeffs_for_degree};
use screwsplat_run::{Selection, posed_gaussians, write_atomic};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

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
            return Err(ExportError::Options(format!(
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
                return Err(ExportError::Options(format!(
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
                return Err(ExportError::Options(format!(
                    "Gaussian {i} has a non-finite parameter"
                )));
            }
            if self.quats[i].iter().all(|&v| v == 0.0) {
                return Err(ExportError::Options(format!(
                    "Gaussian {i} has a zero quaternion"
                )));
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
            .map_err(|e| ExportError::Options(format!("Gaussians to export: {e}")))?;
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
                return Err(ExportError::Options(format!(
                    "Gaussian {i} is assigned part {p}, but there are {} parts",
                    opts.n_parts
                )));
            }
            Ok(Some(p))
        };
        if let Parts::PerGaussian(v) = parts
            && v.len() != n
        {
            return Err(ExportError::Options(format!(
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
/// ([`screwsplat_model::scaled_opacity_logit`]).
fn scaled_logit(logit: f32, scale: f32) -> f32 {
    if scale == 1.0 {
        return logit;
    }
    screwsplat_model::scaled_opacity_logit(logit, scale as f64, 1.0)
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
            return Err(ExportError::Options(
                "at least one part (the base) is needed".into(),
            ));
        }
        if let Some(k) = self.sh_coeffs
            && ![1, 4, 9, 16].contains(&k)
        {
            return Err(ExportError::Options(format!(
                "{k} SH coefficients per channel; expected 1, 4, 9 or 16"
            )));
        }
        if !self.part_logit.is_finite() {
            return Err(ExportError::Options(format!(
                "part logit {} is not finite",
                self.part_logit
            )));
        }
        Ok(())
    }
}

/// The Gaussians of `selection` of `model` posed at `values` (one per
/// screw), as plain Gaussians: see the module documentation.
/// [`Selection::Whole`] gives every rendered replica (a Gaussian shared
/// between parts appears once per part, with its share of the opacity);
/// [`Selection::Part`] the hard segmentation of one part at full opacity.
pub fn model_splats(model: &Model, values: &[f64], selection: Selection) -> Result<Splats> {
    Splats::from_gaussians(&posed_gaussians(model, values, selection)?)
}

/// The file of the module documentation, in memory.
pub fn encode_ply(splats: &Splats) -> Result<Vec<u8>> {
    splats.validate()?;
    let mut header = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\n",
        splats.len()
    );
    let mut names: Vec<String> = ["x", "y", "z", "nx", "ny", "nz"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    names.extend((0..3).map(|c| format!("f_dc_{c}")));
    names.extend((0..F_REST_LEN).map(|k| format!("f_rest_{k}")));
    names.push("opacity".into());
    names.extend((0..3).map(|k| format!("scale_{k}")));
    names.extend((0..4).map(|k| format!("rot_{k}")));
    for name in &names {
        header.push_str("property float ");
        header.push_str(name);
        header.push('\n');
    }
    header.push_str("end_header\n");
    let per = names.len();
    let mut out = Vec::with_capacity(header.len() + splats.len() * per * 4);
    out.extend_from_slice(header.as_bytes());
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
        for v in &row {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    Ok(out)
}

/// Writes `splats` as the PLY file of the module documentation,
/// atomically.
pub fn write_ply(path: &Path, splats: &Splats) -> Result<()> {
    write_atomic(path, &encode_ply(splats)?)?;
    Ok(())
}

/// Writes `selection` of `model` posed at `values` ([`model_splats`]) to
/// `path`; returns the number of Gaussians written.
pub fn write_model_ply(
    path: &Path,
    model: &Model,
    values: &[f64],
    selection: Selection,
) -> Result<usize> {
    let s = model_splats(model, values, selection)?;
    write_ply(path, &s)?;
    Ok(s.len())
}

/// One file of [`write_part_plys`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PartFile {
    /// The part (0 = base, `j + 1` = moved by screw `j`).
    pub part: usize,
    /// Where it was written.
    pub path: PathBuf,
    /// Gaussians in it (0 for a part no Gaussian belongs to).
    pub gaussians: usize,
}

/// Writes one file per part of `model` posed at `values` into `dir`
/// (created when missing): `<stem>_part<p>.ply` with the hard segmentation
/// of part `p` ([`Selection::Part`]). Every part gets a file, empty ones
/// included, so file names do not depend on the fit.
/// [`import_part_plys`] reads them back into one model.
pub fn write_part_plys(
    dir: &Path,
    stem: &str,
    model: &Model,
    values: &[f64],
) -> Result<Vec<PartFile>> {
    if stem.is_empty() || stem.contains(['/', '\\']) {
        return Err(ExportError::Options(format!(
            "file stem {stem:?} must be a non-empty name without path separators"
        )));
    }
    // Check everything before the first file appears.
    let all: Vec<Splats> = (0..model.gaussians.n_parts)
        .map(|p| model_splats(model, values, Selection::Part(p)))
        .collect::<Result<_>>()?;
    crate::error::create_dir(dir)?;
    let mut out = Vec::with_capacity(all.len());
    for (part, s) in all.iter().enumerate() {
        let path = dir.join(format!("{stem}_part{part}.ply"));
        write_ply(&path, s)?;
        out.push(PartFile {
            part,
            path,
            gaussians: s.len(),
        });
    }
    Ok(out)
}

/// Reads a PLY file of Gaussians or points (see the module
/// documentation).
pub fn read_ply(path: &Path) -> Result<Splats> {
    let bytes = std::fs::read(path).map_err(|source| ExportError::Io {
        path: path.to_path_buf(),
        action: "cannot read the PLY file",
        source,
    })?;
    decode_ply(&bytes).map_err(|e| match e {
        ExportError::PlyData(message) => ExportError::Format {
            path: path.to_path_buf(),
            message,
        },
        e => e,
    })
}

/// Reads a PLY file into part-aware Gaussians
/// ([`Splats::to_part_gaussians`]).
pub fn import_ply(path: &Path, parts: &Parts, opts: &ImportOptions) -> Result<PartGaussians> {
    read_ply(path)?.to_part_gaussians(parts, opts)
}

/// Reads several PLY files into one set of part-aware Gaussians, the
/// Gaussians of each file in the part given beside it (the files of
/// [`write_part_plys`], say). With `opts.sh_coeffs` `None` the largest SH
/// count among the files is kept.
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
                ExportError::Options(message) => ExportError::Format {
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

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Encoding {
    Ascii,
    Little,
    Big,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "char" | "int8" => Self::I8,
            "uchar" | "uint8" => Self::U8,
            "short" | "int16" => Self::I16,
            "ushort" | "uint16" => Self::U16,
            "int" | "int32" => Self::I32,
            "uint" | "uint32" => Self::U32,
            "float" | "float32" => Self::F32,
            "double" | "float64" => Self::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::F64 => 8,
        }
    }

    /// The value that stands for full intensity in a colour of this type.
    fn colour_max(self) -> f64 {
        match self {
            Self::I8 => 127.0,
            Self::U8 => 255.0,
            Self::I16 => 32767.0,
            Self::U16 => 65535.0,
            Self::I32 => 2147483647.0,
            Self::U32 => 4294967295.0,
            Self::F32 | Self::F64 => 1.0,
        }
    }
}

#[derive(Debug, Clone)]
struct Property {
    name: String,
    /// `Some(count type)` for a list property.
    list: Option<Scalar>,
    scalar: Scalar,
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: usize,
    props: Vec<Property>,
}

struct Header {
    encoding: Encoding,
    elements: Vec<Element>,
    body: usize,
}

fn parse_header(bytes: &[u8]) -> std::result::Result<Header, String> {
    if !bytes.starts_with(b"ply\n") && !bytes.starts_with(b"ply\r\n") {
        return Err("not a PLY file (it does not start with `ply`)".into());
    }
    const END: &[u8] = b"end_header";
    let at = bytes
        .windows(END.len())
        .position(|w| w == END)
        .ok_or("the header has no end_header line")?;
    let mut body = at + END.len();
    if bytes.get(body) == Some(&b'\r') {
        body += 1;
    }
    if bytes.get(body) != Some(&b'\n') {
        return Err("end_header is not followed by a newline".into());
    }
    body += 1;
    let text = std::str::from_utf8(&bytes[..at]).map_err(|_| "the header is not text")?;
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    for (no, line) in text.lines().enumerate().skip(1) {
        let words: Vec<&str> = line.split_whitespace().collect();
        let bad = |what: &str| format!("header line {}: {what}: {line:?}", no + 1);
        match words.first().copied() {
            None | Some("comment") | Some("obj_info") => {}
            Some("format") => {
                encoding = Some(match words.get(1).copied() {
                    Some("ascii") => Encoding::Ascii,
                    Some("binary_little_endian") => Encoding::Little,
                    Some("binary_big_endian") => Encoding::Big,
                    _ => return Err(bad("unknown format")),
                });
            }
            Some("element") => {
                let (Some(name), Some(count), None) = (words.get(1), words.get(2), words.get(3))
                else {
                    return Err(bad("expected `element <name> <count>`"));
                };
                let count = count.parse().map_err(|_| bad("bad element count"))?;
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    props: Vec::new(),
                });
            }
            Some("property") => {
                let el = elements
                    .last_mut()
                    .ok_or_else(|| bad("property before any element"))?;
                let prop = match words[1..] {
                    ["list", count, item, name] => Property {
                        name: name.to_string(),
                        list: Some(Scalar::parse(count).ok_or_else(|| bad("unknown type"))?),
                        scalar: Scalar::parse(item).ok_or_else(|| bad("unknown type"))?,
                    },
                    [ty, name] => Property {
                        name: name.to_string(),
                        list: None,
                        scalar: Scalar::parse(ty).ok_or_else(|| bad("unknown type"))?,
                    },
                    _ => return Err(bad("expected `property <type> <name>`")),
                };
                el.props.push(prop);
            }
            Some(_) => return Err(bad("unknown header line")),
        }
    }
    Ok(Header {
        encoding: encoding.ok_or("the header has no format line")?,
        elements,
        body,
    })
}

/// Reads scalars from the body in either encoding.
struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
    encoding: Encoding,
}

impl Reader<'_> {
    fn scalar(&mut self, t: Scalar) -> Option<f64> {
        if self.encoding == Encoding::Ascii {
            let rest = &self.bytes[self.pos..];
            let start = rest.iter().position(|b| !b.is_ascii_whitespace())?;
            let len = rest[start..]
                .iter()
                .position(|b| b.is_ascii_whitespace())
                .unwrap_or(rest.len() - start);
            self.pos += start + len;
            let word = std::str::from_utf8(&rest[start..start + len]).ok()?;
            return word.parse::<f64>().ok().or_else(|| {
                // "nan"/"inf" spellings the Rust parser does not know.
                match word.to_ascii_lowercase().as_str() {
                    "-nan" | "nan(ind)" | "-nan(ind)" => Some(f64::NAN),
                    "infinity" | "+inf" => Some(f64::INFINITY),
                    _ => None,
                }
            });
        }
        let n = t.size();
        let b = self.bytes.get(self.pos..self.pos + n)?;
        self.pos += n;
        let big = self.encoding == Encoding::Big;
        macro_rules! num {
            ($ty:ty) => {{
                let a: [u8; std::mem::size_of::<$ty>()] = b.try_into().ok()?;
                (if big {
                    <$ty>::from_be_bytes(a)
                } else {
                    <$ty>::from_le_bytes(a)
                }) as f64
            }};
        }
        Some(match t {
            Scalar::I8 => num!(i8),
            Scalar::U8 => num!(u8),
            Scalar::I16 => num!(i16),
            Scalar::U16 => num!(u16),
            Scalar::I32 => num!(i32),
            Scalar::U32 => num!(u32),
            Scalar::F32 => num!(f32),
            Scalar::F64 => num!(f64),
        })
    }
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
    let find = |name: &str| el.props.iter().position(|p| p.name == name);
    if let Some(p) = el.props.iter().find(|p| p.list.is_some()) {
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
        .props
        .iter()
        .filter(|p| p.name.starts_with("f_rest_"))
        .count();
    if ![0, 9, 24, 45].contains(&rest_count) {
        return Err(format!(
            "{rest_count} f_rest properties; SH degrees 0 to 3 have 0, 9, 24 or 45"
        ));
    }
    let rest = group(&names("f_rest_", rest_count))?.unwrap_or_default();
    let colour = group(&["red", "green", "blue"].map(String::from))?.map(|v| {
        let max = el.props[v[0]].scalar.colour_max();
        (to3(v), max)
    });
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

/// Skips one row of an element that is not `vertex`.
fn skip_row(r: &mut Reader<'_>, el: &Element, row: usize) -> std::result::Result<(), String> {
    let short = || format!("the file ends in row {row} of element {}", el.name);
    for p in &el.props {
        match p.list {
            None => {
                r.scalar(p.scalar).ok_or_else(short)?;
            }
            Some(ct) => {
                let n = r.scalar(ct).ok_or_else(short)?;
                if !(n >= 0.0 && n.fract() == 0.0) {
                    return Err(format!(
                        "row {row} of element {}: bad list length {n}",
                        el.name
                    ));
                }
                for _ in 0..n as usize {
                    r.scalar(p.scalar).ok_or_else(short)?;
                }
            }
        }
    }
    Ok(())
}

/// Decodes PLY bytes (see the module documentation).
pub fn decode_ply(bytes: &[u8]) -> Result<Splats> {
    decode(bytes).map_err(ExportError::PlyData)
}

fn decode(bytes: &[u8]) -> std::result::Result<Splats, String> {
    let header = parse_header(bytes)?;
    let vi = header
        .elements
        .iter()
        .position(|e| e.name == "vertex")
        .ok_or("the file has no vertex element")?;
    let mut r = Reader {
        bytes,
        pos: header.body,
        encoding: header.encoding,
    };
    // An element without properties takes no bytes, however many rows
    // its header claims.
    for el in header.elements[..vi].iter().filter(|e| !e.props.is_empty()) {
        for row in 0..el.count {
            skip_row(&mut r, el, row)?;
        }
    }
    let el = &header.elements[vi];
    let lay = layout(el)?;
    let n = el.count;
    if header.encoding != Encoding::Ascii {
        let row: usize = el.props.iter().map(|p| p.scalar.size()).sum();
        let have = bytes.len() - r.pos;
        if row.checked_mul(n).is_none_or(|need| need > have) {
            return Err(format!(
                "{n} vertices of {row} bytes need {} bytes, but only {have} follow the header",
                row.saturating_mul(n)
            ));
        }
    }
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
    let mut row = vec![0.0f64; el.props.len()];
    for i in 0..n {
        for (k, p) in el.props.iter().enumerate() {
            row[k] = r
                .scalar(p.scalar)
                .ok_or_else(|| format!("the file ends in vertex {i} of {n} (or holds a word that is not a number there)"))?;
        }
        let get = |k: usize| -> std::result::Result<f32, String> {
            let v = row[k];
            let name = &el.props[k].name;
            if v.is_nan() {
                Err(format!("vertex {i}: {name} is NaN"))
            } else if !v.is_finite() || !(v as f32).is_finite() {
                Err(format!("vertex {i}: {name} is not finite ({v})"))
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
            return Err(format!(
                "vertex {i}: rotation rot_0..rot_3 is zero, which is no rotation"
            ));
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
    }
    if lay.scale.is_none() {
        for (ls, v) in s
            .log_scales
            .iter_mut()
            .zip(nearest_neighbour_log_scales(&s.means))
        {
            *ls = [v; 3];
        }
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::{max_diff, test_camera, test_model};
    use screwsplat_run::render_gaussians;
    use screwsplat_run::view::WHITE;

    #[test]
    fn round_trip_gives_the_same_gaussians() {
        let model = test_model();
        let zero = vec![0.0; model.screws.len()];
        let dir = tempfile::tempdir().unwrap();
        let files = write_part_plys(dir.path(), "m", &model, &zero).unwrap();
        assert_eq!(files.len(), model.gaussians.n_parts);
        assert_eq!(
            files.iter().map(|f| f.gaussians).sum::<usize>(),
            model.gaussians.len()
        );
        let back = import_part_plys(
            &files
                .iter()
                .map(|f| (f.part, f.path.clone()))
                .collect::<Vec<_>>(),
            &ImportOptions {
                n_parts: model.gaussians.n_parts,
                ..ImportOptions::default()
            },
        )
        .unwrap();
        // Files hold the parts in order; compare against the model's
        // Gaussians in the same order.
        let mut order: Vec<usize> = (0..model.gaussians.len()).collect();
        order.sort_by_key(|&i| model.dominant_part(i));
        let g = &model.gaussians;
        assert_eq!(back.len(), g.len());
        assert_eq!(back.sh_coeffs, 16);
        for (r, &i) in order.iter().enumerate() {
            assert_eq!(back.means[r], g.means[i]);
            assert_eq!(back.quats[r], g.quats[i]);
            assert_eq!(back.log_scales[r], g.log_scales[i]);
            assert_eq!(back.opacity_logits[r], g.opacity_logits[i]);
            assert_eq!(back.sh[r * 48..(r + 1) * 48], g.sh[i * 48..(i + 1) * 48]);
            assert_eq!(
                crate::testutil::argmax(back.logits(r)),
                model.dominant_part(i)
            );
        }
        // Bytes -> splats -> bytes is exact too.
        let s = read_ply(&files[1].path).unwrap();
        assert_eq!(
            decode_ply(&encode_ply(&s).unwrap()).unwrap(),
            s,
            "encode/decode"
        );
    }

    #[test]
    fn an_exported_posed_model_renders_like_the_model() {
        let model = test_model();
        let values = [0.7, 0.05];
        let cam = test_camera();
        for sel in [Selection::Whole, Selection::Part(1), Selection::Part(2)] {
            let want =
                render_gaussians(&posed_gaussians(&model, &values, sel).unwrap(), &cam, WHITE)
                    .unwrap();
            let bytes = encode_ply(&model_splats(&model, &values, sel).unwrap()).unwrap();
            let s = decode_ply(&bytes).unwrap();
            assert_eq!(s.sh_coeffs, 16);
            let got = render_gaussians(&s.to_gaussians(), &cam, WHITE).unwrap();
            let d = max_diff(&want.rgb, &got.rgb);
            assert!(d < 1e-4, "{sel}: colour differs by {d}");
            assert!(want.alpha.iter().any(|&a| a > 0.5));
        }
    }

    #[test]
    fn lower_sh_degrees_are_padded_and_read_back() {
        let mut model = test_model();
        model.sh_degree = 1;
        let s = model_splats(&model, &[0.0, 0.0], Selection::Part(0)).unwrap();
        assert_eq!(s.sh_coeffs, 4);
        let bytes = encode_ply(&s).unwrap();
        let header = String::from_utf8_lossy(&bytes[..2000]).to_string();
        assert!(header.contains("property float f_rest_44\nproperty float opacity"));
        let back = decode_ply(&bytes).unwrap();
        // Padding zeros are read as degree 3; the first 4 coefficients match.
        assert_eq!(back.sh_coeffs, 16);
        for i in 0..s.len() {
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
        let model = test_model();
        let s = model_splats(&model, &[0.0, 0.0], Selection::Part(0)).unwrap();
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
        assert!(e.contains("only 100 follow the header"), "{e}");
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
    }
}
