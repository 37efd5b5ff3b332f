//! The model file format (`.ssm`), version 4: [`save_model`] documents
//! the layout, [`load_model`] reads it back.
//!
//! Version 1 stored each screw as a normalised `(w, v)`; version 2 stores
//! the raw direction and point the optimiser works on
//! ([`crate::ScrewPrimitive`]); version 3 adds the map from raw joint
//! parameters to joint values (`angles.map`, see [`crate::AngleMap`]);
//! version 4 adds the confidence cut the fit chose (`min_confidence`) and a
//! CRC-32 of the whole file, so damaged bytes are refused rather than
//! rendered. Version 2 files are read with the map they were written with,
//! the official sigmoid; versions 2 and 3 with the default cut
//! ([`crate::ACTIVE_CONFIDENCE`]), which every fit of theirs used unless
//! told otherwise. Version 1 files are rejected rather than converted: a
//! normalised `(w, v)` does not say which raw parameters (and so which
//! optimiser trajectory) it came from.

use crate::error::ModelError;
use crate::model::Model;
use crate::params::{JointAngles, PartGaussians, Screws};
use serde::{Deserialize, Serialize};
use std::io::{self, Write};
use std::path::Path;

/// The first 16 bytes of every model file.
pub const MODEL_MAGIC: &[u8; 16] = b"SCREWSPLAT-MODEL";

/// The model format version this build writes and the newest it reads.
pub const MODEL_FORMAT_VERSION: u32 = 4;

/// The oldest version this build reads (its joint values use the official
/// sigmoid map).
const OLDEST_READ_VERSION: u32 = 2;

/// The first version with `min_confidence` and the checksum.
const CHECKSUM_VERSION: u32 = 4;

/// Bytes of the CRC-32 at the end of a version 4 file.
const CHECKSUM_LEN: usize = 4;

const FORMAT_NAME: &str = "screwsplat-model";
/// Magic, version and header length.
const PREFIX_LEN: usize = 16 + 4 + 8;

/// One tensor of the binary section, as listed in the header.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
struct ArrayInfo {
    name: String,
    dtype: String,
    shape: Vec<u64>,
}

#[derive(Debug, Serialize, Deserialize)]
struct Header {
    format: String,
    version: u32,
    n_gaussians: u64,
    sh_coeffs: u64,
    n_parts: u64,
    sh_degree: u32,
    /// Absent before version 4.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    min_confidence: Option<f32>,
    screws: Screws,
    angles: JointAngles,
    arrays: Vec<ArrayInfo>,
    #[serde(default)]
    extra: serde_json::Value,
}

