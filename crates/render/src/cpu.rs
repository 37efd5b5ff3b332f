//! The CPU implementation of [`RasterBackend`].

use crate::backend::{
    ForwardTimes, ImageGrads, RasterBackend, RenderImages, RenderStats, Rendered,
};
use crate::config::{CamF32, RasterConfig};
use crate::error::RenderError;
use crate::gaussians::{Gaussians, Gradients};
use crate::project::{self, Cull, G2D, GaussGrad, Splat};
use crate::raster::{self, Binning, Record, SortItem, TILE, TP, TileCtx, TileGradIn, TileOut};
use rayon::prelude::*;
use screwsplat_math::Camera;
use std::sync::atomic::{AtomicU32, Ordering};

/// Multi-threaded CPU rasterizer (rayon; uses the current thread pool).
#[derive(Debug, Clone, Copy, Default)]
pub struct CpuBackend;

/// What the CPU forward pass keeps for its backward pass.
#[derive(Debug, Clone)]
pub struct CpuState {
    camera: Camera,
    config: RasterConfig,
    n: usize,
    /// Projected Gaussians, indexed by Gaussian id (culled ones unused).
    splats: Vec<Splat>,
    visible: usize,
    bin: Binning,
    /// Final transmittance per pixel, tile-major.
    t_final: Vec<f32>,
    /// Per pixel, entries of its tile up to and including the last
    /// contributor, tile-major.
    last: Vec<u32>,
}

impl CpuState {
    /// Number of visible (not culled) Gaussians.
    pub fn visible(&self) -> usize {
        self.visible
    }
}

impl RasterBackend for CpuBackend {
    type State = CpuState;

    fn forward(
        &self,
        gaussians: &Gaussians,
        camera: &Camera,
        config: &RasterConfig,
    ) -> Result<Rendered<CpuState>, RenderError> {
        forward(gaussians, camera, config)
    }

    fn backward_into(
        &self,
        gaussians: &Gaussians,
        camera: &Camera,
        config: &RasterConfig,
        fwd: &Rendered<CpuState>,
        grads: &ImageGrads<'_>,
        out: &mut Gradients,
    ) -> Result<(), RenderError> {
        backward(gaussians, camera, config, fwd, grads, out)
    }
}

