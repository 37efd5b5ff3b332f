//! Tiling, depth-ordered binning and the per-tile blending kernels.
//!
//! Layout choices, all for the CPU:
//! - Splats are sorted by depth once, then binned into 16x16 tiles in that
//!   order, so every tile list is depth-ordered without a per-tile sort.
//! - A tile is processed Gaussian-outer, pixel-inner: the tile's per-pixel
//!   state (transmittance, colour, ...) lives in small arrays, and each
//!   Gaussian touches only the 8-pixel chunks its cut-off ellipse reaches in
//!   each row. Chunks whose pixels are finished (forward) or not yet reached
//!   (backward) are skipped, as are entries touching only such chunks.
//!   The 8-lane loops are branch-free so the compiler vectorises them; an
//!   AVX2+FMA build of the same code is picked at run time.
//! - Per-pixel outputs are written tile-major (each tile owns a contiguous
//!   slice), so tiles run in parallel with no shared writes.
//! - The backward pass writes one gradient record per (tile, Gaussian)
//!   pair into a slot owned by that pair; records are summed per Gaussian in
//!   a fixed order afterwards. No slot is written twice, nothing is
//!   accumulated across threads, and the result does not depend on the
//!   thread count or the schedule.

use crate::config::RasterConfig;
use crate::fastmath::{Fused, MulAdd, Unfused, fast_exp};
use crate::project::{G2D, Splat};
use rayon::prelude::*;
use std::sync::atomic::{AtomicU32, Ordering};

/// Tile side in pixels.
pub(crate) const TILE: usize = 16;
/// Pixels per tile.
pub(crate) const TP: usize = TILE * TILE;
const LANES: usize = 8;

/// Tile lists: which splats touch which tile, in depth order. Splats are
/// indexed by Gaussian id. Every (tile, Gaussian) pair also has a slot in
/// Gaussian order, `pair_start[g]..pair_start[g + 1]`, where the backward pass
/// scatters that pair's gradient record; summing a Gaussian's records then
/// reads contiguous memory.
#[derive(Debug, Clone, Default)]
pub(crate) struct Binning {
    pub tiles_x: usize,
    pub tiles_y: usize,
    /// Start of each tile's entries in `entries` (one extra at the end).
    pub tile_offsets: Vec<u32>,
    /// Gaussian id of every entry.
    pub entries: Vec<u32>,
    /// Pair slot of every entry.
    pub entry_pair: Vec<u32>,
    /// Per Gaussian, the start of its pair slots (one extra at the end).
    pub pair_start: Vec<u32>,
}

/// A visible splat in the depth sort: key, tile rectangle, first pair slot.
#[derive(Debug, Clone, Copy)]
pub(crate) struct SortItem {
    /// Depth bits above the Gaussian id: unique, so the order is deterministic.
    pub key: u64,
    /// Tiles `[x0, x1) x [y0, y1)`.
    pub rect: [u16; 4],
    pub pair: u32,
}

/// Tile rectangle of a splat and its number of tiles.
#[inline]
pub(crate) fn tile_rect(s: &Splat) -> ([u16; 4], u32) {
    let r = [
        s.bx0 as u16 / TILE as u16,
        (s.bx1 as u16 - 1) / TILE as u16 + 1,
        s.by0 as u16 / TILE as u16,
        (s.by1 as u16 - 1) / TILE as u16 + 1,
    ];
    (r, (r[1] - r[0]) as u32 * (r[3] - r[2]) as u32)
}

