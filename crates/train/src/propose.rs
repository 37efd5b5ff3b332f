//! Screws proposed before training for parts that move far, from a short
//! static fit of each configuration.
//!
//! Gradient descent finds a joint when its part overlaps itself from one
//! configuration to the next; a door that swings 170 degrees, or a lid seen
//! in two configurations 177 degrees apart, never does, and no random screw
//! learns that motion. The shapes of the configurations show it:
//!
//! 1. each configuration is fitted alone by plain Gaussian splatting for
//!    [`SPLAT_STEPS`] steps, and the centres of its Gaussians with opacity
//!    at least [`SURFACE_OPACITY`], each spread over the voxels within its
//!    largest scale, mark its surface on one grid ([`FINE_DIVISIONS`]
//!    voxels along the longest side of the object);
//! 2. for each pair of configurations, the voxels of one with nothing of
//!    the other within two voxels are cut into connected pieces: a part
//!    that moved clear of where it was leaves a piece in both;
//! 3. pieces of comparable size are registered rigidly from every
//!    alignment
//!    of their principal axes ([`screwsplat_geometry::register`]); a
//!    registration that fits within [`MAX_RMS_VOXELS`] becomes a revolute
//!    screw (a turn of at least [`MIN_TURN`] with little slide along its
//!    axis) or a prismatic one (almost no turn, a slide of at least
//!    [`MIN_SLIDE_VOXELS`]);
//! 4. the screw's value in every configuration is searched, the piece
//!    moved along it, for the value that puts the piece on that
//!    configuration's surface while covering what that surface holds
//!    away from the surface of the piece's own configuration;
//! 5. proposals scoring at least [`MIN_SCORE`] are kept best first, at
//!    most [`MAX_PER_KIND`] of each kind, dropping near duplicates.
//!
//! A flat part fits four alignments about equally (one per symmetry of its
//! box): a lid seen closed and flat open is mapped onto itself by its
//! hinge, by a half turn about the vertical and by a slide, and only the
//! colours of its faces tell them apart. The shapes' score does not see
//! colour, so every alignment that scores at least [`MIN_SCORE`] is kept
//! as an alternative, each start of the fit gets another one
//! ([`for_start`]), and the comparison of the starts' training losses,
//! which does see colour, decides.
//!
//! Training then starts with these screws in place of the first random
//! ones of their kind ([`seed_model`]), with the same confidence as the
//! others: pruning and folding still decide what survives, so a wrong
//! proposal costs no more than a random screw.

use crate::config::{Schedule, TrainConfig};
use crate::fit::{StepInfo, TrainError, Trainer};
use glam::DVec3;
use rayon::prelude::*;
use screwsplat_data::Dataset;
use screwsplat_geometry::{TsdfGrid, nearest_squared, register};
use screwsplat_math::{JointKind, Rigid, Screw};
use screwsplat_model::{Model, ScrewPrimitive};
use serde::{Deserialize, Serialize};

/// Voxels along the longest side of the fine grid.
pub const FINE_DIVISIONS: f64 = 64.0;
/// Smallest piece registered, in voxels.
pub const MIN_PIECE_VOXELS: usize = 40;
/// Smallest size of the smaller of two pieces registered, as a share of
/// the larger.
pub const MIN_PIECE_RATIO: f64 = 0.33;
/// Largest registration residual accepted, in voxels.
pub const MAX_RMS_VOXELS: f64 = 2.5;
/// Smallest turn proposed as a revolute screw (rad).
pub const MIN_TURN: f64 = 0.5;
/// Largest turn still proposed as a slide (rad).
pub const MAX_SLIDE_TURN: f64 = 0.15;
/// Shortest slide proposed, in voxels.
pub const MIN_SLIDE_VOXELS: f64 = 4.0;
/// Proposals kept per kind.
pub const MAX_PER_KIND: usize = 3;
/// Smallest mean score ([`Proposal::score`]) for a proposal to be kept.
/// The best of what the built-in dresser-6 and storage-3, where no part
/// moves clear, offer scores 0.18 and 0.15; the door of a textured
/// cabinet swung to 170 degrees (Blender), 0.27 to 0.36.
pub const MIN_SCORE: f64 = 0.25;
/// Smallest share of a moved piece on a configuration's surface for the
/// value to count at all. At the right value 90-97 % of a part's piece
/// lands on the surface of short static fits; the wrong values that won
/// with half as the bar (a door swung into its cabinet) put 53-59 %
/// there.
pub const MIN_ON_SURFACE: f64 = 0.75;
/// Farthest a proposed hinge's axis line may pass from its piece's centre,
/// in RMS radii of the piece. A real hinge runs along an edge of its part:
/// the right hinges proposed for laptop lids, fridge and cabinet doors lay
/// 0.9 to 2.2 radii out. A registration that implies a turn about a line
/// farther off is a mismatch (on the five-joint cabinet a door's piece
/// registered onto the wrong pose gave hinges 3.0 to 5.4 radii out, about
/// lines in front of the cabinet, with scores of 0.26-0.37), and a part
/// that truly moves so is carried as a slide at the pruning step anyway
/// ([`crate::retype::SLIDE_LEVER`]).
pub const MAX_HINGE_LEVER: f64 = 2.5;
/// Points a piece is thinned to before registration and scoring.
const MAX_POINTS: usize = 1500;