fn forward(
    g: &Gaussians,
    camera: &Camera,
    cfg: &RasterConfig,
) -> Result<Rendered<CpuState>, RenderError> {
    g.validate_except_sh()?;
    cfg.validate()?;
    let cam = CamF32::new(camera)?;
    let n = g.len();
    let (w, h) = (cam.width as usize, cam.height as usize);

    let started = std::time::Instant::now();
    // Project every Gaussian and count its tiles.
    let mut splats = vec![Splat::default(); n];
    let mut radii = vec![0u32; n];
    let mut ntile = vec![0u32; n + 1];
    const CHUNK: usize = 1024;
    let stride = g.sh_coeffs * 3;
    // Culls with huge scales, and the first Gaussian with a non-finite SH
    // coefficient, per chunk.
    let (culled_huge_scale, bad_sh) = splats
        .par_chunks_mut(CHUNK)
        .zip(radii.par_chunks_mut(CHUNK))
        .zip(ntile[..n].par_chunks_mut(CHUNK))
        .enumerate()
        .map(|(c, ((s, r), nt))| {
            project::with_avx2(|| {
                let mut huge = 0;
                let mut bad = usize::MAX;
                for (j, ((s, r), nt)) in s.iter_mut().zip(r).zip(nt).enumerate() {
                    let i = c * CHUNK + j;
                    let row = &g.sh[i * stride..(i + 1) * stride];
                    if !row.iter().fold(true, |a, v| a & v.is_finite()) {
                        bad = bad.min(i);
                    }
                    match project::project(g, i, &cam, cfg) {
                        Ok((splat, radius)) => {
                            *s = splat;
                            *r = radius;
                            *nt = raster::tile_rect(&splat).1;
                        }
                        Err(Cull::HugeScale) => huge += 1,
                        Err(Cull::Invisible) => {}
                    }
                }
                (huge, bad)
            })
        })
        .reduce(|| (0, usize::MAX), |a, b| (a.0 + b.0, a.1.min(b.1)));
    if bad_sh != usize::MAX {
        return Err(RenderError::NonFinite {
            tensor: "sh",
            index: bad_sh,
        });
    }
    let projected = std::time::Instant::now();
    // Pair slots in Gaussian order (exclusive prefix sum).
    let mut acc = 0u32;
    for c in ntile.iter_mut() {
        let v = *c;
        *c = acc;
        acc += v;
    }
    let pair_start = ntile;
    let mut sorted: Vec<SortItem> = (0..n)
        .into_par_iter()
        .with_min_len(4096)
        .filter(|&i| radii[i] > 0)
        .map(|i| {
            let s = &splats[i];
            SortItem {
                // Positive floats order like their bit patterns; the index
                // breaks ties.
                key: ((s.z.to_bits() as u64) << 32) | i as u64,
                rect: raster::tile_rect(s).0,
                pair: pair_start[i],
            }
        })
        .collect();
    sorted.par_sort_unstable_by_key(|it| it.key);
    let visible = sorted.len();
    let bin = raster::bin(&sorted, pair_start, cam.width, cam.height);
    drop(sorted);
    let ntiles = bin.tiles_x * bin.tiles_y;
    let nl = g.labels.as_ref().map_or(0, |l| l.count);
    let splat_labels = g.labels.as_ref().map(|l| &l.ids[..]);

    let binned = std::time::Instant::now();
    let mut rgb_t = vec![0.0f32; ntiles * 3 * TP];
    let mut depth_t = vec![0.0f32; ntiles * TP];
    let mut alpha_t = vec![0.0f32; ntiles * TP];
    let mut t_final = vec![1.0f32; ntiles * TP];
    let mut last = vec![0u32; ntiles * TP];
    let mut labels_t = vec![0.0f32; ntiles * nl * TP];
    let ctx = TileCtx {
        splats: &splats,
        bin: &bin,
        width: w,
        height: h,
        cfg,
    };
    let label_chunk = (nl * TP).max(1);
    let mut label_slices: Vec<&mut [f32]> = if nl > 0 {
        labels_t.chunks_mut(label_chunk).collect()
    } else {
        (0..ntiles).map(|_| Default::default()).collect()
    };
    let evaluated: u64 = rgb_t
        .par_chunks_mut(3 * TP)
        .zip(depth_t.par_chunks_mut(TP))
        .zip(alpha_t.par_chunks_mut(TP))
        .zip(t_final.par_chunks_mut(TP))
        .zip(last.par_chunks_mut(TP))
        .zip(label_slices.par_iter_mut())
        .enumerate()
        .map(|(tile, (((((rgb, depth), alpha), tf), la), lab))| {
            raster::forward_tile(
                &ctx,
                splat_labels,
                tile,
                TileOut {
                    rgb,
                    depth,
                    alpha,
                    t_final: tf,
                    last: la,
                    labels: lab,
                },
            )
        })
        .sum();

    let blended = std::time::Instant::now();
    // Tile-major to row-major, adding the background.
    let bg = cfg.background;
    let tiles_x = bin.tiles_x;
    let mut rgb = vec![0.0f32; w * h * 3];
    let mut alpha = vec![0.0f32; w * h];
    let mut depth = vec![0.0f32; w * h];
    rgb.par_chunks_mut(w * 3)
        .zip(alpha.par_chunks_mut(w))
        .zip(depth.par_chunks_mut(w))
        .enumerate()
        .for_each(|(y, ((rgb_row, a_row), d_row))| {
            for x in 0..w {
                let tile = (y / TILE) * tiles_x + x / TILE;
                let p = (y % TILE) * TILE + x % TILE;
                let t = t_final[tile * TP + p];
                let base = tile * 3 * TP + p;
                for c in 0..3 {
                    rgb_row[x * 3 + c] = rgb_t[base + c * TP] + t * bg[c];
                }
                let a = alpha_t[tile * TP + p];
                a_row[x] = a;
                d_row[x] = depth_t[tile * TP + p] / a.max(1e-10);
            }
        });
    let label_weights = (nl > 0).then(|| {
        let mut out = vec![0.0f32; nl * w * h];
        out.par_chunks_mut(w).enumerate().for_each(|(row, o)| {
            let (l, y) = (row / h, row % h);
            for (x, v) in o.iter_mut().enumerate() {
                let tile = (y / TILE) * tiles_x + x / TILE;
                let p = (y % TILE) * TILE + x % TILE;
                *v = labels_t[tile * nl * TP + l * TP + p];
            }
        });
        out
    });

    let stats = RenderStats {
        visible,
        culled_huge_scale,
        tile_pairs: bin.entries.len(),
        evaluated_pairs: evaluated,
        times: ForwardTimes {
            project: projected - started,
            sort_bin: binned - projected,
            blend: blended - binned,
            compose: blended.elapsed(),
        },
    };
    Ok(Rendered {
        images: RenderImages {
            width: cam.width,
            height: cam.height,
            rgb,
            alpha,
            depth,
            label_weights,
        },
        radii,
        stats,
        state: CpuState {
            camera: *camera,
            config: *cfg,
            n,
            splats,
            visible,
            bin,
            t_final,
            last,
        },
    })
}

fn check_len(name: &'static str, v: &[f32], expected: usize) -> Result<(), RenderError> {
    if v.len() != expected {
        return Err(RenderError::ImageSize {
            name,
            expected,
            got: v.len(),
        });
    }
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(RenderError::NonFinite {
            tensor: name,
            index: i,
        });
    }
    Ok(())
}