/// Bins depth-sorted splats into tiles; `pair_start` is the prefix sum of
/// the per-Gaussian tile counts.
///
/// Runs in parallel over bands of tile rows: a band owns a contiguous range
/// of the tile lists and scans the sorted splats for those touching it, so
/// each tile list comes out in depth order whatever the number of bands.
pub(crate) fn bin(sorted: &[SortItem], pair_start: Vec<u32>, width: u32, height: u32) -> Binning {
    let tiles_x = (width as usize).div_ceil(TILE);
    let tiles_y = (height as usize).div_ceil(TILE);
    let bands = tiles_y.min(4 * rayon::current_num_threads()).max(1);
    let band_rows = tiles_y.div_ceil(bands);
    let band_of = |b: usize| (b * band_rows).min(tiles_y)..((b + 1) * band_rows).min(tiles_y);
    // Per-tile counts, band by band.
    let counts: Vec<Vec<u32>> = (0..bands)
        .into_par_iter()
        .map(|b| {
            let rows = band_of(b);
            let mut c = vec![0u32; rows.len() * tiles_x];
            for it in sorted {
                let [x0, x1, y0, y1] = it.rect.map(usize::from);
                for ty in y0.max(rows.start)..y1.min(rows.end) {
                    let row = (ty - rows.start) * tiles_x;
                    for v in &mut c[row + x0..row + x1] {
                        *v += 1;
                    }
                }
            }
            c
        })
        .collect();
    // Exclusive prefix sum over all tiles in tile order.
    let mut tile_offsets = Vec::with_capacity(tiles_x * tiles_y + 1);
    let mut acc = 0u32;
    for c in counts.iter().flatten() {
        tile_offsets.push(acc);
        acc += c;
    }
    tile_offsets.push(acc);
    let total = acc as usize;
    let mut entries = vec![0u32; total];
    let mut entry_pair = vec![0u32; total];
    // Split the outputs into the bands' contiguous ranges.
    let mut parts = Vec::with_capacity(bands);
    let (mut e_rest, mut p_rest) = (&mut entries[..], &mut entry_pair[..]);
    for b in 0..bands {
        let rows = band_of(b);
        let len = (tile_offsets[rows.end * tiles_x] - tile_offsets[rows.start * tiles_x]) as usize;
        let (e, er) = e_rest.split_at_mut(len);
        let (p, pr) = p_rest.split_at_mut(len);
        parts.push((rows, e, p));
        e_rest = er;
        p_rest = pr;
    }
    parts.into_par_iter().for_each(|(rows, e, p)| {
        let base = tile_offsets[rows.start * tiles_x];
        let mut cursor: Vec<u32> = tile_offsets[rows.start * tiles_x..rows.end * tiles_x]
            .iter()
            .map(|&o| o - base)
            .collect();
        for it in sorted {
            let [x0, x1, y0, y1] = it.rect.map(usize::from);
            let width = (x1 - x0) as u32;
            for ty in y0.max(rows.start)..y1.min(rows.end) {
                // Pair slots run over the rectangle in row-major order.
                let first = it.pair + (ty - y0) as u32 * width;
                let row = (ty - rows.start) * tiles_x;
                for (slot, cur) in (first..).zip(&mut cursor[row + x0..row + x1]) {
                    e[*cur as usize] = it.key as u32;
                    p[*cur as usize] = slot;
                    *cur += 1;
                }
            }
        }
    });
    Binning {
        tiles_x,
        tiles_y,
        tile_offsets,
        entries,
        entry_pair,
        pair_start,
    }
}

/// Constants every tile kernel needs.
#[derive(Clone, Copy)]
pub(crate) struct TileCtx<'a> {
    pub splats: &'a [Splat],
    pub bin: &'a Binning,
    pub width: usize,
    pub height: usize,
    pub cfg: &'a RasterConfig,
}

impl TileCtx<'_> {
    /// Origin and visible size of a tile.
    #[inline]
    fn geometry(&self, tile: usize) -> (usize, usize, usize, usize) {
        let x0 = (tile % self.bin.tiles_x) * TILE;
        let y0 = (tile / self.bin.tiles_x) * TILE;
        (
            x0,
            y0,
            TILE.min(self.width - x0),
            TILE.min(self.height - y0),
        )
    }

    #[inline]
    fn entries(&self, tile: usize) -> &[u32] {
        let a = self.bin.tile_offsets[tile] as usize;
        let b = self.bin.tile_offsets[tile + 1] as usize;
        &self.bin.entries[a..b]
    }

    #[inline]
    fn entry_pairs(&self, tile: usize) -> &[u32] {
        let a = self.bin.tile_offsets[tile] as usize;
        let b = self.bin.tile_offsets[tile + 1] as usize;
        &self.bin.entry_pair[a..b]
    }
}

/// The part of a splat's bounding box inside a tile, in tile-local pixels.
#[inline]
fn local_box(
    s: &Splat,
    x0: usize,
    y0: usize,
    vw: usize,
    vh: usize,
) -> (usize, usize, usize, usize) {
    let (x0, y0) = (x0 as i32, y0 as i32);
    let lx0 = (s.bx0 as i32 - x0).max(0) as usize;
    let lx1 = ((s.bx1 as i32 - x0).max(0) as usize).min(vw);
    let ly0 = (s.by0 as i32 - y0).max(0) as usize;
    let ly1 = ((s.by1 as i32 - y0).max(0) as usize).min(vh);
    (lx0, lx1, ly0, ly1)
}