/// A proposed screw, with a value per configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Proposal {
    /// Revolute or prismatic.
    pub kind: JointKind,
    /// Unit axis direction.
    pub axis: [f64; 3],
    /// A point on a revolute axis (the one nearest the piece's centre);
    /// the piece's centre for a slide.
    pub point: [f64; 3],
    /// Value per configuration (rad or scene units), 0 where the piece was
    /// cut out.
    pub values: Vec<f64>,
    /// Mean score over the configurations other than the piece's own: the
    /// share of the moved piece on each configuration's surface times the
    /// share of what that surface holds away from the surface of the
    /// piece's own configuration which the piece covers.
    pub score: f64,
    /// The configuration of the piece whose points were moved (value 0
    /// there) and the one whose piece it was registered onto.
    pub pair: [usize; 2],
    /// Registration residual in voxels.
    pub rms_voxels: f64,
    /// Proposals with the same group come from one registration of one
    /// pair of pieces: alternative explanations of one part's motion (the
    /// symmetries of a flat part), of which a start gets one.
    #[serde(default)]
    pub group: usize,
}

impl Proposal {
    /// The proposal as a screw.
    pub fn screw(&self) -> Screw {
        let a = DVec3::from_array(self.axis);
        match self.kind {
            JointKind::Revolute => Screw::revolute(a, DVec3::from_array(self.point)),
            JointKind::Prismatic => Screw::prismatic(a),
        }
    }
}

/// What [`propose`] found, and why there is nothing when there is nothing.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Proposals {
    /// Kept proposals, best first within each kind.
    pub items: Vec<Proposal>,
    /// Why no proposal was made (no masks, no piece that moved clear), or
    /// empty.
    pub note: String,
    /// Fine voxel size (scene units).
    pub voxel: f64,
    /// Steps of each configuration's static fit.
    #[serde(default)]
    pub splat_steps: u64,
    /// Seconds the proposals took, static fits included.
    #[serde(default)]
    pub seconds: f64,
}

struct Hulls {
    grid: TsdfGrid,
    occupied: Vec<Vec<bool>>,
}

/// Steps of each configuration's static fit (a fit shorter than five
/// times this gives a fifth of its steps).
pub const SPLAT_STEPS: u64 = 1500;
/// Opacity from which a Gaussian's centre counts as surface.
pub const SURFACE_OPACITY: f32 = 0.1;

/// Proposals for `dataset`, each configuration fitted alone as plain
/// Gaussian splatting with the settings of `config` (its seed, Gaussians
/// and starting box) for [`SPLAT_STEPS`] steps; `progress` hears of every
/// step of those fits.
pub fn propose(
    dataset: &Dataset,
    config: &TrainConfig,
    progress: &mut dyn FnMut(&StepInfo),
) -> Result<Proposals, TrainError> {
    let started = std::time::Instant::now();
    let steps = splat_steps(config);
    let clouds = surface_clouds(dataset, config, steps, progress)?;
    let mut p = propose_from_clouds(&clouds, config.init_extent as f64, MIN_SCORE);
    p.splat_steps = steps;
    p.seconds = started.elapsed().as_secs_f64();
    Ok(p)
}

/// One surface cloud per configuration (centre and largest scale of each
/// Gaussian with opacity of at least [`SURFACE_OPACITY`]), from a static
/// fit of `steps` steps of that configuration alone.
pub fn surface_clouds(
    dataset: &Dataset,
    config: &TrainConfig,
    steps: u64,
    progress: &mut dyn FnMut(&StepInfo),
) -> Result<Vec<Vec<(DVec3, f64)>>, TrainError> {
    let k = dataset.configurations.len();
    let mut clouds = Vec::with_capacity(k);
    for (i, c) in dataset.configurations.iter().enumerate() {
        let mut report = |t: &Trainer<'_>, loss: f32, psnr: f32| {
            progress(&StepInfo {
                step: t.step,
                total: steps,
                fit_done: i as u64 * steps + t.step,
                fit_total: k as u64 * steps,
                start: None,
                proposing: Some((i, k)),
                loss,
                psnr,
                gaussians: t.model.gaussians.len(),
                confident: String::new(),
            })
        };
        clouds.push(splat_cloud(dataset, c, config, steps, &mut report)?);
    }
    Ok(clouds)
}

/// [`SPLAT_STEPS`], or a fifth of a shorter fit.
fn splat_steps(config: &TrainConfig) -> u64 {
    SPLAT_STEPS.min(config.resolved().iterations / 5).max(1)
}

