//! Screw axes and their exponential map (paper Appendix B.1), with the
//! derivatives the model needs to back-propagate through a screw motion.
//!
//! A screw is `S = (w, v)`. Revolute: `|w| = 1`, `v = -w x q` for a point `q`
//! on the axis. Prismatic: `w = 0`, `|v| = 1`. The motion by `theta` is
//! `exp([S] theta) = [R, t; 0, 1]` with Rodrigues' `R = I + sin(theta) [w] +
//! (1 - cos(theta)) [w]^2` and `t = G(theta) v`,
//! `G = I theta + (1 - cos(theta)) [w] + (theta - sin(theta)) [w]^2`.
//!
//! The closed forms are differentiated with `w` and `v` treated as free
//! parameters; a caller that parameterises the screw otherwise (the model's
//! raw direction and point) chains these derivatives through its own map.

use crate::rigid::Rigid;
use glam::{DMat3, DVec3};

/// The skew-symmetric matrix `[a]` with `[a] b = a x b`.
pub fn skew(a: DVec3) -> DMat3 {
    DMat3::from_cols(
        DVec3::new(0.0, a.z, -a.y),
        DVec3::new(-a.z, 0.0, a.x),
        DVec3::new(a.y, -a.x, 0.0),
    )
}

/// Kind of a joint and of the screw that models it: the two the method
/// recovers. Serialised as `"revolute"` and `"prismatic"` everywhere
/// (model files, reports, ground truth).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum JointKind {
    /// Rotation about an axis (pitch 0); continuous joints are revolute.
    Revolute,
    /// Translation along a direction.
    Prismatic,
}

impl JointKind {
    /// Parses `revolute`, `continuous` or `rotate`, and `prismatic` or
    /// `translate` (the names datasets use).
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "revolute" | "continuous" | "rotate" => Some(Self::Revolute),
            "prismatic" | "translate" => Some(Self::Prismatic),
            _ => None,
        }
    }

    /// Lower-case name, as serialised.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Revolute => "revolute",
            Self::Prismatic => "prismatic",
        }
    }
}

impl std::fmt::Display for JointKind {
    /// The lower-case name; width and alignment apply as to a string.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.as_str())
    }
}

/// A screw axis `(w, v)` of a given kind.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Screw {
    /// Revolute or prismatic; prismatic screws ignore `w`.
    pub kind: JointKind,
    /// Angular part (unit for revolute).
    pub w: DVec3,
    /// Linear part (`-w x q` for revolute, unit direction for prismatic).
    pub v: DVec3,
}

/// Derivatives of `exp([S] theta) = (R, t)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScrewJacobian {
    /// `dR/dtheta`.
    pub dr_dtheta: DMat3,
    /// `dt/dtheta`.
    pub dt_dtheta: DVec3,
    /// `dR/dw_a` for a = x, y, z.
    pub dr_dw: [DMat3; 3],
    /// `dt/dw_a` for a = x, y, z.
    pub dt_dw: [DVec3; 3],
    /// `dt/dv` (a 3x3 matrix; `dR/dv` is zero).
    pub dt_dv: DMat3,
}

impl Screw {
    /// A revolute screw about the line through `point` along `axis`.
    pub fn revolute(axis: DVec3, point: DVec3) -> Self {
        let w = axis.normalize();
        Self {
            kind: JointKind::Revolute,
            w,
            v: -w.cross(point),
        }
    }

    /// A prismatic screw along `dir`.
    pub fn prismatic(dir: DVec3) -> Self {
        Self {
            kind: JointKind::Prismatic,
            w: DVec3::ZERO,
            v: dir.normalize(),
        }
    }

