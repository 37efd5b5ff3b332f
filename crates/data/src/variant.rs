//! Harder settings made from a dataset in memory: fewer training
//! configurations (the paper's two-configuration setting) and fewer views
//! on one side of the object (the paper's real-world rig of 16 cameras on a
//! partial hemisphere).
//!
//! Both keep the ground truth consistent: joint values are trimmed to the
//! configurations kept, and surface samples stay with the configurations
//! they belong to. Unseen evaluation configurations are dropped, since the
//! midpoints of the original sequence are not those of the variant.

use crate::{DataError, Dataset};
use std::fmt;
use std::str::FromStr;

/// Default number of views of [`Variant::Views`]: the paper's real rig.
pub const SPARSE_VIEWS: usize = 16;
/// Default half-width (degrees of azimuth) of the side [`Variant::Views`]
/// keeps views from.
pub const SPARSE_HALF_WIDTH_DEG: f64 = 90.0;

/// A variant of a dataset.
#[derive(Debug, Clone, PartialEq)]
pub enum Variant {
    /// The dataset as it is.
    All,
    /// The first and the last training configuration.
    Ends,
    /// These training configurations, in this order.
    Configs(Vec<usize>),
    /// In every configuration, the `n` views whose camera azimuth is
    /// nearest `azimuth_deg` (the object's front when `None`), among those
    /// within `half_width_deg` of it.
    Views {
        /// Views kept.
        n: usize,
        /// Azimuth of the side kept, degrees about +z from +x.
        azimuth_deg: Option<f64>,
        /// Largest azimuth distance from it, degrees.
        half_width_deg: f64,
    },
}

impl Variant {
    /// A short tag for folder names: `all`, `k2-ends`, `k2-1-3`,
    /// `views16`, `views16-az180`.
    pub fn tag(&self) -> String {
        match self {
            Self::All => "all".into(),
            Self::Ends => "k2-ends".into(),
            Self::Configs(c) => {
                let ids: Vec<String> = c.iter().map(|i| i.to_string()).collect();
                format!("k{}-{}", c.len(), ids.join("-"))
            }
            Self::Views {
                n,
                azimuth_deg,
                half_width_deg,
            } => {
                let mut t = format!("views{n}");
                if let Some(a) = azimuth_deg {
                    t.push_str(&format!("-az{a}"));
                }
                if *half_width_deg != SPARSE_HALF_WIDTH_DEG {
                    t.push_str(&format!("-hw{half_width_deg}"));
                }
                t
            }
        }
    }

    /// The variant of `ds`; `front_deg` is the azimuth of the object's front,
    /// used by [`Variant::Views`] without an azimuth of its own.
    pub fn apply(&self, ds: &Dataset, front_deg: f64) -> Result<Dataset, DataError> {
        match self {
            Self::All => Ok(ds.clone()),
            Self::Ends => {
                let k = ds.configurations.len();
                if k < 2 {
                    return Err(DataError::invalid(
                        &ds.source,
                        format!("variant k2:ends needs two configurations, the dataset has {k}"),
                    ));
                }
                select_configurations(ds, &[0, k - 1])
            }
            Self::Configs(c) => select_configurations(ds, c),
            Self::Views {
                n,
                azimuth_deg,
                half_width_deg,
            } => select_views(ds, *n, azimuth_deg.unwrap_or(front_deg), *half_width_deg),
        }
    }
}

impl fmt::Display for Variant {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::All => f.write_str("all"),
            Self::Ends => f.write_str("k2:ends"),
            Self::Configs(c) => {
                let ids: Vec<String> = c.iter().map(|i| i.to_string()).collect();
                write!(f, "k{}:{}", c.len(), ids.join(","))
            }
            Self::Views {
                n,
                azimuth_deg,
                half_width_deg,
            } => {
                write!(f, "views:{n}")?;
                if let Some(a) = azimuth_deg {
                    write!(f, "@{a}")?;
                }
                if *half_width_deg != SPARSE_HALF_WIDTH_DEG {
                    write!(f, "/{half_width_deg}")?;
                }
                Ok(())
            }
        }
    }
}

impl FromStr for Variant {
    type Err = String;