/// Centres and largest scales of the opaque Gaussians of a short static
/// fit of one configuration.
fn splat_cloud(
    dataset: &Dataset,
    c: &screwsplat_data::Configuration,
    config: &TrainConfig,
    steps: u64,
    report: &mut dyn FnMut(&Trainer<'_>, f32, f32),
) -> Result<Vec<(DVec3, f64)>, TrainError> {
    let one = dataset.with_only(c.clone());
    let cfg = TrainConfig {
        iterations: Some(steps),
        ..config.clone()
    }
    .into_static();
    let mut t = Trainer::new(&one, cfg)?;
    t.schedule = Schedule {
        iterations: steps,
        sh_every: (steps / 3).max(1),
        densify_from: steps / 15,
        densify_until: steps * 4 / 5,
        densify_every: (steps / 30).max(1),
        opacity_reset_every: u64::MAX / 2,
        reinit_at: Vec::new(),
        screw_prune_at: u64::MAX / 2,
        select_at: u64::MAX / 2,
    };
    for _ in 0..steps {
        let (loss, psnr) = t.step_once()?;
        report(&t, loss, psnr);
    }
    let g = &t.model.gaussians;
    let cloud: Vec<(DVec3, f64)> = (0..g.len())
        .filter(|&i| g.opacity(i) >= SURFACE_OPACITY)
        .map(|i| {
            let s = g.log_scales[i]
                .iter()
                .fold(f32::MIN, |a, b| a.max(*b))
                .exp();
            (DVec3::from_array(g.means[i].map(f64::from)), s as f64)
        })
        .collect();
    Ok(cloud)
}

/// Proposals scoring at least `min_score` from one surface cloud (centre
/// and largest scale of each Gaussian) per configuration, inside
/// `[-half_extent, half_extent]^3`.
pub fn propose_from_clouds(
    clouds: &[Vec<(DVec3, f64)>],
    half_extent: f64,
    min_score: f64,
) -> Proposals {
    let none = |note: String| Proposals {
        note,
        ..Default::default()
    };
    let hulls = match occupancy(clouds, half_extent) {
        Ok(h) => h,
        Err(note) => return none(note),
    };
    let voxel = hulls.grid.voxel_size();
    let k = hulls.occupied.len();
    let (grown, near) = grown_and_near(&hulls);
    // A piece cut from configuration `a` is to cover, in another
    // configuration, what lies away from `a`'s surface. Measured against
    // what is common to every configuration instead, the inside of a
    // cabinet that all but the closed configuration show would count as
    // motion for a piece cut from an open one, and the door would cover
    // only a small share of it.
    let mut found = Vec::new();
    let mut group = 0;
    // How far the search got, for the note when nothing is kept.
    let mut seen = Reached::default();
    for a in 0..k.saturating_sub(1) {
        let targets: Vec<Target> = (0..k)
            .map(|c| Target::new(&hulls, c, &grown[c], &near[a]))
            .collect();
        for b in a + 1..k {
            let only_a = minus(&hulls.occupied[a], &near[b]);
            let only_b = minus(&hulls.occupied[b], &near[a]);
            let pa = pieces(&hulls.grid, &only_a);
            let pb = pieces(&hulls.grid, &only_b);
            if let (Some(x), Some(y)) = (pa.first(), pb.first())
                && seen
                    .largest
                    .is_none_or(|(_, u, _, v)| x.len() + y.len() > u + v)
            {
                seen.largest = Some((a, x.len(), b, y.len()));
            }
            for sa in pa.iter().take(4) {
                for sb in pb.iter().take(4) {
                    let ratio = sa.len() as f64 / sb.len() as f64;
                    if !(MIN_PIECE_RATIO..=1.0 / MIN_PIECE_RATIO).contains(&ratio) {
                        continue;
                    }
                    seen.comparable = true;
                    let pair = [a, b];
                    let src = thin(&points(&hulls.grid, sa));
                    let dst = thin(&points(&hulls.grid, sb));
                    let Ok(regs) = register(&src, &dst) else {
                        continue;
                    };
                    group += 1;
                    for r in regs {
                        let rms = r.rms / voxel;
                        if rms > MAX_RMS_VOXELS {
                            continue;
                        }
                        seen.registered = true;
                        if let Some(mut p) =
                            candidate(&r.motion, &src, voxel, pair, rms, &targets, min_score)
                        {
                            p.group = group;
                            found.push(p);
                        }
                    }
                }
            }
        }
    }
    let items = keep_best(found, voxel);
    let note = if items.is_empty() {
        seen.note(min_score)
    } else {
        String::new()
    };
    Proposals {
        items,
        note,
        voxel,
        ..Default::default()
    }
}

/// How far [`propose_from_clouds`] got before nothing was kept.
#[derive(Default)]
struct Reached {
    /// The pair of configurations with the largest pieces that moved
    /// clear, and those pieces' sizes in voxels.
    largest: Option<(usize, usize, usize, usize)>,
    /// Some two pieces were of comparable size.
    comparable: bool,
    /// Some registration fitted within [`MAX_RMS_VOXELS`].
    registered: bool,
}

impl Reached {
    fn note(&self, min_score: f64) -> String {
        match self.largest {
            None => "no part moved clear of where it was in another configuration".into(),
            Some((a, na, b, nb)) if !self.comparable => format!(
                "parts moved, but no two pieces were of comparable size to register (the \
                 largest: {na} voxels in configuration {a}, {nb} in configuration {b}; \
                 a part touching another that moved comes out as one piece with it)"
            ),
            Some(_) if !self.registered => format!(
                "pieces of comparable size moved, but none registered onto another within \
                 {MAX_RMS_VOXELS} voxels"
            ),
            Some(_) => format!(
                "pieces registered, but no motion put its piece on the other configurations' \
                 surfaces well enough (score below {min_score})"
            ),
        }
    }
}

/// Each cloud's voxels on one grid over their common bounds, grown by a
/// voxel so that a surface sampled by scattered centres is one piece.
fn occupancy(clouds: &[Vec<(DVec3, f64)>], half_extent: f64) -> Result<Hulls, String> {
    let e = DVec3::splat(half_extent);
    let (mut lo, mut hi) = (DVec3::splat(f64::MAX), DVec3::splat(f64::MIN));
    for (k, c) in clouds.iter().enumerate() {
        let mut inside: Vec<DVec3> = c
            .iter()
            .map(|(p, _)| *p)
            .filter(|p| p.abs().cmple(e).all())
            .collect();
        if inside.len() < 100 {
            return Err(format!(
                "configuration {k}'s fit has {} opaque Gaussians in the starting box",
                inside.len()
            ));
        }
        // The bounds of all but the outermost half percent along each axis,
        // so that a few floaters do not coarsen the grid.
        for axis in 0..3 {
            inside.sort_by(|a, b| a[axis].total_cmp(&b[axis]));
            let cut = inside.len() / 200;
            lo[axis] = lo[axis].min(inside[cut][axis]);
            hi[axis] = hi[axis].max(inside[inside.len() - 1 - cut][axis]);
        }
    }
    let voxel = (hi - lo).max_element().max(1e-6) / FINE_DIVISIONS;
    let margin = DVec3::splat(3.0 * voxel);
    let grid = TsdfGrid::covering(lo - margin, hi + margin, voxel).map_err(|e| e.to_string())?;
    let [nx, ny, nz] = grid.dims();
    let occupied = clouds
        .iter()
        .map(|c| {
            let mut occ = vec![false; grid.len()];
            for (p, s) in c {
                // Each Gaussian fills the voxels within its largest scale
                // (at most three voxels).
                let r = s.clamp(0.0, 3.0 * voxel);
                let q0 = ((*p - r - grid.origin()) / voxel).ceil().max(DVec3::ZERO);
                let q1 = ((*p + r - grid.origin()) / voxel).floor();
                let q1 = q1.min(DVec3::new(
                    nx as f64 - 1.0,
                    ny as f64 - 1.0,
                    nz as f64 - 1.0,
                ));
                if q0.cmpgt(q1).any() {
                    let q = ((*p - grid.origin()) / voxel).round();
                    if q.min_element() >= 0.0
                        && q.x < nx as f64
                        && q.y < ny as f64
                        && q.z < nz as f64
                    {
                        occ[grid.index(q.x as usize, q.y as usize, q.z as usize)] = true;
                    }
                    continue;
                }
                for z in q0.z as usize..=q1.z as usize {
                    for y in q0.y as usize..=q1.y as usize {
                        for x in q0.x as usize..=q1.x as usize {
                            if (grid.point(x, y, z) - *p).length() <= r.max(0.5 * voxel) {
                                occ[grid.index(x, y, z)] = true;
                            }
                        }
                    }
                }
            }
            grow(&grid, &occ)
        })
        .collect();
    Ok(Hulls { grid, occupied })
}

/// Each configuration's surface grown by one voxel, and by two. Two fits
/// sample the same surface with different Gaussians: a voxel has moved
/// only when nothing of the other configuration is within two voxels of it.
fn grown_and_near(hulls: &Hulls) -> (Vec<Vec<bool>>, Vec<Vec<bool>>) {
    let grown: Vec<Vec<bool>> = hulls
        .occupied
        .iter()
        .map(|h| grow(&hulls.grid, h))
        .collect();
    let near = grown.iter().map(|g| grow(&hulls.grid, g)).collect();
    (grown, near)
}

/// The voxels within one step (26 neighbours) of a set voxel.
fn grow(grid: &TsdfGrid, occ: &[bool]) -> Vec<bool> {
    let [nx, ny, nz] = grid.dims();
    let mut grown = occ.to_vec();
    for (i, _) in occ.iter().enumerate().filter(|(_, o)| **o) {
        let [x, y, z] = grid.coords(i);
        for zz in z.saturating_sub(1)..(z + 2).min(nz) {
            for yy in y.saturating_sub(1)..(y + 2).min(ny) {
                for xx in x.saturating_sub(1)..(x + 2).min(nx) {
                    grown[grid.index(xx, yy, zz)] = true;
                }
            }
        }
    }
    grown
}

fn minus(a: &[bool], b: &[bool]) -> Vec<bool> {
    a.iter().zip(b).map(|(x, y)| *x && !*y).collect()
}

/// 26-connected pieces of the set voxels with at least
/// [`MIN_PIECE_VOXELS`], largest first (ties: lowest first voxel).
fn pieces(grid: &TsdfGrid, set: &[bool]) -> Vec<Vec<usize>> {
    let [nx, ny, nz] = grid.dims();
    let mut seen = vec![false; set.len()];
    let mut out = Vec::new();
    let mut stack = Vec::new();
    for start in 0..set.len() {
        if !set[start] || seen[start] {
            continue;
        }
        let mut piece = Vec::new();
        seen[start] = true;
        stack.push(start);
        while let Some(i) = stack.pop() {
            piece.push(i);
            let [x, y, z] = grid.coords(i);
            for dz in -1i64..=1 {
                for dy in -1i64..=1 {
                    for dx in -1i64..=1 {
                        let (xx, yy, zz) = (x as i64 + dx, y as i64 + dy, z as i64 + dz);
                        if xx < 0
                            || yy < 0
                            || zz < 0
                            || xx >= nx as i64
                            || yy >= ny as i64
                            || zz >= nz as i64
                        {
                            continue;
                        }
                        let j = grid.index(xx as usize, yy as usize, zz as usize);
                        if set[j] && !seen[j] {
                            seen[j] = true;
                            stack.push(j);
                        }
                    }
                }
            }
        }
        if piece.len() >= MIN_PIECE_VOXELS {
            piece.sort_unstable();
            out.push(piece);
        }
    }
    out.sort_by(|a, b| b.len().cmp(&a.len()).then(a[0].cmp(&b[0])));
    out
}

fn points(grid: &TsdfGrid, idx: &[usize]) -> Vec<DVec3> {
    idx.iter()
        .map(|&i| {
            let [x, y, z] = grid.coords(i);
            grid.point(x, y, z)
        })
        .collect()
}

/// Every n-th point, so at most [`MAX_POINTS`] remain.
fn thin(p: &[DVec3]) -> Vec<DVec3> {
    let step = p.len().div_ceil(MAX_POINTS).max(1);
    p.iter().step_by(step).copied().collect()
}

/// One configuration's surface (grown by a voxel) and what it holds
/// away from the surface of the configuration a piece was cut from.
struct Target<'g> {
    grid: TsdfGrid,
    grown: &'g [bool],
    beyond_source: Vec<DVec3>,
}