/// The tensors in file order: name, values per row, bytes per value.
fn layout(sh_coeffs: usize, n_parts: usize) -> [(&'static str, usize, usize); 7] {
    [
        ("means", 3, 4),
        ("quats", 4, 4),
        ("log_scales", 3, 4),
        ("opacity_logits", 1, 4),
        ("sh", sh_coeffs.saturating_mul(3), 4),
        ("part_logits", n_parts, 4),
        ("screw_axes", 6, 8),
    ]
}

fn array_infos(n: usize, sh_coeffs: usize, n_parts: usize, n_screws: usize) -> Vec<ArrayInfo> {
    layout(sh_coeffs, n_parts)
        .iter()
        .map(|&(name, per, size)| {
            let rows = if name == "screw_axes" { n_screws } else { n };
            let mut shape = vec![rows as u64];
            match name {
                "opacity_logits" => {}
                "sh" => shape.extend([sh_coeffs as u64, 3]),
                _ => shape.push(per as u64),
            }
            ArrayInfo {
                name: name.into(),
                dtype: if size == 8 { "f64" } else { "f32" }.into(),
                shape,
            }
        })
        .collect()
}

/// Checks that do not need the per-Gaussian tensors: part count against the
/// screws, the SH layout and active degree, and the joint angles.
fn check_structure(
    sh_coeffs: usize,
    n_parts: usize,
    sh_degree: u32,
    screws: &Screws,
    angles: &JointAngles,
) -> Result<(), ModelError> {
    if n_parts != screws.len() + 1 {
        return Err(ModelError::PartCount {
            n_parts,
            expected: n_parts.saturating_sub(1),
            got: screws.len(),
        });
    }
    if ![1, 4, 9, 16].contains(&sh_coeffs) {
        return Err(ModelError::InvalidSh(format!(
            "sh_coeffs must be 1, 4, 9 or 16, not {sh_coeffs}"
        )));
    }
    let needed = (u64::from(sh_degree) + 1).pow(2);
    if needed > sh_coeffs as u64 {
        return Err(ModelError::InvalidSh(format!(
            "active degree {sh_degree} needs {needed} coefficients, {sh_coeffs} are stored"
        )));
    }
    // Checked here because JointAngles::validate multiplies without checking.
    if angles.n_configs().checked_mul(angles.n_screws()) != Some(angles.raw.len()) {
        return Err(ModelError::LengthMismatch {
            tensor: "joint angles",
            expected: angles.n_configs().saturating_mul(angles.n_screws()),
            got: angles.raw.len(),
        });
    }
    angles.validate(screws)
}

fn check_model(model: &Model) -> Result<(), ModelError> {
    let g = &model.gaussians;
    check_structure(
        g.sh_coeffs,
        g.n_parts,
        model.sh_degree,
        &model.screws,
        &model.angles,
    )?;
    g.validate()?;
    let c = model.min_confidence;
    if !(0.0..=1.0).contains(&c) {
        return Err(ModelError::InvalidThreshold {
            name: "min_confidence",
            value: c,
        });
    }
    model.screws.validate()
}

fn io_error(path: &Path, what: &str, e: &io::Error) -> ModelError {
    ModelError::Io {
        path: path.to_path_buf(),
        kind: e.kind(),
        message: format!("{what}: {e}"),
    }
}

fn format_error(path: &Path, message: impl Into<String>) -> ModelError {
    ModelError::Format {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

fn invalid(path: &Path, error: ModelError) -> ModelError {
    ModelError::InvalidModel {
        path: path.to_path_buf(),
        error: Box::new(error),
    }
}

/// Writes `model` and `extra` (any JSON: configuration names, training step,
/// RNG state...) to `path`.
///
/// The write is atomic ([`screwsplat_files::write_atomic_with`]): a reader
/// (or a crash) sees either the old file or the whole new one. A model that fails its consistency checks is
/// not written, since it could not be loaded.
///
/// # Layout
/// All integers and floats are little-endian.
///
/// | bytes | content |
/// |---|---|
/// | 16 | magic `SCREWSPLAT-MODEL` |
/// | 4 | `u32` format version (4) |
/// | 8 | `u64` header length `L` |
/// | `L` | UTF-8 JSON header |
/// | | the tensors below, back to back |
/// | 4 | `u32` CRC-32 (IEEE) of every byte before it; nothing follows |
///
/// The tensors, `n` Gaussians, `c` SH coefficients per channel, `p` parts
/// and `s` screws (`p = s + 1`):
///
/// | name | type | shape |
/// |---|---|---|
/// | `means` | f32 | `[n][3]` |
/// | `quats` | f32 | `[n][4]` (`w, x, y, z`) |
/// | `log_scales` | f32 | `[n][3]` |
/// | `opacity_logits` | f32 | `[n]` |
/// | `sh` | f32 | `[n][c][3]` |
/// | `part_logits` | f32 | `[n][p]` |
/// | `screw_axes` | f64 | `[s][6]` (raw `dir` then `point` of each screw) |
///
/// The header is an object with `"format": "screwsplat-model"`,
/// `"version": 4`, the counts `n_gaussians`, `sh_coeffs` and `n_parts`,
/// `sh_degree`, `min_confidence` (the confidence above which a screw is
/// active, [`Model::min_confidence`]), `screws` and `angles` (the serde forms of [`Screws`] and
/// [`JointAngles`]), `arrays` (the table above as `{name, dtype, shape}`
/// objects, for readers in other languages) and `extra`, any JSON the caller
/// stores with the model.
///
/// The header's screws are there to be read by people and other tools, but
/// JSON parsers need not read f64 back bit for bit, so the axes of record
/// are `screw_axes`; a loader checks that both agree. Confidences and joint
/// angles are f32, whose shortest decimal form reads back to the same f32.
pub fn save_model(path: &Path, model: &Model, extra: &serde_json::Value) -> Result<(), ModelError> {
    check_model(model).map_err(|e| invalid(path, e))?;
    let g = &model.gaussians;
    let header = Header {
        format: FORMAT_NAME.into(),
        version: MODEL_FORMAT_VERSION,
        n_gaussians: g.len() as u64,
        sh_coeffs: g.sh_coeffs as u64,
        n_parts: g.n_parts as u64,
        sh_degree: model.sh_degree,
        min_confidence: Some(model.min_confidence),
        screws: model.screws.clone(),
        angles: model.angles.clone(),
        arrays: array_infos(g.len(), g.sh_coeffs, g.n_parts, model.screws.len()),
        extra: extra.clone(),
    };
    let json = serde_json::to_vec_pretty(&header)
        .map_err(|e| format_error(path, format!("cannot encode the header: {e}")))?;
    if path.file_name().is_none() {
        return Err(format_error(path, "not a file path"));
    }
    screwsplat_files::write_atomic_with(path, |w| write_contents(w, &json, model))
        .map_err(|e| io_error(&e.path, e.action, &e.source))
}

fn write_contents(file: &mut impl Write, json: &[u8], model: &Model) -> io::Result<()> {
    let mut f = Crc32Writer {
        inner: file,
        crc: crc32fast::Hasher::new(),
    };
    write_payload(&mut f, json, model)?;
    let crc = f.crc.finalize();
    f.inner.write_all(&crc.to_le_bytes())
}

/// Passes bytes through while summing them into a CRC-32.
struct Crc32Writer<'a, W: Write> {
    inner: &'a mut W,
    crc: crc32fast::Hasher,
}

impl<W: Write> Write for Crc32Writer<'_, W> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.crc.update(&buf[..n]);
        Ok(n)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}

/// Everything before the checksum.
fn write_payload(f: &mut impl Write, json: &[u8], model: &Model) -> io::Result<()> {
    let g = &model.gaussians;
    f.write_all(MODEL_MAGIC)?;
    f.write_all(&MODEL_FORMAT_VERSION.to_le_bytes())?;
    f.write_all(&(json.len() as u64).to_le_bytes())?;
    f.write_all(json)?;
    write_f32s(f, g.means.as_flattened())?;
    write_f32s(f, g.quats.as_flattened())?;
    write_f32s(f, g.log_scales.as_flattened())?;
    write_f32s(f, &g.opacity_logits)?;
    write_f32s(f, &g.sh)?;
    write_f32s(f, &g.part_logits)?;
    let mut axes = Vec::with_capacity(model.screws.len() * 48);
    for s in &model.screws.items {
        for x in s.dir.iter().chain(&s.point) {
            axes.extend_from_slice(&x.to_le_bytes());
        }
    }
    f.write_all(&axes)
}

/// Writes in 64 KiB batches: one `write` per value would dominate.
fn write_f32s(w: &mut impl Write, xs: &[f32]) -> io::Result<()> {
    let mut buf = Vec::with_capacity(xs.len().min(1 << 14) * 4);
    for chunk in xs.chunks(1 << 14) {
        buf.clear();
        for x in chunk {
            buf.extend_from_slice(&x.to_le_bytes());
        }
        w.write_all(&buf)?;
    }
    Ok(())
}

/// Reads a model written by [`save_model`] and the `extra` JSON stored with
/// it (`null` if there was none).
///
/// Every check runs before the model is returned: magic bytes, format
/// version, header JSON, tensor lengths against the header's counts, part
/// count against the screws, joint angle kinds against the screw kinds, and
/// finiteness of every value. Errors name the file.
pub fn load_model(path: &Path) -> Result<(Model, serde_json::Value), ModelError> {
    let bytes = std::fs::read(path).map_err(|e| io_error(path, "cannot read", &e))?;
    let (header, header_end) = read_header(path, &bytes)?;
    let count = |name: &str, v: u64| {
        usize::try_from(v).map_err(|_| format_error(path, format!("{name} {v} is too large")))
    };
    let n = count("n_gaussians", header.n_gaussians)?;
    let sh_coeffs = count("sh_coeffs", header.sh_coeffs)?;
    let n_parts = count("n_parts", header.n_parts)?;
    check_structure(
        sh_coeffs,
        n_parts,
        header.sh_degree,
        &header.screws,
        &header.angles,
    )
    .map_err(|e| invalid(path, e))?;
    check_arrays(
        path,
        &header.arrays,
        n,
        sh_coeffs,
        n_parts,
        header.screws.len(),
    )?;
    let sealed = header.version >= CHECKSUM_VERSION;
    let body = if sealed {
        checked_payload(path, &bytes, header_end)?
    } else {
        &bytes[..]
    };
    let slices = tensor_slices(
        path,
        body,
        header_end,
        n,
        sh_coeffs,
        n_parts,
        header.screws.len(),
    )?;
    let f32s = |b: &[u8]| -> Vec<f32> {
        b.as_chunks::<4>()
            .0
            .iter()
            .map(|c| f32::from_le_bytes(*c))
            .collect()
    };
    let gaussians = PartGaussians {
        means: f32s(slices[0]).as_chunks::<3>().0.to_vec(),
        quats: f32s(slices[1]).as_chunks::<4>().0.to_vec(),
        log_scales: f32s(slices[2]).as_chunks::<3>().0.to_vec(),
        opacity_logits: f32s(slices[3]),
        sh: f32s(slices[4]),
        sh_coeffs,
        part_logits: f32s(slices[5]),
        n_parts,
    };
    let mut screws = header.screws;
    set_screw_axes(path, &mut screws, slices[6])?;
    let min_confidence = match (header.min_confidence, sealed) {
        (Some(c), _) => c,
        (None, false) => crate::ACTIVE_CONFIDENCE,
        (None, true) => {
            return Err(format_error(
                path,
                "the header has no `min_confidence`, which version 4 requires",
            ));
        }
    };
    let model = Model {
        gaussians,
        screws,
        angles: header.angles,
        sh_degree: header.sh_degree,
        min_confidence,
    };
    check_model(&model).map_err(|e| invalid(path, e))?;
    Ok((model, header.extra))
}

/// The bytes a version 4 file's checksum covers, after checking it.
fn checked_payload<'a>(
    path: &Path,
    bytes: &'a [u8],
    header_end: usize,
) -> Result<&'a [u8], ModelError> {
    if bytes.len() < header_end + CHECKSUM_LEN {
        return Err(format_error(
            path,
            "file truncated: no room for the checksum after the header",
        ));
    }
    let (payload, stored) = bytes.split_at(bytes.len() - CHECKSUM_LEN);
    let stored = u32::from_le_bytes(stored.try_into().expect("4 bytes"));
    let computed = crc32fast::hash(payload);
    if stored != computed {
        return Err(format_error(
            path,
            format!(
                "the file is damaged or truncated: its contents have CRC-32 {computed:08x}, \
                 but it stores {stored:08x}"
            ),
        ));
    }
    Ok(payload)
}

