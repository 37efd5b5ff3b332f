//! The optimiser-state file of a checkpoint (`checkpoint.opt`): the Adam
//! moments and step counts of a [`ModelOptimizer`] and the densification
//! statistics, in a compact binary format.

use crate::adam::{ModelOptimizer, Moments, StepCounts};
use crate::densify::DensifyStats;
use crate::schedule::LearningRates;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Why an optimiser state file could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum StateError {
    /// The file could not be read or written.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// The file is not an optimiser state this version wrote.
    #[error("not a valid optimiser state: {0}")]
    Format(String),
}

/// First bytes of an optimiser state file (format version 2: screw moments
/// for the raw direction and point).
const STATE_MAGIC: &[u8; 8] = b"SSOPT\0\x02\0";

/// Version 1 held screw moments for the normalised `(w, v)`.
const STATE_MAGIC_V1: &[u8; 8] = b"SSOPT\0\x01\0";

/// What the state file's JSON header holds; the arrays follow it.
#[derive(Serialize, Deserialize)]
struct StateHeader {
    lr: LearningRates,
    steps: StepCounts,
    sh_stride: usize,
    n_parts: usize,
    /// Length of every array, in the order written.
    lens: Vec<usize>,
}

/// Writes the optimiser state and the densification statistics to `path`
/// (atomically: a temporary file, then a rename). The format is an 8-byte
/// magic, a little-endian `u64` header length, a JSON header, then the raw
/// little-endian arrays; it is compact for millions of Gaussians.
pub fn save_state(
    path: &Path,
    opt: &ModelOptimizer,
    stats: &DensifyStats,
) -> Result<(), StateError> {
    let f32s: [&[f32]; 16] = [
        &opt.means.m,
        &opt.means.v,
        &opt.quats.m,
        &opt.quats.v,
        &opt.log_scales.m,
        &opt.log_scales.v,
        &opt.opacity.m,
        &opt.opacity.v,
        &opt.sh.m,
        &opt.sh.v,
        &opt.part_logits.m,
        &opt.part_logits.v,
        &opt.gamma.m,
        &opt.gamma.v,
        &opt.angles.m,
        &opt.angles.v,
    ];
    let f64s: [&[f64]; 4] = [
        &opt.screw_dir.m,
        &opt.screw_dir.v,
        &opt.screw_point.m,
        &opt.screw_point.v,
    ];
    let mut lens: Vec<usize> = f32s.iter().map(|a| a.len()).collect();
    lens.extend(f64s.iter().map(|a| a.len()));
    lens.extend([
        stats.grad_accum().len(),
        stats.denom().len(),
        stats.max_radii().len(),
    ]);
    let header = serde_json::to_vec(&StateHeader {
        lr: opt.lr,
        steps: opt.steps.clone(),
        sh_stride: opt.sh_stride,
        n_parts: opt.n_parts,
        lens,
    })
    .map_err(|e| StateError::Format(e.to_string()))?;
    let data: usize = f32s.iter().map(|a| a.len() * 4).sum::<usize>()
        + f64s.iter().map(|a| a.len() * 8).sum::<usize>()
        + stats.len() * 12;
    let mut out = Vec::with_capacity(16 + header.len() + data);
    out.extend_from_slice(STATE_MAGIC);
    out.extend_from_slice(&(header.len() as u64).to_le_bytes());
    out.extend_from_slice(&header);
    for a in f32s {
        a.iter()
            .for_each(|x| out.extend_from_slice(&x.to_le_bytes()));
    }
    for a in f64s {
        a.iter()
            .for_each(|x| out.extend_from_slice(&x.to_le_bytes()));
    }
    stats
        .grad_accum()
        .iter()
        .for_each(|x| out.extend_from_slice(&x.to_le_bytes()));
    stats
        .denom()
        .iter()
        .for_each(|x| out.extend_from_slice(&x.to_le_bytes()));
    stats
        .max_radii()
        .iter()
        .for_each(|x| out.extend_from_slice(&x.to_le_bytes()));
    screwsplat_files::write_atomic(path, &out)
        .map_err(|e| std::io::Error::new(e.source.kind(), e))?;
    Ok(())
}