impl<'g> Target<'g> {
    /// Configuration `c`, whose surface grown by a voxel is `grown`, as
    /// seen from a piece whose configuration's surface, grown twice, is
    /// `source_near`.
    fn new(h: &Hulls, c: usize, grown: &'g [bool], source_near: &[bool]) -> Self {
        let grid = h.grid;
        let occ = &h.occupied[c];
        let beyond: Vec<usize> = (0..occ.len())
            .filter(|&i| occ[i] && !source_near[i])
            .collect();
        Self {
            grid,
            grown,
            beyond_source: thin(&points(&grid, &beyond)),
        }
    }

    fn holds(&self, p: DVec3) -> bool {
        let g = &self.grid;
        let q = ((p - g.origin()) / g.voxel_size()).round();
        let [nx, ny, nz] = g.dims();
        if q.min_element() < 0.0 || q.x >= nx as f64 || q.y >= ny as f64 || q.z >= nz as f64 {
            return false;
        }
        self.grown[g.index(q.x as usize, q.y as usize, q.z as usize)]
    }

    /// How well a piece moved by a motion explains a configuration: the
    /// share of its moved points on the configuration's (grown) surface
    /// times the share of what that surface holds away from the piece's
    /// own configuration that lies within 1.5 voxels of a moved point; 0
    /// when under [`MIN_ON_SURFACE`] of the piece is on the surface. A door
    /// swung into the cabinet is on no surface; swung out where the door
    /// is seen, it covers the door.
    fn score(&self, piece: &[DVec3], m: &Rigid) -> f64 {
        let moved: Vec<DVec3> = piece.iter().map(|p| m.transform_point(*p)).collect();
        let on = moved.iter().filter(|p| self.holds(**p)).count() as f64 / moved.len() as f64;
        if on < MIN_ON_SURFACE || self.beyond_source.is_empty() {
            return 0.0;
        }
        let Ok(d2) = nearest_squared(&self.beyond_source, &moved) else {
            return 0.0;
        };
        let r2 = (1.5 * self.grid.voxel_size()).powi(2);
        let covered = d2.iter().filter(|d| **d <= r2).count() as f64 / d2.len() as f64;
        on * covered
    }
}