/// The JSON header, checked against the preamble, and where it ends.
fn read_header(path: &Path, bytes: &[u8]) -> Result<(Header, usize), ModelError> {
    let (version, header_len) = read_prefix(path, bytes)?;
    let header_end = PREFIX_LEN
        .checked_add(header_len)
        .filter(|&end| end <= bytes.len())
        .ok_or_else(|| {
            format_error(
                path,
                format!(
                    "file truncated: the header needs {header_len} bytes, only {} remain",
                    bytes.len() - PREFIX_LEN
                ),
            )
        })?;
    let text = &bytes[PREFIX_LEN..header_end];
    let header: Header = serde_json::from_slice(text)
        .map_err(|e| format_error(path, format!("invalid JSON header: {e}")))?;
    if header.format != FORMAT_NAME {
        return Err(format_error(
            path,
            format!(
                "header format is {:?}, expected {FORMAT_NAME:?}",
                header.format
            ),
        ));
    }
    if header.version != version {
        return Err(format_error(
            path,
            format!(
                "header says version {} but the file starts as version {version}",
                header.version
            ),
        ));
    }
    if version >= 3 {
        // From version 3 on the map is recorded; its serde default (the
        // official map, for version 2) must not stand in for a lost field.
        let raw: serde_json::Value = serde_json::from_slice(text)
            .map_err(|e| format_error(path, format!("invalid JSON header: {e}")))?;
        if raw["angles"].get("map").is_none() {
            return Err(format_error(
                path,
                "the header's angles have no `map` (linear or sigmoid), which version 3 requires",
            ));
        }
    }
    Ok((header, header_end))
}

