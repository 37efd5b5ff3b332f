//! Motion metrics of the paper's protocol: the angle between joint axes
//! (sign-free), the distance between revolute axis lines, joint-value errors
//! up to the arbitrary axis sign and reference configuration, and the
//! optimal matching of recovered to ground-truth joints.

use glam::DVec3;
use serde::{Deserialize, Serialize};

/// Angle in degrees between two axis directions, ignoring their signs:
/// `acos(|a . b|)`.
pub fn axis_angle_deg(a: DVec3, b: DVec3) -> f64 {
    let (a, b) = (a.normalize_or_zero(), b.normalize_or_zero());
    a.dot(b).abs().clamp(0.0, 1.0).acos().to_degrees()
}

/// Distance between the lines `p + s a` and `q + t b`.
pub fn line_distance(p: DVec3, a: DVec3, q: DVec3, b: DVec3) -> f64 {
    let (a, b) = (a.normalize_or_zero(), b.normalize_or_zero());
    let n = a.cross(b);
    let d = q - p;
    if n.length() < 1e-9 {
        // Parallel: distance from q to the first line.
        return (d - a * d.dot(a)).length();
    }
    d.dot(n).abs() / n.length()
}

/// Largest error of recovered joint values against ground truth after
/// removing what is arbitrary: the sign (`sign` = +1 or -1, from the axes)
/// and a constant offset (the model's reference configuration).
pub fn value_error(recovered: &[f64], truth: &[f64], sign: f64) -> f64 {
    if recovered.len() != truth.len() || truth.is_empty() {
        return f64::NAN;
    }
    let offset: f64 = truth
        .iter()
        .zip(recovered)
        .map(|(g, r)| g - sign * r)
        .sum::<f64>()
        / truth.len() as f64;
    truth
        .iter()
        .zip(recovered)
        .map(|(g, r)| (g - (sign * r + offset)).abs())
        .fold(0.0, f64::max)
}