/// The screw a registration of the piece cut from configuration `pair[0]`
/// onto configuration `pair[1]` implies, with its values searched in every
/// configuration; `None` for motions that are neither a clear turn nor a
/// clear slide, or that explain too little.
fn candidate(
    m: &Rigid,
    piece: &[DVec3],
    voxel: f64,
    pair: [usize; 2],
    rms_voxels: f64,
    targets: &[Target],
    min_score: f64,
) -> Option<Proposal> {
    let (axis, angle) = rotation_axis_angle(&m.rotation);
    let centre = piece.iter().copied().sum::<DVec3>() / piece.len() as f64;
    let t = m.translation;
    let (kind, axis, point, values_step, range) = if angle >= MIN_TURN {
        let along = t.dot(axis);
        let extent = piece
            .iter()
            .map(|p| (*p - centre).length())
            .fold(0.0, f64::max);
        if along.abs() > (3.0 * voxel).max(0.25 * extent) {
            return None;
        }
        let tp = t - axis * along;
        let p0 = 0.5 * (tp + axis.cross(tp) / (0.5 * angle).tan());
        let point = p0 + axis * (centre - p0).dot(axis);
        let rms = (piece
            .iter()
            .map(|p| p.distance_squared(centre))
            .sum::<f64>()
            / piece.len() as f64)
            .sqrt();
        if point.distance(centre) > MAX_HINGE_LEVER * rms {
            return None;
        }
        (
            JointKind::Revolute,
            axis,
            point,
            3f64.to_radians(),
            std::f64::consts::PI,
        )
    } else if angle <= MAX_SLIDE_TURN && t.length() >= MIN_SLIDE_VOXELS * voxel {
        let g = targets[0].grid;
        let diag = g.voxel_size() * g.dims().iter().map(|&n| (n * n) as f64).sum::<f64>().sqrt();
        (JointKind::Prismatic, t.normalize(), centre, voxel, diag)
    } else {
        return None;
    };
    let screw = match kind {
        JointKind::Revolute => Screw::revolute(axis, point),
        JointKind::Prismatic => Screw::prismatic(axis),
    };
    let mut values = vec![0.0; targets.len()];
    let mut total = 0.0;
    for (c, target) in targets.iter().enumerate() {
        if c == pair[0] {
            continue;
        }
        let (v, s) = search(&screw, piece, target, values_step, range);
        values[c] = v;
        total += s;
    }
    let score = total / (targets.len() - 1) as f64;
    (score >= min_score).then(|| Proposal {
        kind,
        axis: axis.to_array(),
        point: point.to_array(),
        values,
        score,
        pair,
        rms_voxels,
        group: 0,
    })
}

/// The value of `screw` in `[-range, range]` that scores best, on a grid of
/// `step` and then a tenth of it around the best; ties go to the value
/// nearest 0.
fn search(screw: &Screw, piece: &[DVec3], t: &Target, step: f64, range: f64) -> (f64, f64) {
    let n = (range / step).ceil() as i64;
    let grid: Vec<f64> = (-n..=n).map(|i| i as f64 * step).collect();
    let best = |vals: &[f64]| -> (f64, f64) {
        let scored: Vec<(f64, f64)> = vals
            .par_iter()
            .map(|&v| (v, t.score(piece, &screw.exp(v))))
            .collect();
        scored.into_iter().fold((0.0, -1.0), |acc, (v, s)| {
            if s > acc.1 + 1e-12 || ((s - acc.1).abs() <= 1e-12 && v.abs() < acc.0.abs()) {
                (v, s)
            } else {
                acc
            }
        })
    };
    let (v0, _) = best(&grid);
    let fine: Vec<f64> = (-10..=10).map(|i| v0 + i as f64 * step / 10.0).collect();
    best(&fine)
}