/// Refuses a header whose array table does not match its counts.
fn check_arrays(
    path: &Path,
    arrays: &[ArrayInfo],
    n: usize,
    sh_coeffs: usize,
    n_parts: usize,
    n_screws: usize,
) -> Result<(), ModelError> {
    let expected = array_infos(n, sh_coeffs, n_parts, n_screws);
    if arrays == expected {
        return Ok(());
    }
    let names = |a: &[ArrayInfo]| {
        a.iter()
            .map(|i| format!("{} {} {:?}", i.name, i.dtype, i.shape))
            .collect::<Vec<_>>()
            .join(", ")
    };
    Err(format_error(
        path,
        format!(
            "header lists the arrays [{}], but its counts need [{}]",
            names(arrays),
            names(&expected)
        ),
    ))
}

/// The bytes of every tensor, in [`layout`] order. All are sliced before
/// any is decoded, so a short file is reported before anything large is
/// allocated.
fn tensor_slices<'a>(
    path: &Path,
    bytes: &'a [u8],
    header_end: usize,
    n: usize,
    sh_coeffs: usize,
    n_parts: usize,
    n_screws: usize,
) -> Result<Vec<&'a [u8]>, ModelError> {
    let mut rest = &bytes[header_end..];
    let mut offset = header_end;
    let mut slices = Vec::with_capacity(7);
    for (name, per, size) in layout(sh_coeffs, n_parts) {
        let rows = if name == "screw_axes" { n_screws } else { n };
        let need = rows
            .checked_mul(per)
            .and_then(|v| v.checked_mul(size))
            .ok_or_else(|| format_error(path, format!("tensor `{name}` is impossibly large")))?;
        if need > rest.len() {
            return Err(format_error(
                path,
                format!(
                    "file truncated: tensor `{name}` needs {need} bytes at offset {offset}, only {} remain",
                    rest.len()
                ),
            ));
        }
        let (here, tail) = rest.split_at(need);
        slices.push(here);
        rest = tail;
        offset += need;
    }
    if !rest.is_empty() {
        return Err(format_error(
            path,
            format!(
                "{} unexpected bytes after the last tensor at offset {offset}",
                rest.len()
            ),
        ));
    }
    Ok(slices)
}

/// Sets each screw's raw axis to tensor `screw_axes`, after checking that
/// the header's copy agrees with it.
fn set_screw_axes(path: &Path, screws: &mut Screws, axes: &[u8]) -> Result<(), ModelError> {
    let axes: Vec<f64> = axes
        .as_chunks::<8>()
        .0
        .iter()
        .map(|c| f64::from_le_bytes(*c))
        .collect();
    for (j, (s, a)) in screws
        .items
        .iter_mut()
        .zip(axes.chunks_exact(6))
        .enumerate()
    {
        let near = |x: f64, y: f64| {
            // JSON parsers may be a few ulp off; NaN is reported by validate.
            !(x.is_finite() && y.is_finite())
                || (x - y).abs() <= 1e-12 * x.abs().max(y.abs()) + f64::MIN_POSITIVE
        };
        let from_header = s.dir.iter().chain(&s.point);
        if !from_header.zip(a).all(|(&x, &y)| near(x, y)) {
            return Err(format_error(
                path,
                format!("screw {j}: the header's axis disagrees with tensor `screw_axes`"),
            ));
        }
        s.dir.copy_from_slice(&a[..3]);
        s.point.copy_from_slice(&a[3..]);
    }
    Ok(())
}

