//! A fitted model's Gaussians as 3DGS PLY files, posed at any joint
//! values, whole or one part per file. The file layout, and the way back
//! into part-aware Gaussians, live with the model
//! ([`screwsplat_model::splats`]).

use crate::error::{ExportError, Result};
use screwsplat_math::CaptureFrame;
use screwsplat_model::Model;
use screwsplat_model::splats::{Splats, write_ply};
use screwsplat_run::{Selection, posed_gaussians};
use std::path::{Path, PathBuf};

/// The Gaussians of `selection` of `model` posed at `values` (one per
/// screw), as plain Gaussians ([`Splats::from_gaussians`]).
/// [`Selection::Whole`] gives every rendered replica (a Gaussian shared
/// between parts appears once per part, with its share of the opacity);
/// [`Selection::Part`] the hard segmentation of one part at full opacity.
pub fn model_splats(model: &Model, values: &[f64], selection: Selection) -> Result<Splats> {
    Ok(Splats::from_gaussians(&posed_gaussians(
        model, values, selection,
    )?)?)
}

/// Writes `selection` of `model` posed at `values` ([`model_splats`]) to
/// `path`, in the capture's frame where `capture` is given
/// ([`Splats::into_capture`]); returns the number of Gaussians written.
pub fn write_model_ply(
    path: &Path,
    model: &Model,
    values: &[f64],
    selection: Selection,
    capture: Option<&CaptureFrame>,
) -> Result<usize> {
    let mut s = model_splats(model, values, selection)?;
    if let Some(c) = capture {
        s = s.into_capture(c);
    }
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
/// [`screwsplat_model::splats::import_part_plys`] reads them back into one
/// model.
pub fn write_part_plys(
    dir: &Path,
    stem: &str,
    model: &Model,
    values: &[f64],
    capture: Option<&CaptureFrame>,
) -> Result<Vec<PartFile>> {
    if stem.is_empty() || stem.contains(['/', '\\']) {
        return Err(ExportError::Options(format!(
            "file stem {stem:?} must be a non-empty name without path separators"
        )));
    }
    // Check everything before the first file appears.
    let all: Vec<Splats> = (0..model.gaussians.n_parts)
        .map(|p| {
            let s = model_splats(model, values, Selection::Part(p))?;
            Ok(match capture {
                Some(c) => s.into_capture(c),
                None => s,
            })
        })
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::{max_diff, test_camera, test_model};
    use screwsplat_model::splats::{
        ImportOptions, decode_ply, encode_ply, import_part_plys, read_ply,
    };
    use screwsplat_run::render_gaussians;
    use screwsplat_run::view::WHITE;

    #[test]
    fn round_trip_gives_the_same_gaussians() {
        let model = test_model();
        let zero = vec![0.0; model.screws.len()];
        let dir = tempfile::tempdir().unwrap();
        let files = write_part_plys(dir.path(), "m", &model, &zero, None).unwrap();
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
        let back = decode_ply(&encode_ply(&s).unwrap()).unwrap();
        // Padding zeros are read as degree 3; the first 4 coefficients match.
        assert_eq!(back.sh_coeffs, 16);
        for i in 0..s.len() {
            assert_eq!(back.sh[i * 48..i * 48 + 12], s.sh[i * 12..(i + 1) * 12]);
            assert!(back.sh[i * 48 + 12..(i + 1) * 48].iter().all(|&v| v == 0.0));
        }
    }
}