/// Unit axis and angle in `[0, pi]` of a rotation matrix.
fn rotation_axis_angle(r: &glam::DMat3) -> (DVec3, f64) {
    let c = ((r.x_axis.x + r.y_axis.y + r.z_axis.z - 1.0) * 0.5).clamp(-1.0, 1.0);
    let angle = c.acos();
    // Skew part: (R - R^T) / 2 = sin(angle) [w]x.
    let s = DVec3::new(
        r.y_axis.z - r.z_axis.y,
        r.z_axis.x - r.x_axis.z,
        r.x_axis.y - r.y_axis.x,
    ) * 0.5;
    if angle < 1e-9 {
        return (DVec3::Z, 0.0);
    }
    if angle < std::f64::consts::PI - 1e-3 {
        return (s.normalize(), angle);
    }
    // Near a half turn the skew part vanishes: R + I = 2 w w^T there.
    let m = *r + glam::DMat3::IDENTITY;
    let cols = [m.x_axis, m.y_axis, m.z_axis];
    let mut w = cols
        .into_iter()
        .max_by(|a, b| a.length_squared().total_cmp(&b.length_squared()))
        .unwrap_or(DVec3::Z)
        .normalize();
    if w.dot(s) < 0.0 {
        w = -w;
    }
    (w, angle)
}

/// Best first per kind, at most [`MAX_PER_KIND`] each, leaving out any
/// within 5 degrees and 2 voxels of a better one of its kind.
fn keep_best(mut found: Vec<Proposal>, voxel: f64) -> Vec<Proposal> {
    found.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut out: Vec<Proposal> = Vec::new();
    for p in found {
        let same = out.iter().any(|q| {
            if q.kind != p.kind {
                return false;
            }
            let (a, b) = (DVec3::from_array(p.axis), DVec3::from_array(q.axis));
            if a.dot(b).abs() < 5f64.to_radians().cos() {
                return false;
            }
            match p.kind {
                JointKind::Prismatic => true,
                JointKind::Revolute => {
                    let d = DVec3::from_array(p.point) - DVec3::from_array(q.point);
                    (d - a * d.dot(a)).length() < 2.0 * voxel
                }
            }
        });
        let count = out.iter().filter(|q| q.kind == p.kind).count();
        if !same && count < MAX_PER_KIND {
            out.push(p);
        }
    }
    out
}

/// The proposals start `start` gets: every proposal that is the only one
/// of its group, and of each group of alternatives the one at `start`
/// (cycling), best first within the group. So each of several starts tries
/// another explanation of a part's motion, and comparing the starts'
/// training losses, which see the images' colours, decides between them.
pub fn for_start(proposals: &[Proposal], start: u64) -> Vec<Proposal> {
    let mut groups: Vec<usize> = proposals.iter().map(|p| p.group).collect();
    groups.sort_unstable();
    groups.dedup();
    let mut out = Vec::new();
    for g in groups {
        let alts: Vec<&Proposal> = proposals.iter().filter(|p| p.group == g).collect();
        out.push(alts[(start % alts.len() as u64) as usize].clone());
    }
    out.sort_by(|a, b| b.score.total_cmp(&a.score));
    out
}