/// Per tile row, the chunk range `[c0, c1)` that can hold pixels where the
/// splat reaches `alpha_min`: the row's chord of the cut-off ellipse,
/// widened by a pixel each way so rounding never drops a pixel the per-lane
/// test would keep, and clipped to the bounding box. Rows outside
/// `[ly0, ly1)` or missing the ellipse get an empty range. Computed for all
/// 16 rows at once so the square roots vectorise.
#[inline(always)]
fn row_spans(
    s: &Splat,
    x0: usize,
    y0: usize,
    b: (usize, usize, usize, usize),
) -> ([i32; TILE], [i32; TILE]) {
    let (lx0, lx1, ly0, ly1) = b;
    let (lx0f, lx1f) = (lx0 as f32, lx1 as f32);
    let base = s.mx - x0 as f32 - 0.5;
    let mut c0 = [0i32; TILE];
    let mut c1 = [0i32; TILE];
    for r in 0..TILE {
        // 0.5 (ca dx^2 + cc dy^2) + cb dx dy <= cut / 2, solved for dx.
        let dy = s.my - (y0 as f32 + r as f32 + 0.5);
        let disc = s.ca * s.cut - dy * dy * s.det;
        let half = disc.max(0.0).sqrt() * s.inv_ca;
        let centre = base + s.cb * dy * s.inv_ca;
        let lo = (centre - half - 1.0).max(lx0f);
        let hi = (centre + half + 2.0).min(lx1f);
        let ok = (disc >= 0.0) & (lo < hi) & (r >= ly0) & (r < ly1);
        c0[r] = if ok {
            (lo * (1.0 / LANES as f32)) as i32
        } else {
            0
        };
        c1[r] = if ok {
            ((hi - 1.0).max(0.0) * (1.0 / LANES as f32)) as i32 + 1
        } else {
            0
        };
    }
    (c0, c1)
}

/// Bit `2 * row + chunk` for every 8-pixel chunk the local box touches.
#[inline(always)]
fn box_mask(b: (usize, usize, usize, usize)) -> u32 {
    let (lx0, lx1, ly0, ly1) = b;
    let (c0, c1) = (lx0 / LANES, (lx1 - 1) / LANES + 1);
    let pattern = (1u64 << c1) - (1u64 << c0);
    let rows = ((1u64 << (2 * ly1)) - (1u64 << (2 * ly0))) & 0x5555_5555;
    // Row bits are two apart and the pattern is below 4: no carries.
    (rows * pattern) as u32
}

/// Hints the cache to fetch a splat that will be read soon.
#[inline(always)]
fn prefetch(s: &Splat) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: prefetching never faults and does not dereference.
    #[allow(unused_unsafe)]
    unsafe {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        _mm_prefetch::<_MM_HINT_T0>((s as *const Splat).cast::<i8>());
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = s;
}

/// How far ahead in a tile list splats are prefetched.
const PREFETCH: usize = 6;

#[inline(always)]
fn lanes<T>(a: &mut [T; TP], base: usize) -> &mut [T; LANES] {
    (&mut a[base..base + LANES]).try_into().unwrap()
}

#[inline(always)]
fn lanes_ref<T>(a: &[T; TP], base: usize) -> &[T; LANES] {
    (&a[base..base + LANES]).try_into().unwrap()
}

const LANE_IDX: [f32; LANES] = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0];

/// Per-tile outputs of the forward pass, each a tile-major slice.
pub(crate) struct TileOut<'a> {
    /// Colour without background, planar `[channel][pixel]`.
    pub rgb: &'a mut [f32],
    /// Accumulated `sum w_i z_i`.
    pub depth: &'a mut [f32],
    /// Accumulated `sum w_i`, i.e. `1 - T_final` without the cancellation
    /// that `1 - T` suffers where coverage is tiny.
    pub alpha: &'a mut [f32],
    pub t_final: &'a mut [f32],
    /// Entries up to and including the last contributor, per pixel.
    pub last: &'a mut [u32],
    /// Accumulated weight per label, `[label][pixel]`; empty without labels.
    pub labels: &'a mut [f32],
}