    /// Projects raw parameters back onto the constraint set: unit `w` and `v`
    /// orthogonal to it for revolute screws (pitch 0), unit `v` and `w = 0`
    /// for prismatic ones. Degenerate parameters fall back to a fixed axis
    /// so the result is always valid.
    pub fn normalized(&self) -> Self {
        match self.kind {
            JointKind::Revolute => {
                let w = self.w.try_normalize().unwrap_or(DVec3::Z);
                Self {
                    kind: self.kind,
                    w,
                    v: self.v - w * w.dot(self.v),
                }
            }
            JointKind::Prismatic => Self {
                kind: self.kind,
                w: DVec3::ZERO,
                v: self.v.try_normalize().unwrap_or(DVec3::Z),
            },
        }
    }

    /// Unit direction of the axis.
    pub fn direction(&self) -> DVec3 {
        match self.kind {
            JointKind::Revolute => self.w.normalize_or_zero(),
            JointKind::Prismatic => self.v.normalize_or_zero(),
        }
    }

    /// For revolute screws: the point on the axis nearest `reference`.
    /// (`w x v` is the point nearest the origin when `|w| = 1`.)
    pub fn point_nearest(&self, reference: DVec3) -> DVec3 {
        match self.kind {
            JointKind::Revolute => {
                let w = self.w.normalize_or_zero();
                let p0 = w.cross(self.v);
                p0 + w * (reference - p0).dot(w)
            }
            JointKind::Prismatic => reference,
        }
    }

    /// The motion `exp([S] theta)`.
    pub fn exp(&self, theta: f64) -> Rigid {
        match self.kind {
            JointKind::Prismatic => Rigid::new(DMat3::IDENTITY, self.v * theta),
            JointKind::Revolute => {
                let k = skew(self.w);
                let k2 = k * k;
                let (s, c) = theta.sin_cos();
                let r = DMat3::IDENTITY + k * s + k2 * (1.0 - c);
                let g = DMat3::IDENTITY * theta + k * (1.0 - c) + k2 * (theta - s);
                Rigid::new(r, g * self.v)
            }
        }
    }