/// Puts the proposals in place of the first screws of their kind, with
/// their values in every configuration and the replaced screws'
/// confidence. Returns the screw index each proposal took (`None` where the
/// model had no screw of its kind left).
pub fn seed_model(model: &mut Model, proposals: &[Proposal]) -> Vec<Option<usize>> {
    let mut taken = vec![false; model.screws.len()];
    proposals
        .iter()
        .map(|p| {
            let j = (0..model.screws.len())
                .find(|&j| !taken[j] && model.screws.items[j].kind == p.kind)?;
            taken[j] = true;
            let gamma = model.screws.gamma(j);
            let fixed = model.screws.items[j].fixed_confidence;
            let mut prim = ScrewPrimitive::new(p.screw(), gamma);
            prim.fixed_confidence = fixed;
            model.screws.items[j] = prim;
            for (k, v) in p.values.iter().enumerate() {
                model.angles.set_angle(k, j, *v);
            }
            Some(j)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Points on the faces of a box `[0, size]` moved by `m`.
    fn box_surface(rng: &mut impl Rng, size: DVec3, n: usize, m: &Rigid) -> Vec<(DVec3, f64)> {
        (0..n)
            .map(|_| {
                let mut p = DVec3::new(
                    rng.random_range(0.0..size.x),
                    rng.random_range(0.0..size.y),
                    rng.random_range(0.0..size.z),
                );
                // Onto the face of a random axis, weighted by face area.
                let areas = [size.y * size.z, size.x * size.z, size.x * size.y];
                let mut pick = rng.random_range(0.0..areas.iter().sum::<f64>());
                let mut axis = 0;
                while pick > areas[axis] {
                    pick -= areas[axis];
                    axis += 1;
                }
                p[axis] = if rng.random_bool(0.5) {
                    0.0
                } else {
                    size[axis]
                };
                (m.transform_point(p), 0.003)
            })
            .collect()
    }

    /// A chest: a box, and a lid 3 cm thick hinged at its back top edge
    /// (the line y = 0.2, z = 0.1 along x), turned by `angle`.
    fn chest(seed: u64, angle: f64) -> Vec<(DVec3, f64)> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut pts = box_surface(&mut rng, DVec3::new(0.3, 0.2, 0.1), 8000, &Rigid::IDENTITY);
        let lid_rest = Rigid::from_translation(DVec3::new(0.0, 0.0, 0.1));
        let hinge = Rigid::rotation_about(DVec3::X, DVec3::new(0.0, 0.2, 0.1), angle);
        pts.extend(box_surface(
            &mut rng,
            DVec3::new(0.3, 0.2, 0.03),
            4000,
            &hinge.compose(&lid_rest),
        ));
        pts
    }

    #[test]
    fn a_lid_seen_closed_and_opened_170_degrees_gets_its_hinge() {
        let opened = -170f64.to_radians();
        // Every face of these boxes is sampled, hidden ones too, so scores
        // run lower than on fitted surfaces: the threshold is lowered.
        let p = propose_from_clouds(&[chest(1, 0.0), chest(2, opened)], 0.5, 0.4);
        let hinge = p
            .items
            .iter()
            .find(|q| q.kind == JointKind::Revolute)
            .unwrap_or_else(|| panic!("no revolute proposal: {p:?}"));
        assert_eq!(p.items[0], *hinge, "the hinge scores best: {p:?}");
        let axis = DVec3::from_array(hinge.axis);
        let err = axis.dot(DVec3::X).abs().clamp(0.0, 1.0).acos().to_degrees();
        assert!(err < 3.0, "axis {axis} is {err} degrees off");
        let d = DVec3::from_array(hinge.point) - DVec3::new(0.0, 0.2, 0.1);
        let off = (d - axis * d.dot(axis)).length();
        assert!(off < 0.015, "the axis line is {off} from the hinge");
        // The value's sign follows the axis found.
        let turn = (hinge.values[1] - hinge.values[0]) * axis.dot(DVec3::X).signum();
        assert!(
            (turn - opened).abs() < 5f64.to_radians(),
            "turn {} degrees",
            turn.to_degrees()
        );
    }

    /// A cabinet open at the front (y = 0) with a 2 cm door hinged on its
    /// left front edge, turned by `angle` about +z; what it holds (three
    /// boxes) is seen only when `inside_seen`.
    fn cabinet(seed: u64, angle: f64, inside_seen: bool) -> Vec<(DVec3, f64)> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut pts = Vec::new();
        let mut slab =
            |rng: &mut rand_chacha::ChaCha8Rng, lo: [f64; 3], hi: [f64; 3], n, m: &Rigid| {
                let (lo, hi) = (DVec3::from_array(lo), DVec3::from_array(hi));
                let at = m.compose(&Rigid::from_translation(lo));
                pts.extend(box_surface(rng, hi - lo, n, &at));
            };
        let id = Rigid::IDENTITY;
        for (lo, hi) in [
            ([0.0, 0.0, 0.0], [0.01, 0.3, 0.4]),
            ([0.29, 0.0, 0.0], [0.3, 0.3, 0.4]),
            ([0.0, 0.0, 0.0], [0.3, 0.3, 0.01]),
            ([0.0, 0.0, 0.39], [0.3, 0.3, 0.4]),
            ([0.0, 0.29, 0.0], [0.3, 0.3, 0.4]),
        ] {
            slab(&mut rng, lo, hi, 2500, &id);
        }
        if inside_seen {
            for z in [0.04, 0.16, 0.28] {
                slab(&mut rng, [0.04, 0.05, z], [0.26, 0.25, z + 0.08], 3000, &id);
            }
        }
        let hinge = Rigid::rotation_about(DVec3::Z, DVec3::ZERO, angle);
        slab(&mut rng, [0.0, -0.02, 0.0], [0.3, 0.0, 0.4], 4000, &hinge);
        pts
    }

    #[test]
    fn a_door_swung_to_165_degrees_gets_its_values_where_the_inside_shows() {
        let angles: Vec<f64> = [0.0f64, -40.0, -80.0, -120.0, -165.0]
            .iter()
            .map(|a| a.to_radians())
            .collect();
        let clouds: Vec<_> = angles
            .iter()
            .enumerate()
            .map(|(i, a)| cabinet(i as u64, *a, i > 0))
            .collect();
        let p = propose_from_clouds(&clouds, 0.5, MIN_SCORE);
        let hinge = p
            .items
            .iter()
            .find(|q| q.kind == JointKind::Revolute)
            .unwrap_or_else(|| panic!("no revolute proposal: {p:?}"));
        // The door explains all that moved: the inside, which every open
        // configuration shows, is not its to cover (scored against what
        // all five configurations have in common, the hinge got 0.55).
        assert!(hinge.score > 0.8, "{p:?}");
        let axis = DVec3::from_array(hinge.axis);
        let err = axis.dot(DVec3::Z).abs().clamp(0.0, 1.0).acos().to_degrees();
        assert!(err < 3.0, "axis {axis} is {err} degrees off");
        let sign = axis.dot(DVec3::Z).signum();
        let [a, _] = hinge.pair;
        for (k, truth) in angles.iter().enumerate() {
            let got = (hinge.values[k] - hinge.values[a]) * sign;
            let want = truth - angles[a];
            assert!(
                (got - want).abs() < 5f64.to_radians(),
                "configuration {k}: {} degrees for {} ({p:?})",
                got.to_degrees(),
                want.to_degrees()
            );
        }
    }

    #[test]
    fn a_piece_turned_about_a_line_far_outside_it_is_no_hinge() {
        // A panel beside a box, turned 45 degrees about a vertical line
        // through `pivot`.
        let panel = DVec3::new(0.2, 0.03, 0.2);
        let rest = Rigid::from_translation(DVec3::new(-0.05, -0.1, 0.0));
        let turn = 45f64.to_radians();
        let scene = |pivot: DVec3| {
            let clouds: Vec<Vec<(DVec3, f64)>> = [0.0, turn]
                .iter()
                .enumerate()
                .map(|(k, a)| {
                    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(k as u64);
                    let base = DVec3::new(0.2, 0.2, 0.2);
                    let mut pts = box_surface(&mut rng, base, 6000, &Rigid::IDENTITY);
                    let m = Rigid::rotation_about(DVec3::Z, pivot, *a).compose(&rest);
                    pts.extend(box_surface(&mut rng, panel, 4000, &m));
                    pts
                })
                .collect();
            let hulls = occupancy(&clouds, 0.5).unwrap();
            let (grown, near) = grown_and_near(&hulls);
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
            let piece: Vec<DVec3> = box_surface(&mut rng, panel, 1500, &rest)
                .into_iter()
                .map(|(p, _)| p)
                .collect();
            let targets: Vec<Target> = (0..2)
                .map(|c| Target::new(&hulls, c, &grown[c], &near[0]))
                .collect();
            let motion = Rigid::rotation_about(DVec3::Z, pivot, turn);
            candidate(
                &motion,
                &piece,
                hulls.grid.voxel_size(),
                [0, 1],
                1.0,
                &targets,
                0.0,
            )
        };
        // About its own edge (1.2 RMS radii from its centre) the panel is a
        // hinge; about a line 0.35 m from its centre (4.3 radii), no.
        let edge = scene(DVec3::new(-0.05, -0.1, 0.0));
        assert!(edge.as_ref().is_some_and(|p| p.score > 0.5), "{edge:?}");
        let far = scene(DVec3::new(0.05, -0.45, 0.0));
        assert!(far.is_none(), "{far:?}");
    }

    #[test]
    fn nothing_is_proposed_for_an_object_that_does_not_move() {
        let p = propose_from_clouds(&[chest(1, 0.0), chest(2, 0.0)], 0.5, 0.0);
        assert!(p.items.is_empty(), "{p:?}");
        assert!(p.note.starts_with("no part moved clear"), "{p:?}");
    }

    /// Where nothing is proposed, the note says how far the search got.
    #[test]
    fn the_note_says_why_nothing_was_proposed() {
        // A registered hinge that cannot score 2.
        let opened = -170f64.to_radians();
        let p = propose_from_clouds(&[chest(1, 0.0), chest(2, opened)], 0.5, 2.0);
        assert!(p.items.is_empty(), "{p:?}");
        assert!(p.note.starts_with("pieces registered"), "{p:?}");
        assert!(p.note.contains("score below 2"), "{p:?}");
        // A panel that slides away from a box, and in its new place touches
        // a block seen there alone: its piece there is the block's too.
        let scene = |k: u64, moved: bool| {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(k);
            let base = DVec3::new(0.2, 0.2, 0.2);
            let mut pts = box_surface(&mut rng, base, 6000, &Rigid::IDENTITY);
            let panel = DVec3::new(0.15, 0.02, 0.15);
            let at = if moved { -0.2 } else { -0.03 };
            let m = Rigid::from_translation(DVec3::new(0.02, at, 0.02));
            pts.extend(box_surface(&mut rng, panel, 1500, &m));
            if moved {
                let block = Rigid::from_translation(DVec3::new(0.0, -0.4, 0.0));
                pts.extend(box_surface(&mut rng, DVec3::splat(0.2), 8000, &block));
            }
            pts
        };
        let p = propose_from_clouds(&[scene(1, false), scene(2, true)], 0.5, MIN_SCORE);
        assert!(p.items.is_empty(), "{p:?}");
        assert!(
            p.note.starts_with("parts moved, but no two pieces"),
            "{p:?}"
        );
    }

    #[test]
    fn each_start_gets_one_alternative_of_each_group() {
        let p = |group, score| Proposal {
            kind: JointKind::Revolute,
            axis: [0.0, 0.0, 1.0],
            point: [0.0; 3],
            values: vec![0.0, 1.0],
            score,
            pair: [0, 1],
            rms_voxels: 1.0,
            group,
        };
        let all = [p(1, 0.9), p(1, 0.5), p(2, 0.7), p(1, 0.4)];
        let scores = |s: u64| -> Vec<f64> { for_start(&all, s).iter().map(|q| q.score).collect() };
        assert_eq!(scores(0), vec![0.9, 0.7]);
        assert_eq!(scores(1), vec![0.7, 0.5]);
        assert_eq!(scores(2), vec![0.7, 0.4]);
        assert_eq!(scores(3), vec![0.9, 0.7]);
    }

    #[test]
    fn seeding_puts_each_proposal_in_a_screw_of_its_kind() {
        let mut m = Model::init(10, 0.5, 2, 1, 3, 1, 0);
        let prop = |kind| Proposal {
            kind,
            axis: [0.0, 0.0, 1.0],
            point: [0.1, 0.2, 0.0],
            values: vec![0.0, 1.0, -2.0],
            score: 1.0,
            pair: [0, 1],
            rms_voxels: 1.0,
            group: 1,
        };
        let taken = seed_model(
            &mut m,
            &[prop(JointKind::Prismatic), prop(JointKind::Prismatic)],
        );
        assert_eq!(taken, vec![Some(2), None], "one prismatic screw to take");
        let s = m.screws.screw(2);
        assert!((s.direction() - DVec3::Z).length() < 1e-12);
        assert!((m.angles.angle(2, 2) + 2.0).abs() < 1e-6);
        let taken = seed_model(&mut m, &[prop(JointKind::Revolute)]);
        assert_eq!(taken, vec![Some(0)]);
        let s = m.screws.screw(0);
        assert!((s.point_nearest(DVec3::ZERO) - DVec3::new(0.1, 0.2, 0.0)).length() < 1e-9);
        assert!((m.angles.angle(1, 0) - 1.0).abs() < 1e-6);
    }
}