/// Blends one tile front to back; returns the number of Gaussian-pixel
/// evaluations made.
#[inline(always)]
fn forward_tile_impl<F: MulAdd, const LABELS: bool>(
    ctx: &TileCtx<'_>,
    splat_labels: &[u16],
    tile: usize,
    out: TileOut<'_>,
) -> u64 {
    let (x0, y0, vw, vh) = ctx.geometry(tile);
    let cfg = ctx.cfg;
    let (amin, amax, tmin) = (cfg.alpha_min, cfg.alpha_max, cfg.transmittance_min);
    let mut t = [1.0f32; TP];
    let mut cr = [0.0f32; TP];
    let mut cg = [0.0f32; TP];
    let mut cb = [0.0f32; TP];
    let mut cd = [0.0f32; TP];
    let mut ca = [0.0f32; TP];
    let mut last = [0u32; TP];
    let mut active = [0u32; TP];
    for ly in 0..vh {
        active[ly * TILE..ly * TILE + vw].fill(1);
    }
    let mut remaining = vw * vh;
    // Active pixels per 8-pixel chunk, and a bit per chunk that still has
    // some: finished chunks, and Gaussians touching only those, are skipped.
    let mut alive = [0u32; TP / LANES];
    let mut alive_mask = 0u32;
    for (c, a) in alive.iter_mut().enumerate() {
        let (ly, ch) = (c / (TILE / LANES), c % (TILE / LANES));
        if ly < vh {
            *a = vw.saturating_sub(ch * LANES).min(LANES) as u32;
        }
        alive_mask |= ((*a > 0) as u32) << c;
    }
    let mut evaluated = 0u64;
    let labels: &mut [f32] = out.labels;
    let entries = ctx.entries(tile);
    for (k, &si) in entries.iter().enumerate() {
        if let Some(&next) = entries.get(k + PREFETCH) {
            prefetch(&ctx.splats[next as usize]);
        }
        let s = &ctx.splats[si as usize];
        let bx = local_box(s, x0, y0, vw, vh);
        let (lx0, lx1, ly0, ly1) = bx;
        if lx0 >= lx1 || ly0 >= ly1 || box_mask(bx) & alive_mask == 0 {
            continue;
        }
        let (c0s, c1s) = row_spans(s, x0, y0, bx);
        let kk = k as u32 + 1;
        let plane = if LABELS {
            let l = splat_labels[si as usize] as usize;
            &mut labels[l * TP..(l + 1) * TP]
        } else {
            &mut labels[..0]
        };
        let mut stops = 0usize;
        let half_ca = 0.5 * s.ca;
        for ly in ly0..ly1 {
            let dy = s.my - ((y0 + ly) as f32 + 0.5);
            // sigma = dx (ca/2 dx + cb dy) + cc/2 dy^2, with the row terms hoisted.
            let row_b = s.cb * dy;
            let row_c = 0.5 * s.cc * dy * dy;
            for ch in c0s[ly] as usize..c1s[ly] as usize {
                let ci = ly * (TILE / LANES) + ch;
                if alive[ci] == 0 {
                    continue;
                }
                evaluated += LANES as u64;
                let base = ly * TILE + ch * LANES;
                let lo = lx0 as f32 - (ch * LANES) as f32;
                let hi = lx1 as f32 - (ch * LANES) as f32;
                let dx0 = s.mx - ((x0 + ch * LANES) as f32 + 0.5);
                let t8 = lanes(&mut t, base);
                let r8 = lanes(&mut cr, base);
                let g8 = lanes(&mut cg, base);
                let b8 = lanes(&mut cb, base);
                let d8 = lanes(&mut cd, base);
                let a8 = lanes(&mut ca, base);
                let last8 = lanes(&mut last, base);
                let act8 = lanes(&mut active, base);
                let mut w8 = [0.0f32; LANES];
                let mut stop8 = [0u32; LANES];
                // Non-short-circuit `&` and selects keep this loop free of
                // branches, so it compiles to 8-wide vector code.
                for l in 0..LANES {
                    let dx = dx0 - LANE_IDX[l];
                    let sigma = F::mul_add(dx, F::mul_add(half_ca, dx, row_b), row_c);
                    let alpha = amax.min(s.op * fast_exp::<F>(-sigma));
                    let inbox = (LANE_IDX[l] >= lo) & (LANE_IDX[l] < hi);
                    let ok = (act8[l] != 0) & inbox & (sigma >= 0.0) & (alpha >= amin);
                    let next_t = t8[l] * (1.0 - alpha);
                    let stop = ok & (next_t <= tmin);
                    let contrib = ok & !stop;
                    let w = if contrib { alpha * t8[l] } else { 0.0 };
                    r8[l] = F::mul_add(w, s.col[0], r8[l]);
                    g8[l] = F::mul_add(w, s.col[1], g8[l]);
                    b8[l] = F::mul_add(w, s.col[2], b8[l]);
                    d8[l] = F::mul_add(w, s.z, d8[l]);
                    a8[l] += w;
                    w8[l] = w;
                    t8[l] = if contrib { next_t } else { t8[l] };
                    last8[l] = if contrib { kk } else { last8[l] };
                    act8[l] = if stop { 0 } else { act8[l] };
                    stop8[l] = stop as u32;
                }
                let stopped = stop8.iter().sum::<u32>();
                alive[ci] -= stopped;
                if alive[ci] == 0 {
                    alive_mask &= !(1 << ci);
                }
                stops += stopped as usize;
                if LABELS {
                    let p8: &mut [f32; LANES] =
                        (&mut plane[base..base + LANES]).try_into().unwrap();
                    for l in 0..LANES {
                        p8[l] += w8[l];
                    }
                }
            }
        }
        remaining -= stops;
        if remaining == 0 {
            break;
        }
    }
    out.rgb[..TP].copy_from_slice(&cr);
    out.rgb[TP..2 * TP].copy_from_slice(&cg);
    out.rgb[2 * TP..].copy_from_slice(&cb);
    out.depth.copy_from_slice(&cd);
    out.alpha.copy_from_slice(&ca);
    out.t_final.copy_from_slice(&t);
    out.last.copy_from_slice(&last);
    evaluated
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn forward_tile_avx2<const LABELS: bool>(
    ctx: &TileCtx<'_>,
    splat_labels: &[u16],
    tile: usize,
    out: TileOut<'_>,
) -> u64 {
    forward_tile_impl::<Fused, LABELS>(ctx, splat_labels, tile, out)
}

/// Forward kernel for one tile, using AVX2 where the CPU has it.
pub(crate) fn forward_tile(
    ctx: &TileCtx<'_>,
    splat_labels: Option<&[u16]>,
    tile: usize,
    out: TileOut<'_>,
) -> u64 {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the required CPU features were detected just above.
        return unsafe {
            match splat_labels {
                Some(l) => forward_tile_avx2::<true>(ctx, l, tile, out),
                None => forward_tile_avx2::<false>(ctx, &[], tile, out),
            }
        };
    }
    match splat_labels {
        Some(l) => forward_tile_impl::<Unfused, true>(ctx, l, tile, out),
        None => forward_tile_impl::<Unfused, false>(ctx, &[], tile, out),
    }
}