    /// `all`; `k2:ends`; `kN:I,J,...` (`N` = the number of indices);
    /// `views:N`, `views:N@AZIMUTH`, `views:N@AZIMUTH/HALF_WIDTH` (degrees).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = |why: &str| {
            format!(
                "variant {s:?}: {why} (expected all, k2:ends, k2:I,J, views:N or views:N@AZIMUTH[/HALF_WIDTH])"
            )
        };
        if s == "all" {
            return Ok(Self::All);
        }
        if s == "k2:ends" {
            return Ok(Self::Ends);
        }
        if let Some(rest) = s.strip_prefix("views:") {
            let (n, side) = match rest.split_once('@') {
                Some((n, side)) => (n, Some(side)),
                None => (rest, None),
            };
            let n: usize = n
                .parse()
                .map_err(|_| bad("the view count is not a number"))?;
            if n == 0 {
                return Err(bad("the view count must be at least 1"));
            }
            let (azimuth_deg, half_width_deg) = match side {
                None => (None, SPARSE_HALF_WIDTH_DEG),
                Some(side) => {
                    let (a, h) = match side.split_once('/') {
                        Some((a, h)) => (a, Some(h)),
                        None => (side, None),
                    };
                    let a: f64 = a.parse().map_err(|_| bad("the azimuth is not a number"))?;
                    let h: f64 = match h {
                        Some(h) => h
                            .parse()
                            .map_err(|_| bad("the half-width is not a number"))?,
                        None => SPARSE_HALF_WIDTH_DEG,
                    };
                    if !(a.is_finite() && h > 0.0 && h <= 180.0) {
                        return Err(bad(
                            "the azimuth must be finite and the half-width in (0, 180]",
                        ));
                    }
                    (Some(a), h)
                }
            };
            return Ok(Self::Views {
                n,
                azimuth_deg,
                half_width_deg,
            });
        }
        if let Some((head, list)) = s.split_once(':')
            && let Some(count) = head.strip_prefix('k')
        {
            let count: usize = count.parse().map_err(|_| bad("kN needs a number N"))?;
            let ids = list
                .split(',')
                .map(|v| v.trim().parse::<usize>())
                .collect::<Result<Vec<_>, _>>()
                .map_err(|_| bad("configuration indices must be numbers"))?;
            if ids.len() != count {
                return Err(bad(&format!("k{count} lists {} configurations", ids.len())));
            }
            if count < 2 {
                return Err(bad("at least two configurations are needed to see motion"));
            }
            let mut sorted = ids.clone();
            sorted.sort_unstable();
            sorted.dedup();
            if sorted.len() != ids.len() {
                return Err(bad("a configuration is listed twice"));
            }
            return Ok(Self::Configs(ids));
        }
        Err(bad("unknown form"))
    }
}

/// The training configurations `keep` of `ds`, in that order, with the
/// ground-truth values trimmed to them.
pub fn select_configurations(ds: &Dataset, keep: &[usize]) -> Result<Dataset, DataError> {
    let k = ds.configurations.len();
    if let Some(&bad) = keep.iter().find(|&&i| i >= k) {
        return Err(DataError::invalid(
            &ds.source,
            format!(
                "configuration {bad} does not exist: the dataset has {k} (0 to {})",
                k.saturating_sub(1)
            ),
        ));
    }
    let configurations: Vec<_> = keep.iter().map(|&i| ds.configurations[i].clone()).collect();
    let ground_truth = ds.ground_truth.as_ref().map(|gt| {
        let mut gt = gt.clone();
        for j in &mut gt.joints {
            if j.values.len() == k {
                j.values = keep.iter().map(|&i| j.values[i]).collect();
            }
            j.eval_values.clear();
        }
        gt.samples
            .retain(|s| configurations.iter().any(|c| c.name == s.config));
        gt
    });
    Ok(Dataset {
        source: ds.source.clone(),
        format: ds.format,
        configurations,
        eval: Vec::new(),
        ground_truth,
        capture: ds.capture,
        left_out: ds.left_out.clone(),
    })
}

/// Rig azimuths on the edge of the side are kept despite rounding.
const ANGLE_SLACK_DEG: f64 = 1e-6;

/// Azimuth in degrees of a camera centre about the vertical axis, from +x.
fn azimuth_deg(c: &crate::Frame) -> f64 {
    let p = c.camera.center();
    p.y.atan2(p.x).to_degrees()
}

/// In every configuration, the `n` views of the first configuration's
/// cameras nearest azimuth `az` within `half` degrees (by frame name, so the
/// same views everywhere), in their original order.
pub fn select_views(ds: &Dataset, n: usize, az: f64, half: f64) -> Result<Dataset, DataError> {
    let Some(first) = ds.configurations.first() else {
        return Err(DataError::invalid(
            &ds.source,
            "the dataset has no configurations",
        ));
    };
    let gap = |a: f64| ((a - az + 180.0).rem_euclid(360.0) - 180.0).abs();
    let mut near: Vec<(f64, usize)> = first
        .frames
        .iter()
        .enumerate()
        .map(|(i, f)| (gap(azimuth_deg(f)), i))
        .filter(|(g, _)| *g <= half + ANGLE_SLACK_DEG)
        .collect();
    near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    if near.len() < n {
        return Err(DataError::invalid(
            &ds.source,
            format!(
                "only {} views lie within {half} degrees of azimuth {az}; {n} were asked for",
                near.len()
            ),
        ));
    }
    let mut chosen: Vec<usize> = near[..n].iter().map(|&(_, i)| i).collect();
    chosen.sort_unstable();
    let names: Vec<&str> = chosen
        .iter()
        .map(|&i| first.frames[i].name.as_str())
        .collect();
    let mut configurations = Vec::with_capacity(ds.configurations.len());
    for c in &ds.configurations {
        let frames: Vec<_> = names
            .iter()
            .map(|name| {
                c.frames
                    .iter()
                    .find(|f| f.name == *name)
                    .cloned()
                    .ok_or_else(|| {
                        DataError::invalid(
                            &ds.source,
                            format!(
                                "configuration {} has no view {name}, which {} has",
                                c.name, first.name
                            ),
                        )
                    })
            })
            .collect::<Result<_, _>>()?;
        configurations.push(crate::Configuration {
            frames,
            ..c.clone()
        });
    }
    let ground_truth = ds.ground_truth.as_ref().map(|gt| {
        let mut gt = gt.clone();
        gt.samples
            .retain(|s| configurations.iter().any(|c| c.name == s.config));
        gt
    });
    Ok(Dataset {
        source: ds.source.clone(),
        format: ds.format,
        configurations,
        eval: Vec::new(),
        ground_truth,
        capture: ds.capture,
        left_out: ds.left_out.clone(),
    })
}