    /// Derivatives of [`Self::exp`] with respect to `theta`, `w` and `v`.
    pub fn jacobian(&self, theta: f64) -> ScrewJacobian {
        match self.kind {
            JointKind::Prismatic => ScrewJacobian {
                dr_dtheta: DMat3::ZERO,
                dt_dtheta: self.v,
                dr_dw: [DMat3::ZERO; 3],
                dt_dw: [DVec3::ZERO; 3],
                dt_dv: DMat3::IDENTITY * theta,
            },
            JointKind::Revolute => {
                let k = skew(self.w);
                let k2 = k * k;
                let (s, c) = theta.sin_cos();
                let r = DMat3::IDENTITY + k * s + k2 * (1.0 - c);
                let g = DMat3::IDENTITY * theta + k * (1.0 - c) + k2 * (theta - s);
                let mut dr_dw = [DMat3::ZERO; 3];
                let mut dt_dw = [DVec3::ZERO; 3];
                for (a, e) in [DVec3::X, DVec3::Y, DVec3::Z].into_iter().enumerate() {
                    let de = skew(e);
                    let dk2 = de * k + k * de;
                    dr_dw[a] = de * s + dk2 * (1.0 - c);
                    dt_dw[a] = (de * (1.0 - c) + dk2 * (theta - s)) * self.v;
                }
                ScrewJacobian {
                    dr_dtheta: k * c + k2 * s,
                    // dG/dtheta = I + sin [w] + (1 - cos) [w]^2 = R.
                    dt_dtheta: r * self.v,
                    dr_dw,
                    dt_dw,
                    dt_dv: g,
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// exp of the 4x4 twist matrix by its power series.
    fn exp_series(s: &Screw, theta: f64) -> Rigid {
        let w = if s.kind == JointKind::Prismatic {
            DVec3::ZERO
        } else {
            s.w
        };
        // [S] as 4x4 acting on (x, 1): use 3x3 + vector blocks.
        let k = skew(w);
        let mut r = DMat3::IDENTITY;
        let mut t = DVec3::ZERO;
        // Term n: [S]^n theta^n / n!; blocks: ([w]^n, [w]^(n-1) v).
        let mut kn = DMat3::IDENTITY; // [w]^(n-1)
        let mut coef = 1.0;
        for n in 1..40 {
            coef *= theta / n as f64;
            t += kn * s.v * coef;
            kn *= k;
            r += kn * coef;
        }
        Rigid::new(r, t)
    }

    fn samples() -> Vec<Screw> {
        vec![
            Screw::revolute(DVec3::new(0.3, -0.5, 0.8), DVec3::new(0.1, 0.2, -0.3)),
            Screw::revolute(DVec3::Y, DVec3::new(0.026, 0.0, -0.029)),
            Screw::prismatic(DVec3::new(-0.2, 0.9, 0.1)),
        ]
    }

    #[test]
    fn closed_form_matches_series() {
        for s in samples() {
            for theta in [-2.3, -0.4, 0.0, 0.7, 3.0] {
                let a = s.exp(theta);
                let b = exp_series(&s, theta);
                assert!(a.rotation.abs_diff_eq(b.rotation, 1e-10), "{s:?} {theta}");
                assert!(
                    a.translation.abs_diff_eq(b.translation, 1e-10),
                    "{s:?} {theta}"
                );
            }
        }
    }

    #[test]
    fn revolute_fixes_its_axis() {
        let q = DVec3::new(0.1, 0.2, -0.3);
        let s = Screw::revolute(DVec3::new(0.3, -0.5, 0.8), q);
        let m = s.exp(1.1);
        let p = q + s.w * 0.7;
        assert!(m.transform_point(p).abs_diff_eq(p, 1e-12));
        let near = s.point_nearest(DVec3::ZERO);
        assert!(near.dot(s.w).abs() < 1e-12);
        assert!(m.transform_point(near).abs_diff_eq(near, 1e-12));
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let h = 1e-6;
        for s in samples() {
            let theta = 0.83;
            let j = s.jacobian(theta);
            let a = s.exp(theta + h);
            let b = s.exp(theta - h);
            let dr = (a.rotation - b.rotation) * (0.5 / h);
            let dt = (a.translation - b.translation) * (0.5 / h);
            assert!(dr.abs_diff_eq(j.dr_dtheta, 1e-7));
            assert!(dt.abs_diff_eq(j.dt_dtheta, 1e-7));
            for a_ in 0..3 {
                let mut sp = s;
                let mut sm = s;
                let e = [DVec3::X, DVec3::Y, DVec3::Z][a_];
                sp.w += e * h;
                sm.w -= e * h;
                let (p, m) = (sp.exp(theta), sm.exp(theta));
                assert!(((p.rotation - m.rotation) * (0.5 / h)).abs_diff_eq(j.dr_dw[a_], 1e-7));
                assert!(
                    ((p.translation - m.translation) * (0.5 / h)).abs_diff_eq(j.dt_dw[a_], 1e-7)
                );
                let mut sp = s;
                let mut sm = s;
                sp.v += e * h;
                sm.v -= e * h;
                let (p, m) = (sp.exp(theta), sm.exp(theta));
                let col = (p.translation - m.translation) * (0.5 / h);
                assert!(col.abs_diff_eq(j.dt_dv.col(a_), 1e-7));
            }
        }
    }

    #[test]
    fn normalization_enforces_constraints() {
        let s = Screw {
            kind: JointKind::Revolute,
            w: DVec3::new(0.0, 2.0, 0.0),
            v: DVec3::new(0.3, 0.4, 0.5),
        }
        .normalized();
        assert!((s.w.length() - 1.0).abs() < 1e-12);
        assert!(s.w.dot(s.v).abs() < 1e-12);
        let p = Screw {
            kind: JointKind::Prismatic,
            w: DVec3::ONE,
            v: DVec3::new(0.0, 0.0, 3.0),
        }
        .normalized();
        assert_eq!(p.w, DVec3::ZERO);
        assert!((p.v.length() - 1.0).abs() < 1e-12);
    }
}