/// Checks magic and version; returns the version and the header length.
fn read_prefix(path: &Path, bytes: &[u8]) -> Result<(u32, usize), ModelError> {
    let head = &bytes[..bytes.len().min(16)];
    if head != &MODEL_MAGIC[..head.len()] || bytes.is_empty() {
        return Err(format_error(
            path,
            "not a screwsplat model file (it does not start with `SCREWSPLAT-MODEL`)",
        ));
    }
    if bytes.len() < PREFIX_LEN {
        return Err(format_error(
            path,
            format!(
                "file truncated: {} bytes, shorter than the {PREFIX_LEN}-byte preamble",
                bytes.len()
            ),
        ));
    }
    let version = u32::from_le_bytes([bytes[16], bytes[17], bytes[18], bytes[19]]);
    if version > MODEL_FORMAT_VERSION {
        return Err(format_error(
            path,
            format!(
                "model format version {version} is newer than this build reads \
                 (version {MODEL_FORMAT_VERSION}); use a newer screwsplat"
            ),
        ));
    }
    if version == 1 {
        return Err(format_error(
            path,
            format!(
                "model format version 1 stores screws as normalised (w, v) axes, which this \
                 build no longer reads (it reads version {MODEL_FORMAT_VERSION}, with the raw \
                 direction and point of each screw); fit the model again"
            ),
        ));
    }
    if version < OLDEST_READ_VERSION {
        return Err(format_error(
            path,
            format!(
                "unsupported model format version {version} (this build reads versions \
                 {OLDEST_READ_VERSION} to {MODEL_FORMAT_VERSION})"
            ),
        ));
    }
    let mut len = [0u8; 8];
    len.copy_from_slice(&bytes[20..28]);
    let len = usize::try_from(u64::from_le_bytes(len))
        .map_err(|_| format_error(path, "header length does not fit in memory"))?;
    Ok((version, len))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn sample_model() -> Model {
        let mut m = Model::init(300, 0.5, 2, 1, 4, 16, 11);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let g = &mut m.gaussians;
        for x in g.sh.iter_mut().chain(&mut g.part_logits) {
            *x = rng.random_range(-3.0..3.0);
        }
        for q in &mut g.quats {
            *q = [0, 1, 2, 3].map(|_| rng.random_range(-1.0..1.0));
        }
        // Values that text formats tend to mangle.
        g.means[0] = [-0.0, f32::MIN_POSITIVE / 8.0, f32::MAX];
        g.opacity_logits[1] = 1.0e-38;
        for s in &mut m.screws.items {
            s.gamma_logit = rng.random_range(-5.0..5.0);
            s.dir[0] += 1.0 / 3.0;
            s.point[2] = 0.1 + 0.2;
        }
        // Short-decimal f64s that are not exactly representable.
        m.screws.items[0].dir = [7.791208540302708e-10, 3.750409752103114e-8, 0.7];
        m.screws.items[2].fixed_confidence = true;
        for k in 0..m.n_configs() {
            for j in 0..m.screws.len() {
                m.angles.set_angle(k, j, rng.random_range(-0.25..0.25));
            }
        }
        m.sh_degree = 2;
        m
    }

    /// Every float of the model as bits, so -0.0 and 0.0 differ.
    fn bits(m: &Model) -> (Vec<u32>, Vec<u64>) {
        let g = &m.gaussians;
        let f: Vec<u32> = g
            .means
            .as_flattened()
            .iter()
            .chain(g.quats.as_flattened())
            .chain(g.log_scales.as_flattened())
            .chain(&g.opacity_logits)
            .chain(&g.sh)
            .chain(&g.part_logits)
            .chain(&m.angles.raw)
            .chain(m.screws.items.iter().map(|s| &s.gamma_logit))
            .map(|x| x.to_bits())
            .collect();
        let d = m
            .screws
            .items
            .iter()
            .flat_map(|s| s.dir.iter().chain(&s.point))
            .map(|x| x.to_bits())
            .collect();
        (f, d)
    }

    fn saved(dir: &tempfile::TempDir) -> (std::path::PathBuf, Model) {
        let path = dir.path().join("model.ssm");
        let m = sample_model();
        save_model(&path, &m, &serde_json::Value::Null).unwrap();
        (path, m)
    }

    fn header_len(bytes: &[u8]) -> usize {
        u64::from_le_bytes(bytes[20..28].try_into().unwrap()) as usize
    }

    /// Stores the right checksum in a version 4 file's bytes, as a tool
    /// that edits a file on purpose would.
    fn reseal(bytes: &mut [u8]) {
        let n = bytes.len() - CHECKSUM_LEN;
        let crc = crc32fast::hash(&bytes[..n]);
        bytes[n..].copy_from_slice(&crc.to_le_bytes());
    }

    /// Rewrites the header of the version 4 file at `path` with `edit`,
    /// resealing it.
    fn edit_header(path: &Path, edit: impl FnOnce(&mut serde_json::Value)) {
        let mut out = rewritten(&std::fs::read(path).unwrap(), edit);
        reseal(&mut out);
        std::fs::write(path, out).unwrap();
    }

    /// The bytes with their header rewritten by `edit`, the rest as it was.
    fn rewritten(bytes: &[u8], edit: impl FnOnce(&mut serde_json::Value)) -> Vec<u8> {
        let hl = header_len(bytes);
        let mut h: serde_json::Value =
            serde_json::from_slice(&bytes[PREFIX_LEN..PREFIX_LEN + hl]).unwrap();
        edit(&mut h);
        let json = serde_json::to_vec(&h).unwrap();
        let mut out = bytes[..20].to_vec();
        out.extend_from_slice(&(json.len() as u64).to_le_bytes());
        out.extend_from_slice(&json);
        out.extend_from_slice(&bytes[PREFIX_LEN + hl..]);
        out
    }

    /// Rewrites the version 4 file at `path` as the `version` (2 or 3)
    /// file the same model had: no checksum, no `min_confidence`, and for
    /// version 2 no angle map.
    fn downgrade(path: &Path, version: u32) {
        let bytes = std::fs::read(path).unwrap();
        let mut out = rewritten(&bytes[..bytes.len() - CHECKSUM_LEN], |h| {
            h["version"] = version.into();
            h.as_object_mut().unwrap().remove("min_confidence");
            if version == 2 {
                h["angles"].as_object_mut().unwrap().remove("map");
            }
        });
        out[16..20].copy_from_slice(&version.to_le_bytes());
        std::fs::write(path, out).unwrap();
    }

    fn message(e: &ModelError) -> String {
        e.to_string()
    }

    #[test]
    fn round_trip_is_bit_exact() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("model.ssm");
        let m = sample_model();
        let extra = serde_json::json!({
            "configurations": ["closed", "open"],
            "step": 1234,
            "rng": [1u64, 2, u64::MAX],
        });
        save_model(&path, &m, &extra).unwrap();
        let (back, extra_back) = load_model(&path).unwrap();
        assert_eq!(back, m);
        assert_eq!(bits(&back), bits(&m));
        assert_eq!(back.angles.kinds(), m.angles.kinds());
        assert_eq!(back.n_configs(), 4);
        assert_eq!(extra_back, extra);
        // The header is plain JSON a person can read.
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[..16], MODEL_MAGIC);
        let h: serde_json::Value =
            serde_json::from_slice(&bytes[PREFIX_LEN..PREFIX_LEN + header_len(&bytes)]).unwrap();
        assert_eq!(h["format"], "screwsplat-model");
        assert_eq!(h["version"], 4);
        assert_eq!(h["min_confidence"], 0.1);
        assert_eq!(h["angles"]["map"], "linear");
        assert_eq!(h["n_gaussians"], 300);
        assert_eq!(h["arrays"][4]["shape"], serde_json::json!([300, 16, 3]));
    }

    #[test]
    fn empty_model_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("empty.ssm");
        let m = Model::init(0, 0.5, 0, 0, 1, 1, 0);
        save_model(&path, &m, &serde_json::Value::Null).unwrap();
        let (back, extra) = load_model(&path).unwrap();
        assert_eq!(back, m);
        assert!(extra.is_null());
    }

    #[test]
    fn write_is_atomic_and_replaces() {
        let dir = tempfile::tempdir().unwrap();
        let (path, _) = saved(&dir);
        let small = Model::init(10, 0.5, 1, 0, 2, 1, 5);
        save_model(&path, &small, &serde_json::json!({"step": 2})).unwrap();
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("model.ssm")]);
        assert_eq!(load_model(&path).unwrap().0, small);
    }

    #[test]
    fn invalid_model_is_not_written() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.ssm");
        let mut m = sample_model();
        m.gaussians.sh[100] = f32::NAN;
        let e = save_model(&path, &m, &serde_json::Value::Null).unwrap_err();
        assert!(matches!(e, ModelError::InvalidModel { .. }), "{e}");
        assert!(!path.exists());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
        let e = save_model(dir.path(), &sample_model(), &serde_json::Value::Null).unwrap_err();
        assert!(matches!(e, ModelError::Io { .. }), "{e}");
    }

    #[test]
    fn missing_file_is_an_io_error() {
        let dir = tempfile::tempdir().unwrap();
        let e = load_model(&dir.path().join("nope.ssm")).unwrap_err();
        match e {
            ModelError::Io { kind, .. } => assert_eq!(kind, io::ErrorKind::NotFound),
            e => panic!("{e}"),
        }
    }

    #[test]
    fn bad_magic() {
        let dir = tempfile::tempdir().unwrap();
        for (name, bytes) in [
            (
                "png",
                b"\x89PNG\r\n\x1a\n0000000000000000000000000000".to_vec(),
            ),
            ("empty", Vec::new()),
        ] {
            let path = dir.path().join(name);
            std::fs::write(&path, bytes).unwrap();
            let e = load_model(&path).unwrap_err();
            assert!(matches!(e, ModelError::Format { .. }));
            assert!(message(&e).contains("not a screwsplat model file"), "{e}");
        }
    }

    #[test]
    fn newer_version() {
        let dir = tempfile::tempdir().unwrap();
        let (path, _) = saved(&dir);
        let mut bytes = std::fs::read(&path).unwrap();
        bytes[16..20].copy_from_slice(&7u32.to_le_bytes());
        std::fs::write(&path, bytes).unwrap();
        let msg = message(&load_model(&path).unwrap_err());
        assert!(
            msg.contains("version 7") && msg.contains("version 4"),
            "{msg}"
        );
    }

    #[test]
    fn version_2_reads_with_the_official_map_and_version_3_needs_one() {
        let dir = tempfile::tempdir().unwrap();
        let (path, m) = saved(&dir);
        downgrade(&path, 2);
        let (back, _) = load_model(&path).unwrap();
        assert_eq!(back.angles.map(), crate::AngleMap::Sigmoid);
        assert_eq!(back.angles.raw, m.angles.raw);
        assert_eq!(back.min_confidence, crate::ACTIVE_CONFIDENCE);
        // The same header as version 3 is refused: the map was lost.
        let mut bytes = rewritten(&std::fs::read(&path).unwrap(), |h| h["version"] = 3.into());
        bytes[16..20].copy_from_slice(&3u32.to_le_bytes());
        std::fs::write(&path, &bytes).unwrap();
        let msg = message(&load_model(&path).unwrap_err());
        assert!(msg.contains("`map`"), "{msg}");
    }

    #[test]
    fn version_3_reads_with_the_default_cut_and_version_4_keeps_its_own() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("model.ssm");
        let mut m = sample_model();
        m.min_confidence = 0.05;
        save_model(&path, &m, &serde_json::Value::Null).unwrap();
        assert_eq!(load_model(&path).unwrap().0, m);
        downgrade(&path, 3);
        let (back, _) = load_model(&path).unwrap();
        assert_eq!(back.min_confidence, crate::ACTIVE_CONFIDENCE);
        assert_eq!(back.gaussians, m.gaussians);
        // Version 4 must say which cut it was fitted with.
        save_model(&path, &m, &serde_json::Value::Null).unwrap();
        edit_header(&path, |h| {
            h.as_object_mut().unwrap().remove("min_confidence");
        });
        let msg = message(&load_model(&path).unwrap_err());
        assert!(msg.contains("no `min_confidence`"), "{msg}");
        // A cut outside [0, 1] is neither written nor read.
        m.min_confidence = 1.5;
        let e = save_model(&path, &m, &serde_json::Value::Null).unwrap_err();
        assert!(
            message(&e).contains("threshold `min_confidence` is 1.5"),
            "{e}"
        );
        m.min_confidence = 0.05;
        save_model(&path, &m, &serde_json::Value::Null).unwrap();
        edit_header(&path, |h| h["min_confidence"] = (-1.0).into());
        let msg = message(&load_model(&path).unwrap_err());
        assert!(msg.contains("is -1"), "{msg}");
    }

    #[test]
    fn a_flipped_byte_anywhere_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let (path, _) = saved(&dir);
        let clean = std::fs::read(&path).unwrap();
        let data = PREFIX_LEN + header_len(&clean);
        // In the tensors, where no other check could see it, and in the
        // checksum itself.
        for at in [data + 17, data + (clean.len() - data) / 2, clean.len() - 1] {
            let mut bytes = clean.clone();
            bytes[at] ^= 0x10;
            std::fs::write(&path, &bytes).unwrap();
            let msg = message(&load_model(&path).unwrap_err());
            assert!(
                msg.contains("model.ssm") && msg.contains("damaged") && msg.contains("CRC-32"),
                "byte {at}: {msg}"
            );
        }
    }

    #[test]
    fn version_1_is_rejected_with_the_reason() {
        let dir = tempfile::tempdir().unwrap();
        let (path, _) = saved(&dir);
        let mut bytes = std::fs::read(&path).unwrap();
        bytes[16..20].copy_from_slice(&1u32.to_le_bytes());
        std::fs::write(&path, bytes).unwrap();
        let e = load_model(&path).unwrap_err();
        assert!(matches!(e, ModelError::Format { .. }), "{e}");
        let msg = message(&e);
        assert!(
            msg.contains("version 1") && msg.contains("(w, v)") && msg.contains("version 4"),
            "{msg}"
        );
    }

    #[test]
    fn truncated_file() {
        let dir = tempfile::tempdir().unwrap();
        let (path, _) = saved(&dir);
        let bytes = std::fs::read(&path).unwrap();
        let hl = header_len(&bytes);
        for cut in [
            bytes.len() - 1,
            PREFIX_LEN + hl + 100,
            PREFIX_LEN + 10,
            20,
            10,
        ] {
            std::fs::write(&path, &bytes[..cut]).unwrap();
            let msg = message(&load_model(&path).unwrap_err());
            assert!(msg.contains("truncated"), "cut at {cut}: {msg}");
        }
        let mut long = bytes.clone();
        long.push(0);
        std::fs::write(&path, long).unwrap();
        let msg = message(&load_model(&path).unwrap_err());
        assert!(msg.contains("damaged or truncated"), "{msg}");
    }

    #[test]
    fn non_finite_value_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let (path, m) = saved(&dir);
        let clean = std::fs::read(&path).unwrap();
        let n = m.gaussians.len();
        let data = PREFIX_LEN + header_len(&clean);
        // Offset of `sh` (after means, quats, log_scales, opacity_logits).
        let sh = data + n * (3 + 4 + 3 + 1) * 4;
        let entry = 5 * 48 + 7;
        let mut bytes = clean.clone();
        bytes[sh + entry * 4..sh + entry * 4 + 4].copy_from_slice(&f32::NAN.to_le_bytes());
        reseal(&mut bytes);
        std::fs::write(&path, &bytes).unwrap();
        let e = load_model(&path).unwrap_err();
        let ModelError::InvalidModel { error, .. } = &e else {
            panic!("{e}")
        };
        assert_eq!(
            **error,
            ModelError::NonFinite {
                tensor: "sh",
                index: 5
            }
        );
        assert!(message(&e).contains("`sh`"));
        // An infinite screw axis (the last tensor).
        let mut bytes = clean;
        let at = bytes.len() - CHECKSUM_LEN - 8;
        bytes[at..at + 8].copy_from_slice(&f64::INFINITY.to_le_bytes());
        reseal(&mut bytes);
        std::fs::write(&path, &bytes).unwrap();
        let e = load_model(&path).unwrap_err();
        assert!(
            message(&e).contains("`screws`") && message(&e).contains("entry 2"),
            "{e}"
        );
    }

    #[test]
    fn inconsistent_header() {
        let dir = tempfile::tempdir().unwrap();
        let (path, _) = saved(&dir);
        let clean = std::fs::read(&path).unwrap();
        let restore = || std::fs::write(&path, &clean).unwrap();

        // One screw fewer than the parts need.
        edit_header(&path, |h| {
            h["screws"]["items"].as_array_mut().unwrap().pop();
        });
        let e = load_model(&path).unwrap_err();
        let ModelError::InvalidModel { error, .. } = &e else {
            panic!("{e}")
        };
        assert!(
            matches!(
                **error,
                ModelError::PartCount {
                    n_parts: 4,
                    got: 2,
                    ..
                }
            ),
            "{e}"
        );

        // Angles for other kinds of screws.
        restore();
        edit_header(&path, |h| h["angles"]["kinds"][0] = "prismatic".into());
        let e = load_model(&path).unwrap_err();
        assert!(message(&e).contains("joint angles do not match"), "{e}");

        // Angle table of the wrong size, with a count that would overflow.
        restore();
        edit_header(&path, |h| h["angles"]["n_configs"] = u64::MAX.into());
        assert!(message(&load_model(&path).unwrap_err()).contains("joint angles"));

        // A hand-edited axis that the binary section does not hold.
        restore();
        edit_header(&path, |h| h["screws"]["items"][1]["dir"][0] = 0.5.into());
        let msg = message(&load_model(&path).unwrap_err());
        assert!(
            msg.contains("screw 1") && msg.contains("disagrees"),
            "{msg}"
        );

        // Counts that do not match the data.
        restore();
        edit_header(&path, |h| h["n_gaussians"] = 299.into());
        assert!(message(&load_model(&path).unwrap_err()).contains("arrays"));
        restore();
        edit_header(&path, |h| h["sh_coeffs"] = 5.into());
        assert!(message(&load_model(&path).unwrap_err()).contains("sh_coeffs"));
        restore();
        edit_header(&path, |h| h["sh_degree"] = 4.into());
        assert!(message(&load_model(&path).unwrap_err()).contains("active degree 4"));

        // Wrong format name and version field.
        restore();
        edit_header(&path, |h| h["format"] = "other".into());
        assert!(message(&load_model(&path).unwrap_err()).contains("\"other\""));
        restore();
        edit_header(&path, |h| h["version"] = 2.into());
        assert!(message(&load_model(&path).unwrap_err()).contains("header says version 2"));
    }

    #[test]
    fn malformed_header_json_reports_position() {
        let dir = tempfile::tempdir().unwrap();
        let (path, _) = saved(&dir);
        let mut bytes = std::fs::read(&path).unwrap();
        // Break the JSON on its second line (the header is pretty-printed).
        let nl = bytes[PREFIX_LEN..]
            .iter()
            .position(|&b| b == b'\n')
            .unwrap();
        bytes[PREFIX_LEN + nl + 3] = b'#';
        std::fs::write(&path, &bytes).unwrap();
        let msg = message(&load_model(&path).unwrap_err());
        assert!(
            msg.contains("invalid JSON header") && msg.contains("line 2"),
            "{msg}"
        );
        // A header length past the end of the file.
        bytes[20..28].copy_from_slice(&u64::MAX.to_le_bytes());
        std::fs::write(&path, &bytes).unwrap();
        assert!(load_model(&path).is_err());
    }
}