/// Per-pixel inputs of the backward pass for one tile, tile-major.
pub(crate) struct TileGradIn<'a> {
    pub t_final: &'a [f32],
    pub last: &'a [u32],
    /// dL/d(colour), planar `[channel][pixel]`.
    pub v_rgb: &'a [f32; 3 * TP],
    /// dL/d(accumulated depth `sum w z`).
    pub v_depth: &'a [f32; TP],
    /// `T_final * (dL/d alpha - background . dL/d colour)`: what every
    /// Gaussian's alpha sees through the final transmittance.
    pub v_final: &'a [f32; TP],
}

/// A gradient record slot. Each slot is written by exactly one tile, so
/// relaxed stores suffice; they compile to plain stores.
pub(crate) type Record = [AtomicU32; G2D];

/// Walks one tile back to front, writing the screen-space gradient of every
/// entry of the tile into that entry's pair slot of `records`.
#[inline(always)]
fn backward_tile_impl<F: MulAdd>(
    ctx: &TileCtx<'_>,
    tile: usize,
    inp: TileGradIn<'_>,
    records: &[Record],
) {
    let (x0, y0, vw, vh) = ctx.geometry(tile);
    let cfg = ctx.cfg;
    let (amin, amax) = (cfg.alpha_min, cfg.alpha_max);
    let mut t: [f32; TP] = inp.t_final.try_into().unwrap();
    let last: &[u32; TP] = inp.last.try_into().unwrap();
    let vr: &[f32; TP] = inp.v_rgb[..TP].try_into().unwrap();
    let vg: &[f32; TP] = inp.v_rgb[TP..2 * TP].try_into().unwrap();
    let vb: &[f32; TP] = inp.v_rgb[2 * TP..].try_into().unwrap();
    let vd = inp.v_depth;
    let vf = inp.v_final;
    let mut br = [0.0f32; TP];
    let mut bg = [0.0f32; TP];
    let mut bb = [0.0f32; TP];
    let mut bd = [0.0f32; TP];
    let max_last = last.iter().copied().max().unwrap_or(0) as usize;
    // Per 8-pixel chunk, the largest `last`: entries at or past it are
    // skipped for the whole chunk.
    let mut chunk_last = [0u32; TP / LANES];
    for (c, m) in chunk_last.iter_mut().enumerate() {
        *m = last[c * LANES..(c + 1) * LANES]
            .iter()
            .copied()
            .max()
            .unwrap_or(0);
    }
    // Chunks by decreasing `chunk_last`; walking entries backwards, a chunk
    // joins the live mask once the entry index drops below its last.
    let mut by_last: [(u32, u8); TP / LANES] = std::array::from_fn(|c| (chunk_last[c], c as u8));
    by_last.sort_unstable_by_key(|a| std::cmp::Reverse(a.0));
    let mut live_mask = 0u32;
    let mut next_live = 0usize;
    let entries = ctx.entries(tile);
    let pairs = ctx.entry_pairs(tile);
    for k in (0..max_last).rev() {
        if k >= PREFETCH {
            prefetch(&ctx.splats[entries[k - PREFETCH] as usize]);
        }
        let kk = k as u32;
        while next_live < by_last.len() && by_last[next_live].0 > kk {
            live_mask |= 1 << by_last[next_live].1;
            next_live += 1;
        }
        let si = entries[k] as usize;
        let s = &ctx.splats[si];
        let bx = local_box(s, x0, y0, vw, vh);
        let (lx0, lx1, ly0, ly1) = bx;
        if lx0 >= lx1 || ly0 >= ly1 || box_mask(bx) & live_mask == 0 {
            continue;
        }
        let (c0s, c1s) = row_spans(s, x0, y0, bx);
        let mut a_mx = [0.0f32; LANES];
        let mut a_my = [0.0f32; LANES];
        let mut a_ca = [0.0f32; LANES];
        let mut a_cb = [0.0f32; LANES];
        let mut a_cc = [0.0f32; LANES];
        let mut a_r = [0.0f32; LANES];
        let mut a_g = [0.0f32; LANES];
        let mut a_b = [0.0f32; LANES];
        let mut a_op = [0.0f32; LANES];
        let mut a_z = [0.0f32; LANES];
        let half_ca = 0.5 * s.ca;
        for ly in ly0..ly1 {
            let dy = s.my - ((y0 + ly) as f32 + 0.5);
            let row_b = s.cb * dy;
            let row_c = 0.5 * s.cc * dy * dy;
            // dsigma/dmx = ca dx + cb dy, dsigma/dmy = cb dx + cc dy.
            let row_my = s.cc * dy;
            for ch in c0s[ly] as usize..c1s[ly] as usize {
                if kk >= chunk_last[ly * (TILE / LANES) + ch] {
                    continue;
                }
                let base = ly * TILE + ch * LANES;
                let lo = lx0 as f32 - (ch * LANES) as f32;
                let hi = lx1 as f32 - (ch * LANES) as f32;
                let dx0 = s.mx - ((x0 + ch * LANES) as f32 + 0.5);
                let t8 = lanes(&mut t, base);
                let br8 = lanes(&mut br, base);
                let bg8 = lanes(&mut bg, base);
                let bb8 = lanes(&mut bb, base);
                let bd8 = lanes(&mut bd, base);
                let last8 = lanes_ref(last, base);
                let vr8 = lanes_ref(vr, base);
                let vg8 = lanes_ref(vg, base);
                let vb8 = lanes_ref(vb, base);
                let vd8 = lanes_ref(vd, base);
                let vf8 = lanes_ref(vf, base);
                for l in 0..LANES {
                    let dx = dx0 - LANE_IDX[l];
                    let sigma = F::mul_add(dx, F::mul_add(half_ca, dx, row_b), row_c);
                    let vis = fast_exp::<F>(-sigma);
                    let raw = s.op * vis;
                    let alpha = amax.min(raw);
                    let inbox = (LANE_IDX[l] >= lo) & (LANE_IDX[l] < hi);
                    let ok = (kk < last8[l]) & inbox & (sigma >= 0.0) & (alpha >= amin);
                    let ra = 1.0 / (1.0 - alpha);
                    let ti = t8[l] * ra;
                    let fac = alpha * ti;
                    // dC/dalpha_i = c_i T_i - (colour behind) / (1 - alpha_i),
                    // for colour, depth and the final-transmittance terms.
                    let front = F::mul_add(
                        s.col[0],
                        vr8[l],
                        F::mul_add(s.col[1], vg8[l], F::mul_add(s.col[2], vb8[l], s.z * vd8[l])),
                    );
                    let behind = F::mul_add(
                        br8[l],
                        vr8[l],
                        F::mul_add(bg8[l], vg8[l], F::mul_add(bb8[l], vb8[l], bd8[l] * vd8[l])),
                    );
                    let v_alpha = F::mul_add(front, ti, (vf8[l] - behind) * ra);
                    // Where alpha is clamped it no longer depends on the Gaussian.
                    let v_raw = if ok & (raw < amax) { v_alpha } else { 0.0 };
                    let v_sigma = -raw * v_raw;
                    a_op[l] = F::mul_add(vis, v_raw, a_op[l]);
                    let hs = 0.5 * v_sigma;
                    a_ca[l] = F::mul_add(dx * dx, hs, a_ca[l]);
                    a_cb[l] = F::mul_add(dx * dy, v_sigma, a_cb[l]);
                    a_cc[l] = F::mul_add(dy * dy, hs, a_cc[l]);
                    a_mx[l] = F::mul_add(F::mul_add(s.ca, dx, row_b), v_sigma, a_mx[l]);
                    a_my[l] = F::mul_add(F::mul_add(s.cb, dx, row_my), v_sigma, a_my[l]);
                    let f = if ok { fac } else { 0.0 };
                    a_r[l] = F::mul_add(f, vr8[l], a_r[l]);
                    a_g[l] = F::mul_add(f, vg8[l], a_g[l]);
                    a_b[l] = F::mul_add(f, vb8[l], a_b[l]);
                    a_z[l] = F::mul_add(f, vd8[l], a_z[l]);
                    br8[l] = F::mul_add(f, s.col[0], br8[l]);
                    bg8[l] = F::mul_add(f, s.col[1], bg8[l]);
                    bb8[l] = F::mul_add(f, s.col[2], bb8[l]);
                    bd8[l] = F::mul_add(f, s.z, bd8[l]);
                    t8[l] = if ok { ti } else { t8[l] };
                }
            }
        }
        let sum = |a: &[f32; LANES]| {
            // Fixed pairwise order: the same on every build.
            ((a[0] + a[4]) + (a[2] + a[6])) + ((a[1] + a[5]) + (a[3] + a[7]))
        };
        let rec = [
            sum(&a_mx),
            sum(&a_my),
            sum(&a_ca),
            sum(&a_cb),
            sum(&a_cc),
            sum(&a_r),
            sum(&a_g),
            sum(&a_b),
            sum(&a_op),
            sum(&a_z),
        ];
        let slot = &records[pairs[k] as usize];
        for (d, v) in slot.iter().zip(rec) {
            d.store(v.to_bits(), Ordering::Relaxed);
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn backward_tile_avx2(ctx: &TileCtx<'_>, tile: usize, inp: TileGradIn<'_>, records: &[Record]) {
    backward_tile_impl::<Fused>(ctx, tile, inp, records)
}

/// Backward kernel for one tile, using AVX2 where the CPU has it.
pub(crate) fn backward_tile(
    ctx: &TileCtx<'_>,
    tile: usize,
    inp: TileGradIn<'_>,
    records: &[Record],
) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the required CPU features were detected just above.
        return unsafe { backward_tile_avx2(ctx, tile, inp, records) };
    }
    backward_tile_impl::<Unfused>(ctx, tile, inp, records)
}