fn backward(
    g: &Gaussians,
    camera: &Camera,
    cfg: &RasterConfig,
    fwd: &Rendered<CpuState>,
    grads: &ImageGrads<'_>,
    out: &mut Gradients,
) -> Result<(), RenderError> {
    let st = &fwd.state;
    if st.n != g.len() || st.camera != *camera || st.config != *cfg {
        return Err(RenderError::StateMismatch(
            "Gaussian count, camera or config differ from the forward pass".into(),
        ));
    }
    let cam = CamF32::new(camera)?;
    let (w, h) = (cam.width as usize, cam.height as usize);
    check_len("grad rgb", grads.rgb, w * h * 3)?;
    if let Some(a) = grads.alpha {
        check_len("grad alpha", a, w * h)?;
    }
    if let Some(d) = grads.depth {
        check_len("grad depth", d, w * h)?;
    }
    let img = &fwd.images;
    let bin = &st.bin;
    let ntiles = bin.tiles_x * bin.tiles_y;
    let ctx = TileCtx {
        splats: &st.splats,
        bin,
        width: w,
        height: h,
        cfg,
    };

    // One gradient record per (tile, Gaussian) pair; pairs never reached by
    // the backward walk keep zeros.
    let records: Vec<Record> = (0..bin.entries.len())
        .into_par_iter()
        .with_min_len(4096)
        .map(|_| std::array::from_fn(|_| AtomicU32::new(0)))
        .collect();
    let bg = cfg.background;
    (0..ntiles).into_par_iter().for_each(|tile| {
        let x0 = (tile % bin.tiles_x) * TILE;
        let y0 = (tile / bin.tiles_x) * TILE;
        let mut v_rgb = [0.0f32; 3 * TP];
        let mut v_depth = [0.0f32; TP];
        let mut v_final = [0.0f32; TP];
        let tf = &st.t_final[tile * TP..(tile + 1) * TP];
        for ly in 0..TILE.min(h - y0) {
            for lx in 0..TILE.min(w - x0) {
                let p = ly * TILE + lx;
                let idx = (y0 + ly) * w + x0 + lx;
                let vc = &grads.rgb[idx * 3..idx * 3 + 3];
                v_rgb[p] = vc[0];
                v_rgb[TP + p] = vc[1];
                v_rgb[2 * TP + p] = vc[2];
                let a = img.alpha[idx];
                let mut v_a = grads.alpha.map_or(0.0, |ga| ga[idx]);
                if let Some(gd) = grads.depth {
                    // depth = D / max(alpha, 1e-10).
                    let gd = gd[idx];
                    v_depth[p] = gd / a.max(1e-10);
                    if a > 1e-10 {
                        v_a -= gd * img.depth[idx] / a;
                    }
                }
                v_final[p] = tf[p] * (v_a - (bg[0] * vc[0] + bg[1] * vc[1] + bg[2] * vc[2]));
            }
        }
        raster::backward_tile(
            &ctx,
            tile,
            TileGradIn {
                t_final: tf,
                last: &st.last[tile * TP..(tile + 1) * TP],
                v_rgb: &v_rgb,
                v_depth: &v_depth,
                v_final: &v_final,
            },
            &records,
        );
    });

    let n = g.len();
    // Every value of `out` is overwritten below, so no clearing.
    out.resize(n, g.sh_coeffs);
    let stride = g.sh_coeffs * 3;
    const CHUNK: usize = 512;
    (
        out.means.par_chunks_mut(CHUNK),
        out.quats.par_chunks_mut(CHUNK),
        out.log_scales.par_chunks_mut(CHUNK),
        out.opacity_logits.par_chunks_mut(CHUNK),
        out.opacity_scale.par_chunks_mut(CHUNK),
        out.sh.par_chunks_mut(stride * CHUNK),
        out.mean2d.par_chunks_mut(CHUNK),
        out.grad2d_norm.par_chunks_mut(CHUNK),
    )
        .into_par_iter()
        .enumerate()
        .for_each(
            |(c, (means, quats, log_scales, logits, scales, shs, mean2ds, norms))| {
                project::with_avx2(|| {
                    for j in 0..means.len() {
                        let i = c * CHUNK + j;
                        let out = GaussGrad {
                            mean: &mut means[j],
                            quat: &mut quats[j],
                            log_scale: &mut log_scales[j],
                            logit: &mut logits[j],
                            opacity_scale: &mut scales[j],
                            sh: &mut shs[j * stride..(j + 1) * stride],
                            mean2d: &mut mean2ds[j],
                            grad2d_norm: &mut norms[j],
                        };
                        let (a, b) = (bin.pair_start[i] as usize, bin.pair_start[i + 1] as usize);
                        if a == b {
                            out.clear();
                            continue;
                        }
                        // Sum this Gaussian's records in a fixed (tile) order.
                        let mut v = [0.0f32; G2D];
                        for r in &records[a..b] {
                            for k in 0..G2D {
                                v[k] += f32::from_bits(r[k].load(Ordering::Relaxed));
                            }
                        }
                        project::backward(g, i, &cam, cfg, &v, out);
                    }
                })
            },
        );
    Ok(())
}