/// Reads a file written by [`save_state`].
pub fn load_state(path: &Path) -> Result<(ModelOptimizer, DensifyStats), StateError> {
    let bytes = std::fs::read(path)?;
    let bad = |m: &str| StateError::Format(m.to_string());
    if bytes.len() >= 8 && &bytes[..8] == STATE_MAGIC_V1 {
        return Err(bad(
            "optimiser state version 1 holds moments of normalised (w, v) screws, \
             which this build no longer reads; fit the model again",
        ));
    }
    if bytes.len() < 16 || &bytes[..8] != STATE_MAGIC {
        return Err(bad("wrong magic number"));
    }
    let hlen = u64::from_le_bytes(bytes[8..16].try_into().expect("8 bytes")) as usize;
    let hend = 16usize
        .checked_add(hlen)
        .filter(|&e| e <= bytes.len())
        .ok_or_else(|| bad("truncated header"))?;
    let h: StateHeader =
        serde_json::from_slice(&bytes[16..hend]).map_err(|e| StateError::Format(e.to_string()))?;
    if h.lens.len() != 23 {
        return Err(bad("unexpected array count"));
    }
    let mut at = hend;
    let mut take = |len: usize, size: usize| -> Result<&[u8], StateError> {
        let end = len
            .checked_mul(size)
            .and_then(|b| b.checked_add(at))
            .filter(|&e| e <= bytes.len())
            .ok_or_else(|| bad("truncated arrays"))?;
        let s = &bytes[at..end];
        at = end;
        Ok(s)
    };
    let mut f32s = Vec::with_capacity(16);
    for &len in &h.lens[..16] {
        let b = take(len, 4)?;
        f32s.push(
            b.chunks_exact(4)
                .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
                .collect::<Vec<f32>>(),
        );
    }
    let mut f64s = Vec::with_capacity(4);
    for &len in &h.lens[16..20] {
        let b = take(len, 8)?;
        f64s.push(
            b.chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
                .collect::<Vec<f64>>(),
        );
    }
    let grad_accum: Vec<f32> = take(h.lens[20], 4)?
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
        .collect();
    let denom: Vec<u32> = take(h.lens[21], 4)?
        .chunks_exact(4)
        .map(|c| u32::from_le_bytes(c.try_into().expect("4 bytes")))
        .collect();
    let max_radii: Vec<f32> = take(h.lens[22], 4)?
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
        .collect();
    if at != bytes.len() {
        return Err(bad("trailing bytes"));
    }
    let mut f = f32s.into_iter();
    let mut pair = || -> Result<Moments<f32>, StateError> {
        let (m, v) = (f.next().expect("16 arrays"), f.next().expect("16 arrays"));
        if m.len() != v.len() {
            return Err(bad("moment lengths differ"));
        }
        Ok(Moments { m, v })
    };
    let (means, quats, log_scales, opacity) = (pair()?, pair()?, pair()?, pair()?);
    let (sh, part_logits, gamma, angles) = (pair()?, pair()?, pair()?, pair()?);
    let mut d = f64s.into_iter();
    let mut pair64 = || -> Result<Moments<f64>, StateError> {
        let (m, v) = (d.next().expect("4 arrays"), d.next().expect("4 arrays"));
        if m.len() != v.len() {
            return Err(bad("moment lengths differ"));
        }
        Ok(Moments { m, v })
    };
    let (screw_dir, screw_point) = (pair64()?, pair64()?);
    let n = opacity.m.len();
    let consistent = means.m.len() == 3 * n
        && quats.m.len() == 4 * n
        && log_scales.m.len() == 3 * n
        && sh.m.len() == h.sh_stride * n
        && part_logits.m.len() == h.n_parts * n
        && screw_dir.m.len() == 3 * gamma.m.len()
        && screw_point.m.len() == 3 * gamma.m.len()
        && angles.m.len() == h.steps.angles.len() * gamma.m.len();
    if !consistent {
        return Err(bad("array shapes disagree"));
    }
    let stats = DensifyStats::from_parts(grad_accum, denom, max_radii)
        .ok_or_else(|| bad("statistics lengths differ"))?;
    let opt = ModelOptimizer {
        lr: h.lr,
        means,
        quats,
        log_scales,
        opacity,
        sh,
        part_logits,
        screw_dir,
        screw_point,
        gamma,
        angles,
        sh_stride: h.sh_stride,
        n_parts: h.n_parts,
        steps: h.steps,
    };
    Ok((opt, stats))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grads::fixtures::{grads, model};
    use crate::schedule::Frozen;

    #[test]
    fn state_round_trips() {
        let mut m = model(5, 2);
        let mut opt = ModelOptimizer::new(&m, LearningRates::default());
        let g = grads(&m, 1);
        opt.step(&mut m, &g, 1, &Frozen::default());
        let mut stats = DensifyStats::new(5);
        let map = screwsplat_model::ReplicaMap {
            source: vec![0, 2, 4],
            part: vec![0; 3],
        };
        stats.accumulate(&map, &[0.1, 0.2, 0.3], &[3, 0, 7]);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("state.opt");
        save_state(&path, &opt, &stats).unwrap();
        let (o2, s2) = load_state(&path).unwrap();
        assert_eq!(o2, opt);
        assert_eq!(s2, stats);
        o2.check_shapes(&m).unwrap();
        let mut bytes = std::fs::read(&path).unwrap();
        bytes.pop();
        std::fs::write(&path, &bytes).unwrap();
        assert!(matches!(load_state(&path), Err(StateError::Format(_))));
        std::fs::write(&path, b"nonsense").unwrap();
        assert!(load_state(&path).is_err());
        // Version 1 (moments of a normalised (w, v)) is refused by name.
        bytes[..8].copy_from_slice(STATE_MAGIC_V1);
        std::fs::write(&path, &bytes).unwrap();
        let Err(StateError::Format(msg)) = load_state(&path) else {
            panic!("version 1 state accepted")
        };
        assert!(msg.contains("version 1"), "{msg}");
    }
}