/// Assignment minimising the total cost over a `rows x cols` matrix
/// (Hungarian algorithm, O(n^3)); `result[r] = Some(c)` for matched rows.
/// Rows outnumbering columns stay unmatched.
pub fn hungarian(cost: &[Vec<f64>]) -> Vec<Option<usize>> {
    let rows = cost.len();
    let cols = cost.first().map_or(0, |r| r.len());
    if rows == 0 || cols == 0 {
        return vec![None; rows];
    }
    let n = rows.max(cols);
    let big = cost
        .iter()
        .flatten()
        .filter(|v| v.is_finite())
        .fold(0.0f64, |a, v| a.max(v.abs()))
        * 10.0
        + 1.0;
    let at = |r: usize, c: usize| -> f64 {
        if r < rows && c < cols {
            let v = cost[r][c];
            if v.is_finite() { v } else { big }
        } else {
            big
        }
    };
    // Classic potentials formulation (1-based internally).
    let mut u = vec![0.0; n + 1];
    let mut v = vec![0.0; n + 1];
    let mut p = vec![0usize; n + 1];
    let mut way = vec![0usize; n + 1];
    for i in 1..=n {
        p[0] = i;
        let mut j0 = 0;
        let mut minv = vec![f64::INFINITY; n + 1];
        let mut used = vec![false; n + 1];
        loop {
            used[j0] = true;
            let i0 = p[j0];
            let mut delta = f64::INFINITY;
            let mut j1 = 0;
            for j in 1..=n {
                if !used[j] {
                    let cur = at(i0 - 1, j - 1) - u[i0] - v[j];
                    if cur < minv[j] {
                        minv[j] = cur;
                        way[j] = j0;
                    }
                    if minv[j] < delta {
                        delta = minv[j];
                        j1 = j;
                    }
                }
            }
            for j in 0..=n {
                if used[j] {
                    u[p[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if p[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            p[j0] = p[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut out = vec![None; rows];
    for (j, &i) in p.iter().enumerate().skip(1) {
        if (1..=rows).contains(&i) && j <= cols {
            out[i - 1] = Some(j - 1);
        }
    }
    out
}

/// A joint as the metrics see it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLine {
    /// Revolute (`true`) or prismatic.
    pub revolute: bool,
    /// Axis direction.
    pub axis: DVec3,
    /// A point on the axis.
    pub point: DVec3,
}

/// How one ground-truth joint was recovered.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointMatch {
    /// Ground-truth joint index.
    pub truth: usize,
    /// Matched recovered joint, if any.
    pub recovered: Option<usize>,
    /// Whether the matched joint has the right type.
    pub type_correct: bool,
    /// Axis angle error in degrees.
    pub angle_error_deg: f64,
    /// Line distance for revolute joints (scene units), `None` for prismatic.
    pub position_error: Option<f64>,
}

/// Matches recovered joints to ground truth minimising the axis angle error
/// (a type mismatch costs 90 degrees extra), then measures each pair.
pub fn match_joints(truth: &[JointLine], recovered: &[JointLine]) -> Vec<JointMatch> {
    match_joints_with(truth, recovered, |_, _| 0.0)
}

/// [`match_joints`] with `extra(truth, recovered)` added to each pair's cost.
fn match_joints_with(
    truth: &[JointLine],
    recovered: &[JointLine],
    extra: impl Fn(usize, usize) -> f64,
) -> Vec<JointMatch> {
    let cost: Vec<Vec<f64>> = truth
        .iter()
        .enumerate()
        .map(|(i, g)| {
            recovered
                .iter()
                .enumerate()
                .map(|(j, r)| {
                    let e = extra(i, j);
                    axis_angle_deg(g.axis, r.axis)
                        + if g.revolute == r.revolute { 0.0 } else { 90.0 }
                        + if e.is_finite() { e } else { 0.0 }
                })
                .collect()
        })
        .collect();
    let assign = hungarian(&cost);
    truth
        .iter()
        .enumerate()
        .map(|(i, g)| match assign[i] {
            Some(j) => {
                let r = &recovered[j];
                JointMatch {
                    truth: i,
                    recovered: Some(j),
                    type_correct: g.revolute == r.revolute,
                    angle_error_deg: axis_angle_deg(g.axis, r.axis),
                    position_error: (g.revolute && r.revolute)
                        .then(|| line_distance(g.point, g.axis, r.point, r.axis)),
                }
            }
            None => JointMatch {
                truth: i,
                recovered: None,
                type_correct: false,
                angle_error_deg: f64::NAN,
                position_error: None,
            },
        })
        .collect()
}

/// A matched joint with its value error too.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointComparison {
    /// The axis and position comparison.
    #[serde(flatten)]
    pub matched: JointMatch,
    /// Largest joint value error over the configurations (radians or scene
    /// units), after removing sign and offset; NaN when unmatched.
    pub value_error: f64,
}

/// Like [`match_joints`], with the joint values breaking ties between
/// parallel joints, then the value error of every matched pair, with the
/// sign taken from the axes. `*_values[j]` holds joint `j`'s value per
/// configuration.
pub fn compare_joints(
    truth: &[JointLine],
    truth_values: &[Vec<f64>],
    recovered: &[JointLine],
    recovered_values: &[Vec<f64>],
) -> Vec<JointComparison> {
    // Parallel joints (two drawers on the same rails) have the same axis;
    // what tells them apart is how they move, so the value error relative
    // to the true range joins the cost (10 degrees per range).
    let relative = |i: usize, j: usize| {
        let (Some(t), Some(v)) = (truth_values.get(i), recovered_values.get(j)) else {
            return 0.0;
        };
        let sign = recovered[j].axis.dot(truth[i].axis).signum();
        let lo = t.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = t.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let range = (hi - lo).max(1e-9);
        10.0 * value_error(v, t, sign) / range
    };
    match_joints_with(truth, recovered, relative)
        .into_iter()
        .map(|m| {
            let value_error = match m.recovered {
                Some(r) => {
                    let sign = recovered[r].axis.dot(truth[m.truth].axis).signum();
                    match (truth_values.get(m.truth), recovered_values.get(r)) {
                        (Some(t), Some(v)) => value_error(v, t, sign),
                        _ => f64::NAN,
                    }
                }
                None => f64::NAN,
            };
            JointComparison {
                matched: m,
                value_error,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_rotated_by_ten_degrees_gives_ten() {
        let a = DVec3::X;
        let b = DVec3::new(10f64.to_radians().cos(), 10f64.to_radians().sin(), 0.0);
        assert!((axis_angle_deg(a, b) - 10.0).abs() < 1e-9);
        assert!((axis_angle_deg(a, -b) - 10.0).abs() < 1e-9);
    }

    #[test]
    fn parallel_lines_give_their_distance() {
        let d = line_distance(DVec3::ZERO, DVec3::Z, DVec3::new(0.3, 0.4, 7.0), -DVec3::Z);
        assert!((d - 0.5).abs() < 1e-12);
        let skew = line_distance(DVec3::ZERO, DVec3::X, DVec3::new(0.0, 0.0, 2.0), DVec3::Y);
        assert!((skew - 2.0).abs() < 1e-12);
    }

    #[test]
    fn values_compare_up_to_sign_and_offset() {
        let truth = [0.0, 0.5, 1.0];
        let rec = [0.2, -0.3, -0.8];
        assert!(value_error(&rec, &truth, -1.0) < 1e-12);
        assert!(value_error(&rec, &truth, 1.0) > 0.5);
    }

    #[test]
    fn three_by_two_matching_picks_pairs_and_reports_failure() {
        let l = |revolute, axis| JointLine {
            revolute,
            axis,
            point: DVec3::ZERO,
        };
        let truth = [l(true, DVec3::Z), l(false, DVec3::X), l(false, DVec3::Y)];
        let rec = [
            l(false, DVec3::new(0.0, 1.0, 0.01)),
            l(true, DVec3::new(0.01, 0.0, 1.0)),
        ];
        let m = match_joints(&truth, &rec);
        assert_eq!(m[0].recovered, Some(1));
        assert_eq!(m[2].recovered, Some(0));
        assert_eq!(m[1].recovered, None);
        assert!(m[0].type_correct && m[2].type_correct);
        assert!(m[0].position_error.unwrap() < 1e-12);
    }

    #[test]
    fn hungarian_finds_the_optimum() {
        let c = vec![
            vec![4.0, 1.0, 3.0],
            vec![2.0, 0.0, 5.0],
            vec![3.0, 2.0, 2.0],
        ];
        let a = hungarian(&c);
        let total: f64 = a.iter().enumerate().map(|(r, c_)| c[r][c_.unwrap()]).sum();
        assert_eq!(total, 5.0);
    }

    #[test]
    fn comparison_adds_value_errors_with_the_axis_sign() {
        let l = |axis| JointLine {
            revolute: true,
            axis,
            point: DVec3::ZERO,
        };
        let c = compare_joints(
            &[l(DVec3::Z)],
            &[vec![0.0, 0.5, 1.0]],
            &[l(-DVec3::Z), l(DVec3::X)],
            &[vec![0.1, -0.4, -0.9], vec![0.0, 0.0, 0.0]],
        );
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].matched.recovered, Some(0));
        assert!(c[0].value_error < 1e-12);
        let none = compare_joints(&[l(DVec3::Z)], &[vec![0.0, 1.0]], &[], &[]);
        assert!(none[0].value_error.is_nan());
    }

    #[test]
    fn parallel_joints_are_told_apart_by_their_values() {
        let l = |axis| JointLine {
            revolute: false,
            axis,
            point: DVec3::ZERO,
        };
        let x = DVec3::X;
        let c = compare_joints(
            &[l(x), l(x)],
            &[vec![0.0, 0.1, 0.05], vec![0.1, 0.0, 0.02]],
            // The first recovered joint is the second true one with an
            // offset; the second is the first, flipped, so negated.
            &[
                l(DVec3::new(1.0, 0.004, 0.0)),
                l(DVec3::new(-1.0, 0.001, 0.0)),
            ],
            &[vec![0.4, 0.3, 0.32], vec![0.0, -0.1, -0.05]],
        );
        assert_eq!(c[0].matched.recovered, Some(1));
        assert_eq!(c[1].matched.recovered, Some(0));
        assert!(c[0].value_error < 1e-12 && c[1].value_error < 1e-12);
    }
}
